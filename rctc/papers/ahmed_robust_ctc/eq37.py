"""The paper's printed two-link model, transcribed once (Ahmed, Mary, Jasim, Section 5, eq. 37).

Every audit of the printed model (``derivations/model_audit.py``,
:mod:`rctc.papers.ahmed_robust_ctc.findings`) and the "printed model as plant" reading of the
reproduction (:mod:`rctc.papers.ahmed_robust_ctc.reproduce`) use this one transcription, in the
parameter symbols of :func:`rctc.model.derive_dynamics` (``Lc_i`` of the
printed ``G`` are ``lc_i``; ``L1`` is ``l1``)::

    A11 = m1 l1² + m2 (l1² + l2² + 2 l1 l2 cos q2),  A12 = m2 (l1 l2 cos q2 + l2²),  A22 = m2 l2²
    C = [[-2 b dq2, -z dq2], [b dq1, 0]],  b = 2 m2 l1 l2 sin q2,  z = m1 l1 l2 sin q2
    G1 = m1 Lc1 g cos q1 + m2 g (Lc2 cos(q1 + q2) + L1 cos q1),  G2 = m2 Lc2 g cos(q1 + q2)
    F = [v1 dq1 + p1 sgn dq1, v2 dq2 + p2 sgn dq2]
"""
from __future__ import annotations

import sympy as sp

from rctc.errors import InputError
from rctc.model.planar import SymbolicDynamics, derive_dynamics

__all__ = ["printed_eq37"]


def printed_eq37(sd: SymbolicDynamics | None = None) -> dict:
    """Eq. (37) as printed, in the symbols of ``sd`` (default ``derive_dynamics(2)``).

    Returns
    -------
    dict
        ``M`` (2×2), ``C`` (2×2, printed ``b, z`` substituted), ``G``, ``F`` (2×1), the printed
        coefficients ``b``, ``z``, and the structure ``C_struct`` in free symbols ``b_sym, z_sym``.
    """
    sd = derive_dynamics(2) if sd is None else sd
    if sd.n != 2:
        raise InputError("n", "2 (eq. 37 is printed for the two-link arm only)", sd.n)
    m1, m2, l1, l2, lc1, lc2, g = (sd.sym(s) for s in "m1 m2 l1 l2 lc1 lc2 g".split())
    v1, v2, p1, p2 = (sd.sym(s) for s in "v1 v2 p1 p2".split())
    q1, q2 = sd.q
    dq1, dq2 = sd.dq
    A11 = m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * sp.cos(q2))
    A12 = m2 * (l1 * l2 * sp.cos(q2) + l2**2)
    A22 = m2 * l2**2
    b = 2 * m2 * l1 * l2 * sp.sin(q2)
    z = m1 * l1 * l2 * sp.sin(q2)
    bs, zs = sp.symbols("b z", real=True)
    C_struct = sp.Matrix([[-2 * bs * dq2, -zs * dq2], [bs * dq1, 0]])
    G1 = m1 * lc1 * g * sp.cos(q1) + m2 * g * (lc2 * sp.cos(q1 + q2) + l1 * sp.cos(q1))
    G2 = m2 * lc2 * g * sp.cos(q1 + q2)
    F = sp.Matrix([v1 * dq1 + p1 * sp.sign(dq1), v2 * dq2 + p2 * sp.sign(dq2)])
    return {"M": sp.Matrix([[A11, A12], [A12, A22]]), "A": sp.Matrix([[A11, A12], [A12, A22]]),
            "b": b, "z": z, "b_sym": bs, "z_sym": zs, "C_struct": C_struct,
            "C": C_struct.subs({bs: b, zs: z}), "G": sp.Matrix([G1, G2]), "F": F}
