r"""Certified ultimate bounds of the boundary-layer robust CTC loop (issue 13).

Units: SI (rad, rad/s, N m, kg m^2, s).

The controller
--------------
``tau = M0(q)(ddq_d - kp e - kv de) + C0(q,dq) dq + F0(dq) + G0(q) - k_i sat(S_i/phi_i)``
(``phi_i = 0`` is the sign law).  With the complete mismatch ``rho`` (DESIGN.md) the closed loop is
``M dS + C S = -kv M0 S - k sat(S/phi) - rho`` and, with ``V = S^T M S / 2`` and the skew-symmetry
of ``dM - 2C``,

    dV/dt = -kv S^T M0 S - sum_i (k_i S_i sat(S_i/phi_i) + rho_i S_i)
          <= -sum_i h_i(|S_i|),     h_i(s) = c s^2 - R_i s + k_i min(s, s^2/phi_i),

on any set where ``|rho_i| <= R_i``, with ``c = kv mu_min(M0)`` (``S_i sat(S_i/phi_i) =
min(|S_i|, S_i^2/phi_i)``; for ``phi_i = 0`` the Filippov set gives ``S_i sgn(S_i) = |S_i|``).

The bounds (every inequality below is evaluated in arb and rounded outward)
--------------------------------------------------------------------------
``Omega = {S : sum_i h_i(|S_i|) < 0}`` is the only place where V can grow; ``r_Omega >=
sup_Omega ||S||_2`` is the smaller of two rigorous bounds:

* per joint: ``h_j >= -H_j`` with ``H_j = max(R_j^2/(4(c + k_j/phi_j)), ((R_j - k_j)^+)^2/(4c))``,
  so on Omega ``h_i(|S_i|) < sum_{j != i} H_j`` and ``|S_i| < rho_i(sum_{j != i} H_j)``, the largest
  root of ``h_i(s) = b`` (two quadratics, one on each side of ``phi_i``); ``r_Omega^2 <= sum rho_i^2``.
  For one joint this is exact: ``|S| < R phi / (k + c phi)`` when ``R <= k + c phi`` (the stationary
  value of ``m dS = -kv m S - (k/phi) S + r`` inside the layer);
* dual: for ``0 <= mu < c``, ``(c - mu) ||S||^2 <= sum_i G_i(mu)`` on Omega with ``G_i(mu) =
  sup_s (R_i s - k_i min(s, s^2/phi_i) - mu s^2) <= max(R_i^2/(4(k_i/phi_i + mu)),
  ((R_i - k_i)^+)^2/(4 mu))``; ``mu`` is chosen by a float search and the bound evaluated in arb.

Outside the sub-level set ``{V <= V_ult}``, ``V_ult = mu_max r_Omega^2 / 2``, ``dV/dt < 0``, so
``V(t) <= max(V(0), V_ult)`` and for **all t**

    ||S(t)|| <= S_all = sqrt(mu_max/mu_min) max(S0, r_Omega),   S0 = max ||gamma e0 + de0||,
    |e_i(t)| <= max(|e0_i|, S_all/gamma),   |de_i(t)| <= S_all + gamma |e_i|     (e' = -gamma e + S).

With ``r_1 = (1 + delta) r_Omega`` the level ``V_1 = mu_max r_1^2 / 2`` is reached by ``T_S``: while
``V > V_1``, ``||S|| >= r_1`` and ``sum h_i >= beta > 0`` (``beta`` from the per-joint bound with a
raised budget, or the dual: ``(c - mu) r_1^2 - sum G_i(mu)``), so ``T_S <= mu_max (S0^2 - r_1^2) /
(2 beta)``; for ``t >= T_S``: ``||S|| <= S_ult = sqrt(mu_max/mu_min) r_1``; for ``t >= T_e = T_S +
max(0, ln(gamma E_all,i / (delta S_ult)) / gamma)``: ``|e_i| <= (1 + delta) S_ult/gamma`` and
``|de_i| <= (2 + delta) S_ult``.  With ``r_Omega = 0`` (sign law, ``k_i >= R_i``) the ultimate
bounds are 0, reached asymptotically (``T`` is reported as None).

Per-joint bounds (``metric``: elementwise ``|M_ij|`` and ``(M^{-1})_ii`` over box x time x tube,
:func:`rctc.bound.sampled.tube_inertia`): ``V <= max(V(0), V_Omega)``, ``V_Omega <= sum_ij |M_ij|
rho_i rho_j / 2`` (``rho_i`` the per-joint radii of Omega) and ``|S_i|^2 <= 2 V (M^{-1})_ii``;
never larger than the ``sqrt(mu_max/mu_min)`` bounds above (:func:`ultimate_bounds`).  Under a
zero-order hold the held Coulomb sign only matters in reversal windows: :func:`windowed_bounds`.

Closing the tube
----------------
``R`` is a rigorous ``sup |rho_i|`` (:mod:`rctc.bound.engine`) over a tube ``T(s) = {|e_i| <= E_i,
|de_i| <= dE_i, |S_i| <= s_i}``, ``E_i = (1 + eps) max(|e0_i|, s_i/gamma)``, ``dE_i = s_i + gamma E_i``
(one ``s_i`` per joint).  If the
bound computed from ``R(T(s))`` gives ``S_all <= s``, the tube is invariant (the state starts in
its interior; up to the first exit time every bound above holds, and they put the state strictly
inside ``T(s)``: contradiction).  :func:`certify_ultimate` iterates ``s`` upwards from the initial
set (``s <- (1 + growth) S_all``) until it closes or ``max_iterations`` / ``max_tube`` stop it
(``inconclusive``), then tries once to shrink the tube to the bound it found.

References
----------
Slotine and Li, *Applied Nonlinear Control* (1991), sec. 7.2 (boundary layer); Khalil, *Nonlinear
Systems* (3rd ed.), sec. 4.8 (ultimate boundedness); Ahmed, Mary, Jasim, eqs. (13)-(35).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from flint import arb

from rctc.bound import engine as en  # same layer: the engine's branch and bound is reused as is
from rctc.bound.inertia import inertia_bounds
from rctc.bound.sampled import sampled_perturbation, tube_inertia
from rctc.budgets import DEFAULT_TIME_LIMIT
from rctc.errors import InputError, NumericalError

__all__ = ["UltimateBounds", "ultimate_bounds", "UltimateResult", "certify_ultimate",
           "rho_over_tube", "tube_of", "omega_radius", "bounds_on_tube", "initial_S0_joint"]

DELTA = 1e-2          # relative margin of the "reached" level sets (r_1 = (1 + delta) r_Omega)
TUBE_EPS = 1e-3       # strict inflation of the tube
TUBE_FLOOR = 1e-6     # [rad/s]


def _a(x) -> arb:
    return x if isinstance(x, arb) else arb(float(x))


def _up(x: arb) -> float:
    """A float >= every point of the ball (outward)."""
    u = float(x.upper())
    return math.nextafter(u, math.inf) if u != 0.0 else 0.0


def _lo(x: arb) -> float:
    lo = float(x.lower())
    return math.nextafter(lo, -math.inf) if lo != 0.0 else 0.0


def _pos(x: arb) -> arb:
    return x if x > 0 else (arb(0) if x <= 0 else x.nonnegative_part())


def _amax(*xs: arb) -> arb:
    out = xs[0]
    for x in xs[1:]:
        out = out.max(x) if hasattr(out, "max") else (x if x > out else out)
    return out


def _sq(x: arb) -> arb:
    return (x * x).nonnegative_part()


def _sqrt(x: arb) -> arb:
    return _pos(x).sqrt()


def _root(a: arb, b: arb, c: arb) -> arb:
    """Largest root of ``a s^2 - b s - c = 0`` with a > 0, c >= 0: (b + sqrt(b^2 + 4 a c)) / (2a)."""
    if c == 0:                        # exactly: max(0, b/a) (avoids b + |b| != 0 from rounding)
        return _pos(b) / a
    return (b + _sqrt(b * b + 4 * a * c)) / (2 * a)


def _amin(x: arb, y: arb) -> arb:
    return x.min(y)


def _pieces(c: arb, R: arb, k: arb, pb) -> list:
    """``h(s) = c s^2 - R s + k s sat((s - b)/phi)`` (``pb = (phi, b)``; ``b`` the sampling band,
    0 in continuous time) is ``a s^2 - B s`` on at most three pieces ``[lo, hi]``:
    ``s <= b - phi`` (sat = -1: ``a = c, B = R + k``), ``|s - b| <= phi`` (``a = c + k/phi,
    B = R + k b/phi``), ``s >= b + phi`` (sat = 1: ``a = c, B = R - k``).  Returns ``(a, B, hi)``
    for every piece that may exist (``hi`` None: unbounded).

    ``pb = (phi, b, b_in)`` (the in-layer band of :mod:`rctc.bound.sampled`, ``b_in >= |S_i(t) -
    (1 - lambda) S_i(t_k)| / (1 - theta)``: the drift without the joint's own held in-layer term)
    gives the alternative cover: while the held sample is in the layer, ``S_i k sat(S_k/phi) >=
    (k/phi)(s^2 - s b_in)`` (``s <= phi + b``); outside it the sign is right once ``s > b``
    (``a = c, B = R - k``) and at worst ``-k s`` below (``s <= b``, only if ``2 b > phi``).  Each
    list is a cover of ``[0, inf)`` by lower quadratics (a piece's lower end is never used: the
    bounds below only get larger on ``[0, hi]``)."""
    phi, b = pb[0], pb[1]
    b_in = pb[2] if len(pb) > 2 else None
    out = []
    if b_in is not None:
        if 2 * b > phi:
            out.append((c, R + k, b))
        out.append((c + k / phi, R + k * b_in / phi, phi + b))
        out.append((c, R - k, None))
        return out
    if not (b <= phi):                       # the piece below the layer may exist (b > phi)
        out.append((c, R + k, b - phi if phi != 0 else b))
    if phi != 0:
        out.append((c + k / phi, R + k * b / phi, b + phi))
    out.append((c, R - k, None))
    return out


def _largest_root(c: arb, R: arb, k: arb, pb, beta: arb) -> arb:
    """Upper bound on the largest ``s >= 0`` with ``h(s) <= beta`` (``beta >= 0``): the largest such
    ``s`` lies on one piece, where ``h`` is that piece's quadratic, so it is at most
    ``min(largest root of the quadratic, end of the piece)`` for that piece; the maximum over the
    pieces is a bound whichever piece it is."""
    best = None
    for a, B, hi in _pieces(c, R, k, pb):
        r = _root(a, B, beta)
        if hi is not None:
            r = _amin(r, _pos(hi))
        best = r if best is None else _amax(best, r)
    return best


def _H(c: arb, R: arb, k: arb, pb) -> arb:
    """``H >= -min_{s >= 0} h(s)``: per piece the vertex depth ``B^2/(4a)``, and at most ``B hi`` on a
    bounded piece (``a s^2 - B s >= -B s``)."""
    vals = []
    for a, B, hi in _pieces(c, R, k, pb):
        v = _sq(_pos(B)) / (4 * a)
        if hi is not None:
            v = _amin(v, _pos(B) * _pos(hi))
        vals.append(v)
    return _amax(*vals)


def _G(c: arb, R: arb, k: arb, pb, mu: arb) -> arb | None:
    """``G(mu) >= sup_s (c s^2 - h(s) - mu s^2)`` (each piece: ``B s - (a - c + mu) s^2``); None when
    a piece is unbounded for this ``mu``."""
    vals = []
    for a, B, hi in _pieces(c, R, k, pb):
        Bp = _pos(B)
        d = a - c + mu
        if Bp == 0:
            vals.append(arb(0))
        elif d > 0:
            v = _sq(Bp) / (4 * d)
            vals.append(v if hi is None else _amin(v, Bp * _pos(hi)))
        elif hi is not None and not d < 0:
            vals.append(Bp * _pos(hi))
        else:
            return None
    return _amax(*vals)


def _others(c, R, k, phi) -> list:
    """``sum_{j != i} H_j`` per joint (the most the other joints can lower ``sum h``)."""
    n = len(R)
    H = [_H(c, R[i], k[i], phi[i]) for i in range(n)]
    return [sum((H[j] for j in range(n) if j != i), arb(0)) for i in range(n)]


def _perjoint_radii(c, R, k, phi, beta) -> list:
    """Upper bounds ``rho_i >= sup |S_i|`` over ``{sum_i h_i(|S_i|) <= beta}``."""
    HS = _others(c, R, k, phi)
    return [_largest_root(c, R[i], k[i], phi[i], beta + HS[i]) for i in range(len(R))]


def _perjoint_sq(c, R, k, phi, beta) -> arb:
    """Upper bound on sup ||S||^2 over {sum_i h_i(|S_i|) <= beta}."""
    return sum((_sq(r) for r in _perjoint_radii(c, R, k, phi, beta)), arb(0))


def _dual_sq(c, R, k, phi, mu) -> arb | None:
    Gs = [_G(c, R[i], k[i], phi[i], mu) for i in range(len(R))]
    if any(g is None for g in Gs) or not (c - mu > 0):
        return None
    return sum(Gs, arb(0)) / (c - mu)


def _pb(phi, band) -> list:
    """Per joint ``(phi_i, b_i)`` as arb (``band`` None: 0, continuous time); ``band`` may also be
    a list of per-joint ``(b_i, b_in_i or None)`` (:func:`_choose_pieces`)."""
    band = np.zeros(len(phi)) if band is None else band
    out = []
    for p_, b_ in zip(phi, band, strict=True):
        if isinstance(b_, tuple):
            out.append((_a(float(p_)), _a(float(b_[0]))) if b_[1] is None else
                       (_a(float(p_)), _a(float(b_[0])), _a(float(b_[1]))))
        else:
            out.append((_a(float(p_)), _a(float(b_))))
    return out


def _choose_pieces(c: float, R, k, phi, band, band_in) -> list:
    """Per joint the cover of :func:`_pieces` (both are sound) whose own radius of ``h_i <= 0`` is
    smaller: ``(b_i, b_in_i)`` or ``(b_i, None)``."""
    out = []
    for i in range(len(R)):
        old = (float(band[i]), None)
        bi = None if band_in is None else float(band_in[i])
        if bi is None or not (math.isfinite(bi) and phi[i] > 0):
            out.append(old)
            continue
        new = (float(band[i]), bi)
        r_old, r_new = (_largest_root(_a(c), _a(R[i]), _a(k[i]), _pb([phi[i]], [x])[0], arb(0))
                        for x in (old, new))
        out.append(new if r_new < r_old else old)
    return out


def _best_mu(c: float, R, k, pa) -> float:
    """Float golden-section search for the dual parameter (only a choice; the bound is arb)."""
    Ra, ka = [arb(x) for x in R], [arb(x) for x in k]

    def f(mu):
        v = _dual_sq(arb(c), Ra, ka, pa, arb(mu))
        return math.inf if v is None else float(v.mid())
    lo, hi = 0.0, c * (1 - 1e-9)
    gr = (math.sqrt(5) - 1) / 2
    a, b = lo + (1 - gr) * (hi - lo), lo + gr * (hi - lo)
    fa, fb = f(a), f(b)
    for _ in range(60):
        if fa <= fb:
            hi, b, fb = b, a, fa
            a = lo + (1 - gr) * (hi - lo)
            fa = f(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + gr * (hi - lo)
            fb = f(b)
    cands = [(f(x), x) for x in (a, b, 0.0)]
    return min(cands)[1]


def omega_radius(c, R, k, phi, band=None) -> tuple[float, dict]:
    """Rigorous ``r_Omega >= sup ||S||_2`` over ``Omega = {sum_i h_i(|S_i|) < 0}`` (module docstring).

    Returns ``(r_Omega, detail)`` with the per-joint and the dual bounds and the dual ``mu``.
    """
    ca = _a(c)
    Ra, ka, pa = [_a(x) for x in R], [_a(x) for x in k], _pb(phi, band)
    pj = _perjoint_sq(ca, Ra, ka, pa, arb(0))
    mu = _best_mu(float(c), [float(x) for x in R], [float(x) for x in k], pa)
    du = _dual_sq(ca, Ra, ka, pa, arb(mu))
    best = pj if du is None or not du < pj else du
    detail = {"per_joint": _up(_sqrt(pj)), "dual": None if du is None else _up(_sqrt(du)), "mu": mu}
    return _up(_sqrt(best)), detail


def _reach_margin(c, R, k, phi, band, r1: float, mu: float) -> float:
    """A rigorous lower bound ``beta > 0`` on ``sum_i h_i(|S_i|)`` over ``||S|| >= r1`` (0 if none
    was found)."""
    ca = _a(c)
    Ra, ka, pa = [_a(x) for x in R], [_a(x) for x in k], _pb(phi, band)
    best = 0.0
    du = [_G(ca, Ra[i], ka[i], pa[i], arb(mu)) for i in range(len(R))]
    if all(g is not None for g in du) and ca - arb(mu) > 0:
        b = (ca - arb(mu)) * _sq(arb(r1)) - sum(du, arb(0))
        if b > 0:
            best = _lo(b)
    # per joint: if sup ||S||^2 over {sum h <= beta} < r1^2 then sum h > beta on ||S|| >= r1
    hi = c * r1 * r1
    lo = 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _perjoint_sq(ca, Ra, ka, pa, arb(mid)) < _sq(arb(r1)):
            lo = mid
        else:
            hi = mid
    return max(best, lo)


def _reach_time(c, R, k, phi, band, r1: float, S0: float, mu_max: float, mu: float, pieces: int = 24):
    """``(beta at r1, T_S)``: levels ``r_0 = r1 < r_1 < ... < r_N = S0`` (geometric); while
    ``||S|| >= r_j`` (i.e. ``V > mu_max r_j^2 / 2`` forces it), ``dV/dt <= -beta_j``, so the level
    ``mu_max r_j^2 / 2`` is reached from ``mu_max r_{j+1}^2 / 2`` within ``mu_max (r_{j+1}^2 -
    r_j^2) / (2 beta_j)``; ``T_S`` is the sum (arb, rounded up; inf if some ``beta_j = 0``)."""
    levels = [r1 * (S0 / r1) ** (j / pieces) for j in range(pieces)] + [S0]
    levels[0] = r1
    T = arb(0)
    beta0 = None
    for j in range(pieces):
        b = _reach_margin(c, R, k, phi, band, levels[j], mu)
        if beta0 is None:
            beta0 = b
        if not b > 0:
            return beta0, math.inf
        T += arb(mu_max) * (_sq(arb(levels[j + 1])) - _sq(arb(levels[j]))) / (2 * arb(b))
    return beta0, _up(T)


def _quad(Ma, x) -> arb:
    """``sum_ij |M|_ij x_i x_j / 2 >= sup S^T M S / 2`` over the box ``|S_i| <= x_i``."""
    n = len(x)
    return sum((Ma[i][j] * x[i] * x[j] for i in range(n) for j in range(n)), arb(0)) / 2


def _box_margin(c, R, k, pa, HS, x, i) -> float:
    """A rigorous lower bound ``beta >= 0`` on ``sum_j h_j(|S_j|)`` over ``|S_i| >= x`` (0 if none
    was found): if every ``s`` with ``h_i(s) <= HS_i + beta`` is below ``x`` then on ``|S_i| >= x``
    ``sum h > beta`` (the other joints lower it by at most ``HS_i``)."""
    lo, hi = 0.0, _up(c * _sq(x) + k[i] * x + R[i] * x) + 1.0
    if not _largest_root(c, R[i], k[i], pa[i], HS[i]) < x:
        return 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _largest_root(c, R[i], k[i], pa[i], HS[i] + arb(mid)) < x:
            lo = mid
        else:
            hi = mid
    return lo


def _reach_time_box(c, R, k, pa, rho, Vbox, Vmax, lam1, pieces: int = 24):
    """``T_S`` to the level ``lam1^2 Vbox`` from ``V <= Vmax``: levels ``lam_0 = lam1 < ... <
    lam_N``, ``lam_N^2 Vbox >= Vmax``; while ``V > lam_j^2 Vbox`` some ``|S_i| > lam_j rho_i`` (else
    ``V <= lam_j^2 Vbox``), so ``dV/dt <= -beta_j = -min_i`` :func:`_box_margin` ``(lam_j rho_i)``
    and the next level down is reached within ``(lam_{j+1}^2 - lam_j^2) Vbox / beta_j``."""
    top = _up(_sqrt(Vmax / Vbox))
    if not top > lam1:
        return 0.0
    HS = _others(c, R, k, pa)
    levels = [lam1 * (top / lam1) ** (j / pieces) for j in range(pieces)] + [top]
    levels[0] = lam1
    T = arb(0)
    for j in range(pieces):
        b = min(_box_margin(c, R, k, pa, HS, arb(levels[j]) * rho[i], i) for i in range(len(R)))
        if not b > 0:
            return math.inf
        T += (_sq(arb(levels[j + 1])) - _sq(arb(levels[j]))) * Vbox / arb(b)
    return _up(T)


def _g_weighted(c, R, k, pb, w: arb) -> arb | None:
    """``>= sup_{s >= 0} (w s^2 - h(s))`` over the pieces of :func:`_pieces` (None: unbounded)."""
    vals = []
    for a, B, hi in _pieces(c, R, k, pb):
        Bp = _pos(B)
        if a > w:
            v = _sq(Bp) / (4 * (a - w))
            vals.append(v if hi is None else _amin(v, Bp * _pos(hi)))
        elif hi is not None:
            vals.append(_pos(w - a) * _sq(_pos(hi)) + Bp * _pos(hi))
        else:
            return None
    return _amax(*vals)


def _weights(Ma) -> list:
    """``D_i = sum_j |M|_ij t_ij`` with ``t_ij = sqrt(|M|_jj/|M|_ii)`` (any ``t > 0``: a float
    choice), so ``sum_ij |M|_ij s_i s_j <= sum_i D_i s_i^2`` (``2 s_i s_j <= t s_i^2 + s_j^2/t``)."""
    n = len(Ma)
    d = [float(Ma[i][i].mid()) for i in range(n)]
    out = []
    for i in range(n):
        tot = arb(0)
        for j in range(n):
            t = 1.0 if i == j or d[i] <= 0 or d[j] <= 0 else math.sqrt(d[j] / d[i])
            tot += Ma[i][j] * arb(t)
        out.append(tot)
    return out


def _dual_V(c, R, k, pa, Ma):
    """``(V_dual, lam)``: for ``lam > 0`` on ``Omega`` (``sum h_i <= 0``) ``S^T M S <= sum D_i s_i^2
    <= lam sum_i sup_s (D_i s^2/lam - h_i(s))``, so ``sup_Omega V <= V_dual = lam G(lam) / 2``;
    ``lam`` from a float golden section on ``log lam`` (only a choice), the bound in arb.  On
    ``{sum h <= beta}`` the same gives ``V <= V_dual + lam beta / 2``."""
    D = _weights(Ma)
    n = len(R)

    def val(lam):
        la = arb(lam)
        gs = [_g_weighted(c, R[i], k[i], pa[i], D[i] / la) for i in range(n)]
        if any(g is None for g in gs):
            return None
        return la * sum(gs, arb(0)) / 2

    lo = max(float((D[i] / c).upper()) for i in range(n)) * (1 + 1e-6)
    if not (math.isfinite(lo) and lo > 0):
        return None, None

    def f(x):
        v = val(lo * math.exp(x))
        return math.inf if v is None else float(v.mid())
    x, _fx, _ev = golden_section(f, 0.0, 30.0, 60)
    v = val(lo * math.exp(x))
    return (None, None) if v is None else (v, lo * math.exp(x))


def golden_section(f, a, b, iters):
    """Golden-section minimisation of a float function on ``[a, b]`` (a search heuristic: the
    values it finds are re-evaluated rigorously by the callers); returns ``(x, f(x), evaluations)``
    with the best evaluated point."""
    gr = (math.sqrt(5) - 1) / 2
    c_, d_ = b - gr * (b - a), a + gr * (b - a)
    fc, fd = f(c_), f(d_)
    ev = [(c_, fc), (d_, fd)]
    for _ in range(iters):
        if fc <= fd:
            b, d_, fd = d_, c_, fc
            c_ = b - gr * (b - a)
            fc = f(c_)
            ev.append((c_, fc))
        else:
            a, c_, fc = c_, d_, fd
            d_ = a + gr * (b - a)
            fd = f(d_)
            ev.append((d_, fd))
    x, fx = min(ev, key=lambda p_: p_[1])
    return x, fx, ev


@dataclass(frozen=True)
class UltimateBounds:
    """The bounds of the module docstring for given ``R`` (all rigorous upper bounds except
    ``beta``, a rigorous lower bound).  ``T_S``/``T_e`` None: reached asymptotically; inf: no
    reaching time certified.  ``S_all``/``S_ult`` bound ``||S||_2``; ``S_all_joint``/``S_ult_joint``
    bound each ``|S_i|`` (equal to the 2-norm bounds without an inertia ``metric``)."""

    r_omega: float
    S_all: float
    e_all: np.ndarray
    de_all: np.ndarray
    S_ult: float
    e_ult: np.ndarray
    de_ult: np.ndarray
    T_S: float | None
    T_e: float | None
    beta: float | None
    detail: dict = field(default_factory=dict)
    S_all_joint: np.ndarray | None = None
    S_ult_joint: np.ndarray | None = None

    def to_dict(self) -> dict:
        n = len(self.e_all)
        Sa = np.full(n, self.S_all) if self.S_all_joint is None else self.S_all_joint
        Su = np.full(n, self.S_ult) if self.S_ult_joint is None else self.S_ult_joint
        return {"r_omega": self.r_omega, "S_all": self.S_all, "e_all": self.e_all.tolist(),
                "de_all": self.de_all.tolist(), "S_ult": self.S_ult, "e_ult": self.e_ult.tolist(),
                "de_ult": self.de_ult.tolist(), "T_S": self.T_S, "T_e": self.T_e, "beta": self.beta,
                "S_all_joint": Sa.tolist(), "S_ult_joint": Su.tolist(), "detail": dict(self.detail)}

    @property
    def S_joint(self) -> np.ndarray:
        """Per-joint all-time bound on ``|S_i|``."""
        return np.full(len(self.e_all), self.S_all) if self.S_all_joint is None else self.S_all_joint


def _metric(metric, n):
    Ma = [[arb(float(metric["M_abs"][i][j])) for j in range(n)] for i in range(n)]
    Pd = [arb(float(x)) for x in metric["Minv_diag"]]
    return Ma, Pd


# long: the all-time bounds, then the two routes to the ultimate level set and their times
def ultimate_bounds(R, k, phi, *, kv: float, gamma: float, mu0_min: float, mu_min: float,
                    mu_max: float, S0: float, e0, delta: float = DELTA, times: bool = True,
                    band=None, metric=None, S0_joint=None, band_in=None) -> UltimateBounds:
    """Certified all-time and ultimate bounds on ``||S||``, ``|e_i|``, ``|de_i|`` given
    ``|rho_i| <= R_i`` on the tube (module docstring).  Every number is computed in arb and rounded
    outward.  ``times=False`` skips the reaching times (``T_S = T_e = inf``: not certified).
    ``band`` (per joint, >= 0): the sampled-data drift ``|S_i(t) - S_i(t_k)| <= b_i`` of the held
    robust term (:mod:`rctc.bound.sampled`); None or 0 in continuous time.

    ``metric`` (optional, :func:`rctc.bound.sampled.tube_inertia` over the tube): elementwise
    ``M_abs >= |M_ij|`` and ``Minv_diag >= (M^{-1})_ii``.  Then, instead of ``sqrt(mu_max/mu_min)``,
    ``V <= max(V(0), V_Omega)`` with ``V_Omega <= min(sum_ij M_abs_ij rho_i rho_j / 2,
    mu_max r_Omega^2 / 2)`` (``rho_i``: per-joint radii of Omega) and ``|S_i|^2 <= 2 V (M^{-1})_ii``
    (Cauchy-Schwarz in the M inner product); the ultimate level is the smaller of ``(1 + delta)^2
    Vbox`` (reached by :func:`_reach_time_box`) and the 2-norm route's ``mu_max r_1^2 / 2``.
    ``S0_joint``: per-joint bounds on ``|S_i(0)|`` (default ``S0`` each)."""
    R = np.asarray(R, dtype=float)
    n = R.size
    k = np.broadcast_to(np.asarray(k, dtype=float), (n,))
    phi = np.broadcast_to(np.asarray(phi, dtype=float), (n,))
    e0 = np.abs(np.broadcast_to(np.asarray(e0, dtype=float), (n,)))
    band = np.zeros(n) if band is None else np.broadcast_to(np.asarray(band, dtype=float), (n,))
    if band_in is not None:
        band_in = np.broadcast_to(np.asarray(band_in, dtype=float), (n,))
        if np.any(np.isnan(band_in)) or np.any(band_in < 0):
            raise NumericalError(f"ultimate_bounds: band_in must be >= 0, got {band_in.tolist()}")
    if not (mu_min > 0 and mu0_min > 0 and mu_max >= mu_min and kv > 0 and gamma > 0):
        raise InputError("ultimate_bounds", "mu_min, mu0_min, kv, gamma > 0 and mu_max >= mu_min",
                         (mu_min, mu0_min, mu_max, kv, gamma))
    for nm, v in (("R", R), ("k", k), ("phi", phi), ("e0", e0), ("band", band)):
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise NumericalError(f"ultimate_bounds: {nm} must be finite and >= 0, got {v.tolist()}")
    c = arb(kv) * arb(mu0_min)
    c_f = _lo(c)
    if band_in is not None:      # the in-layer band (sampled data): per joint the better cover
        band = _choose_pieces(c_f, R, k, phi, band, band_in)
    r_om, detail = omega_radius(c_f, R, k, phi, band)
    if band_in is not None:
        detail = dict(detail, in_layer_band=[x[1] is not None for x in band])
    ratio = _sqrt(arb(mu_max) / arb(mu_min))
    S0a = arb(S0)
    S_all = _up(ratio * _amax(S0a, arb(r_om)))
    ga = arb(gamma)
    Sj_all = np.full(n, S_all)
    route = None
    if metric is not None:
        ca = _a(c_f)
        Ra, ka, pa = [_a(x) for x in R], [_a(x) for x in k], _pb(phi, band)
        Ma, Pd = _metric(metric, n)
        rho = [_pos(x) for x in _perjoint_radii(ca, Ra, ka, pa, arb(0))]
        Vbox = _quad(Ma, rho)
        V2 = arb(mu_max) * _sq(arb(r_om)) / 2
        Vd, lam = _dual_V(ca, Ra, ka, pa, Ma)
        s0j = [arb(S0)] * n if S0_joint is None else [arb(float(x)) for x in S0_joint]
        V0 = _amin(_quad(Ma, s0j), arb(mu_max) * _sq(S0a) / 2)
        VOm = _amin(Vbox, V2) if Vd is None else _amin(_amin(Vbox, V2), Vd)
        Vmax = _amax(V0, VOm)
        S_all = min(S_all, _up(_sqrt(2 * Vmax / arb(mu_min))))
        Sj_all = np.array([min(S_all, _up(_sqrt(2 * Vmax * Pd[i]))) for i in range(n)])
        detail = dict(detail, rho=[_up(x) for x in rho], V_box=_up(Vbox), V_2=_up(V2), V0=_up(V0),
                      V_max=_up(Vmax), V_dual=None if Vd is None else _up(Vd), lam=lam)
        route = (ca, Ra, ka, pa, Ma, Pd, rho, Vbox, V0, Vd, lam)
    e_all = np.array([_up(_amax(arb(e0[i]), arb(float(Sj_all[i])) / ga)) for i in range(n)])
    de_all = np.array([_up(arb(float(Sj_all[i])) + ga * arb(e_all[i])) for i in range(n)])
    if r_om == 0.0:
        z = np.zeros(n)
        return UltimateBounds(0.0, S_all, e_all, de_all, 0.0, z, z.copy(), None, None, None, detail,
                              Sj_all, z.copy())
    r1 = _up(arb(r_om) * (1 + arb(delta)))
    V1 = arb(mu_max) * _sq(arb(r1)) / 2              # the 2-norm route's ultimate level
    way = "two_norm"
    if route is not None:
        d2 = (1 + arb(delta)) ** 2
        if d2 * route[7] < V1:
            V1, way = d2 * route[7], "box"
        if route[9] is not None and d2 * route[9] < V1:
            V1, way = d2 * route[9], "dual"
    box = way == "box"
    S_ult = min(_up(_sqrt(2 * V1 / arb(mu_min))), S_all)     # the all-time bound holds for t >= T too
    if route is None:
        Sj_ult = np.full(n, S_ult)
    else:
        Sj_ult = np.array([min(_up(_sqrt(2 * V1 * route[5][i])), float(Sj_all[i])) for i in range(n)])
    e_ult = np.minimum(np.array([_up((1 + arb(delta)) * arb(float(x)) / ga) for x in Sj_ult]), e_all)
    de_ult = np.minimum(np.array([_up((2 + arb(delta)) * arb(float(x))) for x in Sj_ult]), de_all)
    detail = dict(detail, ultimate_route=way)
    beta = None
    if not times:
        return UltimateBounds(r_om, S_all, e_all, de_all, S_ult, e_ult, de_ult, math.inf, math.inf, None,
                              detail, Sj_all, Sj_ult)
    if box:      # V(0) <= V0 and V is non-increasing while V > V_Omega: start from V0
        ca, Ra, ka, pa, _Ma, _Pd, rho, Vbox, V0 = route[:9]
        T_S = _reach_time_box(ca, Ra, ka, pa, rho, Vbox, V0, float(1 + delta))
    elif way == "dual":  # dV/dt <= -2 (V - V_dual)/lam while V > V_dual (see _dual_V)
        V0, Vd, lam = route[8], route[9], route[10]
        T_S = 0.0 if not V0 > V1 else _up(arb(lam) / 2 * ((V0 - Vd) / (V1 - Vd)).log())
    elif S0 <= r1:      # V(0) <= mu_max S0^2 / 2 <= V1
        T_S = 0.0
    else:
        beta, T_S = _reach_time(c_f, R, k, phi, band, r1, S0, mu_max, detail["mu"])
    T_e = math.inf
    if math.isfinite(T_S):
        waits = [arb(0)]
        for i in range(n):
            x = ga * arb(e_all[i]) / (arb(delta) * arb(float(Sj_ult[i])))
            if x > 1:
                waits.append(x.log() / ga)
            elif not x <= 1:
                waits.append(_pos(x.log()) / ga)
        T_e = _up(arb(T_S) + _amax(*waits))
    return UltimateBounds(r_om, S_all, e_all, de_all, S_ult, e_ult, de_ult, T_S, T_e, beta, detail,
                          Sj_all, Sj_ult)


# ----------------------------------------------------------------------------------------------
# sampled data: the held Coulomb sign only inside reversal windows (a dwell-time argument)
# ----------------------------------------------------------------------------------------------
def _gaps(windows, t_range, periodic: bool):
    """``(longest window, shortest quiet gap between windows, shortest distance between
    consecutive window starts)`` (cyclic for a periodic trajectory; inf when undefined)."""
    t0, t1 = t_range
    P = t1 - t0
    ws = sorted((float(a), float(b)) for a, b in windows)
    tau = max(b - a for a, b in ws)
    gaps, starts = [], []
    for (a, b), (c, _d) in zip(ws[:-1], ws[1:], strict=True):
        gaps.append(c - b)
        starts.append(c - a)
    if periodic:
        a0, b_last = ws[0][0], ws[-1][1]
        gaps.append(a0 + P - b_last)
        starts.append(a0 + P - ws[-1][0])
    return tau, (min(gaps) if gaps else math.inf), (min(starts) if starts else math.inf)


# long: one argument, step by step (docstring)
def windowed_bounds(big: UltimateBounds, R_big, band_big, band_in_big, quiet: dict, windows: list, *,
                    t_range, periodic: bool, k, phi, kv: float, gamma: float, mu0_min: float,
                    mu_min: float, mu_max: float, S0: float, e0, S0_joint, metric,
                    delta: float = DELTA) -> UltimateBounds | None:
    r"""Bounds of the sampled loop when the held Coulomb sign can differ from the plant's only in
    the reversal windows (time cells where some ``dq_i`` may vanish, :mod:`rctc.bound.sampled`),
    or None when the argument does not apply.  Every number in arb, rounded outward.

    Outside the windows ``R_s = U + W_quiet``, band ``b_s`` (no Coulomb mismatch); inside,
    ``R_big`` (the time-uniform analysis ``big``).  With the box level ``V_1 = (1 + delta)^2
    Vbox_s`` of the quiet loop and ``V(0) <= V_1``:

    * in a window ``dV/dt <= sum_i H_i(big)`` and ``dV/dt <= 0`` above ``V_Omega(big)``, so a window
      of length ``<= tau`` entered with ``V <= V_1`` ends with ``V <= V_top = max(V_1, min(V_1 +
      tau sum H, V_Omega(big)))``;
    * after it, the quiet loop brings V back to ``V_1`` within ``T_back``
      (:func:`_reach_time_box`); if every quiet gap is ``>= T_back`` the next window is entered with
      ``V <= V_1`` again (induction from ``t0``).

    Hence ``|S_i| <= S_top,i = sqrt(2 V_top (M^-1)_ii)`` for all t and ``|S_i| <= S_q,i =
    sqrt(2 V_1 (M^-1)_ii)`` except on the "bad" intervals ``[window start, window end + T_back]``
    (length ``<= L = tau + T_back``, starts ``>= g`` apart).  From ``e' = -gamma e + S``:
    ``|e_i(t)| <= e^{-gamma t} |e_i(0)| + S_q,i/gamma + (S_top,i - S_q,i) F`` with ``F = min(1/gamma,
    min(L, 1/gamma) + L e^{gamma L} e^{-gamma g} / (1 - e^{-gamma g}))`` (the m-th previous bad
    interval starts ``>= m g`` before t).  ``e_ult = (1 + delta)(S_q/gamma + (S_top - S_q) F)`` for
    ``t >= T_e = max_i ln(|e0_i| / (delta base_i)) / gamma``."""
    if quiet is None or metric is None or not windows or not all(math.isfinite(x) for x in quiet["W"]):
        return None
    n = len(R_big)
    k = np.broadcast_to(np.asarray(k, float), (n,))
    phi = np.broadcast_to(np.asarray(phi, float), (n,))
    e0 = np.abs(np.broadcast_to(np.asarray(e0, float), (n,)))
    c_f = _lo(arb(kv) * arb(mu0_min))
    ca = _a(c_f)
    Ma, Pd = _metric(metric, n)
    R_s = np.asarray(quiet["R"], float)
    pa_s = _pb(phi, _choose_pieces(c_f, R_s, k, phi, np.asarray(quiet["band"], float),
                                   np.asarray(quiet["band_in"], float)))
    Ra_s, ka = [_a(x) for x in R_s], [_a(x) for x in k]
    rho_s = [_pos(x) for x in _perjoint_radii(ca, Ra_s, ka, pa_s, arb(0))]
    Vbox_s = _quad(Ma, rho_s)
    V1 = (1 + arb(delta)) ** 2 * Vbox_s
    s0j = [arb(float(x)) for x in S0_joint]
    V0 = _amin(_quad(Ma, s0j), arb(mu_max) * _sq(arb(S0)) / 2)
    if not V0 <= V1:
        return None
    pa_b = _pb(phi, _choose_pieces(c_f, np.asarray(R_big, float), k, phi, np.asarray(band_big, float),
                                   None if band_in_big is None else np.asarray(band_in_big, float)))
    Hb = sum((_H(ca, _a(float(R_big[i])), ka[i], pa_b[i]) for i in range(n)), arb(0))
    dt = big.detail
    VOm_b = min(x for x in (dt.get("V_box"), dt.get("V_2"), dt.get("V_dual")) if x is not None)
    tau, gap, g = _gaps(windows, t_range, periodic)
    V_top = _amax(V1, _amin(V1 + Hb * arb(tau), arb(VOm_b)))
    T_back = _reach_time_box(ca, Ra_s, ka, pa_s, rho_s, Vbox_s, V_top, float(1 + delta))
    if not (math.isfinite(T_back) and T_back <= gap):
        return None
    S_top = np.array([min(_up(_sqrt(2 * V_top * Pd[i])), float(big.S_joint[i])) for i in range(n)])
    S_q = np.array([min(_up(_sqrt(2 * V1 * Pd[i])), float(S_top[i])) for i in range(n)])
    ga = arb(gamma)
    e_all = np.array([_up(_amax(arb(e0[i]), arb(float(S_top[i])) / ga)) for i in range(n)])
    de_all = np.array([_up(arb(float(S_top[i])) + ga * arb(e_all[i])) for i in range(n)])
    L = arb(tau) + arb(T_back)
    inv_g = 1 / ga
    if math.isfinite(g):
        q = (-ga * arb(g)).exp()
        F = _amin(inv_g, _amin(L, inv_g) + L * (ga * L).exp() * q / (1 - q)) if q < 1 else inv_g
    else:
        F = _amin(L, inv_g)
    base = [arb(float(S_q[i])) / ga + _pos(arb(float(S_top[i])) - arb(float(S_q[i]))) * F for i in range(n)]
    e_ult = np.minimum(np.array([_up((1 + arb(delta)) * b_) for b_ in base]), e_all)
    de_ult = np.minimum(np.array([_up(arb(float(S_top[i])) + ga * arb(float(e_ult[i]))) for i in range(n)]),
                        de_all)
    waits = [arb(0)]
    for i in range(n):
        if e0[i] > 0:
            x = arb(float(e0[i])) / (arb(delta) * base[i])
            if x > 1:
                waits.append(x.log() / ga)
            elif not x <= 1:
                waits.append(_pos(x.log()) / ga)
    T_e = _up(_amax(*waits))
    S_all = min(big.S_all, _up(_sqrt(2 * V_top / arb(mu_min))))
    detail = dict(big.detail, ultimate_route="windows", V1_quiet=_up(V1), V_top=_up(V_top), H_big=_up(Hb),
                  window=tau, gap=gap, start_gap=g, T_back=T_back, F=_up(F), S_quiet=S_q.tolist(),
                  rho_quiet=[_up(x) for x in rho_s], windows=[list(w) for w in windows])
    return UltimateBounds(big.r_omega, S_all, e_all, de_all, S_all, e_ult, de_ult, 0.0, T_e, None, detail,
                          S_top, S_top.copy())


# ----------------------------------------------------------------------------------------------
# rho over a given tube (the engine's branch and bound, per joint only)
# ----------------------------------------------------------------------------------------------
def tube_of(problem, s, *, eps: float = TUBE_EPS, floor: float = TUBE_FLOOR):
    """``(E, dE)`` of the tube ``T(s)`` (module docstring); ``s`` a number or one bound on
    ``|S_i|`` per joint: ``E_i = (1 + eps) max(|e0_i|, s_i/gamma)``, ``dE_i = s_i + gamma E_i``."""
    gam = problem.gains.gamma
    e0 = np.abs(np.asarray(problem.e0, dtype=float))
    sv = np.maximum(np.broadcast_to(np.asarray(s, dtype=float), e0.shape), floor)
    E = np.array([_up((1 + arb(eps)) * _amax(arb(x), arb(float(si)) / arb(gam)))
                  for x, si in zip(e0, sv, strict=True)])
    dE = np.array([_up(arb(float(si)) + arb(gam) * arb(x)) for x, si in zip(E, sv, strict=True)])
    return E, dE


def rho_over_tube(problem, e_max, de_max, *, work_budget: int = 20000, rel_gap: float = 0.01,
                  time_limit: float = DEFAULT_TIME_LIMIT):
    """Per-joint ``(U, L, witnesses, partition trees)`` of ``sup |rho_i|`` over box x time x the tube
    ``|e| <= e_max, |de| <= de_max`` (rigorous ``U`` in arb, attained ``L``), with the engine of
    :func:`rctc.bound.engine.bound_mismatch`."""
    key = en._structure_key(problem)
    mdl = en._build(key)
    n = mdl.n
    tube = en.TubeResult(np.asarray(e_max, float), np.asarray(de_max, float), 0.0,
                         np.asarray(problem.e0, float), np.asarray(problem.de0, float), 0.0,
                         None, None, False, "given")
    ctx = en._Ctx(problem, mdl, tube)
    abort = en._Abort(time_limit)
    U, L, W, trees = [], [], [], {}
    for obj in range(n):
        jb, code, _ex, _st = en._bound_objective(ctx, key, obj, work_budget, rel_gap, 2, None, abort)
        U.append(jb.upper)
        L.append(jb.lower)
        W.append(jb.witness)
        trees[f"joint{obj + 1}"] = code
    return np.array(U), np.array(L), W, {"dims": mdl.z_names, "domain_lo": ctx.lo0.tolist(),
                                         "domain_hi": ctx.hi0.tolist(), "trees": trees}


def verify_rho_over_tube(problem, partition: dict) -> np.ndarray:
    """Re-evaluate the recorded per-joint trees of :func:`rho_over_tube` in arb (no refinement);
    the domain must be box x time x the recorded tube."""
    key = en._structure_key(problem)
    mdl = en._build(key)
    n = mdl.n
    lo0 = np.asarray(partition["domain_lo"], float)
    hi0 = np.asarray(partition["domain_hi"], float)
    E = hi0[-2 * n:-n]
    dE = hi0[-n:]
    tube = en.TubeResult(E, dE, 0.0, np.asarray(problem.e0, float), np.asarray(problem.de0, float),
                         0.0, None, None, False, "given")
    ctx = en._Ctx(problem, mdl, tube)
    if not (np.array_equal(ctx.lo0, lo0) and np.array_equal(ctx.hi0, hi0)):
        raise InputError("ultimate.partition.domain", "box x time x the recorded tube",
                         [lo0.tolist(), hi0.tolist()])
    out = []
    for obj in range(n):
        code = partition["trees"][f"joint{obj + 1}"]
        U_arb, _c, _nb = en._arb_code(ctx, code, ctx.lo0, ctx.hi0, obj)
        out.append(en._up(U_arb))
    return np.array(out)


# ----------------------------------------------------------------------------------------------
# The closed tube
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class UltimateResult:
    """Result of :func:`certify_ultimate`.

    ``status``: ``certified`` (an invariant tube was closed: every bound in ``bounds`` holds for
    every parameter in the box and every admissible initial state), ``inconclusive`` (no closed
    tube found within the iteration budget, or the inertia bounds are not certified).
    """

    status: str
    message: str
    phi: np.ndarray
    k: np.ndarray
    kv: float
    gamma: float
    mu0_min: float | None
    mu_min: float | None
    mu_max: float | None
    S0: float
    s_tube: float | None
    e_tube: np.ndarray | None
    de_tube: np.ndarray | None
    R: np.ndarray | None
    R_lower: np.ndarray | None
    bounds: UltimateBounds | None
    iterations: list
    partition: dict | None = None
    sampled: object = None          # rctc.bound.sampled.SampledPerturbation (sampled-data loop)
    metric: dict | None = None      # rctc.bound.sampled.tube_inertia over the closed tube

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def to_dict(self, *, include_partition: bool = True) -> dict:
        d = {"status": self.status, "message": self.message, "phi": self.phi.tolist(),
             "k": self.k.tolist(), "kv": self.kv, "gamma": self.gamma, "mu0_min": self.mu0_min,
             "mu_min": self.mu_min, "mu_max": self.mu_max, "S0": self.S0, "s_tube": self.s_tube,
             "e_tube": None if self.e_tube is None else self.e_tube.tolist(),
             "de_tube": None if self.de_tube is None else self.de_tube.tolist(),
             "R": None if self.R is None else self.R.tolist(),
             "R_lower": None if self.R_lower is None else self.R_lower.tolist(),
             "bounds": None if self.bounds is None else self.bounds.to_dict(),
             "iterations": list(self.iterations),
             "sampled": None if self.sampled is None else self.sampled.to_dict(), "metric": self.metric}
        if include_partition:
            d["partition"] = self.partition
        return d


def initial_S0(problem) -> float:
    """``max ||gamma e0 + de0||_2`` over the initial box ``|e_i(0)| <= e0_i, |de_i(0)| <= de0_i``."""
    gam = arb(problem.gains.gamma)
    tot = arb(0)
    for a, b in zip(problem.e0, problem.de0, strict=True):
        x = gam * arb(abs(float(a))) + arb(abs(float(b)))
        tot += x * x
    return _up(tot.sqrt())


def initial_S0_joint(problem) -> list:
    """``max |gamma e0_i + de0_i| = gamma |e0_i| + |de0_i|`` per joint (rounded up)."""
    gam = arb(problem.gains.gamma)
    return [_up(gam * arb(abs(float(a))) + arb(abs(float(b)))) for a, b in zip(problem.e0, problem.de0,
                                                                                  strict=True)]


def _inertia(problem, inertia):
    if inertia is not None:
        return tuple(float(x) for x in inertia), None
    it = inertia_bounds(problem.manipulator, problem.box)
    i0 = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    if not (it.certified and i0.certified):
        return None, f"inertia bounds not certified ({it.status}/{i0.status})"
    return (float(i0.mu_min), float(it.mu_min), float(it.mu_max)), None


def _s_list(s):
    return [float(x) for x in np.atleast_1d(s)]


# long: the closure loop, the shrink step and the result
def certify_ultimate(problem, phi=0.0, *, inertia=None, work_budget: int = 20000, rel_gap: float = 0.01,
                     max_iterations: int = 12, growth: float = 0.05, max_tube: float = 10.0,
                     delta: float = DELTA, time_limit: float = DEFAULT_TIME_LIMIT,
                     rho_fn=None, sample_period: float | None = None,
                     sample_cells: int = 256, metric_cells: int | None = 256) -> UltimateResult:
    """Close the tube (module docstring) and return the certified all-time and ultimate bounds of
    the boundary-layer loop with ``k = problem.gains.k``, ``phi`` (scalar or per joint, >= 0).

    Parameters
    ----------
    inertia : (mu0_min, mu_min, mu_max), optional
        Certified ``mu_min(M0)``, ``mu_min(M)``, ``mu_max(M)``; default from
        :func:`rctc.bound.inertia.inertia_bounds`.
    work_budget, rel_gap : the engine's budget per joint and target gap for each ``R``.
    max_iterations, growth, max_tube : the closure iteration (``s_i <- (1 + growth) S_all,i``; stop
        when ``E_i`` exceeds ``max_tube`` rad).
    rho_fn : callable(problem, E, dE) -> (U, L, witnesses, partition), optional (tests).
    sample_period : h [s] of a zero-order hold of the whole control (None: continuous time); the
        sampled-data perturbation (:func:`rctc.bound.sampled.sampled_perturbation`) is added to
        ``R`` and its band to the held robust term on every tube of the iteration.
    metric_cells : time cells of the elementwise inertia bounds over each tube
        (:func:`rctc.bound.sampled.tube_inertia`: per-joint level sets instead of
        ``sqrt(mu_max/mu_min)``); None: the scalar bounds only.

    The tube is per joint: ``s_i`` bounds ``|S_i|`` and the tube is closed when every all-time bound
    ``S_all_joint,i < s_i`` (then also ``e_all < E``, ``de_all < dE``).
    """
    if sample_period is not None and not (isinstance(sample_period, (int, float))
                                          and math.isfinite(sample_period) and sample_period > 0):
        raise InputError("controller.sample_period", "h > 0 [s]", sample_period)
    n = problem.n
    g = problem.gains
    k = np.asarray(g.k_vector(n), dtype=float)
    phi_v = np.broadcast_to(np.asarray(phi, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(phi_v)) or np.any(phi_v < 0):
        raise InputError("controller.boundary_layer", "phi >= 0 (number or one per joint)", phi)
    S0 = initial_S0(problem)
    mus, why = _inertia(problem, inertia)
    base = dict(phi=phi_v, k=k, kv=float(g.kv), gamma=float(g.gamma), S0=S0)
    if mus is None:
        return UltimateResult("inconclusive", why, mu0_min=None, mu_min=None, mu_max=None, s_tube=None,
                              e_tube=None, de_tube=None, R=None, R_lower=None, bounds=None, iterations=[],
                              **base)
    mu0, mumin, mumax = mus
    fn = rho_fn or (lambda p, E, dE: rho_over_tube(p, E, dE, work_budget=work_budget, rel_gap=rel_gap,
                                                   time_limit=time_limit))
    ratio = math.sqrt(mumax / mumin)
    s = np.full(n, (1 + TUBE_EPS) * max(ratio * S0, TUBE_FLOOR))
    its = []
    closed = None
    ctx = (k, phi_v, sample_period, sample_cells, metric_cells, (mu0, mumin, mumax), S0, delta)

    def step(s):
        E, dE = tube_of(problem, s)
        U, L, W, part = fn(problem, E, dE)
        b, smp, met = _bounds_on(problem, s, E, dE, U, ctx)
        its.append({"s_tube": _s_list(s), "R": U.tolist(), "S_all": b.S_all,
                    "S_all_joint": b.S_joint.tolist(), "W": None if smp is None else smp.W.tolist(),
                    "band": None if smp is None else smp.band.tolist()})
        return (s, E, dE, U, L, b, part, smp, met)

    for _ in range(max_iterations):
        E, _dE = tube_of(problem, s)
        if E.max() > max_tube:
            break
        res = step(s)
        b = res[5]
        if np.all(b.S_joint < s):
            closed = res
            break
        if not np.all(np.isfinite(b.S_joint)):
            break
        s = np.maximum((1 + growth) * b.S_joint, s)      # never shrink an unclosed tube
    if closed is not None:   # one attempt to shrink the tube onto the bound just found
        s2 = (1 + TUBE_EPS) * np.maximum(closed[5].S_joint, TUBE_FLOOR)
        if np.any(s2 < closed[0]):
            s2 = np.minimum(s2, closed[0])
            res = step(s2)
            b = res[5]
            if np.all(b.S_joint < s2) and np.all(b.e_ult <= closed[5].e_ult):
                closed = res
    if closed is None:
        last = its[-1] if its else None
        msg = ("inconclusive: no invariant tube found: the bound grows with the tube "
               f"(last: tube |S_i| <= {np.array2string(np.array(last['s_tube']), precision=4)} gives "
               f"S_all_i = {np.array2string(np.array(last['S_all_joint']), precision=4)})" if last
               else "inconclusive: the initial tube already exceeds max_tube")
        return UltimateResult("inconclusive", msg, mu0_min=mu0, mu_min=mumin, mu_max=mumax, s_tube=None,
                              e_tube=None, de_tube=None, R=None, R_lower=None, bounds=None,
                              iterations=its, **base)
    s, E, dE, U, L, b, part, smp, met = closed
    asym = "asymptotically" if b.T_e is None else f"for t >= {b.T_e:.4g} s"
    msg = (f"certified: invariant tube |e_i| <= {np.array2string(E, precision=4)}, |de_i| <= "
           f"{np.array2string(dE, precision=4)} with sup|rho_i| <= {np.array2string(U, precision=5)}; "
           f"for all t |S_i| <= {np.array2string(b.S_joint, precision=4)}, |e_i| <= "
           f"{np.array2string(b.e_all, precision=4)}; ultimate |S_i| <= "
           f"{np.array2string(np.array(b.to_dict()['S_ult_joint']), precision=4)}, "
           f"|e_i| <= {np.array2string(b.e_ult, precision=4)} rad {asym}")
    if smp is not None:
        msg += (f"; sampled-data loop (zero-order hold, h = {smp.h:g} s): |w_i| <= "
                f"{np.array2string(smp.W, precision=4)} N m added to rho, band |S_i(t) - S_i(t_k)| <= "
                f"{np.array2string(smp.band, precision=4)}")
    return UltimateResult("certified", msg, mu0_min=mu0, mu_min=mumin, mu_max=mumax, s_tube=_s_list(s),
                          e_tube=E, de_tube=dE, R=U, R_lower=L, bounds=b, iterations=its, partition=part,
                          sampled=smp, metric=met, **base)


def bounds_on_tube(problem, s, E, dE, U, *, k, phi, sample_period, sample_cells, metric_cells, inertia,
                   delta: float = DELTA, metric=None):
    """``(bounds, sampled, metric)`` on the tube ``T(s)`` from the rigorous ``U >= sup|rho_i|``
    (continuous: ``R = U``; sampled: ``R = U + W`` and the band of the held robust term); the exact
    computation :func:`certify_ultimate` does on each tube (the verifier re-runs it).

    ``metric``: an already computed ``tube_inertia(problem, E, mu_min=inertia[1],
    cells=metric_cells)`` of this tube (it depends on nothing else; the synthesis reuses it across
    candidate gains); None computes it."""
    ctx = (np.asarray(k, float), np.asarray(phi, float), sample_period, sample_cells, metric_cells,
           tuple(inertia), initial_S0(problem), delta)
    return _bounds_on(problem, s, E, dE, U, ctx, metric)


def _bounds_on(problem, s, E, dE, U, ctx, metric=None):
    k, phi, h, cells, mcells, mus, S0, delta = ctx
    mu0, mumin, mumax = mus
    g = problem.gains
    smp = None
    met = metric
    if met is None and mcells is not None:
        met = tube_inertia(problem, E, mu_min=mumin, cells=int(mcells))
    R, band = U, None
    if h is not None:
        smp = sampled_perturbation(problem, E, dE, h=h, R=U, k=k, S_bound=s, mu_min=mumin, cells=cells,
                                   phi=phi)
        if not (np.all(np.isfinite(smp.W)) and np.all(np.isfinite(smp.band))):
            inf = np.full(len(U), math.inf)
            return UltimateBounds(math.inf, math.inf, inf, inf, math.inf, inf, inf, math.inf, math.inf,
                                  None, {}, inf, inf), smp, met
        R, band = U + smp.W, smp.band
    b = ultimate_bounds(R, k, phi, kv=g.kv, gamma=g.gamma, mu0_min=mu0, mu_min=mumin, mu_max=mumax,
                        S0=S0, e0=problem.e0, delta=delta, band=band, metric=met,
                        S0_joint=initial_S0_joint(problem), band_in=None if smp is None else smp.band_in)
    qd = None if smp is None else smp.detail.get("quiet")
    if qd is not None and met is not None and math.isfinite(b.r_omega):
        qd = dict(qd, R=(np.asarray(U, float) + np.asarray(qd["W"], float)).tolist())
        bw = windowed_bounds(b, R, band, smp.band_in, qd, smp.detail["windows"],
                             t_range=tuple(float(x) for x in problem.trajectory.t_range),
                             periodic=bool(problem.trajectory.periodic), k=k, phi=phi, kv=g.kv, gamma=g.gamma,
                             mu0_min=mu0, mu_min=mumin, mu_max=mumax, S0=S0, e0=problem.e0,
                             S0_joint=initial_S0_joint(problem), metric=met, delta=delta)
        if bw is not None and np.max(bw.e_ult) <= np.max(b.e_ult):
            b = bw
    return b, smp, met
