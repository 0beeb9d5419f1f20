"""LMI checks (CVXPY + Clarabel) re-verified outside the solver, and the certified decay rates
and reaching time of the corrected robust law.

Units: SI (kg m^2 for inertia eigenvalues, 1/s for rates, s for times).

The certified inertia bounds the decay estimate needs are :func:`rctc.bound.inertia.inertia_bounds`
(re-exported here and by :mod:`rctc.lmi`).  Every LMI answer is re-checked in Arb ball arithmetic
(:func:`rctc.bound.inertia.ball_positive_definite`); a solver status other than optimal, or a
failed re-check, is never a pass.

References
----------
Ahmed, Mary, Jasim, eqs. (18), (31)-(34): ``V = S^T M S / 2`` and the decay estimate need
``mu_min(M0)`` and ``mu_max(M)``; Section 5 / eq. (37): the 2-link arm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from flint import arb

from rctc.bound.engine import bound_mismatch
from rctc.bound.inertia import ball_positive_definite, inertia_bounds, solve_clarabel
from rctc.errors import InputError
from rctc.numfmt import vector

__all__ = [
    "LMIResult", "certify_psd", "lyapunov_lmi", "DecayResult", "decay_rates", "reaching_time_bound",
]


# ==============================================================================================
# Generic LMI tools (CVXPY + Clarabel) with re-verification
# ==============================================================================================
def certify_psd(A, *, shift: float = 0.0) -> bool:
    """Rigorous check that ``A - shift I`` is positive definite (``A`` taken as exact floats).

    Uses Arb ball arithmetic and Sylvester's criterion.  ``A`` is symmetrised (its lower triangle is
    replaced by the upper one); pass an exactly symmetric matrix.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        return False
    sh = arb(float(shift))
    M = [[arb(float(A[min(a, b), max(a, b)])) - (sh if a == b else 0) for b in range(n)]
         for a in range(n)]
    return ball_positive_definite(M, n)


@dataclass(frozen=True, eq=False)
class LMIResult:
    """Outcome of an LMI problem, re-verified outside the solver.

    status : ``"feasible"`` (solver optimal and the returned matrices re-verified), ``"infeasible"``
    (solver reports infeasible), ``"inaccurate"`` (anything else, or the re-check failed).
    """

    status: str
    message: str
    P: np.ndarray | None
    value: float | None
    margins: dict
    solver_stats: dict

    @property
    def feasible(self) -> bool:
        return self.status == "feasible"

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "P": None if self.P is None else self.P.tolist(), "value": self.value,
                "margins": dict(self.margins), "solver_stats": dict(self.solver_stats)}


def lyapunov_lmi(A_vertices, *, eps: float = 1e-6) -> LMIResult:
    """Common quadratic Lyapunov function: find ``P = P^T`` with ``P >= I`` and
    ``A_i^T P + P A_i <= -eps I`` for every vertex ``A_i`` (quadratic stability of the polytope).

    The LMI is homogeneous, so ``P >= I`` is a normalisation, not a restriction.  A returned ``P``
    is re-verified in ball arithmetic: ``P > 0`` and ``-(A_i^T P + P A_i) > 0`` for every vertex.
    """
    import cvxpy as cp  # local: importing cvxpy costs 1-3 s, only the LMI paths need it
    A_vertices = np.asarray(A_vertices, dtype=float)
    if A_vertices.ndim == 2:
        A_vertices = A_vertices[None]
    if A_vertices.ndim != 3 or A_vertices.shape[1] != A_vertices.shape[2]:
        raise InputError("A_vertices", "an array of square matrices (m, n, n)", A_vertices.shape)
    if not np.all(np.isfinite(A_vertices)):
        raise InputError("A_vertices", "finite matrices", "an array containing NaN or inf")
    m, n, _ = A_vertices.shape
    P = cp.Variable((n, n), symmetric=True)
    I = np.eye(n)
    cons = [P >> I] + [A.T @ P + P @ A << -eps * I for A in A_vertices]
    prob = cp.Problem(cp.Minimize(cp.lambda_max(P)), cons)
    stats = solve_clarabel(prob)
    if stats["status"] in ("infeasible", "infeasible_inaccurate"):
        return LMIResult("infeasible" if stats["status"] == "infeasible" else "inaccurate",
                         f"no common quadratic Lyapunov function (solver: {stats['status']})",
                         None, None, {}, stats)
    if stats["status"] != "optimal" or P.value is None:
        return LMIResult("inaccurate", f"solver status {stats['status']!r}", None, None, {}, stats)
    Pv = 0.5 * (P.value + P.value.T)
    okP = certify_psd(Pv)
    worst = -np.inf
    ok = okP
    for A in A_vertices:
        L = A.T @ Pv + Pv @ A
        L = 0.5 * (L + L.T)
        worst = max(worst, float(np.linalg.eigvalsh(L).max()))
        ok = ok and _certify_neg_def_product(A, Pv)
    margins = {"lambda_min_P": float(np.linalg.eigvalsh(Pv).min()), "max_eig_lyapunov": worst}
    if not ok:
        return LMIResult("inaccurate", "solver returned P but the ball-arithmetic re-check failed",
                         Pv, None, margins, stats)
    return LMIResult("feasible", f"common P found and re-verified on {m} vertices "
                     f"(max eig of A_i^T P + P A_i = {worst:.3g})", Pv, float(prob.value), margins, stats)


def _certify_neg_def_product(A, P) -> bool:
    """Rigorous: ``-(A^T P + P A)`` positive definite, products formed in ball arithmetic."""
    n = A.shape[0]
    Ab = [[arb(float(A[i, j])) for j in range(n)] for i in range(n)]
    Pb = [[arb(float(P[min(i, j), max(i, j)])) for j in range(n)] for i in range(n)]
    PA = [[sum((Pb[i][k] * Ab[k][j] for k in range(n)), arb(0)) for j in range(n)] for i in range(n)]
    L = [[-(PA[j][i] + PA[i][j]) for j in range(n)] for i in range(n)]
    return ball_positive_definite(L, n)


# ==============================================================================================
# Decay rate of V, reaching time of S = 0, exponential rate of e after sliding
# ==============================================================================================
# Section 5: "approximately 0.06 seconds until tracking error converges to zero"
PAPER_CLAIMED_CONVERGENCE_S = 0.06


@dataclass(frozen=True, eq=False)
class DecayResult:
    """Certified decay of ``V = S^T M S / 2`` and of the error, for the corrected robust law.

    Attributes
    ----------
    status : ``"certified"`` (``k_i > sup|rho_i|`` for every joint with certified inertia bounds),
        ``"not_certified"`` otherwise (``k_i <= U_i`` for some joint: no decay is guaranteed).
    rate_V : float
        ``alpha = 2 kv mu_min(M0) / mu_max(M)`` [1/s]: ``V(t) <= V(0) exp(-alpha t)``.
    rate_S : float
        ``alpha / 2``: ``||S(t)|| <= sqrt(mu_max/mu_min) ||S(0)|| exp(-alpha t / 2)``.
    eta : (n,) array
        ``k_i - U_i`` [N m] (the reaching margin; > 0 needed for finite-time reaching).
    reaching_time : float
        Bound [s] on the time to reach ``S = 0`` from ``||S(0)|| <= S0`` (0 when S0 = 0).
    gamma : float
        ``kp/kv`` [1/s]: on ``S = 0``, ``de = -gamma e``, so ``e(t) = e(t_r) exp(-gamma (t - t_r))``.
    time_to_5_percent : float
        ``ln(20)/gamma`` [s]: time for the error to fall to 5 % of its value on reaching the surface.
    gamma_needed_for_paper_claim : float
        ``ln(20)/0.06`` [1/s]: the sliding rate the paper's "0.06 s" would need (5 % criterion).
    """

    status: str
    message: str
    rate_V: float
    rate_S: float
    eta: np.ndarray
    reaching_time: float
    S0: float
    gamma: float
    time_constant_e: float
    time_to_5_percent: float
    gamma_needed_for_paper_claim: float
    mu_min_nominal: float
    mu_max_true: float
    mu_min_true: float
    margins: dict
    solver_stats: dict

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message, "rate_V": self.rate_V,
                "rate_S": self.rate_S, "eta": [float(x) for x in self.eta],
                # no reaching-time bound (inf: some k_i <= U_i with S0 > 0) is null in JSON
                "reaching_time": self.reaching_time if math.isfinite(self.reaching_time) else None,
                "S0": self.S0, "gamma": self.gamma,
                "time_constant_e": self.time_constant_e, "time_to_5_percent": self.time_to_5_percent,
                "gamma_needed_for_paper_claim": self.gamma_needed_for_paper_claim,
                "mu_min_nominal": self.mu_min_nominal, "mu_max_true": self.mu_max_true,
                "mu_min_true": self.mu_min_true, "margins": dict(self.margins),
                "solver_stats": dict(self.solver_stats)}


def reaching_time_bound(S0: float, rate_V: float, eta_min: float, mu_max: float) -> float:
    """Certified upper bound [s] on the time for the sliding variable ``S`` to reach 0 (the
    corrected law with ``k_i >= U_i + eta_i``): a number computed from certified quantities.

    (Not the proof audit's ``rctc.audit.reaching_time_derivation``, which re-derives the paper's
    symbolic reaching-time argument.)

    With ``W = sqrt(V)``: ``dV/dt <= -kv S^T M0 S - eta_min ||S||_1 <= -alpha V - eta_min sqrt(2 V / mu_max)``
    (``||S||_1 >= ||S||_2`` and ``||S||_2^2 >= 2V/mu_max``), so ``dW/dt <= -a W - b`` with
    ``a = alpha/2``, ``b = eta_min / sqrt(2 mu_max)``, hence ``W = 0`` by
    ``T = ln(1 + a W0 / b) / a`` with ``W0 = sqrt(mu_max / 2) S0``.

    Parameters
    ----------
    S0 : float
        ``||S(0)||`` [rad/s].
    rate_V : float
        Certified decay rate ``alpha = 2 kv mu_min(M0) / mu_max(M)`` of ``V`` [1/s].
    eta_min : float
        ``min_i (k_i - U_i)`` [N m]; no bound (``inf``) unless it is positive.
    mu_max : float
        Certified ``mu_max(M)`` over the box [kg m^2].

    Returns
    -------
    float
        ``T`` [s]; 0 for ``S0 = 0``, ``inf`` when ``eta_min <= 0``.

    References
    ----------
    Paper eqs. (31)-(35) (corrected).
    """
    if S0 <= 0:
        return 0.0
    if not eta_min > 0:
        return math.inf
    a = 0.5 * rate_V
    b = eta_min / math.sqrt(2.0 * mu_max)
    W0 = math.sqrt(0.5 * mu_max) * S0
    return math.log1p(a * W0 / b) / a if a > 0 else W0 / b


def decay_rates(problem, *, rho_bound=None, inertia_true=None, inertia_nominal=None,
                S0: float | None = None) -> DecayResult:
    """Certified decay rates and reaching time of the corrected robust law.

    Parameters
    ----------
    problem : Problem
        Gains ``kp, kv, k`` and the initial error set (for ``S0``).
    rho_bound : BoundResult or (n,) array, optional
        Certified ``U_i >= sup |rho_i|``; default ``rctc.bound.bound_mismatch(problem)``.
    inertia_true, inertia_nominal : InertiaBoundsResult, optional
        Default :func:`inertia_bounds` over the box and for the nominal ``M0``.
    S0 : float, optional
        ``||S(0)||``; default the worst case over the initial set, ``||gamma e0 + de0||``.

    Returns
    -------
    DecayResult

    References
    ----------
    Paper eqs. (31)-(34) (corrected: ``S^T kv M0 S >= kv mu_min(M0) ||S||^2``, not ``||M0|| ||S||^2``),
    eq. (14) (``S = gamma e + de``), Section 5 (the claimed ~0.06 s).
    """
    g = problem.gains
    n = problem.n
    if inertia_true is None:
        inertia_true = inertia_bounds(problem.manipulator, problem.box)
    if inertia_nominal is None:
        inertia_nominal = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    if rho_bound is None:
        rho_bound = bound_mismatch(problem)
    U = np.asarray(getattr(rho_bound, "k_required", rho_bound), dtype=float).reshape(-1)
    if U.shape != (n,) or not np.all(np.isfinite(U)):
        raise InputError("rho_bound", f"{n} finite per-joint bounds (or a BoundResult)", U)
    k = g.k_vector(n)
    eta = k - U
    mu0, mumax, mumin = inertia_nominal.mu_min, inertia_true.mu_max, inertia_true.mu_min
    rate_V = 2.0 * g.kv * mu0 / mumax
    if S0 is None:
        S0 = float(np.linalg.norm(g.gamma * np.asarray(problem.e0) + np.asarray(problem.de0)))
    T = reaching_time_bound(S0, rate_V, float(eta.min()), mumax)
    gam = g.gamma
    t5 = math.log(20.0) / gam
    need = math.log(20.0) / PAPER_CLAIMED_CONVERGENCE_S
    inertia_ok = inertia_true.status == "certified" and inertia_nominal.status == "certified"
    ok = inertia_ok and bool(np.all(eta >= 0))
    bound_status = getattr(rho_bound, "status", None)
    reasons = []
    if not inertia_ok:
        reasons.append("inertia bounds not certified")
    bad = [i + 1 for i in range(n) if eta[i] < 0]
    if bad:
        reasons.append("k_i < U_i on joint(s) " + ", ".join(map(str, bad))
                       + f" (k = {vector(k, 4)}, U = {vector(U)}): "
                       "dV/dt <= 0 is not guaranteed, no rate holds")
    if bound_status is not None and bound_status != "certified" and not bad:
        reasons.append(f"rho bound status {bound_status!r}")
        ok = False
    # k_i < U_i with an inconclusive bound (L_i <= k_i < U_i) is undecided, not a failure
    undecided = (not ok) and inertia_ok and bound_status == "inconclusive"
    if ok:
        msg = (f"V decays at rate >= {rate_V:.4g}/s (||S|| at {rate_V / 2:.4g}/s); reaching time "
               f"<= {T:.4g} s for ||S(0)|| <= {S0:.3g}; on S = 0, e decays as exp(-{gam:.4g} t) "
               f"(5 % after {t5:.3g} s; the paper's ~{PAPER_CLAIMED_CONVERGENCE_S} s needs "
               f"gamma >= {need:.3g}/s)")
    else:
        msg = "; ".join(reasons) + (
            f". (If it held: V rate {rate_V:.4g}/s; sliding e-rate gamma = {gam:.4g}/s, "
            f"5 % after {t5:.3g} s vs the paper's ~{PAPER_CLAIMED_CONVERGENCE_S} s)")
    if undecided:
        msg = ("the rho bound ran out of its work budget with L_i <= k_i < U_i "
               f"(k = {vector(k, 4)}, U = {vector(U)}); "
               "a larger work budget may decide it")
    status = "certified" if ok else ("inconclusive" if undecided else "not_certified")
    return DecayResult(status, msg, float(rate_V), float(rate_V / 2),
                       eta, float(T), float(S0), float(gam), float(1.0 / gam), float(t5), float(need),
                       float(mu0), float(mumax), float(mumin),
                       {"eta_min": float(eta.min()), "k_over_U_min": float(np.min(k / U))},
                       {"inertia_true": inertia_true.status, "inertia_nominal": inertia_nominal.status,
                        "rho_bound": bound_status})
