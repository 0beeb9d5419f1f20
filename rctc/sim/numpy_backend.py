"""NumPy back end of the simulator: the algorithm of the C kernel, vectorised over the batch.

Same fixed-step RK4 in error coordinates ``x = (e, de)``, same metrics (:data:`METRICS` of
:mod:`rctc.sim.kernel_source`, same order), same sampled-and-held (``zoh``) or per-stage control
update as the generated C (:mod:`rctc.sim.kernels`); the two agree to round-off
(``tests/test_simulate.py``).  Used when no C compiler works or when ``backend="numpy"``.
Units: SI (rad, rad/s, N m, s).
"""
from __future__ import annotations

import numpy as np

from rctc.sim.controllers import NominalModel
from rctc.sim.expressions import DynamicsExpressions, solve_batched
from rctc.sim.kernel_source import N_METRICS

__all__ = ["nominal_model", "simulate_numpy"]


def nominal_model(ex: DynamicsExpressions, theta0: np.ndarray) -> NominalModel:
    """The controller's model ``M0(q), h0(q, dq) = C0 dq + G0 + F0, G0(q)`` at ``theta0``."""
    fns = ex.numpy_functions

    def M0(q):
        return fns.Mh(q, np.zeros_like(q), theta0)[0]

    def h0(q, dq):
        return fns.Mh(q, dq, theta0)[1]

    def G0(q):
        return fns.Mh(q, np.zeros_like(q), theta0)[1]

    return NominalModel(M0, h0, G0)


class _BatchLoop:
    """Plant, controller and mismatch of one batch, as functions of the error state ``x (B, 2n)``
    and the desired-trajectory row ``d = (q_d, dq_d, ddq_d)`` at one stage time."""

    def __init__(self, plant, nominal, controller, theta, th0):
        self.n = plant.n
        self.pf = plant.numpy_functions
        self.nf = nominal.numpy_functions
        self.nm = nominal_model(nominal, th0)
        self.controller = controller
        self.theta = theta
        self.th0b = th0[None, :]
        self.gam = controller.gamma_vector(self.n)

    def _q(self, x, d):
        n = self.n
        return d[:n] + x[:, :n], d[n:2 * n] + x[:, n:]

    def rho0(self, x, d):
        """Mismatch without ``tau_d`` (DESIGN.md): ``M ddq_r + C dq_r + F + G - (M0 ddq_d + h0)``."""
        n, gam, theta = self.n, self.gam, self.theta
        e, de = x[:, :n], x[:, n:]
        q, dq = self._q(x, d)
        M, h = self.pf.Mh(q, dq, theta)
        M0, h0 = self.nf.Mh(q, dq, self.th0b)
        dqr = d[n:2 * n] - gam * e
        ddqr = d[2 * n:] - gam * de
        Cr = self.pf.Cv(q, dq, dqr, theta)
        Cd = self.pf.Cv(q, dq, dq, theta)
        return (np.einsum("bij,bj->bi", M, ddqr) + Cr + (h - Cd) - h0
                - np.einsum("bij,j->bi", M0, d[2 * n:]))

    def ctrl(self, x, d):
        n = self.n
        q, dq = self._q(x, d)
        return self.controller.torque(x[:, :n], x[:, n:], q, dq, d[2 * n:], self.nm)

    def deriv(self, x, d, tau, taud):
        n = self.n
        q, dq = self._q(x, d)
        M, h = self.pf.Mh(q, dq, self.theta)
        ddq = solve_batched(M, tau - h - taud)
        return np.concatenate([x[:, n:], ddq - d[2 * n:]], axis=1)

    def rk4(self, x, k, des, stage_dist, tau, taud, dt, zoh):
        """One RK4 step from sample ``k``; ``stage_dist = (tau_d at t + dt/2, at t + dt)``."""
        d0, dh, d1 = des[2 * k], des[2 * k + 1], des[2 * k + 2]
        tdh, td1 = stage_dist
        k1 = self.deriv(x, d0, tau, taud)
        xs = x + 0.5 * dt * k1
        k2 = self.deriv(xs, dh, tau if zoh else self.ctrl(xs, dh), tdh)
        xs = x + 0.5 * dt * k2
        k3 = self.deriv(xs, dh, tau if zoh else self.ctrl(xs, dh), tdh)
        xs = x + dt * k3
        k4 = self.deriv(xs, d1, tau if zoh else self.ctrl(xs, d1), td1)
        return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _sample_disturbance(dist_mode, dist_arr, rho, k, B, n):
    """``tau_d`` at sample ``k``: worst case ``d sign(rho0)`` (mode 2), tabulated (1), none (0)."""
    if dist_mode == 2:
        return dist_arr * np.sign(rho)
    if dist_mode == 1:
        return np.broadcast_to(dist_arr[2 * k], (B, n))
    return np.zeros((B, n))


def _update_metrics(met, k, t, dt, alive, x, tau, rho, S, prev, s_tol, tail_idx):
    """Accumulate the metrics of sample ``k`` (order of :data:`METRICS`) for the live runs;
    returns the new ``prev = (|e|, S, tau)`` for the trapezoidal sums and switch counts."""
    n = x.shape[1] // 2
    ae, ade = np.abs(x[:, :n]), np.abs(x[:, n:])
    aS = np.abs(S)
    a = alive[:, None]
    if k > 0:
        ae_prev, S_prev, tau_prev = prev
        met[:, 0] += np.where(a, 0.5 * dt * (ae + ae_prev), 0)
        met[:, 1] += np.where(a, 0.5 * dt * (ae ** 2 + ae_prev ** 2), 0)
        met[:, 2] += np.where(a, 0.5 * dt * (t * ae + (t - dt) * ae_prev), 0)
        met[:, 8] += np.where(a, np.abs(tau - tau_prev), 0)
        met[:, 9] += np.where(a & (S * S_prev < 0), 1.0, 0)
    for j, val in ((3, ae), (4, ade), (5, aS), (10, np.abs(tau)), (11, np.abs(rho))):
        met[:, j] = np.where(a, np.maximum(met[:, j], val), met[:, j])
    if k >= tail_idx:
        met[:, 6] = np.where(a, np.maximum(met[:, 6], aS), met[:, 6])
    met[:, 7] = np.where(a & (aS > s_tol), t, met[:, 7])
    return ae, S, tau


def simulate_numpy(plant, nominal, controller, theta, th0, des, dist_mode, dist_arr, x0, s_tol,
                   tail_idx, abort, dt, t0, n_steps, zoh, record_every, n_rec, hold=None):
    """Run the batch (``hold``: with ``zoh``, the control is recomputed every ``hold`` steps and
    held in between -- a sample period of ``hold * dt``; default 1); returns
    ``(met (B, N_METRICS, n), x_final (B, 2n), status (B,), rec)`` with ``status[b]`` = 0 or the
    step at which run ``b`` diverged, ``rec = [e, de, tau, rho]`` recordings (``(n_rec, B, n)``
    each, or None)."""
    B, n = x0.shape[0], x0.shape[1] // 2
    loop = _BatchLoop(plant, nominal, controller, theta, th0)
    met = np.zeros((B, N_METRICS, n))
    met[:, 7, :] = -1.0
    rec = [np.zeros((n_rec, B, n)) for _ in range(4)] if record_every > 0 else [None] * 4
    x = x0.copy()
    status = np.zeros(B, dtype=np.int32)
    alive = np.ones(B, dtype=bool)
    prev = None
    for k in range(n_steps + 1):
        d0 = des[2 * k]
        t = t0 + k * dt
        rho = loop.rho0(x, d0)
        taud = _sample_disturbance(dist_mode, dist_arr, rho, k, B, n)
        rho = rho + taud
        if not zoh or k % max(int(hold or 1), 1) == 0:
            tau = loop.ctrl(x, d0)
        S = loop.gam * x[:, :n] + x[:, n:]
        prev = _update_metrics(met, k, t, dt, alive, x, tau, rho, S, prev, s_tol, tail_idx)
        if record_every > 0 and k % record_every == 0 and k // record_every < n_rec:
            r = k // record_every
            rec[0][r], rec[1][r], rec[2][r], rec[3][r] = x[:, :n], x[:, n:], tau, rho
        if k == n_steps:
            break
        if dist_mode == 1:
            stage_dist = (np.broadcast_to(dist_arr[2 * k + 1], (B, n)),
                          np.broadcast_to(dist_arr[2 * k + 2], (B, n)))
        else:
            stage_dist = (taud, taud)
        xn = loop.rk4(x, k, des, stage_dist, tau, taud, dt, zoh)
        bad = alive & ~np.all(np.isfinite(xn) & (np.abs(xn) <= abort), axis=1)
        status[bad] = k + 1
        alive &= ~bad
        x = np.where(alive[:, None], xn, x)
    return met, x, status, rec
