"""The inertia step of ``rctc certify`` for UR5 and Panda (issue 12): certified ``mu`` over the tube
(rctc.bound.inertia.tube_inertia_bounds: the closure, body dominance when COMs are uncertain)
side by side with the obvious alternatives -- the old full-joint-range call and the direct
polynomial method over the same tube -- at the same work budget (cells per inertia computation).

Writes the ``inertia_tube`` section of ``reports/benchmarks.md``.  Work units (cells) are
deterministic; CPU seconds (``time.process_time``) are noisy on a shared machine, wall seconds
more so.

Usage: ``python analysis/bench_inertia_tube.py [--robots ur5 panda-payload] [--no-write]``
"""
from __future__ import annotations

import argparse
import sys
import time

from _common import write_section

from rctc.bound.engine import compute_tube
from rctc.bound.inertia import inertia_bounds, tube_inertia_bounds
from rctc.bound.inertia_program import tube_q_boxes
from rctc.problem.config import load_config


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def _row(robot, what, r, cells, cpu, wall):
    return (f"| {robot} | {what} | {r.status} | {r.mu_min:.5g} | {r.mu_max:.5g} | {cells} | "
            f"{cpu:.1f} | {wall:.1f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", nargs="+", default=["ur5", "panda-payload"])
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    rows = []
    for robot in a.robots:
        p = load_config(robot).problem
        ti, cpu, wall = _timed(lambda p=p: tube_inertia_bounds(p, lambda mu, p=p: compute_tube(p, mu).e_max))
        cells_t = ti.true.solver_stats.get("cells_evaluated", 0)
        rows.append(_row(robot, f"tube closure, true M ({ti.true.solver_stats['method']}; M0 and "
                         f"both matrices: {ti.work['cells_evaluated']} cells, {ti.work['rounds']} "
                         "round(s), cpu/wall of both)", ti.true, cells_t, cpu, wall))
        boxes = tube_q_boxes(p.trajectory, ti.region["E_q"], pieces=ti.region["pieces"])
        r, cpu, wall = _timed(lambda p=p, b=boxes: inertia_bounds(p.manipulator, p.box, q_boxes=b,
                                                                  rel_gap=0.2))
        rows.append(_row(robot, "direct polynomial method over the same tube, true M", r,
                         r.solver_stats["cells_evaluated"], cpu, wall))
        r, cpu, wall = _timed(lambda p=p: inertia_bounds(p.manipulator, p.box))
        rows.append(_row(robot, "old call: full joint ranges, true M", r,
                         r.solver_stats.get("cells_evaluated", r.solver_stats.get("leaves")), cpu, wall))
        print("\n".join(rows[-3:]), flush=True)
    text = "\n".join([
        "## Inertia step over the tube (issue 12)", "",
        "Command: `python analysis/bench_inertia_tube.py` (one run; budget 4000 cells per inertia "
        "computation, rel_gap 0.2 for the tube, the old call's defaults for the full range). "
        "Cells are deterministic work units; CPU and wall seconds were taken on a shared, heavily "
        "loaded 2-core machine (other jobs running): read them as rough.", "",
        "| config | method | status | mu_min | mu_max | cells | CPU s | wall s |",
        "|---|---|---|---|---|---|---|---|", *rows])
    if not a.no_write:
        write_section("inertia_tube", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
