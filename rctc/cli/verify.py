"""``rctc verify CERT.json``: independently re-check a certificate.

Exit 0 valid, 1 invalid (the failed checks are listed), 2 unreadable file or bad option,
4 inconclusive (NOT VERIFIED: a check could not confirm a claim within the verifier's own work
budget and found nothing wrong).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from rctc import jsonio
from rctc.budgets import DEFAULT_INERTIA_CELLS
from rctc.certificate.pipeline import load_certificate, verify_certificate
from rctc.certificate.verify.controller import CONTROLLER_CELLS
from rctc.certificate.verify.upper_bounds import PLANAR_REFINE_BOXES, URDF_REFINE_BOXES
from rctc.cli._common import EXIT_FAIL, EXIT_INCONCLUSIVE, EXIT_OK, emit
from rctc.errors import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc verify``."""
    parser.add_argument("certificate", metavar="CERT.json", help="certificate written by rctc certify")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the check results as JSON ('-' for stdout)")
    parser.add_argument("--quiet", action="store_true", help="print only failures")
    parser.add_argument("--inertia-budget", dest="inertia_budget", type=int,
                        default=DEFAULT_INERTIA_CELLS, metavar="CELLS",
                        help="cells (work units, not seconds: the same answer on any machine) of "
                             f"each independent re-proof of the inertia bounds (default "
                             f"{DEFAULT_INERTIA_CELLS})")
    parser.add_argument("--recheck-budget", dest="recheck_budget", type=int, default=None,
                        metavar="BOXES",
                        help="extra box evaluations (work units, not seconds) the verifier's own "
                             "re-check of the recorded partition may spend refining leaves above "
                             f"U (default {URDF_REFINE_BOXES} for URDF arms, "
                             f"{PLANAR_REFINE_BOXES} for planar arms)")
    parser.add_argument("--controller-budget", dest="controller_budget", type=int, default=None,
                        metavar="BOXES",
                        help="box evaluations per joint (work units) of the verifier's own "
                             f"peak-torque re-derivation of a controller section (default "
                             f"{CONTROLLER_CELLS})")
    parser.epilog = ("exit codes: 0 valid, 1 invalid (the failed checks are listed; after a failed "
                     "schema/checksum/config/text check nothing else runs), 2 unreadable file, "
                     "4 inconclusive (NOT VERIFIED: the verifier's own work budget ran out before "
                     "it confirmed a bound, and no point value contradicts it)")


def _short(x, n: int = 40) -> str:
    """``repr(x)`` cut to ``n`` characters (a forged verdict may be anything)."""
    r = repr(x)
    return r if len(r) <= n else r[:n] + "..."


def run(args) -> int:
    """``rctc verify``: exit 0 valid, 1 invalid (listing what failed), 4 inconclusive."""
    cells = getattr(args, "inertia_budget", DEFAULT_INERTIA_CELLS)
    if isinstance(cells, bool) or not isinstance(cells, int) or cells <= 0:
        raise InputError("--inertia-budget", "a positive integer number of cells", cells)
    budgets = {}
    for opt, dest in (("--recheck-budget", "recheck_budget"), ("--controller-budget", "controller_budget")):
        val = getattr(args, dest, None)
        if val is not None and (isinstance(val, bool) or not isinstance(val, int) or val <= 0):
            raise InputError(opt, "a positive integer number of box evaluations", val)
        budgets[dest] = val
    d = load_certificate(args.certificate)
    res = verify_certificate(d, inertia_cells=int(cells), **budgets,
                             base_dir=Path(args.certificate).parent)
    if args.json_path:
        emit("--json", args.json_path, jsonio.dumps(res.to_dict(), ensure_ascii=False))
    if args.json_path != "-":
        head = "NOT VERIFIED (inconclusive)" if res.status == "inconclusive" else res.status.upper()
        print(f"rctc verify: {args.certificate}: {head} "
              f"(certificate verdict: {_short(d.get('verdict', '?'))})")
        for w in res.warnings:
            print(f"  warning: {w}")
        for c in res.checks:
            if c.get("run", True) and (not args.quiet or not c["passed"]):
                tag = "ok" if c["passed"] else ("UNCONFIRMED" if c.get("unconfirmed") else "FAIL")
                print(f"  [{tag}] {c['name']}: {c['message']}")
        skipped = [c["name"] for c in res.checks if not c.get("run", True)]
        if skipped:
            print(f"  [not run] {', '.join(skipped)}: verification stops at the first structural failure")
    if res.valid:
        return EXIT_OK
    return EXIT_INCONCLUSIVE if res.status == "inconclusive" else EXIT_FAIL
