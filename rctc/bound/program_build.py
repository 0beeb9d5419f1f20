"""The bound's programs for ``rho`` recorded from the model's straight-line program (issue 12).

:func:`rctc.bound.engine._build` derives ``rho`` with SymPy from a model's exact expressions
(``M, C, G, F``).  A model without them (a URDF arm: ``M = C = G = F = None``, only the program
``model.dynamics``) gets the *same* generated object from :func:`build_from_program`: the
programs ``P_val`` (``f_i`` and ``a_ik``), ``P_grad`` (their gradients in ``z``), ``P_dq`` and
``P_dqg`` (``dq_i`` and its gradient) with the input layout ``z + sigma + constants`` and the
trajectory computed from ``t`` inside, so that everything downstream (the float search, the arb
re-evaluation, witnesses, IPOPT, :func:`~rctc.bound.engine.verify_partition`) runs unchanged.

How ``rho`` is recorded (on a :class:`rctc.model.tape.Tape`, exact rational constants)::

    q = q_d(t) + e,  dq = dq_d + de,  dq_r = dq_d - gamma e,  ddq_r = ddq_d - gamma de,
    rho = [M_t ddq_r + (C v)_t(v = dq_r) + G_t + F_t] - [M_0 ddq_d + (C v)_0(v = dq) + G_0 + F_0]

with ``model.dynamics`` run twice (true parameters, nominal constants).  ``rho`` is affine in the
linear parameters ``x_L`` (``model.affine_parameters`` among the uncertain ones, checked again
numerically here), so ``rho = f(z) + sum_k a_k(z) (x_k - c_k)``:

* ``a_ik = d rho_i / d x_k`` are forward-mode tangents (:class:`~rctc.model.tape.Dual` seeded on
  ``x_L``, recorded on the tape): for the inertial parameters these are the regressor columns of
  ``model.dynamics``, computed by the sparse tangents without a separate regressor program;
* ``f = rho(x_L = c)`` is recorded with the Coulomb sign factored out: ``F`` is affine in ``sgn``
  (checked numerically), so ``f = f|_{sigma=0} + sum_j sigma_j (dF_t/dsgn_j - dF_0/dsgn_j)``
  where the coefficient difference is ONE recorded subtraction (``KC_p - K0_p`` for the planar
  arm, exactly zero on a box centred at the nominal value); an interval ``sigma = [-1, 1]`` then
  multiplies that difference, not two large coefficients separately;
* the gradients in ``z = (t, x_N, e, de)`` are forward-mode duals over ``z`` applied to the
  recorded value program (re-recorded on a second tape); ``d/dt`` goes through the trajectory
  program exactly.

Structural zeros come from the tape's exact constant folding (``Program.zero``); every other
output, integer constants included, is used by the engine.

Per-joint programs: a per-joint objective needs only ``f_i``, its ``a_ik`` and their gradients;
``mdl.per_joint[i]`` (:class:`JointPrograms`, :func:`joint_programs`) are those outputs compiled
from the same tapes with the lines they do not need dropped, so they compute bitwise the same
numbers with fewer operations (joint 1 needs nearly everything, the last joint only the last
bodies: arm3 with masses and friction uncertain 14.5k / 10.6k / 4.1k operations vs 15.9k for all
outputs; ~2.4x fewer on average
for UR5).  The 2-norm objective uses the full programs.

Sizes and times (``analysis/bench_bound_program.py``, reports/benchmarks.md ``bound_program``):
``n_ops`` of the full programs 667 (paper arm; SymPy path 275), 17.8k (arm3), 40k (UR5), 127k
(Panda), 139k (Panda + payload).

:func:`rho_from_dynamics` is the point evaluation of ``rho`` (NumPy, batched) from the model's
program alone, used by :func:`rctc.bound.engine.rho_numeric` for program-only models.
"""
from __future__ import annotations

import time

import numpy as np

from rctc.errors import InputError, NumericalError
from rctc.expr import T as T_SYMBOL
from rctc.model.program import FLOAT, UnsupportedExpression, compile_program
from rctc.model.tape import Dual, Tape, dual_backend, is_const, seed
from rctc.problem.core import trajectory_symbols

__all__ = ["ProgramModel", "build_from_program", "rho_from_dynamics", "linear_parameter_indices",
           "has_exact_expressions", "JointPrograms", "joint_programs", "RelaxedBody", "com_relaxations",
           "linear_box"]


class ProgramModel:
    """Generated programs for one structure, recorded from ``model.dynamics`` (same attributes
    as the SymPy-built object of :func:`rctc.bound.engine._build`; ``source = "program"``)."""

    source = "program"


def has_exact_expressions(model) -> bool:
    """True iff the model carries exact SymPy ``M, C, G, F`` (the SymPy derivation applies)."""
    sym = getattr(model, "symbolic", None)
    if sym is False:
        return False
    return all(getattr(model, k, None) is not None for k in ("M", "C", "G", "F"))


# ----------------------------------------------------------------------------------------------
# Numeric checks of the structure the recording relies on
# ----------------------------------------------------------------------------------------------
def _probe_theta(model, rng) -> np.ndarray:
    th0 = getattr(model, "theta0", None)
    base = np.ones(len(model.parameter_names)) if th0 is None else np.asarray(th0, dtype=float)
    base = np.where(base == 0.0, 0.1, base)
    return base * rng.uniform(0.8, 1.2, base.shape)


def _residual(model, q, dq, v, a, sg, th) -> np.ndarray:
    n = model.n
    out = [float(x) for x in model.dynamics.run(FLOAT, [*q, *dq, *v, *sg, *th])]
    M = np.array(out[:n * n]).reshape(n, n)
    return M @ a + np.array(out[n * n:n * n + n]) + np.array(out[n * n + n:n * n + 2 * n]) \
        + np.array(out[n * n + 2 * n:])


def _close(x, y, scale) -> bool:
    return bool(np.all(np.abs(np.asarray(x) - np.asarray(y)) <= 1e-8 * (scale + 1.0)))


def _check_sign_affine(model, rng) -> None:
    """``M, C v, G`` do not depend on ``sgn`` and ``F`` is affine in it (at random points)."""
    n = model.n
    for _ in range(3):
        q, dq, v = rng.uniform(-2, 2, (3, n))
        th = _probe_theta(model, rng)
        run = lambda s: np.array([float(x) for x in model.dynamics.run(  # noqa: E731
            FLOAT, [*q, *dq, *v, *s, *th])])
        o0 = run(np.zeros(n))
        J = [run(np.eye(n)[i]) - o0 for i in range(n)]
        s = rng.uniform(-1, 1, n)
        pred = o0 + sum(s[i] * J[i] for i in range(n))
        got = run(s)
        scale = float(np.abs(o0).max() + max(np.abs(j).max() for j in J))
        sgn_free = all(_close(j[:n * n + 2 * n], 0.0, scale) for j in J)
        if not (_close(got, pred, scale) and sgn_free):
            raise NumericalError("numerical failure: the model's dynamics program is not affine in "
                                 "sgn (only F may depend on sign(dq), affinely); the program-based "
                                 "bound cannot factor the Coulomb sign")


def _tie_closure(name, ties) -> list:
    out, frontier = [], [name]
    while frontier:
        src = frontier.pop()
        for k, s in ties.items():   # ties: tied name -> source name (the factor is a constant input)
            if s == src and k not in out:
                out.append(k)
                frontier.append(k)
    return out


def linear_parameter_indices(model, unc, ties, rng=None) -> list:
    """Indices into ``unc`` of the parameters ``rho`` is jointly affine in: the model's
    ``affine_parameters`` (with every parameter tied to them affine too), checked numerically —
    second differences of ``M a + C v + G + F`` along random directions in them vanish at random
    points; a failure is a :class:`NumericalError` (the model's metadata is wrong)."""
    rng = np.random.default_rng(12) if rng is None else rng
    aff = set(model.affine_parameters)
    lin = [j for j, u in enumerate(unc) if u in aff and all(k in aff for k in _tie_closure(u, ties))]
    if not lin:
        return lin
    names = list(model.parameter_names)
    n = model.n
    for _ in range(3):
        q, dq, v, a = rng.uniform(-2, 2, (4, n))
        sg = np.sign(rng.uniform(-1, 1, n))
        th = _probe_theta(model, rng)
        u = np.zeros(len(names))
        for j in lin:
            d = rng.uniform(-1, 1) * max(abs(th[names.index(unc[j])]), 1.0)
            u[names.index(unc[j])] = d
            for k in _tie_closure(unc[j], ties):
                u[names.index(k)] = d   # a tie is a constant factor: affinity holds for any factor
        rp, r0, rm = (_residual(model, q, dq, v, a, sg, th + s * u) for s in (1.0, 0.0, -1.0))
        scale = float(np.abs(rp).max() + np.abs(rm).max() + np.abs(r0).max())
        if not _close(rp + rm, 2 * r0, scale):
            raise NumericalError(
                "numerical failure: the model's affine_parameters "
                f"{[unc[j] for j in lin]} are not jointly affine in its dynamics program "
                "(second differences do not vanish); fix the model source")
    return lin


# ----------------------------------------------------------------------------------------------
# Uncertain centres of mass through first moments (a sound relaxation: no COM dimension is split)
# ----------------------------------------------------------------------------------------------
_IKEYS = ("xx", "xy", "xz", "yy", "yz", "zz")
#: entries of P(u) = |u|^2 1 - u u^T: (sign, [(a, b), ...]) with P_kk = sign * sum u_a u_b
_P_TERMS = {"xx": (1, (("y", "y"), ("z", "z"))), "yy": (1, (("x", "x"), ("z", "z"))),
            "zz": (1, (("x", "x"), ("y", "y"))), "xy": (-1, (("x", "y"),)),
            "xz": (-1, (("x", "z"),)), "yz": (-1, (("y", "z"),))}


class RelaxedBody:
    """Body ``i`` of a URDF arm whose COM coordinates ``c_a`` (``a`` in :attr:`axes`) are uncertain.

    The dynamics of a rigid body depend on ``(m, c, I_c)`` only through its standard parameters
    ``m``, ``h = m c`` and ``Ibar = I_c + m P(c)`` (``P(c) = |c|^2 1 - c c^T``, parallel axis), and
    ``rho`` is jointly affine in those.  With ``c = c0 + u`` (``c0`` the nominal COM)::

        h = m c0 + m u,   Ibar = I_c + m P(c0) + m (2 (c0.u) 1 - c0 u^T - u c0^T) + m P(u),

    so for a fixed mass ``m`` (the body's mass is a *split* dimension, not a linear parameter,
    when its COM is relaxed) ``rho`` is affine in ``u`` except for the small second-order term
    ``m P(u)``.  The engine treats ``u_a`` and the non-zero entries ``p_kk`` of ``P(u)`` as
    *linear* parameters: ``u`` over its exact interval, ``p`` over independent intervals
    containing every value of ``P(u)`` on the box (:meth:`ranges`, outward rounded).  That is a
    superset of the true parameter set (only the link ``p = P(u)`` is dropped, a term of order
    ``m |u|^2``), so ``U`` stays rigorous; witnesses use ``p = P(u)`` at a true COM
    (:meth:`values_at`) and are re-evaluated, so ``L`` stays attained.

    On the tape the dynamics are fed ``c = c0 + u`` and ``I_c' = I_c + m (p - P(u))``: the model
    then forms exactly ``h`` and ``Ibar = I_c + m P(c0) + m (...) + m p`` (the ``m P(u)`` terms
    cancel in exact arithmetic).  :func:`check_relaxation` verifies numerically that the result is
    affine in all linear variables (it would not be for a model with another inertia convention).
    """

    def __init__(self, i: int, axes, c_idx):
        self.i, self.axes, self.c_idx = int(i), tuple(axes), tuple(c_idx)
        ax = set(self.axes)
        self.q_keys = tuple(k for k in _IKEYS if any(a in ax and b in ax for a, b in _P_TERMS[k][1]))
        self.var_names = tuple(f"u{i}{a}" for a in self.axes) + tuple(f"P{i}{k}" for k in self.q_keys)

    def apply(self, theta, names, var, value, K0) -> None:
        """Set the body's COM and COM inertia in ``theta`` (in place) from ``u``, ``p`` and ``m``."""
        i = self.i
        idx = {nm: k for k, nm in enumerate(names)}
        m = value(f"m{i}")
        u = {a: var[f"u{i}{a}"] for a in self.axes}
        for a in self.axes:
            theta[idx[f"c{i}{a}"]] = K0[f"c{i}{a}"] + u[a]
        for k in self.q_keys:
            sign, terms = _P_TERMS[k]
            pu = None
            for a, b in terms:
                if a in u and b in u:
                    t = u[a] * u[b]
                    pu = t if pu is None else pu + t
            d = var[f"P{i}{k}"] - pu if sign > 0 else var[f"P{i}{k}"] + pu
            theta[idx[f"I{i}{k}"]] = value(f"I{i}{k}") + m * d

    def _u_ranges(self, box):
        from flint import arb

        unc = list(box.uncertain_names)
        nom = dict(zip(box.names, box.nominal, strict=True))
        out = {}
        for a, j in zip(self.axes, self.c_idx, strict=True):
            c0 = arb(float(nom[f"c{self.i}{a}"]))
            out[a] = ((arb(float(box.lo[j])) - c0).lower(), (arb(float(box.hi[j])) - c0).upper())
        assert [unc[j] for j in self.c_idx] == [f"c{self.i}{a}" for a in self.axes]
        return out

    def ranges(self, box):
        """Outward-rounded float intervals ``(lo, hi)`` of the body's variables over ``box``."""
        from flint import arb

        # end points are exact arb numbers (radius 0), so min/max compare them exactly
        def mul(x, y):
            c = [arb(p) * arb(q) for p in x for q in y]
            return min(v.lower() for v in c), max(v.upper() for v in c)

        def sq(x):
            lo, hi = arb(x[0]), arb(x[1])
            c = [lo * lo, hi * hi]
            low = arb(0) if (lo <= 0 and hi >= 0) else min(v.lower() for v in c)
            return low, max(v.upper() for v in c)

        U = self._u_ranges(box)
        out = [U[a] for a in self.axes]
        for k in self.q_keys:
            sign, terms = _P_TERMS[k]
            if sign > 0:
                s_lo, s_hi = arb(0), arb(0)
                for a, b in terms:
                    if a in U:
                        lo_, hi_ = sq(U[a])
                        s_lo, s_hi = s_lo + lo_, s_hi + hi_
                out.append((s_lo.lower(), s_hi.upper()))
            else:
                (a, b), = terms
                plo, phi = mul(U[a], U[b])
                out.append(((-phi).lower(), (-plo).upper()))
        lo = [float(np.nextafter(float(x), -np.inf)) for x, _ in out]
        hi = [float(np.nextafter(float(y), np.inf)) for _, y in out]
        return lo, hi

    def true_coms(self, box, var: dict) -> dict:
        """A true COM for the witness: ``c0 + u`` per relaxed axis (clipped to the box)."""
        unc = list(box.uncertain_names)
        nom = dict(zip(box.names, box.nominal, strict=True))
        out = {}
        for a in self.axes:
            nm = f"c{self.i}{a}"
            j = unc.index(nm)
            out[nm] = float(np.clip(float(nom[nm]) + float(var[f"u{self.i}{a}"]), box.lo[j], box.hi[j]))
        return out

    def values_at(self, box, theta: dict) -> list:
        """``u = c - c0`` and ``p = P(u)`` at a true COM (witnesses, IPOPT starts)."""
        nom = dict(zip(box.names, box.nominal, strict=True))
        u = {a: float(theta[f"c{self.i}{a}"]) - float(nom[f"c{self.i}{a}"]) for a in self.axes}
        out = [u[a] for a in self.axes]
        for k in self.q_keys:
            sign, terms = _P_TERMS[k]
            out.append(sign * sum(u[a] * u[b] for a, b in terms if a in u and b in u))
        return out


def com_relaxations(model, unc, ties, lin) -> list:
    """The bodies of a URDF arm whose uncertain COM coordinates are handled by
    :class:`RelaxedBody` (instead of being split): every body with an uncertain ``c{i}{x,y,z}``,
    none of its COM coordinates or its mass tied, all inertia entries present.  The caller makes
    such a body's mass a split dimension (``u`` multiplies it)."""
    if getattr(model, "source", None) != "urdf":
        return []
    pos = {u: j for j, u in enumerate(unc)}
    tied = set(ties) | set(ties.values())
    names = set(model.parameter_names)
    out = []
    for i in range(1, model.n + 1):
        axes = [a for a in "xyz" if f"c{i}{a}" in pos]
        m = f"m{i}"
        if not axes or m not in names or any(f"c{i}{a}" in tied for a in "xyz") or m in tied:
            continue
        if not all(f"I{i}{k}" in names for k in _IKEYS):
            continue
        out.append(RelaxedBody(i, axes, [pos[f"c{i}{a}"] for a in axes]))
    return out


def check_relaxation(model, lay, rng) -> None:
    """``M a + C v + G + F`` at the parameters :meth:`_Layout.theta_true` makes from the linear
    variables (true linear ones, ``u``, ``p``) is jointly affine in them (second differences along
    random directions vanish at random points); else :class:`NumericalError`."""
    if not lay.rel:
        return
    n = model.n
    names = list(lay.names)
    for _ in range(3):
        th = _probe_theta(model, rng)
        q, dq, v, a = rng.uniform(-2, 2, (4, n))
        sg = np.sign(rng.uniform(-1, 1, n))
        K0 = {nm: float(th[k]) for k, nm in enumerate(names)}
        KT = {nm: 1.0 for nm in lay.ties}
        z = {"xnl": [K0[lay.unc[j]] for j in lay.nl]}
        base = np.array([K0[lay.unc[j]] for j in lay.lin]
                        + [0.01 * rng.uniform(-1, 1) for b in lay.rel for _ in b.var_names])
        d = rng.uniform(-1, 1, lay.n_lin) * np.maximum(np.abs(base), 1e-3)
        res = [_residual(model, q, dq, v, a, sg, np.array(lay.theta_true(z, K0, KT, list(base + s * d))))
               for s in (1.0, 0.0, -1.0)]
        scale = float(sum(np.abs(r).max() for r in res))
        if not _close(res[0] + res[2], 2 * res[1], scale):
            raise NumericalError("numerical failure: the dynamics program is not affine in the COM "
                                 "offsets u and P(u) at a fixed mass (h = m c, Ibar = I_c + m P(c)); "
                                 "the COM relaxation does not apply to this model's inertia convention")


def linear_box(mdl, box):
    """``(lo, hi, centre)`` float arrays of the linear variables of a built model: the box's
    intervals of the linear parameters, then the relaxed variables' outward-rounded ranges
    (:meth:`RelaxedBody.ranges`) with their float midpoints."""
    lo = [float(box.lo[j]) for j in mdl.lin]
    hi = [float(box.hi[j]) for j in mdl.lin]
    c = [float(box.center[j]) for j in mdl.lin]
    for b in getattr(mdl, "relaxed", ()):
        bl, bh = b.ranges(box)
        lo += bl
        hi += bh
        c += [min(max(0.5 * (x + y), x), y) for x, y in zip(bl, bh, strict=True)]
    return np.array(lo), np.array(hi), np.array(c)


# ----------------------------------------------------------------------------------------------
# Recording
# ----------------------------------------------------------------------------------------------
class _Layout:
    """Input layout ``z + sigma + constants`` and the parameter vectors on a tape."""

    def __init__(self, model, unc, ties, zero, lin, rel=()):
        self.n = n = model.n
        self.names = names = tuple(model.parameter_names)
        self.unc, self.ties, self.zero, self.lin = unc, ties, zero, lin
        self.rel = list(rel)     # relaxed bodies (COMs through first moments, see RelaxedBody)
        self.rel_c = {j for b in self.rel for j in b.c_idx}
        self.nl = [j for j in range(len(unc)) if j not in lin and j not in self.rel_c]
        self.D = 1 + len(self.nl) + 2 * n
        self.lin_names = [unc[j] for j in lin] + [nm for b in self.rel for nm in b.var_names]
        self.n_lin = len(self.lin_names)
        self.k0_names = [nm for nm in names if nm not in zero]
        self.nK = 1 + len(self.k0_names) + len(ties) + self.n_lin
        self.n_in = self.D + n + self.nK

    def split(self, X):
        n, D = self.n, self.D
        nn = len(self.nl)
        z = dict(t=X[0], xnl=X[1:1 + nn], e=X[1 + nn:1 + nn + n], de=X[1 + nn + n:D])
        sig = X[D:D + n]
        K = X[D + n:]
        gam = K[0]
        K0 = {nm: (0 if nm in self.zero else None) for nm in self.names}
        for i, nm in enumerate(self.k0_names):
            K0[nm] = K[1 + i]
        p = 1 + len(self.k0_names)
        KT = {nm: K[p + i] for i, nm in enumerate(self.ties)}
        KC = list(K[p + len(self.ties):])
        return z, sig, gam, K0, KT, KC

    def theta_true(self, z, K0, KT, lin_values):
        """Full true parameters: uncertain ones from ``z`` / ``lin_values``, ties, nominal rest."""
        pos = {u: j for j, u in enumerate(self.unc)}
        nl_pos = {j: m for m, j in enumerate(self.nl)}
        lin_pos = {j: kk for kk, j in enumerate(self.lin)}
        memo = {}

        def value(nm):
            if nm not in memo:
                if nm in pos and pos[nm] in self.rel_c:
                    memo[nm] = K0[nm]      # a relaxed COM coordinate: set below from w and m
                elif nm in pos:
                    j = pos[nm]
                    memo[nm] = lin_values[lin_pos[j]] if j in lin_pos else z["xnl"][nl_pos[j]]
                elif nm in self.ties:
                    memo[nm] = KT[nm] * value(self.ties[nm])
                else:
                    memo[nm] = K0[nm]
            return memo[nm]

        theta = [value(nm) for nm in self.names]
        off = len(self.lin)
        for b in self.rel:
            var = dict(zip(b.var_names, lin_values[off:off + len(b.var_names)], strict=True))
            off += len(b.var_names)
            b.apply(theta, self.names, var, value, K0)
        return theta


def _trajectory(exprs, tape, t):
    """``q_d, dq_d, ddq_d`` as Duals in ``t`` over the tape (``d/dt`` is the next derivative)."""
    qs, dqs, ddqs, d3qs = trajectory_symbols(exprs)
    try:
        prog = compile_program([T_SYMBOL], list(qs) + list(dqs) + list(ddqs) + list(d3qs))
    except UnsupportedExpression as exc:
        raise InputError("trajectory.q_d", "expressions built from + - * / integer powers, sin, cos, exp",
                         list(exprs), str(exc)) from None
    n = len(exprs)
    vals = prog.run(tape.backend(), [t])
    return [vals[k * n:(k + 1) * n] for k in range(4)]


def _side(model, ops, q, dq, v, acc, sgn, theta):
    """``M acc + C v + G + F`` (a list of n scalars of the back end ``ops``)."""
    n = model.n
    out = model.dynamics.run(ops, [*q, *dq, *v, *sgn, *theta])
    res = []
    for i in range(n):
        r = out[n * n + i] + out[n * n + n + i] + out[n * n + 2 * n + i]
        for j in range(n):
            r = r + out[i * n + j] * acc[j]
        res.append(r)
    return res


def _tangent(x, k):
    return x.tan.get(k, 0) if isinstance(x, Dual) else 0


def _value(x):
    return x.val if isinstance(x, Dual) else x


def _record_values(model, lay, exprs):
    """The value tape: ``f`` (n), the non-zero ``a_ik`` and ``dq`` (n)."""
    n = lay.n
    tp = Tape(lay.n_in)
    z, sig, gam, K0, KT, KC = lay.split(tp.inputs)
    qd, dqd, ddqd, _ = _trajectory(exprs, tp, z["t"])
    q = [qd[i] + z["e"][i] for i in range(n)]
    dq = [dqd[i] + z["de"][i] for i in range(n)]
    dqr = [dqd[i] - gam * z["e"][i] for i in range(n)]
    ddqr = [ddqd[i] - gam * z["de"][i] for i in range(n)]
    th0 = [K0[nm] for nm in lay.names]
    # f: sgn as a Dual at 0 (F is affine in it), linear parameters at their centres
    dbs = dual_backend(tp.backend())
    sgn = [Dual(0, {i: 1}, dbs) for i in range(n)]
    rt = _side(model, dbs, q, dq, dqr, ddqr, sgn, lay.theta_true(z, K0, KT, KC))
    r0 = _side(model, dbs, q, dq, dq, ddqd, sgn, th0)
    f = []
    for i in range(n):
        x = tp.sub(_value(rt[i]), _value(r0[i]))
        for j in range(n):
            c = tp.sub(_tangent(rt[i], j), _tangent(r0[i], j))   # one subtraction: (c_t - c_0)
            x = x + sig[j] * c
        f.append(x)
    # a_ik = d rho_i / d x_k: tangents seeded on the linear parameters (sgn = sigma)
    dbl = dual_backend(tp.backend())
    xl = [Dual(KC[kk], {kk: 1}, dbl) for kk in range(lay.n_lin)]
    ra = _side(model, dbl, q, dq, dqr, ddqr, list(sig), lay.theta_true(z, K0, KT, xl))
    a_pairs, a_vals = [], []
    for i in range(n):
        for kk in range(lay.n_lin):
            g = _tangent(ra[i], kk)
            if not (is_const(g) and g == 0):
                a_pairs.append((i, kk))
                a_vals.append(g)
    return tp, f, a_pairs, a_vals, dq


def _gradient_tape(lay, prog):
    """The tape and the gradient outputs (row-major ``o * D + j``) of ``prog`` in ``z``
    (forward mode: ``prog`` re-recorded on Duals seeded on the ``D`` inputs of ``z``)."""
    D = lay.D
    tp = Tape(lay.n_in)
    db = dual_backend(tp.backend())
    vals = prog.run(db, seed(list(tp.inputs), db, which=range(D)))
    return tp, [_tangent(v, j) for v in vals for j in range(D)]


class JointPrograms:
    """The value and gradient programs of one objective: restricted to joint ``i``'s outputs
    (``f_i`` and its ``a_ik``; lines no kept output needs are dropped) or the full programs
    (``sel = None``).  The functions return full-length lists (0 at the outputs not computed) and
    :attr:`grad_nz` is the full-length mask of gradients that are computed and not structurally
    zero, so callers index outputs as with the full programs."""

    def __init__(self, P_val, P_grad, sel, n_val, D, model_mask=None):
        # ``model_mask``: the model's own full-length mask (``mdl.grad_nz``), the one source of
        # truth for "may be skipped"; the restricted programs can only drop more (their zeros)
        self.P_val, self.P_grad, self.sel, self.n_val, self.D = P_val, P_grad, sel, n_val, D
        if sel is None:
            self.grad_nz = [not zz for zz in P_grad.zero]
        else:
            self.grad_nz = [False] * (n_val * D)
            for r, k in enumerate(sel):
                for j in range(D):
                    self.grad_nz[k * D + j] = not P_grad.zero[r * D + j]
        if model_mask is not None:
            self.grad_nz = [a and bool(b) for a, b in zip(self.grad_nz, model_mask, strict=True)]

    def _scatter(self, out, width):
        full = [0] * (self.n_val * width)
        for r, k in enumerate(self.sel):
            full[k * width:(k + 1) * width] = out[r * width:(r + 1) * width]
        return full

    def val_function(self, backend):
        f = self.P_val.function(backend)
        return f if self.sel is None else (lambda *x: self._scatter(f(*x), 1))

    def grad_function(self, backend):
        f = self.P_grad.function(backend)
        return f if self.sel is None else (lambda *x: self._scatter(f(*x), self.D))


def joint_programs(mdl, obj) -> JointPrograms:
    """The programs objective ``obj`` needs: joint ``obj``'s restricted programs for a
    program-built model (``mdl.per_joint``), else (SymPy-built models, the 2-norm) the full ones."""
    per = getattr(mdl, "per_joint", None)
    if per is None or obj is None or obj >= mdl.n:
        full = getattr(mdl, "_full_programs", None)
        if full is None:
            full = JointPrograms(mdl.P_val, mdl.P_grad, None, mdl.n_val, mdl.D, mdl.grad_nz)
            if per is not None:
                mdl._full_programs = full
        return full
    jp = per[obj]
    if jp.grad_nz != [a and bool(b) for a, b in zip(jp.grad_nz, mdl.grad_nz, strict=True)]:
        # the model's mask was changed after the build (never in rctc; a mutation test does it)
        return JointPrograms(jp.P_val, jp.P_grad, jp.sel, jp.n_val, jp.D, mdl.grad_nz)
    return jp


def _per_joint_programs(lay, tp_val, vals, tp_grad, grads, a_pairs):
    n, D = lay.n, lay.D
    out = []
    for i in range(n):
        sel = [i] + [n + o for o, (ii, _kk) in enumerate(a_pairs) if ii == i]
        pv = tp_val.program([vals[k] for k in sel])
        pg = tp_grad.program([grads[k * D + j] for k in sel for j in range(D)])
        out.append(JointPrograms(pv, pg, sel, len(vals), D))
    return out


def build_from_program(key) -> ProgramModel:
    """The bound's programs for ``key = (model, trajectory expressions, uncertain names, ties,
    zero-nominal names)`` (see :func:`rctc.bound.engine._structure_key`) from ``model.dynamics``."""
    sd, exprs, unc, ties, zero = key
    ties = dict(ties)
    t0 = time.perf_counter()
    if sd.dynamics is None:
        raise InputError("model.dynamics", "a straight-line program (M, C v, G, F)", None)
    _check_sign_affine(sd, np.random.default_rng(11))
    lin = linear_parameter_indices(sd, unc, ties)
    rel = com_relaxations(sd, unc, ties, lin)
    if rel:   # a relaxed body's mass multiplies u: split it (rho is affine in it: faces make it exact)
        masses = {f"m{b.i}" for b in rel}
        lin = [j for j in lin if unc[j] not in masses]
    lay = _Layout(sd, unc, ties, zero, lin, rel)
    check_relaxation(sd, lay, np.random.default_rng(13))
    tp, f, a_pairs, a_vals, dq = _record_values(sd, lay, exprs)
    mdl = ProgramModel()
    vals = f + a_vals
    mdl.P_val = tp.program(vals)
    mdl.P_dq = tp.program(dq)
    tg, grads = _gradient_tape(lay, mdl.P_val)
    mdl.P_grad = tg.program(grads)
    tq, dq_grads = _gradient_tape(lay, mdl.P_dq)
    mdl.P_dqg = tq.program(dq_grads)
    # per-joint programs: a per-joint objective evaluates only its own outputs (joint i's
    # outputs need the bodies from i on: ~2.4x fewer operations on average for UR5)
    mdl.per_joint = _per_joint_programs(lay, tp, vals, tg, grads, a_pairs)
    n = lay.n
    mdl.nK = lay.nK
    mdl.n, mdl.D, mdl.unc, mdl.lin, mdl.nl = n, lay.D, unc, lin, lay.nl
    mdl.relaxed, mdl.lin_names, mdl.n_lin = lay.rel, lay.lin_names, lay.n_lin
    mdl.names, mdl.zero, mdl.ties = lay.names, zero, ties
    mdl.z_names = ["t"] + [unc[j] for j in lay.nl] + [f"e{i + 1}" for i in range(n)] \
        + [f"de{i + 1}" for i in range(n)]
    mdl.a_pairs = a_pairs
    mdl.n_val = n + len(a_vals)
    mdl.grad_nz = [not zz for zz in mdl.P_grad.zero]
    mdl.dqg_nz = [not zz for zz in mdl.P_dqg.zero]
    joints_of = {kk: sorted({i for i, k2 in a_pairs if k2 == kk}) for kk in range(lay.n_lin)}
    mdl.shared = [kk for kk, js in joints_of.items() if len(js) > 1]
    mdl.build_seconds = time.perf_counter() - t0
    mdl.n_ops = mdl.P_val.n_ops + mdl.P_grad.n_ops + mdl.P_dq.n_ops + mdl.P_dqg.n_ops
    return mdl


# ----------------------------------------------------------------------------------------------
# Point evaluation from the model's program
# ----------------------------------------------------------------------------------------------
def rho_from_dynamics(model, theta, theta0, q, dq, dqr, ddqr, ddqd, sigma) -> np.ndarray:
    """``rho`` without ``tau_d`` from ``model.dynamics`` on NumPy floats (batched over leading
    axes): ``[M ddq_r + C(q, dq) dq_r + G + F](theta) - [M ddq_d + C(q, dq) dq + G + F](theta0)``
    with ``sgn = sigma`` in both ``F`` (shared sign).  Shapes ``(..., n)`` / ``(..., p)``."""
    n = model.n
    th = np.asarray(theta, dtype=float)
    th0 = np.asarray(theta0, dtype=float)
    arrs = [np.asarray(x, dtype=float) for x in (q, dq, dqr, ddqr, ddqd, sigma)]
    lead = np.broadcast_shapes(th.shape[:-1], th0.shape[:-1], *(x.shape[:-1] for x in arrs))
    q, dq, dqr, ddqr, ddqd, sig = (np.broadcast_to(x, lead + (n,)) for x in arrs)
    th = np.broadcast_to(th, lead + th.shape[-1:])
    th0 = np.broadcast_to(th0, lead + th0.shape[-1:])

    def side(v, acc, par):
        cols = lambda x: [x[..., i] for i in range(x.shape[-1])]  # noqa: E731
        out = model.dynamics.run(FLOAT, cols(q) + cols(dq) + cols(v) + cols(sig) + cols(par))
        out = [np.broadcast_to(np.asarray(o, dtype=float), lead) for o in out]
        res = []
        for i in range(n):
            r = out[n * n + i] + out[n * n + n + i] + out[n * n + 2 * n + i]
            for j in range(n):
                r = r + out[i * n + j] * acc[..., j]
            res.append(r)
        return np.stack(res, axis=-1)

    return side(dqr, ddqr, th) - side(dq, ddqd, th0)
