"""Straight-line :class:`~rctc.model.program.Program` source -> numba-compilable Python (issue 15).

A model's program (``def _f(x0, ...): c0 = ...; return [...]``, written by the SymPy printer of
:mod:`rctc.model.program` or by :class:`rctc.model.tape.Tape`) is *parsed*, never executed: the
translator walks its ``ast`` and accepts only what the generators emit -- assignments of
``+ - * /``, unary minus, integer literals, input and earlier names, and the back-end hooks
``SIN COS EXP SQRT POW RAT FLT PI`` -- and raises :class:`UnsupportedProgram` for anything else
(untrusted text stays data).  What it writes:

* ``RAT(p, q)`` -> the float literal of ``p/q`` correctly rounded (Python's int/int division),
  ``FLT(x)`` -> ``repr(x)``, ``PI`` -> ``repr(math.pi)``, integer literals -> float literals
  (the values the FLOAT back end computes with);
* ``POW(b, k)`` (integer ``k >= 1``) -> products by repeated squaring (no ``pow`` call);
* ``EXP``, ``SQRT`` -> ``math.exp``, ``math.sqrt``;
* ``SIN(a)``/``COS(a)`` of a joint angle ``q_i`` -> ``sn[i]``/``cn[i]`` (sines and cosines of the
  joint angles are computed once per state by the caller and shared by every term); of a sum or
  difference of joint angles (``cos(q1 + q2)`` of the planar chain) -> the addition theorem on
  those; of anything else -> ``math.sin``/``math.cos``.  The addition theorem changes rounding
  only (relative differences ~1e-16, tested against the FLOAT back end at 1e-12);
* the outputs -> stores ``out[k] = ...`` (structural zeros ``out[k] = 0.0``).

The generated function has the signature ``name(sn, cn, <one array per input group>, out)``;
for the dynamics program the groups are ``q, dq, v, sg, th`` (:data:`DYNAMICS_GROUPS`).
"""
from __future__ import annotations

import ast
import math
from fractions import Fraction

__all__ = ["UnsupportedProgram", "DYNAMICS_GROUPS", "program_function", "lanes_function",
           "cholesky_solve_lines"]

#: Input groups of ``DynamicsModel.dynamics`` (sizes in units of n, except theta).
DYNAMICS_GROUPS = ("q", "dq", "v", "sg", "th")

_HOOKS = {"SIN", "COS", "EXP", "SQRT", "POW", "RAT", "FLT"}


class UnsupportedProgram(ValueError):
    """The program text contains a construct the generators never emit."""


def _int_literal(node) -> int:
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_int_literal(node.operand)
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    raise UnsupportedProgram(f"expected an integer literal, got {ast.dump(node)[:80]}")


def _float_literal(node) -> float:
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_float_literal(node.operand)
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        v = float(node.value)
        if math.isfinite(v):
            return v
    raise UnsupportedProgram(f"expected a finite float literal, got {ast.dump(node)[:80]}")


def _lit(x: float) -> str:
    r = repr(float(x))
    return f"({r})" if r.startswith("-") else r


class _Translator:
    """One pass over the program's statements; emits lines into ``self.lines``."""

    def __init__(self, n_q: int, input_names: list[str]):
        self.n_q = n_q                      # the first n_q inputs are joint angles
        self.inputs = input_names           # local name of input i
        self.names: dict[str, str] = {}     # program name -> local name
        self.lin: dict[str, dict] = {}      # local name -> {joint: +-1} if a sum of joint angles
        self.lines: list[str] = []
        self.trig: dict = {}                # linear form -> (sin local, cos local)
        self.used_trig: set[int] = set()
        self.k = 0

    def tmp(self, rhs: str, prefix: str = "_t") -> str:
        name = f"{prefix}{self.k}"
        self.k += 1
        self.lines.append(f"    {name} = {rhs}")
        return name

    # ----- linear forms in the joint angles --------------------------------------------------
    def linear(self, node):
        if isinstance(node, ast.Name):
            return self.lin.get(self.names.get(node.id, ""))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            f = self.linear(node.operand)
            return None if f is None else {i: -c for i, c in f.items()}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd):
            return self.linear(node.operand)
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
            a, b = self.linear(node.left), self.linear(node.right)
            if a is None or b is None:
                return None
            s = 1 if isinstance(node.op, ast.Add) else -1
            out = dict(a)
            for i, c in b.items():
                out[i] = out.get(i, 0) + s * c
            return {i: c for i, c in out.items() if c != 0}
        return None

    def sincos(self, form: dict) -> tuple[str, str]:
        key = tuple(sorted(form.items()))
        got = self.trig.get(key)
        if got is not None:
            return got
        (i, c), rest = key[0], dict(key[1:])
        self.used_trig.add(i)
        si, ci = (f"s{i}", f"c{i}") if c == 1 else (f"(-s{i})", f"c{i}")
        if not rest:
            got = (si, ci)
        else:
            sr, cr = self.sincos(rest)
            got = (self.tmp(f"{si} * {cr} + {ci} * {sr}", "_s"),
                   self.tmp(f"{ci} * {cr} - {si} * {sr}", "_c"))
        self.trig[key] = got
        return got

    # ----- expressions -----------------------------------------------------------------------
    def expr(self, node) -> str:  # noqa: C901 (one case per AST node kind the printers emit)
        if isinstance(node, ast.Name):
            if node.id == "PI":
                return _lit(math.pi)
            if node.id not in self.names:
                raise UnsupportedProgram(f"unknown name {node.id!r}")
            return self.names[node.id]
        if isinstance(node, ast.Constant):
            if type(node.value) is not int:
                raise UnsupportedProgram(f"literal {node.value!r}")
            return _lit(float(node.value))
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return f"(-{self.expr(node.operand)})"
            if isinstance(node.op, ast.UAdd):
                return self.expr(node.operand)
        if isinstance(node, ast.BinOp):
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
            op = ops.get(type(node.op))
            if op is not None:
                return f"({self.expr(node.left)} {op} {self.expr(node.right)})"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            return self.call(node.func.id, node.args)
        raise UnsupportedProgram(f"construct {type(node).__name__} not allowed in a program")

    def call(self, hook: str, args) -> str:
        if hook not in _HOOKS:
            raise UnsupportedProgram(f"call of {hook!r}")
        if hook == "RAT" and len(args) == 2:
            p, q = _int_literal(args[0]), _int_literal(args[1])
            if q == 0:
                raise UnsupportedProgram("RAT with zero denominator")
            return _lit(float(Fraction(p, q)))   # correctly rounded
        if hook == "FLT" and len(args) == 1:
            return _lit(_float_literal(args[0]))
        if hook == "POW" and len(args) == 2:
            k = _int_literal(args[1])
            if k < 1:
                raise UnsupportedProgram(f"POW exponent {k}")
            return self.power(self.expr(args[0]), k)
        if len(args) != 1:
            raise UnsupportedProgram(f"{hook} with {len(args)} arguments")
        if hook in ("SIN", "COS"):
            form = self.linear(args[0])
            if form and all(c in (1, -1) for c in form.values()):
                s, c = self.sincos(form)
                return s if hook == "SIN" else c
            return f"math.{hook.lower()}({self.expr(args[0])})"
        return f"math.{hook.lower()}({self.expr(args[0])})"

    def power(self, base: str, k: int) -> str:
        if k == 1:
            return base
        b = base if base.isidentifier() else self.tmp(base)
        result = None
        while k:
            if k & 1:
                result = b if result is None else self.tmp(f"{result} * {b}")
            k >>= 1
            if k:
                b = self.tmp(f"{b} * {b}")
        return result

    # ----- statements ------------------------------------------------------------------------
    def assign(self, target: str, value) -> None:
        rhs = self.expr(value)
        local = f"_a{len(self.names)}"
        self.lines.append(f"    {local} = {rhs}")
        form = self.linear(value)
        self.names[target] = local
        if form:
            self.lin[local] = form


def _parse(source: str) -> ast.FunctionDef:
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        raise UnsupportedProgram(f"program source does not parse: {exc.msg}") from None
    if len(tree.body) != 1 or not isinstance(tree.body[0], ast.FunctionDef):
        raise UnsupportedProgram("program source must be exactly one function definition")
    fn = tree.body[0]
    a = fn.args
    if a.vararg or a.kwarg or a.kwonlyargs or a.defaults or fn.decorator_list:
        raise UnsupportedProgram("program function must take plain positional inputs")
    body = fn.body
    if not body or not isinstance(body[-1], ast.Return) or not isinstance(body[-1].value, ast.List):
        raise UnsupportedProgram("program must end with 'return [...]'")
    for st in body[:-1]:
        if not (isinstance(st, ast.Assign) and len(st.targets) == 1
                and isinstance(st.targets[0], ast.Name)):
            raise UnsupportedProgram(f"statement {type(st).__name__} not allowed in a program")
    return fn


def _translate(program, groups, sizes):
    """Translate ``program``: ``(translator, output expressions, [(local, group, index)])``."""
    if any(not g.isidentifier() for g in groups):
        raise UnsupportedProgram("group names must be identifiers")
    fn = _parse(program.source)
    args = [x.arg for x in fn.args.args]
    if len(args) != sum(sizes) or len(args) != program.n_inputs:
        raise UnsupportedProgram(f"program has {len(args)} inputs, groups give {sum(sizes)}")
    input_locals, loads = [], []
    for g, size in zip(groups, sizes, strict=True):
        for j in range(size):
            input_locals.append(f"{g}_{j}")
            loads.append((f"{g}_{j}", g, j))
    tr = _Translator(sizes[0], input_locals)
    for a_name, local in zip(args, input_locals, strict=True):
        tr.names[a_name] = local
    for i in range(sizes[0]):
        tr.lin[input_locals[i]] = {i: 1}
    for st in fn.body[:-1]:
        tr.assign(st.targets[0].id, st.value)
    outs = fn.body[-1].value.elts
    if len(outs) != program.n_outputs:
        raise UnsupportedProgram(f"program returns {len(outs)} values, expected {program.n_outputs}")
    exprs = []
    for k, node in enumerate(outs):
        zero = program.zero[k] if k < len(program.zero) else False
        exprs.append("0.0" if zero else tr.expr(node))
    return tr, exprs, loads


def program_function(program, name: str, groups, sizes) -> str:
    """Numba-compilable source of ``program`` as ``def name(sn, cn, *groups, out)``.

    ``groups``: the argument names of the input arrays in order (e.g. :data:`DYNAMICS_GROUPS`);
    ``sizes``: how many program inputs each holds (the first group holds the joint angles, whose
    sines and cosines the caller passes in ``sn``, ``cn``).  Output ``k`` is stored in ``out[k]``.
    """
    if not name.isidentifier():
        raise UnsupportedProgram("function and group names must be identifiers")
    tr, exprs, loads = _translate(program, groups, sizes)
    stores = [f"    out[{k}] = {e}" for k, e in enumerate(exprs)]
    body = tr.lines + stores
    text = "\n".join(body)
    head = [f"def {name}(sn, cn, {', '.join(groups)}, out):"]
    head += [f"    s{i} = sn[{i}]" for i in sorted(tr.used_trig)]
    head += [f"    c{i} = cn[{i}]" for i in sorted(tr.used_trig)]
    head += [f"    {local} = {g}[{j}]" for local, g, j in loads if local in text]
    return "\n".join(head + body) + "\n"


def lanes_function(program, name: str, groups, sizes, lanes: int, slots: dict, tail=None,
                   alias=None) -> str:
    """Structure-of-arrays ("SIMD lanes") source of ``program``: ``def name(w)`` evaluates the
    program for ``lanes`` states at once, every value of state ``j`` at ``w[slot * lanes + j]``.

    ``slots``: first slot of ``"sn"``, ``"cn"`` (sines, cosines of the joint angles), of every
    input group and of ``"out"`` (the outputs; ignored when ``tail`` stores the results itself).
    The whole straight-line body is *one* loop ``for j in range(lanes)`` over the states: its
    temporaries are scalars, every load and store is ``w[constant + j]``, one array, so LLVM's
    loop vectoriser can prove the iterations independent and run ``lanes`` states per
    instruction (AVX2/AVX-512).  Every state is computed by exactly the scalar function's
    operations in the same order (no fast-math, no contraction), so the results are the scalar
    function's bits.  ``tail(exprs, ins) -> lines``: more statements inside the loop after the
    program (e.g. a linear solve), given the output expressions and a dict group -> input
    locals, storing through ``W(slot)`` (the text ``w[slot * lanes + j]``).  ``alias``: group ->
    group whose slots it reads (e.g. ``{"v": "dq"}``)."""
    if not name.isidentifier() or lanes < 1:
        raise UnsupportedProgram("function name must be an identifier, lanes >= 1")
    tr, exprs, loads = _translate(program, groups, sizes)

    def W(slot: int) -> str:
        return f"w[{slot * lanes} + j]"

    ins = {g: [f"{g}_{j}" for j in range(sz)] for g, sz in zip(groups, sizes, strict=True)}
    if tail is None:
        lines = [f"{W(slots['out'] + k)} = {e}" for k, e in enumerate(exprs)]
    else:
        lines = tail(exprs, ins, W)
    body = [f"    {ln.strip()}" if ln.startswith("    ") else f"    {ln}" for ln in tr.lines] + \
        [f"    {ln}" for ln in lines]
    text = "\n".join(body)
    alias = alias or {}
    head = [f"def {name}(w):", f"    for j in range({lanes}):"]
    head += [f"        s{i} = {W(slots['sn'] + i)}" for i in sorted(tr.used_trig)]
    head += [f"        c{i} = {W(slots['cn'] + i)}" for i in sorted(tr.used_trig)]
    head += [f"        {local} = {W(slots[alias.get(g, g)] + j)}" for local, g, j in loads if local in text]
    return "\n".join(head + ["    " + ln for ln in body]) + "\n"


def cholesky_solve_lines(n: int, M, r, out_slots, W, prefix: str = "_ch") -> list[str]:
    """Straight-line ``x = M^-1 r`` (Cholesky ``M = L L^T``, forward and back substitution) for
    the symmetric positive definite ``M`` given as ``M[i][j]`` expressions (only ``j <= i`` is
    read) and ``r`` expressions; the same operations in the same order as the template's loop
    ``chol_solve`` (so the same bits); a non-positive pivot gives NaN.  Stores ``x_i`` at
    ``W(out_slots[i])``."""
    L = {}
    lines = []
    for jj in range(n):
        s = M[jj][jj]
        for k in range(jj):
            lines.append(f"{prefix}s = {s}")
            s = f"({prefix}s - {L[jj, k]} * {L[jj, k]})"
        d = f"{prefix}d{jj}"
        lines.append(f"{prefix}s = {s}")
        lines.append(f"{d} = math.sqrt({prefix}s) if {prefix}s > 0.0 else math.nan")
        L[jj, jj] = d
        for i in range(jj + 1, n):
            s = M[i][jj]
            for k in range(jj):
                s = f"({s} - {L[i, k]} * {L[jj, k]})"
            name = f"{prefix}l{i}_{jj}"
            lines.append(f"{name} = {s} / {d}")
            L[i, jj] = name
    b = {}
    for i in range(n):
        s = r[i]
        for k in range(i):
            s = f"({s} - {L[i, k]} * {b[k]})"
        b[i] = f"{prefix}y{i}"
        lines.append(f"{b[i]} = {s} / {L[i, i]}")
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s = f"({s} - {L[k, i]} * {b[k]})"
        name = f"{prefix}x{i}"
        lines.append(f"{name} = {s} / {L[i, i]}")
        b[i] = name
    lines += [f"{W(out_slots[i])} = {b[i]}" for i in range(n)]
    return lines
