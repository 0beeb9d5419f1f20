"""Monte-Carlo validation at scale (``rctc validate``): sharded closed-loop runs, merged exactly.

**Evidence, never proof.**  Every number here is a maximum over *sampled* runs, i.e. a lower
bound on the true supremum; a run that diverges, loses sliding or shows ``|rho_i| > U_i (1 +
rho_tolerance)`` inside the tube refutes the certificate, runs that pass prove nothing.  The
outcome is therefore ``"refuted"`` (some run contradicts the rigorous bound), ``"control_failed"``
(some run diverged or lost sliding: the gains do not work on that sample) or
``"no_counterexample"`` -- never ``certified`` (``rctc validate`` exits 1 or 4, never 0).

Sharding: ``samples`` runs are cut into shards of ``shard_size`` (the last one smaller); shard
``j`` draws its parameter sets (uniform on the box) and initial errors (uniform on the initial
set) from its own generator ``default_rng(SeedSequence(seed).spawn(n_shards)[j])``.  The plan
depends only on ``(samples, shard_size, seed)``, never on the number of workers or on which
worker runs which shard; the merge (:func:`merge_shards`) sums counts and takes maxima in shard
order, with ties broken by ``(shard, run)``, so the statistics are exactly the same on any
engine.  A worker receives only the resolved config, its shard's size and seed and the numbers
of the rigorous bound (``U_i`` and the tube).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from rctc.errors import InputError
from rctc.problem.config import config_from_dict
from rctc.sim.closed_loop import Disturbance, default_s_tolerance, simulate

__all__ = ["shard_tasks", "run_shard", "merge_shards", "outcome", "EVIDENCE_NOTE", "MAX_SAMPLES"]

MAX_SAMPLES = 10 ** 9
EVIDENCE_NOTE = ("evidence only: maxima over sampled runs are LOWER bounds on the true suprema; "
                 "a pass proves nothing, a failure refutes; not a certificate")
#: per-joint maxima merged across shards
_MAXIMA = ("max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail", "max_abs_rho", "peak_tau")
_COUNTS = ("runs", "diverged", "sliding_lost", "in_tube", "rho_above_bound")


def shard_tasks(resolved: dict, bound: dict, *, samples: int, shard_size: int, seed: int) -> list[dict]:
    """The shard tasks of a validation (see the module docstring).

    ``bound`` holds the rigorous numbers the runs are compared with: ``upper`` (``U_i``),
    ``e_max``, ``de_max`` (the tube) and ``mu_min`` (certified, or None).
    """
    for name, v, lo in (("--samples", samples, 1), ("--shard-size", shard_size, 1), ("--seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo or v > MAX_SAMPLES:
            raise InputError(name, f"an integer in [{lo}, {MAX_SAMPLES}]", v)
    n_shards = -(-samples // shard_size)
    children = np.random.SeedSequence(seed).spawn(n_shards)
    return [{"kind": "validate-shard", "shard": j, "size": min(shard_size, samples - j * shard_size),
             "seed": children[j], "resolved": resolved, "bound": bound} for j in range(n_shards)]


def _disturbance(kind: str, d: np.ndarray):
    if kind == "none" or not np.any(d > 0):
        return None
    if kind == "worst_case":
        return Disturbance.worst_case(d)
    return Disturbance.function(lambda t: np.sin(np.asarray(t, float))[..., None] * d, "d_i sin(t)")


def run_shard(task: dict) -> dict:
    """Simulate one shard (in a worker): its statistics (:func:`merge_shards` merges them)."""
    cfg = config_from_dict(task["resolved"])
    problem, sim = cfg.problem, cfg.simulation
    n, box = problem.n, problem.box
    rng = np.random.default_rng(task["seed"])
    m = int(task["size"])
    thetas = box.full(box.sample(rng, m))
    e0 = rng.uniform(-1.0, 1.0, (m, n)) * np.asarray(problem.e0, float)
    de0 = rng.uniform(-1.0, 1.0, (m, n)) * np.asarray(problem.de0, float)
    bd = task["bound"]
    k = problem.gains.k_vector(n)
    if sim["s_tolerance"] == "auto":
        s_tol = default_s_tolerance(sim["dt"], k, bd["mu_min"]) if bd.get("mu_min") else None
    else:
        s_tol = np.full(n, float(sim["s_tolerance"]))
    t0 = float(problem.trajectory.t_range[0])
    res = simulate(problem, None, thetas, t_final=t0 + float(sim["t_final"]), dt=sim["dt"],
                   disturbance=_disturbance(sim["disturbance"], np.asarray(problem.disturbance_bound, float)),
                   e0=e0, de0=de0, record=False, s_tol=s_tol, control_update=sim["control_update"], t0=t0)
    return _shard_stats(task, res, thetas, float(sim["rho_tolerance"]))


def _shard_stats(task: dict, res, thetas: np.ndarray, tol: float) -> dict:
    bd = task["bound"]
    U = np.asarray(bd["upper"], float)
    ok = np.asarray(res.status) == "ok"
    tail = np.asarray(res.max_abs_S_tail, float)
    kept = np.all(tail <= np.asarray(res.s_tol, float), axis=1) & ok
    in_tube = ok & np.all(np.asarray(res.max_abs_e) <= np.asarray(bd["e_max"]), axis=1) \
        & np.all(np.asarray(res.max_abs_de) <= np.asarray(bd["de_max"]), axis=1)
    ratio = np.max(np.asarray(res.max_abs_rho, float) / U, axis=1)
    out: dict[str, Any] = {"shard": int(task["shard"]), "runs": int(len(ok)), "diverged": int(np.sum(~ok)),
                           "sliding_lost": int(np.sum(ok & ~kept)), "in_tube": int(np.sum(in_tube)),
                           "rho_above_bound": int(np.sum(in_tube & (ratio > 1 + tol)))}
    for key in _MAXIMA:
        a = np.asarray(getattr(res, key), float)[ok]
        out[key] = a.max(axis=0).tolist() if len(a) else None
    worst = None
    if np.any(in_tube):
        idx = np.nonzero(in_tube)[0]
        b = int(idx[np.argmax(ratio[idx])])   # argmax: the first of equal maxima
        worst = {"ratio": float(ratio[b]), "shard": int(task["shard"]), "run": b,
                 "theta": thetas[b].tolist()}
    out["worst_rho_over_upper"] = worst
    return out


def merge_shards(shards: list[dict]) -> dict:
    """Merge shard statistics exactly: counts summed, maxima taken, in shard order (ties: the
    earliest shard and run), whatever the order the shards finished in."""
    shards = sorted(shards, key=lambda s: s["shard"])
    idx = [s["shard"] for s in shards]
    if idx != list(range(len(shards))):
        raise InputError("shards", "every shard exactly once", idx)
    out: dict[str, Any] = {k: sum(int(s[k]) for s in shards) for k in _COUNTS}
    out["shards"] = len(shards)
    for key in _MAXIMA:
        vals = [np.asarray(s[key], float) for s in shards if s[key] is not None]
        out[key] = np.max(np.stack(vals), axis=0).tolist() if vals else None
    worst = None
    for s in shards:
        w = s["worst_rho_over_upper"]
        if w is not None and (worst is None or w["ratio"] > worst["ratio"]):
            worst = w
    out["worst_rho_over_upper"] = worst
    return out


def outcome(merged: dict) -> str:
    """``"refuted"`` | ``"control_failed"`` | ``"no_counterexample"`` (module docstring)."""
    if merged["rho_above_bound"]:
        return "refuted"
    if merged["diverged"] or merged["sliding_lost"]:
        return "control_failed"
    return "no_counterexample"


def ratios(merged: dict, bound: dict) -> dict:
    """Observed over certified, per joint: ``max|rho_i| / U_i``, ``max|e_i| / E_i``,
    ``max|de_i| / dE_i`` (sampled maxima: lower bounds of the true ratios)."""
    def r(key, ref):
        if merged[key] is None:
            return None
        return [float(a) / float(b) if b > 0 else (0.0 if a == 0 else None)
                for a, b in zip(merged[key], ref, strict=True)]
    return {"rho_over_upper": r("max_abs_rho", bound["upper"]), "e_over_tube": r("max_abs_e", bound["e_max"]),
            "de_over_tube": r("max_abs_de", bound["de_max"])}
