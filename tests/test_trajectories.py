"""Joint-space trajectories (issue 12): rest-to-rest quintics, periodic sines, the rigorous
joint-limit check, and the [trajectory] kinds of the config.

References: the quintic's boundary conditions and symmetry (closed form:
``s^3 (10 - 15 s + 6 s^2)`` is 0 at 0, 1 at 1, 1/2 at 1/2, with zero first and second derivatives
at both ends), the lcm of rational periods, and exact evaluation of the parsed expressions
(SymPy rationals / arb) at the reported times.
"""
from __future__ import annotations

import copy
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from rctc.errors import ConfigError, InputError
from rctc.expr import T, enclose, parse_expression
from rctc.problem.config import config_from_dict
from rctc.problem.core import Trajectory
from rctc.problem.trajectories import (
    exact,
    joint_limit_problems,
    quintic,
    rational_text,
    sine,
    sine_period,
)


def _parsed(exprs):
    return [parse_expression(s, field="q") for s in exprs]


def test_exact_and_rational_text_round_trip():
    assert exact(0.3, "x") == Fraction(3, 10)           # the decimal the user wrote
    assert exact(-2, "x") == -2
    for r in (Fraction(3, 10), Fraction(-7, 3), Fraction(5), Fraction(-4)):
        assert parse_expression(rational_text(r), field="x") == sp.Rational(r.numerator, r.denominator)
    with pytest.raises(InputError, match="x: expected a finite number"):
        exact(float("inf"), "x")


def test_quintic_boundary_conditions_exact():
    q0, q1, t0, t1 = [0.1, -0.5, 1.0], [0.7, 0.25, 1.0], 0.5, 2.5
    exprs = quintic(q0, q1, [t0, t1])
    for e, a, b in zip(_parsed(exprs), q0, q1, strict=True):
        assert not e.atoms(sp.Float)                      # exact rational coefficients
        A, B = sp.Rational(repr(a)), sp.Rational(repr(b))
        ts0, ts1, tm = sp.Rational(1, 2), sp.Rational(5, 2), sp.Rational(3, 2)
        assert e.subs(T, ts0) == A and e.subs(T, ts1) == B
        assert e.subs(T, tm) == (A + B) / 2               # symmetry of the minimum-jerk profile
        for k in (1, 2):
            d = sp.diff(e, T, k)
            assert d.subs(T, ts0) == 0 and d.subs(T, ts1) == 0      # rest to rest
    # the polynomial in s is exactly s^3 (10 - 15 s + 6 s^2) (Flash and Hogan)
    s = sp.Symbol("s")
    e0 = _parsed(quintic(0.0, 1.0, [0.0, 1.0]))[0]
    assert sp.expand(e0.subs(T, s) - (10 * s**3 - 15 * s**4 + 6 * s**5)) == 0
    tr = Trajectory(exprs, (t0, t1))
    assert np.allclose(tr.q_d(np.array([t0, t1])), [q0, q1], atol=1e-15)


def test_quintic_bad_input():
    with pytest.raises(InputError, match=r"trajectory.q1: expected a number or 2 numbers"):
        quintic([0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 1.0], n=2)
    with pytest.raises(InputError, match=r"trajectory.t_range: expected t0 < t1"):
        quintic(0.0, 1.0, [1.0, 1.0])


def test_sine_period_is_the_exact_lcm():
    half, quarter = Fraction(1, 2), Fraction(1, 4)
    assert sine_period([half, quarter], [1, 1]) == 4
    assert sine_period([Fraction(3, 10)], [1]) == Fraction(10, 3)
    assert sine_period([Fraction(3, 2), Fraction(1, 2)], [1, 1]) == 2        # lcm(2/3, 2) = 2
    assert sine_period([half, Fraction(0)], [1, 1]) == 2                     # a held joint is ignored
    assert sine_period([half], [0]) is None


def test_sine_values_and_proved_periodicity():
    exprs, t_range, periodic = sine([0.1, -0.2], [0.5, 0.2], [0.5, 0.25], [0.0, 0.3])
    assert periodic and t_range == (0.0, 4.0)
    e = _parsed(exprs)
    assert e[0].subs(T, 0) == sp.Rational(1, 10)
    assert e[1].subs(T, 0) == sp.Rational(-1, 5) + sp.Rational(1, 5) * sp.sin(sp.Rational(3, 10))
    assert e[0].subs(T, sp.Rational(1, 2)) == sp.Rational(1, 10) + sp.Rational(1, 2)   # peak at t = 1/(4 f)
    tr = Trajectory(exprs, t_range, True)             # the periodicity proof of core.Trajectory
    assert tr.periodic
    # a t_range of two periods is accepted; one that is not a multiple is not
    assert sine(0.0, 1.0, 0.5, t_range=[0.0, 4.0])[1] == (0.0, 4.0)
    with pytest.raises(InputError, match=r"trajectory.t_range: expected a whole number of periods"):
        sine(0.0, 1.0, 0.5, t_range=[0.0, 3.0])


def test_sine_non_binary_period_is_refused_unless_not_periodic():
    with pytest.raises(InputError, match=r"trajectory.frequency: .* 10/3 s is not a binary float"):
        sine(0.0, 1.0, 0.3)
    exprs, t_range, periodic = sine(0.0, 1.0, 0.3, periodic=False, t_range=[0.0, 1.0])
    assert not periodic and t_range == (0.0, 1.0)
    assert _parsed(exprs)[0] == sp.sin(sp.Rational(3, 5) * sp.pi * T)
    with pytest.raises(InputError, match=r"trajectory.frequency\[1\]: expected a frequency >= 0"):
        sine(0.0, 1.0, [0.5, -0.5])


def test_joint_limits_inside_outside_and_touching():
    exprs = quintic([0.0, 0.5], [1.0, -0.3], [0.0, 2.0])
    q = _parsed(exprs)
    assert joint_limit_problems(q, (0.0, 2.0), [-1.5, -1.5], [1.5, 1.5]) == []
    # joint 2 ends at -0.3 below a lower limit of -0.2: reported with a time at which it is outside
    errs = joint_limit_problems(q, (0.0, 2.0), [-1.5, -0.2], [1.5, 1.5], ["a", "b"], exprs)
    assert len(errs) == 1 and errs[0].field == "trajectory.q_d[1]"
    assert "joint 2 (b)" in str(errs[0]) and "outside the joint limits" in str(errs[0])
    t_bad = float(str(errs[0]).split("at t = ")[1].split(" s")[0])
    v = enclose(q[1], t_bad, t_bad)
    assert v < -0.2                                    # re-checked in arb at the reported time
    # touching a limit exactly cannot be proved inside: reported (never sampled)
    errs = joint_limit_problems(q, (0.0, 2.0), [-1.5, -1.5], [1.0, 1.5])
    assert len(errs) == 1 and "could not prove" in str(errs[0])
    # continuous (infinite) limits are not checked
    assert joint_limit_problems(q, (0.0, 2.0), [-np.inf, -np.inf], [np.inf, np.inf]) == []


def test_joint_limits_on_a_sine_with_a_narrow_gap():
    """sin on [0, 1] reaches 1 at t = 1/4: an upper limit 1 + 1e-6 is proved, 1 - 1e-6 refuted."""
    q = _parsed(["sin(2*pi*t)"])
    assert joint_limit_problems(q, (0.0, 1.0), [-1.000001], [1.000001]) == []
    errs = joint_limit_problems(q, (0.0, 1.0), [-2.0], [0.999999])
    assert len(errs) == 1 and "outside" in str(errs[0])
    t_bad = float(str(errs[0]).split("at t = ")[1].split(" s")[0])
    assert abs(t_bad - 0.25) < 1e-3


BASE = {
    "name": "t",
    "model": {"links": [{"mass": 1.0, "length": 0.5}, {"mass": 0.5, "length": 0.4}]},
    "uncertainty": {"default_relative": 0.1},
    "trajectory": {"kind": "quintic", "q0": [0.0, 0.2], "q1": [0.5, -0.2], "t_range": [0.0, 2.0]},
    "disturbance": {"bound": 0.0},
    "gains": {"kp": 4.0, "kv": 2.0, "k": 5.0},
}


def test_config_kinds_resolve_to_expressions_and_round_trip():
    cfg = config_from_dict(copy.deepcopy(BASE))
    tr = cfg.resolved["trajectory"]
    assert tr == {"q_d": list(quintic([0.0, 0.2], [0.5, -0.2], [0.0, 2.0])), "t_range": [0.0, 2.0],
                  "periodic": False}
    assert config_from_dict(cfg.resolved).resolved == cfg.resolved
    d = copy.deepcopy(BASE)
    d["trajectory"] = {"kind": "sine", "amplitude": 0.3, "frequency": 0.5, "phase": [0.0, 1.0]}
    cfg = config_from_dict(d)
    assert cfg.resolved["trajectory"]["t_range"] == [0.0, 2.0]
    assert cfg.resolved["trajectory"]["periodic"] is True
    assert cfg.problem.trajectory.periodic


@pytest.mark.parametrize("traj,field", [
    ({"kind": "quintic", "q0": 0.0, "t_range": [0.0, 1.0]}, "trajectory.q1"),                # missing
    ({"kind": "quintic", "q0": 0.0, "q1": 1.0, "t_range": [0.0, 1.0], "q_d": ["t", "t"]}, "trajectory.q_d"),
    ({"kind": "quintic", "q0": 0.0, "q1": 1.0, "t_range": [0.0, 1.0], "periodic": True},
     "trajectory.periodic"),
    ({"kind": "sine", "amplitude": 0.3}, "trajectory.frequency"),                              # missing
    ({"kind": "sine", "amplitude": 0.3, "frequency": 0.3}, "trajectory.frequency"),            # 10/3 s
    ({"kind": "sine", "amplitude": [0.3, 0.1, 0.2], "frequency": 0.5}, "trajectory.amplitude"),
    ({"kind": "helix", "q_d": ["t", "t"], "t_range": [0.0, 1.0]}, "trajectory.kind"),
    ({"q0": 0.0, "q_d": ["t", "t"], "t_range": [0.0, 1.0]}, "trajectory.q0"),                 # wrong kind
], ids=["missing-q1", "quintic-with-q_d", "quintic-periodic", "sine-missing-frequency",
        "sine-not-binary-period", "sine-amplitude-count", "unknown-kind", "q0-without-kind"])
def test_config_kind_errors_name_the_field(traj, field):
    d = copy.deepcopy(BASE)
    d["trajectory"] = traj
    with pytest.raises(ConfigError) as err:
        config_from_dict(d)
    assert field in str(err.value).splitlines()[0], str(err.value)
