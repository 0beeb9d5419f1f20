"""Symbolic audit of a Lyapunov proof of robust CTC (:mod:`rctc.audit.proof`).
"""
from rctc.audit.proof import (  # noqa: F401
    Finding, ProofAuditResult, ProofWorkspace, audit_proof, christoffel_skew,
    printed_coriolis_matrix, inertia_extrema, reaching_time_bound, format_table, render_markdown,
    STATUSES,
)

__all__ = [
    'Finding', 'ProofAuditResult', 'ProofWorkspace', 'audit_proof', 'christoffel_skew',
    'printed_coriolis_matrix', 'inertia_extrema', 'reaching_time_bound', 'format_table',
    'render_markdown', 'STATUSES',
]
