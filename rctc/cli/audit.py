"""``rctc audit [--n N] [--json FILE] [--strict]``: symbolic audit of the paper's Lyapunov proof
(the registered findings of :func:`rctc.papers.ahmed_robust_ctc.findings.audit_proof`).

Exit 0 when every identity of the corrected proof is verified (1 otherwise, or with ``--strict``
when a printed step fails); bad input is exit 2.
"""
from __future__ import annotations

import argparse

from rctc import jsonio
from rctc.audit.render import format_table
from rctc.cli._common import EXIT_FAIL, EXIT_OK, write_file
from rctc.papers.ahmed_robust_ctc.findings import audit_proof


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc audit``."""
    parser.add_argument("--n", type=int, default=2, metavar="N",
                        help="number of links of the planar model to audit (default 2, the paper's arm)")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="write {\"findings\": [...]} (plus numbers and identities) to FILE")
    parser.add_argument("--strict", action="store_true",
                        help="exit 1 if any printed step fails (default: exit 1 only if the corrected "
                             "proof could not be verified)")


def run(args) -> int:
    """Run ``rctc audit``: print the table, optionally write JSON (exit codes: module docstring)."""
    result = audit_proof(getattr(args, "n", 2))
    path = getattr(args, "json", None)
    if path:  # written before printing, so a closed stdout cannot lose it
        write_file("--json", path, jsonio.dumps(result.to_dict(), indent=2) + "\n")
    print(format_table(result))
    if path:
        print(f"wrote {path}")
    if not result.corrected_proof_verified:
        return EXIT_FAIL
    if getattr(args, "strict", False) and any(f.status == "fails" for f in result.findings):
        return EXIT_FAIL
    return EXIT_OK
