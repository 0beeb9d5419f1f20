"""Tests of the proof audit (rctc.audit; the paper's checks in rctc.papers.ahmed_robust_ctc.findings):
the identities the corrected proof rests on, the failing printed steps,
and the numbers (paper: Ahmed, Mary, Jasim, Section 4, eqs. 8-35; Section 5).

References used below:
- hand derivation (DESIGN.md): with e = q - q_d, S = gamma e + de, u_ro = -k sign(S), kp = gamma kv,
  dV/dt = -kv S^T M0 S - sum_i (k_i |S_i| + rho_i S_i), rho including tau_d;
- closed forms: gamma = kp/kv = 5/3 (Section 5 gains), e-folding 1/gamma = 0.6 s,
  1 % time ln(100)/gamma, e(0.06)/e(0) = exp(-0.1);
- eq. (37) printed C: S^T (dM/dt - 2C) S at q2 = pi/2, dq = (0, 1), S = (1, 0) equals 6 m2 l1 l2
  (hand computation: dM11/dt = -2 h dq2, C11 = -4 h dq2 with h = m2 l1 l2 sin q2).
"""
import argparse
import json
import math
import re

import numpy as np
import pytest
import sympy as sp

from rctc import InputError
from rctc.audit import (
    STATUSES,
    Finding,
    FindingRegistry,
    ProofWorkspace,
    christoffel_skew,
    format_table,
    reaching_time_derivation,
    recheck,
    render_markdown,
)
from rctc.lmi import inertia_bounds
from rctc.model.planar import derive_dynamics, paper_arm
from rctc.papers.ahmed_robust_ctc.findings import audit_proof, printed_coriolis_matrix


@pytest.fixture(scope="module")
def audit2():
    return audit_proof(2)


# ---------------------------------------------------------------------------------------------
# identities of the corrected proof, re-run here from the workspace (independent of audit_proof)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3])
def test_vdot_minus_corrected_expression_is_zero(n):
    W = ProofWorkspace(n)
    # corrected law u_ro = -k sign(S), eq. (30) imposed, rho with tau_d
    assert W.reduce(W.vdot() - W.vdot_corrected(), -1, eq30=True) == 0
    # printed law u_ro = +k sign(S): the difference is exactly 2 sum_i k_i sign(S_i) S_i (nonzero)
    res = W.reduce(W.vdot() - W.vdot_corrected(), 1, eq30=True)
    expected = W.reduce(2 * sum(W.k[i] * W.sigma[i] * W.S[i] for i in range(n)), 1, eq30=True)
    assert res != 0
    assert sp.expand(res - expected) == 0


def test_vdot_without_eq30_leaves_cross_term():
    W = ProofWorkspace(2)
    res = W.reduce(W.vdot() - W.vdot_corrected(), -1, eq30=False)
    cross = -(W.kp - W.gamma * W.kv) * W.dot(W.S, W.M0 * W.e)
    assert res != 0
    assert sp.expand(res - W.reduce(cross, -1)) == 0


def test_closed_loop_needs_tau_d_in_rho():
    W = ProofWorkspace(2)
    lhs = W.M * W.dS + W.C * W.S
    full = W.reduce(lhs - (-W.kv * W.M0 * W.S - W.k_sign_S - W.rho), -1, eq30=True)
    assert all(x == 0 for x in full)
    printed = W.reduce(lhs - (-W.kv * W.M0 * W.S - W.k_sign_S - W.rho_printed), -1, eq30=True)
    assert any(x != 0 for x in printed)
    assert all(sp.expand(a - b) == 0 for a, b in zip(printed, W.reduce(-W.tau_d, -1, eq30=True), strict=True))


def test_rho_is_not_zero_for_an_exact_model():
    W = ProofWorkspace(2)
    sub = {}
    for i in range(2):
        sub.update({W.F0[i]: W.F[i], W.G0[i]: W.G[i], W.tau_d[i]: 0})
        for j in range(2):
            sub.update({W.M0[i, j]: W.M[i, j], W.C0[i, j]: W.C[i, j]})
    r = (W.rho.subs(sub) - (-W.gamma * W.M * W.de - W.C * W.S)).applyfunc(sp.expand)
    assert all(x == 0 for x in r)


def test_sliding_variable_sign_eq16():
    W = ProofWorkspace(2)
    assert all(sp.expand(x) == 0 for x in W.S - (W.dq - W.dq_r))          # derived S = dq - dq_r
    r = (W.S - (W.dq_r - W.dq)).applyfunc(sp.expand)                       # printed reading
    assert all(sp.expand(a - 2 * b) == 0 for a, b in zip(r, W.S, strict=True)) and any(x != 0 for x in r)


@pytest.mark.parametrize("n", [2, 3])
def test_christoffel_factorisation_is_skew(n):
    res = christoffel_skew(derive_dynamics(n))
    assert res["skew"] and res["quadratic_form_zero"]
    assert res["seconds"] < 60.0


def test_printed_coriolis_matrix_is_not_skew():
    sd = derive_dynamics(2)
    Mp, Cp = printed_coriolis_matrix(sd)
    Mdot = sp.Matrix(2, 2, lambda i, j: sum(sp.diff(Mp[i, j], sd.q[k]) * sd.dq[k] for k in range(2)))
    x = sp.Matrix([1, 0])
    val = (x.T * (Mdot - 2 * Cp) * x)[0, 0]
    val = val.subs({sd.q[1]: sp.pi / 2, sd.dq[0]: 0, sd.dq[1]: 1})
    m2, l1, l2 = sd.sym("m2"), sd.sym("l1"), sd.sym("l2")
    assert sp.simplify(val - 6 * m2 * l1 * l2) == 0
    # paper arm: 6 * 2 * 1.1 * 0.8 = 10.56
    assert float(val.subs({m2: 2, l1: sp.Rational(11, 10), l2: sp.Rational(4, 5)})) == pytest.approx(10.56,
                                                                                                    rel=1e-12)


def test_printed_eq37_entries_as_printed():
    """Eq. (37) entry by entry, as printed in the paper (Section 5): C11 = -2 b dq2, C12 = -z dq2,
    C21 = b dq1, C22 = 0 with b = 2 m2 l1 l2 sin q2, z = m1 l1 l2 sin q2; A22 = m2 l2^2; and the
    paper arm's A11 at q2 = 0: 10 * 1.1^2 + 2 (1.1^2 + 0.8^2 + 2 * 1.1 * 0.8) = 19.32 kg m^2."""
    sd = derive_dynamics(2)
    Mp, Cp = printed_coriolis_matrix(sd)
    m1, m2, l1, l2 = (sd.sym(s) for s in ("m1", "m2", "l1", "l2"))
    s2, (dq1, dq2) = sp.sin(sd.q[1]), sd.dq
    expected_C = sp.Matrix([[-4 * m2 * l1 * l2 * s2 * dq2, -m1 * l1 * l2 * s2 * dq2],
                            [2 * m2 * l1 * l2 * s2 * dq1, 0]])
    assert all(sp.expand(x) == 0 for x in Cp - expected_C)
    assert sp.expand(Mp[1, 1] - m2 * l2 ** 2) == 0
    a11 = Mp[0, 0].subs({m1: 10, m2: 2, l1: sp.Rational(11, 10), l2: sp.Rational(4, 5), sd.q[1]: 0})
    assert a11 == sp.Rational(1932, 100)


# ---------------------------------------------------------------------------------------------
# numeric cross-check on the compiled model (no SymPy workspace involved)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_vdot_identity_numerically_on_the_paper_arm(sign):
    """dV/dt from forward dynamics + finite-difference dM/dt equals the corrected expression."""
    arm = paper_arm()
    rng = np.random.default_rng(20261212)
    kp, kv, k = 5.0, 3.0, np.array([15.0, 7.0])
    gam = kp / kv
    th0 = arm.theta
    for _ in range(20):
        th = th0 * rng.uniform(0.85, 1.15, th0.shape)
        th[arm.parameter_names.index("lc1")] = th[arm.parameter_names.index("l1")]
        th[arm.parameter_names.index("lc2")] = th[arm.parameter_names.index("l2")]
        th[-1] = 9.81
        q, dq = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        qd, dqd, ddqd = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-5, 5, 2)
        tau_d = rng.uniform(-1, 1, 2)
        e, de = q - qd, dq - dqd
        S = gam * e + de
        dq_r, ddq_r = dqd - gam * e, ddqd - gam * de
        M0, C0 = arm.M(q, th0), arm.C(q, dq, th0)
        u = M0 @ (ddqd - kp * e - kv * de) + C0 @ dq + arm.F(dq, th0) + arm.G(q, th0) + sign * k * np.sign(S)
        ddq = arm.forward_dynamics(q, dq, u - tau_d, th)          # plant (1): M ddq + ... + tau_d = tau
        M = arm.M(q, th)
        h = 1e-6
        Mdot = (arm.M(q + h * dq, th) - arm.M(q - h * dq, th)) / (2 * h)
        dS = ddq - ddq_r
        vdot = S @ M @ dS + 0.5 * S @ Mdot @ S
        rho = (M @ ddq_r + arm.C(q, dq, th) @ dq_r + arm.F(dq, th) + arm.G(q, th) + tau_d
               - (M0 @ ddqd + C0 @ dq + arm.F(dq, th0) + arm.G(q, th0)))
        expected = -kv * S @ M0 @ S + sign * np.sum(k * np.abs(S)) - S @ rho
        assert vdot == pytest.approx(expected, rel=1e-6, abs=1e-6)


# ---------------------------------------------------------------------------------------------
# the audit result
# ---------------------------------------------------------------------------------------------
EXPECTED_STATUS = {  # from the hand derivation in DESIGN.md / issue 3
    "10": "fails", "13": "fails", "15": "holds", "16": "fails", "17": "fails", "19": "holds",
    "20": "conditional", "21": "fails", "23": "fails", "24": "fails", "26": "fails", "27": "fails",
    "30": "holds", "31": "fails", "32": "fails", "33": "fails", "34 (k > rho)": "conditional",
    "34": "fails", "35": "conditional", "Thm 1": "conditional", "Sec. 5": "fails", "37": "fails",
}


def test_audit_statuses_n2(audit2):
    got = {f.equation: f.status for f in audit2.findings}
    for eq, st in EXPECTED_STATUS.items():
        assert got[eq] == st, eq
    assert all(f.status in STATUSES for f in audit2.findings)
    assert audit2.corrected_proof_verified, [k for k, v in audit2.identities.items() if not v]


def test_every_failing_step_has_a_nonzero_residual_or_counterexample(audit2):
    for f in audit2.findings:
        if f.status == "fails":
            assert f.corrected, f.equation
            assert f.residual_expr is not None or f.counterexample, f.equation
            if f.residual_expr is not None:
                assert sp.expand(f.residual_expr) != 0, f.equation
                assert f.residual_text == sp.sstr(f.residual_expr), f.equation
            if f.counterexample is not None:   # re-checked: the exact residual there is nonzero
                assert sp.sympify(f.counterexample["residual"]) != 0, f.equation
    # holds: no residual is reported
    for f in audit2.findings:
        if f.status == "holds":
            assert f.residual_text is None and f.residual_expr is None, f.equation
    assert {f.equation for f in audit2.findings if f.numeric} == {"18", "33", "34", "Sec. 5"}


def test_counterexample_recheck_exact():
    x, y = sp.symbols("x y")
    assert recheck(x ** 2 - 2 * y, {x: 2, y: 1}) == 2
    assert recheck(x ** 2 - 2 * y, {x: 2, y: 2}) is None            # residual 0 there: no counterexample
    assert recheck(x ** 2 - 2 * y, {x: 2}) is None                  # y left free: not a point
    assert recheck(sp.sin(x) - 1, {x: sp.pi / 2}) is None           # exactly 0 (not 1e-16)
    assert recheck(sp.sin(x), {x: sp.pi / 3}) == sp.sqrt(3) / 2


def test_registry_turns_a_sympy_failure_into_undetermined():
    reg = FindingRegistry()

    @reg.register("1", "x = x")
    def _ok(ctx):
        return Finding("1", "holds", "x = x")

    @reg.register("2", "1/0 = 0")
    def _broken(ctx):
        raise ZeroDivisionError("division by zero")

    found, _ = reg.run(None)
    assert [f.status for f in found] == ["holds", "undetermined"]
    assert "ZeroDivisionError" in found[1].detail
    with pytest.raises(ValueError):
        Finding("3", "maybe", "x")


def test_no_paper_specific_text_in_the_audit_machinery():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "rctc" / "audit"
    for path in root.glob("*.py"):
        text = path.read_text()
        for word in (r"eq\. \(", r"\bTable", r"\bpaper\b"):        # "rctc.papers" is a path
            assert re.search(word, text) is None, (path.name, word)


def test_step_validity_is_computed(audit2):
    assert audit2.finding("22").step.startswith("valid")
    assert audit2.finding("23").step.startswith("invalid")
    assert audit2.finding("24").step.startswith("invalid")
    assert audit2.finding("32").step.startswith("invalid")


def test_convergence_numbers(audit2):
    c = audit2.numbers["convergence"]
    gam = 5.0 / 3.0                                  # eq. 30 with kp = 5, kv = 3 (Section 5)
    assert c["gamma"] == pytest.approx(gam, rel=1e-15)
    assert c["e_fold_time_s"] == pytest.approx(0.6, rel=1e-14)
    assert c["one_percent_time_s"] == pytest.approx(math.log(100) / gam, rel=1e-12)
    assert c["e_fraction_left_at_0.06s"] == pytest.approx(math.exp(-0.1), rel=1e-12)
    mu0, mumax = audit2.numbers["inertia"]["mu_min_nominal"], audit2.numbers["inertia"]["mu_max"]
    tr = mumax / (3 * mu0) * math.log(1 + 3 * mu0 * 1.0 / 1.0)
    assert c["reaching_time_bound_s"] == pytest.approx(tr, rel=1e-12)


def test_inertia_numbers_are_the_certified_bounds(audit2):
    """The audit uses rctc.lmi.inertia_bounds (one implementation); the bounds enclose the closed
    form at q2 = 0, M = [[19.32, 3.04], [3.04, 1.28]] (eq. 37, paper arm), where both extrema are
    attained (cos q2 = 1), to 1e-7 relative."""
    ib = inertia_bounds(paper_arm(), None, nominal_only=True)
    inert = audit2.numbers["inertia"]
    assert (inert["mu_min_nominal"], inert["mu_max"]) == (ib.mu_min, ib.mu_max)
    tr, det = 20.6, 19.32 * 1.28 - 3.04 ** 2
    lo, hi = (tr - math.sqrt(tr ** 2 - 4 * det)) / 2, (tr + math.sqrt(tr ** 2 - 4 * det)) / 2
    assert lo * (1 - 1e-7) <= ib.mu_min <= lo and hi <= ib.mu_max <= hi * (1 + 1e-7)


def test_reaching_time_bound_against_numeric_comparison_ode():
    from scipy.integrate import solve_ivp

    rt = reaching_time_derivation()
    assert rt["verified"]
    kv, mu0, mumax, eta, s0 = 3.0, 0.78, 19.8, 2.0, 1.5
    a, b = 2 * kv * mu0 / mumax, eta * math.sqrt(2 / mumax)
    ev = lambda t, w: w[0]  # noqa: E731
    ev.terminal = True
    sol = solve_ivp(lambda t, w: [-(a / 2) * w[0] - b / 2], (0, 100), [math.sqrt(mumax / 2) * s0],
                    events=ev, rtol=1e-11, atol=1e-12)
    sy = rt["symbols"]
    T = float(rt["T_r"].subs({sy["kv"]: kv, sy["mu0"]: mu0, sy["mu_max"]: mumax, sy["eta"]: eta,
                              sy["S0"]: s0}))
    assert sol.t_events[0][0] == pytest.approx(T, rel=1e-8)


def test_counterexamples_violate_the_printed_statements(audit2):
    c33 = audit2.finding("33").counterexample
    assert c33["-kv S^T M0 S"] > c33["-kv lambda_max(M0) ||S||^2 <="]
    assert c33["-sum k_i|S_i|"] > c33["-||k|| ||S||"]
    # the exact residual kv (R(w) ||S||^2 - S^T M0 S) is close to kv (lambda_max - lambda_min) of
    # M0(q = 0) = [[19.32, 3.04], [3.04, 1.28]] for the unit S (closed form)
    tr, det = 20.6, 19.32 * 1.28 - 3.04 ** 2
    assert float(sp.Rational(c33["residual"])) == pytest.approx(3 * math.sqrt(tr ** 2 - 4 * det), rel=1e-5)
    c34 = audit2.finding("34 (k > rho)").counterexample
    k, rho = np.array(c34["per_joint_k"]), np.array(c34["rho"])
    # S = (0, -0.1), k = (15, 1), rho = (0.5, 2): dV/dt = -3 * 0.01 * 1.28 - 0.1 + 0.2 = 0.0616
    assert np.linalg.norm(k) > np.linalg.norm(rho)
    assert sp.Rational(c34["dV/dt"]) == sp.Rational(616, 10000)
    # eq. 13, exact model, S = (0.1, 0), de = S, dq = 0 at q = 0: rho = -gamma M0 S, so
    # dV/dt = (gamma - kv) S^T M0 S + k |S_1| = -(4/3) * 0.01 * 19.32 + 1.5 (hand computation)
    c13 = audit2.finding("13").counterexample
    assert c13["dV/dt"] == pytest.approx(1.5 - 4 / 3 * 0.01 * 19.32, rel=1e-5)
    assert c13["dV/dt_corrected_law"] == pytest.approx(-1.5 - 4 / 3 * 0.01 * 19.32, rel=1e-5)
    assert audit2.finding("37").counterexample["S^T (dM/dt - 2C) S"] != 0


def test_to_dict_json_and_rendering(audit2):
    d = json.loads(json.dumps(audit2.to_dict()))
    assert set(d) >= {"findings"}
    for f in d["findings"]:
        assert {"equation", "status", "statement", "detail", "corrected", "numeric"} <= set(f)
        assert f["status"] in STATUSES
    assert [f["equation"] for f in d["findings"]] == [f.equation for f in audit2.findings]
    table = format_table(audit2)
    assert all(f.equation in table for f in audit2.findings)
    md = render_markdown([audit2])
    assert "| 13 | **fails** |" in md and "| 30 | **holds** |" in md


def test_bad_input():
    with pytest.raises(InputError):
        audit_proof(1)
    with pytest.raises(InputError):
        audit_proof("two")
    with pytest.raises(InputError):
        audit_proof(2, kv=-3.0)


def test_cli_audit_json(tmp_path, monkeypatch, audit2):
    import rctc.cli.audit as pa
    from rctc.cli import main

    monkeypatch.setattr(pa, "audit_proof", lambda n=2, **kw: audit2)
    out = tmp_path / "audit.json"
    assert main(["audit", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert {f["equation"]: f["status"] for f in d["findings"]}["13"] == "fails"
    assert main(["audit", "--strict"]) == 1          # the printed proof has failing steps
    ns = argparse.Namespace(n=2, json=None, strict=False)
    assert pa.run(ns) == 0


def test_cli_audit_bad_n_exit_2(capsys):
    from rctc.cli import main

    assert main(["audit", "--n", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "n:" in err


@pytest.mark.slow
def test_audit_n3_same_verdicts(audit2):
    r3 = audit_proof(3)
    s2 = {f.equation: f.status for f in audit2.findings if f.equation != "37"}
    s3 = {f.equation: f.status for f in r3.findings}
    assert s3 == s2
    assert r3.corrected_proof_verified
    assert r3.seconds < 120


@pytest.mark.slow
def test_derivation_script_writes_report(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "derivations" / "proof_audit.py"
    spec = importlib.util.spec_from_file_location("derivations_proof_audit", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "proof-audit.md"
    assert mod.main(["--out", str(out)]) == 0
    text = out.read_text()
    assert "| 13 | **fails** | **fails** |" in text and "## Identities the corrected proof rests on" in text
    committed = path.parent.parent / "reports" / "proof-audit.md"
    assert committed.read_text() == text, "reports/proof-audit.md is stale: run " + mod.COMMAND
