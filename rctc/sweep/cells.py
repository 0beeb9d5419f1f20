"""The cells of a sweep: grid axes and random axes of ``--set``-style config overrides.

A cell is a tuple of ``(dotted.key, TOML value text)`` overrides applied to the base config
(:func:`rctc.problem.config.apply_overrides`).  Grid axes (``KEY=V1,V2,...``) give the
Cartesian product in the order the axes are given (the first axis varies slowest); random axes
(``KEY=LO:HI``) give ``samples`` cells per grid cell, each drawn uniformly from its own child of
``numpy.random.SeedSequence(seed).spawn(samples)`` (so adding samples never changes the earlier
ones, and no generator is shared between cells).  Values are data: each is parsed as a TOML value
(never evaluated), and the resolved config of a cell is validated as any config.
"""
from __future__ import annotations

import itertools
import math
import re
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from rctc.errors import InputError

__all__ = ["Axis", "Cell", "parse_grid", "parse_random", "make_cells", "split_values", "MAX_CELLS"]

#: the largest sweep accepted (a guard against a typo such as 1e9 samples)
MAX_CELLS = 1_000_000
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


@dataclass(frozen=True)
class Axis:
    """One swept key: grid ``values`` (TOML texts) or a random range ``lo:hi``."""

    key: str
    values: tuple[str, ...] = ()
    lo: float | None = None
    hi: float | None = None

    @property
    def random(self) -> bool:
        return self.lo is not None


@dataclass(frozen=True)
class Cell:
    """One cell: its position in the sweep and its overrides ``((key, TOML text), ...)``."""

    index: int
    overrides: tuple[tuple[str, str], ...]

    def set_args(self) -> list[str]:
        """The overrides as ``KEY=VALUE`` strings (``rctc certify --set``)."""
        return [f"{k}={v}" for k, v in self.overrides]

    def values(self) -> dict[str, Any]:
        """The override values as parsed TOML (for the summary)."""
        return {k: _toml_value(v, k) for k, v in self.overrides}


def _toml_value(text: str, field: str) -> Any:
    try:
        return tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise InputError(field, "a TOML value (number, \"string\", true/false, [array])", text) from None


def split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` at the commas that are outside brackets and quotes
    (``0.1,[440.0, 81.0],"x,y"`` has three values)."""
    out, depth, cur, quote = [], 0, [], None
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def _key_of(spec: str, option: str) -> tuple[str, str]:
    if not isinstance(spec, str) or "=" not in spec:
        raise InputError(option, "KEY=VALUE with a dotted config key, e.g. gains.k=15,50", spec)
    key, _, rest = spec.partition("=")
    key = key.strip()
    if not _KEY.fullmatch(key):
        raise InputError(option, "a dotted key of letters, digits and _ (e.g. model.parameters.m2)", key)
    return key, rest


def parse_grid(spec: str, option: str = "--grid") -> Axis:
    """``KEY=V1,V2,...`` -> a grid :class:`Axis` (each value a TOML value, at least one)."""
    key, rest = _key_of(spec, option)
    vals = split_values(rest)
    if not rest.strip() or any(v == "" for v in vals):
        raise InputError(f"{option} {key}", "a comma-separated list of TOML values, e.g. 0.05,0.1,0.15", rest)
    for v in vals:
        _toml_value(v, f"{option} {key}")
    return Axis(key, tuple(vals))


def parse_random(spec: str, option: str = "--random") -> Axis:
    """``KEY=LO:HI`` -> a random :class:`Axis` (uniform on ``[LO, HI]``, finite, ``LO <= HI``)."""
    key, rest = _key_of(spec, option)
    parts = rest.split(":")
    try:
        lo, hi = (float(p) for p in parts) if len(parts) == 2 else (math.nan, math.nan)
    except ValueError:
        lo = hi = math.nan
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise InputError(f"{option} {key}", "LO:HI with finite numbers LO <= HI, e.g. 0.0:3.0", rest)
    return Axis(key, (), lo, hi)


def _fmt(x: float) -> str:
    """A float as a TOML value text (shortest round-trip repr, always with a dot or exponent)."""
    r = repr(float(x))
    return r if any(c in r for c in ".en") else r + ".0"


def make_cells(axes: list[Axis], *, samples: int = 0, seed: int = 0) -> list[Cell]:
    """Every cell: the grid product of the grid axes, times ``samples`` random draws of the
    random axes (one child ``SeedSequence`` per random cell).  A key may appear only once."""
    keys = [a.key for a in axes]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise InputError("--grid/--random", "each config key swept once", dup[0])
    grid = [a for a in axes if not a.random]
    rand = [a for a in axes if a.random]
    if rand and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise InputError("--samples", "a positive number of random cells (with --random)", samples)
    if not rand and samples:
        raise InputError("--samples", "0 without a --random axis (grid cells are not sampled)", samples)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError("--seed", "an integer >= 0", seed)
    n_grid = math.prod(len(a.values) for a in grid)
    total = n_grid * (samples if rand else 1)
    if total > MAX_CELLS:
        raise InputError("--grid/--samples", f"at most {MAX_CELLS} cells", total)
    draws: list[tuple[tuple[str, str], ...]] = [()]
    if rand:
        children = np.random.SeedSequence(seed).spawn(samples)
        draws = []
        for child in children:
            rng = np.random.default_rng(child)
            draws.append(tuple((a.key, _fmt(rng.uniform(a.lo, a.hi))) for a in rand))
    cells = []
    for combo in itertools.product(*[[(a.key, v) for v in a.values] for a in grid]):
        for d in draws:
            cells.append(Cell(len(cells), tuple(combo) + d))
    return cells
