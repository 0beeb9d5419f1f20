"""Robustness certificates: ``certify`` (generate), ``verify_certificate`` (independent check),
``render_report`` (HTML + Markdown), and the ``rctc certify | verify | report`` commands.

Pipeline of :func:`certify` (each step a frozen result of the previous one; DESIGN.md):

1. **model audit** -- properties of the derived model the proof uses: ``M`` symmetric positive
   definite (eq. 18), ``dM/dt - 2C`` skew-symmetric (eq. 20) -- symbolic proofs and seeded
   numeric checks (:mod:`rctc.properties`), and ``M > 0`` on the whole box (positive masses);
2. **inertia / LMI** -- certified ``mu_min I <= M(q, theta) <= mu_max I`` over the box and for the
   nominal ``M0`` (:func:`rctc.lmi.inertia_bounds`, re-verified in ball arithmetic);
3. **bound** -- rigorous upper bound and witnessed lower bound of ``sup |rho_i|`` per joint over
   box x time x the invariant error tube, the certified ``k_i*`` (:func:`rctc.bound.bound_mismatch`);
4. **simulation validation** -- closed-loop runs of the corrected law at the worst cases (the bound's
   witnesses and the box vertices, :func:`rctc.simulate.simulate`): no divergence, sliding kept,
   ``|rho|`` along the runs within the certified bound;
5. **certificate** -- a JSON document (schema ``rctc/schema/certificate.schema.json``) with the
   resolved config and its hash, the verdict and reasons, every number above, and the partition
   that lets :func:`verify_certificate` re-check the upper bounds.

Verdict: ``"certified"`` iff every step passed and ``k_i(given) >= k_i(required)`` for every joint
(the componentwise condition the corrected Lyapunov argument needs, DESIGN.md).  A step whose
module is missing, or whose answer is ``not_certified``/``inaccurate``, is never a pass.

:func:`verify_certificate` trusts nothing in the file: it re-validates the config and its hash,
re-evaluates every witness with its own derivation of the dynamics (:mod:`rctc._independent`),
recomputes the upper bounds from the recorded partition (:func:`rctc.bound.verify_partition`) and
checks them against independent random samples, re-proves the inertia eigenvalue bounds by its own
branch and bound in Arb, re-derives the tube, the decay rate, the gains' margins and the verdict,
re-runs the (deterministic) simulation validation and compares its summary, and checks an
integrity digest over the whole document (so that *any* edit is detected, including edits of
numbers that would still be mathematically true).

Units: SI (N m, kg m², rad, rad/s, s).

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators",
Section 4 (Theorem 1, eqs. 14–35) and Section 5 (the setup).
"""
from __future__ import annotations

import argparse
import base64
import copy
import datetime as _dt
import hashlib
import html
import io
import json
import math
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .config import (ResolvedConfig, canonical_json, config_from_dict, input_hash, load_config,
                     paper_config, problem_to_dict)
from .errors import InputError, NumericalError

__all__ = [
    "SCHEMA_VERSION", "Certificate", "VerifyResult", "certify", "verify_certificate",
    "render_report", "load_certificate", "certificate_schema", "validate_schema",
    "add_certify_arguments", "run_certify", "add_verify_arguments", "run_verify",
    "add_report_arguments", "run_report",
]

SCHEMA_VERSION = "1.0"
_MAX_BYTES = 3_000_000
STEPS = ("model_audit", "inertia", "bound", "simulation")
_PASS = "passed"


# ----------------------------------------------------------------------------------------------
# JSON helpers: plain types, no non-finite numbers, no wall-clock timings (determinism)
# ----------------------------------------------------------------------------------------------
def _is_timing_key(k: str) -> bool:
    """Wall-clock measurements (they would make certificates non-deterministic)."""
    k = str(k).lower()
    if k in ("time_budget", "reaching_time"):
        return False
    return ("seconds" in k or "elapsed" in k or (k.startswith("time_") and k.endswith("_s"))
            or k.endswith(("_time", "_time_s", "_sec")) or k in ("time", "times", "timings"))


def _plain(x: Any, *, strip_timing: bool = True) -> Any:
    """JSON-ready copy: numpy -> Python, non-finite floats -> None, timing keys dropped."""
    if isinstance(x, dict):
        return {str(k): _plain(v, strip_timing=strip_timing) for k, v in x.items()
                if not (strip_timing and _is_timing_key(k))}
    if isinstance(x, (list, tuple)):
        return [_plain(v, strip_timing=strip_timing) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist(), strip_timing=strip_timing)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


def _dumps(d: dict) -> str:
    return json.dumps(d, sort_keys=True, indent=1, allow_nan=False, ensure_ascii=False) + "\n"


def _digest(cert: dict) -> str:
    body = {k: v for k, v in cert.items() if k not in ("timestamp", "integrity")}
    return "sha256:" + hashlib.sha256(canonical_json(body).encode("ascii")).hexdigest()


def _atomic_write(path: Path, data: str | bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=str(path.parent), prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)   # mkstemp creates 0600; use the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


# ----------------------------------------------------------------------------------------------
# Certificate object
# ----------------------------------------------------------------------------------------------
@dataclass(eq=False)
class Certificate:
    """A robustness certificate (the JSON document as ``data``).

    Attributes
    ----------
    data : dict
        The certificate (see ``rctc/schema/certificate.schema.json``).
    """

    data: dict

    @property
    def verdict(self) -> str:
        return self.data["verdict"]

    @property
    def certified(self) -> bool:
        return self.verdict == "certified"

    @property
    def reasons(self) -> list[str]:
        return list(self.data["reasons"])

    @property
    def status(self) -> str:
        return self.verdict

    @property
    def message(self) -> str:
        return "; ".join(self.reasons) if self.reasons else "all steps passed; k_i >= k_i* on every joint"

    def to_dict(self) -> dict:
        return copy.deepcopy(self.data)

    def to_json(self) -> str:
        """Deterministic JSON (sorted keys, shortest round-trip floats); only ``timestamp`` varies."""
        return _dumps(self.data)

    def write(self, path: str | Path) -> Path:
        """Write the JSON atomically (temporary file + rename)."""
        p = Path(path)
        _atomic_write(p, self.to_json())
        return p

    @classmethod
    def from_dict(cls, d: dict) -> "Certificate":
        return cls(copy.deepcopy(d))

    def summary_lines(self) -> list[str]:
        d = self.data
        name = d["config"].get("name", "config")
        lines = [f"rctc certify: {name}: {d['verdict'].upper().replace('_', ' ')}"]
        kr, kg = d.get("k_required"), d.get("k_given")
        if kr is not None:
            for i, (a, b) in enumerate(zip(kg, kr)):
                b_s = "n/a" if b is None else f"{b:.6g}"
                lines.append(f"  joint {i + 1}: k_given = {a:.6g}, k_required = {b_s}")
        for s in STEPS:
            st = d["steps"][s]
            lines.append(f"  {s}: {st['status']} - {st['message']}")
        for r in d["reasons"]:
            lines.append(f"  reason: {r}")
        if kr is not None and all(x is not None for x in kr) and any(a < b for a, b in zip(kg, kr)):
            up = []
            for b in kr:   # k_required rounded up to 4 significant digits
                scale = 10.0 ** (math.floor(math.log10(b)) - 3) if b > 0 else 1.0
                up.append(float(f"{math.ceil(b / scale * (1 + 1e-12)) * scale:.6g}"))
            lines.append(f"  hint: the condition needs k_i >= k_required on every joint; try "
                         f"--set 'gains.k={up}'")
        return lines


def certificate_schema() -> dict:
    """The shipped JSON Schema (draft 2020-12) of certificates."""
    text = resources.files("rctc").joinpath("schema", "certificate.schema.json").read_text("utf-8")
    return json.loads(text)


def validate_schema(cert: dict) -> list[str]:
    """Schema violations of a certificate dict (empty list: valid)."""
    import jsonschema
    v = jsonschema.Draft202012Validator(certificate_schema())
    return [f"{'/'.join(map(str, e.absolute_path)) or '<root>'}: {e.message}"
            for e in sorted(v.iter_errors(cert), key=lambda e: list(map(str, e.absolute_path)))]


# ----------------------------------------------------------------------------------------------
# Progress display
# ----------------------------------------------------------------------------------------------
class _TTYProgress:
    """Minimal progress lines on stderr: ``[2/4] inertia ... done (1.4 s)``."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.t0 = None

    def __call__(self, step: str, index: int, total: int, state: str, message: str = "") -> None:
        if state == "start":
            self.t0 = time.perf_counter()
            self.stream.write(f"[{index}/{total}] {step} ...")
        else:
            dt = time.perf_counter() - (self.t0 or time.perf_counter())
            self.stream.write(f" {state} ({dt:.1f} s){': ' + message if message else ''}\n")
        self.stream.flush()


# ----------------------------------------------------------------------------------------------
# Steps
# ----------------------------------------------------------------------------------------------
def _step(status: str, message: str, **data) -> dict:
    return {"status": status, "message": message, **data}


def _step_model_audit(problem) -> dict:
    try:
        from . import properties as P
    except ImportError:
        return _step("not_run", "rctc.properties is not available: model properties not audited")
    m = problem.manipulator
    results = [P.prove_mass_matrix_spd(m), P.prove_skew_symmetry(m),
               P.check_mass_matrix_spd(m, box=problem.box, n_samples=200, rng=0),
               P.check_skew_symmetry(m, n_samples=200, rng=0)]
    checks = [_plain(r.to_dict()) for r in results]
    for c in checks:
        c.pop("residual", None)
    # positivity over the whole box: every m_i > 0 and (lc_i > 0 or I_i > 0) at the box's lower ends
    box = problem.box
    names = box.names
    lo_full = box.full(box.lo)
    bad = [i for i in range(1, m.n + 1)
           if not (lo_full[names.index(f"m{i}")] > 0 and (lo_full[names.index(f"lc{i}")] > 0
                                                        or lo_full[names.index(f"I{i}")] > 0))]
    checks.append({"name": "mass_matrix_spd_on_box", "status": "proved" if not bad else "failed",
                   "method": "symbolic",
                   "message": ("every box point has m_i > 0 and lc_i > 0 or I_i > 0, so the "
                               "energy form dq^T M dq is positive definite on the whole box")
                   if not bad else f"links {bad} can have zero mass or zero lc and I in the box"})
    ok = all(c["status"] in ("proved", "passed") for c in checks)
    failed = [c["name"] + f" ({c['method']})" for c in checks if c["status"] not in ("proved", "passed")]
    return _step(_PASS if ok else "failed",
                 "M symmetric positive definite and dM/dt - 2C skew-symmetric (proved symbolically, "
                 "checked at seeded samples)" if ok else f"failed: {', '.join(failed)}",
                 checks=checks)


def _step_inertia(problem) -> tuple[dict, Any, Any]:
    try:
        from .lmi import inertia_bounds
    except ImportError:
        return _step("not_run", "rctc.lmi is not available: inertia bounds not certified"), None, None
    true = inertia_bounds(problem.manipulator, problem.box)
    nom = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    ok = true.status == "certified" and nom.status == "certified" and true.mu_min > 0 and nom.mu_min > 0
    msg = (f"mu_min(M) = {true.mu_min:.6g}, mu_max(M) = {true.mu_max:.6g} over the box; "
           f"mu_min(M0) = {nom.mu_min:.6g}, mu_max(M0) = {nom.mu_max:.6g}")
    if not ok:
        msg = f"true: {true.status} ({true.message}); nominal: {nom.status} ({nom.message})"
    return _step(_PASS if ok else "failed", msg), true, nom


def _step_bound(problem, settings: dict, inertia) -> tuple[dict, Any]:
    try:
        from .bound import bound_mismatch
    except ImportError:
        return _step("not_run", "rctc.bound is not available: the mismatch is not bounded"), None
    # only certified inertia bounds may enter the tube (else the bound engine derives its own)
    inert = None if inertia is None or inertia.status != "certified" else \
        (float(inertia.mu_min), float(inertia.mu_max))
    res = bound_mismatch(problem, rel_gap=settings["rel_gap"], time_budget=settings["time_budget"],
                         inertia=inert, rng=np.random.default_rng(settings["seed"]))
    ok = res.status == "certified"
    return _step(_PASS if ok else "failed", res.message), res


def _case_thetas(problem, bound_res, sim: dict):
    """Worst-case parameter sets: the bound's witnesses, then box vertices, then random samples."""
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
    V = box.vertices() if box.n_uncertain <= 20 else np.zeros((0, box.n_uncertain))
    if len(V) > sim["max_vertices"]:
        rng = np.random.default_rng(sim["seed"])
        V = V[np.sort(rng.choice(len(V), sim["max_vertices"], replace=False))]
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
    return np.array(cases, dtype=float), labels


def _disturbance(problem, kind: str):
    from .simulate import Disturbance
    d = np.asarray(problem.disturbance_bound, dtype=float)
    if kind == "none" or not np.any(d > 0):
        return None, "none"
    if kind == "worst_case":
        return Disturbance.worst_case(d), f"worst case: tau_d,i = d_i sign(rho0_i), d = {d.tolist()}"
    return (Disturbance.function(lambda t: np.sin(np.asarray(t, float))[..., None] * d,
                                 f"d_i sin(t), d = {d.tolist()}"), f"d_i sin(t), d = {d.tolist()}")


def _downsample(t, arr, max_points=400):
    step = max(1, int(math.ceil(len(t) / max_points)))
    return t[::step], arr[::step]


def _step_simulation(problem, sim: dict, bound_res, inertia) -> dict:
    if not sim["enabled"]:
        return _step("skipped", "simulation validation disabled in the config (simulation.enabled = false)")
    try:
        from .simulate import default_s_tolerance, simulate
    except ImportError:
        return _step("not_run", "rctc.simulate is not available: no simulation validation")
    thetas, labels = _case_thetas(problem, bound_res, sim)
    n = problem.n
    dist, dist_desc = _disturbance(problem, sim["disturbance"])
    e0, de0 = np.asarray(problem.e0, float), np.asarray(problem.de0, float)
    starts = [(e0, de0)] + ([(-e0, -de0)] if np.any(e0 > 0) or np.any(de0 > 0) else [])
    B = len(thetas)
    th_all = np.concatenate([thetas] * len(starts))
    E0 = np.concatenate([np.broadcast_to(s[0], (B, n)) for s in starts])
    DE0 = np.concatenate([np.broadcast_to(s[1], (B, n)) for s in starts])
    labels_all = [lab + ("" if j == 0 else " (negated initial error)") for j in range(len(starts))
                  for lab in labels]
    k = problem.gains.k_vector(n)
    mu_min = float(inertia.mu_min) if inertia is not None and inertia.mu_min > 0 else None
    if sim["s_tolerance"] == "auto":
        s_tol = default_s_tolerance(sim["dt"], k, mu_min) if mu_min else None
    else:
        s_tol = np.full(n, float(sim["s_tolerance"]))
    t_final = float(sim["t_final"])
    cu = sim["control_update"]
    res = simulate(problem, None, th_all, t_final=t_final, dt=sim["dt"], disturbance=dist,
                   e0=E0, de0=DE0, record=False, s_tol=s_tol, control_update=cu)
    s_tol = np.asarray(res.s_tol, dtype=float)
    U = None if bound_res is None else np.asarray(bound_res.k_required, dtype=float)
    ok_run = np.asarray(res.status) == "ok"
    kept = np.all(np.asarray(res.max_abs_S_tail) <= s_tol, axis=1)
    rho_ratio = None
    if U is not None:
        rho_ratio = np.max(np.asarray(res.max_abs_rho) / U, axis=1)
    tol = float(sim["rho_tolerance"])
    # U bounds rho only inside the tube; a sampled-time run may leave it by chattering (O(dt)), so
    # the comparison with U is made on the runs whose state stayed inside the tube
    if bound_res is not None:
        in_tube = (np.all(np.asarray(res.max_abs_e) <= bound_res.tube.e_max, axis=1)
                   & np.all(np.asarray(res.max_abs_de) <= bound_res.tube.de_max, axis=1))
    else:
        in_tube = np.zeros(len(th_all), bool)
    rho_ok = np.ones(len(th_all), bool) if rho_ratio is None else (rho_ratio <= 1 + tol) | ~in_tube
    worst = int(np.argmax(np.max(np.asarray(res.max_abs_S), axis=1)))
    cases = []
    for b in range(len(th_all)):
        if labels_all[b].startswith("witness") or not (ok_run[b] and kept[b] and rho_ok[b]) \
                or b == worst:
            if len(cases) < 64:
                cases.append({"label": labels_all[b], "status": str(res.status[b]),
                              "max_abs_e": res.max_abs_e[b], "max_abs_de": res.max_abs_de[b],
                              "max_abs_S": res.max_abs_S[b], "max_abs_S_tail": res.max_abs_S_tail[b],
                              "max_abs_rho": res.max_abs_rho[b], "iae": res.iae[b],
                              "peak_tau": res.peak_tau[b], "reaching_time": res.reaching_time[b],
                              "sliding_kept": bool(kept[b]), "in_tube": bool(in_tube[b]),
                              "rho_over_upper": None if rho_ratio is None else rho_ratio[b]})
    # traces of the worst cases for the report (witnesses, or the first cases)
    n_tr = min(len(th_all), (n + 1) if bound_res is not None else 1)
    rec_every = max(1, int(round(t_final / sim["dt"] / 400)))
    tr = simulate(problem, None, th_all[:n_tr], t_final=t_final, dt=sim["dt"], disturbance=dist,
                  e0=E0[:n_tr], de0=DE0[:n_tr], record=True, record_every=rec_every, s_tol=s_tol,
                  control_update=cu)
    r6 = np.vectorize(lambda x: float(f"{x:.6g}"), otypes=[float])  # compact, deterministic
    traces = {"t": r6(tr.t), "labels": labels_all[:n_tr], "e": r6(np.swapaxes(tr.e, 0, 1)),
              "S": r6(np.swapaxes(tr.S, 0, 1)), "tau": r6(np.swapaxes(tr.tau, 0, 1)),
              "rho": r6(np.swapaxes(tr.rho, 0, 1))}
    summary = {
        "cases": int(len(th_all)), "diverged": int(np.sum(~ok_run)),
        "sliding_lost": int(np.sum(~kept)), "rho_above_bound": int(np.sum(~rho_ok)),
        "max_abs_e": np.max(np.asarray(res.max_abs_e), axis=0),
        "max_abs_de": np.max(np.asarray(res.max_abs_de), axis=0),
        "max_abs_S": np.max(np.asarray(res.max_abs_S), axis=0),
        "max_abs_S_tail": np.max(np.asarray(res.max_abs_S_tail), axis=0),
        "max_abs_rho": np.max(np.asarray(res.max_abs_rho), axis=0),
        "max_rho_over_upper": None if rho_ratio is None else float(np.max(rho_ratio)),
        "in_tube": int(np.sum(in_tube)),
        "max_rho_over_upper_in_tube": None if rho_ratio is None or not np.any(in_tube)
        else float(np.max(rho_ratio[in_tube])),
        "peak_tau": np.max(np.asarray(res.peak_tau), axis=0),
        "max_iae": np.max(np.asarray(res.iae), axis=0),
    }
    minimal_k = _minimal_k(problem, bound_res, sim)
    passed = bool(np.all(ok_run) and np.all(kept) and np.all(rho_ok)
                  and (minimal_k is None or minimal_k["status"] != "failed"))
    problems = []
    if minimal_k is not None and minimal_k["status"] == "failed":
        problems.append(f"the certified k* did not keep S = 0 in simulation: {minimal_k['message']}")
    if not np.all(ok_run):
        problems.append(f"{summary['diverged']} of {len(th_all)} runs diverged")
    if not np.all(kept):
        problems.append(f"sliding (|S_i| <= s_tol in the second half) lost in {summary['sliding_lost']} "
                        f"of {len(th_all)} runs")
    if not np.all(rho_ok):
        problems.append(f"|rho_i| along {summary['rho_above_bound']} runs that stayed in the tube exceeds "
                        f"the certified bound by more than {tol:g} "
                        f"(max ratio {summary['max_rho_over_upper_in_tube']:.4g})")
    tube_note = (f"; |rho| compared with U on the {summary['in_tube']} runs that stayed in the tube"
                 + (f" ({len(th_all) - summary['in_tube']} left it"
                    + (" by sampled-time chattering" if bound_res is not None and bound_res.certified
                       else "") + ")" if summary["in_tube"] < len(th_all) else ""))
    if bound_res is not None and not bound_res.certified and not passed:
        tube_note += "; expected, since k < k_required"
    msg = (f"{len(th_all)} closed-loop runs ({', '.join(sorted(set(l.split(' ')[0] for l in labels)))}), "
           f"t_final = {t_final:g} s, dt = {sim['dt']:g} s ({cu} control update), disturbance {dist_desc}: "
           + ("no divergence, sliding kept, |rho| within the bound" if passed else "; ".join(problems))
           + tube_note)
    if minimal_k is not None and minimal_k["status"] == "passed":
        msg += (f"; at k = k* the law kept the certified behaviour on all {minimal_k['n_cases']} worst cases "
                f"(dt = {minimal_k['dt']:g} s), k_emp = {minimal_k['k_emp']:.4g}, conservatism "
                f"k*/k_emp = {minimal_k['conservatism']:.3f}")
    return _step(_PASS if passed else "failed", msg,
                 settings={"t_final": t_final, "dt": sim["dt"], "disturbance": dist_desc,
                           "s_tol": s_tol, "rho_tolerance": tol, "backend": res.backend,
                           "control_update": res.control_update},
                 summary=summary, cases=cases, traces=traces, minimal_k=minimal_k)


MINIMAL_K_DT = 1e-4  # step of the k* / k_emp validation runs [s] (sampled-and-held switching law)


def _minimal_k(problem, bound_res, sim: dict) -> dict | None:
    """Simulate the certified k* on vertices + witnesses and bisect k_emp (rctc.validation);
    evidence only: a failure refutes the bound, a pass proves nothing."""
    if bound_res is None or not np.all(np.isfinite(np.asarray(bound_res.k_required, float))):
        return None
    from .validation import validate_minimal_k
    dt = min(float(sim["dt"]), MINIMAL_K_DT)
    return validate_minimal_k(problem, bound_res, dt=dt).to_dict()


# ----------------------------------------------------------------------------------------------
# certify
# ----------------------------------------------------------------------------------------------
def _coerce(problem_or_config, settings: dict | None) -> ResolvedConfig:
    if isinstance(problem_or_config, ResolvedConfig):
        cfg = problem_or_config
        if settings:
            d = copy.deepcopy(cfg.resolved)
            for sec in ("simulation", "bound"):
                d[sec].update(settings.get(sec, {}))
            cfg = config_from_dict(d, source=cfg.source)
        return cfg
    if isinstance(problem_or_config, (str, Path)):
        return _coerce(load_config(problem_or_config), settings)
    if isinstance(problem_or_config, dict):
        return _coerce(config_from_dict(problem_or_config), settings)
    from .problem import Problem
    if isinstance(problem_or_config, Problem):
        s = settings or {}
        d = problem_to_dict(problem_or_config, simulation=s.get("simulation"), bound=s.get("bound"))
        return config_from_dict(d)
    raise InputError("problem", "a Problem, a ResolvedConfig, a config dict or a TOML path",
                     type(problem_or_config).__name__)


def certify(problem_or_config, *, settings: dict | None = None, out_dir: str | Path | None = None,
            progress: Callable | None = None) -> Certificate:
    """Run the certification pipeline and return the certificate.

    Parameters
    ----------
    problem_or_config : Problem, ResolvedConfig, dict or path
        What to certify; a ``Problem`` gets the default pipeline settings.
    settings : dict, optional
        Overrides ``{"simulation": {...}, "bound": {...}}`` of the config's settings.
    out_dir : path, optional
        If given, ``certificate.json`` and the reports are written there (atomically, at the end).
    progress : callable, optional
        ``progress(step, index, total, state, message)`` with ``state`` ``"start"`` or the status.

    Returns
    -------
    Certificate

    Raises
    ------
    ConfigError
        Bad input (nothing is computed or written).
    NumericalError
        A computation broke.
    """
    cfg = _coerce(problem_or_config, settings)
    problem = cfg.problem
    resolved = cfg.resolved
    prog = progress or (lambda *a, **k: None)
    total = len(STEPS)

    def run(i, name, fn):
        prog(name, i, total, "start")
        try:
            out = fn()
        except (InputError, NumericalError):
            prog(name, i, total, "error")
            raise
        except Exception as err:  # noqa: BLE001 - a broken computation is exit 3, never a pass
            prog(name, i, total, "error")
            raise NumericalError(f"{name} step failed: {type(err).__name__}: {err}; try a smaller "
                                 "uncertainty box or other settings, or report the bug") from err
        st = out[0] if isinstance(out, tuple) else out
        prog(name, i, total, st["status"])
        return out

    audit = run(1, "model_audit", lambda: _step_model_audit(problem))
    inertia_step, inertia_true, inertia_nom = run(2, "inertia", lambda: _step_inertia(problem))
    bound_step, bres = run(3, "bound", lambda: _step_bound(problem, resolved["bound"], inertia_true))
    sim_step = run(4, "simulation", lambda: _step_simulation(problem, resolved["simulation"], bres,
                                                             inertia_true))
    n = problem.n
    k_given = problem.gains.k_vector(n)
    data: dict = {
        "schema_version": SCHEMA_VERSION,
        "rctc_version": __version__,
        "timestamp": _timestamp(),
        "input_hash": input_hash(resolved),
        "config": resolved,
        "law": {"name": "robust_ctc_corrected",
                "formula": "tau = M0(q)(ddq_d - kp e - kv de) + C0 dq + F0 + G0 - k sign(S), "
                           "S = gamma e + de, gamma = kp/kv",
                "condition": "k_i >= sup |rho_i| for every joint (componentwise)"},
        "k_given": k_given,
    }
    steps = {"model_audit": audit, "inertia": inertia_step, "bound": bound_step,
             "simulation": {k: v for k, v in sim_step.items() if k in ("status", "message")}}
    data["steps"] = {k: {"status": v["status"], "message": v["message"]} for k, v in steps.items()}
    data["model_audit"] = {"checks": audit.get("checks", [])}
    data["lmi"] = {
        "inertia_true": None if inertia_true is None else inertia_true.to_dict(),
        "inertia_nominal": None if inertia_nom is None else inertia_nom.to_dict(),
        "decay": _decay(problem, bres, inertia_true, inertia_nom),
    }
    if bres is not None:
        bd = bres.to_dict(include_partition=True)
        data["rho"] = bd["rho"]
        data["k_required"] = bd["k_required"]
        data["k_scalar_required"] = bd["k_scalar_required"]
        data["tube"] = bd["tube"]
        data["partition"] = bd["partition"]
        data["bound"] = {"status": bd["status"], "message": bd["message"], "reasons": bd["reasons"],
                         "rel_gap_target": resolved["bound"]["rel_gap"]}
        kr = np.asarray(bres.k_required, dtype=float)
        data["margins"] = {"absolute": k_given - kr, "relative": (k_given - kr) / kr,
                           "satisfied": [bool(a >= b) for a, b in zip(k_given, kr)]}
    else:
        data["rho"] = None
        data["k_required"] = [None] * n
        data["k_scalar_required"] = None
        data["tube"] = None
        data["partition"] = None
        data["bound"] = None
        data["margins"] = None
    data["simulation"] = {k: v for k, v in sim_step.items() if k not in ("status", "message")}
    data["simulation"]["status"] = sim_step["status"]
    reasons = _verdict_reasons(data)
    data["verdict"] = "certified" if not reasons else "not_certified"
    data["reasons"] = reasons
    data = _plain(data)
    if len(canonical_json(data)) > _MAX_BYTES:   # keep the file well under 5 MB: traces go first
        data["simulation"].pop("traces", None)
        data["simulation"]["cases"] = data["simulation"].get("cases", [])[:8]
        data["simulation"]["note"] = "traces dropped to keep the certificate small"
    data["integrity"] = {"algorithm": "sha256", "digest": _digest(data),
                         "covers": "canonical JSON of the certificate without timestamp and integrity"}
    cert = Certificate(data)
    if out_dir is not None:
        write_outputs(cert, out_dir)
    return cert


def _timestamp() -> str:
    """UTC now, or ``SOURCE_DATE_EPOCH`` if set (reproducible builds: then nothing varies)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch and epoch.strip().isdigit():
        when = _dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc)
    else:
        when = _dt.datetime.now(_dt.timezone.utc)
    return when.replace(microsecond=0).isoformat()


def _decay(problem, bres, inertia_true, inertia_nom) -> dict | None:
    """Certified decay rate of V and reaching-time bound (rctc.lmi.decay_rates); informational."""
    if bres is None or inertia_true is None or inertia_nom is None:
        return None
    try:
        from .lmi import decay_rates
    except ImportError:
        return None
    return decay_rates(problem, rho_bound=bres, inertia_true=inertia_true,
                       inertia_nominal=inertia_nom).to_dict()


def _verdict_reasons(d: dict) -> list[str]:
    """Reasons against certification (empty = certified): the verdict logic, shared by certify and
    re-implemented in :func:`verify_certificate`."""
    reasons = []
    kr = d.get("k_required") or []
    for i, (kg, k_req) in enumerate(zip(d["k_given"], kr)):
        if k_req is None:
            reasons.append(f"joint {i + 1}: no certified k_required")
        elif not kg >= k_req:
            reasons.append(f"joint {i + 1}: k_given = {kg:.6g} < k_required = {k_req:.6g}")
    tube = d.get("tube")
    if tube is not None and not tube.get("invariant", False):
        reasons.append(f"tube not invariant: {tube.get('reason', '')}")
    for s in STEPS:
        st = d["steps"][s]
        if st["status"] == "skipped" and s == "simulation":
            continue
        if st["status"] != _PASS:
            reasons.append(f"{s}: {st['status']}: {st['message']}")
    return reasons


def write_outputs(cert: Certificate, out_dir: str | Path, *,
                  json_name: str = "certificate.json") -> list[Path]:
    """Write ``certificate.json`` and the reports into ``out_dir`` (each file atomically)."""
    out = Path(out_dir)
    files = render_report(cert, out, _write=False)
    files[json_name] = cert.to_json()
    written = []
    out.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        _atomic_write(out / name, content)
        written.append(out / name)
    return written


def load_certificate(path: str | Path) -> dict:
    """Read a certificate JSON (bad file -> InputError naming it)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("certificate", "an existing certificate JSON file", str(p)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError("certificate", "a readable UTF-8 JSON file", f"{p} ({err})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError("certificate", "valid JSON", str(p), f"JSON error: {err}") from None
    if not isinstance(d, dict):
        raise InputError("certificate", "a JSON object", type(d).__name__)
    return d


# ----------------------------------------------------------------------------------------------
# verify_certificate: an independent checker
# ----------------------------------------------------------------------------------------------
@dataclass
class VerifyResult:
    """Outcome of :func:`verify_certificate`.

    Attributes
    ----------
    valid : bool
        True iff every check passed.
    checks : list of dict
        ``{"name", "passed", "message"}`` per check, in the order run.
    """

    valid: bool
    checks: list = field(default_factory=list)

    @property
    def status(self) -> str:
        return "valid" if self.valid else "invalid"

    @property
    def failures(self) -> list[dict]:
        return [c for c in self.checks if not c["passed"]]

    @property
    def message(self) -> str:
        if self.valid:
            return f"valid: all {len(self.checks)} checks passed"
        return "invalid: " + "; ".join(f"{c['name']}: {c['message']}" for c in self.failures)

    def to_dict(self) -> dict:
        return {"status": self.status, "valid": self.valid, "checks": list(self.checks)}


class _Fail(Exception):
    pass


def _close(a, b, rtol=1e-9, atol=1e-12) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    tol = atol + rtol * np.maximum(np.abs(a), np.abs(b))
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol))


def _need(cond: bool, msg: str) -> None:
    if not cond:
        raise _Fail(msg)


def _resimulate(cert: dict, cfg: ResolvedConfig) -> dict:
    """Re-run the simulation validation of a certificate from its recorded numbers."""
    from types import SimpleNamespace as NS
    bres = None
    if cert.get("rho") is not None:
        rho = cert["rho"]
        bres = NS(per_joint=[NS(witness=jb["witness"]) for jb in rho["per_joint"]],
                  two_norm=NS(witness=rho["two_norm"]["witness"]),
                  k_required=np.asarray(cert["k_required"], float),
                  k_scalar_required=float(cert["k_scalar_required"]),
                  tube=NS(e_max=np.asarray(cert["tube"]["e_max"], float),
                          de_max=np.asarray(cert["tube"]["de_max"], float),
                          S_max=float(cert["tube"]["S_max"])),
                  certified=cert["bound"]["status"] == "certified")
    lt = cert["lmi"]["inertia_true"]
    inertia = None if lt is None else NS(mu_min=lt["mu_min"], mu_max=lt["mu_max"])
    return _step_simulation(cfg.problem, cfg.resolved["simulation"], bres, inertia)


def verify_certificate(cert: dict, *, inertia_budget: float = 30.0, n_samples: int = 20000,
                       only: set | None = None, resimulate: bool = True) -> VerifyResult:
    """Re-check a certificate without trusting the generator.

    Checks, each reported separately: ``schema``, ``integrity`` (digest over the document),
    ``config`` (re-validated; fixed point of the resolution; input hash), ``model_audit`` (own
    derivation: ``dM/dt - 2C`` skew, positivity on the box), ``inertia`` (own Arb branch and bound
    proves ``mu_min <= lambda(M) <= mu_max`` over the box and for ``M0``; witnesses), ``witnesses``
    (every rho witness lies in the domain and re-evaluates, with the own dynamics, to the recorded
    lower bound), ``upper_bounds`` (recomputed from the partition with
    :func:`rctc.bound.verify_partition`; equal to the recorded ``upper``; no independent random
    sample exceeds them), ``tube`` (re-derived from the invariance argument and the inertia bounds),
    ``gains`` (k_given from the config, k_required = U, margins), ``decay`` (rates re-derived),
    ``simulation`` (summary consistency; the runs are repeated and must reproduce it) and
    ``verdict`` (re-derived).

    Parameters
    ----------
    cert : dict
        The certificate (parsed JSON).
    inertia_budget : float
        Seconds for each inertia re-proof.
    n_samples : int
        Independent random samples for the falsification check of the upper bounds.
    only : set of str, optional
        Run only these checks (default: all; the certificate is valid only if all were run).
    resimulate : bool
        Re-run the simulation validation (deterministic) and compare its summary.
    """
    from . import _independent as ind

    checks: list[dict] = []
    ctx: dict = {}

    def check(name: str, fn: Callable[[], str]) -> None:
        try:
            msg = fn()
            checks.append({"name": name, "passed": True, "message": msg})
        except _Fail as err:
            checks.append({"name": name, "passed": False, "message": str(err)})
        except (InputError, ValueError, KeyError, TypeError, IndexError, AttributeError,
                ArithmeticError) as err:
            checks.append({"name": name, "passed": False,
                           "message": f"could not be checked ({type(err).__name__}: {err})"})

    if not isinstance(cert, dict):
        return VerifyResult(False, [{"name": "schema", "passed": False, "message": "not a JSON object"}])

    def c_schema():
        errs = validate_schema(cert)
        _need(not errs, f"{len(errs)} schema violation(s): " + "; ".join(errs[:3]))
        _need(cert["schema_version"] == SCHEMA_VERSION,
              f"schema_version {cert['schema_version']!r} != {SCHEMA_VERSION!r}")
        return f"conforms to certificate.schema.json (schema_version {SCHEMA_VERSION})"

    def c_integrity():
        rec = cert["integrity"]["digest"]
        now = _digest(cert)
        _need(rec == now, f"digest {now} of the document != recorded {rec} (the file was edited)")
        return "digest matches"

    def c_config():
        cfg = config_from_dict(cert["config"])
        _need(cfg.resolved == cert["config"], "the recorded config is not a resolved config "
              "(it resolves to different values)")
        h = input_hash(cert["config"])
        _need(h == cert["input_hash"], f"input_hash {cert['input_hash']} != sha256 of the config {h}")
        ctx["cfg"] = cfg
        return f"config re-validated; input hash {h[:19]}... matches"

    def c_model_audit():
        n = len(cert["config"]["model"]["links"])
        _need(ind.skew_identity_holds(n), "own derivation: dM/dt - 2C is not skew-symmetric")
        cd = ind.chain_dynamics(n)
        _need(all(sp_zero(cd.M[i, j] - cd.M[j, i]) for i in range(n) for j in range(n)),
              "own derivation: M is not symmetric")
        unc = cert["config"]["uncertainty"]["absolute"]
        for i in range(1, n + 1):
            lo_m = unc.get(f"m{i}", [ind.full_theta(cert["config"], {})[f"m{i}"]])[0]
            th0 = ind.full_theta(cert["config"], {})
            lo_lc = th0[f"lc{i}"] if f"lc{i}" not in unc else unc[f"lc{i}"][0]
            if f"l{i}" in unc and cert["config"]["uncertainty"]["tie_com"] and f"lc{i}" not in unc:
                lo_lc = th0[f"lc{i}"] / th0[f"l{i}"] * unc[f"l{i}"][0]
            lo_I = th0[f"I{i}"] if f"I{i}" not in unc else unc[f"I{i}"][0]
            _need(lo_m > 0 and (lo_lc > 0 or lo_I > 0), f"link {i}: M can be singular in the box")
        st = cert["steps"]["model_audit"]["status"]
        chk = cert["model_audit"]["checks"]
        ok = bool(chk) and all(c["status"] in ("proved", "passed") for c in chk)
        _need((st == _PASS) == ok, f"steps.model_audit.status {st!r} inconsistent with its checks")
        return "own Lagrangian derivation: M symmetric, dM/dt - 2C skew (exact); M > 0 on the box"

    def c_inertia():
        lmi = cert["lmi"]
        st = cert["steps"]["inertia"]["status"]
        if lmi["inertia_true"] is None or lmi["inertia_nominal"] is None:
            _need(st != _PASS, "inertia step passed without inertia results")
            return "no inertia results (step not passed)"
        msgs = []
        for key, nominal_only in (("inertia_true", False), ("inertia_nominal", True)):
            r = lmi[key]
            res = ind.inertia_eigen_bounds(cert["config"], nominal_only=nominal_only,
                                           mu_lo_claim=r["mu_min"], mu_hi_claim=r["mu_max"],
                                           time_budget=inertia_budget)
            _need(not res["falsified_lo"], f"{key}.mu_min = {r['mu_min']!r} is above an attained "
                  f"eigenvalue ({res['sampled_min']!r})")
            _need(not res["falsified_hi"], f"{key}.mu_max = {r['mu_max']!r} is below an attained "
                  f"eigenvalue ({res['sampled_max']!r})")
            if r["status"] == "certified":
                _need(res["proved_lo"] and res["proved_hi"],
                      f"{key}: could not re-prove {r['mu_min']!r} <= lambda(M) <= {r['mu_max']!r} "
                      f"within {inertia_budget:g} s")
                _need(r["mu_min"] > 0, f"{key}: certified with mu_min <= 0")
            for wk, side in (("witness_min", 0), ("witness_max", -1)):
                w = r.get(wk) or {}
                if "q" in w and "theta" in w and "value" in w:
                    n = len(cert["config"]["model"]["links"])
                    cd = ind.chain_dynamics(n)
                    th = ind.full_theta(cert["config"], w["theta"])
                    M = np.array(cd.M_fn(*w["q"], *[th[nm] for nm in ind.names_for(n)]), float)
                    ev = np.linalg.eigvalsh(M)[side]
                    _need(_close(ev, w["value"], rtol=1e-9), f"{key}.{wk}: eigenvalue at the witness "
                          f"is {ev!r}, recorded {w['value']!r}")
            msgs.append(f"{key}: [{r['mu_min']:.6g}, {r['mu_max']:.6g}] re-proved ({res['cells']} cells)")
        ok = (lmi["inertia_true"]["status"] == "certified" and lmi["inertia_nominal"]["status"] == "certified"
              and lmi["inertia_true"]["mu_min"] > 0 and lmi["inertia_nominal"]["mu_min"] > 0)
        _need((st == _PASS) == ok, f"steps.inertia.status {st!r} inconsistent with the LMI statuses")
        return "; ".join(msgs)

    def c_decay():
        dec = cert["lmi"].get("decay")
        if dec is None:
            return "no decay rates recorded"
        lt, ln_ = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
        g = cert["config"]["gains"]
        kv, gam = g["kv"], g["kp"] / g["kv"]
        rate_V = 2.0 * kv * ln_["mu_min"] / lt["mu_max"]
        _need(_close(dec["rate_V"], rate_V, rtol=1e-12) and _close(dec["rate_S"], rate_V / 2, rtol=1e-12),
              f"rate_V {dec['rate_V']!r} != 2 kv mu_min(M0)/mu_max(M) = {rate_V!r}")
        eta = np.asarray(cert["k_given"]) - np.asarray(cert["k_required"], dtype=float)
        _need(_close(dec["eta"], eta, rtol=1e-12, atol=1e-12), "decay eta != k_given - k_required")
        e0 = np.asarray(cert["config"]["initial_error"]["e"], float)
        de0 = np.asarray(cert["config"]["initial_error"]["de"], float)
        S0 = float(np.linalg.norm(gam * e0 + de0))
        # reaching time of dW/dt <= -a W - b, W = sqrt(V) (independent re-statement of the bound)
        if S0 <= 0:
            T = 0.0
        elif not eta.min() > 0:
            T = None
        else:
            a, b = rate_V / 2, float(eta.min()) / math.sqrt(2 * lt["mu_max"])
            T = math.log1p(a * math.sqrt(lt["mu_max"] / 2) * S0 / b) / a
        _need(_close(dec["reaching_time"], T, rtol=1e-9), f"reaching_time {dec['reaching_time']!r} != {T!r}")
        _need(_close(dec["gamma"], gam, rtol=1e-12)
              and _close(dec["time_to_5_percent"], math.log(20) / gam, rtol=1e-12),
              "sliding rate inconsistent")
        ok = lt["status"] == "certified" and ln_["status"] == "certified" and bool(np.all(eta >= 0))
        _need((dec["status"] == "certified") == ok, f"decay status {dec['status']!r} inconsistent")
        return f"V rate {rate_V:.4g}/s, reaching time {T if T is None else f'{T:.4g}'} s re-derived"

    def _tube():
        t = cert.get("tube")
        _need(t is not None, "no tube")
        return t

    def _witness_value(w, joint=None):
        cfgd = cert["config"]
        n = len(cfgd["model"]["links"])
        th = w["theta"]
        unc = cfgd["uncertainty"]["absolute"]
        full = ind.full_theta(cfgd, {k: th[k] for k in unc})
        for k, v in th.items():
            _need(k in full, f"unknown parameter {k!r} in a witness")
            _need(_close(full[k], v, rtol=1e-9, atol=1e-12),
                  f"witness theta[{k}] = {v!r} is not the config's value/tie ({full[k]!r})")
        for k, (lo, hi) in unc.items():
            x = th[k]
            _need(lo - 1e-12 * abs(lo) <= x <= hi + 1e-12 * abs(hi),
                  f"witness {k} = {x!r} outside [{lo}, {hi}]")
        t0, t1 = cfgd["trajectory"]["t_range"]
        _need(t0 <= w["t"] <= t1, f"witness t = {w['t']!r} outside {[t0, t1]}")
        tube = _tube()
        e, de = np.asarray(w["e"], float), np.asarray(w["de"], float)
        _need(np.all(np.abs(e) <= np.asarray(tube["e_max"]))
              and np.all(np.abs(de) <= np.asarray(tube["de_max"])),
              "witness (e, de) outside the tube")
        d = np.asarray(cfgd["disturbance"]["bound"], float)
        tau = np.asarray(w["tau_d"], float)
        _need(np.all(np.abs(tau) <= d * (1 + 1e-12)), "witness |tau_d| exceeds the disturbance bound")
        f = ind.trajectory_functions(tuple(cfgd["trajectory"]["q_d"]))
        dq = np.array(f(float(w["t"]))[1], float) + de
        sig = np.asarray(w["sigma"], float)
        for i in range(n):
            if dq[i] != 0:
                _need(sig[i] == np.sign(dq[i]),
                      f"witness sigma[{i}] = {sig[i]} but sgn(dq_{i + 1}) = {np.sign(dq[i])}")
            else:
                _need(abs(sig[i]) <= 1, f"witness sigma[{i}] outside [-1, 1]")
        rho = ind.rho_at(cfgd, {k: th[k] for k in th}, w["t"], e, de, sig, tau)
        if "rho" in w:
            _need(_close(rho, w["rho"], rtol=1e-8, atol=1e-9),
                  f"witness rho {w['rho']} re-evaluates to {rho.tolist()}")
        return rho

    def c_witnesses():
        rho_d = cert.get("rho")
        if rho_d is None:
            _need(cert["steps"]["bound"]["status"] != _PASS, "bound step passed without rho bounds")
            return "no rho bounds (bound step not passed)"
        msgs = []
        lowers = []
        for i, jb in enumerate(rho_d["per_joint"]):
            rho = _witness_value(jb["witness"])
            val = abs(float(rho[i]))
            _need(_close(val, jb["lower"], rtol=1e-8, atol=1e-9),
                  f"joint {i + 1}: |rho_{i + 1}| at the witness is {val!r}, recorded lower {jb['lower']!r}")
            _need(jb["lower"] <= jb["upper"], f"joint {i + 1}: lower {jb['lower']!r} > upper {jb['upper']!r}")
            _need(_close(jb["gap"], (jb["upper"] - jb["lower"]) / jb["lower"], rtol=1e-9),
                  f"joint {i + 1}: gap {jb['gap']!r} != (U - L)/L")
            lowers.append(jb["lower"])
            msgs.append(f"|rho_{i + 1}| = {val:.6g}")
        inf = rho_d["inf_norm"]
        rho = _witness_value(inf["witness"])
        _need(any(_close(abs(r), inf["lower"], rtol=1e-8, atol=1e-9) for r in rho),
              f"inf_norm: lower {inf['lower']!r} is no |rho_i| at its witness ({np.abs(rho).tolist()})")
        _need(_close(inf["lower"], max(lowers), rtol=1e-12),
              "inf_norm.lower != max of the joints' lower bounds")
        _need(inf["lower"] <= inf["upper"], "inf_norm: lower > upper")
        two = rho_d["two_norm"]
        rho = _witness_value(two["witness"])
        _need(_close(float(np.linalg.norm(rho)), two["lower"], rtol=1e-8, atol=1e-9),
              f"two_norm: ||rho||_2 at the witness is {float(np.linalg.norm(rho))!r}, "
              f"recorded {two['lower']!r}")
        _need(two["lower"] <= two["upper"], "two_norm: lower > upper")
        return "witnesses in the domain and re-evaluated independently: " + ", ".join(msgs)

    def c_upper():
        rho_d = cert.get("rho")
        if rho_d is None:
            return "no rho bounds (bound step not passed)"
        _need("cfg" in ctx, "config invalid")
        try:
            from .bound import verify_partition
        except ImportError:
            raise _Fail("rctc.bound.verify_partition is not available: upper bounds not re-checked")
        ups, u2 = verify_partition(ctx["cfg"].problem, cert["partition"], two_norm=True)
        rec = [jb["upper"] for jb in rho_d["per_joint"]]
        _need(_close(ups, rec, rtol=1e-9), f"per-joint upper bounds recomputed from the partition "
              f"{np.asarray(ups).tolist()} != recorded {rec}")
        _need(_close(u2, rho_d["two_norm"]["upper"], rtol=1e-9),
              f"two_norm upper recomputed {u2!r} != recorded {rho_d['two_norm']['upper']!r}")
        _need(_close(rho_d["inf_norm"]["upper"], max(rec), rtol=1e-12), "inf_norm.upper != max_i U_i")
        _need(cert["partition"]["tube"] == cert["tube"],
              "the partition's tube differs from the certificate's tube")
        # independent falsification: random points of box x time x tube x sigma x tau_d
        cfgd = cert["config"]
        n = len(cfgd["model"]["links"])
        rng = np.random.default_rng(int(cert["input_hash"].split(":")[1][:8], 16))
        unc = cfgd["uncertainty"]["absolute"]
        tube = _tube()
        t0, t1 = cfgd["trajectory"]["t_range"]
        d = np.asarray(cfgd["disturbance"]["bound"], float)
        f = ind.trajectory_functions(tuple(cfgd["trajectory"]["q_d"]))
        N = int(n_samples)
        vals = {}
        for k, (lo, hi) in unc.items():
            u = rng.random(N)
            vals[k] = np.where(u < 0.25, lo, np.where(u < 0.5, hi, rng.uniform(lo, hi, N)))
        t = rng.uniform(t0, t1, N)
        e = rng.uniform(-1, 1, (N, n)) * np.asarray(tube["e_max"])
        de = rng.uniform(-1, 1, (N, n)) * np.asarray(tube["de_max"])
        dq = np.array([f(x)[1] for x in t], float) + de
        sig = np.where(dq != 0, np.sign(dq), rng.uniform(-1, 1, (N, n)))
        r0 = ind.rho_batch(cfgd, vals, t, e, de, sig, np.zeros((N, n)))
        # cross-check the batched evaluation against the scalar one at a few points
        for j in range(0, N, max(1, N // 5)):
            one = ind.rho_at(cfgd, {k: float(v[j]) for k, v in vals.items()}, t[j], e[j], de[j],
                             sig[j], np.zeros(n))
            _need(_close(one, r0[j], rtol=1e-9, atol=1e-9), "batched and scalar rho disagree")
        worst = np.max(np.abs(r0), axis=0) + d
        _need(np.all(worst <= np.asarray(rec) * (1 + 1e-12)),
              f"an independent sample exceeds the upper bound: {worst.tolist()} > {rec}")
        return (f"upper bounds recomputed from the partition with arb: {np.asarray(ups).tolist()}; "
                f"{n_samples} independent samples stay below (max {worst.tolist()})")

    def c_tube():
        if cert.get("tube") is None:
            return "no tube (bound step not passed)"
        cfgd = cert["config"]
        t = cert["tube"]
        gam = cfgd["gains"]["kp"] / cfgd["gains"]["kv"]
        e0 = np.asarray(cfgd["initial_error"]["e"], float)
        de0 = np.asarray(cfgd["initial_error"]["de"], float)
        _need(_close(t["e0"], e0, rtol=0) and _close(t["de0"], de0, rtol=0), "tube initial set != config")
        S0 = float(np.linalg.norm(gam * e0 + de0))
        _need(_close(t["S0"], S0, rtol=1e-12), f"tube S0 {t['S0']!r} != ||gamma e0 + de0|| = {S0!r}")
        ratio = 1.0
        if S0 > 0:
            lt = cert["lmi"]["inertia_true"]
            _need(lt is not None and lt["status"] == "certified",
                  "non-zero initial set without certified inertia bounds")
            _need(t["mu_min"] is not None and t["mu_min"] <= lt["mu_min"] * (1 + 1e-15)
                  and t["mu_max"] >= lt["mu_max"] * (1 - 1e-15),
                  "tube uses inertia bounds tighter than the certified ones")
            ratio = math.sqrt(t["mu_max"] / t["mu_min"])
        eps, floor = float(t["inflation"]), float(t["floor"])
        _need(eps >= 0 and floor > 0, "tube inflation/floor not positive")
        s = max((1 + eps) * ratio * S0, floor)
        E = (1 + eps) * np.maximum(e0, s / gam)
        dE = s + gam * E
        _need(t["S_max"] >= s * (1 - 1e-12), f"tube S_max {t['S_max']!r} < {s!r}")
        _need(np.all(np.asarray(t["e_max"]) >= E * (1 - 1e-12))
              and np.all(np.asarray(t["de_max"]) >= dE * (1 - 1e-12)),
              "the tube does not contain the invariant set of the argument")
        _need(np.all(np.asarray(t["e_max"]) > e0) and np.all(np.asarray(t["de_max"]) > de0),
              "initial set not strictly inside the tube")
        kr = cert["k_required"]
        inv = all(a >= b for a, b in zip(cert["k_given"], kr))
        _need(bool(t["invariant"]) == inv, f"tube.invariant = {t['invariant']} but k_given >= U is {inv}")
        return f"tube re-derived (||S|| <= {s:.3g}); invariant = {inv}"

    def c_gains():
        cfgd = cert["config"]
        n = len(cfgd["model"]["links"])
        k = cfgd["gains"]["k"]
        kv = [float(x) for x in k] if isinstance(k, list) else [float(k)] * n
        _need(cert["k_given"] == kv, f"k_given {cert['k_given']} != config gains.k {kv}")
        if cert.get("rho") is None:
            return "k_given matches the config (no k_required)"
        ups = [jb["upper"] for jb in cert["rho"]["per_joint"]]
        _need(_close(cert["k_required"], ups, rtol=0),
              f"k_required {cert['k_required']} != per-joint upper bounds {ups}")
        _need(_close(cert["k_scalar_required"], max(ups), rtol=0), "k_scalar_required != max_i U_i")
        kg, kr = np.asarray(kv), np.asarray(ups)
        m = cert["margins"]
        _need(_close(m["absolute"], kg - kr, rtol=1e-12) and _close(m["relative"], (kg - kr) / kr, rtol=1e-12)
              and m["satisfied"] == [bool(a >= b) for a, b in zip(kg, kr)],
              "margins inconsistent with k_given and k_required")
        return "k_given from the config; k_required = U per joint; margins consistent"

    def c_simulation():
        s = cert["simulation"]
        st = cert["steps"]["simulation"]["status"]
        _need(st == s["status"], "simulation status differs between steps and simulation sections")
        if st in ("skipped", "not_run"):
            return f"simulation {st}"
        sm = s["summary"]
        ok = sm["diverged"] == 0 and sm["sliding_lost"] == 0 and sm["rho_above_bound"] == 0
        _need((st == _PASS) == ok, "simulation status inconsistent with its summary counts")
        if cert.get("k_required") and sm.get("max_rho_over_upper") is not None:
            ratio = max(a / b for a, b in zip(sm["max_abs_rho"], cert["k_required"]))
            _need(_close(ratio, sm["max_rho_over_upper"], rtol=1e-9),
                  "max_rho_over_upper inconsistent with max_abs_rho and k_required")
            tol = s["settings"]["rho_tolerance"]
            m_in = sm.get("max_rho_over_upper_in_tube")
            _need((sm["rho_above_bound"] == 0) == (m_in is None or m_in <= 1 + tol),
                  "rho_above_bound inconsistent with max_rho_over_upper_in_tube")
            _need(m_in is None or m_in <= sm["max_rho_over_upper"] * (1 + 1e-12),
                  "max_rho_over_upper_in_tube exceeds max_rho_over_upper")
        for c in s["cases"]:
            _need(all(a <= b * (1 + 1e-12) for a, b in zip(c["max_abs_e"], sm["max_abs_e"])),
                  "a case exceeds the summary's max |e|")
        if not resimulate:
            return f"summary consistent ({sm['cases']} runs)"
        # re-run the validation from the recorded config, witnesses, bound and inertia numbers
        _need("cfg" in ctx, "config invalid")
        again = _resimulate(cert, ctx["cfg"])
        _need(again["status"] == st, f"re-run simulation status {again['status']!r} != recorded {st!r}")
        for key, val in sm.items():
            _need(_close(_plain(again["summary"][key]), val, rtol=1e-9, atol=1e-12),
                  f"re-run simulation summary.{key} = {_plain(again['summary'][key])} != recorded {val}")
        mk, mk2 = s.get("minimal_k"), _plain(again.get("minimal_k"))
        _need((mk is None) == (mk2 is None), "minimal_k present in only one of recorded / re-run")
        if mk is not None:
            _need(_close(mk["k_star"], cert["k_required"], rtol=0), "minimal_k.k_star != k_required")
            _need(_close(mk["conservatism"], mk["k_star_scalar"] / mk["k_emp"]),
                  "minimal_k.conservatism != k_star_scalar / k_emp")
            for key in ("k_star", "k_star_scalar", "worst_S_ratio_at_k_star", "k_emp", "k_fail",
                        "k_manifold", "conservatism", "conservatism_manifold", "n_cases", "dt"):
                _need(_close(mk2[key], mk[key]), f"re-run minimal_k.{key} = {mk2[key]} != recorded {mk[key]}")
            _need(mk2["status"] == mk["status"]
                  and mk2["sliding_kept_at_k_star"] == mk["sliding_kept_at_k_star"],
                  f"re-run minimal_k.status = {mk2['status']!r} != recorded {mk['status']!r}")
        return (f"summary consistent and reproduced by re-running the {sm['cases']} runs"
                + ("" if mk is None else f"; k* validation and k_emp = {mk['k_emp']:.6g} reproduced"))

    def c_verdict():
        bstep = cert["steps"]["bound"]["status"]
        if cert.get("bound") is not None:
            _need((bstep == _PASS) == (cert["bound"]["status"] == "certified"),
                  "steps.bound.status inconsistent with bound.status")
        reasons = []
        for sname in STEPS:
            st = cert["steps"][sname]["status"]
            if not (st == _PASS or (sname == "simulation" and st == "skipped")):
                reasons.append(sname)
        kr = cert.get("k_required") or []
        if len(kr) != len(cert["k_given"]) or any(b is None or not a >= b
                                                  for a, b in zip(cert["k_given"], kr)):
            reasons.append("k")
        if cert.get("tube") is None or not cert["tube"]["invariant"]:
            reasons.append("tube")
        expect = "certified" if not reasons else "not_certified"
        _need(cert["verdict"] == expect, f"verdict {cert['verdict']!r} but the evidence gives {expect!r} "
              f"({', '.join(reasons) or 'all conditions hold'})")
        _need((not cert["reasons"]) == (expect == "certified"), "reasons inconsistent with the verdict")
        return f"verdict {expect!r} re-derived" + (f" (fails: {', '.join(reasons)})" if reasons else "")

    for name, fn in (("schema", c_schema), ("integrity", c_integrity), ("config", c_config),
                     ("model_audit", c_model_audit), ("inertia", c_inertia), ("decay", c_decay),
                     ("witnesses", c_witnesses), ("upper_bounds", c_upper), ("tube", c_tube),
                     ("gains", c_gains), ("simulation", c_simulation), ("verdict", c_verdict)):
        if only is None or name in only or (name == "config" and {"upper_bounds", "simulation"} & only):
            check(name, fn)
    return VerifyResult(all(c["passed"] for c in checks) and only is None, checks)


def sp_zero(expr) -> bool:
    import sympy as sp
    return sp.expand(expr) == 0


# ----------------------------------------------------------------------------------------------
# Reports
# ----------------------------------------------------------------------------------------------
def _fmt(x, nd=6) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_fmt(v, nd) for v in x) + "]"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, (int, float)):
        return f"{x:.{nd}g}"
    return str(x)


def _plots(cert: dict) -> dict[str, bytes]:
    """PNG plots (name -> bytes): rho vs bounds, tracking errors, torques, S, the gap."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out: dict[str, bytes] = {}
    n = len(cert["config"]["model"]["links"])
    rho = cert.get("rho")
    kg = cert["k_given"]
    tr = (cert.get("simulation") or {}).get("traces")

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
        plt.close(fig)
        out[name] = buf.getvalue()

    if tr:
        t = np.asarray(tr["t"])
        fig, axes = plt.subplots(n, 1, figsize=(7.5, 2.6 * n), sharex=True, squeeze=False)
        for i in range(n):
            ax = axes[i, 0]
            for b, lab in enumerate(tr["labels"]):
                ax.plot(t, np.asarray(tr["rho"][b])[:, i], lw=0.9, label=f"rho_{i + 1} ({lab})")
            if rho is not None:
                U, L = rho["per_joint"][i]["upper"], rho["per_joint"][i]["lower"]
                for sgn in (1, -1):
                    ax.axhline(sgn * U, color="r", ls="--", lw=1,
                               label="±U (certified)" if sgn > 0 else None)
                    ax.axhline(sgn * L, color="orange", ls=":", lw=1,
                               label="±L (witness)" if sgn > 0 else None)
            ax.axhline(kg[i], color="g", lw=1, label="k_given")
            ax.axhline(-kg[i], color="g", lw=1)
            ax.set_ylabel(f"rho_{i + 1} [N m]")
            ax.legend(fontsize=6, loc="upper right")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle("mismatch rho along the worst-case runs, against its bounds")
        fig.tight_layout()
        save(fig, "rho.png")
        for key, ylabel, title, fname in (("e", "e_{i} [rad]", "tracking errors e = q - q_d", "errors.png"),
                                          ("tau", "tau_{i} [N m]", "joint torques", "torques.png"),
                                          ("S", "S_{i} [rad/s]", "sliding variable S = gamma e + de",
                                           "sliding.png")):
            fig, axes = plt.subplots(n, 1, figsize=(7.5, 2.2 * n), sharex=True, squeeze=False)
            for i in range(n):
                ax = axes[i, 0]
                for b, lab in enumerate(tr["labels"]):
                    ax.plot(t, np.asarray(tr[key][b])[:, i], lw=0.9, label=lab)
                ax.set_ylabel(ylabel.format(i=i + 1))
                ax.legend(fontsize=6, loc="upper right")
            axes[-1, 0].set_xlabel("t [s]")
            fig.suptitle(title)
            fig.tight_layout()
            save(fig, fname)
    if rho is not None:
        # |rho_i(t)| along the desired trajectory (e = de = 0) at each joint's witness parameters,
        # with the worst disturbance sign: the sup over t of these curves is what U_i bounds
        from . import _independent as ind
        cfgd = cert["config"]
        t0, t1 = cfgd["trajectory"]["t_range"]
        tt = np.linspace(t0, t1, 400)
        f = ind.trajectory_functions(tuple(cfgd["trajectory"]["q_d"]))
        dqd = np.array([f(x)[1] for x in tt], float)
        d_b = np.asarray(cfgd["disturbance"]["bound"], float)
        fig, axes = plt.subplots(n, 1, figsize=(7.5, 2.4 * n), sharex=True, squeeze=False)
        for i in range(n):
            ax = axes[i, 0]
            w = rho["per_joint"][i]["witness"]
            vals = {k: np.full(len(tt), w["theta"][k]) for k in cfgd["uncertainty"]["absolute"]}
            ew = np.broadcast_to(np.asarray(w["e"], float), (len(tt), n))
            dew = np.broadcast_to(np.asarray(w["de"], float), (len(tt), n))
            r0 = ind.rho_batch(cfgd, vals, tt, ew, dew, np.sign(dqd + dew), np.zeros((len(tt), n)))
            ax.plot(tt, np.abs(r0[:, i]) + d_b[i], lw=1,
                    label=f"|rho_{i + 1}(t)| at the witness theta, e, de")
            ax.axhline(rho["per_joint"][i]["upper"], color="r", ls="--", lw=1, label="U (certified)")
            ax.axhline(rho["per_joint"][i]["lower"], color="orange", ls=":", lw=1, label="L (witness)")
            ax.axhline(kg[i], color="g", lw=1, label="k_given")
            ax.set_ylabel(f"|rho_{i + 1}| [N m]")
            ax.legend(fontsize=6, loc="lower right", framealpha=0.6)
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle("|rho| over the time range at each witness, against its bounds")
        fig.tight_layout()
        save(fig, "rho_trajectory.png")
        labels = [f"|rho_{i + 1}|" for i in range(n)] + ["||rho||_inf", "||rho||_2"]
        entries = rho["per_joint"] + [rho["inf_norm"], rho["two_norm"]]
        U = [e["upper"] for e in entries]
        L = [e["lower"] for e in entries]
        x = np.arange(len(labels))
        fig, ax = plt.subplots(figsize=(7.5, 3.4))
        ax.bar(x - 0.2, L, 0.4, label="L (witnessed lower bound)", color="orange")
        ax.bar(x + 0.2, U, 0.4, label="U (rigorous upper bound)", color="tab:red")
        for i in range(n):
            ax.plot([i - 0.45, i + 0.45], [kg[i]] * 2, color="g", lw=2, label="k_given" if i == 0 else None)
        for xi, e in zip(x, entries):
            ax.text(xi, e["upper"], f"gap {100 * e['gap']:.2g} %", ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, labels)
        ax.set_ylabel("N m")
        ax.set_title("sup of the mismatch: bracket [L, U] and the given gain")
        ax.legend(fontsize=7)
        fig.tight_layout()
        save(fig, "gap.png")
    return out


def _report_sections(cert: dict) -> list[tuple[str, str]]:
    """(title, markdown body) sections shared by the Markdown and the HTML report."""
    cfgd = cert["config"]
    n = len(cfgd["model"]["links"])
    secs = []
    v = cert["verdict"]
    head = [f"**Verdict: {v.upper().replace('_', ' ')}** for the corrected robust CTC law "
            f"`{cert['law']['formula']}`; condition: {cert['law']['condition']}.", ""]
    if cert["reasons"]:
        head += ["Reasons:", ""] + [f"- {r}" for r in cert["reasons"]]
    else:
        head += ["Every step passed and k_i >= k_i* on every joint."]
    head += ["", f"- config: `{cfgd['name']}` — {cfgd.get('description') or ''}",
             f"- input hash: `{cert['input_hash']}`", f"- rctc {cert['rctc_version']}, "
             f"schema {cert['schema_version']}, generated {cert['timestamp']}",
             f"- re-check with `rctc verify certificate.json`"]
    secs.append(("Summary", "\n".join(head)))
    rows = ["| step | status | message |", "|---|---|---|"]
    for s in STEPS:
        st = cert["steps"][s]
        rows.append(f"| {s} | {st['status']} | {_cell(st['message'])} |")
    secs.append(("Steps", "\n".join(rows)))
    if cert.get("rho") is not None:
        rho = cert["rho"]
        rows = ["| quantity | lower L (witness) | upper U (certified) | gap (U-L)/L | k_given | "
                "k_required | margin |",
                "|---|---|---|---|---|---|---|"]
        for i, jb in enumerate(rho["per_joint"]):
            rows.append(f"| sup abs(rho_{i + 1}) | {_fmt(jb['lower'])} | {_fmt(jb['upper'])} | "
                        f"{100 * jb['gap']:.3g} % | {_fmt(cert['k_given'][i])} | "
                        f"{_fmt(cert['k_required'][i])} | {_fmt(cert['margins']['absolute'][i])} |")
        for nm in ("inf_norm", "two_norm"):
            jb = rho[nm]
            rows.append(f"| sup {nm} | {_fmt(jb['lower'])} | {_fmt(jb['upper'])} | "
                        f"{100 * jb['gap']:.3g} % | | | |")
        w = rho["per_joint"][0]["witness"]
        rows += ["", f"Witness of joint 1 (re-evaluable): t = {_fmt(w['t'])} s, e = {_fmt(w['e'])}, "
                 f"de = {_fmt(w['de'])}, sigma = {_fmt(w['sigma'])}, tau_d = {_fmt(w['tau_d'])}, "
                 "theta = " + ", ".join(f"{k} = {_fmt(x)}" for k, x in w["theta"].items())]
        t = cert["tube"]
        rows += ["", f"Tube: |e_i| <= {_fmt(t['e_max'])} rad, |de_i| <= {_fmt(t['de_max'])} rad/s, "
                 f"||S|| <= {_fmt(t['S_max'])}; initial set |e(0)| <= {_fmt(t['e0'])}, "
                 f"|de(0)| <= {_fmt(t['de0'])}; "
                 f"invariant: {_fmt(t['invariant'])} — {t['reason']}"]
        secs.append(("Mismatch bound and required gain", "\n".join(rows)))
    lmi = cert["lmi"]
    rows = ["| matrix | status | mu_min | mu_max | gap_min | message |", "|---|---|---|---|---|---|"]
    for key in ("inertia_true", "inertia_nominal"):
        r = lmi.get(key)
        if r:
            rows.append(f"| {key} | {r['status']} | {_fmt(r['mu_min'])} | {_fmt(r['mu_max'])} | "
                        f"{_fmt((r.get('margins') or {}).get('gap_min'))} | "
                        f"{_cell(r['message'])} |")
    dec = lmi.get("decay")
    if dec:
        rows += ["", f"Decay ({dec['status']}): {dec['message']}"]
    secs.append(("Inertia bounds and decay (LMI, re-verified)", "\n".join(rows)))
    sim = cert["simulation"]
    if sim.get("summary"):
        sm = sim["summary"]
        st = sim["settings"]
        rows = [f"{sm['cases']} runs, t_final = {st['t_final']} s, dt = {st['dt']} s, "
                f"disturbance: {st['disturbance']}, "
                f"s_tol = {_fmt(st['s_tol'])}.", "",
                f"- diverged: {sm['diverged']}; sliding lost: {sm['sliding_lost']}; "
                f"rho above bound: {sm['rho_above_bound']}",
                f"- max |e| = {_fmt(sm['max_abs_e'])} rad, "
                f"max |S| (second half) = {_fmt(sm['max_abs_S_tail'])}",
                f"- max |rho| along the runs = {_fmt(sm['max_abs_rho'])} N m "
                f"(ratio to U: {_fmt(sm['max_rho_over_upper'])}); peak torque = {_fmt(sm['peak_tau'])} N m"]
        mk = sim.get("minimal_k")
        if mk:
            rows += ["", f"**Minimal certified gain in simulation** ({mk['status']}): with k = k* = "
                     f"{_fmt(mk['k_star'])}: {mk['message']}. On all {mk['n_cases']} worst cases (dt = {mk['dt']:g} s, {mk['disturbance']}). "
                     f"Empirically needed scalar k: k_emp = {_fmt(mk['k_emp'])} (fails at {_fmt(mk['k_fail'])}); "
                     f"on-surface threshold k_manifold = {_fmt(mk['k_manifold'])}. "
                     f"**Conservatism** k*/k_emp = {_fmt(mk['conservatism'])}, "
                     f"k*/k_manifold = {_fmt(mk['conservatism_manifold'])} "
                     "(k_emp rises towards k_manifold as dt -> 0; simulation is evidence, not proof)."]
        secs.append(("Simulation validation", "\n".join(rows)))
    else:
        secs.append(("Simulation validation", cert["steps"]["simulation"]["message"]))
    return secs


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


def render_report(cert: Certificate | dict, out_dir: str | Path, *, _write: bool = True) -> dict:
    """Self-contained HTML report (plots embedded as base64 PNG) and a Markdown report with plots.

    Writes ``report.html``, ``report.md`` and ``plots/*.png`` into ``out_dir`` (atomically per
    file).  Returns ``{relative file name: content}``.
    """
    d = cert.data if isinstance(cert, Certificate) else cert
    raw = _plots(d)
    plots = {k: raw[k] for k in _PLOT_CAPTIONS if k in raw}
    secs = _report_sections(d)
    title = f"rctc certificate: {d['config']['name']} — {d['verdict'].replace('_', ' ')}"
    md = [f"# {title}", ""]
    for t_, body in secs:
        md += [f"## {t_}", "", body, ""]
    if plots:
        md += ["## Plots", ""]
        for name in plots:
            cap = _PLOT_CAPTIONS.get(name, name)
            md += [f"![{cap}](plots/{name})", "", f"*{cap}*", ""]
    md_text = "\n".join(md)

    def md_to_html(body: str) -> str:
        out, table, lst = [], [], False
        for line in body.split("\n") + [""]:
            if line.startswith("|"):
                cells = [_inline(c.strip().replace("\\|", "|"))
                         for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]
                if not all(set(c) <= set("-") for c in cells):
                    table.append(cells)
                continue
            if table:
                out.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in table[0]) + "</tr>"
                           + "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>"
                                     for r in table[1:])
                           + "</table>")
                table = []
            if line.startswith("- "):
                if not lst:
                    out.append("<ul>")
                    lst = True
                out.append(f"<li>{_inline(line[2:])}</li>")
                continue
            if lst:
                out.append("</ul>")
                lst = False
            if line.strip():
                out.append(f"<p>{_inline(line)}</p>")
        return "\n".join(out)

    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:.2em .5em;"
             "font-size:.9em}code{background:#f3f3f3}.certified{color:#070}"
             ".not_certified{color:#a00}</style>",
             f"</head><body><h1 class='{d['verdict']}'>{html.escape(title)}</h1>"]
    for t_, body in secs:
        parts.append(f"<h2>{html.escape(t_)}</h2>\n{md_to_html(body)}")
    if plots:
        parts.append("<h2>Plots</h2>")
        for name, png in plots.items():
            cap = html.escape(_PLOT_CAPTIONS.get(name, name))
            parts.append(f"<figure><img alt='{cap}' src='data:image/png;base64,"
                         f"{base64.b64encode(png).decode('ascii')}'/><figcaption>{cap}</figcaption></figure>")
    parts.append("</body></html>\n")
    files: dict = {"report.md": md_text, "report.html": "\n".join(parts)}
    for name, png in plots.items():
        files[f"plots/{name}"] = png
    if _write:
        out = Path(out_dir)
        for name, content in files.items():
            _atomic_write(out / name, content)
    return files


def _cell(s: str) -> str:
    """Escape a Markdown table cell (pipes)."""
    return s.replace("|", "\\|")


def _inline(s: str) -> str:
    s = html.escape(s)
    s = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", s)
    s = re.sub(r"`(.+?)`", r"<code>\1</code>", s)
    return s


# ----------------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------------
def add_certify_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc certify``."""
    parser.add_argument("config", nargs="?", default=None, metavar="CONFIG",
                        help="TOML config or the name of a shipped example "
                             "(paper, light-payload, heavy-payload); default: the paper's setup")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the certificate JSON to FILE ('-' for stdout)")
    parser.add_argument("--out", dest="out_dir", default=None, metavar="DIR",
                        help="write certificate.json, report.html, report.md and plots/ into DIR")
    parser.add_argument("--quiet", action="store_true", help="no progress display and no summary")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value before validation (TOML syntax; repeatable), "
                             "e.g. --set gains.k=440.0 --set 'gains.k=[440.0, 81.0]'")
    parser.epilog = ("exit codes: 0 certified, 1 not certified, 2 bad input (one line on stderr naming "
                     "the field; nothing written), 3 numerical failure")


def run_certify(args) -> int:
    """``rctc certify``: exit 0 certified, 1 not certified (2 bad input, 3 numerical failure)."""
    ov = list(getattr(args, "overrides", None) or [])
    cfg = paper_config(overrides=ov) if args.config is None else load_config(args.config, overrides=ov)
    quiet = bool(getattr(args, "quiet", False))
    progress = _TTYProgress() if (not quiet and sys.stderr.isatty()) else None
    for opt, path in (("--json", args.json_path), ("--out", args.out_dir)):
        if path and path != "-":
            parent = Path(path).resolve().parent if opt == "--json" else Path(path).resolve()
            while not parent.exists():
                parent = parent.parent
            if not os.access(parent, os.W_OK):
                raise InputError(opt, "a path in a writable directory", path)
    cert = certify(cfg, progress=progress)
    # outputs only at the end, each atomically
    try:
        if args.json_path == "-":
            sys.stdout.write(cert.to_json())
        elif args.json_path:
            cert.write(args.json_path)
        if args.out_dir:
            write_outputs(cert, args.out_dir)
    except OSError as err:
        raise InputError("--json/--out", "a writable output path",
                         f"{err.filename} ({err.strerror})") from None
    if not quiet and args.json_path != "-":
        lines = cert.summary_lines()
        written = [p for p in (args.json_path, args.out_dir) if p]
        if written:
            lines.append(f"  wrote: {', '.join(written)}")
        print("\n".join(lines))
    return 0 if cert.certified else 1


def add_verify_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc verify``."""
    parser.add_argument("certificate", metavar="CERT.json", help="certificate written by rctc certify")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the check results as JSON ('-' for stdout)")
    parser.add_argument("--quiet", action="store_true", help="print only failures")
    parser.add_argument("--inertia-budget", type=float, default=30.0, metavar="SECONDS",
                        help="time for each independent re-proof of the inertia bounds (default 30; "
                             "chains of 3+ links may need more)")
    parser.epilog = "exit codes: 0 valid, 1 invalid (the failed checks are listed), 2 unreadable file"


def run_verify(args) -> int:
    """``rctc verify``: exit 0 valid, 1 invalid (listing what failed)."""
    d = load_certificate(args.certificate)
    budget = getattr(args, "inertia_budget", 30.0)
    if not (isinstance(budget, (int, float)) and math.isfinite(budget) and budget > 0):
        raise InputError("--inertia-budget", "a positive number of seconds", budget)
    res = verify_certificate(d, inertia_budget=float(budget))
    if args.json_path == "-":
        sys.stdout.write(_dumps(res.to_dict()))
    elif args.json_path:
        _atomic_write(Path(args.json_path), _dumps(res.to_dict()))
    if args.json_path != "-":
        verdict = d.get("verdict", "?")
        print(f"rctc verify: {args.certificate}: {res.status.upper()} "
              f"(certificate verdict: {verdict})")
        for c in res.checks:
            if not args.quiet or not c["passed"]:
                print(f"  [{'ok' if c['passed'] else 'FAIL'}] {c['name']}: {c['message']}")
    return 0 if res.valid else 1


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc report``."""
    parser.add_argument("certificate", metavar="CERT.json", help="certificate written by rctc certify")
    parser.add_argument("--out", dest="out_dir", required=True, metavar="DIR",
                        help="directory for report.html, report.md and plots/")


def run_report(args) -> int:
    """``rctc report``: render the reports; exit 0 (2 on a bad certificate file)."""
    d = load_certificate(args.certificate)
    errs = validate_schema(d)
    if errs:
        raise InputError("certificate", "a certificate conforming to certificate.schema.json",
                         args.certificate, errs[0])
    files = render_report(d, args.out_dir)
    print(f"rctc report: wrote {', '.join(sorted(k for k in files if not k.startswith('plots/')))} "
          f"and {sum(k.startswith('plots/') for k in files)} plots to {args.out_dir}")
    return 0
