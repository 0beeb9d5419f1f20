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
    c = ctx.config
    try:
        msg = isp.check_urdf(c, ctx.base_dirs)
    except isp.UrdfMismatch as err:
        raise Fail(str(err)) from None
    if "urdf" in c["model"]:
        p = Path(str(c["model"]["urdf"]))
        found = isp.locate_urdf(c["model"], ctx.base_dirs)
        if not p.is_absolute():     # config re-validation resolves the path from the same directory
            base = found
            for _ in p.parts:
                base = base.parent
            ctx.urdf_base = str(base)
    return msg
