"""What one cell computes, in a worker: :func:`run_cell` (a module-level function, so every engine
can ship it by reference; its argument is plain data: the resolved config and the cell's hash).

``only`` selects the computation: ``"certify"`` (the full pipeline, the certificate is stored),
``"bound"`` (the rigorous bound on rho and k*, as ``rctc bound``), ``"lmi"`` (certified inertia
bounds and decay rates, as ``rctc lmi``) or ``"validate"`` (Monte-Carlo evidence,
:mod:`rctc.sweep.montecarlo`, shards run one after the other inside the cell).  The record
returned has only deterministic fields (no wall time: that goes to ``timing``), so the same cell
gives the same record on any engine and any machine.
"""
from __future__ import annotations

import math
import time
import traceback
from typing import Any, Callable

import numpy as np

from rctc import jsonio
from rctc.bound.engine import bound_mismatch
from rctc.certificate.pipeline import EXIT_CODES, certify
from rctc.errors import ConfigError, InputError, NumericalError
from rctc.lmi.core import decay_rates, inertia_bounds
from rctc.problem.config import config_from_dict
from rctc.sweep import montecarlo as mc
from rctc.sweep.store import CELL_FORMAT

__all__ = ["run_cell", "MODES", "bound_numbers", "error_result"]

#: exit code of a cell whose validation found no counterexample (evidence only: never 0)
_EXIT_EVIDENCE = 4


def _per_joint(prefix: str, values) -> list[tuple[str, Any]]:
    return [(f"{prefix}_{i + 1}", None if v is None else float(v)) for i, v in enumerate(values)]


def _bound_columns(status: str, ups, lows, k_given, k_scalar, work_used) -> list[tuple[str, Any]]:
    ups, lows, k_given = (np.asarray(x, float) for x in (ups, lows, k_given))
    gaps = [(u - lo) / lo if lo > 0 else None for u, lo in zip(ups, lows, strict=True)]
    margins = [(k - u) / u if u > 0 else None for k, u in zip(k_given, ups, strict=True)]
    return ([("status", status), ("k_scalar_star", float(k_scalar))] + _per_joint("k_star", ups)
            + _per_joint("k_lower", lows) + _per_joint("gap", gaps) + _per_joint("k_given", k_given)
            + _per_joint("margin_rel", margins) + [("work_used", int(work_used))])


def _work_used(stats: dict) -> int:
    return max(int(o["work_used"]) for o in stats["objectives"].values())


def _bound(cfg, opts: dict):
    b = cfg.bound
    return bound_mismatch(cfg.problem, rel_gap=b["rel_gap"], work_budget=int(b["work_budget"]),
                          time_limit=float(b["time_limit"]), rng=np.random.default_rng(b["seed"]))


def _mode_bound(cfg, opts: dict) -> tuple[list, dict, int]:
    res = _bound(cfg, opts)
    cols = _bound_columns(res.status, res.k_required, [j.lower for j in res.per_joint], res.k_given,
                          res.k_scalar_required, _work_used(res.stats))
    d = res.to_dict(include_partition=True)
    d.pop("stats", None)   # wall times: not in the stored result
    return cols, {"bound.json": jsonio.dumps(d)}, EXIT_CODES[res.status]


def _mode_certify(cfg, opts: dict) -> tuple[list, dict, int]:
    cert = certify(cfg, workers=1)
    d = cert.data
    rho = d.get("rho") or {}
    lows = [j["lower"] for j in rho.get("per_joint", [])] or [None] * len(d["k_given"])
    ups = d["k_required"]
    if any(u is None for u in ups):
        cols = [("status", cert.verdict)] + _per_joint("k_given", d["k_given"])
    else:
        used = max(int(o["work_used"]) for o in d["unverified"]["bound"]["stats"]["objectives"].values())
        cols = _bound_columns(cert.verdict, ups, lows, d["k_given"], d["k_scalar_required"], used)
    cols += [(f"step_{k}", v["status"]) for k, v in sorted(d["steps"].items())]
    return cols, {"certificate.json": cert.to_json()}, EXIT_CODES[cert.verdict]


def _mode_lmi(cfg, opts: dict) -> tuple[list, dict, int]:
    problem = cfg.problem
    ib = inertia_bounds(problem.manipulator, problem.box)
    ib0 = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    b = _bound(cfg, opts)
    dec = decay_rates(problem, rho_bound=b, inertia_true=ib, inertia_nominal=ib0)
    inertia_ok = ib.status == "certified" and ib0.status == "certified"
    status = dec.status if inertia_ok else "not_certified"
    dd = dec.to_dict()
    cols = [("status", status), ("inertia", ib.status), ("mu_min", float(ib.mu_min)),
            ("mu_max", float(ib.mu_max)), ("mu0_min", float(ib0.mu_min)), ("mu0_max", float(ib0.mu_max)),
            ("decay", dec.status), ("rate_V", _finite(dd.get("rate_V"))),
            ("reaching_time", _finite(dd.get("reaching_time")))]
    out = {"inertia_true": ib.to_dict(), "inertia_nominal": ib0.to_dict(), "decay": dd}
    code = {"certified": 0, "inconclusive": 4}.get(status, 1)
    return cols, {"lmi.json": jsonio.dumps(_plain_finite(out))}, code


def bound_numbers(cfg) -> dict:
    """The rigorous numbers a validation compares its runs with: ``U_i`` (the bound's
    ``k_required``), the tube and the certified ``mu_min`` (or None), and the bound's status."""
    problem = cfg.problem
    ib = inertia_bounds(problem.manipulator, problem.box)
    inert = (float(ib.mu_min), float(ib.mu_max)) if ib.status == "certified" else None
    b = cfg.bound
    res = bound_mismatch(problem, rel_gap=b["rel_gap"], work_budget=int(b["work_budget"]),
                         time_limit=float(b["time_limit"]), inertia=inert,
                         rng=np.random.default_rng(b["seed"]))
    return {"status": res.status, "upper": [float(x) for x in res.k_required],
            "lower": [float(j.lower) for j in res.per_joint],
            "e_max": [float(x) for x in res.tube.e_max], "de_max": [float(x) for x in res.tube.de_max],
            "mu_min": inert[0] if inert else None}


def _mode_validate(cfg, opts: dict) -> tuple[list, dict, int]:
    bound = bound_numbers(cfg)
    tasks = mc.shard_tasks(cfg.resolved, bound, samples=int(opts["samples"]),
                           shard_size=int(opts["shard_size"]), seed=int(opts["seed"]))
    merged = mc.merge_shards([mc.run_shard(t) for t in tasks])
    verdict = mc.outcome(merged)
    rat = mc.ratios(merged, bound)
    n = len(bound["upper"])
    cols = ([("status", verdict), ("bound_status", bound["status"]), ("runs", merged["runs"]),
             ("diverged", merged["diverged"]), ("sliding_lost", merged["sliding_lost"]),
             ("rho_above_bound", merged["rho_above_bound"])] + _per_joint("k_star", bound["upper"])
            + _per_joint("max_abs_rho", merged["max_abs_rho"] or [None] * n)
            + _per_joint("rho_over_upper", rat["rho_over_upper"] or [None] * n)
            + _per_joint("max_abs_S", merged["max_abs_S"] or [None] * n))
    out = {"note": mc.EVIDENCE_NOTE, "outcome": verdict, "bound": bound, "merged": merged, "ratios": rat,
           "options": opts}
    return cols, {"validate.json": jsonio.dumps(out)}, 1 if verdict != "no_counterexample" else _EXIT_EVIDENCE


def _finite(x):
    return float(x) if isinstance(x, (int, float)) and math.isfinite(x) else None


def _plain_finite(x):
    """Plain JSON data with non-finite floats as None (inf reaching times, for example)."""
    if isinstance(x, dict):
        return {str(k): _plain_finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain_finite(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain_finite(x.tolist())
    if isinstance(x, (float, np.floating)):
        return _finite(float(x))
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


#: ``only`` -> the computation: ``fn(cfg, options) -> (columns, files, exit code)``
MODES: dict[str, Callable] = {"certify": _mode_certify, "bound": _mode_bound, "lmi": _mode_lmi,
                              "validate": _mode_validate}


def _record(task: dict, status: str, exit_code: int, columns: list, error: str | None) -> dict:
    return {"format": CELL_FORMAT, "hash": task["hash"], "only": task["only"], "options": task["options"],
            "status": status, "exit_code": int(exit_code), "columns": [[k, v] for k, v in columns],
            "error": error}


def error_result(task: dict, status: str, message: str) -> dict:
    """The result of a cell that could not be computed (``status``: ``invalid``,
    ``numerical_failure``, ``error``); not stored, so a re-run tries it again."""
    code = {"invalid": 2, "numerical_failure": 3}.get(status, 3)
    rec = _record(task, status, code, [("status", status)], " ".join(str(message).split()))
    return {"index": task["index"], "hash": task["hash"], "record": rec, "files": {}, "store": False,
            "seconds": 0.0}


def run_cell(task: dict) -> dict:
    """Compute one cell.  ``task``: ``{"index", "hash", "only", "options", "resolved"}``.

    Returns ``{"index", "hash", "record", "files", "store", "seconds"}``; a bad config or a
    numerical failure is a result (``record["status"]``), never an exception, so the sweep goes
    on.
    """
    t0 = time.perf_counter()
    try:
        cfg = config_from_dict(task["resolved"])
        if cfg.input_hash != jsonio.sha256_of(task["resolved"]):
            raise NumericalError("the resolved config does not resolve to itself (please report)")
        cols, files, code = MODES[task["only"]](cfg, task["options"])
    except ConfigError as exc:
        return error_result(task, "invalid", "; ".join(str(p) for p in exc.problems))
    except InputError as exc:
        return error_result(task, "invalid", str(exc))
    except NumericalError as exc:
        return error_result(task, "numerical_failure", str(exc))
    except Exception as exc:  # noqa: BLE001 - a broken cell is recorded, the sweep goes on
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return error_result(task, "error", f"{tb} (please report)")
    files = dict(files)
    files["config.json"] = jsonio.dumps(task["resolved"])
    status = dict(cols)["status"]
    return {"index": task["index"], "hash": task["hash"], "record": _record(task, status, code, cols, None),
            "files": files, "store": True, "seconds": round(time.perf_counter() - t0, 3)}
