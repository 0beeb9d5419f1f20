"""Argument handling shared by the numeric arms (:class:`rctc.model.planar.Manipulator`,
:class:`rctc.model.urdf.SpatialArm`): validated float arrays, batch shapes, stacked outputs."""
from __future__ import annotations

import numpy as np

from rctc.errors import InputError


def real_array(name: str, x, width: int) -> np.ndarray:
    """``x`` as a finite float array whose last axis has length ``width`` (InputError otherwise)."""
    try:
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, f"an array of real numbers with last axis {width}", x) from None
    if x.ndim == 0 or x.shape[-1] != width:
        raise InputError(name, f"an array whose last axis has length {width}", x.shape)
    if not np.all(np.isfinite(x)):
        raise InputError(name, "finite values", "array containing NaN or inf")
    return x


def batch_shape(**arrays) -> tuple:
    """Broadcast batch shape of the named arrays (leading axes); InputError if incompatible."""
    try:
        return np.broadcast_shapes(*(x.shape[:-1] for x in arrays.values()))
    except ValueError:
        raise InputError(", ".join(arrays), "batch (leading) shapes that broadcast together",
                         {k: x.shape for k, x in arrays.items()}) from None


def stack_outputs(vals, shape, out_shape) -> np.ndarray:
    """Scalar-per-entry outputs (each broadcast to ``shape``) stacked into ``shape + out_shape``."""
    full = [np.broadcast_to(np.asarray(x, dtype=float), shape) for x in vals]
    return np.stack(full, axis=-1).reshape(shape + out_shape)
