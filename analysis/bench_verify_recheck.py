"""Benchmark the verifier's own rigorous re-check of URDF partitions
(``rctc.certificate.independent_spatial_rigorous``): arb box by box vs the batched NumPy interval
path, CPU seconds per box, in one run on the same random cells.

Usage::

    python analysis/bench_verify_recheck.py [--cells 1024] [--robots arm3,ur5,panda-payload]
                                             [--certificate CERT.json ...]

Cells: random sub-boxes (3 % of each range) of ``[t0, t1] x tube (e 1e-3, de 1e-2) x the COM
ranges`` (COMs, payload COM: extra interval dims; masses, inertias, friction, payload mass
affine), the shipped example configs (arm3 with COMs +-5 mm).  The arb path evaluates a few
cells (it costs ~0.4 s per UR5 cell), the batch path ``--cells`` cells in one batch.  With
``--certificate``: the whole recorded partition re-checked as ``rctc verify`` does (targets
``U_i (1 + 1e-3)``, the verify refinement budget), CPU seconds and the outcome per joint.

CPU time (``time.process_time``), not wall time: the machine is shared.  Writes the
``verify_recheck`` section of ``reports/benchmarks.md`` and prints it.
"""
from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "analysis"))

from _common import write_section  # noqa: E402

from rctc.certificate import independent_spatial_rigorous as isr  # noqa: E402
from rctc.certificate.verify.upper_bounds import URDF_REFINE_BOXES  # noqa: E402
from rctc.problem.config import load_config  # noqa: E402

ARB_CELLS = {"arm3": 8, "ur5": 3, "panda-payload": 2}


def _setup(name: str):
    ov = ["uncertainty.com_absolute=0.005"] if name == "arm3" else []
    cfg = json.loads(json.dumps(load_config(ROOT / "rctc" / "examples" / f"{name}.toml",
                                            overrides=ov).resolved))
    n = len(cfg["model"]["joints"])
    t0, t1 = cfg["trajectory"]["t_range"]
    dims = ["t"] + [f"e{i + 1}" for i in range(n)] + [f"de{i + 1}" for i in range(n)]
    part = {"dims": dims, "domain_lo": [t0] + [-1e-3] * n + [-1e-2] * n,
            "domain_hi": [t1] + [1e-3] * n + [1e-2] * n,
            "tube": {"e_max": [1e-3] * n, "de_max": [1e-2] * n},
            "trees": {f"joint{i + 1}": [-1] for i in range(n)}}
    return cfg, isr._prepare(cfg, part, ())


def _cells(s, B, seed=1):
    rng = np.random.default_rng(seed)
    lo0, hi0 = s.ext_lo, s.ext_hi
    w = (hi0 - lo0) * 0.03
    LO = lo0 + (hi0 - lo0 - w) * rng.uniform(size=(B, lo0.size))
    return LO, LO + w


def per_box(name: str, cells: int) -> dict:
    cfg, s = _setup(name)
    LO, HI = _cells(s, cells)
    k = ARB_CELLS.get(name, 2)
    ev = isr._Evaluator(s, 0, {})
    ev._evaluate(LO[0], HI[0])                      # warm (trajectory lambdify, arm constants)
    c0 = time.process_time()
    arb_per = [np.array([float(x) for x in ev._evaluate(LO[b], HI[b])[0]]) for b in range(k)]
    arb_cpu = (time.process_time() - c0) / k
    be = isr._BatchEvaluator(s)
    be.evaluate(LO[:2], HI[:2])
    c0 = time.process_time()
    per = be.evaluate(LO, HI)[0]
    batch_cpu = (time.process_time() - c0) / cells
    rel = max(float(np.max(np.abs(per[b] - arb_per[b]) / arb_per[b])) for b in range(k))
    return {"robot": name, "n": s.n, "dims": len(s.ext_lo), "arb_cells": k, "arb_ms": 1e3 * arb_cpu,
            "cells": cells, "batch_ms": 1e3 * batch_cpu, "ratio": arb_cpu / batch_cpu, "rel": rel,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3}


def certificate(path: str) -> dict:
    cert = json.loads(Path(path).read_text())
    rec = [jb["upper"] for jb in cert["rho"]["per_joint"]]
    target = [u * (1 + 1e-3) for u in rec]
    c0 = time.process_time()
    own = isr.partition_upper_bounds(cert["config"], cert["partition"], refine_to=target,
                                     max_extra_boxes=URDF_REFINE_BOXES,
                                     base_dirs=(str(Path(path).resolve().parent),))
    cpu = time.process_time() - c0
    leaves = sum(v.count(-1) for k, v in cert["partition"]["trees"].items() if k != "two_norm")
    return {"path": path, "robot": cert["config"].get("name"), "cpu": cpu, "own": own, "rec": rec,
            "target": target, "leaves": leaves}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=1024)
    ap.add_argument("--robots", default="arm3,ur5,panda-payload")
    ap.add_argument("--certificate", action="append", default=[])
    args = ap.parse_args(argv)
    rows = [per_box(r, args.cells) for r in args.robots.split(",") if r]
    certs = [certificate(p) for p in args.certificate]
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        commit = "?"
    cmd = "python analysis/bench_verify_recheck.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = ["## Verifier's own rigorous URDF re-check: arb box by box vs batched NumPy intervals",
             "", f"Command: `{cmd}` (code {commit}, {platform.python_version()}; CPU time per box "
             "on the shared, loaded 2-core machine; the ratio is measured in one run on the same "
             "cells).", "",
             "| robot | n | interval dims | arb ms/box (cells) | batch ms/box (cells) | arb / batch "
             "| max rel. diff of the bounds | peak RSS MB |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['robot']} | {r['n']} | {r['dims']} | {r['arb_ms']:.1f} ({r['arb_cells']}) "
                     f"| {r['batch_ms']:.2f} ({r['cells']}) | {r['ratio']:.1f}x | {r['rel']:.2%} "
                     f"| {r['rss_mb']:.0f} |")
    for c in certs:
        own = c["own"]
        lines += ["", f"Whole partition of `{c['path']}` ({c['robot']}, {c['leaves']} leaves over "
                  f"all joints; as `rctc verify` does: targets U (1 + 1e-3), refinement budget "
                  f"{own['budget']} box evaluations): {c['cpu']:.0f} s CPU, {own['boxes']} boxes "
                  f"evaluated ({own['refined']} by refinement), exhausted = {own['exhausted']}.", "",
                  "| joint | recorded U | own enclosure | confirmed | attained at a box centre |",
                  "|---|---|---|---|---|"]
        for i, (u, o, a) in enumerate(zip(c["rec"], own["per_joint"], own["attained"], strict=True)):
            lines.append(f"| {i + 1} | {u:.6g} | {o:.6g} | {'yes' if o <= c['target'][i] else 'no'} "
                         f"| {a:.6g} |")
    text = "\n".join(lines)
    write_section("verify_recheck", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
