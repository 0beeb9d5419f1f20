"""analysis/bench_dynamics.py runs (small sizes) and its accuracy columns hold: rctc's batched
forward dynamics agrees with Pinocchio's ``aba`` (reference) and with the CasADi Function."""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "analysis"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))


@pytest.fixture(scope="module")
def bench():
    pytest.importorskip("pinocchio")
    return importlib.import_module("bench_dynamics")


def test_bench_arm_small(bench):
    from rctc.model.planar import paper_arm
    for arm in (paper_arm(), bench.three_link_arm()):
        r = bench.bench_arm(arm, batch=300, single=20, repeat=1)
        assert r["max_abs_diff_vs_aba"] <= 1e-9            # issue 2 tolerance vs Pinocchio
        assert r["max_abs_diff_casadi_vs_numpy"] <= 1e-9
        assert max(r["max_abs_diff_vs_pinocchio"].values()) <= 1e-9
        assert r["max_abs_diff_numba_vs_aba"] <= 1e-9      # issue 15: the numba kernels
        assert r["lanes_equal_scalar"] and r["forward_kind"] == "dynamics"   # same bits
        assert all(v > 0 for v in r["evals_per_s"].values())


@pytest.mark.slow
def test_bench_urdf_small(bench):
    """UR5: the numba forward dynamics agrees with Pinocchio aba on the benchmark's states."""
    r = bench.bench_urdf("ur5", batch=200, single=20, repeat=1, cxx=False)   # the C++ build takes minutes
    assert r["max_abs_diff_numba_vs_aba"] <= 1e-9 and r["n"] == 6
    assert all(v > 0 for v in r["evals_per_s"].values())
    # the lanes kernel runs the smallest forward program (op counts of the recorded programs)
    ops = r["ops"]
    assert r["forward_kind"] == "crba" and min(ops.values()) == ops["CRBA + RNEA (forward_crba) + Cholesky"]


@pytest.mark.slow
def test_bench_main_small(bench, capsys):
    assert bench.main(["--batch", "500", "--single", "20", "--repeat", "1", "--no-write", "--robots", "",
                       "--no-startup"]) == 0
    out = capsys.readouterr().out
    assert "Pinocchio `aba`, per state from Python" in out and "| 3 |" in out
    assert "Issue 15 targets" in out and out.count("**met**") + out.count("**NOT met**") == 2
