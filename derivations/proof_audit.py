"""Run the symbolic audit of the paper's Lyapunov proof and write ``reports/proof-audit.md``.

Usage::

    python derivations/proof_audit.py [--out reports/proof-audit.md] [--json FILE] [--no-n3]

Runs :func:`rctc.papers.ahmed_robust_ctc.findings.audit_proof` for the paper's two-link arm (n = 2)
and for the 3-link
planar model (n = 3, to show the identities do not depend on n = 2) and renders the Markdown
report.  The inertia bounds used for the convergence numbers are the certified ones of
:func:`rctc.lmi.inertia_bounds` (nominal ``M0`` for ``mu_min``, the paper's ±15 % box for
``mu_max``).

Not part of the library; ``tests/test_proof_audit.py`` imports and runs :func:`main`.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # allow `python derivations/proof_audit.py` from a checkout
    sys.path.insert(0, str(ROOT))

from rctc.audit import format_table, render_markdown  # noqa: E402
from rctc.lmi import inertia_bounds  # noqa: E402
from rctc.papers.ahmed_robust_ctc.findings import audit_proof, report_preamble  # noqa: E402
from rctc.problem.core import Problem  # noqa: E402

DEFAULT_OUT = ROOT / "reports" / "proof-audit.md"
COMMAND = "python derivations/proof_audit.py"


def paper_inertia_bounds() -> dict:
    """``mu_min(M0)`` (nominal) and ``mu_max`` over the paper's ±15 % box, both certified by
    :func:`rctc.lmi.inertia_bounds`; an uncertified result is an error (no soft fallback).

    Returns a dict with ``mu_min``, ``mu_max`` [kg m²] and ``source`` (str).
    """
    prob = Problem.paper()
    nom = inertia_bounds(prob.manipulator, prob.box, nominal_only=True)
    box = inertia_bounds(prob.manipulator, prob.box)
    if nom.status != "certified" or box.status != "certified":
        raise RuntimeError(f"rctc.lmi.inertia_bounds not certified ({nom.status}/{box.status})")
    return {"mu_min": float(nom.mu_min), "mu_max": float(box.mu_max),
            "source": "rctc.lmi.inertia_bounds (certified): mu_min of the nominal M0 over q, "
                      "mu_max of M over q and the ±15 % box"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="Markdown report path")
    ap.add_argument("--json", default=None, help="also write the n = 2 findings as JSON")
    ap.add_argument("--no-n3", action="store_true", help="skip the 3-link audit")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    mu = paper_inertia_bounds()
    r2 = audit_proof(2, mu_min=mu["mu_min"], mu_max=mu["mu_max"])
    r2.numbers["inertia"]["source"] = mu["source"]
    results = [r2]
    if not args.no_n3:
        results.append(audit_proof(3))
    print(format_table(r2))
    md = render_markdown(results, preamble=report_preamble(COMMAND))
    md += ("\n## Notes\n\n"
           f"- Inertia bounds for the convergence numbers: {r2.numbers['inertia']['source']}.\n"
           "- The reaching-time bound needs a gain margin eta = min_i (k_i - sup|rho_i|) > 0 over the "
           "invariant tube. For the paper's k = 15 the sampled mismatch alone is far larger (NOTES.md: "
           "|rho_1| ≈ 435 N·m), so the hypothesis of Theorem 1 is not met and neither bound applies; the "
           "certified sup|rho_i| comes from `rctc bound`.\n"
           "- For n = 3 the numbers use a unit chain (m_i = 1 kg, l_i = 1 m, point masses) and its "
           "certified nominal inertia bounds; eq. (37) exists only for the two-link arm.\n")
    print(f"audit took {time.perf_counter() - t0:.1f} s")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(md)
    print(f"wrote {out}")
    if args.json:
        Path(args.json).write_text(json.dumps(r2.to_dict(), indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0 if all(r.corrected_proof_verified for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
