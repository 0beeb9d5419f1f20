"""Symbolic re-derivation and audit of the paper's Lyapunov proof (Theorem 1, eqs. 8–35).

Every verdict below is the outcome of a SymPy computation made when :func:`audit_proof` runs:
an identity is *holds* when ``expand(printed - derived) == 0``, *fails* when the residual is a
nonzero expression (the residual and, where useful, a concrete counterexample state are
reported), *conditional* when it holds only under a named hypothesis (the hypothesis and the
computation that shows it is needed are reported).

Conventions (DESIGN.md, paper eqs. 9, 14, 15): ``e = q - q_d``, ``S = gamma e + de``,
``dq_r = dq_d + gamma (q_d - q)``; the plant is eq. (1) *with* the disturbance ``tau_d``::

    M(q) ddq + C(q, dq) dq + F(dq) + G(q) + tau_d = tau

and the control law is eqs. (11)–(13), ``tau = u_CTC + u_ro``.  The matrix identities are derived
with generic ``n x n`` symbols (``M``, ``dM/dt``, ``C``, ``M0``, ``C0``, vectors ``F, G, F0, G0,
tau_d``), so nothing depends on ``n = 2``; the only property of the manipulator the proof uses,
``dM/dt = C + C^T`` (``dM/dt - 2C`` skew-symmetric), is proved on the derived model
(:func:`rctc.model.derive_dynamics`) for the same ``n``.

Units: SI (rad, rad/s, N m, kg, m, s).

References
----------
Ahmed, Mary, Jasim, "Robust Computed Torque Control for Uncertain Robotic Manipulators",
Section 3 (eqs. 7–10), Section 4 (eqs. 11–35), Section 5 (eq. 37, the ~0.06 s claim).
Slotine & Li, *Applied Nonlinear Control*, Sections 7.1 (reaching condition) and 9.1 (skew
symmetry of ``dM/dt - 2C``).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sympy as sp

from rctc.errors import InputError
from rctc.papers.ahmed_robust_ctc.eq37 import printed_eq37

__all__ = [
    "Finding", "ProofAuditResult", "ProofWorkspace", "audit_proof", "christoffel_skew",
    "printed_coriolis_matrix", "inertia_extrema", "reaching_time_bound", "format_table",
    "render_markdown", "add_audit_arguments", "run_audit", "STATUSES",
]

STATUSES = ("holds", "fails", "conditional")

# Paper gains (Section 5): kv = 3, kp = 5, k = 15  ->  gamma = kp/kv = 5/3 (eq. 30).
_PAPER_GAINS = {"kp": 5.0, "kv": 3.0, "k": 15.0}
# The ~0.06 s convergence claimed in Section 5 for the proposed controller.
_CLAIMED_CONVERGENCE_S = 0.06


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Finding:
    """Verdict on one printed equation (or step) of the paper.

    Attributes
    ----------
    equation : str
        The paper's equation number, e.g. ``"13"``, ``"34 (k > rho)"``, ``"Sec. 5"``.
    status : str
        ``"holds"``, ``"fails"`` or ``"conditional"``.  It judges the printed statement as a claim
        about the closed loop (plant eq. 1 with ``tau_d``, law eqs. 11–13 as printed).
    statement : str
        What the paper prints (in the code's notation).
    detail : str
        The computation behind the verdict, and the hypothesis for ``conditional``.
    corrected : str or None
        The statement the derivation supports, where the printed one fails or needs a condition.
    residual : str or None
        ``printed - derived`` (verified symbolically), for a failing identity.
    counterexample : dict or None
        A concrete state that violates the printed statement (JSON-serialisable numbers).
    step : str or None
        Whether the step from the previous printed line is valid on its own (an error can be
        inherited from an earlier step while the step itself is algebraically right).
    residual_expr : sympy.Expr or None
        The residual as a SymPy expression (not serialised); nonzero for a failing identity.
    """

    equation: str
    status: str
    statement: str
    detail: str
    corrected: str | None = None
    residual: str | None = None
    counterexample: dict | None = None
    step: str | None = None
    residual_expr: object = field(default=None, repr=False)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"Finding.status must be one of {STATUSES}; got {self.status!r}")

    def to_dict(self) -> dict:
        out = {"equation": self.equation, "status": self.status, "statement": self.statement,
               "detail": self.detail, "corrected": self.corrected}
        if self.residual is not None:
            out["residual"] = self.residual
        if self.counterexample is not None:
            out["counterexample"] = self.counterexample
        if self.step is not None:
            out["step"] = self.step
        return out


@dataclass(frozen=True, eq=False)
class ProofAuditResult:
    """Outcome of :func:`audit_proof`.

    Attributes
    ----------
    n : int
        Number of links of the audited model.
    findings : list of Finding
        In the order of the paper's equations.
    numbers : dict
        Numbers the corrected argument gives (decay rate, reaching-time bound, inertia bounds...).
    identities : dict
        Name -> bool for each identity the *corrected* proof rests on (all must be True).
    seconds : float
        Wall time of the audit [s].
    timings : dict
        Wall times of the parts [s] (not part of :meth:`to_dict`, which is deterministic).
    """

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
        """The finding for ``equation`` (exact string, e.g. ``"33"``)."""
        for f in self.findings:
            if f.equation == equation:
                return f
        raise KeyError(equation)

    def to_dict(self) -> dict:
        return {"findings": [f.to_dict() for f in self.findings], "n": self.n,
                "numbers": _jsonable(self.numbers), "identities": dict(self.identities),
                "corrected_proof_verified": self.corrected_proof_verified}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float, sp.Float)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, sp.Basic):
        return float(x) if x.is_number and x.is_real else str(x)
    return x


def _z(expr) -> bool:
    """Exact zero test of a polynomial expression or matrix (after expansion)."""
    if isinstance(expr, sp.MatrixBase):
        return all(sp.expand(x) == 0 for x in expr)
    return sp.expand(expr) == 0


def _f(x, digits: int = 6) -> float:
    return float(f"{float(x):.{digits}g}")


# ----------------------------------------------------------------------------------------------
# The symbolic workspace of the proof (generic n)
# ----------------------------------------------------------------------------------------------
class ProofWorkspace:
    """Generic symbols and expressions of the proof for ``n`` joints.

    All model quantities are generic symbols evaluated at the current state: ``M`` (symmetric),
    ``Mdot`` (symmetric, its time derivative), ``C``, the nominal ``M0`` (symmetric), ``C0``,
    vectors ``F, G, F0, G0``, the disturbance ``tau_d``, an applied torque ``tau``, the actual
    acceleration ``ddq``, the desired ``q_d, dq_d, ddq_d``, gains ``gamma, kp, kv`` and per-joint
    ``k_i``, and ``sigma_i`` standing for ``sign(S_i)`` (so ``sigma_i S_i = |S_i|``).

    Parameters
    ----------
    n : int
        Number of joints (>= 1).
    q, dq : sequence of Symbol, optional
        Joint symbols to use (default: those of :func:`rctc.model.derive_dynamics`-style names).
    """

    def __init__(self, n: int, q=None, dq=None):
        self.n = n
        self._cache: dict = {}
        rng = range(1, n + 1)
        vec = lambda name: sp.Matrix([sp.Symbol(f"{name}{i}", real=True) for i in rng])  # noqa: E731
        self.q = sp.Matrix(q) if q is not None else vec("q")
        self.dq = sp.Matrix(dq) if dq is not None else vec("dq")
        self.ddq = vec("ddq")
        self.qd, self.dqd, self.ddqd = vec("q_d"), vec("dq_d"), vec("ddq_d")
        self.tau_d, self.tau = vec("tau_d"), vec("tau")
        self.F, self.G, self.F0, self.G0 = vec("F"), vec("G"), vec("F0_"), vec("G0_")
        self.sigma = vec("sigma")
        self.k = sp.Matrix([sp.Symbol(f"k{i}", positive=True) for i in rng])
        self.gamma, self.kp, self.kv = sp.symbols("gamma k_p k_v", positive=True)
        self.s = sp.Symbol("s_ro", real=True)  # sign of the robust term: u_ro = s * k sign(S)

        def sym_mat(name):
            return sp.Matrix(n, n, lambda i, j: sp.Symbol(f"{name}_{min(i, j) + 1}{max(i, j) + 1}",
                                                          real=True))

        def gen_mat(name):
            return sp.Matrix(n, n, lambda i, j: sp.Symbol(f"{name}_{i + 1}{j + 1}", real=True))

        self.M, self.Mdot, self.M0 = sym_mat("M"), sym_mat("Mdot"), sym_mat("M0")
        self.C, self.C0 = gen_mat("C"), gen_mat("C0")

        # time-derivative map (total derivative along the motion)
        self._D = {}
        for i in range(n):
            self._D[self.q[i]] = self.dq[i]
            self._D[self.dq[i]] = self.ddq[i]
            self._D[self.qd[i]] = self.dqd[i]
            self._D[self.dqd[i]] = self.ddqd[i]
            for j in range(n):
                self._D[self.M[i, j]] = self.Mdot[i, j]

        # paper eqs. 9, 14, 15
        self.e = self.q - self.qd
        self.de = self.dq - self.dqd
        self.dde = self.ddq - self.ddqd
        self.S = self.gamma * self.e + self.de
        self.dq_r = self.dqd + self.gamma * (self.qd - self.q)
        self.ddq_r = self.ddt(self.dq_r)
        self.dS = self.ddt(self.S)
        self.V = (self.S.T * self.M * self.S)[0, 0] / 2                   # eq. 18
        self.christoffel = {self.Mdot[i, j]: self.C[i, j] + self.C[j, i]
                            for i in range(n) for j in range(n)}          # dM/dt = C + C^T
        self.eq30 = {self.kp: self.gamma * self.kv}
        # eq. 12 and eq. 13 (with the sign s of the robust term as a symbol)
        self.u_ctc = self.M0 * (self.ddqd - self.kp * self.e - self.kv * self.de) \
            + self.C0 * self.dq + self.F0 + self.G0
        self.k_sign_S = sp.Matrix([self.k[i] * self.sigma[i] for i in range(n)])
        # eq. 26 as printed and the complete mismatch (with tau_d)
        self.X = self.M * self.ddq_r + self.C * self.dq_r + self.F + self.G
        self.rho_printed = self.X - self.M0 * self.ddqd - self.C0 * self.dq - self.F0 - self.G0
        self.rho = self.rho_printed + self.tau_d

    # -- operators ------------------------------------------------------------------------------
    def ddt(self, expr):
        """Total time derivative (q' = dq, dq' = ddq, q_d' = dq_d, dq_d' = ddq_d, M' = Mdot)."""
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(self.ddt)
        return sp.expand(sum((sp.diff(expr, x) * dx for x, dx in self._D.items()), sp.Integer(0)))

    def dot(self, a, b):
        return (a.T * b)[0, 0]

    def u_ro(self, s=None):
        """Robust term ``s * k sign(S)``: printed eq. 13 is ``s = +1``, the corrected law ``s = -1``."""
        return (self.s if s is None else s) * self.k_sign_S

    def law(self, s=None):
        """``tau = u_CTC + u_ro`` (eq. 11)."""
        return self.u_ctc + self.u_ro(s)

    def plant_tau(self):
        """``tau`` from the plant eq. (1), with the disturbance."""
        return self.M * self.ddq + self.C * self.dq + self.F + self.G + self.tau_d

    def closed_loop(self, s=None) -> dict:
        """Substitution that imposes the closed loop: ``tau = law`` and eq. (1) solved for ``tau_d``."""
        law = self.law(s)
        td = law - self.M * self.ddq - self.C * self.dq - self.F - self.G
        sub = {self.tau_d[i]: td[i] for i in range(self.n)}
        sub.update({self.tau[i]: law[i] for i in range(self.n)})
        return sub

    def vdot(self):
        """``dV/dt`` of ``V = S^T M S / 2`` with the Christoffel property, in terms of ``ddq``."""
        if "vdot" not in self._cache:
            self._cache["vdot"] = sp.expand(self.ddt(self.V).subs(self.christoffel))
        return self._cache["vdot"]

    def vdot_closed_loop(self, s=None):
        """``dV/dt`` along the closed loop as an expression free of ``ddq`` (``M ddq`` from eq. 1)."""
        key = ("vcl", s)
        if key not in self._cache:
            Mddq = self.law(s) - self.C * self.dq - self.F - self.G - self.tau_d
            self._cache[key] = sp.expand(self.dot(self.S, Mddq - self.M * self.ddq_r + self.C * self.S))
        return self._cache[key]

    def vdot_corrected(self):
        """The corrected eq. (31): ``-kv S^T M0 S - sum_i k_i sign(S_i) S_i - S^T rho`` (rho with tau_d)."""
        return sp.expand(-self.kv * self.dot(self.S, self.M0 * self.S)
                         - self.dot(self.S, self.k_sign_S) - self.dot(self.S, self.rho))

    def reduce(self, expr, s=None, *, eq30=False):
        """Impose the closed loop (and eq. 30 if asked) and expand."""
        out = sp.sympify(expr).subs(self.closed_loop(s))
        if eq30:
            out = out.subs(self.eq30)
        return out.applyfunc(sp.expand) if isinstance(out, sp.MatrixBase) else sp.expand(out)

    def state(self, S=None, e=None) -> dict:
        """A substitution giving ``S`` (via ``de = S - gamma e``) and ``e`` at ``q_d = 0``."""
        n = self.n
        S = [0] * n if S is None else list(S)
        e = [0] * n if e is None else list(e)
        sub = {}
        for i in range(n):
            sub[self.qd[i]] = 0
            sub[self.q[i]] = e[i]
            sub[self.dqd[i]] = 0
            sub[self.dq[i]] = S[i] - self.gamma * e[i]
        return sub


# ----------------------------------------------------------------------------------------------
# Model-specific computations
# ----------------------------------------------------------------------------------------------
def _trig_zero(expr) -> bool:
    """Exact zero test for polynomials in sin/cos of joint-angle sums."""
    x = sp.expand(expr)
    if x == 0:
        return True
    x = sp.expand(sp.expand_trig(x))
    if x == 0:
        return True
    # reduce modulo sin^2 + cos^2 = 1
    trig = sorted(x.atoms(sp.sin, sp.cos), key=str)
    args = sorted({t.args[0] for t in trig}, key=str)
    cs = {a: (sp.Dummy("c"), sp.Dummy("s")) for a in args}
    y = x.subs({sp.cos(a): c for a, (c, _) in cs.items()}).subs({sp.sin(a): s for a, (_, s) in cs.items()})
    for c, s in cs.values():
        y = sp.expand(y).subs(s ** 2, 1 - c ** 2)
        y = sp.rem(sp.Poly(sp.expand(y), s), sp.Poly(s ** 2 + c ** 2 - 1, s)).as_expr() if y.has(s) else y
    return sp.expand(y) == 0


def christoffel_skew(sd) -> dict:
    """Prove ``dM/dt - 2C`` skew-symmetric for the model's Christoffel ``C`` (any ``n``).

    Returns a dict with ``skew`` (bool: ``N + N^T == 0`` exactly, ``N = dM/dt - 2C``),
    ``quadratic_form_zero`` (bool: ``x^T N x == 0`` for generic ``x``) and ``seconds``.
    """
    t0 = time.perf_counter()
    n = sd.n
    Mdot = sd.Mdot()
    N = Mdot - 2 * sd.C
    skew = all(_trig_zero(N[i, j] + N[j, i]) for i in range(n) for j in range(i, n))
    x = sp.Matrix(sp.symbols(f"x1:{n + 1}", real=True))
    quad = _trig_zero((x.T * N * x)[0, 0])
    return {"skew": skew, "quadratic_form_zero": quad, "seconds": time.perf_counter() - t0}


def printed_coriolis_matrix(sd) -> tuple[sp.Matrix, sp.Matrix]:
    """The paper's eq. (37) for ``n = 2``: printed ``M`` (A11, A12, A22) and printed ``C`` matrix
    (``C = [[-2 b dq2, -z dq2], [b dq1, 0]]``, ``b = 2 m2 l1 l2 sin q2``, ``z = m1 l1 l2 sin q2``),
    from the one transcription :func:`rctc.papers.ahmed_robust_ctc.eq37.printed_eq37`."""
    pr = printed_eq37(sd)
    return pr["M"], pr["C"]


def _numeric_theta(sd, manipulator) -> dict:
    """Parameter substitution (exact rationals) for the arm used in numeric counterexamples."""
    vals = np.asarray(manipulator.theta, dtype=float)
    return {s: sp.nsimplify(float(v), rational=True) for s, v in zip(sd.theta, vals)}


def inertia_extrema(sd, manipulator) -> dict:
    """Extreme eigenvalues of ``M(q)`` over all ``q`` for fixed parameters.

    For ``n = 2`` exactly (``M`` depends on ``c = cos q2`` only): the extrema of the eigenvalues
    over ``c in [-1, 1]`` are at the end points or where ``dp/dc = 0`` on ``p(lambda, c) = 0``
    (``p`` the characteristic polynomial); these candidates are solved exactly.  For ``n >= 3`` the
    eigenvalues are sampled on a grid of ``(q2..qn)`` (``M`` does not depend on ``q1``) and the
    result is labelled ``"sampled"`` (use :func:`rctc.lmi.inertia_bounds` for certified bounds).

    Returns
    -------
    dict with ``mu_min``, ``mu_max`` [kg m²], ``q_min``, ``q_max`` (the joint angles where they are
    attained) and ``method`` (``"exact"`` or ``"sampled"``).
    """
    th = _numeric_theta(sd, manipulator)
    M = sd.M.subs(th)
    n = sd.n
    if n == 2:
        c, lam = sp.symbols("c lambda", real=True)
        Mc = M.subs(sp.cos(sd.q[1]), c)
        if Mc.free_symbols - {c}:
            raise RuntimeError("inertia_extrema: M depends on more than cos(q2)")
        p = sp.expand((lam * sp.eye(2) - Mc).det())
        cands = {sp.Integer(1), sp.Integer(-1)}
        sols = sp.solve([p, sp.diff(p, c)], [lam, c], dict=True)
        for sol in sols:
            if sol[c].is_real and -1 <= float(sol[c]) <= 1:
                cands.add(sol[c])
        ev = []
        for cv in cands:
            for r in sp.Poly(p.subs(c, cv), lam).nroots(n=30):
                ev.append((float(sp.re(r)), float(cv)))
        lo = min(ev)
        hi = max(ev)
        return {"mu_min": lo[0], "mu_max": hi[0], "q_min": [0.0, math.acos(max(-1, min(1, lo[1])))],
                "q_max": [0.0, math.acos(max(-1, min(1, hi[1])))], "method": "exact"}
    pts = 61 if n == 3 else 13
    grid = np.linspace(-np.pi, np.pi, pts)
    mesh = np.stack(np.meshgrid(*([grid] * (n - 1)), indexing="ij"), axis=-1).reshape(-1, n - 1)
    qs = np.concatenate([np.zeros((mesh.shape[0], 1)), mesh], axis=1)
    w = np.linalg.eigvalsh(manipulator.M(qs))
    i_lo, i_hi = int(np.argmin(w[:, 0])), int(np.argmax(w[:, -1]))
    return {"mu_min": float(w[i_lo, 0]), "mu_max": float(w[i_hi, -1]), "q_min": qs[i_lo].tolist(),
            "q_max": qs[i_hi].tolist(), "method": "sampled"}


def reaching_time_bound():
    """Derive the finite reaching-time bound symbolically.

    With ``V = S^T M S / 2``, ``mu_min I <= M <= mu_max I``, ``M0 >= mu0 I`` and gains
    ``k_i >= sup|rho_i| + eta`` the corrected eq. (34) gives
    ``dV/dt <= -kv mu0 ||S||^2 - eta ||S||_2 <= -a V - b sqrt(V)`` with ``a = 2 kv mu0 / mu_max``,
    ``b = eta sqrt(2 / mu_max)``.  For ``W = sqrt(V)``: ``dW/dt <= -(a/2) W - b/2``; the comparison
    solution reaches 0 at ``T = (2/a) ln(1 + a W0 / b)``; with ``W0 <= sqrt(mu_max/2) ||S(0)||``::

        T_r <= mu_max / (kv mu0) * ln(1 + kv mu0 ||S(0)|| / eta)

    Returns
    -------
    dict of SymPy objects: ``T_r`` (closed form), ``W`` (comparison solution), ``verified`` (bool:
    the ODE solution and its zero crossing were recomputed and equal the closed form).
    """
    t, a, b, W0, T = sp.symbols("t a b W0 T", positive=True)
    kv, mu0, mumax, eta, S0 = sp.symbols("k_v mu0 mu_max eta S0", positive=True)
    Wf = sp.Function("W")
    sol = sp.dsolve(sp.Eq(Wf(t).diff(t), -a / 2 * Wf(t) - b / 2), Wf(t), ics={Wf(0): W0}).rhs
    Tsol = sp.solve(sp.Eq(sol.subs(t, T), 0), T)
    Tsol = [x for x in Tsol if x.is_real is not False]
    T_ab = sp.simplify(Tsol[0])
    subs = {a: 2 * kv * mu0 / mumax, b: eta * sp.sqrt(2 / mumax), W0: sp.sqrt(mumax / 2) * S0}
    T_r = sp.simplify(T_ab.subs(subs))
    closed = mumax / (kv * mu0) * sp.log(1 + kv * mu0 * S0 / eta)
    ok_ode = sp.simplify(sol.diff(t) - (-a / 2 * sol - b / 2)) == 0 and sp.simplify(sol.subs(t, 0) - W0) == 0
    ok = ok_ode and sp.simplify(sp.expand_log(T_r - closed, force=True)) == 0
    return {"T_r": closed, "T_ab": T_ab, "W": sol, "verified": bool(ok),
            "symbols": {"kv": kv, "mu0": mu0, "mu_max": mumax, "eta": eta, "S0": S0}}


# ----------------------------------------------------------------------------------------------
# The audit
# ----------------------------------------------------------------------------------------------
def _resolve_model(model):
    from rctc.model.planar import SymbolicDynamics, derive_dynamics

    if isinstance(model, SymbolicDynamics):
        return model
    if isinstance(model, bool) or not isinstance(model, (int, np.integer)):
        raise InputError("n", "an integer number of links >= 2 or a SymbolicDynamics", model)
    if int(model) < 2:
        raise InputError("n", "an integer number of links >= 2", model,
                         "the audit's counterexamples need at least two joints")
    return derive_dynamics(int(model))


def _default_manipulator(n: int):
    from rctc.model.planar import paper_arm, planar_arm

    if n == 2:
        return paper_arm()
    return planar_arm([1.0] * n, [1.0] * n, name=f"unit_chain_{n}")


def audit_proof(model=2, *, manipulator=None, kp: float = 5.0, kv: float = 3.0, k: float = 15.0,
                mu_min: float | None = None, mu_max: float | None = None, eta: float = 1.0,
                s0_norm: float = 1.0) -> ProofAuditResult:
    """Re-derive Theorem 1 symbolically and audit the printed proof equation by equation.

    Parameters
    ----------
    model : int or SymbolicDynamics
        Number of links (>= 2) or a derived model (:func:`rctc.model.derive_dynamics`).
    manipulator : Manipulator, optional
        Arm used for the numeric counterexamples and the numbers (default: the paper arm for
        ``n = 2``, a unit chain ``m_i = 1 kg, l_i = 1 m`` otherwise).
    kp, kv, k : float
        Gains for the numbers (default: the paper's, Section 5: kp = 5, kv = 3, k = 15).
    mu_min, mu_max : float, optional
        ``mu_min I <= M0(q)`` (nominal) and ``M(q, theta) <= mu_max I`` (over the box) [kg m²];
        default: the extreme eigenvalues of the manipulator's own ``M`` over ``q``
        (:func:`inertia_extrema`).  Pass the certified values of :func:`rctc.lmi.inertia_bounds`
        for a box.
    eta : float
        Gain margin ``k_i - sup|rho_i|`` [N m] used for the example reaching time.
    s0_norm : float
        ``||S(0)||`` [rad/s] used for the example reaching time.

    Returns
    -------
    ProofAuditResult

    References
    ----------
    Paper eqs. (8)–(35) and Section 5.
    """
    t_start = time.perf_counter()
    sd = _resolve_model(model)
    n = sd.n
    for name, val in (("kp", kp), ("kv", kv), ("k", k), ("eta", eta), ("s0_norm", s0_norm)):
        if not (isinstance(val, (int, float, np.floating)) and math.isfinite(val) and val > 0):
            raise InputError(name, "a positive finite number", val)
    if manipulator is None:
        manipulator = _default_manipulator(n)
    if manipulator.n != n:
        raise InputError("manipulator", f"a manipulator with {n} links", manipulator.n)

    W = ProofWorkspace(n, sd.q, sd.dq)
    F: list[Finding] = []
    ids: dict[str, bool] = {}
    nums: dict = {"gains": {"kp": kp, "kv": kv, "k": k, "gamma": kp / kv}}
    S, e, de = W.S, W.e, W.de
    dot = W.dot
    gam = sp.nsimplify(kp) / sp.nsimplify(kv)
    kp_, kv_ = sp.nsimplify(kp), sp.nsimplify(kv)

    # numeric nominal inertia at q = 0 (exact rationals) for counterexamples
    th = _numeric_theta(sd, manipulator)
    M0_at0 = sd.M.subs(th).subs({qi: 0 for qi in sd.q})
    M0_np = np.array(M0_at0.evalf(), dtype=float)
    w0, V0 = np.linalg.eigh(M0_np)
    ext = inertia_extrema(sd, manipulator)
    mu0 = float(mu_min) if mu_min is not None else ext["mu_min"]
    mumax = float(mu_max) if mu_max is not None else ext["mu_max"]
    nums["inertia"] = {"mu_min_nominal": mu0, "mu_max": mumax,
                       "source": "given" if mu_min is not None or mu_max is not None
                       else f"{ext['method']} eigenvalue extrema of M(q) of {manipulator.name}",
                       "q_at_mu_min": ext["q_min"], "q_at_mu_max": ext["q_max"]}

    # ---- eq. (10): closed loop of standard CTC on the nominal plant (7) ------------------------
    plant7 = W.M0 * W.ddq + W.C0 * W.dq + W.F0 + W.G0
    r10 = (plant7 - W.u_ctc).applyfunc(sp.expand)
    derived_ok = _z(r10 - W.M0 * (W.dde + W.kv * W.de + W.kp * W.e))
    ids["eq10: M0 ddq + C0 dq + F0 + G0 - tau_CTC == M0 (dde + kv de + kp e)"] = derived_ok
    printed10 = W.ddqd + W.kp * W.de + W.kv * W.de
    on_solution = printed10.subs({W.ddq[i]: (W.ddqd - W.kv * W.de - W.kp * W.e)[i] for i in range(n)})
    # counterexample: perfect tracking e = de = 0 (a solution of the derived equation) at t = 1/4 on
    # the paper's q_d = sin(2 pi t): ddq_d = -4 pi^2
    cex10 = on_solution.subs({W.q[i]: W.qd[i] for i in range(n)}).subs(
        {W.dq[i]: W.dqd[i] for i in range(n)}).subs({W.ddqd[i]: -4 * sp.pi ** 2 for i in range(n)})
    cex10 = cex10.subs({W.kp: kp_, W.kv: kv_})
    s_ = sp.Symbol("s")
    roots = sp.Poly(s_ ** 2 + kv_ * s_ + kp_, s_).all_roots()
    lhp = all(sp.re(r) < 0 for r in roots)
    ids["eq10: roots of s^2 + kv s + kp in the open left half plane"] = bool(lhp)
    nums["ctc_characteristic_roots"] = [[float(sp.re(r)), float(sp.im(r))] for r in roots]
    fails10 = not _z(on_solution)
    F.append(Finding(
        "10", "fails" if fails10 else "holds",
        "ddq_d + kp de + kv de = 0 (closed loop of CTC (8) on the nominal plant (7))",
        "Substituting (8) into (7) gives exactly M0(q) (dde + kv de + kp e) = 0 (verified: residual 0), so "
        "with M0 invertible dde + kv de + kp e = 0. The printed equation has ddq_d instead of dde and de in "
        "place of e: on every solution of the derived equation it leaves ddq_d + (kp + kv) de. "
        f"Counterexample: perfect tracking e = de = 0 (a solution) at t = 1/4 s of q_d = sin 2 pi t gives "
        f"printed LHS = {[str(x) for x in cex10]} != 0. The derived characteristic polynomial "
        f"s^2 + {kv:g} s + {kp:g} has roots {[str(sp.nsimplify(r)) for r in roots]} "
        f"({'in' if lhp else 'NOT in'} the open left half plane), so the paper's conclusion holds for the "
        "corrected equation.",
        corrected="dde + kv de + kp e = 0, i.e. M0(q)(dde + kv de + kp e) = 0 with M0 invertible",
        residual="printed LHS on solutions of the derived equation = ddq_d + (kp + kv) de",
        counterexample={"e": [0.0] * n, "de": [0.0] * n, "ddq_d": [_f(-4 * math.pi ** 2)] * n,
                        "printed_lhs": [_f(x) for x in cex10]},
        residual_expr=sp.expand(on_solution[0])))

    # ---- eq. (13): sign of the robust term --------------------------------------------------
    vcl_s = W.vdot_closed_loop()
    same = _z(W.reduce(W.vdot() - vcl_s))  # dV/dt along the closed loop, any sign s
    ids["dV/dt (from V = S^T M S/2) == closed-loop expression free of ddq (tau_d kept)"] = same
    robust_part = [sp.expand(sp.diff(vcl_s, W.k[i])) for i in range(n)]
    robust_ok = all(sp.expand(robust_part[i] - W.s * W.sigma[i] * S[i]) == 0 for i in range(n))
    ids["eq13: d(dV/dt)/dk_i == s * sign(S_i) * S_i = s |S_i|"] = robust_ok
    # counterexample: a state of the closed loop with an exact model (M = M0, C = C0, F = F0, G = G0)
    # and no disturbance, q = q_d = 0, dq = 0 (so C = 0), dq_d = -S, e = 0
    s_c = [sp.Rational(1, 10)] + [0] * (n - 1)
    sub13 = {W.gamma: gam, W.kp: kp_, W.kv: kv_}
    for i in range(n):
        sub13.update({W.q[i]: 0, W.qd[i]: 0, W.dq[i]: 0, W.dqd[i]: -s_c[i], W.ddqd[i]: 0,
                      W.tau_d[i]: 0, W.F[i]: 0, W.F0[i]: 0, W.G[i]: 0, W.G0[i]: 0,
                      W.sigma[i]: sp.sign(s_c[i]), W.k[i]: sp.nsimplify(k)})
        for j in range(n):
            sub13.update({W.M[i, j]: M0_at0[i, j], W.M0[i, j]: M0_at0[i, j], W.C[i, j]: 0, W.C0[i, j]: 0})
    v13 = {sv: sp.nsimplify(vcl_s.subs(W.s, sv).subs(sub13)) for sv in (1, -1)}
    rho13 = [float(x) for x in W.rho.subs(sub13)]
    F.append(Finding(
        "13", "fails" if robust_ok and v13[1] > 0 else "holds",
        "u_ro = +k sign(gamma e + de)",
        "Along the closed loop (plant (1) with tau_d, law (11)-(13) with u_ro = s k sign(S)) the computed "
        "dV/dt depends on the robust gains through d(dV/dt)/dk_i = s sign(S_i) S_i = s |S_i|, so the robust "
        "term contributes s * sum_i k_i |S_i|: it is negative only for s = -1. With e = q - q_d the printed "
        "s = +1 adds +sum k_i |S_i| >= 0 and destabilises. Counterexample, a closed-loop state with an exact "
        f"model and tau_d = 0 on {manipulator.name}: q = q_d = 0, dq = 0, dq_d = -S, S = "
        f"{[float(x) for x in s_c]} (rho = -gamma M0 de = {[_f(x) for x in rho13]}): the computed dV/dt is "
        f"{_f(v13[1])} > 0 with the printed law and {_f(v13[-1])} with -k sign(S). The paper's "
        "chain shows -k sign(S) in (25) only because (21)-(23) carry the sign flip of (16)/(17) (the "
        "sign of the robust contribution is convention-free: V is the same function of gamma e + de).",
        corrected="u_ro = -k sign(S) (per joint: -k_i sign(S_i)), i.e. "
                  "tau = M0(ddq_d - kp e - kv de) + C0 dq + F0 + G0 - k sign(S)",
        residual="robust contribution to dV/dt with the printed sign = +sum_i k_i |S_i|",
        counterexample={"q": [0.0] * n, "q_d": [0.0] * n, "dq": [0.0] * n,
                        "dq_d": [-float(x) for x in s_c], "S": [float(x) for x in s_c], "tau_d": [0.0] * n,
                        "model": "exact (theta = nominal)", "k": k, "rho": [_f(x) for x in rho13],
                        "dV/dt": _f(v13[1]), "dV/dt_corrected_law": _f(v13[-1])},
        residual_expr=sp.expand(sum(W.k[i] * W.sigma[i] * S[i] for i in range(n)))))

    # ---- eq. (15): S = dq - dq_r ------------------------------------------------------------
    ok15 = _z(S - (W.dq - W.dq_r)) and _z(W.dS - (W.ddq - W.ddq_r))
    ids["eq15: S == dq - dq_r and dS == ddq - ddq_r"] = ok15
    F.append(Finding(
        "15", "holds" if ok15 else "fails",
        "dq_r = dq_d + gamma (q_d - q)",
        "With e = q - q_d (9) and S = gamma e + de (14): S - (dq - dq_r) = 0 and dS - (ddq - ddq_r) = 0 "
        "(computed), with ddq_r = ddq_d - gamma de.",
        corrected=None if ok15 else "dq_r = dq_d - gamma e"))

    # ---- eqs. (16), (17) -------------------------------------------------------------------
    r16 = (W.dS - (W.dq_r - W.dq)).applyfunc(sp.expand)
    r16s = (S - (W.dq_r - W.dq)).applyfunc(sp.expand)
    form16 = _z(r16s - 2 * S)
    form16_lit = _z(r16 - (W.dS + S))
    F.append(Finding(
        "16", "fails" if not _z(r16) and not _z(r16s) else "holds",
        "dS = dq_r - dq",
        "Read literally, dS - (dq_r - dq) = " + ("dS + S" if form16_lit else str(r16[0])) + " is nonzero "
        f"(joint 1: {sp.expand(r16[0])}). Read as the intended S = dq_r - dq, the residual is "
        f"S - (dq_r - dq) = {'2 S' if form16 else str(r16s[0])} != 0: the derivation gives S = dq - dq_r. "
        "Everything from (21) on that uses dq_r - dq for S carries this sign flip.",
        corrected="S = dq - dq_r (and dS = ddq - ddq_r)",
        residual="S - (dq_r - dq) = 2 S",
        counterexample={"e": [0.0] * n, "de": [1.0] + [0.0] * (n - 1), "S": [1.0] + [0.0] * (n - 1),
                        "dq_r - dq": [-1.0] + [0.0] * (n - 1)},
        residual_expr=sp.expand(r16s[0])))
    r17 = (W.dS - (W.ddq_r - W.ddq)).applyfunc(sp.expand)
    form17 = _z(r17 - 2 * (W.ddq - W.ddq_r))
    F.append(Finding(
        "17", "fails" if not _z(r17) else "holds",
        "ddS = ddq_r - ddq (used as dS = ddq_r - ddq)",
        "dS - (ddq_r - ddq) = " + ("2 (ddq - ddq_r)" if form17 else str(r17[0])) + " != 0 (computed): "
        "the derivative of S = dq - dq_r is dS = ddq - ddq_r.",
        corrected="dS = ddq - ddq_r",
        residual="dS - (ddq_r - ddq) = 2 dS",
        residual_expr=sp.expand(r17[0])))

    # ---- eq. (18): V positive definite ------------------------------------------------------
    F.append(Finding(
        "18", "conditional" if mu0 > 0 else "fails",
        "V = S^T M S / 2 (Lyapunov function candidate)",
        "V is a valid (radially unbounded, decrescent) Lyapunov function in S only if M is uniformly "
        "positive definite: mu_min ||S||^2 / 2 <= V <= mu_max ||S||^2 / 2. For "
        f"{manipulator.name} ({ext['method']} extrema of the eigenvalues of M(q) over q): "
        f"mu_min = {_f(ext['mu_min'])} at q = {[round(x, 4) for x in ext['q_min']]}, "
        f"mu_max = {_f(ext['mu_max'])} kg m^2. Over an uncertainty box use the certified "
        "rctc.lmi.inertia_bounds.",
        corrected="V = S^T M S / 2 with mu_min I <= M(q, theta) <= mu_max I, mu_min > 0, uniformly in q "
                  "and theta"))

    # ---- eq. (19) --------------------------------------------------------------------------
    p19 = dot(S, W.M * W.dS) + dot(S, W.Mdot * S) / 2
    ok19 = _z(W.ddt(W.V) - p19)
    ids["eq19: d/dt(S^T M S / 2) == S^T M dS + S^T Mdot S / 2 (M symmetric)"] = ok19
    F.append(Finding("19", "holds" if ok19 else "fails", "dV/dt = S^T M dS + S^T dM/dt S / 2",
                     "d/dt (S^T M S / 2) - (S^T M dS + S^T Mdot S / 2) = 0 (computed with M symmetric).",
                     residual_expr=None))

    # ---- eq. (20) and the printed C of eq. (37) ---------------------------------------------
    p20 = dot(S, W.M * W.dS) + dot(S, W.C * S)
    r20 = sp.expand(p19 - p20)
    r20_form = _z(r20 - dot(S, (W.Mdot - 2 * W.C) * S) / 2)
    generic_nonzero = not _z(r20)
    cs = christoffel_skew(sd)
    ids[f"eq20: Mdot - 2C skew for the Christoffel C of the derived {n}-link model"] = cs["skew"]
    ids["eq20: with Mdot = C + C^T the residual of (20) vanishes"] = _z(r20.subs(W.christoffel))
    timings = {"christoffel_proof_s": cs["seconds"]}
    status20 = ("conditional" if (generic_nonzero and cs["skew"])
                else ("holds" if not generic_nonzero else "fails"))
    F.append(Finding(
        "20", status20, "dV/dt = S^T M dS + S^T C S",
        "(19) - (20) = S^T (dM/dt - 2C) S / 2 " + ("(verified)" if r20_form else "") + ", nonzero for a "
        "general C: the step needs S^T (dM/dt - 2C) S = 0 for all S, i.e. dM/dt = C + C^T. For the "
        f"Christoffel C of the derived {n}-link model dM/dt - 2C is skew-symmetric "
        f"({'proved' if cs['skew'] else 'NOT proved'} symbolically: N + N^T = 0 for N = dM/dt - 2C). "
        "It fails for the C printed in eq. (37) (finding '37'); see also "
        "reports/model-audit.md (the same C factorisation issue).",
        corrected="dV/dt = S^T M dS + S^T C S holds when C is the Christoffel factorisation "
                  "(dM/dt - 2C skew-symmetric); keep the 1/2 S^T dM/dt S form otherwise",
        residual="(19) - (20) = S^T (dM/dt - 2C) S / 2",
        residual_expr=r20))

    # ---- the corrected V-dot (main identity) ------------------------------------------------
    main = W.reduce(W.vdot() - W.vdot_corrected(), -1, eq30=True)
    ids["main: dV/dt == -kv S^T M0 S - sum_i k_i sign(S_i) S_i - S^T rho "
        "(law -k sign S, eq. 30, rho with tau_d)"] = main == 0
    cl_vec = W.reduce((W.M * W.dS + W.C * S) - (-W.kv * W.M0 * S - W.k_sign_S - W.rho), -1, eq30=True)
    ids["closed loop: M dS + C S == -kv M0 S - k sign(S) - rho (rho with tau_d)"] = _z(cl_vec)

    # ---- eqs. (21)-(23): before the control law ---------------------------------------------
    vt = W.vdot()
    p21 = sp.expand(dot(S, W.M * (W.ddq_r - W.ddq) + W.C * (W.dq_r - W.dq)))
    g21 = sp.expand(p21 - vt)
    F.append(Finding(
        "21", "fails" if g21 != 0 else "holds", "dV/dt = S^T [M (ddq_r - ddq) + C (dq_r - dq)]",
        "Computed: printed - dV/dt = " + ("-2 dV/dt" if _z(g21 + 2 * vt) else str(g21)) + ", i.e. the "
        "printed right side is -dV/dt: it uses the sign-flipped S = dq_r - dq of (16)/(17) inside the "
        "bracket while S^T in front is gamma e + de. (With S' = dq_r - dq used consistently (21)-(23) "
        "would be right for S', but then sign(gamma e + de) in (13) is -sign(S').)",
        corrected="dV/dt = S^T [M (ddq - ddq_r) + C (dq - dq_r)]",
        residual="printed - dV/dt = -2 S^T (M dS + C S) = -2 dV/dt",
        step="invalid from (20): inserts dS = ddq_r - ddq, S = dq_r - dq",
        residual_expr=g21))
    p22 = sp.expand(dot(S, W.M * W.ddq_r + W.C * W.dq_r - W.M * W.ddq - W.C * W.dq))
    F.append(Finding(
        "22", "fails" if sp.expand(p22 - vt) != 0 else "holds",
        "dV/dt = S^T [M ddq_r + C dq_r - M ddq - C dq]",
        f"Algebraically equal to (21) (difference {sp.expand(p22 - p21)}), so it inherits the sign error: "
        "printed - dV/dt = -2 dV/dt.",
        corrected="dV/dt = S^T [M ddq + C dq - M ddq_r - C dq_r]",
        residual="printed - dV/dt = -2 dV/dt",
        step="valid from (21)" if _z(p22 - p21) else "invalid from (21)",
        residual_expr=sp.expand(p22 - vt)))
    p23 = dot(S, W.M * W.ddq_r + W.C * W.dq_r + W.F + W.G - W.tau)
    p23_plant = sp.expand(p23.subs({W.tau[i]: W.plant_tau()[i] for i in range(n)}))
    l23 = sp.expand(p23_plant - p22)
    g23 = sp.expand(p23_plant - vt)
    l23_form = _z(l23 + dot(S, W.tau_d))
    F.append(Finding(
        "23", "fails" if g23 != 0 else "holds", "dV/dt = S^T [M ddq_r + C dq_r + F + G - tau]",
        "Using the plant (1) with the disturbance, M ddq + C dq = tau - F - G - tau_d: the step from (22) "
        "leaves " + ("-S^T tau_d" if l23_form else str(l23)) + " (tau_d dropped); overall printed - dV/dt "
        "= -2 dV/dt - S^T tau_d (sign error of (21) plus the missing disturbance).",
        corrected="dV/dt = S^T [tau - tau_d - F - G - M ddq_r - C dq_r]",
        residual="printed - (22) = -S^T tau_d; printed - dV/dt = -2 dV/dt - S^T tau_d",
        step="invalid from (22): tau_d of eq. (1) dropped",
        residual_expr=g23))

    # ---- eqs. (24)-(25): substituting the law ----------------------------------------------
    vcl_p = W.vdot_closed_loop(1)     # the true dV/dt with the printed law u_ro = +k sign S
    p24 = sp.expand(dot(S, W.X - W.u_ctc + W.u_ro(1)))
    p23_law = sp.expand(p23.subs({W.tau[i]: W.law(1)[i] for i in range(n)}))
    l24 = sp.expand(p24 - p23_law)
    F.append(Finding(
        "24", "fails" if l24 != 0 else "holds", "dV/dt = S^T [M ddq_r + C dq_r + F + G - u_CTC + u_ro]",
        "Substituting tau = u_CTC + u_ro (11) into (23) gives -u_CTC - u_ro; the printed +u_ro leaves "
        "printed - (23) = " + ("2 S^T u_ro" if _z(l24 - 2 * dot(S, W.u_ro(1))) else str(l24)) + ".",
        corrected="dV/dt = S^T [u_CTC + u_ro - tau_d - (M ddq_r + C dq_r + F + G)]",
        residual="printed - (23 with tau = u_CTC + u_ro) = 2 S^T u_ro",
        step="invalid from (23): sign of u_ro",
        residual_expr=l24))
    p25 = sp.expand(dot(S, W.X - W.M0 * (W.ddqd - W.kp * W.e - W.kv * W.de) - W.C0 * W.dq - W.F0
                        - W.G0 - W.k_sign_S))
    g25 = sp.expand(p25 - vcl_p)
    g25_form = _z(g25 + 2 * vcl_p + dot(S, W.tau_d))
    F.append(Finding(
        "25", "fails" if g25 != 0 else "holds",
        "dV/dt = S^T [M ddq_r + C dq_r + F + G - M0(ddq_d - kp e - kv de) - C0 dq - F0 - G0 - k sign(S)]",
        f"Equal to (23) with tau = u_CTC + k sign(S) (difference {sp.expand(p25 - p23_law)}), so the "
        f"sign slip of (24) is undone here (difference to (24): "
        f"{'-2 S^T k sign(S)' if _z(p25 - p24 + 2 * dot(S, W.k_sign_S)) else sp.expand(p25 - p24)}). "
        "Against the true closed loop with the printed law: printed - dV/dt = "
        + ("-2 dV/dt - S^T tau_d" if g25_form else str(g25)) + " (sign error of (21), tau_d missing).",
        corrected="dV/dt = S^T [M0(ddq_d - kp e - kv de) + C0 dq + F0 + G0 + u_ro - tau_d "
                  "- (M ddq_r + C dq_r + F + G)]",
        residual="printed - dV/dt = -2 dV/dt - S^T tau_d",
        step="valid from (23); inconsistent with (24)",
        residual_expr=g25))

    # ---- eq. (26): completeness of rho ------------------------------------------------------
    cl_printed = W.reduce((W.M * W.dS + W.C * S) - (-W.kv * W.M0 * S - W.k_sign_S - W.rho_printed),
                          -1, eq30=True)
    td_cl = W.reduce(-W.tau_d, -1, eq30=True)
    exact = {}
    for i in range(n):
        exact.update({W.F0[i]: W.F[i], W.G0[i]: W.G[i], W.tau_d[i]: 0})
        for j in range(n):
            exact.update({W.M0[i, j]: W.M[i, j], W.C0[i, j]: W.C[i, j]})
    rho_exact_ok = _z(W.rho.subs(exact) - (-W.gamma * W.M * W.de - W.C * S))
    ids["eq26: with an exact model and tau_d = 0, rho == -gamma M de - C S (not zero)"] = rho_exact_ok
    r26_form = _z(cl_printed - td_cl)
    F.append(Finding(
        "26", "fails" if not _z(cl_printed) else "holds",
        "rho = M ddq_r + C dq_r + F + G - M0 ddq_d - C0 dq - F0 - G0",
        "With the corrected law and (30) the closed loop is M dS + C S = -kv M0 S - k sign(S) - rho; with "
        "the printed rho the identity leaves " + ("-tau_d" if r26_form else "a nonzero vector")
        + " (computed), with rho + tau_d it holds exactly. The disturbance of eq. (1) is missing, so "
        "k >= sup|rho| must also cover |tau_d| (DESIGN: sup|rho_i| = sup|rho_i without tau_d| + d_i). "
        "Note also that rho is not only the model mismatch: with an exact model and tau_d = 0 it is "
        + ("-gamma M de - C S" if rho_exact_ok else "nonzero") + " (computed), so sup|rho| depends on the "
        "error state (finding '35').",
        corrected="rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)",
        residual="(M dS + C S) - (-kv M0 S - k sign S - rho_printed) = -tau_d",
        counterexample={"tau_d": [1.0] + [0.0] * (n - 1), "missing_in_rho": [1.0] + [0.0] * (n - 1)},
        residual_expr=sp.expand(cl_printed[0])))

    # ---- eqs. (27)-(29) ----------------------------------------------------------------------
    pd = W.M0 * (W.kp * W.e + W.kv * W.de)
    p25_rho = sp.expand(dot(S, W.rho_printed + pd - W.k_sign_S))
    id25 = _z(p25 - p25_rho)
    p27 = sp.expand(dot(S, W.rho_printed - pd - W.k_sign_S))
    l27 = sp.expand(p27 - p25)
    g27 = sp.expand(p27 - vcl_p)
    g27_form = _z(g27 - (2 * dot(S, W.rho_printed) + dot(S, W.tau_d) - 2 * dot(S, W.k_sign_S)))
    F.append(Finding(
        "27", "fails" if g27 != 0 else "holds", "dV/dt = S^T [rho - M0 (kp e + kv de) - k sign(S)]",
        "(25) in terms of rho is S^T [rho + M0 (kp e + kv de) - k sign(S)] "
        f"({'verified' if id25 else 'NOT verified'}): -M0(ddq_d - kp e - kv de) = -M0 ddq_d + M0(kp e + kv "
        "de). "
        "The printed minus sign leaves printed - (25) = "
        + ("-2 S^T M0 (kp e + kv de)" if _z(l27 + 2 * dot(S, pd)) else str(l27))
        + ". (This second sign error happens to restore the correct PD sign of the true closed loop.) "
        "Against the true dV/dt with the printed law: printed - dV/dt = "
        + ("2 S^T rho + S^T tau_d - 2 S^T k sign(S)" if g27_form else str(g27)) + ".",
        corrected="dV/dt = S^T [-rho - M0 (kp e + kv de) + u_ro]  (rho complete, with tau_d)",
        residual="printed - (25) = -2 S^T M0 (kp e + kv de)",
        step="invalid from (25/26): sign of the PD term",
        residual_expr=l27))
    p28 = sp.expand(dot(S, W.rho_printed - W.kp * W.M0 * W.e - W.kv * W.M0 * W.de - W.k_sign_S))
    F.append(Finding(
        "28", "fails" if sp.expand(p28 - vcl_p) != 0 else "holds",
        "dV/dt = S^T [rho - kp M0 e - kv M0 de - k sign(S)]",
        f"Expansion of (27) (difference {sp.expand(p28 - p27)}); inherits the errors of (24)-(27).",
        corrected="dV/dt = S^T [-rho - kp M0 e - kv M0 de + u_ro]",
        residual="printed - dV/dt = 2 S^T rho + S^T tau_d - 2 S^T k sign(S)",
        step="valid from (27)" if _z(p28 - p27) else "invalid from (27)",
        residual_expr=sp.expand(p28 - vcl_p)))
    p29 = sp.expand(dot(S, W.rho_printed - W.M0 * W.kv * (W.kp / W.kv * W.e + W.de) - W.k_sign_S))
    F.append(Finding(
        "29", "fails" if sp.expand(p29 - vcl_p) != 0 else "holds",
        "dV/dt = S^T [rho - M0 kv (kv^-1 kp e + de) - k sign(S)]",
        f"Factorisation of (28) for scalar kv > 0 (difference {sp.expand(p29 - p28)}); inherits the errors "
        "of "
        "(24)-(27).",
        corrected="dV/dt = S^T [-rho - kv M0 (kv^-1 kp e + de) + u_ro]",
        residual="printed - dV/dt = 2 S^T rho + S^T tau_d - 2 S^T k sign(S)",
        step="valid from (28)" if _z(p29 - p28) else "invalid from (28)",
        residual_expr=sp.expand(p29 - vcl_p)))

    # ---- eq. (30) ----------------------------------------------------------------------------
    r30 = (pd - W.kv * W.M0 * S).applyfunc(sp.expand)
    r30_form = _z(r30 - (W.kp - W.gamma * W.kv) * W.M0 * W.e)
    r30_zero = _z(r30.subs(W.eq30))
    ids["eq30: M0 (kp e + kv de) - kv M0 S == (kp - gamma kv) M0 e, zero iff kp = gamma kv"] = \
        r30_form and r30_zero
    F.append(Finding(
        "30", "holds" if r30_zero else "fails", "kv^-1 kp = gamma",
        "Needed exactly so that the PD term becomes the damping term: M0 (kp e + kv de) - kv M0 S = "
        + ("(kp - gamma kv) M0 e" if r30_form else str(r30[0])) + " (computed), which vanishes iff "
        "kp = gamma kv. Without it the cross term -(kp - gamma kv) S^T M0 e remains; it is not sign "
        "definite (e and S are independent states), so the argument needs (30). For the paper's gains "
        f"gamma = kp/kv = {sp.nsimplify(gam)} = {float(gam):.6g} 1/s.",
        corrected=None))

    # ---- eq. (31) ----------------------------------------------------------------------------
    p31 = sp.expand(dot(S, W.rho_printed - W.kv * W.M0 * S - W.k_sign_S))
    l31 = sp.expand(p31 - p29.subs(W.eq30))
    g31 = sp.expand(p31 - vcl_p.subs(W.eq30))
    g31c = sp.expand(p31 - W.vdot_closed_loop(-1).subs(W.eq30))
    g31c_form = _z(g31c - 2 * dot(S, W.rho_printed) - dot(S, W.tau_d))
    F.append(Finding(
        "31", "fails" if g31 != 0 else "holds", "dV/dt = S^T [rho - kv M0 S - k sign(S)]",
        f"Follows from (29) with (30) (difference {l31}). With the printed law it is not dV/dt "
        "(printed - dV/dt = 2 S^T rho + S^T tau_d - 2 S^T k sign(S)); with the corrected law -k sign(S) "
        "printed - dV/dt = " + ("2 S^T rho + S^T tau_d" if g31c_form else str(g31c))
        + ": the sign of rho is flipped and tau_d is missing. The sign of rho is immaterial for the bound "
        "(only |rho_i| enters) but the disturbance is not. Corrected identity verified: "
        "dV/dt - (-kv S^T M0 S - S^T k sign(S) - S^T rho) = 0 along the closed loop.",
        corrected="dV/dt = -kv S^T M0 S - sum_i (k_i |S_i| + rho_i S_i)   "
                  "(u_ro = -k sign(S), rho with tau_d, kp = gamma kv)",
        residual="printed - dV/dt = 2 S^T rho + S^T tau_d - 2 S^T k sign(S) (printed law)",
        step="valid from (29) with (30)" if l31 == 0 else "invalid from (29)",
        residual_expr=g31))

    # ---- eq. (32) ----------------------------------------------------------------------------
    ones = sp.Matrix([1] * n)
    p32 = sp.expand(-W.kv * dot(S, W.M0 * S) + dot(S, W.rho_printed - W.k.multiply_elementwise(ones)))
    l32 = sp.expand(p32 - p31)
    l32_form = _z(l32 - sum(W.k[i] * S[i] * (W.sigma[i] - 1) for i in range(n)))
    # counterexample: S_1 = -1 (sigma_1 = -1), other S_i = 0 (sigma_i = 0)
    sub32 = {W.sigma[i]: (-1 if i == 0 else 0) for i in range(n)}
    sub32.update(W.state(S=[-1] + [0] * (n - 1)))
    sub32.update({W.k[i]: sp.nsimplify(k) for i in range(n)})
    cex32 = sp.expand(l32.subs(sub32))
    F.append(Finding(
        "32", "fails" if l32 != 0 else "holds", "dV/dt = -kv S^T M0 S + S^T [rho - k]",
        "sign(S) is dropped: printed - (31) = "
        + ("sum_i k_i S_i (sign(S_i) - 1)" if l32_form else str(l32)) + " (computed). Counterexample: "
        f"S = (-1, 0, ...), k = {k}: residual = {cex32} (S^T k sign S = +k|S_1| but S^T k = -k|S_1|).",
        corrected="dV/dt = -kv S^T M0 S - S^T (k * sign(S)) - S^T rho "
                  "= -kv S^T M0 S - sum_i (k_i |S_i| + rho_i S_i)",
        residual="printed - (31) = sum_i k_i S_i (sign(S_i) - 1)",
        counterexample={"S": [-1.0] + [0.0] * (n - 1), "k": k, "residual": _f(cex32)},
        step="invalid from (31): sign(S) dropped",
        residual_expr=l32))

    # ---- eq. (33): the M0 bound and the norms ----------------------------------------------
    lam_min0, lam_max0 = float(w0[0]), float(w0[-1])
    v_min = V0[:, 0]
    lhs33 = -kv * float(v_min @ M0_np @ v_min)               # -kv S^T M0 S at ||S|| = 1
    rhs33 = -kv * float(np.linalg.norm(M0_np, 2))             # -||M0|| kv ||S||^2
    fails33 = lhs33 > rhs33 + 1e-12
    # printed bound on the corrected V-dot, rho = 0, scalar k: -kv S^T M0 S - k||S||_1 <= -||M0|| kv - k ?
    lhs_full = lhs33 - k * float(np.sum(np.abs(v_min)))
    rhs_full = rhs33 - k
    # per-joint k: -sum k_i |S_i| <= -||k|| ||S|| ?
    k_vec = np.array([k] + [1.0] * (n - 1))
    S_pj = np.zeros(n)
    S_pj[1] = 1.0
    pj_lhs, pj_rhs = -float(k_vec @ np.abs(S_pj)), -float(np.linalg.norm(k_vec))
    # Rayleigh (the corrected direction) verified at the same matrix
    ray_ok = bool(np.all(np.linalg.eigvalsh(M0_np - lam_min0 * np.eye(n)) >= -1e-12))
    ids["eq33: S^T M0 S >= lambda_min(M0) ||S||^2 (Rayleigh, M0 symmetric) at the counterexample "
        "matrix"] = ray_ok
    nums["eq33_counterexample"] = {"q": [0.0] * n, "lambda_min_M0": lam_min0, "lambda_max_M0": lam_max0,
                                   "norm2_M0": float(np.linalg.norm(M0_np, 2))}
    F.append(Finding(
        "33", "fails" if fails33 else "holds",
        "dV/dt <= -||M0|| ||kv|| ||S||^2 - ||k|| ||S|| + ||rho|| ||S||",
        "The quadratic term goes the wrong way: S^T M0 S <= lambda_max(M0) ||S||^2 = ||M0||_2 ||S||^2, so "
        "-kv S^T M0 S >= -kv ||M0|| ||S||^2. Counterexample on " + manipulator.name
        + f" at q = 0: M0 = {M0_np.round(4).tolist()}, S = unit eigenvector of lambda_min = "
        f"{lam_min0:.6g}: -kv S^T M0 S = {lhs33:.6g} > -kv ||M0|| = {rhs33:.6g}; with rho = 0 and scalar "
        f"k = {k} the whole bound fails too ({lhs_full:.6g} > {rhs_full:.6g}). The valid bound needs M0 "
        "uniformly positive definite: -kv S^T M0 S <= -kv mu_min(M0) ||S||^2 with mu_min(M0) = "
        f"inf_q lambda_min(M0(q)) > 0 (= {mu0:.6g} kg m^2 here). The robust term: -sum k_i |S_i| <= "
        "-k ||S||_1 <= -k ||S||_2 is right for scalar k, but -||k|| ||S|| is the wrong direction for "
        f"per-joint gains (k = {k_vec.tolist()}, S = {S_pj.tolist()}: {pj_lhs} > {pj_rhs:.6g}); "
        "-S^T rho <= ||rho||_2 ||S||_2 (Cauchy-Schwarz) is valid but conservative (finding '34 (k > rho)').",
        corrected="dV/dt <= -kv mu_min(M0) ||S||^2 - sum_i (k_i - |rho_i|) |S_i|,  "
                  "mu_min(M0) = inf_q lambda_min(M0(q)) > 0",
        residual="-kv S^T M0 S - (-kv ||M0|| ||S||^2) = kv (lambda_max - lambda_min) at the lambda_min "
                 "eigenvector",
        counterexample={"q": [0.0] * n, "S": v_min.round(6).tolist(), "kv": kv,
                        "-kv S^T M0 S": _f(lhs33), "-kv ||M0|| ||S||^2": _f(rhs33),
                        "per_joint_k": k_vec.tolist(), "per_joint_S": S_pj.tolist(),
                        "-sum k_i|S_i|": pj_lhs, "-||k|| ||S||": _f(pj_rhs)},
        residual_expr=sp.nsimplify(kv * (lam_max0 - lam_min0))))

    # ---- the norm of rho / per-joint gains --------------------------------------------------
    ss, rr, kk = sp.symbols("s r k", nonnegative=True)
    cases = []
    for sg in (1, -1):
        for rg in (1, -1):
            # k|S| + rho S - (k - |rho|)|S| with S = sg*s, rho = rg*r
            cases.append(sp.expand(kk * ss + (rg * rr) * (sg * ss) - (kk - rr) * ss))
    termwise_ok = all(c == 0 or (c.is_nonnegative is True) for c in cases)
    ids["gain: k_i|S_i| + rho_i S_i >= (k_i - |rho_i|)|S_i| (all sign cases)"] = termwise_ok
    # necessity: S = -eps * sign(rho_j) e_j with k_j < |rho_j| gives dV/dt > 0 for small eps
    eps, kj, rj, mjj, kvs = sp.symbols("epsilon k_j r_j m_jj k_v", positive=True)
    vdot_nec = -kvs * mjj * eps ** 2 - kj * eps + rj * eps
    crit = sp.solve(sp.Eq(vdot_nec, 0), eps)
    crit = [c for c in crit if c != 0]
    nec_ok = len(crit) == 1 and sp.simplify(crit[0] - (rj - kj) / (kvs * mjj)) == 0
    ids["gain: k_j < |rho_j| => dV/dt > 0 for 0 < |S_j| < (|rho_j| - k_j)/(kv M0_jj)"] = nec_ok
    # counterexample 1: 2-norm comparison is conservative
    rho_c = np.full(n, 12.0)
    two, inf = float(np.linalg.norm(rho_c)), float(np.max(np.abs(rho_c)))
    # counterexample 2: per-joint k compared through ||k|| > ||rho||, k_2 < |rho_2|
    k_pj = np.array([k] + [1.0] * (n - 1))
    rho_pj = np.array([0.5, 2.0] + [0.0] * (n - 2))
    s_amp = 0.1
    S_c = np.zeros(n)
    S_c[1] = -s_amp * np.sign(rho_pj[1])
    vd_c = -kv * float(S_c @ M0_np @ S_c) - float(np.sum(k_pj * np.abs(S_c) + rho_pj * S_c))
    nums["gain_counterexamples"] = {
        "rho": rho_c.tolist(), "rho_inf": inf, "rho_2": two, "k": k,
        "per_joint_k": k_pj.tolist(), "per_joint_rho": rho_pj.tolist(), "S": S_c.tolist(), "dV/dt": vd_c}
    F.append(Finding(
        "34 (k > rho)", "conditional" if (termwise_ok and nec_ok) else "fails",
        "k selected large enough, greater than rho(t) (compared as "
        "||k|| ||S|| vs ||rho|| ||S|| in (33))",
        "For the componentwise law the exact requirement is per joint: k_i |S_i| + rho_i S_i - (k_i - "
        "|rho_i|)|S_i| "
        f"= |S_i| (|rho_i| + sign(S_i) rho_i) >= 0 (all four sign cases computed: "
        f"{'verified' if termwise_ok else 'NOT verified'}), so k_i >= sup|rho_i| (scalar k >= sup "
        "||rho||_inf) "
        "gives dV/dt <= -kv S^T M0 S <= 0; and it cannot be weakened: where k_j < |rho_j| occurs, "
        "S = -eps sign(rho_j) e_j (rho moves by O(eps)) "
        "gives dV/dt = -kv M0_jj eps^2 + (|rho_j| - k_j) eps + O(eps^2) > 0 for small eps "
        "(0 < eps < (|rho_j| - k_j)/(kv M0_jj) with rho frozen) "
        f"({'computed' if nec_ok else 'NOT computed'}). Per-joint gains k_i work. The printed argument "
        "through "
        "||rho||_2 ||S||_2 needs k >= ||rho||_2, which is sufficient but conservative by up to sqrt(n): "
        f"rho = {rho_c.tolist()} has ||rho||_inf = {inf:g} < k = {k:g} < ||rho||_2 = {two:.6g} — the 2-norm "
        f"test rejects it, yet dV/dt <= -kv S^T M0 S - {k - inf:g} ||S||_1 < 0. Comparing norms is wrong "
        f"for per-joint gains: k = {k_pj.tolist()}, rho = {rho_pj.tolist()} has ||k||_2 = "
        f"{np.linalg.norm(k_pj):.6g} > ||rho||_2 = {np.linalg.norm(rho_pj):.6g} but k_2 < |rho_2|, and at q "
        "= 0, "
        f"S = {S_c.tolist()}: dV/dt = {vd_c:.6g} > 0.",
        corrected="k_i >= sup_t |rho_i(t)| for each joint i (per-joint gains allowed); for scalar k: "
                  "k >= sup_t ||rho(t)||_inf; rho complete (with tau_d) and sup taken over the region the "
                  "closed loop stays in",
        counterexample={"per_joint_k": k_pj.tolist(), "rho": rho_pj.tolist(), "q": [0.0] * n,
                        "S": S_c.tolist(), "dV/dt": _f(vd_c)}))

    # ---- eq. (34) ----------------------------------------------------------------------------
    # with k_i = |rho_i| exactly (allowed by k >= sup|rho|) and rho = -k sign(S): dV/dt = -kv S^T M0 S
    S34 = v_min
    vd34 = -kv * float(S34 @ M0_np @ S34) - float(np.sum(k * np.abs(S34) + (-k * np.sign(S34)) * S34))
    b34 = -kv * float(np.linalg.norm(M0_np, 2)) * float(S34 @ S34)
    F.append(Finding(
        "34", "fails" if vd34 > b34 + 1e-12 else "holds", "dV/dt <= -||M0|| ||kv|| ||S||^2",
        "Wrong direction of the M0 bound (as in (33)). Counterexample with k >= |rho_i| satisfied "
        f"(rho = -k sign(S), k = {k}) on {manipulator.name} at q = 0, S = lambda_min eigenvector: "
        f"dV/dt = -kv S^T M0 S = {vd34:.6g} > -kv ||M0|| ||S||^2 = {b34:.6g}. With a margin "
        "eta_i = k_i - sup|rho_i| >= 0 the derivation gives the bound below (computed from the corrected "
        "(31) "
        "and the termwise inequality).",
        corrected="dV/dt <= -kv mu_min(M0) ||S||^2 - sum_i eta_i |S_i|,  eta_i = k_i - sup|rho_i| >= 0",
        residual="dV/dt - (-kv ||M0|| ||S||^2) = kv (lambda_max(M0) - lambda_min(M0)) > 0 at the "
                 "counterexample",
        counterexample={"q": [0.0] * n, "S": S34.round(6).tolist(), "rho": (-k * np.sign(S34)).tolist(),
                        "dV/dt": _f(vd34), "printed_bound": _f(b34)},
        residual_expr=sp.nsimplify(vd34 - b34)))

    # ---- eq. (35) and convergence -----------------------------------------------------------
    jac_rho = sp.Matrix(W.rho).jacobian(W.q)
    rho_dep_e = not _z(jac_rho)
    ids["eq35: rho depends on the error state (through dq_r, ddq_r), so sup|rho| is over a "
        "region"] = rho_dep_e
    F.append(Finding(
        "35", "conditional" if (main == 0 and termwise_ok and rho_dep_e) else "fails",
        "dV/dt <= 0, hence stability, and (Theorem 1) e, de converge to zero",
        "dV/dt <= 0 follows from the corrected (31) under: u_ro = -k sign(S); kp = gamma kv (30); "
        "k_i >= sup|rho_i| with rho complete (26 + tau_d); M0 positive semidefinite. rho depends on the "
        "error "
        f"state (d rho/d q = {'nonzero' if rho_dep_e else 'zero'}: through dq_r = dq_d - gamma e, "
        "ddq_r = ddq_d - gamma de and M, C), so sup|rho_i| is finite only over a bounded region of (e, de) "
        "that must be shown invariant (a tube; rctc.bound.engine). V non-increasing alone gives boundedness of S "
        "(stability), not convergence of e. Convergence follows from the strict corrected (34) with "
        "mu_min(M0) > 0: V(t) <= V(0) exp(-2 kv mu_min(M0) t / mu_max); a margin eta > 0 gives a finite "
        "reaching time (finding 'Thm 1'); then e -> 0 through de = -gamma e + S.",
        corrected="With k_i >= sup_{tube} |rho_i| + eta_i (eta_i >= 0) and mu_min(M0) > 0: "
                  "dV/dt <= -kv mu_min(M0) ||S||^2 - sum eta_i |S_i| <= -(2 kv mu_min(M0)/mu_max) V, "
                  "so S -> 0 exponentially and e -> 0; stability is local to the invariant tube"))

    rt = reaching_time_bound()
    ids["Thm 1: reaching-time bound T_r = mu_max/(kv mu0) ln(1 + kv mu0 ||S(0)||/eta) "
        "re-derived"] = rt["verified"]
    sy = rt["symbols"]
    Tr_num = float(rt["T_r"].subs({sy["kv"]: kv, sy["mu0"]: mu0, sy["mu_max"]: mumax, sy["eta"]: eta,
                                   sy["S0"]: s0_norm}))
    # sliding phase: de = -gamma e
    t, t_r, e_r, g_ = sp.symbols("t t_r e_r gamma", positive=True)
    ef = sp.Function("e")
    e_sol = sp.dsolve(sp.Eq(ef(t).diff(t), -g_ * ef(t)), ef(t), ics={ef(t_r): e_r}).rhs
    e_ok = sp.simplify(e_sol - e_r * sp.exp(-g_ * (t - t_r))) == 0
    ids["sliding: S = 0 => e(t) = e(t_r) exp(-gamma (t - t_r))"] = e_ok
    t1 = sp.solve(sp.Eq(sp.exp(-g_ * t), sp.Rational(1, 100)), t)[0]
    t1_num = float(t1.subs(g_, gam))
    efold = float(1 / gam)
    frac_006 = float(sp.exp(-gam * sp.nsimplify(_CLAIMED_CONVERGENCE_S)))
    s_rate = kv * mu0 / mumax
    nums["convergence"] = {
        "gamma": float(gam), "e_fold_time_s": efold, "one_percent_time_s": t1_num,
        "e_fraction_left_at_0.06s": frac_006, "S_decay_rate_no_margin_per_s": s_rate,
        "V_decay_rate_no_margin_per_s": 2 * s_rate,
        "reaching_time_bound_s": Tr_num, "reaching_time_inputs": {"eta": eta, "S0_norm": s0_norm,
                                                                "mu_min_nominal": mu0, "mu_max": mumax},
        "reaching_time_formula": "T_r <= mu_max/(kv mu_min(M0)) * ln(1 + kv mu_min(M0) ||S(0)|| / eta)"}
    F.append(Finding(
        "Thm 1", "conditional" if (rt["verified"] and e_ok and main == 0) else "fails",
        "The closed loop is stable and the tracking error and its derivative converge to zero",
        "Re-derived: with k_i >= sup|rho_i| + eta (eta > 0), mu_min(M0) I <= M0, M <= mu_max I, the "
        "corrected (34) gives dV/dt <= -a V - b sqrt(V), a = 2 kv mu_min(M0)/mu_max, b = eta sqrt(2/mu_max); "
        "W = sqrt(V) obeys dW/dt <= -(a/2) W - b/2 whose comparison solution (dsolve) reaches 0 at "
        "T = (2/a) ln(1 + a W(0)/b); with W(0) <= sqrt(mu_max/2) ||S(0)|| this is the bound below "
        f"({'verified' if rt['verified'] else 'NOT verified'}). After reaching S = 0, de = -gamma e so "
        f"e(t) = e(t_r) exp(-gamma (t - t_r)) ({'dsolve verified' if e_ok else 'NOT verified'}). Numbers "
        f"({manipulator.name}, kp = {kp:g}, kv = {kv:g}): gamma = {float(gam):.6g} 1/s, e-folding time "
        f"{efold:.6g} s, 1 % time {t1_num:.6g} s; with mu_min(M0) = {mu0:.6g}, mu_max = {mumax:.6g} kg m^2: "
        f"||S(t)|| <= sqrt(mu_max/mu_min) ||S(0)|| exp(-{s_rate:.4g} t) without margin, and T_r <= "
        f"{Tr_num:.4g} s for "
        f"||S(0)|| = {s0_norm:g} rad/s, eta = {eta:g} N m.",
        corrected="Under u_ro = -k sign(S), kp = gamma kv, k_i >= sup_tube|rho_i| + eta_i, mu_min(M0) > 0: "
                  "S reaches 0 in T_r <= mu_max/(kv mu_min(M0)) ln(1 + kv mu_min(M0) ||S(0)||/min_i eta_i), "
                  "then e(t) = e(T_r) exp(-gamma (t - T_r)), gamma = kp/kv"))

    # the 0.06 s claim: on the sliding surface S = 0 the error obeys de = -gamma e exactly
    F.append(Finding(
        "Sec. 5", "fails" if frac_006 > 0.01 else "holds",
        f"The tracking error of the proposed controller converges to zero in about {_CLAIMED_CONVERGENCE_S} "
        "s",
        "Not implied by the (corrected) proof: once S = 0 the error obeys de = -gamma e exactly, so the "
        f"decay rate is gamma = kp/kv = {float(gam):.6g} 1/s (e-folding {efold:.6g} s, 1 % after "
        f"{t1_num:.6g} s). Counterexample: start on the surface, S(0) = 0 with e(0) = 1 rad: at t = "
        f"{_CLAIMED_CONVERGENCE_S} s, e = exp(-gamma * {_CLAIMED_CONVERGENCE_S}) = {frac_006:.4f} rad "
        f"({100 * frac_006:.1f} % left). With the paper's zero initial error e(0) = de(0) = 0, S(0) = 0 and "
        "V(0) = 0, so V non-increasing keeps S = 0 and then e(t) = e(0) exp(-gamma t) = 0 for all t: there "
        "is "
        "no transient to converge from in the ideal closed loop; a ~0.06 s transient can only come from what "
        "the proof does not cover (k below sup|rho|, discretisation/chattering, or a nonzero initial error, "
        "for which the rate is gamma).",
        corrected=f"After sliding, |e(t)| = |e(t_r)| exp(-gamma (t - t_r)) with gamma = {float(gam):.6g} 1/s "
                  f"(1 % in {t1_num:.4g} s); with e(0) = de(0) = 0 and k_i >= sup|rho_i| the error stays 0",
        residual=f"e(0.06 s)/e(0) = exp(-0.06 gamma) = {frac_006:.6g} (not ~0)",
        counterexample={"S0": [0.0] * n, "e0": [1.0] + [0.0] * (n - 1), "t": _CLAIMED_CONVERGENCE_S,
                        "e_at_t": [_f(frac_006)] + [0.0] * (n - 1)},
        residual_expr=sp.exp(-gam * sp.nsimplify(_CLAIMED_CONVERGENCE_S))))

    # ---- eq. (37): the printed C (two-link only) --------------------------------------------
    if n == 2:
        Mp, Cp = printed_coriolis_matrix(sd)
        point = {sd.sym("lc1"): sd.sym("l1"), sd.sym("lc2"): sd.sym("l2"), sd.sym("I1"): 0, sd.sym("I2"): 0}
        M_match = _z((sd.M.subs(point) - Mp).applyfunc(lambda x: sp.expand(sp.expand_trig(x))))
        ids["eq37: printed M == derived M with lc = l, I = 0"] = M_match
        Mdot_p = sp.Matrix(2, 2, lambda i, j: sum(sp.diff(Mp[i, j], sd.q[m]) * sd.dq[m] for m in range(2)))
        Np = Mdot_p - 2 * Cp
        x = sp.Matrix(sp.symbols("S1:3", real=True))
        quad = sp.expand((x.T * Np * x)[0, 0])
        # counterexample search over a few simple states
        cex = None
        thp = _numeric_theta(sd, manipulator)
        for q2 in (sp.pi / 2, sp.pi / 3):
            for dqv in ((0, 1), (1, 0), (1, 1)):
                for xv in ((1, 0), (0, 1), (1, 1)):
                    val = quad.subs(thp).subs({sd.q[1]: q2, sd.dq[0]: dqv[0], sd.dq[1]: dqv[1],
                                               x[0]: xv[0], x[1]: xv[1]})
                    val = sp.nsimplify(sp.simplify(val))
                    if cex is None and val != 0:
                        cex = {"q": [0.0, float(q2)], "dq": list(map(float, dqv)), "S": list(map(float, xv)),
                               "S^T (dM/dt - 2C) S": _f(val)}
        Cdq_diff = sp.expand(sp.expand_trig((Cp * sp.Matrix(sd.dq) - sd.C.subs(point) * sp.Matrix(sd.dq))))
        vec_same = _z(Cdq_diff)
        # the printed structure with b, z chosen so that C dq is right (b = z = m2 l1 l2 sin q2)
        h = sd.sym("m2") * sd.sym("l1") * sd.sym("l2") * sp.sin(sd.q[1])
        Cfix = sp.Matrix([[-2 * h * sd.dq[1], -h * sd.dq[1]], [h * sd.dq[0], 0]])
        fix_vec = _z((Cfix * sp.Matrix(sd.dq) - sd.C.subs(point) * sp.Matrix(sd.dq)).applyfunc(
            lambda y: sp.expand(sp.expand_trig(y))))
        quad_fix = sp.factor(sp.expand((x.T * (Mdot_p - 2 * Cfix) * x)[0, 0]))
        F.append(Finding(
            "37", "fails" if (quad != 0 and cex is not None) else "holds",
            "C(q, dq) = [[-2 b dq2, -z dq2], [b dq1, 0]], b = 2 m2 l1 l2 sin q2, z = m1 l1 l2 sin q2",
            "The printed M of (37) equals the derived M with lc = l, I = 0 "
            f"({'verified' if M_match else 'NOT verified'}). "
            f"With the printed C, S^T (dM/dt - 2C) S = {sp.factor(quad)} (computed) is not identically "
            "zero, so "
            "step (20) fails for it. Counterexample on " + manipulator.name
            + f": {cex}. The printed Coriolis "
            f"vector C dq also {'equals' if vec_same else 'differs from'} the Christoffel one "
            "(difference "
            f"{'0' if vec_same else str(sp.factor(Cdq_diff[0])) + ', ' + str(sp.factor(Cdq_diff[1]))}). "
            "Even with b = z = m2 l1 l2 sin q2 (the printed structure made to give the right C dq: "
            f"{'verified' if fix_vec else 'NOT verified'}) S^T (dM/dt - 2C) S = {quad_fix} != 0: eq. (20) "
            "needs "
            "the Christoffel factorisation, not just the right Coriolis vector. Consistent with "
            "reports/model-audit.md (same S^T N S and counterexample). The proof must use the Christoffel C.",
            corrected="C = h [[-dq2, -(dq1 + dq2)], [dq1, 0]], h = m2 l1 l2 sin q2 (Christoffel, lc = l), "
                      "for which dM/dt - 2C is skew-symmetric",
            residual="S^T (dM/dt - 2C_printed) S = " + str(sp.factor(quad)),
            counterexample=cex,
            residual_expr=quad))

    order = {"10": 10, "13": 13, "15": 15, "16": 16, "17": 17, "18": 18, "19": 19, "20": 20, "21": 21,
             "22": 22, "23": 23, "24": 24, "25": 25, "26": 26, "27": 27, "28": 28, "29": 29, "30": 30,
             "31": 31, "32": 32, "33": 33, "34 (k > rho)": 33.5, "34": 34, "35": 35, "Thm 1": 35.5,
             "Sec. 5": 36, "37": 37}
    F.sort(key=lambda f: order.get(f.equation, 99))
    timings["total_s"] = time.perf_counter() - t_start
    return ProofAuditResult(n, F, nums, ids, timings["total_s"], timings)


# ----------------------------------------------------------------------------------------------
# Rendering
# ----------------------------------------------------------------------------------------------
def format_table(result: ProofAuditResult, *, width: int = 100) -> str:
    """Readable plain-text table of the findings (deterministic)."""
    import textwrap

    lines = [f"Audit of the paper's Lyapunov proof (Theorem 1, eqs. 8-35), n = {result.n} links",
             f"{'eq':<14}{'status':<13}statement"]
    lines.append("-" * width)
    for f in result.findings:
        st = textwrap.wrap(f.statement, width - 27) or [""]
        lines.append(f"{f.equation:<14}{f.status:<13}{st[0]}")
        lines += [" " * 27 + s for s in st[1:]]
        if f.corrected:
            cw = textwrap.wrap("corrected: " + f.corrected, width - 27)
            lines += [" " * 27 + s for s in cw]
    lines.append("-" * width)
    counts = {s: sum(f.status == s for f in result.findings) for s in STATUSES}
    lines.append(", ".join(f"{v} {k}" for k, v in counts.items())
                 + f"; corrected proof identities verified: {sum(result.identities.values())}/"
                 f"{len(result.identities)}")
    c = result.numbers.get("convergence", {})
    if c:
        lines.append(f"gamma = {c['gamma']:.6g} 1/s; e-folding {c['e_fold_time_s']:.4g} s; 1 % after "
                     f"{c['one_percent_time_s']:.4g} s; reaching-time bound "
                     f"{c['reaching_time_bound_s']:.4g} s "
                     f"(||S(0)|| = {c['reaching_time_inputs']['S0_norm']:g}, eta = "
                     f"{c['reaching_time_inputs']['eta']:g})")
    return "\n".join(lines)


def _md(s: str) -> str:
    return s.replace("|", "\\|")


def render_markdown(results, *, command: str = "python derivations/proof_audit.py") -> str:
    """Markdown report (``reports/proof-audit.md``) for one or more audit results (first = main)."""
    results = list(results) if isinstance(results, (list, tuple)) else [results]
    main = results[0]
    out = ["# Audit of the paper's Lyapunov proof (Theorem 1)", "",
           f"Generated by `{command}` from `rctc.audit.audit_proof` — every verdict is the result of a "
           "SymPy computation run by that command (the tests re-run them). Paper: Ahmed, Mary, Jasim, "
           "*Robust Computed Torque Control for Uncertain Robotic Manipulators*, eqs. 8–37.", "",
           "Conventions: `e = q - q_d` (9), `S = gamma e + de` (14), `dq_r = dq_d + gamma (q_d - q)` (15); "
           "plant eq. (1) **with** `tau_d`; matrix identities derived with generic n×n symbols; "
           "`dM/dt - 2C` skew proved on the derived model. A status judges the printed statement as a claim "
           "about the closed loop; the *step* column says whether it follows from the previous line.", ""]
    head = "| eq | " + " | ".join(f"n = {r.n}" for r in results) + " | step | statement | corrected |"
    out += ["## Summary", "", head, "|" + "---|" * (len(results) + 4)]
    for f in main.findings:
        cells = []
        for r in results:
            try:
                cells.append(f"**{r.finding(f.equation).status}**")
            except KeyError:
                cells.append("—")
        out.append(f"| {f.equation} | " + " | ".join(cells)
                   + f" | {_md(f.step or '')} | {_md(f.statement)} | {_md(f.corrected or '')} |")
    out += ["", "## Findings (n = %d)" % main.n, ""]
    for f in main.findings:
        out += [f"### eq. {f.equation} — {f.status}", "", f"*Printed:* `{f.statement}`", "",
                _md(f.detail), ""]
        if f.corrected:
            out += [f"*Corrected:* `{f.corrected}`", ""]
        if f.residual:
            out += [f"*Residual:* `{f.residual}`", ""]
        if f.counterexample:
            out += [f"*Counterexample:* `{json.dumps(_jsonable(f.counterexample))}`", ""]
    out += ["## Identities the corrected proof rests on", ""]
    for r in results:
        out += [f"n = {r.n}:", ""]
        out += [f"- {'✔' if v else '✘'} {_md(k)}" for k, v in r.identities.items()]
        out.append("")
    out += ["## Numbers", "", "```json", json.dumps(_jsonable(main.numbers), indent=2, sort_keys=True),
            "```", ""]
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------
# CLI: rctc audit [--json FILE] [--n N]
# ----------------------------------------------------------------------------------------------
def add_audit_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rctc audit``."""
    parser.add_argument("--n", type=int, default=2, metavar="N",
                        help="number of links of the planar model to audit (default 2, the paper's arm)")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="write {\"findings\": [...]} (plus numbers and identities) to FILE")
    parser.add_argument("--strict", action="store_true",
                        help="exit 1 if any printed step fails (default: exit 1 only if the corrected "
                             "proof could not be verified)")


def run_audit(args) -> int:
    """Run ``rctc audit``: print the table, optionally write JSON.

    Exit code 0 when every identity of the corrected proof is verified (1 otherwise, or with
    ``--strict`` when a printed step fails); bad input raises :class:`InputError` (exit 2).
    """
    n = getattr(args, "n", 2)
    result = audit_proof(n)
    path = getattr(args, "json", None)
    if path:  # written before printing, so a closed stdout cannot lose it
        p = Path(path)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps(result.to_dict(), indent=2, sort_keys=False) + "\n")
        except OSError as exc:
            raise InputError("--json", "a writable file path", str(path), str(exc)) from None
    print(format_table(result))
    if path:
        print(f"wrote {path}")
    if not result.corrected_proof_verified:
        return 1
    if getattr(args, "strict", False) and any(f.status == "fails" for f in result.findings):
        return 1
    return 0
