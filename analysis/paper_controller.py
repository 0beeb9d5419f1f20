"""Issue 13: the controller people run -- boundary layer, zero-order hold, torque limits, tracking bound.

Run:  python analysis/paper_controller.py   (writes the 'controller' section of
reports/paper-certificate.md and reports/figures/tradeoff-*.png)

Certified numbers come from rctc.bound.ultimate / torque / sampled and rctc.lmi.synthesis (arb,
outward rounded).  The simulations are EVIDENCE only (sampled maxima are lower bounds of the true
suprema): the ratio observed/certified measures the conservatism of each certified number.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from analysis._common import write_section  # noqa: E402
from rctc.bound.inertia import inertia_bounds  # noqa: E402
from rctc.bound.torque import peak_torque  # noqa: E402
from rctc.bound.ultimate import certify_ultimate  # noqa: E402
from rctc.cli.synthesize import trade_off_figure  # noqa: E402
from rctc.lmi.synthesis import synthesize_controller  # noqa: E402
from rctc.problem.config import load_config  # noqa: E402
from rctc.problem.core import Gains, Problem  # noqa: E402
from rctc.sim.closed_loop import simulate  # noqa: E402
from rctc.sim.controllers import RobustComputedTorque  # noqa: E402
from rctc.sim.disturbance import Disturbance  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "reports" / "paper-certificate.md"
FIG = ROOT / "reports" / "figures"
WB = 20000


def _inertia(p):
    a = inertia_bounds(p.manipulator, p.box)
    b = inertia_bounds(p.manipulator, p.box, nominal_only=True)
    return float(b.mu_min), float(a.mu_min), float(a.mu_max)


def _v(x, d=4):
    return "(" + ", ".join(f"{float(v):.{d}g}" for v in np.atleast_1d(x)) + ")"


def _evidence(p, k, phi, h, ult, tq, t_final, dt, n_random=24, seed=13):
    """Vertices + random box points + worst-case disturbance, initial error at the corners."""
    box = p.box
    rng = np.random.default_rng(seed)
    V = box.vertices() if len(box.uncertain_names) <= 8 else box.sample(rng, 64)
    X = np.vstack([V, box.sample(rng, n_random)])
    th = box.full(X)
    B = th.shape[0]
    e0 = np.tile(np.asarray(p.e0, float), (B, 1))
    ctrl = RobustComputedTorque(kp=p.gains.kp, kv=p.gains.kv, k=np.asarray(k, float),
                                boundary_layer=float(phi) if phi > 0 else None)
    res = simulate(p, ctrl, th, t_final=t_final, dt=dt, e0=e0, de0=np.zeros_like(e0),
                   disturbance=Disturbance.worst_case(p.disturbance_bound), sample_period=h,
                   record=True, record_every=max(1, int(round(1e-3 / dt))),
                   tail_start=ult.bounds.T_e if ult.bounds.T_e is not None and ult.bounds.T_e < t_final else None)
    S = p.gains.gamma * res.e + res.de
    tail = res.t >= (ult.bounds.T_e if ult.bounds.T_e is not None else t_final)
    obs = {"S_all": float(np.abs(S).max()), "e_all": np.abs(res.e).max(axis=(0, 1)),
           "tau": np.abs(res.tau).max(axis=(0, 1)), "B": B,
           "status": sorted(set(res.status.tolist()))}
    obs["e_ult"] = np.abs(res.e[tail]).max(axis=(0, 1)) if tail.any() else None
    obs["S_ult"] = float(np.abs(S[tail]).max()) if tail.any() else None
    return obs


def _evidence_lines(name, ult, tq, obs, h):
    b = ult.bounds
    lines = [f"- {name}: {obs['B']} runs (box vertices + random points, worst-case `τ_d`, `e(0)` at the "
             f"corner of the initial set){'' if h is None else f', zero-order hold h = {h:g} s'}; "
             f"status {obs['status']}.",
             f"  - `‖S‖∞` for all t: observed {obs['S_all']:.4g} vs certified `‖S‖₂ ≤ {b.S_all:.4g}` "
             f"(ratio {obs['S_all'] / b.S_all:.2f});",
             f"  - `|e_i|` for all t: observed {_v(obs['e_all'])} vs certified {_v(b.e_all)} "
             f"(ratios {_v(obs['e_all'] / b.e_all, 2)});",
             f"  - `|τ_i|`: observed {_v(obs['tau'])} vs certified {_v(tq.upper)} "
             f"(ratios {_v(obs['tau'] / tq.upper, 2)})."]
    if obs["e_ult"] is not None:
        lines.append(f"  - after `T_e = {b.T_e:.3g}` s: observed `|e_i|` {_v(obs['e_ult'])} vs certified "
                     f"ultimate {_v(b.e_ult)} (ratios {_v(obs['e_ult'] / b.e_ult, 2)}); `‖S‖∞` "
                     f"{obs['S_ult']:.4g} vs `{b.S_ult:.4g}`.")
    return lines


def main() -> int:  # long: one report section, computed top to bottom
    t0 = time.perf_counter()
    lines = ["## Issue 13: the controller people run (boundary layer, zero-order hold, torque limits)", "",
             "Written by `python analysis/paper_controller.py`. Certified numbers: `rctc.bound.ultimate` "
             "(tube closure + ultimate bounds from `V = SᵀMS/2`), `rctc.bound.torque`, `rctc.bound.sampled`, "
             "`rctc.lmi.synthesis.synthesize_controller` (all arb, outward rounded). Simulations are "
             "**evidence** (sampled maxima are lower bounds), reported as observed/certified ratios.", ""]
    # ---- the paper's arm -----------------------------------------------------------------
    p = Problem.paper()
    mus = _inertia(p)
    lines += ["### The paper's arm (Section 5: ±15 %, q_d = sin 2πt, e(0) = 0)", "",
              f"Certified inertia bounds: `μ_min(M0) = {mus[0]:.4g}`, `μ_min(M) = {mus[1]:.4g}`, "
              f"`μ_max(M) = {mus[2]:.4g}` kg m² (`sqrt(μ_max/μ_min) = {np.sqrt(mus[2] / mus[1]):.3g}` "
              "enters every bound on S).", ""]
    rows = []
    for phi in (0.0, 0.1, 1.0, 10.0):
        r = certify_ultimate(p, phi, inertia=mus, work_budget=WB, max_iterations=6)
        rows.append(f"| {phi:g} | {r.status} | " + (f"{_v(r.bounds.e_ult)} | {_v(r.R, 5)}" if r.certified
                    else f"— | last iteration: tube ‖S‖ ≤ {r.iterations[-1]['s_tube']:.3g} gives "
                         f"S_all = {r.iterations[-1]['S_all']:.3g} |"))
    lines += ["**Does the paper's k = 15 (kp = 5, kv = 3) with a boundary layer give any certified tracking "
              "bound?**", "", "| φ [rad/s] | tube closure | ultimate \\|e_i\\| [rad] | sup\\|ρ_i\\| on the tube |",
              "|---|---|---|---|", *rows, "",
              "With `k = 15 ≪ sup|ρ_1| ≈ 438` N·m the robust term cannot dominate ρ; the only decrease of V "
              "is `kv SᵀM0S`, which gives `‖S‖ ≲ (R − k)/(kv μ_min(M0))` — far outside any tube on which "
              "R was computed, so the fixed point tube → ρ → bound → tube does not close (inconclusive, "
              "not a proof that the error is unbounded).", ""]
    for h in (None, 1e-3):
        t1 = time.perf_counter()
        s = synthesize_controller(p, 0.01, work_budget=WB, sample_period=h, inertia=mus, kv_iters=6)
        tag = "continuous time" if h is None else f"zero-order hold h = {h:g} s"
        lines.append(f"**Synthesis for ε = 0.01 rad, {tag}** ({time.perf_counter() - t1:.0f} s): "
                     f"`{s.status}`: {s.message}")
        if s.curve:
            FIG.mkdir(parents=True, exist_ok=True)
            fn = FIG / f"tradeoff-paper-{'cont' if h is None else 'h1ms'}.png"
            trade_off_figure(s, str(fn))
            lines.append(f"Trade-off curve (certified values at ε): `{fn.relative_to(ROOT)}`.")
        lines.append("")
    lines += ["The synthesised peak torque is the smallest this method certifies (an upper bound on what a "
              "boundary-layer CTC law needs for ε, not a lower bound); along the certified curve the "
              "in-layer slope `k_i/φ_i` is fixed by ε, so a wider layer only costs torque.", ""]
    # ---- light-payload: the ZOH finding, and a certified sampled-data controller ------------------
    cfg = load_config("light-payload")
    lp = cfg.problem
    mus_l = _inertia(lp)
    lines += ["### light-payload: the ZOH tube violation of NOTES.md, and a certified sampled-data controller", ""]
    r1 = certify_ultimate(lp, 0.0, inertia=mus_l, work_budget=WB, sample_period=1e-3, max_iterations=6)
    lines += [f"- The shipped gains `k = (40, 15)` under a 1 ms zero-order hold: `{r1.status}` — the held "
              "Coulomb compensation alone can add `2 p0_i = 60` N·m to ρ near velocity reversals "
              f"(`W = {_v(r1.iterations[0]['W'])}` on the first tube), more than k; the certificate no "
              "longer claims the continuous-time tube for the sampled loop (the violation |S₂| ≈ 1.4 "
              "reported in NOTES.md is outside what is certified, as it must be).", ""]
    for k, phi, h in (((200.0, 150.0), 0.01, 1e-5), ((150.0, 120.0), 0.0, 1e-5)):
        pk = lp.with_gains(Gains(lp.gains.kp, lp.gains.kv, k))
        ult = certify_ultimate(pk, phi, inertia=mus_l, work_budget=WB, sample_period=h)
        if not ult.certified:
            lines.append(f"- k = {k}, φ = {phi}, h = {h:g}: {ult.status}: {ult.message}")
            continue
        tq = peak_torque(pk, ult.e_tube, ult.de_tube, k=np.array(k), phi=np.full(2, phi),
                         S_bound=ult.bounds.S_all, max_cells=8000)
        lines.append(f"- **certified sampled-data controller**: k = {k} N·m, φ = {phi} rad/s, "
                     f"h = {h:g} s (kp = 20, kv = 10): {ult.message}; peak `|τ_i| ≤ {_v(tq.upper)}` N·m.")
        t_final = float(min(8.0, np.ceil((ult.bounds.T_e or 2.0) + 1.0)))   # a whole number of dt
        obs = _evidence(pk, k, phi, h, ult, tq, t_final=t_final, dt=h)
        lines += _evidence_lines("Evidence", ult, tq, obs, h)
    cont = certify_ultimate(lp, 0.01, inertia=mus_l, work_budget=WB)
    lines += ["", f"- Continuous time, shipped `k = (40, 15)`, φ = 0.01: {cont.status}: {cont.message}", ""]
    lines += ["### What limits these numbers (honest list)", "",
              "- `sqrt(μ_max/μ_min)` (≈ 5.5 for light-payload) multiplies every bound on S: V = SᵀMS/2 "
              "with scalar inertia bounds.",
              "- The held Coulomb sign is bounded by `2 p0_i` over the whole period (a time-uniform R); a "
              "dwell-time argument around the reversals would be much tighter but is not implemented.",
              "- The inter-sample acceleration comes from `‖M⁻¹‖ ≤ 1/μ_min` and the whole robust gain k, "
              "so at h = 1 ms the band `h·sup|Ṡ|` of the held robust term is ~0.5 rad/s for light-payload: "
              "no certified sampled-data design at 1 kHz with this analysis; 10 µs works.", "",
              f"(Computed in {time.perf_counter() - t0:.0f} s.)"]
    text = "\n".join(lines)
    write_section("controller", text, path=OUT)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
