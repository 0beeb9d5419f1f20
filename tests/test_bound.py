"""Tests of the certified mismatch bound (rctc.bound.engine, issue 4).

References: the paper's setup (Section 5), the closed-form supremum of a one-link arm derived in
``test_one_link_closed_form``, and the definition of rho (paper eq. 26 plus tau_d, DESIGN.md).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from _configs import FALSE_CERT_D1

from rctc.bound import engine as B
from rctc.errors import InputError
from rctc.model.planar import planar_arm
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory

N_SAMPLES = 100_000
REL_GAP = 0.01


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


@pytest.fixture(scope="module")
def paper_result(paper):
    return B.bound_mismatch(paper, rel_gap=REL_GAP)


def _samples(problem, tube, rng, size):
    """Random points of box x period x tube; half of the parameter samples at box vertices."""
    box = problem.box
    n = problem.n
    x = box.sample(rng, size)
    vert = rng.random(size) < 0.5
    pick = rng.integers(0, 2, size=(size, box.n_uncertain)).astype(bool)
    x[vert] = np.where(pick[vert], box.hi, box.lo)
    th = box.full(x)
    t0, t1 = problem.trajectory.t_range
    t = rng.uniform(t0, t1, size)
    e = rng.uniform(-tube.e_max, tube.e_max, (size, n))
    de = rng.uniform(-tube.de_max, tube.de_max, (size, n))
    return th, t, e, de


def _sampled_max(problem, res, seed):
    rng = np.random.default_rng(seed)
    th, t, e, de = _samples(problem, res.tube, rng, N_SAMPLES)
    rho = B.rho_numeric(problem, th, t, e, de)
    # worst disturbance: tau_d,i = d_i sign(rho_i)
    per = np.abs(rho) + problem.disturbance_bound
    two = np.linalg.norm(per, axis=1)
    return per.max(axis=0), two.max()


def test_samples_never_exceed_upper_bound(paper, paper_result):
    per, two = _sampled_max(paper, paper_result, seed=1)
    assert np.all(per <= paper_result.k_required)
    assert two <= paper_result.two_norm.upper
    # and the bound is not vacuous: sampling gets within 10 % of it
    assert np.all(per >= 0.9 * paper_result.k_required)


def test_lower_le_upper_and_gap(paper_result):
    res = paper_result
    for jb in res.per_joint + [res.inf_norm, res.two_norm]:
        assert 0 < jb.lower <= jb.upper
        assert jb.gap == pytest.approx((jb.upper - jb.lower) / jb.lower)
    # the benchmark target (issue 4): gap <= 1 % per joint
    for jb in res.per_joint:
        assert jb.gap <= REL_GAP
    assert res.k_scalar_required == max(j.upper for j in res.per_joint)
    assert res.inf_norm.upper == res.k_scalar_required


def test_witness_reevaluates_to_lower_bound(paper, paper_result):
    box = paper.box
    for i, jb in enumerate(paper_result.per_joint + [paper_result.two_norm]):
        w = jb.witness
        theta = np.array([w["theta"][nm] for nm in box.names])
        x = np.array([w["theta"][u] for u in box.uncertain_names])
        assert box.contains(x)
        np.testing.assert_allclose(box.full(x), theta, rtol=0, atol=0)
        assert np.all(np.abs(w["e"]) <= paper_result.tube.e_max)
        assert np.all(np.abs(w["de"]) <= paper_result.tube.de_max)
        assert np.all(np.abs(w["tau_d"]) <= paper.disturbance_bound)
        dq = paper.trajectory.dq_d(np.array(w["t"])) + np.array(w["de"])
        assert np.all((np.array(w["sigma"]) * dq >= 0) & (np.abs(w["sigma"]) == 1))
        rho = B.rho_numeric(paper, theta, w["t"], w["e"], w["de"], sigma=w["sigma"], tau_d=w["tau_d"])
        value = abs(rho[i]) if i < paper.n else np.linalg.norm(rho)
        assert value == pytest.approx(jb.lower, rel=1e-12)


def test_generated_code_matches_rho_numeric(paper):
    """The enclosures are built from generated code; it must equal the model-based rho."""
    mdl = B._build(B._structure_key(paper))
    tube = B.compute_tube(paper)
    ctx = B._Ctx(paper, mdl, tube)
    rng = np.random.default_rng(3)
    for _ in range(20):
        z = ctx.lo0 + (ctx.hi0 - ctx.lo0) * rng.uniform(size=mdl.D)
        z[3:] = rng.uniform(-0.3, 0.3, 4)  # also far outside the tube
        s = rng.choice([-1.0, 1.0], size=2)
        vals = [float(np.asarray(v).ravel()[0]) for v in
                mdl.P_val.run(B.FLOAT, [np.array([v]) for v in z] + [np.array([v]) for v in s] + ctx.K)]
        xlin = rng.uniform(ctx.lo_lin, ctx.hi_lin)
        rho = [vals[i] + sum(vals[2 + o] * (xlin[kk] - ctx.c[kk])
                             for o, (ii, kk) in enumerate(mdl.a_pairs) if ii == i) for i in range(2)]
        x = np.array(paper.box.center)
        for kk, j in enumerate(mdl.lin):
            x[j] = xlin[kk]
        for m, j in enumerate(mdl.nl):
            x[j] = z[1 + m]
        ref = B.rho_numeric(paper, paper.box.full(x), z[0], z[3:5], z[5:7], sigma=s)
        np.testing.assert_allclose(rho, ref, rtol=1e-11, atol=1e-9)


def test_rho_numeric_is_inverse_dynamics_difference_at_zero_error(paper):
    """At e = de = 0: rho = ID(q_d, dq_d, ddq_d; theta) - ID(...; theta0) (eq. 26)."""
    man = paper.manipulator
    rng = np.random.default_rng(4)
    th = paper.box.full(paper.box.sample(rng, 50))
    t = rng.uniform(0, 1, 50)
    tr = paper.trajectory
    q, dq, ddq = tr.q_d(t), tr.dq_d(t), tr.ddq_d(t)
    ref = man.inverse_dynamics(q, dq, ddq, th) - man.inverse_dynamics(q, dq, ddq, paper.box.nominal)
    got = B.rho_numeric(paper, th, t, np.zeros((50, 2)), np.zeros((50, 2)))
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-10)


def test_verify_partition_recomputes_bounds(paper, paper_result):
    part = json.loads(json.dumps(paper_result.partition))
    ups, two = B.verify_partition(paper, part, two_norm=True)
    np.testing.assert_allclose(ups, paper_result.k_required, rtol=1e-12)
    assert two == pytest.approx(paper_result.two_norm.upper, rel=1e-12)
    # a coarser partition is still a valid bound, just a bigger one
    coarse = json.loads(json.dumps(part))
    coarse["trees"]["joint1"] = [-1]
    assert B.verify_partition(paper, coarse)[0] > 2 * paper_result.k_required[0]
    # a partition that does not cover the period is rejected
    short = json.loads(json.dumps(part))
    short["domain_hi"][0] = 0.5
    with pytest.raises(InputError) as ei:
        B.verify_partition(paper, short)
    assert ei.value.field == "partition.domain"
    trunc = json.loads(json.dumps(part))
    trunc["trees"]["joint2"] = trunc["trees"]["joint2"][:-1]
    with pytest.raises(InputError) as ei:
        B.verify_partition(paper, trunc)
    assert ei.value.field == "partition.code"


def test_paper_verdict(paper_result):
    """The paper's k = 15 does not satisfy its own condition k >= |rho| (witnessed)."""
    res = paper_result
    assert res.status == "not_certified"
    assert not res.tube.invariant
    assert np.all(np.array([j.lower for j in res.per_joint]) > 15.0)
    assert len(res.reasons) == 2


def test_one_link_closed_form():
    """One link, q_d = w t (ddq_d = 0), t in [0, pi]: with e = de = 0,
    rho = g (m l - m0 l0) cos(w t) + (v - v0) w + (p - p0) + tau_d, so
    sup |rho| = g max(m+ l+ - m0 l0, m0 l0 - m- l-) + r_v w + r_p + d exactly.
    The tube (floor 1e-6) changes this by O(1e-6)."""
    m0, l0, v0, p0, g, w, d = 3.0, 0.7, 2.0, 5.0, 9.81, 2.0, 0.5
    arm = planar_arm([m0], [l0], viscous=[v0], coulomb=[p0], gravity=g)
    box = ParameterBox.relative(arm, 0.2)
    prob = Problem(arm, box, Trajectory((f"{w}*t",), (0.0, math.pi), periodic=False),
                   Gains(4.0, 2.0, 10.0), [d], [0.0], [0.0])
    ml0 = m0 * l0
    sup = g * max(1.2 * 1.2 * ml0 - ml0, ml0 - 0.8 * 0.8 * ml0) + 0.2 * v0 * w + 0.2 * p0 + d
    res = B.bound_mismatch(prob, rel_gap=1e-3)
    jb = res.per_joint[0]
    assert jb.lower <= sup * (1 + 1e-6)
    assert jb.upper >= sup * (1 - 1e-6)
    assert jb.lower == pytest.approx(sup, rel=1e-4)
    assert jb.upper == pytest.approx(sup, rel=2e-3)
    assert res.status == "not_certified"   # k = 10 < sup ~ 9.9 + ... = 11.7


def test_nonzero_initial_set_tube_and_certified_k(paper):
    """Tube from the invariance closure (module docstring) and a certified verdict for large k."""
    mu = (0.4775, 30.15)  # inertia bounds of the paper box (rctc.lmi.inertia_bounds gives ~0.4775, 30.14)
    prob = Problem(paper.manipulator, paper.box, paper.trajectory, Gains(5.0, 3.0, 600.0),
                   paper.disturbance_bound, [1e-3, 0.0], [0.0, 2e-3])
    res = B.bound_mismatch(prob, inertia=mu)
    gam = 5.0 / 3.0
    S0 = math.hypot(gam * 1e-3, 2e-3)
    s = math.sqrt(mu[1] / mu[0]) * S0 * (1 + B.TUBE_INFLATION)
    E = (1 + B.TUBE_INFLATION) * np.maximum([1e-3, 0.0], s / gam)
    np.testing.assert_allclose(res.tube.e_max, E, rtol=1e-12)
    np.testing.assert_allclose(res.tube.de_max, s + gam * E, rtol=1e-12)
    assert res.tube.invariant and res.status == "certified" and res.reasons == []
    per, two = _sampled_max(prob, res, seed=5)
    assert np.all(per <= res.k_required)
    # with k below the witness the verdict flips
    low = B.bound_mismatch(prob.with_gains(Gains(5.0, 3.0, 100.0)), inertia=mu)
    assert low.status == "not_certified" and not low.tube.invariant


def test_cli_bound_json(tmp_path):
    from rctc.cli import main
    out = tmp_path / "b.json"
    assert main(["bound", "--json", str(out), "--k", "500"]) == 0
    d = json.loads(out.read_text())
    assert d["status"] == "certified"
    assert len(d["rho"]["per_joint"]) == 2
    for jb in d["rho"]["per_joint"]:
        assert jb["lower"] <= jb["upper"]
        assert set(jb["witness"]) >= {"theta", "t", "e", "de", "sigma", "tau_d"}
    assert {"upper", "lower"} <= set(d["rho"]["inf_norm"]) and {"upper", "lower"} <= set(d["rho"]["two_norm"])
    assert d["k_scalar_required"] == max(d["k_required"])
    assert d["tube"]["invariant"] is True
    assert main(["bound", "--json", str(out)]) == 1   # the paper's k = 15


# -- bad input ----------------------------------------------------------------------------------
def _field(exc_info):
    return exc_info.value.field


@pytest.mark.parametrize("kw,field", [
    ({"rel_gap": -0.1}, "rel_gap"),
    ({"rel_gap": float("nan")}, "rel_gap"),
    ({"work_budget": 0}, "work_budget"),
    ({"work_budget": 2.5}, "work_budget"),
    ({"work_budget": True}, "work_budget"),
    ({"work_budget": 10 ** 12}, "work_budget"),
    ({"time_limit": 0.0}, "time_limit"),
    ({"time_limit": float("inf")}, "time_limit"),
    ({"inertia": (float("nan"), 1.0)}, "inertia.mu_min"),
    ({"inertia": (2.0, 1.0)}, "inertia"),
])
def test_bad_arguments(paper, kw, field):
    with pytest.raises(InputError) as ei:
        B.bound_mismatch(paper, **kw)
    assert _field(ei) == field


def test_bad_problem_inputs(paper):
    arm = paper.manipulator
    with pytest.raises(InputError) as ei:   # inverted (empty) box
        ParameterBox(arm.parameter_names, arm.theta, ("m1",), [11.0], [9.0])
    assert _field(ei) == "box.m1"
    with pytest.raises(InputError) as ei:
        Gains(-5.0, 3.0, 15.0)
    assert _field(ei) == "gains.kp"
    with pytest.raises(InputError) as ei:
        Gains(5.0, 3.0, 15.0, gamma=2.0)
    assert _field(ei) == "gains.gamma"
    with pytest.raises(InputError) as ei:
        Problem(arm, paper.box, paper.trajectory, paper.gains, [1.0, float("inf")], [0, 0], [0, 0])
    assert _field(ei) == "disturbance.bound[1]"


def test_bound_revalidates_mutated_objects(paper):
    """Objects changed after construction are re-checked by bound_mismatch itself."""
    g = Gains(5.0, 3.0, 15.0)
    object.__setattr__(g, "kv", -3.0)
    with pytest.raises(InputError) as ei:
        B.bound_mismatch(paper.with_gains(g))
    assert _field(ei) == "gains.kv"
    g = Gains(5.0, 3.0, 15.0)
    object.__setattr__(g, "gamma", 2.0)
    with pytest.raises(InputError) as ei:
        B.bound_mismatch(paper.with_gains(g))
    assert _field(ei) == "gains.gamma"
    box = ParameterBox.relative(paper.manipulator, 0.15)
    object.__setattr__(box, "lo", box.hi + 1.0)
    with pytest.raises(InputError) as ei:
        B.bound_mismatch(paper.with_box(box))
    assert _field(ei) == "box.m1"
    box = ParameterBox.relative(paper.manipulator, 0.15)
    lo = box.lo.copy()
    lo[2] = float("nan")
    object.__setattr__(box, "lo", lo)
    with pytest.raises(InputError) as ei:
        B.bound_mismatch(paper.with_box(box))
    assert _field(ei) == f"box.{box.uncertain_names[2]}"


def test_tampered_face_tokens_stay_sound(paper, paper_result):
    """Flipping a 'monotone -> face' token must not lower the bound below the witness: the arb
    evaluator re-proves monotonicity and otherwise bounds the whole box."""
    part = json.loads(json.dumps(paper_result.partition))
    D = len(part["dims"])
    code = part["trees"]["joint1"]
    faces = [k for k, tok in enumerate(code) if tok >= D]
    assert faces, "the paper partition uses monotonicity (face) reductions"
    for k in faces:
        j, side = divmod(code[k] - D, 2)
        code[k] = D + 2 * j + (1 - side)
    ups = B.verify_partition(paper, part)
    assert ups[0] >= paper_result.per_joint[0].lower


@pytest.mark.slow
def test_three_link_general_structure():
    """A 3-link arm with a non-paper trajectory and a non-zero initial set: samples <= U, L <= U."""
    arm = planar_arm([3.0, 2.0, 1.0], [1.0, 0.8, 0.5], viscous=[1.0] * 3, coulomb=[2.0] * 3)
    prob = Problem(arm, ParameterBox.relative(arm, 0.1),
                   Trajectory(("sin(t)", "0.5*cos(t)", "sin(2*t)"), (0.0, 2 * math.pi)),
                   Gains(4.0, 2.0, 50.0), [0.5] * 3, [1e-3] * 3, [0.0] * 3)
    res = B.bound_mismatch(prob, inertia=(0.05, 20.0))
    per, two = _sampled_max(prob, res, seed=7)
    assert np.all(per <= res.k_required) and two <= res.two_norm.upper
    for jb in res.per_joint:
        assert jb.lower <= jb.upper and jb.gap <= 0.05


def test_generated_gradients_match_finite_differences(paper):
    """The centred forms use generated gradients in z = (t, l1, l2, e, de): compare with central
    differences of the generated values (step 1e-6, tolerance 1e-6 relative to the scale)."""
    mdl = B._build(B._structure_key(paper))
    ctx = B._Ctx(paper, mdl, B.compute_tube(paper))
    rng = np.random.default_rng(11)
    D = mdl.D

    def vals(z, s):
        out = mdl.P_val.run(B.FLOAT, [np.array([v]) for v in z] + [np.array([v]) for v in s] + ctx.K)
        return np.array([float(np.asarray(v).ravel()[0]) for v in out])

    for _ in range(10):
        z = ctx.lo0 + (ctx.hi0 - ctx.lo0) * rng.uniform(size=D)
        z[3:] = rng.uniform(-0.2, 0.2, 4)
        s = rng.choice([-1.0, 1.0], size=2)
        g = mdl.P_grad.run(B.FLOAT, [np.array([v]) for v in z] + [np.array([v]) for v in s] + ctx.K)
        g = np.array([float(np.asarray(v).ravel()[0]) for v in g]).reshape(mdl.n_val, D)
        h = 1e-6
        for j in range(D):
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            fd = (vals(zp, s) - vals(zm, s)) / (2 * h)
            np.testing.assert_allclose(g[:, j], fd, rtol=1e-5, atol=1e-6 * (1 + np.abs(fd).max()))


# -- issue 10: soundness of constant gradients, three outcomes, finiteness ----------------------
# issue 10, item 1: FALSE_CERT_D1 (tests/_configs.py)
# inertia bounds of this box as returned by rctc.lmi.inertia_bounds (they only set the tube; the
# test checks that the reference point lies in it)
D1_INERTIA = (0.011442505384645571, 11.58203653334109)
# issue 10: |rho_2| = 15.839 (Pinocchio, with |tau_d| <= 1) at this point
D1_POINT = {"t": 0.43648, "m1": 13.50015, "p2": 8.03493, "e": (2.00396, 1.31490), "de": (7.02000, 1.83935)}


def test_constant_gradients_are_not_structural_zeros():
    """The generated gradient programs return the int 1 for d(dq_i)/d(de_i); it must be used."""
    prob = Problem.paper()
    mdl = B._build(B._structure_key(prob))
    D = mdl.D
    j_de1 = mdl.z_names.index("de1")
    assert mdl.dqg_nz[0 * D + j_de1]                 # d(dq_1)/d(de_1) = 1 is not a zero
    ctx = B._Ctx(prob, mdl, B.compute_tube(prob))
    z = [np.array([0.5 * (a + b)]) for a, b in zip(ctx.lo0, ctx.hi0, strict=True)]
    g = mdl.P_dqg.run(B.FLOAT, z + [np.zeros(1)] * 2 + ctx.K)
    assert g[0 * D + j_de1] == 1 and isinstance(g[0 * D + j_de1], int)
    # and the structural-zero mask is exactly the symbolic one: d(dq_1)/d(de_2) = 0
    assert not mdl.dqg_nz[0 * D + mdl.z_names.index("de2")]


def test_false_cert_d1_is_not_certified():
    from rctc.problem.config import config_from_dict
    prob = config_from_dict(FALSE_CERT_D1).problem
    res = B.bound_mismatch(prob, work_budget=20_000, inertia=D1_INERTIA)
    box = prob.box
    names = list(box.uncertain_names)
    x = box.center.copy()
    x[names.index("m1")], x[names.index("p2")] = D1_POINT["m1"], D1_POINT["p2"]
    # the point is printed to 5 digits: clip it into the box and the tube
    x = np.clip(x, box.lo, box.hi)
    e = np.clip(D1_POINT["e"], -res.tube.e_max, res.tube.e_max)
    de = np.clip(D1_POINT["de"], -res.tube.de_max, res.tube.de_max)
    assert np.allclose(e, D1_POINT["e"], rtol=1e-6) and np.allclose(de, D1_POINT["de"], rtol=1e-6)
    rho = B.rho_numeric(prob, box.full(x), D1_POINT["t"], e, de)
    ref = abs(rho[1]) + prob.disturbance_bound[1]
    assert ref == pytest.approx(15.839, abs=2e-3)                # the Pinocchio value
    assert res.k_required[1] >= ref and res.k_required[1] >= 15.839
    assert res.status == "not_certified"                         # L_2 > 14.5 = k_2
    assert res.per_joint[1].lower > 14.5
    assert not res.certified


def test_nan_bound_is_a_numerical_failure(paper, monkeypatch):
    """issue 10, item 3: a NaN upper bound must not count as certified."""
    from flint import arb

    from rctc.errors import NumericalError
    orig = B._ArbEval.bound_and_scores

    def nan_joint2(self, lo, hi, obj):
        v, enc, G = orig(self, lo, hi, obj)
        return (arb("nan") if obj == 1 else v), enc, G

    monkeypatch.setattr(B._ArbEval, "bound_and_scores", nan_joint2)
    with pytest.raises(NumericalError, match="joint2"):
        B.bound_mismatch(paper.with_gains(Gains(5.0, 3.0, 1e6)), work_budget=200)


def test_overflowing_masses_fail_cleanly(paper, capfd):
    """m2 = 1e300 passes the (model-level) validation and overflows float64: one NumericalError,
    no NumPy or CasADi warnings."""
    import warnings

    from rctc.errors import NumericalError
    try:
        arm = planar_arm([10.0, 1e300], [1.1, 0.8], viscous=[10.0, 10.0], coulomb=[30.0, 30.0])
        prob = Problem(arm, ParameterBox.relative(arm, 0.15), paper.trajectory, paper.gains,
                       paper.disturbance_bound, paper.e0, paper.de0)
    except InputError as exc:   # rejected up front (exit 2 naming the field) is fine too
        assert "mass" in str(exc) or "m2" in str(exc)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(NumericalError, match="not finite"):
            B.bound_mismatch(prob, work_budget=500)
    captured = capfd.readouterr()
    assert "WARNING" not in captured.err and "Warning" not in captured.err


def test_cli_inconclusive_small_budget(tmp_path, capsys):
    """issue 10, item 7: an out-of-budget search is inconclusive (exit 4), not a gain failure.
    light-payload: k = [40, 15], true requirement ~ [27.7, 8.4]; work_budget = 1 evaluates the
    root box only (L from its centre + IPOPT)."""
    from rctc.cli import main
    out = tmp_path / "b.json"
    assert main(["bound", "light-payload", "--work-budget", "1", "--json", str(out)]) == 4
    text = capsys.readouterr().out
    assert "inconclusive" in text and "--work-budget" in text and "bound.work_budget" in text
    assert "does not satisfy" not in text and "k = [40, 15]" in text
    d = json.loads(out.read_text())
    assert d["status"] == "inconclusive"
    k = np.array(d["k_given"])
    lo = np.array([j["lower"] for j in d["rho"]["per_joint"]])
    up = np.array([j["upper"] for j in d["rho"]["per_joint"]])
    assert np.all(lo <= k) and np.any(k < up)
    assert d["stats"]["objectives"]["joint1"]["budget_exhausted"] is True


def test_sample_bound_counts_samples(paper):
    """sample_bound is limited by a count; its maxima are lower bounds of the certified U."""
    res_u = np.array([437.98312332, 80.49294917])    # the paper's U (test_determinism)
    best, count = B.sample_bound(paper, n_samples=5000, rng=np.random.default_rng(2), batch=2000)
    assert count == 5000
    assert np.all(best <= res_u) and np.all(best > 0.5 * res_u)


def test_cli_removed_time_budget_and_time_limit(capsys):
    """--time-budget is gone (exit 2, one line naming the new flags); --time-limit is an outer
    abort: exceeded -> exit 3 "numerical failure: time limit", never a verdict."""
    from rctc.cli import main
    assert main(["bound", "--time-budget", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--work-budget" in err[0] and "--time-limit" in err[0]
    assert main(["bound", "--time-limit", "1e-9"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "time limit of 1e-09 s exceeded" in err[0]
    assert main(["bound", "--work-budget", "0"]) == 2
    assert "work_budget" in capsys.readouterr().err


def test_budget_limited_partition_reverifies():
    """A run stopped by the work budget records a partition (with its arb refinements) from which
    verify_partition recomputes exactly the same rigorous U (the certificate's re-check)."""
    from rctc.problem.config import load_config
    prob = load_config("light-payload").problem
    res = B.bound_mismatch(prob, work_budget=300)
    assert any(o["budget_exhausted"] for o in res.stats["objectives"].values())
    part = json.loads(json.dumps(res.partition))
    ups, two = B.verify_partition(prob, part, two_norm=True)
    np.testing.assert_array_equal(ups, res.k_required)
    assert two == res.two_norm.upper
    for jb in res.per_joint:
        assert jb.lower <= jb.upper


def test_uncertified_inertia_is_inconclusive_not_a_failure(paper, monkeypatch):
    """Without certified inertia bounds the tube closure is unproved -- that is not a proof that
    the condition fails: inconclusive (exit 4), with the inertia problem named.  A witness above k
    on the (smaller, ratio-1) tube still proves failure, since every valid tube contains it."""
    import types
    fake = types.SimpleNamespace(status="inaccurate", message="fake solver failure", mu_min=None,
                                 mu_max=None)
    monkeypatch.setattr(B, "inertia_bounds", lambda *a, **k: fake)
    prob = Problem(paper.manipulator, paper.box, paper.trajectory, Gains(5.0, 3.0, 600.0),
                   paper.disturbance_bound, [1e-3, 0.0], [0.0, 2e-3])
    res = B.bound_mismatch(prob, work_budget=5000)
    assert np.all(res.k_given >= res.k_required)        # k is large enough on this tube ...
    assert res.status == "inconclusive" and not res.certified    # ... but the tube is unproved
    assert "fake solver failure" in res.message and not res.tube.invariant
    low = B.bound_mismatch(prob.with_gains(Gains(5.0, 3.0, 100.0)), work_budget=5000)
    assert low.status == "not_certified"                 # 100 < L_1 ~ 436: proved by the witness
