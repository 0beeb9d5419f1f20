"""Sweeps and Monte Carlo beyond one machine (issue 14): ``rctc sweep`` and ``rctc validate``.

A layer between ``papers`` and ``cli`` (``tests/test_layout.py``):

* :mod:`rctc.sweep.cells` -- grid and random cells of config overrides;
* :mod:`rctc.sweep.store` -- the content-addressed results store (atomic cells);
* :mod:`rctc.sweep.tasks` -- what a cell computes in a worker (certify, bound, lmi, validate);
* :mod:`rctc.sweep.engines` -- serial, joblib (loky, the local default) and Dask distributed;
* :mod:`rctc.sweep.run` -- resolution, resume and the rows; :mod:`rctc.sweep.summary` (CSV,
  JSON) and :mod:`rctc.sweep.plots` (heatmap, k* band);
* :mod:`rctc.sweep.montecarlo` -- sharded Monte-Carlo validation, merged exactly (evidence only).
"""
from rctc.sweep.cells import Axis, Cell, make_cells, parse_grid, parse_random
from rctc.sweep.engines import DaskEngine, JoblibEngine, SerialEngine, make_engine
from rctc.sweep.run import SweepResult, SweepSpec, execute_sweep, load_base, prepare, spec_from
from rctc.sweep.store import Store, cell_hash

__all__ = ["Axis", "Cell", "make_cells", "parse_grid", "parse_random", "DaskEngine", "JoblibEngine",
           "SerialEngine", "make_engine", "SweepResult", "SweepSpec", "load_base", "prepare", "execute_sweep",
           "spec_from", "Store", "cell_hash"]
