"""An evaluation of the complete mismatch ``rho`` that shares no code with rctc's evaluators.

Used by ``tests/test_soundness_fuzz.py`` to check rctc's rigorous bounds (``rctc.bound.engine``) against
values computed by Pinocchio.  Nothing here imports ``rctc.model.planar`` or ``rctc.bound.engine``: the
dynamics come from Pinocchio (``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity``)
on a planar chain built from the *raw config dict* (link masses, lengths, COMs, inertias,
friction, gravity), and the desired trajectory is a sum of sines whose derivatives are written out
in closed form here (the config string is generated from the same numbers).

Conventions (DESIGN.md "Closed loop", "Planar chain geometry")::

    q = q_d + e,  dq = dq_d + de,  dq_r = dq_d - gamma e,  ddq_r = ddq_d - gamma de,  gamma = kp/kv
    rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)
    F_i = v_i dq_i + p_i sigma_i  (the same sigma_i in sgn(dq_i) in plant and controller; F0 uses
                                   the nominal v0_i, p0_i)

Joint ``i`` is a revolute joint about ``z`` at distance ``l_{i-1}`` along the ``x`` axis of link
``i-1``; link ``i`` has its COM at ``(lc_i, 0, 0)`` and inertia ``I_i`` about the COM; gravity is
``(0, -g, 0)``, so the absolute angle ``phi_i = q_1 + ... + q_i`` is measured from the x-axis
(the construction of ``derivations/pinocchio_reference.py``, rebuilt here so that parameters can
be updated in place: ``model.inertias[j]`` and ``model.jointPlacements[j]``).

Pinocchio API (3.x/4.x): ``pin.Model.addJoint``, ``appendBodyToJoint``, ``pin.Inertia(mass, lever,
I3)``, ``pin.SE3``, ``pin.crba`` (upper triangle filled; symmetrised here),
``pin.computeCoriolisMatrix`` (the Christoffel factorisation for these chains:
``tests/test_model.py::test_pinocchio_coriolis_is_the_christoffel_matrix_not_just_the_vector``
and ``test_soundness_fuzz.py`` check it entrywise against finite differences of ``crba``),
``pin.computeGeneralizedGravity``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ("m", "l", "lc", "I", "v", "p")
_LINK_KEYS = {"m": "mass", "l": "length", "lc": "com", "I": "inertia", "v": "viscous", "p": "coulomb"}


def parameter_names(n: int) -> list[str]:
    """``m1..mn, l1..ln, lc1..lcn, I1..In, v1..vn, p1..pn, g`` (DESIGN.md)."""
    return [f"{k}{i}" for k in KINDS for i in range(1, n + 1)] + ["g"]


def nominal_from_config(cfg: dict) -> dict:
    """Nominal parameters ``{name: value}`` read directly from a raw config's ``[[model.links]]``."""
    links = cfg["model"]["links"]
    out = {}
    for i, lk in enumerate(links, start=1):
        for k in KINDS:
            key = _LINK_KEYS[k]
            if k == "lc":
                out[f"lc{i}"] = float(lk.get("com", lk["length"]))
            else:
                out[f"{k}{i}"] = float(lk.get(key, 0.0)) if k not in ("m", "l") else float(lk[key])
    out["g"] = float(cfg["model"].get("gravity", 9.81))
    return out


# ----------------------------------------------------------------------------------------------
# Desired trajectory: sums of sines, derivatives in closed form
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SineSum:
    """``q(t) = c + sum_k a_k sin(w_k (t - t0) + phi_k)``; ``w_k = 2 pi m_k / T`` when periodic."""

    c: float
    terms: tuple          # ((a, m_or_w, phi), ...)
    t0: tuple             # (numerator, denominator) integers: t0 = num/den
    period: tuple | None  # (numerator, denominator) integers; None: m_or_w is the angular frequency

    def _w(self, mw):
        if self.period is None:
            return mw
        return 2.0 * math.pi * mw / (self.period[0] / self.period[1])

    def text(self) -> str:
        """The config string (the numbers are exactly those used by :meth:`eval`; the period and
        the start time are integer ratios, so periodicity holds exactly in the string)."""
        parts = [repr(self.c)]
        t0 = f"({self.t0[0]}/{self.t0[1]})"
        for a, mw, phi in self.terms:
            if self.period is not None:
                arg = f"2*pi*{mw}*(t - {t0})/({self.period[0]}/{self.period[1]}) + ({phi!r})"
            else:
                arg = f"{mw!r}*(t - {t0}) + ({phi!r})"
            parts.append(f"({a!r})*sin({arg})")
        return " + ".join(parts)

    def eval(self, t):
        """``(q, dq, ddq)`` at times ``t`` (array)."""
        t = np.asarray(t, dtype=float) - self.t0[0] / self.t0[1]
        q = np.full(t.shape, self.c)
        dq = np.zeros(t.shape)
        ddq = np.zeros(t.shape)
        for a, mw, phi in self.terms:
            w = self._w(mw)
            arg = w * t + phi
            s, c = np.sin(arg), np.cos(arg)
            q = q + a * s
            dq = dq + a * w * c
            ddq = ddq - a * w * w * s
        return q, dq, ddq


class Desired:
    """Desired trajectory of all joints: ``q_d, dq_d, ddq_d`` as ``(..., n)`` arrays."""

    def __init__(self, joints):
        self.joints = list(joints)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        cols = [j.eval(t) for j in self.joints]
        return tuple(np.stack([c[k] for c in cols], axis=-1) for k in range(3))


# ----------------------------------------------------------------------------------------------
# Pinocchio chain with in-place parameter updates
# ----------------------------------------------------------------------------------------------
class PinChain:
    """An ``n``-link planar chain in Pinocchio whose parameters can be changed in place."""

    def __init__(self, n: int):
        import pinocchio as pin
        self.pin = pin
        self.n = n
        model = pin.Model()
        parent = 0
        self.jids = []
        for i in range(n):
            jid = model.addJoint(parent, pin.JointModelRZ(), pin.SE3.Identity(), f"joint{i + 1}")
            model.appendBodyToJoint(jid, pin.Inertia(1.0, np.zeros(3), np.eye(3)), pin.SE3.Identity())
            self.jids.append(jid)
            parent = jid
        self.model = model
        self.data = model.createData()
        self._key = None

    def set_params(self, th: dict) -> None:
        """Set masses, lengths, COMs, inertias and gravity from ``{name: value}``."""
        pin = self.pin
        n = self.n
        key = tuple(th[f"{k}{i}"] for k in ("m", "l", "lc", "I") for i in range(1, n + 1)) + (th["g"],)
        if key == self._key:
            return
        for i, jid in enumerate(self.jids, start=1):
            self.model.inertias[jid] = pin.Inertia(th[f"m{i}"], np.array([th[f"lc{i}"], 0.0, 0.0]),
                                                   np.diag([0.0, 0.0, th[f"I{i}"]]))
            x = th[f"l{i - 1}"] if i > 1 else 0.0
            self.model.jointPlacements[jid] = pin.SE3(np.eye(3), np.array([x, 0.0, 0.0]))
        self.model.gravity = pin.Motion(np.array([0.0, -th["g"], 0.0]), np.zeros(3))
        self._key = key

    def MCG(self, q, dq):
        """``M`` (symmetrised crba), ``C`` (computeCoriolisMatrix), ``G`` at one state."""
        pin = self.pin
        M = np.array(pin.crba(self.model, self.data, q))
        M = np.triu(M) + np.triu(M, 1).T
        C = np.array(pin.computeCoriolisMatrix(self.model, self.data, q, dq))
        G = np.array(pin.computeGeneralizedGravity(self.model, self.data, q))
        return M, C, G


class RhoReference:
    """Pinocchio evaluation of the complete mismatch for one config.

    Parameters
    ----------
    cfg : dict
        Raw config dict (``[[model.links]]`` form) -- only the model, gains and uncertainty ties
        are read from it.
    desired : Desired
        The desired trajectory with closed-form derivatives.
    """

    def __init__(self, cfg: dict, desired: Desired):
        self.n = n = len(cfg["model"]["links"])
        self.names = parameter_names(n)
        self.nominal = nominal_from_config(cfg)
        g = cfg["gains"]
        self.gamma = float(g["kp"]) / float(g["kv"])
        self.desired = desired
        self.plant = PinChain(n)
        self.nom = PinChain(n)
        self.nom.set_params(self.nominal)
        unc = cfg.get("uncertainty", {})
        self.tie_com = bool(unc.get("tie_com", True))

    def full_theta(self, values: dict) -> dict:
        """Nominal parameters overridden by ``values``; with tie_com, ``lc_i = (lc_i0/l_i0) l_i``."""
        th = dict(self.nominal)
        th.update({k: float(v) for k, v in values.items()})
        if self.tie_com:
            for i in range(1, self.n + 1):
                if f"l{i}" in values and f"lc{i}" not in values:
                    th[f"lc{i}"] = self.nominal[f"lc{i}"] / self.nominal[f"l{i}"] * th[f"l{i}"]
        return th

    def rho(self, th: dict, t: float, e, de, sigma=None, tau_d=None, *, rng=None):
        """``(rho (n,), sigma used (n,), M (n, n))`` at one point; ``th`` a full parameter dict.

        ``sigma`` default: ``sgn(dq)``, and a uniform draw in ``[-1, 1]`` (from ``rng``) where
        ``dq_i == 0`` exactly.  ``tau_d`` default 0.
        """
        n = self.n
        qd, dqd, ddqd = self.desired(np.array([t]))
        qd, dqd, ddqd = qd[0], dqd[0], ddqd[0]
        e = np.asarray(e, dtype=float)
        de = np.asarray(de, dtype=float)
        q = qd + e
        dq = dqd + de
        dqr = dqd - self.gamma * e
        ddqr = ddqd - self.gamma * de
        if sigma is None:
            sigma = np.sign(dq)
            zero = sigma == 0
            if np.any(zero):
                sigma = sigma.astype(float)
                sigma[zero] = rng.uniform(-1.0, 1.0, int(zero.sum())) if rng is not None else 0.0
        sigma = np.asarray(sigma, dtype=float)
        self.plant.set_params(th)
        M, C, G = self.plant.MCG(q, dq)
        M0, C0, G0 = self.nom.MCG(q, dq)
        v = np.array([th[f"v{i}"] for i in range(1, n + 1)])
        p = np.array([th[f"p{i}"] for i in range(1, n + 1)])
        v0 = np.array([self.nominal[f"v{i}"] for i in range(1, n + 1)])
        p0 = np.array([self.nominal[f"p{i}"] for i in range(1, n + 1)])
        true = M @ ddqr + C @ dqr + G + v * dq + p * sigma
        nom = M0 @ ddqd + C0 @ dq + G0 + v0 * dq + p0 * sigma
        out = true - nom
        if tau_d is not None:
            out = out + np.asarray(tau_d, dtype=float)
        return out, sigma, M


# ----------------------------------------------------------------------------------------------
# Closed forms used to validate the reference (DESIGN.md; the paper's eq. 37, corrected)
# ----------------------------------------------------------------------------------------------
def two_link_point_mass(m1, m2, l1, l2, g, q, dq):
    """``M, C (Christoffel), G`` of the 2-link arm with point masses at the link ends (lc = l, I = 0).

    ``M11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 cos q2)``, ``M12 = m2 (l2^2 + l1 l2 cos q2)``,
    ``M22 = m2 l2^2``; ``h = m2 l1 l2 sin q2``, ``C = [[-h dq2, -h (dq1 + dq2)], [h dq1, 0]]``;
    ``G1 = (m1 + m2) g l1 cos q1 + m2 g l2 cos(q1 + q2)``, ``G2 = m2 g l2 cos(q1 + q2)``
    (eq. 37 of the paper with the corrected Coriolis terms; gravity along -y, angles from x).
    """
    c2 = math.cos(q[1])
    M = np.array([[m1 * l1 ** 2 + m2 * (l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * c2), m2 * (l2 ** 2 + l1 * l2 * c2)],
                  [m2 * (l2 ** 2 + l1 * l2 * c2), m2 * l2 ** 2]])
    h = m2 * l1 * l2 * math.sin(q[1])
    C = np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])
    G = np.array([(m1 + m2) * g * l1 * math.cos(q[0]) + m2 * g * l2 * math.cos(q[0] + q[1]),
                  m2 * g * l2 * math.cos(q[0] + q[1])])
    return M, C, G


def christoffel_from_crba(chain: PinChain, q, dq, h: float = 1e-6):
    """``C_ij = sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k / 2`` by central differences of crba."""
    n = chain.n
    q = np.asarray(q, dtype=float)
    dM = []
    for k in range(n):
        qp, qm = q.copy(), q.copy()
        qp[k] += h
        qm[k] -= h
        dM.append((chain.MCG(qp, np.zeros(n))[0] - chain.MCG(qm, np.zeros(n))[0]) / (2 * h))
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.5 * sum((dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * dq[k] for k in range(n))
    return C
