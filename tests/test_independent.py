"""Tests of the verifier's independent code path (rctc.certificate.independent,
rctc.certificate.independent_rho).

References used:
* the generator's recorded upper bounds U_i (rctc.bound.bound_mismatch) on the paper setup and the
  shipped light-payload example: an independent rigorous re-evaluation of the same partition must
  give >= U_i (up to outward-rounding noise) and, refined, <= U_i (1 + 1e-3);
* issue 10, item 1: at t = 0.43648, m1 = 13.50015, p2 = 8.03493, e = (2.00396, 1.31490),
  de = (7.02, 1.83935) the plant gives |rho_2| = 14.839 (+ d_2 = 1): any sound U_2 >= 15.83;
* a deliberately wrong model (m2's inertia contribution scaled by 0.8) injected into the generator
  gives a smaller recorded U that the independent re-check does not confirm;
* issue 10, item 2: paper arm, m1 in [9.5, 10.5], m2 = [6, 6]: lambda_max(M) at m1 = 10.5, m2 = 6,
  q2 = 0 from the closed-form 2x2 point-mass matrix (eq. 37 structure) is 36.882.
"""
from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _configs import FALSE_CERT_D1

from rctc.certificate import independent as ind
from rctc.certificate.independent_rho import partition_upper_bounds
from rctc.errors import InputError

TINY = 1e-9          # relative: outward rounding differences between two rigorous evaluators
REFINED = 1e-3       # relative: refined independent bound vs the recorded U (issue 10 acceptance)


def _bound(cfg, **kw):
    from rctc.bound.engine import bound_mismatch
    return bound_mismatch(cfg.problem, **kw)


@pytest.fixture(scope="module")
def paper_run():
    from rctc.problem.config import paper_config
    cfg = paper_config()
    return cfg.resolved, _bound(cfg)


@pytest.fixture(scope="module")
def light_run():
    from rctc.problem.config import load_config
    cfg = load_config("light-payload")
    return cfg.resolved, _bound(cfg)


@pytest.mark.parametrize("run", ["paper_run", "light_run"])
def test_recorded_partition_is_confirmed_independently(run, request):
    config, res = request.getfixturevalue(run)
    U = np.array([j.upper for j in res.per_joint])
    L = np.array([j.lower for j in res.per_joint])
    plain = partition_upper_bounds(config, res.partition, max_extra_boxes=0)
    got = np.array(plain["per_joint"])
    assert plain["refined"] == 0 and plain["two_norm"] is None
    assert np.all(got >= U * (1 - TINY)), (got, U)          # the same enclosure quality ...
    assert np.all(got >= L)                                  # ... and sound against the witnesses
    ref = partition_upper_bounds(config, res.partition, refine_to=U * (1 + REFINED))
    assert np.all(np.array(ref["per_joint"]) <= U * (1 + REFINED))
    assert np.all(np.array(ref["per_joint"]) >= L)
    # deterministic: the same input gives the same numbers
    assert partition_upper_bounds(config, res.partition, max_extra_boxes=0) == plain


def test_independent_module_imports_no_generator_code():
    """The re-check may not use rctc.model.planar, rctc.bound.engine, rctc.model.program or
    rctc.problem.core."""
    import rctc.certificate.independent_rho as mod
    forbidden = {"model", "bound", "_interval", "problem"}
    for path in (Path(mod.__file__), Path(ind.__file__)):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                name = (node.module or "").split(".")[-1]
                assert not (node.level >= 1 and name in forbidden), (path.name, node.module)
                assert not (node.module or "").startswith(tuple(f"rctc.{f}" for f in forbidden))
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith(tuple(f"rctc.{f}" for f in forbidden))
                               for a in node.names)
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "sympify":
                raise AssertionError(f"{path.name}: sympify of input")


_WRONG_MODEL = r"""
import dataclasses, functools, json, sys
import sympy as sp
import rctc.model.planar as model
orig = model.derive_dynamics

@functools.lru_cache(maxsize=None)
def wrong(n):
    sd = orig(n)
    m2 = sd.sym("m2")
    return dataclasses.replace(sd, M=sd.M.xreplace({m2: sp.Rational(4, 5) * m2}))

model.derive_dynamics = wrong
model._compiled.cache_clear()
import rctc.bound.engine as bound
bound._build.cache_clear()
bound._nlp.cache_clear()
from rctc.problem.config import paper_config
from rctc.certificate.independent_rho import partition_upper_bounds
cfg = paper_config()
res = bound.bound_mismatch(cfg.problem)
U = [j.upper for j in res.per_joint]
# evaluated in the patched process: the verifier must not be affected by rctc.model.planar
mine = partition_upper_bounds(cfg.resolved, res.partition, refine_to=[u * 1.001 for u in U])
json.dump({"U": U, "mine": mine["per_joint"], "config": cfg.resolved, "partition": res.partition},
          sys.stdout)
"""


def test_wrong_model_in_the_generator_is_caught(paper_run):
    """m2's inertia contribution scaled by 0.8 in rctc.model.planar: the generator confirms itself
    (its own witnesses come from the same wrong model) and records a smaller U; the independent
    re-check does not confirm it and reproduces the correct run's U instead."""
    out = subprocess.run([sys.executable, "-c", _WRONG_MODEL], capture_output=True, text=True,
                         timeout=600, cwd=str(Path(__file__).resolve().parents[1]))
    assert out.returncode == 0, out.stderr[-2000:]
    d = json.loads(out.stdout)
    U_wrong, mine = np.array(d["U"]), np.array(d["mine"])
    config, res = paper_run
    U_right = np.array([j.upper for j in res.per_joint])
    L_right = np.array([j.lower for j in res.per_joint])
    assert np.all(U_wrong < L_right)                     # the wrong generator under-estimates
    assert np.all(mine > U_wrong * (1 + REFINED))        # ... and verify does not confirm it
    assert np.all(mine >= L_right)                       # the independent value is sound
    np.testing.assert_allclose(mine, U_right, rtol=REFINED)
    # the correct run is confirmed (same tolerance)
    ok = partition_upper_bounds(config, res.partition, refine_to=U_right * (1 + REFINED))
    assert np.all(np.array(ok["per_joint"]) <= U_right * (1 + REFINED))


# issue 10 item 1, declared non-periodic (the bound is then taken on t_range only)
_ISSUE10_ITEM1 = {**FALSE_CERT_D1, "trajectory": {**FALSE_CERT_D1["trajectory"], "periodic": False}}


def test_issue10_item1_config_bound_covers_the_counterexample():
    """Issue 10 item 1: |rho_2| = 14.839 (+1 disturbance) at a point of box x tube; the
    independent bound of the generator's partition is >= that value (computed here by the
    verifier's own float evaluator rho_at)."""
    from rctc.problem.config import config_from_dict
    cfg = config_from_dict(dict(_ISSUE10_ITEM1))
    res = _bound(cfg, work_budget=20_000)
    config = cfg.resolved
    tube = res.partition["tube"]
    e = np.minimum([2.00396, 1.31490], tube["e_max"])
    de = np.minimum([7.02000, 1.83935], tube["de_max"])
    t, theta = 0.43648, {"m1": 13.50015, "p2": 8.03493}
    qd, dqd, _ = ind.trajectory_functions(tuple(config["trajectory"]["q_d"]))(t)
    sigma = np.sign(np.array(dqd) + de)
    rho = ind.rho_at(config, theta, t, e, de, sigma, [0.0, 0.0])
    assert abs(rho[1]) == pytest.approx(14.839, abs=2e-3)
    ref = abs(rho[1]) + 1.0
    mine = partition_upper_bounds(config, res.partition, max_extra_boxes=0)
    assert mine["per_joint"][1] >= ref >= 15.83
    assert mine["per_joint"][1] >= res.per_joint[1].upper * (1 - TINY)


def _point_values(config, partition, a, b, rng, N=200):
    """max over N random points (corners included) of the box [a, b] (partition dims) of
    |rho_i| + d_i, with the affine parameters at random vertices of their ranges and
    sigma = sign(dq): the verifier's float evaluator rho_batch (math/numpy lambdify, no arb)."""
    import sympy as sp

    from rctc.certificate.independent_rho import _prepare
    from rctc.expr import T
    st, _, _, _, _, _ = _prepare(config, partition)
    n = st.n
    unc = config["uncertainty"]["absolute"]
    z = rng.uniform(a, b, (N, len(a)))
    z[:4] = np.where(rng.integers(0, 2, (4, len(a))) == 1, b, a)
    th = {nm: np.where(rng.integers(0, 2, N) == 1, unc[nm][1], unc[nm][0]) for nm in st.lin}
    k = len(st.nl)
    th.update({nm: z[:, 1 + j] for j, nm in enumerate(st.nl)})
    t, e, de = z[:, 0], z[:, 1 + k:1 + k + n], z[:, 1 + k + n:1 + k + 2 * n]
    f = sp.lambdify(T, list(ind._traj_exprs(tuple(config["trajectory"]["q_d"]))[1]), "numpy")
    dqd = np.stack([np.broadcast_to(np.asarray(x, float), (N,)) for x in f(t)], -1)
    sigma = np.where(dqd + de >= 0, 1.0, -1.0)
    rho = ind.rho_batch(config, th, t, e, de, sigma, np.zeros((N, n)))
    dist = np.broadcast_to(np.asarray(config["disturbance"]["bound"], float), (n,))
    return np.max(np.abs(rho), axis=0) + dist


def _box_bounds(config, partition, a, b):
    from rctc.certificate.independent_rho import _Evaluator, _prepare
    st, nums, _, _, _, _ = _prepare(config, partition)
    return np.array([float(_Evaluator(st, nums, i).bound(a, b)[0].upper()) for i in range(st.n)])


@pytest.mark.parametrize("run", ["paper_run", "light_run"])
def test_leaf_bounds_contain_point_values(run, request):
    """Every box bound encloses |rho_i| + d_i at random points of the box (seeded boxes of up to
    20 % of the domain per dimension; the paper's dims include the tied lengths l1, l2)."""
    config, res = request.getfixturevalue(run)
    part = res.partition
    rng = np.random.default_rng(7)
    lo0, hi0 = np.array(part["domain_lo"]), np.array(part["domain_hi"])
    for _ in range(6):
        a = rng.uniform(lo0, hi0)
        b = np.minimum(a + rng.uniform(0, 0.2, a.shape) * (hi0 - lo0), hi0)
        assert np.all(_box_bounds(config, part, a, b) >= _point_values(config, part, a, b, rng))


def test_enclosures_contain_point_values_property(paper_run):
    """Property (hypothesis, derandomized): for any sub-box of the paper partition's domain the
    verifier's arb bound is >= the float values of |rho_i| + d_i at points in it."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st_

    config, res = paper_run
    part = res.partition
    lo0, hi0 = np.array(part["domain_lo"]), np.array(part["domain_hi"])
    D = len(lo0)
    frac = st_.lists(st_.floats(0.0, 1.0), min_size=2 * D, max_size=2 * D)

    @settings(max_examples=25, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(frac, st_.integers(0, 2 ** 31 - 1))
    def check(fr, seed):
        u, w = np.array(fr[:D]), np.array(fr[D:])
        a = lo0 + u * (hi0 - lo0)
        b = np.minimum(a + w * 0.5 * (hi0 - lo0), hi0)
        rng = np.random.default_rng(seed)
        assert np.all(_box_bounds(config, part, a, b) >= _point_values(config, part, a, b, rng, N=50))
    check()


def test_arb_printer_keeps_constants_exact():
    """Rationals become exact arb quotients, pi an arb ball, a Float a ball containing both its
    decimal text and its binary value (never a silently rounded float)."""
    import sympy as sp
    from flint import arb

    from rctc.certificate.independent_rho import _lambdify_arb
    x = sp.Symbol("x", real=True)
    f = _lambdify_arb([x], [sp.Rational(1, 3) * x, sp.pi * x, sp.Float("0.1") * x, x ** 2])
    third, pi_, tenth, sq = f(arb(3))
    assert third.contains(arb(1)) and third.rad() < 1e-15
    assert pi_.contains(arb.pi() * 3) and pi_.rad() < 1e-14
    assert tenth.contains(arb(3) * arb(0.1)) and tenth.contains(arb(3) / 10)
    sq0 = f(arb(0, 2))[3]           # arb's ** is NaN on a ball containing 0; ours is not
    assert sq0.is_finite() and sq0.contains(arb(4)) and sq0.contains(arb(0))


def test_malformed_or_short_partitions_are_rejected_or_sound(light_run):
    config, res = light_run
    part = json.loads(json.dumps(res.partition))
    U = np.array([j.upper for j in res.per_joint])
    D = len(part["dims"])
    bad = json.loads(json.dumps(part))
    bad["domain_hi"][0] = config["trajectory"]["t_range"][1] * 0.5        # misses half a period
    with pytest.raises(InputError, match="partition.domain"):
        partition_upper_bounds(config, bad)
    bad = json.loads(json.dumps(part))
    bad["tube"]["e_max"] = [x * 2 for x in bad["tube"]["e_max"]]           # tube wider than domain
    with pytest.raises(InputError, match="partition.domain"):
        partition_upper_bounds(config, bad)
    bad = json.loads(json.dumps(part))
    bad["dims"] = ["t", "e1", "de1", "e2", "de2"]
    with pytest.raises(InputError, match="partition.dims"):
        partition_upper_bounds(config, bad)
    for code in ([0, -1], [3 * D, -1], [-1, -1]):                           # truncated / bad / trailing
        bad = json.loads(json.dumps(part))
        bad["trees"]["joint1"] = code
        with pytest.raises(InputError, match="partition.trees"):
            partition_upper_bounds(config, bad)
    # a false face claim ("monotone in t, take t = t0") is not believed: the box is bounded whole
    coarse = json.loads(json.dumps(part))
    coarse["trees"]["joint1"] = [D + 0, -1]
    coarse["trees"]["joint2"] = [-1]
    got = partition_upper_bounds(config, coarse, max_extra_boxes=0)["per_joint"]
    assert got[0] >= U[0] and got[1] >= U[1]


# ---------------------------------------------------------------------------------------------
# inertia re-proof (issue 10 items 2 and 6)
def _degenerate_m2_config(m2):
    from rctc.problem.config import config_from_dict
    return config_from_dict({
        "name": "degenerate-m2", "model": {"builtin": "paper_arm"},
        "uncertainty": {"params": ["m1"], "default_relative": 0.05, "absolute": {"m2": list(m2)}},
        "trajectory": {"q_d": ["sin(2*pi*t)", "sin(2*pi*t)"], "t_range": [0.0, 1.0], "periodic": False},
        "disturbance": {"bound": 1.0}, "initial_error": {"e": 0.0, "de": 0.0},
        "gains": {"kp": 5.0, "kv": 3.0, "k": 15.0}}).resolved


def _lam_max_q2_0(m1, m2, l1=1.1, l2=0.8):
    M = np.array([[m1 * l1 ** 2 + m2 * (l1 + l2) ** 2, m2 * l2 * (l1 + l2)],
                  [m2 * l2 * (l1 + l2), m2 * l2 ** 2]])
    return float(np.linalg.eigvalsh(M)[-1])


@pytest.mark.parametrize("m2", [(6.0, 6.0), (6.0, 6.000000001)])
def test_inertia_reproof_uses_the_box_value_of_a_degenerate_range(m2):
    config = _degenerate_m2_config(m2)
    lam = _lam_max_q2_0(10.5, 6.0)
    assert lam == pytest.approx(36.8822, abs=1e-4)
    # the unsound claim of issue 10 (20.41) is falsified by an attained eigenvalue
    r = ind.inertia_eigen_bounds(config, nominal_only=False, mu_hi_claim=20.41)
    assert r["falsified_hi"] and not r["proved_hi"] and r["sampled_max"] >= lam * (1 - 1e-12)
    # a sound claim just above the closed form is proved; one just below it is falsified
    r = ind.inertia_eigen_bounds(config, nominal_only=False, mu_lo_claim=1.0, mu_hi_claim=lam * (1 + 1e-6))
    assert r["proved_hi"] and r["proved_lo"]
    r = ind.inertia_eigen_bounds(config, nominal_only=False, mu_hi_claim=lam * (1 - 1e-6))
    assert r["falsified_hi"] and not r["proved_hi"]
    # nominal-only: m2 at its nominal 2 (the controller's M0)
    r = ind.inertia_eigen_bounds(config, nominal_only=True, mu_hi_claim=_lam_max_q2_0(10.0, 2.0) * (1 + 1e-6))
    assert r["proved_hi"]


def test_inertia_reproof_budget_is_cells_not_seconds():
    import inspect
    params = inspect.signature(ind.inertia_eigen_bounds).parameters
    assert "time_budget" not in params and "max_cells" in params
    config = _degenerate_m2_config((6.0, 6.0))
    lam = _lam_max_q2_0(10.5, 6.0)
    a = ind.inertia_eigen_bounds(config, nominal_only=False, mu_hi_claim=lam * (1 + 1e-9), max_cells=1)
    b = ind.inertia_eigen_bounds(config, nominal_only=False, mu_hi_claim=lam * (1 + 1e-9), max_cells=1)
    assert a == b and a["cells"] <= 1 and not a["falsified_hi"]
    assert not math.isnan(a["sampled_max"])


def test_parameters_outside_the_dims_that_are_not_affine_are_intervals(paper_run):
    """A partition over (t, e, de) only, on the paper config whose lengths l1, l2 are uncertain:
    rho is not affine in the lengths, so they are enclosed as extra interval dimensions (and
    split when refining); the bound stays >= the generator's witnessed lower bound L."""
    config, res = paper_run
    part = json.loads(json.dumps(res.partition))
    keep = [j for j, nm in enumerate(part["dims"]) if nm not in ("l1", "l2")]
    part["dims"] = [part["dims"][j] for j in keep]
    part["domain_lo"] = [part["domain_lo"][j] for j in keep]
    part["domain_hi"] = [part["domain_hi"][j] for j in keep]
    part["trees"] = {"joint1": [-1], "joint2": [-1]}
    U = np.array([j.upper for j in res.per_joint])
    L = np.array([j.lower for j in res.per_joint])
    coarse = partition_upper_bounds(config, part, max_extra_boxes=0)
    assert coarse["interval"] == ["l1", "l2"] and "l1" not in coarse["affine"]
    assert np.all(np.array(coarse["per_joint"]) >= U * (1 - TINY))
    fine = partition_upper_bounds(config, part, refine_to=U * (1 + REFINED), max_extra_boxes=3000)
    got = np.array(fine["per_joint"])
    assert fine["refined"] > 0 and np.all(got >= L) and np.all(got < np.array(coarse["per_joint"]))
