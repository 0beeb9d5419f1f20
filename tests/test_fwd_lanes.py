"""The block size ``fwd_lanes`` of the lanes forward dynamics (issue 15): every state is computed
by the same operations whatever the block size, so ``fast_dynamics(..., fwd_lanes=L)`` gives the
same bits for L in (4, 8, 16) and the default, for batch sizes that are not a multiple of L (a
short last block repeats its last state; the repeats are not stored) or of the 64-state chunk,
with one shared parameter vector and with one per state; the paper arm (dynamics program +
Cholesky) against the one-state-at-a-time kernel bit for bit, the 3-DOF URDF arm (its forward
program) against the scalar kernel and the model's FLOAT program within 1e-12 relative.
"""
from __future__ import annotations

import numpy as np
import pytest

from rctc.errors import InputError
from rctc.problem.core import Problem
from rctc.sim.fast import LANES, fast_dynamics

BLOCKS = (4, 8, 16)
#: 1 state, fewer than every block, not a multiple of 4 / 8 / 16, several 64-state chunks + a rest
SIZES = (1, 3, 37, 77, 203)


def _states(rng, n: int, B: int, lo=-3.0, hi=3.0):
    q = rng.uniform(lo, hi, (B, n))
    dq = rng.uniform(-2, 2, (B, n))
    dq[::5, 0] = 0.0   # sign(dq) = 0 on some states (the friction branch)
    return q, dq, rng.uniform(-5, 5, (B, n))


def _paper():
    P = Problem.paper()
    return P.manipulator.model, P.box.nominal, lambda rng, B: P.box.full(P.box.sample(rng, B))


def _arm3():
    from rctc.model.urdf import load_urdf, urdf_arm
    arm = urdf_arm(load_urdf(robot="arm3"))
    th0 = np.asarray(arm.theta, dtype=float)
    return arm.model, th0, lambda rng, B: th0 * rng.uniform(0.8, 1.2, (B, th0.size)), arm


@pytest.mark.parametrize("which", ["paper", "arm3"])
def test_fwd_lanes_block_size_gives_the_same_bits(which):
    """L = 4, 8, 16 and the default (``LANES``): identical arrays, per batch size, shared and
    per-state theta; each block size really is the one compiled (``fwd_lanes`` of the module)."""
    model, th0, per_state = (_paper() if which == "paper" else _arm3()[:3])
    fds = {L: fast_dynamics(model, fwd_lanes=L) for L in BLOCKS}
    fds[None] = fast_dynamics(model)
    for L in BLOCKS:
        assert fds[L].fwd_lanes == L and f"\nLANES = {L}\n" in fds[L].source
    assert fds[None].fwd_lanes == LANES
    n = fds[None].n
    rng = np.random.default_rng(21)
    for B in SIZES:
        q, dq, tau = _states(rng, n, B)
        for theta in (th0, per_state(rng, B)):
            ref = fds[None].forward_dynamics(q, dq, tau, theta)
            assert ref.shape == (B, n) and np.all(np.isfinite(ref))
            for L in BLOCKS:
                got = fds[L].forward_dynamics(q, dq, tau, theta)
                assert np.array_equal(got, ref), (which, B, L, theta.ndim)
                # the first state alone (a block of one real state + repeats): the same bits
                one = fds[L].forward_dynamics(q[:1], dq[:1], tau[:1], theta if theta.ndim == 1 else theta[:1])
                assert np.array_equal(one, ref[:1]), (which, B, L)


def test_fwd_lanes_paper_arm_is_the_scalar_kernel_bit_for_bit():
    """Paper arm: the lanes kernel evaluates the dynamics program + Cholesky solve in
    ``batch_forward``'s order, so every block size gives the scalar kernel's bits."""
    model, th0, per_state = _paper()
    rng = np.random.default_rng(22)
    for L in BLOCKS:
        fd = fast_dynamics(model, fwd_lanes=L)
        assert fd.forward_kind == "dynamics"
        for B in (37, 203):
            q, dq, tau = _states(rng, fd.n, B)
            for theta in (th0, per_state(rng, B)):
                lanes = fd.forward_dynamics(q, dq, tau, theta)
                assert np.array_equal(lanes, fd.forward_dynamics(q, dq, tau, theta, kernel="scalar")), (L, B)


def test_fwd_lanes_urdf_arm3_against_scalar_kernel_and_float_program():
    """3-DOF URDF arm: every block size within 1e-12 relative (to max(1, |ddq|)) of the scalar
    kernel (the dynamics program) and of the model's FLOAT program solved by NumPy; the values
    are not trivial (|ddq| up to well above 1)."""
    model, th0, per_state, arm = _arm3()
    rng = np.random.default_rng(23)
    B = 77
    q, dq, tau = _states(rng, arm.n, B, -2.5, 2.5)
    th = per_state(rng, B)
    ref = arm.forward_dynamics(q, dq, tau, th)
    assert np.max(np.abs(ref)) > 1.0
    for L in BLOCKS:
        fd = fast_dynamics(model, fwd_lanes=L)
        got = fd.forward_dynamics(q, dq, tau, th)
        for r in (ref, fd.forward_dynamics(q, dq, tau, th, kernel="scalar")):
            assert np.max(np.abs(got - r) / np.maximum(1.0, np.abs(r))) < 1e-12, L


@pytest.mark.parametrize("bad", [0, 65])
def test_fwd_lanes_out_of_range_is_refused(bad):
    with pytest.raises(InputError, match="fwd_lanes"):
        fast_dynamics(Problem.paper().manipulator.model, fwd_lanes=bad)
