"""``rctc lmi [CONFIG]``: certified inertia bounds, decay/reaching time, plain-CTC linear analysis.

Exit 0 when the inertia bounds and the decay certificate (``k_i >= sup|rho_i|``) hold; 4 when the
inertia bounds hold and the rho bound is inconclusive (its work budget ran out with
``L_i <= k_i < U_i``: a larger ``--work-budget`` may decide it); 1 otherwise.
"""
from __future__ import annotations

import argparse
import sys

from rctc import jsonio
from rctc.bound import bound_mismatch, inertia_bounds
from rctc.budgets import DEFAULT_WORK_BUDGET, MAX_WORK_BUDGET
from rctc.cli._common import EXIT_FAIL, EXIT_INCONCLUSIVE, EXIT_OK, emit
from rctc.errors import InputError
from rctc.lmi import decay_rates
from rctc.lmi.robust_linear import nominal_error_dynamics
from rctc.lmi.synthesis import robustness_margin
from rctc.problem.config import load_config
from rctc.problem.core import Problem


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc lmi``."""
    parser.add_argument("config", nargs="?", default=None,
                        help="TOML config (default: the paper's setup, Section 5)")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the results as JSON ('-' for stdout)")
    parser.add_argument("--work-budget", type=int, default=DEFAULT_WORK_BUDGET,
                        help="box evaluations per objective of the rho bound (deterministic; "
                             f"default {DEFAULT_WORK_BUDGET})")
    parser.add_argument("--margin", action="store_true",
                        help="also compute the robustness margin of the gains (bisection, slower)")


def run(args) -> int:
    """``rctc lmi``: print the analysis, write JSON; the exit code is in the module docstring."""
    problem = Problem.paper() if args.config is None else load_config(args.config).problem
    wb = args.work_budget
    if isinstance(wb, bool) or not isinstance(wb, int) or not 1 <= wb <= MAX_WORK_BUDGET:
        raise InputError("--work-budget", f"an integer in [1, {MAX_WORK_BUDGET}] (box evaluations)", wb)
    ib = inertia_bounds(problem.manipulator, problem.box)
    ib0 = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    b = bound_mismatch(problem, work_budget=wb)
    dec = decay_rates(problem, rho_bound=b, inertia_true=ib, inertia_nominal=ib0)
    g = problem.gains
    nom = nominal_error_dynamics(g.kp, g.kv, problem.n)
    out = {"inertia_true": ib.to_dict(), "inertia_nominal": ib0.to_dict(), "decay": dec.to_dict(),
           "rho_upper": [float(x) for x in b.k_required], "nominal_linear": nom.to_dict()}
    lines = [f"rctc lmi: {problem.name}",
             f"  inertia over the box: {ib.status}: {ib.mu_min:.6g} I <= M <= {ib.mu_max:.6g} I",
             f"  nominal inertia M0:   {ib0.status}: {ib0.mu_min:.6g} I <= M0 <= {ib0.mu_max:.6g} I",
             f"  decay: {dec.status}: {dec.message}",
             f"  nominal CTC error dynamics: {nom.message}"]
    if args.margin:
        m = robustness_margin(problem, work_budget=wb)
        out["margin"] = m.to_dict()
        lines.append(f"  robustness margin: {m.message}")
    # with --json - the JSON owns stdout; the summary goes to stderr
    print("\n".join(lines), file=sys.stderr if args.json_path == "-" else sys.stdout)
    if args.json_path:
        emit("--json", args.json_path, jsonio.dumps(out))
    inertia_ok = ib.status == "certified" and ib0.status == "certified"
    if inertia_ok and dec.status == "certified":
        return EXIT_OK
    if inertia_ok and dec.status == "inconclusive":
        return EXIT_INCONCLUSIVE
    return EXIT_FAIL
