"""``rctc validate CONFIG --samples N``: Monte-Carlo evidence for a config (never a certificate).

``N`` closed-loop runs at parameter sets drawn uniformly from the box (and initial errors from
the initial set) are cut into shards (``--shard-size``, seeds from ``SeedSequence(--seed).spawn``)
and run on the engine's workers (joblib by default, ``--engine serial``, or Dask with
``--scheduler`` / ``--dask-local``); the statistics (max ``|S|``, ``|e|``, ``|tau|``, ``|rho|``,
observed/certified ratios) are merged exactly, so every engine gives the same numbers.

Exit codes: 1 a run refutes something (``|rho_i| > U_i (1 + rho_tolerance)`` inside the tube:
the rigorous bound is contradicted; or a run diverged / lost sliding: the gains fail there),
4 no counterexample found (evidence only: sampled maxima are lower bounds; never exit 0),
2 bad input, 3 numerical failure.
"""
from __future__ import annotations

import argparse
import sys

from rctc import jsonio
from rctc import progress as _progress
from rctc.cli._common import EXIT_FAIL, EXIT_INCONCLUSIVE, emit
from rctc.numfmt import vector
from rctc.problem.config import load_config
from rctc.sweep.engines import DEFAULT_WORKERS, make_engine
from rctc.sweep.validation import validate


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc validate``."""
    parser.add_argument("config", nargs="?", default="paper", metavar="CONFIG",
                        help="TOML config or a shipped example name (default: paper, the paper's setup)")
    parser.add_argument("--samples", type=int, default=10000, metavar="N",
                        help="closed-loop runs (default 10000)")
    parser.add_argument("--shard-size", type=int, default=1000, metavar="M",
                        help="runs per shard, the unit of work of a worker (default 1000)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="SeedSequence seed (default 0)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (as rctc certify --set)")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the merged statistics as JSON ('-' for stdout)")
    parser.add_argument("--engine", choices=("joblib", "serial"), default="joblib")
    parser.add_argument("--workers", type=int, default=DEFAULT_WORKERS, metavar="N",
                        help=f"joblib worker processes (default {DEFAULT_WORKERS})")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT")
    parser.add_argument("--dask-local", type=int, default=None, metavar="N")
    parser.add_argument("--connect-timeout", type=float, default=10.0, metavar="S")
    parser.add_argument("--progress", action="store_true", default=None)
    parser.add_argument("--quiet", action="store_true")


def _lines(cfg, out: dict) -> list[str]:
    m, b, r = out["merged"], out["bound"], out["ratios"]
    lines = [f"rctc validate: {cfg.problem.name}: {out['outcome']} "
             f"({m['runs']} sampled runs in {out['plan']['shards']} shards) -- EVIDENCE, not a certificate",
             f"  {out['note']}",
             f"  rigorous bound ({b['status']}): U = {vector(b['upper'])} N m",
             f"  diverged {m['diverged']}, sliding lost {m['sliding_lost']}, in tube {m['in_tube']}, "
             f"|rho| above U(1+tol) in tube {m['rho_above_bound']}"]
    for key, label in (("max_abs_rho", "max |rho| (sampled, <= sup)"), ("max_abs_S", "max |S|"),
                       ("max_abs_e", "max |e| [rad]"), ("peak_tau", "max |tau| [N m]")):
        if m[key] is not None:
            lines.append(f"  {label}: {vector(m[key])}")
    if r["rho_over_upper"] is not None:
        lines.append(f"  observed/certified max|rho_i|/U_i: {vector(r['rho_over_upper'])}; "
                     f"max|e_i|/E_i: {vector(r['e_over_tube'])}")
    return lines


def run(args) -> int:
    """``rctc validate``: exit 1 refuted / control failed, 4 no counterexample (never 0)."""
    cfg = load_config(args.config, overrides=list(args.overrides))
    engine = make_engine(engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                         dask_local=args.dask_local, timeout=args.connect_timeout)
    try:
        with _progress.using(_progress.reporter(False if args.quiet else args.progress)):
            out = validate(cfg, engine, samples=args.samples, shard_size=args.shard_size, seed=args.seed)
    finally:
        engine.close()
    if not args.quiet:
        print("\n".join(_lines(cfg, out)), file=sys.stderr if args.json_path == "-" else sys.stdout)
    if args.json_path:
        emit("--json", args.json_path, jsonio.dumps(out))
    return EXIT_INCONCLUSIVE if out["outcome"] == "no_counterexample" else EXIT_FAIL
