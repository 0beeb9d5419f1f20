"""The same planar chain built by hand in Pinocchio: an independent reference for rctc.model.planar.

Not part of the rctc library (Pinocchio, PyPI package ``pin``, is only a test dependency); used by
``tests/test_model.py`` and ``analysis/bench_dynamics.py``.

Construction: joint ``i`` is a revolute joint about ``z`` (``JointModelRZ``) placed at distance
``l_{i-1}`` along the local ``x`` axis of link ``i-1``; link ``i`` is a body of mass ``m_i`` with
its centre of mass at ``(lc_i, 0, 0)`` and rotational inertia ``I_i`` about the ``z`` axis through
the centre of mass.  The link frame ``x`` axis points along the link, so the absolute link angle is
``q_1 + ... + q_i`` from the world ``x`` axis, and gravity is ``(0, -g, 0)`` -- the conventions of
``rctc.model.planar``.  Pinocchio has no friction, so ``rnea``/``aba`` compare with ``F = 0``.

Pinocchio API used (4.x): ``pin.Model``, ``Model.addJoint(parent, JointModelRZ(), SE3, name)``,
``Model.appendBodyToJoint(joint_id, Inertia(mass, lever, I3), SE3.Identity())``, ``Model.gravity``,
``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity``, ``rnea``, ``aba``.
"""
from __future__ import annotations

import numpy as np


def build_pinocchio_model(n: int, theta):
    """Pinocchio ``(model, data)`` of an ``n``-link planar chain with parameters ``theta``.

    Parameters
    ----------
    n : int
        Number of links.
    theta : (p,) array
        Parameters in ``rctc.model.parameter_names(n)`` order (friction entries are ignored).
    """
    import pinocchio as pin

    th = np.asarray(theta, dtype=float)

    def par(kind: str, i: int) -> float:
        kinds = ("m", "l", "lc", "I", "v", "p")
        return float(th[kinds.index(kind) * n + i])

    model = pin.Model()
    parent = 0
    placement = pin.SE3.Identity()
    for i in range(n):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        inertia = pin.Inertia(par("m", i), np.array([par("lc", i), 0.0, 0.0]),
                              np.diag([0.0, 0.0, par("I", i)]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent = jid
        placement = pin.SE3(np.eye(3), np.array([par("l", i), 0.0, 0.0]))
    model.gravity = pin.Motion(np.array([0.0, -float(th[-1]), 0.0]), np.zeros(3))
    return model, model.createData()


def pinocchio_dynamics(model, data, q, dq, ddq=None, tau=None) -> dict:
    """Pinocchio's ``M`` (crba, symmetrised), ``C``, ``G``, and ``rnea``/``aba`` at one state."""
    import pinocchio as pin

    q, dq = np.asarray(q, float), np.asarray(dq, float)
    M = np.array(pin.crba(model, data, q))
    M = np.triu(M) + np.triu(M, 1).T  # crba fills at least the upper triangle
    out = {"M": M,
           "C": np.array(pin.computeCoriolisMatrix(model, data, q, dq)),
           "G": np.array(pin.computeGeneralizedGravity(model, data, q))}
    if ddq is not None:
        out["rnea"] = np.array(pin.rnea(model, data, q, dq, np.asarray(ddq, float)))
    if tau is not None:
        out["aba"] = np.array(pin.aba(model, data, q, dq, np.asarray(tau, float)))
    return out
