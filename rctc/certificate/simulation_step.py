"""The simulation-validation step of the pipeline: closed-loop runs of the corrected law at the
worst cases (the bound's witnesses, the box vertices or a deterministic sample of them, random
samples), from the initial error and its negation, on the validated time range.

Evidence, not proof: a run that diverges, loses sliding or shows ``|rho_i| > U_i`` inside the
tube refutes the certificate; runs that pass prove nothing.  The step is deterministic (seeded),
so :mod:`rctc.certificate.verify.simulation` re-runs it and compares case by case.  Units: SI.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rctc import progress as _progress
from rctc.certificate.document import _PASS, _plain
from rctc.certificate.messages import _SIM_SKIPPED, _disturbance_desc, _sim_message, _sim_passed
from rctc.sim.closed_loop import Disturbance, default_s_tolerance, simulate
from rctc.sim.validation import validate_minimal_k, vertex_cases


def _vertex_sample(box, max_vertices: int, seed: int) -> tuple[np.ndarray, int | None]:
    """Box vertices for the simulation (:func:`rctc.sim.validation.vertex_cases`): all of them when
    ``2^n_unc <= max_vertices``, else a deterministic sample (seeded; ``2^n_unc`` is never
    enumerated).  Returns ``(vertices, total)`` with ``total = 2^n_unc`` if sampled, else None."""
    X, info = vertex_cases(box, max_vertices=int(max_vertices), seed=int(seed))
    return np.asarray(X, dtype=float), (int(info["total"]) if info["sampled"] else None)


def _case_thetas(problem, bound_res, sim: dict):
    """Worst-case parameter sets: the bound's witnesses, then box vertices (all, or a deterministic
    sample when there are more than ``max_vertices``), then random samples.

    Returns ``(thetas, labels, vertex_total)``; ``vertex_total`` is ``2^n_unc`` when the vertices
    are a sample (evidence only), else None."""
    box = problem.box
    names = box.names
    cases, labels = [], []
    if bound_res is not None:
        for i, jb in enumerate(bound_res.per_joint):
            cases.append([jb.witness["theta"][nm] for nm in names])
            labels.append(f"witness joint {i + 1}")
        tw = bound_res.two_norm.witness
        if tw:
            cases.append([tw["theta"][nm] for nm in names])
            labels.append("witness two-norm")
    V, total = _vertex_sample(box, int(sim["max_vertices"]), int(sim["seed"]))
    for j, v in enumerate(V):
        cases.append(box.full(v).tolist())
        labels.append(f"vertex {j}")
    if sim["random_samples"]:
        rng = np.random.default_rng(sim["seed"] + 1)
        for j, x in enumerate(box.sample(rng, sim["random_samples"])):
            cases.append(box.full(x).tolist())
            labels.append(f"sample {j}")
    if not cases:
        cases.append(box.nominal.tolist())
        labels.append("nominal")
    return np.array(cases, dtype=float), labels, total


def _disturbance(problem, kind: str):
    d = np.asarray(problem.disturbance_bound, dtype=float)
    desc = _disturbance_desc(kind, d)
    if desc == "none":
        return None, desc
    if kind == "worst_case":
        return Disturbance.worst_case(d), desc
    return Disturbance.function(lambda t: np.sin(np.asarray(t, float))[..., None] * d, desc), desc


@dataclass
class _Runs:
    """The batch of closed-loop runs of the validation: parameter sets x initial errors."""

    thetas: np.ndarray      # (B, n_theta) full parameter vectors
    e0: np.ndarray          # (B, n) initial errors [rad]
    de0: np.ndarray         # (B, n) initial error rates [rad/s]
    labels: list            # one per run
    kinds: list             # sorted kinds of the cases ("witness", "vertex", "sample", ...)
    vertex_total: int | None
    s_tol: np.ndarray | None
    disturbance: Any
    disturbance_desc: str
    t0: float               # start of the validated time range [s]
    t_final: float          # end time of the runs [s]


def _runs(problem, sim: dict, bound_res, inertia) -> _Runs:
    """The runs: the worst-case parameter sets from the initial error and, if it is not zero, from
    its negation; the sliding tolerance (``auto``: from dt, k and the certified mu_min)."""
    thetas, labels, v_total = _case_thetas(problem, bound_res, sim)
    n = problem.n
    dist, dist_desc = _disturbance(problem, sim["disturbance"])
    e0, de0 = np.asarray(problem.e0, float), np.asarray(problem.de0, float)
    starts = [(e0, de0)] + ([(-e0, -de0)] if np.any(e0 > 0) or np.any(de0 > 0) else [])
    B = len(thetas)
    labels_all = [lab + ("" if j == 0 else " (negated initial error)") for j in range(len(starts))
                  for lab in labels]
    k = problem.gains.k_vector(n)
    mu_min = float(inertia.mu_min) if inertia is not None and inertia.mu_min > 0 else None
    if sim["s_tolerance"] == "auto":
        s_tol = default_s_tolerance(sim["dt"], k, mu_min) if mu_min else None
    else:
        s_tol = np.full(n, float(sim["s_tolerance"]))
    # simulate on the validated time range: from t_range[0] for simulation.t_final seconds
    t_start = float(problem.trajectory.t_range[0])
    return _Runs(thetas=np.concatenate([thetas] * len(starts)),
                 e0=np.concatenate([np.broadcast_to(s[0], (B, n)) for s in starts]),
                 de0=np.concatenate([np.broadcast_to(s[1], (B, n)) for s in starts]),
                 labels=labels_all, kinds=sorted(set(lab.split(" ")[0] for lab in labels)),
                 vertex_total=v_total, s_tol=s_tol, disturbance=dist, disturbance_desc=dist_desc,
                 t0=t_start, t_final=t_start + float(sim["t_final"]))


def _classify(res, bound_res, tol: float) -> dict:
    """Per run: finished (``ok``), sliding kept, ``max |rho_i| / U_i``, stayed in the tube, rho
    within ``U (1 + tol)``.  U bounds rho only inside the tube; a sampled-time run may leave it by
    chattering (O(dt)), so the comparison with U is made on the runs that stayed inside."""
    s_tol = np.asarray(res.s_tol, dtype=float)
    B = len(res.status)
    ok_run = np.asarray(res.status) == "ok"
    kept = np.all(np.asarray(res.max_abs_S_tail) <= s_tol, axis=1)
    rho_ratio = None
    if bound_res is not None:
        rho_ratio = np.max(np.asarray(res.max_abs_rho) / np.asarray(bound_res.k_required, float), axis=1)
        in_tube = (ok_run & np.all(np.asarray(res.max_abs_e) <= bound_res.tube.e_max, axis=1)
                   & np.all(np.asarray(res.max_abs_de) <= bound_res.tube.de_max, axis=1))
    else:
        in_tube = np.zeros(B, bool)
    rho_ok = np.ones(B, bool) if rho_ratio is None else (rho_ratio <= 1 + tol) | ~in_tube
    return {"ok": ok_run, "kept": kept, "rho_ratio": rho_ratio, "in_tube": in_tube, "rho_ok": rho_ok}


def _cases(res, runs: _Runs, cl: dict) -> list[dict]:
    """The recorded cases (at most 64): the witnesses, every failed run and the run of largest
    ``|S|``."""
    worst = int(np.argmax(np.max(np.asarray(res.max_abs_S), axis=1)))
    ok, kept, rho_ok, ratio = cl["ok"], cl["kept"], cl["rho_ok"], cl["rho_ratio"]
    cases = []
    for b, label in enumerate(runs.labels):
        if not (label.startswith("witness") or not (ok[b] and kept[b] and rho_ok[b]) or b == worst):
            continue
        if len(cases) < 64:
            cases.append({"index": b, "label": label, "status": str(res.status[b]),
                          "max_abs_e": res.max_abs_e[b], "max_abs_de": res.max_abs_de[b],
                          "max_abs_S": res.max_abs_S[b], "max_abs_S_tail": res.max_abs_S_tail[b],
                          "max_abs_rho": res.max_abs_rho[b], "iae": res.iae[b],
                          "peak_tau": res.peak_tau[b], "reaching_time": res.reaching_time[b],
                          "sliding_kept": bool(kept[b]), "in_tube": bool(cl["in_tube"][b]),
                          "rho_over_upper": None if ratio is None else ratio[b]})
    return cases


def _traces(problem, sim: dict, runs: _Runs, n_tr: int, s_tol) -> dict:
    """Recorded traces (about 400 samples, 6 significant digits) of the first ``n_tr`` runs (the
    witnesses) for the report."""
    rec_every = max(1, int(round(float(sim["t_final"]) / sim["dt"] / 400)))
    tr = simulate(problem, None, runs.thetas[:n_tr], t_final=runs.t_final, dt=sim["dt"],
                  disturbance=runs.disturbance, e0=runs.e0[:n_tr], de0=runs.de0[:n_tr], record=True,
                  record_every=rec_every, s_tol=s_tol, control_update=sim["control_update"], t0=runs.t0)
    r6 = np.vectorize(lambda x: float(f"{x:.6g}"), otypes=[float])  # compact, deterministic
    return {"t": r6(tr.t), "labels": runs.labels[:n_tr], "e": r6(np.swapaxes(tr.e, 0, 1)),
            "S": r6(np.swapaxes(tr.S, 0, 1)), "tau": r6(np.swapaxes(tr.tau, 0, 1)),
            "rho": r6(np.swapaxes(tr.rho, 0, 1))}


def _summary(res, cl: dict) -> dict:
    """Counts of failed runs and the maxima over all runs (per joint)."""
    ratio, in_tube = cl["rho_ratio"], cl["in_tube"]
    return {
        "cases": int(len(res.status)), "diverged": int(np.sum(~cl["ok"])),
        "sliding_lost": int(np.sum(~cl["kept"])), "rho_above_bound": int(np.sum(~cl["rho_ok"])),
        "max_abs_e": np.max(np.asarray(res.max_abs_e), axis=0),
        "max_abs_de": np.max(np.asarray(res.max_abs_de), axis=0),
        "max_abs_S": np.max(np.asarray(res.max_abs_S), axis=0),
        "max_abs_S_tail": np.max(np.asarray(res.max_abs_S_tail), axis=0),
        "max_abs_rho": np.max(np.asarray(res.max_abs_rho), axis=0),
        "max_rho_over_upper": None if ratio is None else float(np.max(ratio)),
        "in_tube": int(np.sum(in_tube)),
        "max_rho_over_upper_in_tube": None if ratio is None or not np.any(in_tube)
        else float(np.max(ratio[in_tube])),
        "peak_tau": np.max(np.asarray(res.peak_tau), axis=0),
        "max_iae": np.max(np.asarray(res.iae), axis=0),
    }


def _step_simulation(problem, sim: dict, bound_res, inertia) -> tuple[dict, dict]:
    """(simulation section incl. status and message, unverified notes)."""
    if not sim["enabled"]:
        return {"status": "skipped", "message": _SIM_SKIPPED}, {}
    runs = _runs(problem, sim, bound_res, inertia)
    rep = _progress.current()   # display only: runs done (one batch)
    rep.update("simulation: runs", 0, len(runs.thetas), "batched RK4")
    res = simulate(problem, None, runs.thetas, t_final=runs.t_final, dt=sim["dt"],
                   disturbance=runs.disturbance, e0=runs.e0, de0=runs.de0, record=False,
                   s_tol=runs.s_tol, control_update=sim["control_update"], t0=runs.t0)
    s_tol = np.asarray(res.s_tol, dtype=float)
    tol = float(sim["rho_tolerance"])
    cl = _classify(res, bound_res, tol)
    cases = _cases(res, runs, cl)
    # traces of the worst cases for the report (witnesses, or the first cases)
    n_tr = min(len(runs.thetas), (problem.n + 1) if bound_res is not None else 1)
    rep.update("simulation: runs", len(runs.thetas), len(runs.thetas), "traces and k* validation next")
    traces = _traces(problem, sim, runs, n_tr, s_tol)
    summary = _summary(res, cl)
    minimal_k = _minimal_k(problem, bound_res, sim)
    v_total = runs.vertex_total
    section = _plain({
        "settings": {"t_final": float(sim["t_final"]), "dt": sim["dt"], "disturbance": runs.disturbance_desc,
                     "s_tol": s_tol, "rho_tolerance": tol, "control_update": res.control_update},
        "summary": summary, "cases": cases, "traces": traces, "minimal_k": minimal_k,
        "case_kinds": runs.kinds,
        "vertex_sample": None if v_total is None else {"sampled": int(min(sim["max_vertices"], v_total)),
                                                       "total": str(v_total)}})
    section["status"] = _PASS if _sim_passed(section) else "failed"
    section["message"] = _sim_message(section, None if bound_res is None else bound_res.status)
    # the backend (C kernel or NumPy fallback) is machine-dependent and not recorded: the
    # certificate's bytes must not depend on the machine (the numbers agree, rctc.sim.closed_loop)
    return section, {}


MINIMAL_K_DT = 1e-4  # step of the k* / k_emp validation runs [s] (sampled-and-held switching law)


def _minimal_k(problem, bound_res, sim: dict) -> dict | None:
    """Simulate the certified k* on vertices + witnesses and bisect k_emp (rctc.sim.validation);
    evidence only: a failure refutes the bound, a pass proves nothing."""
    if bound_res is None or not np.all(np.isfinite(np.asarray(bound_res.k_required, float))):
        return None
    dt = min(float(sim["dt"]), MINIMAL_K_DT)
    return validate_minimal_k(problem, bound_res, dt=dt, max_vertices=int(sim["max_vertices"]),
                              seed=int(sim["seed"])).to_dict()
