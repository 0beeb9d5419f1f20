"""What every verify check shares: the :class:`Context` (the untrusted document, the verifier's
settings, what earlier checks established), the failure signal :class:`Fail` / :func:`need`, and
tolerant comparisons (:func:`close`, :func:`first_diff`).

Nothing in a certificate is evaluated as code: trajectory strings go through the safe parser
(:func:`rctc.expr.parse_expression`, in :func:`traj_funcs`).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from rctc.budgets import DEFAULT_INERTIA_CELLS
from rctc.certificate.document import _dotted
from rctc.expr import T, parse_expression
from rctc.problem.config import ResolvedConfig


class Fail(Exception):
    """A check failed; the message names the field."""


class Unconfirmed(Fail):
    """A check could not confirm a recorded claim within the verifier's own work budget, and
    found nothing that contradicts it (no point value above the claim): "could not confirm",
    not "found wrong".  Verify then says inconclusive (exit 4), never valid."""


@dataclass
class Context:
    """The shared state of one :func:`rctc.certificate.verify.verify_certificate` run.

    Attributes
    ----------
    cert : dict
        The certificate (untrusted parsed JSON).
    inertia_cells : int
        Cells (work units) of each inertia re-proof.
    n_samples : int
        Independent random samples of the falsification check of the upper bounds.
    resimulate : bool
        Re-run the simulation validation.
    cfg : ResolvedConfig or None
        The re-validated config (set by the ``config`` check; None until then or if it failed).
    warnings : list of str
        Not failures (e.g. library versions differ).
    """

    cert: dict
    inertia_cells: int = DEFAULT_INERTIA_CELLS
    n_samples: int = 20000
    resimulate: bool = True
    cfg: ResolvedConfig | None = None
    warnings: list = field(default_factory=list)
    #: directories a relative ``config.model.urdf`` is looked up in (the certificate's, ...)
    base_dirs: tuple = ()
    #: the directory the URDF was found relative to (set by the ``urdf`` check)
    urdf_base: str | None = None

    @property
    def urdf(self) -> bool:
        """The recorded model is a URDF arm (``config.model.urdf`` or ``config.model.robot``)."""
        m = self.cert.get("config", {}).get("model", {})
        return isinstance(m, dict) and ("urdf" in m or "robot" in m)

    @property
    def config(self) -> dict:
        """The recorded config section."""
        return self.cert["config"]

    @property
    def n(self) -> int:
        """Number of links (joints) of the recorded model."""
        m = self.cert["config"]["model"]
        return len(m["joints"]) if self.urdf else len(m["links"])

    def tube(self) -> dict:
        """The recorded tube (a failure if missing)."""
        t = self.cert.get("tube")
        need(t is not None, "tube: missing")
        return t


def close(a, b, rtol=1e-9, atol=1e-12) -> bool:
    if a is None or b is None:
        return a is None and b is None
    try:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return False
    if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return False
    tol = atol + rtol * np.maximum(np.abs(a), np.abs(b))
    return bool(np.all(np.abs(a - b) <= tol))


def need(cond: bool, msg: str) -> None:
    if not cond:
        raise Fail(msg)


def short(x, n: int = 60) -> str:
    r = repr(x)
    return r if len(r) <= n else r[:n] + "..."


def first_diff(rec, new, path: str, rtol: float = 1e-9, atol: float = 1e-12) -> str | None:
    """The first field (dotted path) where ``rec`` and ``new`` differ (numbers: relative
    tolerance ``rtol``; lists must have equal lengths; dicts equal keys), else None."""
    if isinstance(new, bool) or isinstance(rec, bool):
        return None if rec is new or (type(rec) is type(new) and rec == new) else \
            f"{path}: recorded {short(rec)}, recomputed {short(new)}"
    if isinstance(new, (int, float)) and isinstance(rec, (int, float)):
        return None if close(rec, new, rtol=rtol, atol=atol) else \
            f"{path}: recorded {short(rec)}, recomputed {short(new)}"
    if isinstance(new, dict) and isinstance(rec, dict):
        if set(new) != set(rec):
            extra = sorted(set(rec) - set(new)) + sorted(set(new) - set(rec))
            return f"{path}.{extra[0]}: present in only one of recorded / recomputed"
        for k in sorted(new):
            r = first_diff(rec[k], new[k], f"{path}.{k}", rtol, atol)
            if r:
                return r
        return None
    if isinstance(new, list) and isinstance(rec, list):
        if len(new) != len(rec):
            return f"{path}: {len(rec)} entries recorded, {len(new)} recomputed"
        for i, (a, b) in enumerate(zip(rec, new, strict=True)):
            r = first_diff(a, b, f"{path}[{i}]", rtol, atol)
            if r:
                return r
        return None
    return None if rec == new else f"{path}: recorded {short(rec)}, recomputed {short(new)}"



@functools.lru_cache(maxsize=32)
def traj_funcs(q_d: tuple):
    """``t -> (q_d, dq_d, ddq_d)`` from the config's strings via the safe parser
    (:func:`rctc.expr.parse_expression`; nothing in a certificate is evaluated as code)."""
    ex = [parse_expression(s, field=f"config.trajectory.q_d[{i}]") for i, s in enumerate(q_d)]
    d1 = [sp.diff(e, T) for e in ex]
    d2 = [sp.diff(e, T, 2) for e in ex]
    return sp.lambdify(T, [ex, d1, d2], "math")


def non_finite(x, path=()) -> str | None:
    """Dotted path of the first NaN/inf number in a JSON document, else None."""
    if isinstance(x, float) and not math.isfinite(x):
        return _dotted(path)
    if isinstance(x, dict):
        for k, v in x.items():
            r = non_finite(v, path + (k,))
            if r:
                return r
    elif isinstance(x, list):
        for i, v in enumerate(x):
            r = non_finite(v, path + (i,))
            if r:
                return r
    return None
