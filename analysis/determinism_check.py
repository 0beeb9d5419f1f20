"""Same input, same certificate bytes: regenerate the shipped certificates twice, once under load.

Runs ``rctc certify <name> --json <dir>/<name>.json --quiet`` for ``paper``, ``light-payload`` and
``heavy-payload`` with ``SOURCE_DATE_EPOCH`` pinned, twice: on a quiet machine and while two
busy-loop processes keep both cores saturated.  The certificates must be byte-identical to each
other and to the committed ones in ``reports/certificates/<name>/certificate.json`` (budgets are
work units, so machine load cannot change the partition, the bounds or the verdict).  Writes the
section ``determinism`` of ``reports/benchmarks.md``.

Usage: ``python analysis/determinism_check.py``  (exit 0 iff every pair is identical)
"""
from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPORTS, write_section  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ("paper", "light-payload", "heavy-payload")
EPOCH = "1765756800"   # 2025-12-15T00:00:00Z, the value analysis/make_certificates.py pins


def _burn(stop_at: float) -> None:
    x = 0
    while time.time() < stop_at:
        x = (x * 1103515245 + 12345) % 2147483648


def _certify_all(out: Path) -> dict[str, tuple[int, str, float]]:
    env = dict(os.environ, SOURCE_DATE_EPOCH=EPOCH)
    res = {}
    for ex in EXAMPLES:
        path = out / f"{ex}.json"
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "rctc", "certify", ex, "--json", str(path), "--quiet"],
                           cwd=ROOT, env=env, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else "missing"
        res[ex] = (p.returncode, digest, dt)
    return res


def main() -> int:
    with tempfile.TemporaryDirectory() as d:
        quiet_dir, load_dir = Path(d) / "quiet", Path(d) / "load"
        quiet_dir.mkdir()
        load_dir.mkdir()
        quiet = _certify_all(quiet_dir)
        stop_at = time.time() + 3600
        burners = [mp.Process(target=_burn, args=(stop_at,), daemon=True) for _ in range(2)]
        for b in burners:
            b.start()
        try:
            loaded = _certify_all(load_dir)
        finally:
            for b in burners:
                b.terminate()
    rows, ok = [], True
    for ex in EXAMPLES:
        committed = REPORTS / "certificates" / ex / "certificate.json"
        c_hash = hashlib.sha256(committed.read_bytes()).hexdigest() if committed.exists() else "missing"
        same = quiet[ex][1] == loaded[ex][1] == c_hash
        ok &= same
        rows.append(f"| {ex} | {quiet[ex][0]} | {quiet[ex][2]:.1f} | {loaded[ex][2]:.1f} | "
                    f"`{quiet[ex][1][:16]}` | `{loaded[ex][1][:16]}` | `{c_hash[:16]}` | "
                    f"{'identical' if same else 'DIFFERENT'} |")
    text = "\n".join([
        "## Determinism: certificate bytes on a quiet and on a loaded machine",
        "",
        "Command: `python analysis/determinism_check.py` (SOURCE_DATE_EPOCH pinned; the loaded run has",
        "two busy-loop processes saturating both cores).  SHA-256 of `certificate.json`:",
        "",
        "| config | exit | quiet [s] | loaded [s] | quiet sha256 | loaded sha256 | committed sha256 | |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
    ])
    print(text)
    write_section("determinism", text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
