"""URDF spatial arms (issue 12, model part): rctc's programs against Pinocchio.

References: Pinocchio 3.x/4.x (``crba``, ``nonLinearEffects``, ``computeGeneralizedGravity``,
``rnea``, ``aba``, ``computeCoriolisMatrix``) on a model built from the *same URDF bytes* with the
same perturbed inertias / placements / gravity (``pin.Inertia(m, c, I)``); the Christoffel
symbols from central differences of ``pin.crba``; identities (regressor, ``Mdot - 2C`` skew,
second differences of affine parameters).  The rctc side never calls Pinocchio for dynamics.
"""
import math
import textwrap

import numpy as np
import pinocchio as pin
import pytest
from _pin_urdf import friction, pinocchio_reference

from rctc.errors import InputError
from rctc.model import casadi_functions, load_urdf, urdf_arm, urdf_arm_from
from rctc.model.program import ARB, FLOAT, arb_interval
from rctc.model.urdf import OWN_ROBOTS_DIR

REL = 1e-9


def _perturbed(arm, rng, rel=0.2):
    """theta in a +-rel box about the nominal (offsets: +-2 cm; payload: 0.5..3 kg, COM +-5 cm)."""
    th = arm.theta * (1 + rng.uniform(-rel, rel, arm.theta.shape))
    names = arm.parameter_names
    for k, nm in enumerate(names):
        if nm.startswith("d") and nm[1:-1].isdigit():
            th[k] = rng.uniform(-0.02, 0.02)
        elif nm == "mp":
            th[k] = rng.uniform(0.5, 3.0)
        elif nm in ("cpx", "cpy", "cpz"):
            th[k] = rng.uniform(-0.05, 0.05)
        elif nm[0] in "vp" and nm[1:].isdigit():
            th[k] = rng.uniform(0.5, 2.0)
    return th


def _close(a, b, rel=REL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.max(np.abs(a - b)) <= rel * scale, (np.max(np.abs(a - b)), scale)


def _christoffel_fd(model, data, chain, q, dq, h=1e-6):
    """C_ij = sum_k Gamma_ijk dq_k from central differences of pin.crba."""
    n = len(q)

    def M(x):
        Mx = pin.crba(model, data, chain.pinocchio_q(x))
        return np.triu(Mx) + np.triu(Mx, 1).T

    dM = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dM.append((M(q + e) - M(q - e)) / (2 * h))
    dM = np.array(dM)                      # dM[k, i, j] = d M_ij / d q_k
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(0.5 * (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * dq[k] for k in range(n))
    return C


def _check_against_pinocchio(arm, seed, n_states=3):
    rng = np.random.default_rng(seed)
    n = arm.n
    for _ in range(n_states):
        th = _perturbed(arm, rng)
        model, data = pinocchio_reference(arm, th)
        lo, hi = np.maximum(arm.model.joint_lower, -3.0), np.minimum(arm.model.joint_upper, 3.0)
        q = rng.uniform(lo, hi)
        dq, v, a = rng.uniform(-2, 2, (3, n))
        pq = arm.chain.pinocchio_q(q)
        Mp = pin.crba(model, data, pq)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        M = arm.M(q, th)
        _close(M, Mp)
        assert np.array_equal(M, M.T)
        G = arm.G(q, th)
        _close(G, pin.computeGeneralizedGravity(model, data, pq))
        _close(arm.Cv(q, dq, dq, th) + G, pin.nonLinearEffects(model, data, pq, dq))
        Cp = pin.computeCoriolisMatrix(model, data, pq, dq)
        C = arm.C(q, dq, th)
        _close(C, Cp)
        _close(arm.Cv(q, dq, v, th), Cp @ v)
        # C(q, x) y = C(q, y) x: with C(q, dq) dq = the Coriolis vector this characterises the
        # Christoffel factorisation (Gamma_ijk symmetric in j, k), independently of Pinocchio's C
        _close(arm.Cv(q, dq, v, th), arm.Cv(q, v, dq, th), rel=1e-13)
        F = friction(arm, th, dq)
        _close(arm.F(dq, th), F)
        _close(arm.inverse_dynamics(q, dq, a, th), pin.rnea(model, data, pq, dq, a) + F)
        tau = rng.uniform(-5, 5, n)
        _close(arm.forward_dynamics(q, dq, tau, th), pin.aba(model, data, pq, dq, tau - F))
        # regressor identity  Y pi = M a + C v + G + F
        Y = arm.regressor(q, dq, v, a, th)
        lhs = M @ a + arm.Cv(q, dq, v, th) + G + F
        _close(Y @ arm.base_parameters(th), lhs)
        # Mdot - 2 C skew, Mdot by forward-mode duals over the M program (direction dq), C checked
        # against Pinocchio above: an independent check of both
        Md = arm.Mdot(q, dq, th)
        N = Md - 2 * C
        _close(N + N.T, np.zeros((n, n)))
    return model, data, q, dq


# ----------------------------------------------------------------------------------------------
# against Pinocchio
# ----------------------------------------------------------------------------------------------
def test_arm3_matches_pinocchio():
    arm = urdf_arm_from(robot="arm3", viscous=0.5, coulomb=0.2, payload=True, offsets=(2, 3))
    _check_against_pinocchio(arm, seed=1)


def test_arm3p_prismatic_continuous_unaligned_matches_pinocchio():
    arm = urdf_arm_from(OWN_ROBOTS_DIR / "arm3p.urdf", viscous=[0.1, 0.2, 0.3], payload=True, offsets=(1,))
    kinds = [j.kind for j in arm.chain.joints]
    assert kinds == ["R", "P", "R"] and arm.chain.continuous == (True, False, False)
    assert arm.model.joint_lower[0] == -math.pi and arm.model.joint_upper[0] == math.pi
    assert arm.model.joint_lower[1:] == (-0.2, -2.5)
    _check_against_pinocchio(arm, seed=2)


def test_ur5_matches_pinocchio():
    arm = urdf_arm_from(robot="ur5", viscous=1.0, coulomb=0.5, payload=True, offsets=(2, 4))
    assert arm.n == 6 and arm.chain.tip == "tool0"
    assert arm.chain.joint_names[0] == "shoulder_pan_joint"
    assert arm.model.velocity_limit[0] == 3.15 and arm.model.effort_limit[5] == 28.0
    _check_against_pinocchio(arm, seed=3, n_states=2)


def test_panda_matches_pinocchio():
    arm = urdf_arm_from(robot="panda", viscous=0.3, coulomb=0.4, payload=True, offsets=(3, 5))
    assert arm.n == 7 and arm.chain.tip == "panda_link8"
    assert arm.chain.locked == ("panda_finger_joint1", "panda_finger_joint2")
    with pytest.raises(InputError) as e:      # unlocked fingers branch from the hand
        load_urdf(robot="panda", lock=())
    assert e.value.field == "model.urdf" and "panda_finger_joint2" in str(e.value)
    _check_against_pinocchio(arm, seed=4, n_states=3)


def test_pinocchio_coriolis_is_christoffel_for_spatial_chains():
    # entrywise: C from finite differences of crba (Christoffel symbols) vs rctc's C and Pinocchio's
    arm = urdf_arm_from(robot="ur5")
    rng = np.random.default_rng(5)
    model, data = pinocchio_reference(arm, arm.theta)
    q, dq = rng.uniform(-2, 2, (2, arm.n))
    Cfd = _christoffel_fd(model, data, arm.chain, q, dq)
    _close(arm.C(q, dq), Cfd, rel=1e-6)
    _close(pin.computeCoriolisMatrix(model, data, arm.chain.pinocchio_q(q), dq), Cfd, rel=1e-6)


def test_payload_equals_an_appended_body():
    # a 2 kg point mass at (0.01, -0.02, 0.05) in tool0 vs Pinocchio with that body appended
    arm = urdf_arm_from(robot="ur5", payload=(2.0, (0.01, -0.02, 0.05)))
    bare = urdf_arm_from(robot="ur5")
    model = bare.chain.pinocchio_model()
    frame = model.frames[model.getFrameId("tool0")]
    model.appendBodyToJoint(6, pin.Inertia(2.0, np.array([0.01, -0.02, 0.05]), np.zeros((3, 3))),
                            frame.placement)
    data = model.createData()
    rng = np.random.default_rng(6)
    q, dq, a = rng.uniform(-2, 2, (3, 6))
    _close(arm.inverse_dynamics(q, dq, a), pin.rnea(model, data, q, dq, a))
    Mp = pin.crba(model, data, q)
    _close(arm.M(q), np.triu(Mp) + np.triu(Mp, 1).T)
    assert not np.allclose(arm.M(q), bare.M(q))      # the payload does change M
    _close(arm.with_params(mp=0.0).M(q), bare.M(q))


def test_batched_evaluation_matches_pointwise():
    arm = urdf_arm_from(robot="arm3", viscous=0.5, coulomb=0.2)
    rng = np.random.default_rng(7)
    q, dq, tau = rng.uniform(-1, 1, (3, 4, 5, 3))
    th = np.broadcast_to(arm.theta, (5, len(arm.theta)))
    M = arm.M(q, th)
    ddq = arm.forward_dynamics(q, dq, tau, th)
    assert M.shape == (4, 5, 3, 3) and ddq.shape == (4, 5, 3)
    for i, j in ((0, 0), (3, 4), (2, 1)):
        _close(M[i, j], arm.M(q[i, j]), rel=1e-15)
        _close(ddq[i, j], arm.forward_dynamics(q[i, j], dq[i, j], tau[i, j]), rel=1e-13)
    _close(arm.inverse_dynamics(q, dq, ddq, th), np.broadcast_to(tau, ddq.shape), rel=1e-12)


# ----------------------------------------------------------------------------------------------
# the model interface for program models
# ----------------------------------------------------------------------------------------------
def test_program_model_metadata_and_caching():
    arm = urdf_arm_from(robot="arm3", payload=True, offsets=(3,))
    m = arm.model
    assert m.source == "urdf" and not m.symbolic and m.M is None and m.pi is None
    assert m.n_base == 12 * 3 and m.regressor_theta
    assert m.structure_key == ("urdf", arm.chain.sha256, "tool", (), 3, True, (3,))
    assert arm.parameter_names[:4] == ("m1", "m2", "m3", "c1x")
    assert arm.parameter_names[-8:] == ("mp", "cpx", "cpy", "cpz", "d3x", "d3y", "d3z", "g")
    again = urdf_arm(load_urdf(robot="arm3"), payload=True, offsets=(3,), viscous=2.0)
    assert again.model == m and again.model.dynamics is m.dynamics      # cached per structure
    assert urdf_arm(load_urdf(robot="arm3")).model != m
    with pytest.raises(InputError):
        m.residual()
    # the programs are small: constant folding removes the zeros of aligned axes
    assert m.dynamics.n_ops < 1500
    # deterministic: rebuilding the structure gives the same program text (same bytes -> same program)
    from rctc.model.urdf import _structure

    src = m.dynamics.source, m.regressor_program.source
    _structure.cache_clear()
    rebuilt = urdf_arm(load_urdf(robot="arm3"), payload=True, offsets=(3,)).model
    assert (rebuilt.dynamics.source, rebuilt.regressor_program.source) == src
    assert rebuilt.dynamics is not m.dynamics
    # the part programs (same inputs as dynamics) agree with it
    rng = np.random.default_rng(12)
    x = [*rng.uniform(-1, 1, 12), *arm.theta]
    full = np.array(m.dynamics.run(FLOAT, x), dtype=float)
    parts = np.concatenate([np.array(getattr(m.programs, k).run(FLOAT, x), dtype=float)
                            for k in ("M", "Cv", "G", "F")])
    np.testing.assert_array_equal(full, parts)


def test_casadi_functions_work_for_program_models():
    arm = urdf_arm_from(robot="arm3", viscous=0.5)
    fns = casadi_functions(arm.model)
    rng = np.random.default_rng(8)
    q, dq, tau = rng.uniform(-1, 1, (3, 3))
    _close(np.array(fns.M(q, arm.theta)), arm.M(q), rel=1e-13)
    _close(np.array(fns.C(q, dq, arm.theta)), arm.C(q, dq), rel=1e-13)
    _close(np.array(fns.forward_dynamics(q, dq, tau, arm.theta)).ravel(),
           arm.forward_dynamics(q, dq, tau), rel=1e-12)
    _close(np.array(arm.casadi.G(q)).ravel(), arm.G(q), rel=1e-13)


def test_affine_parameters_have_vanishing_second_differences():
    arm = urdf_arm_from(robot="arm3", viscous=0.5, coulomb=0.2, payload=(1.0, (0.02, 0.0, 0.03)),
                        offsets=(2,))
    names = arm.parameter_names
    aff = arm.model.affine_parameters
    assert set(aff) >= {"m1", "I2xy", "v3", "p1", "mp"} and not set(aff) & {"c1x", "g", "d2x", "cpx"}
    rng = np.random.default_rng(9)
    q, dq, v, a = rng.uniform(-1, 1, (4, 3))

    def resid(th):
        return (arm.M(q, th) @ a + arm.Cv(q, dq, v, th) + arm.G(q, th) + arm.F(dq, th))

    th0 = arm.theta
    idx = [names.index(x) for x in aff]

    def second_difference(i, j, s=0.7, t=0.3):
        e_i, e_j = np.zeros(len(th0)), np.zeros(len(th0))
        e_i[i], e_j[j] = s, t
        return resid(th0 + e_i + e_j) - resid(th0 + e_i) - resid(th0 + e_j) + resid(th0)

    for _ in range(30):
        i, j = rng.choice(idx, 2)
        assert np.max(np.abs(second_difference(i, j))) < 1e-12
    # the others are not affine jointly with the masses: the claim is not vacuous
    for nm, partner in (("c1x", "c1x"), ("g", "m2"), ("d2x", "m3"), ("cpx", "mp")):
        d = second_difference(names.index(nm), names.index(partner), 0.05, 0.05)
        assert np.max(np.abs(d)) > 1e-6, nm


def test_arb_backend_encloses_the_float_value():
    arm = urdf_arm_from(robot="ur5", viscous=1.0, coulomb=0.5, payload=(1.0, (0.0, 0.0, 0.05)))
    rng = np.random.default_rng(10)
    q, dq, v = rng.uniform(-1, 1, (3, arm.n))
    th = arm.theta
    flt = arm.model.evaluate(q, dq, v, th)
    ab = arm.model.evaluate([arb_interval(x, x) for x in q], [arb_interval(x, x) for x in dq],
                            [arb_interval(x, x) for x in v], [arb_interval(x, x) for x in th],
                            sign=[ARB.arb(float(s)) for s in np.sign(dq)], backend=ARB)
    for fpart, apart in zip(flt, ab, strict=True):
        for f_row, a_row in zip(fpart, apart, strict=True):
            for f, x in zip(np.ravel(f_row), np.ravel(a_row) if isinstance(a_row, list) else [a_row],
                            strict=True):
                x = ARB.arb(x) if not isinstance(x, ARB.arb) else x
                # the float value is within rounding of the enclosure (float evaluation rounds)
                assert x.rad() < 1e-9 * max(1.0, abs(float(x.mid())))
                assert abs(float(x.mid()) - float(f)) <= 1e-12 * max(1.0, abs(float(f))) + float(x.rad())


def test_arb_backend_encloses_random_points_of_an_interval_box():
    # a rigorous enclosure over a small q box contains the float values at points inside it
    arm = urdf_arm_from(robot="arm3", viscous=0.5)
    rng = np.random.default_rng(11)
    q0, dq, v = rng.uniform(-1, 1, (3, 3))
    r = 1e-3
    box = [arb_interval(x - r, x + r) for x in q0]
    n = arm.n
    out = arm.model.dynamics.run(ARB, [*box, *[ARB.arb(x) for x in dq], *[ARB.arb(x) for x in v],
                                       *[ARB.arb(float(s)) for s in np.sign(dq)],
                                       *[ARB.arb(x) for x in arm.theta]])
    for _ in range(20):
        q = q0 + rng.uniform(-r, r, 3)
        vals = arm.model.dynamics.run(FLOAT, [*q, *dq, *v, *np.sign(dq), *arm.theta])
        for x, f in zip(out, vals, strict=True):
            x = x if isinstance(x, ARB.arb) else ARB.arb(x)
            assert x.contains(ARB.arb(float(f))) or abs(float(x.mid()) - f) <= float(x.rad()) + 1e-12
    assert len(out) == n * n + 3 * n


# ----------------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------------
_LINK = "<link name='{0}'><inertial><mass value='1'/><inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' " \
        "iyz='0' izz='0.1'/></inertial></link>"


def _joint(name, parent, child, kind="revolute"):
    lim = "<limit lower='-1' upper='1' effort='1' velocity='1'/>" if kind in ("revolute", "prismatic") else ""
    return (f"<joint name='{name}' type='{kind}'><parent link='{parent}'/><child link='{child}'/>"
            f"<origin xyz='0 0 0.1'/><axis xyz='0 0 1'/>{lim}</joint>")


def _write(tmp_path, body, name="bad.urdf"):
    p = tmp_path / name
    p.write_text(f"<robot name='x'>{body}</robot>")
    return p


def _one_line_error(exc_info, field):
    err = exc_info.value
    assert err.field == field, str(err)
    assert "\n" not in str(err)


def test_bad_urdf_inputs(tmp_path, capfd):
    with pytest.raises(InputError) as e:
        load_urdf(tmp_path / "missing.urdf")
    _one_line_error(e, "model.urdf")
    bad = tmp_path / "malformed.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint ")
    with pytest.raises(InputError) as e:
        load_urdf(bad)
    _one_line_error(e, "model.urdf")
    assert "XML" in str(e.value)                   # urdfdom's message, captured, on one line
    assert "XML_ERROR" not in capfd.readouterr().err   # nothing leaked to stderr
    links = "".join(_LINK.format(x) for x in "abcd")
    branch = _write(tmp_path, links + _joint("j1", "a", "b") + _joint("j2", "b", "c")
                    + _joint("j3", "b", "d"))
    with pytest.raises(InputError) as e:
        load_urdf(branch)
    _one_line_error(e, "model.urdf")
    assert "'j3'" in str(e.value) and "'j1'" in str(e.value)   # j3 hangs on j1's body, like j2
    # locking the other branch makes it a chain
    assert load_urdf(branch, lock=["j3"]).n == 2
    assert load_urdf(branch, lock="j3") == load_urdf(branch, lock=("j3", "j3"))   # canonical: sorted, unique
    links3 = "".join(_LINK.format(x) for x in "abc")
    floating = _write(tmp_path, links3 + _joint("j1", "a", "b", "floating") + _joint("j2", "b", "c"))
    with pytest.raises(InputError) as e:
        load_urdf(floating)
    _one_line_error(e, "model.urdf")
    assert "'j1'" in str(e.value) and "FreeFlyer" in str(e.value)
    planar = _write(tmp_path, links3[:-len(_LINK.format("c"))] + _joint("j1", "a", "b", "planar"))
    with pytest.raises(InputError) as e:
        load_urdf(planar)
    _one_line_error(e, "model.urdf")
    with pytest.raises(InputError) as e:
        load_urdf(robot="arm3", tip="no_such_frame")
    _one_line_error(e, "model.tip")
    with pytest.raises(InputError) as e:
        load_urdf(robot="arm3", tip="link1")      # a frame of an earlier joint
    _one_line_error(e, "model.tip")
    with pytest.raises(InputError) as e:
        load_urdf(robot="kuka_iiwa_unknown")
    _one_line_error(e, "model.robot")
    with pytest.raises(InputError) as e:
        load_urdf(robot="arm3", lock=["nope"])
    _one_line_error(e, "model.lock")
    with pytest.raises(InputError) as e:
        load_urdf()
    _one_line_error(e, "model.urdf")
    with pytest.raises(InputError) as e:
        load_urdf(42)
    _one_line_error(e, "model.urdf")
    with pytest.raises(InputError) as e:
        urdf_arm_from(robot="arm3", offsets=(4,))
    _one_line_error(e, "model.offsets")


def test_sha256_is_of_the_parsed_bytes(tmp_path):
    import hashlib

    src = (OWN_ROBOTS_DIR / "arm3.urdf").read_bytes()
    p = tmp_path / "copy.urdf"
    p.write_bytes(src)
    a, b = load_urdf(p, tip="tool"), load_urdf(robot="arm3")
    assert a.sha256 == b.sha256 == hashlib.sha256(src).hexdigest() and a == b
    p.write_bytes(src.replace(b'<mass value="1.3"/>', b'<mass value="1.4"/>'))
    c = load_urdf(p)
    assert c.sha256 != a.sha256 and c.masses[2] == 1.4 and a.masses[2] == 1.3
    # what is written is parsed: the default tip frame of a file is the last joint's frame
    t = textwrap.dedent("""
        <robot name='t'><link name='a'/><link name='b'><inertial><mass value='2'/>
        <inertia ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' izz='0.1'/></inertial></link>
        <joint name='only' type='continuous'><parent link='a'/><child link='b'/><axis xyz='0 1 0'/></joint>
        </robot>""")
    (tmp_path / "t.urdf").write_text(t)
    ch = load_urdf(tmp_path / "t.urdf")
    assert ch.tip == "only" and ch.continuous == (True,) and ch.lower == (-math.inf,)
    assert urdf_arm(ch).model.joint_lower == (-math.pi,) and urdf_arm(ch).model.joint_upper == (math.pi,)


# ----------------------------------------------------------------------------------------------
# sampled property checks for program models
# ----------------------------------------------------------------------------------------------
def test_program_properties_pass_and_can_fail():
    from rctc.model.program_properties import check_program_properties

    arm = urdf_arm_from(robot="ur5", viscous=1.0, coulomb=0.5, payload=(1.0, (0.0, 0.0, 0.1)), offsets=(3,))
    rep = check_program_properties(arm, n_samples=50, rng=1)
    assert rep.ok, rep.to_markdown()
    assert rep["mass_matrix_spd"].numbers["min_eigenvalue"] > 0
    assert rep["skew_symmetry"].numbers["max_rel_error"] < 1e-12
    # a non-physical inertia (negative I6xx) makes M indefinite somewhere: found and reported
    bad = arm.params(I6xx=-1.0)
    res = check_program_properties(arm, theta=bad, n_samples=50, rng=1)["mass_matrix_spd"]
    assert res.status == "failed" and res.counterexample["theta"][arm.parameter_names.index("I6xx")] == -1.0

    class WrongC:   # a C that is not the Christoffel one (scaled): Mdot - 2C is not skew
        def __init__(self, inner):
            self._a = inner

        def __getattr__(self, k):
            return getattr(self._a, k)

        def C(self, q, dq, theta=None):
            return 1.01 * self._a.C(q, dq, theta)

    res = check_program_properties(WrongC(arm), n_samples=20, rng=2)["skew_symmetry"]
    assert res.status == "failed" and res.numbers["max_rel_error"] > 1e-4


def test_closed_forms_pendulum_and_vertical_slider(tmp_path):
    # 1-DOF pendulum about x with COM (0, 0, l): P = m g l cos q, so G = -m g l sin q and
    # M = Ixx + m l^2 (parallel axis); a vertical slider: M = m, G = m g, C = 0
    m, l, Ixx = 2.5, 0.4, 0.03
    pend = (f"<robot name='p'><link name='a'/><link name='b'><inertial><origin xyz='0 0 {l}'/>"
            f"<mass value='{m}'/><inertia ixx='{Ixx}' ixy='0' ixz='0' iyy='0.02' iyz='0' izz='0.01'/>"
            "</inertial></link><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
            "<axis xyz='1 0 0'/><limit lower='-3' upper='3' effort='1' velocity='1'/></joint></robot>")
    (tmp_path / "p.urdf").write_text(pend)
    arm = urdf_arm_from(tmp_path / "p.urdf", gravity=9.81)
    for q in (-2.0, 0.3, 1.1):
        assert arm.M([q])[0, 0] == pytest.approx(Ixx + m * l * l, rel=1e-14)
        assert arm.G([q])[0] == pytest.approx(-m * 9.81 * l * math.sin(q), rel=1e-13, abs=1e-15)
        assert arm.Cv([q], [1.3], [0.7])[0] == 0.0        # 1-DOF: C = dM/dq / 2 = 0
    slider = pend.replace("type='revolute'", "type='prismatic'").replace("xyz='1 0 0'", "xyz='0 0 1'")
    (tmp_path / "s.urdf").write_text(slider)
    arm = urdf_arm_from(tmp_path / "s.urdf", gravity=9.81, viscous=0.5, coulomb=0.25)
    assert arm.M([0.2])[0, 0] == pytest.approx(m, rel=1e-15)
    assert arm.G([0.2])[0] == pytest.approx(m * 9.81, rel=1e-15)
    assert arm.inverse_dynamics([0.2], [-2.0], [1.5])[0] == pytest.approx(
        m * 1.5 + m * 9.81 + 0.5 * -2.0 - 0.25, rel=1e-14)


def _tampered(arm, factor):
    """``arm`` with its C v outputs scaled by ``factor`` (re-recorded on a tape)."""
    import dataclasses
    from types import SimpleNamespace

    from rctc.model.tape import Tape

    m = arm.model
    tp = Tape(m.dynamics.n_inputs)
    out = m.dynamics.run(tp.backend(), list(tp.inputs))
    n = arm.n
    out = out[:n * n] + [factor * x for x in out[n * n:n * n + n]] + out[n * n + n:]
    model = dataclasses.replace(m, dynamics=tp.program(out))
    return SimpleNamespace(model=model, n=n, theta=arm.theta, chain=arm.chain, name="tampered")


@pytest.mark.slow
def test_exact_identities_of_the_programs_arm3_with_payload_and_offsets():
    from rctc.model.program_properties import prove_program_identities

    arm = urdf_arm_from(robot="arm3", viscous=1.0, coulomb=0.5, payload=True, offsets=(2,))
    rep = prove_program_identities(arm)
    assert rep.ok and {r.status for r in rep.results} == {"proved"}, rep.to_markdown()


def test_exact_identities_of_the_programs():
    # exact: rational polynomial identities in sin/cos (mod s^2 + c^2 = 1), all theta symbolic
    from rctc.model.program_properties import prove_program_identities

    arm = urdf_arm_from(robot="arm3p")          # continuous, unaligned prismatic and revolute axes
    rep = prove_program_identities(arm)
    assert rep.ok and {r.status for r in rep.results} == {"proved"}, rep.to_markdown()
    # a C v off by a factor 1 + 2^-40 is caught exactly (not within a tolerance)
    bad = prove_program_identities(_tampered(arm, 1 + 2.0 ** -40))
    assert bad["skew_symmetry"].status == "failed" and bad["regressor_identity"].status == "failed"
    assert bad["christoffel_symmetry"].status == "proved"      # a scaled bilinear form stays symmetric
    small = prove_program_identities(arm, max_terms=1000)
    assert {r.status for r in small.results} == {"inconclusive"} and not small.ok


def test_rigid_rotation_and_unit_axis_are_exact_and_close():
    # R^T R = I and |a| = 1 exactly in rationals, within a few ulps of the floats; including
    # half-turns (where the plain Cayley map breaks down) and coordinate axes (kept exactly)
    from rctc.model.spatial import rigid_rotation, unit_axis

    rng = np.random.default_rng(13)
    rots = [pin.rpy.rpyToMatrix(*rng.uniform(-math.pi, math.pi, 3)) for _ in range(20)]
    for ax in (np.array([1.0, 1.0, 0.0]), rng.normal(size=3)):
        ax = ax / np.linalg.norm(ax)
        rots.append(pin.AngleAxis(math.pi, ax).matrix())            # half-turns
        rots.append(pin.AngleAxis(math.pi - 1e-9, ax).matrix())
    for R in rots:
        X = rigid_rotation(R)
        assert all(sum(X[m][i] * X[m][j] for m in range(3)) == (1 if i == j else 0)
                   for i in range(3) for j in range(3))
        det = (X[0][0] * (X[1][1] * X[2][2] - X[1][2] * X[2][1])
               - X[0][1] * (X[1][0] * X[2][2] - X[1][2] * X[2][0])
               + X[0][2] * (X[1][0] * X[2][1] - X[1][1] * X[2][0]))
        assert det == 1
        assert np.max(np.abs(np.array(X, dtype=float) - R)) < 2e-15
    assert rigid_rotation(np.eye(3)) == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    for a in ([0, 0.6, 0.8], [0.48, 0.6, -0.64], list(rng.normal(size=3))):
        a = np.array(a) / np.linalg.norm(a)
        u = unit_axis(a)
        assert sum(x * x for x in u) == 1 and np.max(np.abs(np.array(u, dtype=float) - a)) < 1e-15
    for e in np.eye(3):
        assert unit_axis(e) == list(e) and unit_axis(-e) == list(-e)
