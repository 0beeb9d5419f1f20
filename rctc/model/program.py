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

import functools
import math
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import sympy as sp
from sympy.core.sympify import _sympify

from rctc.model import vm as _vm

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
        self._code = None    # compiled on first use (Python's compile of a 2e5-line URDF program
        self._cache: dict = {}   # takes seconds, and the VM of rctc.model.vm does not need it)

    @classmethod
    def from_source(cls, src: str, n_inputs: int, zero, n_ops: int) -> "Program":
        """A program from generated source (``def _f(x0, ...): ... return [...]``), as written by
        :meth:`rctc.model.tape.Tape.program`; ``zero`` flags the symbolically zero outputs."""
        prog = cls.__new__(cls)
        prog._finish(src, int(n_inputs), zero, int(n_ops))
        return prog

    def function(self, backend: SimpleNamespace):
        """The program's function bound to ``backend``'s hooks (cached per back end, except for
        recording back ends of rctc.model.tape, which are used once).  For tape programs on the
        FLOAT, BALL and RIV back ends this is the compiled interpreter of :mod:`rctc.model.vm`
        (bitwise the same results; ``RCTC_VM=0`` switches it off)."""
        if not getattr(backend, "nocache", False):
            key = ("vm", backend.name)
            f = self._cache.get(key)
            if f is None:
                f = _vm.vm_function(self, backend) or self._python_function(backend)
                self._cache[key] = f
            return f
        return self._python_function(backend)

    def _python_function(self, backend: SimpleNamespace):
        """The generated Python function bound to ``backend``'s hooks."""
        nocache = getattr(backend, "nocache", False)
        f = None if nocache else self._cache.get(backend.name)
        if f is None:
            # the only exec in rctc: self._code was compiled from source this module (or
            # rctc.model.tape) generated from SymPy nodes / recorded operations, never from text
            # given by a user (tests/test_expr.py allowlists it)
            ns = dict(backend.hooks)
            if self._code is None:
                self._code = compile(self.source, "<rctc generated program>", "exec")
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


def _pow_by_squaring(x, k: int, square):
    """``x ** k`` (integer ``k >= 1``) by repeated squaring with ``square(b)`` for ``b * b`` (the
    same products in the same order for every back end)."""
    y, b, kk = None, x, k
    while kk:
        if kk & 1:
            y = b if y is None else y * b
        kk >>= 1
        if kk:
            b = square(b)
    return y


def _bpow(x, k):
    if not isinstance(x, Ball):
        return x ** k
    y = _pow_by_squaring(x, k, lambda b: b * b)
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


# ----------------------------------------------------------------------------------------------
# Vectorised NumPy intervals, outward rounded (rigorous; the batched re-evaluation of a partition)
# ----------------------------------------------------------------------------------------------
def _rdn(x):
    return np.nextafter(x, -np.inf)


def _rup(x):
    return np.nextafter(x, np.inf)


_EXACT_INT = 2 ** 53
_NX, _NINF, _PINF = np.nextafter, -np.inf, np.inf


class RIv:
    """Vectorised closed intervals ``[lo, hi]`` over NumPy float arrays, every operation rounded
    outward: a rigorous enclosure of each real result, element by element.

    Why it is rigorous: NumPy's ``+ - * /`` and ``sqrt`` are IEEE 754 operations, correctly
    rounded to nearest, so the exact result ``t`` of one operation on floats lies within half an
    ulp of the computed ``y``, hence in ``[nextafter(y, -inf), nextafter(y, +inf)]`` (also for
    subnormals; an overflow to +-inf is still a bound).  Each end point below is one such
    operation on end points (or a min / max of several, and ``nextafter`` is monotone), moved one
    ulp outward.  Python ints with ``|k| <= 2^53`` and floats (NumPy arrays of floats included) are
    exact operands; larger ints are enclosed.  ``sin`` / ``cos`` / rational constants use no libm
    (see :func:`_rsin`).  A NaN end point (e.g. ``0 * inf``, ``sqrt`` of an interval reaching below
    0) propagates; callers treat a non-finite result as "no bound".  No hidden state: the same
    inputs give the same bits on every IEEE machine (no libm, no FMA contraction in NumPy ufuncs).
    """

    __slots__ = ("lo", "hi")
    __array_ufunc__ = None      # numpy arrays on the left defer to RIv

    def __init__(self, lo, hi=None):
        self.lo = lo
        self.hi = lo if hi is None else hi

    @staticmethod
    def _exact(o):
        """``o`` as (lo, hi) of an exact operand, or None if it is not a number / array."""
        if isinstance(o, bool):
            return None
        if isinstance(o, int):
            if abs(o) <= _EXACT_INT:
                return float(o), float(o)
            f = float(o)
            return float(_rdn(f)), float(_rup(f))
        if isinstance(o, (float, np.floating)):
            return o, o
        if isinstance(o, np.ndarray) and o.dtype.kind == "f":   # an int array could round: refused
            return o, o
        return None

    def __add__(self, o):
        if isinstance(o, RIv):   # the hot paths call nextafter directly (same operations as _rdn/_rup)
            return RIv(_NX(self.lo + o.lo, _NINF), _NX(self.hi + o.hi, _PINF))
        e = self._exact(o)
        if e is None:
            return NotImplemented
        if isinstance(o, (int, float)) and o == 0:
            return self
        return RIv(_rdn(self.lo + e[0]), _rup(self.hi + e[1]))

    __radd__ = __add__

    def __neg__(self):
        return RIv(-self.hi, -self.lo)

    def __sub__(self, o):
        if isinstance(o, RIv):
            return RIv(_rdn(self.lo - o.hi), _rup(self.hi - o.lo))
        e = self._exact(o)
        if e is None:
            return NotImplemented
        return RIv(_rdn(self.lo - e[1]), _rup(self.hi - e[0]))

    def __rsub__(self, o):
        e = self._exact(o)
        if e is None:
            return NotImplemented
        return RIv(_rdn(e[0] - self.hi), _rup(e[1] - self.lo))

    def __mul__(self, o):
        if isinstance(o, RIv):
            lo, hi = o.lo, o.hi
        else:
            e = self._exact(o)
            if e is None:
                return NotImplemented
            lo, hi = e
            if isinstance(o, (int, float)):
                if o == 1:
                    return self
                if o == -1:
                    return -self
        mn, mx = np.minimum, np.maximum
        if lo is hi:     # a thin operand: two products
            a, b = self.lo * lo, self.hi * lo
            return RIv(_NX(mn(a, b), _NINF), _NX(mx(a, b), _PINF))
        a, b, c, d = self.lo * lo, self.lo * hi, self.hi * lo, self.hi * hi
        return RIv(_NX(mn(mn(a, b), mn(c, d)), _NINF), _NX(mx(mx(a, b), mx(c, d)), _PINF))

    __rmul__ = __mul__

    def sqr(self):
        """``x^2`` (non-negative; tighter than ``x * x`` when the interval contains 0)."""
        alo, ahi = np.abs(self.lo), np.abs(self.hi)
        mig = np.where((self.lo > 0) | (self.hi < 0), np.minimum(alo, ahi), 0.0)
        mx = np.maximum(alo, ahi)
        return RIv(np.maximum(_rdn(mig * mig), 0.0), _rup(mx * mx))   # one IEEE product each

    def recip(self):
        """``1 / x``; ``[-inf, inf]`` where the interval contains 0 (or is NaN)."""
        ok = (self.lo > 0) | (self.hi < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = np.where(ok, _rdn(1.0 / self.hi), -np.inf)
            hi = np.where(ok, _rup(1.0 / self.lo), np.inf)
        return RIv(lo, hi)

    @staticmethod
    def _div(alo, ahi, blo, bhi):
        """``[alo, ahi] / [blo, bhi]``: where the divisor excludes 0 the hull of the four end point
        quotients (one IEEE division each, moved one ulp outward), else ``[-inf, inf]``."""
        ok = (blo > 0) | (bhi < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b, c, d = alo / blo, alo / bhi, ahi / blo, ahi / bhi
            lo = _rdn(np.minimum(np.minimum(a, b), np.minimum(c, d)))
            hi = _rup(np.maximum(np.maximum(a, b), np.maximum(c, d)))
        # NaN stays NaN (0/0 cannot occur where ok; inf/inf does and propagates)
        return RIv(np.where(ok, lo, -np.inf), np.where(ok, hi, np.inf))

    def __truediv__(self, o):
        if isinstance(o, RIv):
            return RIv._div(self.lo, self.hi, o.lo, o.hi)
        e = self._exact(o)
        if e is None:
            return NotImplemented
        return RIv._div(self.lo, self.hi, e[0], e[1])

    def __rtruediv__(self, o):
        e = self._exact(o)
        if e is None:
            return NotImplemented
        return RIv._div(e[0], e[1], self.lo, self.hi)

    def mag(self):
        """``max |x|`` over the interval (exact; NaN if an end point is NaN)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    @property
    def mid(self):
        return 0.5 * (self.lo + self.hi)


def _rthin(x):
    """``x`` (an exact operand or an interval) as an :class:`RIv`."""
    if isinstance(x, RIv):
        return x
    e = RIv._exact(x)
    return RIv(np.asarray(e[0], dtype=float), np.asarray(e[1], dtype=float))


def _rpow(x, k):
    """``x ** k`` for an integer ``k >= 1`` by repeated squaring (every product rounded outward;
    the even powers are squares, so non-negative)."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise UnsupportedExpression(f"POW with exponent {k!r} (the printers emit integers >= 1)")
    if not isinstance(x, RIv):
        x = _rthin(x)
    y = _pow_by_squaring(x, k, RIv.sqr)
    if k % 2 == 0:   # a product of squares: >= 0 (np.maximum keeps a NaN end point NaN)
        y = RIv(np.maximum(y.lo, 0.0), y.hi)
    return y


def _rsqrt(x):
    """``sqrt`` (correctly rounded in IEEE 754, one ulp outward); NaN where the interval reaches
    below 0, like arb (the square root is not defined there)."""
    x = _rthin(x)
    with np.errstate(invalid="ignore"):
        lo = np.where(x.lo >= 0, np.maximum(_rdn(np.sqrt(np.maximum(x.lo, 0.0))), 0.0), np.nan)
        hi = np.where(x.lo >= 0, _rup(np.sqrt(x.hi)), np.nan)
    return RIv(lo, hi)


@functools.lru_cache(maxsize=4096)
def _frac_iv(p: int, q: int):
    """The float interval enclosing ``p / q`` (Python's int true division is correctly rounded; a
    thin interval where the quotient is a double exactly).  Cached: a program evaluates the same
    constants on every call, and an RIv is never modified in place."""
    f = p / q
    if Fraction(f) == Fraction(p, q):
        return f
    return RIv(np.asarray(float(_rdn(f))), np.asarray(float(_rup(f))))


#: pi as a float interval: math.pi = 3.141592653589793115997963... < pi < nextafter(math.pi)
_PI_IV = RIv(np.asarray(math.pi), np.asarray(float(_rup(math.pi))))
_HALF_PI_IV = RIv(np.asarray(0.5 * math.pi), np.asarray(0.5 * float(_rup(math.pi))))   # exact halving
_TWO_PI_IV = RIv(np.asarray(2.0 * math.pi), np.asarray(2.0 * float(_rup(math.pi))))
#: |x| above which sin / cos of an interval is taken as [-1, 1] (argument reduction not attempted)
_TRIG_MAX = 2.0 ** 20


def _taylor_coeffs(odd: bool, n_terms: int):
    """Enclosures of ``(-1)^k / (2k + odd)!`` for ``k < n_terms`` (thin where exact)."""
    out = []
    for k in range(n_terms):
        f = math.factorial(2 * k + (1 if odd else 0))
        out.append(_rthin(_frac_iv((-1) ** k, f)))
    return out


def _upow(m, k: int):
    """An upper bound of ``m ** k`` for ``m >= 0`` (repeated squaring, every product rounded up;
    no libm ``pow``)."""
    y, b = None, m
    while k:
        if k & 1:
            y = b if y is None else _rup(y * b)
        k >>= 1
        if k:
            b = _rup(b * b)
    return y


#: 20! and 21! as doubles, exactly (2^18 times an odd part < 2^53; tests/test_riv.py checks it)
_FACT20, _FACT21 = float(math.factorial(20)), float(math.factorial(21))
_SIN_C = _taylor_coeffs(True, 10)    # r - r^3/3! + ... - r^19/19!; remainder |r|^21 / 21!
_COS_C = _taylor_coeffs(False, 10)   # 1 - r^2/2! + ... - r^18/18!; remainder |r|^20 / 20!


def _poly_r2(coeffs, r2):
    """Horner in ``r^2`` with interval coefficients (outward rounded)."""
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = acc * r2 + c
    return acc


def _sincos_point(x):
    """Rigorous enclosures of ``sin x`` and ``cos x`` for float arrays ``|x| <= _TRIG_MAX``.

    Argument reduction: ``k = round(2 x / pi)`` (any integer is valid), ``r = x - k pi/2`` in
    outward-rounded interval arithmetic with the interval ``pi/2`` (width 1 ulp), so
    ``r`` encloses the exact reduced argument; ``|r| <= pi/4 + 2^-30`` for ``|x| <= 2^20``.
    On ``r``: Taylor polynomials of sin (degree 19) and cos (degree 18) in interval arithmetic with
    the Lagrange remainder ``|r|^21/21!`` resp. ``|r|^20/20!`` (every derivative is bounded by 1)
    added as ``[-R, R]``.  Then ``sin x = (sin r, cos r, -sin r, -cos r)`` and
    ``cos x = (cos r, -sin r, -cos r, sin r)`` for ``k mod 4 = 0, 1, 2, 3``.  Only IEEE
    ``+ - * /`` are used (the remainder's powers by :func:`_upow`), so the result does not depend
    on the platform's libm.  The reduction's accuracy only affects the width: the Taylor bound
    with its remainder holds for every ``r``."""
    x = np.asarray(x, dtype=float)
    k = np.rint(x * (2.0 / math.pi))
    r = _rthin(x) - _HALF_PI_IV * k          # k is an exact float integer (|k| <= 2^21)
    r2 = r.sqr()
    rm = r.mag()
    s = r * _poly_r2(_SIN_C, r2)
    c = _poly_r2(_COS_C, r2)
    rm20 = _upow(rm, 20)
    rs = _rup(_rup(rm20 * rm) / _FACT21)
    rc = _rup(rm20 / _FACT20)
    s = RIv(_rdn(s.lo - rs), _rup(s.hi + rs))
    c = RIv(_rdn(c.lo - rc), _rup(c.hi + rc))
    q = np.mod(k, 4.0)
    sin_lo = np.select([q == 0, q == 1, q == 2], [s.lo, c.lo, -s.hi], -c.hi)
    sin_hi = np.select([q == 0, q == 1, q == 2], [s.hi, c.hi, -s.lo], -c.lo)
    cos_lo = np.select([q == 0, q == 1, q == 2], [c.lo, -s.hi, -c.hi], s.lo)
    cos_hi = np.select([q == 0, q == 1, q == 2], [c.hi, -s.lo, -c.lo], s.hi)
    return (np.maximum(sin_lo, -1.0), np.minimum(sin_hi, 1.0)), \
        (np.maximum(cos_lo, -1.0), np.minimum(cos_hi, 1.0))


def _may_contain(lo, hi, x0: RIv):
    """True where ``[lo, hi]`` may contain ``x0 + 2 pi j`` for an integer ``j`` (never False when
    it does: ``j`` ranges over ``[(lo - x0) / 2pi, (hi - x0) / 2pi]`` enclosed outward)."""
    a = (_rthin(lo) - x0) / _TWO_PI_IV
    b = (_rthin(hi) - x0) / _TWO_PI_IV
    return np.ceil(a.lo) <= b.hi


def _rtrig(x, which: int):
    """``sin`` (``which = 0``) or ``cos`` (``1``) of an interval: the hull of the rigorous end point
    values (:func:`_sincos_point`), ``+1`` / ``-1`` where a maximum / minimum may lie inside
    (:func:`_may_contain`), ``[-1, 1]`` for wide, huge or non-finite arguments."""
    x = _rthin(x)
    lo, hi = np.broadcast_arrays(np.asarray(x.lo, dtype=float), np.asarray(x.hi, dtype=float))
    bad = ~(np.isfinite(lo) & np.isfinite(hi)) | (np.abs(lo) > _TRIG_MAX) | (np.abs(hi) > _TRIG_MAX) \
        | (hi - lo >= 6.0)
    lo_s, hi_s = np.where(bad, 0.0, lo), np.where(bad, 0.0, hi)
    pa, pb = _sincos_point(lo_s)[which], _sincos_point(hi_s)[which]
    rlo, rhi = np.minimum(pa[0], pb[0]), np.maximum(pa[1], pb[1])
    if which == 0:
        at_max, at_min = _HALF_PI_IV, -_HALF_PI_IV
    else:
        at_max, at_min = RIv(np.asarray(0.0)), _PI_IV
    rhi = np.where(bad | _may_contain(lo_s, hi_s, at_max), 1.0, rhi)
    rlo = np.where(bad | _may_contain(lo_s, hi_s, at_min), -1.0, rlo)
    return RIv(rlo, rhi)


def _rsin(x):
    return _rtrig(x, 0)


def _rcos(x):
    return _rtrig(x, 1)


def _rexp(x):
    raise UnsupportedExpression("exp is not implemented in the rigorous NumPy interval back end "
                                "(the arb back end evaluates it)")


RIV = SimpleNamespace(name="riv", hooks=dict(
    SIN=_rsin, COS=_rcos, EXP=_rexp, SQRT=_rsqrt, POW=_rpow,
    RAT=_frac_iv, FLT=float, PI=_PI_IV))


_vm.register_types(RIv, Ball)   # the VM's kinds are these classes (it does not import this module)
