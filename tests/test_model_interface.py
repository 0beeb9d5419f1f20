"""The model interface (issue 11, item 1; item 7 for the CasADi signatures).

* no stage below the model imports the planar derivation (AST scan of ``rctc/``);
* the straight-line programs equal the exact SymPy expressions at random points;
* ``affine_parameters`` is decided right for the planar arms;
* metadata, equality by ``structure_key``, the bound engine's cache sharing;
* ``arm.casadi.*`` have the NumPy methods' signatures (``theta`` optional).
"""
import ast
import dataclasses
import inspect
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from rctc.bound import engine as B
from rctc.errors import InputError
from rctc.model import DynamicsModel, paper_arm, planar_arm, planar_model
from rctc.model.program import ARB, FLOAT, IV, Iv, arb_interval
from rctc.problem import ParameterBox, Problem

ROOT = Path(__file__).resolve().parents[1] / "rctc"


# ----------------------------------------------------------------------------------------------
# layering: nothing below the model uses the planar source directly
# ----------------------------------------------------------------------------------------------
def _exempt(rel: Path) -> bool:
    """rctc/model/* (the sources), the verifier's deliberate second derivation, the paper."""
    parts = rel.parts
    return (parts[0] in ("model", "papers")
            or (parts[0] == "certificate" and parts[-1].startswith("independent")))


def _module_of(rel: Path) -> str:
    mod = ["rctc", *rel.with_suffix("").parts]
    return ".".join(mod[:-1] if mod[-1] == "__init__" else mod)


def planar_uses(source: str, module: str) -> list[str]:
    """Imports of ``rctc.model.planar`` (absolute, relative, ``from rctc.model import planar``)
    and calls of ``derive_dynamics`` in ``source`` (the text of module ``module``)."""
    found = []
    pkg = module.split(".") if module.endswith("__init__") else module.split(".")[:-1]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [f"import {a.name}" for a in node.names if a.name.startswith("rctc.model.planar")]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg[:len(pkg) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
            if any(t == "rctc.model.planar" or t.startswith("rctc.model.planar.") for t in targets):
                found.append(f"from {'.' * node.level}{node.module or ''} import ...")
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            if name == "derive_dynamics":
                found.append(f"call derive_dynamics (line {node.lineno})")
    return found


def test_scanner_detects_every_form():
    # the scanner itself must be able to fail
    assert planar_uses("from rctc.model.planar import derive_dynamics\n", "rctc.bound.engine")
    assert planar_uses("import rctc.model.planar as P\n", "rctc.bound.engine")
    assert planar_uses("from rctc.model import planar\n", "rctc.bound.engine")
    assert planar_uses("from ..model.planar import Manipulator\n", "rctc.bound.engine")
    assert planar_uses("from ..model import planar\n", "rctc.lmi.core")
    assert planar_uses("import rctc.model as m\nm.derive_dynamics(2)\n", "rctc.sim.closed_loop")
    assert planar_uses("from rctc.model import derive_dynamics as d\nderive_dynamics(2)\n", "rctc.x")
    assert not planar_uses("from rctc.model import Manipulator, planar_model\n", "rctc.bound.engine")
    assert not planar_uses("from ..model import program\n", "rctc.bound.engine")


def test_no_stage_below_the_model_uses_the_planar_derivation():
    files = sorted(p for p in ROOT.rglob("*.py") if not _exempt(p.relative_to(ROOT)))
    assert len(files) > 20  # the walk found the package
    bad = {}
    for p in files:
        rel = p.relative_to(ROOT)
        hits = planar_uses(p.read_text(encoding="utf-8"), _module_of(rel))
        if hits:
            bad[str(rel)] = hits
    assert not bad, f"stages importing rctc.model.planar / calling derive_dynamics: {bad}"


# ----------------------------------------------------------------------------------------------
# programs == exact expressions
# ----------------------------------------------------------------------------------------------
def _exact(expr, subs):
    return float(sp.N(expr.xreplace(subs), 40))


def _rel_close(got, want, what):
    for k, (g, w) in enumerate(zip(got, want, strict=True)):
        assert abs(float(g) - w) <= 1e-12 * max(1.0, abs(w)), (what, k, g, w)


@pytest.mark.parametrize("n", [2, 3])
def test_programs_equal_the_sympy_expressions(n):
    m = planar_model(n)
    rng = np.random.default_rng(100 + n)
    for _ in range(5):
        q, dq, v, a = (rng.uniform(-3, 3, n) for _ in range(4))
        th = rng.uniform(0.1, 3.0, len(m.theta))
        subs = {s: sp.Float(float(x), 30) for s, x in zip(m.q + m.dq + m.v + m.a + m.theta,
                                                           [*q, *dq, *v, *a, *th], strict=True)}
        M, Cv, G, F = m.evaluate(q, dq, v, th)
        _rel_close([x for row in M for x in row], [_exact(e, subs) for e in m.M], "M")
        _rel_close(Cv, [_exact(e, subs) for e in m.C * sp.Matrix(m.v)], "C v")
        _rel_close(G, [_exact(e, subs) for e in m.G], "G")
        _rel_close(F, [_exact(e, subs) for e in m.F], "F")  # sympy.sign vs the sgn input
        Y = m.regressor_program.run(FLOAT, [*q, *dq, *v, *a, *np.sign(dq)])
        _rel_close(Y, [_exact(e, subs) for e in m.Y], "Y")
        # and the regressor identity closes: Y pi = M a + C v + G + F
        pi = [_exact(e, subs) for e in m.pi]
        lhs = np.array(M) @ a + np.array(Cv) + np.array(G) + np.array(F)
        _rel_close(np.array(Y, dtype=float).reshape(n, -1) @ pi, lhs, "Y pi")


def test_program_runs_on_interval_and_arb_back_ends():
    m, arm = planar_model(2), paper_arm()
    q, dq, v = [0.3, -1.2], [0.5, -0.7], [1.0, 2.0]
    M, Cv, G, F = m.evaluate(q, dq, v, arm.theta)
    h = 1e-6
    box = [Iv(x - h, x + h) for x in [*q, *dq, *v]] + [Iv(-1.0, 1.0)] * 2 + list(arm.theta)
    out = m.dynamics.run(IV, box)
    flat = [x for row in M for x in row] + list(Cv) + list(G)
    for enc, x in zip(out[:len(flat)], flat, strict=True):
        if isinstance(enc, Iv):
            assert float(enc.lo) <= x <= float(enc.hi)
        else:
            assert enc == x
    ball = m.dynamics.run(ARB, [arb_interval(x, x) for x in [*q, *dq, *v, *np.sign(dq), *arm.theta]])
    for b, x in zip(ball, flat + list(F), strict=True):
        assert abs(float(b.mid()) - x) <= 1e-12 * max(1.0, abs(x))


# ----------------------------------------------------------------------------------------------
# metadata
# ----------------------------------------------------------------------------------------------
def test_affine_parameters_of_the_two_link_arm():
    m = planar_model(2)
    assert m.affine_parameters == ("m1", "m2", "I1", "I2", "v1", "v2", "p1", "p2")
    r = m.residual()
    for x in m.affine_parameters:
        for y in m.affine_parameters:
            assert all(sp.expand(sp.diff(e, m.sym(x), m.sym(y))) == 0 for e in r), (x, y)
    # lengths / com distances enter non-affinely (l2 does not occur at all: lc2 is used)
    for nm in ("l1", "lc1", "lc2"):
        assert any(sp.expand(sp.diff(e, m.sym(nm), 2)) != 0 for e in r), nm
    assert all(sp.diff(e, m.sym("l2")) == 0 for e in r)
    # g is affine alone but multiplies the masses, so not jointly with them
    assert any(sp.expand(sp.diff(e, m.sym("g"), m.sym("m2"))) != 0 for e in r)


def test_affine_parameters_three_links():
    m = planar_model(3)
    assert m.affine_parameters == ("m1", "m2", "m3", "I1", "I2", "I3", "v1", "v2", "v3",
                                   "p1", "p2", "p3")


def test_metadata_and_equality_by_structure_key():
    a, b = paper_arm(), planar_arm([1.0, 3.0], [0.5, 0.7], name="other")
    assert isinstance(a.model, DynamicsModel)
    assert a.model.source == "planar" and a.model.n == 2
    assert a.model.structure_key == ("planar", 2)
    assert a.model.parameter_names == a.parameter_names
    assert a.model.theta0 == tuple(a.theta) and b.model.theta0 == tuple(b.theta)
    assert a.model.theta0 != b.model.theta0
    assert a.model == b.model and hash(a.model) == hash(b.model)
    assert a.model != planar_model(3)
    assert planar_model(2) is planar_model(2) and planar_model(2).theta0 is None
    assert a.model.dynamics is b.model.dynamics  # shared programs
    assert a.model.joint_lower == (-math.pi, -math.pi) and a.model.joint_upper == (math.pi, math.pi)
    assert a.model.n_base == a.n_base
    with pytest.raises(InputError, match="theta0"):
        planar_model(2).with_theta0([1.0, 2.0])


def test_bound_engine_consumes_the_model_and_shares_its_cache():
    a, b = paper_arm(), paper_arm(lc=(0.9, 0.6))
    pa = Problem.paper()
    pb = dataclasses.replace(pa, manipulator=b, box=ParameterBox.relative(b, 0.15))
    ka, kb = B._structure_key(pa), B._structure_key(pb)
    assert ka[0] == a.model and ka[0] is pa.manipulator.model
    assert kb[0].theta0 == tuple(b.theta) != ka[0].theta0
    mdl = B._build(ka)
    assert mdl.names == a.model.parameter_names and mdl.n == 2
    assert kb == ka and B._build(kb) is mdl  # one generated structure for both arms


# ----------------------------------------------------------------------------------------------
# item 7: CasADi functions have the NumPy methods' signatures
# ----------------------------------------------------------------------------------------------
METHODS = ("M", "C", "G", "F", "inverse_dynamics", "forward_dynamics")


@pytest.mark.parametrize("name", METHODS)
def test_casadi_signature_matches_numpy(name):
    arm = paper_arm()
    sig_np = inspect.signature(getattr(arm, name))
    sig_ca = inspect.signature(getattr(arm.casadi, name))
    assert list(sig_ca.parameters) == list(sig_np.parameters)
    assert sig_ca.parameters["theta"].default is None


def test_casadi_defaults_to_the_arms_parameters():
    arm = paper_arm(lc=(0.7, 0.5))
    q, dq, tau, ddq = [0.4, -0.9], [1.1, -0.3], [5.0, -2.0], [0.2, 0.7]
    th = arm.params(m2=2.4, p1=12.0)
    for name, args in (("M", (q,)), ("C", (q, dq)), ("G", (q,)), ("F", (dq,)),
                       ("inverse_dynamics", (q, dq, ddq)), ("forward_dynamics", (q, dq, tau))):
        want = getattr(arm, name)(*args)
        got = np.array(getattr(arm.casadi, name)(*args), dtype=float).reshape(want.shape)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=name)
        want_t = getattr(arm, name)(*args, theta=th)
        got_t = np.array(getattr(arm.casadi, name)(*args, theta=th), dtype=float).reshape(want.shape)
        np.testing.assert_allclose(got_t, want_t, rtol=1e-12, atol=1e-12, err_msg=name)
        if name != "M" and name != "G" and name != "C":
            assert np.abs(got_t - got).max() > 1e-3, name  # theta really is used


def test_casadi_accepts_symbolic_arguments():
    import casadi as ca
    arm = paper_arm()
    q = ca.MX.sym("q", 2)
    expr = arm.casadi.forward_dynamics(q, [0.0, 0.0], [0.0, 0.0])
    f = ca.Function("f", [q], [expr])
    np.testing.assert_allclose(np.array(f([0.3, 0.1]), dtype=float).ravel(),
                               arm.forward_dynamics([0.3, 0.1], [0.0, 0.0], [0.0, 0.0]), rtol=1e-12)
