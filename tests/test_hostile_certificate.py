"""Hostile certificates (issue 10, item 5): a certificate is data, never code.

A real certificate (the shipped light-payload example, simulation disabled: cheap) gets the payload
``__import__('os').system('touch pwned')`` in every string field that ``verify`` or ``report``
reads, one field at a time, with the checksum recomputed (a forger can do that) so that the deeper
checks are exercised.  Expected, for every field: no file ``pwned`` is created (by verify, by the
report, or by the CLI), verify is invalid and its first failed check names the field, and the
report carries the INVALID CERTIFICATE banner.  Strings under ``unverified`` are never read by
verify: there the payload must be inert (no file) and rendered escaped.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from markupsafe import escape

from rctc.certificate import certify, render_report, report_checks, verify_certificate
from rctc.certificate.document import _digest
from rctc.cli import main
from rctc.problem.config import config_from_dict, input_hash, load_config

INJ = "__import__('os').system('touch pwned')"


@pytest.fixture(scope="module")
def cert() -> dict:
    d = copy.deepcopy(load_config("light-payload").resolved)
    d["simulation"]["enabled"] = False
    c = certify(config_from_dict(d))
    assert c.verdict == "certified"
    return c.to_dict()


def _leaves(x, path=()):
    """Paths of every string leaf."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, path + (i,))
    elif isinstance(x, str):
        yield path


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _inject(d: dict, path, value=INJ, *, reseal=True) -> dict:
    d = copy.deepcopy(d)
    cur = d
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    if reseal and path != ("integrity", "digest"):
        d["integrity"]["digest"] = _digest(d)
    return d


def _names_field(first: dict, path) -> bool:
    """The first failed check names the edited field (config fields: by the config validator's
    field path, or by the input-hash mismatch of the edited config)."""
    msg = first["message"]
    if path[0] == "config":
        rel = _dotted(path[1:])
        return first["name"] == "config" and (rel in msg or "input_hash" in msg)
    return _dotted(path) in msg


def test_every_string_field_is_inert_and_named(cert, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    paths = [p for p in _leaves(cert) if p[0] != "unverified"]
    assert len(paths) >= 30          # config, steps, reasons, law, lmi, partition, versions, ...
    assert ("config", "trajectory", "q_d", 0) in paths and ("steps", "bound", "message") in paths
    for i, path in enumerate(paths):
        d = _inject(cert, path)
        res = verify_certificate(d)
        assert not Path("pwned").exists(), f"verify ran code from {_dotted(path)}"
        assert not res.valid, _dotted(path)
        first = res.first_failure
        assert first is not None and _names_field(first, path), (_dotted(path), first)
        files = render_report(d, tmp_path / f"r{i}", _write=False)
        assert not Path("pwned").exists(), f"report ran code from {_dotted(path)}"
        assert "INVALID CERTIFICATE" in files["report.md"].split("\n", 1)[0]
        assert '<div class="invalid">INVALID CERTIFICATE' in files["report.html"]
        assert not any(k.startswith("plots/") for k in files)      # nothing evaluated for plots


def test_structural_failure_stops_verification(cert, tmp_path, monkeypatch):
    """After a failed config check no later check runs (they are listed as 'not run')."""
    monkeypatch.chdir(tmp_path)
    d = _inject(cert, ("config", "trajectory", "q_d", 0))
    d["input_hash"] = input_hash(d["config"])         # a consistent forgery of the config
    d["integrity"]["digest"] = _digest(d)
    res = verify_certificate(d)
    first = res.first_failure
    assert first["name"] == "config" and "trajectory.q_d[0]" in first["message"]
    later = [c for c in res.checks if c["name"] not in ("schema", "integrity", "config")]
    assert later and all(not c["run"] and c["message"].startswith("not run: config") for c in later)
    assert not Path("pwned").exists()


@pytest.mark.parametrize("path", [("config", "trajectory", "q_d", 1), ("steps", "inertia", "message"),
                                  ("reasons",), ("partition", "dims", 0), ("lmi", "inertia_true", "status")])
def test_cli_verify_and_report_exit_1(cert, tmp_path, monkeypatch, capsys, path):
    monkeypatch.chdir(tmp_path)
    d = _inject(cert, path, [INJ] if path == ("reasons",) else INJ)
    f = tmp_path / "hostile.json"
    f.write_text(json.dumps(d))
    assert main(["verify", str(f)]) == 1
    out = capsys.readouterr().out
    assert "INVALID" in out and "[FAIL]" in out and "Traceback" not in out
    assert main(["report", str(f), "--out", str(tmp_path / "rep")]) == 1
    cap = capsys.readouterr()
    assert cap.err.startswith("rctc report: INVALID CERTIFICATE") and "Traceback" not in cap.err
    assert "INVALID CERTIFICATE" in (tmp_path / "rep" / "report.md").read_text().split("\n", 1)[0]
    assert not Path("pwned").exists()


def test_unverified_notes_are_inert(cert, tmp_path, monkeypatch):
    """``unverified`` is never read by verify; the report shows it escaped, labelled unverified."""
    monkeypatch.chdir(tmp_path)
    paths = [p for p in _leaves(cert) if p[0] == "unverified"]
    assert ("unverified", "bound", "message") in paths
    for path in paths:
        d = _inject(cert, path)
        assert report_checks(d).valid, _dotted(path)
        files = render_report(d, tmp_path / "u", _write=False)
        assert not Path("pwned").exists()
        if path in (("unverified", "bound", "message"), ("unverified", "tube_reason")):
            h = files["report.html"]
            assert str(escape(INJ)) in h and INJ not in h        # shown as text, escaped (jinja2)
            assert "Unverified notes" in files["report.md"]


def test_non_finite_numbers_are_rejected(cert, tmp_path, capsys):
    """NaN/inf is never data: the CLI refuses the file (exit 2, one line), the API names the field."""
    d = copy.deepcopy(cert)
    d["rho"]["per_joint"][0]["upper"] = float("nan")
    f = tmp_path / "nan.json"
    f.write_text(json.dumps(d))                       # Python writes the non-standard NaN literal
    assert main(["verify", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "non-finite" in err[0]
    d["integrity"]["digest"] = _digest(copy.deepcopy(cert))
    res = verify_certificate(d)
    assert res.first_failure["name"] == "schema"
    assert "rho.per_joint[0].upper" in res.first_failure["message"]
