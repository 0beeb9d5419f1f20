"""Simulation validation of the certified k* (rctc.sim.validation) on the paper's setup."""
import tracemalloc
from types import SimpleNamespace

import numpy as np
import pytest

from rctc.bound.engine import bound_mismatch
from rctc.model.planar import planar_arm
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory
from rctc.sim.closed_loop import rho_on_trajectory
from rctc.sim.validation import validate_minimal_k, vertex_cases


@pytest.fixture(scope="module")
def paper_validation():
    p = Problem.paper()
    b = bound_mismatch(p)
    return b, validate_minimal_k(p, b, dt=2e-4, rel_tol=2e-2)


def test_certified_k_keeps_sliding_on_worst_cases(paper_validation):
    b, v = paper_validation
    assert v.status == "passed" and v.sliding_kept_at_k_star
    assert v.n_cases == 256 + 3  # all box vertices + 3 witnesses
    np.testing.assert_allclose(v.k_star, b.k_required, rtol=0)


def test_empirical_k_below_certified_and_ratio_at_least_one(paper_validation):
    b, v = paper_validation
    # k_emp <= k_manifold <= U: the simulated threshold can never exceed a sound upper bound
    assert v.k_emp <= b.k_scalar_required
    assert v.k_manifold <= b.k_scalar_required
    # the on-surface threshold is attained near the witness: within 1 % of the witness lower bound
    assert v.k_manifold >= 0.99 * b.inf_norm.lower
    assert v.conservatism >= 1.0 and v.conservatism_manifold >= 1.0
    assert v.conservatism == pytest.approx(b.k_scalar_required / v.k_emp, rel=1e-12)
    # below k_fail the bisection saw a violation: k_fail < k_emp
    assert v.k_fail < v.k_emp


# ------------------------------------------------------------------------------------------------
# polynomial cost: no 2^n vertex enumeration (issue 10, review finding 12)
# ------------------------------------------------------------------------------------------------


def _arm4():
    """4-link arm with non-zero link inertias: the default relative box has 4 x (m, l, I, v, p)
    = 20 uncertain parameters (2^20 = 1048576 vertices; enumerated: 168 MB for the vertex array
    alone, 2^20 x 20 float64)."""
    return planar_arm((3.0, 2.0, 1.5, 1.0), (0.5, 0.4, 0.3, 0.2),
                      inertias=(0.02, 0.01, 0.01, 0.005), viscous=(1.0,) * 4, coulomb=(0.5,) * 4)


def _no_enumeration(monkeypatch):
    def refuse(self):
        raise AssertionError("ParameterBox.vertices() called on a large box")
    monkeypatch.setattr(ParameterBox, "vertices", refuse)


def test_vertex_cases_all_vertices_when_few():
    box = Problem.paper().box
    X, info = vertex_cases(box, max_vertices=256, seed=5)
    np.testing.assert_array_equal(X, box.vertices())  # 2^8 = 256: the exact set, same order
    assert info == {"total": 256, "simulated": 256, "sampled": False, "seed": None}


def test_vertex_cases_seeded_sample_without_enumeration(monkeypatch):
    box = ParameterBox.relative(_arm4(), 0.05)
    assert box.n_uncertain == 20
    _no_enumeration(monkeypatch)
    tracemalloc.start()
    X, info = vertex_cases(box, max_vertices=300, seed=11)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 5e6, peak  # O(max_vertices * n), far below the 168 MB of 2^20 rows
    assert info == {"total": 2 ** 20, "simulated": 300, "sampled": True, "seed": 11}
    assert X.shape == (300, 20)
    np.testing.assert_array_equal(X[0], box.lo)  # the two extreme corners come first
    np.testing.assert_array_equal(X[1], box.hi)
    assert np.all((X == box.lo) | (X == box.hi))  # every row is a vertex
    assert len({r.tobytes() for r in X}) == 300  # distinct
    again, _ = vertex_cases(box, max_vertices=300, seed=11)
    np.testing.assert_array_equal(again, X)  # deterministic
    other, _ = vertex_cases(box, max_vertices=300, seed=12)
    assert not np.array_equal(other, X)
    # a box of 9 parameters (512 vertices) with cap 256: distinct vertices, also in the sample
    small = ParameterBox.relative(_arm4(), 0.05, params=["m1", "m2", "m3", "m4", "l1", "l2",
                                                         "l3", "l4", "v1"])
    Y, yi = vertex_cases(small, max_vertices=256, seed=0)
    assert yi["sampled"] and Y.shape == (256, 9) and len({r.tobytes() for r in Y}) == 256


def _fake_bound(problem, k_star, witnesses):
    """Stand-in for a BoundResult (only the fields validate_minimal_k reads)."""
    k_star = np.asarray(k_star, dtype=float)
    names = problem.box.uncertain_names
    w = [{"theta": dict(zip(names, x.tolist(), strict=True))} for x in witnesses]
    return SimpleNamespace(k_required=k_star, k_scalar_required=float(np.max(k_star)),
                           per_joint=[SimpleNamespace(witness=wi) for wi in w[:-1]],
                           two_norm=SimpleNamespace(witness=w[-1]),
                           tube=SimpleNamespace(S_max=0.0))


def test_validation_on_20_parameter_box_samples_vertices(monkeypatch):
    arm = _arm4()
    box = ParameterBox.relative(arm, 0.05)
    traj = Trajectory(tuple(f"{0.3 / (i + 1)}*sin(2*pi*t)" for i in range(4)), (0.0, 1.0),
                      periodic=True)
    prob = Problem(arm, box, traj, Gains(5.0, 3.0, 10.0), np.full(4, 0.1), np.zeros(4),
                   np.zeros(4))
    rng = np.random.default_rng(7)
    wit = box.sample(rng, 5)  # 4 per-joint + 1 two-norm "witness"
    # k* = 1.5 x the on-trajectory |rho| at these sets + d: the law should keep S ~ 0 on them
    rho = rho_on_trajectory(prob, box.full(wit), np.linspace(0.0, 0.05, 51))
    k_star = 1.5 * np.max(np.abs(rho), axis=(0, 1)) + 0.1 + 1.0
    _no_enumeration(monkeypatch)
    tracemalloc.start()
    v = validate_minimal_k(prob, _fake_bound(prob, k_star, wit), dt=1e-3, t_final=0.05,
                           rel_tol=0.1, max_vertices=6, seed=3)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 60e6, peak  # enumerating 2^20 vertices would need >= 168 MB
    assert v.vertices == {"total": 2 ** 20, "simulated": 6, "sampled": True, "seed": 3}
    assert v.n_cases == 6 + 5
    assert "seeded sample of 6 of the 2^20 = 1048576 box vertices" in v.message
    assert "evidence only" in v.message
    d = v.to_dict()
    assert d["vertices"]["sampled"] is True and d["n_cases"] == 11
    assert v.status in ("passed", "failed")  # a sample never upgrades anything: just evidence
    assert np.isfinite(v.k_emp) and v.k_emp <= v.k_star_scalar


def test_all_diverged_message_makes_no_claim_about_the_runs():
    """k* = 1e300 (absurd but finite): every run diverges at the first step; the message says so
    and makes no statement about |S| along runs that stayed finite (there are none)."""
    p = Problem.paper()
    wit = np.stack([p.box.lo, p.box.hi, p.box.center])
    v = validate_minimal_k(p, _fake_bound(p, [1e300, 1e300], wit), dt=1e-3, t_final=0.02,
                           max_vertices=4, seed=0)
    assert v.status == "failed" and not v.sliding_kept_at_k_star
    assert v.n_diverged == v.n_cases == 4 + 3
    assert f"all {v.n_cases} runs diverged" in v.message
    assert "kept" not in v.message and "worst |S|/allowed" not in v.message
    assert "k_emp not found" in v.message
    assert v.to_dict()["worst_S_ratio_at_k_star"] is None  # inf -> None, never a number


def test_validation_simulates_on_t_range_only():
    """q_d = 0.05/(t - 0.5) is finite on t_range = [1, 2] (where the config validated it) but has
    a pole at t = 0.5: the validation must simulate on [1, 2], not from t = 0 (where the runs
    would pass through the pole and end as NaN)."""
    p0 = Problem.paper()
    traj = Trajectory(("0.05/(t - 0.5)", "0.0"), (1.0, 2.0), periodic=False)
    p = Problem(p0.manipulator, p0.box, traj, p0.gains, p0.disturbance_bound, p0.e0, p0.de0)
    wit = np.stack([p.box.lo, p.box.hi, p.box.center])
    # k* = 2 x max |rho| on the trajectory at these sets + d: comfortably sufficient
    th = p.box.full(np.concatenate([vertex_cases(p.box, max_vertices=4, seed=0)[0], wit]))
    rho = rho_on_trajectory(p, th, np.linspace(1.0, 2.0, 1001))
    assert np.all(np.isfinite(rho))
    k_star = 2.0 * np.max(np.abs(rho), axis=(0, 1)) + 1.0 + 5.0
    v = validate_minimal_k(p, _fake_bound(p, k_star, wit), dt=1e-3, rel_tol=0.1,
                           max_vertices=4, seed=0)  # default horizon: the t_range length
    assert v.t_final == 1.0
    assert v.n_diverged == 0 and v.status == "passed", v.message
    assert np.isfinite(v.k_emp) and np.isfinite(v.k_manifold) and v.k_emp <= v.k_star_scalar
