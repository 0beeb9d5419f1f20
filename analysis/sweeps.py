"""The paper arm's certified region over uncertainty x payload, and k* against uncertainty
(issue 14) -> reports/sweeps.md, reports/figures/sweep_*.png.

Runs ``rctc sweep`` (the library API, joblib engine, 2 workers) on the paper's setup with
``--only bound``: each cell is the rigorous bound ``L_i <= sup |rho_i| <= U_i`` and the verdict of
the theorem's condition ``k_i >= U_i`` (the bound step of ``rctc certify``; the full pipeline
adds the inertia, LMI and simulation steps, which do not change where ``k_i >= U_i`` holds).

* grid: uncertainty ``default_relative`` (every m, l, v, p of the box +- that fraction) x the
  payload ``m2`` (the paper arm's point mass at the tip of link 2, nominal 2 kg), gains of the
  paper (``k = 15``);
* the same region for the paper's own certified gain ``k* = U`` at the paper setup (rounded up),
  decided by the engine's verdict rule from the same rigorous ``L``/``U`` (``certified`` iff
  ``k_i >= U_i`` for every joint, ``not_certified`` iff some ``k_i < L_i``, else inconclusive);
* k* against uncertainty from 1 % to 30 % (step 1 %) at the paper's m2 = 2 kg, with the band
  ``[L, U]``.

Usage: ``python analysis/sweeps.py [--results out/sweeps]`` (resumable: cells already in the
store are not recomputed).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from analysis._common import REPORTS  # noqa: E402
from rctc.sweep import Store, execute_sweep, spec_from  # noqa: E402
from rctc.sweep.engines import JoblibEngine  # noqa: E402
from rctc.sweep.plots import band, heatmap  # noqa: E402
from rctc.sweep.run import load_base  # noqa: E402
from rctc.sweep.summary import table, to_csv  # noqa: E402

REL = [0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3]
M2 = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
REL_LINE = [round(0.01 * i, 2) for i in range(1, 31)]
FIG = REPORTS / "figures"


def _run(grid: list[str], store: Store, workers: int):
    base, tab = load_base("paper")
    spec = spec_from("paper", tab, grid=grid, only="bound")
    engine = JoblibEngine(workers)
    try:
        return execute_sweep(spec, base, store, engine)
    finally:
        engine.close()


def _verdict(row: dict, k: list[float]) -> str:
    """The bound engine's rule (rctc.bound.engine._verdict) for gains k from the row's L and U."""
    n = len(k)
    if any(k[i] < row[f"k_lower_{i + 1}"] for i in range(n)):
        return "not_certified"
    if any(k[i] < row[f"k_star_{i + 1}"] for i in range(n)):
        return "inconclusive"
    return "certified"


_SYM = {"certified": "**C**", "not_certified": "x", "inconclusive": "?"}


def _grid_table(rows: list[dict], k: list[float] | None, what: str) -> list[str]:
    out = ["| m2 [kg] \\ uncertainty | " + " | ".join(f"{100 * r:g} %" for r in REL) + " |",
           "|---|" + "---|" * len(REL)]
    by = {(r["model.parameters.m2"], r["uncertainty.default_relative"]): r for r in rows}
    for m in M2:
        cells = []
        for rel in REL:
            r = by[(m, rel)]
            if what == "k*":
                cells.append(f"{r['k_star_1']:.4g} / {r['k_star_2']:.4g}")
            else:
                cells.append(_SYM[_verdict(r, k) if k is not None else r["status"]])
        out.append(f"| {m:g} | " + " | ".join(cells) + " |")
    return out


def _border(rows: list[dict], k: list[float]) -> list[str]:
    """Per payload: the largest swept uncertainty with a certified verdict."""
    out = []
    for m in M2:
        ok = [r["uncertainty.default_relative"] for r in rows
              if r["model.parameters.m2"] == m and _verdict(r, k) == "certified"]
        out.append(f"m2 = {m:g} kg: " + (f"certified up to +-{100 * max(ok):g} % (of the swept levels)"
                                         if ok else "certified at none of the swept levels"))
    return out


def main() -> None:  # long: one report, written top to bottom
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default=str(Path(__file__).resolve().parent.parent / "out" / "sweeps"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    store = Store(args.results)
    t0 = time.perf_counter()
    region = _run([f"model.parameters.m2={','.join(map(repr, M2))}",
                   f"uncertainty.default_relative={','.join(map(repr, REL))}"], store, args.workers)
    line = _run([f"uncertainty.default_relative={','.join(map(repr, REL_LINE))}"], store, args.workers)
    wall = time.perf_counter() - t0
    cell_s = 0.0
    for h in {r["hash"] for r in region.rows + line.rows}:
        try:
            cell_s += json.loads((store.path(h) / "timing.json").read_text())["seconds"]
        except (OSError, ValueError, KeyError):
            pass
    _, rrows = table(region)
    _, lrows = table(line)
    paper = next(r for r in rrows if r["model.parameters.m2"] == 2.0 and r["uncertainty.default_relative"] == 0.15)
    k_star = [math.ceil(paper["k_star_1"] * 100) / 100, math.ceil(paper["k_star_2"] * 100) / 100]
    FIG.mkdir(parents=True, exist_ok=True)
    heatmap(region, "uncertainty.default_relative", "model.parameters.m2",
            title="paper arm, k = 15: verdict of k_i >= U_i (left; numbers: k* = max_i U_i) and k* (right)"
            ).savefig(FIG / "sweep_region_k15.png", dpi=110, metadata={"Software": None})
    band(line, "uncertainty.default_relative",
         title="paper arm (m2 = 2 kg): certified k*_i = U_i and the band [L_i, U_i]"
         ).savefig(FIG / "sweep_kstar_uncertainty.png", dpi=110, metadata={"Software": None})
    (Path(args.results) / "region.csv").write_text(to_csv(region))
    (Path(args.results) / "kstar_line.csv").write_text(to_csv(line))
    lo_line = [f"| {100 * r['uncertainty.default_relative']:g} % | {r['k_lower_1']:.6g} | {r['k_star_1']:.6g} | "
               f"{r['k_lower_2']:.6g} | {r['k_star_2']:.6g} | {r['status']} |" for r in lrows]
    md = ["# Sweeps of the paper arm (`analysis/sweeps.py`, issue 14)", "",
          "Generated by `python analysis/sweeps.py` (the `rctc.sweep` API: joblib engine, "
          f"{args.workers} workers, `--only bound`, the paper config's bound settings; "
          f"{len(region.rows) + len(line.rows)} cells, {region.computed + line.computed} computed in this run, "
          f"{region.reused + line.reused} taken from the store `{Path(args.results).name}/` (a re-run "
          f"recomputes nothing), {wall:.0f} s wall for this run; the cells' own compute time, summed from "
          f"the store's `timing.json`, is {cell_s:.0f} s on a shared, heavily loaded 2-core machine).",
          "",
          "Each cell is the rigorous bound `L_i <= sup|rho_i| <= U_i` over the box x one period x the "
          "tube (arb-verified `U`, IPOPT-polished witness `L`), i.e. the bound step of `rctc certify`; "
          "`k*_i = U_i` is the certified minimal gain. **C** = certified (`k_i >= U_i` on every joint), "
          "x = not certified (a witness proves `k_i < |rho_i|` somewhere), ? = inconclusive. The full "
          "pipeline adds the inertia, LMI and simulation steps; they do not move the region where "
          "`k_i >= U_i`. Uncertainty = `uncertainty.default_relative` (every m, l, v, p +- that fraction); "
          "payload = `model.parameters.m2` (the paper arm's point mass at the tip of link 2; the paper "
          "uses 2 kg).", "",
          "## Certified region for the paper's gain k = 15", "",
          *_grid_table(rrows, None, "verdict"), "", *[f"- {b}" for b in _border(rrows, [15.0, 15.0])], "",
          "![verdict and k* over uncertainty x payload](figures/sweep_region_k15.png)", "",
          f"## Certified region for the paper setup's k* = [{k_star[0]:g}, {k_star[1]:g}] N m", "",
          "The per-joint certified gain of the paper's own setup (+-15 %, m2 = 2 kg), rounded up to 0.01 N m, "
          "judged on every cell with the engine's verdict rule from the same `L`, `U`:", "",
          *_grid_table(rrows, k_star, "verdict"), "", *[f"- {b}" for b in _border(rrows, k_star)], "",
          "## k* per cell (U_1 / U_2 in N m)", "", *_grid_table(rrows, None, "k*"), "",
          "## k* against uncertainty, 1 % to 30 % (m2 = 2 kg)", "",
          "![k* against uncertainty](figures/sweep_kstar_uncertainty.png)", "",
          "| uncertainty | L_1 | U_1 = k*_1 | L_2 | U_2 = k*_2 | verdict for k = 15 |", "|---|---|---|---|---|---|",
          *lo_line, "",
          "Cross-check: the cell (15 %, 2 kg) is the paper setup: "
          f"{paper['k_lower_1']:.6g} <= sup|rho_1| <= {paper['k_star_1']:.6g}, "
          f"{paper['k_lower_2']:.6g} <= sup|rho_2| <= {paper['k_star_2']:.6g} N m "
          "(NOTES.md: [436.32, 437.98] and [80.20, 80.49])."]
    (REPORTS / "sweeps.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
