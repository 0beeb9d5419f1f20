r"""Certified inertia bounds ``mu_min I <= M(q, theta) <= mu_max I`` over all q and a parameter box.

Units: SI (kg m^2 for inertia eigenvalues).

What is exact and what is an outer approximation
------------------------------------------------
For a planar revolute chain the inertia matrix is

    M(q, theta) = sum_j phi_j(theta) * (K_j0 + sum_t b_t(q) K_jt)

with ``phi_j`` monomials in the physical parameters (``m2*l1*lc2``, ``m1*lc1**2``, ...; these are
the base parameters used here) and ``b_t`` the cosines/sines of angle sums of the relative joint
angles.  :func:`inertia_bounds` uses that structure:

* substituting the ties (``lc_i = f_i l_i``), every monomial is a constant times a product of
  *power variables* ``u = x**k`` of the uncertain parameters (``m1``, ``m2``, ``l1``, ``l1**2``, ...),
  each appearing at most once per monomial, so ``M`` is **multi-affine in the u** (and affine in
  each trig basis function).  Treating the ``u`` as independent on a leaf of the parameter box is
  sound; it is exact for parameters entering linearly (masses, inertias) and the relaxation
  (``l`` vs ``l**2``) vanishes as leaves shrink, so only such parameters are ever split;
* every (cos, sin) pair of one angle argument lies on the unit circle, enclosed by a regular
  polygon circumscribing it (when only the cosine or only the sine appears, by its exact range);
  for coupled arguments (``q2``, ``q3``, ``q2 + q3`` when n >= 3) the joint angles are branched
  too: on an angle box each argument lies on an arc, enclosed by its cosine range or by a polygon
  around the arc (end points + tangent intersections);
* ``lambda_max`` is convex and ``lambda_min`` concave in the matrix and ``M`` is affine in each
  coordinate separately, so the extreme eigenvalues over a leaf are attained at its vertices
  (u-corners x trig vertices).  At a vertex the matrix is fixed, so the SDP
  ``max t s.t. V_i - t I >= 0`` has the closed-form optimum ``min_i lambda_min(V_i)``: the default
  ``method="eig"`` computes it directly (exact and cheap); ``method="sdp"`` solves the SDP with
  Clarabel instead (a cross-check);
* leaves are refined (branch and bound) until the certified bound is within ``rel_gap`` of an
  *attained* value (a witness: a real configuration and parameter vector of the box).

Every candidate bound is then **re-verified outside the solver** in Arb ball arithmetic
(python-flint): each vertex matrix is rebuilt in ball arithmetic from the exact leaf endpoints and the
polygon vertices, and ``V - mu_min I`` and ``mu_max I - V`` are shown positive definite (Sylvester's
criterion for n <= 2, LDL^T pivots for n >= 3, every quantity certainly > 0), with a relative safety
margin.  A failed
re-check or a non-optimal solver status gives ``"inaccurate"``; a certified ``mu_min <= 0`` gives
``"not_certified"``.  Never a pass without the re-check.

Cost: for the paper's arm (n = 2) ~40 leaves and ~5000 re-verified vertex matrices (< 1 s);
n = 3 needs angle branching and takes tens of seconds (a verification budget turns an oversized
job into ``"not_certified"``, never into an unverified pass).

Beyond :data:`MAX_VERTEX_CORNERS` (64) parameter corners per leaf, for every non-planar model
(URDF) and for given joint boxes, :func:`inertia_bounds` runs the polynomial method of
:mod:`rctc.bound.inertia_program` instead (issue 12: no step enumerates 2^n vertices); the
result records ``solver_stats["method"] == "program"`` and ``solver_stats["why"]``.  A budget
that runs out before ``mu_min > 0`` is shown gives ``"inconclusive"`` (both methods).

This is the one inertia-bound routine of rctc: the rho bound's error tube
(:func:`rctc.bound.compute_tube`), the decay certificate (:func:`rctc.lmi.decay_rates`), the
certificate pipeline and the proof audit all use :func:`inertia_bounds`.  It lives below the LMI
layer because the tube needs it; ``rctc.lmi`` re-exports it.

References
----------
Ahmed, Mary, Jasim, eqs. (18), (31)-(34): ``V = S^T M S / 2`` and the decay estimate need
``mu_min(M0)`` and ``mu_max(M)``; Section 5 / eq. (37): the 2-link arm.
"""
from __future__ import annotations

import itertools
import math
import re
import time
from dataclasses import dataclass

import numpy as np
import sympy as sp
from flint import arb, ctx
from sympy.simplify.fu import TR8

from rctc.bound.inertia_program import (
    DEFAULT_INERTIA_WORK,
    InertiaBoundsResult,
    ball_positive_definite,
    program_inertia_bounds,
)
from rctc.errors import InputError, NumericalError

__all__ = [
    "InertiaBoundsResult", "inertia_bounds", "inertia_structure", "relevant_parameters",
    "ball_positive_definite", "program_inertia_bounds",
    "solve_vertex_eigen_sdp", "solve_clarabel", "tube_inertia_bounds", "TubeInertia",
    "DEFAULT_TUBE_PIECES", "DEFAULT_TUBE_REL_GAP",
]

_SAFETY_REL = 1e-9          # relative safety margin added to every certified eigenvalue bound
_SAFETY_ABS = 1e-12         # ... plus this fraction of max(|mu_min|, |mu_max|) (float rounding)
_WIDEN_REL = 8 * np.finfo(float).eps   # outward widening of full-parameter intervals (ties rounding)


# ==============================================================================================
# Structure of M: affine in parameter monomials times trig basis functions
# ==============================================================================================
@dataclass(frozen=True, eq=False)
class _InertiaStructure:
    n: int
    exponents: np.ndarray      # (J, p) int: phi_j = prod theta_i ** exponents[j, i]
    K: np.ndarray              # (J, T, n, n) float coefficients; basis 0 is the constant 1
    K_exact: tuple             # K as nested tuples of (numerator, denominator) ints
    basis: tuple               # labels: "1", "cos(arg)", "sin(arg)"
    circles: tuple             # (arg string, cos basis index or None, sin basis index or None)
    monomials: tuple           # monomial strings (for reports)
    circle_coeffs: np.ndarray  # (n_circles, n) int: arg_c = sum_k coeffs[c, k] * q_k

    @property
    def separable(self) -> bool:
        """Every circle is one joint angle (coefficient +-1) and no angle is shared: the product of
        the per-circle sets is then exactly the set of trig values (no branching over q needed)."""
        cc = self.circle_coeffs
        if cc.size == 0:
            return True
        one = (np.abs(cc).sum(1) == 1) & (np.abs(cc).max(1) == 1)
        return bool(np.all(one) and np.all((cc != 0).sum(0) <= 1))


_STRUCTURES: dict = {}


def inertia_structure(manipulator) -> _InertiaStructure:
    sd = manipulator.model      # rctc.model.interface.DynamicsModel: M, q, theta
    key = sd.structure_key
    hit = _STRUCTURES.get(key)
    if hit is not None:
        return hit
    n = sd.n
    qset = set(sd.q)
    theta = list(sd.theta)
    tindex = {s: i for i, s in enumerate(theta)}
    monos: dict = {}            # exponent tuple -> j
    basis: dict = {"1": 0}      # label -> t
    circle_of: dict = {}        # arg string -> [cos idx, sin idx]
    arg_expr: dict = {}
    terms = []                  # (j, t, a, b, Rational)
    for a in range(n):
        for b in range(a, n):
            expr = sp.expand(TR8(sp.expand(sd.M[a, b])))
            for term in sp.Add.make_args(expr):
                if term == 0:
                    continue
                coeff, rest = term.as_coeff_Mul()
                trig, par = [], []
                for f in sp.Mul.make_args(rest):
                    (trig if f.free_symbols & qset else par).append(f)
                if len(trig) > 1 or (trig and not isinstance(trig[0], (sp.cos, sp.sin))):
                    raise NumericalError(f"inertia_bounds: M[{a},{b}] term {term} is not linear in "
                                         "cos/sin of joint-angle sums; this structure is not supported")
                exps = [0] * len(theta)
                for f in par:
                    base, ex = f.as_base_exp()
                    if base not in tindex or not (ex.is_Integer and ex > 0):
                        raise NumericalError(f"inertia_bounds: M[{a},{b}] term {term} is not a "
                                             "monomial in the physical parameters")
                    exps[tindex[base]] += int(ex)
                j = monos.setdefault(tuple(exps), len(monos))
                if trig:
                    f = trig[0]
                    arg = str(f.args[0])
                    arg_expr[arg] = f.args[0]
                    kind = "cos" if isinstance(f, sp.cos) else "sin"
                    lab = f"{kind}({arg})"
                    if lab not in basis:
                        basis[lab] = len(basis)
                        circle_of.setdefault(arg, [None, None])[0 if kind == "cos" else 1] = basis[lab]
                    t = basis[lab]
                else:
                    t = 0
                r = sp.Rational(coeff)
                terms.append((j, t, a, b, r))
    J, T = len(monos), len(basis)
    K = np.zeros((J, T, n, n))
    Kx = [[[[(0, 1)] * n for _ in range(n)] for _ in range(T)] for _ in range(J)]
    acc: dict = {}
    for j, t, a, b, r in terms:
        acc[(j, t, a, b)] = acc.get((j, t, a, b), sp.Integer(0)) + r
    for (j, t, a, b), r in acc.items():
        for (x, y) in {(a, b), (b, a)}:
            K[j, t, x, y] = float(r)
            Kx[j][t][x][y] = (int(r.p), int(r.q))
    exps = np.array(list(monos.keys()), dtype=int).reshape(J, len(theta))
    mono_str = tuple(str(sp.Mul(*[s ** int(e) for s, e in zip(theta, row, strict=True) if e]))
                     for row in exps)
    Kx_t = tuple(tuple(tuple(tuple(row) for row in mat) for mat in tt) for tt in Kx)
    coeffs = []
    for arg in circle_of:
        lin = sp.Poly(arg_expr[arg], *sd.q)
        if lin.total_degree() != 1 or lin.coeff_monomial(1) != 0:
            raise NumericalError(f"inertia_bounds: trig argument {arg} is not a linear form in q")
        row = [lin.coeff_monomial(qk) for qk in sd.q]
        if not all(c.is_Integer for c in row):
            raise NumericalError(f"inertia_bounds: trig argument {arg} has non-integer coefficients")
        coeffs.append([int(c) for c in row])
    st = _InertiaStructure(n, exps, K, Kx_t, tuple(basis.keys()),
                           tuple((arg, ci, si) for arg, (ci, si) in circle_of.items()), mono_str,
                           np.array(coeffs, dtype=int).reshape(len(coeffs), n))
    _self_check_structure(manipulator, st)
    _STRUCTURES[key] = st
    return st


def _self_check_structure(manipulator, st: _InertiaStructure) -> None:
    """The decomposition must reproduce ``Manipulator.M`` (independent compiled path)."""
    rng = np.random.default_rng(0)
    n, p = st.n, len(manipulator.parameter_names)
    q = rng.uniform(-np.pi, np.pi, (16, n))
    th = manipulator.theta * rng.uniform(0.5, 1.5, (16, p))
    M_ref = manipulator.M(q, th)
    M_dec = _eval_decomposition(st, q, th)
    err = np.max(np.abs(M_ref - M_dec)) / max(1.0, np.max(np.abs(M_ref)))
    if not err < 1e-10:
        raise NumericalError(f"inertia_bounds: structure decomposition disagrees with Manipulator.M "
                             f"(relative error {err:.2e})")


def _basis_values(st: _InertiaStructure, q: np.ndarray) -> np.ndarray:
    """Trig basis ``b_t(q)``, shape ``(..., T)``."""
    q = np.asarray(q, dtype=float)
    out = [np.ones(q.shape[:-1])]
    # each basis function is cos or sin of an integer linear form in q (st.circle_coeffs, exact
    # from SymPy's Poly); no text is evaluated
    for t in range(1, len(st.basis)):
        for c, ((_arg, ci, si), row) in enumerate(zip(st.circles, st.circle_coeffs, strict=True)):
            if t in (ci, si):
                ang = q @ np.asarray(row, dtype=float)
                out.append(np.cos(ang) if t == ci else np.sin(ang))
                break
        else:
            raise NumericalError(f"inertia_bounds: trig basis function {st.basis[t]} has no argument")
    return np.stack(out, -1)


def _eval_decomposition(st, q, theta) -> np.ndarray:
    phi = np.prod(theta[..., None, :] ** st.exponents, axis=-1)          # (..., J)
    b = _basis_values(st, q)                                              # (..., T)
    return np.einsum("...j,...t,jtab->...ab", phi, b, st.K)


# ==============================================================================================
# Helpers: closed-form extreme eigenvalues, exact min/max of Arb endpoints
# ==============================================================================================
def _extreme_eigs(A):
    """``(lambda_min, lambda_max)`` of symmetric matrices ``(..., n, n)`` (closed form for n <= 2)."""
    n = A.shape[-1]
    if n == 1:
        return A[..., 0, 0], A[..., 0, 0]
    if n == 2:
        a, b, d = A[..., 0, 0], A[..., 0, 1], A[..., 1, 1]
        m, r = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
        return m - r, m + r
    ev = np.linalg.eigvalsh(A)
    return ev[..., 0], ev[..., -1]


def _arb_min(xs):
    m = xs[0].lower()
    for x in xs[1:]:
        xl = x.lower()
        if bool(xl < m):
            m = xl
        elif not bool(xl >= m):          # undecidable only for non-exact balls: widen (sound)
            m = xl.union(m).lower()
    return m


def _arb_max(xs):
    m = xs[0].upper()
    for x in xs[1:]:
        xu = x.upper()
        if bool(xu > m):
            m = xu
        elif not bool(xu <= m):
            m = xu.union(m).upper()
    return m


# ==============================================================================================
# Trig vertex sets (global for separable structures, per q-box otherwise)
# ==============================================================================================
def _polygon_sides(rel_gap: float) -> int:
    """Sides N of the circumscribed polygon with radius overshoot 1/cos(pi/N) - 1 <= rel_gap/4."""
    target = 1.0 / (1.0 + max(rel_gap, 1e-6) / 4.0)
    return max(8, int(math.ceil(math.pi / math.acos(target))))


_Q_ROOT = (-1e-3, 2 * math.pi + 1e-3)     # covers a full period of every joint angle (with slack)


def _cos_range_float(a, b):
    """Range of cos over [a, b] (arrays)."""
    tp = 2 * np.pi
    has_max = tp * np.ceil(a / tp) <= b
    has_min = tp * np.ceil((a - np.pi) / tp) + np.pi <= b
    ca, cb = np.cos(a), np.cos(b)
    return np.where(has_min, -1.0, np.minimum(ca, cb)), np.where(has_max, 1.0, np.maximum(ca, cb))


def _cos_range_arb(a, b, shift=None):
    """Rigorous range of cos(x - shift) over x in [a, b] (arb endpoints; ``shift`` arb or None)."""
    A, B = arb(a), arb(b)
    if shift is not None:
        A, B = A - shift, B - shift
    pi = arb.pi()
    af, bf = float(A.mid()), float(B.mid())
    has_max = has_min = False
    for k in range(int(math.floor(af / (2 * math.pi))) - 1, int(math.ceil(bf / (2 * math.pi))) + 2):
        for val, is_max in ((2 * k * pi, True), ((2 * k + 1) * pi, False)):
            certainly_out = bool(val < A) or bool(val > B)
            if not certainly_out:
                if is_max:
                    has_max = True
                else:
                    has_min = True
    ca, cb = A.cos(), B.cos()
    lo = arb(-1) if has_min else _arb_min([ca, cb])
    hi = arb(1) if has_max else _arb_max([ca, cb])
    return lo, hi


def _circle_points_float(alo, ahi, n_sides):
    """Vertices (L, N+1, 2) of a polygon enclosing the arc {(cos x, sin x): x in [alo, ahi]}."""
    L = alo.shape[0]
    out = np.empty((L, n_sides + 1, 2))
    w = ahi - alo
    full = w >= 2 * np.pi
    k = np.arange(n_sides)
    R = 1.0 / math.cos(math.pi / n_sides)
    ang = 2 * np.pi * k / n_sides
    out[full, :n_sides, 0] = R * np.cos(ang)
    out[full, :n_sides, 1] = R * np.sin(ang)
    out[full, n_sides] = out[full, 0]
    arc = ~full
    if np.any(arc):
        m = n_sides - 1
        a0, ww = alo[arc, None], w[arc, None]
        t = a0 + (np.arange(m)[None] + 0.5) * ww / m
        r = 1.0 / np.cos(ww / (2 * m))
        out[arc, 0, 0], out[arc, 0, 1] = np.cos(alo[arc]), np.sin(alo[arc])
        out[arc, 1, 0], out[arc, 1, 1] = np.cos(ahi[arc]), np.sin(ahi[arc])
        out[arc, 2:, 0], out[arc, 2:, 1] = r * np.cos(t), r * np.sin(t)
    return out


def _circle_points_arb(alo, ahi, n_sides):
    """Arb version of :func:`_circle_points_float` for one arc: list of (cos, sin) arb pairs.

    The arc's convex hull lies inside the polygon through its end points and the intersections of
    the tangents at ``m`` equally spaced points (each step < pi); a full turn uses the regular
    ``N``-gon circumscribing the unit circle.
    """
    pi = arb.pi()
    A, B = arb(alo), arb(ahi)
    if float((B - A).mid()) >= 2 * math.pi:
        R = 1 / (pi / n_sides).cos()
        pts = [(R * (2 * pi * k / n_sides).cos(), R * (2 * pi * k / n_sides).sin())
               for k in range(n_sides)]
        return pts + [pts[0]]
    m = n_sides - 1
    W = B - A
    r = 1 / (W / (2 * m)).cos()
    pts = [(A.cos(), A.sin()), (B.cos(), B.sin())]
    for i in range(m):
        t = A + (i + arb(1) / 2) * W / m
        pts.append((r * t.cos(), r * t.sin()))
    return pts


def _trig_vertices(st: _InertiaStructure, n_sides: int):
    """Global vertices ``(V, T)`` of the outer polytope of the trig basis (all q)."""
    L1 = np.zeros((1, st.n))
    return _trig_vertices_leaves(st, n_sides, L1 + _Q_ROOT[0], L1 + _Q_ROOT[1])[0]


def _angle_interval(coeffs, qlo, qhi):
    lo = np.where(coeffs > 0, coeffs * qlo, coeffs * qhi).sum(-1)
    hi = np.where(coeffs > 0, coeffs * qhi, coeffs * qlo).sum(-1)
    return lo, hi


def _trig_vertices_leaves(st: _InertiaStructure, n_sides: int, qlo, qhi) -> np.ndarray:
    """Per-leaf trig vertices ``(L, V, T)`` for joint-angle boxes ``qlo, qhi`` ``(L, n)``."""
    L, T = qlo.shape[0], len(st.basis)
    per = []                                  # per circle: (L, k, T-contrib) list of (idx, vals)
    for c, (arg, ci, si) in enumerate(st.circles):
        alo, ahi = _angle_interval(st.circle_coeffs[c], qlo, qhi)
        if ci is not None and si is not None:
            pts = _circle_points_float(alo, ahi, n_sides)                  # (L, N+1, 2)
            per.append(((ci, si), pts))
        elif ci is not None:
            lo, hi = _cos_range_float(alo, ahi)
            per.append(((ci,), np.stack([lo, hi], 1)[..., None]))
        else:
            lo, hi = _cos_range_float(alo - np.pi / 2, ahi - np.pi / 2)
            per.append(((si,), np.stack([lo, hi], 1)[..., None]))
    counts = [p[1].shape[1] for p in per]
    V = int(np.prod(counts)) if counts else 1
    out = np.zeros((L, V, T))
    out[:, :, 0] = 1.0
    for v, combo in enumerate(itertools.product(*[range(k) for k in counts])):
        for (idx, pts), kk in zip(per, combo, strict=True):
            for d, t in enumerate(idx):
                out[:, v, t] = pts[:, kk, d]
    return out


def _trig_vertices_arb(st: _InertiaStructure, n_sides: int, qlo_row, qhi_row) -> list:
    """Arb version of :func:`_trig_vertices_leaves` for one leaf (same vertex order)."""
    T = len(st.basis)
    per = []
    for c, (arg, ci, si) in enumerate(st.circles):
        cc = st.circle_coeffs[c]
        alo = sum((arb(int(k)) * arb(float(qlo_row[i]) if k > 0 else float(qhi_row[i]))
                   for i, k in enumerate(cc) if k), arb(0))
        ahi = sum((arb(int(k)) * arb(float(qhi_row[i]) if k > 0 else float(qlo_row[i]))
                   for i, k in enumerate(cc) if k), arb(0))
        alo_f, ahi_f = alo, ahi               # exact at the working precision
        if ci is not None and si is not None:
            per.append(((ci, si), _circle_points_arb(alo_f, ahi_f, n_sides)))
        elif ci is not None:
            lo, hi = _cos_range_arb(alo_f, ahi_f)
            per.append(((ci,), [(lo,), (hi,)]))
        else:
            lo, hi = _cos_range_arb(alo_f, ahi_f, shift=arb.pi() / 2)
            per.append(((si,), [(lo,), (hi,)]))
    rows = []
    for combo in itertools.product(*[p[1] for p in per]) if per else [()]:
        row = [arb(0)] * T
        row[0] = arb(1)
        for (idx, _), vals in zip(per, combo, strict=True):
            for d, t in enumerate(idx):
                row[t] = vals[d]
        rows.append(row)
    return rows


def _witness_configurations(st: _InertiaStructure) -> np.ndarray:
    """Real configurations used for attained values (lower bound of the sup / upper of the inf)."""
    n = st.n
    if n == 1:
        return np.zeros((1, 1))
    g = 96 if n == 2 else max(4, int(round(256 ** (1.0 / (n - 1)))) // 2 * 2)
    grid = np.linspace(0.0, 2 * np.pi, g, endpoint=False)       # even g: contains 0 and pi
    rest = np.array(list(itertools.product(grid, repeat=n - 1)))
    return np.concatenate([np.zeros((len(rest), 1)), rest], axis=1)


# ==============================================================================================
# Result
# ==============================================================================================
# ==============================================================================================
# Inertia bounds
# ==============================================================================================
class _Leaves:
    """Leaves = (box of the relevant uncertain parameters) x (box of the coupled joint angles)."""

    def __init__(self, st, manipulator, box, rel_idx, q_idx, n_sides, theta0, Q):
        self.st, self.manip, self.box, self.rel, self.qidx = st, manipulator, box, rel_idx, q_idx
        self.N, self.theta0, self.Q = n_sides, theta0, Q
        self.r, self.d = len(rel_idx), len(q_idx)
        self._tied = np.array([nm in box.ties for nm in box.names], dtype=bool) \
            if box is not None else np.zeros(0, dtype=bool)
        self.V_global = _trig_vertices(st, n_sides)                        # (V, T)
        self.Bv_global = np.einsum("vt,jtab->vjab", self.V_global, st.K)  # (V, J, n, n)
        self._build_power_variables()

    def _build_power_variables(self):
        """Write every monomial as ``const_j * prod_u u``, ``u = x_i ** k`` (x: relevant uncertain
        parameters, ties substituted).  ``M`` is multi-affine in the ``u`` (each ``u`` appears at
        most once per monomial), so its extreme eigenvalues over the ``u``-box are attained at the
        ``u``-box corners.  Exact for parameters entering linearly (e.g. masses)."""
        st, box, p = self.st, self.box, len(self.theta0)
        J = st.exponents.shape[0]
        # theta_k = fac_k * x_{src_k} (src_k >= 0) or the constant c_k (src_k = -1)
        src = np.full(p, -1)
        fac = np.ones(p)
        const = self.theta0.copy()
        const_src = [("theta", k) for k in range(p)]   # how the constant is formed (for Arb)
        if box is not None and self.r:
            names = list(box.names)
            relpos = {int(i): a for a, i in enumerate(self.rel)}
            for a, i in enumerate(self.rel):
                src[names.index(box.uncertain_names[i])] = a
            for k_name, (s_name, f) in box.ties.items():
                k = names.index(k_name)
                if s_name in box.uncertain_names and box.uncertain_names.index(s_name) in relpos:
                    src[k] = relpos[box.uncertain_names.index(s_name)]
                    fac[k] = f
                else:       # tied to a parameter that does not vary here: constant f * nominal
                    const[k] = f * self.theta0[names.index(s_name)]
                    const_src[k] = ("tie", names.index(s_name), f)
        self._src, self._fac, self._const, self._const_src = src, fac, const, const_src
        upow: dict = {}
        terms = []                          # per monomial: list of u indices
        for j in range(J):
            xe = np.zeros(self.r, dtype=int)
            for k in np.flatnonzero(st.exponents[j]):
                if src[k] >= 0:
                    xe[src[k]] += st.exponents[j, k]
            terms.append([upow.setdefault((a, int(e)), len(upow)) for a, e in enumerate(xe) if e])
        self.u_vars = list(upow.keys())     # (x position, power)
        self.u_terms = terms
        self.vary = np.array([bool(t) for t in terms], dtype=bool)
        self.U = len(self.u_vars)

    def _phi_const_float(self):
        """Constant factor of each monomial (fixed parameters and tie factors), float ``(J,)``."""
        st = self.st
        out = np.ones(st.exponents.shape[0])
        for j in range(len(out)):
            for k in np.flatnonzero(st.exponents[j]):
                e = st.exponents[j, k]
                out[j] *= (self._fac[k] if self._src[k] >= 0 else self._const[k]) ** e
        return out

    def phi_corners(self, xlo, xhi):
        """Monomial values at the ``u``-box corners, ``(L, 2**U, J)``."""
        L = xlo.shape[0]
        c0 = self._phi_const_float()
        C = 2 ** self.U
        bits = ((np.arange(C)[:, None] >> np.arange(self.U)[None, :]) & 1).astype(bool)
        uval = np.empty((L, C, self.U))
        for u, (a, e) in enumerate(self.u_vars):
            uval[:, :, u] = np.where(bits[None, :, u], (xhi[:, a] ** e)[:, None], (xlo[:, a] ** e)[:, None])
        phi = np.broadcast_to(c0, (L, C, len(c0))).copy()
        for j, us in enumerate(self.u_terms):
            for u in us:
                phi[:, :, j] *= uval[:, :, u]
        return phi

    @property
    def n_trig_vertices(self) -> int:
        return self.V_global.shape[0] if self.d == 0 else \
            _trig_vertices_leaves(self.st, self.N, np.zeros((1, self.st.n)), np.ones((1, self.st.n))).shape[1]

    def split_cols(self, lo, hi):
        return lo[:, :self.r], hi[:, :self.r], lo[:, self.r:], hi[:, self.r:]

    def q_boxes(self, qlo_d, qhi_d):
        L = qlo_d.shape[0]
        qlo = np.zeros((L, self.st.n))
        qhi = np.zeros((L, self.st.n))
        qlo[:, self.qidx], qhi[:, self.qidx] = qlo_d, qhi_d
        return qlo, qhi

    def full_intervals(self, lo, hi):
        """Full-parameter intervals ``(L, p)`` on x-leaves and the thetas of corners + centre."""
        L, r = lo.shape
        box = self.box
        if box is None or r == 0:
            th = np.broadcast_to(self.theta0, (L, 1, self.theta0.size)).copy()
            return th[:, 0].copy(), th[:, 0].copy(), th
        bits = ((np.arange(2 ** r)[:, None] >> np.arange(r)[None, :]) & 1).astype(bool)
        base = np.broadcast_to(box.center, (L, 2 ** r + 1, box.n_uncertain)).copy()
        base[:, :-1, self.rel] = np.where(bits[None], hi[:, None, :], lo[:, None, :])
        base[:, -1, self.rel] = 0.5 * (lo + hi)
        th = box.full(base)                                               # (L, 2^r+1, p)
        tlo, thi = th[:, :-1].min(1), th[:, :-1].max(1)
        tied = self._tied
        tlo[:, tied] = tlo[:, tied] - _WIDEN_REL * np.abs(tlo[:, tied])   # ties are rounded products
        thi[:, tied] = thi[:, tied] + _WIDEN_REL * np.abs(thi[:, tied])
        return tlo, thi, th

    def vertex_matrices(self, lo, hi):
        """Float vertex matrices ``(L, C, V, n, n)`` and the leaves' thetas."""
        st = self.st
        xlo, xhi, qlo_d, qhi_d = self.split_cols(lo, hi)
        _, _, th = self.full_intervals(xlo, xhi)
        phi = self.phi_corners(xlo, xhi)
        if self.d == 0:
            A = np.einsum("lcj,vjab->lcvab", phi, self.Bv_global)
        else:
            qlo, qhi = self.q_boxes(qlo_d, qhi_d)
            Vl = _trig_vertices_leaves(st, self.N, qlo, qhi)               # (L, V, T)
            A = np.einsum("lcj,lvt,jtab->lcvab", phi, Vl, st.K)
        return A, th

    def evaluate(self, lo, hi):
        A, th = self.vertex_matrices(lo, hi)
        L = lo.shape[0]
        emin_v, emax_v = _extreme_eigs(A)
        ub_max = emax_v.reshape(L, -1).max(1)
        lb_min = emin_v.reshape(L, -1).min(1)
        # witnesses: real thetas (corners and centre of the leaf) at real configurations
        if self.d == 0:
            Q = np.broadcast_to(self.Q, (L,) + self.Q.shape)
        else:
            _, _, qlo_d, qhi_d = self.split_cols(lo, hi)
            d = self.d
            bits = ((np.arange(2 ** d)[:, None] >> np.arange(d)[None, :]) & 1).astype(bool)
            pts = np.concatenate([np.where(bits[None], qhi_d[:, None], qlo_d[:, None]),
                                  0.5 * (qlo_d + qhi_d)[:, None]], 1)      # (L, 2^d+1, d)
            Q = np.zeros(pts.shape[:2] + (self.st.n,))
            Q[..., self.qidx] = pts
        Mw = self.manip.M(Q[:, None, :, :], th[:, :, None, :])           # (L, K, NQ, n, n)
        ew_min, ew_max = _extreme_eigs(Mw)
        NQ = Mw.shape[2]
        emax, emin = ew_max.reshape(L, -1), ew_min.reshape(L, -1)
        imax, imin = emax.argmax(1), emin.argmin(1)
        ar = np.arange(L)
        w_max, w_min = emax[ar, imax], emin[ar, imin]
        wit_max = [(th[l, imax[l] // NQ], Q[l, imax[l] % NQ]) for l in range(L)]
        wit_min = [(th[l, imin[l] // NQ], Q[l, imin[l] % NQ]) for l in range(L)]
        return ub_max, lb_min, w_max, w_min, wit_max, wit_min, (emin_v, emax_v)


#: the exact vertex method runs when a leaf has at most this many parameter corners (2**U)
MAX_VERTEX_CORNERS = 64


def inertia_bounds(manipulator, box=None, *, nominal_only: bool = False, rel_gap: float = 0.005,
                   method: str = "eig", max_leaves: int = 4096, max_vertex_checks: int = 100_000,
                   polygon_sides: int | None = None, work_budget: int = DEFAULT_INERTIA_WORK,
                   q_boxes=None) -> InertiaBoundsResult:
    """Certified bounds ``mu_min I <= M(q, theta) <= mu_max I`` over all q and the parameter box.

    Parameters
    ----------
    manipulator : Manipulator
        Its symbolic ``M`` gives the structure; its numeric ``M`` gives the witnesses.
    box : ParameterBox, optional
        Uncertainty box (parameters, ties).  ``None``: the manipulator's own parameters only.
    nominal_only : bool
        Use only ``box.nominal`` (the controller's ``M0``), i.e. bounds over q at fixed parameters.
    rel_gap : float
        Target relative gap between the certified bound and an attained (witness) eigenvalue.
    method : {"eig", "sdp"}
        How the vertex bound is computed: closed-form eigenvalues (exact, default) or the SDP
        ``max t s.t. V_i - t I >= 0`` (and ``min s s.t. s I - V_i >= 0``) solved by Clarabel.
    max_leaves, max_vertex_checks : int, int
        Deterministic branch-and-bound budget (leaves; vertex matrices to re-verify in ball
        arithmetic) -- no wall clock, so the same input gives the same bounds on any machine.
        On exhaustion the bounds are still certified; only the gap is larger (reported).
    polygon_sides : int, optional
        Sides of the polygon circumscribing each unit circle that carries both a cosine and a sine
        (default from ``rel_gap``).
    work_budget : int
        Cells of the polynomial method (:func:`rctc.bound.inertia_program.program_inertia_bounds`),
        which runs for every non-planar model, for planar chains whose leaves would have more than
        :data:`MAX_VERTEX_CORNERS` parameter corners (issue 12: never 2^n vertices), and when
        ``q_boxes`` is given.
    q_boxes : list of (lo, hi), optional
        Joint boxes (e.g. covering a tube); default all q (planar) / the joint ranges.

    Returns
    -------
    InertiaBoundsResult

    Notes
    -----
    Branching is over the relevant uncertain parameters and, when the trig arguments are coupled
    (``q2``, ``q3``, ``q2 + q3`` for n >= 3), over the joint angles (each angle box maps to an arc of
    every argument, enclosed by an interval of its cosine or by a polygon around the arc).  For
    n = 2 the trig set is exact and only the parameters are split.

    References
    ----------
    Ahmed, Mary, Jasim, eqs. (18), (33)-(34) and (37).
    """
    t_start = time.perf_counter()
    model = manipulator.model
    N = _check_inertia_arguments(manipulator, box, method, rel_gap, polygon_sides)

    def polynomial(reason: str) -> InertiaBoundsResult:
        res = program_inertia_bounds(model, box, nominal_only=nominal_only, rel_gap=rel_gap,
                                     work_budget=work_budget, q_boxes=q_boxes)
        res.solver_stats["why"] = reason
        return res

    if model.source != "planar" or not hasattr(manipulator, "M"):
        return polynomial(f"model source {model.source!r}: no exact trig/monomial structure")
    if q_boxes is not None:
        return polynomial("joint boxes given")
    st = inertia_structure(manipulator)
    use_box = box if (box is not None and not nominal_only) else None
    # parameters that do not vary here take their *box* value: a degenerate range [a, a] away from
    # the nominal value is the plant's value a (every other uncertain parameter is either branched
    # over below or does not enter M); only the nominal model M0 uses the nominal values
    if use_box is not None:
        theta0 = np.array(use_box.full(np.asarray(use_box.center, dtype=float)), dtype=float)
    else:
        theta0 = np.array(box.nominal_theta if box is not None else manipulator.theta, dtype=float)
    rel_idx = relevant_parameters(st, use_box)
    q_idx = np.zeros(0, dtype=int) if st.separable else \
        np.flatnonzero(np.any(st.circle_coeffs != 0, axis=0))
    lv = _Leaves(st, manipulator, use_box if len(rel_idx) else None, rel_idx, q_idx, N, theta0,
                 _witness_configurations(st))
    if 2 ** lv.U > MAX_VERTEX_CORNERS:
        return polynomial(f"{lv.U} power variables: 2^{lv.U} corners per leaf > {MAX_VERTEX_CORNERS}")
    per_leaf = (2 ** lv.U) * lv.n_trig_vertices
    bb = _BranchAndBound(lv, use_box, rel_idx, theta0)
    bb.run(rel_gap, max_leaves, max_vertex_checks, per_leaf)
    t_bb = time.perf_counter() - t_start
    cand = _candidate_bounds(lv, bb.leaves_lo, bb.leaves_hi, method)

    # ---------------- rigorous re-verification in Arb -------------------------------------------
    t_v = time.perf_counter()
    n_needed = len(bb.leaves_lo) * per_leaf
    if n_needed > 2 * max_vertex_checks:
        ok, n_checked, fail = False, 0, (f"{n_needed} vertex matrices exceed the verification budget "
                                         f"2*max_vertex_checks = {2 * max_vertex_checks}")
        skipped = True
    else:
        ok, n_checked, fail = _verify_arb(lv, bb.leaves_lo, bb.leaves_hi, cand["mu_min"], cand["mu_max"])
        skipped = False
    t_verify = time.perf_counter() - t_v
    margins = _inertia_margins(cand, bb.best_min[0], bb.best_max[0])
    stats = {"method": method, "solver": "CLARABEL" if method == "sdp" else "closed-form eigenvalues",
             "leaves": int(len(bb.leaves_lo)), "iterations": bb.iterations,
             "budget_exhausted": bb.exhausted,
             "relevant_parameters": [use_box.uncertain_names[i] for i in rel_idx] if lv.r else [],
             "branched_angles": [f"q{i + 1}" for i in q_idx],
             "uncertain_monomials": [m for m, v in zip(st.monomials, lv.vary, strict=True) if v],
             "power_variables": [f"{use_box.uncertain_names[rel_idx[a]]}^{e}" for a, e in lv.u_vars],
             "trig_basis": list(st.basis), "polygon_sides": N if any(
                 c is not None and s is not None for _, c, s in st.circles) else None,
             "trig_vertices_per_leaf": lv.n_trig_vertices, "vertex_matrices_checked": n_checked,
             "verification": "arb ball arithmetic, Sylvester criterion", "verified": ok,
             "time_branch_and_bound_s": round(t_bb, 4), "time_verify_s": round(t_verify, 4),
             "time_total_s": round(time.perf_counter() - t_start, 4)}
    if cand["sdp_stats"]:
        stats["sdp"] = cand["sdp_stats"]
    what = "nominal M0" if use_box is None else "M over the box"
    status, msg = _inertia_verdict(what, use_box is None, cand, margins, bb, ok, skipped, fail, n_checked)
    names = manipulator.parameter_names
    return InertiaBoundsResult(status, msg, float(cand["mu_min"]), float(cand["mu_max"]), margins, stats,
                               _witness_dict(bb.best_min, names), _witness_dict(bb.best_max, names),
                               use_box is None)


def _check_inertia_arguments(manipulator, box, method, rel_gap, polygon_sides) -> int:
    """Validate the arguments of :func:`inertia_bounds`; the number of polygon sides."""
    if method not in ("eig", "sdp"):
        raise InputError("method", '"eig" or "sdp"', method)
    if isinstance(rel_gap, bool) or not (isinstance(rel_gap, (int, float)) and 0 < rel_gap < 1):
        raise InputError("rel_gap", "a number in (0, 1)", rel_gap)
    if box is not None and tuple(box.names) != tuple(manipulator.parameter_names):
        raise InputError("box", f"a box over {list(manipulator.parameter_names)}", list(box.names))
    N = polygon_sides if polygon_sides is not None else _polygon_sides(rel_gap)
    if isinstance(N, bool) or not (isinstance(N, int) and N >= 3):
        raise InputError("polygon_sides", "an integer >= 3", polygon_sides)
    return N


def relevant_parameters(st: _InertiaStructure, use_box) -> np.ndarray:
    """Indices of the uncertain parameters of ``use_box`` that actually move ``M``."""
    rel_idx = np.zeros(0, dtype=int)
    if use_box is not None and use_box.n_uncertain:
        used = np.any(st.exponents > 0, axis=0)
        cols = []
        for i in range(use_box.n_uncertain):
            x_lo, x_hi = use_box.center.copy(), use_box.center.copy()
            x_lo[i], x_hi[i] = use_box.lo[i], use_box.hi[i]
            d = use_box.full(np.stack([x_lo, x_hi]))
            if use_box.hi[i] > use_box.lo[i] and np.any((d[0] != d[1]) & used):
                cols.append(i)
        rel_idx = np.array(cols, dtype=int)
    return rel_idx


class _BranchAndBound:
    """Leaves of (relevant parameters x coupled angles), their float eigenvalue bounds and the best
    witnesses; :meth:`run` refines until the gap to the witnesses is below ``rel_gap`` or the
    deterministic budget is used."""

    def __init__(self, lv: _Leaves, use_box, rel_idx, theta0):
        r, d = lv.r, lv.d
        self.lv = lv
        x_lo = use_box.lo[rel_idx] if r else np.zeros(0)
        x_hi = use_box.hi[rel_idx] if r else np.zeros(0)
        n_q0 = 4 if d else 1
        edges = np.linspace(_Q_ROOT[0], _Q_ROOT[1], n_q0 + 1)
        qcells = list(itertools.product(range(n_q0), repeat=d))
        self.leaves_lo = np.array([np.concatenate([x_lo, edges[list(c)]]) for c in qcells],
                                  dtype=float).reshape(len(qcells), r + d)
        self.leaves_hi = np.array([np.concatenate([x_hi, edges[[k + 1 for k in c]]]) for c in qcells],
                                  dtype=float).reshape(len(qcells), r + d)
        self.width0 = np.concatenate([np.where(x_hi > x_lo, x_hi - x_lo, 1.0), np.full(d, 2 * np.pi)])
        # parameters entering M only linearly are exact at the u-box corners: never split them
        self.split_ok = np.ones(r + d, dtype=bool)
        for a in range(r):
            self.split_ok[a] = any(e >= 2 for (aa, e) in lv.u_vars if aa == a)
        ub_max, lb_min, w_max, w_min, wmax_pts, wmin_pts, _ = lv.evaluate(self.leaves_lo, self.leaves_hi)
        self.ub_max, self.lb_min = ub_max, lb_min
        k1, k2 = int(w_max.argmax()), int(w_min.argmin())
        self.best_max, self.best_min = (w_max[k1], wmax_pts[k1]), (w_min[k2], wmin_pts[k2])
        if d:   # global witness grid once (cheap, improves the first gap)
            th_v = use_box.full(use_box.vertices()) if use_box is not None else theta0[None]
            Mw = lv.manip.M(lv.Q[None], th_v[:, None])
            emin, emax = _extreme_eigs(Mw)
            i1, i2 = np.unravel_index(emax.argmax(), emax.shape), np.unravel_index(emin.argmin(), emin.shape)
            if emax[i1] > self.best_max[0]:
                self.best_max = (emax[i1], (th_v[i1[0]], lv.Q[i1[1]]))
            if emin[i2] < self.best_min[0]:
                self.best_min = (emin[i2], (th_v[i2[0]], lv.Q[i2[1]]))
        self.iterations, self.exhausted = 0, False

    def run(self, rel_gap, max_leaves, max_vertex_checks, per_leaf) -> None:
        """Split the worst leaves (up to 64 per round) until done or out of budget."""
        while self.lv.r + self.lv.d > 0:
            todo = self._to_split(rel_gap)
            if len(todo) == 0:
                break
            n_next = len(self.leaves_lo) + min(len(todo), 64)
            if n_next > max_leaves or n_next * per_leaf > max_vertex_checks:
                self.exhausted = True
                break
            self._split(todo)
            self.iterations += 1

    def _to_split(self, rel_gap) -> np.ndarray:
        """Leaves whose bound is farther than ``rel_gap`` from the witnesses, worst first."""
        scale_max = max(abs(self.ub_max.max()), 1e-300)
        scale_min = max(abs(self.best_min[0]), 1e-300)
        exc = np.maximum((self.ub_max - self.best_max[0]) / scale_max,
                         (self.best_min[0] - self.lb_min) / scale_min)
        relw = np.where(self.split_ok, (self.leaves_hi - self.leaves_lo) / self.width0, 0.0).max(1)
        todo = np.flatnonzero((exc > rel_gap) & (relw > 1e-4))
        return todo[np.argsort(-exc[todo])][:64] if len(todo) else todo

    def _split(self, todo) -> None:
        """Bisect the leaves ``todo`` along their widest splittable dimension."""
        keep = np.setdiff1d(np.arange(len(self.leaves_lo)), todo)
        lo_s, hi_s = self.leaves_lo[todo], self.leaves_hi[todo]
        ar = np.arange(len(todo))
        dim = np.where(self.split_ok, (hi_s - lo_s) / self.width0, -1.0).argmax(1)
        mid = 0.5 * (lo_s[ar, dim] + hi_s[ar, dim])
        a_hi, b_lo = hi_s.copy(), lo_s.copy()
        a_hi[ar, dim] = mid
        b_lo[ar, dim] = mid
        new_lo, new_hi = np.concatenate([lo_s, b_lo]), np.concatenate([a_hi, hi_s])
        res = self.lv.evaluate(new_lo, new_hi)
        self.leaves_lo = np.concatenate([self.leaves_lo[keep], new_lo])
        self.leaves_hi = np.concatenate([self.leaves_hi[keep], new_hi])
        self.ub_max = np.concatenate([self.ub_max[keep], res[0]])
        self.lb_min = np.concatenate([self.lb_min[keep], res[1]])
        k1, k2 = int(res[2].argmax()), int(res[3].argmin())
        if res[2][k1] > self.best_max[0]:
            self.best_max = (res[2][k1], res[4][k1])
        if res[3][k2] < self.best_min[0]:
            self.best_min = (res[3][k2], res[5][k2])


def _candidate_bounds(lv: _Leaves, leaves_lo, leaves_hi, method: str) -> dict:
    """Candidate ``mu_min, mu_max`` over the final leaves (closed form or SDP) with the safety
    margins applied, the float vertex margins and the SDP status."""
    A_all, _ = lv.vertex_matrices(leaves_lo, leaves_hi)
    ev_min, ev_max = _extreme_eigs(A_all)
    sdp_stats = {}
    status_ok = True
    if method == "eig":
        cand_max, cand_min = float(ev_max.max()), float(ev_min.min())
    else:
        sdp = solve_vertex_eigen_sdp(A_all.reshape(-1, lv.st.n, lv.st.n))
        sdp_stats = sdp["solver_stats"]
        status_ok = sdp["status"] == "optimal"
        cand_min, cand_max = sdp["t_min"], sdp["t_max"]
        if not (np.isfinite(cand_min) and np.isfinite(cand_max)):
            status_ok = False
            cand_min, cand_max = float(ev_min.min()), float(ev_max.max())
    scale = max(abs(cand_max), abs(cand_min), 1e-300)
    mu_max = cand_max + _SAFETY_REL * abs(cand_max) + _SAFETY_ABS * scale
    mu_min = cand_min - _SAFETY_REL * abs(cand_min) - _SAFETY_ABS * scale
    return {"mu_min": mu_min, "mu_max": mu_max, "margin_min": float(ev_min.min() - mu_min),
            "margin_max": float(mu_max - ev_max.max()), "status_ok": status_ok, "sdp_stats": sdp_stats}


def _inertia_margins(cand: dict, w_min: float, w_max: float) -> dict:
    """Safety and vertex margins and the gaps to the attained values; an attained eigenvalue
    outside the certified interval (or a non-finite number) is a :class:`NumericalError`."""
    mu_min, mu_max = cand["mu_min"], cand["mu_max"]
    vals = (mu_min, mu_max, w_min, w_max)
    if not all(np.isfinite(v) for v in vals):
        raise NumericalError(f"inertia_bounds: non-finite bound or witness eigenvalue {vals}")
    # an attained eigenvalue outside the certified interval falsifies it: a numerical failure of
    # this computation, never a certificate
    if w_max > mu_max or w_min < mu_min:
        raise NumericalError(f"inertia_bounds: attained eigenvalue outside the certified bounds "
                             f"(witness min {w_min!r} / max {w_max!r} vs "
                             f"[{mu_min!r}, {mu_max!r}]); please report")
    gap_max = float((mu_max - w_max) / abs(w_max))
    gap_min = float((w_min - mu_min) / abs(w_min)) if w_min != 0 else float("inf")
    return {"safety_rel": _SAFETY_REL, "min_vertex_margin_min": cand["margin_min"],
            "min_vertex_margin_max": cand["margin_max"], "gap_min": gap_min, "gap_max": gap_max}


def _inertia_verdict(what, nominal, cand, margins, bb, ok, skipped, fail, n_checked) -> tuple[str, str]:
    """``(status, message)`` of :func:`inertia_bounds`."""
    mu_min, mu_max = cand["mu_min"], cand["mu_max"]
    if not cand["status_ok"]:
        return "inaccurate", (f"SDP solver status {cand['sdp_stats'].get('status')!r} for {what}: "
                              "bounds not certified")
    if skipped:
        return "inconclusive", f"{what}: bounds not re-verified ({fail}); increase max_vertex_checks"
    if not ok:
        return "inaccurate", f"ball-arithmetic re-check failed for {what} ({fail}): bounds not certified"
    if not mu_min > 0 and bb.best_min[0] > 0 and bb.exhausted:
        return "inconclusive", (
            f"{what}: certified mu_min = {mu_min:.6g} <= 0 only, attained minimum "
            f"{bb.best_min[0]:.6g} > 0; refinement budget exhausted (raise max_leaves)")
    if not mu_min > 0:
        return "not_certified", (
            f"{what}: certified mu_min = {mu_min:.6g} <= 0 (positive definiteness not shown; "
            f"attained minimum {bb.best_min[0]:.6g}"
            + ("; refinement budget exhausted" if bb.exhausted else "") + ")")
    msg = (f"{what}: {mu_min:.6g} I <= M <= {mu_max:.6g} I for all q"
           + ("" if nominal else " and all parameters in the box")
           + f" (re-verified in ball arithmetic on {n_checked} vertex matrices; "
           f"gaps to attained values {margins['gap_min']:.2%} / {margins['gap_max']:.2%})")
    if bb.exhausted:
        msg += "; refinement budget exhausted, gap above target"
    return "certified", msg


def _witness_dict(best, names) -> dict:
    """``{"value", "q", "theta": {name: value}}`` of a witness ``(value, (theta, q))``."""
    val, (th, q) = best
    return {"value": float(val), "q": [float(x) for x in q],
            "theta": {nm: float(v) for nm, v in zip(names, th, strict=True)}}


def _verify_arb(lv, leaves_lo, leaves_hi, mu_min, mu_max):
    """Re-check ``V - mu_min I > 0`` and ``mu_max I - V > 0`` for every vertex of every leaf.

    Runs at a working precision high enough that products of the float leaf endpoints are exact
    (Arb's ``lower()``/``upper()`` of a non-exact ball are only 30-bit accurate).
    """
    xlo, xhi, _, _ = lv.split_cols(leaves_lo, leaves_hi)
    old = ctx.prec
    ctx.prec = max(old, 128 * int(lv.st.exponents.sum(1).max(initial=1)) + 128)
    try:      # exact corner values of the monomials (the matrix sums below may round: still rigorous)
        phis = _phi_corners_arb(lv, xlo, xhi)
    finally:
        ctx.prec = old
    return _verify_arb_impl(lv, leaves_lo, leaves_hi, mu_min, mu_max, phis)


def _phi_corners_arb(lv, xlo, xhi):
    """Per leaf, the list over ``u``-corners of the monomial values (Arb, exact)."""
    st = lv.st
    J = st.exponents.shape[0]
    c0 = []
    for j in range(J):
        c = arb(1)
        for k in np.flatnonzero(st.exponents[j]):
            e = int(st.exponents[j, k])
            if lv._src[k] >= 0:
                base = arb(float(lv._fac[k]))
            elif lv._const_src[k][0] == "theta":
                base = arb(float(lv.theta0[k]))
            else:
                _, s_idx, f = lv._const_src[k]
                base = arb(float(f)) * arb(float(lv.theta0[s_idx]))
            c = c * base ** e
        c0.append(c)
    out = []
    for l in range(xlo.shape[0]):
        ends = [(arb(float(xlo[l, a])) ** e, arb(float(xhi[l, a])) ** e) for a, e in lv.u_vars]
        corners = []
        for bits in itertools.product((0, 1), repeat=lv.U):
            phi = []
            for j in range(J):
                v = c0[j]
                for u in lv.u_terms[j]:
                    v = v * ends[u][bits[u]]
                phi.append(v)
            corners.append(phi)
        out.append(corners)
    return out


def _arb_B(st, rows):
    """``B_j(v) = sum_t b_t(v) K_jt`` in Arb for each trig vertex row (upper triangles)."""
    n, J = st.n, st.exponents.shape[0]
    Kb = [[[[arb(p) / q for (p, q) in row] for row in mat] for mat in tt] for tt in st.K_exact]
    out = []
    for vrow in rows:
        Bj = []
        for j in range(J):
            mat = [[arb(0)] * n for _ in range(n)]
            for t in range(len(st.basis)):
                if not np.any(st.K[j, t]):
                    continue
                for a in range(n):
                    for b in range(a, n):
                        if st.K[j, t, a, b] != 0:
                            mat[a][b] = mat[a][b] + vrow[t] * Kb[j][t][a][b]
            Bj.append(mat)
        out.append(Bj)
    return out


def _verify_arb_impl(lv, leaves_lo, leaves_hi, mu_min, mu_max, phis_all):
    st = lv.st
    n, J = st.n, st.exponents.shape[0]
    _, _, qlo_d, qhi_d = lv.split_cols(leaves_lo, leaves_hi)
    if lv.d == 0:
        B_glob = _arb_B(st, _trig_vertices_arb(st, lv.N, np.full(st.n, _Q_ROOT[0]),
                                               np.full(st.n, _Q_ROOT[1])))
    else:
        qlo, qhi = lv.q_boxes(qlo_d, qhi_d)
    nz = [j for j in range(J) if np.any(st.K[j])]
    mu_lo, mu_hi = arb(float(mu_min)), arb(float(mu_max))
    count = 0
    for l in range(len(leaves_lo)):
        Bv = B_glob if lv.d == 0 else _arb_B(st, _trig_vertices_arb(st, lv.N, qlo[l], qhi[l]))
        for phi in phis_all[l]:
            for Bj in Bv:
                A = [[arb(0)] * n for _ in range(n)]
                for a in range(n):
                    for b in range(a, n):
                        s = arb(0)
                        for j in nz:
                            s += phi[j] * Bj[j][a][b]
                        A[a][b] = s
                        A[b][a] = s
                lower = [[A[a][b] - (mu_lo if a == b else 0) for b in range(n)] for a in range(n)]
                upper = [[(mu_hi if a == b else 0) - A[a][b] for b in range(n)] for a in range(n)]
                count += 1
                if not ball_positive_definite(lower, n):
                    return False, count, f"M - mu_min I not shown positive definite on leaf {l}"
                if not ball_positive_definite(upper, n):
                    return False, count, f"mu_max I - M not shown positive definite on leaf {l}"
    return True, count, ""




# ==============================================================================================
# The vertex SDP (cross-check of method="eig") and the Clarabel call shared with rctc.lmi
# ==============================================================================================
def _solver_stats(prob) -> dict:
    s = prob.solver_stats
    return {"solver": "CLARABEL", "status": prob.status,
            "solve_time_s": None if s is None or s.solve_time is None else float(s.solve_time),
            "iterations": None if s is None else s.num_iters,
            "value": None if prob.value is None else float(prob.value)}


def solve_clarabel(prob) -> dict:
    import cvxpy as cp  # local: importing cvxpy costs 1-3 s, only the SDP paths need it
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:          # solver crashed: report as inaccurate, not a pass
        return {"solver": "CLARABEL", "status": "solver_error", "error": str(exc),
                "solve_time_s": None, "iterations": None, "value": None}
    return _solver_stats(prob)


def solve_vertex_eigen_sdp(mats) -> dict:
    """SDP bounds ``t_min I <= V_i <= t_max I`` for a finite set of symmetric matrices (Clarabel).

    ``max t s.t. V_i - t I >= 0`` and ``min s s.t. s I - V_i >= 0``; both have the closed-form
    optimum ``min lambda_min(V_i)`` / ``max lambda_max(V_i)`` (used as cross-check).

    Returns
    -------
    dict with ``status`` ("optimal" only if both SDPs are optimal), ``t_min``, ``t_max``,
    ``solver_stats``.
    """
    import cvxpy as cp  # local: importing cvxpy costs 1-3 s, only the SDP paths need it
    mats = np.asarray(mats, dtype=float)
    n = mats.shape[-1]
    I = np.eye(n)
    t, s = cp.Variable(), cp.Variable()
    p1 = cp.Problem(cp.Maximize(t), [cp.Constant(0.5 * (V + V.T)) - t * I >> 0 for V in mats])
    p2 = cp.Problem(cp.Minimize(s), [s * I - cp.Constant(0.5 * (V + V.T)) >> 0 for V in mats])
    s1, s2 = solve_clarabel(p1), solve_clarabel(p2)
    ok = s1["status"] == "optimal" and s2["status"] == "optimal"
    return {"status": "optimal" if ok else f"{s1['status']}/{s2['status']}",
            "t_min": float(t.value) if t.value is not None else float("nan"),
            "t_max": float(s.value) if s.value is not None else float("nan"),
            "solver_stats": {"lower": s1, "upper": s2, "n_lmis": int(2 * len(mats)),
                             "status": "optimal" if ok else f"{s1['status']}/{s2['status']}"}}


# ==============================================================================================
# Inertia bounds over the configuration tube, closed as a fixed point (issue 12)
# ==============================================================================================
#: default trajectory pieces of the tube's joint boxes (:func:`tube_q_boxes`)
DEFAULT_TUBE_PIECES = 64
#: default relative gap of the tube inertia bounds (only ``mu_min > 0`` and the tube need them;
#: on UR5 a 0.05 target exhausts 4000 cells for a 16 % gap, 0.2 takes 70 cells for 20 %: the COM
#: coordinates are split and their quadratic Taylor remainder dominates)
DEFAULT_TUBE_REL_GAP = 0.2
#: relative enlargement of the q-region over the tube it must contain
TUBE_REGION_MARGIN = 0.25
#: region enlargements tried before the closure gives up
TUBE_REGION_ROUNDS = 3


@dataclass(frozen=True, eq=False)
class TubeInertia:
    """Certified inertia bounds over a q-region that contains the error tube they imply.

    Attributes
    ----------
    true, nominal : InertiaBoundsResult
        ``mu_min I <= M(q, theta) <= mu_max I`` for the true ``M`` (theta in the box) and the
        nominal ``M0``, for every ``q`` of the region.
    region : dict or None
        ``None``: the bounds hold for all ``q`` (planar) / the joint ranges (URDF): the historical
        domain.  Else ``{"kind": "tube", "E_q": [rad per joint], "pieces": int, "margin": float,
        "rounds": int, "closed": bool, "e_tube": [rad per joint] or None}``: the bounds hold for
        ``q`` in the union of :func:`tube_q_boxes` ``(trajectory, E_q, pieces)``, which contains
        ``{q_d(t) + e : t in t_range, |e_i| <= E_q_i}``; ``e_tube`` is the error tube the certified
        ``mu`` imply, and ``closed`` says ``e_tube_i <= E_q_i`` on every joint.
    work : dict
        Work units used: ``{"rounds", "cells_evaluated"}`` (inertia-bound cells, both matrices).
    """

    true: InertiaBoundsResult
    nominal: InertiaBoundsResult
    region: dict | None
    work: dict


def _guess_mu(problem, n_samples: int = 256) -> tuple[float, float]:
    """Sampled extreme eigenvalues of ``M`` on the desired trajectory x the box (seeded, float):
    ``(max of sampled lambda_min, min of ...)`` -- only the *first guess* of the region (a sampled
    ratio is a lower bound of the certified one; the closure check decides)."""
    rng = np.random.default_rng(0)
    t0, t1 = (float(x) for x in problem.trajectory.t_range)
    q = problem.trajectory.q_d(rng.uniform(t0, t1, n_samples))
    box = problem.box
    th = box.full(box.sample(rng, n_samples)) if box.n_uncertain else \
        np.broadcast_to(box.nominal_theta, (n_samples, len(box.names)))
    ev = np.linalg.eigvalsh(problem.manipulator.M(q, th))
    return float(ev[:, 0].min()), float(ev[:, -1].max())


def tube_inertia_bounds(problem, tube_of, *, work_budget: int = DEFAULT_INERTIA_WORK,
                        pieces: int = DEFAULT_TUBE_PIECES, rel_gap: float = DEFAULT_TUBE_REL_GAP,
                        margin: float = TUBE_REGION_MARGIN,
                        max_rounds: int = TUBE_REGION_ROUNDS) -> TubeInertia:
    """Certified ``mu`` of ``M`` and ``M0`` over a q-region ``R(E_q)`` that contains the error tube
    those ``mu`` imply: the sound fixed point of "the tube needs ``mu``, ``mu`` needs the tube".

    Argument.  The tube is ``|e_i| <= E_i(mu)`` with ``E = tube_of((mu_min, mu_max))`` (the bound
    engine's :func:`rctc.bound.engine.compute_tube`: ``||S(t)|| <= sqrt(mu_max/mu_min) ||S(0)||``
    while ``V = S^T M S / 2`` does not grow, inflated by ``(1 + eps)``).  If ``mu`` hold for every
    ``q`` in ``R(E_q) ⊇ {q_d(t) + e : |e_i| <= E_q_i}`` and ``E(mu) <= E_q`` componentwise, a solution
    that left the tube would, up to its first exit time, stay in ``R(E_q)`` where the ``mu`` hold,
    so ``V`` is non-increasing there and ``|e_i| <= E_i / (1 + eps) < E_q_i``: it cannot exit.
    So the bounds over ``R(E_q)`` are as good as bounds over all ``q`` for every later step that
    only evaluates along the tube (the rho bound, the decay rate).  A step that needs a larger tube
    (the boundary-layer controller's) must check that its tube lies in ``R(E_q)`` too.

    Iteration (deterministic; at most ``max_rounds`` rounds of two inertia computations of at most
    ``work_budget`` cells each): ``E_q = (1 + margin) E(mu_guess)`` with sampled ``mu_guess``
    (:func:`_guess_mu`); certify ``mu`` over ``tube_q_boxes(trajectory, E_q, pieces)``; accept if
    ``E(mu) <= E_q`` on every joint; else ``E_q <- (1 + margin) max(E(mu), E_q)`` and retry.  A result
    that is not certified stops the iteration (``region["closed"] = False``: the statuses say why).
    With uncertain COMs (split coordinates of the direct method) the true ``M`` of a URDF arm is
    bounded by :func:`dominance_inertia_bounds` first (tighter and cheaper on UR5 and Panda), by
    the direct polynomial method when that does not apply or is not certified; without, the
    direct method first (tighter when every parameter is affine: arm3) and dominance only when it
    is not certified.  ``M0`` always by the direct method.

    Parameters
    ----------
    problem : Problem
    tube_of : callable
        ``tube_of((mu_min, mu_max)) -> (n,)`` tube half-widths ``E`` [rad] (e.g.
        ``lambda mu: compute_tube(problem, mu).e_max``); it must be the tube the later steps use.
    work_budget : int
        Cells per inertia computation (:func:`rctc.bound.inertia_program.program_inertia_bounds`).
    pieces : int
        Trajectory pieces of the region's joint boxes.
    rel_gap : float
        Target relative gap of the inertia bounds.
    margin : float
        Relative enlargement of the region over the tube (> 0).
    max_rounds : int

    Returns
    -------
    TubeInertia
        ``region["closed"]`` is True only when both results are certified and the tube lies in the
        region; otherwise the results must not be used with that region (the caller falls back).
    """
    from rctc.bound.inertia_program import tube_q_boxes
    if not (isinstance(margin, (int, float)) and not isinstance(margin, bool) and 0 < margin <= 10):
        raise InputError("inertia.margin", "a number in (0, 10]", margin)
    if isinstance(max_rounds, bool) or not isinstance(max_rounds, (int, np.integer)) or max_rounds < 1:
        raise InputError("inertia.max_rounds", "a positive integer", max_rounds)
    n = problem.n

    def tube(mu) -> np.ndarray:
        E = np.asarray(tube_of(mu), dtype=float).reshape(-1)
        if E.shape != (n,) or not np.all(np.isfinite(E)) or np.any(E < 0):
            raise NumericalError(f"tube_inertia_bounds: tube half-widths {E!r} are not {n} finite "
                                 "non-negative numbers")
        return E

    E_q = (1.0 + margin) * tube(_guess_mu(problem))
    box = problem.box
    coms = any(re.fullmatch(r"c\d+[xyz]", nm) for nm in set(box.uncertain_names) | set(box.ties))
    cells, rounds = 0, 0
    true = nom = None
    e_tube, closed = None, False
    for r in range(int(max_rounds)):
        if r:                        # the previous tube left E_q: enlarge (the results hold on E_q)
            E_q = (1.0 + margin) * np.maximum(e_tube, E_q)
        rounds += 1
        boxes = tube_q_boxes(problem.trajectory, E_q, pieces=pieces)
        kw = {"q_boxes": boxes, "work_budget": work_budget, "rel_gap": rel_gap}
        # uncertain COMs (split coordinates of the direct method): body dominance first
        true = dominance_inertia_bounds(problem, boxes, work_budget=work_budget, rel_gap=rel_gap) \
            if coms else None
        if true is None or not true.certified:
            true = inertia_bounds(problem.manipulator, problem.box, **kw)
            if not true.certified and not coms:
                dom = dominance_inertia_bounds(problem, boxes, (true.witness_min, true.witness_max),
                                               work_budget=work_budget, rel_gap=rel_gap)
                true = dom if dom is not None and dom.certified else true
        nom = inertia_bounds(problem.manipulator, problem.box, nominal_only=True, **kw)
        cells += int(true.solver_stats.get("cells_evaluated", 0)) + \
            int(nom.solver_stats.get("cells_evaluated", 0))
        if not (true.certified and nom.certified):
            e_tube = None
            break
        e_tube = tube((float(true.mu_min), float(true.mu_max)))
        if np.all(e_tube <= E_q):
            closed = True
            break
    region = {"kind": "tube", "E_q": [float(x) for x in E_q], "pieces": int(pieces),
              "margin": float(margin), "rounds": rounds, "closed": bool(closed),
              "e_tube": None if e_tube is None else [float(x) for x in e_tube]}
    return TubeInertia(true, nom, region, {"rounds": rounds, "cells_evaluated": cells})


# ----------------------------------------------------------------------------------------------
# Body dominance: M(q, theta_L) <= M(q, theta) <= M(q, theta_U) for URDF arms (issue 12)
# ----------------------------------------------------------------------------------------------
_COMP6 = ("xx", "xy", "xz", "yy", "yz", "zz")


def _spatial6(m, c, Ic):
    """6x6 spatial inertia ``[[m I, [h]x^T], [[h]x, Ibar]]`` (``h = m c``, ``Ibar = Ic + m [c]x^T
    [c]x``; nested lists, any scalars) of a body with mass ``m``, COM ``c`` and rotational inertia
    ``Ic`` about the COM, in the body frame (:func:`rctc.model.spatial.inertia_from_com`): its
    kinetic energy is ``1/2 V^T I V`` at the spatial velocity ``V = (v_origin, omega)``."""
    from rctc.model.spatial import inertia_from_com
    b = inertia_from_com(m, c, Ic)
    hx, hy, hz = b.h
    xx, xy, xz, yy, yz, zz = b.Ibar
    S = [[0, -hz, hy], [hz, 0, -hx], [-hy, hx, 0]]
    z = b.m * 0
    top = [[b.m if i == j else z for j in range(3)] + [S[j][i] for j in range(3)] for i in range(3)]
    Ib = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
    return top + [[S[i][j] for j in range(3)] + [Ib[i][j] for j in range(3)] for i in range(3)]


def _body_ranges(box, i: int):
    """Body ``i``'s parameters over the box: ``(m (lo, hi), [c_a (lo, hi)], (unit tensor,
    (lo, hi)) or None)`` with ``I_c = s * unit`` (``s`` one uncertain source, every component tied
    to it) -- or ``None`` when the box moves them otherwise (the dominance does not apply)."""
    names, nom = box.names, box.nominal

    def rng(nm):
        if nm in box.uncertain_names:
            j = box.uncertain_names.index(nm)
            return float(box.lo[j]), float(box.hi[j])
        if nm in box.ties:
            return None
        v = float(nom[names.index(nm)])
        return v, v

    m = rng(f"m{i}")
    c = [rng(f"c{i}{a}") for a in "xyz"]
    if m is None or any(x is None for x in c):
        return None
    comps = [f"I{i}{k}" for k in _COMP6]
    moved = [nm for nm in comps if nm in box.uncertain_names or nm in box.ties]
    if not moved:
        return m, c, ([float(nom[names.index(nm)]) for nm in comps], (1.0, 1.0))
    srcs = {box.ties[nm][0] if nm in box.ties else nm for nm in moved}
    if len(srcs) != 1 or len(moved) != 6 and any(float(nom[names.index(nm)]) != 0
                                                 for nm in comps if nm not in moved):
        return None
    src = srcs.pop()
    if src not in comps or src not in box.uncertain_names:
        return None
    unit = [box.ties[nm][1] if nm in box.ties else (1.0 if nm == src else 0.0) for nm in comps]
    return m, c, (unit, rng(src))


def _dominance_factor(body, lower: bool, tie) -> tuple[float | None, int]:
    """``f`` with ``I(theta) - I(scaled(theta0, f)) >= 0`` for every theta of the box (``lower``;
    else ``I(scaled(theta0, f)) - I(theta) >= 0``), and the vertex matrices checked.

    ``I(m, c, s) = m u(c) u(c)^T + diag(0, s unit)`` with ``u(c) = [I3; [c]x]``.  It increases with
    the mass (``dI/dm = u u^T``) and the inertia scale ``s`` (``dI/ds = diag(0, unit)``, ``unit``
    shown PSD in arb), so they sit at their lower (upper) end.  With ``c = c0 + t`` (``c0`` the COM
    box centre), ``u = u0 + Delta``, ``Delta = [0; [t]x]`` and ``Delta Delta^T = diag(0, |t|^2 I -
    t t^T)``, which lies between ``0`` and ``diag(0, r^2 I)``, ``r^2 = sum_a max t_a^2``:

        I >= m (u0 u0^T + u0 Delta^T + Delta u0^T) + diag(0, s unit) =: A(t)   (lower),
        I <= A(t) + m r^2 diag(0, I)                                            (upper),

    affine in ``t``, so (``lambda_min`` concave, PD cone convex) ``A(t) - T`` is PD on the COM box
    iff at its 8 corners: each shown by interval LDL^T of ``W^T (A(t_v) - T) W`` (``W`` the float
    whitening of ``I(theta0)``, :func:`ball_positive_definite`).  ``f`` is 1 - 1e-6 times the
    smallest generalised eigenvalue at the corners.  Returns ``(f or None, matrices checked)``."""
    i, (mr, cr, (unit, sr)), nom = body
    ua = [[arb(unit[0]), arb(unit[1]), arb(unit[2])], [arb(unit[1]), arb(unit[3]), arb(unit[4])],
          [arb(unit[2]), arb(unit[4]), arb(unit[5])]]
    if sr[1] > sr[0] and not ball_positive_definite([[u * tie for u in row] for row in ua], 3):
        return None, 0
    m_e, s_e = (mr[0], sr[0]) if lower else (mr[1], sr[1])
    if not m_e > 0 or not s_e >= 0:
        return None, 0
    I0 = np.array(_spatial6(*nom), dtype=float)
    lam0, V0 = np.linalg.eigh(I0)
    if not lam0[0] > 0:
        return None, 0
    W = V0 / np.sqrt(lam0)
    Wa = [[arb(float(x)) for x in row] for row in W]
    c0 = [0.5 * (a_ + b_) for a_, b_ in cr]
    ca = [arb(x) for x in c0]
    ma = arb(m_e)
    r2 = sum((max(abs(arb(a_) - arb(x)), abs(arb(b_) - arb(x))) ** 2
              for (a_, b_), x in zip(cr, c0, strict=True)), arb(0))
    Ic = [[ua[r][c_] * arb(s_e) * tie for c_ in range(3)] for r in range(3)]

    def skew(v):
        return [[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]

    def A_of(t):
        """``A(t)`` (+ ``m r^2 diag(0, I)`` for the upper side) in arb, ``t`` exact floats."""
        I3 = [[arb(1) if r == c_ else arb(0) for c_ in range(3)] for r in range(3)]
        u0 = I3 + skew(ca)                                 # 6 x 3
        dl = [[arb(0)] * 3 for _ in range(3)] + skew([arb(x) for x in t])
        out = []
        for r in range(6):
            row = []
            for c_ in range(6):
                v = sum((u0[r][k] * u0[c_][k] + u0[r][k] * dl[c_][k] + dl[r][k] * u0[c_][k]
                         for k in range(3)), arb(0)) * ma
                if r >= 3 and c_ >= 3:
                    v = v + Ic[r - 3][c_ - 3] + (ma * r2 if (not lower and r == c_) else 0)
                row.append(v)
            out.append(row)
        return out

    corners = [[(b_ if (v >> k) & 1 else a_) - x for k, ((a_, b_), x) in enumerate(zip(cr, c0, strict=True))]
               for v in range(8)]
    mats = [A_of(t) for t in corners]
    gen = []
    for Am in mats:
        Af = np.array([[float(x.mid()) for x in row] for row in Am])
        ev = np.linalg.eigvalsh(W.T @ (0.5 * (Af + Af.T)) @ W)
        gen.append(ev[0] if lower else ev[-1])
    f = min(gen) * (1 - 1e-6) if lower else max(gen) * (1 + 1e-6)
    if not f > 0:
        return None, 0
    tgt = _scaled(nom, f)
    Ta = _spatial6(arb(tgt[0]), [arb(y) for y in tgt[1]], [arb(y) for y in tgt[2]])
    sgn = 1 if lower else -1
    for Am in mats:
        D = [[sgn * (Am[r][c_] - Ta[r][c_]) for c_ in range(6)] for r in range(6)]
        if not ball_positive_definite(_matmul_arb(_matmul_arb(_transpose_arb(Wa), D), Wa), 6):
            return None, len(mats)
    return float(f), len(mats)


def _matmul_arb(X, Y):
    from flint import arb_mat
    P = arb_mat(X) * arb_mat(Y)
    return [[P[a, b] for b in range(P.ncols())] for a in range(P.nrows())]


def _transpose_arb(X):
    return [list(r) for r in zip(*X, strict=True)]


def _scaled(nominal, f: float):
    """Body parameters with mass and COM-frame inertia scaled by ``f`` (floats, as stored in
    ``theta_L`` / ``theta_U``; the proofs use exactly these values)."""
    m, c, Ic = nominal
    return float(f * m), list(c), [float(f * x) for x in Ic]


def _iv(a: float, b: float):
    return arb(a) if a == b else arb(a).union(arb(b))


def _sampled_witnesses(problem, q_boxes, extra_q, n_q: int = 64, n_theta: int = 64):
    """Attained extreme eigenvalues of the true ``M`` at real points of (joint boxes x box):
    ``extra_q`` and seeded points of the boxes, times the box's mass/inertia-low and -high corners
    and seeded samples (float; witnesses, i.e. lower/upper evidence, never bounds)."""
    box, arm = problem.box, problem.manipulator
    rng = np.random.default_rng(0)
    qs = [np.asarray(q, dtype=float) for q in extra_q]
    for k in rng.integers(0, len(q_boxes), n_q):
        lo, hi = (np.asarray(x, dtype=float) for x in q_boxes[int(k)])
        qs.append(rng.uniform(lo, hi))
    xs = [box.lo.copy(), box.hi.copy()] + list(box.sample(rng, n_theta))
    Q = np.repeat(np.array(qs), len(xs), axis=0)
    X = np.tile(np.array(xs), (len(qs), 1))
    TH = box.full(X)
    ev = np.linalg.eigvalsh(arm.M(Q, TH))
    i, j = int(ev[:, 0].argmin()), int(ev[:, -1].argmax())

    def wit(k, v):
        return {"value": float(v), "q": [float(x) for x in Q[k]],
                "theta": {nm: float(t) for nm, t in zip(box.names, TH[k], strict=True)}}

    return wit(i, ev[i, 0]), wit(j, ev[j, -1])


def dominance_inertia_bounds(problem, q_boxes, witnesses=None, *,
                             work_budget: int = DEFAULT_INERTIA_WORK,
                             rel_gap: float = DEFAULT_TUBE_REL_GAP):
    """Certified ``mu`` of the true ``M`` of a URDF arm over joint boxes x the box, by dominance.

    ``M(q, theta) = sum_i J_i(q)^T I_i(theta) J_i(q)`` (the kinetic energy is the sum of the bodies'
    ``1/2 V_i^T I_i V_i``, :func:`_spatial6`; CRBA), and without uncertain kinematic offsets the
    parameters move only the spatial inertias.  If every link body has ``I_i(theta_L) <= I_i(theta)
    <= I_i(theta_U)`` on the whole box (``theta_L/U``: the nominal link with mass and COM-frame
    inertia scaled by a factor, COM kept; proved per body, :func:`_dominance_factor`) and the payload
    mass lies in ``[0, mp_hi]`` at a fixed COM (its point-mass inertia is PSD and increasing in the
    mass), then for all q ``M(q, theta_L) <= M(q, theta) <= M(q, theta_U)`` (payload 0 / ``mp_hi``),
    and the two fixed-parameter matrices are bounded over ``q_boxes`` by
    :func:`program_inertia_bounds` with no split parameter coordinate (split COM coordinates make
    the direct method slow or, on Panda, inconclusive).  Cost: per body a bisection of its <= 3 COM
    coordinates, then two nominal-type runs: polynomial.

    ``witnesses``: ``(witness_min, witness_max)``, attained points of the domain (default:
    :func:`_sampled_witnesses` at the fixed-parameter runs' witness configurations); they become
    the result's witnesses and must lie inside the bounds.  Returns ``None`` when the
    structure does not apply or a factor is not proved; else an :class:`InertiaBoundsResult`
    (``solver_stats["method"] == "program+dominance"``).
    """
    t0 = time.perf_counter()
    arm, box = problem.manipulator, problem.box
    model = arm.model
    if model.source != "urdf" or not hasattr(arm, "chain"):
        return None
    names = box.names
    moved = set(box.uncertain_names) | set(box.ties)
    # only spatial inertias (m, c, I), the payload mass and what M does not depend on (friction, g)
    if not all(re.fullmatch(r"(m|c|I|v|p)\d+(x|y|z|xx|xy|xz|yy|yz|zz)?|mp|g", nm) for nm in moved):
        return None
    tie = arb(1, 2.0 ** -52)
    thL = np.array(box.nominal, dtype=float)
    thU = thL.copy()
    if "mp" in names:
        k = names.index("mp")
        lo_, hi_ = (thL[k], thL[k])
        if "mp" in box.uncertain_names:
            j = box.uncertain_names.index("mp")
            lo_, hi_ = float(box.lo[j]), float(box.hi[j])
        if lo_ < 0:
            return None
        thL[k], thU[k] = 0.0, hi_
    cells, factors = 0, []
    for i in range(1, arm.n + 1):
        rg = _body_ranges(box, i)
        if rg is None:
            return None
        nom = (float(box.nominal[names.index(f"m{i}")]),
               [float(box.nominal[names.index(f"c{i}{a}")]) for a in "xyz"],
               [float(box.nominal[names.index(f"I{i}{k}")]) for k in _COMP6])
        fl_, c1 = _dominance_factor((i, rg, nom), True, tie)
        fu_, c2 = _dominance_factor((i, rg, nom), False, tie)
        cells += c1 + c2
        if fl_ is None or fu_ is None:
            return None
        factors.append((fl_, fu_))
        for th, f in ((thL, fl_), (thU, fu_)):
            m_, _c, Ic = _scaled(nom, f)
            th[names.index(f"m{i}")] = m_
            for k, v in zip(_COMP6, Ic, strict=True):
                th[names.index(f"I{i}{k}")] = v
    kw = {"rel_gap": rel_gap, "work_budget": work_budget, "q_boxes": q_boxes}
    rl = program_inertia_bounds(model.with_theta0(thL), None, **kw)
    ru = program_inertia_bounds(model.with_theta0(thU), None, **kw)
    wmin, wmax = witnesses if witnesses is not None else _sampled_witnesses(
        problem, q_boxes, [rl.witness_min["q"], ru.witness_max["q"]])
    ok = rl.certified and ru.certified and rl.mu_min > 0
    mu_lo, mu_hi = float(rl.mu_min), float(ru.mu_max)
    if ok and not (mu_lo <= wmin["value"] and wmax["value"] <= mu_hi):
        raise NumericalError("dominance inertia bounds: an attained eigenvalue lies outside "
                             f"[{mu_lo!r}, {mu_hi!r}]; please report")
    if ok:
        status = "certified"
        msg = (f"M over the box: {mu_lo:.6g} I <= M <= {mu_hi:.6g} I for all q in {len(q_boxes)} "
               "joint boxes and all parameters in the box (body dominance I_i(theta_L) <= I_i(theta) "
               "<= I_i(theta_U), then the polynomial method at theta_L and theta_U)")
    else:
        status = "inconclusive" if {rl.status, ru.status} <= {"certified", "inconclusive"} else "inaccurate"
        msg = f"M over the box: dominance bounds not certified ({rl.status} / {ru.status})"
    gap_min = (wmin["value"] - mu_lo) / abs(wmin["value"]) if wmin["value"] else math.inf
    gap_max = (mu_hi - wmax["value"]) / abs(wmax["value"]) if wmax["value"] else math.inf
    stats = {"method": "program+dominance",
             "solver": "body dominance (arb interval LDL^T) + polynomial method at theta_L, theta_U",
             "dominance_factors": [[float(a), float(b)] for a, b in factors],
             "dominance_cells": int(cells),
             "cells_evaluated": int(rl.solver_stats["cells_evaluated"] + ru.solver_stats["cells_evaluated"]),
             "leaves": int(rl.solver_stats["leaves"] + ru.solver_stats["leaves"]),
             "budget_exhausted": bool(rl.solver_stats["budget_exhausted"]
                                      or ru.solver_stats["budget_exhausted"]),
             "work_budget": int(work_budget), "verified": bool(ok),
             "time_total_s": round(time.perf_counter() - t0, 4)}
    margins = {"safety_rel": rl.margins.get("safety_rel"), "gap_min": float(gap_min),
               "gap_max": float(gap_max)}
    return InertiaBoundsResult(status, msg, mu_lo, mu_hi, margins, stats, dict(wmin), dict(wmax), False)
