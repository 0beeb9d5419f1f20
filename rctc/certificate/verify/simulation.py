"""Check ``simulation``: the (deterministic) simulation validation re-run from the recorded
numbers (:func:`rctc.certificate.simulation_step._step_simulation`) and compared case by case;
the traces (6 significant digits) within ``2e-6`` relative.
"""
from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np

from rctc.certificate.document import _plain
from rctc.certificate.simulation_step import _step_simulation
from rctc.certificate.verify.context import (
    Context,
    close,
    first_diff,
    need,
)
from rctc.problem.config import ResolvedConfig


def _bres_from_cert(cert: dict):
    """The recorded bound result as the attribute view the simulation validation reads."""
    if cert.get("rho") is None:
        return None
    rho = cert["rho"]
    return NS(per_joint=[NS(witness=jb["witness"]) for jb in rho["per_joint"]],
              two_norm=NS(witness=rho["two_norm"]["witness"]),
              k_required=np.asarray(cert["k_required"], float),
              k_scalar_required=float(cert["k_scalar_required"]),
              tube=NS(e_max=np.asarray(cert["tube"]["e_max"], float),
                      de_max=np.asarray(cert["tube"]["de_max"], float),
                      S_max=float(cert["tube"]["S_max"])),
              status=cert["bound"]["status"],
              certified=cert["bound"]["status"] == "certified")


def _resimulate(cert: dict, cfg: ResolvedConfig) -> dict:
    """Re-run the simulation validation of a certificate from its recorded numbers."""
    lt = cert["lmi"]["inertia_true"]
    inertia = None if lt is None else NS(mu_min=lt["mu_min"], mu_max=lt["mu_max"])
    section, _notes = _step_simulation(cfg.problem, cfg.resolved["simulation"], _bres_from_cert(cert),
                                       inertia)
    return section


def check(ctx: Context) -> str:
    """The ``simulation`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    s = cert["simulation"]
    st = s["status"]
    if st in ("skipped", "not_run"):
        return f"simulation {st}"
    sm = s["summary"]
    if cert.get("k_required") and sm.get("max_rho_over_upper") is not None:
        ratio = max(a / b for a, b in zip(sm["max_abs_rho"], cert["k_required"], strict=True))
        need(close(ratio, sm["max_rho_over_upper"], rtol=1e-9),
             "simulation.summary.max_rho_over_upper inconsistent with max_abs_rho and k_required")
    if not ctx.resimulate:
        return (f"summary consistent ({sm['cases']} runs); not re-run (resimulate=False: the "
                "result is not 'valid')")
    need(ctx.cfg is not None, "config invalid")
    again = _plain(_resimulate(cert, ctx.cfg))
    again.pop("message", None)
    rec = {k: v for k, v in s.items()}
    rec_tr, new_tr = rec.pop("traces", None), again.pop("traces", None)
    d = first_diff(rec, again, "simulation", rtol=1e-9, atol=1e-12)
    need(d is None, f"re-run simulation differs: {d}")
    if rec_tr is not None:      # rounded to 6 significant digits in the certificate
        d = first_diff(rec_tr, new_tr, "simulation.traces", rtol=2e-6, atol=1e-12)
        need(d is None, f"re-run simulation differs: {d}")
    mk = s.get("minimal_k")
    if mk is not None:
        need(close(mk["k_star"], cert["k_required"], rtol=0), "simulation.minimal_k.k_star != k_required")
        need(close(mk["conservatism"], mk["k_star_scalar"] / mk["k_emp"]),
             "simulation.minimal_k.conservatism != k_star_scalar / k_emp")
    return (f"re-ran the {sm['cases']} runs: every case, the summary and the traces reproduced"
            + ("" if mk is None else f"; k* validation and k_emp = {mk['k_emp']:.6g} reproduced"))
