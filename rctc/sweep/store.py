"""Content-addressed results store: ``<root>/<hash[:2]>/<hash>/`` per computed cell.

The hash (:func:`cell_hash`) is the SHA-256 of the canonical JSON of what determines a cell's
result: the resolved config (every default spelled out), what is computed (``only``) and the
options of that computation.  A directory holds ``cell.json`` (the small deterministic record
the summary is made of), the result files (``certificate.json`` for a full certify,
``bound.json``, ``lmi.json`` or ``validate.json``), ``config.json`` (the resolved input) and
``timing.json`` (wall seconds: display only, never part of a summary).

Writes are atomic: the files go into a fresh temporary directory next to the final one, which is
then renamed into place, so a killed run never leaves a half cell (a stale ``.tmp-*`` directory
is ignored and removed by :meth:`Store.clean`).  When two runs finish the same cell, the first
rename wins and the second copy is discarded: a cell is present exactly once.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from rctc.errors import InputError
from rctc.jsonio import dumps, sha256_of

__all__ = ["Store", "cell_hash", "CELL_FORMAT"]

CELL_FORMAT = "rctc-sweep-cell/1"


def cell_hash(resolved: dict, only: str, options: dict) -> str:
    """Hex SHA-256 of ``{"format", "only", "options", "input": resolved}`` (canonical JSON)."""
    return sha256_of({"format": CELL_FORMAT, "only": only, "options": options, "input": resolved})[7:]


class Store:
    """The results directory ``root`` (created on first write)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise InputError("--results", "a directory", str(root), "a file of that name exists")

    def path(self, h: str) -> Path:
        return self.root / h[:2] / h

    def has(self, h: str) -> bool:
        """True iff the cell was completed (its directory and a readable ``cell.json`` exist)."""
        return self.load(h) is not None

    def load(self, h: str) -> dict | None:
        """The ``cell.json`` record of a completed cell, or None."""
        p = self.path(h) / "cell.json"
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) and rec.get("hash") == h else None

    def put(self, h: str, record: dict, files: dict[str, str], timing: dict | None = None) -> bool:
        """Write a completed cell atomically.  Returns False (and writes nothing) when the cell is
        already present."""
        final = self.path(h)
        if final.exists():
            return False
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{h[:16]}-", dir=str(final.parent)))
        except OSError as exc:
            raise InputError("--results", "a writable directory", str(self.root), str(exc)) from None
        try:
            for name, text in sorted(files.items()):
                (tmp / name).write_text(text if text.endswith("\n") else text + "\n", encoding="utf-8")
            if timing is not None:
                (tmp / "timing.json").write_text(dumps(timing) + "\n", encoding="utf-8")
            (tmp / "cell.json").write_text(dumps(record) + "\n", encoding="utf-8")  # last: the marker
            os.chmod(tmp, 0o755 & ~_umask())
            try:
                os.rename(tmp, final)
            except OSError:
                if final.exists():          # another run finished the same cell first
                    shutil.rmtree(tmp, ignore_errors=True)
                    return False
                raise
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return True

    def hashes(self) -> list[str]:
        """The hashes of every completed cell, sorted."""
        if not self.root.is_dir():
            return []
        return sorted(p.name for d in self.root.iterdir() if d.is_dir() and len(d.name) == 2
                      for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")
                      and (p / "cell.json").is_file())

    def clean(self, min_age: float = 3600.0) -> int:
        """Remove temporary directories of killed runs older than ``min_age`` seconds (younger ones
        may belong to a run in progress); returns how many."""
        import time
        n = 0
        now = time.time()
        if self.root.is_dir():
            for d in self.root.iterdir():
                if d.is_dir() and len(d.name) == 2:
                    for p in d.iterdir():
                        if p.name.startswith(".tmp-") and now - _mtime(p) >= min_age:
                            shutil.rmtree(p, ignore_errors=True)
                            n += 1
        return n


def _mtime(p: Path) -> float:
    try:
        return p.stat().st_mtime
    except OSError:
        return 0.0


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m
