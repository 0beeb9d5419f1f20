"""Check ``verdict``: re-derived from the recorded numbers (:func:`rctc.certificate.messages._verdict`).
"""
from __future__ import annotations

from rctc.certificate.messages import _verdict
from rctc.certificate.verify.context import (
    Context,
    need,
)


def check(ctx: Context) -> str:
    """The ``verdict`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    verdict, reasons = _verdict(cert)
    need(cert["verdict"] == verdict, f"verdict: recorded {cert['verdict']!r} but the recorded "
         f"numbers give {verdict!r}" + (f" ({reasons[0]})" if reasons else ""))
    return f"verdict {verdict!r} re-derived" + (f" ({len(reasons)} reason(s))" if reasons else "")
