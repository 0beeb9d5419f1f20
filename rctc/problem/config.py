"""TOML configuration of a certification problem: strict validation, resolution and round trip.

A config describes everything :func:`rctc.certificate.certify` needs: the model (a built-in name or a
chain of links), the nominal parameters, the uncertainty box, the desired trajectory, the
disturbance bound, the initial error set, the gains, and the settings of the bound engine and of
the simulation validation.  Units: SI (kg, m, kg m², N m s/rad, N m, rad, rad/s, s).

Validation is strict and collects **every** problem before raising once (:class:`ConfigError`):
unknown keys, wrong types, missing fields, non-physical values (negative masses, an inverted box,
``relative >= 1``), non-finite numbers (TOML ``inf``/``nan``), ``gamma != kp/kv`` (eq. 30 of the
paper, which the proof needs), and malformed TOML.  Every problem names its field path, e.g.
``gains.kv`` or ``model.links[1].mass``, what was expected and what was received.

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
                    numerical failure, exit 3, never a different verdict); seed (integer >= 0)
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
import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rctc.budgets import DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET, MAX_WORK_BUDGET
from rctc.errors import ConfigError, InputError
from rctc.expr import parse_expression
from rctc.jsonio import canonical_json, sha256_of
from rctc.model.planar import ChainDescription, Link, Manipulator, paper_arm
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory, com_ties, trajectory_problems

__all__ = [
    "ResolvedConfig", "BUILTIN_MODELS", "DEFAULT_SIMULATION", "DEFAULT_BOUND",
    "load_config", "load_problem", "config_from_dict", "problem_from_dict", "problem_to_dict",
    "config_to_dict", "canonical_json", "input_hash", "resolve_config_path", "example_names",
    "paper_config", "apply_overrides",
]

_PARAM_KINDS = ("m", "l", "lc", "I", "v", "p")
_LINK_FIELDS = {"mass": "m", "length": "l", "com": "lc", "inertia": "I", "viscous": "v",
                "coulomb": "p"}
_MAX_LINKS = 6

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
#: largest accepted bound.time_limit [s]
MAX_TIME_LIMIT = 86400.0

#: accepted ranges of the physical numbers: field kind -> (lower, upper, lower included?)
RANGES: dict[str, tuple[float, float, bool]] = {
    "mass": (0.0, 1e6, False),        # kg
    "length": (0.0, 1e3, False),      # m
    "com": (0.0, 1e3, True),          # m
    "inertia": (0.0, 1e6, True),      # kg m^2
    "viscous": (0.0, 1e6, True),      # N m s/rad
    "coulomb": (0.0, 1e6, True),      # N m
    "gravity": (0.0, 1e3, True),      # m/s^2
    "gain": (0.0, 1e9, False),        # kp, kv
    "robust_gain": (0.0, 1e9, True),  # k [N m]
    "disturbance": (0.0, 1e9, True),  # N m
    "initial_e": (0.0, 10.0, True),   # rad
    "initial_de": (0.0, 1e3, True),   # rad/s
    "time": (-1e6, 1e6, True),        # s (t_range ends)
}
_KIND_OF_PARAM = {"m": "mass", "l": "length", "lc": "com", "I": "inertia", "v": "viscous",
                  "p": "coulomb", "g": "gravity"}
#: largest accepted trajectory horizon t1 - t0 and simulation.t_final [s]
MAX_HORIZON = 1e6
_SIM_DISTURBANCES = ("worst_case", "sin", "none")


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


MISSING = _Missing()


def _builtin_paper_arm():
    return paper_arm().description


def _builtin_paper_arm_rods():
    """The paper's masses, lengths and friction with uniform rods (lc = l/2, I = m l^2 / 12)."""
    m, ln = (10.0, 2.0), (1.1, 0.8)
    links = tuple(Link(mi, li, li / 2, mi * li * li / 12.0, 10.0, 30.0)
                  for mi, li in zip(m, ln, strict=True))
    return ChainDescription(links, 9.81, "paper_arm_rods")


BUILTIN_MODELS: dict[str, Callable] = {
    "paper_arm": _builtin_paper_arm,
    "paper_arm_rods": _builtin_paper_arm_rods,
}


# ----------------------------------------------------------------------------------------------
# small typed readers that record problems instead of raising
# ----------------------------------------------------------------------------------------------
class _Collector:
    def __init__(self):
        self.problems: list[InputError] = []

    def add(self, field_: str, expected: str, received: Any, hint: str | None = None) -> None:
        self.problems.append(InputError(field_, expected, received, hint))

    def raise_if_any(self) -> None:
        if self.problems:
            raise ConfigError(self.problems)


def _typename(x: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(x), type(x).__name__)


def _table(c: _Collector, path: str, value: Any, allowed: dict[str, bool]) -> dict | None:
    """Check a table: a dict with only ``allowed`` keys, all required ones present.

    ``allowed`` maps key -> required.  Returns the dict (or None if it is not a table).
    """
    if not isinstance(value, dict):
        c.add(path or "config", "a table", value if not isinstance(value, dict) else _typename(value))
        return None
    for key in value:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f"did you mean '{close[0]}'?" if close else None
            c.add(_join(path, key), f"no unknown key (allowed in [{path or 'top level'}]: "
                  f"{', '.join(allowed)})", key, hint)
    for key, req in allowed.items():
        if req and key not in value:
            c.add(_join(path, key), "a value (required field)", MISSING)
    return value


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


def _number(c: _Collector, path: str, value: Any, *, positive=False, nonnegative=False,
            below: float | None = None, what: str | None = None) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        c.add(path, what or "a number", value)
        return None
    x = float(value)
    if not math.isfinite(x):
        c.add(path, "a finite number", value)
        return None
    if positive and not x > 0:
        c.add(path, what or "a positive number", value)
        return None
    if nonnegative and not x >= 0:
        c.add(path, what or "a non-negative number", value)
        return None
    if below is not None and not x < below:
        c.add(path, what or f"a number < {below}", value)
        return None
    return x


def _fmt(x: float) -> str:
    return f"{x:g}".replace("e+0", "e").replace("e+", "e")


def _range_text(kind: str) -> str:
    lo, hi, closed = RANGES[kind]
    return f"a number in {'[' if closed else '('}{_fmt(lo)}, {_fmt(hi)}]"


def _in_range(kind: str, x: float) -> bool:
    lo, hi, closed = RANGES[kind]
    return (x >= lo if closed else x > lo) and x <= hi


def _ranged(c: _Collector, path: str, value: Any, kind: str) -> float | None:
    """A finite number in the accepted range of ``kind`` (see :data:`RANGES`)."""
    x = _number(c, path, value, what=_range_text(kind))
    if x is None:
        return None
    lo, hi, closed = RANGES[kind]
    if not (x >= lo if closed else x > lo):
        what = ("a positive number" if lo == 0 and not closed else
                "a non-negative number" if lo == 0 else f"a number >= {_fmt(lo)}")
        c.add(path, f"{what} (accepted range {_range_text(kind)[12:]})", value)
        return None
    if not x <= hi:
        c.add(path, _range_text(kind), value,
              "outside the accepted range (not physically meaningful; it would overflow the numerics)")
        return None
    return x


def _integer(c: _Collector, path: str, value: Any, *, minimum: int = 0) -> int | None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        c.add(path, f"an integer >= {minimum}", value)
        return None
    return int(value)


def _boolean(c: _Collector, path: str, value: Any) -> bool | None:
    if not isinstance(value, bool):
        c.add(path, "true or false", value)
        return None
    return value


def _string(c: _Collector, path: str, value: Any, *, choices=None) -> str | None:
    if not isinstance(value, str):
        c.add(path, "a string" if choices is None else f"one of {list(choices)}", value)
        return None
    if choices is not None and value not in choices:
        c.add(path, f"one of {list(choices)}", value)
        return None
    return value


def _per_joint(c: _Collector, path: str, value: Any, n: int | None, *, positive=False,
               nonnegative=True, kind: str | None = None) -> float | list | None:
    """A number or a list of ``n`` numbers; returns a float or a list of floats."""
    def one(p, v):
        if kind is not None:
            return _ranged(c, p, v, kind)
        return _number(c, p, v, positive=positive, nonnegative=nonnegative)

    if isinstance(value, list):
        if n is not None and len(value) != n:
            c.add(path, f"a number or a list of {n} numbers (one per joint)", value)
            return None
        if len(value) == 0:
            c.add(path, "a number or a non-empty list of numbers", value)
            return None
        out = [one(f"{path}[{i}]", v) for i, v in enumerate(value)]
        return None if any(o is None for o in out) else out
    return one(path, value)


def _expand(x: float | list, n: int) -> list[float]:
    return [float(v) for v in x] if isinstance(x, list) else [float(x)] * n


def _check_expression(c: _Collector, path: str, s: Any) -> str | None:
    """A trajectory expression: parsed by the safe parser (never evaluated as code)."""
    if not isinstance(s, str):
        c.add(path, "a string expression in t, e.g. \"sin(2*pi*t)\"", s)
        return None
    try:
        parse_expression(s, field=path)
    except InputError as err:
        c.problems.append(err)
        return None
    return s


# ----------------------------------------------------------------------------------------------
# resolution: raw dict -> fully spelled-out resolved dict (no foundation objects yet)
# ----------------------------------------------------------------------------------------------
_TOP = {"name": False, "description": False, "model": True, "uncertainty": True,
        "trajectory": True, "disturbance": True, "initial_error": False, "gains": True,
        "simulation": False, "bound": False}


def _resolve_model(c: _Collector, raw: Any) -> dict | None:
    t = _table(c, "model", raw, {"builtin": False, "links": False, "name": False, "gravity": False,
                                 "parameters": False})
    if t is None:
        return None
    has_b, has_l = "builtin" in t, "links" in t
    if has_b == has_l:
        c.add("model", "exactly one of 'builtin' (a name) or 'links' (a list of [[model.links]])",
              sorted(k for k in t if k in ("builtin", "links")) or MISSING)
        return None
    links: list[dict] | None = None
    name = "chain"
    gravity = 9.81
    if has_b:
        b = _string(c, "model.builtin", t["builtin"], choices=tuple(BUILTIN_MODELS))
        if b is None:
            return None
        desc = BUILTIN_MODELS[b]()
        name, gravity = b, float(desc.gravity)
        links = [{"mass": lk.mass, "length": lk.length, "com": lk.com, "inertia": lk.inertia,
                  "viscous": lk.viscous, "coulomb": lk.coulomb} for lk in desc.links]
    else:
        raw_links = t["links"]
        if not isinstance(raw_links, list) or not raw_links:
            c.add("model.links", "a non-empty array of tables ([[model.links]])", raw_links)
            return None
        if len(raw_links) > _MAX_LINKS:
            c.add("model.links", f"at most {_MAX_LINKS} links", len(raw_links))
            return None
        links = []
        ok = True
        for i, lk in enumerate(raw_links):
            p = f"model.links[{i}]"
            lt = _table(c, p, lk, {"mass": True, "length": True, "com": False, "inertia": False,
                                   "viscous": False, "coulomb": False})
            if lt is None:
                ok = False
                continue
            m = _ranged(c, f"{p}.mass", lt["mass"], "mass") if "mass" in lt else None
            ln = _ranged(c, f"{p}.length", lt["length"], "length") if "length" in lt else None
            com = _ranged(c, f"{p}.com", lt["com"], "com") if "com" in lt else ln
            vals = {k: (_ranged(c, f"{p}.{k}", lt[k], k) if k in lt else 0.0)
                    for k in ("inertia", "viscous", "coulomb")}
            if None in (m, ln, com) or None in vals.values():
                ok = False
                continue
            links.append({"mass": m, "length": ln, "com": com, **vals})
        if not ok:
            return None
    if "name" in t:
        nm = _string(c, "model.name", t["name"])
        if nm is not None:
            name = nm
    if "gravity" in t:
        g = _ranged(c, "model.gravity", t["gravity"], "gravity")
        if g is not None:
            gravity = g
    n = len(links)
    if "parameters" in t:
        pt = t["parameters"]
        names = _param_names(n)
        if not isinstance(pt, dict):
            c.add("model.parameters", "a table of parameter name = value", pt)
        else:
            for key, val in pt.items():
                p = f"model.parameters.{key}"
                if key not in names:
                    close = difflib.get_close_matches(str(key), list(names), n=1)
                    c.add(p, f"a parameter name among {list(names)}", key,
                          f"did you mean '{close[0]}'?" if close else None)
                    continue
                x = _ranged(c, p, val, _KIND_OF_PARAM[_split_name(key)[0] if key != "g" else "g"])
                if x is None:
                    continue
                if key == "g":
                    gravity = x
                    continue
                kind, idx = _split_name(key)
                fld = {v: k for k, v in _LINK_FIELDS.items()}[kind]
                links[idx - 1][fld] = x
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


def _lower_ok(name: str, lo: float) -> bool:
    if name[0] in "mg" or (name[0] == "l" and not name.startswith("lc")):
        return lo > 0
    return lo >= 0


def _resolve_uncertainty(c: _Collector, raw: Any, model: dict | None) -> dict | None:
    t = _table(c, "uncertainty", raw, {"default_relative": False, "params": False, "tie_com": False,
                                       "relative": False, "absolute": False})
    if t is None:
        return None
    tie_com = _boolean(c, "uncertainty.tie_com", t["tie_com"]) if "tie_com" in t else True
    default_rel = 0.15
    if "default_relative" in t:
        default_rel = _number(c, "uncertainty.default_relative", t["default_relative"],
                              nonnegative=True, below=1.0, what="a number in [0, 1)")
    if model is None or tie_com is None or default_rel is None:
        return None
    n = len(model["links"])
    names = _param_names(n)
    nom = _nominal_of(model)

    def check_name(p: str, key: Any) -> bool:
        if not isinstance(key, str) or key not in names:
            close = difflib.get_close_matches(str(key), list(names), n=1)
            c.add(p, f"a parameter name among {list(names)}", key,
                  f"did you mean '{close[0]}'?" if close else None)
            return False
        if tie_com and key.startswith("lc"):
            c.add(p, "no centre-of-mass entry while uncertainty.tie_com = true (lc_i moves with l_i)",
                  key, "set tie_com = false to give lc its own interval")
            return False
        return True

    ok = True
    if "params" in t:
        pl = t["params"]
        if not isinstance(pl, list):
            c.add("uncertainty.params", "a list of parameter names", pl)
            return None
        params = []
        for i, key in enumerate(pl):
            if check_name(f"uncertainty.params[{i}]", key):
                if key in params:
                    c.add(f"uncertainty.params[{i}]", "distinct names", key)
                    ok = False
                params.append(key)
            else:
                ok = False
    else:
        params = _default_params(model, tie_com)
    intervals: dict[str, list[float]] = {}
    for p in params:
        intervals[p] = [nom[p] * (1 - default_rel), nom[p] * (1 + default_rel)]
    if "relative" in t:
        rt = t["relative"]
        if not isinstance(rt, dict):
            c.add("uncertainty.relative", "a table of parameter name = relative half-width", rt)
            ok = False
        else:
            for key, val in rt.items():
                p = f"uncertainty.relative.{key}"
                if not check_name(p, key):
                    ok = False
                    continue
                r = _number(c, p, val, nonnegative=True, below=1.0, what="a number in [0, 1)")
                if r is None:
                    ok = False
                    continue
                intervals[key] = [nom[key] * (1 - r), nom[key] * (1 + r)]
    if "absolute" in t:
        at = t["absolute"]
        if not isinstance(at, dict):
            c.add("uncertainty.absolute", "a table of parameter name = [lower, upper]", at)
            ok = False
        else:
            for key, val in at.items():
                p = f"uncertainty.absolute.{key}"
                if not check_name(p, key):
                    ok = False
                    continue
                if "relative" in t and isinstance(t["relative"], dict) and key in t["relative"]:
                    c.add(p, "one of uncertainty.relative or uncertainty.absolute per parameter",
                          key)
                    ok = False
                    continue
                if not isinstance(val, list) or len(val) != 2:
                    c.add(p, "[lower, upper] (two numbers)", val)
                    ok = False
                    continue
                lo = _number(c, f"{p}[0]", val[0])
                hi = _number(c, f"{p}[1]", val[1])
                if lo is None or hi is None:
                    ok = False
                    continue
                if lo > hi:
                    c.add(p, "lower <= upper (a non-empty interval)", val)
                    ok = False
                    continue
                if not _lower_ok(key, lo):
                    c.add(f"{p}[0]", "a positive lower bound" if key[0] in "mlg" and not
                          key.startswith("lc") else "a non-negative lower bound", val[0],
                          "masses, lengths and gravity are > 0; friction, inertia, com >= 0")
                    ok = False
                    continue
                kind = _KIND_OF_PARAM[_split_name(key)[0] if key != "g" else "g"]
                if not _in_range(kind, hi):
                    c.add(f"{p}[1]", f"an upper bound in the range of {key}: {_range_text(kind)}",
                          val[1], "outside the accepted range (it would overflow the numerics)")
                    ok = False
                    continue
                intervals[key] = [lo, hi]
    if not ok:
        return None
    order = [nm for nm in names if nm in intervals]
    absolute = {nm: [float(intervals[nm][0]), float(intervals[nm][1])] for nm in order}
    return {"tie_com": bool(tie_com), "default_relative": float(default_rel), "params": order,
            "relative": {}, "absolute": absolute}


def _resolve_trajectory(c: _Collector, raw: Any, n: int | None) -> dict | None:
    t = _table(c, "trajectory", raw, {"q_d": True, "t_range": True, "periodic": False})
    if t is None:
        return None
    ok = True
    q_d = None
    if "q_d" in t:
        v = t["q_d"]
        if not isinstance(v, list) or (n is not None and len(v) != n) or not v:
            c.add("trajectory.q_d", f"a list of {n if n else 'n'} expression strings (one per joint)", v)
            ok = False
        else:
            q_d = [_check_expression(c, f"trajectory.q_d[{i}]", s) for i, s in enumerate(v)]
            ok = ok and all(x is not None for x in q_d)
    tr = None
    if "t_range" in t:
        v = t["t_range"]
        if not isinstance(v, list) or len(v) != 2:
            c.add("trajectory.t_range", "[t0, t1] (two numbers, t0 < t1)", v)
            ok = False
        else:
            a = _ranged(c, "trajectory.t_range[0]", v[0], "time")
            b = _ranged(c, "trajectory.t_range[1]", v[1], "time")
            if a is None or b is None:
                ok = False
            elif not b > a:
                c.add("trajectory.t_range", "t0 < t1", v)
                ok = False
            elif not b - a <= MAX_HORIZON:
                c.add("trajectory.t_range", f"t1 - t0 in (0, {MAX_HORIZON:g}] s", v)
                ok = False
            else:
                tr = [a, b]
    periodic = _boolean(c, "trajectory.periodic", t["periodic"]) if "periodic" in t else False
    if not ok or periodic is None or q_d is None or tr is None:
        return None
    return {"q_d": q_d, "t_range": tr, "periodic": periodic}


def _check_trajectory_numbers(c: _Collector, traj: dict) -> None:
    """Rigorous finiteness of q_d .. d3q_d on t_range and, when claimed, proved periodicity
    (the checks of :class:`rctc.problem.Trajectory`, collected as field errors)."""
    c.problems.extend(trajectory_problems(tuple(traj["q_d"]), tuple(traj["t_range"]),
                                          traj["periodic"]))


def _resolve_disturbance(c: _Collector, raw: Any, n: int | None) -> list | None:
    t = _table(c, "disturbance", raw, {"bound": True})
    if t is None or "bound" not in t:
        return None
    v = _per_joint(c, "disturbance.bound", t["bound"], n, kind="disturbance")
    return None if v is None or n is None else _expand(v, n)


def _resolve_initial(c: _Collector, raw: Any, n: int | None) -> dict | None:
    if raw is None:
        return None if n is None else {"e": [0.0] * n, "de": [0.0] * n}
    t = _table(c, "initial_error", raw, {"e": False, "de": False})
    if t is None:
        return None
    out = {}
    for k in ("e", "de"):
        v = (_per_joint(c, f"initial_error.{k}", t[k], n, kind=f"initial_{k}") if k in t
             else 0.0)
        if v is None or n is None:
            return None
        out[k] = _expand(v, n)
    return out


def _resolve_gains(c: _Collector, raw: Any, n: int | None) -> dict | None:
    t = _table(c, "gains", raw, {"kp": True, "kv": True, "k": True, "gamma": False})
    if t is None:
        return None
    kp = _ranged(c, "gains.kp", t["kp"], "gain") if "kp" in t else None
    kv = _ranged(c, "gains.kv", t["kv"], "gain") if "kv" in t else None
    k = _per_joint(c, "gains.k", t["k"], n, kind="robust_gain") if "k" in t else None
    gamma = None
    if "gamma" in t:
        gamma = _number(c, "gains.gamma", t["gamma"], positive=True)
        if gamma is None:
            return None
        if kp is not None and kv is not None and abs(gamma - kp / kv) > 1e-12 * (kp / kv):
            c.add("gains.gamma", f"kp/kv = {kp / kv!r} (eq. 30: kv^-1 kp = gamma)", t["gamma"],
                  "omit gamma or make kp = gamma*kv")
            return None
    if kp is None or kv is None or k is None:
        return None
    return {"kp": kp, "kv": kv, "k": k, "gamma": kp / kv}


def _resolve_simulation(c: _Collector, raw: Any, traj: dict | None) -> dict | None:
    out = dict(DEFAULT_SIMULATION)
    if raw is not None:
        t = _table(c, "simulation", raw, {k: False for k in DEFAULT_SIMULATION})
        if t is None:
            return None
        readers = {
            "enabled": lambda p, v: _boolean(c, p, v),
            "t_final": lambda p, v: _number(c, p, v, positive=True, below=MAX_HORIZON * (1 + 1e-15),
                                            what=f"a number in (0, {MAX_HORIZON:g}] s"),
            "dt": lambda p, v: _number(c, p, v, positive=True),
            "max_vertices": lambda p, v: _integer(c, p, v, minimum=0),
            "random_samples": lambda p, v: _integer(c, p, v, minimum=0),
            "seed": lambda p, v: _integer(c, p, v, minimum=0),
            "disturbance": lambda p, v: _string(c, p, v, choices=_SIM_DISTURBANCES),
            "s_tolerance": lambda p, v: v if v == "auto" else _number(
                c, p, v, positive=True, what='a positive number or "auto"'),
            "control_update": lambda p, v: _string(c, p, v, choices=("stage", "zoh")),
            "rho_tolerance": lambda p, v: _number(c, p, v, nonnegative=True, below=1.0,
                                                  what="a number in [0, 1)"),
        }
        for key, val in t.items():
            if key in readers:
                x = readers[key](f"simulation.{key}", val)
                if x is None:
                    return None
                out[key] = x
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


def _resolve_bound(c: _Collector, raw: Any) -> dict | None:
    out = dict(DEFAULT_BOUND)
    if raw is None:
        return out
    if isinstance(raw, dict) and "time_budget" in raw:
        c.add("bound.time_budget", "no time_budget (removed: verdicts must not depend on the "
              "machine's speed)", raw["time_budget"],
              "renamed: bound.work_budget (box evaluations per objective, deterministic) and "
              "bound.time_limit (seconds, outer abort)")
        raw = {k: v for k, v in raw.items() if k != "time_budget"}
        bad = True
    else:
        bad = False
    t = _table(c, "bound", raw, {k: False for k in DEFAULT_BOUND})
    if t is None:
        return None
    if "rel_gap" in t:
        x = _number(c, "bound.rel_gap", t["rel_gap"], positive=True, below=1.0 + 1e-300,
                    what="a number in (0, 1]")
        if x is None:
            return None
        out["rel_gap"] = x
    if "work_budget" in t:
        v = t["work_budget"]
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_WORK_BUDGET:
            c.add("bound.work_budget", f"an integer in [1, {MAX_WORK_BUDGET}] (box evaluations "
                  "per objective)", v)
            return None
        out["work_budget"] = int(v)
    if "time_limit" in t:
        x = _number(c, "bound.time_limit", t["time_limit"], positive=True,
                    what=f"a number of seconds in (0, {MAX_TIME_LIMIT:g}]")
        if x is None:
            return None
        if x > MAX_TIME_LIMIT:
            c.add("bound.time_limit", f"a number of seconds in (0, {MAX_TIME_LIMIT:g}]",
                  t["time_limit"])
            return None
        out["time_limit"] = x
    if "seed" in t:
        x = _integer(c, "bound.seed", t["seed"], minimum=0)
        if x is None:
            return None
        out["seed"] = x
    return None if bad else out


def _resolve(raw: Any) -> dict:
    c = _Collector()
    top = _table(c, "", raw, _TOP)
    if top is None:
        c.raise_if_any()
    name = "config"
    if "name" in top:
        name = _string(c, "name", top["name"]) or name
    description = ""
    if "description" in top:
        description = _string(c, "description", top["description"]) or ""
    model = _resolve_model(c, top["model"]) if "model" in top else None
    n = len(model["links"]) if model is not None else None
    unc = _resolve_uncertainty(c, top["uncertainty"], model) if "uncertainty" in top else None
    traj = _resolve_trajectory(c, top["trajectory"], n) if "trajectory" in top else None
    dist = _resolve_disturbance(c, top["disturbance"], n) if "disturbance" in top else None
    init = _resolve_initial(c, top.get("initial_error"), n)
    gains = _resolve_gains(c, top["gains"], n) if "gains" in top else None
    sim = _resolve_simulation(c, top.get("simulation"), traj)
    bnd = _resolve_bound(c, top.get("bound"))
    if traj is not None:
        _check_trajectory_numbers(c, traj)
    c.raise_if_any()
    return {"name": name, "description": description, "model": model, "uncertainty": unc,
            "trajectory": traj, "disturbance": {"bound": dist}, "initial_error": init,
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
    return ResolvedConfig(_build_problem(res), res, source)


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
    absolute = {u: [float(a), float(b)] for u, a, b in zip(box.uncertain_names, box.lo, box.hi)}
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
