"""URDF arms in the config (issue 12): [model] urdf/robot, the uncertainty in the words a user
means, physical consistency of the box, joint limits, round trip and the URDF hash.

References: the URDF file bytes (hashlib.sha256), Pinocchio's parsed inertias (the nominal
values), closed-form triangle inequalities of the UR5 wrist link (Ixx = Iyy, Izz: the box
``(1 -+ r)`` is physical iff ``(1 - r)(Ixx + Iyy) >= (1 + r) Izz``), eigenvalues of sampled
matrices of the box (NumPy) for the soundness of the sufficient check.
"""
from __future__ import annotations

import copy
import hashlib
import shutil
from fractions import Fraction

import numpy as np
import pytest
from _tomlw import dumps

from rctc.cli import main
from rctc.errors import ConfigError, InputError
from rctc.problem.config import (
    config_from_dict,
    config_to_dict,
    input_hash,
    load_config,
    problem_to_dict,
)
from rctc.problem.core import ParameterBox
from rctc.problem.physical import family_definite

pytest.importorskip("pinocchio")
urdf = pytest.importorskip("rctc.model.urdf")

ARM3 = {
    "name": "a3",
    "model": {"robot": "arm3", "payload": True, "friction": {"viscous": 0.2, "coulomb": [0.3, 0.2, 0.1]},
              "parameters": {"mp": 0.25}},
    "uncertainty": {"mass": 0.1, "inertia": 0.1, "friction": 0.2, "payload_mass": [0.0, 0.5]},
    "trajectory": {"kind": "sine", "center": [0.0, 0.3, -0.6], "amplitude": [0.5, 0.3, 0.4],
                   "frequency": 0.5},
    "disturbance": {"bound": 0.2},
    "gains": {"kp": 25.0, "kv": 10.0, "k": 20.0},
}


def _cfg(**changes):
    d = copy.deepcopy(ARM3)
    for path, value in changes.items():
        sec, _, key = path.partition("__")
        if value is None:
            d[sec].pop(key)
        else:
            d[sec][key] = value
    return d


def _first_line(err) -> str:
    return str(err.value).splitlines()[0]


@pytest.mark.parametrize("name", ["arm3", "panda-payload", "ur5", "planar3"])
def test_shipped_examples_load_and_round_trip(name):
    cfg = load_config(name)
    d = config_to_dict(cfg)
    again = config_from_dict(d)
    assert config_to_dict(again) == d and input_hash(again.resolved) == cfg.input_hash
    p = cfg.problem
    assert problem_to_dict(p, simulation=cfg.simulation, bound=cfg.bound,
                           description=cfg.resolved["description"]) == d
    assert np.array_equal(again.problem.box.lo, p.box.lo) and np.array_equal(again.problem.box.hi, p.box.hi)
    assert again.problem.box.ties == p.box.ties


def test_panda_payload_example_box_in_user_words():
    cfg = load_config("panda-payload")
    p, m = cfg.problem, cfg.resolved["model"]
    chain = p.manipulator.chain
    assert m["robot"] == "panda" and m["tip"] == "panda_link8"
    assert m["lock"] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert m["joints"] == [f"panda_joint{i}" for i in range(1, 8)]
    digest = hashlib.sha256(urdf.robot_urdf_path("panda").read_bytes()).hexdigest()
    assert m["sha256"] == digest == chain.sha256
    assert list(m["mapping"]) == list(p.manipulator.parameter_names)
    assert "payload point mass" in m["mapping"]["mp"] and "panda_joint3" in m["mapping"]["m3"]
    box = p.box
    lo = dict(zip(box.uncertain_names, box.lo, strict=True))
    hi = dict(zip(box.uncertain_names, box.hi, strict=True))
    for i in range(1, 8):
        m0 = chain.masses[i - 1]
        assert lo[f"m{i}"] == m0 * 0.9 and hi[f"m{i}"] == m0 * 1.1
        c = np.array(chain.coms[i - 1])
        for a, x in zip("xyz", c, strict=True):
            assert np.isclose(hi[f"c{i}{a}"] - x, 0.1 * np.linalg.norm(c), rtol=1e-12)
        # inertia: one scale per link (the largest principal-axis moment), the rest tied to it
        I6 = dict(zip(("xx", "xy", "xz", "yy", "yz", "zz"), chain.inertias[i - 1], strict=True))
        src = max(("xx", "yy", "zz"), key=lambda k: I6[k])
        assert lo[f"I{i}{src}"] == I6[src] * 0.9
        for k, v in I6.items():
            if k != src and v != 0.0:
                s, f = box.ties[f"I{i}{k}"]
                assert s == f"I{i}{src}" and f == v / I6[src]
        assert lo[f"v{i}"] == 0.1 * 0.8 and hi[f"p{i}"] == 0.25 * 1.2
    assert (lo["mp"], hi["mp"]) == (0.0, 3.0)
    # scaling the tensors at the box's ends keeps them physical: principal moments of a corner
    th = box.full(box.lo)
    names = p.manipulator.parameter_names
    for i in range(1, 8):
        a = [th[names.index(f"I{i}{k}")] for k in ("xx", "xy", "xz", "yy", "yz", "zz")]
        Im = np.array([[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]])
        ev = np.linalg.eigvalsh(Im)
        assert ev[0] > 0 and ev[0] + ev[1] >= ev[2] * (1 - 1e-12)


def test_urdf_path_is_relative_to_the_config_directory(tmp_path, monkeypatch):
    (tmp_path / "robots").mkdir()
    shutil.copy(urdf.robot_urdf_path("arm3"), tmp_path / "robots" / "mine.urdf")
    d = _cfg(model__robot=None)
    d["model"]["urdf"] = "robots/mine.urdf"
    d["model"]["tip"] = "tool"
    (tmp_path / "c.toml").write_text(dumps(d))
    monkeypatch.chdir("/")
    cfg = load_config(tmp_path / "c.toml")
    assert cfg.resolved["model"]["urdf"] == "robots/mine.urdf"          # as written (portable)
    ref = load_config("arm3")
    assert cfg.resolved["model"]["sha256"] == ref.resolved["model"]["sha256"]
    assert cfg.problem.manipulator.chain.joint_names == ("yaw", "shoulder", "elbow")


def test_changed_urdf_bytes_fail_naming_model_urdf(tmp_path):
    f = tmp_path / "arm.urdf"
    shutil.copy(urdf.robot_urdf_path("arm3"), f)
    d = _cfg(model__robot=None)
    d["model"]["urdf"] = "arm.urdf"
    d["model"]["tip"] = "tool"
    resolved = config_to_dict(config_from_dict(d, base_dir=tmp_path))
    assert config_from_dict(resolved, base_dir=tmp_path).resolved == resolved
    f.write_bytes(f.read_bytes() + b"\n<!-- edited -->\n")              # same robot, other bytes
    with pytest.raises(ConfigError) as err:
        config_from_dict(resolved, base_dir=tmp_path)
    assert _first_line(err).startswith("model.urdf: expected the URDF whose sha256 is")
    assert hashlib.sha256(f.read_bytes()).hexdigest() in _first_line(err)
    # the raw config (no recorded hash) still loads: only a resolved config pins the bytes
    assert config_from_dict(d, base_dir=tmp_path).resolved["model"]["sha256"] != resolved["model"]["sha256"]


def test_recorded_joints_and_mapping_are_checked():
    resolved = config_to_dict(config_from_dict(copy.deepcopy(ARM3)))
    bad = copy.deepcopy(resolved)
    bad["model"]["joints"] = ["yaw", "elbow", "shoulder"]
    with pytest.raises(ConfigError, match=r"^model.joints: expected the joints of the URDF in order"):
        config_from_dict(bad)
    bad = copy.deepcopy(resolved)
    bad["model"]["mapping"]["m1"] = "something else"
    with pytest.raises(ConfigError, match=r"^model.mapping"):
        config_from_dict(bad)


@pytest.mark.parametrize("change,field", [
    ({"model__builtin": "paper_arm"}, "model"),                              # urdf + builtin
    ({"model__tip": "no_such_frame"}, "model.tip"),
    ({"model__lock": ["nope"]}, "model.lock"),
    ({"model__robot": "r2d2"}, "model.robot"),
    ({"model__offsets": [4]}, "model.offsets[0]"),
    ({"model__parameters": {"m9": 1.0}}, "model.parameters.m9"),
    ({"uncertainty__tie_com": True}, "uncertainty.tie_com"),
    ({"uncertainty__relative": {"q1": 0.1}}, "uncertainty.relative.q1"),
    ({"uncertainty__offsets": 0.001}, "uncertainty.offsets"),                 # no model.offsets
    ({"uncertainty__com": 0.1, "uncertainty__com_absolute": 0.01}, "uncertainty.com_absolute"),
    ({"uncertainty__absolute": {"I2yy": [0.0, 1.0]}}, "uncertainty"),         # tied by inertia = 0.1
    ({"uncertainty__inertia": None, "uncertainty__absolute": {"I2xx": [-0.1, 0.2]}},
     "uncertainty.absolute.I2xx"),                                           # not positive definite
    ({"trajectory__center": [0.0, 0.3, 2.3]}, "trajectory.q_d[2]"),          # elbow limit 2.5
], ids=["urdf-and-builtin", "unknown-tip", "unknown-lock", "unknown-robot", "offset-index",
        "unknown-parameter", "tie_com", "unknown-relative", "offsets-without-joints",
        "com-and-com_absolute", "tied-and-own-interval", "inertia-not-pd", "outside-joint-limit"])
def test_bad_urdf_configs_name_the_field(change, field):
    with pytest.raises(ConfigError) as err:
        config_from_dict(_cfg(**change))
    assert _first_line(err).startswith(field), _first_line(err)


def test_planar_model_rejects_urdf_keys():
    d = load_config("planar3").resolved
    d = copy.deepcopy(d)
    d["model"]["tip"] = "tool"
    d["uncertainty"]["mass"] = 0.1
    with pytest.raises(ConfigError) as err:
        config_from_dict(d)
    lines = str(err.value)
    assert "model.tip: expected a key of a URDF arm only" in lines
    assert "uncertainty.mass: expected a key for a URDF arm only" in lines


def test_trajectory_outside_the_limits_names_joint_and_time():
    d = _cfg(trajectory__center=[0.0, 0.3, 2.3])          # elbow: 2.3 + 0.4 > 2.5
    with pytest.raises(ConfigError) as err:
        config_from_dict(d)
    line = _first_line(err)
    assert "joint 3 (elbow) within its limits [-2.5, 2.5] rad" in line and "at t = " in line
    t = float(line.split("at t = ")[1].split(" s")[0])
    assert 2.3 + 0.4 * np.sin(2 * np.pi * 0.5 * t) > 2.5  # the reported time really violates it


# ----------------------------------------------------------------------------------------------
# physical consistency
# ----------------------------------------------------------------------------------------------
def _ur5_wrist(rel):
    return {"name": "u", "model": {"robot": "ur5"},
            "uncertainty": {"relative": {"I4xx": rel, "I4yy": rel, "I4zz": rel}},
            "trajectory": {"kind": "quintic", "q0": [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
                           "q1": [0.1, -1.5, 1.5, -1.5, -1.5, 0.1], "t_range": [0.0, 2.0]},
            "disturbance": {"bound": 0.0}, "gains": {"kp": 4.0, "kv": 2.0, "k": 1.0}}


def test_triangle_inequality_on_the_ur5_wrist_matches_the_closed_form():
    chain = urdf.load_urdf(robot="ur5")
    ixx, _, _, iyy, _, izz = chain.inertias[3]
    r_max = (ixx + iyy - izz) / (ixx + iyy + izz)      # (1 - r)(Ixx + Iyy) >= (1 + r) Izz
    assert 0.005 < r_max < 0.01
    config_from_dict(_ur5_wrist(0.005))                # physical box: accepted (diagonal: exact)
    with pytest.raises(ConfigError) as err:            # non-physical corner: rejected, link named
        config_from_dict(_ur5_wrist(0.01))
    line = _first_line(err)
    assert line.startswith("uncertainty.relative.I4zz: expected link 4 (body of wrist_1_joint): "
                           "principal moments satisfying the triangle inequalities")
    assert (1 - 0.01) * (ixx + iyy) < (1 + 0.01) * izz   # the corner that violates it


def test_box_problems_through_the_problem_api():
    """Problem() itself refuses a non-physical box of a URDF arm (not only the config)."""
    cfg = config_from_dict(copy.deepcopy(ARM3))
    p = cfg.problem
    b = p.box
    names = list(b.uncertain_names) + ["I1xy"]
    i0 = p.manipulator.parameter_names.index("I1xx")
    big = 10 * abs(float(p.manipulator.theta[i0]))
    lo = np.append(b.lo, -big)
    hi = np.append(b.hi, big)
    ties = {k: v for k, v in b.ties.items() if k != "I1xy"}
    box = ParameterBox(b.names, b.nominal, tuple(names), lo, hi, ties)
    with pytest.raises(InputError, match=r"box.I1xy: expected link 1 \(body of yaw\): a positive definite"):
        p.with_box(box)


def _sym(a):
    f = [Fraction(x) for x in a]
    return [[f[0], f[1], f[2]], [f[1], f[3], f[4]], [f[2], f[4], f[5]]]


def test_family_definite_is_sound_on_random_boxes():
    """Whenever the sufficient check accepts a box, every sampled matrix of it is positive
    definite (NumPy eigenvalues); and a one-parameter family is decided exactly (its ends)."""
    rng = np.random.default_rng(12)
    accepted = 0
    for _ in range(200):
        Q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        c = Q @ np.diag(rng.uniform(0.05, 1.0, 3)) @ Q.T
        centre = [c[0, 0], c[0, 1], c[0, 2], c[1, 1], c[1, 2], c[2, 2]]
        rad = rng.uniform(0, 0.08, 6)
        terms = []
        for k in range(6):
            e = [0.0] * 6
            e[k] = 1.0
            terms.append((_sym(e), Fraction(rad[k])))
        ok = family_definite(_sym(centre), terms, strict=True)
        if ok:
            accepted += 1
            for _s in range(50):
                x = np.array(centre) + rng.uniform(-1, 1, 6) * rad
                m = np.array([[x[0], x[1], x[2]], [x[1], x[3], x[4]], [x[2], x[4], x[5]]])
                assert np.linalg.eigvalsh(m)[0] > 0
    assert accepted > 20
    # one term: I = s I0 with s in [1 - r, 1 + r] is definite for r < 1 and not for r > 1
    i0 = _sym([0.7, 0.01, 0.0, 0.7, 0.0, 0.009])
    assert family_definite(i0, [(i0, Fraction(99, 100))], strict=True)
    assert not family_definite(i0, [(i0, Fraction(101, 100))], strict=True)


# ----------------------------------------------------------------------------------------------
# the CLI: bad input is exit 2, one line, no traceback, nothing written
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("change,field", [
    ({"trajectory__center": [0.0, 0.3, 2.3]}, "trajectory.q_d[2]"),
    ({"uncertainty__inertia": None, "uncertainty__absolute": {"I2xx": [-0.1, 0.2]}},
     "uncertainty.absolute.I2xx"),
    ({"model__tip": "nowhere"}, "model.tip"),
    ({"model__builtin": "paper_arm"}, "model"),
], ids=["outside-limits", "non-physical-inertia", "unknown-frame", "urdf-and-builtin"])
def test_cli_bad_urdf_input_exit_2(tmp_path, capsys, change, field):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(dumps(_cfg(**change)))
    out_json, out_dir = tmp_path / "cert.json", tmp_path / "out"
    rc = main(["certify", str(cfg), "--json", str(out_json), "--out", str(out_dir), "--quiet"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert field in lines[0], lines[0]
    assert not out_json.exists() and not out_dir.exists()


def test_problem_api_arm_round_trips_through_its_resolved_dict():
    """A Problem built in Python (not from a config) records its URDF by robot name and loads back."""
    from rctc.problem.core import Gains, Problem, Trajectory
    arm = urdf.urdf_arm_from(robot="arm3", payload=True, offsets=(2,), viscous=0.1)
    box = ParameterBox.relative(arm, 0.1)
    # a spatial arm's default box: every nonzero mass and friction coefficient, no COM ties
    assert box.uncertain_names == ("m1", "m2", "m3", "v1", "v2", "v3") and box.ties == {}
    traj = Trajectory(("0.1*sin(2*pi*t)", "0.2", "-0.3"), (0.0, 1.0), True)
    p = Problem(arm, box, traj, Gains(4.0, 2.0, 5.0), 0.0, 0.0, 0.0, name="api")
    d = problem_to_dict(p)
    assert d["model"]["robot"] == "arm3" and d["model"]["offsets"] == [2]
    assert "d2x" in d["model"]["mapping"] and d["model"]["parameters"]["v1"] == 0.1
    again = config_from_dict(d)
    assert config_to_dict(again) == d
    assert np.array_equal(again.problem.manipulator.theta, arm.theta)


def test_relative_box_orders_a_negative_nominal():
    """A COM coordinate below zero: nominal * (1 -+ r) must still give lower <= upper."""
    arm = urdf.urdf_arm_from(robot="panda")
    names = arm.parameter_names
    neg = [nm for nm in names if nm.startswith("c") and arm.theta[names.index(nm)] < 0]
    assert neg
    box = ParameterBox.relative(arm, 0.1, params=neg)
    assert np.all(box.lo < box.hi)
    c0 = np.array([arm.theta[names.index(nm)] for nm in neg])
    assert np.allclose(box.lo, 1.1 * c0) and np.allclose(box.hi, 0.9 * c0)


def test_every_uncertainty_word_resolves_to_its_intervals():
    d = _cfg()
    d["model"]["offsets"] = [2, 3]
    d["model"]["parameters"].update({"cpz": 0.05})
    d["uncertainty"] = {"mass": [0.1, 0.2, 0.0], "com_absolute": [0.001, 0.002, 0.0], "friction": 0.5,
                        "payload_mass": [0.0, 0.5], "payload_com": [[-0.01, 0.01], [0.0, 0.0], [0.04, 0.06]],
                        "offsets": [0.001, 0.002]}
    cfg = config_from_dict(d)
    box, arm = cfg.problem.box, cfg.problem.manipulator
    iv = {u: (a, b) for u, a, b in zip(box.uncertain_names, box.lo, box.hi, strict=True)}
    th = dict(zip(arm.parameter_names, arm.theta, strict=True))
    assert iv["m1"] == (th["m1"] * 0.9, th["m1"] * 1.1) and iv["m2"] == (th["m2"] * 0.8, th["m2"] * 1.2)
    assert "m3" not in iv                                          # 0 % on link 3
    for i in (1, 2, 3):
        assert iv[f"c{i}x"] == (th[f"c{i}x"] - 0.001, th[f"c{i}x"] + 0.001)
        assert iv[f"c{i}y"] == (th[f"c{i}y"] - 0.002, th[f"c{i}y"] + 0.002)
        assert f"c{i}z" not in iv
        assert iv[f"v{i}"] == (th[f"v{i}"] * 0.5, th[f"v{i}"] * 1.5)
    assert iv["mp"] == (0.0, 0.5) and iv["cpx"] == (-0.01, 0.01) and "cpy" not in iv
    assert iv["cpz"] == (0.04, 0.06)
    assert iv["d2x"] == (-0.001, 0.001) and iv["d3z"] == (-0.002, 0.002)
    assert box.ties == {}
    assert config_to_dict(config_from_dict(cfg.resolved)) == cfg.resolved
    # a payload COM half-width in metres about the nominal
    d["uncertainty"] = {"payload_com": 0.01}
    iv = config_from_dict(d).resolved["uncertainty"]["absolute"]
    assert iv["cpz"] == [0.05 - 0.01, 0.05 + 0.01] and iv["cpx"] == [-0.01, 0.01]


def test_missing_or_unparsable_urdf_file_names_model_urdf(tmp_path):
    d = _cfg(model__robot=None)
    d["model"]["urdf"] = "missing.urdf"
    with pytest.raises(ConfigError, match=r"^model.urdf: expected a readable URDF file"):
        config_from_dict(d, base_dir=tmp_path)
    (tmp_path / "bad.urdf").write_text("<robot name='x'><link name='a'></robot>")
    d["model"]["urdf"] = "bad.urdf"
    with pytest.raises(ConfigError, match=r"^model.urdf: expected a parsable URDF file"):
        config_from_dict(d, base_dir=tmp_path)


def test_parameter_box_sign_rules_of_spatial_names():
    """Products of inertia, COM coordinates and offsets may be negative, a payload mass may be 0,
    a principal-axis moment may not be negative, and a tie factor may have either sign."""
    names = ("m1", "c1x", "I1xx", "I1xy", "mp", "d1x", "g")
    nom = np.array([1.0, -0.1, 0.01, -0.001, 0.0, 0.0, 9.81])
    ok = ParameterBox(names, nom, ("c1x", "I1xx", "mp", "d1x"), [-0.2, 0.009, 0.0, -0.001],
                      [0.0, 0.011, 3.0, 0.001], {"I1xy": ("I1xx", -0.1)})
    assert ok.full(ok.lo)[3] == -0.1 * 0.009
    with pytest.raises(InputError, match=r"box.I1xx: expected a non-negative lower bound"):
        ParameterBox(names, nom, ("I1xx",), [-0.01], [0.01])
    with pytest.raises(InputError, match=r"box.m1: expected a positive lower bound"):
        ParameterBox(names, nom, ("m1",), [0.0], [2.0])
    with pytest.raises(InputError, match=r"box.mp: expected a non-negative lower bound"):
        ParameterBox(names, nom, ("mp",), [-1.0], [2.0])
