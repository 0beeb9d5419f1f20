"""Benchmark the closed-loop simulator's numba kernels (issue 15) against the C kernel, NumPy and
a Python loop over Pinocchio ``aba``.

Usage::

    python analysis/bench_sim.py [--batch 4096] [--steps 500] [--repeat 3]

Writes the ``bench_sim`` section of ``reports/benchmarks.md`` and prints it.  Measured in one run:

* the paper arm (robust sign law, corrected sign, k = 50, zero-order hold at dt = 1e-3, rho
  tracked): sample-steps per second (batch x RK4 steps / wall time) of the numba kernel with 1
  and 2 threads, the C kernel (``kernel="lanes"``, OpenMP) with 1 and 2 threads, and NumPy;
* the Panda (URDF, 7 joints; shipped config ``panda-payload``): numba with 1 and 2 threads, and a
  plain Python RK4 loop whose every stage calls Pinocchio (``rnea`` on the nominal model for the
  computed torque, ``aba`` for the plant) -- the ratio numba / that loop;
* start-up per structure: code generation + numba compilation of the closed-loop kernel in a
  fresh interpreter with an empty cache (cold) and again with that cache (warm).

Wall times (the kernels are parallel), best of ``--repeat``; the machine is shared, so the load
average is printed with the numbers.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "analysis"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from _common import write_section  # noqa: E402

from rctc.problem.core import Problem  # noqa: E402
from rctc.sim import simulate  # noqa: E402
from rctc.sim.controllers import ComputedTorque, RobustComputedTorque  # noqa: E402

SECTION = "bench_sim"
SCRIPT = "python analysis/bench_sim.py"
DT = 1e-3


def _thread_ticks() -> dict:
    """CPU clock ticks (user + system) of every thread of this process (Linux ``/proc``)."""
    out = {}
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return out
    for t in tids:
        try:
            with open(f"/proc/self/task/{t}/stat") as fh:
                f = fh.read().rsplit(")", 1)[1].split()
            out[t] = int(f[11]) + int(f[12])
        except (OSError, IndexError, ValueError):
            pass
    return out


def _best_wall(fn, repeat: int, info: dict | None = None):
    """Best wall time of ``repeat`` calls; ``info``: for the best call, the cores obtained
    (process CPU time / wall time) and the CPU seconds of each thread that ran (how the work was
    split between the threads)."""
    best, out = float("inf"), None
    hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for _ in range(repeat):
        a = _thread_ticks()
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        w, c = time.perf_counter() - t0, time.process_time() - c0
        b = _thread_ticks()
        if w < best:
            best = w
            if info is not None:
                split = sorted((b[k] - a.get(k, 0) for k in b), reverse=True)
                info.update(cores=c / w, cpu_s=c, thread_cpu_s=[x / hz for x in split if x > 0])
    return best, out


def paper_rates(batch: int, steps: int, repeat: int) -> dict:
    """Sample-steps/s on the paper arm for numba / C / NumPy and 1 / 2 threads."""
    P = Problem.paper()
    rng = np.random.default_rng(0)
    theta = P.box.full(P.box.sample(rng, batch))
    ctrl = RobustComputedTorque(5.0, 3.0, 50.0)
    kw = dict(t_final=steps * DT, dt=DT, record=False, de0=[-1.0, 0.5])
    out = {}
    for be, thr in (("numba", 1), ("numba", 2), ("c", 1), ("c", 2)):
        simulate(P, ctrl, theta[:8], t_final=0.01, dt=DT, record=False, backend=be)   # warm up
        info: dict = {}
        w, r = _best_wall(lambda be=be, thr=thr: simulate(P, ctrl, theta, backend=be, threads=thr, **kw),
                          repeat, info)
        out[f"{be}_{thr}"] = {"rate": batch * steps / w, "backend": r.backend, "result": r,
                              "rate_per_cpu_s": batch * steps / info["cpu_s"], **info}
    nb = min(batch, 256)
    w, r = _best_wall(lambda: simulate(P, ctrl, theta[:nb], backend="numpy", t_final=100 * DT, dt=DT,
                                       record=False, de0=[-1.0, 0.5]), 1)
    out["numpy"] = {"rate": nb * 100 / w, "backend": r.backend}
    a, c = out["numba_2"]["result"], out["c_2"]["result"]
    out["max_rel_diff_numba_vs_c_iae"] = float(np.max(np.abs(a.iae - c.iae) / np.abs(c.iae)))
    out["identical_1_2_threads"] = bool(np.array_equal(out["numba_1"]["result"].iae, a.iae))
    out["identical_1_2_threads_c"] = bool(np.array_equal(out["c_1"]["result"].iae, c.iae))
    for k in ("numba_1", "numba_2", "c_1", "c_2"):
        out[k].pop("result")
    return out


def _pin_python_loop(P, theta, e0, de0, steps: int) -> float:
    """Sample-steps/s of a Python RK4 loop (per-stage CTC) calling Pinocchio: ``rnea`` of the
    nominal model for the computed torque and ``aba`` of the plant, at every stage."""
    import pinocchio as pin
    chain = P.manipulator.chain
    model = chain.pinocchio_model()
    data = model.createData()
    model0 = chain.pinocchio_model()
    data0 = model0.createData()
    traj = P.trajectory
    n = P.n
    tg = DT * 0.5 * np.arange(2 * steps + 1)
    qd, dqd, ddqd = traj.q_d(tg), traj.dq_d(tg), traj.ddq_d(tg)
    kp, kv = 25.0, 10.0
    B = theta.shape[0]
    t0 = time.perf_counter()
    for _b in range(B):
        x = np.concatenate([e0, de0])
        for k in range(steps):
            ks = []
            for j, (c, idx) in enumerate(((0.0, 2 * k), (0.5, 2 * k + 1), (0.5, 2 * k + 1), (1.0, 2 * k + 2))):
                xs = x if j == 0 else x + c * DT * ks[-1]
                e, de = xs[:n], xs[n:]
                q, dq = qd[idx] + e, dqd[idx] + de
                pq = chain.pinocchio_q(q)
                tau = pin.rnea(model0, data0, pq, dq, ddqd[idx] - kp * e - kv * de)
                ddq = pin.aba(model, data, pq, dq, tau)
                ks.append(np.concatenate([de, ddq - ddqd[idx]]))
            x = x + DT / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    return B * steps / (time.perf_counter() - t0)


def panda_rates(batch: int, steps: int, repeat: int) -> dict:
    from rctc.problem.config import load_config
    P = load_config("panda-payload").problem
    rng = np.random.default_rng(0)
    theta = P.box.full(P.box.sample(rng, batch))
    n = P.n
    e0, de0 = np.full(n, 0.01), np.full(n, -0.02)
    ctrl = ComputedTorque(25.0, 10.0)
    kw = dict(t_final=steps * DT, dt=DT, record=False, e0=e0, de0=de0, control_update="stage")
    simulate(P, ctrl, theta[:2], t_final=0.01, dt=DT, record=False)   # compile / load
    out = {}
    for thr in (1, 2):
        info: dict = {}
        w, r = _best_wall(lambda thr=thr: simulate(P, ctrl, theta, threads=thr, **kw), repeat, info)
        out[f"numba_{thr}"] = {"rate": batch * steps / w, "backend": r.backend, **info}
    nb, ns = 2, min(steps, 50)
    out["pinocchio_python_loop"] = {"rate": _pin_python_loop(P, theta[:nb], e0, de0, ns),
                                    "batch": nb, "steps": ns}
    return out


_START = ("import json,time;w=time.perf_counter;w0=w();{build};from rctc.sim import simulate;"
          "from rctc.sim.controllers import ComputedTorque;w1=w();"
          "r=simulate(P,ComputedTorque(5.0,3.0),None,t_final=0.002,dt=1e-3,record=False);w2=w();"
          "print(json.dumps(dict(problem_s=w1-w0,first_simulate_s=w2-w1,backend=r.backend)))")
_BUILDS = {"paper (n = 2)": "from rctc.problem.core import Problem;P=Problem.paper()",
           "panda (n = 7)": "from rctc.problem.config import load_config;P=load_config('panda-payload').problem"}


def startup(which: str) -> dict:
    d = tempfile.mkdtemp(prefix="rctc-bench-cache-")
    env = dict(os.environ, RCTC_KERNEL_CACHE=os.path.join(d, "k"),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = {}
    try:
        for phase in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", _START.format(build=_BUILDS[which])],
                               capture_output=True, text=True, check=True, cwd=ROOT, env=env)
            out[phase] = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return out


def render(paper: dict, panda: dict | None, starts: dict, args) -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cmd = f"{SCRIPT} --batch {args.batch} --steps {args.steps} --repeat {args.repeat}"
    if args.no_panda:
        cmd += " --no-panda"
    if args.no_startup:
        cmd += " --no-startup"
    r = {k: v["rate"] for k, v in paper.items() if isinstance(v, dict)}
    ok = {True: "met", False: "NOT met"}
    L = ["## Closed-loop simulation throughput (`analysis/bench_sim.py`, issue 15)", "",
         f"Command: `{cmd}` (all numbers from this one run). Machine: {cpu}, {os.cpu_count()} cores, "
         f"shared: 1-min load average {args.load[0][0]:.1f} at start, {args.load[1][0]:.1f} at end. "
         "Wall times, best of the repeats; sample-steps/s = batch x RK4 steps / wall time."
         + (f" **The machine was overloaded during this run (load > {os.cpu_count()} cores): absolute "
            "rates are depressed and the 2-thread rows cannot show scaling; re-run on a quiet "
            "machine.**" if max(args.load[0][0], args.load[1][0]) > (os.cpu_count() or 1) else ""),
         "",
         f"Paper arm, robust sign law (k = 50), zero-order hold at dt = {DT:g} s, rho tracked, "
         f"{args.batch} random box points x {args.steps} steps:", "",
         "| backend | threads | sample-steps / s (wall) | cores obtained (CPU / wall) | CPU s per thread "
         "| sample-steps per CPU second |", "|---|---|---|---|---|---|"]
    for key, label, thr in (("numba_1", "numba (generated from the program)", 1),
                            ("numba_2", "numba (generated from the program)", 2),
                            ("c_1", "C kernel, 8 SIMD lanes (needs gcc)", 1),
                            ("c_2", "C kernel, 8 SIMD lanes (needs gcc)", 2),
                            ("numpy", "NumPy (256 runs x 100 steps)", 1)):
        v = paper[key]
        extra = (f"{v['cores']:.2f} | {', '.join(f'{x:.2f}' for x in v['thread_cpu_s'])} | "
                 f"{v['rate_per_cpu_s']:.3g}") if "cores" in v else "n/a | n/a | n/a"
        L.append(f"| {label} | {thr} | {r[key]:.3g} | {extra} |")
    L += ["", "Issue 15 targets (paper arm, 2 cores), computed from this table:"]
    for be, name in (("numba", "numba"), ("c", "C kernel (what `backend=\"auto\"` runs for the paper arm)")):
        one, two = paper[f"{be}_1"], paper[f"{be}_2"]
        s12 = r[f"{be}_2"] / r[f"{be}_1"]
        got = two.get("cores", 0.0)
        why = "" if got >= 1.8 else (f" -- not measurable in this run: the 2-thread run obtained only "
                                     f"{got:.2f} cores (shared machine; Linux autogroup scheduling gives "
                                     "each session a fixed share, so a second thread cannot add CPU under "
                                     "load)")
        eff = one["cpu_s"] / two["cpu_s"] if two.get("cpu_s") else float("nan")
        L.append(f"- {name}: {r[f'{be}_2']:.3g} sample-steps/s on 2 threads (target >= 5e7: "
                 f"**{ok[r[f'{be}_2'] >= 5e7]}**); 2 threads / 1 thread {s12:.2f}x (target >= 1.8x: "
                 f"**{ok[s12 >= 1.8]}**{why}); CPU time 1 thread / 2 threads {eff:.2f} (1.00 = no "
                 "parallel overhead; the work split per thread is in the table)")
    L += ["", f"numba / C (2 threads): {r['numba_2'] / r['c_2']:.2f}x. Max relative difference of the "
          f"IAE numba vs C: {paper['max_rel_diff_numba_vs_c_iae']:.1e}; 1- and 2-thread results "
          f"identical: numba {paper['identical_1_2_threads']}, C {paper['identical_1_2_threads_c']}."]
    if panda:
        pr = panda["pinocchio_python_loop"]
        L += ["", "Panda (URDF, 7 joints, config `panda-payload`), CTC with per-stage update, "
              f"{args.panda_batch} box points x {args.steps} steps:", "",
              "| method | threads | sample-steps / s |", "|---|---|---|",
              f"| numba (generated from the URDF program) | 1 | {panda['numba_1']['rate']:.3g} |",
              f"| numba (generated from the URDF program) | 2 (cores obtained {panda['numba_2']['cores']:.2f}) "
              f"| {panda['numba_2']['rate']:.3g} |",
              f"| Python RK4 loop, Pinocchio `rnea` + `aba` per stage ({pr['batch']} runs x "
              f"{pr['steps']} steps) | 1 | {pr['rate']:.3g} |", "",
              f"numba (2 threads) / Python loop over Pinocchio: {panda['numba_2']['rate'] / pr['rate']:.0f}x; "
              f"(1 thread: {panda['numba_1']['rate'] / pr['rate']:.0f}x)."]
    if starts:
        L += ["", "Start-up: building the problem, then the first `simulate` call (code generation from "
              "the program, module written + verified, numba compilation of the closed-loop kernel) in a "
              "fresh interpreter with an empty cache (cold), and again with that cache (warm: numba's "
              "on-disk cache):", "",
              "| structure | cold first simulate [s] | warm first simulate [s] |", "|---|---|---|"]
        for k, v in starts.items():
            L.append(f"| {k} | {v['cold']['first_simulate_s']:.1f} | {v['warm']['first_simulate_s']:.1f} |")
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--panda-batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-panda", action="store_true")
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    paper = paper_rates(args.batch, args.steps, args.repeat)
    panda = None if args.no_panda else panda_rates(args.panda_batch, args.steps, args.repeat)
    starts = {} if args.no_startup else {k: startup(k) for k in _BUILDS if not (args.no_panda and "panda" in k)}
    args.load = (load0, os.getloadavg())
    text = render(paper, panda, starts, args)
    print(text)
    if not args.no_write:
        print(f"\nwrote section {SECTION!r} of {write_section(SECTION, text)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
