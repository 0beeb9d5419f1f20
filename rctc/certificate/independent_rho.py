"""The verifier's own rigorous re-evaluation of a recorded rho partition (``rctc verify``).

:func:`partition_upper_bounds` recomputes the per-joint upper bounds ``U_i >= sup |rho_i|`` of a
certificate from the recorded partition (the tree codes of :func:`rctc.bound.bound_mismatch`)
using nothing of the generator's code path: not :mod:`rctc.model.planar`, :mod:`rctc.bound.engine`,
:mod:`rctc.model.program` or :mod:`rctc.problem.core`.  It uses

* its own Lagrangian (:func:`rctc.certificate.independent.chain_dynamics`: COM velocities -> kinetic
  energy -> ``M``, Christoffel ``C``, ``G = dP/dq``);
* the resolved config dict (as stored in a certificate) for every number;
* the safe trajectory parser :func:`rctc.expr.parse_expression` and its own SymPy
  differentiation;
* python-flint ``arb`` ball arithmetic (outward rounded) through ``sympy.lambdify`` with a printer
  of its own: rationals become exact ``arb`` quotients, ``pi`` is ``arb.pi()``, a SymPy ``Float``
  becomes a ball containing both its decimal repr and its binary value; every numeric constant of
  the config enters as an exact ``arb`` of its float.

What is bounded (DESIGN.md, "Closed loop")::

    rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0),
    q = q_d + e, dq = dq_d + de, dq_r = dq_d - gamma e, ddq_r = ddq_d - gamma de,
    F_i = v_i dq_i + p_i sigma_i  (shared sign sigma_i in sgn(dq_i)),  |tau_d,i| <= d_i.

The partition's dims are ``z = (t, x_N, e, de)`` with ``x_N`` some uncertain parameters.  Of the
other uncertain parameters, those in which rho is *jointly affine* (all second derivatives
vanish -- decided here with SymPy) enter exactly: ``sup |rho_i| = |f_i(z)| + sum_k |a_ik(z)| r_k``
with ``f_i = rho_i`` at the box centre ``c`` of those parameters, ``a_ik = d rho_i / d x_k`` and
``r_k`` the half-widths; the rest are appended as extra box dimensions (enclosed as intervals, and
split when refining).  On a box ``Z`` every ``f_i, a_ik`` is enclosed by the centred form
``f(z_c) + grad f(Z) (Z - z_c)``; ``sigma_i`` is ``+1``/``-1`` where the enclosure of ``dq_i`` on
``Z`` has one sign and ``[-1, 1]`` otherwise; ``tau_d`` adds ``d_i``.

Face tokens of the code (the objective is monotone in ``z_j`` on the box) are re-proved with this
module's own derivative enclosures (every term's enclosure has one sign, ``sigma_i`` is fixed,
and the enclosure of ``dh_i/dz_j`` has the claimed sign); where a proof fails the box itself is
bounded and its subtree skipped -- an edited code can only make the result larger.

Two-norm: not re-evaluated (``two_norm`` is ``None``); the verdict needs the per-joint bounds only.
"""
from __future__ import annotations

import functools
import sys
from types import SimpleNamespace

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from rctc.certificate.independent import chain_dynamics, names_for
from rctc.errors import InputError, NumericalError
from rctc.expr import T as _T
from rctc.expr import parse_expression

__all__ = ["partition_upper_bounds"]

#: preference order when the jointly-affine parameter set is chosen greedily
#: expand the mechanical part of rho before differentiating for chains of up to this many links
#: (the expanded polynomial form reproduces the generator's enclosures to ~1e-11 on the paper and
#: light-payload partitions); longer chains keep the Lagrangian's structure (within 2e-5 of it
#: there, and 5x faster to build for 3 links).  Both are rigorous: the same function in arb.
_EXPAND_UP_TO = 2
_AFFINE_ORDER = ("m", "I", "v", "p", "g", "lc", "l")


def _kind(name: str) -> str:
    for k in ("lc", "m", "l", "I", "v", "p"):
        if name.startswith(k) and name[len(k):].isdigit():
            return k
    return name


# ----------------------------------------------------------------------------------------------
# SymPy -> arb code printer
# ----------------------------------------------------------------------------------------------
class _ArbPrinter(PythonCodePrinter):
    """Prints SymPy expressions as Python code over python-flint ``arb`` (helpers in ``_NS``)."""

    def _print_Integer(self, e):
        return f"_A({int(e.p)})"

    def _print_Rational(self, e):
        return f"(_A({int(e.p)})/_A({int(e.q)}))"

    def _print_Half(self, e):
        return "(_A(1)/_A(2))"

    def _print_Float(self, e):
        return f"_FLT({repr(str(e))}, {repr(float(e))})"

    def _print_Pi(self, e):
        return "_PI()"

    def _print_Exp1(self, e):
        return "_E()"

    def _print_Pow(self, e, rational=False):
        b, x = e.as_base_exp()
        base = self._print(b)
        if x.is_Integer:
            k = int(x)
            if k >= 0:
                return f"_IPOW({base}, {k})"
            return f"(_A(1)/_IPOW({base}, {-k}))"
        if x == sp.Rational(1, 2):
            return f"_SQRT({base})"
        return f"_POW({base}, {self._print(x)})"

    def _print_Function(self, e):
        name = type(e).__name__
        if name in _FUNCS:
            return f"_F_{name}({', '.join(self._print(a) for a in e.args)})"
        raise InputError("trajectory.q_d", "expressions of elementary functions the verifier encloses",
                         str(e), f"function {name!r} is not supported by the independent re-check")

    _print_sin = _print_cos = _print_tan = _print_exp = _print_log = _print_Function
    _print_asin = _print_acos = _print_atan = _print_sinh = _print_cosh = _print_tanh = _print_Function

    _print_sign = _print_Function   # (d/dx |x|): not enclosed here -> InputError
    _print_Piecewise = _print_Function
    _print_Heaviside = _print_Function
    _print_DiracDelta = _print_Function

    def _print_Abs(self, e):
        return f"abs(_A({self._print(e.args[0])}))"

    def emptyPrinter(self, e):  # anything unknown is refused (never evaluated as a float)
        raise InputError("trajectory.q_d", "expressions the verifier can enclose", str(e))


def _arb():
    from flint import arb
    return arb


def _A(x):
    arb = _arb()
    return x if isinstance(x, arb) else arb(x)


def _ipow(x, k: int):
    """``x**k`` for an integer ``k >= 0`` (arb's ``**`` is NaN for a ball containing 0)."""
    x = _A(x)
    if k == 0:
        return _A(1)
    if k == 1:
        return x
    if x > 0 or x < 0:
        return x ** k
    m = x.abs_upper() ** k
    return _A(0).union(m) if k % 2 == 0 else (-m).union(m)


def _flt(text: str, value: float):
    """A ball containing both the decimal ``text`` and the binary ``value`` of a SymPy Float."""
    arb = _arb()
    return arb(text).union(arb(value))


_FUNCS = ("sin", "cos", "tan", "exp", "log", "asin", "acos", "atan", "sinh", "cosh", "tanh")


def _namespace() -> dict:
    arb = _arb()
    ns = {"_A": _A, "_FLT": _flt, "_PI": arb.pi, "_E": lambda: arb(1).exp(),
          "_IPOW": _ipow, "_SQRT": lambda x: _A(x).sqrt(), "_POW": lambda x, y: _A(x) ** _A(y)}
    for f in _FUNCS:
        ns[f"_F_{f}"] = (lambda name: (lambda x: getattr(_A(x), name)()))(f)
    return ns


def _lambdify_arb(args, exprs):
    return sp.lambdify(args, exprs, modules=[_namespace()], printer=_ArbPrinter, cse=True)


# ----------------------------------------------------------------------------------------------
# Symbolic rho from the verifier's own Lagrangian (cached per structure)
# ----------------------------------------------------------------------------------------------
class _Structure:
    pass


def _parse_trajectory(exprs: tuple) -> list:
    out = []
    for i, s in enumerate(exprs):
        ex = parse_expression(s, field=f"trajectory.q_d[{i}]")
        out.append(ex)
    return out, _T


def _rho_expressions(n: int, unc: set, tied: tuple) -> SimpleNamespace:
    """rho_i as SymPy expressions in the verifier's own symbols (DESIGN.md)::

        rho = M ddq_r + C dq_r + G - (M0 ddq_d + C0 dq + G0) + (v - v0) dq + (p - p0) sigma

    with ``q = q_d + e``, ``dq = dq_d + de``, ``dq_r = dq_d - gamma e``, ``ddq_r = ddq_d - gamma de``;
    true parameters ``X_nm`` (uncertain), ``R_i l_i`` (tied ``lc_i``) or nominal ``N_nm``.
    """
    cd = chain_dynamics(n)
    names = names_for(n)
    th = dict(zip(names, cd.theta, strict=True))
    X = {nm: sp.Symbol(f"X_{nm}", real=True) for nm in unc}
    N = {nm: sp.Symbol(f"N_{nm}", real=True) for nm in names}
    R = {i: sp.Symbol(f"R_{i}", real=True) for i in tied}
    Kg = sp.Symbol("K_gamma", real=True)

    def true_value(nm):
        if nm in unc:
            return X[nm]
        if nm.startswith("lc") and int(nm[2:]) in tied:
            return R[int(nm[2:])] * true_value(f"l{nm[2:]}")
        return N[nm]

    true = {th[nm]: true_value(nm) for nm in names}
    nom = {th[nm]: N[nm] for nm in names}
    sym = SimpleNamespace(**{k: sp.symbols(f"{p}1:{n + 1}", real=True) for k, p in (
        ("e", "E"), ("de", "DE"), ("s", "S"), ("qd", "QD"), ("dqd", "DQD"), ("ddqd", "DDQD"),
        ("d3qd", "D3QD"))})
    e, de, qd, dqd, ddqd = sym.e, sym.de, sym.qd, sym.dqd, sym.ddqd
    st = {cd.q[i]: qd[i] + e[i] for i in range(n)}
    st.update({cd.dq[i]: dqd[i] + de[i] for i in range(n)})
    dq = [dqd[i] + de[i] for i in range(n)]
    dqr = sp.Matrix([dqd[i] - Kg * e[i] for i in range(n)])
    ddqr = sp.Matrix([ddqd[i] - Kg * de[i] for i in range(n)])

    def at(A, vals):
        rep = dict(st)
        rep.update(vals)
        return A.xreplace(rep)

    Mt, Ct, Gt = at(cd.M, true), at(cd.C, true), at(cd.G, true)
    M0, C0, G0 = at(cd.M, nom), at(cd.C, nom), at(cd.G, nom)
    rho_mech = Mt * ddqr + Ct * dqr + Gt - (M0 * sp.Matrix(ddqd) + C0 * sp.Matrix(dq) + G0)
    rho = []
    for i in range(n):
        v_t, v_0 = true_value(f"v{i + 1}"), N[f"v{i + 1}"]
        p_t, p_0 = true_value(f"p{i + 1}"), N[f"p{i + 1}"]
        # friction mismatch kept factored: (v - v0) dq + (p - p0) sigma (no cancellation in arb)
        rho.append((sp.expand(rho_mech[i]) if n <= _EXPAND_UP_TO else rho_mech[i])
                   + (v_t - v_0) * dq[i] + (p_t - p_0) * sym.s[i])
    return SimpleNamespace(rho=rho, X=X, N=N, R=R, Kg=Kg, names=names, sym=sym)


def _jointly_affine(rho, others: tuple, X: dict) -> tuple[list, list]:
    """Split ``others`` into parameters entering every rho_i jointly affinely (greedy in
    :data:`_AFFINE_ORDER`, decided exactly by second derivatives) and the rest (intervals)."""
    order = sorted(others, key=lambda nm: (_AFFINE_ORDER.index(_kind(nm)) if _kind(nm) in _AFFINE_ORDER
                                           else 99, nm))
    lin: list = []
    for nm in order:
        ok = all(sp.expand(sp.diff(r, X[nm], X[k])) == 0 for k in lin + [nm] for r in rho)
        if ok:
            lin.append(nm)
    lin = [nm for nm in others if nm in lin]
    return lin, [nm for nm in others if nm not in lin]


@functools.lru_cache(maxsize=16)
def _structure(n: int, exprs: tuple, nl: tuple, others: tuple, tied: tuple) -> _Structure:
    """rho's value and gradient programs for one structure.

    ``nl``: uncertain parameters that are partition dims; ``others``: the remaining uncertain
    parameters (split here into jointly-affine and interval ones); ``tied``: links ``i`` with
    ``lc_i = R_i l_i``.
    """
    rx = _rho_expressions(n, set(nl) | set(others), tied)
    rho, X, sym = rx.rho, rx.X, rx.sym
    qd, dqd, ddqd, d3qd = sym.qd, sym.dqd, sym.ddqd, sym.d3qd
    lin, extra = _jointly_affine(rho, others, X)

    # box dimensions: t, x_N, e, de, then the extra (interval) parameters
    zsyms = [None] + [X[nm] for nm in nl] + list(sym.e) + list(sym.de) + [X[nm] for nm in extra]

    def grad(ex):
        g = [sum((sp.diff(ex, qd[i]) * dqd[i] + sp.diff(ex, dqd[i]) * ddqd[i]
                  + sp.diff(ex, ddqd[i]) * d3qd[i] for i in range(n)), sp.Integer(0))]
        g += [sp.diff(ex, z) for z in zsyms[1:]]
        return g

    const = [rx.Kg] + [rx.N[nm] for nm in rx.names] + [rx.R[i] for i in tied]
    args = list(qd) + list(dqd) + list(ddqd) + list(d3qd) + [X[nm] for nm in nl] + list(sym.e) \
        + list(sym.de) + [X[nm] for nm in extra] + [X[nm] for nm in lin] + list(sym.s) + const
    st_ = _Structure()
    st_.n, st_.lin, st_.extra, st_.nl = n, lin, extra, list(nl)
    st_.D_full = len(zsyms)
    st_.joint = []
    for i in range(n):
        vals = [rho[i]]
        lin_i = []
        for k, nm in enumerate(lin):
            a = sp.diff(rho[i], X[nm])
            if a != 0:
                vals.append(a)
                lin_i.append(k)
        grads = [g for v in vals for g in grad(v)]
        # which sigma enter rho_i (all must be fixed for a monotonicity proof)
        sig_i = [j for j in range(n) if rho[i].has(sym.s[j])]
        st_.joint.append((_lambdify_arb(args, vals), _lambdify_arb(args, grads), lin_i, sig_i, len(vals)))
    ex, tsym = _parse_trajectory(exprs)
    d1 = [sp.diff(x, tsym) for x in ex]
    d2 = [sp.diff(x, tsym) for x in d1]
    d3 = [sp.diff(x, tsym) for x in d2]
    st_.traj = _lambdify_arb([tsym], list(ex) + d1 + d2 + d3)
    return st_


# ----------------------------------------------------------------------------------------------
# numbers from the config
# ----------------------------------------------------------------------------------------------
def _float_up(x) -> float:
    return float(np.nextafter(float(x.upper()), np.inf))


def _iv(lo: float, hi: float):
    arb = _arb()
    return arb(lo) if lo == hi else arb(lo).union(arb(hi))


def _req(d, key, field):
    if not isinstance(d, dict) or key not in d:
        raise InputError(field, "present", None)
    return d[key]


def _floats(x, field, shape=None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "numbers", x) from None
    if shape is not None and a.shape != shape:
        raise InputError(field, f"an array of shape {shape}", x)
    if not np.all(np.isfinite(a)):
        raise InputError(field, "finite numbers", x)
    return a


class _Evaluator:
    """arb bound of one joint's objective on boxes (dims: the partition's, then extra params)."""

    def __init__(self, st, cfg_nums, joint):
        self.st = st
        self.n = st.n
        self.i = joint
        self.fval, self.fgrad, self.lin_i, self.sig_i, self.nv = st.joint[joint]
        self.c = cfg_nums
        self.boxes = 0

    def enclose(self, lo, hi):
        """Enclosures of (f_i, a_ik...) on the box, gradients, sigma fixed flag."""
        arb = _arb()
        n = self.n
        self.boxes += 1
        D = len(lo)
        zc = np.minimum(np.maximum(0.5 * (lo + hi), lo), hi)
        Z = [_iv(float(a), float(b)) for a, b in zip(lo, hi, strict=True)]
        zca = [arb(float(x)) for x in zc]
        dev = [Z[j] - zca[j] for j in range(D)]
        tr_c = list(self.st.traj(zca[0]))
        tr_Z = list(self.st.traj(Z[0]))
        # sigma from the enclosure of dq_i = dq_d,i(t) + de_i on the box (natural and centred forms)
        jde = 1 + len(self.st.nl) + n
        S, fixed = [], []
        for i in range(n):
            nat = tr_Z[n + i] + Z[jde + i]
            cen = tr_c[n + i] + zca[jde + i] + tr_Z[2 * n + i] * dev[0] + dev[jde + i]
            if nat > 0 or cen > 0:
                S.append(arb(1)), fixed.append(True)
            elif nat < 0 or cen < 0:
                S.append(arb(-1)), fixed.append(True)
            else:
                S.append(arb(0, 1)), fixed.append(False)
        zp_c = zca[1:]
        zp_Z = Z[1:]
        V = self.fval(*(tr_c[:4 * n] + zp_c + self.c["x_lin_c"] + S + self.c["const"]))
        G = self.fgrad(*(tr_Z[:4 * n] + zp_Z + self.c["x_lin_c"] + S + self.c["const"]))
        enc = []
        for o in range(self.nv):
            x = _A(V[o])
            for j in range(D):
                g = G[o * D + j]
                if not (isinstance(g, int) and g == 0):
                    x = x + g * dev[j]
            enc.append(x)
        return enc, G, all(fixed[j] for j in self.sig_i)

    def bound_from(self, enc):
        r = self.c["r_lin"]
        u = enc[0].abs_upper()
        for o, k in enumerate(self.lin_i, start=1):
            u = u + enc[o].abs_upper() * r[k]
        return (u + self.c["d"][self.i]).upper()

    def bound(self, lo, hi):
        enc, G, _ = self.enclose(lo, hi)
        return self.bound_from(enc), enc, G

    def scores(self, enc, G, lo, hi):
        """Widest-scaled split scores: rad_j * sum_terms w |grad_j| (only choose a direction)."""
        D = len(lo)
        rad = 0.5 * (hi - lo)
        r = self.c["r_lin"]
        w = [1.0] + [float(r[k].upper()) for k in self.lin_i]
        sc = np.zeros(D)
        for o in range(self.nv):
            for j in range(D):
                g = G[o * D + j]
                sc[j] += w[o] * float(_A(g).abs_upper())
        return sc * rad

    def monotone_all(self, lo, hi, faces) -> bool:
        arb = _arb()
        D = len(lo)
        enc, G, fixed = self.enclose(lo, hi)
        if not fixed:
            return False
        r = self.c["r_lin"]
        w = [arb(1)] + [r[k] for k in self.lin_i]
        for j, side in faces:
            dh = arb(0)
            for o in range(self.nv):
                g = G[o * D + j]
                if isinstance(g, int) and g == 0:
                    continue
                if enc[o] > 0:
                    dh = dh + w[o] * g
                elif enc[o] < 0:
                    dh = dh - w[o] * g
                else:
                    return False
            if not (dh > 0 if side == 1 else dh < 0):
                return False
        return True


def _split(lo, hi, d):
    """The two halves of the box ``[lo, hi]`` bisected along dimension ``d``."""
    mid = 0.5 * (lo[d] + hi[d])
    llo, lhi, rlo, rhi = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    lhi[d] = mid
    rlo[d] = mid
    return (llo, lhi), (rlo, rhi)


class _CodeWalker:
    """Walks a recorded preorder partition code over its first ``D`` dimensions and bounds each
    leaf with the evaluator ``ev`` (tokens: ``-1`` leaf, ``0..D-1`` split along that dimension,
    ``D..3D-1`` a monotone face ``divmod(tok - D, 2) = (dim, side)``)."""

    def __init__(self, ev, code, D: int, target, budget: dict):
        self.ev, self.code, self.D = ev, code, D
        self.target, self.budget = target, budget
        self.pos = 0
        self.refined = 0

    def _next(self) -> int:
        if self.pos >= len(self.code):
            raise InputError("partition.trees", "a complete preorder code", "truncated code")
        tok = self.code[self.pos]
        self.pos += 1
        return tok

    def skip(self) -> None:
        """Skip one complete subtree of the code."""
        D = self.D
        need = 1
        while need:
            tok = self._next()
            if tok == -1:
                need -= 1
            elif 0 <= tok < D:
                need += 1
            elif not (D <= tok < 3 * D):
                raise InputError("partition.trees", f"tokens in -1..{3 * D - 1}", tok)

    def leaf(self, lo, hi):
        """Bound of a leaf; refined (bisected) while above target and budget remains."""
        ev, target, budget = self.ev, self.target, self.budget
        v, enc, G = ev.bound(lo, hi)
        if target is None or v <= target:
            return v
        work = [(lo, hi, v, enc, G)]
        best = None
        while work:
            blo, bhi, bv, benc, bG = work.pop()
            if bv <= target or self.refined + 2 > budget["left"]:
                best = bv if best is None else best.max(bv)
                continue
            sc = ev.scores(benc, bG, blo, bhi)
            d = int(np.argmax(sc))
            if not (bhi[d] > blo[d]) or not sc[d] > 0:
                best = bv if best is None else best.max(bv)
                continue
            (alo, ahi), (clo, chi) = _split(blo, bhi, d)
            budget["left"] -= 2
            self.refined += 2
            va, ea, Ga = ev.bound(alo, ahi)
            vc, ec, Gc = ev.bound(clo, chi)
            work.append((clo, chi, vc, ec, Gc))
            work.append((alo, ahi, va, ea, Ga))
        # the union of the children covers the box; both the box's own bound and the children's
        # maximum are upper bounds: keep the smaller
        return best if best < v else v

    def _face(self, lo, hi, tok, depth):
        """A run of face tokens: restrict to the faces if ``ev`` proves monotonicity there, else
        skip the subtree and bound the whole box as a leaf."""
        D, code = self.D, self.code
        toks = [tok]
        while self.pos < len(code) and D <= code[self.pos] < 3 * D:
            toks.append(code[self.pos])
            self.pos += 1
        faces = [divmod(tk - D, 2) for tk in toks]
        if len({j for j, _ in faces}) == len(faces) and self.ev.monotone_all(lo, hi, faces):
            flo, fhi = lo.copy(), hi.copy()
            for j, side in faces:
                if side:
                    flo[j] = hi[j]
                else:
                    fhi[j] = lo[j]
            return self.node(flo, fhi, depth + 1)
        self.skip()
        return self.leaf(lo, hi)

    def node(self, lo, hi, depth):
        """Upper bound over the box ``[lo, hi]`` of the subtree starting at the current token."""
        D = self.D
        if depth > 2000:
            raise InputError("partition.trees", "a tree of depth <= 2000", depth)
        tok = self._next()
        if tok == -1:
            return self.leaf(lo, hi)
        if 0 <= tok < D:
            (a_lo, a_hi), (b_lo, b_hi) = _split(lo, hi, tok)
            va = self.node(a_lo, a_hi, depth + 1)
            vb = self.node(b_lo, b_hi, depth + 1)
            return va.max(vb)
        if D <= tok < 3 * D:
            return self._face(lo, hi, tok, depth)
        raise InputError("partition.trees", f"tokens in -1..{3 * D - 1}", tok)


def _evaluate_code(ev, code, lo0, hi0, D, *, target, budget):
    """Bound over [lo0, hi0] (extended box) from a preorder code over its first D dims;
    returns ``(bound, number of refinement evaluations)``."""
    walker = _CodeWalker(ev, code, D, target, budget)
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 20000))
    try:
        v = walker.node(np.array(lo0, dtype=float), np.array(hi0, dtype=float), 0)
    finally:
        sys.setrecursionlimit(old)
    if walker.pos != len(code):
        raise InputError("partition.trees", "a complete preorder code", "trailing tokens")
    return v, walker.refined


def partition_domain(config: dict, partition: dict, n: int, unc: dict):
    """The format checks of a recorded partition shared by both verifier re-checks (planar and
    URDF): ``dims`` is ``['t', <distinct uncertain parameters>, e1..en, de1..den]``, the tube radii
    are finite and non-negative, and the domain box contains time x the parameters' ranges x the
    tube.  Returns a namespace ``dims, nl`` (the split parameters), ``D, e_max, de_max, lo, hi``
    (the recorded domain), ``need_lo, need_hi`` (the true domain) and ``tail`` (the tube dims)."""
    dims = _req(partition, "dims", "partition.dims")
    if not isinstance(dims, list) or len(dims) < 1 + 2 * n:
        raise InputError("partition.dims", f"['t', <parameters>, e1..e{n}, de1..de{n}]", dims)
    tail = [f"e{i + 1}" for i in range(n)] + [f"de{i + 1}" for i in range(n)]
    nl = list(dims[1:len(dims) - 2 * n])
    if dims[0] != "t" or list(dims[len(dims) - 2 * n:]) != tail or len(set(nl)) != len(nl) \
            or any(nm not in unc for nm in nl):
        raise InputError("partition.dims", f"['t', <distinct uncertain parameters>, e1..e{n}, de1..de{n}]",
                         dims)
    D = len(dims)
    tube = _req(partition, "tube", "partition.tube")
    e_max = _floats(_req(tube, "e_max", "partition.tube.e_max"), "partition.tube.e_max", (n,))
    de_max = _floats(_req(tube, "de_max", "partition.tube.de_max"), "partition.tube.de_max", (n,))
    if np.any(e_max < 0) or np.any(de_max < 0):
        raise InputError("partition.tube", "non-negative radii", [e_max.tolist(), de_max.tolist()])
    lo = _floats(_req(partition, "domain_lo", "partition.domain_lo"), "partition.domain_lo", (D,))
    hi = _floats(_req(partition, "domain_hi", "partition.domain_hi"), "partition.domain_hi", (D,))
    t0, t1 = (float(x) for x in config["trajectory"]["t_range"])
    need_lo = np.array([t0] + [float(unc[nm][0]) for nm in nl] + list(-e_max) + list(-de_max))
    need_hi = np.array([t1] + [float(unc[nm][1]) for nm in nl] + list(e_max) + list(de_max))
    if np.any(lo > need_lo) or np.any(hi < need_hi) or np.any(lo > hi):
        raise InputError("partition.domain", f"a box containing [{need_lo.tolist()}, {need_hi.tolist()}]",
                         [lo.tolist(), hi.tolist()])
    return SimpleNamespace(dims=dims, nl=nl, D=D, e_max=e_max, de_max=de_max, lo=lo, hi=hi,
                           need_lo=need_lo, need_hi=need_hi, tail=tail)


def _prepare(config: dict, partition: dict):
    """Validate the partition against the config; the structure, the numbers (arb) and the
    extended domain (partition dims + interval parameters)."""
    arb = _arb()
    if not isinstance(partition, dict):
        raise InputError("partition", "a dict recorded by bound_mismatch", type(partition).__name__)
    links = config["model"]["links"]
    n = len(links)
    names = names_for(n)
    unc_cfg = config["uncertainty"]["absolute"]
    pd = partition_domain(config, partition, n, unc_cfg)
    nl, D, lo, hi = pd.nl, pd.D, pd.lo, pd.hi
    trees = _req(partition, "trees", "partition.trees")
    others = tuple(nm for nm in names if nm in unc_cfg and nm not in nl)
    tie_com = bool(config["uncertainty"]["tie_com"])
    tied = tuple(i for i in range(1, n + 1)
                 if tie_com and f"l{i}" in unc_cfg and f"lc{i}" not in unc_cfg)
    st = _structure(n, tuple(config["trajectory"]["q_d"]), tuple(nl), others, tied)

    nominal = {}
    for i, lk in enumerate(links, start=1):
        nominal.update({f"m{i}": lk["mass"], f"l{i}": lk["length"], f"lc{i}": lk["com"],
                        f"I{i}": lk["inertia"], f"v{i}": lk["viscous"], f"p{i}": lk["coulomb"]})
    nominal["g"] = config["model"]["gravity"]
    g = config["gains"]
    gamma = arb(float(g["kp"])) / arb(float(g["kv"]))
    if "gamma" in g:   # the recorded float quotient and the exact one
        gamma = gamma.union(arb(float(g["gamma"])))
    const = [gamma] + [arb(float(nominal[nm])) for nm in names] \
        + [arb(float(nominal[f"lc{i}"])) / arb(float(nominal[f"l{i}"])) for i in tied]
    x_lin_c, r_lin = [], []
    for nm in st.lin:
        a, b = (float(x) for x in unc_cfg[nm])
        c = 0.5 * (a + b)
        x_lin_c.append(arb(c))
        r_lin.append(max((arb(b) - arb(c)).upper(), (arb(c) - arb(a)).upper()))
    d = np.broadcast_to(np.asarray(config["disturbance"]["bound"], dtype=float), (n,))
    nums = {"const": const, "x_lin_c": x_lin_c, "r_lin": r_lin, "d": [arb(float(x)) for x in d]}
    ext_lo = np.concatenate([lo, [float(unc_cfg[nm][0]) for nm in st.extra]])
    ext_hi = np.concatenate([hi, [float(unc_cfg[nm][1]) for nm in st.extra]])
    return st, nums, ext_lo, ext_hi, D, trees


def partition_upper_bounds(config: dict, partition: dict, *, refine_to=None,
                           max_extra_boxes: int = 20000) -> dict:
    """The verifier's own rigorous per-joint upper bounds of ``sup |rho_i|`` from a partition.

    Parameters
    ----------
    config : dict
        The resolved config (as stored in a certificate: ``cert["config"]``).
    partition : dict
        ``{"dims", "domain_lo", "domain_hi", "tube": {"e_max", "de_max", ...}, "trees":
        {"joint1": code, ...}}`` as recorded by :func:`rctc.bound.bound_mismatch`.  The tube is
        taken as recorded (re-derive it from the re-proved inertia bounds separately); the
        domain must contain ``[t0, t1]`` x the config ranges of the dims' parameters x the tube.
    refine_to : sequence of float, optional
        Per-joint targets (e.g. the recorded ``U_i``): a leaf whose bound exceeds its target is
        bisected further (widest scaled dimension first), at most ``max_extra_boxes`` extra box
        evaluations in all (a deterministic work budget, no wall clock).
    max_extra_boxes : int

    Returns
    -------
    dict
        ``per_joint`` (floats, outward rounded up), ``two_norm`` (always ``None``: not
        re-evaluated), ``boxes`` (arb box evaluations), ``refined`` (extra boxes spent),
        ``affine`` (parameters proved affine here), ``interval`` (parameters enclosed as
        intervals).

    Raises
    ------
    InputError
        Malformed partition, a domain that does not cover the config's, or an expression the
        verifier cannot enclose.
    """
    arb = _arb()
    st, nums, ext_lo, ext_hi, D, trees = _prepare(config, partition)
    n = st.n
    if isinstance(max_extra_boxes, bool) or not isinstance(max_extra_boxes, (int, np.integer)) \
            or max_extra_boxes < 0:
        raise InputError("max_extra_boxes", "an integer >= 0 (box evaluations)", max_extra_boxes)
    if refine_to is not None:
        try:
            refine_to = np.broadcast_to(np.asarray(refine_to, dtype=float), (n,))
        except (TypeError, ValueError):
            raise InputError("refine_to", f"{n} per-joint targets", refine_to) from None
        if not np.all(np.isfinite(refine_to)):
            raise InputError("refine_to", "finite per-joint targets", refine_to.tolist())
    budget = {"left": int(max_extra_boxes)}
    per, boxes, refined = [], 0, 0
    for i in range(n):
        name = f"joint{i + 1}"
        code = trees.get(name) if isinstance(trees, dict) else None
        if not isinstance(code, list):
            raise InputError(f"partition.trees.{name}", "a list of split codes", code)
        try:
            code = [int(c) for c in code]
        except (TypeError, ValueError):
            raise InputError(f"partition.trees.{name}", "a list of integers", code) from None
        ev = _Evaluator(st, nums, i)
        target = None if refine_to is None else arb(float(refine_to[i]))
        v, r_ = _evaluate_code(ev, code, ext_lo, ext_hi, D, target=target, budget=budget)
        if not v.is_finite():
            raise NumericalError(f"{name}: the independent enclosure is not finite ({v})")
        per.append(_float_up(v))
        boxes += ev.boxes
        refined += r_
    return {"per_joint": per, "two_norm": None, "boxes": int(boxes), "refined": int(refined),
            "budget": int(max_extra_boxes), "affine": list(st.lin), "interval": list(st.extra)}
