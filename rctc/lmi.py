"""Certified inertia bounds and LMI checks (CVXPY + Clarabel), every answer re-verified.

Units: SI (kg m^2 for inertia eigenvalues, 1/s for rates, s for times).

What is exact and what is an outer approximation
------------------------------------------------
For a planar revolute chain the inertia matrix is

    M(q, theta) = sum_j phi_j(theta) * (K_j0 + sum_t b_t(q) K_jt)

with ``phi_j`` monomials in the physical parameters (``m2*l1*lc2``, ``m1*lc1**2``, ...; these are
the base parameters used here) and ``b_t`` the cosines/sines of angle sums of the relative joint
angles.  :func:`inertia_bounds` uses that structure:

* the parameter box is split into leaves; on each leaf every ``phi_j`` is enclosed in an interval
  (exact interval products of the leaf's full-parameter intervals, ties applied);
* every (cos, sin) pair of one angle argument lies on the unit circle, which is enclosed by a
  regular polygon circumscribing it (when only the cosine or only the sine appears, by ``[-1, 1]``,
  which is exact);
* ``lambda_max`` is convex and ``lambda_min`` concave in the matrix, and ``M`` is affine in ``phi``
  for fixed ``b`` and affine in ``b`` for fixed ``phi``, so the extreme eigenvalues over
  (phi-box x polygon) are attained at vertex pairs.  At a vertex the matrix is fixed, so the SDP
  ``max t s.t. V_i - t I >= 0`` has the closed-form optimum ``min_i lambda_min(V_i)``: the default
  ``method="eig"`` computes it directly (exact and cheap); ``method="sdp"`` solves the SDP with
  Clarabel instead (a cross-check).
* the leaves are refined (branch and bound) until the certified bound is within ``rel_gap`` of an
  *attained* value (a witness: a real configuration and parameter vector of the box).

Every candidate bound is then **re-verified outside the solver** in Arb ball arithmetic
(python-flint): each vertex matrix is rebuilt in ball arithmetic from the exact leaf endpoints and the
polygon vertices, and ``V - mu_min I`` and ``mu_max I - V`` are shown positive definite by Sylvester's
criterion (all leading principal minors certainly > 0), with a relative safety margin.  A failed
re-check or a non-optimal solver status gives ``"inaccurate"``; a certified ``mu_min <= 0`` gives
``"not_certified"``.  Never a pass without the re-check.

Conservatism: the leaf enclosure of the monomials ignores their correlation inside a leaf (it
vanishes as leaves shrink); circles of different angle arguments (``q2``, ``q3``, ``q2+q3`` for
n >= 3) are treated as independent (sound, can be conservative for n >= 3; exact for n = 2).

References
----------
Ahmed, Mary, Jasim, eqs. (18), (31)-(34): ``V = S^T M S / 2`` and the decay estimate need
``mu_min(M0)`` and ``mu_max(M)``; Section 5 / eq. (37): the 2-link arm.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .errors import InputError, NumericalError

__all__ = [
    "InertiaBoundsResult", "inertia_bounds",
    "LMIResult", "certify_psd", "lyapunov_lmi", "solve_vertex_eigen_sdp",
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


_STRUCTURES: dict = {}


def _inertia_structure(manipulator) -> _InertiaStructure:
    sd = manipulator.symbolic
    key = id(sd)
    hit = _STRUCTURES.get(key)
    if hit is not None and hit[0] is sd:
        return hit[1]
    from sympy.simplify.fu import TR8

    n = sd.n
    qset = set(sd.q)
    theta = list(sd.theta)
    tindex = {s: i for i, s in enumerate(theta)}
    monos: dict = {}            # exponent tuple -> j
    basis: dict = {"1": 0}      # label -> t
    circle_of: dict = {}        # arg string -> [cos idx, sin idx]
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
    mono_str = tuple(str(sp.Mul(*[s ** int(e) for s, e in zip(theta, row) if e])) for row in exps)
    Kx_t = tuple(tuple(tuple(tuple(row) for row in mat) for mat in tt) for tt in Kx)
    st = _InertiaStructure(n, exps, K, Kx_t, tuple(basis.keys()),
                           tuple((arg, ci, si) for arg, (ci, si) in circle_of.items()), mono_str)
    _self_check_structure(manipulator, st)
    _STRUCTURES[key] = (sd, st)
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
    env = {f"q{i + 1}": q[..., i] for i in range(st.n)}
    out = [np.ones(q.shape[:-1])]
    for lab in st.basis[1:]:
        kind, arg = lab[:3], lab[4:-1]
        ang = eval(arg, {"__builtins__": {}}, env)   # arg is a sum of q symbols (from SymPy)
        out.append(np.cos(ang) if kind == "cos" else np.sin(ang))
    return np.stack(out, -1)


def _eval_decomposition(st, q, theta) -> np.ndarray:
    phi = np.prod(theta[..., None, :] ** st.exponents, axis=-1)          # (..., J)
    b = _basis_values(st, q)                                              # (..., T)
    return np.einsum("...j,...t,jtab->...ab", phi, b, st.K)


# ==============================================================================================
# Interval helpers (float path and Arb path use the same exact endpoint rules)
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


def _imul_float(alo, ahi, blo, bhi):
    p = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
    return p.min(0), p.max(0)


def _monomial_intervals_float(exps, tlo, thi):
    """Interval of each monomial, ``tlo/thi`` ``(L, p)`` -> ``(L, J)`` lo, hi."""
    L, J = tlo.shape[0], exps.shape[0]
    lo, hi = np.ones((L, J)), np.ones((L, J))
    for j in range(J):
        for i, e in enumerate(exps[j]):
            for _ in range(int(e)):
                lo[:, j], hi[:, j] = _imul_float(lo[:, j], hi[:, j], tlo[:, i], thi[:, i])
    return lo, hi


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


def _monomial_intervals_arb(exps, tlo_row, thi_row):
    """Rigorous monomial intervals for one leaf: list of (lo arb, hi arb), exact endpoints rules."""
    from flint import arb
    out = []
    for j in range(exps.shape[0]):
        lo, hi = arb(1), arb(1)
        for i, e in enumerate(exps[j]):
            for _ in range(int(e)):
                a, b = arb(float(tlo_row[i])), arb(float(thi_row[i]))
                prods = [lo * a, lo * b, hi * a, hi * b]
                lo, hi = _arb_min(prods), _arb_max(prods)
        out.append((lo, hi))
    return out


# ==============================================================================================
# Trig vertex sets
# ==============================================================================================
def _polygon_sides(rel_gap: float) -> int:
    """Sides N of the circumscribed polygon with radius overshoot 1/cos(pi/N) - 1 <= rel_gap/4."""
    target = 1.0 / (1.0 + max(rel_gap, 1e-6) / 4.0)
    return max(8, int(math.ceil(math.pi / math.acos(target))))


def _trig_vertices(st: _InertiaStructure, n_sides: int):
    """Vertices of the outer polytope of the trig basis: float ``(V, T)`` and Arb rows."""
    from flint import arb
    T = len(st.basis)
    per_circle = []
    for arg, ci, si in st.circles:
        if ci is not None and si is not None:
            R = 1.0 / math.cos(math.pi / n_sides)
            Rb = 1 / (arb.pi() / n_sides).cos()
            pts = []
            for k in range(n_sides):
                ang = 2 * math.pi * k / n_sides
                angb = 2 * arb.pi() * k / n_sides
                pts.append((((ci, R * math.cos(ang)), (si, R * math.sin(ang))),
                            ((ci, Rb * angb.cos()), (si, Rb * angb.sin()))))
        else:
            idx = ci if ci is not None else si
            pts = [(((idx, s),), ((idx, arb(s)),)) for s in (-1.0, 1.0)]
        per_circle.append(pts)
    fl, ab = [], []
    for combo in itertools.product(*per_circle) if per_circle else [()]:
        row = np.zeros(T)
        row[0] = 1.0
        rowb = [arb(0)] * T
        rowb[0] = arb(1)
        for fpart, bpart in combo:
            for idx, val in fpart:
                row[idx] = val
            for idx, val in bpart:
                rowb[idx] = val
        fl.append(row)
        ab.append(rowb)
    return np.array(fl), ab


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
@dataclass(frozen=True, eq=False)
class InertiaBoundsResult:
    """Certified ``mu_min I <= M(q, theta) <= mu_max I`` for all q and all theta in the box.

    Attributes
    ----------
    status : str
        ``"certified"`` (bounds re-verified in ball arithmetic and ``mu_min > 0``),
        ``"not_certified"`` (re-verified but ``mu_min <= 0``) or ``"inaccurate"`` (solver not
        optimal or the re-check failed; the numbers must not be used).
    message : str
    mu_min, mu_max : float
        Certified bounds [kg m^2].
    margins : dict
        ``safety_rel`` (relative safety margin of the re-check), ``min_vertex_margin_min`` /
        ``min_vertex_margin_max`` (smallest float ``lambda_min(V) - mu_min`` / ``mu_max - lambda_max(V)``
        over the checked vertices), ``gap_min`` / ``gap_max`` (relative distance of the certified
        bound from the attained witness value: the conservatism).
    solver_stats : dict
        Method, leaves, vertices checked, times.
    witness_min, witness_max : dict
        Attained extreme eigenvalues: ``{"value", "q", "theta": {name: value}}``.
    nominal_only : bool
    """

    status: str
    message: str
    mu_min: float
    mu_max: float
    margins: dict
    solver_stats: dict
    witness_min: dict = field(default_factory=dict)
    witness_max: dict = field(default_factory=dict)
    nominal_only: bool = False

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message, "mu_min": self.mu_min,
                "mu_max": self.mu_max, "margins": dict(self.margins),
                "solver_stats": dict(self.solver_stats), "witness_min": dict(self.witness_min),
                "witness_max": dict(self.witness_max), "nominal_only": self.nominal_only}


# ==============================================================================================
# Inertia bounds
# ==============================================================================================
class _Leaves:
    """Leaf boxes of the relevant uncertain parameters and their float bounds."""

    def __init__(self, st, box, rel_idx, V_float, manipulator, Q):
        self.st, self.box, self.rel = st, box, rel_idx
        self.Bv = np.einsum("vt,jtab->vjab", V_float, st.K)               # (V, J, n, n)
        self.manip, self.Q = manipulator, Q
        self._tied = np.array([nm in box.ties for nm in box.names], dtype=bool) \
            if box is not None else np.zeros(0, dtype=bool)
        self.root_lo = box.lo[rel_idx].copy() if box is not None else np.zeros(0)
        self.root_hi = box.hi[rel_idx].copy() if box is not None else np.zeros(0)

    def full_intervals(self, lo, hi):
        """Full-parameter intervals ``(L, p)`` on leaves and the full thetas of corners+centre."""
        L, r = lo.shape
        box = self.box
        if box is None or box.n_uncertain == 0:
            th = np.broadcast_to(self._theta0, (L, 1, self._theta0.size)).copy()
            return th[:, 0], th[:, 0], th
        bits = ((np.arange(2 ** r)[:, None] >> np.arange(r)[None, :]) & 1).astype(bool)
        base = np.broadcast_to(box.center, (L, 2 ** r + 1, box.n_uncertain)).copy()
        pts = np.where(bits[None], hi[:, None, :], lo[:, None, :])       # (L, 2^r, r)
        base[:, :-1, self.rel] = pts
        base[:, -1, self.rel] = 0.5 * (lo + hi)
        th = box.full(base)                                               # (L, 2^r+1, p)
        tlo = th[:, :-1].min(1)
        thi = th[:, :-1].max(1)
        tied = self._tied
        tlo[:, tied] = tlo[:, tied] - _WIDEN_REL * np.abs(tlo[:, tied])   # ties are rounded products
        thi[:, tied] = thi[:, tied] + _WIDEN_REL * np.abs(thi[:, tied])
        return tlo, thi, th

    def evaluate(self, lo, hi):
        st = self.st
        tlo, thi, th = self.full_intervals(lo, hi)
        mlo, mhi = _monomial_intervals_float(st.exponents, tlo, thi)      # (L, J)
        vary = np.flatnonzero(self._vary)
        C = 2 ** len(vary)
        bits = ((np.arange(C)[:, None] >> np.arange(len(vary))[None, :]) & 1).astype(bool)
        phi = np.broadcast_to(mlo[:, None, :], (lo.shape[0], C, mlo.shape[1])).copy()
        phi[:, :, vary] = np.where(bits[None], mhi[:, None, vary], mlo[:, None, vary])
        A = np.einsum("lcj,vjab->lcvab", phi, self.Bv)
        ev = _extreme_eigs(A)
        ub_max = ev[1].reshape(lo.shape[0], -1).max(1)
        lb_min = ev[0].reshape(lo.shape[0], -1).min(1)
        # witnesses: real thetas (corners and centre of the leaf) at real configurations
        Mw = self.manip.M(self.Q[None, None, :, :], th[:, :, None, :])    # (L, K, NQ, n, n)
        ew = _extreme_eigs(Mw)
        L, Kt, NQ = Mw.shape[:3]
        emax = ew[1].reshape(L, -1)
        emin = ew[0].reshape(L, -1)
        imax, imin = emax.argmax(1), emin.argmin(1)
        w_max = emax[np.arange(L), imax]
        w_min = emin[np.arange(L), imin]
        wit_max = [(th[l, imax[l] // NQ], self.Q[imax[l] % NQ]) for l in range(L)]
        wit_min = [(th[l, imin[l] // NQ], self.Q[imin[l] % NQ]) for l in range(L)]
        return ub_max, lb_min, w_max, w_min, wit_max, wit_min, (ev, tlo, thi)


def inertia_bounds(manipulator, box=None, *, nominal_only: bool = False, rel_gap: float = 0.005,
                   method: str = "eig", max_leaves: int = 4096, time_budget: float = 20.0,
                   max_vertex_checks: int = 100_000,
                   polygon_sides: int | None = None) -> InertiaBoundsResult:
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
    max_leaves, time_budget, max_vertex_checks : int, float, int
        Branch-and-bound budget (leaves, seconds, vertex matrices to re-verify in ball arithmetic).  On exhaustion the bounds are still certified;
        only the gap is larger (reported).
    polygon_sides : int, optional
        Sides of the polygon circumscribing each unit circle that carries both a cosine and a sine
        (default from ``rel_gap``).

    Returns
    -------
    InertiaBoundsResult

    References
    ----------
    Ahmed, Mary, Jasim, eqs. (18), (33)-(34) and (37).
    """
    t_start = time.perf_counter()
    if method not in ("eig", "sdp"):
        raise InputError("method", '"eig" or "sdp"', method)
    if not (isinstance(rel_gap, (int, float)) and 0 < rel_gap < 1):
        raise InputError("rel_gap", "a number in (0, 1)", rel_gap)
    if box is not None and tuple(box.names) != tuple(manipulator.parameter_names):
        raise InputError("box", f"a box over {list(manipulator.parameter_names)}", list(box.names))
    st = _inertia_structure(manipulator)
    n = st.n
    names = manipulator.parameter_names
    N = polygon_sides if polygon_sides is not None else _polygon_sides(rel_gap)
    if not (isinstance(N, int) and N >= 3):
        raise InputError("polygon_sides", "an integer >= 3", polygon_sides)
    V_float, V_arb = _trig_vertices(st, N)
    Q = _witness_configurations(st)

    use_box = box if (box is not None and not nominal_only) else None
    theta0 = (box.nominal_theta if box is not None else manipulator.theta).astype(float)
    # relevant uncertain dims: those that change some monomial
    rel_idx = np.zeros(0, dtype=int)
    if use_box is not None and use_box.n_uncertain:
        used = np.any(st.exponents > 0, axis=0)
        cols = []
        for i in range(use_box.n_uncertain):
            x_lo = use_box.center.copy()
            x_hi = use_box.center.copy()
            x_lo[i], x_hi[i] = use_box.lo[i], use_box.hi[i]
            d = use_box.full(np.stack([x_lo, x_hi]))
            if use_box.hi[i] > use_box.lo[i] and np.any((d[0] != d[1]) & used):
                cols.append(i)
        rel_idx = np.array(cols, dtype=int)
    lv = _Leaves(st, use_box, rel_idx, V_float, manipulator, Q)
    lv._theta0 = theta0
    # which monomials vary over the box
    if use_box is not None and len(rel_idx):
        tlo0, thi0, _ = lv.full_intervals(lv.root_lo[None], lv.root_hi[None])
    else:
        tlo0 = thi0 = theta0[None]
        lv.box = None
    mlo0, mhi0 = _monomial_intervals_float(st.exponents, tlo0, thi0)
    lv._vary = (mhi0[0] > mlo0[0])
    if int(lv._vary.sum()) > 14:
        raise NumericalError(f"inertia_bounds: {int(lv._vary.sum())} uncertain monomials "
                             "(> 14) give too many vertices; shrink the set of uncertain parameters")

    # ---------------- branch and bound over the leaves -----------------------------------------
    r = len(rel_idx)
    per_leaf = (2 ** int(lv._vary.sum())) * V_float.shape[0]
    leaves_lo = lv.root_lo[None].copy().reshape(1, r)
    leaves_hi = lv.root_hi[None].copy().reshape(1, r)
    ub_max, lb_min, w_max, w_min, wmax_pts, wmin_pts, _ = lv.evaluate(leaves_lo, leaves_hi)
    best_max = (w_max[0], wmax_pts[0])
    best_min = (w_min[0], wmin_pts[0])
    iterations, exhausted = 0, False
    width0 = np.where(lv.root_hi > lv.root_lo, lv.root_hi - lv.root_lo, 1.0)
    while r > 0:
        scale_max = abs(ub_max.max())
        scale_min = max(abs(best_min[0]), 1e-300)
        exc = np.maximum((ub_max - best_max[0]) / scale_max, (best_min[0] - lb_min) / scale_min)
        relw = ((leaves_hi - leaves_lo) / width0).max(1)
        todo = np.flatnonzero((exc > rel_gap) & (relw > 1e-4))
        if len(todo) == 0:
            break
        n_next = len(leaves_lo) + min(len(todo), 64)
        if n_next > max_leaves or n_next * per_leaf > max_vertex_checks or \
                time.perf_counter() - t_start > time_budget:
            exhausted = True
            break
        todo = todo[np.argsort(-exc[todo])][:64]
        keep = np.setdiff1d(np.arange(len(leaves_lo)), todo)
        lo_s, hi_s = leaves_lo[todo], leaves_hi[todo]
        dim = ((hi_s - lo_s) / width0).argmax(1)
        mid = 0.5 * (lo_s[np.arange(len(todo)), dim] + hi_s[np.arange(len(todo)), dim])
        a_hi = hi_s.copy()
        a_hi[np.arange(len(todo)), dim] = mid
        b_lo = lo_s.copy()
        b_lo[np.arange(len(todo)), dim] = mid
        new_lo = np.concatenate([lo_s, b_lo])
        new_hi = np.concatenate([a_hi, hi_s])
        res = lv.evaluate(new_lo, new_hi)
        leaves_lo = np.concatenate([leaves_lo[keep], new_lo])
        leaves_hi = np.concatenate([leaves_hi[keep], new_hi])
        ub_max = np.concatenate([ub_max[keep], res[0]])
        lb_min = np.concatenate([lb_min[keep], res[1]])
        k1, k2 = int(res[2].argmax()), int(res[3].argmin())
        if res[2][k1] > best_max[0]:
            best_max = (res[2][k1], res[4][k1])
        if res[3][k2] < best_min[0]:
            best_min = (res[3][k2], res[5][k2])
        iterations += 1
    t_bb = time.perf_counter() - t_start

    # ---------------- candidate bounds (closed form or SDP) -------------------------------------
    fin = lv.evaluate(leaves_lo, leaves_hi)
    ev_all = fin[6][0]
    sdp_stats = {}
    status_ok = True
    if method == "eig":
        cand_max, cand_min = float(ev_all[1].max()), float(ev_all[0].min())
    else:
        mats = _vertex_matrices_float(lv, leaves_lo, leaves_hi)
        sdp = solve_vertex_eigen_sdp(mats)
        sdp_stats = sdp["solver_stats"]
        status_ok = sdp["status"] == "optimal"
        cand_min, cand_max = sdp["t_min"], sdp["t_max"]
        if not status_ok or not np.isfinite(cand_min) or not np.isfinite(cand_max):
            cand_min = float(ev_all[0].min()) if not np.isfinite(cand_min) else cand_min
            cand_max = float(ev_all[1].max()) if not np.isfinite(cand_max) else cand_max
    scale = max(abs(cand_max), abs(cand_min), 1e-300)
    mu_max = cand_max + _SAFETY_REL * abs(cand_max) + _SAFETY_ABS * scale
    mu_min = cand_min - _SAFETY_REL * abs(cand_min) - _SAFETY_ABS * scale
    margin_max = float(mu_max - ev_all[1].max())
    margin_min = float(ev_all[0].min() - mu_min)

    # ---------------- rigorous re-verification in Arb -------------------------------------------
    t_v = time.perf_counter()
    ok, n_checked, fail = _verify_arb(lv, leaves_lo, leaves_hi, V_arb, mu_min, mu_max)
    t_verify = time.perf_counter() - t_v

    def wit(best):
        val, (th, q) = best
        return {"value": float(val), "q": [float(x) for x in q],
                "theta": {nm: float(v) for nm, v in zip(names, th)}}

    gap_max = float((mu_max - best_max[0]) / abs(best_max[0]))
    gap_min = float((best_min[0] - mu_min) / abs(best_min[0])) if best_min[0] != 0 else float("inf")
    margins = {"safety_rel": _SAFETY_REL, "min_vertex_margin_min": margin_min,
               "min_vertex_margin_max": margin_max, "gap_min": gap_min, "gap_max": gap_max}
    stats = {"method": method, "solver": "CLARABEL" if method == "sdp" else "closed-form eigenvalues",
             "leaves": int(len(leaves_lo)), "iterations": iterations, "budget_exhausted": exhausted,
             "relevant_parameters": [use_box.uncertain_names[i] for i in rel_idx] if use_box else [],
             "uncertain_monomials": [m for m, v in zip(st.monomials, lv._vary) if v],
             "trig_basis": list(st.basis), "polygon_sides": N if any(
                 c is not None and s is not None for _, c, s in st.circles) else None,
             "trig_vertices": int(V_float.shape[0]), "vertex_matrices_checked": n_checked,
             "verification": "arb ball arithmetic, Sylvester criterion", "verified": ok,
             "time_branch_and_bound_s": round(t_bb, 4), "time_verify_s": round(t_verify, 4),
             "time_total_s": round(time.perf_counter() - t_start, 4)}
    if sdp_stats:
        stats["sdp"] = sdp_stats
    what = "nominal M0" if use_box is None else "M over the box"
    if not status_ok:
        status = "inaccurate"
        msg = f"SDP solver status {sdp_stats.get('status')!r} for {what}: bounds not certified"
    elif not ok:
        status = "inaccurate"
        msg = f"ball-arithmetic re-check failed for {what} ({fail}): bounds not certified"
    elif not mu_min > 0:
        status = "not_certified"
        msg = f"{what}: certified mu_min = {mu_min:.6g} <= 0 (positive definiteness not shown)"
    else:
        status = "certified"
        msg = (f"{what}: {mu_min:.6g} I <= M <= {mu_max:.6g} I for all q"
               + ("" if use_box is None else " and all parameters in the box")
               + f" (re-verified in ball arithmetic on {n_checked} vertex matrices; "
               f"gaps to attained values {gap_min:.2%} / {gap_max:.2%})")
        if exhausted:
            msg += "; refinement budget exhausted, gap above target"
    return InertiaBoundsResult(status, msg, float(mu_min), float(mu_max), margins, stats,
                               wit(best_min), wit(best_max), use_box is None)


def _vertex_matrices_float(lv, lo, hi) -> np.ndarray:
    st = lv.st
    tlo, thi, _ = lv.full_intervals(lo, hi)
    mlo, mhi = _monomial_intervals_float(st.exponents, tlo, thi)
    vary = np.flatnonzero(lv._vary)
    C = 2 ** len(vary)
    bits = ((np.arange(C)[:, None] >> np.arange(len(vary))[None, :]) & 1).astype(bool)
    phi = np.broadcast_to(mlo[:, None, :], (lo.shape[0], C, mlo.shape[1])).copy()
    phi[:, :, vary] = np.where(bits[None], mhi[:, None, vary], mlo[:, None, vary])
    A = np.einsum("lcj,vjab->lcvab", phi, lv.Bv)
    return A.reshape(-1, st.n, st.n)


def _pd_arb(A, n) -> bool:
    """Sylvester: all leading principal minors of the ball matrix ``A`` certainly > 0."""
    from flint import arb_mat
    if n == 1:
        return bool(A[0][0] > 0)
    if n == 2:
        return bool(A[0][0] > 0) and bool(A[0][0] * A[1][1] - A[0][1] * A[1][0] > 0)
    for k in range(1, n + 1):
        if not bool(arb_mat([row[:k] for row in A[:k]]).det() > 0):
            return False
    return True


def _verify_arb(lv, leaves_lo, leaves_hi, V_arb, mu_min, mu_max):
    """Re-check ``V - mu_min I > 0`` and ``mu_max I - V > 0`` for every vertex of every leaf.

    Runs at a working precision high enough that products of the float leaf endpoints are exact
    (Arb's ``lower()``/``upper()`` of a non-exact ball are only 30-bit accurate).
    """
    from flint import ctx
    old = ctx.prec
    ctx.prec = max(old, 64 * int(lv.st.exponents.sum(1).max(initial=1)) + 128)
    try:
        return _verify_arb_impl(lv, leaves_lo, leaves_hi, V_arb, mu_min, mu_max)
    finally:
        ctx.prec = old


def _verify_arb_impl(lv, leaves_lo, leaves_hi, V_arb, mu_min, mu_max):
    from flint import arb
    st = lv.st
    n, J = st.n, st.exponents.shape[0]
    # B_j(v) in Arb
    Kb = [[[[arb(p) / q for (p, q) in row] for row in mat] for mat in tt] for tt in st.K_exact]
    Bv = []
    for vrow in V_arb:
        Bj = []
        for j in range(J):
            mat = [[arb(0)] * n for _ in range(n)]
            for t in range(len(st.basis)):
                if not any(st.K[j, t].ravel()):
                    continue
                for a in range(n):
                    for b in range(a, n):
                        if st.K[j, t, a, b] != 0:
                            mat[a][b] = mat[a][b] + vrow[t] * Kb[j][t][a][b]
            Bj.append(mat)
        Bv.append(Bj)
    tlo, thi, _ = lv.full_intervals(leaves_lo, leaves_hi)
    vary = list(np.flatnonzero(lv._vary))
    mu_lo, mu_hi = arb(float(mu_min)), arb(float(mu_max))
    nz = [j for j in range(J)]
    count = 0
    for l in range(len(leaves_lo)):
        mons = _monomial_intervals_arb(st.exponents, tlo[l], thi[l])
        for bits in itertools.product((0, 1), repeat=len(vary)):
            phi = [mons[j][0] for j in range(J)]
            for j, bit in zip(vary, bits):
                if bit:
                    phi[j] = mons[j][1]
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
                if not _pd_arb(lower, n):
                    return False, count, f"M - mu_min I not shown positive definite on leaf {l}"
                if not _pd_arb(upper, n):
                    return False, count, f"mu_max I - M not shown positive definite on leaf {l}"
    return True, count, ""


# ==============================================================================================
# Generic LMI tools (CVXPY + Clarabel) with re-verification
# ==============================================================================================
def _solver_stats(prob) -> dict:
    s = prob.solver_stats
    return {"solver": "CLARABEL", "status": prob.status,
            "solve_time_s": None if s is None or s.solve_time is None else float(s.solve_time),
            "iterations": None if s is None else s.num_iters,
            "value": None if prob.value is None else float(prob.value)}


def _solve(prob) -> dict:
    import cvxpy as cp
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
    import cvxpy as cp
    mats = np.asarray(mats, dtype=float)
    n = mats.shape[-1]
    I = np.eye(n)
    t, s = cp.Variable(), cp.Variable()
    p1 = cp.Problem(cp.Maximize(t), [cp.Constant(0.5 * (V + V.T)) - t * I >> 0 for V in mats])
    p2 = cp.Problem(cp.Minimize(s), [s * I - cp.Constant(0.5 * (V + V.T)) >> 0 for V in mats])
    s1, s2 = _solve(p1), _solve(p2)
    ok = s1["status"] == "optimal" and s2["status"] == "optimal"
    return {"status": "optimal" if ok else f"{s1['status']}/{s2['status']}",
            "t_min": float(t.value) if t.value is not None else float("nan"),
            "t_max": float(s.value) if s.value is not None else float("nan"),
            "solver_stats": {"lower": s1, "upper": s2, "n_lmis": int(2 * len(mats)),
                             "status": "optimal" if ok else f"{s1['status']}/{s2['status']}"}}


def certify_psd(A, *, shift: float = 0.0, strict: bool = True) -> bool:
    """Rigorous check that ``A - shift I`` is positive definite (``A`` taken as exact floats).

    Uses Arb ball arithmetic and Sylvester's criterion.  ``A`` is symmetrised (its lower triangle is
    replaced by the upper one); pass an exactly symmetric matrix.
    """
    from flint import arb
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        return False
    sh = arb(float(shift))
    M = [[arb(float(A[min(a, b), max(a, b)])) - (sh if a == b else 0) for b in range(n)]
         for a in range(n)]
    return _pd_arb(M, n)


@dataclass(frozen=True, eq=False)
class LMIResult:
    """Outcome of an LMI problem, re-verified outside the solver.

    status : ``"feasible"`` (solver optimal and the returned matrices re-verified), ``"infeasible"``
    (solver reports infeasible), ``"inaccurate"`` (anything else, or the re-check failed).
    """

    status: str
    message: str
    P: np.ndarray | None
    value: float | None
    margins: dict
    solver_stats: dict

    @property
    def feasible(self) -> bool:
        return self.status == "feasible"

    def to_dict(self) -> dict:
        return {"status": self.status, "message": self.message,
                "P": None if self.P is None else self.P.tolist(), "value": self.value,
                "margins": dict(self.margins), "solver_stats": dict(self.solver_stats)}


def lyapunov_lmi(A_vertices, *, eps: float = 1e-6) -> LMIResult:
    """Common quadratic Lyapunov function: find ``P = P^T`` with ``P >= I`` and
    ``A_i^T P + P A_i <= -eps I`` for every vertex ``A_i`` (quadratic stability of the polytope).

    The LMI is homogeneous, so ``P >= I`` is a normalisation, not a restriction.  A returned ``P``
    is re-verified in ball arithmetic: ``P > 0`` and ``-(A_i^T P + P A_i) > 0`` for every vertex.
    """
    import cvxpy as cp
    A_vertices = np.asarray(A_vertices, dtype=float)
    if A_vertices.ndim == 2:
        A_vertices = A_vertices[None]
    if A_vertices.ndim != 3 or A_vertices.shape[1] != A_vertices.shape[2]:
        raise InputError("A_vertices", "an array of square matrices (m, n, n)", A_vertices.shape)
    m, n, _ = A_vertices.shape
    P = cp.Variable((n, n), symmetric=True)
    I = np.eye(n)
    cons = [P >> I] + [A.T @ P + P @ A << -eps * I for A in A_vertices]
    prob = cp.Problem(cp.Minimize(cp.lambda_max(P)), cons)
    stats = _solve(prob)
    if stats["status"] in ("infeasible", "infeasible_inaccurate"):
        return LMIResult("infeasible" if stats["status"] == "infeasible" else "inaccurate",
                         f"no common quadratic Lyapunov function (solver: {stats['status']})",
                         None, None, {}, stats)
    if stats["status"] != "optimal" or P.value is None:
        return LMIResult("inaccurate", f"solver status {stats['status']!r}", None, None, {}, stats)
    Pv = 0.5 * (P.value + P.value.T)
    okP = certify_psd(Pv)
    worst = -np.inf
    ok = okP
    for A in A_vertices:
        L = A.T @ Pv + Pv @ A
        L = 0.5 * (L + L.T)
        worst = max(worst, float(np.linalg.eigvalsh(L).max()))
        ok = ok and _certify_neg_def_product(A, Pv)
    margins = {"lambda_min_P": float(np.linalg.eigvalsh(Pv).min()), "max_eig_lyapunov": worst}
    if not ok:
        return LMIResult("inaccurate", "solver returned P but the ball-arithmetic re-check failed",
                         Pv, None, margins, stats)
    return LMIResult("feasible", f"common P found and re-verified on {m} vertices "
                     f"(max eig of A_i^T P + P A_i = {worst:.3g})", Pv, float(prob.value), margins, stats)


def _certify_neg_def_product(A, P) -> bool:
    """Rigorous: ``-(A^T P + P A)`` positive definite, products formed in ball arithmetic."""
    from flint import arb
    n = A.shape[0]
    Ab = [[arb(float(A[i, j])) for j in range(n)] for i in range(n)]
    Pb = [[arb(float(P[min(i, j), max(i, j)])) for j in range(n)] for i in range(n)]
    PA = [[sum((Pb[i][k] * Ab[k][j] for k in range(n)), arb(0)) for j in range(n)] for i in range(n)]
    L = [[-(PA[j][i] + PA[i][j]) for j in range(n)] for i in range(n)]
    return _pd_arb(L, n)
