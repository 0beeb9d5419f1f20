"""Benchmark of the sweep engines and of the bound's worker pool (issue 14) -> reports/benchmarks.md.

1. A 64-cell sweep of the paper arm (8 payloads m2 x 8 uncertainty levels, ``--only bound``: the
   rigorous bound and k* per cell, not the full certify -- the engines are what is measured, and
   a full certify per cell would be ~10x the time for the same comparison) on the serial engine,
   joblib (loky, 2 workers) and a Dask LocalCluster (2 worker processes, loopback).  Each engine
   starts from an empty store; the summaries must be byte-identical (checked).
2. ``bound_mismatch`` serial vs ``workers=2`` on the paper setup (and on a URDF arm when its config
   loads), cold (a fresh pool) and warm (the pool reused), results checked identical.

Usage: ``python analysis/bench_sweep.py [--cells-per-axis 8] [--urdf arm3]``.
Wall times on a shared 2-core machine are noisy: the load average is recorded with them.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from analysis._common import write_section  # noqa: E402
from rctc.bound.engine import bound_mismatch  # noqa: E402
from rctc.jsonio import dumps  # noqa: E402
from rctc.problem.config import load_config  # noqa: E402
from rctc.sweep import Store, execute_sweep, spec_from  # noqa: E402
from rctc.sweep.engines import DaskEngine, JoblibEngine, SerialEngine  # noqa: E402
from rctc.sweep.run import load_base  # noqa: E402
from rctc.sweep.summary import to_csv  # noqa: E402


def _load() -> str:
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def sweep_bench(n_axis: int, config: str = "paper", grid: list[str] | None = None,
                set_args: list[str] | None = None) -> tuple[list[dict], int]:
    rel = np.round(np.linspace(0.02, 0.30, n_axis), 4).tolist()
    m2 = np.round(np.linspace(0.5, 4.0, n_axis), 4).tolist()
    grid = grid or [f"model.parameters.m2={','.join(map(repr, m2))}",
                    f"uncertainty.default_relative={','.join(map(repr, rel))}"]
    base, table = load_base(config)
    spec = spec_from(config, table, grid=grid, only="bound", set_args=set_args or [])
    n = len(spec.cells())
    rows, summaries = [], {}
    for name, make in (("serial", SerialEngine), ("joblib (loky, 2 workers)", lambda: JoblibEngine(2)),
                       ("Dask LocalCluster (2 workers)", lambda: DaskEngine(local_workers=2))):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            engine = make()
            t_start = time.perf_counter() - t0
            try:
                res = execute_sweep(spec, base, Store(tmp), engine)
            finally:
                engine.close()
            wall = time.perf_counter() - t0
            summaries[name] = to_csv(res)
            rows.append({"engine": name, "wall": wall, "startup": t_start, "cells": n,
                         "cell_seconds": sum(res.seconds.values()), "load": _load()})
            print(f"{name}: {wall:.1f} s", flush=True)
    identical = len(set(summaries.values())) == 1
    serial = rows[0]["wall"]
    for r in rows:
        r["speedup"] = serial / r["wall"]
        workers = 1 if r["engine"] == "serial" else 2
        # overhead per task: wall beyond the ideal serial/workers, spread over the tasks of a worker
        r["overhead"] = (r["wall"] - serial / workers) * workers / n
        r["identical"] = identical
    return rows, n


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if not k.endswith("seconds")}
    if isinstance(d, list):
        return [_strip(v) for v in d]
    return d


def bound_bench(config: str, work_budget: int | None) -> dict:
    cfg = load_config(config)
    b = cfg.bound
    wb = int(work_budget or b["work_budget"])
    out = {"config": config, "work_budget": wb}
    texts = []
    for label, w in (("serial", 1), ("2 workers, cold pool", 2), ("2 workers, warm pool", 2)):
        t0 = time.perf_counter()
        r = bound_mismatch(cfg.problem, rel_gap=b["rel_gap"], work_budget=wb, time_limit=b["time_limit"],
                           rng=np.random.default_rng(b["seed"]), workers=w)
        out[label] = time.perf_counter() - t0
        texts.append(dumps(_strip(r.to_dict())))
        out["n"] = cfg.problem.n
        out["status"] = r.status
        print(f"bound {config} {label}: {out[label]:.2f} s", flush=True)
    out["identical"] = len(set(texts)) == 1
    out["load"] = _load()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells-per-axis", type=int, default=8)
    ap.add_argument("--urdf", default="arm3", help="a URDF config for the bound/sweep comparison ('' to skip)")
    ap.add_argument("--urdf-budget", type=int, default=2000)
    ap.add_argument("--panda", action="store_true", help="also rctc bound on panda-payload (minutes per run)")
    args = ap.parse_args()
    rows, n = sweep_bench(args.cells_per_axis)
    urdf_rows = []
    if args.urdf:
        try:
            urdf_rows, n_u = sweep_bench(2, args.urdf, grid=["uncertainty.mass=0.05,0.1",
                                                             "uncertainty.friction=0.1,0.2"],
                                         set_args=[f"bound.work_budget={args.urdf_budget}"])
        except Exception as exc:  # noqa: BLE001 - the URDF path is another helper's work in progress
            print(f"URDF sweep skipped: {type(exc).__name__}: {exc}", flush=True)
    benches = [bound_bench("paper", None)]
    if args.urdf:
        for cfg in (args.urdf,) + (("panda-payload",) if args.panda else ()):
            try:
                benches.append(bound_bench(cfg, args.urdf_budget))
            except Exception as exc:  # noqa: BLE001
                print(f"bound {cfg} skipped: {type(exc).__name__}: {exc}", flush=True)
    lines = ["## Sweep engines and the bound's worker pool (`analysis/bench_sweep.py`, issue 14)", "",
             f"Command: `python analysis/bench_sweep.py --cells-per-axis {args.cells_per_axis}"
             f"{' --urdf ' + args.urdf if args.urdf else ''}{' --panda' if args.panda else ''}`. Each cell is `--only bound` (the rigorous "
             "bound and k*; a full certify per cell adds inertia, LMI and simulation steps, ~10x the time, "
             "for the same engine comparison). Each engine starts with an empty store and fresh worker "
             "processes (their start-up, imports and per-structure code generation included). "
             "The machine is shared (2 cores): the load average is in the last column.", "",
             f"### {n}-cell sweep of the paper arm (payload m2 x uncertainty)", "",
             "| engine | cells | wall [s] | speed-up | overhead per task [s] | sum of cell times [s] | "
             "summary identical | load |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['engine']} | {r['cells']} | {r['wall']:.1f} | {r['speedup']:.2f}x | "
                     f"{r['overhead']:.3f} | {r['cell_seconds']:.1f} | {r['identical']} | {r['load']} |")
    if urdf_rows:
        lines += ["", f"### {urdf_rows[0]['cells']}-cell sweep of the URDF arm `{args.urdf}` "
                  f"(mass x friction uncertainty, work budget {args.urdf_budget})", "",
                  "| engine | cells | wall [s] | speed-up | overhead per task [s] | summary identical | load |",
                  "|---|---|---|---|---|---|---|"]
        for r in urdf_rows:
            lines.append(f"| {r['engine']} | {r['cells']} | {r['wall']:.1f} | {r['speedup']:.2f}x | "
                         f"{r['overhead']:.3f} | {r['identical']} | {r['load']} |")
    lines += ["", "### `rctc bound`: serial vs 2 workers (the independent objectives: joints and the 2-norm)", "",
              "| config | n | work budget | status | serial [s] | 2 workers, cold pool [s] | "
              "2 workers, warm pool [s] | identical | load |", "|---|---|---|---|---|---|---|---|---|"]
    for b in benches:
        lines.append(f"| {b['config']} | {b['n']} | {b['work_budget']} | {b['status']} | {b['serial']:.2f} | "
                     f"{b['2 workers, cold pool']:.2f} | {b['2 workers, warm pool']:.2f} | {b['identical']} | "
                     f"{b['load']} |")
    loads = [float(r["load"].split()[2]) for r in rows + urdf_rows] + [float(b["load"].split()[2]) for b in benches]
    if max(loads) > 4:
        lines += ["", f"**Read with care:** this run had a 1-minute load average of up to {max(loads):.1f} on 2 "
                  "cores (other sessions' jobs), so each process got a fraction of a core and adding worker "
                  "processes bought no CPU: the parallel rows measure start-up and contention overhead "
                  "(note the sum of cell times growing with the engine), not scaling. On a quiet 2-core "
                  "machine the expected speed-up is bounded by 2x minus the per-worker start-up (imports "
                  "and per-structure code generation, paid once per worker process). Re-run the script "
                  "on an idle machine for scaling numbers."]
    lines += ["", "Overhead per task = (wall - serial wall / workers) x workers / cells: what each task "
              "costs beyond its share of the serial work (process start-up, imports, code generation "
              "per worker, pickling, scheduling). 'identical': the summaries (sweeps) or the "
              "`BoundResult.to_dict()` without wall times (bound) are the same bytes."]
    write_section("bench_sweep", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
