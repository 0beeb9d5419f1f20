"""``rctc certify [CONFIG] [--json FILE] [--out DIR]``: certify gains for a configuration.

Exit 0 certified, 1 not certified, 4 inconclusive, 2 bad input, 3 numerical failure (the epilog
of ``--help`` says what each means).
"""
from __future__ import annotations

import argparse
import sys
import time

from rctc import progress as _progress
from rctc.bound.parallel import check_workers
from rctc.certificate.pipeline import EXIT_CODES, certify, write_outputs
from rctc.cli._common import check_writable
from rctc.errors import InputError
from rctc.problem.config import example_names, load_config, paper_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc certify``."""
    parser.add_argument("config", nargs="?", default=None, metavar="CONFIG",
                        help="TOML config or the name of a shipped example ("
                             + ", ".join(example_names()) + "); default: the paper's setup")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the certificate JSON to FILE ('-' for stdout)")
    parser.add_argument("--out", dest="out_dir", default=None, metavar="DIR",
                        help="write certificate.json, report.html, report.md and plots/ into DIR")
    parser.add_argument("--quiet", action="store_true", help="no progress display and no summary")
    parser.add_argument("--progress", action="store_true", default=None,
                        help="show progress on stderr even when it is not a terminal "
                             "(default: on a terminal only; RCTC_PROGRESS=1/0 also sets it)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="processes for the bound's independent objectives (default: the "
                             "config's bound.workers, else 1); the certificate is the same for every N")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value before validation (TOML syntax; repeatable), "
                             "e.g. --set gains.k=440.0 --set 'gains.k=[440.0, 81.0]' "
                             "--set bound.work_budget=2000000")
    parser.epilog = ("exit codes: 0 certified, 1 not certified (the condition provably fails: some "
                     "k_i below an attained |rho_i|, or a step failed), 4 inconclusive (the bound's "
                     "work budget ran out with L_i <= k_i < U_i: raise bound.work_budget), 2 bad "
                     "input (one line on stderr naming the field; nothing written), 3 numerical "
                     "failure (incl. the bound.time_limit abort)")


class TTYProgress:
    """Minimal progress lines on stderr: ``[2/4] inertia ... done (1.4 s)``.

    The durations are display only: nothing is decided on the clock.
    """

    def __init__(self, stream=None, live=None):
        self.stream = stream or sys.stderr
        self.t0 = None
        self.live = live   # an rctc.progress reporter: the step lines are printed through it

    def __call__(self, step: str, index: int, total: int, state: str, message: str = "") -> None:
        if self.live is not None:   # the step's live line, then one permanent line when it ends
            if state == "start":
                self.t0 = time.perf_counter()
                self.live.update(f"[{index}/{total}] {step} ...", force=True)
            else:
                dt = time.perf_counter() - (self.t0 or time.perf_counter())
                self.live.message(f"[{index}/{total}] {step} ... {state} ({dt:.1f} s)"
                                  f"{': ' + message if message else ''}")
            return
        if state == "start":
            self.t0 = time.perf_counter()
            self.stream.write(f"[{index}/{total}] {step} ...")
        else:
            dt = time.perf_counter() - (self.t0 or time.perf_counter())
            self.stream.write(f" {state} ({dt:.1f} s){': ' + message if message else ''}\n")
        self.stream.flush()


def run(args) -> int:
    """``rctc certify``: exit 0 certified, 1 not certified, 4 inconclusive (2 bad input, 3 numerical
    failure)."""
    ov = list(getattr(args, "overrides", None) or [])
    cfg = paper_config(overrides=ov) if args.config is None else load_config(args.config, overrides=ov)
    quiet = bool(getattr(args, "quiet", False))
    live = _progress.reporter(False if quiet else getattr(args, "progress", None))
    progress = TTYProgress(live=live) if live.active else None
    workers = getattr(args, "workers", None)
    if workers is not None:
        check_workers(workers, "--workers")
    for opt, path in (("--json", args.json_path), ("--out", args.out_dir)):
        if path and path != "-":
            check_writable(opt, path, is_dir=opt == "--out")
    with _progress.using(live):
        cert = certify(cfg, progress=progress, workers=workers)
    # outputs only at the end, each atomically
    try:
        if args.json_path == "-":
            sys.stdout.write(cert.to_json())
        elif args.json_path:
            cert.write(args.json_path)
        if args.out_dir:
            write_outputs(cert, args.out_dir)
    except OSError as err:
        raise InputError("--json/--out", "a writable output path",
                         f"{err.filename} ({err.strerror})") from None
    if not quiet and args.json_path != "-":
        lines = cert.summary_lines()
        written = [p for p in (args.json_path, args.out_dir) if p]
        if written:
            lines.append(f"  wrote: {', '.join(written)}")
        print("\n".join(lines))
    return EXIT_CODES[cert.verdict]
