"""rctc.expr: the one safe expression parser, and the arb enclosure (issue 10, items 4, 5).

Untrusted expression text must never run as code: hostile strings are rejected with an
InputError naming the field and create no file; valid strings give exactly the SymPy expression
of their documented meaning; no module of the package calls eval/exec/sympify/parse_expr/sp.S on
anything but the whitelisted, justified sites (an AST scan that fails on any new one).
"""
from __future__ import annotations

import ast
import math
import pathlib

import flint
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import rctc
from rctc.errors import InputError
from rctc.expr import (
    FUNCTIONS,
    MAX_LENGTH,
    MAX_POWER,
    T,
    UnsupportedExpression,
    enclose,
    finite_on,
    parse_expression,
)

HOSTILE = [
    "__import__('os').system('touch pwned')",
    "().__class__",
    "t.__class__",
    "lambda: 1",
    "[t]",
    '"a"',
    "t if t else 1",
    "sin(t, 2)",
    "exec('1')",
    "eval('1')",
    "open('pwned', 'w')",
    "9**9**9",
    "t" * 10**5,
    "exp(exp(exp(100)))",        # sympy's N() would hang on it: bounded in arb instead
    "exp(t)^64^64",
    "(-8)^(1/3)",
    "asin(2)",
    "exp(1000)",
    "().__class__.__bases__[0].__subclasses__()",
    "sin(*[t])",
    "sin(x=t)",
    "globals()",
    "t.real",
    "t[0]",
    "1j*t",
    "True + t",
    "None",
    "{t: 1}",
    "(t := 2)",
    "t % 2",
    "t // 2",
    "t < 1",
    "t and 1",
    "f'{t}'",
    "x + t",
    "sin",
    "1e999 * t",
    "1/0",
    "log(0) + t",
    "sqrt(-1)",
    "(t**64)**64",
    "t**65",
    "sin(" * 60 + "t" + ")" * 60,
    "-" * 60 + "t",
    "",
    "   ",
    "\x00",
    "t +",
]


@pytest.mark.parametrize("text", HOSTILE, ids=[repr(h[:30]) for h in HOSTILE])
def test_hostile_expressions_are_rejected_and_run_nothing(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as ei:
        parse_expression(text, field="trajectory.q_d[0]")
    err = ei.value
    assert err.field == "trajectory.q_d[0]"
    assert str(err).startswith("trajectory.q_d[0]: expected an expression in t")
    assert err.hint                        # says what was found
    assert len(str(err)) < 800             # one readable line even for a 10^5-character input
    assert "\n" not in str(err)
    assert list(tmp_path.iterdir()) == []  # no file 'pwned' (nothing was executed)


@pytest.mark.parametrize("text,hint", [
    ("t.__class__", "attribute access is not allowed"),
    ("lambda: 1", "lambdas are not allowed"),
    ("[t]", "lists are not allowed"),
    ('"a"', "strings are not allowed"),
    ("t if t else 1", "conditional expressions are not allowed"),
    ("sin(t, 2)", "sin() takes exactly one argument, got 2"),
    ("exec('1')", "function 'exec' is not allowed"),
    ("9**9**9", "exponent 387420489 is too large"),
    ("x + t", "unknown name 'x'"),
    ("t % 2", "operator '%' is not allowed"),
    ("t" * 10**5, f"at most {MAX_LENGTH} characters"),
])
def test_rejection_says_what_was_found(text, hint):
    with pytest.raises(InputError) as ei:
        parse_expression(text, field="f")
    assert hint in ei.value.hint


@pytest.mark.parametrize("text,expected", [
    ("2^3*t", 8 * T),                                    # ^ is **
    ("sin(2*pi*t)", sp.sin(2 * sp.pi * T)),
    ("0.5*t", T / 2),                                    # exact value of the double 0.5
    ("0.1", sp.Rational(3602879701896397, 2 ** 55)),     # exact value of the double 0.1
    ("-t^2", -(T ** 2)),                                 # Python precedence: -(t**2)
    ("2^-1", sp.Rational(1, 2)),
    ("t**2**3", T ** 8),                                 # right associative
    ("E**t", sp.exp(T)),
    ("exp(t) - E^t", sp.Integer(0)),
    ("abs(t)", sp.Abs(T)),
    ("atan(t) + asin(t/2) + acos(t/3)", sp.atan(T) + sp.asin(T / 2) + sp.acos(T / 3)),
    ("sqrt(t)", sp.sqrt(T)),
    ("t/2/2", T / 4),                                    # left associative
    ("1 - 2 - 3", sp.Integer(-4)),
    ("+t", T),
    ("  cos(t)  ", sp.cos(T)),
    ("1" + "+t" * 300, 1 + 300 * T),                     # a long chain is one nesting level
    ("0.0 + 0.8147*sin(2*pi*1*t/1.68 + (-1.5916))",
     sp.Rational(0.8147) * sp.sin(2 * sp.pi * T / sp.Rational(1.68) - sp.Rational(1.5916))),
])
def test_valid_expressions_have_their_documented_meaning(text, expected):
    e = parse_expression(text, field="f")
    assert sp.simplify(e - expected) == 0
    assert e.free_symbols <= {T}


def test_t_is_the_real_symbol_and_other_variables():
    assert parse_expression("t", field="f") is T
    assert T.is_real
    e = parse_expression("x*t", field="f", variables=("t", "x"))
    (x,) = e.free_symbols - {T}
    assert x.name == "x" and x.is_real
    with pytest.raises(InputError):
        parse_expression("x*t", field="f")               # x not declared


def test_every_function_of_the_whitelist_parses():
    for name, fn in FUNCTIONS.items():
        assert parse_expression(f"{name}(t)", field="f") == fn(T)
    assert parse_expression(f"t**{MAX_POWER}", field="f") == T ** MAX_POWER


def test_non_string_is_rejected():
    for bad in (1.0, None, ["t"], b"t"):
        with pytest.raises(InputError) as ei:
            parse_expression(bad, field="q")
        assert ei.value.field == "q"


# ----------------------------------------------------------------------------------------------
# no code from data: an AST scan of the whole package
# ----------------------------------------------------------------------------------------------
#: (file, enclosing function) -> why this call is safe.  A new call anywhere fails the test.
ALLOWED_DYNAMIC_CALLS = {
    ("rctc/model/program.py", "Program._python_function", "exec"):
        "executes the code object compiled from the straight-line program this class generated "
        "itself from SymPy trees (_print emits only arithmetic and hook calls)",
    ("rctc/model/program.py", "Program._python_function", "compile"):
        "compiles (on first use) that same generated source (self.source, never user text)",
}
_DANGEROUS = {"eval", "exec", "sympify", "parse_expr", "S", "__import__", "compile"}


def _dynamic_calls(root=None):
    root = pathlib.Path(rctc.__file__).resolve().parent if root is None else pathlib.Path(root)
    found = []
    for f in sorted(root.rglob("*.py")):
        rel = "rctc/" + f.relative_to(root).as_posix()
        tree = ast.parse(f.read_text(encoding="utf-8"), filename=rel)

        class V(ast.NodeVisitor):
            def __init__(self):
                self.stack = []

            def _scope(self, node):
                self.stack.append(node.name)
                self.generic_visit(node)
                self.stack.pop()

            visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _scope

            def visit_ImportFrom(self, node):
                for a in node.names:
                    if a.name in ("sympify", "parse_expr", "S"):
                        found.append((rel, ".".join(self.stack) or "<module>", "import " + a.name,
                                      node.lineno))

            def visit_Call(self, node):
                fn = node.func
                name = (fn.id if isinstance(fn, ast.Name) else
                        fn.attr if isinstance(fn, ast.Attribute) else None)
                if name in _DANGEROUS and not (name == "compile" and isinstance(fn, ast.Attribute)):
                    found.append((rel, ".".join(self.stack) or "<module>", name, node.lineno))
                self.generic_visit(node)

        V().visit(tree)
    return found


def test_no_eval_exec_sympify_of_data_in_the_package():
    found = _dynamic_calls()
    new = [c for c in found if c[:3] not in ALLOWED_DYNAMIC_CALLS
           and not (c[0] == "rctc/model/program.py" and c[1] == "Program._finish" and c[2] == "compile")]
    assert new == [], ("new eval/exec/sympify/parse_expr/sp.S/compile call(s): use "
                       f"rctc.expr.parse_expression for text, or justify here: {new}")


def test_the_scan_detects_what_it_claims_to(tmp_path):
    (tmp_path / "m.py").write_text(
        "import sympy as sp\nfrom sympy import sympify\n"
        "class A:\n    def f(self, s):\n        return sp.sympify(s) + eval(s) + sp.S(s)\n"
        "def g(s):\n    exec(s)\n    return __import__(s)\n")
    got = {(f, name) for _, f, name, _ in _dynamic_calls(tmp_path)}
    assert got == {("<module>", "import sympify"), ("A.f", "sympify"), ("A.f", "eval"),
                   ("A.f", "S"), ("g", "exec"), ("g", "__import__")}


# ----------------------------------------------------------------------------------------------
# rigorous enclosure
# ----------------------------------------------------------------------------------------------
def test_enclosure_of_simple_functions_contains_the_exact_range():
    e = parse_expression("t^2 - t", field="f")            # range on [0, 1]: [-1/4, 0]
    b = enclose(e, 0.0, 1.0)
    assert b.is_finite()
    assert b.lower() <= -0.25 and b.upper() >= 0.0
    b = enclose(parse_expression("(t - 2)^3", field="f"), 1.0, 3.0)   # [-1, 1], contains 0
    assert b.lower() <= -1 and b.upper() >= 1 and b.upper() < 1.5
    b = enclose(parse_expression("(t - 2)^2", field="f"), 1.0, 3.0)   # [0, 1]
    assert b.lower() <= 0 and b.upper() >= 1 and b.lower() > -0.5


@pytest.mark.parametrize("text,lo,hi", [
    ("1/t", -1.0, 1.0), ("log(t)", 0.0, 1.0), ("sqrt(t - 0.5)", 0.0, 1.0),
    ("tan(t)", 1.0, 2.0), ("asin(t)", 0.5, 1.5), ("t^-2", -0.1, 0.1),
    ("t^0.5", -1.0, 1.0),
])
def test_enclosure_is_not_finite_where_undefined(text, lo, hi):
    assert not enclose(parse_expression(text, field="f"), lo, hi).is_finite()


def test_finite_on_finds_poles_and_proves_smooth_functions():
    ok, where = finite_on(parse_expression("0.001/(t - 0.50001)", field="f"), 0.0, 1.0)
    assert not ok and abs(where - 0.50001) < 1e-3
    ok, where = finite_on(parse_expression("0.5*sin(6*(t - 0.3))/(6*(t - 0.3))", field="f"), 0, 1)
    assert not ok and abs(where - 0.3) < 1e-3
    ok, ball = finite_on(parse_expression("1/(t - 1.5)", field="f"), 0.0, 1.0)
    assert ok and ball.lower() <= -2 and ball.upper() >= -2 / 3
    with pytest.raises(UnsupportedExpression):
        enclose(sp.Symbol("x") + T, 0, 1)


_ATOMS = ["t", "pi", "E", "0.5", "2", "-1.25", "3"]
_UNARY = ["sin", "cos", "exp", "atan", "tanh", "sinh", "cosh", "tan", "log", "sqrt", "asin", "acos",
          "abs"]


@st.composite
def _expr_text(draw, depth=3):
    if depth == 0 or draw(st.booleans()):
        return draw(st.sampled_from(_ATOMS))
    kind = draw(st.sampled_from(["bin", "un", "pow"]))
    if kind == "un":
        return f"{draw(st.sampled_from(_UNARY))}({draw(_expr_text(depth - 1))})"
    if kind == "pow":
        return f"({draw(_expr_text(depth - 1))})^{draw(st.integers(0, 4))}"
    op = draw(st.sampled_from(["+", "-", "*", "/"]))
    return f"({draw(_expr_text(depth - 1))}) {op} ({draw(_expr_text(depth - 1))})"


@settings(max_examples=300, deadline=None, derandomize=True)
@given(text=_expr_text(), a=st.floats(-3, 3), w=st.floats(0, 1), u=st.floats(0, 1))
def test_property_enclosure_contains_the_value_at_points_of_the_interval(text, a, w, u):
    try:
        e = parse_expression(text, field="f")
    except InputError:
        return   # e.g. a constant division by zero: rejected, nothing to enclose
    lo, hi = a, a + w
    t = lo + u * (hi - lo)
    t = min(max(t, lo), hi)
    ball = enclose(e, lo, hi)
    if not ball.is_finite():
        return   # a non-finite enclosure claims nothing
    v = sp.N(e.subs(T, sp.Rational(t)), 50)
    assume_real = v.is_real
    assert assume_real
    ref = flint.arb(str(v), 1e-30 * (1 + abs(float(v))))
    assert ball.overlaps(ref), (text, lo, hi, t, ball, v)


def test_enclose_rejects_text():
    with pytest.raises(TypeError):
        enclose("sin(t)", 0, 1)
    assert math.isfinite(float(enclose(parse_expression("sin(t)", field="f"), 0, 1).mid()))
