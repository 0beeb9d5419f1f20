"""Audit the paper's printed two-link model (eq. 37) against the Euler–Lagrange derivation.

Usage::

    python derivations/model_audit.py [--out reports/model-audit.md] [--json FILE]

Every finding in the report is computed here with SymPy (exact trigonometric normal forms, see
:func:`rctc.model.properties.trig_normal_form`); nothing in the findings is typed in.  The only typed-in
input is the transcription of eq. (37) in :func:`printed_model`.

Steps
-----
1. Which ``lc_i, I_i`` does the printed inertia matrix imply?  (Coefficient matching in ``cos q2``
   of ``M_derived - A_printed``, solved by SymPy.)
2. Term-by-term comparison of ``A11, A12, A22, G1, G2, F`` and of the four entries of the printed
   ``C``, with the point-mass reading ``lc_i = l_i, I_i = 0`` (``G`` is also compared with general
   ``lc_i``, as it is printed with ``Lc_i``).
3. What the printed coefficients ``b, z`` should be: entrywise (no solution) and so that ``C dq``
   is the right Coriolis/centripetal vector (unique solution).
4. Whether the printed ``C`` satisfies the property the Lyapunov proof uses (eq. 20:
   ``S^T (dM/dt - 2C) S = 0`` for every ``S``), with the printed and with the corrected
   coefficients, and for the Christoffel ``C``.
5. The same derivation path for the 3-link planar arm (symbolic property proofs).

Not part of the library; ``tests/test_model_audit.py`` imports and runs :func:`main`.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sympy as sp

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # allow `python derivations/model_audit.py` from a checkout
    sys.path.insert(0, str(ROOT))

from rctc.model.planar import derive_dynamics, paper_arm  # noqa: E402
from rctc.model.properties import (  # noqa: E402
    prove_energy_balance,
    prove_gravity_gradient,
    prove_mass_matrix_spd,
    prove_regressor_identity,
    prove_skew_symmetry,
    trig_normal_form,
)
from rctc.papers.ahmed_robust_ctc.eq37 import printed_eq37  # noqa: E402

DEFAULT_OUT = ROOT / "reports" / "model-audit.md"
COMMAND = "python derivations/model_audit.py"


# ----------------------------------------------------------------------------------------------
# The printed model (the only typed-in input)
# ----------------------------------------------------------------------------------------------
def printed_model(sd) -> dict:
    """Eq. (37) of the paper, transcribed
    (:func:`rctc.papers.ahmed_robust_ctc.eq37.printed_eq37`), in the symbols of
    ``derive_dynamics(2)``.  ``Lc1, Lc2`` of the printed ``G`` are the symbols ``lc1, lc2``."""
    return printed_eq37(sd)


# ----------------------------------------------------------------------------------------------
# Audit
# ----------------------------------------------------------------------------------------------
@dataclass
class Entry:
    """One printed term compared with the derivation."""

    name: str
    printed: sp.Expr
    derived: sp.Expr
    difference: sp.Expr      # derived - printed, trigonometric normal form
    reading: str             # which lc/I reading the comparison uses

    @property
    def match(self) -> bool:
        return self.difference == 0

    def to_dict(self) -> dict:
        return {"name": self.name, "printed": str(self.printed), "derived": str(self.derived),
                "difference": str(self.difference), "match": self.match, "reading": self.reading}


@dataclass
class ModelAudit:
    """All computed findings (see :func:`audit_printed_model`)."""

    lc_solutions: list                 # SymPy solutions of M_derived == A_printed for lc, I
    lc_choice: dict                    # the point-mass reading used by rctc
    lc_choice_unique_with_I1_zero: bool
    entries: list = field(default_factory=list)
    b_entrywise: dict = field(default_factory=dict)   # entry name -> solution for b or z
    entrywise_consistent: bool = False
    b_should: sp.Expr = None
    z_should: sp.Expr = None
    b_ratio: sp.Expr = None            # printed / should
    z_ratio: sp.Expr = None
    coriolis_vector_printed_ok: bool = False
    coriolis_vector_difference: sp.Matrix = None
    coriolis_vector_max_on_paper_trajectory: float = float("nan")
    skew: dict = field(default_factory=dict)          # variant -> findings
    three_link: dict = field(default_factory=dict)
    seconds: float = 0.0

    def entry(self, name: str) -> Entry:
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(name)

    def to_dict(self) -> dict:
        return {
            "lc_solutions": [{str(k): str(v) for k, v in s.items()} for s in self.lc_solutions],
            "lc_choice": {str(k): str(v) for k, v in self.lc_choice.items()},
            "lc_choice_unique_with_I1_zero": self.lc_choice_unique_with_I1_zero,
            "entries": [e.to_dict() for e in self.entries],
            "b_z_entrywise": {k: str(v) for k, v in self.b_entrywise.items()},
            "entrywise_consistent": self.entrywise_consistent,
            "b_should": str(self.b_should), "z_should": str(self.z_should),
            "b_printed_over_should": str(self.b_ratio), "z_printed_over_should": str(self.z_ratio),
            "coriolis_vector_printed_ok": self.coriolis_vector_printed_ok,
            "coriolis_vector_difference": [str(x) for x in self.coriolis_vector_difference],
            "coriolis_vector_max_on_paper_trajectory": self.coriolis_vector_max_on_paper_trajectory,
            "skew": {k: {kk: (vv if isinstance(vv, (bool, float, int, list)) else str(vv))
                         for kk, vv in v.items()} for k, v in self.skew.items()},
            "three_link": self.three_link,
            "seconds": self.seconds,
        }


def _nf(expr, q):
    return trig_normal_form(expr, q)


def _solve_lc(sd, printed) -> tuple[list, dict, bool]:
    """Solve ``M_derived(lc, I) == A_printed`` for all ``q2`` (coefficient matching)."""
    lc1, lc2, I1, I2 = (sd.sym(s) for s in ("lc1", "lc2", "I1", "I2"))
    c = sp.Symbol("c2")
    eqs = []
    for i, j in ((0, 0), (0, 1), (1, 1)):
        d = _nf(sd.M[i, j] - printed["A"][i, j], sd.q).subs(sp.cos(sd.q[1]), c)
        eqs += [e for e in sp.Poly(d, c).all_coeffs() if e != 0]
    unknowns = [lc1, lc2, I1, I2]
    sols = sp.solve(eqs, unknowns, dict=True)  # lc, I are declared non-negative symbols
    # point-mass reading: I1 = 0 as well
    pm = sp.solve([e.subs(I1, 0) for e in eqs], [lc1, lc2, I2], dict=True)
    pm = [s for s in pm if all(v.is_nonnegative is not False for v in s.values())]
    choice = dict(pm[0]) if pm else {}
    choice[I1] = sp.Integer(0)
    return sols, choice, len(pm) == 1


# long: one entry per printed term of eq. (37), in the order of the report
def audit_printed_model(*, with_three_link: bool = True) -> ModelAudit:
    """Compare eq. (37) with the derivation; return every finding (all computed by SymPy)."""
    t0 = time.perf_counter()
    sd = derive_dynamics(2)
    q, dq = sd.q, sd.dq
    pr = printed_model(sd)
    l1, l2, lc1, lc2, I1, I2 = (sd.sym(s) for s in ("l1", "l2", "lc1", "lc2", "I1", "I2"))
    sols, choice, unique = _solve_lc(sd, pr)
    audit = ModelAudit(lc_solutions=sols, lc_choice=choice, lc_choice_unique_with_I1_zero=unique)

    pm = {lc1: l1, lc2: l2, I1: 0, I2: 0}   # the reading the printed inertia matrix implies
    M_pm, C_pm, G_pm = sd.M.subs(pm), sd.C.subs(pm), sd.G.subs(pm)
    reading_pm = "lc_i = l_i, I_i = 0"
    names = {(0, 0): "A11", (0, 1): "A12", (1, 1): "A22"}
    for (i, j), nm in names.items():
        audit.entries.append(Entry(nm, pr["A"][i, j], M_pm[i, j],
                                   _nf(M_pm[i, j] - pr["A"][i, j], q), reading_pm))
    for (i, j), nm in names.items():  # the same entries with general lc, I (documents the choice)
        audit.entries.append(Entry(nm + " (general lc, I)", pr["A"][i, j], sd.M[i, j],
                                   _nf(sd.M[i, j] - pr["A"][i, j], q), "general lc_i, I_i"))
    for i in range(2):
        audit.entries.append(Entry(f"G{i + 1}", pr["G"][i], sd.G[i],
                                   _nf(sd.G[i] - pr["G"][i], q), "general lc_i (printed Lc_i)"))
        audit.entries.append(Entry(f"G{i + 1} (lc = l)", pr["G"][i].subs(pm), G_pm[i],
                                   _nf(G_pm[i] - pr["G"][i].subs(pm), q), reading_pm))
        audit.entries.append(Entry(f"F{i + 1}", pr["F"][i], sd.F[i],
                                   sp.expand(sd.F[i] - pr["F"][i]), "friction"))
    for i in range(2):
        for j in range(2):
            audit.entries.append(Entry(f"C{i + 1}{j + 1}", pr["C"][i, j], C_pm[i, j],
                                       _nf(C_pm[i, j] - pr["C"][i, j], q), reading_pm))

    # what b and z would have to be, entry by entry
    bs, zs = pr["b_sym"], pr["z_sym"]
    for i in range(2):
        for j in range(2):
            e = pr["C_struct"][i, j]
            for s in (bs, zs):
                if e.has(s):
                    sol = sp.solve(sp.Eq(e, C_pm[i, j]), s)
                    audit.b_entrywise[f"C{i + 1}{j + 1} -> {s}"] = (
                        sp.factor(sol[0]) if len(sol) == 1 else sol)
    b_vals = {v for k, v in audit.b_entrywise.items() if k.endswith("-> b")}
    z_vals = [v for k, v in audit.b_entrywise.items() if k.endswith("-> z")]
    audit.entrywise_consistent = (len(b_vals) == 1
                                  and all(not v.has(*dq) for v in z_vals if isinstance(v, sp.Expr)))

    # what b and z should be so that C dq is the Coriolis/centripetal vector, for all dq
    dqv = sp.Matrix(dq)
    vec_diff = (pr["C_struct"] * dqv - C_pm * dqv).applyfunc(sp.expand)
    eqs = []
    for comp in vec_diff:
        eqs += sp.Poly(comp, *dq).coeffs()
    sol = sp.solve(eqs, [bs, zs], dict=True)
    if len(sol) == 1:
        audit.b_should = sp.factor(sol[0][bs])
        audit.z_should = sp.factor(sol[0][zs])
        audit.b_ratio = sp.simplify(pr["b"] / audit.b_should)
        audit.z_ratio = sp.simplify(pr["z"] / audit.z_should)
    printed_diff = (pr["C"] * dqv - C_pm * dqv).applyfunc(lambda x: sp.factor(_nf(x, q)))
    audit.coriolis_vector_difference = printed_diff
    audit.coriolis_vector_printed_ok = printed_diff == sp.zeros(2, 1)
    # size of the error along the paper's trajectory q = sin(2 pi t) at the paper's parameters
    arm = paper_arm()
    subs_th = dict(zip(sd.theta, arm.theta, strict=True))
    f = sp.lambdify(list(q) + list(dq), list(printed_diff.subs(subs_th)), "numpy")
    t = np.linspace(0.0, 1.0, 2001)
    qd, dqd = np.sin(2 * np.pi * t), 2 * np.pi * np.cos(2 * np.pi * t)
    vals = np.array([np.broadcast_to(np.asarray(v, float), t.shape) for v in f(qd, qd, dqd, dqd)])
    audit.coriolis_vector_max_on_paper_trajectory = float(np.abs(vals).max())

    # eq. (20): S^T (dM/dt - 2C) S = 0 for every S?
    Mdot = sp.Matrix(2, 2, lambda i, j: sum(sp.diff(M_pm[i, j], q[k]) * dq[k] for k in range(2)))
    S = sp.Matrix(sp.symbols("S1 S2", real=True))
    variants = {"printed C (printed b, z)": pr["C"],
                "printed structure, corrected b, z": (pr["C_struct"].subs({bs: audit.b_should,
                                                                            zs: audit.z_should})
                                                       if audit.b_should is not None else None),
                "Christoffel C (derived)": C_pm}
    for label, Cv in variants.items():
        if Cv is None:
            continue
        N = Mdot - 2 * Cv
        sym = (N + N.T).applyfunc(lambda x: _nf(x, q))
        quad = sp.factor(_nf((S.T * N * S)[0, 0], q))
        energy = sp.factor(_nf((dqv.T * N * dqv)[0, 0], q))
        finding = {"skew": sym == sp.zeros(2, 2), "symmetric_part": sym, "S^T N S": quad,
                   "energy_identity": energy == 0, "dq^T N dq": energy}
        if quad != 0:  # a concrete counterexample at the paper's parameters
            point = {q[0]: 0, q[1]: sp.pi / 2, dq[0]: 0, dq[1]: 1, S[0]: 1, S[1]: 0}
            val = float(quad.subs(subs_th).subs(point))
            if val == 0.0:
                point = {q[0]: 0, q[1]: sp.pi / 2, dq[0]: 1, dq[1]: 0, S[0]: 1, S[1]: 1}
                val = float(quad.subs(subs_th).subs(point))
            finding["counterexample"] = {"q": [0.0, float(sp.pi / 2)],
                                         "dq": [float(point[dq[0]]), float(point[dq[1]])],
                                         "S": [float(point[S[0]]), float(point[S[1]])],
                                         "S^T N S": val}
        audit.skew[label] = finding

    if with_three_link:
        t3 = time.perf_counter()
        sd3 = derive_dynamics(3)
        derive_s = time.perf_counter() - t3
        res = [prove_mass_matrix_spd(sd3), prove_skew_symmetry(sd3), prove_energy_balance(sd3),
               prove_gravity_gradient(sd3), prove_regressor_identity(sd3)]
        audit.three_link = {"derive_seconds": sd3.derive_seconds,
                            "wall_seconds_here": derive_s,
                            "n_base": sd3.pi.rows,
                            "results": [{"name": r.name, "status": r.status, "message": r.message}
                                        for r in res]}
    audit.seconds = time.perf_counter() - t0
    return audit


# ----------------------------------------------------------------------------------------------
# Report
# ----------------------------------------------------------------------------------------------
def _c(expr) -> str:
    return f"`{sp.sstr(expr)}`"


def _cell(text: str) -> str:
    """Escape a Markdown table cell."""
    return str(text).replace("|", "\\|")


# long: a report template written section by section
def render_markdown(audit: ModelAudit) -> str:
    """The Markdown report ``reports/model-audit.md``."""
    L = ["# Audit of the printed two-link model (paper eq. 37)", "",
         f"Produced by `{COMMAND}` (SymPy {sp.__version__}). Every finding "
         "below is computed by SymPy from the transcription of eq. (37) in "
         "`derivations/model_audit.py:printed_model` and the Euler–Lagrange derivation "
         "`rctc.model.derive_dynamics(2)`; identities are decided exactly with the trigonometric "
         "normal form of `rctc.model.properties.trig_normal_form`.", "",
         "Conventions (DESIGN.md): `q_i` relative joint angles, link angle `q1 + ... + qi` from the "
         "x-axis, gravity along -y; `lc_i` joint-to-COM distance, `I_i` inertia about the COM.", ""]

    # 0. summary (computed)
    core = ["A11", "A12", "A22", "G1", "G2", "F1", "F2", "C11", "C12", "C21", "C22"]
    by = {e.name: e for e in audit.entries}
    L += ["## Summary", "",
          "- Printed terms that match the derivation: "
          + ", ".join(n for n in core if by[n].match) + ".",
          "- Printed terms that do not: " + ", ".join(n for n in core if not by[n].match) + "."]
    if audit.b_should is not None:
        L.append(f"- For the right `C dq`, `b` should be {_c(audit.b_should)} (printed is "
                 f"{_c(audit.b_ratio)} times that) and `z` should be {_c(audit.z_should)} "
                 f"(printed is {_c(audit.z_ratio)} times that).")
    L.append("- Printed `C` gives the right Coriolis vector `C dq`: "
             + ("yes" if audit.coriolis_vector_printed_ok else "no") + ".")
    for label, f in audit.skew.items():
        L.append(f"- `dM/dt - 2C` skew-symmetric (eq. 20) with {label}: "
                 + ("yes" if f["skew"] else "no") + ".")
    L += ["- Implied centre of mass and inertia (point-mass reading): "
          + ", ".join(f"`{k} = {v}`" for k, v in sorted(audit.lc_choice.items(),
                                                         key=lambda kv: str(kv[0])[::-1])) + ".", ""]

    # 1. lc choice
    L += ["## 1. Which `Lc_i` the printed inertia matrix implies", "",
          "Solving `M_derived(lc, I) = A_printed` for all `q2` (coefficients of `cos q2`):", ""]
    for s in audit.lc_solutions:
        L.append("- " + ", ".join(f"`{k} = {v}`" for k, v in s.items()))
    L += ["", "With the point-mass reading `I1 = 0` the solution is "
          + ", ".join(f"`{k} = {v}`" for k, v in audit.lc_choice.items())
          + (" (unique)." if audit.lc_choice_unique_with_I1_zero else "."),
          "", "**Choice documented in rctc:** `paper_arm()` uses `lc_i = l_i`, `I_i = 0` (point masses "
          "at the link ends), which is what the printed `A11, A12, A22` imply; the printed `G` is "
          "written with `Lc_i` and matches the derivation for any `lc_i` (below), so `lc` stays a "
          "parameter (`paper_arm(lc=(lc1, lc2))`; in the uncertainty box `lc_i` moves with `l_i`).",
          ""]

    # 2. term by term
    L += ["## 2. Term by term", "",
          "`difference` = derived − printed, in exact normal form (`0` means identical for all "
          "states and parameters).", "",
          "| term | reading | printed | derived | difference | match |", "|---|---|---|---|---|---|"]
    for e in audit.entries:
        L.append(f"| {e.name} | {e.reading} | {_c(e.printed)} | {_c(sp.factor(e.derived))} | "
                 f"{_c(sp.factor(e.difference))} | {'yes' if e.match else '**no**'} |")
    matched = [e.name for e in audit.entries if e.match]
    wrong = [e.name for e in audit.entries if not e.match]
    L += ["", f"Match: {', '.join(matched)}.", "", f"Do not match: {', '.join(wrong)}.", ""]

    # 3. b and z
    L += ["## 3. The printed coefficients `b = 2 m2 l1 l2 sin q2`, `z = m1 l1 l2 sin q2`", "",
          "Entry by entry (value of `b` or `z` that would make the printed entry equal the "
          "Christoffel entry):", ""]
    for k, v in audit.b_entrywise.items():
        L.append(f"- {k}: {_c(v)}")
    L += ["", ("These are consistent." if audit.entrywise_consistent else
               "These are **inconsistent** (two different values of `b`; a `z` that depends on "
               "`dq`): no choice of `b, z` makes the printed matrix the Christoffel `C`."), ""]
    if audit.b_should is not None:
        L += ["So that `C dq` is the Coriolis/centripetal vector for every `dq` (coefficients of "
              "`dq1^2, dq1 dq2, dq2^2`), the unique solution is", "",
              f"- `b` should be {_c(audit.b_should)} — printed/should = {_c(audit.b_ratio)}",
              f"- `z` should be {_c(audit.z_should)} — printed/should = {_c(audit.z_ratio)}", ""]
    L += ["Does the printed `C` give the right Coriolis vector `C dq`? **"
          + ("yes" if audit.coriolis_vector_printed_ok else "no") + "**; printed − derived = "
          + _c(list(audit.coriolis_vector_difference)) + ".",
          f"Along the paper's trajectory `q1 = q2 = sin 2πt` at the paper's parameters the error "
          f"reaches {audit.coriolis_vector_max_on_paper_trajectory:.4g} N·m.", ""]

    # 4. skew
    L += ["## 4. The property the Lyapunov proof uses (eq. 20)", "",
          "Eq. (20) replaces `S^T dM/dt S / 2` by `S^T C S`, i.e. it needs "
          "`S^T (dM/dt − 2C) S = 0` for every vector `S` (skew-symmetry of `N = dM/dt − 2C`); "
          "the weaker energy identity `dq^T N dq = 0` holds for every factorisation with the right "
          "`C dq`.", "",
          "| C used | N skew (eq. 20 valid) | S^T N S | dq^T N dq = 0 | counterexample |",
          "|---|---|---|---|---|"]
    for label, f in audit.skew.items():
        cex = f.get("counterexample")
        cex_s = ("" if cex is None else f"q = (0, π/2), dq = {tuple(cex['dq'])}, S = "
                 f"{tuple(cex['S'])}: S^T N S = {cex['S^T N S']:.4g}")
        L.append(f"| {label} | {'yes' if f['skew'] else '**no**'} | {_c(f['S^T N S'])} | "
                 f"{'yes' if f['energy_identity'] else '**no**'} | {cex_s} |")
    pc = audit.skew.get("printed C (printed b, z)", {})
    cc = audit.skew.get("printed structure, corrected b, z", {})
    ch = audit.skew.get("Christoffel C (derived)", {})

    def does(flag) -> str:
        return "satisfies" if flag else "does **not** satisfy"

    L += ["", f"Conclusion (from the table): the printed `C` {does(pc.get('skew'))} the "
          "skew-symmetry eq. (20) relies on"
          + (f" (and {does(pc.get('energy_identity'))} even the energy identity)" if pc else "")
          + f"; with `b, z` corrected the printed structure {does(cc.get('skew'))} it"
          + f" although it {does(cc.get('energy_identity'))} the energy identity; "
          + f"the Christoffel `C` (what rctc uses everywhere) {does(ch.get('skew'))} it.", ""]

    # 5. three links
    if audit.three_link:
        L += ["## 5. The same path for the 3-link planar arm", "",
              f"`derive_dynamics(3)`: {audit.three_link['n_base']} base parameters (derivation and "
              "compilation times: reports/benchmarks.md).", "",
              "| property | status | message |", "|---|---|---|"]
        for r in audit.three_link["results"]:
            L.append(f"| {r['name']} | {r['status']} | {_cell(r['message'])} |")
        L.append("")
    return "\n".join(L)


def main(argv=None) -> int:
    """Run the audit and write the report; returns 0 (the report records any mismatch)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="Markdown report path")
    ap.add_argument("--json", type=Path, default=None, help="also write the findings as JSON")
    ap.add_argument("--no-n3", action="store_true", help="skip the 3-link section")
    args = ap.parse_args(argv)
    audit = audit_printed_model(with_three_link=not args.no_n3)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render_markdown(audit) + "\n")
    if args.json is not None:
        args.json.write_text(json.dumps(audit.to_dict(), indent=2) + "\n")
    wrong = [e.name for e in audit.entries if not e.match]
    print(f"wrote {args.out}: mismatching terms {wrong}; printed C skew: "
          f"{audit.skew['printed C (printed b, z)']['skew']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
