"""Batched rigorous re-evaluation of a partition code (program-built models: URDF arms).

:func:`rctc.bound.engine._arb_code` evaluates a recorded preorder code box by box in arb (~0.1 s
per box on Panda).  Here the same code is evaluated with the outward-rounded NumPy interval back
end :data:`rctc.model.program.RIV` on all boxes of a level at once (chunks bounded by memory
units, so the numbers do not depend on the chunk size):

1. the code is parsed into a tree (the same token grammar and InputErrors as the arb walker);
2. face runs are proved level by level in batches (the monotonicity argument of
   ``_ArbEval.monotone_all``, in RIV); a run whose proof fails is replaced by its box as a leaf;
3. every leaf is bounded in one batch; a leaf whose RIV bound is not finite is bounded in arb
   instead (``fallback``), so the rule "RIV, else arb" is a function of the box alone;
4. refinement mode (``target``): the leaves above ``target`` are bisected breadth first (the
   worst first while the box budget lasts, at most ``max_extra_depth`` levels) along the largest
   split score; a refined subtree is kept only where it lowers the bound.

Every step is a count (boxes, levels), never a time, and RIV gives the same bits on every IEEE
machine: the same code gives the same bound in ``bound_mismatch`` and in ``verify_partition``.
"""
from __future__ import annotations

import sys

import numpy as np

from rctc.errors import InputError
from rctc.model.program import RIV, RIv

__all__ = ["BatchEval", "batch_code", "next_token"]


def _up(x):
    return np.nextafter(x, np.inf)


def _dn(x):
    return np.nextafter(x, -np.inf)


def _thin(x, N=None):
    """An exact float (array) as a thin interval (a 0-d / (N,) array)."""
    a = np.asarray(x, dtype=float)
    if N is not None:
        a = np.broadcast_to(a, (N,))
    return RIv(a)


def _as_riv(x, N):
    if isinstance(x, RIv):
        return RIv(np.broadcast_to(x.lo, (N,)), np.broadcast_to(x.hi, (N,)))
    return _thin(x, N)


class BatchEval:
    """RIV enclosures of one objective's terms on batches of boxes (mirrors ``_ArbEval``).

    ``ctx`` is the engine's ``_Ctx``; ``programs`` the objective's ``JointPrograms``; ``step`` the
    boxes per chunk (memory units); ``arb_bound(lo, hi)`` the arb fallback for one box."""

    def __init__(self, ctx, programs, obj, step, arb_bound):
        mdl = ctx.mdl
        self.ctx, self.mdl, self.obj, self.step = ctx, mdl, obj, max(1, int(step))
        self.fval, self.fgrad = programs.val_function(RIV), programs.grad_function(RIV)
        self.grad_nz = programs.grad_nz
        self.fdq, self.fdqg = mdl.P_dq.function(RIV), mdl.P_dqg.function(RIV)
        self.K = [_thin(float(k)) for k in ctx.K]
        # rigorous upper ends of the linear radii (the arb walker: max((h - c).upper(), ...))
        self.r = [float(max(_up(float(h) - float(c)), _up(float(c) - float(lo))))
                  for lo, h, c in zip(ctx.lo_lin, ctx.hi_lin, ctx.c, strict=True)]
        self.d = [float(x) for x in ctx.d]
        self.arb_bound = arb_bound
        self.n_boxes = 0
        self.n_fallback = 0
        n = mdl.n
        self.joints = [obj] if obj < n else list(range(n))

    # -- enclosures ------------------------------------------------------------------------------
    def _enclose(self, lo, hi):
        """Per output enclosures (RIv of (N,)), gradients, sign-fixed mask, on one chunk."""
        mdl = self.mdl
        n, D = mdl.n, mdl.D
        N = lo.shape[0]
        zc = np.minimum(np.maximum(0.5 * (lo + hi), lo), hi)
        Z = [RIv(lo[:, j].copy(), hi[:, j].copy()) for j in range(D)]
        zca = [_thin(zc[:, j].copy()) for j in range(D)]
        dev = [RIv(_dn(lo[:, j] - zc[:, j]), _up(hi[:, j] - zc[:, j])) for j in range(D)]
        zeros = [_thin(np.zeros(N))] * n
        dqc = self.fdq(*(zca + zeros + self.K))
        dqg = self.fdqg(*(Z + zeros + self.K))
        S = []
        fixed = np.ones(N, dtype=bool)
        for i in range(n):
            x = _as_riv(dqc[i], N)
            for j in range(D):
                if mdl.dqg_nz[i * D + j]:
                    x = x + _as_riv(dqg[i * D + j], N) * dev[j]
            pos, neg = x.lo > 0, x.hi < 0
            fixed &= pos | neg
            S.append(RIv(np.where(pos, 1.0, -1.0), np.where(neg, -1.0, 1.0)))
        V = self.fval(*(zca + S + self.K))
        G = self.fgrad(*(Z + S + self.K))
        enc = []
        for o in range(mdl.n_val):
            x = _as_riv(V[o], N)
            for j in range(D):
                if self.grad_nz[o * D + j]:
                    x = x + _as_riv(G[o * D + j], N) * dev[j]
            enc.append(x)
        return enc, G, fixed

    def _terms(self, i):
        n = self.mdl.n
        return [(i, 1.0)] + [(n + o, self.r[kk]) for o, kk in self.ctx.a_of[i]]

    def _objective(self, enc, N):
        """Upper bound of the objective per box (floats, rounded up; NaN where undefined)."""
        ctx, n = self.ctx, self.mdl.n
        F, A = enc[:n], enc[n:]
        if self.obj < n:
            i = self.obj
            u = F[i].mag()
            for o, kk in ctx.a_of[i]:
                u = _up(u + _up(A[o].mag() * self.r[kk]))
            return _up(u + self.d[i])
        best = None
        for pat in ctx.patterns:
            sh = dict(zip(ctx.shared, pat, strict=True))
            tot = np.zeros(N)
            for i in range(n):
                x = F[i]
                priv = np.zeros(N)
                for o, kk in ctx.a_of[i]:
                    if kk in sh:
                        x = x + A[o] * (self.r[kk] if sh[kk] > 0 else -self.r[kk])
                    else:
                        priv = _up(priv + _up(A[o].mag() * self.r[kk]))
                u = _up(_up(x.mag() + priv) + self.d[i])
                tot = _up(tot + _up(u * u))
            v = _up(np.sqrt(tot))
            best = v if best is None else np.maximum(best, v)   # NaN propagates (arb fallback)
        return best

    def _scores(self, G, rad, N):
        """Split scores rad_j * sum_terms w |grad_j| (only choose a direction)."""
        D = self.mdl.D
        sc = np.zeros((N, D))
        for i in self.joints:
            for o, w in self._terms(i):
                for j in range(D):
                    if self.grad_nz[o * D + j]:
                        sc[:, j] += w * _as_riv(G[o * D + j], N).mag()
        sc = np.where(np.isfinite(sc), sc, 0.0)
        return sc * rad

    def _chunks(self, lo, hi, fn):
        N = lo.shape[0]
        parts = [fn(lo[s:s + self.step], hi[s:s + self.step]) for s in range(0, N, self.step)]
        return parts

    def bounds(self, lo, hi, want_scores=False):
        """Rigorous upper bounds (floats) of the objective on the boxes ``lo[k], hi[k]`` (and
        split scores).  RIV; a box whose RIV bound is not finite is bounded in arb."""
        N = lo.shape[0]
        if N == 0:
            return np.zeros(0), np.zeros((0, self.mdl.D))

        def one(a, b):
            with np.errstate(all="ignore"):
                enc, G, _ = self._enclose(a, b)
                v = np.broadcast_to(self._objective(enc, a.shape[0]), (a.shape[0],)).copy()
                sc = self._scores(G, 0.5 * (b - a), a.shape[0]) if want_scores else None
            return v, sc

        parts = self._chunks(lo, hi, one)
        self.n_boxes += N
        v = np.concatenate([p[0] for p in parts])
        sc = np.concatenate([p[1] for p in parts]) if want_scores else np.zeros((N, self.mdl.D))
        for k in np.nonzero(~np.isfinite(v))[0]:
            self.n_fallback += 1
            v[k] = self.arb_bound(lo[k], hi[k])
        return v, sc

    def monotone(self, lo, hi, faces_list):
        """Per box: is the per-joint objective proved monotone in every ``(j, side)`` of its face
        list on the whole box (``_ArbEval.monotone_all`` in RIV)?"""
        N = lo.shape[0]
        D, n = self.mdl.D, self.mdl.n
        ok = np.zeros(N, dtype=bool)
        valid = [self.obj < n and all(0 <= j < D for j, _ in fc) and len({j for j, _ in fc}) == len(fc)
                 for fc in faces_list]
        rows = np.nonzero(valid)[0]
        if len(rows) == 0:
            return ok
        self.n_boxes += len(rows)
        for s in range(0, len(rows), self.step):
            rr = rows[s:s + self.step]
            with np.errstate(all="ignore"):
                dlo, dhi, fixed = self._slopes(lo[rr], hi[rr])
            for k, r_ in enumerate(rr):
                if not fixed[k]:
                    continue
                ok[r_] = all((dlo[k, j] > 0) if side == 1 else (dhi[k, j] < 0) for j, side in faces_list[r_])
        return ok

    def _slopes(self, lo, hi):
        """Enclosures ``[dlo, dhi]`` of dh_obj / dz_j on each box (|x| Lipschitz where x may
        vanish: slope in [-|x'|, |x'|]), and the sign-fixed mask."""
        D = self.mdl.D
        N = lo.shape[0]
        enc, G, fixed = self._enclose(lo, hi)
        dlo, dhi = np.zeros((N, D)), np.zeros((N, D))
        for o, w in self._terms(self.obj):
            e = enc[o]
            pos, neg = e.lo > 0, e.hi < 0
            for j in range(D):
                if not self.grad_nz[o * D + j]:
                    continue
                g = _as_riv(G[o * D + j], N)
                wg = g if w == 1.0 else g * w
                m = wg.mag()
                clo = np.where(pos, wg.lo, np.where(neg, -wg.hi, -m))
                chi = np.where(pos, wg.hi, np.where(neg, -wg.lo, m))
                dlo[:, j] = _dn(dlo[:, j] + clo)
                dhi[:, j] = _up(dhi[:, j] + chi)
        return dlo, dhi, fixed


# ----------------------------------------------------------------------------------------------
# The code as a tree
# ----------------------------------------------------------------------------------------------
class _Node:
    __slots__ = ("kind", "lo", "hi", "tok", "kids", "faces", "toks", "value", "score")

    def __init__(self, kind, lo, hi):
        self.kind, self.lo, self.hi = kind, lo, hi
        self.tok, self.kids, self.faces, self.toks = None, [], None, None
        self.value, self.score = None, None


def next_token(walker, depth: int) -> int:
    """The next token of a partition code read by ``walker`` (``code``, ``pos``, ``n_tok``): the
    depth limit and truncation checks both code readers (this module and the arb walker of
    :mod:`rctc.bound.engine`) apply, with the same InputErrors."""
    if depth > 2000:
        raise InputError("partition.code", "a tree of depth <= 2000", depth)
    if walker.pos >= walker.n_tok:
        raise InputError("partition.code", "a complete preorder code", "truncated code")
    tok = walker.code[walker.pos]
    walker.pos += 1
    return tok


class _Parser:
    def __init__(self, code, D):
        self.code, self.D, self.pos, self.n_tok = list(code), D, 0, len(code)

    def _bad(self, tok):
        return InputError("partition.code", f"tokens in -1..{3 * self.D - 1}", tok)

    def node(self, lo, hi, depth):
        tok = next_token(self, depth)
        D = self.D
        if tok == -1:
            return _Node("leaf", lo, hi)
        if 0 <= tok < D:
            nd = _Node("split", lo, hi)
            nd.tok = tok
            mid = 0.5 * (lo[tok] + hi[tok])
            a_hi, b_lo = hi.copy(), lo.copy()
            a_hi[tok] = mid
            b_lo[tok] = mid
            nd.kids = [self.node(lo, a_hi, depth + 1), self.node(b_lo, hi, depth + 1)]
            return nd
        if D <= tok < 3 * D:
            toks = [tok]
            while self.pos < self.n_tok and D <= self.code[self.pos] < 3 * D:
                toks.append(self.code[self.pos])
                self.pos += 1
            nd = _Node("faces", lo, hi)
            nd.toks = toks
            nd.faces = [divmod(tk - D, 2) for tk in toks]
            flo, fhi = lo.copy(), hi.copy()
            for j, side in nd.faces:
                if 0 <= j < D:
                    if side:
                        flo[j] = hi[j]
                    else:
                        fhi[j] = lo[j]
            nd.kids = [self.node(flo, fhi, depth + 1)]
            return nd
        raise self._bad(tok)


def _reach(root, leaves, faces):
    """Leaves and face runs reachable from ``root`` through bisections (iterative preorder)."""
    stack = [root]
    while stack:
        nd = stack.pop()
        if nd.kind == "leaf":
            leaves.append(nd)
        elif nd.kind == "faces":
            faces.append(nd)
        else:
            stack.extend(reversed(nd.kids))


def _boxes(nodes):
    return np.array([nd.lo for nd in nodes]), np.array([nd.hi for nd in nodes])


def _max(a: float, b: float) -> float:
    """``max`` that keeps a NaN (Python's ``max(1.0, nan)`` is 1.0: a NaN leaf would be lost)."""
    if a != a or b != b:
        return float("nan")
    return a if a >= b else b


def _resolve(nd):
    """Bound of a subtree and its final code (refined subtrees kept only where they help)."""
    if nd.kind == "leaf":
        if nd.kids:   # refined
            (va, ca), (vb, cb) = _resolve(nd.kids[0]), _resolve(nd.kids[1])
            w = _max(va, vb)
            if w < nd.value:
                return w, [nd.tok] + ca + cb
        return nd.value, [-1]
    if nd.kind == "split":
        (va, ca), (vb, cb) = _resolve(nd.kids[0]), _resolve(nd.kids[1])
        return _max(va, vb), [nd.tok] + ca + cb
    v, c = _resolve(nd.kids[0])   # a proved face run (a failed one became a leaf)
    return v, nd.toks + c


def batch_code(ev: BatchEval, code, lo0, hi0, *, target=None, max_boxes=None, max_extra_depth=14,
               abort_check=None):
    """Rigorous bound (float) of ``ev``'s objective over ``[lo0, hi0]`` from a partition code, the
    code actually evaluated, and the number of box evaluations (see the module docstring)."""
    D = ev.mdl.D
    p = _Parser(code, D)
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 20000))   # trees of depth <= 2000 (the parser's limit)
    try:
        root = p.node(np.array(lo0, dtype=float), np.array(hi0, dtype=float), 0)
        if p.pos != p.n_tok:
            raise InputError("partition.code", "a complete preorder code", "trailing tokens")
        return _evaluate(ev, root, target, max_boxes, max_extra_depth, abort_check)
    finally:
        sys.setrecursionlimit(old)


def _evaluate(ev, root, target, max_boxes, max_extra_depth, abort_check):
    """Steps 2-4 of the module docstring on a parsed tree."""
    leaves, faces = [], []
    _reach(root, leaves, faces)
    while faces:   # level by level: nested runs only under proved ones
        if abort_check:
            abort_check()
        flo, fhi = _boxes(faces)
        ok = ev.monotone(flo, fhi, [nd.faces for nd in faces])
        nxt = []
        for nd, good in zip(faces, ok, strict=True):
            if good:
                _reach(nd.kids[0], leaves, nxt)
            else:   # the box itself is bounded (a leaf), its subtree skipped
                nd.kind = "leaf"
                nd.kids = []
                leaves.append(nd)
        faces = nxt
    if abort_check:
        abort_check()
    refine = target is not None
    lo, hi = _boxes(leaves)
    vals, sc = ev.bounds(lo, hi, want_scores=refine)
    for nd, v, s in zip(leaves, vals, sc, strict=True):
        nd.value, nd.score = float(v), s
    if refine:
        _refine(ev, leaves, float(target), max_boxes, max_extra_depth, abort_check)
    v, new_code = _resolve(root)
    return v, new_code, ev.n_boxes


def _refine(ev, leaves, target, max_boxes, max_extra_depth, abort_check):
    """Breadth-first bisection of the leaves above ``target`` (worst first within the budget)."""
    active = [nd for nd in leaves if nd.value > target]
    for _extra in range(max_extra_depth):
        if not active:
            return
        if abort_check:
            abort_check()
        room = len(active) if max_boxes is None else (int(max_boxes) - ev.n_boxes) // 2
        if room <= 0:
            return
        order = sorted(range(len(active)), key=lambda k: -active[k].value)   # stable: ties by order
        chosen = []
        for k in order:
            nd = active[k]
            rad = 0.5 * (nd.hi - nd.lo)
            d = int(np.argmax(nd.score))
            if rad[d] > 0:
                chosen.append((nd, d))
            if len(chosen) >= room:
                break
        if not chosen:
            return
        kids = []
        for nd, d in chosen:
            mid = 0.5 * (nd.lo[d] + nd.hi[d])
            a_hi, b_lo = nd.hi.copy(), nd.lo.copy()
            a_hi[d] = mid
            b_lo[d] = mid
            nd.tok = d
            nd.kids = [_Node("leaf", nd.lo, a_hi), _Node("leaf", b_lo, nd.hi)]
            kids.extend(nd.kids)
        lo, hi = _boxes(kids)
        vals, sc = ev.bounds(lo, hi, want_scores=True)
        for nd, v, s in zip(kids, vals, sc, strict=True):
            nd.value, nd.score = float(v), s
        active = [nd for nd in kids if nd.value > target]
