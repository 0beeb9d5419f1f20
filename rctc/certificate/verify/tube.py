"""Check ``tube``: the invariant error tube re-derived from the initial set, the gains and the
certified inertia bounds; ``invariant`` iff ``k_given >= U``.
"""
from __future__ import annotations

import math

import numpy as np

from rctc.certificate.verify.context import (
    Context,
    close,
    need,
)


def check(ctx: Context) -> str:
    """The ``tube`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    if cert.get("tube") is None:
        return "no tube (bound step not run)"
    c = ctx.config
    t = cert["tube"]
    gam = c["gains"]["kp"] / c["gains"]["kv"]
    e0 = np.asarray(c["initial_error"]["e"], float)
    de0 = np.asarray(c["initial_error"]["de"], float)
    need(close(t["e0"], e0, rtol=0) and close(t["de0"], de0, rtol=0), "tube.e0/de0 != config")
    S0 = float(np.linalg.norm(gam * e0 + de0))
    need(close(t["S0"], S0, rtol=1e-12), f"tube.S0 {t['S0']!r} != ||gamma e0 + de0|| = {S0!r}")
    ratio = 1.0
    if S0 > 0:
        lt = cert["lmi"]["inertia_true"]
        need(lt is not None and lt["status"] == "certified",
             "tube: non-zero initial set without certified inertia bounds")
        need(t["mu_min"] is not None and t["mu_min"] <= lt["mu_min"] * (1 + 1e-15)
             and t["mu_max"] >= lt["mu_max"] * (1 - 1e-15),
             "tube.mu_min/mu_max: tighter than the certified inertia bounds")
        ratio = math.sqrt(t["mu_max"] / t["mu_min"])
    eps, floor = float(t["inflation"]), float(t["floor"])
    need(eps >= 0 and floor > 0, "tube.inflation/floor: not positive")
    s = max((1 + eps) * ratio * S0, floor)
    E = (1 + eps) * np.maximum(e0, s / gam)
    dE = s + gam * E
    need(t["S_max"] >= s * (1 - 1e-12), f"tube.S_max {t['S_max']!r} < {s!r}")
    need(np.all(np.asarray(t["e_max"]) >= E * (1 - 1e-12))
         and np.all(np.asarray(t["de_max"]) >= dE * (1 - 1e-12)),
         "tube.e_max/de_max: the tube does not contain the invariant set of the argument")
    need(np.all(np.asarray(t["e_max"]) > e0) and np.all(np.asarray(t["de_max"]) > de0),
         "tube: initial set not strictly inside the tube")
    kr = cert["k_required"]
    inv = all(a >= b for a, b in zip(cert["k_given"], kr, strict=True))
    need(bool(t["invariant"]) == inv, f"tube.invariant = {t['invariant']} but k_given >= U is {inv}")
    return f"tube re-derived (||S|| <= {s:.3g}); invariant = {inv}"
