"""Property tests (hypothesis) of the enclosures behind the rigorous bound (issue 10).

1. For random expressions built from ``+ - * /``, integer powers, ``sin``, ``cos``, ``exp``,
   ``sqrt`` and rational/float/pi constants, compiled once by :func:`rctc.model.program.compile_program`,
   every enclosure over a random box produced by the back ends ``IV`` and ``BALL`` (float search
   arithmetic, not outward rounded: a relative slack of 1e-9 is allowed) and ``ARB`` (outward
   rounded) contains the FLOAT value at random points of the box; for ``ARB`` the box ball must
   moreover overlap the arb ball of the point (both contain the exact value: no slack at all).
   This is the definition of an enclosure (Moore, Kearfott, Cloud 2009, ch. 5-6).
2. For random sub-boxes of the domain of the paper's setup with a non-zero initial error set (so
   that the tube is wide and dq depends on de), the arb bound of each per-joint objective
   ``_ArbEval.bound`` is >= |rho_i| + d_i at random points of the sub-box x the parameter box,
   evaluated by :func:`rctc.bound.rho_numeric` (the compiled model, not the generated code).
   This is the soundness property of paper eq. (26)'s bound; it fails if a constant gradient is
   dropped (issue 10, item 1).
"""
from __future__ import annotations

import math

import numpy as np
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rctc.bound import engine as B
from rctc.model.program import (
    ARB,
    BALL,
    FLOAT,
    IV,
    Ball,
    Iv,
    UnsupportedExpression,
    arb_interval,
    compile_program,
)
from rctc.problem.core import Gains, Problem

X = sp.symbols("x0:3", real=True)

_leaf = st.one_of(
    st.sampled_from(X),
    st.integers(-5, 5).map(sp.Integer),
    st.tuples(st.integers(-7, 7), st.integers(1, 6)).map(lambda pq: sp.Rational(*pq)),
    st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False).map(sp.Float),
    st.just(sp.pi),
)


def _div(ab):
    """``a / b``; SymPy raises ZeroDivisionError for a Float divided by the Float 0 (other zero
    divisors give zoo): such a draw is ``a`` instead.  Met once in a full CI run (session 7) and
    not when the file runs alone: derandomize does not pin every draw."""
    try:
        return ab[0] / ab[1]
    except ZeroDivisionError:
        return ab[0]


def _extend(children):
    return st.one_of(
        st.tuples(children, children).map(lambda ab: ab[0] + ab[1]),
        st.tuples(children, children).map(lambda ab: ab[0] - ab[1]),
        st.tuples(children, children).map(lambda ab: ab[0] * ab[1]),
        st.tuples(children, children).map(_div),
        st.tuples(children, st.integers(-2, 4)).map(lambda ak: ak[0] ** ak[1]),
        # evaluate=False: SymPy must not evaluate e.g. sin(exp(exp(20))) of a constant with mpmath
        # (astronomical precision); the back ends evaluate it instead
        children.map(lambda a: sp.sin(a, evaluate=False)),
        children.map(lambda a: sp.cos(a, evaluate=False)),
        children.map(lambda a: sp.exp(a / 4, evaluate=False)),
        children.map(lambda a: sp.Pow(a ** 2 + sp.Rational(1, 3), sp.Rational(1, 2), evaluate=False)),
    )


EXPRS = st.recursive(_leaf, _extend, max_leaves=8)


@st.composite
def boxes(draw):
    lo = np.array([draw(st.floats(-3.0, 3.0)) for _ in X])
    w = np.array([draw(st.one_of(st.just(0.0), st.floats(1e-6, 2.0))) for _ in X])
    return lo, lo + w


def _contains_float(lo, hi, v, slack):
    tol = slack * (1.0 + max(abs(lo), abs(hi), abs(v)))
    return lo - tol <= v <= hi + tol


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(exprs=st.lists(EXPRS, min_size=1, max_size=3), box=boxes(),
       fr=st.lists(st.floats(0.0, 1.0), min_size=3 * 4, max_size=3 * 4))
def test_backends_enclose_float_values(exprs, box, fr):
    from flint import arb
    try:
        prog = compile_program(list(X), exprs)
    except UnsupportedExpression:
        assume(False)
    lo, hi = box
    pts = lo + (hi - lo) * np.array(fr).reshape(4, 3)
    pts[0], pts[1] = lo, hi                           # the corners are points of the box too
    with np.errstate(all="ignore"):
        vals = prog.run(FLOAT, [pts[:, j] for j in range(3)])
        enc_iv = prog.run(IV, [Iv(np.array([lo[j]]), np.array([hi[j]])) for j in range(3)])
        enc_ball = prog.run(BALL, [Ball(np.array([lo[j]]), np.array([hi[j]])) for j in range(3)])
    enc_arb = prog.run(ARB, [arb_interval(float(lo[j]), float(hi[j])) for j in range(3)])
    for o, expr in enumerate(exprs):
        v = np.broadcast_to(np.asarray(vals[o], dtype=float), (4,))
        for p in range(4):
            if not math.isfinite(v[p]) or abs(v[p]) > 1e12:
                continue          # a float overflow / pole at the point: no float value to enclose
            # IV and BALL (the search arithmetic, not outward rounded)
            for enc in (enc_iv[o], enc_ball[o]):
                if isinstance(enc, (Iv, Ball)):
                    a, b = float(np.ravel(enc.lo)[0]), float(np.ravel(enc.hi)[0])
                else:
                    a = b = float(np.ravel(enc)[0])
                if math.isnan(a) or math.isnan(b):
                    continue      # 0*inf in non-rigorous float arithmetic: no claim (search only)
                assert _contains_float(a, b, v[p], 1e-9), (expr, lo, hi, pts[p], a, b, v[p])
            # ARB (rigorous): the ball contains the exact value, so it overlaps the point ball
            ea = arb(enc_arb[o])
            if not ea.is_finite():
                continue          # an unbounded enclosure contains everything
            pa = arb(prog.run(ARB, [arb(float(pts[p, j])) for j in range(3)])[o])
            assert ea.overlaps(pa), (expr, lo, hi, pts[p], ea, pa)
            assert _contains_float(float(ea.lower()), float(ea.upper()), v[p], 1e-12), (expr, ea, v[p])


# -- the per-joint objective of the paper's setup (and of issue 10's false certificate) ----------
def _setup(which):
    if which == "paper":
        # the paper's setup with a non-zero initial error (tube ~0.18 rad, ~0.6 rad/s); inertia
        # bounds as in tests/test_bound.py (rctc.lmi.inertia_bounds gives ~0.4775, 30.14)
        p = Problem.paper()
        prob = Problem(p.manipulator, p.box, p.trajectory, Gains(5.0, 3.0, 600.0), p.disturbance_bound,
                       [0.01, 0.005], [0.02, 0.01])
        mu = (0.4775, 30.15)
    else:
        # issue 10's "false-cert-d1": light distal link, off-centre Coulomb range, wide tube
        from test_bound import D1_INERTIA, FALSE_CERT_D1

        from rctc.problem.config import config_from_dict
        prob, mu = config_from_dict(FALSE_CERT_D1).problem, D1_INERTIA
    mdl = B._build(B._structure_key(prob))
    ctx = B._Ctx(prob, mdl, B.compute_tube(prob, mu))
    return prob, ctx, B._ArbEval(ctx)


SETUPS = {}


def _cached(which):
    if which not in SETUPS:
        SETUPS[which] = _setup(which)
    return SETUPS[which]


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(which=st.sampled_from(["paper", "d1"]),
       a=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
       w=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
       thin=st.lists(st.booleans(), min_size=7, max_size=7),
       seed=st.integers(0, 2 ** 31 - 1))
def test_arb_objective_bounds_rho_numeric(which, a, w, thin, seed):
    prob, ctx, ev = _cached(which)
    mdl = ctx.mdl
    n, D = mdl.n, mdl.D
    span = ctx.hi0 - ctx.lo0
    a = np.resize(np.array(a), D)
    # sub-boxes of all sizes; "thin" dimensions are (nearly) points, so that the width of the box
    # sits in a few dimensions and a dropped gradient there is not hidden by slack elsewhere
    w = np.resize(np.array(w), D) ** 3 * np.where(np.resize(np.array(thin), D), 1e-9, 1.0)
    lo = ctx.lo0 + span * a
    hi = np.minimum(lo + span * w, ctx.hi0)
    ups = [float(ev.bound(lo, hi, i).upper()) for i in range(n)]
    rng = np.random.default_rng(seed)
    m = 64
    z = lo + (hi - lo) * rng.uniform(size=(m, D))
    z[:8] = np.where(rng.random((8, D)) < 0.5, lo, hi)        # corners
    box = prob.box
    x = np.broadcast_to(box.center, (m, box.n_uncertain)).copy()
    for j in mdl.lin:
        x[:, j] = rng.choice([box.lo[j], box.hi[j]], size=m)   # the linear parameters at vertices
    for mm, j in enumerate(mdl.nl):
        x[:, j] = z[:, 1 + mm]
    nn = len(mdl.nl)
    t, e, de = z[:, 0], z[:, 1 + nn:1 + nn + n], z[:, 1 + nn + n:]
    rho = B.rho_numeric(prob, box.full(x), t, e, de)         # sigma = sign(dq)
    val = np.abs(rho) + prob.disturbance_bound                 # tau_d = d sign(rho)
    for i in range(n):
        assert val[:, i].max() <= ups[i] * (1 + 1e-12), (which, i, lo, hi, val[:, i].max(), ups[i])
