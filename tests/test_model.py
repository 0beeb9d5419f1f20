"""Tests of rctc.model.planar: exact symbolic identities, closed forms, Pinocchio cross-check, CasADi
agreement, batching and input validation.

References used below:
* Spong, Hutchinson, Vidyasagar, *Robot Modeling and Control* (2006), Sec. 7.4.2, the planar
  elbow manipulator: ``d11 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + I1 + I2``,
  ``d12 = m2 (lc2^2 + l1 lc2 cos q2) + I2``, ``d22 = m2 lc2^2 + I2``, ``h = -m2 l1 lc2 sin q2``,
  ``c11 = h dq2, c12 = h (dq1 + dq2), c21 = -h dq1, c22 = 0``, ``phi1 = (m1 lc1 + m2 l1) g cos q1 +
  m2 lc2 g cos(q1 + q2)``, ``phi2 = m2 lc2 g cos(q1 + q2)`` (typed in from the textbook).
* Pinocchio 4.x (``pin`` on PyPI) on the same arm built by hand (derivations/pinocchio_reference.py).
* The paper (Ahmed, Mary, Jasim), Section 5: the arm's parameters.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from rctc.errors import InputError  # noqa: E402
from rctc.model.planar import (  # noqa: E402
    ChainDescription,
    Link,
    Manipulator,
    derive_dynamics,
    paper_arm,
    parameter_names,
    planar_arm,
)
from rctc.model.properties import trig_is_zero  # noqa: E402

PIN_ATOL = 1e-9       # issue 2: max abs difference vs Pinocchio
CASADI_ATOL = 1e-12   # issue 2: NumPy vs CasADi
N_STATES = 200        # issue 2: >= 100 seeded random states


def three_link_arm() -> Manipulator:
    """A 3-link arm with distributed mass (lc != l, I > 0) and friction (test fixture)."""
    return planar_arm((3.0, 2.0, 1.0), (1.0, 0.8, 0.6), coms=(0.45, 0.35, 0.3),
                      inertias=(0.25, 0.11, 0.03), viscous=(1.0, 0.8, 0.5),
                      coulomb=(2.0, 1.5, 1.0), name="three_link")


def two_link_distributed() -> Manipulator:
    return planar_arm((4.0, 2.5), (1.2, 0.9), coms=(0.5, 0.42), inertias=(0.5, 0.17),
                      viscous=(2.0, 1.0), coulomb=(1.0, 0.5), name="two_link_distributed")


# ----------------------------------------------------------------------------------------------
# exact symbolic identities
# ----------------------------------------------------------------------------------------------
def test_two_link_matches_textbook_exactly():
    sd = derive_dynamics(2)
    m1, m2, l1, l2, lc1, lc2, I1, I2, g = (sd.sym(s) for s in
                                           "m1 m2 l1 l2 lc1 lc2 I1 I2 g".split())
    q1, q2 = sd.q
    dq1, dq2 = sd.dq
    c2 = sp.cos(q2)
    M_ref = sp.Matrix([[m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2,
                        m2 * (lc2**2 + l1 * lc2 * c2) + I2],
                       [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2]])
    h = -m2 * l1 * lc2 * sp.sin(q2)
    C_ref = sp.Matrix([[h * dq2, h * (dq1 + dq2)], [-h * dq1, 0]])
    G_ref = sp.Matrix([(m1 * lc1 + m2 * l1) * g * sp.cos(q1) + m2 * lc2 * g * sp.cos(q1 + q2),
                       m2 * lc2 * g * sp.cos(q1 + q2)])
    for got, ref in ((sd.M, M_ref), (sd.C, C_ref), (sd.G, G_ref)):
        for e in got - ref:
            assert trig_is_zero(e, sd.q), e
    assert sd.F == sp.Matrix([sd.sym("v1") * dq1 + sd.sym("p1") * sp.sign(dq1),
                              sd.sym("v2") * dq2 + sd.sym("p2") * sp.sign(dq2)])


def test_point_mass_two_link_det_closed_form():
    # det M = m2 l1^2 l2^2 (m1 + m2 sin^2 q2) for lc_i = l_i, I_i = 0 (by hand from eq. 37's
    # A11 A22 - A12^2; positive for all q2, singular never)
    sd = derive_dynamics(2)
    m1, m2, l1, l2 = (sd.sym(s) for s in "m1 m2 l1 l2".split())
    pm = {sd.sym("lc1"): l1, sd.sym("lc2"): l2, sd.sym("I1"): 0, sd.sym("I2"): 0}
    det = sd.M.subs(pm).det()
    assert trig_is_zero(det - m2 * l1**2 * l2**2 * (m1 + m2 * sp.sin(sd.q[1]) ** 2), sd.q)
    # and numerically on the paper arm
    arm = paper_arm()
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (50, 2))
    np.testing.assert_allclose(np.linalg.det(arm.M(q)),
                               2 * 1.1**2 * 0.8**2 * (10 + 2 * np.sin(q[:, 1]) ** 2), rtol=1e-13)


def test_one_link_is_a_pendulum():
    # single link: M = m lc^2 + I, C = 0, G = m g lc cos q (closed form)
    sd = derive_dynamics(1)
    m, lc, I, g = (sd.sym(s) for s in ("m1", "lc1", "I1", "g"))
    assert sp.expand(sd.M[0, 0] - (m * lc**2 + I)) == 0
    assert sd.C == sp.zeros(1, 1)
    assert sp.expand(sd.G[0] - m * g * lc * sp.cos(sd.q[0])) == 0


def test_three_link_inertia_matches_jacobian_form():
    # M = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i built here from the COM positions
    sd = derive_dynamics(3)
    th = dict(zip(sd.parameter_names, sd.theta, strict=True))
    q = sd.q
    M_ref = sp.zeros(3, 3)
    x = y = sp.Integer(0)
    phi = sp.Integer(0)
    for i in range(1, 4):
        phi += q[i - 1]
        pc = sp.Matrix([x + th[f"lc{i}"] * sp.cos(phi), y + th[f"lc{i}"] * sp.sin(phi)])
        Jv = pc.jacobian(sp.Matrix(q))
        Jw = sp.Matrix([[1 if k < i else 0 for k in range(3)]])
        M_ref += th[f"m{i}"] * Jv.T * Jv + th[f"I{i}"] * Jw.T * Jw
        x += th[f"l{i}"] * sp.cos(phi)
        y += th[f"l{i}"] * sp.sin(phi)
    for e in sd.M - M_ref:
        assert trig_is_zero(e, q)


def test_derivation_is_cached_and_compilation_shared():
    assert derive_dynamics(2) is derive_dynamics(2)
    a, b = paper_arm(), paper_arm(lc=(0.5, 0.4))
    assert a.symbolic is b.symbolic
    assert a.casadi.functions is b.casadi.functions  # one CasADi graph per structure
    assert a.casadi is not b.casadi  # ... bound to each arm's own default theta
    assert a.model.dynamics is b.model.dynamics


def test_parameter_order_and_paper_values():
    assert parameter_names(2) == ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2",
                                  "v1", "v2", "p1", "p2", "g")
    arm = paper_arm()  # paper Section 5; lc_i = l_i, I_i = 0 (eq. 37 is the point-mass arm)
    np.testing.assert_array_equal(arm.theta, [10, 2, 1.1, 0.8, 1.1, 0.8, 0, 0, 10, 10, 30, 30, 9.81])
    assert tuple(paper_arm(lc=(0.55, 0.4)).params()[4:6]) == (0.55, 0.4)
    th = arm.params(m2=2.3)
    assert th[1] == 2.3 and arm.theta[1] == 2.0


# ----------------------------------------------------------------------------------------------
# cross-check against Pinocchio
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pinref():
    """derivations/pinocchio_reference.py (skips when Pinocchio, ``pin`` on PyPI, is missing)."""
    pytest.importorskip("pinocchio")
    from derivations import pinocchio_reference
    return pinocchio_reference


@pytest.mark.parametrize("make", [paper_arm, two_link_distributed, three_link_arm],
                         ids=["paper_arm", "two_link_distributed", "three_link"])
def test_against_pinocchio(make, pinref):
    build_pinocchio_model, pinocchio_dynamics = pinref.build_pinocchio_model, pinref.pinocchio_dynamics
    arm = make()
    n = arm.n
    rng = np.random.default_rng(20261212)
    # several parameter sets (the model's own and random ones), 200 states in total
    thetas = [arm.theta]
    for _ in range(3):
        th = arm.theta.copy()
        th[: 4 * n] *= rng.uniform(0.7, 1.3, 4 * n)  # m, l, lc, I
        thetas.append(th)
    worst = {"M": 0.0, "C": 0.0, "G": 0.0, "rnea": 0.0, "aba": 0.0}
    for th in thetas:
        model, data = build_pinocchio_model(n, th)
        th0 = th.copy()
        th0[4 * n: 6 * n] = 0.0  # Pinocchio has no friction
        k = N_STATES // len(thetas)
        q = rng.uniform(-np.pi, np.pi, (k, n))
        dq = rng.uniform(-3, 3, (k, n))
        ddq = rng.uniform(-10, 10, (k, n))
        tau = rng.uniform(-20, 20, (k, n))
        M, C, G = arm.M(q, th0), arm.C(q, dq, th0), arm.G(q, th0)
        tau_id = arm.inverse_dynamics(q, dq, ddq, th0)
        ddq_fd = arm.forward_dynamics(q, dq, tau, th0)
        for i in range(k):
            ref = pinocchio_dynamics(model, data, q[i], dq[i], ddq=ddq[i], tau=tau[i])
            worst["M"] = max(worst["M"], np.abs(M[i] - ref["M"]).max())
            worst["C"] = max(worst["C"], np.abs(C[i] - ref["C"]).max())
            worst["G"] = max(worst["G"], np.abs(G[i] - ref["G"]).max())
            worst["rnea"] = max(worst["rnea"], np.abs(tau_id[i] - ref["rnea"]).max())
            worst["aba"] = max(worst["aba"], np.abs(ddq_fd[i] - ref["aba"]).max())
    for key, val in worst.items():
        assert val <= PIN_ATOL, (key, val)


def test_pinocchio_coriolis_is_the_christoffel_matrix_not_just_the_vector(pinref):
    # Pinocchio's C (computeCoriolisMatrix) satisfies dM/dt - 2C skew; so does ours; they must
    # agree entrywise (checked above), and a different valid factorisation must NOT agree.
    arm = paper_arm()
    model, data = pinref.build_pinocchio_model(2, arm.theta)
    q, dq = np.array([0.3, 1.1]), np.array([0.7, -0.4])
    h = 2 * 1.1 * 0.8 * np.sin(q[1])
    C_alt = np.array([[-2 * h * dq[1], -h * dq[1]], [h * dq[0], 0.0]])  # same C dq
    ref = pinref.pinocchio_dynamics(model, data, q, dq)["C"]
    np.testing.assert_allclose(C_alt @ dq, ref @ dq, atol=1e-12)
    assert np.abs(C_alt - ref).max() > 0.1


# ----------------------------------------------------------------------------------------------
# NumPy vs CasADi
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [paper_arm, three_link_arm], ids=["paper_arm", "three_link"])
def test_numpy_and_casadi_agree(make):
    arm = make()
    n, fns = arm.n, arm.casadi
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(100):
        q, dq = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n)
        ddq, tau = rng.uniform(-10, 10, n), rng.uniform(-20, 20, n)
        th = arm.theta * rng.uniform(0.85, 1.15, arm.theta.size)
        pairs = [
            (arm.M(q, th), fns.M(q, th)), (arm.C(q, dq, th), fns.C(q, dq, th)),
            (arm.G(q, th), fns.G(q, th)), (arm.F(dq, th), fns.F(dq, th)),
            (arm.inverse_dynamics(q, dq, ddq, th), fns.inverse_dynamics(q, dq, ddq, th)),
            (arm.forward_dynamics(q, dq, tau, th), fns.forward_dynamics(q, dq, tau, th)),
        ]
        for a, b in pairs:
            b = np.array(b, dtype=float).reshape(a.shape)
            worst = max(worst, np.abs(a - b).max())
    assert worst <= CASADI_ATOL, worst


# ----------------------------------------------------------------------------------------------
# numerics: batching, inverse/forward round trip, regressor
# ----------------------------------------------------------------------------------------------
def test_batched_shapes_and_broadcasting():
    arm = three_link_arm()
    rng = np.random.default_rng(3)
    q, dq = rng.normal(size=(4, 5, 3)), rng.normal(size=(4, 5, 3))
    th = arm.theta * rng.uniform(0.9, 1.1, (5, arm.theta.size))  # broadcasts over the 4
    assert arm.M(q, th).shape == (4, 5, 3, 3)
    assert arm.C(q, dq, th).shape == (4, 5, 3, 3)
    assert arm.G(q, th).shape == (4, 5, 3)
    assert arm.F(dq, th).shape == (4, 5, 3)
    assert arm.forward_dynamics(q, dq, np.zeros(3), th).shape == (4, 5, 3)
    # batched == per-state
    M = arm.M(q, th)
    np.testing.assert_allclose(M[2, 3], arm.M(q[2, 3], th[3]), rtol=0, atol=0)


@pytest.mark.parametrize("make", [paper_arm, three_link_arm], ids=["paper_arm", "three_link"])
def test_forward_inverts_inverse_dynamics(make):
    arm = make()
    rng = np.random.default_rng(11)
    q, dq = rng.uniform(-np.pi, np.pi, (500, arm.n)), rng.uniform(-3, 3, (500, arm.n))
    ddq = rng.uniform(-10, 10, (500, arm.n))
    tau = arm.inverse_dynamics(q, dq, ddq)
    np.testing.assert_allclose(arm.forward_dynamics(q, dq, tau), ddq, atol=1e-9)


@pytest.mark.parametrize("make", [paper_arm, three_link_arm], ids=["paper_arm", "three_link"])
def test_regressor_columns_are_independent(make):
    # base parameters are identifiable: stacked Y over random states has full column rank
    arm = make()
    rng = np.random.default_rng(5)
    shape = (60, arm.n)
    Y = arm.regressor(rng.uniform(-np.pi, np.pi, shape), rng.uniform(-3, 3, shape),
                      rng.uniform(-3, 3, shape), rng.uniform(-3, 3, shape))
    assert np.linalg.matrix_rank(Y.reshape(-1, arm.n_base)) == arm.n_base
    assert arm.n_base == {2: 9, 3: 15}[arm.n]  # NOTES.md: 9 for 2 links, 15 for 3


# ----------------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------------
def _raises(fn, field, expected_part, received_part=None):
    with pytest.raises(InputError) as ei:
        fn()
    err = ei.value
    assert err.field == field
    assert expected_part in err.expected
    if received_part is not None:
        assert received_part in repr(err.received) or received_part in str(err.received)
    assert str(err).startswith(f"{field}: expected ")
    return err


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_mass_raises(bad):
    _raises(lambda: planar_arm((bad, 2.0), (1.0, 1.0)), "links[0].mass", "positive"
            if np.isfinite(bad) else "finite", str(bad))


@pytest.mark.parametrize("bad", [0.0, -0.5])
def test_bad_length_raises(bad):
    _raises(lambda: planar_arm((1.0, 2.0), (1.0, bad)), "links[1].length", "positive", str(bad))


def test_bad_link_fields_raise():
    _raises(lambda: ChainDescription((Link(1.0, 1.0, com=-0.1),)), "links[0].com", "non-negative")
    _raises(lambda: ChainDescription((Link(1.0, 1.0, viscous=-1),)), "links[0].viscous", "non-negative")
    _raises(lambda: ChainDescription((Link(1.0, 1.0),), gravity=float("nan")), "gravity", "finite")
    _raises(lambda: ChainDescription(()), "links", "non-empty")
    _raises(lambda: planar_arm((1.0, 2.0), (1.0,)), "lengths", "2 values")
    _raises(lambda: derive_dynamics(0), "n", ">= 1", "0")


def test_bad_arrays_raise():
    arm = paper_arm()
    _raises(lambda: arm.M([0.1, 0.2, 0.3]), "q", "length 2", "(3,)")
    _raises(lambda: arm.M(0.1), "q", "length 2")
    _raises(lambda: arm.C([0.1, 0.2], [[1.0, 2.0, 3.0]]), "dq", "length 2", "(1, 3)")
    _raises(lambda: arm.M([0.1, float("nan")]), "q", "finite")
    _raises(lambda: arm.forward_dynamics([0, 0], [0, 0], [np.inf, 0]), "tau", "finite")
    _raises(lambda: arm.M([0.1, 0.2], theta=np.ones(5)), "theta", "length 13")
    _raises(lambda: arm.inverse_dynamics([0, 0], [0, 0], [0, 0, 0]), "ddq", "length 2")


def test_unknown_parameter_name_raises():
    arm = paper_arm()
    err = _raises(lambda: arm.params(mass1=3.0), "parameter name", "m1", "mass1")
    assert "mass1" in str(err)
    _raises(lambda: derive_dynamics(2).sym("q9"), "parameter name", "lc2", "q9")


def test_incompatible_batch_shapes_raise():
    arm = paper_arm()
    err = _raises(lambda: arm.M(np.zeros((5, 2)), np.ones((3, 13))), "q, theta", "broadcast")
    assert err.received == {"q": (5, 2), "theta": (3, 13)}
    _raises(lambda: arm.forward_dynamics(np.zeros((5, 2)), np.zeros((5, 2)), np.zeros((3, 2))),
            "q, dq, tau, theta", "broadcast")
    _raises(lambda: arm.inverse_dynamics(np.zeros((5, 2)), np.zeros((5, 2)), np.zeros((3, 2))),
            "q, dq, ddq, theta", "broadcast")
    _raises(lambda: arm.M([[0.1, 0.2], [0.3]]), "q", "real numbers")
    _raises(lambda: arm.M(["a", "b"]), "q", "real numbers")


@pytest.mark.parametrize("make", [paper_arm, three_link_arm], ids=["paper_arm", "three_link"])
def test_fused_forward_dynamics_equals_the_textbook_formula(make):
    # forward_dynamics uses a fused kernel + unrolled LDL^T; reference: numpy.linalg.solve of
    # M ddq = tau - C dq - F - G assembled from the separately compiled M, C, F, G
    arm = make()
    n = arm.n
    rng = np.random.default_rng(13)
    q, dq = rng.uniform(-np.pi, np.pi, (300, n)), rng.uniform(-3, 3, (300, n))
    dq[:50, 0] = 0.0  # Coulomb term at zero velocity (sign(0) = 0)
    tau = rng.uniform(-20, 20, (300, n))
    th = arm.theta * rng.uniform(0.85, 1.15, (300, arm.theta.size))  # batched parameters

    def ref(th_):
        rhs = (tau - np.einsum("...ij,...j->...i", arm.C(q, dq, th_), dq) - arm.F(dq, th_)
               - arm.G(q, th_))
        return np.linalg.solve(arm.M(q, th_), rhs[..., None])[..., 0]

    np.testing.assert_allclose(arm.forward_dynamics(q, dq, tau, th), ref(th), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(arm.forward_dynamics(q, dq, tau), ref(arm.theta), rtol=1e-11,
                               atol=1e-11)
    # a non-physical parameter set (negative mass: M indefinite) takes the general solver path
    bad = arm.params(m1=-50.0)
    np.testing.assert_allclose(arm.forward_dynamics(q, dq, tau, bad), ref(bad), rtol=1e-9, atol=1e-9)
    assert arm.forward_dynamics(q[0], dq[0], tau[0]).shape == (n,)


def test_planar_arm_sequence_arguments_are_checked():
    _raises(lambda: planar_arm(5.0, 1.0), "masses", "sequence", "5.0")
    _raises(lambda: planar_arm([], []), "masses", "non-empty")
    _raises(lambda: planar_arm((1.0, 2.0), (1.0, 1.0), coms=0.5), "coms", "2 values", "0.5")
    _raises(lambda: planar_arm((1.0, 2.0), (1.0, 1.0), viscous=[1.0]), "viscous", "2 values")
