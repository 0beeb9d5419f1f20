"""Simulation of the closed loop (model -> problem -> bound -> LMI -> **simulation** -> certificate).

* :mod:`rctc.sim.expressions` -- the symbolic plant / controller model the back ends are generated
  from (:class:`DynamicsExpressions`);
* :mod:`rctc.sim.controllers` -- CTC, robust CTC (corrected sign), PD + gravity;
* :mod:`rctc.sim.disturbance` -- ``tau_d(t)`` (:class:`Disturbance`);
* :mod:`rctc.sim.closed_loop` -- :func:`simulate` (batched fixed-step RK4) and ``rho`` along runs;
* :mod:`rctc.sim.numba_codegen`, :mod:`rctc.sim.fast` -- numba kernels generated from the model's
  straight-line program (batched dynamics and the closed loop; the default backend);
* :mod:`rctc.sim.kernel_source`, :mod:`rctc.sim.kernels` -- the generated C kernels, their
  compilation and the hash-checked on-disk cache; :mod:`rctc.sim.numpy_backend` -- the same
  algorithm in NumPy;
* :mod:`rctc.sim.empirical` -- the empirically minimal switching gain (bisection);
* :mod:`rctc.sim.cases`, :mod:`rctc.sim.validation` -- the certified ``k*`` in simulation.
"""
from rctc.sim.closed_loop import (
    SimulationResult,
    default_s_tolerance,
    rho_along,
    rho_on_trajectory,
    simulate,
)
from rctc.sim.disturbance import Disturbance
from rctc.sim.empirical import MinimalKResult, minimal_k_empirical
from rctc.sim.expressions import DynamicsExpressions
from rctc.sim.kernels import (
    KernelCacheWarning,
    KernelUnavailableWarning,
    kernel_cache_name,
    kernel_info,
)

__all__ = [
    'DynamicsExpressions', 'Disturbance', 'SimulationResult', 'MinimalKResult', 'simulate',
    'minimal_k_empirical', 'rho_along', 'rho_on_trajectory', 'default_s_tolerance', 'kernel_info',
    'kernel_cache_name', 'KernelUnavailableWarning', 'KernelCacheWarning',
]
