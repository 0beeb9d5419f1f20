"""Check ``model_audit``: the verifier's own Lagrangian derivation
(:mod:`rctc.certificate.independent`) proves ``M`` symmetric and ``dM/dt - 2C`` skew-symmetric
exactly; ``M > 0`` on the whole box (every ``m_i > 0`` and ``lc_i > 0`` or ``I_i > 0``).
"""
from __future__ import annotations

import sympy as sp

from rctc.certificate import independent as ind
from rctc.certificate import independent_spatial as isp
from rctc.certificate.verify.context import (
    Context,
    need,
)


def sp_zero(expr) -> bool:
    """``expr`` expands to exactly 0."""
    return sp.expand(expr) == 0


def check(ctx: Context) -> str:
    """The ``model_audit`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    if ctx.urdf:
        return _check_urdf(ctx)
    cert = ctx.cert
    n = ctx.n
    need(ind.skew_identity_holds(n), "own derivation: dM/dt - 2C is not skew-symmetric")
    cd = ind.chain_dynamics(n)
    need(all(sp_zero(cd.M[i, j] - cd.M[j, i]) for i in range(n) for j in range(n)),
         "own derivation: M is not symmetric")
    c = ctx.config
    unc = c["uncertainty"]["absolute"]
    th0 = ind.full_theta(c, {})
    ok_all = True
    for i in range(1, n + 1):
        lo_m = unc[f"m{i}"][0] if f"m{i}" in unc else th0[f"m{i}"]
        lo_lc = th0[f"lc{i}"] if f"lc{i}" not in unc else unc[f"lc{i}"][0]
        if f"l{i}" in unc and c["uncertainty"]["tie_com"] and f"lc{i}" not in unc:
            lo_lc = th0[f"lc{i}"] / th0[f"l{i}"] * unc[f"l{i}"][0]
        lo_I = th0[f"I{i}"] if f"I{i}" not in unc else unc[f"I{i}"][0]
        ok_all = ok_all and lo_m > 0 and (lo_lc > 0 or lo_I > 0)
    rec = cert["model_audit"]["checks"]
    if rec:
        exp = "proved" if ok_all else "failed"
        need(rec[4]["status"] == exp, f"model_audit.checks[4].status: recorded "
             f"{rec[4]['status']!r}, the box gives {exp!r} (positivity of M on the box)")
        need(rec[1]["status"] == "proved", "model_audit.checks[1].status: the skew identity is "
             f"proved by the verifier's own derivation, recorded {rec[1]['status']!r}")
    need(ok_all or cert["verdict"] != "certified", "M can be singular in the box")
    return "own Lagrangian derivation: M symmetric, dM/dt - 2C skew (exact); M > 0 on the box"


def _check_urdf(ctx: Context) -> str:
    """URDF arms: the properties sampled with Pinocchio on the verifier's own parse of the URDF
    (evidence, not proofs; ``M > 0`` over the box is the certified ``mu_min`` of the inertia
    check); the link masses positive on the box; the recorded statuses consistent."""
    c, n = ctx.config, ctx.n
    r = isp.sampled_properties(c, ctx.base_dirs, n_samples=64, seed=0)
    need(r["min_eigenvalue"] > 0, f"Pinocchio: M not positive definite at a sampled point "
         f"(min eigenvalue {r['min_eigenvalue']!r})")
    need(r["max_skew_residual"] <= 1e-6, f"Pinocchio: dM/dt - 2C not skew-symmetric at a sampled "
         f"point (relative residual {r['max_skew_residual']!r})")
    unc = c["uncertainty"]["absolute"]
    th0 = c["model"]["parameters"]
    ok = all((unc[f"m{i}"][0] if f"m{i}" in unc else th0[f"m{i}"]) > 0 for i in range(1, n + 1))
    rec = {x["name"]: x["status"] for x in ctx.cert["model_audit"]["checks"]}
    if rec:
        exp = "proved" if ok else "failed"
        need(rec.get("positive_masses_on_box") == exp, f"model_audit.checks: positive_masses_on_box "
             f"recorded {rec.get('positive_masses_on_box')!r}, the box gives {exp!r}")
        for k in ("mass_matrix_spd", "skew_symmetry"):
            need(rec.get(k) == "passed", f"model_audit.checks: {k} recorded {rec.get(k)!r}, Pinocchio's "
                 "sampled check passes")
    need(ok or ctx.cert["verdict"] != "certified", "a link mass can be zero in the box")
    return (f"Pinocchio on the re-read URDF at {r['n_samples']} seeded samples (evidence, not proofs): "
            f"M symmetric positive definite (min eigenvalue {r['min_eigenvalue']:.4g}), dM/dt - 2C "
            f"skew (relative residual {r['max_skew_residual']:.2g}); link masses > 0 on the box")
