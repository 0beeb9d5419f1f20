"""The numba kernels generated from the model's straight-line program (issue 15).

References: the SymPy/NumPy model of the planar arm (``Manipulator.M``, ``.C``, ``.G``, ``.F``,
``.forward_dynamics``: lambdified exact expressions), the FLOAT back end of the program itself,
Pinocchio's ``aba`` (URDF arms, same URDF bytes), the NumPy backend of the simulator (same
algorithm, independent code), and identities (a held control is piecewise constant, a clipped
torque never exceeds its limit, 1 and 2 threads give the same bits).
"""
from __future__ import annotations

import math
import os
import stat
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from rctc.errors import InputError
from rctc.model.planar import paper_arm, planar_arm
from rctc.model.program import FLOAT, Program, compile_program
from rctc.problem.core import Problem
from rctc.sim import simulate
from rctc.sim.controllers import ComputedTorque, RobustComputedTorque
from rctc.sim.fast import fast_dynamics, module_source, set_threads
from rctc.sim.numba_codegen import UnsupportedProgram, program_function

KP, KV = 5.0, 3.0


def _exec_plain(src: str, name: str):
    """The generated function run as plain Python (it uses only ``math`` and indexing)."""
    ns = {"math": math}
    exec(compile(src, "<generated>", "exec"), ns)   # our translator's output, in a test
    return ns[name]


def test_codegen_constants_powers_and_trig_match_float_backend():
    """RAT -> correctly rounded float, integer powers -> products, cos/sin of joint-angle sums by
    the addition theorem: the same values as the FLOAT back end to round-off."""
    q1, q2, a = sp.symbols("q1 q2 a", real=True)
    outs = [sp.Rational(1, 3) * a, a ** 7, sp.cos(q1 + q2), sp.sin(q1 - q2), sp.sin(2 * q1),
            sp.exp(a) * sp.sqrt(a ** 2 + 1), sp.pi * a, sp.Float(0.1) * q2, sp.Integer(0), a / (1 + a)]
    prog = compile_program((q1, q2, a), outs)
    src = program_function(prog, "f", ("q", "th"), (2, 1))
    assert "RAT(" not in src and "POW(" not in src and "PI" not in src
    assert repr(float(Fraction(1, 3))) in src
    f = _exec_plain(src, "f")
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-3, 3, 2)
        th = rng.uniform(-2, 2, 1)
        out = np.zeros(len(outs))
        f(np.sin(q), np.cos(q), q, th, out)
        ref = np.array(prog.run(FLOAT, [q[0], q[1], th[0]]), dtype=float)
        np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-15)
    assert out[8] == 0.0 and prog.zero[8]


@pytest.mark.parametrize("body", [
    "    c0 = __import__('os')\n    return [c0]\n",
    "    return [x0.real]\n",
    "    return [x0[0]]\n",
    "    return ['a']\n",
    "    c0 = (lambda: 1)()\n    return [c0]\n",
    "    return [POW(x0, -1)]\n",
    "    return [RAT(1, 0)]\n",
    "    return [open(x0)]\n",
    "    import os\n    return [x0]\n",
])
def test_codegen_refuses_what_generators_never_emit(body):
    """Program text is data: anything but the printers' arithmetic is refused, never executed."""
    prog = Program.from_source("def _f(x0):\n" + body, 1, [False], 0)
    with pytest.raises(UnsupportedProgram):
        program_function(prog, "f", ("q",), (1,))


def _planar_refs(arm, q, dq, v, th):
    M = arm.M(q, th)
    return M, np.einsum("...ij,...j->...i", arm.C(q, dq, th), v), arm.G(q, th), arm.F(dq, th)


@pytest.mark.parametrize("which", ["paper", "three"])
def test_planar_kernels_agree_with_sympy_numpy_model(which):
    """M, C v, G, F, inverse and forward dynamics and rho within 1e-12 relative of the
    lambdified exact SymPy model on random states and random parameters of the box."""
    arm = paper_arm() if which == "paper" else planar_arm(
        (3.0, 2.0, 1.0), (1.0, 0.8, 0.6), coms=(0.45, 0.35, 0.3), inertias=(0.25, 0.11, 0.03),
        viscous=(1.0, 2.0, 0.5), coulomb=(0.5, 0.3, 0.2))
    fd = fast_dynamics(arm.model)
    n, p = arm.n, len(arm.theta)
    rng = np.random.default_rng(7)
    B = 64
    q, dq, v, ddq = (rng.uniform(-3, 3, (B, n)) for _ in range(4))
    th = np.asarray(arm.theta) * rng.uniform(0.8, 1.2, (B, p))
    got = fd.terms(q, dq, v, th)
    for g, r in zip(got, _planar_refs(arm, q, dq, v, th), strict=True):
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-12 * np.max(np.abs(r)))
    tau = arm.inverse_dynamics(q, dq, ddq, th)
    np.testing.assert_allclose(fd.inverse_dynamics(q, dq, ddq, th), tau, rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(tau)))
    np.testing.assert_allclose(fd.forward_dynamics(q, dq, tau, th), ddq, rtol=1e-11, atol=1e-11)
    ref_fd = arm.forward_dynamics(q, dq, tau, th)
    np.testing.assert_allclose(fd.forward_dynamics(q, dq, tau, th), ref_fd, rtol=1e-12, atol=1e-12)
    # rho = M ddq_r + C dq_r + F + G - (M0 ddq_d + C0 dq + F0 + G0)
    th0 = np.asarray(arm.theta)
    dqr, ddqr, ddqd = (rng.uniform(-2, 2, (B, n)) for _ in range(3))
    M, Cr, G, F = _planar_refs(arm, q, dq, dqr, th)
    M0, C0, G0, F0 = _planar_refs(arm, q, dq, dq, np.broadcast_to(th0, th.shape))
    rho_ref = (np.einsum("bij,bj->bi", M, ddqr) + Cr + F + G
               - (np.einsum("bij,bj->bi", M0, ddqd) + C0 + F0 + G0))
    np.testing.assert_allclose(fd.rho(q, dq, dqr, ddqr, ddqd, th, th0), rho_ref, rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(rho_ref)))
    # broadcasting: one theta for all states, leading shape kept
    np.testing.assert_allclose(fd.M(q.reshape(8, 8, n), th0), arm.M(q, th0).reshape(8, 8, n, n),
                               rtol=1e-12, atol=1e-12)


def test_one_and_two_threads_bit_identical():
    """Each batch row runs the same instructions whatever the thread count: identical bits."""
    P = Problem.paper()
    th = P.box.full(P.box.vertices()[::4])
    kw = dict(t_final=0.3, dt=1e-3, de0=[-1.0, 0.5], record_every=7, backend="numba")
    a = simulate(P, RobustComputedTorque(KP, KV, 50.0), th, threads=1, **kw)
    b = simulate(P, RobustComputedTorque(KP, KV, 50.0), th, threads=2, **kw)
    for name in ("e", "de", "tau", "rho", "iae", "max_abs_S", "sign_switches", "e_final"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    fd = fast_dynamics(P.manipulator.model)
    rng = np.random.default_rng(1)
    q, dq, tau = (rng.uniform(-2, 2, (1000, 2)) for _ in range(3))
    th = P.box.full(P.box.sample(rng, 1000))
    for kernel in ("lanes", "scalar"):
        for theta in (P.box.nominal, th):
            set_threads(1)
            x1 = fd.forward_dynamics(q, dq, tau, theta, kernel=kernel)
            set_threads(2)
            x2 = fd.forward_dynamics(q, dq, tau, theta, kernel=kernel)
            set_threads(None)
            assert np.array_equal(x1, x2), kernel


def test_sample_period_holds_the_whole_control_and_matches_numpy():
    """With h = 10 dt the applied torque is constant on [t_k, t_k + h) and recomputed at t_k;
    the numba and NumPy backends agree (same algorithm, independent code)."""
    P = Problem.paper()
    th = P.box.full(P.box.vertices()[[0, 9]])
    ctrl = RobustComputedTorque(KP, KV, 60.0, boundary_layer=0.05)
    kw = dict(t_final=0.2, dt=1e-4, sample_period=1e-3, de0=[-1.0, 0.5])
    a = simulate(P, ctrl, th, backend="numba", **kw)
    b = simulate(P, ctrl, th, backend="numpy", **kw)
    tau = a.tau[:-1].reshape(-1, 10, 2, 2)              # (samples, steps per sample, B, n)
    assert np.array_equal(tau, np.broadcast_to(tau[:, :1], tau.shape))
    assert np.all(np.abs(np.diff(tau[:, 0], axis=0)) > 0)
    np.testing.assert_allclose(a.e, b.e, atol=1e-10)
    # tau: the layer's gain k/phi = 1200 N m s amplifies the round-off of S (~1e-11 rad/s)
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-6)
    assert a.controller["sample_period"] == pytest.approx(1e-3)
    # h = dt is today's zero-order hold
    c = simulate(P, ctrl, th, backend="numba", t_final=0.2, dt=1e-3, de0=[-1.0, 0.5])
    d = simulate(P, ctrl, th, backend="numba", t_final=0.2, dt=1e-3, de0=[-1.0, 0.5],
                 sample_period=1e-3)
    assert np.array_equal(c.e, d.e)


def test_torque_limit_clips_applied_torque():
    """|tau_i| <= tau_max,i at every step, the limit is reached, numba == NumPy."""
    P = Problem.paper()
    th = P.box.full(P.box.vertices()[[3]])
    lim = np.array([150.0, 40.0])
    kw = dict(t_final=0.3, dt=1e-3, de0=[-2.0, 1.0], torque_limit=lim, control_update="stage")
    a = simulate(P, RobustComputedTorque(KP, KV, 50.0), th, backend="numba", **kw)
    b = simulate(P, RobustComputedTorque(KP, KV, 50.0), th, backend="numpy", **kw)
    assert np.all(np.abs(a.tau) <= lim) and np.all(a.peak_tau <= lim)
    assert np.any(np.abs(a.tau[:, 0, 0]) == lim[0])
    np.testing.assert_allclose(a.e, b.e, atol=1e-9)
    free = simulate(P, RobustComputedTorque(KP, KV, 50.0), th, backend="numba", t_final=0.3,
                    dt=1e-3, de0=[-2.0, 1.0], control_update="stage")
    assert np.max(free.peak_tau[0, 0]) > lim[0]


def test_bad_sample_period_and_torque_limit():
    P = Problem.paper()
    with pytest.raises(InputError, match="sample_period"):
        simulate(P, None, None, t_final=0.01, dt=1e-3, sample_period=1.5e-3)
    with pytest.raises(InputError, match="sample_period"):
        simulate(P, None, None, t_final=0.01, dt=1e-3, sample_period=-1e-3)
    with pytest.raises(InputError, match="sample_period"):
        simulate(P, None, None, t_final=0.01, dt=1e-3, sample_period=2e-3, control_update="stage")
    with pytest.raises(InputError, match="torque_limit"):
        simulate(P, None, None, t_final=0.01, dt=1e-3, torque_limit=[10.0, -1.0])
    with pytest.raises(InputError, match="backend"):
        simulate(P, None, None, t_final=0.01, dt=1e-3, torque_limit=10.0, backend="c")


def test_generated_module_cached_by_hash_and_checked(tmp_path, monkeypatch):
    """The module file is named by the SHA-256 of its text, is 0600 in a 0700 directory, and a
    tampered file is refused (rewritten, with a KernelCacheWarning) -- never executed."""
    import rctc.sim.fast as fast
    import rctc.sim.kernels as kernels
    from rctc.sim.kernels import KernelCacheWarning

    monkeypatch.setenv("RCTC_KERNEL_CACHE", str(tmp_path / "cache"))
    import rctc.jitcache as jitcache
    state: dict = {}
    monkeypatch.setattr(kernels, "_CACHE_STATE", state)
    monkeypatch.setattr(jitcache, "_CACHE_STATE", state)
    src = module_source(paper_arm().model.dynamics, paper_arm().model.dynamics, 2, 13)
    first = fast._load(src)
    path = first["path"]
    assert first["written"] and os.path.basename(path).startswith("rctc_numba_" + first["sha256"][:40])
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(tmp_path / "cache").st_mode) == 0o700
    assert not fast._load(src)["written"]                # second load: verified, not rewritten
    with open(path, "a") as fh:
        fh.write("\nraise SystemExit('tampered code ran')\n")
    with pytest.warns(KernelCacheWarning, match="rejected"):
        again = fast._load(src)
    with open(path) as fh:
        assert again["written"] and fh.read() == src


# ---------------------------------------------------------------------------------------------
# URDF arms (programs only, no SymPy expressions)
# ---------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_urdf_forward_dynamics_against_pinocchio_aba(robot):
    """Batched forward dynamics of a URDF arm vs Pinocchio aba (same URDF bytes): 1e-9; vs the
    FLOAT back end of the program: 1e-12 relative."""
    pin = pytest.importorskip("pinocchio")
    from rctc.model.urdf import load_urdf, urdf_arm
    chain = load_urdf(robot=robot)
    arm = urdf_arm(chain)
    fd = fast_dynamics(arm.model)
    rng = np.random.default_rng(11)
    n, B = arm.n, 40
    q = rng.uniform(np.maximum(chain.lower, -3), np.minimum(chain.upper, 3), (B, n))
    dq, tau = rng.uniform(-1, 1, (B, n)), rng.uniform(-5, 5, (B, n))
    got = fd.forward_dynamics(q, dq, tau, arm.theta)
    model = chain.pinocchio_model()
    data = model.createData()
    ref = np.array([pin.aba(model, data, chain.pinocchio_q(q[b]), dq[b], tau[b]) for b in range(B)])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got, arm.forward_dynamics(q, dq, tau), rtol=1e-12, atol=1e-12)
    M = fd.M(q, arm.theta)
    np.testing.assert_allclose(M, arm.M(q), rtol=1e-12, atol=1e-12 * np.max(np.abs(M)))


def _rk4_reference(arm, P, th, th0, x0, dt, steps):
    """Plain-Python RK4 of the CTC closed loop with per-stage control on the arm's own (FLOAT
    program) methods: the reference for the compiled closed loop of a URDF arm."""
    n = arm.n
    traj = P.trajectory

    def f(t, x):
        e, de = x[:n], x[n:]
        qd, dqd, ddqd = traj.q_d(np.array([t]))[0], traj.dq_d(np.array([t]))[0], traj.ddq_d(np.array([t]))[0]
        q, dq = qd + e, dqd + de
        tau = arm.M(q, th0) @ (ddqd - KP * e - KV * de) + arm.inverse_dynamics(q, dq, np.zeros(n), th0)
        return np.concatenate([de, arm.forward_dynamics(q, dq, tau, th) - ddqd])

    x = np.array(x0, dtype=float)
    for k in range(steps):
        t = k * dt
        k1 = f(t, x)
        k2 = f(t + dt / 2, x + dt / 2 * k1)
        k3 = f(t + dt / 2, x + dt / 2 * k2)
        k4 = f(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.slow
@pytest.mark.parametrize("config", ["ur5", "panda-payload"])
def test_urdf_closed_loop_matches_python_rk4(config):
    """The compiled closed loop of a URDF arm (CTC, per-stage update, mismatched plant) equals a
    plain-Python RK4 on the arm's FLOAT program to 1e-10 after 30 steps; a perfect model tracks
    at round-off."""
    from rctc.problem.config import load_config
    P = load_config(config).problem
    arm = P.manipulator
    th0 = np.asarray(P.box.nominal)
    th = P.box.full(P.box.hi)
    n = arm.n
    e0, de0 = np.full(n, 0.01), np.full(n, -0.02)
    r = simulate(P, ComputedTorque(KP, KV), th, t_final=0.03, dt=1e-3, e0=e0, de0=de0,
                 control_update="stage", record=False)
    assert r.backend == "numba"
    ref = _rk4_reference(arm, P, th, th0, np.concatenate([e0, de0]), 1e-3, 30)
    np.testing.assert_allclose(np.concatenate([r.e_final[0], r.de_final[0]]), ref, rtol=1e-9, atol=1e-10)
    perfect = simulate(P, ComputedTorque(KP, KV), None, t_final=0.2, dt=1e-3, control_update="stage")
    assert np.max(perfect.max_abs_e) < 1e-11


# ---------------------------------------------------------------------------------------------
# SIMD lanes (structure of arrays, LANES states per vector instruction) and the libm-free sin/cos
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["paper", "three"])
def test_lanes_forward_dynamics_bit_identical_to_scalar(which):
    """The lanes kernel runs the scalar kernel's operations in the same order (no fast-math, no
    FMA contraction): identical bits, for shared and per-state parameters and batch sizes that
    are not multiples of the lane count; and within 1e-12 of the lambdified SymPy model."""
    arm = paper_arm() if which == "paper" else planar_arm(
        (3.0, 2.0, 1.0), (1.0, 0.8, 0.6), coms=(0.45, 0.35, 0.3), inertias=(0.25, 0.11, 0.03),
        viscous=(1.0, 2.0, 0.5), coulomb=(0.5, 0.3, 0.2))
    fd = fast_dynamics(arm.model)
    assert fd.forward_kind == "dynamics"
    n, p = arm.n, len(arm.theta)
    rng = np.random.default_rng(5)
    for B in (1, 7, 8, 9, 133):
        q, dq, tau = rng.uniform(-3, 3, (B, n)), rng.uniform(-3, 3, (B, n)), rng.uniform(-30, 30, (B, n))
        dq[0, 0] = 0.0                                   # sign(0) = 0 in F
        for th in (np.asarray(arm.theta), np.asarray(arm.theta) * rng.uniform(0.8, 1.2, (B, p))):
            a = fd.forward_dynamics(q, dq, tau, th, kernel="lanes")
            b = fd.forward_dynamics(q, dq, tau, th, kernel="scalar")
            assert np.array_equal(a, b), (B, th.ndim)
            ref = arm.forward_dynamics(q, dq, tau, th)
            np.testing.assert_allclose(a, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    with pytest.raises(InputError, match="kernel"):
        fd.forward_dynamics(q, dq, tau, arm.theta, kernel="simd")


def test_libm_free_sincos_within_two_ulp_of_libm():
    """sin, cos by Cody-Waite reduction + fdlibm/musl kernel polynomials (vectorisable): within
    2 ulp of libm (``math.sin``, ``math.cos``) on random and adversarial arguments (multiples of
    pi/4, where the reduced argument cancels: absolute error < 1e-27 there); libm beyond
    TRIG_MAX; NaN for non-finite arguments."""
    fd = fast_dynamics(paper_arm().model)
    trig = fd.kernel("trig")
    rng = np.random.default_rng(2)
    xs = np.concatenate([rng.uniform(-4, 4, 20000), rng.uniform(-1e5, 1e5, 20000),
                         np.arange(-400, 400) * (np.pi / 4), [0.0, -0.0, 1e-300, 5e-324, 1e5],
                         [1e5 + 0.5, -3e7, 1e300]])
    S, C = np.empty_like(xs), np.empty_like(xs)
    sn, cn = np.empty(2), np.empty(2)
    for k in range(0, xs.size, 2):
        trig(xs[k:k + 2].copy(), sn, cn)
        S[k:k + 2], C[k:k + 2] = sn, cn
    for got, fn in ((S, math.sin), (C, math.cos)):
        ref = np.array([fn(x) for x in xs])
        err = np.abs(got - ref)
        assert np.all(err <= np.maximum(2 * np.spacing(np.abs(ref)), 1e-27))
        assert np.array_equal(got[-3:], ref[-3:])      # beyond TRIG_MAX: libm itself
    q = np.array([np.inf, np.nan])
    trig(q, sn, cn)
    assert np.all(np.isnan(sn)) and np.all(np.isnan(cn))


def test_lanes_codegen_is_one_vectorisable_loop():
    """The lanes function is a single loop over the lanes whose loads and stores all index the
    one work array at constant + j (what lets LLVM prove the iterations independent)."""
    import re

    from rctc.sim.numba_codegen import lanes_function
    q1, a = sp.symbols("q1 a", real=True)
    prog = compile_program((q1, a), [sp.cos(q1) * a, a * a + 1])
    src = lanes_function(prog, "g", ("q", "th"), (1, 1), 8, {"sn": 0, "cn": 1, "q": 2, "th": 3, "out": 4})
    assert src.count("for j in range(8):") == 1
    assert set(re.findall(r"w\[(\d+) \+ j\]", src)) == {"0", "8", "24", "32", "40"}
    f = _exec_plain(src, "g")
    w = np.zeros(6 * 8)
    w[8:16] = np.cos(np.arange(8.0))            # cos q1 slot
    w[24:32] = np.arange(8.0) + 1               # theta slot
    f(w)
    np.testing.assert_array_equal(w[32:40], np.cos(np.arange(8.0)) * (np.arange(8.0) + 1))
    np.testing.assert_array_equal(w[40:48], (np.arange(8.0) + 1) ** 2 + 1)


def test_spatial_aba_matches_pinocchio():
    """rctc.model.spatial.aba (articulated-body algorithm on float scalars) vs Pinocchio aba on
    the same URDF bytes: 1e-12 relative (max(1, |ddq|)); the program recorded from it (FLOAT back
    end) too, and the CRBA + RNEA forward program solved by NumPy."""
    pin = pytest.importorskip("pinocchio")
    from rctc.model import spatial
    from rctc.model.urdf import _bodies, load_urdf, urdf_arm
    for robot in ("ur5", "panda"):
        chain = load_urdf(robot=robot)
        arm = urdf_arm(chain)
        T = dict(zip(arm.parameter_names, (float(x) for x in arm.theta), strict=True))
        bodies = _bodies(chain, T, False)
        model = chain.pinocchio_model()
        data = model.createData()
        rng = np.random.default_rng(4)
        n = chain.n
        pa, pc = arm.model.programs.forward_aba, arm.model.programs.forward_crba
        nl = n * (n + 1) // 2
        for _ in range(10):
            q, dq, tau = rng.uniform(-2, 2, n), rng.uniform(-1, 1, n), rng.uniform(-5, 5, n)
            ref = pin.aba(model, data, chain.pinocchio_q(q), dq, tau)
            kin = spatial.kinematics(chain.joints, list(q), math.sin, math.cos)
            got = np.array(spatial.aba(kin, bodies, list(dq), list(tau), (0, 0, -T["g"])), dtype=float)
            scale = np.maximum(1.0, np.abs(ref))
            assert np.max(np.abs(got - ref) / scale) < 1e-12, robot
            x = [*q, *dq, *tau, *np.sign(dq), *arm.theta]
            prog = np.array(pa.run(FLOAT, x), dtype=float)
            assert np.max(np.abs(prog - ref) / scale) < 1e-12, robot
            out = np.array(pc.run(FLOAT, x), dtype=float)
            M = np.zeros((n, n))
            M[np.tril_indices(n)] = out[:nl]
            M = M + np.tril(M, -1).T
            assert np.max(np.abs(np.linalg.solve(M, out[nl:]) - ref) / scale) < 1e-12, robot


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_urdf_lanes_forward_dynamics_smallest_program_vs_pinocchio(robot):
    """Spatial arms: the lanes kernel evaluates the forward program with the fewest operations
    (CRBA + RNEA for UR5 and Panda: fewer than the dynamics program and than ABA, op counts
    from the recorded programs); 1e-12 relative of Pinocchio aba, 1 and 2 threads identical."""
    pin = pytest.importorskip("pinocchio")
    from rctc.model.urdf import load_urdf, urdf_arm
    from rctc.sim.fast import forward_program
    chain = load_urdf(robot=robot)
    arm = urdf_arm(chain)
    pr = arm.model.programs
    kind, prog = forward_program(arm.model)
    assert kind == "crba" and prog.n_ops < min(pr.forward_aba.n_ops, arm.model.dynamics.n_ops)
    fd = fast_dynamics(arm.model)
    assert fd.forward_kind == "crba"
    rng = np.random.default_rng(12)
    n, B = arm.n, 77
    q = rng.uniform(np.maximum(chain.lower, -3), np.minimum(chain.upper, 3), (B, n))
    dq, tau = rng.uniform(-1, 1, (B, n)), rng.uniform(-5, 5, (B, n))
    set_threads(1)
    got = fd.forward_dynamics(q, dq, tau, arm.theta)
    set_threads(2)
    assert np.array_equal(got, fd.forward_dynamics(q, dq, tau, arm.theta))
    set_threads(None)
    model = chain.pinocchio_model()
    data = model.createData()
    ref = np.array([pin.aba(model, data, chain.pinocchio_q(q[b]), dq[b], tau[b]) for b in range(B)])
    assert np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref))) < 1e-12
    scal = fd.forward_dynamics(q, dq, tau, arm.theta, kernel="scalar")     # dynamics program
    assert np.max(np.abs(got - scal) / np.maximum(1.0, np.abs(scal))) < 1e-12


@pytest.mark.slow
def test_urdf_lanes_with_payload_friction_and_per_state_parameters():
    """Panda + payload (config panda-payload: friction, payload mass and COM in theta), one
    parameter vector per state from the box: the lanes kernel (CRBA + RNEA program) agrees with
    the model's FLOAT program solved by NumPy and with the scalar kernel (dynamics program)
    within 1e-12 relative (to max(1, |ddq|))."""
    from rctc.problem.config import load_config
    P = load_config("panda-payload").problem
    arm = P.manipulator
    fd = fast_dynamics(arm.model)
    assert fd.forward_kind == "crba"
    rng = np.random.default_rng(0)
    n, B = arm.n, 50
    q, dq, tau = rng.uniform(-1, 1, (B, n)), rng.uniform(-1, 1, (B, n)), rng.uniform(-5, 5, (B, n))
    th = P.box.full(P.box.sample(rng, B))
    got = fd.forward_dynamics(q, dq, tau, th)
    for ref in (arm.forward_dynamics(q, dq, tau, th), fd.forward_dynamics(q, dq, tau, th, kernel="scalar")):
        assert np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref))) < 1e-12
