"""Empirically minimal switching gain: bisection of ``k`` on the simulated closed loop.

:func:`minimal_k_empirical` simulates the robust law (:func:`rctc.sim.closed_loop.simulate`) on
the box vertices and the bound engine's witnesses and bisects the switching gain ``k`` until
``|S| <= s_tol`` (the sampled-data band :func:`rctc.sim.closed_loop.default_s_tolerance`) holds on
every run: the gain that is *observed* to suffice, to be compared with the certified ``k*``
(:mod:`rctc.sim.validation`).  Evidence, not proof.  Units: N m, s.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from rctc.errors import InputError
from rctc.sim.cases import DEFAULT_MAX_VERTICES, vertex_cases
from rctc.sim.closed_loop import (
    default_s_tolerance,
    manipulator_mu_min,
    rho_on_trajectory,
    simulate,
)
from rctc.sim.controllers import RobustComputedTorque
from rctc.sim.disturbance import Disturbance

__all__ = ["MinimalKResult", "minimal_k_empirical", "witness_thetas"]


@dataclass(eq=False)
class MinimalKResult:
    """Empirically minimal switching gain (bisection on the closed loop).

    ``k_emp`` is the smallest gain found for which every tested parameter set keeps (or reaches,
    then keeps) ``|S_i| <= s_tol_i``; ``k_fail`` the largest failing gain (``k_emp - k_fail <=
    tolerance``).  ``k_sliding`` is the on-surface lower bound ``max_t |rho(t)|_inf`` observed in
    the runs at ``k_emp`` (the equivalent control must stay inside ``[-k, k]``).
    """

    status: str  # "ok" | "not_found"
    message: str
    k_emp: float | np.ndarray
    k_fail: float | np.ndarray
    k_sliding: float | np.ndarray
    k_manifold: float | np.ndarray
    per_joint: bool
    iterations: int
    n_sets: int
    worst_index: int | list
    theta_worst: np.ndarray | list
    dt: float
    t_final: float
    control_update: str
    disturbance: str
    elapsed_seconds: float
    history: list = field(default_factory=list)

    def to_dict(self) -> dict:
        def cv(x):
            return np.asarray(x).tolist()

        return {"status": self.status, "message": self.message, "k_emp": cv(self.k_emp),
                "k_fail": cv(self.k_fail), "k_sliding": cv(self.k_sliding),
                "k_manifold": cv(self.k_manifold),
                "per_joint": self.per_joint, "iterations": self.iterations, "n_sets": self.n_sets,
                "worst_index": self.worst_index, "theta_worst": cv(self.theta_worst),
                "dt": self.dt, "t_final": self.t_final, "control_update": self.control_update,
                "disturbance": self.disturbance, "elapsed_seconds": self.elapsed_seconds,
                "history": self.history}


def witness_thetas(problem, witness) -> list[np.ndarray]:
    """Full parameter vectors from bound-engine witnesses (dicts with theta={name: value})."""
    out = []
    if witness is None:
        return out
    items = witness if isinstance(witness, (list, tuple)) else [witness]
    names = problem.manipulator.parameter_names
    for w in items:
        if isinstance(w, dict):
            thd = w.get("theta", w)
            th = problem.box.nominal.copy()
            unc = {k: float(v) for k, v in thd.items() if k in names}
            # apply the box's ties from the independent values
            x = np.array([unc.get(u, th[names.index(u)]) for u in problem.box.uncertain_names])
            th = problem.box.full(x)
            for k_, v in unc.items():
                if k_ not in problem.box.ties:
                    th[names.index(k_)] = v
            out.append(th)
        else:
            out.append(np.asarray(w, dtype=float))
    return out


def _case_thetas(problem, thetas, witness) -> np.ndarray:
    """The simulated parameter sets ``(m, p)``: ``thetas`` (default the box vertices, at most
    256 of them: :func:`rctc.sim.cases.vertex_cases`) followed by the witnesses."""
    if thetas is None:
        thetas = problem.box.full(vertex_cases(problem.box, max_vertices=DEFAULT_MAX_VERTICES,
                                               seed=0)[0])
    parts = [np.atleast_2d(np.asarray(thetas, dtype=float))]
    wt = witness_thetas(problem, witness)
    if wt:
        parts.append(np.stack(wt))
    return np.concatenate(parts, axis=0)


def _resolve_disturbance(problem, disturbance):
    if isinstance(disturbance, str):
        if disturbance == "worst":
            return Disturbance.worst_case(problem.disturbance_bound)
        if disturbance == "none":
            return None
        raise InputError("disturbance", "a Disturbance, 'worst' or 'none'", disturbance)
    return disturbance


def _manifold_gain(problem, theta, disturbance, t0: float, t_final: float,
                   per_joint: bool):
    """On-surface lower bound ``max_t |rho(t)| + d`` on the desired trajectory (per joint, or
    its maximum) [N m]: a sliding motion needs at least this gain."""
    n = problem.n
    d_man = np.zeros(n) if disturbance is None else (
        disturbance.amplitude if disturbance.kind == "worst_case" else
        np.max(np.abs(disturbance.func(np.linspace(t0, t_final, 2001))), axis=0))
    rho_m = rho_on_trajectory(problem, theta, np.linspace(t0, t_final, 4001))
    k_man_j = np.max(np.abs(rho_m), axis=(0, 1)) + d_man
    return k_man_j if per_joint else float(np.max(k_man_j))


class _GainSearch:
    """Simulate the robust law at a gain vector and bisect; ``history`` records every run."""

    def __init__(self, problem, theta, mu, sim_kw: dict, s_tol_beta: float, rel_tol: float,
                 max_iter: int):
        self.problem, self.theta, self.mu, self.sim_kw = problem, theta, mu, sim_kw
        self.s_tol_beta, self.rel_tol, self.max_iter = s_tol_beta, rel_tol, max_iter
        self.history: list = []

    def run(self, kvec):
        """``(passed, result)``: every run finite and ``|S_i| <= s_tol_i`` after ``reach_by``."""
        p = self.problem
        ctrl = RobustComputedTorque(p.gains.kp, p.gains.kv, np.asarray(kvec, float))
        tol = default_s_tolerance(self.sim_kw["dt"], kvec, self.mu, beta=self.s_tol_beta)
        res = simulate(p, ctrl, self.theta, record=False, s_tol=tol, **self.sim_kw)
        viol = res.max_abs_S_tail / tol  # (B, n)
        ok = res.ok & np.all(viol <= 1.0, axis=1)
        self.history.append({"k": np.asarray(kvec).tolist(), "pass": bool(np.all(ok)),
                             "worst_ratio": float(np.max(np.where(res.ok[:, None], viol,
                                                                  np.inf)))})
        return bool(np.all(ok)), res

    def bisect(self, make_k, hi):
        """``(k_pass, k_fail, result at k_pass, iterations)``; ``k_pass`` None if no gain up to
        1e6 passes."""
        it = 0
        ok, res_hi = self.run(make_k(hi))
        while not ok:
            hi *= 2.0
            it += 1
            if hi > 1e6 or it > 30:
                return None, None, None, it
            ok, res_hi = self.run(make_k(hi))
        lo = 0.0
        ok0, _ = self.run(make_k(lo))
        it += 1
        if ok0:
            return 0.0, 0.0, res_hi, it
        while hi - lo > self.rel_tol * hi and it < self.max_iter:
            mid = 0.5 * (lo + hi)
            ok, res = self.run(make_k(mid))
            it += 1
            if ok:
                hi, res_hi = mid, res
            else:
                lo = mid
        return hi, lo, res_hi, it

    def per_joint(self, n: int, base: float):
        """Each joint's gain bisected with the others at a common passing gain; None if no
        common gain up to 1e6 passes."""
        hi_all = base
        while not self.run(np.full(n, hi_all))[0]:
            hi_all *= 2.0
            if hi_all > 1e6:
                return None
        k_emp, k_fail, iters = np.zeros(n), np.zeros(n), 0
        for i in range(n):
            def mk(k, i=i):
                v = np.full(n, hi_all)
                v[i] = k
                return v
            hi, lo, _, it = self.bisect(mk, hi_all)
            k_emp[i], k_fail[i] = hi, lo
            iters += it
        _, res = self.run(k_emp)
        return k_emp, k_fail, res, iters


def minimal_k_empirical(problem, thetas=None, *, witness=None, t_final: float | None = None,
                        t0: float | None = None, dt: float = 1e-4,
                        disturbance: Disturbance | str | None = "worst",
                        e0=None, de0=None, per_joint: bool = False, k_hi: float | None = None,
                        rel_tol: float = 1e-3, control_update: str = "zoh",
                        s_tol_beta: float = 1.0, reach_by: float | None = None,
                        max_iter: int = 60, backend: str = "auto") -> MinimalKResult:
    """Smallest switching gain ``k`` for which the worst-case parameter sets keep ``S = 0``.

    The robust law (corrected sign, gains ``kp, kv`` of ``problem``) is simulated on all parameter
    sets at once -- the box vertices (``thetas=None``) plus any ``witness`` (bound-engine witness
    dicts or full parameter vectors) -- and ``k`` is bisected: a gain passes when every run stays
    finite and ``|S_i(t)| <= s_tol_i`` for all sampled ``t >= reach_by`` (with zero initial error
    the whole run), where ``s_tol = default_s_tolerance(dt, k, mu_min, beta=s_tol_beta)`` is the
    sampled-data chattering band, which shrinks with ``dt``.

    Parameters
    ----------
    thetas : (m, p) array, optional
        Full parameter vectors; default all ``2**n_unc`` vertices of ``problem.box`` when there
        are at most 256, else a seeded sample of 256 (:func:`rctc.sim.validation.vertex_cases`).
    disturbance : Disturbance, "worst", "none" or None
        ``"worst"`` (default): ``tau_d,i = d_i sign(rho0_i)`` with ``d = problem.disturbance_bound``.
    t_final, t0 : float, optional
        End and start time [s]; default the trajectory's ``t_range`` (where it was validated).
    per_joint : bool
        Bisect each joint's gain separately (others held at ``k_hi``).
    k_hi : float, optional
        Initial passing gain; default doubles from ``max(problem.gains.k)`` until it passes.
    rel_tol : float
        Bisection stops when ``k_hi - k_lo <= rel_tol * k_hi``.
    """
    started = time.perf_counter()
    n = problem.n
    theta = _case_thetas(problem, thetas, witness)
    disturbance = _resolve_disturbance(problem, disturbance)
    t0 = float(problem.trajectory.t_range[0] if t0 is None else t0)
    t_final = float(problem.trajectory.t_range[1] if t_final is None else t_final)
    if not t_final > t0:
        raise InputError("t_final", f"a time > t0 = {t0}", t_final)
    e0 = problem.e0 * 0 if e0 is None else e0
    de0 = problem.de0 * 0 if de0 is None else de0
    zero_start = not (np.any(np.asarray(e0) != 0) or np.any(np.asarray(de0) != 0))
    reach_by = t0 if (reach_by is None and zero_start) else (
        t0 + 0.5 * (t_final - t0) if reach_by is None else float(reach_by))
    mu = manipulator_mu_min(problem.manipulator, theta)
    k_man = _manifold_gain(problem, theta, disturbance, t0, t_final, per_joint)
    search = _GainSearch(problem, theta, mu,
                         {"t_final": t_final, "t0": t0, "dt": dt, "disturbance": disturbance,
                          "e0": e0, "de0": de0, "control_update": control_update,
                          "tail_start": reach_by, "backend": backend},
                         s_tol_beta, rel_tol, max_iter)
    dist_desc = getattr(disturbance, "description", "none")
    base = float(np.max(problem.gains.k_vector(n))) if k_hi is None else float(k_hi)
    base = max(base, 1e-3)
    found = (search.per_joint(n, base) if per_joint else
             search.bisect(lambda k: np.full(n, k), base))
    if found is None or found[0] is None:
        iters = 0 if found is None else found[3]
        return MinimalKResult("not_found", "no passing gain up to 1e6", np.nan, np.nan, np.nan,
                              k_man, per_joint, iters, theta.shape[0], -1, [], dt, t_final,
                              control_update, dist_desc, time.perf_counter() - started,
                              search.history)
    k_emp, k_fail, res, iters = found
    if per_joint:
        k_sl = np.max(res.max_abs_rho, axis=0)
        worst = [int(np.argmax(res.max_abs_rho[:, i])) for i in range(n)]
    else:
        rho_max = np.max(res.max_abs_rho, axis=1)
        worst = int(np.argmax(rho_max))
        k_sl = float(np.max(rho_max))
    msg = (f"k_emp = {np.round(k_emp, 4).tolist()} over {theta.shape[0]} parameter sets "
           f"(dt = {dt:g} s, horizon {t_final:g} s, disturbance {dist_desc})")
    return MinimalKResult("ok", msg, k_emp, k_fail, k_sl, k_man, per_joint, iters, theta.shape[0],
                          worst, theta[worst].tolist(), dt, t_final, control_update, dist_desc,
                          time.perf_counter() - started, search.history)
