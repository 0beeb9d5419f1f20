"""rctc.bound.program_build: the bound's programs recorded from the model's straight-line program.

References: the SymPy derivation of the same programs (rctc.bound.engine._build on the paper arm's
exact expressions) — values and gradients must agree to rounding, the rigorous bound must be
sound against the SymPy path's witnesses (L = [436.32, 80.20]) and close to its U
([437.983, 80.493], test_bound.py / test_determinism); rho itself against the planar arm's
compiled NumPy model (rctc.model.Manipulator: M, C, G, F lambdified from Euler–Lagrange).
"""
import dataclasses
import types

import numpy as np
import pytest
from flint import arb

from rctc.bound import engine as B
from rctc.bound.program_build import build_from_program, has_exact_expressions
from rctc.errors import NumericalError
from rctc.model.program import ARB, FLOAT
from rctc.problem.core import Problem

SYMPY_U = np.array([437.98312332, 80.49294917])     # the paper's U by the SymPy path
SYMPY_L = np.array([436.31747375, 80.19965134])     # its witnesses (re-evaluated in the model)


def program_only(problem: Problem, **changes) -> Problem:
    """The same problem with a program-only copy of its DynamicsModel (no exact M, C, G, F)."""
    m = problem.manipulator.model
    pm = dataclasses.replace(m, M=None, C=None, G=None, F=None,
                             structure_key=m.structure_key + ("program",) + tuple(changes), **changes)
    man = types.SimpleNamespace(n=m.n, parameter_names=m.parameter_names, model=pm,
                                theta=problem.manipulator.theta)
    return dataclasses.replace(problem, manipulator=man)


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


@pytest.fixture(scope="module")
def paper_prog(paper):
    return program_only(paper)


def _run(prog, inputs, N):
    return np.array([np.broadcast_to(np.asarray(v, dtype=float), (N,)) for v in prog.run(FLOAT, inputs)])


def test_dispatch_and_layout_match_the_sympy_build(paper, paper_prog):
    assert has_exact_expressions(paper.manipulator.model)
    assert not has_exact_expressions(paper_prog.manipulator.model)
    ref = B._build(B._structure_key(paper))
    mdl = B._build(B._structure_key(paper_prog))
    assert getattr(mdl, "source", None) == "program" and getattr(ref, "source", None) is None
    for att in ("n", "D", "unc", "lin", "nl", "names", "zero", "z_names", "a_pairs", "n_val", "shared",
                "nK", "grad_nz", "dqg_nz"):
        assert getattr(mdl, att) == getattr(ref, att), att
    assert dict(mdl.ties) == dict(ref.ties)
    assert B._constants(paper_prog, mdl) == B._constants(paper, ref)


def test_program_values_and_gradients_equal_the_sympy_ones(paper, paper_prog):
    ref = B._build(B._structure_key(paper))
    mdl = B._build(B._structure_key(paper_prog))
    rng = np.random.default_rng(5)
    N = 64
    z = [rng.uniform(-1, 1, N) for _ in range(mdl.D)]
    z[1], z[2] = rng.uniform(0.9, 1.3, N), rng.uniform(0.6, 0.95, N)     # the lengths l1, l2
    s = [rng.uniform(-1, 1, N) for _ in range(mdl.n)]
    K = list(np.array(B._constants(paper, ref)) * rng.uniform(0.9, 1.1, mdl.nK))   # any constants
    for name in ("P_val", "P_grad", "P_dq", "P_dqg"):
        a = _run(getattr(mdl, name), z + s + K, N)
        b = _run(getattr(ref, name), z + s + K, N)
        scale = np.abs(b).max(axis=1, keepdims=True) + 1e-300
        assert np.max(np.abs(a - b) / scale) < 1e-12, name
        assert getattr(mdl, name).zero == getattr(ref, name).zero, name


def test_rho_numeric_from_the_program_equals_the_compiled_model(paper, paper_prog):
    rng = np.random.default_rng(8)
    N = 200
    th = paper.box.full(paper.box.sample(rng, N))
    t = rng.uniform(0, 1, N)
    e, de = rng.uniform(-0.1, 0.1, (2, N, 2))
    sig = rng.uniform(-1, 1, (N, 2))
    for sigma in (None, sig):
        a = B.rho_numeric(paper_prog, th, t, e, de, sigma=sigma, tau_d=np.ones(2))
        b = B.rho_numeric(paper, th, t, e, de, sigma=sigma, tau_d=np.ones(2))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def test_coulomb_sign_multiplies_an_exact_difference(paper_prog):
    """On the paper box p_i is centred at its nominal value: the sigma coefficient of f is
    KC_p - K0_p = 0 exactly, so sigma = [-1, 1] adds no width (|KC| + |K0| = 60 if recorded
    as two products)."""
    mdl = B._build(B._structure_key(paper_prog))
    K = [arb(k) for k in B._constants(paper_prog, mdl)]
    z = [arb(0.3), arb(1.1), arb(0.8)] + [arb(0)] * 4
    f0 = mdl.P_val.run(ARB, z + [arb(0)] * 2 + K)
    f1 = mdl.P_val.run(ARB, z + [arb(0, 1)] * 2 + K)
    for i in range(2):
        assert arb(f1[i]).rad() < 1e-9 and arb(f1[i]).overlaps(arb(f0[i]))


def test_paper_bound_through_the_program_is_sound_close_and_reproducible(paper_prog):
    res = B.bound_mismatch(paper_prog)
    U = res.k_required
    L = np.array([j.lower for j in res.per_joint])
    assert np.all(U >= SYMPY_L) and np.all(U >= L)           # sound against both witnesses
    assert np.all(np.abs(U / SYMPY_U - 1) <= 0.01)           # within 1 % of the SymPy path's U
    assert np.all((U - L) / L <= 0.01)
    np.testing.assert_allclose(L, SYMPY_L, rtol=1e-9)        # the same witnesses
    again = B.verify_partition(paper_prog, res.partition)
    assert np.array_equal(again, U)                          # arb re-evaluation reproduces U
    res2 = B.bound_mismatch(paper_prog)
    assert res2.partition == res.partition and np.array_equal(res2.k_required, U)


def test_wrong_affine_metadata_fails_loudly(paper):
    """l1 (and lc1, tied to it) enter rho non-affinely (m2 l1**2 in M11): claiming them affine
    must be caught numerically."""
    aff = paper.manipulator.model.affine_parameters
    bad = program_only(paper, affine_parameters=aff + ("l1", "lc1"))
    with pytest.raises(NumericalError, match="not jointly affine"):
        build_from_program(B._structure_key(bad))
