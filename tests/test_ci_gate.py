"""CI gate (issues 7 and 10): the shipped examples, unmodified, give the documented exit codes.

``rctc certify light-payload`` must exit 0 (certified) and ``rctc certify heavy-payload`` must exit 1
(not certified: k = 60 against a certified k_1* of several hundred N m, rctc/examples/heavy-payload.toml).
A work budget too small to decide (L_i <= k_i < U_i) exits 4 (inconclusive), never 1.
This is the check the README's CI section recommends for users' own configs.
"""
from __future__ import annotations

import json

import pytest

from rctc.certificate import verify_certificate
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
    # the hint (proven facts only): k_i >= U_i, U rounded up to 4 significant digits
    out_txt = capsys.readouterr().out
    assert out_txt == ""                                        # --quiet
    from rctc.certificate import Certificate
    hint = [ln for ln in Certificate(d).summary_lines() if ln.startswith("  hint:")]
    assert len(hint) == 1 and "gains.k=[" in hint[0]
    k_hint = [float(x) for x in hint[0].split("gains.k=[", 1)[1].split("]", 1)[0].split(",")]
    assert all(u <= k <= u * 1.001 for k, u in zip(k_hint, d["k_required"], strict=True))


def test_gate_inconclusive_exits_4(tmp_path, capsys):
    """light-payload (k = [40, 15], witnessed L ~ [27.7, 8.0]) with a 30-box work budget: the
    search stops with L_i <= k_i < U_i, which is undecided, not a failure of the gains."""
    out = tmp_path / "inc.json"
    rc = main(["certify", "light-payload", "--set", "bound.work_budget=30", "--set",
               "simulation.enabled=false", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 4
    d = json.loads(out.read_text())
    assert d["verdict"] == "inconclusive" and d["bound"]["status"] == "inconclusive"
    assert "INCONCLUSIVE" in text and "--set bound.work_budget=300" in text and "gains.k=" not in text
    lines = text.splitlines()
    assert all(a != b for a, b in zip(lines, lines[1:], strict=False))        # no line repeats the one above
    assert verify_certificate(d).valid


def test_paper_with_k_above_k_star_is_certified(tmp_path, capsys):
    """The paper's setup with k raised above the certified k* (about 438 and 80.5 N m, see
    reports/certificates/paper) is certified: the verdict follows the gains, not the setup."""
    out = tmp_path / "p.json"
    rc = main(["certify", "--set", "gains.k=[440.0, 81.0]", "--set", "simulation.max_vertices=16",
               "--json", str(out), "--quiet"])
    d = json.loads(out.read_text())
    assert rc == 0 and d["verdict"] == "certified", d["reasons"]
    assert d["config"]["gains"]["k"] == [440.0, 81.0]


FALSE_CERT_D1 = """name = "false-cert-d1"
[model]
gravity = 9.81
[[model.links]]
mass = 14.210680848948163
length = 0.8295648102020167
com = 0.8295648102020167
inertia = 0.0
viscous = 3.3169785942664616
coulomb = 6.132084879178424
[[model.links]]
mass = 1.5451705086128342
length = 0.7137480989756605
com = 0.09193741205053332
inertia = 0.0
viscous = 8.534672302368886
coulomb = 5.973921113844493
[uncertainty]
tie_com = true
params = ["m1", "p2"]
default_relative = 0.0
[uncertainty.relative]
m1 = 0.05
[uncertainty.absolute]
p2 = [5.973921113844493, 8.034930102988744]
[trajectory]
q_d = ["0.0 + 0.8147*sin(2*pi*1*t/1.68 + (-1.5916))", "0.0 + 0.5136*sin(2*pi*1*t/1.68 + (1.2243))"]
t_range = [0.0, 1.68]
periodic = true
[disturbance]
bound = 1.0
[initial_error]
e = [0.0191, 0.026]
de = [0.0115, 0.055]
[gains]
kp = 34.766
kv = 19.839
k = [200.0, 14.5]
[simulation]
enabled = false
"""


@pytest.mark.slow
def test_issue_10_false_certificate_is_not_certified_and_the_hint_certifies(tmp_path, capsys):
    """The config of issue 10 (once certified with U_2 = 13.946 < k_2 = 14.5, unsound): the plant
    attains |rho_2| = 15.839 with |tau_d| <= 1 inside the box and tube (Pinocchio, issue 10), so it
    must exit 1 with U_2 >= 15.839; the hint's gains (k_i >= U_i, proven sufficient for this
    tube) then certify (exit 0)."""
    cfg = tmp_path / "d1.toml"
    cfg.write_text(FALSE_CERT_D1)
    out = tmp_path / "d1.json"
    assert main(["certify", str(cfg), "--json", str(out)]) == 1
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d["verdict"] == "not_certified" and d["k_required"][1] >= 15.839
    assert d["rho"]["per_joint"][1]["lower"] > 14.5          # provably fails: k_2 below an attained value
    hint = [ln for ln in text.splitlines() if ln.startswith("  hint:")]
    assert len(hint) == 1
    k = hint[0].split("gains.k=", 1)[1].strip().strip("'")
    assert main(["certify", str(cfg), "--set", f"gains.k={k}", "--quiet"]) == 0
