"""Certificates and reports of the paper's setup and the shipped examples -> reports/certificates/.

Runs exactly what a user runs::

    rctc certify <example> --out reports/certificates/<example> --quiet     # exit 0 / 1
    rctc verify reports/certificates/<example>/certificate.json              # exit 0 = valid

for ``paper`` (the built-in setup, Section 5 of the paper), ``light-payload`` and
``heavy-payload`` (rctc/examples), and writes the index ``reports/certificates/README.md``.

``SOURCE_DATE_EPOCH`` is pinned, so the certificates are byte-reproducible
(``python analysis/determinism_check.py`` regenerates them on a quiet and on a loaded machine and
compares the bytes).

Usage: ``python analysis/make_certificates.py``
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "reports" / "certificates"
EXAMPLES = ("paper", "light-payload", "heavy-payload")
#: pinned timestamp (2025-12-15T00:00:00Z) so that the committed certificates are byte-reproducible
EPOCH = "1765756800"


def _run(args: list[str]) -> tuple[int, str, float]:
    t0 = time.perf_counter()
    env = dict(os.environ, SOURCE_DATE_EPOCH=EPOCH)
    p = subprocess.run([sys.executable, "-m", "rctc", *args], capture_output=True, text=True, cwd=ROOT,
                       env=env)
    return p.returncode, p.stdout + p.stderr, time.perf_counter() - t0


def main() -> int:
    rows = []
    for ex in EXAMPLES:
        rc_c, out_c, t_c = _run(["certify", ex, "--out", str(OUT / ex), "--quiet"])
        rc_v, out_v, t_v = _run(["verify", str(OUT / ex / "certificate.json"), "--quiet"])
        d = json.loads((OUT / ex / "certificate.json").read_text())
        rows.append((ex, rc_c, t_c, rc_v, t_v, d))
        print(f"{ex}: certify exit {rc_c} ({t_c:.1f} s), verify exit {rc_v} ({t_v:.1f} s)")
    lines = [
        "# Certificates of the paper's setup and the shipped examples",
        "",
        "Written by `python analysis/make_certificates.py`, which runs, for each config,",
        "`rctc certify <name> --out reports/certificates/<name> --quiet` and",
        "`rctc verify reports/certificates/<name>/certificate.json`.  Each directory holds",
        "`certificate.json` (schema `rctc/certificate/schema/certificate.schema.json`), `report.html`",
        "(self-contained) and `report.md` with `plots/`.  Law: the corrected robust CTC",
        "(`- k sign(S)`, DESIGN.md); condition `k_i >= sup |rho_i|` per joint.",
        "",
        "| config | verdict | `rctc certify` exit | `rctc verify` exit | k_given | k_required (certified U) "
        "| witnessed L | gap | mu_min(M), mu_max(M) | simulation |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ex, rc_c, t_c, rc_v, t_v, d in rows:
        pj = d["rho"]["per_joint"] if d.get("rho") else []
        fmt = lambda xs: "[" + ", ".join(f"{x:.4g}" for x in xs) + "]"  # noqa: E731
        lt = d["lmi"]["inertia_true"] or {}
        lines.append(
            f"| [{ex}]({ex}/report.md) | **{d['verdict']}** | {rc_c} | {rc_v} | {fmt(d['k_given'])} | "
            f"{fmt([j['upper'] for j in pj])} | {fmt([j['lower'] for j in pj])} | "
            f"{fmt([100 * j['gap'] for j in pj])} % | {lt.get('mu_min', float('nan')):.4g}, "
            f"{lt.get('mu_max', float('nan')):.4g} | {d['steps']['simulation']['status']} |")
    lines += ["", "Reasons (not certified):", ""]
    for ex, *_, d in rows:
        for r in d["reasons"]:
            lines.append(f"- `{ex}`: {r}")
    lines += ["", "Configs: `paper` = `rctc certify` without a config (`rctc/papers/ahmed_robust_ctc/paper.toml`); "
              "`light-payload`, `heavy-payload` = `rctc/examples/*.toml` (comments in the files say what "
              "they model).", ""]
    (OUT / "README.md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
