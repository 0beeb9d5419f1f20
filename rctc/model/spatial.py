"""Spatial rigid-body algorithms for serial chains, written once over generic scalars (issue 12).

Every function here uses only ``+ - * /`` on its scalars and the ``sin`` / ``cos`` it is given;
the model's constants enter as exact ``Fraction`` s, so the scalars are anything that mixes with
them: Python numbers, or the :class:`~rctc.model.tape.Node` s of a :class:`~rctc.model.tape.Tape`
(which records the code as a straight-line :class:`~rctc.model.program.Program` with constants
folded exactly and structural zeros dropped) -- the normal use; NumPy, interval, arb and CasADi
evaluation then run the recorded program.

Conventions (those of Pinocchio, so that it can serve as the independent reference):

* joint ``i`` (0-based here) has a constant placement ``(R0_i, t0_i)`` of its frame in the frame
  of joint ``i-1`` (the base frame for ``i = 0``), then its motion: a rotation by ``q_i`` about
  the unit ``axis_i`` (revolute) or a translation ``q_i * axis_i`` (prismatic), the axis given in
  the joint frame.  The pose of frame ``i`` in frame ``i-1`` is ``R_i = R0_i Rj(q_i)``,
  ``p_i = t0_i + d_i (+ R0_i axis_i q_i)`` (``d_i``: an optional offset of the placement).
* spatial motion vectors ``[omega; v]`` (angular velocity, linear velocity of the frame origin)
  and forces ``[n; f]`` (moment about the frame origin, force), all in body coordinates;
* a body's spatial inertia is ``(m, h, Ibar)``: mass, first moment ``h = m c`` (``c`` the COM),
  rotational inertia ``Ibar`` about the *frame origin* as 6 entries ``xx, xy, xz, yy, yz, zz``
  (matrix entries, as in URDF); :func:`inertia_from_com` converts from the COM form;
* gravity: the base frame accelerates with ``-gravity`` (Pinocchio: ``gravity = (0, 0, -g)``).

The Christoffel-consistent ``C(q, dq) v``: the Christoffel symbols ``Gamma_ijk`` are symmetric in
``j, k``, so ``(C(q, dq) v)_i = sum_jk Gamma_ijk v_j dq_k`` is the *symmetric bilinear form* whose
quadratic form is the velocity-product term of the RNEA, ``C(q, dq) dq``.  :func:`rnea` computes
that bilinear form directly: it propagates the two velocity fields ``x = dq`` and ``y = v``
separately (each is linear) and replaces every product of two velocities ``P(x) P'(x)`` by
``(P(x) P'(y) + P(y) P'(x)) / 2`` (no polarisation by differences, so no cancellation and no
interval dependency blow-up).  With ``x = y`` it is the ordinary RNEA.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

__all__ = ["Joint", "Inertia", "exact", "rigid_rotation", "unit_axis", "inertia_from_com", "point_mass",
           "add_inertia", "kinematics", "rnea", "crba", "aba", "regressor", "INERTIA_FIELDS"]

HALF = Fraction(1, 2)
#: order of the 10 standard inertial parameters of one body (the regressor's columns per body)
INERTIA_FIELDS = ("m", "hx", "hy", "hz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")


@dataclass(frozen=True)
class Joint:
    """One joint of a serial chain: ``kind`` ``"R"`` (revolute) or ``"P"`` (prismatic), the unit
    ``axis`` in the joint frame and the placement ``rotation`` (3x3 rows) / ``translation`` of the
    joint frame in the previous joint's frame.  Plain floats (the model's numbers)."""

    kind: str
    axis: tuple
    rotation: tuple
    translation: tuple


@dataclass(frozen=True)
class Inertia:
    """Spatial inertia ``(m, h, Ibar)`` in a body frame (generic scalars, see the module doc)."""

    m: object
    h: tuple
    Ibar: tuple   # xx, xy, xz, yy, yz, zz about the frame origin

    def params(self) -> list:
        """The 10 standard parameters in :data:`INERTIA_FIELDS` order."""
        return [self.m, *self.h, *self.Ibar]


# ----------------------------------------------------------------------------------------------
# 3-vector algebra on generic scalars
# ----------------------------------------------------------------------------------------------
def _add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def _sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _scale(s, a):
    return [s * a[0], s * a[1], s * a[2]]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _matvec(R, a):
    return [R[i][0] * a[0] + R[i][1] * a[1] + R[i][2] * a[2] for i in range(3)]


def _matTvec(R, a):
    return [R[0][i] * a[0] + R[1][i] * a[1] + R[2][i] * a[2] for i in range(3)]


def _matmul(A, B):
    return [[A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3)]
            for i in range(3)]


def _sym(I6):
    xx, xy, xz, yy, yz, zz = I6
    return [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]


def _unsym(S):
    return (S[0][0], S[0][1], S[0][2], S[1][1], S[1][2], S[2][2])


def _symvec(I6, w):
    return _matvec(_sym(I6), w)


def _rodrigues(axis, s, c):
    """Rotation by the angle with sine ``s``, cosine ``c`` about the unit ``axis`` (floats):
    ``R = c (I - a a^T) + s [a]x + a a^T`` with the constant coefficients folded exactly."""
    a = [x if isinstance(x, Fraction) else Fraction(float(x)) for x in axis]
    ax = [[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]
    R = []
    for i in range(3):
        row = []
        for j in range(3):
            aa = a[i] * a[j]
            row.append(c * ((1 if i == j else 0) - aa) + s * ax[i][j] + aa)
        R.append(row)
    return R


# ----------------------------------------------------------------------------------------------
# Inertias
# ----------------------------------------------------------------------------------------------
def inertia_from_com(m, c, Ic) -> Inertia:
    """Spatial inertia of a body with mass ``m``, COM ``c`` (3) and rotational inertia ``Ic``
    about the COM (6 entries ``xx, xy, xz, yy, yz, zz``), all in the body frame:
    ``Ibar = Ic + m (|c|^2 I - c c^T)`` (parallel axis)."""
    cx, cy, cz = c
    xx, xy, xz, yy, yz, zz = Ic
    mx, my, mz = m * cx, m * cy, m * cz
    return Inertia(m, (mx, my, mz), (xx + (my * cy + mz * cz), xy - mx * cy, xz - mx * cz,
                                     yy + (mx * cx + mz * cz), yz - my * cz, zz + (mx * cx + my * cy)))


def point_mass(m, c) -> Inertia:
    """A point mass ``m`` at ``c`` (body frame)."""
    return inertia_from_com(m, c, (0, 0, 0, 0, 0, 0))


def add_inertia(a: Inertia, b: Inertia) -> Inertia:
    return Inertia(a.m + b.m, tuple(_add(a.h, b.h)), tuple(x + y for x, y in zip(a.Ibar, b.Ibar,
                                                                               strict=True)))


def transform_inertia(R, p, I: Inertia) -> Inertia:
    """``I`` (given in a child frame with orientation ``R`` and origin ``p`` in the parent frame)
    expressed in the parent frame: ``h' = R h + m p``,
    ``Ibar' = R Ibar R^T - [p][Rh] - [Rh][p] - m [p]^2``."""
    Rh = _matvec(R, I.h)
    S = _matmul(_matmul(R, _sym(I.Ibar)), [[R[j][i] for j in range(3)] for i in range(3)])
    # -[p][u] - [u][p] = 2 (p.u) I - (p u^T + u p^T) ... written out: entry (i, j)
    #   -([p][u] + [u][p])_ij = 2 (p.u) delta_ij - p_i u_j - u_i p_j   (symmetric)
    #   -m [p]^2 = m (|p|^2 I - p p^T)
    pu = _dot(p, Rh)
    pp = _dot(p, p)
    m = I.m
    out = []
    for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
        e = S[i][j] - (p[i] * Rh[j] + Rh[i] * p[j]) - m * (p[i] * p[j])
        if i == j:
            e = e + (2 * pu + m * pp)
        out.append(e)
    return Inertia(m, tuple(_add(Rh, _scale(m, p))), tuple(out))


def _inertia_times(I: Inertia, w, v):
    """Spatial momentum ``I [w; v]`` = ``[Ibar w + h x v; m v - h x w]``."""
    hxv = _cross(I.h, v)
    hxw = _cross(I.h, w)
    return _add(_symvec(I.Ibar, w), hxv), _sub(_scale(I.m, v), hxw)


# ----------------------------------------------------------------------------------------------
# Kinematics
# ----------------------------------------------------------------------------------------------
def exact(x):
    """A model constant as an exact ``Fraction`` (a float's exact binary value; other scalars,
    e.g. tape Nodes, unchanged).  Products of two plain floats would be rounded: the geometry
    is converted once so that every constant folds exactly."""
    if isinstance(x, bool):
        raise TypeError("bool is not a model constant")
    if isinstance(x, (int, float, Fraction)):
        return Fraction(x)
    return x


_FLIPS = ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1))


def rigid_rotation(R) -> list:
    """The exactly orthogonal rational rotation nearest the float rotation ``R`` (3x3): ``R =
    F C(k)`` with ``F`` an exact half-turn about a coordinate axis (or I) chosen so that the rest
    turns by at most 120 degrees, and the Cayley rotation ``C(k) = I + 2 ([k]x + [k]x^2) /
    (1 + |k|^2)`` of the rational vector ``k = vee(R' - R'^T) / (1 + tr R')`` (``R' = F^T R``;
    ``k = n tan(angle / 2)``).  Equal to ``R`` where ``R`` is exactly orthogonal and within a few
    ulps otherwise; zeros of ``k`` are kept (an aligned rotation stays sparse)."""
    R = [[float(x) for x in r] for r in R]
    f = max(_FLIPS, key=lambda d: sum(d[i] * R[i][i] for i in range(3)))
    Rp = [[f[i] * R[i][j] for j in range(3)] for i in range(3)]      # F^T R (F diagonal, exact)
    den = 1 + Fraction(Rp[0][0]) + Fraction(Rp[1][1]) + Fraction(Rp[2][2])
    k = [(Fraction(Rp[2][1]) - Fraction(Rp[1][2])) / den, (Fraction(Rp[0][2]) - Fraction(Rp[2][0])) / den,
         (Fraction(Rp[1][0]) - Fraction(Rp[0][1])) / den]
    K = [[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]
    K2 = [[sum(K[i][m] * K[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
    c = Fraction(2) / (1 + k[0] * k[0] + k[1] * k[1] + k[2] * k[2])
    C = [[(1 if i == j else 0) + c * (K[i][j] + K2[i][j]) for j in range(3)] for i in range(3)]
    return [[f[i] * C[i][j] for j in range(3)] for i in range(3)]


def unit_axis(a) -> list:
    """The exact rational unit vector nearest the float unit vector ``a``: inverse stereographic
    projection of its (exact) stereographic coordinates from the pole opposite ``a``'s ``z``
    sign.  Coordinate axes are reproduced exactly."""
    ax, ay, az = (Fraction(float(x)) for x in a)
    sgn = 1 if az >= 0 else -1
    u, w = ax / (1 + sgn * az), ay / (1 + sgn * az)
    d = 1 + u * u + w * w
    return [2 * u / d, 2 * w / d, sgn * (1 - u * u - w * w) / d]


def kinematics(joints, q, sin, cos, offsets=None):
    """Per joint ``(R_i, p_i, s_w, s_v)``: pose of frame ``i`` in frame ``i-1`` and the joint's
    motion subspace ``S_i = [s_w; s_v]`` in frame ``i`` (``offsets[i]``: 3 scalars or None).

    The joints' floats are taken as exact rationals (:func:`exact`), the placement rotations as
    the exactly orthogonal rationals :func:`rigid_rotation` and the revolute axes as exact unit
    vectors (:func:`unit_axis`), both within a few ulps of the floats: the recorded program is
    then an *exactly* rigid chain, so identities between algorithms (``M`` by CRBA, ``C v`` by
    RNEA: ``dM/dt - 2 C`` skew, the regressor identity) hold exactly, not to rounding."""
    out = []
    for i, jt in enumerate(joints):
        R0 = rigid_rotation(jt.rotation)
        t0 = [exact(x) for x in jt.translation]
        if offsets is not None and offsets[i] is not None:
            t0 = _add(t0, offsets[i])
        ax = unit_axis(jt.axis) if jt.kind == "R" else [exact(x) for x in jt.axis]
        if jt.kind == "R":
            R = _matmul(R0, _rodrigues(ax, sin(q[i]), cos(q[i])))
            out.append((R, t0, ax, [0, 0, 0]))
        elif jt.kind == "P":
            p = _add(t0, _scale(q[i], _matvec(R0, ax)))
            out.append((R0, p, [0, 0, 0], ax))
        else:
            raise ValueError(f"joint kind {jt.kind!r}")
    return out


def _motion_to_child(R, p, w, v):
    """Motion vector ``[w; v]`` at the parent origin (parent coordinates) -> child frame."""
    return _matTvec(R, w), _matTvec(R, _add(v, _cross(w, p)))


def _force_to_parent(R, p, n, f):
    """Force ``[n; f]`` in the child frame -> parent frame (moment about the parent origin)."""
    Rf = _matvec(R, f)
    return _add(_matvec(R, n), _cross(p, Rf)), Rf


def _velocities(kin, x):
    """Body velocities ``[w_i; v_i]`` for joint rates ``x`` (linear in ``x``)."""
    out, w, v = [], [0, 0, 0], [0, 0, 0]
    for (R, p, sw, sv), xi in zip(kin, x, strict=True):
        w, v = _motion_to_child(R, p, w, v)
        w, v = _add(w, _scale(xi, sw)), _add(v, _scale(xi, sv))
        out.append((w, v))
    return out


def _accelerations(kin, x, y, a, gravity):
    """Spatial accelerations with the symmetrised bilinear velocity products (``x``, ``y``) and
    joint accelerations ``a`` (or None), the base accelerating with ``-gravity`` (or None)."""
    vx, vy = _velocities(kin, x), _velocities(kin, y)
    al, ac = [0, 0, 0], ([0, 0, 0] if gravity is None else [-g for g in gravity])
    out = []
    for i, (R, p, sw, sv) in enumerate(kin):
        al, ac = _motion_to_child(R, p, al, ac)
        if a is not None:
            al, ac = _add(al, _scale(a[i], sw)), _add(ac, _scale(a[i], sv))
        (wx, lx), (wy, ly) = vx[i], vy[i]
        swy, svy, swx, svx = _scale(y[i], sw), _scale(y[i], sv), _scale(x[i], sw), _scale(x[i], sv)
        # [w; l] x [sw; sv] = [w x sw; w x sv + l x sw], symmetrised in (x, y)
        al = _add(al, _scale(HALF, _add(_cross(wx, swy), _cross(wy, swx))))
        ac = _add(ac, _scale(HALF, _add(_add(_cross(wx, svy), _cross(lx, swy)),
                                        _add(_cross(wy, svx), _cross(ly, swx)))))
        out.append((al, ac))
    return vx, vy, out


def _body_force(I: Inertia, acc, velx, vely):
    """``I a + (vx x* I vy + vy x* I vx) / 2`` with ``[w; l] x* [n; f] = [w x n + l x f; w x f]``."""
    n, f = _inertia_times(I, *acc)
    for (w1, l1), (w2, l2) in ((velx, vely), (vely, velx)):
        hn, hf = _inertia_times(I, w2, l2)
        n = _add(n, _scale(HALF, _add(_cross(w1, hn), _cross(l1, hf))))
        f = _add(f, _scale(HALF, _cross(w1, hf)))
    return n, f


def rnea(kin, inertias, x, y, a=None, gravity=None):
    """Joint torques ``M(q) a + C(q, x) y + G(q)`` (``C`` Christoffel; ``a=None``: no inertial
    term, ``gravity=None``: no gravity) by the recursive Newton–Euler algorithm in body frames.
    ``kin`` from :func:`kinematics`, ``inertias`` one :class:`Inertia` per body."""
    vx, vy, acc = _accelerations(kin, x, y, a, gravity)
    n_j = len(kin)
    forces = [_body_force(inertias[i], acc[i], vx[i], vy[i]) for i in range(n_j)]
    tau = [0] * n_j
    for i in range(n_j - 1, -1, -1):
        R, p, sw, sv = kin[i]
        nn, ff = forces[i]
        tau[i] = _dot(sw, nn) + _dot(sv, ff)
        if i > 0:
            pn, pf = _force_to_parent(R, p, nn, ff)
            forces[i - 1] = (_add(forces[i - 1][0], pn), _add(forces[i - 1][1], pf))
    return tau


def crba(kin, inertias):
    """The joint-space inertia matrix ``M(q)`` (nested lists, symmetric) by the composite-rigid-
    body algorithm."""
    n_j = len(kin)
    comp = list(inertias)
    for i in range(n_j - 1, 0, -1):
        R, p = kin[i][0], kin[i][1]
        comp[i - 1] = add_inertia(comp[i - 1], transform_inertia(R, p, comp[i]))
    M = [[0] * n_j for _ in range(n_j)]
    for i in range(n_j):
        sw, sv = kin[i][2], kin[i][3]
        nn, ff = _inertia_times(comp[i], sw, sv)
        M[i][i] = _dot(sw, nn) + _dot(sv, ff)
        for j in range(i - 1, -1, -1):
            R, p = kin[j + 1][0], kin[j + 1][1]
            nn, ff = _force_to_parent(R, p, nn, ff)
            swj, svj = kin[j][2], kin[j][3]
            M[i][j] = M[j][i] = _dot(swj, nn) + _dot(svj, ff)
    return M


def _basis_inertia(k: int) -> Inertia:
    e = [0] * 10
    e[k] = 1
    return Inertia(e[0], tuple(e[1:4]), tuple(e[4:]))


def regressor(kin, x, y, a, gravity):
    """``Y`` (n x 10 n, nested lists) with ``rnea(kin, I, x, y, a, gravity) = Y pi``, ``pi`` the
    10 standard parameters (:data:`INERTIA_FIELDS`) of body 1, then body 2, ...  (each body's
    force is linear in its inertia: the columns are :func:`rnea`'s body force for the unit
    inertias, carried to every joint at or before the body)."""
    vx, vy, acc = _accelerations(kin, x, y, a, gravity)
    n_j = len(kin)
    Y = [[0] * (10 * n_j) for _ in range(n_j)]
    for b in range(n_j):
        for k in range(10):
            nn, ff = _body_force(_basis_inertia(k), acc[b], vx[b], vy[b])
            for j in range(b, -1, -1):
                if j < b:
                    R, p = kin[j + 1][0], kin[j + 1][1]
                    nn, ff = _force_to_parent(R, p, nn, ff)
                sw, sv = kin[j][2], kin[j][3]
                Y[j][10 * b + k] = _dot(sw, nn) + _dot(sv, ff)
    return Y


# ----------------------------------------------------------------------------------------------
# Articulated-body algorithm (forward dynamics in O(n)), issue 15
# ----------------------------------------------------------------------------------------------
def _inertia6(I: Inertia):
    """The 6x6 spatial inertia ``[[Ibar, [h]x], [-[h]x, m 1]]`` (motion ``[w; v]`` -> force
    ``[n; f]``, see :func:`_inertia_times`) as nested lists."""
    hx, hy, hz = I.h
    Ib = _sym(I.Ibar)
    H = [[0, -hz, hy], [hz, 0, -hx], [-hy, hx, 0]]          # [h]x
    top = [Ib[i] + H[i] for i in range(3)]
    bot = [[-H[i][0], -H[i][1], -H[i][2]] + [I.m if j == i else 0 for j in range(3)]
           for i in range(3)]
    return top + bot


def _mat6vec(A, x):
    return [sum((A[i][k] * x[k] for k in range(6) if not _is0(A[i][k]) and not _is0(x[k])), 0)
            for i in range(6)]


def _is0(x) -> bool:
    return isinstance(x, (int, Fraction)) and x == 0


def _dot6(a, b):
    return sum((a[k] * b[k] for k in range(6) if not _is0(a[k]) and not _is0(b[k])), 0)


def _cross_motion(a, b):
    """Spatial motion cross product ``a x b`` (``[w; v] x [w2; v2] = [w x w2; w x v2 + v x w2]``)."""
    return _cross(a[:3], b[:3]) + _add(_cross(a[:3], b[3:]), _cross(a[3:], b[:3]))


def _cross_force(a, f):
    """``a x* f`` = ``[w x n + v x f; w x f]`` for motion ``a = [w; v]``, force ``f = [n; f]``."""
    return _add(_cross(a[:3], f[:3]), _cross(a[3:], f[3:])) + _cross(a[:3], f[3:])


def _motion_down(R, p, a):
    w, v = _motion_to_child(R, p, a[:3], a[3:])
    return w + v


def _force_up(R, p, f):
    n, ff = _force_to_parent(R, p, f[:3], f[3:])
    return n + ff


def _congruence_up(R, p, A):
    """``X^T A X`` for the symmetric 6x6 ``A`` of the child, ``X`` the motion transform parent ->
    child (:func:`_motion_to_child`): the articulated inertia carried to the parent frame."""
    unit = [[1 if i == k else 0 for i in range(6)] for k in range(6)]
    cols = [_motion_down(R, p, e) for e in unit]                 # X e_k
    W = [_mat6vec(A, c) for c in cols]                           # A X e_k (child forces)
    up = [_force_up(R, p, w) for w in W]                         # X^T A X e_k (parent forces)
    return [[up[k][i] if i >= k else up[i][k] for k in range(6)] for i in range(6)]


def aba(kin, inertias, dq, tau, gravity=None):
    """Joint accelerations ``ddq = M(q)^-1 (tau - C(q, dq) dq - G(q))`` by the articulated-body
    algorithm (Featherstone; Pinocchio's ``aba`` in body frames), O(n) in the number of joints.

    ``kin`` from :func:`kinematics`, ``inertias`` one :class:`Inertia` per body, ``gravity`` as in
    :func:`rnea` (None: no gravity).  Generic scalars (``+ - * /`` only): on a Tape it records
    the forward dynamics as one straight-line program (one division per joint by the joint's
    articulated inertia ``D_i = S_i^T I^A_i S_i > 0``)."""
    n_j = len(kin)
    S = [list(sw) + list(sv) for (_R, _p, sw, sv) in kin]
    # pass 1: velocities, velocity-product accelerations, bias forces
    vel, c, IA, pA = [], [], [], []
    v = [0] * 6
    for i, (R, p, _sw, _sv) in enumerate(kin):
        vj = [dq[i] * x for x in S[i]]
        v = [a + b for a, b in zip(_motion_down(R, p, v), vj, strict=True)]
        vel.append(v)
        c.append(_cross_motion(v, vj))
        I6 = _inertia6(inertias[i])
        IA.append([row[:] for row in I6])
        pA.append(_cross_force(v, _mat6vec(I6, v)))
    # pass 2: articulated inertias and bias forces, tip to base
    U, D, u = [None] * n_j, [None] * n_j, [None] * n_j
    for i in range(n_j - 1, -1, -1):
        U[i] = _mat6vec(IA[i], S[i])
        D[i] = _dot6(S[i], U[i])
        u[i] = tau[i] - _dot6(S[i], pA[i])
        if i > 0:
            R, p = kin[i][0], kin[i][1]
            Ui, Di = U[i], D[i]
            Ia = [[IA[i][r][k] - Ui[r] * Ui[k] / Di if k >= r else None for k in range(6)]
                  for r in range(6)]
            Ia = [[Ia[r][k] if k >= r else Ia[k][r] for k in range(6)] for r in range(6)]
            ud = u[i] / Di
            pa = [a + b + Ui[r] * ud for r, (a, b) in enumerate(zip(pA[i], _mat6vec(Ia, c[i]), strict=True))]
            up = _congruence_up(R, p, Ia)
            IA[i - 1] = [[IA[i - 1][r][k] + up[r][k] for k in range(6)] for r in range(6)]
            pA[i - 1] = [a + b for a, b in zip(pA[i - 1], _force_up(R, p, pa), strict=True)]
    # pass 3: accelerations, base to tip (the base accelerates with -gravity)
    a = [0] * 6 if gravity is None else [0, 0, 0] + [-g for g in gravity]
    ddq = []
    for i, (R, p, _sw, _sv) in enumerate(kin):
        a = [x + y for x, y in zip(_motion_down(R, p, a), c[i], strict=True)]
        qdd = (u[i] - _dot6(U[i], a)) / D[i]
        ddq.append(qdd)
        a = [x + qdd * y for x, y in zip(a, S[i], strict=True)]
    return ddq
