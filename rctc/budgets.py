"""Deterministic work budgets shared by the bound engine, the config and the verifier.

A verdict must not depend on how fast the machine is.  Every search in rctc is therefore limited
by a count of work units (boxes evaluated, cells refined, solver iterations), never by seconds;
the same input gives the same partition, bounds, verdict and certificate bytes on any machine.
Wall time is only an *outer abort* (``time_limit``): exceeding it is a numerical failure (CLI exit
3), never a different answer.
"""
from __future__ import annotations

__all__ = ["DEFAULT_WORK_BUDGET", "DEFAULT_TIME_LIMIT", "DEFAULT_INERTIA_CELLS", "MAX_WORK_BUDGET"]

#: box evaluations (float search + arb re-evaluation) per objective of the rho bound
DEFAULT_WORK_BUDGET = 200_000
#: largest accepted ``bound.work_budget``
MAX_WORK_BUDGET = 100_000_000
#: seconds after which a run is aborted as a numerical failure (exit 3); never changes a verdict
DEFAULT_TIME_LIMIT = 1800.0
#: cells of the verifier's independent inertia re-proof
DEFAULT_INERTIA_CELLS = 200_000
