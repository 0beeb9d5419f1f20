"""rctc — verify robust computed-torque control of robot manipulators."""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("rctc")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

from rctc.errors import ConfigError, InputError, NumericalError, RctcError  # noqa: F401
from rctc.model import (  # noqa: F401
    ChainDescription,
    Link,
    Manipulator,
    SymbolicDynamics,
    derive_dynamics,
    paper_arm,
    planar_arm,
)
