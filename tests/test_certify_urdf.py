"""Certificates of URDF arms (issue 12): the verifier's own Pinocchio path
(:mod:`rctc.certificate.independent_spatial`), the ``urdf`` verify check (the URDF re-read and
hash-checked), end to end certify -> verify -> report.

References: Pinocchio's ``crba`` / ``computeCoriolisMatrix`` / ``computeGeneralizedGravity`` /
``rnea`` on the verifier's own parse of the URDF bytes, against rctc's straight-line programs
(``SpatialArm.M/C/G/F``, never Pinocchio) -- two code paths that must agree to 1e-9; the complete
mismatch of DESIGN.md ("Closed loop"); SHA-256 of the file bytes.
"""
import ast
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rctc.certificate import independent_spatial as isp
from rctc.certificate.verify import urdf as urdf_check
from rctc.certificate.verify.context import Context, Fail
from rctc.errors import InputError
from rctc.problem.config import config_from_dict, load_config

ROOT = Path(__file__).resolve().parents[1]
ARM3_URDF = ROOT / "rctc" / "robots" / "arm3.urdf"
ARM3_TOML = ROOT / "rctc" / "examples" / "arm3.toml"


def test_independent_spatial_imports_nothing_of_the_generator():
    """The verifier's URDF path may not use rctc.model / rctc.bound / rctc.problem (AST scan)."""
    src = (ROOT / "rctc" / "certificate" / "independent_spatial.py").read_text()
    bad = []
    for node in ast.walk(ast.parse(src)):
        mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        bad += [m for m in mods if m.split(".")[:2] in (["rctc", "model"], ["rctc", "bound"],
                                                        ["rctc", "problem"])]
    assert bad == []
    # and the scanner can fail
    assert any(isinstance(n, ast.ImportFrom) and n.module == "rctc.model.urdf"
               for n in ast.walk(ast.parse("from rctc.model.urdf import load_urdf\n")))


def _rho_program(arm, cfg, th_full, t, e, de, sigma, tau):
    """The complete mismatch from rctc's programs (SpatialArm numeric methods; no Pinocchio)."""
    tr = cfg.problem.trajectory
    qd, dqd, ddqd = (np.asarray(f(np.array([t]))[0], float) for f in (tr.q_d, tr.dq_d, tr.ddq_d))
    g = cfg.resolved["gains"]["kp"] / cfg.resolved["gains"]["kv"]
    q, dq = qd + e, dqd + de
    dqr, ddqr = dqd - g * e, ddqd - g * de
    th0 = arm.theta

    def part(th, a, v):
        names = arm.parameter_names
        vv = np.array([th[names.index(f"v{i}")] for i in range(1, arm.n + 1)])
        pp = np.array([th[names.index(f"p{i}")] for i in range(1, arm.n + 1)])
        return arm.M(q, th) @ a + arm.C(q, dq, th) @ v + arm.G(q, th) + vv * dq + pp * sigma

    return part(th_full, ddqr, dqr) + tau - part(th0, ddqd, dq)


def test_pinocchio_rho_equals_the_program_rho_on_arm3():
    """rho with Pinocchio on the re-read URDF (ties, payload, friction, nominal model) equals rho
    from rctc's programs at random points of box x time x tube, to 1e-9 relative."""
    cfg = load_config(ARM3_TOML)
    c, arm, box = cfg.resolved, cfg.problem.manipulator, cfg.problem.box
    rng = np.random.default_rng(12)
    t0, t1 = c["trajectory"]["t_range"]
    for x in box.sample(rng, 6):
        th = box.full(x)
        t = float(rng.uniform(t0, t1))
        e, de = rng.uniform(-0.05, 0.05, (2, arm.n))
        sigma = rng.choice([-1.0, 1.0], arm.n)
        tau = rng.uniform(-0.2, 0.2, arm.n)
        ref = _rho_program(arm, cfg, th, t, e, de, sigma, tau)
        got = isp.rho_at(c, dict(zip(box.uncertain_names, x, strict=True)), t, e, de, sigma, tau)
        assert np.max(np.abs(got - ref)) <= 1e-9 * max(1.0, np.max(np.abs(ref))), (got, ref)
        # mass matrix alone (the inertia check's witness re-evaluation)
        q = rng.uniform(-1, 1, arm.n)
        M = isp.mass_matrix(c, q, dict(zip(box.uncertain_names, x, strict=True)))
        assert np.allclose(M, arm.M(q, th), rtol=1e-12, atol=1e-14)


def test_sampled_properties_with_pinocchio():
    """M SPD and dM/dt - 2C skew (central differences of crba) at seeded samples: tiny residual;
    a C that is not Christoffel's (2x) would leave a residual of order |C|."""
    c = load_config(ARM3_TOML).resolved
    r = isp.sampled_properties(c, n_samples=16, seed=3)
    assert r["min_eigenvalue"] > 0 and r["max_skew_residual"] < 1e-6


def _copy_arm3(tmp_path: Path) -> Path:
    shutil.copy(ARM3_URDF, tmp_path / "arm3.urdf")
    text = ARM3_TOML.read_text().replace('robot = "arm3"', 'urdf = "arm3.urdf"\ntip = "tool"')
    assert 'urdf = "arm3.urdf"' in text     # the file next to the config (a relative path)
    (tmp_path / "arm3.toml").write_text(text)
    return tmp_path / "arm3.toml"


def _tamper(urdf: Path) -> None:
    """Change one digit of one inertia value (ixx of the first <inertia> element)."""
    text = urdf.read_text()
    i = text.index("ixx=\"") + len("ixx=\"")
    j = next(k for k in range(i, i + 20) if text[k].isdigit() and text[k] not in "0")
    urdf.write_text(text[:j] + str((int(text[j]) % 9) + 1) + text[j + 1:])
    assert urdf.read_text() != text


def test_urdf_check_passes_then_fails_after_one_digit_changes(tmp_path):
    """The recorded sha256 is re-checked on the file found next to the certificate; one changed
    inertia digit makes the ``urdf`` check fail naming the field and the file, and the config
    re-validation fail naming model.urdf."""
    cfg = load_config(_copy_arm3(tmp_path))
    c = cfg.resolved
    assert c["model"]["urdf"] == "arm3.urdf"
    ctx = Context({"config": c}, base_dirs=(str(tmp_path),))
    assert "sha256" in urdf_check.check(ctx) and "3 joints" in urdf_check.check(ctx)
    assert urdf_check.urdf_base(ctx) == str(tmp_path)
    _tamper(tmp_path / "arm3.urdf")
    isp._pin_arm_cached.cache_clear()
    with pytest.raises(Fail, match=r"config\.model\.sha256: the URDF file .*arm3\.urdf.* differs"):
        urdf_check.check(Context({"config": c}, base_dirs=(str(tmp_path),)))
    with pytest.raises(InputError, match="model.urdf"):
        config_from_dict(c, base_dir=tmp_path)
    # not found at all: the field names the path
    with pytest.raises(Fail, match=r"config\.model\.urdf: the URDF file 'arm3\.urdf' was not found"):
        urdf_check.check(Context({"config": c}, base_dirs=(str(tmp_path / "nowhere"),)))


def test_urdf_check_refuses_a_wrong_joint_order(tmp_path):
    c = json.loads(json.dumps(load_config(ARM3_TOML).resolved))
    c["model"]["joints"] = ["shoulder", "yaw", "elbow"]
    with pytest.raises(Fail, match=r"config\.model\.joints"):
        urdf_check.check(Context({"config": c}))


@pytest.mark.slow
def test_arm3_certify_verify_report_and_tamper(tmp_path):
    """End to end on arm3 with a relative URDF path (certificate next to the URDF): certify ->
    verify VALID (the partition re-checked rigorously by the verifier's own spatial formulation in
    arb, rctc.certificate.independent_spatial_rigorous) -> report with the URDF section; then one
    inertia digit of the URDF changes -> verify INVALID naming model.urdf.  (Minutes on a loaded
    2-core machine: the inertia step.)"""
    from rctc.certificate import certify, verify_certificate
    toml = _copy_arm3(tmp_path)
    cfg = load_config(toml, overrides=["simulation.enabled=false"])
    cert = certify(cfg, out_dir=tmp_path)
    assert cert.data["verdict"] == "certified", cert.data["reasons"]
    d = json.loads((tmp_path / "certificate.json").read_text())
    assert d["config"]["model"]["sha256"] == cfg.resolved["model"]["sha256"]
    res = verify_certificate(d, base_dir=tmp_path)
    assert res.valid, res.message
    msgs = {ch["name"]: ch["message"] for ch in res.checks}
    assert "the verifier's own spatial formulation in arb" in msgs["upper_bounds"]
    assert "Pinocchio" in msgs["witnesses"] and "sha256" in msgs["urdf"]
    md = (tmp_path / "report.md").read_text()
    assert "INVALID" not in md and "URDF sha256" in md and d["config"]["model"]["sha256"] in md
    assert "Worst cases (witnesses" in md and "1: yaw, 2: shoulder, 3: elbow" in md
    _tamper(tmp_path / "arm3.urdf")
    isp._pin_arm_cached.cache_clear()
    bad = verify_certificate(d, base_dir=tmp_path)
    assert not bad.valid
    first = bad.first_failure
    assert first["name"] == "config" and "model.urdf" in first["message"], first
