"""``rctc validate``: a Monte-Carlo validation of one config sharded over an engine's workers.

The rigorous numbers (``U_i``, the tube, the certified ``mu_min``) are computed once here; the
shards (:func:`rctc.sweep.montecarlo.shard_tasks`) run on the engine and their statistics are
merged exactly (:func:`rctc.sweep.montecarlo.merge_shards`), so the result is the same on every
engine and for every number of workers.  Evidence only (see :mod:`rctc.sweep.montecarlo`).
"""
from __future__ import annotations

from rctc import progress as _progress
from rctc.sweep import montecarlo as mc
from rctc.sweep.tasks import bound_numbers

__all__ = ["validate"]


def _lost(task: dict, exc: BaseException):
    raise RuntimeError(f"shard {task['shard']} was lost ({type(exc).__name__}: {exc})") from exc


def validate(cfg, engine, *, samples: int, shard_size: int = 1000, seed: int = 0) -> dict:
    """The merged statistics, the observed/certified ratios and the outcome of ``samples`` runs.

    Returns a JSON-ready dict: ``note`` (evidence only), ``outcome`` (``refuted`` |
    ``control_failed`` | ``no_counterexample``), ``bound`` (the rigorous numbers), ``merged``,
    ``ratios``, ``plan`` (samples, shard_size, seed, shards).
    """
    bound = bound_numbers(cfg)
    tasks = mc.shard_tasks(cfg.resolved, bound, samples=samples, shard_size=shard_size, seed=seed)
    rep = _progress.current()
    shards, runs = [], 0
    rep.update("validate: runs", 0, samples, f"{len(tasks)} shards on {engine.name}")
    for res in engine.map_unordered(mc.run_shard, tasks, _lost):
        shards.append(res)
        runs += res["runs"]
        rep.update("validate: runs", runs, samples, f"{len(shards)}/{len(tasks)} shards")
    rep.finish("validate: runs", f"{runs} runs in {len(tasks)} shards")
    merged = mc.merge_shards(shards)
    return {"note": mc.EVIDENCE_NOTE, "outcome": mc.outcome(merged), "bound": bound, "merged": merged,
            "ratios": mc.ratios(merged, bound),
            "plan": {"samples": samples, "shard_size": shard_size, "seed": seed, "shards": len(tasks)}}
