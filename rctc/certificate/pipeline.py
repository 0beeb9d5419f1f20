"""The import path of the ``rctc certify | verify | report`` commands (:mod:`rctc.cli`) into the
certificate package: the implementation is :mod:`rctc.certificate.steps` (pipeline),
:mod:`rctc.certificate.verify` (checks), :mod:`rctc.certificate.report` (rendering) and
:mod:`rctc.certificate.document` (the file).  New code imports from :mod:`rctc.certificate`.
"""
from rctc.certificate.document import EXIT_CODES, load_certificate
from rctc.certificate.report import render_report, write_outputs
from rctc.certificate.steps import certify
from rctc.certificate.verify import report_checks, verify_certificate

__all__ = ["EXIT_CODES", "certify", "load_certificate", "render_report", "report_checks",
           "verify_certificate", "write_outputs"]
