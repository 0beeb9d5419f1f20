r"""Certified inertia bounds ``mu_min I <= M(q, theta) <= mu_max I`` for ANY dynamics model, at
a cost polynomial in the number of uncertain parameters (issue 12: no step enumerates 2^n).

Units: SI (kg m^2 for inertia eigenvalues; rad for joint angles).

Domain
------
``q`` in a union of joint boxes (the model's joint ranges, or the boxes that cover a tube
``q_d(t) + [-E, E]``) and ``x`` (the box's independent uncertain parameters, ties applied:
``theta = box.full(x)``) in the parameter box.  ``M`` is read from ``model.dynamics`` (its first
``n*n`` outputs, row-major; it depends on ``q`` and ``theta`` only), recorded once on a
:class:`rctc.model.tape.Tape` with forward-mode derivatives in ``q`` and ``theta``.

Method (per cell ``Z`` of the split coordinates)
------------------------------------------------
The uncertain parameters whose ``theta`` components all lie in ``model.affine_parameters``
(masses and inertias at fixed geometry) enter ``M`` jointly affinely, so with ``x_a = c + delta``,
``|delta_j| <= r_j``, **exactly**

    M(z, x_a) = M(z, c) + sum_j delta_j D_j(z),      D_j = dM/dx_j (independent of x_a).

They are never split.  The other coordinates ``z`` (joint angles that ``M`` depends on, and
non-affine parameters such as lengths) are split.  On a cell with centre ``z_c`` and half-widths
``h`` (``t = z - z_c``) Taylor's formula with the integral remainder gives, entrywise,

    M(z, c) = A + sum_k t_k G_k + E_1,   |E_1| <= 1/2 sum_kl h_k h_l |d^2 M / dz_k dz_l|(cell),

with ``A = M(z_c, c)``, ``G_k = dM/dz_k (z_c)`` (point values) and the Hessian enclosed over the
cell (forward mode on the recorded derivative program, ball / arb arithmetic); likewise
``D_j(z) = D_j(z_c) + sum_k t_k H_jk + E_2`` with ``H_jk = dD_j/dz_k`` over the cell.  Writing
every enclosure as midpoint ``+-`` radius,

    M = A_m + sum_k t_k G_k + sum_j delta_j D_j(t) + E,   |E| <= R   (entrywise),

and for a congruence ``S`` (the float eigenvectors) ``S^T E S`` is bounded by ``|S|^T R |S|``.
For the linear part:

* a small set ``S`` of coordinates (at most :data:`MAX_ENUMERATED` = 6, i.e. at most 64 vertices:
  the joint angles first) is enumerated at ``t_k = +-h_k`` -- exact, because ``lambda_min`` is
  concave and ``lambda_max`` convex in the matrix (``D_j(t)`` is taken at the vertex);
* every other term ``W = t_k G_k`` or ``delta_j D_j(t)`` (coefficient in ``[-1, 1]`` after
  scaling) is bounded by a *PSD split*: ``-(X_W + tau I) <= W <= X_W + tau I`` with ``X_W = W``
  when ``W + tau I`` is shown PSD, else ``X_W = |W| = V |Lambda| V^T``; the inequalities are shown
  in arb by LDL^T, or ``X_W = 0``, ``tau = ||W||_F`` (Weyl) when that fails.  For a semidefinite
  ``D_j`` (a mass or an inertia of a chain: its kinetic energy) the split is exact, so the bound
  equals the exact one at the box corner, without enumerating corners.

So ``lambda_min(M) >= mu`` follows from ``S^T (B_t - X_t - (mu + tau) I) S +- |S|^T R |S|``
positive definite (interval LDL^T, the smallest eigen-direction last; or Weyl:
``lambda_min(B_t - X_t) - rho(R) - tau >= mu``) at every vertex ``t``, with
``B_t = A_m + sum_{k in S} t_k G_k`` and ``X_t = sum X_W``; ``lambda_max`` likewise.  The cost per
cell is ``O((K + m) n^3 + 2^|S| n^3)`` for ``K`` split coordinates and ``m`` affine parameters:
polynomial.

Tube cells
----------
With ``q_boxes`` given (joint boxes covering a tube: small ``q`` cells) two choices differ from
the full-range method, both sound by the same argument: the affine matrices are taken at the
cell centre, ``D_j(z_c)`` (one PSD split per cell instead of one per vertex), and their change
over the cell, ``delta_j t_k H_jk``, is a PSD-split term for every ``k`` (coefficient
``|delta_j t_k| <= r_j h_k``); and the enumerated coordinates are the :data:`MAX_ENUMERATED`
ones with the largest ``h_k ||G_k||_F`` over the initial cells (on UR5 and Panda the COM
coordinates, not the nearly fixed joint angles).  Products of the arb pass use FLINT's
``arb_mat`` (rigorous, in C).

Search and proof
----------------
A branch and bound over the cells (float / :class:`rctc.model.program.Ball` arithmetic,
vectorised, deterministic; the budget is a count of cells) refines the cells whose bound is
farther than ``rel_gap`` from an attained value: a *witness*, a real ``(q, theta)`` of the domain
(the cell's worst vertex of the linear model, the affine parameters at the signs of
``u^T D_j u``) with its eigenvalues.  Every final cell is then re-evaluated **in arb** (python-flint,
outward rounded): the derivative program on arb balls, the PSD splits and ``rho(R)`` in arb, and
``B_t - X - mu I`` shown positive definite by LDL^T pivots certainly ``> 0``
(:func:`rctc.bound.inertia.ball_positive_definite`).  The certified ``mu_min`` / ``mu_max`` are the
minimum / maximum of the per-cell arb-proved values.

Statuses: ``"certified"`` (proved and ``mu_min > 0``), ``"not_certified"`` (a witness has
``lambda_min <= 0``: ``M`` is not positive definite at a real point), ``"inconclusive"``
(``mu_min <= 0`` proved only, with every witness positive -- the budget ran out), ``"inaccurate"``
(a cell could not be re-proved in arb).

References
----------
Weyl's inequality; Horn & Johnson, *Matrix Analysis*, Thm. 8.1.18 (``rho(|E|) <= rho(R)`` for
``|E| <= R``); Rohn, "Positive definiteness and stability of interval matrices" (1994) for the
midpoint-radius view; paper eqs. (18), (31)-(34) for what the bounds are used for.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from flint import arb, arb_mat

from rctc.errors import InputError, NumericalError
from rctc.model.program import ARB, BALL, FLOAT, Ball
from rctc.model.tape import Tape, dual_backend, seed

__all__ = ["program_inertia_bounds", "tube_q_boxes", "MAX_ENUMERATED", "DEFAULT_INERTIA_WORK",
           "ball_positive_definite", "InertiaBoundsResult", "INERTIA_STATUSES"]

#: statuses of an inertia-bound result
INERTIA_STATUSES = ("certified", "not_certified", "inconclusive", "inaccurate")

#: coordinates enumerated at their end points per cell (2**6 = 64 vertices at most)
MAX_ENUMERATED = 6
#: default budget: cells evaluated by the branch and bound (work units, not seconds)
DEFAULT_INERTIA_WORK = 4_000
_BATCH = 128                 # cells split per round
_MARGIN_REL = 1e-10          # relative margin of the per-cell arb-verified values
_TIE_BALL = None             # arb(1 +- 2^-52): covers the rounding of box.full's tie products


def _tie_ball():
    global _TIE_BALL
    if _TIE_BALL is None:
        _TIE_BALL = arb(1, 2.0 ** -52)
    return _TIE_BALL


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
        ``"not_certified"`` (``M`` is not positive definite at an attained point, or re-verified
        ``mu_min <= 0`` by the exact vertex method), ``"inconclusive"`` (the deterministic budget
        ran out before ``mu_min > 0`` or the re-check could be shown) or ``"inaccurate"`` (solver
        not optimal or the re-check failed; the numbers must not be used).
    message : str
    mu_min, mu_max : float
        Certified bounds [kg m^2].
    margins : dict
        ``safety_rel`` (relative safety margin of the re-check), ``min_vertex_margin_min`` /
        ``min_vertex_margin_max`` (smallest float ``lambda_min(V) - mu_min`` / ``mu_max - lambda_max(V)``
        over the checked vertices), ``gap_min`` / ``gap_max`` (relative distance of the certified
        bound from the attained witness value: the conservatism).
    solver_stats : dict
        ``method`` (``"eig"`` / ``"sdp"``: the exact vertex method for planar chains with at most
        64 parameter corners per leaf; ``"program"``: the polynomial method of
        :mod:`rctc.bound.inertia_program`), leaves, vertices / cells checked, times.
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
# Programs: M (upper triangle) and its forward-mode derivatives
# ==============================================================================================
_PROGRAMS: dict = {}


def _upper(n):
    return [(a, b) for a in range(n) for b in range(a, n)]


def _m_program(model):
    """``M`` upper triangle as a Program in ``(q, theta)`` (dq, v, sgn folded to 0 on a tape)."""
    key = ("M", model.structure_key)
    hit = _PROGRAMS.get(key)
    if hit is not None:
        return hit
    n, p = model.n, len(model.theta)
    tp = Tape(n + p)
    ins = list(tp.inputs)
    out = model.dynamics.run(tp.backend(), ins[:n] + [0] * (3 * n) + ins[n:])
    prog = tp.program([out[a * n + b] for a, b in _upper(n)])
    _PROGRAMS[key] = prog
    return prog


def _deriv_program(model, theta_dirs: tuple):
    """Outputs: ``M`` upper triangle (``T``), then ``dM/dq_k`` (k < n), then ``dM/dtheta_i`` for
    ``i`` in ``theta_dirs`` (``T`` each).  ``Program.zero`` flags the structural zeros."""
    key = ("dM", model.structure_key, theta_dirs)
    hit = _PROGRAMS.get(key)
    if hit is not None:
        return hit
    n, p = model.n, len(model.theta)
    P0 = _m_program(model)
    tp = Tape(n + p)
    db = dual_backend(tp.backend())
    which = list(range(n)) + [n + i for i in theta_dirs]
    out = P0.run(db, seed(list(tp.inputs), db, which))
    T = len(out)
    vals = [o.val if hasattr(o, "tan") else o for o in out]
    derivs = []
    for k in range(len(which)):
        for o in out:
            derivs.append(o.tan.get(k, 0) if hasattr(o, "tan") else 0)
    prog = tp.program(vals + derivs)
    prog.T = T
    _PROGRAMS[key] = prog
    return prog


def _cross_program(model, theta_dirs: tuple, seeds: tuple, aff_dirs: tuple):
    """Mixed second derivatives: for each ``d`` in ``aff_dirs`` (direction indices of
    :func:`_deriv_program`) and each input ``s`` in ``seeds``, ``d/ds`` of the ``T`` outputs of
    direction ``d`` (``d^2 M / dtheta_a ds``)."""
    key = ("d2M", model.structure_key, theta_dirs, seeds, aff_dirs)
    hit = _PROGRAMS.get(key)
    if hit is not None:
        return hit
    n, p = model.n, len(model.theta)
    P1 = _deriv_program(model, theta_dirs)
    T = P1.T
    tp = Tape(n + p)
    db = dual_backend(tp.backend())
    out = P1.run(db, seed(list(tp.inputs), db, list(seeds)))
    res = []
    for d in aff_dirs:
        blk = out[T * (1 + d):T * (2 + d)]
        for k in range(len(seeds)):
            res.extend(o.tan.get(k, 0) if hasattr(o, "tan") else 0 for o in blk)
    prog = tp.program(res) if res else None
    _PROGRAMS[key] = prog
    return prog


# ==============================================================================================
# The domain: split coordinates z (relevant joint angles, non-affine parameters), affine ones
# ==============================================================================================
class _Domain:
    def __init__(self, model, box, nominal_only: bool, q_boxes):
        n, p = model.n, len(model.theta)
        self.model, self.n, self.p = model, n, p
        names = tuple(model.parameter_names)
        self.use_box = box if (box is not None and not nominal_only and box.n_uncertain) else None
        ub = self.use_box
        if box is not None and tuple(box.names) != names:
            raise InputError("box", f"a box over {list(names)}", list(box.names))
        if ub is not None:
            self.theta_c = np.array(ub.full(np.asarray(ub.center, dtype=float)), dtype=float)
        elif box is not None:
            self.theta_c = np.array(box.nominal_theta, dtype=float)
        else:
            th0 = model.theta0
            if th0 is None:
                raise InputError("model.theta0", "nominal parameter values (a model with theta0)", None)
            self.theta_c = np.array(th0, dtype=float)
        # theta_k = fac_k * x_{src_k} (src_k >= 0) or the constant theta_c[k]
        src, fac = np.full(p, -1), np.ones(p)
        if ub is not None:
            for j, u in enumerate(ub.uncertain_names):
                if ub.hi[j] > ub.lo[j]:
                    src[names.index(u)] = j
            for k_name, (s_name, f) in ub.ties.items():
                k = names.index(k_name)
                if s_name in ub.uncertain_names:
                    j = ub.uncertain_names.index(s_name)
                    if ub.hi[j] > ub.lo[j]:
                        src[k], fac[k] = j, float(f)
        theta_dirs = tuple(int(k) for k in np.flatnonzero(src >= 0))
        prog = _deriv_program(model, theta_dirs)
        T = prog.T
        zero = np.array(prog.zero[T:], dtype=bool).reshape(n + len(theta_dirs), T)
        q_rel = [k for k in range(n) if not zero[k].all()]
        th_rel = {theta_dirs[i] for i in range(len(theta_dirs)) if not zero[n + i].all()}
        self.prog, self.T, self.theta_dirs, self.src, self.fac = prog, T, theta_dirs, src, fac
        self.dir_of_theta = {k: n + i for i, k in enumerate(theta_dirs)}
        affine = set(model.affine_parameters)
        xs: dict = {}
        for k in th_rel:
            xs.setdefault(int(src[k]), []).append(k)
        self.x_aff = sorted(j for j, ks in xs.items() if all(names[k] in affine for k in ks))
        self.x_nl = sorted(j for j in xs if j not in self.x_aff)
        self.x_thetas = xs
        self.q_rel = q_rel
        self.K = len(q_rel) + len(self.x_nl)
        self.m = len(self.x_aff)
        self.z_names = [f"q{k + 1}" for k in q_rel] + ([ub.uncertain_names[j] for j in self.x_nl]
                                                       if ub is not None else [])
        self.aff_names = [ub.uncertain_names[j] for j in self.x_aff] if ub is not None else []
        self._second_derivatives(model, theta_dirs, q_rel, xs, fac)
        if ub is not None:
            self.c_aff = np.array([0.5 * (ub.lo[j] + ub.hi[j]) for j in self.x_aff])
            self.r_aff = np.array([max(ub.hi[j] - c, c - ub.lo[j])
                                   for j, c in zip(self.x_aff, self.c_aff, strict=True)])
            # rigorous float upper bounds of the radii (the float difference may round down)
            self.r_aff_up = np.array([_fup(max(arb(float(ub.hi[j])) - arb(float(c)),
                                               arb(float(c)) - arb(float(ub.lo[j]))))
                                      for j, c in zip(self.x_aff, self.c_aff, strict=True)])
        else:
            self.c_aff = self.r_aff = self.r_aff_up = np.zeros(0)
        # enumerated coordinates: the joint angles first, then parameters, at most MAX_ENUMERATED
        self.S = list(range(min(self.K, MAX_ENUMERATED)))
        self.notS = [k for k in range(self.K) if k not in self.S]
        # joint boxes (a tube): small q-cells, so the affine matrices D_j are taken at the cell
        # centre (their change over the cell is a PSD-split term) and the enumerated coordinates
        # are the ones with the largest linear terms (module docstring, "Tube cells")
        self.vertex_affine = q_boxes is None
        self.initial_cells(q_boxes)
        if not self.vertex_affine and self.K > MAX_ENUMERATED:
            self._choose_enumerated()

    def _choose_enumerated(self) -> None:
        """The :data:`MAX_ENUMERATED` split coordinates with the largest ``h_k ||G_k||_F`` over the
        initial cells (deterministic: ties by index) are enumerated; the others are PSD-split."""
        lo, hi = self.lo0, self.hi0
        h = 0.5 * (hi - lo)
        outs = _run_cells(self, lo, hi, BALL, _ball_pt, Ball, float)
        _A, _D, G, _H = _linear_model(self, *outs, len(lo), _mr_ball, h)
        imp = (h * np.sqrt((G[0] ** 2).sum((-1, -2)))).max(0)
        order = sorted(range(self.K), key=lambda k: (-float(imp[k]), k))
        self.S = sorted(order[:MAX_ENUMERATED])
        self.notS = [k for k in range(self.K) if k not in self.S]

    def _second_derivatives(self, model, theta_dirs, q_rel, xs, fac) -> None:
        """Seeds (split coordinates) and directions (affine, split) of the cross program."""
        n = self.n
        nq = len(q_rel)
        seeds, seed_map = [], []
        for i, k in enumerate(q_rel):
            seeds.append(k)
            seed_map.append((i, 1.0))
        for i, j in enumerate(self.x_nl):
            for k in xs[j]:
                seeds.append(n + k)
                seed_map.append((nq + i, float(fac[k])))
        self.seeds, self.seed_map = tuple(seeds), seed_map
        self.aff_thetas = [k for j in self.x_aff for k in xs[j]]
        # second derivatives: d/d(seeds) of the affine directions (cross terms H_jk) and of the
        # split directions (Hessian of M in z, for the Taylor remainder)
        self.z_dirs = [[(k, 1.0)] for k in q_rel] + [[(self.dir_of_theta[k], float(fac[k])) for k in xs[j]]
                                                     for j in self.x_nl]
        dirs = [self.dir_of_theta[k] for k in self.aff_thetas]
        self.n_aff_dirs = len(dirs)
        self.zdir_pos = []
        for parts in self.z_dirs:
            row = []
            for d, f in parts:
                row.append((len(dirs), f))
                dirs.append(d)
            self.zdir_pos.append(row)
        self.cross = _cross_program(model, theta_dirs, self.seeds, tuple(dirs)) if (dirs and seeds) else None

    def initial_cells(self, q_boxes) -> None:
        model, ub = self.model, self.use_box
        if q_boxes is None:
            lo, hi = np.asarray(model.joint_lower, float), np.asarray(model.joint_upper, float)
            inf = ~(np.isfinite(lo) & np.isfinite(hi))
            if np.any(inf):
                # a URDF "continuous" joint is revolute: its q enters the kinematics only through
                # sin/cos (rctc.model.urdf), so M is 2 pi-periodic in it and [-pi, pi] covers it
                if model.source != "urdf":
                    raise InputError("joint ranges", "finite joint limits (or q_boxes)",
                                     [list(lo), list(hi)])
                lo, hi = np.where(inf, -math.pi, lo), np.where(inf, math.pi, hi)
            q_boxes = [(lo, hi)]
        xlo = np.array([ub.lo[j] for j in self.x_nl]) if ub is not None else np.zeros(0)
        xhi = np.array([ub.hi[j] for j in self.x_nl]) if ub is not None else np.zeros(0)
        cells_lo, cells_hi = [], []
        for qlo, qhi in q_boxes:
            qlo, qhi = np.asarray(qlo, float)[self.q_rel], np.asarray(qhi, float)[self.q_rel]
            pieces = np.maximum(1, np.ceil((qhi - qlo) / (math.pi / 2) - 1e-9)).astype(int)
            while pieces.size and np.prod(pieces) > max(4096 // len(q_boxes), 1):
                pieces[pieces.argmax()] -= 1
            grids = [np.linspace(a, b, c + 1) for a, b, c in zip(qlo, qhi, pieces, strict=True)]
            for idx in np.ndindex(*pieces) if pieces.size else [()]:
                lo = [g[i] for g, i in zip(grids, idx, strict=True)]
                hi = [g[i + 1] for g, i in zip(grids, idx, strict=True)]
                cells_lo.append(np.concatenate([lo, xlo]))
                cells_hi.append(np.concatenate([hi, xhi]))
        self.lo0 = np.array(cells_lo, dtype=float).reshape(-1, self.K)
        self.hi0 = np.array(cells_hi, dtype=float).reshape(-1, self.K)
        span = self.hi0.max(0) - self.lo0.min(0) if len(self.lo0) else np.zeros(self.K)
        self.width0 = np.where(span > 0, span, 1.0)

    # ---- inputs of the programs -----------------------------------------------------------------
    def inputs(self, zq, zx, xa, tie=None, mul=None):
        """Program inputs ``(q, theta)`` from joint values ``zq`` (per relevant joint), non-affine
        parameter values ``zx`` and affine ones ``xa`` (any scalar type)."""
        n = self.n
        q = [0.0] * n
        for i, k in enumerate(self.q_rel):
            q[k] = zq[i]
        xval = {j: zx[i] for i, j in enumerate(self.x_nl)}
        xval.update({j: xa[i] for i, j in enumerate(self.x_aff)})
        th = []
        for k in range(self.p):
            j = int(self.src[k])
            if j >= 0 and j in xval:
                f = self.fac[k]
                v = xval[j] if f == 1.0 else (mul(f, xval[j]) if mul else f * xval[j])
                if tie is not None and k in self.tied_set:
                    v = v * tie
                th.append(v)
            else:
                th.append(float(self.theta_c[k]) if j < 0 or j not in xval else xval[j])
        return q + th

    @property
    def tied_set(self) -> set:
        names = tuple(self.model.parameter_names)
        ub = self.use_box
        return {names.index(k) for k in ub.ties} if ub is not None else set()

    def theta_point(self, z, xa) -> np.ndarray:
        """Real parameter vectors ``(L, p)`` (``box.full``) at split values ``z`` and affine ``xa``."""
        ub = self.use_box
        L = z.shape[0]
        if ub is None:
            return np.broadcast_to(self.theta_c, (L, self.p)).copy()
        x = np.broadcast_to(ub.center, (L, ub.n_uncertain)).copy()
        nq = len(self.q_rel)
        for i, j in enumerate(self.x_nl):
            x[:, j] = z[:, nq + i]
        for i, j in enumerate(self.x_aff):
            x[:, j] = xa[:, i]
        return ub.full(x)

    def q_point(self, z) -> np.ndarray:
        q = np.zeros((z.shape[0], self.n))
        q[:, self.q_rel] = z[:, :len(self.q_rel)]
        return q

    def M_float(self, q, theta) -> np.ndarray:
        """``M`` at real points ``(L, n)``, ``(L, p)`` from the model's program (floats)."""
        P0 = _m_program(self.model)
        out = P0.run(FLOAT, [q[:, k] for k in range(self.n)] + [theta[:, k] for k in range(self.p)])
        return _assemble_float(out, self.n, q.shape[0])


def _assemble_float(vals, n, L) -> np.ndarray:
    M = np.zeros((L, n, n))
    for (a, b), v in zip(_upper(n), vals, strict=True):
        M[:, a, b] = v
        M[:, b, a] = v
    return M


# ==============================================================================================
# Float search: vectorised cell bounds
# ==============================================================================================
def _mr_ball(v, L):
    if isinstance(v, Ball):
        return np.broadcast_to(v.m, (L,)).astype(float), np.broadcast_to(v.r, (L,)).astype(float)
    return np.broadcast_to(np.asarray(v, dtype=float), (L,)).copy(), np.zeros(L)


def _blk(out, start, zero, L, mr, n):
    """Symmetric ``(L, n, n)`` midpoint and radius matrices from the upper-triangle outputs
    ``out[start:start + T]`` (structural zeros skipped)."""
    m_, r_ = np.zeros((L, n, n)), np.zeros((L, n, n))
    for i, (a, b) in enumerate(_upper(n)):
        if zero[start + i]:
            continue
        mm, rr = mr(out[start + i], L)
        m_[:, a, b] = m_[:, b, a] = mm
        r_[:, a, b] = r_[:, b, a] = rr
    return m_, r_


def _combine(parts, L, n):
    """``sum f * (mid, rad)`` over ``parts = [(f, (mid, rad)), ...]`` (``f >= 0``); when the float
    products/sums may round (a factor != 1 or several parts) the radius also covers that rounding
    (a-priori bound ``(k + 1) u`` relative, ``u = 2^-53``, for ``k`` terms)."""
    if len(parts) == 1 and parts[0][0] == 1.0:
        return parts[0][1][0].copy(), parts[0][1][1].copy()
    m_, r_ = np.zeros((L, n, n)), np.zeros((L, n, n))
    mag = np.zeros((L, n, n))
    for f, (bm, br) in parts:
        m_ += f * bm
        r_ += f * br
        mag += np.abs(f * bm)
    k = len(parts) + 2
    r_ = (r_ + mag * (k * 2.0 ** -52)) * (1 + k * 2.0 ** -52)
    return m_, r_


def _stack(pairs, L, n, shape=()):
    if not pairs:
        z = np.zeros((L,) + shape + (0, n, n)) if shape else np.zeros((L, 0, n, n))
        return z, z.copy()
    return np.stack([p[0] for p in pairs], 1), np.stack([p[1] for p in pairs], 1)


def _linear_model(dom, out_pt, out_cross, L, mr, h):
    """Per cell: ``A = M(z_c, c)``, ``D_j(z_c)`` and ``G_k = dM/dz_k (z_c)`` (point run) and,
    from the cross run over the cell, ``H_jk = dD_j/dz_k`` and the Hessian ``d^2M/dz_k dz_l``,
    each as (midpoint, radius) arrays.  The radius of ``G_k`` carries the Taylor remainder:
    ``|M(z) - A - sum t_k G_k| <= sum_k h_k (rad G_k + 1/2 sum_l h_l |d^2M/dz_k dz_l|)``
    entrywise (integral form of the remainder)."""
    n, T, zero = dom.n, dom.T, dom.prog.zero
    A = _blk(out_pt, 0, zero, L, mr, n)

    def theta_dir(out, k):
        return _blk(out, T * (1 + dom.dir_of_theta[k]), zero, L, mr, n)

    D0 = [_combine([(dom.fac[k], theta_dir(out_pt, k)) for k in dom.x_thetas[j]], L, n) for j in dom.x_aff]
    G = [_combine([(f, _blk(out_pt, T * (1 + d), zero, L, mr, n)) for d, f in parts], L, n)
         for parts in dom.z_dirs]
    ns = len(dom.seeds)
    cz = dom.cross.zero if dom.cross is not None else None

    def second(pos_parts, kz):
        parts = [(f * fs, _blk(out_cross, T * (di * ns + s_i), cz, L, mr, n))
                 for di, f in pos_parts for s_i, (zk, fs) in enumerate(dom.seed_map) if zk == kz]
        return _combine(parts, L, n)

    H = []
    for j in dom.x_aff:
        pos = [(dom.aff_thetas.index(ka), dom.fac[ka]) for ka in dom.x_thetas[j]]
        H.append(_stack([second(pos, kz) for kz in range(dom.K)], L, n))
    G_eff = []
    for k, (gm, gr) in enumerate(G):
        rem = gr.copy()
        for kz in range(dom.K):
            hm, hr = second(dom.zdir_pos[k], kz)
            rem += 0.5 * h[:, kz, None, None] * (np.abs(hm) + hr)
        G_eff.append((gm, rem * (1 + 1e-12)))    # (1 + 1e-12): the float sum of >= 0 terms rounded up
    Dm, Dr = _stack(D0, L, n)
    Gm, Gr = _stack(G_eff, L, n)
    if H:
        Hm, Hr = np.stack([x[0] for x in H], 1), np.stack([x[1] for x in H], 1)   # (L, m, K, n, n)
    else:
        Hm = Hr = np.zeros((L, dom.m, dom.K, n, n))
    return A, (Dm, Dr), (Gm, Gr), (Hm, Hr)


def _run_cells(dom, lo, hi, backend, pt_of, iv_of, c_of, **kw):
    """The three program runs of a batch of cells on ``backend``."""
    nq, nx = len(dom.q_rel), len(dom.x_nl)
    zc = 0.5 * (lo + hi)
    xa = [c_of(c) for c in dom.c_aff]
    pt = dom.inputs([pt_of(zc[..., i]) for i in range(nq)], [pt_of(zc[..., nq + i]) for i in range(nx)],
                    xa, **kw)
    bx = dom.inputs([iv_of(lo[..., i], hi[..., i]) for i in range(nq)],
                    [iv_of(lo[..., nq + i], hi[..., nq + i]) for i in range(nx)], xa, **kw)
    out_pt = dom.prog.run(backend, pt)
    out_cross = dom.cross.run(backend, bx) if dom.cross is not None else None
    return out_pt, out_cross


def _abs_sym(W):
    """Matrix absolute value ``V |Lambda| V^T`` of symmetric matrices ``(..., n, n)``."""
    if W.size == 0:
        return W
    lam, V = np.linalg.eigh(W)
    return np.einsum("...ik,...k,...jk->...ij", V, np.abs(lam), V)


def _vertex_signs(s):
    return ((np.arange(2 ** s)[:, None] >> np.arange(s)[None, :]) & 1) * 2.0 - 1.0   # (V, s)


def _ball_pt(x):
    return np.asarray(x, dtype=float)


def _vertex_family(dom, A, D, G, H, h):
    """Float vertex matrices ``B_t`` ``(L, V, n, n)``, the PSD-split bound ``X_t`` ``(L, V, n, n)``,
    the per-vertex affine matrices ``D_j(t)`` ``(L, V, m, n, n)`` and the vertex signs."""
    S, nS = dom.S, dom.notS
    sg = _vertex_signs(len(S))                                              # (V, s)
    Gm, Hm = G[0], H[0]
    tS = sg[None] * h[:, None, S]                                           # (L, V, s)
    B = A[0][:, None] + np.einsum("lvs,lsab->lvab", tS, Gm[:, S])
    # the coordinates whose cross terms delta_j t_k H_jk are PSD-split (not taken at the vertex)
    hk = nS if dom.vertex_affine else list(range(dom.K))
    if dom.vertex_affine:
        Dt = D[0][:, None] + np.einsum("lvs,ljsab->lvjab", tS, Hm[:, :, S])  # (L, V, m, n, n)
        X = _abs_sym(dom.r_aff[None, None, :, None, None] * Dt).sum(2)
    else:
        Dt = np.broadcast_to(D[0][:, None], (B.shape[0], len(sg)) + D[0].shape[1:])
        X = np.broadcast_to(_abs_sym(dom.r_aff[None, :, None, None] * D[0]).sum(1)[:, None], B.shape)
    Xn = np.zeros((B.shape[0],) + B.shape[2:])
    if nS:
        Xn = Xn + _abs_sym(h[:, nS, None, None] * Gm[:, nS]).sum(1)
    if dom.m and hk:
        Xn = Xn + _abs_sym(dom.r_aff[None, :, None, None, None] * h[:, None, hk, None, None]
                           * Hm[:, :, hk]).sum((1, 2))
    X = X + Xn[:, None]
    return B, X, Dt, sg


def _residual(dom, A, D, G, H, h):
    """Entrywise bound ``R`` ``(L, n, n)`` of everything the linear model leaves out."""
    R = A[1] + np.einsum("lkab,lk->lab", G[1], h)
    if dom.m:
        R = R + np.einsum("ljab,j->lab", D[1], dom.r_aff)
        R = R + np.einsum("ljkab,j,lk->lab", H[1], dom.r_aff, h)
    return R


def _eigenbasis_bound(lam, vec, R):
    """Estimate of the largest ``mu`` with ``Lambda - mu I + F`` positive definite for every
    ``|F| <= Rt = |V|^T R |V|`` (``lam`` ascending, ``(..., n)``): the Gershgorin value, or the
    Schur-complement value of the last LDL^T pivot (smallest eigenvalue last) when the other
    eigenvalues are well separated.  A search estimate only; the arb pass proves its own."""
    Rt = np.einsum("...ai,...ab,...bj->...ij", np.abs(vec), R[..., None, :, :]
                   if vec.ndim == R.ndim + 1 else R, np.abs(vec))
    gersh = (lam - Rt.sum(-1)).min(-1)
    l0, r00 = lam[..., 0], Rt[..., 0, 0]
    rest = lam[..., 1:] - np.diagonal(Rt, axis1=-2, axis2=-1)[..., 1:] - Rt[..., 1:, 1:].sum(-1) \
        + np.diagonal(Rt, axis1=-2, axis2=-1)[..., 1:] - (l0 - r00)[..., None]
    ok = np.all(rest > 0, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        coup = np.where(rest > 0, Rt[..., 0, 1:] ** 2 / np.where(rest > 0, rest, 1.0), np.inf)
        schur = l0 - r00 - coup.sum(-1)
    return np.where(ok, np.maximum(gersh, schur), gersh)


def _search_eval(dom, lo, hi):
    """Float bounds, witnesses and split scores of cells ``(L, K)``."""
    L = lo.shape[0]
    zc, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    outs = _run_cells(dom, lo, hi, BALL, _ball_pt, Ball, float)
    A, D, G, H = _linear_model(dom, *outs, L, _mr_ball, h)
    R = _residual(dom, A, D, G, H, h)
    B, X, Dt, sg = _vertex_family(dom, A, D, G, H, h)
    lam_lo, vec_lo = np.linalg.eigh(B - X)
    lam_hi, vec_hi = np.linalg.eigh(B + X)
    # in the eigenbasis: V^T (C + E) V = Lambda + V^T E V, |V^T E V| <= |V|^T R |V| (what the arb
    # pass proves by LDL^T of the interval matrix, the smallest eigenvalue last)
    low = _eigenbasis_bound(lam_lo, vec_lo, R)
    high = -_eigenbasis_bound(-lam_hi[..., ::-1], vec_hi[..., ::-1], R)      # (L, V)
    vmin, vmax = low.argmin(1), high.argmax(1)
    ar = np.arange(L)
    lb = low[ar, vmin]
    ub = high[ar, vmax]
    wit = [_witness(dom, -1, vmin, vec_lo[ar, vmin, :, 0], zc, h, lo, hi, G, Dt, sg),
           _witness(dom, 1, vmax, vec_hi[ar, vmax, :, -1], zc, h, lo, hi, G, Dt, sg)]
    nS = np.isin(np.arange(dom.K), dom.notS)[None]
    score = h * (np.sqrt((G[1] ** 2).sum((-1, -2))) + np.where(nS, np.sqrt((G[0] ** 2).sum((-1, -2))), 0.0))
    if dom.m:
        score = score + h * np.einsum("j,ljk->lk", dom.r_aff, np.sqrt((H[1] ** 2).sum((-1, -2))))
    return lb, ub, wit, score


def _witness(dom, side, v_idx, u, zc, h, lo, hi, G, Dt, sg):
    """A real point of each cell where the linear model is worst (side -1: min, +1: max) and
    its extreme eigenvalue ``(values (L,), q (L, n), theta (L, p))``."""
    L = zc.shape[0]
    ar = np.arange(L)
    t = np.zeros((L, dom.K))
    if dom.S:
        t[:, dom.S] = sg[v_idx] * h[:, dom.S]
    if dom.notS:
        s_ = np.einsum("la,lkab,lb->lk", u, G[0][:, dom.notS], u)
        t[:, dom.notS] = side * np.where(s_ >= 0, 1.0, -1.0) * h[:, dom.notS]
    z = np.clip(zc + t, lo, hi)
    if dom.m:
        s_ = np.einsum("la,ljab,lb->lj", u, Dt[ar, v_idx], u)
        xa = dom.c_aff + side * np.where(s_ >= 0, 1.0, -1.0) * dom.r_aff
        ub = dom.use_box
        lo_a = np.array([ub.lo[j] for j in dom.x_aff])
        hi_a = np.array([ub.hi[j] for j in dom.x_aff])
        xa = np.clip(xa, lo_a, hi_a)
    else:
        xa = np.zeros((L, 0))
    th = dom.theta_point(z, xa)
    q = dom.q_point(z)
    ev = np.linalg.eigvalsh(dom.M_float(q, th))
    return (ev[:, 0] if side < 0 else ev[:, -1]), q, th


# ==============================================================================================
# Branch and bound
# ==============================================================================================
class _Search:
    def __init__(self, dom):
        self.dom = dom
        self.lo, self.hi = dom.lo0.copy(), dom.hi0.copy()
        self.cells = len(self.lo)
        self.lb, self.ub, wit, self.score = _search_eval(dom, self.lo, self.hi)
        self.best_min = self.best_max = None
        self._update(wit)
        self.exhausted = False
        self.rounds = 0

    def _update(self, wit):
        (wmin, qmin, thmin), (wmax, qmax, thmax) = wit
        i, j = int(wmin.argmin()), int(wmax.argmax())
        if self.best_min is None or wmin[i] < self.best_min[0]:
            self.best_min = (float(wmin[i]), qmin[i].copy(), thmin[i].copy())
        if self.best_max is None or wmax[j] > self.best_max[0]:
            self.best_max = (float(wmax[j]), qmax[j].copy(), thmax[j].copy())

    def run(self, rel_gap: float, max_cells: int) -> None:
        while True:
            wmin, wmax = self.best_min[0], self.best_max[0]
            exc = np.maximum((wmin - self.lb) / max(abs(wmin), 1e-300),
                             (self.ub - wmax) / max(abs(wmax), 1e-300))
            relw = ((self.hi - self.lo) / self.dom.width0).max(1) if self.dom.K else np.zeros(len(exc))
            todo = np.flatnonzero((exc > rel_gap) & (relw > 1e-9))
            if len(todo) == 0:
                return
            todo = todo[np.argsort(-exc[todo], kind="stable")][:_BATCH]
            if self.cells + 2 * len(todo) > max_cells:
                self.exhausted = True
                return
            self._split(todo)
            self.rounds += 1

    def _split(self, todo) -> None:
        keep = np.setdiff1d(np.arange(len(self.lo)), todo)
        lo_s, hi_s = self.lo[todo], self.hi[todo]
        sc = np.where(hi_s > lo_s, self.score[todo] + 1e-12 * (hi_s - lo_s) / self.dom.width0, -1.0)
        dim = sc.argmax(1)
        ar = np.arange(len(todo))
        mid = 0.5 * (lo_s[ar, dim] + hi_s[ar, dim])
        a_hi, b_lo = hi_s.copy(), lo_s.copy()
        a_hi[ar, dim] = mid
        b_lo[ar, dim] = mid
        new_lo, new_hi = np.concatenate([lo_s, b_lo]), np.concatenate([a_hi, hi_s])
        lb, ub, wit, score = _search_eval(self.dom, new_lo, new_hi)
        self.cells += len(new_lo)
        self.lo = np.concatenate([self.lo[keep], new_lo])
        self.hi = np.concatenate([self.hi[keep], new_hi])
        self.lb = np.concatenate([self.lb[keep], lb])
        self.ub = np.concatenate([self.ub[keep], ub])
        self.score = np.concatenate([self.score[keep], score])
        self._update(wit)


# ==============================================================================================
# Arb re-verification of one cell
# ==============================================================================================
def _fup(x) -> float:
    """A float ``>=`` every point of the arb ball ``x``."""
    u = float(x.mid()) + float(x.rad())
    for _ in range(64):
        if bool(arb(u) >= x):
            return u
        u = math.nextafter(u, math.inf) if u != 0 else 5e-324
        u = u + abs(u) * 2.0 ** -50
    raise NumericalError(f"inertia bounds: no float upper bound of {x}")


def _mr_arb(x):
    """``(a, r)`` floats with ``x`` inside ``[a - r, a + r]``."""
    x = x if isinstance(x, arb) else arb(x)
    a = float(x.mid())
    return a, _fup(abs(x - arb(a)))


def ball_positive_definite(A, n) -> bool:
    """Sylvester (n <= 2) / LDL^T pivots (n >= 3): the ball matrix ``A`` is certainly positive
    definite (every symmetric matrix it encloses is)."""
    if n == 1:
        return bool(A[0][0] > 0)
    if n == 2:
        return bool(A[0][0] > 0) and bool(A[0][0] * A[1][1] - A[0][1] * A[1][0] > 0)
    # LDL^T in ball arithmetic: every pivot certainly > 0  <=>  (all enclosed matrices) PD
    W = [list(row) for row in A]
    for k in range(n):
        piv = W[k][k]
        if not bool(piv > 0):
            return False
        for i in range(k + 1, n):
            f = W[i][k] / piv
            for j in range(k + 1, i + 1):
                W[i][j] = W[i][j] - f * W[j][k]
    return True


_ldl_pd = ball_positive_definite


def _arb_mat(F, n):
    return [[arb(float(F[a, b])) for b in range(n)] for a in range(n)]


def _psd_split_arb(W, n):
    """``(X, tau)``: arb matrix ``X`` and float ``tau`` with ``-(X + tau I) <= s W <= X + tau I``
    for all ``|s| <= 1``, proved in arb (``W`` an arb matrix with tiny radii): ``X = W`` when
    ``W + tau I`` is shown PSD (nearly semidefinite ``W``; ``tau`` doubled), else
    ``X = |W|`` with ``|W| +- W + tau I`` shown PSD, else ``X = 0``, ``tau = ||W||_F`` (Weyl)."""
    Wf = np.array([[float(W[a][b].mid()) for b in range(n)] for a in range(n)])
    Wf = 0.5 * (Wf + Wf.T)
    scale = float(np.abs(Wf).max())
    if scale == 0.0:
        zero_rad = _fup(sum((abs(W[a][b]) for a in range(n) for b in range(n)), arb(0)))
        return [[arb(0)] * n for _ in range(n)], zero_rad
    tau = 8 * n * np.finfo(float).eps * scale + 1e-300
    if np.linalg.eigvalsh(Wf)[0] >= -1e-12 * scale:
        # nearly semidefinite: W + tau I >= 0 gives -(W + 2 tau I) <= s W <= W + 2 tau I, |s| <= 1
        for _ in range(3):
            if _ldl_pd([[W[a][b] + (arb(tau) if a == b else 0) for b in range(n)] for a in range(n)], n):
                return W, 2 * tau
            tau *= 1000.0
        tau = 8 * n * np.finfo(float).eps * scale + 1e-300
    X = _abs_sym(Wf)
    Xa = _arb_mat(X, n)
    for _ in range(4):
        ta = arb(tau)
        ok = True
        for sgn in (1, -1):
            Y = [[Xa[a][b] + sgn * W[a][b] + (ta if a == b else 0) for b in range(n)] for a in range(n)]
            if not _ldl_pd(Y, n):
                ok = False
                break
        if ok:
            return Xa, tau
        tau *= 1000.0
    fro = _fup(sum((W[a][b] * W[a][b] for a in range(n) for b in range(n)), arb(0)).sqrt())
    return [[arb(0)] * n for _ in range(n)], fro


def _arb_cell_bounds(dom, lo, hi, target_lo: float, target_hi: float) -> tuple[float, float]:
    """Arb-proved ``(lower bound of lambda_min, upper bound of lambda_max)`` over one cell:
    ``(target_lo, target_hi)`` when they hold, else the cell's own (smaller / larger) values."""
    n, K = dom.n, dom.K
    zc = 0.5 * (lo + hi)
    h = np.array([_fup(max(arb(float(hi[k])) - arb(float(zc[k])), arb(float(zc[k])) - arb(float(lo[k]))))
                  for k in range(K)])
    tie = _tie_ball()
    outs = _run_cells(dom, lo, hi, ARB, lambda x: arb(float(x)), _arb_iv, lambda c: arb(float(c)),
                      tie=tie, mul=lambda f, x: arb(f) * x)

    def mr(v, L):
        a_, r_ = _mr_arb(v)
        return np.array([a_]), np.array([r_])

    A, D, G, H = _linear_model(dom, *outs, 1, mr, h[None])
    # R (entrywise, rigorous upper bounds) of everything the linear model leaves out
    Rterms = [(1.0, A[1][0])] + [(h[k], G[1][0, k]) for k in range(K)]
    Rterms += [(dom.r_aff_up[j], D[1][0, j]) for j in range(dom.m)]
    Rterms += [(dom.r_aff_up[j], h[k], H[1][0, j, k]) for j in range(dom.m) for k in range(K)]
    # the vertex matrices D_j(t) = D_j + sum_{k in S} t_k H_jk are formed in floats (below):
    # their rounding, <= (|S| + 2) 2^-52 (|D_j| + sum h_k |H_jk|) entrywise, goes into R
    S_ = dom.S
    sg = _vertex_signs(len(S_))
    Dt_f = D[0][0][None] + np.einsum("vs,s,jsab->vjab", sg, h[S_], H[0][0][:, S_]) if dom.m else \
        np.zeros((len(sg), 0, n, n))
    if dom.m and dom.vertex_affine:
        magD = (np.abs(D[0][0]) + np.einsum("s,jsab->jab", h[S_], np.abs(H[0][0][:, S_])))
        magD = magD * ((len(S_) + 2) * 2.0 ** -52) * (1 + 2.0 ** -40)
        Rterms += [(dom.r_aff_up[j], magD[j]) for j in range(dom.m)]
    Rm = np.array([[_fup(sum((_arb_prod(t[:-1]) * arb(float(t[-1][a, b])) for t in Rterms
                              if t[-1][a, b]), arb(0))) for b in range(n)] for a in range(n)])
    rho = max(_fup(sum((arb(float(x)) for x in Rm[a]), arb(0))) for a in range(n))
    ra = [arb(float(r)) for r in dom.r_aff_up]
    hk = dom.notS if dom.vertex_affine else list(range(K))
    common = [(arb(float(h[k])), G[0][0, k]) for k in dom.notS]
    common += [(ra[j] * arb(float(h[k])), H[0][0, j, k]) for j in range(dom.m) for k in hk]
    Xc, tau_c = _split_sum(common, n)
    if not dom.vertex_affine:    # D_j at the cell centre (exact floats: D[0] is a midpoint), once
        Xd, tau_d = _split_sum([(ra[j], D[0][0, j]) for j in range(dom.m)], n)
    lows, highs = [], []
    for v in range(len(sg)):
        tv = [arb(float(h[k])) * float(sg[v, i]) for i, k in enumerate(dom.S)]
        Bm = _affine_arb(A[0][0], [(tv[i], G[0][0, k]) for i, k in enumerate(dom.S)], n)
        if dom.vertex_affine:
            Djs = [(ra[j], [[arb(x) for x in row] for row in Dt_f[v, j].tolist()]) for j in range(dom.m)]
            Xv, tau_v = _split_sum(Djs, n, arb_given=True)
        else:
            Xv, tau_v = Xd, tau_d
        Xa = [[Xv[a][b] + Xc[a][b] for b in range(n)] for a in range(n)]
        tau = _fup(arb(tau_v) + arb(tau_c))
        lows.append(_prove_vertex(Bm, Xa, tau, Rm, rho, target_lo, n, lower=True))
        highs.append(_prove_vertex(Bm, Xa, tau, Rm, rho, target_hi, n, lower=False))
    return min(lows), max(highs)


def _affine_arb(M0, terms, n):
    """Arb matrix ``M0 + sum_i t_i W_i`` (``M0``, ``W_i`` float, ``t_i`` arb)."""
    out = [[arb(float(M0[a, b])) for b in range(n)] for a in range(n)]
    for t, W in terms:
        for a in range(n):
            for b in range(n):
                if W[a, b]:
                    out[a][b] += t * arb(float(W[a, b]))
    return out


def _prove_vertex(Bm, Xa, tau, Rm, rho, target, n, lower: bool) -> float:
    """Prove ``lambda_min(Bm - Xa + E) >= target`` (``lower``; ``lambda_max(Bm + Xa + E) <= target``
    otherwise) for every ``|E| <= Rm`` and the slack ``tau I``; falls back to the vertex's own
    value.  Weyl (``rho >= rho(Rm)``) first, then Gershgorin after a congruence with the float
    eigenvectors ``S`` (``S^T C S`` in arb, widened by ``|S|^T Rm |S|``)."""
    sgn = 1 if lower else -1
    C = [[sgn * Bm[a][b] - Xa[a][b] for b in range(n)] for a in range(n)]   # lower: B - X; upper: -(B + X)
    t_eff = sgn * target
    shift = arb(rho) + arb(tau)
    if _ldl_pd([[C[a][b] - ((arb(t_eff) + shift) if a == b else 0) for b in range(n)] for a in range(n)], n):
        return target
    Cf = np.array([[float(C[a][b].mid()) for b in range(n)] for a in range(n)])
    lam, S = np.linalg.eigh(0.5 * (Cf + Cf.T))
    Rt = np.abs(S).T @ Rm @ np.abs(S)
    gersh = float((lam - Rt.sum(1)).min()) - float(tau)
    own = float(_eigenbasis_bound(lam, S, Rm)) - float(tau)
    S = S[:, ::-1]                       # the smallest eigen-direction last in the LDL^T
    scale = max(abs(own), abs(float(lam[-1])), 1e-300)
    cands = [t_eff] if own >= t_eff else []
    cands += [own - _MARGIN_REL * 100 ** k * scale for k in range(3)]
    cands += [own - 0.01 * (own - gersh) - _MARGIN_REL * scale, gersh - _MARGIN_REL * scale,
              gersh - _MARGIN_REL * 1e4 * scale]
    Sa = [[arb(float(S[a, b])) for b in range(n)] for a in range(n)]
    Sabs = [[abs(x) for x in row] for row in Sa]
    Ra = [[arb(float(Rm[a, b])) for b in range(n)] for a in range(n)]
    # |S|^T R |S| (arb, rigorous) and S^T C S
    RS = _matmul(Ra, Sabs, n)
    Rt_a = _matmul(_transpose(Sabs, n), RS, n)
    CS = _matmul(C, Sa, n)
    StCS = _matmul(_transpose(Sa, n), CS, n)
    StS = _matmul(_transpose(Sa, n), Sa, n)
    for mu in cands:
        mu_a = arb(mu) + arb(tau)
        Y = [[StCS[a][b] - mu_a * StS[a][b] + arb(0, _fup(Rt_a[a][b])) for b in range(n)]
             for a in range(n)]
        if _ldl_pd(Y, n):
            return float(sgn * mu)
    return -math.inf if lower else math.inf


def _matmul(X, Y, n):
    """Ball matrix product (FLINT's ``arb_mat`` multiplication: rigorous, in C)."""
    P = arb_mat(X) * arb_mat(Y)
    return [[P[a, b] for b in range(n)] for a in range(n)]


def _transpose(X, n):
    return [[X[b][a] for b in range(n)] for a in range(n)]


def _arb_prod(fs):
    out = arb(1)
    for f in fs:
        out = out * arb(float(f))
    return out


def _split_sum(terms, n, arb_given=False):
    """``(X, tau)``: arb matrix ``X`` and float ``tau`` with ``-(X + tau I) <= sum_i s_i W_i <=
    X + tau I`` for all ``|s_i| <= 1``; ``terms`` are ``(scale (arb), W)`` with ``W`` float (or arb
    matrices when ``arb_given``); every part is shown in arb by :func:`_psd_split_arb`."""
    X = [[arb(0)] * n for _ in range(n)]
    tau = 0.0
    for sc, Wm in terms:
        if arb_given:
            W = [[sc * Wm[a][b] for b in range(n)] for a in range(n)]
        else:
            if not np.any(Wm):
                continue
            W = [[sc * arb(float(Wm[a, b])) for b in range(n)] for a in range(n)]
        Xw, tw = _psd_split_arb(W, n)
        for a in range(n):
            for b in range(n):
                X[a][b] += Xw[a][b]
        tau = _fup(arb(tau) + arb(tw))
    return X, tau


def _arb_iv(lo, hi):
    lo, hi = float(lo), float(hi)
    return arb(lo) if lo == hi else arb(lo).union(arb(hi))


def _assemble_mr(vals, n):
    Am, Ar = np.zeros((n, n)), np.zeros((n, n))
    for (a, b), v in zip(_upper(n), vals, strict=True):
        m_, r_ = _mr_arb(v)
        Am[a, b] = Am[b, a] = m_
        Ar[a, b] = Ar[b, a] = r_
    return Am, Ar


# ==============================================================================================
# Entry point
# ==============================================================================================
def _flo(x) -> float:
    """A float ``<=`` every point of the arb ball ``x``."""
    return -_fup(-x)


def tube_q_boxes(trajectory, E, *, pieces: int = 64) -> list:
    """Joint boxes covering the tube ``{q_d(t) + e : t in t_range, |e_i| <= E_i}``.

    ``t_range`` is cut into ``pieces`` equal intervals; on each, ``q_d`` is enclosed in arb
    (:func:`rctc.expr.enclose`, outward rounded) and widened by ``E`` (rounded outward), so the
    union of the boxes contains the tube.  Use with ``q_boxes=`` of :func:`program_inertia_bounds`.
    """
    from rctc.expr import enclose
    if isinstance(pieces, bool) or not isinstance(pieces, (int, np.integer)) or not 1 <= pieces <= 65536:
        raise InputError("pieces", "an integer in [1, 65536]", pieces)
    n = trajectory.n
    E = np.broadcast_to(np.asarray(E, dtype=float), (n,))
    if not np.all(np.isfinite(E)) or np.any(E < 0):
        raise InputError("tube.E", f"{n} finite non-negative half-widths", E.tolist())
    t0, t1 = (float(x) for x in trajectory.t_range)
    edges = [t0 + (t1 - t0) * k / pieces for k in range(pieces)] + [t1]
    boxes = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        lo, hi = np.empty(n), np.empty(n)
        for i, e in enumerate(trajectory.sym[0]):
            ball = enclose(e, a, b)
            if not ball.is_finite():
                raise NumericalError(f"tube_q_boxes: q_d[{i}] has no finite enclosure on [{a}, {b}]")
            lo[i] = _flo(ball - arb(float(E[i])))
            hi[i] = _fup(ball + arb(float(E[i])))
        boxes.append((lo, hi))
    return boxes


def program_inertia_bounds(model, box=None, *, nominal_only: bool = False, rel_gap: float = 0.01,
                           work_budget: int = DEFAULT_INERTIA_WORK, q_boxes=None):
    """Certified ``mu_min I <= M(q, theta) <= mu_max I`` over joint boxes x the parameter box.

    Parameters
    ----------
    model : rctc.model.interface.DynamicsModel
        Any model (planar, URDF, ...); ``M`` comes from ``model.dynamics``.
    box : ParameterBox, optional
        Over ``model.parameter_names``; ``None`` (or ``nominal_only``): ``theta`` fixed at the box's
        nominal values (or ``model.theta0``).
    rel_gap : float
        Target relative gap between the certified bounds and the attained (witness) eigenvalues.
    work_budget : int
        Cells the branch and bound may evaluate (deterministic work units, no wall clock).
    q_boxes : list of (lo (n,), hi (n,)), optional
        Joint boxes (default: the model's joint ranges).

    Returns
    -------
    rctc.bound.inertia.InertiaBoundsResult
        ``solver_stats["method"] == "program"``.
    """
    t0 = time.perf_counter()
    if isinstance(rel_gap, bool) or not (isinstance(rel_gap, (int, float)) and 0 < rel_gap < 1):
        raise InputError("rel_gap", "a number in (0, 1)", rel_gap)
    if isinstance(work_budget, bool) or not isinstance(work_budget, (int, np.integer)) or work_budget < 1:
        raise InputError("inertia.work_budget", "a positive integer (cells)", work_budget)
    dom = _Domain(model, box, nominal_only, q_boxes)
    bb = _Search(dom)
    bb.run(float(rel_gap), int(work_budget))
    t_search = time.perf_counter() - t0
    t1 = time.perf_counter()
    scale = max(abs(float(bb.lb.min())), abs(float(bb.ub.max())), 1e-300)
    target_lo = float(bb.lb.min()) - 1e-9 * scale
    target_hi = float(bb.ub.max()) + 1e-9 * scale
    mu_lo, mu_hi = target_lo, target_hi
    w_min, w_max = bb.best_min[0], bb.best_max[0]
    # a search bound <= 0 cannot become a certificate: skip the arb pass (inconclusive either way)
    skip = not target_lo > 0
    if not skip:
        for lo, hi in zip(bb.lo, bb.hi, strict=True):
            a, b = _arb_cell_bounds(dom, lo, hi, target_lo, target_hi)
            mu_lo, mu_hi = min(mu_lo, a), max(mu_hi, b)
    t_verify = time.perf_counter() - t1
    verified = (not skip) and math.isfinite(mu_lo) and math.isfinite(mu_hi)
    if verified and (w_min < mu_lo or w_max > mu_hi):
        raise NumericalError(f"inertia bounds: attained eigenvalue outside the proved bounds "
                             f"(witness {w_min!r} / {w_max!r} vs [{mu_lo!r}, {mu_hi!r}]); please report")
    gap_min = (w_min - mu_lo) / abs(w_min) if w_min != 0 else math.inf
    gap_max = (mu_hi - w_max) / abs(w_max) if w_max != 0 else math.inf
    nominal = dom.use_box is None
    what = "nominal M0" if nominal else "M over the box"
    dom_txt = "the joint ranges" if q_boxes is None else f"{len(q_boxes)} joint boxes"
    if w_min <= 0:
        status, msg = "not_certified", (f"{what}: M is not positive definite at a real point "
                                        f"(lambda_min = {w_min:.6g})")
    elif skip:
        status, msg = "inconclusive", (
            f"{what}: the search bound {mu_lo:.6g} <= 0 (not re-proved in arb; attained minimum "
            f"{w_min:.6g} > 0)" + ("; cell budget exhausted (raise inertia.work_budget)"
                                   if bb.exhausted else ""))
    elif not verified:
        status, msg = "inaccurate", f"{what}: a cell could not be re-proved in arb; bounds not certified"
    elif mu_lo <= 0:
        status, msg = "inconclusive", (
            f"{what}: proved mu_min = {mu_lo:.6g} <= 0 only, attained minimum {w_min:.6g} > 0"
            + ("; cell budget exhausted (raise inertia.work_budget)" if bb.exhausted else ""))
    else:
        status = "certified"
        msg = (f"{what}: {mu_lo:.6g} I <= M <= {mu_hi:.6g} I for all q in {dom_txt}"
               + ("" if nominal else " and all parameters in the box")
               + f" (polynomial method, {len(bb.lo)} cells re-proved in arb; gaps to attained values "
               f"{gap_min:.2%} / {gap_max:.2%})")
        if bb.exhausted:
            msg += "; cell budget exhausted, gap above target"
    names = tuple(model.parameter_names)

    def wit(best):
        val, q, th = best
        return {"value": float(val), "q": [float(x) for x in q],
                "theta": {nm: float(v) for nm, v in zip(names, th, strict=True)}}

    stats = {"method": "program", "solver": "mean-value form + PSD split + vertex enumeration",
             "leaves": int(len(bb.lo)), "cells_evaluated": int(bb.cells), "iterations": bb.rounds,
             "budget_exhausted": bool(bb.exhausted), "work_budget": int(work_budget),
             "split_coordinates": list(dom.z_names), "enumerated": [dom.z_names[k] for k in dom.S],
             "affine_parameters": list(dom.aff_names),
             "verification": "arb ball arithmetic, LDL^T pivots", "verified": bool(verified),
             "time_branch_and_bound_s": round(t_search, 4), "time_verify_s": round(t_verify, 4),
             "time_total_s": round(time.perf_counter() - t0, 4)}
    margins = {"safety_rel": _MARGIN_REL, "gap_min": float(gap_min), "gap_max": float(gap_max)}
    return InertiaBoundsResult(status, msg, float(mu_lo), float(mu_hi), margins, stats,
                               wit(bb.best_min), wit(bb.best_max), nominal)
