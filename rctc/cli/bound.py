"""``rctc bound [CONFIG] [--json FILE]``: the certified bound on the mismatch rho and the gain k.

Exit 0 certified (``k_i >= U_i``), 1 not certified (a witness proves ``k_i < |rho_i|``),
4 inconclusive (the work budget ran out with ``L_i <= k_i < U_i``); 2 bad input, 3 numerical
failure or the ``--time-limit`` abort.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from rctc import jsonio
from rctc import progress as _progress
from rctc.bound import bound_mismatch
from rctc.bound.parallel import check_workers
from rctc.budgets import DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET
from rctc.cli._common import VERDICT_EXIT, emit
from rctc.errors import InputError
from rctc.numfmt import vector
from rctc.problem.config import load_config
from rctc.problem.core import Gains, Problem

#: the ``[bound]`` keys of a config the command reads
_BOUND_KEYS = ("rel_gap", "work_budget", "time_limit", "seed")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc bound``."""
    parser.add_argument("config", nargs="?", default=None,
                        help="TOML config (default: the paper's setup, Section 5)")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the full result (with the partition) as JSON ('-' for stdout)")
    parser.add_argument("--rel-gap", type=float, default=None, help="target relative gap (default 0.01)")
    parser.add_argument("--work-budget", type=int, default=None, metavar="N",
                        help=f"box evaluations per objective (default {DEFAULT_WORK_BUDGET}; "
                             "deterministic: the verdict does not depend on the machine)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help=f"outer wall-time abort in seconds, exit 3 (default {DEFAULT_TIME_LIMIT:g})")
    parser.add_argument("--k", type=float, default=None, help="override the robust gain k (scalar)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="processes for the independent objectives (joints, 2-norm; default: the "
                             "config's bound.workers, else 1); the result is the same for every N")
    parser.add_argument("--progress", action="store_true", default=None,
                        help="show progress on stderr even when it is not a terminal "
                             "(default: on a terminal only; RCTC_PROGRESS=1/0 also sets it)")
    parser.add_argument("--time-budget", dest="removed_time_budget", default=None, help=argparse.SUPPRESS)


def _load(args) -> tuple[Problem, dict]:
    """The problem and the bound settings: defaults < the config's ``[bound]`` < the options."""
    settings = {"rel_gap": 0.01, "work_budget": DEFAULT_WORK_BUDGET, "time_limit": DEFAULT_TIME_LIMIT,
                "seed": None, "workers": 1}
    if args.config is None:
        problem = Problem.paper()
    else:
        cfg = load_config(args.config)
        b = getattr(cfg, "bound", None) or {}
        for k in _BOUND_KEYS:
            if k in b and b[k] is not None:
                settings[k] = b[k]
        problem = cfg.problem
        settings["workers"] = cfg.execution.get("workers", 1)
    if getattr(args, "workers", None) is not None:
        settings["workers"] = check_workers(args.workers, "--workers")
    for k in ("rel_gap", "work_budget", "time_limit"):
        if getattr(args, k, None) is not None:
            settings[k] = getattr(args, k)
    if getattr(args, "k", None) is not None:
        problem = problem.with_gains(Gains(problem.gains.kp, problem.gains.kv, args.k))
    return problem, settings


def _summary(problem: Problem, res) -> list[str]:
    """The human-readable summary lines of a :class:`~rctc.bound.BoundResult`."""
    lines = [f"rctc bound: {problem.name}: {res.status}", res.message]
    for i, jb in enumerate(res.per_joint):
        gap = f"{100 * jb.gap:.3f} %" if math.isfinite(jb.gap) else "undefined (L = 0)"
        lines.append(f"  joint {i + 1}: {jb.lower:.6f} <= sup|rho_{i + 1}| <= {jb.upper:.6f}"
                     f"  (gap {gap})")
    lines.append(f"  ||rho||_inf: [{res.inf_norm.lower:.6f}, {res.inf_norm.upper:.6f}]   "
                 f"||rho||_2: [{res.two_norm.lower:.6f}, {res.two_norm.upper:.6f}]")
    used = max(o["work_used"] for o in res.stats["objectives"].values())
    lines.append(f"  certified k_i <= {vector(res.k_required)} suffices; scalar k <= "
                 f"{res.k_scalar_required:.6f}; work {used} of {res.stats['work_budget']} box "
                 f"evaluations per objective; time {res.stats['total_seconds']} s")
    lines += [f"  reason: {r}" for r in res.reasons]
    return lines


def run(args) -> int:
    """``rctc bound``: print a summary, write JSON; exit 0 certified, 1 not certified (provably),
    4 inconclusive (the work budget ran out with L_i <= k_i < U_i)."""
    if getattr(args, "removed_time_budget", None) is not None:
        raise InputError("--time-budget", "no such option (removed: budgets are counted in work units)",
                         args.removed_time_budget,
                         "use --work-budget N (box evaluations per objective, deterministic) and "
                         "--time-limit S (outer abort, exit 3)")
    problem, settings = _load(args)
    rng = None if settings["seed"] is None else np.random.default_rng(int(settings["seed"]))
    with _progress.using(_progress.reporter(getattr(args, "progress", None))):
        res = bound_mismatch(problem, rel_gap=settings["rel_gap"], work_budget=settings["work_budget"],
                             time_limit=settings["time_limit"], rng=rng, workers=settings["workers"])
    # with --json - the JSON owns stdout; the summary goes to stderr
    print("\n".join(_summary(problem, res)), file=sys.stderr if args.json_path == "-" else sys.stdout)
    if args.json_path:
        emit("--json", args.json_path, jsonio.dumps(res.to_dict()))
    return VERDICT_EXIT[res.status]
