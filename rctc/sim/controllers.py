"""Joint-space controllers for the closed-loop simulator (issue 6).

Four laws, all expressed in the error coordinates of the paper
(``e = q - q_d`` eq. 9, ``S = gamma*e + de`` eq. 14, ``gamma = kp/kv`` eq. 30):

* :class:`ComputedTorque` -- the standard computed-torque law, paper eq. (8)::

      tau = M0(q) (ddq_d - kp e - kv de) + C0(q, dq) dq + F0(dq) + G0(q)

* :class:`RobustComputedTorque` -- eqs. (11)-(13): CTC plus a switching term.
  ``sign_convention="corrected"`` (default, DESIGN.md) adds ``-k sign(S)``, the
  sign the re-derived Lyapunov proof supports; ``"printed"`` adds ``+k sign(S)`` as
  printed in eq. (13).  With ``boundary_layer=phi`` the sign is replaced by
  ``sat(S/phi)`` (chattering reduction); :meth:`RobustComputedTorque.ultimate_bound`
  gives the resulting ultimate bound on ``S`` and ``e``.
* :class:`PDGravity` -- ``tau = -kp e - kv de + G0(q)`` with gains in torque units,
  a model-light baseline.

A controller is a frozen description (gains and options).  It is evaluated either by
:meth:`torque` (NumPy, batched, used as reference and by the NumPy backend of
:func:`rctc.sim.simulate`) or by the generated numba / C kernels of the simulator, which read
the same numbers from :meth:`kernel_parameters`.  Units: SI (rad, rad/s, N m).

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators",
eqs. (8), (11)-(14), (30).  Sign convention: DESIGN.md, "Corrected robust law".
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Union

import numpy as np

from rctc.errors import InputError

__all__ = [
    "ComputedTorque",
    "RobustComputedTorque",
    "PDGravity",
    "Controller",
    "NominalModel",
    "controller_from_gains",
    "sat",
]

#: Integer codes shared with the generated C kernel (rctc/sim/kernel_source.py).
KIND_CTC, KIND_SIGN, KIND_SAT, KIND_PDG = 0, 1, 2, 3

GainLike = Union[float, "np.ndarray", tuple]


def _positive(name: str, value, n=None, allow_zero=False) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or not np.all(np.isfinite(arr)):
        raise InputError(name, "a finite scalar or a 1-D array", value)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        raise InputError(name, "non-negative values" if allow_zero else "positive values", value)
    if n is not None and arr.ndim == 1 and arr.shape[0] != n:
        raise InputError(name, f"a scalar or an array of shape ({n},)", value)
    return arr


def _as_vector(value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    return np.broadcast_to(arr, (n,)).astype(float)


def sat(x):
    """Saturation ``sat(x) = clip(x, -1, 1)`` (the boundary-layer replacement of ``sign``)."""
    return np.clip(x, -1.0, 1.0)


@dataclass(frozen=True)
class NominalModel:
    """The controller's (nominal) model as batched NumPy callables.

    ``M0(q) -> (..., n, n)``, ``h0(q, dq) -> (..., n)`` with ``h0 = C0 dq + F0 + G0``,
    ``G0(q) -> (..., n)``.
    """

    M0: Callable
    h0: Callable
    G0: Callable


class _Base:
    kind: str = ""
    kind_code: int = -1
    is_discontinuous: bool = False

    def gamma_vector(self, n: int) -> np.ndarray:
        return _as_vector(self.kp, n) / _as_vector(self.kv, n)

    def k_vector(self, n: int) -> np.ndarray:
        return np.zeros(n)

    def kernel_parameters(self, n: int) -> np.ndarray:
        """Flat parameter vector read by the C kernel:
        ``[kp(n), kv(n), k(n), gamma(n), switch_sign, phi]``."""
        sgn = -1.0 if getattr(self, "sign_convention", "corrected") == "corrected" else 1.0
        phi = float(getattr(self, "boundary_layer", None) or 0.0)
        return np.concatenate(
            [_as_vector(self.kp, n), _as_vector(self.kv, n), self.k_vector(n),
             self.gamma_vector(n), [sgn, phi]]
        )

    def sliding_variable(self, e, de):
        """``S = gamma*e + de`` (eq. 14), batched ``(..., n)``."""
        e = np.asarray(e, dtype=float)
        return self.gamma_vector(e.shape[-1]) * e + np.asarray(de, dtype=float)

    def to_dict(self) -> dict:
        d = {"kind": self.kind}
        for name in ("kp", "kv", "k", "sign_convention", "boundary_layer"):
            if hasattr(self, name):
                v = getattr(self, name)
                d[name] = np.asarray(v).tolist() if isinstance(v, (np.ndarray, tuple, list)) else v
        return d


@dataclass(frozen=True)
class ComputedTorque(_Base):
    """Standard computed-torque control, paper eq. (8).

    Parameters
    ----------
    kp, kv : float or (n,) array
        Proportional gain (1/s^2) and derivative gain (1/s); positive.
    """

    kp: GainLike = 5.0
    kv: GainLike = 3.0
    kind = "ctc"
    kind_code = KIND_CTC

    def __post_init__(self):
        _positive("gains.kp", self.kp)
        _positive("gains.kv", self.kv)

    def torque(self, e, de, q, dq, ddq_d, nominal: NominalModel):
        """Batched torque ``(..., n)`` (N m) for errors and states ``(..., n)``."""
        n = np.shape(e)[-1]
        kp, kv = _as_vector(self.kp, n), _as_vector(self.kv, n)
        a = ddq_d - kp * e - kv * de
        return np.einsum("...ij,...j->...i", nominal.M0(q), a) + nominal.h0(q, dq)


@dataclass(frozen=True)
class RobustComputedTorque(_Base):
    """Robust computed-torque control, paper eqs. (11)-(13).

    ``tau = u_CTC (eq. 12) + s * k * sign(S)`` with ``s = -1`` for
    ``sign_convention="corrected"`` (DESIGN.md; the law the Lyapunov proof supports) and
    ``s = +1`` for ``"printed"`` (eq. 13 as printed).  ``S = gamma e + de`` with
    ``gamma = kp/kv`` (eq. 30).  With ``boundary_layer=phi > 0``, ``sign(S)`` becomes
    ``sat(S/phi)`` componentwise.

    Parameters
    ----------
    kp, kv : float or (n,) array
        CTC gains (1/s^2, 1/s), positive.
    k : float or (n,) array
        Switching gain (N m), non-negative; scalar or per joint.
    sign_convention : {"corrected", "printed"}
    boundary_layer : float or None
        Boundary-layer width ``phi`` (rad/s, same unit as ``S``); ``None`` = pure sign.
    """

    kp: GainLike = 5.0
    kv: GainLike = 3.0
    k: GainLike = 15.0
    sign_convention: str = "corrected"
    boundary_layer: float | None = None
    kind = "robust_ctc"

    def __post_init__(self):
        _positive("gains.kp", self.kp)
        _positive("gains.kv", self.kv)
        _positive("gains.k", self.k, allow_zero=True)
        if self.sign_convention not in ("corrected", "printed"):
            raise InputError("sign_convention", "'corrected' or 'printed'", self.sign_convention)
        if self.boundary_layer is not None:
            if not (np.isfinite(self.boundary_layer) and self.boundary_layer > 0):
                raise InputError("boundary_layer", "a positive width phi or None",
                                 self.boundary_layer)

    @property
    def kind_code(self) -> int:  # type: ignore[override]
        return KIND_SAT if self.boundary_layer is not None else KIND_SIGN

    @property
    def is_discontinuous(self) -> bool:  # type: ignore[override]
        return self.boundary_layer is None

    def k_vector(self, n: int) -> np.ndarray:
        return _as_vector(self.k, n)

    def switching(self, S):
        """``sign(S)`` or ``sat(S/phi)`` (batched)."""
        if self.boundary_layer is None:
            return np.sign(S)
        return sat(S / self.boundary_layer)

    def torque(self, e, de, q, dq, ddq_d, nominal: NominalModel):
        """Batched torque ``(..., n)`` (N m)."""
        n = np.shape(e)[-1]
        kp, kv = _as_vector(self.kp, n), _as_vector(self.kv, n)
        a = ddq_d - kp * e - kv * de
        tau = np.einsum("...ij,...j->...i", nominal.M0(q), a) + nominal.h0(q, dq)
        s = -1.0 if self.sign_convention == "corrected" else 1.0
        return tau + s * self.k_vector(n) * self.switching(self.sliding_variable(e, de))

    def with_k(self, k) -> "RobustComputedTorque":
        """Same law with another switching gain."""
        return RobustComputedTorque(self.kp, self.kv, k, self.sign_convention, self.boundary_layer)

    def ultimate_bound(self, rho_bound, *, mu0_min: float, mu_min: float, mu_max: float) -> dict:
        """Ultimate bound on ``S`` and ``e`` for the boundary-layer law (corrected sign).

        With ``V = S^T M S / 2`` and the closed loop ``M dS + C S = -kv M0 S - k sat(S/phi) - rho``
        (DESIGN.md), for ``k_i >= rho_i``::

            dV/dt <= -kv mu0_min |S|^2 + sum_i max_{|s|<=phi} (rho_i |s| - k_i s^2/phi)
                  <= -kv mu0_min |S|^2 + sum_i phi rho_i^2 / (4 k_i)

        so ``V`` decreases outside the ball ``|S| <= R``, ``R^2 = phi sum_i rho_i^2/(4 k_i) /
        (kv mu0_min)``, and ultimately ``|S|_2 <= R sqrt(mu_max/mu_min)`` (``mu`` = plant inertia
        bounds, ``mu0_min`` = nominal).  From ``de = -gamma e + S``: ``limsup |e_i| <= S_bar/gamma_i``.
        If some ``k_i < rho_i`` the switching term does not dominate outside the layer and the
        bound uses ``dV/dt <= -kv mu0_min |S|^2 + sum_i rho_i |S_i|`` instead
        (``R = |rho|_2 / (kv mu0_min)``).  The classical decoupled estimate ``|e_i| <= phi/gamma``
        (Slotine & Li, sec. 7.3) is reported too, labelled as heuristic for coupled inertia.

        Parameters
        ----------
        rho_bound : float or (n,) array
            ``sup |rho_i|`` (N m), e.g. ``BoundResult.k_required``.
        mu0_min, mu_min, mu_max : float
            Inertia eigenvalue bounds (kg m^2) of the nominal and of the true model
            (``rctc.lmi.inertia_bounds``).
        """
        if self.boundary_layer is None:
            raise InputError("boundary_layer", "a positive width phi (ultimate bound of the "
                             "boundary-layer law)", None)
        phi = float(self.boundary_layer)
        rho = np.abs(np.atleast_1d(np.asarray(rho_bound, dtype=float)))
        n = rho.shape[0]
        k = self.k_vector(n)
        kv = float(np.min(_as_vector(self.kv, n)))
        gamma = self.gamma_vector(n)
        if np.all(k >= rho) and np.all(k > 0):
            R = np.sqrt(phi * np.sum(rho ** 2 / (4.0 * k)) / (kv * mu0_min))
            regime = "k >= rho: switching dominates outside the layer"
        else:
            R = float(np.linalg.norm(rho)) / (kv * mu0_min)
            regime = "k < rho on some joint: bound from the PD term only"
        S_bar = float(R * np.sqrt(mu_max / mu_min))
        return {
            "S_bar": S_bar,
            "e_bar": (S_bar / gamma).tolist(),
            "e_bar_decoupled_heuristic": (phi / gamma).tolist(),
            "phi": phi,
            "regime": regime,
        }


@dataclass(frozen=True)
class PDGravity(_Base):
    """PD plus gravity compensation: ``tau = -kp e - kv de + G0(q)``.

    Parameters
    ----------
    kp : float or (n,) array
        Stiffness (N m / rad).
    kv : float or (n,) array
        Damping (N m s / rad).  ``S`` is reported with ``gamma = kp/kv``.
    """

    kp: GainLike = 100.0
    kv: GainLike = 20.0
    kind = "pd_gravity"
    kind_code = KIND_PDG

    def __post_init__(self):
        _positive("gains.kp", self.kp)
        _positive("gains.kv", self.kv)

    def torque(self, e, de, q, dq, ddq_d, nominal: NominalModel):
        n = np.shape(e)[-1]
        return -_as_vector(self.kp, n) * e - _as_vector(self.kv, n) * de + nominal.G0(q)


Controller = Union[ComputedTorque, RobustComputedTorque, PDGravity]


def controller_from_gains(gains, kind: str = "robust", *, sign_convention: str = "corrected",
                          boundary_layer: float | None = None) -> Controller:
    """Build a controller from :class:`rctc.problem.Gains`.

    ``kind``: ``"robust"`` (eqs. 11-13), ``"ctc"`` (eq. 8) or ``"boundary_layer"`` (needs
    ``boundary_layer``).
    """
    if kind == "ctc":
        return ComputedTorque(gains.kp, gains.kv)
    if kind == "robust":
        return RobustComputedTorque(gains.kp, gains.kv, gains.k, sign_convention, boundary_layer)
    if kind == "boundary_layer":
        if boundary_layer is None:
            raise InputError("boundary_layer", "a positive width phi", None)
        return RobustComputedTorque(gains.kp, gains.kv, gains.k, sign_convention, boundary_layer)
    raise InputError("controller", "'ctc', 'robust' or 'boundary_layer'", kind)
