"""``rctc synthesize CONFIG``: certified boundary-layer gains for a tracking-error requirement.

Reads ``[requirements] tracking_error`` (eps_i [rad]) and ``[controller] torque_limit`` /
``sample_period`` from the config (or ``--tracking-error`` / ``--torque-limit``), runs
:func:`rctc.lmi.synthesis.synthesize_controller` and prints the gains as a TOML fragment (written
to ``--out`` too); ``--plot`` writes the trade-off curve phi <-> k <-> peak torque <-> control
variation (certified values at the required eps).  Exit 0 certified (re-certified from scratch),
1 not certified (no design found within the limits by this method), 4 inconclusive, 2 bad input.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from rctc import jsonio
from rctc.budgets import MAX_WORK_BUDGET
from rctc.cli._common import VERDICT_EXIT, check_writable, emit, write_file
from rctc.errors import InputError
from rctc.problem.config import load_config, paper_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc synthesize``."""
    parser.add_argument("config", nargs="?", default=None,
                        help="TOML config (box, trajectory, initial set, gamma = kp/kv; default: the "
                             "paper's setup, Section 5, with --tracking-error)")
    parser.add_argument("--tracking-error", type=float, nargs="+", default=None, metavar="EPS",
                        help="ultimate |e_i| bound [rad] (one value or one per joint; default "
                             "[requirements] tracking_error)")
    parser.add_argument("--torque-limit", type=float, nargs="+", default=None, metavar="TAU",
                        help="peak |tau_i| limit [N m] (default [controller] torque_limit)")
    parser.add_argument("--work-budget", type=int, default=8000, metavar="N",
                        help="box evaluations per joint of each rho bound (default 8000)")
    parser.add_argument("--out", default=None, metavar="FILE", help="write the TOML fragment")
    parser.add_argument("--plot", default=None, metavar="PNG", help="write the trade-off plot")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the full result as JSON ('-' for stdout)")


def _vec(values, n, field):
    if values is None:
        return None
    v = list(values) if isinstance(values, (list, tuple)) else [values]
    if len(v) not in (1, n):
        raise InputError(field, f"one value or {n} values", v)
    return np.array(v * n if len(v) == 1 else v, dtype=float)


def trade_off_figure(result, path: str) -> None:
    """The certified trade-off curve of a synthesis (matplotlib Figure API, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cur = [c for c in result.curve if c["phi"] > 0]
    fig = Figure(figsize=(9, 3.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 3)
    phi = [c["phi"] for c in result.curve]
    n = len(result.curve[0]["k"]) if result.curve else 0
    for i in range(n):
        ax[0].plot(phi, [c["k"][i] for c in result.curve], "o-", label=f"joint {i + 1}")
        ax[1].plot(phi, [c["peak_torque"][i] for c in result.curve], "o-", label=f"joint {i + 1}")
        ax[2].plot([c["phi"] for c in cur], [c["control_variation"][i] for c in cur], "o-",
                   label=f"joint {i + 1}")
        if result.tau_max is not None:
            ax[1].axhline(result.tau_max[i], ls="--", lw=0.8, color=f"C{i}")
    if result.phi is not None:
        for a in ax:
            a.axvline(float(result.phi[0]), color="k", lw=0.8, ls=":")
    ax[0].set_ylabel("certified minimal k_i [N m]")
    ax[1].set_ylabel("certified peak |tau_i| [N m]")
    ax[2].set_ylabel("k_i / phi_i [N m s/rad]")
    for a in ax:
        a.set_xlabel("boundary layer phi [rad/s]")
        a.legend(fontsize=7)
    fig.suptitle(f"certified at ultimate |e| <= {float(result.eps.min()):.3g} rad (dotted: chosen phi)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def run(args) -> int:
    """``rctc synthesize``: the exit code is in the module docstring."""
    from rctc.lmi.synthesis import synthesize_controller

    for opt, p in (("--out", args.out), ("--plot", args.plot)):
        if p:
            check_writable(opt, p, is_dir=False)
    wb = args.work_budget
    if not 1 <= wb <= MAX_WORK_BUDGET:
        raise InputError("--work-budget", f"an integer in [1, {MAX_WORK_BUDGET}]", wb)
    cfg = paper_config() if args.config is None else load_config(args.config)
    problem = cfg.problem
    n = problem.n
    req = cfg.resolved.get("requirements") or {}
    ctl = cfg.resolved.get("controller") or {}
    eps = _vec(args.tracking_error, n, "--tracking-error")
    if eps is None and req.get("tracking_error") is not None:
        eps = _vec(req["tracking_error"], n, "requirements.tracking_error")
    if eps is None:
        raise InputError("requirements.tracking_error", "a tracking-error bound [rad] in the config or "
                         "--tracking-error", None)
    if np.any(~np.isfinite(eps)) or np.any(eps <= 0):
        raise InputError("--tracking-error", "numbers > 0 [rad]", eps.tolist())
    tm = _vec(args.torque_limit, n, "--torque-limit")
    if tm is None and ctl.get("torque_limit") is not None:
        tm = _vec(ctl["torque_limit"], n, "controller.torque_limit")
    if tm is not None:
        from rctc.bound.torque import check_torque_limit
        check_torque_limit(problem, tm, field_name="--torque-limit" if args.torque_limit else
                           "controller.torque_limit")
    res = synthesize_controller(problem, eps, tau_max=tm, work_budget=wb,
                                sample_period=ctl.get("sample_period"))
    frag = res.toml_fragment()
    print(f"rctc synthesize: {problem.name}: {res.message}",
          file=sys.stderr if args.json_path == "-" else sys.stdout)
    print(frag, file=sys.stderr if args.json_path == "-" else sys.stdout)
    if args.out:
        write_file("--out", args.out, frag)
    if args.plot and res.curve:
        trade_off_figure(res, args.plot)
    if args.json_path:
        emit("--json", args.json_path, jsonio.dumps(res.to_dict()))
    return VERDICT_EXIT[res.status]
