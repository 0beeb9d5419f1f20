"""The one JSON encoder of rctc: canonical, deterministic, strict.

Every JSON rctc writes or hashes (resolved configs and their ``input_hash``, certificates, the
``--json`` outputs of the CLI) goes through :func:`to_plain`, so the same data always gives the
same bytes:

* keys are sorted (and must be strings: a non-string key is a ``TypeError``, never a silent
  ``str()`` that could merge ``1`` and ``"1"``);
* NumPy scalars and arrays become plain ``bool`` / ``int`` / ``float`` / nested lists; tuples
  become lists;
* a non-finite float (``nan``, ``inf``, also inside an array) is a ``ValueError`` naming where it
  sits: JSON has no such numbers, and a certificate must never carry one silently;
* floats are written with Python's shortest round-trip ``repr`` (what :mod:`json` does), which is
  platform independent for IEEE doubles;
* any other type is a ``TypeError`` (no ``default=str`` fallbacks that would hide a bug).

:func:`canonical_json` is the hashing form (no whitespace, ASCII only); :func:`sha256_of` is
``"sha256:<hex>"`` of it; :func:`dumps` is the human-readable form written to files.
"""
from __future__ import annotations

import hashlib
import json
import math
from typing import Any

import numpy as np

__all__ = ["to_plain", "dumps", "canonical_json", "sha256_of"]


def to_plain(obj: Any, path: str = "$") -> Any:
    """``obj`` as plain JSON data (dict / list / str / int / float / bool / None).

    ``path`` is the JSONPath-like location used in error messages (``$.config.gains.k[1]``).
    Raises ``TypeError`` for an unsupported type or a non-string key, ``ValueError`` for a
    non-finite number.
    """
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if not math.isfinite(v):
            raise ValueError(f"{path}: non-finite number {v!r} cannot be written as JSON")
        return v
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise TypeError(f"{path}: key {k!r} is a {type(k).__name__}, JSON keys must be strings")
            out[k] = to_plain(v, f"{path}.{k}")
        return out
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist(), path)
    if isinstance(obj, (list, tuple)):
        return [to_plain(v, f"{path}[{i}]") for i, v in enumerate(obj)]
    raise TypeError(f"{path}: a {type(obj).__name__} cannot be written as JSON")


def dumps(obj: Any, *, indent: int | None = 1, ensure_ascii: bool = True) -> str:
    """Readable deterministic JSON (sorted keys, ``indent`` spaces), without a trailing newline."""
    return json.dumps(to_plain(obj), sort_keys=True, indent=indent, allow_nan=False,
                      ensure_ascii=ensure_ascii)


def canonical_json(obj: Any) -> str:
    """Canonical JSON: sorted keys, no whitespace, ASCII only, shortest round-trip float repr."""
    return json.dumps(to_plain(obj), sort_keys=True, separators=(",", ":"), allow_nan=False,
                      ensure_ascii=True)


def sha256_of(obj: Any) -> str:
    """``"sha256:<64 hex>"`` of :func:`canonical_json` of ``obj`` (its ASCII bytes)."""
    return "sha256:" + hashlib.sha256(canonical_json(obj).encode("ascii")).hexdigest()
