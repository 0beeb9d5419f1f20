"""``rctc verify --recheck-budget`` / ``verify_certificate(recheck_budget=)``: the refinement
budget of the verifier's own re-check of the partition (box evaluations, a count), validated,
passed to the ``upper_bounds`` check and recorded in the verify report's ``settings``."""
from __future__ import annotations

import json

import pytest

from rctc.certificate.verify import controller as ctl
from rctc.certificate.verify import registry
from rctc.certificate.verify import upper_bounds as ub
from rctc.cli import main
from rctc.errors import InputError


@pytest.mark.parametrize("opt", ["--recheck-budget", "--controller-budget"])
@pytest.mark.parametrize("bad", ["0", "-5", "x", "2.5"])
def test_cli_rejects_a_bad_budget_naming_the_option(tmp_path, capsys, bad, opt):
    p = tmp_path / "c.json"
    p.write_text(json.dumps({"verdict": "certified"}))
    try:
        rc = main(["verify", str(p), opt, bad])
    except SystemExit as ex:        # argparse's type=int (exit 2, one line naming the option)
        rc = ex.code
    assert rc == 2
    err = capsys.readouterr().err
    assert opt in err and err.count("\n") == 1


@pytest.mark.parametrize("name", ["recheck_budget", "controller_budget"])
@pytest.mark.parametrize("bad", [0, -1, 2.0, True, "100"])
def test_api_rejects_a_bad_budget(bad, name):
    with pytest.raises(InputError, match=name):
        registry.verify_certificate({"verdict": "certified"}, **{name: bad})


def test_the_controller_budget_reaches_the_controller_check(monkeypatch):
    """``controller_budget`` is what the ``controller`` check's own derivation sees
    (``ctx.controller_cells``) and what the report records; default CONTROLLER_CELLS."""
    seen = []

    def probe(ctx):
        seen.append(ctx.controller_cells)
        return "ok"

    monkeypatch.setattr(registry, "CHECKS", (("controller", probe),))
    r1 = registry.verify_certificate({"verdict": "certified"})
    r2 = registry.verify_certificate({"verdict": "certified"}, controller_budget=7)
    assert seen == [ctl.CONTROLLER_CELLS, 7]
    assert r1.settings["controller_budget"] == ctl.CONTROLLER_CELLS
    assert r2.settings["controller_budget"] == 7


def test_the_budget_reaches_the_checks_and_the_report(tmp_path, monkeypatch, capsys):
    """The value given (CLI or API) is what the checks see (``ctx.recheck_budget``) and what the
    report records; without one, the per-model default (planar: PLANAR_REFINE_BOXES, URDF:
    URDF_REFINE_BOXES = 4000)."""
    seen = []

    def probe(ctx):
        seen.append(ctx.recheck_budget)
        return "ok"

    monkeypatch.setattr(registry, "CHECKS", (("schema", lambda ctx: "ok"), ("upper_bounds", probe)))
    planar = {"verdict": "certified", "config": {"model": {"links": [{}, {}]}}}
    urdf = {"verdict": "certified", "config": {"model": {"robot": "panda", "joints": []}}}
    r1 = registry.verify_certificate(planar)
    r2 = registry.verify_certificate(urdf)
    r3 = registry.verify_certificate(urdf, recheck_budget=123)
    assert seen == [ub.PLANAR_REFINE_BOXES, ub.URDF_REFINE_BOXES, 123]
    assert ub.URDF_REFINE_BOXES == 4000
    assert r1.to_dict()["settings"]["recheck_budget"] == ub.PLANAR_REFINE_BOXES
    assert r2.to_dict()["settings"]["recheck_budget"] == 4000
    assert r3.to_dict()["settings"] == {"inertia_cells": r3.settings["inertia_cells"],
                                        "recheck_budget": 123, "n_samples": 20000,
                                        "controller_budget": ctl.CONTROLLER_CELLS}
    p = tmp_path / "c.json"
    p.write_text(json.dumps(urdf))
    out = tmp_path / "res.json"
    assert main(["verify", str(p), "--recheck-budget", "77", "--json", str(out)]) == 0
    assert seen[-1] == 77
    assert json.loads(out.read_text())["settings"]["recheck_budget"] == 77
    capsys.readouterr()
