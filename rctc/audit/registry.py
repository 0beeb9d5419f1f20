"""Findings of a symbolic proof audit and the registry that produces them.

A proof audit is a list of small checks, one per printed equation (or step). Each check is a
function ``check(ctx) -> Finding`` registered in a :class:`FindingRegistry`; the registry runs
them in registration order and turns a SymPy failure into an explicit ``undetermined`` finding,
never into ``holds``.

Soundness rules kept here (not in the checks):

- ``residual_text`` is printed from ``residual_expr`` (:func:`sympy.sstr`), never typed by hand;
- a counterexample is re-checked by substituting it back into the residual (:func:`recheck`):
  the value must be proved nonzero exactly (rationals, or SymPy's exact assumptions for numbers
  such as ``pi``), otherwise there is no counterexample;
- numeric comparisons use exact rationals or arb balls (:func:`arb_exceeds`), no float margins.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import flint
import numpy as np
import sympy as sp

__all__ = [
    "STATUSES",
    "Finding",
    "FindingRegistry",
    "ProofAuditResult",
    "arb_exceeds",
    "is_zero",
    "jsonable",
    "recheck",
    "to_arb",
]

#: ``undetermined``: the check could not decide (SymPy failed, or a counterexample did not re-check).
STATUSES = ("holds", "fails", "conditional", "undetermined")


@dataclass(frozen=True, eq=False)
class Finding:
    """Verdict on one printed equation (or step).

    Attributes
    ----------
    equation : str
        The equation's label, e.g. ``"13"``, ``"34 (k > rho)"``, ``"Sec. 5"``.
    status : str
        One of :data:`STATUSES`; it judges the printed statement as a claim.
    statement : str
        What is printed (in the code's notation).
    residual_expr : sympy.Expr or None
        ``printed - derived`` (or the quantity that refutes the claim); nonzero for ``fails``.
    residual_text : str or None
        ``sympy.sstr(residual_expr)`` (computed, not an argument).
    counterexample : dict or None
        A state violating the statement (JSON numbers) with ``"residual"``, the exact value of
        ``residual_expr`` there as re-checked by :func:`recheck`.
    corrected : str or None
        The statement the derivation supports.
    detail : str
        The computation behind the verdict (and the hypothesis for ``conditional``).
    step : str or None
        Whether the step from the previous printed line is valid on its own.
    numeric : bool
        True when the verdict rests on a numeric comparison (exact rationals or arb balls) rather
        than on a symbolic identity.
    """

    equation: str
    status: str
    statement: str
    residual_expr: object = field(default=None, repr=False)
    counterexample: dict | None = None
    corrected: str | None = None
    detail: str = ""
    step: str | None = None
    numeric: bool = False
    residual_text: str | None = field(init=False, default=None)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"Finding.status must be one of {STATUSES}; got {self.status!r}")
        text = None if self.residual_expr is None else sp.sstr(self.residual_expr)
        object.__setattr__(self, "residual_text", text)

    def to_dict(self) -> dict:
        out = {"equation": self.equation, "status": self.status, "statement": self.statement,
               "detail": self.detail, "corrected": self.corrected, "numeric": self.numeric}
        if self.residual_text is not None:
            out["residual"] = self.residual_text
        if self.counterexample is not None:
            out["counterexample"] = jsonable(self.counterexample)
        if self.step is not None:
            out["step"] = self.step
        return out


@dataclass(frozen=True, eq=False)
class ProofAuditResult:
    """Outcome of a registry run.

    Attributes
    ----------
    title : str
        Heading of tables and reports.
    n : int
        Number of links of the audited model.
    findings : list of Finding
        In registration order.
    numbers : dict
        Numbers the corrected argument gives.
    identities : dict
        Name -> bool for each identity the corrected proof rests on (all must be True).
    seconds : float
        Wall time [s] (not part of :meth:`to_dict`, which is deterministic).
    timings : dict
        Wall times of the checks [s] (not part of :meth:`to_dict`).
    """

    title: str
    n: int
    findings: list
    numbers: dict
    identities: dict
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)

    @property
    def corrected_proof_verified(self) -> bool:
        """True when every identity of the corrected proof was verified."""
        return all(self.identities.values())

    def finding(self, equation: str) -> Finding:
        """The finding for ``equation`` (exact label, e.g. ``"33"``)."""
        for f in self.findings:
            if f.equation == equation:
                return f
        raise KeyError(equation)

    def to_dict(self) -> dict:
        return {"findings": [f.to_dict() for f in self.findings], "n": self.n,
                "numbers": jsonable(self.numbers), "identities": dict(self.identities),
                "corrected_proof_verified": self.corrected_proof_verified}


class FindingRegistry:
    """Ordered checks ``check(ctx) -> Finding``; :meth:`register` is a decorator.

    :meth:`run` calls every check whose ``applies(ctx)`` is true; a check that raises (a SymPy
    failure, a non-decidable comparison) yields an ``undetermined`` finding naming the error.
    """

    def __init__(self):
        self._checks: list = []

    def register(self, equation: str, statement: str, applies=None):
        def deco(fn):
            self._checks.append((equation, statement, fn, applies))
            return fn
        return deco

    @property
    def equations(self) -> list:
        return [eq for eq, *_ in self._checks]

    def run(self, ctx) -> tuple[list, dict]:
        """Run the checks on ``ctx``; returns ``(findings, seconds per equation)``."""
        findings, timings = [], {}
        for equation, statement, fn, applies in self._checks:
            if applies is not None and not applies(ctx):
                continue
            t0 = time.perf_counter()
            try:
                f = fn(ctx)
            except (ArithmeticError, TypeError, ValueError, NotImplementedError,
                    RecursionError, sp.PolynomialError) as exc:
                f = Finding(equation, "undetermined", statement,
                            detail=f"the check raised {type(exc).__name__}: {exc}")
            if f.equation != equation:
                raise RuntimeError(f"check for {equation!r} returned a finding for {f.equation!r}")
            findings.append(f)
            timings[equation] = time.perf_counter() - t0
        return findings, timings


def is_zero(expr) -> bool:
    """Exact zero test of a polynomial expression or matrix (after expansion)."""
    if isinstance(expr, sp.MatrixBase):
        return all(sp.expand(x) == 0 for x in expr)
    return sp.expand(expr) == 0


def recheck(residual_expr, point: dict):
    """Substitute ``point`` (Symbol -> exact value) into ``residual_expr``.

    Returns the exact value when it is proved nonzero, else ``None`` (free symbols left, or
    SymPy cannot decide): a counterexample that does not re-check is no counterexample.
    """
    if not isinstance(residual_expr, sp.Basic):
        raise TypeError(f"recheck: a SymPy expression, got {type(residual_expr).__name__}")
    value = sp.expand(residual_expr.subs(point))
    if value.free_symbols:
        return None
    if value.is_zero is False:
        return value
    value = sp.simplify(value)
    return value if value.is_zero is False else None


def to_arb(x) -> flint.arb:
    """An arb ball enclosing the exact number ``x``: a rational (a Python float is read as the
    nearby short rational), or ``exp`` of a rational; anything else raises ``ValueError``."""
    if isinstance(x, (int, float)):
        x = sp.nsimplify(x)
    if not isinstance(x, sp.Basic):
        raise TypeError(f"to_arb: a number or SymPy number, got {type(x).__name__}")
    if x.is_Rational:
        return flint.arb(flint.fmpq(int(x.p), int(x.q)))
    if x.func == sp.exp and x.args[0].is_Rational:
        return to_arb(x.args[0]).exp()
    raise ValueError(f"to_arb: no rigorous enclosure for {x}")


def arb_exceeds(a, b) -> bool:
    """``a > b`` proved in ball arithmetic (False when the balls overlap: not decided)."""
    return bool(to_arb(a) > to_arb(b))


def jsonable(x):
    """JSON-ready copy of nested dicts/lists of NumPy / SymPy numbers."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float, sp.Float)):
        return float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, sp.Basic):
        return float(x) if x.is_number and x.is_real else str(x)
    return x
