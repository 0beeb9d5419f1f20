"""Check ``urdf`` (URDF arms only; structural): the verifier re-reads the URDF file the certificate
names (``config.model.urdf``, relative to the certificate's directory, or ``config.model.robot``),
compares its SHA-256 with ``config.model.sha256``, parses the very bytes with Pinocchio itself and
checks the recorded joint order, tip frame, locked joints and parameter names against the parsed
chain (:func:`rctc.certificate.independent_spatial.check_urdf`).  A URDF that differs from the
certified one makes the certificate invalid, naming the field.
"""
from __future__ import annotations

from pathlib import Path

from rctc.certificate import independent_spatial as isp
from rctc.certificate.verify.context import Context, Fail


def check(ctx: Context) -> str:
    """The ``urdf`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    if not ctx.urdf:
        return "not a URDF arm (nothing to re-read)"
    try:
        return isp.check_urdf(ctx.config, ctx.base_dirs)
    except isp.UrdfMismatch as err:
        raise Fail(str(err)) from None


def urdf_base(ctx: Context) -> str | None:
    """The directory a relative ``config.model.urdf`` resolves from (the first of the verifier's
    directories that holds it), for the config re-validation; None if not a relative path."""
    m = ctx.cert.get("config", {}).get("model") if isinstance(ctx.cert.get("config"), dict) else None
    if not (ctx.urdf and isinstance(m, dict) and isinstance(m.get("urdf"), str)):
        return None
    p = Path(m["urdf"])
    if p.is_absolute():
        return None
    try:
        found = isp.locate_urdf(m, ctx.base_dirs)
    except isp.UrdfMismatch as err:
        raise Fail(str(err)) from None
    base = found
    for _ in p.parts:
        base = base.parent
    return str(base)
