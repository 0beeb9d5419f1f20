"""Pinocchio references for URDF arms (issue 12): a Pinocchio model of a
:class:`rctc.model.urdf.SpatialArm`'s chain at any parameter vector ``theta``, built from the
chain's own URDF bytes (``chain.pinocchio_model()``) with the perturbed inertias
(``pin.Inertia(m, c, I)``), joint-placement offsets, payload (a body appended at the tip frame)
and gravity.  Friction is added here by formula (Pinocchio has none).  Nothing here evaluates
rctc's programs.

Pinocchio's configuration for a ``continuous`` joint is ``(cos q, sin q)``:
``arm.chain.pinocchio_q(q)`` converts.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

INERTIA_KEYS = ("xx", "xy", "xz", "yy", "yz", "zz")


def pinocchio_reference(arm, theta):
    """``(model, data)`` of ``arm``'s chain with parameters ``theta`` (names ``arm.parameter_names``)."""
    T = dict(zip(arm.parameter_names, np.asarray(theta, dtype=float), strict=True))
    model = arm.chain.pinocchio_model()
    for i in range(1, arm.n + 1):
        I6 = [T[f"I{i}{k}"] for k in INERTIA_KEYS]
        I3 = np.array([[I6[0], I6[1], I6[2]], [I6[1], I6[3], I6[4]], [I6[2], I6[4], I6[5]]])
        model.inertias[i] = pin.Inertia(T[f"m{i}"], np.array([T[f"c{i}{a}"] for a in "xyz"]), I3)
    for i in arm.offsets:
        pl = model.jointPlacements[i]
        model.jointPlacements[i] = pin.SE3(pl.rotation, pl.translation + np.array(
            [T[f"d{i}{a}"] for a in "xyz"]))
    if arm.payload:
        frame = model.frames[model.getFrameId(arm.chain.tip)]
        model.appendBodyToJoint(arm.n, pin.Inertia(T["mp"], np.array([T["cpx"], T["cpy"], T["cpz"]]),
                                                   np.zeros((3, 3))), frame.placement)
    model.gravity = pin.Motion(np.array([0, 0, -T["g"]]), np.zeros(3))
    return model, model.createData()


def friction(arm, theta, dq, sign=None):
    """``F_i = v_i dq_i + p_i sign_i`` (``sign`` defaults to ``numpy.sign(dq)``)."""
    T = dict(zip(arm.parameter_names, np.asarray(theta, dtype=float), strict=True))
    s = np.sign(dq) if sign is None else np.asarray(sign, dtype=float)
    return np.array([T[f"v{i + 1}"] * dq[i] + T[f"p{i + 1}"] * s[i] for i in range(arm.n)])


def crba_full(model, data, q):
    """``pin.crba`` (upper triangle filled) symmetrised."""
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T
