"""rctc.model.tape: recorded programs equal the code they trace; exact constants; derivatives."""
import math
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from rctc.model.program import ARB, FLOAT, compile_program
from rctc.model.tape import Tape, dual_backend, seed


def test_recorded_program_matches_direct_evaluation():
    tp = Tape(2)
    x, y = tp.inputs
    prog = tp.program([x * tp.sin(y) - y / x, (x + 1) ** 3, x * 0])
    out = prog.run(FLOAT, [2.0, 0.5])
    assert out[0] == pytest.approx(2 * math.sin(0.5) - 0.25, rel=1e-15)
    assert out[1] == pytest.approx(27.0, rel=1e-15)
    assert prog.zero == [False, False, True]


def test_constants_fold_exactly_in_rationals():
    # 0.1 + 0.2 folds to the exact rational sum of the two binary numbers (not 0.30000000000000004)
    tp = Tape(1)
    (x,) = tp.inputs
    c = tp.add(0.1, 0.2)
    assert c == Fraction(0.1) + Fraction(0.2)
    prog = tp.program([c * x])
    got = prog.run(ARB, [ARB.arb(1)])[0]
    exact = ARB.arb(0.1) + ARB.arb(0.2)
    assert got.overlaps(exact) and got.rad() <= exact.rad() * 4 + 1e-30


def test_rerecording_a_sympy_program_and_its_derivatives():
    a, b = sp.symbols("a b")
    expr = sp.sin(a) * b ** 2 + sp.pi * a + sp.exp(b) / (1 + a ** 2)
    P = compile_program([a, b], [expr])
    tp = Tape(2)
    db = dual_backend(tp.backend())
    o = P.run(db, seed(list(tp.inputs), db))[0]
    prog = tp.program([o.val, o.tan.get(0, 0), o.tan.get(1, 0)])
    rng = np.random.default_rng(3)
    for _ in range(5):
        pa, pb = rng.uniform(-2, 2, 2)
        ref = [float(e.subs({a: pa, b: pb})) for e in (expr, sp.diff(expr, a), sp.diff(expr, b))]
        got = prog.run(FLOAT, [pa, pb])
        np.testing.assert_allclose(np.array(got, dtype=float), ref, rtol=1e-13)


def test_branching_on_a_traced_value_is_refused():
    tp = Tape(1)
    (x,) = tp.inputs
    with pytest.raises(TypeError):
        bool(x > 0) if hasattr(x, "__gt__") and x.__gt__(0) is not NotImplemented else bool(x)
