"""The paper's Lyapunov proof (Theorem 1, eqs. 8–37), audited equation by equation.

One registered check per printed equation (or step) returns a :class:`rctc.audit.Finding`; the
general machinery (registry, workspace, Christoffel skew proof, rendering) is in
:mod:`rctc.audit`.  Every verdict is the outcome of a SymPy computation made when
:func:`audit_proof` runs: an identity *holds* when ``expand(printed - derived) == 0``, *fails*
when the residual is a nonzero expression (and, where a concrete state is given, the residual
re-checked nonzero there in exact arithmetic), *conditional* when it holds only under a named
hypothesis, *undetermined* when the computation could not decide.  Eqs. (18), (33), (34) are
numeric verdicts (certified inertia bounds; exact rational Rayleigh quotients).

Conventions (DESIGN.md, paper eqs. 9, 14, 15): ``e = q - q_d``, ``S = gamma e + de``,
``dq_r = dq_d + gamma (q_d - q)``; the plant is eq. (1) *with* the disturbance ``tau_d``::

    M(q) ddq + C(q, dq) dq + F(dq) + G(q) + tau_d = tau

and the control law is eqs. (11)–(13), ``tau = u_CTC + u_ro``.  Units: SI.

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators",
Section 3 (eqs. 7–10), Section 4 (eqs. 11–35), Section 5 (eq. 37, the ~0.06 s claim).
Slotine & Li, *Applied Nonlinear Control*, Sections 7.1 and 9.1.
"""
from __future__ import annotations

import math
import time
from functools import cached_property

import numpy as np
import sympy as sp

from rctc.audit.identities import christoffel_skew, reaching_time_derivation
from rctc.audit.registry import (
    Finding,
    FindingRegistry,
    ProofAuditResult,
    arb_exceeds,
    is_zero,
    recheck,
)
from rctc.audit.workspace import ProofWorkspace
from rctc.errors import InputError
from rctc.lmi import inertia_bounds
from rctc.model.planar import SymbolicDynamics, derive_dynamics, paper_arm, planar_arm
from rctc.papers.ahmed_robust_ctc.eq37 import printed_eq37

__all__ = [
    "CLAIMED_CONVERGENCE_S",
    "PAPER_GAINS",
    "REGISTRY",
    "TITLE",
    "AuditSetup",
    "audit_proof",
    "printed_coriolis_matrix",
    "report_preamble",
]

TITLE = "Audit of the paper's Lyapunov proof (Theorem 1)"
#: Section 5 gains: kv = 3, kp = 5, k = 15, so gamma = kp/kv = 5/3 (eq. 30).
PAPER_GAINS = {"kp": 5.0, "kv": 3.0, "k": 15.0}
#: The ~0.06 s convergence claimed in Section 5 for the proposed controller [s].
CLAIMED_CONVERGENCE_S = 0.06

REGISTRY = FindingRegistry()


def _f(x, digits: int = 6) -> float:
    return float(f"{float(x):.{digits}g}")


def _rat(x, den: int = 10 ** 6) -> sp.Rational:
    """The rational ``round(x * den) / den`` (a short exact stand-in for a float)."""
    return sp.Rational(int(round(float(x) * den)), den)


def printed_coriolis_matrix(sd) -> tuple[sp.Matrix, sp.Matrix]:
    """Eq. (37) for ``n = 2``: printed ``M`` and printed ``C``, from the one transcription
    :func:`rctc.papers.ahmed_robust_ctc.eq37.printed_eq37`."""
    pr = printed_eq37(sd)
    return pr["M"], pr["C"]


# long: one cached property per shared intermediate of the printed chain (21)-(31)
class AuditSetup:
    """Shared state of the checks: the workspace, the arm, the gains and the printed chain.

    ``identities`` and ``numbers`` are filled by the checks (in registration order).
    """

    def __init__(self, sd: SymbolicDynamics, manipulator, *, kp, kv, k, eta, s0_norm, mu_min, mu_max):
        self.sd, self.arm, self.n = sd, manipulator, sd.n
        self.W = ProofWorkspace(sd.n, sd.q, sd.dq)
        self.kp, self.kv, self.k, self.eta, self.s0_norm = kp, kv, k, eta, s0_norm
        self.kp_, self.kv_, self.k_ = sp.nsimplify(kp), sp.nsimplify(kv), sp.nsimplify(k)
        self.gam = self.kp_ / self.kv_
        self.identities: dict = {}
        self.numbers: dict = {"gains": {"kp": kp, "kv": kv, "k": k, "gamma": kp / kv}}
        self.theta = {s: sp.nsimplify(float(v), rational=True)
                      for s, v in zip(sd.theta, np.asarray(manipulator.theta, float), strict=True)}
        self.M0_at0 = sd.M.subs(self.theta).subs({qi: 0 for qi in sd.q})   # exact rationals
        # one inertia-bound routine (certified, arb re-verified): rctc.lmi.inertia_bounds
        self.inertia = inertia_bounds(manipulator, None, nominal_only=True)
        given = mu_min is not None or mu_max is not None
        self.mu0 = float(mu_min) if mu_min is not None else self.inertia.mu_min
        self.mumax = float(mu_max) if mu_max is not None else self.inertia.mu_max
        self.numbers["inertia"] = {
            "mu_min_nominal": self.mu0, "mu_max": self.mumax,
            "source": "given" if given else
            f"rctc.lmi.inertia_bounds ({self.inertia.status}) of M(q) of {manipulator.name}",
            "q_at_mu_min": self.inertia.witness_min.get("q"),
            "q_at_mu_max": self.inertia.witness_max.get("q")}

    def ones_except_first(self, first, rest=0):
        return [first] + [rest] * (self.n - 1)

    @cached_property
    def vt(self):
        return self.W.vdot()

    @cached_property
    def vcl_p(self):
        """The true dV/dt with the printed law u_ro = +k sign S."""
        return self.W.vdot_closed_loop(1)

    @cached_property
    def p19(self):
        W = self.W
        return W.dot(W.S, W.M * W.dS) + W.dot(W.S, W.Mdot * W.S) / 2

    @cached_property
    def p21(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.M * (W.ddq_r - W.ddq) + W.C * (W.dq_r - W.dq)))

    @cached_property
    def p22(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.M * W.ddq_r + W.C * W.dq_r - W.M * W.ddq - W.C * W.dq))

    @cached_property
    def p23(self):
        W = self.W
        return W.dot(W.S, W.M * W.ddq_r + W.C * W.dq_r + W.F + W.G - W.tau)

    @cached_property
    def p23_law(self):
        W = self.W
        return sp.expand(self.p23.subs({W.tau[i]: W.law(1)[i] for i in range(self.n)}))

    @cached_property
    def p24(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.X - W.u_ctc + W.u_ro(1)))

    @cached_property
    def p25(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.X - W.M0 * (W.ddqd - W.kp * W.e - W.kv * W.de) - W.C0 * W.dq
                               - W.F0 - W.G0 - W.k_sign_S))

    @cached_property
    def pd(self):
        W = self.W
        return W.M0 * (W.kp * W.e + W.kv * W.de)

    @cached_property
    def p27(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.rho_printed - self.pd - W.k_sign_S))

    @cached_property
    def p28(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.rho_printed - W.kp * W.M0 * W.e - W.kv * W.M0 * W.de - W.k_sign_S))

    @cached_property
    def p29(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.rho_printed - W.M0 * W.kv * (W.kp / W.kv * W.e + W.de) - W.k_sign_S))

    @cached_property
    def p31(self):
        W = self.W
        return sp.expand(W.dot(W.S, W.rho_printed - W.kv * W.M0 * W.S - W.k_sign_S))

    @cached_property
    def main_residual(self):
        """dV/dt minus the corrected expression (law -k sign S, eq. 30, rho with tau_d): 0."""
        W = self.W
        return W.reduce(W.vdot() - W.vdot_corrected(), -1, eq30=True)

    @cached_property
    def termwise_ok(self) -> bool:
        """k|S| + rho S >= (k - |rho|)|S| in all four sign cases (exact)."""
        ss, rr, kk = sp.symbols("s r k", nonnegative=True)
        cases = [sp.expand(kk * ss + (rg * rr) * (sg * ss) - (kk - rr) * ss)
                 for sg in (1, -1) for rg in (1, -1)]
        return all(c == 0 or c.is_nonnegative is True for c in cases)

    @cached_property
    def rayleigh(self) -> dict:
        """Exact rational witnesses at q = 0: ``S`` (near the lambda_min eigenvector of M0) and
        ``lam_max_lower = R(w)``, the Rayleigh quotient of a vector near the lambda_max one
        (``R(w) <= lambda_max(M0)`` for every ``w``, so it is a rigorous lower bound)."""
        M0 = self.M0_at0
        _, vecs = np.linalg.eigh(np.array(M0.evalf(), dtype=float))
        S = sp.Matrix([_rat(x) for x in vecs[:, 0]])
        w = sp.Matrix([_rat(x) for x in vecs[:, -1]])
        lam_lo = (w.T * M0 * w)[0, 0] / (w.T * w)[0, 0]
        return {"S": S, "lam_max_lower": lam_lo, "SMS": (S.T * M0 * S)[0, 0], "SS": (S.T * S)[0, 0]}

    @cached_property
    def printed_norm_residual(self):
        """``kv (lambda_max ||S||^2 - S^T M0 S)``: by how much ``-kv S^T M0 S`` exceeds the
        printed ``-kv ||M0|| ||S||^2`` (symbols: ``S_i``, ``M0_ij``, ``lambda_max_M0``)."""
        W = self.W
        S = sp.Matrix(sp.symbols(f"S1:{self.n + 1}", real=True))
        lam = sp.Symbol("lambda_max_M0", positive=True)
        expr = W.kv * (lam * (S.T * S)[0, 0] - (S.T * W.M0 * S)[0, 0])
        ray = self.rayleigh
        point = {W.kv: self.kv_, lam: ray["lam_max_lower"]}
        point.update({S[i]: ray["S"][i] for i in range(self.n)})
        point.update({W.M0[i, j]: self.M0_at0[i, j] for i in range(self.n) for j in range(self.n)})
        return expr, point


def _counterexample(residual_expr, point, shown: dict, *, positive: bool = False):
    """``shown`` plus the re-checked exact residual, or None if it does not re-check
    (nonzero, and > 0 when ``positive``)."""
    value = recheck(residual_expr, point)
    if value is None or (positive and not (value.is_Rational and value > 0)):
        return None
    return {**shown, "residual": sp.sstr(value)}


# ----------------------------------------------------------------------------------------------
# Section 3: standard CTC
# ----------------------------------------------------------------------------------------------
@REGISTRY.register("10", "ddq_d + kp de + kv de = 0 (closed loop of CTC (8) on the nominal plant (7))")
def eq10(ctx: AuditSetup) -> Finding:
    W, n = ctx.W, ctx.n
    plant7 = W.M0 * W.ddq + W.C0 * W.dq + W.F0 + W.G0
    derived_ok = is_zero((plant7 - W.u_ctc) - W.M0 * (W.dde + W.kv * W.de + W.kp * W.e))
    ctx.identities["eq10: M0 ddq + C0 dq + F0 + G0 - tau_CTC == M0 (dde + kv de + kp e)"] = derived_ok
    printed = W.ddqd + W.kp * W.de + W.kv * W.de
    on_solution = printed.subs({W.ddq[i]: (W.ddqd - W.kv * W.de - W.kp * W.e)[i] for i in range(n)})
    s_ = sp.Symbol("s")
    roots = sp.Poly(s_ ** 2 + ctx.kv_ * s_ + ctx.kp_, s_).all_roots()
    lhp = all(sp.re(r) < 0 for r in roots)
    ctx.identities["eq10: roots of s^2 + kv s + kp in the open left half plane"] = bool(lhp)
    ctx.numbers["ctc_characteristic_roots"] = [[float(sp.re(r)), float(sp.im(r))] for r in roots]
    # perfect tracking e = de = 0 (a solution of the derived equation) at t = 1/4 s of the
    # paper's q_d = sin(2 pi t): ddq_d = -4 pi^2
    point = {W.kp: ctx.kp_, W.kv: ctx.kv_}
    for i in range(n):
        point.update({W.q[i]: 0, W.qd[i]: 0, W.dq[i]: 0, W.dqd[i]: 0, W.ddqd[i]: -4 * sp.pi ** 2})
    residual = sp.expand(on_solution[0])
    cex = _counterexample(residual, point, {"e": [0.0] * n, "de": [0.0] * n,
                                            "ddq_d": [_f(-4 * math.pi ** 2)] * n})
    status = "holds" if is_zero(on_solution) else ("fails" if cex else "undetermined")
    return Finding(
        "10", status, "ddq_d + kp de + kv de = 0 (closed loop of CTC (8) on the nominal plant (7))",
        residual_expr=residual, counterexample=cex,
        corrected="dde + kv de + kp e = 0, i.e. M0(q)(dde + kv de + kp e) = 0 with M0 invertible",
        detail="Substituting (8) into (7) gives exactly M0(q) (dde + kv de + kp e) = 0 "
        f"({'verified' if derived_ok else 'NOT verified'}: residual 0), so with M0 invertible "
        "dde + kv de + kp e = 0. The printed equation has ddq_d instead of dde and de in place of e; the "
        "residual is the printed left side on solutions of the derived equation. Counterexample: perfect "
        "tracking e = de = 0 (a solution) at t = 1/4 s of q_d = sin 2 pi t, where ddq_d = -4 pi^2. The "
        f"derived characteristic polynomial s^2 + {ctx.kv:g} s + {ctx.kp:g} has roots "
        f"{[str(sp.nsimplify(r)) for r in roots]} ({'in' if lhp else 'NOT in'} the open left half plane), "
        "so the paper's conclusion holds for the corrected equation.")


# ----------------------------------------------------------------------------------------------
# Section 4: the law and the sliding variable
# ----------------------------------------------------------------------------------------------
def _eq13_state(ctx: AuditSetup, s_c) -> dict:
    """Closed loop with an exact model (M = M0 at q = 0, C = C0 = 0), no disturbance, q = q_d = 0,
    dq = 0, dq_d = -S, e = 0."""
    W, n = ctx.W, ctx.n
    sub = {W.gamma: ctx.gam, W.kp: ctx.kp_, W.kv: ctx.kv_}
    for i in range(n):
        sub.update({W.q[i]: 0, W.qd[i]: 0, W.dq[i]: 0, W.dqd[i]: -s_c[i], W.ddqd[i]: 0,
                    W.tau_d[i]: 0, W.F[i]: 0, W.F0[i]: 0, W.G[i]: 0, W.G0[i]: 0,
                    W.sigma[i]: sp.sign(s_c[i]), W.k[i]: ctx.k_})
        for j in range(n):
            sub.update({W.M[i, j]: ctx.M0_at0[i, j], W.M0[i, j]: ctx.M0_at0[i, j],
                        W.C[i, j]: 0, W.C0[i, j]: 0})
    return sub


@REGISTRY.register("13", "u_ro = +k sign(gamma e + de)")
def eq13(ctx: AuditSetup) -> Finding:
    W, n, S = ctx.W, ctx.n, ctx.W.S
    vcl_s = W.vdot_closed_loop()
    ctx.identities["dV/dt (from V = S^T M S/2) == closed-loop expression free of ddq (tau_d kept)"] = \
        is_zero(W.reduce(W.vdot() - vcl_s))
    robust_part = [sp.expand(sp.diff(vcl_s, W.k[i])) for i in range(n)]
    robust_ok = all(sp.expand(robust_part[i] - W.s * W.sigma[i] * S[i]) == 0 for i in range(n))
    ctx.identities["eq13: d(dV/dt)/dk_i == s * sign(S_i) * S_i = s |S_i|"] = robust_ok
    s_c = ctx.ones_except_first(sp.Rational(1, 10))
    sub = _eq13_state(ctx, s_c)
    v13 = {sv: sp.nsimplify(vcl_s.subs(W.s, sv).subs(sub)) for sv in (1, -1)}
    rho = [float(x) for x in W.rho.subs(sub)]
    residual = sp.expand(sum(W.k[i] * W.sigma[i] * S[i] for i in range(n)))
    shown = {"q": [0.0] * n, "q_d": [0.0] * n, "dq": [0.0] * n, "dq_d": [-float(x) for x in s_c],
             "S": [float(x) for x in s_c], "tau_d": [0.0] * n, "model": "exact (theta = nominal)",
             "k": ctx.k, "rho": [_f(x) for x in rho], "dV/dt": _f(v13[1]),
             "dV/dt_corrected_law": _f(v13[-1])}
    cex = _counterexample(residual, sub, shown, positive=True) if v13[1] > 0 else None
    status = ("fails" if cex else "undetermined") if robust_ok else "undetermined"
    return Finding(
        "13", status, "u_ro = +k sign(gamma e + de)", residual_expr=residual, counterexample=cex,
        corrected="u_ro = -k sign(S) (per joint: -k_i sign(S_i)), i.e. "
                  "tau = M0(ddq_d - kp e - kv de) + C0 dq + F0 + G0 - k sign(S)",
        detail="Along the closed loop (plant (1) with tau_d, law (11)-(13) with u_ro = s k sign(S)) the "
        "computed dV/dt depends on the robust gains through d(dV/dt)/dk_i = s sign(S_i) S_i = s |S_i|, so "
        "the robust term contributes s * sum_i k_i |S_i| (the residual, for the printed s = +1): it is "
        "negative only for s = -1. With e = q - q_d the printed s = +1 adds +sum k_i |S_i| >= 0 and "
        f"destabilises. Counterexample, a closed-loop state with an exact model and tau_d = 0 on "
        f"{ctx.arm.name}: q = q_d = 0, dq = 0, dq_d = -S, S = {[float(x) for x in s_c]} (rho = -gamma M0 "
        f"de = {[_f(x) for x in rho]}): the computed dV/dt is {v13[1]} = {_f(v13[1])} > 0 (exact) with "
        f"the printed law and {_f(v13[-1])} with -k sign(S). The paper's chain shows -k sign(S) in (25) "
        "only because (21)-(23) carry the sign flip of (16)/(17).")


@REGISTRY.register("15", "dq_r = dq_d + gamma (q_d - q)")
def eq15(ctx: AuditSetup) -> Finding:
    W = ctx.W
    ok = is_zero(W.S - (W.dq - W.dq_r)) and is_zero(W.dS - (W.ddq - W.ddq_r))
    ctx.identities["eq15: S == dq - dq_r and dS == ddq - ddq_r"] = ok
    return Finding(
        "15", "holds" if ok else "fails", "dq_r = dq_d + gamma (q_d - q)",
        residual_expr=None if ok else sp.expand((W.S - (W.dq - W.dq_r))[0]),
        corrected=None if ok else "dq_r = dq_d - gamma e",
        detail="With e = q - q_d (9) and S = gamma e + de (14): S - (dq - dq_r) = 0 and "
        "dS - (ddq - ddq_r) = 0 (computed), with ddq_r = ddq_d - gamma de.")


@REGISTRY.register("16", "dS = dq_r - dq")
def eq16(ctx: AuditSetup) -> Finding:
    W, n = ctx.W, ctx.n
    r16 = (W.dS - (W.dq_r - W.dq)).applyfunc(sp.expand)
    r16s = (W.S - (W.dq_r - W.dq)).applyfunc(sp.expand)
    form16 = is_zero(r16s - 2 * W.S)
    point = {W.gamma: ctx.gam}
    for i in range(n):
        point.update({W.q[i]: 0, W.qd[i]: 0, W.dqd[i]: 0, W.dq[i]: 1 if i == 0 else 0})
    residual = sp.expand(r16s[0])
    cex = _counterexample(residual, point, {"e": [0.0] * n, "de": ctx.ones_except_first(1.0, 0.0),
                                            "S": ctx.ones_except_first(1.0, 0.0),
                                            "dq_r - dq": ctx.ones_except_first(-1.0, 0.0)})
    holds = is_zero(r16) or is_zero(r16s)
    return Finding(
        "16", "holds" if holds else ("fails" if cex else "undetermined"), "dS = dq_r - dq",
        residual_expr=residual, counterexample=cex,
        corrected="S = dq - dq_r (and dS = ddq - ddq_r)",
        detail=f"Read literally, dS - (dq_r - dq) is nonzero (joint 1: {sp.expand(r16[0])}). Read as the "
        "intended S = dq_r - dq, the residual S_1 - (dq_r - dq)_1 is "
        f"{'2 S_1' if form16 else 'nonzero'} (computed): the derivation gives S = dq - dq_r. Everything "
        "from (21) on that uses dq_r - dq for S carries this sign flip.")


@REGISTRY.register("17", "ddS = ddq_r - ddq (used as dS = ddq_r - ddq)")
def eq17(ctx: AuditSetup) -> Finding:
    W, n = ctx.W, ctx.n
    r17 = (W.dS - (W.ddq_r - W.ddq)).applyfunc(sp.expand)
    form = is_zero(r17 - 2 * (W.ddq - W.ddq_r))
    point = {W.gamma: ctx.gam}
    for i in range(n):
        point.update({W.ddq[i]: 1 if i == 0 else 0, W.ddqd[i]: 0, W.dq[i]: 0, W.dqd[i]: 0})
    residual = sp.expand(r17[0])
    cex = _counterexample(residual, point, {"ddq": ctx.ones_except_first(1.0, 0.0), "de": [0.0] * n,
                                            "ddq_d": [0.0] * n})
    return Finding(
        "17", "holds" if is_zero(r17) else ("fails" if cex else "undetermined"),
        "ddS = ddq_r - ddq (used as dS = ddq_r - ddq)", residual_expr=residual, counterexample=cex,
        corrected="dS = ddq - ddq_r",
        detail="dS - (ddq_r - ddq) = " + ("2 (ddq - ddq_r)" if form else "a nonzero vector")
        + " (computed): the derivative of S = dq - dq_r is dS = ddq - ddq_r.")


@REGISTRY.register("18", "V = S^T M S / 2 (Lyapunov function candidate)")
def eq18(ctx: AuditSetup) -> Finding:
    ib = ctx.inertia
    ok = ib.status == "certified" and ib.mu_min > 0
    return Finding(
        "18", "conditional" if ok else "undetermined", "V = S^T M S / 2 (Lyapunov function candidate)",
        numeric=True,
        corrected="V = S^T M S / 2 with mu_min I <= M(q, theta) <= mu_max I, mu_min > 0, uniformly in q "
                  "and theta",
        detail="Numeric verdict. V is a valid (radially unbounded, decrescent) Lyapunov function in S only "
        "if M is uniformly positive definite: mu_min ||S||^2 / 2 <= V <= mu_max ||S||^2 / 2. For "
        f"{ctx.arm.name}, rctc.lmi.inertia_bounds ({ib.status}, re-verified in arb ball arithmetic): "
        f"{_f(ib.mu_min)} I <= M(q) <= {_f(ib.mu_max)} I for all q [kg m^2] (attained near "
        f"{_f(ib.witness_min.get('value', float('nan')))} at q = {ib.witness_min.get('q')}). Over an "
        "uncertainty box pass the box to rctc.lmi.inertia_bounds.")


@REGISTRY.register("19", "dV/dt = S^T M dS + S^T dM/dt S / 2")
def eq19(ctx: AuditSetup) -> Finding:
    W = ctx.W
    r19 = sp.expand(W.ddt(W.V) - ctx.p19)
    ok = r19 == 0
    ctx.identities["eq19: d/dt(S^T M S / 2) == S^T M dS + S^T Mdot S / 2 (M symmetric)"] = ok
    return Finding("19", "holds" if ok else "fails", "dV/dt = S^T M dS + S^T dM/dt S / 2",
                   residual_expr=None if ok else r19,
                   detail="d/dt (S^T M S / 2) - (S^T M dS + S^T Mdot S / 2) = 0 (computed with M "
                   "symmetric).")


@REGISTRY.register("20", "dV/dt = S^T M dS + S^T C S")
def eq20(ctx: AuditSetup) -> Finding:
    W, n, S = ctx.W, ctx.n, ctx.W.S
    r20 = sp.expand(ctx.p19 - (W.dot(S, W.M * W.dS) + W.dot(S, W.C * S)))
    r20_form = is_zero(r20 - W.dot(S, (W.Mdot - 2 * W.C) * S) / 2)
    cs = christoffel_skew(ctx.sd)
    ctx.identities[f"eq20: Mdot - 2C skew for the Christoffel C of the derived {n}-link model"] = cs["skew"]
    ctx.identities["eq20: with Mdot = C + C^T the residual of (20) vanishes"] = \
        is_zero(r20.subs(W.christoffel))
    generic_nonzero = r20 != 0
    status = ("conditional" if (generic_nonzero and cs["skew"])
              else ("holds" if not generic_nonzero else "undetermined"))
    return Finding(
        "20", status, "dV/dt = S^T M dS + S^T C S", residual_expr=r20,
        corrected="dV/dt = S^T M dS + S^T C S holds when C is the Christoffel factorisation "
                  "(dM/dt - 2C skew-symmetric); keep the 1/2 S^T dM/dt S form otherwise",
        detail="(19) - (20) = S^T (dM/dt - 2C) S / 2 " + ("(verified)" if r20_form else "") + ", nonzero "
        "for a general C: the step needs S^T (dM/dt - 2C) S = 0 for all S, i.e. dM/dt = C + C^T. For the "
        f"Christoffel C of the derived {n}-link model dM/dt - 2C is skew-symmetric "
        f"({'proved' if cs['skew'] else 'NOT proved'} symbolically: N + N^T = 0 for N = dM/dt - 2C). "
        "It fails for the C printed in eq. (37) (finding '37'); see also reports/model-audit.md.")


# ----------------------------------------------------------------------------------------------
# eqs. (21)-(29): the printed chain
# ----------------------------------------------------------------------------------------------
@REGISTRY.register("21", "dV/dt = S^T [M (ddq_r - ddq) + C (dq_r - dq)]")
def eq21(ctx: AuditSetup) -> Finding:
    g21 = sp.expand(ctx.p21 - ctx.vt)
    return Finding(
        "21", "fails" if g21 != 0 else "holds", "dV/dt = S^T [M (ddq_r - ddq) + C (dq_r - dq)]",
        residual_expr=g21 if g21 != 0 else None, step="invalid from (20): inserts dS = ddq_r - ddq, "
        "S = dq_r - dq", corrected="dV/dt = S^T [M (ddq - ddq_r) + C (dq - dq_r)]",
        detail="Computed: printed - dV/dt = " + ("-2 dV/dt" if is_zero(g21 + 2 * ctx.vt) else "nonzero")
        + ", i.e. the printed right side is -dV/dt: it uses the sign-flipped S = dq_r - dq of (16)/(17) "
        "inside the bracket while S^T in front is gamma e + de. (With S' = dq_r - dq used consistently "
        "(21)-(23) would be right for S', but then sign(gamma e + de) in (13) is -sign(S').)")


@REGISTRY.register("22", "dV/dt = S^T [M ddq_r + C dq_r - M ddq - C dq]")
def eq22(ctx: AuditSetup) -> Finding:
    g22 = sp.expand(ctx.p22 - ctx.vt)
    step_ok = is_zero(ctx.p22 - ctx.p21)
    return Finding(
        "22", "fails" if g22 != 0 else "holds", "dV/dt = S^T [M ddq_r + C dq_r - M ddq - C dq]",
        residual_expr=g22 if g22 != 0 else None,
        step="valid from (21)" if step_ok else "invalid from (21)",
        corrected="dV/dt = S^T [M ddq + C dq - M ddq_r - C dq_r]",
        detail=f"Algebraically equal to (21) ({'difference 0' if step_ok else 'nonzero difference'}), so "
        "it inherits the sign error: printed - dV/dt = "
        + ("-2 dV/dt." if is_zero(g22 + 2 * ctx.vt) else "nonzero."))


@REGISTRY.register("23", "dV/dt = S^T [M ddq_r + C dq_r + F + G - tau]")
def eq23(ctx: AuditSetup) -> Finding:
    W, n = ctx.W, ctx.n
    p23_plant = sp.expand(ctx.p23.subs({W.tau[i]: W.plant_tau()[i] for i in range(n)}))
    l23 = sp.expand(p23_plant - ctx.p22)
    g23 = sp.expand(p23_plant - ctx.vt)
    return Finding(
        "23", "fails" if g23 != 0 else "holds", "dV/dt = S^T [M ddq_r + C dq_r + F + G - tau]",
        residual_expr=g23 if g23 != 0 else None, step="invalid from (22): tau_d of eq. (1) dropped",
        corrected="dV/dt = S^T [tau - tau_d - F - G - M ddq_r - C dq_r]",
        detail="Using the plant (1) with the disturbance, M ddq + C dq = tau - F - G - tau_d: the step from "
        "(22) leaves " + ("-S^T tau_d" if is_zero(l23 + W.dot(W.S, W.tau_d)) else "a nonzero term")
        + " (tau_d dropped); overall printed - dV/dt = -2 dV/dt - S^T tau_d (sign error of (21) plus the "
        "missing disturbance).")


@REGISTRY.register("24", "dV/dt = S^T [M ddq_r + C dq_r + F + G - u_CTC + u_ro]")
def eq24(ctx: AuditSetup) -> Finding:
    W = ctx.W
    l24 = sp.expand(ctx.p24 - ctx.p23_law)
    return Finding(
        "24", "fails" if l24 != 0 else "holds", "dV/dt = S^T [M ddq_r + C dq_r + F + G - u_CTC + u_ro]",
        residual_expr=l24 if l24 != 0 else None, step="invalid from (23): sign of u_ro",
        corrected="dV/dt = S^T [u_CTC + u_ro - tau_d - (M ddq_r + C dq_r + F + G)]",
        detail="Substituting tau = u_CTC + u_ro (11) into (23) gives -u_CTC - u_ro; the printed +u_ro "
        "leaves printed - (23) = "
        + ("2 S^T u_ro" if is_zero(l24 - 2 * W.dot(W.S, W.u_ro(1))) else "a nonzero term") + ".")


@REGISTRY.register("25", "dV/dt = S^T [M ddq_r + C dq_r + F + G - M0(ddq_d - kp e - kv de) - C0 dq "
                   "- F0 - G0 - k sign(S)]")
def eq25(ctx: AuditSetup) -> Finding:
    W = ctx.W
    g25 = sp.expand(ctx.p25 - ctx.vcl_p)
    undo = is_zero(ctx.p25 - ctx.p24 + 2 * W.dot(W.S, W.k_sign_S))
    return Finding(
        "25", "fails" if g25 != 0 else "holds",
        "dV/dt = S^T [M ddq_r + C dq_r + F + G - M0(ddq_d - kp e - kv de) - C0 dq - F0 - G0 - k sign(S)]",
        residual_expr=g25 if g25 != 0 else None, step="valid from (23); inconsistent with (24)",
        corrected="dV/dt = S^T [M0(ddq_d - kp e - kv de) + C0 dq + F0 + G0 + u_ro - tau_d "
                  "- (M ddq_r + C dq_r + F + G)]",
        detail="Equal to (23) with tau = u_CTC + k sign(S) (difference "
        f"{sp.expand(ctx.p25 - ctx.p23_law)}), so the sign slip of (24) is undone here (difference to "
        f"(24): {'-2 S^T k sign(S)' if undo else 'nonzero'}). Against the true closed loop with the "
        "printed law: printed - dV/dt = "
        + ("-2 dV/dt - S^T tau_d" if is_zero(g25 + 2 * ctx.vcl_p + W.dot(W.S, W.tau_d)) else "nonzero")
        + " (sign error of (21), tau_d missing).")


@REGISTRY.register("26", "rho = M ddq_r + C dq_r + F + G - M0 ddq_d - C0 dq - F0 - G0")
def eq26(ctx: AuditSetup) -> Finding:
    W, n, S = ctx.W, ctx.n, ctx.W.S
    cl_printed = W.reduce((W.M * W.dS + W.C * S) - (-W.kv * W.M0 * S - W.k_sign_S - W.rho_printed),
                          -1, eq30=True)
    r26_form = is_zero(cl_printed - W.reduce(-W.tau_d, -1, eq30=True))
    exact = {}
    for i in range(n):
        exact.update({W.F0[i]: W.F[i], W.G0[i]: W.G[i], W.tau_d[i]: 0})
        for j in range(n):
            exact.update({W.M0[i, j]: W.M[i, j], W.C0[i, j]: W.C[i, j]})
    rho_exact_ok = is_zero(W.rho.subs(exact) - (-W.gamma * W.M * W.de - W.C * S))
    ctx.identities["eq26: with an exact model and tau_d = 0, rho == -gamma M de - C S (not zero)"] = \
        rho_exact_ok
    residual = sp.expand(cl_printed[0])
    # every symbol 0 except F_1 = -1: the plant then needs tau_d_1 = 1
    point = {x: 0 for x in residual.free_symbols}
    point[W.F[0]] = -1
    cex = _counterexample(residual, point, {"F": ctx.ones_except_first(-1.0, 0.0),
                                            "tau_d": ctx.ones_except_first(1.0, 0.0),
                                            "other_symbols": 0.0})
    holds = is_zero(cl_printed)
    return Finding(
        "26", "holds" if holds else ("fails" if cex else "undetermined"),
        "rho = M ddq_r + C dq_r + F + G - M0 ddq_d - C0 dq - F0 - G0",
        residual_expr=residual, counterexample=cex,
        corrected="rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)",
        detail="With the corrected law and (30) the closed loop is M dS + C S = -kv M0 S - k sign(S) - rho; "
        "with the printed rho the identity leaves " + ("-tau_d" if r26_form else "a nonzero vector")
        + " (computed; residual: joint 1 with tau_d from the plant), with rho + tau_d it holds exactly. The "
        "disturbance of eq. (1) is missing, so k >= sup|rho| must also cover |tau_d| (DESIGN: sup|rho_i| = "
        "sup|rho_i without tau_d| + d_i). Note also that rho is not only the model mismatch: with an exact "
        "model and tau_d = 0 it is " + ("-gamma M de - C S" if rho_exact_ok else "nonzero")
        + " (computed), so sup|rho| depends on the error state (finding '35').")


@REGISTRY.register("27", "dV/dt = S^T [rho - M0 (kp e + kv de) - k sign(S)]")
def eq27(ctx: AuditSetup) -> Finding:
    W, S = ctx.W, ctx.W.S
    id25 = is_zero(ctx.p25 - sp.expand(W.dot(S, W.rho_printed + ctx.pd - W.k_sign_S)))
    l27 = sp.expand(ctx.p27 - ctx.p25)
    g27 = sp.expand(ctx.p27 - ctx.vcl_p)
    g27_form = is_zero(g27 - (2 * W.dot(S, W.rho_printed) + W.dot(S, W.tau_d) - 2 * W.dot(S, W.k_sign_S)))
    return Finding(
        "27", "fails" if g27 != 0 else "holds", "dV/dt = S^T [rho - M0 (kp e + kv de) - k sign(S)]",
        residual_expr=l27 if l27 != 0 else None, step="invalid from (25/26): sign of the PD term",
        corrected="dV/dt = S^T [-rho - M0 (kp e + kv de) + u_ro]  (rho complete, with tau_d)",
        detail="(25) in terms of rho is S^T [rho + M0 (kp e + kv de) - k sign(S)] "
        f"({'verified' if id25 else 'NOT verified'}): -M0(ddq_d - kp e - kv de) = -M0 ddq_d + M0(kp e + "
        "kv de). The printed minus sign leaves printed - (25) = "
        + ("-2 S^T M0 (kp e + kv de)" if is_zero(l27 + 2 * W.dot(S, ctx.pd)) else "a nonzero term")
        + " (the residual). (This second sign error happens to restore the correct PD sign of the true "
        "closed loop.) Against the true dV/dt with the printed law: printed - dV/dt = "
        + ("2 S^T rho + S^T tau_d - 2 S^T k sign(S)" if g27_form else "nonzero") + ".")


@REGISTRY.register("28", "dV/dt = S^T [rho - kp M0 e - kv M0 de - k sign(S)]")
def eq28(ctx: AuditSetup) -> Finding:
    g28 = sp.expand(ctx.p28 - ctx.vcl_p)
    step_ok = is_zero(ctx.p28 - ctx.p27)
    return Finding(
        "28", "fails" if g28 != 0 else "holds", "dV/dt = S^T [rho - kp M0 e - kv M0 de - k sign(S)]",
        residual_expr=g28 if g28 != 0 else None, step="valid from (27)" if step_ok else "invalid from (27)",
        corrected="dV/dt = S^T [-rho - kp M0 e - kv M0 de + u_ro]",
        detail=f"Expansion of (27) ({'difference 0' if step_ok else 'nonzero difference'}); inherits the "
        "errors of (24)-(27). The residual is printed - dV/dt along the closed loop with the printed law.")


@REGISTRY.register("29", "dV/dt = S^T [rho - M0 kv (kv^-1 kp e + de) - k sign(S)]")
def eq29(ctx: AuditSetup) -> Finding:
    g29 = sp.expand(ctx.p29 - ctx.vcl_p)
    step_ok = is_zero(ctx.p29 - ctx.p28)
    return Finding(
        "29", "fails" if g29 != 0 else "holds", "dV/dt = S^T [rho - M0 kv (kv^-1 kp e + de) - k sign(S)]",
        residual_expr=g29 if g29 != 0 else None, step="valid from (28)" if step_ok else "invalid from (28)",
        corrected="dV/dt = S^T [-rho - kv M0 (kv^-1 kp e + de) + u_ro]",
        detail="Factorisation of (28) for scalar kv > 0 ("
        + ("difference 0" if step_ok else "nonzero difference") + "); inherits the errors of (24)-(27).")


# ----------------------------------------------------------------------------------------------
# eqs. (30)-(35): the gain condition and the bounds
# ----------------------------------------------------------------------------------------------
@REGISTRY.register("30", "kv^-1 kp = gamma")
def eq30(ctx: AuditSetup) -> Finding:
    W = ctx.W
    r30 = (ctx.pd - W.kv * W.M0 * W.S).applyfunc(sp.expand)
    r30_form = is_zero(r30 - (W.kp - W.gamma * W.kv) * W.M0 * W.e)
    r30_zero = is_zero(r30.subs(W.eq30))
    ctx.identities["eq30: M0 (kp e + kv de) - kv M0 S == (kp - gamma kv) M0 e, zero iff kp = gamma kv"] = \
        r30_form and r30_zero
    return Finding(
        "30", "holds" if r30_zero else "fails", "kv^-1 kp = gamma",
        residual_expr=None if r30_zero else sp.expand(r30[0]),
        detail="Needed exactly so that the PD term becomes the damping term: M0 (kp e + kv de) - kv M0 S = "
        + ("(kp - gamma kv) M0 e" if r30_form else "a nonzero vector") + " (computed), which vanishes "
        "iff kp = gamma kv. Without it the cross term -(kp - gamma kv) S^T M0 e remains; it is not sign "
        "definite (e and S are independent states), so the argument needs (30). For the paper's gains "
        f"gamma = kp/kv = {ctx.gam} = {float(ctx.gam):.6g} 1/s.")


@REGISTRY.register("31", "dV/dt = S^T [rho - kv M0 S - k sign(S)]")
def eq31(ctx: AuditSetup) -> Finding:
    W, S = ctx.W, ctx.W.S
    ctx.identities["main: dV/dt == -kv S^T M0 S - sum_i k_i sign(S_i) S_i - S^T rho "
                   "(law -k sign S, eq. 30, rho with tau_d)"] = ctx.main_residual == 0
    cl_vec = W.reduce((W.M * W.dS + W.C * S) - (-W.kv * W.M0 * S - W.k_sign_S - W.rho), -1, eq30=True)
    ctx.identities["closed loop: M dS + C S == -kv M0 S - k sign(S) - rho (rho with tau_d)"] = is_zero(cl_vec)
    l31 = sp.expand(ctx.p31 - ctx.p29.subs(W.eq30))
    g31 = sp.expand(ctx.p31 - ctx.vcl_p.subs(W.eq30))
    g31c = sp.expand(ctx.p31 - W.vdot_closed_loop(-1).subs(W.eq30))
    g31c_form = is_zero(g31c - 2 * W.dot(S, W.rho_printed) - W.dot(S, W.tau_d))
    return Finding(
        "31", "fails" if g31 != 0 else "holds", "dV/dt = S^T [rho - kv M0 S - k sign(S)]",
        residual_expr=g31 if g31 != 0 else None,
        step="valid from (29) with (30)" if l31 == 0 else "invalid from (29)",
        corrected="dV/dt = -kv S^T M0 S - sum_i (k_i |S_i| + rho_i S_i)   "
                  "(u_ro = -k sign(S), rho with tau_d, kp = gamma kv)",
        detail="Follows from (29) with (30) (" + ("difference 0" if l31 == 0 else "nonzero difference")
        + "). With the printed law it is not dV/dt (the residual: printed - dV/dt); with the corrected law "
        "-k sign(S) printed - dV/dt = " + ("2 S^T rho + S^T tau_d" if g31c_form else "nonzero")
        + ": the sign of rho is flipped and tau_d is missing. The sign of rho is immaterial for the bound "
        "(only |rho_i| enters) but the disturbance is not. Corrected identity "
        f"{'verified' if ctx.main_residual == 0 else 'NOT verified'}: dV/dt - (-kv S^T M0 S - S^T k "
        "sign(S) - S^T rho) = 0 along the closed loop.")


@REGISTRY.register("32", "dV/dt = -kv S^T M0 S + S^T [rho - k]")
def eq32(ctx: AuditSetup) -> Finding:
    W, n = ctx.W, ctx.n
    ones = sp.Matrix([1] * n)
    p32 = sp.expand(-W.kv * W.dot(W.S, W.M0 * W.S)
                    + W.dot(W.S, W.rho_printed - W.k.multiply_elementwise(ones)))
    l32 = sp.expand(p32 - ctx.p31)
    form = is_zero(l32 - sum(W.k[i] * W.S[i] * (W.sigma[i] - 1) for i in range(n)))
    point = {W.sigma[i]: (-1 if i == 0 else 0) for i in range(n)}   # S = (-1, 0, ...)
    point.update(W.state(S=ctx.ones_except_first(-1)))
    point.update({W.k[i]: ctx.k_ for i in range(n)})
    cex = _counterexample(l32, point, {"S": ctx.ones_except_first(-1.0, 0.0), "k": ctx.k})
    return Finding(
        "32", "holds" if l32 == 0 else ("fails" if cex else "undetermined"),
        "dV/dt = -kv S^T M0 S + S^T [rho - k]", residual_expr=l32, counterexample=cex,
        step="invalid from (31): sign(S) dropped",
        corrected="dV/dt = -kv S^T M0 S - S^T (k * sign(S)) - S^T rho "
                  "= -kv S^T M0 S - sum_i (k_i |S_i| + rho_i S_i)",
        detail="sign(S) is dropped: printed - (31) = "
        + ("sum_i k_i S_i (sign(S_i) - 1)" if form else "a nonzero term") + " (computed). Counterexample: "
        f"S = (-1, 0, ...), k = {ctx.k:g}: S^T k sign S = +k|S_1| but S^T k = -k|S_1|.")


def _norm_bound_counterexample(ctx: AuditSetup, extra: dict):
    expr, point = ctx.printed_norm_residual
    ray = ctx.rayleigh
    shown = {"q": [0.0] * ctx.n, "S": [_f(x) for x in ray["S"]], "kv": ctx.kv,
             "-kv S^T M0 S": _f(-ctx.kv_ * ray["SMS"]),
             "-kv lambda_max(M0) ||S||^2 <=": _f(-ctx.kv_ * ray["lam_max_lower"] * ray["SS"]), **extra}
    return expr, _counterexample(expr, point, shown, positive=True)


@REGISTRY.register("33", "dV/dt <= -||M0|| ||kv|| ||S||^2 - ||k|| ||S|| + ||rho|| ||S||")
def eq33(ctx: AuditSetup) -> Finding:
    n, M0 = ctx.n, ctx.M0_at0
    lam = [float(x) for x in np.linalg.eigvalsh(np.array(M0.evalf(), dtype=float))]
    ctx.numbers["eq33_counterexample"] = {"q": [0.0] * n, "lambda_min_M0": lam[0], "lambda_max_M0": lam[-1]}
    # per-joint k: -sum k_i |S_i| <= -||k|| ||S|| fails at k = (k, 1, ...), S = e_2 (exact: 1 < ||k||^2)
    k_vec = [ctx.k_] + [sp.Integer(1)] * (n - 1)
    pj_ok = sum(x ** 2 for x in k_vec) > 1
    expr, cex = _norm_bound_counterexample(ctx, {"per_joint_k": [float(x) for x in k_vec],
                                                 "per_joint_S": [0.0, 1.0] + [0.0] * (n - 2),
                                                 "-sum k_i|S_i|": -1.0,
                                                 "-||k|| ||S||": _f(-sp.sqrt(sum(x ** 2 for x in k_vec)))})
    return Finding(
        "33", "fails" if (cex and pj_ok) else "undetermined",
        "dV/dt <= -||M0|| ||kv|| ||S||^2 - ||k|| ||S|| + ||rho|| ||S||", residual_expr=expr,
        counterexample=cex, numeric=True,
        corrected="dV/dt <= -kv mu_min(M0) ||S||^2 - sum_i (k_i - |rho_i|) |S_i|,  "
                  "mu_min(M0) = inf_q lambda_min(M0(q)) > 0",
        detail="Numeric verdict in exact rational arithmetic. The quadratic term goes the wrong way: "
        "S^T M0 S <= lambda_max(M0) ||S||^2 = ||M0||_2 ||S||^2, so -kv S^T M0 S >= -kv ||M0|| ||S||^2. "
        f"Counterexample on {ctx.arm.name} at q = 0 (M0 in exact rationals, eigenvalues "
        f"{lam[0]:.6g}, {lam[-1]:.6g}): S a rational vector near the lambda_min eigenvector; the residual "
        "kv (lambda_max ||S||^2 - S^T M0 S) is evaluated with lambda_max replaced by the Rayleigh quotient "
        "of a rational vector near the lambda_max eigenvector, a lower bound, and is > 0 exactly. The valid "
        "bound needs M0 uniformly positive definite: -kv S^T M0 S <= -kv mu_min(M0) ||S||^2 with "
        f"mu_min(M0) = inf_q lambda_min(M0(q)) > 0 (= {ctx.mu0:.6g} kg m^2 here, certified). The robust "
        "term: -sum k_i |S_i| <= -k ||S||_1 <= -k ||S||_2 is right for scalar k, but -||k|| ||S|| is the "
        f"wrong direction for per-joint gains (k = {[float(x) for x in k_vec]}, S = e_2: -1 > -||k||, "
        f"{'exact' if pj_ok else 'NOT shown'}); -S^T rho <= ||rho||_2 ||S||_2 (Cauchy-Schwarz) is valid but "
        "conservative (finding '34 (k > rho)').")


def _gain_necessity() -> bool:
    """k_j < |rho_j| => dV/dt = -kv m_jj eps^2 + (r_j - k_j) eps > 0 for 0 < eps < (r_j - k_j)/(kv m_jj)."""
    eps, kj, rj, mjj, kvs = sp.symbols("epsilon k_j r_j m_jj k_v", positive=True)
    crit = [c for c in sp.solve(sp.Eq(-kvs * mjj * eps ** 2 - kj * eps + rj * eps, 0), eps) if c != 0]
    return len(crit) == 1 and sp.simplify(crit[0] - (rj - kj) / (kvs * mjj)) == 0


@REGISTRY.register("34 (k > rho)", "k selected large enough, greater than rho(t) (compared as "
                   "||k|| ||S|| vs ||rho|| ||S|| in (33))")
def eq34_gain(ctx: AuditSetup) -> Finding:
    n, k = ctx.n, ctx.k_
    ctx.identities["gain: k_i|S_i| + rho_i S_i >= (k_i - |rho_i|)|S_i| (all sign cases)"] = ctx.termwise_ok
    nec_ok = _gain_necessity()
    ctx.identities["gain: k_j < |rho_j| => dV/dt > 0 for 0 < |S_j| < (|rho_j| - k_j)/(kv M0_jj)"] = nec_ok
    rho_c = [sp.Integer(12)] * n                      # ||rho||_inf < k < ||rho||_2 (for n >= 2, k = 15)
    two = sp.sqrt(sum(x ** 2 for x in rho_c))
    k_pj = sp.Matrix([k] + [1] * (n - 1))
    rho_pj = sp.Matrix([sp.Rational(1, 2), 2] + [0] * (n - 2))
    S_c = sp.zeros(n, 1)
    S_c[1] = -sp.Rational(1, 10) * sp.sign(rho_pj[1])
    vd = (-ctx.kv_ * (S_c.T * ctx.M0_at0 * S_c)[0, 0]
          - sum(k_pj[i] * abs(S_c[i]) + rho_pj[i] * S_c[i] for i in range(n)))
    ok_pj = bool(vd > 0 and (k_pj.T * k_pj)[0, 0] > (rho_pj.T * rho_pj)[0, 0] and k_pj[1] < abs(rho_pj[1]))
    ctx.numbers["gain_counterexamples"] = {
        "rho": [float(x) for x in rho_c], "rho_inf": 12.0, "rho_2": float(two), "k": ctx.k,
        "per_joint_k": [float(x) for x in k_pj], "per_joint_rho": [float(x) for x in rho_pj],
        "S": [float(x) for x in S_c], "dV/dt": float(vd)}
    cex = {"per_joint_k": [float(x) for x in k_pj], "rho": [float(x) for x in rho_pj], "q": [0.0] * n,
           "S": [float(x) for x in S_c], "dV/dt": sp.sstr(vd)} if ok_pj else None
    return Finding(
        "34 (k > rho)", "conditional" if (ctx.termwise_ok and nec_ok) else "undetermined",
        "k selected large enough, greater than rho(t) (compared as ||k|| ||S|| vs ||rho|| ||S|| in (33))",
        counterexample=cex,
        corrected="k_i >= sup_t |rho_i(t)| for each joint i (per-joint gains allowed); for scalar k: "
                  "k >= sup_t ||rho(t)||_inf; rho complete (with tau_d) and sup taken over the region the "
                  "closed loop stays in",
        detail="For the componentwise law the exact requirement is per joint: k_i |S_i| + rho_i S_i - "
        "(k_i - |rho_i|)|S_i| = |S_i| (|rho_i| + sign(S_i) rho_i) >= 0 (all four sign cases computed: "
        f"{'verified' if ctx.termwise_ok else 'NOT verified'}), so k_i >= sup|rho_i| (scalar k >= sup "
        "||rho||_inf) gives dV/dt <= -kv S^T M0 S <= 0; and it cannot be weakened: where k_j < |rho_j| "
        "occurs, S = -eps sign(rho_j) e_j gives dV/dt = -kv M0_jj eps^2 + (|rho_j| - k_j) eps + O(eps^2) "
        "> 0 for small eps (0 < eps < (|rho_j| - k_j)/(kv M0_jj) with rho frozen) "
        f"({'computed' if nec_ok else 'NOT computed'}). The printed argument through ||rho||_2 ||S||_2 "
        "needs k >= ||rho||_2, sufficient but conservative by up to sqrt(n): rho = "
        f"{[float(x) for x in rho_c]} has ||rho||_inf = 12 < k = {ctx.k:g} < ||rho||_2 = {float(two):.6g}. "
        f"Comparing norms is wrong for per-joint gains: k = {[float(x) for x in k_pj]}, rho = "
        f"{[float(x) for x in rho_pj]} has ||k||_2 > ||rho||_2 but k_2 < |rho_2|, and at q = 0, S = "
        f"{[float(x) for x in S_c]}: dV/dt = {vd} = {float(vd):.6g} > 0 (exact).")


@REGISTRY.register("34", "dV/dt <= -||M0|| ||kv|| ||S||^2")
def eq34(ctx: AuditSetup) -> Finding:
    expr, cex = _norm_bound_counterexample(ctx, {"rho": "-k sign(S)"})
    return Finding(
        "34", "fails" if cex else "undetermined", "dV/dt <= -||M0|| ||kv|| ||S||^2", residual_expr=expr,
        counterexample=cex, numeric=True,
        corrected="dV/dt <= -kv mu_min(M0) ||S||^2 - sum_i eta_i |S_i|,  eta_i = k_i - sup|rho_i| >= 0",
        detail="Numeric verdict in exact rational arithmetic. Wrong direction of the M0 bound (as in (33)). "
        f"With k >= |rho_i| satisfied by rho = -k sign(S) (k = {ctx.k:g}) the corrected (31) gives "
        "dV/dt = -kv S^T M0 S exactly, and at the counterexample of (33) on "
        f"{ctx.arm.name} (q = 0) dV/dt - (-kv ||M0|| ||S||^2) = kv (lambda_max ||S||^2 - S^T M0 S) > 0, "
        "proved with a rational lower bound of lambda_max. With a margin eta_i = k_i - sup|rho_i| >= 0 the "
        "derivation gives the corrected bound (from the corrected (31) and the termwise inequality).")


@REGISTRY.register("35", "dV/dt <= 0, hence stability, and (Theorem 1) e, de converge to zero")
def eq35(ctx: AuditSetup) -> Finding:
    W = ctx.W
    rho_dep_e = not is_zero(sp.Matrix(W.rho).jacobian(W.q))
    ctx.identities["eq35: rho depends on the error state (through dq_r, ddq_r), so sup|rho| is over a "
                   "region"] = rho_dep_e
    ok = ctx.main_residual == 0 and ctx.termwise_ok and rho_dep_e
    return Finding(
        "35", "conditional" if ok else "undetermined",
        "dV/dt <= 0, hence stability, and (Theorem 1) e, de converge to zero",
        corrected="With k_i >= sup_{tube} |rho_i| + eta_i (eta_i >= 0) and mu_min(M0) > 0: "
                  "dV/dt <= -kv mu_min(M0) ||S||^2 - sum eta_i |S_i| <= -(2 kv mu_min(M0)/mu_max) V, "
                  "so S -> 0 exponentially and e -> 0; stability is local to the invariant tube",
        detail="dV/dt <= 0 follows from the corrected (31) under: u_ro = -k sign(S); kp = gamma kv (30); "
        "k_i >= sup|rho_i| with rho complete (26 + tau_d); M0 positive semidefinite. rho depends on the "
        f"error state (d rho/d q = {'nonzero' if rho_dep_e else 'zero'}: through dq_r = dq_d - gamma e, "
        "ddq_r = ddq_d - gamma de and M, C), so sup|rho_i| is finite only over a bounded region of (e, de) "
        "that must be shown invariant (a tube; rctc.bound.engine). V non-increasing alone gives "
        "boundedness of S (stability), not convergence of e. Convergence follows from the strict corrected "
        "(34) with mu_min(M0) > 0: V(t) <= V(0) exp(-2 kv mu_min(M0) t / mu_max); a margin eta > 0 gives "
        "a finite reaching time (finding 'Thm 1'); then e -> 0 through de = -gamma e + S.")


# ----------------------------------------------------------------------------------------------
# Theorem 1 and Section 5
# ----------------------------------------------------------------------------------------------
def _sliding_phase(gam) -> dict:
    """On S = 0: de = -gamma e, so e(t) = e(t_r) exp(-gamma (t - t_r)) (dsolve), and the 1 % time."""
    t, t_r, e_r, g_ = sp.symbols("t t_r e_r gamma", positive=True)
    ef = sp.Function("e")
    e_sol = sp.dsolve(sp.Eq(ef(t).diff(t), -g_ * ef(t)), ef(t), ics={ef(t_r): e_r}).rhs
    ok = sp.simplify(e_sol - e_r * sp.exp(-g_ * (t - t_r))) == 0
    t1 = sp.solve(sp.Eq(sp.exp(-g_ * t), sp.Rational(1, 100)), t)[0]
    return {"verified": ok, "one_percent_time_s": float(t1.subs(g_, gam))}


@REGISTRY.register("Thm 1", "The closed loop is stable and the tracking error and its derivative "
                   "converge to zero")
def theorem1(ctx: AuditSetup) -> Finding:
    rt = reaching_time_derivation()
    ctx.identities["Thm 1: reaching-time bound T_r = mu_max/(kv mu0) ln(1 + kv mu0 ||S(0)||/eta) "
                   "re-derived"] = rt["verified"]
    sy = rt["symbols"]
    Tr = float(rt["T_r"].subs({sy["kv"]: ctx.kv, sy["mu0"]: ctx.mu0, sy["mu_max"]: ctx.mumax,
                               sy["eta"]: ctx.eta, sy["S0"]: ctx.s0_norm}))
    sl = _sliding_phase(ctx.gam)
    ctx.identities["sliding: S = 0 => e(t) = e(t_r) exp(-gamma (t - t_r))"] = sl["verified"]
    gam, efold, s_rate = float(ctx.gam), float(1 / ctx.gam), ctx.kv * ctx.mu0 / ctx.mumax
    ctx.numbers["convergence"] = {
        "gamma": gam, "e_fold_time_s": efold, "one_percent_time_s": sl["one_percent_time_s"],
        "e_fraction_left_at_0.06s": float(sp.exp(-ctx.gam * sp.nsimplify(CLAIMED_CONVERGENCE_S))),
        "S_decay_rate_no_margin_per_s": s_rate, "V_decay_rate_no_margin_per_s": 2 * s_rate,
        "reaching_time_bound_s": Tr, "reaching_time_inputs": {"eta": ctx.eta, "S0_norm": ctx.s0_norm,
                                                              "mu_min_nominal": ctx.mu0, "mu_max": ctx.mumax},
        "reaching_time_formula": "T_r <= mu_max/(kv mu_min(M0)) * ln(1 + kv mu_min(M0) ||S(0)|| / eta)"}
    ok = rt["verified"] and sl["verified"] and ctx.main_residual == 0
    return Finding(
        "Thm 1", "conditional" if ok else "undetermined",
        "The closed loop is stable and the tracking error and its derivative converge to zero",
        corrected="Under u_ro = -k sign(S), kp = gamma kv, k_i >= sup_tube|rho_i| + eta_i, mu_min(M0) > 0: "
                  "S reaches 0 in T_r <= mu_max/(kv mu_min(M0)) ln(1 + kv mu_min(M0) ||S(0)||/min_i eta_i), "
                  "then e(t) = e(T_r) exp(-gamma (t - T_r)), gamma = kp/kv",
        detail="Re-derived: with k_i >= sup|rho_i| + eta (eta > 0), mu_min(M0) I <= M0, M <= mu_max I, the "
        "corrected (34) gives dV/dt <= -a V - b sqrt(V), a = 2 kv mu_min(M0)/mu_max, b = eta sqrt(2/mu_max); "
        "W = sqrt(V) obeys dW/dt <= -(a/2) W - b/2 whose comparison solution (dsolve) reaches 0 at "
        "T = (2/a) ln(1 + a W(0)/b); with W(0) <= sqrt(mu_max/2) ||S(0)|| this is the bound below "
        f"({'verified' if rt['verified'] else 'NOT verified'}). After reaching S = 0, de = -gamma e so "
        f"e(t) = e(t_r) exp(-gamma (t - t_r)) ({'dsolve verified' if sl['verified'] else 'NOT verified'}). "
        f"Numbers ({ctx.arm.name}, kp = {ctx.kp:g}, kv = {ctx.kv:g}): gamma = {gam:.6g} 1/s, e-folding "
        f"time {efold:.6g} s, 1 % time {sl['one_percent_time_s']:.6g} s; with mu_min(M0) = {ctx.mu0:.6g}, "
        f"mu_max = {ctx.mumax:.6g} kg m^2: ||S(t)|| <= sqrt(mu_max/mu_min) ||S(0)|| exp(-{s_rate:.4g} t) "
        f"without margin, and T_r <= {Tr:.4g} s for ||S(0)|| = {ctx.s0_norm:g} rad/s, eta = {ctx.eta:g} N m.")


@REGISTRY.register("Sec. 5", f"The tracking error of the proposed controller converges to zero in about "
                   f"{CLAIMED_CONVERGENCE_S} s")
def section5(ctx: AuditSetup) -> Finding:
    n, gam = ctx.n, ctx.gam
    t_claim = sp.nsimplify(CLAIMED_CONVERGENCE_S)
    left = sp.exp(-gam * t_claim)            # e(0.06)/e(0) on the sliding surface, exact
    far = arb_exceeds(left, sp.Rational(1, 100))   # more than 1 % left, proved in ball arithmetic
    frac = float(left)
    one_pct = float(sp.log(100) / gam)
    cex = {"S0": [0.0] * n, "e0": ctx.ones_except_first(1.0, 0.0), "t": CLAIMED_CONVERGENCE_S,
           "e_at_t": ctx.ones_except_first(_f(frac), 0.0), "residual": sp.sstr(left)} if far else None
    return Finding(
        "Sec. 5", "fails" if far else "undetermined",
        f"The tracking error of the proposed controller converges to zero in about {CLAIMED_CONVERGENCE_S} s",
        residual_expr=left, counterexample=cex, numeric=True,
        corrected=f"After sliding, |e(t)| = |e(t_r)| exp(-gamma (t - t_r)) with gamma = {float(gam):.6g} 1/s "
                  f"(1 % in {one_pct:.4g} s); with e(0) = de(0) = 0 and k_i >= sup|rho_i| the error stays 0",
        detail="Not implied by the (corrected) proof: once S = 0 the error obeys de = -gamma e exactly, so "
        f"the decay rate is gamma = kp/kv = {float(gam):.6g} 1/s (e-folding {float(1 / gam):.6g} s, 1 % "
        f"after {one_pct:.6g} s). Counterexample: start on the surface, S(0) = 0 with e(0) = 1 rad: at t = "
        f"{CLAIMED_CONVERGENCE_S} s, e = exp(-gamma * {CLAIMED_CONVERGENCE_S}) = {frac:.4f} rad "
        f"({100 * frac:.1f} % left; > 1 % proved in arb ball arithmetic). With the paper's zero initial "
        "error e(0) = de(0) = 0, S(0) = 0 and V(0) = 0, so V non-increasing keeps S = 0 and then e(t) = "
        "e(0) exp(-gamma t) = 0 for all t: there is no transient to converge from in the ideal closed "
        "loop; a ~0.06 s transient can only come from what the proof does not cover (k below sup|rho|, "
        "discretisation/chattering, or a nonzero initial error, for which the rate is gamma).")


def _eq37_counterexample(ctx: AuditSetup, quad, x):
    """First simple state where S^T (dM/dt - 2 C_printed) S is proved nonzero (exact)."""
    sd = ctx.sd
    for q2 in (sp.pi / 2, sp.pi / 3):
        for dqv in ((0, 1), (1, 0), (1, 1)):
            for xv in ((1, 0), (0, 1), (1, 1)):
                point = {**ctx.theta, sd.q[1]: q2, sd.dq[0]: dqv[0], sd.dq[1]: dqv[1],
                         x[0]: xv[0], x[1]: xv[1]}
                cex = _counterexample(quad, point, {"q": [0.0, float(q2)], "dq": list(map(float, dqv)),
                                                    "S": list(map(float, xv))})
                if cex is not None:
                    cex["S^T (dM/dt - 2C) S"] = _f(recheck(quad, point))
                    return cex
    return None


@REGISTRY.register("37", "C(q, dq) = [[-2 b dq2, -z dq2], [b dq1, 0]], b = 2 m2 l1 l2 sin q2, "
                   "z = m1 l1 l2 sin q2", applies=lambda ctx: ctx.n == 2)
def eq37(ctx: AuditSetup) -> Finding:
    sd = ctx.sd
    Mp, Cp = printed_coriolis_matrix(sd)
    point = {sd.sym("lc1"): sd.sym("l1"), sd.sym("lc2"): sd.sym("l2"), sd.sym("I1"): 0, sd.sym("I2"): 0}
    trig = lambda y: sp.expand(sp.expand_trig(y))  # noqa: E731
    M_match = is_zero((sd.M.subs(point) - Mp).applyfunc(trig))
    ctx.identities["eq37: printed M == derived M with lc = l, I = 0"] = M_match
    Mdot_p = sp.Matrix(2, 2, lambda i, j: sum(sp.diff(Mp[i, j], sd.q[m]) * sd.dq[m] for m in range(2)))
    x = sp.Matrix(sp.symbols("S1:3", real=True))
    quad = sp.expand((x.T * (Mdot_p - 2 * Cp) * x)[0, 0])
    cex = _eq37_counterexample(ctx, quad, x)
    dq = sp.Matrix(sd.dq)
    Cdq_diff = (Cp * dq - sd.C.subs(point) * dq).applyfunc(trig)
    vec_same = is_zero(Cdq_diff)
    h = sd.sym("m2") * sd.sym("l1") * sd.sym("l2") * sp.sin(sd.q[1])
    Cfix = sp.Matrix([[-2 * h * sd.dq[1], -h * sd.dq[1]], [h * sd.dq[0], 0]])
    fix_vec = is_zero((Cfix * dq - sd.C.subs(point) * dq).applyfunc(trig))
    quad_fix = sp.factor(sp.expand((x.T * (Mdot_p - 2 * Cfix) * x)[0, 0]))
    diff_text = "0" if vec_same else f"{sp.factor(Cdq_diff[0])}, {sp.factor(Cdq_diff[1])}"
    return Finding(
        "37", "holds" if quad == 0 else ("fails" if cex else "undetermined"),
        "C(q, dq) = [[-2 b dq2, -z dq2], [b dq1, 0]], b = 2 m2 l1 l2 sin q2, z = m1 l1 l2 sin q2",
        residual_expr=sp.factor(quad), counterexample=cex,
        corrected="C = h [[-dq2, -(dq1 + dq2)], [dq1, 0]], h = m2 l1 l2 sin q2 (Christoffel, lc = l), "
                  "for which dM/dt - 2C is skew-symmetric",
        detail="The printed M of (37) equals the derived M with lc = l, I = 0 "
        f"({'verified' if M_match else 'NOT verified'}). With the printed C, S^T (dM/dt - 2C) S (the "
        "residual, computed) is not identically zero, so step (20) fails for it; the counterexample on "
        f"{ctx.arm.name} is re-checked exactly. The printed Coriolis vector C dq also "
        f"{'equals' if vec_same else 'differs from'} the Christoffel one (difference {diff_text}). Even "
        "with b = z = m2 l1 l2 sin q2 (the printed structure made to give the right C dq: "
        f"{'verified' if fix_vec else 'NOT verified'}) S^T (dM/dt - 2C) S = {quad_fix} != 0: eq. (20) "
        "needs the Christoffel factorisation, not just the right Coriolis vector. Consistent with "
        "reports/model-audit.md (same S^T N S and counterexample). The proof must use the Christoffel C.")


# ----------------------------------------------------------------------------------------------
# Entry point
# ----------------------------------------------------------------------------------------------
def _resolve_model(model) -> SymbolicDynamics:
    if isinstance(model, SymbolicDynamics):
        return model
    if isinstance(model, bool) or not isinstance(model, (int, np.integer)):
        raise InputError("n", "an integer number of links >= 2 or a SymbolicDynamics", model)
    if int(model) < 2:
        raise InputError("n", "an integer number of links >= 2", model,
                         "the audit's counterexamples need at least two joints")
    return derive_dynamics(int(model))


def audit_proof(model=2, *, manipulator=None, kp: float = 5.0, kv: float = 3.0, k: float = 15.0,
                mu_min: float | None = None, mu_max: float | None = None, eta: float = 1.0,
                s0_norm: float = 1.0) -> ProofAuditResult:
    """Re-derive Theorem 1 symbolically and audit the printed proof equation by equation.

    Parameters
    ----------
    model : int or SymbolicDynamics
        Number of links (>= 2) or a derived model (:func:`rctc.model.derive_dynamics`).
    manipulator : Manipulator, optional
        Arm of the numeric counterexamples and numbers (default: the paper arm for ``n = 2``, a
        unit chain ``m_i = 1 kg, l_i = 1 m`` otherwise).
    kp, kv, k : float
        Gains (default: the paper's, Section 5: kp = 5, kv = 3, k = 15).
    mu_min, mu_max : float, optional
        ``mu_min I <= M0(q)`` and ``M(q, theta) <= mu_max I`` [kg m²] for the convergence numbers;
        default: the certified nominal bounds of :func:`rctc.lmi.inertia_bounds`.
    eta : float
        Gain margin ``k_i - sup|rho_i|`` [N m] of the example reaching time.
    s0_norm : float
        ``||S(0)||`` [rad/s] of the example reaching time.

    Returns
    -------
    ProofAuditResult
        One finding per registered equation of :data:`REGISTRY` (eq. 37 only for ``n = 2``).
    """
    t_start = time.perf_counter()
    sd = _resolve_model(model)
    for name, val in (("kp", kp), ("kv", kv), ("k", k), ("eta", eta), ("s0_norm", s0_norm)):
        if not (isinstance(val, (int, float, np.floating)) and math.isfinite(val) and val > 0):
            raise InputError(name, "a positive finite number", val)
    if manipulator is None:
        manipulator = paper_arm() if sd.n == 2 else planar_arm([1.0] * sd.n, [1.0] * sd.n,
                                                                name=f"unit_chain_{sd.n}")
    if manipulator.n != sd.n:
        raise InputError("manipulator", f"a manipulator with {sd.n} links", manipulator.n)
    ctx = AuditSetup(sd, manipulator, kp=kp, kv=kv, k=k, eta=eta, s0_norm=s0_norm, mu_min=mu_min,
                     mu_max=mu_max)
    findings, timings = REGISTRY.run(ctx)
    timings["total_s"] = time.perf_counter() - t_start
    return ProofAuditResult(TITLE, sd.n, findings, ctx.numbers, ctx.identities, timings["total_s"], timings)


def report_preamble(command: str) -> list:
    """Opening lines of ``reports/proof-audit.md`` (after the title)."""
    return [f"Generated by `{command}` from `rctc.papers.ahmed_robust_ctc.findings.audit_proof` (one "
            "registered check per equation, `rctc.audit.FindingRegistry`) — every verdict is the result "
            "of a SymPy computation run by that command (the tests re-run them); *numeric* verdicts use "
            "exact rationals, arb balls or certified inertia bounds. Paper: Ahmed, Mary, Jasim, *Robust "
            "Computed Torque Control for Uncertain Robotic Manipulators*, eqs. 8–37.", "",
            "Conventions: `e = q - q_d` (9), `S = gamma e + de` (14), `dq_r = dq_d + gamma (q_d - q)` "
            "(15); plant eq. (1) **with** `tau_d`; matrix identities derived with generic n×n symbols; "
            "`dM/dt - 2C` skew proved on the derived model. A status judges the printed statement as a "
            "claim about the closed loop (`undetermined`: the computation could not decide); the *step* "
            "column says whether it follows from the previous line; a residual is printed from its SymPy "
            "expression and a counterexample is substituted back and re-checked exactly.", ""]
