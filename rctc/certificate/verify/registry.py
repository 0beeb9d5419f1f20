"""The registry of verify checks, in order, and :func:`verify_certificate`, which runs them.

Each check is one module of :mod:`rctc.certificate.verify` with a function ``check(ctx) -> str``
(the message of a pass); a failure raises :class:`~rctc.certificate.verify.context.Fail` naming
the field.  The structural checks (:data:`STRUCTURAL`) stop verification on failure: nothing later
parses or evaluates an unvalidated config.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from rctc.budgets import DEFAULT_INERTIA_CELLS
from rctc.certificate.document import Certificate
from rctc.certificate.independent_spatial import search_dirs
from rctc.certificate.verify import (
    config,
    controller,
    decay,
    gains,
    inertia,
    integrity,
    model_audit,
    schema,
    simulation,
    text,
    tube,
    upper_bounds,
    urdf,
    verdict,
    witnesses,
)
from rctc.certificate.verify.context import Context, Fail, Unconfirmed
from rctc.errors import InputError

#: every check in the order it runs: (name, check function)
CHECKS = (("schema", schema.check), ("integrity", integrity.check), ("config", config.check),
          ("text", text.check), ("urdf", urdf.check), ("verdict", verdict.check),
          ("model_audit", model_audit.check),
          ("inertia", inertia.check), ("decay", decay.check), ("witnesses", witnesses.check),
          ("upper_bounds", upper_bounds.check), ("tube", tube.check), ("gains", gains.check),
          ("simulation", simulation.check), ("controller", controller.check))
#: the cheap checks of verify (no re-proofs, no simulation): what ``rctc report`` runs first
CHEAP_CHECKS = ("schema", "integrity", "config", "text", "urdf", "verdict")
#: checks whose failure stops verification (nothing later parses or evaluates the config)
STRUCTURAL = ("schema", "integrity", "config", "text", "urdf")


@dataclass
class VerifyResult:
    """Outcome of :func:`verify_certificate`.

    Attributes
    ----------
    valid : bool
        True iff every check passed (and all checks were run).
    checks : list of dict
        ``{"name", "passed", "message", "run"}`` per check, in order (plus ``"unconfirmed":
        True`` on a check that could not confirm a claim within the verifier's budget without
        finding it wrong: :class:`~rctc.certificate.verify.context.Unconfirmed`; if every failed
        check is such, the status is ``"inconclusive"``, not ``"invalid"``).  After a structural failure
        (schema, integrity, config, text) the later checks are listed with ``run = False`` and the
        message ``"not run: <first failure>"``.
    warnings : list of str
        Not failures: e.g. library versions that differ from the recorded ones.
    settings : dict
        The verifier's work budgets of this run (counts, not seconds): ``inertia_cells``,
        ``recheck_budget`` (the extra box evaluations of the own re-check of the partition, as
        used: the per-model default when not given), ``controller_budget`` (box evaluations per
        joint of the own peak-torque re-derivation), ``n_samples``.
    """

    valid: bool
    checks: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    @property
    def inconclusive(self) -> bool:
        """Not valid only because some check could not confirm a claim within the verifier's
        budget (no check found anything wrong)."""
        run = [c for c in self.checks if not c["passed"] and c.get("run", True)]
        return (not self.valid and bool(run) and all(c.get("unconfirmed") for c in run)
                and all(c.get("run", True) for c in self.checks))

    @property
    def status(self) -> str:
        """``"valid"``, ``"inconclusive"`` (see :attr:`inconclusive`) or ``"invalid"``."""
        if self.valid:
            return "valid"
        return "inconclusive" if self.inconclusive else "invalid"

    @property
    def failures(self) -> list[dict]:
        return [c for c in self.checks if not c["passed"]]

    @property
    def first_failure(self) -> dict | None:
        f = [c for c in self.checks if not c["passed"] and c.get("run", True)]
        return f[0] if f else None

    @property
    def message(self) -> str:
        if self.valid:
            return f"valid: all {len(self.checks)} checks passed"
        return f"{self.status}: " + "; ".join(f"{c['name']}: {c['message']}" for c in self.failures
                                       if c.get("run", True))

    def to_dict(self) -> dict:
        return {"status": self.status, "valid": self.valid, "checks": list(self.checks),
                "warnings": list(self.warnings), "settings": dict(self.settings)}


def _run(name: str, fn, ctx: Context) -> dict:
    """One check's record ``{"name", "passed", "message", "run"}``; a document that breaks a
    check (any exception) fails it."""
    try:
        return {"name": name, "passed": True, "message": fn(ctx), "run": True}
    except Unconfirmed as err:
        return {"name": name, "passed": False, "message": str(err), "run": True,
                "unconfirmed": True}
    except Fail as err:
        return {"name": name, "passed": False, "message": str(err), "run": True}
    except Exception as err:  # noqa: BLE001 - a document that breaks a check fails it
        return {"name": name, "passed": False, "run": True,
                "message": f"could not be checked ({type(err).__name__}: {err})"}


def verify_certificate(cert: dict | Certificate, *, inertia_cells: int = DEFAULT_INERTIA_CELLS,
                       n_samples: int = 20000, only: set | None = None,
                       resimulate: bool = True, base_dir=None,
                       recheck_budget: int | None = None,
                       controller_budget: int | None = None) -> VerifyResult:
    """Re-check a certificate.

    What is recomputed: the certificate is untrusted data (nothing in it is evaluated as code;
    expressions go through :func:`rctc.expr.parse_expression`).  Checks, in order:

    structural (a failure stops verification; the later checks are "not run"):
    ``schema`` (certificate.schema.json), ``integrity`` (the SHA-256 checksum over the document;
    anyone can recompute it, so it only detects accidental edits), ``config`` (re-validated,
    fixed point of the resolution, input hash), ``text`` (every message and reason regenerated
    from the recorded numbers; settings equal to the config's; every per-joint array has n
    entries), ``urdf`` (URDF arms: the verifier re-reads the URDF file, compares its SHA-256 with
    the recorded one, parses it with Pinocchio itself and checks joints, tip and parameter names);

    then ``verdict`` (re-derived from the recorded numbers: certified / not_certified /
    inconclusive), ``model_audit`` (own Lagrangian: ``dM/dt - 2C`` skew, ``M`` symmetric,
    positivity on the box), ``inertia`` (own Arb branch and bound proves
    ``mu_min <= lambda(M) <= mu_max`` within ``inertia_cells`` cells; the recorded witnesses
    re-evaluate and lie within the bounds), ``decay`` (every recorded rate re-derived),
    ``witnesses`` (in the domain, re-evaluated with the own dynamics to the recorded lower bounds;
    gaps re-computed), ``upper_bounds`` (the recorded partition re-evaluated twice: by
    :func:`rctc.bound.verify_partition` -- the generator's enclosures -- and by
    :func:`rctc.certificate.independent_rho.partition_upper_bounds`, the verifier's own model;
    independent random samples stay below), ``tube`` (re-derived), ``gains`` and ``simulation``
    (re-run: the whole section, case by case, must be reproduced).

    What is trusted: python-flint's outward rounding, NumPy/LAPACK for the sampled eigenvalues
    (with a safety margin), the schema, and SymPy's differentiation of the parsed trajectory.
    The ``unverified`` object is never read.

    Parameters
    ----------
    cert : dict or Certificate
        The certificate (parsed JSON, or a :class:`Certificate`: its ``data`` is checked).
    inertia_cells : int
        Cells (work units, not seconds) of each inertia re-proof.
    n_samples : int
        Independent random samples for the falsification check of the upper bounds.
    only : set of str, optional
        Run only these checks (plus the structural ones; the result is then never "valid").
    resimulate : bool
        Re-run the simulation validation (deterministic) and compare it.
    base_dir : path, optional
        Where a relative ``config.model.urdf`` of a URDF arm is looked up first (the certificate's
        directory; then its parent and the working directory).  The file's SHA-256 must equal the
        recorded one wherever it is found.
    recheck_budget : int, optional
        Extra box evaluations (a positive integer; work units, not seconds) the verifier's own
        re-check of the partition (check ``upper_bounds``) may spend refining leaves above their
        claim; default :data:`~rctc.certificate.verify.upper_bounds.URDF_REFINE_BOXES` for URDF
        arms, :data:`~rctc.certificate.verify.upper_bounds.PLANAR_REFINE_BOXES` for planar arms.
        Recorded in :attr:`VerifyResult.settings`.
    controller_budget : int, optional
        Box evaluations per joint (a positive integer; work units) of the verifier's own peak-torque
        re-derivation in check ``controller`` (default
        :data:`~rctc.certificate.verify.controller.CONTROLLER_CELLS`).  Recorded in
        :attr:`VerifyResult.settings`.
    """
    for name, val in (("recheck_budget", recheck_budget), ("controller_budget", controller_budget)):
        if val is not None and (isinstance(val, bool) or not isinstance(val, int) or val <= 0):
            raise InputError(name, "a positive integer number of box evaluations", val)
    if isinstance(cert, Certificate):
        cert = cert.data
    if not isinstance(cert, dict):
        return VerifyResult(False, [{"name": "schema", "passed": False, "message": "not a JSON object",
                                     "run": True}])
    ctx = Context(cert, inertia_cells=inertia_cells, n_samples=n_samples, resimulate=resimulate,
                  base_dirs=search_dirs(base_dir))
    ctx.recheck_budget = upper_bounds.refine_budget(ctx, recheck_budget)
    ctx.controller_cells = int(controller_budget or controller.CONTROLLER_CELLS)
    settings = {"inertia_cells": int(inertia_cells), "recheck_budget": ctx.recheck_budget,
                "controller_budget": ctx.controller_cells, "n_samples": int(n_samples)}
    checks: list[dict] = []
    stop = None
    for name, fn in CHECKS:
        if stop is not None:
            checks.append({"name": name, "passed": False, "run": False, "message": f"not run: {stop}"})
            continue
        if only is None or name in only or name in STRUCTURAL:
            checks.append(_run(name, fn, ctx))
            if name in STRUCTURAL and not checks[-1]["passed"]:
                stop = f"{name}: {checks[-1]['message']}"
    sim_ran = isinstance(cert.get("simulation"), dict) and \
        cert["simulation"].get("status") not in ("skipped", "not_run")
    # a partial run (only=..., or the simulation not re-run) is never "valid"
    valid = all(c["passed"] for c in checks) and only is None and (resimulate or not sim_ran)
    return VerifyResult(valid, checks, ctx.warnings, settings)


def report_checks(cert: dict | Certificate, base_dir=None) -> VerifyResult:
    """The cheap checks of :func:`verify_certificate` (:data:`CHEAP_CHECKS`: schema, integrity,
    config, text, verdict recomputed from the recorded numbers; no re-proofs, no simulation).
    ``base_dir``: where a URDF arm's relative ``config.model.urdf`` is looked up first."""
    res = verify_certificate(cert, only=set(CHEAP_CHECKS), base_dir=base_dir)
    run = [c for c in res.checks if c["name"] in CHEAP_CHECKS]
    return VerifyResult(all(c["passed"] for c in run), run, res.warnings, res.settings)
