"""Config validation (issue 7): malformed configs through the CLI entry point, round trip, hash.

Every malformed config must give exit code 2 with a one-line message on stderr that names the
offending field, no traceback, and no output file (the certificate is written only at the end).
"""
from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest
from _tomlw import dumps

from rctc.cli import main
from rctc.errors import ConfigError, InputError
from rctc.problem.config import (
    config_from_dict,
    example_names,
    input_hash,
    load_config,
    paper_config,
    problem_from_dict,
    problem_to_dict,
)
from rctc.problem.core import Problem

BASE = {
    "name": "t",
    "model": {"links": [
        {"mass": 10.0, "length": 1.1, "viscous": 10.0, "coulomb": 30.0},
        {"mass": 2.0, "length": 0.8, "viscous": 10.0, "coulomb": 30.0}]},
    "uncertainty": {"default_relative": 0.15, "tie_com": True},
    "trajectory": {"q_d": ["sin(2*pi*t)", "sin(2*pi*t)"], "t_range": [0.0, 1.0], "periodic": True},
    "disturbance": {"bound": 1.0},
    "initial_error": {"e": 0.0, "de": 0.0},
    "gains": {"kp": 5.0, "kv": 3.0, "k": 15.0},
    "simulation": {"t_final": 1.0, "dt": 1e-3},
    "bound": {"rel_gap": 0.01, "work_budget": 20000, "time_limit": 600.0},
}


def _set(d, path, value):
    """Set (or delete with value=DEL) a dotted path with [i] indices in a nested dict."""
    keys = []
    for part in path.split("."):
        if "[" in part:
            name, idx = part[:-1].split("[")
            keys += [name, int(idx)]
        else:
            keys.append(part)
    cur = d
    for k in keys[:-1]:
        cur = cur[k]
    if value is DEL:
        del cur[keys[-1]]
    else:
        cur[keys[-1]] = value


DEL = object()

# (case id, mutations [(path, value)], field that the message must name)
CASES = [
    ("missing-model", [("model", DEL)], "model"),
    ("missing-gains", [("gains", DEL)], "gains"),
    ("missing-kp", [("gains.kp", DEL)], "gains.kp"),
    ("missing-q_d", [("trajectory.q_d", DEL)], "trajectory.q_d"),
    ("missing-t_range", [("trajectory.t_range", DEL)], "trajectory.t_range"),
    ("missing-disturbance", [("disturbance", DEL)], "disturbance"),
    ("missing-uncertainty", [("uncertainty", DEL)], "uncertainty"),
    ("missing-link-mass", [("model.links[0].mass", DEL)], "model.links[0].mass"),
    ("unknown-top-key", [("gainz", {"kp": 1.0})], "gainz"),
    ("unknown-gains-key", [("gains.kd", 3.0)], "gains.kd"),
    ("unknown-link-key", [("model.links[0].masss", 3.0)], "model.links[0].masss"),
    ("unknown-builtin", [("model", {"builtin": "puma560"})], "model.builtin"),
    ("builtin-and-links", [("model.builtin", "paper_arm")], "model"),
    ("kp-string", [("gains.kp", "5")], "gains.kp"),
    ("kv-bool", [("gains.kv", True)], "gains.kv"),
    ("periodic-string", [("trajectory.periodic", "yes")], "trajectory.periodic"),
    ("negative-mass", [("model.links[1].mass", -2.0)], "model.links[1].mass"),
    ("zero-length", [("model.links[0].length", 0.0)], "model.links[0].length"),
    ("negative-coulomb", [("model.links[0].coulomb", -1.0)], "model.links[0].coulomb"),
    ("negative-gravity", [("model.gravity", -9.81)], "model.gravity"),
    ("negative-kv", [("gains.kv", -3.0)], "gains.kv"),
    ("negative-k", [("gains.k", -15.0)], "gains.k"),
    ("k-wrong-length", [("gains.k", [15.0, 15.0, 15.0])], "gains.k"),
    ("gamma-inconsistent", [("gains.gamma", 2.0)], "gains.gamma"),
    ("inverted-box", [("uncertainty.absolute", {"m2": [3.0, 2.0]})], "uncertainty.absolute.m2"),
    ("relative-100pct", [("uncertainty.default_relative", 1.0)], "uncertainty.default_relative"),
    ("relative-negative", [("uncertainty.relative", {"m1": -0.1})], "uncertainty.relative.m1"),
    ("unknown-parameter", [("uncertainty.relative", {"mass1": 0.1})], "uncertainty.relative.mass1"),
    ("lc-with-tie", [("uncertainty.absolute", {"lc1": [1.0, 1.2]})], "uncertainty.absolute.lc1"),
    ("negative-mass-bound", [("uncertainty.absolute", {"m1": [-1.0, 11.0]})], "uncertainty.absolute.m1[0]"),
    ("inf-kp", [("gains.kp", float("inf"))], "gains.kp"),
    ("nan-disturbance", [("disturbance.bound", float("nan"))], "disturbance.bound"),
    ("inf-box", [("uncertainty.absolute", {"l1": [1.0, float("inf")]})], "uncertainty.absolute.l1[1]"),
    ("inverted-t_range", [("trajectory.t_range", [1.0, 0.0])], "trajectory.t_range"),
    ("q_d-count", [("trajectory.q_d", ["sin(t)"])], "trajectory.q_d"),
    ("q_d-syntax", [("trajectory.q_d[0]", "sin(2*pi*")], "trajectory.q_d[0]"),
    ("q_d-unknown-symbol", [("trajectory.q_d[1]", "sin(w*t)")], "trajectory.q_d[1]"),
    ("q_d-injection", [("trajectory.q_d[0]", "__import__('os').system('true')")], "trajectory.q_d[0]"),
    ("q_d-not-finite", [("trajectory.q_d[0]", "sqrt(t - 0.5)")], "trajectory.q_d[0]"),
    ("not-periodic", [("trajectory.q_d[0]", "t")], "trajectory.periodic"),
    ("negative-initial-error", [("initial_error.e", -0.1)], "initial_error.e"),
    ("negative-disturbance", [("disturbance.bound", [1.0, -1.0])], "disturbance.bound[1]"),
    ("dt-too-large", [("simulation.dt", 2.0)], "simulation.dt"),
    ("dt-zero", [("simulation.dt", 0.0)], "simulation.dt"),
    ("sim-disturbance-choice", [("simulation.disturbance", "random")], "simulation.disturbance"),
    ("max-vertices-negative", [("simulation.max_vertices", -1)], "simulation.max_vertices"),
    ("seed-float", [("simulation.seed", 1.5)], "simulation.seed"),
    ("rel_gap-zero", [("bound.rel_gap", 0.0)], "bound.rel_gap"),
    ("time_budget-negative", [("bound.time_budget", -1.0)], "bound.time_budget"),
    ("time_budget-renamed", [("bound.time_budget", 10.0)], "bound.time_budget"),
    ("work_budget-zero", [("bound.work_budget", 0)], "bound.work_budget"),
    ("work_budget-float", [("bound.work_budget", 1000.0)], "bound.work_budget"),
    ("work_budget-huge", [("bound.work_budget", 10**12)], "bound.work_budget"),
    ("time_limit-negative", [("bound.time_limit", -1.0)], "bound.time_limit"),
    ("time_limit-huge", [("bound.time_limit", 1e6)], "bound.time_limit"),
    # numerically absurd but valid TOML (issue 10, item 13): a finite accepted range per field
    ("mass-1e300", [("model.links[1].mass", 1e300)], "model.links[1].mass"),
    ("length-1e300", [("model.links[0].length", 1e300)], "model.links[0].length"),
    ("com-1e300", [("model.links[0].com", 1e300)], "model.links[0].com"),
    ("inertia-1e300", [("model.links[0].inertia", 1e300)], "model.links[0].inertia"),
    ("viscous-1e300", [("model.links[0].viscous", 1e300)], "model.links[0].viscous"),
    ("gravity-1e300", [("model.gravity", 1e300)], "model.gravity"),
    ("kp-1e300", [("gains.kp", 1e300)], "gains.kp"),
    ("kv-1e300", [("gains.kv", 1e300)], "gains.kv"),
    ("k-1e300", [("gains.k", [15.0, 1e300])], "gains.k[1]"),
    ("disturbance-1e300", [("disturbance.bound", 1e300)], "disturbance.bound"),
    ("initial-e-large", [("initial_error.e", 11.0)], "initial_error.e"),
    ("initial-de-1e300", [("initial_error.de", [0.0, 1e300])], "initial_error.de[1]"),
    ("box-1e300", [("uncertainty.absolute", {"m2": [1.0, 1e300]})], "uncertainty.absolute.m2[1]"),
    ("param-override-1e300", [("model", {"builtin": "paper_arm", "parameters": {"m2": 1e300}})],
     "model.parameters.m2"),
    ("t_range-1e300", [("trajectory.t_range", [0.0, 1e300])], "trajectory.t_range[1]"),
    ("t_final-1e300", [("simulation.t_final", 1e300)], "simulation.t_final"),
    # trajectories: rigorous finiteness, proved periodicity (issue 10, items 4 and 10)
    ("q_d-pole", [("trajectory.periodic", False), ("trajectory.q_d[0]", "0.001/(t - 0.50001)")],
     "trajectory.q_d[0]"),
    ("q_d-removable", [("trajectory.periodic", False),
                       ("trajectory.q_d[1]", "0.5*sin(6*(t - 0.3))/(6*(t - 0.3))")],
     "trajectory.q_d[1]"),
    ("q_d-third-derivative-pole", [("trajectory.periodic", False),
                                   ("trajectory.q_d[0]", "(t - 0.5)^3*log((t-0.5)^2 + 1e-300)")],
     "trajectory.q_d[0]"),
    ("periodic-with-drift", [("trajectory.q_d[1]", "sin(2*pi*t) + t")], "trajectory.periodic"),
    ("periodic-wrong-period", [("trajectory.q_d[0]", "sin(3*t)"), ("trajectory.q_d[1]", "0"),
                               ("trajectory.t_range", [0.0, 2.0])], "trajectory.periodic"),
    ("q_d-attribute", [("trajectory.q_d[0]", "t.__class__")], "trajectory.q_d[0]"),
    ("q_d-huge-power", [("trajectory.q_d[0]", "9**9**9")], "trajectory.q_d[0]"),
    ("empty-links", [("model.links", [])], "model.links"),
    ("param-override-unknown", [("model", {"builtin": "paper_arm", "parameters": {"m3": 1.0}})],
     "model.parameters.m3"),
    ("param-override-negative", [("model", {"builtin": "paper_arm", "parameters": {"m2": -1.0}})],
     "model.parameters.m2"),
    ("params-unknown", [("uncertainty.params", ["m9"])], "uncertainty.params[0]"),
]


def _run_cli(tmp_path, capsys, text: str):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out_json = tmp_path / "cert.json"
    out_dir = tmp_path / "out"
    rc = main(["certify", str(cfg), "--json", str(out_json), "--out", str(out_dir), "--quiet"])
    err = capsys.readouterr().err
    return rc, err, out_json, out_dir


def test_base_config_is_valid():
    cfg = config_from_dict(copy.deepcopy(BASE))
    assert cfg.problem.n == 2
    assert cfg.problem.box.uncertain_names == ("m1", "m2", "l1", "l2", "v1", "v2", "p1", "p2")


@pytest.mark.parametrize("case,mutations,field", CASES, ids=[c[0] for c in CASES])
def test_malformed_config_exit_2(tmp_path, capsys, case, mutations, field):
    d = copy.deepcopy(BASE)
    for path, value in mutations:
        _set(d, path, value)
    rc, err, out_json, out_dir = _run_cli(tmp_path, capsys, dumps(d))
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err                       # one line
    assert "Traceback" not in err
    assert field in lines[0], (field, lines[0])       # names the field
    assert not out_json.exists() and not out_dir.exists()   # no partial output


@pytest.mark.parametrize("text,field", [
    ("[model\nbuiltin = 'paper_arm'\n", "config"),          # malformed TOML
    ("gains = 3\n" + dumps({k: v for k, v in BASE.items() if k != "gains"}), "gains"),  # not a table
    ("", "model"),                                          # empty file: required sections missing
], ids=["toml-syntax", "section-not-table", "empty-file"])
def test_malformed_toml_exit_2(tmp_path, capsys, text, field):
    rc, err, out_json, out_dir = _run_cli(tmp_path, capsys, text)
    lines = err.strip().splitlines()
    # one line per problem (the empty file misses several sections), each an error line
    assert rc == 2 and lines and field in lines[0] and "Traceback" not in err
    assert all(ln.startswith("rctc certify: error:") for ln in lines)
    assert not out_json.exists() and not out_dir.exists()


def test_missing_file_exit_2(tmp_path, capsys):
    rc = main(["certify", str(tmp_path / "nope.toml"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "config" in err and len(err.strip().splitlines()) == 1


def test_subprocess_no_traceback(tmp_path):
    d = copy.deepcopy(BASE)
    d["gains"]["kv"] = -3.0
    cfg = tmp_path / "bad.toml"
    cfg.write_text(dumps(d))
    out = tmp_path / "c.json"
    p = subprocess.run([sys.executable, "-m", "rctc", "certify", str(cfg), "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "gains.kv" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_all_problems_collected():
    d = copy.deepcopy(BASE)
    d["gains"]["kv"] = -3.0
    d["model"]["links"][0]["mass"] = -1.0
    d["trajectory"]["t_range"] = [1.0, 0.0]
    d["extra"] = 1
    with pytest.raises(ConfigError) as ei:
        config_from_dict(d)
    fields = {p.field for p in ei.value.problems}
    assert {"gains.kv", "model.links[0].mass", "trajectory.t_range", "extra"} <= fields
    assert len(str(ei.value).splitlines()) == len(ei.value.problems) + 1   # summary + one per problem
    assert isinstance(ei.value, InputError) and isinstance(ei.value, ValueError)


def test_error_message_has_expected_and_received():
    d = copy.deepcopy(BASE)
    d["gains"]["kv"] = -3.0
    with pytest.raises(ConfigError) as ei:
        config_from_dict(d)
    msg = str(ei.value)
    assert msg.startswith("gains.kv: expected a positive number (accepted range (0, 1e9] 1/s); got -3.0")


def test_gamma_consistent_is_accepted():
    d = copy.deepcopy(BASE)
    d["gains"]["gamma"] = 5.0 / 3.0
    assert config_from_dict(d).problem.gains.gamma == 5.0 / 3.0


def test_round_trip_resolved_config():
    cfg = config_from_dict(copy.deepcopy(BASE))
    again = config_from_dict(cfg.resolved)
    assert again.resolved == cfg.resolved               # the resolved config is a fixed point
    assert again.input_hash == cfg.input_hash
    d = problem_to_dict(cfg.problem, simulation=cfg.simulation, bound=cfg.bound)
    d["name"], d["description"] = cfg.resolved["name"], cfg.resolved["description"]
    assert d == cfg.resolved
    p2 = problem_from_dict(d)
    np.testing.assert_array_equal(p2.box.lo, cfg.problem.box.lo)
    np.testing.assert_array_equal(p2.box.hi, cfg.problem.box.hi)
    assert p2.box.ties == cfg.problem.box.ties


def test_paper_config_matches_problem_paper():
    """The built-in config is the foundation's Problem.paper() (Section 5 of the paper)."""
    cfg = paper_config()
    ref = problem_to_dict(Problem.paper(), simulation=cfg.simulation, bound=cfg.bound)
    for key in ("model", "uncertainty", "trajectory", "disturbance", "initial_error", "gains"):
        assert cfg.resolved[key] == ref[key], key
    # +-15 % on the 8 physical parameters (paper Section 5), lc tied to l
    assert cfg.resolved["uncertainty"]["absolute"]["m1"] == [8.5, 11.5]
    assert cfg.problem.box.ties == {"lc1": ("l1", 1.0), "lc2": ("l2", 1.0)}


def test_input_hash_is_canonical():
    cfg = paper_config()
    shuffled = json.loads(json.dumps(cfg.resolved, sort_keys=False))
    shuffled = dict(reversed(list(shuffled.items())))
    assert input_hash(shuffled) == cfg.input_hash
    other = copy.deepcopy(cfg.resolved)
    other["gains"]["k"] = 15.000000001
    assert input_hash(other) != cfg.input_hash


def test_examples_ship_and_load():
    names = example_names()
    assert {"paper", "light-payload", "heavy-payload"} <= set(names)
    assert load_config("paper").input_hash == paper_config().input_hash   # same as the built-in
    heavy = load_config("heavy-payload")
    assert heavy.resolved["uncertainty"]["absolute"]["m2"] == [2.0, 4.0]
    light = load_config("light-payload")
    assert light.problem.manipulator.description.links[1].mass == 1.5   # model.parameters override
    assert light.problem.gains.k == (40.0, 15.0)


def test_relative_and_absolute_overrides():
    d = copy.deepcopy(BASE)
    d["uncertainty"]["relative"] = {"m2": 0.5}
    d["uncertainty"]["absolute"] = {"p1": [20.0, 40.0]}
    box = config_from_dict(d).problem.box
    i = box.uncertain_names.index("m2")
    assert (box.lo[i], box.hi[i]) == (1.0, 3.0)
    j = box.uncertain_names.index("p1")
    assert (box.lo[j], box.hi[j]) == (20.0, 40.0)


def test_round_trip_untied_per_joint_gains():
    """tie_com = false (lc gets its own interval), per-joint k, non-zero initial set."""
    d = copy.deepcopy(BASE)
    d["uncertainty"] = {"tie_com": False, "default_relative": 0.1,
                        "absolute": {"lc2": [0.5, 0.8]}}
    d["gains"]["k"] = [100.0, 30.0]
    d["initial_error"] = {"e": [0.01, 0.02], "de": 0.1}
    cfg = config_from_dict(d)
    assert cfg.problem.box.ties == {}
    assert "lc1" in cfg.problem.box.uncertain_names          # default params include lc when untied
    assert cfg.problem.gains.k == (100.0, 30.0)
    np.testing.assert_array_equal(cfg.problem.de0, [0.1, 0.1])
    again = config_from_dict(cfg.resolved)
    assert again.resolved == cfg.resolved
    d2 = problem_to_dict(cfg.problem, simulation=cfg.simulation, bound=cfg.bound)
    d2["name"], d2["description"] = cfg.resolved["name"], cfg.resolved["description"]
    assert config_from_dict(d2).resolved["uncertainty"]["absolute"] == cfg.resolved["uncertainty"]["absolute"]


@pytest.mark.parametrize("args,field", [
    (["--set", "gains.kv=-1"], "gains.kv"),
    (["--set", "gains.k=[1,"], "--set gains.k"),
    (["--set", "nokey"], "--set"),
    (["--set", "gains.kd=3"], "gains.kd"),
    (["--set", "gains.kp=1e300"], "gains.kp"),
    (["--set", "model.parameters.m2=1e300"], "model.parameters.m2"),
    (["--set", "bound.time_budget=10.0"], "bound.time_budget"),
    (["--set", "bound.work_budget=0"], "bound.work_budget"),
    (["--set", """trajectory.q_d=["__import__('os').system('touch pwned')", "sin(t)"]"""],
     "trajectory.q_d[0]"),
    (["--set", 'trajectory.q_d=["sin(2*pi*t)", "t.__class__"]'], "trajectory.q_d[1]"),
    (["--set", 'trajectory.q_d=["sin(2*pi*t) + t", "sin(2*pi*t)"]'], "trajectory.periodic"),
    (["--set", 'trajectory.q_d=["0.001/(t - 0.50001)", "0"]', "--set", "trajectory.periodic=false"],
     "trajectory.q_d[0]"),
], ids=["negative", "bad-toml", "no-equals", "unknown-key", "kp-1e300", "m2-1e300",
        "time_budget", "work_budget-0", "injection", "attribute", "not-periodic", "pole"])
def test_bad_set_override_exit_2(tmp_path, capsys, args, field, monkeypatch):
    monkeypatch.chdir(tmp_path)          # the injection case must not create ./pwned
    out = tmp_path / "c.json"
    rc = main(["certify", *args, "--json", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and field in err and len(err.strip().splitlines()) == 1 and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_set_work_budget_and_time_limit_are_resolved():
    cfg = paper_config(overrides=["bound.work_budget=1234", "bound.time_limit=60"])
    assert cfg.bound == {"rel_gap": 0.01, "work_budget": 1234, "time_limit": 60.0, "seed": 0}
    from rctc.budgets import DEFAULT_TIME_LIMIT, DEFAULT_WORK_BUDGET
    assert paper_config().bound["work_budget"] == DEFAULT_WORK_BUDGET
    assert paper_config().bound["time_limit"] == DEFAULT_TIME_LIMIT
    assert "time_budget" not in paper_config().bound


def test_issue_config_trajectory_is_proved_periodic_and_old_budget_key_named():
    d = copy.deepcopy(BASE)
    d["trajectory"] = {"q_d": ["0.0 + 0.8147*sin(2*pi*1*t/1.68 + (-1.5916))",
                               "0.0 + 0.5136*sin(2*pi*1*t/1.68 + (1.2243))"],
                       "t_range": [0.0, 1.68], "periodic": True}
    cfg = config_from_dict(d)
    assert cfg.problem.trajectory.periodic
    d["bound"] = {"time_budget": 15.0, "rel_gap": 0.01, "seed": 0}
    with pytest.raises(ConfigError) as ei:
        config_from_dict(d)
    assert [p.field for p in ei.value.problems] == ["bound.time_budget"]
    assert "bound.work_budget" in ei.value.hint and "bound.time_limit" in ei.value.hint


def test_trajectory_problems_are_collected_with_the_others():
    d = copy.deepcopy(BASE)
    d["trajectory"]["periodic"] = False
    d["trajectory"]["q_d"] = ["0.001/(t - 0.50001)", "0.5*sin(6*(t - 0.3))/(6*(t - 0.3))"]
    d["gains"]["kp"] = 1e300
    with pytest.raises(ConfigError) as ei:
        config_from_dict(d)
    fields = sorted(p.field for p in ei.value.problems)
    assert fields == ["gains.kp", "trajectory.q_d[0]", "trajectory.q_d[1]"]
    hints = {p.field: p.hint for p in ei.value.problems}
    assert "near t = 0.50001" in hints["trajectory.q_d[0]"]
    assert "near t = 0.3" in hints["trajectory.q_d[1]"]


def test_set_override_applies_before_validation():
    from rctc.problem.config import apply_overrides
    raw = copy.deepcopy(BASE)
    new = apply_overrides(raw, ["gains.k=[40.0, 15.0]", "simulation.dt=5e-4", 'model.name="x"'])
    assert raw["gains"]["k"] == 15.0                       # the input is not modified
    cfg = config_from_dict(new)
    assert cfg.problem.gains.k == (40.0, 15.0) and cfg.resolved["simulation"]["dt"] == 5e-4


def test_schema_constants_match_the_code():
    """The JSON Schema's enums and limits are the code's (one source each, checked here)."""
    from rctc.budgets import MAX_WORK_BUDGET
    from rctc.problem.config import BUILTIN_MODELS, MAX_HORIZON, MAX_TIME_LIMIT
    from rctc.problem.structure import config_schema
    s = config_schema()
    props = s["properties"]
    assert props["model"]["properties"]["builtin"]["enum"] == list(BUILTIN_MODELS)
    assert props["bound"]["properties"]["work_budget"]["maximum"] == MAX_WORK_BUDGET
    assert str(MAX_WORK_BUDGET) in props["bound"]["properties"]["work_budget"]["x-expected"]
    assert props["bound"]["properties"]["time_limit"]["maximum"] == MAX_TIME_LIMIT
    assert props["simulation"]["properties"]["t_final"]["maximum"] == MAX_HORIZON
    assert s["$defs"]["time"]["maximum"] == MAX_HORIZON
    assert set(props["simulation"]["properties"]) == set(config_from_dict(copy.deepcopy(BASE)).simulation)
    resolved = set(config_from_dict(copy.deepcopy(BASE)).bound)
    # bound.workers is execution only (how, never what): not in the resolved config or its hash
    assert set(props["bound"]["properties"]) - {"time_budget", "workers"} == resolved
    from rctc.bound.parallel import MAX_WORKERS
    assert props["bound"]["properties"]["workers"]["maximum"] == MAX_WORKERS


def test_schema_problems_are_all_reported_sorted_with_units_and_hints():
    d = copy.deepcopy(BASE)
    d["model"]["links"][1]["mass"] = 2e6
    d["model"]["links"][0]["lenght"] = 1.0
    d["gains"]["k"] = [15, "15"]
    d["simulation"]["seed"] = 1.0                # a float is not an integer
    d["bound"]["work_budget"] = True             # a boolean is not a number
    d["disturbance"]["bound"] = 10 ** 400        # a huge TOML integer: no overflow, a range error
    with pytest.raises(ConfigError) as ei:
        config_from_dict(d)
    got = [(p.field, p.expected, p.hint) for p in ei.value.problems]
    assert [g[0] for g in got] == ["bound.work_budget", "disturbance.bound", "gains.k[1]",
                                   "model.links[0].lenght", "model.links[1].mass", "simulation.seed"]
    by = {f: (e, h) for f, e, h in got}
    assert by["model.links[1].mass"][0] == "a number in (0, 1e6] kg"
    assert "overflow" in by["model.links[1].mass"][1]
    assert by["model.links[0].lenght"][1] == "did you mean 'length'?"
    assert by["gains.k[1]"][0] == "a number in [0, 1e9] N m"
    assert by["simulation.seed"][0] == "an integer >= 0"
    assert by["bound.work_budget"][0].startswith("an integer in [1, ")
    assert by["disturbance.bound"][0] == "a number in [0, 1e9] N m"


def test_same_input_same_problems():
    d = copy.deepcopy(BASE)
    d["gains"] = {"kp": -1, "kv": "x", "k": [1, 2, 3], "kd": 1}
    d["extra"] = 1
    msgs = []
    for _ in range(2):
        with pytest.raises(ConfigError) as ei:
            config_from_dict(copy.deepcopy(d))
        msgs.append(str(ei.value))
    assert msgs[0] == msgs[1]
    assert msgs[0].splitlines()[0].startswith("extra: expected no unknown key")


def test_schema_ranges_equal_the_python_api_ranges():
    """A Problem built in Python (rctc.problem.core.RANGES) accepts exactly the config's ranges."""
    from rctc.problem import core
    from rctc.problem.structure import config_schema
    defs = config_schema()["$defs"]
    kinds = {"gain": "kp", "robust_gain": "robust_gain", "disturbance": "disturbance",
             "initial_e": "initial_e", "initial_de": "initial_de"}
    for kind, (lo, hi, closed) in core.RANGES.items():
        s = defs[kinds[kind]]
        assert s.get("minimum" if closed else "exclusiveMinimum") == lo and s["maximum"] == hi, kind
    assert defs["kv"]["exclusiveMinimum"] == defs["kp"]["exclusiveMinimum"]
    assert defs["kv"]["maximum"] == defs["kp"]["maximum"]
    assert defs["time"]["maximum"] == core.MAX_T_ABS == -defs["time"]["minimum"]
