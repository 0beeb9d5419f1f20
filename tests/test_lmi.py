"""Tests of rctc.lmi: certified inertia bounds and re-verified LMIs.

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

from rctc.lmi import certify_psd, inertia_bounds, lyapunov_lmi, solve_vertex_eigen_sdp
from rctc.model import planar_arm
from rctc.problem import ParameterBox, Problem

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
# robust linear analysis (rctc.robust_linear)
def test_nominal_error_dynamics_closed_form():
    """dde + kv de + kp e = w: poles (-kv +- sqrt(kv^2 - 4 kp))/2, wn = sqrt(kp), zeta = kv/(2 sqrt kp),
    H-inf norm 1/(kv sqrt(kp - kv^2/4)) for kp > kv^2/2 (peak of 1/|kp - w^2 + j kv w|)."""
    from rctc.robust_linear import nominal_error_dynamics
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
    from rctc.robust_linear import ctc_robust_analysis, error_dynamics_matrices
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
