"""The sweep's summary: one row per cell, in cell order, as CSV and as JSON; deterministic bytes.

Columns: ``index``, ``hash`` (the content hash of the cell's store directory), one column per
swept key (its value), then the cell's record columns in the order they first appear (``status``,
``k_scalar_star``, ``k_star_i`` = the certified ``U_i``, ``k_lower_i`` = the witnessed ``L_i``,
``gap_i``, ``k_given_i``, ``margin_rel_i = (k_i - U_i)/U_i``, ``work_used`` in box evaluations,
... depending on ``only``), ``exit_code`` and ``error``.  Floats are written with Python's
shortest round-trip ``repr``; no wall time appears (``timings.csv`` holds those, display only).
The same sweep therefore gives the same bytes on the serial, joblib and Dask engines.
"""
from __future__ import annotations

import csv
import io
from typing import Any

from rctc import jsonio
from rctc.sweep.run import SweepResult

__all__ = ["table", "to_csv", "to_json", "timings_csv", "counts", "SUMMARY_FORMAT"]

SUMMARY_FORMAT = "rctc-sweep-summary/1"


def table(result: SweepResult) -> tuple[list[str], list[dict[str, Any]]]:
    """``(column names, rows as dicts)`` of the summary."""
    keys = [a.key for a in result.spec.axes]
    rec_cols: list[str] = []
    for r in result.rows:
        for name, _v in r["record"]["columns"]:
            if name not in rec_cols:
                rec_cols.append(name)
    names = ["index", "hash"] + keys + rec_cols + ["exit_code", "error"]
    rows = []
    for r in result.rows:
        rec = r["record"]
        row = {"index": r["index"], "hash": r["hash"], **{k: r["values"].get(k) for k in keys}}
        cols = dict(rec["columns"])
        row.update({c: cols.get(c) for c in rec_cols})
        row["exit_code"], row["error"] = rec["exit_code"], rec["error"]
        rows.append(row)
    return names, rows


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return jsonio.canonical_json(v)
    return str(v)


def to_csv(result: SweepResult) -> str:
    """The summary as CSV (``\\n`` line ends, minimal quoting)."""
    names, rows = table(result)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in rows:
        w.writerow([_cell(row[c]) for c in names])
    return buf.getvalue()


def counts(result: SweepResult) -> dict[str, int]:
    """Cells per status, sorted by status."""
    out: dict[str, int] = {}
    for r in result.rows:
        s = r["record"]["status"]
        out[s] = out.get(s, 0) + 1
    return dict(sorted(out.items()))


def to_json(result: SweepResult) -> str:
    """The summary as JSON (the spec, the status counts and the rows; sorted keys)."""
    names, rows = table(result)
    return jsonio.dumps({"format": SUMMARY_FORMAT, "spec": result.spec.to_dict(), "columns": names,
                         "counts": counts(result), "cells": rows})


def timings_csv(result: SweepResult) -> str:
    """Wall seconds of the cells computed by this run (display only; not part of the summary)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "hash", "seconds"])
    for r in result.rows:
        if r["hash"] in result.seconds:
            w.writerow([r["index"], r["hash"], repr(float(result.seconds[r["hash"]]))])
    return buf.getvalue()
