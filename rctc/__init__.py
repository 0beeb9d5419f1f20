"""rctc — verify robust computed-torque control of robot manipulators."""
__version__ = "0.1.0"

from .errors import ConfigError, InputError, NumericalError, RctcError  # noqa: F401
from .model import (  # noqa: F401
    ChainDescription, Link, Manipulator, SymbolicDynamics, derive_dynamics, paper_arm, planar_arm,
)
