"""Tests of rctc.lmi.core: certified inertia bounds and re-verified LMIs.

References used as golden values:
* equal-mass, equal-length point-mass 2-link arm (m1 = m2 = m, l1 = l2 = lc1 = lc2 = l):
  M = m l^2 [[3 + 2c, 1 + c], [1 + c, 1]], c = cos q2, whose eigenvalues are
  m l^2 (2 + c +- sqrt(2) (1 + c)) (hand derivation: trace m l^2 (4 + 2c), det m^2 l^4 (2 - c^2));
  over q: lambda_min = (3 - 2 sqrt 2) m l^2 and lambda_max = (3 + 2 sqrt 2) m l^2, both at q2 = 0.
* quadratic stability of {A1, A2}, A1 = [[-1, 0], [a, -1]], A2 = [[-1, a], [0, -1]]: for a = 3 the
  midpoint (A1 + A2)/2 has eigenvalue -1 + a/2 > 0, so no common Lyapunov function exists
  (Boyd, El Ghaoui, Feron, Balakrishnan, "LMIs in System and Control Theory", 1994, Sec. 5.1);
  for a = 1 the identity works (A_i + A_i^T has eigenvalues -2 +- 1 < 0).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rctc.bound.inertia import inertia_bounds, solve_vertex_eigen_sdp
from rctc.lmi.core import certify_psd, lyapunov_lmi
from rctc.model.planar import planar_arm
from rctc.problem.core import ParameterBox, Problem

RTOL_CLOSED_FORM = 1e-8      # certified bound vs exact closed form (safety margin is 1e-9 relative)
TIGHT = 0.01                 # issue 5: certified bounds tight to dense sampling within 1 %


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


@pytest.fixture(scope="module")
def paper_box_bounds(paper):
    return inertia_bounds(paper.manipulator, paper.box)


def test_closed_form_equal_mass_equal_length_arm():
    m, l = 3.0, 0.7
    arm = planar_arm([m, m], [l, l])
    res = inertia_bounds(arm)
    assert res.status == "certified"
    lo, hi = (3 - 2 * math.sqrt(2)) * m * l * l, (3 + 2 * math.sqrt(2)) * m * l * l
    assert res.mu_min <= lo and res.mu_max >= hi            # sound
    np.testing.assert_allclose([res.mu_min, res.mu_max], [lo, hi], rtol=RTOL_CLOSED_FORM)
    # the closed-form eigenvalue curve lies inside the bounds for every q2
    c = np.cos(np.linspace(0, 2 * np.pi, 721))
    lam = m * l * l * np.stack([2 + c - math.sqrt(2) * (1 + c), 2 + c + math.sqrt(2) * (1 + c)])
    assert lam.min() >= res.mu_min and lam.max() <= res.mu_max
    # witnesses re-evaluate to the reported values (at q2 = 0)
    q = np.array(res.witness_min["q"])
    ev = np.linalg.eigvalsh(arm.M(q))
    assert ev[0] == pytest.approx(res.witness_min["value"], rel=1e-12)
    assert abs(math.cos(q[1]) - 1.0) < 1e-12


def test_nominal_paper_arm_closed_form(paper):
    """Paper arm (eq. 37): extreme eigenvalues at q2 = 0 (c = 1), computed from the 2x2 formula."""
    res = inertia_bounds(paper.manipulator, paper.box, nominal_only=True)
    m1, m2, l1, l2 = 10.0, 2.0, 1.1, 0.8
    ev = []
    for c in (-1.0, 1.0):
        a11 = m1 * l1 ** 2 + m2 * (l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * c)
        a12 = m2 * (l1 * l2 * c + l2 ** 2)
        a22 = m2 * l2 ** 2
        ev.append(np.linalg.eigvalsh([[a11, a12], [a12, a22]]))
    ev = np.array(ev)
    # M is affine in c, lambda_min concave / lambda_max convex in M: extremes at c = +-1 (exact)
    np.testing.assert_allclose([res.mu_min, res.mu_max], [ev[:, 0].min(), ev[:, 1].max()],
                               rtol=RTOL_CLOSED_FORM)
    assert res.status == "certified" and res.nominal_only
    assert res.mu_min < ev[:, 0].min() and res.mu_max > ev[:, 1].max()


def test_box_bounds_contain_dense_samples_and_are_tight(paper, paper_box_bounds):
    res = paper_box_bounds
    assert res.status == "certified" and not res.nominal_only
    arm, box = paper.manipulator, paper.box
    rng = np.random.default_rng(20261212)
    x = np.concatenate([box.vertices(), box.sample(rng, 4000)])
    th = box.full(x)
    q2 = np.concatenate([[0.0, np.pi], rng.uniform(-np.pi, np.pi, 62)])
    q = np.stack([np.zeros_like(q2), q2], -1)
    ev = np.linalg.eigvalsh(arm.M(q[None, :, :], th[:, None, :]))
    assert ev.min() >= res.mu_min and ev.max() <= res.mu_max
    assert (ev.min() - res.mu_min) / ev.min() <= TIGHT
    assert (res.mu_max - ev.max()) / ev.max() <= TIGHT
    # box bounds are wider than the nominal ones
    nom = inertia_bounds(arm, box, nominal_only=True)
    assert res.mu_min < nom.mu_min and res.mu_max > nom.mu_max


def test_box_bounds_margins_and_witness(paper, paper_box_bounds):
    res = paper_box_bounds
    assert res.solver_stats["verified"] is True
    assert res.solver_stats["vertex_matrices_checked"] > 0
    assert res.margins["min_vertex_margin_min"] > 0 and res.margins["min_vertex_margin_max"] > 0
    assert 0 <= res.margins["gap_min"] <= 0.005 + 1e-12 and 0 <= res.margins["gap_max"] <= 0.005 + 1e-12
    for wit, k in ((res.witness_min, 0), (res.witness_max, -1)):
        th = paper.manipulator.params(**wit["theta"])
        x = np.array([wit["theta"][u] for u in paper.box.uncertain_names])
        assert paper.box.contains(x, tol=1e-12)
        val = np.linalg.eigvalsh(paper.manipulator.M(np.array(wit["q"]), th))[k]
        assert val == pytest.approx(wit["value"], rel=1e-12)
    d = res.to_dict()
    assert d["status"] == "certified" and d["mu_min"] == res.mu_min


def test_sdp_method_agrees_with_closed_form(paper):
    eig = inertia_bounds(paper.manipulator, paper.box, nominal_only=True)
    sdp = inertia_bounds(paper.manipulator, paper.box, nominal_only=True, method="sdp")
    assert sdp.status == "certified"
    assert sdp.solver_stats["sdp"]["status"] == "optimal"
    np.testing.assert_allclose([sdp.mu_min, sdp.mu_max], [eig.mu_min, eig.mu_max], rtol=1e-7)


@pytest.mark.slow
def test_three_link_bounds_are_sound_and_tight():
    """n = 3: coupled trig arguments (q2, q3, q2 + q3) need branching over the joint angles."""
    arm = planar_arm([3.0, 2.0, 1.0], [0.6, 0.5, 0.4], coms=[0.3, 0.25, 0.2], inertias=[0.05, 0.03, 0.01])
    box = ParameterBox.relative(arm, 0.1, params=["m1", "m2", "m3"])
    res = inertia_bounds(arm, box)
    assert res.status == "certified" and res.solver_stats["branched_angles"] == ["q2", "q3"]
    rng = np.random.default_rng(3)
    th = box.full(np.concatenate([box.vertices(), box.sample(rng, 100)]))
    g = np.linspace(0, 2 * np.pi, 73)
    q = np.stack(np.meshgrid([0.0], g, g, indexing="ij"), -1).reshape(-1, 3)
    ev = np.linalg.eigvalsh(arm.M(q[None], th[:, None]))
    assert ev.min() >= res.mu_min and ev.max() <= res.mu_max
    assert (ev.min() - res.mu_min) / ev.min() <= TIGHT and (res.mu_max - ev.max()) / ev.max() <= TIGHT


def test_nonpositive_bound_is_not_certified_and_bad_input():
    arm = planar_arm([1.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="method"):
        inertia_bounds(arm, method="magic")
    with pytest.raises(ValueError, match="rel_gap"):
        inertia_bounds(arm, rel_gap=0.0)


# ---------------------------------------------------------------------------------------------
def test_known_feasible_lmi_returns_verified_P():
    a = 1.0
    A = np.array([[[-1, 0], [a, -1]], [[-1, a], [0, -1]]], dtype=float)
    res = lyapunov_lmi(A)
    assert res.status == "feasible"
    P = res.P
    assert np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() >= 1 - 1e-6                      # normalisation P >= I
    for Ai in A:
        assert np.linalg.eigvalsh(Ai.T @ P + P @ Ai).max() < 0
    assert res.solver_stats["status"] == "optimal"


def test_known_infeasible_lmi():
    a = 3.0
    A = np.array([[[-1, 0], [a, -1]], [[-1, a], [0, -1]]], dtype=float)
    res = lyapunov_lmi(A)
    assert res.status == "infeasible" and res.P is None
    # and a single unstable matrix
    assert lyapunov_lmi(np.array([[0.1, 0.0], [0.0, -1.0]])).status == "infeasible"


def test_certify_psd_and_vertex_sdp():
    A = np.array([[2.0, 1.0], [1.0, 2.0]])                             # eigenvalues 1, 3
    assert certify_psd(A, shift=0.999) and not certify_psd(A, shift=1.001)
    out = solve_vertex_eigen_sdp(np.stack([A, np.diag([0.5, 4.0])]))
    assert out["status"] == "optimal"
    assert out["t_min"] == pytest.approx(0.5, abs=1e-6) and out["t_max"] == pytest.approx(4.0, abs=1e-6)


# ---------------------------------------------------------------------------------------------
# robust linear analysis (rctc.lmi.robust_linear)
def test_nominal_error_dynamics_closed_form():
    """dde + kv de + kp e = w: poles (-kv +- sqrt(kv^2 - 4 kp))/2, wn = sqrt(kp), zeta = kv/(2 sqrt kp),
    H-inf norm 1/(kv sqrt(kp - kv^2/4)) for kp > kv^2/2 (peak of 1/|kp - w^2 + j kv w|)."""
    from rctc.lmi.robust_linear import nominal_error_dynamics
    res = nominal_error_dynamics(5.0, 3.0)
    assert res.status == "stable"
    np.testing.assert_allclose(np.sort_complex(res.poles)[[0, -1]],
                               [-1.5 - 1j * math.sqrt(11) / 2, -1.5 + 1j * math.sqrt(11) / 2], rtol=1e-12)
    np.testing.assert_allclose(res.natural_frequency, math.sqrt(5), rtol=1e-12)
    np.testing.assert_allclose(res.damping, 3 / (2 * math.sqrt(5)), rtol=1e-12)
    exact = 1 / (3 * math.sqrt(5 - 9 / 4))
    assert res.hinf_norm == pytest.approx(exact, rel=1e-12)
    assert res.margins["hinf_sweep"] == pytest.approx(exact, rel=1e-4)
    assert exact <= res.lmi_gain <= exact * (1 + 1e-4)          # bounded-real LMI, re-verified


def test_ctc_robust_analysis_small_box_certified_and_P_checked(paper):
    from rctc.lmi.robust_linear import ctc_robust_analysis, error_dynamics_matrices
    prob = paper.with_box(paper.box.scaled(0.25))                   # +-3.75 %
    res = ctc_robust_analysis(prob)
    pol = res.polytope
    assert np.all(pol.lo <= pol.sampled_lo) and np.all(pol.hi >= pol.sampled_hi)
    assert res.status == "certified"
    P = res.quadratic_stability.P
    for D in pol.vertices():
        A = error_dynamics_matrices(5.0, 3.0, D)[0]
        assert np.linalg.eigvalsh(A.T @ P + P @ A).max() < 0
    assert res.l2_gain > res.nominal.hinf_norm                      # mismatch can only raise it


# ---------------------------------------------------------------------------------------------
# margins and synthesis (rctc.lmi.synthesis) with a closed-form stand-in for the rho bound
class _AffineBound:
    """Stand-in for rctc.bound.bound_mismatch: U_i(s) = d + a_i s, s = box scale relative to +-15 %.

    The margin for k is then s* = min_i (k_i - d)/a_i (closed form); used to test the bisection and
    the synthesis logic without the (slow) rigorous bound.
    """

    def __init__(self, a=(29.3, 5.3), d=1.0):
        self.a, self.d = np.array(a), d

    def __call__(self, problem):
        box = problem.box
        i = box.uncertain_names.index("m1")
        s = (box.hi[i] - box.nominal_uncertain[i]) / (0.15 * box.nominal_uncertain[i])
        U = self.d + self.a * s
        k = problem.gains.k_vector(problem.n)
        from types import SimpleNamespace
        return SimpleNamespace(status="certified" if np.all(k >= U) else "not_certified",
                               k_required=U, message="stand-in")


def test_robustness_margin_bisection_matches_closed_form(paper):
    from rctc.lmi.synthesis import robustness_margin
    fb = _AffineBound()
    res = robustness_margin(paper, lo=0.0, hi=1.0, tol=1e-3, bound_fn=fb)
    s_star = min((15.0 - fb.d) / fb.a)                      # = 14/29.3
    assert res.status == "certified"
    assert res.certified_scale <= s_star <= res.failed_scale
    assert res.failed_scale - res.certified_scale <= 1e-3
    assert res.certified_percent == pytest.approx(15.0 * res.certified_scale, rel=1e-9)
    assert all(e["certified"] == (e["scale"] <= s_star) for e in res.evaluations)


def test_synthesis_minimises_sum_k_and_meets_reaching_time(paper):
    from rctc.lmi.synthesis import synthesize_gains
    fb = _AffineBound()
    res = synthesize_gains(paper, bound_fn=fb, k_margin=0.01)
    U = fb.d + fb.a * 1.0
    assert res.status == "certified"
    np.testing.assert_allclose(res.gains.k_vector(2), 1.01 * U, rtol=1e-12)
    assert res.objective == pytest.approx(1.01 * U.sum(), rel=1e-12)
    # with a reaching-time requirement from ||S(0)|| = 0.5 the margin eta must grow
    res2 = synthesize_gains(paper, bound_fn=fb, reach_time=0.06, S0=0.5)
    assert res2.margins["reaching_time"] <= 0.06 * (1 + 1e-9)
    assert res2.objective > res.objective


def test_decay_rates_and_reaching_time(paper):
    """rate_V = 2 kv mu_min(M0)/mu_max(M) (corrected eq. 33-34); the reaching time solves
    dW/dt = -a W - b, W(0) = sqrt(mu_max/2) S0 (compared with explicit Euler integration)."""
    from rctc.lmi.core import decay_rates, reaching_time_bound
    U = np.array([100.0, 20.0])
    d_bad = decay_rates(paper, rho_bound=U)                      # k = 15 < U: no guarantee
    assert d_bad.status == "not_certified" and np.all(d_bad.eta < 0)
    good = paper.with_gains(paper.gains.with_k([110.0, 30.0]))
    d = decay_rates(good, rho_bound=U, S0=0.2)
    nom = inertia_bounds(paper.manipulator, paper.box, nominal_only=True)
    tru = inertia_bounds(paper.manipulator, paper.box)
    assert d.status == "certified"
    assert d.rate_V == pytest.approx(2 * 3.0 * nom.mu_min / tru.mu_max, rel=1e-12)
    assert d.gamma == pytest.approx(5 / 3) and d.time_to_5_percent == pytest.approx(math.log(20) * 0.6)
    a, b = d.rate_V / 2, 10.0 / math.sqrt(2 * tru.mu_max)
    W, t, h = math.sqrt(tru.mu_max / 2) * 0.2, 0.0, 1e-6
    while W > 0:
        W += h * (-a * W - b)
        t += h
    assert d.reaching_time == pytest.approx(t, rel=1e-4)
    assert reaching_time_bound(0.0, 1.0, 1.0, 1.0) == 0.0
    assert reaching_time_bound(1.0, 1.0, 0.0, 1.0) == math.inf


# ---------------------------------------------------------------------------------------------
# trig enclosures used by the joint-angle branching (n >= 3) and by circles carrying cos and sin
def test_cos_range_encloses_dense_samples():
    from rctc.bound.inertia import _cos_range_arb, _cos_range_float
    rng = np.random.default_rng(7)
    a = rng.uniform(-7, 7, 200)
    b = a + rng.uniform(0, 4, 200)
    lo, hi = _cos_range_float(a, b)
    for i in range(len(a)):
        x = np.linspace(a[i], b[i], 2001)
        c = np.cos(x)
        assert lo[i] <= c.min() + 1e-15 and hi[i] >= c.max() - 1e-15
        assert c.min() - lo[i] < 1e-5 and hi[i] - c.max() < 1e-5           # tight (exact range)
        la, ha = _cos_range_arb(float(a[i]), float(b[i]))
        assert float(la.mid()) <= lo[i] + 1e-15 and float(ha.mid()) >= hi[i] - 1e-15


def test_arc_polygon_contains_the_arc():
    """Every point of the arc lies in the convex polygon (float and Arb vertices agree)."""
    from rctc.bound.inertia import _circle_points_arb, _circle_points_float
    rng = np.random.default_rng(8)
    for w in (0.3, 1.5, 3.0, 7.0):
        a0 = rng.uniform(-3, 3)
        pts = _circle_points_float(np.array([a0]), np.array([a0 + w]), 16)[0]
        hull = pts[np.argsort(np.arctan2(pts[:, 1] - pts[:, 1].mean(), pts[:, 0] - pts[:, 0].mean()))]
        x = np.linspace(a0, a0 + min(w, 2 * np.pi), 500)
        P = np.stack([np.cos(x), np.sin(x)], -1)
        for k in range(len(hull)):                # inside every edge half-plane (counter-clockwise)
            e = hull[(k + 1) % len(hull)] - hull[k]
            d = P - hull[k]
            cross = e[0] * d[:, 1] - e[1] * d[:, 0]
            if np.linalg.norm(e) > 1e-12:
                assert cross.min() >= -1e-12
        pa = _circle_points_arb(a0, a0 + w, 16)
        ordered = pts if w >= 2 * np.pi else pts
        for (cx, sx), (fx, fy) in zip(pa, ordered, strict=True):
            assert abs(float(cx.mid()) - fx) < 1e-12 and abs(float(sx.mid()) - fy) < 1e-12


# ---------------------------------------------------------------------------------------------
# with the real rigorous rho bound (issue 4): slow
@pytest.mark.slow
def test_margin_and_synthesis_with_bound_mismatch(paper):
    """Reference: the paper's k = 15 against sup|rho| ~ 1 + 29 s (joint 1) for box scale s
    (reports/lmi-checks.md): the margin lies in (0, 0.1); the synthesised k is re-certified."""
    from rctc.bound.engine import bound_mismatch
    from rctc.lmi.synthesis import robustness_margin, synthesize_gains
    m = robustness_margin(paper, lo=0.0, hi=0.1, tol=0.01, work_budget=50_000)
    assert m.status == "certified" and 0 < m.certified_scale < m.failed_scale <= 0.1
    ok = [e for e in m.evaluations if e["certified"]]
    assert all(max(e["k_required"]) <= 15.0 for e in ok)
    syn = synthesize_gains(paper, gammas=[5 / 3], kvs=[3.0], work_budget=50_000)
    assert syn.status == "certified"
    b = bound_mismatch(paper.with_gains(syn.gains), work_budget=50_000)
    assert b.status == "certified" and np.all(syn.gains.k_vector(2) >= b.k_required)


def test_run_lmi_cli_hook(tmp_path, capsys):
    """``rctc lmi`` (the paper's setup): k = 15 < L_i <= sup|rho| (provably fails) -> exit 1, JSON
    written; a non-positive work budget is bad input."""
    import argparse
    import json

    from rctc.cli import lmi as cli_lmi
    p = argparse.ArgumentParser()
    cli_lmi.add_arguments(p)
    out = tmp_path / "lmi.json"
    rc = cli_lmi.run(p.parse_args(["--json", str(out), "--work-budget", "20000"]))
    assert rc == 1
    d = json.loads(out.read_text())
    assert d["inertia_true"]["status"] == "certified" and d["decay"]["status"] == "not_certified"
    assert min(d["rho_upper"]) > 15.0
    assert "rctc lmi" in capsys.readouterr().out
    with pytest.raises(ValueError, match="work-budget"):
        cli_lmi.run(p.parse_args(["--work-budget", "0"]))
    with pytest.raises(SystemExit):      # argparse: seconds are no longer accepted
        p.parse_args(["--time-budget", "1.0"])


# ---------------------------------------------------------------------------------------------
# issue 10 item 2: a degenerate range away from the nominal value is the plant's value
def _paper_point_mass_lambda_max_q2_0(m1, m2, l1=1.1, l2=0.8):
    """Closed form: point masses at the link ends (eq. 37), q2 = 0 (c = 1):
    M = [[m1 l1^2 + m2 (l1 + l2)^2, m2 l2 (l1 + l2)], [m2 l2 (l1 + l2), m2 l2^2]]."""
    M = np.array([[m1 * l1 ** 2 + m2 * (l1 + l2) ** 2, m2 * l2 * (l1 + l2)],
                  [m2 * l2 * (l1 + l2), m2 * l2 ** 2]])
    return float(np.linalg.eigvalsh(M)[-1])


def _paper_with_m2(m2_range):
    from rctc.problem.config import config_from_dict
    d = {"name": "degenerate-m2", "model": {"builtin": "paper_arm"},
         "uncertainty": {"params": ["m1"], "default_relative": 0.05,
                         "absolute": {"m2": list(m2_range)}},
         "trajectory": {"q_d": ["sin(2*pi*t)", "sin(2*pi*t)"], "t_range": [0.0, 1.0], "periodic": False},
         "disturbance": {"bound": 1.0}, "initial_error": {"e": 0.0, "de": 0.0},
         "gains": {"kp": 5.0, "kv": 3.0, "k": 15.0}}
    return config_from_dict(d)


@pytest.mark.parametrize("m2_range", [(6.0, 6.0), (6.0, 6.000000001)])
def test_degenerate_parameter_range_uses_box_value(m2_range):
    """m1 in [9.5, 10.5], m2 = 6 (nominal 2): lambda_max(M) at m1 = 10.5, m2 = 6, q2 = 0 is 36.88
    (closed form); the certified mu_max must be >= it (was 20.41 with the nominal m2 = 2)."""
    cfg = _paper_with_m2(m2_range)
    lam = _paper_point_mass_lambda_max_q2_0(10.5, 6.0)
    assert lam == pytest.approx(36.8822, abs=1e-4)
    res = inertia_bounds(cfg.problem.manipulator, cfg.problem.box)
    assert res.status == "certified"
    assert res.mu_max >= lam and res.mu_max <= lam * (1 + 1e-6)
    # the witness is an attained eigenvalue at the box value of m2, inside the certified bounds
    assert res.witness_max["theta"]["m2"] >= 6.0 and res.witness_max["value"] <= res.mu_max
    # the nominal model M0 (m2 = 2) is unchanged
    nom = inertia_bounds(cfg.problem.manipulator, cfg.problem.box, nominal_only=True)
    assert nom.mu_max == pytest.approx(_paper_point_mass_lambda_max_q2_0(10.0, 2.0), rel=1e-6)
    assert nom.mu_max >= _paper_point_mass_lambda_max_q2_0(10.0, 2.0)


def test_inertia_bounds_has_no_wall_clock_budget():
    import inspect
    assert "time_budget" not in inspect.signature(inertia_bounds).parameters


def test_basis_values_match_numpy_trig(paper):
    """The trig basis is evaluated from the exact integer forms of its arguments (no eval):
    cos(q2) at random q equals numpy's."""
    from rctc.bound.inertia import _basis_values, inertia_structure
    st = inertia_structure(paper.manipulator)
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (50, 2))
    B = _basis_values(st, q)
    for t, lab in enumerate(st.basis):
        if lab == "1":
            np.testing.assert_array_equal(B[:, t], 1.0)
        else:
            assert lab in ("cos(q2)", "sin(q2)")
            ref = np.cos(q[:, 1]) if lab.startswith("cos") else np.sin(q[:, 1])
            np.testing.assert_allclose(B[:, t], ref, rtol=0, atol=1e-15)


def test_inconclusive_bound_is_not_counted_as_certified(paper):
    """A bound that ran out of budget undecided (status "inconclusive") is neither certified nor a
    failure: the margin does not count it, synthesis and decay report "inconclusive"."""
    from types import SimpleNamespace

    from rctc.lmi.core import decay_rates
    from rctc.lmi.synthesis import robustness_margin, synthesize_gains

    def undecided(problem):
        return SimpleNamespace(status="inconclusive", k_required=np.array([20.0, 20.0]),
                               message="stand-in: budget ran out")
    m = robustness_margin(paper, lo=0.0, hi=1.0, tol=0.1, bound_fn=undecided)
    assert m.status == "inconclusive" and m.certified_scale is None
    assert not any(e["certified"] for e in m.evaluations)
    syn = synthesize_gains(paper, bound_fn=undecided, gammas=[5 / 3], kvs=[3.0])
    assert syn.status == "inconclusive"
    d = decay_rates(paper, rho_bound=undecided(paper))     # k = 15 < U = 20, undecided
    assert d.status == "inconclusive"
    with pytest.raises(ValueError, match="work_budget"):
        robustness_margin(paper, work_budget=0)
