"""Dynamics models.

* :mod:`rctc.model.interface` -- :class:`DynamicsModel`, the interface every later stage consumes
  (exact SymPy expressions, straight-line programs, metadata);
* :mod:`rctc.model.planar` -- the planar Euler-Lagrange source (:func:`planar_model`) and the
  numeric :class:`Manipulator` (``arm.model`` is its DynamicsModel);
* :mod:`rctc.model.urdf` -- spatial serial arms from URDF (:func:`load_urdf`, :func:`urdf_arm`,
  :class:`SpatialArm`), programs recorded from :mod:`rctc.model.spatial` (RNEA, CRBA, regressor);
* :mod:`rctc.model.program` -- the straight-line programs and their arithmetic back ends;
* :mod:`rctc.model.properties` -- the structural property checks (planar);
  :mod:`rctc.model.program_properties` -- sampled checks and exact identity proofs for program
  models (URDF arms).
"""
from rctc.model.interface import (  # noqa: F401
    DynamicsModel,
    affine_parameters,
    casadi_functions,
    check_real,
    make_model,
    make_program_model,
)
from rctc.model.planar import (  # noqa: F401
    ChainDescription,
    Link,
    Manipulator,
    SymbolicDynamics,
    derive_dynamics,
    paper_arm,
    parameter_names,
    planar_arm,
    planar_model,
)
from rctc.model.program_properties import check_program_properties, prove_program_identities  # noqa: F401
from rctc.model.urdf import (  # noqa: F401
    SpatialArm,
    UrdfChain,
    load_urdf,
    urdf_arm,
    urdf_arm_from,
    urdf_parameter_names,
)

__all__ = [
    'DynamicsModel', 'affine_parameters', 'casadi_functions', 'check_real', 'make_model',
    'Link', 'ChainDescription', 'SymbolicDynamics', 'Manipulator', 'derive_dynamics', 'paper_arm',
    'planar_arm', 'parameter_names', 'planar_model', 'make_program_model',
    'SpatialArm', 'UrdfChain', 'load_urdf', 'urdf_arm', 'urdf_arm_from', 'urdf_parameter_names',
    'check_program_properties', 'prove_program_identities',
]
