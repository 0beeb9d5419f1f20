"""Robustness certificates: ``certify`` (generate), ``verify_certificate`` (independent check),
``render_report`` (HTML + Markdown), and the ``rctc certify | verify | report`` commands.

Pipeline of :func:`certify` (each step a frozen result of the previous one; DESIGN.md):

1. **model audit** -- properties of the derived model the proof uses: ``M`` symmetric positive
   definite (eq. 18), ``dM/dt - 2C`` skew-symmetric (eq. 20) -- symbolic proofs and seeded
   numeric checks (:mod:`rctc.model.properties`), and ``M > 0`` on the whole box (positive masses);
2. **inertia / LMI** -- certified ``mu_min I <= M(q, theta) <= mu_max I`` over the box and for the
   nominal ``M0`` (:func:`rctc.lmi.inertia_bounds`, re-verified in ball arithmetic);
3. **bound** -- rigorous upper bound and witnessed lower bound of ``sup |rho_i|`` per joint over
   box x time x the invariant error tube, the certified ``k_i*`` (:func:`rctc.bound.bound_mismatch`);
4. **simulation validation** -- closed-loop runs of the corrected law at the worst cases (the bound's
   witnesses and the box vertices, :func:`rctc.sim.simulate`): no divergence, sliding kept,
   ``|rho|`` along the runs within the certified bound;
5. **certificate** -- a JSON document (schema ``rctc/certificate/schema/certificate.schema.json``) with the
   resolved config and its hash, the verdict and reasons, every number above, and the partition
   that lets :func:`verify_certificate` re-check the upper bounds.

Verdict (three outcomes, :func:`_verdict`; ``rctc certify`` exit code in brackets):

* ``"certified"`` (0): every step passed (the simulation may be disabled) and
  ``k_i(given) >= U_i`` for every joint (the componentwise condition of the corrected Lyapunov
  argument, DESIGN.md; ``U_i`` is the rigorous upper bound of ``sup |rho_i|``);
* ``"not_certified"`` (1): the condition *provably* fails -- some ``k_i < L_i`` (``L_i`` is an
  attained ``|rho_i|`` at a re-evaluable witness), or the tube is not invariant although
  ``k >= U``, or a step failed or could not run (a missing module is never a pass);
* ``"inconclusive"`` (4): nothing fails but ``L_i <= k_i < U_i`` on some joint: the bound's work
  budget (``bound.work_budget``, box evaluations -- never seconds) ran out inside the gap.

Hints suggest gains only from proven facts (``k_i >= U_i`` when ``k_i < L_i``) and a larger work
budget when inconclusive.  Bad input is exit 2, a numerical failure (NaN/inf anywhere, the outer
``bound.time_limit`` abort) exit 3.

:func:`verify_certificate` treats the file as untrusted data: nothing in it is evaluated as code
(trajectory strings go through :func:`rctc.expr.parse_expression`), and verification stops at the
first structural failure (schema, checksum, config, text) so that nothing downstream parses or
evaluates an unvalidated config.  It then re-derives the verdict, re-proves the inertia eigenvalue
bounds by its own branch and bound in Arb (a cell budget), re-evaluates every witness with its
own Lagrangian (:mod:`rctc.certificate.independent`), re-evaluates the recorded partition twice -- with the
generator's enclosures (:func:`rctc.bound.verify_partition`) and with the verifier's own model
(:func:`rctc.certificate.independent.partition_upper_bounds`) -- and checks it against independent random
samples, re-derives the tube, the decay rates and the margins, and re-runs the (deterministic)
simulation validation, comparing it case by case.  Every message and reason in the certificate is
regenerated from the recorded numbers; informational text it cannot re-check (solver notes,
messages of the bound engine and the LMI module) lives under ``unverified`` and is never read.
It trusts python-flint's outward rounding, LAPACK eigenvalues with a safety margin, SymPy's
differentiation and the schema.  The SHA-256 ``integrity.digest`` is a checksum anyone can
recompute (it detects edits, it is not a signature): the mathematics must catch a forgery.

``rctc report`` runs the cheap checks first (:func:`report_checks`: schema, checksum, config,
messages, verdict recomputed from the recorded numbers; no re-proofs, no simulation).  A
certificate that fails them is still rendered, with a red "INVALID CERTIFICATE -- <first
failure>" banner at the top of both reports, its content shown as escaped text and no plots; the
failure goes to stderr and the exit code is 1.

Certificates record the versions of the libraries the result depends on (``libraries``, inside
the checksum, outside the input hash); ``verify`` prints a warning line on a mismatch.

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
import functools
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

from rctc import __version__
from rctc.budgets import DEFAULT_INERTIA_CELLS, DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET
from rctc.problem.config import (ResolvedConfig, canonical_json, config_from_dict, input_hash, load_config,
                     paper_config, problem_to_dict)
from rctc.errors import InputError, NumericalError

__all__ = [
    "SCHEMA_VERSION", "VERDICTS", "EXIT_CODES", "Certificate", "VerifyResult", "certify",
    "verify_certificate", "report_checks", "render_report", "load_certificate",
    "certificate_schema", "validate_schema", "library_versions", "add_certify_arguments",
    "run_certify", "add_verify_arguments", "run_verify", "add_report_arguments", "run_report",
]

SCHEMA_VERSION = "2.0"
_MAX_BYTES = 3_000_000
STEPS = ("model_audit", "inertia", "bound", "simulation")
_PASS = "passed"
#: the three outcomes of a certificate, and the exit code of ``rctc certify`` for each
VERDICTS = ("certified", "not_certified", "inconclusive")
EXIT_CODES = {"certified": 0, "not_certified": 1, "inconclusive": 4}
#: the law and condition every certificate is about (constants; the schema pins them)
LAW = {"name": "robust_ctc_corrected",
       "formula": "tau = M0(q)(ddq_d - kp e - kv de) + C0 dq + F0 + G0 - k sign(S), "
                  "S = gamma e + de, gamma = kp/kv",
       "condition": "k_i >= sup |rho_i| for every joint (componentwise)"}
INTEGRITY_COVERS = ("canonical JSON of the certificate without timestamp and integrity (a checksum "
                    "anyone can recompute, not a signature)")
#: the libraries a result depends on (versions recorded in the certificate; verify warns on a change)
LIBRARIES = ("python-flint", "sympy", "numpy", "casadi", "cvxpy", "clarabel", "rctc")
#: the cheap checks of verify (no re-proofs, no simulation): what ``rctc report`` runs first
CHEAP_CHECKS = ("schema", "integrity", "config", "text", "verdict")
#: checks whose failure stops verification (nothing later parses or evaluates the config)
_STRUCTURAL = ("schema", "integrity", "config", "text")


def library_versions() -> dict:
    """Installed versions of :data:`LIBRARIES` (``importlib.metadata``; None if not installed)."""
    from importlib import metadata
    out = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = __version__ if name == "rctc" else None
    return out


def _num(x, nd: int = 6) -> str:
    """A number for messages: ``15``, ``27.7515``, ``1e+300``."""
    if x is None:
        return "n/a"
    return f"{float(x):.{nd}g}"


def _nums(xs, nd: int = 6) -> str:
    """A list of numbers for messages: ``[15, 15]``."""
    return "[" + ", ".join(_num(x, nd) for x in xs) + "]"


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
        The certificate (see ``rctc/certificate/schema/certificate.schema.json``).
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
        """Console summary; hints only from proven facts (see :func:`_hint`)."""
        d = self.data
        name = d["config"].get("name", "config")
        lines = [f"rctc certify: {name}: {d['verdict'].upper().replace('_', ' ')}"]
        kr, kg = d.get("k_required"), d.get("k_given")
        lowers = [jb["lower"] for jb in d["rho"]["per_joint"]] if d.get("rho") else [None] * len(kg)
        for i, (a, b) in enumerate(zip(kg, kr or [None] * len(kg))):
            lines.append(f"  joint {i + 1}: k_given = {_num(a)}, k_required = {_num(b)} "
                         f"(witnessed |rho_{i + 1}| >= {_num(lowers[i])})")
        for s in STEPS:
            st = d["steps"][s]
            lines.append(f"  {s}: {st['status']} - {st['message']}")
        for r in d["reasons"]:
            lines.append(f"  reason: {r}")
        hint = _hint(d)
        if hint:
            lines.append(f"  hint: {hint}")
        out = []
        for ln in lines:              # no line repeats the line above it
            if not out or out[-1] != ln:
                out.append(ln)
        return out


def _round_up(x: float) -> float:
    """``x`` rounded up to 4 significant digits (never below ``x``)."""
    if not x > 0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(x)) - 3)
    y = math.ceil(x / scale * (1 + 1e-12)) * scale
    y = float(f"{y:.6g}")
    while y < x:                      # decimal rounding of the printed value must not go below x
        y = float(f"{y + scale:.6g}")
    return y


def _hint(d: dict) -> str | None:
    """A suggestion that follows from proven facts only.

    ``not_certified`` because some ``k_i`` is below the witnessed ``L_i`` (the condition provably
    fails): ``k_i >= U_i`` is certified sufficient on this tube (U is rigorous and the tube does
    not depend on k), so the hint suggests ``max(k_i, U_i rounded up)``.  ``inconclusive`` (the
    budget ran out with ``L_i <= k_i < U_i``): a 10x larger work budget, never a gain.
    """
    kr, kg = d.get("k_required") or [], d.get("k_given") or []
    if d["verdict"] == "inconclusive":
        wb = (d.get("config", {}).get("bound") or {}).get("work_budget", DEFAULT_WORK_BUDGET)
        return ("the bound's search stopped within its work budget with L_i <= k_i < U_i on some "
                f"joint (undecided, not a failure of the gains); try --set bound.work_budget={10 * int(wb)}")
    if d["verdict"] != "not_certified" or not d.get("rho") or len(kr) != len(kg) \
            or any(x is None for x in kr):
        return None
    lowers = [jb["lower"] for jb in d["rho"]["per_joint"]]
    if not any(a < lo for a, lo in zip(kg, lowers)):
        return None
    # the hint is about the bound; a simulation failing at k < L is expected, not an obstacle
    others = [s for s in ("model_audit", "inertia") if d["steps"][s]["status"] != _PASS]
    if others:
        return None
    up = [max(float(a), _round_up(b)) for a, b in zip(kg, kr)]
    return ("k_i >= U_i (the rigorous upper bound) is sufficient on this tube; try "
            f"--set 'gains.k={_nums(up, 12)}'")


def certificate_schema() -> dict:
    """The shipped JSON Schema (draft 2020-12) of certificates."""
    text = resources.files("rctc.certificate").joinpath("schema", "certificate.schema.json").read_text("utf-8")
    return json.loads(text)


def _dotted(path) -> str:
    """``("rho", "per_joint", 0, "upper")`` -> ``rho.per_joint[0].upper``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "<root>"


def validate_schema(cert: dict) -> list[str]:
    """Schema violations of a certificate dict (empty list: valid); each names the field
    (``rho.per_joint[0].upper: ...``)."""
    import jsonschema
    v = jsonschema.Draft202012Validator(certificate_schema())
    errs = sorted(v.iter_errors(cert), key=lambda e: [str(x) for x in e.absolute_path])
    out = []
    for e in errs:
        msg = e.message if len(e.message) <= 200 else e.message[:200] + "..."
        out.append(f"{_dotted(e.absolute_path)}: {msg}")
    return out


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


_AUDIT_CHECKS = (("mass_matrix_spd", "symbolic"), ("skew_symmetry", "symbolic"),
                 ("mass_matrix_spd", "numeric"), ("skew_symmetry", "numeric"),
                 ("mass_matrix_spd_on_box", "symbolic"))


def _audit_message(checks: list) -> str:
    """The model-audit step message, a function of the recorded checks' names and statuses."""
    if not checks:
        return "rctc.model.properties is not available: model properties not audited"
    failed = [f"{c['name']} ({c['method']})" for c in checks if c["status"] not in ("proved", "passed")]
    if not failed:
        return ("M symmetric positive definite and dM/dt - 2C skew-symmetric (proved symbolically, "
                "checked at seeded samples)")
    return f"failed: {', '.join(failed)}"


def _step_model_audit(problem) -> tuple[dict, dict]:
    """(step, unverified notes).  The checks' messages and numbers are informational: verify
    re-proves the properties with its own derivation, so they go to ``unverified``."""
    from rctc.model import properties as P
    m = problem.manipulator
    results = [P.prove_mass_matrix_spd(m), P.prove_skew_symmetry(m),
               P.check_mass_matrix_spd(m, box=problem.box, n_samples=200, rng=0),
               P.check_skew_symmetry(m, n_samples=200, rng=0)]
    full = [_plain(r.to_dict()) for r in results]
    # positivity over the whole box: every m_i > 0 and (lc_i > 0 or I_i > 0) at the box's lower ends
    box = problem.box
    names = box.names
    lo_full = box.full(box.lo)
    bad = [i for i in range(1, m.n + 1)
           if not (lo_full[names.index(f"m{i}")] > 0 and (lo_full[names.index(f"lc{i}")] > 0
                                                        or lo_full[names.index(f"I{i}")] > 0))]
    full.append({"name": "mass_matrix_spd_on_box", "status": "proved" if not bad else "failed",
                 "method": "symbolic",
                 "message": ("every box point has m_i > 0 and lc_i > 0 or I_i > 0, so the "
                             "energy form dq^T M dq is positive definite on the whole box")
                 if not bad else f"links {bad} can have zero mass or zero lc and I in the box"})
    checks = [{"name": c["name"], "method": c["method"], "status": c["status"]} for c in full]
    notes = [{k: v for k, v in c.items() if k not in ("name", "method", "status", "residual")}
             for c in full]
    ok = all(c["status"] in ("proved", "passed") for c in checks)
    return _step(_PASS if ok else "failed", _audit_message(checks), checks=checks), {"checks": notes}


_INERTIA_KEEP = ("status", "mu_min", "mu_max", "nominal_only", "witness_min", "witness_max")


def _inertia_message(true: dict | None, nom: dict | None) -> str:
    """The inertia step message, a function of the recorded inertia results."""
    if true is None or nom is None:
        return "rctc.lmi.core is not available: inertia bounds not certified"
    if _inertia_ok(true, nom):
        return (f"mu_min(M) = {_num(true['mu_min'])}, mu_max(M) = {_num(true['mu_max'])} over the "
                f"box; mu_min(M0) = {_num(nom['mu_min'])}, mu_max(M0) = {_num(nom['mu_max'])}")
    return (f"not certified: true M {true['status']} (mu_min = {_num(true['mu_min'])}), nominal M0 "
            f"{nom['status']} (mu_min = {_num(nom['mu_min'])}); see unverified.lmi for the solver's notes")


def _inertia_ok(true: dict, nom: dict) -> bool:
    return (true["status"] == "certified" and nom["status"] == "certified"
            and true["mu_min"] is not None and nom["mu_min"] is not None
            and true["mu_min"] > 0 and nom["mu_min"] > 0)


def _step_inertia(problem) -> tuple[dict, Any, Any]:
    from rctc.lmi.core import inertia_bounds
    true = inertia_bounds(problem.manipulator, problem.box)
    nom = inertia_bounds(problem.manipulator, problem.box, nominal_only=True)
    for r, what in ((true, "true M"), (nom, "nominal M0")):
        for nm in ("mu_min", "mu_max"):
            v = getattr(r, nm)
            if v is None or not math.isfinite(float(v)):
                raise NumericalError(f"inertia bounds of the {what}: {nm} = {v!r} is not finite")
    td, nd = _plain(true.to_dict()), _plain(nom.to_dict())
    ok = _inertia_ok(td, nd)
    return _step(_PASS if ok else "failed", _inertia_message(td, nd)), true, nom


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


def _step_bound(problem, settings: dict, inertia) -> tuple[dict, Any]:
    from rctc.bound.engine import bound_mismatch
    # only certified inertia bounds may enter the tube (else the bound engine derives its own)
    inert = None if inertia is None or inertia.status != "certified" else \
        (float(inertia.mu_min), float(inertia.mu_max))
    res = bound_mismatch(problem, rel_gap=settings["rel_gap"],
                         work_budget=int(settings.get("work_budget", DEFAULT_WORK_BUDGET)),
                         time_limit=float(settings.get("time_limit", DEFAULT_TIME_LIMIT)),
                         inertia=inert, rng=np.random.default_rng(settings["seed"]))
    if res.status not in VERDICTS:
        raise NumericalError(f"bound: unknown status {res.status!r}")
    vals = [j.upper for j in res.per_joint] + [j.lower for j in res.per_joint] \
        + [res.two_norm.upper, res.two_norm.lower, res.inf_norm.upper, res.inf_norm.lower]
    if not all(v is not None and math.isfinite(float(v)) for v in vals):
        raise NumericalError(f"bound: a non-finite bound {vals!r} (numerical failure, not a verdict)")
    return _step(_BOUND_STEP[res.status], ""), res


def _vertex_sample(box, max_vertices: int, seed: int) -> tuple[np.ndarray, int | None]:
    """Box vertices for the simulation (:func:`rctc.sim.validation.vertex_cases`): all of them when
    ``2^n_unc <= max_vertices``, else a deterministic sample (seeded; ``2^n_unc`` is never
    enumerated).  Returns ``(vertices, total)`` with ``total = 2^n_unc`` if sampled, else None."""
    from rctc.sim.validation import vertex_cases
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


def _disturbance_desc(kind: str, d) -> str:
    """Description of the simulated disturbance (a function of the config)."""
    d = [float(x) for x in d]
    if kind == "none" or not any(x > 0 for x in d):
        return "none"
    if kind == "worst_case":
        return f"worst case: tau_d,i = d_i sign(rho0_i), d = {_nums(d)}"
    return f"d_i sin(t), d = {_nums(d)}"


def _disturbance(problem, kind: str):
    from rctc.sim.closed_loop import Disturbance
    d = np.asarray(problem.disturbance_bound, dtype=float)
    desc = _disturbance_desc(kind, d)
    if desc == "none":
        return None, desc
    if kind == "worst_case":
        return Disturbance.worst_case(d), desc
    return Disturbance.function(lambda t: np.sin(np.asarray(t, float))[..., None] * d, desc), desc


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


def _step_simulation(problem, sim: dict, bound_res, inertia) -> tuple[dict, dict]:
    """(simulation section incl. status and message, unverified notes)."""
    if not sim["enabled"]:
        return {"status": "skipped", "message": _SIM_SKIPPED}, {}
    from rctc.sim.closed_loop import default_s_tolerance, simulate
    thetas, labels, v_total = _case_thetas(problem, bound_res, sim)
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
    # simulate on the validated time range: from t_range[0] for simulation.t_final seconds
    t_start = float(problem.trajectory.t_range[0])
    t_final = t_start + float(sim["t_final"])
    cu = sim["control_update"]
    res = simulate(problem, None, th_all, t_final=t_final, dt=sim["dt"], disturbance=dist,
                   e0=E0, de0=DE0, record=False, s_tol=s_tol, control_update=cu, t0=t_start)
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
        in_tube = (ok_run & np.all(np.asarray(res.max_abs_e) <= bound_res.tube.e_max, axis=1)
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
                cases.append({"index": b, "label": labels_all[b], "status": str(res.status[b]),
                              "max_abs_e": res.max_abs_e[b], "max_abs_de": res.max_abs_de[b],
                              "max_abs_S": res.max_abs_S[b], "max_abs_S_tail": res.max_abs_S_tail[b],
                              "max_abs_rho": res.max_abs_rho[b], "iae": res.iae[b],
                              "peak_tau": res.peak_tau[b], "reaching_time": res.reaching_time[b],
                              "sliding_kept": bool(kept[b]), "in_tube": bool(in_tube[b]),
                              "rho_over_upper": None if rho_ratio is None else rho_ratio[b]})
    # traces of the worst cases for the report (witnesses, or the first cases)
    n_tr = min(len(th_all), (n + 1) if bound_res is not None else 1)
    rec_every = max(1, int(round(float(sim["t_final"]) / sim["dt"] / 400)))
    tr = simulate(problem, None, th_all[:n_tr], t_final=t_final, dt=sim["dt"], disturbance=dist,
                  e0=E0[:n_tr], de0=DE0[:n_tr], record=True, record_every=rec_every, s_tol=s_tol,
                  control_update=cu, t0=t_start)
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
    kinds = sorted(set(lab.split(" ")[0] for lab in labels))
    section = _plain({
        "settings": {"t_final": float(sim["t_final"]), "dt": sim["dt"], "disturbance": dist_desc, "s_tol": s_tol,
                     "rho_tolerance": tol, "control_update": res.control_update},
        "summary": summary, "cases": cases, "traces": traces, "minimal_k": minimal_k,
        "case_kinds": kinds,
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
    from rctc.sim.validation import validate_minimal_k
    dt = min(float(sim["dt"]), MINIMAL_K_DT)
    return validate_minimal_k(problem, bound_res, dt=dt, max_vertices=int(sim["max_vertices"]),
                              seed=int(sim["seed"])).to_dict()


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
    from rctc.problem.core import Problem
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

    audit, audit_notes = run(1, "model_audit", lambda: _step_model_audit(problem))
    inertia_step, inertia_true, inertia_nom = run(2, "inertia", lambda: _step_inertia(problem))
    bound_step, bres = run(3, "bound", lambda: _step_bound(problem, resolved["bound"], inertia_true))
    sim_section, sim_notes = run(4, "simulation", lambda: _step_simulation(
        problem, resolved["simulation"], bres, inertia_true))
    n = problem.n
    k_given = problem.gains.k_vector(n)
    unverified: dict = {
        "description": ("informational text and numbers that rctc verify does NOT re-check (solver "
                        "notes, messages of the bound engine and the LMI module, numbers of the "
                        "seeded model checks); never evidence"),
        "model_audit": audit_notes, "simulation": sim_notes}
    data: dict = {
        "schema_version": SCHEMA_VERSION,
        "rctc_version": __version__,
        "libraries": library_versions(),
        "timestamp": _timestamp(),
        "input_hash": input_hash(resolved),
        "config": resolved,
        "law": dict(LAW),
        "k_given": k_given,
    }
    data["steps"] = {"model_audit": {"status": audit["status"], "message": audit["message"]},
                     "inertia": inertia_step, "bound": {"status": bound_step["status"], "message": ""},
                     "simulation": {"status": sim_section["status"], "message": sim_section["message"]}}
    data["model_audit"] = {"checks": audit.get("checks", [])}
    lmi_notes = {}
    lmi = {}
    for key, r in (("inertia_true", inertia_true), ("inertia_nominal", inertia_nom)):
        if r is None:
            lmi[key] = None
            continue
        rd = _plain(r.to_dict())
        lmi[key] = {k: rd[k] for k in _INERTIA_KEEP if k in rd}
        lmi_notes[key] = {k: v for k, v in rd.items() if k not in _INERTIA_KEEP}
    dec = _decay(problem, bres, inertia_true, inertia_nom)
    if dec is not None:
        dec = _plain(dec)
        lmi_notes["decay"] = {k: v for k, v in dec.items() if k not in _DECAY_KEEP}
        dec = {k: dec[k] for k in _DECAY_KEEP if k in dec}
    lmi["decay"] = dec
    data["lmi"] = lmi
    unverified["lmi"] = lmi_notes
    if bres is not None:
        bd = _plain(bres.to_dict(include_partition=True))
        data["rho"] = bd["rho"]
        data["k_required"] = bd["k_required"]
        data["k_scalar_required"] = bd["k_scalar_required"]
        unverified["tube_reason"] = bd["tube"].pop("reason", "")
        data["tube"] = bd["tube"]
        part = bd["partition"]
        if isinstance(part, dict) and isinstance(part.get("tube"), dict):
            part["tube"].pop("reason", None)
        data["partition"] = part
        data["bound"] = {"status": bd["status"], "rel_gap_target": resolved["bound"]["rel_gap"],
                         "work_budget": int(resolved["bound"].get("work_budget", DEFAULT_WORK_BUDGET))}
        unverified["bound"] = {"message": bd["message"], "reasons": bd["reasons"],
                               "stats": bd.get("stats", {})}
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
    data["simulation"] = {k: v for k, v in sim_section.items() if k != "message"}
    data = _plain(data)
    data["steps"]["bound"]["message"] = _bound_message(data)
    data["verdict"], data["reasons"] = _verdict(data)
    data["unverified"] = _plain(unverified)
    if len(canonical_json(data)) > _MAX_BYTES:   # keep the file well under 5 MB: traces go first
        data["simulation"].pop("traces", None)
        data["unverified"]["simulation"]["note"] = "traces dropped to keep the certificate small"
    data["integrity"] = {"algorithm": "sha256", "digest": _digest(data), "covers": INTEGRITY_COVERS}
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
    from rctc.lmi.core import decay_rates
    return decay_rates(problem, rho_bound=bres, inertia_true=inertia_true,
                       inertia_nominal=inertia_nom).to_dict()


_DECAY_KEEP = ("status", "rate_V", "rate_S", "eta", "reaching_time", "gamma", "time_constant_e",
               "time_to_5_percent", "S0", "mu_max_true", "mu_min_true", "mu_min_nominal", "margins")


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
    for i, (k, U) in enumerate(zip(kg, kr)):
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
        proven.append(f"{s} step {st} (see steps.{s}.message)")
    reasons = proven + undecided
    verdict = "not_certified" if proven else ("inconclusive" if undecided else "certified")
    return verdict, reasons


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
    def _no_constants(name):
        raise ValueError(f"non-finite number {name} (a certificate holds finite numbers only)")

    try:
        d = json.loads(text, parse_constant=_no_constants)
    except ValueError as err:   # JSONDecodeError is a ValueError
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
        True iff every check passed (and all checks were run).
    checks : list of dict
        ``{"name", "passed", "message", "run"}`` per check, in order.  After a structural failure
        (schema, integrity, config, text) the later checks are listed with ``run = False`` and the
        message ``"not run: <first failure>"``.
    warnings : list of str
        Not failures: e.g. library versions that differ from the recorded ones.
    """

    valid: bool
    checks: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def status(self) -> str:
        return "valid" if self.valid else "invalid"

    @property
    def failures(self) -> list[dict]:
        return [c for c in self.checks if not c["passed"]]

    @property
    def first_failure(self) -> dict | None:
        f = [c for c in self.checks if not c["passed"] and c.get("run", True)]
        return f[0] if f else None

    @property
    def message(self) -> str:
        if self.valid:
            return f"valid: all {len(self.checks)} checks passed"
        return "invalid: " + "; ".join(f"{c['name']}: {c['message']}" for c in self.failures
                                       if c.get("run", True))

    def to_dict(self) -> dict:
        return {"status": self.status, "valid": self.valid, "checks": list(self.checks),
                "warnings": list(self.warnings)}


class _Fail(Exception):
    pass


def _close(a, b, rtol=1e-9, atol=1e-12) -> bool:
    if a is None or b is None:
        return a is None and b is None
    try:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return False
    if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return False
    tol = atol + rtol * np.maximum(np.abs(a), np.abs(b))
    return bool(np.all(np.abs(a - b) <= tol))


def _need(cond: bool, msg: str) -> None:
    if not cond:
        raise _Fail(msg)


def _short(x, n: int = 60) -> str:
    r = repr(x)
    return r if len(r) <= n else r[:n] + "..."


def _first_diff(rec, new, path: str, rtol: float = 1e-9, atol: float = 1e-12) -> str | None:
    """The first field (dotted path) where ``rec`` and ``new`` differ (numbers: relative
    tolerance ``rtol``; lists must have equal lengths; dicts equal keys), else None."""
    if isinstance(new, bool) or isinstance(rec, bool):
        return None if rec is new or (type(rec) is type(new) and rec == new) else \
            f"{path}: recorded {_short(rec)}, recomputed {_short(new)}"
    if isinstance(new, (int, float)) and isinstance(rec, (int, float)):
        return None if _close(rec, new, rtol=rtol, atol=atol) else \
            f"{path}: recorded {_short(rec)}, recomputed {_short(new)}"
    if isinstance(new, dict) and isinstance(rec, dict):
        if set(new) != set(rec):
            extra = sorted(set(rec) - set(new)) + sorted(set(new) - set(rec))
            return f"{path}.{extra[0]}: present in only one of recorded / recomputed"
        for k in sorted(new):
            r = _first_diff(rec[k], new[k], f"{path}.{k}", rtol, atol)
            if r:
                return r
        return None
    if isinstance(new, list) and isinstance(rec, list):
        if len(new) != len(rec):
            return f"{path}: {len(rec)} entries recorded, {len(new)} recomputed"
        for i, (a, b) in enumerate(zip(rec, new)):
            r = _first_diff(a, b, f"{path}[{i}]", rtol, atol)
            if r:
                return r
        return None
    return None if rec == new else f"{path}: recorded {_short(rec)}, recomputed {_short(new)}"


@functools.lru_cache(maxsize=32)
def _traj_funcs(q_d: tuple):
    """``t -> (q_d, dq_d, ddq_d)`` from the config's strings via the safe parser
    (:func:`rctc.expr.parse_expression`; nothing in a certificate is evaluated as code)."""
    import sympy as sp
    from rctc.expr import T, parse_expression
    ex = [parse_expression(s, field=f"config.trajectory.q_d[{i}]") for i, s in enumerate(q_d)]
    d1 = [sp.diff(e, T) for e in ex]
    d2 = [sp.diff(e, T, 2) for e in ex]
    return sp.lambdify(T, [ex, d1, d2], "math")


def _bres_from_cert(cert: dict):
    """The recorded bound result as the attribute view the simulation validation reads."""
    from types import SimpleNamespace as NS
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
    from types import SimpleNamespace as NS
    lt = cert["lmi"]["inertia_true"]
    inertia = None if lt is None else NS(mu_min=lt["mu_min"], mu_max=lt["mu_max"])
    section, _notes = _step_simulation(cfg.problem, cfg.resolved["simulation"], _bres_from_cert(cert),
                                       inertia)
    return section


def _non_finite(x, path=()) -> str | None:
    """Dotted path of the first NaN/inf number in a JSON document, else None."""
    if isinstance(x, float) and not math.isfinite(x):
        return _dotted(path)
    if isinstance(x, dict):
        for k, v in x.items():
            r = _non_finite(v, path + (k,))
            if r:
                return r
    elif isinstance(x, list):
        for i, v in enumerate(x):
            r = _non_finite(v, path + (i,))
            if r:
                return r
    return None


def _shapes(cert: dict, n: int) -> None:
    """Every per-joint array has exactly n entries (NumPy broadcasting would hide a short one)."""
    def need_len(path: str, x, m: int = n):
        _need(isinstance(x, list) and len(x) == m,
              f"{path}: expected {m} entries, got {len(x) if isinstance(x, list) else _short(x)}")

    need_len("k_given", cert["k_given"])
    need_len("k_required", cert["k_required"])
    if cert.get("margins") is not None:
        for k in ("absolute", "relative", "satisfied"):
            need_len(f"margins.{k}", cert["margins"][k])
    rho = cert.get("rho")
    if rho is not None:
        need_len("rho.per_joint", rho["per_joint"])
        entries = [(f"rho.per_joint[{i}]", jb) for i, jb in enumerate(rho["per_joint"])] \
            + [("rho.inf_norm", rho["inf_norm"]), ("rho.two_norm", rho["two_norm"])]
        for p, jb in entries:
            w = jb["witness"]
            for k in ("e", "de", "sigma", "tau_d"):
                need_len(f"{p}.witness.{k}", w[k])
            if "rho" in w:
                need_len(f"{p}.witness.rho", w["rho"])
    t = cert.get("tube")
    if t is not None:
        for k in ("e_max", "de_max", "e0", "de0"):
            need_len(f"tube.{k}", t[k])
    dec = (cert.get("lmi") or {}).get("decay")
    if dec is not None and "eta" in dec:
        need_len("lmi.decay.eta", dec["eta"])
    sim = cert.get("simulation") or {}
    if sim.get("summary"):
        for k in ("max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail", "max_abs_rho",
                  "peak_tau", "max_iae"):
            need_len(f"simulation.summary.{k}", sim["summary"][k])
        for i, c in enumerate(sim.get("cases", [])):
            for k in ("max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail", "max_abs_rho",
                      "iae", "peak_tau"):
                need_len(f"simulation.cases[{i}].{k}", c[k])
        need_len("simulation.settings.s_tol", sim["settings"]["s_tol"])


def verify_certificate(cert: dict, *, inertia_cells: int = DEFAULT_INERTIA_CELLS,
                       n_samples: int = 20000, only: set | None = None,
                       resimulate: bool = True) -> VerifyResult:
    """Re-check a certificate.

    What is recomputed: the certificate is untrusted data (nothing in it is evaluated as code;
    expressions go through :func:`rctc.expr.parse_expression`).  Checks, in order:

    structural (a failure stops verification; the later checks are "not run"):
    ``schema`` (certificate.schema.json), ``integrity`` (the SHA-256 checksum over the document;
    anyone can recompute it, so it only detects accidental edits), ``config`` (re-validated,
    fixed point of the resolution, input hash), ``text`` (every message and reason regenerated
    from the recorded numbers; settings equal to the config's; every per-joint array has n
    entries);

    then ``verdict`` (re-derived from the recorded numbers: certified / not_certified /
    inconclusive), ``model_audit`` (own Lagrangian: ``dM/dt - 2C`` skew, ``M`` symmetric,
    positivity on the box), ``inertia`` (own Arb branch and bound proves
    ``mu_min <= lambda(M) <= mu_max`` within ``inertia_cells`` cells; the recorded witnesses
    re-evaluate and lie within the bounds), ``decay`` (every recorded rate re-derived),
    ``witnesses`` (in the domain, re-evaluated with the own dynamics to the recorded lower bounds;
    gaps re-computed), ``upper_bounds`` (the recorded partition re-evaluated twice: by
    :func:`rctc.bound.verify_partition` -- the generator's enclosures -- and by
    :func:`rctc.certificate.independent.partition_upper_bounds`, the verifier's own model; independent random
    samples stay below), ``tube`` (re-derived), ``gains`` and ``simulation`` (re-run: the whole
    section, case by case, must be reproduced).

    What is trusted: python-flint's outward rounding, NumPy/LAPACK for the sampled eigenvalues
    (with a safety margin), the schema, and SymPy's differentiation of the parsed trajectory.
    The ``unverified`` object is never read.

    Parameters
    ----------
    cert : dict
        The certificate (parsed JSON).
    inertia_cells : int
        Cells (work units, not seconds) of each inertia re-proof.
    n_samples : int
        Independent random samples for the falsification check of the upper bounds.
    only : set of str, optional
        Run only these checks (plus the structural ones; the result is then never "valid").
    resimulate : bool
        Re-run the simulation validation (deterministic) and compare it.
    """
    checks: list[dict] = []
    warnings: list[str] = []
    ctx: dict = {}

    def check(name: str, fn: Callable[[], str]) -> None:
        try:
            msg = fn()
            checks.append({"name": name, "passed": True, "message": msg, "run": True})
        except _Fail as err:
            checks.append({"name": name, "passed": False, "message": str(err), "run": True})
        except Exception as err:  # noqa: BLE001 - a document that breaks a check fails it
            checks.append({"name": name, "passed": False, "run": True,
                           "message": f"could not be checked ({type(err).__name__}: {err})"})

    if not isinstance(cert, dict):
        return VerifyResult(False, [{"name": "schema", "passed": False, "message": "not a JSON object",
                                     "run": True}])

    def cfgd() -> dict:
        return cert["config"]

    def nlinks() -> int:
        return len(cert["config"]["model"]["links"])

    def c_schema():
        bad = _non_finite(cert)
        _need(bad is None, f"{bad}: not a finite number (NaN/inf is a numerical failure, never data "
              "of a certificate)")
        errs = validate_schema(cert)
        _need(not errs, f"{errs[0] if errs else ''}" + (f" (and {len(errs) - 1} more schema "
                                                          "violations)" if len(errs) > 1 else ""))
        return f"conforms to certificate.schema.json (schema_version {SCHEMA_VERSION})"

    def c_integrity():
        rec = cert["integrity"]["digest"]
        now = _digest(cert)
        _need(rec == now, f"integrity.digest: the checksum of the document is {now}, recorded "
              f"{rec} (the file was edited)")
        rec_lib = cert.get("libraries") or {}
        for k, v in library_versions().items():
            if rec_lib.get(k) != v:
                warnings.append(f"library version differs: {k} {rec_lib.get(k)} recorded, {v} installed")
        return "checksum matches (detects edits; anyone can recompute it: not a signature)"

    def c_config():
        try:
            cfg = config_from_dict(cert["config"])
        except InputError as err:
            raise _Fail(f"config: {str(err).splitlines()[0]}") from None
        d = _first_diff(cert["config"], cfg.resolved, "config", rtol=0, atol=0)
        _need(d is None, f"the recorded config is not a resolved config: {d}")
        h = input_hash(cert["config"])
        _need(h == cert["input_hash"], f"input_hash: {cert['input_hash']} != sha256 of the config "
              f"{h} (the config was edited after certification)")
        ctx["cfg"] = cfg
        return f"config re-validated; input hash {h[:19]}... matches"

    def c_text():
        n = nlinks()
        _shapes(cert, n)
        c = cfgd()
        st = cert["steps"]
        audit_checks = cert["model_audit"]["checks"]
        sim = cert["simulation"]
        # statuses that mirror each other
        exp_audit = _PASS if audit_checks and all(x["status"] in ("proved", "passed")
                                                  for x in audit_checks) else None
        if st["model_audit"]["status"] != "not_run":
            _need(st["model_audit"]["status"] == (exp_audit or "failed"),
                  f"steps.model_audit.status {st['model_audit']['status']!r} inconsistent with "
                  "model_audit.checks")
        b = cert.get("bound")
        if b is None:
            _need(st["bound"]["status"] == "not_run" and cert.get("rho") is None,
                  "steps.bound.status: bound results missing but the step ran")
        else:
            _need(st["bound"]["status"] == _BOUND_STEP[b["status"]],
                  f"steps.bound.status {st['bound']['status']!r} inconsistent with bound.status "
                  f"{b['status']!r}")
            _need(b["rel_gap_target"] == c["bound"]["rel_gap"],
                  f"bound.rel_gap_target {b['rel_gap_target']!r} != config bound.rel_gap")
            wb = c["bound"].get("work_budget", DEFAULT_WORK_BUDGET)
            _need(b["work_budget"] == wb, f"bound.work_budget {b['work_budget']!r} != config "
                  f"bound.work_budget {wb!r}")
        lt, ln_ = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
        if lt is None or ln_ is None:
            _need(st["inertia"]["status"] == "not_run", "steps.inertia.status: no inertia results")
        else:
            _need(st["inertia"]["status"] == (_PASS if _inertia_ok(lt, ln_) else "failed"),
                  f"steps.inertia.status {st['inertia']['status']!r} inconsistent with the LMI statuses")
            _need(lt.get("nominal_only") in (None, False) and ln_.get("nominal_only") in (None, True),
                  "lmi.inertia_*.nominal_only: swapped")
        _need(st["simulation"]["status"] == sim["status"],
              "steps.simulation.status: differs from simulation.status")
        cs = c["simulation"]
        if sim["status"] in ("skipped", "not_run"):
            _need(set(sim) == {"status"}, f"simulation.{sorted(set(sim) - {'status'})[0] if set(sim) - {'status'} else ''}: "
                  "recorded although the simulation was not run")
            _need((sim["status"] == "skipped") == (not cs["enabled"]),
                  "simulation.status: 'skipped' iff simulation.enabled = false in the config")
        else:
            _need(cs["enabled"], "simulation.status: simulated although disabled in the config")
            se = sim["settings"]
            _need(isinstance(se["dt"], (int, float)) and se["dt"] > 0 and se["dt"] == cs["dt"],
                  f"simulation.settings.dt {se['dt']!r} is not the config's dt {cs['dt']!r}")
            _need(se["t_final"] == float(cs["t_final"]), f"simulation.settings.t_final "
                  f"{se['t_final']!r} != config {cs['t_final']!r}")
            _need(se["control_update"] == cs["control_update"], "simulation.settings.control_update "
                  "!= config simulation.control_update")
            _need(se["rho_tolerance"] == cs["rho_tolerance"],
                  "simulation.settings.rho_tolerance != config simulation.rho_tolerance")
            _need(se["disturbance"] == _disturbance_desc(cs["disturbance"], c["disturbance"]["bound"]),
                  f"simulation.settings.disturbance {_short(se['disturbance'])} is not the config's "
                  "disturbance")
            _need(all(isinstance(x, (int, float)) and x > 0 for x in se["s_tol"]),
                  "simulation.settings.s_tol: not positive")
            _need(sim["status"] == (_PASS if _sim_passed(sim) else "failed"),
                  "simulation.status inconsistent with its summary counts")
        # messages: regenerated from the recorded numbers
        if st["model_audit"]["status"] != "not_run":
            got = [(x["name"], x["method"]) for x in audit_checks]
            _need(got == list(_AUDIT_CHECKS), f"model_audit.checks: {got} are not the audit's checks "
                  f"{list(_AUDIT_CHECKS)}")
        else:
            _need(not audit_checks, "model_audit.checks: present although the audit was not run")
        exp = {"model_audit": _audit_message(audit_checks),
               "inertia": _inertia_message(cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]),
               "bound": _bound_message(cert)}
        if sim["status"] == "skipped":
            exp["simulation"] = _SIM_SKIPPED
        elif sim["status"] == "not_run":
            exp["simulation"] = _SIM_NOT_RUN
        else:
            exp["simulation"] = _sim_message(sim, None if cert.get("bound") is None
                                             else cert["bound"]["status"])
        quotes = {"model_audit": "model_audit.checks", "inertia": "lmi.inertia_*.mu_min/mu_max",
                  "bound": "k_given, k_required, rho.per_joint[*].lower, bound.status",
                  "simulation": "simulation.summary/settings/minimal_k"}
        for s in STEPS:
            _need(st[s]["message"] == exp[s], f"steps.{s}.message: recorded "
                  f"{_short(st[s]['message'])} is not the message of the recorded numbers "
                  f"{_short(exp[s])} (the message or a number it quotes was edited: {quotes[s]})")
        _, reasons = _verdict(cert)
        for i in range(max(len(reasons), len(cert["reasons"]))):
            a = cert["reasons"][i] if i < len(cert["reasons"]) else None
            b = reasons[i] if i < len(reasons) else None
            _need(a == b, f"reasons[{i}]: recorded {_short(a)}, regenerated from the numbers {_short(b)}")
        return "messages and reasons regenerated from the recorded numbers; settings match the " \
               f"config; every per-joint array has {n} entries"

    def c_verdict():
        verdict, reasons = _verdict(cert)
        _need(cert["verdict"] == verdict, f"verdict: recorded {cert['verdict']!r} but the recorded "
              f"numbers give {verdict!r}" + (f" ({reasons[0]})" if reasons else ""))
        return f"verdict {verdict!r} re-derived" + (f" ({len(reasons)} reason(s))" if reasons else "")

    from rctc.certificate import independent as ind

    def c_model_audit():
        n = nlinks()
        _need(ind.skew_identity_holds(n), "own derivation: dM/dt - 2C is not skew-symmetric")
        cd = ind.chain_dynamics(n)
        _need(all(sp_zero(cd.M[i, j] - cd.M[j, i]) for i in range(n) for j in range(n)),
              "own derivation: M is not symmetric")
        c = cfgd()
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
            _need(rec[4]["status"] == exp, f"model_audit.checks[4].status: recorded "
                  f"{rec[4]['status']!r}, the box gives {exp!r} (positivity of M on the box)")
            _need(rec[1]["status"] == "proved", "model_audit.checks[1].status: the skew identity is "
                  f"proved by the verifier's own derivation, recorded {rec[1]['status']!r}")
        _need(ok_all or cert["verdict"] != "certified", "M can be singular in the box")
        return "own Lagrangian derivation: M symmetric, dM/dt - 2C skew (exact); M > 0 on the box"

    def c_inertia():
        lmi = cert["lmi"]
        if lmi["inertia_true"] is None or lmi["inertia_nominal"] is None:
            return "no inertia results (step not run)"
        n = nlinks()
        cd = ind.chain_dynamics(n)
        msgs = []
        for key, nominal_only in (("inertia_true", False), ("inertia_nominal", True)):
            r = lmi[key]
            for wk, side in (("witness_min", 0), ("witness_max", -1)):
                w = r.get(wk)
                if not w:
                    continue
                _need(isinstance(w.get("q"), list) and len(w["q"]) == n,
                      f"lmi.{key}.{wk}.q: expected {n} angles")
                th = ind.full_theta(cfgd(), {k: v for k, v in w["theta"].items()
                                             if k in cfgd()["uncertainty"]["absolute"]})
                for k, v in w["theta"].items():
                    _need(k in th and _close(th[k], v, rtol=1e-9, atol=1e-12),
                          f"lmi.{key}.{wk}.theta.{k} = {v!r} is not the config's value/tie")
                for k, (lo, hi) in cfgd()["uncertainty"]["absolute"].items():
                    if k in w["theta"] and not nominal_only:
                        _need(lo - 1e-12 * abs(lo) <= w["theta"][k] <= hi + 1e-12 * abs(hi),
                              f"lmi.{key}.{wk}.theta.{k} outside the box")
                M = np.array(cd.M_fn(*w["q"], *[th[nm] for nm in ind.names_for(n)]), float)
                _need(M.shape == (n, n) and np.all(np.isfinite(M)), f"lmi.{key}.{wk}: M not finite")
                ev = np.linalg.eigvalsh(M)[side]
                _need(_close(ev, w["value"], rtol=1e-9), f"lmi.{key}.{wk}.value: the eigenvalue at "
                      f"the witness is {ev!r}, recorded {w['value']!r}")
                if wk == "witness_max":
                    _need(w["value"] <= r["mu_max"] * (1 + 1e-12) + 1e-300,
                          f"lmi.{key}.witness_max.value = {w['value']!r} exceeds mu_max = "
                          f"{r['mu_max']!r}: the bound is falsified by its own witness")
                else:
                    _need(w["value"] >= r["mu_min"] * (1 - 1e-12) - 1e-300,
                          f"lmi.{key}.witness_min.value = {w['value']!r} is below mu_min = "
                          f"{r['mu_min']!r}: the bound is falsified by its own witness")
            res = ind.inertia_eigen_bounds(cfgd(), nominal_only=nominal_only,
                                           mu_lo_claim=r["mu_min"], mu_hi_claim=r["mu_max"],
                                           max_cells=int(inertia_cells))
            _need(not res["falsified_lo"], f"lmi.{key}.mu_min = {r['mu_min']!r} is above an attained "
                  f"eigenvalue ({res['sampled_min']!r})")
            _need(not res["falsified_hi"], f"lmi.{key}.mu_max = {r['mu_max']!r} is below an attained "
                  f"eigenvalue ({res['sampled_max']!r})")
            if r["status"] == "certified":
                _need(res["proved_lo"] and res["proved_hi"],
                      f"lmi.{key}: could not re-prove {r['mu_min']!r} <= lambda(M) <= {r['mu_max']!r} "
                      f"within {int(inertia_cells)} cells (raise --inertia-budget)")
                _need(r["mu_min"] > 0, f"lmi.{key}: certified with mu_min <= 0")
            msgs.append(f"{key}: [{r['mu_min']:.6g}, {r['mu_max']:.6g}] re-proved ({res['cells']} cells)")
        return "; ".join(msgs)

    def c_decay():
        dec = cert["lmi"].get("decay")
        if dec is None:
            _need(cert.get("rho") is None or cert["lmi"]["inertia_true"] is None,
                  "lmi.decay: missing although the bound and the inertia bounds exist")
            return "no decay rates recorded"
        lt, ln_ = cert["lmi"]["inertia_true"], cert["lmi"]["inertia_nominal"]
        g = cfgd()["gains"]
        kv, gam = g["kv"], g["kp"] / g["kv"]
        rate_V = 2.0 * kv * ln_["mu_min"] / lt["mu_max"]
        kg = np.asarray(cert["k_given"], float)
        U = np.asarray(cert["k_required"], dtype=float)
        eta = kg - U
        e0 = np.asarray(cfgd()["initial_error"]["e"], float)
        de0 = np.asarray(cfgd()["initial_error"]["de"], float)
        S0 = float(np.linalg.norm(gam * e0 + de0))
        # reaching time of dW/dt <= -a W - b, W = sqrt(V) (independent re-statement of the bound)
        if S0 <= 0:
            T = 0.0
        elif not eta.min() > 0:
            T = None
        else:
            a, b = rate_V / 2, float(eta.min()) / math.sqrt(2 * lt["mu_max"])
            T = math.log1p(a * math.sqrt(lt["mu_max"] / 2) * S0 / b) / a
        inertia_ok = lt["status"] == "certified" and ln_["status"] == "certified"
        bst = (cert.get("bound") or {}).get("status")
        ok = inertia_ok and bool(np.all(eta >= 0)) and bst == "certified"
        status = "certified" if ok else ("inconclusive" if inertia_ok and bst == "inconclusive"
                                         else "not_certified")
        expect = {"status": status, "rate_V": rate_V,
                  "rate_S": rate_V / 2, "eta": eta.tolist(), "reaching_time": T, "gamma": gam,
                  "time_constant_e": 1.0 / gam, "time_to_5_percent": math.log(20) / gam, "S0": S0,
                  "mu_max_true": lt["mu_max"], "mu_min_true": lt["mu_min"],
                  "mu_min_nominal": ln_["mu_min"],
                  "margins": {"eta_min": float(eta.min()), "k_over_U_min": float(np.min(kg / U))}}
        expect = {k: v for k, v in expect.items() if k in dec or k in ("status", "rate_V", "eta")}
        d = _first_diff(dec, _plain(expect), "lmi.decay", rtol=1e-9, atol=1e-12)
        _need(d is None, f"{d}")
        return (f"V rate {rate_V:.4g}/s, " + ("no reaching-time bound (some k_i < U_i)" if T is None
                                              else f"reaching time {T:.4g} s") + " re-derived")

    def _tube():
        t = cert.get("tube")
        _need(t is not None, "tube: missing")
        return t

    def _witness_value(w, where: str):
        c = cfgd()
        n = nlinks()
        th = w["theta"]
        unc = c["uncertainty"]["absolute"]
        _need(all(k in th for k in unc), f"{where}.theta: an uncertain parameter is missing")
        full = ind.full_theta(c, {k: th[k] for k in unc})
        for k, v in th.items():
            _need(k in full, f"{where}.theta: unknown parameter {k!r}")
            _need(_close(full[k], v, rtol=1e-9, atol=1e-12),
                  f"{where}.theta.{k} = {v!r} is not the config's value/tie ({full[k]!r})")
        for k, (lo, hi) in unc.items():
            x = th[k]
            _need(lo - 1e-12 * abs(lo) <= x <= hi + 1e-12 * abs(hi),
                  f"{where}.theta.{k} = {x!r} outside [{lo}, {hi}]")
        t0, t1 = c["trajectory"]["t_range"]
        _need(t0 <= w["t"] <= t1, f"{where}.t = {w['t']!r} outside {[t0, t1]}")
        tube = _tube()
        e, de = np.asarray(w["e"], float), np.asarray(w["de"], float)
        _need(e.shape == (n,) and de.shape == (n,), f"{where}.e/de: expected {n} entries")
        _need(np.all(np.abs(e) <= np.asarray(tube["e_max"]))
              and np.all(np.abs(de) <= np.asarray(tube["de_max"])),
              f"{where}.e/de: outside the tube")
        d = np.asarray(c["disturbance"]["bound"], float)
        tau = np.asarray(w["tau_d"], float)
        _need(tau.shape == (n,) and np.all(np.abs(tau) <= d * (1 + 1e-12)),
              f"{where}.tau_d: exceeds the disturbance bound")
        f = _traj_funcs(tuple(c["trajectory"]["q_d"]))
        dq = np.array(f(float(w["t"]))[1], float) + de
        sig = np.asarray(w["sigma"], float)
        _need(sig.shape == (n,), f"{where}.sigma: expected {n} entries")
        for i in range(n):
            if dq[i] != 0:
                _need(sig[i] == np.sign(dq[i]),
                      f"{where}.sigma[{i}] = {sig[i]} but sgn(dq_{i + 1}) = {np.sign(dq[i])}")
            else:
                _need(abs(sig[i]) <= 1, f"{where}.sigma[{i}] outside [-1, 1]")
        rho = ind.rho_at(c, {k: th[k] for k in th}, w["t"], e, de, sig, tau)
        rho = np.asarray(rho, float)
        _need(rho.shape == (n,) and np.all(np.isfinite(rho)), f"{where}: rho not finite at the witness")
        if "rho" in w:
            _need(_close(rho, w["rho"], rtol=1e-8, atol=1e-9),
                  f"{where}.rho {w['rho']} re-evaluates to {rho.tolist()}")
        return rho

    def _gap(U, L):
        return None if not L > 0 else (U - L) / L

    def c_witnesses():
        rho_d = cert.get("rho")
        if rho_d is None:
            return "no rho bounds (bound step not run)"
        msgs = []
        lowers = []
        for i, jb in enumerate(rho_d["per_joint"]):
            where = f"rho.per_joint[{i}]"
            rho = _witness_value(jb["witness"], f"{where}.witness")
            val = abs(float(rho[i])) + 0.0
            _need(_close(val, jb["lower"], rtol=1e-8, atol=1e-9),
                  f"{where}.lower: |rho_{i + 1}| at the witness is {val!r}, recorded {jb['lower']!r}")
            _need(jb["lower"] <= jb["upper"], f"{where}: lower {jb['lower']!r} > upper {jb['upper']!r}")
            _need(_close(jb["gap"], _gap(jb["upper"], jb["lower"]), rtol=1e-9),
                  f"{where}.gap {jb['gap']!r} != (U - L)/L")
            lowers.append(jb["lower"])
            msgs.append(f"|rho_{i + 1}| = {val:.6g}")
        inf = rho_d["inf_norm"]
        rho = _witness_value(inf["witness"], "rho.inf_norm.witness")
        _need(any(_close(abs(r), inf["lower"], rtol=1e-8, atol=1e-9) for r in rho),
              f"rho.inf_norm.lower {inf['lower']!r} is no |rho_i| at its witness ({np.abs(rho).tolist()})")
        _need(_close(inf["lower"], max(lowers), rtol=1e-12),
              "rho.inf_norm.lower != max of the joints' lower bounds")
        _need(inf["lower"] <= inf["upper"], "rho.inf_norm: lower > upper")
        _need(_close(inf["gap"], _gap(inf["upper"], inf["lower"]), rtol=1e-9),
              f"rho.inf_norm.gap {inf['gap']!r} != (U - L)/L")
        two = rho_d["two_norm"]
        rho = _witness_value(two["witness"], "rho.two_norm.witness")
        _need(_close(float(np.linalg.norm(rho)), two["lower"], rtol=1e-8, atol=1e-9),
              f"rho.two_norm.lower: ||rho||_2 at the witness is {float(np.linalg.norm(rho))!r}, "
              f"recorded {two['lower']!r}")
        _need(two["lower"] <= two["upper"], "rho.two_norm: lower > upper")
        _need(_close(two["gap"], _gap(two["upper"], two["lower"]), rtol=1e-9),
              f"rho.two_norm.gap {two['gap']!r} != (U - L)/L")
        return "witnesses in the domain and re-evaluated independently: " + ", ".join(msgs)

    def c_upper():
        rho_d = cert.get("rho")
        if rho_d is None:
            return "no rho bounds (bound step not run)"
        _need("cfg" in ctx, "config invalid")
        part = cert["partition"]
        _need(isinstance(part, dict), "partition: missing although rho bounds are recorded")
        rec = [jb["upper"] for jb in rho_d["per_joint"]]
        n = len(rec)
        # 1. the generator's enclosures (rctc.bound.engine) re-evaluated on the recorded partition
        from rctc.bound.engine import verify_partition
        ups, u2 = verify_partition(ctx["cfg"].problem, part, two_norm=True)
        ups = np.asarray(ups, float)
        _need(ups.shape == (n,) and np.all(np.isfinite(ups)) and math.isfinite(float(u2)),
              "upper bounds recomputed from the partition are not finite")
        _need(_close(ups, rec, rtol=1e-9), f"rho.per_joint[*].upper: recomputed from the partition "
              f"{ups.tolist()} != recorded {rec}")
        _need(_close(u2, rho_d["two_norm"]["upper"], rtol=1e-9),
              f"rho.two_norm.upper: recomputed {u2!r} != recorded {rho_d['two_norm']['upper']!r}")
        _need(_close(rho_d["inf_norm"]["upper"], max(rec), rtol=1e-12), "rho.inf_norm.upper != max_i U_i")
        pu = part.get("upper")
        if pu is not None:
            _need(_close(pu.get("per_joint"), ups, rtol=1e-9),
                  f"partition.upper.per_joint {pu.get('per_joint')} != recomputed {ups.tolist()}")
            _need(_close(pu.get("two_norm"), u2, rtol=1e-9),
                  f"partition.upper.two_norm {pu.get('two_norm')!r} != recomputed {u2!r}")
        d = _first_diff(part["tube"], cert["tube"], "partition.tube", rtol=0, atol=0)
        _need(d is None, f"the partition's tube differs from the certificate's tube: {d}")
        # 2. the verifier's own model (own Lagrangian / straight-line program) on the same partition
        target = [u * (1 + 1e-3) for u in rec]
        own = ind.partition_upper_bounds(cert["config"], part, refine_to=target)
        own_u = np.asarray(own["per_joint"], float)
        _need(own_u.shape == (n,) and np.all(np.isfinite(own_u)),
              f"independent re-evaluation of the partition: not finite ({own_u.tolist()})")
        for i in range(n):
            _need(own_u[i] <= target[i],
                  f"rho.per_joint[{i}].upper = {rec[i]!r} is not confirmed by the verifier's own model: "
                  f"its enclosure on the recorded partition gives {own_u[i]!r} > U (1 + 1e-3)")
            if cert["verdict"] == "certified":
                _need(own_u[i] <= cert["k_given"][i],
                      f"k_given[{i}] = {cert['k_given'][i]!r} < the verifier's own bound {own_u[i]!r}")
        # 3. independent falsification: random points of box x time x tube x sigma x tau_d
        c = cfgd()
        rng = np.random.default_rng(int(cert["input_hash"].split(":")[1][:8], 16))
        unc = c["uncertainty"]["absolute"]
        tube = _tube()
        t0, t1 = c["trajectory"]["t_range"]
        dist = np.asarray(c["disturbance"]["bound"], float)
        f = _traj_funcs(tuple(c["trajectory"]["q_d"]))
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
        r0 = np.asarray(ind.rho_batch(c, vals, t, e, de, sig, np.zeros((N, n))), float)
        _need(r0.shape == (N, n) and np.all(np.isfinite(r0)), "independent samples of rho not finite")
        for j in range(0, N, max(1, N // 5)):
            one = ind.rho_at(c, {k: float(v[j]) for k, v in vals.items()}, t[j], e[j], de[j],
                             sig[j], np.zeros(n))
            _need(_close(one, r0[j], rtol=1e-9, atol=1e-9), "batched and scalar rho disagree")
        worst = np.max(np.abs(r0), axis=0) + dist
        _need(np.all(worst <= np.asarray(rec) * (1 + 1e-12)),
              f"an independent sample exceeds the upper bound: {worst.tolist()} > {rec}")
        return (f"upper bounds recomputed from the partition (rctc.bound.engine enclosures: {ups.tolist()}; "
                f"the verifier's own model: {own_u.tolist()}, refined on {own.get('refined', 0)} of "
                f"{own.get('boxes', '?')} boxes); {N} independent samples stay below (max {worst.tolist()})")

    def c_tube():
        if cert.get("tube") is None:
            return "no tube (bound step not run)"
        c = cfgd()
        t = cert["tube"]
        gam = c["gains"]["kp"] / c["gains"]["kv"]
        e0 = np.asarray(c["initial_error"]["e"], float)
        de0 = np.asarray(c["initial_error"]["de"], float)
        _need(_close(t["e0"], e0, rtol=0) and _close(t["de0"], de0, rtol=0), "tube.e0/de0 != config")
        S0 = float(np.linalg.norm(gam * e0 + de0))
        _need(_close(t["S0"], S0, rtol=1e-12), f"tube.S0 {t['S0']!r} != ||gamma e0 + de0|| = {S0!r}")
        ratio = 1.0
        if S0 > 0:
            lt = cert["lmi"]["inertia_true"]
            _need(lt is not None and lt["status"] == "certified",
                  "tube: non-zero initial set without certified inertia bounds")
            _need(t["mu_min"] is not None and t["mu_min"] <= lt["mu_min"] * (1 + 1e-15)
                  and t["mu_max"] >= lt["mu_max"] * (1 - 1e-15),
                  "tube.mu_min/mu_max: tighter than the certified inertia bounds")
            ratio = math.sqrt(t["mu_max"] / t["mu_min"])
        eps, floor = float(t["inflation"]), float(t["floor"])
        _need(eps >= 0 and floor > 0, "tube.inflation/floor: not positive")
        s = max((1 + eps) * ratio * S0, floor)
        E = (1 + eps) * np.maximum(e0, s / gam)
        dE = s + gam * E
        _need(t["S_max"] >= s * (1 - 1e-12), f"tube.S_max {t['S_max']!r} < {s!r}")
        _need(np.all(np.asarray(t["e_max"]) >= E * (1 - 1e-12))
              and np.all(np.asarray(t["de_max"]) >= dE * (1 - 1e-12)),
              "tube.e_max/de_max: the tube does not contain the invariant set of the argument")
        _need(np.all(np.asarray(t["e_max"]) > e0) and np.all(np.asarray(t["de_max"]) > de0),
              "tube: initial set not strictly inside the tube")
        kr = cert["k_required"]
        inv = all(a >= b for a, b in zip(cert["k_given"], kr))
        _need(bool(t["invariant"]) == inv, f"tube.invariant = {t['invariant']} but k_given >= U is {inv}")
        return f"tube re-derived (||S|| <= {s:.3g}); invariant = {inv}"

    def c_gains():
        c = cfgd()
        n = nlinks()
        k = c["gains"]["k"]
        kv = [float(x) for x in k] if isinstance(k, list) else [float(k)] * n
        _need(cert["k_given"] == kv, f"k_given {cert['k_given']} != config gains.k {kv}")
        if cert.get("rho") is None:
            _need(cert["margins"] is None and all(x is None for x in cert["k_required"])
                  and cert["k_scalar_required"] is None, "k_required/margins recorded without a bound")
            return "k_given matches the config (no k_required)"
        ups = [jb["upper"] for jb in cert["rho"]["per_joint"]]
        _need(_close(cert["k_required"], ups, rtol=0),
              f"k_required {cert['k_required']} != per-joint upper bounds {ups}")
        _need(_close(cert["k_scalar_required"], max(ups), rtol=0), "k_scalar_required != max_i U_i")
        kg, kr = np.asarray(kv), np.asarray(ups)
        m = cert["margins"]
        _need(_close(m["absolute"], kg - kr, rtol=1e-12) and _close(m["relative"], (kg - kr) / kr, rtol=1e-12)
              and m["satisfied"] == [bool(a >= b) for a, b in zip(kg, kr)],
              "margins: inconsistent with k_given and k_required")
        return "k_given from the config; k_required = U per joint; margins consistent"

    def c_simulation():
        s = cert["simulation"]
        st = s["status"]
        if st in ("skipped", "not_run"):
            return f"simulation {st}"
        sm = s["summary"]
        if cert.get("k_required") and sm.get("max_rho_over_upper") is not None:
            ratio = max(a / b for a, b in zip(sm["max_abs_rho"], cert["k_required"]))
            _need(_close(ratio, sm["max_rho_over_upper"], rtol=1e-9),
                  "simulation.summary.max_rho_over_upper inconsistent with max_abs_rho and k_required")
        if not resimulate:
            return (f"summary consistent ({sm['cases']} runs); not re-run (resimulate=False: the "
                    "result is not 'valid')")
        _need("cfg" in ctx, "config invalid")
        again = _plain(_resimulate(cert, ctx["cfg"]))
        again.pop("message", None)
        rec = {k: v for k, v in s.items()}
        rec_tr, new_tr = rec.pop("traces", None), again.pop("traces", None)
        d = _first_diff(rec, again, "simulation", rtol=1e-9, atol=1e-12)
        _need(d is None, f"re-run simulation differs: {d}")
        if rec_tr is not None:      # rounded to 6 significant digits in the certificate
            d = _first_diff(rec_tr, new_tr, "simulation.traces", rtol=2e-6, atol=1e-12)
            _need(d is None, f"re-run simulation differs: {d}")
        mk = s.get("minimal_k")
        if mk is not None:
            _need(_close(mk["k_star"], cert["k_required"], rtol=0), "simulation.minimal_k.k_star != k_required")
            _need(_close(mk["conservatism"], mk["k_star_scalar"] / mk["k_emp"]),
                  "simulation.minimal_k.conservatism != k_star_scalar / k_emp")
        return (f"re-ran the {sm['cases']} runs: every case, the summary and the traces reproduced"
                + ("" if mk is None else f"; k* validation and k_emp = {mk['k_emp']:.6g} reproduced"))

    order = (("schema", c_schema), ("integrity", c_integrity), ("config", c_config),
             ("text", c_text), ("verdict", c_verdict), ("model_audit", c_model_audit),
             ("inertia", c_inertia), ("decay", c_decay), ("witnesses", c_witnesses),
             ("upper_bounds", c_upper), ("tube", c_tube), ("gains", c_gains),
             ("simulation", c_simulation))
    stop = None
    for name, fn in order:
        if stop is not None:
            checks.append({"name": name, "passed": False, "run": False, "message": f"not run: {stop}"})
            continue
        if only is None or name in only or name in _STRUCTURAL:
            check(name, fn)
            last = checks[-1]
            if name in _STRUCTURAL and not last["passed"]:
                stop = f"{name}: {last['message']}"
    sim_ran = isinstance(cert.get("simulation"), dict) and \
        cert["simulation"].get("status") not in ("skipped", "not_run")
    # a partial run (only=..., or the simulation not re-run) is never "valid"
    valid = all(c["passed"] for c in checks) and only is None and (resimulate or not sim_ran)
    return VerifyResult(valid, checks, warnings)


def report_checks(cert: dict) -> VerifyResult:
    """The cheap checks of :func:`verify_certificate` (:data:`CHEAP_CHECKS`: schema, integrity,
    config, text, verdict recomputed from the recorded numbers; no re-proofs, no simulation)."""
    res = verify_certificate(cert, only=set(CHEAP_CHECKS))
    run = [c for c in res.checks if c["name"] in CHEAP_CHECKS]
    return VerifyResult(all(c["passed"] for c in run), run, res.warnings)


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
        from rctc.certificate import independent as ind
        cfgd = cert["config"]
        t0, t1 = cfgd["trajectory"]["t_range"]
        tt = np.linspace(t0, t1, 400)
        f = _traj_funcs(tuple(cfgd["trajectory"]["q_d"]))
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
            ax.text(xi, e["upper"], f"gap {_pct(e['gap'], 2)}", ha="center", va="bottom", fontsize=7)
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
    secs = []
    v = cert["verdict"]
    head = [f"**Verdict: {v.upper().replace('_', ' ')}** for the corrected robust CTC law "
            f"`{cert['law']['formula']}`; condition: {cert['law']['condition']}.", ""]
    if cert["reasons"]:
        head += ["Reasons:", ""] + [f"- {r}" for r in cert["reasons"]]
    else:
        head += ["Every step passed and k_i >= k_i* on every joint."]
    hint = _hint(cert)
    if hint:
        head += ["", f"Hint: {hint}"]
    head += ["", f"- config: `{cfgd['name']}` — {cfgd.get('description') or ''}",
             f"- input hash: `{cert['input_hash']}`", f"- rctc {cert['rctc_version']}, "
             f"schema {cert['schema_version']}, generated {cert['timestamp']}",
             "- re-check with `rctc verify certificate.json`"]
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
                        f"{_pct(jb['gap'])} | {_fmt(cert['k_given'][i])} | "
                        f"{_fmt(cert['k_required'][i])} | {_fmt(cert['margins']['absolute'][i])} |")
        for nm in ("inf_norm", "two_norm"):
            jb = rho[nm]
            rows.append(f"| sup {nm} | {_fmt(jb['lower'])} | {_fmt(jb['upper'])} | "
                        f"{_pct(jb['gap'])} | | | |")
        w = rho["per_joint"][0]["witness"]
        rows += ["", f"Witness of joint 1 (re-evaluable): t = {_fmt(w['t'])} s, e = {_fmt(w['e'])}, "
                 f"de = {_fmt(w['de'])}, sigma = {_fmt(w['sigma'])}, tau_d = {_fmt(w['tau_d'])}, "
                 "theta = " + ", ".join(f"{k} = {_fmt(x)}" for k, x in w["theta"].items())]
        t = cert["tube"]
        rows += ["", f"Tube: |e_i| <= {_fmt(t['e_max'])} rad, |de_i| <= {_fmt(t['de_max'])} rad/s, "
                 f"||S|| <= {_fmt(t['S_max'])}; initial set |e(0)| <= {_fmt(t['e0'])}, "
                 f"|de(0)| <= {_fmt(t['de0'])}; "
                 f"invariant: {_fmt(t['invariant'])}"]
        secs.append(("Mismatch bound and required gain", "\n".join(rows)))
    lmi = cert["lmi"]
    rows = ["| matrix | status | mu_min | mu_max |", "|---|---|---|---|"]
    for key in ("inertia_true", "inertia_nominal"):
        r = lmi.get(key)
        if r:
            rows.append(f"| {key} | {r['status']} | {_fmt(r['mu_min'])} | {_fmt(r['mu_max'])} |")
    dec = lmi.get("decay")
    if dec:
        rt = dec.get("reaching_time")
        rows += ["", f"Decay ({dec['status']}): V decays at rate >= {_fmt(dec['rate_V'], 4)}/s; "
                 f"reaching time <= {_fmt(rt, 4)} s; on S = 0, e decays as exp(-{_fmt(dec['gamma'], 4)} t)."]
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
                     f"{_fmt(mk['k_star'])}: sliding kept at k* = {_fmt(mk['sliding_kept_at_k_star'])} on all "
                     f"{mk['n_cases']} worst cases (dt = {mk['dt']:g} s, worst-case disturbance). "
                     f"Empirically needed scalar k: k_emp = {_fmt(mk['k_emp'])} (fails at {_fmt(mk['k_fail'])}); "
                     f"on-surface threshold k_manifold = {_fmt(mk['k_manifold'])}. "
                     f"**Conservatism** k*/k_emp = {_fmt(mk['conservatism'])}, "
                     f"k*/k_manifold = {_fmt(mk['conservatism_manifold'])} "
                     "(k_emp rises towards k_manifold as dt -> 0; simulation is evidence, not proof)."]
        secs.append(("Simulation validation", "\n".join(rows)))
    else:
        secs.append(("Simulation validation", cert["steps"]["simulation"]["message"]))
    secs.append(("Unverified notes", _unverified_text(cert.get("unverified"))))
    return secs


def _pct(g, nd: int = 3) -> str:
    return "n/a" if g is None else f"{100 * g:.{nd}g} %"


def _unverified_text(u) -> str:
    """The ``unverified`` notes as plain text (never parsed; escaped when rendered)."""
    head = ("Informational notes that `rctc verify` does **not** re-check (messages of the bound "
            "engine and the LMI module, solver statistics); they are not evidence.")
    if not isinstance(u, dict):
        return head + "\n\n(none)"
    rows = [head, ""]
    b = u.get("bound") or {}
    if isinstance(b, dict) and isinstance(b.get("message"), str):
        rows.append(f"- bound engine: {b['message']}")
    if isinstance(u.get("tube_reason"), str):
        rows.append(f"- tube: {u['tube_reason']}")
    for key, v in sorted((u.get("lmi") or {}).items()):
        if isinstance(v, dict) and isinstance(v.get("message"), str):
            rows.append(f"- lmi {key}: {v['message']}")
    return "\n".join(rows)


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


def render_report(cert: Certificate | dict, out_dir: str | Path, *, checks: VerifyResult | None = None,
                  _write: bool = True) -> dict:
    """Self-contained HTML report (plots embedded as base64 PNG) and a Markdown report with plots.

    The cheap checks of :func:`verify_certificate` run first (:func:`report_checks`: schema,
    checksum, config, messages, verdict recomputed from the recorded numbers; no re-proofs, no
    simulation).  If any fails, the reports carry a red "INVALID CERTIFICATE -- <first failure>"
    banner at the top, show the recorded content as escaped text only (nothing of it is
    evaluated; no plots) and ``rctc report`` exits 1.

    Writes ``report.html``, ``report.md`` and ``plots/*.png`` into ``out_dir`` (atomically per
    file).  Returns ``{relative file name: content}``.
    """
    d = cert.data if isinstance(cert, Certificate) else cert
    if checks is None:
        checks = report_checks(d)
    first = checks.first_failure
    banner = None if first is None else f"INVALID CERTIFICATE — {first['name']}: {first['message']}"
    if banner is None:
        raw = _plots(d)
        plots = {k: raw[k] for k in _PLOT_CAPTIONS if k in raw}
        secs = _report_sections(d)
    else:
        plots = {}
        try:
            secs = _report_sections(d)
        except Exception as err:  # noqa: BLE001 - a forged document: show what can be shown
            secs = [("Recorded content", f"the recorded content could not be rendered "
                                         f"({type(err).__name__})")]
        secs = [("Verification", "The cheap checks of `rctc verify` failed; the content below is "
                                 "what the file claims, NOT verified:\n\n"
                 + "\n".join(f"- {c['name']}: {'ok' if c['passed'] else 'FAILED'} — {c['message']}"
                             for c in checks.checks))] + secs
    cfg_name = (d.get("config") or {}).get("name", "?") if isinstance(d.get("config"), dict) else "?"
    verdict = str(d.get("verdict", "?"))
    title = f"rctc certificate: {cfg_name} — {verdict.replace('_', ' ')}"
    if banner is not None:
        title = f"INVALID CERTIFICATE: {cfg_name} (claims: {verdict.replace('_', ' ')})"
    md = ([f"> **<span style='color:#c00'>{html.escape(banner)}</span>**", ""] if banner else []) \
        + [f"# {_md_escape(title)}", ""]
    for t_, body in secs:      # text from the certificate is data: no raw HTML in the Markdown
        md += [f"## {t_}", "", _md_escape(body), ""]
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
             ".not_certified{color:#a00}.inconclusive{color:#a60}",
             ".invalid{background:#c00;color:#fff;padding:.6em 1em;font-weight:bold}",
             "</style></head><body>"
             + (f"<div class='invalid'>{html.escape(banner)}</div>" if banner else "")
             + f"<h1 class='{html.escape(verdict if banner is None else 'not_certified')}'>"
             f"{html.escape(title)}</h1>"]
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


def _md_escape(s: str) -> str:
    """No raw HTML from a certificate in the Markdown report: a ``<`` that could open a tag or a
    comment becomes ``&lt;`` (``<=`` stays readable)."""
    return re.sub(r"<(?=[A-Za-z/!?])", "&lt;", s)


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
                             "e.g. --set gains.k=440.0 --set 'gains.k=[440.0, 81.0]' "
                             "--set bound.work_budget=2000000")
    parser.epilog = ("exit codes: 0 certified, 1 not certified (the condition provably fails: some "
                     "k_i below an attained |rho_i|, or a step failed), 4 inconclusive (the bound's "
                     "work budget ran out with L_i <= k_i < U_i: raise bound.work_budget), 2 bad "
                     "input (one line on stderr naming the field; nothing written), 3 numerical "
                     "failure (incl. the bound.time_limit abort)")


def run_certify(args) -> int:
    """``rctc certify``: exit 0 certified, 1 not certified, 4 inconclusive (2 bad input, 3 numerical
    failure)."""
    ov = list(getattr(args, "overrides", None) or [])
    cfg = paper_config(overrides=ov) if args.config is None else load_config(args.config, overrides=ov)
    quiet = bool(getattr(args, "quiet", False))
    progress = _TTYProgress() if (not quiet and sys.stderr.isatty()) else None
    for opt, path in (("--json", args.json_path), ("--out", args.out_dir)):
        if path and path != "-":
            _check_writable(opt, path, is_dir=opt == "--out")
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
    return EXIT_CODES[cert.verdict]


def _check_writable(opt: str, path: str, *, is_dir: bool) -> None:
    """Bad output path -> InputError (exit 2) before anything is computed."""
    p = Path(path).resolve()
    parent = p if is_dir else p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK) or (is_dir and p.exists() and not p.is_dir()):
        raise InputError(opt, "a path in a writable directory", path,
                         f"{parent} is not a writable directory")


def add_verify_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc verify``."""
    parser.add_argument("certificate", metavar="CERT.json", help="certificate written by rctc certify")
    parser.add_argument("--json", dest="json_path", default=None, metavar="FILE",
                        help="write the check results as JSON ('-' for stdout)")
    parser.add_argument("--quiet", action="store_true", help="print only failures")
    parser.add_argument("--inertia-budget", dest="inertia_budget", type=int,
                        default=DEFAULT_INERTIA_CELLS, metavar="CELLS",
                        help="cells (work units, not seconds: the same answer on any machine) of "
                             f"each independent re-proof of the inertia bounds (default "
                             f"{DEFAULT_INERTIA_CELLS})")
    parser.epilog = ("exit codes: 0 valid, 1 invalid (the failed checks are listed; after a failed "
                     "schema/checksum/config/text check nothing else runs), 2 unreadable file")


def run_verify(args) -> int:
    """``rctc verify``: exit 0 valid, 1 invalid (listing what failed)."""
    d = load_certificate(args.certificate)
    cells = getattr(args, "inertia_budget", DEFAULT_INERTIA_CELLS)
    if isinstance(cells, bool) or not isinstance(cells, int) or cells <= 0:
        raise InputError("--inertia-budget", "a positive integer number of cells", cells)
    res = verify_certificate(d, inertia_cells=int(cells))
    if args.json_path == "-":
        sys.stdout.write(_dumps(res.to_dict()))
    elif args.json_path:
        try:
            _atomic_write(Path(args.json_path), _dumps(res.to_dict()))
        except OSError as err:
            raise InputError("--json", "a writable output path",
                             f"{err.filename} ({err.strerror})") from None
    if args.json_path != "-":
        verdict = d.get("verdict", "?")
        print(f"rctc verify: {args.certificate}: {res.status.upper()} "
              f"(certificate verdict: {_short(verdict, 40)})")
        for w in res.warnings:
            print(f"  warning: {w}")
        for c in res.checks:
            if c.get("run", True) and (not args.quiet or not c["passed"]):
                print(f"  [{'ok' if c['passed'] else 'FAIL'}] {c['name']}: {c['message']}")
        skipped = [c["name"] for c in res.checks if not c.get("run", True)]
        if skipped:
            print(f"  [not run] {', '.join(skipped)}: verification stops at the first structural failure")
    return 0 if res.valid else 1


_REPORT_HELP = ("Render report.html and report.md (+ plots/) from a certificate.  The cheap checks "
                "of rctc verify run first (schema, checksum, config, messages, the verdict "
                "recomputed from the recorded numbers; no re-proofs, no simulation).  A certificate "
                "that fails them is still rendered, with a red 'INVALID CERTIFICATE - <first "
                "failure>' banner at the top of both reports and no plots; the failure is printed "
                "on stderr and the exit code is 1.  Run rctc verify for the full re-check.")


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc report``."""
    parser.description = _REPORT_HELP
    parser.add_argument("certificate", metavar="CERT.json", help="certificate written by rctc certify")
    parser.add_argument("--out", dest="out_dir", required=True, metavar="DIR",
                        help="directory for report.html, report.md and plots/")
    parser.epilog = ("exit codes: 0 report written (cheap checks passed), 1 report written with the "
                     "INVALID CERTIFICATE banner, 2 unreadable certificate or unwritable --out")


def run_report(args) -> int:
    """``rctc report``: exit 0 (cheap checks passed), 1 (forged/invalid: banner), 2 bad file/path."""
    d = load_certificate(args.certificate)
    _check_writable("--out", args.out_dir, is_dir=True)
    checks = report_checks(d)
    try:
        files = render_report(d, args.out_dir, checks=checks)
    except OSError as err:
        raise InputError("--out", "a writable directory", f"{args.out_dir} ({err.strerror})") from None
    print(f"rctc report: wrote {', '.join(sorted(k for k in files if not k.startswith('plots/')))} "
          f"and {sum(k.startswith('plots/') for k in files)} plots to {args.out_dir}")
    first = checks.first_failure
    if first is not None:
        sys.stderr.write(f"rctc report: INVALID CERTIFICATE: {first['name']}: {first['message']}\n")
        return 1
    return 0
