"""Test-suite options.

Slow tests (``@pytest.mark.slow``: URDF arms end to end, cold numba compiles, Dask clusters, the
soundness fuzz's large configurations) are skipped by default so that ``python -m pytest -q``
stays a few minutes on 2 cores; ``--run-slow`` (or ``RCTC_RUN_SLOW=1``) runs them too.  CI
(``.ci/run``, the README's test command) passes ``--run-slow``.
"""
from __future__ import annotations

import os

import pytest


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", default=False,
                     help="also run the tests marked slow (CI does)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow") or os.environ.get("RCTC_RUN_SLOW") == "1":
        return
    if config.getoption("-m"):   # an explicit marker expression decides on its own
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (CI does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
