"""Simulation validation of the minimal certified gain, and the conservatism of the certificate.

The bound engine (:mod:`rctc.bound.engine`) gives ``k_i* = U_i >= sup |rho_i|``.  This module checks by
closed-loop simulation (:mod:`rctc.sim.closed_loop`) that the robust law with ``k = k*`` keeps ``S = 0`` on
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

from rctc.errors import InputError
from rctc.problem.core import Problem
from rctc.sim.cases import DEFAULT_MAX_VERTICES, vertex_cases
from rctc.sim.closed_loop import default_s_tolerance, manipulator_mu_min, simulate
from rctc.sim.controllers import RobustComputedTorque
from rctc.sim.disturbance import Disturbance
from rctc.sim.empirical import minimal_k_empirical, witness_thetas

__all__ = ["MinimalKValidation", "validate_minimal_k", "vertex_cases", "DEFAULT_MAX_VERTICES"]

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
    #: ``{"total": 2**n, "simulated": m, "sampled": bool, "seed": int | None}`` (see
    #: :func:`vertex_cases`); ``sampled`` means the vertices are a seeded sample: evidence only.
    vertices: dict = field(default_factory=dict)
    n_diverged: int = 0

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
                "disturbance": self.disturbance,
                "vertices": {"total": int(self.vertices.get("total", 0)),
                             "simulated": int(self.vertices.get("simulated", 0)),
                             "sampled": bool(self.vertices.get("sampled", False)),
                             "seed": self.vertices.get("seed")},
                "n_diverged": int(self.n_diverged)}


def _validation_cases(problem: Problem, bound, max_vertices: int, seed: int):
    """``(theta (m, p), vertex info, description)``: the box vertices (all or a seeded sample)
    followed by the bound engine's witnesses (per joint and of the two-norm search)."""
    V, vinfo = vertex_cases(problem.box, max_vertices=max_vertices, seed=seed)
    witnesses = [jb.witness for jb in bound.per_joint]
    if getattr(bound, "two_norm", None) is not None and bound.two_norm.witness:
        witnesses.append(bound.two_norm.witness)
    witnesses = [w for w in witnesses if w]
    parts = [problem.box.full(V)] if V.shape[0] else []
    wt = witness_thetas(problem, witnesses)
    if wt:
        parts.append(np.stack(wt))
    if not parts:
        parts.append(problem.box.nominal[None, :])
    theta = np.concatenate(parts, axis=0)
    n_wit = len(wt)
    if vinfo["sampled"]:
        case_desc = (f"a seeded sample of {vinfo['simulated']} of the 2^{problem.box.n_uncertain} = "
                     f"{vinfo['total']} box vertices (all-lower, all-upper and random sign "
                     f"patterns, seed {vinfo['seed']}) + {n_wit} witnesses; a sample: evidence only")
    else:
        case_desc = f"all {vinfo['total']} box vertices + {n_wit} witnesses"
    return theta, vinfo, case_desc


def _k_star_kept(problem: Problem, bound, res, tol, zero_start: bool):
    """Did the run at ``k*`` keep what the certificate claims?  ``(kept, worst ratio, number
    diverged, ratio (B, n), ok runs (B,), claim text)``.

    From zero initial error the claim is ``S = 0`` within the sampled-data band; otherwise (with
    ``eta = 0``) only ``|S_i| <= S_max`` of the tube (V non-increasing), plus the band.
    """
    if zero_start:
        ratio = np.asarray(res.max_abs_S) / tol
        claim = "kept S = 0"
    else:
        s_max = float(bound.tube.S_max)
        ratio = np.asarray(res.max_abs_S) / (s_max + tol)
        claim = f"kept |S_i| <= S_max = {s_max:.4g} (+ band)"
    ok_runs = np.asarray(res.ok)
    n_div = int(np.sum(~ok_runs))
    kept = bool(np.all(ok_runs) and np.all(ratio <= 1.0))
    worst_ratio = float(np.max(np.where(ok_runs[:, None], ratio, np.inf)))
    return kept, worst_ratio, n_div, ratio, ok_runs, claim


def _k_star_text(k_star, kept: bool, claim: str, setup: str, worst_ratio: float, n_div: int,
                 ratio, ok_runs) -> str:
    """First half of the validation message: what the run at ``k*`` showed."""
    n_cases = int(ok_runs.shape[0])
    if kept:
        return f"k* = {np.round(k_star, 4).tolist()} {claim} on {setup}; worst |S|/allowed = " \
               f"{worst_ratio:.3g}"
    if n_div == n_cases:
        # nothing stayed finite: no statement about |S| along the runs can be made
        return (f"k* = {np.round(k_star, 4).tolist()}: all {n_cases} runs diverged (non-finite "
                f"or beyond the abort threshold) on {setup}")
    n_ok_exceed = int(np.sum(ok_runs & np.any(ratio > 1.0, axis=1)))
    return (f"k* = {np.round(k_star, 4).tolist()} did NOT: {claim}, on {setup}: "
            + (f"{n_div} of {n_cases} runs diverged" if n_div else "")
            + ("; " if n_div and n_ok_exceed else "")
            + (f"{n_ok_exceed} of the {n_cases - n_div} finite runs exceeded the allowed |S| "
               f"(worst |S|/allowed among them = "
               f"{float(np.max(np.where(ok_runs[:, None], ratio, -np.inf))):.3g})"
               if n_ok_exceed else ""))


# long: the public entry point's parameter documentation; the steps are in the helpers above
def validate_minimal_k(problem: Problem, bound, *, dt: float = 1e-4, t_final: float | None = None,
                       rel_tol: float = 1e-2, control_update: str = "stage",
                       backend: str = "auto", max_vertices: int = DEFAULT_MAX_VERTICES,
                       seed: int = 0) -> MinimalKValidation:
    """Simulate the robust law at the certified ``k*`` on the worst cases and bisect ``k_emp``.

    Parameters
    ----------
    problem : Problem
    bound : rctc.bound.BoundResult
        Supplies ``k_required`` (per joint), ``k_scalar_required`` and the witnesses.
    dt : float
        Step of the sampled-and-held switching law [s].
    t_final : float, optional
        Horizon [s], simulated from ``t_range[0]``; default the length of ``t_range`` (one period
        of a periodic trajectory).
    rel_tol : float
        Relative tolerance of the bisection on ``k``.
    control_update : {"stage", "zoh"}
        ``"stage"`` (default) evaluates the law at every RK4 stage, the closest to the continuous-time
        loop the certificate is about.  ``"zoh"`` holds the control over a step like a digital
        controller; then the Coulomb compensation ``p0 sgn(dq(t_k))`` can disagree with the plant's
        ``p sgn(dq(t))`` at a velocity reversal, a mismatch up to ``p + p0`` that the certificate
        does not cover (see NOTES.md), so ``k*`` may fail there.
    max_vertices, seed : int
        At most ``max_vertices`` box vertices are simulated (the config's
        ``simulation.max_vertices`` and ``simulation.seed``): all ``2**n`` when that is no more,
        else a seeded sample (:func:`vertex_cases`), labelled as such in the result.  The cost is
        polynomial: ``O((max_vertices + witnesses) * steps)`` per simulation.

    Returns
    -------
    MinimalKValidation
    """
    if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise InputError("validation.dt", "a positive step [s]", dt)
    started = time.perf_counter()
    n = problem.n
    k_star = np.asarray(bound.k_required, dtype=float)
    k_star_scalar = float(bound.k_scalar_required)
    if not (np.all(np.isfinite(k_star)) and np.isfinite(k_star_scalar)):
        vinfo = vertex_cases(problem.box, max_vertices=max_vertices, seed=seed)[1]
        return MinimalKValidation("skipped", "no finite certified k* to validate", k_star,
                                  k_star_scalar, False, float("nan"), float("nan"), float("nan"),
                                  float("nan"), float("nan"), float("nan"), 0, dt, 0.0, "",
                                  time.perf_counter() - started, vertices=vinfo)
    theta, vinfo, case_desc = _validation_cases(problem, bound, max_vertices, seed)
    # simulated on the trajectory's t_range, where q_d was validated (finite; periodic if
    # declared): from t0 = t_range[0] over the horizon t_final (default the t_range length)
    tr0, tr1 = (float(x) for x in problem.trajectory.t_range)
    t_final = float(tr1 - tr0 if t_final is None else t_final)
    if not (np.isfinite(t_final) and t_final > 0):
        raise InputError("validation.t_final", "a positive horizon [s]", t_final)
    dt = t_final / max(1, int(np.ceil(t_final / dt - 1e-9)))  # at most dt, dividing the horizon
    zero_start = not (np.any(problem.e0 != 0) or np.any(problem.de0 != 0))
    dist = Disturbance.worst_case(problem.disturbance_bound)

    # 1. k = k* (per joint) on every case
    tol = default_s_tolerance(dt, k_star, manipulator_mu_min(problem.manipulator, theta))
    res = simulate(problem, RobustComputedTorque(problem.gains.kp, problem.gains.kv, k_star), theta,
                   t_final=tr0 + t_final, t0=tr0, dt=dt, disturbance=dist, e0=problem.e0,
                   de0=problem.de0, control_update=control_update, record=False, s_tol=tol,
                   backend=backend)
    kept, worst_ratio, n_div, ratio, ok_runs, claim = _k_star_kept(problem, bound, res, tol,
                                                                   zero_start)

    # 2. empirically needed scalar k to keep S = 0 from zero initial error (bisection, same cases)
    zeros = np.zeros(n)
    mk = minimal_k_empirical(problem, theta, t_final=tr0 + t_final, t0=tr0, dt=dt, disturbance=dist,
                             e0=zeros, de0=zeros, k_hi=k_star_scalar, rel_tol=rel_tol,
                             control_update=control_update, backend=backend)
    k_emp, k_fail = float(np.max(mk.k_emp)), float(np.max(mk.k_fail))
    k_man = float(np.max(mk.k_manifold))
    nan = float("nan")
    cons = (k_star_scalar / k_emp if k_emp > 0 else float("inf")) if np.isfinite(k_emp) else nan
    cons_m = (k_star_scalar / k_man if k_man > 0 else float("inf")) if np.isfinite(k_man) else nan
    n_cases = int(theta.shape[0])
    setup = (f"{n_cases} cases ({case_desc}; worst-case disturbance, dt = {dt:g} s, "
             f"{t_final:g} s)")
    head = _k_star_text(k_star, kept, claim, setup, worst_ratio, n_div, ratio, ok_runs)
    if mk.status != "ok" or not np.isfinite(k_emp):
        tail = f"k_emp not found ({mk.message})"
    else:
        tail = (f"k_emp (zero initial error) = {k_emp:.4g} (k_fail = {k_fail:.4g}), "
                f"k_manifold = {k_man:.4g}: conservatism k*/k_emp = {cons:.4f}, "
                f"k*/k_manifold = {cons_m:.4f}")
    msg = f"{head}; {tail} (simulation: evidence, not proof)"
    return MinimalKValidation("passed" if kept else "failed", msg, k_star, k_star_scalar, kept,
                              worst_ratio, k_emp, k_fail, k_man, cons, cons_m, n_cases, float(dt),
                              t_final, f"{dist.description}; {control_update} control update",
                              time.perf_counter() - started,
                              {"iterations": mk.iterations, "history": mk.history,
                               "status": mk.status}, vertices=vinfo, n_diverged=n_div)
