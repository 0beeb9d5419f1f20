"""The package layout (issue 11): no import cycles, a strict layering, short library functions.

The import graph is read from the source (AST), not by importing: every ``import`` and
``from ... import`` of an ``rctc`` module, at module level and inside functions, resolved to the
module it loads (``from rctc.bound import engine`` is an edge to ``rctc.bound.engine``;
``from rctc.bound import bound_mismatch`` is an edge to the package ``rctc.bound``).

Layering (lowest first): ``errors/budgets/expr/jsonio/numfmt/progress -> model -> problem -> bound
-> lmi -> sim -> audit -> certificate -> papers -> sweep -> cli``.  A module may import its own
layer or a lower one, never a higher one, at module level or in a function.  The root package
``rctc`` (version and the model re-exports) sits with ``model``; ``rctc.__main__`` with ``cli``.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "rctc"

LAYERS = (
    ("errors", "budgets", "expr", "jsonio", "numfmt", "progress", "jitcache"),
    ("model", ""),            # "" = the root package rctc/__init__.py
    ("problem",),
    ("bound",),
    ("lmi",),
    ("sim",),
    ("audit",),
    ("certificate",),
    ("papers",),
    ("sweep",),
    ("cli", "__main__"),
)

#: (importer, imported) -> reason: upward imports that are allowed, each with its reason
LAYERING_ALLOWLIST: dict[tuple[str, str], str] = {}

#: library functions longer than MAX_LINES without a ``# long: <reason>`` comment above them
#: (qualified name -> reason); every entry is a debt, listed rather than hidden
LONG_ALLOWLIST: dict[str, str] = {
    "rctc.bound.engine:_build": "to be split (B1: code generation per structure)",
}

MAX_LINES = 80


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(ROOT.rglob("*.py")):
        parts = list(p.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _resolve(base: str | None, level: int, module: str, is_pkg: bool) -> str:
    """Absolute module name of ``from <level dots><base> import ...`` inside ``module``."""
    if not level:
        return base or ""
    parts = module.split(".") if is_pkg else module.split(".")[:-1]
    parts = parts[:len(parts) - (level - 1)]
    return ".".join(parts + ([base] if base else []))


def import_edges() -> list[tuple[str, str, bool, int]]:
    """``(importer, imported, module_level, line)`` for every import of an rctc module."""
    edges = []
    for mod, path in MODULES.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        top = {id(node) for node in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(node.module, node.level, mod, is_pkg)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                           for a in node.names]
            else:
                continue
            for t in targets:
                if t == "rctc" or t.startswith("rctc."):
                    edges.append((mod, t, id(node) in top, node.lineno))
    return edges


EDGES = import_edges()


def layer(module: str) -> int:
    """Index of ``module``'s layer in :data:`LAYERS`."""
    first = module.split(".")[1] if "." in module else ""
    for i, names in enumerate(LAYERS):
        if first in names:
            return i
    raise AssertionError(f"{module}: not in any layer of tests/test_layout.py::LAYERS (add it)")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module, or a self-loop (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_graph_sees_the_known_imports():
    """The scanner is not vacuous: it finds imports we know exist, at the right level."""
    found = {(a, b, top) for a, b, top, _ in EDGES}
    assert ("rctc.cli.bound", "rctc.bound", True) in found
    assert ("rctc.bound.engine", "rctc.bound.inertia", True) in found
    assert ("rctc.bound", "rctc.bound.engine", True) in found
    assert all(m in MODULES for m in ("rctc.cli", "rctc.bound.engine", "rctc.lmi.core"))
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"a"}}) == [["a"]] and _cycles({"a": {"b"}}) == []


def test_no_import_cycles_at_module_level():
    graph: dict[str, set[str]] = {}
    for a, b, top, _ in EDGES:
        if top and a != b:
            graph.setdefault(a, set()).add(b)
    assert _cycles(graph) == []


def test_layering_lower_layers_never_import_higher_ones():
    bad = []
    for a, b, top, line in EDGES:
        if layer(b) > layer(a) and (a, b) not in LAYERING_ALLOWLIST:
            where = "module level" if top else "in a function"
            bad.append(f"{MODULES[a].relative_to(ROOT.parent)}:{line}: {a} imports {b} ({where})")
    assert bad == []


def test_layering_allowlist_entries_are_needed():
    """An allowlist entry that no longer matches an import is stale."""
    used = {(a, b) for a, b, _, _ in EDGES}
    assert [k for k in LAYERING_ALLOWLIST if k not in used] == []


def _code_lines(fn: ast.FunctionDef) -> int:
    """Lines of ``fn`` from its ``def`` to its last line, without its docstring (documentation,
    with units and references, is not what makes a function hard to follow)."""
    n = fn.end_lineno - fn.lineno + 1
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        n -= body[0].end_lineno - body[0].lineno + 1
    return n


def long_functions() -> list[tuple[str, int]]:
    """``(module:qualname, lines)`` of functions over :data:`MAX_LINES` code lines (docstring not
    counted) without a ``# long: <reason>`` comment on the line right above the ``def`` (or its
    decorators)."""
    out = []
    for mod, path in MODULES.items():
        lines = path.read_text(encoding="utf-8").splitlines()
        tree = ast.parse("\n".join(lines), str(path))

        def visit(node, prefix):
            for ch in ast.iter_child_nodes(node):
                if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    first = min([ch.lineno] + [d.lineno for d in ch.decorator_list])
                    n = _code_lines(ch)
                    above = lines[first - 2].strip() if first >= 2 else ""
                    if n > MAX_LINES and not above.startswith("# long:"):
                        out.append((f"{mod}:{prefix}{ch.name}", n))
                    visit(ch, f"{prefix}{ch.name}.")
                elif isinstance(ch, ast.ClassDef):
                    visit(ch, f"{prefix}{ch.name}.")

        visit(tree, "")
    return out


def test_long_functions_are_split_or_explained():
    long_ = long_functions()
    unexplained = [f"{name} ({n} lines)" for name, n in long_ if name not in LONG_ALLOWLIST]
    assert unexplained == []
    names = {name for name, _ in long_}
    assert [k for k in LONG_ALLOWLIST if k not in names] == []      # stale entries


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_has_a_layer(module):
    assert 0 <= layer(module) < len(LAYERS)
