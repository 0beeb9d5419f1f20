"""Dynamics models: the planar Euler-Lagrange source (:mod:`rctc.model.planar`), the
straight-line programs the evaluators are generated from (:mod:`rctc.model.program`) and the
structural property checks (:mod:`rctc.model.properties`).
"""
from rctc.model.planar import (  # noqa: F401
    Link, ChainDescription, SymbolicDynamics, Manipulator, derive_dynamics, paper_arm, planar_arm,
    parameter_names,
)

__all__ = [
    'Link', 'ChainDescription', 'SymbolicDynamics', 'Manipulator', 'derive_dynamics', 'paper_arm',
    'planar_arm', 'parameter_names',
]
