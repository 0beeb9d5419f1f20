"""Tests of rctc.problem.core: box, trajectory, gains, the paper setup."""
import numpy as np
import pytest
import sympy as sp

from rctc import InputError
from rctc.model.planar import paper_arm
from rctc.problem.core import Gains, ParameterBox, Problem, Trajectory, com_ties


def test_paper_box_is_plus_minus_15_percent_with_tied_com():
    # Section 5: "varying the parameters of the robotic system by 15% of their nominal"
    p = Problem.paper()
    b = p.box
    assert b.uncertain_names == ("m1", "m2", "l1", "l2", "v1", "v2", "p1", "p2")
    np.testing.assert_allclose(b.lo, 0.85 * np.array([10, 2, 1.1, 0.8, 10, 10, 30, 30]), rtol=1e-15)
    np.testing.assert_allclose(b.hi, 1.15 * np.array([10, 2, 1.1, 0.8, 10, 10, 30, 30]), rtol=1e-15)
    th = b.full(b.vertices())
    names = b.names
    # lc_i follows l_i (printed model: lc_i = l_i), g stays exact
    np.testing.assert_array_equal(th[:, names.index("lc1")], th[:, names.index("l1")])
    np.testing.assert_array_equal(th[:, names.index("lc2")], th[:, names.index("l2")])
    assert np.all(th[:, names.index("g")] == 9.81)
    assert th.shape == (256, 13)


def test_trajectory_derivatives_are_exact():
    tr = Trajectory.paper()
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(tr.dq_d(t)[:, 0], 2 * np.pi * np.cos(2 * np.pi * t), atol=1e-13)
    np.testing.assert_allclose(tr.ddq_d(t)[:, 1], -4 * np.pi ** 2 * np.sin(2 * np.pi * t), atol=1e-12)
    assert sp.simplify(tr.sym[2][0] + 4 * sp.pi ** 2 * sp.sin(2 * sp.pi * tr.t)) == 0


def test_gains_gamma_is_kp_over_kv_eq30():
    g = Gains(5.0, 3.0, 15.0)
    assert g.gamma == pytest.approx(5.0 / 3.0, rel=1e-15)
    np.testing.assert_array_equal(g.k_vector(2), [15.0, 15.0])


@pytest.mark.parametrize("kwargs, field", [
    (dict(kp=5, kv=-3, k=15), "gains.kv"),
    (dict(kp=0, kv=3, k=15), "gains.kp"),
    (dict(kp=5, kv=3, k=-1), "gains.k"),
    (dict(kp=5, kv=3, k=15, gamma=2.0), "gains.gamma"),
    (dict(kp=float("nan"), kv=3, k=15), "gains.kp"),
    (dict(kp=1e300, kv=3, k=15), "gains.kp"),           # absurd but finite: outside (0, 1e9]
    (dict(kp=5, kv=3, k=1e300), "gains.k"),
    (dict(kp=5, kv=3, k=[15, 1e10]), "gains.k[1]"),
])
def test_bad_gains_name_the_field(kwargs, field):
    with pytest.raises(InputError) as ei:
        Gains(**kwargs)
    assert ei.value.field.startswith(field)
    assert "expected" in str(ei.value) and "got" in str(ei.value)


def test_inverted_and_empty_box_errors():
    arm = paper_arm()
    names = arm.parameter_names
    with pytest.raises(InputError, match="box.m1"):
        ParameterBox(names, arm.theta, ("m1",), [11.0], [9.0])
    with pytest.raises(InputError, match="box.relative"):
        ParameterBox.relative(arm, -0.1)
    with pytest.raises(InputError, match="box.parameters"):
        ParameterBox.relative(arm, 0.1, params=["mass1"])


def test_trajectory_bad_expression():
    with pytest.raises(InputError, match=r"trajectory.q_d\[1\]"):
        Trajectory(("sin(t)", "sin(x)"))
    with pytest.raises(InputError, match="trajectory.t_range"):
        Trajectory(("sin(t)",), (1.0, 0.0))


# ----------------------------------------------------------------------------------------------
# issue 10: no code from strings, rigorous finiteness, proved periodicity, finite ranges
# ----------------------------------------------------------------------------------------------
def test_trajectory_strings_are_never_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for bad in ("__import__('os').system('touch pwned')", "t.__class__", "exec('1')"):
        with pytest.raises(InputError) as ei:
            Trajectory(("sin(t)", bad))
        assert ei.value.field == "trajectory.q_d[1]"
    assert list(tmp_path.iterdir()) == []


def test_periodic_defaults_to_false_and_paper_is_proved_periodic():
    assert Trajectory(("sin(t)",)).periodic is False
    assert Trajectory.paper().periodic is True      # sin(2 pi t) on [0, 1]: proved, not assumed
    assert Trajectory(("sin(2*pi*t)",), (0.0, 1.0), periodic=True).periodic


@pytest.mark.parametrize("q, t_range", [
    (("sin(2*pi*t) + t",), (0.0, 1.0)),        # drifts by T = 1 every period
    (("sin(3*t)",), (0.0, 2.0)),               # period 2 pi / 3, not 2
])
def test_non_periodic_declared_periodic_is_rejected_with_a_counterexample(q, t_range):
    with pytest.raises(InputError) as ei:
        Trajectory(q, t_range, periodic=True)
    err = ei.value
    assert err.field == "trajectory.periodic"
    assert "differs at t = " in err.hint and "proved nonzero" in err.hint
    # the reported time is a real counterexample (closed form of q(t + T) - q(t))
    tc = float(err.hint.split("differs at t = ")[1].split(":")[0])
    T = t_range[1] - t_range[0]
    f = {"sin(2*pi*t) + t": lambda x: np.sin(2 * np.pi * x) + x, "sin(3*t)": lambda x: np.sin(3 * x)}[q[0]]
    assert abs(f(tc + T) - f(tc)) > 1e-3


def test_float_period_that_is_not_exact_is_rejected():
    # sin(t) with t_range = [0, float(2 pi)]: the double 2 pi is not the period; the difference
    # (~1e-15) is proved nonzero in arb, so the claim "for all t" is refused
    with pytest.raises(InputError) as ei:
        Trajectory(("sin(t)",), (0.0, 2 * np.pi), periodic=True)
    assert ei.value.field == "trajectory.periodic"


def test_issue_trajectory_with_float_period_is_proved_periodic():
    # issue 10 config: q_d = a sin(2 pi t / 1.68 + phi) on [0, 1.68]; float literals are exact
    # rationals, so t / 1.68 with T = 1.68 shifts the argument by exactly 2 pi
    tr = Trajectory(("0.0 + 0.8147*sin(2*pi*1*t/1.68 + (-1.5916))",
                     "0.0 + 0.5136*sin(2*pi*1*t/1.68 + (1.2243))"), (0.0, 1.68), periodic=True)
    t = np.linspace(0, 1.68, 7)
    np.testing.assert_allclose(tr.q_d(t + 1.68), tr.q_d(t), atol=1e-12)
    np.testing.assert_allclose(tr.q_d(t)[:, 0], 0.8147 * np.sin(2 * np.pi * t / 1.68 - 1.5916),
                               atol=1e-14)


@pytest.mark.parametrize("q, joint, near", [
    (("0.0", "0.001/(t - 0.50001)"), 1, 0.50001),                 # pole
    (("0.5*sin(6*(t - 0.3))/(6*(t - 0.3))", "0.0"), 0, 0.3),      # removable 0/0
    (("log(t + 0.25) + log(0.75 - t)", "0"), 0, 0.75),            # log of a value <= 0
    (("0", "tan(pi*t)"), 1, 0.5),                                  # tan across its pole
    (("sqrt(t - 0.25)", "0"), 0, 0.0),                             # undefined on [0, 0.25)
])
def test_singular_trajectories_are_rejected_naming_joint_and_time(q, joint, near):
    with pytest.raises(InputError) as ei:
        Trajectory(q, (0.0, 1.0))
    err = ei.value
    assert err.field == f"trajectory.q_d[{joint}]"
    t_found = float(err.hint.split("near t = ")[1].split(" ")[0])
    assert abs(t_found - near) < 1e-3


def test_third_derivative_is_checked():
    # q = sin(2e4 t): |q| <= 1, |dq| <= 2e4, |ddq| <= 4e8 but |d3q| = 8e12 > MAX_TRAJ_MAGNITUDE
    from rctc.problem.core import MAX_TRAJ_MAGNITUDE
    assert 4e8 < MAX_TRAJ_MAGNITUDE < 8e12
    with pytest.raises(InputError) as ei:
        Trajectory(("sin(20000*t)",), (0.0, 1.0))
    assert "d3q_d" in ei.value.hint
    Trajectory(("sin(2000*t)",), (0.0, 1.0))        # |d3q| = 8e9: accepted
    # (t - 0.5)^2.5 on [0.5, 1]: the enclosure of the power at its base 0 is not finite: rejected
    # at t = 0.5 (sound, if conservative); on [0.6, 1] it is finite but a non-integer power the
    # bound engine does not enclose: rejected up front, naming what is not supported
    with pytest.raises(InputError, match="near t = 0.5"):
        Trajectory(("(t - 0.5)^2.5",), (0.5, 1.0))
    with pytest.raises(InputError, match="not supported: 5/2"):
        Trajectory(("(t - 0.5)^2.5",), (0.6, 1.0))
    for text in ("tan(t)", "log(t + 2)", "atan(t)"):
        with pytest.raises(InputError, match="not supported") as ei:
            Trajectory((text,), (0.0, 1.0))
        assert ei.value.field == "trajectory.q_d[0]"
    Trajectory(("sqrt(t + 1)*exp(-t)*cos(t)",), (0.0, 1.0))     # supported end to end


def test_abs_is_rejected_as_non_smooth():
    with pytest.raises(InputError) as ei:
        Trajectory(("abs(t - 0.5)",), (0.0, 1.0))
    assert ei.value.field == "trajectory.q_d[0]" and "abs()" in ei.value.hint


def test_paper_trajectory_is_accepted_fast_with_exact_third_derivative():
    import time

    from rctc.problem import core as P
    P._trajectory_analysis.cache_clear()
    Trajectory(("t",))                                # warm imports
    P._trajectory_analysis.cache_clear()
    t0 = time.perf_counter()
    tr = Trajectory.paper()
    dt = time.perf_counter() - t0
    assert dt < 2.0          # measured ~0.01 s; generous for a loaded CI machine
    assert len(tr.d3) == 2 and sp.simplify(tr.d3[0] + 8 * sp.pi ** 3 * sp.cos(2 * sp.pi * tr.t)) == 0


@pytest.mark.parametrize("t_range, field", [
    ((0.0, 1e300), "trajectory.t_range[1]"),
    ((-2e6, 0.0), "trajectory.t_range[0]"),
    ((0.0, float("inf")), "trajectory.t_range[1]"),
])
def test_t_range_must_be_finite_and_moderate(t_range, field):
    with pytest.raises(InputError) as ei:
        Trajectory(("sin(t)",), t_range)
    assert ei.value.field == field


def test_absurd_problem_numbers_name_the_field():
    p = Problem.paper()
    for kw, field in [(dict(disturbance_bound=np.array([1.0, 1e300])), "disturbance.bound[1]"),
                      (dict(e0=np.array([11.0, 0.0])), "initial_error.e[0]"),
                      (dict(de0=np.array([0.0, 1e4])), "initial_error.de[1]")]:
        args = dict(disturbance_bound=p.disturbance_bound, e0=p.e0, de0=p.de0)
        args.update(kw)
        with pytest.raises(InputError) as ei:
            Problem(p.manipulator, p.box, p.trajectory, p.gains, **args)
        assert ei.value.field == field
        assert "[0, " in ei.value.expected


def test_trajectory_symbols_without_range_checks():
    from rctc.problem.core import trajectory_symbols
    q, dq, ddq, d3 = trajectory_symbols(("log(t - 1)", "t^3"))
    t = sp.Symbol("t", real=True)
    assert q == (sp.log(t - 1), t ** 3) and d3 == (2 / (t - 1) ** 3, sp.Integer(6))
    Trajectory(("sqrt(t - 1)", "t^3"), (2.0, 3.0))           # valid on its own range
    with pytest.raises(InputError, match="near t"):
        Trajectory(("sqrt(t - 1)", "t^3"))                    # but not on the default (0, 1)
    with pytest.raises(InputError):
        trajectory_symbols(("t.__class__",))


def test_one_tie_rule_com_moves_with_its_link():
    """com_ties is the tie rule used by ParameterBox.relative and the config (issue 11 item 3)."""
    from rctc.problem.config import BUILTIN_MODELS, config_from_dict, paper_config
    arm = paper_arm()
    names, nom = arm.parameter_names, arm.theta
    assert com_ties(names, nom, ("m1", "l1", "l2")) == {"lc1": ("l1", 1.0), "lc2": ("l2", 1.0)}
    assert com_ties(names, nom, ("l1", "lc1", "l2")) == {"lc2": ("l2", 1.0)}   # lc1 has its own interval
    assert com_ties(names, nom, ("m1", "m2")) == {}                            # no length uncertain
    rods = BUILTIN_MODELS["paper_arm_rods"]()
    cfg = config_from_dict({"model": {"builtin": "paper_arm_rods"},
                            "uncertainty": {"default_relative": 0.1}, **{
                                k: paper_config().resolved[k] for k in ("trajectory", "gains")},
                            "disturbance": {"bound": 1.0}})
    assert [lk.com / lk.length for lk in rods.links] == [0.5, 0.5]
    assert cfg.problem.box.ties == {"lc1": ("l1", 0.5), "lc2": ("l2", 0.5)}


def test_resolved_config_records_the_relative_width_of_the_box():
    """ParameterBox.relative(arm, 0.10) is recorded as 0.10 (not a hard-coded 0.15, issue 11 item 7)."""
    from rctc.problem.config import config_from_dict, problem_to_dict
    p = Problem.paper()
    d = problem_to_dict(p.with_box(ParameterBox.relative(p.manipulator, 0.10)))
    assert d["uncertainty"]["default_relative"] == 0.10
    assert d["uncertainty"]["absolute"]["m1"] == [9.0, 11.0]
    assert config_from_dict(d).problem.box.default_relative == 0.10      # and it loads back
    b = p.box
    given = ParameterBox(b.names, b.nominal, b.uncertain_names, b.lo, b.hi, b.ties)
    assert given.default_relative is None
    assert problem_to_dict(p.with_box(given))["uncertainty"]["default_relative"] == 0.0
    with pytest.raises(InputError, match="box.default_relative"):
        ParameterBox(b.names, b.nominal, b.uncertain_names, b.lo, b.hi, b.ties, 1.0)


def test_paper_problem_is_the_shipped_config():
    """One paper setup: Problem.paper() is the problem of rctc/papers/ahmed_robust_ctc/paper.toml."""
    from rctc.problem.config import load_config, resolve_config_path
    path = resolve_config_path("paper")
    assert path.parts[-3:] == ("papers", "ahmed_robust_ctc", "paper.toml")
    p, q = Problem.paper(), load_config(path).problem
    np.testing.assert_array_equal(p.box.lo, q.box.lo)
    assert (p.gains.kp, p.gains.kv, p.gains.k) == (5.0, 3.0, 15.0)
    assert p.trajectory.expressions == q.trajectory.expressions == Trajectory.paper().expressions
    k40 = Problem.paper(40.0)
    assert k40.gains.k == 40.0 and k40.gains.kp == 5.0 and k40.box is not None


def test_numbers_in_box_messages_are_plain():
    arm = paper_arm()
    with pytest.raises(InputError) as ei:
        ParameterBox(arm.parameter_names, arm.theta, ("m1",), np.array([2.0]), np.array([1.0]))
    assert str(ei.value).endswith("got [2.0, 1.0]")
    with pytest.raises(InputError) as ei:
        ParameterBox(arm.parameter_names, arm.theta[:3], ("m1",), [1.0], [2.0])
    assert "got [10.0, 2.0, 1.1]" in str(ei.value) and "array" not in str(ei.value)
