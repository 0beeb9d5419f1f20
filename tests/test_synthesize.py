"""Boundary-layer synthesis (rctc.lmi.synthesis.synthesize_controller, rctc synthesize; issue 13).

References: the monotonicity of the certified S_ult in k and phi (rctc.bound.ultimate, module
docstring), the 1-DOF closed form R phi/(k + c phi) (inverted: k = R phi/S - c phi), and the
config's own checks (exit 2 naming the field).
"""
import tomllib

import numpy as np
import pytest

from rctc.bound.ultimate import golden_section
from rctc.cli import main
from rctc.lmi.synthesis import _kappa_min
from rctc.problem.config import config_from_dict, resolve_config_path

LIGHT = resolve_config_path("light-payload")
INERTIA = (0.6517323429120635, 0.6191457257646757, 18.714431057972455)   # light-payload, certified


def test_kappa_min_matches_the_one_dof_closed_form():
    # one joint, m = mu = 2, kv = 3 (c = 6), R = 10, phi = 0.1, S0 = 0: S_ult = min((1 + delta) r,
    # S_all = r) = r with r = R phi/(k + c phi)  =>  k = R phi/S - c phi
    R, phi, c, S = np.array([10.0]), np.array([0.1]), 6.0, 0.05
    bkw = dict(kv=3.0, gamma=1.0, mu0_min=2.0, mu_min=2.0, mu_max=2.0, S0=0.0, e0=[0.0])
    kap = _kappa_min(R, phi, S, bkw, tol=1e-9)
    k_exact = R[0] * phi[0] / S - c * phi[0]
    assert kap * R[0] == pytest.approx(k_exact, rel=1e-6)


def test_kappa_min_monotone_in_phi():
    R = np.array([27.8, 8.4])
    bkw = dict(kv=10.0, gamma=2.0, mu0_min=INERTIA[0], mu_min=INERTIA[1], mu_max=INERTIA[2], S0=0.028,
               e0=[0.01, 0.01])
    ks = [_kappa_min(R, np.full(2, ph), 0.0198, bkw) for ph in (0.0, 0.002, 0.005, 0.01, 0.02)]
    assert ks[0] <= 1.0 + 1e-3                    # the sign law needs k <= R (S -> 0)
    assert all(a <= b for a, b in zip(ks, ks[1:], strict=False))


def test_golden_finds_the_minimum_of_a_parabola():
    x, fx, ev = golden_section(lambda v: (v - 2.5) ** 2, 0.0, 10.0, 30)
    assert abs(x - 2.5) < 1e-4 and len(ev) == 32


def _config(tmp_path, extra: str):
    p = tmp_path / "c.toml"
    p.write_text(LIGHT.read_text() + "\n" + extra)
    return str(p)


@pytest.mark.parametrize("extra,field", [
    ("[controller]\nboundary_layer = -0.1\n[requirements]\ntracking_error = 0.01\n",
     "controller.boundary_layer"),
    ("[controller]\nsample_period = 0.0\n[requirements]\ntracking_error = 0.01\n",
     "controller.sample_period"),
    ("[controller]\nsample_period = -1e-3\n", "controller.sample_period"),
    ("[controller]\ntorque_limit = [100.0, 150.0]\n[requirements]\ntracking_error = 0.01\n",
     "controller.torque_limit[0]"),
    ("[requirements]\ntracking_error = 0.0\n", "requirements.tracking_error"),
    ("", "requirements.tracking_error"),
])
def test_bad_input_is_exit_2_naming_the_field(tmp_path, capsys, extra, field):
    assert main(["synthesize", _config(tmp_path, extra)]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_fragment_round_trips_into_a_config():
    from rctc.lmi.synthesis import ControllerSynthesis
    from rctc.problem.core import Gains
    res = ControllerSynthesis("certified", "", Gains(6.5, 3.25, (219.5, 66.6)), np.array([0.015, 0.015]),
                              np.array([0.01, 0.01]), np.array([500.0, 150.0]), None, sample_period=1e-3)
    frag = tomllib.loads(res.toml_fragment())
    raw = tomllib.loads(LIGHT.read_text())
    raw.update(frag)
    cfg = config_from_dict(raw)
    assert cfg.problem.gains.kv == 3.25 and list(cfg.problem.gains.k) == [219.5, 66.6]
    assert cfg.resolved["controller"] == {"boundary_layer": [0.015, 0.015], "torque_limit": [500.0, 150.0],
                                          "sample_period": 1e-3}


@pytest.mark.slow
def test_light_payload_synthesis_is_recertified(tmp_path):
    from rctc.bound.torque import _TauEval
    from rctc.lmi.synthesis import synthesize_controller
    from rctc.problem.config import load_config
    p = load_config("light-payload").problem
    r = synthesize_controller(p, 0.01, tau_max=[500.0, 150.0], work_budget=2000, kv_iters=2,
                              torque_cells=1000, phi_points=3, inertia=INERTIA)
    assert r.status == "certified"
    assert np.all(r.ultimate.bounds.e_ult <= 0.01) and np.all(r.torque.upper <= [500.0, 150.0])
    assert r.phi[0] > 0
    # the peak torque bound dominates the torque at sampled tube points (an attained value)
    ev = _TauEval(r.ultimate and p.with_gains(r.gains), np.asarray(r.gains.k), r.phi,
                  r.ultimate.bounds.S_all)
    rng = np.random.default_rng(2)
    E, dE = r.ultimate.e_tube, r.ultimate.de_tube
    for _ in range(500):
        z = np.concatenate([[rng.uniform(0, 2)], rng.uniform(-E, E), rng.uniform(-dE, dE)])
        assert np.all(np.abs(ev.point(z)) <= r.torque.upper)


@pytest.mark.slow
def test_cli_synthesize_writes_fragment_plot_and_json(tmp_path, capsys):
    import json
    cfg = _config(tmp_path, "[controller]\ntorque_limit = [500.0, 150.0]\n"
                            "[requirements]\ntracking_error = 0.01\n")
    frag, png, js = tmp_path / "gains.toml", tmp_path / "tradeoff.png", tmp_path / "s.json"
    assert main(["synthesize", cfg, "--work-budget", "2000", "--out", str(frag), "--plot", str(png),
                 "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "[gains]" in out and "boundary_layer" in out
    raw = tomllib.loads(LIGHT.read_text())
    raw.update(tomllib.loads(frag.read_text()))
    c = config_from_dict(raw)                          # the fragment is a valid config
    assert c.resolved["controller"]["torque_limit"] == [500.0, 150.0]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    d = json.loads(js.read_text())
    assert d["status"] == "certified" and max(d["ultimate"]["bounds"]["e_ult"]) <= 0.01
