"""Simulation validation of the certified k* (rctc.validation) on the paper's setup."""
import numpy as np
import pytest

from rctc.bound import bound_mismatch
from rctc.problem import Problem
from rctc.validation import validate_minimal_k


@pytest.fixture(scope="module")
def paper_validation():
    p = Problem.paper()
    b = bound_mismatch(p)
    return b, validate_minimal_k(p, b, dt=2e-4, rel_tol=2e-2)


def test_certified_k_keeps_sliding_on_worst_cases(paper_validation):
    b, v = paper_validation
    assert v.status == "passed" and v.sliding_kept_at_k_star
    assert v.n_cases == 256 + 3  # all box vertices + 3 witnesses
    np.testing.assert_allclose(v.k_star, b.k_required, rtol=0)


def test_empirical_k_below_certified_and_ratio_at_least_one(paper_validation):
    b, v = paper_validation
    # k_emp <= k_manifold <= U: the simulated threshold can never exceed a sound upper bound
    assert v.k_emp <= b.k_scalar_required
    assert v.k_manifold <= b.k_scalar_required
    # the on-surface threshold is attained near the witness: within 1 % of the witness lower bound
    assert v.k_manifold >= 0.99 * b.inf_norm.lower
    assert v.conservatism >= 1.0 and v.conservatism_manifold >= 1.0
    assert v.conservatism == pytest.approx(b.k_scalar_required / v.k_emp, rel=1e-12)
    # below k_fail the bisection saw a violation: k_fail < k_emp
    assert v.k_fail < v.k_emp
