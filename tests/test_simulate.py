"""Tests of the closed-loop simulator and the controllers (issue 6).

References used below:
* closed form of the CTC error dynamics ``dde + kv de + kp e = 0`` (paper eq. 10 with the
  misprint ``ddq_d`` read as ``dde``) when the plant equals the nominal model;
* scipy's ``solve_ivp`` (DOP853, rtol 1e-11) on smooth closed loops (no Coulomb friction, no sign);
* the Filippov sliding condition on ``S = 0`` from zero error: the surface is kept iff
  ``|rho_i(t)| <= k_i`` on ``q = q_d`` (``rho_on_trajectory``), and the certified ``k*`` of
  ``rctc.bound.bound_mismatch``.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rctc.sim.kernels as kernels
from rctc.bound import engine as bound_engine
from rctc.errors import InputError
from rctc.model.planar import planar_arm
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory
from rctc.sim import (
    Disturbance,
    default_s_tolerance,
    kernel_info,
    minimal_k_empirical,
    rho_on_trajectory,
    simulate,
)
from rctc.sim.controllers import ComputedTorque, PDGravity, RobustComputedTorque

KP, KV = 5.0, 3.0


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


@pytest.fixture(scope="module")
def smooth():
    """Paper arm without Coulomb friction (the RHS is then smooth for smooth laws)."""
    arm = planar_arm((10.0, 2.0), (1.1, 0.8), (1.1, 0.8), (0.0, 0.0), (10.0, 10.0), (0.0, 0.0))
    box = ParameterBox.relative(arm, 0.15, params=["m1", "m2", "l1", "l2", "v1", "v2"])
    return Problem(arm, box, Trajectory.paper(), Gains(KP, KV, 15.0), np.ones(2), np.zeros(2),
                   np.zeros(2))


def ctc_closed_form(t, e0, de0, kp=KP, kv=KV):
    """e(t) of dde + kv de + kp e = 0 (underdamped for kp=5, kv=3)."""
    a, w = kv / 2.0, np.sqrt(kp - kv ** 2 / 4.0)
    t = np.asarray(t)[:, None]
    c1, c2 = e0, (de0 + a * e0) / w
    return np.exp(-a * t) * (c1 * np.cos(w * t) + c2 * np.sin(w * t))


def test_backend_is_the_one_the_environment_supports():
    """With a compiler on PATH (or $CC) "auto" runs the C kernel for a symbolic model (faster than
    numba, measured) and backend="numba" the numba kernels; a sample period makes "auto" run numba
    (the C kernel holds the control over one step only).  Without a compiler "auto" is numba.
    (A broken kernel build with gcc present fails here.)"""
    paper = Problem.paper()
    info = kernel_info(paper)
    r = simulate(paper, None, None, t_final=0.01, dt=1e-3, backend="numba")
    assert r.backend == "numba" and "numba module" in r.meta["backend_reason"]
    r = simulate(paper, None, None, t_final=0.01, dt=1e-3, sample_period=2e-3)
    assert r.backend == "numba"
    r = simulate(paper, None, None, t_final=0.01, dt=1e-3)
    assert r.backend == ("c-lanes" if kernels._find_compiler() is not None else "numba")
    if kernels._find_compiler() is not None:
        assert info["backend"] == "c", info
        assert simulate(paper, None, None, t_final=0.01, dt=1e-3, backend="c").backend == "c-lanes"
        assert simulate(paper, None, None, t_final=0.01, dt=1e-3, kernel="scalar",
                        backend="c").backend == "c"
    else:
        assert info["backend"] == "numpy" and "no C compiler" in info["reason"]


@pytest.mark.parametrize("B", [1, 7, 8, 9, 20])
def test_lanes_kernel_batch_sizes(paper, B):
    """The 8-lane kernel pads partial blocks; every sample equals its own B = 1 run."""
    if kernel_info(paper)["backend"] != "c":
        pytest.skip("no C compiler")
    th = paper.box.full(paper.box.vertices()[:B])
    kw = dict(t_final=0.3, dt=1e-3, de0=[-1.0, 0.5])
    r = simulate(paper, RobustComputedTorque(KP, KV, 50.0), th, backend="c", **kw)
    for b in (0, B - 1):
        one = simulate(paper, RobustComputedTorque(KP, KV, 50.0), th[b], kernel="scalar",
                       backend="c", **kw)
        np.testing.assert_allclose(r.e[:, b], one.e[:, 0], atol=1e-10)
        np.testing.assert_allclose(r.iae[b], one.iae[0], rtol=1e-9)


def test_ctc_perfect_model_closed_form(paper):
    """Plant = nominal: the error follows the linear closed form (RK4, dt = 1e-3: error ~1e-11)."""
    e0, de0 = np.array([0.3, -0.2]), np.array([-1.0, 0.5])
    r = simulate(paper, ComputedTorque(KP, KV), None, t_final=3.0, dt=1e-3, e0=e0, de0=de0,
                 control_update="stage")
    ref = ctc_closed_form(r.t, e0, de0)
    np.testing.assert_allclose(r.e[:, 0, :], ref, rtol=0, atol=1e-9)
    # IAE (eq. 36, trapezoidal) against a fine quadrature of |closed form|
    tf = np.linspace(0, 3.0, 300001)
    iae_ref = np.trapezoid(np.abs(ctc_closed_form(tf, e0, de0)), tf, axis=0)
    np.testing.assert_allclose(r.iae[0], iae_ref, rtol=1e-5)


def test_ctc_perfect_model_tracks_at_roundoff(paper):
    """Zero initial error, plant = nominal: e stays at round-off (integrated in error coordinates)."""
    r = simulate(paper, ComputedTorque(KP, KV), None, t_final=5.0, dt=1e-3, control_update="stage")
    assert np.max(np.abs(r.e)) < 1e-12
    assert np.max(r.iae) < 1e-12


@pytest.mark.parametrize("backend", ["numba", "c", "numpy"])
def test_rk4_order_four_against_closed_form(paper, backend):
    """Halving dt divides the global error by ~16 (classical RK4)."""
    if backend == "c" and kernel_info(paper)["backend"] != "c":
        pytest.skip("no C compiler")
    e0, de0 = np.array([0.3, -0.2]), np.array([-1.0, 0.5])
    errs = []
    for dt in (0.04, 0.02, 0.01):
        r = simulate(paper, ComputedTorque(KP, KV), None, t_final=2.0, dt=dt, e0=e0, de0=de0,
                     control_update="stage", backend=backend)
        errs.append(np.max(np.abs(r.e_final[0] - ctc_closed_form([2.0], e0, de0)[0])))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.8) and np.all(orders < 4.3), orders


def test_self_convergence_order_nonlinear(smooth):
    """Mismatched plant (no Coulomb friction), CTC (smooth closed loop): Richardson order ~4.
    (The boundary layer's sat has a kink at |S| = phi, which lowers the observed order.)"""
    th = smooth.box.full(smooth.box.vertices()[[0, 37, 63]])
    ctrl = ComputedTorque(KP, KV)
    xs = []
    for dt in (0.02, 0.01, 0.005, 0.0025):
        r = simulate(smooth, ctrl, th, t_final=2.0, dt=dt, de0=[-1.0, 1.0],
                     control_update="stage", record=False)
        xs.append(np.concatenate([r.e_final, r.de_final], 1))
    d = [np.max(np.abs(xs[i] - xs[i + 1])) for i in range(3)]
    orders = np.log2(np.array(d[:-1]) / np.array(d[1:]))
    assert np.all(orders > 3.6), orders


@pytest.mark.parametrize("phi,atol", [(None, 1e-9), (0.5, 1e-5)])
def test_against_solve_ivp_smooth(smooth, phi, atol):
    """CTC (phi=None, smooth: agreement to 1e-9) and boundary-layer law (sat has a kink at
    |S| = phi: RK4 error O(dt^2) there, 1e-5) on a mismatched vertex vs scipy DOP853."""
    arm = smooth.manipulator
    th = smooth.box.full(smooth.box.vertices()[[5]])[0]
    th0 = smooth.box.nominal
    kk = 0.0 if phi is None else 40.0
    ctrl = ComputedTorque(KP, KV) if phi is None else RobustComputedTorque(KP, KV, kk,
                                                                         boundary_layer=phi)
    de0 = np.array([-1.0, 1.0])
    r = simulate(smooth, ctrl, th, t_final=1.0, dt=1e-3, de0=de0, control_update="stage")
    traj = smooth.trajectory
    gam = KP / KV

    def rhs(t, x):
        q, dq = x[:2], x[2:]
        qd, dqd, ddqd = traj.q_d(t), traj.dq_d(t), traj.ddq_d(t)
        e, de = q - qd, dq - dqd
        S = gam * e + de
        tau = (arm.M(q, th0) @ (ddqd - KP * e - KV * de) + arm.C(q, dq, th0) @ dq + arm.F(dq, th0)
               + arm.G(q, th0) - kk * np.clip(S / (phi or 1.0), -1, 1))
        return np.concatenate([dq, arm.forward_dynamics(q, dq, tau, th)])

    x0 = np.concatenate([traj.q_d(0.0), traj.dq_d(0.0) + de0])
    sol = solve_ivp(rhs, (0, 1.0), x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=r.t[::100])
    e_ref = sol.y[:2].T - traj.q_d(sol.t)
    np.testing.assert_allclose(r.e[::100, 0, :], e_ref, atol=atol)


def test_backends_agree_discontinuous(paper):
    """C kernel and NumPy implementation: same algorithm, same numbers (sign law, Coulomb, ZOH)."""
    if kernel_info(paper)["backend"] != "c":
        pytest.skip("no C compiler")
    th = paper.box.full(paper.box.vertices()[::37])
    kw = dict(t_final=0.5, dt=1e-3, de0=[-2.0, 1.0], disturbance=Disturbance.worst_case([1, 1]))
    a = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, backend="c", **kw)
    b = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, backend="numpy", **kw)
    np.testing.assert_allclose(a.e, b.e, atol=1e-9)
    np.testing.assert_allclose(a.rho, b.rho, atol=1e-7)
    for name in ("iae", "ise", "itae", "tv_tau", "peak_tau", "max_abs_rho", "sign_switches"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-7, atol=1e-9,
                                   err_msg=name)
    s_ = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, backend="c", kernel="scalar", **kw)
    np.testing.assert_allclose(a.e, s_.e, atol=1e-9)
    np.testing.assert_allclose(a.sign_switches, s_.sign_switches)
    c = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, backend="c", control_update="stage",
                 **kw)
    d = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, backend="numpy",
                 control_update="stage", **kw)
    np.testing.assert_allclose(c.e, d.e, atol=1e-9)
    # the numba kernels (issue 15; generated from the model's program): the same numbers
    for mode, ref in (("zoh", a), ("stage", c)):
        f = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, backend="numba",
                     control_update=mode, **kw)
        assert f.backend == "numba"
        np.testing.assert_allclose(f.e, ref.e, atol=1e-9)
        np.testing.assert_allclose(f.rho, ref.rho, atol=1e-7)
        for name in ("iae", "ise", "itae", "tv_tau", "peak_tau", "max_abs_rho", "sign_switches"):
            np.testing.assert_allclose(getattr(f, name), getattr(ref, name), rtol=1e-7, atol=1e-9,
                                       err_msg=name)


def test_recorded_rho_matches_bound_rho_numeric(paper):
    """The kernel's rho equals rctc.bound.rho_numeric (an independent implementation)."""
    th = paper.box.full(paper.box.vertices()[[3]])
    r = simulate(paper, RobustComputedTorque(KP, KV, 15.0), th, t_final=0.5, dt=1e-3,
                 de0=[-1.0, 0.5], record_every=10)
    ref = bound_engine.rho_numeric(paper, th[0], r.t, r.e[:, 0], r.de[:, 0],
                            sigma=np.sign(r.dq[:, 0]), tau_d=np.zeros((r.t.size, 2)))
    np.testing.assert_allclose(r.rho[:, 0], ref, rtol=1e-9, atol=1e-8)


def _k_star(problem):
    """Certified k* (scalar) from the bound engine."""
    return float(bound_engine.bound_mismatch(problem).k_scalar_required)


def test_sliding_kept_above_certified_k_and_lost_below(paper):
    """All 256 vertices, worst-case disturbance, dt = 1e-4: k = k* keeps |S| within the sampled
    band; k = 0.85 x (on-surface threshold) does not (the equivalent control leaves [-k, k])."""
    th = paper.box.full(paper.box.vertices())
    k_man = float(np.max(np.abs(rho_on_trajectory(paper, th, np.linspace(0, 1, 4001))))) + 1.0
    k_star = _k_star(paper)
    assert k_star >= k_man - 1e-6  # certified upper bound >= attained on-surface value
    dist = Disturbance.worst_case(paper.disturbance_bound)
    hi = simulate(paper, RobustComputedTorque(KP, KV, k_star), th, t_final=1.0, dt=1e-4,
                  disturbance=dist, record=False)
    assert np.all(hi.ok)
    assert np.all(hi.max_abs_S <= hi.s_tol), (hi.max_abs_S.max(), hi.s_tol)
    assert np.all(hi.max_abs_e <= hi.s_tol / (KP / KV))
    lo = simulate(paper, RobustComputedTorque(KP, KV, 0.85 * k_man), th, t_final=1.0, dt=1e-4,
                  disturbance=dist, record=False)
    assert np.any(lo.max_abs_S > lo.s_tol)


def test_printed_sign_does_not_keep_surface(paper):
    """eq. (13) as printed (+k sign S) pushes S away from 0, the corrected law keeps it."""
    k = 600.0
    th = paper.box.full(paper.box.vertices()[[0, 255]])
    good = simulate(paper, RobustComputedTorque(KP, KV, k), th, t_final=1.0, dt=1e-4, record=False)
    bad = simulate(paper, RobustComputedTorque(KP, KV, k, "printed"), th, t_final=1.0, dt=1e-4,
                   record=False)
    assert np.all(good.max_abs_S <= good.s_tol)
    assert np.all(np.max(bad.max_abs_S, axis=1) > 100 * good.s_tol[0])


def test_boundary_layer_ultimate_bound(paper):
    """sat(S/phi) with k >= sup|rho|: limsup |S| stays below the Lyapunov ultimate bound."""
    th = paper.box.full(paper.box.vertices())
    k = 500.0
    rho = np.max(np.abs(rho_on_trajectory(paper, th, np.linspace(0, 1, 2001))), axis=(0, 1)) + 1
    ctrl = RobustComputedTorque(KP, KV, k, boundary_layer=0.2)
    r = simulate(paper, ctrl, th, t_final=2.0, dt=2e-4, disturbance=Disturbance.paper(0.0),
                 record=False, control_update="stage")
    # inertia eigenvalue range sampled over q and the vertices (rctc.lmi.core certifies it); 10 % margin
    M = paper.manipulator.M(np.stack([np.zeros(64), np.linspace(-np.pi, np.pi, 64)], -1)[:, None],
                            th[None])
    ev = np.linalg.eigvalsh(M)
    M0 = paper.manipulator.M(np.stack([np.zeros(64), np.linspace(-np.pi, np.pi, 64)], -1))
    ub = ctrl.ultimate_bound(rho, mu0_min=0.9 * np.linalg.eigvalsh(M0).min(),
                             mu_min=0.9 * ev.min(), mu_max=1.1 * ev.max())
    S2 = np.max(r.max_abs_S_tail, axis=0)
    assert np.linalg.norm(S2) <= ub["S_bar"]
    assert np.all(np.max(r.max_abs_e, axis=0) <= np.asarray(ub["e_bar"]))
    assert r.tv_tau.max() < 1e4  # no chattering: total variation of tau stays moderate


def test_pd_gravity_regulates_on_nominal(smooth):
    """PD + gravity on a constant reference, exact gravity model, no Coulomb friction: the
    equilibrium e = 0 is globally asymptotically stable (Takegaki-Arimoto), e(8 s) ~ 1e-4."""
    traj = Trajectory(("0.3", "-0.2"), (0.0, 1.0), True)
    prob = Problem(smooth.manipulator, smooth.box, traj, smooth.gains, np.ones(2), np.zeros(2),
                   np.zeros(2))
    r = simulate(prob, PDGravity(400.0, 80.0), None, t_final=8.0, dt=1e-3, e0=[0.2, -0.1],
                 control_update="stage")
    assert np.max(np.abs(r.e[0, 0])) == pytest.approx(0.2)
    assert np.all(np.abs(r.e_final[0]) < 1e-3)
    assert np.all(np.abs(r.de_final[0]) < 1e-3)


def test_disturbance_paper_switch_on():
    d = Disturbance.paper(3.0)
    v = d.func(np.array([0.0, 2.999, 3.0, 4.0]))
    np.testing.assert_allclose(v[:, 0], [0, 0, np.sin(3.0), np.sin(4.0)])
    ds = Disturbance.paper(3.0, shifted=True)
    np.testing.assert_allclose(ds.func(np.array([4.0]))[0], [np.sin(1.0)] * 2)


def test_ctc_disturbance_effect_and_reaching(paper):
    """A disturbance from t = 3 changes nothing before 3 s (causality), something after."""
    th = paper.box.full(paper.box.vertices()[[0]])
    a = simulate(paper, ComputedTorque(KP, KV), th, t_final=4.0, dt=1e-3)
    b = simulate(paper, ComputedTorque(KP, KV), th, t_final=4.0, dt=1e-3,
                 disturbance=Disturbance.paper(3.0))
    i3 = int(3.0 / 1e-3)
    np.testing.assert_array_equal(a.e[: i3 + 1], b.e[: i3 + 1])
    assert np.max(np.abs(a.e[-1] - b.e[-1])) > 1e-4


def test_reaching_time_from_initial_error(paper):
    """From S(0) != 0 the corrected law with k > k* reaches the band and stays (finite time)."""
    th = paper.box.full(paper.box.vertices()[[0, 100, 255]])
    r = simulate(paper, RobustComputedTorque(KP, KV, 600.0), th, t_final=1.0, dt=1e-4,
                 de0=[-2 * np.pi, -2 * np.pi], record=False)
    assert np.all(np.isfinite(r.reaching_time))
    assert np.all(r.reaching_time < 0.5)
    assert np.all(r.max_abs_S_tail <= r.s_tol)


def test_divergence_is_a_status(paper):
    r = simulate(paper, RobustComputedTorque(KP, KV, 5000.0, "printed"), None, t_final=1.0,
                 dt=1e-3, record=False, abort=50.0)
    assert list(r.status) == ["diverged"]


def test_bad_input(paper):
    with pytest.raises(InputError, match="dt"):
        simulate(paper, None, None, t_final=1.0, dt=-1.0)
    with pytest.raises(InputError, match="dt"):
        simulate(paper, None, None, t_final=1.0, dt=0.3)
    with pytest.raises(InputError, match="theta_true"):
        simulate(paper, None, np.ones((3, 5)), t_final=1.0)
    with pytest.raises(InputError, match="control_update"):
        simulate(paper, None, None, control_update="rk")
    with pytest.raises(InputError, match="sign_convention"):
        RobustComputedTorque(KP, KV, 1.0, "plus")
    with pytest.raises(InputError, match="gains.kv"):
        ComputedTorque(KP, -3.0)


def test_s_tolerance_scales_with_dt():
    a = default_s_tolerance(1e-3, 100.0, 0.5)
    b = default_s_tolerance(5e-4, 100.0, 0.5)
    np.testing.assert_allclose(a - 1e-9, 2 * (b - 1e-9))


@pytest.mark.slow
def test_minimal_k_empirical_paper(paper):
    """Bisection over the 256 vertices (worst disturbance, dt = 1e-4): k_emp is below the
    certified k* and approaches the on-surface threshold (436.3 N m, bound engine's witness)."""
    r = minimal_k_empirical(paper, dt=1e-4, rel_tol=2e-3, k_hi=480.0)
    assert r.status == "ok"
    assert 0.85 * r.k_manifold <= r.k_emp <= 1.01 * r.k_manifold
    k_star = _k_star(paper)
    if k_star is not None:
        assert r.k_emp <= k_star
    assert abs(r.k_manifold - 436.317) < 0.05


def test_minimal_k_empirical_quick_with_witness(paper):
    """Coarse bisection (dt = 5e-4) on 4 vertices plus the bound engine's witness: k_emp brackets
    below the on-surface threshold, and the per-joint variant finds a smaller joint-2 gain
    (|rho_2| << |rho_1| on the paper arm)."""
    V = paper.box.vertices()
    th = paper.box.full(V[[0, 85, 170, 255]])
    witness = bound_engine.bound_mismatch(paper).inf_norm.witness
    r = minimal_k_empirical(paper, th, witness=witness, dt=5e-4, rel_tol=1e-2, k_hi=480.0)
    assert r.status == "ok" and r.n_sets == 5
    assert 0.6 * r.k_manifold <= r.k_emp <= 1.02 * r.k_manifold
    assert r.k_fail < r.k_emp <= r.k_fail * 1.011 + 1e-9
    rj = minimal_k_empirical(paper, th, witness=witness, dt=5e-4, rel_tol=1e-2, k_hi=480.0,
                             per_joint=True)
    assert rj.k_emp[1] < 0.5 * rj.k_emp[0]
    assert np.all(rj.k_emp <= 1.02 * np.asarray(rj.k_manifold))
