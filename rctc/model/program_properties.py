"""Structural properties of arms given by programs only (URDF arms, issue 12), checked
numerically at seeded random states.

These are *sampled* checks (status ``"passed"`` / ``"failed"``, ``method="numeric"``): evidence,
not proofs.  Exactness comes from the tests against Pinocchio (``tests/test_urdf_model.py``) and
from the construction (the Christoffel ``C v`` is the bilinear form of the RNEA's velocity terms,
:mod:`rctc.model.spatial`).

* ``M(q, theta)`` symmetric positive definite (eigenvalues of the sampled matrices);
* ``dM/dt - 2 C`` skew-symmetric, ``dM/dt`` by forward-mode duals over the M program;
* ``M a + C v + G + F = Y(q, dq, v, a; theta) pi(theta)``.
"""
from __future__ import annotations

import numpy as np

from rctc.errors import InputError
from rctc.model.properties import PropertyReport, PropertyResult

__all__ = ["check_program_properties", "sample_states"]


def _rng(rng) -> np.random.Generator:
    if rng is None:
        return np.random.default_rng(0)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    if isinstance(rng, np.random.Generator):
        return rng
    raise InputError("rng", "a numpy Generator or an integer seed", rng)


def sample_states(arm, rng, size: int, dq_max: float = 2.0):
    """``q`` uniform in the joint ranges (clipped to ``[-pi, pi]``), ``dq, v, a`` uniform in
    ``[-dq_max, dq_max]``: arrays ``(size, n)``."""
    lo = np.maximum(np.asarray(arm.model.joint_lower), -np.pi)
    hi = np.minimum(np.asarray(arm.model.joint_upper), np.pi)
    q = rng.uniform(lo, hi, (size, arm.n))
    dq, v, a = rng.uniform(-dq_max, dq_max, (3, size, arm.n))
    return q, dq, v, a


def _thetas(arm, theta, size):
    if theta is None:
        return np.broadcast_to(arm.theta, (size, len(arm.theta)))
    th = np.asarray(theta, dtype=float)
    if th.shape not in ((len(arm.theta),), (size, len(arm.theta))) or not np.all(np.isfinite(th)):
        raise InputError("theta", f"({len(arm.theta)},) or ({size}, {len(arm.theta)}) finite values",
                         th.shape)
    return np.broadcast_to(th, (size, len(arm.theta)))


def _rel(err: np.ndarray, scale: np.ndarray) -> float:
    return float(np.max(err / np.maximum(1.0, scale)))


def check_program_properties(arm, *, theta=None, n_samples: int = 200, rng=None,
                             rtol: float = 1e-10) -> PropertyReport:
    """Sampled checks of ``arm`` (a :class:`rctc.model.urdf.SpatialArm`): SPD inertia, skew
    ``dM/dt - 2C``, regressor identity, at ``n_samples`` seeded states (and parameter sets
    ``theta``: ``(p,)`` or ``(n_samples, p)``; default the arm's own).  Errors are relative to
    ``max(1, |value|)`` per sample; ``rtol`` is the pass threshold."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise InputError("n_samples", "a positive integer", n_samples)
    rng = _rng(rng)
    th = _thetas(arm, theta, int(n_samples))
    q, dq, v, a = sample_states(arm, rng, int(n_samples))
    M = arm.M(q, th)
    asym = float(np.max(np.abs(M - np.swapaxes(M, -1, -2))))
    eig = np.linalg.eigvalsh(M)
    lo = eig[:, 0]
    k = int(np.argmin(lo))
    nums = {"n_samples": int(n_samples), "max_asymmetry": asym, "min_eigenvalue": float(lo.min()),
            "max_eigenvalue": float(eig[:, -1].max())}
    if asym > 0 or lo[k] <= 0:
        spd = PropertyResult("mass_matrix_spd", "failed", "numeric",
                             f"M(q) not symmetric positive definite at a sampled state (min eigenvalue "
                             f"{lo[k]:.3g}, asymmetry {asym:.3g})", nums,
                             {"q": q[k].tolist(), "theta": th[k].tolist()})
    else:
        spd = PropertyResult("mass_matrix_spd", "passed", "numeric",
                             f"M(q) symmetric with eigenvalues in [{lo.min():.4g}, {eig[:, -1].max():.4g}]"
                             f" at {n_samples} seeded samples (sampled: evidence, not a bound)", nums)
    N = arm.Mdot(q, dq, th) - 2 * arm.C(q, dq, th)
    skew_err = np.max(np.abs(N + np.swapaxes(N, -1, -2)), axis=(-1, -2))
    skew = _rel(skew_err, np.max(np.abs(N), axis=(-1, -2)))
    st = "passed" if skew <= rtol else "failed"
    skew_res = PropertyResult("skew_symmetry", st, "numeric",
                              f"max |N + N^T| / max(1, |N|) = {skew:.3g} for N = dM/dt - 2C at {n_samples} "
                              f"seeded states (tolerance {rtol:g})", {"max_rel_error": skew, "rtol": rtol})
    lhs = (np.einsum("...ij,...j->...i", M, a) + arm.Cv(q, dq, v, th) + arm.G(q, th) + arm.F(dq, th))
    rhs = np.einsum("...ij,...j->...i", arm.regressor(q, dq, v, a, th), arm.base_parameters(th))
    reg = _rel(np.max(np.abs(lhs - rhs), axis=-1), np.max(np.abs(lhs), axis=-1))
    st = "passed" if reg <= rtol else "failed"
    reg_res = PropertyResult("regressor_identity", st, "numeric",
                             f"max |M a + C v + G + F - Y pi| / max(1, |.|) = {reg:.3g} at {n_samples} "
                             f"seeded states (tolerance {rtol:g})", {"max_rel_error": reg, "rtol": rtol})
    return PropertyReport(arm.name, (spd, skew_res, reg_res))
