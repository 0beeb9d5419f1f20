"""Tests of rctc.problem: box, trajectory, gains, the paper setup."""
import numpy as np
import pytest
import sympy as sp

from rctc import InputError
from rctc.model import paper_arm
from rctc.problem import Gains, ParameterBox, Problem, Trajectory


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
