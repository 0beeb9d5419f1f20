"""Memory of the float search (issue 12): a batch of boxes is evaluated in chunks bounded by
memory units (``rctc.bound.engine._EVAL_CELLS``: boxes x values a program keeps per box), so the peak memory
of one evaluation does not grow with the batch, and the chunked result is bitwise the result of
the whole batch (every operation of the generated programs is elementwise over the boxes).

References: identity (the unchunked evaluation of the same boxes); the memory claim is measured
with tracemalloc (NumPy reports its buffers to it), as a ratio in one run, not a timing.
"""
import tracemalloc

import numpy as np
import pytest

from rctc.bound import engine as B

pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def arm3_ctx():
    from test_bound_program import urdf_problem

    prob = urdf_problem("arm3", inertias=False)[0]
    mdl = B._build(B._structure_key(prob))
    tube = B.compute_tube(prob)
    return B._Ctx(prob, mdl, tube)


def _boxes(ctx, N, seed):
    rng = np.random.default_rng(seed)
    lo0, hi0 = ctx.lo0, ctx.hi0
    a = rng.uniform(lo0, hi0, (N, len(lo0)))
    b = rng.uniform(lo0, hi0, (N, len(lo0)))
    return np.minimum(a, b), np.maximum(a, b)


def _peak(fn):
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("obj", [0, 2, 3])   # a joint, the last joint, the 2-norm (n = 3)
def test_chunked_evaluation_is_bitwise_the_whole_batch(arm3_ctx, monkeypatch, obj):
    ctx = arm3_ctx
    lo, hi = _boxes(ctx, 300, seed=1)
    whole = B._eval_chunk(ctx, lo, hi, obj >= ctx.mdl.n, obj)
    ops = B._chunk_cells(ctx, obj)
    monkeypatch.setattr(B, "_EVAL_CELLS", 37 * ops)     # chunks of 37 boxes: 9 chunks, a ragged tail
    assert B._chunk_boxes(ctx, obj) == 37
    chunked = B._eval_batch(ctx, lo, hi, obj >= ctx.mdl.n, obj)
    assert len(chunked) == len(whole)
    for a, b in zip(chunked, whole, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.slow   # tracemalloc traces every allocation: ~10 s
def test_peak_memory_of_an_evaluation_is_bounded_by_the_chunk(arm3_ctx, monkeypatch):
    """512 boxes at once vs in chunks of 16: the chunked peak is a fraction (what a program keeps
    per box -- its outputs under the VM of rctc.model.vm -- scales with the chunk)."""
    ctx = arm3_ctx
    lo, hi = _boxes(ctx, 512, seed=2)
    B._eval_chunk(ctx, lo[:4], hi[:4], False, 2)      # schedules and kernel built outside the trace
    full = _peak(lambda: B._eval_chunk(ctx, lo, hi, False, 2))
    ops = B._chunk_cells(ctx, 2)
    monkeypatch.setattr(B, "_EVAL_CELLS", 16 * ops)
    chunked = _peak(lambda: B._eval_batch(ctx, lo, hi, False, 2))
    assert chunked < 0.5 * full, (chunked, full)


@pytest.mark.slow
def test_vm_keeps_a_fraction_of_what_the_python_path_keeps(arm3_ctx):
    """The same gradient program on 512 boxes: the generated Python function keeps every
    intermediate alive until it returns, the VM only its slots (per block) and the outputs."""
    from rctc.model.program import BALL, Ball

    ctx = arm3_ctx
    mdl = ctx.mdl
    lo, hi = _boxes(ctx, 512, seed=4)
    jp = B.joint_programs(mdl, mdl.n)
    args = ([Ball(lo[:, j], hi[:, j]) for j in range(mdl.D)]
            + [Ball(-np.ones(512), np.ones(512)) for _ in range(mdl.n)] + list(ctx.K))
    f_vm, f_py = jp.P_grad.function(BALL), jp.P_grad._python_function(BALL)
    f_vm(*args)
    vm_peak, py_peak = _peak(lambda: f_vm(*args)), _peak(lambda: f_py(*args))
    assert vm_peak < 0.1 * py_peak, (vm_peak, py_peak)


def test_search_with_small_chunks_gives_the_same_tree(arm3_ctx, monkeypatch):
    """The chunk size never changes a partition: the same search with chunks of 5 boxes."""
    ctx = arm3_ctx
    t1, best1, conv1, it1, used1 = B._search(ctx, 1, 200, 0.01)
    ops = B._chunk_cells(ctx, 1)
    monkeypatch.setattr(B, "_EVAL_CELLS", 5 * ops)
    t2, best2, conv2, it2, used2 = B._search(ctx, 1, 200, 0.01)
    assert (best1, conv1, it1, used1) == (best2, conv2, it2, used2)
    assert B._cover(t1)[1] == B._cover(t2)[1]
    m = t1.size
    assert m == t2.size and np.array_equal(t1.ub[:m], t2.ub[:m]) and np.array_equal(t1.lo[:m], t2.lo[:m])
