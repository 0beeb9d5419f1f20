"""rctc sweep on Dask distributed (issue 14): a loopback ``LocalCluster`` with 2 worker processes.

* the summary equals the serial and the joblib run's, byte for byte (same cells, same records);
* killing one worker process mid-sweep (``os.kill`` of its pid) loses no cell: the scheduler
  reschedules the task, and every cell is present exactly once (summary rows and store).
"""
from __future__ import annotations

import os
import signal

import pytest

from rctc.sweep import Store, execute_sweep, spec_from
from rctc.sweep.engines import DaskEngine, JoblibEngine, SerialEngine
from rctc.sweep.run import load_base
from rctc.sweep.summary import to_csv, to_json

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.slow   # a LocalCluster start and ~10 bounds: ~30-60 s on 2 loaded cores

GRID = ["uncertainty.default_relative=0.05,0.15", "model.parameters.m2=2.0,3.0"]
SMALL = ["bound.work_budget=2000"]


@pytest.fixture(scope="module")
def cluster():
    cl = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None)
    try:
        yield cl
    finally:
        cl.close()


def _run(tmp, engine, grid=GRID, on_result=None):
    base, table = load_base("paper")
    spec = spec_from("paper", table, grid=grid, only="bound", set_args=SMALL)
    try:
        return execute_sweep(spec, base, Store(tmp), engine, on_result=on_result)
    finally:
        engine.close()


def test_dask_summary_equals_serial_and_joblib_byte_for_byte(cluster, tmp_path):
    serial = _run(tmp_path / "serial", SerialEngine())
    joblib_ = _run(tmp_path / "joblib", JoblibEngine(2))
    dask_ = _run(tmp_path / "dask", DaskEngine(cluster.scheduler_address))
    assert dask_.computed == joblib_.computed == serial.computed == 4
    assert to_csv(dask_) == to_csv(serial) == to_csv(joblib_)
    assert to_json(dask_) == to_json(serial) == to_json(joblib_)
    for name in ("serial", "dask"):   # the stored records are the same files
        st = Store(tmp_path / name)
        assert [st.load(h) for h in st.hashes()] == [Store(tmp_path / "joblib").load(h)
                                                     for h in Store(tmp_path / "joblib").hashes()]


def test_killing_a_worker_mid_sweep_loses_no_cell(cluster, tmp_path):
    grid = ["uncertainty.default_relative=0.04,0.08,0.12", "model.parameters.m2=1.5,2.5"]
    engine = DaskEngine(cluster.scheduler_address)
    client = engine.client
    killed = []

    def kill_one_busy_worker(_res):
        if killed:
            return
        busy = {w: keys for w, keys in client.processing().items() if keys}
        if not busy:
            return
        pids = client.run(os.getpid, workers=[sorted(busy)[0]])
        pid = next(iter(pids.values()))
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    res = _run(tmp_path / "dask", engine, grid, on_result=kill_one_busy_worker)
    assert killed, "no worker was busy after the first result: nothing was tested"
    assert [r["index"] for r in res.rows] == list(range(6))
    assert all(r["record"]["status"] in ("certified", "not_certified", "inconclusive") for r in res.rows)
    hashes = [r["hash"] for r in res.rows]
    assert len(set(hashes)) == 6 and Store(tmp_path / "dask").hashes() == sorted(hashes)
    ref = _run(tmp_path / "serial", SerialEngine(), grid)
    assert to_csv(res) == to_csv(ref)
