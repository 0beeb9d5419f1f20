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

__all__ = ["UnsupportedProgram", "DYNAMICS_GROUPS", "program_function"]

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


def program_function(program, name: str, groups, sizes) -> str:
    """Numba-compilable source of ``program`` as ``def name(sn, cn, *groups, out)``.

    ``groups``: the argument names of the input arrays in order (e.g. :data:`DYNAMICS_GROUPS`);
    ``sizes``: how many program inputs each holds (the first group holds the joint angles, whose
    sines and cosines the caller passes in ``sn``, ``cn``).  Output ``k`` is stored in ``out[k]``.
    """
    if not name.isidentifier() or any(not g.isidentifier() for g in groups):
        raise UnsupportedProgram("function and group names must be identifiers")
    fn = _parse(program.source)
    args = [x.arg for x in fn.args.args]
    if len(args) != sum(sizes) or len(args) != program.n_inputs:
        raise UnsupportedProgram(f"program has {len(args)} inputs, groups give {sum(sizes)}")
    input_locals, loads = [], []
    for g, size in zip(groups, sizes, strict=True):
        for j in range(size):
            input_locals.append(f"{g}_{j}")
            loads.append((f"{g}_{j}", f"{g}[{j}]"))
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
    stores = []
    for k, node in enumerate(outs):
        zero = program.zero[k] if k < len(program.zero) else False
        stores.append(f"    out[{k}] = {'0.0' if zero else tr.expr(node)}")
    used = set()
    body = tr.lines + stores
    text = "\n".join(body)
    for local, src in loads:
        if local in text:
            used.add(local)
    head = [f"def {name}(sn, cn, {', '.join(groups)}, out):"]
    head += [f"    s{i} = sn[{i}]" for i in sorted(tr.used_trig)]
    head += [f"    c{i} = cn[{i}]" for i in sorted(tr.used_trig)]
    head += [f"    {local} = {src}" for local, src in loads if local in used]
    return "\n".join(head + body) + "\n"
