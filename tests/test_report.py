"""``rctc report`` (issue 10, items 9 and 13): a forged certificate is flagged, never rendered as
genuine; bad output paths are bad input (exit 2, one line).

The not-certified certificate is the paper's setup (Ahmed, Mary, Jasim, Section 5: k = 15 against
an attained |rho_1| of about 436 N m, NOTES.md), with the simulation disabled (cheap).
"""
from __future__ import annotations

import copy
import json
import subprocess
import sys

import pytest

from rctc.certificate import certify, render_report, report_checks, verify_certificate
from rctc.certificate.document import _digest
from rctc.certificate.messages import _sim_message
from rctc.cli import build_parser, main
from rctc.problem.config import config_from_dict, load_config


def _cfg(name: str):
    d = copy.deepcopy(load_config(name).resolved)
    d["simulation"]["enabled"] = False
    return config_from_dict(d)


@pytest.fixture(scope="module")
def paper() -> dict:
    c = certify(_cfg("paper"))
    assert c.verdict == "not_certified"
    assert c.data["rho"]["per_joint"][0]["lower"] > 15.0      # k_1 = 15 below an attained |rho_1|
    return c.to_dict()


def _write(tmp_path, d, name="c.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def _forged(paper, *, reseal: bool, clear_reasons: bool = False) -> dict:
    d = copy.deepcopy(paper)
    d["verdict"] = "certified"
    if clear_reasons:
        d["reasons"] = []
    if reseal:
        d["integrity"]["digest"] = _digest(d)
    return d


@pytest.mark.parametrize("reseal,clear,check", [(False, False, "integrity"), (True, False, "verdict"),
                                                (True, True, "text")],
                         ids=["digest-stale", "digest-recomputed", "reasons-cleared-too"])
def test_forged_verdict_is_flagged(paper, tmp_path, capsys, reseal, clear, check):
    f = _write(tmp_path, _forged(paper, reseal=reseal, clear_reasons=clear))
    out = tmp_path / "rep"
    assert main(["report", str(f), "--out", str(out)]) == 1
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"rctc report: INVALID CERTIFICATE: {check}:"), cap.err
    md = (out / "report.md").read_text()
    h = (out / "report.html").read_text()
    assert md.splitlines()[0].startswith("> **") and "INVALID CERTIFICATE" in md.splitlines()[0]
    assert f"INVALID CERTIFICATE — {check}:" in md.splitlines()[0]
    body = h.split("<body>", 1)[1]
    assert body.startswith('<div class="invalid">INVALID CERTIFICATE')       # at the top, red
    assert ".invalid{background:#c00" in h
    assert '<h1 class="certified">' not in h and "# rctc certificate" not in md
    assert not (out / "plots").exists()                                       # nothing evaluated
    # the full verify agrees
    assert not verify_certificate(json.loads(f.read_text())).valid


def test_genuine_certificate_has_no_banner(paper, tmp_path, capsys):
    f = _write(tmp_path, paper)
    assert report_checks(paper).valid
    assert main(["report", str(f), "--out", str(tmp_path / "rep")]) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    md = (tmp_path / "rep" / "report.md").read_text()
    assert md.startswith("# rctc certificate: paper — not certified") and "INVALID" not in md
    assert "Unverified notes" in md
    # the hint follows from proven facts: k_i >= U_i (rounded up) on the joints with k_i < L_i
    U = paper["k_required"]
    assert "Hint: k_i >= U_i" in md and "gains.k=[" in md
    hint = md.split("gains.k=[", 1)[1].split("]", 1)[0]
    k_hint = [float(x) for x in hint.split(",")]
    assert all(U[i] <= k_hint[i] <= U[i] * 1.001 for i in range(2)), (k_hint, U)


def test_unwritable_out_is_bad_input(paper, tmp_path, capsys):
    f = _write(tmp_path, paper)
    (tmp_path / "file.txt").write_text("a regular file")
    assert main(["report", str(f), "--out", str(tmp_path / "file.txt" / "out")]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "Traceback" not in cap.err
    assert main(["report", str(f), "--out", str(tmp_path / "file.txt")]) == 2   # a file, not a dir
    assert "Traceback" not in capsys.readouterr().err


def test_report_help_documents_the_banner_and_exit_code():
    p = build_parser()
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    text = sub.choices["report"].format_help()
    assert "INVALID CERTIFICATE" in text and "exit" in text and "1" in text


def test_inconclusive_report(tmp_path):
    """A tiny work budget leaves L_i <= k_i < U_i: the report says INCONCLUSIVE and the hint is a
    larger budget, never a gain (light-payload: k = [40, 15], L ~ [27.7, 8.0])."""
    d = copy.deepcopy(load_config("light-payload").resolved)
    d["simulation"]["enabled"] = False
    d["bound"]["work_budget"] = 30
    c = certify(config_from_dict(d))
    assert c.verdict == "inconclusive", c.reasons
    kg, U = c.data["k_given"], c.data["k_required"]
    L = [jb["lower"] for jb in c.data["rho"]["per_joint"]]
    assert all(lo <= k for lo, k in zip(L, kg, strict=True))
    assert any(k < u for k, u in zip(kg, U, strict=True))
    files = render_report(c, tmp_path, _write=False)
    md = files["report.md"]
    assert "**Verdict: INCONCLUSIVE**" in md and "bound.work_budget=300" in md
    assert "gains.k=" not in md


def test_simulation_message_when_every_run_diverged():
    """Item 13: when every run diverged the message says so and claims nothing about runs in the
    tube (the old text said '0 runs stayed in the tube ... within the bound')."""
    sm = {"cases": 134, "diverged": 134, "sliding_lost": 134, "rho_above_bound": 0, "in_tube": 0,
          "max_rho_over_upper": 1e-290, "max_rho_over_upper_in_tube": None}
    sim = {"settings": {"t_final": 1.0, "dt": 1e-3, "control_update": "stage",
                        "disturbance": "none", "rho_tolerance": 0.02},
           "summary": sm, "case_kinds": ["vertex", "witness"], "vertex_sample": None, "minimal_k": None}
    msg = _sim_message(sim, "certified")
    assert "all 134 runs diverged" in msg
    assert "tube" not in msg and "within" not in msg and "no divergence" not in msg
    sm.update(diverged=0, sliding_lost=0, in_tube=0)
    msg = _sim_message(sim, "certified")
    assert "no run stayed in the tube, so |rho| was not compared with U" in msg
    assert "within U" not in msg


def test_no_raw_html_from_a_certificate(paper, tmp_path):
    """Text in a (forged) certificate is shown as text: no tag reaches either report."""
    d = copy.deepcopy(paper)
    d["config"]["name"] = "<script>alert(1)</script>"
    d["reasons"] = ["<img src=x onerror=alert(1)>"] + d["reasons"][1:]
    files = render_report(d, tmp_path, _write=False)
    for f in ("report.md", "report.html"):
        assert "<script" not in files[f] and "<img" not in files[f], f
    assert "INVALID CERTIFICATE" in files["report.md"].splitlines()[0]


def test_report_opens_with_the_configuration_table(paper, tmp_path):
    """The first section is the configuration: nominal parameters, the box, gains, trajectory,
    disturbance and initial set, as tables in both reports."""
    files = render_report(paper, tmp_path, _write=False)
    md, h = files["report.md"], files["report.html"]
    heads = [ln for ln in md.splitlines() if ln.startswith("## ")]
    assert heads[:2] == ["## Configuration", "## Summary"]
    cfg_md = md.split("## Configuration", 1)[1].split("## Summary", 1)[0]
    assert "| m1 | 10 | 8.5 | 11.5 |" in cfg_md and "| 1 | 10 | 1.1 | 1.1 | 0 | 10 | 30 |" in cfg_md
    assert "kp = 5, kv = 3" in cfg_md and "sin(2\\*pi\\*t)" in cfg_md and "\\|tau_d,i\\| <= [1, 1]" in cfg_md
    assert h.index("<h2>Configuration</h2>") < h.index("<h2>Summary</h2>")
    assert "<tr><td>m1</td><td>10</td><td>8.5</td><td>11.5</td></tr>" in h


def test_html_escapes_every_certificate_string(paper, tmp_path):
    """autoescape: a quote or an ampersand in a string of the document is an entity in the HTML."""
    d = copy.deepcopy(paper)
    d["config"]["description"] = "a \"quoted\" & <b>bold</b> description"
    files = render_report(d, tmp_path, _write=False, checks=report_checks(paper))
    h = files["report.html"]
    assert "a &#34;quoted&#34; &amp; &lt;b&gt;bold&lt;/b&gt; description" in h and "<b>bold</b>" not in h


def test_curve_colours_are_distinct():
    """The bounds, the gain and the simulated runs never share a colour (k_given and a run were
    both green)."""
    from rctc.certificate import report as R
    assert len({R.U_COLOR, R.L_COLOR, R.K_COLOR}) == 3
    assert set(R.TRACE_COLORS).isdisjoint({R.U_COLOR, R.L_COLOR, R.K_COLOR})
    assert len(set(R.TRACE_COLORS)) == len(R.TRACE_COLORS)


def test_plots_leave_pyplot_and_the_backend_alone(paper, tmp_path):
    """Rendering uses the Figure API: pyplot is never imported and matplotlib.use never called."""
    f = _write(tmp_path, paper)
    code = ("import sys, matplotlib\n"
            "matplotlib.use = lambda *a, **k: sys.exit('matplotlib.use called')\n"
            "from rctc.certificate import load_certificate, render_report\n"
            f"files = render_report(load_certificate({str(f)!r}), {str(tmp_path / 'rep')!r})\n"
            "assert any(k.startswith('plots/') for k in files), sorted(files)\n"
            "assert 'matplotlib.pyplot' not in sys.modules\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rep" / "plots" / "gap.png").stat().st_size > 1000
