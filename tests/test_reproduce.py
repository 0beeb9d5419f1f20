"""Tests of rctc.papers.ahmed_robust_ctc.reproduce (paper's Tables 1-2): JSON shape, the printed
model, CLI exit codes.

References: the paper's Tables 1-2 (numbers copied in PAPER_TABLES) and eq. (37) for the printed
model; the CTC law does not depend on k, so its IAE is the same in readings that differ only in k.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import sympy as sp

from rctc.cli import main
from rctc.model.planar import derive_dynamics
from rctc.papers.ahmed_robust_ctc.reproduce import (
    INTERPRETATIONS,
    PAPER_TABLES,
    SCORE_DEFINITION,
    plot_figures,
    printed_model,
    reproduce_paper,
    score_against_paper,
)

# The paper's printed IAE values (Table 1: system uncertainty, Table 2: disturbance rejection;
# rows Proposed / CTC, columns link 1 / link 2), typed here from the paper, not from PAPER_TABLES.
PRINTED = {"table1": {"Proposed": (0.3464, 0.0419), "CTC": (2.1859, 1.7772)},
           "table2": {"Proposed": (0.4679, 0.0485), "CTC": (2.7099, 2.2542)}}


def _tables(scale: dict) -> list:
    """JSON tables whose IAE is ``scale[controller]`` times the printed value."""
    return [{"name": tb, "rows": [{"controller": c, "link": j + 1, "iae": scale[c] * PRINTED[tb][c][j],
                                   "paper": PAPER_TABLES[tb][c][j]} for c in ("Proposed", "CTC")
                                  for j in range(2)]} for tb in ("table1", "table2")]


def test_score_against_the_printed_tables():
    """score = mean |ln(ours/paper)| (SCORE_DEFINITION): 0 when ours equals Tables 1-2 as printed,
    ln 2 when every entry is twice (or half) the printed one; CTC-only ignores the Proposed rows."""
    assert score_against_paper(_tables({"Proposed": 1.0, "CTC": 1.0})) == pytest.approx(0.0, abs=1e-12)
    twice_half = _tables({"Proposed": 2.0, "CTC": 0.5})
    assert score_against_paper(twice_half) == pytest.approx(math.log(2), rel=1e-12)
    mixed = _tables({"Proposed": 4.0, "CTC": 1.0})
    assert score_against_paper(mixed) == pytest.approx(math.log(4) / 2, rel=1e-12)
    assert score_against_paper(mixed, controllers=("CTC",)) == pytest.approx(0.0, abs=1e-12)
    assert "ln 2" in SCORE_DEFINITION and "8 table entries" in SCORE_DEFINITION


def test_printed_model_vs_derived():
    """eq. (37): M and G equal the Euler-Lagrange ones (point masses, lc = l); C dq does not:
    printed C dq = [-4h dq1 dq2 - (m1/m2) h dq2^2, 2h dq1^2] with h = m2 l1 l2 sin q2."""
    pm, sd = printed_model(), derive_dynamics(2)
    th = dict(zip(sd.parameter_names, sd.theta, strict=True))
    sub = {th["lc1"]: th["l1"], th["lc2"]: th["l2"], th["I1"]: 0, th["I2"]: 0}
    assert sp.simplify(pm.M - sd.M.subs(sub)) == sp.zeros(2, 2)
    assert sp.simplify(pm.G - sd.G) == sp.zeros(2, 1)
    h = th["m2"] * th["l1"] * th["l2"] * sp.sin(sd.q[1])
    dq1, dq2 = sd.dq
    Cdq = pm.C * sp.Matrix(sd.dq)
    expected = sp.Matrix([-4 * h * dq1 * dq2 - th["m1"] / th["m2"] * h * dq2 ** 2, 2 * h * dq1 ** 2])
    assert sp.simplify(Cdq - expected) == sp.zeros(2, 1)
    derived = (sd.C * sp.Matrix(sd.dq)).subs(sub)
    assert sp.simplify(derived - sp.Matrix([-2 * h * dq1 * dq2 - h * dq2 ** 2, h * dq1 ** 2])) \
        == sp.zeros(2, 1)


def test_reproduce_json_shape_and_consistency():
    chosen = [i for i in INTERPRETATIONS if i.name in ("C_plus15_at_rest", "K_at_rest_k_certified")]
    res = reproduce_paper(interpretations=chosen, dt=5e-4)
    d = json.loads(json.dumps(res.to_dict()))
    assert [t["name"] for t in d["tables"]] == ["table1", "table2"]
    for t in d["tables"]:
        assert len(t["rows"]) == 4
        for row in t["rows"]:
            assert row["paper"] == PAPER_TABLES[t["name"]][row["controller"]][row["link"] - 1]
            assert np.isfinite(row["iae"]) and row["iae"] >= 0
    runs = {r["name"]: r for r in d["interpretations"]}
    def ctc(r):
        return [row["iae"] for t in r["tables"] for row in t["rows"] if row["controller"] == "CTC"]

    # CTC does not depend on k: identical in both readings
    np.testing.assert_allclose(ctc(runs["C_plus15_at_rest"]), ctc(runs["K_at_rest_k_certified"]))
    # with k above k* the proposed law beats CTC on both links; with k = 15 it does not on link 1
    prop_k = [row["iae"] for row in runs["K_at_rest_k_certified"]["tables"][0]["rows"][:2]]
    assert prop_k[0] < 0.5 * ctc(runs["K_at_rest_k_certified"])[0]
    assert prop_k[1] < 0.1 * ctc(runs["K_at_rest_k_certified"])[1]
    assert d["closest"] == min(d["interpretations"], key=lambda r: r["score"])["name"]
    lines = res.summary_lines()
    assert lines[0] == "score = " + SCORE_DEFINITION and res.closest in lines[1]
    assert sum(line.startswith("*") for line in lines) == 1


def test_figures_with_the_figure_api(tmp_path):
    """Two PNG files, written without touching pyplot's global state or the backend."""
    import sys

    chosen = [i for i in INTERPRETATIONS if i.name == "A_plus15"]
    res = reproduce_paper(interpretations=chosen, dt=1e-3)
    had_pyplot = "matplotlib.pyplot" in sys.modules
    paths = plot_figures(res, tmp_path)
    assert [p.name for p in paths] == ["paper-fig1.png", "paper-fig2.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    assert ("matplotlib.pyplot" in sys.modules) == had_pyplot


def test_cli_reproduce(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["reproduce", "--json", str(out), "--dt", "5e-4",
                 "--interpretation", "A_plus15"]) == 0
    d = json.loads(out.read_text())
    assert d["tables"][0]["rows"][0]["controller"] == "Proposed"
    assert main(["reproduce", "--interpretation", "nope"]) == 2
    assert "interpretation" in capsys.readouterr().err


def test_mixed_plant_and_nominal_models():
    """Plant = printed eq. (37), controller = derived model (separate generated nominal code):
    C kernel and NumPy backend agree, and differ from the all-derived run."""
    from rctc.problem.core import Problem
    from rctc.sim.closed_loop import DynamicsExpressions, simulate
    from rctc.sim.controllers import ComputedTorque

    P = Problem.paper()
    derived = DynamicsExpressions.from_manipulator(P.manipulator)
    kw = dict(t_final=0.5, dt=1e-3, de0=[-1.0, 1.0], plant=printed_model(), nominal=derived)
    a = simulate(P, ComputedTorque(5.0, 3.0), None, backend="auto", **kw)
    b = simulate(P, ComputedTorque(5.0, 3.0), None, backend="numpy", **kw)
    np.testing.assert_allclose(a.e, b.e, atol=1e-9)
    c = simulate(P, ComputedTorque(5.0, 3.0), None, t_final=0.5, dt=1e-3, de0=[-1.0, 1.0])
    assert np.max(np.abs(a.e - c.e)) > 1e-4
