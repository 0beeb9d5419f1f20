"""rctc.bound.batch_code: the batched rigorous (RIV) evaluation of partition codes of
program-built models (URDF arms), wired into rctc.bound.engine._arb_code.

References: attained values |rho_i| at sampled points of the domain (engine._witness_point:
rho_numeric at the maximising linear parameters; every rigorous bound must be >= them); the arb
walker on the same code (``engine._RIGOROUS_BATCH = False``; both are upper bounds of the same
objective with the same partition, so they must be close); identity (the refined code
re-evaluates to the same bits; verify_partition = bound_mismatch; chunk size irrelevant).
"""
import numpy as np
import pytest
from flint import arb

from rctc.bound import batch_code as BC
from rctc.bound import engine as B
from rctc.errors import InputError, NumericalError
from rctc.problem.config import load_config
from rctc.problem.core import Problem


@pytest.fixture(scope="module")
def arm3():
    pb = load_config("rctc/examples/arm3.toml").problem
    mdl = B._build(B._structure_key(pb))
    ctx = B._Ctx(pb, mdl, B.compute_tube(pb))
    return pb, ctx


@pytest.fixture(scope="module")
def codes(arm3):
    """The search's cover codes (before any rigorous refinement) per objective, and sampled
    attained maxima."""
    _pb, ctx = arm3
    n = ctx.mdl.n
    rng = np.random.default_rng(0)
    zs = rng.uniform(ctx.lo0, ctx.hi0, (300, len(ctx.lo0)))
    out = {}
    for obj in range(n + 1):
        tree, best, _conv, _it, _nb = B._search(ctx, obj, 300, 0.01)
        _acc, code, _u = B._cover(tree)
        sampled = max(B._witness_point(ctx, z, obj)[0] for z in zs)
        out[obj] = (code, max(sampled, best))
    return out


def _eval(ctx, code, obj, batch, monkeypatch, **kw):
    monkeypatch.setattr(B, "_RIGOROUS_BATCH", batch)
    v, c, nb = B._arb_code(ctx, code, ctx.lo0, ctx.hi0, obj, **kw)
    return B._up(v), c, nb


def test_dispatch_program_models_only(arm3):
    _pb, ctx = arm3
    assert all(B._batch_supported(ctx, obj) for obj in range(ctx.mdl.n + 1))
    paper = Problem.paper()
    pctx = B._Ctx(paper, B._build(B._structure_key(paper)), B.compute_tube(paper))
    assert not B._batch_supported(pctx, 0)          # SymPy-built planar arms: the arb walker


def test_batch_bound_is_sound_and_close_to_the_arb_walker(arm3, codes, monkeypatch):
    _pb, ctx = arm3
    for obj, (code, sampled) in codes.items():
        vb, cb, nb = _eval(ctx, code, obj, True, monkeypatch)
        va, ca, na = _eval(ctx, code, obj, False, monkeypatch)
        assert vb >= sampled and va >= sampled, obj
        assert abs(vb / va - 1) < 0.01, (obj, vb, va)         # same partition, two rigorous arithmetics
        assert vb < 1.2 * sampled                             # and not a loose bound
        assert cb == ca or len(cb) <= len(code)               # verification mode: no refinement
        assert nb == na                                       # the same count of box evaluations


@pytest.mark.parametrize("obj", [1, 3])
def test_leaf_bounds_match_arb_box_by_box(arm3, obj):
    """Per box, RIV and arb bound the same enclosure formula: equal up to rounding on (nearly)
    thin boxes; on wide boxes RIV is tighter (an interval product / sin of an interval is the
    hull, a ball product or a ball's sine is wider) -- measured 1-25 % at 10 % boxes -- and
    never looser than arb beyond rounding."""
    _pb, ctx = arm3
    rng = np.random.default_rng(1)
    ev = BC.BatchEval(ctx, B.joint_programs(ctx.mdl, obj), obj, 7, lambda lo, hi: np.nan)
    aev = B._ArbEval(ctx, obj)
    c = rng.uniform(ctx.lo0, ctx.hi0, (20, len(ctx.lo0)))
    for rel in (0.0, 1e-6, 1e-4, 1e-2, 0.1):
        w = (ctx.hi0 - ctx.lo0) * rel
        lo, hi = np.maximum(c - w, ctx.lo0), np.minimum(c + w, ctx.hi0)
        vb, _ = ev.bounds(lo, hi)
        va = np.array([B._up(aev.bound(lo[k], hi[k], obj)) for k in range(len(lo))])
        assert np.all(np.isfinite(vb)) and ev.n_fallback == 0
        q = vb / va - 1
        assert np.all(q < 1e-11), rel
        if rel <= 1e-6:
            assert np.all(q > -1e-11), rel
        assert np.all(q > -(1e-11 + 3 * rel)), rel


def test_chunk_size_and_repetition_do_not_change_bits(arm3, codes):
    _pb, ctx = arm3
    obj = 0
    code = codes[obj][0]
    res = []
    for step in (1, 13, 100000):
        ev = BC.BatchEval(ctx, B.joint_programs(ctx.mdl, obj), obj, step, lambda lo, hi: np.nan)
        res.append(BC.batch_code(ev, code, ctx.lo0, ctx.hi0, target=0.0, max_boxes=len(code) + 200))
    assert res[0] == res[1] == res[2]


def test_refined_code_re_evaluates_to_the_same_bound(arm3, codes, monkeypatch):
    _pb, ctx = arm3
    for obj, (code, sampled) in codes.items():
        target = sampled * 1.003
        v1, c1, n1 = _eval(ctx, code, obj, True, monkeypatch, target=target, max_boxes=len(code) + 400)
        v0, _c0, _n0 = _eval(ctx, code, obj, True, monkeypatch)
        assert sampled <= v1 <= v0                            # refinement only keeps what helps
        assert n1 <= len(code) + 400
        v2, c2, _n2 = _eval(ctx, c1, obj, True, monkeypatch)
        assert v2 == v1 and c2 == c1
        v3, c3, n3 = _eval(ctx, code, obj, True, monkeypatch, target=target, max_boxes=len(code) + 400)
        assert (v3, c3, n3) == (v1, c1, n1)                   # deterministic
        # the arb walker on the refined code: the same partition, a close rigorous bound
        va, _ca, _na = _eval(ctx, c1, obj, False, monkeypatch)
        assert va >= sampled and abs(va / v1 - 1) < 0.01


def test_verify_partition_agrees_with_bound_mismatch(arm3):
    pb, _ctx = arm3
    res = B.bound_mismatch(pb, work_budget=400)
    ups, two = B.verify_partition(pb, res.partition, two_norm=True)
    assert ups.tolist() == [j.upper for j in res.per_joint]
    assert two == res.two_norm.upper


@pytest.mark.parametrize("bad, what", [
    ([], "truncated code"), ([0, -1], "truncated code"), ([-1, -1], "trailing tokens"),
    ([-2], -2), ([21], 21), ([0, -1, 99], 99)])
def test_bad_codes_raise_like_the_arb_walker(arm3, monkeypatch, bad, what):
    _pb, ctx = arm3
    for batch in (True, False):
        with pytest.raises(InputError) as ei:
            _eval(ctx, bad, 0, batch, monkeypatch)
        assert ei.value.field == "partition.code" and ei.value.received == what, batch


def test_too_deep_code_raises(arm3, monkeypatch):
    _pb, ctx = arm3
    deep = [1] * 2001 + [-1] * 2002
    for batch in (True, False):
        with pytest.raises(InputError) as ei:
            _eval(ctx, deep, 0, batch, monkeypatch)
        assert ei.value.field == "partition.code" and ei.value.received == 2001


def test_unprovable_faces_fall_back_to_the_box(arm3, codes, monkeypatch):
    """A face token is re-proved; where the proof fails the box is bounded: never below the truth."""
    _pb, ctx = arm3
    D = ctx.mdl.D
    obj = 0
    whole, _c, _n = _eval(ctx, [-1], obj, True, monkeypatch)
    for tok in range(D, 3 * D):
        v, c, _n = _eval(ctx, [tok, -1], obj, True, monkeypatch)
        va, ca, _na = _eval(ctx, [tok, -1], obj, False, monkeypatch)
        assert v >= codes[obj][1] and va >= codes[obj][1]
        if c == [-1]:            # not proved on the whole domain: exactly the whole box
            assert v == whole
    # a repeated dimension is never a valid face run
    v, c, _n = _eval(ctx, [D + 2, D + 3, -1], obj, True, monkeypatch)
    assert c == [-1] and v == whole


def test_non_finite_riv_bounds_use_arb(arm3, monkeypatch):
    _pb, ctx = arm3
    obj = 2
    calls = []

    def arb_bound(lo, hi):
        calls.append((lo.copy(), hi.copy()))
        return B._up(B._ArbEval(ctx, obj).bound(lo, hi, obj))

    ev = BC.BatchEval(ctx, B.joint_programs(ctx.mdl, obj), obj, 64, arb_bound)
    monkeypatch.setattr(ev, "_objective", lambda enc, N: np.full(N, np.nan))
    v, code, nb = BC.batch_code(ev, [0, -1, -1], ctx.lo0, ctx.hi0)
    assert len(calls) == 2 and ev.n_fallback == 2 and code == [0, -1, -1]
    va, _c, _n = _eval(ctx, [0, -1, -1], obj, False, monkeypatch)
    assert v == va       # one ulp above arb's upper end point of each leaf, the maximum of both
    # a NaN leaf is never dropped by the maximum
    nan_ev = BC.BatchEval(ctx, B.joint_programs(ctx.mdl, obj), obj, 64, lambda lo, hi: np.nan)
    monkeypatch.setattr(nan_ev, "_objective", lambda enc, N: np.where(np.arange(N) == 1, np.nan, 1.0))
    v, _code, _nb = BC.batch_code(nan_ev, [0, -1, -1], ctx.lo0, ctx.hi0)
    assert np.isnan(v)
    with pytest.raises(NumericalError):
        B._finite_or_fail("x", B._up(arb(v)))


def test_abort_is_checked(arm3, codes):
    _pb, ctx = arm3
    ev = BC.BatchEval(ctx, B.joint_programs(ctx.mdl, 0), 0, 64, lambda lo, hi: np.nan)

    class Stop(Exception):
        pass

    def stop():
        raise Stop

    with pytest.raises(Stop):
        BC.batch_code(ev, codes[0][0], ctx.lo0, ctx.hi0, abort_check=stop)
