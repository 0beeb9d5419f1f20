"""LMI layer: certified inertia bounds and decay rates (:mod:`rctc.lmi.core`), plain-CTC robust
linear analysis (:mod:`rctc.lmi.robust_linear`), robustness margin and gain synthesis
(:mod:`rctc.lmi.synthesis`).
"""
from rctc.bound.inertia import InertiaBoundsResult, inertia_bounds, solve_vertex_eigen_sdp  # noqa: F401
from rctc.lmi.core import (  # noqa: F401
    DecayResult,
    LMIResult,
    certify_psd,
    decay_rates,
    lyapunov_lmi,
    reaching_time_bound,
)

__all__ = [
    'InertiaBoundsResult', 'inertia_bounds', 'LMIResult', 'certify_psd', 'lyapunov_lmi',
    'solve_vertex_eigen_sdp', 'DecayResult', 'decay_rates', 'reaching_time_bound',
]
