"""The straight-line program back ends of rctc.model.program (FLOAT, IV, BALL, ARB, CasADi).

References: closed forms evaluated by SymPy at 50 digits (``evalf``), exact ranges of monotone
functions on boxes, and cross-checks between the back ends.  IV and BALL are search arithmetic
(round-to-nearest), so their enclosures are checked against sampled values; ARB is the only
outward-rounded back end: it must contain the exact value even where float evaluation is wrong.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from flint import arb

from rctc.model.planar import derive_dynamics
from rctc.model.program import (
    ARB,
    BALL,
    FLOAT,
    IV,
    Ball,
    Iv,
    UnsupportedExpression,
    arb_interval,
    casadi_backend,
    compile_program,
)

x, y, z = sp.symbols("x y z", real=True)
#: one expression using every hook: POW, RAT, FLT, PI, SIN, COS, EXP, SQRT and a division
F = (x ** 2 * sp.sin(y) + sp.exp(x) / (1 + y ** 2) + sp.sqrt(x) - sp.Rational(1, 3) * sp.cos(x * y)
     + sp.Float(0.25) * sp.pi * y ** 3)
PROG = compile_program([x, y], [F])
BOX = ((0.5, 1.5), (-1.0, 2.0))


def _samples(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(lo, hi, n) for lo, hi in BOX])
    corners = np.array([[a, b] for a in BOX[0] for b in BOX[1]])
    return np.vstack([pts, corners])


def _exact(px, py):
    return float(F.subs({x: sp.Float(px, 30), y: sp.Float(py, 30)}).evalf(50))


def test_float_matches_closed_form():
    pts = _samples(20)
    got = PROG.run(FLOAT, [pts[:, 0], pts[:, 1]])[0]
    want = [_exact(a, b) for a, b in pts]
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_interval_back_ends_enclose_samples():
    pts = _samples()
    vals = PROG.run(FLOAT, [pts[:, 0], pts[:, 1]])[0]
    lo, hi = float(vals.min()), float(vals.max())
    iv = PROG.run(IV, [Iv(np.array(a), np.array(b)) for a, b in BOX])[0]
    ball = PROG.run(BALL, [Ball(np.array(a), np.array(b)) for a, b in BOX])[0]
    ab = PROG.run(ARB, [arb_interval(a, b) for a, b in BOX])[0]
    for name, (e_lo, e_hi) in {"iv": (iv.lo, iv.hi), "ball": (ball.lo, ball.hi),
                               "arb": (float(ab.lower()), float(ab.upper()))}.items():
        assert e_lo <= lo + 1e-12 and e_hi >= hi - 1e-12, (name, e_lo, e_hi, lo, hi)
        assert e_hi - e_lo < 50 * (hi - lo), name  # an enclosure, not [-inf, inf]


def test_interval_of_monotone_function_is_exact():
    """``x^2 + y`` on ``[1, 2] x [0, 1]`` has the range ``[1, 5]``: IV (end points) attains it
    exactly.  Midpoint-radius arithmetic squares ``1.5 +- 0.5`` as ``2.25 +- 1.75 = [0.5, 4]``, so
    ARB and BALL (which mimics arb's propagation) give ``[0.5, 5]`` -- containing the range."""
    p = compile_program([x, y], [x ** 2 + y])
    iv = p.run(IV, [Iv(np.array(1.0), np.array(2.0)), Iv(np.array(0.0), np.array(1.0))])[0]
    assert (float(iv.lo), float(iv.hi)) == (1.0, 5.0)
    bl = p.run(BALL, [Ball(np.array(1.0), np.array(2.0)), Ball(np.array(0.0), np.array(1.0))])[0]
    assert (float(bl.lo), float(bl.hi)) == (0.5, 5.0)
    ab = p.run(ARB, [arb_interval(1.0, 2.0), arb_interval(0.0, 1.0)])[0]
    assert float(ab.lower()) <= 0.5 and float(ab.upper()) >= 5.0
    assert float(ab.lower()) > 0.5 - 1e-7 and float(ab.upper()) < 5.0 + 1e-7


def test_even_power_of_interval_straddling_zero_is_nonnegative():
    p = compile_program([x], [x ** 2])
    iv = p.run(IV, [Iv(np.array(-1.0), np.array(1.0))])[0]
    ball = p.run(BALL, [Ball(np.array(-1.0), np.array(1.0))])[0]
    ab = p.run(ARB, [arb_interval(-1.0, 1.0)])[0]
    assert (float(iv.lo), float(iv.hi)) == (0.0, 1.0)
    assert float(ball.lo) == 0.0 and float(ball.hi) == 1.0
    assert float(ab.lower()) >= 0.0 and ab.contains(1) and ab.contains(0)


def test_interval_cosine_includes_interior_extrema():
    p = compile_program([x], [sp.cos(x), sp.sin(x)])
    c, s = p.run(IV, [Iv(np.array(-0.1), np.array(3.3))])
    assert float(c.hi) == 1.0 and float(c.lo) == -1.0  # 0 and pi are inside
    assert float(s.hi) == 1.0 and float(s.lo) == pytest.approx(np.sin(3.3), rel=1e-12)  # < sin(-0.1)


def test_arb_is_right_where_float_cancellation_is_wrong():
    """``(x + y) z - y z`` at ``x = 1, y = 1e16, z = 1`` is exactly 1.  In float ``1 + 1e16``
    rounds to ``1e16`` and the result is 0 (wrong); the ARB ball must contain the exact 1."""
    p = compile_program([x, y, z], [(x + y) * z - y * z])
    assert p.run(FLOAT, [1.0, 1e16, 1.0])[0] == 0.0
    ab = p.run(ARB, [arb(1), arb(1e16), arb(1)])[0]
    assert ab.contains(1)
    assert float(ab.rad()) <= 4.0  # an honest enclosure at 53 bits, not an unbounded one


def test_arb_keeps_rationals_and_pi_exact():
    """``RAT(1, 3)`` is ``arb(1)/arb(3)`` and ``PI`` is ``arb.pi()``: ``x/3`` at ``x = 1`` and
    ``pi - x`` at ``x = float(pi)`` are balls around the true values, not float round-off."""
    p = compile_program([x], [sp.Rational(1, 3) * x, sp.pi - x])
    r, d = p.run(ARB, [arb(1)])[0], p.run(ARB, [arb(float(np.pi))])[1]
    assert (3 * r).contains(1) and 0 < float(r.rad()) < 1e-15  # 1/3 is no binary float
    exact = sp.pi.evalf(40) - sp.Float(float(np.pi), 40)  # 1.2246e-16
    assert float(d.lower()) <= float(exact) <= float(d.upper())
    assert p.run(FLOAT, [float(np.pi)])[1] == 0.0  # float: pi - pi = 0, off by 1.2e-16


def test_ball_and_arb_agree_at_points_with_float():
    pts = _samples(15, seed=4)
    f = PROG.run(FLOAT, [pts[:, 0], pts[:, 1]])[0]
    for (a, b), fv in zip(pts, f, strict=True):
        ab = PROG.run(ARB, [arb(a), arb(b)])[0]
        assert ab.contains(arb(_exact(a, b))) or abs(float(ab.mid()) - fv) < 1e-13
        assert abs(float(ab.mid()) - fv) <= 1e-13 * max(1.0, abs(fv))
        bl = PROG.run(BALL, [Ball(np.array(a)), Ball(np.array(b))])[0]
        assert float(bl.r) == 0.0 and float(bl.m) == pytest.approx(fv, rel=1e-14)
        ivp = PROG.run(IV, [Iv(np.array(a)), Iv(np.array(b))])[0]
        assert float(ivp.lo) == pytest.approx(fv, rel=1e-14) == float(ivp.hi)


def test_casadi_matches_float():
    sx, sy = ca.SX.sym("x"), ca.SX.sym("y")
    out = PROG.run(casadi_backend(), [sx, sy])[0]
    fn = ca.Function("f", [sx, sy], [out])
    for a, b in _samples(10, seed=2):
        assert float(fn(a, b)) == pytest.approx(PROG.run(FLOAT, [a, b])[0], rel=1e-13)


def test_mass_matrix_program_of_the_paper_arm():
    """``M_11 = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2)`` of the derived 2-link
    arm: FLOAT equals the closed form; ARB over a parameter box contains every sample."""
    sd = derive_dynamics(2)
    args = [sd.q[1], *sd.theta]
    p = compile_program(args, [sd.M[0, 0]])
    names = [str(s) for s in sd.theta]
    th = dict(zip(names, [10.0, 2.0, 1.1, 0.8, 1.1, 0.8, 0.0, 0.0, 10.0, 10.0, 30.0, 30.0, 9.81],
                  strict=True))
    for q2 in (-2.0, 0.0, 0.7, 3.0):
        closed = (th["I1"] + th["I2"] + th["m1"] * th["lc1"] ** 2
                  + th["m2"] * (th["l1"] ** 2 + th["lc2"] ** 2 + 2 * th["l1"] * th["lc2"]
                                * np.cos(q2)))
        assert p.run(FLOAT, [q2, *th.values()])[0] == pytest.approx(closed, rel=1e-14)
    lo = {k: 0.85 * v for k, v in th.items()}
    hi = {k: 1.15 * v for k, v in th.items()}
    ab = p.run(ARB, [arb_interval(-np.pi, np.pi)] + [arb_interval(lo[k], hi[k]) for k in names])[0]
    rng = np.random.default_rng(1)
    for _ in range(200):
        vals = [rng.uniform(lo[k], hi[k]) for k in names]
        v = p.run(FLOAT, [rng.uniform(-np.pi, np.pi), *vals])[0]
        assert float(ab.lower()) <= v <= float(ab.upper())


def test_zero_flags_only_symbolic_zeros():
    """Issue 10: only symbolic zeros may be skipped; the constant output 1 is an int but not zero."""
    p = compile_program([x], [sp.Integer(0), sp.Integer(1), x - x, x])
    assert p.zero == [True, False, True, False]
    assert p.run(FLOAT, [2.5]) == [0, 1, 0, 2.5]


def test_unsupported_function_is_refused():
    with pytest.raises(UnsupportedExpression):
        compile_program([x], [sp.tan(x)])
    with pytest.raises(UnsupportedExpression):
        compile_program([x], [x ** sp.Rational(1, 3)])
