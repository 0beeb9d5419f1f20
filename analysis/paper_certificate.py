"""What k does the paper's own setup need, and does its k = 15 satisfy its own theorem?

Run:  python analysis/paper_certificate.py      (writes reports/paper-certificate.md)

Everything here is computed by :func:`rctc.bound.bound_mismatch` (rigorous arb upper bounds,
witnessed lower bounds) on the paper's setup (Section 5) and on shrunken uncertainty boxes.
"""
from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from rctc import bound as B  # noqa: E402
from rctc.problem.core import ParameterBox, Problem  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "reports" / "paper-certificate.md"


def _bound(problem, **kw):
    return B.bound_mismatch(problem, rel_gap=kw.pop("rel_gap", 0.01), **kw)


def _level(p, rel):
    return p.with_box(ParameterBox.relative(p.manipulator, rel))


def main() -> int:
    t_start = time.perf_counter()
    p = Problem.paper()
    res = _bound(p)
    d = p.disturbance_bound
    # largest uncertainty level for which k = 15 is certified / beyond which it provably fails
    lo_c, hi_c = 0.0, 0.15          # certified at lo_c (rel = 0: rho = tau_d, |rho_i| <= 1 <= 15)
    lo_v, hi_v = 0.0, 0.15          # the condition provably fails at hi_v (witness > 15)
    for _ in range(10):
        mid = 0.5 * (lo_c + hi_c)
        r = _bound(_level(p, mid), rel_gap=0.002)
        if r.status == "certified":
            lo_c = mid
        else:
            hi_c = mid
        mid = 0.5 * (lo_v + hi_v)
        r = _bound(_level(p, mid), rel_gap=0.002)
        if max(j.lower - k for j, k in zip(r.per_joint, r.k_given, strict=True)) > 0:
            hi_v = mid
        else:
            lo_v = mid
    w = res.per_joint[0].witness
    th = w["theta"]
    lines = [
        "# Does the paper's k = 15 satisfy its own theorem?",
        "",
        "Written by `python analysis/paper_certificate.py` (rctc issue 4); every number below is "
        "recomputed by that command.",
        "",
        "## Setup (paper, Section 5)",
        "",
        "Two-link arm of eq. (37) (point masses at the link ends, `lc_i = l_i`), nominal `m = (10, 2)` kg, "
        "`l = (1.1, 0.8)` m, `v = (10, 10)`, `p = (30, 30)`, `g = 9.81`; the true parameters anywhere in "
        "`nominal × (1 ± 0.15)` for `m1, m2, l1, l2, v1, v2, p1, p2` (centres of mass move with the links); "
        "`q_d1 = q_d2 = sin(2πt)` (eqs. 38–39, one period `t ∈ [0, 1]`); `kp = 5`, `kv = 3` so "
        "`γ = kp/kv = 5/3` (eq. 30); `k = 15`; disturbance `|τ_d,i| ≤ 1` (the `sin t` signal); zero "
        "initial error.",
        "",
        "## What the theorem needs",
        "",
        "With the corrected sign of the robust term (`τ = … − k sign(S)`; the printed eq. (13) has `+`), "
        "the closed loop is `M Ṡ + C S = −kv M0 S − k sign(S) − ρ` and, for `V = SᵀMS/2`, "
        "`V̇ = −kv SᵀM0S − Σ_i (k |S_i| + ρ_i S_i)`. The proof's step (34) therefore needs "
        "`k ≥ |ρ_i(t)|` for every joint `i` at every time — `k ≥ sup ‖ρ‖_∞` — where `ρ` is the "
        "complete mismatch `M q̈_r + C q̇_r + F + G + τ_d − (M0 q̈_d + C0 q̇ + F0 + G0)` (eq. 26 plus "
        "the disturbance it omits) over all parameters in the box, all times and all states the "
        "error can reach.",
        "",
        "## Result",
        "",
        "| joint | sup \\|ρ_i\\| ≥ (witness) | sup \\|ρ_i\\| ≤ (rigorous, arb) | gap | k = 15 |",
        "|---|---|---|---|---|",
    ]
    for i, jb in enumerate(res.per_joint):
        lines.append(f"| {i + 1} | {jb.lower:.3f} | {jb.upper:.3f} | {100 * jb.gap:.2f} % | "
                     f"{'fails' if jb.lower > 15 else ('holds' if jb.upper <= 15 else 'undecided')} "
                     f"(needs ≥ {jb.lower:.1f}) |")
    lines += [
        "",
        f"- **Minimal certified gain**: per joint `k_1* ∈ [{res.per_joint[0].lower:.3f}, "
        f"{res.per_joint[0].upper:.3f}]`, `k_2* ∈ [{res.per_joint[1].lower:.3f}, "
        f"{res.per_joint[1].upper:.3f}]` N·m; scalar `k* ∈ [{res.inf_norm.lower:.3f}, "
        f"{res.k_scalar_required:.3f}]` N·m. (For a 2-norm based law: `sup ‖ρ‖₂ ∈ "
        f"[{res.two_norm.lower:.3f}, {res.two_norm.upper:.3f}]`.) Any `k ≥ {res.k_scalar_required:.2f}` "
        "is certified; any `k` below the witness value provably violates the condition.",
        f"- **Verdict for k = 15: the condition of the paper's own theorem fails**, by a factor "
        f"{res.inf_norm.lower / 15:.1f} on joint 1 and {res.per_joint[1].lower / 15:.1f} on joint 2. "
        "This is a statement about the proof's sufficient condition, not a prediction that the "
        "simulated loop diverges (see the simulation report of issue 6 for what actually happens).",
        f"- Without the disturbance (eq. 26 as printed), the suprema are exactly 1 N·m smaller "
        f"(`|τ_d,i| ≤ 1` is independent of everything else): joint 1 "
        f"`[{res.per_joint[0].lower - d[0]:.3f}, {res.per_joint[0].upper - d[0]:.3f}]`, joint 2 "
        f"`[{res.per_joint[1].lower - d[1]:.3f}, {res.per_joint[1].upper - d[1]:.3f}]` — still far above 15.",
        f"- Witness for joint 1 (re-evaluable with `rctc.bound.rho_numeric`): `t = {w['t']:.6f}` s, "
        f"`m = ({th['m1']:.4g}, {th['m2']:.4g})`, `l = ({th['l1']:.4g}, {th['l2']:.4g})`, "
        f"`v = ({th['v1']:.4g}, {th['v2']:.4g})`, `p = ({th['p1']:.4g}, {th['p2']:.4g})`, "
        f"`σ = {w['sigma']}`, `τ_d = {w['tau_d']}`, giving `ρ = ({w['rho'][0]:.4f}, {w['rho'][1]:.4f})` N·m. "
        "Most of it is the inertia error times the desired acceleration: `q̈_d = −4π² sin 2πt` "
        "reaches 39.5 rad/s², and +15 % on `m1` and `l1` raises `m1 l1²` by 52 %.",
        f"- **How much uncertainty does k = 15 tolerate?** Shrinking the box to `nominal × (1 ± r)` "
        f"on the same parameters: k = 15 is certified for `r ≤ {100 * lo_c:.3f} %` and provably "
        f"insufficient for `r ≥ {100 * hi_v:.3f} %` (bisection, 10 steps; the paper uses 15 %).",
        "",
        "## Why the bound is rigorous, and over which states",
        "",
        "- `ρ` is jointly affine in the masses, viscous and Coulomb coefficients for fixed lengths and "
        "state, so the supremum over those is exact (`|f| + Σ |a_k| r_k`); branch and bound splits only "
        "time, the lengths and the error tube. Upper bounds are centred-form enclosures evaluated in "
        "python-flint `arb` ball arithmetic (outward rounded) over a recorded partition; "
        "`rctc.bound.verify_partition` recomputes them from scratch. Coulomb friction uses the shared "
        "set-valued sign `σ_i ∈ sgn(q̇_i)`.",
        f"- Invariance closure: with `V` non-increasing, `‖S(t)‖ ≤ sqrt(μ_max/μ_min) ‖S(0)‖` and the "
        f"filter `ė = −γe + S` keep `(e, ė)` in the tube `|e_i| ≤ max(e0_i, s/γ)`, "
        f"`|ė_i| ≤ s + γE_i`; the bound is taken over a strictly inflated tube (here, with zero initial "
        f"error: `|e_i| ≤ {res.tube.e_max[0]:.3g}` rad, `|ė_i| ≤ {res.tube.de_max[0]:.3g}` rad/s), and the "
        "first-exit-time argument (module docstring of `rctc/bound/engine.py`) shows the state never leaves it "
        "**provided** `k_i ≥ U_i`. For `k = 15` this proviso fails, so nothing is certified: "
        f"`invariant = {res.tube.invariant}`.",
        "",
        f"(Computed in {time.perf_counter() - t_start:.1f} s.)",
    ]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    # keep the section written by analysis/paper_controller.py (issue 13)
    old = OUT.read_text() if OUT.exists() else ""
    keep = re.search(r"<!-- BEGIN controller -->.*?<!-- END controller -->", old, re.S)
    OUT.write_text("\n".join(lines) + "\n" + ("\n" + keep.group(0) + "\n" if keep else ""))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
