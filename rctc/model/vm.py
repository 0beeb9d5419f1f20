"""A compiled interpreter for tape programs on batches of boxes (issue 12: the Panda bound).

A URDF arm's bound programs (:class:`rctc.model.tape.Tape`) are ~2e5 lines of single operations.
Run through the Python back ends (:data:`~rctc.model.program.BALL`, :data:`~rctc.model.program.RIV`)
every line costs a few NumPy calls (~3 us whatever the number of boxes), ~0.7 s per call on Panda,
and every intermediate stays alive until the function returns.  Here the same program runs in one
numba loop over its operations, each applied to a row of ``N`` boxes:

* **same bits**: every ``+ - *`` and negation is the IEEE operation the NumPy back end performs
  on the same operands, in the same order, with the same outward rounding (``nextafter``; RIV)
  or the same midpoint-radius formula (BALL); the operations that are not plain arithmetic
  (``SIN COS POW SQRT EXP`` and ``/``, 27 of Panda's 2e5) run through the back end's own Python
  hooks on row views, between compiled segments.  So the VM is an implementation detail: bounds,
  partitions and certificates are bitwise the ones of the Python path (tests/test_vm.py);
* **memory**: values live in slots reused once their last reader ran (Panda's joint-1 gradient
  program: 6.6e3 slots for 2.5e5 operations), in blocks of :data:`BLOCK` boxes, so a batch keeps
  only its outputs per box (``rctc certify panda-payload``: 0.68 GB peak instead of 3 GB);
* **speed**: the same certify in 61 s instead of 182 s (``python analysis/bench_vm.py --certify``);
  RIV's outward rounding is a second, vectorised pass over each result row (the bits of
  ``np.nextafter`` from the int64 view);
* **data, not code**: the program text is parsed with strict patterns of the lines the tape writes
  (anything else: :class:`UnsupportedProgram`, and the caller keeps the Python path); the kernel is
  a fixed text, loaded through the checked per-user cache of :mod:`rctc.jitcache`.

Kinds.  RIV: every value is an interval row ``(lo, hi)``; constants are scalar intervals.  BALL and
FLOAT: a value is a ball row ``(m, r)`` (kind B) or a float row (kind F); a constant is an F scalar.
The kind of an input is that of the argument (``Ball`` -> B, anything else -> F), of a result B iff
an operand is B, as in the Python classes.  RIV runs only when every input is an ``RIv`` (a plain
float input would make some operations unrounded in the Python path).

``RCTC_VM=0`` in the environment switches the VM off (the Python path; for comparisons).
"""
from __future__ import annotations

import math
import operator
import os
import re
import threading
from types import SimpleNamespace

import numpy as np

__all__ = ["UnsupportedProgram", "vm_function", "vm_enabled", "parse_program", "Schedule", "box_cells",
           "BLOCK", "register_types"]

_EXACT_INT = 2 ** 53
#: boxes per block of :meth:`Schedule.run` (Panda's RIV gradient: 1.6 ms per box at 64-128 boxes,
#: 2.7 ms at 512, when the slots no longer fit in the cache)
BLOCK = 128


class UnsupportedProgram(ValueError):
    """A line the tape never writes (the program keeps the Python path)."""


#: the interval and ball classes of :mod:`rctc.model.program`, registered by it when it is
#: imported (this module imports nothing of rctc.model: the two do not import each other)
_T = SimpleNamespace(RIv=None, Ball=None)


def register_types(riv, ball) -> None:
    _T.RIv, _T.Ball = riv, ball


def vm_enabled() -> bool:
    return os.environ.get("RCTC_VM", "1") != "0"


# ----------------------------------------------------------------------------------------------
# parsing (strict patterns of rctc.model.tape's lines)
# ----------------------------------------------------------------------------------------------
_REF = r"(?:t\d+|x\d+|PI)"
_FLT = r"FLT\(-?(?:\d+\.\d*|\d*\.\d+|\d+)(?:e[-+]?\d+)?\)"
_CONST = rf"(?:\(-?\d+\)|{_FLT}|RAT\(-?\d+, \d+\))"
_OPND = rf"(?:{_REF}|{_CONST})"
_HEAD = re.compile(r"def _f\((?:x\d+(?:, x\d+)*)?\):")
_LINE = re.compile(
    rf"    (t\d+) = (?:(?P<a>{_OPND})(?P<op> \+ | - |\*|/)(?P<b>{_OPND})"
    rf"|-(?P<n>{_REF})"
    rf"|POW\((?P<p>{_OPND}), (?P<k>\d+)\)"
    rf"|(?P<f>SIN|COS|EXP|SQRT)\((?P<fa>{_OPND})\))")
_RET = re.compile(rf"    return \[((?:{_OPND}(?:, {_OPND})*)?)\]")
_SPLIT = re.compile(rf"{_OPND}")


def _operand(tok: str):
    """('ref', name) or ('const', kind, value) of one operand token."""
    if tok[0] in "tx" or tok == "PI":
        return ("ref", tok)
    if tok[0] == "(":
        return ("const", "int", int(tok[1:-1]))
    if tok.startswith("FLT("):
        v = float(tok[4:-1])
        if not math.isfinite(v):
            raise UnsupportedProgram(f"non-finite constant {tok}")
        return ("const", "flt", v)
    p, q = tok[4:-1].split(", ")
    return ("const", "rat", (int(p), int(q)))


def parse_program(source: str, n_inputs: int):
    """``(ops, outputs)``: ops are ``(out, op, a, b)`` with ``op`` in ``+ - * / neg POW SIN COS EXP
    SQRT`` (``b`` the exponent for POW, None for unary), operands as :func:`_operand`."""
    lines = source.split("\n")
    if not lines or not _HEAD.fullmatch(lines[0]) or lines[0].count("x") != n_inputs:
        raise UnsupportedProgram("not a tape program header")
    while lines and lines[-1] == "":
        lines.pop()
    ret = _RET.fullmatch(lines[-1]) if len(lines) >= 2 else None
    if ret is None:
        raise UnsupportedProgram("no return line")
    ops = []
    for ln in lines[1:-1]:
        m = _LINE.fullmatch(ln)
        if m is None:
            raise UnsupportedProgram(f"line {ln[:60]!r}")
        out = m.group(1)
        if m.group("op") is not None:
            ops.append((out, m.group("op").strip(), _operand(m.group("a")), _operand(m.group("b"))))
        elif m.group("n") is not None:
            ops.append((out, "neg", _operand(m.group("n")), None))
        elif m.group("p") is not None:
            ops.append((out, "POW", _operand(m.group("p")), int(m.group("k"))))
        else:
            ops.append((out, m.group("f"), _operand(m.group("fa")), None))
    outs = [_operand(t) for t in _SPLIT.findall(ret.group(1))]
    for o in outs + [a for op in ops for a in op[2:] if isinstance(a, tuple)]:
        if o[0] == "ref" and o[1][0] == "x" and int(o[1][1:]) >= n_inputs:
            raise UnsupportedProgram(f"input {o[1]} out of range")
    return ops, outs


# ----------------------------------------------------------------------------------------------
# the kernel (a fixed text, compiled by numba through rctc.jitcache's checked cache)
# ----------------------------------------------------------------------------------------------
_OPS = ("I_ADD I_ADDC I_SUB I_SUBC I_CSUB I_MUL I_MULC I_NEG "
        "B_ADD_BB B_ADD_BF B_ADD_BC F_ADD_FF F_ADD_FC "
        "B_SUB_BB B_SUB_BF B_SUB_FB B_SUB_BC B_SUB_CB F_SUB_FF F_SUB_FC F_SUB_CF "
        "B_MUL_BB B_MUL_BF B_MUL_BC F_MUL_FF F_MUL_FC B_NEG F_NEG").split()
OP = {name: k for k, name in enumerate(_OPS)}

_KERNEL = '''"""Generated by rctc.model.vm (issue 12); do not edit: named by the SHA-256 of this text."""
import numpy as np
from numba import njit

_JIT = dict(cache=_RCTC_CACHE, nogil=True, error_model="numpy", boundscheck=False)
_NINF = -np.inf
_PINF = np.inf
_MIN_NEG = np.int64(-9223372036854775807)   # the bits of -5e-324
''' + "".join(f"{name} = {k}\n" for k, name in enumerate(_OPS)) + '''

@njit(inline="always", **_JIT)
def _mn(a, b):
    # np.minimum: NaN propagates (the sign of a zero end point is erased by the rounding after it)
    if a != a:
        return a
    if b != b:
        return b
    return a if a < b else b


@njit(inline="always", **_JIT)
def _mx(a, b):
    if a != a:
        return a
    if b != b:
        return b
    return a if a > b else b


@njit(inline="always", **_JIT)
def _dn(i, x):
    # the bits of np.nextafter(x, -inf), from the bits i of x (IEEE 754 binary64)
    if x != x or x == _NINF:
        return i
    if x == 0.0:
        return _MIN_NEG
    return i - 1 if i > 0 else i + 1


@njit(inline="always", **_JIT)
def _up(i, x):
    # the bits of np.nextafter(x, +inf)
    if x != x or x == _PINF:
        return i
    if x == 0.0:
        return 1
    return i + 1 if i > 0 else i - 1


@njit(inline="always", **_JIT)
def _round_out(X, Xi, Y, Yi, o, N):
    # slot o's row [lo, hi] (round to nearest) moved one ulp outward, as np.nextafter; a pass of
    # its own (on the int64 view), so that both loops vectorise
    for j in range(N):
        Xi[o, j] = _dn(Xi[o, j], X[o, j])
    for j in range(N):
        Yi[o, j] = _up(Yi[o, j], Y[o, j])


@njit(**_JIT)
def vm_run(code, clo, chi, X, Y, start, stop):
    N = X.shape[1]
    Xi = X.view(np.int64)
    Yi = Y.view(np.int64)
    for p in range(start, stop):
        op = code[p, 0]
        o = code[p, 1]
        a = code[p, 2]
        b = code[p, 3]
        if op == I_MUL:
            for j in range(N):
                al, ah, bl, bh = X[a, j], Y[a, j], X[b, j], Y[b, j]
                p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
                X[o, j] = _mn(_mn(p1, p2), _mn(p3, p4))
                Y[o, j] = _mx(_mx(p1, p2), _mx(p3, p4))
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_ADD:
            for j in range(N):
                lo = X[a, j] + X[b, j]
                hi = Y[a, j] + Y[b, j]
                X[o, j] = lo
                Y[o, j] = hi
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_MULC:
            cl, ch = clo[b], chi[b]
            for j in range(N):
                al, ah = X[a, j], Y[a, j]
                p1, p2, p3, p4 = al * cl, al * ch, ah * cl, ah * ch
                X[o, j] = _mn(_mn(p1, p2), _mn(p3, p4))
                Y[o, j] = _mx(_mx(p1, p2), _mx(p3, p4))
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_ADDC:
            cl, ch = clo[b], chi[b]
            for j in range(N):
                lo = X[a, j] + cl
                hi = Y[a, j] + ch
                X[o, j] = lo
                Y[o, j] = hi
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_SUB:
            for j in range(N):
                lo = X[a, j] - Y[b, j]
                hi = Y[a, j] - X[b, j]
                X[o, j] = lo
                Y[o, j] = hi
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_SUBC:
            cl, ch = clo[b], chi[b]
            for j in range(N):
                lo = X[a, j] - ch
                hi = Y[a, j] - cl
                X[o, j] = lo
                Y[o, j] = hi
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_CSUB:
            cl, ch = clo[a], chi[a]
            for j in range(N):
                lo = cl - Y[b, j]
                hi = ch - X[b, j]
                X[o, j] = lo
                Y[o, j] = hi
            _round_out(X, Xi, Y, Yi, o, N)
        elif op == I_NEG:
            for j in range(N):
                lo = -Y[a, j]
                hi = -X[a, j]
                X[o, j] = lo
                Y[o, j] = hi
        else:
            _ball(op, o, a, b, clo, X, Y, N)


@njit(**_JIT)
def _ball(op, o, a, b, clo, X, Y, N):
    if op == B_MUL_BB:
        for j in range(N):
            ma, ra, mb, rb = X[a, j], Y[a, j], X[b, j], Y[b, j]
            X[o, j] = ma * mb
            Y[o, j] = abs(ma) * rb + abs(mb) * ra + ra * rb
    elif op == B_ADD_BB:
        for j in range(N):
            m = X[a, j] + X[b, j]
            r = Y[a, j] + Y[b, j]
            X[o, j] = m
            Y[o, j] = r
    elif op == B_MUL_BC:
        c = clo[b]
        ac = abs(c)
        for j in range(N):
            m = X[a, j] * c
            r = Y[a, j] * ac
            X[o, j] = m
            Y[o, j] = r
    elif op == B_MUL_BF:
        for j in range(N):
            f = X[b, j]
            m = X[a, j] * f
            r = Y[a, j] * abs(f)
            X[o, j] = m
            Y[o, j] = r
    elif op == B_ADD_BF:
        for j in range(N):
            m = X[a, j] + X[b, j]
            r = Y[a, j]
            X[o, j] = m
            Y[o, j] = r
    elif op == B_ADD_BC:
        c = clo[b]
        for j in range(N):
            m = X[a, j] + c
            r = Y[a, j]
            X[o, j] = m
            Y[o, j] = r
    elif op == B_SUB_BB:
        for j in range(N):
            m = X[a, j] - X[b, j]
            r = Y[a, j] + Y[b, j]
            X[o, j] = m
            Y[o, j] = r
    elif op == B_SUB_BF or op == B_SUB_BC:
        for j in range(N):
            m = X[a, j] - (X[b, j] if op == B_SUB_BF else clo[b])
            r = Y[a, j]
            X[o, j] = m
            Y[o, j] = r
    elif op == B_SUB_FB or op == B_SUB_CB:
        for j in range(N):
            m = (X[a, j] if op == B_SUB_FB else clo[a]) - X[b, j]
            r = Y[b, j]
            X[o, j] = m
            Y[o, j] = r
    elif op == B_NEG:
        for j in range(N):
            m = -X[a, j]
            r = Y[a, j]
            X[o, j] = m
            Y[o, j] = r
    else:
        _float(op, o, a, b, clo, X, N)


@njit(**_JIT)
def _float(op, o, a, b, clo, X, N):
    if op == F_MUL_FF:
        for j in range(N):
            X[o, j] = X[a, j] * X[b, j]
    elif op == F_MUL_FC:
        c = clo[b]
        for j in range(N):
            X[o, j] = X[a, j] * c
    elif op == F_ADD_FF:
        for j in range(N):
            X[o, j] = X[a, j] + X[b, j]
    elif op == F_ADD_FC:
        c = clo[b]
        for j in range(N):
            X[o, j] = X[a, j] + c
    elif op == F_SUB_FF:
        for j in range(N):
            X[o, j] = X[a, j] - X[b, j]
    elif op == F_SUB_FC:
        c = clo[b]
        for j in range(N):
            X[o, j] = X[a, j] - c
    elif op == F_SUB_CF:
        c = clo[a]
        for j in range(N):
            X[o, j] = c - X[b, j]
    elif op == F_NEG:
        for j in range(N):
            X[o, j] = -X[a, j]
'''

_KERNEL_LOCK = threading.Lock()
_KERNEL_NS: dict = {}


def _kernel():
    """The compiled ``vm_run`` (loaded once per process through rctc.jitcache's checked cache), or
    None where numba cannot load it (then one warning, and every program keeps the Python path)."""
    with _KERNEL_LOCK:
        if "run" not in _KERNEL_NS:
            try:
                from rctc.jitcache import load_module, seal_numba_cache
                loaded = load_module(_KERNEL)
                run = loaded["ns"]["vm_run"]
            except Exception as exc:   # no numba / a broken LLVM / an unusable cache: Python path
                import warnings
                warnings.warn(f"rctc.model.vm: compiled program kernel unavailable ({type(exc).__name__}: "
                              f"{str(exc)[:200]}); using the generated Python functions (slower)",
                              RuntimeWarning, stacklevel=2)
                _KERNEL_NS["run"] = None
                return None
            _KERNEL_NS["run"] = run
            _KERNEL_NS["loaded"] = loaded
            _KERNEL_NS["seal"] = lambda: seal_numba_cache(loaded["dir"]) if loaded["numba_cache"] else None
        return _KERNEL_NS["run"]


# ----------------------------------------------------------------------------------------------
# schedules: slots, kernel code and the Python steps, per (mode, input kinds)
# ----------------------------------------------------------------------------------------------
_PY_OPS = {"/", "POW", "SIN", "COS", "EXP", "SQRT"}


class _Consts:
    """The constant objects of one mode (what the Python back end computes with) and the kernel's
    scalar table ``(clo, chi)``."""

    def __init__(self, mode, hooks):
        self.mode, self.hooks = mode, hooks
        self.lo, self.hi, self._index = [], [], {}

    def value(self, c):
        """The Python object the back end uses for the constant operand ``c``."""
        _, kind, v = c
        if kind == "int":
            if self.mode != "riv" and abs(v) > _EXACT_INT:
                raise UnsupportedProgram(f"integer constant {v} beyond 2^53")
            return v
        if kind == "flt":
            return self.hooks["FLT"](v)
        return self.hooks["RAT"](*v)

    def scalar(self, obj) -> int:
        """Index of the constant ``obj`` (a number or a 0-d interval) in the kernel's table."""
        RIv = _T.RIv
        if isinstance(obj, RIv):
            lo, hi = float(obj.lo), float(obj.hi)
        elif self.mode == "riv":
            lo, hi = RIv._exact(obj)
            lo, hi = float(lo), float(hi)
        else:
            lo = hi = float(obj)
        key = (lo, hi, math.copysign(1.0, lo), math.copysign(1.0, hi))
        k = self._index.get(key)
        if k is None:
            k = self._index[key] = len(self.lo)
            self.lo.append(lo)
            self.hi.append(hi)
        return k


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _const_op(op, a, b, hooks):
    """``op`` on constant objects, as the Python back end evaluates it."""
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if op == "/":
        return a / b
    if op == "neg":
        return -a
    if op == "POW":
        return hooks["POW"](a, b)
    return hooks[op](a)


def _binary_code(mode, op, A, B):
    """``(opcode, a, b, kind)`` of a kernel operation on resolved operands (``("slot", s, kind)``
    or ``("const", index)``); ``kind`` of the result."""
    if mode == "riv":
        if A[0] == "slot" and B[0] == "slot":
            return {"+": "I_ADD", "-": "I_SUB", "*": "I_MUL"}[op], A[1], B[1], "I"
        if A[0] == "slot":
            return {"+": "I_ADDC", "-": "I_SUBC", "*": "I_MULC"}[op], A[1], B[1], "I"
        if op == "-":
            return "I_CSUB", A[1], B[1], "I"
        return {"+": "I_ADDC", "*": "I_MULC"}[op], B[1], A[1], "I"
    ka = A[2] if A[0] == "slot" else "C"
    kb = B[2] if B[0] == "slot" else "C"
    kind = "B" if "B" in (ka, kb) else "F"
    name = {"+": "ADD", "-": "SUB", "*": "MUL"}[op]
    if op != "-" and (ka, kb) in (("F", "B"), ("C", "B"), ("C", "F")):
        A, B, ka, kb = B, A, kb, ka          # commutative: the B (else F) operand first
    return f"{kind}_{name}_{ka}{kb}", A[1], B[1], kind


def _last_uses(ops, outs) -> dict:
    """The index of the last operation reading each name (outputs: after the last one)."""
    last = {}
    for i, (_out, _op, a, b) in enumerate(ops):
        for x in (a, b):
            if isinstance(x, tuple) and x[0] == "ref":
                last[x[1]] = i
    for o in outs:
        if o[0] == "ref":
            last[o[1]] = len(ops)
    return last


class Schedule:
    """One program compiled for one mode (``riv``, ``ball``, ``float``) and one tuple of input
    kinds: slots, kernel code and the Python steps between its segments."""

    def __init__(self, parsed, mode: str, kinds: tuple, hooks: dict):
        ops, outs = parsed
        self.mode, self.kinds, self.hooks = mode, kinds, hooks
        self._consts = consts = _Consts(mode, hooks)
        self._last = last = _last_uses(ops, outs)
        self._slots, self._free, self._slot_last = 0, [], {}
        self._env = env = {"PI": ("const", hooks["PI"])}
        self.inputs = []
        for i, k in enumerate(kinds):
            nm = f"x{i}"
            if nm in last:
                s = self._alloc(last[nm])
                env[nm] = ("slot", s, k)
                self.inputs.append((i, s, k))
        self._code, self.steps, self._seg0 = [], [], 0
        for i, line in enumerate(ops):
            self._line(i, *line)
        self._flush()
        self.code = np.array(self._code, dtype=np.int64).reshape(-1, 4)
        self.clo = np.array(consts.lo + [0.0], dtype=float)
        self.chi = np.array(consts.hi + [0.0], dtype=float)
        self.outputs = [self._resolve(o) if o[0] == "ref" and o[1][0] != "x"
                        else (("input", int(o[1][1:])) if o[0] == "ref" else ("const", consts.value(o)))
                        for o in outs]
        self.n_slots = max(1, self._slots)
        self.n_ops = len(ops)
        del self._code, self._env, self._last

    def _flush(self) -> None:
        if len(self._code) > self._seg0:
            self.steps.append(("vm", self._seg0, len(self._code)))
        self._seg0 = len(self._code)

    def _line(self, i, out, op, a, b) -> None:
        """Operation ``i`` (``out = op(a, b)``): folded, aliased, a Python step or kernel code."""
        env, until = self._env, self._last.get(out, -1)
        unary = op not in ("+", "-", "*", "/")
        A = self._resolve(a)
        B = b if unary else self._resolve(b)
        if A[0] == "const" and (unary or B[0] == "const"):
            env[out] = ("const", _const_op(op, A[1], B if unary else B[1], self.hooks))
            return
        alias = self._alias(op, A, B) if self.mode == "riv" else None
        if alias is not None and alias[0] == "slot":
            env[out] = alias
            self._slot_last[alias[1]] = max(self._slot_last[alias[1]], until)
            self._release(i, A, B)
            return
        if alias is not None:        # x * -1 -> -x (RIV)
            op, A = "neg", alias[1]
        if op in _PY_OPS:
            opnds = [x for x in (A, B) if isinstance(x, tuple) and x[0] == "slot"]
            kind = "I" if self.mode == "riv" else ("B" if any(x[2] == "B" for x in opnds) else "F")
            s = self._alloc(until)      # before the release: never an operand's slot
            self._flush()
            self.steps.append(("py", op, s, kind, A, B))
            self._release(i, A, B)
            env[out] = ("slot", s, kind)
            return
        if op == "neg":
            kind = "I" if self.mode == "riv" else A[2]
            opname, x, y = ("I_NEG" if kind == "I" else f"{kind}_NEG"), A[1], 0
        else:
            c = self._consts
            Ak = ("const", c.scalar(A[1])) if A[0] == "const" else A
            Bk = ("const", c.scalar(B[1])) if B[0] == "const" else B
            opname, x, y, kind = _binary_code(self.mode, op, Ak, Bk)
        self._release(i, A, B)
        s = self._alloc(until)
        self._code.append((OP[opname], s, x, y))
        env[out] = ("slot", s, kind)

    def _alloc(self, until: int) -> int:
        s = self._free.pop() if self._free else self._slots
        if s == self._slots:
            self._slots += 1
        self._slot_last[s] = until
        return s

    def _release(self, i, A, B) -> None:
        """Free the slots of the operands whose last reader is operation ``i``."""
        last = self._slot_last
        if A[0] == "slot" and last[A[1]] <= i:
            self._free.append(A[1])
            last[A[1]] = 1 << 62
        if isinstance(B, tuple) and B[0] == "slot" and last[B[1]] <= i:   # (not freed twice: A's is now 2^62)
            self._free.append(B[1])
            last[B[1]] = 1 << 62

    def _resolve(self, x):
        if x[0] == "ref":
            if x[1] not in self._env:
                raise UnsupportedProgram(f"{x[1]} used before it is assigned")
            return self._env[x[1]]
        return ("const", self._consts.value(x))

    def _alias(self, op, A, B):
        """The RIV back end's shortcuts for a number operand: ``x + 0`` and ``x * 1`` are ``x``
        (returned), ``x * -1`` is ``-x`` (returned as ``("neg", x)``)."""
        if self.mode != "riv" or op not in ("+", "*"):
            return None
        for x, c in ((A, B), (B, A)):
            if c[0] == "const" and _is_number(c[1]) and x[0] == "slot":
                if (op == "+" and c[1] == 0) or (op == "*" and c[1] == 1):
                    return x
                if op == "*" and c[1] == -1:
                    return ("neg", x)
        return None

    # -- running ---------------------------------------------------------------------------------
    def run(self, args, shape):
        """The outputs for the arguments ``args`` (kinds as compiled, broadcast ``shape``), in
        blocks of :data:`BLOCK` boxes (the slots of one block stay in cache; every operation is
        elementwise, so the blocks change no bit)."""
        RIv, Ball = _T.RIv, _T.Ball
        N = int(np.prod(shape)) if shape else 1
        cols = [self._columns(args[i], k, N, shape) for i, _s, k in self.inputs]
        res = [(o[1], o[2]) for o in self.outputs if o[0] == "slot"]
        OX = np.empty((len(res), N))
        OY = np.empty((len(res) if self.mode != "float" else 0, N))
        run = _kernel()
        X = Y = None
        for b0 in range(0, N, BLOCK):
            nb = min(BLOCK, N - b0)
            if X is None or X.shape[1] != nb:
                X = np.empty((self.n_slots, nb))
                Y = np.empty((self.n_slots if self.mode != "float" else 1, nb))
            for (_i, s, k), c in zip(self.inputs, cols, strict=True):
                X[s] = c[0][b0:b0 + nb]
                if k != "F":
                    Y[s] = c[1][b0:b0 + nb]
            for st in self.steps:
                if st[0] == "vm":
                    run(self.code, self.clo, self.chi, X, Y, st[1], st[2])
                else:
                    self._py_step(st, X, Y, RIv, Ball)
            seal = _KERNEL_NS.pop("seal", None)      # numba wrote its cache files: make them 0600
            if seal is not None:
                seal()
            for r, (s, k) in enumerate(res):
                OX[r, b0:b0 + nb] = X[s]
                if k != "F":
                    OY[r, b0:b0 + nb] = Y[s]
        out, r = [], 0
        for o in self.outputs:
            if o[0] == "input":
                out.append(args[o[1]])
            elif o[0] == "const":
                out.append(o[1])
            else:
                m = OX[r].reshape(shape)
                out.append(m if o[2] == "F" else (RIv(m, OY[r].reshape(shape)) if o[2] == "I"
                                                 else Ball.mr(m, OY[r].reshape(shape))))
                r += 1
        return out

    @staticmethod
    def _columns(x, k, N, shape):
        """An input's end points / midpoint-radius / values as arrays of length ``N``."""
        parts = (x.lo, x.hi) if k == "I" else ((x.m, x.r) if k == "B" else (x,))
        return [np.broadcast_to(np.asarray(p, dtype=float), shape).reshape(-1) if np.ndim(p)
                else np.full(N, float(p)) for p in parts]

    def _py_step(self, st, X, Y, RIv, Ball):
        """One operation through the back end's Python hook, on row views."""
        _, op, s, kind, A, B = st

        def obj(x):
            if not isinstance(x, tuple):
                return x                 # the exponent of POW
            if x[0] == "const":
                return x[1]
            if x[2] == "I":
                return RIv(X[x[1]], Y[x[1]])
            return Ball.mr(X[x[1]], Y[x[1]]) if x[2] == "B" else X[x[1]]

        a = obj(A)
        if op == "/":
            r = operator.truediv(a, obj(B))
        elif op == "POW":
            r = self.hooks["POW"](a, B)
        else:
            r = self.hooks[op](a)
        if kind == "I":
            if not isinstance(r, RIv):
                r = RIv(*RIv._exact(r))
            X[s], Y[s] = r.lo, r.hi
        elif kind == "B":
            if not isinstance(r, Ball):
                raise UnsupportedProgram(f"{op} of a ball gave {type(r).__name__}")
            X[s], Y[s] = r.m, r.r
        else:
            if isinstance(r, (Ball, RIv)):
                raise UnsupportedProgram(f"{op} of a float gave {type(r).__name__}")
            X[s] = r


# ----------------------------------------------------------------------------------------------
# the entry point used by Program.function
# ----------------------------------------------------------------------------------------------
_MODES = {"riv": "riv", "ball": "ball", "float": "float"}


def _parsed(program):
    p = getattr(program, "_vm_parsed", None)
    if p is None:
        try:
            p = parse_program(program.source, program.n_inputs)
        except UnsupportedProgram:
            p = False
        program._vm_parsed = p
    return p


def box_cells(program) -> int:
    """Values kept per box while ``program`` runs on a batch: its outputs where the VM runs it
    (the slots are per block of :data:`BLOCK` boxes, not per box), every line otherwise (the
    generated Python function keeps every intermediate alive)."""
    if vm_enabled() and _parsed(program):
        return max(1, program.n_outputs)
    return max(1, program.n_ops)


def _kinds_and_shape(mode, args):
    """Input kinds and the broadcast shape (any: the operations are elementwise, the VM runs on
    the flattened boxes), or None where the VM does not apply (the Python path then runs: e.g. a
    plain float input in RIV, Python ints, integer arrays)."""
    RIv, Ball = _T.RIv, _T.Ball
    kinds, shapes = [], []
    for x in args:
        if mode == "riv":
            if not isinstance(x, RIv):
                return None
            kinds.append("I")
            parts = (x.lo, x.hi)
        elif isinstance(x, Ball):
            if mode != "ball":
                return None
            kinds.append("B")
            parts = (x.m, x.r)
        elif isinstance(x, RIv):
            return None
        else:
            kinds.append("F")
            parts = (x,)
        for y in parts:
            if isinstance(y, np.ndarray):
                if y.dtype != np.float64:
                    return None
                shapes.append(y.shape)
            elif not isinstance(y, (float, np.floating)):
                return None
    try:
        shape = np.broadcast_shapes(*shapes) if shapes else ()
    except ValueError:
        return None
    return tuple(kinds), shape


def vm_function(program, backend):
    """``program``'s function on ``backend`` through the VM, or None where it does not apply (not
    a tape program, a back end without a VM mode, ``RCTC_VM=0``)."""
    mode = _MODES.get(getattr(backend, "name", None))
    if mode is None or not vm_enabled():
        return None
    if _parsed(program) and _kernel() is None:
        return None
    parsed = _parsed(program)
    if not parsed:
        return None
    cache = program.__dict__.setdefault("_vm_schedules", {})

    def python(*args):
        return program._python_function(backend)(*args)

    def f(*args):
        ks = _kinds_and_shape(mode, args)
        if ks is None or len(args) != program.n_inputs:
            return python(*args)
        kinds, shape = ks
        sch = cache.get((mode, kinds))
        if sch is None:
            try:
                sch = Schedule(parsed, mode, kinds, backend.hooks)
            except UnsupportedProgram:
                sch = False
            cache[(mode, kinds)] = sch
        if sch is False:
            return python(*args)
        return sch.run(args, shape)

    return f
