"""Benchmark forward dynamics (rctc NumPy / CasADi vs Pinocchio ``aba``) and derivation times.

Usage::

    python analysis/bench_dynamics.py [--batch 10000] [--single 2000] [--repeat 5]

Writes the ``bench_dynamics`` section of ``reports/benchmarks.md`` (through
``analysis/_common.py: write_section``) and prints it.  Measured in one run, on the same states:

* forward dynamics ``ddq = M^-1 (tau - C dq - F - G)`` evaluations per second, one state per call
  (``Manipulator.forward_dynamics`` with ``(n,)`` arrays, the CasADi Function, Pinocchio ``aba``
  called per state from Python) and batched over ``--batch`` states (``Manipulator.forward_dynamics``
  on ``(batch, n)`` arrays, CasADi ``Function.map``);
* the ratio batched-NumPy / Pinocchio-per-state (target >= 10);
* the largest difference between rctc's batched result and Pinocchio's ``aba`` on those states;
* derivation (``derive_dynamics(n)``) and compilation (``Manipulator(...)``: lambdify + CasADi)
  times for ``n = 2, 3``, each in a fresh interpreter so that no cache is warm.

Friction is set to zero for the throughput runs because Pinocchio's ``aba`` has none (the rctc
functions evaluate the friction term regardless).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "analysis"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from _common import write_section  # noqa: E402

from rctc.model.planar import paper_arm, planar_arm  # noqa: E402

SECTION = "bench_dynamics"
SCRIPT = "python analysis/bench_dynamics.py"

_DERIVE_SNIPPET = (
    "import json,time;c=time.process_time;w=time.perf_counter;c0,w0=c(),w();import rctc.model.planar as m;"
    "c1,w1=c(),w();sd=m.derive_dynamics({n});c2,w2=c(),w();a=m.planar_arm([1.0]*{n},[1.0]*{n});"
    "c3,w3=c(),w();print(json.dumps(dict(import_s=c1-c0,derive_s=c2-c1,compile_s=c3-c2,"
    "derive_wall_s=w2-w1,compile_wall_s=w3-w2)))"
)


def three_link_arm():
    return planar_arm((3.0, 2.0, 1.0), (1.0, 0.8, 0.6), coms=(0.45, 0.35, 0.3),
                      inertias=(0.25, 0.11, 0.03), name="three_link")


def _best(fn, repeat: int) -> float:
    """Best CPU time (``time.process_time``) of ``repeat`` calls of ``fn`` [s].

    CPU time of this process, not wall time: the benchmark machine is shared, and waiting for a
    core is not a cost of the method.  Every method here is single-threaded.
    """
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def derivation_times(n: int) -> dict:
    """Import, derivation and compilation time of an ``n``-link model in a fresh interpreter."""
    code = _DERIVE_SNIPPET.format(n=n)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT, env=env)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["command"] = f'python -c "{code}"'
    return res


def bench_arm(arm, *, batch: int, single: int, repeat: int, seed: int = 0) -> dict:
    import casadi as ca
    import pinocchio as pin

    from derivations.pinocchio_reference import build_pinocchio_model

    n = arm.n
    th = arm.theta.copy()
    th[4 * n: 6 * n] = 0.0  # no friction (Pinocchio has none)
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (batch, n))
    dq = rng.uniform(-3, 3, (batch, n))
    tau = rng.uniform(-20, 20, (batch, n))
    model, data = build_pinocchio_model(n, th)
    fd_ca = arm.casadi.functions.forward_dynamics   # the raw casadi.Function (for .map)
    k = min(single, batch)

    # one state per call
    def np_single():
        for i in range(k):
            arm.forward_dynamics(q[i], dq[i], tau[i], th)

    def ca_single():
        for i in range(k):
            fd_ca(q[i], dq[i], tau[i], th)

    def pin_single():
        for i in range(k):
            pin.aba(model, data, q[i], dq[i], tau[i])

    fmap = fd_ca.map(batch)
    qT, dqT, tauT = q.T.copy(), dq.T.copy(), tau.T.copy()
    thB = np.repeat(th[:, None], batch, axis=1)
    runs = {"numpy_single": (np_single, k), "casadi_single": (ca_single, k),
            "pinocchio_aba_single": (pin_single, k),
            "numpy_batched": (lambda: arm.forward_dynamics(q, dq, tau, th), batch),
            "casadi_map_batched": (lambda: fmap(qT, dqT, tauT, thB), batch)}
    # interleaved rounds (the machine may be shared): best time per method over the rounds
    best = {name: float("inf") for name in runs}
    for _ in range(repeat):
        for name, (fn, _count) in runs.items():
            best[name] = min(best[name], _best(fn, 1))
    per_state = {name: best[name] / runs[name][1] for name in runs}
    t_pin1, t_npB = per_state["pinocchio_aba_single"], per_state["numpy_batched"]

    # accuracy on the same states
    ddq = arm.forward_dynamics(q, dq, tau, th)
    ddq_pin = np.array([pin.aba(model, data, q[i], dq[i], tau[i]) for i in range(batch)])
    ddq_ca = np.array(fmap(qT, dqT, tauT, thB)).T
    # the other quantities of the cross-check, on the same states (tests/test_model.py does the
    # same at 200 states per arm with several parameter sets)
    from derivations.pinocchio_reference import pinocchio_dynamics
    ddq_id = rng.uniform(-10, 10, (batch, n))
    M, C, G = arm.M(q, th), arm.C(q, dq, th), arm.G(q, th)
    tau_id = arm.inverse_dynamics(q, dq, ddq_id, th)
    cross = {"M": 0.0, "C": 0.0, "G": 0.0, "rnea": 0.0}
    for i in range(batch):
        ref = pinocchio_dynamics(model, data, q[i], dq[i], ddq=ddq_id[i])
        cross["M"] = max(cross["M"], float(np.abs(M[i] - ref["M"]).max()))
        cross["C"] = max(cross["C"], float(np.abs(C[i] - ref["C"]).max()))
        cross["G"] = max(cross["G"], float(np.abs(G[i] - ref["G"]).max()))
        cross["rnea"] = max(cross["rnea"], float(np.abs(tau_id[i] - ref["rnea"]).max()))
    return {
        "name": arm.name, "n": n, "batch": batch, "single_calls": k,
        "evals_per_s": {name: 1 / t for name, t in per_state.items()},
        "ratio_batched_numpy_over_pinocchio_single": t_pin1 / t_npB,
        "max_abs_diff_vs_aba": float(np.abs(ddq - ddq_pin).max()),
        "max_abs_diff_casadi_vs_numpy": float(np.abs(ddq - ddq_ca).max()),
        "max_abs_diff_vs_pinocchio": cross,
        "versions": {"pinocchio": pin.__version__, "casadi": ca.__version__},
    }


def render(results: list, derive: dict, args) -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cmd = f"{SCRIPT} --batch {args.batch} --single {args.single} --repeat {args.repeat}"
    v = results[0]["versions"]
    L = ["## Forward dynamics throughput and derivation time (`analysis/bench_dynamics.py`)", "",
         f"Command: `{cmd}` (every number in the first three tables comes from this one run). "
         f"Machine: {cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
         f"NumPy {np.__version__}, CasADi {v['casadi']}, Pinocchio {v['pinocchio']}. "
         f"1-min load average {args.load[0][0]:.1f} at start, {args.load[1][0]:.1f} at end "
         f"(other jobs share the machine), so times are CPU times of this process "
         f"(`time.process_time`), best of {args.repeat} interleaved rounds per method; "
         "random states q ~ U(-π, π), dq ~ U(-3, 3), "
         "tau ~ U(-20, 20), seed 0; friction zero (Pinocchio has none).", "",
         "| arm | method | states per call | evaluations / s |", "|---|---|---|---|"]
    for r in results:
        e = r["evals_per_s"]
        rows = [("rctc NumPy `Manipulator.forward_dynamics`", 1, e["numpy_single"]),
                ("rctc CasADi `forward_dynamics` Function", 1, e["casadi_single"]),
                ("Pinocchio `aba`, per state from Python", 1, e["pinocchio_aba_single"]),
                ("rctc NumPy `Manipulator.forward_dynamics`", r["batch"], e["numpy_batched"]),
                ("rctc CasADi `forward_dynamics.map`", r["batch"], e["casadi_map_batched"])]
        for meth, k, val in rows:
            L.append(f"| {r['name']} (n = {r['n']}) | {meth} | {k} | {val:,.0f} |")
    L += ["", "| arm | batched NumPy / Pinocchio per state (target >= 10) | max abs diff vs `aba` "
          "[rad/s²] | max abs diff CasADi vs NumPy [rad/s²] |", "|---|---|---|---|"]
    for r in results:
        ratio = r["ratio_batched_numpy_over_pinocchio_single"]
        L.append(f"| {r['name']} (n = {r['n']}) | {ratio:.1f}x ({'met' if ratio >= 10 else 'NOT met'}) "
                 f"| {r['max_abs_diff_vs_aba']:.2e} ({r['batch']} states) | "
                 f"{r['max_abs_diff_casadi_vs_numpy']:.2e} |")
    L += ["", f"Cross-check against Pinocchio on the same {results[0]['batch']} states (ddq ~ U(-10, 10) "
          "for inverse dynamics): max abs difference (issue 2 tolerance 1e-9):", "",
          "| arm | M vs `crba` [kg m²] | C vs `computeCoriolisMatrix` | G vs `computeGeneralizedGravity` "
          "[N m] | inverse dynamics vs `rnea` [N m] | forward dynamics vs `aba` [rad/s²] |",
          "|---|---|---|---|---|---|"]
    for r in results:
        x = r["max_abs_diff_vs_pinocchio"]
        L.append(f"| {r['name']} (n = {r['n']}) | {x['M']:.1e} | {x['C']:.1e} | {x['G']:.1e} | "
                 f"{x['rnea']:.1e} | {r['max_abs_diff_vs_aba']:.1e} |")
    L += ["", "Derivation (`derive_dynamics(n)`, SymPy Euler–Lagrange + Christoffel + regressor) and "
          "compilation (`planar_arm(...)`: NumPy lambdify + CasADi Functions), each in a fresh "
          "interpreter (no warm cache); once per structure n, shared by every parameter set:", "",
          "| n | import rctc.model.planar, CPU [s] | derivation, CPU (wall) [s] | compilation, CPU (wall) [s] "
          "| command |", "|---|---|---|---|---|"]
    for n, d in derive.items():
        L.append(f"| {n} | {d['import_s']:.2f} | {d['derive_s']:.2f} ({d['derive_wall_s']:.2f}) | "
                 f"{d['compile_s']:.2f} ({d['compile_wall_s']:.2f}) | `{d['command']}` "
                 f"(run by `{SCRIPT}`) |")
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000, help="states per batched call")
    ap.add_argument("--single", type=int, default=2000, help="states timed one per call")
    ap.add_argument("--repeat", type=int, default=7, help="repetitions (best is reported)")
    ap.add_argument("--no-write", action="store_true", help="print only, do not touch the report")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    derive = {n: derivation_times(n) for n in (2, 3)}
    results = [bench_arm(arm, batch=args.batch, single=args.single, repeat=args.repeat)
               for arm in (paper_arm(), three_link_arm())]
    args.load = (load0, os.getloadavg())
    text = render(results, derive, args)
    print(text)
    if not args.no_write:
        path = write_section(SECTION, text)
        print(f"\nwrote section {SECTION!r} of {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
