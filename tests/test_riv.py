"""rctc.model.program.RIV: the vectorised outward-rounded NumPy interval back end (the batched
rigorous pass of program-built models, rctc.bound.batch_code).

References: python-flint ``arb`` at 200 bits (a ball of radius ~2^-200 around the exact real value
of each operation on the float end points: it must lie inside the RIV interval), the float back end
at sampled points of wide boxes, closed forms (x^2 >= 0, sin = +-1 at pi/2 + k pi), and identity
(the same bits twice; one box at a time = all boxes at once).
"""
import math
from fractions import Fraction

import numpy as np
import pytest
from flint import arb, ctx

from rctc.bound import engine as B
from rctc.model import program as P
from rctc.model.program import ARB, FLOAT, IV, RIV, Iv, RIv, UnsupportedExpression
from rctc.problem.config import load_config


@pytest.fixture
def prec200():
    old = ctx.prec
    ctx.prec = 200
    yield
    ctx.prec = old


def _inside(iv_lo, iv_hi, ball) -> bool:
    """The whole arb ball lies in the float interval [iv_lo, iv_hi]."""
    return arb(float(iv_lo)) <= ball.lower() and ball.upper() <= arb(float(iv_hi))


def _inside_trig(iv_lo, iv_hi, ball) -> bool:
    """:func:`_inside` for a ball of a sin / cos value cut to [-1, 1] (where the value lies)."""
    lo, hi = ball.lower(), ball.upper()
    lo, hi = (arb(-1) if lo < -1 else lo), (arb(1) if hi > 1 else hi)
    return arb(float(iv_lo)) <= lo and hi <= arb(float(iv_hi))


def _rand_intervals(rng, N, scale=1.0):
    a = rng.standard_normal(N) * scale * 10.0 ** rng.integers(-3, 3, N)
    w = np.abs(rng.standard_normal(N)) * scale * 10.0 ** rng.integers(-12, 1, N)
    w[: N // 8] = 0.0                       # thin intervals
    return a, a + w


def _points(lo, hi, rng, k=3):
    """End points and a few interior floats of each interval: (k + 2, N)."""
    t = rng.uniform(0, 1, (k, len(lo)))
    return np.vstack([lo, hi, np.minimum(np.maximum(lo + t * (hi - lo), lo), hi)])


# ----------------------------------------------------------------------------------------------
# one operation at a time against arb at 200 bits
# ----------------------------------------------------------------------------------------------
_BINARY = {
    "add": (lambda x, y: x + y, lambda a, b: a + b),
    "sub": (lambda x, y: x - y, lambda a, b: a - b),
    "mul": (lambda x, y: x * y, lambda a, b: a * b),
    "div": (lambda x, y: x / y, lambda a, b: a / b),
}


@pytest.mark.parametrize("op", sorted(_BINARY))
def test_binary_operations_enclose_the_exact_results(op, prec200):
    rng = np.random.default_rng(hash(op) % 2 ** 32)
    N = 400
    alo, ahi = _rand_intervals(rng, N)
    blo, bhi = _rand_intervals(rng, N)
    riv_op, arb_op = _BINARY[op]
    r = riv_op(RIv(alo, ahi), RIv(blo, bhi))
    pa, pb = _points(alo, ahi, rng), _points(blo, bhi, rng)
    checked = 0
    for k in range(N):
        if op == "div" and blo[k] <= 0 <= bhi[k]:
            assert r.lo[k] == -np.inf and r.hi[k] == np.inf
            continue
        for x in pa[:, k]:
            for y in pb[:, k]:
                assert _inside(r.lo[k], r.hi[k], arb_op(arb(float(x)), arb(float(y)))), (op, k, x, y)
                checked += 1
    assert checked > 20 * N


@pytest.mark.parametrize("op", sorted(_BINARY))
def test_operations_with_exact_operands(op, prec200):
    """A float / int / array on either side is exact (ints beyond 2^53 are enclosed)."""
    rng = np.random.default_rng(7)
    lo, hi = _rand_intervals(rng, 50)
    x = RIv(lo, hi)
    riv_op, arb_op = _BINARY[op]
    for c in (0.1, -3, 2 ** 60 + 1, 0.5, 1, -1, 0):
        for left in (False, True):
            if op == "div" and (c == 0 and not left):
                continue
            r = riv_op(c, x) if left else riv_op(x, c)
            for k in range(50):
                if op == "div" and left and lo[k] <= 0 <= hi[k]:
                    continue
                for z in (lo[k], hi[k]):
                    ex = arb_op(arb(c), arb(float(z))) if left else arb_op(arb(float(z)), arb(c))
                    assert _inside(np.broadcast_to(r.lo, (50,))[k], np.broadcast_to(r.hi, (50,))[k], ex), \
                        (op, c, left, k)


def test_outward_rounding_is_what_makes_it_contain():
    """0.1 + 0.2 rounds above the exact sum of the two doubles: the round-to-nearest intervals
    (Iv, search only) miss it, RIV contains it; a width of a few ulps only."""
    exact = Fraction(0.1) + Fraction(0.2)
    plain = Iv(np.array([0.1]), np.array([0.1])) + Iv(np.array([0.2]), np.array([0.2]))
    assert Fraction(float(plain.lo[0])) > exact        # the naive interval is wrong
    r = RIv(np.array([0.1])) + RIv(np.array([0.2]))
    assert Fraction(float(r.lo[0])) <= exact <= Fraction(float(r.hi[0]))
    assert r.hi[0] - r.lo[0] <= 2 * np.spacing(0.3)
    # a product too: 0.1 * 0.1 is not a double
    q = RIv(np.array([0.1])) * RIv(np.array([0.1]))
    assert Fraction(float(q.lo[0])) <= Fraction(0.1) ** 2 <= Fraction(float(q.hi[0]))
    assert Fraction(float(q.lo[0])) < Fraction(float(q.hi[0]))


def test_square_power_sqrt_reciprocal(prec200):
    rng = np.random.default_rng(3)
    lo, hi = _rand_intervals(rng, 300)
    x = RIv(lo, hi)
    pts = _points(lo, hi, rng)
    sq = x.sqr()
    assert np.all(sq.lo >= 0)
    for k_pow in (1, 2, 3, 4, 5, 7, 8, 12):
        p = P._rpow(x, k_pow)
        if k_pow % 2 == 0:
            assert np.all(p.lo >= 0)
        for k in range(0, 300, 3):
            for z in pts[:, k]:
                assert _inside(p.lo[k], p.hi[k], arb(float(z)) ** k_pow), (k_pow, k)
                assert _inside(sq.lo[k], sq.hi[k], arb(float(z)) ** 2)
    # closed forms: a square of an interval containing 0 starts at 0, odd powers keep the sign
    assert RIv(np.array([-1.0]), np.array([2.0])).sqr().lo[0] == 0.0
    c = P._rpow(RIv(np.array([-2.0]), np.array([1.0])), 3)      # x * x^2 = [-2, 1] * [0, 4]
    assert -8.0 - 1e-14 < c.lo[0] <= -8.0 and 4.0 <= c.hi[0] < 4.0 + 1e-14
    for bad in (0, -1, 1.0, True):
        with pytest.raises(UnsupportedExpression):
            P._rpow(x, bad)
    pos_lo, pos_hi = np.abs(lo), np.abs(lo) + (hi - lo)
    s = P._rsqrt(RIv(pos_lo, pos_hi))
    for k in range(300):
        for z in (pos_lo[k], pos_hi[k]):
            assert _inside(s.lo[k], s.hi[k], arb(float(z)).sqrt())
    neg = P._rsqrt(RIv(np.array([-1e-300, 4.0]), np.array([1.0, 9.0])))
    assert np.isnan(neg.lo[0]) and np.isnan(neg.hi[0])       # undefined, like arb: NaN -> no bound
    assert 2.0 >= neg.lo[1] > 1.99 and 3.0 <= neg.hi[1] < 3.01
    r = (1 / RIv(np.array([2.0, -1.0, 0.0]), np.array([4.0, 1.0, 1.0])))
    assert (r.lo[0], r.hi[0]) == (np.nextafter(0.25, 0), np.nextafter(0.5, 1))   # one ulp outward
    assert r.lo[1] == -np.inf and r.hi[1] == np.inf and r.lo[2] == -np.inf


def test_rational_and_pi_constants(prec200):
    assert P._FACT20 == math.factorial(20) and P._FACT21 == math.factorial(21)
    assert P._frac_iv(1, 4) == 0.25                          # exact: a float
    for p_, q_ in ((1, 3), (-2, 7), (10 ** 30, 3), (1, 10 ** 20 + 1)):
        iv = P._frac_iv(p_, q_)
        assert _inside(iv.lo, iv.hi, arb(p_) / arb(q_))
        assert iv.lo < iv.hi
    pi = arb.pi()
    assert _inside(P._PI_IV.lo, P._PI_IV.hi, pi)
    assert _inside(P._HALF_PI_IV.lo, P._HALF_PI_IV.hi, pi / 2)
    assert _inside(P._TWO_PI_IV.lo, P._TWO_PI_IV.hi, 2 * pi)
    for c in P._SIN_C + P._COS_C:
        assert c.lo <= c.hi


# ----------------------------------------------------------------------------------------------
# sin / cos without libm
# ----------------------------------------------------------------------------------------------
def _hostile_points():
    pts = [0.0, -0.0, 5e-324, 1e-300, 1e-8, 0.5, 1.0, 2.0 ** 20, -(2.0 ** 20), 2.0 ** 20 - 0.5]
    for k in list(range(-40, 41)) + [1000, 12345, 333333, 667000, -667000]:
        x = float(arb(k) * arb.pi() / 2)      # the double nearest k pi/2
        pts += [x, np.nextafter(x, np.inf), np.nextafter(x, -np.inf)]
    return np.array([p for p in pts if abs(p) <= 2.0 ** 20])


@pytest.mark.parametrize("fn", ["sin", "cos"])
def test_sin_cos_at_hostile_points(fn, prec200):
    x = _hostile_points()
    r = (P._rsin if fn == "sin" else P._rcos)(RIv(x))
    for k, z in enumerate(x):
        ex = getattr(arb(float(z)), fn)()
        assert _inside_trig(r.lo[k], r.hi[k], ex), (fn, z)
        # tight: a few ulps, plus the reduction's k ulp(pi/2) for large |x|
        assert r.hi[k] - r.lo[k] <= 1e-15 * (1 + abs(z)), (fn, z, r.lo[k], r.hi[k])


@pytest.mark.parametrize("fn", ["sin", "cos"])
def test_sin_cos_of_intervals(fn, prec200):
    rng = np.random.default_rng(11)
    N = 600
    c = rng.uniform(-50, 50, N)
    c[:50] = rng.uniform(-2.0 ** 20, 2.0 ** 20, 50)
    w = 10.0 ** rng.uniform(-14, 1.2, N)
    w[:20] = 0.0
    lo, hi = c, c + w
    lo[-10:], hi[-10:] = -1.0, 6.5                        # wide: [-1, 1]
    r = (P._rsin if fn == "sin" else P._rcos)(RIv(lo, hi))
    assert np.all(r.lo >= -1) and np.all(r.hi <= 1)
    assert np.all(r.lo[-10:] == -1) and np.all(r.hi[-10:] == 1)
    pts = _points(lo, hi, rng, k=5)
    for k in range(N):
        for z in pts[:, k]:
            assert _inside_trig(r.lo[k], r.hi[k], getattr(arb(float(z)), fn)()), (fn, lo[k], hi[k], z)
    # the extremes: an interval around pi/2 (sin) / 0 (cos) reaches 1 exactly, not only its end points
    top = 0.5 * math.pi if fn == "sin" else 0.0
    t = (P._rsin if fn == "sin" else P._rcos)(RIv(np.array([top - 0.1]), np.array([top + 0.1])))
    assert t.hi[0] == 1.0 and t.lo[0] < math.cos(0.1) + 1e-15
    # huge or non-finite arguments: [-1, 1]
    h = (P._rsin if fn == "sin" else P._rcos)(RIv(np.array([2.0 ** 21, 0.0, np.nan]),
                                                  np.array([2.0 ** 21, np.inf, np.nan])))
    assert np.all(h.lo == -1) and np.all(h.hi == 1)


def test_trig_does_not_use_libm(monkeypatch):
    """sin / cos give the same bits with NumPy's sin / cos / power replaced by failures, and their
    source has no ``**`` (NumPy's power may call libm's pow)."""
    import inspect
    for f in (P._sincos_point, P._rtrig, P._upow, P._may_contain, P._poly_r2, P._rpow, P.RIv):
        src = inspect.getsource(f).split('"""')
        code = "".join(src[0::2])      # without docstrings
        assert "**" not in code and "np.sin" not in code and "np.cos" not in code, f
    x = RIv(*_rand_intervals(np.random.default_rng(2), 200))
    ref = P._rsin(x), P._rcos(x)
    monkeypatch.setattr(np, "sin", lambda *a, **k: 1 / 0)
    monkeypatch.setattr(np, "cos", lambda *a, **k: 1 / 0)
    monkeypatch.setattr(np, "power", lambda *a, **k: 1 / 0)
    again = P._rsin(x), P._rcos(x)
    for a, b in zip(ref, again, strict=True):
        assert a.lo.tobytes() == b.lo.tobytes() and a.hi.tobytes() == b.hi.tobytes()


# ----------------------------------------------------------------------------------------------
# generated programs (arm3, UR5)
# ----------------------------------------------------------------------------------------------
def _model(name):
    pb = load_config(f"rctc/examples/{name}.toml").problem
    mdl = B._build(B._structure_key(pb))
    ctx_ = B._Ctx(pb, mdl, B.compute_tube(pb))
    return mdl, ctx_


def _boxes(ctx_, rng, N, rel):
    c = rng.uniform(ctx_.lo0, ctx_.hi0, (N, len(ctx_.lo0)))
    w = (ctx_.hi0 - ctx_.lo0) * rel
    return c - 0.5 * w, c + 0.5 * w


def _check_program(prog, n_z, n_s, ctx_, rng, N=24, rel=0.05, exact_every=6):
    """RIV on boxes z (and sign intervals s) contains the float values at sampled points and, at
    a few of them, arb's values (at 200 bits: a ball of ~2^-150 around the exact value)."""
    lo, hi = _boxes(ctx_, rng, N, rel)
    s_lo = np.where(rng.uniform(size=(N, n_s)) < 0.5, -1.0, 1.0)
    s_hi = np.where(rng.uniform(size=(N, n_s)) < 0.3, 1.0, s_lo)
    Kv = ctx_.K
    args = [RIv(lo[:, j], hi[:, j]) for j in range(n_z)] + [RIv(s_lo[:, i], s_hi[:, i]) for i in range(n_s)] \
        + [RIv(np.asarray(float(k))) for k in Kv]
    out = prog.run(RIV, args)
    out = [(np.broadcast_to(np.asarray(o.lo if isinstance(o, RIv) else o, float), (N,)),
            np.broadcast_to(np.asarray(o.hi if isinstance(o, RIv) else o, float), (N,))) for o in out]
    t = rng.uniform(0, 1, (N, n_z))
    z = lo + t * (hi - lo)
    s = s_lo + np.round(rng.uniform(0, 1, (N, n_s))) * (s_hi - s_lo)
    fv = prog.run(FLOAT, [z[:, j] for j in range(n_z)] + [s[:, i] for i in range(n_s)] + list(Kv))
    n_fin = 0
    for (olo, ohi), v in zip(out, fv, strict=True):
        v = np.broadcast_to(np.asarray(v, float), (N,))
        fin = np.isfinite(olo) & np.isfinite(ohi)
        n_fin += int(fin.sum())
        assert np.all((olo[fin] <= v[fin]) & (v[fin] <= ohi[fin]))
    assert n_fin > 0.9 * N * len(out)
    for b in range(0, N, exact_every):   # arb at the same points
        av = prog.run(ARB, [arb(float(x)) for x in list(z[b]) + list(s[b]) + list(Kv)])
        for (olo, ohi), a in zip(out, av, strict=True):
            if np.isfinite(olo[b]) and np.isfinite(ohi[b]):
                assert _inside(olo[b], ohi[b], arb(a)), b
    return out


@pytest.mark.parametrize("name", ["arm3", pytest.param("ur5", marks=pytest.mark.slow)])
def test_program_enclosures_contain_float_and_arb_values(name, prec200):
    mdl, ctx_ = _model(name)
    rng = np.random.default_rng(21)
    for prog in (mdl.P_val, mdl.P_dq) + ((mdl.P_grad,) if name == "arm3" else ()):
        for rel in (0.0, 1e-3, 0.05):
            _check_program(prog, mdl.D, mdl.n, ctx_, rng, rel=rel)


def test_program_enclosure_is_as_tight_as_the_search_intervals():
    """On small boxes RIV is the (non-rigorous) Iv enclosure up to rounding: not a loose bound."""
    mdl, ctx_ = _model("arm3")
    rng = np.random.default_rng(4)
    N = 40
    lo, hi = _boxes(ctx_, rng, N, 1e-3)
    s = np.ones((N, mdl.n))
    K = [float(k) for k in ctx_.K]
    a = mdl.P_val.run(RIV, [RIv(lo[:, j], hi[:, j]) for j in range(mdl.D)]
                      + [RIv(s[:, i]) for i in range(mdl.n)] + [RIv(np.asarray(k)) for k in K])
    b = mdl.P_val.run(IV, [Iv(lo[:, j], hi[:, j]) for j in range(mdl.D)]
                      + [s[:, i] for i in range(mdl.n)] + K)
    for x, y in zip(a, b, strict=True):
        if isinstance(y, Iv):
            wr, wi = x.hi - x.lo, y.hi - y.lo
            assert np.all(wr >= wi * (1 - 1e-9))          # outward: never narrower...
            assert np.all(wr <= wi * (1 + 1e-6) + 1e-12 * (np.abs(y.lo) + np.abs(y.hi)))   # ...nor much wider


def test_same_bits_twice_and_independent_of_the_batch():
    mdl, ctx_ = _model("arm3")
    rng = np.random.default_rng(8)
    N = 30
    lo, hi = _boxes(ctx_, rng, N, 0.02)
    s = np.ones(mdl.n)
    K = [RIv(np.asarray(float(k))) for k in ctx_.K]

    def run(a, b):
        out = mdl.P_val.run(RIV, [RIv(a[:, j].copy(), b[:, j].copy()) for j in range(mdl.D)]
                            + [RIv(np.full(len(a), x)) for x in s] + K)
        return np.array([np.broadcast_to(o.lo, (len(a),)) for o in out]), \
            np.array([np.broadcast_to(o.hi, (len(a),)) for o in out])

    l1, h1 = run(lo, hi)
    l2, h2 = run(lo, hi)
    assert l1.tobytes() == l2.tobytes() and h1.tobytes() == h2.tobytes()
    for k in (0, 7, 29):
        lk, hk = run(lo[k:k + 1], hi[k:k + 1])
        assert lk[:, 0].tobytes() == l1[:, k].tobytes() and hk[:, 0].tobytes() == h1[:, k].tobytes()


def test_inexact_operands_are_refused():
    """Only exact operands mix with RIv: an int64 array above 2^53 (or any integer array / NumPy
    integer scalar) would be rounded silently by the float operation, so it raises."""
    x = RIv(np.array([1.0]), np.array([2.0]))
    for bad in (np.array([2 ** 60 + 1]), np.int64(3), "1"):
        with pytest.raises(TypeError):
            x + bad
        with pytest.raises(TypeError):
            x * bad


def test_exp_is_not_in_riv():
    with pytest.raises(UnsupportedExpression):
        RIV.hooks["EXP"](RIv(np.array([0.0])))
