"""Certificates: the pipeline that writes them, the verifier with its independent code path
(:mod:`rctc.certificate.independent`, :mod:`rctc.certificate.independent_rho`) and the reports
(:mod:`rctc.certificate.pipeline`).
"""
from rctc.certificate.pipeline import (  # noqa: F401
    SCHEMA_VERSION, VERDICTS, EXIT_CODES, Certificate, VerifyResult, certify, verify_certificate,
    report_checks, render_report, load_certificate, certificate_schema, validate_schema,
    library_versions,
)

__all__ = [
    'SCHEMA_VERSION', 'VERDICTS', 'EXIT_CODES', 'Certificate', 'VerifyResult', 'certify',
    'verify_certificate', 'report_checks', 'render_report', 'load_certificate',
    'certificate_schema', 'validate_schema', 'library_versions',
]
