"""The polynomial inertia-bound method (rctc.bound.inertia_program, issue 12: no 2^n vertices).

References: the exact vertex method of rctc.bound.inertia (the paper arm, eq. 37), dense sampled
eigenvalues of M from the SymPy-compiled ``Manipulator.M`` / the URDF arm's NumPy ``M``
(attained values: a certified mu_min must lie below every one of them, mu_max above), and
Pinocchio's ``crba`` for the URDF arm.
"""
from __future__ import annotations

import numpy as np
import pytest

from rctc.bound.inertia import inertia_bounds
from rctc.bound.inertia_program import program_inertia_bounds
from rctc.errors import InputError
from rctc.model.planar import planar_arm
from rctc.problem.core import ParameterBox, Problem


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


def _sampled(arm, box, nominal, n_q=4000, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n_q, arm.n))
    if nominal or box is None:
        th0 = np.asarray(arm.theta if box is None else box.nominal_theta)
        th = np.broadcast_to(th0, (n_q, len(arm.theta)))
    else:
        x = box.sample(rng, n_q)
        x[: 2 ** min(box.n_uncertain, 8)] = box.vertices()[: 2 ** min(box.n_uncertain, 8)]
        th = box.full(x)
    ev = np.linalg.eigvalsh(arm.M(q, th))
    return ev[:, 0].min(), ev[:, -1].max()


def test_paper_nominal_program_method_brackets_the_exact_vertex_bounds(paper):
    """The polynomial method on the nominal paper arm: certified, inside the attained range, and
    within 1 % of the exact vertex method (closed-form eigenvalues at exact trig vertices)."""
    arm, box = paper.manipulator, paper.box
    r = program_inertia_bounds(arm.model, box, nominal_only=True, rel_gap=0.005)
    ref = inertia_bounds(arm, box, nominal_only=True)
    assert r.status == "certified" and r.solver_stats["method"] == "program"
    smin, smax = _sampled(arm, box, True)
    assert r.mu_min <= smin and r.mu_max >= smax
    assert r.mu_min <= ref.witness_min["value"] and r.mu_max >= ref.witness_max["value"]
    assert r.mu_min >= ref.mu_min * (1 - 0.01) and r.mu_max <= ref.mu_max * (1 + 0.01)
    # the witnesses are real points with the recorded eigenvalues
    w = r.witness_min
    M = arm.M(np.array(w["q"]), np.array([w["theta"][k] for k in arm.parameter_names]))
    assert np.linalg.eigvalsh(M)[0] == pytest.approx(w["value"], rel=1e-12)


def test_paper_box_program_method_without_vertex_enumeration(paper):
    """Over the paper's +-15 % box the masses are handled exactly (PSD split, no corners); the
    certified bounds enclose the sampled eigenvalues and agree with the vertex method to 1 %."""
    arm, box = paper.manipulator, paper.box
    r = program_inertia_bounds(arm.model, box, rel_gap=0.01)
    assert r.status == "certified"
    assert set(r.solver_stats["affine_parameters"]) == {"m1", "m2"}
    assert "m1" not in r.solver_stats["split_coordinates"]
    smin, smax = _sampled(arm, box, False)
    assert r.mu_min <= smin and r.mu_max >= smax
    ref = inertia_bounds(arm, box)          # exact vertex method (paper numbers unchanged)
    assert ref.solver_stats["method"] == "eig"
    assert r.mu_min <= ref.witness_min["value"] and r.mu_max >= ref.witness_max["value"]
    assert r.mu_min >= ref.mu_min * (1 - 0.01) and r.mu_max <= ref.mu_max * (1 + 0.01)
    assert r.margins["gap_min"] <= 0.0101 and r.margins["gap_max"] <= 0.0101


def test_program_method_is_deterministic(paper):
    a = program_inertia_bounds(paper.manipulator.model, paper.box, rel_gap=0.05)
    b = program_inertia_bounds(paper.manipulator.model, paper.box, rel_gap=0.05)
    assert (a.mu_min, a.mu_max, a.solver_stats["leaves"]) == (b.mu_min, b.mu_max, b.solver_stats["leaves"])


def _arm3():
    arm = planar_arm([3.0, 2.0, 1.0], [1.0, 0.8, 0.5], inertias=[0.1, 0.05, 0.02])
    return arm, ParameterBox.relative(arm, 0.1)


def test_three_link_default_box_dispatches_to_the_polynomial_method_and_exhaustion_is_inconclusive():
    """15 uncertain parameters (the +-10 % default box): the vertex method would need 2^U corners
    per leaf; inertia_bounds runs the polynomial method instead, and a budget too small to prove
    mu_min > 0 gives 'inconclusive' (never not_certified, M is PD at every attained point)."""
    arm, box = _arm3()
    assert box.n_uncertain == 15
    r = inertia_bounds(arm, box, work_budget=64)
    assert r.solver_stats["method"] == "program"
    assert "corners per leaf" in r.solver_stats["why"]
    assert r.status == "inconclusive"
    assert r.solver_stats["budget_exhausted"]
    smin, _ = _sampled(arm, box, False)
    assert r.witness_min["value"] >= smin * (1 - 1e-12) - 1e-15 or r.witness_min["value"] > 0


def test_singular_inertia_somewhere_in_the_box_is_not_certified():
    """One link with I = 0 and a COM range reaching 0: M = m lc^2 = 0 at lc = 0 (closed form), so
    the method must say not_certified with a witness at lambda_min = 0."""
    arm = planar_arm([1.0], [1.0], coms=[0.05])
    box = ParameterBox(arm.parameter_names, arm.theta, ("lc1",), np.array([0.0]), np.array([0.1]))
    r = program_inertia_bounds(arm.model, box)
    assert r.status == "not_certified"
    assert r.witness_min["value"] == pytest.approx(0.0, abs=1e-15)
    assert r.witness_max["value"] == pytest.approx(0.01, rel=1e-12)   # m lc^2 at lc = 0.1


def test_bad_budget_is_an_input_error(paper):
    with pytest.raises(InputError, match="work_budget"):
        program_inertia_bounds(paper.manipulator.model, paper.box, work_budget=0)
    with pytest.raises(InputError, match="rel_gap"):
        program_inertia_bounds(paper.manipulator.model, paper.box, rel_gap=2.0)


@pytest.mark.slow
def test_urdf_arm3_nominal_against_pinocchio_crba():
    """The project's 3-DOF spatial arm (rctc/robots/arm3.urdf) over its joint ranges: Pinocchio's
    crba at seeded random configurations never leaves the certified interval."""
    pin = pytest.importorskip("pinocchio")
    from rctc.model.urdf import urdf_arm_from
    arm = urdf_arm_from("rctc/robots/arm3.urdf")
    r = inertia_bounds(arm, None, nominal_only=True, rel_gap=0.02)
    assert r.status == "certified" and r.solver_stats["method"] == "program"
    chain_model = arm.chain.pinocchio_model() if hasattr(arm, "chain") else None
    rng = np.random.default_rng(1)
    lo, hi = np.array(arm.model.joint_lower), np.array(arm.model.joint_upper)
    q = rng.uniform(lo, hi, (3000, arm.n))
    ev = np.linalg.eigvalsh(arm.M(q))
    assert r.mu_min <= ev[:, 0].min() and r.mu_max >= ev[:, -1].max()
    if chain_model is not None:
        data = chain_model.createData()
        for qq in q[:200]:
            Mp = np.array(pin.crba(chain_model, data, arm.chain.pinocchio_q(qq)))
            Mp = np.triu(Mp) + np.triu(Mp, 1).T
            e = np.linalg.eigvalsh(Mp)
            assert r.mu_min <= e[0] and e[-1] <= r.mu_max


def test_tube_boxes_contain_the_tube():
    """tube_q_boxes: every sampled point q_d(t) + e (|e_i| <= E_i) lies in one of the boxes whose
    time piece contains t (the boxes come from arb enclosures of q_d on each piece)."""
    from rctc.bound.inertia_program import tube_q_boxes
    from rctc.problem.core import Trajectory
    traj = Trajectory(("0.3 + 0.5*sin(2*pi*t)", "cos(3*t) - 0.2"), (0.0, 1.0))
    E = np.array([0.05, 0.02])
    boxes = tube_q_boxes(traj, E, pieces=16)
    assert len(boxes) == 16
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, 1.0, 4000)
    q = traj.q_d(t) + rng.uniform(-1, 1, (4000, 2)) * E
    k = np.minimum((t * 16).astype(int), 15)
    lo = np.array([b[0] for b in boxes])[k]
    hi = np.array([b[1] for b in boxes])[k]
    assert np.all(lo <= q) and np.all(q <= hi)
    # and they are not loose: width <= sweep of q_d over a piece + 2E (+ rounding)
    widths = np.array([b[1] - b[0] for b in boxes])
    assert np.all(widths <= 2 * E + np.array([0.5 * 2 * np.pi, 3.0]) / 16 + 1e-9)


@pytest.fixture(scope="module")
def urdf_arm3():
    pytest.importorskip("pinocchio")
    from rctc.model.urdf import urdf_arm_from
    return urdf_arm_from("rctc/robots/arm3.urdf")


def _arm3_tube(arm):
    from rctc.bound.inertia_program import tube_q_boxes
    from rctc.problem.core import Trajectory
    exprs = tuple(f"0.5*sin(2*pi*t + {i})" for i in range(arm.n))
    traj = Trajectory(exprs, (0.0, 1.0))
    return traj, tube_q_boxes(traj, 0.05, pieces=32)


def _arm3_box(arm):
    names, th = arm.parameter_names, np.asarray(arm.model.theta0)
    unc = [nm for nm in names if (nm[0] == "m" or (nm[0] == "I" and nm[-2] == nm[-1]))
           and th[names.index(nm)] > 0]
    c = np.array([th[names.index(u)] for u in unc])
    return ParameterBox(names, th, tuple(unc), 0.9 * c, 1.1 * c)


def test_urdf_arm3_tube_nominal_against_pinocchio(urdf_arm3):
    """arm3.urdf (3-DOF spatial arm) over a tube around a sine trajectory: certified with the
    polynomial method; Pinocchio's crba at seeded tube points never leaves the interval."""
    import pinocchio as pin
    arm = urdf_arm3
    traj, boxes = _arm3_tube(arm)
    r = inertia_bounds(arm, _arm3_box(arm), nominal_only=True, rel_gap=0.02, q_boxes=boxes)
    assert r.status == "certified" and r.solver_stats["method"] == "program"
    rng = np.random.default_rng(2)
    t = rng.uniform(0.0, 1.0, 400)
    q = traj.q_d(t) + rng.uniform(-0.05, 0.05, (400, arm.n))
    pm = arm.chain.pinocchio_model()
    data = pm.createData()
    ev = []
    for qq in q:
        Mp = np.array(pin.crba(pm, data, arm.chain.pinocchio_q(qq)))
        ev.append(np.linalg.eigvalsh(np.triu(Mp) + np.triu(Mp, 1).T)[[0, -1]])
    ev = np.array(ev)
    assert r.mu_min <= ev[:, 0].min() and ev[:, 1].max() <= r.mu_max
    assert r.margins["gap_min"] <= 0.0201


@pytest.mark.slow
def test_urdf_arm3_tube_box_masses_and_inertias(urdf_arm3):
    """+-10 % on the 3 masses and 9 principal inertias of arm3.urdf (12 affine parameters, never
    enumerated) over the tube: certified; sampled box x tube points stay inside."""
    arm = urdf_arm3
    traj, boxes = _arm3_tube(arm)
    box = _arm3_box(arm)
    r = inertia_bounds(arm, box, rel_gap=0.02, q_boxes=boxes)
    assert r.status == "certified"
    aff = set(r.solver_stats["affine_parameters"])
    # every parameter that moves M is affine here (none split); I1xx, I1yy do not move M when the
    # first joint turns about the base z axis, so at most 12 (the box has 12)
    assert box.n_uncertain == 12 and {"m1", "m2", "m3", "I1zz"} <= aff <= set(box.uncertain_names)
    assert not set(r.solver_stats["split_coordinates"]) & set(box.uncertain_names)
    rng = np.random.default_rng(4)
    t = rng.uniform(0.0, 1.0, 20000)
    q = traj.q_d(t) + rng.uniform(-0.05, 0.05, (20000, arm.n))
    ev = np.linalg.eigvalsh(arm.M(q, box.full(box.sample(rng, 20000))))
    assert r.mu_min <= ev[:, 0].min() and ev[:, -1].max() <= r.mu_max


@pytest.mark.slow
def test_verifier_reproves_a_polynomial_claim_for_a_planar_arm():
    """A 2-link arm with rotational inertias and +-10 % on m, l, I: 8 power variables (256 corners
    per leaf), so inertia_bounds uses the polynomial method; the verifier's own Lagrangian and
    branch and bound (rctc.certificate.independent) re-proves the recorded claim."""
    from rctc.certificate import independent as ind
    from rctc.problem.config import config_from_dict
    cfg = config_from_dict({
        "name": "two-link-inertias",
        "model": {"links": [{"mass": 4.0, "length": 1.0, "com": 0.5, "inertia": 0.3},
                            {"mass": 2.0, "length": 0.7, "com": 0.35, "inertia": 0.08}]},
        "uncertainty": {"default_relative": 0.1},
        "trajectory": {"q_d": ["sin(2*pi*t)", "sin(2*pi*t)"], "t_range": [0.0, 1.0], "periodic": False},
        "disturbance": {"bound": 1.0}, "initial_error": {"e": 0.0, "de": 0.0},
        "gains": {"kp": 5.0, "kv": 3.0, "k": 15.0}})
    prob = cfg.problem
    r = inertia_bounds(prob.manipulator, prob.box, rel_gap=0.02)
    assert r.solver_stats["method"] == "program" and r.status == "certified"
    smin, smax = _sampled(prob.manipulator, prob.box, False)
    assert r.mu_min <= smin and r.mu_max >= smax
    chk = ind.inertia_eigen_bounds(cfg.resolved, nominal_only=False, mu_lo_claim=r.mu_min,
                                   mu_hi_claim=r.mu_max, max_cells=20000)
    assert chk["proved_lo"] and chk["proved_hi"]
    assert not chk["falsified_lo"] and not chk["falsified_hi"]


@pytest.mark.slow
def test_ur5_tube_nominal_against_pinocchio_crba():
    """UR5 (example-robot-data, 6 DOF) over a tube E = 0.05 rad around a sine trajectory:
    certified with the polynomial method; Pinocchio's crba at seeded tube points stays inside."""
    pin = pytest.importorskip("pinocchio")
    from rctc.bound.inertia_program import tube_q_boxes
    from rctc.model.urdf import urdf_arm_from
    from rctc.problem.core import Trajectory
    arm = urdf_arm_from(robot="ur5")
    lo, hi = np.array(arm.model.joint_lower), np.array(arm.model.joint_upper)
    mid = np.clip(0.5 * (lo + hi), -1, 1)
    traj = Trajectory(tuple(f"{m:.3f} + 0.5*sin(2*pi*t + {i})" for i, m in enumerate(mid)), (0.0, 1.0))
    r = program_inertia_bounds(arm.model, None, rel_gap=0.05, q_boxes=tube_q_boxes(traj, 0.05, pieces=32))
    assert r.status == "certified"
    rng = np.random.default_rng(5)
    t = rng.uniform(0.0, 1.0, 300)
    q = traj.q_d(t) + rng.uniform(-0.05, 0.05, (300, arm.n))
    pm = arm.chain.pinocchio_model()
    data = pm.createData()
    for qq in q:
        Mp = np.array(pin.crba(pm, data, arm.chain.pinocchio_q(qq)))
        e = np.linalg.eigvalsh(np.triu(Mp) + np.triu(Mp, 1).T)
        assert r.mu_min <= e[0] and e[-1] <= r.mu_max


@pytest.mark.slow
def test_three_link_default_box_is_certified_within_the_default_budget():
    """The 3-link arm with the default +-10 % box (15 uncertain parameters; the vertex method would
    need 2^U corners per leaf): certified mu bounds, enclosing seeded samples of box x q."""
    arm, box = _arm3()
    r = inertia_bounds(arm, box)
    assert r.solver_stats["method"] == "program" and r.status == "certified"
    smin, smax = _sampled(arm, box, False, n_q=20000)
    assert 0 < r.mu_min <= smin and r.mu_max >= smax
