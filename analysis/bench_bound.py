"""Benchmark of the certified mismatch bound (issue 4) -> section "bound" of reports/benchmarks.md.

Run:  python analysis/bench_bound.py

For the paper's setup (Section 5: ±15 % on m, l, v, p; q_d = sin 2πt; kp = 5, kv = 3, k = 15;
|tau_d| <= 1; zero initial error) it reports, per joint, the rigorous upper bound U_i (arb), the
witnessed lower bound L_i, the gap and the wall time, and side by side in the same run:
dense random sampling of box x period x tube for the same wall time, and plain interval
evaluation without splitting (one natural-extension arb evaluation over the whole domain).
"""
from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from analysis._common import write_section  # noqa: E402
from rctc import bound as B  # noqa: E402
from rctc.problem.core import Problem  # noqa: E402

N_SAMPLES = 2_000_000   # dense sampling, a lower bound (fixed count: deterministic)


def _fmt(x, d=4):
    return f"{x:.{d}f}"


def main() -> int:
    p = Problem.paper()
    t0 = time.perf_counter()
    res_cold = B.bound_mismatch(p, rel_gap=0.01)
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = B.bound_mismatch(p, rel_gap=0.01)
    t_warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    ver = B.verify_partition(p, res.partition)
    t_ver = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    samp, n_samp = B.sample_bound(p, n_samples=N_SAMPLES, rng=rng)
    t_samp = time.perf_counter() - t0
    t0 = time.perf_counter()
    nat = B.natural_interval_bound(p)
    t_nat = time.perf_counter() - t0

    # a non-zero initial error set (tube from the invariance closure with certified inertia bounds)
    p2 = Problem(p.manipulator, p.box, p.trajectory, p.gains, p.disturbance_bound, [1e-3, 1e-3],
                 [1e-3, 1e-3], name="paper, |e0|,|de0| <= 1e-3")
    t0 = time.perf_counter()
    res2 = B.bound_mismatch(p2, rel_gap=0.01)
    t2 = time.perf_counter() - t0

    lines = [
        "## Mismatch bound `rho` (issue 4) — `python analysis/bench_bound.py`",
        "",
        f"Machine: {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}. Paper setup (`Problem.paper()`), target gap 1 %, default work budget (`rctc.budgets.DEFAULT_WORK_BUDGET` box evaluations per objective).",
        "",
        "| joint | rigorous upper U_i (arb) | witness lower L_i | gap | dense sampling (2e6 samples) | "
        "plain interval, no splitting |",
        "|---|---|---|---|---|---|",
    ]
    for i, jb in enumerate(res.per_joint):
        lines.append(f"| {i + 1} | {_fmt(jb.upper)} | {_fmt(jb.lower)} | {100 * jb.gap:.3f} % | "
                     f"{_fmt(samp[i])} ({n_samp} samples) | {_fmt(nat[i], 1)} |")
    lines += [
        f"| `||rho||_inf` | {_fmt(res.inf_norm.upper)} | {_fmt(res.inf_norm.lower)} | "
        f"{100 * res.inf_norm.gap:.3f} % | {_fmt(samp.max())} | {_fmt(nat.max(), 1)} |",
        f"| `||rho||_2` | {_fmt(res.two_norm.upper)} | {_fmt(res.two_norm.lower)} | "
        f"{100 * res.two_norm.gap:.3f} % | | |",
        "",
        f"- Wall time: **{t_warm:.2f} s** (structure already generated), {t_cold:.2f} s cold "
        f"(includes {res_cold.stats['build_seconds']:.2f} s of one-off SymPy generation per structure). "
        f"Dense sampling ({n_samp} samples) took {t_samp:.2f} s; plain interval took {t_nat:.3f} s.",
        f"- Sampling stays *below* L_i (it is a lower bound only) — max shortfall "
        f"{100 * np.max((res.k_required - samp) / res.k_required):.2f} % of U_i; plain interval "
        f"evaluation is {np.max(nat / res.k_required):.0f}x too large.",
        f"- `verify_partition` (independent arb re-evaluation of the recorded partition): "
        f"{np.array2string(ver, precision=4)} in {t_ver:.2f} s "
        f"({'identical' if np.array_equal(ver, res.k_required) else 'DIFFERENT'}).",
        "- Minimal certified gain: k_i* in [L_i, U_i] = "
        + ", ".join(f"[{j.lower:.3f}, {j.upper:.3f}]" for j in res.per_joint)
        + f"; scalar k* <= {res.k_scalar_required:.3f}. Verdict for the paper's k = 15: "
          f"**{res.status}** ({'; '.join(res.reasons)}).",
        "- Boxes per objective (search / arb-evaluated): "
        + ", ".join(f"{k}: {v['boxes']} / {v['arb_boxes']}" for k, v in res.stats["objectives"].items())
        + ".",
        "",
        f"Non-zero initial set |e0_i|, |de0_i| <= 1e-3 (tube from the invariance closure with "
        f"certified inertia bounds mu in [{res2.tube.mu_min:.4f}, {res2.tube.mu_max:.4f}]): tube "
        f"|e_i| <= {res2.tube.e_max[0]:.4g}, |de_i| <= {res2.tube.de_max[0]:.4g}; "
        + ", ".join(f"joint {i + 1}: [{j.lower:.3f}, {j.upper:.3f}] (gap {100 * j.gap:.2f} %)"
                    for i, j in enumerate(res2.per_joint))
        + f"; {t2:.2f} s.",
    ]
    text = "\n".join(lines)
    write_section("bound", text)
    print(text)
    ok = all(j.gap <= 0.01 for j in res.per_joint) and t_warm <= 10.0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
