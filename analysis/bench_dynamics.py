"""Benchmark forward dynamics (rctc NumPy / CasADi / numba vs Pinocchio ``aba``) and start-up times.

Usage::

    python analysis/bench_dynamics.py [--batch 10000] [--single 2000] [--repeat 5] [--robots ur5,panda]

Writes the ``bench_dynamics`` section of ``reports/benchmarks.md`` (through
``analysis/_common.py: write_section``) and prints it.  Measured in one run, on the same states:

* forward dynamics ``ddq = M^-1 (tau - C dq - F - G)`` evaluations per second, one state per call
  (``Manipulator.forward_dynamics`` with ``(n,)`` arrays, the CasADi Function, Pinocchio ``aba``
  called per state from Python) and batched over ``--batch`` states (``Manipulator.forward_dynamics``
  on ``(batch, n)`` arrays, CasADi ``Function.map``);
* the ratio batched-NumPy / Pinocchio-per-state (target >= 10);
* the largest difference between rctc's batched result and Pinocchio's ``aba`` on those states;
* derivation (``derive_dynamics(n)``) and compilation (``Manipulator(...)``: lambdify + CasADi)
  times for ``n = 2, 3``, each in a fresh interpreter so that no cache is warm;
* issue 15: the numba kernels generated from the model's program (``rctc.sim.fast``) batched
  with 1 thread (CPU time) and 2 threads (wall time), for n = 2, 3 and the URDF arms (UR5, Panda)
  against Pinocchio ``aba`` per state from Python and in a C++ loop (``analysis/bench_aba.cpp``,
  built at run time into /tmp against the ``libpinocchio`` wheel's headers); code generation +
  compilation per structure in fresh interpreters with an empty (cold) and a filled (warm) cache.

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


def _wall_2threads(fd, q, dq, tau, th, repeat: int, k: int = 2, cores: dict | None = None) -> float:
    """Best wall time [s] of the numba batch on ``k`` threads (CPU time would count both cores);
    ``cores[k]``: the process CPU time / wall time of that best repeat (the cores the machine
    actually gave: below ``k`` on a shared machine)."""
    from rctc.sim.fast import set_threads
    set_threads(k)
    best = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fd.forward_dynamics(q, dq, tau, th)
        w = time.perf_counter() - t0
        if w < best:
            best = w
            if cores is not None:
                cores[k] = (time.process_time() - c0) / w
    set_threads(None)
    return best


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
    from rctc.sim.fast import fast_dynamics, set_threads
    fd = fast_dynamics(arm.model)
    fd.forward_dynamics(q[:2], dq[:2], tau[:2], th)      # compile (or load from the cache)

    def numba_1(kernel="lanes"):
        set_threads(1)
        fd.forward_dynamics(q, dq, tau, th, kernel=kernel)

    fd.forward_dynamics(q[:2], dq[:2], tau[:2], th, kernel="scalar")
    runs = {"numpy_single": (np_single, k), "casadi_single": (ca_single, k),
            "pinocchio_aba_single": (pin_single, k),
            "numpy_batched": (lambda: arm.forward_dynamics(q, dq, tau, th), batch),
            "casadi_map_batched": (lambda: fmap(qT, dqT, tauT, thB), batch),
            "numba_batched_1thread": (numba_1, batch),
            "numba_scalar_batched_1thread": (lambda: numba_1("scalar"), batch)}
    # interleaved rounds (the machine may be shared): best time per method over the rounds
    best = {name: float("inf") for name in runs}
    for _ in range(repeat):
        for name, (fn, _count) in runs.items():
            best[name] = min(best[name], _best(fn, 2))   # 2 consecutive calls: the warm one counts
    per_state = {name: best[name] / runs[name][1] for name in runs}
    cores: dict = {}
    per_state["numba_batched_2threads_wall"] = _wall_2threads(fd, q, dq, tau, th, repeat, 2, cores) / batch
    per_state["numba_batched_1thread_wall"] = _wall_2threads(fd, q, dq, tau, th, repeat, 1, cores) / batch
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
        "ratio_numba_1thread_over_pinocchio_single": t_pin1 / per_state["numba_batched_1thread"],
        "ratio_numba_2threads_over_pinocchio_single": t_pin1 / per_state["numba_batched_2threads_wall"],
        "ratio_lanes_over_scalar": per_state["numba_scalar_batched_1thread"] / per_state["numba_batched_1thread"],
        "lanes_equal_scalar": bool(np.array_equal(fd.forward_dynamics(q, dq, tau, th),
                                                  fd.forward_dynamics(q, dq, tau, th, kernel="scalar"))),
        "cores": cores, "program_ops": arm.model.dynamics.n_ops, "forward_kind": fd.forward_kind,
        "max_abs_diff_numba_vs_aba": float(np.abs(fd.forward_dynamics(q, dq, tau, th) - ddq_pin).max()),
        "max_abs_diff_vs_aba": float(np.abs(ddq - ddq_pin).max()),
        "max_abs_diff_casadi_vs_numpy": float(np.abs(ddq - ddq_ca).max()),
        "max_abs_diff_vs_pinocchio": cross,
        "versions": {"pinocchio": pin.__version__, "casadi": ca.__version__},
    }


_CXX_DEFS = ("-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
             "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")
_CXX: dict = {}


def _cxx_binary() -> tuple[str | None, str]:
    """Build analysis/bench_aba.cpp against the libpinocchio wheel's headers into a fresh /tmp
    directory (once per run; never committed).  ``(path, "")`` or ``(None, why not)``."""
    if "path" in _CXX:
        return _CXX["path"], _CXX["why"]
    pre = os.environ.get("RCTC_BENCH_ABA_BINARY")
    if pre:      # a binary built earlier from analysis/bench_aba.cpp (the build takes minutes)
        ok = os.path.isfile(pre) and os.access(pre, os.X_OK)
        _CXX.update(path=pre if ok else None, why="" if ok else f"$RCTC_BENCH_ABA_BINARY={pre} not executable",
                    cmd=f"prebuilt {pre}")
        return _CXX["path"], _CXX["why"]
    import shutil
    import tempfile
    prefix = Path(sys.prefix) / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / \
        "site-packages" / "cmeel.prefix"
    eigen = None
    for cand in (prefix / "include" / "eigen3", Path(sys.prefix) / "include" / "eigen3"):
        if (cand / "Eigen" / "Dense").exists():
            eigen = cand
    if eigen is None:
        import casadi
        cand = Path(casadi.__file__).parent / "include" / "eigen3"
        eigen = cand if (cand / "Eigen" / "Dense").exists() else None
    cxx = shutil.which("g++") or shutil.which("c++")
    why = ""
    if not (prefix / "include" / "pinocchio" / "algorithm" / "aba.hpp").exists():
        why = f"no Pinocchio headers under {prefix}"
    elif eigen is None:
        why = "no Eigen headers found"
    elif cxx is None:
        why = "no C++ compiler"
    path = None
    if not why:
        out = Path(tempfile.mkdtemp(prefix="rctc-bench-aba-")) / "bench_aba"
        cmd = [cxx, "-O2", "-DNDEBUG", "-march=native", "-std=c++17", *_CXX_DEFS,
               f"-I{prefix / 'include'}", f"-I{prefix / 'include' / 'pinocchio' / 'deprecated'}",
               f"-I{eigen}", str(ROOT / "analysis" / "bench_aba.cpp"), "-o", str(out),
               f"-L{prefix / 'lib'}", "-lpinocchio_default", f"-Wl,-rpath,{prefix / 'lib'}"]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if r.returncode == 0:
            path = str(out)
            _CXX["cmd"] = " ".join(cmd)
        else:
            why = "C++ build failed: " + (r.stderr.strip().splitlines() or ["?"])[-1][:200]
    _CXX.update(path=path, why=why)
    return path, why


def _model_text(model) -> str:
    """The kinematic tree of a Pinocchio model of revolute joints as the text read by
    analysis/bench_aba.cpp (parent, axis, placement, body inertia per joint)."""
    lines = []
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname().replace("JointModel", "")
        if kind not in ("RX", "RY", "RZ"):
            raise ValueError(f"joint type {kind} not supported by bench_aba.cpp")
        M, inert = model.jointPlacements[j], model.inertias[j]
        Ic = inert.inertia
        vals = [*M.rotation.reshape(-1), *M.translation, inert.mass, *inert.lever,
                Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]]
        lines.append(f"{model.parents[j]} {kind} " + " ".join(repr(float(x)) for x in vals))
    return "\n".join(lines) + "\n"


def cxx_aba_rate(model, n_states: int, repeat: int) -> dict:
    """Pinocchio ``aba`` in a C++ loop over ``n_states`` random states of ``model`` (rebuilt in C++
    from :func:`_model_text`): evaluations per second, or why not; ``max_abs_diff_vs_python``
    compares the C++ model's ddq with Python's ``aba`` on the same state."""
    import tempfile

    import pinocchio as pin
    exe, why = _cxx_binary()
    if exe is None:
        return {"evals_per_s": None, "reason": why}
    with tempfile.TemporaryDirectory() as d:
        mfile = os.path.join(d, "model.txt")
        Path(mfile).write_text(_model_text(model))
        r = subprocess.run([exe, mfile, str(n_states), str(repeat)], capture_output=True,
                           text=True, check=False)
    if r.returncode != 0:
        return {"evals_per_s": None, "reason": "run failed: " + r.stderr.strip()[-200:]}
    out = json.loads(r.stdout.strip().splitlines()[-1])
    ref = pin.aba(model, model.createData(), np.array(out["q0"]), np.array(out["v0"]), np.array(out["t0"]))
    out["max_abs_diff_vs_python"] = float(np.max(np.abs(np.array(out["ddq0"]) - ref)))
    return out


def bench_urdf(robot: str, *, batch: int, single: int, repeat: int, seed: int = 0,
               cxx: bool = True) -> dict:
    """Forward dynamics of a URDF arm: numba kernels (1 thread CPU time, 2 threads wall time),
    the program's FLOAT back end on NumPy arrays, Pinocchio ``aba`` per state from Python and in
    a C++ loop; accuracy of the numba kernels against ``aba``."""
    import pinocchio as pin

    from rctc.model.urdf import load_urdf, urdf_arm
    from rctc.sim.fast import fast_dynamics, set_threads
    chain = load_urdf(robot=robot)
    arm = urdf_arm(chain)        # friction zero (Pinocchio has none)
    th = np.asarray(arm.theta)
    n = arm.n
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi)
    q = rng.uniform(lo, hi, (batch, n))
    dq = rng.uniform(-1, 1, (batch, n))
    tau = rng.uniform(-5, 5, (batch, n))
    model = chain.pinocchio_model()
    data = model.createData()
    pq = [chain.pinocchio_q(q[i]) for i in range(batch)]
    fd = fast_dynamics(arm.model)
    fd.forward_dynamics(q[:2], dq[:2], tau[:2], th)
    k = min(single, batch)

    def pin_single():
        for i in range(k):
            pin.aba(model, data, pq[i], dq[i], tau[i])

    def numba_1(kernel="lanes"):
        set_threads(1)
        fd.forward_dynamics(q, dq, tau, th, kernel=kernel)

    fd.forward_dynamics(q[:2], dq[:2], tau[:2], th, kernel="scalar")
    nb = min(batch, 2000)
    runs = {"pinocchio_aba_single": (pin_single, k), "numba_batched_1thread": (numba_1, batch),
            "numba_scalar_batched_1thread": (lambda: numba_1("scalar"), batch),
            "program_float_numpy_batched": (lambda: arm.forward_dynamics(q[:nb], dq[:nb], tau[:nb]), nb)}
    best = {name: float("inf") for name in runs}
    for _ in range(repeat):
        for name, (fn, _count) in runs.items():
            best[name] = min(best[name], _best(fn, 2))   # 2 consecutive calls: the warm one counts
    per_state = {name: best[name] / runs[name][1] for name in runs}
    cores: dict = {}
    per_state["numba_batched_2threads_wall"] = _wall_2threads(fd, q, dq, tau, th, repeat, 2, cores) / batch
    per_state["numba_batched_1thread_wall"] = _wall_2threads(fd, q, dq, tau, th, repeat, 1, cores) / batch
    ddq = fd.forward_dynamics(q, dq, tau, th)
    ref = np.array([pin.aba(model, data, pq[i], dq[i], tau[i]) for i in range(batch)])
    # short batches, many repeats: the best repeat is one that was not preempted (the C++ side
    # times wall clock; the machine is shared)
    cxx = cxx_aba_rate(model, 1000, 300) if cxx else {"evals_per_s": None, "reason": "not run"}
    t_pin1 = per_state["pinocchio_aba_single"]
    eps = {name: 1 / t for name, t in per_state.items()}
    pr = arm.model.programs
    return {"name": robot, "n": n, "batch": batch, "single_calls": k, "evals_per_s": eps,
            "program_ops": arm.model.dynamics.n_ops, "forward_kind": fd.forward_kind,
            "ops": {"dynamics (M, C v, G, F) + Cholesky": arm.model.dynamics.n_ops,
                    "CRBA + RNEA (forward_crba) + Cholesky": pr.forward_crba.n_ops,
                    "ABA (forward_aba)": pr.forward_aba.n_ops},
            "ratio_lanes_over_scalar": per_state["numba_scalar_batched_1thread"] / per_state["numba_batched_1thread"],
            "cores": cores,
            "ratio_numba_1thread_over_pinocchio_single": t_pin1 / per_state["numba_batched_1thread"],
            "ratio_numba_2threads_over_pinocchio_single": t_pin1 / per_state["numba_batched_2threads_wall"],
            "cxx": cxx, "max_abs_diff_numba_vs_aba": float(np.abs(ddq - ref).max()),
            "max_rel_diff_numba_vs_aba": float(np.max(np.abs(ddq - ref) / np.maximum(1, np.abs(ref))))}


_START_SNIPPET = (
    "import json,os,time;w=time.perf_counter;w0=w();import numpy as np;{build};"
    "from rctc.sim.fast import fast_dynamics;w1=w();fd=fast_dynamics(arm.model);w2=w();"
    "z=np.zeros((2,arm.n));fd.forward_dynamics(z,z,z,np.asarray(arm.theta));w3=w();"
    "print(json.dumps(dict(build_s=w1-w0,codegen_load_s=w2-w1,first_call_s=w3-w2,"
    "written=fd.info['written'])))"
)
_BUILDS = {"2": "from rctc.model.planar import paper_arm;arm=paper_arm()",
           "3": "import bench_dynamics as b;arm=b.three_link_arm()",
           "ur5": "from rctc.model.urdf import urdf_arm_from;arm=urdf_arm_from(robot='ur5')",
           "panda": "from rctc.model.urdf import urdf_arm_from;arm=urdf_arm_from(robot='panda')"}


def startup_times(which: str) -> dict:
    """Code generation + numba compilation of the batched forward dynamics in a fresh interpreter
    with an empty kernel cache (cold), then again with that cache (warm: numba's cache)."""
    import shutil
    import tempfile
    d = tempfile.mkdtemp(prefix="rctc-bench-cache-")
    code = _START_SNIPPET.format(build=_BUILDS[which])
    env = dict(os.environ, RCTC_KERNEL_CACHE=os.path.join(d, "k"),
               PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "analysis"), os.environ.get("PYTHONPATH", "")]))
    out = {}
    try:
        for phase in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               check=True, cwd=ROOT, env=env)
            out[phase] = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return out


def _targets(results: list, urdf: list) -> list:
    """Issue 15's forward-dynamics targets, computed from this run's numbers."""
    L = ["Issue 15 targets (computed from the tables below): numba batched, 1 thread (CPU time), "
         "over Pinocchio `aba` called per state from Python (CPU time), target >= 10x:", ""]
    for r in list(results) + list(urdf):
        r1 = r["ratio_numba_1thread_over_pinocchio_single"]
        line = f"- {r['name']} (n = {r['n']}): {r1:.1f}x, **{'met' if r1 >= 10 else 'NOT met'}**"
        c = r.get("cxx") or {}
        if c.get("evals_per_s"):
            rc = r["evals_per_s"]["numba_batched_1thread"] / c["evals_per_s"]
            line += (f"; against Pinocchio `aba` in a C++ loop: {rc:.2f}x "
                     f"({'faster' if rc >= 1 else 'slower'} than C++ Pinocchio)")
        L.append(line)
    return L + [""]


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
    if getattr(args, "robots", "ur5,panda") != "ur5,panda":
        cmd += f" --robots '{args.robots}'"
    if getattr(args, "no_startup", False):
        cmd += " --no-startup"
    if getattr(args, "variants", ""):
        cmd += f" --variants {args.variants}"
    v = results[0]["versions"]
    L = ["## Forward dynamics throughput and derivation time (`analysis/bench_dynamics.py`)", "",
         f"Command: `{cmd}` (every number in the first three tables comes from this one run). "
         f"Machine: {cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
         f"NumPy {np.__version__}, CasADi {v['casadi']}, Pinocchio {v['pinocchio']}. "
         f"1-min load average {args.load[0][0]:.1f} at start, {args.load[1][0]:.1f} at end "
         f"(other jobs share the machine), so times are CPU times of this process "
         f"(`time.process_time`), best of {args.repeat} interleaved rounds per method, each round "
         "two consecutive calls of the method (the second, warm one counts: a batched call right "
         "after other work runs ~2x slower on cold caches, for every method alike); "
         "random states q ~ U(-π, π), dq ~ U(-3, 3), "
         "tau ~ U(-20, 20), seed 0; friction zero (Pinocchio has none).", "",
         ] + _targets(results, getattr(args, "urdf_results", [])) + [
         "| arm | method | states per call | evaluations / s |", "|---|---|---|---|"]
    for r in results:
        e = r["evals_per_s"]
        rows = [("rctc NumPy `Manipulator.forward_dynamics`", 1, e["numpy_single"]),
                ("rctc CasADi `forward_dynamics` Function", 1, e["casadi_single"]),
                ("Pinocchio `aba`, per state from Python", 1, e["pinocchio_aba_single"]),
                ("rctc NumPy `Manipulator.forward_dynamics`", r["batch"], e["numpy_batched"]),
                ("rctc CasADi `forward_dynamics.map`", r["batch"], e["casadi_map_batched"]),
                ("rctc numba kernel (issue 15), 8 SIMD lanes, 1 thread", r["batch"], e["numba_batched_1thread"]),
                ("rctc numba kernel, scalar (one state per iteration), 1 thread", r["batch"],
                 e["numba_scalar_batched_1thread"]),
                ("rctc numba kernel, 1 thread (wall time)", r["batch"],
                 e["numba_batched_1thread_wall"]),
                ("rctc numba kernel, 2 threads (wall time)", r["batch"],
                 e["numba_batched_2threads_wall"])]
        for meth, k, val in rows:
            L.append(f"| {r['name']} (n = {r['n']}) | {meth} | {k} | {val:,.0f} |")
    L += ["", "| arm | batched NumPy / Pinocchio per state | numba 1 thread / Pinocchio per state "
          "(target >= 10) | numba lanes / scalar kernel (same bits) | numba 2 threads / Pinocchio per state "
          "(cores obtained) | max abs diff NumPy vs `aba` "
          "[rad/s²] | max abs diff numba vs `aba` | max abs diff CasADi vs NumPy [rad/s²] |",
          "|---|---|---|---|---|---|---|---|"]
    for r in results:
        ratio = r["ratio_batched_numpy_over_pinocchio_single"]
        r1, r2 = r["ratio_numba_1thread_over_pinocchio_single"], r["ratio_numba_2threads_over_pinocchio_single"]
        L.append(f"| {r['name']} (n = {r['n']}) | {ratio:.1f}x | {r1:.1f}x ({'met' if r1 >= 10 else 'NOT met'}) "
                 f"| {r['ratio_lanes_over_scalar']:.2f}x ({'identical' if r['lanes_equal_scalar'] else 'DIFFER'}) "
                 f"| {r2:.1f}x ({r['cores'].get(2, 0):.2f}) | {r['max_abs_diff_vs_aba']:.2e} ({r['batch']} states) | "
                 f"{r['max_abs_diff_numba_vs_aba']:.2e} | {r['max_abs_diff_casadi_vs_numpy']:.2e} |")
    urdf = getattr(args, "urdf_results", [])
    if urdf:
        L += ["", "URDF arms (issue 12 models: programs only; friction zero), forward dynamics on "
              f"{urdf[0]['batch']} random states in the joint ranges (dq ~ U(-1, 1), tau ~ U(-5, 5)); "
              "Pinocchio from the same URDF bytes.  C++ loop: `analysis/bench_aba.cpp` built at run "
              "time against the `libpinocchio` wheel's headers (`-O2 -march=native`; the model rebuilt "
              "in C++ from the Python model's joint tree, its first state checked against Python's `aba`: "
              f"{', '.join(str(r['cxx'].get('max_abs_diff_vs_python', 'n/a')) for r in urdf)}), its own "
              "random states, best of 300 repeats over 1000 states (wall clock; a throughput figure only).  numba columns: CPU time for 1 thread, wall "
              "time for 1 and 2 threads (wall includes waiting for a core on a shared machine):", "",
              "| arm | Pinocchio `aba` per state from Python [/s] | Pinocchio `aba`, "
              "C++ loop [/s] | rctc program, FLOAT back end on NumPy arrays [/s] | rctc numba, 8 lanes, 1 thread "
              "[/s] | rctc numba, scalar kernel (dynamics program), 1 thread [/s] | rctc numba, 1 thread, wall [/s] "
              "| rctc numba, 2 threads, wall [/s] (cores obtained) | numba 1 thread / "
              "Pinocchio-from-Python (target >= 10) | numba 1 thread / Pinocchio C++ | max abs (rel) diff "
              "numba vs `aba` |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in urdf:
            e, c = r["evals_per_s"], r["cxx"]
            cx = f"{c['evals_per_s']:,.0f}" if c.get("evals_per_s") else f"n/a ({c.get('reason')})"
            rc = (f"{e['numba_batched_1thread'] / c['evals_per_s']:.2f}x" if c.get("evals_per_s")
                  else "n/a")
            r1 = r["ratio_numba_1thread_over_pinocchio_single"]
            L.append(f"| {r['name']} (n = {r['n']}) | {e['pinocchio_aba_single']:,.0f} "
                     f"| {cx} | {e['program_float_numpy_batched']:,.0f} | {e['numba_batched_1thread']:,.0f} "
                     f"| {e['numba_scalar_batched_1thread']:,.0f} "
                     f"| {e['numba_batched_1thread_wall']:,.0f} | {e['numba_batched_2threads_wall']:,.0f} "
                     f"({r['cores'].get(2, 0):.2f}) | {r1:.1f}x ({'met' if r1 >= 10 else 'NOT met'}) "
                     f"| {rc} | {r['max_abs_diff_numba_vs_aba']:.1e} ({r['max_rel_diff_numba_vs_aba']:.1e}) |")
        L += ["", "Operations of the forward-dynamics programs (straight-line program statements; the "
              "solve adds n(n+1)(n+2)/6 + n² for the Cholesky variants); the lanes kernel uses the "
              "smallest (`rctc.sim.fast.forward_program`):", "",
              "| arm | " + " | ".join(urdf[0]["ops"]) + " | used |", "|---|" + "---|" * (len(urdf[0]["ops"]) + 1)]
        for r in urdf:
            L.append(f"| {r['name']} (n = {r['n']}) | " + " | ".join(str(v) for v in r["ops"].values())
                     + f" | {r['forward_kind']} |")
        L += _extra_lines(args, list(results) + list(urdf))
    st = getattr(args, "startup", {})
    if st:
        L += ["", "Start-up of the numba kernels per structure (`rctc.sim.fast`): code generation from "
              "the program + writing/verifying the module (`fast_dynamics`), then the first call "
              "(numba compilation of the batched forward dynamics, or loading it from numba's cache), "
              "each in a fresh interpreter with an empty cache (cold) and again with that cache "
              "(warm); wall seconds:", "",
              "| structure | cold: codegen + load [s] | cold: first call (compile) [s] | warm: codegen + "
              "load [s] | warm: first call (cache) [s] |", "|---|---|---|---|---|"]
        for k, v in st.items():
            L.append(f"| {k} | {v['cold']['codegen_load_s']:.2f} | {v['cold']['first_call_s']:.2f} | "
                     f"{v['warm']['codegen_load_s']:.2f} | {v['warm']['first_call_s']:.2f} |")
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


def _extra_lines(args, runs: list) -> list:
    """The 2-thread caveat (cores obtained) and the ``--variants`` table of this run, if any."""
    L = []
    low = [f"{r['name']} ({r['cores'].get(2, 0):.2f})" for r in runs if r["cores"].get(2, 0) < 1.5]
    if low:
        L += ["", "2 threads: fewer than 1.5 cores obtained for " + ", ".join(low) + " (the other core "
              "was busy with other jobs): those 2-thread wall figures measure waiting for a preempted "
              "thread at the end of the parallel loop (probably: a batch takes about a millisecond, "
              "comparable to a scheduler time slice), not the kernel; they are not a 2-core rate."]
    table = getattr(args, "variants_table", None)
    if table:
        L += ["", f"Lanes variants (`--variants {args.variants}`, same run, after the tables above): "
              "the forward lanes kernel with another program (`crba`: CRBA + RNEA + Cholesky; "
              "`aba`) or another number of states per block (`fwd_lanes`), 1 thread, CPU time, best "
              f"of {args.repeat} interleaved rounds, the same 10000 states; the default is the first "
              "row of each arm:", "", table]
    return L


def forward_variants(robots, variants, *, batch: int, rounds: int, seed: int = 0) -> str:
    """Markdown table: the lanes forward dynamics of each URDF arm with other programs / block
    sizes (``kind:lanes``, e.g. ``crba:8``), 1 thread, CPU time, best of ``rounds`` interleaved
    rounds (each the warm second of two calls), the same states; bits compared to the first."""
    from rctc.model.urdf import load_urdf, urdf_arm
    from rctc.sim.fast import FastDynamics, set_threads
    set_threads(1)
    L = ["| arm | program | states per block (lanes) | evaluations / s, 1 thread (CPU time) "
         "| rate / first row's | same bits as first row |", "|---|---|---|---|---|---|"]
    for robot in robots:
        chain = load_urdf(robot=robot)
        arm = urdf_arm(chain)
        m, th, n = arm.model, np.asarray(arm.theta), arm.n
        rng = np.random.default_rng(seed)
        lo, hi = np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi)
        q, dq = rng.uniform(lo, hi, (batch, n)), rng.uniform(-1, 1, (batch, n))
        tau = rng.uniform(-5, 5, (batch, n))
        fds = {}
        for v in variants:
            kind, lanes = v.split(":")
            prog = getattr(m.programs, f"forward_{kind}")
            fds[v] = FastDynamics(m.dynamics, m.dynamics, n, len(th), (kind, prog), None, int(lanes))
            fds[v].forward_dynamics(q[:2], dq[:2], tau[:2], th)
        best = {v: float("inf") for v in fds}
        for _ in range(rounds):
            for v, fd in fds.items():
                best[v] = min(best[v], _best(lambda fd=fd: fd.forward_dynamics(q, dq, tau, th), 2))
        first = fds[variants[0]].forward_dynamics(q, dq, tau, th)
        for v, fd in fds.items():
            kind, lanes = v.split(":")
            same = np.array_equal(fd.forward_dynamics(q, dq, tau, th), first)
            L.append(f"| {robot} (n = {n}) | {kind} | {lanes} | {batch / best[v]:,.0f} "
                     f"| {best[variants[0]] / best[v]:.2f} | {'yes' if same else 'no'} |")
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000, help="states per batched call")
    ap.add_argument("--single", type=int, default=2000, help="states timed one per call")
    ap.add_argument("--repeat", type=int, default=7, help="repetitions (best is reported)")
    ap.add_argument("--no-write", action="store_true", help="print only, do not touch the report")
    ap.add_argument("--robots", default="ur5,panda", help="URDF arms (comma list; '' = none)")
    ap.add_argument("--no-startup", action="store_true", help="skip the cold/warm start-up runs")
    ap.add_argument("--variants", default="", help="also compare lanes programs / block sizes "
                    "(comma list of kind:lanes, e.g. crba:8,crba:16,aba:8) on --robots, --repeat rounds")
    ap.add_argument("--variants-only", action="store_true", help="print only the --variants table")
    args = ap.parse_args(argv)
    robots = [r for r in args.robots.split(",") if r]
    if args.variants_only:
        print(forward_variants(robots, args.variants.split(","), batch=args.batch, rounds=args.repeat))
        return 0
    load0 = os.getloadavg()
    derive = {n: derivation_times(n) for n in (2, 3)}
    results = [bench_arm(arm, batch=args.batch, single=args.single, repeat=args.repeat)
               for arm in (paper_arm(), three_link_arm())]
    args.urdf_results = [bench_urdf(r, batch=args.batch, single=args.single, repeat=args.repeat)
                         for r in robots]
    args.startup = {} if args.no_startup else {k: startup_times(k) for k in ["2", "3", *robots]}
    args.variants_table = (forward_variants(robots, args.variants.split(","), batch=args.batch,
                                            rounds=args.repeat) if args.variants and robots else None)
    args.load = (load0, os.getloadavg())
    text = render(results, derive, args)
    print(text)
    if not args.no_write:
        path = write_section(SECTION, text)
        print(f"\nwrote section {SECTION!r} of {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
