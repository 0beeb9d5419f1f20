"""Rigorous bound on the mismatch rho, its witnesses and the invariant error tube
(:mod:`rctc.bound.engine`).
"""
from rctc.bound.engine import (  # noqa: F401
    rho_numeric, bound_mismatch, verify_partition, compute_tube, BoundResult, JointBound, NormBound,
    TubeResult,
)

__all__ = [
    'rho_numeric', 'bound_mismatch', 'verify_partition', 'compute_tube', 'BoundResult',
    'JointBound', 'NormBound', 'TubeResult',
]
