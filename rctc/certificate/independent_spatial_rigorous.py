"""The verifier's own rigorous re-check of a URDF certificate's partition (issue 12).

:func:`partition_upper_bounds` recomputes ``U_i >= sup |rho_i|`` of a URDF certificate from its
recorded partition with a formulation of the arm's dynamics of its own -- not rctc's
``rctc.model.spatial`` (CRBA / RNEA / regressor), not ``rctc.bound.program_build`` and not rctc's
``Program`` compiler (nothing of :mod:`rctc.model`, :mod:`rctc.bound`, :mod:`rctc.problem` or
:mod:`rctc.sim` is imported; tests/test_independent_spatial_rigorous.py scans for it):

* the chain is the one Pinocchio parsed from the re-read, hash-checked URDF bytes
  (:class:`rctc.certificate.independent_spatial.PinArm`: joint placements, joint axes from the
  motion subspace at the neutral configuration, the tip frame); Pinocchio's doubles are taken as
  exact numbers (the generator rounds placements to the nearest exactly orthogonal rational
  rotation: the two chains differ by a few ulps, far below the 1e-3 confirmation tolerance);
* forward kinematics with rotation matrices and origins in the base frame (Rodrigues for the
  joint rotation), link COM Jacobians ``J_v`` and angular Jacobians ``J_w``;
* ``M = sum_l m_l J_v^T J_v + (R_l^T J_w)^T I_l (R_l^T J_w)`` (``I_l`` about the COM in the
  link's joint frame) plus the payload point mass ``mp`` at ``cp`` (tip-frame coordinates);
  ``G = g sum_l m_l (J_v)_z`` (gravity ``g`` along ``-z`` of the base);
* the Christoffel term from ``M`` alone,
  ``C(q, dq) v = 1/2 dM[dq] v + 1/2 dM[v] dq - 1/2 grad_q (dq^T M v)``, the partial derivatives
  of ``M`` by forward-mode duals (:class:`Dual`, this module's own) over arb;
* friction ``v_i dq_i + p_i sigma_i`` with the shared sign ``sigma_i`` and the disturbance bound
  ``d_i`` as in DESIGN.md "Closed loop"::

    rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0),
    q = q_d + e, dq = dq_d + de, dq_r = dq_d - gamma e, ddq_r = ddq_d - gamma de.

Enclosure on a box ``Z`` of the partition dims ``z = (t, x_N, e, de)`` (plus, if any, uncertain
parameters that are neither dims nor affine: extra interval dims, split only when refining).
The uncertain parameters ``x_L`` that are not dims enter rho affinely (masses, inertias,
friction, payload mass, and what is tied to them; checked by name kind here: for fixed COMs,
offsets and g, ``M`` and ``G`` are linear in ``(m, I, mp)``).  With ``z_c`` the box centre and
``x_c`` the centre of the ``x_L`` box (half-widths ``r``)::

    rho(z, x, s) = rho(z_c, x, s) + grad_z rho(xi, x, s) (z - z_c)        (mean value in z)
    sup |rho_i| <= |f_i(z_c)| + sum_k |a_ik(z_c)| r_k + |grad_z rho_i(Z, X, S) . (Z - z_c)| + d_i

where ``f = rho(z_c, x_c)`` and ``a_ik = d rho_i / d x_k`` (x-duals at the centre: exact, rho is
affine in ``x_L``), ``grad_z`` by z-duals over the whole box with ``x_L`` as intervals, and
``S`` the sign set of ``dq`` on the box (+-1 where the enclosure of ``dq_i`` has one sign, else
``[-1, 1]``).  Face (monotonicity) tokens of the code are re-proved with the same enclosures
(rho_i of one sign on the box, its sign fixed, the partial derivative of one sign); where that
fails the box is bounded as a leaf.  A leaf above its target is bisected (largest
``radius x |partial derivative|`` first) within a work budget of box evaluations, as the planar
re-check (:mod:`rctc.certificate.independent_rho`) does.  Deterministic: no wall clock.

Uncertain COMs (and offsets, g) that the partition does not split (the generator treats COMs
through relaxed first moments) are extra interval dims here: first-order in them, split when
refining (arm3 with COMs +-5 mm: 2-4 % above U unrefined, confirmed after ~1700 refinements).

Two evaluation paths, both rigorous, the same formulas and dual levels
(:func:`partition_upper_bounds` ``method=``):

* ``"batch"`` (default, what verify runs): every box of the partition at once.  The scalars are
  :class:`IV` -- intervals over NumPy arrays (one element per cell), every operation rounded
  outward (a double result of one correctly rounded operation moved by ``2^-51 |x| + 2^-1021``;
  ``sin`` / ``cos`` from the end values inflated by ``8 ulp(1)``, +-1 wherever an extremum may lie
  in the interval, ``[-1, 1]`` for wide or huge arguments); the trajectory (arb, per distinct
  t-interval) and the chain's constants enter as outward-rounded intervals.  The tree is decoded
  first (face prefixes need their box's enclosure: decoded round by round), the boxes are
  evaluated in batches of ``chunk`` cells, and leaves above their target are bisected breadth
  first in a fixed order (joint, leaf), 2 box evaluations per split within the budget.
* ``"arb"``: box by box over python-flint arb (the reference; the walker of
  :mod:`rctc.certificate.independent_rho`).  IV is often a little tighter than arb's midpoint-radius
  balls on wide products; both are enclosures (tests compare them and Pinocchio samples).

The batch path also reports, per joint, a value *attained*: ``|rho_i| + d_i`` at the centre of an
evaluated box inside the true domain, the affine parameters at their worst vertex (``|f| + sum_k
|a_k| r_k`` rounded down: a rigorous lower bound of ``sup |rho_i| + d_i``).  Verify's verdict
(:mod:`rctc.certificate.verify.upper_bounds`): an own enclosure above ``U_i (1 + 1e-3)`` (or above
``k_i`` of a certified verdict) after the refinement budget means "could not confirm" --
the check is ``Unconfirmed`` and verify says inconclusive (exit 4) -- unless the attained value
(or an independent Pinocchio sample) exceeds the claim: that is a counterexample, invalid (exit 1).

Cost (CPU time on the shared, loaded 2-core machine; ``analysis/bench_verify_recheck.py``,
reports/benchmarks.md, one run, 1024 random cells, COMs as interval dims): arm3 47 -> 1.2 ms per
box (38x), UR5 337 -> 11.4 ms (30x), Panda + payload 624 -> 19.2 ms (33x).  The shipped UR5
example's certificate (2839 leaves over 6 joints, COMs relaxed to moments): 4727 boxes (3122 by
refinement, budget 4000 not exhausted), every U_i confirmed within 1e-3, 240 s CPU; without the
moment relaxation joints 4 and 5 stayed 8-12 % above U after the 4000 refinements (inconclusive).
"""
from __future__ import annotations

import functools

import numpy as np

from rctc.certificate import independent_spatial as isp
from rctc.certificate.independent_rho import (
    _evaluate_code,
    _float_up,
    _iv,
    _lambdify_arb,
    _parse_trajectory,
    _req,
    partition_domain,
)
from rctc.errors import InputError, NumericalError

__all__ = ["Dual", "OwnArm", "own_arm", "partition_upper_bounds", "AFFINE_KINDS"]

#: parameter kinds in which rho is affine (for fixed COMs, offsets and g)
AFFINE_KINDS = ("m", "I", "v", "p", "mp")
_INERTIA_KEYS = ("xx", "xy", "xz", "yy", "yz", "zz")
#: dual levels, inner to outer: the parameter tangents (x), two t-tangents (the second derivative
#: in t), the box tangents (z) and q (the Christoffel term)
_LX, _LT1, _LT2, _LZ, _LQ = 1, 2, 3, 4, 5
#: cells per NumPy batch (memory ~0.5 GB per 1000 cells on UR5; the CPU per cell falls with size)
BATCH_CELLS = 1024


def _arb():
    from flint import arb
    return arb


# ----------------------------------------------------------------------------------------------
# forward-mode duals over any scalar (arb, float, or a dual of a lower level)
# ----------------------------------------------------------------------------------------------
class Dual:
    """``val + sum_k d[k] eps_k`` at nesting level ``lvl`` (a higher level is outer: its value
    and tangents may be duals of a lower level).  Tangent dicts are never mutated after
    construction (they are shared between values)."""

    __slots__ = ("lvl", "v", "d")

    def __init__(self, lvl: int, v, d: dict):
        self.lvl, self.v, self.d = lvl, v, d

    def __add__(self, o):
        if isinstance(o, Dual):
            if o.lvl == self.lvl:
                d = dict(self.d)
                for k, t in o.d.items():
                    d[k] = d[k] + t if k in d else t
                return Dual(self.lvl, self.v + o.v, d)
            if o.lvl > self.lvl:
                return Dual(o.lvl, self + o.v, o.d)
        return Dual(self.lvl, self.v + o, self.d)

    __radd__ = __add__

    def __neg__(self):
        return Dual(self.lvl, -self.v, {k: -t for k, t in self.d.items()})

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, Dual):
            if o.lvl == self.lvl:
                a, b = self.v, o.v
                d = {k: t * b for k, t in self.d.items()}
                for k, t in o.d.items():
                    d[k] = d[k] + a * t if k in d else a * t
                return Dual(self.lvl, a * b, d)
            if o.lvl > self.lvl:
                return Dual(o.lvl, self * o.v, {k: self * t for k, t in o.d.items()})
        return Dual(self.lvl, self.v * o, {k: t * o for k, t in self.d.items()})

    __rmul__ = __mul__


def _sincos(x):
    """``(sin x, cos x)`` of an arb or a dual."""
    if isinstance(x, Dual):
        s, c = _sincos(x.v)
        return (Dual(x.lvl, s, {k: c * t for k, t in x.d.items()}),
                Dual(x.lvl, c, {k: -(s * t) for k, t in x.d.items()}))
    return x.sin(), x.cos()


def _is0(x) -> bool:
    return type(x) is int and x == 0


def _mul(a, b):
    """``a * b`` skipping exact integer 0 / 1 (structural zeros of the geometry)."""
    if type(a) is int:
        return 0 if a == 0 else (b if a == 1 else a * b)
    if type(b) is int:
        return 0 if b == 0 else (a if b == 1 else a * b)
    return a * b


def _add(a, b):
    if _is0(a):
        return b
    if _is0(b):
        return a
    return a + b


def _dot(u, v):
    s = 0
    for a, b in zip(u, v, strict=True):
        s = _add(s, _mul(a, b))
    return s


def _matvec(R, v):
    return [_dot(row, v) for row in R]


def _tmatvec(R, v):
    """``R^T v``."""
    return [_dot([R[0][k], R[1][k], R[2][k]], v) for k in range(3)]


def _matmul(A, B):
    return [[_dot(A[i], [B[0][j], B[1][j], B[2][j]]) for j in range(3)] for i in range(3)]


def _sub(a, b):
    if _is0(b):
        return a
    if _is0(a):
        return -b
    return a - b


def _cross(a, b):
    return [_sub(_mul(a[1], b[2]), _mul(a[2], b[1])),
            _sub(_mul(a[2], b[0]), _mul(a[0], b[2])),
            _sub(_mul(a[0], b[1]), _mul(a[1], b[0]))]


def _arb_const(x: float):
    """A Pinocchio double as an exact constant (integers 0 / 1 kept structural)."""
    x = float(x)
    if x == 0.0:
        return 0
    if x == 1.0:
        return 1
    return _arb()(x)


# ----------------------------------------------------------------------------------------------
# the arm (from the verifier's Pinocchio parse of the re-read URDF)
# ----------------------------------------------------------------------------------------------
class OwnArm:
    """The chain's constants, read from :class:`~rctc.certificate.independent_spatial.PinArm`'s
    parsed (locked-joints-reduced) Pinocchio model: per joint the kind (``"R"``/``"P"``), the
    unit axis in the joint frame, the placement in the parent joint frame; the tip frame's
    placement in the last joint frame; which joints carry offsets, whether a payload is modelled.
    """

    def __init__(self, arm, const=None):
        import pinocchio as pin

        _const = _arb_const if const is None else const
        self.half = _const(0.5)
        m = arm.base
        self.source = arm
        self.n = n = arm.n
        self.joints = list(arm.joints)
        self.kind, self.axis, self.Rpl, self.ppl = [], [], [], []
        for j in range(1, m.njoints):
            if m.parents[j] != j - 1:
                raise isp.UrdfMismatch("config.model.joints", "not a serial chain (joint "
                                       f"{m.names[j]!r} does not follow the previous joint)")
            jm = m.joints[j]
            jd = jm.createData()
            jm.calc(jd, pin.neutral(m))
            S = np.array(jd.S, dtype=float).ravel()    # motion subspace: linear, then angular
            lin, ang = S[:3], S[3:]
            if np.all(lin == 0) and np.any(ang != 0):
                self.kind.append("R")
                ax = ang
            elif np.all(ang == 0) and np.any(lin != 0):
                self.kind.append("P")
                ax = lin
            else:
                raise isp.UrdfMismatch("config.model.joints", f"joint {m.names[j]!r}: neither "
                                       f"revolute nor prismatic (S = {S.tolist()})")
            self.axis.append([_const(x) for x in ax])
            pl = arm.placements[j]
            self.Rpl.append([[_const(x) for x in row] for row in np.asarray(pl.rotation, float)])
            self.ppl.append([_const(x) for x in np.asarray(pl.translation, float)])
        fr = m.frames[m.getFrameId(arm.tip)]
        if arm.payload and int(fr.parentJoint) != n:
            raise isp.UrdfMismatch("config.model.tip", f"the tip frame {arm.tip!r} is not attached "
                                   "to the last joint")
        tp = arm.tip_placement
        self.Rtip = [[_const(x) for x in row] for row in np.asarray(tp.rotation, float)]
        self.ptip = [_const(x) for x in np.asarray(tp.translation, float)]
        self.payload = bool(arm.payload)
        self.offsets = [int(i) for i in arm.offsets]
        self.K = []   # [a]_x per joint and its square (Rodrigues)
        for a in self.axis:
            K = [[0, _neg(a[2]), a[1]], [a[2], 0, _neg(a[0])], [_neg(a[1]), a[0], 0]]
            self.K.append((K, _matmul(K, K)))

    # -- kinematics -------------------------------------------------------------------------
    def frames(self, q, par):
        """Per joint ``(R, o, z)``: the joint frame's rotation and origin after the joint (base
        frame) and the joint axis in the base frame."""
        R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        p = [0, 0, 0]
        out = []
        for j in range(self.n):
            t = self.ppl[j]
            if (j + 1) in self.offsets:
                t = [_add(t[k], par[f"d{j + 1}{'xyz'[k]}"]) for k in range(3)]
            p = [_add(p[k], x) for k, x in enumerate(_matvec(R, t))]
            R = _matmul(R, self.Rpl[j])
            z = _matvec(R, self.axis[j])
            if self.kind[j] == "R":
                s, c = _sincos(q[j])
                K, K2 = self.K[j]
                omc = 1 - c
                Rj = [[_add(_add(1 if a == b else 0, _mul(s, K[a][b])), _mul(omc, K2[a][b]))
                       for b in range(3)] for a in range(3)]
                R = _matmul(R, Rj)
            else:
                p = [_add(p[k], _mul(z[k], q[j])) for k in range(3)]
            out.append((R, p, z))
        return out

    def _jv(self, fr, point, upto):
        """Columns ``0..upto`` of the linear-velocity Jacobian of a point fixed to body ``upto``."""
        cols = []
        for j in range(upto + 1):
            _, o, z = fr[j]
            if self.kind[j] == "R":
                cols.append(_cross(z, [_sub(point[k], o[k]) for k in range(3)]))
            else:
                cols.append(z)
        return cols

    def mass_gravity(self, fr, par, shared=None):
        """``M`` (n x n, symmetric) and ``G`` (n) for the parameter dict ``par``.  ``shared``: a
        dict reused between calls on the same frames ``fr`` (true and nominal parameters): the
        parameter-free parts (COM Jacobians and their dot products for the same COM objects,
        body-frame angular Jacobians) are computed once; the numbers are the same."""
        n = self.n
        M = [[0] * n for _ in range(n)]
        G = [0] * n
        g = par["g"]
        shared = {} if shared is None else shared

        def point_mass(mass, where, upto):
            key = ("pt", upto) + tuple(id(x) for x in where) + (id(fr),)
            body = n - 1 if upto == -1 else upto
            hit = shared.get(key)
            if hit is None:
                Jv = self._jv(fr, self._point(fr, where, upto), body)
                dots = {(a, b): _dot(Jv[a], Jv[b]) for a in range(body + 1) for b in range(a, body + 1)}
                hit = shared[key] = (Jv, dots, where)     # ``where`` kept alive: ids stay valid
            Jv, dots, _ = hit
            mg = _mul(mass, g)
            for a in range(body + 1):
                G[a] = _add(G[a], _mul(mg, Jv[a][2]))
                for b in range(a, body + 1):
                    M[a][b] = _add(M[a][b], _mul(mass, dots[a, b]))

        for l in range(n):
            if f"h{l + 1}x" in par:      # first moments h = m c and P = m (|c|^2 1 - c c^T)
                self._moments(fr, par, l, M, G, g, shared)
                I6 = [_add(par[f"I{l + 1}{k}"], par[f"P{l + 1}{k}"]) for k in _INERTIA_KEYS]
            else:
                point_mass(par[f"m{l + 1}"], [par[f"c{l + 1}{a}"] for a in "xyz"], l)
                I6 = [par[f"I{l + 1}{k}"] for k in _INERTIA_KEYS]
            # rotational part: body-frame angular Jacobian columns R^T z_j (revolute joints)
            Ic = [[I6[0], I6[1], I6[2]], [I6[1], I6[3], I6[4]], [I6[2], I6[4], I6[5]]]
            key = ("jb", l, id(fr))
            if key not in shared:
                R = fr[l][0]
                shared[key] = [(_tmatvec(R, fr[j][2]) if self.kind[j] == "R" else None)
                               for j in range(l + 1)]
            Jb = shared[key]
            IJ = [None if w is None else _matvec(Ic, w) for w in Jb]
            for a in range(l + 1):
                if Jb[a] is None:
                    continue
                for b in range(a, l + 1):
                    if Jb[b] is not None:
                        M[a][b] = _add(M[a][b], _dot(Jb[a], IJ[b]))
        if self.payload:
            point_mass(par["mp"], [par[f"cp{a}"] for a in "xyz"], -1)
        for a in range(n):
            for b in range(a):
                M[a][b] = M[b][a]
        return M, G

    def _moments(self, fr, par, l, M, G, g, shared):
        """Body ``l`` in its standard inertial parameters about the joint frame's origin ``o``:
        mass ``m``, first moment ``h = m c`` (joint-frame coordinates); the part ``P`` of the
        rotational inertia is added by the caller.  ``T = 1/2 m |v_o|^2 + v_o . (w x R h) +
        1/2 w^T R (I_c + P) R^T w``, ``V = g (m o_z + (R h)_z)``: linear in ``(m, h, P)``."""
        m = par[f"m{l + 1}"]
        h = [par[f"h{l + 1}{a}"] for a in "xyz"]
        R, o, _ = fr[l]
        key = ("org", l, id(fr))
        hit = shared.get(key)
        if hit is None:
            Jo = self._jv(fr, o, l)
            dots = {(a, b): _dot(Jo[a], Jo[b]) for a in range(l + 1) for b in range(a, l + 1)}
            W = [fr[j][2] if self.kind[j] == "R" else None for j in range(l + 1)]
            hit = shared[key] = (Jo, dots, W)
        Jo, dots, W = hit
        Rh = _matvec(R, h)
        X = [None if W[a] is None else _cross(W[a], Rh) for a in range(l + 1)]
        for a in range(l + 1):
            ga = _mul(m, Jo[a][2])
            if X[a] is not None:
                ga = _add(ga, X[a][2])
            G[a] = _add(G[a], _mul(g, ga))
            for b in range(a, l + 1):
                v = _mul(m, dots[a, b])
                if X[b] is not None:
                    v = _add(v, _dot(Jo[a], X[b]))
                if X[a] is not None:
                    v = _add(v, _dot(Jo[b], X[a]))
                M[a][b] = _add(M[a][b], v)

    def _point(self, fr, where, upto):
        """Base-frame position of a point given in body ``upto``'s frame (``upto = -1``: the
        payload, ``where`` in the tip frame)."""
        if upto == -1:
            R, o, _ = fr[self.n - 1]
            where = [_add(x, self.ptip[k]) for k, x in enumerate(_matvec(self.Rtip, where))]
        else:
            R, o, _ = fr[upto]
        return [_add(o[k], x) for k, x in enumerate(_matvec(R, where))]

    def tau(self, q, dq, v, acc, par, frames=None, shared=None):
        """``M(q) acc + C(q, dq) v + G(q)`` (no friction) for the parameters ``par``; ``C`` the
        Christoffel factorisation from ``M`` alone (q-duals give ``dM/dq_k``)."""
        n = self.n
        qq = [Dual(_LQ, q[k], {k: 1}) for k in range(n)]
        fr = self.frames(qq, par) if frames is None else frames
        Mq, Gq = self.mass_gravity(fr, par, shared)
        M = [[_qval(x) for x in row] for row in Mq]
        dM = [[[_qtan(x, k) for x in row] for row in Mq] for k in range(n)]   # dM[k][i][j]
        w = [[_mul(dq[k], v[j]) for k in range(n)] for j in range(n)]          # w[j][k]
        out = []
        for i in range(n):
            r = _add(_qval(Gq[i]), _dot(M[i], acc))
            cv = 0
            for j in range(n):
                for k in range(n):
                    ch = _sub(_add(dM[k][i][j], dM[j][i][k]), dM[i][j][k])
                    if not _is0(ch):
                        cv = _add(cv, _mul(ch, w[j][k]))
            out.append(_add(r, _mul(self.half, cv)) if not _is0(cv) else r)
        return out

    def frames_q(self, q, par):
        """:meth:`frames` on q-duals (to share between two :meth:`tau` calls)."""
        return self.frames([Dual(_LQ, q[k], {k: 1}) for k in range(self.n)], par)


def _neg(x):
    return 0 if _is0(x) else -x


@functools.lru_cache(maxsize=1)
def _half():
    return _arb()(0.5)


def _level(x, lvl, k=0):
    """``(value, tangent k)`` of ``x`` at dual level ``lvl`` (a constant there: ``(x, 0)``)."""
    if isinstance(x, Dual) and x.lvl == lvl:
        return x.v, x.d.get(k, 0)
    return x, 0


def _xparts(x, nx):
    """``(value as arb, [d/dx_k])`` of an x-dual (or a constant)."""
    v, _ = _level(x, _LX)
    tan = [x.d.get(k, 0) for k in range(nx)] if isinstance(x, Dual) and x.lvl == _LX else [0] * nx
    return _arb()(v), tan


def _combine(gx, dev, dims, nx):
    """``(sum_j g_j dev_j, [sum_j g_jk dev_j])`` over ``dims`` for x-parts ``gx[j] = (g_j, [g_jk])``."""
    arb = _arb()
    v = arb(0)
    t = [arb(0)] * nx
    for j in dims:
        gv, gt = gx[j]
        v = v + gv * dev[j]
        for k in range(nx):
            if not _is0(gt[k]):
                t[k] = t[k] + gt[k] * dev[j]
    return v, t


def _tseries(tr, k, n, levels):
    """Output ``k`` of the trajectory (``q_d, dq_d, ddq_d``; ``tr`` holds the derivatives in
    blocks of ``n``) as nested t-duals (outer level first): one level carries ``d/dt``, two
    levels the second derivative."""
    if len(levels) == 1:
        return Dual(levels[0], tr[k], {0: tr[k + n]})
    return Dual(levels[0], _tseries(tr, k, n, levels[1:]), {0: _tseries(tr, k + n, n, levels[1:])})


def _qval(x):
    return x.v if isinstance(x, Dual) and x.lvl == _LQ else x


def _qtan(x, k):
    return x.d.get(k, 0) if isinstance(x, Dual) and x.lvl == _LQ else 0


def own_arm(config: dict, base_dirs=()) -> OwnArm:
    """The verifier's own chain of the recorded arm (the URDF re-read and hash-checked by
    :func:`rctc.certificate.independent_spatial.pin_arm`)."""
    return _own_arm_of(isp.pin_arm(config, base_dirs))


@functools.lru_cache(maxsize=8)
def _own_arm_of(arm) -> OwnArm:
    return OwnArm(arm)


# ----------------------------------------------------------------------------------------------
# parameters, trajectory
# ----------------------------------------------------------------------------------------------
def _kind(name: str) -> str:
    if name == "mp":
        return "mp"
    for k in ("cp", "m", "c", "I", "v", "p", "d"):
        if name.startswith(k) and name[len(k):len(k) + 1].isdigit():
            return k
    return name


def _tie_closure(name: str, ties: dict) -> list:
    out, frontier = [], [name]
    while frontier:
        src = frontier.pop()
        for k, (s, _f) in ties.items():
            if s == src and k not in out:
                out.append(k)
                frontier.append(k)
    return out


def true_parameters(names, nominal: dict, ties: dict, values: dict) -> dict:
    """The true parameters: ``values`` (uncertain ones), ties ``theta[k] = factor * theta[src]``
    (recursively), the recorded nominal value otherwise; ``nominal`` / ``ties`` hold arb."""
    memo: dict = {}

    def value(nm, depth=0):
        if nm not in memo:
            if depth > len(names):
                raise InputError("config.uncertainty.ties", "ties without cycles", nm)
            if nm in values:
                memo[nm] = values[nm]
            elif nm in ties:
                src, fac = ties[nm]
                memo[nm] = _mul(fac, value(src, depth + 1))
            else:
                memo[nm] = nominal[nm]
        return memo[nm]

    return {nm: value(nm) for nm in names}


@functools.lru_cache(maxsize=16)
def _trajectory(exprs: tuple):
    import sympy as sp

    ex, tsym = _parse_trajectory(exprs)
    d1 = [sp.diff(x, tsym) for x in ex]
    d2 = [sp.diff(x, tsym) for x in d1]
    d3 = [sp.diff(x, tsym) for x in d2]
    d4 = [sp.diff(x, tsym) for x in d3]
    return _lambdify_arb([tsym], list(ex) + d1 + d2 + d3 + d4)


# ----------------------------------------------------------------------------------------------
# the cell evaluator
# ----------------------------------------------------------------------------------------------
class _Setup:
    """Everything the evaluator needs from the config and the partition (all numbers arb)."""


def _prepare(config: dict, partition: dict, base_dirs) -> _Setup:
    arb = _arb()
    if not isinstance(partition, dict):
        raise InputError("partition", "a dict recorded by bound_mismatch", type(partition).__name__)
    mc = config["model"]
    arm = own_arm(config, base_dirs)
    n = arm.n
    names = list(mc["parameters"])
    unc = config["uncertainty"]["absolute"]
    for nm in unc:
        if nm not in mc["parameters"]:
            raise InputError(f"config.uncertainty.absolute.{nm}", "a parameter of the model", nm)
    ties = {}
    for k, v in config["uncertainty"].get("ties", {}).items():
        if k not in mc["parameters"] or not isinstance(v, (list, tuple)) or len(v) != 2 \
                or v[0] not in mc["parameters"]:
            raise InputError(f"config.uncertainty.ties.{k}", "[source parameter, factor]", v)
        ties[k] = (v[0], arb(float(v[1])))
    pd = partition_domain(config, partition, n, unc)
    dims, nl, D, lo, hi = pd.dims, pd.nl, pd.D, pd.lo, pd.hi
    tail, need_lo, need_hi = pd.tail, pd.need_lo, pd.need_hi
    # the other uncertain parameters: affine ones exactly, the rest as extra interval dims
    others = [nm for nm in unc if nm not in nl]
    lin = [nm for nm in others if _kind(nm) in AFFINE_KINDS
           and all(_kind(k) in AFFINE_KINDS for k in _tie_closure(nm, ties))]
    extra = [nm for nm in others if nm not in lin]
    s = _Setup()
    s.arm, s.n, s.D, s.names, s.nl, s.lin, s.extra = arm, n, D, names, nl, lin, extra
    s.ties = ties
    s.unc = {nm: (float(unc[nm][0]), float(unc[nm][1])) for nm in unc}
    s.nominal = {nm: arb(float(mc["parameters"][nm])) for nm in names}
    s.nominal_par = true_parameters(names, s.nominal, {}, {})
    g = config["gains"]
    gamma = arb(float(g["kp"])) / arb(float(g["kv"]))
    if "gamma" in g:
        gamma = gamma.union(arb(float(g["gamma"])))
    s.gamma = gamma
    s.x_c, s.r, s.X = [], [], []
    for nm in lin:
        a, b = (float(x) for x in unc[nm])
        c = 0.5 * (a + b)
        s.x_c.append(arb(c))
        s.r.append(max((arb(b) - arb(c)).upper(), (arb(c) - arb(a)).upper()))
        s.X.append(_iv(a, b))
    d = np.broadcast_to(np.asarray(config["disturbance"]["bound"], dtype=float), (n,))
    s.d = [arb(float(x)) for x in d]
    s.traj = _trajectory(tuple(config["trajectory"]["q_d"]))
    s.ext_lo = np.concatenate([lo, [float(unc[nm][0]) for nm in extra]])
    s.ext_hi = np.concatenate([hi, [float(unc[nm][1]) for nm in extra]])
    s.zdims = dims[:1] + nl + tail + extra
    # the true domain (a box centre outside it is no counterexample)
    s.dom_lo = np.concatenate([need_lo, [float(unc[nm][0]) for nm in extra]])
    s.dom_hi = np.concatenate([need_hi, [float(unc[nm][1]) for nm in extra]])
    s.r_lo = []
    for nm in lin:
        a, b = (float(x) for x in unc[nm])
        c = 0.5 * (a + b)
        s.r_lo.append(min((arb(b) - arb(c)).lower(), (arb(c) - arb(a)).lower()))
    s.trees = _req(partition, "trees", "partition.trees")
    return s


def _friction(par, par0, dq, sig, i):
    """``(v_i - v0_i) dq_i + (p_i - p0_i) sigma_i`` (the differences kept factored)."""
    out = 0
    dv = _sub_exact(par[f"v{i + 1}"], par0[f"v{i + 1}"])
    dp = _sub_exact(par[f"p{i + 1}"], par0[f"p{i + 1}"])
    if dv is not None:
        out = _add(out, _mul(dv, dq[i]))
    if dp is not None:
        out = _add(out, _mul(dp, sig[i]))
    return out


def _sub_exact(a, b):
    """``a - b``, or None when both are the same object (the difference is exactly zero)."""
    return None if a is b else a - b


class _Evaluator:
    """arb bounds of ``|rho_i| + d_i`` on boxes of the extended dims, all joints at once (cached
    per box, so the per-joint trees share their common boxes)."""

    def __init__(self, s: _Setup, joint: int, cache: dict):
        self.s, self.i, self.cache = s, joint, cache
        self.boxes = 0

    # the full evaluation of one box (every joint)
    def _evaluate(self, lo, hi):
        """Per joint: the bound (the smaller of two enclosures, both rigorous), the enclosure of
        rho_i on the box, the partial derivatives over the box; and which sigma_i are fixed.

        First-order form: ``|f| + sum |a_k| r_k + |grad_z rho(Z, X) (Z - z_c)|`` (all at ``z_c``).
        Second-order-in-t form: ``rho(t, w) - rho(t_c, w_c) = [rho(t, w) - rho(t, w_c)] +
        [rho(t, w_c) - rho(t_c, w_c)]``, the first by the mean value in ``w`` (the other dims)
        over the box, the second by Taylor in ``t`` with the Lagrange remainder:
        ``(f + f_t dt) + sum_k (a_k + a_k,t dt) dx_k + 1/2 rho_tt(T, w_c, X) dt^2``.
        """
        arb = _arb()
        s = self.s
        n, D = s.n, len(lo)
        nn = len(s.nl)
        zc = np.minimum(np.maximum(0.5 * (lo + hi), lo), hi)
        Z = [_iv(float(a), float(b)) for a, b in zip(lo, hi, strict=True)]
        zca = [arb(float(x)) for x in zc]
        dev = [Z[j] - zca[j] for j in range(D)]
        tr_c = list(s.traj(zca[0]))
        tr_Z = list(s.traj(Z[0]))
        je, jde = 1 + nn, 1 + nn + n
        jx = 1 + nn + 2 * n
        # sigma from the enclosure of dq_i = dq_d,i(t) + de_i (natural and centred forms)
        sig, fixed = [], []
        for i in range(n):
            nat = tr_Z[n + i] + Z[jde + i]
            cen = tr_c[n + i] + zca[jde + i] + tr_Z[2 * n + i] * dev[0] + dev[jde + i]
            if nat > 0 or cen > 0:
                sig.append(arb(1)), fixed.append(True)
            elif nat < 0 or cen < 0:
                sig.append(arb(-1)), fixed.append(True)
            else:
                sig.append(arb(0, 1)), fixed.append(False)
        e_c = [zca[je + i] for i in range(n)]
        de_c = [zca[jde + i] for i in range(n)]
        w_c = {nm: zca[1 + m] for m, nm in enumerate(s.nl)}
        w_c.update({nm: zca[jx + m] for m, nm in enumerate(s.extra)})
        # x_L as x-duals at their centres in every evaluation: rho is affine in x_L, so each
        # result is f + sum_k a_k (x_k - c_k) with f, a_k tracked separately (no dependency)
        xvals = {nm: Dual(_LX, s.x_c[k], {k: 1}) for k, nm in enumerate(s.lin)}
        # 1. the centre with one t-tangent: f, f_t, a_k, a_k,t
        tr1 = [_tseries(tr_c, k, n, (_LT1,)) for k in range(3 * n)]
        rho1 = self._rho(tr1, e_c, de_c, {**xvals, **w_c}, sig)
        # 2. the second derivative in t over T (the other dims at their centres)
        tr2 = [_tseries(tr_Z, k, n, (_LT2, _LT1)) for k in range(3 * n)]
        rho2 = self._rho(tr2, e_c, de_c, {**xvals, **w_c}, sig)
        # 3. the gradient in every dim over the whole box (z-duals over intervals)
        tr_g = [Dual(_LZ, tr_Z[k], {0: tr_Z[k + n]}) for k in range(3 * n)]
        e = [Dual(_LZ, Z[je + i], {je + i: 1}) for i in range(n)]
        de = [Dual(_LZ, Z[jde + i], {jde + i: 1}) for i in range(n)]
        vals = dict(xvals)
        vals.update({nm: Dual(_LZ, Z[1 + m], {1 + m: 1}) for m, nm in enumerate(s.nl)})
        vals.update({nm: Dual(_LZ, Z[jx + m], {jx + m: 1}) for m, nm in enumerate(s.extra)})
        rho_g = self._rho(tr_g, e, de, vals, sig)
        nx = len(s.lin)
        dX = [s.X[k] - s.x_c[k] for k in range(nx)]
        h = dev[0].abs_upper()
        per, encs, grads = [], [], []
        for i in range(n):
            v1, t1 = _level(rho1[i], _LT1)
            f, a = _xparts(v1, nx)
            ft, at = _xparts(t1, nx)
            gx = [_xparts(_level(rho_g[i], _LZ, j)[1], nx) for j in range(D)]
            # the w-part (every dim but t) and the t-part of the first-order term, in x-parts
            gw = _combine(gx, dev, range(1, D), nx)
            g0 = _combine(gx, dev, range(1), nx)
            # first-order form: |f + g.dev| + sum_k |a_k + g_k.dev| r_k
            u1 = (f + gw[0] + g0[0]).abs_upper()
            for k in range(nx):
                u1 = u1 + (arb(a[k]) + gw[1][k] + g0[1][k]).abs_upper() * s.r[k]
            # second-order-in-t form
            ftt, att = _xparts(_level(_level(rho2[i], _LT2)[1], _LT1)[1], nx)
            hh = h * h * _half()
            u2 = (f + ft * dev[0]).abs_upper() + gw[0].abs_upper() + ftt.abs_upper() * hh
            for k in range(nx):
                u2 = u2 + ((arb(a[k]) + arb(at[k]) * dev[0]).abs_upper() + gw[1][k].abs_upper()
                           + arb(att[k]).abs_upper() * hh) * s.r[k]
            u = u1 if u1 < u2 else u2
            per.append((u + s.d[i]).upper())
            encx = f + gw[0] + g0[0]
            for k in range(nx):
                encx = encx + (arb(a[k]) + gw[1][k] + g0[1][k]) * dX[k]
            encs.append(encx)
            grads.append([gv + sum((arb(gt[k]) * dX[k] for k in range(nx)), arb(0))
                          for gv, gt in gx])
        return per, encs, grads, fixed

    def _rho(self, tr, e, de, values, sig):
        """rho (no tau_d) for trajectory values ``tr = q_d, dq_d, ddq_d`` (3n), errors and the
        uncertain parameter values."""
        s = self.s
        n = s.n
        qd, dqd, ddqd = tr[:n], tr[n:2 * n], tr[2 * n:3 * n]
        q = [qd[i] + e[i] for i in range(n)]
        dq = [dqd[i] + de[i] for i in range(n)]
        dqr = [dqd[i] - s.gamma * e[i] for i in range(n)]
        ddqr = [ddqd[i] - s.gamma * de[i] for i in range(n)]
        par = true_parameters(s.names, s.nominal, s.ties, values)
        for k in getattr(s, "mom_keys", ()):
            par[k] = values[k]
        par0 = s.nominal_par
        arm = s.arm
        fr = arm.frames_q(q, par)
        same = all(par[f"d{i}{a}"] is par0[f"d{i}{a}"] for i in arm.offsets for a in "xyz")
        fr0 = fr if same else arm.frames_q(q, par0)
        shared: dict = {}
        t_true = arm.tau(q, dq, dqr, ddqr, par, frames=fr, shared=shared)
        t_nom = arm.tau(q, dq, dq, ddqd, par0, frames=fr0, shared=shared)
        return [_add(t_true[i] - t_nom[i], _friction(par, par0, dq, sig, i)) for i in range(n)]

    def _get(self, lo, hi):
        key = (lo.tobytes(), hi.tobytes())
        hit = self.cache.get(key)
        if hit is None:
            self.boxes += 1
            hit = self._evaluate(lo, hi)
            self.cache[key] = hit
        return hit

    # the interface of independent_rho._CodeWalker
    def bound(self, lo, hi):
        per, encs, grads, _ = self._get(lo, hi)
        return per[self.i], encs[self.i], grads[self.i]

    def scores(self, enc, G, lo, hi):
        rad = 0.5 * (hi - lo)
        return np.array([float(g.abs_upper()) for g in G]) * rad

    def monotone_all(self, lo, hi, faces) -> bool:
        _, encs, grads, fixed = self._get(lo, hi)
        if not fixed[self.i]:
            return False
        enc = encs[self.i]
        if not (enc > 0 or enc < 0):
            return False
        sgn = 1 if enc > 0 else -1
        for j, side in faces:
            g = grads[self.i][j] * sgn
            if not (g > 0 if side == 1 else g < 0):
                return False
        return True


def partition_upper_bounds(config: dict, partition: dict, *, refine_to=None,
                           max_extra_boxes: int = 4000, base_dirs=(), joints=None,
                           method: str = "batch", chunk: int = BATCH_CELLS) -> dict:
    """The verifier's own rigorous per-joint upper bounds of ``sup |rho_i|`` (``+ d_i``) of a
    URDF arm from a recorded partition (the formulation: the module docstring).

    Parameters
    ----------
    config : dict
        The resolved config recorded in the certificate (``cert["config"]``; URDF model).
    partition : dict
        ``{"dims", "domain_lo", "domain_hi", "tube", "trees"}`` as recorded by the bound step.
        The tube is taken as recorded; the domain must contain ``[t0, t1]`` x the config ranges
        of the dims' parameters x the tube.
    refine_to : sequence of float, optional
        Per-joint targets (e.g. ``U_i (1 + 1e-3)``): a leaf whose bound exceeds its target is
        bisected, at most ``max_extra_boxes`` extra box evaluations over all joints (a
        deterministic work budget).
    base_dirs : sequence of str
        Where a relative ``config.model.urdf`` is looked up.
    joints : sequence of int, optional
        0-based joints to re-check (default: all; verify checks all).  The others are ``None`` in
        ``per_joint`` (for measurements on large partitions).
    method : ``"batch"`` or ``"arb"``
        ``"batch"`` (default): every box of the partition at once in :class:`IV` arithmetic on
        NumPy arrays (``chunk`` cells per batch), refinement breadth first; ``"arb"``: box by box
        over python-flint arb with duals (the reference; ~20x slower on UR5).  Both rigorous.

    Returns
    -------
    dict
        ``per_joint`` (floats rounded up), ``two_norm`` (None: not re-evaluated), ``boxes``
        (arb box evaluations), ``refined`` (extra boxes spent by refinement), ``budget``
        (``max_extra_boxes``), ``exhausted`` (True if the budget ran out while a leaf was still
        above its target), ``affine`` / ``interval`` (the parameters treated affinely / as extra
        interval dims), ``attained`` (``"batch"`` only: per joint a value of ``|rho_i| + d_i``
        attained at a box centre inside the true domain, the worst parameter vertex, rounded
        down -- a rigorous lower bound of ``sup |rho_i| + d_i``; None for ``"arb"``),
        ``attained_at`` (that centre, in ``zdims`` order), ``zdims``.

    Raises
    ------
    InputError
        Malformed partition or config.  :class:`~rctc.certificate.independent_spatial.UrdfMismatch`
        if the URDF cannot be re-read or differs.  NumericalError: a bound is not finite.
    """
    arb = _arb()
    s = _prepare(config, partition, base_dirs)
    n = s.n
    if isinstance(max_extra_boxes, bool) or not isinstance(max_extra_boxes, (int, np.integer)) \
            or max_extra_boxes < 0:
        raise InputError("max_extra_boxes", "an integer >= 0 (box evaluations)", max_extra_boxes)
    if refine_to is not None:
        try:
            refine_to = np.broadcast_to(np.asarray(refine_to, dtype=float), (n,))
        except (TypeError, ValueError):
            raise InputError("refine_to", f"{n} per-joint targets", refine_to) from None
        if not np.all(np.isfinite(refine_to)):
            raise InputError("refine_to", "finite per-joint targets", refine_to.tolist())
    if method not in ("batch", "arb"):
        raise InputError("method", "'batch' or 'arb'", method)
    budget = {"left": int(max_extra_boxes)}
    if method == "batch":
        return _upper_bounds_batch(s, refine_to, budget, int(max_extra_boxes), joints, chunk)
    cache: dict = {}
    per, boxes, refined = [], 0, 0
    exhausted = False
    for i in range(n):
        if joints is not None and i not in joints:
            per.append(None)
            continue
        name = f"joint{i + 1}"
        code = s.trees.get(name) if isinstance(s.trees, dict) else None
        if not isinstance(code, list):
            raise InputError(f"partition.trees.{name}", "a list of split codes", code)
        try:
            code = [int(c) for c in code]
        except (TypeError, ValueError):
            raise InputError(f"partition.trees.{name}", "a list of integers", code) from None
        ev = _Evaluator(s, i, cache)
        target = None if refine_to is None else arb(float(refine_to[i]))
        v, r_ = _evaluate_code(ev, code, s.ext_lo, s.ext_hi, s.D, target=target, budget=budget)
        if not v.is_finite():
            raise NumericalError(f"{name}: the independent enclosure is not finite ({v})")
        per.append(_float_up(v))
        # independent_rho's walker stops refining when its refinements + 2 exceed what is left:
        # a necessary condition of a budget stop that still holds at the end
        if target is not None and not (v <= target) and r_ + 2 > budget["left"]:
            exhausted = True
        boxes += ev.boxes
        refined += r_
    return {"per_joint": per, "two_norm": None, "boxes": int(boxes), "refined": int(refined),
            "budget": int(max_extra_boxes), "exhausted": bool(exhausted),
            "affine": list(s.lin), "interval": list(s.extra), "attained": None,
            "attained_at": None, "zdims": list(s.zdims), "method": "arb"}


def _tree_codes(s: _Setup, joints) -> dict:
    codes = {}
    for i in range(s.n):
        if joints is not None and i not in joints:
            continue
        name = f"joint{i + 1}"
        code = s.trees.get(name) if isinstance(s.trees, dict) else None
        if not isinstance(code, list):
            raise InputError(f"partition.trees.{name}", "a list of split codes", code)
        try:
            codes[i] = [int(c) for c in code]
        except (TypeError, ValueError):
            raise InputError(f"partition.trees.{name}", "a list of integers", code) from None
    return codes


def _upper_bounds_batch(s: _Setup, refine_to, budget: dict, max_extra: int, joints,
                        chunk: int) -> dict:
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise InputError("chunk", "an integer >= 1 (cells per batch)", chunk)
    codes = _tree_codes(s, joints)
    targets = None if refine_to is None else {i: float(refine_to[i]) for i in codes}
    out = _partition_batched(s, codes, targets, budget, int(chunk))
    per, attained, at = [], [], []
    exhausted = False
    for i in range(s.n):
        if i not in codes:
            per.append(None), attained.append(None), at.append(None)
            continue
        v = out["per"][i]
        if not np.isfinite(v):
            raise NumericalError(f"joint{i + 1}: the independent enclosure is not finite ({v})")
        per.append(float(v))
        attained.append(out["attained"][i][0])
        at.append(out["attained"][i][1])
        if targets is not None and v > targets[i] and out["ran_out"][i]:
            exhausted = True
    return {"per_joint": per, "two_norm": None, "boxes": int(out["boxes"]),
            "refined": int(out["spent"]), "budget": int(max_extra), "exhausted": bool(exhausted),
            "affine": list(s.lin), "interval": list(s.extra), "attained": attained,
            "attained_at": at, "zdims": list(s.zdims), "method": "batch",
            "relaxed_moments": out["moments"]}


# ----------------------------------------------------------------------------------------------
# batched interval arithmetic on NumPy arrays (the fast path: every cell of a partition at once)
# ----------------------------------------------------------------------------------------------
_INF = np.inf
#: absolute error allowance of np.sin / np.cos on doubles (results in [-1, 1]): 4 ulp(1); libm
#: and NumPy's SIMD kernels are specified within 1-4 ulp.  Inflated outward by twice this.
_TRIG_ERR = 4.0 * 2.0 ** -52
#: margin (radians) in the test "the interval contains an extremum of sin / cos" (the float
#: arithmetic of that test is off by far less for |x| < 1e6; beyond, the result is [-1, 1])
_TRIG_DELTA = 1e-9


#: outward rounding without np.nextafter (a libm call per element: ~80 ns): a double result
#: ``x`` of one correctly rounded operation is within ``2^-53 |x|`` (normal range) or ``2^-1075``
#: (subnormal) of the real result, so ``x - (2^-51 |x| + 2^-1021)`` (itself rounded to nearest)
#: is below it, ``x + (...)`` above it; 3 vectorised NumPy operations, ~4 ulp wider than nextafter
_REL, _ABS = 2.0 ** -51, 2.0 ** -1021


def _dn(x):
    return x - (np.abs(x) * _REL + _ABS)


def _up(x):
    return x + (np.abs(x) * _REL + _ABS)


class IV:
    """Intervals ``[lo, hi]`` over NumPy float arrays (a batch of cells, broadcasting; 0-d for
    constants), every operation rounded outward with ``np.nextafter``: a rigorous enclosure of
    each real result, element by element.  Python ints / floats operands are exact numbers.
    Interoperates with :class:`Dual` (a dual operand takes over)."""

    __slots__ = ("lo", "hi")
    __array_ufunc__ = None      # numpy scalars on the left defer to IV

    def __init__(self, lo, hi=None):
        self.lo = np.asarray(lo, dtype=float)
        self.hi = self.lo if hi is None else np.asarray(hi, dtype=float)

    def __repr__(self):
        return f"IV({self.lo!r}, {self.hi!r})"

    def __neg__(self):
        return IV(-self.hi, -self.lo)

    def __add__(self, o):
        if isinstance(o, IV):
            return IV(_dn(self.lo + o.lo), _up(self.hi + o.hi))
        if isinstance(o, (int, float)) and not isinstance(o, bool):
            if o == 0:
                return self
            return IV(_dn(self.lo + o), _up(self.hi + o))
        return NotImplemented

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, IV):
            return IV(_dn(self.lo - o.hi), _up(self.hi - o.lo))
        if isinstance(o, (int, float)) and not isinstance(o, bool):
            return self + (-o)
        return NotImplemented

    def __rsub__(self, o):
        if isinstance(o, (int, float)) and not isinstance(o, bool):
            return (-self) + o
        return NotImplemented

    def __mul__(self, o):
        if isinstance(o, IV):
            if o.lo is o.hi:                         # a thin operand: one product per end
                return self._scale(float(o.lo)) if o.lo.ndim == 0 else self._thin(o.lo)
            if self.lo is self.hi:
                return o._scale(float(self.lo)) if self.lo.ndim == 0 else o._thin(self.lo)
            a, b, c, d = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            return IV(_dn(np.minimum(np.minimum(a, b), np.minimum(c, d))),
                      _up(np.maximum(np.maximum(a, b), np.maximum(c, d))))
        if isinstance(o, (int, float)) and not isinstance(o, bool):
            return self._scale(float(o))
        return NotImplemented

    __rmul__ = __mul__

    def _thin(self, c):
        """``self * c`` for an array of exact numbers ``c``."""
        a, b = self.lo * c, self.hi * c
        return IV(_dn(np.minimum(a, b)), _up(np.maximum(a, b)))

    def _scale(self, c: float):
        if c == 1.0:
            return self
        if c == -1.0:
            return -self
        if c == 0.0:
            return IV(np.zeros(np.broadcast(self.lo, self.hi).shape))
        a, b = self.lo * c, self.hi * c
        if c < 0:
            a, b = b, a
        return IV(_dn(a), _up(b))

    def abs_upper(self):
        """``max |x|`` over the interval (exact)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def sin(self):
        return _trig(self, np.sin, 0.5 * np.pi, -0.5 * np.pi)

    def cos(self):
        return _trig(self, np.cos, 0.0, np.pi)


def _contains_point(lo, hi, x0):
    """Does ``[lo - delta, hi + delta]`` contain ``x0 + 2 k pi`` for an integer k?"""
    per = 2.0 * np.pi
    k0 = np.ceil((lo - _TRIG_DELTA - x0) / per)
    return k0 * per + x0 <= hi + _TRIG_DELTA


def _trig(x: IV, f, at_max: float, at_min: float) -> IV:
    """Rigorous ``f = sin / cos`` of intervals: the end values inflated by the libm error
    allowance, +-1 where an extremum (``at_max / at_min + 2 k pi``) may lie in the interval,
    ``[-1, 1]`` for wide or huge arguments."""
    lo, hi = np.broadcast_arrays(x.lo, x.hi)
    a, b = f(lo), f(hi)
    rlo = np.minimum(a, b) - 2 * _TRIG_ERR
    rhi = np.maximum(a, b) + 2 * _TRIG_ERR
    wide = (hi - lo >= 6.0) | (np.abs(lo) > 1e6) | (np.abs(hi) > 1e6) | ~np.isfinite(lo) \
        | ~np.isfinite(hi)
    rhi = np.where(wide | _contains_point(lo, hi, at_max), 1.0, np.minimum(rhi, 1.0))
    rlo = np.where(wide | _contains_point(lo, hi, at_min), -1.0, np.maximum(rlo, -1.0))
    return IV(rlo, rhi)


def _iv_const(x: float):
    """A Pinocchio double as an exact thin 0-d interval (integers 0 / 1 kept structural)."""
    x = float(x)
    if x == 0.0:
        return 0
    if x == 1.0:
        return 1
    return IV(x)


def iv_of_arb(x) -> IV:
    """An arb ball as an interval (0-d), rounded outward (exact when the ball is exact)."""
    if x.rad() == 0:
        m = float(x.mid())
        if m == x.mid():
            return IV(m)
    return IV(_dn(float(x.lower())), _up(float(x.upper())))


def _stack(ivs) -> IV:
    """0-d intervals -> one array interval."""
    return IV(np.array([float(v.lo) for v in ivs]), np.array([float(v.hi) for v in ivs]))


def _as_iv(x, shape):
    """A structural int / 0-d constant / IV as an IV of ``shape``."""
    if isinstance(x, IV):
        return IV(np.broadcast_to(x.lo, shape), np.broadcast_to(x.hi, shape))
    return IV(np.full(shape, float(x)))


def _batch_setup(s: _Setup) -> _Setup:
    """The interval (NumPy) twin of an arb :class:`_Setup`: the same numbers as 0-d intervals
    (exact where the arb ball is exact), the chain's constants as thin intervals."""
    b = _Setup()
    b.__dict__.update(s.__dict__)
    b.arm = _batch_arm(s.arm)
    b.nominal = {k: iv_of_arb(v) for k, v in s.nominal.items()}
    b.nominal_par = true_parameters(b.names, b.nominal, {}, {})
    b.ties = {k: (src, iv_of_arb(f)) for k, (src, f) in s.ties.items()}
    b.gamma = iv_of_arb(s.gamma)
    b.x_c = [iv_of_arb(x) for x in s.x_c]
    b.r = np.array([float(_up(float(r))) for r in s.r], dtype=float)
    b.X = [iv_of_arb(x) for x in s.X]
    b.d = np.array([float(_up(float(x.upper()))) for x in s.d], dtype=float)
    b.r_lo = np.array([max(0.0, float(_dn(float(r)))) for r in s.r_lo], dtype=float)
    b.d_lo = np.array([max(0.0, float(_dn(float(x.lower())))) for x in s.d], dtype=float)
    b.arb_setup = s
    return b


_BATCH_ARMS: dict = {}


def _batch_arm(arm: OwnArm) -> OwnArm:
    key = id(arm)
    hit = _BATCH_ARMS.get(key)
    if hit is None or hit[0] is not arm:
        hit = _BATCH_ARMS[key] = (arm, OwnArm(arm.source, const=_iv_const))
    return hit[1]


def _xparts_iv(x, nx):
    """``(value, [d/dx_k])`` of an x-dual (or a constant) over intervals (tangents may be 0)."""
    v, _ = _level(x, _LX)
    tan = [x.d.get(k, 0) for k in range(nx)] if isinstance(x, Dual) and x.lvl == _LX else [0] * nx
    return v, tan


def _combine_iv(gx, dev, dims, nx):
    v = 0
    t = [0] * nx
    for j in dims:
        gv, gt = gx[j]
        v = _add(v, _mul(gv, dev[j]))
        for k in range(nx):
            if not _is0(gt[k]):
                t[k] = _add(t[k], _mul(gt[k], dev[j]))
    return v, t


def _abs_up(x, shape):
    """``max |x|`` per cell (rounding is exact) of an IV or a structural constant."""
    if isinstance(x, IV):
        return np.broadcast_to(x.abs_upper(), shape)
    return np.full(shape, abs(float(x)))


def _sqr(x):
    """``x^2`` of an interval (>= 0 where it contains 0), rounded outward."""
    if not isinstance(x, IV):
        return x * x
    a, b = x.lo * x.lo, x.hi * x.hi
    lo = np.where((x.lo <= 0) & (x.hi >= 0), 0.0, np.maximum(0.0, _dn(np.minimum(a, b))))
    return IV(lo, _up(np.maximum(a, b)))


def _moment_setup(s: _Setup) -> _Setup:
    """The batch path's relaxation of COMs the partition does not split: a link whose COM
    components are all extra interval dims (not split, not tied, mass not an extra dim) enters
    through its standard inertial parameters about the joint origin -- mass ``m``, first moment
    ``h = m c`` and ``P = m (|c|^2 1 - c c^T)`` (added to the COM-frame inertia) -- in which
    ``M`` and ``G`` are linear: ``h`` and ``P`` become affine parameters over their interval
    hull (per cell: the cell's mass range x the COM box; treating them as independent is a
    relaxation, so the bound stays an upper bound).  Their worst vertex is not a physical
    parameter: values attained are taken from the unrelaxed formulation (:func:`_attained`)."""
    tied = set(s.ties) | {src for src, _ in s.ties.values()}
    links = []
    for l in range(1, s.n + 1):
        cs = [f"c{l}{a}" for a in "xyz"]
        if not any(c in s.extra for c in cs) or any(c in s.nl or c in tied for c in cs):
            continue
        if not all(c in s.extra or c not in s.unc for c in cs):
            continue
        if f"m{l}" in s.extra or f"m{l}" in tied:
            continue
        links.append(l)
    if not links:
        return s
    moved = {f"c{l}{a}" for l in links for a in "xyz"}
    b = _Setup()
    b.__dict__.update(s.__dict__)
    keep = [j for j, nm in enumerate(s.extra) if nm not in moved]
    D = s.D
    b.extra = [s.extra[j] for j in keep]
    b.ext_lo = np.concatenate([s.ext_lo[:D], s.ext_lo[D:][keep]])
    b.ext_hi = np.concatenate([s.ext_hi[:D], s.ext_hi[D:][keep]])
    b.dom_lo = np.concatenate([s.dom_lo[:D], s.dom_lo[D:][keep]])
    b.dom_hi = np.concatenate([s.dom_hi[:D], s.dom_hi[D:][keep]])
    b.zdims = list(s.zdims[:D]) + b.extra
    b.mom_links = links
    keys = []
    for l in links:
        keys += [f"h{l}{a}" for a in "xyz"] + [f"P{l}{k}" for k in _INERTIA_KEYS]
    b.mom_keys = keys
    b.lin = list(s.lin) + keys
    b.unrelaxed = s
    return b


def _mig(x, shape):
    """``min |x|`` per cell (0 where the interval contains 0)."""
    if not isinstance(x, IV):
        return np.full(shape, abs(float(x)))
    lo, hi = np.broadcast_to(x.lo, shape), np.broadcast_to(x.hi, shape)
    return np.where(lo > 0, lo, np.where(hi < 0, -hi, 0.0))


def _uadd(*xs):
    """Sum of non-negative float arrays rounded upward."""
    out = xs[0]
    for x in xs[1:]:
        out = _up(out + x)
    return out


def _umul(a, b):
    return _up(a * b)


class _BatchEvaluator(_Evaluator):
    """:class:`_Evaluator`'s enclosures for many boxes at once, in :class:`IV` arithmetic (the
    same formulas, the same dual levels; NumPy arrays carry the cells)."""

    def __init__(self, s: _Setup):
        self.s = _batch_setup(s)
        self.boxes = 0
        self._traj: dict = {}

    def _traj_iv(self, lo, hi):
        """The trajectory (``q_d`` and 4 derivatives, arb) on ``[lo, hi]`` per cell, cached per
        distinct interval, as IV arrays."""
        s = self.s.arb_setup
        rows = []
        for a, b in zip(lo.tolist(), hi.tolist(), strict=True):
            key = (a, b)
            r = self._traj.get(key)
            if r is None:
                vals = s.traj(_iv(a, b))
                r = self._traj[key] = [(float(_dn(float(v.lower()))), float(_up(float(v.upper()))))
                                       for v in vals]
            rows.append(r)
        arr = np.array(rows, dtype=float)     # (B, 5n, 2)
        return [IV(arr[:, k, 0], arr[:, k, 1]) for k in range(arr.shape[1])]

    def _affine(self, Z):
        """Per affine parameter: centre (thin), radius rounded up / down, interval -- constants
        for the config's affine parameters, per cell for the relaxed moments ``h = m c`` and
        ``P = m (|c|^2 1 - c c^T)`` of :func:`_moment_setup` (their hull over the cell's mass
        range and the COM box)."""
        s = self.s
        x_c, r_up, r_lo, X = list(s.x_c), list(s.r), list(s.r_lo), list(s.X)
        for l in getattr(s, "mom_links", ()):
            mn = f"m{l}"
            if mn in s.nl:
                mI = Z[1 + s.nl.index(mn)]
            elif mn in s.unc:
                mI = IV(*s.unc[mn])
            else:
                mI = s.nominal[mn]
            c = [IV(*s.unc[f"c{l}{a}"]) if f"c{l}{a}" in s.unc else s.nominal[f"c{l}{a}"]
                 for a in "xyz"]
            sq = [_sqr(x) for x in c]
            hull = [mI * x for x in c]
            hull += [mI * (sq[1] + sq[2]), -(mI * (c[0] * c[1])), -(mI * (c[0] * c[2])),
                     mI * (sq[0] + sq[2]), -(mI * (c[1] * c[2])), mI * (sq[0] + sq[1])]
            for H in hull:
                lo, hi = np.broadcast_arrays(H.lo, H.hi)
                mid = np.minimum(np.maximum(0.5 * lo + 0.5 * hi, lo), hi)
                x_c.append(IV(mid))
                r_up.append(_up(np.maximum(hi - mid, mid - lo)))
                r_lo.append(np.maximum(0.0, _dn(np.minimum(hi - mid, mid - lo))))
                X.append(IV(lo, hi))
        return x_c, r_up, r_lo, X

    def _signs(self, tr_Z, tr_c, Z, zca, dev, jde):
        """The Coulomb signs ``sigma_i`` per box: fixed to +-1 where the natural or the centred
        enclosure of ``dq_i = dq_d,i(t) + de_i`` excludes 0, else the interval [-1, 1]."""
        n = self.s.n
        sig, fixed = [], []
        for i in range(n):
            nat = tr_Z[n + i] + Z[jde + i]
            cen = tr_c[n + i] + zca[jde + i] + tr_Z[2 * n + i] * dev[0] + dev[jde + i]
            pos = (nat.lo > 0) | (cen.lo > 0)
            neg = ~pos & ((nat.hi < 0) | (cen.hi < 0))
            sig.append(IV(np.where(pos, 1.0, -1.0), np.where(neg, -1.0, 1.0)))
            fixed.append(pos | neg)
        return sig, fixed

    def evaluate(self, LO, HI):
        """Per box (rows of ``LO``, ``HI``: extended dims): ``per`` (B, n) upper bounds of
        ``|rho_i| + d_i``; ``enc_lo, enc_hi`` (B, n) the enclosure of rho_i; ``g_lo, g_hi``
        (B, n, D) the partial derivatives over the box; ``fixed`` (B, n) sigma_i fixed."""
        s = self.s
        n = s.n
        B, D = LO.shape
        self.boxes += B
        shp = (B,)
        nn = len(s.nl)
        zc = np.minimum(np.maximum(0.5 * (LO + HI), LO), HI)
        Z = [IV(LO[:, j], HI[:, j]) for j in range(D)]
        zca = [IV(zc[:, j]) for j in range(D)]
        dev = [Z[j] - zca[j] for j in range(D)]
        tr_c = self._traj_iv(zc[:, 0], zc[:, 0])
        tr_Z = self._traj_iv(LO[:, 0], HI[:, 0])
        je, jde = 1 + nn, 1 + nn + n
        jx = 1 + nn + 2 * n
        sig, fixed = self._signs(tr_Z, tr_c, Z, zca, dev, jde)
        e_c = [zca[je + i] for i in range(n)]
        de_c = [zca[jde + i] for i in range(n)]
        w_c = {nm: zca[1 + m] for m, nm in enumerate(s.nl)}
        w_c.update({nm: zca[jx + m] for m, nm in enumerate(s.extra)})
        x_c, r_up, r_lo, X = self._affine(Z)
        xvals = {nm: Dual(_LX, x_c[k], {k: 1}) for k, nm in enumerate(s.lin)}
        tr1 = [_tseries(tr_c, k, n, (_LT1,)) for k in range(3 * n)]
        rho1 = self._rho(tr1, e_c, de_c, {**xvals, **w_c}, sig)
        tr2 = [_tseries(tr_Z, k, n, (_LT2, _LT1)) for k in range(3 * n)]
        rho2 = self._rho(tr2, e_c, de_c, {**xvals, **w_c}, sig)
        tr_g = [Dual(_LZ, tr_Z[k], {0: tr_Z[k + n]}) for k in range(3 * n)]
        e = [Dual(_LZ, Z[je + i], {je + i: 1}) for i in range(n)]
        de = [Dual(_LZ, Z[jde + i], {jde + i: 1}) for i in range(n)]
        vals = dict(xvals)
        vals.update({nm: Dual(_LZ, Z[1 + m], {1 + m: 1}) for m, nm in enumerate(s.nl)})
        vals.update({nm: Dual(_LZ, Z[jx + m], {jx + m: 1}) for m, nm in enumerate(s.extra)})
        rho_g = self._rho(tr_g, e, de, vals, sig)
        nx = len(s.lin)
        dX = [X[k] - x_c[k] for k in range(nx)]
        h = dev[0].abs_upper()
        hh = _umul(_umul(h, h), 0.5)
        per, low = np.empty((B, n)), np.empty((B, n))
        enc_lo, enc_hi = np.empty((B, n)), np.empty((B, n))
        g_lo, g_hi = np.empty((B, n, D)), np.empty((B, n, D))
        for i in range(n):
            v1, t1 = _level(rho1[i], _LT1)
            f, a = _xparts_iv(v1, nx)
            ft, at = _xparts_iv(t1, nx)
            gx = [_xparts_iv(_level(rho_g[i], _LZ, j)[1], nx) for j in range(D)]
            gw = _combine_iv(gx, dev, range(1, D), nx)
            g0 = _combine_iv(gx, dev, range(1), nx)
            u1 = _abs_up(_add(_add(f, gw[0]), g0[0]), shp)
            for k in range(nx):
                u1 = _uadd(u1, _umul(_abs_up(_add(_add(a[k], gw[1][k]), g0[1][k]), shp), r_up[k]))
            ftt, att = _xparts_iv(_level(_level(rho2[i], _LT2)[1], _LT1)[1], nx)
            u2 = _uadd(_abs_up(_add(f, _mul(ft, dev[0])), shp), _abs_up(gw[0], shp),
                       _umul(_abs_up(ftt, shp), hh))
            for k in range(nx):
                term = _uadd(_abs_up(_add(a[k], _mul(at[k], dev[0])), shp), _abs_up(gw[1][k], shp),
                             _umul(_abs_up(att[k], shp), hh))
                u2 = _uadd(u2, _umul(term, r_up[k]))
            per[:, i] = _uadd(np.minimum(u1, u2), s.d[i])
            # a value attained: |rho_i| + d_i at the box centre with the affine parameters at
            # their worst vertex (>= |f| + sum |a_k| min(b_k - c_k, c_k - a_k)), rounded down
            lw = _mig(f, shp)
            for k in range(nx):
                lw = _dn(lw + _dn(_mig(a[k], shp) * r_lo[k]))
            low[:, i] = _dn(lw + s.d_lo[i])
            encx = _add(_add(f, gw[0]), g0[0])
            for k in range(nx):
                encx = _add(encx, _mul(_add(_add(a[k], gw[1][k]), g0[1][k]), dX[k]))
            encx = _as_iv(encx, shp)
            enc_lo[:, i], enc_hi[:, i] = encx.lo, encx.hi
            for j, (gv, gt) in enumerate(gx):
                gj = gv
                for k in range(nx):
                    gj = _add(gj, _mul(gt[k], dX[k]))
                gj = _as_iv(gj, shp)
                g_lo[:, i, j], g_hi[:, i, j] = gj.lo, gj.hi
        return per, low, enc_lo, enc_hi, g_lo, g_hi, np.stack(fixed, axis=1)




def _subtree_ends(code, D: int, field: str) -> list:
    """``end[p]``: the position after the subtree that starts at token ``p`` of a preorder code
    (every token starts a subtree: ``-1`` leaf, ``0..D-1`` split, ``D..3D-1`` a face prefix)."""
    L = len(code)
    end = [0] * L
    for p in range(L - 1, -1, -1):
        tok = code[p]
        if tok == -1:
            end[p] = p + 1
        elif 0 <= tok < D:
            if p + 1 >= L or end[p + 1] >= L:
                raise InputError(field, "a complete preorder code", "truncated code")
            end[p] = end[end[p + 1]]
        elif D <= tok < 3 * D:
            if p + 1 >= L:
                raise InputError(field, "a complete preorder code", "truncated code")
            end[p] = end[p + 1]
        else:
            raise InputError(field, f"tokens in -1..{3 * D - 1}", tok)
    if L == 0:
        raise InputError(field, "a complete preorder code", "truncated code")
    if end[0] != L:
        raise InputError(field, "a complete preorder code", "trailing tokens")
    return end


class _BoxStore:
    """Every evaluated box (deduplicated by its bytes) and its batched results."""

    def __init__(self, ev: _BatchEvaluator, n: int, chunk: int):
        self.ev, self.n, self.chunk = ev, n, chunk
        self.index: dict = {}
        self.lo: list = []
        self.hi: list = []
        self.res = None       # tuple of stacked result arrays (rows = box ids)
        self._pending: list = []

    def request(self, lo, hi) -> int:
        key = (lo.tobytes(), hi.tobytes())
        k = self.index.get(key)
        if k is None:
            k = self.index[key] = len(self.lo)
            self.lo.append(lo)
            self.hi.append(hi)
            self._pending.append(k)
        return k

    def flush(self) -> None:
        """Evaluate every requested box not evaluated yet (in chunks)."""
        todo, self._pending = self._pending, []
        for a in range(0, len(todo), self.chunk):
            ids = todo[a:a + self.chunk]
            out = self.ev.evaluate(np.array([self.lo[k] for k in ids]),
                                   np.array([self.hi[k] for k in ids]))
            if self.res is None:
                self.res = [o for o in out]
            else:
                self.res = [np.concatenate([r, o]) for r, o in zip(self.res, out, strict=True)]
        if todo:
            assert self.res[0].shape[0] == len(self.lo)

    # per box and joint
    def per(self, k, i):
        return float(self.res[0][k, i])

    def monotone(self, k, i, faces) -> bool:
        _, _, elo, ehi, glo, ghi, fixed = self.res
        if not fixed[k, i]:
            return False
        if elo[k, i] > 0:
            sgn = 1
        elif ehi[k, i] < 0:
            sgn = -1
        else:
            return False
        for j, side in faces:
            lo_, hi_ = (glo[k, i, j], ghi[k, i, j]) if sgn == 1 else (-ghi[k, i, j], -glo[k, i, j])
            if not ((lo_ > 0) if side == 1 else (hi_ < 0)):
                return False
        return True

    def scores(self, k, i):
        glo, ghi = self.res[4][k, i], self.res[5][k, i]
        return np.maximum(np.abs(glo), np.abs(ghi)) * (0.5 * (self.hi[k] - self.lo[k]))


def _leaves_batched(store: _BoxStore, codes: dict, lo0, hi0, D: int) -> dict:
    """Per joint the leaf boxes of its recorded tree (face prefixes kept where the batched
    enclosures prove the monotonicity, else the box is a leaf, as the arb walker does); the
    boxes are evaluated round by round (a face's box must be evaluated before its subtree)."""
    ends = {i: _subtree_ends(code, D, "partition.trees") for i, code in codes.items()}
    leaves = {i: [] for i in codes}
    frontier = [(i, 0, np.array(lo0, float), np.array(hi0, float), 0) for i in codes]
    while frontier:
        faces = []
        stack = list(reversed(frontier))
        while stack:
            i, pos, lo, hi, depth = stack.pop()
            if depth > 2000:
                raise InputError("partition.trees", "a tree of depth <= 2000", depth)
            code = codes[i]
            tok = code[pos]
            if tok == -1:
                leaves[i].append(store.request(lo, hi))
            elif 0 <= tok < D:
                (alo, ahi), (blo, bhi) = _split_box(lo, hi, tok)
                stack.append((i, ends[i][pos + 1], blo, bhi, depth + 1))
                stack.append((i, pos + 1, alo, ahi, depth + 1))
            else:
                run = pos
                while code[run] >= D:
                    run += 1
                fcs = [divmod(tk - D, 2) for tk in code[pos:run]]
                faces.append((i, run, lo, hi, depth, fcs, store.request(lo, hi)))
        store.flush()
        frontier = []
        for i, run, lo, hi, depth, fcs, k in faces:
            if len({j for j, _ in fcs}) == len(fcs) and store.monotone(k, i, fcs):
                flo, fhi = lo.copy(), hi.copy()
                for j, side in fcs:
                    if side:
                        flo[j] = hi[j]
                    else:
                        fhi[j] = lo[j]
                frontier.append((i, run, flo, fhi, depth + 1))
            else:
                leaves[i].append(k)
    return leaves


def _split_box(lo, hi, d):
    mid = 0.5 * (lo[d] + hi[d])
    llo, lhi, rlo, rhi = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    lhi[d] = mid
    rlo[d] = mid
    return (llo, lhi), (rlo, rhi)


def _refine_batched(store: _BoxStore, leaves: dict, targets, budget: dict) -> tuple:
    """Bisect, breadth first and in a fixed order (joint, leaf), every piece above its joint's
    target (the dim of largest ``radius x |partial derivative|``), 2 box evaluations per split
    within ``budget['left']``.  Returns per joint the bound (the max over each leaf of
    ``min(leaf bound, max over its pieces)``), the refinements spent, and whether pieces were
    still above target when the budget ran out."""
    per, spent, ran_out = {}, 0, {}
    # items: (joint, leaf number, box id)
    work = []
    pieces = {}
    for i, ids in leaves.items():
        ran_out[i] = False
        for ln, k in enumerate(ids):
            pieces[i, ln] = [k]
            if targets is not None and store.per(k, i) > targets[i]:
                work.append((i, ln, k))
    while work:
        nxt, split = [], []
        for i, ln, k in work:
            sc = store.scores(k, i)
            d = int(np.argmax(sc))
            if not (store.hi[k][d] > store.lo[k][d]) or not sc[d] > 0:
                continue                      # cannot be split further
            if budget["left"] < 2:
                ran_out[i] = True
                continue
            budget["left"] -= 2
            spent += 2
            (alo, ahi), (clo, chi) = _split_box(store.lo[k], store.hi[k], d)
            split.append((i, ln, k, store.request(alo, ahi), store.request(clo, chi)))
        store.flush()
        for i, ln, k, ka, kc in split:
            pc = pieces[i, ln]
            pc.remove(k)
            pc += [ka, kc]
            nxt += [(i, ln, kk) for kk in (ka, kc) if store.per(kk, i) > targets[i]]
        work = nxt
    for i, ids in leaves.items():
        v = 0.0
        for ln, k in enumerate(ids):
            v = max(v, min(store.per(k, i), max(store.per(kk, i) for kk in pieces[i, ln])))
        per[i] = v
    return per, spent, ran_out, pieces


def _partition_batched(s: _Setup, codes: dict, targets, budget: dict, chunk: int) -> dict:
    """:func:`partition_upper_bounds` on the NumPy interval path."""
    sm = _moment_setup(s)
    store = _BoxStore(_BatchEvaluator(sm), s.n, chunk)
    leaves = _leaves_batched(store, codes, sm.ext_lo, sm.ext_hi, sm.D)
    n_tree = len(store.lo)
    per, spent, ran_out, pieces = _refine_batched(store, leaves, targets, budget)
    attained = _attained(s, sm, store, codes, chunk)
    return {"per": per, "tree_boxes": n_tree, "boxes": len(store.lo), "spent": spent,
            "ran_out": ran_out, "attained": attained, "moments": list(getattr(sm, "mom_links", []))}


#: boxes per joint (the largest bounds) whose centres are re-evaluated unrelaxed for ``attained``
ATTAINED_BOXES = 64


def _attained(s: _Setup, sm: _Setup, store: _BoxStore, codes: dict, chunk: int) -> dict:
    """Per joint the largest value attained at a centre of an evaluated box inside the true
    domain (``(value, point in s.zdims order)``).  With relaxed moments (``sm is not s``) the
    centres of the :data:`ATTAINED_BOXES` boxes with the largest bounds per joint are
    re-evaluated in the unrelaxed formulation (COMs of the relaxed links at their range
    midpoints; the affine parameters at their worst vertex: physical values)."""
    LO, HI = np.array(store.lo), np.array(store.hi)
    zc = np.minimum(np.maximum(0.5 * (LO + HI), LO), HI)
    inside = np.all((zc >= sm.dom_lo) & (zc <= sm.dom_hi), axis=1)
    if sm is s:
        low = np.where(inside[:, None], store.res[1], 0.0)
        pts = zc
    else:
        per = np.where(inside[:, None], store.res[0], -np.inf)
        ids = sorted({int(k) for i in codes for k in np.argsort(-per[:, i])[:ATTAINED_BOXES]
                      if inside[k]})
        D = s.D
        cols = []
        for nm in s.extra:
            if nm in sm.extra:
                cols.append(zc[ids, D + sm.extra.index(nm)])
            else:
                a, b = s.unc[nm]
                cols.append(np.full(len(ids), min(max(0.5 * (a + b), a), b)))
        pts = np.column_stack([zc[ids, :D]] + cols) if ids else np.zeros((0, s.ext_lo.size))
        ev = _BatchEvaluator(s)
        low = np.zeros((0, s.n))
        for a in range(0, len(ids), chunk):
            low = np.concatenate([low, ev.evaluate(pts[a:a + chunk], pts[a:a + chunk])[1]])
    out = {}
    for i in codes:
        if low.shape[0] == 0:
            out[i] = (0.0, None)
            continue
        k = int(np.argmax(low[:, i]))
        out[i] = (float(low[k, i]), pts[k].tolist())
    return out
