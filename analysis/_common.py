"""Shared helpers for the analysis scripts (not part of the library API)."""
from __future__ import annotations

import re
from pathlib import Path

REPORTS = Path(__file__).resolve().parent.parent / "reports"


def write_section(name: str, text: str, path: Path | None = None) -> Path:
    """Replace (or append) the block ``<!-- BEGIN name --> ... <!-- END name -->`` of a report."""
    path = Path(path) if path is not None else REPORTS / "benchmarks.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    old = path.read_text() if path.exists() else (
        "# Benchmarks\n\nEach section is written by the script named in it; re-run that script to "
        "refresh it. Machine: 2 cores, 24 GB (see each section for the exact command).\n\n")
    block = f"<!-- BEGIN {name} -->\n{text.rstrip()}\n<!-- END {name} -->"
    pat = re.compile(rf"<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->", re.S)
    new = pat.sub(lambda _m: block, old) if pat.search(old) else old.rstrip() + "\n\n" + block + "\n"
    path.write_text(new)
    return path
