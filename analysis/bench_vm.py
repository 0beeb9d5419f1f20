"""Benchmark: the compiled interpreter of tape programs (rctc.model.vm) vs the generated Python
functions it replaces (issue 12: the Panda bound), side by side in one run.

Rows 1: one program of a URDF config's bound (joint 1's gradient program and the two-norm's)
evaluated on N boxes through the Python path (``Program._python_function``: one NumPy call per
line, every intermediate alive) and through the VM, on the BALL (search) and RIV (rigorous) back
ends: CPU seconds after a warm-up call, the ratio, the schedule build, and a byte-for-byte check
of every output.  Rows 2 (``--certify``): ``rctc certify CONFIG`` in a subprocess with
``RCTC_VM=0`` and with the VM: wall seconds, CPU seconds of the process tree, peak RSS.

    python analysis/bench_vm.py [--config panda-payload] [--boxes 1024] [--certify] [--no-write]

Writes the section ``vm`` of reports/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_section  # noqa: E402

from rctc.bound import engine as B  # noqa: E402
from rctc.model.program import BALL, RIV, Ball, RIv  # noqa: E402
from rctc.problem.config import load_config  # noqa: E402


def _bytes(outs, N):
    b = []
    for x in outs:
        parts = (x.lo, x.hi) if isinstance(x, RIv) else ((x.m, x.r) if isinstance(x, Ball) else (x,))
        b.extend(np.broadcast_to(np.asarray(p, dtype=float), (N,)).tobytes() for p in parts)
    return b


def _inputs(ctx, mdl, N, rng, backend):
    c = rng.uniform(ctx.lo0, ctx.hi0, (N, mdl.D))
    w = (ctx.hi0 - ctx.lo0) / 32
    lo, hi = np.maximum(c - w, ctx.lo0), np.minimum(c + w, ctx.hi0)
    s_lo = np.where(rng.uniform(size=(N, mdl.n)) < 0.3, -1.0, 1.0)
    if backend is RIV:
        return ([RIv(lo[:, j].copy(), hi[:, j].copy()) for j in range(mdl.D)]
                + [RIv(s_lo[:, i].copy(), np.ones(N)) for i in range(mdl.n)]
                + [RIv(np.asarray(float(k))) for k in ctx.K])
    return ([Ball(lo[:, j], hi[:, j]) for j in range(mdl.D)]
            + [Ball(s_lo[:, i].copy(), np.ones(N)) for i in range(mdl.n)] + [float(k) for k in ctx.K])


def program_rows(config: str, N: int) -> list[str]:
    pb = load_config(config).problem
    mdl = B._build(B._structure_key(pb))
    ctx = B._Ctx(pb, mdl, B.compute_tube(pb))
    rng = np.random.default_rng(0)
    rows = []
    for obj in (0, mdl.n):
        P = B.joint_programs(mdl, obj).P_grad
        for be in (BALL, RIV):
            args = _inputs(ctx, mdl, N, rng, be)
            f_py, f_vm = P._python_function(be), P.function(be)
            t0 = time.process_time()
            ref = f_py(*args)
            t1 = time.process_time()
            f_vm(*args)                                # warm-up: schedule + kernel
            t2 = time.process_time()
            got = f_vm(*args)
            t3 = time.process_time()
            same = _bytes(ref, N) == _bytes(got, N)
            sch = [s for s in P._vm_schedules.values() if s][-1]
            name = B._obj_name(ctx, obj)
            print(name, be.name, f"python {t1 - t0:.2f}s vm {t3 - t2:.2f}s first {t2 - t1:.2f}s same {same}", flush=True)
            rows.append(f"| {name} | {be.name} | {P.n_ops} | {sch.n_slots} | {N} | {t1 - t0:.2f} | {t3 - t2:.3f} | "
                        f"{(t1 - t0) / max(t3 - t2, 1e-9):.1f}x | {t2 - t1 - (t3 - t2):.2f} | {'yes' if same else 'NO'} |")
    return rows


_WRAP = """
import json, resource, subprocess, sys, time
t = time.perf_counter()
p = subprocess.run(sys.argv[1:], capture_output=True, text=True)
wall = time.perf_counter() - t
r = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps([p.returncode, wall, r.ru_utime + r.ru_stime, r.ru_maxrss / 1e6, p.stdout.splitlines()[:1]]))
"""


def _run(cmd, env):
    """(exit code, wall s, CPU s of the process tree, peak RSS GB, first line): measured by a fresh
    wrapper process per command, so the peak RSS is this command's (RUSAGE_CHILDREN is a maximum
    over every child a process ever waited for)."""
    import json
    p = subprocess.run([sys.executable, "-c", _WRAP, *cmd], env=env, capture_output=True, text=True, check=True)
    return tuple(json.loads(p.stdout.strip().splitlines()[-1]))


def _certificate(out: Path) -> dict:
    import json
    c = json.loads((out / "certificate.json").read_text())
    c.pop("timestamp", None)
    return c


def certify_rows(config: str) -> list[str]:
    rows, certs = [], []
    for label, flag in (("Python path (RCTC_VM=0)", "0"), ("VM", "1")):
        env = dict(os.environ, RCTC_VM=flag)
        out = Path("/tmp") / f"rctc-bench-vm-{flag}"
        rc, wall, cpu, rss, head = _run([sys.executable, "-m", "rctc", "certify", config, "--quiet",
                                         "--out", str(out)], env)
        print(label, rc, f"{wall:.1f}s wall {cpu:.1f}s cpu {rss:.2f} GB", head, flush=True)
        rows.append(f"| `rctc certify {config}` | {label} | {rc} | {wall:.1f} | {cpu:.1f} | {rss:.2f} |")
        certs.append(_certificate(out))
    rows.append("")
    rows.append(f"The two certificate.json files are {'identical' if certs[0] == certs[1] else 'DIFFERENT'} "
                "(the timestamp removed).")
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="panda-payload")
    ap.add_argument("--boxes", type=int, default=1024)
    ap.add_argument("--certify", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    load = os.getloadavg()[0]
    rows = program_rows(a.config, a.boxes)
    text = [
        "## Compiled interpreter of tape programs vs the generated Python functions (issue 12: rctc.model.vm)",
        "",
        f"`python analysis/bench_vm.py --config {a.config} --boxes {a.boxes}"
        f"{' --certify' if a.certify else ''}`; one run, load average {load:.2f} at the start (2-core "
        "shared machine). CPU seconds of one evaluation of the gradient program on N boxes after a "
        "warm-up call; `first` = the VM's one-off schedule build (+ kernel load); `same bits` = every "
        "output byte for byte equal to the Python path's.",
        "",
        "| objective | back end | lines | VM slots | N | Python [s] | VM [s] | ratio | first [s] | same bits |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]
    if a.certify:
        text += ["", "Whole command, each in its own process (wall seconds, CPU seconds of the process "
                 "tree incl. the worker pool, peak RSS of the largest process).", "",
                 "| command | evaluation | exit | wall [s] | CPU [s] | peak RSS [GB] |", "|---|---|---|---|---|---|",
                 *certify_rows(a.config)]
    body = "\n".join(text)
    if not a.no_write:
        write_section("vm", body)
    print(body)


if __name__ == "__main__":
    main()
