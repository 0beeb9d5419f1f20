"""Rigorous peak torque of the boundary-layer law (rctc.bound.torque, issue 13).

References: the manipulator's NumPy inverse dynamics (generated from the exact SymPy M, C, G, F,
a code path independent of the straight-line program the bound evaluates), dense sampling of the
tube (an attained value can never exceed a rigorous bound), and the gravity torque of eq. (37).
"""
import numpy as np
import pytest

from rctc.bound.torque import _TauEval, check_torque_limit, gravity_at_rest, peak_torque
from rctc.errors import InputError
from rctc.problem.config import load_config


@pytest.fixture(scope="module")
def light():
    return load_config("light-payload").problem


def test_zero_tube_is_the_nominal_inverse_dynamics(light):
    p = light
    n = p.n
    tb = peak_torque(p, np.zeros(n), np.zeros(n), k=0.0, phi=0.0, rel_gap=1e-3, max_cells=4000)
    ts = np.linspace(*p.trajectory.t_range, 4001)
    th = p.manipulator.theta
    tau = p.manipulator.inverse_dynamics(p.trajectory.q_d(ts), p.trajectory.dq_d(ts), p.trajectory.ddq_d(ts),
                                         th)
    ref = np.abs(tau).max(axis=0)
    assert np.all(tb.upper >= ref)                       # rigorous
    assert np.all(tb.upper <= ref * (1 + 2e-3))          # and tight (gap 1e-3 reached)
    assert np.all(tb.lower <= ref * (1 + 1e-9))


def test_upper_bound_dominates_samples_of_the_tube(light):
    p = light
    E, dE, S = np.array([0.02, 0.02]), np.array([0.1, 0.1]), 0.1
    k, phi = np.array([40.0, 15.0]), np.array([0.01, 0.02])
    tb = peak_torque(p, E, dE, k=k, phi=phi, S_bound=S, max_cells=3000)
    ev = _TauEval(p, k, phi, S)
    rng = np.random.default_rng(11)
    m = np.zeros(2)
    for _ in range(3000):
        z = np.concatenate([[rng.uniform(*p.trajectory.t_range)], rng.uniform(-E, E), rng.uniform(-dE, dE)])
        if np.linalg.norm(p.gains.gamma * z[1:3] + z[3:]) <= S:
            m = np.maximum(m, np.abs(ev.point(z)))
    assert np.all(m <= tb.upper)
    assert np.all(tb.reachable <= tb.upper) and np.all(tb.lower <= tb.upper)
    # robust term adds at most k_i: without it the bound drops by no more than k_i (+ the gap)
    tb0 = peak_torque(p, E, dE, k=0.0, phi=phi, S_bound=S, max_cells=3000)
    assert np.all(tb.upper <= tb0.upper + k + 0.05 * tb0.upper)


def test_gravity_at_rest_closed_form(light):
    # paper arm, point masses at the link ends (eq. 37): G1 = (m1 + m2) g l1 cos q1 + m2 g l2 cos(q1 + q2);
    # q_d = 0.5 sin(pi t) has max cos at q = 0 (t = 0): G1 = ((10 + 1.5) 1.1 + 1.5 0.8) 9.81
    g = gravity_at_rest(light)
    assert g[0] == pytest.approx((11.5 * 1.1 + 1.5 * 0.8) * 9.81, rel=1e-9)
    assert g[1] == pytest.approx(1.5 * 0.8 * 9.81, rel=1e-9)


def test_torque_limit_below_gravity_is_input_error(light):
    with pytest.raises(InputError) as ei:
        check_torque_limit(light, [100.0, 50.0])
    assert ei.value.field == "controller.torque_limit[0]"
    assert "gravity" in str(ei.value)
    with pytest.raises(InputError) as ei:
        check_torque_limit(light, -1.0)
    assert ei.value.field == "controller.torque_limit"
    assert np.all(check_torque_limit(light, [500.0, 100.0]) == [500.0, 100.0])


def test_certify_with_a_torque_limit_below_gravity_is_exit_2(tmp_path, capsys):
    from rctc.cli import main
    from rctc.problem.config import resolve_config_path
    cfg = tmp_path / "c.toml"
    cfg.write_text(resolve_config_path("light-payload").read_text()
                   + "\n[controller]\ntorque_limit = [100.0, 200.0]\n")
    out = tmp_path / "out"
    assert main(["certify", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "controller.torque_limit[0]" in err and "135.869" in err and "Traceback" not in err
    assert not out.exists()                  # nothing half-written


def test_per_joint_S_bound_dominates_samples_and_never_loosens(light):
    """|S_i| <= S_i per joint (the per-joint tube of rctc.bound.ultimate): the bound dominates
    samples of that set and is at most the bound with the scalar max_i S_i (a superset)."""
    p = light
    E, dE, S = np.array([0.02, 0.08]), np.array([0.05, 0.3]), np.array([0.03, 0.12])
    k, phi = np.array([40.0, 15.0]), np.array([0.01, 0.02])
    tb = peak_torque(p, E, dE, k=k, phi=phi, S_bound=S, max_cells=2000)
    tb_s = peak_torque(p, E, dE, k=k, phi=phi, S_bound=float(S.max()), max_cells=2000)
    assert np.all(tb.upper <= tb_s.upper * (1 + 1e-12))
    ev = _TauEval(p, k, phi, S)
    rng = np.random.default_rng(12)
    m = np.zeros(2)
    for _ in range(3000):
        z = np.concatenate([[rng.uniform(*p.trajectory.t_range)], rng.uniform(-E, E), rng.uniform(-dE, dE)])
        if np.all(np.abs(p.gains.gamma * z[1:3] + z[3:]) <= S):
            m = np.maximum(m, np.abs(ev.point(z)))
    assert np.all(m <= tb.upper) and np.all(m > 0)


def test_sat_enclosure_is_clamped_outside_the_layer():
    """sat(s/phi) of a ball entirely below -phi is exactly -1 (it was the reversed interval
    [s_lo/phi, -1]: sound but k*(|s_lo|/phi - 1) too loose); above +phi exactly +1; a ball across
    the layer contains sat at its end points; a NaN ball gives [-1, 1] (all up to the ball's
    rounding radius)."""
    from types import SimpleNamespace

    from flint import arb

    from rctc.model.program import arb_interval
    ev = SimpleNamespace(phi=[0.01])
    below = _TauEval._sat(ev, arb_interval(-0.07, -0.05), 0)
    above = _TauEval._sat(ev, arb_interval(0.05, 0.07), 0)
    assert -1 - 1e-15 <= float(below.lower()) and float(below.upper()) <= -1 + 1e-15
    assert 1 - 1e-15 <= float(above.lower()) and float(above.upper()) <= 1 + 1e-15
    across = _TauEval._sat(ev, arb_interval(-0.004, 0.02), 0)
    assert float(across.lower()) <= -0.4 and abs(float(across.upper()) - 1) <= 1e-8
    assert float(across.lower()) > -0.41  # arb radii carry ~30 bits
    nan = _TauEval._sat(ev, arb("nan"), 0)
    assert float(nan.lower()) <= -1 and float(nan.upper()) >= 1
