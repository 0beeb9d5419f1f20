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
    [model.parameters]   name = value overrides of the nominal parameters (m1, l2, lc1, I1, v1, p1, g),
                    same ranges
    [uncertainty]*  default_relative (in [0, 1), default 0.15) applied to params (default: every
                    m, l, v, p and every non-zero I); tie_com (default true: lc_i = (lc_i0/l_i0) l_i);
                    [uncertainty.relative] name = r;  [uncertainty.absolute] name = [lower, upper]
                    (bounds in the parameter's range above)
    [trajectory]*   q_d* (one expression in t per joint, parsed by rctc.expr.parse_expression:
                    numbers, t, pi, E, + - * / ** (^ means **), sin cos tan exp log sqrt sinh cosh
                    tanh asin acos atan (abs parses but is rejected: not smooth); no other
                    names, nothing evaluated as code; q_d and its
                    first three derivatives must be provably finite on t_range (arb bisection)),
                    t_range* = [t0, t1] (|t0|, |t1| <= 1e6 s, 0 < t1 - t0 <= 1e6 s),
                    periodic (default false; if true, q_d(t + t1 - t0) == q_d(t) must be proved
                    symbolically, else the config is rejected, with a counterexample time if found)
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
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory, com_ties, trajectory_problems
from rctc.problem.structure import structural_problems

__all__ = [
    "ResolvedConfig", "BUILTIN_MODELS", "DEFAULT_SIMULATION", "DEFAULT_BOUND",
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
    t0 < t1 and the horizon; then rigorous finiteness and proved periodicity."""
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


def _resolve_bound(t: dict) -> dict:
    out = dict(DEFAULT_BOUND)
    out.update({k: float(v) if k in ("rel_gap", "time_limit") else int(v) for k, v in t.items()
                if k not in _EXECUTION_KEYS})
    return out


def _resolve(raw: Any) -> dict:
    """Schema first (every structural problem), then the physics checks of the sections whose
    structure is valid; every problem is raised at once (ConfigError)."""
    c = _Collector()
    problems, bad = structural_problems(raw)
    c.problems.extend(problems)
    if not isinstance(raw, dict):
        c.raise_if_any()

    def section(key: str, default: Any = None) -> Any:
        return None if key in bad else raw.get(key, default)

    model = _resolve_model(c, raw["model"]) if section("model") is not None else None
    n = len(model["links"]) if model is not None else None
    unc = _resolve_uncertainty(c, raw["uncertainty"], model) if section("uncertainty") is not None else None
    traj = _resolve_trajectory(c, raw["trajectory"], n) if section("trajectory") is not None else None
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
    c.raise_if_any()
    return {"name": raw.get("name") or "config", "description": raw.get("description", ""),
            "model": model, "uncertainty": unc, "trajectory": traj,
            "disturbance": {"bound": _expand(dist, n)},
            "initial_error": {k: _expand(v, n) for k, v in init.items()},
            "gains": gains, "simulation": sim, "bound": bnd}


# ----------------------------------------------------------------------------------------------
# building foundation objects
# ----------------------------------------------------------------------------------------------
def _build_problem(res: dict):

    try:
        m = res["model"]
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


def config_from_dict(d: dict, *, source: str = "<dict>") -> ResolvedConfig:
    """Validate a raw config dict (as parsed from TOML) and build the problem.

    Raises
    ------
    ConfigError
        With every problem found (each naming its field path).
    """
    res = _resolve(copy.deepcopy(d))
    bnd = d.get("bound") if isinstance(d, dict) else None
    execution = {"workers": int(bnd.get("workers", 1)) if isinstance(bnd, dict) else 1}
    return ResolvedConfig(_build_problem(res), res, source, execution)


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
    return config_from_dict(raw, source=str(path))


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
    desc = manip.description
    links = [{"mass": float(lk.mass), "length": float(lk.length), "com": float(lk.com),
              "inertia": float(lk.inertia), "viscous": float(lk.viscous),
              "coulomb": float(lk.coulomb)} for lk in desc.links]
    names = box.names
    nom = box.nominal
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
        "model": {"name": desc.name, "gravity": float(desc.gravity), "links": links},
        # a box given by its bounds (no uniform width) records 0: every interval is in "absolute"
        "uncertainty": {"tie_com": tie_com, "params": order,
                        "default_relative": 0.0 if box.default_relative is None else box.default_relative,
                        "relative": {}, "absolute": {u: absolute[u] for u in order}},
        "trajectory": {"q_d": list(traj.expressions), "t_range": [float(x) for x in traj.t_range],
                       "periodic": bool(traj.periodic)},
        "disturbance": {"bound": [float(x) for x in problem.disturbance_bound]},
        "initial_error": {"e": [float(x) for x in problem.e0], "de": [float(x) for x in problem.de0]},
        "gains": {"kp": float(g.kp), "kv": float(g.kv), "gamma": float(g.gamma),
                  "k": [float(x) for x in g.k] if g.per_joint else float(g.k)},
        "simulation": sim,
        "bound": bnd,
    }


def config_to_dict(cfg: ResolvedConfig) -> dict:
    """The resolved dict of a :class:`ResolvedConfig` (a deep copy)."""
    return copy.deepcopy(cfg.resolved)


def input_hash(resolved: dict) -> str:
    """``"sha256:<hex>"`` of the canonical JSON (:func:`rctc.jsonio.canonical_json`) of a
    resolved config."""
    return sha256_of(resolved)
