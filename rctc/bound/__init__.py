"""Certified bounds over the parameter box: the mismatch rho, its witnesses and the invariant
error tube (:mod:`rctc.bound.engine`), and the inertia bounds ``mu_min I <= M <= mu_max I`` the
tube needs (:mod:`rctc.bound.inertia`, also re-exported by :mod:`rctc.lmi`).
"""
from rctc.bound.engine import (  # noqa: F401
    BoundResult,
    JointBound,
    NormBound,
    TubeResult,
    bound_mismatch,
    compute_tube,
    rho_numeric,
    verify_partition,
)
from rctc.bound.inertia import InertiaBoundsResult, inertia_bounds  # noqa: F401

__all__ = [
    'rho_numeric', 'bound_mismatch', 'verify_partition', 'compute_tube', 'BoundResult',
    'JointBound', 'NormBound', 'TubeResult', 'InertiaBoundsResult', 'inertia_bounds',
]
