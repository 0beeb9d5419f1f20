"""Check ``integrity``: the SHA-256 checksum over the document (without ``timestamp`` and
``integrity``) matches.  Anyone can recompute it: it detects edits, it is not a signature.  A
library version that differs from the recorded one is a warning (structural check).
"""
from __future__ import annotations

from rctc.certificate.document import _digest, library_versions
from rctc.certificate.verify.context import (
    Context,
    need,
)


def check(ctx: Context) -> str:
    """The ``integrity`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    rec = cert["integrity"]["digest"]
    now = _digest(cert)
    need(rec == now, f"integrity.digest: the checksum of the document is {now}, recorded "
         f"{rec} (the file was edited)")
    rec_lib = cert.get("libraries") or {}
    for k, v in library_versions().items():
        if rec_lib.get(k) != v:
            ctx.warnings.append(f"library version differs: {k} {rec_lib.get(k)} recorded, {v} installed")
    return "checksum matches (detects edits; anyone can recompute it: not a signature)"
