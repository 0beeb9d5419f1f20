"""Independent pieces of one bound on a worker pool ("one problem, both cores"; issue 14).

The objectives of :func:`rctc.bound.engine.bound_mismatch` (``sup |rho_i|`` per joint and
``sup ||rho||_2``) are independent searches over the same domain: each has its own branch and
bound, its own arb re-evaluation and its own witnesses.  :func:`map_ordered` runs them on a
joblib pool of loky worker processes and returns the results **in the order of the tasks**, so
that the caller assembles exactly what the serial loop would.  The only shared state of the
serial loop is the random generator of the extra IPOPT starts; the engine draws those starts
in the parent, in the serial order, before dispatching (:class:`ReplayStarts`), so nothing a
worker computes depends on which worker runs it or when.

``workers=1`` runs in the calling process (no pool, no pickling).  The pool is joblib's
reusable loky executor: workers stay alive between calls, so the per-structure code generation
(``rctc.bound.engine._build``, cached per process) is paid once per worker, not once per call.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from rctc.errors import InputError

__all__ = ["map_ordered", "check_workers", "ReplayStarts", "MAX_WORKERS"]

#: the largest accepted worker count (a guard against typos such as --workers 2000)
MAX_WORKERS = 256


def check_workers(workers: Any, field: str = "workers") -> int:
    """``workers`` as an int in ``[1, MAX_WORKERS]``, else :class:`InputError` naming ``field``."""
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) \
            or not 1 <= int(workers) <= MAX_WORKERS:
        raise InputError(field, f"an integer number of worker processes in [1, {MAX_WORKERS}]", workers)
    return int(workers)


def map_ordered(fn: Callable, tasks: Sequence[tuple], workers: int = 1,
                on_done: Callable[[int], None] | None = None, cost: Sequence[float] | None = None) -> list:
    """``[fn(*t) for t in tasks]``, on ``workers`` loky processes when ``workers > 1``.

    Exceptions raised by a task propagate (the first one in task order, as in the serial loop);
    results keep the order of ``tasks``.  ``on_done(i)`` is called when result ``i`` is in
    (display only).  ``cost``: an estimate per task; on a pool the tasks are handed out most
    expensive first (so that the last one to start is short), which changes when a result
    arrives, never what it is.
    """
    workers = check_workers(workers)
    done = on_done or (lambda i: None)
    if workers == 1 or len(tasks) <= 1:
        out = []
        for i, t in enumerate(tasks):
            out.append(fn(*t))
            done(i)
        return out
    from joblib import Parallel, delayed  # local: joblib/loky cost ~0.2 s to import (rctc --help)
    n_jobs = min(workers, len(tasks))
    order = list(range(len(tasks)))
    if cost is not None:
        order.sort(key=lambda i: -float(cost[i]))    # stable: ties keep the task order
    out: list = [None] * len(tasks)
    for i, r in zip(order, Parallel(n_jobs=n_jobs, backend="loky", return_as="generator")(
            delayed(fn)(*tasks[i]) for i in order), strict=True):
        out[i] = r
        done(i)
    return out


class ReplayStarts:
    """A stand-in for ``numpy.random.Generator`` that replays pre-drawn ``uniform`` values.

    The serial engine calls ``rng.uniform(lo, hi)`` a fixed number of times per objective, in
    objective order.  :meth:`draw` makes those calls up front on the real generator, in the same
    order, and hands each objective a :class:`ReplayStarts` with its own values: every objective
    then sees exactly the numbers the serial loop would have given it, on any worker.
    """

    def __init__(self, values: list):
        self._values = [np.asarray(v, dtype=float) for v in values]
        self._next = 0

    @classmethod
    def draw(cls, rng, lo, hi, n_objectives: int, per_objective: int) -> list:
        """One :class:`ReplayStarts` per objective (None for every one when ``rng`` is None)."""
        if rng is None:
            return [None] * n_objectives
        return [cls([rng.uniform(lo, hi) for _ in range(per_objective)]) for _ in range(n_objectives)]

    def uniform(self, lo, hi):
        """The next pre-drawn value (``lo``/``hi`` must be the bounds it was drawn with)."""
        if self._next >= len(self._values):
            raise RuntimeError("ReplayStarts: more draws than were made up front (engine changed?)")
        v = self._values[self._next]
        if v.shape != np.shape(lo) or np.any(v < np.asarray(lo)) or np.any(v > np.asarray(hi)):
            raise RuntimeError("ReplayStarts: a replayed value outside the requested bounds")
        self._next += 1
        return v.copy()
