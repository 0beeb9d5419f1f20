"""Structural properties of manipulator models, proved symbolically or checked numerically.

Each check returns a :class:`PropertyResult` (``status``, ``message``, ``numbers``); a property
that does not hold is a *status* (``"failed"``), never an exception.  Only bad input raises
(:class:`~rctc.errors.InputError`).

Verbs: ``prove_*`` work on the symbolic model with exact SymPy arithmetic (status ``"proved"``,
``"failed"`` or ``"inconclusive"``); ``check_*`` evaluate the compiled numeric model at seeded
random samples (status ``"passed"`` or ``"failed"``).

Properties (paper = Ahmed, Mary, Jasim, Section 4, eqs. 18-20):

* ``M(q)`` symmetric positive definite (needed for ``V = S^T M S / 2``, eq. 18, to be a Lyapunov
  function);
* ``dM/dt - 2 C`` skew-symmetric, i.e. ``x^T (dM/dt - 2 C) x = 0`` for *every* ``x`` -- the step
  ``S^T M dS + S^T dM/dt S / 2 = S^T M dS + S^T C S`` of eq. (20) uses it with ``x = S``;
* energy balance: with ``tau = 0`` and no friction, ``dE/dt = 0`` for ``E = T + P``; symbolically
  ``dq^T (M ddq + C dq + G) = dT/dt + dP/dt`` for every ``ddq``;
* the linear-in-parameters form ``M a + C v + G + F = Y(q, dq, v, a) pi(theta)``;
* ``G = dP/dq``.

Units: SI (rad, rad/s, kg, m, N m, J).

Trigonometric identities are decided exactly (:func:`trig_is_zero`): after expanding every
``sin``/``cos`` of a sum into products of ``s_i = sin q_i`` and ``c_i = cos q_i``, the expression is
a polynomial in ``(s_i, c_i)`` and is reduced to the unique normal form with ``deg_{s_i} <= 1``
using ``s_i^2 = 1 - c_i^2``; the identity holds for all real ``q`` iff that normal form is 0.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import sympy as sp
from sympy.core.sympify import _sympify

from rctc.errors import InputError
from rctc.model.planar import Manipulator, SymbolicDynamics, derive_dynamics

__all__ = [
    "PropertyResult", "PropertyReport", "trig_normal_form", "trig_is_zero",
    "prove_mass_matrix_spd", "check_mass_matrix_spd",
    "prove_skew_symmetry", "check_skew_symmetry",
    "prove_coriolis_vector", "check_coriolis_vector",
    "prove_energy_balance", "check_energy_balance",
    "prove_regressor_identity", "check_regressor_identity",
    "prove_gravity_gradient", "check_properties",
]

STATUSES = ("proved", "passed", "failed", "inconclusive")


# ----------------------------------------------------------------------------------------------
# Result objects
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PropertyResult:
    """Outcome of one property check.

    Attributes
    ----------
    name : str
        Property, e.g. ``"skew_symmetry"``.
    status : str
        ``"proved"`` (exact symbolic identity), ``"passed"`` (numeric, within tolerance at every
        sample), ``"failed"`` (a counterexample was found) or ``"inconclusive"``.
    method : str
        ``"symbolic"`` or ``"numeric"``.
    message : str
        One human-readable sentence (what was shown, or the counterexample).
    numbers : dict
        The measured numbers (max errors, tolerances, sample counts, eigenvalue ranges, ...).
    counterexample : dict or None
        A state at which the property fails (numeric values), if one was found.
    residual : sympy expression or None
        For symbolic checks: the exact residual in normal form (``0`` when proved).
    """

    name: str
    status: str
    method: str
    message: str
    numbers: dict = field(default_factory=dict)
    counterexample: dict | None = None
    residual: Any = None

    def __post_init__(self):
        if self.status not in STATUSES:  # pragma: no cover - programming error
            raise ValueError(f"unknown status {self.status!r}")

    @property
    def ok(self) -> bool:
        """True when the property holds (``proved`` or ``passed``)."""
        return self.status in ("proved", "passed")

    def to_dict(self) -> dict:
        out = {"name": self.name, "status": self.status, "method": self.method,
               "message": self.message, "numbers": _jsonable(self.numbers)}
        if self.counterexample is not None:
            out["counterexample"] = _jsonable(self.counterexample)
        if self.residual is not None:
            out["residual"] = str(self.residual)
        return out


@dataclass(frozen=True)
class PropertyReport:
    """All property checks of one model (see :func:`check_properties`)."""

    model: str
    results: tuple

    @property
    def status(self) -> str:
        """``"passed"`` when every property holds, else ``"failed"``."""
        return "passed" if all(r.ok for r in self.results) else "failed"

    @property
    def ok(self) -> bool:
        return self.status == "passed"

    def __getitem__(self, key: str) -> PropertyResult:
        for r in self.results:
            if f"{r.name}/{r.method}" == key or r.name == key:
                return r
        raise KeyError(key)

    def to_dict(self) -> dict:
        return {"model": self.model, "status": self.status,
                "results": [r.to_dict() for r in self.results]}

    def to_markdown(self) -> str:
        lines = ["| property | method | status | key numbers |", "|---|---|---|---|"]
        for r in self.results:
            keys = ", ".join(f"{k} = {_fmt(v)}" for k, v in r.numbers.items()
                             if isinstance(v, (int, float, np.floating, np.integer)))
            lines.append(f"| {r.name} | {r.method} | {r.status} | {keys} |")
        return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.3g}"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, sp.Basic):
        return str(x)
    return x


# ----------------------------------------------------------------------------------------------
# Exact trigonometric zero test
# ----------------------------------------------------------------------------------------------
def trig_normal_form(expr, angles) -> sp.Expr:
    """Unique normal form of a polynomial in ``sin``/``cos`` of sums of ``angles``.

    Sines and cosines of sums and integer multiples of the angles are expanded; the result is
    written as a polynomial in ``s_i = sin(q_i)``, ``c_i = cos(q_i)`` of degree <= 1 in every
    ``s_i`` (using ``s_i^2 = 1 - c_i^2``) and returned with ``sin(q_i)``/``cos(q_i)`` put back.
    Two trigonometric polynomials are equal for all real angles iff their normal forms are equal.
    Other symbols (parameters, velocities, ``sign(dq_i)``) are treated as coefficients.

    Parameters
    ----------
    expr : sympy expression (or a Python number; strings are refused)
    angles : sequence of Symbol
        The angle symbols ``q_i``.
    """
    expr = _sympify(expr)   # strict: SymPy objects and numbers only, a string is refused
    angles = tuple(angles)
    if not angles:
        return sp.expand(expr)
    expr = sp.expand_trig(sp.expand(expr))
    s = sp.symbols(f"_s0:{len(angles)}")
    c = sp.symbols(f"_c0:{len(angles)}")
    rep = {}
    for qi, si, ci in zip(angles, s, c, strict=True):
        rep[sp.sin(qi)] = si
        rep[sp.cos(qi)] = ci
    poly_expr = sp.expand(expr.xreplace(rep))
    leftover = [f for f in poly_expr.atoms(sp.sin, sp.cos)
                if f.args[0].free_symbols & set(angles)]
    if leftover:
        raise InputError("expr", "a polynomial in sin/cos of sums of the joint angles",
                         sorted(map(str, leftover)))
    num, den = sp.fraction(sp.together(poly_expr))
    poly = sp.Poly(sp.expand(num), *s, *c)
    k = len(angles)
    out = sp.Integer(0)
    for monom, coeff in poly.terms():
        term = coeff
        for i in range(k):
            e_s, e_c = monom[i], monom[k + i]
            term *= s[i] ** (e_s % 2) * (1 - c[i] ** 2) ** (e_s // 2) * c[i] ** e_c
        out += term
    out = sp.expand(out)
    back = {}
    for qi, si, ci in zip(angles, s, c, strict=True):
        back[si] = sp.sin(qi)
        back[ci] = sp.cos(qi)
    return sp.expand(out.xreplace(back) / den)


def trig_is_zero(expr, angles) -> bool:
    """True iff ``expr`` vanishes identically for all real ``angles`` (exact, see module doc)."""
    return trig_normal_form(expr, angles) == 0


def _matrix_normal_form(mat: sp.Matrix, angles) -> sp.Matrix:
    return mat.applyfunc(lambda e: trig_normal_form(e, angles))


# ----------------------------------------------------------------------------------------------
# Argument handling
# ----------------------------------------------------------------------------------------------
def _symbolic(model) -> SymbolicDynamics:
    if isinstance(model, Manipulator):
        return model.symbolic
    if isinstance(model, SymbolicDynamics):
        return model
    raise InputError("model", "a Manipulator or a SymbolicDynamics", type(model).__name__)


def _manipulator(model) -> Manipulator:
    if isinstance(model, Manipulator):
        return model
    raise InputError("model", "a Manipulator (numeric checks need bound parameters)",
                     type(model).__name__)


def _rng(rng) -> np.random.Generator:
    if rng is None:
        return np.random.default_rng(0)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    if isinstance(rng, np.random.Generator):
        return rng
    raise InputError("rng", "a numpy.random.Generator, an int seed or None", rng)


def _positive_int(name: str, x) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1:
        raise InputError(name, "a positive integer", x)
    return int(x)


def _positive_float(name: str, x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError(name, "a positive finite number", x) from None
    if isinstance(x, bool) or not math.isfinite(v) or v <= 0:
        raise InputError(name, "a positive finite number", x)
    return v


def _thetas(manip: Manipulator, box, theta, size: int, rng) -> np.ndarray:
    """Parameter sets ``(size, p)``: from ``box.sample``, a given ``theta`` or the nominal."""
    p = len(manip.parameter_names)
    if box is not None and theta is not None:
        raise InputError("theta", "None when box is given (give one of box, theta)", "both given")
    if box is not None:
        x = np.asarray(box.sample(rng, size), dtype=float)
        return np.asarray(box.full(x), dtype=float).reshape(size, p)
    if theta is None:
        return np.broadcast_to(manip.theta, (size, p))
    th = np.asarray(theta, dtype=float)
    if th.shape != (p,) and th.shape != (size, p):
        raise InputError("theta", f"an array of shape ({p},) or ({size}, {p})", th.shape)
    if not np.all(np.isfinite(th)):
        raise InputError("theta", "finite values", "array containing NaN or inf")
    return np.broadcast_to(th, (size, p))


def _states(rng, size: int, n: int, dq_max: float) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(-np.pi, np.pi, (size, n))
    dq = rng.uniform(-dq_max, dq_max, (size, n))
    return q, dq


@functools.lru_cache(maxsize=None)
def _compiled_extras(n: int):
    """``Mdot(q, dq, theta)`` and ``P(q, theta)`` lambdified once per structure."""
    sd = derive_dynamics(n)
    q, dq, th = list(sd.q), list(sd.dq), list(sd.theta)
    Mdot = sp.lambdify(q + dq + th, list(sd.Mdot()), modules="numpy", cse=True)
    P = sp.lambdify(q + th, [sd.P], modules="numpy", cse=True)
    return Mdot, P


def _bcast(vals, shape, out_shape):
    full = [np.broadcast_to(np.asarray(x, dtype=float), shape) for x in vals]
    return np.stack(full, axis=-1).reshape(shape + out_shape)


def _Mdot(manip: Manipulator, q, dq, theta) -> np.ndarray:
    f, _ = _compiled_extras(manip.n)
    shape = np.broadcast_shapes(q.shape[:-1], dq.shape[:-1], theta.shape[:-1])
    vals = f(*np.moveaxis(q, -1, 0), *np.moveaxis(dq, -1, 0), *np.moveaxis(theta, -1, 0))
    return _bcast(vals, shape, (manip.n, manip.n))


def _P(manip: Manipulator, q, theta) -> np.ndarray:
    _, f = _compiled_extras(manip.n)
    shape = np.broadcast_shapes(q.shape[:-1], theta.shape[:-1])
    return _bcast(f(*np.moveaxis(q, -1, 0), *np.moveaxis(theta, -1, 0)), shape, ())


def _state_dict(**kw) -> dict:
    return {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in kw.items()}


# ----------------------------------------------------------------------------------------------
# M symmetric positive definite
# ----------------------------------------------------------------------------------------------
def _planar_gram(sd: SymbolicDynamics):
    """Independent planar-chain kinematics: ``2T = sum_i m_i |v_ci|^2 + I_i w_i^2``."""
    n = sd.n
    th = dict(zip(sd.parameter_names, sd.theta, strict=True))
    q, dq = sd.q, sd.dq
    x = y = sp.Integer(0)  # position of joint i
    total = sp.Integer(0)
    phi = sp.Integer(0)
    for i in range(1, n + 1):
        phi = phi + q[i - 1]
        cx = x + th[f"lc{i}"] * sp.cos(phi)
        cy = y + th[f"lc{i}"] * sp.sin(phi)
        vx = sum((sp.diff(cx, q[k]) * dq[k] for k in range(n)), sp.Integer(0))
        vy = sum((sp.diff(cy, q[k]) * dq[k] for k in range(n)), sp.Integer(0))
        w = sum(dq[:i], sp.Integer(0))
        total += th[f"m{i}"] * (vx ** 2 + vy ** 2) + th[f"I{i}"] * w ** 2
        x = x + th[f"l{i}"] * sp.cos(phi)
        y = y + th[f"l{i}"] * sp.sin(phi)
    return total


def prove_mass_matrix_spd(model) -> PropertyResult:
    """Prove ``M(q) = M(q)^T > 0`` for all ``q`` (symbolic, for a derived planar chain).

    Symmetry is checked entry by entry.  Positive definiteness: SymPy verifies exactly that
    ``dq^T M dq = sum_i m_i |v_ci|^2 + I_i (dq_1 + ... + dq_i)^2`` with the centre-of-mass
    velocities ``v_ci`` computed from the chain's kinematics (independently of the Lagrangian
    derivation), i.e. ``M = J^T D J`` with ``D = diag(m_i, m_i, I_i) >= 0``.  If every link has
    ``m_i > 0`` and ``lc_i > 0``, or ``I_i > 0``, then ``dq^T M dq = 0`` forces ``dq_1 = 0``,
    then ``dq_2 = 0``, ... (link by link from the base), so ``M`` is positive definite for every
    ``q``.  For a :class:`Manipulator` the parameter condition is checked on its values.

    Parameters
    ----------
    model : Manipulator or SymbolicDynamics

    References
    ----------
    Paper eq. (18) (``V = S^T M S / 2`` must be positive definite in ``S``).
    """
    sd = _symbolic(model)
    asym = _matrix_normal_form(sd.M - sd.M.T, sd.q)
    if asym != sp.zeros(sd.n, sd.n):
        return PropertyResult("mass_matrix_spd", "failed", "symbolic",
                              "M(q) is not symmetric: M - M^T = " + str(asym), residual=asym)
    dqv = sp.Matrix(sd.dq)
    quad = sp.expand((dqv.T * sd.M * dqv)[0, 0])
    resid = trig_normal_form(quad - _planar_gram(sd), sd.q)
    if resid != 0:
        return PropertyResult(
            "mass_matrix_spd", "inconclusive", "symbolic",
            "dq^T M dq differs from the planar-chain kinetic energy sum of squares; "
            "positive definiteness not proved symbolically (use check_mass_matrix_spd)",
            residual=resid)
    numbers = {"n": sd.n}
    msg = ("M(q) is symmetric and dq^T M(q) dq = sum_i m_i |v_ci|^2 + I_i w_i^2 exactly (SymPy); "
           "hence M(q) > 0 for all q whenever every link has m_i > 0 and lc_i > 0, or I_i > 0")
    if isinstance(model, Manipulator):
        th = dict(zip(model.parameter_names, model.theta, strict=True))
        bad = [i for i in range(1, sd.n + 1)
               if not ((th[f"m{i}"] > 0 and th[f"lc{i}"] > 0) or th[f"I{i}"] > 0)]
        numbers["links_violating_condition"] = bad
        if bad:
            return PropertyResult(
                "mass_matrix_spd", "inconclusive", "symbolic",
                f"M = J^T D J holds but links {bad} have lc_i = 0 and I_i = 0: M may be singular",
                numbers, residual=sp.Integer(0))
        msg += "; the condition holds for this manipulator's parameters"
    return PropertyResult("mass_matrix_spd", "proved", "symbolic", msg, numbers,
                          residual=sp.Integer(0))


def check_mass_matrix_spd(manip: Manipulator, *, box=None, theta=None, n_samples: int = 1000,
                          rng=None, atol: float = 1e-12) -> PropertyResult:
    """Check ``M(q, theta)`` symmetric positive definite at seeded random ``q`` (and ``theta``).

    Parameters
    ----------
    manip : Manipulator
    box : ParameterBox, optional
        Sample ``theta`` from the box (default: the manipulator's own parameters).
    theta : (p,) or (n_samples, p) array, optional
        Explicit parameter set(s) instead of ``box``.
    n_samples : int
        Number of random configurations ``q ~ U(-pi, pi)^n``.
    rng : numpy.random.Generator or int, optional
        Default ``default_rng(0)``.
    atol : float
        Tolerance on ``max |M - M^T|`` [kg m²].
    """
    manip = _manipulator(manip)
    n_samples = _positive_int("n_samples", n_samples)
    atol = _positive_float("atol", atol)
    rng = _rng(rng)
    th = _thetas(manip, box, theta, n_samples, rng)
    q = rng.uniform(-np.pi, np.pi, (n_samples, manip.n))
    M = manip.M(q, th)
    asym = float(np.max(np.abs(M - np.swapaxes(M, -1, -2))))
    eig = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, -1, -2)))
    lo, hi = eig[:, 0], eig[:, -1]
    k = int(np.argmin(lo))
    numbers = {"n_samples": n_samples, "max_asymmetry": asym, "atol": atol,
               "min_eigenvalue": float(lo.min()), "max_eigenvalue": float(hi.max()),
               "max_condition_number": float(np.max(hi / np.where(lo > 0, lo, np.nan)))
               if np.all(lo > 0) else float("inf")}
    if asym > atol or lo[k] <= 0:
        what = "not symmetric" if asym > atol else "not positive definite"
        return PropertyResult(
            "mass_matrix_spd", "failed", "numeric",
            f"M(q) is {what} at a sampled state (min eigenvalue {lo[k]:.3g}, asymmetry {asym:.3g})",
            numbers, _state_dict(q=q[k], theta=th[k]))
    return PropertyResult(
        "mass_matrix_spd", "passed", "numeric",
        f"M(q) symmetric (max |M - M^T| = {asym:.2g}) with eigenvalues in "
        f"[{lo.min():.4g}, {hi.max():.4g}] at {n_samples} seeded samples", numbers)


# ----------------------------------------------------------------------------------------------
# dM/dt - 2C skew-symmetric; C dq is the Coriolis vector
# ----------------------------------------------------------------------------------------------
def _user_matrix(sd: SymbolicDynamics, C) -> sp.Matrix:
    if C is None:
        return sd.C
    if not isinstance(C, sp.MatrixBase):
        raise InputError("C", "None or a sympy Matrix in the model's symbols q, dq, theta",
                         type(C).__name__)
    if C.shape != (sd.n, sd.n):
        raise InputError("C.shape", f"({sd.n}, {sd.n})", C.shape)
    allowed = set(sd.q) | set(sd.dq) | set(sd.theta)
    extra = C.free_symbols - allowed
    if extra:
        raise InputError("C", "an expression in the model's symbols q, dq, theta only",
                         sorted(map(str, extra)),
                         hint="substitute other symbols first, or build them with model.symbolic.sym(name)")
    return sp.Matrix(C)


def _numeric_counterexample(sd, expr_mat: sp.Matrix, theta_values, rng, extra_syms=()):
    """Evaluate a symbolic residual at a random state; returns (max abs value, state dict)."""
    if theta_values is None:
        return None, None
    best = (0.0, None)
    subs_th = dict(zip(sd.theta, theta_values, strict=True))
    for _ in range(20):
        qv = rng.uniform(-np.pi, np.pi, sd.n)
        dqv = rng.uniform(-2.0, 2.0, sd.n)
        rep = dict(subs_th)
        rep.update(zip(sd.q, qv, strict=True))
        rep.update(zip(sd.dq, dqv, strict=True))
        val = np.array(expr_mat.subs(rep).evalf(), dtype=float)
        m = float(np.max(np.abs(val)))
        if m > best[0]:
            best = (m, _state_dict(q=qv, dq=dqv, value=val))
    return best


def prove_skew_symmetry(model, C=None) -> PropertyResult:
    """Prove (or refute) that ``N = dM/dt - 2 C`` is skew-symmetric, exactly.

    ``N + N^T`` is reduced to its trigonometric normal form; the property holds for all
    ``(q, dq)`` iff every entry is 0.  This is the identity eq. (20) of the paper needs
    (``S^T N S = 0`` for an arbitrary vector ``S``, not only ``S = dq``).

    Parameters
    ----------
    model : Manipulator or SymbolicDynamics
    C : sympy Matrix (n, n), optional
        A factorisation to test, written in ``model.symbolic`` symbols (``q``, ``dq``,
        ``theta``).  Default: the derived Christoffel ``C``.

    Returns
    -------
    PropertyResult
        ``residual`` is the symmetric part ``N + N^T`` in normal form.
    """
    sd = _symbolic(model)
    Cm = _user_matrix(sd, C)
    N = sd.Mdot() - 2 * Cm
    sym = _matrix_normal_form(N + N.T, sd.q)
    which = "the Christoffel C" if C is None else "the given C"
    if sym == sp.zeros(sd.n, sd.n):
        return PropertyResult("skew_symmetry", "proved", "symbolic",
                              f"dM/dt - 2C is skew-symmetric for {which}: (dM/dt - 2C) + "
                              "(dM/dt - 2C)^T = 0 identically (SymPy)", {"n": sd.n},
                              residual=sym)
    numbers = {"n": sd.n, "nonzero_entries": int(sum(1 for e in sym if e != 0))}
    cex = None
    if isinstance(model, Manipulator):
        mx, cex = _numeric_counterexample(sd, sym, model.theta, np.random.default_rng(0))
        numbers["max_abs_symmetric_part_at_counterexample"] = mx
    return PropertyResult("skew_symmetry", "failed", "symbolic",
                          f"dM/dt - 2C is not skew-symmetric for {which}: its symmetric part "
                          f"(N + N^T) is {sym.tolist()}", numbers, cex, residual=sym)


def prove_coriolis_vector(model, C) -> PropertyResult:
    """Prove (or refute) that ``C dq`` equals the Christoffel Coriolis/centripetal vector.

    A factorisation is only a valid model if ``C(q, dq) dq`` is the velocity-product term of
    the Euler–Lagrange equations; this checks that exactly.

    Parameters
    ----------
    model : Manipulator or SymbolicDynamics
    C : sympy Matrix (n, n) in ``model.symbolic`` symbols
    """
    sd = _symbolic(model)
    Cm = _user_matrix(sd, C)
    dqv = sp.Matrix(sd.dq)
    diff = _matrix_normal_form(Cm * dqv - sd.C * dqv, sd.q)
    if diff == sp.zeros(sd.n, 1):
        return PropertyResult("coriolis_vector", "proved", "symbolic",
                              "C(q, dq) dq equals the Christoffel Coriolis/centripetal vector "
                              "identically (SymPy)", {"n": sd.n}, residual=diff)
    cex, numbers = None, {"n": sd.n}
    if isinstance(model, Manipulator):
        mx, cex = _numeric_counterexample(sd, diff, model.theta, np.random.default_rng(0))
        numbers["max_abs_difference_at_counterexample"] = mx
    return PropertyResult("coriolis_vector", "failed", "symbolic",
                          f"C(q, dq) dq differs from the Christoffel vector by {diff.T.tolist()}",
                          numbers, cex, residual=diff)


def _callable_C(manip: Manipulator, C) -> Callable:
    """Numeric ``C(q, dq)`` for one state -> (n, n), from None, a callable or a sympy Matrix."""
    n = manip.n
    if C is None:
        return lambda q, dq: manip.C(q, dq)
    if isinstance(C, sp.MatrixBase):
        sd = manip.symbolic
        Cm = _user_matrix(sd, C)
        f = sp.lambdify(list(sd.q) + list(sd.dq) + list(sd.theta), list(Cm), modules="numpy")
        th = manip.theta
        return lambda q, dq: np.array(f(*q, *dq, *th), dtype=float).reshape(n, n)
    if callable(C):
        return C
    raise InputError("C", "None, a callable C(q, dq) -> (n, n) array, or a sympy Matrix",
                     type(C).__name__)


def _eval_user_C(f, q, dq, n) -> np.ndarray:
    try:
        val = np.asarray(f(q, dq), dtype=float)
    except InputError:
        raise
    except Exception as exc:  # a user callable broke: report it as bad input, with its error
        raise InputError("C", "a callable C(q, dq) returning an (n, n) array",
                         f"{type(exc).__name__}: {exc}") from exc
    if val.shape != (n, n):
        raise InputError("C(q, dq).shape", f"({n}, {n})", val.shape)
    if not np.all(np.isfinite(val)):
        raise InputError("C(q, dq)", "finite values", "array containing NaN or inf")
    return val


def check_skew_symmetry(manip: Manipulator, C=None, *, n_samples: int = 200, rng=None,
                        dq_max: float = 3.0, atol: float = 1e-10,
                        rtol: float = 1e-12) -> PropertyResult:
    """Check numerically that ``N = dM/dt - 2 C(q, dq)`` is skew-symmetric.

    ``dM/dt = sum_k dM/dq_k dq_k`` is the exact derivative of the manipulator's symbolic ``M``
    (compiled once); ``C`` is the factorisation under test, evaluated at the manipulator's own
    parameters.  At each seeded sample the error is ``max |N + N^T|``; the check passes when it
    is ``<= atol + rtol * (max |dM/dt| + 2 max |C|)`` at every sample.

    Parameters
    ----------
    manip : Manipulator
    C : None, callable or sympy Matrix
        ``None``: the manipulator's Christoffel ``C``; a callable ``C(q, dq) -> (n, n)`` (one
        state, shapes ``(n,)``); or a sympy Matrix in ``manip.symbolic`` symbols.
    n_samples : int
    rng : numpy.random.Generator or int, optional
    dq_max : float
        Velocities are drawn from ``U(-dq_max, dq_max)`` [rad/s].
    atol, rtol : float
        Absolute [kg m²/s] and relative tolerances.
    """
    manip = _manipulator(manip)
    n_samples = _positive_int("n_samples", n_samples)
    dq_max = _positive_float("dq_max", dq_max)
    atol, rtol = _positive_float("atol", atol), _positive_float("rtol", rtol)
    rng = _rng(rng)
    f = _callable_C(manip, C)
    n = manip.n
    q, dq = _states(rng, n_samples, n, dq_max)
    Mdot = _Mdot(manip, q, dq, manip.theta[None, :])
    Cv = np.stack([_eval_user_C(f, q[i], dq[i], n) for i in range(n_samples)])
    N = Mdot - 2.0 * Cv
    err = np.max(np.abs(N + np.swapaxes(N, -1, -2)), axis=(-2, -1))
    scale = np.max(np.abs(Mdot), axis=(-2, -1)) + 2 * np.max(np.abs(Cv), axis=(-2, -1))
    tol = atol + rtol * scale
    k = int(np.argmax(err - tol))
    numbers = {"n_samples": n_samples, "max_abs_symmetric_part": float(err.max()),
               "max_scale": float(scale.max()), "atol": atol, "rtol": rtol}
    if np.any(err > tol):
        return PropertyResult(
            "skew_symmetry", "failed", "numeric",
            f"dM/dt - 2C is not skew-symmetric: max |N + N^T| = {err.max():.3g} "
            f"(tolerance {tol[k]:.2g}) at {int(np.sum(err > tol))} of {n_samples} samples",
            numbers, _state_dict(q=q[k], dq=dq[k], N=N[k]))
    return PropertyResult(
        "skew_symmetry", "passed", "numeric",
        f"dM/dt - 2C skew-symmetric at {n_samples} seeded samples "
        f"(max |N + N^T| = {err.max():.2g})", numbers)


def check_coriolis_vector(manip: Manipulator, C, *, n_samples: int = 200, rng=None,
                          dq_max: float = 3.0, atol: float = 1e-10,
                          rtol: float = 1e-12) -> PropertyResult:
    """Check numerically that ``C(q, dq) dq`` equals the Christoffel vector (see
    :func:`prove_coriolis_vector`); ``C`` as in :func:`check_skew_symmetry`."""
    manip = _manipulator(manip)
    n_samples = _positive_int("n_samples", n_samples)
    dq_max = _positive_float("dq_max", dq_max)
    atol, rtol = _positive_float("atol", atol), _positive_float("rtol", rtol)
    rng = _rng(rng)
    f = _callable_C(manip, C)
    n = manip.n
    q, dq = _states(rng, n_samples, n, dq_max)
    ref = np.einsum("...ij,...j->...i", manip.C(q, dq), dq)
    got = np.stack([_eval_user_C(f, q[i], dq[i], n) @ dq[i] for i in range(n_samples)])
    err = np.max(np.abs(got - ref), axis=-1)
    tol = atol + rtol * np.max(np.abs(ref), axis=-1)
    k = int(np.argmax(err - tol))
    numbers = {"n_samples": n_samples, "max_abs_difference": float(err.max()),
               "atol": atol, "rtol": rtol}
    if np.any(err > tol):
        return PropertyResult(
            "coriolis_vector", "failed", "numeric",
            f"C(q, dq) dq differs from the Christoffel vector by up to {err.max():.3g} N m",
            numbers, _state_dict(q=q[k], dq=dq[k], C_dq=got[k], christoffel_C_dq=ref[k]))
    return PropertyResult("coriolis_vector", "passed", "numeric",
                          f"C(q, dq) dq equals the Christoffel vector at {n_samples} samples "
                          f"(max difference {err.max():.2g} N m)", numbers)


# ----------------------------------------------------------------------------------------------
# Energy balance
# ----------------------------------------------------------------------------------------------
def prove_gravity_gradient(model) -> PropertyResult:
    """Prove ``G(q) = dP/dq`` exactly (``P`` the potential energy of the derivation)."""
    sd = _symbolic(model)
    resid = _matrix_normal_form(sd.G - sp.Matrix([sp.diff(sd.P, qi) for qi in sd.q]), sd.q)
    if resid == sp.zeros(sd.n, 1):
        return PropertyResult("gravity_gradient", "proved", "symbolic",
                              "G(q) = dP/dq identically (SymPy)", {"n": sd.n}, residual=resid)
    return PropertyResult("gravity_gradient", "failed", "symbolic",
                          f"G - dP/dq = {resid.T.tolist()}", {"n": sd.n}, residual=resid)


def prove_energy_balance(model) -> PropertyResult:
    """Prove ``dq^T (M ddq + C dq + G) = dT/dt + dP/dt`` for every ``ddq`` (exact).

    With ``tau = 0`` and ``F = 0`` the left side vanishes along the dynamics, so the total energy
    ``E = T + P`` is conserved; the identity holds iff ``dq^T (dM/dt - 2C) dq = 0`` and
    ``G = dP/dq``.  ``T`` and ``P`` are the derivation's own energies; ``ddq`` is a free symbol
    vector (the regressor symbols ``a``).
    """
    sd = _symbolic(model)
    dqv, av = sp.Matrix(sd.dq), sp.Matrix(sd.a)
    lhs = (dqv.T * (sd.M * av + sd.C * dqv + sd.G))[0, 0]
    dT = sum((sp.diff(sd.T, sd.q[k]) * sd.dq[k] + sp.diff(sd.T, sd.dq[k]) * sd.a[k]
              for k in range(sd.n)), sp.Integer(0))
    dP = sum((sp.diff(sd.P, sd.q[k]) * sd.dq[k] for k in range(sd.n)), sp.Integer(0))
    # T must be the kinetic energy of M (otherwise the identity proves nothing about M)
    t_resid = trig_normal_form(sd.T - sp.Rational(1, 2) * (dqv.T * sd.M * dqv)[0, 0], sd.q)
    resid = trig_normal_form(lhs - dT - dP, sd.q)
    if resid == 0 and t_resid == 0:
        return PropertyResult("energy_balance", "proved", "symbolic",
                              "dq^T (M ddq + C dq + G) = dT/dt + dP/dt identically, with "
                              "T = dq^T M dq / 2 (SymPy): at tau = 0, F = 0 energy is conserved",
                              {"n": sd.n}, residual=resid)
    return PropertyResult("energy_balance", "failed", "symbolic",
                          f"energy identity residual {resid}; T - dq^T M dq/2 = {t_resid}",
                          {"n": sd.n}, residual=resid)


def _energy(manip, q, dq, th):
    M = manip.M(q, th)
    return 0.5 * np.einsum("...i,...ij,...j->...", dq, M, dq) + _P(manip, q, th)


def _rk4_drift(manip, q0, dq0, th, dt, n_steps):
    """Max |E(t) - E(0)| along a batched RK4 run at zero torque; energies evaluated in one batch."""
    n = manip.n
    zeros = np.zeros_like(q0)

    def f(x):
        q, dq = x[..., :n], x[..., n:]
        return np.concatenate([dq, manip.forward_dynamics(q, dq, zeros, th)], axis=-1)

    x = np.concatenate([q0, dq0], axis=-1)
    traj = np.empty((n_steps + 1,) + x.shape)
    traj[0] = x
    for k in range(n_steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(x)):
            return np.full(q0.shape[0], np.inf), _energy(manip, q0, dq0, th)
        traj[k + 1] = x
    E = _energy(manip, traj[..., :n], traj[..., n:], th)
    return np.max(np.abs(E - E[0]), axis=0), E[0]


def check_energy_balance(manip: Manipulator, *, n_trajectories: int = 8, t_final: float = 0.5,
                         dt: float = 1e-3, rng=None, dq_max: float = 2.0, rtol: float = 1e-8,
                         max_refinements: int = 4) -> PropertyResult:
    """Integrate ``M ddq + C dq + G = 0`` (zero torque, friction removed) and check that
    ``E = T + P`` stays constant.

    Fixed-step RK4, batched over ``n_trajectories`` seeded initial states.  The relative drift
    ``max_t |E(t) - E(0)| / E_scale`` (``E_scale = max(|E(0)|, T(0) + sum_i m_i g (l_1 + ... +
    l_i))``) is measured with ``dt``, ``dt/2``, ... (at most ``max_refinements`` halvings) until it
    is ``<= rtol``.  Because the exact flow conserves ``E``, the drift is pure RK4 truncation error
    and must fall about ``2^4 = 16``-fold per halving; a modelling error (e.g. a ``C`` that breaks
    ``dq^T (dM/dt - 2C) dq = 0``) leaves a drift that does not converge to 0.  The check passes when
    the drift reaches ``rtol`` and the last halving reduced it at least 8-fold (or it is already
    at round-off level, ``<= 1e-12``).

    Parameters
    ----------
    manip : Manipulator
    n_trajectories : int
    t_final, dt : float
        Horizon and initial step [s].
    rng : numpy.random.Generator or int, optional
    dq_max : float
        Initial velocities ``U(-dq_max, dq_max)`` [rad/s]; positions ``U(-pi, pi)``.
    rtol : float
        Tolerance on the relative energy drift.
    max_refinements : int
        Maximum number of step halvings.
    """
    manip = _manipulator(manip)
    n_traj = _positive_int("n_trajectories", n_trajectories)
    t_final, dt = _positive_float("t_final", t_final), _positive_float("dt", dt)
    dq_max, rtol = _positive_float("dq_max", dq_max), _positive_float("rtol", rtol)
    if isinstance(max_refinements, bool) or not isinstance(max_refinements, (int, np.integer)) \
            or max_refinements < 0:
        raise InputError("max_refinements", "a non-negative integer", max_refinements)
    if dt > t_final:
        raise InputError("dt", f"a step <= t_final = {t_final}", dt)
    rng = _rng(rng)
    names = manip.parameter_names
    th = manip.theta.copy()
    for i, nm in enumerate(names):
        if nm[0] in "vp" and nm[1:].isdigit():
            th[i] = 0.0  # zero friction
    q0, dq0 = _states(rng, n_traj, manip.n, dq_max)
    pd = dict(zip(names, th, strict=True))
    pot_scale = sum(pd[f"m{i}"] * pd["g"] * sum(pd[f"l{j}"] for j in range(1, i + 1))
                    for i in range(1, manip.n + 1))
    T0 = 0.5 * np.einsum("...i,...ij,...j->...", dq0, manip.M(q0, th), dq0)
    n_steps = max(1, int(round(t_final / dt)))
    steps, drifts = [], []
    for r in range(int(max_refinements) + 1):
        h = t_final / (n_steps * 2 ** r)
        d, E0 = _rk4_drift(manip, q0, dq0, th, h, n_steps * 2 ** r)
        rel = d / np.maximum(np.abs(E0), T0 + pot_scale)
        steps.append(h)
        drifts.append(float(rel.max()))
        if drifts[-1] <= rtol and (r > 0 or drifts[-1] <= 1e-12):
            break
    ratio = drifts[-2] / drifts[-1] if len(drifts) > 1 and drifts[-1] > 0 else float("inf")
    numbers = {"n_trajectories": n_traj, "t_final": t_final, "dt_final": steps[-1],
               "max_relative_drift": drifts[-1], "drift_ratio_last_halving": ratio,
               "rtol": rtol, "dt_sequence": steps, "drift_sequence": drifts}
    converged = drifts[-1] <= 1e-12 or ratio >= 8.0
    if drifts[-1] > rtol or not converged:
        why = (f"relative drift {drifts[-1]:.3g} > {rtol:g} at dt = {steps[-1]:.3g} s"
               if drifts[-1] > rtol else
               f"drift fell only {ratio:.3g}-fold on halving dt (RK4 error falls ~16-fold)")
        return PropertyResult("energy_balance", "failed", "numeric",
                              f"energy not conserved at zero torque and friction: {why}",
                              numbers, _state_dict(q0=q0, dq0=dq0))
    return PropertyResult(
        "energy_balance", "passed", "numeric",
        f"energy conserved at zero torque and friction: relative drift {drifts[-1]:.2g} at "
        f"dt = {steps[-1]:.3g} s over {t_final:g} s ({n_traj} trajectories; drift fell "
        f"{ratio:.3g}-fold on the last halving of dt, as RK4 truncation error does)", numbers)


# ----------------------------------------------------------------------------------------------
# Regressor identity
# ----------------------------------------------------------------------------------------------
def prove_regressor_identity(model) -> PropertyResult:
    """Prove ``M a + C v + G + F == Y(q, dq, v, a) pi(theta)`` exactly."""
    sd = _symbolic(model)
    lhs = sd.M * sp.Matrix(sd.a) + sd.C * sp.Matrix(sd.v) + sd.G + sd.F
    resid = _matrix_normal_form(lhs - sd.Y * sd.pi, sd.q)
    numbers = {"n": sd.n, "n_base": sd.pi.rows, "n_theta": len(sd.theta)}
    if resid == sp.zeros(sd.n, 1):
        return PropertyResult("regressor_identity", "proved", "symbolic",
                              f"M a + C v + G + F = Y pi identically with {sd.pi.rows} base "
                              "parameters (SymPy)", numbers, residual=resid)
    return PropertyResult("regressor_identity", "failed", "symbolic",
                          f"M a + C v + G + F - Y pi = {resid.T.tolist()}", numbers,
                          residual=resid)


def check_regressor_identity(manip: Manipulator, *, box=None, theta=None, n_samples: int = 200,
                             rng=None, dq_max: float = 3.0, a_max: float = 10.0,
                             atol: float = 1e-9, rtol: float = 1e-12) -> PropertyResult:
    """Check ``M a + C v + G + F == Y pi`` at seeded random ``(q, dq, v, a, theta)``.

    Parameters
    ----------
    box : ParameterBox, optional
        Sample ``theta`` in the box (default: the manipulator's parameters, or ``theta``).
    a_max : float
        ``v, a ~ U(-a_max, a_max)``.
    atol, rtol : float
        Tolerance ``atol + rtol * max |tau|`` [N m] per sample.
    """
    manip = _manipulator(manip)
    n_samples = _positive_int("n_samples", n_samples)
    dq_max, a_max = _positive_float("dq_max", dq_max), _positive_float("a_max", a_max)
    atol, rtol = _positive_float("atol", atol), _positive_float("rtol", rtol)
    rng = _rng(rng)
    th = _thetas(manip, box, theta, n_samples, rng)
    n = manip.n
    q, dq = _states(rng, n_samples, n, dq_max)
    v = rng.uniform(-a_max, a_max, (n_samples, n))
    a = rng.uniform(-a_max, a_max, (n_samples, n))
    lhs = (np.einsum("...ij,...j->...i", manip.M(q, th), a)
           + np.einsum("...ij,...j->...i", manip.C(q, dq, th), v)
           + manip.G(q, th) + manip.F(dq, th))
    rhs = np.einsum("...ij,...j->...i", manip.regressor(q, dq, v, a), manip.base_parameters(th))
    err = np.max(np.abs(lhs - rhs), axis=-1)
    tol = atol + rtol * np.max(np.abs(lhs), axis=-1)
    numbers = {"n_samples": n_samples, "max_abs_difference": float(err.max()),
               "atol": atol, "rtol": rtol}
    if np.any(err > tol):
        k = int(np.argmax(err - tol))
        return PropertyResult("regressor_identity", "failed", "numeric",
                              f"M a + C v + G + F differs from Y pi by up to {err.max():.3g} N m",
                              numbers, _state_dict(q=q[k], dq=dq[k], v=v[k], a=a[k], theta=th[k]))
    return PropertyResult("regressor_identity", "passed", "numeric",
                          f"M a + C v + G + F = Y pi at {n_samples} seeded samples "
                          f"(max difference {err.max():.2g} N m)", numbers)


# ----------------------------------------------------------------------------------------------
# Everything at once
# ----------------------------------------------------------------------------------------------
def check_properties(manip: Manipulator, *, box=None, rng=None, symbolic: bool = True,
                     n_samples: int = 200, t_final: float = 0.5) -> PropertyReport:
    """Run every property check on ``manip`` (symbolic proofs too if ``symbolic``).

    Parameters
    ----------
    manip : Manipulator
    box : ParameterBox, optional
        Parameter box for the sampled checks of ``M`` and of the regressor.
    rng : numpy.random.Generator or int, optional
        One generator feeds every sampled check (default ``default_rng(0)``).
    symbolic : bool
        Also run the exact SymPy proofs.
    n_samples : int
        Samples per sampled check.
    t_final : float
        Horizon of the energy-balance integration [s].
    """
    manip = _manipulator(manip)
    rng = _rng(rng)
    results = []
    if symbolic:
        results += [prove_mass_matrix_spd(manip), prove_skew_symmetry(manip),
                    prove_energy_balance(manip), prove_gravity_gradient(manip),
                    prove_regressor_identity(manip)]
    results += [check_mass_matrix_spd(manip, box=box, n_samples=n_samples, rng=rng),
                check_skew_symmetry(manip, n_samples=n_samples, rng=rng),
                check_energy_balance(manip, rng=rng, t_final=t_final),
                check_regressor_identity(manip, box=box, n_samples=n_samples, rng=rng)]
    return PropertyReport(manip.name, tuple(results))
