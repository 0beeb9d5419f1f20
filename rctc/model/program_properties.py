"""Structural properties of arms given by programs only (URDF arms, issue 12), checked
numerically at seeded random states.

These are *sampled* checks (status ``"passed"`` / ``"failed"``, ``method="numeric"``): evidence,
not proofs.  Exactness comes from the tests against Pinocchio (``tests/test_urdf_model.py``) and
from the construction (the Christoffel ``C v`` is the bilinear form of the RNEA's velocity terms,
:mod:`rctc.model.spatial`).

* ``M(q, theta)`` symmetric positive definite (eigenvalues of the sampled matrices);
* ``dM/dt - 2 C`` skew-symmetric, ``dM/dt`` by forward-mode duals over the M program;
* ``M a + C v + G + F = Y(q, dq, v, a; theta) pi(theta)``.
"""
from __future__ import annotations

import numpy as np

from rctc.errors import InputError
from rctc.model.properties import PropertyReport, PropertyResult

__all__ = ["check_program_properties", "sample_states", "prove_program_identities"]


def _rng(rng) -> np.random.Generator:
    if rng is None:
        return np.random.default_rng(0)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    if isinstance(rng, np.random.Generator):
        return rng
    raise InputError("rng", "a numpy Generator or an integer seed", rng)


def sample_states(arm, rng, size: int, dq_max: float = 2.0):
    """``q`` uniform in the joint ranges (clipped to ``[-pi, pi]``), ``dq, v, a`` uniform in
    ``[-dq_max, dq_max]``: arrays ``(size, n)``."""
    lo = np.maximum(np.asarray(arm.model.joint_lower), -np.pi)
    hi = np.minimum(np.asarray(arm.model.joint_upper), np.pi)
    q = rng.uniform(lo, hi, (size, arm.n))
    dq, v, a = rng.uniform(-dq_max, dq_max, (3, size, arm.n))
    return q, dq, v, a


def _thetas(arm, theta, size):
    if theta is None:
        return np.broadcast_to(arm.theta, (size, len(arm.theta)))
    th = np.asarray(theta, dtype=float)
    if th.shape not in ((len(arm.theta),), (size, len(arm.theta))) or not np.all(np.isfinite(th)):
        raise InputError("theta", f"({len(arm.theta)},) or ({size}, {len(arm.theta)}) finite values",
                         th.shape)
    return np.broadcast_to(th, (size, len(arm.theta)))


def _rel(err: np.ndarray, scale: np.ndarray) -> float:
    return float(np.max(err / np.maximum(1.0, scale)))


def check_program_properties(arm, *, theta=None, n_samples: int = 200, rng=None,
                             rtol: float = 1e-10) -> PropertyReport:
    """Sampled checks of ``arm`` (a :class:`rctc.model.urdf.SpatialArm`): SPD inertia, skew
    ``dM/dt - 2C``, regressor identity, at ``n_samples`` seeded states (and parameter sets
    ``theta``: ``(p,)`` or ``(n_samples, p)``; default the arm's own).  Errors are relative to
    ``max(1, |value|)`` per sample; ``rtol`` is the pass threshold."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise InputError("n_samples", "a positive integer", n_samples)
    rng = _rng(rng)
    th = _thetas(arm, theta, int(n_samples))
    q, dq, v, a = sample_states(arm, rng, int(n_samples))
    M = arm.M(q, th)
    asym = float(np.max(np.abs(M - np.swapaxes(M, -1, -2))))
    eig = np.linalg.eigvalsh(M)
    lo = eig[:, 0]
    k = int(np.argmin(lo))
    nums = {"n_samples": int(n_samples), "max_asymmetry": asym, "min_eigenvalue": float(lo.min()),
            "max_eigenvalue": float(eig[:, -1].max())}
    if asym > 0 or lo[k] <= 0:
        spd = PropertyResult("mass_matrix_spd", "failed", "numeric",
                             f"M(q) not symmetric positive definite at a sampled state (min eigenvalue "
                             f"{lo[k]:.3g}, asymmetry {asym:.3g})", nums,
                             {"q": q[k].tolist(), "theta": th[k].tolist()})
    else:
        spd = PropertyResult("mass_matrix_spd", "passed", "numeric",
                             f"M(q) symmetric with eigenvalues in [{lo.min():.4g}, {eig[:, -1].max():.4g}]"
                             f" at {n_samples} seeded samples (sampled: evidence, not a bound)", nums)
    N = arm.Mdot(q, dq, th) - 2 * arm.C(q, dq, th)
    skew_err = np.max(np.abs(N + np.swapaxes(N, -1, -2)), axis=(-1, -2))
    skew = _rel(skew_err, np.max(np.abs(N), axis=(-1, -2)))
    st = "passed" if skew <= rtol else "failed"
    skew_res = PropertyResult("skew_symmetry", st, "numeric",
                              f"max |N + N^T| / max(1, |N|) = {skew:.3g} for N = dM/dt - 2C at {n_samples} "
                              f"seeded states (tolerance {rtol:g})", {"max_rel_error": skew, "rtol": rtol})
    lhs = (np.einsum("...ij,...j->...i", M, a) + arm.Cv(q, dq, v, th) + arm.G(q, th) + arm.F(dq, th))
    rhs = np.einsum("...ij,...j->...i", arm.regressor(q, dq, v, a, th), arm.base_parameters(th))
    reg = _rel(np.max(np.abs(lhs - rhs), axis=-1), np.max(np.abs(lhs), axis=-1))
    st = "passed" if reg <= rtol else "failed"
    reg_res = PropertyResult("regressor_identity", st, "numeric",
                             f"max |M a + C v + G + F - Y pi| / max(1, |.|) = {reg:.3g} at {n_samples} "
                             f"seeded states (tolerance {rtol:g})", {"max_rel_error": reg, "rtol": rtol})
    return PropertyReport(arm.name, (spd, skew_res, reg_res))


# ----------------------------------------------------------------------------------------------
# Exact identities of the programs (polynomials in sin q_i, cos q_i modulo s_i^2 + c_i^2 = 1)
# ----------------------------------------------------------------------------------------------
class _Budget(Exception):
    pass


class _Poly:
    """A polynomial of a sympy ``PolyRing`` over QQ with a term budget (deterministic work
    units: the number of terms of every intermediate result)."""

    __slots__ = ("p", "ctx")

    def __init__(self, p, ctx):
        self.p, self.ctx = p, ctx
        ctx.terms += len(p)
        if ctx.terms > ctx.max_terms:
            raise _Budget

    def _o(self, o):
        return o.p if isinstance(o, _Poly) else self.ctx.const(o)

    def __add__(self, o):
        return _Poly(self.p + self._o(o), self.ctx)

    __radd__ = __add__

    def __sub__(self, o):
        return _Poly(self.p - self._o(o), self.ctx)

    def __rsub__(self, o):
        return _Poly(self._o(o) - self.p, self.ctx)

    def __mul__(self, o):
        return _Poly(self.p * self._o(o), self.ctx)

    __rmul__ = __mul__

    def __neg__(self):
        return _Poly(-self.p, self.ctx)

    def __truediv__(self, o):
        d = o.p if isinstance(o, _Poly) else self.ctx.const(o)
        if not d.is_ground or d == 0:
            raise _Budget    # a division by a non-constant: outside polynomial identities
        return _Poly(self.p * self.ctx.R(self.ctx.R.domain.one / d.LC), self.ctx)

    def __pow__(self, k):
        return _Poly(self.p ** k, self.ctx)


class _Angle:
    """Joint angle ``q_i`` of a revolute joint: only ``SIN``/``COS`` of it exist."""

    __slots__ = ("i",)

    def __init__(self, i):
        self.i = i


def _ring_context(arm, max_terms):
    from fractions import Fraction
    from types import SimpleNamespace

    from sympy import QQ
    from sympy.polys.rings import ring

    n, p = arm.n, len(arm.theta)
    groups = ("s", "c", "x", "dq", "v", "a", "sg")
    names = [f"{g}{i}" for g in groups for i in range(1, n + 1)] + [f"th{k}" for k in range(p)]
    R, *gens = ring(",".join(names), QQ)
    ctx = SimpleNamespace(R=R, terms=0, max_terms=int(max_terms))

    def const(x):
        if isinstance(x, _Poly):
            return x.p
        f = Fraction(x)
        return R(QQ(f.numerator, f.denominator))

    ctx.const = const
    g = {grp: [_Poly(x, ctx) for x in gens[k * n:(k + 1) * n]] for k, grp in enumerate(groups)}
    g["theta"] = [_Poly(x, ctx) for x in gens[len(groups) * n:]]
    kinds = [j.kind for j in arm.chain.joints]
    ctx.kinds, ctx.g, ctx.n = kinds, g, n
    ctx.q = [_Angle(i) if k == "R" else g["x"][i] for i, k in enumerate(kinds)]
    ctx.ideal = [g["s"][i].p ** 2 + g["c"][i].p ** 2 - 1 for i in range(n) if kinds[i] == "R"]

    def unsupported(*_):
        raise _Budget

    ctx.backend = SimpleNamespace(name="qq-ring", nocache=True, hooks=dict(
        SIN=lambda a: g["s"][a.i], COS=lambda a: g["c"][a.i],
        RAT=lambda a, b: _Poly(const(Fraction(a, b)), ctx), FLT=lambda x: _Poly(const(x), ctx),
        POW=lambda x, k: x ** k, PI=None, EXP=unsupported, SQRT=unsupported))
    return ctx


def _lift(ctx, x):
    return x.p if isinstance(x, _Poly) else ctx.const(x)


def _nf(ctx, e):
    return e.rem(ctx.ideal) if ctx.ideal else e


def _ddt(ctx, e):
    """Time derivative along ``dq``: ``d s_i = c_i dq_i``, ``d c_i = -s_i dq_i``, ``d x_i = dq_i``."""
    g, out = ctx.g, ctx.R(0)
    for i, k in enumerate(ctx.kinds):
        s, c, dq = g["s"][i].p, g["c"][i].p, g["dq"][i].p
        out += dq * (c * e.diff(s) - s * e.diff(c)) if k == "R" else dq * e.diff(g["x"][i].p)
    return out


def _identity_results(arm, ctx):
    n, g = ctx.n, ctx.g
    ins = [*ctx.q, *g["dq"], *g["v"], *g["sg"], *g["theta"]]
    out = [_lift(ctx, x) for x in arm.model.dynamics.run(ctx.backend, ins)]
    M = [[out[i * n + j] for j in range(n)] for i in range(n)]
    Cv = out[n * n:n * n + n]
    G, F = out[n * n + n:n * n + 2 * n], out[n * n + 2 * n:]
    v, dq, a = [x.p for x in g["v"]], [x.p for x in g["dq"]], [x.p for x in g["a"]]
    C = [[Cv[i].diff(v[j]) for j in range(n)] for i in range(n)]
    res = {}
    res["mass_matrix_symmetric"] = [M[i][j] - M[j][i] for i in range(n) for j in range(i + 1, n)]
    res["skew_symmetry"] = [_nf(ctx, _ddt(ctx, M[i][j] + M[j][i]) - 2 * (C[i][j] + C[j][i]))
                            for i in range(n) for j in range(i, n)]
    swap = [(dq[k], v[k]) for k in range(n)] + [(v[k], dq[k]) for k in range(n)]
    res["christoffel_symmetry"] = [_nf(ctx, Cv[i] - Cv[i].compose(swap)) for i in range(n)]
    Y = [_lift(ctx, x) for x in arm.model.regressor_program.run(
        ctx.backend, [*ctx.q, *g["dq"], *g["v"], *g["a"], *g["sg"], *g["theta"]])]
    pi = [_lift(ctx, x) for x in arm.model.pi_program.run(ctx.backend, list(g["theta"]))]
    nb = len(pi)
    res["regressor_identity"] = [
        _nf(ctx, sum((M[i][j] * a[j] for j in range(n)), ctx.R(0)) + Cv[i] + G[i] + F[i]
            - sum((Y[i * nb + k] * pi[k] for k in range(nb)), ctx.R(0))) for i in range(n)]
    return res


_STATEMENTS = {
    "mass_matrix_symmetric": "M(q, theta) = M^T",
    "skew_symmetry": "dM/dt - 2 C(q, dq) is skew-symmetric",
    "christoffel_symmetry": ("C(q, x) y = C(q, y) x (with C(q, dq) dq the RNEA velocity term: the "
                             "Christoffel C)"),
    "regressor_identity": "M a + C v + G + F = Y(q, dq, v, a; theta) pi(theta)",
}


def prove_program_identities(arm, *, max_terms: int = 2_000_000) -> PropertyReport:
    """Prove the structural identities of ``arm``'s programs exactly: every output is a polynomial
    with rational coefficients in ``sin q_i, cos q_i`` (revolute), ``q_i`` (prismatic), ``dq, v,
    a, sgn`` and *symbolic* ``theta``, computed by running the programs on a sympy ``PolyRing``
    over QQ; an identity holds for all states and parameters iff its normal form modulo the
    Groebner basis ``{s_i^2 + c_i^2 - 1}`` is 0.  Status ``"proved"`` / ``"failed"`` (numbers: the
    residual's term count) / ``"inconclusive"`` when ``max_terms`` (total terms of all
    intermediate polynomials, deterministic work units) runs out -- arm3 needs ~10^5, UR5 far
    more (measured, see NOTES)."""
    if isinstance(max_terms, bool) or not isinstance(max_terms, (int, np.integer)) or max_terms < 1:
        raise InputError("max_terms", "a positive integer", max_terms)
    ctx = _ring_context(arm, max_terms)
    try:
        res = _identity_results(arm, ctx)
    except _Budget:
        msg = f"not decided: the exact polynomial expansion exceeded max_terms = {max_terms}"
        return PropertyReport(arm.name, tuple(
            PropertyResult(k, "inconclusive", "symbolic", f"{_STATEMENTS[k]}: {msg}",
                           {"max_terms": int(max_terms), "terms_used": int(ctx.terms)})
            for k in _STATEMENTS))
    out = []
    for k, resid in res.items():
        bad = [r for r in resid if r != 0]
        nums = {"terms_used": int(ctx.terms), "n_identities": len(resid)}
        if bad:
            nums["residual_terms"] = int(sum(len(r) for r in bad))
            out.append(PropertyResult(k, "failed", "symbolic", f"{_STATEMENTS[k]} fails: a nonzero "
                                      "exact residual", nums))
        else:
            out.append(PropertyResult(k, "proved", "symbolic", f"{_STATEMENTS[k]}: proved exactly for all "
                                      "states and parameters (rational polynomial identity modulo "
                                      "sin^2 + cos^2 = 1)", nums))
    return PropertyReport(arm.name, tuple(out))
