"""Check ``witnesses``: every witness of the lower bounds lies in the domain (box, time range,
tube, ``sigma = sgn(dq)``, disturbance bound) and re-evaluates with the verifier's own dynamics
(:func:`rctc.certificate.independent.rho_at`) to the recorded ``|rho_i|``; the gaps re-computed.
"""
from __future__ import annotations

import numpy as np

from rctc.certificate import independent as ind
from rctc.certificate import independent_spatial as isp
from rctc.certificate.verify.context import (
    Context,
    close,
    need,
    traj_funcs,
)


def witness_value(ctx: Context, w, where: str):
    c = ctx.config
    n = ctx.n
    th = w["theta"]
    unc = c["uncertainty"]["absolute"]
    need(all(k in th for k in unc), f"{where}.theta: an uncertain parameter is missing")
    full = (isp.full_theta if ctx.urdf else ind.full_theta)(c, {k: th[k] for k in unc})
    for k, v in th.items():
        need(k in full, f"{where}.theta: unknown parameter {k!r}")
        need(close(full[k], v, rtol=1e-9, atol=1e-12),
             f"{where}.theta.{k} = {v!r} is not the config's value/tie ({full[k]!r})")
    for k, (lo, hi) in unc.items():
        x = th[k]
        need(lo - 1e-12 * abs(lo) <= x <= hi + 1e-12 * abs(hi),
             f"{where}.theta.{k} = {x!r} outside [{lo}, {hi}]")
    t0, t1 = c["trajectory"]["t_range"]
    need(t0 <= w["t"] <= t1, f"{where}.t = {w['t']!r} outside {[t0, t1]}")
    tube = ctx.tube()
    e, de = np.asarray(w["e"], float), np.asarray(w["de"], float)
    need(e.shape == (n,) and de.shape == (n,), f"{where}.e/de: expected {n} entries")
    need(np.all(np.abs(e) <= np.asarray(tube["e_max"]))
         and np.all(np.abs(de) <= np.asarray(tube["de_max"])),
         f"{where}.e/de: outside the tube")
    d = np.asarray(c["disturbance"]["bound"], float)
    tau = np.asarray(w["tau_d"], float)
    need(tau.shape == (n,) and np.all(np.abs(tau) <= d * (1 + 1e-12)),
         f"{where}.tau_d: exceeds the disturbance bound")
    f = traj_funcs(tuple(c["trajectory"]["q_d"]))
    dq = np.array(f(float(w["t"]))[1], float) + de
    sig = np.asarray(w["sigma"], float)
    need(sig.shape == (n,), f"{where}.sigma: expected {n} entries")
    for i in range(n):
        if dq[i] != 0:
            need(sig[i] == np.sign(dq[i]),
                 f"{where}.sigma[{i}] = {sig[i]} but sgn(dq_{i + 1}) = {np.sign(dq[i])}")
        else:
            need(abs(sig[i]) <= 1, f"{where}.sigma[{i}] outside [-1, 1]")
    if ctx.urdf:    # Pinocchio on the re-read URDF (rctc.certificate.independent_spatial)
        rho = isp.rho_at(c, {k: th[k] for k in unc}, w["t"], e, de, sig, tau, ctx.base_dirs)
    else:
        rho = ind.rho_at(c, {k: th[k] for k in th}, w["t"], e, de, sig, tau)
    rho = np.asarray(rho, float)
    need(rho.shape == (n,) and np.all(np.isfinite(rho)), f"{where}: rho not finite at the witness")
    if "rho" in w:
        need(close(rho, w["rho"], rtol=1e-9 if ctx.urdf else 1e-8, atol=1e-9),
             f"{where}.rho {w['rho']} re-evaluates to {rho.tolist()}")
    return rho


def _gap(U, L):
    """``(U - L) / L`` (None unless ``L > 0``)."""
    return None if not L > 0 else (U - L) / L


def check(ctx: Context) -> str:
    """The ``witnesses`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    rho_d = cert.get("rho")
    if rho_d is None:
        return "no rho bounds (bound step not run)"
    msgs = []
    lowers = []
    for i, jb in enumerate(rho_d["per_joint"]):
        where = f"rho.per_joint[{i}]"
        rho = witness_value(ctx, jb["witness"], f"{where}.witness")
        val = abs(float(rho[i])) + 0.0
        need(close(val, jb["lower"], rtol=1e-9 if ctx.urdf else 1e-8, atol=1e-9),
             f"{where}.lower: |rho_{i + 1}| at the witness is {val!r}, recorded {jb['lower']!r}")
        need(jb["lower"] <= jb["upper"], f"{where}: lower {jb['lower']!r} > upper {jb['upper']!r}")
        need(close(jb["gap"], _gap(jb["upper"], jb["lower"]), rtol=1e-9),
             f"{where}.gap {jb['gap']!r} != (U - L)/L")
        lowers.append(jb["lower"])
        msgs.append(f"|rho_{i + 1}| = {val:.6g}")
    inf = rho_d["inf_norm"]
    rho = witness_value(ctx, inf["witness"], "rho.inf_norm.witness")
    need(any(close(abs(r), inf["lower"], rtol=1e-8, atol=1e-9) for r in rho),
         f"rho.inf_norm.lower {inf['lower']!r} is no |rho_i| at its witness ({np.abs(rho).tolist()})")
    need(close(inf["lower"], max(lowers), rtol=1e-12),
         "rho.inf_norm.lower != max of the joints' lower bounds")
    need(inf["lower"] <= inf["upper"], "rho.inf_norm: lower > upper")
    need(close(inf["gap"], _gap(inf["upper"], inf["lower"]), rtol=1e-9),
         f"rho.inf_norm.gap {inf['gap']!r} != (U - L)/L")
    two = rho_d["two_norm"]
    rho = witness_value(ctx, two["witness"], "rho.two_norm.witness")
    need(close(float(np.linalg.norm(rho)), two["lower"], rtol=1e-8, atol=1e-9),
         f"rho.two_norm.lower: ||rho||_2 at the witness is {float(np.linalg.norm(rho))!r}, "
         f"recorded {two['lower']!r}")
    need(two["lower"] <= two["upper"], "rho.two_norm: lower > upper")
    need(close(two["gap"], _gap(two["upper"], two["lower"]), rtol=1e-9),
         f"rho.two_norm.gap {two['gap']!r} != (U - L)/L")
    how = "with Pinocchio on the re-read URDF" if ctx.urdf else "independently"
    return f"witnesses in the domain and re-evaluated {how}: " + ", ".join(msgs)
