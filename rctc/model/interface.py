"""The dynamics-model interface every stage consumes (issue 11, item 1).

A :class:`DynamicsModel` describes a rigid manipulator

    M(q, theta) a + C(q, dq, theta) v + G(q, theta) + F(dq, theta) = Y(q, dq, v, a) pi(theta)

(paper eq. 1 with ``a = ddq``, ``v = dq``; ``C`` the Christoffel factorisation) in three forms:

(a) exact SymPy expressions (:attr:`~DynamicsModel.M`, ``C``, ``G``, ``F`` with ``sympy.sign(dq)``,
    the regressor ``Y`` and the base parameters ``pi``) in the symbols ``q, dq, v, a, theta``;
(b) straight-line programs (:class:`rctc.model.program.Program`): :attr:`~DynamicsModel.dynamics`
    for ``M, C v, G, F`` and :attr:`~DynamicsModel.regressor_program` for ``Y``; the same program
    runs on floats, intervals, balls, arb and CasADi ``SX`` (see :func:`casadi_functions`);
(c) metadata: ``n``, ``parameter_names``, ``theta0``, ``affine_parameters``, the joint ranges,
    ``source`` and a hashable ``structure_key`` for caches.

Models come from *sources*: :func:`rctc.model.planar.planar_model` (the planar Euler–Lagrange
derivation, exact expressions: :func:`make_model`) and :func:`rctc.model.urdf.urdf_arm` (spatial
serial arms from URDF; programs only, no SymPy expressions: :func:`make_program_model`,
``model.symbolic`` is False).  Stages below the model (bound, LMI, simulation, certificate) take what they
need from a ``DynamicsModel`` (usually ``problem.manipulator.model``), never from a source.

Units: SI (rad, rad/s, rad/s², N·m and the parameters' own units).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import sympy as sp

from rctc.errors import InputError
from rctc.model.program import FLOAT, Program, casadi_backend, compile_program

__all__ = ["DynamicsModel", "make_model", "make_program_model", "affine_parameters", "casadi_functions",
           "check_real"]


def check_real(field_name: str, value, *, positive=False, nonnegative=False) -> float:
    """``float(value)``, or :class:`InputError` naming ``field_name`` (non-real, bool, NaN/inf,
    or violating ``positive`` / ``nonnegative``)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(field_name, "a real number", value) from None
    if isinstance(value, bool) or not math.isfinite(x):
        raise InputError(field_name, "a finite real number", value)
    if positive and not x > 0:
        raise InputError(field_name, "a positive number", value)
    if nonnegative and not x >= 0:
        raise InputError(field_name, "a non-negative number", value)
    return x


@dataclass(frozen=True, eq=False)
class DynamicsModel:
    """One dynamics model (see the module docstring); build it with :func:`make_model`.

    Attributes
    ----------
    n : int
        Number of joints.
    source : str
        Where the model comes from (``"planar"``, ``"urdf"``).
    structure_key : tuple
        Hashable identity of the structure (everything but ``theta0``).  Two models with equal
        keys have identical expressions and programs: equality and hashing use only this key, so
        a source must put into it everything its expressions depend on.
    parameter_names : tuple of str
        Names of ``theta`` in order.
    q, dq, v, a, theta : tuple of Symbol
        Joint positions [rad], velocities [rad/s], the regressor arguments ``v`` (multiplies
        ``C``) and ``a`` (multiplies ``M``), and the parameters.
    sgn : tuple of Symbol
        ``sg_i``: stands for ``sign(dq_i)`` in the programs (an interval back end can bind it to
        ``[-1, 1]``).
    M, C : Matrix (n, n);  G, F : Matrix (n, 1)  (or all None: :attr:`symbolic` is False)
        Exact expressions; ``F`` contains ``sympy.sign(dq_i)``.
    Y : Matrix (n, n_base);  pi : Matrix (n_base, 1)  (or None)
        Regressor in ``(q, dq, v, a)`` (with ``sign(dq)``) and base parameters in ``theta``.
    dynamics : Program
        Inputs :attr:`dynamics_inputs` = ``q, dq, v, sgn, theta``; outputs ``M`` row-major
        (``n*n``), then ``C v`` (``n``), ``G`` (``n``), ``F`` (``n``, with ``sgn`` for the sign).
    regressor_program : Program
        Inputs :attr:`regressor_inputs` = ``q, dq, v, a, sgn`` (then ``theta`` if
        :attr:`regressor_theta`); outputs ``Y`` row-major.
    affine_parameters : tuple of str
        Parameters that enter ``M a + C v + G + F`` jointly affinely (:func:`affine_parameters`).
    joint_lower, joint_upper : tuple of float
        Joint ranges [rad].
    theta0 : tuple of float or None
        Nominal parameter values (a manipulator's own parameters), or None for a bare structure.
    pi_program : Program or None
        Inputs ``theta``; outputs ``pi`` (program models; None for symbolic models, whose
        base parameters are the expressions :attr:`pi`).
    regressor_theta : bool
        True if ``Y`` also depends on ``theta`` (a URDF model's kinematic parameters: joint
        offsets and ``g`` are in ``Y``, not in ``pi``); its inputs are then ``q, dq, v, a, sgn,
        theta``.
    joint_names : tuple of str
        Joint names in order (URDF models; ``()`` for planar chains).
    velocity_limit, effort_limit : tuple of float or None
        Per-joint limits read from the source (URDF ``<limit velocity effort>``), [rad/s or m/s],
        [N m or N].
    programs : SimpleNamespace or None
        Optional parts of :attr:`dynamics` as separate programs with the *same inputs*
        (``q, dq, v, sgn, theta``): ``M`` (n*n outputs), ``Cv``, ``G``, ``F`` (n each); cheaper
        when only one part is needed (e.g. ``M`` for inertia bounds).  None for planar models.
    """

    n: int
    source: str
    structure_key: tuple
    parameter_names: tuple
    q: tuple
    dq: tuple
    v: tuple
    a: tuple
    theta: tuple
    sgn: tuple
    M: sp.Matrix | None
    C: sp.Matrix | None
    G: sp.Matrix | None
    F: sp.Matrix | None
    Y: sp.Matrix | None
    pi: sp.Matrix | None
    dynamics: Program
    regressor_program: Program
    affine_parameters: tuple
    joint_lower: tuple
    joint_upper: tuple
    theta0: tuple | None = None
    pi_program: Program | None = None
    regressor_theta: bool = False
    joint_names: tuple = ()
    velocity_limit: tuple | None = None
    effort_limit: tuple | None = None
    programs: SimpleNamespace | None = None

    def __eq__(self, other) -> bool:
        return isinstance(other, DynamicsModel) and self.structure_key == other.structure_key

    def __hash__(self) -> int:
        return hash(self.structure_key)

    @property
    def symbolic(self) -> bool:
        """True if the exact SymPy expressions ``M, C, G, F, Y, pi`` exist (planar); False for
        models given by programs only (URDF)."""
        return self.M is not None

    @property
    def n_base(self) -> int:
        return self.pi.rows if self.pi is not None else self.pi_program.n_outputs

    @property
    def dynamics_inputs(self) -> tuple:
        return self.q + self.dq + self.v + self.sgn + self.theta

    @property
    def regressor_inputs(self) -> tuple:
        return self.q + self.dq + self.v + self.a + self.sgn + (self.theta if self.regressor_theta else ())

    def sym(self, name: str) -> sp.Symbol:
        """The parameter symbol called ``name`` (e.g. ``"m2"``)."""
        try:
            return self.theta[self.parameter_names.index(name)]
        except ValueError:
            raise InputError("parameter name", f"one of {list(self.parameter_names)}", name) from None

    def residual(self) -> sp.Matrix:
        """``M a + C v + G + F`` (n, 1), the left side of the regressor identity (symbolic models)."""
        self._need_symbolic("residual()")
        return self.M * sp.Matrix(self.a) + self.C * sp.Matrix(self.v) + self.G + self.F

    def _need_symbolic(self, what: str) -> None:
        if self.M is None:
            raise InputError(f"model.{what}", "a model with exact SymPy expressions (model.symbolic)",
                             f"a {self.source} model given by programs only")

    def with_theta0(self, theta0) -> "DynamicsModel":
        """The same structure with nominal parameters ``theta0`` (shares expressions/programs)."""
        th = tuple(check_real(f"theta0[{i}]", x) for i, x in enumerate(np.ravel(theta0)))
        if len(th) != len(self.parameter_names):
            raise InputError("theta0", f"{len(self.parameter_names)} values", len(th))
        return dataclasses.replace(self, theta0=th)

    def evaluate(self, q, dq, v, theta, sign=None, backend=FLOAT):
        """Run :attr:`dynamics` on ``backend``: returns ``(M, Cv, G, F)`` as nested lists.

        ``sign`` defaults to ``numpy.sign(dq)`` (float back end only); pass enclosures of
        ``sign(dq)`` for interval back ends.
        """
        n = self.n
        sg = np.sign(np.asarray(dq, dtype=float)) if sign is None else sign
        out = self.dynamics.run(backend, [*q, *dq, *v, *sg, *theta])
        M = [out[i * n:(i + 1) * n] for i in range(n)]
        return M, out[n * n:n * n + n], out[n * n + n:n * n + 2 * n], out[n * n + 2 * n:]


def affine_parameters(residual: sp.Matrix, theta, names) -> tuple:
    """Names of parameters that enter ``residual`` jointly affinely, chosen greedily in order.

    ``theta_i`` is added to the set ``S`` if it occurs in ``residual`` and every second
    derivative ``d² residual / d theta_i d theta_j`` (``j`` in ``S`` or ``j = i``) vanishes,
    decided on the expanded polynomial in ``theta``: no monomial has total degree >= 2 in
    ``S + {i}``.  (A coefficient that is zero but not simplified to 0 can only remove a
    parameter from the set, never add one.)  For the planar arm: masses, inertias and
    friction coefficients are affine; lengths, centre-of-mass distances and ``g`` are not (``g``
    multiplies the masses; ``l_n`` does not occur).
    """
    monoms = set()
    for r in residual:
        monoms.update(sp.Poly(sp.expand(r), *theta).monoms())
    chosen: list[int] = []
    for i in range(len(theta)):
        if not any(m[i] for m in monoms):
            continue
        if all(m[i] + sum(m[j] for j in chosen) <= 1 for m in monoms):
            chosen.append(i)
    return tuple(names[i] for i in chosen)


def _sign_free(expr_matrix: sp.Matrix, dq, sgn) -> list:
    rep = {sp.sign(d): s for d, s in zip(dq, sgn, strict=True)}
    return [e.xreplace(rep) for e in expr_matrix]


def make_model(*, source: str, structure_key: tuple, parameter_names, q, dq, v, a, theta,
               M, C, G, F, Y, pi, joint_lower=None, joint_upper=None) -> DynamicsModel:
    """Assemble a :class:`DynamicsModel` from exact expressions (used by the sources).

    Generates the programs and decides :attr:`~DynamicsModel.affine_parameters`.  Joint ranges
    default to ``[-pi, pi]`` (revolute).
    """
    n = len(q)
    if not (len(dq) == len(v) == len(a) == n and M.shape == (n, n) and C.shape == (n, n)
            and G.shape == (n, 1) and F.shape == (n, 1) and Y.rows == n and Y.cols == pi.rows):
        raise InputError("model", "consistent shapes of q, dq, v, a, M, C, G, F, Y, pi",
                         {"n": n, "M": M.shape, "C": C.shape, "G": G.shape, "F": F.shape,
                          "Y": Y.shape, "pi": pi.shape})
    names = tuple(parameter_names)
    if len(names) != len(theta):
        raise InputError("parameter_names", f"{len(theta)} names (one per theta)", names)
    sgn = tuple(sp.symbols(f"sg1:{n + 1}", real=True))
    q, dq, v, a, theta = (tuple(x) for x in (q, dq, v, a, theta))
    Cv = C * sp.Matrix(v)
    dyn = compile_program(q + dq + v + sgn + theta,
                          list(M) + list(Cv) + list(G) + _sign_free(F, dq, sgn))
    reg = compile_program(q + dq + v + a + sgn, _sign_free(Y, dq, sgn))
    lo = (-math.pi,) * n if joint_lower is None else tuple(float(x) for x in joint_lower)
    hi = (math.pi,) * n if joint_upper is None else tuple(float(x) for x in joint_upper)
    if len(lo) != n or len(hi) != n or not all(x < y for x, y in zip(lo, hi, strict=True)):
        raise InputError("joint_lower, joint_upper", f"{n} ranges with lower < upper", (lo, hi))
    resid = M * sp.Matrix(a) + Cv + G + F
    return DynamicsModel(n, source, tuple(structure_key), names, q, dq, v, a, theta, sgn,
                         M, C, G, F, Y, pi, dyn, reg, affine_parameters(resid, theta, names),
                         lo, hi)


def _symbols(n: int):
    q = tuple(sp.symbols(f"q1:{n + 1}", real=True))
    dq = tuple(sp.symbols(f"dq1:{n + 1}", real=True))
    v = tuple(sp.symbols(f"nu1:{n + 1}", real=True))
    a = tuple(sp.symbols(f"alpha1:{n + 1}", real=True))
    sgn = tuple(sp.symbols(f"sg1:{n + 1}", real=True))
    return q, dq, v, a, sgn


def make_program_model(*, source: str, structure_key: tuple, parameter_names, n: int,
                       dynamics: Program, regressor_program: Program, pi_program: Program,
                       affine_parameters, joint_lower, joint_upper, regressor_theta: bool = True,
                       joint_names=(), velocity_limit=None, effort_limit=None,
                       programs: SimpleNamespace | None = None) -> DynamicsModel:
    """Assemble a :class:`DynamicsModel` from straight-line programs (sources without exact
    expressions, e.g. :mod:`rctc.model.urdf`): ``M, C, G, F, Y, pi`` are None
    (``model.symbolic`` is False); the symbols ``q, dq, v, a, sgn, theta`` still name the
    program inputs.  ``affine_parameters`` is declared by the source (its tests check it).

    Shapes are checked: ``dynamics`` has ``4 n + p`` inputs and ``n*n + 3 n`` outputs,
    ``regressor_program`` ``5 n (+ p)`` inputs and ``n * n_base`` outputs, ``pi_program`` ``p``
    inputs and ``n_base`` outputs; the optional ``programs`` (parts ``M, Cv, G, F``) have the
    inputs of ``dynamics``.
    """
    names = tuple(parameter_names)
    p = len(names)
    n = int(n)
    nb = pi_program.n_outputs
    shapes = {"dynamics": (dynamics.n_inputs, dynamics.n_outputs),
              "regressor_program": (regressor_program.n_inputs, regressor_program.n_outputs),
              "pi_program": (pi_program.n_inputs, nb)}
    want = {"dynamics": (4 * n + p, n * n + 3 * n),
            "regressor_program": (5 * n + (p if regressor_theta else 0), n * nb),
            "pi_program": (p, nb)}
    if programs is not None:
        for part, k in (("M", n * n), ("Cv", n), ("G", n), ("F", n)):
            shapes[f"programs.{part}"] = (getattr(programs, part).n_inputs, getattr(programs, part).n_outputs)
            want[f"programs.{part}"] = (4 * n + p, k)
    if shapes != want:
        raise InputError("model", f"program (inputs, outputs) {want}", shapes)
    unknown = [x for x in affine_parameters if x not in names]
    if unknown:
        raise InputError("affine_parameters", f"names among {list(names)}", unknown)
    lo = tuple(float(x) for x in joint_lower)
    hi = tuple(float(x) for x in joint_upper)
    if len(lo) != n or len(hi) != n or not all(x < y for x, y in zip(lo, hi, strict=True)):
        raise InputError("joint_lower, joint_upper", f"{n} ranges with lower < upper", (lo, hi))
    q, dq, v, a, sgn = _symbols(n)
    theta = tuple(sp.Symbol(nm, real=True) for nm in names)
    return DynamicsModel(n, source, tuple(structure_key), names, q, dq, v, a, theta, sgn,
                         None, None, None, None, None, None, dynamics, regressor_program,
                         tuple(affine_parameters), lo, hi, None, pi_program, bool(regressor_theta),
                         tuple(joint_names),
                         None if velocity_limit is None else tuple(float(x) for x in velocity_limit),
                         None if effort_limit is None else tuple(float(x) for x in effort_limit),
                         programs)


def casadi_functions(model: DynamicsModel) -> SimpleNamespace:
    """CasADi ``Function`` objects generated from :attr:`DynamicsModel.dynamics` (one SX graph).

    ``M(q, theta)``, ``C(q, dq, theta)`` (the Jacobian of ``C v`` in ``v``, exact since ``C v``
    is linear in ``v``), ``G(q, theta)``, ``F(dq, theta)`` (``sign`` is ``casadi.sign``),
    ``inverse_dynamics(q, dq, ddq, theta)``, ``forward_dynamics(q, dq, tau, theta)``.
    """
    # local: importing CasADi costs ~0.2 s (measured, -X importtime); only its users pay it
    import casadi as ca

    n, p = model.n, len(model.theta)
    qs, dqs, vs, ths = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("v", n), ca.SX.sym("theta", p)
    dds, taus = ca.SX.sym("ddq", n), ca.SX.sym("tau", n)
    sg = ca.sign(dqs)
    out = model.dynamics.run(casadi_backend(), [*ca.vertsplit(qs), *ca.vertsplit(dqs),
                                                *ca.vertsplit(vs), *ca.vertsplit(sg),
                                                *ca.vertsplit(ths)])
    M = ca.reshape(ca.vertcat(*out[:n * n]), n, n).T   # row-major outputs
    Cv = ca.vertcat(*out[n * n:n * n + n])
    G = ca.vertcat(*out[n * n + n:n * n + 2 * n])
    F = ca.vertcat(*out[n * n + 2 * n:])
    C = ca.jacobian(Cv, vs)
    Cdq = ca.substitute(Cv, vs, dqs)
    return SimpleNamespace(
        M=ca.Function("M", [qs, ths], [M], ["q", "theta"], ["M"]),
        C=ca.Function("C", [qs, dqs, ths], [C], ["q", "dq", "theta"], ["C"]),
        G=ca.Function("G", [qs, ths], [G], ["q", "theta"], ["G"]),
        F=ca.Function("F", [dqs, ths], [F], ["dq", "theta"], ["F"]),
        inverse_dynamics=ca.Function("inverse_dynamics", [qs, dqs, dds, ths],
                                     [M @ dds + Cdq + F + G], ["q", "dq", "ddq", "theta"], ["tau"]),
        forward_dynamics=ca.Function("forward_dynamics", [qs, dqs, taus, ths],
                                     [ca.solve(M, taus - Cdq - F - G)], ["q", "dq", "tau", "theta"],
                                     ["ddq"]),
    )
