"""Generic symbols of a Lyapunov proof of robust computed-torque control (any number of joints).

Conventions: ``e = q - q_d``, ``S = gamma e + de``, ``dq_r = dq_d + gamma (q_d - q)``; the plant
``M(q) ddq + C(q, dq) dq + F(dq) + G(q) + tau_d = tau`` and the law
``tau = M0 (ddq_d - kp e - kv de) + C0 dq + F0 + G0 + s k sign(S)`` (``s`` the sign of the
robust term).  All model quantities are generic ``n x n`` / ``n``-vector symbols, so identities
proved here do not depend on a particular arm; the only manipulator property used,
``dM/dt = C + C^T``, is proved on a derived model by :func:`rctc.audit.identities.christoffel_skew`.

Units: SI (rad, rad/s, N m, kg m², s).

References
----------
Slotine & Li, *Applied Nonlinear Control*, Sections 7.1 (sliding surface, reaching condition)
and 9.1 (skew symmetry of ``dM/dt - 2C``).
"""
from __future__ import annotations

import sympy as sp

__all__ = ["ProofWorkspace"]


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

        # error, sliding variable and reference velocity
        self.e = self.q - self.qd
        self.de = self.dq - self.dqd
        self.dde = self.ddq - self.ddqd
        self.S = self.gamma * self.e + self.de
        self.dq_r = self.dqd + self.gamma * (self.qd - self.q)
        self.ddq_r = self.ddt(self.dq_r)
        self.dS = self.ddt(self.S)
        self.V = (self.S.T * self.M * self.S)[0, 0] / 2                   # Lyapunov candidate
        self.christoffel = {self.Mdot[i, j]: self.C[i, j] + self.C[j, i]
                            for i in range(n) for j in range(n)}          # dM/dt = C + C^T
        self.eq30 = {self.kp: self.gamma * self.kv}
        # CTC part and robust part of the law (the sign s of the robust term as a symbol)
        self.u_ctc = self.M0 * (self.ddqd - self.kp * self.e - self.kv * self.de) \
            + self.C0 * self.dq + self.F0 + self.G0
        self.k_sign_S = sp.Matrix([self.k[i] * self.sigma[i] for i in range(n)])
        # the mismatch without the disturbance (``rho_printed``) and the complete one (with tau_d)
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
        """Robust term ``s * k sign(S)``; the stabilising sign is ``s = -1``."""
        return (self.s if s is None else s) * self.k_sign_S

    def law(self, s=None):
        """``tau = u_CTC + u_ro``."""
        return self.u_ctc + self.u_ro(s)

    def plant_tau(self):
        """``tau`` from the plant, with the disturbance."""
        return self.M * self.ddq + self.C * self.dq + self.F + self.G + self.tau_d

    def closed_loop(self, s=None) -> dict:
        """Substitution that imposes the closed loop: ``tau = law`` and the plant solved for ``tau_d``."""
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
        """``dV/dt`` along the closed loop as an expression free of ``ddq`` (``M ddq`` from the plant)."""
        key = ("vcl", s)
        if key not in self._cache:
            Mddq = self.law(s) - self.C * self.dq - self.F - self.G - self.tau_d
            self._cache[key] = sp.expand(self.dot(self.S, Mddq - self.M * self.ddq_r + self.C * self.S))
        return self._cache[key]

    def vdot_corrected(self):
        """The corrected ``dV/dt``: ``-kv S^T M0 S - sum_i k_i sign(S_i) S_i - S^T rho`` (rho with tau_d)."""
        return sp.expand(-self.kv * self.dot(self.S, self.M0 * self.S)
                         - self.dot(self.S, self.k_sign_S) - self.dot(self.S, self.rho))

    def reduce(self, expr, s=None, *, eq30=False):
        """Impose the closed loop (and ``kp = gamma kv`` if asked) and expand."""
        out = expr.subs(self.closed_loop(s))      # expr: a SymPy expression or matrix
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

