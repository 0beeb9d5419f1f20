"""Inertia bounds over the configuration tube inside certify (issue 12).

References: the closure argument of :func:`rctc.bound.inertia.tube_inertia_bounds` (a tube
``E(mu) <= E_q`` inside the region the ``mu`` hold on; a tube that leaves every region tried must
not be accepted), Pinocchio's ``crba`` on the URDF (tests/_pin_urdf.py: nothing of rctc's programs)
for the enclosure of attained eigenvalues, and the verifier's interval check ``e_max <= E_q``.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from rctc.bound.engine import compute_tube
from rctc.bound.inertia import (
    DEFAULT_TUBE_PIECES,
    DEFAULT_TUBE_REL_GAP,
    tube_inertia_bounds,
)
from rctc.bound.inertia_program import DEFAULT_INERTIA_WORK
from rctc.certificate.document import _digest
from rctc.errors import ConfigError
from rctc.problem.config import DEFAULT_INERTIA, config_from_dict, load_config

pytest.importorskip("pinocchio")


def _arm3(e0: float = 0.0):
    d = copy.deepcopy(load_config("arm3").resolved)
    d["initial_error"]["e"] = [e0] * 3
    return config_from_dict(d)


@pytest.fixture(scope="module")
def arm3_e0():
    """arm3 with a non-zero initial error: the tube depends on sqrt(mu_max/mu_min) (not the floor)."""
    prob = _arm3(0.01).problem
    return prob, tube_inertia_bounds(prob, lambda mu: compute_tube(prob, mu).e_max, pieces=16)


def test_defaults_agree_with_the_bound_layer():
    """The config's [inertia] defaults are the bound layer's (config.py cannot import it)."""
    assert DEFAULT_INERTIA == {"work_budget": DEFAULT_INERTIA_WORK, "rel_gap": DEFAULT_TUBE_REL_GAP,
                               "pieces": DEFAULT_TUBE_PIECES}


def test_inertia_table_is_resolved_only_when_given_and_validated():
    base = copy.deepcopy(load_config("arm3").resolved)
    assert "inertia" not in base                       # certificates without it keep their bytes
    d = copy.deepcopy(base)
    d["inertia"] = {"work_budget": 100}
    assert config_from_dict(d).resolved["inertia"] == {"work_budget": 100, "rel_gap": 0.2, "pieces": 64}
    for key, bad in (("work_budget", 0), ("work_budget", True), ("pieces", 1.5), ("pieces", 70000),
                     ("rel_gap", 1.0), ("rel_gap", 0), ("budget", 3)):
        d = copy.deepcopy(base)
        d["inertia"] = {key: bad}
        with pytest.raises(ConfigError) as err:
            config_from_dict(d)
        first = str(err.value).splitlines()[0]
        assert first.startswith(f"inertia.{key}:") and repr(key if key == "budget" else bad) in first


def test_closure_accepts_a_tube_inside_the_region(arm3_e0):
    """S0 > 0: E(mu) = (1 + eps) sqrt(mu_max/mu_min) S0 / gamma (compute_tube) with the certified mu
    lies inside E_q, and the recorded e_tube is exactly that tube."""
    prob, ti = arm3_e0
    reg = ti.region
    assert ti.true.certified and ti.nominal.certified and reg["closed"]
    assert reg["kind"] == "tube" and reg["pieces"] == 16
    E = compute_tube(prob, (ti.true.mu_min, ti.true.mu_max)).e_max
    assert np.array_equal(E, reg["e_tube"]) and np.all(E <= np.array(reg["E_q"]))
    # the tube is the mu-dependent one, not the floor: sqrt(mu_max / mu_min) S0 / gamma
    S0 = np.linalg.norm(prob.gains.gamma * np.full(3, 0.01))
    ratio = np.sqrt(ti.true.mu_max / ti.true.mu_min)
    assert E[0] == pytest.approx((1 + 1e-3) ** 2 * ratio * S0 / prob.gains.gamma, rel=1e-12)
    assert ti.work["cells_evaluated"] >= 2 * 16


def test_closure_rejects_a_tube_that_leaves_every_region():
    """A tube that grows faster than the region (x4 per evaluation vs the x1.25 margin) must never
    be accepted: after max_rounds the region is not closed."""
    prob = _arm3().problem
    calls = []

    def growing(mu):
        calls.append(mu)
        return np.full(3, 1e-3 * 4.0 ** len(calls))

    ti = tube_inertia_bounds(prob, growing, max_rounds=2)
    assert ti.true.certified and ti.nominal.certified       # certified bounds, but on a region ...
    assert ti.region["closed"] is False                      # ... the tube leaves: not accepted
    assert np.any(np.array(ti.region["e_tube"]) > np.array(ti.region["E_q"]))
    assert ti.region["rounds"] == 2 and len(calls) == 3      # guess + one tube per round


def test_certified_mu_enclose_pinocchio_over_tube_times_box(arm3_e0):
    """Pinocchio's crba at 1000 seeded points of (t, e in [-E_q, E_q], theta in the box): every
    eigenvalue lies in [mu_min, mu_max] (true M), and at the nominal theta in the M0 bounds."""
    import pinocchio as pin

    from tests._pin_urdf import crba_full, pinocchio_reference
    prob, ti = arm3_e0
    arm, box = prob.manipulator, prob.box
    E_q = np.array(ti.region["E_q"])
    rng = np.random.default_rng(12)
    t0, t1 = prob.trajectory.t_range
    N = 1000
    q = prob.trajectory.q_d(rng.uniform(t0, t1, N)) + rng.uniform(-1, 1, (N, 3)) * E_q
    x = box.sample(rng, N)
    x[:64] = np.where(rng.uniform(size=(64, box.n_uncertain)) < 0.5, box.lo, box.hi)   # corners
    th = box.full(x)
    lo, hi = np.inf, -np.inf
    for qq, tt in zip(q, th, strict=True):
        model, data = pinocchio_reference(arm, tt)
        ev = np.linalg.eigvalsh(crba_full(model, data, arm.chain.pinocchio_q(qq)))
        lo, hi = min(lo, ev[0]), max(hi, ev[-1])
    assert ti.true.mu_min <= lo and hi <= ti.true.mu_max
    assert ti.true.mu_min > 0
    model, data = pinocchio_reference(arm, box.nominal_theta)
    ev = np.array([np.linalg.eigvalsh(crba_full(model, data, arm.chain.pinocchio_q(qq)))[[0, -1]]
                   for qq in q[:200]])
    assert ti.nominal.mu_min <= ev[:, 0].min() and ev[:, 1].max() <= ti.nominal.mu_max
    assert pin is not None


def _region_cert(E_q, e_max, *, closed=True, e_tube=None, status="certified"):
    """The fields the region check reads (a synthetic certificate fragment)."""
    inert = {"status": status, "mu_min": 0.01, "mu_max": 1.0}
    return {"lmi": {"inertia_true": inert, "inertia_nominal": dict(inert),
                    "inertia_region": {"kind": "tube", "E_q": E_q, "pieces": 64, "margin": 0.25,
                                       "rounds": 1, "closed": closed,
                                       "e_tube": e_max if e_tube is None else e_tube}},
            "tube": {"e_max": e_max}}


def test_region_check_is_an_interval_inclusion():
    from rctc.certificate.verify.context import Fail
    from rctc.certificate.verify.tube import _region
    assert "inside the inertia q-region" in _region(_region_cert([1e-3] * 3, [4e-4] * 3), 3)
    for cert, what in ((_region_cert([1e-3] * 3, [4e-4, 2e-3, 4e-4], e_tube=[4e-4] * 3), "tube.e_max"),
                       (_region_cert([1e-3] * 3, [4e-4] * 3, closed=False), "closed"),
                       (_region_cert([1e-3] * 3, [4e-4] * 3, e_tube=[2e-3] * 3), "e_tube"),
                       (_region_cert([1e-3, -1.0, 1e-3], [4e-4] * 3), "E_q"),
                       (_region_cert([1e-3] * 2, [4e-4] * 3), "E_q")):
        with pytest.raises(Fail, match=what):
            _region(cert, 3)
    # uncertified bounds are not used by any later step: no inclusion needed
    assert "not used" in _region(_region_cert([1e-3] * 3, [2e-3] * 3, status="inconclusive"), 3)
    c = _region_cert([1e-3] * 3, [4e-4] * 3)
    c["controller"] = {"ultimate": {"e_tube": [1e-3, 1e-3, 5e-3]}}
    with pytest.raises(Fail, match="controller.ultimate.e_tube"):
        _region(c, 3)


def test_planar_arms_keep_the_full_range():
    """Planar arms: the historical bounds over all q (no region; bytes of committed certificates)."""
    from rctc.certificate.steps import _step_inertia
    prob = load_config("paper").problem
    step, true, nom, region = _step_inertia(prob)
    assert region is None and true.solver_stats["method"] in ("eig", "sdp")
    assert step["status"] == "passed"


@pytest.fixture(scope="module")
def arm3_cert():
    from rctc.certificate import certify
    return certify(load_config("arm3"), settings={"simulation": {"max_vertices": 4,
                                                                 "random_samples": 0}})


@pytest.mark.slow
def test_arm3_end_to_end_tube_region_and_hostile_regions(arm3_cert):
    """rctc certify arm3 (URDF): certified with the tube region recorded; verify VALID; a region that
    does not contain the certified tube, or a claimed closure that fails, is INVALID."""
    from rctc.certificate import verify_certificate
    d = arm3_cert.to_dict()
    assert d["verdict"] == "certified"
    reg = d["lmi"]["inertia_region"]
    assert reg["closed"] and np.all(np.array(d["tube"]["e_max"]) <= np.array(reg["E_q"]))
    assert verify_certificate(copy.deepcopy(d)).valid
    bad = copy.deepcopy(d)
    bad["lmi"]["inertia_region"]["E_q"] = [0.5 * x for x in d["tube"]["e_max"]]
    bad["lmi"]["inertia_region"]["e_tube"] = [0.25 * x for x in d["tube"]["e_max"]]
    bad["integrity"]["digest"] = _digest(bad)
    res = verify_certificate(bad)
    assert not res.valid and res.first_failure["name"] == "tube"
    assert "leaves the q-region" in res.first_failure["message"]
    bad = copy.deepcopy(d)
    bad["lmi"]["inertia_region"]["closed"] = False
    bad["integrity"]["digest"] = _digest(bad)
    res = verify_certificate(bad)
    assert not res.valid and res.first_failure["name"] == "tube"


def _pin_extremes(arm, q, theta):
    """Pinocchio's extreme eigenvalues of crba at (q, theta) (tests/_pin_urdf.py)."""
    from tests._pin_urdf import crba_full, pinocchio_reference
    model, data = pinocchio_reference(arm, theta)
    return np.linalg.eigvalsh(crba_full(model, data, arm.chain.pinocchio_q(q)))[[0, -1]]


def _arm3_com():
    """arm3 with +-10 % COMs too (the split coordinates of the direct method): dominance applies."""
    d = copy.deepcopy(load_config("arm3").resolved)
    raw = {"name": "arm3-com", "model": {"robot": "arm3", "payload": True,
                                          "friction": {"viscous": 0.2, "coulomb": 0.3},
                                          "parameters": {"mp": 0.25}},
           "uncertainty": {"mass": 0.1, "com": 0.1, "inertia": 0.1, "payload_mass": [0.0, 0.5]},
           "trajectory": {k: v for k, v in d["trajectory"].items()},
           "disturbance": {"bound": 0.2}, "gains": {"kp": 25.0, "kv": 10.0, "k": 5.0}}
    return config_from_dict(raw).problem


def test_body_dominance_factors_hold_at_sampled_parameters():
    """Identity check of each body's proved factors: I_i(theta) - I_i(theta_L) and I_i(theta_U) -
    I_i(theta) have no negative eigenvalue at 2000 seeded box points (exact spatial inertia
    m u u^T + diag(0, I_c), independent of the affine minorant the proof uses)."""
    from flint import arb

    from rctc.bound.inertia import _COMP6, _body_ranges, _dominance_factor, _scaled, _spatial6
    prob = _arm3_com()
    box, names = prob.box, prob.box.names
    rng = np.random.default_rng(3)
    TH = box.full(box.sample(rng, 2000))
    for i in range(1, 4):
        nom = (float(box.nominal[names.index(f"m{i}")]),
               [float(box.nominal[names.index(f"c{i}{a}")]) for a in "xyz"],
               [float(box.nominal[names.index(f"I{i}{k}")]) for k in _COMP6])
        rg = _body_ranges(box, i)
        assert rg is not None
        f_lo, _ = _dominance_factor((i, rg, nom), True, arb(1, 2.0 ** -52))
        f_hi, _ = _dominance_factor((i, rg, nom), False, arb(1, 2.0 ** -52))
        assert 0 < f_lo < 1 < f_hi
        L = np.array(_spatial6(*_scaled(nom, f_lo)))
        U = np.array(_spatial6(*_scaled(nom, f_hi)))
        for th in TH[:: 10]:
            T = dict(zip(names, th, strict=True))
            Ii = np.array(_spatial6(T[f"m{i}"], [T[f"c{i}{a}"] for a in "xyz"],
                                    [T[f"I{i}{k}"] for k in _COMP6]))
            assert np.linalg.eigvalsh(Ii - L)[0] >= -1e-12 * np.abs(Ii).max()
            assert np.linalg.eigvalsh(U - Ii)[0] >= -1e-12 * np.abs(Ii).max()


def test_dominance_bounds_enclose_pinocchio_with_uncertain_coms():
    """arm3 with COMs +-10 %: the dominance bounds (the tube closure's first choice) enclose
    Pinocchio's crba eigenvalues at 1000 seeded points of tube x box."""
    prob = _arm3_com()
    ti = tube_inertia_bounds(prob, lambda mu: compute_tube(prob, mu).e_max, pieces=16)
    assert ti.region["closed"] and ti.true.certified
    assert ti.true.solver_stats["method"] == "program+dominance"
    arm, box = prob.manipulator, prob.box
    E_q = np.array(ti.region["E_q"])
    rng = np.random.default_rng(13)
    N = 1000
    q = prob.trajectory.q_d(rng.uniform(*prob.trajectory.t_range, N)) + rng.uniform(-1, 1, (N, 3)) * E_q
    th = box.full(box.sample(rng, N))
    ev = np.array([_pin_extremes(arm, qq, tt) for qq, tt in zip(q, th, strict=True)])
    assert ti.true.mu_min <= ev[:, 0].min() and ev[:, 1].max() <= ti.true.mu_max
    w = ti.true.witness_min      # a real point of the domain with its eigenvalue
    assert ti.true.mu_min <= w["value"] <= ev[:, 0].min() * 1.5


@pytest.mark.slow
def test_panda_tube_inertia_is_certified_and_encloses_pinocchio():
    """The shipped panda-payload config (COMs +-10 %: the direct method is inconclusive over the
    tube at 4000 cells): certified over the tube by dominance; Pinocchio at 1000 points inside."""
    prob = load_config("panda-payload").problem
    ti = tube_inertia_bounds(prob, lambda mu: compute_tube(prob, mu).e_max)
    assert ti.region["closed"] and ti.true.certified and ti.nominal.certified
    arm, box = prob.manipulator, prob.box
    E_q = np.array(ti.region["E_q"])
    rng = np.random.default_rng(14)
    N = 1000
    q = prob.trajectory.q_d(rng.uniform(*prob.trajectory.t_range, N)) + rng.uniform(-1, 1, (N, 7)) * E_q
    th = box.full(box.sample(rng, N))
    ev = np.array([_pin_extremes(arm, qq, tt) for qq, tt in zip(q, th, strict=True)])
    assert 0 < ti.true.mu_min <= ev[:, 0].min() and ev[:, 1].max() <= ti.true.mu_max
