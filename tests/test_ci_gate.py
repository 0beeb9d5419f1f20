"""CI gate (issue 7): the shipped examples, unmodified, give the documented exit codes.

``rctc certify light-payload`` must exit 0 (certified) and ``rctc certify heavy-payload`` must exit 1
(not certified: k = 60 against a certified k_1* of several hundred N m, rctc/examples/heavy-payload.toml).
This is the check the README's CI section recommends for users' own configs.
"""
from __future__ import annotations

import json

from rctc.certify import verify_certificate
from rctc.cli import main


def test_gate_certified_example_exits_0(tmp_path, capsys):
    out = tmp_path / "light.json"
    assert main(["certify", "light-payload", "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["verdict"] == "certified"
    assert verify_certificate(d).valid


def test_gate_not_certified_example_exits_1(tmp_path, capsys):
    out = tmp_path / "heavy.json"
    assert main(["certify", "heavy-payload", "--json", str(out), "--quiet"]) == 1
    d = json.loads(out.read_text())
    assert d["verdict"] == "not_certified"
    # not a close call: the given k is below the witnessed (attained) |rho_1|
    assert d["k_given"][0] < d["rho"]["per_joint"][0]["lower"]


def test_paper_with_k_above_k_star_is_certified(tmp_path, capsys):
    """The paper's setup with k raised above the certified k* (about 438 and 80.5 N m, see
    reports/certificates/paper) is certified: the verdict follows the gains, not the setup."""
    out = tmp_path / "p.json"
    rc = main(["certify", "--set", "gains.k=[440.0, 81.0]", "--set", "simulation.max_vertices=16",
               "--json", str(out), "--quiet"])
    d = json.loads(out.read_text())
    assert rc == 0 and d["verdict"] == "certified", d["reasons"]
    assert d["config"]["gains"]["k"] == [440.0, 81.0]
