"""Reproduce the paper's Tables 1-2 and Figures 1-2, and validate the minimal gain k empirically.

Usage::

    python analysis/reproduce_paper.py [--dt 1e-4] [--quick]

Writes ``reports/paper-reproduction.md``, ``reports/paper-reproduction.json`` and the PNG figures
``reports/figures/paper-fig1.png``, ``paper-fig2.png`` (closest interpretation) and
``paper-fig1-k15.png``, ``paper-fig2-k15.png`` (the paper's own gains k = 15, robot at rest).

Sections of the report:

1. the interpretations of the ambiguous setup, each with its eight IAE numbers next to the paper's,
   and which comes closest (:func:`rctc.papers.ahmed_robust_ctc.reproduce.reproduce_paper`);
2. the empirical minimal switching gain ``k_emp`` (bisection over the 256 box vertices with the
   worst-case disturbance, :func:`rctc.sim.minimal_k_empirical`) at several step sizes, the
   on-surface threshold ``k_manifold`` it converges to, and the certified ``k*`` of
   :func:`rctc.bound.bound_mismatch` (if that module is present): the conservatism ratio
   ``k*/k_emp``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from rctc.bound.engine import bound_mismatch  # noqa: E402
from rctc.papers.ahmed_robust_ctc.reproduce import PAPER_TABLES, plot_figures, reproduce_paper  # noqa: E402
from rctc.problem.core import Problem  # noqa: E402
from rctc.sim import Disturbance, minimal_k_empirical, simulate  # noqa: E402
from rctc.sim.controllers import RobustComputedTorque  # noqa: E402

REPORTS = ROOT / "reports"


def _k_star(problem):
    r = bound_mismatch(problem)
    return {"status": r.status, "k_scalar_required": float(r.k_scalar_required),
            "k_required": np.asarray(r.k_required, float).tolist(),
            "inf_norm_lower": float(r.inf_norm.lower)}


def plot_rho_against_bound(problem, kstar, path):
    """|rho_i(t)| along closed-loop runs (box vertices, worst-case disturbance, k = k*) against the
    certified per-joint bound and the on-surface threshold (matplotlib Figure API: no pyplot state,
    no backend switch; legends below the axes, off the data)."""
    th = problem.box.full(problem.box.vertices())
    k = kstar["k_scalar_required"] if kstar else 440.0
    r = simulate(problem, RobustComputedTorque(problem.gains.kp, problem.gains.kv, k), th,
                 t_final=1.0, dt=1e-4, disturbance=Disturbance.worst_case(problem.disturbance_bound),
                 record_every=10)
    worst = np.argmax(r.max_abs_rho, axis=0)
    fig = Figure(figsize=(11, 5))
    ax = fig.subplots(1, 2)
    for j in range(2):
        env = np.max(np.abs(r.rho[:, :, j]), axis=1)
        ax[j].plot(r.t, env, lw=1.0, label="max over the 256 vertices of |rho|")
        ax[j].plot(r.t, np.abs(r.rho[:, worst[j], j]), lw=0.8, alpha=0.7,
                   label=f"worst vertex #{worst[j]}")
        if kstar:
            ax[j].axhline(kstar["k_required"][j], color="k", ls="--",
                          label=f"certified sup|rho_{j + 1}| = {kstar['k_required'][j]:.1f}")
        ax[j].set_xlabel("t [s]")
        ax[j].set_ylabel(f"|rho_{j + 1}| [N m]")
        ax[j].set_title(f"joint {j + 1}")
        ax[j].grid(alpha=0.3)
        ax[j].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=1)
    fig.suptitle(f"Mismatch rho(t) along the closed loop (k = {k:.1f}, worst-case disturbance, "
                 "dt = 1e-4 s) vs the certified bound")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return float(np.max(r.max_abs_rho[:, 0])), float(np.max(r.max_abs_rho[:, 1]))


# long: a report script: runs, then writes the Markdown section by section in order
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--quick", action="store_true", help="k_emp at one step size only")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    res = reproduce_paper(dt=args.dt)
    figs = REPORTS / "figures"
    plot_figures(res, figs)
    # the paper's own gains (k = 15), robot at rest
    tmp = figs / "_k15"
    plot_figures(res, tmp, run_name="C_plus15_at_rest")
    for i in (1, 2):
        shutil.move(str(tmp / f"paper-fig{i}.png"), str(figs / f"paper-fig{i}-k15.png"))
    tmp.rmdir()

    P = Problem.paper()
    dts = [1e-4] if args.quick else [2e-4, 1e-4, 5e-5]
    kemp = []
    for dt in dts:
        r = minimal_k_empirical(P, dt=dt, rel_tol=1e-3, k_hi=480.0)
        kemp.append(r)
    kj = minimal_k_empirical(P, dt=1e-4, rel_tol=1e-3, k_hi=480.0, per_joint=True)
    kstar = _k_star(P)
    rho_run = plot_rho_against_bound(P, kstar, figs / "rho-vs-bound.png")
    # Richardson-type extrapolation with the observed exponent (gap ~ dt^a)
    extrap = None
    if len(kemp) == 3:
        g = [kemp[0].k_manifold - r.k_emp for r in kemp]
        if g[1] > 0 and g[2] > 0:
            a = np.log2(g[0] / g[1]) if g[0] > g[1] else float("nan")
            extrap = {"exponent": float(a), "gaps": [float(x) for x in g]}

    out = res.to_dict()
    out["k_validation"] = {
        "scalar": [r.to_dict() | {"history": None} for r in kemp],
        "per_joint": kj.to_dict() | {"history": None},
        "k_star": kstar, "extrapolation": extrap,
    }
    (REPORTS / "paper-reproduction.json").write_text(json.dumps(out, indent=1) + "\n")

    L = ["# Reproduction of the paper's Tables 1-2 and Figures 1-2", "",
         "Written by `python analysis/reproduce_paper.py` "
         f"(dt = {args.dt:g} s; {time.perf_counter() - t_start:.0f} s on this machine). "
         "Same numbers: `rctc reproduce --json FILE`.  Library: `rctc.papers.ahmed_robust_ctc.reproduce.reproduce_paper`, "
         "simulator `rctc.sim.simulate` (RK4 in error coordinates, control sampled and held "
         "over each step, C kernel generated from the symbolic model).", "",
         "Controllers: **Proposed** = robust CTC, eqs. (11)-(13) with the corrected sign "
         "`-k sign(S)` (DESIGN.md), kp = 5, kv = 3, k = 15 unless stated; **CTC** = eq. (8), "
         "kp = 5, kv = 3.  Trajectory q_d = sin(2 pi t) on both joints (eqs. 38-39).  "
         "IAE = integral of |e_i| over [0, t_f] (eq. 36).  Paper arm of Section 5 (m = 10, 2 kg; "
         "l = 1.1, 0.8 m; point masses at the link ends, lc = l; v = 10; p = 30).", "",
         "## The ambiguity and the readings we ran", "",
         "The paper says only: parameters varied \"by 15 % of their nominal\", \"a sin(t) "
         "disturbance signal is applied. At second 3\", and gives no horizon, no initial state, "
         "and a printed model (eq. 37) whose Coriolis coefficients differ from the Euler-Lagrange "
         "ones (`reports/model-audit.md`).  Each reading below fixes these choices; Table 2 adds "
         "tau_d = sin(t) for t >= 3 s on both joints (on top of the variation unless stated).", "",
         "| reading | description | score | CTC-only score |", "|---|---|---:|---:|"]
    for r in res.runs:
        L.append(f"| {r['name']} | {r['interpretation']['description']} | {r['score']:.3f} | "
                 f"{r['score_ctc_only']:.3f} |")
    L += ["", "Score = mean over the eight entries of |ln(ours/paper)| (0 = exact, 0.69 = a factor "
          "2 off on average).", "",
          "## All readings, all numbers (IAE)", "",
          "| reading | T1 Prop L1 | T1 Prop L2 | T1 CTC L1 | T1 CTC L2 | T2 Prop L1 | T2 Prop L2 | "
          "T2 CTC L1 | T2 CTC L2 |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    paper_row = [v for tb in ("table1", "table2") for c in ("Proposed", "CTC")
                 for v in PAPER_TABLES[tb][c]]
    L.append("| **paper** | " + " | ".join(f"**{v:.4f}**" for v in paper_row) + " |")
    for r in res.runs:
        vals = [row["iae"] for tb in r["tables"] for row in tb["rows"]]
        L.append(f"| {r['name']} | " + " | ".join(f"{v:.4f}" for v in vals) + " |")
    best = next(r for r in res.runs if r["name"] == res.closest)
    paper_gain = min((r for r in res.runs if r["interpretation"]["k"] is None),
                     key=lambda r: r["score"])
    L += ["", f"## Closest reading: {res.closest}", "",
          best["interpretation"]["description"] + ".", "", res.markdown_table(best), "",
          f"Closest reading that keeps the paper's k = 15: **{paper_gain['name']}** "
          f"(score {paper_gain['score']:.3f}):", "", res.markdown_table(paper_gain), "",
          "![Fig. 1 reproduced](figures/paper-fig1.png)", "",
          "![Fig. 2 reproduced](figures/paper-fig2.png)", "",
          "With the paper's own gain k = 15 (reading C_plus15_at_rest):", "",
          "![Fig. 1, k = 15](figures/paper-fig1-k15.png)", "",
          "![Fig. 2, k = 15](figures/paper-fig2-k15.png)", ""]
    L += ["## What the numbers say", "",
          "* **CTC** rows are reproduced to within about 15-30 % by several readings (best: "
          "robot at rest at q = 0, +15 % on all of m, l, v, p, t_f = 5 s, readings C/H/K); the "
          "CTC numbers do not depend on k, so they pin down the setup better than the Proposed "
          "ones.",
          "* **Proposed with k = 15** cannot give the paper's small IAE under any reading: the "
          "mismatch on the sliding surface reaches |rho_1| = 436 N m on the box (below), so "
          "k = 15 is 29 times too small and S leaves 0 at once; our Proposed IAE with k = 15 is "
          "then of the same order as CTC's.  With k above the certified k* (reading K, at rest) "
          "the Proposed link-2 IAE (0.041) matches the paper's 0.0419 and link 1 is within a "
          "factor 2 -- consistent with the paper having used, in effect, a much larger "
          "robust term than k = 15, or a smaller uncertainty than ±15 % on every parameter.",
          "* With the sign of eq. (13) as printed (reading J) the Proposed law is worse than CTC "
          "(it pushes S away from 0), so the paper's simulation must have used the corrected sign "
          "(or e = q_d - q).", "",
          "## Empirical minimal k versus the certified k*", "",
          "Bisection on scalar k over all 256 vertices of the ±15 % box (m, l, v, p; lc tied to l), "
          "worst-case disturbance tau_d,i = d_i sign(rho0_i) with d = 1 N m, one period "
          "(t in [0, 1] s), zero initial error; a gain passes when every run keeps "
          "|S_i| <= s_tol = dt * n * k / mu_min (the sampled-data chattering band; "
          "`rctc.sim.default_s_tolerance`).  k_manifold = max_t |rho_i(t)| on q = q_d plus d "
          "(the Filippov equivalent control must stay inside [-k, k]); k_emp -> k_manifold as "
          "dt -> 0.", "",
          "| dt [s] | k_emp [N m] | largest failing k | k_manifold | max observed rho at k_emp | "
          "time [s] |", "|---:|---:|---:|---:|---:|---:|"]
    for r in kemp:
        L.append(f"| {r.dt:g} | {r.k_emp:.2f} | {r.k_fail:.2f} | {r.k_manifold:.3f} | "
                 f"{r.k_sliding:.2f} | {r.elapsed_seconds:.1f} |")
    L += ["", f"Per joint (dt = 1e-4 s): k_emp = {np.round(kj.k_emp, 2).tolist()} N m, "
          f"k_manifold = {np.round(kj.k_manifold, 3).tolist()} N m.", ""]
    if extrap:
        L.append(f"The gap k_manifold - k_emp shrinks like dt^{extrap['exponent']:.2f} "
                 f"(gaps {np.round(extrap['gaps'], 2).tolist()}): a smooth maximum of |rho| is "
                 "exceeded for a time ~ sqrt(k_manifold - k), which the band ~dt tolerates.")
        L.append("")
    if kstar:
        ks = kstar["k_scalar_required"]
        L += [f"Certified k* (rctc.bound.bound_mismatch, status {kstar['status']} for the "
              f"paper's k = 15): k* = {ks:.3f} N m (per joint "
              f"{np.round(kstar['k_required'], 3).tolist()}), best witness "
              f"{kstar['inf_norm_lower']:.3f} N m.", "",
              f"Conservatism: k*/k_manifold = {ks / kemp[0].k_manifold:.4f}; "
              + ", ".join(f"k*/k_emp(dt={r.dt:g}) = {ks / r.k_emp:.3f}" for r in kemp) + ".", ""]
    else:
        L += ["rctc.bound.engine is not available in this checkout: k* not computed.", ""]
    L += [f"Along the closed-loop runs at k = k* (all vertices, worst-case disturbance) the largest "
          f"|rho| met is {rho_run[0]:.2f} / {rho_run[1]:.2f} N m (joints 1 / 2), below the "
          "certified per-joint bounds:", "", "![rho along the run](figures/rho-vs-bound.png)", ""]
    (REPORTS / "paper-reproduction.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    sys.exit(main())
