"""Simulation validation of the minimal certified gain, and the conservatism of the certificate.

The bound engine (:mod:`rctc.bound`) gives ``k_i* = U_i >= sup |rho_i|``.  This module checks by
closed-loop simulation (:mod:`rctc.simulate`) that the robust law with ``k = k*`` keeps ``S = 0`` on
the worst cases (all box vertices plus the bound engine's witnesses, worst-case disturbance), and
bisects the empirically needed gain ``k_emp`` on the same cases.  The ratio ``k*/k_emp`` measures
how conservative the certificate is.

Nothing here certifies anything: a simulation samples finitely many parameter sets and one time
grid, so it can only *refute* (``k*`` failing in simulation would point at a bug) or illustrate.
``k_emp`` depends on the step ``dt`` of the sampled-and-held switching law: it rises towards the
sliding-surface threshold ``k_manifold = max_t |rho(t)|_inf`` at the simulated sets as ``dt -> 0``,
so both ratios are reported.

References
----------
Ahmed, Mary, Jasim, Section 4 (Theorem 1, eq. 34: "k selected large enough greater than rho")
and Section 5 (the simulation setup).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .problem import Problem

__all__ = ["MinimalKValidation", "validate_minimal_k"]


@dataclass(frozen=True)
class MinimalKValidation:
    """Result of :func:`validate_minimal_k`.

    Attributes
    ----------
    status : str
        ``"passed"`` (``k*`` kept ``S = 0`` on every simulated case), ``"failed"`` (it did not:
        the certificate or the simulation is wrong) or ``"skipped"``.
    k_star : (n,) array
        Certified per-joint gains that were simulated (the bound engine's ``U_i``).
    k_star_scalar : float
    sliding_kept_at_k_star : bool
        With zero initial error: ``|S_i| <= s_tol`` (the sampled-data band) throughout every run.
        With a non-zero initial set (where ``k*`` has no margin, so reaching is not claimed): every
        run keeps ``|S_i| <= S_max + s_tol``, the tube bound of the invariance argument.
    k_emp : float
        Smallest scalar gain found by bisection that keeps ``S = 0`` on all cases from zero initial
        error (at ``dt``).
    k_manifold : float
        ``max |rho|_inf + d`` along the desired trajectory at the simulated sets (the exact
        on-surface threshold; ``k_emp -> k_manifold`` as ``dt -> 0``).
    conservatism : float
        ``k_star_scalar / k_emp``.
    conservatism_manifold : float
        ``k_star_scalar / k_manifold``.
    """

    status: str
    message: str
    k_star: np.ndarray
    k_star_scalar: float
    sliding_kept_at_k_star: bool
    worst_S_ratio_at_k_star: float
    k_emp: float
    k_fail: float
    k_manifold: float
    conservatism: float
    conservatism_manifold: float
    n_cases: int
    dt: float
    t_final: float
    disturbance: str
    elapsed_seconds: float
    bisection: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        f = lambda x: None if x is None or not np.isfinite(x) else float(x)  # noqa: E731
        return {"status": self.status, "message": self.message,
                "k_star": [float(x) for x in self.k_star], "k_star_scalar": f(self.k_star_scalar),
                "sliding_kept_at_k_star": bool(self.sliding_kept_at_k_star),
                "worst_S_ratio_at_k_star": f(self.worst_S_ratio_at_k_star),
                "k_emp": f(self.k_emp), "k_fail": f(self.k_fail), "k_manifold": f(self.k_manifold),
                "conservatism": f(self.conservatism),
                "conservatism_manifold": f(self.conservatism_manifold),
                "n_cases": self.n_cases, "dt": self.dt, "t_final": self.t_final,
                "disturbance": self.disturbance}


def validate_minimal_k(problem: Problem, bound, *, dt: float = 1e-4, t_final: float | None = None,
                       rel_tol: float = 1e-2, control_update: str = "stage",
                       backend: str = "auto") -> MinimalKValidation:
    """Simulate the robust law at the certified ``k*`` on the worst cases and bisect ``k_emp``.

    Parameters
    ----------
    problem : Problem
    bound : rctc.bound.BoundResult
        Supplies ``k_required`` (per joint), ``k_scalar_required`` and the witnesses.
    dt : float
        Step of the sampled-and-held switching law [s].
    t_final : float, optional
        Horizon [s]; default one period of the trajectory.
    rel_tol : float
        Relative tolerance of the bisection on ``k``.
    control_update : {"stage", "zoh"}
        ``"stage"`` (default) evaluates the law at every RK4 stage, the closest to the continuous-time
        loop the certificate is about.  ``"zoh"`` holds the control over a step like a digital
        controller; then the Coulomb compensation ``p0 sgn(dq(t_k))`` can disagree with the plant's
        ``p sgn(dq(t))`` at a velocity reversal, a mismatch up to ``p + p0`` that the certificate
        does not cover (see NOTES.md), so ``k*`` may fail there.

    Returns
    -------
    MinimalKValidation
    """
    from .simulate import (Disturbance, RobustComputedTorque, default_s_tolerance,
                           minimal_k_empirical, simulate)
    from .simulate import _mu_min, _witness_thetas, DynamicsExpressions  # noqa: PLC2701

    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise InputError("validation.dt", "a positive step [s]", dt)
    started = time.perf_counter()
    n = problem.n
    k_star = np.asarray(bound.k_required, dtype=float)
    k_star_scalar = float(bound.k_scalar_required)
    if not (np.all(np.isfinite(k_star)) and np.isfinite(k_star_scalar)):
        return MinimalKValidation("skipped", "no finite certified k* to validate", k_star,
                                  k_star_scalar, False, float("nan"), float("nan"), float("nan"),
                                  float("nan"), float("nan"), float("nan"), 0, dt, 0.0, "",
                                  time.perf_counter() - started)
    witnesses = [jb.witness for jb in bound.per_joint] + [bound.two_norm.witness]
    theta = np.concatenate([problem.box.full(problem.box.vertices()),
                            np.stack(_witness_thetas(problem, witnesses))], axis=0)
    t_final = float(problem.trajectory.t_range[1] if t_final is None else t_final)
    dt = t_final / max(1, int(np.ceil(t_final / dt - 1e-9)))  # at most dt, dividing the horizon
    zero_start = not (np.any(problem.e0 != 0) or np.any(problem.de0 != 0))
    dist = Disturbance.worst_case(problem.disturbance_bound)

    # 1. k = k* (per joint) on every case
    plant = DynamicsExpressions.from_manipulator(problem.manipulator)
    mu = _mu_min(plant, theta)
    tol = default_s_tolerance(dt, k_star, mu)
    res = simulate(problem, RobustComputedTorque(problem.gains.kp, problem.gains.kv, k_star), theta,
                   t_final=t_final, dt=dt, disturbance=dist, e0=problem.e0, de0=problem.de0,
                   control_update=control_update, record=False, s_tol=tol, backend=backend)
    if zero_start:
        # the certificate claims S stays at 0: sliding within the sampled-data band
        ratio = np.asarray(res.max_abs_S) / tol
        claim = "kept S = 0"
    else:
        # with eta = 0 the certificate claims only that ||S(t)|| stays below the tube's S_max
        # (V non-increasing), not that S reaches 0: check that, with the sampled-data band
        s_max = float(bound.tube.S_max)
        ratio = np.asarray(res.max_abs_S) / (s_max + tol)
        claim = f"kept |S_i| <= S_max = {s_max:.4g} (+ band)"
    kept = bool(np.all(res.ok) and np.all(ratio <= 1.0))
    worst_ratio = float(np.max(np.where(np.asarray(res.ok)[:, None], ratio, np.inf)))

    # 2. empirically needed scalar k to keep S = 0 from zero initial error (bisection, same cases)
    zeros = np.zeros(n)
    mk = minimal_k_empirical(problem, theta, t_final=t_final, dt=dt, disturbance=dist,
                             e0=zeros, de0=zeros, k_hi=k_star_scalar, rel_tol=rel_tol,
                             control_update=control_update, backend=backend)
    k_emp, k_fail = float(np.max(mk.k_emp)), float(np.max(mk.k_fail))
    k_man = float(np.max(mk.k_manifold))
    cons = k_star_scalar / k_emp if k_emp > 0 else float("inf")
    cons_m = k_star_scalar / k_man if k_man > 0 else float("inf")
    status = "passed" if kept else "failed"
    msg = (f"k* = {np.round(k_star, 4).tolist()} {claim if kept else 'did NOT: ' + claim} on "
           f"{theta.shape[0]} cases (vertices + witnesses, worst-case disturbance, dt = {dt:g} s, "
           f"{t_final:g} s; worst |S|/allowed = {worst_ratio:.3g}); k_emp (zero initial error) = {k_emp:.4g} "
           f"(k_fail = {k_fail:.4g}), k_manifold = {k_man:.4g}: conservatism k*/k_emp = {cons:.4f}, "
           f"k*/k_manifold = {cons_m:.4f} (simulation: evidence, not proof)")
    return MinimalKValidation(status, msg, k_star, k_star_scalar, kept, worst_ratio, k_emp, k_fail,
                              k_man, cons, cons_m, int(theta.shape[0]), float(dt), t_final,
                              f"{dist.description}; {control_update} control update",
                              time.perf_counter() - started,
                              {"iterations": mk.iterations, "history": mk.history,
                               "status": mk.status})
