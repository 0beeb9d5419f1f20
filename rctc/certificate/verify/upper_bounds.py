"""Check ``upper_bounds``: the recorded partition re-evaluated twice -- with the generator's
enclosures (:func:`rctc.bound.engine.verify_partition`) and with the verifier's own model
(planar arms: :func:`rctc.certificate.independent_rho.partition_upper_bounds`; URDF arms:
:func:`rctc.certificate.independent_spatial_rigorous.partition_upper_bounds`, its own kinematics,
``M``, Christoffel ``C`` and ``G`` over arb) -- and independent random samples of
box x time x tube x sigma x tau_d (Pinocchio for URDF arms) stay below the upper bounds.

URDF arms, three outcomes of the own re-check: confirmed (every own bound <= ``U_i (1 + 1e-3)``,
and <= ``k_i`` for a certified verdict); wrong (:class:`Fail`, verify invalid) when the verifier
*attains* a value above a claim at a point of the domain or a Pinocchio sample exceeds ``U_i``;
otherwise, an enclosure above the claim after the verifier's refinement budget
(:data:`URDF_REFINE_BOXES` box evaluations) is :class:`Unconfirmed`: "could not confirm", verify
inconclusive (``rctc verify`` exit 4), never valid.  Planar arms keep the earlier rule (an own
enclosure above the claim fails the check).
"""
from __future__ import annotations

import math

import numpy as np

from rctc.bound.engine import verify_partition
from rctc.certificate import independent as ind
from rctc.certificate import independent_rho as irho
from rctc.certificate import independent_spatial as isp
from rctc.certificate import independent_spatial_rigorous as isr
from rctc.certificate.verify.context import (
    Context,
    Fail,
    Unconfirmed,
    close,
    first_diff,
    need,
    traj_funcs,
)

#: the verifier's default work budget for refining the URDF re-check (extra box evaluations, all
#: joints; ``rctc verify --recheck-budget`` sets another)
URDF_REFINE_BOXES = 4000
#: the same for planar arms (:func:`rctc.certificate.independent_rho.partition_upper_bounds`)
PLANAR_REFINE_BOXES = 20000


def refine_budget(ctx: Context, given: int | None) -> int:
    """The refinement budget of the own re-check: ``given`` (validated by the caller), else the
    default of the recorded model kind (URDF or planar; planar when the config is malformed)."""
    if given is not None:
        return int(given)
    try:
        urdf = ctx.urdf
    except Exception:  # noqa: BLE001 - a malformed document: the structural checks report it
        urdf = False
    return URDF_REFINE_BOXES if urdf else PLANAR_REFINE_BOXES


def check(ctx: Context) -> str:
    """The ``upper_bounds`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    rho_d = cert.get("rho")
    if rho_d is None:
        return "no rho bounds (bound step not run)"
    need(ctx.cfg is not None, "config invalid")
    part = cert["partition"]
    need(isinstance(part, dict), "partition: missing although rho bounds are recorded")
    rec = [jb["upper"] for jb in rho_d["per_joint"]]
    n = len(rec)
    # 1. the generator's enclosures (rctc.bound.engine) re-evaluated on the recorded partition
    ups, u2 = verify_partition(ctx.cfg.problem, part, two_norm=True)
    ups = np.asarray(ups, float)
    need(ups.shape == (n,) and np.all(np.isfinite(ups)) and math.isfinite(float(u2)),
         "upper bounds recomputed from the partition are not finite")
    need(close(ups, rec, rtol=1e-9), f"rho.per_joint[*].upper: recomputed from the partition "
         f"{ups.tolist()} != recorded {rec}")
    need(close(u2, rho_d["two_norm"]["upper"], rtol=1e-9),
         f"rho.two_norm.upper: recomputed {u2!r} != recorded {rho_d['two_norm']['upper']!r}")
    need(close(rho_d["inf_norm"]["upper"], max(rec), rtol=1e-12), "rho.inf_norm.upper != max_i U_i")
    pu = part.get("upper")
    if pu is not None:
        need(close(pu.get("per_joint"), ups, rtol=1e-9),
             f"partition.upper.per_joint {pu.get('per_joint')} != recomputed {ups.tolist()}")
        need(close(pu.get("two_norm"), u2, rtol=1e-9),
             f"partition.upper.two_norm {pu.get('two_norm')!r} != recomputed {u2!r}")
    d = first_diff(part["tube"], cert["tube"], "partition.tube", rtol=0, atol=0)
    need(d is None, f"the partition's tube differs from the certificate's tube: {d}")
    # 2. the verifier's own model (own Lagrangian / own spatial formulation) on the same partition
    target = [u * (1 + 1e-3) for u in rec]
    boxes = getattr(ctx, "recheck_budget", None) or refine_budget(ctx, None)
    if ctx.urdf:
        try:
            own = isr.partition_upper_bounds(cert["config"], part, refine_to=target,
                                             max_extra_boxes=boxes, base_dirs=ctx.base_dirs)
        except isp.UrdfMismatch as err:
            raise Fail(str(err)) from None
    else:
        own = irho.partition_upper_bounds(cert["config"], part, refine_to=target,
                                          max_extra_boxes=boxes)
    own_u = np.asarray(own["per_joint"], float)
    need(own_u.shape == (n,) and np.all(np.isfinite(own_u)),
         f"independent re-evaluation of the partition: not finite ({own_u.tolist()})")
    unconfirmed = []
    if ctx.urdf:
        unconfirmed = _urdf_own_verdicts(cert, own, own_u, rec, target)
    else:
        for i in range(n):
            ran_out = (f"; the verifier's work budget of {own['budget']} extra box evaluations "
                       "ran out" if own.get("exhausted") else "")
            need(own_u[i] <= target[i],
                 f"rho.per_joint[{i}].upper = {rec[i]!r} is not confirmed by the verifier's own "
                 f"model: its enclosure on the recorded partition gives {own_u[i]!r} > "
                 f"U (1 + 1e-3){ran_out}")
            if cert["verdict"] == "certified":
                need(own_u[i] <= cert["k_given"][i],
                     f"k_given[{i}] = {cert['k_given'][i]!r} < the verifier's own bound {own_u[i]!r}")
    # 3. independent falsification: random points of box x time x tube x sigma x tau_d (a sample
    # above U is a counterexample: invalid even when the own re-check could not confirm U)
    worst = _falsify(ctx, rec)
    if unconfirmed:
        raise Unconfirmed("; ".join(unconfirmed) + f" ({int(ctx.n_samples)} Pinocchio samples "
                          f"stay below U: max {worst.tolist()}; no point value above U was found)")
    N = int(ctx.n_samples)
    if ctx.urdf:
        return _urdf_message(ctx, ups, own, worst)
    return (f"upper bounds recomputed from the partition (rctc.bound.engine enclosures: {ups.tolist()}; "
            f"the verifier's own model: {own_u.tolist()}, refined on {own.get('refined', 0)} of "
            f"{own.get('boxes', '?')} boxes, budget {own.get('budget', '?')}); {N} independent "
            f"samples stay below (max {worst.tolist()})")


def _urdf_own_verdicts(cert: dict, own: dict, own_u, rec: list, target: list) -> list:
    """URDF arms, the verifier's own enclosure vs the recorded claims (``U_i``, and ``k_i`` of a
    certified verdict).  An enclosure above the claim after the refinement budget is "could not
    confirm" (returned: the check is then :class:`Unconfirmed`, verify inconclusive); the claim
    is wrong (:class:`Fail`, invalid) only if a value *attained* at a point of the domain
    (``own['attained']``: ``|rho_i| + d_i`` at a box centre, worst parameter vertex, a rigorous
    lower bound) exceeds it."""
    att = own.get("attained") or [None] * len(rec)
    at = own.get("attained_at") or [None] * len(rec)
    zd = own.get("zdims") or []
    spent = (f"after {own.get('refined', 0)} refinement box evaluations of the verifier's budget "
             f"of {own['budget']}" + (" (exhausted)" if own.get("exhausted") else
                                      " (the pieces above it cannot be split further)"))
    certified = cert["verdict"] == "certified"
    out = []
    for i in range(len(rec)):
        claims = [(f"rho.per_joint[{i}].upper", rec[i], target[i], "U (1 + 1e-3)")]
        if certified:
            k = cert["k_given"][i]
            claims.append((f"k_given[{i}]", k, k, "k_i"))
        for fld, claim, tgt, what in claims:
            if own_u[i] <= tgt:
                continue
            a = att[i]
            if a is not None and a > claim:
                where = ", ".join(f"{nm}={x:.6g}" for nm, x in zip(zd, at[i] or [], strict=False))
                raise Fail(f"{fld} = {claim!r} is wrong: the verifier's own model attains "
                           f"|rho_{i + 1}| + d_{i + 1} >= {a!r} > {claim!r} at a point of the "
                           f"domain ({where}; the affine parameters at their worst vertex)")
            out.append(f"joint {i + 1}: {fld} = {claim!r} is not confirmed by the verifier's own "
                       f"model: its enclosure on the recorded partition reaches {float(own_u[i])!r} > "
                       f"{what} = {tgt!r} {spent}; the largest value attained at a point is "
                       f"{a!r} (not above {claim!r}: could not confirm, not found wrong)")
    return out


def _urdf_message(ctx: Context, ups, own: dict, worst) -> str:
    """URDF arms: the generator's program, the verifier's own spatial formulation (rigorous, on
    the same partition) and the Pinocchio samples."""
    W = 2 + len(ups)
    return (f"upper bounds recomputed from the partition (the generator's program: "
            f"{np.asarray(ups).tolist()}; the verifier's own spatial formulation in arb / NumPy "
            f"interval arithmetic ({own.get('method', 'arb')} path): {own['per_joint']}, "
            f"{own.get('refined', 0)} refinement evaluations of the budget {own.get('budget', '?')}, "
            f"{own.get('boxes', '?')} boxes; "
            f"attained at box centres: {own.get('attained')}); Pinocchio checks at {W} "
            f"witnesses (check 'witnesses') + "
            f"{int(ctx.n_samples)} seeded samples of box x time x tube passed (sampled max "
            f"{worst.tolist()}: lower bounds, never above U)")


def _falsify(ctx: Context, rec: list) -> np.ndarray:
    """``max |rho_i| + d_i`` over ``n_samples`` independent random points of box x time x tube x
    sigma (a quarter of each parameter at each end of its range), seeded by the input hash; a
    failure if a sample exceeds the recorded upper bound ``rec`` or batched and scalar
    evaluations disagree."""
    cert, n = ctx.cert, ctx.n
    c = ctx.config
    rng = np.random.default_rng(int(cert["input_hash"].split(":")[1][:8], 16))
    unc = c["uncertainty"]["absolute"]
    tube = ctx.tube()
    t0, t1 = c["trajectory"]["t_range"]
    dist = np.asarray(c["disturbance"]["bound"], float)
    f = traj_funcs(tuple(c["trajectory"]["q_d"]))
    N = int(ctx.n_samples)
    vals = {}
    for k, (lo, hi) in unc.items():
        u = rng.random(N)
        vals[k] = np.where(u < 0.25, lo, np.where(u < 0.5, hi, rng.uniform(lo, hi, N)))
    t = rng.uniform(t0, t1, N)
    e = rng.uniform(-1, 1, (N, n)) * np.asarray(tube["e_max"])
    de = rng.uniform(-1, 1, (N, n)) * np.asarray(tube["de_max"])
    dq = np.array([f(x)[1] for x in t], float) + de
    sig = np.where(dq != 0, np.sign(dq), rng.uniform(-1, 1, (N, n)))
    if ctx.urdf:     # Pinocchio on the re-read URDF, point by point
        r0 = np.asarray(isp.rho_batch(c, vals, t, e, de, sig, np.zeros((N, n)), ctx.base_dirs), float)
    else:
        r0 = np.asarray(ind.rho_batch(c, vals, t, e, de, sig, np.zeros((N, n))), float)
    need(r0.shape == (N, n) and np.all(np.isfinite(r0)), "independent samples of rho not finite")
    for j in ([] if ctx.urdf else range(0, N, max(1, N // 5))):
        one = ind.rho_at(c, {k: float(v[j]) for k, v in vals.items()}, t[j], e[j], de[j],
                         sig[j], np.zeros(n))
        need(close(one, r0[j], rtol=1e-9, atol=1e-9), "batched and scalar rho disagree")
    worst = np.max(np.abs(r0), axis=0) + dist
    need(np.all(worst <= np.asarray(rec) * (1 + 1e-12)),
         f"an independent sample exceeds the upper bound: {worst.tolist()} > {rec}")
    return worst
