"""``rctc sweep CONFIG --grid KEY=V1,V2,... [--random KEY=LO:HI --samples N --seed S]``.

Every cell is a full certify (or ``--only bound | lmi | validate``) of the config with the cell's
overrides; results go to a content-addressed store (``--results DIR``, default ``results``) and a
re-run skips the cells already there.  Engines: joblib on local processes (default, 2 workers),
``--engine serial``, or Dask distributed (``--scheduler tcp://HOST:PORT`` / ``--dask-local N``),
all with the same summary, byte for byte.  Outputs in ``--out DIR`` (default: the results
directory): ``summary.csv``, ``summary.json``, ``timings.csv`` (wall seconds, display only) and
``plots/`` (``--no-plots`` to skip); ``--json FILE`` ('-' for stdout) writes the JSON summary for
CI.

Exit codes: 0 every cell has a verdict (whatever it is: see the summary), 1 some cell could not
be computed (invalid config, numerical failure, a lost worker: its error is in the summary), 2 bad
input (bad options, an unreachable scheduler: one line), 130 interrupted (finished cells are
stored).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rctc import progress as _progress
from rctc.cli._common import EXIT_FAIL, EXIT_OK, emit, write_file
from rctc.sweep.engines import DEFAULT_WORKERS, make_engine
from rctc.sweep.run import execute_sweep, load_base, spec_from
from rctc.sweep.store import Store
from rctc.sweep.summary import counts, timings_csv, to_csv, to_json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc sweep``."""
    parser.add_argument("config", nargs="?", default="paper", metavar="CONFIG",
                        help="TOML config or a shipped example name (default: paper); an "
                        "optional [sweep] table (grid = {key = [values]}, random = {key = [lo, hi]}, "
                        "samples, seed, only) gives the axes")
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="a grid axis: TOML values of a dotted config key (repeatable; the first "
                             "axis varies slowest), e.g. --grid model.parameters.m2=1.0,2.0,3.0")
    parser.add_argument("--random", action="append", default=[], metavar="KEY=LO:HI",
                        help="a random axis: uniform on [LO, HI] (repeatable; with --samples)")
    parser.add_argument("--samples", type=int, default=None, metavar="N", help="random cells per grid cell")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="seed of the random cells (numpy SeedSequence(S).spawn; default 0)")
    parser.add_argument("--only", choices=("certify", "bound", "lmi", "validate"), default=None,
                        help="what each cell computes (default: certify, the full pipeline)")
    parser.add_argument("--validate-samples", type=int, default=None, metavar="N",
                        help="with --only validate: Monte-Carlo runs per cell (default 1000)")
    parser.add_argument("--shard-size", type=int, default=None, metavar="M",
                        help="with --only validate: runs per shard (default 1000)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value in every cell (as rctc certify --set)")
    parser.add_argument("--results", default="results", metavar="DIR",
                        help="content-addressed results store (default ./results)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="summary.csv, summary.json, timings.csv and plots/ (default: --results)")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="also write the JSON summary to FILE ('-' for stdout)")
    parser.add_argument("--no-plots", action="store_true", help="do not draw plots/")
    parser.add_argument("--engine", choices=("joblib", "serial"), default="joblib",
                        help="local engine (default joblib: loky processes)")
    parser.add_argument("--workers", type=int, default=DEFAULT_WORKERS, metavar="N",
                        help=f"joblib worker processes (default {DEFAULT_WORKERS})")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="run on an existing Dask distributed scheduler")
    parser.add_argument("--dask-local", type=int, default=None, metavar="N",
                        help="run on a new loopback Dask LocalCluster of N worker processes")
    parser.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                        help="seconds to reach the Dask scheduler (default 10)")
    parser.add_argument("--progress", action="store_true", default=None,
                        help="progress on stderr even when it is not a terminal")
    parser.add_argument("--quiet", action="store_true", help="no progress and no summary lines")


def run(args) -> int:
    """``rctc sweep``; exit codes in the module docstring."""
    base, table = load_base(args.config)
    spec = spec_from(args.config, table, grid=args.grid, random=args.random, samples=args.samples,
                     seed=args.seed, only=args.only, set_args=args.overrides,
                     validate_samples=args.validate_samples, shard_size=args.shard_size)
    store = Store(args.results)
    out = Path(args.out) if args.out else Path(args.results)
    engine = make_engine(engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                         dask_local=args.dask_local, timeout=args.connect_timeout)
    live = _progress.reporter(False if args.quiet else args.progress)
    try:
        store.clean()
        with _progress.using(live):
            result = execute_sweep(spec, base, store, engine)
    finally:
        engine.close()
    write_file("--out", out / "summary.csv", to_csv(result))
    write_file("--out", out / "summary.json", to_json(result) + "\n")
    write_file("--out", out / "timings.csv", timings_csv(result))
    plots = [] if args.no_plots else _plots(result, out / "plots")
    if args.json_path:
        emit("--json", args.json_path, to_json(result))
    if not args.quiet:
        stream = sys.stderr if args.json_path == "-" else sys.stdout
        c = ", ".join(f"{k} {v}" for k, v in counts(result).items())
        print(f"rctc sweep: {len(result.rows)} cells ({c}); {result.computed} computed on {engine.name}, "
              f"{result.reused} from {store.root}", file=stream)
        print(f"  wrote: {out / 'summary.csv'}, {out / 'summary.json'}"
              + (f", {len(plots)} plot(s) in {out / 'plots'}" if plots else ""), file=stream)
        if spec.only == "validate":
            print("  validate cells are evidence (sampled maxima are lower bounds), never certificates",
                  file=stream)
    return EXIT_FAIL if result.failed else EXIT_OK


def _plots(result, where: Path) -> list:
    from rctc.sweep.plots import write_plots  # local: matplotlib costs ~0.5 s to import
    return write_plots(result, where)
