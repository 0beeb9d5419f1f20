"""Private helpers for :mod:`rctc.bound.engine`: straight-line code generation from SymPy and the
arithmetic back ends it runs on.

One SymPy expression list is compiled (``sympy.cse`` + a small printer) into Python source that
only uses ``+ - * /``, integer powers and a few elementary functions, spelt as back-end hooks
(``SIN``, ``COS``, ``EXP``, ``SQRT``, ``POW``, ``RAT``, ``FLT``, ``PI``).  The same source then runs on

* NumPy floats (point evaluation, vectorised),
* :class:`Iv` — vectorised NumPy intervals (fast, **not** outward rounded: used only to *search*
  for a partition),
* python-flint ``arb`` balls (outward rounded: the only back end whose results may be reported as
  rigorous bounds),
* CasADi ``SX`` (for IPOPT).

Rationals are evaluated as ``arb(p) / arb(q)`` and ``pi`` as ``arb.pi()``, so the arb back end never
replaces a constant by a rounded float; floats that appear in the input are exact binary numbers and
are taken as they are.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import sympy as sp
from sympy.core.sympify import _sympify

__all__ = ["Program", "compile_program", "Iv", "FLOAT", "IV", "ARB", "casadi_backend", "arb_interval"]


# ----------------------------------------------------------------------------------------------
# Code generation
# ----------------------------------------------------------------------------------------------
class UnsupportedExpression(ValueError):
    """An expression uses a function the interval back ends do not implement."""


_FUNCS = {sp.sin: "SIN", sp.cos: "COS", sp.exp: "EXP"}


def _print(e, names: dict) -> str:
    if e in names:
        return names[e]
    if isinstance(e, sp.Integer):
        return f"({int(e)})"
    if isinstance(e, sp.Rational):
        return f"RAT({int(e.p)}, {int(e.q)})"
    if isinstance(e, sp.Float):
        return f"FLT({float(e)!r})"
    if e is sp.pi:
        return "PI"
    if e is sp.E:
        return "EXP(1)"
    if isinstance(e, sp.Symbol):
        raise UnsupportedExpression(f"unknown symbol {e}")
    if isinstance(e, sp.Add):
        return "(" + " + ".join(_print(a, names) for a in e.args) + ")"
    if isinstance(e, sp.Mul):
        args = list(e.args)
        if args and args[0] == -1:
            return "(-" + _print(sp.Mul(*args[1:]), names) + ")"
        return "(" + "*".join(_print(a, names) for a in args) + ")"
    if isinstance(e, sp.Pow):
        b, k = e.args
        if isinstance(k, sp.Integer):
            k = int(k)
            if k > 0:
                return f"POW({_print(b, names)}, {k})"
            return f"(1/POW({_print(b, names)}, {-k}))"
        if k == sp.Rational(1, 2):
            return f"SQRT({_print(b, names)})"
        if k == sp.Rational(-1, 2):
            return f"(1/SQRT({_print(b, names)}))"
        raise UnsupportedExpression(f"power {e}")
    for f, hook in _FUNCS.items():
        if isinstance(e, f):
            return f"{hook}({_print(e.args[0], names)})"
    raise UnsupportedExpression(f"{type(e).__name__}: {e}")


class Program:
    """Straight-line code for a list of expressions in given input symbols.

    ``program.run(backend, inputs)`` evaluates all outputs with the arithmetic of ``backend`` and
    returns a list.  Structural (symbolic) zeros are returned as the Python int ``0`` and listed in
    ``program.zero``; but ANY output that is an integer constant (e.g. a derivative equal to 1) is
    a Python int too, so callers must use ``program.zero`` — never the type of a value — to decide
    that an output may be skipped (issue 10: treating every int as zero made a bound unsound).
    """

    def __init__(self, inputs, prelude, outputs):
        inputs = list(inputs)
        names = {s: f"x{i}" for i, s in enumerate(inputs)}
        lines = []
        # prelude: (symbol, expression in earlier symbols), e.g. trajectory functions of t
        for j, (sym, expr) in enumerate(prelude):
            nm = f"p{j}"
            lines.append(f"    {nm} = {_print(expr, names)}")
            names[sym] = nm
        outputs = [_sympify(o) for o in outputs]   # strict: never parses a string
        nonzero = [k for k, o in enumerate(outputs) if o != 0]
        repl, red = sp.cse([outputs[k] for k in nonzero], symbols=sp.numbered_symbols("_c"))
        for j, (sym, expr) in enumerate(repl):
            nm = f"c{j}"
            lines.append(f"    {nm} = {_print(expr, names)}")
            names[sym] = nm
        outs = ["0"] * len(outputs)
        for k, r in zip(nonzero, red, strict=True):
            outs[k] = _print(r, names)
        src = ("def _f(" + ", ".join(f"x{i}" for i in range(len(inputs))) + "):\n"
               + "\n".join(lines) + ("\n" if lines else "")
               + "    return [" + ", ".join(outs) + "]\n")
        self._finish(src, len(inputs), [o == 0 for o in outputs], len(repl) + len(prelude))

    def _finish(self, src: str, n_inputs: int, zero, n_ops: int) -> None:
        self.source = src
        self.n_inputs = n_inputs
        self.n_outputs = len(zero)
        self.n_ops = n_ops
        #: True exactly for the outputs that are zero symbolically (the only ones callers may skip)
        self.zero = list(zero)
        self._code = compile(src, "<rctc generated program>", "exec")
        self._cache: dict = {}

    @classmethod
    def from_source(cls, src: str, n_inputs: int, zero, n_ops: int) -> "Program":
        """A program from generated source (``def _f(x0, ...): ... return [...]``), as written by
        :meth:`rctc.model.tape.Tape.program`; ``zero`` flags the symbolically zero outputs."""
        prog = cls.__new__(cls)
        prog._finish(src, int(n_inputs), zero, int(n_ops))
        return prog

    def function(self, backend: SimpleNamespace):
        """The program's function bound to ``backend``'s hooks (cached per back end, except for
        recording back ends of rctc.model.tape, which are used once)."""
        nocache = getattr(backend, "nocache", False)
        f = None if nocache else self._cache.get(backend.name)
        if f is None:
            # the only exec in rctc: self._code was compiled from source this module (or
            # rctc.model.tape) generated from SymPy nodes / recorded operations, never from text
            # given by a user (tests/test_expr.py allowlists it)
            ns = dict(backend.hooks)
            exec(self._code, ns)
            f = ns["_f"]
            if not nocache:
                self._cache[backend.name] = f
        return f

    def run(self, backend: SimpleNamespace, inputs):
        return self.function(backend)(*inputs)


def compile_program(inputs, outputs, prelude=()) -> Program:
    return Program(inputs, prelude, outputs)


# ----------------------------------------------------------------------------------------------
# NumPy float back end
# ----------------------------------------------------------------------------------------------
def _fpow(x, k):
    return x ** k


FLOAT = SimpleNamespace(name="float", hooks=dict(
    SIN=np.sin, COS=np.cos, EXP=np.exp, SQRT=np.sqrt, POW=_fpow,
    RAT=lambda p, q: p / q, FLT=float, PI=math.pi))


# ----------------------------------------------------------------------------------------------
# Vectorised NumPy intervals (search only: round-to-nearest, not outward rounded)
# ----------------------------------------------------------------------------------------------
class Iv:
    """Vectorised closed intervals ``[lo, hi]`` (NumPy arrays, broadcasting)."""

    __slots__ = ("lo", "hi")
    __array_priority__ = 1000

    def __init__(self, lo, hi=None):
        self.lo = lo
        self.hi = lo if hi is None else hi

    @staticmethod
    def _c(x):
        return x if isinstance(x, Iv) else Iv(x, x)

    def __add__(self, o):
        if isinstance(o, Iv):
            return Iv(self.lo + o.lo, self.hi + o.hi)
        return Iv(self.lo + o, self.hi + o)

    __radd__ = __add__

    def __neg__(self):
        return Iv(-self.hi, -self.lo)

    def __sub__(self, o):
        if isinstance(o, Iv):
            return Iv(self.lo - o.hi, self.hi - o.lo)
        return Iv(self.lo - o, self.hi - o)

    def __rsub__(self, o):
        return Iv(o - self.hi, o - self.lo)

    def __mul__(self, o):
        if isinstance(o, Iv):
            a, b, c, d = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            return Iv(np.minimum(np.minimum(a, b), np.minimum(c, d)),
                      np.maximum(np.maximum(a, b), np.maximum(c, d)))
        a, b = self.lo * o, self.hi * o
        return Iv(np.minimum(a, b), np.maximum(a, b))

    __rmul__ = __mul__

    def recip(self):
        bad = (self.lo <= 0) & (self.hi >= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = np.where(bad, -np.inf, 1.0 / self.hi)
            hi = np.where(bad, np.inf, 1.0 / self.lo)
        return Iv(lo, hi)

    def __truediv__(self, o):
        if isinstance(o, Iv):
            return self * o.recip()
        return self * (1.0 / o)

    def __rtruediv__(self, o):
        return self.recip() * o

    def mag(self):
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    @property
    def mid(self):
        return 0.5 * (self.lo + self.hi)


def _ipow(x, k):
    if not isinstance(x, Iv):
        return x ** k
    a, b = x.lo ** k, x.hi ** k
    if k % 2 == 1:
        return Iv(a, b)
    lo = np.where((x.lo <= 0) & (x.hi >= 0), 0.0, np.minimum(a, b))
    return Iv(lo, np.maximum(a, b))


_TWO_PI = 2 * math.pi


def _icos(x):
    if not isinstance(x, Iv):
        return np.cos(x)
    a, b = x.lo, x.hi
    ca, cb = np.cos(a), np.cos(b)
    lo, hi = np.minimum(ca, cb), np.maximum(ca, cb)
    has_max = _TWO_PI * np.ceil(a / _TWO_PI) <= b
    has_min = math.pi + _TWO_PI * np.ceil((a - math.pi) / _TWO_PI) <= b
    wide = (b - a) >= _TWO_PI
    hi = np.where(has_max | wide, 1.0, hi)
    lo = np.where(has_min | wide, -1.0, lo)
    return Iv(lo, hi)


def _isin(x):
    if not isinstance(x, Iv):
        return np.sin(x)
    return _icos(x - math.pi / 2)


def _iexp(x):
    if not isinstance(x, Iv):
        return np.exp(x)
    return Iv(np.exp(x.lo), np.exp(x.hi))


def _isqrt(x):
    if not isinstance(x, Iv):
        return np.sqrt(x)
    return Iv(np.sqrt(np.maximum(x.lo, 0.0)), np.sqrt(x.hi))


IV = SimpleNamespace(name="iv", hooks=dict(
    SIN=_isin, COS=_icos, EXP=_iexp, SQRT=_isqrt, POW=_ipow,
    RAT=lambda p, q: p / q, FLT=float, PI=math.pi))


# ----------------------------------------------------------------------------------------------
# python-flint arb back end (rigorous)
# ----------------------------------------------------------------------------------------------
def _arb_backend():
    from flint import arb

    def to_arb(x):
        return x if isinstance(x, arb) else arb(x)

    def pow_int(x, k):
        # arb ** int goes through exp/log (NaN for balls containing 0): multiply instead
        x = to_arb(x)
        y, b, kk = arb(1), x, k
        while kk:
            if kk & 1:
                y = y * b
            kk >>= 1
            if kk:
                b = b * b
        return y.nonnegative_part() if k % 2 == 0 else y

    return SimpleNamespace(name="arb", arb=arb, hooks=dict(
        SIN=lambda x: to_arb(x).sin(), COS=lambda x: to_arb(x).cos(), EXP=lambda x: to_arb(x).exp(),
        SQRT=lambda x: to_arb(x).sqrt(), POW=pow_int,
        RAT=lambda p, q: arb(p) / arb(q), FLT=lambda v: arb(v), PI=arb.pi()))


class _LazyArb:
    _b = None

    def __getattr__(self, item):
        if _LazyArb._b is None:
            _LazyArb._b = _arb_backend()
        return getattr(_LazyArb._b, item)


ARB = _LazyArb()


def arb_interval(lo: float, hi: float):
    """The arb ball containing the float interval ``[lo, hi]``."""
    from flint import arb
    if lo == hi:
        return arb(lo)
    return arb(lo).union(arb(hi))


def casadi_backend():
    import casadi as ca
    return SimpleNamespace(name="casadi", hooks=dict(
        SIN=ca.sin, COS=ca.cos, EXP=ca.exp, SQRT=ca.sqrt, POW=lambda x, k: x ** k,
        RAT=lambda p, q: p / q, FLT=float, PI=math.pi))


# ----------------------------------------------------------------------------------------------
# Vectorised NumPy balls (midpoint-radius, mimicking arb's propagation; search only)
# ----------------------------------------------------------------------------------------------
class Ball:
    """Vectorised midpoint-radius balls ``m ± r`` with the propagation rules of arb (no rounding
    control).  Constructed from end points like :class:`Iv`, so the search can use either; a
    search with balls finds partitions on which the (rigorous) arb re-evaluation is as tight as the
    search predicted."""

    __slots__ = ("m", "r")
    __array_priority__ = 1000

    def __init__(self, lo, hi=None):
        if hi is None:
            self.m, self.r = lo, 0.0 * np.asarray(lo)
        else:
            self.m, self.r = 0.5 * (lo + hi), 0.5 * (hi - lo)

    @classmethod
    def mr(cls, m, r):
        b = cls.__new__(cls)
        b.m, b.r = m, r
        return b

    @property
    def lo(self):
        return self.m - self.r

    @property
    def hi(self):
        return self.m + self.r

    def __add__(self, o):
        if isinstance(o, Ball):
            return Ball.mr(self.m + o.m, self.r + o.r)
        return Ball.mr(self.m + o, self.r)

    __radd__ = __add__

    def __neg__(self):
        return Ball.mr(-self.m, self.r)

    def __sub__(self, o):
        if isinstance(o, Ball):
            return Ball.mr(self.m - o.m, self.r + o.r)
        return Ball.mr(self.m - o, self.r)

    def __rsub__(self, o):
        return Ball.mr(o - self.m, self.r)

    def __mul__(self, o):
        if isinstance(o, Ball):
            return Ball.mr(self.m * o.m, np.abs(self.m) * o.r + np.abs(o.m) * self.r + self.r * o.r)
        return Ball.mr(self.m * o, self.r * np.abs(o))

    __rmul__ = __mul__

    def recip(self):
        a = np.abs(self.m) - self.r
        with np.errstate(divide="ignore", invalid="ignore"):
            bad = a <= 0
            m = np.where(bad, 0.0, 1.0 / self.m)
            r = np.where(bad, np.inf, self.r / (a * np.abs(self.m)))
        return Ball.mr(m, r)

    def __truediv__(self, o):
        if isinstance(o, Ball):
            return self * o.recip()
        return self * (1.0 / o)

    def __rtruediv__(self, o):
        return self.recip() * o

    def mag(self):
        return np.abs(self.m) + self.r

    @property
    def mid(self):
        return self.m


def _bpow(x, k):
    if not isinstance(x, Ball):
        return x ** k
    y, b, kk = None, x, k
    while kk:
        if kk & 1:
            y = b if y is None else y * b
        kk >>= 1
        if kk:
            b = b * b
    if k % 2 == 0:  # nonnegative part, as arb_nonnegative_part
        lo = y.m - y.r
        u = y.m + y.r
        neg = lo < 0
        y = Ball.mr(np.where(neg, 0.5 * u, y.m), np.where(neg, 0.5 * u, y.r))
    return y


def _bsin(x):
    if not isinstance(x, Ball):
        return np.sin(x)
    return Ball.mr(np.sin(x.m), np.minimum(x.r, 2.0))


def _bcos(x):
    if not isinstance(x, Ball):
        return np.cos(x)
    return Ball.mr(np.cos(x.m), np.minimum(x.r, 2.0))


def _bexp(x):
    if not isinstance(x, Ball):
        return np.exp(x)
    em = np.exp(x.m)
    return Ball.mr(em, em * np.expm1(x.r))


def _bsqrt(x):
    if not isinstance(x, Ball):
        return np.sqrt(x)
    lo = np.sqrt(np.maximum(x.m - x.r, 0.0))
    hi = np.sqrt(x.m + x.r)
    return Ball(lo, hi)


BALL = SimpleNamespace(name="ball", hooks=dict(
    SIN=_bsin, COS=_bcos, EXP=_bexp, SQRT=_bsqrt, POW=_bpow,
    RAT=lambda p, q: p / q, FLT=float, PI=math.pi))
