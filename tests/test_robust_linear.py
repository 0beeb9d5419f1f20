"""Unit tests of rctc.lmi.robust_linear against closed forms.

* nominal CTC error dynamics ``e'' + kv e' + kp e = w`` (Delta = I): poles
  ``-kv/2 +- j sqrt(kp - kv^2/4)``, ``wn = sqrt(kp)``, ``zeta = kv / (2 sqrt(kp))``, DC gain
  ``1/kp`` and H-infinity norm ``1 / (kv sqrt(kp - kv^2/4))`` when ``kp > kv^2/2`` (peak of
  ``1/|kp - w^2 + j kv w|``), here also checked by a dense frequency sweep written in the test;
* bounded-real LMI on a first-order system ``x' = -a x + b w, z = c x``: H-infinity norm
  ``|b c| / a`` (the L2 gain of a stable first-order system);
* mismatch polytope of a 1-link arm with only the mass uncertain: ``Delta = M0/M = m0/m``
  exactly, independent of ``q``, so ``Delta in [1/1.1, 1/0.9]`` for ``m in m0 [0.9, 1.1]``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rctc.errors import InputError
from rctc.lmi.robust_linear import (
    bounded_real_lmi,
    error_dynamics_matrices,
    mismatch_polytope,
    nominal_error_dynamics,
)
from rctc.model.planar import paper_arm, planar_arm
from rctc.problem.core import ParameterBox

KP, KV = 5.0, 3.0


@pytest.fixture(scope="module")
def nominal():
    return nominal_error_dynamics(KP, KV, 2)


def test_error_dynamics_matrices_block_structure():
    D = np.array([[1.1, 0.2], [-0.1, 0.9]])
    A, B, C = error_dynamics_matrices(KP, KV, D)
    np.testing.assert_array_equal(A[:2, :2], 0.0)
    np.testing.assert_array_equal(A[:2, 2:], np.eye(2))
    np.testing.assert_allclose(A[2:, :2], -KP * D)
    np.testing.assert_allclose(A[2:, 2:], -KV * D)
    np.testing.assert_array_equal(B, np.vstack([np.zeros((2, 2)), np.eye(2)]))
    np.testing.assert_array_equal(C, np.hstack([np.eye(2), np.zeros((2, 2))]))


def test_nominal_poles_damping_and_frequency_closed_form(nominal):
    wd = math.sqrt(KP - KV ** 2 / 4)  # 1.6583 rad/s
    want = sorted([complex(-KV / 2, wd), complex(-KV / 2, -wd)] * 2, key=lambda p: (p.real, p.imag))
    got = sorted(np.asarray(nominal.poles), key=lambda p: (p.real, p.imag))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    np.testing.assert_allclose(nominal.natural_frequency, math.sqrt(KP), rtol=1e-12)
    np.testing.assert_allclose(nominal.damping, KV / (2 * math.sqrt(KP)), rtol=1e-12)
    assert nominal.status == "stable"
    assert nominal.dc_gain == pytest.approx(1.0 / KP, rel=1e-15)


def test_nominal_hinf_norm_closed_form_sweep_and_lmi(nominal):
    exact = 1.0 / (KV * math.sqrt(KP - KV ** 2 / 4))  # 0.201008 s^2
    w = np.linspace(0.0, 5.0, 500001)
    sweep = float(np.max(1.0 / np.abs(KP - w ** 2 + 1j * KV * w)))
    assert sweep == pytest.approx(exact, rel=1e-9)
    assert nominal.hinf_norm == pytest.approx(exact, rel=1e-12)
    assert nominal.hinf_frequency == pytest.approx(math.sqrt(KP - KV ** 2 / 2), rel=1e-12)
    # the bounded-real LMI gives a re-verified upper bound, tight to the solver's accuracy
    assert exact * (1 - 1e-9) <= nominal.lmi_gain <= exact * (1 + 1e-3)


def test_nominal_rejects_non_positive_gains():
    with pytest.raises(InputError) as err:
        nominal_error_dynamics(-1.0, KV)
    assert err.value.field == "gains.kp"
    with pytest.raises(InputError) as err:
        nominal_error_dynamics(KP, float("nan"))
    assert err.value.field == "gains.kv"


@pytest.mark.parametrize("a, b, c", [(2.0, 1.0, 3.0), (0.5, 2.0, 0.25), (10.0, 1.0, 1.0)])
def test_bounded_real_lmi_first_order_hinf_norm(a, b, c):
    r = bounded_real_lmi(np.array([[[-a]]]), np.array([[b]]), np.array([[c]]))
    exact = abs(b * c) / a
    assert r.status == "feasible"
    assert exact <= r.value <= exact * (1 + 1e-3) + 1e-9
    assert r.P.shape == (1, 1) and float(r.P[0, 0]) > 0


def test_bounded_real_lmi_polytope_takes_the_worst_vertex():
    """Vertices ``a = 2`` and ``a = 1`` (norms 1.5 and 3): a common P must serve a = 1."""
    r = bounded_real_lmi(np.array([[[-2.0]], [[-1.0]]]), np.array([[1.0]]), np.array([[3.0]]))
    assert r.status == "feasible" and 3.0 <= r.value <= 3.0 * (1 + 1e-3)


def test_bounded_real_lmi_unstable_system_is_not_feasible():
    r = bounded_real_lmi(np.array([[[1.0]]]), np.array([[1.0]]), np.array([[3.0]]))
    assert not r.feasible and r.value is None


def test_bounded_real_lmi_rejects_non_finite_input():
    with pytest.raises(InputError):
        bounded_real_lmi(np.array([[[np.nan]]]), np.array([[1.0]]), np.array([[1.0]]))


def test_mismatch_polytope_one_link_mass_box_is_exact():
    arm = planar_arm([2.0], [0.5])
    box = ParameterBox.relative(arm, 0.10, params=["m1"])
    pol = mismatch_polytope(arm, box)
    lo, hi = float(pol.lo[0, 0]), float(pol.hi[0, 0])
    assert lo <= 1 / 1.1 and hi >= 1 / 0.9           # rigorous: contains the exact range
    assert lo > 1 / 1.1 - 1e-7 and hi < 1 / 0.9 + 1e-7  # and tight (M0/M is monotone in m)
    np.testing.assert_allclose([pol.sampled_lo[0, 0], pol.sampled_hi[0, 0]], [1 / 1.1, 1 / 0.9],
                               rtol=1e-12)
    V = pol.vertices()
    assert V.shape == (2, 1, 1) and sorted(V[:, 0, 0]) == [lo, hi]


def test_mismatch_polytope_two_link_encloses_independent_samples():
    """Paper arm, only ``m2`` uncertain (+-10 %): every ``M^-1 M0`` at seeded random (q, m2),
    computed here with NumPy, lies in the enclosure; the enclosure contains the polytope's own
    sampled hull and is not vacuous (every entry within 0.25 of it; measured: at most 0.151)."""
    arm = paper_arm()
    box = ParameterBox.relative(arm, 0.10, params=["m2"])
    pol = mismatch_polytope(arm, box)
    rng = np.random.default_rng(11)
    th = box.full(rng.uniform(box.lo, box.hi, (300, 1)))
    qs = rng.uniform(-np.pi, np.pi, (300, 2))
    M = arm.M(qs, th)
    M0 = arm.M(qs, np.asarray(box.nominal_theta, dtype=float))
    D = np.linalg.solve(M, M0)
    assert np.all(D >= pol.lo) and np.all(D <= pol.hi)
    assert np.all(pol.sampled_lo >= pol.lo) and np.all(pol.sampled_hi <= pol.hi)
    assert np.all(pol.sampled_lo - pol.lo < 0.25) and np.all(pol.hi - pol.sampled_hi < 0.25)
    assert pol.vertices().shape == (16, 2, 2)


def test_nominal_error_dynamics_one_joint():
    r = nominal_error_dynamics(KP, KV, 1)
    assert r.hinf_norm == pytest.approx(1.0 / (KV * math.sqrt(KP - KV ** 2 / 4)), rel=1e-12)
