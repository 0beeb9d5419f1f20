"""The certification problem: parameter box, trajectory, gains (:mod:`rctc.problem.core`) and
the TOML configuration (:mod:`rctc.problem.config`).
"""
from rctc.problem import config as _config  # noqa: F401  (registers the paper's source)
from rctc.problem.core import (  # noqa: F401
    Gains,
    ParameterBox,
    Problem,
    Trajectory,
    com_ties,
    trajectory_problems,
    trajectory_symbols,
)

__all__ = [
    'ParameterBox', 'Trajectory', 'Gains', 'Problem', 'com_ties', 'trajectory_symbols',
    'trajectory_problems',
]
