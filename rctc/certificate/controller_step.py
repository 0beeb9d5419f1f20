"""The ``controller`` section of a certificate (issue 13): the controller people run.

Present only when the config has ``[controller]`` (``boundary_layer``, ``sample_period``,
``torque_limit``) or ``[requirements]`` (``tracking_error``).  It records, for the gains of the
config and ``u_ro,i = -k_i sat(S_i/phi_i)`` (optionally held by a zero-order hold of period h):

* the closed invariant tube and ``R_i >= sup |rho_i|`` over it, with the engine's partition
  (:func:`rctc.bound.ultimate.certify_ultimate`); under sampling the perturbation ``W`` and band;
* the certified all-time and ultimate bounds on ``||S||``, ``|e_i|``, ``|de_i|`` and the reaching
  times;
* the rigorous peak ``|tau_i|`` over the tube (:func:`rctc.bound.torque.peak_torque`) against
  ``torque_limit``, with the attained value and the reachable value at the initial set;

and a status: ``certified`` iff the tube closed, the ultimate ``|e_i|`` bound is at most
``tracking_error`` and the peak torque bound at most ``torque_limit`` (when given);
``not_certified`` iff an admissible initial state already needs more than ``torque_limit`` (a
witness); ``inconclusive`` otherwise (a bound larger than a requirement is not a proof that it fails).
``rctc verify`` re-derives every number (:mod:`rctc.certificate.verify.controller`).
"""
from __future__ import annotations

import numpy as np

from rctc.bound.torque import check_torque_limit, peak_torque
from rctc.bound.ultimate import certify_ultimate
from rctc.certificate.document import _plain

__all__ = ["controller_precheck", "controller_section", "controller_status", "controller_message",
           "CONTROLLER_WORK_BUDGET"]

#: box evaluations per joint of the tube's rho bound (a count: deterministic)
CONTROLLER_WORK_BUDGET = 20000
TORQUE_CELLS = 8000


def _vec(x, n):
    if x is None:
        return None
    return [float(v) for v in (x if isinstance(x, list) else [x] * n)]


def controller_precheck(problem, resolved: dict) -> None:
    """Input checks that need the model (``torque_limit`` above the gravity torque at rest): an
    :class:`~rctc.errors.InputError` naming the field before anything is computed."""
    ctl = resolved.get("controller") or {}
    if ctl.get("torque_limit") is not None:
        check_torque_limit(problem, _vec(ctl["torque_limit"], problem.n))


def controller_section(problem, resolved: dict, inertia_true, inertia_nom) -> dict | None:
    """The section (None when the config has neither ``[controller]`` nor ``[requirements]``)."""
    ctl, req = resolved.get("controller"), resolved.get("requirements")
    if ctl is None and req is None:
        return None
    n = problem.n
    ctl, req = ctl or {}, req or {}
    phi = _vec(ctl.get("boundary_layer"), n) or [0.0] * n
    h = ctl.get("sample_period")
    tm = _vec(ctl.get("torque_limit"), n)
    eps = _vec(req.get("tracking_error"), n)
    if tm is not None:
        check_torque_limit(problem, tm)
    wb = min(int(resolved["bound"].get("work_budget", CONTROLLER_WORK_BUDGET)), CONTROLLER_WORK_BUDGET)
    base = {"boundary_layer": phi, "sample_period": h, "torque_limit": tm, "tracking_error": eps,
            "work_budget": wb, "torque_cells": TORQUE_CELLS, "k": problem.gains.k_vector(n).tolist()}
    ok = (inertia_true is not None and inertia_nom is not None and inertia_true.status == "certified"
          and inertia_nom.status == "certified")
    if not ok:
        out = dict(base, ultimate=None, torque=None)
        out["status"] = controller_status(out)
        out["message"] = controller_message(out)
        return _plain(out)
    mus = (float(inertia_nom.mu_min), float(inertia_true.mu_min), float(inertia_true.mu_max))
    ult = certify_ultimate(problem, np.array(phi), inertia=mus, work_budget=wb, sample_period=h)
    tq = None
    if ult.certified:
        tq = peak_torque(problem, ult.e_tube, ult.de_tube, k=problem.gains.k_vector(n), phi=np.array(phi),
                         S_bound=ult.bounds.S_joint, max_cells=TORQUE_CELLS)
    ud = ult.to_dict(include_partition=True)
    ud.pop("message", None)
    out = dict(base, ultimate=ud, torque=None if tq is None else tq.to_dict())
    out["status"] = controller_status(out)
    out["message"] = controller_message(out)
    return _plain(out)


def controller_status(sec: dict) -> str:
    """The status from the recorded numbers (module docstring)."""
    ult, tq = sec.get("ultimate"), sec.get("torque")
    tm, eps = sec.get("torque_limit"), sec.get("tracking_error")
    if tm is not None and tq is not None and any(r > t for r, t in zip(tq["reachable"], tm, strict=True)):
        return "not_certified"
    if ult is None or ult.get("status") != "certified":
        return "inconclusive"
    b = ult["bounds"]
    if eps is not None and any(e > x for e, x in zip(b["e_ult"], eps, strict=True)):
        return "inconclusive"
    if tm is not None and (tq is None or any(u > t for u, t in zip(tq["upper"], tm, strict=True))):
        return "inconclusive"
    return "certified"


def _v(x) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in x) + "]"


def controller_message(sec: dict) -> str:
    """The message from the recorded numbers (``rctc verify`` regenerates it)."""
    st = sec["status"]
    ult, tq = sec.get("ultimate"), sec.get("torque")
    hold = (f", zero-order hold h = {sec['sample_period']:g} s" if sec.get("sample_period")
            else ", continuous time")
    law = f"k = {_v(sec['k'])} N m, phi = {_v(sec['boundary_layer'])} rad/s" + hold
    if ult is None:
        return f"{st}: {law}: inertia bounds not certified, no tube"
    if ult.get("status") != "certified":
        return f"{st}: {law}: no invariant tube found (the bound grows with the tube)"
    b = ult["bounds"]
    when = "asymptotically" if b["T_e"] is None else f"for t >= {b['T_e']:.4g} s"
    parts = [f"{st}: {law}: invariant tube |e_i| <= {_v(ult['e_tube'])} rad; for all t |e_i| <= "
             f"{_v(b['e_all'])} rad, |S_i| <= {_v(b['S_all_joint'])}; ultimate |e_i| <= {_v(b['e_ult'])} rad "
             f"{when}"]
    if sec.get("tracking_error") is not None:
        parts.append(f"required |e_i| <= {_v(sec['tracking_error'])}")
    if tq is not None:
        parts.append(f"peak |tau_i| <= {_v(tq['upper'])} N m (attained in the tube {_v(tq['lower'])}, "
                     f"at the initial set {_v(tq['reachable'])})")
    if sec.get("torque_limit") is not None:
        parts.append(f"torque_limit {_v(sec['torque_limit'])} N m")
    return "; ".join(parts)
