"""TOML configuration of a certification problem: strict validation, resolution and round trip.

A config describes everything :func:`rctc.certificate.certify` needs: the model (a built-in name or a
chain of links), the nominal parameters, the uncertainty box, the desired trajectory, the
disturbance bound, the initial error set, the gains, and the settings of the bound engine and of
the simulation validation.  Units: SI (kg, m, kg m², N m s/rad, N m, rad, rad/s, s).

Validation is strict and collects **every** problem before raising once (:class:`ConfigError`):
unknown keys, wrong types, missing fields, non-physical values (negative masses, an inverted box,
``relative >= 1``), non-finite numbers (TOML ``inf``/``nan``), ``gamma != kp/kv`` (eq. 30 of the
paper, which the proof needs), and malformed TOML.  Every problem names its field path, e.g.
``gains.kv`` or ``model.links[1].mass``, what was expected and what was received.  The structure
(keys, types, required fields, enums, static lengths, constant ranges with their units) is the
JSON Schema ``rctc/problem/schema/config.schema.json`` (:mod:`rctc.problem.structure`); this
module keeps the checks that need other fields or physics (parameter names vs the links, per-joint
lengths, the tie rule, lower <= upper, gamma, t0 < t1, trajectory finiteness and periodicity, the
simulation's step count).

Example (the paper's setup, Section 5; ``rctc/papers/ahmed_robust_ctc/paper.toml``)::

    name = "paper"
    [model]
    builtin = "paper_arm"            # or [[model.links]] tables: mass, length, com, inertia, viscous, coulomb
    [uncertainty]
    default_relative = 0.15          # nominal * (1 +- 0.15) on the default parameters (m, l, v, p)
    tie_com = true                   # lc_i moves with l_i
    [trajectory]
    q_d = ["sin(2*pi*t)", "sin(2*pi*t)"]
    t_range = [0.0, 1.0]
    periodic = true
    [disturbance]
    bound = 1.0                      # |tau_d,i| <= 1 N m (the paper's sin t)
    [gains]
    kp = 5.0
    kv = 3.0
    k = 15.0

Keys (``*`` = required; units SI)::

    name, description                  strings (optional)
    [model]*        builtin = "paper_arm" | "paper_arm_rods"   or   [[model.links]] tables:
                    mass* (0, 1e6] kg, length* (0, 1e3] m, com [0, 1e3] m (default length),
                    inertia [0, 1e6] kg m^2, viscous [0, 1e6] N m s/rad, coulomb [0, 1e6] N m
                    (default 0); name; gravity [0, 1e3] m/s^2 (default 9.81)
                    or a spatial arm from URDF (rctc.model.urdf): urdf = "path" (relative to
                    the config file's directory) or robot = "panda" | "ur5" | "arm3" | "arm3p";
                    tip (the payload's frame), lock = [joint names held at 0], payload (true:
                    a point mass mp at cp in the tip frame), offsets = [1-based joints whose
                    placement gets an offset d_i], gravity; [model.friction] viscous, coulomb
                    (a number or one per joint; URDF <dynamics> is not read).  Exactly one of
                    builtin, links, urdf, robot.  The resolved config records the URDF's sha256,
                    tip, locked joints, the joint names in order and the parameter mapping
                    (name -> meaning); a resolved config whose URDF bytes changed is rejected
                    (model.urdf / model.robot)
    [model.parameters]   name = value overrides of the nominal parameters (m1, l2, lc1, I1, v1, p1, g;
                    URDF arms: m1, c1x, I1xx .. I1zz, v1, p1, mp, cpx, d2x, g), same ranges
    [uncertainty]*  default_relative (in [0, 1), default 0.15) applied to params (default: every
                    m, l, v, p and every non-zero I); tie_com (default true: lc_i = (lc_i0/l_i0) l_i);
                    [uncertainty.relative] name = r;  [uncertainty.absolute] name = [lower, upper]
                    (bounds in the parameter's range above).  URDF arms (default params: none;
                    tie_com must be false or absent), in the words a user means: mass = r,
                    inertia = r, friction = r (relative, a number or one per link/joint;
                    inertia scales each link's whole tensor by one factor in [1 - r, 1 + r], the
                    other components tied to its largest principal-axis moment); com = r
                    (relative to the link's |c|, on every axis) or com_absolute = a | [ax, ay, az]
                    (metres); payload_mass = [lo, hi] kg; payload_com = a (m) or
                    [[lo, hi], [lo, hi], [lo, hi]]; offsets = a (m, or one per model.offsets
                    joint); ties = {name = [source, factor]} (the resolved form).  The box must be
                    physical (rctc.problem.physical: masses > 0, every link inertia positive
                    definite with triangle inequalities on the whole box, a sufficient polynomial
                    check) or it is rejected naming the link
    [trajectory]*   q_d* (one expression in t per joint, parsed by rctc.expr.parse_expression:
                    numbers, t, pi, E, + - * / ** (^ means **), sin cos tan exp log sqrt sinh cosh
                    tanh asin acos atan (abs parses but is rejected: not smooth); no other
                    names, nothing evaluated as code; q_d and its
                    first three derivatives must be provably finite on t_range (arb bisection)),
                    t_range* = [t0, t1] (|t0|, |t1| <= 1e6 s, 0 < t1 - t0 <= 1e6 s),
                    periodic (default false; if true, q_d(t + t1 - t0) == q_d(t) must be proved
                    symbolically, else the config is rejected, with a counterexample time if found);
                    or kind = "quintic" with q0*, q1*, t_range* (rest to rest) or kind = "sine" with
                    center, amplitude*, frequency* [Hz], phase (periodic by default, t_range
                    default one common period) -- rctc.problem.trajectories; the resolved config
                    holds the generated q_d.  URDF arms: q_d must stay inside the joint limits on
                    t_range (rigorous, arb bisection) or the joint and a time are named
    [disturbance]*  bound* (|tau_d,i| <= d_i [N m], d_i in [0, 1e9]; a number or one per joint)
    [initial_error] e, de (|e_i(0)| <= e_i [rad] in [0, 10], |de_i(0)| <= de_i [rad/s] in
                    [0, 1e3]; default 0)
    [gains]*        kp*, kv* in (0, 1e9], k* in [0, 1e9] (a number or one per joint),
                    gamma (must be kp/kv)
    [simulation]    enabled, t_final, dt, max_vertices, random_samples, seed,
                    disturbance ("worst_case" | "sin" | "none"), s_tolerance (number | "auto"),
                    rho_tolerance, control_update ("stage" | "zoh")   -- see DEFAULT_SIMULATION
                    (t_final <= 1e6 s, at most 2e6 steps)
    [bound]         rel_gap (0, 1]; work_budget (integer in [1, rctc.budgets.MAX_WORK_BUDGET], box
                    evaluations per objective: the deterministic budget, same verdict on any
                    machine); time_limit (seconds in (0, 86400], an outer abort: exceeding it is a
                    numerical failure, exit 3, never a different verdict); seed (integer >= 0);
                    workers (integer in [1, 256], processes for the independent objectives: how,
                    never what -- not in the resolved config, its hash or the certificate;
                    ResolvedConfig.execution)
                                                                      -- see DEFAULT_BOUND
                    (the former time_budget is rejected: renamed work_budget / time_limit)

Out-of-range numbers (e.g. a 1e300 kg mass or a 1e300 gain) are rejected naming the field and
the accepted range: they are valid TOML but would overflow the numerics downstream.

The *resolved* config (:func:`problem_to_dict`, :func:`config_to_dict`) spells out every value,
including defaults, with the model as an explicit chain and the box as explicit intervals; it loads
back to the same problem (:func:`problem_from_dict`), and its canonical JSON is what the
certificate's input hash is taken over (:func:`input_hash`).

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators":
Section 2 (eqs. 1–6), Section 4 (eqs. 13–15, 30), Section 5 (the setup, eqs. 37–39).
"""
from __future__ import annotations

import copy
import difflib
import re
import tomllib
import weakref
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rctc.budgets import DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET
from rctc.errors import ConfigError, InputError
from rctc.expr import parse_expression
from rctc.jsonio import canonical_json, sha256_of
from rctc.model import ChainDescription, Link, Manipulator, paper_arm
from rctc.problem import core as _core
from rctc.problem.core import (
    Gains,
    ParameterBox,
    Problem,
    Trajectory,
    com_ties,
    trajectory_problems,
    trajectory_symbols,
)
from rctc.problem.physical import box_problems
from rctc.problem.structure import structural_problems
from rctc.problem.trajectories import joint_limit_problems, quintic, sine

__all__ = [
    "ResolvedConfig", "BUILTIN_MODELS", "DEFAULT_SIMULATION", "DEFAULT_BOUND", "DEFAULT_INERTIA",
    "load_config", "load_problem", "config_from_dict", "problem_from_dict", "problem_to_dict",
    "config_to_dict", "canonical_json", "input_hash", "resolve_config_path", "example_names",
    "paper_config", "apply_overrides",
]

_PARAM_KINDS = ("m", "l", "lc", "I", "v", "p")
_LINK_FIELDS = {"mass": "m", "length": "l", "com": "lc", "inertia": "I", "viscous": "v",
                "coulomb": "p"}

DEFAULT_SIMULATION: dict = {
    "enabled": True,
    "t_final": None,          # default: the trajectory's t_range length
    "dt": 1e-3,
    "max_vertices": 256,      # at most this many box vertices are simulated (all if fewer)
    "random_samples": 0,      # extra uniform samples of the box
    "seed": 0,
    "disturbance": "worst_case",  # tau_d,i = d_i sign(rho0_i) (adversarial); or "sin" (d_i sin t), "none"
    "s_tolerance": "auto",    # band |S_i| <= s_tol counted as S = 0 (auto: rctc.sim.default_s_tolerance)
    "rho_tolerance": 0.02,    # allowed relative excess of |rho_i| along the sampled runs over U_i
    "control_update": "stage",  # "stage": control re-evaluated at every RK4 stage (approximates the
                                # continuous-time law of the theorem); "zoh": sampled and held per step
}
DEFAULT_BOUND: dict = {
    "rel_gap": 0.01,
    "work_budget": DEFAULT_WORK_BUDGET,   # box evaluations per objective (deterministic)
    "time_limit": DEFAULT_TIME_LIMIT,     # seconds; outer abort (exit 3), never changes a verdict
    "seed": 0,
}
#: the ``[inertia]`` table's defaults (rctc.bound.inertia.DEFAULT_TUBE_* and
#: rctc.bound.inertia_program.DEFAULT_INERTIA_WORK; tests/test_inertia_tube.py checks they agree).
#: The resolved config has an ``inertia`` section only when the config has the table, so the
#: certificates of configs without it keep their bytes.
DEFAULT_INERTIA: dict = {
    "work_budget": 4000,      # cells per inertia computation (deterministic)
    "rel_gap": 0.2,           # target relative gap of the inertia bounds
    "pieces": 64,             # trajectory pieces of the tube region's joint boxes
}
#: keys of ``[bound]`` that change how a bound is computed, never its result (not resolved/hashed)
_EXECUTION_KEYS = ("workers",)
#: largest accepted bound.time_limit [s] (the schema's bound.time_limit maximum)
MAX_TIME_LIMIT = 86400.0
#: largest accepted trajectory horizon t1 - t0 and simulation.t_final [s]
MAX_HORIZON = 1e6
#: simulation settings that are floats in the resolved config (the rest keep their JSON type)
_SIM_FLOATS = ("t_final", "dt", "rho_tolerance")


def _builtin_paper_arm():
    return paper_arm().description


def _builtin_paper_arm_rods():
    """The paper's masses, lengths and friction with uniform rods (lc = l/2, I = m l^2 / 12)."""
    m, ln = (10.0, 2.0), (1.1, 0.8)
    links = tuple(Link(mi, li, li / 2, mi * li * li / 12.0, 10.0, 30.0)
                  for mi, li in zip(m, ln, strict=True))
    return ChainDescription(links, 9.81, "paper_arm_rods")


#: the built-in models (``model.builtin``; the schema's enum lists the same names)
BUILTIN_MODELS: dict[str, Callable] = {
    "paper_arm": _builtin_paper_arm,
    "paper_arm_rods": _builtin_paper_arm_rods,
}


# ----------------------------------------------------------------------------------------------
# the physics checks (the structure is checked by the schema first: rctc.problem.structure)
# ----------------------------------------------------------------------------------------------
class _Collector:
    def __init__(self):
        self.problems: list[InputError] = []

    def add(self, field_: str, expected: str, received: Any, hint: str | None = None) -> None:
        self.problems.append(InputError(field_, expected, received, hint))

    def raise_if_any(self) -> None:
        if self.problems:
            raise ConfigError(self.problems)


def _per_joint(c: _Collector, path: str, value: float | list, n: int | None) -> float | list | None:
    """A number or a list of ``n`` numbers (structure and ranges checked by the schema)."""
    if not isinstance(value, list):
        return float(value)
    if n is not None and len(value) != n:
        c.add(path, f"a number or a list of {n} numbers (one per joint)", value)
        return None
    return [float(v) for v in value]


def _expand(x: float | list, n: int) -> list[float]:
    return [float(v) for v in x] if isinstance(x, list) else [float(x)] * n


def _unknown_name(c: _Collector, path: str, key: str, names: tuple[str, ...]) -> None:
    close = difflib.get_close_matches(str(key), list(names), n=1)
    c.add(path, f"a parameter name among {list(names)}", key,
          f"did you mean '{close[0]}'?" if close else None)


def _resolve_model(c: _Collector, t: dict) -> dict:
    """The model as an explicit chain; parameter names of ``model.parameters`` vs the links."""
    for key in _URDF_ONLY:
        if key in t:
            c.add(f"model.{key}", "a key of a URDF arm only (model.urdf or model.robot), not of a planar "
                  "model (model.builtin / model.links)", t[key])
    if "builtin" in t:
        desc = BUILTIN_MODELS[t["builtin"]]()
        name, gravity = t["builtin"], float(desc.gravity)
        links = [{"mass": lk.mass, "length": lk.length, "com": lk.com, "inertia": lk.inertia,
                  "viscous": lk.viscous, "coulomb": lk.coulomb} for lk in desc.links]
    else:
        name, gravity = "chain", 9.81
        links = [{"mass": float(lk["mass"]), "length": float(lk["length"]),
                  "com": float(lk.get("com", lk["length"])),
                  **{k: float(lk.get(k, 0.0)) for k in ("inertia", "viscous", "coulomb")}}
                 for lk in t["links"]]
    name = t.get("name", name)
    gravity = float(t.get("gravity", gravity))
    names = _param_names(len(links))
    field_of_kind = {v: k for k, v in _LINK_FIELDS.items()}
    for key, val in t.get("parameters", {}).items():
        if key not in names:
            _unknown_name(c, f"model.parameters.{key}", key, names)
        elif key == "g":
            gravity = float(val)
        else:
            kind, idx = _split_name(key)
            links[idx - 1][field_of_kind[kind]] = float(val)
    return {"name": name, "gravity": gravity, "links": links}


def _param_names(n: int) -> tuple[str, ...]:
    return tuple(f"{k}{i}" for k in _PARAM_KINDS for i in range(1, n + 1)) + ("g",)


def _split_name(name: str) -> tuple[str, int]:
    m = re.fullmatch(r"(lc|m|l|I|v|p)(\d+)", name)
    assert m is not None
    return m.group(1), int(m.group(2))


def _nominal_of(model: dict) -> dict[str, float]:
    n = len(model["links"])
    nom = {}
    for fld, kind in _LINK_FIELDS.items():
        for i in range(n):
            nom[f"{kind}{i + 1}"] = float(model["links"][i][fld])
    nom["g"] = float(model["gravity"])
    return nom


def _default_params(model: dict, tie_com: bool) -> list[str]:
    n = len(model["links"])
    nom = _nominal_of(model)
    ps = [f"{k}{i}" for k in ("m", "l", "I", "v", "p") for i in range(1, n + 1)
          if not (k == "I" and nom[f"I{i}"] == 0.0)]
    if not tie_com:
        ps += [f"lc{i}" for i in range(1, n + 1)]
    return ps


def _resolve_uncertainty(c: _Collector, t: dict, model: dict | None) -> dict | None:
    """The box as explicit intervals: names vs the model, the tie rule, one entry per parameter,
    lower <= upper (positivity and the accepted ranges are in the schema)."""
    tie_com = t.get("tie_com", True)
    default_rel = float(t.get("default_relative", 0.15))
    if model is None:
        return None
    for key in _URDF_UNCERTAINTY:
        if key in t:
            c.add(f"uncertainty.{key}", "a key for a URDF arm only (model.urdf or model.robot); a planar "
                  "model uses params / relative / absolute", t[key])
    names = _param_names(len(model["links"]))
    nom = _nominal_of(model)
    n_before = len(c.problems)

    def check_name(p: str, key: str) -> bool:
        if key not in names:
            _unknown_name(c, p, key, names)
            return False
        if tie_com and key.startswith("lc"):
            c.add(p, "no centre-of-mass entry while uncertainty.tie_com = true (lc_i moves with l_i)",
                  key, "set tie_com = false to give lc its own interval")
            return False
        return True

    if "params" in t:
        params = []
        for i, key in enumerate(t["params"]):
            if check_name(f"uncertainty.params[{i}]", key) and key in params:
                c.add(f"uncertainty.params[{i}]", "distinct names", key)
            params.append(key)
    else:
        params = _default_params(model, tie_com)
    intervals = {p: [nom[p] * (1 - default_rel), nom[p] * (1 + default_rel)]
                 for p in params if p in nom}
    relative = t.get("relative", {})
    for key, r in relative.items():
        if check_name(f"uncertainty.relative.{key}", key):
            intervals[key] = [nom[key] * (1 - r), nom[key] * (1 + r)]
    for key, (lo, hi) in t.get("absolute", {}).items():
        p = f"uncertainty.absolute.{key}"
        if not check_name(p, key):
            continue
        if key in relative:
            c.add(p, "one of uncertainty.relative or uncertainty.absolute per parameter", key)
        elif lo > hi:
            c.add(p, "lower <= upper (a non-empty interval)", [lo, hi])
        else:
            intervals[key] = [lo, hi]
    if len(c.problems) > n_before:
        return None
    order = [nm for nm in names if nm in intervals]
    absolute = {nm: [float(intervals[nm][0]), float(intervals[nm][1])] for nm in order}
    return {"tie_com": bool(tie_com), "default_relative": default_rel, "params": order,
            "relative": {}, "absolute": absolute}


def _resolve_trajectory(c: _Collector, t: dict, n: int | None) -> dict | None:
    """q_d: one expression per joint, each parsed by the safe parser (never evaluated as code);
    t0 < t1 and the horizon; then rigorous finiteness and proved periodicity.  ``kind = "quintic"``
    / ``"sine"`` generate q_d first (:mod:`rctc.problem.trajectories`)."""
    t = _generated_trajectory(c, t, n)
    if t is None:
        return None
    ok = True
    q_d = t["q_d"]
    if n is not None and len(q_d) != n:
        c.add("trajectory.q_d", f"a list of {n} expression strings (one per joint)", q_d)
        ok = False
    else:
        for i, s in enumerate(q_d):
            try:
                parse_expression(s, field=f"trajectory.q_d[{i}]")
            except InputError as err:
                c.problems.append(err)
                ok = False
    a, b = (float(x) for x in t["t_range"])
    if not b > a:
        c.add("trajectory.t_range", "t0 < t1", t["t_range"])
        ok = False
    elif not b - a <= MAX_HORIZON:
        c.add("trajectory.t_range", f"t1 - t0 in (0, {MAX_HORIZON:g}] s", t["t_range"])
        ok = False
    if not ok:
        return None
    traj = {"q_d": list(q_d), "t_range": [a, b], "periodic": t.get("periodic", False)}
    # the checks of rctc.problem.Trajectory, collected as field errors
    c.problems.extend(trajectory_problems(tuple(traj["q_d"]), tuple(traj["t_range"]), traj["periodic"]))
    return traj


#: the keys of each trajectory kind (besides kind, t_range, periodic)
_KIND_KEYS = {"expressions": ("q_d",), "quintic": ("q0", "q1"),
              "sine": ("center", "amplitude", "frequency", "phase")}


def _generated_trajectory(c: _Collector, t: dict, n: int | None) -> dict | None:
    """``t`` with ``q_d`` (and ``t_range``, ``periodic``) generated for ``kind = "quintic"`` /
    ``"sine"``; keys of another kind are bad input."""
    kind = t.get("kind", "expressions")
    bad = [k for other, keys in _KIND_KEYS.items() if other != kind for k in keys if k in t]
    for k in bad:
        c.add(f"trajectory.{k}", f"no {k} with trajectory.kind = {kind!r} (keys: "
              f"{', '.join(_KIND_KEYS[kind])}, t_range, periodic)", t[k])
    if bad:
        return None
    if kind == "expressions":
        return t
    try:
        if kind == "quintic":
            if t.get("periodic", False):
                c.add("trajectory.periodic", "false (a rest-to-rest quintic is not periodic)", True)
                return None
            q_d = quintic(t["q0"], t["q1"], t["t_range"], n)
            return {"q_d": list(q_d), "t_range": list(t["t_range"]), "periodic": False}
        q_d, t_range, periodic = sine(t.get("center", 0.0), t["amplitude"], t["frequency"],
                                      t.get("phase", 0.0), n=n, t_range=t.get("t_range"),
                                      periodic=t.get("periodic", True))
    except InputError as err:
        c.problems.append(err)
        return None
    return {"q_d": list(q_d), "t_range": list(t_range), "periodic": periodic}


def _resolve_gains(c: _Collector, t: dict, n: int | None) -> dict | None:
    """kp, kv, k (per joint: n values); gamma, if given, must be kp/kv (eq. 30)."""
    kp, kv = float(t["kp"]), float(t["kv"])
    k = _per_joint(c, "gains.k", t["k"], n)
    if "gamma" in t and abs(t["gamma"] - kp / kv) > 1e-12 * (kp / kv):
        c.add("gains.gamma", f"kp/kv = {kp / kv!r} (eq. 30: kv^-1 kp = gamma)", t["gamma"],
              "omit gamma or make kp = gamma*kv")
        return None
    return None if k is None else {"kp": kp, "kv": kv, "k": k, "gamma": kp / kv}


def _resolve_simulation(c: _Collector, t: dict, traj: dict | None) -> dict | None:
    """Defaults filled in; t_final within a non-periodic trajectory's range; dt < t_final and at
    most 2e6 steps."""
    out = dict(DEFAULT_SIMULATION)
    out.update({k: float(v) if k in _SIM_FLOATS or (k == "s_tolerance" and v != "auto") else v
                for k, v in t.items()})
    if out["t_final"] is None and traj is not None:
        out["t_final"] = float(traj["t_range"][1] - traj["t_range"][0])
    if out["t_final"] is not None and traj is not None and not traj["periodic"]:
        span = float(traj["t_range"][1] - traj["t_range"][0])
        if out["t_final"] > span * (1 + 1e-12):
            c.add("simulation.t_final", f"at most the length {span!r} s of trajectory.t_range "
                  "(a non-periodic trajectory is validated on its t_range only)", out["t_final"])
            return None
    if out["t_final"] is not None:
        if not out["dt"] < out["t_final"]:
            c.add("simulation.dt", f"a step smaller than simulation.t_final = {out['t_final']!r}",
                  out["dt"])
            return None
        if out["t_final"] / out["dt"] > 2e6:
            c.add("simulation.dt", "at most 2e6 steps (t_final/dt)", out["dt"])
            return None
    return out


def _resolve_inertia(t: dict) -> dict:
    """``[inertia]`` with its defaults spelled out (ranges checked by the schema)."""
    out = dict(DEFAULT_INERTIA)
    out.update({k: float(v) if k == "rel_gap" else int(v) for k, v in t.items()})
    return out


def _resolve_bound(t: dict) -> dict:
    out = dict(DEFAULT_BOUND)
    out.update({k: float(v) if k in ("rel_gap", "time_limit") else int(v) for k, v in t.items()
                if k not in _EXECUTION_KEYS})
    return out


# ----------------------------------------------------------------------------------------------
# URDF arms ([model] urdf = "path" | robot = "name"; issue 12)
# ----------------------------------------------------------------------------------------------
#: keys of [model] that only a URDF arm has (a planar model with one of them is bad input)
_URDF_ONLY = ("tip", "lock", "payload", "offsets", "friction", "sha256", "joints", "mapping")
#: keys of [uncertainty] that only a URDF arm has
_URDF_UNCERTAINTY = ("mass", "com", "com_absolute", "inertia", "friction", "payload_mass", "payload_com",
                     "offsets", "ties")
_COMP = ("xx", "xy", "xz", "yy", "yz", "zz")


@dataclass
class _Urdf:
    """What the resolution of a URDF model keeps besides the resolved dict: the loaded chain and
    the nominal arm (not JSON)."""

    chain: Any
    arm: Any


def _is_urdf(t: dict) -> bool:
    return isinstance(t, dict) and ("urdf" in t or "robot" in t)


def _link_label(chain, i: int) -> str:
    """``link 3 (body of panda_joint3)``: the body moved by joint ``i`` (1-based)."""
    return f"link {i} (body of {chain.joint_names[i - 1]})"


def parameter_mapping(arm) -> dict[str, str]:
    """Parameter name -> meaning (with unit and the joint/body it belongs to) of a URDF arm: what
    the resolved config and the certificate record next to the numbers."""
    chain = arm.chain
    out = {}
    for nm in arm.parameter_names:
        m = re.fullmatch(r"(m|v|p)(\d+)|c(\d+)([xyz])|I(\d+)(xx|xy|xz|yy|yz|zz)|d(\d+)([xyz])", nm)
        if nm == "g":
            out[nm] = "gravity along -z of the base frame [m/s^2]"
        elif nm == "mp":
            out[nm] = f"payload point mass at the tip frame {chain.tip!r} [kg]"
        elif nm.startswith("cp"):
            out[nm] = f"payload COM {nm[2]} in the tip frame {chain.tip!r} [m]"
        elif m and m.group(1):
            i = int(m.group(2))
            what = {"m": "mass of {} [kg]", "v": "viscous friction of joint {} [N m s/rad]",
                    "p": "Coulomb friction of joint {} [N m]"}[m.group(1)]
            joint = f"{i} ({chain.joint_names[i - 1]})"
            out[nm] = what.format(_link_label(chain, i) if m.group(1) == "m" else joint)
        elif m and m.group(3):
            i = int(m.group(3))
            out[nm] = f"COM {m.group(4)} of {_link_label(chain, i)} in its joint frame [m]"
        elif m and m.group(5):
            i = int(m.group(5))
            out[nm] = f"rotational inertia {m.group(6)} of {_link_label(chain, i)} about its COM [kg m^2]"
        elif m and m.group(7):
            i = int(m.group(7))
            out[nm] = (f"offset {m.group(8)} of the placement of joint {i} ({chain.joint_names[i - 1]}) "
                       "in its parent frame [m]")
        else:
            out[nm] = "parameter"
    return out


def _urdf_path(t: dict, base_dir: Path | None) -> Path | None:
    if "urdf" not in t:
        return None
    p = Path(t["urdf"])
    return p if p.is_absolute() else (base_dir or Path.cwd()) / p


def _resolve_urdf_model(c: _Collector, t: dict, base_dir: Path | None):
    """``(resolved model dict, _Urdf)`` or ``(None, None)`` with the problems collected."""
    # function-level import: Pinocchio is loaded only for configs that use a URDF
    from rctc.model.urdf import load_urdf, urdf_arm
    for key in ("builtin", "links"):
        if key in t:      # the schema's oneOf reports it too; this names the pair
            return None, None
    where = "model.urdf" if "urdf" in t else "model.robot"
    try:
        chain = load_urdf(_urdf_path(t, base_dir), robot=t.get("robot"), tip=t.get("tip"),
                          lock=t.get("lock"))
    except InputError as err:
        c.problems.append(err)
        return None, None
    n_before = len(c.problems)
    if "sha256" in t and t["sha256"] != chain.sha256:
        c.add(where, f"the URDF whose sha256 is {t['sha256']} (recorded in this resolved config)",
              f"{t.get('urdf', t.get('robot'))} with sha256 {chain.sha256}",
              "the URDF file changed since the config was resolved (or the certificate was written)")
    n = chain.n
    if "joints" in t and list(t["joints"]) != list(chain.joint_names):
        c.add("model.joints", f"the joints of the URDF in order {list(chain.joint_names)}", t["joints"])
    fr = t.get("friction", {})
    vis = _per_joint(c, "model.friction.viscous", fr.get("viscous", 0.0), n)
    cou = _per_joint(c, "model.friction.coulomb", fr.get("coulomb", 0.0), n)
    offsets = list(t.get("offsets", []))
    for k, i in enumerate(offsets):
        if not 1 <= i <= n:
            c.add(f"model.offsets[{k}]", f"a joint index in 1..{n} ({list(chain.joint_names)})", i)
        elif i in offsets[:k]:
            c.add(f"model.offsets[{k}]", "distinct joint indices", i)
    if len(c.problems) > n_before:
        return None, None
    gravity = float(t.get("gravity", 9.81))
    payload = bool(t.get("payload", False))
    try:
        arm = urdf_arm(chain, viscous=_expand(vis, n), coulomb=_expand(cou, n), payload=payload,
                       offsets=tuple(offsets), gravity=gravity, name=t.get("name"))
    except InputError as err:
        c.problems.append(err)
        return None, None
    names = arm.parameter_names
    over = {}
    for key, val in t.get("parameters", {}).items():
        if key not in names:
            _unknown_name(c, f"model.parameters.{key}", key, names)
        else:
            over[key] = float(val)
    if len(c.problems) > n_before:
        return None, None
    if over:
        arm = arm.with_params(**over)
    mapping = parameter_mapping(arm)
    if "mapping" in t and dict(t["mapping"]) != mapping:
        c.add("model.mapping", "the parameter mapping of this URDF model (recorded by the resolved "
              "config)", sorted(set(t["mapping"]) ^ set(mapping)) or "different meanings")
    model = {"name": arm.name}
    model.update({"urdf": t["urdf"]} if "urdf" in t else {"robot": t["robot"]})
    model.update({"sha256": chain.sha256, "tip": chain.tip, "lock": list(chain.locked),
                  "joints": list(chain.joint_names), "payload": payload, "offsets": sorted(offsets),
                  "gravity": float(arm.theta[names.index("g")]),
                  "friction": {"viscous": [float(arm.theta[names.index(f"v{i}")]) for i in range(1, n + 1)],
                               "coulomb": [float(arm.theta[names.index(f"p{i}")]) for i in range(1, n + 1)]},
                  "parameters": {nm: float(v) for nm, v in zip(names, arm.theta, strict=True)},
                  "mapping": mapping})
    return model, _Urdf(chain, arm)


def _rel(nom: float, r: float) -> list[float]:
    """``nom * (1 -+ r)`` ordered (a negative nominal, e.g. a COM coordinate, flips the ends)."""
    a, b = nom * (1 - r), nom * (1 + r)
    return [a, b] if a <= b else [b, a]


def _per_link(c: _Collector, path: str, value, n: int) -> list[float] | None:
    v = _per_joint(c, path, value, n)
    return None if v is None else _expand(v, n)


def _urdf_words(c: _Collector, t: dict, model: dict, u: _Urdf, intervals: dict, ties: dict,
                source: dict) -> None:
    """The [uncertainty] keys in the words a user means (module doc) -> intervals / ties."""
    nom = model["parameters"]
    n = u.chain.n

    def put(name: str, lo_hi, key: str) -> None:
        intervals[name] = [float(lo_hi[0]), float(lo_hi[1])]
        source[name] = f"uncertainty.{key}"

    for key, kinds in (("mass", ("m",)), ("friction", ("v", "p"))):
        if key in t:
            rs = _per_link(c, f"uncertainty.{key}", t[key], n)
            for i in range(1, n + 1):
                for k in kinds:
                    if rs is not None and rs[i - 1] > 0 and nom[f"{k}{i}"] != 0.0:
                        put(f"{k}{i}", _rel(nom[f"{k}{i}"], rs[i - 1]), key)
    if "com" in t and "com_absolute" in t:
        c.add("uncertainty.com_absolute", "one of uncertainty.com (relative to |c_i|) or "
              "uncertainty.com_absolute (metres)", t["com_absolute"])
    elif "com" in t or "com_absolute" in t:
        for i in range(1, n + 1):
            cvec = [nom[f"c{i}{a}"] for a in "xyz"]
            if "com" in t:
                half = [float(t["com"]) * float(np.sqrt(sum(x * x for x in cvec)))] * 3
            else:
                half = _expand(t["com_absolute"], 3)
            for a, x, h in zip("xyz", cvec, half, strict=True):
                if h > 0:
                    put(f"c{i}{a}", [x - h, x + h], "com" if "com" in t else "com_absolute")
    if "inertia" in t:
        rs = _per_link(c, "uncertainty.inertia", t["inertia"], n)
        for i in range(1, n + 1):
            if rs is None or rs[i - 1] == 0:
                continue
            comps = {k: nom[f"I{i}{k}"] for k in _COMP}
            src = max(("xx", "yy", "zz"), key=lambda k: comps[k])
            if comps[src] <= 0:
                continue
            put(f"I{i}{src}", _rel(comps[src], rs[i - 1]), "inertia")
            for k in _COMP:     # the tensor scaled by one factor: shape kept, physical for factor > 0
                if k != src and comps[k] != 0.0:
                    ties[f"I{i}{k}"] = (f"I{i}{src}", comps[k] / comps[src])
                    source[f"I{i}{k}"] = "uncertainty.inertia"
    for key in ("payload_mass", "payload_com"):
        if key in t and not model["payload"]:
            c.add(f"uncertainty.{key}", "model.payload = true (a payload at the tip frame)", t[key])
    if "payload_mass" in t and model["payload"]:
        lo, hi = t["payload_mass"]
        if lo > hi:
            c.add("uncertainty.payload_mass", "lower <= upper (a non-empty interval)", [lo, hi])
        else:
            put("mp", [lo, hi], "payload_mass")
    if "payload_com" in t and model["payload"]:
        pc = t["payload_com"]
        for k, a in enumerate("xyz"):
            x = nom[f"cp{a}"]
            lo, hi = (x - pc, x + pc) if not isinstance(pc, list) else pc[k]
            if lo > hi:
                c.add(f"uncertainty.payload_com[{k}]", "lower <= upper (a non-empty interval)", [lo, hi])
            elif hi > lo:
                put(f"cp{a}", [lo, hi], "payload_com")
    if "offsets" in t:
        offs = model["offsets"]
        if not offs:
            c.add("uncertainty.offsets", "model.offsets = [joint indices] (the joints whose placement "
                  "gets an offset)", t["offsets"])
            return
        hs = _per_joint(c, "uncertainty.offsets", t["offsets"], len(offs))
        if hs is None:
            return
        for i, h in zip(offs, _expand(hs, len(offs)), strict=True):
            for a in "xyz":
                if h > 0:
                    put(f"d{i}{a}", [nom[f"d{i}{a}"] - h, nom[f"d{i}{a}"] + h], "offsets")


def _resolve_urdf_uncertainty(c: _Collector, t: dict, model: dict, u: _Urdf) -> dict | None:
    """The box of a URDF arm as explicit intervals (and the inertia ties), physically checked."""
    names = u.arm.parameter_names
    nom = model["parameters"]
    n_before = len(c.problems)
    if t.get("tie_com", False):
        c.add("uncertainty.tie_com", "false or absent for a URDF arm (the COM tie lc_i = f l_i is planar)",
              True)
    # the uniform width applies to ``params`` only (a URDF arm has no default parameter list)
    default_rel = float(t.get("default_relative", 0.15 if "params" in t else 0.0))
    intervals: dict = {}
    ties: dict = {}
    source: dict = {}

    def known(p: str, key: str) -> bool:
        if key not in names:
            _unknown_name(c, p, key, names)
            return False
        return True

    for i, key in enumerate(t.get("params", [])):
        if known(f"uncertainty.params[{i}]", key):
            intervals[key] = _rel(nom[key], default_rel)
            source[key] = f"uncertainty.params[{i}]"
    _urdf_words(c, t, model, u, intervals, ties, source)
    relative = t.get("relative", {})
    for key, r in relative.items():
        if known(f"uncertainty.relative.{key}", key):
            intervals[key] = _rel(nom[key], r)
            source[key] = f"uncertainty.relative.{key}"
    for key, (lo, hi) in t.get("absolute", {}).items():
        p = f"uncertainty.absolute.{key}"
        if not known(p, key):
            continue
        if key in relative:
            c.add(p, "one of uncertainty.relative or uncertainty.absolute per parameter", key)
        elif lo > hi:
            c.add(p, "lower <= upper (a non-empty interval)", [lo, hi])
        else:
            intervals[key] = [float(lo), float(hi)]
            source[key] = p
    for key, (src, fac) in t.get("ties", {}).items():
        p = f"uncertainty.ties.{key}"
        if known(p, key) and known(p, src):
            ties[key] = (src, float(fac))
            source.setdefault(key, p)
    for key, (src, _f) in ties.items():
        if key in intervals:
            c.add(source.get(key, "uncertainty"), f"no own interval for {key}: it is tied to {src} "
                  "(uncertainty.inertia scales the whole tensor)", key)
        elif src not in intervals:
            c.add(f"uncertainty.ties.{key}", f"a tie to an uncertain parameter ({src} has no interval)", src)
    if len(c.problems) > n_before:
        return None
    order = [nm for nm in names if nm in intervals]
    lo = [intervals[nm][0] for nm in order]
    hi = [intervals[nm][1] for nm in order]
    c.problems.extend(box_problems(
        names, [nom[nm] for nm in names], order, lo, hi, ties,
        link_label=lambda i: _link_label(u.chain, i),
        field_of=lambda nm: source.get(nm, "uncertainty")))
    if len(c.problems) > n_before:
        return None
    return {"tie_com": False, "default_relative": default_rel, "params": order, "relative": {},
            "absolute": {nm: [float(a), float(b)] for nm, a, b in zip(order, lo, hi, strict=True)},
            "ties": {k: [s, float(f)] for k, (s, f) in
                     sorted(ties.items(), key=lambda kv: names.index(kv[0]))}}


def _joint_limit_problems(traj: dict, u: _Urdf) -> list[InputError]:
    """The trajectory against the URDF joint limits, rigorously (rctc.problem.trajectories)."""
    q = trajectory_symbols(tuple(traj["q_d"]))[0]
    return joint_limit_problems(q, traj["t_range"], u.chain.lower, u.chain.upper, u.chain.joint_names,
                                traj["q_d"])


def _resolve(raw: Any, base_dir: Path | None = None) -> tuple[dict, "_Urdf | None"]:
    """Schema first (every structural problem), then the physics checks of the sections whose
    structure is valid; every problem is raised at once (ConfigError).  Returns the resolved dict
    and, for a URDF arm, its loaded chain and nominal arm."""
    c = _Collector()
    problems, bad = structural_problems(raw)
    c.problems.extend(problems)
    if not isinstance(raw, dict):
        c.raise_if_any()

    def section(key: str, default: Any = None) -> Any:
        return None if key in bad else raw.get(key, default)

    urdf = None
    if section("model") is not None and _is_urdf(raw["model"]):
        model, urdf = _resolve_urdf_model(c, raw["model"], base_dir)
    else:
        model = _resolve_model(c, raw["model"]) if section("model") is not None else None
    n = None if model is None else len(model["joints"]) if urdf is not None else len(model["links"])
    if section("uncertainty") is None:
        unc = None
    elif urdf is not None:
        unc = _resolve_urdf_uncertainty(c, raw["uncertainty"], model, urdf)
    else:
        unc = _resolve_uncertainty(c, raw["uncertainty"], model)
    n_before = len(c.problems)
    traj = _resolve_trajectory(c, raw["trajectory"], n) if section("trajectory") is not None else None
    if urdf is not None and traj is not None and len(c.problems) == n_before:
        c.problems.extend(_joint_limit_problems(traj, urdf))
    dist = section("disturbance")
    dist = None if dist is None else _per_joint(c, "disturbance.bound", dist["bound"], n)
    init = section("initial_error", {})
    init = None if init is None else {k: _per_joint(c, f"initial_error.{k}", init.get(k, 0.0), n)
                                      for k in ("e", "de")}
    gains = _resolve_gains(c, raw["gains"], n) if section("gains") is not None else None
    sim = section("simulation", {})
    sim = None if sim is None else _resolve_simulation(c, sim, traj)
    bnd = section("bound", {})
    bnd = None if bnd is None else _resolve_bound(bnd)
    ctl_req = _resolve_controller(c, section, n)
    inr = section("inertia")      # only when given: configs without it keep their input hash
    if inr is not None:
        ctl_req = {"inertia": _resolve_inertia(inr), **ctl_req}
    c.raise_if_any()
    return {"name": raw.get("name") or "config", "description": raw.get("description", ""),
            "model": model, "uncertainty": unc, "trajectory": traj,
            "disturbance": {"bound": _expand(dist, n)},
            "initial_error": {k: _expand(v, n) for k, v in init.items()},
            "gains": gains, "simulation": sim, "bound": bnd, **ctl_req}, urdf


def _resolve_controller(c: _Collector, section, n: int | None) -> dict:
    """``[controller]`` (boundary_layer phi_i >= 0, sample_period h > 0, torque_limit > 0) and
    ``[requirements]`` (tracking_error eps_i > 0), per-joint values expanded; a section is in the
    resolved dict only when the config has it (so older configs keep their input hash).  The
    torque limit against the gravity torque is checked where the model is built
    (:func:`rctc.bound.torque.check_torque_limit`)."""
    out = {}
    for name, keys in (("controller", ("boundary_layer", "torque_limit")),
                       ("requirements", ("tracking_error",))):
        t = section(name)
        if t is None:
            continue
        r = {}
        for key in keys:
            if key in t:
                v = _per_joint(c, f"{name}.{key}", t[key], n)
                r[key] = v if v is None or n is None else _expand(v, n)
        if name == "controller" and "sample_period" in t:
            r["sample_period"] = float(t["sample_period"])
        out[name] = r
    return out


# ----------------------------------------------------------------------------------------------
# building foundation objects
# ----------------------------------------------------------------------------------------------
def _build_problem(res: dict, urdf: "_Urdf | None" = None):

    try:
        m = res["model"]
        if urdf is not None:
            manip = urdf.arm
            _URDF_MODELS[manip] = copy.deepcopy(m)
        else:
            links = tuple(Link(lk["mass"], lk["length"], lk["com"], lk["inertia"], lk["viscous"],
                               lk["coulomb"]) for lk in m["links"])
            manip = Manipulator(ChainDescription(links, m["gravity"], m["name"]))
        names = manip.parameter_names
        nominal = manip.theta.copy()
        unc = res["uncertainty"]
        unc_names = tuple(unc["absolute"])
        lo = np.array([unc["absolute"][u][0] for u in unc_names], dtype=float)
        hi = np.array([unc["absolute"][u][1] for u in unc_names], dtype=float)
        ties = com_ties(names, nominal, unc_names) if unc["tie_com"] else {}
        ties.update({k: (s, float(f)) for k, (s, f) in unc.get("ties", {}).items()})
        box = ParameterBox(names, nominal, unc_names, lo, hi, ties, unc["default_relative"])
        tr = res["trajectory"]
        traj = Trajectory(tuple(tr["q_d"]), tuple(tr["t_range"]), tr["periodic"])  # same key as
        # the check in _check_trajectory_numbers (cached); parse_expression reads ^ as **
        g = res["gains"]
        gains = Gains(g["kp"], g["kv"], g["k"] if not isinstance(g["k"], list) else tuple(g["k"]))
        ie = res["initial_error"]
        return Problem(manip, box, traj, gains, np.array(res["disturbance"]["bound"]),
                       np.array(ie["e"]), np.array(ie["de"]), name=res["name"])
    except ConfigError:
        raise
    except InputError as err:  # a check of the foundation the config layer did not anticipate
        raise ConfigError([err]) from None


@dataclass(frozen=True, eq=False)
class ResolvedConfig:
    """A validated config: the problem, the pipeline settings and the resolved dict.

    Attributes
    ----------
    problem : Problem
    resolved : dict
        The full resolved config (every default spelled out); JSON-serialisable.
    simulation, bound : dict
        Settings of the simulation validation and of the bound engine.
    source : str
        Where it came from (a path, an example name, ``"<dict>"`` or ``"<builtin paper>"``).
    """

    problem: Any
    resolved: dict
    source: str = "<dict>"
    #: how to run, never what: ``{"workers": int}`` from ``bound.workers`` (not in ``resolved``,
    #: so neither in the input hash nor in the certificate)
    execution: dict = field(default_factory=lambda: {"workers": 1})

    @property
    def simulation(self) -> dict:
        return self.resolved["simulation"]

    @property
    def bound(self) -> dict:
        return self.resolved["bound"]

    @property
    def input_hash(self) -> str:
        return input_hash(self.resolved)


def config_from_dict(d: dict, *, source: str = "<dict>",
                     base_dir: str | Path | None = None) -> ResolvedConfig:
    """Validate a raw config dict (as parsed from TOML) and build the problem.

    ``base_dir``: the directory a relative ``model.urdf`` path is taken from (:func:`load_config`
    passes the config file's directory; default: the current directory).

    Raises
    ------
    ConfigError
        With every problem found (each naming its field path).
    """
    res, urdf = _resolve(copy.deepcopy(d), None if base_dir is None else Path(base_dir))
    bnd = d.get("bound") if isinstance(d, dict) else None
    execution = {"workers": int(bnd.get("workers", 1)) if isinstance(bnd, dict) else 1}
    return ResolvedConfig(_build_problem(res, urdf), res, source, execution)


def problem_from_dict(d: dict):
    """The :class:`~rctc.problem.Problem` of a raw or resolved config dict (see :func:`config_from_dict`)."""
    return config_from_dict(d).problem


def _read_toml(path: Path) -> dict:
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError([InputError("config", "an existing TOML file or a shipped example name "
                                      f"({', '.join(example_names())})", str(path))]) from None
    except OSError as err:
        raise ConfigError([InputError("config", "a readable TOML file",
                                      f"{path} ({err.strerror})")]) from None
    try:
        return tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError([InputError("config", "a UTF-8 encoded TOML file", str(path))]) from None
    except tomllib.TOMLDecodeError as err:
        msg = str(err).replace("\n", " ")
        raise ConfigError([InputError("config", "valid TOML", str(path),
                                      f"TOML syntax error: {msg}")]) from None


#: shipped configs that live with their paper: name -> path inside the rctc package
_PAPER_CONFIGS = {"paper": ("papers", "ahmed_robust_ctc", "paper.toml")}


def _shipped_configs() -> dict[str, Path]:
    """Name -> path of every shipped config: ``rctc/examples/*.toml`` and the papers' setups."""
    root = resources.files("rctc")
    out = {p.name[:-5]: Path(str(p)) for p in root.joinpath("examples").iterdir()
           if p.name.endswith(".toml")}
    out.update({name: Path(str(root.joinpath(*parts))) for name, parts in _PAPER_CONFIGS.items()})
    return out


def example_names() -> list[str]:
    """Names of the shipped configs (``rctc/examples/*.toml`` and ``paper``, the paper's setup)."""
    return sorted(_shipped_configs())


def resolve_config_path(spec: str | Path) -> Path:
    """A config path: an existing file, or the name of a shipped example (``paper``, ...)."""
    p = Path(spec)
    if p.is_file():
        return p
    name = str(spec)
    name = name[:-5] if name.endswith(".toml") else name
    shipped = _shipped_configs()
    if re.fullmatch(r"[A-Za-z0-9_\-]+", name) and name in shipped:
        return shipped[name]
    return p  # _read_toml reports it


def load_config(path: str | Path, *, overrides: list[str] | None = None) -> ResolvedConfig:
    """Read, validate and resolve a TOML config (a path or a shipped example name).

    Parameters
    ----------
    overrides : list of str, optional
        ``"dotted.key=TOML value"`` assignments applied to the raw config before validation,
        e.g. ``"gains.k=[440.0, 81.0]"`` or ``"uncertainty.default_relative=0.05"``.
    """
    p = resolve_config_path(path)
    raw = _read_toml(p)
    if overrides:
        raw = apply_overrides(raw, overrides)
    return config_from_dict(raw, source=str(path), base_dir=p.parent)


def apply_overrides(raw: dict, overrides: list[str]) -> dict:
    """A copy of ``raw`` with ``"dotted.key=TOML value"`` assignments applied (``rctc certify --set``).

    Raises
    ------
    ConfigError
        An assignment that is not ``key=value`` or whose value is not a TOML value (each names
        ``--set``); the resulting config is validated as usual by :func:`config_from_dict`.
    """
    out = copy.deepcopy(raw)
    problems = []
    for item in overrides:
        if not isinstance(item, str) or "=" not in item:
            problems.append(InputError("--set", "KEY=VALUE with a dotted key, e.g. gains.k=40.0", item))
            continue
        key, _, text = item.partition("=")
        key = key.strip()
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", key):
            problems.append(InputError("--set", "a dotted key of letters, digits and _", key))
            continue
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            problems.append(InputError(f"--set {key}", "a TOML value (number, string in quotes, "
                                       "true/false, [array])", text))
            continue
        cur = out
        parts = key.split(".")
        for part in parts[:-1]:
            if not isinstance(cur.get(part, {}), dict):
                problems.append(InputError(f"--set {key}", f"{part} to be a table", cur.get(part)))
                break
            cur = cur.setdefault(part, {})
        else:
            cur[parts[-1]] = value
    if problems:
        raise ConfigError(problems)
    return out


def load_problem(path: str | Path):
    """The :class:`~rctc.problem.Problem` described by a TOML config file."""
    return load_config(path).problem


def paper_config(*, overrides: list[str] | None = None) -> ResolvedConfig:
    """The paper's setup (Section 5) as a resolved config (what ``rctc certify`` runs by default).

    The single source is the shipped ``rctc/papers/ahmed_robust_ctc/paper.toml`` (``rctc certify
    paper``); :meth:`rctc.problem.Problem.paper` is its problem.
    """
    d = _read_toml(_shipped_configs()["paper"])
    if overrides:
        d = apply_overrides(d, overrides)
    return config_from_dict(d, source="<builtin paper>")


_core.register_paper_source(lambda: paper_config().problem)


# ----------------------------------------------------------------------------------------------
# problem -> resolved dict; canonical JSON and hash
# ----------------------------------------------------------------------------------------------
def problem_to_dict(problem, *, simulation: dict | None = None, bound: dict | None = None,
                    description: str = "") -> dict:
    """The full resolved config of a problem (loads back with :func:`problem_from_dict`).

    Parameters
    ----------
    problem : Problem
    simulation, bound : dict, optional
        Pipeline settings (defaults: :data:`DEFAULT_SIMULATION`, :data:`DEFAULT_BOUND`).
    """
    manip, box = problem.manipulator, problem.box
    names = box.names
    nom = box.nominal
    if hasattr(manip, "chain"):                  # a URDF arm: its source, hash, joints, mapping
        if not np.array_equal(nom, manip.theta):
            raise InputError("box.nominal", "the manipulator's own parameters", list(map(float, nom)))
        model = _urdf_model_dict(manip)
        tie_com = False
    else:
        desc = manip.description
        links = [{"mass": float(lk.mass), "length": float(lk.length), "com": float(lk.com),
                  "inertia": float(lk.inertia), "viscous": float(lk.viscous),
                  "coulomb": float(lk.coulomb)} for lk in desc.links]
        model = {"name": desc.name, "gravity": float(desc.gravity), "links": links}
        tie_com = False
        if box.ties:
            expected = com_ties(names, nom, box.uncertain_names)
            if {k: (s, float(f)) for k, (s, f) in box.ties.items()} != expected:
                raise InputError("box.ties", "ties lc_i = (lc_i0/l_i0) l_i only (tie_com)", dict(box.ties))
            tie_com = True
        else:
            tie_com = not any(u.startswith("lc") for u in box.uncertain_names) and \
                not any(u.startswith("l") and not u.startswith("lc") for u in box.uncertain_names)
        if not np.allclose(nom, manip.theta, rtol=0, atol=0):
            raise InputError("box.nominal", "the manipulator's own parameters", list(map(float, nom)))
    absolute = {u: [float(a), float(b)] for u, a, b in zip(box.uncertain_names, box.lo, box.hi, strict=True)}
    order = [nm for nm in names if nm in absolute]
    # a box given by its bounds (no uniform width) records 0: every interval is in "absolute"
    unc = {"tie_com": tie_com, "params": order,
           "default_relative": 0.0 if box.default_relative is None else box.default_relative,
           "relative": {}, "absolute": {u: absolute[u] for u in order}}
    if hasattr(manip, "chain"):
        unc["ties"] = {k: [s, float(f)] for k, (s, f) in sorted(box.ties.items(),
                                                                 key=lambda kv: names.index(kv[0]))}
    g = problem.gains
    traj = problem.trajectory
    sim = dict(DEFAULT_SIMULATION)
    sim.update(simulation or {})
    if sim["t_final"] is None:
        sim["t_final"] = float(traj.t_range[1] - traj.t_range[0])
    bnd = dict(DEFAULT_BOUND)
    bnd.update(bound or {})
    return {
        "name": str(getattr(problem, "name", "problem")),
        "description": description,
        "model": model,
        "uncertainty": unc,
        "trajectory": {"q_d": list(traj.expressions), "t_range": [float(x) for x in traj.t_range],
                       "periodic": bool(traj.periodic)},
        "disturbance": {"bound": [float(x) for x in problem.disturbance_bound]},
        "initial_error": {"e": [float(x) for x in problem.e0], "de": [float(x) for x in problem.de0]},
        "gains": {"kp": float(g.kp), "kv": float(g.kv), "gamma": float(g.gamma),
                  "k": [float(x) for x in g.k] if g.per_joint else float(g.k)},
        "simulation": sim,
        "bound": bnd,
    }


#: the resolved model dict of every URDF arm built from a config (how its URDF was named: the
#: path as written, relative to the config file; problem_to_dict records it)
_URDF_MODELS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _urdf_model_dict(arm) -> dict:
    """The resolved model dict of a URDF arm (the config's own, or one from the chain: its
    path, or ``robot`` for a named robot)."""
    if arm in _URDF_MODELS:
        out = copy.deepcopy(_URDF_MODELS[arm])
    else:
        chain = arm.chain
        src = chain.source
        out = {"name": arm.name}
        out.update({"robot": src[len("robot:"):]} if src.startswith("robot:") else {"urdf": src})
        out.update({"sha256": chain.sha256, "tip": chain.tip, "lock": list(chain.locked),
                    "joints": list(chain.joint_names), "payload": bool(arm.payload),
                    "offsets": list(arm.offsets)})
    names = arm.parameter_names
    th = [float(x) for x in arm.theta]
    out["gravity"] = th[names.index("g")]
    out["friction"] = {"viscous": [th[names.index(f"v{i}")] for i in range(1, arm.n + 1)],
                       "coulomb": [th[names.index(f"p{i}")] for i in range(1, arm.n + 1)]}
    out["parameters"] = dict(zip(names, th, strict=True))
    out["mapping"] = parameter_mapping(arm)
    return out


def config_to_dict(cfg: ResolvedConfig) -> dict:
    """The resolved dict of a :class:`ResolvedConfig` (a deep copy)."""
    return copy.deepcopy(cfg.resolved)


def input_hash(resolved: dict) -> str:
    """``"sha256:<hex>"`` of the canonical JSON (:func:`rctc.jsonio.canonical_json`) of a
    resolved config."""
    return sha256_of(resolved)
