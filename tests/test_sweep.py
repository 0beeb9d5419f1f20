"""rctc sweep / rctc validate / rctc.progress / bound workers (issue 14; progress of issue 12).

References: the paper setup's bracket 436.32 <= sup|rho_1| <= 437.98 N m (NOTES.md, the bound
with its default budget; reproduced by a 2000-box budget); the rigorous identity that a bigger
box has a bigger supremum (U over the +-15 % box >= L over the +-5 % box with the same nominal);
exactness of a max/sum merge (order independence); byte identity of summaries and bound results.
"""
from __future__ import annotations

import io
import json

import numpy as np
import pytest

from rctc import progress
from rctc.cli import main
from rctc.errors import InputError
from rctc.sweep import Store, execute_sweep, make_cells, parse_grid, parse_random, spec_from
from rctc.sweep import montecarlo as mc
from rctc.sweep import tasks as sweep_tasks
from rctc.sweep.cells import split_values
from rctc.sweep.engines import SerialEngine
from rctc.sweep.run import load_base
from rctc.sweep.summary import to_csv, to_json

GRID = ["uncertainty.default_relative=0.05,0.15", "model.parameters.m2=2.0,3.0"]
SMALL = ["bound.work_budget=2000"]


# ----------------------------------------------------------------------------------------------
# cells
# ----------------------------------------------------------------------------------------------
def test_values_split_outside_brackets_and_quotes():
    assert split_values('0.1,[440.0, 81.0],"a,b", 2') == ["0.1", "[440.0, 81.0]", '"a,b"', "2"]


def test_grid_product_first_axis_slowest_and_random_cells_prefix_stable():
    cells = make_cells([parse_grid("a.x=1,2"), parse_grid("b=3,4,5")])
    assert [c.set_args() for c in cells[:4]] == [["a.x=1", "b=3"], ["a.x=1", "b=4"], ["a.x=1", "b=5"],
                                                  ["a.x=2", "b=3"]]
    assert len(cells) == 6 and [c.index for c in cells] == list(range(6))
    r5 = make_cells([parse_random("m=0.0:3.0")], samples=5, seed=7)
    r3 = make_cells([parse_random("m=0.0:3.0")], samples=3, seed=7)
    assert [c.overrides for c in r3] == [c.overrides for c in r5[:3]]   # one SeedSequence child per cell
    vals = [c.values()["m"] for c in r5]
    assert all(0.0 <= v <= 3.0 for v in vals) and len(set(vals)) == 5
    expect = float(np.random.default_rng(np.random.SeedSequence(7).spawn(5)[4]).uniform(0.0, 3.0))
    assert vals[4] == expect


@pytest.mark.parametrize("bad,field", [("nokey", "--grid"), ("a=", "--grid a"), ("1a=2", "--grid"),
                                       ("a=1,,2", "--grid a"), ("a=[1,", "--grid a")])
def test_bad_grid_specs_name_the_option(bad, field):
    with pytest.raises(InputError) as ei:
        parse_grid(bad)
    assert ei.value.field == field


def test_bad_random_and_duplicate_axes():
    with pytest.raises(InputError, match="LO:HI"):
        parse_random("m=3:1")
    with pytest.raises(InputError, match="each config key swept once"):
        make_cells([parse_grid("a=1"), parse_grid("a=2")])
    with pytest.raises(InputError, match="--samples"):
        make_cells([parse_random("m=0:1")], samples=0)


# ----------------------------------------------------------------------------------------------
# the 4-cell grid of the paper config (--only bound, small budget): values, resume, invalid cells
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    base, table = load_base("paper")
    spec = spec_from("paper", table, grid=GRID, only="bound", set_args=SMALL)
    calls = []
    orig = sweep_tasks.MODES["bound"]

    def counting(cfg, opts):
        calls.append(cfg.input_hash)
        return orig(cfg, opts)
    sweep_tasks.MODES["bound"] = counting
    try:
        first = execute_sweep(spec, base, Store(root / "results"), SerialEngine())
        n_first = len(calls)
        second = execute_sweep(spec, base, Store(root / "results"), SerialEngine())
    finally:
        sweep_tasks.MODES["bound"] = orig
    return root, spec, base, first, second, n_first, len(calls) - n_first


def test_grid_cells_match_the_paper_bracket_and_nest(grid_run):
    _root, _spec, _base, first, _s, _n1, _n2 = grid_run
    rows = {(r["values"]["uncertainty.default_relative"], r["values"]["model.parameters.m2"]): dict(
        r["record"]["columns"]) for r in first.rows}
    assert len(rows) == 4
    paper = rows[(0.15, 2.0)]          # the paper's setup: NOTES.md bracket of sup|rho_1|, sup|rho_2|
    assert 436.3 <= paper["k_lower_1"] <= 436.33 and 437.97 <= paper["k_star_1"] <= 437.99
    assert 80.19 <= paper["k_lower_2"] <= paper["k_star_2"] <= 80.5
    assert paper["status"] == "not_certified" and paper["k_given_1"] == 15.0
    for m2 in (2.0, 3.0):            # the +-15 % box contains the +-5 % box: sup grows
        for j in (1, 2):
            assert rows[(0.15, m2)][f"k_star_{j}"] >= rows[(0.05, m2)][f"k_lower_{j}"]
    for rel in (0.05, 0.15):         # a heavier payload needs more gain on joint 1 (witnessed > certified)
        assert rows[(rel, 3.0)]["k_lower_1"] > rows[(rel, 2.0)]["k_star_1"]


def test_resume_recomputes_nothing_and_gives_the_same_bytes(grid_run):
    root, _spec, _base, first, second, n_first, n_second = grid_run
    assert (n_first, first.computed, first.reused) == (4, 4, 0)
    assert (n_second, second.computed, second.reused) == (0, 0, 4)
    assert to_csv(first) == to_csv(second) and to_json(first) == to_json(second)
    store = Store(root / "results")
    hashes = store.hashes()
    assert hashes == sorted(r["hash"] for r in first.rows)
    for h in hashes:               # a complete cell: record, stored result, resolved input
        d = store.path(h)
        assert {p.name for p in d.iterdir()} == {"cell.json", "bound.json", "config.json", "timing.json"}
        assert json.loads((d / "cell.json").read_text())["hash"] == h


def test_summary_csv_columns_and_order(grid_run):
    _root, _spec, _base, first, _s, _n1, _n2 = grid_run
    lines = to_csv(first).splitlines()
    head = lines[0].split(",")
    assert head[:4] == ["index", "hash", "uncertainty.default_relative", "model.parameters.m2"]
    assert head[-2:] == ["exit_code", "error"] and "k_star_1" in head and "seconds" not in head
    assert [ln.split(",")[0] for ln in lines[1:]] == ["0", "1", "2", "3"]


def test_invalid_cell_is_recorded_and_the_sweep_goes_on(grid_run, tmp_path):
    _root, _spec, base, first, _s, _n1, _n2 = grid_run
    spec = spec_from("paper", {}, grid=["gains.kv=3.0,-1.0"], only="bound", set_args=SMALL)
    res = execute_sweep(spec, base, Store(tmp_path), SerialEngine())
    ok, bad = res.rows
    assert ok["record"]["status"] == "not_certified" and ok["hash"] == first.rows[2]["hash"]
    assert bad["record"]["status"] == "invalid" and bad["hash"] is None
    assert "gains.kv" in bad["record"]["error"] and bad["record"]["exit_code"] == 2
    assert res.failed == 1 and Store(tmp_path).hashes() == [ok["hash"]]


def test_cli_sweep_writes_summary_and_exits_1_on_an_invalid_cell(grid_run, tmp_path, capsys):
    root, *_ = grid_run
    rc = main(["sweep", "paper", "--grid", "gains.kv=3.0,-1.0", "--only", "bound", "--set", SMALL[0],
               "--engine", "serial", "--results", str(root / "results"), "--out", str(tmp_path),
               "--no-plots", "--json", "-"])
    out = capsys.readouterr()
    assert rc == 1
    summary = json.loads(out.out)
    assert summary["counts"] == {"invalid": 1, "not_certified": 1}
    assert (tmp_path / "summary.csv").read_text().count("\n") == 3


def test_unreachable_scheduler_is_exit_2_one_line(capsys, tmp_path):
    rc = main(["sweep", "paper", "--grid", "gains.k=15.0", "--scheduler", "tcp://127.0.0.1:9",
               "--connect-timeout", "0.5", "--results", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("rctc sweep: error: --scheduler:")
    assert not (tmp_path / "r").exists()          # nothing written


# ----------------------------------------------------------------------------------------------
# store
# ----------------------------------------------------------------------------------------------
def test_store_is_atomic_and_keeps_the_first_copy(tmp_path):
    st = Store(tmp_path)
    h = "ab" + "0" * 62
    assert st.put(h, {"hash": h, "v": 1}, {"x.json": "{}"})
    assert not st.put(h, {"hash": h, "v": 2}, {"x.json": "{}"})
    assert st.load(h)["v"] == 1
    (tmp_path / "ab" / ".tmp-stale").mkdir()   # a killed run's temporary directory is not a cell
    assert st.hashes() == [h]

    class Boom(dict):
        def items(self):
            raise RuntimeError("killed while writing")
    h2 = "ab" + "1" * 62
    with pytest.raises(RuntimeError):
        st.put(h2, {"hash": h2}, Boom())
    assert not st.path(h2).exists() and st.hashes() == [h]
    assert sorted(p.name for p in (tmp_path / "ab").iterdir()) == [".tmp-stale", h]


# ----------------------------------------------------------------------------------------------
# Monte Carlo: exact merge, evidence only
# ----------------------------------------------------------------------------------------------
def _shard(j, rho, runs=3, ratio=None):
    return {"shard": j, "runs": runs, "diverged": 0, "sliding_lost": 0, "in_tube": runs, "rho_above_bound": 0,
            **{k: list(rho) for k in mc._MAXIMA},
            "worst_rho_over_upper": None if ratio is None else {"ratio": ratio, "shard": j, "run": 0,
                                                                "theta": [j]}}


def test_merge_is_exact_and_order_independent():
    shards = [_shard(0, [1.0, 5.0], ratio=0.5), _shard(1, [3.0, 0.1], ratio=0.7),
              _shard(2, [2.0, 4.0], ratio=0.7)]
    a = mc.merge_shards(shards)
    b = mc.merge_shards(shards[::-1])
    assert a == b and a["max_abs_rho"] == [3.0, 5.0] and a["runs"] == 9
    assert a["worst_rho_over_upper"]["shard"] == 1       # a tie goes to the earliest shard
    assert mc.outcome(a) == "no_counterexample"
    with pytest.raises(InputError):
        mc.merge_shards(shards[:1] + shards[2:])         # a lost shard is never merged silently


def test_shard_plan_seeds_are_spawned_children():
    tasks = mc.shard_tasks({}, {}, samples=2500, shard_size=1000, seed=3)
    assert [t["size"] for t in tasks] == [1000, 1000, 500]
    ref = np.random.SeedSequence(3).spawn(3)
    assert [t["seed"].spawn_key for t in tasks] == [r.spawn_key for r in ref]


# ----------------------------------------------------------------------------------------------
# progress
# ----------------------------------------------------------------------------------------------
def test_progress_is_silent_by_default_and_throttled_on_a_tty(monkeypatch):
    monkeypatch.delenv("RCTC_PROGRESS", raising=False)
    assert not progress.current().active
    assert not progress.reporter(None, io.StringIO()).active        # a pipe: nothing
    monkeypatch.setenv("RCTC_PROGRESS", "1")
    assert progress.reporter(None, io.StringIO()).active
    assert not progress.reporter(False, io.StringIO()).active        # --quiet wins
    now = [0.0]
    buf = io.StringIO()
    rep = progress.TTYProgress(buf, min_interval=1.0, clock=lambda: now[0])
    with progress.using(rep):
        for i in range(100):
            now[0] = i * 0.05                                         # 5 s in 100 updates
            progress.current().update("bound joint1: boxes", i, 100, "gap 1 %")
        progress.current().update("bound joint1: boxes", 100, 100)   # the final update is shown
    assert progress.current() is not rep
    text = buf.getvalue()
    assert 5 <= rep.writes <= 7 and text.count("\r") == rep.writes and text.endswith("\n")
    assert "100/100 (100 %)" in text and "\n" not in text[:-1]


def test_bound_reports_boxes_and_gap_through_progress():
    from rctc.bound.engine import bound_mismatch
    from rctc.problem.core import Problem
    buf = io.StringIO()
    with progress.using(progress.TTYProgress(buf, min_interval=0.0)):
        bound_mismatch(Problem.paper(), work_budget=200)
    text = buf.getvalue()
    assert "bound joint1: boxes" in text and "bound two_norm: boxes" in text and "gap " in text


# ----------------------------------------------------------------------------------------------
# one problem, both cores
# ----------------------------------------------------------------------------------------------
def _strip_seconds(d):
    if isinstance(d, dict):
        return {k: _strip_seconds(v) for k, v in d.items() if not k.endswith("seconds")}
    if isinstance(d, list):
        return [_strip_seconds(v) for v in d]
    return d


@pytest.mark.slow   # a loky pool start: ~3 s idle, ~15 s on a loaded 2-core machine
def test_bound_with_two_workers_equals_serial():
    from rctc.bound.engine import bound_mismatch
    from rctc.jsonio import dumps
    from rctc.problem.core import Problem
    p = Problem.paper()
    out = [dumps(_strip_seconds(bound_mismatch(p, work_budget=2000, rng=np.random.default_rng(0),
                                               workers=w).to_dict())) for w in (1, 2)]
    assert out[0] == out[1]
    assert '"partition"' in out[0] and '"witness"' in out[0]


def test_workers_is_validated():
    from rctc.bound.engine import bound_mismatch
    from rctc.problem.core import Problem
    with pytest.raises(InputError, match="workers"):
        bound_mismatch(Problem.paper(), workers=0)


@pytest.mark.slow
def test_certificate_bytes_do_not_depend_on_workers(monkeypatch):
    from rctc.certificate.pipeline import certify
    from rctc.problem.config import paper_config
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    cfg = paper_config(overrides=SMALL + ["simulation.max_vertices=4"])
    a = certify(cfg, workers=1).to_json()
    b = certify(cfg, workers=2).to_json()
    assert a == b


# ----------------------------------------------------------------------------------------------
# the [sweep] table, content addressing, the other cell kinds
# ----------------------------------------------------------------------------------------------
def test_sweep_table_and_content_addressing(tmp_path):
    from rctc.problem.config import resolve_config_path
    from rctc.sweep import prepare
    text = resolve_config_path("paper").read_text()
    cfg = tmp_path / "s.toml"
    cfg.write_text(text + '\n[sweep]\nonly = "bound"\ngrid = {"gains.k" = [15.0, 15, 440.0]}\n')
    base, table = load_base(str(cfg))
    assert "sweep" not in base
    spec = spec_from(str(cfg), table, grid=["gains.kp=5.0,5.00"])
    assert spec.only == "bound" and [a.key for a in spec.axes] == ["gains.k", "gains.kp"]
    planned = prepare(spec, base)
    assert len(planned) == 6
    hashes = [p.hash for p in planned]
    # 15.0 and 15, 5.0 and 5.00 are the same resolved config: the same content hash
    assert len(set(hashes[:4])) == 1 and hashes[4] == hashes[5] != hashes[0]
    with pytest.raises(InputError, match="sweep.unknown"):
        cfg.write_text(text + "\n[sweep]\nunknown = 1\n")
        load_base(str(cfg))


@pytest.mark.slow
def test_validate_is_the_same_on_every_engine_and_never_exit_0(tmp_path):
    from rctc.problem.config import paper_config
    from rctc.sweep.engines import JoblibEngine
    from rctc.sweep.validation import validate
    cfg = paper_config(overrides=SMALL + ["gains.k=[440.0, 81.0]"])
    a = validate(cfg, SerialEngine(), samples=30, shard_size=10, seed=5)
    b = validate(cfg, JoblibEngine(2), samples=30, shard_size=10, seed=5)
    assert a == b and a["plan"]["shards"] == 3 and a["merged"]["runs"] == 30
    tasks = mc.shard_tasks(cfg.resolved, a["bound"], samples=30, shard_size=10, seed=5)
    one = [mc.run_shard(t) for t in tasks]
    assert a["merged"]["max_abs_S"] == np.max([s["max_abs_S"] for s in one], axis=0).tolist()
    assert a["outcome"] == "no_counterexample" and a["bound"]["status"] == "certified"
    rc = main(["validate", "paper", "--samples", "20", "--shard-size", "10", "--engine", "serial",
               "--set", SMALL[0], "--set", "gains.k=[440.0, 81.0]", "--quiet"])
    assert rc == 4                      # evidence only: never 0


@pytest.mark.slow
def test_lmi_cell_reports_certified_inertia_bounds():
    from rctc.jsonio import sha256_of
    from rctc.problem.config import paper_config
    cfg = paper_config(overrides=SMALL)
    res = sweep_tasks.run_cell({"index": 0, "hash": "x", "only": "lmi", "options": {},
                                "resolved": cfg.resolved})
    cols = dict(res["record"]["columns"])
    assert res["record"]["error"] is None and cols["inertia"] == "certified"
    # the paper arm's M at the nominal point, q2 = 0: eigenvalues bracket the certified bounds
    M = cfg.problem.manipulator.M(np.zeros(2))
    ev = np.linalg.eigvalsh(M)
    assert cols["mu0_min"] <= ev[0] + 1e-9 and ev[1] <= cols["mu0_max"] + 1e-9
    assert sha256_of(cfg.resolved) == cfg.input_hash
