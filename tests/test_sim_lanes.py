"""The numba lanes closed loop ``simulate_lanes`` (issue 15): blocks of runs in structure-of-arrays
form, generated from the model's programs, must give the bits of the one-run-at-a-time kernel
``simulate_batch`` for every run -- every controller kind, zero-order hold / per-stage update /
sample periods, torque limits, tabulated and worst-case disturbances, rho on and off, runs that
diverge inside a block (masked), batch sizes that are not a multiple of the block -- and the
same bits for 1 and 2 threads.  The reference ``simulate_batch`` itself is tested against NumPy,
the lambdified model and Python RK4 in tests/test_fast_kernels.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from rctc.problem.core import Problem
from rctc.sim import closed_loop, simulate
from rctc.sim.controllers import ComputedTorque, PDGravity, RobustComputedTorque
from rctc.sim.disturbance import Disturbance
from rctc.sim.fast import default_cl_lanes, fast_dynamics, module_source

KP, KV = 5.0, 3.0
FIELDS = ("iae", "ise", "itae", "max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail",
          "reaching_time", "tv_tau", "sign_switches", "peak_tau", "max_abs_rho", "e_final",
          "de_final", "e", "de", "tau", "rho")


def _same(a, b) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        if x is None:
            assert y is None, f
            continue
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True), f
    assert list(a.status) == list(b.status)
    assert a.meta["diverged_at_step"] == b.meta["diverged_at_step"]


def _pair(P, ctrl, theta, threads=(1, 1), **kw):
    a = simulate(P, ctrl, theta, backend="numba", kernel="scalar", threads=threads[0], **kw)
    b = simulate(P, ctrl, theta, backend="numba", kernel="lanes", threads=threads[1], **kw)
    assert a.backend == b.backend == "numba"
    return a, b


def _paper_batch(B: int, seed: int = 1):
    P = Problem.paper()
    rng = np.random.default_rng(seed)
    return P, P.box.full(P.box.sample(rng, B)), rng


CASES = {
    "robust-sign-zoh": (RobustComputedTorque(KP, KV, 50.0), {}),
    "layer-stage-table-dist": (RobustComputedTorque(KP, KV, 40.0, boundary_layer=0.05),
                               dict(control_update="stage", disturbance=Disturbance.paper(0.02, 2.0))),
    "ctc-worst-case-dist": (ComputedTorque(KP, KV), dict(disturbance=Disturbance.worst_case([3.0, 1.0]))),
    "pdg-sample-period-limit": (PDGravity(80.0, 12.0), dict(dt=1e-4, sample_period=5e-4,
                                                            torque_limit=[60.0, 20.0])),
    "robust-no-rho-limit": (RobustComputedTorque(KP, KV, 50.0), dict(track_rho=False,
                                                                     torque_limit=[80.0, 30.0])),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_lanes_closed_loop_bit_identical_to_scalar_paper_arm(case):
    """37 runs (one full block of 32 and a short one), recorded every 3 steps: the same bits."""
    ctrl, extra = CASES[case]
    P, th, rng = _paper_batch(37)
    kw = dict(t_final=0.06, dt=1e-3, record_every=3, e0=rng.uniform(-0.2, 0.2, (37, 2)),
              de0=rng.uniform(-1.0, 1.0, (37, 2)))
    kw.update(extra)
    a, b = _pair(P, ctrl, th, **kw)
    _same(a, b)
    assert np.all(np.isfinite(a.iae)) and np.max(a.iae) > 0.0


def test_lanes_diverging_runs_are_masked_and_match():
    """Runs that leave |e| <= abort at different steps stop there (status, last state, metrics
    frozen) while the other runs of their block go on: the same bits as one run at a time."""
    P, th, _ = _paper_batch(11, seed=4)
    de0 = np.linspace(-1.0, 1.0, 11)[:, None] * np.array([1.0, -0.5])
    kw = dict(t_final=0.13, dt=1e-3, de0=de0, abort=1.0, record_every=2)
    a, b = _pair(P, ComputedTorque(0.2, 0.1), th, **kw)       # weak gains: |de| grows past 1
    _same(a, b)
    steps = sorted(set(a.meta["diverged_at_step"]) - {0})
    assert len(steps) >= 3, a.meta["diverged_at_step"]            # stopped at different steps
    assert any(s == 0 for s in a.meta["diverged_at_step"])        # and some runs finished
    assert list(a.status).count("diverged") == sum(1 for s in a.meta["diverged_at_step"] if s)


def test_lanes_non_finite_parameters_diverge_like_scalar():
    """A run whose plant is not positive definite (NaN from the Cholesky pivot) is masked as
    diverged in its block without touching its neighbours."""
    P, th, _ = _paper_batch(9, seed=2)
    th = th.copy()
    th[3] = -th[3]                                   # negative masses: M not positive definite
    a, b = _pair(P, RobustComputedTorque(KP, KV, 50.0), th, t_final=0.05, dt=1e-3, de0=[-1.0, 0.5])
    _same(a, b)
    assert a.status[3] == "diverged" and a.status[2] != "diverged"


@pytest.mark.parametrize("B", [1, 31, 32, 70])
def test_lanes_one_and_two_threads_identical(B):
    """Blocks run in parallel: 1 and 2 threads give the same bits, which are the scalar ones."""
    P, th, rng = _paper_batch(B, seed=B)
    kw = dict(t_final=0.05, dt=1e-3, de0=rng.uniform(-1.0, 1.0, (B, 2)))
    ctrl = RobustComputedTorque(KP, KV, 50.0)
    a, b = _pair(P, ctrl, th, threads=(1, 2), **kw)
    _same(a, b)
    c = simulate(P, ctrl, th, backend="numba", kernel="lanes", threads=1, **kw)
    _same(b, c)


def test_lanes_block_size_is_part_of_the_module_hash(monkeypatch):
    """The block size is compiled into the module text, so the kernel cache (keyed by the SHA-256
    of the text) never mixes block sizes; the default is 32 runs for small programs, 8 for large
    ones; block sizes 4 and 32 give the same bits."""
    P, th, rng = _paper_batch(10, seed=3)
    model = P.manipulator.model
    dyn = model.dynamics
    assert default_cl_lanes(dyn, dyn) == 32 and fast_dynamics(model).cl_lanes == 32
    f32, f4 = fast_dynamics(model), fast_dynamics(model, cl_lanes=4)
    assert f32.info["sha256"] != f4.info["sha256"] and "CLL = 4\n" in f4.source
    assert module_source(dyn, dyn, 2, th.shape[1], cl_lanes=4) != module_source(dyn, dyn, 2, th.shape[1])
    ctrl = RobustComputedTorque(KP, KV, 50.0, boundary_layer=0.02)
    kw = dict(t_final=0.04, dt=1e-3, de0=rng.uniform(-1.0, 1.0, (10, 2)), backend="numba")
    a = simulate(P, ctrl, th, **kw)
    monkeypatch.setattr(closed_loop, "fast_dynamics", lambda pl, nom: fast_dynamics(pl, nom, cl_lanes=4))
    b = simulate(P, ctrl, th, **kw)
    assert b.meta["backend_reason"].endswith(f4.info["sha256"][:16])
    _same(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("config", ["ur5"])
def test_lanes_closed_loop_bit_identical_urdf_arm(config):
    """A URDF arm (program model, mismatched plant, robust law, zero-order hold, rho tracked; 10
    runs): the lanes kernel gives the scalar kernel's bits, for 1 and 2 threads."""
    from rctc.problem.config import load_config
    P = load_config(config).problem
    n = P.n
    rng = np.random.default_rng(5)
    th = P.box.full(P.box.sample(rng, 10))
    kw = dict(t_final=0.02, dt=1e-3, e0=rng.uniform(-0.01, 0.01, (10, n)),
              de0=rng.uniform(-0.05, 0.05, (10, n)), record_every=4)
    a, b = _pair(P, RobustComputedTorque(25.0, 10.0, 5.0), th, threads=(1, 2), **kw)
    _same(a, b)
    c, d = _pair(P, ComputedTorque(25.0, 10.0), th, control_update="stage", **kw)
    _same(c, d)


@pytest.mark.parametrize("which", ["paper", "arm3"])
def test_lanes_loop_bodies_are_branch_free(which):
    """Every generated lanes loop body combines per-run booleans with ``&`` / ``|``, never the
    short-circuit ``and`` / ``or`` (a branch keeps LLVM from vectorising the loop: the metrics
    loop ran one run at a time, ~30 % of the kernel's instructions), and no derivative is copied
    (the stages add into the RK4 sum: no ``cl_savek``; ``tau_d`` by ``cl_tdc``, constant offsets,
    not ``cl_copy``)."""
    import re

    from rctc.sim.lanes_loop import lanes_loop_functions
    if which == "paper":
        model = Problem.paper().manipulator.model
    else:
        from rctc.model.urdf import load_urdf, urdf_arm
        model = urdf_arm(load_urdf(robot="arm3")).model
    n, p = model.n, len(model.theta)
    for lanes in (8, 32):
        src = lanes_loop_functions(model.dynamics, model.dynamics, n, p, lanes, True)
        loops = src.split(f"for j in range({lanes}):")[1:]
        assert len(loops) == 9 + 4   # cl_tdc: one constant-offset loop per stage
        for body in loops:
            body = body.split("\n@njit")[0]
            assert not re.search(r"\b(and|or)\b", body), body[:200]
        assert "cl_savek" not in src and "cl_copy" not in src and "ACC" not in src   # slots are numbers
    from rctc.sim.fast_template import LANES_LOOP_TEMPLATE
    assert "cl_savek" not in LANES_LOOP_TEMPLATE and "cl_copy" not in LANES_LOOP_TEMPLATE
