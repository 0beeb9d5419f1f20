"""rctc.bound.program_build: the bound's programs recorded from the model's straight-line program.

References: the SymPy derivation of the same programs (rctc.bound.engine._build on the paper arm's
exact expressions) — values and gradients must agree to rounding, the rigorous bound must be
sound against the SymPy path's witnesses (L = [436.32, 80.20]) and close to its U
([437.983, 80.493], test_bound.py / test_determinism); rho itself against the planar arm's
compiled NumPy model (rctc.model.Manipulator: M, C, G, F lambdified from Euler–Lagrange).
"""
import dataclasses
import types

import numpy as np
import pytest
from flint import arb

from rctc.bound import engine as B
from rctc.bound.program_build import build_from_program, has_exact_expressions
from rctc.errors import NumericalError
from rctc.model.program import ARB, FLOAT
from rctc.problem.core import Problem

SYMPY_U = np.array([437.98312332, 80.49294917])     # the paper's U by the SymPy path
SYMPY_L = np.array([436.31747375, 80.19965134])     # its witnesses (re-evaluated in the model)


def program_only(problem: Problem, **changes) -> Problem:
    """The same problem with a program-only copy of its DynamicsModel (no exact M, C, G, F)."""
    m = problem.manipulator.model
    pm = dataclasses.replace(m, M=None, C=None, G=None, F=None,
                             structure_key=m.structure_key + ("program",) + tuple(changes), **changes)
    man = types.SimpleNamespace(n=m.n, parameter_names=m.parameter_names, model=pm,
                                theta=problem.manipulator.theta)
    return dataclasses.replace(problem, manipulator=man)


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


@pytest.fixture(scope="module")
def paper_prog(paper):
    return program_only(paper)


def _run(prog, inputs, N):
    return np.array([np.broadcast_to(np.asarray(v, dtype=float), (N,)) for v in prog.run(FLOAT, inputs)])


def test_dispatch_and_layout_match_the_sympy_build(paper, paper_prog):
    assert has_exact_expressions(paper.manipulator.model)
    assert not has_exact_expressions(paper_prog.manipulator.model)
    ref = B._build(B._structure_key(paper))
    mdl = B._build(B._structure_key(paper_prog))
    assert getattr(mdl, "source", None) == "program" and getattr(ref, "source", None) is None
    for att in ("n", "D", "unc", "lin", "nl", "names", "zero", "z_names", "a_pairs", "n_val", "shared",
                "nK", "grad_nz", "dqg_nz"):
        assert getattr(mdl, att) == getattr(ref, att), att
    assert dict(mdl.ties) == dict(ref.ties)
    assert B._constants(paper_prog, mdl) == B._constants(paper, ref)


def test_program_values_and_gradients_equal_the_sympy_ones(paper, paper_prog):
    ref = B._build(B._structure_key(paper))
    mdl = B._build(B._structure_key(paper_prog))
    rng = np.random.default_rng(5)
    N = 64
    z = [rng.uniform(-1, 1, N) for _ in range(mdl.D)]
    z[1], z[2] = rng.uniform(0.9, 1.3, N), rng.uniform(0.6, 0.95, N)     # the lengths l1, l2
    s = [rng.uniform(-1, 1, N) for _ in range(mdl.n)]
    K = list(np.array(B._constants(paper, ref)) * rng.uniform(0.9, 1.1, mdl.nK))   # any constants
    for name in ("P_val", "P_grad", "P_dq", "P_dqg"):
        a = _run(getattr(mdl, name), z + s + K, N)
        b = _run(getattr(ref, name), z + s + K, N)
        scale = np.abs(b).max(axis=1, keepdims=True) + 1e-300
        assert np.max(np.abs(a - b) / scale) < 1e-12, name
        assert getattr(mdl, name).zero == getattr(ref, name).zero, name


def test_rho_numeric_from_the_program_equals_the_compiled_model(paper, paper_prog):
    rng = np.random.default_rng(8)
    N = 200
    th = paper.box.full(paper.box.sample(rng, N))
    t = rng.uniform(0, 1, N)
    e, de = rng.uniform(-0.1, 0.1, (2, N, 2))
    sig = rng.uniform(-1, 1, (N, 2))
    for sigma in (None, sig):
        a = B.rho_numeric(paper_prog, th, t, e, de, sigma=sigma, tau_d=np.ones(2))
        b = B.rho_numeric(paper, th, t, e, de, sigma=sigma, tau_d=np.ones(2))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def test_coulomb_sign_multiplies_an_exact_difference(paper_prog):
    """On the paper box p_i is centred at its nominal value: the sigma coefficient of f is
    KC_p - K0_p = 0 exactly, so sigma = [-1, 1] adds no width (|KC| + |K0| = 60 if recorded
    as two products)."""
    mdl = B._build(B._structure_key(paper_prog))
    K = [arb(k) for k in B._constants(paper_prog, mdl)]
    z = [arb(0.3), arb(1.1), arb(0.8)] + [arb(0)] * 4
    f0 = mdl.P_val.run(ARB, z + [arb(0)] * 2 + K)
    f1 = mdl.P_val.run(ARB, z + [arb(0, 1)] * 2 + K)
    for i in range(2):
        assert arb(f1[i]).rad() < 1e-9 and arb(f1[i]).overlaps(arb(f0[i]))


def test_paper_bound_through_the_program_is_sound_close_and_reproducible(paper_prog):
    res = B.bound_mismatch(paper_prog)
    U = res.k_required
    L = np.array([j.lower for j in res.per_joint])
    assert np.all(U >= SYMPY_L) and np.all(U >= L)           # sound against both witnesses
    assert np.all(np.abs(U / SYMPY_U - 1) <= 0.01)           # within 1 % of the SymPy path's U
    assert np.all((U - L) / L <= 0.01)
    np.testing.assert_allclose(L, SYMPY_L, rtol=1e-9)        # the same witnesses
    again = B.verify_partition(paper_prog, res.partition)
    assert np.array_equal(again, U)                          # arb re-evaluation reproduces U
    res2 = B.bound_mismatch(paper_prog)
    assert res2.partition == res.partition and np.array_equal(res2.k_required, U)


def test_wrong_affine_metadata_fails_loudly(paper):
    """l1 (and lc1, tied to it) enter rho non-affinely (m2 l1**2 in M11): claiming them affine
    must be caught numerically."""
    aff = paper.manipulator.model.affine_parameters
    bad = program_only(paper, affine_parameters=aff + ("l1", "lc1"))
    with pytest.raises(NumericalError, match="not jointly affine"):
        build_from_program(B._structure_key(bad))


# ----------------------------------------------------------------------------------------------
# URDF arms (rctc.model.urdf): the bound from the program, checked against Pinocchio
# ----------------------------------------------------------------------------------------------
pin = pytest.importorskip("pinocchio")
AMPLITUDES = (0.5, 0.4, 0.3, 0.35, 0.3, 0.25, 0.2)
HAND_MADE_INERTIA = (0.01, 10.0)   # NOT certified: unused here (zero initial error: floor tube)


def urdf_problem(robot, *, rel_m=0.1, rel_I=0.1, rel_f=0.2, payload=None, inertias=True, com=None):
    """Masses ±rel_m, each link's inertia tensor scaled by one factor ±rel_I (ties keep the shape,
    so the box stays physical), friction ±rel_f, a payload mass in [0, payload] at the tip,
    (``com = r``) every COM coordinate ±r |c_i| (as ``[uncertainty] com`` of a config);
    q_d,i = mid_i + A_i sin(2 pi t) (closed form below), kp = 5, kv = 3, zero initial error."""
    from rctc.model.urdf import urdf_arm_from
    from rctc.problem.core import Gains, ParameterBox, Trajectory

    arm = urdf_arm_from(robot=robot, viscous=0.5, coulomb=1.0, payload=payload is not None)
    names, nom = arm.parameter_names, np.array(arm.theta)
    ties, src, unc, lo, hi = {}, {}, [], [], []
    for nm, x in zip(names, nom, strict=True):
        if inertias and nm[0] == "I" and nm[1].isdigit() and x != 0.0:
            link = nm[1:-2]
            if link in src:
                ties[nm] = (src[link], x / nom[names.index(src[link])])
                continue
            src[link] = nm
        if com is not None and nm[0] == "c" and nm[1].isdigit():
            i = int(nm[1:-1])
            h = com * float(np.linalg.norm([nom[names.index(f"c{i}{a}")] for a in "xyz"]))
            if h > 0:
                unc.append(nm)
                lo.append(x - h)
                hi.append(x + h)
            continue
        rel = {"m": rel_m, "I": rel_I if inertias else 0.0, "v": rel_f, "p": rel_f}.get(nm[0])
        if rel and nm[1].isdigit() and x != 0.0:
            unc.append(nm)
            lo.append(min(x * (1 - rel), x * (1 + rel)))
            hi.append(max(x * (1 - rel), x * (1 + rel)))
    if payload is not None:
        unc.append("mp")
        lo.append(0.0)
        hi.append(float(payload))
    box = ParameterBox(names, nom, tuple(unc), np.array(lo), np.array(hi), ties)
    mid = 0.5 * (np.array(arm.model.joint_lower) + np.array(arm.model.joint_upper))
    n = arm.n
    traj = Trajectory(tuple(f"{float(mid[i])!r} + {AMPLITUDES[i]}*sin(2*pi*t)" for i in range(n)),
                      (0.0, 1.0), periodic=True)
    prob = Problem(arm, box, traj, Gains(5.0, 3.0, 1e4), np.zeros(n), np.zeros(n), np.zeros(n))
    return prob, arm, mid


class PinocchioRho:
    """rho by Pinocchio (crba, computeCoriolisMatrix, computeGeneralizedGravity) with the
    inertias of ``theta`` set in place (no rctc evaluator; the trajectory in closed form)."""

    def __init__(self, prob, arm, mid):
        self.prob, self.arm, self.mid = prob, arm, mid
        self.names = list(arm.parameter_names)
        self.pm = arm.chain.pinocchio_model()
        self.data = self.pm.createData()
        self.amp = np.array(AMPLITUDES[:arm.n])

    def _side(self, th, q, dq, vel, acc, sig):
        T = dict(zip(self.names, th, strict=True))
        n, pm = self.arm.n, self.pm
        for i in range(1, n + 1):
            I6 = [T[f"I{i}{k}"] for k in ("xx", "xy", "xz", "yy", "yz", "zz")]
            I3 = np.array([[I6[0], I6[1], I6[2]], [I6[1], I6[3], I6[4]], [I6[2], I6[4], I6[5]]])
            pm.inertias[i] = pin.Inertia(T[f"m{i}"], np.array([T[f"c{i}{a}"] for a in "xyz"]), I3)
        if T.get("mp", 0.0) != 0.0:
            tip = pm.frames[pm.getFrameId(self.arm.chain.tip)].placement
            cp = tip.act(np.array([T["cpx"], T["cpy"], T["cpz"]]))
            pm.inertias[n] = pm.inertias[n] + pin.Inertia(T["mp"], cp, np.zeros((3, 3)))
        pm.gravity = pin.Motion(np.array([0.0, 0.0, -T["g"]]), np.zeros(3))
        qq = self.arm.chain.pinocchio_q(q)
        M = pin.crba(pm, self.data, qq)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(pm, self.data, qq, dq)
        G = pin.computeGeneralizedGravity(pm, self.data, qq)
        v = np.array([T[f"v{i}"] for i in range(1, n + 1)])
        p = np.array([T[f"p{i}"] for i in range(1, n + 1)])
        return M @ acc + C @ vel + G + v * dq + p * sig

    def __call__(self, th, t, e, de, sig=None, tau_d=None):
        w = 2 * np.pi
        qd = self.mid + self.amp * np.sin(w * t)
        dqd = self.amp * w * np.cos(w * t)
        ddqd = -self.amp * w * w * np.sin(w * t)
        gam = self.prob.gains.gamma
        q, dq = qd + e, dqd + de
        sig = np.sign(dq) if sig is None else np.asarray(sig, dtype=float)
        out = (self._side(th, q, dq, dqd - gam * e, ddqd - gam * de, sig)
               - self._side(self.prob.box.nominal, q, dq, dq, ddqd, sig))
        return out if tau_d is None else out + np.asarray(tau_d, dtype=float)


def pinocchio_soundness(prob, res, ref, n_samples, seed):
    """Max over samples of |rho_i| / U_i (box x t x tube; half the samples at random vertices of
    the box, where the linear parameters attain their extremes)."""
    rng = np.random.default_rng(seed)
    box, tube = prob.box, res.tube
    worst = np.zeros(prob.n)
    for k in range(n_samples):
        x = box.sample(rng, 1)[0] if k % 2 else np.where(rng.random(box.n_uncertain) < 0.5, box.lo, box.hi)
        th = box.full(x)
        t = rng.uniform(*prob.trajectory.t_range)
        e = rng.uniform(-tube.e_max, tube.e_max)
        de = rng.uniform(-tube.de_max, tube.de_max)
        worst = np.maximum(worst, np.abs(ref(th, t, e, de)) / res.k_required)
    return worst


def _witness_in_pinocchio(res, prob, ref):
    for i, jb in enumerate(res.per_joint):
        w = jb.witness
        th = np.array([w["theta"][nm] for nm in prob.box.names])
        val = ref(th, w["t"], np.array(w["e"]), np.array(w["de"]), w["sigma"], w["tau_d"])
        assert abs(abs(val[i]) - jb.lower) <= 1e-9 * jb.lower, i


@pytest.fixture(scope="module")
def arm3_bound():
    prob, arm, mid = urdf_problem("arm3", inertias=False)
    res = B.bound_mismatch(prob, work_budget=600, n_starts=1)   # small: gaps ~0.4-6 %
    return prob, arm, mid, res


def test_arm3_program_bound_is_sound_against_pinocchio(arm3_bound):
    """arm3 (rctc/robots/arm3.urdf), masses ±10 %, friction ±20 %: 10^4 samples of box x t x tube
    evaluated by Pinocchio never exceed U_i; the witnesses re-evaluate in Pinocchio to L_i."""
    prob, arm, mid, res = arm3_bound
    mdl = B._build(B._structure_key(prob))
    assert mdl.source == "program" and len(mdl.lin) == prob.box.n_uncertain   # all affine: D = 1 + 2n
    assert mdl.D == 1 + 2 * prob.n
    ref = PinocchioRho(prob, arm, mid)
    worst = pinocchio_soundness(prob, res, ref, 10_000, seed=3)
    assert np.all(worst <= 1.0), worst
    L = np.array([j.lower for j in res.per_joint])
    assert np.all(worst * res.k_required > 0.5 * L)   # the samples reach the scale of sup|rho_i|
    _witness_in_pinocchio(res, prob, ref)
    assert np.all(res.k_required >= L) and np.all((res.k_required - L) / L < 0.1)


def test_arm3_partition_re_evaluates_to_U(arm3_bound):
    prob, _, _, res = arm3_bound
    assert np.array_equal(B.verify_partition(prob, res.partition), res.k_required)


def test_rho_numeric_of_a_urdf_arm_equals_pinocchio(arm3_bound):
    prob, arm, mid, _ = arm3_bound
    ref = PinocchioRho(prob, arm, mid)
    rng = np.random.default_rng(4)
    for _ in range(20):
        th = prob.box.full(prob.box.sample(rng, 1))[0]
        t, e, de, sig = rng.uniform(0, 1), *rng.uniform(-0.1, 0.1, (2, prob.n)), rng.uniform(-1, 1, prob.n)
        a = B.rho_numeric(prob, th, t, e, de, sigma=sig)
        b = ref(th, t, e, de, sig)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


@pytest.mark.slow
@pytest.mark.parametrize("robot,payload", [("ur5", None), ("panda", 3.0)])
def test_ur5_panda_program_bounds_are_sound_against_pinocchio(robot, payload):
    """UR5 / Panda (example-robot-data), masses ±10 %, inertia tensors ±10 % (one factor per link),
    friction ±20 %, Panda with a 0–3 kg payload at the flange: 10^5 Pinocchio samples never exceed
    U_i; the witnesses re-evaluate in Pinocchio to L_i; the gap is <= 1 % per joint."""
    prob, arm, mid = urdf_problem(robot, payload=payload)
    res = B.bound_mismatch(prob, work_budget=2000)
    ref = PinocchioRho(prob, arm, mid)
    worst = pinocchio_soundness(prob, res, ref, 100_000, seed=5)
    assert np.all(worst <= 1.0), worst
    _witness_in_pinocchio(res, prob, ref)
    L = np.array([j.lower for j in res.per_joint])
    assert np.all((res.k_required - L) / L <= 0.01)


def test_per_joint_programs_equal_the_full_programs_bitwise(arm3_bound):
    """A per-joint objective runs joint i's restricted programs (f_i, its a_ik and their
    gradients; the lines they need): the same operations, so the same floats as the full ones."""
    from rctc.bound.program_build import joint_programs
    prob = arm3_bound[0]
    mdl = B._build(B._structure_key(prob))
    rng = np.random.default_rng(9)
    N = 16
    K = B._constants(prob, mdl)
    z = [rng.uniform(-1, 1, N) for _ in range(mdl.D)] + [rng.uniform(-1, 1, N) for _ in range(mdl.n)]
    full_v, full_g = mdl.P_val.run(FLOAT, z + K), mdl.P_grad.run(FLOAT, z + K)
    covered = set()
    for i in range(mdl.n):
        jp = joint_programs(mdl, i)
        assert jp.P_val.n_ops <= mdl.P_val.n_ops and jp.P_grad.n_ops <= mdl.P_grad.n_ops
        v, g = jp.val_function(FLOAT)(*(z + K)), jp.grad_function(FLOAT)(*(z + K))
        for k in jp.sel:
            covered.add(k)
            assert np.array_equal(np.broadcast_to(v[k], (N,)), np.broadcast_to(full_v[k], (N,)))
            for j in range(mdl.D):
                o = k * mdl.D + j
                assert jp.grad_nz[o] == mdl.grad_nz[o]
                assert np.array_equal(np.broadcast_to(g[o], (N,)), np.broadcast_to(full_g[o], (N,)))
    assert covered == set(range(mdl.n_val))
    assert joint_programs(mdl, mdl.n).sel is None          # the 2-norm uses the full programs


# ----------------------------------------------------------------------------------------------
# Uncertain centres of mass through first moments (program_build.RelaxedBody): no COM is split
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm3_com():
    return urdf_problem("arm3", inertias=True, com=0.1)


def test_relaxed_ranges_contain_every_true_first_moment(arm3_com):
    """u = c - c0 and P(u) = |u|^2 1 - u u^T at 2000 random points and all vertices of the COM box
    lie in the outward-rounded intervals of RelaxedBody.ranges (closed form of the products)."""
    from rctc.bound.program_build import com_relaxations

    prob = arm3_com[0]
    box = prob.box
    mdl = B._build(B._structure_key(prob))
    rel = com_relaxations(prob.manipulator.model, box.uncertain_names, dict(mdl.ties), mdl.lin)
    assert [b.i for b in rel] == [b.i for b in mdl.relaxed] and len(rel) >= 2
    rng = np.random.default_rng(21)
    names = list(box.names)
    for b in rel:
        lo, hi = (np.array(v) for v in b.ranges(box))
        idx = list(b.c_idx)
        corners = np.array(np.meshgrid(*[[0, 1]] * len(idx))).reshape(len(idx), -1).T
        pts = []
        for k in range(2000 + len(corners)):
            x = box.sample(rng, 1)[0]
            if k >= 2000:
                x[idx] = np.where(corners[k - 2000] > 0, box.hi[idx], box.lo[idx])
            pts.append(dict(zip(names, box.full(x), strict=True)))
        vals = np.array([b.values_at(box, th) for th in pts])
        assert np.all(vals >= lo) and np.all(vals <= hi)
        # the intervals are the ranges (attained at vertices / where u = 0), not much wider
        width = hi - lo
        span = vals.max(axis=0) - vals.min(axis=0)
        assert np.all(span >= 0.5 * width), (b.i, span / width)


def test_relaxed_rho_is_affine_and_equals_the_model_at_true_points(arm3_com):
    """f + sum_k a_k (x_k - c_k) with x = (linear parameters, u, P(u)) at true (m, c) points
    equals rho_numeric (the model's own program) to rounding: the relaxation is exact on true
    points.  The COMs are not split; the masses of their bodies are (u multiplies them)."""
    prob = arm3_com[0]
    box = prob.box
    mdl = B._build(B._structure_key(prob))
    assert not any(nm.startswith("c") for nm in mdl.z_names)
    assert mdl.z_names[1:1 + len(mdl.relaxed)] == [f"m{b.i}" for b in mdl.relaxed]
    assert mdl.D == 1 + len(mdl.relaxed) + 2 * prob.n
    ctx = B._Ctx(prob, mdl, B.compute_tube(prob))
    rng = np.random.default_rng(22)
    n = mdl.n
    for _ in range(20):
        x = box.sample(rng, 1)[0]
        z = rng.uniform(ctx.lo0, ctx.hi0)
        sig = np.sign(rng.uniform(-1, 1, n))
        V = [float(np.ravel(v)[0]) for v in mdl.P_val.run(FLOAT, [np.array([v]) for v in z]
                                                         + [np.array([s_]) for s_ in sig] + ctx.K)]
        xx = np.array(x)
        for m_, j in enumerate(mdl.nl):      # the split parameters (the masses) from z
            xx[j] = z[1 + m_]
        nn = len(mdl.nl)
        th = dict(zip(box.names, box.full(xx), strict=True))
        xl = np.array([th[mdl.unc[j]] for j in mdl.lin]
                      + [v for b in mdl.relaxed for v in b.values_at(box, th)])
        assert np.all((xl >= ctx.lo_lin) & (xl <= ctx.hi_lin))
        rho = np.array(V[:n])
        for o, (i, kk) in enumerate(mdl.a_pairs):
            rho[i] += V[n + o] * (xl[kk] - ctx.c[kk])
        ref = B.rho_numeric(prob, box.full(xx), z[0], z[1 + nn:1 + nn + n], z[1 + nn + n:], sigma=sig)
        np.testing.assert_allclose(rho, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())


@pytest.mark.slow
def test_arm3_com_bound_is_sound_against_pinocchio(arm3_com):
    """arm3 with masses, inertias, COMs (±10 % of |c_i| per axis) and friction uncertain: the COMs
    are relaxed, not split; 10^4 Pinocchio samples never exceed U_i; the witnesses
    (true COMs) re-evaluate in Pinocchio to L_i.  Budget 2000: U = [2.390, 3.910, 1.243] vs
    [2.545, 3.874, 1.234] with the COMs split, L = [2.338, 3.851, 1.230] both ways (the relaxation
    costs ~1 % on joints 2-3 here, where the COM ranges are ±10 % of |c| per axis)."""
    prob, arm, mid = arm3_com
    res = B.bound_mismatch(prob, work_budget=2000, n_starts=1)
    ref = PinocchioRho(prob, arm, mid)
    worst = pinocchio_soundness(prob, res, ref, 10_000, seed=7)
    assert np.all(worst <= 1.0), worst
    _witness_in_pinocchio(res, prob, ref)
    for jb in res.per_joint:   # the witness COMs are inside the box
        x = np.array([jb.witness["theta"][u] for u in prob.box.uncertain_names])
        assert prob.box.contains(x)
    L = np.array([j.lower for j in res.per_joint])
    assert np.all(res.k_required >= L) and np.all((res.k_required - L) / L < 0.04)


@pytest.mark.slow
def test_panda_payload_example_is_sound_against_pinocchio():
    """The shipped panda-payload example (masses, COMs, inertias ±10 %, payload 0-3 kg, friction
    ±20 %; COMs relaxed, not split) at a small work budget (200: CI time; U is rigorous at any
    budget): 10^4 seeded samples of box x time x tube evaluated with Pinocchio (the verifier's own
    parse of the URDF, not rctc's programs; a quarter of each parameter at each end of its range)
    never exceed U_i; each witness (a true COM) re-evaluates with Pinocchio to L_i.  Issue 12's
    gap target (<= 1 %) is not met yet (budget 2000: gaps 0.2-3.7 %, reports/robots.md)."""
    from rctc.certificate import independent_spatial as isp
    from rctc.certificate.independent import trajectory_functions
    from rctc.problem.config import load_config

    cfg = load_config("panda-payload")
    c, prob = cfg.resolved, cfg.problem
    n = prob.n
    res = B.bound_mismatch(prob, rel_gap=c["bound"]["rel_gap"], work_budget=200, workers=2)
    mdl = B._build(B._structure_key(prob))
    assert len(mdl.relaxed) == n and mdl.D == 1 + 3 * n      # every COM relaxed, masses split
    unc = c["uncertainty"]["absolute"]
    U = res.k_required
    for i, jb in enumerate(res.per_joint):
        w = jb.witness
        r = isp.rho_at(c, {k: w["theta"][k] for k in unc}, w["t"], w["e"], w["de"], w["sigma"], w["tau_d"])
        assert abs(abs(r[i]) - jb.lower) <= 1e-9 * jb.lower, i
        assert all(lo <= w["theta"][k] <= hi for k, (lo, hi) in unc.items())
    N = 10_000
    rng = np.random.default_rng(20261216)
    vals = {}
    for k, (lo, hi) in unc.items():
        u = rng.random(N)
        vals[k] = np.where(u < 0.25, lo, np.where(u < 0.5, hi, rng.uniform(lo, hi, N)))
    t0, t1 = c["trajectory"]["t_range"]
    t = rng.uniform(t0, t1, N)
    e = rng.uniform(-1, 1, (N, n)) * res.tube.e_max
    de = rng.uniform(-1, 1, (N, n)) * res.tube.de_max
    f = trajectory_functions(tuple(c["trajectory"]["q_d"]))
    dq = np.array([f(x)[1] for x in t], float) + de
    r = isp.rho_batch(c, vals, t, e, de, np.sign(dq), np.zeros((N, n)))
    worst = np.max(np.abs(r), axis=0) + np.asarray(c["disturbance"]["bound"], float)
    assert np.all(worst <= U), worst / U
    L = np.array([j.lower for j in res.per_joint])
    assert np.all(worst >= 0.8 * L)                          # the samples reach the scale of L
    assert np.all(U >= L)


@pytest.mark.slow
def test_relaxed_com_bound_is_identical_for_one_and_two_workers(arm3_com):
    """Determinism with the COM relaxation: the same U, L, witnesses and partition on 1 and 2
    worker processes (identity)."""
    prob = arm3_com[0]
    a = B.bound_mismatch(prob, work_budget=150, n_starts=1, workers=1)
    b = B.bound_mismatch(prob, work_budget=150, n_starts=1, workers=2)
    assert np.array_equal(a.k_required, b.k_required)
    assert [j.lower for j in a.per_joint] == [j.lower for j in b.per_joint]
    assert [j.witness for j in a.per_joint] == [j.witness for j in b.per_joint]
    assert a.partition == b.partition
    assert np.array_equal(B.verify_partition(prob, a.partition), a.k_required)
