"""``rctc report CERT.json --out DIR``: render HTML and Markdown reports from a certificate.

Exit 0 report written (cheap checks passed), 1 written with the INVALID CERTIFICATE banner,
2 unreadable certificate or unwritable ``--out``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rctc.certificate.pipeline import load_certificate, render_report, report_checks
from rctc.cli._common import EXIT_FAIL, EXIT_OK, check_writable
from rctc.errors import InputError

_DESCRIPTION = ("Render report.html and report.md (+ plots/) from a certificate.  The cheap checks "
                "of rctc verify run first (schema, checksum, config, messages, the verdict "
                "recomputed from the recorded numbers; no re-proofs, no simulation).  A certificate "
                "that fails them is still rendered, with a red 'INVALID CERTIFICATE - <first "
                "failure>' banner at the top of both reports and no plots; the failure is printed "
                "on stderr and the exit code is 1.  Run rctc verify for the full re-check.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc report``."""
    parser.description = _DESCRIPTION
    parser.add_argument("certificate", metavar="CERT.json", help="certificate written by rctc certify")
    parser.add_argument("--out", dest="out_dir", required=True, metavar="DIR",
                        help="directory for report.html, report.md and plots/")
    parser.epilog = ("exit codes: 0 report written (cheap checks passed), 1 report written with the "
                     "INVALID CERTIFICATE banner, 2 unreadable certificate or unwritable --out")


def run(args) -> int:
    """``rctc report``: exit 0 (cheap checks passed), 1 (forged/invalid: banner), 2 bad file/path."""
    d = load_certificate(args.certificate)
    check_writable("--out", args.out_dir, is_dir=True)
    checks = report_checks(d, base_dir=Path(args.certificate).parent)
    try:
        files = render_report(d, args.out_dir, checks=checks, base_dir=Path(args.certificate).parent)
    except OSError as err:
        raise InputError("--out", "a writable directory", f"{args.out_dir} ({err.strerror})") from None
    print(f"rctc report: wrote {', '.join(sorted(k for k in files if not k.startswith('plots/')))} "
          f"and {sum(k.startswith('plots/') for k in files)} plots to {args.out_dir}")
    first = checks.first_failure
    if first is not None:
        sys.stderr.write(f"rctc report: INVALID CERTIFICATE: {first['name']}: {first['message']}\n")
        return EXIT_FAIL
    return EXIT_OK
