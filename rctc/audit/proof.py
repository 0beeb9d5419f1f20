"""CLI glue of ``rctc audit`` (moves to :mod:`rctc.cli`): runs the registered findings of the paper's
proof (:func:`rctc.papers.ahmed_robust_ctc.findings.audit_proof`) and prints them.

The audit machinery is in :mod:`rctc.audit.registry`, :mod:`rctc.audit.workspace`,
:mod:`rctc.audit.identities` and :mod:`rctc.audit.render`; this module is not imported by the
package ``rctc.audit`` (it depends on the paper, the package does not).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from rctc.audit.render import format_table
from rctc.errors import InputError
from rctc.papers.ahmed_robust_ctc.findings import audit_proof

__all__ = ["add_audit_arguments", "run_audit"]


def add_audit_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc audit``."""
    parser.add_argument("--n", type=int, default=2, metavar="N",
                        help="number of links of the planar model to audit (default 2, the paper's arm)")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="write {\"findings\": [...]} (plus numbers and identities) to FILE")
    parser.add_argument("--strict", action="store_true",
                        help="exit 1 if any printed step fails (default: exit 1 only if the corrected "
                             "proof could not be verified)")


def run_audit(args) -> int:
    """Run ``rctc audit``: print the table, optionally write JSON.

    Exit code 0 when every identity of the corrected proof is verified (1 otherwise, or with
    ``--strict`` when a printed step fails); bad input raises :class:`InputError` (exit 2).
    """
    n = getattr(args, "n", 2)
    result = audit_proof(n)
    path = getattr(args, "json", None)
    if path:  # written before printing, so a closed stdout cannot lose it
        p = Path(path)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps(result.to_dict(), indent=2, sort_keys=False) + "\n")
        except OSError as exc:
            raise InputError("--json", "a writable file path", str(path), str(exc)) from None
    print(format_table(result))
    if path:
        print(f"wrote {path}")
    if not result.corrected_proof_verified:
        return 1
    if getattr(args, "strict", False) and any(f.status == "fails" for f in result.findings):
        return 1
    return 0
