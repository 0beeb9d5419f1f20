"""Unit tests of the control laws (rctc.sim.controllers) against hand-computed torques.

Hand computation (units SI): a constant nominal model ``M0 = [[2, 0.5], [0.5, 1]]`` kg m^2,
``h0 = C0 dq + F0 + G0 = [1.5, -0.5]`` N m, ``G0 = [3, 4]`` N m; gains ``kp = 5``, ``kv = 3``
(``gamma = 5/3``); state ``e = [0.1, -0.2]`` rad, ``de = [0.3, 0.2]`` rad/s, ``ddq_d = [1, 2]``:

    a      = ddq_d - kp e - kv de = [1 - 0.5 - 0.9, 2 + 1.0 - 0.6] = [-0.4, 2.4]
    M0 a   = [2(-0.4) + 0.5(2.4), 0.5(-0.4) + 2.4] = [0.4, 2.2]
    u_CTC  = M0 a + h0 = [1.9, 1.7]                                        (paper eq. 8)
    S      = gamma e + de = [1/6 + 0.3, -1/3 + 0.2] = [7/15, -2/15]        (eq. 14)

Robust law with ``k = [10, 20]``: corrected ``u_CTC - k sign(S) = [-8.1, 21.7]``; as printed in
eq. (13) ``u_CTC + k sign(S) = [11.9, -18.3]``.  Boundary layer ``phi = 1``:
``sat(S) = S``, ``u = [1.9 - 10 (7/15), 1.7 + 20 (2/15)] = [-2.7667, 4.3667]``.  PD + gravity
with ``kp = 100``, ``kv = 20``: ``-100 e - 20 de + G0 = [-13, 20]``.
"""
from __future__ import annotations

import numpy as np
import pytest

from rctc.errors import InputError
from rctc.problem.core import Gains, Problem
from rctc.sim import Disturbance, simulate
from rctc.sim.controllers import (
    KIND_CTC,
    KIND_PDG,
    KIND_SAT,
    KIND_SIGN,
    ComputedTorque,
    NominalModel,
    PDGravity,
    RobustComputedTorque,
    controller_from_gains,
    sat,
)
from rctc.sim.expressions import DynamicsExpressions
from rctc.sim.numpy_backend import nominal_model

M0 = np.array([[2.0, 0.5], [0.5, 1.0]])
H0 = np.array([1.5, -0.5])
G0 = np.array([3.0, 4.0])
E = np.array([0.1, -0.2])
DE = np.array([0.3, 0.2])
DDQD = np.array([1.0, 2.0])
Q = DQ = np.zeros(2)  # the constant model does not depend on the state
U_CTC = np.array([1.9, 1.7])


def _const_model() -> NominalModel:
    def m0(q):
        return np.broadcast_to(M0, np.shape(q)[:-1] + (2, 2))

    def h0(q, dq):
        return np.broadcast_to(H0, np.shape(q))

    def g0(q):
        return np.broadcast_to(G0, np.shape(q))

    return NominalModel(m0, h0, g0)


NOM = _const_model()


def test_computed_torque_matches_hand_computation():
    tau = ComputedTorque(5.0, 3.0).torque(E, DE, Q, DQ, DDQD, NOM)
    np.testing.assert_allclose(tau, U_CTC, rtol=0, atol=1e-12)


def test_sliding_variable_is_gamma_e_plus_de():
    S = RobustComputedTorque(5.0, 3.0, 0.0).sliding_variable(E, DE)
    np.testing.assert_allclose(S, [7.0 / 15.0, -2.0 / 15.0], rtol=0, atol=1e-15)


def test_robust_corrected_sign_is_minus_k_sign_S():
    tau = RobustComputedTorque(5.0, 3.0, [10.0, 20.0]).torque(E, DE, Q, DQ, DDQD, NOM)
    np.testing.assert_allclose(tau, [-8.1, 21.7], rtol=0, atol=1e-12)


def test_robust_printed_sign_is_plus_k_sign_S():
    law = RobustComputedTorque(5.0, 3.0, [10.0, 20.0], sign_convention="printed")
    np.testing.assert_allclose(law.torque(E, DE, Q, DQ, DDQD, NOM), [11.9, -18.3], rtol=0,
                               atol=1e-12)


def test_corrected_switching_term_opposes_S_and_printed_pushes_it():
    """The switching part ``tau - u_CTC`` has ``S_i (tau - u_CTC)_i = -k_i |S_i| < 0`` for the
    corrected law (it drives S to 0 in ``M dS/dt = ... + tau - ...``) and ``+k_i |S_i|`` printed."""
    rng = np.random.default_rng(3)
    e, de = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    ddqd = rng.normal(size=(50, 2))
    k = np.array([7.0, 3.0])
    ctc = ComputedTorque(5.0, 3.0).torque(e, de, Q, DQ, ddqd, NOM)
    S = (5.0 / 3.0) * e + de
    for conv, sgn in (("corrected", -1.0), ("printed", 1.0)):
        sw = RobustComputedTorque(5.0, 3.0, k, sign_convention=conv).torque(e, de, Q, DQ, ddqd,
                                                                            NOM) - ctc
        np.testing.assert_allclose(S * sw, sgn * k * np.abs(S), rtol=1e-12, atol=1e-12)


def test_boundary_layer_uses_sat_of_S_over_phi():
    wide = RobustComputedTorque(5.0, 3.0, [10.0, 20.0], boundary_layer=1.0)
    np.testing.assert_allclose(wide.torque(E, DE, Q, DQ, DDQD, NOM),
                               [1.9 - 10.0 * 7.0 / 15.0, 1.7 + 20.0 * 2.0 / 15.0], atol=1e-12)
    # |S_i / phi| > 1 on both joints: saturated, the same torque as the pure sign law
    thin = RobustComputedTorque(5.0, 3.0, [10.0, 20.0], boundary_layer=0.1)
    np.testing.assert_allclose(thin.torque(E, DE, Q, DQ, DDQD, NOM), [-8.1, 21.7], atol=1e-12)
    assert wide.kind_code == KIND_SAT and not wide.is_discontinuous


def test_sat_clips_to_unit_interval():
    x = np.array([-3.0, -1.0, -0.5, 0.0, 0.25, 1.0, 7.0])
    np.testing.assert_array_equal(sat(x), [-1.0, -1.0, -0.5, 0.0, 0.25, 1.0, 1.0])


def test_pd_gravity_matches_hand_computation():
    tau = PDGravity(100.0, 20.0).torque(E, DE, Q, DQ, DDQD, NOM)
    np.testing.assert_allclose(tau, [-13.0, 20.0], rtol=0, atol=1e-12)


def test_batched_torque_equals_row_by_row():
    rng = np.random.default_rng(7)
    e, de, ddqd = (rng.normal(size=(6, 2)) for _ in range(3))
    law = RobustComputedTorque(5.0, 3.0, [4.0, 9.0])
    batch = law.torque(e, de, np.zeros((6, 2)), np.zeros((6, 2)), ddqd, NOM)
    rows = [law.torque(e[i], de[i], Q, DQ, ddqd[i], NOM) for i in range(6)]
    np.testing.assert_allclose(batch, np.stack(rows), rtol=0, atol=1e-12)


def test_kernel_parameters_layout_and_codes():
    """``[kp(n), kv(n), k(n), gamma(n), switch_sign, phi]`` as read by the C kernel."""
    p = RobustComputedTorque(5.0, 3.0, [10.0, 20.0]).kernel_parameters(2)
    np.testing.assert_allclose(p, [5, 5, 3, 3, 10, 20, 5 / 3, 5 / 3, -1.0, 0.0], atol=1e-15)
    p = RobustComputedTorque(5.0, 3.0, 2.0, "printed", 0.5).kernel_parameters(2)
    np.testing.assert_allclose(p[-2:], [1.0, 0.5])
    assert ComputedTorque().kind_code == KIND_CTC and PDGravity().kind_code == KIND_PDG
    assert RobustComputedTorque().kind_code == KIND_SIGN
    np.testing.assert_array_equal(ComputedTorque().k_vector(2), [0.0, 0.0])


@pytest.mark.parametrize("make, field", [
    (lambda: ComputedTorque(-5.0, 3.0), "gains.kp"),
    (lambda: ComputedTorque(5.0, 0.0), "gains.kv"),
    (lambda: RobustComputedTorque(5.0, 3.0, -1.0), "gains.k"),
    (lambda: RobustComputedTorque(5.0, 3.0, 1.0, sign_convention="plus"), "sign_convention"),
    (lambda: RobustComputedTorque(5.0, 3.0, 1.0, boundary_layer=0.0), "boundary_layer"),
    (lambda: PDGravity(np.nan, 1.0), "gains.kp"),
    (lambda: controller_from_gains(Gains(5.0, 3.0, 1.0), "pid"), "controller"),
    (lambda: controller_from_gains(Gains(5.0, 3.0, 1.0), "boundary_layer"), "boundary_layer"),
])
def test_bad_parameters_name_the_field(make, field):
    with pytest.raises(InputError) as err:
        make()
    assert err.value.field == field


def test_controller_from_gains_kinds():
    g = Gains(5.0, 3.0, 15.0)
    assert controller_from_gains(g, "ctc") == ComputedTorque(5.0, 3.0)
    r = controller_from_gains(g)
    assert isinstance(r, RobustComputedTorque) and r.sign_convention == "corrected"
    assert float(r.k_vector(2)[0]) == 15.0
    assert controller_from_gains(g, "boundary_layer", boundary_layer=0.2).boundary_layer == 0.2


@pytest.mark.parametrize("conv", ["corrected", "printed"])
def test_simulator_applies_the_same_torque_at_the_first_sample(conv):
    """The recorded torque at t = 0 of both back ends equals ``torque()`` with the derived
    nominal model of the paper arm (a wrong sign or gain layout in the kernel fails here)."""
    p = Problem.paper()
    law = RobustComputedTorque(5.0, 3.0, [30.0, 12.0], sign_convention=conv)
    e0, de0 = np.array([0.05, -0.02]), np.array([0.1, 0.3])
    tr = p.trajectory
    t0 = np.zeros(1)
    q, dq = tr.q_d(t0)[0] + e0, tr.dq_d(t0)[0] + de0
    nm = nominal_model(DynamicsExpressions.from_manipulator(p.manipulator), p.box.nominal)
    want = law.torque(e0[None], de0[None], q[None], dq[None], tr.ddq_d(t0), nm)[0]
    for backend in ("numpy", "auto"):
        r = simulate(p, law, None, t_final=0.01, dt=1e-3, e0=e0, de0=de0, backend=backend,
                     disturbance=Disturbance.constant([0.0, 0.0]))
        np.testing.assert_allclose(r.tau[0, 0], want, rtol=1e-12, atol=1e-10)
