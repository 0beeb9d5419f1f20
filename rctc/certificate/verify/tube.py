"""Check ``tube``: the invariant error tube re-derived from the initial set, the gains and the
certified inertia bounds; ``invariant`` iff ``k_given >= U``.  When the inertia bounds hold on a
q-region only (``lmi.inertia_region``: joint boxes covering ``q_d(t) + [-E_q, E_q]``, issue 12),
certified bounds need a closed region and every tube that used them (the bound's, the
boundary-layer controller's) must lie inside it: ``e_max_i <= E_q_i`` (a cheap interval check;
the argument is in :func:`rctc.bound.inertia.tube_inertia_bounds`).  Else the certificate is
invalid.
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
    reg = _region(cert, ctx.n)
    if cert.get("tube") is None:
        return "no tube (bound step not run)" + reg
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
    return f"tube re-derived (||S|| <= {s:.3g}); invariant = {inv}" + reg


def _finite_list(x, n: int) -> bool:
    return isinstance(x, list) and len(x) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x)


def _region(cert: dict, n: int) -> str:
    """The q-region of the inertia bounds against the tubes that used them ('' without a region)."""
    reg = cert["lmi"].get("inertia_region")
    if reg is None:
        return ""
    E_q = reg.get("E_q")
    need(_finite_list(E_q, n) and all(v > 0 for v in E_q),
         f"lmi.inertia_region.E_q: expected {n} finite positive half-widths")
    lt, ln_ = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
    used = lt is not None and ln_ is not None and lt["status"] == "certified" \
        and ln_["status"] == "certified"
    if not used:
        return "; inertia region recorded, bounds not certified (not used)"
    need(reg.get("closed") is True, "lmi.inertia_region.closed: certified inertia bounds on a "
         "region the tube was not shown to stay in")
    et = reg.get("e_tube")
    need(_finite_list(et, n) and all(a <= b for a, b in zip(et, E_q, strict=True)),
         f"lmi.inertia_region.e_tube {et!r}: not inside E_q = {E_q!r}")
    Eq = np.asarray(E_q, float)
    t = cert.get("tube")
    if t is not None:
        need(bool(np.all(np.asarray(t["e_max"], float) <= Eq)),
             f"tube.e_max {t['e_max']!r}: the tube leaves the q-region of the inertia bounds "
             f"(lmi.inertia_region.E_q = {E_q!r})")
    ult = (cert.get("controller") or {}).get("ultimate")
    if isinstance(ult, dict) and ult.get("e_tube") is not None:
        need(bool(np.all(np.asarray(ult["e_tube"], float) <= Eq)),
             f"controller.ultimate.e_tube {ult['e_tube']!r}: the tube leaves the q-region of the "
             f"inertia bounds (lmi.inertia_region.E_q = {E_q!r})")
    return (f"; inside the inertia q-region |e_i| <= E_q ({reg['pieces']} trajectory pieces, "
            f"max E_q {max(E_q):.3g} rad)")
