"""Joint-space trajectories a user means: rest-to-rest quintics and periodic sines, per joint.

Both are written as expression strings for :class:`rctc.problem.core.Trajectory` (which parses
them with the safe parser, differentiates them exactly and checks them rigorously).  Every number
becomes an **exact rational** in the string: a number the user wrote as ``0.3`` is taken as the
decimal ``3/10`` (``Fraction(repr(x))``), so the coefficients of the quintic and the frequencies
of the sines are exact, and the common period of a sine trajectory is an exact rational.

* :func:`quintic` -- ``q_i(t) = q0_i + (q1_i - q0_i) s^3 (10 - 15 s + 6 s^2)``,
  ``s = (t - t0) / (t1 - t0)``: position ``q0 -> q1`` with zero velocity and acceleration at
  both ends (the minimum-jerk rest-to-rest profile).  Not periodic.
* :func:`sine` -- ``q_i(t) = c_i + A_i sin(2 pi f_i t + phi_i)`` [rad, Hz, rad]; its common
  period is the least common multiple of the ``1/f_i`` (exact rationals); the trajectory is
  periodic on ``[t0, t0 + T]`` when ``T`` is exactly a binary float (e.g. 0.25, 0.5, 1, 2, 4 Hz
  mixed; ``0.3`` Hz has the period 10/3 s, which no float is: then the periodicity cannot be
  proved and :func:`sine` says so).
* :func:`joint_limit_problems` -- rigorous check that ``lower_i <= q_d,i(t) <= upper_i`` for every
  ``t`` in ``t_range`` (arb enclosures on a deterministic bisection; a violation is reported with
  the joint and a time at which the point value is proved outside).

References
----------
Flash and Hogan (1985), the minimum-jerk (quintic) point-to-point profile; Ahmed, Mary, Jasim,
Assumption 1 (eq. 6): a bounded desired trajectory with bounded derivatives.
"""
from __future__ import annotations

import math
from fractions import Fraction
from typing import Sequence

import sympy as sp

from rctc.errors import InputError

__all__ = ["exact", "rational_text", "quintic", "sine", "sine_period", "joint_limit_problems",
           "LIMIT_DEPTH", "LIMIT_PIECES"]

#: bisection depth and piece budget (per joint) of the rigorous joint-limit check (deterministic)
LIMIT_DEPTH = 18
LIMIT_PIECES = 4000


def exact(x, field: str) -> Fraction:
    """The exact rational a user means by ``x``: ints exactly, floats by their shortest decimal
    repr (``0.3 -> 3/10``); non-finite or non-numbers are an :class:`InputError` naming ``field``."""
    if isinstance(x, bool) or not isinstance(x, (int, float, Fraction)):
        raise InputError(field, "a finite number", x)
    if isinstance(x, float):
        if not math.isfinite(x):
            raise InputError(field, "a finite number", x)
        return Fraction(repr(x))
    return Fraction(x)


def rational_text(r: Fraction) -> str:
    """``r`` as text the safe parser reads back exactly: ``3``, ``(-3/10)``."""
    r = Fraction(r)
    if r.denominator == 1:
        return f"({r.numerator})" if r < 0 else str(r.numerator)
    return f"({r.numerator}/{r.denominator})"


def _per_joint(field: str, x, n: int) -> list[Fraction]:
    if isinstance(x, (list, tuple)):
        if len(x) != n:
            raise InputError(field, f"a number or {n} numbers (one per joint)", list(x))
        return [exact(v, f"{field}[{i}]") for i, v in enumerate(x)]
    return [exact(x, field)] * n


def _joints(q0, q1) -> int:
    for x in (q0, q1):
        if isinstance(x, (list, tuple)):
            return len(x)
    return 1


def quintic(q0, q1, t_range: Sequence[float], n: int | None = None) -> tuple[str, ...]:
    """Rest-to-rest quintic per joint from ``q0`` to ``q1`` [rad] on ``t_range = [t0, t1]`` [s].

    ``q0``, ``q1``: a number or one per joint (``n`` joints; default: the length of a list).
    Returns one expression string per joint (exact rational coefficients).
    """
    n = _joints(q0, q1) if n is None else n
    a = _per_joint("trajectory.q0", q0, n)
    b = _per_joint("trajectory.q1", q1, n)
    if not isinstance(t_range, (list, tuple)) or len(t_range) != 2:
        raise InputError("trajectory.t_range", "[t0, t1]", t_range)
    t0, t1 = (exact(x, f"trajectory.t_range[{j}]") for j, x in enumerate(t_range))
    if not t1 > t0:
        raise InputError("trajectory.t_range", "t0 < t1", list(t_range))
    s = f"((t - {rational_text(t0)})/{rational_text(t1 - t0)})" if t0 else f"(t/{rational_text(t1)})"
    out = []
    for qa, qb in zip(a, b, strict=True):
        if qa == qb:
            out.append(rational_text(qa))
            continue
        dq = qb - qa
        sign, mag = ("-", -dq) if dq < 0 else ("+", dq)
        scale = "" if mag == 1 else f"{rational_text(mag)}*"
        body = f"{scale}{s}**3*(10 - 15*{s} + 6*{s}**2)"
        out.append(f"{rational_text(qa)} {sign} {body}" if qa else (body if sign == "+" else f"-{body}"))
    return tuple(out)


def sine_period(frequency: Sequence[Fraction], amplitude: Sequence[Fraction]) -> Fraction | None:
    """The exact common period ``lcm(1/f_i)`` [s] of the moving joints (``f_i > 0``,
    ``A_i != 0``), or None when no joint moves."""
    periods = [1 / Fraction(f) for f, a in zip(frequency, amplitude, strict=True) if f != 0 and a != 0]
    if not periods:
        return None
    num = 0
    den = 0
    for p in periods:                      # lcm(a/b, c/d) = lcm(a, c) / gcd(b, d) (reduced)
        num = p.numerator if num == 0 else num * p.numerator // math.gcd(num, p.numerator)
        den = math.gcd(den, p.denominator)
    return Fraction(num, den)


def sine(center, amplitude, frequency, phase=0.0, *, n: int | None = None,
         t_range: Sequence[float] | None = None, periodic: bool = True):
    """Per-joint sines ``c_i + A_i sin(2 pi f_i t + phi_i)`` [rad, rad, Hz, rad].

    Each argument is a number or one per joint.  Returns ``(expressions, t_range, periodic)``:
    with ``periodic`` (default) ``t_range`` defaults to ``[0, T]`` with ``T`` the exact common
    period (:func:`sine_period`); a given ``t_range`` must span a whole number of periods, and
    ``T`` must be exactly representable as a binary float (else the periodicity could not be
    proved: :class:`InputError` naming ``trajectory.frequency``).  With ``periodic=False`` any
    ``t_range`` is accepted (and required).
    """
    if n is None:
        n = max([len(x) for x in (center, amplitude, frequency, phase) if isinstance(x, (list, tuple))]
                or [1])
    c = _per_joint("trajectory.center", center, n)
    amp = _per_joint("trajectory.amplitude", amplitude, n)
    f = _per_joint("trajectory.frequency", frequency, n)
    ph = _per_joint("trajectory.phase", phase, n)
    for i, fi in enumerate(f):
        if fi < 0:
            raise InputError(f"trajectory.frequency[{i}]", "a frequency >= 0 Hz", float(fi))
    exprs = []
    for ci, ai, fi, pi_ in zip(c, amp, f, ph, strict=True):
        if ai == 0:
            exprs.append(rational_text(ci))
            continue
        if fi == 0:                                   # a joint held at c + A sin(phi)
            exprs.append(f"{rational_text(ci)} + {rational_text(ai)}*sin({rational_text(pi_)})")
            continue
        arg = f"2*pi*{rational_text(fi)}*t" + (f" + {rational_text(pi_)}" if pi_ else "")
        head = f"{rational_text(ci)} + " if ci else ""
        exprs.append(f"{head}{rational_text(ai)}*sin({arg})")
    if not periodic:
        if t_range is None:
            raise InputError("trajectory.t_range", "[t0, t1] (required with periodic = false)", None)
        return tuple(exprs), (float(t_range[0]), float(t_range[1])), False
    T = sine_period(f, amp)
    if T is None:
        T = Fraction(1) if t_range is None else exact(t_range[1], "trajectory.t_range[1]") - \
            exact(t_range[0], "trajectory.t_range[0]")
    if Fraction(float(T)) != T:
        raise InputError("trajectory.frequency", "frequencies whose common period is exactly a binary "
                         "number of seconds (e.g. 0.25, 0.5, 1, 2 Hz)", [float(x) for x in f],
                         hint=f"the common period {T} s is not a binary float, so periodicity cannot be "
                              "proved; set periodic = false and give t_range")
    if t_range is None:
        return tuple(exprs), (0.0, float(T)), True
    if not isinstance(t_range, (list, tuple)) or len(t_range) != 2:
        raise InputError("trajectory.t_range", "[t0, t1]", t_range)
    t0, t1 = float(t_range[0]), float(t_range[1])
    span = Fraction(t1) - Fraction(t0)            # the exact span the periodicity proof uses
    k = span / T
    if span <= 0 or k.denominator != 1:
        raise InputError("trajectory.t_range", f"a whole number of periods T = {float(T)!r} s "
                         "(the common period of the joints' sines)", [t0, t1],
                         hint="omit t_range (default [0, T]) or set periodic = false")
    return tuple(exprs), (t0, t1), True


# ----------------------------------------------------------------------------------------------
def _outside(v, lo: float, hi: float) -> bool:
    """The arb ball ``v`` is proved (entirely) outside ``[lo, hi]``."""
    from flint import arb
    return bool(v > arb(hi) or v < arb(lo))


def _inside(v, lo: float, hi: float) -> bool:
    from flint import arb
    return bool(v.is_finite() and v >= arb(lo) and v <= arb(hi))


def _limit_search(e: sp.Expr, t0: float, t1: float, lo: float, hi: float):
    """``(status, t)``: ``("ok", None)`` proved inside on [t0, t1]; ``("outside", t)`` proved
    outside at the point ``t``; ``("unproved", t)`` neither at the depth / piece budget."""
    from rctc.expr import enclose
    stack = [(t0, t1, 0)]
    pieces = 0
    unproved = None
    while stack:
        a, b, d = stack.pop()
        pieces += 1
        v = enclose(e, a, b)
        if _inside(v, lo, hi):
            continue
        for tp in (a, b, 0.5 * (a + b)):
            if _outside(enclose(e, tp, tp), lo, hi):
                return "outside", tp
        m = 0.5 * (a + b)
        if d >= LIMIT_DEPTH or pieces >= LIMIT_PIECES or not (a < m < b):
            unproved = m if unproved is None else unproved
            if pieces >= LIMIT_PIECES:
                break
            continue
        stack.append((m, b, d + 1))
        stack.append((a, m, d + 1))
    return ("ok", None) if unproved is None else ("unproved", unproved)


def joint_limit_problems(q_d: Sequence[sp.Expr], t_range: Sequence[float], lower: Sequence[float],
                         upper: Sequence[float], joint_names: Sequence[str] | None = None,
                         texts: Sequence[str] | None = None) -> list[InputError]:
    """Every joint whose desired position leaves ``[lower_i, upper_i]`` on ``t_range`` (empty list
    when all stay inside, proved by arb enclosures on a bisection).

    A violation names the joint (index and name), a time ``t`` at which the point value is proved
    outside the limits, and its value.  A trajectory that cannot be proved inside within
    :data:`LIMIT_DEPTH` / :data:`LIMIT_PIECES` (e.g. one touching a limit exactly) is reported too:
    the check is rigorous, never sampled.  Infinite limits (continuous joints) are not checked.
    """
    from rctc.expr import UnsupportedExpression, enclose
    t0, t1 = float(t_range[0]), float(t_range[1])
    out = []
    for i, e in enumerate(q_d):
        lo, hi = float(lower[i]), float(upper[i])
        if not (math.isfinite(lo) or math.isfinite(hi)):
            continue
        lo = lo if math.isfinite(lo) else -1e300
        hi = hi if math.isfinite(hi) else 1e300
        name = f" ({joint_names[i]})" if joint_names is not None else ""
        shown = texts[i] if texts is not None else str(e)
        try:
            status, t = _limit_search(e, t0, t1, lo, hi)
        except UnsupportedExpression as exc:
            out.append(InputError(f"trajectory.q_d[{i}]", "an expression the joint-limit check can "
                                  "enclose", shown, hint=str(exc)))
            continue
        if status == "ok":
            continue
        val = float(enclose(e, t, t).mid())
        expected = f"joint {i + 1}{name} within its limits [{lo:.6g}, {hi:.6g}] rad on t_range"
        if status == "outside":
            hint = f"q_d = {val:.6g} rad at t = {t:.6g} s is outside the joint limits"
        else:
            hint = (f"could not prove q_d inside the joint limits near t = {t:.6g} s (q_d = {val:.6g}"
                    " rad: at or too close to a limit)")
        out.append(InputError(f"trajectory.q_d[{i}]", expected, shown, hint=hint))
    return out
