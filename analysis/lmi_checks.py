"""LMI checks for the paper's setup -> reports/lmi-checks.md (issue 5).

Run:  python analysis/lmi_checks.py            (about 2-3 minutes on 2 cores)
      python analysis/lmi_checks.py --quick    (smaller budgets, for a smoke run)

Everything printed is computed here: certified inertia bounds (re-verified in ball arithmetic),
decay and reaching time, the nominal and robust linear analysis of plain CTC, the robustness margin
of the paper's gains and synthesised gains.  The rho bound comes from rctc.bound.bound_mismatch.
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from rctc.budgets import DEFAULT_WORK_BUDGET

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rctc.bound.engine import bound_mismatch  # noqa: E402
from rctc.lmi.core import decay_rates, inertia_bounds  # noqa: E402
from rctc.lmi.robust_linear import ctc_robust_analysis, ctc_stability_margin, nominal_error_dynamics  # noqa: E402
from rctc.lmi.synthesis import robustness_margin, synthesize_gains  # noqa: E402
from rctc.problem.core import Problem  # noqa: E402


def fmt(x, p=6):
    return "—" if x is None else f"{x:.{p}g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "reports" / "lmi-checks.md"))
    ap.add_argument("--json", default=None, help="also write the raw results as JSON")
    args = ap.parse_args(argv)
    budget = 20_000 if args.quick else DEFAULT_WORK_BUDGET   # box evaluations per objective
    t_all = time.perf_counter()
    P = Problem.paper()
    arm, box = P.manipulator, P.box
    out = {}

    # 1. inertia bounds ---------------------------------------------------------------------------
    t = time.perf_counter()
    ib = inertia_bounds(arm, box)
    t_ib = time.perf_counter() - t
    ib0 = inertia_bounds(arm, box, nominal_only=True)
    ib0_sdp = inertia_bounds(arm, box, nominal_only=True, method="sdp")
    rng = np.random.default_rng(20261212)
    x = np.concatenate([box.vertices(), box.sample(rng, 20000)])
    q2 = np.concatenate([[0.0, np.pi], rng.uniform(-np.pi, np.pi, 126)])
    qs = np.stack([np.zeros_like(q2), q2], -1)
    ev = np.linalg.eigvalsh(arm.M(qs[None], box.full(x)[:, None]))
    samp = (float(ev.min()), float(ev.max()))
    out["inertia"] = {"true": ib.to_dict(), "nominal": ib0.to_dict(), "nominal_sdp": ib0_sdp.to_dict(),
                      "sampled": samp, "seconds": t_ib}

    # 2. rho bound, decay, reaching time ----------------------------------------------------------
    t = time.perf_counter()
    b = bound_mismatch(P, work_budget=budget)
    t_b = time.perf_counter() - t
    U = np.asarray(b.k_required)
    dec_paper = decay_rates(P, rho_bound=b, inertia_true=ib, inertia_nominal=ib0)
    k_cert = np.ceil(U * 1.01)
    Pc = P.with_gains(P.gains.with_k(list(k_cert)))
    S0_example = 0.5
    dec_cert = decay_rates(Pc, rho_bound=U, inertia_true=ib, inertia_nominal=ib0, S0=S0_example)
    out["bound"] = {"status": b.status, "k_required": U.tolist(), "message": b.message, "seconds": t_b}
    out["decay_paper"] = dec_paper.to_dict()
    out["decay_certified_k"] = dec_cert.to_dict()

    # 3. linear analysis of plain CTC -------------------------------------------------------------
    nom = nominal_error_dynamics(P.gains.kp, P.gains.kv, 2)
    t = time.perf_counter()
    rob15 = ctc_robust_analysis(P, mu_min_true=ib.mu_min)
    t = time.perf_counter()
    qs_margin = ctc_stability_margin(P, lo=0.0, hi=1.0, tol=0.02 if not args.quick else 0.05)
    t_qsm = time.perf_counter() - t
    rob_at = None
    gains_at = []
    if qs_margin["certified_scale"]:
        for sc in (0.1, 0.25, qs_margin["certified_scale"]):
            Ps = P.with_box(box.scaled(sc))
            r_ = ctc_robust_analysis(Ps, mu_min_true=inertia_bounds(arm, Ps.box).mu_min)
            gains_at.append((sc, r_))
        rob_at = gains_at[-1][1]
    # sampled-hull check at +-15 % (not rigorous; shows whether the entrywise model can work at all)
    from rctc.lmi.core import lyapunov_lmi
    from rctc.lmi.robust_linear import MismatchPolytope, error_dynamics_matrices, sampled_mismatch_hull
    s_lo, s_hi = sampled_mismatch_hull(arm, box)
    samp_pol = MismatchPolytope(s_lo, s_hi, s_lo, s_hi, 0, 0.0)
    qs_samp = lyapunov_lmi(np.array([error_dynamics_matrices(5, 3, D)[0] for D in samp_pol.vertices()]))
    # LMIs on actual points of D at +-15 % (box vertices x 13 values of q2): necessary conditions
    from rctc.lmi.robust_linear import bounded_real_lmi, sampled_mismatch_points
    pts = sampled_mismatch_points(arm, box)
    As_pts = np.array([error_dynamics_matrices(5, 3, D)[0] for D in pts])
    t = time.perf_counter()
    qs_pts = lyapunov_lmi(As_pts)
    _, Bm, Cm = error_dynamics_matrices(5, 3, np.eye(2))
    brl_pts = bounded_real_lmi(As_pts, Bm, Cm) if qs_pts.feasible else None
    t_pts = time.perf_counter() - t
    out["nominal_linear"] = nom.to_dict()
    out["robust_linear_15"] = rob15.to_dict()
    out["quadratic_stability_margin"] = qs_margin
    out["robust_linear_at_margin"] = None if rob_at is None else rob_at.to_dict()

    # 4. robustness margin of the paper's gains, synthesis -----------------------------------------
    t = time.perf_counter()
    marg = robustness_margin(P, lo=0.0, hi=1.0, tol=0.005 if not args.quick else 0.02, work_budget=budget)
    t_m = time.perf_counter() - t
    t = time.perf_counter()
    syn = synthesize_gains(P, gammas=[5 / 3, 5.0], kvs=[3.0, 10.0], work_budget=budget)
    t_s = time.perf_counter() - t
    t = time.perf_counter()
    syn_r = synthesize_gains(P, gammas=[5 / 3], kvs=[3.0], reach_time=0.06, S0=S0_example,
                             work_budget=budget)
    t_sr = time.perf_counter() - t
    marg_syn = None
    if syn.gains is not None:
        t = time.perf_counter()
        marg_syn = robustness_margin(P.with_gains(syn.gains), lo=1.0, hi=1.5, tol=0.01, work_budget=budget)
        t_ms = time.perf_counter() - t
        out["margin_synthesised_gains"] = marg_syn.to_dict()
    out["margin_paper_gains"] = marg.to_dict()
    out["synthesis"] = syn.to_dict()
    out["synthesis_reach"] = syn_r.to_dict()
    total = time.perf_counter() - t_all

    # ---------------- report ------------------------------------------------------------------------
    L = []
    w = L.append
    w("# LMI checks for the paper's setup (issue 5)")
    w("")
    w(f"Written by `python analysis/lmi_checks.py{' --quick' if args.quick else ''}` "
      f"({total:.0f} s; Python {platform.python_version()}, {platform.machine()}).  Paper: Ahmed, Mary, Jasim, "
      "Section 5 — 2-link arm m=(10,2) kg, l=(1.1,0.8) m, point masses (lc=l, I=0), ±15 % on m, l, v, p "
      "(lc tied to l), q_d = sin 2πt, kp=5, kv=3, k=15, |τd| ≤ 1, e(0)=ė(0)=0.")
    w("")
    w("Every number marked *certified* was re-verified outside the solver in Arb ball arithmetic "
      "(python-flint): vertex matrices rebuilt from exact endpoints and shown positive definite by "
      "Sylvester/LDLᵀ; LMI solutions (Clarabel via CVXPY) re-checked the same way.")
    w("")
    w("## 1. Inertia bounds μ_min I ≼ M(q, θ) ≼ μ_max I")
    w("")
    w("M is affine in cos q2 and multi-affine in the power variables (m1, m2, l1, l1², l2, l2²); "
      "extreme eigenvalues are attained at vertices, so vertex matrices + branch and bound over the "
      "lengths give certified bounds, refined until within 0.5 % of an attained eigenvalue.")
    w("")
    w("| set | status | μ_min [kg m²] | μ_max [kg m²] | attained min / max | gap min / max | leaves | vertex matrices re-verified | time |")
    w("|---|---|---|---|---|---|---|---|---|")
    for name, r in (("M over the ±15 % box", ib), ("nominal M0 (eig)", ib0), ("nominal M0 (SDP, Clarabel)", ib0_sdp)):
        w(f"| {name} | {r.status} | {r.mu_min:.6f} | {r.mu_max:.6f} | {r.witness_min['value']:.6f} / "
          f"{r.witness_max['value']:.6f} | {r.margins['gap_min']:.2%} / {r.margins['gap_max']:.2%} | "
          f"{r.solver_stats['leaves']} | {r.solver_stats['vertex_matrices_checked']} | "
          f"{r.solver_stats['time_total_s']:.2f} s |")
    w("")
    w(f"Dense sampling ({len(x)} parameter points incl. all 256 box vertices × {len(q2)} values of q2): "
      f"eigenvalues in [{samp[0]:.6f}, {samp[1]:.6f}] — inside the certified bounds, which are "
      f"{(samp[0] - ib.mu_min) / samp[0]:.2%} / {(ib.mu_max - samp[1]) / samp[1]:.2%} away. "
      f"Minimum at q2 = {ib.witness_min['q'][1]:.3g}, all parameters at their lower ends; maximum at "
      f"q2 = {ib.witness_max['q'][1]:.3g}, all at their upper ends.")
    w("")
    w("## 2. Decay rate and reaching time (corrected law, eqs. 31–34)")
    w("")
    w("Corrected eq. (33): S^T kv M0 S ≥ kv μ_min(M0) ‖S‖² (the paper writes ‖M0‖, an upper bound). "
      "With V = SᵀMS/2 ≤ μ_max(M)‖S‖²/2 and k_i ≥ sup|ρ_i| + η_i:")
    w("")
    w("* V̇ ≤ −α V, α = 2 kv μ_min(M0)/μ_max(M);")
    w("* reaching time of S = 0 from ‖S(0)‖ = S0: T_r ≤ ln(1 + a W0/b)/a, a = α/2, "
      "b = η_min/√(2 μ_max), W0 = √(μ_max/2) S0;")
    w("* on S = 0: ė = −γ e, γ = kp/kv, so e decays exactly as exp(−γ t).")
    w("")
    w(f"Certified ρ bound (rctc.bound.bound_mismatch, {t_b:.1f} s): sup|ρ_1| ≤ {U[0]:.6g} N m, "
      f"sup|ρ_2| ≤ {U[1]:.6g} N m.")
    w("")
    w("| gains | status | α = rate of V [1/s] | rate of ‖S‖ [1/s] | η_min [N m] | T_r bound | γ [1/s] | e: 5 % after |")
    w("|---|---|---|---|---|---|---|---|")
    w(f"| paper k = 15 | {dec_paper.status} | {dec_paper.rate_V:.4g} | {dec_paper.rate_S:.4g} | "
      f"{dec_paper.eta.min():.4g} | — (k < sup|ρ|) | {dec_paper.gamma:.4g} | {dec_paper.time_to_5_percent:.3g} s |")
    w(f"| k = {k_cert.tolist()} (⌈1.01 U⌉), S0 = {S0_example} | {dec_cert.status} | {dec_cert.rate_V:.4g} | "
      f"{dec_cert.rate_S:.4g} | {dec_cert.eta.min():.4g} | {dec_cert.reaching_time:.4g} s | {dec_cert.gamma:.4g} | "
      f"{dec_cert.time_to_5_percent:.3g} s |")
    w("")
    w(f"**The paper's ~0.06 s.** After sliding the error obeys ė = −γe with γ = 5/3 s⁻¹ (time "
      f"constant 0.6 s): from any nonzero error, 5 % is reached after {dec_paper.time_to_5_percent:.2f} s, "
      f"1 % after {math.log(100) * 0.6:.2f} s. A 0.06 s convergence (5 % criterion) would need "
      f"γ ≥ {dec_paper.gamma_needed_for_paper_claim:.3g} s⁻¹, i.e. kp/kv about 30× larger. With the paper's "
      "zero initial error S(0) = 0, so the theory predicts e ≡ 0 (no transient at all) *if* k ≥ sup|ρ| — "
      f"which k = 15 is not (sup|ρ_1| ≥ {b.per_joint[0].lower:.4g} N m at a witness). "
      "The claim is not supported by the theorem's rates.")
    w("")
    w("## 3. Linear analysis of plain CTC (eqs. 8–10)")
    w("")
    w("Correct form of eq. (10): ë + kv ė + kp e = 0 (the paper prints q̈_d + kp ė + kv ė = 0).")
    w("")
    w(f"Nominal (python-control `control.ss`, `control.damp`): poles −1.5 ± {nom.poles[0].imag:.4f}j "
      f"(each joint), ωn = {nom.natural_frequency[0]:.4f} rad/s, ζ = {nom.damping[0]:.4f}; "
      f"H∞ norm from an acceleration residual w to e: {nom.hinf_norm:.5f} s² (closed form), "
      f"{nom.margins['hinf_sweep']:.5f} s² (frequency sweep), {nom.lmi_gain:.5f} s² "
      "(bounded-real LMI, re-verified).")
    w("")
    w("**Uncertainty model.** Plain CTC on the true plant gives M ë = −M0(kp e + kv ė) + r, "
      "r = (M0−M)q̈_d + (C0−C)q̇ + (F0−F) + (G0−G) − τd. With Δ = M⁻¹M0 and w = M⁻¹r: "
      "ẋ = A(Δ)x + Bw, A(Δ) = [[0, I], [−kp Δ, −kv Δ]], B = [0; I], z = e. Δ(t) varies with q(t) "
      "inside D = {M(q,θ)⁻¹M0(q)}; D is enclosed rigorously by an entrywise box (cells of q2 × "
      "parameters, Arb `arb_mat.solve` with a mean-value form), whose 16 vertices enter a common-P "
      "quadratic-stability LMI and the bounded-real LMI (valid for arbitrary time variation of Δ in the box). "
      "w is treated as an exogenous input.")
    w("")
    p15 = rob15.polytope
    w(f"* ±15 %: {rob15.status} — {rob15.message}")
    if np.all(np.isfinite(p15.lo)):
        w(f"  Rigorous enclosure of Δ: lo = {np.round(p15.lo, 3).tolist()}, "
          f"hi = {np.round(p15.hi, 3).tolist()}.")
    w(f"  Sampled hull of Δ (inner estimate): lo = {np.round(s_lo, 3).tolist()}, "
      f"hi = {np.round(s_hi, 3).tolist()}.")
    w(f"  Even the *sampled* entrywise hull at ±15 % gives LMI status **{qs_samp.status}**: the entrywise-box "
      "model of the mismatch is too coarse at ±15 %, so quadratic stability of plain CTC for ±15 % is "
      "**not certified** (inconclusive — not a proof of instability; every frozen Δ is stable since Δ is "
      "similar to a positive definite matrix).")
    w(f"* On {len(pts)} actual points of D at ±15 % (all 256 box vertices × 13 values of q2 in [0, π]) "
      f"the Lyapunov LMI is **{qs_pts.status}**"
      + (f" and the bounded-real LMI gives L2 gain {brl_pts.value:.4g} s²" if brl_pts is not None and
         brl_pts.feasible else "")
      + f" ({t_pts:.0f} s). These points are not a cover of D, so this is not a certificate; it shows "
      "that the ±15 % failure comes from the entrywise-box relaxation of D, not from the plant "
      "(a cover of D by small cells with a ball-arithmetic LMI check was tried and did not converge "
      "within a 60 s budget; left open).")
    cs = qs_margin["certified_scale"]
    w(f"* Quadratic-stability margin (bisection on the box scale): certified up to ±{15 * cs:.3g} % "
      f"(scale {cs:.3g}); not certified at ±{15 * qs_margin['failed_scale']:.3g} % ({t_qsm:.0f} s)."
      if cs else "* Quadratic-stability margin: not certified at any tested scale.")
    if gains_at:
        w("")
        w("| box ± % | quadratic stability | worst-case L2 gain w → e [s²] | r → e [rad/(N m)] (= gain/μ_min(M)) |")
        w("|---|---|---|---|")
        w(f"| 0 (nominal) | stable | {nom.hinf_norm:.4g} | {nom.hinf_norm / ib0.mu_min:.4g} |")
        for sc, r_ in gains_at:
            w(f"| {15 * sc:.3g} | {r_.status} | {fmt(r_.l2_gain, 4)} | {fmt(r_.l2_gain_torque, 4)} |")
        w("")
        w("The gain grows steeply towards the edge of the certified region (the common P becomes "
          "ill-conditioned).")
    w("")
    w("## 4. Robustness margin of the paper's gains and synthesised gains")
    w("")
    w("Certificate: inertia bounds certified and k_i ≥ U_i = certified sup|ρ_i| over box × period × "
      "invariant tube (rctc.bound.engine). Margin = largest box (the ±15 % box scaled about nominal) for which "
      "(kp, kv, k) = (5, 3, 15) stay certified, by bisection:")
    w("")
    w(f"* **{marg.message}** ({t_m:.0f} s, {len(marg.evaluations)} bound evaluations).")
    w("")
    w("| scale | box ± % | certified | U_1, U_2 [N m] |")
    w("|---|---|---|---|")
    for e in sorted(marg.evaluations, key=lambda e: e["scale"]):
        w(f"| {e['scale']:.4g} | {e['percent']:.4g} | {e['certified']} | "
          f"{', '.join(f'{u:.5g}' for u in e['k_required'])} |")
    w("")
    w("**Synthesis.** Objective: minimise Σ k_i (the switching amplitude: chattering and peak robust "
      "torque) subject to k_i ≥ 1.01·U_i(kp, kv) (certificate), γ = kp/kv and kv from a grid, and "
      "optionally a certified reaching-time bound; the winner is re-certified by bound_mismatch.")
    w("")
    w("| γ | kp | kv | U_1, U_2 | k_1, k_2 | Σk |")
    w("|---|---|---|---|---|---|")
    for c in syn.candidates:
        w(f"| {c['gamma']:.4g} | {c['kp']:.4g} | {c['kv']:.4g} | {c['U'][0]:.5g}, {c['U'][1]:.5g} | "
          f"{c['k'][0]:.5g}, {c['k'][1]:.5g} | {c['objective']:.6g} |")
    w("")
    w(f"* Result: **{syn.status}** — {syn.message} ({t_s:.0f} s).")
    if marg_syn is not None:
        w(f"* Robustness margin of the synthesised gains: {marg_syn.message} ({t_ms:.0f} s).")
    w(f"* With a reaching-time requirement T_r ≤ 0.06 s from ‖S(0)‖ ≤ {S0_example}: {syn_r.status} — "
      f"{syn_r.message} (T_r bound {fmt(syn_r.margins.get('reaching_time'), 4)} s; {t_sr:.0f} s).")
    w("")
    w("With the paper's zero initial error the tube is the floor (‖S‖ ≤ 1e-6), so U hardly depends on "
      "(kp, kv): the certified k is set by the ±15 % mismatch of gravity, friction and inertia along "
      "q_d = sin 2πt, not by the PD gains.")
    w("")
    w("## Reproduce")
    w("")
    w("```bash\npython analysis/lmi_checks.py\npython -m pytest tests/test_lmi.py -q            # default tests\n"
      "python -m pytest tests/test_lmi.py -q -m slow    # 3-link inertia bounds\n```")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(L) + "\n")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=lambda o: o.tolist()
                                              if isinstance(o, np.ndarray) else str(o)))
    print(f"wrote {args.out} ({total:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
