"""A sweep from start to end: the spec, per-cell resolution, the store, the engine, the rows.

:func:`prepare` resolves every cell in the calling process (overrides -> a validated resolved
config -> its content hash); a cell whose config is invalid keeps its error and is never sent to
a worker.  :func:`execute_sweep` takes the cells already in the store from the store (nothing
recomputed), sends the others to the engine once per distinct hash, writes each result into the
store as it arrives (so an interrupted sweep loses only the cells in flight), and returns the
rows in cell order.  The rows hold only deterministic data; wall times are kept apart
(``SweepResult.seconds``).
"""
from __future__ import annotations

import copy
import time
import tomllib
from dataclasses import dataclass, field
from typing import Any, Callable

from rctc import progress as _progress
from rctc.errors import ConfigError, InputError
from rctc.problem.config import apply_overrides, config_from_dict, resolve_config_path
from rctc.sweep.cells import Axis, Cell, make_cells, parse_grid, parse_random
from rctc.sweep.store import Store, cell_hash
from rctc.sweep.tasks import MODES, error_result, run_cell

__all__ = ["SweepSpec", "Planned", "SweepResult", "load_base", "spec_from", "prepare", "execute_sweep"]

_SWEEP_KEYS = ("grid", "random", "samples", "seed", "only", "validate_samples", "shard_size")


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep: the base config (its name as given), the axes, what each cell computes."""

    config: str
    axes: tuple[Axis, ...]
    samples: int = 0
    seed: int = 0
    only: str = "certify"
    set_args: tuple[str, ...] = ()
    options: dict = field(default_factory=dict)

    def cells(self) -> list[Cell]:
        return make_cells(list(self.axes), samples=self.samples, seed=self.seed)

    def to_dict(self) -> dict:
        axes = [{"key": a.key, "lo": a.lo, "hi": a.hi} if a.random
                else {"key": a.key, "values": list(a.values)} for a in self.axes]
        return {"config": self.config, "axes": axes, "samples": self.samples, "seed": self.seed,
                "only": self.only, "set": list(self.set_args), "options": dict(self.options)}


@dataclass
class Planned:
    """A cell after resolution: its hash and resolved config, or the error that stops it."""

    cell: Cell
    hash: str | None
    resolved: dict | None
    error: str | None


@dataclass
class SweepResult:
    """Rows in cell order (``{"index", "hash", "values", "record"}``) and the run's counts."""

    spec: SweepSpec
    rows: list[dict]
    computed: int
    reused: int
    seconds: dict[str, float]

    @property
    def failed(self) -> int:
        return sum(1 for r in self.rows if r["record"]["status"] in ("invalid", "numerical_failure", "error"))


def load_base(config: str) -> tuple[dict, dict]:
    """``(raw config without its [sweep] table, the [sweep] table)`` of a TOML path or example name."""
    p = resolve_config_path(config)
    try:
        raw = tomllib.loads(p.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise InputError("config", "an existing TOML file or a shipped example name", str(config)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("config", "a readable UTF-8 TOML file", str(config), str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError("config", "valid TOML", str(config), " ".join(str(exc).split())) from None
    table = raw.pop("sweep", {})
    if not isinstance(table, dict):
        raise InputError("sweep", "a table", table)
    for k in table:
        if k not in _SWEEP_KEYS:
            raise InputError(f"sweep.{k}", f"one of {list(_SWEEP_KEYS)}", k)
    return raw, table


def _toml_text(v: Any, where: str) -> str:
    """A value of the ``[sweep]`` table back as TOML value text (for ``--set``-style overrides)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_text(x, where) for x in v) + "]"
    raise InputError(where, "numbers, strings, booleans or arrays", v)


def _int_opt(v: Any, field_: str, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise InputError(field_, f"an integer >= {lo}", v)
    return v


def spec_from(config: str, table: dict, *, grid: list[str] = (), random: list[str] = (),
              samples: int | None = None, seed: int | None = None, only: str | None = None,
              set_args: list[str] = (), validate_samples: int | None = None,
              shard_size: int | None = None) -> SweepSpec:
    """The spec from the ``[sweep]`` table and the command-line options (an option wins over the
    table; a ``--grid``/``--random`` key replaces the table's axis of that key)."""
    axes: dict[str, Axis] = {}
    tgrid, trand = table.get("grid", {}), table.get("random", {})
    if not isinstance(tgrid, dict) or not isinstance(trand, dict):
        raise InputError("sweep.grid/sweep.random", "tables of key = [values] / key = [lo, hi]",
                         [tgrid, trand])
    for k, vals in tgrid.items():
        if not isinstance(vals, list) or not vals:
            raise InputError(f"sweep.grid.{k}", "a non-empty array of values", vals)
        text = ",".join(_toml_text(v, f"sweep.grid.{k}") for v in vals)
        axes[k] = parse_grid(f"{k}={text}", f"sweep.grid.{k}")
    for k, rng_ in trand.items():
        if not (isinstance(rng_, list) and len(rng_) == 2):
            raise InputError(f"sweep.random.{k}", "[lo, hi]", rng_)
        axes[k] = parse_random(f"{k}={_toml_text(rng_[0], k)}:{_toml_text(rng_[1], k)}", f"sweep.random.{k}")
    for spec in grid:
        a = parse_grid(spec)
        axes[a.key] = a
    for spec in random:
        a = parse_random(spec)
        axes[a.key] = a
    if not axes:
        raise InputError("--grid", "at least one --grid KEY=V1,V2,... or --random KEY=LO:HI (or a [sweep] "
                         "table)", None)
    only = only if only is not None else table.get("only", "certify")
    if only not in MODES:
        raise InputError("--only", f"one of {sorted(MODES)}", only)
    any_random = any(a.random for a in axes.values())
    samples = samples if samples is not None else table.get("samples", 0 if not any_random else None)
    seed = _int_opt(seed if seed is not None else table.get("seed", 0), "--seed", 0)
    options: dict = {}
    if only == "validate":
        options = {"samples": _int_opt(validate_samples if validate_samples is not None
                                       else table.get("validate_samples", 1000), "--validate-samples", 1),
                   "shard_size": _int_opt(shard_size if shard_size is not None
                                          else table.get("shard_size", 1000), "--shard-size", 1),
                   "seed": seed}
    spec = SweepSpec(str(config), tuple(axes.values()), samples, seed, only, tuple(set_args), options)
    spec.cells()   # validates the counts now (bad input before anything runs)
    return spec


def prepare(spec: SweepSpec, base_raw: dict) -> list[Planned]:
    """Resolve every cell (in this process): hash and resolved config, or its error."""
    out = []
    for cell in spec.cells():
        try:
            raw = apply_overrides(copy.deepcopy(base_raw), list(spec.set_args) + cell.set_args())
            cfg = config_from_dict(raw, source=spec.config)
        except ConfigError as exc:
            out.append(Planned(cell, None, None, "; ".join(" ".join(str(p).split()) for p in exc.problems)))
            continue
        except InputError as exc:
            out.append(Planned(cell, None, None, " ".join(str(exc).split())))
            continue
        out.append(Planned(cell, cell_hash(cfg.resolved, spec.only, spec.options), cfg.resolved, None))
    return out


def _task(p: Planned, spec: SweepSpec) -> dict:
    return {"index": p.cell.index, "hash": p.hash, "only": spec.only, "options": spec.options,
            "resolved": p.resolved}


def execute_sweep(spec: SweepSpec, base_raw: dict, store: Store, engine, *,
              on_result: Callable[[dict], None] | None = None) -> SweepResult:
    """Run the cells not yet in ``store`` on ``engine``; see the module docstring.

    ``on_result(result)`` is called for every result as it arrives (tests use it to kill a
    worker mid-sweep).  Progress (cells done / total, ETA, failures) goes to
    :func:`rctc.progress.current`.
    """
    planned = prepare(spec, base_raw)
    records: dict[str, dict] = {}
    reused = 0
    todo: dict[str, Planned] = {}
    for p in planned:
        if p.hash is None or p.hash in records or p.hash in todo:
            continue
        rec = store.load(p.hash)
        if rec is not None:
            records[p.hash] = rec
            reused += 1
        else:
            todo[p.hash] = p
    rep = _progress.current()
    total, done, failures = len(planned), len(planned) - len(todo), 0
    failures = sum(1 for p in planned if p.hash is None)
    seconds: dict[str, float] = {}
    computed = 0
    t0 = time.perf_counter()

    def on_error(task: dict, exc: BaseException) -> dict:
        return error_result(task, "error", f"worker lost or task failed: {type(exc).__name__}: {exc}")

    rep.update("sweep: cells", done, total, f"{reused} from the store")
    for res in engine.map_unordered(run_cell, [_task(p, spec) for p in todo.values()], on_error):
        h = res["hash"]
        if h in records:          # a rescheduled duplicate: the cell is present once
            continue
        computed += 1
        if res["store"]:
            store.put(h, res["record"], res["files"], {"seconds": res["seconds"]})
        records[h] = res["record"]
        seconds[h] = res["seconds"]
        done += sum(1 for p in planned if p.hash == h)
        failures += res["record"]["status"] in ("invalid", "numerical_failure", "error")
        rep.update("sweep: cells", done, total, f"{failures} failed" if failures else "")
        if on_result is not None:
            on_result(res)
    rep.finish("sweep: cells", f"{total} cells: {computed} computed, {reused} from the store, "
                               f"{failures} failed ({time.perf_counter() - t0:.1f} s)")
    rows = []
    for p in planned:
        if p.hash is None:
            task = {"index": p.cell.index, "hash": None, "only": spec.only, "options": spec.options}
            rec = error_result(task, "invalid", p.error)["record"]
        else:
            rec = records.get(p.hash)
            if rec is None:
                raise InputError("sweep", "a result for every cell", p.cell.index, "the engine lost a cell")
        rows.append({"index": p.cell.index, "hash": p.hash, "values": p.cell.values(), "record": rec})
    return SweepResult(spec, rows, computed, reused, seconds)
