"""Check ``schema``: every number finite, the document conforms to
``certificate.schema.json`` (structural: a failure stops verification).
"""
from __future__ import annotations

from rctc.certificate.document import SCHEMA_VERSION, validate_schema
from rctc.certificate.verify.context import (
    Context,
    need,
    non_finite,
)


def check(ctx: Context) -> str:
    """The ``schema`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    bad = non_finite(cert)
    need(bad is None, f"{bad}: not a finite number (NaN/inf is a numerical failure, never data "
         "of a certificate)")
    errs = validate_schema(cert)
    need(not errs, f"{errs[0] if errs else ''}" + (f" (and {len(errs) - 1} more schema "
                                                     "violations)" if len(errs) > 1 else ""))
    return f"conforms to certificate.schema.json (schema_version {SCHEMA_VERSION})"
