"""Spatial serial arms from URDF (issue 12, the model source).

:func:`load_urdf` parses a URDF file (or a robot shipped by ``example-robot-data``) with
Pinocchio's parser and keeps the numbers Pinocchio reads, as doubles: joint placements (SE3),
joint axes, and per body the mass, the centre of mass and the rotational inertia about the COM
(fixed joints are merged into the parent body by Pinocchio; locked joints by
``pinocchio.buildReducedModel``).  **These doubles are the model**, taken at their exact binary
values, with one refinement: each placement rotation is replaced by the exactly orthogonal
rational rotation nearest it and each revolute axis by the nearest exact rational unit vector
(:func:`rctc.model.spatial.rigid_rotation`, :func:`~rctc.model.spatial.unit_axis`; a few ulps
away, e.g. <= 4.5e-16 for random rpy), so that the programs describe an *exactly* rigid chain
and the identities between them hold exactly
(:func:`rctc.model.program_properties.prove_program_identities`).  :func:`urdf_arm` turns the
chain into a :class:`SpatialArm`: its :class:`~rctc.model.interface.DynamicsModel` is given by
straight-line programs recorded on a :class:`~rctc.model.tape.Tape` from the generic spatial
algorithms of :mod:`rctc.model.spatial` (CRBA for ``M``, a bilinear RNEA for the Christoffel
``C v`` and for ``G``, the inertial-parameter regressor).  The numeric methods run those programs
on NumPy floats; Pinocchio is not called for dynamics (it is the independent reference of the
tests and of the verifier).

Choices (documented, tested):

* serial chains only: joint ``k``'s parent is joint ``k-1``; revolute (incl. ``continuous`` and
  unaligned axes) and prismatic joints; anything else (floating, planar, mimic, a branch) is an
  :class:`~rctc.errors.InputError` naming ``model.urdf`` and the joint;
* joint ranges: the URDF ``<limit lower upper>`` (``UrdfChain.lower/upper``); a ``continuous``
  joint has no position limit there (``-inf, inf``: a trajectory may wind) and the range
  ``[-pi, pi]`` in the model (``model.joint_lower/upper``, the configuration range for bounds:
  the dynamics are 2 pi-periodic in its angle, so it covers every configuration); velocity and
  effort limits are kept (``inf`` where the URDF gives none);
* robots by name: ``"ur5"``, ``"panda"`` through example-robot-data (extra ``rctc[robots]``),
  ``"arm3"``, ``"arm3p"`` rctc's own small arms (``rctc/robots/*.urdf``);
* tip frame (where a payload sits): a Pinocchio frame attached to the last joint; default
  ``"tool0"`` for ``robot="ur5"``, ``"panda_link8"`` (the flange) for ``robot="panda"``,
  ``"tool"`` for ``arm3``/``arm3p``, else the last joint's own frame (named like the joint);
* ``robot="panda"`` locks its two finger joints at 0 by default (they branch from the hand); their
  bodies are merged into link 7.

Parameters ``theta`` (1-based joint index ``i``; SI units), in this order::

    m1..mn,  c1x c1y c1z .. cnx cny cnz,  I1xx I1xy I1xz I1yy I1yz I1zz .. (n blocks),
    v1..vn,  p1..pn,  [mp cpx cpy cpz],  [d{i}x d{i}y d{i}z for i in offsets],  g

``m`` mass [kg], ``c`` COM in the body (joint) frame [m], ``I`` rotational inertia about the COM
in body axes (matrix entries as in URDF: ``Ixy`` is the (x, y) entry) [kg m^2], ``v`` viscous
[N m s/rad], ``p`` Coulomb [N m], ``mp`` a payload point mass at ``cp`` given in the tip frame
(nominal 0), ``d{i}`` an offset added to joint ``i``'s placement translation (parent frame,
nominal 0; kinematic uncertainty), ``g`` gravity [m/s^2] along ``-z`` of the base frame.

The regressor ``Y`` (inputs ``q, dq, v, a, sgn, theta``: joint offsets and ``g`` enter ``Y``)
multiplies the *standard* (not minimal) parameters ``pi``: per body ``(m, m c, Ibar)`` with
``Ibar`` the rotational inertia about the joint-frame origin (``xx xy xz yy yz zz``; the payload
added to body ``n``), then ``v1..vn``, ``p1..pn`` (``n_base = 12 n``; some columns are
identically zero: they are not base parameters in the minimal sense).
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from rctc.errors import InputError
from rctc.model._arrays import batch_shape, real_array, stack_outputs
from rctc.model.interface import DynamicsModel, check_real, make_program_model
from rctc.model.program import FLOAT
from rctc.model.spatial import (
    Joint,
    aba,
    add_inertia,
    crba,
    exact,
    inertia_from_com,
    kinematics,
    point_mass,
    regressor,
    rnea,
)
from rctc.model.tape import Tape

__all__ = ["UrdfChain", "SpatialArm", "load_urdf", "urdf_arm", "urdf_arm_from", "urdf_parameter_names",
           "ROBOTS", "OWN_ROBOTS", "robot_urdf_path"]

#: robots resolved through example-robot-data: (path under its ``robots`` dir, default tip, locked)
ROBOTS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link8",
              ("panda_finger_joint1", "panda_finger_joint2")),
}
#: rctc's own arms (``rctc/robots/*.urdf``, package data): name -> (file, default tip, locked)
OWN_ROBOTS = {
    "arm3": ("arm3.urdf", "tool", ()),     # yaw-pitch-pitch, full inertia tensors, tilted elbow
    "arm3p": ("arm3p.urdf", "tool", ()),   # continuous yaw, unaligned prismatic, unaligned revolute
}
OWN_ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
_INERTIA_KEYS = ("xx", "xy", "xz", "yy", "yz", "zz")


# ----------------------------------------------------------------------------------------------
# The parsed chain
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class UrdfChain:
    """A serial chain read from URDF (all numbers are Pinocchio's parsed doubles).

    ``joints``: :class:`rctc.model.spatial.Joint` per joint; ``masses`` (n,), ``coms`` (n, 3),
    ``inertias`` (n, 6: ``xx xy xz yy yz zz`` about the COM, body axes); ``tip_rotation`` /
    ``tip_translation``: the tip frame in the last joint's frame; ``lower``/``upper`` [rad or m]
    the position limits (``-inf, inf`` for a continuous joint),
    ``velocity``/``effort`` limits; ``continuous`` per joint.  Equality and hashing use
    :attr:`key` = ``(sha256, tip, locked)``: everything else is determined by them.
    """

    name: str
    source: str            # the path or "robot:<name>"
    sha256: str
    xml: str
    tip: str
    locked: tuple
    joint_names: tuple
    joints: tuple
    masses: tuple
    coms: tuple
    inertias: tuple
    tip_rotation: tuple
    tip_translation: tuple
    lower: tuple
    upper: tuple
    velocity: tuple
    effort: tuple
    continuous: tuple

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def key(self) -> tuple:
        return (self.sha256, self.tip, self.locked)

    def __eq__(self, other) -> bool:
        return isinstance(other, UrdfChain) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)

    def pinocchio_model(self):
        """A fresh Pinocchio model of the chain (parsed from the same bytes, same joints locked):
        the independent reference for tests and the verifier."""
        model, _ = _parse(self.xml, self.source)
        return _reduce(model, self.locked, self.source)[0]

    def pinocchio_q(self, q) -> np.ndarray:
        """Pinocchio's configuration vector for joint coordinates ``q`` (n,): a ``continuous``
        joint is ``(cos q_i, sin q_i)`` there."""
        out = []
        for qi, c in zip(np.asarray(q, dtype=float), self.continuous, strict=True):
            out += [math.cos(qi), math.sin(qi)] if c else [float(qi)]
        return np.array(out)


@contextlib.contextmanager
def _captured_stderr():
    """Redirect file descriptor 2 (urdfdom prints parse errors from C++) into a buffer."""
    buf = SimpleNamespace(text="")
    try:
        fd = os.dup(2)
    except OSError:   # no fd 2 (embedded interpreters)
        yield buf
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield buf
        finally:
            os.dup2(fd, 2)
            os.close(fd)
            tmp.seek(0)
            buf.text = tmp.read().decode("utf-8", "replace")


def _one_line(text: str, limit: int = 160) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[:limit - 3] + "..."


def _parse(xml: str, where: str):
    import pinocchio as pin

    with _captured_stderr() as err:
        try:
            model = pin.buildModelFromXML(xml)
        except Exception as exc:  # noqa: BLE001 - any parser failure is bad input
            model, msg = None, str(exc)
    if model is None:
        detail = _one_line(err.text.strip().splitlines()[0]) if err.text.strip() else _one_line(msg)
        raise InputError("model.urdf", "a parsable URDF file", where, hint=detail)
    return model, pin


def _reduce(model, locked, where):
    import pinocchio as pin

    if not locked:
        return model, ()
    ids = []
    for name in locked:
        if not isinstance(name, str) or not model.existJointName(name):
            raise InputError("model.lock", f"joint names of {where}",
                             name, hint=f"joints: {list(model.names)[1:]}")
        ids.append(model.getJointId(name))
    return pin.buildReducedModel(model, sorted(set(ids)), pin.neutral(model)), tuple(sorted(set(locked)))


def _erd_robots_dir() -> Path:
    """The ``robots`` directory of the installed example-robot-data (its Python module where it
    exists, else the data files of the wheel located through ``importlib.metadata``)."""
    try:
        import example_robot_data as erd  # older wheels ship a module
        base = getattr(erd, "EXAMPLE_ROBOT_DATA_MODEL_DIR", None)
        if base:
            return Path(base)
    except ImportError:
        pass
    from importlib import metadata
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise InputError("model.robot", "example-robot-data installed (pip install 'rctc[robots]')",
                         "not installed") from None
    for f in dist.files or ():
        s = str(f).replace("\\", "/")
        if s.endswith("/package.xml") and "share/example-robot-data/" in s:
            return Path(dist.locate_file(f)).parent / "robots"
    raise InputError("model.robot", "an example-robot-data installation with its robots", "no data files")


def _robot_entry(robot):
    if isinstance(robot, str) and robot.lower() in OWN_ROBOTS:
        return OWN_ROBOTS[robot.lower()]
    if isinstance(robot, str) and robot.lower() in ROBOTS:
        return ROBOTS[robot.lower()]
    raise InputError("model.robot", f"one of {sorted(OWN_ROBOTS) + sorted(ROBOTS)}", robot)


def robot_urdf_path(robot: str) -> Path:
    """The URDF file of a robot name: rctc's own (:data:`OWN_ROBOTS`, shipped in
    ``rctc/robots``) or one of :data:`ROBOTS` (through example-robot-data)."""
    file = _robot_entry(robot)[0]
    if robot.lower() in OWN_ROBOTS:
        return OWN_ROBOTS_DIR / file
    return _erd_robots_dir() / file


def _read(path) -> tuple[str, str]:
    try:
        data = Path(path).read_bytes()
    except (OSError, TypeError, ValueError) as exc:
        raise InputError("model.urdf", "a readable URDF file", str(path),
                         hint=_one_line(type(exc).__name__ + ": " + str(exc))) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("model.urdf", "a UTF-8 URDF file", str(path)) from None
    return text, hashlib.sha256(data).hexdigest()


def _joint_of(model, j: int, where: str):
    """(Joint, continuous) for Pinocchio joint ``j``, or InputError naming it."""
    import pinocchio as pin

    jm = model.joints[j]
    kind_name = jm.shortname()
    name = model.names[j]
    revolute = "Revolute" in kind_name or kind_name in ("JointModelRX", "JointModelRY", "JointModelRZ") \
        or kind_name.startswith("JointModelRUB")
    prismatic = "Prismatic" in kind_name or kind_name in ("JointModelPX", "JointModelPY", "JointModelPZ")
    if jm.nv != 1 or not (revolute or prismatic) or "Mimic" in kind_name or "Helical" in kind_name:
        raise InputError("model.urdf", "revolute or prismatic joints only (fixed base, no floating, "
                         "planar or mimic joints)", f"joint {name!r} is {kind_name} in {where}")
    jd = jm.createData()
    jm.calc(jd, pin.neutral(model))
    S = np.array(jd.S, dtype=float).ravel()          # Pinocchio motion: linear, then angular
    axis = S[3:] if revolute else S[:3]
    other = S[:3] if revolute else S[3:]
    if np.any(other != 0) or not abs(float(np.dot(axis, axis)) - 1.0) < 1e-12:
        raise InputError("model.urdf", "a unit joint axis", f"joint {name!r}: S = {S.tolist()}")
    pl = model.jointPlacements[j]
    joint = Joint("R" if revolute else "P", tuple(float(x) for x in axis),
                  tuple(tuple(float(x) for x in row) for row in np.asarray(pl.rotation)),
                  tuple(float(x) for x in np.asarray(pl.translation)))
    return joint, jm.nq == 2


def _limits(model, j: int, continuous: bool, where: str):
    jm = model.joints[j]
    name = model.names[j]
    if continuous:
        lo, hi = -math.inf, math.inf
    else:
        lo, hi = float(model.lowerPositionLimit[jm.idx_q]), float(model.upperPositionLimit[jm.idx_q])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError("model.urdf", "joint limits with finite lower < upper",
                             f"joint {name!r}: [{lo}, {hi}] in {where}")
    return lo, hi, float(model.velocityLimit[jm.idx_v]), float(model.effortLimit[jm.idx_v])


def load_urdf(path=None, *, robot: str | None = None, tip: str | None = None,
              lock=None) -> UrdfChain:
    """Load a serial chain from a URDF file ``path`` or a robot name (``"ur5"``, ``"panda"``).

    The file's bytes are read once, hashed (``sha256``) and parsed from those bytes.  ``lock``: joint
    names to fix at 0 (default: the robot's own list, e.g. Panda's fingers; ``()`` for files).
    ``tip``: the frame carrying a payload (see the module doc for defaults).  Bad input (missing
    or unparsable file, a branch, a floating base, an unsupported joint, an unknown tip or robot)
    raises :class:`~rctc.errors.InputError` naming ``model.urdf``, ``model.robot``, ``model.tip``
    or ``model.lock``.
    """
    if (path is None) == (robot is None):
        raise InputError("model.urdf", "exactly one of a URDF path or a robot name",
                         {"urdf": path, "robot": robot})
    default_tip, default_lock = None, ()
    if robot is not None:
        file = robot_urdf_path(robot)
        _, default_tip, default_lock = _robot_entry(robot)
        where, name = f"robot:{robot.lower()}", robot.lower()
    else:
        if not isinstance(path, (str, os.PathLike)):
            raise InputError("model.urdf", "a path to a URDF file", path)
        file = Path(path)
        where, name = str(path), file.stem
    text, digest = _read(file)
    model, _pin = _parse(text, where)
    if isinstance(lock, str):
        lock = (lock,)
    try:
        locked = default_lock if lock is None else tuple(lock)
    except TypeError:
        raise InputError("model.lock", "a list of joint names", lock) from None
    model, locked = _reduce(model, locked, where)
    n = model.njoints - 1
    if n < 1:
        raise InputError("model.urdf", "at least one revolute or prismatic joint", f"none in {where}")
    joints, cont, lims = [], [], []
    for j in range(1, n + 1):
        if model.parents[j] != j - 1:
            raise InputError("model.urdf", "a serial chain (every joint's parent is the previous joint)",
                             f"joint {model.names[j]!r} branches from {model.names[model.parents[j]]!r}"
                             f" in {where}", hint="lock the joints of the other branches (lock=...)")
        jt, c = _joint_of(model, j, where)
        joints.append(jt)
        cont.append(c)
        lims.append(_limits(model, j, c, where))
    tip_name = tip if tip is not None else (default_tip or model.names[n])
    if not isinstance(tip_name, str) or not model.existFrame(tip_name):
        raise InputError("model.tip", f"a frame of {where} attached to the last joint {model.names[n]!r}",
                         tip_name)
    frame = model.frames[model.getFrameId(tip_name)]
    if frame.parentJoint != n:
        raise InputError("model.tip", f"a frame attached to the last joint {model.names[n]!r}",
                         tip_name, hint=f"it is attached to {model.names[frame.parentJoint]!r}")
    ins = [model.inertias[j] for j in range(1, n + 1)]
    Ic = [np.asarray(x.inertia, dtype=float) for x in ins]
    return UrdfChain(
        name=name, source=where, sha256=digest, xml=text, tip=tip_name, locked=locked,
        joint_names=tuple(model.names[j] for j in range(1, n + 1)), joints=tuple(joints),
        masses=tuple(float(x.mass) for x in ins),
        coms=tuple(tuple(float(c) for c in np.asarray(x.lever)) for x in ins),
        inertias=tuple((float(a[0, 0]), float(a[0, 1]), float(a[0, 2]), float(a[1, 1]), float(a[1, 2]),
                        float(a[2, 2])) for a in Ic),
        tip_rotation=tuple(tuple(float(x) for x in r) for r in np.asarray(frame.placement.rotation)),
        tip_translation=tuple(float(x) for x in np.asarray(frame.placement.translation)),
        lower=tuple(x[0] for x in lims), upper=tuple(x[1] for x in lims),
        velocity=tuple(x[2] for x in lims), effort=tuple(x[3] for x in lims), continuous=tuple(cont))


# ----------------------------------------------------------------------------------------------
# Parameters and programs
# ----------------------------------------------------------------------------------------------
def urdf_parameter_names(n: int, payload: bool = False, offsets=()) -> tuple:
    """Parameter names in order (module doc)."""
    r = range(1, n + 1)
    names = [f"m{i}" for i in r]
    names += [f"c{i}{a}" for i in r for a in "xyz"]
    names += [f"I{i}{k}" for i in r for k in _INERTIA_KEYS]
    names += [f"v{i}" for i in r] + [f"p{i}" for i in r]
    if payload:
        names += ["mp", "cpx", "cpy", "cpz"]
    names += [f"d{i}{a}" for i in offsets for a in "xyz"]
    return tuple(names + ["g"])


def _affine_names(n: int, payload: bool) -> tuple:
    r = range(1, n + 1)
    out = [f"m{i}" for i in r] + [f"I{i}{k}" for i in r for k in _INERTIA_KEYS]
    out += [f"v{i}" for i in r] + [f"p{i}" for i in r] + (["mp"] if payload else [])
    return tuple(out)


def _check_offsets(n: int, offsets) -> tuple:
    out = []
    for i in offsets:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 1 <= int(i) <= n:
            raise InputError("model.offsets", f"1-based joint indices in 1..{n}", i)
        out.append(int(i))
    if len(set(out)) != len(out):
        raise InputError("model.offsets", "distinct joint indices", list(offsets))
    return tuple(sorted(out))


def _bodies(chain: UrdfChain, T: dict, payload: bool):
    n = chain.n
    out = []
    for i in range(1, n + 1):
        out.append(inertia_from_com(T[f"m{i}"], [T[f"c{i}{a}"] for a in "xyz"],
                                    [T[f"I{i}{k}"] for k in _INERTIA_KEYS]))
    if payload:
        Rt = [[exact(x) for x in r] for r in chain.tip_rotation]
        pt = [exact(x) for x in chain.tip_translation]
        cp = [T["cpx"], T["cpy"], T["cpz"]]
        c = [Rt[k][0] * cp[0] + Rt[k][1] * cp[1] + Rt[k][2] * cp[2] + pt[k] for k in range(3)]
        out[-1] = add_inertia(out[-1], point_mass(T["mp"], c))
    return out


def _offsets_of(n: int, T: dict, offsets):
    return [[T[f"d{i}{a}"] for a in "xyz"] if i in offsets else None for i in range(1, n + 1)]


def _split(inputs, sizes):
    out, k = [], 0
    for s in sizes:
        out.append(list(inputs[k:k + s]))
        k += s
    return out


def _forward_programs(chain: UrdfChain, payload: bool, offsets: tuple, names) -> tuple:
    """Two forward-dynamics programs (inputs ``q, dq, tau, sgn, theta``; issue 15's kernels use
    the one with fewer operations): the articulated-body algorithm (outputs ``ddq``) and CRBA +
    one RNEA pass (outputs the lower triangle of ``M`` row by row, then ``tau - C dq - G - F``;
    the kernel solves by Cholesky)."""
    n, p = chain.n, len(names)
    out = []
    for kind in ("aba", "crba"):
        tp = Tape(4 * n + p)
        q, dq, tau, sg, th = _split(tp.inputs, (n, n, n, n, p))
        T = dict(zip(names, th, strict=True))
        bodies = _bodies(chain, T, payload)
        kin = kinematics(chain.joints, q, tp.sin, tp.cos, _offsets_of(n, T, offsets))
        grav = (0, 0, -T["g"])
        tf = [tau[i] - (T[f"v{i + 1}"] * dq[i] + T[f"p{i + 1}"] * sg[i]) for i in range(n)]
        if kind == "aba":
            out.append(tp.program(aba(kin, bodies, dq, tf, grav)))
        else:
            M = crba(kin, bodies)
            h = rnea(kin, bodies, dq, dq, None, grav)
            out.append(tp.program([M[i][j] for i in range(n) for j in range(i + 1)]
                                  + [tf[i] - h[i] for i in range(n)]))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def _structure(chain: UrdfChain, payload: bool, offsets: tuple) -> SimpleNamespace:
    """Programs and the bare DynamicsModel of one structure (cached; UrdfChain hashes by key)."""
    t0 = time.perf_counter()
    n = chain.n
    names = urdf_parameter_names(n, payload, offsets)
    p = len(names)
    # dynamics: q, dq, v, sgn, theta -> M (row-major), C v, G, F
    tp = Tape(4 * n + p)
    q, dq, v, sg, th = _split(tp.inputs, (n, n, n, n, p))
    T = dict(zip(names, th, strict=True))
    bodies = _bodies(chain, T, payload)
    kin = kinematics(chain.joints, q, tp.sin, tp.cos, _offsets_of(n, T, offsets))
    grav = (0, 0, -T["g"])
    M = crba(kin, bodies)
    Cv = rnea(kin, bodies, dq, v)
    G = rnea(kin, bodies, [0] * n, [0] * n, None, grav)
    F = [T[f"v{i + 1}"] * dq[i] + T[f"p{i + 1}"] * sg[i] for i in range(n)]
    Mflat = [M[i][j] for i in range(n) for j in range(n)]
    dyn = tp.program(Mflat + Cv + G + F)
    parts = SimpleNamespace(M=tp.program(Mflat), Cv=tp.program(Cv), G=tp.program(G), F=tp.program(F))
    parts.forward_aba, parts.forward_crba = _forward_programs(chain, payload, offsets, names)
    t_dyn = time.perf_counter() - t0
    # regressor: q, dq, v, a, sgn, theta -> Y (n x 12 n, row-major)
    tr = Tape(5 * n + p)
    q, dq, v, a, sg, th = _split(tr.inputs, (n, n, n, n, n, p))
    T = dict(zip(names, th, strict=True))
    kin = kinematics(chain.joints, q, tr.sin, tr.cos, _offsets_of(n, T, offsets))
    Y = regressor(kin, dq, v, a, (0, 0, -T["g"]))
    for i in range(n):
        Y[i] += [dq[i] if k == i else 0 for k in range(n)] + [sg[i] if k == i else 0 for k in range(n)]
    reg = tr.program([y for row in Y for y in row])
    # standard parameters pi(theta)
    tpi = Tape(p)
    T = dict(zip(names, tpi.inputs, strict=True))
    pis = [x for b in _bodies(chain, T, payload) for x in b.params()]
    pis += [T[f"v{i}"] for i in range(1, n + 1)] + [T[f"p{i}"] for i in range(1, n + 1)]
    pi_prog = tpi.program(pis)
    key = ("urdf", chain.sha256, chain.tip, chain.locked, n, bool(payload), tuple(offsets))
    model = make_program_model(
        source="urdf", structure_key=key, parameter_names=names, n=n, dynamics=dyn,
        regressor_program=reg, pi_program=pi_prog, affine_parameters=_affine_names(n, payload),
        joint_lower=[-math.pi if c else x for x, c in zip(chain.lower, chain.continuous, strict=True)],
        joint_upper=[math.pi if c else x for x, c in zip(chain.upper, chain.continuous, strict=True)],
        regressor_theta=True,
        joint_names=chain.joint_names, velocity_limit=chain.velocity, effort_limit=chain.effort,
        programs=parts)
    return SimpleNamespace(model=model, parts=parts, names=names,
                           build_seconds=time.perf_counter() - t0, dynamics_seconds=t_dyn)


# ----------------------------------------------------------------------------------------------
# Numeric arm
# ----------------------------------------------------------------------------------------------
def _per_joint(name: str, x, n: int, *, nonnegative=True) -> list:
    if np.ndim(x) == 0:
        return [check_real(name, x, nonnegative=nonnegative)] * n
    xs = list(np.ravel(x)) if not isinstance(x, (list, tuple)) else list(x)
    if len(xs) != n:
        raise InputError(name, f"a number or {n} numbers (one per joint)", x)
    return [check_real(f"{name}[{i}]", y, nonnegative=nonnegative) for i, y in enumerate(xs)]


_stack = stack_outputs


class SpatialArm:
    """A URDF serial arm with bound parameters; the numeric API of
    :class:`rctc.model.planar.Manipulator` (batched over leading axes, ``theta`` optional),
    evaluated by running the model's programs on NumPy floats.

    Build it with :func:`urdf_arm`.  ``arm.model`` is the
    :class:`~rctc.model.interface.DynamicsModel` (``theta0`` = ``arm.theta``).
    """

    def __init__(self, chain: UrdfChain, theta, *, payload: bool, offsets: tuple, name=None):
        self.chain = chain
        self.n = chain.n
        self.payload = bool(payload)
        self.offsets = tuple(offsets)
        self._s = _structure(chain, self.payload, self.offsets)
        th = np.array([check_real(nm, x) for nm, x in zip(self._s.names, theta, strict=True)], dtype=float)
        th.setflags(write=False)
        self.theta = th
        self._name = name or chain.name
        self.model: DynamicsModel = self._s.model.with_theta0(th)

    @property
    def name(self) -> str:
        return self._name

    @property
    def parameter_names(self) -> tuple:
        return self._s.names

    @property
    def n_base(self) -> int:
        return self.model.n_base

    @property
    def build_seconds(self) -> float:
        """Wall time of recording the programs of this structure (shared by all arms of it)."""
        return self._s.build_seconds

    @property
    def casadi(self):
        """CasADi versions of the numeric methods (same signatures, ``theta`` optional)."""
        from rctc.model.planar import _CasadiArm  # the shared wrapper of the model's programs
        return _CasadiArm(self.model, self.theta)

    def params(self, **overrides) -> np.ndarray:
        """Full parameter vector with named overrides, e.g. ``arm.params(m2=2.3, mp=1.0)``."""
        th = self.theta.copy()
        names = self.parameter_names
        for k, val in overrides.items():
            if k not in names:
                raise InputError("parameter name", f"one of {list(names)}", k)
            th[names.index(k)] = check_real(k, val)
        return th

    def with_params(self, **overrides) -> "SpatialArm":
        return SpatialArm(self.chain, self.params(**overrides), payload=self.payload,
                          offsets=self.offsets, name=self._name)

    def __repr__(self) -> str:
        return f"SpatialArm(name={self.name!r}, n={self.n}, p={len(self.theta)})"

    # -- arguments ------------------------------------------------------------------------------
    def _arr(self, name: str, x, width: int) -> np.ndarray:
        return real_array(name, x, width)

    def _theta(self, theta) -> np.ndarray:
        return self.theta if theta is None else self._arr("theta", theta, len(self.theta))

    _batch = staticmethod(batch_shape)

    def _run(self, prog, shape, out_shape, q=None, dq=None, v=None, th=None, extra=None):
        n = self.n
        z = [0.0] * n

        def rows(x):
            return z if x is None else list(np.moveaxis(x, -1, 0))

        ins = rows(q) + rows(dq) + rows(v)
        if extra is not None:
            ins += rows(extra)
        ins += (list(np.sign(np.moveaxis(dq, -1, 0))) if dq is not None else z) + rows(th)
        return _stack(prog.run(FLOAT, ins), shape, out_shape)

    # -- dynamics ---------------------------------------------------------------------------------
    def M(self, q, theta=None) -> np.ndarray:
        """Joint-space inertia matrix ``(..., n, n)`` (CRBA program)."""
        q, th = self._arr("q", q, self.n), self._theta(theta)
        return self._run(self.model.programs.M, self._batch(q=q, theta=th), (self.n, self.n), q=q, th=th)

    def Cv(self, q, dq, v, theta=None) -> np.ndarray:
        """``C(q, dq) v`` (Christoffel), ``(..., n)``."""
        q, dq, v, th = (self._arr("q", q, self.n), self._arr("dq", dq, self.n),
                        self._arr("v", v, self.n), self._theta(theta))
        return self._run(self.model.programs.Cv, self._batch(q=q, dq=dq, v=v, theta=th), (self.n,),
                         q=q, dq=dq, v=v, th=th)

    def Mdot(self, q, dq, theta=None) -> np.ndarray:
        """``dM/dt = sum_k dM/dq_k dq_k`` ``(..., n, n)``: the M program run on forward-mode duals
        (:mod:`rctc.model.tape`) with tangent ``dq`` (exact derivative of the program, no
        differences)."""
        from rctc.model.tape import Dual, dual_backend

        q, dq, th = self._arr("q", q, self.n), self._arr("dq", dq, self.n), self._theta(theta)
        shape = self._batch(q=q, dq=dq, theta=th)
        ops = dual_backend(FLOAT)
        ins = [Dual(qi, {0: di}, ops) for qi, di in zip(np.moveaxis(q, -1, 0), np.moveaxis(dq, -1, 0),
                                                        strict=True)]
        # theta rows as tangent-free Duals: Dual * ndarray would try to fold the array as a constant
        ins += [0.0] * (3 * self.n) + [Dual(t, {}, ops) for t in np.moveaxis(th, -1, 0)]
        out = self.model.programs.M.run(ops, ins)
        return _stack([o.tan.get(0, 0.0) if isinstance(o, Dual) else 0.0 for o in out], shape,
                      (self.n, self.n))

    def C(self, q, dq, theta=None) -> np.ndarray:
        """Christoffel Coriolis/centripetal matrix ``(..., n, n)`` (columns ``C e_j``)."""
        q, dq, th = self._arr("q", q, self.n), self._arr("dq", dq, self.n), self._theta(theta)
        shape = self._batch(q=q, dq=dq, theta=th)
        # one run with a trailing axis j over v = e_j: column j of C is C e_j
        eye = np.eye(self.n)
        out = self._run(self.model.programs.Cv, shape + (self.n,), (self.n,), q=q[..., None, :],
                        dq=dq[..., None, :], v=eye, th=th[..., None, :])
        return np.swapaxes(out, -1, -2)

    def G(self, q, theta=None) -> np.ndarray:
        q, th = self._arr("q", q, self.n), self._theta(theta)
        return self._run(self.model.programs.G, self._batch(q=q, theta=th), (self.n,), q=q, th=th)

    def F(self, dq, theta=None) -> np.ndarray:
        """Friction ``v_i dq_i + p_i sign(dq_i)`` (``sign(0) = 0``), ``(..., n)``."""
        dq, th = self._arr("dq", dq, self.n), self._theta(theta)
        return self._run(self.model.programs.F, self._batch(dq=dq, theta=th), (self.n,), dq=dq, th=th)

    def _all(self, q, dq, theta):
        q, dq, th = self._arr("q", q, self.n), self._arr("dq", dq, self.n), self._theta(theta)
        shape = self._batch(q=q, dq=dq, theta=th)
        n = self.n
        out = self._run(self.model.dynamics, shape, (n * n + 3 * n,), q=q, dq=dq, v=dq, th=th)
        M = out[..., :n * n].reshape(shape + (n, n))
        Cv, G, F = out[..., n * n:n * n + n], out[..., n * n + n:n * n + 2 * n], out[..., n * n + 2 * n:]
        return shape, M, Cv + G + F

    def inverse_dynamics(self, q, dq, ddq, theta=None) -> np.ndarray:
        """``tau = M ddq + C dq + G + F``, ``(..., n)``."""
        ddq = self._arr("ddq", ddq, self.n)
        shape, M, bias = self._all(q, dq, theta)
        return np.einsum("...ij,...j->...i", M, ddq) + bias

    def forward_dynamics(self, q, dq, tau, theta=None) -> np.ndarray:
        """``ddq = M^-1 (tau - C dq - G - F)`` by a linear solve (not an inverse), ``(..., n)``."""
        tau = self._arr("tau", tau, self.n)
        shape, M, bias = self._all(q, dq, theta)
        shape = np.broadcast_shapes(shape, tau.shape[:-1])
        rhs = np.broadcast_to(tau - bias, shape + (self.n,))
        return np.linalg.solve(np.broadcast_to(M, shape + (self.n, self.n)), rhs[..., None])[..., 0]

    def regressor(self, q, dq, v, a, theta=None) -> np.ndarray:
        """``Y(q, dq, v, a; theta)`` ``(..., n, 12 n)`` with ``M a + C v + G + F = Y pi`` (``theta``
        only for the joint offsets and ``g``)."""
        q, dq = self._arr("q", q, self.n), self._arr("dq", dq, self.n)
        v, a, th = self._arr("v", v, self.n), self._arr("a", a, self.n), self._theta(theta)
        shape = self._batch(q=q, dq=dq, v=v, a=a, theta=th)
        return self._run(self.model.regressor_program, shape, (self.n, self.n_base), q=q, dq=dq, v=v,
                         th=th, extra=a)

    def base_parameters(self, theta=None) -> np.ndarray:
        """The standard parameters ``pi(theta)`` ``(..., 12 n)`` (module doc)."""
        th = self._theta(theta)
        return _stack(self.model.pi_program.run(FLOAT, list(np.moveaxis(th, -1, 0))), th.shape[:-1],
                      (self.n_base,))


def urdf_arm(chain: UrdfChain, *, viscous=0.0, coulomb=0.0, payload=False, offsets=(),
             gravity: float = 9.81, name: str | None = None) -> SpatialArm:
    """A :class:`SpatialArm` from a loaded chain.

    ``viscous`` / ``coulomb``: a number or one per joint (URDF ``<dynamics>`` is ignored: friction
    comes from the caller/config); ``payload``: False, True (a payload point mass with nominal
    ``mp = 0`` at the tip origin) or ``(mass, (cx, cy, cz))`` (COM in the tip frame); ``offsets``:
    1-based joints whose placement translation gets an uncertain offset ``d{i}`` (nominal 0).
    """
    if not isinstance(chain, UrdfChain):
        raise InputError("chain", "a UrdfChain (rctc.model.urdf.load_urdf)", type(chain).__name__)
    n = chain.n
    offs = _check_offsets(n, offsets)
    vis = _per_joint("model.viscous", viscous, n)
    cou = _per_joint("model.coulomb", coulomb, n)
    theta = list(chain.masses) + [c for com in chain.coms for c in com]
    theta += [x for I6 in chain.inertias for x in I6] + vis + cou
    if payload is not False and payload is not None:
        if payload is True:
            mp, cp = 0.0, (0.0, 0.0, 0.0)
        else:
            try:
                mp, cp = payload
                cp = [float(x) for x in cp]
            except (TypeError, ValueError):
                raise InputError("model.payload", "True or (mass, (cx, cy, cz))", payload) from None
            if len(cp) != 3:
                raise InputError("model.payload", "a COM with 3 coordinates", payload)
        theta += [check_real("model.payload.mass", mp, nonnegative=True)] + [
            check_real("model.payload.com", c) for c in cp]
        has_payload = True
    else:
        has_payload = False
    theta += [0.0] * (3 * len(offs)) + [check_real("model.gravity", gravity, nonnegative=True)]
    return SpatialArm(chain, theta, payload=has_payload, offsets=offs, name=name)


def urdf_arm_from(path=None, *, robot: str | None = None, tip: str | None = None, lock=None,
                  **kwargs) -> SpatialArm:
    """:func:`load_urdf` then :func:`urdf_arm` (keyword arguments of both)."""
    return urdf_arm(load_urdf(path, robot=robot, tip=tip, lock=lock), **kwargs)
