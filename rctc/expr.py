"""The one safe parser of user expressions, and a rigorous arb enclosure of them.

Configs and certificates are untrusted *data*.  An expression such as a desired trajectory
``q_d(t)`` is therefore never handed to ``eval``, ``exec``, ``sympy.sympify``, ``sympy.S`` or
``sympy.parsing.sympy_parser.parse_expr`` (all of which evaluate Python code).  Instead
:func:`parse_expression` parses the text with :func:`ast.parse` (``mode="eval"``; parsing does not
execute anything), walks the tree against a whitelist and builds the SymPy expression directly
from the nodes (``sympy.Add``, ``sympy.Mul``, ``sympy.Pow``, ``sympy.Integer``, ``sympy.Float``, the
whitelisted functions).  Accepted grammar::

    expr   := number | name | "(" expr ")" | ("+" | "-") expr
            | expr ("+" | "-" | "*" | "/" | "**") expr | func "(" expr ")"
    number := an int or float literal (finite, |value| <= 1e300; no complex ``1j``, no bool)

A float literal becomes the **exact rational value of the double** it denotes
(``sympy.Rational(float(text))``; ``0.5`` is ``1/2``, ``0.1`` is ``3602879701896397/2**55``), not a
``sympy.Float``: constant folding is then exact (``2*pi*t/1.68`` keeps ``1/1.68`` exact instead of
a rounded reciprocal), so identities such as the periodicity ``q_d(t + 1.68) == q_d(t)`` can be
proved about the very expression the interval bound evaluates (``RAT(p, q)`` in arb), and the
numeric value of every literal is the same double as before.
    name   := "t" (or the names in ``variables``) | "pi" | "E"
    func   := one of FUNCTIONS (exactly one positional argument)

``^`` is accepted as a synonym of ``**`` (``"2^3*t"`` means ``8*t``): the text is rewritten with
``text.replace("^", "**")`` before parsing, so there is no bitwise xor.  Everything else (attribute
access, subscripts, calls of other names, keywords, lambdas, comprehensions, strings,
conditionals, comparisons, other names) is rejected with an :class:`~rctc.errors.InputError`
naming the field and saying what was found.

Limits so that hostile input cannot hang SymPy: at most :data:`MAX_LENGTH` characters, nesting
depth at most :data:`MAX_DEPTH` (chains ``a + b - c ...`` and ``a * b / c ...`` count as one
level), numeric exponents with ``|exponent| <= MAX_POWER``, exact numbers of at most
:data:`MAX_BITS` bits and floats of magnitude at most 1e300.  A constant sub-expression that is
undefined or not real (``1/0``, ``log(0)``, ``sqrt(-1)``) is rejected.

:func:`enclose` evaluates a SymPy expression of ``t`` over an interval ``[lo, hi]`` of ``t`` with
python-flint ``arb`` balls (outward rounded): the returned ball contains the value at every
``t`` in the interval.  Where the expression is undefined or unbounded on the interval (a
division by a ball containing 0, ``log``/``sqrt`` of a ball reaching <= 0 / < 0, ``tan`` across
a pole, ``asin`` outside [-1, 1], ...) the result is not finite (``ball.is_finite()`` is False).
:func:`finite_on` bisects an interval deterministically until every piece has a finite enclosure.
"""
from __future__ import annotations

import ast
import math

import sympy as sp

from rctc.errors import InputError

__all__ = ["T", "FUNCTIONS", "MAX_LENGTH", "MAX_DEPTH", "MAX_POWER", "MAX_BITS",
           "parse_expression", "enclose", "finite_on", "arb_interval", "UnsupportedExpression"]

#: the time symbol of every trajectory expression
T = sp.Symbol("t", real=True)

#: the whitelisted functions (name in the text -> SymPy function); exactly one argument each
FUNCTIONS = {
    "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log, "sqrt": sp.sqrt,
    "sinh": sp.sinh, "cosh": sp.cosh, "tanh": sp.tanh, "asin": sp.asin, "acos": sp.acos,
    "atan": sp.atan, "abs": sp.Abs,
}
#: the whitelisted constants
CONSTANTS = {"pi": sp.pi, "E": sp.E}

#: longest accepted expression text (characters)
MAX_LENGTH = 2000
#: deepest accepted nesting (a chain of + - or of * / is one level)
MAX_DEPTH = 50
#: largest accepted |numeric exponent|
MAX_POWER = 64
#: largest accepted bit length of the numerator/denominator of an exact number
MAX_BITS = 8192
#: largest accepted magnitude of a float (so that every number is a finite double)
MAX_FLOAT = 1e300

_MAX_FLOAT_INT = int(MAX_FLOAT)
_BAD = (sp.zoo, sp.nan, sp.oo, -sp.oo, sp.I)


def _expected(variables) -> str:
    names = ", ".join(list(variables) + list(CONSTANTS))
    return (f"an expression in {', '.join(variables)} built from numbers, {names}, "
            f"+ - * / ** (or ^) and {', '.join(FUNCTIONS)}")


def _shown(text: str) -> str:
    return text if len(text) <= 200 else f"{text[:80]}... ({len(text)} characters)"


class _Reject(Exception):
    def __init__(self, hint: str):
        super().__init__(hint)
        self.hint = hint


_OP_NAMES = {
    ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.BitXor: "^", ast.BitAnd: "&",
    ast.BitOr: "|", ast.LShift: "<<", ast.RShift: ">>", ast.Invert: "~", ast.Not: "not",
}
_NODE_HINTS = {
    ast.Attribute: "attribute access is not allowed",
    ast.Subscript: "subscripts are not allowed",
    ast.Lambda: "lambdas are not allowed",
    ast.IfExp: "conditional expressions are not allowed",
    ast.Compare: "comparisons are not allowed",
    ast.BoolOp: "and/or are not allowed",
    ast.List: "lists are not allowed", ast.Tuple: "tuples are not allowed",
    ast.Set: "sets are not allowed", ast.Dict: "dicts are not allowed",
    ast.ListComp: "comprehensions are not allowed", ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed", ast.GeneratorExp: "comprehensions are not allowed",
    ast.Starred: "starred arguments are not allowed",
    ast.JoinedStr: "strings are not allowed",
    ast.NamedExpr: "assignment expressions are not allowed",
    ast.Await: "await is not allowed", ast.Yield: "yield is not allowed",
    ast.YieldFrom: "yield is not allowed",
}


def _check_constant(x: sp.Expr) -> None:
    """A constant sub-expression must be a finite real of moderate size, bounded in arb.

    SymPy's assumption system evaluates constants numerically (``evalf``) when differentiating
    or simplifying; a constant such as ``exp(exp(exp(10)))`` would make it hang or overflow."""
    try:
        v = enclose(x, 0, 0)
    except UnsupportedExpression as exc:
        raise _Reject(f"a constant cannot be evaluated rigorously ({exc})") from None
    if not v.is_finite():
        raise _Reject(f"the constant {_short(x)} is not a finite real number (undefined, complex "
                      "or too large)")
    if not (abs(float(v.mid())) + float(v.rad()) <= MAX_FLOAT):
        raise _Reject(f"the constant {_short(x)} is too large (|value| > {MAX_FLOAT:g})")


def _short(x) -> str:
    txt = str(x)
    return txt if len(txt) <= 40 else txt[:30] + "..."


def _check_number(x: sp.Expr) -> sp.Expr:
    """Reject undefined / complex / too large constants."""
    if x.has(*_BAD):
        raise _Reject("the expression contains an undefined, infinite or complex value "
                      "(division by zero, log(0), sqrt of a negative number, ...)")
    if not x.is_Number and not x.free_symbols and not x.is_NumberSymbol:
        _check_constant(x)
    if x.is_Rational:
        if int(x.p).bit_length() > MAX_BITS or int(x.q).bit_length() > MAX_BITS:
            raise _Reject(f"a number is too large (more than {MAX_BITS} bits)")
        if abs(int(x.p)) > _MAX_FLOAT_INT * int(x.q):
            raise _Reject(f"a number is too large (|value| > {MAX_FLOAT:g})")
    elif x.is_Float:
        if not (abs(x) <= MAX_FLOAT):
            raise _Reject(f"a number is too large (|value| > {MAX_FLOAT:g})")
    return x


class _Builder:
    def __init__(self, symbols: dict):
        self.symbols = symbols

    def build(self, node, depth: int) -> sp.Expr:
        if depth > MAX_DEPTH:
            raise _Reject(f"the expression is nested too deeply (more than {MAX_DEPTH} levels)")
        if isinstance(node, ast.Constant):
            return self._constant(node.value)
        if isinstance(node, ast.Name):
            if node.id in self.symbols:
                return self.symbols[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            if node.id in FUNCTIONS:
                raise _Reject(f"function {node.id!r} must be called with one argument")
            raise _Reject(f"unknown name {node.id!r} (allowed: "
                          f"{', '.join(list(self.symbols) + list(CONSTANTS))})")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.UAdd):
                return self.build(node.operand, depth + 1)
            if isinstance(node.op, ast.USub):
                return _check_number(sp.Mul(sp.Integer(-1), self.build(node.operand, depth + 1)))
            raise _Reject(f"operator {_OP_NAMES.get(type(node.op), type(node.op).__name__)!r} "
                          "is not allowed")
        if isinstance(node, ast.BinOp):
            return self._binop(node, depth)
        if isinstance(node, ast.Call):
            return self._call(node, depth)
        hint = _NODE_HINTS.get(type(node), f"{type(node).__name__} is not allowed")
        raise _Reject(hint)

    @staticmethod
    def _constant(v) -> sp.Expr:
        if isinstance(v, bool) or v is None or v is Ellipsis:
            raise _Reject(f"the constant {v!r} is not allowed")
        if isinstance(v, (str, bytes)):
            raise _Reject("strings are not allowed")
        if isinstance(v, complex):
            raise _Reject("complex numbers are not allowed")
        if isinstance(v, int):
            if v.bit_length() > MAX_BITS:
                raise _Reject(f"a number is too large (more than {MAX_BITS} bits)")
            return sp.Integer(v)
        if isinstance(v, float):
            if not math.isfinite(v) or abs(v) > MAX_FLOAT:
                raise _Reject(f"the number literal is not a finite double of magnitude <= "
                              f"{MAX_FLOAT:g}")
            return sp.Rational(v)      # the exact (binary) value of the double: see module doc
        raise _Reject(f"the constant {v!r} is not allowed")

    def _binop(self, node: ast.BinOp, depth: int) -> sp.Expr:
        op = type(node.op)
        if op in (ast.Add, ast.Sub, ast.Mult, ast.Div):
            additive = op in (ast.Add, ast.Sub)
            group = (ast.Add, ast.Sub) if additive else (ast.Mult, ast.Div)
            # flatten the left spine of a chain of the same precedence (iteratively)
            items = []
            cur = node
            while isinstance(cur, ast.BinOp) and isinstance(cur.op, group):
                items.append((type(cur.op), cur.right))
                cur = cur.left
            first = self.build(cur, depth + 1)
            terms = [first]
            for o, r in reversed(items):
                x = self.build(r, depth + 1)
                if o is ast.Sub:
                    x = sp.Mul(sp.Integer(-1), x)
                elif o is ast.Div:
                    x = sp.Pow(x, sp.Integer(-1))
                terms.append(_check_number(x))
            return _check_number(sp.Add(*terms) if additive else sp.Mul(*terms))
        if op is ast.Pow:
            base = self.build(node.left, depth + 1)
            ex = self.build(node.right, depth + 1)
            self._check_exponent(ex)
            r = sp.Pow(base, ex)
            if isinstance(r, sp.Pow):
                self._check_exponent(r.exp)   # (t**64)**64 is combined to t**4096
            return _check_number(r)
        raise _Reject(f"operator {_OP_NAMES.get(op, op.__name__)!r} is not allowed")

    @staticmethod
    def _check_exponent(ex: sp.Expr) -> None:
        if ex.is_Number and not (abs(ex) <= MAX_POWER):
            txt = str(ex)
            txt = txt if len(txt) <= 24 else f"{txt[:12]}...({len(txt)} digits)"
            raise _Reject(f"exponent {txt} is too large (|exponent| <= {MAX_POWER})")

    def _call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            if isinstance(node.func, ast.Attribute):
                raise _Reject("attribute access is not allowed")
            raise _Reject("only calls of the named functions are allowed")
        name = node.func.id
        if name not in FUNCTIONS:
            raise _Reject(f"function {name!r} is not allowed (allowed: {', '.join(FUNCTIONS)})")
        if node.keywords:
            raise _Reject(f"{name}() takes no keyword arguments")
        if len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise _Reject(f"{name}() takes exactly one argument, got {len(node.args)}")
        arg = self.build(node.args[0], depth + 1)
        return _check_number(FUNCTIONS[name](arg))


def parse_expression(text: str, *, field: str, variables=("t",)) -> sp.Expr:
    """Parse an untrusted expression into a SymPy expression, without evaluating any code.

    Parameters
    ----------
    text : str
        E.g. ``"0.5*sin(2*pi*t) + t^2"`` (``^`` means ``**``).
    field : str
        Dotted name of the input, used in the error (e.g. ``"trajectory.q_d[0]"``).
    variables : sequence of str
        The allowed free symbols; ``"t"`` is :data:`T` (real), other names become real symbols.

    Returns
    -------
    sympy.Expr
        Built node by node from the whitelisted AST (see the module docstring).

    Raises
    ------
    rctc.errors.InputError
        Naming ``field``, for anything outside the grammar or the size limits.
    """
    variables = tuple(variables)
    expected = _expected(variables)
    if not isinstance(text, str):
        raise InputError(field, expected, text, hint="the expression must be a string")
    if len(text) > MAX_LENGTH:
        raise InputError(field, expected, _shown(text),
                         hint=f"the expression is too long (at most {MAX_LENGTH} characters)")
    if not text.strip():
        raise InputError(field, expected, text, hint="the expression is empty")
    src = text.replace("^", "**")
    try:
        tree = ast.parse(src.strip(), mode="eval")
    except (SyntaxError, ValueError, MemoryError, RecursionError) as exc:
        msg = getattr(exc, "msg", None) or str(exc) or type(exc).__name__
        raise InputError(field, expected, _shown(text), hint=f"not valid syntax ({msg})") from None
    symbols = {v: (T if v == "t" else sp.Symbol(v, real=True)) for v in variables}
    try:
        expr = _Builder(symbols).build(tree.body, 0)
        if not isinstance(expr, sp.Expr):
            raise _Reject("not an expression")
        if not expr.free_symbols:  # a constant: a finite real number (bounded in arb, not N())
            _check_constant(expr)
    except _Reject as r:
        raise InputError(field, expected, _shown(text), hint=r.hint) from None
    except RecursionError:
        raise InputError(field, expected, _shown(text),
                         hint="the expression is nested too deeply") from None
    return expr


# ----------------------------------------------------------------------------------------------
# Rigorous enclosure with python-flint arb
class UnsupportedExpression(Exception):
    """:func:`enclose` met a SymPy node it has no rigorous rule for (e.g. a non-whitelisted
    function); callers treat the expression as not provably finite."""


def arb_interval(lo, hi):
    """The arb ball containing the real interval ``[lo, hi]`` (float or arb endpoints)."""
    from flint import arb
    a = lo if isinstance(lo, arb) else arb(lo)
    b = hi if isinstance(hi, arb) else arb(hi)
    return a.union(b)


def _arb_const(x, arb):
    if x.is_Integer:
        return arb(int(x))
    if x.is_Rational:
        return arb(int(x.p)) / arb(int(x.q))
    if x.is_Float:
        sign, man, exp, _bc = x._mpf_
        if man == 0:
            return arb(0)
        v = arb(int(man)) * arb(2) ** int(exp)   # exact: man * 2**exp (power of two)
        return -v if sign else v
    raise UnsupportedExpression(f"number {x!r}")


def _pow_int(x, k: int, arb):
    """``x**k`` for an integer k, from the endpoints of |x| (tight: no dependency blow-up of
    repeated ball squaring; arb's ``**`` goes through exp/log, NaN for balls holding 0)."""
    if k == 0:
        return arb(1)
    if k < 0:
        return arb(1) / _pow_int(x, -k, arb)   # not finite if x holds 0
    if not x.is_finite():
        return arb("nan")
    positive, negative = bool(x > 0), bool(x < 0)
    hi = _point_pow(x.abs_upper(), k, arb)
    lo = _point_pow(x.abs_lower(), k, arb) if (positive or negative) else arb(0)
    mag = lo.union(hi)               # contains |x|**k for every x in the ball
    if k % 2 == 0 or positive:
        return mag
    if negative:
        return -mag
    return (-hi).union(hi)


def _point_pow(a, k: int, arb):
    y, b = arb(1), a
    while k:
        if k & 1:
            y = y * b
        k >>= 1
        if k:
            b = b * b
    return y


def _enclose(e, tb, memo, arb):
    r = memo.get(e)
    if r is not None:
        return r
    if e is T or e.is_Symbol:
        if e != T:
            raise UnsupportedExpression(f"symbol {e}")
        r = tb
    elif e.is_Number:
        if e is sp.nan or e.is_infinite:
            return arb("nan")
        r = _arb_const(e, arb)
    elif e is sp.pi:
        r = arb.pi()
    elif e is sp.E:
        r = arb(1).exp()
    elif e.is_Add:
        r = arb(0)
        for a in e.args:
            r = r + _enclose(a, tb, memo, arb)
    elif e.is_Mul:
        r = arb(1)
        for a in e.args:
            r = r * _enclose(a, tb, memo, arb)
    elif e.is_Pow:
        b, x = e.args
        bb = _enclose(b, tb, memo, arb)
        if x.is_Integer:
            r = _pow_int(bb, int(x), arb)
        elif x == sp.Rational(1, 2):
            r = bb.sqrt()
        elif x == sp.Rational(-1, 2):
            r = arb(1) / bb.sqrt()
        elif b is sp.E:
            r = _enclose(x, tb, memo, arb).exp()
        else:  # b**x = exp(x log b): needs b > 0 (log gives NaN otherwise)
            r = (_enclose(x, tb, memo, arb) * bb.log()).exp()
    elif isinstance(e, sp.exp):
        r = _enclose(e.args[0], tb, memo, arb).exp()
    elif isinstance(e, sp.log) and len(e.args) == 1:
        r = _enclose(e.args[0], tb, memo, arb).log()
    elif isinstance(e, sp.Abs):
        r = abs(_enclose(e.args[0], tb, memo, arb))
    elif isinstance(e, sp.sign):
        a = _enclose(e.args[0], tb, memo, arb)
        r = arb(1) if a > 0 else arb(-1) if a < 0 else arb(0, 1)
    elif isinstance(e, sp.DiracDelta):
        if len(e.args) != 1:
            raise UnsupportedExpression(str(e))
        a = _enclose(e.args[0], tb, memo, arb)
        r = arb(0) if (a > 0 or a < 0) else arb("nan")
    elif isinstance(e, sp.Heaviside):
        a = _enclose(e.args[0], tb, memo, arb)
        r = arb(1) if a > 0 else arb(0) if a < 0 else arb(0.5, 0.5)
    elif isinstance(e, (sp.sin, sp.cos, sp.tan, sp.sinh, sp.cosh, sp.tanh, sp.asin, sp.acos,
                        sp.atan, sp.sec, sp.csc, sp.cot)):
        a = _enclose(e.args[0], tb, memo, arb)
        name = type(e).__name__
        if name == "sec":
            r = arb(1) / a.cos()
        elif name == "csc":
            r = arb(1) / a.sin()
        elif name == "cot":
            r = a.cos() / a.sin()
        else:
            r = getattr(a, name)()
    else:
        raise UnsupportedExpression(f"{type(e).__name__} in {e}")
    memo[e] = r
    return r


def enclose(expr: sp.Expr, lo, hi):
    """An arb ball containing ``expr(t)`` for every ``t`` in ``[lo, hi]`` (outward rounded).

    Not finite (``.is_finite()`` False) where the expression is undefined or unbounded on the
    interval (or the enclosure is too coarse there: bisect, see :func:`finite_on`).

    Raises
    ------
    UnsupportedExpression
        For a node with no rigorous rule (symbols other than :data:`T`, unknown functions).
    """
    from flint import arb
    if not isinstance(expr, sp.Basic):
        raise TypeError("enclose needs a SymPy expression (parse text with parse_expression)")
    return _enclose(expr, arb_interval(lo, hi), {}, arb)


def finite_on(expr: sp.Expr, lo: float, hi: float, *, max_depth: int = 12):
    """Prove ``expr`` finite on ``[lo, hi]`` by deterministic bisection.

    Returns ``(True, ball)`` with a ball enclosing ``expr`` on the whole interval when every piece
    of a bisection (at most ``max_depth`` levels) has a finite arb enclosure, else
    ``(False, t)`` with the midpoint ``t`` of the first piece (in increasing t) that stayed
    non-finite at the maximum depth.
    """
    from flint import arb
    if not isinstance(expr, sp.Basic):
        raise TypeError("finite_on needs a SymPy expression")
    lo, hi = float(lo), float(hi)
    stack = [(lo, hi, 0)]
    total = None
    while stack:
        a, b, d = stack.pop()
        v = _enclose(expr, arb_interval(a, b), {}, arb)
        if v.is_finite():
            total = v if total is None else total.union(v)
            continue
        if d >= max_depth:
            return False, 0.5 * (a + b)
        m = 0.5 * (a + b)
        stack.append((m, b, d + 1))
        stack.append((a, m, d + 1))
    return True, total
