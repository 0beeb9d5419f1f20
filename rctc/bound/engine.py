r"""Certified worst-case bound on the mismatch ``rho`` and the minimal robust gain ``k``.

Units: SI (rad, rad/s, rad/s², N·m, kg, m, s).

What is bounded
---------------
The closed loop of the corrected robust law (DESIGN.md) is ``M dS + C S = -kv M0 S - k sign(S) - rho``
with the complete mismatch (paper eq. 26 plus the disturbance it omits)::

    rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0),
    q = q_d(t) + e,  dq = dq_d + de,  dq_r = dq_d - gamma e,  ddq_r = ddq_d - gamma de,

``gamma = kp/kv`` (eq. 30).  The Coulomb part is ``(p_i - p0_i) sigma_i`` with a *shared*
set-valued sign ``sigma_i in sgn(dq_i)`` (``[-1, 1]`` at ``dq_i = 0``); ``|tau_d,i| <= d_i`` is
independent of everything, so it adds ``d_i``.  With ``V = S^T M S / 2``::

    dV/dt = -kv S^T M0 S - sum_i (k_i |S_i| + rho_i S_i)  <=  -kv S^T M0 S   if  k_i >= |rho_i|,

so the componentwise sign law needs ``k_i >= sup |rho_i|`` per joint (scalar: ``k >= sup ||rho||_inf``).
We compute, per joint, a rigorous upper bound ``U_i`` and a witnessed lower bound ``L_i`` of
``sup |rho_i|`` over the parameter box x one period of ``t`` (or the horizon) x the error tube, and
the same for ``||rho||_inf`` and ``||rho||_2``.

How (the structure that makes it fast and tight)
------------------------------------------------
``rho = Y(q,dq,dq_r,ddq_r) pi(theta) - Y(q,dq,dq,ddq_d) pi(theta0) + tau_d`` and every base
parameter is one mass/inertia/friction coefficient times a monomial in the lengths (times ``g``):
for fixed lengths and state, ``rho`` is *jointly affine* in the "linear" parameters ``x_L`` (masses,
inertias, viscous and Coulomb coefficients; found symbolically: all second derivatives vanish).
With ``c`` the box centre and ``r`` its half-widths,

    rho_i = f_i(z) + sum_k a_ik(z) (x_k - c_k),      sup_{x_L} |rho_i| = |f_i(z)| + sum_k |a_ik(z)| r_k,

exactly, where ``z = (t, x_N, e, de)`` collects time, the non-linear parameters (lengths, …) and the
tube.  So branch and bound only splits ``z``.  On a box ``Z`` each of ``f_i, a_ik`` is enclosed by
the centred (mean-value) form ``f(z_c) + grad f(Z) (Z - z_c)`` (second-order convergence), with the
gradients generated once per structure by SymPy from the model's exact expressions, or — for a
model given by programs only (a URDF arm) — recorded from ``model.dynamics`` on a tape with
forward-mode duals (:mod:`rctc.bound.program_build`; the same programs and input layout, so
everything below is shared); the box value ``|f_i(z_c)| + sum |a_ik(z_c)| r_k
+ d_i`` at its centre is an *attained* value (with ``x_k = c_k ± r_k`` and ``tau_d,i = ±d_i``), i.e.
a witness.  ``sigma`` is ``+1``/``-1`` on boxes where the enclosure of ``dq_i`` has one sign, and
``[-1, 1]`` otherwise.  For ``||rho||_2`` the parameters that enter several joints ("shared") are
enumerated over their two end points (at most 2**10 patterns; for program-built models the 4
widest shared parameters, the others bounded per joint).

Where the enclosures of all terms have a sign and ``sigma`` is fixed, the per-joint objective
``h_i = |f_i| + sum_k r_k |a_ik|`` is tested for monotonicity in each dimension (sign of the
enclosure of ``dh_i/dz_j``); a monotone box is replaced by its face (this makes the lengths, whose
worst case is on the boundary of the box, exact).

Rigour: the search uses fast vectorised float midpoint-radius balls (same propagation rules as arb,
but not outward rounded) only to *find* the partition; the reported ``U_i`` is the maximum over a
covering partition of the same enclosures re-evaluated in python-flint ``arb`` ball arithmetic
(outward rounded, ``pi`` and rationals as balls), with every face reduction proved again in arb
(if a proof fails the whole box is bounded instead) and leaves refined further where arb is wider
than the search predicted.  Only the gradients that are zero *symbolically* (known when the code
is generated, ``Program.zero``) are skipped in the centred forms; every other gradient, including
integer constants such as ``d(dq_i)/d(de_i) = 1``, is used.  The partition is recorded so that
:func:`verify_partition` can recompute everything with arb from scratch.  The lower bound ``L_i``
is the best witness (box centres, then CasADi/IPOPT multistart); it is re-evaluated with
:func:`rho_numeric`, which uses only the compiled model (:class:`~rctc.model.Manipulator`), not the
code generated here.  NaN or inf in ``U``, ``L`` or a witness is a numerical failure
(:class:`~rctc.errors.NumericalError`), never a verdict.

Budgets and outcomes
--------------------
Every decision is taken on counts, never on the clock, so the same input gives the same partition,
bounds and verdict on any machine: ``work_budget`` box evaluations per per-joint objective (half of
it for the 2-norm), of which the float search may use half (it stops earlier once the gap
``rel_gap`` is reached); the arb pass evaluates the whole recorded partition and refines leaves
while the objective's count is below the budget; IPOPT runs a fixed ``max_iter``.  ``time_limit``
is only an outer abort (:class:`~rctc.errors.NumericalError`, CLI exit 3).  Timings are reported
under ``stats`` keys ending in ``_seconds`` (stripped from certificates).  The verdict has three
values: ``certified`` (tube invariant and ``k_i >= U_i`` for all joints, exit 0), ``not_certified``
(a witness proves ``k_i < |rho_i|`` somewhere on the tube, exit 1) and ``inconclusive``
(``L_i <= k_i < U_i``: the budget or the target gap stopped before the question was decided — a
larger ``work_budget`` or smaller ``rel_gap`` may decide it — or the tube closure is unproved
because the inertia bounds are not certified; exit 4).

Invariance closure (the error tube)
-----------------------------------
``rho`` depends on ``(e, de)``, so the tube must follow from the gains.  Let
``mu_min I <= M(q, theta) <= mu_max I`` on the box (issue 5, :func:`rctc.lmi.inertia_bounds`),
``S0 = || gamma e0 + de0 ||_2`` (worst case over the initial set), ``s = sqrt(mu_max/mu_min) S0``,
and the *strictly inflated* radii ``s' = max((1 + eps) s, s_floor)``,
``E_i = (1 + eps) max(e0_i, s'/gamma)``, ``dE_i = s' + gamma E_i``.  Let ``T = {|e_i| <= E_i,
|de_i| <= dE_i}`` and suppose ``k_i >= U_i >= sup_T |rho_i|``.  Let ``t*`` be the first time the
state leaves ``T`` (it starts in the interior).  On ``[0, t*]`` the state is in ``T``, so
``dV/dt <= 0`` (for the Filippov solution too: ``S_i sgn(S_i) = |S_i|``) and
``mu_min ||S||² <= 2V(t) <= 2V(0) <= mu_max S0²``, i.e. ``||S(t)|| <= s``.  The filter
``de = -gamma e + S`` gives ``|e_i(t)| <= max(|e_i(0)|, s/gamma) < E_i`` and
``|de_i| <= |S_i| + gamma |e_i| < dE_i``: at ``t*`` the state is strictly inside ``T``, so by
continuity it cannot leave — contradiction.  Hence the state stays in ``T`` for all time (for all
``t`` when the trajectory is periodic and ``t`` ranges over one period; on the horizon otherwise),
``V`` is non-increasing and ``dV/dt <= -kv mu0_min ||S||²`` gives ``S -> 0`` and ``e, de -> 0``
(Theorem 1 with the corrected sign).  ``invariant=True`` is reported only if ``k_given >= U``
computed over this very tube.  With zero initial error ``s = 0`` and the tube is the floor
``s_floor`` (default 1e-6 rad/s), so the bound is essentially the one at ``e = de = 0``.

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators":
Section 4 (eqs. 13–35; rho is eq. 26), Section 5 (the setup, eqs. 37–39).
Moore, Kearfott, Cloud, *Introduction to Interval Analysis* (SIAM 2009), ch. 6 (mean-value form).
Johansson, "Arb: efficient arbitrary-precision midpoint-radius interval arithmetic" (2017).
"""
from __future__ import annotations

import functools
import gc
import itertools
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from flint import arb

from rctc import progress as _progress
from rctc.bound.batch_code import BatchEval, batch_code, next_token
from rctc.bound.inertia import inertia_bounds
from rctc.bound.parallel import ReplayStarts, check_workers, map_ordered
from rctc.bound.program_build import (
    build_from_program,
    has_exact_expressions,
    joint_programs,
    linear_box,
    rho_from_dynamics,
)
from rctc.budgets import DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET, MAX_WORK_BUDGET
from rctc.errors import InputError, NumericalError
from rctc.expr import T as T_SYMBOL
from rctc.model.program import (
    ARB,
    BALL,
    FLOAT,
    IV,
    Ball,
    Iv,
    UnsupportedExpression,
    arb_interval,
    casadi_backend,
    compile_program,
)
from rctc.numfmt import vector
from rctc.problem.core import Problem, trajectory_symbols

__all__ = [
    "rho_numeric", "bound_mismatch", "verify_partition", "compute_tube", "BoundResult",
    "JointBound", "NormBound", "TubeResult",
]

TUBE_INFLATION = 1e-3      # eps of the strict inflation
TUBE_FLOOR = 1e-6          # s_floor [rad/s]
_SEARCH_ARITH = "ball"   # "ball" (midpoint-radius, like arb: default) or "interval" (end points)
_MAX_SHARED = 10           # at most 2**10 sign patterns for the 2-norm
_MAX_SHARED_PROGRAM = 4    # program-built models (URDF arms): the 4 widest shared parameters
_POLISH_MAX = 1e100        # no IPOPT polish from a witness with |rho| above this (float overflow)


# ----------------------------------------------------------------------------------------------
# Point evaluation (independent of the generated code: uses only the compiled model)
# ----------------------------------------------------------------------------------------------
def rho_numeric(problem: Problem, theta_full, t, e, de, *, sigma=None, tau_d=None) -> np.ndarray:
    """Mismatch ``rho`` at given points, shape ``(..., n)`` [N m].

    Parameters
    ----------
    problem : Problem
        Supplies the model, the nominal parameters (``box.nominal``), the trajectory and ``gamma``.
    theta_full : (..., p) array
        True full parameter vectors.
    t : (...,) array
        Time [s].
    e, de : (..., n) arrays
        Tracking error ``q - q_d`` [rad] and its rate [rad/s].
    sigma : (..., n) array, optional
        Value of the set-valued Coulomb sign (``sigma_i in sgn(dq_i)``); default ``numpy.sign(dq)``.
    tau_d : (..., n) array, optional
        Disturbance [N m]; default 0.

    References
    ----------
    Paper eq. (26) plus ``tau_d``; DESIGN.md "Closed loop".
    """
    man = problem.manipulator
    n = man.n
    names = man.parameter_names
    th = np.asarray(theta_full, dtype=float)
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    de = np.asarray(de, dtype=float)
    gam = problem.gains.gamma
    traj = problem.trajectory
    qd, dqd, ddqd = traj.q_d(t), traj.dq_d(t), traj.ddq_d(t)
    q = qd + e
    dq = dqd + de
    dqr = dqd - gam * e
    ddqr = ddqd - gam * de
    th0 = problem.box.nominal
    if not has_exact_expressions(man.model):   # program-only model (URDF): its dynamics program
        sig = np.sign(dq) if sigma is None else np.asarray(sigma, dtype=float)
        out = rho_from_dynamics(man.model, th, th0, q, dq, dqr, ddqr, ddqd, sig)
        return out if tau_d is None else out + np.asarray(tau_d, dtype=float)
    pidx = [names.index(f"p{i}") for i in range(1, n + 1)]
    th_np = np.array(th, copy=True)
    th_np[..., pidx] = 0.0
    th0_np = np.array(th0, copy=True)
    th0_np[..., pidx] = 0.0
    sig = np.sign(dq) if sigma is None else np.asarray(sigma, dtype=float)
    mv = lambda A, x: np.einsum("...ij,...j->...i", A, x)  # noqa: E731
    true = (mv(man.M(q, th), ddqr) + mv(man.C(q, dq, th), dqr) + man.G(q, th) + man.F(dq, th_np)
            + (th[..., pidx] - th0[pidx]) * sig)
    nom = mv(man.M(q, th0), ddqd) + mv(man.C(q, dq, th0), dq) + man.G(q, th0) + man.F(dq, th0_np)
    out = true - nom
    if tau_d is not None:
        out = out + np.asarray(tau_d, dtype=float)
    return out


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------
def _f(x):
    return None if x is None else float(x)


@dataclass(frozen=True)
class JointBound:
    """Bound on ``sup |rho_i|`` of one joint (or on a norm of ``rho``).

    ``upper`` is rigorous (arb); ``lower`` is attained at ``witness``; ``gap = (upper-lower)/lower``.
    """

    upper: float
    lower: float
    gap: float
    witness: dict

    def to_dict(self) -> dict:
        gap = self.gap if math.isfinite(self.gap) else None   # None: lower bound 0
        return {"upper": self.upper, "lower": self.lower, "gap": gap, "witness": self.witness}


NormBound = JointBound


@dataclass(frozen=True)
class TubeResult:
    """The error tube over which ``rho`` is bounded, and whether it is invariant.

    Attributes
    ----------
    e_max, de_max : (n,) arrays
        Tube half-widths ``E_i`` [rad], ``dE_i`` [rad/s].
    S_max : float
        Inflated bound ``s'`` on ``||S||_2`` [rad/s].
    e0, de0 : (n,) arrays
        The initial set.
    S0 : float
        ``||gamma e0 + de0||_2``.
    mu_min, mu_max : float or None
        Inertia bounds used (None when not needed, i.e. ``S0 = 0``).
    invariant : bool
        True iff ``k_given >= U`` over this tube (see the module docstring).
    reason : str
    """

    e_max: np.ndarray
    de_max: np.ndarray
    S_max: float
    e0: np.ndarray
    de0: np.ndarray
    S0: float
    mu_min: float | None
    mu_max: float | None
    invariant: bool
    reason: str
    inflation: float = TUBE_INFLATION
    floor: float = TUBE_FLOOR

    def to_dict(self) -> dict:
        return {"e_max": self.e_max.tolist(), "de_max": self.de_max.tolist(), "S_max": self.S_max,
                "e0": self.e0.tolist(), "de0": self.de0.tolist(), "S0": self.S0,
                "mu_min": _f(self.mu_min), "mu_max": _f(self.mu_max), "invariant": self.invariant,
                "reason": self.reason, "inflation": self.inflation, "floor": self.floor}


@dataclass(frozen=True)
class BoundResult:
    """Result of :func:`bound_mismatch`.

    Attributes
    ----------
    status : {"certified", "not_certified", "inconclusive"}
        ``certified`` iff the tube is invariant, i.e. ``k_given_i >= U_i`` for every joint;
        ``not_certified`` iff some ``k_given_i < L_i`` (a witness proves the condition fails);
        ``inconclusive`` otherwise (``L_i <= k_given_i < U_i`` for some joint, or the inertia bounds
        of the tube are not certified).
    message : str
    reasons : list of str
        Why it is not certified (empty when certified).
    per_joint : list of JointBound
    inf_norm, two_norm : JointBound
        Bounds on ``sup ||rho||_inf`` and ``sup ||rho||_2``.
    k_required : (n,) array
        ``U_i``: the per-joint gain that is certified sufficient [N m].
    k_scalar_required : float
        ``inf_norm.upper``.
    k_given : (n,) array
    tube : TubeResult
    partition : dict
        What :func:`verify_partition` needs to re-check the upper bounds.
    stats : dict
        Work counts (``work_budget``, per objective ``search_boxes``, ``arb_boxes``,
        ``work_used``, ``budget_exhausted``) and timings (keys ending in ``_seconds``; never part
        of a verdict).
    """

    status: str
    message: str
    reasons: list
    per_joint: list
    inf_norm: JointBound
    two_norm: JointBound
    k_required: np.ndarray
    k_scalar_required: float
    k_given: np.ndarray
    tube: TubeResult
    partition: dict
    stats: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def to_dict(self, *, include_partition: bool = True) -> dict:
        d = {"status": self.status, "message": self.message, "reasons": list(self.reasons),
             "rho": {"per_joint": [j.to_dict() for j in self.per_joint],
                     "inf_norm": self.inf_norm.to_dict(), "two_norm": self.two_norm.to_dict()},
             "k_required": self.k_required.tolist(), "k_scalar_required": self.k_scalar_required,
             "k_given": self.k_given.tolist(), "tube": self.tube.to_dict(), "stats": self.stats}
        if include_partition:
            d["partition"] = self.partition
        return d


# ----------------------------------------------------------------------------------------------
# The outer wall-time abort (never changes a result: it only turns a run into a numerical failure)
# ----------------------------------------------------------------------------------------------
class _Abort:
    """Outer wall-time abort: :meth:`check` raises :class:`NumericalError` once ``time_limit``
    seconds have passed.  Nothing else in this module looks at the clock for a decision."""

    def __init__(self, time_limit):
        self.time_limit = None if time_limit is None else float(time_limit)
        self.t0 = time.perf_counter()

    def check(self, where: str) -> None:
        if self.time_limit is not None and time.perf_counter() - self.t0 > self.time_limit:
            raise NumericalError(f"numerical failure: time limit of {self.time_limit:g} s exceeded in "
                                 f"{where}; raise bound.time_limit (CLI --time-limit) or lower "
                                 "bound.work_budget (CLI --work-budget)")


_NO_ABORT = _Abort(None)


def _finite_or_fail(what: str, values) -> None:
    """NaN/inf in a bound, an enclosure or a witness is a numerical failure, never a verdict."""
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise NumericalError(f"numerical failure: {what} is not finite ({arr.tolist()!r}); the "
                             "problem overflows float64 or the trajectory is singular on t_range")


# ----------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------
def _finite_pos(field_name, x, *, allow_zero=False):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError(field_name, "a real number", x) from None
    if isinstance(x, bool) or not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(field_name, "a finite " + ("non-negative" if allow_zero else "positive")
                         + " number", x)
    return v


def _work_budget(x, field_name="work_budget") -> int:
    """A work budget: an integer number of box evaluations in ``1..MAX_WORK_BUDGET``."""
    ok = isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))
    if not ok and isinstance(x, float) and math.isfinite(x) and x == int(x):
        ok, x = True, int(x)
    if not ok or not (1 <= int(x) <= MAX_WORK_BUDGET):
        raise InputError(field_name, f"an integer number of box evaluations in 1..{MAX_WORK_BUDGET}", x,
                         f"the default is {DEFAULT_WORK_BUDGET}")
    return int(x)


def _validate(problem, rel_gap, work_budget, time_limit, inertia) -> int:
    """Re-check everything the bound relies on (objects may have been built without validation);
    returns the work budget as an int."""
    if not isinstance(problem, Problem):
        raise InputError("problem", "a rctc.problem.Problem", type(problem).__name__)
    _finite_pos("rel_gap", rel_gap)
    work_budget = _work_budget(work_budget)
    _finite_pos("time_limit", time_limit)
    box = problem.box
    for u, a, b in zip(box.uncertain_names, box.lo, box.hi, strict=True):
        if not (math.isfinite(a) and math.isfinite(b)):
            raise InputError(f"box.{u}", "finite bounds", (float(a), float(b)))
        if a > b:
            raise InputError(f"box.{u}", "lower <= upper (a non-empty interval)", (float(a), float(b)))
    if not np.all(np.isfinite(box.nominal)):
        raise InputError("box.nominal", "finite numbers", box.nominal.tolist())
    g = problem.gains
    _finite_pos("gains.kp", g.kp)
    _finite_pos("gains.kv", g.kv)
    gam = _finite_pos("gains.gamma", g.gamma)
    if abs(gam - g.kp / g.kv) > 1e-12 * gam:
        raise InputError("gains.gamma", f"kp/kv = {g.kp / g.kv!r} (eq. 30)", gam,
                         "Omit gamma or make kp = gamma*kv")
    for i, k in enumerate(g.k_vector(problem.n)):
        _finite_pos(f"gains.k[{i}]", k, allow_zero=True)
    for nm, arr in (("disturbance.bound", problem.disturbance_bound), ("initial_error.e", problem.e0),
                    ("initial_error.de", problem.de0)):
        for i, v in enumerate(np.asarray(arr, dtype=float)):
            _finite_pos(f"{nm}[{i}]", v, allow_zero=True)
    if inertia is not None:
        if not isinstance(inertia, (tuple, list)) or len(inertia) != 2:
            raise InputError("inertia", "a pair (mu_min, mu_max)", inertia)
        lo = _finite_pos("inertia.mu_min", inertia[0])
        hi = _finite_pos("inertia.mu_max", inertia[1])
        if lo > hi:
            raise InputError("inertia", "mu_min <= mu_max", tuple(inertia))
    return work_budget


# ----------------------------------------------------------------------------------------------
# Symbolic structure (generated once per structure, cached)
# ----------------------------------------------------------------------------------------------
_KIND_ORDER = ("m", "I", "v", "p", "g", "lc", "l")


def _kind(name):
    for k in ("lc", "m", "l", "I", "v", "p"):
        if name.startswith(k) and name[len(k):].isdigit():
            return k
    return name


class _Model:
    """Generated programs for one structure (see :func:`_build`)."""


def _structure_key(problem):
    box = problem.box
    nom = box.nominal
    zero = tuple(nm for nm, v in zip(box.names, nom, strict=True) if v == 0.0)
    ties = tuple(sorted((k, s) for k, (s, _f) in box.ties.items()))
    # the DynamicsModel hashes and compares by its structure_key (its theta0 plays no part here)
    return (problem.manipulator.model, tuple(problem.trajectory.expressions),
            tuple(box.uncertain_names), ties, zero)


@functools.lru_cache(maxsize=16)
def _build(key) -> _Model:
    sd, exprs, unc, ties, zero = key   # sd: the problem's DynamicsModel (rctc.model.interface)
    if not has_exact_expressions(sd):   # no exact M, C, G, F (e.g. URDF): record model.dynamics
        return build_from_program(key)
    n = sd.n
    names = sd.parameter_names
    sym = dict(zip(names, sd.theta, strict=True))
    ties = dict(ties)
    t0 = time.perf_counter()

    # constants (inputs bound at evaluation time)
    Kgam = sp.Symbol("K_gamma")
    K0 = {nm: (sp.Integer(0) if nm in zero else sp.Symbol(f"K0_{nm}")) for nm in names}
    KT = {nm: sp.Symbol(f"KT_{nm}") for nm in ties}

    def true_value(nm):
        if nm in unc:
            return sym[nm]
        if nm in ties:
            return KT[nm] * true_value(ties[nm])
        return K0[nm]

    th_true = {nm: true_value(nm) for nm in names}
    xs = [sym[u] for u in unc]

    # linear parameters: rho is jointly affine in them (checked on the base parameters)
    pis = [p.xreplace({sym[nm]: th_true[nm] for nm in names}) for p in sd.pi]
    order = sorted(range(len(unc)), key=lambda j: (_KIND_ORDER.index(_kind(unc[j]))
                                                    if _kind(unc[j]) in _KIND_ORDER else 99, j))
    lin = []
    for j in order:
        ok = True
        for k in lin + [j]:
            if any(sp.expand(sp.diff(p, xs[j], xs[k])) != 0 for p in pis):
                ok = False
                break
        if ok:
            lin.append(j)
    lin = sorted(lin)
    nl = [j for j in range(len(unc)) if j not in lin]
    KC = {unc[j]: sp.Symbol(f"KC_{unc[j]}") for j in lin}

    # state symbols
    e = sp.symbols(f"e1:{n + 1}", real=True)
    de = sp.symbols(f"de1:{n + 1}", real=True)
    s = sp.symbols(f"sigma1:{n + 1}", real=True)
    qd = sp.symbols(f"qd1:{n + 1}", real=True)
    dqd = sp.symbols(f"dqd1:{n + 1}", real=True)
    ddqd = sp.symbols(f"ddqd1:{n + 1}", real=True)
    d3qd = sp.symbols(f"dddqd1:{n + 1}", real=True)
    q = [qd[i] + e[i] for i in range(n)]
    dq = [dqd[i] + de[i] for i in range(n)]
    dqr = sp.Matrix([dqd[i] - Kgam * e[i] for i in range(n)])
    ddqr = sp.Matrix([ddqd[i] - Kgam * de[i] for i in range(n)])
    st = {sd.q[i]: q[i] for i in range(n)}
    st.update({sd.dq[i]: dq[i] for i in range(n)})
    Fs = sd.F.xreplace({sp.sign(sd.dq[i]): s[i] for i in range(n)})

    def model_at(values):
        rep = dict(st)
        rep.update({sym[nm]: values[nm] for nm in names})
        return (sd.M.xreplace(rep), sd.C.xreplace(rep), sd.G.xreplace(rep), Fs.xreplace(rep))

    Mt, Ct, Gt, Ft = model_at(th_true)
    M0, C0, G0, F0 = model_at(K0)
    rho = Mt * ddqr + Ct * dqr + Gt + Ft - (M0 * sp.Matrix(ddqd) + C0 * sp.Matrix(dq) + G0 + F0)
    rho = [sp.expand(rho[i]) for i in range(n)]
    at_c = {sym[unc[j]]: KC[unc[j]] for j in lin}
    f = [r.xreplace(at_c) for r in rho]
    # f is affine in sigma with coefficients like (KC_p - K0_p): keep them factored so that an
    # interval sigma = [-1, 1] multiplies an exact (often zero) difference, not two large numbers
    f_aff = []
    for r in f:
        coef = [sp.diff(r, s[i]) for i in range(n)]
        if any(sp.diff(c_, s[i]) != 0 for c_ in coef for i in range(n)):
            f_aff.append(r)
            continue
        f0 = sp.expand(r.xreplace({s[i]: 0 for i in range(n)}))
        f_aff.append(f0 + sum((sp.Mul(sp.factor(c_), s[i], evaluate=False)
                               for i, c_ in enumerate(coef) if c_ != 0), sp.Integer(0)))
    f = f_aff
    a_pairs, a_exprs = [], []
    for i in range(n):
        for kk, j in enumerate(lin):
            ex = sp.diff(rho[i], xs[j])
            if ex != 0:
                a_pairs.append((i, kk))
                a_exprs.append(ex)
    vals = f + a_exprs

    # z = (t, x_N, e, de)
    # the expressions were validated on the problem's own t_range by Trajectory; building a
    # Trajectory here would re-check them on the default range (0, 1)
    qsym, dqsym, ddqsym, d3qsym = trajectory_symbols(exprs)
    tsym = T_SYMBOL
    zsyms = [tsym] + [xs[j] for j in nl] + list(e) + list(de)
    D = len(zsyms)

    def grad(ex):
        out = [sum((sp.diff(ex, qd[i]) * dqd[i] + sp.diff(ex, dqd[i]) * ddqd[i]
                    + sp.diff(ex, ddqd[i]) * d3qd[i] for i in range(n)), sp.Integer(0))]
        out += [sp.diff(ex, zz) for zz in zsyms[1:]]
        return out

    grads = [g for ex in vals for g in grad(ex)]
    dq_vals = list(dq)
    dq_grads = [g for ex in dq_vals for g in grad(ex)]

    const_syms = [Kgam] + [K0[nm] for nm in names if nm not in zero] + [KT[nm] for nm in ties] \
        + [KC[unc[j]] for j in lin]
    inputs = zsyms + list(s) + const_syms
    prelude = ([(qd[i], qsym[i]) for i in range(n)] + [(dqd[i], dqsym[i]) for i in range(n)]
               + [(ddqd[i], ddqsym[i]) for i in range(n)]
               + [(d3qd[i], d3qsym[i]) for i in range(n)])
    try:
        mdl = _Model()
        mdl.P_val = compile_program(inputs, vals, prelude)
        mdl.P_grad = compile_program(inputs, grads, prelude)
        mdl.P_dq = compile_program(inputs, dq_vals, prelude)
        mdl.P_dqg = compile_program(inputs, dq_grads, prelude)
    except UnsupportedExpression as exc:
        raise InputError("trajectory.q_d", "expressions built from + - * / integer powers, sin, cos, exp",
                         list(exprs), str(exc)) from None
    mdl.nK = len(const_syms)
    mdl.n, mdl.D, mdl.unc, mdl.lin, mdl.nl = n, D, unc, lin, nl
    mdl.names, mdl.zero, mdl.ties = names, zero, ties
    mdl.z_names = ["t"] + [unc[j] for j in nl] + [f"e{i + 1}" for i in range(n)] \
        + [f"de{i + 1}" for i in range(n)]
    mdl.a_pairs = a_pairs
    mdl.n_val = len(vals)
    # structural zeros are known symbolically at generation time: only those may be skipped.  (A
    # generated program returns a Python int for ANY integer constant, e.g. d(dq_i)/d(de_i) = 1,
    # so the type of a value says nothing about it being zero.)
    mdl.grad_nz = [not zz for zz in mdl.P_grad.zero]
    mdl.dqg_nz = [not zz for zz in mdl.P_dqg.zero]
    # which linear parameters enter which joints
    joints_of = {kk: sorted({i for i, k2 in a_pairs if k2 == kk}) for kk in range(len(lin))}
    mdl.shared = [kk for kk, js in joints_of.items() if len(js) > 1]
    mdl.build_seconds = time.perf_counter() - t0
    mdl.n_ops = mdl.P_val.n_ops + mdl.P_grad.n_ops + mdl.P_dq.n_ops + mdl.P_dqg.n_ops
    return mdl


def _constants(problem, mdl) -> list:
    box = problem.box
    nom = box.nominal
    ks = [problem.gains.gamma] + [float(nom[box.names.index(nm)]) for nm in mdl.names if nm not in mdl.zero]
    ks += [float(box.ties[nm][1]) for nm in mdl.ties]
    ks += [float(x) for x in linear_box(mdl, box)[2]]   # centres of the linear variables
    return ks


# ----------------------------------------------------------------------------------------------
# Objectives on enclosures (shared by the float-interval search and the arb re-evaluation)
# ----------------------------------------------------------------------------------------------
class _Ctx:
    """Per-problem numbers: constants, radii, disturbance, domain."""

    def __init__(self, problem, mdl, tube):
        box = problem.box
        self.problem, self.mdl = problem, mdl
        self.arith = _SEARCH_ARITH
        self.K = _constants(problem, mdl)
        # the linear variables: the linear parameters (box intervals), then for URDF arms the
        # relaxed first moments of bodies with uncertain COMs (program_build.RelaxedBody)
        self.lo_lin, self.hi_lin, self.c = linear_box(mdl, box)
        self.r = np.maximum(self.hi_lin - self.c, self.c - self.lo_lin)
        self.d = np.asarray(problem.disturbance_bound, dtype=float)
        t0, t1 = problem.trajectory.t_range
        n = mdl.n
        self.lo0 = np.array([t0] + [box.lo[j] for j in mdl.nl] + list(-tube.e_max) + list(-tube.de_max))
        self.hi0 = np.array([t1] + [box.hi[j] for j in mdl.nl] + list(tube.e_max) + list(tube.de_max))
        # index lists of the a's per joint
        self.a_of = [[(o, kk) for o, (i, kk) in enumerate(mdl.a_pairs) if i == j] for j in range(n)]
        shared = mdl.shared if len(mdl.shared) <= _MAX_SHARED else []
        if getattr(mdl, "source", None) == "program" and len(mdl.shared) > _MAX_SHARED_PROGRAM:
            # 2**len(shared) patterns per box: keep the widest few as shared, the others are
            # bounded per joint (sound, only looser; the per-joint objectives do not use this)
            widest = sorted(mdl.shared, key=lambda kk: (-float(self.r[kk]), kk))[:_MAX_SHARED_PROGRAM]
            shared = sorted(widest)
        self.shared = shared
        self.patterns = list(itertools.product((-1.0, 1.0), repeat=len(shared))) if shared else [()]


def _objectives(ctx, F, A, mag, absf, sqrt, two_norm=True):
    """Per-joint bounds and 2-norm bound from enclosures F[i], A[o] (any arithmetic).

    ``mag`` maps an enclosure to an upper bound of its absolute value.  ``two_norm=False`` skips
    the 2-norm (returned as None): its sign patterns cost ``2**len(shared)`` and a per-joint
    objective does not use it (the per-joint values are the same either way).
    """
    n = ctx.mdl.n
    r, d = ctx.r, ctx.d
    per = []
    for i in range(n):
        u = mag(F[i])
        for o, kk in ctx.a_of[i]:
            u = u + mag(A[o]) * float(r[kk])
        per.append(u + float(d[i]))
    best2 = None
    for pat in (ctx.patterns if two_norm else ()):
        tot = 0
        sh = dict(zip(ctx.shared, pat, strict=True))
        for i in range(n):
            x = F[i]
            priv = 0
            for o, kk in ctx.a_of[i]:
                if kk in sh:
                    x = x + A[o] * (sh[kk] * float(r[kk]))
                else:
                    priv = priv + mag(A[o]) * float(r[kk])
            u = mag(x) + priv + float(d[i])
            tot = tot + u * u
        v = sqrt(tot)
        best2 = v if best2 is None else absf(best2, v)
    return per, best2


# ----------------------------------------------------------------------------------------------
# Vectorised float-interval evaluation of a batch of boxes (search)
# ----------------------------------------------------------------------------------------------
def _as_iv(x, N, cls=Iv):
    if isinstance(x, (Iv, Ball)):
        return cls(np.broadcast_to(x.lo, (N,)), np.broadcast_to(x.hi, (N,)))
    x = np.broadcast_to(np.asarray(x, dtype=float), (N,))
    return cls(x, x)


#: memory units of one float search evaluation: (boxes evaluated at once) x (operations of the
#: objective's programs) <= _EVAL_CELLS.  A generated program keeps every intermediate alive until
#: it returns (one midpoint-radius pair of arrays per operation and box, ~16 bytes), so a batch of
#: 16384 boxes on Panda's ~1.4e5-operation programs needed > 20 GB; batches are evaluated in
#: chunks of at most ``_EVAL_CELLS // n_ops`` boxes instead (~0.3-1 GB).  Every operation is
#: elementwise over the boxes, so the chunked result is bitwise the one of the whole batch: the
#: chunk size changes memory and speed, never a partition, a bound or a certificate.
_EVAL_CELLS = 2 ** 25


#: at most this many boxes per chunk (the VM's programs keep only their outputs per box)
_MAX_CHUNK = 4096


def _chunk_cells(ctx, obj) -> int:
    """Values kept per box by objective ``obj``'s programs (:func:`rctc.model.vm.box_cells`)."""
    from rctc.model.vm import box_cells
    mdl = ctx.mdl
    jp = joint_programs(mdl, obj)
    return sum(box_cells(p) for p in (jp.P_val, jp.P_grad, mdl.P_dq, mdl.P_dqg))


def _chunk_boxes(ctx, obj) -> int:
    """Boxes per chunk of :func:`_eval_batch` for objective ``obj`` (a count from program sizes)."""
    return max(1, min(_MAX_CHUNK, _EVAL_CELLS // _chunk_cells(ctx, obj)))


def _lipschitz_faces(mdl) -> bool:
    """Face reductions where a term of the per-joint objective may vanish (program-built models).

    ``h_i = |f_i| + sum_k r_k |a_ik|``; on a box where ``x`` (one of the terms) has a sign,
    ``d|x|/dz_j = sign(x) dx/dz_j``; where its enclosure contains 0, ``|x|`` is still Lipschitz
    with ``d|x|/dz_j in [-|dx/dz_j|, |dx/dz_j|]`` almost everywhere, so ``dh_i/dz_j`` lies in the
    sum of those intervals, and ``h_i`` is monotone in ``z_j`` on the box when that sum excludes 0
    (the sup is then on the face).  The SymPy-built models keep the older rule (every term must
    have a sign), so their partitions and committed certificates do not change."""
    return getattr(mdl, "source", None) == "program"


def _eval_batch(ctx, lo, hi, two_norm=True, obj=None):
    """Upper bounds (float intervals), centre values (attained) and split scores of boxes
    (``two_norm=False``: the 2-norm values are zeros, not computed; ``obj``: a per-joint objective
    of a program-built model evaluates only that joint's outputs, the others are 0).  Evaluated in
    chunks of :func:`_chunk_boxes` boxes (memory bounded by ``_EVAL_CELLS``; same numbers)."""
    N = lo.shape[0]
    step = _chunk_boxes(ctx, obj)
    if N <= step:
        return _eval_chunk(ctx, lo, hi, two_norm, obj)
    parts = [_eval_chunk(ctx, lo[s:s + step], hi[s:s + step], two_norm, obj) for s in range(0, N, step)]
    axes = (1, 0, 1, 0, 1, 1)   # ub_per (n, N), ub2 (N,), lb_per, lb2, score (n, N, D), mono (n, N, D)
    return tuple(np.concatenate([p[k] for p in parts], axis=ax) for k, ax in enumerate(axes))


def _eval_chunk(ctx, lo, hi, two_norm=True, obj=None):
    """:func:`_eval_batch` on one chunk of boxes."""
    mdl = ctx.mdl
    cls, be = (Ball, BALL) if ctx.arith == "ball" else (Iv, IV)
    N, D = lo.shape
    n = mdl.n
    zc = 0.5 * (lo + hi)
    rad = 0.5 * (hi - lo)
    Z = [cls(lo[:, j], hi[:, j]) for j in range(D)]
    zcl = [zc[:, j] for j in range(D)]
    dev = [cls(-rad[:, j], rad[:, j]) for j in range(D)]
    K = ctx.K
    zero_s = [np.zeros(N)] * n
    dqc = mdl.P_dq.run(FLOAT, zcl + zero_s + K)
    dqg = mdl.P_dqg.run(be, Z + zero_s + K)
    S, s_pt = [], []
    for i in range(n):
        enc = _as_iv(dqc[i], N, cls)
        for j in range(D):
            gj = dqg[i * D + j]
            if mdl.dqg_nz[i * D + j]:
                enc = enc + _as_iv(gj, N, cls) * dev[j]
        S.append(cls(np.where(enc.lo > 0, 1.0, -1.0), np.where(enc.hi < 0, -1.0, 1.0)))
        s_pt.append(np.where(np.asarray(dqc[i]) >= 0, 1.0, -1.0) * np.ones(N))
    jp = joint_programs(mdl, obj)
    grad_nz = jp.grad_nz
    V = jp.val_function(be)(*(zcl + S + K))
    G = jp.grad_function(be)(*(Z + S + K))
    enc = []
    for o in range(mdl.n_val):
        x = _as_iv(V[o], N, cls)
        for j in range(D):
            g = G[o * D + j]
            if grad_nz[o * D + j]:
                x = x + _as_iv(g, N, cls) * dev[j]
        enc.append(x)
    F, A = enc[:n], enc[n:]
    ub_per, ub2 = _objectives(ctx, F, A, lambda x: x.mag(), np.maximum, np.sqrt, two_norm)
    Vp = jp.val_function(FLOAT)(*(zcl + s_pt + K))
    Vp = [np.broadcast_to(np.asarray(v, dtype=float), (N,)) for v in Vp]
    lb_per, lb2 = _objectives(ctx, Vp[:n], Vp[n:], np.abs, np.maximum, np.sqrt, two_norm)
    if not two_norm:
        ub2 = lb2 = np.zeros(N)
    # split scores: rad_j * (|grad f_i| + sum r_k |grad a_ik|) per joint, and monotonicity of the
    # per-joint objective h_i = |f_i| + sum_k r_k |a_ik| in each dimension (only where sigma is fixed)
    score = np.zeros((n, N, D))
    mono = np.zeros((n, N, D), dtype=np.int8)
    s_fixed = np.ones(N, dtype=bool)
    for i in range(n):
        s_fixed &= S[i].lo == S[i].hi
    lipschitz = _lipschitz_faces(mdl)
    for i in range(n):
        terms = [(i, 1.0)] + [(n + o, float(ctx.r[kk])) for o, kk in ctx.a_of[i]]
        dlo = np.zeros((N, D))
        dhi = np.zeros((N, D))
        for o, w in terms:
            eo = enc[o]
            sg = np.where(eo.lo > 0, 1.0, np.where(eo.hi < 0, -1.0, np.nan))
            bad = np.isnan(sg)
            for j in range(D):
                g = G[o * D + j]
                if grad_nz[o * D + j]:
                    gi = _as_iv(g, N, cls)
                    score[i, :, j] += w * gi.mag()
                    a_, b_ = w * sg * gi.lo, w * sg * gi.hi
                    if lipschitz:   # |x| has slope in [-|x'|, |x'|] where x may vanish
                        mg = w * gi.mag()
                        a_, b_ = np.where(bad, -mg, a_), np.where(bad, mg, b_)
                    dlo[:, j] += np.fmin(a_, b_)
                    dhi[:, j] += np.fmax(a_, b_)
                    if not lipschitz:
                        dlo[bad, j] = np.nan
        ok = np.isfinite(dlo) & s_fixed[:, None] & (rad > 0)
        mono[i] = np.where(ok & (dlo > 0), 1, np.where(ok & (dhi < 0), -1, 0))
    score *= rad[None, :, :]
    return (np.array([np.broadcast_to(u, (N,)) for u in ub_per]), np.broadcast_to(ub2, (N,)),
            np.array([np.broadcast_to(u, (N,)) for u in lb_per]), np.broadcast_to(lb2, (N,)), score, mono)


# ----------------------------------------------------------------------------------------------
# Branch and bound over z (one tree per objective)
# ----------------------------------------------------------------------------------------------
# A tree is recorded as a preorder code of integers: -1 = leaf (evaluate the box); 0 <= d < D =
# bisect dimension d at the float midpoint (left subtree first); D + 2 j + side = the objective is
# monotone in dimension j on this box, replace the box by its face z_j = lo_j (side 0) or hi_j
# (side 1) — checked again in arb when the code is evaluated; if the check fails the box itself is
# evaluated instead and its subtree skipped (still a valid bound).
class _Tree:
    def __init__(self, D, cap=1024):
        self.D = D
        self.lo = np.empty((cap, D))
        self.hi = np.empty((cap, D))
        self.ub = np.empty(cap)
        self.lb = np.empty(cap)
        self.left = np.full(cap, -1, dtype=np.int64)
        self.right = np.full(cap, -1, dtype=np.int64)
        self.dim = np.full(cap, -1, dtype=np.int64)
        self.sdim = np.zeros(cap, dtype=np.int64)
        self.faces: dict = {}
        self.size = 0

    def _grow(self, k):
        cap = len(self.ub)
        if self.size + k <= cap:
            return
        new = max(2 * cap, self.size + k)
        for a in ("lo", "hi"):
            arr = getattr(self, a)
            b = np.empty((new, arr.shape[1]))
            b[:self.size] = arr[:self.size]
            setattr(self, a, b)
        for a, fill in (("ub", 0.0), ("lb", 0.0), ("left", -1), ("right", -1), ("dim", -1), ("sdim", 0)):
            arr = getattr(self, a)
            b = np.full(new, fill, dtype=arr.dtype)
            b[:self.size] = arr[:self.size]
            setattr(self, a, b)

    def add(self, lo, hi, ub, lb, sdim):
        k = len(ub)
        self._grow(k)
        sl = slice(self.size, self.size + k)
        self.lo[sl], self.hi[sl], self.ub[sl], self.lb[sl], self.sdim[sl] = lo, hi, ub, lb, sdim
        self.size += k
        return np.arange(sl.start, sl.stop)


def _objective_values(out, obj, n):
    ub_per, ub2, lb_per, lb2, score, mono = out
    if obj < n:
        return ub_per[obj], lb_per[obj], score[obj], mono[obj]
    return ub2, lb2, score.sum(axis=0), np.zeros_like(mono[0])


def _obj_name(ctx, obj):
    return f"joint{obj + 1}" if obj < ctx.mdl.n else "two_norm"


def _clean(ub, lb, sc):
    """Float search values: a NaN upper bound is +inf (the box stays open, arb decides), a
    non-finite lower bound is ignored (-inf), NaN scores are 0 (the witnesses are re-evaluated
    and checked for finiteness later)."""
    ub = np.where(np.isnan(ub), np.inf, ub)
    lb = np.where(np.isfinite(lb), lb, -np.inf)
    sc = np.where(np.isfinite(sc), sc, 0.0)
    return ub, lb, sc


def _evaluate_with_faces(ctx, obj, lo, hi, used=None):
    """Evaluate boxes; where the objective is monotone in some dimensions replace the box by the
    corresponding face and evaluate that.  Returns lo, hi (possibly collapsed), ub, lb, split dims,
    list of faces per box.  ``used[0]`` is incremented by the number of box evaluations."""
    n = ctx.mdl.n
    with np.errstate(all="ignore"):   # overflow / 0*inf in float search enclosures: handled below
        ub, lb, sc, mono = _objective_values(_eval_batch(ctx, lo, hi, obj >= n, obj), obj, n)
        ub, lb, sc = _clean(ub, lb, sc)
    if used is not None:
        used[0] += len(ub)
    faces = [None] * len(ub)
    rows = np.nonzero(np.any(mono != 0, axis=1))[0]
    if len(rows):
        lo, hi = lo.copy(), hi.copy()
        m = mono[rows]
        flo, fhi = lo[rows], hi[rows]
        flo = np.where(m > 0, fhi, flo)
        fhi = np.where(m < 0, flo, fhi)
        lo[rows], hi[rows] = flo, fhi
        with np.errstate(all="ignore"):
            ub2, lb2, sc2, _ = _objective_values(_eval_batch(ctx, flo, fhi, obj >= n, obj), obj, n)
            ub2, lb2, sc2 = _clean(ub2, lb2, sc2)
        if used is not None:
            used[0] += len(rows)
        ub, lb, sc = ub.copy(), lb.copy(), sc.copy()
        ub[rows], lb[rows], sc[rows] = ub2, lb2, sc2
        for r_, mm in zip(rows, m, strict=True):
            faces[r_] = [(int(j), 1 if mm[j] > 0 else 0) for j in np.nonzero(mm)[0]]
    return lo, hi, ub, lb, np.argmax(sc, axis=1), faces


def _search(ctx, obj, max_boxes, rel_gap, max_batch=8192, abort=_NO_ABORT):
    """Branch and bound for objective ``obj`` (joint index, or ``n`` for the 2-norm).

    Deterministic: stops when converged (no open leaf above ``best*(1 + rel_gap/2)``) or when the
    number of float box evaluations (faces included) would exceed ``max_boxes`` (at least the
    root is evaluated).  Returns (tree, best lower bound, converged, iterations, boxes evaluated).
    """
    D = ctx.mdl.D
    tree = _Tree(D)
    used = [0]
    lo, hi, ub, lb, sd, faces = _evaluate_with_faces(ctx, obj, ctx.lo0[None, :], ctx.hi0[None, :], used)
    tree.add(lo, hi, ub, lb, sd)
    if faces[0]:
        tree.faces[0] = faces[0]
    best = float(lb.max())
    if not math.isfinite(best):
        best = 0.0
    gap_eff = 0.5 * rel_gap
    converged = False
    iters = 0
    eff = tree.ub.copy()  # bound used for selection: min over the ancestors
    while True:
        iters += 1
        m = tree.size
        leaf = tree.left[:m] < 0
        target = best * (1 + gap_eff)
        open_ = np.nonzero(leaf & (eff[:m] > target))[0]
        if len(open_) == 0:
            converged = True
            break
        abort.check(f"the branch and bound of {_obj_name(ctx, obj)}")
        _search_progress(ctx, obj, used[0], max_boxes, best, eff[open_])
        # each split costs 2 evaluations, and up to 2 more where faces are taken
        room = (max_boxes - used[0]) // 4
        if room <= 0:
            break
        cap = min(max_batch, room)
        if len(open_) > cap:
            open_ = open_[np.argsort(-eff[open_], kind="stable")[:cap]]
        k = len(open_)
        ar = np.arange(k)
        dims = tree.sdim[open_]
        plo, phi = tree.lo[open_], tree.hi[open_]
        mid = 0.5 * (plo[ar, dims] + phi[ar, dims])
        llo, lhi = plo.copy(), phi.copy()
        rlo, rhi = plo.copy(), phi.copy()
        lhi[ar, dims] = mid
        rlo[ar, dims] = mid
        clo, chi, ub, lb, sd, faces = _evaluate_with_faces(
            ctx, obj, np.concatenate([llo, rlo]), np.concatenate([lhi, rhi]), used)
        idx = tree.add(clo, chi, ub, lb, sd)
        for r_, fc in enumerate(faces):
            if fc:
                tree.faces[int(idx[r_])] = fc
        if len(eff) < len(tree.ub):
            eff = np.concatenate([eff, np.empty(len(tree.ub) - len(eff))])
        pe = np.concatenate([eff[open_], eff[open_]])
        eff[idx] = np.minimum(ub, pe)
        tree.left[open_] = idx[:k]
        tree.right[open_] = idx[k:]
        tree.dim[open_] = dims
        best = max(best, float(lb.max()))
    return tree, best, converged, iters, used[0]


def _search_progress(ctx, obj, used: int, max_boxes: int, best: float, eff_open) -> None:
    """Display only (:mod:`rctc.progress`): boxes evaluated and the current gap of the search."""
    rep = _progress.current()
    if rep.active:
        ub = float(np.max(eff_open))
        gap = f"gap {100 * (ub - best) / best:.3g} %" if best > 0 and math.isfinite(ub) else "gap undefined"
        rep.update(f"bound {_obj_name(ctx, obj)}: boxes", used, max_boxes, gap)


def _cover(tree):
    """Minimax cover of the tree: ``best[v] = min(ub[v], max(best[children]))``; accept a node when
    its own bound is <= best[root].  Returns (accepted nodes, preorder code, search bound)."""
    m = tree.size
    best = tree.ub[:m].copy()
    for v in range(m - 1, -1, -1):  # children have larger indices than parents
        lft = tree.left[v]
        if lft >= 0:
            best[v] = min(tree.ub[v], max(best[lft], best[tree.right[v]]))
    u_star = float(best[0])
    D = tree.D
    accepted, code = [], []
    stack = [0]
    while stack:
        v = stack.pop()
        for j, side in tree.faces.get(v, ()):
            code.append(D + 2 * j + side)
        if tree.left[v] < 0 or tree.ub[v] <= u_star:
            accepted.append(v)
            code.append(-1)
        else:
            code.append(int(tree.dim[v]))
            stack.append(int(tree.right[v]))
            stack.append(int(tree.left[v]))
    return accepted, code, u_star


# ----------------------------------------------------------------------------------------------
# Rigorous (arb) evaluation of a partition code
# ----------------------------------------------------------------------------------------------
class _ArbEval:
    """arb enclosures of the objectives on boxes (outward rounded)."""

    def __init__(self, ctx, obj=None):
        self.arb = arb
        mdl = ctx.mdl
        self.ctx, self.mdl = ctx, mdl
        jp = joint_programs(mdl, obj)   # joint obj's outputs only (program-built models)
        self.fval, self.fgrad = jp.val_function(ARB), jp.grad_function(ARB)
        self.grad_nz = jp.grad_nz
        self.fdq, self.fdqg = mdl.P_dq.function(ARB), mdl.P_dqg.function(ARB)
        self.K = [arb(k) for k in ctx.K]
        self.r = [max((arb(h) - arb(c)).upper(), (arb(c) - arb(lo)).upper())
                  for lo, h, c in zip(ctx.lo_lin, ctx.hi_lin, ctx.c, strict=True)]
        self.d = [arb(x) for x in ctx.d]
        self.n_boxes = 0

    def enclose(self, lo, hi):
        arb = self.arb
        mdl = self.mdl
        n, D = mdl.n, mdl.D
        self.n_boxes += 1
        zc = np.minimum(np.maximum(0.5 * (lo + hi), lo), hi)
        Z = [arb_interval(float(a), float(b)) for a, b in zip(lo, hi, strict=True)]
        zca = [arb(float(x)) for x in zc]
        dev = [Z[j] - zca[j] for j in range(D)]
        zeros = [arb(0)] * n
        dqc = self.fdq(*(zca + zeros + self.K))
        dqg = self.fdqg(*(Z + zeros + self.K))
        S = []
        fixed = True
        for i in range(n):
            x = arb(dqc[i])
            for j in range(D):
                g = dqg[i * D + j]
                if mdl.dqg_nz[i * D + j]:
                    x = x + g * dev[j]
            if x > 0:
                S.append(arb(1))
            elif x < 0:
                S.append(arb(-1))
            else:
                S.append(arb(0, 1))
                fixed = False
        V = self.fval(*(zca + S + self.K))
        G = self.fgrad(*(Z + S + self.K))
        enc = []
        for o in range(mdl.n_val):
            x = arb(V[o])
            for j in range(D):
                g = G[o * D + j]
                if self.grad_nz[o * D + j]:
                    x = x + g * dev[j]
            enc.append(x)
        return enc, G, fixed

    def bound(self, lo, hi, obj):
        return self.bound_and_scores(lo, hi, obj)[0]

    def bound_and_scores(self, lo, hi, obj):
        enc, G, _ = self.enclose(lo, hi)
        n = self.mdl.n
        per, two = _objectives_arb(self.ctx, enc[:n], enc[n:], self.r, self.d, two_norm=obj >= n)
        return (per[obj] if obj < n else two), enc, G

    def scores(self, enc, G, rad, obj):
        """Split scores rad_j * sum_terms w |grad_j| (floats; only used to choose a direction)."""
        n, D = self.mdl.n, self.mdl.D
        joints = [obj] if obj < n else range(n)
        sc = np.zeros(D)
        for i in joints:
            terms = [(i, 1.0)] + [(n + o, float(self.ctx.r[kk])) for o, kk in self.ctx.a_of[i]]
            for o, w in terms:
                for j in range(D):
                    g = G[o * D + j]
                    if self.grad_nz[o * D + j]:
                        sc[j] += w * _arb_mag_float(g)
        return sc * rad

    def monotone_all(self, lo, hi, obj, faces) -> bool:
        """True iff h_obj is proven increasing (side 1) / decreasing (side 0) in every z_j of
        ``faces`` on the whole box (then its supremum is attained on the common face)."""
        arb = self.arb
        n, D = self.mdl.n, self.mdl.D
        if obj >= n or any(not (0 <= j < D) for j, _ in faces) or len({j for j, _ in faces}) != len(faces):
            return False
        enc, G, fixed = self.enclose(lo, hi)
        if not fixed:
            return False
        terms = [(obj, arb(1))] + [(n + o, self.r[kk]) for o, kk in self.ctx.a_of[obj]]
        lipschitz = _lipschitz_faces(self.mdl)
        for j, side in faces:
            dh = arb(0)
            for o, w in terms:
                g = G[o * D + j]
                if not self.grad_nz[o * D + j]:
                    continue
                e = enc[o]
                if e > 0:
                    dh = dh + w * g
                elif e < 0:
                    dh = dh - w * g
                elif lipschitz:   # |x| may vanish on the box: slope in [-|x'|, |x'|]
                    dh = dh + arb(0, (w * g).abs_upper())
                else:
                    return False
            if not (dh > 0 if side == 1 else dh < 0):
                return False
        return True


def _arb_code(ctx, code, lo0, hi0, obj, *, target=None, max_boxes=None, max_extra_depth=14,
              abort=_NO_ABORT):
    """Rigorous (arb) bound of objective ``obj`` over the domain ``[lo0, hi0]`` from a partition code.

    Verification mode (``target=None``): evaluate the code as it is.  Refinement mode: a leaf whose
    arb bound exceeds ``target`` is bisected further (ball arithmetic is wider than the float
    intervals of the search on large boxes) while fewer than ``max_boxes`` arb box evaluations
    have been made (a count, so the result does not depend on the machine; the code itself is
    always evaluated completely).  Returns (bound as arb, the code actually evaluated, number of
    arb box evaluations).
    """
    if _batch_supported(ctx, obj):
        return _batch_arb_code(ctx, code, lo0, hi0, obj, target, max_boxes, max_extra_depth, abort)
    walker = _CodeWalker(ctx, code, obj, target, max_boxes, max_extra_depth, abort)
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 20000))
    try:
        v, new_code = walker.node(np.array(lo0, dtype=float), np.array(hi0, dtype=float), 0)
    finally:
        sys.setrecursionlimit(old)
    if walker.pos != walker.n_tok:
        raise InputError("partition.code", "a complete preorder code", "trailing tokens")
    return v, new_code, walker.ev.n_boxes


#: program-built models (URDF arms) re-evaluate partition codes with the batched outward-rounded
#: NumPy intervals (:mod:`rctc.bound.batch_code`), arb only where that bound is not finite
_RIGOROUS_BATCH = True


def _batch_supported(ctx, obj) -> bool:
    """The batched rigorous pass applies: a program-built model whose programs use no ``exp`` (the
    SymPy-built planar models keep the arb walker, so their certificates keep their bytes)."""
    mdl = ctx.mdl
    if not (_RIGOROUS_BATCH and _lipschitz_faces(mdl)):
        return False
    jp = joint_programs(mdl, obj)
    return all("EXP(" not in P.source for P in (jp.P_val, jp.P_grad, mdl.P_dq, mdl.P_dqg))


def _batch_arb_code(ctx, code, lo0, hi0, obj, target, max_boxes, max_extra_depth, abort):
    """:func:`_arb_code` with :func:`rctc.bound.batch_code.batch_code` (same grammar, same
    return types: the bound as an exact arb of the rigorous float bound)."""
    fallback = []

    def arb_bound(lo, hi):
        if not fallback:
            fallback.append(_ArbEval(ctx, obj))
        return _up(fallback[0].bound(np.asarray(lo, float), np.asarray(hi, float), obj))

    ev = BatchEval(ctx, joint_programs(ctx.mdl, obj), obj, _chunk_boxes(ctx, obj), arb_bound)
    where = f"the rigorous evaluation of {_obj_name(ctx, obj)}"
    v, new_code, n_boxes = batch_code(ev, code, lo0, hi0, target=target, max_boxes=max_boxes,
                                      max_extra_depth=max_extra_depth,
                                      abort_check=lambda: abort.check(where))
    return arb(v), new_code, n_boxes


def _split_box(lo, hi, d):
    """The two halves of the box ``[lo, hi]`` bisected in dimension ``d``."""
    mid = 0.5 * (lo[d] + hi[d])
    llo, lhi, rlo, rhi = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    lhi[d] = mid
    rlo[d] = mid
    return (llo, lhi), (rlo, rhi)


class _CodeWalker:
    """Evaluates a preorder partition code in arb (see :func:`_arb_code`): token ``-1`` a leaf,
    ``0 <= d < D`` a bisection in dimension ``d``, ``D <= tok < 3 D`` a face reduction (dimension
    ``(tok - D) // 2`` at its lower / upper end), proved again before it is applied."""

    def __init__(self, ctx, code, obj, target, max_boxes, max_extra_depth, abort):
        self.ev = _ArbEval(ctx, obj)
        self.where = f"the arb evaluation of {_obj_name(ctx, obj)}"
        self.D = ctx.mdl.D
        self.code = list(code)
        self.pos = 0
        self.n_tok = len(self.code)
        self.obj, self.target, self.max_boxes = obj, target, max_boxes
        self.max_extra_depth, self.abort = max_extra_depth, abort

    def _bad_token(self, tok):
        return InputError("partition.code", f"tokens in -1..{3 * self.D - 1}", tok)

    def skip(self) -> None:
        """Move past one complete subtree of the code."""
        need = 1
        while need:
            if self.pos >= self.n_tok:
                raise InputError("partition.code", "a complete preorder code", "truncated code")
            tok = self.code[self.pos]
            self.pos += 1
            if tok == -1:
                need -= 1
            elif 0 <= tok < self.D:
                need += 1
            elif not (self.D <= tok < 3 * self.D):
                raise self._bad_token(tok)

    def leaf(self, lo, hi, extra):
        """Bound of a leaf, refined (up to ``max_extra_depth`` more levels) while above ``target``."""
        self.abort.check(self.where)
        ev, obj = self.ev, self.obj
        v, enc, G = ev.bound_and_scores(lo, hi, obj)
        if (self.target is None or v <= self.target or extra >= self.max_extra_depth
                or (self.max_boxes is not None and ev.n_boxes + 2 > self.max_boxes)):
            return v, [-1]
        rad = 0.5 * (hi - lo)
        sc = ev.scores(enc, G, rad, obj)
        d = int(np.argmax(sc))
        if not rad[d] > 0:
            return v, [-1]
        (a_lo, a_hi), (b_lo, b_hi) = _split_box(lo, hi, d)
        va, ca = self.leaf(a_lo, a_hi, extra + 1)
        vb, cb = self.leaf(b_lo, b_hi, extra + 1)
        w = va.max(vb)  # arb max: an upper bound of both
        if not w < v:   # refinement did not help: keep the coarser box
            return v, [-1]
        return w, [d] + ca + cb

    def node(self, lo, hi, depth):
        """Bound over the subtree of the code that starts at ``self.pos`` (box ``[lo, hi]``)."""
        tok = next_token(self, depth)
        if tok == -1:
            return self.leaf(lo, hi, 0)
        if 0 <= tok < self.D:
            (a_lo, a_hi), (b_lo, b_hi) = _split_box(lo, hi, tok)
            va, ca = self.node(a_lo, a_hi, depth + 1)
            vb, cb = self.node(b_lo, b_hi, depth + 1)
            return va.max(vb), [tok] + ca + cb
        if self.D <= tok < 3 * self.D:
            return self._faces(tok, lo, hi, depth)
        raise self._bad_token(tok)

    def _faces(self, tok, lo, hi, depth):
        """A run of face tokens: every one is proved on the current box, then all are applied; if
        the proof fails, the subtree after the run is skipped and the whole box is bounded."""
        D = self.D
        toks = [tok]
        while self.pos < self.n_tok and D <= self.code[self.pos] < 3 * D:
            toks.append(self.code[self.pos])
            self.pos += 1
        faces = [divmod(tk - D, 2) for tk in toks]
        self.abort.check(self.where)
        if self.ev.monotone_all(lo, hi, self.obj, faces):
            flo, fhi = lo.copy(), hi.copy()
            for j, side in faces:
                if side:
                    flo[j] = hi[j]
                else:
                    fhi[j] = lo[j]
            v, c = self.node(flo, fhi, depth + 1)
            return v, toks + c
        self.skip()     # the subtree after the run of faces
        return self.leaf(lo, hi, 0)


def _objectives_arb(ctx, F, A, r_arb, d_arb, two_norm=True):
    n = ctx.mdl.n
    mag = lambda x: x.abs_upper()  # noqa: E731
    per = []
    for i in range(n):
        u = mag(F[i])
        for o, kk in ctx.a_of[i]:
            u = u + mag(A[o]) * r_arb[kk]
        per.append((u + d_arb[i]).upper())
    best2 = None
    for pat in (ctx.patterns if two_norm else ()):   # a per-joint objective skips the 2-norm
        tot = arb(0)
        sh = dict(zip(ctx.shared, pat, strict=True))
        for i in range(n):
            x = F[i]
            priv = arb(0)
            for o, kk in ctx.a_of[i]:
                if kk in sh:
                    x = x + A[o] * (r_arb[kk] if sh[kk] > 0 else -r_arb[kk])
                else:
                    priv = priv + mag(A[o]) * r_arb[kk]
            u = (mag(x) + priv + d_arb[i]).upper()
            tot = tot + u * u
        v = tot.sqrt().upper()
        best2 = v if best2 is None else best2.max(v)
    return per, best2


def _arb_mag_float(g) -> float:
    """``|g|`` (upper end) as a float for an arb ball or a Python/NumPy number."""
    if hasattr(g, "abs_upper"):
        return float(g.abs_upper())
    return abs(float(g))


def _up(x) -> float:
    """A float >= the arb number ``x`` (one ulp above its upper end point)."""
    return float(np.nextafter(float(x.upper()), np.inf))


# ----------------------------------------------------------------------------------------------
# Witnesses and the local (IPOPT) lower bound
# ----------------------------------------------------------------------------------------------
def _witness_point(ctx, z, obj):
    """Maximising choice of the linear parameters, sigma and tau_d at ``z``; returns dict."""
    mdl = ctx.mdl
    n = mdl.n
    K = ctx.K
    zl = [np.array([v]) for v in z]
    dq = [float(np.asarray(x, dtype=float).ravel()[0])
          for x in mdl.P_dq.run(FLOAT, zl + [np.zeros(1)] * n + K)]
    s = [1.0 if v >= 0 else -1.0 for v in dq]
    V = [float(np.asarray(v).ravel()[0]) for v in mdl.P_val.run(FLOAT, zl + [np.array([x]) for x in s] + K)]
    Fv, Av = V[:n], V[n:]
    xlin = ctx.c.copy()
    sgn = lambda v: 1.0 if v >= 0 else -1.0  # noqa: E731
    if obj < n and getattr(mdl, "relaxed", None):
        xlin = _relaxed_witness_choice(ctx, Fv, Av, obj)
    elif obj < n:
        for o, kk in ctx.a_of[obj]:
            xlin[kk] = ctx.hi_lin[kk] if sgn(Fv[obj]) * sgn(Av[o]) > 0 else ctx.lo_lin[kk]
    else:
        best, bx = -1.0, None
        for pat in ctx.patterns:
            sh = dict(zip(ctx.shared, pat, strict=True))
            x = ctx.c.copy()
            for kk, sg in sh.items():
                x[kk] = ctx.hi_lin[kk] if sg > 0 else ctx.lo_lin[kk]
            tot = 0.0
            for i in range(n):
                val = Fv[i] + sum(Av[o] * (x[kk] - ctx.c[kk]) for o, kk in ctx.a_of[i] if kk in sh)
                for o, kk in ctx.a_of[i]:
                    if kk not in sh:
                        x[kk] = ctx.hi_lin[kk] if sgn(val) * sgn(Av[o]) > 0 else ctx.lo_lin[kk]
                val = Fv[i] + sum(Av[o] * (x[kk] - ctx.c[kk]) for o, kk in ctx.a_of[i])
                tot += (abs(val) + ctx.d[i]) ** 2
            if tot > best:
                best, bx = tot, x
        xlin = bx
    return _make_witness(ctx, z, xlin, s, obj)


def _relaxed_witness_choice(ctx, Fv, Av, obj):
    """Linear variables of a witness for joint ``obj`` of a model with relaxed COMs
    (:class:`~rctc.bound.program_build.RelaxedBody`): for each sign ``s`` of ``rho_obj``, every
    linear parameter at the end that increases ``s rho``, and per relaxed body the best *true* COM
    among the vertices of its box (``u = c - c0``, ``p = P(u)``: realizable values, so the witness
    maps back to exactly this point); the better sign wins.  A lower bound only."""
    mdl = ctx.mdl
    box = ctx.problem.box
    coef = {kk: Av[o] for o, kk in ctx.a_of[obj]}
    bodies, owned, off = [], set(), len(mdl.lin)
    for b in mdl.relaxed:
        kv = list(range(off, off + len(b.var_names)))
        off += len(b.var_names)
        ends = [(float(box.lo[j]), float(box.hi[j])) for j in b.c_idx]
        cands = [b.values_at(box, {f"c{b.i}{a}": ends[q][pick[q]] for q, a in enumerate(b.axes)})
                 for pick in itertools.product((0, 1), repeat=len(ends))]
        bodies.append((kv, cands))
        owned.update(kv)
    best_val, best_x = None, None
    for s in (1.0, -1.0):
        x = ctx.c.copy()
        val = s * Fv[obj]
        for kk, a in coef.items():
            if kk not in owned:
                x[kk] = ctx.hi_lin[kk] if s * a > 0 else ctx.lo_lin[kk]
                val += s * a * (x[kk] - ctx.c[kk])
        for kv, cands in bodies:
            if not any(kk in coef for kk in kv):
                continue     # the body's COM does not enter rho_obj: keep the nominal COM
            scores = [sum(s * coef.get(kk, 0.0) * (xv - ctx.c[kk]) for kk, xv in zip(kv, wq, strict=True))
                      for wq in cands]
            q = int(np.argmax(scores))
            for kk, xv in zip(kv, cands[q], strict=True):
                x[kk] = xv
            val += scores[q]
        if best_val is None or val > best_val:
            best_val, best_x = val, x
    return best_x


def _make_witness(ctx, z, xlin, s, obj):
    """Assemble a witness and its value re-evaluated with :func:`rho_numeric`."""
    mdl, problem = ctx.mdl, ctx.problem
    n = mdl.n
    box = problem.box
    z = np.minimum(np.maximum(np.asarray(z, dtype=float), ctx.lo0), ctx.hi0)
    xlin = np.minimum(np.maximum(np.asarray(xlin, dtype=float), ctx.lo_lin), ctx.hi_lin)
    x = np.array(box.center, dtype=float)
    for kk, j in enumerate(mdl.lin):
        x[j] = xlin[kk]
    for m_, j in enumerate(mdl.nl):
        x[j] = z[1 + m_]
    off = len(mdl.lin)
    for b in getattr(mdl, "relaxed", ()):
        # relaxed first moments -> a true COM in the box (so the witness is an attained value)
        var = dict(zip(b.var_names, xlin[off:off + len(b.var_names)], strict=True))
        off += len(b.var_names)
        unc = list(box.uncertain_names)
        for nm, v in b.true_coms(box, var).items():
            x[unc.index(nm)] = v
    theta = box.full(x)
    t = float(z[0])
    nn = len(mdl.nl)
    e = z[1 + nn:1 + nn + n]
    de = z[1 + nn + n:1 + nn + 2 * n]
    dq = problem.trajectory.dq_d(np.array(t)) + de
    sig = np.array([s[i] if dq[i] == 0 or np.sign(dq[i]) == s[i] else np.sign(dq[i]) for i in range(n)])
    r0 = rho_numeric(problem, theta, t, e, de, sigma=sig)
    tau = np.where(r0 >= 0, 1.0, -1.0) * ctx.d
    if obj < n:
        tau = np.where(np.arange(n) == obj, tau, 0.0)
    rho = r0 + tau
    value = float(abs(rho[obj])) if obj < n else float(np.linalg.norm(rho))
    w = {"theta": {nm: float(v) for nm, v in zip(box.names, theta, strict=True)}, "t": t, "e": e.tolist(),
         "de": de.tolist(), "sigma": sig.tolist(), "tau_d": tau.tolist(), "rho": rho.tolist()}
    return value, w


@functools.lru_cache(maxsize=32)
def _nlp(key, obj):
    """CasADi/IPOPT problem maximising objective ``obj`` (cached per structure)."""
    import casadi as ca  # local: `rctc --help` imports this module; casadi costs ~0.3 s to import
    mdl = _build(key)
    n, D = mdl.n, mdl.D
    nlin = getattr(mdl, "n_lin", len(mdl.lin))
    w = ca.SX.sym("w", D + nlin)
    nK = mdl.nK
    par = ca.SX.sym("p", n + n + n + nK)   # sigma, rho signs, d, constants
    sig = [par[i] for i in range(n)]
    rs = [par[n + i] for i in range(n)]
    dd = [par[2 * n + i] for i in range(n)]
    K = [par[3 * n + i] for i in range(nK)]
    z = [w[j] for j in range(D)]
    cb = casadi_backend()
    if getattr(mdl, "source", None) == "program":   # joint obj's own lines only (fewer SX nodes)
        V = joint_programs(mdl, obj).val_function(cb)(*(z + sig + K))
    else:
        V = mdl.P_val.run(cb, z + sig + K)
    dq = mdl.P_dq.run(cb, z + sig + K)
    c = K[nK - nlin:] if nlin else []
    rho = []
    for i in range(n):
        x = V[i]
        for o, (ii, kk) in enumerate(mdl.a_pairs):
            if ii == i:
                x = x + V[n + o] * (w[D + kk] - c[kk])
        rho.append(x)
    if obj < n:
        f = -(rho[obj] * rho[obj])
        g = [sig[i] * dq[i] for i in range(n)]
    else:
        f = -sum((rs[i] * rho[i] + dd[i]) ** 2 for i in range(n))
        g = [sig[i] * dq[i] for i in range(n)] + [rs[i] * rho[i] for i in range(n)]
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": 100, "ipopt.tol": 1e-12, "ipopt.bound_relax_factor": 0.0}
    if getattr(mdl, "source", None) == "program":
        # a URDF arm's graph has ~1e5 nodes: building the exact Hessian of the Lagrangian cost
        # 4.4 s (Panda joint 1) and each polish 0.6 s, L-BFGS 0.9 s and 0.15 s, for witness values
        # within 1e-4 relative of the exact-Hessian ones (analysis/bench_bound_program.py)
        opts["ipopt.hessian_approximation"] = "limited-memory"
    return ca.nlpsol(f"rho_max_{obj}", "ipopt", {"x": w, "p": par, "f": f, "g": ca.vertcat(*g)}, opts)


def _polish(ctx, key, obj, start_w, abort=_NO_ABORT):
    """IPOPT from a witness (a fixed iteration count, ``ipopt.max_iter``, no wall-clock option);
    returns (value, witness) re-evaluated with rho_numeric (or None)."""
    abort.check(f"the IPOPT polish of {_obj_name(ctx, obj)}")
    with np.errstate(all="ignore"):
        start = np.concatenate([np.ravel(start_w[k_]) for k_ in ("t", "e", "de", "rho")]
                               + [np.array(list(start_w["theta"].values()), dtype=float)])
    if not (np.all(np.isfinite(start)) and np.abs(start_w["rho"]).max() < _POLISH_MAX):
        # IPOPT squares rho: beyond ~1e100 its gradients overflow (and CasADi floods stderr);
        # the branch-and-bound witness stands, and a non-finite one is reported later
        return None
    mdl = ctx.mdl
    n, D = mdl.n, mdl.D
    try:
        solver = _nlp(key, obj)
    except Exception:  # CasADi cannot build this NLP: the B&B witness stands (L is a lower bound only)
        return None
    box = ctx.problem.box
    th = start_w["theta"]
    xfull = np.array([th[u] for u in box.uncertain_names])
    z0 = np.concatenate([[start_w["t"]], [xfull[j] for j in mdl.nl], start_w["e"], start_w["de"]])
    x0 = np.concatenate([z0, [xfull[j] for j in mdl.lin]]
                        + [b.values_at(box, th) for b in getattr(mdl, "relaxed", ())])
    sig = np.array(start_w["sigma"])
    sig = np.where(sig == 0, 1.0, sig)
    rho0 = np.array(start_w["rho"]) - np.array(start_w["tau_d"])
    rs = np.where(rho0 >= 0, 1.0, -1.0)
    p = np.concatenate([sig, rs, ctx.d, ctx.K])
    lbx = np.concatenate([ctx.lo0, ctx.lo_lin])
    ubx = np.concatenate([ctx.hi0, ctx.hi_lin])
    ng = n if obj < n else 2 * n
    try:
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=np.zeros(ng), ubg=np.full(ng, np.inf))
    except Exception:  # IPOPT failed from this start: the B&B witness stands (L is a lower bound only)
        return None
    x = np.array(sol["x"]).ravel()
    if not np.all(np.isfinite(x)):
        return None
    return _make_witness(ctx, x[:D], x[D:], list(sig), obj)


# ----------------------------------------------------------------------------------------------
# Tube
# ----------------------------------------------------------------------------------------------
def compute_tube(problem: Problem, inertia=None, *, inflation: float = TUBE_INFLATION,
                 floor: float = TUBE_FLOOR) -> TubeResult:
    """Error tube of the invariance closure (see the module docstring); ``invariant`` is filled in
    by :func:`bound_mismatch` once ``U`` is known (here: False, reason "not yet checked").

    Parameters
    ----------
    inertia : (mu_min, mu_max), optional
        Certified bounds on the eigenvalues of the true ``M(q, theta)`` over the box; obtained from
        :func:`rctc.bound.inertia.inertia_bounds` when omitted and needed (``S0 > 0``).
    """
    gam = problem.gains.gamma
    e0 = np.asarray(problem.e0, dtype=float)
    de0 = np.asarray(problem.de0, dtype=float)
    S0 = float(np.linalg.norm(gam * e0 + de0))
    mu = (None, None)
    reason = "not yet checked"
    ratio = 1.0
    if S0 > 0:
        if inertia is None:
            res = inertia_bounds(problem.manipulator, problem.box)
            if res.status == "certified":
                inertia = (float(res.mu_min), float(res.mu_max))
            else:
                reason = f"inertia bounds not certified ({res.status}): {res.message}"
        if inertia is not None:
            mu = (float(inertia[0]), float(inertia[1]))
            ratio = math.sqrt(mu[1] / mu[0])
    s = ratio * S0
    sp_ = max((1 + inflation) * s, floor)
    E = (1 + inflation) * np.maximum(e0, sp_ / gam)
    dE = sp_ + gam * E
    ok = S0 == 0 or mu[0] is not None
    return TubeResult(E, dE, float(sp_), e0, de0, S0, mu[0], mu[1], False,
                      reason if not ok else "not yet checked", inflation, floor)


# ----------------------------------------------------------------------------------------------
# Main entry point
# ----------------------------------------------------------------------------------------------
def bound_mismatch(problem: Problem, *, rel_gap: float = 0.01, work_budget: int = DEFAULT_WORK_BUDGET,
                   time_limit: float = DEFAULT_TIME_LIMIT, inertia=None, rng=None,
                   n_starts: int = 4, workers: int = 1) -> BoundResult:
    """Certified bound on ``sup |rho_i|`` (per joint), ``sup ||rho||_inf`` and ``sup ||rho||_2``.

    Parameters
    ----------
    problem : Problem
    rel_gap : float
        Target relative gap ``(U - L)/L`` per objective.
    work_budget : int
        Box evaluations per objective (a count, so that the same input gives the same partition,
        bounds and verdict on any machine).  The float search may use half of it (it stops earlier
        when the gap is reached); the arb re-evaluation always evaluates the whole partition and
        refines its leaves while the total count of box evaluations of the objective is below
        ``work_budget``.  The result is rigorous whatever the budget; a small budget only widens
        ``U`` (and may make the verdict ``inconclusive``).
    time_limit : float
        Outer wall-time abort [s]: when exceeded anywhere, :class:`NumericalError` ("numerical
        failure: time limit ...", CLI exit 3) is raised.  It never changes a result.
    inertia : (mu_min, mu_max), optional
        Bounds on the eigenvalues of the true inertia matrix over the box (for the tube when the
        initial error set is not zero); default from :func:`rctc.lmi.inertia_bounds`.
    rng : numpy.random.Generator, optional
        Two extra IPOPT starts per objective at random points of the domain (the search itself
        is deterministic).
    n_starts : int
        IPOPT starts per objective (from the best boxes of the branch and bound).
    workers : int
        Worker processes for the independent objectives (joints, 2-norm; :mod:`rctc.bound.parallel`).
        The result (bounds, witnesses, partition, verdict) is identical for every value.

    Returns
    -------
    BoundResult
        ``status`` is ``"certified"`` (tube invariant and ``k_i >= U_i`` for every joint),
        ``"not_certified"`` (some ``k_i < L_i``, i.e. a witness proves the condition fails) or
        ``"inconclusive"`` (none fails, but ``L_i <= k_i < U_i`` for some joint — the budget or the
        target gap stopped first — or the tube closure is unproved because the inertia bounds are
        not certified).

    Raises
    ------
    InputError
        Bad arguments.
    NumericalError
        A bound, an enclosure or a witness is NaN/inf, the witness exceeds the rigorous bound, or
        the time limit was exceeded.

    References
    ----------
    Paper eqs. (26), (31)–(35); module docstring for the invariance argument.
    """
    work_budget = _validate(problem, rel_gap, work_budget, time_limit, inertia)
    workers = check_workers(workers)
    abort = _Abort(time_limit)
    t_start = time.perf_counter()
    key = _structure_key(problem)
    mdl = _build(key)
    t_build = time.perf_counter() - t_start
    abort.check("the symbolic generation of the bound programs")
    n = mdl.n
    tube = compute_tube(problem, inertia)
    abort.check("the inertia bounds of the tube")
    ctx = _Ctx(problem, mdl, tube)
    _finite_or_fail("the search domain (box x time x tube)", np.concatenate([ctx.lo0, ctx.hi0]))
    # the 2-norm (not needed by the sign law, and ~3x dearer per box) gets half the budget
    budgets = [work_budget] * n + [max(1, work_budget // 2)]
    stats = {"build_seconds": round(t_build, 3), "n_dims_split": mdl.D, "dims": mdl.z_names,
             "linear_parameters": list(getattr(mdl, "lin_names", [mdl.unc[j] for j in mdl.lin])),
             "work_budget": work_budget,
             "objectives": {}}
    results = []
    partition = {"version": 1, "dims": mdl.z_names, "domain_lo": ctx.lo0.tolist(),
                 "domain_hi": ctx.hi0.tolist(), "tube": tube.to_dict(), "trees": {}}
    exhausted = {}
    # the random IPOPT starts are drawn here, in the serial order, so workers change nothing
    starts = ReplayStarts.draw(rng, ctx.lo0, ctx.hi0, n + 1, _RANDOM_STARTS)
    for obj, (jb, code, exh, st) in enumerate(_run_objectives(
            ctx, key, problem, tube, budgets, rel_gap, n_starts, starts, abort, workers)):
        name = _obj_name(ctx, obj)
        exhausted[name], stats["objectives"][name] = exh, st
        results.append(jb)
        partition["trees"][name] = code
    per_joint = results[:n]
    two = results[n]
    ups = np.array([j.upper for j in per_joint])
    lows = np.array([j.lower for j in per_joint])
    i_inf = int(np.argmax(lows))
    inf_u = float(ups.max())
    inf_l = per_joint[i_inf].lower
    inf = JointBound(inf_u, inf_l, (inf_u - inf_l) / inf_l if inf_l > 0 else math.inf,
                     per_joint[i_inf].witness)
    k_given = problem.gains.k_vector(n)
    _finite_or_fail("gains.k", k_given)
    status, reasons, failed, undecided = _verdict(tube, k_given, lows, ups)
    invariant = status == "certified"
    if invariant:
        treason = (f"k_i >= U_i on the tube |e_i| <= E_i, |de_i| <= dE_i (||S|| <= {tube.S_max:.3g}); "
                   "the tube is invariant for the initial set")
    else:
        treason = "; ".join(reasons)
    tube = TubeResult(tube.e_max, tube.de_max, tube.S_max, tube.e0, tube.de0, tube.S0, tube.mu_min,
                      tube.mu_max, invariant, treason, tube.inflation, tube.floor)
    partition["tube"] = tube.to_dict()
    partition["upper"] = {"per_joint": ups.tolist(), "two_norm": two.upper}
    stats["total_seconds"] = round(time.perf_counter() - t_start, 3)
    t0_, t1_ = problem.trajectory.t_range
    horizon = ("for all t (periodic trajectory, one period bounded)" if problem.trajectory.periodic
               else f"on the horizon t in [{t0_:g}, {t1_:g}] only (trajectory not periodic)")
    stats["time_domain"] = horizon
    msg = _bound_message(status, tube, k_given, lows, ups, failed, undecided, exhausted, horizon,
                         work_budget, rel_gap)
    return BoundResult(status, msg, reasons, per_joint, inf, two, ups, inf_u, k_given, tube, partition,
                       stats)


def _run_objectives(ctx, key, problem, tube, budgets, rel_gap, n_starts, starts, abort, workers):
    """``_bound_objective`` for every objective, in order: in this process, or on ``workers``
    processes (:mod:`rctc.bound.parallel`; each rebuilds the context from the problem)."""
    if workers == 1:
        return [_bound_objective(ctx, key, obj, budgets[obj], rel_gap, n_starts, starts[obj], abort)
                for obj in range(len(budgets))]
    left = None if abort.time_limit is None else \
        max(1e-9, abort.time_limit - (time.perf_counter() - abort.t0))
    tasks = [(problem, tube, obj, budgets[obj], rel_gap, n_starts, starts[obj], left)
             for obj in range(len(budgets))]
    rep = _progress.current()   # display only: the workers themselves are silent
    rep.update(f"bound: objectives on {workers} workers", 0, len(tasks), force=True)
    cost = []
    for obj in range(len(budgets)):   # program sizes: the two-norm and joint 1 first
        jp = joint_programs(ctx.mdl, obj)
        cost.append(budgets[obj] * (jp.P_val.n_ops + jp.P_grad.n_ops))
    n_done = [0]

    def done(i):
        n_done[0] += 1
        rep.update(f"bound: objectives on {workers} workers", n_done[0], len(tasks),
                   f"{_obj_name(ctx, i)} done")

    return map_ordered(_objective_job, tasks, workers, done, cost=cost)


def _objective_job(problem, tube, obj, W, rel_gap, n_starts, starts, time_limit):
    """One objective in a worker process: the same context as the parent's (the per-structure
    programs are cached per process) and the parent's pre-drawn random starts."""
    key = _structure_key(problem)
    ctx = _Ctx(problem, _build(key), tube)
    try:
        return _bound_objective(ctx, key, obj, W, rel_gap, n_starts, starts, _Abort(time_limit))
    finally:
        # this objective's IPOPT problem is not needed again in this worker: kept, the NLPs of
        # several objectives grew a worker past loky's leak limit (300 MB) and it was restarted
        # (model rebuilt: ~5 s on Panda)
        _nlp.cache_clear()
        gc.collect()


#: random IPOPT starts per objective (``_best_witness``), drawn up front by ``bound_mismatch``
_RANDOM_STARTS = 2


def _bound_objective(ctx, key, obj: int, W: int, rel_gap: float, n_starts: int, rng, abort):
    """One objective (joint ``obj``, or the 2-norm for ``obj = n``): float search, arb cover and
    witnesses.  Returns ``(JointBound, partition code, budget exhausted, stats)``."""
    name = _obj_name(ctx, obj)
    t_obj = time.perf_counter()
    tree_, best_lb, converged, iters, n_search = _search(ctx, obj, max(1, W // 2), rel_gap, abort=abort)
    t_search = time.perf_counter() - t_obj
    accepted, code, u_search = _cover(tree_)
    target = max(best_lb, 1e-300) * (1 + 0.6 * rel_gap)
    U_arb, code, n_arb = _arb_code(ctx, code, ctx.lo0, ctx.hi0, obj, target=target,
                                   max_boxes=max(0, W - n_search), abort=abort)
    U = _up(U_arb)
    _finite_or_fail(f"{name}: the rigorous upper bound U", U)
    t_arb = time.perf_counter() - t_obj - t_search
    L, best_w = _best_witness(ctx, key, obj, tree_, n_starts, rng, abort)
    _finite_or_fail(f"{name}: the witness value L", L)
    for k_ in ("t", "e", "de", "sigma", "tau_d", "rho"):
        _finite_or_fail(f"{name}: the witness {k_}", best_w[k_])
    _finite_or_fail(f"{name}: the witness theta", list(best_w["theta"].values()))
    if L > U * (1 + 1e-9):
        raise NumericalError(f"{name}: witness value {L!r} exceeds the rigorous bound {U!r}; "
                             "the generated enclosure and the model disagree (please report)")
    gap = (U - L) / L if L > 0 else math.inf
    # the gap was not closed and the budget is what stopped it
    exhausted = (not converged) or (n_search + n_arb >= W and U > target)
    stats = {"search_seconds": round(t_search, 3), "arb_seconds": round(t_arb, 3),
             "boxes": int(tree_.size), "search_boxes": int(n_search),
             "partition_leaves": len(accepted),
             "arb_boxes": n_arb, "work_used": int(n_search + n_arb), "work_budget": W,
             "code_length": len(code),
             "iterations": iters, "search_converged": bool(converged),
             "budget_exhausted": bool(exhausted),
             "search_upper": u_search if math.isfinite(u_search) else None}
    return JointBound(U, L, gap, best_w), code, exhausted, stats


def _best_witness(ctx, key, obj: int, tree_, n_starts: int, rng, abort):
    """The best attained value and its witness: the centres of the ``n_starts`` best leaves of the
    search tree, each polished by IPOPT, plus two random starts when ``rng`` is given."""
    m = tree_.size
    leaves = np.nonzero(tree_.left[:m] < 0)[0]
    top = leaves[np.argsort(-tree_.lb[leaves], kind="stable")[:max(1, n_starts)]]
    best_val, best_w = -1.0, None
    with np.errstate(all="ignore"):   # overflow is caught by the finiteness check of the caller
        for v in top:
            zc = 0.5 * (tree_.lo[v] + tree_.hi[v])
            val, w = _witness_point(ctx, zc, obj)
            if best_w is None or val > best_val:
                best_val, best_w = val, w
            pol = _polish(ctx, key, obj, w, abort)
            if pol is not None and pol[0] > best_val:
                best_val, best_w = pol
            if pol is not None and getattr(ctx.mdl, "relaxed", None) and obj < ctx.mdl.n:
                # IPOPT moved relaxed variables independently: the best true point at its z
                pw = pol[1]
                zp = np.concatenate([[pw["t"]], [pw["theta"][ctx.mdl.unc[j]] for j in ctx.mdl.nl],
                                     pw["e"], pw["de"]])
                cand = _witness_point(ctx, zp, obj)
                if cand[0] > best_val:
                    best_val, best_w = cand
        if rng is not None:   # a few extra starts at random points of the domain
            for _ in range(_RANDOM_STARTS):
                z = rng.uniform(ctx.lo0, ctx.hi0)
                val, w = _witness_point(ctx, z, obj)
                pol = _polish(ctx, key, obj, w, abort)
                for cand in ((val, w), pol):
                    if cand is not None and cand[0] > best_val:
                        best_val, best_w = cand
    return best_val, best_w


def _verdict(tube: TubeResult, k_given, lows, ups):
    """``(status, reasons, failed joints, undecided joints)`` from the brackets ``L_i <= U_i``.

    Only a witness (``k_i < L_i`` on the tube) proves failure; a missing or uncertified inertia
    bound leaves the tube closure unproved, which is inconclusive, not a failure.
    """
    reasons = []
    tube_ok = tube.reason == "not yet checked"
    if not tube_ok:
        reasons.append(tube.reason)
    failed, undecided = [], []
    for i in range(len(k_given)):
        if k_given[i] < lows[i]:
            failed.append(i)
            reasons.append(f"joint {i + 1}: k = {k_given[i]:.6g} < {lows[i]:.6g} = |rho_{i + 1}| "
                           "attained at the witness (the theorem's condition provably fails)")
        elif k_given[i] < ups[i]:
            undecided.append(i)
            reasons.append(f"joint {i + 1}: undecided: witnessed {lows[i]:.6g} <= k = {k_given[i]:.6g} "
                           f"< {ups[i]:.6g} = certified bound (raise bound.work_budget / --work-budget)")
    if failed:
        status = "not_certified"
    elif undecided or not tube_ok:
        status = "inconclusive"
    else:
        status = "certified"
    return status, reasons, failed, undecided


def _bound_message(status, tube, k_given, lows, ups, failed, undecided, exhausted, horizon,
                   work_budget, rel_gap) -> str:
    """The one-paragraph message of a :class:`BoundResult` (a function of its numbers)."""
    brackets = f"witnessed sup|rho_i| >= {vector(lows)}, certified sup|rho_i| <= {vector(ups)}"
    kk = vector(k_given)
    if status == "certified":
        return f"k = {kk} satisfies k_i >= sup|rho_i| ({brackets}), {horizon}"
    if status == "inconclusive" and not undecided:
        return (f"inconclusive: the error tube is not established ({tube.reason}); the bound on it is "
                f"{brackets}, but k = {kk} is certified only with certified inertia bounds (pass "
                f"inertia=(mu_min, mu_max) or fix the inertia proof)")
    if status == "inconclusive":
        joints = ", ".join(str(i + 1) for i in undecided)
        if any(exhausted[f"joint{i + 1}"] for i in undecided):
            why = (f"the work budget of {work_budget} box evaluations per objective ran out before "
                   f"the gap closed: raise bound.work_budget (CLI --work-budget, e.g. "
                   f"{min(10 * work_budget, MAX_WORK_BUDGET)})")
        else:
            why = (f"the target gap rel_gap = {rel_gap:g} was reached with k inside it: lower "
                   f"bound.rel_gap (CLI --rel-gap) and raise bound.work_budget (CLI --work-budget)")
        return (f"inconclusive: k = {kk} is within the bracket [L_i, U_i) of joint(s) {joints} "
                f"({brackets}); {why}; no gain suggestion is made from an undecided bound")
    need = vector(np.maximum(k_given, lows))     # not_certified: some k_i < L_i
    return (f"k = {kk} does not satisfy k_i >= sup|rho_i|: proved by the witness(es) of joint(s) "
            f"{', '.join(str(i + 1) for i in failed)} ({brackets}); any certified k needs "
            f"k_i >= {need}, and k_i >= {vector(ups)} is sufficient, {horizon}")


# ----------------------------------------------------------------------------------------------
# Independent re-check of a partition
# ----------------------------------------------------------------------------------------------
def verify_partition(problem: Problem, partition: dict, *, two_norm: bool = False):
    """Recompute the per-joint upper bounds from a recorded partition, with arb, from scratch.

    Checks that the partition's domain covers one period (or the horizon) x the box's non-linear
    parameters x the recorded tube, that the recorded tube is the one :func:`compute_tube` gives
    for the recorded inertia bounds, and that every tree code is a complete bisection of the domain.
    Monotonicity (face) reductions in the code are re-proved in arb; where that fails the box itself
    is bounded, so a tampered code can only make the result larger, never invalid.  The recorded
    inertia bounds ``mu_min, mu_max`` (only used when the initial set is not zero) are taken as
    given: re-check them with :func:`rctc.lmi.inertia_bounds`.

    Returns
    -------
    (n,) array of rigorous upper bounds on ``sup |rho_i|`` (and the 2-norm bound as a second
    value when ``two_norm=True``).

    Raises
    ------
    InputError
        The partition is malformed or does not cover the domain.
    """
    if not isinstance(partition, dict):
        raise InputError("partition", "a dict produced by bound_mismatch", type(partition).__name__)
    for k in ("dims", "domain_lo", "domain_hi", "tube", "trees"):
        if k not in partition:
            raise InputError(f"partition.{k}", "present", None)
    key = _structure_key(problem)
    mdl = _build(key)
    n = mdl.n
    if list(partition["dims"]) != mdl.z_names:
        raise InputError("partition.dims", str(mdl.z_names), partition["dims"])
    tr = partition["tube"]
    inertia = None if tr.get("mu_min") is None else (tr["mu_min"], tr["mu_max"])
    tube = compute_tube(problem, inertia, inflation=tr.get("inflation", TUBE_INFLATION),
                        floor=tr.get("floor", TUBE_FLOOR))
    if tube.S0 > 0 and inertia is None:
        raise InputError("partition.tube", "inertia bounds for a non-zero initial set", None)
    for nm in ("e_max", "de_max"):
        rec = np.asarray(tr[nm], dtype=float)
        if rec.shape != (n,) or np.any(rec < getattr(tube, nm)):
            raise InputError(f"partition.tube.{nm}", f">= {getattr(tube, nm).tolist()}", tr[nm])
    ctx = _Ctx(problem, mdl, tube)
    lo = np.asarray(partition["domain_lo"], dtype=float)
    hi = np.asarray(partition["domain_hi"], dtype=float)
    if lo.shape != ctx.lo0.shape or hi.shape != ctx.hi0.shape or np.any(lo > ctx.lo0) \
            or np.any(hi < ctx.hi0) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InputError("partition.domain", f"a box containing [{ctx.lo0.tolist()}, {ctx.hi0.tolist()}]",
                         [lo.tolist(), hi.tolist()])
    ctx.lo0, ctx.hi0 = lo, hi
    out = []
    names = [f"joint{i + 1}" for i in range(n)] + (["two_norm"] if two_norm else [])
    for obj, name in enumerate(names):
        code = partition["trees"].get(name)
        if not isinstance(code, list):
            raise InputError(f"partition.trees.{name}", "a list of split codes", code)
        try:
            code = [int(c) for c in code]
        except (TypeError, ValueError):
            raise InputError(f"partition.trees.{name}", "a list of integers", code) from None
        out.append(_up(_arb_code(ctx, code, lo, hi, obj)[0]))
        _finite_or_fail(f"verify_partition: {name}: the re-evaluated upper bound", out[-1])
    ups = np.array(out[:n])
    return (ups, out[n]) if two_norm else ups


# ----------------------------------------------------------------------------------------------
# Baselines (for the benchmark)
# ----------------------------------------------------------------------------------------------
def natural_interval_bound(problem: Problem, inertia=None) -> np.ndarray:
    """Per-joint bound from one arb evaluation over the whole domain without splitting (natural
    interval extension of ``f`` and ``a``, no mean-value form) — the baseline "plain interval"."""
    mdl = _build(_structure_key(problem))
    tube = compute_tube(problem, inertia)
    ctx = _Ctx(problem, mdl, tube)
    n = mdl.n
    Z = [arb_interval(float(a), float(b)) for a, b in zip(ctx.lo0, ctx.hi0, strict=True)]
    K = [arb(k) for k in ctx.K]
    S = [arb(0, 1)] * n
    V = mdl.P_val.run(ARB, Z + S + K)
    r_arb = [arb(float(x)) for x in ctx.r]
    per, _ = _objectives_arb(ctx, [arb(v) for v in V[:n]], [arb(v) for v in V[n:]], r_arb,
                             [arb(x) for x in ctx.d])
    return np.array([_up(u) for u in per])


def sample_bound(problem: Problem, *, n_samples: int, rng, batch: int = 20000, inertia=None):
    """Dense random sampling of box x time x tube: per-joint max ``|rho_i| + d_i`` found over
    ``n_samples`` points (a count, not a time) — a LOWER bound of ``sup |rho_i|``, never a
    certificate.  Returns (per-joint maxima, number of samples)."""
    n_samples = _work_budget(n_samples, "n_samples")
    batch = _work_budget(batch, "batch")
    tube = compute_tube(problem, inertia)
    n = problem.n
    box = problem.box
    t0, t1 = problem.trajectory.t_range
    best = np.zeros(n)
    count = 0
    while count < n_samples:
        batch = min(batch, n_samples - count)
        x = box.sample(rng, batch)
        th = box.full(x)
        t = rng.uniform(t0, t1, batch)
        e = rng.uniform(-tube.e_max, tube.e_max, (batch, n))
        de = rng.uniform(-tube.de_max, tube.de_max, (batch, n))
        with np.errstate(all="ignore"):
            r = np.abs(rho_numeric(problem, th, t, e, de)) + problem.disturbance_bound
        _finite_or_fail("sample_bound: |rho| at a sample", r.max(axis=0))
        best = np.maximum(best, r.max(axis=0))
        count += batch
    return best, count
