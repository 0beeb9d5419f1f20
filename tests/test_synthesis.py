"""rctc.lmi.synthesis with the real rigorous bound (rctc.bound.engine.bound_mismatch).

A 1-link arm (m = 2 kg, l = lc = 0.5 m, viscous 1, Coulomb 0.5, +-20 % on every parameter,
``q_d = 0.5 sin(pi t)``, ``kp = 20``, ``kv = 10``, ``d = 0.1`` N m) keeps every bound at a fraction
of a second.  ``sup |rho|`` grows with the box (nested boxes), measured ``U ~ 2.82`` at scale 0.5
and ``5.86`` at scale 1, so ``k = 3`` has a margin strictly inside ``(0.5, 1)``.

References: the margin is confirmed by a bisection written here directly on ``bound_mismatch``
(certified iff status ``"certified"`` and ``k >= U``); the synthesised gains are re-certified by an
independent ``bound_mismatch`` call; a bound that ran out of budget is never counted as certified.
"""
from __future__ import annotations

import numpy as np
import pytest

from rctc.bound.engine import bound_mismatch
from rctc.lmi.synthesis import robustness_margin, synthesize_gains
from rctc.model.planar import planar_arm
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory

K = 3.0


@pytest.fixture(scope="module")
def one_link():
    arm = planar_arm([2.0], [0.5], viscous=[1.0], coulomb=[0.5])
    return Problem(arm, ParameterBox.relative(arm, 0.20),
                   Trajectory(("0.5*sin(pi*t)",), (0.0, 2.0), periodic=True), Gains(20.0, 10.0, K),
                   disturbance_bound=[0.1], e0=[0.0], de0=[0.0])


def _bound_at(problem, s):
    return bound_mismatch(problem.with_box(problem.box.scaled(s)))


def _certified_at(problem, s) -> bool:
    b = _bound_at(problem, s)
    return b.status == "certified" and bool(np.all(problem.gains.k_vector(problem.n) >= b.k_required))


@pytest.fixture(scope="module")
def margin(one_link):
    return robustness_margin(one_link, lo=0.0, hi=1.0, tol=0.02)


def test_margin_bracket_is_confirmed_by_a_direct_bisection(one_link, margin):
    lo, hi = 0.0, 1.0
    assert _certified_at(one_link, lo) and not _certified_at(one_link, hi)
    while hi - lo > 0.005:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _certified_at(one_link, mid) else (lo, mid)
    assert 0.5 < lo < hi < 1.0
    assert margin.status == "certified"
    a, b = margin.certified_scale, margin.failed_scale
    assert b - a <= 0.02 + 1e-12
    # monotone in the scale: a certified scale is never above a failing one, and vice versa
    assert a < hi and b > lo
    assert margin.certified_percent == pytest.approx(20.0 * a, rel=1e-12)


def test_margin_end_points_are_what_they_claim(one_link, margin):
    """At the certified scale ``k >= U`` with a certified bound; at the failed scale the witnessed
    lower bound already exceeds ``k`` (a proof that the gain fails there, not a budget issue)."""
    at_a = _bound_at(one_link, margin.certified_scale)
    assert at_a.status == "certified" and float(at_a.k_required[0]) <= K
    at_b = _bound_at(one_link, margin.failed_scale)
    assert at_b.status == "not_certified" and at_b.per_joint[0].lower > K
    for e in margin.evaluations:
        assert e["certified"] == (e["bound"] == "certified" and max(e["k_required"]) <= K)


def test_synthesised_gains_are_recertified_and_minimal(one_link):
    syn = synthesize_gains(one_link, gammas=[2.0, 4.0], kvs=[10.0], k_margin=0.01)
    assert syn.status == "certified" and syn.final_bound.status == "certified"
    b = bound_mismatch(one_link.with_gains(syn.gains))
    k = syn.gains.k_vector(1)
    assert b.status == "certified" and np.all(k >= b.k_required)
    np.testing.assert_allclose(k, 1.01 * np.asarray(syn.k_required), rtol=1e-12)
    assert syn.objective == pytest.approx(float(k.sum()), rel=1e-12)
    assert syn.objective == min(c["objective"] for c in syn.candidates)
    assert syn.gains.kp == pytest.approx(syn.gains.gamma * syn.gains.kv, rel=1e-12)


def test_inconclusive_bound_is_never_certified(one_link):
    """With a budget of 1 box evaluation the bound at ``k = 3`` stays undecided (status
    "inconclusive", ``L <= k < U``): the margin may not count any scale as certified.  The
    synthesis may still certify, but only because its gains exceed the rigorous (loose) upper
    bound ``U`` of the budget-1 bound -- which an independent default-budget bound confirms."""
    assert _bound_at(one_link, 0.5).status == "certified"  # decided with the default budget
    assert bound_mismatch(one_link.with_box(one_link.box.scaled(0.5)),
                          work_budget=1).status == "inconclusive"
    m = robustness_margin(one_link, lo=0.0, hi=1.0, tol=0.25, work_budget=1)
    assert m.status != "certified" and m.certified_scale is None
    assert not any(e["certified"] for e in m.evaluations)
    seen = {e["scale"]: e["bound"] for e in m.evaluations}
    assert seen[0.0] == "inconclusive" and set(seen.values()) <= {"inconclusive", "not_certified"}
    syn = synthesize_gains(one_link, gammas=[2.0], kvs=[10.0], work_budget=1)
    assert (syn.status == "certified") == (syn.final_bound.status == "certified")
    loose_U = float(syn.k_required[0])
    tight = bound_mismatch(one_link.with_gains(syn.gains))
    assert tight.status == "certified" and float(tight.k_required[0]) < loose_U  # budget 1: loose
    assert float(syn.gains.k_vector(1)[0]) >= loose_U
