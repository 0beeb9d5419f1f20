"""Reports of a certificate: a self-contained HTML page (jinja2 template, autoescaped, plots
embedded as base64 PNG), a Markdown page with ``plots/*.png``, and :func:`write_outputs`.

Everything in a certificate is data: the HTML template escapes every string
(``autoescape=True``), the Markdown report turns a ``<`` that could open a tag into ``&lt;``.
Plots use the :class:`matplotlib.figure.Figure` object API (no pyplot state, no global backend
switch); legends sit outside the axes; each curve has its own colour.

Both reports are rendered from one list of sections; a section is a title and blocks
(``{"kind": "p", "spans": [...]}``, ``{"kind": "ul", "items": [...]}``, ``{"kind": "table",
"header": [...], "rows": [[...]]}``); a span is ``(style, text)`` with style ``""``, ``"b"`` or
``"code"``.
"""
from __future__ import annotations

import base64
import io
import re
from pathlib import Path

import numpy as np
from jinja2 import Environment, PackageLoader, StrictUndefined
from matplotlib.figure import Figure

from rctc.certificate import independent as ind
from rctc.certificate import independent_spatial as isp
from rctc.certificate.document import STEPS, Certificate, _atomic_write, _hint
from rctc.certificate.verify import VerifyResult, report_checks
from rctc.certificate.verify.context import traj_funcs

#: colours of the simulated runs: none of them is a bound's or the gain's colour
TRACE_COLORS = ("tab:blue", "tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive",
                "tab:cyan", "navy", "darkgoldenrod", "teal")
U_COLOR, L_COLOR, K_COLOR = "tab:red", "tab:orange", "tab:green"

_PLOT_CAPTIONS = {
    "gap.png": "the bracket [L, U] of sup |rho| and the given gain (the gap)",
    "rho_trajectory.png": "|rho_i(t)| over the trajectory's time range at each joint's witness (its "
                          "parameters and error state, worst disturbance sign), against U_i, L_i and k_i",
    "rho.png": "rho over time along the simulated worst-case runs against ±U (certified) and ±L (witness); "
               "U bounds rho only inside the invariant tube, so a run that leaves it (k too small) can "
               "exceed U",
    "errors.png": "tracking errors e(t)",
    "torques.png": "joint torques tau(t)",
    "sliding.png": "sliding variable S(t)",
}


def _md_code(s: str) -> str:
    """No raw HTML from a certificate in the Markdown report: a ``<`` that could open a tag or a
    comment becomes ``&lt;`` (``<=`` stays readable)."""
    return re.sub(r"<(?=[A-Za-z/!?])", "&lt;", str(s))


def _md_escape(s: str) -> str:
    """Markdown text: as :func:`_md_code`, and ``*`` is literal (``2*pi*t`` is no emphasis)."""
    return _md_code(s).replace("*", "\\*")


def _cell(s: str) -> str:
    """A Markdown table cell: escaped, pipes and line breaks neutralised."""
    return _md_escape(s).replace("|", "\\|").replace("\n", " ")


_HTML_ENV = Environment(loader=PackageLoader("rctc.certificate", "templates"), autoescape=True,
                        undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
_MD_ENV = Environment(loader=PackageLoader("rctc.certificate", "templates"), autoescape=False,
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                      keep_trailing_newline=True)
_MD_ENV.filters["md"] = _md_escape
_MD_ENV.filters["cell"] = _cell
_MD_ENV.filters["mdcode"] = _md_code


# ----------------------------------------------------------------------------------------------
# formatting and blocks
# ----------------------------------------------------------------------------------------------
def _fmt(x, nd=6) -> str:
    """A value for the report: numbers to ``nd`` significant digits, lists bracketed."""
    if x is None:
        return "n/a"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_fmt(v, nd) for v in x) + "]"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, (int, float)):
        return f"{x:.{nd}g}"
    return str(x)


def _pct(g, nd: int = 3) -> str:
    return "n/a" if g is None else f"{100 * g:.{nd}g} %"


def _p(*spans) -> dict:
    """A paragraph; each span is a string or ``(style, text)``."""
    return {"kind": "p", "spans": [s if isinstance(s, tuple) else ("", s) for s in spans]}


def _ul(items) -> dict:
    """A bullet list; each item is a string or a list of spans."""
    return {"kind": "ul", "items": [_p(*(it if isinstance(it, list) else [it]))["spans"] for it in items]}


def _table(header, rows) -> dict:
    return {"kind": "table", "header": [str(h) for h in header],
            "rows": [[str(c) for c in r] for r in rows]}


# ----------------------------------------------------------------------------------------------
# sections
# ----------------------------------------------------------------------------------------------
_LINK_KEYS = (("m", "mass", "m [kg]"), ("l", "length", "l [m]"), ("lc", "com", "lc [m]"),
              ("I", "inertia", "I [kg m²]"), ("v", "viscous", "v [N m s]"), ("p", "coulomb", "p [N m]"))


def _is_urdf(cert: dict) -> bool:
    m = cert["config"]["model"]
    return "urdf" in m or "robot" in m


def _n_joints(cert: dict) -> int:
    m = cert["config"]["model"]
    return len(m["joints"]) if _is_urdf(cert) else len(m["links"])


def _common_rows(c: dict) -> list:
    g, tr = c["gains"], c["trajectory"]
    return [["gains", f"kp = {_fmt(g['kp'])}, kv = {_fmt(g['kv'])}, gamma = kp/kv = {_fmt(g['gamma'])}, "
                      f"k = {_fmt(g['k'])}"],
            ["trajectory", "q_d(t) = " + _fmt(tr["q_d"]) + f", t in {_fmt(tr['t_range'])} s, "
                           f"periodic: {_fmt(tr.get('periodic'))}"],
            ["disturbance", f"|tau_d,i| <= {_fmt(c['disturbance']['bound'])} N m"],
            ["initial set", f"|e(0)| <= {_fmt(c['initial_error']['e'])} rad, "
                            f"|de(0)| <= {_fmt(c['initial_error']['de'])} rad/s"]]


def _urdf_config_section(cert: dict) -> dict:
    """A URDF arm's configuration: the robot (path or name), its SHA-256, tip frame, locked joints,
    joint order, payload / offsets, and the parameter mapping with the uncertainty box."""
    c = cert["config"]
    m = c["model"]
    src = f"robot {m['robot']!r}" if "robot" in m else f"URDF file {m['urdf']!r}"
    unc = c["uncertainty"]
    ties = unc.get("ties", {})
    rows = [["model", f"{m.get('name', '?')}: {src}, {len(m['joints'])} joints, gravity "
                      f"{_fmt(m.get('gravity'))} m/s² along -z"],
            ["URDF sha256", m["sha256"]],
            ["joint order", ", ".join(f"{i + 1}: {j}" for i, j in enumerate(m["joints"]))],
            ["tip frame", f"{m['tip']} (payload: {_fmt(m.get('payload'))})"],
            ["locked joints", ", ".join(m.get("lock", [])) or "none"],
            ["offset joints", _fmt(m.get("offsets", [])) if m.get("offsets") else "none"],
            ["uncertainty", f"{len(unc['absolute'])} independent uncertain parameters, {len(ties)} tied "
                            "(theta = factor * source)"]] + _common_rows(c)
    nom = m["parameters"]
    box_rows = [[k, m["mapping"].get(k, "?"), _fmt(nom.get(k)), _fmt(lo), _fmt(hi)]
                for k, (lo, hi) in unc["absolute"].items()]
    box_rows += [[k, m["mapping"].get(k, "?"), _fmt(nom.get(k)), f"= {_fmt(f)} * {src_}", ""]
                 for k, (src_, f) in ties.items()]
    fixed = [[k, m["mapping"].get(k, "?"), _fmt(v)] for k, v in nom.items()
             if k not in unc["absolute"] and k not in ties]
    return {"title": "Configuration", "blocks": [
        _p(("b", f"{c['name']}"), f" — {c.get('description') or ''}"),
        _table(["item", "value"], rows),
        _p("Uncertain parameters (mapping: name -> meaning; absolute bounds; ties):"),
        _table(["parameter", "meaning", "nominal", "lower", "upper"], box_rows),
        _p("Fixed parameters (the URDF's values or [model.parameters] overrides):"),
        _table(["parameter", "meaning", "value"], fixed)]}


def _witness_section(cert: dict) -> dict:
    """Per joint: the witness of the lower bound L_i -- the instant, the error state and which
    uncertain parameters sit at an end of their range (URDF arms; any model)."""
    unc = cert["config"]["uncertainty"]["absolute"]
    rows = []
    for i, jb in enumerate(cert["rho"]["per_joint"]):
        w = jb["witness"]
        ends = []
        for k, (lo, hi) in unc.items():
            x = w["theta"].get(k)
            if x is None:
                continue
            tol = 1e-9 * max(1.0, abs(lo), abs(hi))
            if abs(x - lo) <= tol:
                ends.append(f"{k} low")
            elif abs(x - hi) <= tol:
                ends.append(f"{k} high")
            else:
                ends.append(f"{k} = {_fmt(x)}")
        rows.append([f"joint {i + 1}", _fmt(jb["lower"]), _fmt(jb["upper"]), _fmt(w["t"]),
                     _fmt(w["e"]), _fmt(w["de"]), "; ".join(ends) or "nominal"])
    return {"title": "Worst cases (witnesses of the lower bounds)", "blocks": [
        _p("At each witness |rho_i| = L_i exactly (verify re-evaluates it; for URDF arms with Pinocchio on "
           "the re-read URDF); the parameters listed as low/high sit at an end of their range."),
        _table(["joint", "L_i = |rho_i| at the witness", "U_i (certified)", "t [s]", "e [rad]",
                "de [rad/s]", "uncertain parameters"], rows)]}


def _config_section(cert: dict) -> dict:
    """The configuration: nominal parameters, the uncertainty box, gains, trajectory,
    disturbance, initial set."""
    if _is_urdf(cert):
        return _urdf_config_section(cert)
    c = cert["config"]
    links = c["model"]["links"]
    nominal = _table(["link"] + [h for _, _, h in _LINK_KEYS],
                     [[i + 1] + [_fmt(lk.get(key)) for _, key, _ in _LINK_KEYS]
                      for i, lk in enumerate(links)])
    unc = c["uncertainty"]
    by_name = {f"{pre}{i + 1}": lk.get(key) for i, lk in enumerate(links) for pre, key, _ in _LINK_KEYS}
    box = _table(["parameter", "nominal", "lower", "upper"],
                 [[k, _fmt(by_name.get(k)), _fmt(lo), _fmt(hi)] for k, (lo, hi) in unc["absolute"].items()])
    g, tr = c["gains"], c["trajectory"]
    rows = [["model", f"{c['model'].get('name', '?')}, {len(links)} links, gravity "
                      f"{_fmt(c['model'].get('gravity'))} m/s²"],
            ["uncertainty", f"{len(unc['absolute'])} uncertain parameters; lc_i tied to l_i: "
                            f"{_fmt(unc.get('tie_com'))}"],
            ["gains", f"kp = {_fmt(g['kp'])}, kv = {_fmt(g['kv'])}, gamma = kp/kv = {_fmt(g['gamma'])}, "
                      f"k = {_fmt(g['k'])}"],
            ["trajectory", "q_d(t) = " + _fmt(tr["q_d"]) + f", t in {_fmt(tr['t_range'])} s, "
                           f"periodic: {_fmt(tr.get('periodic'))}"],
            ["disturbance", f"|tau_d,i| <= {_fmt(c['disturbance']['bound'])} N m"],
            ["initial set", f"|e(0)| <= {_fmt(c['initial_error']['e'])} rad, "
                            f"|de(0)| <= {_fmt(c['initial_error']['de'])} rad/s"]]
    return {"title": "Configuration", "blocks": [
        _p(("b", f"{c['name']}"), f" — {c.get('description') or ''}"),
        _table(["item", "value"], rows), _p("Nominal parameters per link:"), nominal,
        _p("Uncertainty box (absolute bounds):"), box]}


def _summary_section(cert: dict) -> dict:
    v = cert["verdict"]
    blocks = [_p(("b", f"Verdict: {v.upper().replace('_', ' ')}"), " for the corrected robust CTC law ",
                 ("code", cert["law"]["formula"]), f"; condition: {cert['law']['condition']}.")]
    if cert["reasons"]:
        blocks += [_p("Reasons:"), _ul(cert["reasons"])]
    else:
        blocks.append(_p("Every step passed and k_i >= k_i* on every joint."))
    hint = _hint(cert)
    if hint:
        blocks.append(_p(f"Hint: {hint}"))
    blocks.append(_ul([["config: ", ("code", cert["config"]["name"])],
                       ["input hash: ", ("code", cert["input_hash"])],
                       f"rctc {cert['rctc_version']}, schema {cert['schema_version']}, generated "
                       f"{cert['timestamp']}",
                       ["re-check with ", ("code", "rctc verify certificate.json")]]))
    steps = _table(["step", "status", "message"],
                   [[s, cert["steps"][s]["status"], cert["steps"][s]["message"]] for s in STEPS])
    return {"title": "Summary", "blocks": blocks + [_p("Steps:"), steps]}


def _bound_section(cert: dict) -> dict:
    rho = cert["rho"]
    rows = [[f"sup abs(rho_{i + 1})", _fmt(jb["lower"]), _fmt(jb["upper"]), _pct(jb["gap"]),
             _fmt(cert["k_given"][i]), _fmt(cert["k_required"][i]), _fmt(cert["margins"]["absolute"][i])]
            for i, jb in enumerate(rho["per_joint"])]
    rows += [[f"sup {nm}", _fmt(rho[nm]["lower"]), _fmt(rho[nm]["upper"]), _pct(rho[nm]["gap"]), "", "", ""]
             for nm in ("inf_norm", "two_norm")]
    w = rho["per_joint"][0]["witness"]
    t = cert["tube"]
    return {"title": "Mismatch bound and required gain", "blocks": [
        _table(["quantity", "lower L (witness)", "upper U (certified)", "gap (U-L)/L", "k_given",
                "k_required", "margin"], rows),
        _p(f"Witness of joint 1 (re-evaluable): t = {_fmt(w['t'])} s, e = {_fmt(w['e'])}, "
           f"de = {_fmt(w['de'])}, sigma = {_fmt(w['sigma'])}, tau_d = {_fmt(w['tau_d'])}, theta = "
           + ", ".join(f"{k} = {_fmt(x)}" for k, x in w["theta"].items())),
        _p(f"Tube: |e_i| <= {_fmt(t['e_max'])} rad, |de_i| <= {_fmt(t['de_max'])} rad/s, "
           f"||S|| <= {_fmt(t['S_max'])}; initial set |e(0)| <= {_fmt(t['e0'])}, "
           f"|de(0)| <= {_fmt(t['de0'])}; invariant: {_fmt(t['invariant'])}")]}


def _lmi_section(cert: dict) -> dict:
    lmi = cert["lmi"]
    rows = [[key, r["status"], _fmt(r["mu_min"]), _fmt(r["mu_max"])]
            for key in ("inertia_true", "inertia_nominal") if (r := lmi.get(key))]
    blocks = [_table(["matrix", "status", "mu_min", "mu_max"], rows)]
    dec = lmi.get("decay")
    if dec:
        blocks.append(_p(f"Decay ({dec['status']}): V decays at rate >= {_fmt(dec['rate_V'], 4)}/s; "
                         f"reaching time <= {_fmt(dec.get('reaching_time'), 4)} s; on S = 0, e decays "
                         f"as exp(-{_fmt(dec['gamma'], 4)} t)."))
    return {"title": "Inertia bounds and decay (LMI, re-verified)", "blocks": blocks}


def _simulation_section(cert: dict) -> dict:
    sim = cert["simulation"]
    title = "Simulation validation"
    if not sim.get("summary"):
        return {"title": title, "blocks": [_p(cert["steps"]["simulation"]["message"])]}
    sm, st = sim["summary"], sim["settings"]
    blocks = [_p(f"{sm['cases']} runs, t_final = {st['t_final']} s, dt = {st['dt']} s, disturbance: "
                 f"{st['disturbance']}, s_tol = {_fmt(st['s_tol'])}."),
              _ul([f"diverged: {sm['diverged']}; sliding lost: {sm['sliding_lost']}; rho above bound: "
                   f"{sm['rho_above_bound']}",
                   f"max |e| = {_fmt(sm['max_abs_e'])} rad, max |S| (second half) = "
                   f"{_fmt(sm['max_abs_S_tail'])}",
                   f"max |rho| along the runs = {_fmt(sm['max_abs_rho'])} N m (ratio to U: "
                   f"{_fmt(sm['max_rho_over_upper'])}); peak torque = {_fmt(sm['peak_tau'])} N m"])]
    mk = sim.get("minimal_k")
    if mk:
        blocks.append(_p(
            ("b", f"Minimal certified gain in simulation ({mk['status']}):"),
            f" with k = k* = {_fmt(mk['k_star'])}: sliding kept at k* = "
            f"{_fmt(mk['sliding_kept_at_k_star'])} on all {mk['n_cases']} worst cases (dt = {mk['dt']:g} s, "
            f"worst-case disturbance). Empirically needed scalar k: k_emp = {_fmt(mk['k_emp'])} (fails at "
            f"{_fmt(mk['k_fail'])}); on-surface threshold k_manifold = {_fmt(mk['k_manifold'])}. ",
            ("b", f"Conservatism k*/k_emp = {_fmt(mk['conservatism'])}"),
            f", k*/k_manifold = {_fmt(mk['conservatism_manifold'])} (k_emp rises towards k_manifold as "
            "dt -> 0; simulation is evidence, not proof)."))
    return {"title": title, "blocks": blocks}


def _unverified_section(u) -> dict:
    """The ``unverified`` notes as plain text (never parsed; escaped when rendered)."""
    head = _p("Informational notes that ", ("code", "rctc verify"), " does ", ("b", "not"),
              " re-check (messages of the bound engine and the LMI module, solver statistics); they "
              "are not evidence.")
    if not isinstance(u, dict):
        return {"title": "Unverified notes", "blocks": [head, _p("(none)")]}
    items = []
    b = u.get("bound") or {}
    if isinstance(b, dict) and isinstance(b.get("message"), str):
        items.append(f"bound engine: {b['message']}")
    if isinstance(u.get("tube_reason"), str):
        items.append(f"tube: {u['tube_reason']}")
    for key, v in sorted((u.get("lmi") or {}).items()):
        if isinstance(v, dict) and isinstance(v.get("message"), str):
            items.append(f"lmi {key}: {v['message']}")
    return {"title": "Unverified notes", "blocks": [head] + ([_ul(items)] if items else [])}


def _report_sections(cert: dict) -> list[dict]:
    """The sections shared by the Markdown and the HTML report (the configuration first)."""
    secs = [_config_section(cert), _summary_section(cert)]
    if cert.get("rho") is not None:
        secs.append(_bound_section(cert))
        if _is_urdf(cert):
            secs.append(_witness_section(cert))
    secs += [_lmi_section(cert), _simulation_section(cert)]
    if cert.get("controller") is not None:
        secs.append(_controller_section(cert["controller"]))
    secs.append(_unverified_section(cert.get("unverified")))
    return secs


def _controller_section(c: dict) -> dict:
    """Issue 13: boundary layer, zero-order hold, torque limit, tracking requirement."""
    blocks = [_p(("b", f"Controller: {c['status'].upper().replace('_', ' ')}"), " ", c["message"])]
    ult = c.get("ultimate")
    if ult is not None and ult.get("bounds") is not None:
        b = ult["bounds"]
        rows = [["||S|| (2-norm)", _fmt(b["S_all"], 4), _fmt(b["S_ult"], 4)]]
        rows += [[f"|e_{i + 1}| [rad]", _fmt(b["e_all"][i], 4), _fmt(b["e_ult"][i], 4)]
                 for i in range(len(b["e_all"]))]
        rows += [[f"|de_{i + 1}| [rad/s]", _fmt(b["de_all"][i], 4), _fmt(b["de_ult"][i], 4)]
                 for i in range(len(b["de_all"]))]
        when = "asymptotically" if b["T_e"] is None else f"t >= {_fmt(b['T_e'], 4)} s"
        blocks += [_table(["certified bound", "for all t", f"ultimate ({when})"], rows)]
        if ult.get("sampled") is not None:
            sm = ult["sampled"]
            W = ", ".join(_fmt(x, 4) for x in sm["W"])
            Wc = ", ".join(_fmt(x, 4) for x in sm["W_coulomb"])
            blocks.append(_p(f"Zero-order hold h = {sm['h']} s: |w_i| <= [{W}] N m (held Coulomb sign: "
                             f"[{Wc}]), band of the held robust term {_fmt(sm['band'][0], 4)} rad/s."))
    if c.get("torque") is not None:
        t = c["torque"]
        blocks.append(_table(["joint", "certified peak |tau|", "attained in the tube", "at the initial set",
                              "torque_limit"],
                             [[str(i + 1), _fmt(t["upper"][i], 5), _fmt(t["lower"][i], 5),
                               _fmt(t["reachable"][i], 5),
                               "-" if c.get("torque_limit") is None else _fmt(c["torque_limit"][i], 5)]
                              for i in range(len(t["upper"]))]))
    return {"title": "Controller: boundary layer, sampling, torque limits (issue 13)", "blocks": blocks}


# ----------------------------------------------------------------------------------------------
# plots (matplotlib Figure API: no pyplot, no backend switch)
# ----------------------------------------------------------------------------------------------
def _png(fig: Figure) -> bytes:
    """PNG bytes of a figure (deterministic: no software metadata); the canvas grows to hold the
    legends outside the axes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight", metadata={"Software": None})
    return buf.getvalue()


def _legend_outside(ax) -> None:
    """Legend to the right of the axes: it never covers data."""
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _trace_axes(n: int, height: float):
    fig = Figure(figsize=(7.5, height * n), layout="constrained")
    return fig, fig.subplots(n, 1, sharex=True, squeeze=False)


def _rho_runs_plot(cert: dict, tr: dict) -> bytes:
    """rho_i(t) along the recorded runs against ±U_i, ±L_i and ±k_i."""
    n, rho, kg = len(cert["k_given"]), cert.get("rho"), cert["k_given"]
    t = np.asarray(tr["t"])
    fig, axes = _trace_axes(n, 2.6)
    for i in range(n):
        ax = axes[i, 0]
        for b, lab in enumerate(tr["labels"]):
            ax.plot(t, np.asarray(tr["rho"][b])[:, i], lw=0.9, color=TRACE_COLORS[b % len(TRACE_COLORS)],
                    label=f"rho_{i + 1} ({lab})")
        if rho is not None:
            U, L = rho["per_joint"][i]["upper"], rho["per_joint"][i]["lower"]
            for sgn in (1, -1):
                ax.axhline(sgn * U, color=U_COLOR, ls="--", lw=1, label="±U (certified)" if sgn > 0 else None)
                ax.axhline(sgn * L, color=L_COLOR, ls=":", lw=1, label="±L (witness)" if sgn > 0 else None)
        for sgn in (1, -1):
            ax.axhline(sgn * kg[i], color=K_COLOR, lw=1, label="±k_given" if sgn > 0 else None)
        ax.set_ylabel(f"rho_{i + 1} [N m]")
        _legend_outside(ax)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("mismatch rho along the worst-case runs, against its bounds")
    return _png(fig)


def _trace_plot(tr: dict, n: int, key: str, ylabel: str, title: str) -> bytes:
    t = np.asarray(tr["t"])
    fig, axes = _trace_axes(n, 2.2)
    for i in range(n):
        ax = axes[i, 0]
        for b, lab in enumerate(tr["labels"]):
            ax.plot(t, np.asarray(tr[key][b])[:, i], lw=0.9, color=TRACE_COLORS[b % len(TRACE_COLORS)],
                    label=lab)
        ax.set_ylabel(ylabel.format(i=i + 1))
        _legend_outside(ax)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
    return _png(fig)


def _rho_trajectory_plot(cert: dict, base_dirs=()) -> bytes:
    """|rho_i(t)| + d_i along the desired trajectory at each joint's witness (its parameters and
    error state, the worst disturbance sign), evaluated with the verifier's own model: the sup
    over t of these curves is what U_i bounds (URDF arms: Pinocchio on the re-read URDF)."""
    rho, kg, c = cert["rho"], cert["k_given"], cert["config"]
    n = len(kg)
    t0, t1 = c["trajectory"]["t_range"]
    tt = np.linspace(t0, t1, 400)
    f = traj_funcs(tuple(c["trajectory"]["q_d"]))
    dqd = np.array([f(x)[1] for x in tt], float)
    d_b = np.asarray(c["disturbance"]["bound"], float)
    fig, axes = _trace_axes(n, 2.4)
    for i in range(n):
        ax = axes[i, 0]
        w = rho["per_joint"][i]["witness"]
        vals = {k: np.full(len(tt), w["theta"][k]) for k in c["uncertainty"]["absolute"]}
        ew = np.broadcast_to(np.asarray(w["e"], float), (len(tt), n))
        dew = np.broadcast_to(np.asarray(w["de"], float), (len(tt), n))
        if _is_urdf(cert):
            r0 = isp.rho_batch(c, vals, tt, ew, dew, np.sign(dqd + dew), np.zeros((len(tt), n)), base_dirs)
        else:
            r0 = ind.rho_batch(c, vals, tt, ew, dew, np.sign(dqd + dew), np.zeros((len(tt), n)))
        ax.plot(tt, np.abs(r0[:, i]) + d_b[i], lw=1, color=TRACE_COLORS[0],
                label=f"|rho_{i + 1}(t)| at the witness theta, e, de")
        ax.axhline(rho["per_joint"][i]["upper"], color=U_COLOR, ls="--", lw=1, label="U (certified)")
        ax.axhline(rho["per_joint"][i]["lower"], color=L_COLOR, ls=":", lw=1, label="L (witness)")
        ax.axhline(kg[i], color=K_COLOR, lw=1, label="k_given")
        ax.set_ylabel(f"|rho_{i + 1}| [N m]")
        _legend_outside(ax)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("|rho| over the time range at each witness, against its bounds")
    return _png(fig)


def _gap_plot(cert: dict) -> bytes:
    """Bars of L and U per joint and for the norms, the given gains as lines."""
    rho, kg = cert["rho"], cert["k_given"]
    n = len(kg)
    labels = [f"|rho_{i + 1}|" for i in range(n)] + ["||rho||_inf", "||rho||_2"]
    entries = rho["per_joint"] + [rho["inf_norm"], rho["two_norm"]]
    x = np.arange(len(labels))
    fig = Figure(figsize=(7.5, 3.4), layout="constrained")
    ax = fig.subplots()
    ax.bar(x - 0.2, [e["lower"] for e in entries], 0.4, label="L (witnessed lower bound)", color=L_COLOR)
    ax.bar(x + 0.2, [e["upper"] for e in entries], 0.4, label="U (rigorous upper bound)", color=U_COLOR)
    for i in range(n):
        ax.plot([i - 0.45, i + 0.45], [kg[i]] * 2, color=K_COLOR, lw=2, label="k_given" if i == 0 else None)
    for xi, e in zip(x, entries, strict=True):
        ax.text(xi, e["upper"], f"gap {_pct(e['gap'], 2)}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, labels)
    ax.set_ylabel("N m")
    ax.margins(y=0.12)
    ax.set_title("sup of the mismatch: bracket [L, U] and the given gain")
    _legend_outside(ax)
    return _png(fig)


def _plots(cert: dict, base_dirs=()) -> dict[str, bytes]:
    """PNG plots (name -> bytes): rho vs bounds, tracking errors, torques, S, the gap."""
    out: dict[str, bytes] = {}
    n = _n_joints(cert)
    tr = (cert.get("simulation") or {}).get("traces")
    if tr:
        out["rho.png"] = _rho_runs_plot(cert, tr)
        out["errors.png"] = _trace_plot(tr, n, "e", "e_{i} [rad]", "tracking errors e = q - q_d")
        out["torques.png"] = _trace_plot(tr, n, "tau", "tau_{i} [N m]", "joint torques")
        out["sliding.png"] = _trace_plot(tr, n, "S", "S_{i} [rad/s]", "sliding variable S = gamma e + de")
    if cert.get("rho") is not None:
        out["rho_trajectory.png"] = _rho_trajectory_plot(cert, base_dirs)
        out["gap.png"] = _gap_plot(cert)
    return out


# ----------------------------------------------------------------------------------------------
# rendering
# ----------------------------------------------------------------------------------------------
def _checked_sections(d: dict, checks: VerifyResult, base_dirs=()) -> tuple[str | None, list[dict], dict]:
    """(banner or None, sections, plots).  A certificate that fails the cheap checks gets the
    banner, a "Verification" section listing the checks, its content as escaped text and no plots."""
    first = checks.first_failure
    if first is None:
        raw = _plots(d, base_dirs)
        return None, _report_sections(d), {k: raw[k] for k in _PLOT_CAPTIONS if k in raw}
    banner = f"INVALID CERTIFICATE — {first['name']}: {first['message']}"
    try:
        secs = _report_sections(d)
    except Exception as err:  # noqa: BLE001 - a forged document: show what can be shown
        secs = [{"title": "Recorded content", "blocks": [_p(
            f"the recorded content could not be rendered ({type(err).__name__})")]}]
    ver = {"title": "Verification", "blocks": [
        _p("The cheap checks of ", ("code", "rctc verify"), " failed; the content below is what the "
           "file claims, NOT verified:"),
        _ul([f"{c['name']}: {'ok' if c['passed'] else 'FAILED'} — {c['message']}" for c in checks.checks])]}
    return banner, [ver] + secs, {}


def render_report(cert: Certificate | dict, out_dir: str | Path, *, checks: VerifyResult | None = None,
                  _write: bool = True, base_dir=None) -> dict:
    """Self-contained HTML report (plots embedded as base64 PNG) and a Markdown report with plots.

    The cheap checks of :func:`rctc.certificate.verify.verify_certificate` run first
    (:func:`~rctc.certificate.verify.report_checks`: schema, checksum, config, messages, verdict
    recomputed from the recorded numbers; no re-proofs, no simulation).  If any fails, the reports
    carry a red "INVALID CERTIFICATE -- <first failure>" banner at the top, show the recorded
    content as escaped text only (nothing of it is evaluated; no plots) and ``rctc report`` exits 1.

    Writes ``report.html``, ``report.md`` and ``plots/*.png`` into ``out_dir`` (atomically per
    file) unless ``_write`` is False.  Returns ``{relative file name: content}``.  ``base_dir``:
    where a URDF arm's relative ``config.model.urdf`` is looked up first (default ``out_dir``).
    """
    d = cert.data if isinstance(cert, Certificate) else cert
    base_dir = out_dir if base_dir is None else base_dir
    if checks is None:
        checks = report_checks(d, base_dir=base_dir)
    banner, secs, plots = _checked_sections(d, checks, isp.search_dirs(base_dir))
    cfg_name = (d.get("config") or {}).get("name", "?") if isinstance(d.get("config"), dict) else "?"
    verdict = str(d.get("verdict", "?"))
    title = f"rctc certificate: {cfg_name} — {verdict.replace('_', ' ')}"
    if banner is not None:
        title = f"INVALID CERTIFICATE: {cfg_name} (claims: {verdict.replace('_', ' ')})"
    figures = [{"name": name, "caption": _PLOT_CAPTIONS[name],
                "data": base64.b64encode(png).decode("ascii")} for name, png in plots.items()]
    ctx = {"title": title, "banner": banner, "sections": secs, "figures": figures,
           "verdict_class": verdict if banner is None and verdict in
           ("certified", "not_certified", "inconclusive") else "not_certified"}
    files: dict = {"report.md": _MD_ENV.get_template("report.md.j2").render(ctx),
                   "report.html": _HTML_ENV.get_template("report.html.j2").render(ctx)}
    for name, png in plots.items():
        files[f"plots/{name}"] = png
    if _write:
        out = Path(out_dir)
        for name, content in files.items():
            _atomic_write(out / name, content)
    return files


def write_outputs(cert: Certificate, out_dir: str | Path, *,
                  json_name: str = "certificate.json", base_dir=None) -> list[Path]:
    """Write ``certificate.json`` and the reports into ``out_dir`` (each file atomically);
    ``base_dir``: the config's directory (a URDF arm's relative path is resolved from it)."""
    out = Path(out_dir)
    files = render_report(cert, out, _write=False, base_dir=base_dir)
    files[json_name] = cert.to_json()
    written = []
    out.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        _atomic_write(out / name, content)
        written.append(out / name)
    return written
