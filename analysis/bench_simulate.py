"""Benchmark the batched closed-loop simulator against scipy solve_ivp and a Pinocchio aba loop.

Usage::

    python analysis/bench_simulate.py [--batch 1024] [--steps 2000] [--repeat 3]

Writes the ``bench_simulate`` section of ``reports/benchmarks.md`` (``analysis/_common.py:
write_section``) and prints it.  All in one run, paper arm (``Problem.paper()``), 2-link,
parameter sets drawn uniformly from the +-15 % box (seeded), ``dt = 1e-3`` s:

* ``rctc.sim.closed_loop`` C kernel, robust law (sign, sampled and held), batched over ``--batch`` sets:
  the lane-vectorised kernel (default) and the scalar one, 1 and 2 OpenMP threads, with and
  without the per-sample ``rho`` evaluation; the CTC law with the control re-evaluated per stage;
* the NumPy backend of the same algorithm (fused lambdified expressions, closed-form 2x2 solve);
* a plain RK4 on the generic ``Manipulator`` NumPy functions (``M, C, G, F`` + ``np.linalg.solve``);
* a Python loop over samples and steps calling Pinocchio ``rnea`` (controller) and ``aba`` (plant,
  friction added by hand), RK4 with the same held control;
* scipy ``solve_ivp`` (RK45, rtol 1e-8, atol 1e-10) per trajectory on the smooth CTC closed loop
  (no sign term), against our RK4 (stage mode) on the same trajectories: time per trajectory and
  the difference in the final error state.

Throughput = sample-steps per second = B x N / wall time.  The machine is shared with other jobs
while this runs, so the CPU time of the process and the load average are printed too; "per CPU-s"
is B x N / CPU time (what one dedicated core delivers).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "analysis"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from _common import write_section  # noqa: E402

from rctc.problem.core import Problem  # noqa: E402
from rctc.sim import kernel_info, simulate  # noqa: E402
from rctc.sim.controllers import ComputedTorque, RobustComputedTorque  # noqa: E402

KP, KV, K = 5.0, 3.0, 15.0


def _timed(fn, repeat):
    best = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        w, c = time.perf_counter() - w0, time.process_time() - c0
        if best is None or w < best[0]:
            best = (w, c, out)
    return best


def generic_rk4(problem, theta, n_steps, dt):
    """RK4 on Manipulator.M/C/G/F (the foundation's generic NumPy functions), held control."""
    arm, traj = problem.manipulator, problem.trajectory
    th0 = problem.box.nominal
    B = theta.shape[0]
    q = np.broadcast_to(traj.q_d(0.0), (B, 2)).copy()
    dq = np.broadcast_to(traj.dq_d(0.0), (B, 2)).copy()
    gam = KP / KV

    def acc(q, dq, tau):
        M = arm.M(q, theta)
        rhs = tau - np.einsum("bij,bj->bi", arm.C(q, dq, theta), dq) - arm.F(dq, theta) \
            - arm.G(q, theta)
        return np.linalg.solve(M, rhs[..., None])[..., 0]

    for k in range(n_steps):
        t = k * dt
        qd, dqd, ddqd = traj.q_d(t), traj.dq_d(t), traj.ddq_d(t)
        e, de = q - qd, dq - dqd
        S = gam * e + de
        tau = (np.einsum("bij,bj->bi", arm.M(q, th0), ddqd - KP * e - KV * de)
               + np.einsum("bij,bj->bi", arm.C(q, dq, th0), dq) + arm.F(dq, th0) + arm.G(q, th0)
               - K * np.sign(S))
        k1q, k1v = dq, acc(q, dq, tau)
        k2q, k2v = dq + 0.5 * dt * k1v, acc(q + 0.5 * dt * k1q, dq + 0.5 * dt * k1v, tau)
        k3q, k3v = dq + 0.5 * dt * k2v, acc(q + 0.5 * dt * k2q, dq + 0.5 * dt * k2v, tau)
        k4q, k4v = dq + dt * k3v, acc(q + dt * k3q, dq + dt * k3v, tau)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        dq = dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q - traj.q_d(n_steps * dt)


def pinocchio_rk4(problem, theta, n_steps, dt):
    """Python loop over samples and steps: Pinocchio rnea (controller) + aba (plant)."""
    import pinocchio as pin

    from derivations.pinocchio_reference import build_pinocchio_model

    traj = problem.trajectory
    th0 = problem.box.nominal
    m0, d0 = build_pinocchio_model(2, th0)
    gam = KP / KV
    tt = dt * np.arange(n_steps + 1)
    QD, DQD, DDQD = traj.q_d(tt), traj.dq_d(tt), traj.ddq_d(tt)  # precomputed (fair to the loop)
    out = []
    for th in theta:
        m, d = build_pinocchio_model(2, th)
        v, p = th[8:10], th[10:12]
        v0, p0 = th0[8:10], th0[10:12]
        q, dq = traj.q_d(0.0).copy(), traj.dq_d(0.0).copy()

        def acc(q, dq, tau):
            return pin.aba(m, d, q, dq, tau - v * dq - p * np.sign(dq))

        for k in range(n_steps):
            qd, dqd, ddqd = QD[k], DQD[k], DDQD[k]
            e, de = q - qd, dq - dqd
            tau = (pin.rnea(m0, d0, q, dq, ddqd - KP * e - KV * de) + v0 * dq + p0 * np.sign(dq)
                   - K * np.sign(gam * e + de))
            k1v = acc(q, dq, tau)
            k2v = acc(q + 0.5 * dt * dq, dq + 0.5 * dt * k1v, tau)
            k3v = acc(q + 0.5 * dt * (dq + 0.5 * dt * k1v), dq + 0.5 * dt * k2v, tau)
            k4v = acc(q + dt * (dq + 0.5 * dt * k2v), dq + dt * k3v, tau)
            q = q + dt / 6 * (dq + 2 * (dq + 0.5 * dt * k1v) + 2 * (dq + 0.5 * dt * k2v)
                              + (dq + dt * k3v))
            dq = dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out.append(q - QD[n_steps])
    return np.array(out)


def smooth_problem():
    """The paper arm without Coulomb friction (smooth closed loop for CTC)."""
    from rctc.model.planar import planar_arm
    from rctc.problem.core import Gains, ParameterBox, Trajectory

    arm = planar_arm((10.0, 2.0), (1.1, 0.8), (1.1, 0.8), (0.0, 0.0), (10.0, 10.0), (0.0, 0.0))
    box = ParameterBox.relative(arm, 0.15, params=["m1", "m2", "l1", "l2", "v1", "v2"])
    return Problem(arm, box, Trajectory.paper(), Gains(KP, KV, K), np.ones(2), np.zeros(2),
                   np.zeros(2))


def solve_ivp_ctc(problem, theta, t_final):
    """scipy RK45 per trajectory on the smooth CTC closed loop; returns final e, de.
    The desired trajectory sin(2 pi t) is evaluated inline (cheaper than Trajectory calls)."""
    from scipy.integrate import solve_ivp

    arm, traj = problem.manipulator, problem.trajectory
    th0 = problem.box.nominal
    w = 2 * np.pi
    res = []
    nfev = 0
    for th in theta:
        def rhs(t, x):
            q, dq = x[:2], x[2:]
            s, c = np.sin(w * t), np.cos(w * t)
            qd, dqd, ddqd = np.array([s, s]), np.array([w * c, w * c]), np.array([-w * w * s] * 2)
            e, de = q - qd, dq - dqd
            tau = (arm.M(q, th0) @ (ddqd - KP * e - KV * de) + arm.C(q, dq, th0) @ dq
                   + arm.F(dq, th0) + arm.G(q, th0))
            return np.concatenate([dq, arm.forward_dynamics(q, dq, tau, th)])

        x0 = np.concatenate([traj.q_d(0.0), traj.dq_d(0.0) + np.array([-1.0, 1.0])])
        sol = solve_ivp(rhs, (0.0, t_final), x0, method="RK45", rtol=1e-8, atol=1e-10)
        nfev += sol.nfev
        xf = sol.y[:, -1]
        res.append(np.concatenate([xf[:2] - traj.q_d(t_final), xf[2:] - traj.dq_d(t_final)]))
    return np.array(res), nfev


def convergence_orders(problem):
    """Observed orders: RK4 vs the CTC closed form (perfect model), per-stage and sampled-and-held
    control; the latter converges to the continuous law at order 1 (the sampling itself)."""
    e0, de0 = np.array([0.3, -0.2]), np.array([-1.0, 0.5])
    a, w = KV / 2.0, np.sqrt(KP - KV ** 2 / 4.0)
    T = 2.0
    ref = np.exp(-a * T) * (e0 * np.cos(w * T) + (de0 + a * e0) / w * np.sin(w * T))
    out = {}
    for mode in ("stage", "zoh"):
        errs = []
        dts = (0.04, 0.02, 0.01, 0.005)
        for dt in dts:
            r = simulate(problem, ComputedTorque(KP, KV), None, t_final=T, dt=dt, e0=e0, de0=de0,
                         control_update=mode, record=False)
            errs.append(float(np.max(np.abs(r.e_final[0] - ref))))
        out[mode] = (dts, errs, np.log2(np.array(errs[:-1]) / np.array(errs[1:])).tolist())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    P = Problem.paper()
    rng = np.random.default_rng(20261212)
    theta = P.box.full(P.box.sample(rng, args.batch))
    dt = 1e-3
    T = args.steps * dt
    info = kernel_info(P)
    rows = []
    load0 = os.getloadavg()

    def add(name, B, N, wall, cpu, note=""):
        rows.append((name, B, N, wall, cpu, B * N / wall, B * N / max(cpu, 1e-12), note))

    robust = RobustComputedTorque(KP, KV, K)
    have_c = info["backend"] == "c"
    if not have_c:
        print(f"C kernel unavailable ({info.get('reason', '?')}): only the NumPy rows are "
              "measured", file=sys.stderr)
    Ps = smooth_problem()
    theta_s = Ps.box.full(Ps.box.sample(rng, args.batch))
    c_rate = {}
    if have_c:
        simulate(P, robust, theta[:4], t_final=0.01, dt=dt, record=False, backend="c")  # warm up
        for kern, thr, tr in (("lanes", 1, True), ("lanes", 2, True), ("lanes", 2, False),
                              ("scalar", 1, True), ("scalar", 2, True)):
            w, c, r = _timed(lambda: simulate(P, robust, theta, t_final=T, dt=dt, record=False,
                                              threads=thr, track_rho=tr, kernel=kern,
                                              backend="c"), args.repeat)
            add(f"rctc C kernel ({kern}), robust sign law, ZOH, {thr} thread(s)"
                + ("" if tr else ", rho off"), args.batch, args.steps, w, c)
            c_rate[(kern, thr, tr)] = (rows[-1][5], rows[-1][6])
        w, c, r_ctc = _timed(lambda: simulate(Ps, ComputedTorque(KP, KV), theta_s, t_final=T,
                                              dt=dt, record=False, control_update="stage",
                                              de0=[-1.0, 1.0], backend="c"), args.repeat)
        add("rctc C kernel, CTC, control per RK4 stage, 2 threads (no Coulomb)", args.batch,
            args.steps, w, c)
    else:
        w, c, r_ctc = _timed(lambda: simulate(Ps, ComputedTorque(KP, KV), theta_s, t_final=T,
                                              dt=dt, record=False, control_update="stage",
                                              de0=[-1.0, 1.0], backend="numpy"), 1)
        add("rctc NumPy backend, CTC, control per RK4 stage (no Coulomb)", args.batch,
            args.steps, w, c)
    c_ctc_per_traj = w / args.batch
    n_np = max(args.steps // 10, 50)
    w, c, r_np = _timed(lambda: simulate(P, robust, theta, t_final=n_np * dt, dt=dt,
                                         record=False, backend="numpy"), 1)
    add("rctc NumPy backend (fused expressions)", args.batch, n_np, w, c)
    np_rate = (rows[-1][5], rows[-1][6])
    np_vs_c = None
    if have_c:
        r_c = simulate(P, robust, theta, t_final=n_np * dt, dt=dt, record=False, backend="c",
                       kernel="scalar")
        np_vs_c = float(np.max(np.abs(np.concatenate([r_np.e_final - r_c.e_final,
                                                       r_np.de_final - r_c.de_final]))))
    n_gen = max(args.steps // 20, 20)
    w, c, _ = _timed(lambda: generic_rk4(P, theta, n_gen, dt), 1)
    add("RK4 on generic Manipulator NumPy functions", args.batch, n_gen, w, c)
    b_pin, n_pin = 4, max(args.steps // 10, 50)
    try:
        w, c, e_pin = _timed(lambda: pinocchio_rk4(P, theta[:b_pin], n_pin, dt), 1)
        add("Python loop, Pinocchio rnea + aba per sample", b_pin, n_pin, w, c)
        r_same = simulate(P, robust, theta[:b_pin], t_final=n_pin * dt, dt=dt, record=False)
        pin_diff = float(np.max(np.abs(e_pin - r_same.e_final)))
    except ImportError:
        pin_diff = float("nan")
    n_ivp = 4
    w_ivp, c_ivp, (ivp_x, nfev) = _timed(lambda: solve_ivp_ctc(Ps, theta_s[:n_ivp], T), 1)
    add("scipy solve_ivp RK45 (rtol 1e-8), CTC (no Coulomb), per trajectory", n_ivp, args.steps,
        w_ivp, c_ivp,
        f"{nfev / n_ivp:.0f} RHS evaluations per trajectory; steps column = our RK4 steps")
    ours_x = np.concatenate([r_ctc.e_final[:n_ivp], r_ctc.de_final[:n_ivp]], axis=1)
    ivp_diff = float(np.max(np.abs(ours_x - ivp_x)))
    ivp_per_traj = w_ivp / n_ivp
    conv = convergence_orders(P)
    load1 = os.getloadavg()

    lanes = [r for r in rows if r[0].startswith("rctc C kernel (lanes)")]
    best_c = max((r[5] for r in lanes), default=float("nan"))
    best_c_cpu = max((r[6] for r in lanes), default=float("nan"))
    lines = [
        "## Closed-loop simulation throughput (analysis/bench_simulate.py)",
        "",
        f"Command: `python analysis/bench_simulate.py --batch {args.batch} --steps {args.steps} "
        f"--repeat {args.repeat}`  ",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, NumPy {np.__version__}; load average during the run "
        f"{load0[0]:.2f} -> {load1[0]:.2f} (shared machine: other jobs were running).  ",
        (f"Backend: C kernel generated from the symbolic model (compile or verified cache "
         f"load {info.get('compile_seconds', float('nan')):.2f} s once per structure; cache "
         f"{'private temporary directory' if info.get('cache_private') else 'per-user 0700 directory'}"
         f", SHA-256 re-checked before loading).  " if have_c else
         f"Backend: **NumPy only** -- C kernel unavailable: {info.get('reason', '?')}.  "),
        f"Paper arm, {args.batch} parameter sets uniform in the ±15 % box, dt = {dt:g} s, "
        f"T = {T:g} s.",
        "",
        "| method | B | steps | wall [s] | CPU [s] | sample-steps/s (wall) | per CPU-s | note |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for name, B, N, w, c, thr_w, thr_c, note in rows:
        lines.append(f"| {name} | {B} | {N} | {w:.3f} | {c:.3f} | {thr_w:.3g} | {thr_c:.3g} | "
                     f"{note} |")
    lines += [""]
    if have_c:
        cl1 = c_rate[("lanes", 1, True)]
        cs1 = c_rate[("scalar", 1, True)]
        lines.append(
            f"* C kernel vs NumPy backend, same run, robust law, one thread, per CPU-second: "
            f"lanes **{cl1[1] / np_rate[1]:.0f}x**, scalar {cs1[1] / np_rate[1]:.0f}x "
            f"(wall, 2-thread lanes vs NumPy: {c_rate[('lanes', 2, True)][0] / np_rate[0]:.0f}x); "
            f"max difference of the final (e, de) between NumPy and the scalar C kernel on the "
            f"NumPy rows' {args.batch} x {n_np} run: {np_vs_c:.1e}.  (The fallback warning "
            f"`KernelUnavailableWarning` quotes 40-80x; issue 10 measured verify of light-payload "
            f"at 333 s vs 4 s.)")
    lines += [
        f"* Best C-kernel (lanes) throughput: **{best_c:.3g} sample-steps/s** wall, "
        f"**{best_c_cpu:.3g} per CPU-second** (one core); target 1e7 on 2 cores.  The wall figure "
        f"is what this shared machine gave during the run (load average above); with both cores "
        f"free the 2-thread wall rate approaches 2x the per-CPU-second rate.",
        f"* Per trajectory (smooth CTC, paper arm without Coulomb friction, T = {T:g} s): "
        f"solve_ivp {ivp_per_traj * 1e3:.1f} ms, rctc batched {c_ctc_per_traj * 1e6:.1f} µs -> "
        f"**{ivp_per_traj / c_ctc_per_traj:.0f}x** "
        f"(target >= 100x); max difference of the final (e, de) between the two: {ivp_diff:.2e}.",
        f"* Pinocchio loop vs rctc (same 4 parameter sets, {n_pin} steps, robust law): max "
        f"difference of the final e: {pin_diff:.2e} rad.",
    ]
    lines += ["", "Integrator order (CTC on the nominal plant from e(0) = (0.3, -0.2), de(0) = (-1, 0.5); "
              "error of e(2 s) against the closed form of dde + kv de + kp e = 0):", "",
              "| control update | dt = 0.04 | 0.02 | 0.01 | 0.005 | observed orders |",
              "|---|---:|---:|---:|---:|---|"]
    for mode, (dts, errs, orders) in conv.items():
        lines.append(f"| {mode} | " + " | ".join(f"{x:.2e}" for x in errs) + " | "
                     + ", ".join(f"{o:.2f}" for o in orders) + " |")
    lines += ["", "(`stage`: the law re-evaluated at every RK4 stage, classical order 4; `zoh`: "
              "sampled and held, the simulation is exact RK4 of the sampled-data loop, which "
              "differs from the continuous law by O(dt).)"]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section("bench_simulate", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
