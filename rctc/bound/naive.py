"""Plain interval evaluation of the mismatch ``rho``: the baseline rctc's bound is compared with.

``plain_interval_bound`` is what one gets by running the model's dynamics program (a spatial RNEA /
CRBA for URDF arms, the Euler–Lagrange program for planar arms) in interval arithmetic with *every*
input an interval at once — the parameter box, the time cell, the error tube and the Coulomb sign —
and subtracting the nominal side::

    rho = [M ddq_r + C(q, dq) dq_r + G + F](theta in box) - [M ddq_d + C(q, dq) dq + G + F](theta0),

``q = q_d(T) + E``, ``dq = dq_d(T) + dE``, ``dq_r = dq_d(T) - gamma E``, ``ddq_r = ddq_d(T) - gamma dE``
(``E``, ``dE`` the tube's intervals), ``sgn_i`` = ``+-1`` where the enclosure of ``dq_i`` has one
sign, ``[-1, 1]`` otherwise (on each side separately: plain interval arithmetic does not know that
plant and controller share the sign).  No affine treatment of the inertial/friction parameters, no
mean-value form, no branch and bound: the only splitting is of ``t`` into ``t_cells`` equal cells.
The result is a rigorous upper bound of ``sup |rho_i| + d_i`` (python-flint ``arb``, outward
rounded; the trajectory and its derivatives enclosed by their natural interval extensions), but
usually a very loose one: it is the "obvious alternative" of the benchmark
``analysis/bench_scaling.py``, not part of any certificate.
"""
from __future__ import annotations

import numpy as np
from flint import arb

from rctc.bound.engine import compute_tube
from rctc.errors import InputError, NumericalError
from rctc.model.program import ARB, arb_interval, compile_program

__all__ = ["plain_interval_bound"]


def _up(x) -> float:
    return float(np.nextafter(float(x.upper()), np.inf))


def _theta_enclosure(box) -> list:
    """arb enclosures of the full parameter vector over the box (ties applied: factor * source)."""
    names = list(box.names)
    unc = {nm: (float(lo), float(hi)) for nm, lo, hi in zip(box.uncertain_names, box.lo, box.hi,
                                                             strict=True)}
    nom = {nm: float(x) for nm, x in zip(names, box.nominal, strict=True)}

    def value(nm, depth=0):
        if depth > len(names):
            raise InputError("box.ties", "ties without cycles", nm)
        if nm in unc:
            return arb_interval(*unc[nm])
        if nm in box.ties:
            src, factor = box.ties[nm]
            return arb(float(factor)) * value(src, depth + 1)
        return arb(nom[nm])

    return [value(nm) for nm in names]


def _sign(x):
    if x > 0:
        return arb(1)
    if x < 0:
        return arb(-1)
    return arb(0, 1)


def plain_interval_bound(problem, *, t_cells: int = 1, inertia=None) -> np.ndarray:
    """Per-joint rigorous (loose) upper bound of ``sup |rho_i| + d_i`` by plain interval evaluation
    of ``model.dynamics`` over box x time x tube (module docstring), ``t`` split into ``t_cells``
    equal cells and nothing else split.

    Parameters
    ----------
    problem : Problem
    t_cells : int
        Number of equal time cells (>= 1); the maximum over the cells is returned.
    inertia : (mu_min, mu_max), optional
        For the tube when the initial error set is not zero (as :func:`rctc.bound.compute_tube`).
    """
    if isinstance(t_cells, bool) or not isinstance(t_cells, (int, np.integer)) or not 1 <= t_cells <= 10**6:
        raise InputError("t_cells", "an integer in [1, 1000000]", t_cells)
    model = problem.manipulator.model
    n = problem.n
    tube = compute_tube(problem, inertia)
    gam = arb(float(problem.gains.gamma))
    E = [arb(0, float(x)) for x in tube.e_max]
    dE = [arb(0, float(x)) for x in tube.de_max]
    d = [arb(float(x)) for x in np.broadcast_to(problem.disturbance_bound, (n,))]
    th = _theta_enclosure(problem.box)
    th0 = [arb(float(x)) for x in problem.box.nominal]
    qs, dqs, ddqs = problem.trajectory.sym
    traj = compile_program([problem.trajectory.t], [*qs, *dqs, *ddqs])
    t0, t1 = (float(x) for x in problem.trajectory.t_range)
    edges = np.linspace(t0, t1, int(t_cells) + 1)
    edges[0], edges[-1] = t0, t1
    best = np.zeros(n)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        tv = [arb(x) for x in traj.run(ARB, [arb_interval(float(a), float(b))])]
        qd, dqd, ddqd = tv[:n], tv[n:2 * n], tv[2 * n:]
        q = [qd[i] + E[i] for i in range(n)]
        dq = [dqd[i] + dE[i] for i in range(n)]
        dqr = [dqd[i] - gam * E[i] for i in range(n)]
        ddqr = [ddqd[i] - gam * dE[i] for i in range(n)]
        sg = [_sign(x) for x in dq]
        M, Cv, G, F = model.evaluate(q, dq, dqr, th, sign=sg, backend=ARB)
        M0, Cv0, G0, F0 = model.evaluate(q, dq, dq, th0, sign=sg, backend=ARB)
        for i in range(n):
            true = arb(Cv[i]) + arb(G[i]) + arb(F[i])
            nom = arb(Cv0[i]) + arb(G0[i]) + arb(F0[i])
            for j in range(n):
                true += arb(M[i][j]) * ddqr[j]
                nom += arb(M0[i][j]) * ddqd[j]
            r = abs(true - nom) + d[i]
            if not r.is_finite():
                raise NumericalError(f"plain_interval_bound: joint {i + 1}: non-finite enclosure on "
                                     f"t in [{a:g}, {b:g}]")
            best[i] = max(best[i], _up(r))
    return best
