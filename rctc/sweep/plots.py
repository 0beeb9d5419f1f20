"""Plots of a sweep (matplotlib ``Figure`` API on the Agg canvas; no pyplot, no display).

* :func:`heatmap` -- two swept keys: the verdict of each cell (colour) with its scalar ``k*``
  written in it, and ``k*`` itself as a colour map.
* :func:`band` -- one swept key: ``k*_i = U_i`` (certified upper bound) per joint against the key,
  with the band ``[L_i, U_i]`` (``L_i`` witnessed: the true ``sup |rho_i|`` lies in the band) and
  the given gains.

Axis values are placed in sweep order; numbers are labelled with ``%g``.  Cells without a value
(an invalid config, a failure) are grey.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from rctc.sweep.run import SweepResult
from rctc.sweep.summary import table

__all__ = ["heatmap", "band", "write_plots", "VERDICT_COLOURS"]

VERDICT_COLOURS = {"certified": "#2e8b57", "inconclusive": "#e0b000", "not_certified": "#c0392b",
                   "no_counterexample": "#7fb3d5", "refuted": "#8e44ad", "control_failed": "#d35400"}
_OTHER = "#b0b0b0"


def _label(v: Any) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _levels(rows: list[dict], key: str) -> list:
    out = []
    for r in rows:
        if r[key] not in out:
            out.append(r[key])
    return out


def heatmap(result: SweepResult, x_key: str, y_key: str, *, title: str = "") -> Figure:
    """Verdict and ``k*`` over two swept keys (other keys: the first row of each pair wins)."""
    _, rows = table(result)
    xs, ys = _levels(rows, x_key), _levels(rows, y_key)
    status = np.full((len(ys), len(xs)), "", dtype=object)
    kstar = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        i, j = ys.index(r[y_key]), xs.index(r[x_key])
        if status[i, j] == "":
            status[i, j] = r["status"]
            if r.get("k_scalar_star") is not None:
                kstar[i, j] = r["k_scalar_star"]
    names = sorted({s for s in status.ravel() if s})
    colours = [VERDICT_COLOURS.get(s, _OTHER) for s in names]
    code = np.vectorize(lambda s: names.index(s) if s in names else np.nan, otypes=[float])(status)
    fig = Figure(figsize=(11, 4.6))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.imshow(code, cmap=ListedColormap(colours or [_OTHER]), vmin=-0.5, vmax=max(len(names), 1) - 0.5,
               origin="lower", aspect="auto")
    for i in range(len(ys)):
        for j in range(len(xs)):
            if np.isfinite(kstar[i, j]):
                v = kstar[i, j]
                ax1.text(j, i, f"{v:.0f}" if v >= 100 else f"{v:.3g}", ha="center", va="center", fontsize=7)
    handles = [ax1.add_patch(_patch(c)) for c in colours]
    ax1.legend(handles, names, fontsize=7, loc="upper left", bbox_to_anchor=(0, -0.25), ncol=3)
    im = ax2.imshow(kstar, origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(im, ax=ax2, label="certified k* = max_i U_i  [N m]")
    for ax, what in ((ax1, "verdict (numbers: k*)"), (ax2, "k*")):
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45, fontsize=7)
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize=7)
        ax.set_xlabel(x_key)
        ax.set_ylabel(y_key)
        ax.set_title(what, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _patch(colour: str):
    from matplotlib.patches import Rectangle
    return Rectangle((0, 0), 0, 0, facecolor=colour, edgecolor="none")


def band(result: SweepResult, x_key: str, *, fixed: dict | None = None, title: str = "") -> Figure:
    """``k*_i = U_i`` against one swept key with the ``[L_i, U_i]`` band and the given ``k_i``
    (rows whose other swept keys equal ``fixed``)."""
    _, rows = table(result)
    rows = [r for r in rows if r.get("k_star_1") is not None
            and all(r[k] == v for k, v in (fixed or {}).items())]
    fig = Figure(figsize=(6.5, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    numeric = all(isinstance(r[x_key], (int, float)) and not isinstance(r[x_key], bool) for r in rows)
    xs = [r[x_key] if numeric else i for i, r in enumerate(rows)]
    order = np.argsort(xs, kind="stable") if numeric else np.arange(len(rows))
    xs = np.asarray(xs, float)[order]
    i = 1
    while rows and f"k_star_{i}" in rows[0]:
        U = np.array([rows[o][f"k_star_{i}"] for o in order], float)
        L = np.array([np.nan if rows[o][f"k_lower_{i}"] is None else rows[o][f"k_lower_{i}"] for o in order])
        line, = ax.plot(xs, U, marker=".", label=f"joint {i}: U (certified k*)")
        ax.fill_between(xs, L, U, alpha=0.3, color=line.get_color(), label=f"joint {i}: [L, U]")
        K = np.array([rows[o].get(f"k_given_{i}", np.nan) for o in order], float)
        if np.all(np.isfinite(K)):
            ax.plot(xs, K, ls="--", color=line.get_color(), lw=0.8, label=f"joint {i}: given k")
        i += 1
    if not numeric:
        ax.set_xticks(xs, [_label(rows[o][x_key]) for o in order], rotation=45, fontsize=7)
    ax.set_xlabel(x_key)
    ax.set_ylabel("gain [N m]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def write_plots(result: SweepResult, out_dir: str | Path) -> list[Path]:
    """``heatmap.png`` (two or more swept keys: the first two) and ``k_star.png`` (k* against the
    first swept key) into ``out_dir``; returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    keys = [a.key for a in result.spec.axes]
    written = []
    if len(keys) >= 2:
        p = out / "heatmap.png"
        heatmap(result, keys[0], keys[1]).savefig(p, dpi=110, metadata={"Software": None})
        written.append(p)
    _, rows = table(result)
    if keys and any(r.get("k_star_1") is not None for r in rows):
        p = out / "k_star.png"
        fixed = {k: _levels(rows, k)[0] for k in keys[1:]}
        title = ", ".join(f"{k} = {_label(v)}" for k, v in fixed.items())
        band(result, keys[0], fixed=fixed, title=title).savefig(p, dpi=110, metadata={"Software": None})
        written.append(p)
    return written
