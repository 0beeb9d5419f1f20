"""The certification pipeline: one function per step and :func:`certify`, which runs them in
order and assembles the certificate document.

Steps (each a frozen result of the previous ones; DESIGN.md):

1. ``model_audit`` -- ``M`` symmetric positive definite (eq. 18), ``dM/dt - 2C`` skew-symmetric
   (eq. 20): symbolic proofs and seeded numeric checks (:mod:`rctc.model.properties`), and
   ``M > 0`` on the whole box (positive masses);
2. ``inertia`` -- certified ``mu_min I <= M(q, theta) <= mu_max I`` over the box and for the
   nominal ``M0`` (:func:`rctc.lmi.core.inertia_bounds`): over all ``q`` for planar arms, over a
   closed configuration tube for URDF arms (:func:`_step_inertia`, ``lmi.inertia_region``);
3. ``bound`` -- rigorous upper and witnessed lower bounds of ``sup |rho_i|`` and the certified
   ``k_i*`` (:func:`rctc.bound.engine.bound_mismatch`);
4. ``simulation`` -- closed-loop runs of the corrected law at the worst cases (the bound's
   witnesses, box vertices, random samples; :func:`rctc.sim.closed_loop.simulate`);

plus the decay rates (:func:`rctc.lmi.core.decay_rates`, informational).  Messages, step statuses
and the verdict are functions of the recorded numbers (:mod:`rctc.certificate.messages`), so
that the verifier can regenerate them.  Units: SI (N m, kg m^2, rad, rad/s, s).
"""
from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rctc import __version__
from rctc.bound.engine import bound_mismatch, compute_tube
from rctc.bound.inertia import DEFAULT_TUBE_PIECES, DEFAULT_TUBE_REL_GAP, tube_inertia_bounds
from rctc.bound.inertia_program import DEFAULT_INERTIA_WORK
from rctc.budgets import DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET
from rctc.certificate.controller_step import controller_precheck, controller_section
from rctc.certificate.document import (
    _MAX_BYTES,
    _PASS,
    INTEGRITY_COVERS,
    LAW,
    SCHEMA_VERSION,
    STEPS,
    VERDICTS,
    Certificate,
    _digest,
    _plain,
    _timestamp,
    library_versions,
)
from rctc.certificate.messages import (
    _BOUND_STEP,
    _audit_message,
    _bound_message,
    _inertia_message,
    _inertia_step_status,
    _verdict,
)
from rctc.certificate.report import write_outputs
from rctc.certificate.simulation_step import _step_simulation
from rctc.errors import InputError, NumericalError
from rctc.jsonio import canonical_json
from rctc.lmi.core import decay_rates, inertia_bounds
from rctc.model import properties as P
from rctc.problem.config import (
    ResolvedConfig,
    config_from_dict,
    input_hash,
    load_config,
    problem_to_dict,
)
from rctc.problem.core import Problem


def _step(status: str, message: str, **data) -> dict:
    return {"status": status, "message": message, **data}


def _step_model_audit_program(problem) -> tuple[dict, dict]:
    """The model audit of an arm given by programs only (a URDF arm: no exact SymPy ``M``):
    sampled checks (:func:`rctc.model.program_properties.check_program_properties`, seeded, at
    parameter sets drawn from the box) and positive masses on the box; ``M > 0`` over the box is
    the inertia step's certified ``mu_min > 0``.  Verify re-checks them with Pinocchio."""
    from rctc.model.program_properties import check_program_properties
    box = problem.box
    th = box.full(box.sample(np.random.default_rng(0), 200))
    rep = check_program_properties(problem.manipulator, theta=th, n_samples=200, rng=0)
    full = [_plain(r.to_dict()) for r in rep.results]
    lo = dict(zip(box.names, box.full(box.lo), strict=True))
    bad = [i for i in range(1, problem.n + 1) if not lo[f"m{i}"] > 0]
    full.append({"name": "positive_masses_on_box", "status": "proved" if not bad else "failed",
                 "method": "box",
                 "message": "every link mass is positive on the whole box" if not bad
                 else f"links {bad} can have zero mass in the box"})
    checks = [{"name": c["name"], "method": c["method"], "status": c["status"]} for c in full]
    notes = [{k: v for k, v in c.items() if k not in ("name", "method", "status", "residual")}
             for c in full]
    ok = all(c["status"] in ("proved", "passed") for c in checks)
    return _step(_PASS if ok else "failed", _audit_message(checks), checks=checks), {"checks": notes}


def _step_model_audit(problem) -> tuple[dict, dict]:
    """(step, unverified notes).  The checks' messages and numbers are informational: verify
    re-proves the properties with its own derivation, so they go to ``unverified``."""
    m = problem.manipulator
    if getattr(m.model, "M", None) is None:        # a program model (URDF arm)
        return _step_model_audit_program(problem)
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


def _step_inertia(problem, settings: dict | None = None) -> tuple[dict, Any, Any, dict | None]:
    """(step, true-M result, nominal-M0 result, q-region or None).

    Domain rule (issue 12).  Planar (symbolic) arms: the bounds over all ``q``, as before (their
    certificates keep their bytes, and verify re-proves them over all ``q`` with its own
    derivation).  Program (URDF) arms: the tube closure
    (:func:`rctc.bound.inertia.tube_inertia_bounds`: ``mu`` certified over joint boxes covering
    ``q_d(t) + [-E_q, E_q]``, accepted only when the tube those ``mu`` imply --
    :func:`rctc.bound.engine.compute_tube`, the tube the bound step uses -- lies inside ``E_q``);
    the joint ranges only when the closure fails with certified bounds (the tube kept growing).
    The region (recorded as ``lmi.inertia_region``; verify checks that the certified tube lies
    inside it) is ``None`` for all ``q`` / the joint ranges.  ``settings`` is the config's
    ``[inertia]`` table (``None``: the defaults; its keys reach the full-range computation only
    when set, so configs without the table keep their certificate bytes)."""
    s = dict(settings or {})
    kw = {k: s[k] for k in ("work_budget", "rel_gap") if k in s}
    m, box = problem.manipulator, problem.box
    region = None
    if getattr(m.model, "symbolic", False):
        true = inertia_bounds(m, box, **kw)
        nom = inertia_bounds(m, box, nominal_only=True, **kw)
    else:
        ti = tube_inertia_bounds(problem, lambda mu: compute_tube(problem, mu).e_max,
                                 work_budget=int(s.get("work_budget", DEFAULT_INERTIA_WORK)),
                                 pieces=int(s.get("pieces", DEFAULT_TUBE_PIECES)),
                                 rel_gap=float(s.get("rel_gap", DEFAULT_TUBE_REL_GAP)))
        if ti.region["closed"] or not (ti.true.certified and ti.nominal.certified):
            true, nom, region = ti.true, ti.nominal, ti.region
        else:                        # certified, but the tube left every region tried
            true = inertia_bounds(m, box, **kw)
            nom = inertia_bounds(m, box, nominal_only=True, **kw)
    for r, what in ((true, "true M"), (nom, "nominal M0")):
        for nm in ("mu_min", "mu_max"):
            v = getattr(r, nm)
            if v is None or not math.isfinite(float(v)):
                raise NumericalError(f"inertia bounds of the {what}: {nm} = {v!r} is not finite")
    td, nd = _plain(true.to_dict()), _plain(nom.to_dict())
    # a budget that ran out (inconclusive) is undecided, not a failure (issue 12)
    return _step(_inertia_step_status(td, nd), _inertia_message(td, nd, region)), true, nom, region


def _usable(inertia, region):
    """The inertia result the later steps may use: certified and, with a q-region, a closed one."""
    if inertia is None or inertia.status != "certified":
        return None
    return inertia if region is None or region.get("closed") else None


def _inside_region(e, region) -> bool:
    """``|e_i| <= E_q_i`` on every joint (always true without a region)."""
    if region is None:
        return True
    return bool(np.all(np.asarray(e, dtype=float) <= np.asarray(region["E_q"], dtype=float)))


def _step_bound(problem, settings: dict, inertia, workers: int = 1) -> tuple[dict, Any]:
    # only certified inertia bounds may enter the tube (else the bound engine derives its own)
    inert = None if inertia is None or inertia.status != "certified" else \
        (float(inertia.mu_min), float(inertia.mu_max))
    res = bound_mismatch(problem, rel_gap=settings["rel_gap"],
                         work_budget=int(settings.get("work_budget", DEFAULT_WORK_BUDGET)),
                         time_limit=float(settings.get("time_limit", DEFAULT_TIME_LIMIT)),
                         inertia=inert, rng=np.random.default_rng(settings["seed"]), workers=workers)
    if res.status not in VERDICTS:
        raise NumericalError(f"bound: unknown status {res.status!r}")
    vals = [j.upper for j in res.per_joint] + [j.lower for j in res.per_joint] \
        + [res.two_norm.upper, res.two_norm.lower, res.inf_norm.upper, res.inf_norm.lower]
    if not all(v is not None and math.isfinite(float(v)) for v in vals):
        raise NumericalError(f"bound: a non-finite bound {vals!r} (numerical failure, not a verdict)")
    return _step(_BOUND_STEP[res.status], ""), res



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
    if isinstance(problem_or_config, Problem):
        s = settings or {}
        d = problem_to_dict(problem_or_config, simulation=s.get("simulation"), bound=s.get("bound"))
        return config_from_dict(d)
    raise InputError("problem", "a Problem, a ResolvedConfig, a config dict or a TOML path",
                     type(problem_or_config).__name__)


def certify(problem_or_config, *, settings: dict | None = None, out_dir: str | Path | None = None,
            progress: Callable | None = None, workers: int | None = None) -> Certificate:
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
    workers : int, optional
        Processes for the bound's independent objectives (default: the config's ``bound.workers``,
        else 1); the certificate is the same for every value.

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
    if workers is None:   # bound.workers of the config as given (settings overrides re-resolve it)
        src = problem_or_config if isinstance(problem_or_config, ResolvedConfig) else cfg
        workers = src.execution.get("workers", 1)
    problem = cfg.problem
    resolved = cfg.resolved
    prog = progress or (lambda *a, **k: None)
    controller_precheck(problem, resolved)   # bad [controller] input is exit 2 before any step runs
    audit, audit_notes = _run_step(prog, 1, "model_audit", lambda: _step_model_audit(problem))
    inertia_step, inertia_true, inertia_nom, region = _run_step(
        prog, 2, "inertia", lambda: _step_inertia(problem, resolved.get("inertia")))
    bound_step, bres = _run_step(prog, 3, "bound", lambda: _step_bound(
        problem, resolved["bound"], _usable(inertia_true, region), workers))
    if bres is not None and not _inside_region(bres.tube.e_max, region):
        raise NumericalError("inertia: the bound's tube is not inside the q-region of the inertia "
                             f"bounds ({list(bres.tube.e_max)} vs {region['E_q']}); please report")
    sim_section, sim_notes = _run_step(prog, 4, "simulation", lambda: _step_simulation(
        problem, resolved["simulation"], bres, inertia_true))
    k_given = problem.gains.k_vector(problem.n)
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
    data["lmi"], unverified["lmi"] = _lmi_section(problem, bres, inertia_true, inertia_nom)
    if region is not None:      # the q-region of the inertia bounds (absent: all q / joint ranges)
        data["lmi"]["inertia_region"] = region
    data.update(_bound_section(bres, resolved, k_given, unverified))
    ctl = _controller(problem, resolved, inertia_true, inertia_nom, region)   # None: no keys
    if ctl is not None:
        data["controller"] = ctl
    data["simulation"] = {k: v for k, v in sim_section.items() if k != "message"}
    cert = Certificate(_finish(data, unverified))
    if out_dir is not None:
        src = Path(str(cfg.source))
        write_outputs(cert, out_dir, base_dir=src.parent if src.is_file() else None)
    return cert


def _controller(problem, resolved: dict, inertia_true, inertia_nom, region) -> dict | None:
    """The controller section (issue 13).  Its boundary-layer tube may be larger than the bound's:
    with a q-region, the section is kept only when its certified tube lies inside the region, else
    it is recomputed without inertia bounds (undecided)."""
    usable = _usable(inertia_true, region) is not None and _usable(inertia_nom, region) is not None
    ctl = controller_section(problem, resolved, inertia_true if usable else None,
                             inertia_nom if usable else None)
    ult = (ctl or {}).get("ultimate")
    if region is not None and isinstance(ult, dict) and ult.get("e_tube") is not None \
            and not _inside_region(ult["e_tube"], region):
        ctl = controller_section(problem, resolved, None, None)
    return ctl


def _run_step(prog: Callable, i: int, name: str, fn: Callable):
    """Run step ``i`` (of :data:`STEPS`) with progress; a broken computation is exit 3, never a pass."""
    total = len(STEPS)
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


def _lmi_section(problem, bres, inertia_true, inertia_nom) -> tuple[dict, dict]:
    """(``lmi`` section: the kept inertia and decay fields, their other fields as unverified notes)."""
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
    return lmi, lmi_notes


def _bound_section(bres, resolved: dict, k_given, unverified: dict) -> dict:
    """The fields of the bound step: rho, k_required, tube, partition, bound, margins (all None
    without a bound).  The bound engine's text goes to ``unverified`` (updated in place)."""
    if bres is None:
        return {"rho": None, "k_required": [None] * len(k_given), "k_scalar_required": None,
                "tube": None, "partition": None, "bound": None, "margins": None}
    bd = _plain(bres.to_dict(include_partition=True))
    unverified["tube_reason"] = bd["tube"].pop("reason", "")
    part = bd["partition"]
    if isinstance(part, dict) and isinstance(part.get("tube"), dict):
        part["tube"].pop("reason", None)
    unverified["bound"] = {"message": bd["message"], "reasons": bd["reasons"],
                           "stats": bd.get("stats", {})}
    kr = np.asarray(bres.k_required, dtype=float)
    return {"rho": bd["rho"], "k_required": bd["k_required"],
            "k_scalar_required": bd["k_scalar_required"], "tube": bd["tube"], "partition": part,
            "bound": {"status": bd["status"], "rel_gap_target": resolved["bound"]["rel_gap"],
                      "work_budget": int(resolved["bound"].get("work_budget", DEFAULT_WORK_BUDGET))},
            "margins": {"absolute": k_given - kr, "relative": (k_given - kr) / kr,
                        "satisfied": [bool(a >= b) for a, b in zip(k_given, kr, strict=True)]}}


def _finish(data: dict, unverified: dict) -> dict:
    """Plain JSON types, the bound message, the verdict and reasons, the unverified notes, the size
    cap (traces go first) and the checksum."""
    data = _plain(data)
    data["steps"]["bound"]["message"] = _bound_message(data)
    data["verdict"], data["reasons"] = _verdict(data)
    data["unverified"] = _plain(unverified)
    if len(canonical_json(data)) > _MAX_BYTES:   # keep the file well under 5 MB: traces go first
        data["simulation"].pop("traces", None)
        data["unverified"]["simulation"]["note"] = "traces dropped to keep the certificate small"
    data["integrity"] = {"algorithm": "sha256", "digest": _digest(data), "covers": INTEGRITY_COVERS}
    return data


def _decay(problem, bres, inertia_true, inertia_nom) -> dict | None:
    """Certified decay rate of V and reaching-time bound (rctc.lmi.decay_rates); informational."""
    if bres is None or inertia_true is None or inertia_nom is None:
        return None
    return decay_rates(problem, rho_bound=bres, inertia_true=inertia_true,
                       inertia_nominal=inertia_nom).to_dict()


_DECAY_KEEP = ("status", "rate_V", "rate_S", "eta", "reaching_time", "gamma", "time_constant_e",
               "time_to_5_percent", "S0", "mu_max_true", "mu_min_true", "mu_min_nominal", "margins")
