"""Check ``decay``: every recorded rate of ``lmi.decay`` re-derived from the recorded inertia
bounds, gains, ``k_given`` and ``U`` (an independent re-statement of the bound of
:func:`rctc.lmi.core.decay_rates`: ``dW/dt <= -a W - b`` with ``W = sqrt(V)``).
"""
from __future__ import annotations

import math

import numpy as np

from rctc.certificate.document import _plain
from rctc.certificate.verify.context import (
    Context,
    first_diff,
    need,
)


def check(ctx: Context) -> str:
    """The ``decay`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    dec = cert["lmi"].get("decay")
    if dec is None:
        need(cert.get("rho") is None or cert["lmi"]["inertia_true"] is None,
             "lmi.decay: missing although the bound and the inertia bounds exist")
        return "no decay rates recorded"
    lt, ln_ = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
    g = ctx.config["gains"]
    kv, gam = g["kv"], g["kp"] / g["kv"]
    rate_V = 2.0 * kv * ln_["mu_min"] / lt["mu_max"]
    kg = np.asarray(cert["k_given"], float)
    U = np.asarray(cert["k_required"], dtype=float)
    eta = kg - U
    e0 = np.asarray(ctx.config["initial_error"]["e"], float)
    de0 = np.asarray(ctx.config["initial_error"]["de"], float)
    S0 = float(np.linalg.norm(gam * e0 + de0))
    # reaching time of dW/dt <= -a W - b, W = sqrt(V) (independent re-statement of the bound)
    if S0 <= 0:
        T = 0.0
    elif not eta.min() > 0:
        T = None
    else:
        a, b = rate_V / 2, float(eta.min()) / math.sqrt(2 * lt["mu_max"])
        T = math.log1p(a * math.sqrt(lt["mu_max"] / 2) * S0 / b) / a
    inertia_ok = lt["status"] == "certified" and ln_["status"] == "certified"
    bst = (cert.get("bound") or {}).get("status")
    ok = inertia_ok and bool(np.all(eta >= 0)) and bst == "certified"
    status = "certified" if ok else ("inconclusive" if inertia_ok and bst == "inconclusive"
                                     else "not_certified")
    expect = {"status": status, "rate_V": rate_V,
              "rate_S": rate_V / 2, "eta": eta.tolist(), "reaching_time": T, "gamma": gam,
              "time_constant_e": 1.0 / gam, "time_to_5_percent": math.log(20) / gam, "S0": S0,
              "mu_max_true": lt["mu_max"], "mu_min_true": lt["mu_min"],
              "mu_min_nominal": ln_["mu_min"],
              "margins": {"eta_min": float(eta.min()), "k_over_U_min": float(np.min(kg / U))}}
    expect = {k: v for k, v in expect.items() if k in dec or k in ("status", "rate_V", "eta")}
    d = first_diff(dec, _plain(expect), "lmi.decay", rtol=1e-9, atol=1e-12)
    need(d is None, f"{d}")
    return (f"V rate {rate_V:.4g}/s, " + ("no reaching-time bound (some k_i < U_i)" if T is None
                                          else f"reaching time {T:.4g} s") + " re-derived")
