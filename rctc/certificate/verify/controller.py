"""Check ``controller`` (issue 13): every number of the controller section re-derived in arb from
the recorded inputs -- the section matches the config, the tube is ``T(s_tube)`` of the recorded
``s_tube``, the recorded partition re-evaluated (:func:`rctc.bound.ultimate.verify_rho_over_tube`)
gives at most the recorded ``R``, the sampled-data perturbation and band, the all-time and ultimate
bounds (:func:`rctc.bound.ultimate.bounds_on_tube`) and the closure ``S_all,i < s_tube,i`` are
recomputed, the peak torque is recomputed, and the status and message are regenerated.

For planar arms the recorded partition of ``R`` is also re-evaluated with the verifier's own model
(:func:`rctc.certificate.independent_rho.partition_upper_bounds`: own Lagrangian, own arb centred
forms), which must confirm ``R`` within 0.1 %.  The re-runs of the generator's code path
(rctc.bound) after ``R`` catch tampering and non-determinism, not a bug shared by both; for planar
arms everything after ``R`` is therefore also re-derived independently
(:func:`rctc.certificate.independent_controller.confirm`: the tube arithmetic, the own tube
metric, the own sampled-data perturbation ``W``, band and in-layer band, the Lyapunov covers, the
all-time and ultimate bounds, the own peak torque and the reachable corners).  A claim the own
derivation contradicts (an attained value above it, or wrong arithmetic) fails the check; one it
cannot confirm within its budget (:data:`CONTROLLER_CELLS` box evaluations per joint of the peak
torque, work units) makes the
check unconfirmed (verify inconclusive, exit 4) only if the verdict relies on it (a certified
controller section: the closure, ``e_ult`` against ``tracking_error``, the peak torque against
``torque_limit``; a ``not_certified`` one: the reachable torque above the limit), otherwise the
message names it.  URDF arms: not re-derived, the message says the section is only
tamper-checked.
"""
from __future__ import annotations

import numpy as np

from rctc.bound.torque import peak_torque
from rctc.bound.ultimate import bounds_on_tube, initial_S0, tube_of, verify_rho_over_tube
from rctc.certificate import independent_controller as ictl
from rctc.certificate import independent_rho as irho
from rctc.certificate.controller_step import _vec, controller_message, controller_status
from rctc.certificate.document import _plain
from rctc.certificate.verify.context import Context, Fail, Unconfirmed, first_diff, need

#: box evaluations per joint of the own peak-torque re-derivation (work units, not seconds)
CONTROLLER_CELLS = ictl.TORQUE_CELLS


# long: one re-derivation per recorded quantity, in the order of the proof
def check(ctx: Context) -> str:
    """The ``controller`` check (module docstring); returns the message of a pass, raises
    :class:`Fail` naming the field."""
    cert = ctx.cert
    need(ctx.cfg is not None, "config invalid")
    res = ctx.cfg.resolved
    sec = cert.get("controller")
    if sec is None:
        need(res.get("controller") is None and res.get("requirements") is None,
             "controller: missing although the config has [controller] or [requirements]")
        return "no controller section (no [controller] / [requirements] in the config)"
    problem = ctx.cfg.problem
    n = problem.n
    ctl, req = res.get("controller") or {}, res.get("requirements") or {}
    need(sec.get("boundary_layer") == (_vec(ctl.get("boundary_layer"), n) or [0.0] * n),
         "controller.boundary_layer != config")
    need(sec.get("sample_period") == ctl.get("sample_period"), "controller.sample_period != config")
    need(sec.get("torque_limit") == _vec(ctl.get("torque_limit"), n), "controller.torque_limit != config")
    need(sec.get("tracking_error") == _vec(req.get("tracking_error"), n),
         "controller.tracking_error != config")
    k = problem.gains.k_vector(n)
    need(sec.get("k") == k.tolist(), "controller.k != gains.k")
    phi = np.asarray(sec["boundary_layer"], float)
    h = sec["sample_period"]
    ult = sec.get("ultimate")
    msg = "no tube"
    if ult is not None:
        lt, ln = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
        need(lt is not None and ln is not None and lt["status"] == "certified"
             and ln["status"] == "certified",
             "controller.ultimate: recorded without certified inertia bounds")
        need([ult["mu0_min"], ult["mu_min"], ult["mu_max"]] == [ln["mu_min"], lt["mu_min"], lt["mu_max"]],
             "controller.ultimate.mu*: not the certified inertia bounds of lmi")
        need(ult["S0"] == initial_S0(problem), "controller.ultimate.S0 != max ||gamma e0 + de0||")
        need(ult["k"] == k.tolist() and ult["phi"] == phi.tolist(), "controller.ultimate.k/phi != section")
        if ult["status"] == "certified":
            msg = _check_tube(problem, ult, k, phi, h, None if ctx.urdf else cert["config"])
            tq = sec.get("torque")
            need(tq is not None, "controller.torque: missing for a closed tube")
            new = peak_torque(problem, np.asarray(ult["e_tube"]), np.asarray(ult["de_tube"]), k=k, phi=phi,
                              S_bound=ult["bounds"]["S_all_joint"], max_cells=int(sec["torque_cells"]))
            d = first_diff(tq, _plain(new.to_dict()), "controller.torque", rtol=0, atol=0)
            need(d is None, f"peak torque not reproduced: {d}")
            msg += f"; peak |tau| <= {max(new.upper):.4g} N m reproduced"
    need(controller_status(sec) == sec["status"], f"controller.status {sec['status']!r} != the numbers")
    need(controller_message(sec) == sec["message"], "controller.message != the numbers")
    own = _own_derivation(ctx, sec)
    return f"controller section re-derived ({sec['status']}): {msg}{own}"


def _v(x) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in x) + "]"


def _own_derivation(ctx: Context, sec: dict) -> str:
    """The verifier's own derivation after ``R`` (module docstring): a contradicted claim raises
    :class:`Fail`, an unconfirmed one the verdict relies on :class:`Unconfirmed`; else the part of
    the message naming the own numbers."""
    ult = sec.get("ultimate")
    if ult is None or ult.get("status") != "certified":
        return ""
    if ctx.urdf:
        return ("; NOT re-derived independently (URDF arm: the verifier's own model is planar): the "
                "arithmetic after R and the peak torque are only tamper-checked (rctc.bound re-run)")
    cells = int(getattr(ctx, "controller_cells", None) or CONTROLLER_CELLS)
    res = ictl.confirm(ctx.cert, cells=cells)
    if res["contradicted"]:
        c = res["contradicted"][0]
        raise Fail(f"controller.{c['claim']}: contradicted by the verifier's own derivation: {c['why']}")
    relied = [u for u in res["unconfirmed"] if u["relied"]]
    if relied:
        u = relied[0]
        nums = f" (own {_v(u['own'])}, recorded {_v(u['recorded'])})" if "own" in u else ""
        raise Unconfirmed(f"controller.{u['claim']}: not confirmed by the verifier's own derivation within "
                          f"{cells} box evaluations per joint: {u['why']}{nums}; the verdict "
                          "relies on it")
    own = res["own"]
    ly = own["lyapunov"]
    out = (f"; independently re-derived (own tube metric, sampled-data bound, Lyapunov covers, peak "
           f"torque): |S_i| <= "
           f"{_v(ly['S_all_joint'])}, |e_i| <= {_v(ly['e_all'])}, ultimate |e_i| <= "
           f"{_v(own['ultimate']['e_ult'])}")
    if "torque" in own:
        out += f", peak |tau_i| <= {_v(own['torque']['upper'])} N m"
    out += f" ({len(res['confirmed'])} claims confirmed)"
    if res["unconfirmed"]:
        out += ("; not confirmed by the own derivation (the verdict does not rely on them): "
                + ", ".join(u["claim"] for u in res["unconfirmed"]))
    if "sampled" in own:
        out += f", own sampled-data |w_i| <= {_v(own['sampled']['W'])} N m, band {_v(own['sampled']['band'])}"
    return out


def _check_tube(problem, ult, k, phi, h, cert_config=None) -> str:
    s = np.asarray(ult["s_tube"], dtype=float)
    E, dE = tube_of(problem, s)
    need(E.tolist() == ult["e_tube"] and dE.tolist() == ult["de_tube"],
         "controller.ultimate.e_tube/de_tube != T(s_tube)")
    part = ult.get("partition")
    need(isinstance(part, dict) and isinstance(part.get("trees"), dict),
         "controller.ultimate.partition: missing")
    R_re = verify_rho_over_tube(problem, part)
    R = np.asarray(ult["R"], float)
    need(np.all(R_re <= R * (1 + 1e-12)), f"controller.ultimate.R {R.tolist()} below the re-evaluated "
         f"partition {R_re.tolist()}")
    own_note = ""
    if cert_config is not None:     # the verifier's own model on the same partition (planar arms)
        own = irho.partition_upper_bounds(cert_config, dict(part, tube={"e_max": list(ult["e_tube"]),
                                                                       "de_max": list(ult["de_tube"])}),
                                         refine_to=[float(x) * (1 + 1e-3) for x in R])
        own_u = np.asarray(own["per_joint"], float)
        need(own_u.shape == R.shape and np.all(np.isfinite(own_u)) and np.all(own_u <= R * (1 + 1e-3)),
             f"controller.ultimate.R {R.tolist()} not confirmed by the verifier's own model: "
             f"{own_u.tolist()}")
        own_note = f", confirmed by the verifier's own model ({np.array2string(own_u, precision=5)})"
    smp = ult.get("sampled")
    met = ult.get("metric")
    if h is not None:
        need(smp is not None, "controller.ultimate.sampled: missing for a sampled-data controller")
    b, sp, mt = bounds_on_tube(problem, s, E, dE, R, k=k, phi=phi, sample_period=h,
                               sample_cells=int(smp["detail"]["cells"]) if smp is not None else 256,
                               metric_cells=None if met is None else int(met["cells"]),
                               inertia=(ult["mu0_min"], ult["mu_min"], ult["mu_max"]))
    if h is not None:
        d = first_diff(smp, _plain(sp.to_dict()), "controller.ultimate.sampled", rtol=0, atol=0)
        need(d is None, f"sampled-data perturbation not reproduced: {d}")
    d = first_diff(met, _plain(mt), "controller.ultimate.metric", rtol=0, atol=0)
    need(d is None, f"tube inertia bounds not reproduced: {d}")
    d = first_diff(ult["bounds"], _plain(b.to_dict()), "controller.ultimate.bounds", rtol=0, atol=0)
    need(d is None, f"ultimate bounds not reproduced: {d}")
    need(np.all(b.S_joint < s), f"controller: tube not closed: S_all_i = {b.S_joint.tolist()} >= "
         f"s_tube = {s.tolist()}")
    need(np.all(b.e_all < E) and np.all(b.de_all < dE), "controller: bounds not strictly inside the tube")
    return (f"tube closed (|S_i| <= {np.array2string(b.S_joint, precision=4)} < s_tube), R re-evaluated "
            f"<= recorded{own_note}, ultimate |e| <= {max(b.e_ult):.4g} rad reproduced (the arithmetic "
            "from R to the bounds re-runs rctc.bound's code)")
