"""Step messages, step statuses and the verdict as functions of the recorded numbers.

Shared by :func:`rctc.certificate.steps.certify`, which writes them, and by the ``text`` and
``verdict`` checks of :func:`rctc.certificate.verify.verify_certificate`, which regenerate them
from the numbers in the file: a message or reason that does not follow from the recorded numbers
makes a certificate invalid.
"""
from __future__ import annotations

from rctc.certificate.document import _PASS, STEPS, _num, _nums

_AUDIT_CHECKS = (("mass_matrix_spd", "symbolic"), ("skew_symmetry", "symbolic"),
                 ("mass_matrix_spd", "numeric"), ("skew_symmetry", "numeric"),
                 ("mass_matrix_spd_on_box", "symbolic"))
#: the audit of a model given by programs only (a URDF arm): sampled checks + positive masses
_AUDIT_CHECKS_PROGRAM = (("mass_matrix_spd", "numeric"), ("skew_symmetry", "numeric"),
                         ("regressor_identity", "numeric"), ("positive_masses_on_box", "box"))


def _audit_message(checks: list) -> str:
    """The model-audit step message, a function of the recorded checks' names and statuses."""
    if not checks:
        return "rctc.model.properties is not available: model properties not audited"
    failed = [f"{c['name']} ({c['method']})" for c in checks if c["status"] not in ("proved", "passed")]
    if not failed and not any(c["method"] == "symbolic" for c in checks):   # a program (URDF) model
        return ("M symmetric positive definite, dM/dt - 2C skew-symmetric and M a + C v + G + F = Y pi "
                "checked at seeded samples (sampled: evidence, not proofs); link masses positive on the "
                "box; M > 0 over the box is the inertia step's certified mu_min")
    if not failed:
        return ("M symmetric positive definite and dM/dt - 2C skew-symmetric (proved symbolically, "
                "checked at seeded samples)")
    return f"failed: {', '.join(failed)}"


def _inertia_message(true: dict | None, nom: dict | None, region: dict | None = None) -> str:
    """The inertia step message, a function of the recorded inertia results and of the recorded
    q-region ``lmi.inertia_region`` (``None``: the bounds hold for every q of the joint ranges)."""
    if true is None or nom is None:
        return "rctc.lmi.core is not available: inertia bounds not certified"
    if _inertia_ok(true, nom):
        # the region's numbers are checked by verify's tube check, not quoted here
        where = "the box" if region is None else \
            "the box and the configuration tube q_d(t) +- E_q (lmi.inertia_region)"
        return (f"mu_min(M) = {_num(true['mu_min'])}, mu_max(M) = {_num(true['mu_max'])} over "
                f"{where}; mu_min(M0) = {_num(nom['mu_min'])}, mu_max(M0) = {_num(nom['mu_max'])}")
    return (f"not certified: true M {true['status']} (mu_min = {_num(true['mu_min'])}), nominal M0 "
            f"{nom['status']} (mu_min = {_num(nom['mu_min'])}); see unverified.lmi for the solver's notes")


def _inertia_ok(true: dict, nom: dict) -> bool:
    return (true["status"] == "certified" and nom["status"] == "certified"
            and true["mu_min"] is not None and nom["mu_min"] is not None
            and true["mu_min"] > 0 and nom["mu_min"] > 0)


def _inertia_step_status(true: dict, nom: dict) -> str:
    """Status of the inertia step: passed, inconclusive (a budget ran out: issue 12) or failed."""
    if _inertia_ok(true, nom):
        return _PASS
    return "inconclusive" if {true["status"], nom["status"]} <= {"certified", "inconclusive"} else "failed"


_BOUND_STEP = {"certified": _PASS, "not_certified": "failed", "inconclusive": "inconclusive"}


def _bound_message(d: dict) -> str:
    """The bound step message, a function of the recorded numbers (bound status, k, U, L)."""
    b = d.get("bound")
    if b is None or d.get("rho") is None:
        return "rctc.bound.engine is not available: the mismatch is not bounded"
    k, U = d["k_given"], d["k_required"]
    L = [jb["lower"] for jb in d["rho"]["per_joint"]]
    head = (f"certified sup|rho_i| <= U = {_nums(U)}, witnessed >= L = {_nums(L)}; "
            f"k = {_nums(k)}")
    st = b["status"]
    if st == "certified":
        return head + ": k_i >= U_i on every joint"
    if st == "inconclusive":
        und = [i + 1 for i in range(len(k)) if L[i] <= k[i] < U[i]]
        return (head + f": undecided on joint(s) {', '.join(map(str, und))} (L_i <= k_i < U_i) "
                f"within the work budget of {b.get('work_budget')} boxes per objective")
    bad = [i + 1 for i in range(len(k)) if k[i] < L[i]]
    if bad:
        return head + f": k_i < L_i (an attained |rho_i|) on joint(s) {', '.join(map(str, bad))}"
    return head + ": not certified (the tube is not invariant; see unverified.tube_reason)"


def _disturbance_desc(kind: str, d) -> str:
    """Description of the simulated disturbance (a function of the config)."""
    d = [float(x) for x in d]
    if kind == "none" or not any(x > 0 for x in d):
        return "none"
    if kind == "worst_case":
        return f"worst case: tau_d,i = d_i sign(rho0_i), d = {_nums(d)}"
    return f"d_i sin(t), d = {_nums(d)}"


_SIM_SKIPPED = "simulation validation disabled in the config (simulation.enabled = false)"
_SIM_NOT_RUN = "rctc.sim.closed_loop is not available: no simulation validation"


def _sim_message(sim: dict, bound_status: str | None) -> str:
    """The simulation step message, a function of the recorded simulation section (summary,
    settings, case kinds, vertex sample, minimal_k) and the bound's status.  Claims only what the
    runs showed: nothing about runs in the tube when no run stayed in it."""
    st, sm = sim["settings"], sim["summary"]
    N = sm["cases"]
    head = (f"{N} closed-loop runs ({', '.join(sim['case_kinds'])}), t_final = {_num(st['t_final'])} s, "
            f"dt = {_num(st['dt'])} s ({st['control_update']} control update), disturbance "
            f"{st['disturbance']}")
    parts = [head]
    vs = sim.get("vertex_sample")
    if vs:
        parts.append(f"the vertices are a deterministic sample of {vs['sampled']} of the "
                     f"{vs['total']} box vertices (evidence only)")
    mk = sim.get("minimal_k")
    problems = []
    if mk is not None and mk["status"] == "failed":
        problems.append("the certified k* did not keep S = 0 in simulation (see simulation.minimal_k)")
    if sm["diverged"] == N:
        problems.append(f"all {N} runs diverged")
    else:
        if sm["diverged"]:
            problems.append(f"{sm['diverged']} of {N} runs diverged")
        if sm["sliding_lost"]:
            problems.append(f"sliding (|S_i| <= s_tol in the second half) lost in {sm['sliding_lost']} "
                            f"of {N} runs")
        if sm["rho_above_bound"]:
            problems.append(f"|rho_i| exceeds the certified bound by more than "
                            f"{_num(st['rho_tolerance'])} (relative) along {sm['rho_above_bound']} of "
                            f"the {sm['in_tube']} runs that stayed in the tube (max ratio "
                            f"{_num(sm['max_rho_over_upper_in_tube'], 4)})")
    passed = not problems
    if passed:
        parts.append("no divergence, sliding kept")
    else:
        parts.append("; ".join(problems))
    if sm["diverged"] < N and sm.get("max_rho_over_upper") is not None:
        it = sm["in_tube"]
        if it == 0:
            parts.append("no run stayed in the tube, so |rho| was not compared with U")
        elif not sm["rho_above_bound"]:
            parts.append(f"|rho| within U on the {it} of {N} runs that stayed in the tube"
                         if it < N else f"|rho| within U on all {N} runs (all stayed in the tube)")
    if bound_status not in (None, "certified") and not passed:
        parts.append("expected, since k is not certified")
    if mk is not None and mk["status"] == "passed":
        parts.append(f"at k = k* the law kept the certified behaviour on all {mk['n_cases']} worst cases "
                     f"(dt = {_num(mk['dt'])} s), k_emp = {_num(mk['k_emp'], 4)}, conservatism "
                     f"k*/k_emp = {_num(mk['conservatism'], 4)}")
    return "; ".join(parts)


def _sim_passed(sim: dict) -> bool:
    sm, mk = sim["summary"], sim.get("minimal_k")
    return (sm["diverged"] == 0 and sm["sliding_lost"] == 0 and sm["rho_above_bound"] == 0
            and (mk is None or mk["status"] != "failed"))


def _verdict(d: dict) -> tuple[str, list[str]]:
    """``(verdict, reasons)`` from the recorded numbers: shared by certify and re-derived by
    :func:`verify_certificate` (and ``rctc report``).

    * ``certified``: every step passed (simulation may be skipped) and ``k_i >= U_i`` per joint;
    * ``not_certified``: the condition provably fails -- some ``k_i < L_i`` (an attained
      ``|rho_i|``), the tube fails although ``k >= U``, no bound at all, or a step failed/not run;
    * ``inconclusive``: nothing fails but ``L_i <= k_i < U_i`` on some joint (the search's work
      budget ran out inside the gap).
    """
    proven, undecided = [], []
    kg = d["k_given"]
    kr = d.get("k_required") or []
    rho = d.get("rho")
    lowers = [jb["lower"] for jb in rho["per_joint"]] if rho else []
    if len(kr) != len(kg) or (rho is not None and len(lowers) != len(kg)):
        proven.append(f"k_required has {len(kr)} entries and rho {len(lowers)} joints for "
                      f"{len(kg)} gains")
    # a length mismatch is reported above; the joints present are still judged
    for i, (k, U) in enumerate(zip(kg, kr, strict=False)):
        L = lowers[i] if i < len(lowers) else None
        if U is None:
            proven.append(f"joint {i + 1}: no certified bound on sup|rho_{i + 1}|")
        elif k >= U:
            continue
        elif L is not None and k < L:
            proven.append(f"joint {i + 1}: k_given = {_num(k)} < L = {_num(L)} = |rho_{i + 1}| "
                          "attained at the witness (the condition k_i >= sup|rho_i| fails)")
        else:
            undecided.append(f"joint {i + 1}: L = {_num(L)} <= k_given = {_num(k)} < U = {_num(U)} "
                             "(undecided within the bound's gap)")
    tube = d.get("tube")
    if tube is not None and not tube.get("invariant", False) and not proven and not undecided:
        proven.append("the error tube is not invariant although k_i >= U_i (see unverified.tube_reason)")
    for s in STEPS:
        st = d["steps"][s]["status"]
        if s == "bound" or st == _PASS or (s == "simulation" and st == "skipped"):
            continue
        (undecided if st == "inconclusive" else proven).append(f"{s} step {st} (see steps.{s}.message)")
    ctl = d.get("controller")   # issue 13: the boundary-layer / sampled / torque-limit claims
    if ctl is not None and ctl.get("status") != "certified":
        (proven if ctl.get("status") == "not_certified" else undecided).append(
            f"controller: {ctl.get('status')} (see controller.message)")
    reasons = proven + undecided
    verdict = "not_certified" if proven else ("inconclusive" if undecided else "certified")
    return verdict, reasons
