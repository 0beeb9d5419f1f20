"""Certificates (issue 7): JSON round trip, schema, independent verification and tamper tests,
reports, CLI exit codes, and "a missing step is never a pass".

References: the paper's setup (Ahmed, Mary, Jasim, Section 5) needs k_1* > 400 N m, so k = 15 is
not certified (NOTES.md and rctc.bound.engine); ``light-payload`` (rctc/examples) is certified by design.
"""
from __future__ import annotations

import copy
import json
import sys

import jsonschema
import numpy as np
import pytest

from rctc.certificate import (
    Certificate,
    certificate_schema,
    certify,
    render_report,
    validate_schema,
    verify_certificate,
)
from rctc.certificate.document import _digest
from rctc.cli import main
from rctc.errors import NumericalError
from rctc.problem.config import config_from_dict, load_config, resolve_config_path

SMALL = {"simulation": {"max_vertices": 8, "t_final": 1.0, "dt": 1e-3}}   # default work budget


def _light_config():
    """The shipped light-payload example with zero initial error (a smaller partition: faster)."""
    d = copy.deepcopy(load_config("light-payload").resolved)
    d["initial_error"]["e"] = [0.0, 0.0]
    return config_from_dict(d)


@pytest.fixture(scope="module")
def light():
    return certify(_light_config(), settings=SMALL)


@pytest.fixture(scope="module")
def paper():
    return certify(load_config("paper"), settings={"simulation": {"max_vertices": 4}})


def _reseal(d: dict) -> dict:
    """Recompute the integrity digest (a tamperer can do that): the maths must still catch it."""
    d["integrity"]["digest"] = _digest(d)
    return d


def _failed(res) -> set:
    """Checks that ran and failed (after a structural failure the rest is 'not run')."""
    return {c["name"] for c in res.failures if c.get("run", True)}


def test_light_payload_is_certified(light):
    d = light.data
    assert d["verdict"] == "certified" and d["reasons"] == []
    assert all(a >= b for a, b in zip(d["k_given"], d["k_required"], strict=True))
    assert d["tube"]["invariant"] is True
    for jb in d["rho"]["per_joint"]:
        assert 0 < jb["lower"] <= jb["upper"]


def test_paper_is_not_certified(paper):
    d = paper.data
    assert d["verdict"] == "not_certified"
    # the paper's k = 15 is below the *witnessed* lower bound of joint 1 (an attained |rho_1|)
    assert d["rho"]["per_joint"][0]["lower"] > 15.0
    assert any("joint 1" in r for r in d["reasons"])


def test_schema_validation(light, paper):
    schema = certificate_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    for c in (light, paper):
        jsonschema.validate(c.data, schema, cls=jsonschema.Draft202012Validator)
    bad = light.to_dict()
    del bad["verdict"]
    assert validate_schema(bad)
    bad = light.to_dict()
    bad["verdict"] = "maybe"
    assert validate_schema(bad)


def test_json_round_trip(light, tmp_path):
    p = light.write(tmp_path / "c.json")
    text = p.read_text()
    d = json.loads(text)
    assert d == light.data
    assert Certificate.from_dict(d).to_json() == text
    assert text == json.dumps(d, sort_keys=True, indent=1, ensure_ascii=False) + "\n"  # sorted keys
    assert len(text.encode()) < 5_000_000


def test_deterministic_except_timestamp(light):
    """Two runs give the same certificate except the timestamp (the bound's budget is counted in
    work units, the inertia re-proof in cells: nothing depends on the clock)."""
    a = light.to_dict()
    b = certify(_light_config(), settings=SMALL).to_dict()
    assert all(jb["gap"] <= 0.01 for jb in a["rho"]["per_joint"])  # converged: deterministic search
    assert a.pop("timestamp") != "" and b.pop("timestamp") != ""
    assert a == b


def test_source_date_epoch_pins_the_timestamp(light, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    from rctc.certificate.document import _timestamp
    assert _timestamp() == "2023-11-14T22:13:20+00:00"


def test_verify_valid(light, paper):
    for c in (light, paper):
        res = verify_certificate(c.to_dict())
        assert res.valid, res.message
        assert {ch["name"] for ch in res.checks} >= {"witnesses", "upper_bounds", "inertia", "tube",
                                                      "verdict", "integrity", "config"}


def test_any_edit_breaks_the_digest(light):
    d = light.to_dict()
    d["simulation"]["summary"]["max_iae"][0] *= 1.0000001
    res = verify_certificate(d, only={"integrity"})
    assert "integrity" in _failed(res)
    assert not verify_certificate(d, only={"integrity"}).valid     # a partial run is never "valid"


def _tamper(d, path, fn):
    cur = d
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = fn(cur[path[-1]])
    return d


TAMPER = [
    # (id, path, change, the check that must fail first even after re-sealing the checksum, and a
    # part of its message naming the field)
    ("upper-down", ("rho", "per_joint", 0, "upper"), lambda x: x * 0.999, "upper_bounds", "upper"),
    ("upper-up", ("rho", "per_joint", 1, "upper"), lambda x: x * 1.001, "upper_bounds", "upper"),
    ("lower-up", ("rho", "per_joint", 0, "lower"), lambda x: x * 1.001, "text", "rho.per_joint[*].lower"),
    ("witness-t", ("rho", "per_joint", 0, "witness", "t"), lambda x: x + 1e-3, "witnesses",
     "rho.per_joint[0]"),
    ("witness-theta", ("rho", "per_joint", 1, "witness", "theta", "m1"), lambda x: x * 0.99,
     "witnesses", "rho.per_joint[1].witness"),
    ("two-norm-upper", ("rho", "two_norm", "upper"), lambda x: x * 0.99, "upper_bounds", "two_norm"),
    ("k_required", ("k_required", 0), lambda x: x * 0.9, "text", "steps.bound.message"),
    ("k_given", ("k_given", 1), lambda x: x + 1.0, "text", "steps.bound.message"),
    ("margin", ("margins", "absolute", 0), lambda x: x + 1.0, "gains", "margins"),
    ("mu_min-up", ("lmi", "inertia_true", "mu_min"), lambda x: x * 1.05, "text", "steps.inertia.message"),
    ("mu_max-down", ("lmi", "inertia_true", "mu_max"), lambda x: x * 0.95, "text", "steps.inertia.message"),
    ("tube-e_max", ("tube", "e_max", 0), lambda x: x * 0.5, "upper_bounds", "partition.tube"),
    ("decay-rate", ("lmi", "decay", "rate_V"), lambda x: x * 2, "decay", "lmi.decay.rate_V"),
    ("sim-iae", ("simulation", "summary", "max_iae", 0), lambda x: x * 1.01, "simulation",
     "simulation.summary.max_iae[0]"),
    ("sim-peak-tau", ("simulation", "summary", "peak_tau", 1), lambda x: x * 0.9, "simulation",
     "simulation.summary.peak_tau[1]"),
    ("sim-k_emp", ("simulation", "minimal_k", "k_emp"), lambda x: x * 1.01, "text",
     "steps.simulation.message"),
    ("sim-conservatism", ("simulation", "minimal_k", "conservatism"), lambda x: x * 0.9, "text",
     "steps.simulation.message"),
    ("config-k", ("config", "gains", "k"), lambda x: [v + 1 for v in x], "config", "input_hash"),
    ("config-box", ("config", "uncertainty", "absolute", "m2"), lambda x: [x[0], x[1] * 1.1], "config",
     "input_hash"),
    ("verdict", ("verdict",), lambda x: "not_certified", "verdict", "verdict"),
    ("partition", ("partition", "domain_hi", 0), lambda x: x * 0.5, "upper_bounds", "partition.domain"),
    # issue 10, item 12: fields that used to be accepted as edited
    ("sim-case-iae", ("simulation", "cases", 0, "iae", 0), lambda x: x * 1.01, "simulation",
     "simulation.cases[0].iae[0]"),
    ("sim-case-sliding", ("simulation", "cases", 0, "sliding_kept"), lambda x: not x, "simulation",
     "simulation.cases[0].sliding_kept"),
    ("sim-case-label", ("simulation", "cases", 0, "label"), lambda x: "vertex 3", "simulation",
     "simulation.cases[0].label"),
    ("sim-dt-negative", ("simulation", "settings", "dt"), lambda x: -x, "schema", "simulation.settings.dt"),
    ("sim-dt-other", ("simulation", "settings", "dt"), lambda x: x * 2, "text", "simulation.settings.dt"),
    ("sim-s_tol", ("simulation", "settings", "s_tol", 0), lambda x: x * 2, "simulation",
     "simulation.settings.s_tol[0]"),
    ("sim-trace", ("simulation", "traces", "rho", 0, 5, 0), lambda x: x + 1.0, "simulation",
     "simulation.traces.rho[0][5][0]"),
    ("decay-copy-mu", ("lmi", "decay", "mu_max_true"), lambda x: x * 1.01, "decay",
     "lmi.decay.mu_max_true"),
    ("decay-margin", ("lmi", "decay", "margins", "eta_min"), lambda x: x + 1.0, "decay",
     "lmi.decay.margins.eta_min"),
    ("decay-eta", ("lmi", "decay", "eta", 1), lambda x: x + 1.0, "decay", "lmi.decay.eta[1]"),
    ("inertia-witness", ("lmi", "inertia_true", "witness_max", "value"), lambda x: x * 1.01, "inertia",
     "lmi.inertia_true.witness_max.value"),
    ("inertia-flag", ("lmi", "inertia_true", "nominal_only"), lambda x: True, "text",
     "lmi.inertia_*.nominal_only"),
    ("audit-status", ("model_audit", "checks", 1, "status"), lambda x: "failed", "text",
     "steps.model_audit.status"),
    ("partition-upper", ("partition", "upper", "per_joint", 0), lambda x: x * 1.01, "upper_bounds",
     "partition.upper.per_joint"),
    ("gap-joint", ("rho", "per_joint", 1, "gap"), lambda x: x * 1.1, "witnesses", "rho.per_joint[1].gap"),
    ("gap-inf", ("rho", "inf_norm", "gap"), lambda x: x * 1.1, "witnesses", "rho.inf_norm.gap"),
    ("gap-two", ("rho", "two_norm", "gap"), lambda x: x * 1.1, "witnesses", "rho.two_norm.gap"),
    ("witness-e-short", ("rho", "per_joint", 0, "witness", "e"), lambda x: x[:1], "text",
     "rho.per_joint[0].witness.e"),
    ("witness-de-short", ("rho", "two_norm", "witness", "de"), lambda x: x[:1], "text",
     "rho.two_norm.witness.de"),
    ("step-message", ("steps", "bound", "message"), lambda x: x.replace("k_i >= U_i", "k >= U"), "text",
     "steps.bound.message"),
    ("reasons", ("reasons",), lambda x: x + ["all fine"], "text", "reasons[0]"),
]


@pytest.mark.parametrize("tid,path,fn,check,field", TAMPER, ids=[t[0] for t in TAMPER])
def test_tampered_certificate_is_invalid(light, tid, path, fn, check, field):
    d = _reseal(_tamper(light.to_dict(), path, fn))
    res = verify_certificate(d, only={check})        # the check that must catch it (speed)
    first = res.first_failure
    assert first is not None and first["name"] == check, res.message
    assert field in first["message"], first
    untouched = verify_certificate(light.to_dict(), only={check})
    assert untouched.first_failure is None, untouched.message


def test_library_version_mismatch_is_a_warning(light, capsys, tmp_path):
    """Recorded library versions differ from the installed ones: a warning line, not a failure."""
    d = light.to_dict()
    assert set(d["libraries"]) == {"python-flint", "sympy", "numpy", "casadi", "cvxpy", "clarabel", "rctc"}
    import numpy
    assert d["libraries"]["numpy"] == numpy.__version__
    d["libraries"]["numpy"] = "0.0.1"
    res = verify_certificate(_reseal(d), only={"integrity"})
    assert res.first_failure is None
    assert any("numpy 0.0.1 recorded" in w for w in res.warnings)
    (tmp_path / "c.json").write_text(json.dumps(d))
    main(["verify", str(tmp_path / "c.json"), "--quiet"])
    assert "warning: library version differs: numpy 0.0.1" in capsys.readouterr().out


def test_tampered_verdict_of_not_certified(paper):
    d = _reseal(_tamper(paper.to_dict(), ("verdict",), lambda x: "certified"))
    res = verify_certificate(d, only={"verdict"})
    assert res.first_failure["name"] == "verdict" and "'not_certified'" in res.first_failure["message"]
    d["reasons"] = []                                 # a forger also clears the reasons
    res = verify_certificate(_reseal(d), only={"verdict"})
    assert res.first_failure["name"] == "text" and "reasons[0]" in res.first_failure["message"]


def test_config_hash_recomputed_still_caught(light):
    """Change the config and its hash consistently: the numbers no longer follow from it."""
    from rctc.problem.config import input_hash
    d = light.to_dict()
    d["config"]["disturbance"]["bound"] = [0.0, 0.0]
    d["input_hash"] = input_hash(d["config"])
    res = verify_certificate(_reseal(d), only={"witnesses", "upper_bounds"})
    assert _failed(res) & {"upper_bounds", "witnesses", "text"}   # text: the simulated disturbance
    d["simulation"] = {"status": "skipped"}                        # without the simulation section
    d["steps"]["simulation"] = {"status": "skipped", "message": "simulation validation disabled in "
                                "the config (simulation.enabled = false)"}
    d["config"]["simulation"]["enabled"] = False
    d["input_hash"] = input_hash(d["config"])
    res = verify_certificate(_reseal(d), only={"witnesses", "upper_bounds"})
    assert res.first_failure["name"] in {"upper_bounds", "witnesses"}, res.message


def test_missing_step_is_never_a_pass(monkeypatch):
    """A broken import of a pipeline stage is a numerical failure (exit 3), never a soft 'not
    available' step and never a pass (issue 11: no ImportError fallbacks)."""
    from rctc.certificate import steps as C

    def broken(*a, **k):
        raise ImportError("rctc.bound.engine: simulated broken stage")
    monkeypatch.setattr(C, "bound_mismatch", broken)
    calls = []
    with pytest.raises(NumericalError, match="bound step failed"):
        certify(load_config("light-payload"), settings={"simulation": {"enabled": False}},
                progress=lambda *a: calls.append(a))
    # the progress callback saw the steps before it start and end, and the bound step error
    assert [a[0] for a in calls if a[3] == "start"] == ["model_audit", "inertia", "bound"]
    assert ("bound", 3, 4, "error") in calls


def test_verify_malformed_documents(tmp_path, capsys):
    for doc in ({}, {"schema_version": "1.0"}, {"verdict": "certified", "reasons": []}):
        res = verify_certificate(doc)
        assert not res.valid and res.failures
    (tmp_path / "a.json").write_text("[1, 2]")
    assert main(["verify", str(tmp_path / "a.json")]) == 2
    (tmp_path / "b.json").write_text("{not json")
    assert main(["verify", str(tmp_path / "b.json")]) == 2
    assert main(["report", str(tmp_path / "a.json"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and not (tmp_path / "r").exists()


def test_report(light, tmp_path):
    files = render_report(light, tmp_path / "rep")
    html = (tmp_path / "rep" / "report.html").read_text()
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "data:image/png;base64," in html and "src='http" not in html      # self-contained
    for name in ("rho.png", "gap.png", "errors.png", "torques.png"):
        assert f"plots/{name}" in md and (tmp_path / "rep" / "plots" / name).stat().st_size > 1000
    assert "CERTIFIED" in md and str(round(light.data["k_required"][0], 2))[:4] in md
    assert set(files) >= {"report.html", "report.md"}


def test_cli_certify_verify_report(tmp_path, capsys, light):
    cfg = tmp_path / "small.toml"
    text = resolve_config_path("light-payload").read_text()
    text = text.replace("t_final = 2.0", "t_final = 1.0\nmax_vertices = 8").replace("dt = 5e-4", "dt = 1e-3")
    text = text.replace("e = 0.01", "e = 0.0")
    cfg.write_text(text)
    out = tmp_path / "out"
    rc = main(["certify", str(cfg), "--out", str(out), "--json", str(tmp_path / "c.json"), "--quiet"])
    assert rc == 0
    assert (out / "certificate.json").exists() and (out / "report.html").exists()
    assert main(["verify", str(tmp_path / "c.json")]) == 0
    d = json.loads((tmp_path / "c.json").read_text())
    d["rho"]["per_joint"][0]["upper"] *= 0.99
    (tmp_path / "t.json").write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["verify", str(tmp_path / "t.json")]) == 1
    outtxt = capsys.readouterr().out
    assert "INVALID" in outtxt and "FAIL" in outtxt
    assert main(["report", str(tmp_path / "c.json"), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "report.md").exists()
    assert main(["verify", str(tmp_path / "nope.json")]) == 2


def test_cli_not_certified_exit_1(tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    text = (resolve_config_path("paper").read_text()
            + "\n[simulation]\nmax_vertices = 2\n")
    cfg.write_text(text)
    rc = main(["certify", str(cfg), "--json", str(tmp_path / "c.json")])
    cap = capsys.readouterr()
    assert rc == 1 and "NOT CERTIFIED" in cap.out
    assert cap.err == ""                      # no progress display when stderr is not a terminal
    assert json.loads((tmp_path / "c.json").read_text())["verdict"] == "not_certified"


def test_progress_only_on_a_tty(monkeypatch, tmp_path, capsys):
    """Progress lines go to stderr on a terminal, and never with --quiet."""
    from rctc.certificate import steps as C
    # fast: the bound step is not run (as when rctc.bound.engine is missing;
    # the CLI imports rctc.bound.engine)
    monkeypatch.setattr(C, "_step_bound", lambda *a: (C._step("not_run", C._bound_message({})), None))
    cfg = tmp_path / "p.toml"
    cfg.write_text(resolve_config_path("light-payload").read_text()
                   .replace("[simulation]", "[simulation]\nenabled = false"))
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(["certify", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert "[1/4] model_audit" in err and "[3/4] bound ... not_run" in err
    assert main(["certify", str(cfg), "--quiet"]) == 1
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out == ""


def test_certify_accepts_a_problem(monkeypatch):
    """certify(Problem) resolves the problem into the certificate's config (default settings)."""
    from rctc.certificate import steps as C
    from rctc.problem.config import problem_to_dict
    from rctc.problem.core import Problem
    # fast: the bound is tested above; a step that did not run can never give "certified"
    monkeypatch.setattr(C, "_step_bound", lambda *a: (C._step("not_run", C._bound_message({})), None))
    c = certify(Problem.paper(), settings={"simulation": {"enabled": False}})
    ref = problem_to_dict(Problem.paper(), simulation={"enabled": False})
    assert c.data["config"] == ref
    assert c.verdict == "not_certified" and c.data["steps"]["simulation"]["status"] == "skipped"


@pytest.mark.slow
def test_three_link_certify_and_verify(tmp_path):
    """A 3-link chain: the verifier re-proves the inertia bounds with arc triangles for the
    (cos q_j, sin q_j) pairs (M is affine in each pair), and the whole certificate is valid."""
    from _tomlw import dumps
    d = {"name": "three", "model": {"links": [
        {"mass": 3.0, "length": 0.6, "viscous": 1.0, "coulomb": 1.0},
        {"mass": 2.0, "length": 0.5, "viscous": 1.0, "coulomb": 1.0},
        {"mass": 1.0, "length": 0.4, "viscous": 1.0, "coulomb": 1.0}]},
        "uncertainty": {"params": ["m1", "m2", "m3"], "default_relative": 0.05},
        "trajectory": {"q_d": ["0.3*sin(pi*t)"] * 3, "t_range": [0.0, 2.0],   # one exact period
                       "periodic": True},
        "disturbance": {"bound": 0.1}, "gains": {"kp": 4.0, "kv": 4.0, "k": 20.0},
        "simulation": {"t_final": 1.0, "max_vertices": 4}}
    cfg = tmp_path / "three.toml"
    cfg.write_text(dumps(d))
    c = certify(load_config(cfg))
    assert c.verdict == "certified", c.reasons
    res = verify_certificate(c.to_dict(), inertia_cells=400_000)
    assert res.valid, res.message


def test_independent_inertia_reproof_is_sound_and_tight():
    """The verifier's own inertia re-proof: proves rctc.lmi.core's bounds for the paper box, refuses a
    bound 0.1 % above an attained eigenvalue, and dense sampling never goes below a proved bound."""
    from rctc.certificate import independent as ind
    from rctc.lmi.core import inertia_bounds
    cfg = load_config("paper")
    p = cfg.problem
    r = inertia_bounds(p.manipulator, p.box)
    res = ind.inertia_eigen_bounds(cfg.resolved, nominal_only=False, mu_lo_claim=r.mu_min,
                                   mu_hi_claim=r.mu_max)
    assert res["proved_lo"] and res["proved_hi"]
    bad = ind.inertia_eigen_bounds(cfg.resolved, nominal_only=False,
                                   mu_lo_claim=res["sampled_min"] * 1.001,
                                   mu_hi_claim=res["sampled_max"] * 0.999)
    assert bad["falsified_lo"] and bad["falsified_hi"] and not bad["proved_lo"]
    rng = np.random.default_rng(7)
    x = p.box.sample(rng, 20000)
    th = p.box.full(x)
    q = rng.uniform(-np.pi, np.pi, (20000, 2))
    ev = np.linalg.eigvalsh(p.manipulator.M(q, th))
    assert ev[:, 0].min() >= r.mu_min and ev[:, -1].max() <= r.mu_max


def test_wrong_generator_model_is_caught_by_the_independent_recheck(monkeypatch):
    """Issue 10: a deliberately wrong model in the generator (the bound engine sees the viscous
    coefficients halved, so its rho and U are too small) gives a self-consistent certificate that
    rctc.bound.verify_partition -- which shares the generator's model -- re-confirms; the verifier's
    own model (rctc.certificate.independent_rho.partition_upper_bounds on the recorded partition)
    refuses it."""
    import dataclasses

    import rctc.bound.engine as B
    import rctc.model.planar as Mdl
    real = Mdl.derive_dynamics

    def wrong(n):
        sd = real(n)
        half = {sd.theta[sd.parameter_names.index(f"v{i}")]:
                sd.theta[sd.parameter_names.index(f"v{i}")] / 2 for i in range(1, n + 1)}
        return dataclasses.replace(sd, F=sd.F.xreplace(half), pi=sd.pi.xreplace(half))

    d = copy.deepcopy(load_config("light-payload").resolved)
    d["simulation"]["enabled"] = False
    honest = certify(config_from_dict(d)).data["k_required"]
    # the bound engine's own point re-evaluation (rho_numeric) gets the same wrong model, so the
    # generator's internal cross-check passes: the only defence left is the verifier
    d_half = copy.deepcopy(d)
    for i, lk in enumerate(d_half["model"]["links"], start=1):
        lk["viscous"] /= 2
        d_half["uncertainty"]["absolute"][f"v{i}"] = [x / 2 for x in d["uncertainty"]["absolute"][f"v{i}"]]
    p_half = config_from_dict(d_half).problem
    iv = [p_half.box.names.index(f"v{i}") for i in (1, 2)]
    real_rho = B.rho_numeric

    def wrong_rho(problem, theta_full, t, e, de, **kw):
        th = np.array(theta_full, dtype=float)
        th[..., iv] /= 2
        return real_rho(p_half, th, t, e, de, **kw)

    monkeypatch.setattr(B, "rho_numeric", wrong_rho)
    monkeypatch.setattr(Mdl, "derive_dynamics", wrong)
    # the problem's DynamicsModel (Manipulator.model) comes from the cached planar_model: rebuild
    # it uncached so that it picks up the wrong derivation
    monkeypatch.setattr(Mdl, "planar_model", Mdl.planar_model.__wrapped__)
    B._build.cache_clear()
    try:
        forged = certify(config_from_dict(d)).to_dict()
        assert forged["k_required"][0] < honest[0] * 0.99     # the wrong model under-estimates U
        res = verify_certificate(forged, only={"upper_bounds"}, n_samples=10)
    finally:
        B._build.cache_clear()
    first = res.first_failure
    assert first["name"] == "upper_bounds", res.message
    assert "not confirmed by the verifier's own model" in first["message"], first["message"]


def test_certificate_does_not_depend_on_the_clock(monkeypatch):
    """Budgets are work units: with a clock running 100x fast (every step 'takes' 100x longer,
    still inside the outer time limit) the certificate is byte-identical (timestamp pinned)."""
    import time as _time
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    d = copy.deepcopy(load_config("light-payload").resolved)
    d["simulation"]["enabled"] = False
    a = certify(config_from_dict(d)).to_json()
    real, t0 = _time.perf_counter, _time.perf_counter()
    monkeypatch.setattr(_time, "perf_counter", lambda: t0 + 100.0 * (real() - t0))
    b = certify(config_from_dict(d)).to_json()
    assert a == b


def test_verify_accepts_a_certificate_object(light):
    """verify_certificate takes the Certificate as well as its dict, with the same checks."""
    a = verify_certificate(light, only={"verdict", "gains"})
    b = verify_certificate(light.to_dict(), only={"verdict", "gains"})
    assert a.checks == b.checks and [c["name"] for c in a.checks if c["run"]][:4] == [
        "schema", "integrity", "config", "text"]
    assert all(c["passed"] for c in a.checks if c["run"])
    forged = Certificate(light.to_dict())
    forged.data["verdict"] = "not_certified"
    res = verify_certificate(forged, only={"verdict"})
    assert not res.valid and res.first_failure["name"] == "integrity"
