"""The generic part of the generated numba module (:mod:`rctc.sim.fast`): batched dynamics and
the closed-loop RK4 kernel, written against the per-structure functions ``plant_dyn`` and
``nom_dyn`` (:func:`rctc.sim.numba_codegen.program_function`) and the constants ``N`` (joints),
``NP`` (parameters), ``NN = N*N``, ``NO = N*N + 3*N`` (outputs of ``dyn``: ``M`` row-major,
``C v``, ``G``, ``F``).  This text is data for the code generator (it is written into the
per-user cache together with the generated functions and compiled there by numba); the
semantics are documented in :func:`rctc.sim.closed_loop.simulate`.
"""
from __future__ import annotations

__all__ = ["KERNEL_TEMPLATE", "N_METRICS_TEMPLATE"]

N_METRICS_TEMPLATE = 12

KERNEL_TEMPLATE = r'''
_JIT = dict(cache=_RCTC_CACHE, nogil=True, error_model="numpy", boundscheck=False)
_JITI = dict(_JIT, inline="always")
NMET = 12
CHUNK = 64
SYNC = 16


@njit(**_JIT)
def sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


# sin and cos without a libm call, so that a loop over states vectorises: Cody-Waite reduction
# by pi/2 (three 33-bit pieces, exact products for |k| < 2**20) and musl's (fdlibm's) kernel
# polynomials on [-pi/4, pi/4] (errors below 1 ulp there); <= 2 ulp in all, tested against libm.
# Valid for |x| <= TRIG_MAX; larger or non-finite arguments go to libm (trig_fix).
TRIG_MAX = 1.0e5
_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TOINT = 6755399441055744.0     # 1.5 * 2**52: x + _TOINT - _TOINT rounds x to an integer


@njit(**_JITI)
def sincos_k(x):
    fn = (x * _INVPIO2 + _TOINT) - _TOINT
    r = ((x - fn * _PIO2_1) - fn * _PIO2_2) - fn * _PIO2_3
    z = r * r
    w = z * z
    rs = (8.33333333332248946124e-03 + z * (-1.98412698298579493134e-04 + z * 2.75573137070700676789e-06)
          + z * w * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10))
    s = r + z * r * (-1.66666666666666324348e-01 + z * rs)
    rc = (z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03
                                                 + z * 2.48015872894767294178e-05))
          + w * w * (-2.75573143513906633035e-07 + z * (2.08757232129817482790e-09
                                                         + z * -1.13596475577881948265e-11)))
    hz = 0.5 * z
    w1 = 1.0 - hz
    c = w1 + (((1.0 - w1) - hz) + z * rc)
    m = fn - 4.0 * math.floor(fn * 0.25)          # quadrant 0, 1, 2, 3
    odd = m == 1.0 or m == 3.0
    so = c if odd else s
    co = s if odd else c
    so = -so if m >= 2.0 else so
    co = -co if (m == 1.0 or m == 2.0) else co
    return so, co


@njit(**_JIT)
def trig(q, sn, cn):
    for i in range(N):
        x = q[i]
        if abs(x) <= TRIG_MAX:
            sn[i], cn[i] = sincos_k(x)
        else:
            sn[i] = math.sin(x)
            cn[i] = math.cos(x)


@njit(**_JIT)
def trig_lanes(w):
    # slots FQ.. of the work array -> sin at slots 0.., cos at N.. (vectorised), then libm for
    # the (rare) arguments outside [-TRIG_MAX, TRIG_MAX]: the same values as trig()
    for k in range(N * LANES):
        sv, cv = sincos_k(w[FQ * LANES + k])
        w[k] = sv
        w[N * LANES + k] = cv
    for k in range(N * LANES):
        x = w[FQ * LANES + k]
        if not abs(x) <= TRIG_MAX:
            w[k] = math.sin(x)
            w[N * LANES + k] = math.cos(x)


@njit(**_JIT)
def trig_from(q, qr, sr, cr, sn, cn):
    # sin, cos of q = qr + d from those of qr (addition theorem); Taylor series of sin d, cos d
    # for |d| < 0.05 (truncation < 0.05**9/9! ~ 5e-18, below round-off), libm otherwise
    for i in range(N):
        d = q[i] - qr[i]
        if abs(d) < 0.05:
            d2 = d * d
            sd = d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0
                                                                          + d2 * (1.0 / 362880.0)))))
            cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))))
        else:
            sd = math.sin(d)
            cd = math.cos(d)
        sn[i] = sr[i] * cd + cr[i] * sd
        cn[i] = cr[i] * cd - sr[i] * sd


@njit(**_JIT)
def chol_solve(A, b):
    # A (NN,) row-major symmetric positive definite: overwritten by its Cholesky factor L (lower
    # triangle); b overwritten by A^-1 b (forward and back substitution, no inverse).  A matrix
    # that is not positive definite gives NaN (sqrt of a negative pivot).
    for j in range(N):
        s = A[j * N + j]
        for k in range(j):
            s -= A[j * N + k] * A[j * N + k]
        d = math.sqrt(s) if s > 0.0 else math.nan
        A[j * N + j] = d
        for i in range(j + 1, N):
            s = A[i * N + j]
            for k in range(j):
                s -= A[i * N + k] * A[j * N + k]
            A[i * N + j] = s / d
    for i in range(N):
        s = b[i]
        for k in range(i):
            s -= A[i * N + k] * b[k]
        b[i] = s / A[i * N + i]
    for i in range(N - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, N):
            s -= A[k * N + i] * b[k]
        b[i] = s / A[i * N + i]


@njit(**_JIT)
def signs(dq, sg):
    for i in range(N):
        sg[i] = sgn(dq[i])


# ---------------------------------------------------------------------------------------------
# batched model terms (prange over chunks of CHUNK states: the work arrays are allocated once per
# chunk; every state is computed by the same instructions whatever the thread count)
# ---------------------------------------------------------------------------------------------
@njit(**_JIT)
def load_row(src, b, dst):
    for i in range(dst.shape[0]):
        dst[i] = src[b, i]


@njit(parallel=True, **_JIT)
def batch_terms(Q, DQ, V, SG, TH, OUT):
    B = Q.shape[0]
    for c in prange((B + CHUNK - 1) // CHUNK):
        sn = np.empty(N)
        cn = np.empty(N)
        q = np.empty(N)
        dq = np.empty(N)
        v = np.empty(N)
        sg = np.empty(N)
        th = np.empty(NP)
        o = np.empty(NO)
        for b in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
            load_row(Q, b, q)
            load_row(DQ, b, dq)
            load_row(V, b, v)
            load_row(SG, b, sg)
            load_row(TH, b, th)
            trig(q, sn, cn)
            plant_dyn(sn, cn, q, dq, v, sg, th, o)
            for k in range(NO):
                OUT[b, k] = o[k]


@njit(parallel=True, **_JIT)
def batch_forward(Q, DQ, TAU, TH, DDQ):
    B = Q.shape[0]
    for c in prange((B + CHUNK - 1) // CHUNK):
        sn = np.empty(N)
        cn = np.empty(N)
        q = np.empty(N)
        dq = np.empty(N)
        sg = np.empty(N)
        th = np.empty(NP)
        o = np.empty(NO)
        M = np.empty(NN)
        r = np.empty(N)
        for b in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
            load_row(Q, b, q)
            load_row(DQ, b, dq)
            load_row(TH, b, th)
            trig(q, sn, cn)
            signs(dq, sg)
            plant_dyn(sn, cn, q, dq, dq, sg, th, o)
            for i in range(N):
                r[i] = TAU[b, i] - o[NN + i] - o[NN + N + i] - o[NN + 2 * N + i]
            for k in range(NN):
                M[k] = o[k]
            chol_solve(M, r)
            for i in range(N):
                DDQ[b, i] = r[i]


@njit(parallel=True, **_JIT)
def batch_forward_lanes(Q, DQ, TAU, TH, DDQ):
    # batch_forward in structure-of-arrays blocks of LANES states (fwd_lanes: the program and the
    # Cholesky solve as one vectorised loop over the lanes; the same bits as batch_forward).
    # A short last block repeats its last state (results not stored).  TH of one row: shared
    # parameters, loaded once per chunk.
    B = Q.shape[0]
    nblk = (B + LANES - 1) // LANES
    per = CHUNK // LANES
    shared = TH.shape[0] == 1
    for c in prange((nblk + per - 1) // per):
        w = np.zeros(NWF * LANES)
        if shared:
            for k in range(NP):
                x = TH[0, k]
                for j in range(LANES):
                    w[(FTH + k) * LANES + j] = x
        for blk in range(c * per, min(nblk, (c + 1) * per)):
            b0 = blk * LANES
            for j in range(LANES):
                b = min(b0 + j, B - 1)
                for i in range(N):
                    w[(FQ + i) * LANES + j] = Q[b, i]
                    d = DQ[b, i]
                    w[(FDQ + i) * LANES + j] = d
                    w[(FSG + i) * LANES + j] = sgn(d)
                    w[(FTAU + i) * LANES + j] = TAU[b, i]
            if not shared:   # outside the loop above: that loop has no branch
                for j in range(LANES):
                    b = min(b0 + j, B - 1)
                    for k in range(NP):
                        w[(FTH + k) * LANES + j] = TH[b, k]
            trig_lanes(w)
            fwd_lanes(w)
            for j in range(min(LANES, B - b0)):
                for i in range(N):
                    DDQ[b0 + j, i] = w[(FOUT + i) * LANES + j]


@njit(parallel=True, **_JIT)
def batch_inverse(Q, DQ, DDQ, TH, TAU):
    B = Q.shape[0]
    for c in prange((B + CHUNK - 1) // CHUNK):
        sn = np.empty(N)
        cn = np.empty(N)
        q = np.empty(N)
        dq = np.empty(N)
        sg = np.empty(N)
        th = np.empty(NP)
        o = np.empty(NO)
        for b in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
            load_row(Q, b, q)
            load_row(DQ, b, dq)
            load_row(TH, b, th)
            trig(q, sn, cn)
            signs(dq, sg)
            plant_dyn(sn, cn, q, dq, dq, sg, th, o)
            for i in range(N):
                s = o[NN + i] + o[NN + N + i] + o[NN + 2 * N + i]
                for j in range(N):
                    s += o[i * N + j] * DDQ[b, j]
                TAU[b, i] = s


@njit(parallel=True, **_JIT)
def batch_rho(Q, DQ, DQR, DDQR, DDQD, SG, TH, TH0, RHO):
    # rho = M ddq_r + C dq_r + F + G - (M0 ddq_d + C0 dq + F0 + G0)   (without tau_d)
    B = Q.shape[0]
    for c in prange((B + CHUNK - 1) // CHUNK):
        sn = np.empty(N)
        cn = np.empty(N)
        q = np.empty(N)
        dq = np.empty(N)
        dqr = np.empty(N)
        sg = np.empty(N)
        th = np.empty(NP)
        th0 = np.empty(NP)
        o = np.empty(NO)
        o0 = np.empty(NO)
        for b in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
            load_row(Q, b, q)
            load_row(DQ, b, dq)
            load_row(DQR, b, dqr)
            load_row(SG, b, sg)
            load_row(TH, b, th)
            load_row(TH0, b, th0)
            trig(q, sn, cn)
            plant_dyn(sn, cn, q, dq, dqr, sg, th, o)
            nom_dyn(sn, cn, q, dq, dq, sg, th0, o0)
            for i in range(N):
                s = (o[NN + i] + o[NN + N + i] + o[NN + 2 * N + i]
                     - (o0[NN + i] + o0[NN + N + i] + o0[NN + 2 * N + i]))
                for j in range(N):
                    s += o[i * N + j] * DDQR[b, j] - o0[i * N + j] * DDQD[b, j]
                RHO[b, i] = s


# ---------------------------------------------------------------------------------------------
# closed loop: one flat function (numba calls that pass many arrays cost ~0.1-1 us each, so the
# RK4 stages are one loop over the four evaluation points and the control law is written once)
# ---------------------------------------------------------------------------------------------
@njit(parallel=True, **_JIT)
def simulate_batch(nsteps, dt, t0, hold, kind, cp, tmax, theta, th0, des, dist_mode, dist, x0,
                   stol, tail_start, abort_e, record_every, nrec, rec_e, rec_de, rec_tau,
                   rec_rho, met, xf, status, want_rho):
    # hold = 0: control re-evaluated at every RK4 stage; hold = m >= 1: the control computed at
    # steps 0, m, 2m, ... from the sampled state and held (zero-order hold over m steps).
    # Evaluation point st of a step: 0 = the sample instant t_n (state x; metrics, rho,
    # disturbance, control update), 1, 2 = t_n + dt/2, 3 = t_n + dt.
    B = theta.shape[0]
    stage = hold == 0
    wr = want_rho or dist_mode == 2
    ssign = cp[4 * N]
    phi = cp[4 * N + 1]
    for b in prange(B):
        th = theta[b]
        x = x0[b].copy()
        xs = np.empty(2 * N)
        kst = np.zeros((4, 2 * N))
        tau = np.zeros(N)
        taud = np.zeros(N)
        tds = np.zeros((4, N))
        rho = np.zeros(N)
        prev = np.zeros((3, N))
        q = np.empty(N)
        dq = np.empty(N)
        sn = np.empty(N)
        cn = np.empty(N)
        qr = np.empty(N)
        sr = np.empty(N)
        cr = np.empty(N)
        sg = np.empty(N)
        o = np.empty(NO)
        o0 = np.empty(NO)
        orr = np.empty(NO)
        a = np.empty(N)
        r = np.empty(N)
        M = np.empty(NN)
        m = met[b]
        m[:, :] = 0.0
        m[7, :] = -1.0
        status[b] = 0
        done = False
        for n in range(nsteps + 1):
            t = t0 + n * dt
            for st in range(4):
                di = 2 * n + (0 if st == 0 else (1 if st < 3 else 2))
                if st == 0:
                    for i in range(2 * N):
                        xs[i] = x[i]
                else:
                    c = 0.5 * dt if st < 3 else dt
                    for i in range(2 * N):
                        xs[i] = x[i] + c * kst[st - 1, i]
                for i in range(N):
                    q[i] = des[di, i] + xs[i]
                    dq[i] = des[di, N + i] + xs[N + i]
                    sg[i] = sgn(dq[i])
                if st == 0:
                    # sin, cos at the sample: libm every SYNC steps, in between the addition
                    # theorem from the previous sample (|q_n - q_{n-1}| ~ |dq| dt: Taylor branch)
                    if n % SYNC == 0:
                        for i in range(N):
                            sn[i] = math.sin(q[i])
                            cn[i] = math.cos(q[i])
                    else:
                        trig_from(q, qr, sr, cr, sn, cn)
                    for i in range(N):
                        qr[i] = q[i]
                        sr[i] = sn[i]
                        cr[i] = cn[i]
                else:
                    trig_from(q, qr, sr, cr, sn, cn)
                upd = stage or (st == 0 and n % hold == 0)
                if upd or (st == 0 and wr):
                    nom_dyn(sn, cn, q, dq, dq, sg, th0, o0)
                if upd:
                    # the control law at (xs, q, dq, sign(dq)), clipped to +-tmax
                    if kind == 3:
                        for i in range(N):
                            tau[i] = -cp[i] * xs[i] - cp[N + i] * xs[N + i] + o0[NN + N + i]
                    else:
                        for i in range(N):
                            a[i] = des[di, 2 * N + i] - cp[i] * xs[i] - cp[N + i] * xs[N + i]
                        for i in range(N):
                            s = o0[NN + i] + o0[NN + N + i] + o0[NN + 2 * N + i]
                            for j in range(N):
                                s += o0[i * N + j] * a[j]
                            S = cp[3 * N + i] * xs[i] + xs[N + i]
                            if kind == 1:
                                s += ssign * cp[2 * N + i] * sgn(S)
                            elif kind == 2:
                                rr = S / phi
                                rr = 1.0 if rr > 1.0 else (-1.0 if rr < -1.0 else rr)
                                s += ssign * cp[2 * N + i] * rr
                            tau[i] = s
                    for i in range(N):
                        if tau[i] > tmax[i]:
                            tau[i] = tmax[i]
                        elif tau[i] < -tmax[i]:
                            tau[i] = -tmax[i]
                plant_dyn(sn, cn, q, dq, dq, sg, th, o)
                if st == 0:
                    if not wr:
                        for i in range(N):
                            rho[i] = 0.0
                    else:
                        # rho = M ddq_r + C dq_r + F + G - (M0 ddq_d + C0 dq + F0 + G0)
                        for i in range(N):
                            a[i] = des[di, N + i] - cp[3 * N + i] * x[i]
                        plant_dyn(sn, cn, q, dq, a, sg, th, orr)
                        for i in range(N):
                            s = (orr[NN + i] + o[NN + N + i] + o[NN + 2 * N + i]
                                 - (o0[NN + i] + o0[NN + N + i] + o0[NN + 2 * N + i]))
                            for j in range(N):
                                s += (o[i * N + j] * (des[di, 2 * N + j] - cp[3 * N + j] * x[N + j])
                                      - o0[i * N + j] * des[di, 2 * N + j])
                            rho[i] = s
                    for i in range(N):
                        if dist_mode == 2:
                            taud[i] = dist[0, i] * sgn(rho[i])
                        elif dist_mode == 1:
                            taud[i] = dist[2 * n, i]
                        else:
                            taud[i] = 0.0
                        rho[i] += taud[i]
                        if dist_mode == 1 and n < nsteps:
                            tds[0, i] = taud[i]
                            tds[1, i] = dist[2 * n + 1, i]
                            tds[2, i] = dist[2 * n + 1, i]
                            tds[3, i] = dist[2 * n + 2, i]
                        else:
                            for j in range(4):
                                tds[j, i] = taud[i]
                    # metrics at t_n
                    for i in range(N):
                        ae = abs(x[i])
                        ade = abs(x[N + i])
                        S = cp[3 * N + i] * x[i] + x[N + i]
                        aS = abs(S)
                        if n > 0:
                            m[0, i] += 0.5 * dt * (ae + prev[0, i])
                            m[1, i] += 0.5 * dt * (ae * ae + prev[0, i] * prev[0, i])
                            m[2, i] += 0.5 * dt * (t * ae + (t - dt) * prev[0, i])
                            m[8, i] += abs(tau[i] - prev[2, i])
                            if S * prev[1, i] < 0:
                                m[9, i] += 1.0
                        if ae > m[3, i]:
                            m[3, i] = ae
                        if ade > m[4, i]:
                            m[4, i] = ade
                        if aS > m[5, i]:
                            m[5, i] = aS
                        if n >= tail_start and aS > m[6, i]:
                            m[6, i] = aS
                        if aS > stol[i]:
                            m[7, i] = t
                        if abs(tau[i]) > m[10, i]:
                            m[10, i] = abs(tau[i])
                        if abs(rho[i]) > m[11, i]:
                            m[11, i] = abs(rho[i])
                        prev[0, i] = ae
                        prev[1, i] = S
                        prev[2, i] = tau[i]
                    if record_every > 0 and n % record_every == 0 and n // record_every < nrec:
                        kk = n // record_every
                        for i in range(N):
                            rec_e[kk, b, i] = x[i]
                            rec_de[kk, b, i] = x[N + i]
                            rec_tau[kk, b, i] = tau[i]
                            rec_rho[kk, b, i] = rho[i]
                    if n == nsteps:
                        done = True
                        break
                # stage derivative: ddq = M^-1 (tau - C dq - G - F - tau_d)
                for i in range(NN):
                    M[i] = o[i]
                for i in range(N):
                    r[i] = tau[i] - o[NN + i] - o[NN + N + i] - o[NN + 2 * N + i] - tds[st, i]
                chol_solve(M, r)
                for i in range(N):
                    kst[st, i] = xs[N + i]
                    kst[st, N + i] = r[i] - des[di, 2 * N + i]
            if done:
                break
            bad = False
            for i in range(2 * N):
                v = x[i] + dt / 6.0 * (kst[0, i] + 2.0 * kst[1, i] + 2.0 * kst[2, i] + kst[3, i])
                xs[i] = v
                if not (abs(v) <= abort_e):
                    bad = True
            if bad:
                status[b] = n + 1
                break
            for i in range(2 * N):
                x[i] = xs[i]
        for i in range(2 * N):
            xf[b, i] = x[i]
'''


#: The generic part of the lanes closed loop (:mod:`rctc.sim.lanes_loop`): the block driver
#: ``cl_block`` (one per ``CLL`` runs, blocks in parallel), libm sin/cos (every ``SYNC`` samples
#: and for large angle steps) and recording, written against the generated ``cl_point``,
#: ``cl_keep``, ``cl_control``, ``cl_sample_rho``, ``cl_dist``, ``cl_metrics``, ``cl_stage``,
#: ``cl_solve0`` (both also sum the RK4 derivatives), ``cl_rk4`` and the slot constants ``L_<name>`` of
#: :func:`rctc.sim.lanes_loop.slots` (the text says ``LANES``; :mod:`rctc.sim.fast` substitutes
#: ``CLL``); the semantics and the order of every floating-point operation are
#: ``simulate_batch``'s.
LANES_LOOP_TEMPLATE = r'''
@njit(**_JIT)
def cl_trig_fix(w):
    # the lanes of cl_point whose |q - q_r| >= 0.05 (or not finite): sin d, cos d by libm
    for k in range(N * LANES):
        d = w[L_Q * LANES + k] - w[L_QR * LANES + k]
        if not abs(d) < 0.05:
            sd = math.sin(d)
            cd = math.cos(d)
            sr = w[L_SR * LANES + k]
            cr = w[L_CR * LANES + k]
            w[L_SN * LANES + k] = sr * cd + cr * sd
            w[L_CN * LANES + k] = cr * cd - sr * sd


@njit(**_JIT)
def cl_trig_libm(w):
    # every SYNC samples: sin, cos of q by libm
    for k in range(N * LANES):
        x = w[L_Q * LANES + k]
        w[L_SN * LANES + k] = math.sin(x)
        w[L_CN * LANES + k] = math.cos(x)


@njit(**_JITI)
def cl_record(w, b0, B, kk, rec_e, rec_de, rec_tau, rec_rho):
    for j in range(min(LANES, B - b0)):
        if w[L_ALV * LANES + j] > 0.0:
            for i in range(N):
                rec_e[kk, b0 + j, i] = w[(L_X + i) * LANES + j]
                rec_de[kk, b0 + j, i] = w[(L_X + N + i) * LANES + j]
                rec_tau[kk, b0 + j, i] = w[(L_TAU + i) * LANES + j]
                rec_rho[kk, b0 + j, i] = w[(L_RHO + i) * LANES + j]


@njit(**_JIT)
def cl_block(blk, nsteps, dt, t0, hold, kind, cp, tmax, theta, th0, des, dist_mode, dist, x0,
             stol, tail_start, abort_e, record_every, nrec, rec_e, rec_de, rec_tau, rec_rho, met,
             xf, status, wr):
    # LANES runs b0 .. b0 + LANES - 1 of simulate_batch (a short last block repeats run B - 1)
    B = theta.shape[0]
    stage = hold == 0
    b0 = blk * LANES
    w = np.zeros(L_NWL * LANES)
    for j in range(LANES):
        b = min(b0 + j, B - 1)
        for i in range(2 * N):
            w[(L_X + i) * LANES + j] = x0[b, i]
        for k in range(NP):
            w[(L_TH + k) * LANES + j] = theta[b, k]
            w[(L_TH0 + k) * LANES + j] = th0[k]
        w[L_ALV * LANES + j] = 1.0
    for k in range(N * LANES):
        w[(L_MET + 7 * N) * LANES + k] = -1.0
    for n in range(nsteps + 1):
        t = t0 + n * dt
        for st in range(4):
            di = 2 * n + (0 if st == 0 else (1 if st < 3 else 2))
            nbad = cl_point(w, des, di, 0.5 * dt if st < 3 else dt, st == 0)
            if st == 0 and n % SYNC == 0:
                cl_trig_libm(w)
            elif nbad > 0:
                cl_trig_fix(w)
            if st == 0:
                cl_keep(w)
            upd = stage or (st == 0 and n % hold == 0)
            if upd or (st == 0 and wr):
                cl_control(w, des, di, cp, tmax, kind, upd)
            if st == 0:
                if wr:
                    cl_sample_rho(w, des, di, cp)
                else:
                    for k in range(N * LANES):
                        w[L_RHO * LANES + k] = 0.0
                cl_dist(w, dist_mode, dist, n, nsteps)
                cl_metrics(w, cp, stol, n, t, dt, tail_start)
                if record_every > 0 and n % record_every == 0 and n // record_every < nrec:
                    cl_record(w, b0, B, n // record_every, rec_e, rec_de, rec_tau, rec_rho)
                if n == nsteps:
                    break
            cl_tdc(w, st)
            if st == 0 and wr:
                cl_solve0(w, des, di, st)
            else:
                cl_stage(w, des, di, st)
        if n == nsteps or cl_rk4(w, dt, abort_e, n) == 0:
            break
    for j in range(min(LANES, B - b0)):
        status[b0 + j] = int(w[L_ST * LANES + j])
        for i in range(2 * N):
            xf[b0 + j, i] = w[(L_X + i) * LANES + j]
        for k in range(NMET):
            for i in range(N):
                met[b0 + j, k, i] = w[(L_MET + k * N + i) * LANES + j]


@njit(parallel=True, **_JIT)
def simulate_lanes(nsteps, dt, t0, hold, kind, cp, tmax, theta, th0, des, dist_mode, dist, x0,
                   stol, tail_start, abort_e, record_every, nrec, rec_e, rec_de, rec_tau,
                   rec_rho, met, xf, status, want_rho):
    # simulate_batch for LANES runs per block (structure of arrays; the same bits per run); a
    # short last block repeats its last run (not stored); blocks in parallel
    B = theta.shape[0]
    wr = want_rho or dist_mode == 2
    for blk in prange((B + LANES - 1) // LANES):
        cl_block(blk, nsteps, dt, t0, hold, kind, cp, tmax, theta, th0, des, dist_mode, dist, x0,
                 stol, tail_start, abort_e, record_every, nrec, rec_e, rec_de, rec_tau, rec_rho,
                 met, xf, status, wr)
'''
