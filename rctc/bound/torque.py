r"""Rigorous peak actuator torque of the boundary-layer robust CTC law (issue 13).

Units: SI (N m, rad, rad/s, s).

The commanded torque is (DESIGN.md, corrected law with ``sign`` replaced by ``sat(S/phi)``)

    tau = M0(q) (ddq_d - kp e - kv de) + C0(q, dq) dq + G0(q) + F0(dq) - k_i sat(S_i / phi_i),
    q = q_d(t) + e,  dq = dq_d(t) + de,  S = gamma e + de,

with the controller's nominal parameters only (the true parameters do not enter ``tau``; they
enter through the reachable set of ``(e, de)``, here the certified tube).  :func:`peak_torque`
returns, per joint, a rigorous upper bound on ``sup |tau_i|`` over one period (or the horizon) x
the tube ``|e_i| <= E_i, |de_i| <= dE_i`` intersected with ``|S_i| <= S_bound_i``, by branch and
bound over ``(t, e, de)``: on every cell the model's straight-line program
(``model.dynamics``, inputs ``q, dq, v, sgn, theta``) is evaluated in arb (outward rounded) with
``sgn_i`` the sign of the enclosure of ``dq_i`` (``[-1, 1]`` if it contains 0) and ``sat`` of the
enclosure of ``S_i / phi_i`` (the sign set for ``phi_i = 0``); cells are bisected (widest scaled
dimension) while their bound exceeds the best attained value by more than ``rel_gap`` and the cell
budget (a count) lasts.  The lower bound is attained at a cell centre (float evaluation).

Reachability: the tube over-approximates the reachable states, so a point of the tube with
``|tau_i| > tau_max`` proves nothing; a state of the **initial set at t0** is reachable (every
initial state is admissible), so ``|tau_i(t0, e0, de0)| > tau_max`` for some initial corner is a
witness that the limit is reached (``not_certified``).
"""
from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from flint import arb

from rctc.errors import InputError
from rctc.expr import T as T_SYMBOL
from rctc.model.program import ARB, FLOAT, arb_interval, compile_program
from rctc.problem.core import trajectory_symbols

__all__ = ["TorqueBound", "peak_torque", "gravity_at_rest", "check_torque_limit"]


def _up(x: arb) -> float:
    u = float(x.upper())
    return math.nextafter(u, math.inf) if u != 0.0 else 0.0


def _traj_program(problem):
    qd, dqd, ddqd, _ = trajectory_symbols(tuple(problem.trajectory.expressions))
    return compile_program([T_SYMBOL], list(qd) + list(dqd) + list(ddqd))


@dataclass(frozen=True)
class TorqueBound:
    """Per-joint ``upper`` (rigorous) and ``lower`` (attained in the tube) bounds on ``sup |tau_i|``;
    ``reachable`` the largest ``|tau_i|`` at a corner of the initial set at ``t0`` (attained by an
    admissible initial state); ``witness`` per joint ``{t, e, de, tau}`` of ``lower``."""

    upper: np.ndarray
    lower: np.ndarray
    reachable: np.ndarray
    witness: list
    stats: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"upper": self.upper.tolist(), "lower": self.lower.tolist(),
                "reachable": self.reachable.tolist(), "witness": list(self.witness),
                "stats": dict(self.stats)}


class _TauEval:
    def __init__(self, problem, k, phi, S_bound):
        self.p = problem
        self.n = problem.n
        model = problem.manipulator.model
        self.f_dyn_arb = model.dynamics.function(ARB)
        self.f_dyn = model.dynamics.function(FLOAT)
        P = _traj_program(problem)
        self.f_tr_arb, self.f_tr = P.function(ARB), P.function(FLOAT)
        g = problem.gains
        self.kp, self.kv, self.gam = float(g.kp), float(g.kv), float(g.gamma)
        self.k = np.asarray(k, float)
        self.phi = np.asarray(phi, float)
        self.S_bound = np.broadcast_to(np.asarray(S_bound, dtype=float), (self.n,))
        self.theta = [float(x) for x in problem.box.nominal]
        self.theta_arb = [arb(x) for x in self.theta]

    def _sat(self, s, i):
        """Enclosure of sat(s/phi_i) for an arb ball s (sign set for phi = 0)."""
        phi = self.phi[i]
        if phi == 0:
            return arb(1) if s > 0 else (arb(-1) if s < 0 else arb(0, 1))
        x = s / arb(phi)
        # sat is increasing: [sat(lower), sat(upper)], both clamped to [-1, 1] (a ball entirely
        # below -phi gives -1, not a reversed interval reaching down to its lower end)
        a, b = float(x.lower()), float(x.upper())
        if math.isnan(a) or math.isnan(b):
            return arb_interval(-1.0, 1.0)
        lo, hi = min(1.0, max(-1.0, a)), min(1.0, max(-1.0, b))
        return arb_interval(math.nextafter(lo, -2) if lo > -1 else -1.0,
                            math.nextafter(hi, 2) if hi < 1 else 1.0)

    def enclose(self, lo, hi):
        n = self.n
        t = arb_interval(lo[0], hi[0])
        tr = self.f_tr_arb(t)
        e = [arb_interval(lo[1 + i], hi[1 + i]) for i in range(n)]
        de = [arb_interval(lo[1 + n + i], hi[1 + n + i]) for i in range(n)]
        q = [tr[i] + e[i] for i in range(n)]
        dq = [tr[n + i] + de[i] for i in range(n)]
        a = [tr[2 * n + i] - arb(self.kp) * e[i] - arb(self.kv) * de[i] for i in range(n)]
        sg = [arb(1) if x > 0 else (arb(-1) if x < 0 else arb(0, 1)) for x in dq]
        out = self.f_dyn_arb(*(q + dq + dq + sg + self.theta_arb))
        tau = []
        for i in range(n):
            Sb = arb(0, float(self.S_bound[i]))
            x = out[n * n + i] + out[n * n + n + i] + out[n * n + 2 * n + i]
            for j in range(n):
                x = x + out[i * n + j] * a[j]
            s = arb(self.gam) * e[i] + de[i]
            s = s.intersection(Sb) if s.overlaps(Sb) else s
            x = x - arb(self.k[i]) * self._sat(s, i)
            tau.append(x)
        return tau

    def point(self, z):
        n = self.n
        tr = self.f_tr(float(z[0]))
        e, de = z[1:1 + n], z[1 + n:]
        q = [tr[i] + e[i] for i in range(n)]
        dq = [tr[n + i] + de[i] for i in range(n)]
        a = [tr[2 * n + i] - self.kp * e[i] - self.kv * de[i] for i in range(n)]
        sg = [float(np.sign(x)) for x in dq]
        out = self.f_dyn(*(q + dq + dq + sg + self.theta))
        tau = []
        for i in range(n):
            x = out[n * n + i] + out[n * n + n + i] + out[n * n + 2 * n + i]
            x += sum(out[i * n + j] * a[j] for j in range(n))
            s = self.gam * e[i] + de[i]
            sat = float(np.clip(s / self.phi[i], -1, 1)) if self.phi[i] > 0 else float(np.sign(s))
            tau.append(float(x - self.k[i] * sat))
        return np.array(tau)


# long: the per-joint branch and bound and the reachable corners
def peak_torque(problem, e_max, de_max, *, k=None, phi=0.0, S_bound=math.inf, rel_gap: float = 0.01,
                max_cells: int = 4000) -> TorqueBound:
    """Rigorous ``sup |tau_i|`` over time x tube (module docstring).

    Parameters
    ----------
    e_max, de_max : (n,) tube half-widths [rad], [rad/s]
    k, phi : robust gains [N m] and boundary layers [rad/s] (default ``problem.gains.k``, 0)
    S_bound : bound on ``|S_i|`` on the tube (a number, e.g. a bound on ``||S||_2``, or one per
        joint; intersected with ``gamma e_i + de_i``)
    rel_gap, max_cells : stop when ``upper <= (1 + rel_gap) lower`` for every joint or after
        ``max_cells`` cell evaluations (deterministic; the bound is rigorous either way).
    """
    n = problem.n
    k = np.asarray(problem.gains.k_vector(n) if k is None else np.broadcast_to(k, (n,)), float)
    phi = np.broadcast_to(np.asarray(phi, float), (n,))
    Sbv = np.broadcast_to(np.asarray(S_bound, dtype=float), (n,))
    ev = _TauEval(problem, k, phi, np.where(np.isfinite(Sbv), Sbv, 1e300))
    t0, t1 = (float(x) for x in problem.trajectory.t_range)
    E, dE = np.asarray(e_max, float), np.asarray(de_max, float)
    lo0 = np.concatenate([[t0], -E, -dE])
    hi0 = np.concatenate([[t1], E, dE])
    width0 = np.where(hi0 > lo0, hi0 - lo0, 1.0)
    lower = np.zeros(n)
    wit = [None] * n

    def visit(lo, hi):
        z = 0.5 * (lo + hi)
        tau = ev.point(z)
        for i in range(n):
            if abs(tau[i]) > lower[i]:
                lower[i] = abs(tau[i])
                wit[i] = {"t": float(z[0]), "e": z[1:1 + n].tolist(), "de": z[1 + n:].tolist(),
                          "tau": float(tau[i])}
        enc = ev.enclose(lo, hi)
        return np.array([_up(abs(x)) for x in enc])

    upper = np.zeros(n)
    count = 0
    per_obj = max(1, max_cells // n)
    for i in range(n):                  # one branch and bound per joint (a heap on its own bound)
        u0 = visit(lo0, hi0)
        count += 1
        heap = [(-u0[i], count, lo0, hi0)]
        used = 1
        while used < per_obj and -heap[0][0] > (1 + rel_gap) * lower[i]:
            _, _, lo, hi = heapq.heappop(heap)
            d = int(np.argmax((hi - lo) / width0))
            mid = 0.5 * (lo[d] + hi[d])
            for a, b in ((lo[d], mid), (mid, hi[d])):
                l2, h2 = lo.copy(), hi.copy()
                l2[d], h2[d] = a, b
                u2 = visit(l2, h2)
                count += 1
                used += 1
                heapq.heappush(heap, (-u2[i], count, l2, h2))
        upper[i] = -heap[0][0]
    # reachable: corners of the initial set at t0
    e0, de0 = np.abs(np.asarray(problem.e0, float)), np.abs(np.asarray(problem.de0, float))
    reach = np.zeros(n)
    signs = [(-1.0, 1.0)] * (2 * n)
    corners = itertools.product(*signs) if 2 * n <= 12 else [np.ones(2 * n), -np.ones(2 * n)]
    for sg in corners:
        sg = np.asarray(sg)
        z = np.concatenate([[t0], sg[:n] * e0, sg[n:] * de0])
        reach = np.maximum(reach, np.abs(ev.point(z)))
    return TorqueBound(upper, lower, reach, wit, {"cells": count, "rel_gap": rel_gap,
                                                  "max_cells": max_cells})


def gravity_at_rest(problem, samples: int = 1001) -> np.ndarray:
    """``max_t |G0_i(q_d(t))|`` (float, on ``samples`` points of ``t_range``): the nominal torque
    needed to hold the desired configurations at rest [N m]."""
    n = problem.n
    model = problem.manipulator.model
    f = model.dynamics.function(FLOAT)
    theta = [float(x) for x in problem.box.nominal]
    t0, t1 = problem.trajectory.t_range
    ts = np.linspace(t0, t1, samples)
    qd = problem.trajectory.q_d(ts)
    out = np.zeros(n)
    z = [0.0] * n
    for q in qd:
        r = f(*(list(map(float, q)) + z + z + z + theta))
        out = np.maximum(out, np.abs(np.array([float(r[n * n + n + i]) for i in range(n)])))
    return out


def check_torque_limit(problem, tau_max, *, field_name: str = "controller.torque_limit") -> np.ndarray:
    """Validate ``tau_max`` (> 0 per joint and above the gravity torque at rest) -> (n,) array.

    Raises
    ------
    InputError
        ``field_name`` with the joint and the gravity torque it must exceed.
    """
    n = problem.n
    try:
        tm = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InputError(field_name, f"a number or {n} numbers > 0 [N m]", tau_max) from None
    if not np.all(np.isfinite(tm)) or np.any(tm <= 0):
        raise InputError(field_name, f"a number or {n} numbers > 0 [N m]", tau_max)
    g = gravity_at_rest(problem)
    for i in range(n):
        if tm[i] < g[i]:
            raise InputError(f"{field_name}[{i}]" if np.ndim(tau_max) else field_name,
                             f"at least the nominal gravity torque at rest of joint {i + 1} on the "
                             f"desired path, {g[i]:.6g} N m", float(tm[i]),
                             "the actuator cannot hold the arm; no controller can be certified")
    return tm

