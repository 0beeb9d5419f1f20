"""Certified ultimate bounds of the boundary-layer loop (rctc.bound.ultimate, issue 13).

References: the 1-DOF closed form (m dS = -kv m S - k sat(S/phi) + r, |r| <= R: inside the layer
the worst case r = R sgn(S) has the stationary value S* = R phi / (k + kv m phi)), the sign law's
(R - k)/(kv m) when k < R, direct integration of the scalar ODE, and the definition of Omega.
"""
import math

import numpy as np
import pytest

from rctc.bound.ultimate import certify_ultimate, omega_radius, tube_of, ultimate_bounds
from rctc.errors import InputError


def _h(c, R, k, phi, s):
    lay = np.minimum(s, s * s / phi) if phi > 0 else s
    return c * s * s - R * s + k * lay


@pytest.mark.parametrize("R,k,phi,c", [(10.0, 12.0, 0.1, 6.0), (3.0, 50.0, 0.01, 0.5),
                                       (10.0, 10.0, 0.2, 1.0), (7.0, 9.0, 1e-4, 30.0)])
def test_one_dof_closed_form_inside_layer(R, k, phi, c):
    r, det = omega_radius(c, [R], [k], [phi])
    exact = R * phi / (k + c * phi)
    assert exact <= phi                      # the stationary point lies inside the layer
    assert r >= exact                        # rigorous (outward rounded) ...
    assert r <= exact * (1 + 1e-12)          # ... and exact: the 1-DOF Omega is one interval


def test_one_dof_sign_law_below_rho():
    # k < R, phi = 0: h(s) = c s^2 - (R - k) s < 0 on (0, (R - k)/c)
    r, _ = omega_radius(4.0, [10.0], [6.0], [0.0])
    assert 1.0 <= r <= 1.0 * (1 + 1e-12)
    r0, _ = omega_radius(4.0, [10.0], [10.0], [0.0])
    assert r0 == 0.0                          # k >= R: S -> 0


def _simulate_scalar(m, kv, k, phi, R, S0, e0, gam, t_end, dt=2e-5):
    """RK4 of m dS = -kv m S - k sat(S/phi) + R sgn(S) (the worst-case bounded r) and
    de = -gam e + S; returns times, S, e."""
    def f(x):
        S, e = x
        sat = np.clip(S / phi, -1, 1)
        return np.array([(-kv * m * S - k * sat + R * np.sign(S)) / m, -gam * e + S])
    n = int(round(t_end / dt))
    x = np.array([S0, e0])
    out = np.empty((n + 1, 2))
    out[0] = x
    for i in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[i + 1] = x
    return np.arange(n + 1) * dt, out[:, 0], out[:, 1]


def test_one_dof_bounds_hold_and_are_tight_on_the_ode():
    m, kv, k, phi, R, gam = 2.0, 3.0, 12.0, 0.1, 10.0, 4.0
    S0, e0 = 1.0, 0.3
    b = ultimate_bounds([R], [k], [phi], kv=kv, gamma=gam, mu0_min=m, mu_min=m, mu_max=m, S0=S0,
                        e0=[e0])
    t, S, e = _simulate_scalar(m, kv, k, phi, R, S0, e0, gam, t_end=b.T_e + 1.0, dt=2e-4)
    assert np.abs(S).max() <= b.S_all
    assert np.abs(e).max() <= b.e_all[0]
    after_S = t >= b.T_S
    assert np.abs(S[after_S]).max() <= b.S_ult
    after_e = t >= b.T_e
    assert np.abs(e[after_e]).max() <= b.e_ult[0]
    # the worst-case r drives S to the closed form R phi/(k + kv m phi): the bound is tight
    star = R * phi / (k + kv * m * phi)
    assert abs(S[-1] - star) < 1e-6
    assert b.S_ult / abs(S[-1]) < 1.02       # = 1 + delta
    assert b.T_S < 5.0


def test_omega_radius_contains_omega_two_joints():
    rng = np.random.default_rng(3)
    for _ in range(30):
        c = rng.uniform(0.2, 5)
        R = rng.uniform(0, 20, 2)
        k = rng.uniform(0, 25, 2)
        phi = rng.choice([0.0, 0.01, 0.3], 2)
        r, _ = omega_radius(c, R, k, phi)
        S = rng.uniform(0, 3 * max(r, 1e-3), (4000, 2))
        inside = (_h(c, R[0], k[0], phi[0], S[:, 0]) + _h(c, R[1], k[1], phi[1], S[:, 1])) < 0
        if inside.any():
            assert np.linalg.norm(S[inside], axis=1).max() <= r


def test_monotone_in_phi_and_k():
    rng = np.random.default_rng(5)
    kw = dict(kv=3.0, gamma=2.0, mu0_min=0.6, mu_min=0.6, mu_max=18.0, S0=0.03, e0=[0.01, 0.01])
    for _ in range(20):
        R = rng.uniform(1, 30, 2)
        k = R * rng.uniform(0.5, 2.0, 2)
        phis = sorted(rng.uniform(0, 0.2, 4)) + [0.0]
        prev = None
        for phi in sorted(phis):
            b = ultimate_bounds(R, k, [phi, phi], **kw)
            if prev is not None:
                assert b.S_ult >= prev.S_ult and np.all(b.e_ult >= prev.e_ult)
                assert b.S_all >= prev.S_all
            prev = b
        b1 = ultimate_bounds(R, k, [0.05, 0.05], **kw)
        b2 = ultimate_bounds(R, 1.3 * k, [0.05, 0.05], **kw)
        assert b2.S_ult <= b1.S_ult


def test_bad_phi_is_input_error():
    from rctc.problem.config import load_config
    p = load_config("light-payload").problem
    with pytest.raises(InputError) as ei:
        certify_ultimate(p, -0.1, rho_fn=lambda *a: None)
    assert ei.value.field == "controller.boundary_layer"


def test_closure_iteration_with_a_model_rho():
    """R(s) = 5 + a s per joint (a model of the engine): the loop closes for small a and reports
    inconclusive for large a; the closed tube contains the all-time bound."""
    from rctc.problem.config import load_config
    p = load_config("light-payload").problem
    inertia = (0.65, 0.62, 18.7)

    def model(a):
        def fn(problem, E, dE):
            s = float(dE[0] - problem.gains.gamma * E[0])
            U = np.full(2, 5.0 + a * s)
            return U, U, [None, None], {"trees": {}}
        return fn
    ok = certify_ultimate(p, 0.01, inertia=inertia, rho_fn=model(1.0))
    assert ok.certified
    assert np.all(ok.bounds.S_joint < ok.s_tube)           # per joint: |S_i| <= S_all_i < s_i
    E, dE = tube_of(p, ok.s_tube)
    assert np.all(ok.bounds.e_all <= E) and np.all(ok.bounds.de_all <= dE)
    bad = certify_ultimate(p, 0.05, inertia=inertia, rho_fn=model(1e4))
    assert bad.status == "inconclusive" and bad.bounds is None


def test_light_payload_sign_law_matches_engine_tube():
    """phi = 0, k >= R: S -> 0 and the tube is the engine's (compute_tube) tube."""
    from rctc.bound.engine import compute_tube
    from rctc.problem.config import load_config
    p = load_config("light-payload").problem
    r = certify_ultimate(p, 0.0, work_budget=4000, metric_cells=None)     # scalar inertia bounds
    assert r.certified
    assert r.bounds.S_ult == 0.0 and r.bounds.T_e is None
    t = compute_tube(p)
    assert r.bounds.S_all <= t.S_max * (1 + 2e-3)
    # the engine's k* = [27.75, 8.44] (reports/certificates/light-payload); a small budget widens U
    assert np.all(r.R_lower <= r.R)
    assert 27.7 <= r.R[0] <= 27.75 * 1.05 and 8.4 <= r.R[1] <= 8.44 * 1.05
    assert math.isclose(r.R_lower[0], 27.75, rel_tol=0.01)
    # per-joint level sets (elementwise M bounds over the tube) never give a larger tube or bound:
    # |S_i|^2 <= 2 V (M^-1)_ii <= 2 V / mu_min and V <= mu_max ||S||^2 / 2 (identities)
    m = certify_ultimate(p, 0.0, work_budget=4000)
    assert m.certified and np.all(m.bounds.S_joint <= r.bounds.S_all)
    assert np.all(np.asarray(m.e_tube) <= np.asarray(r.e_tube)) and np.all(m.R <= r.R * (1 + 1e-9))
    assert m.bounds.S_joint[0] < 0.5 * r.bounds.S_all        # joint 1 (heavy link) much tighter


# ----------------------------------------------------------------------------------------------
# sampled data (zero-order hold): the band of the held robust term
# ----------------------------------------------------------------------------------------------
def _simulate_zoh(m, kv, k, phi, R, S0, h, t_end, sub=20):
    """m dS = -kv m S - k sat(S(t_k)/phi) + R sgn(S): the robust term held over [t_k, t_k + h)
    (the worst-case bounded r = R sgn(S) is not held); RK4 with `sub` steps per period."""
    S = S0
    out = []
    dt = h / sub
    for _ in range(int(round(t_end / h))):
        u = -k * (np.clip(S / phi, -1, 1) if phi > 0 else np.sign(S))
        for _ in range(sub):
            def f(x):
                return (-kv * m * x + u + R * np.sign(x)) / m
            k1 = f(S)
            k2 = f(S + 0.5 * dt * k1)
            k3 = f(S + 0.5 * dt * k2)
            k4 = f(S + dt * k3)
            S = S + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(S)
    return np.array(out)


@pytest.mark.parametrize("phi", [0.0, 0.02, 0.2])
def test_one_dof_sampled_band_bounds_the_zoh_loop(phi):
    m, kv, k, R, h = 1.0, 2.0, 10.0, 4.0, 2e-3
    S_max = 1.0
    band = h * (kv * m * S_max + k + R) / m        # h sup|dS| on |S| <= S_max
    r, _ = omega_radius(kv * m, [R], [k], [phi], band=[band])
    S = _simulate_zoh(m, kv, k, phi, R, 0.5, h, t_end=3.0)
    tail = np.abs(S[len(S) // 2:]).max()
    assert np.abs(S).max() <= S_max
    assert tail <= r                              # V = m S^2/2: ultimate |S| <= r_Omega exactly
    if phi == 0.0:
        # the sign law under sampling chatters: a band of width ~ h (k + R)/m is really reached
        assert r <= band * (1 + 1e-12) and tail >= 0.3 * r
    r0, _ = omega_radius(kv * m, [R], [k], [phi])
    assert r >= r0                                # sampling never certifies a smaller bound


def test_omega_radius_with_band_contains_omega():
    rng = np.random.default_rng(8)
    for _ in range(30):
        c = rng.uniform(0.2, 5)
        R, k = rng.uniform(0, 20, 2), rng.uniform(0, 25, 2)
        phi, b = rng.choice([0.0, 0.01, 0.3], 2), rng.uniform(0, 0.2, 2)
        r, _ = omega_radius(c, R, k, phi, band=b)
        S = rng.uniform(0, 3 * max(r, 1e-3), (4000, 2))

        def hb(i, s):
            sat = np.clip((s - b[i]) / phi[i], -1, 1) if phi[i] > 0 else np.where(s > b[i], 1.0, -1.0)
            return c * s * s - R[i] * s + k[i] * s * sat
        inside = (hb(0, S[:, 0]) + hb(1, S[:, 1])) < 0
        if inside.any():
            assert np.linalg.norm(S[inside], axis=1).max() <= r


def test_sampled_loop_monotone_in_h():
    """With the real sampled-data perturbation (a model rho: the engine's continuous k* of
    light-payload, constant), a smaller h never certifies a larger bound."""
    from rctc.problem.config import load_config
    from rctc.problem.core import Gains
    p = load_config("light-payload").problem
    p = p.with_gains(Gains(p.gains.kp, p.gains.kv, (200.0, 150.0)))
    inertia = (0.6517323429120635, 0.6191457257646757, 18.714431057972455)

    def rho(problem, E, dE):
        U = np.array([27.8, 8.44])
        return U, U, [None, None], {"trees": {}}
    prev = None
    for h in (5e-6, 1e-5, 2e-5):
        r = certify_ultimate(p, 0.01, inertia=inertia, rho_fn=rho, sample_period=h, sample_cells=64)
        assert r.certified, r.message
        assert r.sampled.W_coulomb == pytest.approx([60.0, 60.0], rel=1e-12)   # 2 p0: signs reverse
        if prev is not None:
            assert r.bounds.S_ult >= prev.bounds.S_ult and np.all(r.bounds.e_ult >= prev.bounds.e_ult)
            assert np.all(r.sampled.W >= prev.sampled.W) and np.all(r.sampled.band >= prev.sampled.band)
        prev = r
    with pytest.raises(InputError) as ei:
        certify_ultimate(p, 0.01, inertia=inertia, rho_fn=rho, sample_period=0.0)
    assert ei.value.field == "controller.sample_period"


# ----------------------------------------------------------------------------------------------
# the certificate's controller section (certify -> verify, tamper)
# ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_controller_section_certified_verified_and_tamper_caught():
    import copy

    from rctc.certificate import certify, verify_certificate
    from rctc.certificate.document import Certificate, _digest
    from rctc.problem.config import config_from_dict, load_config
    d = copy.deepcopy(load_config("light-payload").resolved)
    d["gains"]["k"] = [200.0, 150.0]
    d["bound"]["work_budget"] = 20000
    d["controller"] = {"boundary_layer": [0.01, 0.01], "sample_period": 1e-5, "torque_limit": [900.0, 500.0]}
    d["requirements"] = {"tracking_error": [0.06, 0.06]}
    cert = certify(config_from_dict(d), settings={"simulation": {"max_vertices": 4, "t_final": 0.5,
                                                                  "dt": 1e-3}})
    doc = cert.data if hasattr(cert, "data") else cert.to_dict()
    ctl = doc["controller"]
    assert ctl["status"] == "certified" and doc["verdict"] == "certified"
    assert ctl["ultimate"]["bounds"]["e_ult"][0] <= 0.06
    assert all(u <= t for u, t in zip(ctl["torque"]["upper"], [900.0, 500.0], strict=True))
    res = verify_certificate(Certificate(copy.deepcopy(doc)))
    assert res.valid, res.message
    for path, val in ((("ultimate", "R"), [1.0, 1.0]), (("ultimate", "bounds", "S_all"), 1e-4),
                      (("torque", "upper"), [100.0, 100.0])):
        bad = copy.deepcopy(doc)
        node = bad["controller"]
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = val
        bad["integrity"]["digest"] = _digest(bad)     # a tamperer can recompute the checksum
        r = verify_certificate(Certificate(bad))
        assert not r.valid
        assert "controller" in {c["name"] for c in r.failures if c.get("run", True)}


# ----------------------------------------------------------------------------------------------
# issue 13, session 4: in-layer band, tube inertia, per-joint band, reversal windows
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("phi", [0.05, 0.2])
def test_one_dof_in_layer_band_bounds_the_zoh_loop(phi):
    """In the layer the held term is -(k/phi) S(t_k); S(t) = (1 - lambda) S(t_k) + delta with
    |delta| <= h sup|dS without the own held term| = h (kv S_max + R/m): the cover with b_in =
    that / (1 - theta), theta = h k/(phi m), still contains the ZOH loop's tail (1-DOF: V = m S^2/2,
    ultimate |S| <= r_Omega exactly) and is strictly tighter than the plain band."""
    m, kv, k, R, h = 1.0, 2.0, 10.0, 4.0, 2e-3
    S_max = 1.0
    band = h * (kv * m * S_max + k + R) / m
    theta = h * k / (phi * m)
    b_in = h * (kv * m * S_max + R) / m / (1 - theta)
    r_old, _ = omega_radius(kv * m, [R], [k], [phi], band=[band])
    r_new, _ = omega_radius(kv * m, [R], [k], [phi], band=[(band, b_in)])
    S = _simulate_zoh(m, kv, k, phi, R, 0.5, h, t_end=3.0)
    assert np.abs(S).max() <= S_max
    assert np.abs(S[len(S) // 2:]).max() <= r_new
    assert r_new < r_old
    b = ultimate_bounds([R], [k], [phi], kv=kv, gamma=2.0, mu0_min=m, mu_min=m, mu_max=m, S0=0.5,
                        e0=[0.0], band=[band], band_in=[b_in])
    assert b.r_omega == pytest.approx(r_new, rel=1e-12) and b.detail["in_layer_band"] == [True]


def test_tube_inertia_contains_sampled_matrices():
    """sup|M_ij| and sup|(M^-1)_ij| over box x time x tube (arb) dominate numpy at random points
    (NumPy inverse: an identity check), and the diagonal of M^-1 is within 15 % of the sampled
    maxima."""
    from rctc.bound.sampled import tube_inertia
    from rctc.problem.config import load_config
    p = load_config("light-payload").problem
    E = np.array([0.02, 0.08])
    met = tube_inertia(p, E, mu_min=0.6191457257646757, cells=128)
    rng = np.random.default_rng(21)
    t = rng.uniform(*p.trajectory.t_range, 400)
    q = p.trajectory.q_d(t) + rng.uniform(-1, 1, (400, 2)) * E
    th = p.box.full(p.box.sample(rng, 400))
    M = p.manipulator.M(q, th)
    Mi = np.linalg.inv(M)
    assert np.all(np.abs(M).max(axis=0) <= np.array(met["M_abs"]))
    assert np.all(np.abs(Mi).max(axis=0) <= np.array(met["Minv_abs"]))
    assert np.all(np.array(met["Minv_diag"]) <= 1.15 * np.abs(Mi).max(axis=0).diagonal())
    assert met["Minv_diag"][0] < 0.2 / 0.6191457257646757    # joint 1: 5x sharper than 1/mu_min


def test_window_gaps_periodic_wrap():
    from rctc.bound.ultimate import _gaps
    tau, gap, g = _gaps([[0.4, 0.6], [1.4, 1.6]], (0.0, 2.0), True)
    assert (tau, gap, g) == pytest.approx((0.2, 0.8, 1.0))
    tau, gap, g = _gaps([[1.9, 2.1]], (0.0, 2.0), True)          # one window across the boundary
    assert (tau, gap, g) == pytest.approx((0.2, 1.8, 2.0))
    assert _gaps([[0.4, 0.6]], (0.0, 2.0), False)[1] == math.inf


@pytest.mark.slow
def test_light_payload_zoh_band_holds_in_simulation():
    """The per-joint band |S_i(t) - S_i(t_k)| <= b_i (and the quiet band away from reversal
    windows) dominates a 1 ms zero-order-hold simulation of light-payload that stays in the tube."""
    from rctc.bound.sampled import sampled_perturbation
    from rctc.problem.config import load_config
    from rctc.problem.core import Gains
    from rctc.sim.closed_loop import simulate
    from rctc.sim.controllers import RobustComputedTorque
    from rctc.sim.disturbance import Disturbance
    p = load_config("light-payload").problem
    k, phi, h, s = np.array([150.0, 120.0]), 0.3, 1e-3, 0.156
    p = p.with_gains(Gains(20.0, 10.0, tuple(k)))
    E, dE = tube_of(p, s)
    sp = sampled_perturbation(p, E, dE, h=h, R=[27.76, 8.44], k=k, S_bound=s, mu_min=0.6191457257646757,
                              cells=256, phi=phi)
    X = p.box.vertices()
    e0 = np.tile(np.asarray(p.e0, float), (X.shape[0], 1))
    res = simulate(p, RobustComputedTorque(kp=20.0, kv=10.0, k=k, boundary_layer=phi), p.box.full(X),
                   t_final=2.0, dt=h / 10, e0=e0, de0=np.zeros_like(e0), sample_period=h,
                   disturbance=Disturbance.worst_case(p.disturbance_bound), record=True, record_every=1)
    S = p.gains.gamma * res.e + res.de
    assert np.all(np.abs(res.e) <= E) and np.all(np.abs(res.de) <= dE) and np.all(np.abs(S) <= s)
    Sk = S[(np.arange(len(res.t)) // 10) * 10]
    drift = np.abs(S - Sk).max(axis=1)                       # (n_steps, n) over the batch
    assert np.all(drift.max(axis=0) <= sp.band)
    win = sp.detail["windows"]
    quiet_t = np.ones(len(res.t), bool)
    for a, b in win:                                        # the windows (and the wrap) excluded
        tt = res.t % 2.0
        quiet_t &= ~((tt >= a - 2 * h) & (tt <= b)) & ~((tt + 2.0 >= a - 2 * h) & (tt + 2.0 <= b))
    assert np.all(drift[quiet_t].max(axis=0) <= np.array(sp.detail["quiet"]["band"]))


def test_one_dof_windowed_bound_holds_on_a_pulsed_ode():
    """1-DOF m dS = -kv m S - k sat(S/phi) + r(t), |r| <= R_q outside periodic windows of length
    tau and <= R_b inside (the held Coulomb sign's pulse), worst case r = R(t) sgn(S); e' = -gamma e
    + S.  The windowed bound (V_top after a window, T_back back to the quiet level, e filtered)
    dominates the ODE, is below the time-uniform bound, and its quiet level is reached."""
    from rctc.bound.ultimate import windowed_bounds
    m, kv, k, phi, gam = 1.0, 2.0, 30.0, 0.2, 2.0
    R_q, R_b, tau, P = 5.0, 25.0, 0.05, 1.0
    met = {"M_abs": [[m]], "Minv_diag": [1 / m]}
    kw = dict(kv=kv, gamma=gam, mu0_min=m, mu_min=m, mu_max=m, S0=0.0, e0=[0.0], metric=met,
              S0_joint=[0.0])
    big = ultimate_bounds([R_b], [k], [phi], **kw)
    quiet = {"R": [R_q], "W": [0.0], "band": [0.0], "band_in": [0.0]}
    w = windowed_bounds(big, [R_b], [0.0], [0.0], quiet, [[0.45, 0.45 + tau]], t_range=(0.0, P),
                        periodic=True, k=[k], phi=[phi], **kw)
    assert w is not None and w.detail["ultimate_route"] == "windows"
    assert w.e_ult[0] < big.e_ult[0] and w.S_all_joint[0] <= big.S_all_joint[0]
    dt = 1e-4
    S, e, Smax, emax = 0.0, 0.0, 0.0, 0.0
    for i in range(int(round(4.0 / dt))):
        t = i * dt
        R = R_b if (t % P) >= 0.45 and (t % P) < 0.45 + tau else R_q

        def f(x, R=R):
            return (-kv * m * x - k * np.clip(x / phi, -1, 1) + R * (1.0 if x >= 0 else -1.0)) / m
        k1 = f(S)
        k2 = f(S + 0.5 * dt * k1)
        k3 = f(S + 0.5 * dt * k2)
        k4 = f(S + dt * k3)
        S_new = S + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        e += dt * (-gam * e + 0.5 * (S + S_new))
        S = S_new
        Smax = max(Smax, abs(S))
        if t >= w.T_e:
            emax = max(emax, abs(e))
    assert Smax <= w.S_all_joint[0]
    assert emax <= w.e_ult[0]
    # the pulse is really felt: the ODE exceeds the quiet stationary value R_q phi / (k + kv m phi)
    assert Smax > R_q * phi / (k + kv * m * phi) * 1.5
