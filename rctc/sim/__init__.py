"""Simulation: batched RK4 closed loop and generated kernels (:mod:`rctc.sim.closed_loop`),
controllers (:mod:`rctc.sim.controllers`), validation of the certified gain
(:mod:`rctc.sim.validation`).
"""
from rctc.sim.closed_loop import (  # noqa: F401
    DynamicsExpressions, Disturbance, SimulationResult, MinimalKResult, simulate,
    minimal_k_empirical, rho_along, rho_on_trajectory, default_s_tolerance, kernel_info,
    kernel_cache_name, KernelUnavailableWarning, KernelCacheWarning,
)

__all__ = [
    'DynamicsExpressions', 'Disturbance', 'SimulationResult', 'MinimalKResult', 'simulate',
    'minimal_k_empirical', 'rho_along', 'rho_on_trajectory', 'default_s_tolerance', 'kernel_info',
    'kernel_cache_name', 'KernelUnavailableWarning', 'KernelCacheWarning',
]
