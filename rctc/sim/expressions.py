"""Symbolic plant / controller models of the simulator and their batched NumPy evaluation.

:class:`DynamicsExpressions` holds ``M, C, G, F`` as SymPy expressions in ``(q, dq, theta)``
(built from a :class:`rctc.model.Manipulator` or by hand, e.g. the paper's printed eq. 37); the C
kernels (:mod:`rctc.sim.kernel_source`) and the NumPy backend (:mod:`rctc.sim.numpy_backend`) are
generated from it.  Units: SI (rad, rad/s, kg m^2, N m).
"""
from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import numpy as np
import sympy as sp

__all__ = ["DynamicsExpressions", "solve_batched"]


@dataclass(frozen=True, eq=False)
class DynamicsExpressions:
    """Symbolic ``M, C, G, F`` in ``(q, dq, theta)`` used to generate the simulator kernel.

    Built from a :class:`rctc.model.Manipulator` (:meth:`from_manipulator`) or by hand (e.g. the
    paper's printed eq. 37, see :func:`rctc.papers.ahmed_robust_ctc.reproduce.printed_model`).
    ``theta`` must be the
    same ordered parameter symbols for plant and nominal model.
    """

    q: tuple
    dq: tuple
    theta: tuple
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    F: sp.Matrix
    name: str = "derived"

    @classmethod
    def from_manipulator(cls, manipulator) -> "DynamicsExpressions":
        return _from_symbolic(manipulator.model)   # its rctc.model.interface.DynamicsModel

    @property
    def n(self) -> int:
        return len(self.q)

    @functools.cached_property
    def key(self) -> str:
        txt = sp.srepr((self.q, self.dq, self.theta, self.M, self.C, self.G, self.F))
        return hashlib.sha256(txt.encode()).hexdigest()[:16]

    @functools.cached_property
    def numpy_functions(self) -> "_NumpyModel":
        return _NumpyModel(self)


@functools.lru_cache(maxsize=None)
def _from_symbolic(sd) -> DynamicsExpressions:
    return DynamicsExpressions(tuple(sd.q), tuple(sd.dq), tuple(sd.theta), sd.M, sd.C, sd.G, sd.F,
                               "derived")


class _NumpyModel:
    """Lambdified fused expressions, batched over leading axes of ``q, dq, v (..., n)``."""

    def __init__(self, ex: DynamicsExpressions):
        n = ex.n
        self.n = n
        vs = sp.symbols(f"_v1:{n + 1}", real=True)
        dqv = sp.Matrix(ex.dq)
        h = ex.C * dqv + ex.G + ex.F
        Cv = ex.C * sp.Matrix(vs)
        args = list(ex.q) + list(ex.dq) + list(ex.theta)
        self._Mh = sp.lambdify(args, list(ex.M) + list(h), modules="numpy", cse=True)
        self._Cv = sp.lambdify(args + list(vs), list(Cv), modules="numpy", cse=True)

    @staticmethod
    def _cols(x):
        return [x[..., i] for i in range(x.shape[-1])]

    def Mh(self, q, dq, theta):
        """``M (..., n, n)`` and ``h = C dq + G + F (..., n)``."""
        n = self.n
        vals = self._Mh(*self._cols(q), *self._cols(dq), *self._cols(theta))
        shape = np.broadcast_shapes(q.shape[:-1], dq.shape[:-1], theta.shape[:-1])
        vals = [np.broadcast_to(np.asarray(v, dtype=float), shape) for v in vals]
        M = np.stack(vals[:n * n], -1).reshape(shape + (n, n))
        h = np.stack(vals[n * n:], -1)
        return M, h

    def Cv(self, q, dq, v, theta):
        vals = self._Cv(*self._cols(q), *self._cols(dq), *self._cols(theta), *self._cols(v))
        shape = np.broadcast_shapes(q.shape[:-1], dq.shape[:-1], v.shape[:-1], theta.shape[:-1])
        return np.stack([np.broadcast_to(np.asarray(x, dtype=float), shape) for x in vals], -1)


def solve_batched(M, b):
    """Batched ``M^{-1} b``; closed form for n = 2."""
    if M.shape[-1] == 2:
        a, bb, c, d = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
        det = a * d - bb * c
        return np.stack([(d * b[..., 0] - bb * b[..., 1]) / det,
                         (a * b[..., 1] - c * b[..., 0]) / det], -1)
    return np.linalg.solve(M, b[..., None])[..., 0]
