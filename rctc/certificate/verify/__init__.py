"""The verifier: one module per check, run in order by :func:`verify_certificate`
(:mod:`rctc.certificate.verify.registry`) on a shared
:class:`~rctc.certificate.verify.context.Context`.

Checks: schema, integrity, config, text (structural: a failure stops verification), verdict,
model_audit, inertia, decay, witnesses, upper_bounds, tube, gains, simulation.  The verifier's
own model lives in :mod:`rctc.certificate.independent` and :mod:`rctc.certificate.independent_rho`.
"""
from rctc.certificate.verify.registry import (
    CHEAP_CHECKS,
    CHECKS,
    STRUCTURAL,
    VerifyResult,
    report_checks,
    verify_certificate,
)

__all__ = ["CHEAP_CHECKS", "CHECKS", "STRUCTURAL", "VerifyResult", "report_checks", "verify_certificate"]
