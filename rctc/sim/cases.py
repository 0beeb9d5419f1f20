"""Which box vertices the simulations run on (all of them, or a seeded sample).

Used by the simulation validation (:mod:`rctc.sim.validation`), the empirical gain search
(:mod:`rctc.sim.empirical`) and the certificate's simulation step.
"""
from __future__ import annotations

import numpy as np

from rctc.errors import InputError

__all__ = ["DEFAULT_MAX_VERTICES", "vertex_cases"]

#: Default cap on the number of box vertices simulated (the config's ``simulation.max_vertices``).
DEFAULT_MAX_VERTICES = 256


def vertex_cases(box, *, max_vertices: int = DEFAULT_MAX_VERTICES, seed: int = 0):
    """Box vertices to simulate, in uncertain-parameter coordinates, without enumerating ``2**n``.

    If ``2**n <= max_vertices``: all vertices, in the order of ``box.vertices()``.  Otherwise a
    deterministic sample of ``max_vertices`` distinct vertices: the all-lower and all-upper
    corners first, then distinct random sign patterns from ``np.random.default_rng(seed)``.
    Memory and time are ``O(max_vertices * n)``; no array of ``2**n`` rows is ever built.

    Returns
    -------
    (X, info) : ((m, n_unc) array, dict)
        ``info = {"total": 2**n (int), "simulated": m, "sampled": bool, "seed": seed or None}``.
        A sample is evidence only: it proves nothing about the vertices not drawn.
    """
    if isinstance(max_vertices, bool) or not isinstance(max_vertices, (int, np.integer)) \
            or max_vertices < 0:
        raise InputError("simulation.max_vertices", "an integer >= 0", max_vertices)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError("simulation.seed", "an integer", seed)
    max_vertices = int(max_vertices)
    n = int(box.n_uncertain)
    lo, hi = np.asarray(box.lo, dtype=float), np.asarray(box.hi, dtype=float)
    total = 1 << n  # a Python int: exact for any n, no array
    if total <= max_vertices:
        return np.asarray(box.vertices(), dtype=float).reshape(total, n), \
            {"total": total, "simulated": total, "sampled": False, "seed": None}
    rng = np.random.default_rng(int(seed))
    patterns: list[bytes] = []
    seen: set[bytes] = set()
    for corner in (np.zeros(n, dtype=np.uint8), np.ones(n, dtype=np.uint8)):
        key = corner.tobytes()
        if len(patterns) < max_vertices and key not in seen:
            seen.add(key)
            patterns.append(key)
    draws = 0
    while len(patterns) < max_vertices:
        # total > max_vertices distinct patterns exist, so this terminates; each batch is small
        batch = rng.integers(0, 2, size=(max(16, 2 * (max_vertices - len(patterns))), n),
                             dtype=np.uint8)
        draws += 1
        for row in batch:
            key = row.tobytes()
            if key not in seen:
                seen.add(key)
                patterns.append(key)
                if len(patterns) == max_vertices:
                    break
        if draws > 10_000:  # pragma: no cover - would need an astronomically unlucky stream
            raise RuntimeError("vertex sampling did not find enough distinct sign patterns")
    bits = np.frombuffer(b"".join(patterns), dtype=np.uint8).reshape(len(patterns), n) \
        if patterns else np.zeros((0, n), dtype=np.uint8)
    X = np.where(bits == 1, hi, lo)
    return X, {"total": total, "simulated": int(X.shape[0]), "sampled": True, "seed": int(seed)}
