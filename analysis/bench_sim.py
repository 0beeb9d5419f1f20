"""Benchmark the closed-loop simulator's numba kernels (issue 15) against the C kernel, NumPy and
a Python loop over Pinocchio ``aba``.

Usage::

    python analysis/bench_sim.py [--batch 4096] [--steps 500] [--repeat 3]

Writes the ``bench_sim`` section of ``reports/benchmarks.md`` and prints it.  Measured in one run:

* the paper arm (robust sign law, corrected sign, k = 50, zero-order hold at dt = 1e-3, rho
  tracked): sample-steps per second (batch x RK4 steps / wall time) of the numba kernels
  ``simulate_lanes`` (blocks of runs in structure-of-arrays form; the default) and
  ``simulate_batch`` (one run at a time), the C kernel (``kernel="lanes"``, OpenMP), each with 1
  and 2 threads, and NumPy; whether lanes and scalar give identical bits, and 1 and 2 threads;
* the Panda (URDF, 7 joints; shipped config ``panda-payload``): both numba kernels with 1 and 2
  threads, and a plain Python RK4 loop whose every stage calls Pinocchio (``rnea`` on the
  nominal model for the computed torque, ``aba`` for the plant) -- the ratio numba / that loop;
* start-up per structure and kernel: code generation + numba compilation of the closed-loop
  kernel in a fresh interpreter with an empty cache (cold) and again with that cache (warm).

Wall times (the kernels are parallel), best of ``--repeat`` (the rows' repeats interleaved); the
machine is shared, so the load average, the cores obtained and the rate per CPU second are
printed with the numbers.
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
from rctc.sim.fast import fast_dynamics  # noqa: E402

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


#: the paper-arm rows: (key, simulate backend, kernel, label)
PAPER_ROWS = (("lanes", "numba", "lanes", "numba `simulate_lanes` (blocks of runs, SIMD; default)"),
              ("numba", "numba", "scalar", "numba `simulate_batch` (one run at a time)"),
              ("c", "c", "lanes", "C kernel, 8 SIMD lanes (needs gcc)"))
RESULT_FIELDS = ("iae", "ise", "itae", "max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail",
                 "reaching_time", "tv_tau", "sign_switches", "peak_tau", "max_abs_rho", "e_final",
                 "de_final")


def _identical(a, b) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True) for f in RESULT_FIELDS)


def paper_rates(batch: int, steps: int, repeat: int) -> dict:
    """Sample-steps/s on the paper arm for numba lanes / numba scalar / C / NumPy and 1 / 2
    threads; the repeats of the rows are interleaved (the machine is shared)."""
    P = Problem.paper()
    rng = np.random.default_rng(0)
    theta = P.box.full(P.box.sample(rng, batch))
    ctrl = RobustComputedTorque(5.0, 3.0, 50.0)
    kw = dict(t_final=steps * DT, dt=DT, record=False, de0=[-1.0, 0.5])
    out, res = {}, {}
    for key, be, kern, _ in PAPER_ROWS:   # warm up (compile / load)
        simulate(P, ctrl, theta[:8], t_final=0.01, dt=DT, record=False, backend=be, kernel=kern)
    for _ in range(repeat):
        for key, be, kern, _ in PAPER_ROWS:
            for thr in (1, 2):
                info: dict = {}
                w, r = _best_wall(lambda be=be, thr=thr, kern=kern: simulate(
                    P, ctrl, theta, backend=be, threads=thr, kernel=kern, **kw), 1, info)
                k = f"{key}_{thr}"
                if k not in out or batch * steps / w > out[k]["rate"]:
                    out[k] = {"rate": batch * steps / w, "backend": r.backend,
                              "rate_per_cpu_s": batch * steps / info["cpu_s"], **info}
                res[k] = r
    nb = min(batch, 256)
    w, r = _best_wall(lambda: simulate(P, ctrl, theta[:nb], backend="numpy", t_final=100 * DT, dt=DT,
                                       record=False, de0=[-1.0, 0.5]), 1)
    out["numpy"] = {"rate": nb * 100 / w, "backend": r.backend}
    a, c = res["lanes_2"], res["c_2"]
    out["max_rel_diff_numba_vs_c_iae"] = float(np.max(np.abs(a.iae - c.iae) / np.abs(c.iae)))
    out["identical_lanes_scalar"] = _identical(res["lanes_1"], res["numba_1"])
    for key, _, _, _ in PAPER_ROWS:
        out[f"identical_1_2_threads_{key}"] = _identical(res[f"{key}_1"], res[f"{key}_2"])
    out["cl_lanes"] = fast_dynamics(P.manipulator.model).cl_lanes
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
    out, res = {}, {}
    for kern in ("lanes", "scalar"):   # compile / load
        simulate(P, ctrl, theta[:2], t_final=0.01, dt=DT, record=False, kernel=kern)
    for _ in range(repeat):
        for kern in ("lanes", "scalar"):
            for thr in (1, 2):
                info: dict = {}
                w, r = _best_wall(lambda thr=thr, kern=kern: simulate(P, ctrl, theta, threads=thr,
                                                                      kernel=kern, **kw), 1, info)
                k = f"{kern}_{thr}"
                if k not in out or batch * steps / w > out[k]["rate"]:
                    out[k] = {"rate": batch * steps / w, "backend": r.backend, **info}
                res[k] = r
    out["identical_lanes_scalar"] = _identical(res["lanes_1"], res["scalar_1"])
    out["identical_1_2_threads"] = _identical(res["lanes_1"], res["lanes_2"])
    out["cl_lanes"] = fast_dynamics(P.manipulator.model).cl_lanes
    nb, ns = 2, min(steps, 50)
    out["pinocchio_python_loop"] = {"rate": _pin_python_loop(P, theta[:nb], e0, de0, ns),
                                    "batch": nb, "steps": ns}
    return out


def count_run(batch: int, steps: int) -> dict:
    """The paper arm's closed loop as in :func:`paper_rates` (``simulate_lanes``, 1 thread) on a
    fixed input: warm-up (8 runs x 10 steps: loads the cached kernel), then ``batch`` runs x
    ``steps`` steps; the process an instruction counter runs (:func:`callgrind_count`: ``python
    analysis/bench_sim.py --callgrind 1024 200``).  Returns checksums of the results (the same
    for every target CPU: no fast-math, no contraction)."""
    P = Problem.paper()
    theta = P.box.full(P.box.sample(np.random.default_rng(0), batch))
    ctrl = RobustComputedTorque(5.0, 3.0, 50.0)
    kw = dict(dt=DT, record=False, de0=[-1.0, 0.5], backend="numba", kernel="lanes", threads=1)
    simulate(P, ctrl, theta[:8], t_final=10 * DT, **kw)
    r = simulate(P, ctrl, theta, t_final=steps * DT, **kw)
    return {"iae_sum": float(np.sum(r.iae)), "e_final_sum": float(np.sum(r.e_final)), "backend": r.backend}


#: the AVX2 target of the counted kernel (valgrind 3.19 executes no AVX-512)
COUNT_CPU = ("haswell", "+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+crc32,+cx16,+cx8,+f16c,+fma,+fsgsbase,+fxsr,"
             "+lzcnt,+mmx,+movbe,+pclmul,+popcnt,+rdrnd,+sahf,+sse,+sse2,+sse3,+sse4.1,+sse4.2,+ssse3,"
             "+xsave,+xsaveopt")


def callgrind_count(batch: int, steps: int) -> dict:
    """Instructions (callgrind ``Ir``, load independent) of the closed-loop kernel per sample-step:
    :func:`count_run` under ``valgrind --tool=callgrind`` with the kernel compiled for
    :data:`COUNT_CPU` (compiled and cached natively first); the kernel is the hottest function of
    the anonymous (JIT) object, ``cl_block`` with the generated functions inlined.  The warm-up's
    8 x 10 sample-steps are counted in the denominator."""
    import re
    env = dict(os.environ, PYTHONHASHSEED="0", NUMBA_CPU_NAME=COUNT_CPU[0], NUMBA_CPU_FEATURES=COUNT_CPU[1],
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    me = [sys.executable, str(Path(__file__).resolve()), "--count"]
    subprocess.run(me + ["8", "10"], check=True, cwd=ROOT, env=env, capture_output=True)
    d = tempfile.mkdtemp(prefix="rctc-callgrind-")
    try:
        out = os.path.join(d, "cg.out")
        r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"] + me
                           + [str(batch), str(steps)], check=True, cwd=ROOT, env=env, capture_output=True,
                           text=True)
        total = int(re.search(r"Collected : (\d+)", r.stderr).group(1))
        ann = subprocess.run(["callgrind_annotate", "--threshold=100", out], check=True,
                             capture_output=True, text=True).stdout
    finally:
        shutil.rmtree(d, ignore_errors=True)
    jit = [int(m.group(1).replace(",", "")) for m in re.finditer(r"^\s*([\d,]+) \(.*\)\s+\?\?\?:0x[0-9a-f]+ "
                                                                 r"\[\?\?\?\]", ann, re.M)]
    ss = batch * steps + 80
    return {"batch": batch, "steps": steps, "cpu": COUNT_CPU[0], "process_Ir": total, "kernel_Ir": jit[0],
            "kernel_Ir_per_sample_step": jit[0] / ss, "jit_Ir_per_sample_step": sum(jit) / ss,
            "result": json.loads(r.stdout.strip().splitlines()[-1])}


_START = ("import json,time;w=time.perf_counter;w0=w();{build};from rctc.sim import simulate;"
          "from rctc.sim.controllers import ComputedTorque;w1=w();"
          "r=simulate(P,ComputedTorque(5.0,3.0),None,t_final=0.002,dt=1e-3,record=False,"
          "backend='numba',kernel='{kernel}');w2=w();"
          "print(json.dumps(dict(problem_s=w1-w0,first_simulate_s=w2-w1,backend=r.backend)))")
_BUILDS = {"paper (n = 2)": "from rctc.problem.core import Problem;P=Problem.paper()",
           "panda (n = 7)": "from rctc.problem.config import load_config;P=load_config('panda-payload').problem"}


def startup(which: str) -> dict:
    """First ``simulate`` (numba, each kernel) in a fresh interpreter: cold (empty kernel cache)
    and warm (that cache)."""
    out = {}
    for kernel in ("lanes", "scalar"):
        d = tempfile.mkdtemp(prefix="rctc-bench-cache-")
        env = dict(os.environ, RCTC_KERNEL_CACHE=os.path.join(d, "k"),
                   PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        try:
            for phase in ("cold", "warm"):
                r = subprocess.run([sys.executable, "-c", _START.format(build=_BUILDS[which], kernel=kernel)],
                                   capture_output=True, text=True, check=True, cwd=ROOT, env=env)
                out[f"{kernel}_{phase}"] = json.loads(r.stdout.strip().splitlines()[-1])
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
    cmd = f"{SCRIPT} --batch {args.batch} --panda-batch {args.panda_batch} --steps {args.steps} --repeat {args.repeat}"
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
    for key, _, _, label in PAPER_ROWS:
        for thr in (1, 2):
            v = paper[f"{key}_{thr}"]
            L.append(f"| {label} | {thr} | {v['rate']:.3g} | {v['cores']:.2f} | "
                     f"{', '.join(f'{x:.2f}' for x in v['thread_cpu_s'])} | {v['rate_per_cpu_s']:.3g} |")
    L.append(f"| NumPy (256 runs x 100 steps) | 1 | {r['numpy']:.3g} | n/a | n/a | n/a |")
    L += ["", f"`simulate_lanes` advances {paper['cl_lanes']} runs per block (the paper arm's programs are "
          "small: `default_cl_lanes`).", "", "Issue 15 targets (paper arm, 2 cores), computed from this table:"]
    for be, name in (("lanes", "numba `simulate_lanes` (what `backend=\"numba\"` runs)"),
                     ("numba", "numba `simulate_batch`"),
                     ("c", "C kernel (what `backend=\"auto\"` runs for the paper arm)")):
        one, two = paper[f"{be}_1"], paper[f"{be}_2"]
        s12 = r[f"{be}_2"] / r[f"{be}_1"]
        got = two.get("cores", 0.0)
        why = "" if got >= 1.8 else (f" -- not measurable in this run: the 2-thread run obtained only "
                                     f"{got:.2f} cores (shared machine)")
        eff = one["cpu_s"] / two["cpu_s"] if two.get("cpu_s") else float("nan")
        L.append(f"- {name}: {r[f'{be}_2']:.3g} sample-steps/s on 2 threads (target >= 5e7: "
                 f"**{ok[r[f'{be}_2'] >= 5e7]}**); 2 threads / 1 thread {s12:.2f}x (target >= 1.8x: "
                 f"**{ok[s12 >= 1.8]}**{why}); CPU time 1 thread / 2 threads {eff:.2f} (1.00 = no "
                 "parallel overhead); per CPU second 2 x {:.3g} = {:.3g} (the 2-core rate if both cores "
                 "were obtained)".format(one["rate_per_cpu_s"], 2 * one["rate_per_cpu_s"]))
    L += ["", f"numba lanes / numba scalar: {r['lanes_1'] / r['numba_1']:.2f}x (1 thread), "
          f"{r['lanes_2'] / r['numba_2']:.2f}x (2 threads); numba lanes / C (2 threads): "
          f"{r['lanes_2'] / r['c_2']:.2f}x.  Results: lanes vs scalar bit-identical (every metric and "
          f"final state of every run): {paper['identical_lanes_scalar']}; 1- and 2-thread results "
          f"identical: lanes {paper['identical_1_2_threads_lanes']}, scalar "
          f"{paper['identical_1_2_threads_numba']}, C {paper['identical_1_2_threads_c']}; max relative "
          f"difference of the IAE numba vs C: {paper['max_rel_diff_numba_vs_c_iae']:.1e}."]
    if panda:
        pr = panda["pinocchio_python_loop"]
        L += ["", "Panda (URDF, 7 joints, config `panda-payload`), CTC with per-stage update, "
              f"{args.panda_batch} box points x {args.steps} steps (`simulate_lanes`: "
              f"{panda['cl_lanes']} runs per block):", "",
              "| method | threads | sample-steps / s | cores obtained |", "|---|---|---|---|"]
        for kern, label in (("lanes", "numba `simulate_lanes` (generated from the URDF program)"),
                            ("scalar", "numba `simulate_batch` (generated from the URDF program)")):
            for thr in (1, 2):
                v = panda[f"{kern}_{thr}"]
                L.append(f"| {label} | {thr} | {v['rate']:.3g} | {v['cores']:.2f} |")
        L += [f"| Python RK4 loop, Pinocchio `rnea` + `aba` per stage ({pr['batch']} runs x "
              f"{pr['steps']} steps) | 1 | {pr['rate']:.3g} | n/a |", "",
              f"numba lanes (2 threads) / Python loop over Pinocchio: {panda['lanes_2']['rate'] / pr['rate']:.0f}x "
              f"(1 thread: {panda['lanes_1']['rate'] / pr['rate']:.0f}x); lanes / scalar: "
              f"{panda['lanes_1']['rate'] / panda['scalar_1']['rate']:.2f}x (1 thread), "
              f"{panda['lanes_2']['rate'] / panda['scalar_2']['rate']:.2f}x (2 threads); lanes vs scalar "
              f"bit-identical: {panda['identical_lanes_scalar']}; 1 and 2 threads identical: "
              f"{panda['identical_1_2_threads']}."]
    if starts:
        L += ["", "Start-up: building the problem, then the first `simulate(..., backend=\"numba\")` call "
              "(code generation from the program, module written + verified, numba compilation of the "
              "closed-loop kernel) in a fresh interpreter with an empty cache (cold), and again with that "
              "cache (warm: numba's on-disk cache), for each kernel:", "",
              "| structure | lanes cold [s] | lanes warm [s] | scalar cold [s] | scalar warm [s] |",
              "|---|---|---|---|---|"]
        for k, v in starts.items():
            L.append(f"| {k} | {v['lanes_cold']['first_simulate_s']:.1f} | {v['lanes_warm']['first_simulate_s']:.1f} "
                     f"| {v['scalar_cold']['first_simulate_s']:.1f} | {v['scalar_warm']['first_simulate_s']:.1f} |")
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
    ap.add_argument("--count", type=int, nargs=2, metavar=("BATCH", "STEPS"),
                    help="only run the paper-arm simulate_lanes kernel (1 thread) once on 8 runs x 10 "
                         "steps and once on BATCH runs x STEPS steps, print nothing else (for an "
                         "instruction counter: valgrind --tool=callgrind; see count_run)")
    ap.add_argument("--callgrind", type=int, nargs=2, metavar=("BATCH", "STEPS"),
                    help="count the instructions of the closed-loop kernel per sample-step under "
                         "valgrind --tool=callgrind (AVX2 target; see callgrind_count) and exit")
    args = ap.parse_args(argv)
    if args.count:
        print(json.dumps(count_run(*args.count)))
        return 0
    if args.callgrind:
        print(json.dumps(callgrind_count(*args.callgrind)))
        return 0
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
