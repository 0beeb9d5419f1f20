"""Plain-text and Markdown rendering of :class:`rctc.audit.registry.ProofAuditResult` (deterministic)."""
from __future__ import annotations

import json
import textwrap

from rctc.audit.registry import STATUSES, ProofAuditResult, jsonable

__all__ = ["format_table", "render_markdown"]


def format_table(result: ProofAuditResult, *, width: int = 100) -> str:
    """Readable plain-text table of the findings, one block per finding."""
    lines = [f"{result.title}, n = {result.n} links", f"{'eq':<14}{'status':<13}statement",
             "-" * width]
    for f in result.findings:
        st = textwrap.wrap(f.statement, width - 27) or [""]
        lines.append(f"{f.equation:<14}{f.status:<13}{st[0]}")
        lines += [" " * 27 + s for s in st[1:]]
        if f.corrected:
            lines += [" " * 27 + s for s in textwrap.wrap("corrected: " + f.corrected, width - 27)]
    lines.append("-" * width)
    counts = {s: sum(f.status == s for f in result.findings) for s in STATUSES}
    lines.append(", ".join(f"{v} {k}" for k, v in counts.items())
                 + f"; corrected proof identities verified: {sum(result.identities.values())}/"
                 f"{len(result.identities)}")
    c = result.numbers.get("convergence", {})
    if c:
        lines.append(f"gamma = {c['gamma']:.6g} 1/s; e-folding {c['e_fold_time_s']:.4g} s; 1 % after "
                     f"{c['one_percent_time_s']:.4g} s; reaching-time bound "
                     f"{c['reaching_time_bound_s']:.4g} s "
                     f"(||S(0)|| = {c['reaching_time_inputs']['S0_norm']:g}, eta = "
                     f"{c['reaching_time_inputs']['eta']:g})")
    return "\n".join(lines)


def _clip(text: str, limit: int = 400) -> str:
    """``text``, or its first ``limit`` characters and the full length (the JSON has all of it)."""
    return text if len(text) <= limit else f"{text[:limit]} ... ({len(text)} characters in all)"


def _md(s: str) -> str:
    return s.replace("|", "\\|")


def _summary(results) -> list:
    main = results[0]
    head = "| eq | " + " | ".join(f"n = {r.n}" for r in results) + " | step | statement | corrected |"
    out = ["## Summary", "", head, "|" + "---|" * (len(results) + 4)]
    for f in main.findings:
        cells = []
        for r in results:
            try:
                cells.append(f"**{r.finding(f.equation).status}**")
            except KeyError:
                cells.append("—")
        out.append(f"| {f.equation} | " + " | ".join(cells)
                   + f" | {_md(f.step or '')} | {_md(f.statement)} | {_md(f.corrected or '')} |")
    return out


def render_markdown(results, *, preamble: list | tuple = ()) -> str:
    """Markdown report for one or more audit results (first = main): ``# title``, the
    ``preamble`` lines, a summary table, every finding of the first result, the identities of
    each result and the numbers of the first."""
    results = list(results) if isinstance(results, (list, tuple)) else [results]
    main = results[0]
    out = [f"# {main.title}", "", *preamble, *_summary(results), "", f"## Findings (n = {main.n})", ""]
    for f in main.findings:
        kind = "numeric" if f.numeric else "symbolic"
        out += [f"### eq. {f.equation} — {f.status} ({kind})", "", f"*Printed:* `{f.statement}`", "",
                _md(f.detail), ""]
        if f.corrected:
            out += [f"*Corrected:* `{f.corrected}`", ""]
        if f.residual_text:
            out += [f"*Residual:* `{_clip(f.residual_text)}`", ""]
        if f.counterexample:
            out += [f"*Counterexample:* `{json.dumps(jsonable(f.counterexample))}`", ""]
    out += ["## Identities the corrected proof rests on", ""]
    for r in results:
        out += [f"n = {r.n}:", ""]
        out += [f"- {'✔' if v else '✘'} {_md(k)}" for k, v in r.identities.items()]
        out.append("")
    out += ["## Numbers", "", "```json", json.dumps(jsonable(main.numbers), indent=2, sort_keys=True),
            "```", ""]
    return "\n".join(out)
