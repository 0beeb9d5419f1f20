"""``rctc reproduce``: re-run the paper's simulations (Tables 1-2, Figures 1-2) under each
interpretation of its under-specified setup and score them against the printed numbers.

Exit 0 (a reproduction is a measurement, not a verdict); bad input is exit 2.
"""
from __future__ import annotations

import argparse

import numpy as np

from rctc import jsonio
from rctc.cli._common import EXIT_OK, emit
from rctc.errors import InputError
from rctc.papers.ahmed_robust_ctc.reproduce import INTERPRETATIONS, plot_figures, reproduce_paper


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc reproduce``."""
    parser.add_argument("--json", metavar="FILE", help="write the result as JSON ('-' = stdout)")
    parser.add_argument("--dt", type=float, default=1e-4, help="RK4 step / sampling period [s]")
    parser.add_argument("--k", type=float, default=15.0, help="switching gain of the proposed law")
    parser.add_argument("--figures", metavar="DIR", help="write paper-fig1.png, paper-fig2.png")
    parser.add_argument("--interpretation", action="append", metavar="NAME",
                        help="run only these interpretations (repeatable); default all: "
                        + ", ".join(i.name for i in INTERPRETATIONS))


def _chosen(names: list[str] | None):
    """The interpretations named on the command line (``None``: all); an unknown name is bad input."""
    if not names:
        return None
    byname = {i.name: i for i in INTERPRETATIONS}
    for nm in names:
        if nm not in byname:
            raise InputError("--interpretation", f"one of {list(byname)}", nm)
    return [byname[nm] for nm in names]


def run(args) -> int:
    """``rctc reproduce``: print the closest interpretation and the table; optional JSON/figures."""
    if not (args.dt > 0 and np.isfinite(args.dt)):
        raise InputError("--dt", "a positive step [s]", args.dt)
    res = reproduce_paper(interpretations=_chosen(args.interpretation), dt=args.dt, k=args.k)
    if args.figures:
        plot_figures(res, args.figures)
    if args.json:
        emit("--json", args.json, jsonio.dumps(res.to_dict()))
    if args.json != "-":
        print(f"closest interpretation: {res.closest}")
        print(res.markdown_table())
        for r in res.runs:
            print(f"  {r['name']:<24} score {r['score']:.3f}  (CTC only {r['score_ctc_only']:.3f})")
    return EXIT_OK
