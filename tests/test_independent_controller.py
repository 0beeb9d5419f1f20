"""The verifier's own re-derivation of the controller section (rctc.certificate.independent_controller,
issue 13) and its use by ``rctc verify`` (rctc.certificate.verify.controller).

References: 1-DOF closed forms (one link, no gravity, constant q_d: ``M = I + m lc^2``; Omega's radius
``R phi / (k + c phi)`` inside the layer; ``sup |tau| = M0 kv S_max + k min(1, S_max/phi)`` since
``kp = kv gamma`` makes the CTC part ``-M0 kv S``; the reaching time of the scalar worst case
``m dS/dt = -(c S - R + k sat(S/phi))`` by quadrature), certificates of shipped examples (their
controller sections must be confirmed), hostile copies (lowered claims), and the import rule.
"""
import ast
import copy
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

import rctc.certificate.independent_controller as ic
from rctc.errors import InputError


def _one_dof(m=(1.8, 2.2), e0=0.01, k=5.0, phi=0.1, lc=0.5, inertia=0.1):
    return {"model": {"links": [{"mass": 2.0, "length": 1.0, "com": lc, "inertia": inertia, "viscous": 0.0,
                                 "coulomb": 0.0}], "gravity": 0.0},
            "uncertainty": {"absolute": {"m1": list(m)}, "tie_com": False},
            "gains": {"kp": 20.0, "kv": 10.0, "gamma": 2.0, "k": [k]},
            "initial_error": {"e": [e0], "de": [0.0]},
            "trajectory": {"q_d": ["0"], "t_range": [0.0, 1.0]},
            "controller": {"boundary_layer": phi}}


def test_one_dof_tube_metric_is_the_closed_form():
    st = ic.Setup(_one_dof())
    met = ic.tube_metric(st, [0.05], mu_min=0.55, cells=8, budget=50)
    hi, lo = 0.1 + 2.2 * 0.25, 0.1 + 1.8 * 0.25            # M = I + m lc^2 over m in [1.8, 2.2]
    assert hi <= met["M_abs"][0][0] <= hi * (1 + 1e-12)
    assert 1 / lo <= met["Minv_diag"][0] <= (1 / lo) * (1 + 1e-12)
    assert met["M_abs_lower"][0][0] <= hi and met["Minv_diag_lower"][0] <= 1 / lo


@pytest.mark.parametrize("R,k,phi", [(3.0, 5.0, 0.1), (1.0, 50.0, 0.01), (4.0, 4.0, 0.2)])
def test_one_dof_lyapunov_closed_form_inside_layer(R, k, phi):
    st = ic.Setup(_one_dof(k=k, phi=phi))
    m = 0.6                                                  # exact inertia: M_abs = mu = m
    metric = {"M_abs": [[m]], "Minv_diag": [1 / m]}
    own = ic.lyapunov_bounds(st, [R], [k], [phi], mu0_min=m, mu_min=m, mu_max=m, metric=metric)
    c = 10.0 * m
    rho = R * phi / (k + c * phi)                            # h(s) = (c + k/phi) s^2 - R s = 0
    assert rho <= phi and rho <= own["rho"][0] <= rho * (1 + 1e-12)
    assert own["H"][0] >= R * R / (4 * (c + k / phi)) * (1 - 1e-12)      # -min h, the vertex value
    S0 = 2.0 * 0.01
    Vmax = max(m * S0 ** 2 / 2, m * rho ** 2 / 2)
    S_all = math.sqrt(2 * Vmax / m)                          # = max(S0, rho)
    assert S_all <= own["S_all_joint"][0] <= S_all * (1 + 1e-12)
    assert own["e_all"][0] == pytest.approx(max(0.01, S_all / 2), rel=1e-12)
    assert own["e_all"][0] >= max(0.01, S_all / 2)


def test_one_dof_reaching_time_bounds_the_scalar_worst_case():
    """V = m S^2/2 with exact m: the worst case m dS/dt = -(c S - R + k sat(S/phi)) reaches
    (1 + delta) rho from S0 after int m dS/(c S - R + k sat(S/phi)); the own T_S (24 levels) is an
    upper bound of it (measured 0.300 vs 0.160 s: the lowest level uses the rate at (1 + delta) rho,
    which is delta-small, over a whole geometric step)."""
    R, k, phi, m, e0 = 3.0, 5.0, 0.1, 0.6, 0.5
    st = ic.Setup(_one_dof(e0=e0, k=k, phi=phi))
    own = ic.lyapunov_bounds(st, [R], [k], [phi], mu0_min=m, mu_min=m, mu_max=m,
                             metric={"M_abs": [[m]], "Minv_diag": [1 / m]})
    c = 10.0 * m
    rho = R * phi / (k + c * phi)
    S0 = 2.0 * e0

    def rate(s):
        return (c * s - R + k * min(1.0, s / phi)) / m
    exact = quad(lambda s: 1 / rate(s), (1 + ic.DELTA) * rho, S0, points=[phi], limit=200)[0]
    assert exact <= own["T_S"] <= 2.5 * exact
    # the ultimate bound at T_e: e^{-gamma (T_e - T_S)} e_all + S_ult/gamma
    T_e = own["T_S"] + 1.0
    ua = ic.ultimate_at(st, own, T_e)
    want = math.exp(-2.0 * 1.0) * own["e_all"][0] + own["S_ult_joint"][0] / 2.0
    assert ua["e_ult"][0] == pytest.approx(want, rel=1e-12) and ua["e_ult"][0] >= want
    assert ic.ultimate_at(st, own, own["T_S"] * 0.5)["e_ult"][0] == math.inf     # before T_S: nothing


@pytest.mark.parametrize("k,phi", [(0.0, 0.1), (5.0, 0.1), (5.0, 0.0)])
@pytest.mark.parametrize("Sb,rel", [(1.0, 1e-6), (0.25, 0.1)])
def test_one_dof_peak_torque_closed_form(k, phi, Sb, rel):
    """``Sb = 1 > gamma E + dE = 0.3``: the tube binds (a corner, exact enclosures); ``Sb = 0.25``:
    the S bound binds, and boxes straddling ``|S| = Sb`` keep a width-sized excess (measured 5 % at
    4000 boxes)."""
    st = ic.Setup(_one_dof(k=k, phi=phi))
    E, dE = [0.05], [0.2]
    M0 = 0.1 + 2.0 * 0.25
    S_max = min(Sb, 2.0 * E[0] + dE[0])
    sat = 1.0 if phi == 0 else min(1.0, S_max / phi)
    exact = M0 * 10.0 * S_max + k * sat
    pk = ic.own_peak_torque(st, E, dE, k=[k], phi=[phi], S_bound=[Sb], claim=[exact * (1 + rel)], cells=4000)
    assert exact * (1 - 1e-12) <= pk["upper"][0] <= exact * (1 + rel)     # rigorous, and reaches the claim
    assert pk["lower"][0] <= exact * (1 + 1e-12)                           # an attained value
    low = ic.own_peak_torque(st, E, dE, k=[k], phi=[phi], S_bound=[Sb], claim=[0.9 * exact], cells=400)
    assert low["upper"][0] >= exact * (1 - 1e-12) and low["lower"][0] > 0.9 * exact   # above a low claim


def test_sat_enclosure_stays_in_unit_interval():
    from flint import arb
    x = ic._sat_enc(arb(-3.0).union(arb(-2.0)), 1.0)
    assert x.contains(arb(-1)) and x.upper() <= -1 + 1e-15 and x.lower() >= -1 - 1e-15
    y = ic._sat_enc(arb(-0.5).union(arb(3.0)), 1.0)
    assert y.contains(arb(-0.5)) and y.contains(arb(1)) and y.upper() <= 1 + 1e-8     # ball radius rounding


def test_confirm_bad_budget_and_urdf_are_named():
    with pytest.raises(InputError) as err:
        ic.confirm({}, cells=0)
    assert err.value.field == "cells"
    cert = {"config": {"model": {"urdf": "arm.urdf"}}, "controller": {"status": "certified",
                                                                     "ultimate": {"status": "certified"}}}
    r = ic.confirm(cert)
    assert not r["re_derived"] and "tamper-checked" in r["reason"] and not r["contradicted"]
    assert r["unconfirmed"] and not any(u["relied"] for u in r["unconfirmed"])


def _imports(path: Path) -> set:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, (path.name, node.module)
            out.add(node.module or "")
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", None) in ("sympify", "eval", "exec"):
            raise AssertionError(f"{path.name}: {node.func.attr} of input")
    return out


def test_independent_controller_imports_nothing_from_the_generator():
    """independent_controller.py and every rctc module it imports (transitively, except the
    packages' __init__) import nothing from rctc.bound, rctc.model, rctc.sim, rctc.lmi, rctc.problem."""
    forbidden = tuple(f"rctc.{p}" for p in ("bound", "model", "sim", "lmi", "problem", "_interval"))
    root = Path(ic.__file__).resolve().parents[1]
    todo, seen = ["rctc.certificate.independent_controller"], set()
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        seen.add(mod)
        for dep in _imports(root.parent / (mod.replace(".", "/") + ".py")):
            assert not dep.startswith(forbidden), (mod, dep)
            if dep.startswith("rctc.") and (root.parent / (dep.replace(".", "/") + ".py")).exists():
                todo.append(dep)
    assert {"rctc.certificate.independent", "rctc.certificate.independent_rho", "rctc.expr"} <= seen


# ----------------------------------------------------------------------------------------------
# certificates of shipped examples: confirmed; hostile copies: contradicted / not confirmed
# ----------------------------------------------------------------------------------------------
def _certify(d):
    from rctc.certificate import certify
    from rctc.problem.config import config_from_dict
    cert = certify(config_from_dict(d), settings={"simulation": {"max_vertices": 4, "t_final": 0.5,
                                                                  "dt": 1e-3}})
    return cert.data if hasattr(cert, "data") else cert.to_dict()


@pytest.fixture(scope="module")
def zoh_cert():
    """rctc/examples/light-payload-5khz.toml (5 kHz hold, boundary layer, torque limit) with the
    controller's rho budget of the CI (20000 box evaluations)."""
    from rctc.problem.config import load_config
    d = copy.deepcopy(load_config("light-payload-5khz").resolved)
    d["bound"]["work_budget"] = 20000
    return _certify(d)


@pytest.fixture(scope="module")
def layer_cert():
    """light-payload (rctc/examples) as a continuous boundary-layer controller with a tracking
    requirement and a torque limit just above the peak: the verdict relies on e_ult and on the peak."""
    from rctc.problem.config import load_config
    d = copy.deepcopy(load_config("light-payload").resolved)
    d["gains"]["k"] = [200.0, 150.0]
    d["bound"]["work_budget"] = 20000
    d["controller"] = {"boundary_layer": [0.01, 0.01], "torque_limit": [480.0, 230.0]}
    d["requirements"] = {"tracking_error": [0.06, 0.06]}
    return _certify(d)


def _ok(r):
    assert r["re_derived"] and not r["contradicted"] and not r["unconfirmed"], r["unconfirmed"]
    names = {c["claim"] for c in r["confirmed"]}
    assert {"tube", "closure", "bounds.S_all_joint", "bounds.e_all", "bounds.e_ult", "torque.upper",
            "torque.reachable"} <= names


@pytest.mark.slow
def test_shipped_zoh_example_is_confirmed_and_verifies(zoh_cert):
    from rctc.certificate import verify_certificate
    assert zoh_cert["controller"]["status"] == "certified" and zoh_cert["verdict"] == "certified"
    r = ic.confirm(zoh_cert)
    _ok(r)
    smp = zoh_cert["controller"]["ultimate"]["sampled"]
    assert {"sampled.W", "sampled.band", "sampled.band_in"} <= {c["claim"] for c in r["confirmed"]}
    assert np.all(np.array(r["own"]["sampled"]["W"]) >= 2 * 30.0)          # the held Coulomb sign 2 p0
    assert np.all(np.array(r["own"]["sampled"]["W"]) <= np.array(smp["W"]))
    b = zoh_cert["controller"]["ultimate"]["bounds"]
    assert np.all(np.array(r["own"]["lyapunov"]["S_all_joint"]) <= np.array(b["S_all_joint"]) * (1 + ic.TOL))
    assert ic.confirm(zoh_cert) == r                                        # deterministic
    res = verify_certificate(copy.deepcopy(zoh_cert), n_samples=2000)      # the whole verify: exit 0
    assert res.valid, res.message
    msg = next(c["message"] for c in res.checks if c["name"] == "controller")
    assert "independently re-derived" in msg and "own sampled-data" in msg


@pytest.mark.slow
def test_layer_example_confirmed_and_hostile_copies(layer_cert):
    from rctc.certificate.verify import controller as vctl
    from rctc.certificate.verify.context import Context, Fail, Unconfirmed
    doc = layer_cert
    assert doc["controller"]["status"] == "certified" and doc["verdict"] == "certified"
    _ok(ic.confirm(doc))
    # a lowered ultimate bound: not confirmed (the verdict still holds with the own numbers <= eps)
    bad = copy.deepcopy(doc)
    bad["controller"]["ultimate"]["bounds"]["e_ult"] = [1e-6, 1e-6]
    r = ic.confirm(bad)
    u = [x for x in r["unconfirmed"] if x["claim"] == "bounds.e_ult"]
    assert u and not u[0]["relied"] and not r["contradicted"]
    # a lowered peak-torque claim: an attained value above it in the tube contradicts it
    bad = copy.deepcopy(doc)
    bad["controller"]["torque"]["upper"] = [300.0, 100.0]
    r = ic.confirm(bad)
    assert [c["claim"] for c in r["contradicted"]] == ["torque.upper"]
    with pytest.raises(Fail) as err:
        vctl._own_derivation(Context(bad), bad["controller"])
    assert not isinstance(err.value, Unconfirmed) and "contradicted" in str(err.value)
    # a tube that does not contain T(s_tube): wrong arithmetic
    bad = copy.deepcopy(doc)
    bad["controller"]["ultimate"]["e_tube"] = [x / 3 for x in bad["controller"]["ultimate"]["e_tube"]]
    assert "tube" in {c["claim"] for c in ic.confirm(bad)["contradicted"]}
    # a not_certified section relies on the reachable torque above the limit (a witness)
    reach = doc["controller"]["torque"]["reachable"]
    for lim, wrong in (([0.5 * reach[0], 1e4], False), ([1e4, 1e4], True)):
        bad = copy.deepcopy(doc)
        bad["controller"].update(status="not_certified", torque_limit=lim)
        r = ic.confirm(bad)
        wit = "torque_limit exceeded at the initial set"
        assert (wit in {c["claim"] for c in r["contradicted"]}) is wrong
        assert (wit in {c["claim"] for c in r["confirmed"]}) is not wrong
    bad = copy.deepcopy(doc)
    bad["controller"]["torque"]["reachable"] = [2 * x for x in reach]        # an inflated witness
    assert "torque.reachable" in {c["claim"] for c in ic.confirm(bad)["contradicted"]}
    # a budget too small to confirm the peak the verdict relies on: unconfirmed, not wrong
    ctx = Context(copy.deepcopy(doc))
    ctx.controller_cells = 1
    with pytest.raises(Unconfirmed) as err:
        vctl._own_derivation(ctx, ctx.cert["controller"])
    assert "torque.upper" in str(err.value) and "relies" in str(err.value)


@pytest.mark.slow
def test_verify_is_inconclusive_when_the_own_budget_cannot_confirm(layer_cert, monkeypatch):
    """End to end: verify valid with the default budget, inconclusive (exit 4) with 1 box per
    joint (the verdict relies on peak |tau| <= torque_limit), invalid for a lowered claim."""
    from rctc.certificate import verify_certificate
    from rctc.certificate.document import _digest
    from rctc.certificate.verify import controller as vctl
    only = {"controller"}
    ok = verify_certificate(copy.deepcopy(layer_cert), only=only, resimulate=False)
    assert next(c for c in ok.checks if c["name"] == "controller")["passed"]
    monkeypatch.setattr(vctl, "CONTROLLER_CELLS", 1)
    weak = verify_certificate(copy.deepcopy(layer_cert), resimulate=False, n_samples=2000)
    c = next(c for c in weak.checks if c["name"] == "controller")
    assert not c["passed"] and c.get("unconfirmed") and weak.status == "inconclusive", weak.message
    monkeypatch.undo()
    bad = copy.deepcopy(layer_cert)
    bad["controller"]["ultimate"]["bounds"]["e_ult"] = [1e-6, 1e-6]
    bad["integrity"]["digest"] = _digest(bad)
    r = verify_certificate(bad, only=only, resimulate=False)
    assert r.status == "invalid"


def test_one_dof_sampled_perturbation_bounds_the_zoh_loop():
    """1 link, q_d = 0, no gravity or friction, true mass at the box's top: a zero-order hold of
    ``tau = M0 (-kp e - kv de) - k sat(S/phi)`` (period h, RK4 substeps, disturbance 0.5 N m
    switching sign with S) stays in the tube; along it the held smooth part differs from the
    continuous one by at most the own W, and |S(t) - S(t_k)| stays below the own band."""
    h, k, phi, d = 2e-3, 5.0, 0.1, 0.5
    st = ic.Setup(_one_dof(e0=0.05, k=k, phi=phi))
    s_t = [0.2]
    E, dE = [0.1], [0.4]                                     # E >= s/gamma, dE >= s + gamma E
    met = ic.tube_metric(st, E, mu_min=0.55, cells=8, budget=50)
    own = ic.sampled_perturbation(st, E, dE, s_t, h=h, k=[k], phi=[phi], metric=met, dist=[d], cells=16)
    M0, m = 0.6, 0.1 + 2.2 * 0.25
    x = np.array([0.05, 0.0])
    worst_w = worst_b = worst_S = worst_d = 0.0
    sub = 20
    for _ in range(int(round(1.0 / h))):
        ek, dek = x
        Sk = 2.0 * ek + dek
        ctc_k = M0 * (-20.0 * ek - 10.0 * dek)
        tau = ctc_k - k * np.clip(Sk / phi, -1, 1)
        dist = d * np.sign(Sk) if Sk != 0 else d

        def f(y):
            return np.array([y[1], (tau + dist) / m])
        for j in range(sub):
            dt = h / sub
            k1 = f(x)
            k2 = f(x + 0.5 * dt * k1)
            k3 = f(x + 0.5 * dt * k2)
            k4 = f(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            S = 2.0 * x[0] + x[1]
            worst_w = max(worst_w, abs(ctc_k - M0 * (-20.0 * x[0] - 10.0 * x[1])))
            worst_b = max(worst_b, abs(S - Sk))
            worst_S = max(worst_S, abs(S))
            if abs(Sk) <= phi:        # in the layer: S = (1 - lambda) S_k + delta, lambda = (t - t_k) k/phi/m
                worst_d = max(worst_d, abs(S - (1 - (j + 1) * dt * k / (phi * m)) * Sk))
    assert worst_S <= s_t[0] and worst_w > 0 and worst_b > 0          # the loop stayed in the tube
    assert worst_w <= own["W"][0] and worst_b <= own["band"][0]
    assert own["band_in"][0] is not None and 0 < worst_d <= own["band_in"][0] < own["band"][0]


def test_paper_arm_tube_metric_and_peak_torque_contain_pinocchio_samples():
    """The paper arm (lengths +-15 %, COMs tied, q_d = sin(2 pi t)): the own tube metric and the own
    peak torque bound every sampled value of Pinocchio's M, M^{-1}, M^{-1} M0 and of the commanded
    torque (``tests/_pin_reference.py``: no rctc model code) at random points of box x time x tube."""
    from rctc.problem.config import load_config
    from tests._pin_reference import PinChain, RhoReference
    cfg = copy.deepcopy(load_config("paper").resolved)
    st = ic.Setup(cfg)
    E, dE = [0.05, 0.08], [0.3, 0.4]
    met = ic.tube_metric(st, E, mu_min=0.3, cells=64, budget=60)
    pk = ic.own_peak_torque(st, E, dE, k=[15.0, 15.0], phi=[0.05, 0.2], S_bound=[1e9, 1e9], claim=[0, 0],
                            cells=300)
    ref = RhoReference(cfg, None)
    plant, nom = PinChain(2), ref.nom
    rng = np.random.default_rng(7)
    unc = cfg["uncertainty"]["absolute"]
    seen = {"M": 0.0, "Minv": 0.0, "tau": np.zeros(2)}
    for _ in range(300):
        th = ref.full_theta({nm: rng.uniform(*unc[nm]) for nm in unc})
        plant.set_params(th)
        t = rng.uniform(0, 1)
        e, de = rng.uniform(-1, 1, 2) * E, rng.uniform(-1, 1, 2) * dE
        qd, dqd, ddqd = [math.sin(2 * math.pi * t)] * 2, [2 * math.pi * math.cos(2 * math.pi * t)] * 2, \
            [-4 * math.pi ** 2 * math.sin(2 * math.pi * t)] * 2
        q, dq = np.array(qd) + e, np.array(dqd) + de
        M, _C, _G = plant.MCG(q, dq)
        M0, C0, G0 = nom.MCG(q, dq)
        Mi = np.linalg.inv(M)
        assert np.all(np.abs(M) <= np.array(met["M_abs"]) * (1 + 1e-9))
        assert np.all(np.abs(Mi) <= np.array(met["Minv_abs"]) * (1 + 1e-9))
        assert np.all(np.abs(Mi @ M0) <= np.array(met["MinvM0_abs"]) * (1 + 1e-9))
        S = ref.gamma * e + de
        a = np.array(ddqd) - cfg["gains"]["kp"] * e - cfg["gains"]["kv"] * de
        tau = M0 @ a + C0 @ dq + G0 + 10.0 * dq + 30.0 * np.sign(dq) - 15.0 * np.clip(S / [0.05, 0.2], -1, 1)
        assert np.all(np.abs(tau) <= np.array(pk["upper"]) * (1 + 1e-9))
        seen["M"], seen["Minv"] = max(seen["M"], abs(M[0, 0])), max(seen["Minv"], Mi[1, 1])
        seen["tau"] = np.maximum(seen["tau"], np.abs(tau))
    # not vacuous (measured: M_11 29.4 vs 27.2 sampled; peak [1336, 328] vs [925, 199] at 300 boxes);
    # (M^-1)_22 stays at the cap 1/mu_min on this box (NOTES: interval inverses do not help here)
    assert met["M_abs"][0][0] <= 1.2 * seen["M"]
    assert seen["Minv"] <= met["Minv_diag"][1] <= (1 / 0.3) * (1 + 1e-12)
    assert np.all(np.array(pk["upper"]) <= 2.0 * seen["tau"])


def test_one_dof_dual_level_is_the_closed_form():
    """Sign law, k < R: h(s) = c s^2 - (R - k) s; the dual level lam^2 (R - k)^2 / (8 (c lam - m)) is
    smallest at lam = 2 m/c, where it equals m rho^2 / 2 with rho = (R - k)/c (the box level)."""
    m, R, k = 0.6, 10.0, 6.0
    st = ic.Setup(_one_dof(k=k, phi=0.0))
    own = ic.lyapunov_bounds(st, [R], [k], [0.0], mu0_min=m, mu_min=m, mu_max=m,
                             metric={"M_abs": [[m]], "Minv_diag": [1 / m]})
    c = 10.0 * m
    exact = m * ((R - k) / c) ** 2 / 2
    assert exact * (1 - 1e-12) <= own["V_dual"] <= exact * (1 + 1e-6)
    assert own["V_box"] == pytest.approx(exact, rel=1e-12)


def test_own_lyapunov_arithmetic_confirms_the_generators_on_random_inputs():
    """Two derivations of the same bounds (the generator's rctc.bound.ultimate.ultimate_bounds as the
    reference, every route: box, dual, two-norm, asymptotic): on 40 random (R, k, phi, metric) the own
    all-time |S_i| and ultimate |e_i| at the generator's T_e are never above the generator's."""
    from rctc.bound.ultimate import ultimate_bounds
    from rctc.problem.config import load_config
    cfg = copy.deepcopy(load_config("light-payload").resolved)
    cfg["initial_error"]["de"] = [0.48, 0.48]
    st = ic.Setup(cfg)
    mus = (0.65, 0.62, 18.7)
    rng = np.random.default_rng(1)
    routes = set()
    for _ in range(40):
        R = rng.uniform(1, 50, 2)
        k = R * rng.uniform(0.3, 2.0, 2)
        phi = rng.choice([0.0, 0.01, 0.1, 0.5], 2)
        a, b = rng.uniform(5, 20), rng.uniform(0.5, 2)
        off = rng.uniform(0, 1) * math.sqrt(a * b)
        met = {"M_abs": [[a, off], [off, b]], "Minv_diag": [rng.uniform(0.05, 0.2), rng.uniform(1, 2)]}
        g = ultimate_bounds(R, k, phi, kv=10.0, gamma=2.0, mu0_min=mus[0], mu_min=mus[1], mu_max=mus[2],
                            S0=math.hypot(0.5, 0.5), e0=[0.01, 0.01], metric=met, S0_joint=[0.5, 0.5])
        o = ic.lyapunov_bounds(st, R, k, phi, mu0_min=mus[0], mu_min=mus[1], mu_max=mus[2], metric=met)
        ua = ic.ultimate_at(st, o, math.inf if g.T_e is None else g.T_e)
        routes.add(g.detail.get("ultimate_route"))
        assert np.all(np.array(o["S_all_joint"]) <= g.S_joint * (1 + 1e-3))
        assert np.all(np.array(ua["e_ult"]) <= g.e_ult * (1 + 1e-3) + 1e-300)
    assert {"box", "dual", "two_norm"} <= routes
