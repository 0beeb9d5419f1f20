"""The certification problem: uncertainty box, desired trajectory, gains, disturbance and initial set.

Units: SI (rad, rad/s, N·m, kg, m, s).

References
----------
Ahmed, Mary, Jasim, Section 2 (eqs. 2–6: nominal model plus uncertainty, Assumption 1),
Section 4 (eqs. 11–15, 30: control law, S, gamma = kv^-1 kp), Section 5 (the simulation setup).
"""
from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
import sympy as sp

from rctc.errors import InputError
from rctc.expr import T, parse_expression
from rctc.model import Manipulator
from rctc.model import check_real as _check_real
from rctc.problem.physical import box_problems
from rctc.problem.trajectories import joint_limit_problems

__all__ = ["ParameterBox", "Trajectory", "Gains", "Problem", "com_ties", "trajectory_symbols",
           "trajectory_problems"]

#: The paper's problem, built from its TOML (the single source, rctc/papers/ahmed_robust_ctc/paper.toml)
#: by the config layer, which registers the builder when it is imported
#: (:func:`rctc.problem.config.paper_config`): this module does not import the config layer, which
#: builds this module's classes.
_PAPER_SOURCE = None


def register_paper_source(build) -> None:
    """Install the zero-argument callable that returns the paper's :class:`Problem` (called once by
    :mod:`rctc.problem.config`)."""
    global _PAPER_SOURCE
    _PAPER_SOURCE = build


#: accepted ranges of the numbers of a problem (finite, so that no computation overflows):
#: name -> (lower, upper, lower bound included?)
RANGES = {
    "gain": (0.0, 1e9, False),            # kp, kv [1/s^2, 1/s]: (0, 1e9]
    "robust_gain": (0.0, 1e9, True),      # k [N m]: [0, 1e9]
    "disturbance": (0.0, 1e9, True),      # d_i [N m]: [0, 1e9]
    "initial_e": (0.0, 10.0, True),       # |e_i(0)| [rad]: [0, 10]
    "initial_de": (0.0, 1e3, True),       # |de_i(0)| [rad/s]: [0, 1e3]
}


def _shown(x):
    """``x`` with NumPy scalars and arrays as plain Python numbers and lists, for messages
    (``[15.0, 15.0]``, not ``array([15., 15.])`` or ``np.float64(15.0)``); non-finite values kept."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (list, tuple)):
        return [_shown(v) for v in x]
    return x


def _in_range(field_name: str, value, kind: str) -> float:
    lo, hi, closed = RANGES[kind]
    x = _check_real(field_name, value)
    if not ((x >= lo if closed else x > lo) and x <= hi):
        raise InputError(field_name, f"a number in {'[' if closed else '('}{lo:g}, {hi:g}]", _shown(value),
                         hint="values outside this range are not physically meaningful and "
                              "would overflow the numerics")
    return x


def _vector(field_name: str, x, n: int, *, nonnegative=False, positive=False,
            kind: str | None = None) -> np.ndarray:
    """A length-``n`` float vector from a scalar or a sequence (validated)."""
    if np.ndim(x) == 0:
        x = [x] * n
    x = list(np.asarray(x, dtype=object).ravel()) if not isinstance(x, (list, tuple)) else list(x)
    if len(x) != n:
        raise InputError(field_name, f"a number or {n} numbers (one per joint)", _shown(x))
    if kind is not None:
        return np.array([_in_range(f"{field_name}[{i}]", v, kind) for i, v in enumerate(x)])
    return np.array([_check_real(f"{field_name}[{i}]", v, nonnegative=nonnegative, positive=positive)
                     for i, v in enumerate(x)])


#: parameter names whose box must stay > 0 (link masses, lengths, gravity) and >= 0 (inertias
#: of the planar links, principal-axis moments of spatial links, friction, COM distances, the
#: payload mass); COM coordinates, products of inertia and offsets of spatial links have any sign
_POSITIVE = re.compile(r"(m|l)\d+|g")
_NONNEGATIVE = re.compile(r"(I|v|p|lc)\d+|I\d+(xx|yy|zz)|mp")


# ----------------------------------------------------------------------------------------------
def com_ties(names: Sequence[str], nominal, uncertain_names: Sequence[str]) -> dict:
    """The tie rule ``lc_i = (lc_i0 / l_i0) * l_i``: the centre of mass moves with its link.

    One tie per joint ``i`` whose length ``l_i`` is uncertain and whose ``lc_i`` is not (an
    uncertain ``lc_i`` has its own interval).  Returns ``{"lc<i>": ("l<i>", lc_i0 / l_i0)}``, the
    ``ties`` of :class:`ParameterBox`.  (The verifier keeps its own deliberately independent copy
    in :func:`rctc.certificate.independent.full_theta`.)
    """
    names = tuple(names)
    nom = np.asarray(nominal, dtype=float)
    unc = set(uncertain_names)
    ties = {}
    for i in range(1, sum(1 for nm in names if nm.startswith("lc")) + 1):
        if f"l{i}" in unc and f"lc{i}" not in unc:
            ties[f"lc{i}"] = (f"l{i}", float(nom[names.index(f"lc{i}")] / nom[names.index(f"l{i}")]))
    return ties


@dataclass(frozen=True, eq=False)
class ParameterBox:
    """Box of uncertain physical parameters, with ties (e.g. ``lc_i = (lc_i0 / l_i0) * l_i``).

    Parameters not in :attr:`uncertain_names` and not tied stay at their nominal value.

    Parameters
    ----------
    names : tuple of str
        All parameter names of the manipulator (``Manipulator.parameter_names``).
    nominal : (p,) array
        Nominal full parameter vector (the controller's model).
    uncertain_names : tuple of str
        Names of the independent uncertain parameters.
    lo, hi : (n_unc,) arrays
        Box bounds of the uncertain parameters (``lo <= hi``; ``lo == hi`` is allowed).
    ties : dict name -> (source name, factor)
        ``theta[name] = factor * theta[source]`` for every point of the box (see :func:`com_ties`).
    default_relative : float, optional
        The uniform relative half-width the box was made with (:meth:`relative` with one number,
        or a config's ``uncertainty.default_relative``); recorded in the resolved config only,
        the bounds are ``lo``/``hi``.  ``None`` when the box was given by its bounds.
    """

    names: tuple
    nominal: np.ndarray
    uncertain_names: tuple
    lo: np.ndarray
    hi: np.ndarray
    ties: Mapping = field(default_factory=dict)
    default_relative: float | None = None

    def __post_init__(self):
        names = tuple(self.names)
        nom = np.asarray(self.nominal, dtype=float)
        if nom.shape != (len(names),) or not np.all(np.isfinite(nom)):
            raise InputError("box.nominal", f"{len(names)} finite numbers", _shown(self.nominal))
        unc = tuple(self.uncertain_names)
        for u in unc:
            if u not in names:
                raise InputError("box.parameters", f"names among {list(names)}", u)
        if len(set(unc)) != len(unc):
            raise InputError("box.parameters", "distinct names", list(unc))
        lo = np.asarray(self.lo, dtype=float).reshape(-1)
        hi = np.asarray(self.hi, dtype=float).reshape(-1)
        if lo.shape != (len(unc),) or hi.shape != (len(unc),):
            raise InputError("box.lower/upper", f"{len(unc)} values each", (lo.shape, hi.shape))
        for i, u in enumerate(unc):
            if not (math.isfinite(lo[i]) and math.isfinite(hi[i])):
                raise InputError(f"box.{u}", "finite bounds", _shown([lo[i], hi[i]]))
            if lo[i] > hi[i]:
                raise InputError(f"box.{u}", "lower <= upper (a non-empty interval)",
                                 _shown([lo[i], hi[i]]))
            if _POSITIVE.fullmatch(u) and lo[i] <= 0:
                raise InputError(f"box.{u}", "a positive lower bound (masses, lengths are > 0)",
                                 float(lo[i]))
            if _NONNEGATIVE.fullmatch(u):
                if lo[i] < 0:
                    raise InputError(f"box.{u}", "a non-negative lower bound", float(lo[i]))
        ties = dict(self.ties)
        for k, (src, fac) in ties.items():
            if k not in names or src not in names:
                raise InputError(f"box.ties.{k}", f"names among {list(names)}", (k, src))
            if k in unc:
                raise InputError(f"box.ties.{k}", "a parameter that is not itself uncertain", k)
            _check_real(f"box.ties.{k}", fac)    # a product of inertia tied to a moment: any sign
        if self.default_relative is not None:
            r = _check_real("box.default_relative", self.default_relative, nonnegative=True)
            if not r < 1.0:
                raise InputError("box.default_relative", "a number in [0, 1)", r)
            object.__setattr__(self, "default_relative", r)
        for arr in (nom, lo, hi):
            arr.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "nominal", nom)
        object.__setattr__(self, "uncertain_names", unc)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "ties", ties)

    @classmethod
    def relative(cls, manipulator: Manipulator, rel: float | Mapping[str, float] = 0.15,
                 params: Sequence[str] | None = None, tie_com: bool = True,
                 nominal: np.ndarray | None = None) -> "ParameterBox":
        """Box ``nominal * (1 ± rel)``.

        Default ``params``: every mass, length, viscous and Coulomb coefficient, and every nonzero
        inertia; ``g`` exact (a spatial arm: every nonzero mass and friction coefficient, no ties;
        its inertias and COMs in the words of :mod:`rctc.problem.config`'s ``[uncertainty]``).
        With ``tie_com`` the centre-of-mass distance moves with its link:
        ``lc_i = (lc_i0 / l_i0) * l_i`` (as in the printed model, where ``lc_i = l_i``).
        """
        names = manipulator.parameter_names
        nom = manipulator.theta if nominal is None else np.asarray(nominal, dtype=float)
        n = manipulator.n
        spatial = "l1" not in names          # a spatial (URDF) arm: no lengths, no COM ties
        if params is None and spatial:
            params = [nm for nm in names if re.fullmatch(r"(m|v|p)\d+", nm) and nom[names.index(nm)] != 0.0]
        elif params is None:
            params = [f"{k}{i}" for k in ("m", "l", "I", "v", "p") for i in range(1, n + 1)
                      if not (k == "I" and nom[names.index(f"I{i}")] == 0.0)]
            if not tie_com:
                params += [f"lc{i}" for i in range(1, n + 1)]
        params = list(params)
        for p in params:
            if p not in names:
                raise InputError("box.parameters", f"names among {list(names)}", p)
        if isinstance(rel, Mapping):
            rels = []
            for p in params:
                r = rel.get(p, 0.0)
                rels.append(_check_real(f"box.relative.{p}", r, nonnegative=True))
            rels = np.array(rels)
        else:
            rels = np.full(len(params), _check_real("box.relative", rel, nonnegative=True))
        if np.any(rels >= 1.0):
            raise InputError("box.relative", "relative uncertainty < 1 (100 %)", float(rels.max()))
        c = np.array([nom[names.index(p)] for p in params])
        lo, hi = c * (1 - rels), c * (1 + rels)
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)     # a negative nominal (a COM coordinate)
        ties = com_ties(names, nom, params) if tie_com and not spatial else {}
        return cls(names, nom, tuple(params), lo, hi, ties,
                   None if isinstance(rel, Mapping) else float(rel))

    # -- derived quantities ----------------------------------------------------------------------
    @property
    def n_uncertain(self) -> int:
        return len(self.uncertain_names)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def radius(self) -> np.ndarray:
        return 0.5 * (self.hi - self.lo)

    @property
    def nominal_uncertain(self) -> np.ndarray:
        """Nominal values of the uncertain parameters."""
        return np.array([self.nominal[self.names.index(u)] for u in self.uncertain_names])

    @property
    def nominal_theta(self) -> np.ndarray:
        return self.nominal.copy()

    def full(self, x) -> np.ndarray:
        """Full parameter vectors ``(..., p)`` from uncertain values ``x`` ``(..., n_unc)`` with ties."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.n_uncertain:
            raise InputError("x", f"an array with last axis {self.n_uncertain}", x.shape)
        out = np.broadcast_to(self.nominal, x.shape[:-1] + (len(self.names),)).copy()
        for j, u in enumerate(self.uncertain_names):
            out[..., self.names.index(u)] = x[..., j]
        for k, (src, fac) in self.ties.items():
            out[..., self.names.index(k)] = fac * out[..., self.names.index(src)]
        return out

    def vertices(self) -> np.ndarray:
        """All ``2**n_unc`` vertices, shape ``(2**n_unc, n_unc)``."""
        k = self.n_uncertain
        bits = (np.arange(2 ** k)[:, None] >> np.arange(k)[None, :]) & 1
        return np.where(bits == 1, self.hi, self.lo)

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Uniform samples of the uncertain parameters, shape ``(size, n_unc)``."""
        return rng.uniform(self.lo, self.hi, size=(size, self.n_uncertain))

    def contains(self, x, *, tol: float = 0.0) -> bool:
        x = np.asarray(x, dtype=float)
        return bool(np.all(x >= self.lo - tol) and np.all(x <= self.hi + tol))

    def scaled(self, factor: float) -> "ParameterBox":
        """The box with each half-width scaled by ``factor`` about the nominal values."""
        f = _check_real("factor", factor, nonnegative=True)
        c = self.nominal_uncertain
        return ParameterBox(self.names, self.nominal, self.uncertain_names,
                            c - f * (c - self.lo), c + f * (self.hi - c), self.ties)

    def to_dict(self) -> dict:
        return {"parameters": {u: [float(a), float(b)] for u, a, b in
                               zip(self.uncertain_names, self.lo, self.hi, strict=True)},
                "ties": {k: [s, float(f)] for k, (s, f) in self.ties.items()},
                "nominal": {nm: float(v) for nm, v in zip(self.names, self.nominal, strict=True)}}


# ----------------------------------------------------------------------------------------------
_T = T

#: accepted range of a trajectory's time values (|t0|, |t1| <= MAX_T_ABS, 0 < t1 - t0 <= MAX_T_SPAN) [s]
MAX_T_ABS = 1e6
MAX_T_SPAN = 1e6
#: largest accepted rigorous bound of |q_d|, |dq_d|, |ddq_d|, |d3q_d| on t_range (rad, rad/s^k)
MAX_TRAJ_MAGNITUDE = 1e12
#: bisection depth of the rigorous finiteness check (deterministic; 2**12 pieces at most)
FINITE_DEPTH = 12
#: sample times of the search for a periodicity counterexample
PERIODIC_SAMPLES = 64
_DERIV_NAMES = ("q_d", "dq_d", "ddq_d", "d3q_d")
_FINITE_EXPECTED = ("an expression finite on t_range with finite derivatives (q_d, dq_d, ddq_d, "
                    "d3q_d bounded rigorously by interval arithmetic; Assumption 1, eq. 6)")


def _exact(e: sp.Expr) -> sp.Expr:
    """``e`` with every Float replaced by its exact (binary) rational value."""
    fl = e.atoms(sp.Float)
    return e.xreplace({f: sp.Rational(f) for f in fl}) if fl else e


def _arb_of_rational(r: sp.Rational):
    from flint import arb
    return arb(int(r.p)) / arb(int(r.q))


def _prove_periodic(i: int, text: str, e: sp.Expr, t0: float, t1: float) -> InputError | None:
    """None if ``e(t + T) == e(t)`` is proved symbolically (T = t1 - t0, exactly), else the error
    (with a counterexample time re-checked in arb when one is found)."""
    from rctc.expr import enclose
    period = sp.Rational(t1) - sp.Rational(t0)        # exact values of the two floats
    ex = _exact(e)
    d = ex.xreplace({_T: _T + period}) - ex
    shown_T = f"{t1 - t0!r}"
    expected = f"q_d(t + {shown_T}) == q_d(t) for all t (t_range is one period)"
    # 1. cheap: expand the arguments of the functions only (sin(2 pi (t + 1)) -> sin(2 pi t)
    #    by SymPy's automatic reduction); then a full expand if the expression is small
    try:
        r = _expand_args(ex.xreplace({_T: _T + period})) - ex
        if r == 0 or (sp.count_ops(r) <= _SIMPLIFY_OPS and sp.expand(r) == 0):
            return None
    except Exception:  # noqa: BLE001 - a failed rewrite is "not proved yet"
        pass
    # 2. deterministic counterexample search at exact rational times, checked in arb
    for j in range(PERIODIC_SAMPLES):
        tj = sp.Rational(t0) + period * sp.Rational(2 * j + 1, 2 * PERIODIC_SAMPLES)
        a = _arb_of_rational(tj)
        try:
            v = enclose(d, a, a)
        except Exception:  # noqa: BLE001 - unsupported node: no counterexample from it
            v = None
        if v is not None and v.is_finite() and (v > 0 or v < 0):
            return InputError("trajectory.periodic", expected, text,
                              hint=f"joint {i} (trajectory.q_d[{i}]) differs at t = {float(tj):.6g}: "
                                   f"q_d(t + T) - q_d(t) = {float(v.mid()):.6g} (proved nonzero); "
                                   "set periodic = false or make t_range one period")
    # 3. expensive proofs, only on small expressions
    if sp.count_ops(d) <= _SIMPLIFY_OPS:
        for f in (sp.simplify, lambda x: sp.trigsimp(sp.expand_trig(x))):
            try:
                if f(d) == 0:
                    return None
            except Exception:  # noqa: BLE001
                continue
    return InputError("trajectory.periodic", expected, text,
                      hint=f"periodicity of joint {i} (trajectory.q_d[{i}]) could not be proved "
                           "symbolically (nor refuted); set periodic = false to bound over t_range only")


#: largest expression (count_ops) given to sympy.simplify in the periodicity proof
_SIMPLIFY_OPS = 120


def _expand_args(e: sp.Expr) -> sp.Expr:
    """``e`` with the arguments of every function expanded (bottom up)."""
    if not e.args:
        return e
    args = [_expand_args(a) for a in e.args]
    if isinstance(e, sp.Function):
        args = [sp.expand(a) for a in args]
    return e.func(*args)


def _localise(e: sp.Expr, a: float, b: float, extra: int = 40) -> float:
    """A time near a non-finite point of ``e`` in [a, b] (bisection keeping the first bad half)."""
    from rctc.expr import enclose
    for _ in range(extra):
        m = 0.5 * (a + b)
        if not (a < m < b):
            break
        if not enclose(e, a, m).is_finite():
            b = m
        elif not enclose(e, m, b).is_finite():
            a = m
        else:
            break
    return 0.5 * (a + b)


def _check_finite(i: int, text: str, derivs, t0: float, t1: float) -> InputError | None:
    from rctc.expr import UnsupportedExpression, finite_on
    field_ = f"trajectory.q_d[{i}]"
    for k, e in enumerate(derivs):
        try:
            ok, val = finite_on(e, t0, t1, max_depth=FINITE_DEPTH)
        except UnsupportedExpression as exc:
            return InputError(field_, _FINITE_EXPECTED, text,
                              hint=f"{_DERIV_NAMES[k]} cannot be bounded rigorously ({exc})")
        if not ok:
            w = (t1 - t0) / 2 ** FINITE_DEPTH
            where = _localise(e, max(t0, val - w), min(t1, val + w))
            return InputError(field_, _FINITE_EXPECTED, text,
                              hint=f"{_DERIV_NAMES[k]} is not finite near t = {where:.6g} (a pole, "
                                   "log/sqrt of a value <= 0, or a 0/0 such as sin(x)/x: write a "
                                   "removable singularity without the division)")
        mag = max(abs(float(val.lower())), abs(float(val.upper())))
        if not mag <= MAX_TRAJ_MAGNITUDE:
            return InputError(field_, _FINITE_EXPECTED + f" with |{_DERIV_NAMES[k]}| <= "
                              f"{MAX_TRAJ_MAGNITUDE:g}", text,
                              hint=f"the rigorous bound of |{_DERIV_NAMES[k]}| on t_range is {mag:.3g}")
    return None


def _check_float_grid(i: int, text: str, derivs, t0: float, t1: float) -> InputError | None:
    """Defence in depth: the float (NumPy) evaluation used by the simulation must be finite too
    (e.g. a constant whose double overflows although its arb value is finite)."""
    grid = np.linspace(t0, t1, 257)
    f = sp.lambdify(_T, list(derivs), "numpy")
    with np.errstate(all="ignore"):
        vals = np.array([np.broadcast_to(np.asarray(v, dtype=float), grid.shape) for v in f(grid)])
    bad = ~np.isfinite(vals)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        return InputError(f"trajectory.q_d[{i}]", _FINITE_EXPECTED, text,
                          hint=f"{_DERIV_NAMES[k]} is not finite in floating point at "
                               f"t = {grid[j]:.6g}")
    return None


@functools.lru_cache(maxsize=128)
def _trajectory_analysis(exprs: tuple, t0: float, t1: float, periodic: bool):
    """``(sym, problems)``: parsed expressions with their first three derivatives (or None) and
    every problem found (parse, finiteness on [t0, t1], periodicity).  Cached: pure and
    deterministic."""
    problems = []
    parsed = []
    for i, s in enumerate(exprs):
        try:
            parsed.append(parse_expression(s, field=f"trajectory.q_d[{i}]"))
        except InputError as err:
            problems.append(err)
            parsed.append(None)
    if problems:
        return None, tuple(problems)
    derivs = []
    for i, (s, e) in enumerate(zip(exprs, parsed, strict=True)):
        try:
            d = [e]
            for _ in range(3):
                d.append(sp.diff(d[-1], _T))
        except Exception as exc:  # noqa: BLE001 - SymPy failed on odd input: bad input
            problems.append(InputError(f"trajectory.q_d[{i}]", _FINITE_EXPECTED, s,
                                       hint=f"its derivatives could not be formed "
                                            f"({type(exc).__name__})"))
            derivs.append(None)
            continue
        derivs.append(d)
        bad = [nm for nm, x in zip(_DERIV_NAMES, d, strict=True)
               if x.has(sp.Abs, sp.sign, sp.DiracDelta, sp.Heaviside)]
        if bad:
            problems.append(InputError(f"trajectory.q_d[{i}]", "a smooth expression (three times "
                                       "continuously differentiable; Assumption 1, eq. 6)", s,
                                       hint=f"abs() makes {bad[0]} non-smooth; the bound cannot "
                                            "use it"))
            continue
        try:
            err = _check_finite(i, s, d, t0, t1) or _check_float_grid(i, s, d, t0, t1)
        except Exception as exc:  # noqa: BLE001 - SymPy/mpmath failure on odd input is bad input
            err = InputError(f"trajectory.q_d[{i}]", _FINITE_EXPECTED, s,
                             hint=f"the expression could not be analysed ({type(exc).__name__})")
        if err is not None:
            problems.append(err)
            continue
        if periodic:
            try:
                err = _prove_periodic(i, s, e, t0, t1)
            except Exception as exc:  # noqa: BLE001
                err = InputError("trajectory.periodic", "a provably periodic trajectory", s,
                                 hint=f"the periodicity proof failed ({type(exc).__name__}); "
                                      "set periodic = false")
            if err is not None:
                problems.append(err)
    if problems:
        return None, tuple(problems)
    sym = tuple(tuple(d[k] for d in derivs) for k in range(4))
    return sym, ()


@functools.lru_cache(maxsize=128)
def trajectory_symbols(expressions: tuple) -> tuple:
    """``(q_d, dq_d, ddq_d, d3q_d)`` (tuples of SymPy expressions in :data:`rctc.expr.T`) of
    trajectory strings, parsed by :func:`rctc.expr.parse_expression` and differentiated, with
    **no** range checks.

    For code that already holds a validated :class:`Trajectory` (whose ``t_range`` it does not
    know), e.g. a cache keyed on the expressions: building ``Trajectory(exprs)`` there would check
    finiteness on the default ``t_range = (0, 1)`` instead of the problem's own range.

    Raises
    ------
    InputError
        If a string is not a valid expression.
    """
    out = [[], [], [], []]
    for i, s in enumerate(expressions):
        e = parse_expression(s, field=f"trajectory.q_d[{i}]")
        for k in range(4):
            out[k].append(e)
            e = sp.diff(e, _T)
    return tuple(tuple(x) for x in out)


def _fresh(err: InputError) -> InputError:
    return InputError(err.field, err.expected, err.received, err.hint)


#: functions the rigorous bound engine (rctc.bound.engine), the verifier and the kernels implement
ENGINE_FUNCTIONS = (sp.sin, sp.cos, sp.exp)


def _engine_problems(exprs, q_syms) -> list[InputError]:
    """A trajectory the parser accepts but the bound engine cannot enclose is bad input *now*
    (exit 2 before anything runs), not a failure half-way through a certify."""
    out = []
    for i, (text, e) in enumerate(zip(exprs, q_syms, strict=True)):
        bad = sorted({type(f).__name__ for f in e.atoms(sp.Function) if not isinstance(f, ENGINE_FUNCTIONS)})
        bad += sorted({str(p.exp) for p in e.atoms(sp.Pow)
                       if not (p.exp.is_Integer or p.exp in (sp.Rational(1, 2), sp.Rational(-1, 2)))})
        if bad:
            out.append(InputError(f"trajectory.q_d[{i}]", "an expression built from + - * /, integer "
                                  "powers, sqrt, sin, cos and exp (what the rigorous bound engine encloses)",
                                  text, f"not supported: {', '.join(bad)}"))
    return out


def trajectory_problems(expressions, t_range, periodic: bool) -> list[InputError]:
    """Every problem of a trajectory (empty list if it is valid); used by the config layer to
    collect them with the other field errors.  See :class:`Trajectory` for the checks."""
    try:
        Trajectory(expressions, t_range, periodic)
    except _TrajectoryErrors as errs:
        return [_fresh(e) for e in errs.problems]
    except InputError as err:
        return [err]
    return []


class _TrajectoryErrors(InputError):
    def __init__(self, problems):
        self.problems = list(problems)
        first = self.problems[0]
        super().__init__(first.field, first.expected, first.received, first.hint)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Desired joint trajectory ``q_d(t)`` given as expressions in ``t``.

    Expressions are parsed by :func:`rctc.expr.parse_expression` (an AST whitelist: numbers, t,
    pi, E, ``+ - * / **`` (``^``), sin cos tan exp log sqrt sinh cosh tanh asin acos atan abs);
    nothing is evaluated as code.  Derivatives are exact (symbolic).

    Checked at construction (so the API is protected, not only the config):

    * ``q_d``, ``dq_d``, ``ddq_d`` and ``d3q_d`` (the bound uses the third derivative) of every joint
      are **rigorously finite on t_range**: arb interval enclosures on a deterministic bisection
      of ``t_range`` (at most ``2**FINITE_DEPTH`` pieces); a pole, ``log``/``sqrt`` of a value <= 0
      or a removable ``0/0`` such as ``sin(x)/x`` is rejected naming the joint and the time;
      bounds larger than :data:`MAX_TRAJ_MAGNITUDE` are rejected;
    * with ``periodic=True``, ``q_d(t + T) == q_d(t)`` with ``T = t1 - t0`` is **proved
      symbolically** (``expand``, ``simplify``, ``trigsimp(expand_trig)`` with every float literal
      and ``T`` taken at their exact binary values).  If that fails, a counterexample time is
      searched on a deterministic grid and re-checked in arb (the difference is proved nonzero);
      either way the trajectory is rejected (``InputError("trajectory.periodic", ...)``);
    * ``t_range``: finite, ``|t0|, |t1| <= MAX_T_ABS`` and ``0 < t1 - t0 <= MAX_T_SPAN`` seconds.

    The trajectory is considered on ``t_range``; with ``periodic=True`` the range is one period
    and the bound over it holds for all time.

    Parameters
    ----------
    expressions : tuple of str
        One expression per joint, e.g. ``"sin(2*pi*t)"``.
    t_range : (float, float)
        Time interval [s] (one period when ``periodic``).
    periodic : bool
        Default False (the bound then holds on ``t_range`` only).
    """

    expressions: tuple
    t_range: tuple = (0.0, 1.0)
    periodic: bool = False

    def __post_init__(self):
        exprs = self.expressions
        if isinstance(exprs, str) or not isinstance(exprs, (tuple, list)) or len(exprs) < 1:
            raise InputError("trajectory.q_d", "a list of expressions in t, one per joint", exprs)
        for i, s in enumerate(exprs):
            if not isinstance(s, str):
                raise InputError(f"trajectory.q_d[{i}]", "a string expression in t", s)
        tr = self.t_range
        if not isinstance(tr, (tuple, list)) or len(tr) != 2:
            raise InputError("trajectory.t_range", "[t0, t1]", tr)
        t0 = _check_real("trajectory.t_range[0]", tr[0])
        t1 = _check_real("trajectory.t_range[1]", tr[1])
        for j, x in enumerate((t0, t1)):
            if not abs(x) <= MAX_T_ABS:
                raise InputError(f"trajectory.t_range[{j}]", f"a time in [-{MAX_T_ABS:g}, "
                                 f"{MAX_T_ABS:g}] s", tr[j])
        if not t1 > t0:
            raise InputError("trajectory.t_range", "t0 < t1", list(tr))
        if not t1 - t0 <= MAX_T_SPAN:
            raise InputError("trajectory.t_range", f"t1 - t0 in (0, {MAX_T_SPAN:g}] s", list(tr))
        if not isinstance(self.periodic, (bool, np.bool_)):
            raise InputError("trajectory.periodic", "true or false", self.periodic)
        exprs = tuple(exprs)
        sym, problems = _trajectory_analysis(exprs, t0, t1, bool(self.periodic))
        if not problems:
            problems = _engine_problems(exprs, sym[0])
        if problems:
            if len(problems) == 1:
                raise _fresh(problems[0])
            raise _TrajectoryErrors([_fresh(p) for p in problems])
        object.__setattr__(self, "expressions", exprs)
        object.__setattr__(self, "t_range", (t0, t1))
        object.__setattr__(self, "periodic", bool(self.periodic))
        object.__setattr__(self, "_sym", sym[:3])
        object.__setattr__(self, "_d3", sym[3])
        f = sp.lambdify(_T, [list(x) for x in self._sym], "numpy")
        object.__setattr__(self, "_f", f)

    @classmethod
    def paper(cls) -> "Trajectory":
        """``q_d1 = q_d2 = sin(2 pi t)`` (eqs. 38–39); one period ``t in [0, 1]`` (the trajectory of
        :meth:`Problem.paper`, read from the shipped paper config)."""
        return Problem.paper().trajectory

    @property
    def t(self) -> sp.Symbol:
        return _T

    @property
    def n(self) -> int:
        return len(self.expressions)

    @property
    def sym(self) -> tuple:
        """``(q_d, dq_d, ddq_d)``: tuples of SymPy expressions in :attr:`t`."""
        return self._sym

    @property
    def d3(self) -> tuple:
        """``d3q_d``: the third derivatives (SymPy expressions in :attr:`t`)."""
        return self._d3

    def _eval(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        vals = self._f(t)
        return np.stack([np.stack([np.broadcast_to(np.asarray(v, float), t.shape) for v in row], -1)
                         for row in vals])  # (3, ..., n)

    def q_d(self, t) -> np.ndarray:
        """Desired position, shape ``t.shape + (n,)`` [rad]."""
        return self._eval(t)[0]

    def dq_d(self, t) -> np.ndarray:
        return self._eval(t)[1]

    def ddq_d(self, t) -> np.ndarray:
        return self._eval(t)[2]

    def bounds(self, samples: int = 20001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sampled ``(M_d1, M_d2, M_d3)`` per joint (Assumption 1, eq. 6) — sampled, not rigorous."""
        v = np.abs(self._eval(np.linspace(*self.t_range, samples)))
        return v[0].max(0), v[1].max(0), v[2].max(0)

    def to_dict(self) -> dict:
        return {"q_d": list(self.expressions), "t_range": list(self.t_range), "periodic": self.periodic}


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Gains:
    """Gains of the robust CTC law (eqs. 11–13, 30).

    Parameters
    ----------
    kp, kv : float
        Scalar PD gains, in (0, 1e9].  The theorem needs ``gamma = kv^-1 kp`` (eq. 30).
    k : float or (n,) array
        Robust gain, scalar or per joint, in [0, 1e9].
    gamma : float, optional
        Sliding-surface slope of ``S = gamma e + de``; default ``kp / kv``; if given it must equal
        ``kp / kv`` (relative tolerance 1e-12).
    """

    kp: float
    kv: float
    k: object
    gamma: float | None = None

    def __post_init__(self):
        kp = _in_range("gains.kp", self.kp, "gain")
        kv = _in_range("gains.kv", self.kv, "gain")
        if np.ndim(self.k) == 0:
            k = _in_range("gains.k", self.k, "robust_gain")
        else:
            k = tuple(_in_range(f"gains.k[{i}]", x, "robust_gain") for i, x in enumerate(self.k))
            if len(k) == 0:
                raise InputError("gains.k", "a number or one number per joint", list(self.k))
        gam = kp / kv
        if self.gamma is not None:
            g = _check_real("gains.gamma", self.gamma, positive=True)
            if abs(g - gam) > 1e-12 * gam:
                raise InputError("gains.gamma", f"kp/kv = {gam!r} (eq. 30 of the paper: kv^-1 kp = gamma)",
                                 g, "Omit gamma or make kp = gamma*kv")
        object.__setattr__(self, "kp", kp)
        object.__setattr__(self, "kv", kv)
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "gamma", gam)

    @property
    def per_joint(self) -> bool:
        return isinstance(self.k, tuple)

    def k_vector(self, n: int) -> np.ndarray:
        """Robust gain per joint, shape ``(n,)``."""
        if self.per_joint:
            if len(self.k) != n:
                raise InputError("gains.k", f"a number or {n} numbers (one per joint)", list(self.k))
            return np.array(self.k)
        return np.full(n, self.k)

    def with_k(self, k) -> "Gains":
        return Gains(self.kp, self.kv, k)

    def to_dict(self) -> dict:
        return {"kp": self.kp, "kv": self.kv, "gamma": self.gamma,
                "k": list(self.k) if self.per_joint else self.k}


# ----------------------------------------------------------------------------------------------
def _spatial_problems(arm, box: ParameterBox, traj: Trajectory) -> list[InputError]:
    """A URDF arm's problem: the trajectory inside the joint limits (rigorous) and a physically
    consistent box (:func:`rctc.problem.physical.box_problems`); cached on the values."""
    chain = arm.chain
    return list(_spatial_cached(traj.expressions, traj.t_range, tuple(arm.model.joint_lower),
                                tuple(arm.model.joint_upper), tuple(chain.joint_names), box.names,
                                tuple(box.nominal), box.uncertain_names, tuple(box.lo), tuple(box.hi),
                                tuple(sorted((k, s, float(f)) for k, (s, f) in box.ties.items()))))


@functools.lru_cache(maxsize=64)
def _spatial_cached(exprs, t_range, lower, upper, joint_names, names, nominal, unc, lo, hi, ties):
    q = trajectory_symbols(exprs)[0]
    out = joint_limit_problems(q, t_range, lower, upper, joint_names, exprs)
    out += box_problems(names, nominal, unc, lo, hi, {k: (s, f) for k, s, f in ties},
                        link_label=lambda i: f"link {i} (body of {joint_names[i - 1]})",
                        field_of=lambda nm: f"box.{nm}")
    return tuple(out)


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Problem:
    """Everything a certificate is about.

    Parameters
    ----------
    manipulator : Manipulator or rctc.model.urdf.SpatialArm
        The nominal (controller's) model; its parameters are ``box.nominal``.  For a URDF arm the
        trajectory must stay inside the joint limits on ``t_range`` (proved with arb) and the box
        must be physically consistent (:mod:`rctc.problem.physical`), else ``InputError``.
    box : ParameterBox
        Where the true parameters lie.
    trajectory : Trajectory
    gains : Gains
    disturbance_bound : (n,) array
        ``|tau_d,i(t)| <= d_i`` [N m] for all t, d_i in [0, 1e9].
    e0, de0 : (n,) arrays
        Initial error set ``|e_i(0)| <= e0_i`` [rad], ``|de_i(0)| <= de0_i`` [rad/s];
        e0_i in [0, 10], de0_i in [0, 1e3].
    """

    manipulator: Manipulator
    box: ParameterBox
    trajectory: Trajectory
    gains: Gains
    disturbance_bound: np.ndarray
    e0: np.ndarray
    de0: np.ndarray
    name: str = "problem"

    def __post_init__(self):
        n = self.manipulator.n
        if not isinstance(self.box, ParameterBox):
            raise InputError("box", "a ParameterBox", self.box)
        if self.box.names != self.manipulator.parameter_names:
            raise InputError("box", f"a box over {list(self.manipulator.parameter_names)}",
                             list(self.box.names))
        if not isinstance(self.trajectory, Trajectory):
            raise InputError("trajectory", "a Trajectory", self.trajectory)
        if self.trajectory.n != n:
            raise InputError("trajectory.q_d", f"{n} expressions (one per joint)",
                             list(self.trajectory.expressions))
        if not isinstance(self.gains, Gains):
            raise InputError("gains", "a Gains", self.gains)
        self.gains.k_vector(n)
        object.__setattr__(self, "disturbance_bound",
                           _vector("disturbance.bound", self.disturbance_bound, n, kind="disturbance"))
        object.__setattr__(self, "e0", _vector("initial_error.e", self.e0, n, kind="initial_e"))
        object.__setattr__(self, "de0", _vector("initial_error.de", self.de0, n, kind="initial_de"))
        if getattr(getattr(self.manipulator, "model", None), "source", None) == "urdf":
            problems = _spatial_problems(self.manipulator, self.box, self.trajectory)
            if problems:
                raise _fresh(problems[0]) if len(problems) == 1 else _TrajectoryErrors(problems)

    @property
    def n(self) -> int:
        return self.manipulator.n

    @classmethod
    def paper(cls, k: float | Sequence[float] | None = None) -> "Problem":
        """The paper's setup (Section 5): ±15 % on m, l, v, p (lc tied to l), q_d = sin 2πt,
        kp = 5, kv = 3, k = 15, |tau_d| <= 1 (the sin t disturbance), zero initial error.

        Loaded from the shipped config (:func:`rctc.problem.config.paper_config`, the single
        source); ``k`` [N m] replaces its robust gain.
        """
        if _PAPER_SOURCE is None:   # rctc.problem (its __init__) always imports the config layer
            raise RuntimeError("rctc.problem.config is not loaded: import rctc.problem")
        problem = _PAPER_SOURCE()
        return problem if k is None else problem.with_gains(problem.gains.with_k(k))

    def with_gains(self, gains: Gains) -> "Problem":
        return Problem(self.manipulator, self.box, self.trajectory, gains, self.disturbance_bound,
                       self.e0, self.de0, self.name)

    def with_box(self, box: ParameterBox) -> "Problem":
        return Problem(self.manipulator, box, self.trajectory, self.gains, self.disturbance_bound,
                       self.e0, self.de0, self.name)
