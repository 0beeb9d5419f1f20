"""The verifier's own rigorous re-check of a URDF certificate's partition
(:mod:`rctc.certificate.independent_spatial_rigorous`).

References: Pinocchio (``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity`` on the
verifier's own re-read of the URDF, :class:`rctc.certificate.independent_spatial.PinArm`) for the
dynamics; Pinocchio samples of rho (lower bounds) and the certificate's witnessed ``L_i`` for the
partition bounds; the recorded ``U_i`` lowered by 5 % for the hostile copy.
"""
from __future__ import annotations

import ast
import functools
import json
from pathlib import Path

import numpy as np
import pytest
from flint import arb

from rctc.certificate import independent_spatial as isp
from rctc.certificate import independent_spatial_rigorous as isr
from rctc.problem.config import load_config

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "rctc" / "examples"

ARM3P_TOML = """
name = "arm3p"
[model]
robot = "arm3p"
payload = true
offsets = [2, 3]
[model.friction]
viscous = 0.2
coulomb = 0.3
[model.parameters]
mp = 0.25
[uncertainty]
mass = 0.10
[trajectory]
kind = "sine"
center = [0.0, 0.05, 0.2]
amplitude = [0.5, 0.02, 0.3]
frequency = 0.5
[disturbance]
bound = 0.1
[gains]
kp = 25.0
kv = 10.0
k = 5.0
"""


def _config(name, tmp_path=None):
    if name == "arm3p":
        p = tmp_path / "arm3p.toml"
        p.write_text(ARM3P_TOML)
        return json.loads(json.dumps(load_config(p).resolved))
    return json.loads(json.dumps(load_config(EX / f"{name}.toml").resolved))


def test_the_module_imports_nothing_of_the_generator():
    """AST scan: no rctc.model / rctc.bound / rctc.problem / rctc.sim (that is the point)."""
    src = (ROOT / "rctc" / "certificate" / "independent_spatial_rigorous.py").read_text()
    bad = []
    for node in ast.walk(ast.parse(src)):
        mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        bad += [m for m in mods if m.split(".")[:2] in (["rctc", "model"], ["rctc", "bound"],
                                                        ["rctc", "problem"], ["rctc", "sim"])]
    assert bad == []


def _random_theta(cfg, rng):
    th = {k: float(v) * rng.uniform(0.8, 1.2) for k, v in cfg["model"]["parameters"].items()}
    if cfg["model"].get("payload"):
        th.update(mp=0.4, cpx=0.03, cpy=-0.01, cpz=0.02)
    for i in cfg["model"].get("offsets", []):
        th.update({f"d{i}x": 0.004, f"d{i}y": -0.003, f"d{i}z": 0.002})
    return th


@pytest.mark.parametrize("name", ["arm3", "arm3p", "ur5", "panda-payload"])
def test_own_M_Cv_G_match_pinocchio(name, tmp_path):
    """Own M, C(q, dq) v (Christoffel from M by duals) and G vs Pinocchio's crba,
    computeCoriolisMatrix @ v, computeGeneralizedGravity at random points: within 1e-9
    (arm3p: continuous, unaligned prismatic and revolute joints, offsets and a payload COM)."""
    cfg = _config(name, tmp_path)
    pa, own = isp.pin_arm(cfg), isr.own_arm(cfg)
    n = pa.n
    rng = np.random.default_rng(7)
    for _ in range(3):
        th = _random_theta(cfg, rng)
        q, dq, v = rng.uniform(-2, 2, (3, n))
        pa.set_theta(th)
        M, C, G = pa.parts(q, dq)
        par = {k: arb(x) for k, x in th.items()}
        A = [arb(x) for x in q]
        fr = own.frames(A, par)
        Mo, Go = own.mass_gravity(fr, par)
        Mo = np.array([[float(arb(x).mid()) for x in row] for row in Mo])
        Go = np.array([float(arb(x).mid()) for x in Go])
        tau = own.tau(A, [arb(x) for x in dq], [arb(x) for x in v], [arb(0)] * n, par)
        Cv = np.array([float(x.mid()) for x in tau]) - Go
        scale = 1.0 + np.abs(M).max()
        assert np.abs(Mo - M).max() <= 1e-9 * scale
        assert np.abs(Go - G).max() <= 1e-9 * (1.0 + np.abs(G).max())
        assert np.abs(Cv - C @ v).max() <= 1e-9 * (1.0 + np.abs(C @ v).max())


def test_arb_enclosure_contains_the_float_values():
    """tau over a ball of joint angles / rates (radius 1e-2) contains Pinocchio's M a + C v + G at
    random points inside it (the enclosure is outward rounded and covers the ball)."""
    cfg = _config("arm3")
    pa, own = isp.pin_arm(cfg), isr.own_arm(cfg)
    n = pa.n
    rng = np.random.default_rng(3)
    th = _random_theta(cfg, rng)
    pa.set_theta(th)
    par = {k: arb(x) for k, x in th.items()}
    q0, dq0, v0, a0 = rng.uniform(-1.5, 1.5, (4, n))
    r = 1e-2
    enc = own.tau(*([arb(x, r) for x in y] for y in (q0, dq0, v0, a0)), par)
    for _ in range(20):
        q, dq, v, a = (y + rng.uniform(-r, r, n) for y in (q0, dq0, v0, a0))
        M, C, G = pa.parts(q, dq)
        ref = M @ a + C @ v + G
        for i in range(n):
            assert enc[i].contains(arb(float(ref[i]), 1e-12)), (i, enc[i], ref[i])
    assert max(float(x.rad()) for x in enc) < 1.0   # and it is not vacuous


def test_dual_derivatives():
    """Nested duals: d/dx and d^2/dx^2 of sin(x) * x (closed form), a higher level outer."""
    x0 = arb(0.7)
    inner = isr.Dual(1, x0, {0: 1})
    outer = isr.Dual(2, inner, {0: isr.Dual(1, arb(1), {})})
    s, _c = isr._sincos(outer)
    y = s * outer
    d1 = y.d[0].v          # d/dx at level 2
    d2 = y.d[0].d[0]       # d^2/dx^2
    assert abs(float((d1 - (x0.sin() + x0 * x0.cos())).mid())) < 1e-14
    assert abs(float((d2 - (2 * x0.cos() - x0 * x0.sin())).mid())) < 1e-14


def _balanced(depth):
    return [-1] if depth == 0 else [0] + _balanced(depth - 1) + _balanced(depth - 1)


def _small_partition(cfg, e_max, de_max, code):
    n = len(cfg["model"]["joints"])
    t0, t1 = cfg["trajectory"]["t_range"]
    dims = ["t"] + [f"e{i + 1}" for i in range(n)] + [f"de{i + 1}" for i in range(n)]
    return {"dims": dims, "domain_lo": [t0] + [-e_max] * n + [-de_max] * n,
            "domain_hi": [t1] + [e_max] * n + [de_max] * n,
            "tube": {"e_max": [e_max] * n, "de_max": [de_max] * n},
            "trees": {f"joint{i + 1}": list(code) for i in range(n)}}


def _sampled_max(cfg, e_max, de_max, N, seed=5):
    """max over N Pinocchio samples of time x tube corners of ``max_x |rho_i| + d_i`` (lower
    bounds of sup |rho_i| + d_i): rho is affine in the uncertain parameters (all of arm3's are
    affine), so at each sample the maximum over the parameter box is ``|rho(c)| + sum_k
    |rho(c + r_k e_k) - rho(c)|`` (parameters at their centres ``c``, half-widths ``r``)."""
    rng = np.random.default_rng(seed)
    n = len(cfg["model"]["joints"])
    unc = cfg["uncertainty"]["absolute"]
    c = {k: np.full(N, 0.5 * (lo + hi)) for k, (lo, hi) in unc.items()}
    # parameters rho is not affine in (COMs): at one end of their range, chosen at random
    nonaff = {k: v for k, v in unc.items() if k[0] == "c"}
    for k, (lo, hi) in nonaff.items():
        c[k] = np.where(rng.random(N) < 0.5, lo, hi)
    unc = {k: v for k, v in unc.items() if k not in nonaff}
    t = rng.uniform(*cfg["trajectory"]["t_range"], N)
    e = rng.choice([-1.0, 1.0], (N, n)) * e_max
    de = rng.choice([-1.0, 1.0], (N, n)) * de_max
    f = isp.trajectory_functions(tuple(cfg["trajectory"]["q_d"]))
    sig = np.sign(np.array([f(x)[1] for x in t]) + de)

    def rho(vals):
        return isp.rho_batch(cfg, vals, t, e, de, sig, np.zeros((N, n)))

    r0 = rho(c)
    tot = np.abs(r0)
    for k, (lo, hi) in unc.items():
        tot = tot + np.abs(rho({**c, k: np.full(N, hi)}) - r0)
    return tot.max(axis=0) + np.asarray(cfg["disturbance"]["bound"], float)


def test_partition_bounds_are_above_pinocchio_samples_and_tight():
    """A hand-made 8-leaf partition of arm3 over t in [0.2, 0.45] (tube e 1e-4, de 1e-3): every
    own bound is >= the maximum over 40 Pinocchio samples (exact over the parameter box at each
    sample: a lower bound) and within 3 % of it; a face token that claims monotonicity in t
    on the root (false here) is refused, so that bound equals the plain root leaf's."""
    cfg = _config("arm3")
    cfg["trajectory"]["t_range"] = [0.2, 0.45]
    part = _small_partition(cfg, 1e-4, 1e-3, _balanced(3))
    out = isr.partition_upper_bounds(cfg, part)
    low = _sampled_max(cfg, 1e-4, 1e-3, 40)
    up = np.asarray(out["per_joint"])
    assert np.all(low <= up), (low, up)
    assert np.all(up <= 1.03 * low), (low, up)
    assert out["boxes"] == 8 and out["refined"] == 0 and out["interval"] == []
    assert set(out["affine"]) == set(cfg["uncertainty"]["absolute"])
    # a hostile face token (dim 0 = t, lower side) on the root: not provable -> the whole box
    D = len(part["dims"])
    plain = isr.partition_upper_bounds(cfg, {**part, "trees": {k: [-1] for k in part["trees"]}})
    face = isr.partition_upper_bounds(cfg, {**part, "trees": {k: [D, -1] for k in part["trees"]}})
    assert face["per_joint"] == plain["per_joint"]
    assert np.all(np.asarray(plain["per_joint"]) >= up)


def test_unsplit_coms_are_extra_interval_dims_and_the_bound_stays_above_samples():
    """arm3 with every COM +-5 mm that the partition does not split (the generator relaxes COMs
    through first moments): the COMs become extra interval dims, and the own bounds on a 4-leaf
    partition stay above 40 Pinocchio samples (COMs at random ends, the affine parameters at the
    worst vertex) and within 25 % of them."""
    cfg = json.loads(json.dumps(load_config(EX / "arm3.toml",
                                            overrides=["uncertainty.com_absolute=0.005"]).resolved))
    cfg["trajectory"]["t_range"] = [0.2, 0.3]
    part = _small_partition(cfg, 1e-4, 1e-3, _balanced(2))
    out = isr.partition_upper_bounds(cfg, part)
    assert sorted(out["interval"]) == sorted(k for k in cfg["uncertainty"]["absolute"] if k[0] == "c")
    up = np.asarray(out["per_joint"])
    low = _sampled_max(cfg, 1e-4, 1e-3, 40)
    assert np.all(low <= up), (low, up)
    assert np.all(up <= 1.25 * low), (low, up)


def test_refinement_budget_and_bad_partitions():
    """Targets below the bound: refinement spends at most the budget and says when it ran out;
    a partition that does not cover the tube or names unknown dims is bad input."""
    from rctc.errors import InputError

    cfg = _config("arm3")
    cfg["trajectory"]["t_range"] = [0.2, 0.45]
    part = _small_partition(cfg, 1e-4, 1e-3, _balanced(1))
    base = isr.partition_upper_bounds(cfg, part)
    low = isr.partition_upper_bounds(cfg, part, refine_to=[0.5 * u for u in base["per_joint"]],
                                     max_extra_boxes=6)
    assert low["exhausted"] and low["refined"] <= 6
    assert all(a <= b for a, b in zip(low["per_joint"], base["per_joint"], strict=True))
    bad = dict(part, tube={"e_max": [2e-4] * 3, "de_max": [1e-3] * 3})
    with pytest.raises(InputError, match="partition.domain"):
        isr.partition_upper_bounds(cfg, bad)
    with pytest.raises(InputError, match="partition.dims"):
        isr.partition_upper_bounds(cfg, dict(part, dims=["t", "c1x"] + part["dims"][1:]))
    with pytest.raises(InputError, match="partition.trees: expected a complete preorder code"):
        isr.partition_upper_bounds(cfg, dict(part, trees={k: [0, -1] for k in part["trees"]}))
    with pytest.raises(InputError, match="partition.trees.joint2"):
        isr.partition_upper_bounds(cfg, dict(part, trees={"joint1": [-1]}))


# ------------------------------------------------------------------------------------------------
# the batched NumPy interval path (IV)
# ------------------------------------------------------------------------------------------------
def _arb_range(f, lo, hi, k=200):
    """arb enclosures (200 bits) of ``f`` at ``k`` points of ``[lo, hi]`` (both ends included):
    the true values lie in them (python-flint's rigorous rounding)."""
    xs = np.linspace(lo, hi, k)
    return [f(arb(float(x))) for x in list(xs) + [lo, hi]]


@pytest.fixture
def prec200():
    from flint import ctx
    old = ctx.prec
    ctx.prec = 200
    try:
        yield
    finally:
        ctx.prec = old


def _inside(v, lo, hi) -> bool:
    """The arb ball ``v`` lies inside ``[lo, hi]`` (compared in arb: no rounding)."""
    return bool(arb(float(lo)) <= v and v <= arb(float(hi)))


def test_iv_sin_cos_enclose_arb_on_random_intervals_and_extrema(prec200):
    """Reference: arb's sin / cos (200 bits) at 200 points of each of 300 random intervals
    (widths 1e-12 to 4, centres up to +-50 rad), of intervals around pi/2 + 2 k pi (sin = 1
    inside) and wide ones (>= 2 pi: [-1, 1]): every arb value lies inside the IV result; the IV
    result is within 1e-14 of the sampled range for narrow intervals (not a blind [-1, 1])."""
    rng = np.random.default_rng(12)
    c = rng.uniform(-50, 50, 300)
    w = 10.0 ** rng.uniform(-12, np.log10(4.0), 300)
    lo, hi = c - w / 2, c + w / 2
    k = np.arange(-5, 6)
    lo = np.concatenate([lo, 0.5 * np.pi + 2 * np.pi * k - 1e-9, [-3.0, 10.0]])
    hi = np.concatenate([hi, 0.5 * np.pi + 2 * np.pi * k + 1e-9, [3.3, 17.0]])
    x = isr.IV(lo, hi)
    for name, res in (("sin", x.sin()), ("cos", x.cos())):
        for j in range(lo.size):
            vals = _arb_range(lambda a, nm=name: getattr(a, nm)(), float(lo[j]), float(hi[j]))
            assert all(_inside(v, res.lo[j], res.hi[j]) for v in vals), (name, lo[j], hi[j])
            if hi[j] - lo[j] < 1e-3:
                mn = min(float(v.mid()) for v in vals)
                mx = max(float(v.mid()) for v in vals)
                assert mn - res.lo[j] < 1e-14 and res.hi[j] - mx < 1e-14
    s = x.sin()
    assert np.all(s.hi[300:311] == 1.0)                 # sin reaches 1 at pi/2 + 2 k pi
    assert s.lo[-2] == -1.0 and s.hi[-2] == 1.0          # width 6.3 > 2 pi
    assert s.lo[-1] == -1.0 and s.hi[-1] == 1.0


def test_iv_arithmetic_encloses_arb(prec200):
    """+, -, * of random intervals (mixed signs, 0-d constants, Python numbers): the exact
    results (arb at 200 bits: sums and products of doubles are exact there) at the operands'
    end points lie inside the IV results (rounded outward)."""
    rng = np.random.default_rng(3)
    a_lo = rng.uniform(-3, 3, 200)
    a_hi = a_lo + 10.0 ** rng.uniform(-15, 0, 200)
    b_lo = rng.uniform(-3, 3, 200)
    b_hi = b_lo + 10.0 ** rng.uniform(-15, 0, 200)
    A, Bv = isr.IV(a_lo, a_hi), isr.IV(b_lo, b_hi)
    c = isr.IV(0.1)                                     # a thin 0-d constant (the double 0.1)
    ops = {"add": (A + Bv, lambda p, q: p + q), "sub": (A - Bv, lambda p, q: p - q),
           "mul": (A * Bv, lambda p, q: p * q), "cmul": (A * c, lambda p, q: p * arb(0.1)),
           "rsub": (1 - A, lambda p, q: 1 - p), "fmul": (0.3 * A, lambda p, q: p * arb(0.3)),
           "neg": (-A, lambda p, q: -p)}
    for op, (res, f) in ops.items():
        for j in range(200):
            for p in (a_lo[j], a_hi[j]):
                for q in (b_lo[j], b_hi[j]):
                    v = f(arb(float(p)), arb(float(q)))
                    assert _inside(v, res.lo[j], res.hi[j]), (op, j)
    # the product's end points are the hull of the four end products widened by a few ulp only
    for j in range(200):
        prods = [float(p) * float(q) for p in (a_lo[j], a_hi[j]) for q in (b_lo[j], b_hi[j])]
        lo_ = (A * Bv).lo[j]
        assert lo_ < min(prods) and min(prods) - lo_ <= 2.0 ** -50 * abs(min(prods)) + 1e-300


def _random_cells(s, B, rng, rel=0.03):
    lo0, hi0 = s.ext_lo, s.ext_hi
    D = lo0.size
    w = (hi0 - lo0) * rng.uniform(0.0, rel, (B, D))
    LO = lo0 + (hi0 - lo0 - w) * rng.uniform(size=(B, D))
    return LO, LO + w


def _pin_points_in_cells(cfg, s, LO, HI, rng, k):
    """``k`` random points of each cell (affine parameters at random vertices of their box) and
    Pinocchio's rho there: ``(cell index, |rho| + d, rho)``."""
    n = s.n
    unc = cfg["uncertainty"]["absolute"]
    B = LO.shape[0]
    cell = np.repeat(np.arange(B), k)
    Z = LO[cell] + (HI[cell] - LO[cell]) * rng.uniform(size=(cell.size, LO.shape[1]))
    vals = {nm: Z[:, s.zdims.index(nm)] for nm in s.nl + s.extra}
    for nm in s.lin:
        a, b = unc[nm]
        vals[nm] = np.where(rng.random(cell.size) < 0.5, a, b)
    t = Z[:, 0]
    e = Z[:, 1 + len(s.nl):1 + len(s.nl) + n]
    de = Z[:, 1 + len(s.nl) + n:1 + len(s.nl) + 2 * n]
    f = isp.trajectory_functions(tuple(cfg["trajectory"]["q_d"]))
    sig = np.sign(np.array([f(x)[1] for x in t]) + de)
    r = np.asarray(isp.rho_batch(cfg, vals, t, e, de, sig, np.zeros((cell.size, n))), float)
    return cell, np.abs(r) + np.asarray(cfg["disturbance"]["bound"], float), r


@pytest.mark.parametrize("name", ["arm3", pytest.param("ur5", marks=pytest.mark.slow)])
def test_batch_evaluator_encloses_pinocchio_and_agrees_with_arb(name):
    """Random cells of arm3 (COMs +-5 mm as extra interval dims) and UR5 (the shipped example:
    COMs and payload COM as extra dims): at 20 random points per cell (Pinocchio's rho, the
    affine parameters at random vertices) ``rho_i`` lies in the batch enclosure and ``|rho_i| +
    d_i`` below the batch bound; the value attained at the cell centre (rounded down) is below
    the bound; the arb reference path bounds the same cells above the same samples, and the
    two rigorous bounds differ by < 10 %."""
    ov = ["uncertainty.com_absolute=0.005"] if name == "arm3" else []
    cfg = json.loads(json.dumps(load_config(EX / f"{name}.toml", overrides=ov).resolved))
    part = _small_partition(cfg, 1e-3, 1e-2, [-1])
    s = isr._prepare(cfg, part, ())
    rng = np.random.default_rng(7)
    B = 12 if name == "ur5" else 24
    LO, HI = _random_cells(s, B, rng)
    per, low, elo, ehi, *_ = isr._BatchEvaluator(s).evaluate(LO, HI)
    cell, absr, r = _pin_points_in_cells(cfg, s, LO, HI, rng, 20)
    assert np.all(elo[cell] <= r + 1e-12) and np.all(r - 1e-12 <= ehi[cell])
    assert np.all(absr <= per[cell])
    assert np.all(low <= per) and np.all(low > 0)
    smax = np.zeros_like(per)
    np.maximum.at(smax, cell, absr)
    ev = isr._Evaluator(s, 0, {})
    for b in range(2):
        pa = np.array([float(x) for x in ev._evaluate(LO[b], HI[b])[0]])
        assert np.all(smax[b] <= pa) and np.all(smax[b] <= per[b])
        assert np.all(np.abs(per[b] - pa) <= 0.1 * pa), (per[b], pa)


@pytest.mark.parametrize("name", ["arm3", pytest.param("ur5", marks=pytest.mark.slow)])
def test_relaxed_moments_enclose_pinocchio_at_random_coms(name):
    """The batch path's relaxation of unsplit COMs (first moments h = m c and P = m (|c|^2 1 -
    c c^T) as affine parameters over their hull): on random cells of the reduced dims, Pinocchio's
    rho at 20 random points per cell -- COMs uniform in their +-5 mm box, the affine parameters
    at random vertices -- lies in the enclosure and |rho_i| + d_i below the bound; every COM of
    the example is relaxed (no COM left as an interval dim)."""
    ov = ["uncertainty.com_absolute=0.005"] if name == "arm3" else []
    cfg = json.loads(json.dumps(load_config(EX / f"{name}.toml", overrides=ov).resolved))
    part = _small_partition(cfg, 1e-3, 1e-2, [-1])
    s = isr._prepare(cfg, part, ())
    sm = isr._moment_setup(s)
    n = s.n
    assert sm.mom_links == list(range(1, n + 1))
    assert all(not nm.startswith("c") or nm.startswith("cp") for nm in sm.extra)
    rng = np.random.default_rng(11)
    LO, HI = _random_cells(sm, 16, rng)
    per, low, elo, ehi, *_ = isr._BatchEvaluator(sm).evaluate(LO, HI)
    # the points: the reduced dims inside the cells, the relaxed COMs anywhere in their box
    k = 20
    cell = np.repeat(np.arange(LO.shape[0]), k)
    Z = LO[cell] + (HI[cell] - LO[cell]) * rng.uniform(size=(cell.size, LO.shape[1]))
    unc = cfg["uncertainty"]["absolute"]
    vals = {nm: Z[:, sm.zdims.index(nm)] for nm in sm.nl + sm.extra}
    for l in sm.mom_links:
        for a in "xyz":
            lo_, hi_ = unc[f"c{l}{a}"]
            vals[f"c{l}{a}"] = rng.uniform(lo_, hi_, cell.size)
    for nm in s.lin:
        lo_, hi_ = unc[nm]
        vals[nm] = np.where(rng.random(cell.size) < 0.5, lo_, hi_)
    t = Z[:, 0]
    e = Z[:, 1 + len(s.nl):1 + len(s.nl) + n]
    de = Z[:, 1 + len(s.nl) + n:1 + len(s.nl) + 2 * n]
    f = isp.trajectory_functions(tuple(cfg["trajectory"]["q_d"]))
    sig = np.sign(np.array([f(x)[1] for x in t]) + de)
    r = np.asarray(isp.rho_batch(cfg, vals, t, e, de, sig, np.zeros((cell.size, n))), float)
    assert np.all(elo[cell] <= r + 1e-12) and np.all(r - 1e-12 <= ehi[cell])
    assert np.all(np.abs(r) + np.asarray(cfg["disturbance"]["bound"], float) <= per[cell])


@pytest.mark.slow
def test_batch_and_arb_paths_agree_on_a_partition_with_faces_and_refinement():
    """The 8-leaf arm3 partition: the batch path (chunks of 3 cells, so several batches) and
    the arb path visit the same boxes (8), bound every joint above Pinocchio samples and within
    1 % of each other; a target below the bound with a budget of 10 refinements: both spend
    <= 10, say exhausted, and stay above the samples."""
    cfg = _config("arm3")
    cfg["trajectory"]["t_range"] = [0.2, 0.45]
    part = _small_partition(cfg, 1e-4, 1e-3, _balanced(3))
    low = _sampled_max(cfg, 1e-4, 1e-3, 40)
    b = isr.partition_upper_bounds(cfg, part, chunk=3)
    a = isr.partition_upper_bounds(cfg, part, method="arb")
    assert b["boxes"] == a["boxes"] == 8 and b["method"] == "batch"
    ub, ua = np.asarray(b["per_joint"]), np.asarray(a["per_joint"])
    assert np.all(low <= ub) and np.all(low <= ua) and np.all(np.abs(ub - ua) <= 0.01 * ua)
    assert np.all(np.asarray(b["attained"]) <= ub)
    tgt = [0.5 * u for u in b["per_joint"]]
    rb = isr.partition_upper_bounds(cfg, part, refine_to=tgt, max_extra_boxes=10)
    assert rb["exhausted"] and rb["refined"] <= 10 and np.all(low <= np.asarray(rb["per_joint"]))
    assert np.all(np.asarray(rb["per_joint"]) <= ub)
    with pytest.raises(Exception, match="method"):
        isr.partition_upper_bounds(cfg, part, method="fast")


# ------------------------------------------------------------------------------------------------
# "could not confirm" (inconclusive) vs "found wrong" (invalid)
# ------------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _own_for_semantics_cached():
    cfg = _config("arm3")
    cfg["trajectory"]["t_range"] = [0.2, 0.45]
    part = _small_partition(cfg, 1e-4, 1e-3, _balanced(1))
    base = isr.partition_upper_bounds(cfg, part)
    return json.dumps([cfg, part, base])


def _own_for_semantics():
    return json.loads(_own_for_semantics_cached())


def test_enclosure_above_U_without_a_point_above_U_is_unconfirmed_not_invalid():
    """U_2 just above the value attained at a box centre and below the own enclosure, no
    refinement budget: the own check returns 'not confirmed' naming the joint, the enclosure, the
    target and the budget (verify: inconclusive), it does not raise Fail."""
    from rctc.certificate.verify import upper_bounds as ub
    cfg, part, base = _own_for_semantics()
    att, up = base["attained"][1], base["per_joint"][1]
    assert att < up / (1 + 1e-3) ** 2
    rec = list(base["per_joint"])
    rec[1] = att * (1 + 1e-4)
    target = [u * (1 + 1e-3) for u in rec]
    own = isr.partition_upper_bounds(cfg, part, refine_to=target, max_extra_boxes=0)
    assert own["exhausted"] and own["per_joint"][1] > target[1]
    cert = {"verdict": "not_certified", "k_given": [0.0] * 3}
    msgs = ub._urdf_own_verdicts(cert, own, np.asarray(own["per_joint"]), rec, target)
    assert len(msgs) == 1 and msgs[0].startswith("joint 2: rho.per_joint[1].upper")
    assert "budget of 0 (exhausted)" in msgs[0] and "could not confirm" in msgs[0]
    assert repr(target[1]) in msgs[0] and repr(own["per_joint"][1]) in msgs[0]


def test_U_below_an_attained_value_is_invalid():
    """U_2 lowered below the value the verifier attains at a box centre (a rigorous lower bound
    of sup |rho_2| + d_2): Fail (invalid), naming the field and the point."""
    from rctc.certificate.verify import upper_bounds as ub
    from rctc.certificate.verify.context import Fail, Unconfirmed
    cfg, part, base = _own_for_semantics()
    rec = list(base["per_joint"])
    rec[1] = 0.99 * base["attained"][1]
    target = [u * (1 + 1e-3) for u in rec]
    own = isr.partition_upper_bounds(cfg, part, refine_to=target, max_extra_boxes=4)
    cert = {"verdict": "not_certified", "k_given": [0.0] * 3}
    with pytest.raises(Fail, match=r"rho\.per_joint\[1\]\.upper = .* is wrong: the verifier's own "
                                   r"model attains \|rho_2\| \+ d_2 >= .* at a point of the domain "
                                   r"\(t=") as ex:
        ub._urdf_own_verdicts(cert, own, np.asarray(own["per_joint"]), rec, target)
    assert not isinstance(ex.value, Unconfirmed)
    # a certified verdict with k_2 below the attained value: invalid too
    cert = {"verdict": "certified", "k_given": [10.0, 0.99 * base["attained"][1], 10.0]}
    with pytest.raises(Fail, match=r"k_given\[1\] = .* is wrong"):
        ub._urdf_own_verdicts(cert, own, np.asarray(own["per_joint"]), base["per_joint"],
                              [u * (1 + 1e-3) for u in base["per_joint"]])


def test_cli_verify_exit_4_when_a_check_is_unconfirmed(tmp_path, monkeypatch, capsys):
    """The registry and the CLI: a check raising Unconfirmed (every other check passing) ->
    status 'inconclusive', exit 4, 'NOT VERIFIED (inconclusive)' and '[UNCONFIRMED]'; a plain
    Fail next to it -> invalid, exit 1."""
    from rctc.certificate.verify import registry
    from rctc.certificate.verify.context import Fail, Unconfirmed
    from rctc.cli import main

    def unconfirmed(ctx):
        raise Unconfirmed("joint 2: not confirmed within the budget")

    def failed(ctx):
        raise Fail("rho.per_joint[0].upper is wrong")

    p = tmp_path / "c.json"
    p.write_text(json.dumps({"verdict": "certified"}))
    monkeypatch.setattr(registry, "CHECKS", (("schema", lambda ctx: "ok"),
                                             ("upper_bounds", unconfirmed)))
    res = registry.verify_certificate({"verdict": "certified"})
    assert res.status == "inconclusive" and not res.valid and res.inconclusive
    assert res.to_dict()["status"] == "inconclusive"
    assert main(["verify", str(p)]) == 4
    out = capsys.readouterr().out
    assert "NOT VERIFIED (inconclusive)" in out and "[UNCONFIRMED] upper_bounds" in out
    monkeypatch.setattr(registry, "CHECKS", (("schema", lambda ctx: "ok"),
                                             ("upper_bounds", unconfirmed), ("tube", failed)))
    assert registry.verify_certificate({"verdict": "certified"}).status == "invalid"
    assert main(["verify", str(p)]) == 1
    assert "INVALID" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------------
# a real arm3 certificate (certify ~30 s: slow)
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm3_cert():
    from rctc.certificate import certify
    cfg = load_config(EX / "arm3.toml", overrides=["simulation.enabled=false"])
    return json.loads(json.dumps(certify(cfg).data))


@pytest.mark.slow
def test_recheck_confirms_a_real_arm3_certificate_and_verify_is_valid(arm3_cert):
    """The own bounds on the recorded partition lie in [L_i, U_i (1 + 1e-3)] (L_i: the witnessed
    lower bounds, re-evaluated with Pinocchio by verify); verify VALID and says so."""
    from rctc.certificate import verify_certificate
    d = arm3_cert
    rec = [jb["upper"] for jb in d["rho"]["per_joint"]]
    lows = [jb["lower"] for jb in d["rho"]["per_joint"]]
    own = isr.partition_upper_bounds(d["config"], d["partition"],
                                     refine_to=[u * (1 + 1e-3) for u in rec])
    for lo_, u, o in zip(lows, rec, own["per_joint"], strict=True):
        assert lo_ <= o <= u * (1 + 1e-3)
    res = verify_certificate(d, n_samples=2000, resimulate=False)
    assert res.valid, res.message
    msgs = {ch["name"]: ch["message"] for ch in res.checks}
    assert "the verifier's own spatial formulation in arb / NumPy interval arithmetic (batch " \
        "path)" in msgs["upper_bounds"]


@pytest.mark.slow
def test_recheck_fails_a_hostile_copy_with_U_lowered_by_5_percent(arm3_cert, monkeypatch):
    """A copy whose U_2 is 5 % lower (and whose generator re-evaluation is made to agree, as if
    the generator's enclosures were wrong): the own re-check refuses it -> upper_bounds fails,
    naming rho.per_joint[1].upper."""
    from rctc.certificate.verify import upper_bounds as ub
    from rctc.certificate.verify.context import Context, Fail, Unconfirmed
    from rctc.problem.config import config_from_dict

    d = json.loads(json.dumps(arm3_cert))
    rec = [jb["upper"] for jb in d["rho"]["per_joint"]]
    low = list(rec)
    low[1] *= 0.95
    d["rho"]["per_joint"][1]["upper"] = low[1]
    d["rho"]["inf_norm"]["upper"] = max(low)
    d["partition"]["upper"]["per_joint"] = low
    u2 = d["rho"]["two_norm"]["upper"]
    monkeypatch.setattr(ub, "verify_partition", lambda problem, part, two_norm: (np.array(low), u2))
    ctx = Context(d, n_samples=200)
    ctx.cfg = config_from_dict(d["config"])
    # U_2 (1 - 5 %) is below a value the verifier attains at a box centre: a counterexample,
    # invalid (Fail, not Unconfirmed)
    with pytest.raises(Fail, match=r"rho\.per_joint\[1\]\.upper = .* is wrong: the verifier's "
                                   r"own model attains") as ex:
        ub.check(ctx)
    assert not isinstance(ex.value, Unconfirmed)
    # and the plain numbers: the own bound of joint 2 is above the lowered U (1 + 1e-3)
    own = isr.partition_upper_bounds(d["config"], d["partition"],
                                     refine_to=[u * (1 + 1e-3) for u in low], max_extra_boxes=200)
    assert own["per_joint"][1] > low[1] * (1 + 1e-3)
    assert own["exhausted"]


@pytest.mark.slow
def test_the_recheck_budget_reaches_the_own_recheck(arm3_cert):
    """``verify_certificate(recheck_budget=6)``: the upper_bounds check runs the own re-check
    with that budget (its message names it) and the report records it."""
    import re

    from rctc.certificate import verify_certificate
    res = verify_certificate(arm3_cert, n_samples=200, only={"upper_bounds"}, recheck_budget=6)
    msg = {ch["name"]: ch["message"] for ch in res.checks}["upper_bounds"]
    assert re.search(r"budget (of )?6\b", msg), msg
    assert res.settings["recheck_budget"] == 6
