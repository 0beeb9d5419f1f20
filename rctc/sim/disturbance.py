"""External disturbance ``tau_d(t)`` of the simulated plant (paper eq. 1, Section 5).

Units: N m, time in s.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Disturbance"]


@dataclass(frozen=True, eq=False)
class Disturbance:
    """External disturbance ``tau_d(t)`` (N m), entering as in eq. (1): ``... + tau_d = tau``.

    Use the constructors: :meth:`paper`, :meth:`function`, :meth:`constant`, :meth:`worst_case`.
    """

    kind: str  # "function" | "worst_case"
    func: Callable | None = None
    amplitude: np.ndarray | None = None
    description: str = ""

    @classmethod
    def paper(cls, start: float = 3.0, amplitude: float = 1.0, n: int = 2, *,
              shifted: bool = False) -> "Disturbance":
        """The paper's ``sin t`` on every joint, switched on at ``t = start`` (Section 5).

        ``shifted=False``: ``tau_d = a sin(t) H(t - start)``; ``shifted=True``:
        ``a sin(t - start) H(t - start)`` (a sine source started at ``start``).
        """
        s, a = float(start), float(amplitude)

        def f(t):
            t = np.asarray(t, dtype=float)
            arg = t - s if shifted else t
            v = np.where(t >= s, a * np.sin(arg), 0.0)
            return np.repeat(v[..., None], n, axis=-1)

        desc = f"{a:g}*sin(t{'-' + format(s, 'g') if shifted else ''}) for t >= {s:g} s"
        return cls("function", f, None, desc)

    @classmethod
    def function(cls, func: Callable, description: str = "") -> "Disturbance":
        """Any ``func(t (m,)) -> (m, n)`` (same for every sample of the batch)."""
        return cls("function", func, None, description or "custom")

    @classmethod
    def constant(cls, values) -> "Disturbance":
        v = np.asarray(values, dtype=float)
        return cls("function", lambda t: np.broadcast_to(v, np.shape(t) + v.shape).copy(), None,
                   f"constant {v.tolist()}")

    @classmethod
    def worst_case(cls, bound) -> "Disturbance":
        """Adversarial ``tau_d,i = d_i sign(rho0_i)`` (``rho0`` = mismatch without ``tau_d``),
        sampled and held over each step: it attains ``sup|rho_i| = sup|rho0_i| + d_i``."""
        d = np.abs(np.asarray(bound, dtype=float))
        return cls("worst_case", None, d, f"worst case |tau_d,i| <= {d.tolist()}")
