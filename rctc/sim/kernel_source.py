"""C source of the simulator kernels, generated from the symbolic model.

``sympy.cse`` of ``M`` and ``C dq + G + F`` with sin/cos of sums of joint angles expanded, so that
one ``sincos`` per joint serves plant, nominal model and ``rho``; closed-form 2x2 solve or a small
LU.  Two entry points: ``rctc_simulate`` (one sample at a time, the reference) and
``rctc_simulate_lanes`` (``LANES`` samples in structure-of-arrays layout, vectorised by the
compiler, blocks run with OpenMP).  The whole time loop, the metrics (:data:`METRICS`, in this
order) and ``rho`` run in C.  Compilation, the on-disk cache and loading:
:mod:`rctc.sim.kernels`.
"""
from __future__ import annotations

import functools

import sympy as sp

from rctc.errors import NumericalError
from rctc.sim.expressions import DynamicsExpressions

__all__ = ["N_METRICS", "LANES", "METRICS", "c_source"]

N_METRICS = 12
LANES = 8  # samples advanced together by the lane-vectorised kernel
#: Names of the per-sample, per-joint metrics the kernels return, in their order.
METRICS = ("iae", "ise", "itae", "max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail",
           "last_exceed", "tv_tau", "sign_switches", "peak_tau", "max_abs_rho")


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
    sc = ({sp.sin(q): s for q, s in zip(ex.q, sn, strict=True)}
          | {sp.cos(q): c for q, c in zip(ex.q, cn, strict=True)})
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
    sub = dict(zip(ex.dq, dqs, strict=True)) | dict(zip(ex.theta, ths, strict=True))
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


def c_source(plant: DynamicsExpressions, nominal: DynamicsExpressions) -> str:
    """The complete C translation unit of the kernels for ``plant`` and the controller's
    ``nominal`` model (the nominal functions alias the plant's when both are the same model)."""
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
    return (_C_TEMPLATE.format(n=plant.n, p=len(plant.theta), nmet=N_METRICS,
                               functions="\n\n".join(funcs))
            + _C_TEMPLATE_V.format(lanes=LANES, vfunctions="\n\n".join(vfuncs)))
