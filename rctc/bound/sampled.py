r"""Sampled-data (zero-order hold) perturbation bounds of the robust CTC loop (issue 13).

Units: SI (s, rad, rad/s, rad/s^2, N m).

The controller samples the state at ``t_k = t0 + k h`` and holds the *whole* torque
``tau_k = tau_c(t_k, q(t_k), dq(t_k))`` on ``[t_k, t_k + h)`` (``tau_c``: the continuous law of
:mod:`rctc.bound.torque`).  With ``w(t) = tau_k - tau_c(t, q(t), dq(t))`` the closed loop is
``M dS + C S = -kv M0 S - k sat(S/phi) - rho + w`` and ``w`` splits into

* the smooth CTC part ``N(q, dq, a) = M0(q) a + C0(q, dq) dq + G0(q) + v0 dq``,
  ``a = ddq_d - kp e - kv de``: by the mean-value theorem on the interval hull of the states of a
  sampling interval, ``|N_i(t_k) - N_i(t)| <= sum_j |dN_i/dq_j| Dq_j + |dN_i/ddq_j| Ddq_j +
  |M0_ij| Da_j`` with the drifts over one period ``h``: ``Dq_j = h sup|dq_j|``, ``Ddq_j = h A``,
  ``Da_j = h (sup|d3q_d,j| + kp sup|de_j| + kv (A + sup|ddq_d,j|))``;
* the Coulomb compensation with the sign **held** from the sample: ``p0_i (sgn dq_i(t_k) -
  sgn dq_i(t))`` is 0 where the enclosure of ``dq_i`` over the sampling interval excludes 0 and at
  most ``2 p0_i`` where it may reverse (independent signs; NOTES.md's ZOH finding);
* the held robust term, handled in the Lyapunov bound itself (:func:`rctc.bound.ultimate.
  ultimate_bounds` with ``band``): ``|S_i(t) - S_i(t_k)| <= b_i = h sup|dS_i|``, ``dS_i = gamma de_i
  + dde_i``, so ``S_i sat(S_i(t_k)/phi_i) >= |S_i| sat((|S_i| - b_i)/phi_i)``.

The inter-sample acceleration ``A_i >= sup |dS_i|`` is per joint, from the closed loop ``dS =
M^{-1}(-C S - kv M0 S - k sat(S_k/phi) - rho + w_N)`` with interval rows of ``M^{-1}`` per time cell,
the held robust term at its in-layer value ``k_j min(1, S_bound_j/phi_j)`` and the smooth part's
dependence on ``A`` solved as a nonnegative fixed point (:func:`sampled_perturbation`).  Two more
bands: ``band_in`` (the drift without the joint's own held in-layer term, which is an aligned
contraction ``S_i(t) = (1 - lambda) S_i(t_k) + delta``, ``0 <= lambda <= theta_i = h sup(M^{-1})_ii
k_i/phi_i < 1``) and the *quiet* numbers (time cells where no ``dq_i`` can vanish on ``[a - 2h, b]``:
the held Coulomb sign equals the plant's there, ``W_coulomb = 0``), with the reversal windows
between them (used by :func:`rctc.bound.ultimate.windowed_bounds`).  All enclosures are arb
(outward rounded) on ``cells`` equal time cells (inflated by ``h`` backwards) x the whole tube.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from flint import arb, arb_mat

from rctc.bound.torque import _traj_program
from rctc.expr import T as TS
from rctc.model.program import ARB, arb_interval, compile_program
from rctc.model.tape import Dual, dual_backend
from rctc.problem.core import trajectory_symbols

__all__ = ["SampledPerturbation", "sampled_perturbation", "tube_inertia"]


def _up(x: arb) -> float:
    u = float(x.upper())
    return math.nextafter(u, math.inf) if u != 0.0 else 0.0


def _mag(x) -> arb:
    """``|x|`` upper end as an exact arb (x: arb or int)."""
    return arb(_up(abs(arb(x))))


@dataclass(frozen=True)
class SampledPerturbation:
    """``W_i >= |w_i|`` without the robust term (smooth CTC part + held Coulomb sign), the band
    ``b_i >= |S_i(t) - S_i(t_k)|``, ``ddq_bound = A >= ||dS||_2`` and ``B_i >= |C S + kv M0 S|_i``."""

    h: float
    W: np.ndarray
    band: np.ndarray
    W_smooth: np.ndarray
    W_coulomb: np.ndarray
    ddq_bound: float
    B: np.ndarray
    detail: dict = field(default_factory=dict)
    band_in: np.ndarray | None = None
    theta: np.ndarray | None = None

    def to_dict(self) -> dict:
        return {"h": self.h, "W": self.W.tolist(), "band": self.band.tolist(),
                "W_smooth": self.W_smooth.tolist(), "W_coulomb": self.W_coulomb.tolist(),
                "ddq_bound": self.ddq_bound, "B": self.B.tolist(), "detail": dict(self.detail),
                "band_in": None if self.band_in is None else self.band_in.tolist(),
                "theta": None if self.theta is None else self.theta.tolist()}


def _theta_box(problem) -> list:
    """arb enclosures of every true parameter over the box (ties lc_i = f l_i are monotone)."""
    box = problem.box
    lo = np.asarray(box.full(np.asarray(box.lo, float)), float)
    hi = np.asarray(box.full(np.asarray(box.hi, float)), float)
    return [arb_interval(min(a, b), max(a, b)) for a, b in zip(lo, hi, strict=True)]


def _cells(problem, h, cells):
    t0, t1 = (float(x) for x in problem.trajectory.t_range)
    edges = np.linspace(t0, t1, cells + 1)
    periodic = bool(problem.trajectory.periodic)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        yield arb_interval(a - h if periodic else max(t0, a - h), b)


def _inv_abs(M, n, mu_min):
    """``|M^{-1}|`` elementwise (arb upper ends) of an arb enclosure ``M`` (row-major list) of a
    positive definite matrix: interval Gaussian elimination (``arb_mat.inv``, outward rounded);
    where it cannot prove the matrix invertible, ``1/mu_min`` (``|(M^-1)_ij| <= ||M^-1||_2``)."""
    try:
        inv = arb_mat(n, n, list(M)).inv()
        return [[_mag(inv[i, j]) for j in range(n)] for i in range(n)]
    except (ZeroDivisionError, ValueError):
        b = _mag(1 / arb(mu_min))
        return [[b] * n for _ in range(n)]


def _sub_theta(problem, lo, hi) -> list:
    box = problem.box
    a = np.asarray(box.full(np.asarray(lo, float)), float)
    b = np.asarray(box.full(np.asarray(hi, float)), float)
    return [arb_interval(min(x, y), max(x, y)) for x, y in zip(a, b, strict=True)]


class _InvSplit:
    """Elementwise ``|M^{-1}|`` over a time cell x the tube x the parameter box by interval
    inverses on sub-boxes of the parameter box: where the inverse of a sub-box's enclosure of M
    cannot be proved (or to tighten it) the sub-box is bisected along the parameters that move M
    most (ranked once by the width they give M alone), up to ``budget`` sub-boxes per cell (a count:
    deterministic; cost linear in the number of parameters, never 2^n); a sub-box still failing
    contributes ``1/mu_min``.  Every sub-box result is rigorous, the maximum over a cover is."""

    def __init__(self, problem, f_arb, mu_min, budget: int = 8):
        self.p, self.f, self.mu_min, self.budget = problem, f_arb, mu_min, int(budget)
        self.cap = _mag(1 / arb(mu_min))
        box = problem.box
        self.lo, self.hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
        self.n = problem.n
        n = self.n
        q = [arb(0.3)] * n
        z = [arb(0)] * n
        mid = [arb(float(x)) for x in box.full(0.5 * (self.lo + self.hi))]
        score = []
        for d in range(self.lo.size):
            if not self.hi[d] > self.lo[d]:
                continue
            lo, hi = 0.5 * (self.lo + self.hi), 0.5 * (self.lo + self.hi)
            lo[d], hi[d] = self.lo[d], self.hi[d]
            th = _sub_theta(problem, lo, hi)
            th = [t if t.rad() > 0 else m for t, m in zip(th, mid, strict=True)]
            o = f_arb(*(q + z + z + z + th))
            w = sum(float(o[i].rad()) for i in range(n * n))
            if w > 0:
                score.append((-w, d))
        self.dims = [d for _, d in sorted(score)]

    def __call__(self, q):
        n, zero = self.n, [arb(0)] * self.n
        boxes = [(self.lo.copy(), self.hi.copy(), 0)]
        done = []
        while boxes:
            lo, hi, depth = boxes.pop(0)
            o = self.f(*(q + zero + zero + zero + _sub_theta(self.p, lo, hi)))
            try:
                inv = arb_mat(n, n, list(o[:n * n])).inv()
                P = [[_mag(inv[i, j]).min(self.cap) for j in range(n)] for i in range(n)]
            except (ZeroDivisionError, ValueError):
                P = [[self.cap] * n for _ in range(n)]
            ok = all(P[i][i] < self.cap for i in range(n))      # else split: no better than 1/mu_min
            if not ok and self.dims and len(boxes) + len(done) + 2 <= self.budget:
                d = self.dims[depth % len(self.dims)]
                m = 0.5 * (lo[d] + hi[d])
                h1, l2 = hi.copy(), lo.copy()
                h1[d], l2[d] = m, m
                boxes += [(lo, h1, depth + 1), (l2, hi, depth + 1)]
                continue
            done.append(P)
        return [[_amax_list([P[i][j] for P in done]).min(self.cap) for j in range(n)] for i in range(n)]


def _amax_list(xs):
    out = xs[0]
    for x in xs[1:]:
        out = out.max(x)
    return out


def _plain_cells(problem, cells):
    t0, t1 = (float(x) for x in problem.trajectory.t_range)
    edges = np.linspace(t0, t1, cells + 1)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        yield arb_interval(a, b)


def tube_inertia(problem, e_max, *, mu_min: float, cells: int = 256) -> dict:
    """Elementwise bounds of the true inertia matrix over box x time x the tube ``|e| <= e_max``
    (arb on ``cells`` equal time cells, ``q = q_d(t) + e``): ``M_abs[i][j] >= sup |M_ij|`` and
    ``Minv_abs[i][j] >= sup |(M^{-1})_ij|`` (interval inverses per cell on parameter sub-boxes,
    :class:`_InvSplit`), so
    ``Minv_diag[i] >= sup (M^{-1})_ii`` (never above ``1/mu_min``).  Every entry a float upper end."""
    n = problem.n
    f_arb = problem.manipulator.model.dynamics.function(ARB)
    ftr = _traj_program(problem).function(ARB)
    th = _theta_box(problem)
    E = [arb_interval(-float(x), float(x)) for x in e_max]
    zero = [arb(0)] * n
    Mabs = [[arb(0)] * n for _ in range(n)]
    Pabs = [[arb(0)] * n for _ in range(n)]
    inv = _InvSplit(problem, f_arb, mu_min)
    for tc in _plain_cells(problem, cells):
        tr = ftr(tc)
        q = [tr[i] + E[i] for i in range(n)]
        o = f_arb(*(q + zero + zero + zero + th))
        P = inv(q)
        for i in range(n):
            for j in range(n):
                Mabs[i][j] = Mabs[i][j].max(_mag(o[i * n + j]))
                Pabs[i][j] = Pabs[i][j].max(P[i][j])
    cap = _mag(1 / arb(mu_min))
    Pabs = [[Pabs[i][j].min(cap) for j in range(n)] for i in range(n)]
    return {"cells": int(cells), "M_abs": [[_up(x) for x in r] for r in Mabs],
            "Minv_abs": [[_up(x) for x in r] for r in Pabs],
            "Minv_diag": [_up(Pabs[i][i]) for i in range(n)]}


def _sat_level(S_bound, phi, n):
    """``s_j >= sup |sat(S_j(t_k)/phi_j)|`` for a held sample inside the tube ``|S_j| <= S_bound_j``:
    ``min(1, S_bound_j/phi_j)`` (1 for the sign law or ``phi`` None)."""
    if phi is None:
        return [arb(1)] * n
    ph = np.broadcast_to(np.asarray(phi, float), (n,))
    out = []
    for j in range(n):
        if ph[j] <= 0:
            out.append(arb(1))
        else:
            out.append(_mag(arb(float(S_bound[j])) / arb(float(ph[j]))).min(arb(1)))
    return out


def _neumann_solve(base, K):
    """Least upper bound ``A`` of ``A <= base + K A`` (``K >= 0``, nonnegative ``base``): with
    ``||K||_inf < 1`` (checked in arb) ``(I - K)^{-1} = sum K^m >= 0``, so every finite solution of
    the inequality is ``<= (I - K)^{-1} base``; None when the check fails."""
    n = len(base)
    if not all(sum(K[i], arb(0)) < 1 for i in range(n)):
        return None
    I_K = arb_mat(n, n, [(arb(1) if i == j else arb(0)) - K[i][j] for i in range(n) for j in range(n)])
    sol = I_K.solve(arb_mat(n, 1, list(base)))
    return [_mag(sol[i, 0]) for i in range(n)]


# long: one pass over the time cells (enclosures, then gradients) and the fixed point of A
def sampled_perturbation(problem, e_max, de_max, *, h: float, R, k, S_bound, mu_min: float,
                         cells: int = 256, phi=None) -> SampledPerturbation:
    """Rigorous ``W``, ``band`` (module docstring) over one period (or the horizon) x the tube.

    Parameters
    ----------
    e_max, de_max : (n,) tube half-widths
    h : sample period [s] (> 0)
    R : (n,) rigorous ``sup |rho_i|`` over the tube;  k : (n,) robust gains
    S_bound : bound on ``|S_i|`` on the tube (number or per joint);  mu_min : certified
        ``mu_min(M)`` over the box (only a fallback where the interval inverse of M fails)
    cells : number of time cells (deterministic)
    phi : boundary layers (None: the held robust term is bounded by ``k_j``)

    The inter-sample acceleration comes from the closed loop itself, per joint: ``dS = M^{-1}(-C S
    - kv M0 S - k sat(S_k/phi) - rho + w_N)`` (``w_N``: the smooth and Coulomb parts of ``w``), so
    on every time cell ``|dS_i| <= sum_j |M^{-1}_ij| (X_j + k_j s_j + R_j + W_coulomb,j + W_smooth,j)``
    with ``X_j >= |C S + kv M0 S|_j``, ``|M^{-1}_ij|`` from an interval inverse of the cell's
    enclosure of ``M``, ``s_j = min(1, S_bound_j/phi_j)`` the largest held saturation inside the
    tube and ``W_smooth <= W_0 + W_1 A`` (``W_1`` a nonnegative matrix): ``A <= b + P W_1 A``,
    solved by :func:`_neumann_solve` (inf when ``||P W_1||_inf >= 1``).
    """
    n = problem.n
    g = problem.gains
    kp, kv, gam = arb(float(g.kp)), arb(float(g.kv)), arb(float(g.gamma))
    model = problem.manipulator.model
    f_arb = model.dynamics.function(ARB)
    dops = dual_backend(ARB)
    f_dual = model.dynamics.function(dops)
    ftr = _traj_program(problem).function(ARB)
    d3 = compile_program([TS], list(trajectory_symbols(tuple(problem.trajectory.expressions))[3]))
    d3 = d3.function(ARB)
    th_true = _theta_box(problem)
    th0 = [arb(float(x)) for x in problem.box.nominal]
    E = [arb_interval(-float(x), float(x)) for x in e_max]
    dE = [arb_interval(-float(x), float(x)) for x in de_max]
    S_b = np.broadcast_to(np.asarray(S_bound, dtype=float), (n,))
    Sb = [arb_interval(-float(x), float(x)) for x in S_b]
    names = list(model.parameter_names)
    p0 = [th0[names.index(f"p{i + 1}")] if f"p{i + 1}" in names else arb(0) for i in range(n)]
    zero = [arb(0)] * n
    ha = arb(h)
    de_sup = [arb(float(x)) for x in de_max]
    X = [arb(0)] * n
    dq_sup, dd_sup, d3_sup = [arb(0)] * n, [arb(0)] * n, [arb(0)] * n
    rev = [False] * n
    states = []
    quiet = []       # per cell: no joint's dq can vanish on [a - 2h, b] (Coulomb mismatch 0 on [a - h, b])
    for tc, t2 in zip(_cells(problem, h, cells), _cells(problem, 2 * h, cells), strict=True):
        tr2 = ftr(t2)
        quiet.append(all((tr2[n + i] + dE[i]) > 0 or (tr2[n + i] + dE[i]) < 0 for i in range(n)))
        tr = ftr(tc)
        q = [tr[i] + E[i] for i in range(n)]
        dq = [tr[n + i] + dE[i] for i in range(n)]
        sg = [arb(1) if x > 0 else (arb(-1) if x < 0 else arb(0, 1)) for x in dq]
        o_t = f_arb(*(q + dq + Sb + sg + th_true))     # true C(q, dq) S and M(q)
        o_0 = f_arb(*(q + dq + zero + zero + th0))      # nominal M0(q)
        Xc = []
        for i in range(n):
            x = o_t[n * n + i] + kv * sum((o_0[i * n + j] * Sb[j] for j in range(n)), arb(0))
            Xc.append(_mag(x))
            X[i] = X[i].max(Xc[i])
            dq_sup[i] = dq_sup[i].max(_mag(dq[i]))
            dd_sup[i] = dd_sup[i].max(_mag(tr[2 * n + i]))
            rev[i] = rev[i] or not (dq[i] > 0 or dq[i] < 0)
        d3v = d3(tc)
        for i in range(n):
            d3_sup[i] = d3_sup[i].max(_mag(d3v[i]))
        states.append((q, dq, [tr[2 * n + i] - kp * E[i] - kv * dE[i] for i in range(n)], Xc,
                       _inv_abs(o_t[:n * n], n, mu_min)))
    # smooth part: per cell |dN/dq|, |dN/ddq|, |M0| -> W_smooth_i <= W0_i + sum_j W1_ij A_j
    W0 = [arb(0)] * n
    W1 = [[arb(0)] * n for _ in range(n)]
    W0q = [arb(0)] * n
    W1q = [[arb(0)] * n for _ in range(n)]
    for cell, (q, dq, a, _x, _p) in enumerate(states):
        qd = [Dual(q[j], {j: arb(1)}, dops) for j in range(n)]
        dqd = [Dual(dq[j], {n + j: arb(1)}, dops) for j in range(n)]
        ins = qd + dqd + dqd + [Dual(z, {}, dops) for z in zero] + [Dual(t_, {}, dops) for t_ in th0]
        out = f_dual(*ins)
        for i in range(n):
            Ni = out[n * n + i] + out[n * n + n + i] + out[n * n + 2 * n + i]
            for j in range(n):    # a[j] as a Dual: never multiply a Dual by a raw ball (see tape.Dual)
                Ni = Ni + out[i * n + j] * Dual(a[j], {}, dops)
            tan = Ni.tan if isinstance(Ni, Dual) else {}
            c0 = arb(0)
            for j in range(n):
                gq, gdq = _mag(tan.get(j, 0)), _mag(tan.get(n + j, 0))
                m0 = out[i * n + j]
                m0 = _mag(m0.val if isinstance(m0, Dual) else m0)
                # Dq = h sup|dq|;  Ddq_j = h (sup|ddq_d| + gamma dE + A_j);
                # Da_j = h (d3 + kp dE + kv (gamma dE + A_j))
                c0 += ha * (gq * dq_sup[j] + gdq * (dd_sup[j] + gam * de_sup[j])
                            + m0 * (d3_sup[j] + kp * de_sup[j] + kv * gam * de_sup[j]))
                W1[i][j] = W1[i][j].max(_mag(ha * (gdq + m0 * kv)))
                if quiet[cell]:
                    W1q[i][j] = W1q[i][j].max(_mag(ha * (gdq + m0 * kv)))
            W0[i] = W0[i].max(_mag(c0))
            if quiet[cell]:
                W0q[i] = W0q[i].max(_mag(c0))
    Wc = [2 * p0[i] if rev[i] else arb(0) for i in range(n)]
    sat = _sat_level(S_b, phi, n)
    const = [arb(float(k[j])) * sat[j] + arb(float(R[j])) + Wc[j] + W0[j] for j in range(n)]
    base = [arb(0)] * n
    P = [[arb(0)] * n for _ in range(n)]
    for _q, _dq, _a, Xc, Pc in states:
        for i in range(n):
            base[i] = base[i].max(_mag(sum((Pc[i][j] * (Xc[j] + const[j]) for j in range(n)), arb(0))))
            for j in range(n):
                P[i][j] = P[i][j].max(Pc[i][j])
    # the same without joint i's own held robust term (for the in-layer band, see band_in)
    base_ex = [arb(0)] * n
    for _q, _dq, _a, Xc, Pc in states:
        for i in range(n):
            tot = arb(0)
            for j in range(n):
                cj = const[j] if j != i else arb(float(R[j])) + Wc[j] + W0[j]
                tot += Pc[i][j] * (Xc[j] + cj)
            base_ex[i] = base_ex[i].max(_mag(tot))
    K = [[_mag(sum((P[i][m] * W1[m][j] for m in range(n)), arb(0))) for j in range(n)] for i in range(n)]
    A = _neumann_solve(base, K)
    ph = None if phi is None else np.broadcast_to(np.asarray(phi, float), (n,))
    band_in = np.full(n, math.inf)
    theta = np.full(n, math.inf)
    if A is not None:
        Ws = [W0[i] + sum((W1[i][j] * A[j] for j in range(n)), arb(0)) for i in range(n)]
        W = np.array([_up(Ws[i] + Wc[i]) for i in range(n)])
        band = np.array([_up(ha * A[i]) for i in range(n)])
        A_f = max(_up(x) for x in A)
        A_list = [_up(x) for x in A]
        for i in range(n):
            if ph is None or not ph[i] > 0:
                continue
            th = _mag(ha * P[i][i] * arb(float(k[i])) / arb(float(ph[i])))
            theta[i] = _up(th)
            if th < 1:
                A_ex = base_ex[i] + sum((K[i][j] * A[j] for j in range(n)), arb(0))
                band_in[i] = _up(ha * A_ex / (1 - th))
    else:
        Ws = [arb(math.inf)] * n
        W = np.full(n, math.inf)
        band = np.full(n, math.inf)
        A_f = math.inf
        A_list = [math.inf] * n
    qd = None if A is None else _quiet_part(states, quiet, W0q, W1q, A, R, k, sat, ha, ph, n)
    Ws_f = np.array([_up(x) if x.is_finite() else math.inf for x in Ws])
    return SampledPerturbation(float(h), W, band, Ws_f,
                               np.array([_up(x) for x in Wc]), A_f, np.array([_up(x) for x in X]),
                               {"cells": cells, "coulomb_may_reverse": rev,
                                "dq_sup": [_up(x) for x in dq_sup], "W0": [_up(x) for x in W0],
                                "W1": [[_up(x) for x in r] for r in W1], "A": A_list,
                                "sat": [_up(x) for x in sat],
                                "Minv_abs": [[_up(x) for x in r] for r in P],
                                "quiet": qd, "windows": _windows(problem, quiet)},
                               band_in, theta)


def _quiet_part(states, quiet, W0q, W1q, A, R, k, sat, ha, ph, n):
    """The perturbation on the quiet cells only (no joint's ``dq`` can vanish on ``[a - 2h, b]``,
    so the held Coulomb sign equals the plant's on ``[a - h, b]``: ``W_coulomb = 0`` there and in
    the drift of S over a sampling interval).  The inter-sample acceleration of the smooth part's
    mean-value bound is the global ``A`` (it covers every time); ``W``, ``band``, ``band_in`` as in
    :func:`sampled_perturbation`.  None when no cell is quiet."""
    if not any(quiet):
        return None
    Ws = [W0q[i] + sum((W1q[i][j] * A[j] for j in range(n)), arb(0)) for i in range(n)]
    base, base_ex, Pd = [arb(0)] * n, [arb(0)] * n, [arb(0)] * n
    for cell, (_q, _dq, _a, Xc, Pc) in enumerate(states):
        if not quiet[cell]:
            continue
        for i in range(n):
            full, ex = arb(0), arb(0)
            for j in range(n):
                cj = arb(float(R[j])) + Ws[j]
                full += Pc[i][j] * (Xc[j] + cj + arb(float(k[j])) * sat[j])
                ex += Pc[i][j] * (Xc[j] + cj + (arb(float(k[j])) * sat[j] if j != i else arb(0)))
            base[i] = base[i].max(_mag(full))
            base_ex[i] = base_ex[i].max(_mag(ex))
            Pd[i] = Pd[i].max(Pc[i][i])
    band_in = []
    for i in range(n):
        bi = math.inf
        if ph is not None and ph[i] > 0:
            th = _mag(ha * Pd[i] * arb(float(k[i])) / arb(float(ph[i])))
            if th < 1:
                bi = _up(ha * base_ex[i] / (1 - th))
        band_in.append(bi)
    return {"W": [_up(x) for x in Ws], "band": [_up(ha * x) for x in base], "band_in": band_in,
            "cells": int(sum(quiet))}


def _windows(problem, quiet) -> list:
    """Maximal runs of non-quiet cells as time intervals ``[start, end]`` (cell edges; a periodic
    trajectory's first and last runs are one window across the period boundary, reported with
    ``end > t1``)."""
    t0, t1 = (float(x) for x in problem.trajectory.t_range)
    m = len(quiet)
    edges = np.linspace(t0, t1, m + 1)
    runs, i = [], 0
    while i < m:
        if quiet[i]:
            i += 1
            continue
        j = i
        while j < m and not quiet[j]:
            j += 1
        runs.append([float(edges[i]), float(edges[j])])
        i = j
    if bool(problem.trajectory.periodic) and len(runs) > 1 and runs[0][0] == t0 and runs[-1][1] == t1:
        first = runs.pop(0)
        runs[-1][1] = t1 + (first[1] - t0)
    return runs
