"""Benchmark (issue 12): how rctc's rigorous rho bound scales, and what the obvious alternatives give.

One run, same machine, same work budget everywhere (budgets are counts: box evaluations per
per-joint objective, ``bound.work_budget``); only the public API is used (configs through
:func:`rctc.problem.config.config_from_dict`, :func:`rctc.bound.bound_mismatch`,
:func:`rctc.bound.engine.natural_interval_bound`, :func:`rctc.bound.naive.plain_interval_bound`,
:func:`rctc.bound.rho_numeric`).

a. bound CPU time (``time.process_time``), work units used and gap per joint against the number of
   joints: 2 (rctc's arm3 URDF with its elbow locked), 3 (arm3), 6 (UR5), 7 (Panda), each with
   masses +-10 %, each link's inertia tensor scaled by [0.9, 1.1], viscous/Coulomb friction +-20 %
   and the shipped example's payload range (arm3 0-0.5 kg, UR5 0-1 kg, Panda 0-3 kg), the shipped
   trajectories and gains;
b. the same against the number of uncertain parameters on Panda, adding uncertainty words one at a
   time (masses + payload = 8, + friction = 22, + inertia = 29, + COMs = 50 (the shipped
   ``panda-payload``), + payload COM = 53, + link offsets of all 7 joints = 74), with the log-log
   slope of time against the number of parameters (the growth exponent);
c. Panda: rctc's U and L against (i) rigorous bounds without branch and bound: rctc's own
   (regressor-structured) programs evaluated once in arb over the unsplit domain
   (``natural_interval_bound``), and plain interval evaluation of the dynamics program (the spatial
   RNEA/CRBA) with every input an interval, over the whole domain, over 64 equal time cells and over
   as many time cells as rctc used work units (``plain_interval_bound``); (ii) dense sampling of box x time x tube with as many point
   evaluations as rctc used work units (uniform, and with half of each parameter's samples at an end
   of its range) -- LOWER bounds, never certificates;
d. Panda: k* = U per joint against the payload range [0, m] (nominal m/2), the box of (a) otherwise
   -> its own block of reports/robots.md.

Usage::

    python analysis/bench_scaling.py [--budget 300] [--payload-budget 600] [--payloads 1,2,3,5]
                                     [--quick] [--no-write] [--skip a,b,c,d]

The defaults take ~15 min of CPU (one core; serial on purpose, so that ``time.process_time`` is the
whole cost); ``--quick`` (budget 30) checks the pipeline in ~5 min, its numbers mean nothing.

Writes the section ``bench_scaling`` of reports/benchmarks.md and ``bench_scaling_payload`` of
reports/robots.md.
"""
from __future__ import annotations

import argparse
import copy
import os
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPORTS, write_section  # noqa: E402

from rctc.bound import bound_mismatch, compute_tube, rho_numeric  # noqa: E402
from rctc.bound.engine import natural_interval_bound  # noqa: E402
from rctc.bound.naive import plain_interval_bound  # noqa: E402
from rctc.problem.config import config_from_dict, resolve_config_path  # noqa: E402

#: the comparable uncertainty of part (a) (and the base of (b) and (d))
AFFINE = {"mass": 0.10, "inertia": 0.10, "friction": 0.20}
T_CELLS = 64


def example(name: str) -> dict:
    """The raw (TOML) dict of a shipped example config."""
    return tomllib.loads(resolve_config_path(name).read_text(encoding="utf-8"))


def _with_uncertainty(raw: dict, words: dict) -> dict:
    raw = copy.deepcopy(raw)
    raw["uncertainty"] = dict(words)
    return raw


def dof_cases() -> list[tuple[str, dict]]:
    """(label, raw config) of part (a): 2, 3, 6, 7 joints with the comparable box."""
    arm3 = example("arm3")
    two = _with_uncertainty(arm3, {**AFFINE, "payload_mass": arm3["uncertainty"]["payload_mass"]})
    two["name"] = "arm3-elbow-locked"
    two["model"]["lock"] = ["elbow"]
    tr = two["trajectory"]
    for key in ("center", "amplitude", "phase"):
        tr[key] = tr[key][:2]
    two["gains"]["k"] = two["gains"]["k"][:2]
    out = [("arm3, elbow locked", two)]
    for label, name in (("arm3", "arm3"), ("UR5", "ur5"), ("Panda", "panda-payload")):
        raw = example(name)
        out.append((label, _with_uncertainty(raw, {**AFFINE, "payload_mass": raw["uncertainty"]["payload_mass"]})))
    return out


def param_cases() -> list[tuple[str, dict]]:
    """(label, raw config) of part (b): Panda, uncertainty words added one at a time."""
    base = example("panda-payload")
    levels = [
        ("masses + payload", {"mass": 0.10, "payload_mass": [0.0, 3.0]}),
        ("+ friction", {"friction": 0.20}),
        ("+ inertia", {"inertia": 0.10}),
        ("+ COMs (= panda-payload)", {"com": 0.10}),
        ("+ payload COM +-1 cm", {"payload_com": 0.01}),
        ("+ offsets of joints 1-7 +-1 mm", {"offsets": 0.001}),
    ]
    out, words = [], {}
    for label, add in levels:
        words = {**words, **add}
        raw = _with_uncertainty(base, words)
        if "offsets" in words:
            raw["model"]["offsets"] = list(range(1, 8))
        out.append((label, raw))
    return out


def payload_case(m_max: float) -> dict:
    """Part (d): the Panda box of part (a) with payload range [0, m_max], nominal m_max/2."""
    raw = _with_uncertainty(example("panda-payload"), {**AFFINE, "payload_mass": [0.0, float(m_max)]})
    raw["model"].setdefault("parameters", {})["mp"] = float(m_max) / 2
    return raw


def run_bound(label: str, raw: dict, budget: int, seed: int = 0) -> dict:
    """One rigorous bound: timings, work units, U, L, gap per joint (and the problem)."""
    cfg = config_from_dict(raw, source=label)
    p = cfg.problem
    c0, w0 = time.process_time(), time.perf_counter()
    res = bound_mismatch(p, rel_gap=cfg.resolved["bound"]["rel_gap"], work_budget=budget,
                         rng=np.random.default_rng(seed))
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    U = np.asarray(res.k_required, float)
    L = np.array([j.lower for j in res.per_joint])
    objs = res.stats["objectives"]
    row = {"label": label, "n": p.n, "n_unc": p.box.n_uncertain,
           "n_lin": len(res.stats["linear_parameters"]), "D": res.stats["n_dims_split"],
           "cpu_s": cpu, "wall_s": wall, "build_s": float(res.stats["build_seconds"]),
           "work": int(sum(o["work_used"] for o in objs.values())), "budget": budget,
           "U": U.tolist(), "L": L.tolist(), "gap": ((U - L) / L).tolist(), "status": res.status,
           "problem": p}
    print(f"{label}: n={p.n} unc={row['n_unc']} D={row['D']} cpu={cpu:.1f}s wall={wall:.1f}s "
          f"work={row['work']} max gap={100 * max(row['gap']):.2f}%", flush=True)
    return row


def sampled_lower(problem, n_samples: int, rng, ends: float = 0.0, batch: int = 4096) -> np.ndarray:
    """Per-joint max of ``|rho_i| + d_i`` over ``n_samples`` seeded points of box x time x tube
    (``sigma = sgn(dq)``): a LOWER bound of ``sup |rho_i|``.  ``ends``: the fraction of each
    parameter's samples put at an end of its range (half at each end), the rest uniform."""
    box, n = problem.box, problem.n
    tube = compute_tube(problem)
    t0, t1 = problem.trajectory.t_range
    d = np.broadcast_to(np.asarray(problem.disturbance_bound, float), (n,))
    lo, hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
    best = np.zeros(n)
    done = 0
    while done < n_samples:
        m = min(batch, n_samples - done)
        x = rng.uniform(lo, hi, (m, lo.size))
        u = rng.random((m, lo.size))
        x = np.where(u < ends / 2, lo, np.where(u < ends, hi, x))
        t = rng.uniform(t0, t1, m)
        e = rng.uniform(-1, 1, (m, n)) * tube.e_max
        de = rng.uniform(-1, 1, (m, n)) * tube.de_max
        r = np.abs(rho_numeric(problem, box.full(x), t, e, de)) + d
        if not np.all(np.isfinite(r)):
            raise FloatingPointError("sampled rho is not finite")
        best = np.maximum(best, r.max(axis=0))
        done += m
    return best


def compare(row: dict, *, t_cells: int = T_CELLS, seed: int = 1) -> dict:
    """Part (c) for a bound row: rigorous bounds without branch and bound, sampled lower bounds at
    the same number of evaluations as rctc's work units; values per joint and CPU seconds."""
    p = row["problem"]
    out = {}

    def timed(key, f):
        c0 = time.process_time()
        try:
            out[key] = np.asarray(f(), float).tolist()
        except Exception as err:  # noqa: BLE001 - a failing baseline is reported, not hidden
            out[key] = f"failed: {type(err).__name__}: {err}"
        out[key + "_cpu_s"] = time.process_time() - c0

    timed("natural", lambda: natural_interval_bound(p))
    timed("plain_1", lambda: plain_interval_bound(p, t_cells=1))
    timed(f"plain_{t_cells}", lambda: plain_interval_bound(p, t_cells=t_cells))
    N = row["work"]
    timed("plain_same", lambda: plain_interval_bound(p, t_cells=N))
    timed("sampled_uniform", lambda: sampled_lower(p, N, np.random.default_rng(seed)))
    timed("sampled_ends", lambda: sampled_lower(p, N, np.random.default_rng(seed + 1), ends=0.5))
    out["n_samples"], out["t_cells"] = N, t_cells
    return out


def loglog_slope(x, y) -> float:
    """Least-squares slope of log y against log x (the growth exponent)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def _v(xs, d=4) -> str:
    return "[" + ", ".join(f"{x:.{d}g}" for x in xs) + "]"


def _pct(xs) -> str:
    return "[" + ", ".join(f"{100 * x:.2f}" for x in xs) + "]"


def _bound_table(rows: list[dict], first: str) -> list[str]:
    lines = [f"| {first} | joints | uncertain | linear variables (exact) | split dims | CPU [s] | of which build "
             "(wall) [s] | work units | CPU / work unit [ms] | max gap % | gap % per joint | status |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['n']} | {r['n_unc']} | {r['n_lin']} | {r['D']} | {r['cpu_s']:.1f} | "
                     f"{r['build_s']:.1f} | {r['work']} | {1e3 * r['cpu_s'] / r['work']:.1f} | "
                     f"{100 * max(r['gap']):.2f} | {_pct(r['gap'])} | {r['status']} |")
    return lines


def _compare_table(row: dict, c: dict) -> list[str]:
    U, L = np.array(row["U"]), np.array(row["L"])
    tc = c["t_cells"]
    lines = [f"**{row['label']}** ({row['n_unc']} uncertain parameters; rctc: {row['work']} work units, "
             f"{row['cpu_s']:.1f} s CPU):", "",
             "| method | kind | CPU [s] | per joint [N m] | ratio to rctc's U (upper) or L (lower) |",
             "|---|---|---|---|---|",
             f"| rctc U (branch and bound, arb) | rigorous upper | {row['cpu_s']:.1f} | {_v(U)} | 1 |",
             f"| rctc L (witness) | attained (lower) | (same run) | {_v(L)} | 1 |"]
    for key, name, kind in (
            ("natural", "rctc's programs, one arb evaluation, no splitting", "rigorous upper"),
            ("plain_1", "plain interval RNEA, whole domain", "rigorous upper"),
            (f"plain_{tc}", f"plain interval RNEA, {tc} time cells", "rigorous upper"),
            ("plain_same", f"plain interval RNEA, {c['n_samples']} time cells (= rctc's work units)",
             "rigorous upper"),
            ("sampled_uniform", f"dense sampling, {c['n_samples']} points, uniform", "LOWER bound"),
            ("sampled_ends", f"dense sampling, {c['n_samples']} points, half at range ends", "LOWER bound")):
        ref = U if kind.startswith("rigorous") else L
        if isinstance(c[key], str):
            lines.append(f"| {name} | {kind} | {c[key + '_cpu_s']:.2f} | {c[key]} | - |")
            continue
        lines.append(f"| {name} | {kind} | {c[key + '_cpu_s']:.2f} | {_v(c[key])} | "
                     f"{_v(np.array(c[key]) / ref, 3)} |")
    return lines + [""]


def code_version() -> str:
    """The git commit the run used (``+ uncommitted changes in rctc/`` when the tree differs)."""
    import subprocess
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "rctc"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (no git)"
    return head + (" + uncommitted changes in rctc/" if dirty else "")


def report_text(cmd: str, load0, load1, total_cpu: float, dof, params, comps, budget,
                version: str = "") -> str:
    lines = ["## Scaling of the rho bound: DOF, number of uncertain parameters; Panda vs plain "
             "interval RNEA and dense sampling (issue 12)", "",
             f"`{cmd}` (code at commit {version}); one run; load average (1, 5, 15 min) at start {_v(load0, 3)}, at end "
             f"{_v(load1, 3)} (2-core machine shared with other jobs: CPU seconds, `time.process_time`, "
             "are less affected than wall time, but still noisy; work units are exact counts). Total "
             f"CPU {total_cpu:.0f} s. Work budget {budget} box evaluations per objective everywhere "
             "(`bound.work_budget`); `work units` = box evaluations used over all objectives (n joints + "
             "2-norm); gap = (U - L)/L with U rigorous (arb) and L an attained witness value; "
             "`linear variables` enter rho affinely and are never split (with uncertain COMs the "
             "engine's relaxation replaces them by first/second-moment variables, so there can be "
             "more linear variables than uncertain parameters), `split dims` = t, the non-linear "
             "parameters, e, de.", ""]
    if dof:
        slope = loglog_slope([r["n"] for r in dof], [r["cpu_s"] for r in dof])
        slope_u = loglog_slope([r["n"] for r in dof], [r["cpu_s"] / r["work"] for r in dof])
        lines += ["### (a) against the number of joints", "",
                  "Masses +-10 %, link inertia tensors scaled by [0.9, 1.1], friction +-20 %, the "
                  "shipped example's payload range (arm3 0-0.5 kg, UR5 0-1 kg, Panda 0-3 kg); n = 2 is "
                  "rctc's arm3 URDF with the elbow locked (`model.lock = [\"elbow\"]`).", "",
                  *_bound_table(dof, "robot"), "",
                  f"log-log slope of CPU time against n: **{slope:.2f}**; of CPU per work unit: "
                  f"**{slope_u:.2f}**.", ""]
    if params:
        xs = [r["n_unc"] for r in params]
        slope = loglog_slope(xs, [r["cpu_s"] for r in params])
        slope_u = loglog_slope(xs, [r["cpu_s"] / r["work"] for r in params])
        lines += ["### (b) Panda against the number of uncertain parameters", "",
                  "Uncertainty words added one at a time (`rctc/problem/config.py`): `mass = 0.1`, "
                  "`payload_mass = [0, 3]`, `friction = 0.2`, `inertia = 0.1`, `com = 0.1`, "
                  "`payload_com = 0.01`, `offsets = 0.001` with `model.offsets = [1..7]`.", "",
                  *_bound_table(params, "uncertainty"), "",
                  f"log-log slope of CPU time against the number of uncertain parameters "
                  f"({xs[0]} -> {xs[-1]}): **{slope:.2f}**; of CPU per work unit: **{slope_u:.2f}** "
                  f"(vertex enumeration would be 2^{xs[0]} -> 2^{xs[-1]} point evaluations). At a fixed "
                  "budget the gap widens with the number of split (non-affine) dimensions: the cost is "
                  "polynomial per box, the budget needed for a given gap is not measured here.", ""]
    if comps:
        lines += ["### (c) Panda: rctc vs rigorous bounds without branch and bound vs dense sampling",
                  "", "Rigorous upper bounds of sup|rho_i| + d_i: rctc's U; `natural_interval_bound` "
                  "(rctc's regressor-structured programs f_i, a_ik evaluated once in arb over the "
                  "whole box x time x tube, affine parameters exact, no mean-value form); "
                  "`plain_interval_bound` (rctc/bound/naive.py: the dynamics program -- spatial "
                  "RNEA/CRBA -- run in arb with every input an interval, true side minus nominal "
                  f"side, over the whole domain, then with t split into {T_CELLS} equal cells, and "
                  "into as many cells as rctc used work units (the same budget); nothing else split). "
                  "Lower bounds: rctc's witness L; the maximum of |rho_i| + d_i "
                  "over as many seeded sample points as rctc used work units (evaluated with "
                  "`rho_numeric`), uniform or with half of each parameter's samples at an end of its "
                  "range. Sampled maxima are LOWER bounds, never certificates.", ""]
        for row, c in comps:
            lines += _compare_table(row, c)
    return "\n".join(lines)


def payload_text(cmd: str, rows: list[dict], load0, load1, budget: int, version: str = "") -> str:
    lines = ["## Panda: k* against the payload range (analysis/bench_scaling.py)", "",
             f"`{cmd}` (code at commit {version}); load average at start {_v(load0, 3)}, at end "
             f"{_v(load1, 3)}; work budget "
             f"{budget} box evaluations per objective (CPU seconds on a shared machine). Box: masses "
             "+-10 %, link inertia tensors scaled by [0.9, 1.1], friction +-20 %, payload mass in "
             "[0, m_max] at the flange with the controller's nominal m_max/2; COMs at their nominal "
             "values (the shipped `panda-payload.toml` also has COMs +-10 %); trajectory, gains and "
             "disturbance as in `panda-payload.toml`. k_i* = U_i (certified, arb); L_i attained.", "",
             "| m_max [kg] | k* = U_i [N m] | L_i [N m] | max gap % | CPU [s] | work units | status |",
             "|---|---|---|---|---|---|---|"]
    for m, r in rows:
        lines.append(f"| {m:g} | {_v(r['U'])} | {_v(r['L'])} | {100 * max(r['gap']):.2f} | {r['cpu_s']:.1f} | "
                     f"{r['work']} | {r['status']} |")
    if len(rows) >= 2:
        ms = np.array([m for m, _ in rows])
        U = np.array([r["U"] for _, r in rows])
        slopes = [float(np.polyfit(ms, U[:, i], 1)[0]) for i in range(U.shape[1])]
        lines += ["", f"Least-squares slope dk_i*/dm_max per joint: {_v(slopes, 3)} N m/kg."]
    return "\n".join(lines)


def _same(raw_a: dict, raw_b: dict) -> bool:
    return raw_a == raw_b


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=300, help="work budget of parts (a)-(c)")
    ap.add_argument("--payload-budget", type=int, default=600, help="work budget of part (d)")
    ap.add_argument("--payloads", default="1,2,3,5", help="payload maxima of part (d) [kg]")
    ap.add_argument("--skip", default="", help="parts to skip, e.g. 'b,d'")
    ap.add_argument("--quick", action="store_true", help="tiny budgets, for development (numbers meaningless)")
    ap.add_argument("--no-write", action="store_true")
    argv = sys.argv[1:] if argv is None else list(argv)
    a = ap.parse_args(argv)
    if a.quick:
        a.budget, a.payload_budget = 30, 30
        a.payloads = "1,3"
    pb = a.payload_budget
    skip = set(x.strip() for x in a.skip.split(",") if x.strip())
    cmd = "python analysis/bench_scaling.py" + "".join(f" {x}" for x in argv)
    load0 = os.getloadavg()
    version = code_version()   # at the start: the modules are imported now
    c_start = time.process_time()
    done: list[tuple[dict, int, dict]] = []    # (raw, budget, row): reuse identical bounds

    def bound(label, raw, budget):
        for r0, b0, row in done:
            if b0 == budget and _same(r0, raw):
                return {**row, "label": label}
        row = run_bound(label, raw, budget)
        done.append((raw, budget, row))
        return row

    dof = [] if "a" in skip else [bound(lb, raw, a.budget) for lb, raw in dof_cases()]
    params = [] if "b" in skip else [bound(lb, raw, a.budget) for lb, raw in param_cases()]
    comps = []
    if "c" not in skip:
        cases = param_cases()
        for i in (2, 3):   # Panda: affine box (29) and the shipped panda-payload (50)
            row = bound(cases[i][0], cases[i][1], a.budget)
            comps.append((row, compare(row)))
    if dof or params or comps:   # written before part (d): a run stopped there keeps (a)-(c)
        text = report_text(cmd, load0, os.getloadavg(), time.process_time() - c_start, dof, params,
                           comps, a.budget, version)
        print(text, flush=True)
        if not a.no_write:
            write_section("bench_scaling", text)
    prow = []
    if "d" not in skip and a.payloads:
        load_d = os.getloadavg()
        for m in (float(x) for x in a.payloads.split(",")):
            prow.append((m, bound(f"payload [0, {m:g}]", payload_case(m), pb)))
        ptxt = payload_text(cmd, prow, load_d, os.getloadavg(), pb, version)
        print(ptxt)
        if not a.no_write:
            write_section("bench_scaling_payload", ptxt, REPORTS / "robots.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
