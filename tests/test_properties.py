"""Tests of rctc.model.properties: every property holds for the derived models (2 and 3 links) and each
check *fails* on a model or factorisation built to violate it.

References: the identities are textbook facts of Euler–Lagrange models (Spong, Hutchinson,
Vidyasagar, *Robot Modeling and Control*, Sec. 7.5: skew-symmetry of dM/dt - 2C for the Christoffel
C, passivity / energy conservation, linearity in the parameters); the counterexample
``C_alt`` below is the printed *structure* of the paper's eq. (37) with coefficients chosen so that
``C_alt dq`` is right (see derivations/model_audit.py).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from rctc.errors import InputError
from rctc.model.planar import Manipulator, derive_dynamics, paper_arm, planar_arm
from rctc.model.properties import (
    check_coriolis_vector,
    check_energy_balance,
    check_mass_matrix_spd,
    check_properties,
    check_regressor_identity,
    check_skew_symmetry,
    prove_coriolis_vector,
    prove_energy_balance,
    prove_gravity_gradient,
    prove_mass_matrix_spd,
    prove_regressor_identity,
    prove_skew_symmetry,
    trig_is_zero,
    trig_normal_form,
)
from rctc.problem.core import ParameterBox


def three_link_arm() -> Manipulator:
    return planar_arm((3.0, 2.0, 1.0), (1.0, 0.8, 0.6), coms=(0.45, 0.35, 0.3),
                      inertias=(0.25, 0.11, 0.03), viscous=(1.0, 0.8, 0.5),
                      coulomb=(2.0, 1.5, 1.0), name="three_link")


def alt_factorisation(sd):
    """Eq. (37)'s printed C structure with b = z = m2 l1 lc2 sin q2: right C dq, not Christoffel."""
    h = sd.sym("m2") * sd.sym("l1") * sd.sym("lc2") * sp.sin(sd.q[1])
    dq1, dq2 = sd.dq
    return sp.Matrix([[-2 * h * dq2, -h * dq2], [h * dq1, 0]])


# ----------------------------------------------------------------------------------------------
# exact trig zero test
# ----------------------------------------------------------------------------------------------
def test_trig_is_zero_decides_identities():
    a, b = sp.symbols("a b", real=True)
    x = sp.Symbol("x")
    assert trig_is_zero(sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1, [a])
    assert trig_is_zero(sp.cos(a + b) - sp.cos(a) * sp.cos(b) + sp.sin(a) * sp.sin(b), [a, b])
    assert trig_is_zero(sp.cos(2 * a) - 1 + 2 * sp.sin(a) ** 2, [a])
    assert trig_is_zero(x * (sp.sin(a) ** 4 - (1 - sp.cos(a) ** 2) ** 2), [a])
    assert not trig_is_zero(sp.sin(a) - sp.sin(b), [a, b])
    assert not trig_is_zero(sp.sin(a) ** 2 - 1, [a])
    # normal form: degree <= 1 in sin
    assert trig_normal_form(sp.sin(a) ** 3, [a]) == sp.sin(a) - sp.sin(a) * sp.cos(a) ** 2


# ----------------------------------------------------------------------------------------------
# symbolic proofs hold for the derivation (2 and 3 links)
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3])
def test_symbolic_proofs_hold(n):
    sd = derive_dynamics(n)
    for prove in (prove_mass_matrix_spd, prove_skew_symmetry, prove_energy_balance,
                  prove_gravity_gradient, prove_regressor_identity):
        res = prove(sd)
        assert res.status == "proved", (prove.__name__, res.message)
        assert res.method == "symbolic" and res.ok


def test_skew_proof_rejects_a_valid_but_non_christoffel_factorisation():
    sd = derive_dynamics(2)
    C_alt = alt_factorisation(sd)
    assert prove_coriolis_vector(sd, C_alt).status == "proved"   # C_alt dq is right ...
    res = prove_skew_symmetry(paper_arm(), C_alt)                # ... but eq. (20) fails
    assert res.status == "failed"
    # symmetric part of N = dM/dt - 2C_alt: by hand, N + N^T = [[4h dq2, -2h dq1], [-2h dq1, 0]]
    h = sd.sym("m2") * sd.sym("l1") * sd.sym("lc2") * sp.sin(sd.q[1])
    expected = sp.Matrix([[4 * h * sd.dq[1], -2 * h * sd.dq[0]], [-2 * h * sd.dq[0], 0]])
    for e in res.residual - expected:
        assert trig_is_zero(e, sd.q)
    assert res.counterexample is not None and res.numbers["nonzero_entries"] == 3


def test_coriolis_proof_rejects_a_wrong_vector():
    sd = derive_dynamics(2)
    res = prove_coriolis_vector(sd, 2 * sd.C)
    assert res.status == "failed"
    assert not trig_is_zero(res.residual[0], sd.q)


def test_mass_matrix_proof_needs_the_parameter_condition():
    # lc1 = 0 and I1 = 0: link 1 carries no inertia; M is singular at q2 = 0
    arm = planar_arm((1.0, 1.0), (1.0, 1.0), coms=(0.0, 1.0))
    res = prove_mass_matrix_spd(arm)
    assert res.status == "inconclusive" and res.numbers["links_violating_condition"] == [1]
    assert abs(np.linalg.eigvalsh(arm.M([0.3, 0.0]))[0]) < 1e-12   # the condition mattered
    assert prove_mass_matrix_spd(paper_arm()).status == "proved"


# ----------------------------------------------------------------------------------------------
# numeric checks pass on the derived models
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [paper_arm, three_link_arm], ids=["paper_arm", "three_link"])
def test_numeric_checks_pass(make):
    arm = make()
    rng = np.random.default_rng(2026)
    res = check_mass_matrix_spd(arm, n_samples=500, rng=rng)
    assert res.status == "passed" and res.numbers["min_eigenvalue"] > 0
    res = check_skew_symmetry(arm, rng=rng)
    assert res.status == "passed" and res.numbers["max_abs_symmetric_part"] < 1e-12
    res = check_regressor_identity(arm, rng=rng)
    assert res.status == "passed" and res.numbers["max_abs_difference"] < 1e-9
    res = check_coriolis_vector(arm, None, rng=rng)
    assert res.status == "passed"


def test_mass_matrix_over_the_paper_box():
    arm = paper_arm()
    box = ParameterBox.relative(arm, 0.15)
    res = check_mass_matrix_spd(arm, box=box, n_samples=2000, rng=np.random.default_rng(4))
    assert res.status == "passed"
    # closed form: det M = m2 l1^2 l2^2 (m1 + m2 sin^2 q2) > 0 and trace <= A11 + A22 at q2 = 0,
    # so eigenvalues lie in (0, max trace]; the largest trace in the box is at the upper vertex
    m1, m2, l1, l2 = 11.5, 2.3, 1.265, 0.92
    tr_max = m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2) + m2 * l2**2
    assert res.numbers["max_eigenvalue"] <= tr_max


def test_energy_balance_paper_arm():
    res = check_energy_balance(paper_arm(), n_trajectories=4, t_final=0.5,
                               rng=np.random.default_rng(8))
    assert res.status == "passed", res.message
    assert res.numbers["max_relative_drift"] <= 1e-8
    # RK4 truncation error falls ~16-fold per halving of dt (inf: already at round-off)
    assert res.numbers["drift_ratio_last_halving"] >= 8


@pytest.mark.slow
def test_energy_balance_three_link():
    res = check_energy_balance(three_link_arm(), rng=np.random.default_rng(9))
    assert res.status == "passed", res.message


def test_check_properties_report_is_json_serialisable():
    rep = check_properties(paper_arm(), symbolic=True, n_samples=50, t_final=0.25)
    assert rep.ok and rep.status == "passed"
    d = json.loads(json.dumps(rep.to_dict()))
    assert {r["name"] for r in d["results"]} >= {"mass_matrix_spd", "skew_symmetry",
                                                   "energy_balance", "regressor_identity"}
    assert rep["skew_symmetry/symbolic"].status == "proved"
    assert "| skew_symmetry | numeric | passed |" in rep.to_markdown()


# ----------------------------------------------------------------------------------------------
# numeric checks fail on broken models
# ----------------------------------------------------------------------------------------------
def test_numeric_skew_check_rejects_a_user_callable():
    arm = paper_arm()

    def C_alt(q, dq):  # same C dq as Christoffel, not skew (h = m2 l1 lc2 sin q2)
        h = 2.0 * 1.1 * 0.8 * np.sin(q[1])
        return np.array([[-2 * h * dq[1], -h * dq[1]], [h * dq[0], 0.0]])

    res = check_skew_symmetry(arm, C_alt, n_samples=50)
    assert res.status == "failed" and res.numbers["max_abs_symmetric_part"] > 1.0
    assert check_coriolis_vector(arm, C_alt, n_samples=50).status == "passed"
    # the same factorisation given symbolically
    assert check_skew_symmetry(arm, alt_factorisation(arm.symbolic), n_samples=50).status == "failed"
    # a user callable that is the Christoffel C passes
    assert check_skew_symmetry(arm, lambda q, dq: arm.C(q, dq), n_samples=50).status == "passed"


class _ScaledC(Manipulator):
    """A deliberately broken plant: C scaled by 1.5 (C dq wrong, energy no longer conserved)."""

    def C(self, q, dq, theta=None):
        return 1.5 * super().C(q, dq, theta)

    def forward_dynamics(self, q, dq, tau, theta=None):  # the textbook formula with this C
        rhs = (tau - np.einsum("...ij,...j->...i", self.C(q, dq, theta), dq)
               - self.F(dq, theta) - self.G(q, theta))
        return np.linalg.solve(self.M(q, theta), rhs[..., None])[..., 0]


class _IndefiniteM(Manipulator):
    def M(self, q, theta=None):
        M = super().M(q, theta)
        return M - 2.0 * np.eye(self.n)   # min eigenvalue of the paper arm's M is ~0.78


def test_energy_check_detects_a_wrong_coriolis_term():
    broken = _ScaledC(paper_arm().description)
    res = check_energy_balance(broken, n_trajectories=4, t_final=0.25, max_refinements=1)
    assert res.status == "failed"


def test_mass_matrix_check_detects_indefinite_M():
    res = check_mass_matrix_spd(_IndefiniteM(paper_arm().description), n_samples=100)
    assert res.status == "failed" and res.numbers["min_eigenvalue"] < 0
    assert res.counterexample is not None


def test_regressor_check_detects_a_wrong_model():
    res = check_regressor_identity(_ScaledC(paper_arm().description), n_samples=20)
    assert res.status == "failed"


# ----------------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------------
def test_bad_arguments_raise_input_error():
    arm = paper_arm()
    with pytest.raises(InputError) as ei:
        check_mass_matrix_spd(arm, n_samples=0)
    assert ei.value.field == "n_samples" and ei.value.received == 0
    with pytest.raises(InputError) as ei:
        check_skew_symmetry(arm, lambda q, dq: np.zeros((3, 3)), n_samples=3)
    assert ei.value.field == "C(q, dq).shape" and ei.value.received == (3, 3)
    with pytest.raises(InputError) as ei:
        prove_skew_symmetry(arm, sp.Matrix([[sp.Symbol("b"), 0], [0, 0]]))
    assert ei.value.field == "C" and ei.value.received == ["b"]
    with pytest.raises(InputError) as ei:
        prove_skew_symmetry(arm, sp.zeros(3, 3))
    assert ei.value.field == "C.shape"
    with pytest.raises(InputError) as ei:
        check_energy_balance(arm, dt=-1.0)
    assert ei.value.field == "dt"
    with pytest.raises(InputError) as ei:
        check_mass_matrix_spd(derive_dynamics(2))
    assert ei.value.field == "model"
    with pytest.raises(InputError) as ei:
        check_mass_matrix_spd(arm, theta=np.ones(4))
    assert ei.value.field == "theta" and ei.value.received == (4,)
    with pytest.raises(InputError) as ei:
        check_mass_matrix_spd(arm, rng="seed")
    assert ei.value.field == "rng"
