"""Fast batched closed-loop simulation of robust computed-torque control (issue 6).

The plant is the true model ``M(q) ddq + C(q,dq) dq + F(dq) + G(q) + tau_d = tau`` (paper eq. 1)
with any parameter set ``theta_true`` from the box; the controller
(:mod:`rctc.sim.controllers`) uses the nominal model ``theta_nominal`` (default ``box.nominal``).
Units: SI (rad, rad/s, N m, s).

Integration
-----------
Fixed-step classical Runge-Kutta 4, batched over ``B`` parameter sets, integrated in **error
coordinates** ``x = (e, de)`` with ``q = q_d(t) + e`` (so a perfect-model CTC keeps ``e`` at
round-off instead of at the truncation error of integrating ``q``).  The desired trajectory and an
exogenous disturbance are evaluated at the stage times ``t_n, t_n + dt/2, t_n + dt``.

How the discontinuous term is evaluated (``control_update``):

* ``"zoh"`` (default) -- the control torque is computed at the sample instant ``t_n`` from the
  sampled state and held constant over ``[t_n, t_n + dt)``: a sampled-data controller with
  period ``dt``, which is what a digital controller does.  RK4 then integrates a plant that is
  smooth inside each step (except for the plant's own Coulomb friction), ``sign(S)`` is evaluated
  exactly once per step and every stage sees the same branch.  In sliding, ``S`` chatters in a
  band ``O(dt)`` (see :func:`default_s_tolerance`).
* ``"stage"`` -- the control law is re-evaluated at every RK4 stage (the continuous-time law).
  This is the right choice for smooth laws (CTC, boundary layer, PD+G): RK4 keeps its 4th order
  (measured in ``tests/test_simulate.py``).  With ``sign(S)`` the stages may see different
  branches and the order drops to 1 near the surface; results are still consistent.

The worst-case disturbance ``tau_d,i = d_i sign(rho0_i)`` (:meth:`Disturbance.worst_case`) is
sampled and held the same way in both modes.

Backends
--------
``backend="c"``: C code generated once per model structure from the symbolic model
(``sympy.cse`` of ``M`` and ``C dq + G + F`` with sin/cos of sums of joint angles expanded, so that
one ``sincos`` per joint serves plant, nominal model and ``rho``; closed-form 2x2 solve or a small
LU), compiled with the system C compiler (``$CC``, else ``gcc``, else ``cc``; ``-O3 -march=native``)
into a per-user cache directory and called through ``ctypes``.  The cache is a trust boundary (its
``.so`` files are executed): ``$RCTC_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/rctc/kernels``, else
``~/.cache/rctc/kernels``, created with mode 0700 and used only if it is a real directory owned by
the current user and not group/world-writable (else a private ``mkdtemp`` directory, with a
:class:`KernelCacheWarning`).  File names carry the SHA-256 of the generated C source and of the
compiler command line; a kernel is compiled into a temporary file and moved into place with
``os.replace``; the SHA-256 of the built ``.so`` is recorded in ``<name>.so.sha256`` and re-checked
(with the file's owner and mode) before every load -- a mismatch is rebuilt with a warning.  The
verified bytes are loaded from a fresh private copy, so what runs is what was hashed.  The whole
time loop, the metrics and ``rho`` run in C.  Default ``kernel="lanes"``: blocks of 8 samples
advance together in structure-of-arrays layout, which the compiler vectorises (SIMD across the
batch); blocks run in parallel with OpenMP.  Inside a step, sin/cos at the RK4 stages come from the
addition theorem around the sample instant (Taylor series of the small increment, exact to
round-off); ``kernel="scalar"`` is the one-sample-at-a-time reference.  ``backend="numpy"``: the same
algorithm vectorised over the batch with NumPy (lambdified fused expressions, closed-form 2x2
solve).  ``backend="auto"`` uses C when a compiler works, else NumPy with one
:class:`KernelUnavailableWarning` per process (the reason, and that NumPy is 40-80x slower);
``SimulationResult.backend`` records which ran (``"c-lanes"``, ``"c"`` or ``"numpy"``).  Both give
the same numbers to round-off (tested).

Metrics (per sample and joint, from the sampled instants ``t_n``; integrals by the trapezoidal
rule): IAE (paper eq. 36), ISE, ITAE, max|e|, max|de|, max|S|, max|S| on ``t >= tail_start``,
reaching time of ``S`` (time after which ``|S_i| <= s_tol_i`` until the end), total variation of
``tau`` and number of sign switches of ``S`` (chattering), peak ``|tau|``, and ``max|rho|`` with
the complete mismatch of DESIGN.md::

    rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)

References
----------
Ahmed, Mary, Jasim, eqs. (1), (8), (11)-(15), (26), (36).  DESIGN.md (conventions, closed loop).
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import hashlib
import json
import os
import platform
import shlex
import shutil
import stat
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import sympy as sp

from rctc.sim.controllers import (
    ComputedTorque, NominalModel, PDGravity, RobustComputedTorque, controller_from_gains,
)
from rctc.errors import InputError, NumericalError

__all__ = [
    "DynamicsExpressions",
    "Disturbance",
    "SimulationResult",
    "MinimalKResult",
    "simulate",
    "minimal_k_empirical",
    "rho_along",
    "rho_on_trajectory",
    "default_s_tolerance",
    "kernel_info",
    "kernel_cache_name",
    "KernelUnavailableWarning",
    "KernelCacheWarning",
]

_N_MET = 12
_LANES = 8  # samples advanced together by the lane-vectorised kernel
_MET = ("iae", "ise", "itae", "max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail",
        "last_exceed", "tv_tau", "sign_switches", "peak_tau", "max_abs_rho")


# ----------------------------------------------------------------------------------------------
# Model expressions (plant / nominal)
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DynamicsExpressions:
    """Symbolic ``M, C, G, F`` in ``(q, dq, theta)`` used to generate the simulator kernel.

    Built from a :class:`rctc.model.Manipulator` (:meth:`from_manipulator`) or by hand (e.g. the
    paper's printed eq. 37, see :func:`rctc.papers.ahmed_robust_ctc.reproduce.printed_model`).  ``theta`` must be the
    same ordered parameter symbols for plant and nominal model.
    """

    q: tuple
    dq: tuple
    theta: tuple
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    F: sp.Matrix
    name: str = "derived"

    @classmethod
    def from_manipulator(cls, manipulator) -> "DynamicsExpressions":
        sd = manipulator.symbolic
        return _from_symbolic(sd)

    @property
    def n(self) -> int:
        return len(self.q)

    @functools.cached_property
    def key(self) -> str:
        txt = sp.srepr((self.q, self.dq, self.theta, self.M, self.C, self.G, self.F))
        return hashlib.sha256(txt.encode()).hexdigest()[:16]

    @functools.cached_property
    def numpy_functions(self) -> "_NumpyModel":
        return _NumpyModel(self)


@functools.lru_cache(maxsize=None)
def _from_symbolic(sd) -> DynamicsExpressions:
    return DynamicsExpressions(tuple(sd.q), tuple(sd.dq), tuple(sd.theta), sd.M, sd.C, sd.G, sd.F,
                               "derived")


class _NumpyModel:
    """Lambdified fused expressions, batched over leading axes of ``q, dq, v (..., n)``."""

    def __init__(self, ex: DynamicsExpressions):
        n = ex.n
        self.n = n
        vs = sp.symbols(f"_v1:{n + 1}", real=True)
        dqv = sp.Matrix(ex.dq)
        h = ex.C * dqv + ex.G + ex.F
        Cv = ex.C * sp.Matrix(vs)
        args = list(ex.q) + list(ex.dq) + list(ex.theta)
        self._Mh = sp.lambdify(args, list(ex.M) + list(h), modules="numpy", cse=True)
        self._Cv = sp.lambdify(args + list(vs), list(Cv), modules="numpy", cse=True)

    @staticmethod
    def _cols(x):
        return [x[..., i] for i in range(x.shape[-1])]

    def Mh(self, q, dq, theta):
        """``M (..., n, n)`` and ``h = C dq + G + F (..., n)``."""
        n = self.n
        vals = self._Mh(*self._cols(q), *self._cols(dq), *self._cols(theta))
        shape = np.broadcast_shapes(q.shape[:-1], dq.shape[:-1], theta.shape[:-1])
        vals = [np.broadcast_to(np.asarray(v, dtype=float), shape) for v in vals]
        M = np.stack(vals[:n * n], -1).reshape(shape + (n, n))
        h = np.stack(vals[n * n:], -1)
        return M, h

    def Cv(self, q, dq, v, theta):
        vals = self._Cv(*self._cols(q), *self._cols(dq), *self._cols(theta), *self._cols(v))
        shape = np.broadcast_shapes(q.shape[:-1], dq.shape[:-1], v.shape[:-1], theta.shape[:-1])
        return np.stack([np.broadcast_to(np.asarray(x, dtype=float), shape) for x in vals], -1)


def _solve(M, b):
    """Batched ``M^{-1} b``; closed form for n = 2."""
    if M.shape[-1] == 2:
        a, bb, c, d = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
        det = a * d - bb * c
        return np.stack([(d * b[..., 0] - bb * b[..., 1]) / det,
                         (a * b[..., 1] - c * b[..., 0]) / det], -1)
    return np.linalg.solve(M, b[..., None])[..., 0]


# ----------------------------------------------------------------------------------------------
# Disturbance
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Disturbance:
    """External disturbance ``tau_d(t)`` (N m), entering as in eq. (1): ``... + tau_d = tau``.

    Use the constructors: :meth:`paper`, :meth:`function`, :meth:`constant`, :meth:`worst_case`.
    """

    kind: str  # "function" | "worst_case"
    func: Callable | None = None
    amplitude: np.ndarray | None = None
    description: str = ""

    @classmethod
    def paper(cls, start: float = 3.0, amplitude: float = 1.0, n: int = 2, *,
              shifted: bool = False) -> "Disturbance":
        """The paper's ``sin t`` on every joint, switched on at ``t = start`` (Section 5).

        ``shifted=False``: ``tau_d = a sin(t) H(t - start)``; ``shifted=True``:
        ``a sin(t - start) H(t - start)`` (a sine source started at ``start``).
        """
        s, a = float(start), float(amplitude)

        def f(t):
            t = np.asarray(t, dtype=float)
            arg = t - s if shifted else t
            v = np.where(t >= s, a * np.sin(arg), 0.0)
            return np.repeat(v[..., None], n, axis=-1)

        desc = f"{a:g}*sin(t{'-' + format(s, 'g') if shifted else ''}) for t >= {s:g} s"
        return cls("function", f, None, desc)

    @classmethod
    def function(cls, func: Callable, description: str = "") -> "Disturbance":
        """Any ``func(t (m,)) -> (m, n)`` (same for every sample of the batch)."""
        return cls("function", func, None, description or "custom")

    @classmethod
    def constant(cls, values) -> "Disturbance":
        v = np.asarray(values, dtype=float)
        return cls("function", lambda t: np.broadcast_to(v, np.shape(t) + v.shape).copy(), None,
                   f"constant {v.tolist()}")

    @classmethod
    def worst_case(cls, bound) -> "Disturbance":
        """Adversarial ``tau_d,i = d_i sign(rho0_i)`` (``rho0`` = mismatch without ``tau_d``),
        sampled and held over each step: it attains ``sup|rho_i| = sup|rho0_i| + d_i``."""
        d = np.abs(np.asarray(bound, dtype=float))
        return cls("worst_case", None, d, f"worst case |tau_d,i| <= {d.tolist()}")


# ----------------------------------------------------------------------------------------------
# C kernel
# ----------------------------------------------------------------------------------------------
_C_TEMPLATE = r"""
#define _GNU_SOURCE
#include <math.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#define N {n}
#define NP {p}
#define NMET {nmet}

static inline double sgn_(double x) {{ return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }}

/* sin and cos of every joint angle, computed once per state and shared by all model terms */
static inline void trig_(const double *q, double *s, double *c) {{
    for (int i = 0; i < N; ++i) sincos(q[i], s + i, c + i);
}}

/* sin, cos of q = qr + d from those of the reference angle qr (the sample instant of the RK4
   step) by the addition theorem; for |d| < 0.05 sin d, cos d come from their Taylor series
   (truncation < 0.05^9/9! ~ 5e-18, below round-off), otherwise from libm. */
static inline void trig_from_(const double *q, const double *qr, const double *sr,
                              const double *cr, double *s, double *c) {{
    for (int i = 0; i < N; ++i) {{
        double d = q[i] - qr[i], sd, cd;
        if (fabs(d) < 0.05) {{
            double d2 = d * d;
            sd = d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0
                      + d2 * (1.0 / 362880.0)))));
            cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
        }} else sincos(d, &sd, &cd);
        s[i] = sr[i] * cd + cr[i] * sd;
        c[i] = cr[i] * cd - sr[i] * sd;
    }}
}}

{functions}

static void solve_(double *A, double *b) {{
#if N == 2
    double idet = 1.0 / (A[0] * A[3] - A[1] * A[2]);
    double x0 = (A[3] * b[0] - A[1] * b[1]) * idet;
    b[1] = (A[0] * b[1] - A[2] * b[0]) * idet;
    b[0] = x0;
#else
    /* in-place Gaussian elimination with partial pivoting, A (N x N) row-major */
    for (int c = 0; c < N; ++c) {{
        int piv = c; double best = fabs(A[c * N + c]);
        for (int r = c + 1; r < N; ++r) if (fabs(A[r * N + c]) > best) {{ best = fabs(A[r * N + c]); piv = r; }}
        if (piv != c) {{
            for (int k = 0; k < N; ++k) {{ double t = A[c * N + k]; A[c * N + k] = A[piv * N + k]; A[piv * N + k] = t; }}
            double t = b[c]; b[c] = b[piv]; b[piv] = t;
        }}
        for (int r = c + 1; r < N; ++r) {{
            double f = A[r * N + c] / A[c * N + c];
            for (int k = c; k < N; ++k) A[r * N + k] -= f * A[c * N + k];
            b[r] -= f * b[c];
        }}
    }}
    for (int r = N - 1; r >= 0; --r) {{
        double s = b[r];
        for (int k = r + 1; k < N; ++k) s -= A[r * N + k] * b[k];
        b[r] = s / A[r * N + r];
    }}
#endif
}}

/* controller torque; cp = [kp(N), kv(N), k(N), gamma(N), switch_sign, phi];
   M0, h0 = nominal model at (q, dq) (sn, cn = sin, cos of q) */
static void control_(int kind, const double *cp, const double *th0, const double *e,
                     const double *de, const double *sn, const double *cn, const double *ddqd,
                     const double *M0, const double *h0, double *tau) {{
    const double *kp = cp, *kv = cp + N, *kk = cp + 2 * N, *gam = cp + 3 * N;
    const double ssign = cp[4 * N], phi = cp[4 * N + 1];
    if (kind == 3) {{
        double z[N], Mz[N * N], G0[N]; for (int i = 0; i < N; ++i) z[i] = 0.0;
        nom_Mh(sn, cn, z, th0, Mz, G0);  /* h0 at dq = 0 is G0 */
        for (int i = 0; i < N; ++i) tau[i] = -kp[i] * e[i] - kv[i] * de[i] + G0[i];
        return;
    }}
    double a[N];
    for (int i = 0; i < N; ++i) a[i] = ddqd[i] - kp[i] * e[i] - kv[i] * de[i];
    for (int i = 0; i < N; ++i) {{
        double s = h0[i];
        for (int j = 0; j < N; ++j) s += M0[i * N + j] * a[j];
        tau[i] = s;
    }}
    if (kind == 1) {{
        for (int i = 0; i < N; ++i) tau[i] += ssign * kk[i] * sgn_(gam[i] * e[i] + de[i]);
    }} else if (kind == 2) {{
        for (int i = 0; i < N; ++i) {{
            double s = (gam[i] * e[i] + de[i]) / phi;
            s = s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s);
            tau[i] += ssign * kk[i] * s;
        }}
    }}
}}

/* x = (e, de); des = (qd, dqd, ddqd) at the stage time; tau given (zoh) or computed (stage) */
static void deriv_(int zoh, int kind, const double *cp, const double *th, const double *th0,
                   const double *x, const double *des, double *tau, const double *taud,
                   const double *qr, const double *sr, const double *cr, double *dx) {{
    double q[N], dq[N], sn[N], cn[N], M[N * N], h[N], b[N];
    for (int i = 0; i < N; ++i) {{ q[i] = des[i] + x[i]; dq[i] = des[N + i] + x[N + i]; }}
    if (qr) trig_from_(q, qr, sr, cr, sn, cn); else trig_(q, sn, cn);
    if (!zoh) {{
        double M0[N * N], h0[N];
        nom_Mh(sn, cn, dq, th0, M0, h0);
        control_(kind, cp, th0, x, x + N, sn, cn, des + 2 * N, M0, h0, tau);
    }}
    plant_Mh(sn, cn, dq, th, M, h);
    for (int i = 0; i < N; ++i) b[i] = tau[i] - h[i] - taud[i];
    solve_(M, b);
    for (int i = 0; i < N; ++i) {{ dx[i] = x[N + i]; dx[N + i] = b[i] - des[2 * N + i]; }}
}}

/* at a sample instant: control torque, plant M and h (reused by the first RK4 stage) and,
   if wanted, rho without tau_d (DESIGN.md), using C dq_r = C dq + C (dq_r - dq) */
static void sample_(int kind, const double *cp, const double *th, const double *th0,
                    const double *x, const double *des, int want_rho, double *tau, double *rho,
                    double *q, double *sn, double *cn, double *M, double *h) {{
    const double *gam = cp + 3 * N;
    const double *dqd = des + N, *ddqd = des + 2 * N;
    double dq[N], M0[N * N], h0[N];
    for (int i = 0; i < N; ++i) {{ q[i] = des[i] + x[i]; dq[i] = dqd[i] + x[N + i]; }}
    trig_(q, sn, cn);
    nom_Mh(sn, cn, dq, th0, M0, h0);
    control_(kind, cp, th0, x, x + N, sn, cn, ddqd, M0, h0, tau);
    plant_Mh(sn, cn, dq, th, M, h);
    if (!want_rho) {{ for (int i = 0; i < N; ++i) rho[i] = 0.0; return; }}
    double w[N], ddqr[N], Cw[N];
    for (int i = 0; i < N; ++i) {{ w[i] = -gam[i] * x[i] - x[N + i]; ddqr[i] = ddqd[i] - gam[i] * x[N + i]; }}
    plant_Cv(sn, cn, dq, w, th, Cw);
    for (int i = 0; i < N; ++i) {{
        double s = h[i] + Cw[i] - h0[i];
        for (int j = 0; j < N; ++j) s += M[i * N + j] * ddqr[j] - M0[i * N + j] * ddqd[j];
        rho[i] = s;
    }}
}}

/* first RK4 stage from the plant terms computed at the sample */
static void deriv0_(const double *x, const double *des, const double *M_, const double *h,
                    const double *tau, const double *taud, double *dx) {{
    double M[N * N], b[N];
    for (int i = 0; i < N * N; ++i) M[i] = M_[i];
    for (int i = 0; i < N; ++i) b[i] = tau[i] - h[i] - taud[i];
    solve_(M, b);
    for (int i = 0; i < N; ++i) {{ dx[i] = x[N + i]; dx[N + i] = b[i] - des[2 * N + i]; }}
}}

int rctc_abi_version(void) {{ return 4; }}

void rctc_simulate(int B, int nsteps, double dt, double t0, int zoh, int kind, const double *cp,
                   const double *theta, const double *th0, const double *des, int dist_mode,
                   const double *dist, const double *x0, const double *stol, int tail_start,
                   double abort_e, int record_every, int nrec, double *rec_e, double *rec_de,
                   double *rec_tau, double *rec_rho, double *met, double *xf, int *status,
                   int nthreads, int want_rho) {{
#ifdef _OPENMP
    if (nthreads > 0) omp_set_num_threads(nthreads);
#pragma omp parallel for schedule(static)
#endif
    for (int b = 0; b < B; ++b) {{
        const double *th = theta + (size_t)b * NP;
        const double *gam = cp + 3 * N;
        const int wr = want_rho || dist_mode == 2;
        double x[2 * N], xs[2 * N], k1[2 * N], k2[2 * N], k3[2 * N], k4[2 * N];
        double tau[N], taus[N], taud[N], rho[N], tau_prev[N], S_prev[N], ae_prev[N];
        double *m = met + (size_t)b * NMET * N;
        for (int i = 0; i < NMET * N; ++i) m[i] = 0.0;
        for (int i = 0; i < N; ++i) m[7 * N + i] = -1.0;
        for (int i = 0; i < 2 * N; ++i) x[i] = x0[(size_t)b * 2 * N + i];
        status[b] = 0;
        for (int n = 0; n <= nsteps; ++n) {{
            const double *d0 = des + (size_t)(2 * n) * 3 * N;
            const double t = t0 + n * dt;
            double qn[N], sn0[N], cn0[N], Mn[N * N], hn[N];
            sample_(kind, cp, th, th0, x, d0, wr, tau, rho, qn, sn0, cn0, Mn, hn);
            for (int i = 0; i < N; ++i) {{
                if (dist_mode == 2) taud[i] = dist[i] * sgn_(rho[i]);
                else if (dist_mode == 1) taud[i] = dist[(size_t)(2 * n) * N + i];
                else taud[i] = 0.0;
                rho[i] += taud[i];
            }}
            /* metrics at t_n */
            for (int i = 0; i < N; ++i) {{
                double ae = fabs(x[i]), ade = fabs(x[N + i]);
                double S = gam[i] * x[i] + x[N + i], aS = fabs(S);
                if (n > 0) {{
                    m[0 * N + i] += 0.5 * dt * (ae + ae_prev[i]);
                    m[1 * N + i] += 0.5 * dt * (ae * ae + ae_prev[i] * ae_prev[i]);
                    m[2 * N + i] += 0.5 * dt * (t * ae + (t - dt) * ae_prev[i]);
                    m[8 * N + i] += fabs(tau[i] - tau_prev[i]);
                    if (S * S_prev[i] < 0) m[9 * N + i] += 1.0;
                }}
                if (ae > m[3 * N + i]) m[3 * N + i] = ae;
                if (ade > m[4 * N + i]) m[4 * N + i] = ade;
                if (aS > m[5 * N + i]) m[5 * N + i] = aS;
                if (n >= tail_start && aS > m[6 * N + i]) m[6 * N + i] = aS;
                if (aS > stol[i]) m[7 * N + i] = t;
                if (fabs(tau[i]) > m[10 * N + i]) m[10 * N + i] = fabs(tau[i]);
                if (fabs(rho[i]) > m[11 * N + i]) m[11 * N + i] = fabs(rho[i]);
                ae_prev[i] = ae; S_prev[i] = S; tau_prev[i] = tau[i];
            }}
            if (record_every > 0 && n % record_every == 0 && n / record_every < nrec) {{
                size_t o = ((size_t)(n / record_every) * B + b) * N;
                for (int i = 0; i < N; ++i) {{
                    rec_e[o + i] = x[i]; rec_de[o + i] = x[N + i];
                    rec_tau[o + i] = tau[i]; rec_rho[o + i] = rho[i];
                }}
            }}
            if (n == nsteps) break;
            /* RK4 step in error coordinates */
            const double *dh = des + (size_t)(2 * n + 1) * 3 * N;
            const double *d1 = des + (size_t)(2 * n + 2) * 3 * N;
            double tdh[N], td1[N];
            for (int i = 0; i < N; ++i) {{
                if (dist_mode == 1) {{ tdh[i] = dist[(size_t)(2 * n + 1) * N + i]; td1[i] = dist[(size_t)(2 * n + 2) * N + i]; }}
                else {{ tdh[i] = taud[i]; td1[i] = taud[i]; }}
                taus[i] = tau[i];
            }}
            deriv0_(x, d0, Mn, hn, taus, taud, k1);
            for (int i = 0; i < 2 * N; ++i) xs[i] = x[i] + 0.5 * dt * k1[i];
            deriv_(zoh, kind, cp, th, th0, xs, dh, taus, tdh, qn, sn0, cn0, k2);
            for (int i = 0; i < 2 * N; ++i) xs[i] = x[i] + 0.5 * dt * k2[i];
            deriv_(zoh, kind, cp, th, th0, xs, dh, taus, tdh, qn, sn0, cn0, k3);
            for (int i = 0; i < 2 * N; ++i) xs[i] = x[i] + dt * k3[i];
            deriv_(zoh, kind, cp, th, th0, xs, d1, taus, td1, qn, sn0, cn0, k4);
            int bad = 0;
            for (int i = 0; i < 2 * N; ++i) {{
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                if (!isfinite(x[i]) || fabs(x[i]) > abort_e) bad = 1;
            }}
            if (bad) {{ status[b] = n + 1; break; }}
        }}
        for (int i = 0; i < 2 * N; ++i) xf[(size_t)b * 2 * N + i] = x[i];
    }}
}}
"""


def _trig_expand(ex: DynamicsExpressions, exprs, sn, cn):
    """Rewrite ``sin/cos`` of sums of joint angles in terms of ``sin q_i, cos q_i``."""
    rep = {}
    for e in exprs:
        for f in e.atoms(sp.sin, sp.cos):
            rep[f] = sp.expand_trig(f)
    out = [sp.expand(e.xreplace(rep)) if rep else e for e in exprs]
    sc = {sp.sin(q): s for q, s in zip(ex.q, sn)} | {sp.cos(q): c for q, c in zip(ex.q, cn)}
    out = [e.xreplace(sc) for e in out]
    for e in out:
        if e.free_symbols & set(ex.q):
            raise NumericalError("C kernel generation: the model depends on q other than through "
                                 "sin/cos of the joint angles")
    return out


def _c_function(name: str, ex: DynamicsExpressions, with_v: bool, *, lanes: bool = False) -> str:
    """C source of ``M, h = C dq + G + F`` (``with_v=False``) or ``C v`` (``with_v=True``).

    ``lanes=False``: one sample, arrays indexed ``[k]``.  ``lanes=True``: ``LANES`` samples at once
    (``#pragma omp simd``), arrays laid out ``[k * LANES + lane]``.
    """
    n = ex.n
    sn = [sp.Symbol(f"s__{i}") for i in range(n)]
    cn = [sp.Symbol(f"c__{i}") for i in range(n)]
    dqs = [sp.Symbol(f"dq__{i}") for i in range(n)]
    ths = [sp.Symbol(f"th__{j}") for j in range(len(ex.theta))]
    vs = [sp.Symbol(f"v__{i}") for i in range(n)]
    qual, ptr = ("static inline", "double *restrict ") if lanes else ("static", "double *")
    ins = ["sn", "cn", "dq"] + (["v"] if with_v else []) + ["th"]
    outs = ["out"] if with_v else ["M", "h"]
    sig = (f"{qual} void {name}("
           + ", ".join([f"const {ptr}{a}" for a in ins] + [f"{ptr}{a}" for a in outs]) + ")")
    if with_v:
        exprs = list(ex.C * sp.Matrix(vs))
    else:
        exprs = list(ex.M) + list(ex.C * sp.Matrix(ex.dq) + ex.G + ex.F)
    exprs = _trig_expand(ex, exprs, sn, cn)
    sub = dict(zip(ex.dq, dqs)) | dict(zip(ex.theta, ths))
    exprs = [e.xreplace(sub) for e in exprs]
    repl, red = sp.cse(exprs, symbols=sp.numbered_symbols("x__"), optimizations="basic")
    used = set().union(*[e.free_symbols for e in red], *[e.free_symbols for _, e in repl])
    pr = functools.partial(sp.ccode, user_functions={"sign": "sgn_"})
    ind = "        " if lanes else "    "
    at = (lambda k: f"[{k} * LANES + l]") if lanes else (lambda k: f"[{k}]")  # noqa: E731
    lines = [sig + " {"] + (["#pragma omp simd", "    for (int l = 0; l < LANES; ++l) {"] if lanes else [])
    for i in range(n):
        for sym, arr, nm in ((sn[i], "sn", "s"), (cn[i], "cn", "c"), (dqs[i], "dq", "dq")) + \
                (((vs[i], "v", "v"),) if with_v else ()):
            if sym in used:
                lines.append(f"{ind}const double {nm}__{i} = {arr}{at(i)};")
    for j, sym in enumerate(ths):
        if sym in used:
            lines.append(f"{ind}const double th__{j} = th{at(j)};")
    for sym, e in repl:
        lines.append(f"{ind}const double {sym} = {pr(e)};")
    if with_v:
        lines += [f"{ind}out{at(i)} = {pr(e)};" for i, e in enumerate(red)]
    else:
        lines += [f"{ind}M{at(i)} = {pr(e)};" for i, e in enumerate(red[:n * n])]
        lines += [f"{ind}h{at(i)} = {pr(e)};" for i, e in enumerate(red[n * n:])]
    lines += (["    }"] if lanes else []) + \
        ["    (void)sn; (void)cn; (void)dq; (void)th;" + (" (void)v;" if with_v else ""), "}"]
    return "\n".join(lines)


_C_TEMPLATE_V = r"""
/* ---- lane-vectorised kernel: LANES samples advance together (SIMD across the batch) ---- */
#define LANES {lanes}
#define SYNC 16

{vfunctions}

static inline void trig_lanes_(const double *q, double *s, double *c) {{
    for (int k = 0; k < N * LANES; ++k) sincos(q[k], s + k, c + k);
}}

/* sin, cos of q from those of the reference qr (addition theorem, Taylor for |d| < 0.05) */
static inline void trig_from_lanes_(const double *q, const double *qr, const double *sr,
                                    const double *cr, double *s, double *c) {{
    double sd[N * LANES], cd[N * LANES], d[N * LANES];
    int far = 0;
#pragma omp simd reduction(|:far)
    for (int k = 0; k < N * LANES; ++k) {{
        double dk = q[k] - qr[k], d2 = dk * dk;
        d[k] = dk;
        sd[k] = dk * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0
                 + d2 * (1.0 / 362880.0)))));
        cd[k] = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
        far |= (fabs(dk) >= 0.05);
    }}
    if (far) for (int k = 0; k < N * LANES; ++k) if (fabs(d[k]) >= 0.05) sincos(d[k], sd + k, cd + k);
#pragma omp simd
    for (int k = 0; k < N * LANES; ++k) {{
        s[k] = sr[k] * cd[k] + cr[k] * sd[k];
        c[k] = cr[k] * cd[k] - sr[k] * sd[k];
    }}
}}

static inline void solve_lanes_(double *A, double *b) {{
#if N == 2
#pragma omp simd
    for (int l = 0; l < LANES; ++l) {{
        double a00 = A[0 * LANES + l], a01 = A[1 * LANES + l], a10 = A[2 * LANES + l], a11 = A[3 * LANES + l];
        double idet = 1.0 / (a00 * a11 - a01 * a10);
        double b0 = b[l], b1 = b[LANES + l];
        b[l] = (a11 * b0 - a01 * b1) * idet;
        b[LANES + l] = (a00 * b1 - a10 * b0) * idet;
    }}
#else
    for (int l = 0; l < LANES; ++l) {{
        double Al[N * N], bl[N];
        for (int i = 0; i < N * N; ++i) Al[i] = A[i * LANES + l];
        for (int i = 0; i < N; ++i) bl[i] = b[i * LANES + l];
        solve_(Al, bl);
        for (int i = 0; i < N; ++i) b[i * LANES + l] = bl[i];
    }}
#endif
}}

static inline void control_lanes_(int kind, const double *cp, const double *th0v, const double *x,
                                  const double *sn, const double *cn, const double *ddqd,
                                  const double *M0, const double *h0, double *tau) {{
    const double *kp = cp, *kv = cp + N, *kk = cp + 2 * N, *gam = cp + 3 * N;
    const double ssign = cp[4 * N], phi = cp[4 * N + 1];
    if (kind == 3) {{
        double z[N * LANES], Mz[N * N * LANES], G0[N * LANES];
        for (int k = 0; k < N * LANES; ++k) z[k] = 0.0;
        nom_Mh_lanes(sn, cn, z, th0v, Mz, G0);
        for (int i = 0; i < N; ++i)
#pragma omp simd
            for (int l = 0; l < LANES; ++l)
                tau[i * LANES + l] = -kp[i] * x[i * LANES + l] - kv[i] * x[(N + i) * LANES + l] + G0[i * LANES + l];
        return;
    }}
    double a[N * LANES];
    for (int i = 0; i < N; ++i)
#pragma omp simd
        for (int l = 0; l < LANES; ++l)
            a[i * LANES + l] = ddqd[i] - kp[i] * x[i * LANES + l] - kv[i] * x[(N + i) * LANES + l];
    for (int i = 0; i < N; ++i)
#pragma omp simd
        for (int l = 0; l < LANES; ++l) {{
            double s = h0[i * LANES + l];
            for (int j = 0; j < N; ++j) s += M0[(i * N + j) * LANES + l] * a[j * LANES + l];
            double S = gam[i] * x[i * LANES + l] + x[(N + i) * LANES + l];
            if (kind == 1) s += ssign * kk[i] * sgn_(S);
            else if (kind == 2) {{
                double r = S / phi;
                r = r > 1.0 ? 1.0 : (r < -1.0 ? -1.0 : r);
                s += ssign * kk[i] * r;
            }}
            tau[i * LANES + l] = s;
        }}
}}

static inline void deriv_lanes_(int zoh, int kind, const double *cp, const double *thv,
                                const double *th0v, const double *x, const double *des,
                                double *tau, const double *taud, const double *qr,
                                const double *sr, const double *cr, double *dx) {{
    double q[N * LANES], dq[N * LANES], sn[N * LANES], cn[N * LANES], M[N * N * LANES], h[N * LANES];
    for (int i = 0; i < N; ++i)
#pragma omp simd
        for (int l = 0; l < LANES; ++l) {{
            q[i * LANES + l] = des[i] + x[i * LANES + l];
            dq[i * LANES + l] = des[N + i] + x[(N + i) * LANES + l];
        }}
    trig_from_lanes_(q, qr, sr, cr, sn, cn);
    if (!zoh) {{
        double M0[N * N * LANES], h0[N * LANES];
        nom_Mh_lanes(sn, cn, dq, th0v, M0, h0);
        control_lanes_(kind, cp, th0v, x, sn, cn, des + 2 * N, M0, h0, tau);
    }}
    plant_Mh_lanes(sn, cn, dq, thv, M, h);
    double b[N * LANES];
#pragma omp simd
    for (int k = 0; k < N * LANES; ++k) b[k] = tau[k] - h[k] - taud[k];
    solve_lanes_(M, b);
    for (int i = 0; i < N; ++i)
#pragma omp simd
        for (int l = 0; l < LANES; ++l) {{
            dx[i * LANES + l] = x[(N + i) * LANES + l];
            dx[(N + i) * LANES + l] = b[i * LANES + l] - des[2 * N + i];
        }}
}}

void rctc_simulate_lanes(int B, int nsteps, double dt, double t0, int zoh, int kind,
                         const double *cp, const double *theta, const double *th0,
                         const double *des, int dist_mode, const double *dist, const double *x0,
                         const double *stol, int tail_start, double abort_e, int record_every,
                         int nrec, double *rec_e, double *rec_de, double *rec_tau,
                         double *rec_rho, double *met, double *xf, int *status, int nthreads,
                         int want_rho) {{
    const int nblk = (B + LANES - 1) / LANES;
#ifdef _OPENMP
    if (nthreads > 0) omp_set_num_threads(nthreads);
#pragma omp parallel for schedule(static)
#endif
    for (int blk = 0; blk < nblk; ++blk) {{
        const double *gam = cp + 3 * N;
        const int wr = want_rho || dist_mode == 2;
        int bid[LANES], alive[LANES], stat[LANES];
        double thv[NP * LANES], th0v[NP * LANES];
        double x[2 * N * LANES], xs[2 * N * LANES], xn[2 * N * LANES];
        double k1[2 * N * LANES], k2[2 * N * LANES], k3[2 * N * LANES], k4[2 * N * LANES];
        double tau[N * LANES], taus[N * LANES], taud[N * LANES], tdh[N * LANES], td1[N * LANES];
        double rho[N * LANES], tau_prev[N * LANES], S_prev[N * LANES], ae_prev[N * LANES];
        double qr[N * LANES], sr[N * LANES], cr[N * LANES];
        double m[NMET * N * LANES];
        for (int l = 0; l < LANES; ++l) {{
            int b = blk * LANES + l;
            bid[l] = b < B ? b : B - 1;
            alive[l] = 1; stat[l] = 0;
        }}
        for (int j = 0; j < NP; ++j)
            for (int l = 0; l < LANES; ++l) {{
                thv[j * LANES + l] = theta[(size_t)bid[l] * NP + j];
                th0v[j * LANES + l] = th0[j];
            }}
        for (int i = 0; i < 2 * N; ++i)
            for (int l = 0; l < LANES; ++l) x[i * LANES + l] = x0[(size_t)bid[l] * 2 * N + i];
        for (int k = 0; k < NMET * N * LANES; ++k) m[k] = 0.0;
        for (int k = 0; k < N * LANES; ++k) m[7 * N * LANES + k] = -1.0;
        int any_alive = 1;
        for (int n = 0; n <= nsteps && any_alive; ++n) {{
            const double *d0 = des + (size_t)(2 * n) * 3 * N;
            const double t = t0 + n * dt;
            double q[N * LANES], dq[N * LANES], sn[N * LANES], cn[N * LANES];
            double M0[N * N * LANES], h0[N * LANES], Mn[N * N * LANES], hn[N * LANES];
            for (int i = 0; i < N; ++i)
#pragma omp simd
                for (int l = 0; l < LANES; ++l) {{
                    q[i * LANES + l] = d0[i] + x[i * LANES + l];
                    dq[i * LANES + l] = d0[N + i] + x[(N + i) * LANES + l];
                }}
            if (n % SYNC == 0) trig_lanes_(q, sn, cn);
            else trig_from_lanes_(q, qr, sr, cr, sn, cn);
            for (int k = 0; k < N * LANES; ++k) {{ qr[k] = q[k]; sr[k] = sn[k]; cr[k] = cn[k]; }}
            nom_Mh_lanes(sn, cn, dq, th0v, M0, h0);
            control_lanes_(kind, cp, th0v, x, sn, cn, d0 + 2 * N, M0, h0, tau);
            plant_Mh_lanes(sn, cn, dq, thv, Mn, hn);
            if (wr) {{
                double w[N * LANES], ddqr[N * LANES], Cw[N * LANES];
                for (int i = 0; i < N; ++i)
#pragma omp simd
                    for (int l = 0; l < LANES; ++l) {{
                        w[i * LANES + l] = -gam[i] * x[i * LANES + l] - x[(N + i) * LANES + l];
                        ddqr[i * LANES + l] = d0[2 * N + i] - gam[i] * x[(N + i) * LANES + l];
                    }}
                plant_Cv_lanes(sn, cn, dq, w, thv, Cw);
                for (int i = 0; i < N; ++i)
#pragma omp simd
                    for (int l = 0; l < LANES; ++l) {{
                        double s = hn[i * LANES + l] + Cw[i * LANES + l] - h0[i * LANES + l];
                        for (int j = 0; j < N; ++j)
                            s += Mn[(i * N + j) * LANES + l] * ddqr[j * LANES + l]
                                 - M0[(i * N + j) * LANES + l] * d0[2 * N + j];
                        rho[i * LANES + l] = s;
                    }}
            }} else {{
                for (int k = 0; k < N * LANES; ++k) rho[k] = 0.0;
            }}
            for (int i = 0; i < N; ++i)
                for (int l = 0; l < LANES; ++l) {{
                    int k = i * LANES + l;
                    double td;
                    if (dist_mode == 2) td = dist[i] * sgn_(rho[k]);
                    else if (dist_mode == 1) td = dist[(size_t)(2 * n) * N + i];
                    else td = 0.0;
                    taud[k] = td;
                    rho[k] += td;
                    if (dist_mode == 1) {{
                        tdh[k] = dist[(size_t)(2 * n + 1) * N + i];
                        td1[k] = dist[(size_t)(2 * n + 2) * N + i];
                    }} else {{ tdh[k] = td; td1[k] = td; }}
                }}
            /* metrics at t_n (alive lanes only; branch-free so that it vectorises) */
            double alv[LANES];
            for (int l = 0; l < LANES; ++l) alv[l] = alive[l] ? 1.0 : 0.0;
            const int tail = n >= tail_start, first = n == 0;
            for (int i = 0; i < N; ++i) {{
                double *M0m = m + (0 * N + i) * LANES, *M1m = m + (1 * N + i) * LANES;
                double *M2m = m + (2 * N + i) * LANES, *M3m = m + (3 * N + i) * LANES;
                double *M4m = m + (4 * N + i) * LANES, *M5m = m + (5 * N + i) * LANES;
                double *M6m = m + (6 * N + i) * LANES, *M7m = m + (7 * N + i) * LANES;
                double *M8m = m + (8 * N + i) * LANES, *M9m = m + (9 * N + i) * LANES;
                double *M10m = m + (10 * N + i) * LANES, *M11m = m + (11 * N + i) * LANES;
                const double st = stol[i], gi = gam[i];
#pragma omp simd
                for (int l = 0; l < LANES; ++l) {{
                    const int k = i * LANES + l;
                    const double a = alv[l];
                    const double ae = fabs(x[k]), ade = fabs(x[(N + i) * LANES + l]);
                    const double S = gi * x[k] + x[(N + i) * LANES + l], aS = fabs(S);
                    const double at = fabs(tau[k]), ar = fabs(rho[k]);
                    if (!first) {{
                        M0m[l] += a * 0.5 * dt * (ae + ae_prev[k]);
                        M1m[l] += a * 0.5 * dt * (ae * ae + ae_prev[k] * ae_prev[k]);
                        M2m[l] += a * 0.5 * dt * (t * ae + (t - dt) * ae_prev[k]);
                        M8m[l] += a * fabs(tau[k] - tau_prev[k]);
                        M9m[l] += (a > 0.0 && S * S_prev[k] < 0) ? 1.0 : 0.0;
                    }}
                    M3m[l] = (a > 0.0 && ae > M3m[l]) ? ae : M3m[l];
                    M4m[l] = (a > 0.0 && ade > M4m[l]) ? ade : M4m[l];
                    M5m[l] = (a > 0.0 && aS > M5m[l]) ? aS : M5m[l];
                    M6m[l] = (tail && a > 0.0 && aS > M6m[l]) ? aS : M6m[l];
                    M7m[l] = (a > 0.0 && aS > st) ? t : M7m[l];
                    M10m[l] = (a > 0.0 && at > M10m[l]) ? at : M10m[l];
                    M11m[l] = (a > 0.0 && ar > M11m[l]) ? ar : M11m[l];
                    ae_prev[k] = ae; S_prev[k] = S; tau_prev[k] = tau[k];
                }}
            }}
            if (record_every > 0 && n % record_every == 0 && n / record_every < nrec) {{
                for (int l = 0; l < LANES; ++l) {{
                    int b = blk * LANES + l;
                    if (b >= B || !alive[l]) continue;
                    size_t o = ((size_t)(n / record_every) * B + b) * N;
                    for (int i = 0; i < N; ++i) {{
                        rec_e[o + i] = x[i * LANES + l]; rec_de[o + i] = x[(N + i) * LANES + l];
                        rec_tau[o + i] = tau[i * LANES + l]; rec_rho[o + i] = rho[i * LANES + l];
                    }}
                }}
            }}
            if (n == nsteps) break;
            const double *dh = des + (size_t)(2 * n + 1) * 3 * N;
            const double *d1 = des + (size_t)(2 * n + 2) * 3 * N;
            for (int k = 0; k < N * LANES; ++k) taus[k] = tau[k];
            {{
                double Mc[N * N * LANES], b_[N * LANES];
                for (int k = 0; k < N * N * LANES; ++k) Mc[k] = Mn[k];
#pragma omp simd
                for (int k = 0; k < N * LANES; ++k) b_[k] = tau[k] - hn[k] - taud[k];
                solve_lanes_(Mc, b_);
                for (int i = 0; i < N; ++i)
#pragma omp simd
                    for (int l = 0; l < LANES; ++l) {{
                        k1[i * LANES + l] = x[(N + i) * LANES + l];
                        k1[(N + i) * LANES + l] = b_[i * LANES + l] - d0[2 * N + i];
                    }}
            }}
#pragma omp simd
            for (int k = 0; k < 2 * N * LANES; ++k) xs[k] = x[k] + 0.5 * dt * k1[k];
            deriv_lanes_(zoh, kind, cp, thv, th0v, xs, dh, taus, tdh, qr, sr, cr, k2);
#pragma omp simd
            for (int k = 0; k < 2 * N * LANES; ++k) xs[k] = x[k] + 0.5 * dt * k2[k];
            deriv_lanes_(zoh, kind, cp, thv, th0v, xs, dh, taus, tdh, qr, sr, cr, k3);
#pragma omp simd
            for (int k = 0; k < 2 * N * LANES; ++k) xs[k] = x[k] + dt * k3[k];
            deriv_lanes_(zoh, kind, cp, thv, th0v, xs, d1, taus, td1, qr, sr, cr, k4);
#pragma omp simd
            for (int k = 0; k < 2 * N * LANES; ++k)
                xn[k] = x[k] + dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
            any_alive = 0;
            for (int l = 0; l < LANES; ++l) {{
                if (!alive[l]) continue;
                int bad = 0;
                for (int i = 0; i < 2 * N; ++i) {{
                    double v = xn[i * LANES + l];
                    if (!isfinite(v) || fabs(v) > abort_e) bad = 1;
                }}
                if (bad) {{ alive[l] = 0; stat[l] = n + 1; }}
                else {{
                    for (int i = 0; i < 2 * N; ++i) x[i * LANES + l] = xn[i * LANES + l];
                    any_alive = 1;
                }}
            }}
        }}
        for (int l = 0; l < LANES; ++l) {{
            int b = blk * LANES + l;
            if (b >= B) continue;
            status[b] = stat[l];
            for (int i = 0; i < 2 * N; ++i) xf[(size_t)b * 2 * N + i] = x[i * LANES + l];
            for (int j = 0; j < NMET; ++j)
                for (int i = 0; i < N; ++i)
                    met[((size_t)b * NMET + j) * N + i] = m[(j * N + i) * LANES + l];
        }}
    }}
}}
"""


def _c_source(plant: DynamicsExpressions, nominal: DynamicsExpressions) -> str:
    funcs = [_c_function("plant_Mh", plant, False), _c_function("plant_Cv", plant, True)]
    if nominal.key == plant.key:
        funcs.append("#define nom_Mh plant_Mh")
    else:
        funcs.append(_c_function("nom_Mh", nominal, False))
    vfuncs = [_c_function("plant_Mh_lanes", plant, False, lanes=True),
              _c_function("plant_Cv_lanes", plant, True, lanes=True)]
    if nominal.key == plant.key:
        vfuncs.append("#define nom_Mh_lanes plant_Mh_lanes")
    else:
        vfuncs.append(_c_function("nom_Mh_lanes", nominal, False, lanes=True))
    return (_C_TEMPLATE.format(n=plant.n, p=len(plant.theta), nmet=_N_MET,
                               functions="\n\n".join(funcs))
            + _C_TEMPLATE_V.format(lanes=_LANES, vfunctions="\n\n".join(vfuncs)))


class KernelUnavailableWarning(RuntimeWarning):
    """The C kernel cannot be used (no compiler, compile or load error): the simulator falls back
    to the NumPy backend (same numbers, 40-80x slower: analysis/bench_simulate.py).  Issued once
    per process."""


class KernelCacheWarning(RuntimeWarning):
    """The on-disk kernel cache was refused (unsafe directory) or a cached kernel failed its
    integrity check (hash, owner or mode) and was rebuilt."""


#: Flag sets tried in order; the first that compiles wins.  Part of the cache key.
#: ``-ffp-contract=off``: no fused multiply-add contraction, so ``-march=native`` on a CPU with
#: FMA gives the same floating-point results as on one without (about 10 % slower; measured
#: 2.2e7 vs 2.45e7 sample-steps per CPU-second on the paper arm).
_CC_FLAG_SETS = (("-O3", "-march=native", "-fno-math-errno", "-ffp-contract=off", "-fopenmp"),
                 ("-O3", "-fno-math-errno", "-ffp-contract=off", "-fopenmp"),
                 ("-O3", "-fno-math-errno", "-ffp-contract=off"), ("-O2", "-ffp-contract=off"))
_CACHE_STATE: dict = {}  # "dir" -> resolved cache directory of this process, "private" -> bool
_FALLBACK_WARNED = False


def _default_cache_dir() -> str:
    env = os.environ.get("RCTC_KERNEL_CACHE")
    if env:
        return os.path.abspath(os.path.expanduser(env))
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = xdg if xdg and os.path.isabs(xdg) else os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "rctc", "kernels")


def _unsafe_dir_reason(path: str) -> str | None:
    """Why ``path`` must not hold executable code loaded by this process (None: it is safe).

    Safe means: a real directory (not a symlink), owned by the current user, with no group or
    world write permission.
    """
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f"cannot stat it ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a directory"
    if st.st_uid != os.getuid():
        return f"it is owned by uid {st.st_uid}, not by the current user (uid {os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"it is group- or world-writable (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def _private_dir() -> str:
    d = tempfile.mkdtemp(prefix="rctc-kernels-")  # mode 0700, fresh, owned by us
    atexit.register(shutil.rmtree, d, True)
    return d


def _cache_dir() -> str:
    """The per-user kernel cache directory, checked before use (see :func:`_unsafe_dir_reason`).

    Default ``$RCTC_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/rctc/kernels``, else
    ``~/.cache/rctc/kernels``; created with mode 0700.  An unsafe directory is not used: the
    kernels of this process are then compiled into a fresh private ``tempfile.mkdtemp()``
    directory (one :class:`KernelCacheWarning`).
    """
    want = _default_cache_dir()
    if _CACHE_STATE.get("wanted") == want and "dir" in _CACHE_STATE:
        if _CACHE_STATE["private"]:
            return _CACHE_STATE["dir"]
        # re-checked at every use (one lstat): a directory swapped after the first check is
        # refused from then on
        if _unsafe_dir_reason(want) is None:
            return want
    reason = None if os.path.isabs(want) else "no absolute path ($HOME unknown)"
    try:
        if reason is None and not os.path.lexists(want):
            os.makedirs(want, mode=0o700, exist_ok=True)
            os.chmod(want, 0o700)
    except OSError as exc:
        reason = f"cannot create it ({exc.strerror})"
    reason = reason or _unsafe_dir_reason(want)
    if reason is None:
        d, private = want, False
    else:
        d, private = _private_dir(), True
        _warn_line(f"kernel cache {want} refused ({reason}); compiling into the private "
                   f"temporary directory {d} instead", KernelCacheWarning)
    _CACHE_STATE.update(wanted=want, dir=d, private=private, reason=reason)
    return d


def _find_compiler() -> list[str] | None:
    """The C compiler command (``$CC`` split like a shell word list, else ``gcc``, else ``cc``)."""
    cc = os.environ.get("CC")
    if cc:
        words = shlex.split(cc)
        exe = shutil.which(words[0]) if words else None
        return [exe, *words[1:]] if exe else None
    exe = shutil.which("gcc") or shutil.which("cc")
    return [exe] if exe else None


def _sha256_file_fd(fd: int) -> tuple[str, bytes]:
    chunks = []
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            break
        chunks.append(b)
    data = b"".join(chunks)
    return hashlib.sha256(data).hexdigest(), data


def _atomic_write(directory: str, final: str, data: bytes, mode: int = 0o600) -> None:
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _read_verified(so: str) -> tuple[bytes | None, str]:
    """Bytes of the cached kernel ``so`` if it passes the checks, else ``(None, why)``.

    Checks: a regular file (opened without following symlinks), owned by the current user, not
    group/world-writable, and its SHA-256 equal to the one recorded in ``so + '.sha256'`` at
    build time.
    """
    side = so + ".sha256"
    if not os.path.lexists(so):
        return None, "not cached"
    try:
        fd = os.open(so, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError as exc:
        return None, f"cannot open it ({exc.strerror})"
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return None, "not a regular file"
        if st.st_uid != os.getuid():
            return None, f"owned by uid {st.st_uid}, not the current user"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None, f"group- or world-writable (mode {stat.S_IMODE(st.st_mode):04o})"
        digest, data = _sha256_file_fd(fd)
    finally:
        os.close(fd)
    try:
        fd = os.open(side, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        try:
            st = os.fstat(fd)
            if (not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid()
                    or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
                return None, "its hash record has the wrong owner or mode"
            recorded = os.read(fd, 200).decode("ascii", "replace").split()
        finally:
            os.close(fd)
    except OSError:
        return None, "no hash record"
    if not recorded or recorded[0] != digest:
        return None, "its SHA-256 does not match the hash recorded when it was built"
    return data, ""


def _build(cc: list[str], src: str, directory: str, so: str) -> str | None:
    """Compile ``src`` into ``so`` atomically and record its SHA-256 in ``so + '.sha256'``.

    The compiler runs in a fresh private work directory inside ``directory`` on fixed relative
    file names (so the bytes of the ``.so`` do not depend on a random temporary name and two
    processes building the same kernel produce the same file); the result is moved into place
    with ``os.replace`` after its hash record.  Returns an error text, or None on success.
    """
    work = tempfile.mkdtemp(dir=directory, prefix=".build-")
    base = os.path.basename(so)[:-3]
    cname, oname = base + ".c", base + ".so"
    err = ""
    try:
        with open(os.path.join(work, cname), "w") as fh:
            fh.write(src)
        for flags in _CC_FLAG_SETS:
            try:
                r = subprocess.run([*cc, *flags, "-shared", "-fPIC", "-o", oname, cname, "-lm"],
                                   capture_output=True, text=True, cwd=work, check=False)
            except OSError as exc:
                return f"compiler {cc[0]} could not be run ({exc.strerror})"
            if r.returncode == 0:
                opath = os.path.join(work, oname)
                os.chmod(opath, 0o700)
                fd = os.open(opath, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
                try:
                    digest, _ = _sha256_file_fd(fd)
                finally:
                    os.close(fd)
                # record first, then the file: a reader never sees a new .so without its record
                _atomic_write(directory, so + ".sha256", (digest + "\n").encode())
                os.replace(opath, so)
                return None
            err = (r.stderr or r.stdout or "").strip()[-2000:]
        return f"compilation failed: {err}"
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _load_dir() -> str:
    d = _CACHE_STATE.get("load_dir")
    if d is None or _unsafe_dir_reason(d) is not None:
        d = _private_dir()
        _CACHE_STATE["load_dir"] = d
    return d


def _load_bytes(data: bytes):
    """dlopen a copy of verified bytes written to this process's private ``mkdtemp`` directory
    under a fresh name: the bytes loaded are the bytes hashed (nobody else can write there), and
    the dynamic loader cannot hand back an older library loaded under the same path."""
    fd, path = tempfile.mkstemp(dir=_load_dir(), prefix="load-", suffix=".so")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(path, 0o700)
        return ctypes.CDLL(path)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)


_KERNELS: dict = {}
_KERNEL_ERRORS: dict = {}


def kernel_cache_name(src: str, cc: list[str]) -> str:
    """File name of the kernel built from C source ``src`` with compiler command ``cc``: the
    SHA-256 of the source and of the compiler command line (compiler path, the flag sets tried,
    machine and host -- ``-march=native`` code is host specific)."""
    hs = hashlib.sha256(src.encode()).hexdigest()
    cmd = json.dumps([os.path.realpath(cc[0]), *cc[1:], [list(f) for f in _CC_FLAG_SETS],
                      "-shared", "-fPIC", "-lm", platform.machine(), platform.node()])
    hc = hashlib.sha256(cmd.encode()).hexdigest()
    return f"rctc_sim_{hs[:32]}_{hc[:16]}.so"


def _compile_kernel(plant: DynamicsExpressions, nominal: DynamicsExpressions):
    """Compile (once, cached on disk by source and compiler hash) and load the C kernel.

    Returns the loaded kernel or None (the reason is in ``_KERNEL_ERRORS``).  A cached ``.so`` is
    loaded only after its owner, mode and SHA-256 (against the record written at build time)
    were checked; a failure is rebuilt with a :class:`KernelCacheWarning`.
    """
    key = (plant.key, nominal.key)
    if key in _KERNELS:
        return _KERNELS[key]
    if key in _KERNEL_ERRORS:
        return None
    t0 = time.perf_counter()
    cc = _find_compiler()
    if cc is None:
        _KERNEL_ERRORS[key] = ("no C compiler found ($CC unset or not found, no gcc or cc on "
                               "PATH)" if not os.environ.get("CC") else
                               f"the compiler $CC = {os.environ['CC']!r} was not found")
        return None
    src = _c_source(plant, nominal)
    d = _cache_dir()
    so = os.path.join(d, kernel_cache_name(src, cc))
    data, why = _read_verified(so)
    compiled = False
    if data is None:
        if why != "not cached":
            _warn_line(f"cached kernel {so} rejected ({why}); recompiling", KernelCacheWarning)
        err = _build(cc, src, d, so)
        if err is not None:
            _KERNEL_ERRORS[key] = err
            return None
        compiled = True
        data, why = _read_verified(so)
        if data is None:
            _KERNEL_ERRORS[key] = f"the freshly built kernel {so} failed its check: {why}"
            return None
    try:
        lib = _load_bytes(data)
    except OSError as exc:
        _KERNEL_ERRORS[key] = f"loading failed: {exc}"
        return None
    P = ctypes.POINTER(ctypes.c_double)
    PI = ctypes.POINTER(ctypes.c_int)
    c_int, c_dbl = ctypes.c_int, ctypes.c_double
    kern = {"lib": lib, "path": so, "compile_seconds": time.perf_counter() - t0,
            "compiled": compiled, "sha256": hashlib.sha256(data).hexdigest(),
            "cache_private": bool(_CACHE_STATE.get("private"))}
    for key_, sym in (("scalar", "rctc_simulate"), ("lanes", "rctc_simulate_lanes")):
        fn = getattr(lib, sym)
        fn.restype = None
        fn.argtypes = [c_int, c_int, c_dbl, c_dbl, c_int, c_int, P, P, P, P, c_int, P, P, P,
                       c_int, c_dbl, c_int, c_int, P, P, P, P, P, P, PI, c_int, c_int]
        kern[key_] = fn
    _KERNELS[key] = kern
    return kern


def _warn_line(message: str, category: type[Warning]) -> None:
    """Issue a warning that prints as exactly one line on stderr (``rctc.sim.closed_loop: Category:
    message``; no source line is attached because the location is not a file)."""
    message = " ".join(str(message).split())  # never more than one line
    warnings.warn_explicit(message, category, filename="rctc.sim.closed_loop", lineno=0,
                           module="rctc.sim.closed_loop")


def _warn_fallback(reason: str) -> None:
    global _FALLBACK_WARNED
    if _FALLBACK_WARNED:
        return
    _FALLBACK_WARNED = True
    first = (reason.strip().splitlines() or ["unknown reason"])[0][:300]
    _warn_line(f"C simulation kernel unavailable ({first}); using the NumPy backend, 40-80x "
               "slower (install gcc or set $CC)", KernelUnavailableWarning)


def kernel_info(problem=None, plant: DynamicsExpressions | None = None) -> dict:
    """Which backend ``"auto"`` would use, and why (compiler errors are reported here)."""
    if plant is None:
        plant = DynamicsExpressions.from_manipulator(problem.manipulator)
    k = _compile_kernel(plant, plant)
    if k is None:
        return {"backend": "numpy", "reason": _KERNEL_ERRORS.get((plant.key, plant.key), "")}
    return {"backend": "c", "path": k["path"], "compile_seconds": k["compile_seconds"],
            "compiled": k["compiled"], "sha256": k["sha256"], "cache_private": k["cache_private"]}


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


# ----------------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------------
@dataclass(eq=False)
class SimulationResult:
    """Outcome of :func:`simulate` for a batch of ``B`` parameter sets.

    Arrays are time-first: ``e, de, tau, rho`` have shape ``(n_rec, B, n)`` (``None`` when not
    recorded), ``t`` is ``(n_rec,)``.  Metrics are ``(B, n)`` (``reaching_time`` ``(B,)``).
    ``status[b]`` is ``"ok"`` or ``"diverged"`` (non-finite state or ``|x| > abort``: a
    mathematical outcome, not an exception; its metrics cover the part before divergence; a run
    whose metrics overflowed to inf/NaN is marked diverged too).  ``backend`` is the backend
    that ran (``"c-lanes"``, ``"c"`` or ``"numpy"``); ``meta["backend_reason"]`` says why
    (``"requested"``, the SHA-256 prefix of the verified C kernel, or why C was unavailable).
    """

    t: np.ndarray
    e: np.ndarray | None
    de: np.ndarray | None
    tau: np.ndarray | None
    rho: np.ndarray | None
    q_d: np.ndarray | None
    dq_d: np.ndarray | None
    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    max_abs_e: np.ndarray
    max_abs_de: np.ndarray
    max_abs_S: np.ndarray
    max_abs_S_tail: np.ndarray
    reaching_time: np.ndarray
    tv_tau: np.ndarray
    sign_switches: np.ndarray
    peak_tau: np.ndarray
    max_abs_rho: np.ndarray
    status: np.ndarray
    e_final: np.ndarray
    de_final: np.ndarray
    s_tol: np.ndarray
    gamma: np.ndarray
    dt: float
    t_final: float
    n_steps: int
    control_update: str
    backend: str
    controller: dict
    disturbance: str
    elapsed_seconds: float
    meta: dict = field(default_factory=dict)

    @property
    def batch(self) -> int:
        return self.iae.shape[0]

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    @property
    def sample_steps_per_second(self) -> float:
        return self.batch * self.n_steps / max(self.elapsed_seconds, 1e-12)

    @property
    def S(self) -> np.ndarray | None:
        return None if self.e is None else self.gamma * self.e + self.de

    @property
    def q(self) -> np.ndarray | None:
        return None if self.e is None else self.q_d[:, None, :] + self.e

    @property
    def dq(self) -> np.ndarray | None:
        return None if self.de is None else self.dq_d[:, None, :] + self.de

    def summary(self, index: int | None = None) -> dict:
        """Metrics as plain lists (for JSON); one sample if ``index`` is given."""
        sel = (lambda a: np.asarray(a)[index].tolist()) if index is not None else \
            (lambda a: np.asarray(a).tolist())
        keys = ("iae", "ise", "itae", "max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail",
                "reaching_time", "tv_tau", "sign_switches", "peak_tau", "max_abs_rho", "status")
        return {k: sel(getattr(self, k)) for k in keys}

    def to_dict(self) -> dict:
        return {"dt": self.dt, "t_final": self.t_final, "n_steps": self.n_steps,
                "control_update": self.control_update, "backend": self.backend,
                "controller": self.controller, "disturbance": self.disturbance,
                "s_tol": self.s_tol.tolist(), "elapsed_seconds": self.elapsed_seconds,
                "metrics": self.summary()}


# ----------------------------------------------------------------------------------------------
# simulate
# ----------------------------------------------------------------------------------------------
def _nominal_model(ex: DynamicsExpressions, theta0: np.ndarray) -> NominalModel:
    fns = ex.numpy_functions
    n = ex.n

    def M0(q):
        return fns.Mh(q, np.zeros_like(q), theta0)[0]

    def h0(q, dq):
        return fns.Mh(q, dq, theta0)[1]

    def G0(q):
        return fns.Mh(q, np.zeros_like(q), theta0)[1]

    return NominalModel(M0, h0, G0)


def default_s_tolerance(dt: float, k, mu_min: float, *, beta: float = 1.0) -> np.ndarray:
    """Band ``|S_i| <= s_tol`` that counts as ``S = 0`` for a sampled switching law.

    With the control held over a step, ``S`` moves by at most about
    ``dt |M^-1|_inf (|k|_1 + |rho|)`` per step; in sliding this gives a chattering band of that
    order.  We use ``beta * dt * n * max(k) / mu_min`` (``mu_min`` = smallest inertia eigenvalue
    over the simulated parameter sets, sampled in ``q``; ``|M^-1|_inf <= sqrt(n)/mu_min``), plus
    1e-9.  On the paper's arm the measured band at ``k = 480``, ``dt = 2e-4`` is 0.58 of this with
    ``beta = 1`` (so ``beta = 1`` leaves a margin of about 1.7).
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    n = k.shape[0]
    return np.full(n, beta * dt * n * float(np.max(k)) / mu_min + 1e-9)


def _mu_min(ex: DynamicsExpressions, thetas: np.ndarray, n_q: int = 32) -> float:
    rng = np.random.default_rng(0)
    n = ex.n
    qs = np.concatenate([np.zeros((1, n)), rng.uniform(-np.pi, np.pi, (n_q, n))])
    th = thetas[:256] if thetas.shape[0] > 256 else thetas
    with np.errstate(over="ignore", invalid="ignore"):
        M, _ = ex.numpy_functions.Mh(qs[:, None, :], np.zeros((1, 1, n)), th[None, :, :])
        if not np.all(np.isfinite(M)):
            raise NumericalError("inertia matrix M(q, theta) overflows (non-finite entries) at "
                                 "the simulated parameter sets: parameters out of a numerically "
                                 "representable range")
        return float(np.min(np.linalg.eigvalsh(M)))


def _validate_theta(theta_true, p: int) -> np.ndarray:
    th = np.asarray(theta_true, dtype=float)
    if th.ndim == 1:
        th = th[None, :]
    if th.ndim != 2 or th.shape[1] != p or th.shape[0] < 1:
        raise InputError("theta_true", f"an array of shape (B, {p}) (full parameter vectors)",
                         np.shape(theta_true))
    if not np.all(np.isfinite(th)):
        raise InputError("theta_true", "finite values", "array containing NaN or inf")
    return np.ascontiguousarray(th)


def simulate(problem, controller=None, theta_true=None, *, t_final: float | None = None,
             dt: float = 1e-3, disturbance: Disturbance | None = None, e0=None, de0=None,
             control_update: str = "zoh", record: bool = True, record_every: int = 1,
             s_tol=None, tail_start: float | None = None, theta_nominal=None,
             plant: DynamicsExpressions | None = None,
             nominal: DynamicsExpressions | None = None, backend: str = "auto",
             threads: int | None = None, t0: float = 0.0, abort: float = 1e6,
             track_rho: bool = True, kernel: str = "lanes") -> SimulationResult:
    """Simulate the closed loop for a batch of true parameter sets (fixed-step RK4).

    Parameters
    ----------
    problem : rctc.problem.Problem
        Manipulator (nominal model structure), box (nominal parameters), trajectory, gains.
    controller : Controller, optional
        Default: the robust law from ``problem.gains`` with the corrected sign.
    theta_true : (B, p) or (p,) array, optional
        Full parameter vectors of the plant; default: the nominal parameters (B = 1).
    t_final : float
        End time [s]; default: end of the trajectory's ``t_range``.
    dt : float
        Step [s] (also the sampling period of the controller with ``control_update="zoh"``).
    disturbance : Disturbance, optional
        ``tau_d``; default none.
    e0, de0 : (n,) or (B, n) arrays, optional
        Initial errors ``e(0) = q(0) - q_d(0)`` [rad], ``de(0)`` [rad/s]; default zero.
    control_update : {"zoh", "stage"}
        Sampled-and-held control (default) or re-evaluation at every RK4 stage (module docstring).
    record, record_every : bool, int
        Store ``e, de, tau, rho`` every ``record_every`` steps.
    s_tol : float or (n,) array, optional
        Band counted as ``S = 0`` for the reaching time; default :func:`default_s_tolerance`.
    tail_start : float, optional
        Start of the window of ``max_abs_S_tail`` [s]; default ``t0 + (t_final - t0)/2``.
    theta_nominal : (p,) array, optional
        Controller's parameters; default ``problem.box.nominal``.
    plant, nominal : DynamicsExpressions, optional
        Symbolic plant / controller model; default the manipulator's derived model.
    backend : {"auto", "c", "numpy"}
    threads : int, optional
        OpenMP threads of the C backend (default: all cores).
    track_rho : bool
        Evaluate ``rho`` at every sample (``max_abs_rho`` and the recorded ``rho``); off saves
        about a fifth of the C kernel's time (``rho`` is then reported as 0).
    abort : float
        A run whose ``|e|`` or ``|de|`` exceeds this is stopped and marked ``"diverged"``.
    kernel : {"lanes", "scalar"}
        C backend variant: ``"lanes"`` advances 8 samples together so that the compiler vectorises
        across the batch (SIMD); ``"scalar"`` one sample at a time.  Same algorithm; results agree
        to round-off (sin/cos at the sample instants come from the addition theorem, re-synced
        with libm every 16 steps, in ``"lanes"``).

    Returns
    -------
    SimulationResult

    References
    ----------
    Paper eqs. (1), (8), (11)-(14), (36); DESIGN.md.
    """
    n = problem.n
    if controller is None:
        controller = controller_from_gains(problem.gains, "robust")
    if not isinstance(controller, (ComputedTorque, RobustComputedTorque, PDGravity)):
        raise InputError("controller", "a ComputedTorque, RobustComputedTorque or PDGravity",
                         controller)
    if control_update not in ("zoh", "stage"):
        raise InputError("control_update", "'zoh' or 'stage'", control_update)
    if backend not in ("auto", "c", "numpy"):
        raise InputError("backend", "'auto', 'c' or 'numpy'", backend)
    if kernel not in ("lanes", "scalar"):
        raise InputError("kernel", "'lanes' or 'scalar'", kernel)
    plant = plant or DynamicsExpressions.from_manipulator(problem.manipulator)
    nominal = nominal or plant
    if plant.n != n or nominal.n != n:
        raise InputError("plant", f"a model with {n} joints", plant.n)
    p = len(plant.theta)
    th0 = np.ascontiguousarray(problem.box.nominal if theta_nominal is None else theta_nominal,
                               dtype=float)
    if th0.shape != (p,):
        raise InputError("theta_nominal", f"a full parameter vector of shape ({p},)", th0.shape)
    theta = _validate_theta(th0 if theta_true is None else theta_true, p)
    B = theta.shape[0]
    tr0, tr1 = problem.trajectory.t_range
    t_final = float(tr1 if t_final is None else t_final)
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise InputError("dt", "a positive step [s]", dt)
    if not t_final > t0:
        raise InputError("t_final", f"a time > t0 = {t0}", t_final)
    n_steps = int(round((t_final - t0) / dt))
    if n_steps < 1 or abs(n_steps * dt - (t_final - t0)) > 1e-9 * max(1.0, t_final):
        raise InputError("dt", f"a step that divides t_final - t0 = {t_final - t0}", dt,
                         "Choose dt = (t_final - t0)/N")
    record_every = int(record_every) if record else 0
    if record and record_every < 1:
        raise InputError("record_every", "an integer >= 1", record_every)
    n_rec = n_steps // record_every + 1 if record else 0
    if record and n_rec * B * n * 4 * 8 > 2e9:
        raise InputError("record_every", "a stride keeping the recording under 2 GB", record_every,
                         "Increase record_every or pass record=False")

    def init(name, val):
        if val is None:
            return np.zeros((B, n))
        a = np.asarray(val, dtype=float)
        try:
            return np.broadcast_to(a, (B, n)).copy()
        except ValueError:
            raise InputError(name, f"an array of shape ({n},) or ({B}, {n})", a.shape) from None

    x0 = np.ascontiguousarray(np.concatenate([init("e0", e0), init("de0", de0)], axis=1))
    tgrid = t0 + 0.5 * dt * np.arange(2 * n_steps + 1)
    des = np.ascontiguousarray(np.concatenate(
        [problem.trajectory.q_d(tgrid), problem.trajectory.dq_d(tgrid),
         problem.trajectory.ddq_d(tgrid)], axis=1))
    dist_mode, dist_arr, dist_desc = 0, np.zeros(n), "none"
    if disturbance is not None:
        if not isinstance(disturbance, Disturbance):
            raise InputError("disturbance", "a Disturbance (Disturbance.paper(), .function(...))",
                             disturbance)
        dist_desc = disturbance.description
        if disturbance.kind == "worst_case":
            dist_mode, dist_arr = 2, np.broadcast_to(disturbance.amplitude, (n,)).astype(float)
        else:
            dist_mode = 1
            dist_arr = np.asarray(disturbance.func(tgrid), dtype=float)
            if dist_arr.shape != (tgrid.size, n):
                raise InputError("disturbance", f"a function returning shape (m, {n})",
                                 dist_arr.shape)
    dist_arr = np.ascontiguousarray(dist_arr)
    kvec = controller.k_vector(n)
    if s_tol is None:
        s_tol = default_s_tolerance(dt, kvec, _mu_min(plant, theta)) if np.any(kvec > 0) \
            else np.full(n, 1e-9)
    s_tol = np.ascontiguousarray(np.broadcast_to(np.asarray(s_tol, dtype=float), (n,)))
    tail_start = t0 + 0.5 * (t_final - t0) if tail_start is None else float(tail_start)
    tail_idx = int(np.ceil((tail_start - t0) / dt - 1e-9))
    cp = np.ascontiguousarray(controller.kernel_parameters(n))
    gamma = controller.gamma_vector(n)

    kern = None
    if backend in ("auto", "c"):
        kern = _compile_kernel(plant, nominal)
        if kern is None:
            why = _KERNEL_ERRORS.get((plant.key, nominal.key), "?")
            if backend == "c":
                raise NumericalError(f"C backend unavailable: {why}; use backend='numpy'")
            _warn_fallback(why)
    started = time.perf_counter()
    cpu_started = time.process_time()
    if kern is not None:
        used = "c" if kernel == "scalar" else "c-lanes"
        met = np.zeros((B, _N_MET, n))
        xf = np.zeros((B, 2 * n))
        status = np.zeros(B, dtype=np.int32)
        shp = (n_rec, B, n) if record else (1, 1, n)
        rec = [np.zeros(shp) for _ in range(4)]
        kern[kernel](B, n_steps, dt, float(t0), 1 if control_update == "zoh" else 0,
                   controller.kind_code, _ptr(cp), _ptr(theta), _ptr(th0), _ptr(des), dist_mode,
                   _ptr(dist_arr), _ptr(x0), _ptr(s_tol), tail_idx, float(abort), record_every,
                   n_rec, *[_ptr(r) for r in rec], _ptr(met), _ptr(xf),
                   status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                   int(threads or os.cpu_count() or 1), 1 if track_rho else 0)
        if not record:
            rec = [None] * 4
    else:
        used = "numpy"
        # overflow is possible with absurd (but finite) parameters or gains: such runs end as
        # "diverged" (non-finite state), without one NumPy warning per step
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            met, xf, status, rec = _simulate_numpy(
                plant, nominal, controller, theta, th0, des, dist_mode, dist_arr, x0, s_tol,
                tail_idx, float(abort), dt, float(t0), n_steps, control_update == "zoh",
                record_every, n_rec)
    elapsed = time.perf_counter() - started
    cpu = time.process_time() - cpu_started

    # a run whose metrics overflowed (e.g. |rho| or |tau| = inf at a finite state) is a numerical
    # failure of that run, never an "ok" run: mark it diverged at the end
    status = np.where((status == 0) & ~np.all(np.isfinite(met), axis=(1, 2)), n_steps + 1, status)
    m = {name: met[:, j, :] for j, name in enumerate(_MET)}
    last = m["last_exceed"]
    t_end = t0 + n_steps * dt
    reach_joint = np.where(last < 0, t0, last + dt)
    reach_joint = np.where(last >= t_end - 0.5 * dt, np.nan, reach_joint)
    reaching = np.where(np.any(np.isnan(reach_joint), axis=1), np.nan, np.max(reach_joint, axis=1))
    stat = np.where(status == 0, "ok", "diverged")
    reaching = np.where(stat == "ok", reaching, np.nan)
    t_rec = t0 + dt * record_every * np.arange(n_rec) if record else np.zeros(0)
    idx = 2 * record_every * np.arange(n_rec) if record else None
    return SimulationResult(
        t=t_rec, e=rec[0], de=rec[1], tau=rec[2], rho=rec[3],
        q_d=des[idx, :n] if record else None, dq_d=des[idx, n:2 * n] if record else None,
        iae=m["iae"], ise=m["ise"], itae=m["itae"], max_abs_e=m["max_abs_e"],
        max_abs_de=m["max_abs_de"], max_abs_S=m["max_abs_S"], max_abs_S_tail=m["max_abs_S_tail"],
        reaching_time=reaching, tv_tau=m["tv_tau"], sign_switches=m["sign_switches"],
        peak_tau=m["peak_tau"], max_abs_rho=m["max_abs_rho"], status=stat,
        e_final=xf[:, :n], de_final=xf[:, n:], s_tol=s_tol.copy(), gamma=gamma, dt=dt,
        t_final=t_final, n_steps=n_steps, control_update=control_update, backend=used,
        controller=controller.to_dict(), disturbance=dist_desc, elapsed_seconds=elapsed,
        meta={"cpu_seconds": cpu, "plant": plant.name, "nominal": nominal.name, "tail_start": tail_start,
              "backend_reason": ("requested" if backend == used else
                                 f"C kernel {kern['sha256'][:16]}" if kern is not None else
                                 "C kernel unavailable: "
                                 + _KERNEL_ERRORS.get((plant.key, nominal.key), "?")[:300]),
              "diverged_at_step": status.tolist() if np.any(status) else []})


def _simulate_numpy(plant, nominal, controller, theta, th0, des, dist_mode, dist_arr, x0, s_tol,
                    tail_idx, abort, dt, t0, n_steps, zoh, record_every, n_rec):
    """NumPy implementation of the kernel (same algorithm, vectorised over the batch)."""
    B, n = x0.shape[0], x0.shape[1] // 2
    pf = plant.numpy_functions
    nm = _nominal_model(nominal, th0)
    gam = controller.gamma_vector(n)
    th0b = th0[None, :]

    def rho0(x, d):
        e, de = x[:, :n], x[:, n:]
        q, dq = d[:n] + e, d[n:2 * n] + de
        M, h = pf.Mh(q, dq, theta)
        M0, h0 = nominal.numpy_functions.Mh(q, dq, th0b)
        dqr = d[n:2 * n] - gam * e
        ddqr = d[2 * n:] - gam * de
        Cr = pf.Cv(q, dq, dqr, theta)
        Cd = pf.Cv(q, dq, dq, theta)
        return (np.einsum("bij,bj->bi", M, ddqr) + Cr + (h - Cd) - h0
                - np.einsum("bij,j->bi", M0, d[2 * n:]))

    def ctrl(x, d):
        e, de = x[:, :n], x[:, n:]
        q, dq = d[:n] + e, d[n:2 * n] + de
        return controller.torque(e, de, q, dq, d[2 * n:], nm)

    def deriv(x, d, tau, taud):
        q, dq = d[:n] + x[:, :n], d[n:2 * n] + x[:, n:]
        M, h = pf.Mh(q, dq, theta)
        ddq = _solve(M, tau - h - taud)
        return np.concatenate([x[:, n:], ddq - d[2 * n:]], axis=1)

    met = np.zeros((B, _N_MET, n))
    met[:, 7, :] = -1.0
    rec = [np.zeros((n_rec, B, n)) for _ in range(4)] if record_every > 0 else [None] * 4
    x = x0.copy()
    status = np.zeros(B, dtype=np.int32)
    alive = np.ones(B, dtype=bool)
    ae_prev = S_prev = tau_prev = None
    for k in range(n_steps + 1):
        d0 = des[2 * k]
        t = t0 + k * dt
        rho = rho0(x, d0)
        if dist_mode == 2:
            taud = dist_arr * np.sign(rho)
        elif dist_mode == 1:
            taud = np.broadcast_to(dist_arr[2 * k], (B, n))
        else:
            taud = np.zeros((B, n))
        rho = rho + taud
        tau = ctrl(x, d0)
        ae, ade = np.abs(x[:, :n]), np.abs(x[:, n:])
        S = gam * x[:, :n] + x[:, n:]
        aS = np.abs(S)
        a = alive[:, None]
        if k > 0:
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
        ae_prev, S_prev, tau_prev = ae, S, tau
        if record_every > 0 and k % record_every == 0 and k // record_every < n_rec:
            r = k // record_every
            rec[0][r], rec[1][r], rec[2][r], rec[3][r] = x[:, :n], x[:, n:], tau, rho
        if k == n_steps:
            break
        dh, d1 = des[2 * k + 1], des[2 * k + 2]
        if dist_mode == 1:
            tdh, td1 = np.broadcast_to(dist_arr[2 * k + 1], (B, n)), np.broadcast_to(
                dist_arr[2 * k + 2], (B, n))
        else:
            tdh = td1 = taud
        k1 = deriv(x, d0, tau, taud)
        xs = x + 0.5 * dt * k1
        k2 = deriv(xs, dh, tau if zoh else ctrl(xs, dh), tdh)
        xs = x + 0.5 * dt * k2
        k3 = deriv(xs, dh, tau if zoh else ctrl(xs, dh), tdh)
        xs = x + dt * k3
        k4 = deriv(xs, d1, tau if zoh else ctrl(xs, d1), td1)
        xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        bad = alive & ~np.all(np.isfinite(xn) & (np.abs(xn) <= abort), axis=1)
        status[bad] = k + 1
        alive &= ~bad
        x = np.where(alive[:, None], xn, x)
    return met, x, status, rec


def rho_along(problem, result: SimulationResult, theta_true, index: int = 0) -> np.ndarray:
    """``rho(t)`` of one recorded run re-evaluated by ``rctc.bound.rho_numeric`` (an independent
    implementation) when that module is available, else the kernel's recorded values.

    Parameters
    ----------
    theta_true : (p,) array
        The full parameter vector of run ``index``.

    Returns
    -------
    (n_rec, n) array [N m] (without ``tau_d``: add the disturbance if there was one).
    """
    if result.e is None:
        raise InputError("result", "a SimulationResult with record=True", "record=False")
    from rctc.bound.engine import rho_numeric  # type: ignore
    th = np.asarray(theta_true, dtype=float)
    n = result.e.shape[-1]
    return rho_numeric(problem, th, result.t, result.e[:, index], result.de[:, index],
                       sigma=np.sign(result.dq[:, index]), tau_d=np.zeros((result.t.size, n)))


def rho_on_trajectory(problem, theta_true, t, *, plant: DynamicsExpressions | None = None,
                      theta_nominal=None) -> np.ndarray:
    """Mismatch ``rho`` on the desired trajectory (``e = de = 0``), without ``tau_d``.

    ``rho = (M - M0) ddq_d + (C - C0) dq_d + (F - F0) + (G - G0)`` at ``q = q_d(t)``; the Coulomb
    sign is ``sign(dq_d)`` for both (DESIGN.md).  Shape ``(len(t), B, n)`` [N m].
    """
    plant = plant or DynamicsExpressions.from_manipulator(problem.manipulator)
    th = _validate_theta(theta_true, len(plant.theta))
    th0 = np.asarray(problem.box.nominal if theta_nominal is None else theta_nominal, float)
    t = np.asarray(t, dtype=float)
    qd, dqd, ddqd = (f(t)[:, None, :] for f in (problem.trajectory.q_d, problem.trajectory.dq_d,
                                                problem.trajectory.ddq_d))
    fn = plant.numpy_functions
    with np.errstate(over="ignore", invalid="ignore"):  # overflow shows as inf/nan in the result
        M, h = fn.Mh(qd, dqd, th[None])
        M0, h0 = fn.Mh(qd, dqd, th0[None, None])
        return np.einsum("tbij,tbj->tbi", M - M0, np.broadcast_to(ddqd, M.shape[:-1])) + h - h0


# ----------------------------------------------------------------------------------------------
# empirical minimal k
# ----------------------------------------------------------------------------------------------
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


def _witness_thetas(problem, witness) -> list[np.ndarray]:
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


def minimal_k_empirical(problem, thetas=None, *, witness=None, t_final: float | None = None,
                        t0: float | None = None, dt: float = 1e-4, disturbance: Disturbance | str | None = "worst",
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
    if thetas is None:
        from rctc.sim.validation import DEFAULT_MAX_VERTICES, vertex_cases

        thetas = problem.box.full(vertex_cases(problem.box, max_vertices=DEFAULT_MAX_VERTICES,
                                               seed=0)[0])
    thetas = [np.atleast_2d(np.asarray(thetas, dtype=float))]
    wt = _witness_thetas(problem, witness)
    if wt:
        thetas.append(np.stack(wt))
    theta = np.concatenate(thetas, axis=0)
    if isinstance(disturbance, str):
        if disturbance == "worst":
            disturbance = Disturbance.worst_case(problem.disturbance_bound)
        elif disturbance == "none":
            disturbance = None
        else:
            raise InputError("disturbance", "a Disturbance, 'worst' or 'none'", disturbance)
    t0 = float(problem.trajectory.t_range[0] if t0 is None else t0)
    t_final = float(problem.trajectory.t_range[1] if t_final is None else t_final)
    if not t_final > t0:
        raise InputError("t_final", f"a time > t0 = {t0}", t_final)
    e0 = problem.e0 * 0 if e0 is None else e0
    de0 = problem.de0 * 0 if de0 is None else de0
    zero_start = not (np.any(np.asarray(e0) != 0) or np.any(np.asarray(de0) != 0))
    reach_by = t0 if (reach_by is None and zero_start) else (
        t0 + 0.5 * (t_final - t0) if reach_by is None else float(reach_by))
    plant = DynamicsExpressions.from_manipulator(problem.manipulator)
    mu = _mu_min(plant, theta)
    history: list = []
    d_man = np.zeros(n) if disturbance is None else (
        disturbance.amplitude if disturbance.kind == "worst_case" else
        np.max(np.abs(disturbance.func(np.linspace(t0, t_final, 2001))), axis=0))
    rho_m = rho_on_trajectory(problem, theta, np.linspace(t0, t_final, 4001))
    k_man_j = np.max(np.abs(rho_m), axis=(0, 1)) + d_man
    k_man = k_man_j if per_joint else float(np.max(k_man_j))

    def run(kvec):
        ctrl = RobustComputedTorque(problem.gains.kp, problem.gains.kv, np.asarray(kvec, float))
        tol = default_s_tolerance(dt, kvec, mu, beta=s_tol_beta)
        res = simulate(problem, ctrl, theta, t_final=t_final, t0=t0, dt=dt,
                       disturbance=disturbance, e0=e0, de0=de0, control_update=control_update,
                       record=False, s_tol=tol, tail_start=reach_by, backend=backend)
        viol = res.max_abs_S_tail / tol  # (B, n)
        ok = res.ok & np.all(viol <= 1.0, axis=1)
        history.append({"k": np.asarray(kvec).tolist(), "pass": bool(np.all(ok)),
                        "worst_ratio": float(np.max(np.where(res.ok[:, None], viol, np.inf)))})
        return bool(np.all(ok)), res, viol

    def bisect(make_k, hi):
        it = 0
        ok, res_hi, _ = run(make_k(hi))
        while not ok:
            hi *= 2.0
            it += 1
            if hi > 1e6 or it > 30:
                return None, None, None, it, None
            ok, res_hi, _ = run(make_k(hi))
        lo = 0.0
        ok0, _, _ = run(make_k(lo))
        it += 1
        if ok0:
            return 0.0, 0.0, res_hi, it, None
        while hi - lo > rel_tol * hi and it < max_iter:
            mid = 0.5 * (lo + hi)
            ok, res, _ = run(make_k(mid))
            it += 1
            if ok:
                hi, res_hi = mid, res
            else:
                lo = mid
        return hi, lo, res_hi, it, None

    base = float(np.max(problem.gains.k_vector(n))) if k_hi is None else float(k_hi)
    base = max(base, 1e-3)
    if not per_joint:
        k_emp, k_fail, res, iters, _ = bisect(lambda k: np.full(n, k), base)
        if k_emp is None:
            return MinimalKResult("not_found", "no passing gain up to 1e6", np.nan, np.nan, np.nan,
                                  k_man, False, iters, theta.shape[0], -1, [], dt, t_final,
                                  control_update, getattr(disturbance, "description", "none"),
                                  time.perf_counter() - started, history)
        rho_max = np.max(res.max_abs_rho, axis=1)
        worst = int(np.argmax(rho_max))
        k_sl = float(np.max(rho_max))
    else:
        hi_all = base
        while not run(np.full(n, hi_all))[0]:
            hi_all *= 2.0
            if hi_all > 1e6:
                return MinimalKResult("not_found", "no passing gain up to 1e6", np.nan, np.nan,
                                      np.nan, k_man, True, 0, theta.shape[0], -1, [], dt, t_final,
                                      control_update, getattr(disturbance, "description", "none"),
                                      time.perf_counter() - started, history)
        k_emp, k_fail, iters = np.zeros(n), np.zeros(n), 0
        for i in range(n):
            def mk(k, i=i):
                v = np.full(n, hi_all)
                v[i] = k
                return v
            hi, lo, _, it, _ = bisect(mk, hi_all)
            k_emp[i], k_fail[i] = hi, lo
            iters += it
        _, res, _ = run(k_emp)
        k_sl = np.max(res.max_abs_rho, axis=0)
        worst = [int(np.argmax(res.max_abs_rho[:, i])) for i in range(n)]
    msg = (f"k_emp = {np.round(k_emp, 4).tolist()} over {theta.shape[0]} parameter sets "
           f"(dt = {dt:g} s, horizon {t_final:g} s, disturbance "
           f"{getattr(disturbance, 'description', 'none')})")
    return MinimalKResult("ok", msg, k_emp, k_fail, k_sl, k_man, per_joint, iters, theta.shape[0],
                          worst, theta[worst].tolist() if np.ndim(worst) == 0 else
                          theta[worst].tolist(), dt, t_final, control_update,
                          getattr(disturbance, "description", "none"),
                          time.perf_counter() - started, history)
