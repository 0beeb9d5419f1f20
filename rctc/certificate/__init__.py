"""Robustness certificates: :func:`certify` (generate, :mod:`rctc.certificate.steps`),
:func:`verify_certificate` (independent check, :mod:`rctc.certificate.verify`: one module per
check), :func:`render_report` (HTML + Markdown, :mod:`rctc.certificate.report`); the document
itself (:class:`Certificate`, schema, checksum, files) is :mod:`rctc.certificate.document`.

Pipeline of :func:`certify` (each step a frozen result of the previous one; DESIGN.md):

1. **model audit** -- properties of the derived model the proof uses: ``M`` symmetric positive
   definite (eq. 18), ``dM/dt - 2C`` skew-symmetric (eq. 20) -- symbolic proofs and seeded
   numeric checks (:mod:`rctc.model.properties`), and ``M > 0`` on the whole box (positive masses);
2. **inertia / LMI** -- certified ``mu_min I <= M(q, theta) <= mu_max I`` over the box and for the
   nominal ``M0`` (:func:`rctc.lmi.inertia_bounds`, re-verified in ball arithmetic);
3. **bound** -- rigorous upper bound and witnessed lower bound of ``sup |rho_i|`` per joint over
   box x time x the invariant error tube, the certified ``k_i*`` (:func:`rctc.bound.bound_mismatch`);
4. **simulation validation** -- closed-loop runs of the corrected law at the worst cases (the bound's
   witnesses and the box vertices, :func:`rctc.sim.simulate`): no divergence, sliding kept,
   ``|rho|`` along the runs within the certified bound;
5. **certificate** -- a JSON document (schema ``rctc/certificate/schema/certificate.schema.json``) with the
   resolved config and its hash, the verdict and reasons, every number above, and the partition
   that lets :func:`verify_certificate` re-check the upper bounds.

Verdict (three outcomes, :func:`rctc.certificate.messages._verdict`; ``rctc certify`` exit code in brackets):

* ``"certified"`` (0): every step passed (the simulation may be disabled) and
  ``k_i(given) >= U_i`` for every joint (the componentwise condition of the corrected Lyapunov
  argument, DESIGN.md; ``U_i`` is the rigorous upper bound of ``sup |rho_i|``);
* ``"not_certified"`` (1): the condition *provably* fails -- some ``k_i < L_i`` (``L_i`` is an
  attained ``|rho_i|`` at a re-evaluable witness), or the tube is not invariant although
  ``k >= U``, or a step failed or could not run (a missing module is never a pass);
* ``"inconclusive"`` (4): nothing fails but ``L_i <= k_i < U_i`` on some joint: the bound's work
  budget (``bound.work_budget``, box evaluations -- never seconds) ran out inside the gap.

Hints suggest gains only from proven facts (``k_i >= U_i`` when ``k_i < L_i``) and a larger work
budget when inconclusive.  Bad input is exit 2, a numerical failure (NaN/inf anywhere, the outer
``bound.time_limit`` abort) exit 3.

:func:`verify_certificate` treats the file as untrusted data: nothing in it is evaluated as code
(trajectory strings go through :func:`rctc.expr.parse_expression`), and verification stops at the
first structural failure (schema, checksum, config, text) so that nothing downstream parses or
evaluates an unvalidated config.  It then re-derives the verdict, re-proves the inertia eigenvalue
bounds by its own branch and bound in Arb (a cell budget), re-evaluates every witness with its
own Lagrangian (:mod:`rctc.certificate.independent`), re-evaluates the recorded partition twice -- with the
generator's enclosures (:func:`rctc.bound.verify_partition`) and with the verifier's own model
(:func:`rctc.certificate.independent_rho.partition_upper_bounds`) -- and checks it against independent random
samples, re-derives the tube, the decay rates and the margins, and re-runs the (deterministic)
simulation validation, comparing it case by case.  Every message and reason in the certificate is
regenerated from the recorded numbers; informational text it cannot re-check (solver notes,
messages of the bound engine and the LMI module) lives under ``unverified`` and is never read.
It trusts python-flint's outward rounding, LAPACK eigenvalues with a safety margin, SymPy's
differentiation and the schema.  The SHA-256 ``integrity.digest`` is a checksum anyone can
recompute (it detects edits, it is not a signature): the mathematics must catch a forgery.

``rctc report`` runs the cheap checks first (:func:`report_checks`: schema, checksum, config,
messages, verdict recomputed from the recorded numbers; no re-proofs, no simulation).  A
certificate that fails them is still rendered, with a red "INVALID CERTIFICATE -- <first
failure>" banner at the top of both reports, its content shown as escaped text and no plots; the
failure goes to stderr and the exit code is 1.

Certificates record the versions of the libraries the result depends on (``libraries``, inside
the checksum, outside the input hash); ``verify`` prints a warning line on a mismatch.

Units: SI (N m, kg m², rad, rad/s, s).

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators",
Section 4 (Theorem 1, eqs. 14–35) and Section 5 (the setup).
"""
from rctc.certificate.document import (
    EXIT_CODES,
    SCHEMA_VERSION,
    VERDICTS,
    Certificate,
    certificate_schema,
    library_versions,
    load_certificate,
    validate_schema,
)
from rctc.certificate.report import render_report, write_outputs
from rctc.certificate.steps import certify
from rctc.certificate.verify import VerifyResult, report_checks, verify_certificate

__all__ = [
    'SCHEMA_VERSION', 'VERDICTS', 'EXIT_CODES', 'Certificate', 'VerifyResult', 'certify',
    'verify_certificate', 'report_checks', 'render_report', 'load_certificate',
    'certificate_schema', 'validate_schema', 'library_versions', 'write_outputs',
]
