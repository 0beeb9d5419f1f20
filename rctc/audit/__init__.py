"""Symbolic audit of a Lyapunov proof as a registry of small findings.

:mod:`.registry` (Finding, FindingRegistry, exact re-checks), :mod:`.workspace` (generic symbols
of a robust-CTC proof), :mod:`.identities` (Christoffel skew symmetry, the reaching-time
derivation), :mod:`.render` (table and Markdown).  The audit of one published proof is in
:mod:`rctc.papers.ahmed_robust_ctc.findings`; ``rctc audit`` is :mod:`rctc.cli.audit`.
"""
from rctc.audit.identities import christoffel_skew, reaching_time_derivation, trig_zero
from rctc.audit.registry import (
    STATUSES,
    Finding,
    FindingRegistry,
    ProofAuditResult,
    arb_exceeds,
    is_zero,
    recheck,
)
from rctc.audit.render import format_table, render_markdown
from rctc.audit.workspace import ProofWorkspace

__all__ = [
    "STATUSES", "Finding", "FindingRegistry", "ProofAuditResult", "ProofWorkspace", "arb_exceeds",
    "christoffel_skew", "format_table", "is_zero", "reaching_time_derivation", "recheck",
    "render_markdown", "trig_zero",
]
