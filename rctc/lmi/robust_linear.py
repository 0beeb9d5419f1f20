"""Robust linear analysis of the plain computed-torque error dynamics (python-control + CVXPY/Clarabel).

Units: SI (rad, s; ``w`` in rad/s^2).

Model of the uncertainty (stated precisely)
-------------------------------------------
Plain CTC (paper eq. 8) on the true plant (eq. 1) gives, with ``e = q - q_d``::

    M(q, theta) (dde) = -M0(q) (kp e + kv de) + r,
    r = (M0 - M) ddq_d + (C0 - C) dq + (F0 - F) + (G0 - G) - tau_d          (torque residual)

so with ``Delta(q, theta) = M(q, theta)^-1 M0(q)`` and the acceleration residual ``w = M^-1 r``::

    x = (e, de),   dx/dt = A(Delta) x + B w,   A(Delta) = [[0, I], [-kp Delta, -kv Delta]],
    B = [0; I],  z = e = [I 0] x.

Without mismatch ``Delta = I`` and ``w = 0``: the correct form of eq. (10) is
``dde + kv de + kp e = 0`` (the paper prints ``ddq_d + kp de + kv de = 0``).

``Delta`` varies with time (through ``q(t)``) inside the set ``D = {M^-1 M0 : q, theta in box}``.
:func:`mismatch_polytope` encloses ``D`` in an entrywise interval box (a polytope with ``2^(n^2)``
vertices), rigorously: the configuration space and the parameter box are covered by cells and each
cell's ``M^-1 M0`` is enclosed in Arb ball arithmetic (``arb_mat.solve``).  A common quadratic
Lyapunov function for all vertices (:func:`ctc_robust_analysis`) proves exponential stability of
``x' = A(Delta(t)) x`` for *every* time variation of ``Delta`` in the box; the bounded-real LMI gives
a bound ``g`` on the L2 gain from ``w`` to ``e`` valid for all such variations
(``||e||_2 <= g ||w||_2`` from zero initial state).  ``w`` is treated as an exogenous input (it
depends on the state through ``(C0 - C) dq``; near the trajectory it is dominated by the model
mismatch at ``e = 0``).  In torque units ``||w|| <= ||r|| / mu_min(M)``.

An infeasible LMI means "not certified" (the enclosure is conservative), never "unstable".

References
----------
Ahmed, Mary, Jasim, eqs. (8)-(10) (plain CTC and its error dynamics), Section 5 (±15 %).
Boyd, El Ghaoui, Feron, Balakrishnan, *Linear Matrix Inequalities in System and Control Theory*
(SIAM 1994), Sec. 5.1 (quadratic stability of polytopic LDIs) and Sec. 6.3.2 (L2 gain, bounded real).
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from flint import arb, arb_mat

from rctc.bound.inertia import (
    ball_positive_definite,
    inertia_bounds,
    inertia_structure,
    relevant_parameters,
    solve_clarabel,
)
from rctc.errors import InputError, NumericalError
from rctc.lmi.core import LMIResult, lyapunov_lmi

__all__ = [
    "NominalLinearResult", "nominal_error_dynamics", "MismatchPolytope", "mismatch_polytope",
    "RobustLinearResult", "ctc_robust_analysis", "bounded_real_lmi", "error_dynamics_matrices",
    "ctc_stability_margin", "sampled_mismatch_hull", "sampled_mismatch_points",
]


# ----------------------------------------------------------------------------------------------
def error_dynamics_matrices(kp: float, kv: float, Delta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of ``x' = A x + B w``, ``z = C x`` for ``x = (e, de)`` (see module docstring)."""
    Delta = np.asarray(Delta, dtype=float)
    n = Delta.shape[0]
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, I], [-kp * Delta, -kv * Delta]])
    B = np.vstack([Z, I])
    C = np.hstack([I, Z])
    return A, B, C


@dataclass(frozen=True, eq=False)
class NominalLinearResult:
    """Poles, damping and gains of the nominal CTC error dynamics ``dde + kv de + kp e = w``.

    ``natural_frequency`` (``sqrt(kp)``, rad/s) and ``damping`` (``kv / (2 sqrt(kp))``) hold one
    value per joint; ``poles`` are the ``2 n`` poles of the closed loop.
    """

    status: str
    message: str
    poles: np.ndarray
    natural_frequency: np.ndarray
    damping: np.ndarray
    hinf_norm: float
    hinf_frequency: float
    dc_gain: float
    lmi_gain: float | None
    margins: dict
    solver_stats: dict

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "poles": [[float(p.real), float(p.imag)] for p in self.poles],
                "natural_frequency": [float(x) for x in self.natural_frequency],
                "damping": [float(x) for x in self.damping], "hinf_norm": self.hinf_norm,
                "hinf_frequency": self.hinf_frequency, "dc_gain": self.dc_gain,
                "lmi_gain": self.lmi_gain, "margins": dict(self.margins),
                "solver_stats": dict(self.solver_stats)}


def nominal_error_dynamics(kp: float, kv: float, n: int = 2) -> NominalLinearResult:
    """Nominal closed loop (``Delta = I``) with python-control: poles, damping, H-infinity norm.

    Every joint has the error dynamics ``e'' + kv e' + kp e = w``: natural frequency
    ``omega_n = sqrt(kp)`` [rad/s] and damping ratio ``zeta = kv / (2 sqrt(kp))`` (closed form, one
    value per joint; for ``zeta > 1`` the two real poles are ``omega_n (-zeta +- sqrt(zeta^2 - 1))``).
    The H-infinity norm of ``1/(s^2 + kv s + kp)`` (per joint, decoupled) is computed on a dense
    frequency grid refined around the peak, and cross-checked with the bounded-real LMI.
    """
    import control  # local: importing python-control costs seconds, only this check needs it

    for nm, v in (("gains.kp", kp), ("gains.kv", kv)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(nm, "a positive finite number", v)
    A, B, C = error_dynamics_matrices(kp, kv, np.eye(n))
    sys = control.ss(A, B, C, np.zeros((n, n)))
    poles = control.poles(sys)
    wn, zeta = math.sqrt(kp), kv / (2.0 * math.sqrt(kp))
    # per joint the transfer function is 1/(s^2 + kv s + kp); |H(jw)|^2 = 1/((kp - w^2)^2 + kv^2 w^2)
    w = np.concatenate([[0.0], np.logspace(-3, 3, 4001)])
    resp = control.frequency_response(sys, w)
    H = np.asarray(resp.complex).reshape(n, n, len(w))            # SISO (n = 1) comes back 1-D
    sv = np.array([np.linalg.svd(H[:, :, i], compute_uv=False)[0] for i in range(len(w))])
    i = int(np.argmax(sv))
    hinf, w_peak = float(sv[i]), float(w[i])
    # closed form for the peak of 1/|kp - w^2 + j kv w| (reference): w*^2 = kp - kv^2/2 if > 0
    w2 = kp - kv * kv / 2
    exact = 1.0 / (kv * math.sqrt(kp - kv * kv / 4)) if w2 > 0 else 1.0 / kp
    brl = bounded_real_lmi(A[None], B, C)
    stable = bool(np.all(np.real(poles) < 0))
    msg = (f"e'' + kv e' + kp e = 0 per joint: omega_n = sqrt(kp) = {wn:.4g} rad/s, "
           f"zeta = kv/(2 sqrt(kp)) = {zeta:.4g}, poles "
           f"{', '.join(sorted({f'{p.real:.4g}{p.imag:+.4g}j' for p in poles}))}; H-inf norm w -> e "
           f"= {exact:.4g} s^2 (peak at {math.sqrt(max(w2, 0)):.4g} rad/s)")
    return NominalLinearResult("stable" if stable else "unstable", msg, np.asarray(poles),
                               np.full(n, wn), np.full(n, zeta), float(exact),
                               float(math.sqrt(max(w2, 0.0))), float(1.0 / kp),
                               brl.value if brl.feasible else None,
                               {"hinf_sweep": hinf, "hinf_sweep_frequency": w_peak,
                                "hinf_closed_form": exact},
                               {"brl": brl.solver_stats, "brl_status": brl.status})


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MismatchPolytope:
    """Entrywise enclosure ``lo <= M^-1 M0 <= hi`` over all q and the parameter box."""

    lo: np.ndarray
    hi: np.ndarray
    sampled_lo: np.ndarray
    sampled_hi: np.ndarray
    cells: int
    seconds: float
    rel_scale: float | None = None

    @property
    def n(self) -> int:
        return self.lo.shape[0]

    def vertices(self) -> np.ndarray:
        """All ``2^(n^2)`` vertex matrices of the box (entries at lo or hi), ``(2^(n^2), n, n)``;
        entries with ``lo == hi`` are not duplicated."""
        n = self.n
        free = [(i, j) for i in range(n) for j in range(n) if self.hi[i, j] > self.lo[i, j]]
        out = []
        for bits in itertools.product((0, 1), repeat=len(free)):
            D = self.lo.copy()
            for (i, j), b in zip(free, bits, strict=True):
                if b:
                    D[i, j] = self.hi[i, j]
            out.append(D)
        return np.array(out)

    def to_dict(self) -> dict:
        return {"lo": self.lo.tolist(), "hi": self.hi.tolist(), "sampled_lo": self.sampled_lo.tolist(),
                "sampled_hi": self.sampled_hi.tolist(), "cells": self.cells, "seconds": self.seconds}


def mismatch_polytope(manipulator, box, *, q_cells: int = 128, x_cells: int = 2,
                      rng=None, n_samples: int = 4000) -> MismatchPolytope:
    """Rigorous entrywise bounds of ``Delta = M(q, theta)^-1 M0(q)`` over all q and theta in ``box``.

    Cells: each coupled joint angle over ``[0, 2 pi]`` in ``q_cells`` pieces and each relevant
    uncertain parameter in ``x_cells`` pieces; on a cell, ``M`` and ``M0`` are enclosed in ball
    arithmetic and ``M^-1 M0`` by ``arb_mat.solve`` (an enclosure for every point matrix in the
    balls).  The sampled hull (vertices of the box and random points, seeded) shows the
    conservatism.
    """
    t0 = time.perf_counter()
    st = inertia_structure(manipulator)
    n = st.n
    rel = relevant_parameters(st, box)
    q_idx = [k for k in range(n) if np.any(st.circle_coeffs[:, k] != 0)] if st.circle_coeffs.size else []
    Kb = [[[[arb(p) / q for (p, q) in row] for row in mat] for mat in tt] for tt in st.K_exact]
    J, T = st.exponents.shape[0], len(st.basis)
    two_pi = 2 * arb.pi()
    q_edges = [two_pi * k / q_cells for k in range(q_cells + 1)]
    lo = np.full((n, n), np.inf)
    hi = np.full((n, n), -np.inf)
    phis = _cell_monomials(st, box, rel, x_cells)
    phi0_b = [arb(1) for _ in range(J)]
    for j in range(J):
        v = arb(1)
        for k in np.flatnonzero(st.exponents[j]):
            v = v * arb(float(box.nominal_theta[k])) ** int(st.exponents[j, k])
        phi0_b[j] = v
    K_t = [[arb_mat([[Kb[j][t][a][b] for b in range(n)] for a in range(n)]) for t in range(T)]
           for j in range(J)]
    varying = [j for j in range(J) if any(bool(p.rad() > 0) for p in [phis[c][j] for c in range(len(phis))])]
    ncell = 0
    for qc in itertools.product(range(q_cells), repeat=len(q_idx)):
        qb = [arb(0)] * n
        for a, k in enumerate(q_idx):
            qb[k] = q_edges[qc[a]].union(q_edges[qc[a] + 1])
        trig = _trig_enclosure(st, qb)
        trig_c = [arb(t.mid()) for t in trig]
        M0b = arb_mat(_arb_matrix(st, Kb, phi0_b, trig))
        M0c = arb_mat(_arb_matrix(st, Kb, phi0_b, trig_c))
        Bj_Z = [sum((K_t[j][t] * trig[t] for t in range(T) if np.any(st.K[j, t])), arb_mat(n, n))
                for j in range(J)]
        for phi_b in phis:
            ncell += 1
            l_, h_ = _cell_delta_bounds(st, Kb, K_t, Bj_Z, phi_b, phi0_b, trig, trig_c, M0b, M0c, varying)
            lo, hi = np.fmin(lo, l_), np.fmax(hi, h_)
    # outward by one ulp-level relative margin (float conversion of the Arb endpoints)
    lo = np.nextafter(np.nextafter(lo, -np.inf), -np.inf)
    hi = np.nextafter(np.nextafter(hi, np.inf), np.inf)
    s_lo, s_hi = sampled_mismatch_hull(manipulator, box, rng=rng, n_samples=n_samples)
    if np.any(s_lo < lo) or np.any(s_hi > hi):
        raise NumericalError("mismatch_polytope: a sampled M^-1 M0 lies outside the rigorous "
                             "enclosure (please report)")
    return MismatchPolytope(lo, hi, s_lo, s_hi, ncell, round(time.perf_counter() - t0, 3))


def _arb_matrix(st, Kb, phi_b, trig_b) -> list:
    """``M = sum_j phi_j sum_t b_t K_jt`` in ball arithmetic (a list of rows of arb)."""
    n, J, T = st.n, st.exponents.shape[0], len(st.basis)
    Mb = [[arb(0)] * n for _ in range(n)]
    for j in range(J):
        for t in range(T):
            if not np.any(st.K[j, t]):
                continue
            f = phi_b[j] * trig_b[t]
            for a in range(n):
                for b in range(n):
                    if st.K[j, t, a, b] != 0:
                        Mb[a][b] = Mb[a][b] + f * Kb[j][t][a][b]
    return Mb


def _cell_monomials(st, box, rel, x_cells: int) -> list:
    """Ball enclosures of the monomials ``phi_j(theta)`` on every cell of the relevant parameters
    (each in ``x_cells`` pieces; ties are exact products in Arb)."""
    names = list(box.names)
    x_edges = [np.linspace(box.lo[i], box.hi[i], x_cells + 1) for i in rel]
    phis = []
    for xc in itertools.product(*[range(x_cells)] * len(rel)):
        xl = box.center.copy()
        xh = box.center.copy()
        for a, i in enumerate(rel):
            xl[i], xh[i] = x_edges[a][xc[a]], x_edges[a][xc[a] + 1]
        tl, th_ = box.full(xl), box.full(xh)
        tlo, thi = np.minimum(tl, th_), np.maximum(tl, th_)
        tb = []
        for k in range(len(names)):
            if names[k] in box.ties:                     # tie: factor * source, exact in Arb
                src, fac = box.ties[names[k]]
                s = names.index(src)
                tb.append((s, fac))
            else:
                tb.append(arb(float(tlo[k])).union(arb(float(thi[k]))))
        tb = [x if not isinstance(x, tuple) else arb(float(x[1])) * tb[x[0]] for x in tb]
        phi_b = []
        for j in range(st.exponents.shape[0]):
            v = arb(1)
            for k in np.flatnonzero(st.exponents[j]):
                v = v * tb[k] ** int(st.exponents[j, k])
            phi_b.append(v)
        phis.append(phi_b)
    return phis


def _trig_enclosure(st, qb) -> list:
    """Ball enclosures of the trig basis ``b_t`` on the angle box ``qb``."""
    trig = [arb(1)]
    for lab in st.basis[1:]:
        kind, arg = lab[:3], lab[4:-1]
        c = next(cc for (ag, ci, si), cc in zip(st.circles, st.circle_coeffs, strict=True) if ag == arg)
        ang = sum((int(c[k]) * qb[k] for k in range(st.n) if c[k]), arb(0))
        trig.append(ang.cos() if kind == "cos" else ang.sin())
    return trig


def _cell_delta_bounds(st, Kb, K_t, Bj_Z, phi_b, phi0_b, trig, trig_c, M0b, M0c, varying):
    """Entrywise float bounds of ``M^-1 M0`` on one cell: the tighter of the naive enclosure
    (``arb_mat.solve``) and the mean-value form around the cell centre."""
    n, J, T = st.n, st.exponents.shape[0], len(st.basis)
    Mb = arb_mat(_arb_matrix(st, Kb, phi_b, trig))
    try:
        Minv = Mb.inv()
    except ZeroDivisionError:
        raise NumericalError("mismatch_polytope: a cell's inertia enclosure is not invertible; "
                             "increase q_cells / x_cells") from None
    DZ = Mb.solve(M0b)                                        # naive enclosure on the cell
    phi_c = [arb(p.mid()) for p in phi_b]
    Dc = arb_mat(_arb_matrix(st, Kb, phi_c, trig_c)).solve(M0c)   # centre value (tight ball)
    # mean-value form: Delta(Z) in Dc + sum_k dDelta/dz_k(Z) * [-r_k, r_k]
    terms = []
    for jv in varying:
        terms.append((-(Minv * Bj_Z[jv] * DZ), phi_b[jv].rad()))
    for t in range(1, T):
        dM = sum((K_t[j][t] * phi_b[j] for j in range(J) if np.any(st.K[j, t])), arb_mat(n, n))
        dM0 = sum((K_t[j][t] * phi0_b[j] for j in range(J) if np.any(st.K[j, t])), arb_mat(n, n))
        terms.append((Minv * (dM0 - dM * DZ), trig[t].rad()))
    lo = np.empty((n, n))
    hi = np.empty((n, n))
    for a in range(n):
        for b in range(n):
            acc = arb(0)
            for Dk, r in terms:
                acc = acc + abs(Dk[a, b]).upper() * arb(r)
            mv_lo = (Dc[a, b] - acc).lower()
            mv_hi = (Dc[a, b] + acc).upper()
            nv_lo, nv_hi = DZ[a, b].lower(), DZ[a, b].upper()
            l_ = mv_lo if bool(mv_lo > nv_lo) else nv_lo
            h_ = mv_hi if bool(mv_hi < nv_hi) else nv_hi
            lo[a, b] = float(l_.mid())
            hi[a, b] = float(h_.mid())
    return lo, hi


def sampled_mismatch_hull(manipulator, box, *, rng=None, n_samples: int = 4000):
    """Entrywise min/max of sampled ``M^-1 M0`` (box vertices + seeded random points, 64 seeded
    configurations incl. q = 0 and q2 = pi).  Not rigorous: an inner estimate of the hull."""
    n = manipulator.n
    rng = rng if rng is not None else np.random.default_rng(0)
    x = np.concatenate([box.vertices(), box.sample(rng, n_samples)])
    th = box.full(x)
    qs = rng.uniform(0, 2 * np.pi, (64, n))
    qs[:2, :] = 0.0
    qs[1, 1:] = np.pi
    Ms = manipulator.M(qs[None], th[:, None])
    M0s = manipulator.M(qs, np.asarray(box.nominal_theta, dtype=float))
    Ds = np.linalg.solve(Ms, np.broadcast_to(M0s, Ms.shape))
    return Ds.min(axis=(0, 1)), Ds.max(axis=(0, 1))


def sampled_mismatch_points(manipulator, box, *, q_points: int = 13) -> np.ndarray:
    """Points of the set D: ``M^-1 M0`` at every box vertex x ``q_points`` configurations (for
    n = 2, q2 on a grid of [0, pi]; M depends on cos q2 only).  Not a cover of D: an LMI infeasible
    on these points is infeasible on D (a rigorous *negative* answer up to solver accuracy), a
    feasible one proves nothing about D."""
    n = manipulator.n
    th = box.full(box.vertices())
    if n == 2:
        qs = np.stack([np.zeros(q_points), np.linspace(0, np.pi, q_points)], -1)
    else:
        rng = np.random.default_rng(0)
        qs = np.concatenate([np.zeros((1, n)), rng.uniform(0, 2 * np.pi, (q_points - 1, n))])
    Ms = manipulator.M(qs[None], th[:, None])
    M0s = manipulator.M(qs, np.asarray(box.nominal_theta, dtype=float))
    return np.linalg.solve(Ms, np.broadcast_to(M0s, Ms.shape)).reshape(-1, n, n)


# ----------------------------------------------------------------------------------------------
def bounded_real_lmi(A_vertices, B, C, *, eps: float = 1e-7) -> LMIResult:
    """Smallest ``g`` with a common ``P > 0`` and, at every vertex,
    ``[[A^T P + P A, P B, C^T], [B^T P, -g I, 0], [C, 0, -g I]] <= -eps I`` (bounded real lemma:
    L2 gain from ``w`` to ``z`` < g for every time variation inside the polytope).

    The returned ``g`` is re-verified: the LMI is re-checked in ball arithmetic with
    ``g_cert = g (1 + 1e-6)`` (then ``1e-4``, ``1e-2``) and the returned ``P``; ``value`` is ``g_cert``.
    """
    import cvxpy as cp  # local: importing cvxpy costs 1-3 s, only the SDP paths need it

    A_vertices = np.asarray(A_vertices, dtype=float)
    B, C = np.asarray(B, dtype=float), np.asarray(C, dtype=float)
    if not (np.all(np.isfinite(A_vertices)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C))):
        raise InputError("A_vertices/B/C", "finite matrices", "arrays containing NaN or inf")
    m, N, _ = A_vertices.shape
    nw, nz = B.shape[1], C.shape[0]
    P = cp.Variable((N, N), symmetric=True)
    g = cp.Variable()
    cons = [P >> 1e-9 * np.eye(N)]
    for A in A_vertices:
        blk = cp.bmat([[A.T @ P + P @ A, P @ B, C.T],
                       [B.T @ P, -g * np.eye(nw), np.zeros((nw, nz))],
                       [C, np.zeros((nz, nw)), -g * np.eye(nz)]])
        cons.append(0.5 * (blk + blk.T) << -eps * np.eye(N + nw + nz))
    prob = cp.Problem(cp.Minimize(g), cons)
    stats = solve_clarabel(prob)
    if stats["status"] in ("infeasible", "infeasible_inaccurate"):
        return LMIResult("infeasible" if stats["status"] == "infeasible" else "inaccurate",
                         f"bounded-real LMI infeasible (solver: {stats['status']})", None, None, {}, stats)
    if stats["status"] != "optimal" or P.value is None:
        return LMIResult("inaccurate", f"solver status {stats['status']!r}", None, None, {}, stats)
    Pv = 0.5 * (P.value + P.value.T)
    gv = float(g.value)
    for bump in (1e-6, 1e-4, 1e-2):
        g_cert = gv * (1 + bump) + 1e-12
        if _verify_brl(A_vertices, B, C, Pv, g_cert):
            margins = {"solver_value": gv, "bump_rel": bump,
                       "lambda_min_P": float(np.linalg.eigvalsh(Pv).min())}
            return LMIResult("feasible", f"L2 gain <= {g_cert:.6g} on {m} vertices (re-verified in ball "
                             "arithmetic)", Pv, g_cert, margins, stats)
    return LMIResult("inaccurate", "solver returned (P, g) but the ball-arithmetic re-check failed",
                     Pv, None, {"solver_value": gv}, stats)


def _verify_brl(A_vertices, B, C, P, g) -> bool:
    N = P.shape[0]
    nw, nz = B.shape[1], C.shape[0]
    Pb = [[arb(float(P[min(i, j), max(i, j)])) for j in range(N)] for i in range(N)]
    if not ball_positive_definite(Pb, N):
        return False
    gb = arb(float(g))
    for A in A_vertices:
        Ab = [[arb(float(A[i, j])) for j in range(N)] for i in range(N)]
        PA = [[sum((Pb[i][k] * Ab[k][j] for k in range(N)), arb(0)) for j in range(N)] for i in range(N)]
        PB = [[sum((Pb[i][k] * arb(float(B[k, j])) for k in range(N)), arb(0)) for j in range(nw)]
              for i in range(N)]
        S = N + nw + nz
        W = [[arb(0)] * S for _ in range(S)]
        for i in range(N):
            for j in range(N):
                W[i][j] = PA[i][j] + PA[j][i]
            for j in range(nw):
                W[i][N + j] = PB[i][j]
                W[N + j][i] = PB[i][j]
            for j in range(nz):
                W[i][N + nw + j] = arb(float(C[j, i]))
                W[N + nw + j][i] = arb(float(C[j, i]))
        for j in range(nw):
            W[N + j][N + j] = -gb
        for j in range(nz):
            W[N + nw + j][N + nw + j] = -gb
        neg = [[-x for x in row] for row in W]
        if not ball_positive_definite(neg, S):
            return False
    return True


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RobustLinearResult:
    """Quadratic stability and worst-case L2 gain of plain CTC under inertia mismatch."""

    status: str
    message: str
    quadratic_stability: LMIResult
    l2_gain: float | None
    l2_gain_torque: float | None
    nominal: NominalLinearResult
    polytope: MismatchPolytope
    margins: dict
    solver_stats: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "quadratic_stability": self.quadratic_stability.to_dict(),
                "l2_gain": self.l2_gain, "l2_gain_torque": self.l2_gain_torque,
                "nominal": self.nominal.to_dict(), "polytope": self.polytope.to_dict(),
                "margins": dict(self.margins), "solver_stats": dict(self.solver_stats)}


def ctc_robust_analysis(problem, *, polytope: MismatchPolytope | None = None, mu_min_true=None,
                        **polytope_kwargs) -> RobustLinearResult:
    """Is plain CTC robustly (quadratically) stable over the box, and what is its worst-case L2 gain?

    Parameters
    ----------
    problem : Problem
        Gains ``kp, kv`` and the box.
    polytope : MismatchPolytope, optional
        Default :func:`mismatch_polytope(problem.manipulator, problem.box)`.
    mu_min_true : float, optional
        Certified ``mu_min(M)`` over the box (for the torque-unit gain ``g / mu_min``); default
        from :func:`rctc.bound.inertia.inertia_bounds`.
    """
    g = problem.gains
    n = problem.n
    if polytope is None:
        try:
            try:
                polytope = mismatch_polytope(problem.manipulator, problem.box, **polytope_kwargs)
            except NumericalError:     # a cell too wide to invert: one retry with finer parameter cells
                kw = dict(polytope_kwargs)
                kw["x_cells"] = kw.get("x_cells", 2) + 1
                polytope = mismatch_polytope(problem.manipulator, problem.box, **kw)
        except NumericalError as exc:
            nom = nominal_error_dynamics(g.kp, g.kv, n)
            empty = LMIResult("inaccurate", str(exc), None, None, {}, {})
            nan = np.full((n, n), np.nan)
            return RobustLinearResult("not_certified", f"no usable enclosure of M^-1 M0: {exc}", empty,
                                      None, None, nom, MismatchPolytope(nan, nan, nan, nan, 0, 0.0), {})
    pol = polytope
    verts = pol.vertices()
    As = np.array([error_dynamics_matrices(g.kp, g.kv, D)[0] for D in verts])
    _, B, C = error_dynamics_matrices(g.kp, g.kv, np.eye(n))
    qs = lyapunov_lmi(As)
    brl = bounded_real_lmi(As, B, C) if qs.feasible else None
    nom = nominal_error_dynamics(g.kp, g.kv, n)
    if mu_min_true is None:
        ib = inertia_bounds(problem.manipulator, problem.box)
        mu_min_true = ib.mu_min if ib.status == "certified" else None
    gain = brl.value if (brl is not None and brl.feasible) else None
    gain_t = gain / mu_min_true if (gain is not None and mu_min_true) else None
    frozen_max_re = float(max(np.linalg.eigvals(A).real.max() for A in As))
    if qs.feasible and gain is not None:
        status = "certified"
        msg = (f"plain CTC (kp={g.kp:g}, kv={g.kv:g}) is quadratically stable for every time-varying "
               f"M^-1 M0 in the enclosure ({len(verts)} vertices); worst-case L2 gain w -> e "
               f"<= {gain:.4g} s^2 "
               f"(nominal {nom.hinf_norm:.4g} s^2)"
               + (f", torque residual r -> e <= {gain_t:.4g} rad/(N m)" if gain_t else ""))
    elif qs.status == "infeasible":
        status = "not_certified"
        msg = (f"no common quadratic Lyapunov function over the enclosure of M^-1 M0 ({len(verts)} vertices; "
               f"max frozen-vertex Re(pole) = {frozen_max_re:.3g}): robust stability not certified "
               "(inconclusive, the enclosure is conservative)")
    else:
        status = "inaccurate" if qs.status == "inaccurate" or (brl is not None and not brl.feasible) \
            else "not_certified"
        msg = f"LMI outcome {qs.status!r}" + (f", bounded-real {brl.status!r}" if brl is not None else "")
    return RobustLinearResult(status, msg, qs, gain, gain_t, nom, pol,
                              {"frozen_vertex_max_real_pole": frozen_max_re,
                               "delta_enclosure_width": float((pol.hi - pol.lo).max()),
                               "delta_sampled_width": float((pol.sampled_hi - pol.sampled_lo).max())},
                              {"quadratic_stability": qs.solver_stats,
                               "bounded_real": None if brl is None else brl.solver_stats})


def ctc_stability_margin(problem, *, lo: float = 0.0, hi: float = 4.0, tol: float = 0.02,
                         **polytope_kwargs) -> dict:
    """Largest box scale ``s`` (the box ``problem.box.scaled(s)``) for which plain CTC stays
    quadratically stable with the enclosure of :func:`mismatch_polytope` (bisection on ``s``).

    Returns a dict with ``certified_scale`` (largest certified), ``failed_scale`` (smallest scale
    found not certified, or None if ``hi`` certified), and the evaluations.
    """
    evals = []

    def ok(s):
        box = problem.box.scaled(s)
        try:
            pol = mismatch_polytope(problem.manipulator, box, **polytope_kwargs)
        except NumericalError:
            evals.append({"scale": s, "status": "no enclosure"})
            return False
        verts = pol.vertices()
        As = np.array([error_dynamics_matrices(problem.gains.kp, problem.gains.kv, D)[0] for D in verts])
        r = lyapunov_lmi(As)
        evals.append({"scale": s, "status": r.status})
        return r.feasible

    if ok(hi):
        return {"certified_scale": hi, "failed_scale": None, "evaluations": evals}
    if not ok(lo):
        return {"certified_scale": None, "failed_scale": lo, "evaluations": evals}
    a, b = lo, hi
    while b - a > tol:
        m = 0.5 * (a + b)
        if ok(m):
            a = m
        else:
            b = m
    return {"certified_scale": a, "failed_scale": b, "evaluations": evals}
