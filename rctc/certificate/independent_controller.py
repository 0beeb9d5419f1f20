r"""The verifier's own derivation of a certificate's controller section (issue 13, ``rctc verify``).

Everything after ``R`` (the rigorous ``sup |rho_i|`` over the controller's tube, confirmed
separately by :func:`rctc.certificate.independent_rho.partition_upper_bounds`) is derived again
here, in python-flint ``arb`` (outward rounded), from the resolved config and the recorded inputs
(``R``, ``s_tube``, the certified inertia bounds ``mu0_min, mu_min, mu_max`` of the ``lmi``
section, re-proved by the verifier's ``inertia`` check).  Nothing is imported from
``rctc.bound``, ``rctc.model``, ``rctc.sim``, ``rctc.lmi`` or ``rctc.problem``: the model is the
verifier's own Lagrangian (:func:`rctc.certificate.independent.chain_dynamics`), the trajectory is
parsed and differentiated here, every enclosure is this module's.  Planar arms only.

1. Tube
-------
While ``|S_i| <= s_i`` on ``[0, t]``, ``e' = -gamma e + S`` gives ``|e_i| <= max(|e0_i|, s_i/gamma)``
and ``|de_i| = |S_i - gamma e_i| <= s_i + gamma |e_i|``; the recorded tube must contain that:
``E_i >= max(|e0_i|, s_i/gamma)``, ``dE_i >= s_i + gamma E_i`` (checked in arb).

2. Inertia metric over the tube
-------------------------------
``M_abs[i][j] >= sup |M_ij|`` and ``P_i >= sup (M^{-1})_ii`` over the parameter box x time x
``|e| <= E`` (``q = q_d(t) + e``): ``cells`` equal time cells, ``M`` of the own Lagrangian in arb on
the cell's joint box and the parameter box; ``(M^{-1})_ii`` from an interval inverse (``arb_mat``),
the parameter box bisected (widest relative range among the parameters ``M`` depends on) up to
``split_budget`` sub-boxes where the inverse cannot be proved, else ``1/mu_min``
(``(M^{-1})_ii <= lambda_max(M^{-1})``).

3. Lyapunov arithmetic (derived here from ``V = S^T M S / 2``)
---------------------------------------------------------------
Closed loop (DESIGN.md) with the held robust term and the sampled-data perturbation ``w``
(``|w_i| <= W_i``, 0 in continuous time): ``M dS + C S = -kv M0 S - k sat(S_k/phi) - rho + w``.
With ``dM - 2C`` skew, ``dV/dt = S^T M dS + S^T dM S / 2 = -kv S^T M0 S - sum_i (k_i S_i
sat(S_k,i/phi_i) + (rho_i - w_i) S_i)``.  ``S^T M0 S >= mu0_min |S|^2``; ``|S_i - S_k,i| <= b_i``
(the band) gives ``sgn(S_i) S_k,i >= |S_i| - b_i`` and, ``sat`` being odd and increasing,
``S_i sat(S_k,i/phi_i) >= s sat((s - b_i)/phi_i)`` (``s = |S_i|``).  Hence ``dV/dt <= -sum_i
h_i(|S_i|)``, ``h_i(s) = c s^2 - R'_i s + k_i s sat((s - b_i)/phi_i)``, ``c = kv mu0_min``,
``R' = R + W``.  ``h_i`` is piecewise quadratic ``A s^2 - B s`` (``sat = -1``: ``A = c, B = R' + k``
on ``s <= b - phi``; the layer: ``A = c + k/phi, B = R' + k b/phi``; ``sat = 1``: ``A = c, B = R' - k``
on ``s >= b + phi``).  In-layer alternative (a recorded finite ``band_in``, ``b_in >= h A_ex /
(1 - theta)``): while ``|S_k| <= phi``, ``S = (1 - lambda) S_k + delta``, ``0 <= lambda <= theta < 1``,
``|delta| <= h A_ex``, so ``S S_k = (S^2 - S delta)/(1 - lambda) >= s^2 - s b_in``: the cover
``(c + k/phi, R' + k b_in/phi)`` on ``s <= phi + b``, and outside the layer (``s >= phi - b``)
``(c, R' - k)`` for ``s >= b``, ``(c, R' + k)`` for ``s <= b``.  A *cover* is a list of pieces
``(A, B, lo, hi)`` such that every ``s`` lies in a piece with ``h(s) >= A s^2 - B s``; each joint
takes, quantity by quantity, the better of its valid covers.

* ``H_i >= -inf h_i`` (per piece the vertex value, or an end point);
* on ``Omega = {sum h_i < 0}``: ``h_i(|S_i|) < sum_{j != i} H_j``, so ``|S_i| <= rho_i``, the largest
  ``s`` of the cover with ``A s^2 - B s <= sum_{j != i} H_j`` (per piece ``min(root, hi)``);
* outside ``Omega`` ``dV/dt <= 0``, so ``V(t) <= V_max = max(V_0, V_Om)`` for all t (at a last time
  with ``V = V_max``, V cannot increase further); ``V_Om <= min(sum_ij M_abs,ij rho_i rho_j / 2,
  mu_max |rho|^2 / 2)``, ``V_0 <= min(sum_ij M_abs,ij S0_i S0_j / 2, mu_max S0^2 / 2)``;
* ``S_i = e_i^T M^{-1} (M S)`` and Cauchy-Schwarz in the M inner product: ``|S_i|^2 <= 2 V
  (M^{-1})_ii``, and ``|S|^2 <= 2 V / mu_min``: ``S_all,i = min(sqrt(2 V_max P_i), sqrt(2 V_max /
  mu_min))``; ``e_all,i = max(|e0_i|, S_all,i/gamma)``, ``de_all,i = S_all,i + gamma e_all,i``;
* dual level: with ``D_i = sum_j M_abs,ij t_ij`` (``t_ij = sqrt(M_abs,jj / M_abs,ii)``, ``2 s_i
  s_j <= t s_i^2 + s_j^2 / t``) or ``D_i = mu_max`` (the lower result is used), ``2 V <= sum_i D_i
  |S_i|^2``, and for ``lam > 0`` with ``g_i >= sup_s (D_i s^2/lam - h_i(s))`` (per cover piece),
  ``sum_i h_i >= 2 V/lam - sum_i g_i``: on Omega ``V <= V_d = lam sum_i g_i / 2``, and ``dV/dt <=
  -2 (V - V_d)/lam``, so from ``V_0`` the level ``(1 + delta)^2 V_d`` is reached by ``lam/2 ln((V_0
  - V_d)/(V_1 - V_d))`` (used when below the box level); ``V_Om <= V_d`` too;
* ultimate level ``V_1 = (1 + delta)^2 V_box`` (``V_1 = V_max`` from t = 0 if ``V_0 <= V_Om``):
  while ``V > lam^2 V_box`` some ``|S_i| > lam rho_i`` (else ``V <= lam^2 V_box``), so ``dV/dt <=
  -beta(lam)``, ``beta(lam) = min_i (inf_{s >= lam rho_i} h_i(s) - sum_{j != i} H_j)``; on levels
  ``lam_0 = 1 + delta < ... < lam_N = sqrt(V_0/V_box)``: ``T_S <= sum_j (lam_{j+1}^2 - lam_j^2)
  V_box / beta(lam_j)``; for ``t >= T_S``: ``|S_i| <= S_ult,i = sqrt(2 V_1 P_i)`` and
  ``|e_i(t)| <= e^{-gamma (t - T_S)} e_all,i + S_ult,i/gamma``, ``|de_i| <= S_ult,i + gamma |e_i|``
  (evaluated at the recorded ``T_e``).

4. Peak torque
--------------
``tau = M0(q)(ddq_d - kp e - kv de) + C0(q, dq) dq + G0(q) + v0 dq + p0 sgn(dq) - k sat(S/phi)``
(nominal parameters) over time x tube x ``|S_i| <= S_all,i``: per joint a branch and bound over
``(t, e, de)`` with the own model in arb (``sgn`` of the enclosure of ``dq``, ``[-1, 1]`` if it
contains 0; ``sat`` of the enclosure of ``S/phi`` intersected with the bound) until the bound is
below the claim or ``cells`` box evaluations are spent; the cell centres give attained values (a
value above the claim is a contradiction: the claim is wrong).

5. Sampled-data perturbation
----------------------------
Under a zero-order hold of the whole torque (period h) the perturbation ``W``, the band and the
in-layer band (section 3) are derived here too (:func:`sampled_perturbation`): the held torque's
smooth CTC part moves by at most ``h`` times its time derivative along the path (mean value
theorem; the derivative of the own symbolic CTC law, with ``|dde| <= x`` from ``|dde| <= c + B
|dde|`` proved by a contraction, :func:`_fixed_point`, using ``|M^{-1} M0|`` and ``|M^{-1}|`` over
the tube), the held Coulomb sign adds ``2 p0_i`` (time-uniformly: the generator's reversal-window
refinement is not re-derived, so a claim that needs it stays unconfirmed), the band is ``h sup
|dS_i|``.  The own ``W``, band and in-layer band enter section 3; the recorded ones are claims (none
relied on).

Result: :func:`confirm` returns the verifier's own numbers, ``confirmed`` (every claim the verdict
relies on is at least the own bound, within ``tol``, and the tube closes with the own numbers),
``unconfirmed`` (the own method is weaker than a claim: inconclusive, not wrong) and
``contradicted`` (a point value above a claim: the certificate is wrong).
"""
from __future__ import annotations

import functools
import heapq
import itertools
import math

import numpy as np
import sympy as sp
from flint import arb, arb_mat

from rctc.certificate.independent import chain_dynamics, names_for
from rctc.certificate.independent_rho import _lambdify_arb
from rctc.errors import InputError
from rctc.expr import T as _T
from rctc.expr import parse_expression

__all__ = ["Setup", "tube_metric", "lyapunov_bounds", "own_peak_torque", "confirm", "DELTA"]

DELTA = 1e-2      # the ultimate level (1 + delta)^2 V_box (a choice; the claim is checked at its T_e)
TOL = 1e-3        # a claim is confirmed when the own bound is <= claim (1 + TOL)


def _up(x) -> float:
    """A float >= every point of the arb ball."""
    u = float(arb(x).upper())
    return math.nextafter(u, math.inf) if u != 0.0 else 0.0


def _iv(a: float, b: float) -> arb:
    """An arb ball containing the closed interval [a, b] (a <= b)."""
    return arb(float(a)).union(arb(float(b)))


def _nonneg(x: arb) -> arb:
    return x if x >= 0 else (arb(0) if x <= 0 else x.nonnegative_part())


def _amax(xs) -> arb:
    out = xs[0]
    for x in xs[1:]:
        out = out.max(x)
    return out


# ----------------------------------------------------------------------------------------------
# the config: numbers, parameter box, trajectory, own model functions
# ----------------------------------------------------------------------------------------------
class Setup:
    """The config's numbers as arb and the verifier's own arb functions (planar chain)."""

    def __init__(self, config: dict):
        links = config["model"]["links"]
        self.n = n = len(links)
        self.names = names_for(n)
        nom = {}
        for i, lk in enumerate(links, start=1):
            nom.update({f"m{i}": lk["mass"], f"l{i}": lk["length"], f"lc{i}": lk["com"],
                        f"I{i}": lk["inertia"], f"v{i}": lk["viscous"], f"p{i}": lk["coulomb"]})
        nom["g"] = config["model"]["gravity"]
        self.nominal = {k: float(v) for k, v in nom.items()}
        unc = config["uncertainty"]
        self.unc = {k: (float(v[0]), float(v[1])) for k, v in unc["absolute"].items()}
        self.tied = tuple(i for i in range(1, n + 1) if unc["tie_com"] and f"l{i}" in self.unc
                          and f"lc{i}" not in self.unc)
        g = config["gains"]
        self.kp, self.kv = arb(float(g["kp"])), arb(float(g["kv"]))
        gam = self.kp / self.kv
        self.gamma = gam.union(arb(float(g["gamma"]))) if "gamma" in g else gam
        ie = config["initial_error"]
        self.e0 = np.abs(np.broadcast_to(np.asarray(ie["e"], float), (n,)))
        self.de0 = np.abs(np.broadcast_to(np.asarray(ie["de"], float), (n,)))
        tr = config["trajectory"]
        self.t_range = (float(tr["t_range"][0]), float(tr["t_range"][1]))
        self.exprs = tuple(tr["q_d"])
        self.th0 = [arb(self.nominal[nm]) for nm in self.names]

    def theta_box(self, sub: dict | None = None) -> list:
        """arb enclosures of the true parameters over the box (``sub``: name -> (lo, hi) of a
        sub-box); a tied ``lc_i`` moves with ``l_i``."""
        rng = dict(self.unc, **(sub or {}))
        th = {nm: (_iv(*rng[nm]) if nm in rng else arb(self.nominal[nm])) for nm in self.names}
        for i in self.tied:
            th[f"lc{i}"] = arb(self.nominal[f"lc{i}"]) / arb(self.nominal[f"l{i}"]) * th[f"l{i}"]
        return [th[nm] for nm in self.names]

    @property
    def traj(self):
        return _traj_fn(self.exprs)

    @property
    def M_fn(self):
        return _M_fn(self.n)

    def S0_joint(self) -> list:
        """``|S_i(0)| <= gamma |e0_i| + |de0_i|`` (arb)."""
        return [self.gamma * arb(float(a)) + arb(float(b)) for a, b in zip(self.e0, self.de0, strict=True)]


@functools.lru_cache(maxsize=16)
def _traj_fn(exprs: tuple):
    """``t -> [q_d..., dq_d..., ddq_d...]`` in arb (parsed by the safe parser, differentiated here)."""
    ex = [parse_expression(s, field=f"trajectory.q_d[{i}]") for i, s in enumerate(exprs)]
    out = ex + [sp.diff(e, _T) for e in ex] + [sp.diff(e, _T, 2) for e in ex]
    return _lambdify_arb([_T], out)


@functools.lru_cache(maxsize=8)
def _M_fn(n: int):
    cd = chain_dynamics(n)
    return _lambdify_arb(list(cd.q) + list(cd.theta), [cd.M[i, j] for i in range(n) for j in range(n)])


@functools.lru_cache(maxsize=16)
def _tau_exprs(n: int, exprs: tuple):
    """``(args, tau)``: ``tau_i = M0 (ddq_d - kp e - kv de) + C0 dq + G0 + v0 dq + p0 sgn`` (without
    the robust term) in ``args = (t, e, de, sgn, theta, kp, kv)``."""
    cd = chain_dynamics(n)
    ex = [parse_expression(s, field=f"trajectory.q_d[{i}]") for i, s in enumerate(exprs)]
    e = sp.symbols(f"ce1:{n + 1}", real=True)
    de = sp.symbols(f"cde1:{n + 1}", real=True)
    sg = sp.symbols(f"csg1:{n + 1}", real=True)
    kp, kv = sp.symbols("ckp ckv", real=True)
    th = dict(zip(names_for(n), cd.theta, strict=True))
    qs = {cd.q[i]: ex[i] + e[i] for i in range(n)}
    qs.update({cd.dq[i]: sp.diff(ex[i], _T) + de[i] for i in range(n)})
    a = [sp.diff(ex[j], _T, 2) - kp * e[j] - kv * de[j] for j in range(n)]
    dq = [cd.dq[j] for j in range(n)]
    tau = []
    for i in range(n):
        x = sum(cd.M[i, j] * a[j] + cd.C[i, j] * dq[j] for j in range(n)) + cd.G[i] \
            + th[f"v{i + 1}"] * dq[i] + th[f"p{i + 1}"] * sg[i]
        tau.append(x.subs(qs))
    return [_T] + list(e) + list(de) + list(sg) + list(cd.theta) + [kp, kv], tau


@functools.lru_cache(maxsize=16)
def _tau_fn(n: int, exprs: tuple):
    """``(t, e, de, sgn, theta, kp, kv) -> tau_i`` (:func:`_tau_exprs`) in arb."""
    return _lambdify_arb(*_tau_exprs(n, exprs))


@functools.lru_cache(maxsize=16)
def _ctc_grad_fn(n: int, exprs: tuple):
    """Same arguments as :func:`_tau_fn`; per joint ``i`` the partial derivatives of the smooth part
    (``sgn`` terms dropped) ``[d/dt, d/de_1.., d/dde_1..]``, row-major (``n (1 + 2 n)`` values)."""
    args, tau = _tau_exprs(n, exprs)
    sg = args[1 + 2 * n:1 + 3 * n]
    out = []
    for x in tau:
        x = x.subs({v: 0 for v in sg})
        out += [sp.diff(x, v) for v in args[:1 + 2 * n]]
    return _lambdify_arb(args, out)


@functools.lru_cache(maxsize=8)
def _nle_fn(n: int):
    """``(q, dq, theta) -> C dq + G + v dq`` (true parameters; the Coulomb term bounded apart)."""
    cd = chain_dynamics(n)
    th = dict(zip(names_for(n), cd.theta, strict=True))
    out = [sum((cd.C[i, j] * cd.dq[j] for j in range(n)), sp.Integer(0)) + cd.G[i]
           + th[f"v{i + 1}"] * cd.dq[i] for i in range(n)]
    return _lambdify_arb(list(cd.q) + list(cd.dq) + list(cd.theta), out)


# ----------------------------------------------------------------------------------------------
# 2. inertia metric over the tube
# ----------------------------------------------------------------------------------------------
def _time_cells(st: Setup, cells: int):
    t0, t1 = st.t_range
    edges = np.linspace(t0, t1, int(cells) + 1)
    edges[0], edges[-1] = t0, t1
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        yield _iv(a, b)


def _M_dims(st: Setup) -> list:
    """Uncertain parameters ``M`` depends on (masses, lengths, COMs, inertias), widest first
    (relative range)."""
    dims = [nm for nm in st.unc if nm.rstrip("0123456789") in ("m", "l", "lc", "I")]
    return sorted(dims, key=lambda nm: -(st.unc[nm][1] - st.unc[nm][0]) / max(abs(st.nominal[nm]), 1e-300))




def _angle_hull(st: Setup, E, cells: int) -> list:
    """Per joint ``[lo, hi]`` containing ``q_d,j(t) + e_j`` for every ``t`` and ``|e_j| <= E_j`` (the
    union over ``cells`` time cells of arb enclosures)."""
    lo, hi = [math.inf] * st.n, [-math.inf] * st.n
    for tc in _time_cells(st, cells):
        tr = st.traj(tc)
        for j in range(st.n):
            x = tr[j] + _iv(-float(E[j]), float(E[j]))
            lo[j] = min(lo[j], float(x.lower()))
            hi[j] = max(hi[j], float(x.upper()))
    return [(math.nextafter(a, -math.inf), math.nextafter(b, math.inf)) for a, b in zip(lo, hi, strict=True)]


class _MetricDomain:
    """The box (relative angles ``q_2..q_n``) x (the uncertain parameters ``M`` depends on): every
    ``M`` over box x time x tube has its arguments in it."""

    def __init__(self, st: Setup, E, cells: int):
        self.st = st
        hull = _angle_hull(st, E, cells)[1:]
        self.pnames = _M_dims(st)
        self.lo0 = np.array([a for a, _ in hull] + [st.unc[nm][0] for nm in self.pnames], float)
        self.hi0 = np.array([b for _, b in hull] + [st.unc[nm][1] for nm in self.pnames], float)
        self.scale = np.where(self.hi0 > self.lo0, self.hi0 - self.lo0, 1.0)

    def M(self, lo, hi) -> list:
        """arb entries of ``M`` (row-major) on the sub-box ``[lo, hi]`` (``lo == hi``: a point)."""
        n, k = self.st.n, self.st.n - 1
        q = [arb(0)] + [_iv(a, b) for a, b in zip(lo[:k], hi[:k], strict=True)]
        sub = {nm: (float(lo[k + i]), float(hi[k + i])) for i, nm in enumerate(self.pnames)}
        return list(self.st.M_fn(*(q + self.st.theta_box(sub))))[:n * n]

    def MM0(self, lo, hi) -> list:
        """``M`` (true parameters on the sub-box) then ``M0`` (nominal) at the same angles."""
        n, k = self.st.n, self.st.n - 1
        q = [arb(0)] + [_iv(a, b) for a, b in zip(lo[:k], hi[:k], strict=True)]
        return self.M(lo, hi) + list(self.st.M_fn(*(q + self.st.th0)))[:n * n]


def _inv_m0(MM: list, n: int, i: int, j: int, cap: arb) -> arb:
    """``|(M^{-1} M0)_ij|`` (``MM``: :meth:`_MetricDomain.MM0`); ``cap sum_l |M0_lj|`` when the
    interval inverse fails (``|M^{-1}|_il <= cap = 1/mu_min``)."""
    M0 = MM[n * n:]
    try:
        return abs((arb_mat(n, n, MM[:n * n]).inv() * arb_mat(n, n, M0))[i, j])
    except (ZeroDivisionError, ValueError):
        return cap * sum((abs(M0[l_ * n + j]) for l_ in range(n)), arb(0))


def _inv_entry(M: list, n: int, i: int, cap: arb, j: int | None = None) -> arb:
    """``|(M^{-1})_ij|`` (``j`` None: ``i``), at most ``cap`` (``1/mu_min`` bounds every entry)."""
    try:
        return abs(arb_mat(n, n, M).inv()[i, i if j is None else j]).min(cap)
    except (ZeroDivisionError, ValueError):
        return cap


def _maximise(dom: _MetricDomain, f, budget: int, rel: float = 1e-6, ev=None) -> tuple[float, float]:
    """Branch and bound for ``sup f`` over the metric domain (``f``: entries of M -> arb; ``ev``:
    the entries of a sub-box, default :meth:`_MetricDomain.M`): ``(upper, attained lower)``;
    bisects the widest scaled dimension of the worst box until the gap is below ``rel`` or
    ``budget`` box evaluations are spent (a count: deterministic)."""
    lo0, hi0 = dom.lo0, dom.hi0
    ev = ev or dom.M

    def point(lo, hi):
        z = 0.5 * (lo + hi)
        return float(f(ev(z, z)).lower())
    best = point(lo0, hi0)
    heap = [(-_up(f(ev(lo0, hi0))), 0, lo0, hi0)]
    count, used = 1, 1
    while used < budget and -heap[0][0] > best * (1 + rel) + 1e-300:
        _, _, lo, hi = heapq.heappop(heap)
        if lo.size == 0:
            break
        d = int(np.argmax((hi - lo) / dom.scale))
        mid = 0.5 * (lo[d] + hi[d])
        for a, b in ((lo[d], mid), (mid, hi[d])):
            l2, h2 = lo.copy(), hi.copy()
            l2[d], h2[d] = a, b
            best = max(best, point(l2, h2))
            count += 1
            used += 1
            heapq.heappush(heap, (-_up(f(ev(l2, h2))), count, l2, h2))
    return -heap[0][0], best


def tube_metric(st: Setup, E, *, mu_min: float, cells: int = 512, budget: int = 400) -> dict:
    """``M_abs``, ``Minv_abs``, ``MinvM0_abs`` (``|M^{-1} M0|``, n x n) and ``Minv_diag`` (n) over
    box x time x ``|e| <= E`` (module docstring,
    section 2): the angle hull from ``cells`` time cells, then per entry a branch and bound of
    ``budget`` box evaluations over the relative angles x the parameters ``M`` depends on (interval
    inverses, ``arb_mat``; ``1/mu_min`` where one cannot be proved).  Floats rounded up; the
    attained lower ends in ``*_lower``."""
    n = st.n
    dom = _MetricDomain(st, E, cells)
    cap = 1 / arb(float(mu_min))
    Ma, Ml = [[0.0] * n for _ in range(n)], [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            u, lw = _maximise(dom, lambda M, i=i, j=j: abs(M[i * n + j]), budget)
            Ma[i][j] = Ma[j][i] = u
            Ml[i][j] = Ml[j][i] = lw
    Ia = [[0.0] * n for _ in range(n)]
    Pl = [0.0] * n
    for i in range(n):
        for j in range(i, n):
            u, lw = _maximise(dom, lambda M, i=i, j=j: _inv_entry(M, n, i, cap, j), budget)
            Ia[i][j] = Ia[j][i] = min(u, _up(cap))
            if i == j:
                Pl[i] = lw
    Q = [[_maximise(dom, lambda MM, i=i, j=j: _inv_m0(MM, n, i, j, cap), budget, ev=dom.MM0)[0]
          for j in range(n)] for i in range(n)]
    return {"cells": int(cells), "budget": int(budget), "M_abs": Ma,
            "Minv_diag": [Ia[i][i] for i in range(n)], "Minv_abs": Ia, "MinvM0_abs": Q, "M_abs_lower": Ml,
            "Minv_diag_lower": Pl}


# ----------------------------------------------------------------------------------------------
# 3. Lyapunov arithmetic
# ----------------------------------------------------------------------------------------------
def covers(c: arb, R: arb, k: arb, phi: float, b: float, b_in: float | None) -> list:
    """The valid covers of ``h(s) = c s^2 - R s + k s sat((s - b)/phi)`` (module docstring,
    section 3): lists of pieces ``(A, B, lo, hi)`` (``hi`` None: unbounded)."""
    ph, ba = arb(float(phi)), arb(float(b))
    out = []
    plain = []
    if phi == 0:
        if b > 0:
            plain.append((c, R + k, arb(0), ba))
        plain.append((c, R - k, ba, None))
    else:
        if b > phi:
            plain.append((c, R + k, arb(0), ba - ph))
        plain.append((c + k / ph, R + k * ba / ph, _nonneg(ba - ph), ba + ph))
        plain.append((c, R - k, ba + ph, None))
    out.append(plain)
    if b_in is not None and phi > 0 and math.isfinite(b_in):
        alt = [(c + k / ph, R + k * arb(float(b_in)) / ph, arb(0), ph + ba)]
        if 2 * b > phi:
            alt.append((c, R + k, _nonneg(ph - ba), ba))
        alt.append((c, R - k, ba, None))
        out.append(alt)
    return out


def _piece_inf(A: arb, B: arb, lo: arb, hi) -> arb:
    """A lower bound of ``A s^2 - B s`` on ``[lo, hi]`` (``A > 0``; ``hi`` None: unbounded)."""
    v = B / (2 * A)
    if v <= lo:
        return A * lo * lo - B * lo
    if hi is not None and v >= hi:
        return A * hi * hi - B * hi
    return -(B * B) / (4 * A)


def depth(cover: list) -> arb:
    """``H >= max(0, -inf_{s >= 0} h(s))``."""
    return _nonneg(-_amin([_piece_inf(A, B, lo, hi) for A, B, lo, hi in cover]))


def inf_from(cover: list, x: arb) -> arb:
    """A lower bound of ``inf_{s >= x} h(s)``."""
    vals = []
    for A, B, lo, hi in cover:
        if hi is not None and hi < x:
            continue
        vals.append(_piece_inf(A, B, lo.max(x), hi))
    return _amin(vals)


def radius(cover: list, beta: arb) -> arb:
    """``>= sup {s >= 0 : h(s) <= beta}`` (``beta >= 0``): per piece ``min(largest root of A s^2 - B s
    = beta, hi)``; a piece whose root is provably below its ``lo`` contributes nothing."""
    vals = [arb(0)]
    for A, B, lo, hi in cover:
        r = (B + _nonneg(B * B + 4 * A * beta).sqrt()) / (2 * A)
        r = _nonneg(r)
        if r < lo:
            continue
        vals.append(r if hi is None else r.min(hi))
    return _amax(vals)


def _amin(xs) -> arb:
    out = xs[0]
    for x in xs[1:]:
        out = out.min(x)
    return out


def _quad(Ma, x) -> arb:
    n = len(x)
    return sum((arb(float(Ma[i][j])) * x[i] * x[j] for i in range(n) for j in range(n)), arb(0)) / 2


# long: the all-time bounds, the ultimate level and its reaching time, in the docstring's order
def lyapunov_bounds(st: Setup, R, k, phi, *, mu0_min: float, mu_min: float, mu_max: float, metric: dict,
                    band=None, band_in=None, delta: float = DELTA, pieces: int = 24) -> dict:
    """The verifier's own all-time and ultimate bounds (module docstring, section 3) from
    ``R' >= sup |rho_i - w_i|`` (``R``), the band of the held robust term and the tube metric.
    Floats rounded up (``T_S`` inf: no reaching time found)."""
    n = st.n
    band = [0.0] * n if band is None else [float(x) for x in band]
    band_in = [None] * n if band_in is None else [None if x is None else float(x) for x in band_in]
    c = arb(float(st.kv.mid())) * arb(float(mu0_min)) if st.kv.rad() == 0 else st.kv * arb(float(mu0_min))
    cv = [covers(c, arb(float(R[i])), arb(float(k[i])), float(phi[i]), band[i], band_in[i]) for i in range(n)]
    H = [_amin([depth(x) for x in cv[i]]) for i in range(n)]
    HS = [sum((H[j] for j in range(n) if j != i), arb(0)) for i in range(n)]
    rho = [_amin([radius(x, HS[i]) for x in cv[i]]) for i in range(n)]
    Ma, Pd = metric["M_abs"], [arb(float(x)) for x in metric["Minv_diag"]]
    mmax, mmin = arb(float(mu_max)), arb(float(mu_min))
    Vbox = _quad(Ma, rho)
    V2 = mmax * sum((r * r for r in rho), arb(0)) / 2
    # the dual level with the weights of M_abs, or with D_i = mu_max (2 V <= mu_max |S|^2): the lower
    Vd, lam = _dual_level(cv, _weights(Ma), c)
    Vd2, lam2 = _dual_level(cv, [mmax] * n, c)
    if Vd2 is not None and (Vd is None or float(Vd2.upper()) < float(Vd.upper())):
        Vd, lam = Vd2, lam2
    VOm = Vbox.min(V2) if Vd is None else Vbox.min(V2).min(Vd)
    s0 = st.S0_joint()
    V0 = _quad(Ma, s0).min(mmax * sum((x * x for x in s0), arb(0)) / 2)
    Vmax = V0.max(VOm)
    gam = st.gamma
    S_all = [(2 * Vmax * Pd[i]).sqrt().min((2 * Vmax / mmin).sqrt()) for i in range(n)]
    e_all = [arb(float(st.e0[i])).max(S_all[i] / gam) for i in range(n)]
    de_all = [S_all[i] + gam * e_all[i] for i in range(n)]
    lam1 = 1 + arb(float(delta))
    V1, route = lam1 * lam1 * Vbox, "box"
    if Vd is not None and Vd > 0 and lam1 * lam1 * Vd < V1:
        V1, route = lam1 * lam1 * Vd, "dual"
    if V0 <= VOm:                     # V(t) <= V_Om for all t: the ultimate level from t = 0
        V1, T_S, route = Vmax, arb(0), "all-time"
    elif V0 <= V1:
        T_S = arb(0)
    elif route == "box":
        T_S = _reach_time(cv, HS, rho, Vbox, V0, lam1, pieces)
    else:                             # V - V_d <= (V0 - V_d) exp(-2 t / lam)
        T_S = arb(lam) / 2 * ((V0 - Vd) / (V1 - Vd)).log()
    S_ult = [_nonneg(2 * V1 * Pd[i]).sqrt().min(_nonneg(2 * V1 / mmin).sqrt()).min(S_all[i])
             for i in range(n)]
    # every joint has a cover with all B <= 0 (h_i(s) >= c s^2): dV/dt <= -(2 c / mu_max) V, V -> 0
    asym = all(any(all(B <= 0 for _A, B, _lo, _hi in x) for x in cv[i]) for i in range(n))
    return {"asymptotic": bool(asym), "H": [_up(x) for x in H], "rho": [_up(x) for x in rho],
            "V_box": _up(Vbox), "V_2": _up(V2), "V_dual": None if Vd is None else _up(Vd), "route": route,
            "V0": _up(V0), "V_max": _up(Vmax), "V1": _up(V1),
            "S_all_joint": [_up(x) for x in S_all], "S_all": _up((2 * Vmax / mmin).sqrt()),
            "e_all": [_up(x) for x in e_all], "de_all": [_up(x) for x in de_all],
            "T_S": math.inf if T_S is None else _up(T_S), "S_ult_joint": [_up(x) for x in S_ult]}


def _cover_g(cover: list, w: arb):
    """``>= sup_{s >= 0} (w s^2 - A s^2 + B s)`` over the pieces (None: unbounded)."""
    vals = []
    for A, B, _lo, hi in cover:
        Bp = _nonneg(B)
        if A > w:
            v = Bp * Bp / (4 * (A - w))
            vals.append(v if hi is None else v.min(Bp * hi))
        elif hi is not None:
            vals.append(_nonneg(w - A) * hi * hi + Bp * hi)
        else:
            return None
    return _amax(vals)


def _weights(Ma) -> list:
    """``D_i = sum_j M_abs,ij t_ij``, ``t_ij = sqrt(M_abs,jj / M_abs,ii)`` (a float choice): ``2 V <=
    sum_i D_i S_i^2``."""
    n = len(Ma)
    M = [[arb(float(x)) for x in row] for row in Ma]
    dg = [float(Ma[i][i]) for i in range(n)]
    return [sum((M[i][j] * arb(1.0 if i == j or min(dg[i], dg[j]) <= 0 else math.sqrt(dg[j] / dg[i]))
                 for j in range(n)), arb(0)) for i in range(n)]


def _dual_level(cv, D: list, c: arb):
    """``(V_d, lam)`` with ``V <= V_d`` on Omega and ``dV/dt <= -2 (V - V_d)/lam`` given ``2 V <= sum_i
    D_i S_i^2`` (module docstring, section 3), or ``(None, None)``; ``lam`` a deterministic float
    search (only a choice)."""
    n = len(cv)

    def val(lam: float):
        gs = [[_cover_g(x, D[i] / arb(lam)) for x in cv[i]] for i in range(n)]
        gs = [[g for g in row if g is not None] for row in gs]
        if not all(gs):
            return None
        return arb(lam) * sum((_amin(row) for row in gs), arb(0)) / 2

    lo = max(float((D[i] / c).upper()) for i in range(n)) * (1 + 1e-6)
    if not (math.isfinite(lo) and lo > 0):
        return None, None
    def f(x: float) -> float:
        v = val(lo * math.exp(x))
        return math.inf if v is None else float(v.upper())
    best, x0 = min((f(0.25 * j), 0.25 * j) for j in range(121))
    if not math.isfinite(best):
        return None, None
    a, b = max(0.0, x0 - 0.25), x0 + 0.25            # ternary refinement (40 steps, a choice)
    for _ in range(40):
        m1, m2 = a + (b - a) / 3, b - (b - a) / 3
        a, b = (a, m2) if f(m1) <= f(m2) else (m1, b)
    x = x0 if f(x0) <= f(0.5 * (a + b)) else 0.5 * (a + b)
    return val(lo * math.exp(x)), lo * math.exp(x)


def _reach_time(cv, HS, rho, Vbox, V0, lam1: arb, pieces: int):
    """``T_S`` from ``V <= V0`` down to ``lam1^2 V_box`` (module docstring), or None."""
    if not Vbox > 0:
        return None
    top = (V0 / Vbox).sqrt()
    lt, tt = float(lam1.upper()), float(top.upper())
    levels = [arb(lt * (tt / lt) ** (j / pieces)) for j in range(pieces)] + [top]
    levels[0] = lam1
    T = arb(0)
    for j in range(pieces):
        beta = _amin([_amax([inf_from(x, levels[j] * rho[i]) for x in cv[i]]) - HS[i]
                      for i in range(len(rho))])
        if not beta > 0:
            return None
        # a float level above ``top`` only widens the range covered (the last step then adds 0)
        T += _nonneg(levels[j + 1] * levels[j + 1] - levels[j] * levels[j]) * Vbox / beta
    return T


def ultimate_at(st: Setup, own: dict, T_e: float) -> dict:
    """Own bounds on ``|e_i(t)|, |de_i(t)|`` for all ``t >= T_e`` (needs a finite ``T_S <= T_e``):
    ``e^{-gamma (T_e - T_S)} e_all,i + S_ult,i/gamma`` (never above ``e_all``); ``T_e = inf``: the
    limit superior, 0 when ``own["asymptotic"]`` (every joint has a cover with ``h_i(s) >= c s^2``,
    so ``dV/dt <= -(2 c/mu_max) V``)."""
    n = st.n
    if not math.isfinite(T_e) and own.get("asymptotic"):     # V -> 0: |e|, |de| -> 0
        return {"e_ult": [0.0] * n, "de_ult": [0.0] * n}
    if not (math.isfinite(own["T_S"]) and own["T_S"] <= T_e):
        return {"e_ult": [math.inf] * n, "de_ult": [math.inf] * n}
    g = st.gamma
    # T_e = inf ("asymptotically"): the bound of the limit superior
    w = arb(0) if not math.isfinite(T_e) else (-g * _nonneg(arb(float(T_e)) - arb(float(own["T_S"])))).exp()
    e = [(w * arb(own["e_all"][i]) + arb(own["S_ult_joint"][i]) / g).min(arb(own["e_all"][i]))
         for i in range(n)]
    de = [(arb(own["S_ult_joint"][i]) + g * e[i]).min(arb(own["de_all"][i])) for i in range(n)]
    return {"e_ult": [_up(x) for x in e], "de_ult": [_up(x) for x in de]}


# ----------------------------------------------------------------------------------------------
# 4. peak torque
# ----------------------------------------------------------------------------------------------
def _sat_enc(s: arb, phi: float) -> arb:
    """An enclosure of ``sat(s/phi)`` for every point of the ball ``s`` (the sign set if phi = 0)."""
    if phi == 0:
        return arb(1) if s > 0 else (arb(-1) if s < 0 else _iv(-1, 1))
    x = s / arb(float(phi))
    lo = math.nextafter(float(x.lower()), -math.inf)
    hi = math.nextafter(float(x.upper()), math.inf)
    lo, hi = min(max(lo, -1.0), 1.0), min(max(hi, -1.0), 1.0)     # sat = clamp to [-1, 1]
    return arb(lo) if lo == hi else _iv(lo, hi)


class _Torque:
    """``tau`` of the own model over a box of ``(t, e, de)`` (arb) and at its centre (an arb point
    value: an attained value, rigorous up to the ball's width)."""

    def __init__(self, st: Setup, k, phi, S_bound):
        self.st, self.n = st, st.n
        self.f = _tau_fn(st.n, st.exprs)
        self.k = [arb(float(x)) for x in k]
        self.phi = [float(x) for x in phi]
        self.Sb = [_iv(-float(x), float(x)) for x in S_bound]

    def _eval(self, t, e, de):
        n, st = self.n, self.st
        tr = st.traj(t)
        dq = [tr[n + i] + de[i] for i in range(n)]
        sg = [arb(1) if x > 0 else (arb(-1) if x < 0 else _iv(-1, 1)) for x in dq]
        base = self.f(*([t] + e + de + sg + st.th0 + [st.kp, st.kv]))
        out = []
        for i in range(n):
            s = st.gamma * e[i] + de[i]
            if not s.overlaps(self.Sb[i]):
                return None                       # the box misses |S_i| <= S_bound,i
            s = s.intersection(self.Sb[i])
            out.append(base[i] - self.k[i] * _sat_enc(s, self.phi[i]))
        return out

    def enclose(self, lo, hi):
        n = self.n
        return self._eval(_iv(lo[0], hi[0]), [_iv(lo[1 + i], hi[1 + i]) for i in range(n)],
                          [_iv(lo[1 + n + i], hi[1 + n + i]) for i in range(n)])

    def point(self, z):
        n = self.n
        return self._eval(arb(float(z[0])), [arb(float(x)) for x in z[1:1 + n]],
                          [arb(float(x)) for x in z[1 + n:]])


# long: one branch and bound per joint, stopped at the claim or the budget
def own_peak_torque(st: Setup, E, dE, *, k, phi, S_bound, claim, cells: int) -> dict:
    """Per joint an upper bound on ``sup |tau_i|`` over time x tube x ``|S_i| <= S_bound,i`` (module
    docstring, section 4): bisection (widest scaled dimension) of the box with the largest bound
    until it is ``<= claim_i`` or ``cells`` box evaluations are spent; ``lower``: the largest value
    attained at a cell centre inside the set (rigorous lower end), with its point."""
    n = st.n
    ev = _Torque(st, k, phi, S_bound)
    t0, t1 = st.t_range
    lo0 = np.array([t0] + [-float(x) for x in E] + [-float(x) for x in dE])
    hi0 = np.array([t1] + [float(x) for x in E] + [float(x) for x in dE])
    scale = np.where(hi0 > lo0, hi0 - lo0, 1.0)
    upper, lower, where, used_all = [], [], [], 0
    for i in range(n):
        best, arg = 0.0, None

        def bound(lo, hi, i=i):
            nonlocal best, arg
            z = 0.5 * (lo + hi)
            p = ev.point(z)
            if p is not None and float(abs(p[i]).lower()) > best:
                best, arg = float(abs(p[i]).lower()), z.tolist()
            enc = ev.enclose(lo, hi)
            return 0.0 if enc is None else _up(abs(enc[i]))
        heap = [(-bound(lo0, hi0), 0, lo0, hi0)]
        used = 1
        while used < cells and -heap[0][0] > float(claim[i]):
            _, _, lo, hi = heapq.heappop(heap)
            d = int(np.argmax((hi - lo) / scale))
            mid = 0.5 * (lo[d] + hi[d])
            for a, b in ((lo[d], mid), (mid, hi[d])):
                l2, h2 = lo.copy(), hi.copy()
                l2[d], h2[d] = a, b
                used += 1
                heapq.heappush(heap, (-bound(l2, h2), used, l2, h2))
        upper.append(-heap[0][0])
        lower.append(best)
        where.append(arg)
        used_all += used
    return {"upper": upper, "lower": lower, "at": where, "cells": used_all}


def own_reachable(st: Setup, k, phi) -> list:
    """``max |tau_i|`` over the corners of the initial set at ``t0`` (own model, arb point values;
    ``sgn(0) = 0`` as the generator's float evaluation, for an exact 0 only; ``[-1, 1]`` for a ball
    around 0): balls containing the exact values."""
    n = st.n
    f = _tau_fn(n, st.exprs)
    t0 = arb(st.t_range[0])
    tr = st.traj(t0)
    out = [arb(0)] * n
    corners = itertools.product((-1.0, 1.0), repeat=2 * n) if 2 * n <= 12 else [(1.0,) * (2 * n),
                                                                                (-1.0,) * (2 * n)]
    for sg in corners:
        e = [arb(sg[i] * float(st.e0[i])) for i in range(n)]
        de = [arb(sg[n + i] * float(st.de0[i])) for i in range(n)]
        dq = [tr[n + i] + de[i] for i in range(n)]
        # sgn(0) = 0 only for an exact 0; a ball around 0 (the float value's sign unknown): [-1, 1]
        sgn = [arb(1) if x > 0 else (arb(-1) if x < 0 else (arb(0) if x == 0 else _iv(-1, 1))) for x in dq]
        base = f(*([t0] + e + de + sgn + st.th0 + [st.kp, st.kv]))
        for i in range(n):
            s = st.gamma * e[i] + de[i]
            sat = (s / arb(float(phi[i]))).max(arb(-1)).min(arb(1)) if phi[i] > 0 else \
                (arb(1) if s > 0 else (arb(-1) if s < 0 else (arb(0) if s == 0 else _iv(-1, 1))))
            out[i] = out[i].max(abs(base[i] - arb(float(k[i])) * sat))
    return out


# ----------------------------------------------------------------------------------------------
# 5. the sampled-data perturbation (zero-order hold of the whole torque, period h)
# ----------------------------------------------------------------------------------------------
def _tube_sups(st: Setup, E, dE, s, cells: int):
    """Over box x time x tube (``|S_i| <= s_i``), per joint: ``sup |n0 - n|`` (``n = C dq + G + v dq``,
    nominal minus true parameters), ``sup |a|`` (``a = ddq_d - kp e - kv de``), ``sup |ddq_d|``,
    ``G_i = sup (|d ctc_i/dt| + sum_j |d ctc_i/d e_j| dE_j)`` and ``D_ij = sup |d ctc_i/d de_j|`` of
    the smooth CTC part ``ctc = M0 a + n0``, on ``cells`` time cells (arb)."""
    n = st.n
    eb = [_iv(-float(x), float(x)) for x in E]
    db = [_iv(-float(x), float(x)) for x in dE]
    th = st.theta_box()
    f_n, f_g = _nle_fn(n), _ctc_grad_fn(n, st.exprs)
    # |kp e + kv de| <= kv |S| + |kp - kv gamma| |e|, or kp E + kv dE
    pd = [(st.kp * arb(float(E[j])) + st.kv * arb(float(dE[j]))).min(
        st.kv * arb(float(s[j])) + abs(st.kp - st.kv * st.gamma) * arb(float(E[j]))) for j in range(n)]
    Nd, Aa, A2 = [arb(0)] * n, [arb(0)] * n, [arb(0)] * n
    G, D = [arb(0)] * n, [[arb(0)] * n for _ in range(n)]
    w = 1 + 2 * n
    for tc in _time_cells(st, cells):
        tr = st.traj(tc)
        q = [tr[j] + eb[j] for j in range(n)]
        dq = [tr[n + j] + db[j] for j in range(n)]
        nd = [x - y for x, y in zip(f_n(*(q + dq + st.th0)), f_n(*(q + dq + th)), strict=True)]
        gr = f_g(*([tc] + eb + db + [arb(0)] * n + st.th0 + [st.kp, st.kv]))
        for i in range(n):
            Nd[i] = Nd[i].max(abs(nd[i]))
            A2[i] = A2[i].max(abs(arb(tr[2 * n + i])))
            Aa[i] = Aa[i].max(abs(arb(tr[2 * n + i])) + pd[i])
            row = gr[i * w:(i + 1) * w]
            G[i] = G[i].max(abs(row[0]) + sum((abs(row[1 + j]) * arb(float(dE[j])) for j in range(n)),
                                              arb(0)))
            for j in range(n):
                D[i][j] = D[i][j].max(abs(row[1 + n + j]))
    return Nd, Aa, A2, G, D


def _fixed_point(c: list, B: list, iters: int = 30):
    """``x >= c + B x`` (``B >= 0``) with ``||B||_inf < 1``: from ``max c / (1 - ||B||)``, ``x <- c +
    B x`` (non-increasing, every iterate an upper bound of the least solution); None if ``||B||_inf
    >= 1`` is not excluded."""
    n = len(c)
    beta = _amax([sum(B[i], arb(0)) for i in range(n)])
    if not beta < 1:
        return None
    x = [_amax(c) / (1 - beta)] * n
    for _ in range(iters):
        x = [c[i] + sum((B[i][j] * x[j] for j in range(n)), arb(0)) for i in range(n)]
    return x


# long: one argument, step by step (docstring)
def sampled_perturbation(st: Setup, E, dE, s, *, h: float, k, phi, metric: dict, dist, cells: int) -> dict:
    r"""Own bounds of the held torque's perturbation on the tube (module docstring, section 5).

    Held ``tau_k = ctc(t_k, x_k) - k sat(S_k/phi)``, ``ctc = M0 a + n0 + p0 sgn`` (:func:`_tube_sups`);
    ``ctc_s(t_k, x_k) = ctc_s(t, x(t)) + Delta`` with ``|Delta_i| <= h (G_i + sum_j D_ij |dde_j|)``
    (mean value theorem along the path, which stays in the tube).  The plant: ``ddq = M^{-1} M0 a +
    M^{-1} (n0 - n + Delta + p0 sgn_k - p sgn(dq) + d - k sat_k)``, so ``|dde| <= c + B |dde|``,
    ``c_i = sup|ddq_d,i| + sum_j |M^{-1} M0|_ij sup|a_j| + sum_j |M^{-1}|_ij (sup|n0 - n|_j + p0_j + p_j
    + d_j + k_j + h G_j)``, ``B_il = h sum_j |M^{-1}|_ij D_jl``: ``|dde| <= x`` (:func:`_fixed_point`).
    Then ``W_i = h (G_i + sum_j D_ij x_j) + 2 p0_i`` (the held Coulomb sign of the controller),
    ``band_i = h (x_i + gamma dE_i) >= |S_i(t) - S_i(t_k)|``, and in the layer ``dS_i = -(M^{-1})_ii
    k_i S_k,i/phi_i + r_i`` with ``|r_i| <= A_ex,i = c_i - |M^{-1}|_ii k_i + (B x)_i + gamma dE_i``, so
    ``S = (1 - lambda) S_k + delta``, ``0 <= lambda <= theta_i = h k_i P_i/phi_i``, ``|delta| <= h
    A_ex,i``: ``band_in,i = h A_ex,i/(1 - theta_i)`` when ``theta_i < 1`` (else None).  Every
    number in arb; all inf when the fixed point is not proved."""
    n = st.n
    ha = arb(float(h))
    Nd, Aa, A2, G, D = _tube_sups(st, E, dE, s, cells)
    pr = [st.unc.get(f"p{j + 1}", (st.nominal[f"p{j + 1}"],) * 2) for j in range(n)]
    pm = [arb(max(abs(float(a)), abs(float(b)))) for a, b in pr]
    p0 = [abs(arb(st.nominal[f"p{j + 1}"])) for j in range(n)]
    ka = [arb(float(x)) for x in k]
    Ia = [[arb(float(x)) for x in row] for row in metric["Minv_abs"]]
    Q = [[arb(float(x)) for x in row] for row in metric["MinvM0_abs"]]
    load = [Nd[j] + p0[j] + pm[j] + arb(float(dist[j])) + ka[j] + ha * G[j] for j in range(n)]
    c = [A2[i] + sum((Q[i][j] * Aa[j] + Ia[i][j] * load[j] for j in range(n)), arb(0)) for i in range(n)]
    B = [[ha * sum((Ia[i][j] * D[j][m] for j in range(n)), arb(0)) for m in range(n)] for i in range(n)]
    x = _fixed_point(c, B)
    if x is None:
        inf = [math.inf] * n
        return {"h": float(h), "W": inf, "band": inf, "band_in": [None] * n, "dde_bound": inf,
                "cells": int(cells)}
    Bx = [sum((B[i][j] * x[j] for j in range(n)), arb(0)) for i in range(n)]
    W = [ha * (G[i] + sum((D[i][j] * x[j] for j in range(n)), arb(0))) + 2 * p0[i] for i in range(n)]
    band = [ha * (x[i] + st.gamma * arb(float(dE[i]))) for i in range(n)]
    band_in = []
    for i in range(n):
        theta = ha * ka[i] * arb(float(metric["Minv_diag"][i])) / arb(float(phi[i])) if phi[i] > 0 else None
        ex = c[i] - Ia[i][i] * ka[i] + Bx[i] + st.gamma * arb(float(dE[i]))
        band_in.append(_up(ha * ex / (1 - theta)) if theta is not None and theta < 1 else None)
    return {"h": float(h), "W": [_up(v) for v in W], "band": [_up(v) for v in band], "band_in": band_in,
            "dde_bound": [_up(v) for v in x], "cells": int(cells)}


# ----------------------------------------------------------------------------------------------
# confirm: the verifier's own numbers against the recorded claims
# ----------------------------------------------------------------------------------------------
#: box evaluations per joint of the own peak-torque branch and bound (work units, not seconds)
TORQUE_CELLS = 4000
#: time cells of the own angle hull and box evaluations per entry of the own tube metric
METRIC_CELLS, METRIC_BUDGET = 512, 400


def _vec_of(x, n: int, default: float | None = None):
    if x is None:
        return None if default is None else [float(default)] * n
    return [float(v) for v in (x if isinstance(x, list) else [x] * n)]


class _Ledger:
    """The three lists of :func:`confirm`; a claim the verdict relies on carries its requirement
    (``limit``): the verdict holds when the own bound is at most the limit even if it is above
    the recorded number (then the recorded number is unconfirmed, not relied on)."""

    def __init__(self):
        self.confirmed, self.unconfirmed, self.contradicted = [], [], []

    def bound(self, claim: str, recorded, own, *, relied: bool = False, limit=None) -> None:
        rec = [float(x) for x in np.atleast_1d(recorded)]
        mine = [float(x) for x in np.atleast_1d(own)]
        ok = len(rec) == len(mine) and all(m <= r * (1 + TOL) for m, r in zip(mine, rec, strict=True))
        if ok:
            self.confirmed.append({"claim": claim, "recorded": rec, "own": mine})
            return
        lim = None if limit is None else [float(x) for x in np.atleast_1d(limit)]
        holds = lim is not None and all(m <= x for m, x in zip(mine, lim, strict=True))
        self.unconfirmed.append({"claim": claim, "recorded": rec, "own": mine,
                                 "relied": bool(relied and not holds),
                                 "why": "the own bound is above the recorded number" +
                                 (f" but within the requirement {lim}" if holds else "")})

    def fact(self, claim: str, ok: bool, why: str, *, relied: bool, wrong: bool = False) -> None:
        if ok:
            self.confirmed.append({"claim": claim, "why": why})
        elif wrong:
            self.contradicted.append({"claim": claim, "why": why})
        else:
            self.unconfirmed.append({"claim": claim, "relied": bool(relied), "why": why})


def _check_tube(st: Setup, ult: dict, led: _Ledger, relied: bool) -> bool:
    """Section 1: the recorded tube contains ``T(s_tube)``; a violation is arithmetic (wrong)."""
    n = st.n
    s, E, dE = (np.asarray(ult[x], float) for x in ("s_tube", "e_tube", "de_tube"))
    if not (s.shape == E.shape == dE.shape == (n,) and np.all(np.isfinite(np.r_[s, E, dE]))):
        led.fact("tube", False, "s_tube/e_tube/de_tube: not n finite numbers", relied=relied, wrong=True)
        return False
    need_E = [arb(float(st.e0[i])).max(arb(float(s[i])) / st.gamma) for i in range(n)]
    need_dE = [arb(float(s[i])) + st.gamma * arb(float(E[i])) for i in range(n)]
    sure = all(arb(float(E[i])) >= need_E[i] and arb(float(dE[i])) >= need_dE[i] for i in range(n))
    wrong = any(arb(float(E[i])) < need_E[i] or arb(float(dE[i])) < need_dE[i] for i in range(n))
    led.fact("tube", sure, "E_i >= max(|e0_i|, s_i/gamma), dE_i >= s_i + gamma E_i" if sure else
             "the recorded tube does not contain T(s_tube): E_i < max(|e0_i|, s_i/gamma) or "
             "dE_i < s_i + gamma E_i", relied=relied, wrong=wrong)
    return sure


def _perturbation(st: Setup, ult: dict, ctl: dict, config: dict, metric: dict, led: _Ledger, *, k, phi,
                  cells: int):
    """``(R', band, band_in, own sampled)``: ``R' = R + W`` under a hold, with the own ``W``, band and
    in-layer band (:func:`sampled_perturbation`; the recorded ones are claims, none relied on)."""
    R = [float(x) for x in ult["R"]]
    h = ctl.get("sample_period")
    if h is None:
        return R, None, None, None
    n = st.n
    dist = _vec_of((config.get("disturbance") or {}).get("bound"), n, 0.0)
    own = sampled_perturbation(st, ult["e_tube"], ult["de_tube"], ult["s_tube"], h=float(h), k=k, phi=phi,
                               metric=metric, dist=dist, cells=cells)
    rec = ult.get("sampled") or {}
    for nm in ("W", "band"):
        led.bound(f"sampled.{nm}", rec.get(nm, [0.0] * n), own[nm])
    bi = [math.inf if x is None else x for x in own["band_in"]]
    rbi = [math.inf if x is None else x for x in (rec.get("band_in") or [None] * n)]
    led.bound("sampled.band_in", rbi, bi)
    Rp = [_up(arb(a) + arb(b)) if math.isfinite(b) else math.inf for a, b in zip(R, own["W"], strict=True)]
    return Rp, own["band"], own["band_in"], own


def _in_claimed_set(st: Setup, z, S_rec) -> bool:
    """The point ``z = (t, e, de)`` certainly satisfies ``|gamma e_j + de_j| <= S_rec,j``."""
    n = st.n
    return all(abs(st.gamma * arb(float(z[1 + j])) + arb(float(z[1 + n + j]))) <= arb(float(S_rec[j]))
               for j in range(n))


def _torque_claims(st: Setup, sec: dict, ult: dict, own: dict, led: _Ledger, *, k, phi, cells: int,
                   closed: bool, relied: bool, relied_reach: bool) -> dict:
    """Section 4 against ``controller.torque``: the own peak (confirms ``upper``; an attained value
    above it in the claimed set contradicts it) and the reachable corners."""
    tq, tm = sec.get("torque"), sec.get("torque_limit")
    out = {}
    if tq is None:
        return out
    if closed:
        pk = own_peak_torque(st, ult["e_tube"], ult["de_tube"], k=k, phi=phi, S_bound=own["S_all_joint"],
                             claim=tq["upper"], cells=cells)
        out["torque"] = pk
        bad = [i for i in range(st.n) if pk["lower"][i] > float(tq["upper"][i]) and pk["at"][i] is not None
               and _in_claimed_set(st, pk["at"][i], ult["bounds"]["S_all_joint"])]
        if bad:
            led.fact("torque.upper", False, f"joint {bad[0] + 1}: |tau| >= {pk['lower'][bad[0]]:.6g} N m "
                     f"attained at (t, e, de) = {pk['at'][bad[0]]} in the tube, above the recorded "
                     f"{float(tq['upper'][bad[0]]):.6g}", relied=relied, wrong=True)
        else:
            led.bound("torque.upper", tq["upper"], pk["upper"], relied=relied and tm is not None, limit=tm)
    else:
        led.fact("torque.upper", False, "not re-derived: the tube does not close with the own numbers",
                 relied=relied and tm is not None)
    reach = own_reachable(st, k, phi)
    out["reachable"] = [_up(x) for x in reach]
    rec = [float(x) for x in tq["reachable"]]
    tol = [arb(TOL * abs(r) + 1e-9) for r in rec]
    agree = all(abs(reach[i] - arb(rec[i])) <= tol[i] for i in range(st.n))
    far = any(abs(reach[i] - arb(rec[i])) > tol[i] for i in range(st.n))
    led.fact("torque.reachable", agree, "the initial-set corners re-evaluated with the own model" if agree
             else f"the own values at the initial-set corners {out['reachable']} differ from the recorded "
             f"{rec}", relied=relied_reach, wrong=far)
    if relied_reach and tm is not None:
        wit = any(reach[i] > arb(float(tm[i])) for i in range(st.n))
        led.fact("torque_limit exceeded at the initial set", wit, "own |tau_i(t0, e0, de0)| > torque_limit_i"
                 if wit else "no initial corner certainly exceeds torque_limit with the own model",
                 relied=True, wrong=all(reach[i] <= arb(float(tm[i])) for i in range(st.n)))
    return out


def _bound_claims(st: Setup, b: dict, own: dict, led: _Ledger, *, closed: bool, relied: bool, eps) -> dict:
    """Section 3 against ``controller.ultimate.bounds`` (the ultimate ones at the recorded T_e)."""
    T_e = b.get("T_e")
    ua = ultimate_at(st, own, math.inf if T_e is None else float(T_e))
    names = (("S_all_joint", own["S_all_joint"]), ("S_all", own["S_all"]), ("e_all", own["e_all"]),
             ("de_all", own["de_all"]), ("e_ult", ua["e_ult"]), ("de_ult", ua["de_ult"]))
    for nm, val in names:
        rel = relied and nm == "e_ult" and eps is not None
        if closed:
            led.bound(f"bounds.{nm}", b[nm], val, relied=rel, limit=eps if nm == "e_ult" else None)
        else:
            led.fact(f"bounds.{nm}", False, "not re-derived: the tube does not close with the own numbers",
                     relied=rel)
    return ua


def _not_derived(reason: str, claim: str = "controller") -> dict:
    return {"re_derived": False, "reason": reason, "own": {}, "confirmed": [], "contradicted": [],
            "unconfirmed": [{"claim": claim, "relied": False, "why": reason}], "as_recorded": []}


# long: the four sections of the module docstring against the recorded claims, in order
def confirm(cert: dict, *, cells: int = TORQUE_CELLS, metric_cells: int = METRIC_CELLS,
            metric_budget: int = METRIC_BUDGET) -> dict:
    """The verifier's own derivation of the certificate's controller section (module docstring).

    ``cells``: box evaluations per joint of the own peak torque; ``metric_cells``, ``metric_budget``:
    time cells and box evaluations per entry of the own tube metric (work units, not seconds: the
    same answer on any machine).  Returns ``re_derived`` (False for URDF arms or without a closed
    tube: ``reason`` says why; then nothing is confirmed), ``own`` (the own numbers),
    ``confirmed`` / ``unconfirmed`` / ``contradicted`` (dicts with ``claim``; an unconfirmed entry
    says whether the verdict relies on it, ``relied``) and ``as_recorded`` (the inputs taken from
    the certificate and where they are checked)."""
    for nm, v in (("cells", cells), ("metric_cells", metric_cells), ("metric_budget", metric_budget)):
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise InputError(nm, "a positive integer number of work units", v)
    config, sec = cert.get("config") or {}, cert.get("controller")
    model = config.get("model") or {}
    if sec is None:
        return _not_derived("no controller section")
    if "urdf" in model or "robot" in model:
        return _not_derived("URDF arm: not re-derived (the verifier's own model is a planar chain); the "
                            "controller section is only tamper-checked (rctc.bound re-run)")
    ult = sec.get("ultimate")
    if ult is None or ult.get("status") != "certified":
        return _not_derived("no closed tube recorded: no bound the verdict could rely on")
    relied = sec.get("status") == "certified" and cert.get("verdict") == "certified"
    relied_reach = sec.get("status") == "not_certified"
    st = Setup(config)
    n, led = st.n, _Ledger()
    ctl = config.get("controller") or {}
    k = _vec_of(config["gains"]["k"], n)
    phi = _vec_of(ctl.get("boundary_layer"), n, 0.0)
    tube_ok = _check_tube(st, ult, led, relied)
    metric = tube_metric(st, ult["e_tube"], mu_min=float(ult["mu_min"]), cells=metric_cells,
                         budget=metric_budget)
    Rp, band, band_in, smp = _perturbation(st, ult, ctl, config, metric, led, k=k, phi=phi,
                                           cells=metric_cells)
    own = lyapunov_bounds(st, Rp, k, phi, mu0_min=float(ult["mu0_min"]), mu_min=float(ult["mu_min"]),
                          mu_max=float(ult["mu_max"]), metric=metric, band=band, band_in=band_in)
    s, E, dE = (np.asarray(ult[x], float) for x in ("s_tube", "e_tube", "de_tube"))
    inside = [np.all(np.asarray(own[a]) < x) for a, x in (("S_all_joint", s), ("e_all", E), ("de_all", dE))]
    closed = tube_ok and bool(all(inside))
    led.fact("closure", closed, f"own |S_i| <= {_fmt(own['S_all_joint'])} < s_tube = {_fmt(s)} "
             f"(and |e_i|, |de_i| strictly inside the tube)" if closed else
             f"the tube does not close with the own numbers: own |S_i| <= {_fmt(own['S_all_joint'])}, "
             f"s_tube = {_fmt(s)}", relied=relied)
    ua = _bound_claims(st, ult["bounds"], own, led, closed=closed, relied=relied,
                       eps=sec.get("tracking_error"))
    tq = _torque_claims(st, sec, ult, own, led, k=k, phi=phi, cells=cells, closed=closed, relied=relied,
                        relied_reach=relied_reach)
    rec = ["R (re-evaluated on the recorded partition with the own model by the same check)",
           "mu0_min, mu_min, mu_max (re-proved by the inertia check)"]
    extra = {} if smp is None else {"sampled": smp}
    return {"re_derived": True, "reason": None, "confirmed": led.confirmed, "unconfirmed": led.unconfirmed,
            "contradicted": led.contradicted, "as_recorded": rec,
            "own": {"metric": metric, "lyapunov": own, "ultimate": ua, **tq, **extra}}


def _fmt(x) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in x) + "]"
