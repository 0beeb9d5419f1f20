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


def _first_tube_row(name, r):
    it = r.iterations[0] if r.iterations else None
    if it is None:
        return f"| {name} | {r.status} | — | — | — | — |"
    W = "—" if it.get("W") is None else _v(it["W"])
    band = "—" if it.get("band") is None else _v(it["band"])
    res = _v(r.bounds.e_ult) if r.certified else "—"
    return (f"| {name} | {r.status} | {res} | {_v(it['S_all_joint'])} vs tube {_v(it['s_tube'])} | {W} | "
            f"{band} |")


def _paper_zoh(p, mus):
    """The paper's arm at h = 1 ms with gains far above k*: the first tube's numbers."""
    out = ["**The paper's arm under a 1 ms zero-order hold, gains above k\* (`k = (600, 150)`, kp = 5, "
           "kv = 3, φ = (0.05, 0.2))**:", "",
           "| h [s] | tube closure | ultimate \|e_i\| | first tube: S_all_i | W_i [N m] | band_i [rad/s] |",
           "|---|---|---|---|---|---|"]
    for h in (1e-3, 1e-4):
        pk = p.with_gains(Gains(5.0, 3.0, (600.0, 150.0)))
        r = certify_ultimate(pk, (0.05, 0.2), inertia=mus, work_budget=WB, sample_period=h, max_iterations=6)
        out.append(_first_tube_row(f"{h:g}", r))
    out += ["", "At 1 ms no tube closes for the paper's arm (so no ε, in particular not 0.01 rad, is certified "
            "at h = 1 ms by this analysis): on the first tube the held Coulomb sign (`2 p0 = 60` N·m) and "
            "the inter-sample drift of the held robust term (`W`, band) already give a per-joint bound on "
            "|S| above the tube, and the tube grows with ρ.", ""]
    return out


def _before_after(lp, mus):
    """light-payload: the scalar level set (sqrt(mu_max/mu_min), previous session) vs per-joint."""
    out = ["**Before/after (same R engine, same gains): scalar `sqrt(μ_max/μ_min)` vs per-joint level "
           "sets (`metric_cells=None` reproduces the previous session's numbers)**:", "",
           "| case | scalar: tube \|e_i\| | scalar: ultimate \|e_i\| | per joint: tube \|e_i\| | "
           "per joint: ultimate \|e_i\| |", "|---|---|---|---|---|"]
    for name, k, phi, h in (("continuous, k = (40, 15), φ = 0.01", (40.0, 15.0), 0.01, None),
                            ("h = 1e-5, k = (200, 150), φ = 0.01", (200.0, 150.0), 0.01, 1e-5)):
        pk = lp.with_gains(Gains(lp.gains.kp, lp.gains.kv, k))
        a = certify_ultimate(pk, phi, inertia=mus, work_budget=WB, sample_period=h, metric_cells=None)
        b = certify_ultimate(pk, phi, inertia=mus, work_budget=WB, sample_period=h)
        cell = [(_v(r.e_tube), _v(r.bounds.e_ult)) if r.certified else (r.status, "—") for r in (a, b)]
        out.append(f"| {name} | {cell[0][0]} | {cell[0][1]} | {cell[1][0]} | {cell[1][1]} |")
    out += ["", "(The previous session's report had, for h = 1e-5 and the scalar route with the old "
            "acceleration bound `‖T + d + B‖/μ_min`: ultimate |e_i| ≤ (0.0521, 0.0521).)", ""]
    return out


def _h_frontier(lp, mus):
    """light-payload, k = (200, 150), phi = 0.1: which h closes a tube; the first tube's numbers."""
    out = ["**Which sample period closes a tube** (light-payload, k = (200, 150), φ = 0.1, kp = 20, kv = 10):",
           "", "| h [s] | tube closure | ultimate \|e_i\| | first tube: S_all_i | W_i [N m] | band_i [rad/s] |",
           "|---|---|---|---|---|---|"]
    pk = lp.with_gains(Gains(lp.gains.kp, lp.gains.kv, (200.0, 150.0)))
    for h in (1e-3, 5e-4, 2e-4, 1e-4):
        r = certify_ultimate(pk, 0.1, inertia=mus, work_budget=WB, sample_period=h, max_iterations=8)
        out.append(_first_tube_row(f"{h:g}", r))
    out += ["", "W includes the held Coulomb sign `2 p0_i = 60` N·m (time-uniform analysis; inside the "
            "reversal windows). At 1 ms the first tube's bound on |S_2| is ~10x the tube.", ""]
    return out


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
              f"`μ_max(M) = {mus[2]:.4g}` kg m² (`sqrt(μ_max/μ_min) = {np.sqrt(mus[2] / mus[1]):.3g}`). "
              "For this box (±15 % on the lengths) the per-joint level sets give nothing: the interval "
              "inverse of M over box x tube (8 parameter sub-boxes per time cell) is never below "
              "`1/μ_min`, so every `(M⁻¹)_ij` bound falls back to it and the per-joint bound on |S_i| "
              "equals the scalar one (light-payload, lengths exact, below: 5–8x tighter on joint 1).", ""]
    rows = []
    for phi in (0.0, 0.1, 1.0, 10.0):
        r = certify_ultimate(p, phi, inertia=mus, work_budget=WB, max_iterations=6)
        rows.append(f"| {phi:g} | {r.status} | " + (f"{_v(r.bounds.e_ult)} | {_v(r.R, 5)}" if r.certified
                    else f"— | last iteration: tube \\|S_i\\| ≤ {_v(r.iterations[-1]['s_tube'], 3)} gives "
                         f"S_all,i = {_v(r.iterations[-1]['S_all_joint'], 3)} |"))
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
    # ---- the paper's arm under a 1 ms hold: what binds -------------------------------------------
    lines += _paper_zoh(p, mus)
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
    lines += _before_after(lp, mus_l)
    lines += _h_frontier(lp, mus_l)
    ex = load_config("light-payload-5khz")
    pe = ex.problem
    ctl = ex.resolved["controller"]
    k, phi, h = tuple(pe.gains.k_vector(2).tolist()), float(ctl["boundary_layer"][0]), float(ctl["sample_period"])
    ult = certify_ultimate(pe, phi, inertia=mus_l, work_budget=WB, sample_period=h)
    if not ult.certified:
        lines.append(f"- `light-payload-5khz`: k = {k}, φ = {phi}, h = {h:g}: {ult.status}: {ult.message}")
    else:
        tq = peak_torque(pe, ult.e_tube, ult.de_tube, k=np.array(k), phi=np.full(2, phi),
                         S_bound=ult.bounds.S_joint, max_cells=8000)
        lines.append(f"- **certified sampled-data controller** (`rctc certify light-payload-5khz`, exit 0): "
                     f"k = {k} N·m, φ = {phi} rad/s, h = {h:g} s (kp = 20, kv = 10): {ult.message}; peak "
                     f"`|τ_i| ≤ {_v(tq.upper)}` N·m (torque_limit {_v(ctl['torque_limit'])}).")
        t_final = float(min(8.0, np.ceil((ult.bounds.T_e or 2.0) + 1.0)))   # a whole number of dt
        obs = _evidence(pe, k, phi, h, ult, tq, t_final=t_final, dt=h)
        lines += _evidence_lines("Evidence", ult, tq, obs, h)
    cont = certify_ultimate(lp, 0.01, inertia=mus_l, work_budget=WB)
    lines += ["", f"- Continuous time, shipped `k = (40, 15)`, φ = 0.01: {cont.status}: {cont.message}", ""]
    lines += ["### What limits these numbers (measured, honest list)", "",
              "- Per-joint level sets (`|S_i|² ≤ 2V (M⁻¹)_ii`, `V ≤ Σ |M_ij| ρ_i ρ_j / 2` over the tube) "
              "replaced `sqrt(μ_max/μ_min)`; what remains is the coupling through the single V: joint 1's "
              "inertia (`|M_11| ≈ 18`) times `(M⁻¹)_22 ≈ 1.6` lets joint 1's layer bound enter joint 2's "
              "(factor `sqrt(M_11 (M⁻¹)_22) ≈ 5.5`).",
              "- Held Coulomb sign: 0 outside the reversal windows (time cells where the tube's `dq_i` "
              "cannot vanish on `[t − 2h, t]`), `2 p0_i` inside; the dwell-time argument bounds the growth "
              "of V in a window by `τ_w Σ H_i` (the depth of the Lyapunov inequality with the Coulomb "
              "mismatch). At 1 ms this growth still reaches the time-uniform level, so the windows do not "
              "help there; see the table above for the numbers that bind.",
              "- The band of the held robust term is `h` times a per-joint acceleration bound (interval "
              "`M⁻¹` rows, the robust term at its in-layer value, the joint's own in-layer term taken out "
              "as an aligned contraction `1/(1 − θ)`, `θ = h (M⁻¹)_ii k_i/φ_i`); the cross term "
              "`(M⁻¹)_21 k_1 sat` and the PD term `kv M0 S` bounded over the whole tube remain.", "",
              f"(Computed in {time.perf_counter() - t0:.0f} s.)"]
    text = "\n".join(lines)
    write_section("controller", text, path=OUT)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
