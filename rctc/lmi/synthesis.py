"""Gain synthesis and robustness margins for the corrected robust CTC law.

Units: SI (N m for k, 1/s for gamma and rates, s for times).

Both tools sit on the certified mismatch bound of issue 4 (:func:`rctc.bound.bound_mismatch`,
``U_i >= sup |rho_i|`` over box x period x invariant tube) and on :func:`rctc.lmi.inertia_bounds`.

* :func:`robustness_margin` — for given gains, the largest uncertainty box (the problem's box scaled
  about the nominal parameters, reported in % of the nominal values) for which the certificate
  ``k_i >= U_i`` (with an invariant tube and certified inertia bounds) holds; bisection on the
  scale.  ``sup |rho_i|`` grows with the box (nested boxes), so the certified set of scales is an
  interval up to the bound's gap; every reported certified scale was actually certified.
* :func:`synthesize_gains` — the stated objective: **minimise the total switching amplitude
  ``sum_i k_i``** (it sets the chattering amplitude and the peak of the robust torque) subject to
  (i) the certificate ``k_i >= (1 + k_margin) U_i(kp, kv)``, (ii) optionally a certified
  reaching-time bound ``T_r <= reach_time`` from ``||S(0)|| <= S0`` (this needs the margin
  ``eta = k - U > 0``, :func:`rctc.lmi.reaching_time_bound`), (iii) ``gamma = kp/kv`` in the given
  set (the sliding rate of ``e``) and ``kv`` in the given set.  The search is a grid over
  ``(gamma, kv)`` (``U`` depends on the gains only through the tube and ``gamma``); the winner is
  re-certified with :func:`bound_mismatch` at the final gains.
* :func:`synthesize_controller` (issue 13) — the controller people run: gains ``(kp, kv, k_i,
  phi_i)`` with a certified *ultimate tracking bound* ``|e_i| <= eps_i`` of the boundary-layer law
  (optionally under a zero-order hold of period ``h``) and a rigorous peak torque within
  ``tau_max``: monotone bisections on the certified quantities (:mod:`rctc.bound.ultimate`,
  :mod:`rctc.bound.torque`, :mod:`rctc.bound.sampled`), golden sections on ``kv`` (and on ``phi``
  under sampling), and a re-certification from scratch of the answer; not a grid.

References
----------
Ahmed, Mary, Jasim, eqs. (13)-(35) (k must exceed rho), Section 5 (kp = 5, kv = 3, k = 15, ±15 %).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from rctc.bound.engine import bound_mismatch
from rctc.bound.inertia import inertia_bounds
from rctc.bound.ultimate import golden_section
from rctc.budgets import DEFAULT_WORK_BUDGET, MAX_WORK_BUDGET
from rctc.errors import InputError
from rctc.lmi.core import reaching_time_bound
from rctc.problem.core import Gains

__all__ = ["MarginResult", "robustness_margin", "SynthesisResult", "synthesize_gains", "ControllerSynthesis",
           "synthesize_controller"]


def _default_bound(work_budget):
    def fn(problem):
        return bound_mismatch(problem, work_budget=work_budget)
    return fn


def _check_work_budget(work_budget) -> None:
    if isinstance(work_budget, bool) or not isinstance(work_budget, (int, np.integer)) \
            or not 1 <= work_budget <= MAX_WORK_BUDGET:
        raise InputError("work_budget", f"an integer in [1, {MAX_WORK_BUDGET}] (box evaluations)",
                         work_budget)


def _box_percent(box, scale: float) -> float:
    """Largest relative half-width (in % of the nominal value) of ``box.scaled(scale)``."""
    c = box.nominal_uncertain
    rel = np.where(c != 0, np.maximum(c - box.lo, box.hi - c) / np.abs(np.where(c != 0, c, 1)), 0)
    return float(100.0 * scale * rel.max()) if rel.size else 0.0


@dataclass(frozen=True, eq=False)
class MarginResult:
    """Largest certified uncertainty scale for fixed gains.

    ``certified_scale`` (None if even ``lo`` fails) and ``failed_scale`` (None if ``hi`` passes)
    bracket the margin; ``certified_percent`` is the box half-width in % of nominal at
    ``certified_scale``.
    """

    status: str
    message: str
    certified_scale: float | None
    failed_scale: float | None
    certified_percent: float | None
    failed_percent: float | None
    evaluations: list
    margins: dict = field(default_factory=dict)
    solver_stats: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "certified_scale": self.certified_scale, "failed_scale": self.failed_scale,
                "certified_percent": self.certified_percent, "failed_percent": self.failed_percent,
                "evaluations": list(self.evaluations), "margins": dict(self.margins),
                "solver_stats": dict(self.solver_stats)}


def robustness_margin(problem, *, lo: float = 0.0, hi: float = 1.0, tol: float = 0.01,
                      bound_fn=None, work_budget: int = DEFAULT_WORK_BUDGET,
                      max_evals: int = 16) -> MarginResult:
    """Largest scale ``s`` in ``[lo, hi]`` of ``problem.box`` for which ``problem.gains`` stay certified.

    Parameters
    ----------
    problem : Problem
    lo, hi : float
        Bracket of the scale (1 = the problem's box, e.g. ±15 % for the paper).
    tol : float
        Bisection stops when ``failed - certified <= tol`` (in scale units).
    bound_fn : callable(Problem) -> BoundResult-like, optional
        Default :func:`rctc.bound.bound_mismatch` with ``work_budget``.  Anything with ``status``
        and ``k_required`` works (tests pass a closed-form stand-in).
    work_budget : int
        Box evaluations per objective of each bound (deterministic; no wall clock).

    Only a bound with status ``"certified"`` (and certified inertia bounds) counts as certified;
    an ``"inconclusive"`` bound (budget ran out with ``L_i <= k_i < U_i``) is recorded as such and
    counts as not certified.  ``status`` is ``"inconclusive"`` when no scale was certified and the
    evaluation at ``lo`` was inconclusive (not a proof that the gains fail there).
    """
    for nm, v in (("lo", lo), ("hi", hi), ("tol", tol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InputError(f"margin.{nm}", "a finite number >= 0", v)
    if not hi > lo:
        raise InputError("margin.hi", f"> lo = {lo}", hi)
    _check_work_budget(work_budget)
    fn = bound_fn if bound_fn is not None else _default_bound(work_budget)
    t0 = time.perf_counter()
    evals = []

    def certified(s: float) -> bool:
        box = problem.box.scaled(s)
        pr = problem.with_box(box)
        ib = inertia_bounds(problem.manipulator, box)
        b = fn(pr)
        ok = ib.status == "certified" and b.status == "certified"
        evals.append({"scale": float(s), "percent": _box_percent(problem.box, s),
                      "certified": bool(ok), "inertia": ib.status, "bound": b.status,
                      "k_required": [float(x) for x in np.asarray(b.k_required).ravel()]})
        return ok

    if certified(hi):
        a, b = hi, None
    elif not certified(lo):
        a, b = None, lo
    else:
        a, b = lo, hi
        while b - a > tol and len(evals) < max_evals:
            m = 0.5 * (a + b)
            if certified(m):
                a = m
            else:
                b = m
    pa = None if a is None else _box_percent(problem.box, a)
    pb = None if b is None else _box_percent(problem.box, b)
    k = problem.gains.k_vector(problem.n)
    if a is None:
        status = "inconclusive" if evals[-1]["bound"] == "inconclusive" and evals[-1]["inertia"] == \
            "certified" else "not_certified"
        msg = f"gains k = {k.tolist()} not certified even at scale {lo:g}" + (
            " (bound inconclusive within the work budget: increase work_budget)"
            if status == "inconclusive" else "")
    elif b is None:
        status, msg = "certified", f"certified on the whole bracket (scale {hi:g}, ±{pa:.4g} %)"
    else:
        status = "certified" if a > 0 else "not_certified"
        msg = (f"gains (kp={problem.gains.kp:g}, kv={problem.gains.kv:g}, k={k.tolist()}) certified up to "
               f"±{pa:.4g} % (scale {a:.4g}); not certified at ±{pb:.4g} % (scale {b:.4g})")
    return MarginResult(status, msg, a, b, pa, pb, evals,
                        {"bracket_width_scale": None if (a is None or b is None) else b - a},
                        {"evaluations": len(evals), "seconds": round(time.perf_counter() - t0, 3)})


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """Synthesised gains and the certificate at those gains."""

    status: str
    message: str
    gains: Gains | None
    objective: float | None
    objective_name: str
    k_required: np.ndarray | None
    candidates: list
    final_bound: object = None
    margins: dict = field(default_factory=dict)
    solver_stats: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "gains": None if self.gains is None else self.gains.to_dict(),
                "objective": self.objective, "objective_name": self.objective_name,
                "k_required": None if self.k_required is None else [float(x) for x in self.k_required],
                "candidates": list(self.candidates), "final_bound_status":
                    None if self.final_bound is None else self.final_bound.status,
                "margins": dict(self.margins), "solver_stats": dict(self.solver_stats)}


def synthesize_gains(problem, *, gammas=None, kvs=None, k_margin: float = 0.01,
                     reach_time: float | None = None, S0: float | None = None,
                     per_joint: bool = True, bound_fn=None,
                     work_budget: int = DEFAULT_WORK_BUDGET) -> SynthesisResult:
    """Gains minimising ``sum_i k_i`` subject to the certificate (see the module docstring).

    Parameters
    ----------
    problem : Problem
        Box, trajectory, disturbance and initial set; its gains give the default grid.
    gammas, kvs : sequences of float, optional
        Candidate sliding rates ``gamma = kp/kv`` [1/s] and ``kv``; default ``{gamma0, 3 gamma0}``
        x ``{kv0, 3 kv0}`` around the problem's gains.
    k_margin : float
        Relative safety factor on the certified bound: ``k_i >= (1 + k_margin) U_i``.
    reach_time, S0 : float, optional
        Require a certified reaching-time bound ``<= reach_time`` from ``||S(0)|| <= S0`` (default
        ``S0`` from the initial set).
    per_joint : bool
        Diagonal ``k`` (default) or one scalar ``k`` for all joints.
    bound_fn : callable, optional
        As in :func:`robustness_margin`.
    work_budget : int
        Box evaluations per objective of each bound (deterministic).

    ``status`` is ``"certified"`` only if the final gains are re-certified (bound status
    ``"certified"``); ``"inconclusive"`` if that re-check ran out of budget undecided.
    """
    g0 = problem.gains
    gammas = [g0.gamma, 3 * g0.gamma] if gammas is None else [float(x) for x in gammas]
    kvs = [g0.kv, 3 * g0.kv] if kvs is None else [float(x) for x in kvs]
    for nm, seq in (("synthesis.gammas", gammas), ("synthesis.kvs", kvs)):
        if not seq or any(not (math.isfinite(x) and x > 0) for x in seq):
            raise InputError(nm, "a non-empty list of positive numbers", seq)
    if not (isinstance(k_margin, (int, float)) and k_margin >= 0):
        raise InputError("synthesis.k_margin", "a number >= 0", k_margin)
    _check_work_budget(work_budget)
    fn = bound_fn if bound_fn is not None else _default_bound(work_budget)
    t0 = time.perf_counter()
    n = problem.n
    ib_true = inertia_bounds(problem.manipulator, problem.box)
    ib_nom = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    if ib_true.status != "certified" or ib_nom.status != "certified":
        return SynthesisResult("not_certified", "inertia bounds not certified", None, None, "sum_i k_i",
                               None, [])
    cands = []
    best = None
    for gam in gammas:
        for kv in kvs:
            gains = Gains(gam * kv, kv, g0.k if not per_joint else list(g0.k_vector(n)))
            b = fn(problem.with_gains(gains))
            U = np.asarray(b.k_required, dtype=float).ravel()
            k = (1 + k_margin) * U
            if not per_joint:
                k = np.full(n, k.max())
            s0 = float(np.linalg.norm(gam * problem.e0 + problem.de0)) if S0 is None else float(S0)
            rate_V = 2 * kv * ib_nom.mu_min / ib_true.mu_max
            T = reaching_time_bound(s0, rate_V, float((k - U).min()), ib_true.mu_max)
            if reach_time is not None and s0 > 0 and T > reach_time:
                a = 0.5 * rate_V
                W0 = math.sqrt(0.5 * ib_true.mu_max) * s0
                b_need = a * W0 / math.expm1(a * reach_time)
                eta = b_need * math.sqrt(2 * ib_true.mu_max) * (1 + 1e-9)
                k = np.maximum(k, U + eta) if per_joint else np.full(n, (U + eta).max())
                T = reaching_time_bound(s0, rate_V, float((k - U).min()), ib_true.mu_max)
            obj = float(k.sum())
            rec = {"gamma": gam, "kp": gam * kv, "kv": kv, "U": U.tolist(), "k": k.tolist(),
                   "objective": obj, "reaching_time": T, "rate_V": rate_V, "bound_status_at_k0": b.status}
            cands.append(rec)
            key = (obj, -kv)                      # tie-break: faster V decay
            if best is None or key < best[0]:
                best = (key, rec)
    rec = best[1]
    final_gains = Gains(rec["kp"], rec["kv"], rec["k"] if per_joint else rec["k"][0])
    fb = fn(problem.with_gains(final_gains))
    ok = fb.status == "certified"
    msg = (f"minimum sum_i k_i = {rec['objective']:.6g} at kp = {rec['kp']:.4g}, kv = {rec['kv']:.4g} "
           f"(gamma = {rec['gamma']:.4g}), k = {np.array2string(np.array(rec['k']), precision=6)}; "
           + ("re-certified by bound_mismatch at the final gains" if ok else
              f"NOT re-certified at the final gains ({fb.status}: {fb.message})"))
    status = "certified" if ok else ("inconclusive" if fb.status == "inconclusive" else "not_certified")
    return SynthesisResult(status, msg, final_gains, rec["objective"],
                           "sum_i k_i", np.array(rec["U"]), cands, fb,
                           {"k_margin": k_margin, "reaching_time": rec["reaching_time"]},
                           {"candidates": len(cands), "seconds": round(time.perf_counter() - t0, 3)})


# ==============================================================================================
# Boundary-layer synthesis (issue 13): certified tracking error within torque limits
# ==============================================================================================
@dataclass(frozen=True, eq=False)
class ControllerSynthesis:
    """Result of :func:`synthesize_controller`.

    ``status`` is ``certified`` only when the final gains were re-certified from scratch
    (:func:`rctc.bound.ultimate.certify_ultimate` closes its own tube, the ultimate ``|e_i|`` bound
    is at most ``eps_i`` and the rigorous peak torque over the closed tube is at most ``tau_max``);
    ``not_certified`` when the requirement cannot be met by this method (e.g. the minimal peak
    torque at ``phi = 0`` already exceeds the limit); ``inconclusive`` when the re-certification
    did not close.
    """

    status: str
    message: str
    gains: Gains | None
    phi: np.ndarray | None
    eps: np.ndarray
    tau_max: np.ndarray | None
    peak_torque: np.ndarray | None
    ultimate: object = None
    torque: object = None
    curve: list = field(default_factory=list)
    kv_search: list = field(default_factory=list)
    design: dict = field(default_factory=dict)
    sample_period: float | None = None

    def toml_fragment(self) -> str:
        """The gains as a TOML fragment to paste into a config."""
        if self.gains is None:
            return "# no certified gains\n"
        g = self.gains

        def vec(x):
            return "[" + ", ".join(repr(float(v)) for v in np.atleast_1d(x)) + "]"
        lines = ["# rctc synthesize: certified " + ("" if self.status == "certified" else "(NOT) ")
                 + f"ultimate |e_i| <= {vec(self.eps)} rad", "[gains]", f"kp = {float(g.kp)!r}",
                 f"kv = {float(g.kv)!r}", f"k = {vec(g.k)}", "", "[controller]",
                 f"boundary_layer = {vec(self.phi)}"]
        if self.tau_max is not None:
            lines.append(f"torque_limit = {vec(self.tau_max)}")
        if self.sample_period is not None:
            lines.append(f"sample_period = {self.sample_period!r}")
        lines += ["", "[requirements]", f"tracking_error = {vec(self.eps)}"]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "gains": None if self.gains is None else self.gains.to_dict(),
                "phi": None if self.phi is None else self.phi.tolist(), "eps": self.eps.tolist(),
                "tau_max": None if self.tau_max is None else self.tau_max.tolist(),
                "peak_torque": None if self.peak_torque is None else self.peak_torque.tolist(),
                "ultimate": None if self.ultimate is None else self.ultimate.to_dict(include_partition=False),
                "torque": None if self.torque is None else self.torque.to_dict(),
                "curve": list(self.curve), "kv_search": list(self.kv_search), "design": dict(self.design),
                "sample_period": self.sample_period}


def _kappa_min(R, phi, S_target, bkw, tol=1e-4, perturb=None, scale=None):
    """Smallest ``kappa`` (bisection; ``S_ult`` is non-increasing in ``k`` in continuous time) with
    ``S_ult(k = kappa R, phi) <= S_target``; the bound is evaluated rigorously at every probe.
    ``perturb(k) -> (W, band)``: the sampled-data perturbation at gain ``k`` (it grows with ``k``, so
    the bisection then finds *a* certified kappa, not necessarily the smallest)."""
    from rctc.bound.ultimate import ultimate_bounds

    scale = R if scale is None else scale

    def ok(kap):
        k = kap * scale
        if perturb is None:
            return ultimate_bounds(R, k, phi, times=False, **bkw).S_ult <= S_target
        W, band = perturb(k)
        if not (np.all(np.isfinite(W)) and np.all(np.isfinite(band))):
            return False
        return ultimate_bounds(R + W, k, phi, times=False, band=band, **bkw).S_ult <= S_target
    hi = 1.0
    while not ok(hi):
        hi *= 2.0
        if hi > (64.0 if perturb is not None else 1e6):
            return math.inf
    lo = 0.0
    if ok(lo):
        return 0.0
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


# long: the synthesis pipeline end to end, in the order of its docstring
def synthesize_controller(problem, eps, *, tau_max=None, kv_range=None, kv_iters: int = 8,
                          phi_points: int = 9, work_budget: int = 20000, torque_cells: int = 8000,
                          extra_rho=None, sample_period=None,
                          inertia=None):
    """Gains ``(kp, kv, k_i, phi_i)`` with a certified ultimate tracking bound ``|e_i| <= eps_i``
    and a rigorous peak torque below ``tau_max``, smoothest (largest boundary layer) first.

    The method (every step on certified numbers, no grid in the decision):

    1. ``gamma = problem.gains.gamma`` is kept (it sets the sliding rate and the tube of ``rho``);
       the requirement fixes a *design tube* ``T(s_d)``, ``s_d = max(sqrt(mu_max/mu_min) S0,
       gamma min eps / (1 + delta)^2)``, that contains the all-time tube of every design meeting
       it, and ``R_i >= sup |rho_i|`` over it (``+ extra_rho``: the sampled-data perturbation).
    2. For ``k = kappa R`` the certified ``S_ult`` is non-increasing in ``kappa`` and
       non-decreasing in ``phi``: ``kappa_min(phi)`` by bisection.
    3. The peak torque is ``N_i(kv) + kappa R_i`` with ``N_i(kv)`` the rigorous bound of the
       CTC part (:func:`rctc.bound.torque.peak_torque` with ``k = 0``) over the design tube;
       ``kv`` minimises ``max_i peak_i / tau_max_i`` (golden section on ``kv_range``) at ``phi = 0``.
    4. ``phi`` = the largest boundary layer whose peak torque stays within ``tau_max`` (bisection;
       without ``tau_max``: within 5 % of the minimum peak torque).
    5. The result is re-certified from scratch: tube closure, ultimate bound, peak torque.
    """
    from rctc.bound.torque import peak_torque
    from rctc.bound.ultimate import DELTA, certify_ultimate, initial_S0, rho_over_tube, tube_of

    n = problem.n
    eps = np.broadcast_to(np.asarray(eps, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(eps)) or np.any(eps <= 0):
        raise InputError("requirements.tracking_error", "a number or one per joint > 0 [rad]", eps.tolist())
    tm = None if tau_max is None else np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
    t0 = time.perf_counter()
    g0 = problem.gains
    gam = float(g0.gamma)
    if inertia is None:
        ib_true = inertia_bounds(problem.manipulator, problem.box)
        ib_nom = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
        if not (ib_true.certified and ib_nom.certified):
            return ControllerSynthesis("inconclusive", "inertia bounds not certified", None, None, eps, tm,
                                       None)
        inertia = (float(ib_nom.mu_min), float(ib_true.mu_min), float(ib_true.mu_max))
    mu0, mumin, mumax = inertia
    ratio = math.sqrt(mumax / mumin)
    S0 = initial_S0(problem)
    s_target = gam * float(eps.min()) / (1 + DELTA)           # S_ult <= s_target <=> e_ult <= eps_min
    s_d = (1 + 1e-3) * max(ratio * S0, s_target / (1 + DELTA), 1e-6)
    E, dE = tube_of(problem, s_d)
    R, R_low, _w, _part = rho_over_tube(problem, E, dE, work_budget=work_budget)
    R = R + (0.0 if extra_rho is None else np.asarray(extra_rho, dtype=float))
    design = {"s_design": s_d, "e_tube": E.tolist(), "de_tube": dE.tolist(), "R": R.tolist(),
              "R_lower": R_low.tolist(), "S0": S0, "mu0_min": mu0, "mu_min": mumin, "mu_max": mumax,
              "s_target": s_target}

    def bkw(kv):
        return dict(kv=kv, gamma=gam, mu0_min=mu0, mu_min=mumin, mu_max=mumax, S0=S0, e0=problem.e0)

    N_cache = {}

    def N_of(kv):
        if kv not in N_cache:
            pk = problem.with_gains(Gains(gam * kv, kv, 0.0))
            N_cache[kv] = peak_torque(pk, E, dE, k=0.0, phi=0.0, S_bound=s_d, max_cells=torque_cells).upper
        return N_cache[kv]

    def perturb_of(kv):
        if sample_period is None:
            return None
        pk = problem.with_gains(Gains(gam * kv, kv, 0.0))
        return lambda k: _sampled_design(pk, E, dE, sample_period, R, k, s_d, mumin)

    scales = {}

    def scale_of(kv):
        """k_i = kappa R_i in continuous time; under sampling k_i = kappa (R_i + W_i(k = R)): the
        held Coulomb sign adds about 2 p0_i to every joint, whatever its R_i."""
        if sample_period is None:
            return R
        if kv not in scales:
            scales[kv] = R + perturb_of(kv)(R)[0]
        return scales[kv]

    def peak(kv, phi):
        sc = scale_of(kv)
        kap = _kappa_min(R, np.full(n, phi), s_target, bkw(kv), perturb=perturb_of(kv), scale=sc)
        return N_of(kv) + kap * sc, kap

    def score(pk):
        return float(np.max(pk / tm)) if tm is not None else float(pk.sum())

    def best_phi(kv):
        """The layer of the smallest certified peak torque: 0 in continuous time (the peak is
        non-decreasing in phi); under sampling the sign law's band makes small phi expensive, so a
        golden section on [0, 4 s_target]."""
        if sample_period is None:
            return 0.0
        return golden_section(lambda ph: score(peak(kv, ph)[0]), 0.0, 4 * s_target, 8)[0]

    kv0 = float(g0.kv)
    lo_kv, hi_kv = (kv0 / 4, kv0 * 4) if kv_range is None else (float(kv_range[0]), float(kv_range[1]))
    if not (0 < lo_kv < hi_kv and math.isfinite(hi_kv)):
        raise InputError("synthesis.kv_range", "0 < kv_lo < kv_hi", kv_range)
    phi0 = best_phi(kv0)                      # one round of coordinate descent: phi, kv, phi
    kv, fbest, evals = golden_section(lambda v: score(peak(v, phi0)[0]), lo_kv, hi_kv, kv_iters)
    phi0 = best_phi(kv)
    kv_search = [{"kv": a, "objective": b} for a, b in evals]
    pk0, kap0 = peak(kv, phi0)
    if not math.isfinite(kap0):
        msg = (f"not certified: no gain kappa <= 64 gives a certified ultimate |e| <= {eps.min():.4g} rad "
               f"at the best layer phi = {phi0:.4g}, kv = {kv:.4g}"
               + ("" if sample_period is None else f" under a zero-order hold h = {sample_period:g} s (the "
                  "sampled-data perturbation grows with the gain)") + " (a limit of this method)")
        return ControllerSynthesis("not_certified", msg, None, None, eps, tm, None, kv_search=kv_search,
                                   design=design, sample_period=sample_period)
    if tm is not None and np.any(pk0 > tm):
        msg = (f"not certified: even the best layer (phi = {phi0:.4g}) at the best kv = {kv:.4g} needs "
               f"a peak torque of {np.array2string(pk0, precision=5)} N m > torque_limit "
               f"{np.array2string(tm, precision=5)} for ultimate |e| <= {eps.min():.4g} rad (a rigorous "
               "upper bound of this method; a smaller peak may exist)")
        return ControllerSynthesis("not_certified", msg, None, None, eps, tm, pk0, kv_search=kv_search,
                                   design=design, sample_period=sample_period)
    limit = tm if tm is not None else 1.05 * pk0
    # largest phi >= phi0 within the limit: peak(phi) is non-decreasing in phi above phi0
    phi_hi = max(s_target, 2 * phi0)
    while np.all(peak(kv, phi_hi)[0] <= limit) and phi_hi < 1e3:
        phi_hi *= 2.0
    lo, hi = phi0, phi_hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.all(peak(kv, mid)[0] <= limit) else (lo, mid)
    phi = lo
    pk, kap = peak(kv, phi)
    curve = []
    for ph in np.linspace(0.0, 2 * max(phi, s_target), phi_points):
        pc, kc = peak(kv, float(ph))
        if not math.isfinite(kc):
            continue
        kk = kc * scale_of(kv)
        curve.append({"phi": float(ph), "kappa": kc, "k": kk.tolist(), "peak_torque": pc.tolist(),
                      "control_variation": (kk / ph).tolist() if ph > 0 else None,
                      "e_ult": float(eps.min())})
    # re-certification from scratch at the final gains
    if not math.isfinite(kap):
        return ControllerSynthesis("not_certified", "no certified kappa found at the chosen layer", None,
                                   None, eps, tm, None, kv_search=kv_search, design=design,
                                   sample_period=sample_period)
    k = kap * scale_of(kv) * (1 + 1e-9)
    final = problem.with_gains(Gains(gam * kv, kv, tuple(float(x) for x in k)))
    ult = certify_ultimate(final, np.full(n, phi), inertia=inertia, work_budget=work_budget,
                           sample_period=sample_period,
                           rho_fn=None if extra_rho is None else
                           (lambda p, E_, dE_: _with_extra(rho_over_tube(p, E_, dE_, work_budget=work_budget),
                                                           extra_rho)))
    tq = None
    ok = ult.certified and bool(np.all(ult.bounds.e_ult <= eps))
    if ult.certified:
        tq = peak_torque(final, ult.e_tube, ult.de_tube, k=k, phi=np.full(n, phi), S_bound=ult.bounds.S_joint,
                         max_cells=torque_cells)
        ok = ok and (tm is None or bool(np.all(tq.upper <= tm)))
    status = "certified" if ok else ("inconclusive" if not ult.certified else "not_certified")
    msg = (f"{status}: kp = {gam * kv:.6g}, kv = {kv:.6g} (gamma = {gam:.6g}), k = "
           f"{np.array2string(k, precision=6)}, phi = {phi:.4g}: ultimate |e_i| <= "
           + (np.array2string(ult.bounds.e_ult, precision=4) if ult.certified else "?")
           + " rad, peak |tau_i| <= " + (np.array2string(tq.upper, precision=5) if tq is not None else "?")
           + " N m" + ("" if ok else f" (re-certification: {ult.message})"))
    design["seconds"] = round(time.perf_counter() - t0, 3)
    return ControllerSynthesis(status, msg, final.gains, np.full(n, phi), eps, tm,
                               None if tq is None else tq.upper, ult, tq, curve, kv_search, design,
                               sample_period)


def _sampled_design(problem, E, dE, h, R, k, s_d, mu_min):
    from rctc.bound.sampled import sampled_perturbation
    sp = sampled_perturbation(problem, E, dE, h=h, R=R, k=k, S_bound=s_d, mu_min=mu_min, cells=32)
    return sp.W, sp.band


def _with_extra(res, extra):
    U, L, W, part = res
    return U + np.asarray(extra, dtype=float), L, W, part
