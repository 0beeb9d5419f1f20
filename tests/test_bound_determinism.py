"""The verdict of rctc.bound.engine must not depend on the speed of the machine (issue 10, item 6).

Every decision of the bound engine is taken on work-unit counts (box evaluations, a fixed IPOPT
``max_iter``); wall time is only an outer abort (``time_limit``) that raises NumericalError.  The
tests replace the clock that ``rctc.bound.engine`` sees by one that runs 10x faster or 10x slower than the
real one and require bit-identical results (everything but the ``*_seconds`` timing keys, which
the certificate writer strips).  Reference for the paper's numbers: the committed bound of the
paper setup (NOTES.md, "sup|rho_1| in [436.32, 437.98], sup|rho_2| in [80.20, 80.49]").
"""
from __future__ import annotations

import json
import time as _real_time
from types import SimpleNamespace

import numpy as np
import pytest

from rctc.bound import engine as B
from rctc.errors import NumericalError
from rctc.problem.core import Problem

PAPER_U = np.array([437.98312332, 80.49294917])


def _clock(factor: float):
    """A ``time`` module stand-in whose clocks run ``factor`` times as fast as the real ones."""
    t0 = _real_time.perf_counter()

    def fake():
        return t0 + factor * (_real_time.perf_counter() - t0)

    return SimpleNamespace(perf_counter=fake, monotonic=fake, time=fake)


def _strip(x):
    """The result without its timing keys (names ending in ``_seconds``)."""
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if not k.endswith("_seconds")}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def _run(monkeypatch, factor, problem, **kw):
    monkeypatch.setattr(B, "time", _clock(factor))
    try:
        res = B.bound_mismatch(problem, **kw)
    finally:
        monkeypatch.undo()
    # through JSON, as a certificate would store it
    return json.loads(json.dumps(_strip(res.to_dict()), allow_nan=False))


@pytest.fixture(scope="module")
def light():
    from rctc.problem.config import load_config
    return load_config("light-payload").problem


def test_paper_default_budget_values_and_clock_independence(monkeypatch):
    prob = Problem.paper()
    fast = _run(monkeypatch, 10.0, prob)
    slow = _run(monkeypatch, 0.1, prob)
    assert fast == slow                      # partition included
    np.testing.assert_allclose(fast["k_required"], PAPER_U, rtol=1e-9)
    assert fast["status"] == "not_certified"   # k = 15 < L (the paper's own condition fails)


def test_budget_limited_run_is_clock_independent(monkeypatch, light):
    """A run that is stopped by the work budget (not converged): the budget is a count, so a
    loaded machine (slow clock) and a fast one give the same partition and verdict."""
    fast = _run(monkeypatch, 10.0, light, work_budget=300)
    slow = _run(monkeypatch, 0.1, light, work_budget=300)
    assert fast == slow
    assert any(o["budget_exhausted"] for o in fast["stats"]["objectives"].values())
    assert all(o["work_budget"] in (300, 150) for o in fast["stats"]["objectives"].values())
    # and the same with the seeded extra IPOPT starts
    a = _strip(B.bound_mismatch(light, work_budget=300, rng=np.random.default_rng(0)).to_dict())
    b = _strip(B.bound_mismatch(light, work_budget=300, rng=np.random.default_rng(0)).to_dict())
    assert a == b


def test_time_limit_is_an_outer_abort(monkeypatch):
    """A clock that jumps a day per reading exceeds any time limit: exit-3 NumericalError naming
    the time limit, never a verdict."""
    state = {"t": 0.0}

    def jump():
        state["t"] += 86400.0
        return state["t"]

    monkeypatch.setattr(B, "time", SimpleNamespace(perf_counter=jump, monotonic=jump, time=jump))
    with pytest.raises(NumericalError, match="time limit of 60 s exceeded"):
        B.bound_mismatch(Problem.paper(), time_limit=60.0)
