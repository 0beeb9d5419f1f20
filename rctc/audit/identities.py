"""Identities a robust-CTC Lyapunov proof rests on, proved for a derived model (any ``n``).

- :func:`christoffel_skew`: ``dM/dt - 2C`` is skew-symmetric for the Christoffel ``C``;
- :func:`reaching_time_derivation`: the finite reaching-time bound of the sliding variable,
  derived symbolically (the comparison ODE solved by ``dsolve``).  The *numeric* bound of a
  certified problem is :func:`rctc.lmi.reaching_time_bound`; this one is its derivation.

References
----------
Slotine & Li, *Applied Nonlinear Control*, Sections 7.1 and 9.1.
"""
from __future__ import annotations

import time

import sympy as sp

__all__ = ["christoffel_skew", "reaching_time_derivation", "trig_zero"]


def trig_zero(expr) -> bool:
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
    skew = all(trig_zero(N[i, j] + N[j, i]) for i in range(n) for j in range(i, n))
    x = sp.Matrix(sp.symbols(f"x1:{n + 1}", real=True))
    quad = trig_zero((x.T * N * x)[0, 0])
    return {"skew": skew, "quadratic_form_zero": quad, "seconds": time.perf_counter() - t0}


def reaching_time_derivation():
    """Derive the finite reaching-time bound symbolically.

    With ``V = S^T M S / 2``, ``mu_min I <= M <= mu_max I``, ``M0 >= mu0 I`` and gains
    ``k_i >= sup|rho_i| + eta`` the corrected Lyapunov derivative gives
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


