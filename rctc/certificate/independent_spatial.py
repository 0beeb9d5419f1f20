"""The verifier's own code path for URDF arms (issue 12): Pinocchio, not rctc's programs.

``rctc verify`` must not trust the generator's model of a URDF arm, so this module re-reads the URDF
file the certificate names, checks its SHA-256 against the recorded one, parses it with Pinocchio
itself (``pin.buildModelFromXML`` on the very bytes that were hashed; locked joints by
``pin.buildReducedModel`` at the neutral configuration) and evaluates the dynamics with
Pinocchio's own algorithms: ``crba`` (``M``), ``computeCoriolisMatrix`` (Pinocchio's ``C`` is the
Christoffel one for serial chains: tests/test_urdf_model.py compares it entrywise with central
differences of ``crba``), ``computeGeneralizedGravity`` (``G``) and ``rnea`` (the nominal
``M0 ddq_d + C0 dq + G0``).  Nothing here imports :mod:`rctc.model`, :mod:`rctc.bound` or
:mod:`rctc.problem` (tests/test_model_interface.py and tests/test_layout.py enforce it).

Parameter mapping (the names recorded in ``config.model.mapping``; 1-based joint index ``i``):
``m{i}``, ``c{i}x..z`` (COM in the joint frame), ``I{i}xx..zz`` (rotational inertia about the COM)
become ``model.inertias[i] = pin.Inertia(m, c, I)``; ``d{i}x..z`` is added to the translation of
``model.jointPlacements[i]``; the payload ``mp`` at ``cp`` (tip-frame coordinates) is appended to
the last joint with the tip frame's placement (``appendBodyToJoint``); ``g`` is gravity along
``-z`` of the base; friction ``v_i dq_i + p_i sigma_i`` is added here.  Ties
(``config.uncertainty.ties``): ``theta[k] = factor * theta[source]``.

This module supplies the independent point evaluations (witnesses, random samples of
box x time x tube, sampled structural properties); the rigorous re-evaluation of the recorded
partition with the verifier's own enclosures is
:mod:`rctc.certificate.independent_spatial_rigorous` (its own kinematics / ``M`` / Christoffel
``C`` / ``G`` over arb, on the chain :class:`PinArm` parsed).  Not re-proved independently for URDF
arms: the inertia bounds (verify says so).  Units: SI.
"""
from __future__ import annotations

import functools
import hashlib
import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from rctc.certificate.independent import trajectory_functions

__all__ = ["UrdfMismatch", "PinArm", "is_urdf", "n_joints", "locate_urdf", "search_dirs", "pin_arm",
           "check_urdf",
           "full_theta", "rho_at", "rho_batch", "mass_matrix", "sampled_properties"]

#: robots by name (the verifier's own table): name -> (where, file)
_OWN = {"arm3": "arm3.urdf", "arm3p": "arm3p.urdf"}
_ERD = {"ur5": "ur_description/urdf/ur5_robot.urdf", "panda": "panda_description/urdf/panda.urdf"}
_OWN_DIR = Path(__file__).resolve().parents[1] / "robots"
_INERTIA_KEYS = ("xx", "xy", "xz", "yy", "yz", "zz")


class UrdfMismatch(Exception):
    """The URDF named by a certificate cannot be found, differs from the recorded one, or does not
    parse to the recorded chain; ``field`` names the certificate field."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def is_urdf(config: dict) -> bool:
    """The recorded model is a URDF arm (``config.model.urdf`` or ``config.model.robot``)."""
    m = config.get("model", {})
    return isinstance(m, dict) and ("urdf" in m or "robot" in m)


def n_joints(config: dict) -> int:
    return len(config["model"]["joints"])


def _erd_dir() -> Path:
    """example-robot-data's ``robots`` directory (its module where it exists, else its wheel's data
    files)."""
    try:
        import example_robot_data as erd
        base = getattr(erd, "EXAMPLE_ROBOT_DATA_MODEL_DIR", None)
        if base:
            return Path(base)
    except ImportError:
        pass
    from importlib import metadata
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise UrdfMismatch("config.model.robot", "example-robot-data is not installed "
                           "(pip install 'rctc[robots]')") from None
    for f in dist.files or ():
        s = str(f).replace("\\", "/")
        if s.endswith("/package.xml") and "share/example-robot-data/" in s:
            return Path(dist.locate_file(f)).parent / "robots"
    raise UrdfMismatch("config.model.robot", "example-robot-data has no robots directory")


def locate_urdf(model_cfg: dict, base_dirs=()) -> Path:
    """The URDF file of a recorded model: ``robot`` by name (rctc's own arms, or through
    example-robot-data), or ``urdf``: an absolute path, else the first of ``base_dirs`` (the
    certificate's directory, ...) in which the relative path exists."""
    if "robot" in model_cfg:
        r = str(model_cfg["robot"]).lower()
        if r in _OWN:
            return _OWN_DIR / _OWN[r]
        if r in _ERD:
            return _erd_dir() / _ERD[r]
        raise UrdfMismatch("config.model.robot", f"unknown robot {model_cfg['robot']!r}")
    p = Path(str(model_cfg["urdf"]))
    if p.is_absolute():
        return p
    tried = []
    for d in base_dirs:
        if d is None:
            continue
        cand = Path(d) / p
        tried.append(str(cand))
        if cand.is_file():
            return cand
    raise UrdfMismatch("config.model.urdf", f"the URDF file {str(p)!r} was not found (looked in "
                       f"{tried or ['nowhere: no directory given']})")


def search_dirs(base_dir=None) -> tuple[str, ...]:
    """Where a relative ``config.model.urdf`` is looked up: ``base_dir`` (the certificate's
    directory), its parent, the working directory."""
    dirs = () if base_dir is None else (str(base_dir), str(Path(base_dir).resolve().parent))
    return dirs + (str(Path.cwd()),)


def _read_checked(model_cfg: dict, base_dirs) -> tuple[Path, str]:
    path = locate_urdf(model_cfg, base_dirs)
    where = "config.model.robot" if "robot" in model_cfg else "config.model.urdf"
    try:
        data = path.read_bytes()
    except OSError as err:
        raise UrdfMismatch(where, f"cannot read {str(path)!r} ({type(err).__name__})") from None
    h = hashlib.sha256(data).hexdigest()
    if h != model_cfg.get("sha256"):
        raise UrdfMismatch("config.model.sha256", f"the URDF file {str(path)!r} has sha256 {h}, the "
                           f"certificate records {model_cfg.get('sha256')!r}: the URDF differs from the "
                           "one that was certified")
    try:
        return path, data.decode("utf-8")
    except UnicodeDecodeError:
        raise UrdfMismatch(where, f"{str(path)!r} is not UTF-8") from None


class PinArm:
    """A Pinocchio model of a recorded URDF arm, built by the verifier from the URDF bytes.

    ``set_theta(th)`` writes a full parameter dict into a working copy; ``nominal`` is a second
    copy at the recorded nominal parameters (the controller's model)."""

    def __init__(self, config: dict, text: str, path: Path):
        mc = config["model"]
        self.path = path
        self.joints = list(mc["joints"])
        self.n = len(self.joints)
        self.tip = mc["tip"]
        self.payload = bool(mc.get("payload", False))
        self.offsets = [int(i) for i in mc.get("offsets", [])]
        base = pin.buildModelFromXML(text)
        locked = list(mc.get("lock", []))
        if locked:
            for nm in locked:
                if not base.existJointName(nm):
                    raise UrdfMismatch("config.model.lock", f"joint {nm!r} is not in the URDF")
            ids = sorted(base.getJointId(nm) for nm in locked)
            base = pin.buildReducedModel(base, ids, pin.neutral(base))
        names = list(base.names)[1:]
        if names != self.joints:
            raise UrdfMismatch("config.model.joints", f"the URDF's joints are {names}, the certificate "
                               f"records {self.joints}")
        if any(base.joints[j].nv != 1 for j in range(1, base.njoints)) or base.nv != self.n:
            raise UrdfMismatch("config.model.joints", "a joint with more than one degree of freedom")
        if not base.existFrame(self.tip):
            raise UrdfMismatch("config.model.tip", f"no frame {self.tip!r} in the URDF")
        self.base = base
        self.continuous = [base.joints[j].nq == 2 for j in range(1, base.njoints)]
        self.tip_placement = base.frames[base.getFrameId(self.tip)].placement
        self.placements = [pin.SE3(base.jointPlacements[j]) for j in range(base.njoints)]
        self.model = pin.Model(base)
        self.data = self.model.createData()
        self.nominal = pin.Model(self.model)
        self.nominal_data = self.nominal.createData()
        # the controller's nominal model: the recorded values as they are (no ties applied)
        self.theta0 = {k: float(v) for k, v in mc["parameters"].items()}
        self._apply(self.nominal, self.theta0)

    def parsed_parameters(self) -> dict:
        """The inertial parameters Pinocchio parsed (mass, COM, inertia about the COM), by name."""
        out = {}
        for i in range(1, self.n + 1):
            Y = self.base.inertias[i]
            out[f"m{i}"] = float(Y.mass)
            for a, x in zip("xyz", np.asarray(Y.lever, float), strict=True):
                out[f"c{i}{a}"] = float(x)
            Ic = np.asarray(Y.inertia, float)
            for k, (r, c) in zip(_INERTIA_KEYS, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
                                 strict=True):
                out[f"I{i}{k}"] = float(Ic[r, c])
        return out

    def _apply(self, model, th: dict) -> None:
        for i in range(1, self.n + 1):
            I6 = [th[f"I{i}{k}"] for k in _INERTIA_KEYS]
            I3 = np.array([[I6[0], I6[1], I6[2]], [I6[1], I6[3], I6[4]], [I6[2], I6[4], I6[5]]])
            model.inertias[i] = pin.Inertia(th[f"m{i}"], np.array([th[f"c{i}{a}"] for a in "xyz"]), I3)
        for i in self.offsets:
            pl = self.placements[i]
            model.jointPlacements[i] = pin.SE3(pl.rotation, pl.translation + np.array(
                [th[f"d{i}{a}"] for a in "xyz"]))
        if self.payload:   # a point mass at cp (tip frame) added to the last body
            Yp = pin.Inertia(th["mp"], self.tip_placement.act(np.array([th[f"cp{a}"] for a in "xyz"])),
                             np.zeros((3, 3)))
            model.inertias[self.n] = model.inertias[self.n] + Yp
        model.gravity = pin.Motion(np.array([0.0, 0.0, -th["g"]]), np.zeros(3))

    def pin_q(self, q) -> np.ndarray:
        out = []
        for qi, c in zip(np.asarray(q, float), self.continuous, strict=True):
            out += [math.cos(qi), math.sin(qi)] if c else [float(qi)]
        return np.array(out)

    def set_theta(self, th: dict) -> None:
        self._apply(self.model, th)

    def M(self, q) -> np.ndarray:
        Mu = pin.crba(self.model, self.data, self.pin_q(q))
        return np.triu(Mu) + np.triu(Mu, 1).T

    def parts(self, q, dq):
        """``(M, C, G)`` of the working model at ``(q, dq)``."""
        pq, dq = self.pin_q(q), np.asarray(dq, float)
        Mu = np.array(pin.crba(self.model, self.data, pq))
        M = np.triu(Mu) + np.triu(Mu, 1).T
        C = np.array(pin.computeCoriolisMatrix(self.model, self.data, pq, dq))
        G = np.array(pin.computeGeneralizedGravity(self.model, self.data, pq))
        return M, C, G

    def nominal_tau(self, q, dq, ddq) -> np.ndarray:
        """``M0 ddq + C0 dq + G0`` (friction excluded) by Pinocchio's RNEA on the nominal model."""
        return np.array(pin.rnea(self.nominal, self.nominal_data, self.pin_q(q), np.asarray(dq, float),
                                 np.asarray(ddq, float)))


def _cache_key(config: dict, base_dirs) -> tuple:
    m = config["model"]
    return (m.get("robot"), m.get("urdf"), m.get("sha256"), m.get("tip"), tuple(m.get("lock", [])),
            tuple(m.get("joints", [])), bool(m.get("payload")), tuple(m.get("offsets", [])),
            tuple(sorted((k, float(v)) for k, v in m.get("parameters", {}).items())),
            tuple(str(d) for d in base_dirs if d is not None))


@functools.lru_cache(maxsize=8)
def _pin_arm_cached(key: tuple, config_items: tuple, base_dirs: tuple) -> PinArm:
    import json
    config = json.loads(config_items[0])
    path, text = _read_checked(config["model"], base_dirs)
    return PinArm(config, text, path)


def pin_arm(config: dict, base_dirs=()) -> PinArm:
    """The verifier's Pinocchio model of the recorded arm (the URDF re-read and hash-checked;
    cached per recorded model, directories and the file's size and modification time, so an
    edited file is re-read and re-hashed)."""
    import json
    base_dirs = tuple(str(d) for d in base_dirs if d is not None)
    path = locate_urdf(config["model"], base_dirs)
    try:
        st = path.stat()
    except OSError:
        raise UrdfMismatch("config.model.urdf", f"cannot read {str(path)!r}") from None
    cfg = {"model": config["model"], "uncertainty": config.get("uncertainty", {})}
    key = _cache_key(config, base_dirs) + (str(path), st.st_mtime_ns, st.st_size)
    return _pin_arm_cached(key, (json.dumps(cfg, sort_keys=True),), base_dirs)


def check_urdf(config: dict, base_dirs=()) -> str:
    """Re-read the URDF, check its hash, parse it, compare joints / tip and the recorded nominal
    inertial parameters with what Pinocchio parsed (the parameter mapping); a message, or
    :class:`UrdfMismatch` naming the field."""
    mc = config["model"]
    path, text = _read_checked(mc, base_dirs)
    arm = PinArm(config, text, path)
    parsed = arm.parsed_parameters()
    rec = mc["parameters"]
    mapping = mc.get("mapping", {})
    for k, v in parsed.items():
        if k not in rec:
            raise UrdfMismatch(f"config.model.parameters.{k}", "missing")
        if k not in mapping:
            raise UrdfMismatch(f"config.model.mapping.{k}", "missing")
        # the nominal values ARE the parsed doubles unless a [model.parameters] override moved them
        del v
    for name in rec:
        if name not in mapping:
            raise UrdfMismatch(f"config.model.mapping.{name}", "a recorded parameter without a meaning")
    want = set(parsed) | {f"v{i}" for i in range(1, arm.n + 1)} | {f"p{i}" for i in range(1, arm.n + 1)}
    want |= {"g"} | ({"mp", "cpx", "cpy", "cpz"} if arm.payload else set())
    want |= {f"d{i}{a}" for i in arm.offsets for a in "xyz"}
    if set(rec) != want:
        extra = sorted(set(rec) ^ want)
        raise UrdfMismatch("config.model.parameters", f"the parameters do not match the URDF chain "
                           f"(differs in {extra[:4]})")
    return (f"URDF {path.name} re-read (sha256 {mc['sha256'][:12]}... matches), parsed by Pinocchio "
            f"{pin.__version__}: {arm.n} joints {arm.joints}, tip {arm.tip!r}, "
            f"{len(rec)} parameters mapped")


def full_theta(config: dict, values: dict) -> dict:
    """The full parameter dict: the recorded nominal values, overridden by ``values``, ties applied
    (``theta[k] = factor * theta[source]``)."""
    th = {k: float(v) for k, v in config["model"]["parameters"].items()}
    for k, v in values.items():
        th[k] = v if isinstance(v, np.ndarray) else float(v)
    for k, (src, fac) in config.get("uncertainty", {}).get("ties", {}).items():
        th[k] = float(fac) * th[src]
    return th


def _friction(th: dict, n: int, dq, sigma) -> np.ndarray:
    v = np.array([th[f"v{i}"] for i in range(1, n + 1)], float)
    p = np.array([th[f"p{i}"] for i in range(1, n + 1)], float)
    return v * dq + p * sigma


def rho_at(config: dict, theta_true: dict, t: float, e, de, sigma, tau_d, base_dirs=()) -> np.ndarray:
    """The complete mismatch (DESIGN.md) at one point, with Pinocchio:
    ``rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)``, ``q = q_d + e``,
    ``dq = dq_d + de``, ``dq_r = dq_d - gamma e``, ``ddq_r = ddq_d - gamma de``."""
    arm = pin_arm(config, base_dirs)
    traj = trajectory_functions(tuple(config["trajectory"]["q_d"]))
    return _rho(arm, config, traj, theta_true, t, e, de, sigma, tau_d)


def _rho(arm: PinArm, config: dict, traj, theta_true: dict, t, e, de, sigma, tau_d) -> np.ndarray:
    n = arm.n
    th = full_theta(config, theta_true)
    gam = config["gains"]["kp"] / config["gains"]["kv"]
    qd, dqd, ddqd = (np.array(x, float) for x in traj(float(t)))
    e, de = np.asarray(e, float), np.asarray(de, float)
    sigma, tau_d = np.asarray(sigma, float), np.asarray(tau_d, float)
    q, dq = qd + e, dqd + de
    dqr, ddqr = dqd - gam * e, ddqd - gam * de
    arm.set_theta(th)
    M, C, G = arm.parts(q, dq)
    true = M @ ddqr + C @ dqr + G + _friction(th, n, dq, sigma)
    nom = arm.nominal_tau(q, dq, ddqd) + _friction(arm.theta0, n, dq, sigma)
    return true + tau_d - nom


def rho_batch(config: dict, theta_true: dict, t, e, de, sigma, tau_d, base_dirs=()) -> np.ndarray:
    """:func:`rho_at` at ``N`` points (``theta_true``: name -> ``(N,)``; ``t (N,)``; the others
    ``(N, n)``); returns ``(N, n)``.  The URDF is located, re-hashed and parsed once."""
    arm = pin_arm(config, base_dirs)
    traj = trajectory_functions(tuple(config["trajectory"]["q_d"]))
    t = np.asarray(t, float)
    out = np.empty((t.shape[0], np.asarray(e).shape[1]))
    for j in range(t.shape[0]):
        out[j] = _rho(arm, config, traj, {k: float(v[j]) for k, v in theta_true.items()}, t[j], e[j],
                      de[j], sigma[j], tau_d[j])
    return out


def mass_matrix(config: dict, q, theta: dict, base_dirs=()) -> np.ndarray:
    """``M(q)`` of the parameter set ``theta`` (ties applied) by ``pin.crba``."""
    arm = pin_arm(config, base_dirs)
    arm.set_theta(full_theta(config, theta))
    return arm.M(q)


def _sample_box(config: dict, rng, size: int) -> list[dict]:
    unc = config["uncertainty"]["absolute"]
    cols = {k: rng.uniform(lo, hi, size) for k, (lo, hi) in unc.items()}
    return [{k: float(v[j]) for k, v in cols.items()} for j in range(size)]


def sampled_properties(config: dict, base_dirs=(), n_samples: int = 64, seed: int = 0) -> dict:
    """Seeded *sampled* checks with Pinocchio (evidence, not proofs): ``M`` symmetric positive
    definite and ``dM/dt - 2C`` skew-symmetric (``dM/dt`` by central differences of ``crba`` along
    ``dq``) at ``n_samples`` points of box x joint ranges x ``|dq| <= 2``.  Returns
    ``{"n_samples", "min_eigenvalue", "max_skew_residual"}`` (the residual relative to ``|M|``)."""
    arm = pin_arm(config, base_dirs)
    rng = np.random.default_rng(seed)
    lo = np.maximum(np.asarray(arm.base.lowerPositionLimit, float), -np.pi)
    hi = np.minimum(np.asarray(arm.base.upperPositionLimit, float), np.pi)
    if any(arm.continuous):
        lo = np.full(arm.n, -np.pi)
        hi = np.full(arm.n, np.pi)
    ev_min, skew = math.inf, 0.0
    h = 1e-6
    for th in _sample_box(config, rng, n_samples):
        arm.set_theta(full_theta(config, th))
        q = rng.uniform(lo, hi)
        dq = rng.uniform(-2, 2, arm.n)
        M, C, _ = arm.parts(q, dq)
        ev_min = min(ev_min, float(np.linalg.eigvalsh(M)[0]))
        Md = (arm.M(q + h * dq) - arm.M(q - h * dq)) / (2 * h)
        N = Md - 2 * C
        skew = max(skew, float(np.max(np.abs(N + N.T))) / max(1.0, float(np.max(np.abs(M)))))
    return {"n_samples": int(n_samples), "min_eigenvalue": ev_min, "max_skew_residual": skew}
