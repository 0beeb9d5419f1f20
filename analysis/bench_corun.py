"""Is the 2-thread ceiling of the closed-loop kernel the machine?  (issue 15)

Usage::

    python analysis/bench_corun.py [--batch 4096] [--steps 1000] [--repeat 5] [--procs 2]

Runs the 1-thread paper-arm closed-loop benchmark of ``analysis/bench_sim.py`` (numba
``simulate_lanes``, robust sign law k = 50, zero-order hold at dt = 1e-3, rho tracked, random box
points) in child processes:

(a) one child alone (``NUMBA_NUM_THREADS=1``: no idle pool thread, see :func:`run_group`);
(b) ``--procs`` independent children at once (started together after each has compiled/loaded
    its kernel and warmed up; no shared memory, no threads shared);
(c) one child with ``--procs`` threads (the parallel kernel), for comparison.

Prints every child's best rate (sample-steps / wall second), its CPU seconds and cores obtained,
the sum of (b) / (a) -- the scaling two *independent* single-thread jobs get on this machine --,
and (c) / (a).  If (b) stays below 1.8x, a 1.8x thread-scaling target is bounded by the machine
(shared cores, memory bandwidth, SMT siblings or CPU quota), not by the kernel.  Nothing is
written; the load average is printed at start and end (the machine is shared).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CHILD = r"""
import json, sys, time
import numpy as np
from rctc.problem.core import Problem
from rctc.sim import simulate
from rctc.sim.controllers import RobustComputedTorque
batch, steps, repeat, thr = (int(a) for a in sys.argv[1:5])
seconds = float(sys.argv[5])
P = Problem.paper()
theta = P.box.full(P.box.sample(np.random.default_rng(0), batch))
ctrl = RobustComputedTorque(5.0, 3.0, 50.0)
kw = dict(t_final=steps * 1e-3, dt=1e-3, record=False, de0=[-1.0, 0.5], backend="numba",
          kernel="lanes", threads=thr)
simulate(P, ctrl, theta[: min(batch, 256)], **dict(kw, t_final=0.05))   # compile / load, warm up
print("ready", flush=True)
sys.stdin.readline()                                                    # the parent's go
best, k, T0, C0 = None, 0, time.perf_counter(), time.process_time()
while k < repeat or time.perf_counter() - T0 < seconds:   # >= repeat calls and >= seconds of wall
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(P, ctrl, theta, **kw)
    w, c = time.perf_counter() - t0, time.process_time() - c0
    k += 1
    if best is None or w < best[0]:
        best = (w, c)
W, C = time.perf_counter() - T0, time.process_time() - C0
w, c = best
print(json.dumps(dict(rate=batch * steps / w, wall_s=w, cpu_s=c, cores=c / w, calls=k, mean_rate=k * batch * steps / W,
                      total_wall_s=W, total_cores=C / W, iae0=float(r.iae.ravel()[0]))), flush=True)
"""


def run_group(k: int, threads: int, args) -> list:
    """``k`` children at once, each with ``threads`` threads; their result dicts.  A 1-thread
    child gets ``NUMBA_NUM_THREADS=1`` (unless ``--keep-pool``): numba's OpenMP pool otherwise
    keeps a second thread that busy-waits at the region's barrier while the one thread works
    (measured: ~0.1 CPU s per CPU s, the "cores 1.09" of a 1-thread run) and would take CPU from
    the other process of the co-run."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if threads == 1 and not args.keep_pool:
        env["NUMBA_NUM_THREADS"] = "1"
    cmd = [sys.executable, "-c", _CHILD, str(args.batch), str(args.steps), str(args.repeat), str(threads),
           str(args.seconds)]
    procs = [subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT,
                              env=env) for _ in range(k)]
    for p in procs:   # every child compiled and warm before any starts timing
        line = p.stdout.readline().strip()
        if line != "ready":
            raise RuntimeError(f"child did not start: {line!r}")
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    out = []
    for p in procs:
        text, _ = p.communicate()
        if p.returncode:
            raise RuntimeError(f"child failed ({p.returncode})")
        out.append(json.loads(text.strip().splitlines()[-1]))
    return out


def _row(label: str, r: dict) -> str:
    return (f"  {label}: best call {r['rate']:.3g} sample-steps/s (wall {r['wall_s']:.3f} s, cores "
            f"{r['cores']:.2f}); mean over {r['calls']} calls in {r['total_wall_s']:.1f} s "
            f"{r['mean_rate']:.3g} (cores {r['total_cores']:.2f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=4.0,
                    help="each child times calls for at least this long (the co-run children overlap)")
    ap.add_argument("--rounds", type=int, default=1, help="repeat (a), (b), (c) this many times, interleaved")
    ap.add_argument("--keep-pool", action="store_true",
                    help="1-thread children keep numba's default thread pool (no NUMBA_NUM_THREADS=1)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    print(f"paper arm, simulate_lanes, {args.batch} runs x {args.steps} steps, best of {args.repeat}; "
          f"{os.cpu_count()} CPUs; load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    for rnd in range(args.rounds):
        alone = run_group(1, 1, args)[0]
        co = run_group(args.procs, 1, args)
        par = run_group(1, args.procs, args)[0]
        print(f"round {rnd + 1} (load {os.getloadavg()[0]:.2f}):")
        print(_row("(a) 1 process, 1 thread, alone", alone))
        for i, r in enumerate(co):
            print(_row(f"(b) process {i + 1} of {args.procs}, 1 thread each, at once", r))
        print(_row(f"(c) 1 process, {args.procs} threads", par))
        for key, name in (("rate", "best call"), ("mean_rate", "mean")):
            tot = sum(r[key] for r in co)
            print(f"  {name}: (b) sum {tot:.3g} sample-steps/s = {tot / alone[key]:.2f}x alone (independent "
                  f"processes: this machine's ceiling for {args.procs} single-thread jobs); (c) / (a) = "
                  f"{par[key] / alone[key]:.2f}x; (c) / (b) sum = {par[key] / tot:.2f}")
        same = len({r["iae0"] for r in co + [alone, par]}) == 1
        print(f"  same IAE of run 0 in every child: {same}")
    load1 = os.getloadavg()
    print(f"load average at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
