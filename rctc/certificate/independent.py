"""Independent re-evaluation code for ``rctc verify`` (no use of the generator's numeric paths).

Everything here is derived again from first principles so that a certificate is checked by a
second code path:

* :func:`chain_dynamics` -- its own Euler–Lagrange derivation of the planar chain (COM velocities
  -> kinetic energy in closed form ``|v_i|^2 = sum a_j a_k dphi_j dphi_k cos(phi_j - phi_k)`` ->
  ``M`` as the Hessian of ``T`` in ``dq``, Christoffel ``C``, ``G = dP/dq``), not
  :func:`rctc.model.derive_dynamics`;
* the verifier's own rigorous re-evaluation of a recorded rho partition lives in
  :func:`rctc.certificate.independent_rho.partition_upper_bounds` (it imports this module);
* :func:`rho_at` -- the complete mismatch ``rho`` (DESIGN.md, "Closed loop") at one point, from the
  trajectory strings of the config (parsed and differentiated here) and the parameter values;
* :func:`inertia_eigen_bounds` -- a rigorous branch and bound over the parameter box and the
  relative joint angles proving ``lambda_min(M) >= mu_lo`` and ``lambda_max(M) <= mu_hi``:
  coordinates in which ``M`` is affine (masses, inertias, ``cos q2`` for two links, each
  ``(cos q_j, sin q_j)`` pair on a triangle around its arc for three or more) are enumerated at
  their extreme points (``lambda_min`` is concave, ``lambda_max`` convex in the matrix); the
  others (lengths) are enclosed with Arb ball arithmetic (python-flint) and split.

Units: SI.

References
----------
Ahmed, Mary, Jasim, eqs. (1), (14)-(15), (26); Spong, Hutchinson, Vidyasagar, *Robot Modeling and
Control*, ch. 7 (Christoffel symbols); Weyl's inequality |lambda_i(A + E) - lambda_i(A)| <= ||E||_2.
"""
from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import flint
import numpy as np
import sympy as sp

from rctc.budgets import DEFAULT_INERTIA_CELLS
from rctc.expr import T, parse_expression

_KINDS = ("m", "l", "lc", "I", "v", "p")


def names_for(n: int) -> tuple[str, ...]:
    return tuple(f"{k}{i}" for k in _KINDS for i in range(1, n + 1)) + ("g",)


@dataclass(frozen=True)
class ChainDynamics:
    n: int
    q: tuple
    dq: tuple
    theta: tuple
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    M_np: object       # numpy versions (broadcasting over leading axes; entries may be scalars)
    C_np: object
    G_np: object
    M_fn: object       # (q..., theta...) -> n x n nested lists
    C_fn: object       # (q..., dq..., theta...)
    G_fn: object       # (q..., theta...)
    M_entries_arb: object  # (q-args..., theta...) -> list of entries (upper triangle), for flint


@functools.lru_cache(maxsize=None)
def chain_dynamics(n: int) -> ChainDynamics:
    """Euler–Lagrange dynamics of an ``n``-link planar chain, derived here from energies.

    Geometry: absolute link angle ``phi_i = q_1 + ... + q_i`` from the x-axis, gravity along -y.
    COM of link i: ``p_i = sum_{j<i} l_j u(phi_j) + lc_i u(phi_i)``, ``u(a) = (cos a, sin a)``, so
    its velocity is ``sum_j a_j dphi_j u'(phi_j)`` (``a_j = l_j`` for ``j < i``, ``lc_i`` for
    ``j = i``) and, with ``u'(a).u'(b) = cos(a - b)``, ``|v_i|^2 = sum_{j,k<=i} a_j a_k dphi_j dphi_k
    cos(phi_j - phi_k)`` -- the kinetic energy in closed form, so ``M`` (its Hessian in ``dq``)
    needs no trigonometric simplification (``phi_j - phi_k = q_{k+1} + ... + q_j``).
    """
    q = sp.symbols(f"vq1:{n + 1}", real=True)
    dq = sp.symbols(f"vdq1:{n + 1}", real=True)
    th = {nm: sp.Symbol("v_" + nm, real=True) for nm in names_for(n)}
    phi = [sum(q[:i + 1]) for i in range(n)]
    dphi = [sum(dq[:i + 1]) for i in range(n)]

    def cos_diff(j, k):   # cos(phi_j - phi_k)
        a, b = max(j, k), min(j, k)
        return sp.Integer(1) if a == b else sp.cos(sum(q[b + 1:a + 1]))

    T = sp.Integer(0)
    P = sp.Integer(0)
    for i in range(n):
        arm = [th[f"l{j + 1}"] for j in range(i)] + [th[f"lc{i + 1}"]]
        v2 = sum(arm[j] * arm[k] * dphi[j] * dphi[k] * cos_diff(j, k)
                 for j in range(i + 1) for k in range(i + 1))
        y = sum(th[f"l{j + 1}"] * sp.sin(phi[j]) for j in range(i)) + th[f"lc{i + 1}"] * sp.sin(phi[i])
        T += sp.Rational(1, 2) * th[f"m{i + 1}"] * v2 + sp.Rational(1, 2) * th[f"I{i + 1}"] * dphi[i] ** 2
        P += th[f"m{i + 1}"] * th["g"] * y
    T = sp.expand(T)
    M = sp.Matrix(n, n, lambda i, j: sp.expand(sp.diff(T, dq[i], dq[j])))
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sum(sp.Rational(1, 2) * (sp.diff(M[k, j], q[i]) + sp.diff(M[k, i], q[j])
                                               - sp.diff(M[i, j], q[k])) * dq[i] for i in range(n))
    G = sp.Matrix([sp.diff(P, qi) for qi in q])
    theta = tuple(th[nm] for nm in names_for(n))
    M_fn = sp.lambdify(list(q) + list(theta), M.tolist(), "math")
    C_fn = sp.lambdify(list(q) + list(dq) + list(theta), C.tolist(), "math")
    G_fn = sp.lambdify(list(q) + list(theta), list(G), "math")
    # entries of M in terms of the relative angles q2..qn (M does not depend on q1)
    upper = [M[i, j] for i in range(n) for j in range(i, n)]
    arb_mod = {"cos": lambda x: x.cos(), "sin": lambda x: x.sin()}
    M_arb = sp.lambdify(list(q[1:]) + list(theta), upper, modules=[arb_mod])
    M_np = sp.lambdify(list(q) + list(theta), M.tolist(), "numpy")
    C_np = sp.lambdify(list(q) + list(dq) + list(theta), C.tolist(), "numpy")
    G_np = sp.lambdify(list(q) + list(theta), list(G), "numpy")
    return ChainDynamics(n, q, dq, theta, M, C, G, M_np, C_np, G_np, M_fn, C_fn, G_fn, M_arb)


def _parse_all(expressions: tuple[str, ...]) -> list:
    """The trajectory strings as SymPy expressions through the one safe parser (never sympify)."""
    return [parse_expression(s, field=f"trajectory.q_d[{i}]") for i, s in enumerate(expressions)]


@functools.lru_cache(maxsize=64)
def trajectory_functions(expressions: tuple[str, ...]):
    """``t -> (q_d, dq_d, ddq_d)`` (lists) from the config strings, parsed and differentiated here."""
    ex = _parse_all(expressions)
    d1 = [sp.diff(e, T) for e in ex]
    d2 = [sp.diff(e, T, 2) for e in ex]
    return sp.lambdify(T, [ex, d1, d2], "math")


def full_theta(config: dict, values: dict) -> dict:
    """Full parameter dict from the config's nominal model, overridden by ``values``, with ties."""
    links = config["model"]["links"]
    n = len(links)
    th = {}
    for i, lk in enumerate(links, start=1):
        th[f"m{i}"], th[f"l{i}"], th[f"lc{i}"] = lk["mass"], lk["length"], lk["com"]
        th[f"I{i}"], th[f"v{i}"], th[f"p{i}"] = lk["inertia"], lk["viscous"], lk["coulomb"]
    th["g"] = config["model"]["gravity"]
    nominal = dict(th)
    for k, v in values.items():
        th[k] = v if isinstance(v, np.ndarray) else float(v)
    unc = config["uncertainty"]
    if unc["tie_com"]:
        for i in range(1, n + 1):
            if f"l{i}" in unc["absolute"] and f"lc{i}" not in unc["absolute"]:
                th[f"lc{i}"] = nominal[f"lc{i}"] / nominal[f"l{i}"] * th[f"l{i}"]
    return th


def rho_at(config: dict, theta_true: dict, t: float, e, de, sigma, tau_d) -> np.ndarray:
    """The complete mismatch rho (DESIGN.md) at one point, evaluated independently.

    ``rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)`` with
    ``q = q_d + e``, ``dq = dq_d + de``, ``dq_r = dq_d - gamma e``, ``ddq_r = ddq_d - gamma de``
    and the Coulomb term ``p_i sigma_i`` (``sigma_i in sgn(dq_i)``).
    """
    n = len(config["model"]["links"])
    cd = chain_dynamics(n)
    names = names_for(n)
    th_true = full_theta(config, theta_true)
    th_nom = full_theta(config, {})
    gamma = config["gains"]["kp"] / config["gains"]["kv"]
    qd, dqd, ddqd = (np.array(x, dtype=float) for x in
                     trajectory_functions(tuple(config["trajectory"]["q_d"]))(float(t)))
    e, de = np.asarray(e, float), np.asarray(de, float)
    sigma, tau_d = np.asarray(sigma, float), np.asarray(tau_d, float)
    q, dq = qd + e, dqd + de
    dqr, ddqr = dqd - gamma * e, ddqd - gamma * de

    def parts(th):
        tv = [th[nm] for nm in names]
        M = np.array(cd.M_fn(*q, *tv), dtype=float)
        C = np.array(cd.C_fn(*q, *dq, *tv), dtype=float)
        G = np.array(cd.G_fn(*q, *tv), dtype=float)
        v = np.array([th[f"v{i}"] for i in range(1, n + 1)])
        p = np.array([th[f"p{i}"] for i in range(1, n + 1)])
        return M, C, G, v * dq + p * sigma

    M, C, G, F = parts(th_true)
    M0, C0, G0, F0 = parts(th_nom)
    return M @ ddqr + C @ dqr + F + G + tau_d - (M0 @ ddqd + C0 @ dq + F0 + G0)


def _stack(rows, shape) -> np.ndarray:
    """Nested lists of (broadcastable) entries -> array of shape ``shape + (rows, cols)``."""
    if isinstance(rows[0], list):
        return np.stack([np.stack([np.broadcast_to(np.asarray(x, float), shape) for x in r], -1)
                         for r in rows], -2)
    return np.stack([np.broadcast_to(np.asarray(x, float), shape) for x in rows], -1)


def rho_batch(config: dict, theta_true: dict, t, e, de, sigma, tau_d) -> np.ndarray:
    """Vectorised :func:`rho_at`: ``theta_true`` maps names to ``(N,)`` arrays, ``t`` ``(N,)``,
    ``e, de, sigma, tau_d`` ``(N, n)``; returns ``(N, n)``."""
    n = len(config["model"]["links"])
    cd = chain_dynamics(n)
    names = names_for(n)
    t = np.asarray(t, float)
    N = t.shape[0]
    th_nom = full_theta(config, {})
    th_true = full_theta(config, theta_true)
    gamma = config["gains"]["kp"] / config["gains"]["kv"]
    exprs = _traj_exprs(tuple(config["trajectory"]["q_d"]))
    f = sp.lambdify(T, [list(x) for x in exprs], "numpy")
    qd, dqd, ddqd = (_stack(list(r), (N,)) for r in f(t))
    e, de = np.asarray(e, float), np.asarray(de, float)
    q, dq = qd + e, dqd + de
    dqr, ddqr = dqd - gamma * e, ddqd - gamma * de
    mv = lambda A, x: np.einsum("...ij,...j->...i", A, x)  # noqa: E731

    def parts(th):
        tv = [np.broadcast_to(np.asarray(th[nm], float), (N,)) for nm in names]
        M = _stack(cd.M_np(*q.T, *tv), (N,))
        C = _stack(cd.C_np(*q.T, *dq.T, *tv), (N,))
        G = _stack(cd.G_np(*q.T, *tv), (N,))
        v = np.stack([np.broadcast_to(np.asarray(th[f"v{i}"], float), (N,)) for i in range(1, n + 1)], -1)
        p = np.stack([np.broadcast_to(np.asarray(th[f"p{i}"], float), (N,)) for i in range(1, n + 1)], -1)
        return M, C, G, v * dq + p * np.asarray(sigma, float)

    M, C, G, F = parts(th_true)
    M0, C0, G0, F0 = parts(th_nom)
    return mv(M, ddqr) + mv(C, dqr) + F + G + np.asarray(tau_d, float) - (mv(M0, ddqd) + mv(C0, dq) + F0 + G0)


@functools.lru_cache(maxsize=64)
def _traj_exprs(expressions: tuple[str, ...]):
    ex = _parse_all(expressions)
    return ex, [sp.diff(x, T) for x in ex], [sp.diff(x, T, 2) for x in ex]


def skew_identity_holds(n: int) -> bool:
    """Exact check that ``dM/dt - 2C`` is skew-symmetric for this derivation (symbolic)."""
    cd = chain_dynamics(n)
    Mdot = sp.Matrix(n, n, lambda i, j: sum(sp.diff(cd.M[i, j], cd.q[k]) * cd.dq[k] for k in range(n)))
    N = Mdot - 2 * cd.C
    return all(sp.expand(sp.expand_trig(x)) == 0 for x in (N + N.T))


# ----------------------------------------------------------------------------------------------
# rigorous inertia eigenvalue bounds (Arb intervals, interval LDL^T on subdivided cells)
# ----------------------------------------------------------------------------------------------
def _interval_pd(A, n) -> bool:
    """True if every matrix in the symmetric Arb interval matrix ``A`` is positive definite.

    Interval LDL^T: all pivots certainly > 0 (outward rounded) implies positive definiteness of every
    member (each member's LDL^T pivots lie inside the interval pivots).
    """
    D = [None] * n
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = A[j][j]
        for k in range(j):
            d = d - L[j][k] * L[j][k] * D[k]
        if not d > 0:
            return False
        D[j] = d
        for i in range(j + 1, n):
            x = A[i][j]
            for k in range(j):
                x = x - L[i][k] * L[j][k] * D[k]
            L[i][j] = x / d
    return True


@functools.lru_cache(maxsize=None)
def _inertia_decomposition(n: int):
    """``M = sum_k w_k E_k`` with ``w_k = (monomial in theta) * (trig factor in q)``.

    Returns ``(E, mono_fns, trig_fns)``: ``E`` (K, n, n) float coefficient matrices (small
    integers/rationals, exact in binary), and for each k an Arb-evaluable function of theta for the
    monomial and of ``q2..qn`` for the trig factor (1 if none).
    """
    cd = chain_dynamics(n)
    theta_set = set(cd.theta)
    terms: dict = {}
    for i in range(n):
        for j in range(n):
            ex = sp.expand(sp.expand_trig(cd.M[i, j])) if False else sp.expand(cd.M[i, j])
            for term in sp.Add.make_args(ex):
                coeff, rest = term.as_coeff_Mul()
                mono, trig = sp.Integer(1), sp.Integer(1)
                for f in sp.Mul.make_args(rest):
                    base = f.as_base_exp()[0]
                    if base in theta_set:
                        mono *= f
                    else:
                        trig *= f
                key = (mono, trig)
                terms.setdefault(key, np.zeros((n, n)))
                terms[key][i, j] += float(coeff)
    keys = list(terms)
    E = np.array([terms[k] for k in keys])
    arb_mod = {"cos": lambda x: x.cos(), "sin": lambda x: x.sin()}
    mono_fns = [sp.lambdify(list(cd.theta), m, modules=[arb_mod]) for m, _ in keys]
    trig_fns = [sp.lambdify(list(cd.q[1:]), t, modules=[arb_mod]) for _, t in keys]
    return E, mono_fns, trig_fns, [str(m) + "*" + str(t) for m, t in keys]


@functools.lru_cache(maxsize=None)
def _affine_structure(n: int, tied: tuple = ()) -> tuple[frozenset, bool]:
    """Parameters in which ``M`` is affine (second derivative 0) once the ties
    ``lc_i = r_i l_i`` (``i`` in ``tied``) are substituted, and whether (for n = 2) ``M`` depends
    on ``q2`` only affinely through ``cos(q2)`` -- decided exactly with SymPy."""
    cd = chain_dynamics(n)
    names = names_for(n)
    th = dict(zip(names, cd.theta, strict=True))
    subs = {th[f"lc{i}"]: sp.Symbol(f"r_tie{i}", positive=True) * th[f"l{i}"] for i in tied}
    Mt = cd.M.subs(subs) if subs else cd.M
    affine = frozenset(nm for nm, s in zip(names, cd.theta, strict=True)
                       if not (nm.startswith("lc") and int(nm[2:]) in tied)
                       and all(sp.diff(x, s, 2) == 0 for x in Mt))
    q2_affine = False
    if n == 2:
        c = sp.Symbol("c_q2")
        Mc = cd.M.subs(sp.cos(cd.q[1]), c)
        q2_affine = (not any(x.has(cd.q[1]) for x in Mc)) and all(sp.diff(x, c, 2) == 0 for x in Mc)
    return affine, q2_affine


@functools.lru_cache(maxsize=None)
def _trig_poly_decomposition(n: int):
    """``M = sum_k E_k * mono_k(theta) * trig_k(c, s)`` with ``c_j = cos q_j``, ``s_j = sin q_j``.

    Returns ``(E, mono_fns, trig_fns, ok)``; ``ok`` is True iff every entry has degree <= 1 in each
    pair ``(c_j, s_j)`` jointly (then ``M`` is affine in each pair with the others fixed).
    """
    cd = chain_dynamics(n)
    theta_set = set(cd.theta)
    cs = []
    rep = {}
    for j in range(1, n):
        c, s_ = sp.Symbol(f"c{j + 1}", real=True), sp.Symbol(f"s{j + 1}", real=True)
        cs += [c, s_]
        rep[sp.cos(cd.q[j])] = c
        rep[sp.sin(cd.q[j])] = s_
    terms: dict = {}
    ok = True
    for i in range(n):
        for j in range(n):
            ex = sp.expand(sp.expand_trig(cd.M[i, j]).subs(rep))
            if any(ex.has(q) for q in cd.q):
                ok = False
            for term in sp.Add.make_args(ex):
                coeff, rest = term.as_coeff_Mul()
                mono, trig = sp.Integer(1), sp.Integer(1)
                for f in sp.Mul.make_args(rest):
                    if f.as_base_exp()[0] in theta_set:
                        mono *= f
                    else:
                        trig *= f
                for a in range(0, len(cs), 2):
                    if sp.Poly(trig, cs[a], cs[a + 1]).total_degree() > 1:
                        ok = False
                terms.setdefault((mono, trig), np.zeros((n, n)))
                terms[(mono, trig)][i, j] += float(coeff)
    keys = list(terms)
    E = np.array([terms[k] for k in keys])
    mono_fns = [sp.lambdify(list(cd.theta), m, modules=[{}]) for m, _ in keys]
    trig_fns = [sp.lambdify(cs, t, modules=[{}]) for _, t in keys]
    return E, mono_fns, trig_fns, ok


def _arc_triangle(a: float, b: float):
    """Vertices (Arb balls) of a triangle that contains the arc {(cos x, sin x): a <= x <= b}.

    The chord end points and the intersection of the end tangents, ``(cos m, sin m) / cos h`` with
    ``m = (a + b)/2``, ``h = (b - a)/2 < pi/2``, pushed outward by 1e-12 (a larger triangle).
    """
    A, B = flint.arb(a), flint.arb(b)
    m, h = (A + B) / 2, (B - A) / 2
    r = flint.arb(1 + 1e-12) / h.cos()
    return [(A.cos(), A.sin()), (B.cos(), B.sin()), (m.cos() * r, m.sin() * r)]


def _arb_endpoints(x) -> tuple[float, float]:
    """Float endpoints enclosing the Arb ball ``x`` (outward by one ulp)."""
    x = x if isinstance(x, flint.arb) else flint.arb(x)
    m, r = float(x.mid()), float(x.rad())
    return float(np.nextafter(m - r, -np.inf)), float(np.nextafter(m + r, np.inf))


def _arb_of(a: float, b: float):
    """The Arb ball ``[a, b]`` (a point if ``a == b``)."""
    return flint.arb(0.5 * (a + b), 0.5 * (b - a)) if b > a else flint.arb(a)


class _InertiaDomain:
    """The domain of :func:`inertia_eigen_bounds` and the cell tests on it.

    Cell coordinates: the uncertain parameters that enter ``M`` non-affinely (``unc_names``),
    then (if any) the relative angles ``q_2..q_n``.  ``vertices``: the enumerated end points of
    the affine coordinates (masses, inertias, and ``q2 in {0, pi}`` for two links).
    """

    def __init__(self, config: dict, nominal_only: bool):
        links = config["model"]["links"]
        n = self.n = len(links)
        self.cd = chain_dynamics(n)
        E, mono_fns, trig_fns, _ = _inertia_decomposition(n)
        self.names = names_for(n)
        absolute = {} if nominal_only else config["uncertainty"]["absolute"]
        # parameters with a degenerate range are fixed at their box value, not at the nominal one
        fixed = {k: float(v[0]) for k, v in absolute.items() if not float(v[1]) > float(v[0])}
        self.nominal = full_theta(config, fixed)
        unc = {k: v for k, v in absolute.items() if float(v[1]) > float(v[0]) and k[0] in "mlI"}
        self.tie_com = config["uncertainty"]["tie_com"]
        tied = tuple(i for i in range(1, n + 1)
                     if self.tie_com and f"l{i}" in unc and f"lc{i}" not in unc)
        affine_params, q2_affine = _affine_structure(n, tied)
        # coordinates in which M is affine are enumerated at their end points (lambda_min is
        # concave, lambda_max convex along them); the others are split into cells
        A_names = [k for k in unc if k in affine_params]
        self.unc_names = [k for k in unc if k not in affine_params]
        self.k_unc = len(self.unc_names)
        self.q_cells = 0 if (n == 1 or q2_affine) else n - 1
        self.tri = False
        if self.q_cells:
            E3, mono3, trig3, self.tri = _trig_poly_decomposition(n)
            if self.tri:  # (cos q_j, sin q_j) pairs enumerated at triangles around arcs of cells
                E, mono_fns, trig_fns = E3, mono3, trig3
        self.E, self.mono_fns, self.trig_fns = E, mono_fns, trig_fns
        self.dims_lo = np.array([float(unc[k][0]) for k in self.unc_names] + [-math.pi] * self.q_cells)
        self.dims_hi = np.array([float(unc[k][1]) for k in self.unc_names] + [math.pi] * self.q_cells)
        self.width0 = np.where(self.dims_hi > self.dims_lo, self.dims_hi - self.dims_lo, 1.0)
        self.E_fro = np.sqrt(np.sum(E * E, axis=(1, 2)))
        self.vertices = []
        for idx in range(2 ** len(A_names)):
            av = {k: float(unc[k][(idx >> j) & 1]) for j, k in enumerate(A_names)}
            for q2 in ((0.0, math.pi) if q2_affine and n == 2 else (None,)):
                self.vertices.append((av, q2))

    def theta_args(self, lo, hi, av: dict, as_arb: bool) -> list:
        """Full parameter vector on the cell (Arb balls) or at its centre (floats), with the
        affine coordinates at ``av`` and the COM ties applied."""
        n, nominal = self.n, self.nominal
        vals = {k: (_arb_of(lo[j], hi[j]) if as_arb else 0.5 * (lo[j] + hi[j]))
                for j, k in enumerate(self.unc_names)}
        for k, x in av.items():
            vals[k] = flint.arb(x) if as_arb else x
        th = {nm: vals.get(nm, flint.arb(nominal[nm]) if as_arb else nominal[nm]) for nm in self.names}
        if self.tie_com:
            for i in range(1, n + 1):
                if f"l{i}" in vals and f"lc{i}" not in vals:
                    r = (flint.arb(nominal[f"lc{i}"]) / flint.arb(nominal[f"l{i}"]) if as_arb
                         else nominal[f"lc{i}"] / nominal[f"l{i}"])
                    th[f"lc{i}"] = r * th[f"l{i}"]
        return [th[nm] for nm in self.names]

    def _triangle_points(self, lo, hi) -> list:
        """Argument tuples ``(cos, sin)`` of every angle at the corners of the arc triangles of
        the cell (three or more links)."""
        k_unc = self.k_unc
        tris = [_arc_triangle(lo[k_unc + j], hi[k_unc + j]) for j in range(self.n - 1)]
        return [tuple(x for cs_ in combo for x in cs_) for combo in itertools.product(*tris)]

    def cell_extremes(self, lo, hi) -> tuple[float, float]:
        """Rigorous ``(lower bound of lambda_min, upper bound of lambda_max)`` over the cell."""
        n, k_unc = self.n, self.k_unc
        lmin, lmax = math.inf, -math.inf
        tps = self._triangle_points(lo, hi) if self.tri else None
        for av, q2 in self.vertices:
            th = self.theta_args(lo, hi, av, True)
            if self.tri:
                arg_sets = tps
            elif q2 is not None:
                arg_sets = [[flint.arb(0) if q2 == 0.0 else flint.arb.pi()]]
            else:
                arg_sets = [[_arb_of(lo[k_unc + j], hi[k_unc + j]) for j in range(n - 1)]]
            for qs in arg_sets:
                a_, b_ = self._extremes_at(th, qs)
                lmin, lmax = min(lmin, a_), max(lmax, b_)
        return lmin, lmax

    def _extremes_at(self, th, qs) -> tuple[float, float]:
        """Eigenvalue bounds of ``M = sum_k w_k E_k`` over the box of the enclosed ``w_k``."""
        n, E = self.n, self.E
        ivs = np.array([_arb_endpoints(mf(*th) * (tf(*qs) if n > 1 else 1))
                        for mf, tf in zip(self.mono_fns, self.trig_fns, strict=True)])
        width = ivs[:, 1] - ivs[:, 0]
        scale = np.maximum(np.abs(ivs).max(axis=1), 1e-300)
        # wide coordinates are enumerated at their end points; narrow ones (ball radii of
        # exact values, relative width < 1e-9) enter through Weyl: |dlambda| <= sum r_k ||E_k||_F
        free = np.nonzero(width > 1e-9 * scale)[0]
        narrow = np.nonzero((width > 0) & (width <= 1e-9 * scale))[0]
        K = len(free)
        if K > 16:
            raise ValueError("too many inertia coordinates for vertex enumeration")
        bits = (np.arange(2 ** K)[:, None] >> np.arange(K)[None, :]) & 1
        W = np.broadcast_to(0.5 * (ivs[:, 0] + ivs[:, 1]), (2 ** K, len(ivs))).copy()
        W[:, free] = np.where(bits == 1, ivs[free, 1], ivs[free, 0])
        Ms = np.einsum("vk,kij->vij", W, E)
        Ms = 0.5 * (Ms + np.swapaxes(Ms, 1, 2))
        ev = np.linalg.eigvalsh(Ms)
        err = 1e-12 * max(1.0, float(np.abs(Ms).max())) * n
        err += float(np.sum(0.5 * width[narrow] * self.E_fro[narrow])) * (1 + 1e-9)
        return float(ev[:, 0].min() - err), float(ev[:, -1].max() + err)

    def point_eigs(self, x) -> tuple[float, float]:
        """Attained ``(lambda_min, lambda_max)`` at the point ``x`` (over the affine vertices)."""
        n, k_unc = self.n, self.k_unc
        a_, b_ = math.inf, -math.inf
        for av, q2 in self.vertices:
            th = self.theta_args(x, x, av, False)
            qv = [0.0] + ([q2] if q2 is not None else [float(v) for v in x[k_unc:]])
            w = np.linalg.eigvalsh(np.array(self.cd.M_fn(*qv[:n], *th), dtype=float))
            a_, b_ = min(a_, float(w[0])), max(b_, float(w[-1]))
        return a_, b_

    def sampled_extrema(self) -> tuple[float, float]:
        """Attained extrema at the corners of the parameter box x a grid of relative angles."""
        n, k_unc = self.n, self.k_unc
        samp_min, samp_max = math.inf, -math.inf
        rng = np.random.default_rng(0)
        angles = np.linspace(-math.pi, math.pi, 17)
        for idx in range(min(2 ** k_unc, 256)):
            p = np.array([self.dims_hi[j] if (idx >> j) & 1 else self.dims_lo[j]
                          for j in range(k_unc)])
            if self.q_cells == 0:  # the angle is enumerated at its extreme points by point_eigs
                a, b = self.point_eigs(p)
                samp_min, samp_max = min(samp_min, a), max(samp_max, b)
                continue
            for a_ in (angles if n == 2 else range(20)):
                qa = np.array([a_]) if n == 2 else rng.uniform(-math.pi, math.pi, n - 1)
                a, b = self.point_eigs(np.concatenate([p, qa]))
                samp_min, samp_max = min(samp_min, a), max(samp_max, b)
        return samp_min, samp_max

    def initial_cells(self) -> list:
        """The whole domain, or with arc triangles angle cells of width pi/2 (they need h < pi/2)."""
        if not self.tri:
            return [(self.dims_lo.copy(), self.dims_hi.copy())]
        stack = []
        edges = np.linspace(-math.pi, math.pi, 5)
        for combo in itertools.product(range(4), repeat=self.n - 1):
            lo0, hi0 = self.dims_lo.copy(), self.dims_hi.copy()
            for j, c in enumerate(combo):
                lo0[self.k_unc + j], hi0[self.k_unc + j] = edges[c], edges[c + 1]
            stack.append((lo0, hi0))
        return stack

    def prove(self, side: str, claim: float, max_cells: int) -> dict:
        """Branch and bound on the cells for one claim (``side`` "lo": ``lambda_min >= claim``,
        "hi": ``lambda_max <= claim``); a failing cell centre falsifies it."""
        stack = self.initial_cells()
        cells, proved, falsified = 0, True, False
        while stack:
            lo, hi = stack.pop()
            cells += 1
            lmin, lmax = self.cell_extremes(lo, hi)
            if (side == "lo" and lmin >= claim) or (side == "hi" and lmax <= claim):
                continue
            a, b = self.point_eigs(0.5 * (lo + hi))
            if (side == "lo" and a < claim) or (side == "hi" and b > claim):
                proved, falsified = False, True
                break
            if cells >= max_cells:
                proved = False
                break
            j = int(np.argmax((hi - lo) / self.width0))
            m = 0.5 * (lo[j] + hi[j])
            for a_, b_ in ((lo[j], m), (m, hi[j])):
                nlo, nhi = lo.copy(), hi.copy()
                nlo[j], nhi[j] = a_, b_
                stack.append((nlo, nhi))
        return {"proved": proved, "falsified": falsified, "cells": cells}


def inertia_eigen_bounds(config: dict, *, nominal_only: bool, mu_lo_claim: float | None = None,
                         mu_hi_claim: float | None = None,
                         max_cells: int = DEFAULT_INERTIA_CELLS) -> dict:
    """Prove ``mu_lo_claim <= lambda_min(M(q, theta))`` and ``lambda_max <= mu_hi_claim``.

    Domain: all relative angles ``q_2..q_n`` in ``[-pi, pi]`` and (unless ``nominal_only``) the
    config's box of the uncertain parameters that enter ``M`` (masses, lengths, COM distances,
    inertias; with the COM ties).  A degenerate range ``[a, a]`` is a *fixed* parameter at ``a``
    (not at its nominal value); with ``nominal_only`` the nominal model is used.

    Budget: deterministic, at most ``max_cells`` cells per claim (no wall clock); a claim neither
    proved nor falsified within it is reported with ``proved`` and ``falsified`` both False.

    Method: ``lambda_min`` is concave and ``lambda_max`` convex in the matrix, so along any
    coordinate in which ``M`` is affine their extremes are at the end points.  Such coordinates --
    the masses and inertias (decided symbolically, after the COM ties), ``cos q2`` for two links
    (``M`` has no ``sin q2``), and for three or more links each pair ``(cos q_j, sin q_j)``
    (``M`` has degree <= 1 in each pair), which on an angle cell lies on an arc enclosed by the
    triangle of the chord end points and the tangents' intersection -- are enumerated at their
    extreme points.  For the rest, ``M`` is linear in ``w_k = theta-monomial_k * trig_k``; on a
    cell each ``w_k`` is enclosed with Arb (outward rounded) and the ``w``-box vertices are
    enumerated (coordinates that are exact up to ball radii enter by Weyl's inequality instead).
    Eigenvalues come from LAPACK with a safety margin.  Cells that do not prove the claim are
    bisected along their widest (relative) axis; the centre of a failing cell is evaluated and
    *falsifies* the claim if it violates it, as does any sampled eigenvalue beyond the claim.

    Returns a dict with ``proved_lo``, ``proved_hi``, ``falsified_lo``, ``falsified_hi`` (bools),
    ``sampled_min``, ``sampled_max`` (attained eigenvalues at sampled points: the true extrema
    lie beyond them), ``cells``.
    """
    dom = _InertiaDomain(config, nominal_only)
    samp_min, samp_max = dom.sampled_extrema()
    out = {}
    for side, claim in (("lo", mu_lo_claim), ("hi", mu_hi_claim)):
        if claim is None:
            out[side] = {"proved": False, "falsified": False, "cells": 0}
        elif (side == "lo" and claim > samp_min) or (side == "hi" and claim < samp_max):
            out[side] = {"proved": False, "falsified": True, "cells": 0}
        else:
            out[side] = dom.prove(side, claim, max_cells)
    return {"proved_lo": out["lo"]["proved"], "proved_hi": out["hi"]["proved"],
            "falsified_lo": out["lo"]["falsified"], "falsified_hi": out["hi"]["falsified"],
            "sampled_min": samp_min, "sampled_max": samp_max,
            "cells": out["lo"]["cells"] + out["hi"]["cells"]}
