"""Benchmark: the rho bound built from the model's straight-line program (rctc.bound.program_build).

Rows: the paper arm through the SymPy path and through the program path (same problem), and the
URDF arms arm3, UR5 and Panda (+ a 0–3 kg payload) with masses ±10 %, each link's inertia tensor
scaled by one factor ±10 %, friction ±20 %, q_d,i = mid_i + A_i sin(2 pi t), kp = 5, kv = 3, zero
initial error.  Per row: program size (n_ops), build time, bound time, U, L and the gap per joint.
Timings are wall-clock on the (shared) machine, one run each.

    python analysis/bench_bound_program.py [--robots arm3,ur5,panda] [--work-budget 2000] [--workers 1]
    python analysis/bench_bound_program.py --memory [--memory-config panda-payload]
    python analysis/bench_bound_program.py --rigorous-pass panda-payload [--search-boxes 300]

Writes the section ``bound_program`` of reports/benchmarks.md; ``--memory`` instead writes
``bound_memory``: the peak RSS of one float-search evaluation of N boxes of the config's joint-1
objective, whole (``_EVAL_CELLS`` unlimited: the pre-chunking behaviour) and in chunks of
``_EVAL_CELLS // n_ops`` boxes (each in its own process, ``resource.getrusage`` maximum RSS);
``--rigorous-pass`` writes ``rigorous_pass``: one partition code per objective evaluated by the
arb walker and by the batched RIV pass (CPU seconds, bounds).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import types
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_section  # noqa: E402

from rctc.bound import engine as B  # noqa: E402
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory  # noqa: E402

AMPLITUDES = (0.5, 0.4, 0.3, 0.35, 0.3, 0.25, 0.2)


def program_only(problem: Problem) -> Problem:
    m = problem.manipulator.model
    pm = dataclasses.replace(m, M=None, C=None, G=None, F=None, structure_key=m.structure_key + ("program",))
    man = types.SimpleNamespace(n=m.n, parameter_names=m.parameter_names, model=pm,
                                theta=problem.manipulator.theta)
    return dataclasses.replace(problem, manipulator=man)


def urdf_problem(robot: str, payload=None) -> Problem:
    from rctc.model.urdf import urdf_arm_from
    arm = urdf_arm_from(robot=robot, viscous=0.5, coulomb=1.0, payload=payload is not None)
    names, nom = arm.parameter_names, np.array(arm.theta)
    ties, src, unc, lo, hi = {}, {}, [], [], []
    for nm, x in zip(names, nom, strict=True):
        if nm[0] == "I" and nm[1].isdigit() and x != 0.0:
            link = nm[1:-2]
            if link in src:       # one scale factor per link's tensor: the box stays physical
                ties[nm] = (src[link], x / nom[names.index(src[link])])
                continue
            src[link] = nm
        rel = {"m": 0.1, "I": 0.1, "v": 0.2, "p": 0.2}.get(nm[0])
        if rel and nm[1].isdigit() and x != 0.0:
            unc.append(nm)
            lo.append(min(x * (1 - rel), x * (1 + rel)))
            hi.append(max(x * (1 - rel), x * (1 + rel)))
    if payload is not None:
        unc.append("mp")
        lo.append(0.0)
        hi.append(float(payload))
    box = ParameterBox(names, nom, tuple(unc), np.array(lo), np.array(hi), ties)
    mid = 0.5 * (np.array(arm.model.joint_lower) + np.array(arm.model.joint_upper))
    n = arm.n
    traj = Trajectory(tuple(f"{float(mid[i])!r} + {AMPLITUDES[i]}*sin(2*pi*t)" for i in range(n)),
                      (0.0, 1.0), periodic=True)
    return Problem(arm, box, traj, Gains(5.0, 3.0, 1e4), np.zeros(n), np.zeros(n), np.zeros(n))


def row(name, problem, work_budget, workers):
    t0 = time.perf_counter()
    mdl = B._build(B._structure_key(problem))
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    kw = {"workers": workers} if workers > 1 else {}
    res = B.bound_mismatch(problem, work_budget=work_budget, **kw)
    t_bound = time.perf_counter() - t0
    U = res.k_required
    L = np.array([j.lower for j in res.per_joint])
    gap = 100 * (U - L) / L
    fmt = lambda a, d: "[" + ", ".join(f"{x:.{d}f}" for x in a) + "]"  # noqa: E731
    src = getattr(mdl, "source", "sympy")
    print(f"{name}: {src} n_ops={mdl.n_ops} build={t_build:.1f}s bound={t_bound:.1f}s gap%={fmt(gap, 3)}",
          flush=True)
    return (f"| {name} | {src} | {problem.n} | {problem.box.n_uncertain} | {len(mdl.lin)} | {mdl.D} | "
            f"{mdl.n_ops} | {t_build:.1f} | {t_bound:.1f} | {fmt(U, 4)} | {fmt(L, 4)} | {fmt(gap, 2)} | "
            f"{res.status} |")


_MEM_CHILD = """
import resource, sys, time
import numpy as np
from rctc.bound import engine as B
from rctc.problem.config import load_config
cells, N, name = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
B._EVAL_CELLS = cells
prob = load_config(name).problem
mdl = B._build(B._structure_key(prob))
ctx = B._Ctx(prob, mdl, B.compute_tube(prob))
rng = np.random.default_rng(1)
a, b = rng.uniform(ctx.lo0, ctx.hi0, (2, N, len(ctx.lo0)))
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
B._eval_batch(ctx, np.minimum(a, b), np.maximum(a, b), False, 0)
dt = time.perf_counter() - t
r1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(B._chunk_boxes(ctx, 0), r0 / 1e6, r1 / 1e6, dt, mdl.D)
"""


def memory_section(name: str) -> str:
    import subprocess
    rows = []
    for label, cells, N in (("whole batch (before)", 2 ** 62, 256), ("whole batch (before)", 2 ** 62, 1024),
                            ("chunked", None, 1024), ("chunked", None, 8192)):
        c = B._EVAL_CELLS if cells is None else cells
        out = subprocess.run([sys.executable, "-c", _MEM_CHILD, str(c), str(N), name], check=True,
                             capture_output=True, text=True).stdout.split()
        chunk, r0, r1, dt, D = int(out[0]), *map(float, out[1:4]), int(out[4])
        ch = "all" if chunk >= N else str(chunk)
        print(label, N, ch, r0, r1, dt, flush=True)
        rows.append(f"| {label} | {N} | {ch} | {r0:.2f} | {r1:.2f} | {r1 - r0:.2f} | {1e3 * dt / N:.1f} |")
    return "\n".join([
        "## Memory of the float search (issue 12: bounded by memory units)",
        "",
        f"`python analysis/bench_bound_program.py --memory --memory-config {name}`; one run per row, "
        f"each in its own process (D = {D} split dimensions). A generated program keeps every "
        "intermediate (a midpoint-radius pair of arrays per operation) alive until it returns, so "
        "one evaluation of N boxes needed memory ~ N x n_ops: the search's batches of up to 16384 "
        "boxes were what made the default work budget need > 20 GB on Panda. Now a batch is "
        f"evaluated in chunks of `_EVAL_CELLS // n_ops` boxes (`_EVAL_CELLS = {B._EVAL_CELLS}`), "
        "bitwise the same numbers (tests/test_bound_memory.py). Peak RSS by `resource.getrusage` "
        "(GB, a high-water mark: growth 0.00 means the evaluation stayed below the peak of the program "
        "build before it); the time per box is wall clock on the shared machine (load ~8 on 2 cores: noisy; "
        "smaller chunks pay more Python overhead per operation).",
        "",
        "| evaluation | boxes N | boxes per chunk | RSS before [GB] | peak RSS [GB] | growth [GB] | ms per box |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ])


def rigorous_pass_section(name: str, search_boxes: int) -> str:
    """The rigorous re-evaluation of one and the same partition code per objective: arb box by
    box (the walker) vs the batched RIV pass (rctc.bound.batch_code), CPU seconds in one run."""
    from rctc.problem.config import load_config
    pb = load_config(name).problem
    mdl = B._build(B._structure_key(pb))
    ctx = B._Ctx(pb, mdl, B.compute_tube(pb))
    rows = []
    for obj in range(mdl.n + 1):
        tree, _best, _conv, _it, _nb = B._search(ctx, obj, search_boxes, 0.01)
        _acc, code, _u = B._cover(tree)
        res = {}
        for batch in (False, True):
            B._RIGOROUS_BATCH = batch
            t = time.process_time()
            v, _c, nb = B._arb_code(ctx, code, ctx.lo0, ctx.hi0, obj)
            res[batch] = (B._up(v), nb, time.process_time() - t)
        B._RIGOROUS_BATCH = True
        (ua, na, ta), (ub, nb_, tb) = res[False], res[True]
        print(obj, res, flush=True)
        rows.append(f"| {B._obj_name(ctx, obj)} | {code.count(-1)} | {na} | {ta:.1f} | {1e3 * ta / na:.1f} | "
                    f"{tb:.1f} | {1e3 * tb / nb_:.1f} | {ta / tb:.1f}x | {ua:.6g} | {ub:.6g} | "
                    f"{100 * (ub / ua - 1):+.3f} |")
    return "\n".join([
        f"## Rigorous pass of the bound: arb walker vs batched RIV ({name})",
        "",
        f"`python analysis/bench_bound_program.py --rigorous-pass {name} --search-boxes {search_boxes}`; "
        "per objective the float search's cover code (search budget above), then the same code "
        "evaluated rigorously (verification mode: no refinement) by the arb walker "
        "(`engine._RIGOROUS_BATCH = False`) and by the batched outward-rounded NumPy interval pass "
        "(rctc.bound.batch_code, chunks of `_EVAL_CELLS // n_ops` boxes). CPU seconds "
        "(`time.process_time`, one run, shared loaded 2-core machine); both bounds are rigorous "
        "(RIV is tighter on wide boxes: interval hulls vs arb's midpoint-radius products).",
        "",
        "| objective | leaves | box evaluations | arb CPU [s] | arb ms/box | RIV CPU [s] | RIV ms/box | "
        "arb / RIV | U arb | U RIV | RIV vs arb % |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--memory", action="store_true")
    ap.add_argument("--memory-config", default="panda-payload")
    ap.add_argument("--rigorous-pass", metavar="CONFIG", default=None)
    ap.add_argument("--search-boxes", type=int, default=300)
    ap.add_argument("--robots", default="arm3,ur5,panda")
    ap.add_argument("--work-budget", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    if args.rigorous_pass:
        text = rigorous_pass_section(args.rigorous_pass, args.search_boxes)
        if not args.no_write:
            write_section("rigorous_pass", text)
        print(text)
        return
    if args.memory:
        text = memory_section(args.memory_config)
        if not args.no_write:
            write_section("bound_memory", text)
        print(text)
        return
    W = args.work_budget
    rows = []
    paper = Problem.paper()
    rows.append(row("paper (SymPy path)", paper, B.DEFAULT_WORK_BUDGET, 1))
    rows.append(row("paper (program path)", program_only(paper), B.DEFAULT_WORK_BUDGET, 1))
    for robot in [r for r in args.robots.split(",") if r]:
        rows.append(row(robot, urdf_problem(robot), W, args.workers))
        if robot == "panda":
            rows.append(row("panda + payload 0-3 kg", urdf_problem(robot, payload=3.0), W, args.workers))
    text = "\n".join([
        "## rho bound from the model's program (issue 12: rctc.bound.program_build)",
        "",
        f"`python analysis/bench_bound_program.py --work-budget {W} --workers {args.workers}`; one run, "
        "wall-clock on the shared 2-core machine (other jobs running: times are upper estimates). "
        "URDF rows: masses ±10 %, link inertia tensors ±10 % (one factor per link), friction ±20 %, "
        f"work_budget {W}; paper rows: the paper problem, default budget. `lin`: parameters handled "
        "exactly (affine, not split); `D`: dimensions split (t, non-linear parameters, e, de). "
        "U rigorous (arb), L attained witness; gap = (U - L)/L.",
        "",
        "| problem | build | n | uncertain | lin | D | n_ops | build [s] | bound [s] | U | L | gap % | status |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ])
    if not args.no_write:
        write_section("bound_program", text)
    print(text)


if __name__ == "__main__":
    main()
