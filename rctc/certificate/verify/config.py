"""Check ``config``: the recorded config re-validates, is a fixed point of the resolution, and
its hash is ``input_hash``.  Sets :attr:`Context.cfg` (structural check).
"""
from __future__ import annotations

from rctc.certificate.verify.context import (
    Context,
    Fail,
    first_diff,
    need,
)
from rctc.certificate.verify.urdf import urdf_base
from rctc.errors import InputError
from rctc.problem.config import config_from_dict, input_hash


def check(ctx: Context) -> str:
    """The ``config`` check (what it re-derives: the module docstring); returns the message of a
    pass, raises :class:`Fail` naming the field."""
    cert = ctx.cert
    try:
        ctx.urdf_base = urdf_base(ctx)
        cfg = config_from_dict(cert["config"], base_dir=ctx.urdf_base)
    except InputError as err:
        raise Fail(f"config: {str(err).splitlines()[0]}") from None
    d = first_diff(cert["config"], cfg.resolved, "config", rtol=0, atol=0)
    need(d is None, f"the recorded config is not a resolved config: {d}")
    h = input_hash(cert["config"])
    need(h == cert["input_hash"], f"input_hash: {cert['input_hash']} != sha256 of the config "
         f"{h} (the config was edited after certification)")
    ctx.cfg = cfg
    return f"config re-validated; input hash {h[:19]}... matches"
