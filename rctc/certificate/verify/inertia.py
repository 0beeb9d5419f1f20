"""Check ``inertia``: the recorded witnesses re-evaluate (own ``M``, LAPACK eigenvalues) and lie
within the bounds; the verifier's own Arb branch and bound
(:func:`rctc.certificate.independent.inertia_eigen_bounds`, ``inertia_cells`` cells) re-proves
``mu_min <= lambda(M) <= mu_max`` for the true ``M`` over the box and the nominal ``M0``.
"""
from __future__ import annotations

import numpy as np

from rctc.certificate import independent as ind
from rctc.certificate import independent_spatial as isp
from rctc.certificate.verify.context import (
    Context,
    close,
    need,
)


def check(ctx: Context) -> str:
    """The ``inertia`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    lmi = cert["lmi"]
    if lmi["inertia_true"] is None or lmi["inertia_nominal"] is None:
        return "no inertia results (step not run)"
    if ctx.urdf:
        return _check_urdf(ctx)
    n = ctx.n
    cd = ind.chain_dynamics(n)
    msgs = []
    for key, nominal_only in (("inertia_true", False), ("inertia_nominal", True)):
        r = lmi[key]
        for wk, side in (("witness_min", 0), ("witness_max", -1)):
            w = r.get(wk)
            if not w:
                continue
            need(isinstance(w.get("q"), list) and len(w["q"]) == n,
                 f"lmi.{key}.{wk}.q: expected {n} angles")
            th = ind.full_theta(ctx.config, {k: v for k, v in w["theta"].items()
                                         if k in ctx.config["uncertainty"]["absolute"]})
            for k, v in w["theta"].items():
                need(k in th and close(th[k], v, rtol=1e-9, atol=1e-12),
                     f"lmi.{key}.{wk}.theta.{k} = {v!r} is not the config's value/tie")
            for k, (lo, hi) in ctx.config["uncertainty"]["absolute"].items():
                if k in w["theta"] and not nominal_only:
                    need(lo - 1e-12 * abs(lo) <= w["theta"][k] <= hi + 1e-12 * abs(hi),
                         f"lmi.{key}.{wk}.theta.{k} outside the box")
            M = np.array(cd.M_fn(*w["q"], *[th[nm] for nm in ind.names_for(n)]), float)
            need(M.shape == (n, n) and np.all(np.isfinite(M)), f"lmi.{key}.{wk}: M not finite")
            ev = np.linalg.eigvalsh(M)[side]
            need(close(ev, w["value"], rtol=1e-9), f"lmi.{key}.{wk}.value: the eigenvalue at "
                 f"the witness is {ev!r}, recorded {w['value']!r}")
            if wk == "witness_max":
                need(w["value"] <= r["mu_max"] * (1 + 1e-12) + 1e-300,
                     f"lmi.{key}.witness_max.value = {w['value']!r} exceeds mu_max = "
                     f"{r['mu_max']!r}: the bound is falsified by its own witness")
            else:
                need(w["value"] >= r["mu_min"] * (1 - 1e-12) - 1e-300,
                     f"lmi.{key}.witness_min.value = {w['value']!r} is below mu_min = "
                     f"{r['mu_min']!r}: the bound is falsified by its own witness")
        try:
            res = ind.inertia_eigen_bounds(ctx.config, nominal_only=nominal_only,
                                           mu_lo_claim=r["mu_min"], mu_hi_claim=r["mu_max"],
                                           max_cells=int(ctx.inertia_cells))
        except ValueError as exc:   # the verifier's own method cannot handle this box
            need(r["status"] != "certified",
                 f"lmi.{key}: the claim {r['mu_min']!r} <= lambda(M) <= {r['mu_max']!r} was NOT "
                 f"independently re-checked ({exc})")
            msgs.append(f"{key}: {r['status']}, not independently re-checked ({exc})")
            continue
        need(not res["falsified_lo"], f"lmi.{key}.mu_min = {r['mu_min']!r} is above an attained "
             f"eigenvalue ({res['sampled_min']!r})")
        need(not res["falsified_hi"], f"lmi.{key}.mu_max = {r['mu_max']!r} is below an attained "
             f"eigenvalue ({res['sampled_max']!r})")
        if r["status"] == "certified":
            need(res["proved_lo"] and res["proved_hi"],
                 f"lmi.{key}: could not re-prove {r['mu_min']!r} <= lambda(M) <= {r['mu_max']!r} "
                 f"within {int(ctx.inertia_cells)} cells (raise --inertia-budget)")
            need(r["mu_min"] > 0, f"lmi.{key}: certified with mu_min <= 0")
        msgs.append(f"{key}: [{r['mu_min']:.6g}, {r['mu_max']:.6g}] re-proved ({res['cells']} cells)")
    return "; ".join(msgs)


def _check_urdf(ctx: Context, n_samples: int = 400) -> str:
    """URDF arms: the recorded witnesses re-evaluated with Pinocchio's ``crba`` (LAPACK
    eigenvalues) on the verifier's own parse, and ``n_samples`` seeded points of the box at
    configurations on the desired trajectory (inside every inertia domain: joint ranges or tube;
    with a recorded q-region, uniformly across ``q_d(t) + [-E_q, E_q]``) inside
    ``[mu_min, mu_max]``.  The bounds are NOT re-proved independently (said so)."""
    c, n = ctx.config, ctx.n
    unc = c["uncertainty"]["absolute"]
    rng = np.random.default_rng(int(ctx.cert["input_hash"].split(":")[1][:8], 16) + 7)
    f = ind.trajectory_functions(tuple(c["trajectory"]["q_d"]))
    t0, t1 = c["trajectory"]["t_range"]
    # a q-region (tube, issue 12): samples across it; else on the trajectory (in every domain)
    reg = ctx.cert["lmi"].get("inertia_region")
    E_q = np.asarray(reg["E_q"], float) if reg is not None else np.zeros(n)
    msgs = []
    for key, nominal_only in (("inertia_true", False), ("inertia_nominal", True)):
        r = ctx.cert["lmi"][key]
        for wk, side in (("witness_min", 0), ("witness_max", -1)):
            w = r.get(wk)
            if not w:
                continue
            need(isinstance(w.get("q"), list) and len(w["q"]) == n, f"lmi.{key}.{wk}.q: expected {n} angles")
            th = {k: v for k, v in w.get("theta", {}).items() if k in unc and not nominal_only}
            if not nominal_only:
                for k, (lo, hi) in unc.items():
                    need(k in th and lo - 1e-12 * abs(lo) <= th[k] <= hi + 1e-12 * abs(hi),
                         f"lmi.{key}.{wk}.theta.{k}: missing or outside the box")
            ev = np.linalg.eigvalsh(isp.mass_matrix(c, w["q"], th, ctx.base_dirs))[side]
            need(close(ev, w["value"], rtol=1e-9), f"lmi.{key}.{wk}.value: Pinocchio's eigenvalue at "
                 f"the witness is {ev!r}, recorded {w['value']!r}")
        lo_s, hi_s = np.inf, -np.inf
        for _ in range(n_samples):
            th = {} if nominal_only else {k: float(rng.uniform(a, b)) for k, (a, b) in unc.items()}
            q = np.array(f(float(rng.uniform(t0, t1)))[0], float)
            if reg is not None:
                q = q + rng.uniform(-1.0, 1.0, n) * E_q
            ev = np.linalg.eigvalsh(isp.mass_matrix(c, q, th, ctx.base_dirs))
            lo_s, hi_s = min(lo_s, ev[0]), max(hi_s, ev[-1])
        need(lo_s >= r["mu_min"] * (1 - 1e-12), f"lmi.{key}.mu_min = {r['mu_min']!r} is above an "
             f"eigenvalue Pinocchio attains ({lo_s!r})")
        need(hi_s <= r["mu_max"] * (1 + 1e-12), f"lmi.{key}.mu_max = {r['mu_max']!r} is below an "
             f"eigenvalue Pinocchio attains ({hi_s!r})")
        if r["status"] == "certified":
            need(r["mu_min"] > 0, f"lmi.{key}: certified with mu_min <= 0")
        msgs.append(f"{key}: [{r['mu_min']:.6g}, {r['mu_max']:.6g}], sampled [{lo_s:.6g}, {hi_s:.6g}]")
    return ("independent rigorous re-proof: not available for URDF models (the generator's certified "
            f"bounds); witnesses re-evaluated with Pinocchio's crba and {n_samples} seeded samples per "
            "bound inside them: " + "; ".join(msgs))
