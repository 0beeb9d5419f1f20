"""rctc.model.vm: the compiled interpreter of tape programs gives bitwise the results of the Python
back ends (RIV, BALL, FLOAT), on hostile values too, and only runs the lines the tape writes.

References: the generated Python function of the same program on the same back end (every
output compared byte for byte, NaN included), ``numpy.nextafter`` (the outward rounding), and
the program's own line count (slots << lines).
"""
import math

import numpy as np
import pytest

from rctc.bound import engine as B
from rctc.model import vm
from rctc.model.program import BALL, FLOAT, RIV, Ball, Program, RIv
from rctc.model.tape import Tape
from rctc.problem.config import load_config

HOSTILE = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, -1e-310, 1.0, -1.0,
                    1.7976931348623157e308, -1.7976931348623157e308, np.inf, -np.inf, np.nan,
                    0.1, -3.5, 1e300, -1e-300, 2.0 ** 52, 0.5])


def _bytes(x, N):
    if isinstance(x, RIv):
        return (np.broadcast_to(np.asarray(x.lo, float), (N,)).tobytes(),
                np.broadcast_to(np.asarray(x.hi, float), (N,)).tobytes())
    if isinstance(x, Ball):
        return (np.broadcast_to(np.asarray(x.m, float), (N,)).tobytes(),
                np.broadcast_to(np.asarray(x.r, float), (N,)).tobytes())
    return (np.broadcast_to(np.asarray(x, float), (N,)).tobytes(),)


def _same(prog, backend, args, N):
    ref = prog._python_function(backend)(*args)
    got = prog.function(backend)(*args)
    assert len(ref) == len(got)
    bad = [k for k, (a, b) in enumerate(zip(ref, got, strict=True)) if _bytes(a, N) != _bytes(b, N)]
    assert bad == [], f"outputs {bad[:8]} differ"
    return got


def _schedules(prog):
    return [s for s in prog.__dict__.get("_vm_schedules", {}).values() if s]


# a program with every line shape the tape writes, and constants of every kind
SOURCE = """def _f(x0, x1, x2):
    t0 = x0 + x1
    t1 = x0 - x1
    t2 = x0*x1
    t3 = -t2
    t4 = (3) + t0
    t5 = (-2)*t1
    t6 = FLT(0.5) - t3
    t7 = t3 - RAT(1, 3)
    t8 = RAT(2, 7)*t4
    t9 = PI*t5
    t10 = (9007199254740993)*x2
    t11 = t10 + (0)
    t12 = t11*(1)
    t13 = (-1)*t12
    t14 = POW(t6, 3)
    t15 = SIN(t7)
    t16 = COS(t8)
    t17 = t14/t9
    t18 = (2)*PI
    t19 = t18 - x2
    t20 = -PI
    t21 = t15*t16 + t17
    t22 = t13 - t19
    t23 = x2*x2
    t25 = x1 - x0
    t26 = x1 - t15
    return [t21, t22, t20, t23, (0), x1, RAT(1, 3), t9, t25, t26]
"""


def _source_program(big_int=True):
    # t21's line is not a single operation (the tape never writes it): replaced by two lines;
    # an integer beyond 2^53 is enclosed in RIV but sends BALL / FLOAT back to the Python path
    src = SOURCE.replace("    t21 = t15*t16 + t17\n", "    t24 = t15*t16\n    t21 = t24 + t17\n")
    if not big_int:
        src = src.replace("(9007199254740993)", "(7)")
    return Program.from_source(src, 3, [False] * 10, 27)


def test_every_line_shape_same_bits_on_hostile_values():
    prog, prog_b = _source_program(), _source_program(big_int=False)
    rng = np.random.default_rng(0)
    N = len(HOSTILE) ** 2
    a = np.repeat(HOSTILE, len(HOSTILE))
    b = np.tile(HOSTILE, len(HOSTILE))
    w = rng.uniform(0, 2, N)
    with np.errstate(all="ignore"):
        riv = [RIv(a, a + w), RIv(b - w, b), RIv(np.minimum(a, b), np.maximum(a, b))]
        _same(prog, RIV, riv, N)
        _same(prog, BALL, [Ball.mr(a, np.abs(w)), b, Ball.mr(b, w)], N)
        assert len(_schedules(prog)) == 1          # RIV only: the big integer
        _same(prog_b, RIV, riv, N)
        _same(prog_b, BALL, [Ball.mr(a, np.abs(w)), b, Ball.mr(b, w)], N)
        _same(prog_b, BALL, [a, b, np.abs(a)], N)
        _same(prog_b, FLOAT, [a, b, w], N)
    assert len(_schedules(prog_b)) == 4, "the VM did not run"


def test_nextafter_bits_match_numpy():
    # one interval addition of x and the thin 0: lo, hi are nextafter(x -+ 0) outward
    src = "def _f(x0, x1):\n    t0 = x0 + x1\n    return [t0]\n"
    prog = Program.from_source(src, 2, [False], 1)
    x = np.concatenate([HOSTILE, -HOSTILE, np.nextafter(HOSTILE, 0), np.nextafter(HOSTILE, np.inf)])
    N = len(x)
    z = np.zeros(N)
    out = _same(prog, RIV, [RIv(x, x), RIv(z, z)], N)[0]
    with np.errstate(all="ignore"):
        assert out.lo.tobytes() == np.nextafter(x + 0.0, -np.inf).tobytes()
        assert out.hi.tobytes() == np.nextafter(x + 0.0, np.inf).tobytes()


def test_unsupported_lines_keep_the_python_path():
    for line in ("    t0 = x0.__class__", "    t0 = foo(x0)", "    t0 = x0 + x1 + x0", "    t0 = x0**2",
                 "    t0 = (x0)", "    t0 = POW(x0, -1)", "    t0 = x9 + x0", "    t0 = t5 + x0"):
        src = "def _f(x0, x1):\n" + line + "\n    return [x0]\n"
        if "t5" in line:
            with pytest.raises(vm.UnsupportedProgram):
                vm.Schedule(vm.parse_program(src, 2), "riv", ("I", "I"), RIV.hooks)
            continue
        with pytest.raises(vm.UnsupportedProgram):
            vm.parse_program(src, 2)
    # a SymPy-printed (compound) program is not a tape program: the Python function is used
    src = "def _f(x0, x1):\n    c0 = (x0 + x1*x0)\n    return [c0]\n"
    prog = Program.from_source(src, 2, [False], 1)
    assert prog.function(RIV) is prog._cache[("vm", "riv")]
    assert vm.vm_function(prog, RIV) is None


def test_mixed_inputs_use_the_python_path_in_riv():
    tp = Tape(2)
    x, y = tp.inputs
    prog = tp.program([x * y + tp.sin(x)])
    # a plain float input: the Python path computes an unrounded product there; so does the VM
    args = [RIv(np.array([0.3, -1.0]), np.array([0.5, 2.0])), np.array([0.1, 3.0])]
    _same(prog, RIV, args, 2)
    assert not _schedules(prog)
    _same(prog, RIV, [args[0], RIv(args[1])], 2)
    assert _schedules(prog)


def test_two_dimensional_batches_same_bits():
    tp = Tape(3)
    x, y, z = tp.inputs
    prog = tp.program([x * y - tp.sin(z) * x, y * (z + 1), z])
    rng = np.random.default_rng(5)
    a = rng.normal(size=(6, 300, 3))        # strided columns a[..., i], as rho_numeric passes them
    args = [a[..., 0], a[..., 1], a[:1, :, 2]]
    got = prog.function(FLOAT)(*args)
    ref = prog._python_function(FLOAT)(*args)
    for g, r in zip(got[:2], ref[:2], strict=True):
        assert g.shape == r.shape == (6, 300) and g.tobytes() == r.tobytes()
    assert _schedules(prog)


def test_scalar_inputs_keep_their_shape():
    tp = Tape(2)
    x, y = tp.inputs
    prog = tp.program([x * y - 2 * x, y])
    got = prog.function(RIV)(RIv(np.asarray(0.25), np.asarray(0.5)), RIv(np.asarray(3.0)))
    ref = prog._python_function(RIV)(RIv(np.asarray(0.25), np.asarray(0.5)), RIv(np.asarray(3.0)))
    assert np.shape(got[0].lo) == np.shape(ref[0].lo) == ()
    assert float(got[0].lo) == float(ref[0].lo) and float(got[0].hi) == float(ref[0].hi)


@pytest.mark.parametrize("name", ["arm3", pytest.param("ur5", marks=pytest.mark.slow)])
def test_bound_programs_same_bits_and_few_slots(name):
    pb = load_config(f"rctc/examples/{name}.toml").problem
    mdl = B._build(B._structure_key(pb))
    ctx = B._Ctx(pb, mdl, B.compute_tube(pb))
    rng = np.random.default_rng(3)
    N, D, n = 40, mdl.D, mdl.n
    c = rng.uniform(ctx.lo0, ctx.hi0, (N, D))
    w = (ctx.hi0 - ctx.lo0) * rng.choice([1e-3, 0.05, 0.5], (N, 1))
    lo, hi = np.maximum(c - w, ctx.lo0), np.minimum(c + w, ctx.hi0)
    S = [RIv(np.where(rng.uniform(size=N) < 0.3, -1.0, 1.0), np.ones(N)) for _ in range(n)]
    K = [RIv(np.asarray(float(k))) for k in ctx.K]
    Z = [RIv(lo[:, j].copy(), hi[:, j].copy()) for j in range(D)]
    for obj in (0, n - 1, n):
        jp = B.joint_programs(mdl, obj)
        _same(jp.P_grad, RIV, Z + S + K, N)
        _same(jp.P_val, RIV, [RIv(0.5 * (lo[:, j] + hi[:, j])) for j in range(D)] + S + K, N)
        ZB = [Ball(lo[:, j], hi[:, j]) for j in range(D)]
        SB = [Ball(s.lo, s.hi) for s in S]
        _same(jp.P_grad, BALL, ZB + SB + list(ctx.K), N)
        _same(jp.P_val, FLOAT, [0.5 * (lo[:, j] + hi[:, j]) for j in range(D)]
              + [np.where(rng.uniform(size=N) < 0.5, -1.0, 1.0) for _ in range(n)] + list(ctx.K), N)
    full = B.joint_programs(mdl, n).P_grad
    sch = _schedules(full)
    assert sch and max(s.n_slots for s in sch) < full.n_ops / 5


def test_vm_can_be_switched_off(monkeypatch):
    monkeypatch.setenv("RCTC_VM", "0")
    tp = Tape(1)
    (x,) = tp.inputs
    prog = tp.program([x * x + 1])
    assert vm.vm_function(prog, RIV) is None
    assert math.isfinite(float(prog.function(FLOAT)(np.asarray(2.0))[0]))


def test_no_kernel_keeps_the_python_path(monkeypatch):
    """Where numba cannot load the kernel, programs run the generated Python functions."""
    monkeypatch.setattr(vm, "_KERNEL_NS", {"run": None})
    tp = Tape(2)
    x, y = tp.inputs
    prog = tp.program([x * y + 1])
    assert vm.vm_function(prog, RIV) is None
    out = prog.function(RIV)(RIv(np.array([1.0, 2.0])), RIv(np.array([3.0, 4.0])))
    assert not _schedules(prog) and float(out[0].lo[1]) <= 9.0 <= float(out[0].hi[1])



def test_bound_is_bitwise_the_same_without_the_vm(monkeypatch):
    """End to end: the whole rho bound of a URDF arm (search, rigorous pass, faces, witnesses)
    with the VM and with the generated Python functions (RCTC_VM=0, models rebuilt)."""
    from test_bound_program import urdf_problem

    prob = urdf_problem("arm3", inertias=False, com=0.05)[0]
    with_vm = B.bound_mismatch(prob, work_budget=150, rng=np.random.default_rng(0)).to_dict()
    monkeypatch.setenv("RCTC_VM", "0")
    B._build.cache_clear()
    B._nlp.cache_clear()
    try:
        without = B.bound_mismatch(prob, work_budget=150, rng=np.random.default_rng(0)).to_dict()
        mdl = B._build(B._structure_key(prob))
        jp = B.joint_programs(mdl, 0)
        assert not _schedules(jp.P_grad) and not _schedules(mdl.P_grad)   # the Python path ran
    finally:
        B._build.cache_clear()
        B._nlp.cache_clear()
    for d in (with_vm, without):
        d.pop("stats", None)
    assert with_vm == without
