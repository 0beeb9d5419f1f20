"""Check ``gains``: ``k_given`` from the config, ``k_required = U`` per joint, margins consistent.
"""
from __future__ import annotations

import numpy as np

from rctc.certificate.verify.context import (
    Context,
    close,
    need,
)


def check(ctx: Context) -> str:
    """The ``gains`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    c = ctx.config
    n = ctx.n
    k = c["gains"]["k"]
    kv = [float(x) for x in k] if isinstance(k, list) else [float(k)] * n
    need(cert["k_given"] == kv, f"k_given {cert['k_given']} != config gains.k {kv}")
    if cert.get("rho") is None:
        need(cert["margins"] is None and all(x is None for x in cert["k_required"])
             and cert["k_scalar_required"] is None, "k_required/margins recorded without a bound")
        return "k_given matches the config (no k_required)"
    ups = [jb["upper"] for jb in cert["rho"]["per_joint"]]
    need(close(cert["k_required"], ups, rtol=0),
         f"k_required {cert['k_required']} != per-joint upper bounds {ups}")
    need(close(cert["k_scalar_required"], max(ups), rtol=0), "k_scalar_required != max_i U_i")
    kg, kr = np.asarray(kv), np.asarray(ups)
    m = cert["margins"]
    need(close(m["absolute"], kg - kr, rtol=1e-12) and close(m["relative"], (kg - kr) / kr, rtol=1e-12)
         and m["satisfied"] == [bool(a >= b) for a, b in zip(kg, kr, strict=True)],
         "margins: inconsistent with k_given and k_required")
    return "k_given from the config; k_required = U per joint; margins consistent"
