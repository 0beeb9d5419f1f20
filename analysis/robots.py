"""Real robots (issue 12): UR5 and Panda from example-robot-data -> reports/robots.md.

For each shipped URDF example (``rctc/examples/ur5.toml``, ``rctc/examples/panda-payload.toml``):

* the rigorous bound on ``sup |rho_i|`` (:func:`rctc.bound.engine.bound_mismatch`): certified upper
  ``U_i = k_i*``, witnessed lower ``L_i`` and the gap per joint;
* the worst case: the witness of each ``L_i`` (the instant ``t``, and which uncertain parameters
  sit at an end of their range), re-evaluated with Pinocchio on an own parse of the URDF
  (:func:`rctc.certificate.independent_spatial.rho_at`) -- it must give ``L_i`` again;
* the certified inertia bounds ``mu_min I <= M <= mu_max I`` over the joint ranges and the box
  (:func:`rctc.bound.inertia_program.program_inertia_bounds`, polynomial in the number of
  parameters), with a cell budget (the gap to the attained eigenvalues is reported);
* for Panda, how ``k*`` grows with the payload range ``[0, m_max]`` (nominal ``m_max / 2``).

Usage::

    python analysis/robots.py [--budget N] [--inertia-budget CELLS] [--payloads 0.5,1,2,3]
                              [--bound-json ur5=FILE ...]

``--bound-json NAME=FILE`` takes the bound of ``NAME`` from ``rctc bound NAME --work-budget N --json
FILE`` (the same engine, run separately, e.g. on another machine) instead of recomputing it.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rctc.bound.engine import bound_mismatch
from rctc.bound.inertia_program import program_inertia_bounds
from rctc.certificate import independent_spatial as isp
from rctc.problem.config import load_config

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "reports" / "robots.md"
EXAMPLES = ("ur5", "panda-payload")


def _fmt(xs, d=4):
    return "[" + ", ".join(f"{x:.{d}g}" for x in xs) + "]"


def _ends(w: dict, unc: dict) -> str:
    out = []
    for k, (lo, hi) in unc.items():
        x = w["theta"].get(k)
        tol = 1e-9 * max(1.0, abs(lo), abs(hi))
        if x is None:
            continue
        if abs(x - lo) <= tol:
            out.append(f"{k}-")
        elif abs(x - hi) <= tol:
            out.append(f"{k}+")
    return " ".join(out) if out else "(interior)"


WORKERS = [1]   # --workers (processes per bound; the numbers do not depend on it)


def _bound(cfg, budget: int, bound_json: str | None = None) -> tuple[dict, float | None, str]:
    """(the bound as the JSON of ``rctc bound --json``, seconds or None, where it came from)."""
    if bound_json:
        return json.loads(Path(bound_json).read_text()), None, f"`{bound_json}`"
    t0 = time.perf_counter()
    res = bound_mismatch(cfg.problem, rel_gap=cfg.resolved["bound"]["rel_gap"], work_budget=budget,
                         rng=np.random.default_rng(cfg.resolved["bound"]["seed"]), workers=WORKERS[0])
    return json.loads(json.dumps(res.to_dict(), default=float)), time.perf_counter() - t0, "computed here"


def _pin_check(cfg, bd: dict) -> float:
    """max relative difference between L_i and |rho_i| at the witness evaluated with Pinocchio."""
    c = cfg.resolved
    unc = c["uncertainty"]["absolute"]
    worst = 0.0
    for i, jb in enumerate(bd["rho"]["per_joint"]):
        w = jb["witness"]
        r = isp.rho_at(c, {k: w["theta"][k] for k in unc}, w["t"], w["e"], w["de"], w["sigma"], w["tau_d"])
        worst = max(worst, abs(abs(r[i]) - jb["lower"]) / max(1e-300, jb["lower"]))
    return worst


def _soundness(cfg, bd: dict, N: int) -> tuple[list, float]:
    """``max |rho_i| + d_i`` over ``N`` seeded Pinocchio samples of box x time x tube (a quarter of each
    parameter at each end of its range, ``sigma = sgn(dq)``), divided by ``U_i``; and seconds."""
    from rctc.certificate.independent import trajectory_functions
    c, n = cfg.resolved, cfg.problem.n
    unc = c["uncertainty"]["absolute"]
    rng = np.random.default_rng(20261215)
    tube = bd["tube"]
    t0, t1 = c["trajectory"]["t_range"]
    f = trajectory_functions(tuple(c["trajectory"]["q_d"]))
    vals = {}
    for k, (lo, hi) in unc.items():
        u = rng.random(N)
        vals[k] = np.where(u < 0.25, lo, np.where(u < 0.5, hi, rng.uniform(lo, hi, N)))
    t = rng.uniform(t0, t1, N)
    e = rng.uniform(-1, 1, (N, n)) * np.asarray(tube["e_max"])
    de = rng.uniform(-1, 1, (N, n)) * np.asarray(tube["de_max"])
    dq = np.array([f(x)[1] for x in t], float) + de
    start = time.perf_counter()
    r = isp.rho_batch(c, vals, t, e, de, np.sign(dq), np.zeros((N, n)))
    worst = np.max(np.abs(r), axis=0) + np.asarray(c["disturbance"]["bound"], float)
    U = np.array([j["upper"] for j in bd["rho"]["per_joint"]])
    return (worst / U).tolist(), time.perf_counter() - start


def _robot_section(name: str, budget: int, inertia_budget: int, bound_json: str | None,
                   samples: int = 0) -> list[str]:
    cfg = load_config(name)
    c = cfg.resolved
    m = c["model"]
    unc = c["uncertainty"]["absolute"]
    bd, tb, src = _bound(cfg, budget, bound_json)
    pj = bd["rho"]["per_joint"]
    U = [j["upper"] for j in pj]
    L = [j["lower"] for j in pj]
    st = bd.get("stats", {})
    when = (f"{tb:.1f} s" if tb is not None else f"{st.get('total_seconds', float('nan')):.0f} s wall as "
            "recorded by the engine")
    lin_names = st.get("linear_parameters", [])
    n_rel = sum(1 for x in lin_names if x[:1] in ("u", "P") and x[1:2].isdigit())
    when += (f", {st.get('n_dims_split', '?')} split dimensions ({', '.join(st.get('dims', []))}), "
             f"linear (never split) variables: {len(lin_names)}")
    if n_rel:
        when += (f", of which {n_rel} are the relaxed COM offsets u = c - c0 and the entries of "
                 "P(u) = |u|^2 1 - u u^T (rctc.bound.program_build.RelaxedBody: COMs are not split; "
                 "the masses of their bodies are)")
    lines = [f"## {name}: {m['robot']} ({len(m['joints'])} joints, tip `{m['tip']}`)", "",
             f"URDF sha256 `{m['sha256']}`; joints {', '.join(m['joints'])}; {len(unc)} independent "
             f"uncertain parameters ({len(c['uncertainty'].get('ties', {}))} tied); config "
             f"`rctc/examples/{name}.toml`; k given {_fmt(cfg.problem.gains.k_vector(cfg.problem.n))}.", "",
             f"Bound ({src}): status **{bd['status']}**, {when} (work budget {budget} boxes per "
             f"objective, rel_gap target {c['bound']['rel_gap']}). Engine: {bd['message']}", "",
             "| joint | L_i (witness) [N m] | U_i = k_i* (certified) [N m] | gap | witness t [s] | "
             "parameters at an end of their range (+ upper, - lower) |",
             "|---|---|---|---|---|---|"]
    for i, jb in enumerate(pj):
        lines.append(f"| {i + 1} ({m['joints'][i]}) | {jb['lower']:.6g} | {jb['upper']:.6g} | "
                     f"{100 * (jb['upper'] - jb['lower']) / jb['lower']:.2f} % | {jb['witness']['t']:.4g} | "
                     f"{_ends(jb['witness'], unc)} |")
    lines += ["", f"Witnesses re-evaluated with Pinocchio (own parse of the URDF): max relative "
              f"difference to L_i = {_pin_check(cfg, bd):.2e}.", ""]
    if samples > 0:
        ratio, ts = _soundness(cfg, bd, samples)
        ok = all(x <= 1.0 for x in ratio)
        lines += [f"Soundness: {samples} seeded samples of box x time x tube evaluated with Pinocchio "
                  f"(not rctc's evaluator; {ts:.0f} s): max_i (sampled max |rho_i| + d_i) / U_i = "
                  f"{_fmt(ratio)} -- {'never above U' if ok else 'ABOVE U: the bound is falsified'} "
                  "(sampled values are lower bounds).", ""]
    for key, nominal_only in (("true M", False), ("nominal M0", True)):
        if inertia_budget <= 0:
            lines.append(f"- inertia bounds of the {key}: not run (--inertia-budget 0)")
            continue
        t0 = time.perf_counter()
        try:
            r = program_inertia_bounds(cfg.problem.manipulator.model, cfg.problem.box,
                                       nominal_only=nominal_only, work_budget=inertia_budget)
            ti = time.perf_counter() - t0
            wmin = r.witness_min["value"] if r.witness_min else float("nan")
            wmax = r.witness_max["value"] if r.witness_max else float("nan")
            lines.append(f"- inertia bounds of the {key} over the joint ranges x box: **{r.status}**, "
                         f"mu_min = {r.mu_min:.6g} (attained {wmin:.6g}), mu_max = {r.mu_max:.6g} "
                         f"(attained {wmax:.6g}); {inertia_budget} cells, {ti:.1f} s")
        except Exception as err:  # noqa: BLE001 - report what failed, do not hide it
            lines.append(f"- inertia bounds of the {key}: FAILED ({type(err).__name__}: {err})")
    lines += ["", f"L = {_fmt(L)}, U = k* = {_fmt(U)} N m.", ""]
    return lines


def _payload_sweep(payloads, budget: int) -> list[str]:
    lines = ["## Panda: k* against the payload range", "",
             "Payload mass range `[0, m_max]` (nominal `m_max / 2`), everything else as in "
             "`panda-payload.toml`.", "", "| m_max [kg] | U_i = k_i* [N m] | L_i [N m] | max gap | time [s] |",
             "|---|---|---|---|---|"]
    for mmax in payloads:
        cfg = load_config("panda-payload", overrides=[f"uncertainty.payload_mass=[0.0, {mmax}]",
                                                      f"model.parameters.mp={mmax / 2}"])
        bd, tb, _src = _bound(cfg, budget)
        U = [j["upper"] for j in bd["rho"]["per_joint"]]
        L = [j["lower"] for j in bd["rho"]["per_joint"]]
        gap = max((u - lo) / lo for u, lo in zip(U, L, strict=True))
        lines.append(f"| {mmax:g} | {_fmt(U)} | {_fmt(L)} | {100 * gap:.2f} % | {tb:.1f} |")
    return lines + [""]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=200000, help="bound work budget (boxes per objective)")
    ap.add_argument("--inertia-budget", type=int, default=2000, help="inertia cells per bound")
    ap.add_argument("--payloads", default="0.5,1,2,3", help="payload maxima for the Panda sweep [kg]")
    ap.add_argument("--only", default=",".join(EXAMPLES))
    ap.add_argument("--samples", type=int, default=100000, help="Pinocchio soundness samples per robot")
    ap.add_argument("--bound-json", action="append", default=[], metavar="NAME=FILE",
                    help="take NAME's bound from `rctc bound NAME --json FILE` instead of recomputing it")
    ap.add_argument("--workers", type=int, default=1, help="worker processes per bound (same numbers)")
    a = ap.parse_args()
    WORKERS[0] = a.workers
    given = dict(x.split("=", 1) for x in a.bound_json)
    t0 = time.perf_counter()
    lines = ["# Real robots: UR5 and Panda (issue 12)", "",
             f"Written by `python analysis/robots.py --budget {a.budget} --inertia-budget "
             f"{a.inertia_budget} --samples {a.samples} --payloads {a.payloads!r} --workers {a.workers}"
             + "".join(f" --bound-json {x}" for x in a.bound_json) + "`"
             + (f"; each FILE written by `rctc bound NAME --work-budget {a.budget} --json FILE`"
                if a.bound_json else "") + " (2-core machine shared with other jobs: "
             "times are wall clock under load). k* per joint is the certified upper bound U_i of "
             "sup|rho_i| over box x time x tube (rigorous: outward-rounded intervals); L_i is attained at the witness "
             "(a real point: a lower bound); both are re-evaluated by `rctc verify` (the witness with "
             "Pinocchio). Inertia bounds: certified (arb), with the gap to the attained eigenvalue.", ""]
    for name in a.only.split(","):
        lines += _robot_section(name, a.budget, a.inertia_budget, given.get(name), a.samples)
    if a.payloads:
        lines += _payload_sweep([float(x) for x in a.payloads.split(",")], a.budget)
    else:
        lines += ["## Panda: k* against the payload range", "",
                  "Not run in this invocation (`--payloads ''`); `--payloads 0.5,1,2,3` runs it.", ""]
    lines += [f"Total time {time.perf_counter() - t0:.0f} s.", ""]
    # keep the blocks other scripts own in this file (<!-- BEGIN name --> ... <!-- END name -->)
    import re
    old = OUT.read_text() if OUT.exists() else ""
    blocks = [m.group(0) for m in re.finditer(r"<!-- BEGIN (\S+) -->.*?<!-- END \1 -->", old, re.S)]
    OUT.write_text("\n".join(lines + [b + "\n" for b in blocks]))
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
