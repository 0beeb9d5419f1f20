"""Check ``text`` (structural: a failure stops verification): every per-joint array has ``n``
entries; step statuses mirror the recorded results; the simulation settings are the config's;
every step message and every reason is regenerated from the recorded numbers
(:mod:`rctc.certificate.messages`) and must equal the recorded text.
"""
from __future__ import annotations

from rctc.budgets import DEFAULT_WORK_BUDGET
from rctc.certificate.document import _PASS, STEPS
from rctc.certificate.messages import (
    _AUDIT_CHECKS,
    _AUDIT_CHECKS_PROGRAM,
    _BOUND_STEP,
    _SIM_NOT_RUN,
    _SIM_SKIPPED,
    _audit_message,
    _bound_message,
    _disturbance_desc,
    _inertia_message,
    _inertia_step_status,
    _sim_message,
    _sim_passed,
    _verdict,
)
from rctc.certificate.verify.context import Context, need, short


def shapes(cert: dict, n: int) -> None:
    """Every per-joint array has exactly n entries (NumPy broadcasting would hide a short one)."""
    def need_len(path: str, x, m: int = n):
        need(isinstance(x, list) and len(x) == m,
             f"{path}: expected {m} entries, got {len(x) if isinstance(x, list) else short(x)}")

    need_len("k_given", cert["k_given"])
    need_len("k_required", cert["k_required"])
    if cert.get("margins") is not None:
        for k in ("absolute", "relative", "satisfied"):
            need_len(f"margins.{k}", cert["margins"][k])
    rho = cert.get("rho")
    if rho is not None:
        need_len("rho.per_joint", rho["per_joint"])
        entries = [(f"rho.per_joint[{i}]", jb) for i, jb in enumerate(rho["per_joint"])] \
            + [("rho.inf_norm", rho["inf_norm"]), ("rho.two_norm", rho["two_norm"])]
        for p, jb in entries:
            w = jb["witness"]
            for k in ("e", "de", "sigma", "tau_d"):
                need_len(f"{p}.witness.{k}", w[k])
            if "rho" in w:
                need_len(f"{p}.witness.rho", w["rho"])
    t = cert.get("tube")
    if t is not None:
        for k in ("e_max", "de_max", "e0", "de0"):
            need_len(f"tube.{k}", t[k])
    dec = (cert.get("lmi") or {}).get("decay")
    if dec is not None and "eta" in dec:
        need_len("lmi.decay.eta", dec["eta"])
    sim = cert.get("simulation") or {}
    if sim.get("summary"):
        for k in ("max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail", "max_abs_rho",
                  "peak_tau", "max_iae"):
            need_len(f"simulation.summary.{k}", sim["summary"][k])
        for i, c in enumerate(sim.get("cases", [])):
            for k in ("max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail", "max_abs_rho",
                      "iae", "peak_tau"):
                need_len(f"simulation.cases[{i}].{k}", c[k])
        need_len("simulation.settings.s_tol", sim["settings"]["s_tol"])


def _statuses(ctx: Context) -> None:
    """Step statuses that mirror the recorded results (audit checks, bound, inertia)."""
    cert, c = ctx.cert, ctx.config
    st = cert["steps"]
    audit_checks = cert["model_audit"]["checks"]
    # statuses that mirror each other
    exp_audit = _PASS if audit_checks and all(x["status"] in ("proved", "passed")
                                              for x in audit_checks) else None
    if st["model_audit"]["status"] != "not_run":
        need(st["model_audit"]["status"] == (exp_audit or "failed"),
             f"steps.model_audit.status {st['model_audit']['status']!r} inconsistent with "
             "model_audit.checks")
    b = cert.get("bound")
    if b is None:
        need(st["bound"]["status"] == "not_run" and cert.get("rho") is None,
             "steps.bound.status: bound results missing but the step ran")
    else:
        need(st["bound"]["status"] == _BOUND_STEP[b["status"]],
             f"steps.bound.status {st['bound']['status']!r} inconsistent with bound.status "
             f"{b['status']!r}")
        need(b["rel_gap_target"] == c["bound"]["rel_gap"],
             f"bound.rel_gap_target {b['rel_gap_target']!r} != config bound.rel_gap")
        wb = c["bound"].get("work_budget", DEFAULT_WORK_BUDGET)
        need(b["work_budget"] == wb, f"bound.work_budget {b['work_budget']!r} != config "
             f"bound.work_budget {wb!r}")
    lt, ln_ = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
    if lt is None or ln_ is None:
        need(st["inertia"]["status"] == "not_run", "steps.inertia.status: no inertia results")
    else:
        need(st["inertia"]["status"] == _inertia_step_status(lt, ln_),
             f"steps.inertia.status {st['inertia']['status']!r} inconsistent with the LMI statuses")
        need(lt.get("nominal_only") in (None, False) and ln_.get("nominal_only") in (None, True),
             "lmi.inertia_*.nominal_only: swapped")


def _simulation_settings(ctx: Context) -> None:
    """The simulation section against the config (settings, status)."""
    cert, c = ctx.cert, ctx.config
    st = cert["steps"]
    sim = cert["simulation"]
    need(st["simulation"]["status"] == sim["status"],
         "steps.simulation.status: differs from simulation.status")
    cs = c["simulation"]
    if sim["status"] in ("skipped", "not_run"):
        extra = sorted(set(sim) - {"status"})
        need(not extra, f"simulation.{extra[0] if extra else ''}: recorded although the simulation "
             "was not run")
        need((sim["status"] == "skipped") == (not cs["enabled"]),
             "simulation.status: 'skipped' iff simulation.enabled = false in the config")
    else:
        need(cs["enabled"], "simulation.status: simulated although disabled in the config")
        se = sim["settings"]
        need(isinstance(se["dt"], (int, float)) and se["dt"] > 0 and se["dt"] == cs["dt"],
             f"simulation.settings.dt {se['dt']!r} is not the config's dt {cs['dt']!r}")
        need(se["t_final"] == float(cs["t_final"]), f"simulation.settings.t_final "
             f"{se['t_final']!r} != config {cs['t_final']!r}")
        need(se["control_update"] == cs["control_update"], "simulation.settings.control_update "
             "!= config simulation.control_update")
        need(se["rho_tolerance"] == cs["rho_tolerance"],
             "simulation.settings.rho_tolerance != config simulation.rho_tolerance")
        need(se["disturbance"] == _disturbance_desc(cs["disturbance"], c["disturbance"]["bound"]),
             f"simulation.settings.disturbance {short(se['disturbance'])} is not the config's "
             "disturbance")
        need(all(isinstance(x, (int, float)) and x > 0 for x in se["s_tol"]),
             "simulation.settings.s_tol: not positive")
        need(sim["status"] == (_PASS if _sim_passed(sim) else "failed"),
             "simulation.status inconsistent with its summary counts")


def _messages(ctx: Context) -> None:
    """Every step message and reason regenerated from the recorded numbers."""
    cert = ctx.cert
    st = cert["steps"]
    audit_checks = cert["model_audit"]["checks"]
    sim = cert["simulation"]
    # messages: regenerated from the recorded numbers
    if st["model_audit"]["status"] != "not_run":
        got = [(x["name"], x["method"]) for x in audit_checks]
        want = list(_AUDIT_CHECKS_PROGRAM if ctx.urdf else _AUDIT_CHECKS)
        need(got == want, f"model_audit.checks: {got} are not the audit's checks {want}")
    else:
        need(not audit_checks, "model_audit.checks: present although the audit was not run")
    exp = {"model_audit": _audit_message(audit_checks),
           "inertia": _inertia_message(cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"],
                                      cert["lmi"].get("inertia_region")),
           "bound": _bound_message(cert)}
    if sim["status"] == "skipped":
        exp["simulation"] = _SIM_SKIPPED
    elif sim["status"] == "not_run":
        exp["simulation"] = _SIM_NOT_RUN
    else:
        exp["simulation"] = _sim_message(sim, None if cert.get("bound") is None
                                         else cert["bound"]["status"])
    quotes = {"model_audit": "model_audit.checks", "inertia": "lmi.inertia_*.mu_min/mu_max",
              "bound": "k_given, k_required, rho.per_joint[*].lower, bound.status",
              "simulation": "simulation.summary/settings/minimal_k"}
    for s in STEPS:
        need(st[s]["message"] == exp[s], f"steps.{s}.message: recorded "
             f"{short(st[s]['message'])} is not the message of the recorded numbers "
             f"{short(exp[s])} (the message or a number it quotes was edited: {quotes[s]})")
    _, reasons = _verdict(cert)
    for i in range(max(len(reasons), len(cert["reasons"]))):
        a = cert["reasons"][i] if i < len(cert["reasons"]) else None
        b = reasons[i] if i < len(reasons) else None
        need(a == b, f"reasons[{i}]: recorded {short(a)}, regenerated from the numbers {short(b)}")


def check(ctx: Context) -> str:
    """The ``text`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    n = ctx.n
    shapes(ctx.cert, n)
    _statuses(ctx)
    _simulation_settings(ctx)
    _messages(ctx)
    return "messages and reasons regenerated from the recorded numbers; settings match the " \
           f"config; every per-joint array has {n} entries"
