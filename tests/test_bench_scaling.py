"""analysis/bench_scaling.py on a tiny case (arm3, budget 50): the rows are well formed and the
ordering holds per joint:

    plain interval (no splitting) >= rctc's U >= rctc's L >= any sampled maximum,

(the first two are rigorous upper bounds of the same supremum, the last two attained values: every
rigorous bound above every attained value is a theorem, a violation means an unsound bound; the
other two links are what the methods deliver on this case), plus the growth-exponent fit on an exact
power law and the parameter counts of the Panda ladder of part (b)."""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "analysis"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))


@pytest.fixture(scope="module")
def bench():
    return importlib.import_module("bench_scaling")


@pytest.fixture(scope="module")
def arm3_row(bench):
    return bench.run_bound("arm3", bench.example("arm3"), 50)


def test_arm3_row_well_formed(arm3_row):
    r = arm3_row
    assert r["n"] == 3 and r["n_unc"] == 13 and r["budget"] == 50
    # masses, inertia scalings, friction and the payload mass all enter rho affinely: none is split
    assert r["n_lin"] == 13 and r["D"] == 1 + 2 * 3      # t, e1..e3, de1..de3
    assert r["work"] >= 50 and r["cpu_s"] > 0
    for key in ("U", "L", "gap"):
        assert len(r[key]) == 3 and all(np.isfinite(r[key]))
    U, L = np.array(r["U"]), np.array(r["L"])
    assert np.all(L > 0) and np.all(U >= L)
    np.testing.assert_allclose(r["gap"], (U - L) / L, rtol=1e-12)
    assert r["status"] in ("certified", "not_certified", "inconclusive")


def test_arm3_compare_ordering(bench, arm3_row):
    c = bench.compare(arm3_row, t_cells=8)
    U, L = np.array(arm3_row["U"]), np.array(arm3_row["L"])
    assert c["n_samples"] == arm3_row["work"] and c["t_cells"] == 8
    attained = np.maximum.reduce([L, np.array(c["sampled_uniform"]), np.array(c["sampled_ends"])])
    for key in ("natural", "plain_1", "plain_8", "plain_same"):
        # every rigorous upper bound is above every attained value (a theorem)
        assert np.all(np.array(c[key]) >= attained), key
    # one evaluation over the unsplit domain is no tighter than branch and bound (empirical; at a
    # tiny budget rctc's U can be looser than plain interval arithmetic on many time cells)
    for key in ("natural", "plain_1"):
        assert np.all(np.array(c[key]) >= U * (1 - 1e-12)), key
    # plain interval arithmetic over the whole domain is looser than the branch-and-bound bound
    assert np.all(np.array(c["plain_1"]) > U)
    for key in ("sampled_uniform", "sampled_ends"):
        s = np.array(c[key])
        # a sampled maximum is attained: above U would falsify the rigorous bound (a theorem);
        # at or below L is what the witness search (every affine parameter at its maximising end,
        # then IPOPT) delivers on this all-affine box with these seeds -- a property of the search
        assert np.all(s > 0) and np.all(s <= U) and np.all(s <= L * (1 + 1e-9)), key


def test_loglog_slope_exact_power_law(bench):
    x = np.array([8.0, 22.0, 29.0, 50.0, 74.0])
    assert bench.loglog_slope(x, 3.0 * x ** 2.5) == pytest.approx(2.5, abs=1e-12)


@pytest.mark.slow
def test_panda_parameter_ladder(bench):
    """Part (b)'s configs have 8 -> 74 uncertain parameters (7 masses + payload; + 14 friction;
    + 7 inertia scalings; + 21 COM coordinates; + 3 payload COM; + 21 joint offsets)."""
    from rctc.problem.config import config_from_dict
    counts = [config_from_dict(raw).problem.box.n_uncertain for _label, raw in bench.param_cases()]
    assert counts == [8, 22, 29, 50, 53, 74]
