"""Planar serial manipulators: symbolic Euler–Lagrange dynamics, compiled once to NumPy and CasADi.

Units: SI throughout (rad, rad/s, rad/s², N·m, kg, m, kg·m²).

Geometry.  Joint ``i`` (1-based) is revolute about the plane normal; ``q_i`` is measured relative
to link ``i-1``, so the absolute angle of link ``i`` is ``phi_i = q_1 + ... + q_i``, measured from
the horizontal x-axis.  Gravity ``g`` acts along ``-y``.  Link ``i`` has mass ``m_i``, length
``l_i``, joint-to-centre-of-mass distance ``lc_i`` (along the link), rotational inertia ``I_i``
about its centre of mass, viscous friction ``v_i`` and Coulomb friction ``p_i``:
``F_i = v_i dq_i + p_i sgn(dq_i)``.

The dynamics are (paper eq. 1, without the disturbance)::

    M(q) ddq + C(q, dq) dq + F(dq) + G(q) = tau

with ``C`` the Christoffel factorisation, so that ``dM/dt - 2 C`` is skew-symmetric.

The symbolic derivation depends only on the structure (the number of links ``n``) and is cached;
the physical parameters stay symbols (``theta``) and are bound only at evaluation time.

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators",
Section 2 (eq. 1) and Section 5 (eq. 37, the two-link arm).
Spong, Hutchinson, Vidyasagar, *Robot Modeling and Control*, ch. 7 (Euler–Lagrange, Christoffel
symbols, linearity in the parameters).
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Sequence

import numpy as np
import sympy as sp

from rctc.errors import InputError
from rctc.model._arrays import batch_shape, real_array, stack_outputs
from rctc.model.interface import DynamicsModel, casadi_functions, make_model
from rctc.model.interface import check_real as _check_real

__all__ = [
    "Link", "ChainDescription", "SymbolicDynamics", "Manipulator",
    "derive_dynamics", "planar_model", "paper_arm", "planar_arm", "parameter_names",
]

_PARAM_KINDS = ("m", "l", "lc", "I", "v", "p")


def parameter_names(n: int) -> tuple[str, ...]:
    """Ordered physical parameter names of an ``n``-link planar chain.

    ``m1..mn, l1..ln, lc1..lcn, I1..In, v1..vn, p1..pn, g``.
    """
    return tuple(f"{k}{i}" for k in _PARAM_KINDS for i in range(1, n + 1)) + ("g",)


@dataclass(frozen=True)
class Link:
    """One link of a planar chain (SI units).

    Parameters
    ----------
    mass : float
        Link mass ``m`` [kg], > 0.
    length : float
        Joint-to-joint length ``l`` [m], > 0.
    com : float, optional
        Joint-to-centre-of-mass distance ``lc`` [m], >= 0; default ``length`` (point mass at the
        distal end, the model printed in the paper's eq. 37).
    inertia : float
        Rotational inertia about the centre of mass ``I`` [kg m²], >= 0 (default 0: point mass).
    viscous : float
        Viscous friction coefficient ``v`` [N m s/rad], >= 0.
    coulomb : float
        Coulomb friction coefficient ``p`` [N m], >= 0.
    """

    mass: float
    length: float
    com: float | None = None
    inertia: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0

    def validated(self, where: str) -> "Link":
        m = _check_real(f"{where}.mass", self.mass, positive=True)
        length = _check_real(f"{where}.length", self.length, positive=True)
        com = length if self.com is None else _check_real(f"{where}.com", self.com, nonnegative=True)
        inertia = _check_real(f"{where}.inertia", self.inertia, nonnegative=True)
        v = _check_real(f"{where}.viscous", self.viscous, nonnegative=True)
        p = _check_real(f"{where}.coulomb", self.coulomb, nonnegative=True)
        return Link(m, length, com, inertia, v, p)


@dataclass(frozen=True)
class ChainDescription:
    """Data description of a planar serial chain of revolute joints."""

    links: tuple[Link, ...]
    gravity: float = 9.81
    name: str = "chain"

    def __post_init__(self):
        links = self.links
        if isinstance(links, Link) or not isinstance(links, (tuple, list)) or len(links) < 1:
            raise InputError("links", "a non-empty sequence of Link", links)
        checked = []
        for i, lk in enumerate(links):
            if not isinstance(lk, Link):
                raise InputError(f"links[{i}]", "a Link", lk)
            checked.append(lk.validated(f"links[{i}]"))
        object.__setattr__(self, "links", tuple(checked))
        object.__setattr__(self, "gravity", _check_real("gravity", self.gravity, nonnegative=True))

    @property
    def n(self) -> int:
        return len(self.links)

    def theta(self) -> np.ndarray:
        """Parameter vector in :func:`parameter_names` order."""
        L = self.links
        vals = ([lk.mass for lk in L] + [lk.length for lk in L] + [lk.com for lk in L]
                + [lk.inertia for lk in L] + [lk.viscous for lk in L] + [lk.coulomb for lk in L]
                + [self.gravity])
        return np.array(vals, dtype=float)

    @classmethod
    def from_theta(cls, n: int, theta, name: str = "chain") -> "ChainDescription":
        th = np.asarray(theta, dtype=float)
        g = lambda k, i: th[_PARAM_KINDS.index(k) * n + i]  # noqa: E731
        links = tuple(Link(g("m", i), g("l", i), g("lc", i), g("I", i), g("v", i), g("p", i))
                      for i in range(n))
        return cls(links, float(th[-1]), name)


# ----------------------------------------------------------------------------------------------
# Symbolic derivation (cached per structure)
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SymbolicDynamics:
    """Symbolic Euler–Lagrange model of an ``n``-link planar chain (parameters kept as symbols).

    Attributes
    ----------
    q, dq : tuple of Symbol
        Joint positions ``q1..qn`` and velocities ``dq1..dqn``.
    v, a : tuple of Symbol
        Regressor arguments (named ``nu_i``, ``alpha_i``): ``M a + C(q, dq) v + G + F = Y pi``.
    theta : tuple of Symbol
        Physical parameters in :attr:`parameter_names` order.
    M, C : Matrix (n, n)
        Inertia matrix and Christoffel Coriolis/centripetal matrix.
    G, F : Matrix (n, 1)
        Gravity and friction (``F_i = v_i dq_i + p_i sign(dq_i)``).
    T, P : Expr
        Kinetic and potential energy.
    Y : Matrix (n, n_base)
        Regressor in ``(q, dq, v, a)``.
    pi : Matrix (n_base, 1)
        Base (lumped) parameters as expressions in ``theta``.
    derive_seconds : float
        Wall time of the derivation.
    """

    n: int
    q: tuple
    dq: tuple
    v: tuple
    a: tuple
    theta: tuple
    parameter_names: tuple
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    F: sp.Matrix
    T: sp.Expr
    P: sp.Expr
    Y: sp.Matrix
    pi: sp.Matrix
    derive_seconds: float = 0.0

    def sym(self, name: str) -> sp.Symbol:
        """The parameter symbol called ``name`` (e.g. ``"m2"``)."""
        try:
            return self.theta[self.parameter_names.index(name)]
        except ValueError:
            raise InputError("parameter name", f"one of {list(self.parameter_names)}", name) from None

    def Mdot(self) -> sp.Matrix:
        """Time derivative of ``M`` along ``dq``."""
        return sp.Matrix(self.n, self.n, lambda i, j: sum(
            sp.diff(self.M[i, j], self.q[k]) * self.dq[k] for k in range(self.n)))


def _rel_angle(q, a: int, b: int):
    """phi_a - phi_b for 0-based link indices a >= b: sum of q_{b+1..a}."""
    return sum(q[b + 1:a + 1], sp.Integer(0))


@functools.lru_cache(maxsize=None)
def derive_dynamics(n: int) -> SymbolicDynamics:
    """Derive the symbolic dynamics of an ``n``-link planar revolute chain (cached per ``n``).

    Parameters
    ----------
    n : int
        Number of links, >= 1.

    Returns
    -------
    SymbolicDynamics
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError("n", "an integer number of links >= 1", n)
    n = int(n)
    t0 = time.perf_counter()
    q = sp.symbols(f"q1:{n + 1}", real=True)
    dq = sp.symbols(f"dq1:{n + 1}", real=True)
    v = sp.symbols(f"nu1:{n + 1}", real=True)
    a = sp.symbols(f"alpha1:{n + 1}", real=True)
    names = parameter_names(n)
    theta = tuple(sp.Symbol(nm, positive=True) if nm[0] in "mlg" else sp.Symbol(nm, nonnegative=True)
                  for nm in names)
    th = dict(zip(names, theta, strict=True))
    m = [th[f"m{i}"] for i in range(1, n + 1)]
    ln = [th[f"l{i}"] for i in range(1, n + 1)]
    lc = [th[f"lc{i}"] for i in range(1, n + 1)]
    inertia = [th[f"I{i}"] for i in range(1, n + 1)]
    visc = [th[f"v{i}"] for i in range(1, n + 1)]
    coul = [th[f"p{i}"] for i in range(1, n + 1)]
    g = th["g"]

    # Inertia in absolute-angle rates: (M_phi)_{ab} = sum_{i>=max(a,b)} m_i L_a^i L_b^i cos(phi_a-phi_b)
    def arm(a_: int, i: int):
        return ln[a_] if a_ < i else lc[i]

    Mphi = sp.zeros(n, n)
    for a_ in range(n):
        for b_ in range(a_ + 1):
            c = sp.cos(_rel_angle(q, a_, b_)) if a_ != b_ else sp.Integer(1)
            s = sum((m[i] * arm(a_, i) * arm(b_, i) for i in range(a_, n)), sp.Integer(0))
            if a_ == b_:
                s += inertia[a_]
            Mphi[a_, b_] = Mphi[b_, a_] = s * c
    Tm = sp.Matrix(n, n, lambda i, j: 1 if j <= i else 0)  # dphi = Tm dq
    M = (Tm.T * Mphi * Tm).applyfunc(sp.expand)

    # Christoffel symbols: C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) dq_i
    dM = [M.diff(qi) for qi in q]
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sp.expand(sum(
                sp.Rational(1, 2) * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * dq[i]
                for i in range(n)))

    # Potential energy and gravity
    phi = [sum(q[:i + 1], sp.Integer(0)) for i in range(n)]
    P = sum((m[i] * g * (sum((ln[j] * sp.sin(phi[j]) for j in range(i)), sp.Integer(0))
                         + lc[i] * sp.sin(phi[i])) for i in range(n)), sp.Integer(0))
    G = sp.Matrix([sp.expand(sp.diff(P, qi)) for qi in q])
    F = sp.Matrix([visc[i] * dq[i] + coul[i] * sp.sign(dq[i]) for i in range(n)])
    dqv = sp.Matrix(dq)
    T = sp.expand(sp.Rational(1, 2) * (dqv.T * M * dqv)[0, 0])

    Y, pi = _regressor(M, C, G, F, q, dq, v, a, theta)
    return SymbolicDynamics(n, q, dq, v, a, theta, names, M, C, G, F, T, sp.expand(P), Y, pi,
                            time.perf_counter() - t0)


def _regressor(M, C, G, F, q, dq, v, a, theta):
    """Linear-in-parameters form ``M a + C v + G + F = Y pi`` with grouped base parameters."""
    n = len(q)
    expr = (M * sp.Matrix(a) + C * sp.Matrix(v) + G + F).applyfunc(sp.expand)
    cols: dict = {}
    order = []
    for i in range(n):
        poly = sp.Poly(expr[i], *theta)
        for monom, coeff in poly.terms():
            mono = sp.Mul(*[s ** k for s, k in zip(theta, monom, strict=True)])
            if mono not in cols:
                cols[mono] = [sp.Integer(0)] * n
                order.append(mono)
            cols[mono][i] += coeff
    # group monomials whose columns are rational multiples of each other
    rng = np.random.default_rng(12345)
    args = list(q) + list(dq) + list(v) + list(a)
    pts = [dict(zip(args, rng.uniform(-2.0, 2.0, len(args)), strict=True)) for _ in range(3)]

    def num(col):
        return np.array([[complex(sp.N(c.subs(p), 30)).real for c in col] for p in pts]).ravel()

    nums = {mono: num(cols[mono]) for mono in order}
    groups: list[tuple[sp.Expr, list]] = []  # (representative mono, [(mono, ratio)])
    for mono in order:
        x = nums[mono]
        placed = False
        for rep, members in groups:
            y = nums[rep]
            j = int(np.argmax(np.abs(y)))
            r = x[j] / y[j]
            if np.allclose(x, r * y, rtol=1e-10, atol=1e-12):
                rr = sp.nsimplify(r, rational=True, tolerance=1e-12)
                if all(sp.expand(cx - rr * cy) == 0 for cx, cy in zip(cols[mono], cols[rep], strict=True)):
                    members.append((mono, rr))
                    placed = True
                    break
        if not placed:
            groups.append((mono, [(mono, sp.Integer(1))]))
    Y = sp.Matrix(n, len(groups), lambda i, j: cols[groups[j][0]][i])
    pi = sp.Matrix([sum((r * mono for mono, r in members), sp.Integer(0)) for _, members in groups])
    return Y, pi


@functools.lru_cache(maxsize=None)
def planar_model(n: int) -> DynamicsModel:
    """The planar Euler–Lagrange chain as a :class:`~rctc.model.interface.DynamicsModel` (cached
    per ``n``; no nominal parameters: :attr:`Manipulator.model` adds its own ``theta0``).

    Same SymPy objects as :func:`derive_dynamics`; revolute joints with range ``[-pi, pi]``;
    ``structure_key = ("planar", n)`` (the derivation depends on nothing else).
    """
    sd = derive_dynamics(n)
    return make_model(source="planar", structure_key=("planar", sd.n),
                      parameter_names=sd.parameter_names, q=sd.q, dq=sd.dq, v=sd.v, a=sd.a,
                      theta=sd.theta, M=sd.M, C=sd.C, G=sd.G, F=sd.F, Y=sd.Y, pi=sd.pi)


# ----------------------------------------------------------------------------------------------
# Compilation (cached per structure)
# ----------------------------------------------------------------------------------------------
def _lambdify_flat(args, exprs):
    return sp.lambdify(args, list(exprs), modules="numpy", cse=True)


@functools.lru_cache(maxsize=None)
def _compiled(n: int) -> SimpleNamespace:
    t0 = time.perf_counter()
    sd = derive_dynamics(n)
    q, dq, v, a, th = list(sd.q), list(sd.dq), list(sd.v), list(sd.a), list(sd.theta)
    ns = SimpleNamespace()
    ns.M = _lambdify_flat(q + th, list(sd.M))
    ns.C = _lambdify_flat(q + dq + th, list(sd.C))
    ns.G = _lambdify_flat(q + th, list(sd.G))
    ns.F = _lambdify_flat(dq + th, list(sd.F))
    ns.Y = _lambdify_flat(q + dq + v + a, list(sd.Y))
    ns.pi = _lambdify_flat(th, list(sd.pi))
    ns.fd_coef, ns.fd_state, ns.fd_n_coef = _forward_dynamics_kernel(sd)
    ns.compile_seconds = time.perf_counter() - t0
    return ns


def _forward_dynamics_kernel(sd: SymbolicDynamics):
    """Fused NumPy kernel for forward dynamics (speed: one pass, few array operations).

    Every entry of the lower triangle of ``M`` and of ``tau - C dq - F - G`` is written as a
    polynomial in ``s_i = sin q_i``, ``c_i = cos q_i``, ``dq_i``, ``tau_i``, ``sign(dq_i)`` whose
    coefficients depend only on ``theta``.  ``coef(theta...)`` evaluates the distinct coefficients
    (scalar work for a single parameter set), ``state(k..., s..., c..., dq..., tau..., sg...)`` the
    entries (common subexpressions shared).  Only ``2 n`` trigonometric evaluations per state.
    """
    n = sd.n
    tau = sp.symbols(f"tau1:{n + 1}", real=True)
    s = sp.symbols(f"s1:{n + 1}", real=True)
    c = sp.symbols(f"c1:{n + 1}", real=True)
    sg = sp.symbols(f"sg1:{n + 1}", real=True)
    rhs = sp.Matrix(tau) - sd.C * sp.Matrix(sd.dq) - sd.F - sd.G
    exprs = [sd.M[i, j] for i in range(n) for j in range(i + 1)] + list(rhs)
    rep = {}
    for qi, si, ci, dqi, sgi in zip(sd.q, s, c, sd.dq, sg, strict=True):
        rep[sp.sin(qi)] = si
        rep[sp.cos(qi)] = ci
        rep[sp.sign(dqi)] = sgi
    state = list(s) + list(c) + list(sd.dq) + list(tau) + list(sg)
    dq_products = [sd.dq[i] * sd.dq[j] for i in range(n) for j in range(i, n)]
    coeffs: dict = {}
    out = []
    for e in exprs:
        poly = sp.Poly(sp.expand(sp.expand_trig(e)).xreplace(rep), *state)
        terms = []
        for mon, co in poly.terms():
            if co.is_number:
                k = co
            else:
                if co not in coeffs:
                    coeffs[co] = sp.Symbol(f"_k{len(coeffs)}")
                k = coeffs[co]
            terms.append(k * sp.Mul(*[v ** p for v, p in zip(state, mon, strict=True)]))
        # group by velocity products (fewer array operations than the flat sum)
        out.append(sp.collect(sp.Add(*terms), dq_products))
    ks = list(coeffs.values())
    coef = sp.lambdify(list(sd.theta), list(coeffs.keys()), modules="numpy", cse=True)
    fstate = sp.lambdify(ks + state, out, modules="numpy", cse=True)
    return coef, fstate, len(ks)


def _sincos(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sin x, cos x)`` from one ``tan(x/2)``: about half the cost of ``np.sin`` + ``np.cos``
    on this kind of machine, within 2.3e-16 of them (measured on 1e6 points in [-50, 50]).
    Finite for every finite ``x``: ``tan`` of a double never overflows its square."""
    t = np.tan(0.5 * x)
    t2 = t * t
    d = 1.0 / (1.0 + t2)
    return 2.0 * t * d, (1.0 - t2) * d


def _ldl_solve(Ml: dict, b: list, n: int):
    """Solve ``M x = b`` for symmetric ``M`` (lower entries ``Ml[i, j]``, i >= j) by an unrolled
    LDL^T factorisation over batched arrays; returns ``(x list, pivots list)``."""
    L: dict = {}
    LD: dict = {}  # L[i, k] * D[k]
    D = [None] * n
    inv = [None] * n
    for j in range(n):
        d = Ml[j, j]
        for k in range(j):
            d = d - L[j, k] * LD[j, k]
        D[j] = d
        inv[j] = 1.0 / d
        for i in range(j + 1, n):
            t = Ml[i, j]
            for k in range(j):
                t = t - L[i, k] * LD[j, k]
            LD[i, j] = t
            L[i, j] = t * inv[j]
    y = list(b)
    for i in range(n):
        for k in range(i):
            y[i] = y[i] - L[i, k] * y[k]
    x = [None] * n
    for i in reversed(range(n)):
        xi = y[i] * inv[i]
        for k in range(i + 1, n):
            xi = xi - L[k, i] * x[k]
        x[i] = xi
    return x, D


@functools.lru_cache(maxsize=None)
def _casadi_of(model: DynamicsModel) -> SimpleNamespace:
    return casadi_functions(model)   # cached per structure_key (DynamicsModel equality)


class _CasadiArm:
    """``arm.casadi``: the CasADi functions of :func:`rctc.model.interface.casadi_functions` with the
    call signatures of the NumPy methods (``theta`` optional, default the arm's parameters).

    Arguments may be numbers, NumPy arrays or CasADi ``SX``/``MX``; results are CasADi matrices.
    The raw ``casadi.Function`` objects (shared per structure) are in :attr:`functions`.
    """

    def __init__(self, model: DynamicsModel, theta: np.ndarray):
        self._model = model
        self._theta0 = theta

    @property
    def functions(self) -> SimpleNamespace:
        """The ``casadi.Function`` objects of the structure (built on first use, then shared)."""
        return _casadi_of(self._model)

    def _th(self, theta):
        return self._theta0 if theta is None else theta

    def M(self, q, theta=None):
        return self.functions.M(q, self._th(theta))

    def C(self, q, dq, theta=None):
        return self.functions.C(q, dq, self._th(theta))

    def G(self, q, theta=None):
        return self.functions.G(q, self._th(theta))

    def F(self, dq, theta=None):
        return self.functions.F(dq, self._th(theta))

    def inverse_dynamics(self, q, dq, ddq, theta=None):
        return self.functions.inverse_dynamics(q, dq, ddq, self._th(theta))

    def forward_dynamics(self, q, dq, tau, theta=None):
        return self.functions.forward_dynamics(q, dq, tau, self._th(theta))


_stack = stack_outputs


class Manipulator:
    """A planar chain with bound parameters and compiled numeric functions.

    The symbolic derivation and the compilation are shared by all manipulators with the same
    number of links.  Every numeric method broadcasts over leading axes; ``theta`` (shape
    ``(..., p)``) overrides the manipulator's own parameters (use it for batches of parameter sets
    from an uncertainty box).

    Parameters
    ----------
    description : ChainDescription
    """

    def __init__(self, description: ChainDescription):
        if not isinstance(description, ChainDescription):
            raise InputError("description", "a ChainDescription", description)
        self.description = description
        self.n = description.n
        self._fns = _compiled(self.n)
        self.theta = description.theta()
        self.theta.setflags(write=False)
        #: the :class:`~rctc.model.interface.DynamicsModel` every stage consumes (``theta0`` = theta)
        self.model: DynamicsModel = planar_model(self.n).with_theta0(self.theta)
        self._casadi = _CasadiArm(self.model, self.theta)

    # -- names and parameters ------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.description.name

    @property
    def symbolic(self) -> SymbolicDynamics:
        return derive_dynamics(self.n)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return parameter_names(self.n)

    @property
    def n_base(self) -> int:
        return self.symbolic.pi.rows

    @property
    def casadi(self) -> _CasadiArm:
        """CasADi versions of :meth:`M`, :meth:`C`, :meth:`G`, :meth:`F`, :meth:`inverse_dynamics`
        and :meth:`forward_dynamics` with the same signatures (``theta`` optional), generated from
        ``self.model.dynamics``; the shared ``casadi.Function`` objects are ``.casadi.functions``."""
        return self._casadi

    def params(self, **overrides) -> np.ndarray:
        """Full parameter vector with named overrides, e.g. ``arm.params(m2=2.3)``."""
        th = self.theta.copy()
        names = self.parameter_names
        for k, val in overrides.items():
            if k not in names:
                raise InputError("parameter name", f"one of {list(names)}", k)
            th[names.index(k)] = _check_real(k, val)
        return th

    def with_params(self, **overrides) -> "Manipulator":
        """A new manipulator with some physical parameters replaced (validated)."""
        return Manipulator(ChainDescription.from_theta(self.n, self.params(**overrides), self.name))

    def __repr__(self) -> str:
        return f"Manipulator(name={self.name!r}, n={self.n})"

    # -- argument handling ----------------------------------------------------------------------
    def _arr(self, name: str, x, width: int) -> np.ndarray:
        return real_array(name, x, width)

    _batch = staticmethod(batch_shape)

    def _theta(self, theta) -> np.ndarray:
        if theta is None:
            return self.theta
        return self._arr("theta", theta, len(self.theta))

    # -- dynamics ----------------------------------------------------------------------------------
    def M(self, q, theta=None) -> np.ndarray:
        """Inertia matrix, shape ``(..., n, n)`` [kg m²]."""
        q, th = self._arr("q", q, self.n), self._theta(theta)
        shape = self._batch(q=q, theta=th)
        return _stack(self._fns.M(*np.moveaxis(q, -1, 0), *np.moveaxis(th, -1, 0)), shape,
                      (self.n, self.n))

    def C(self, q, dq, theta=None) -> np.ndarray:
        """Christoffel Coriolis/centripetal matrix, shape ``(..., n, n)``."""
        q, dq, th = self._arr("q", q, self.n), self._arr("dq", dq, self.n), self._theta(theta)
        shape = self._batch(q=q, dq=dq, theta=th)
        return _stack(self._fns.C(*np.moveaxis(q, -1, 0), *np.moveaxis(dq, -1, 0),
                                  *np.moveaxis(th, -1, 0)), shape, (self.n, self.n))

    def G(self, q, theta=None) -> np.ndarray:
        """Gravity torque, shape ``(..., n)`` [N m]."""
        q, th = self._arr("q", q, self.n), self._theta(theta)
        shape = self._batch(q=q, theta=th)
        return _stack(self._fns.G(*np.moveaxis(q, -1, 0), *np.moveaxis(th, -1, 0)), shape, (self.n,))

    def F(self, dq, theta=None) -> np.ndarray:
        """Friction torque ``v dq + p sign(dq)``, shape ``(..., n)`` [N m] (``sign(0) = 0``)."""
        dq, th = self._arr("dq", dq, self.n), self._theta(theta)
        shape = self._batch(dq=dq, theta=th)
        return _stack(self._fns.F(*np.moveaxis(dq, -1, 0), *np.moveaxis(th, -1, 0)), shape, (self.n,))

    def regressor(self, q, dq, v, a) -> np.ndarray:
        """Regressor ``Y(q, dq, v, a)``, shape ``(..., n, n_base)``: ``M a + C(q,dq) v + G + F = Y pi``."""
        q, dq = self._arr("q", q, self.n), self._arr("dq", dq, self.n)
        v, a = self._arr("v", v, self.n), self._arr("a", a, self.n)
        shape = self._batch(q=q, dq=dq, v=v, a=a)
        vals = self._fns.Y(*np.moveaxis(q, -1, 0), *np.moveaxis(dq, -1, 0), *np.moveaxis(v, -1, 0),
                           *np.moveaxis(a, -1, 0))
        return _stack(vals, shape, (self.n, self.n_base))

    def base_parameters(self, theta=None) -> np.ndarray:
        """Base parameters ``pi(theta)``, shape ``(..., n_base)``."""
        th = self._theta(theta)
        return _stack(self._fns.pi(*np.moveaxis(th, -1, 0)), th.shape[:-1], (self.n_base,))

    def inverse_dynamics(self, q, dq, ddq, theta=None) -> np.ndarray:
        """Joint torque ``tau = M ddq + C dq + F + G``, shape ``(..., n)`` [N m]."""
        ddq = self._arr("ddq", ddq, self.n)
        self._batch(q=self._arr("q", q, self.n), dq=self._arr("dq", dq, self.n), ddq=ddq,
                    theta=self._theta(theta))
        M = self.M(q, theta)
        return (np.einsum("...ij,...j->...i", M, ddq)
                + np.einsum("...ij,...j->...i", self.C(q, dq, theta), np.asarray(dq, float))
                + self.F(dq, theta) + self.G(q, theta))

    def forward_dynamics(self, q, dq, tau, theta=None) -> np.ndarray:
        """Joint acceleration ``ddq = M^-1 (tau - C dq - F - G)``, shape ``(..., n)`` [rad/s²].

        Evaluated by a fused kernel (one pass over the batch, unrolled LDL^T solve, valid because
        ``M`` is symmetric positive definite); batches with a non-positive pivot fall back to
        ``numpy.linalg.solve``.
        """
        q = self._arr("q", q, self.n)
        tau = self._arr("tau", tau, self.n)
        dq_a = self._arr("dq", dq, self.n)
        th = self._theta(theta)
        shape = self._batch(q=q, dq=dq_a, tau=tau, theta=th)
        n = self.n
        if n <= 6:
            k = self._fns.fd_coef(*np.moveaxis(th, -1, 0))
            if th.ndim == 1:
                k = [float(x) for x in k]
            # contiguous per-joint rows: numpy's vectorised loops (trig especially) need them
            qT = np.ascontiguousarray(np.moveaxis(q, -1, 0))
            dqT = np.ascontiguousarray(np.moveaxis(dq_a, -1, 0))
            sq, cq = _sincos(qT)
            vals = self._fns.fd_state(*k, *sq, *cq, *dqT,
                                      *np.ascontiguousarray(np.moveaxis(tau, -1, 0)),
                                      *np.sign(dqT))
            Ml, idx = {}, 0
            for i in range(n):
                for j in range(i + 1):
                    Ml[i, j] = vals[idx]
                    idx += 1
            x, D = _ldl_solve(Ml, vals[idx:], n)
            if all(np.all(np.asarray(d) > 0) for d in D):
                return _stack(x, shape, (n,))
        M = self.M(q, theta)
        rhs = tau - np.einsum("...ij,...j->...i", self.C(q, dq_a, theta), dq_a) \
            - self.F(dq_a, theta) - self.G(q, theta)
        M = np.broadcast_to(M, shape + (n, n))
        rhs = np.broadcast_to(rhs, shape + (n,))
        return np.linalg.solve(M, rhs[..., None])[..., 0]


def planar_arm(masses: Sequence[float], lengths: Sequence[float], coms: Sequence[float] | None = None,
               inertias: Sequence[float] | None = None, viscous: Sequence[float] | None = None,
               coulomb: Sequence[float] | None = None, gravity: float = 9.81,
               name: str = "planar_arm") -> Manipulator:
    """Build a planar arm from per-link sequences (see :class:`Link` for units and defaults)."""
    for nm, x in (("masses", masses), ("lengths", lengths)):
        if np.ndim(x) != 1 or len(x) < 1:
            raise InputError(nm, "a non-empty sequence with one value per link", x)
    n = len(masses)
    if len(lengths) != n:
        raise InputError("lengths", f"{n} values (one per link, like masses)", list(lengths))

    def col(x, nm, default):
        if x is None:
            return [default] * n
        if np.ndim(x) != 1 or len(x) != n:
            raise InputError(nm, f"{n} values (one per link)", x)
        return list(x)

    cs = col(coms, "coms", None)
    links = tuple(Link(m, length, c, i, v, p) for m, length, c, i, v, p in zip(
        masses, lengths, cs, col(inertias, "inertias", 0.0), col(viscous, "viscous", 0.0),
        col(coulomb, "coulomb", 0.0), strict=True))
    return Manipulator(ChainDescription(links, gravity, name))


def paper_arm(lc: Sequence[float] | None = None) -> Manipulator:
    """The two-link arm of the paper, Section 5.

    ``m1 = 10 kg, m2 = 2 kg, l1 = 1.1 m, l2 = 0.8 m, v1 = v2 = 10, p1 = p2 = 30, g = 9.81``.
    The paper does not print ``Lc1, Lc2``; its inertia matrix (eq. 37, ``A11 = m1 l1² + m2(...)``)
    is that of point masses at the link ends, so the default is ``lc = (l1, l2)`` and ``I = 0``.

    Parameters
    ----------
    lc : (2,) sequence of float, optional
        Override of the centre-of-mass distances [m].
    """
    coms = (1.1, 0.8) if lc is None else tuple(lc)
    return planar_arm((10.0, 2.0), (1.1, 0.8), coms, (0.0, 0.0), (10.0, 10.0), (30.0, 30.0),
                      9.81, name="paper_arm")
