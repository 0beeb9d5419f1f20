"""derivations/model_audit.py: the computed findings on the paper's eq. (37), and the report.

Reference values are hand derivations of the point-mass two-link arm (lc_i = l_i, I_i = 0), with
h = m2 l1 l2 sin q2: Christoffel C = [[-h dq2, -h (dq1 + dq2)], [h dq1, 0]] (Spong et al.,
Sec. 7.4.2), so for the printed structure [[-2b dq2, -z dq2], [b dq1, 0]] to give the right C dq
one needs b = z = h.
"""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest
import sympy as sp

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="module")
def mod():
    return importlib.import_module("derivations.model_audit")


@pytest.fixture(scope="module")
def audit(mod):
    return mod.audit_printed_model(with_three_link=True)


def test_printed_inertia_and_gravity_match(audit):
    for name in ("A11", "A12", "A22", "G1", "G2", "F1", "F2", "C22"):
        assert audit.entry(name).match, name
    # the printed A needs lc = l: with general lc, I the entries differ
    assert not audit.entry("A22 (general lc, I)").match


def test_printed_coriolis_entries_do_not_match(audit):
    from rctc.model.planar import derive_dynamics
    sd = derive_dynamics(2)
    m2, l1, l2 = (sd.sym(s) for s in ("m2", "l1", "l2"))
    h = m2 * l1 * l2 * sp.sin(sd.q[1])
    for name in ("C11", "C12", "C21"):
        assert not audit.entry(name).match, name
    # derived entry is the hand Christoffel entry
    assert sp.expand(audit.entry("C11").derived + h * sd.dq[1]) == 0
    assert sp.expand(audit.entry("C21").derived - h * sd.dq[0]) == 0
    assert not audit.entrywise_consistent
    assert sp.simplify(audit.b_should - h) == 0 and sp.simplify(audit.z_should - h) == 0
    assert audit.b_ratio == 2
    assert sp.simplify(audit.z_ratio - sd.sym("m1") / m2) == 0
    assert not audit.coriolis_vector_printed_ok
    assert audit.coriolis_vector_max_on_paper_trajectory > 1.0


def test_skew_symmetry_findings(audit):
    printed = audit.skew["printed C (printed b, z)"]
    corrected = audit.skew["printed structure, corrected b, z"]
    christoffel = audit.skew["Christoffel C (derived)"]
    assert not printed["skew"] and not printed["energy_identity"]
    assert not corrected["skew"] and corrected["energy_identity"]
    assert christoffel["skew"] and christoffel["energy_identity"]
    # counterexample at the paper arm, q2 = pi/2, dq = (0, 1), S = (1, 0): by hand S^T N S =
    # N11 = dM11/dt - 2 C11 = -2h + 8h = 6h with h = m2 l1 l2 = 1.76  -> 10.56 (printed b, z)
    assert printed["counterexample"]["S^T N S"] == pytest.approx(6 * 2 * 1.1 * 0.8, rel=1e-12)
    # corrected b, z: N11 = -2h + 4h = 2h = 3.52
    assert corrected["counterexample"]["S^T N S"] == pytest.approx(2 * 2 * 1.1 * 0.8, rel=1e-12)


def test_lc_choice_is_what_the_printed_inertia_implies(audit):
    from rctc.model.planar import derive_dynamics
    sd = derive_dynamics(2)
    ch = {str(k): v for k, v in audit.lc_choice.items()}
    assert ch["lc1"] == sd.sym("l1") and ch["lc2"] == sd.sym("l2")
    assert ch["I1"] == 0 and ch["I2"] == 0 and audit.lc_choice_unique_with_I1_zero


def test_three_link_path(audit):
    assert audit.three_link["n_base"] == 15
    assert all(r["status"] == "proved" for r in audit.three_link["results"])


def test_script_writes_the_committed_report(mod, tmp_path):
    out = tmp_path / "model-audit.md"
    assert mod.main(["--out", str(out), "--json", str(tmp_path / "audit.json")]) == 0
    text = out.read_text()
    assert "Printed terms that do not: C11, C12, C21." in text
    assert "| printed C (printed b, z) | **no** |" in text
    committed = ROOT / "reports" / "model-audit.md"
    assert committed.read_text() == text, "reports/model-audit.md is stale: run " + mod.COMMAND
