"""Record straight-line programs by running generic scalar code on tracer values, and
differentiate them in forward mode (issue 12: models without exact SymPy expressions).

A :class:`Tape` hands out :class:`Node` inputs; arithmetic on nodes (``+ - * /``, integer ``**``)
and the tape's functions (:meth:`Tape.sin`, ``cos``, ``sqrt``, ``exp``) append one line each to
the tape; :meth:`Tape.program` turns chosen outputs into a :class:`rctc.model.program.Program`,
the same straight-line program type the SymPy sources produce, so it runs on every back end
(NumPy floats, intervals, balls, arb, CasADi).

Constants are exact.  Python ints, floats (exact binary rationals) and ``Fraction`` s are folded
in exact rational arithmetic (``Fraction``), never in floating point, and printed as ``(p)``,
``FLT(x)`` (a dyadic rational that is a double) or ``RAT(p, q)``; the arb back end therefore
evaluates them exactly.  Folding keeps structural zeros: ``x * 0`` is the constant ``0``, so an
output that is symbolically zero is flagged in ``Program.zero`` exactly as for SymPy programs.
Transcendental functions of constants are emitted, not folded (except ``sin(0)``, ``cos(0)``).

Any existing :class:`~rctc.model.program.Program` can be re-recorded onto a tape with
:meth:`Tape.backend` (``program.run(tape.backend(), nodes)``), which is how programs compose;
running a program on :class:`Dual` values (:func:`dual_backend`) records its derivatives.

Example::

    tp = Tape(2)
    x, y = tp.inputs
    prog = tp.program([x * tp.sin(y), x * x])
    prog.run(FLOAT, [2.0, 0.5])          # [2 sin 0.5, 4]
"""
from __future__ import annotations

import itertools
import math
from fractions import Fraction
from numbers import Rational
from types import SimpleNamespace

_TAPE_IDS = itertools.count()

__all__ = ["Tape", "Node", "Dual", "dual_backend", "const", "is_const", "is_zero"]


def const(x) -> Fraction | int:
    """``x`` as an exact constant (int or Fraction); floats must be finite."""
    if isinstance(x, bool):
        raise TypeError("bool is not a numeric constant")
    if isinstance(x, int):
        return x
    if isinstance(x, Fraction):
        return x.numerator if x.denominator == 1 else x
    if isinstance(x, Rational):
        return const(Fraction(int(x.numerator), int(x.denominator)))
    xf = float(x)
    if not math.isfinite(xf):
        raise ValueError(f"non-finite constant {x!r}")
    return const(Fraction(xf))


def is_const(x) -> bool:
    return not isinstance(x, (Node, Dual))


def is_zero(x) -> bool:
    return is_const(x) and const(x) == 0


def _src(c) -> str:
    c = const(c)
    if isinstance(c, int):
        return f"({c})"
    q = c.denominator
    if q & (q - 1) == 0 and abs(c.numerator) < 2 ** 53:
        return f"FLT({float(c)!r})"
    return f"RAT({c.numerator}, {c.denominator})"


class Node:
    """One recorded value of a :class:`Tape` (an input or the result of one line)."""

    __slots__ = ("tape", "ref")
    __array_priority__ = 1000

    def __init__(self, tape: "Tape", ref: str):
        self.tape, self.ref = tape, ref

    # --- arithmetic (a Dual operand is handled by the Dual) --------------------------------------
    def __add__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.add(self, o)

    def __radd__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.add(o, self)

    def __sub__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.sub(self, o)

    def __rsub__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.sub(o, self)

    def __mul__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.mul(self, o)

    def __rmul__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.mul(o, self)

    def __truediv__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.div(self, o)

    def __rtruediv__(self, o):
        if isinstance(o, Dual):
            return NotImplemented
        return self.tape.div(o, self)

    def __neg__(self):
        return self.tape.neg(self)

    def __pos__(self):
        return self

    def __pow__(self, k):
        return self.tape.pow(self, k)

    def __repr__(self) -> str:
        return f"Node({self.ref})"

    def __bool__(self):
        raise TypeError("a traced value has no truth value (no branching on traced data)")


class Tape:
    """A straight-line program under construction with ``n_inputs`` inputs ``x0, x1, ...``."""

    def __init__(self, n_inputs: int):
        self.n_inputs = int(n_inputs)
        self.inputs = tuple(Node(self, f"x{i}") for i in range(self.n_inputs))
        self.lines: list[str] = []
        self._memo: dict[str, Node] = {}

    # --- recording ----------------------------------------------------------------------------
    def _ref(self, x) -> str:
        if isinstance(x, Node):
            if x.tape is not self:
                raise ValueError("a Node of another Tape")
            return x.ref
        return _src(x)

    def _emit(self, rhs: str) -> Node:
        node = self._memo.get(rhs)
        if node is None:
            node = Node(self, f"t{len(self.lines)}")
            self.lines.append(f"    {node.ref} = {rhs}")
            self._memo[rhs] = node
        return node

    def _lift(self, x):
        if isinstance(x, Node):
            return x
        return const(x)

    def add(self, a, b):
        a, b = self._lift(a), self._lift(b)
        if is_const(a) and is_const(b):
            return const(Fraction(a) + Fraction(b))
        if is_zero(a):
            return b
        if is_zero(b):
            return a
        ra, rb = sorted((self._ref(a), self._ref(b)))
        return self._emit(f"{ra} + {rb}")

    def sub(self, a, b):
        a, b = self._lift(a), self._lift(b)
        if is_const(a) and is_const(b):
            return const(Fraction(a) - Fraction(b))
        if is_zero(b):
            return a
        if is_zero(a):
            return self.neg(b)
        if a is b:
            return 0
        return self._emit(f"{self._ref(a)} - {self._ref(b)}")

    def mul(self, a, b):
        a, b = self._lift(a), self._lift(b)
        if is_const(a) and is_const(b):
            return const(Fraction(a) * Fraction(b))
        if is_const(a):
            a, b = b, a
        if is_const(b):
            if b == 0:
                return 0
            if b == 1:
                return a
            if b == -1:
                return self.neg(a)
        ra, rb = sorted((self._ref(a), self._ref(b)))
        return self._emit(f"{ra}*{rb}")

    def div(self, a, b):
        a, b = self._lift(a), self._lift(b)
        if is_const(b):
            if b == 0:
                raise ZeroDivisionError("division by the constant 0 in a traced program")
            if is_const(a):
                return const(Fraction(a) / Fraction(b))
            if b == 1:
                return a
        if is_zero(a):
            return 0
        return self._emit(f"{self._ref(a)}/{self._ref(b)}")

    def neg(self, a):
        a = self._lift(a)
        if is_const(a):
            return const(-Fraction(a))
        return self._emit(f"-{a.ref}")

    def pow(self, a, k):
        if isinstance(k, bool) or not isinstance(k, int):
            raise TypeError(f"only integer powers are traced, got {k!r}")
        a = self._lift(a)
        if k == 0:
            return 1
        if k == 1:
            return a
        if is_const(a):
            return const(Fraction(a) ** k)
        if k < 0:
            return self.div(1, self.pow(a, -k))
        return self._emit(f"POW({a.ref}, {k})")

    def _func(self, hook: str, a, zero_value):
        a = self._lift(a)
        if is_const(a) and a == 0 and zero_value is not None:
            return zero_value
        return self._emit(f"{hook}({self._ref(a)})")

    def sin(self, a):
        return self._func("SIN", a, 0)

    def cos(self, a):
        return self._func("COS", a, 1)

    def exp(self, a):
        return self._func("EXP", a, 1)

    def sqrt(self, a):
        a = self._lift(a)
        if is_const(a) and a in (0, 1):
            return a
        return self._func("SQRT", a, None)

    # --- composition and output ---------------------------------------------------------------
    def backend(self) -> SimpleNamespace:
        """A back end that records a :class:`~rctc.model.program.Program` run onto this tape."""
        def rat(p, q):
            return const(Fraction(int(p), int(q)))

        return SimpleNamespace(name=f"tape-{next(_TAPE_IDS)}", nocache=True, hooks=dict(
            SIN=self.sin, COS=self.cos, EXP=self.exp, SQRT=self.sqrt, POW=self.pow,
            RAT=rat, FLT=const, PI=Node(self, "PI")))

    def program(self, outputs):
        """The :class:`~rctc.model.program.Program` computing ``outputs`` (Nodes or constants)
        from the inputs.  Lines that no output depends on are dropped."""
        from rctc.model.program import Program

        outs = [o if isinstance(o, Node) else const(o) for o in outputs]
        for o in outs:
            if isinstance(o, Node) and o.tape is not self:
                raise ValueError("an output Node of another Tape")
        lines = _live_lines(self.lines, [o.ref for o in outs if isinstance(o, Node)])
        body = "\n".join(lines)
        src = ("def _f(" + ", ".join(f"x{i}" for i in range(self.n_inputs)) + "):\n"
               + (body + "\n" if body else "")
               + "    return [" + ", ".join(o.ref if isinstance(o, Node) else _src(o) for o in outs)
               + "]\n")
        zero = [not isinstance(o, Node) and o == 0 for o in outs]
        return Program.from_source(src, self.n_inputs, zero, len(lines))


def _live_lines(lines, roots) -> list[str]:
    """Keep the lines (``tK = ...``) that the ``roots`` depend on, in order."""
    import re

    tok = re.compile(r"\bt\d+\b")
    need = set(roots)
    keep = []
    for line in reversed(lines):
        lhs, rhs = line.strip().split(" = ", 1)
        if lhs in need:
            keep.append(line)
            need.update(tok.findall(rhs))
    keep.reverse()
    return keep


# ----------------------------------------------------------------------------------------------
# Forward-mode dual numbers over any scalar (floats, Nodes, ...)
# ----------------------------------------------------------------------------------------------
class Dual:
    """``val + sum_k tan[k] eps_k`` with sparse tangents ``tan: dict[int, scalar]``.

    The scalars are whatever the base operations ``ops`` act on (Python floats, Nodes of a
    tape); :func:`dual_backend` builds the hooks so that a Program runs on Duals.
    """

    __slots__ = ("val", "tan", "ops")
    __array_priority__ = 1001

    def __init__(self, val, tan, ops):
        self.val, self.tan, self.ops = val, tan, ops

    def _c(self, o):
        return o if isinstance(o, Dual) else Dual(o, {}, self.ops)

    def __add__(self, o):
        o = self._c(o)
        tan = dict(self.tan)
        for k, v in o.tan.items():
            tan[k] = tan[k] + v if k in tan else v
        return Dual(self.val + o.val, tan, self.ops)

    __radd__ = __add__

    def __neg__(self):
        return Dual(-self.val, {k: -v for k, v in self.tan.items()}, self.ops)

    def __sub__(self, o):
        return self + (-self._c(o))

    def __rsub__(self, o):
        return self._c(o) + (-self)

    def __mul__(self, o):
        if not isinstance(o, Dual):
            if isinstance(o, (int, Fraction)) and not isinstance(o, bool) and o == 0:
                return 0
            return Dual(self.val * o, {k: v * o for k, v in self.tan.items()}, self.ops)
        tan = {k: v * o.val for k, v in self.tan.items()}
        for k, v in o.tan.items():
            w = self.val * v
            tan[k] = tan[k] + w if k in tan else w
        return Dual(self.val * o.val, tan, self.ops)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, Dual):
            return Dual(self.val / o, {k: v / o for k, v in self.tan.items()}, self.ops)
        r = self.val / o.val
        tan = {k: v / o.val for k, v in self.tan.items()}
        for k, v in o.tan.items():
            w = -(r * v) / o.val
            tan[k] = tan[k] + w if k in tan else w
        return Dual(r, tan, self.ops)

    def __rtruediv__(self, o):
        return self._c(o) / self

    def __pow__(self, k):
        return self.ops.POW(self, k)


def _dual_hooks(base: dict) -> dict:
    sin_, cos_, E, Q, P = base["SIN"], base["COS"], base["EXP"], base["SQRT"], base["POW"]

    def chain(x, fx, dfx):
        if not isinstance(x, Dual):
            return fx
        return Dual(fx, {k: dfx * v for k, v in x.tan.items()}, x.ops)

    def sin(x):
        v = x.val if isinstance(x, Dual) else x
        return chain(x, sin_(v), cos_(v) if isinstance(x, Dual) else None)

    def cos(x):
        v = x.val if isinstance(x, Dual) else x
        return chain(x, cos_(v), -sin_(v) if isinstance(x, Dual) else None)

    def exp(x):
        v = x.val if isinstance(x, Dual) else x
        ev = E(v)
        return chain(x, ev, ev)

    def sqrt(x):
        v = x.val if isinstance(x, Dual) else x
        sv = Q(v)
        return chain(x, sv, (1 / (2 * sv)) if isinstance(x, Dual) else None)

    def pw(x, k):
        if not isinstance(x, Dual):
            return P(x, k)
        if k == 0:
            return 1
        if k == 1:
            return x
        v = x.val
        return chain(x, P(v, k), k * P(v, k - 1))

    return dict(base, SIN=sin, COS=cos, EXP=exp, SQRT=sqrt, POW=pw)


def dual_backend(base: SimpleNamespace) -> SimpleNamespace:
    """Back end running a Program on :class:`Dual` values whose components use ``base``."""
    hooks = _dual_hooks(base.hooks)
    ns = SimpleNamespace(name=f"dual-{base.name}", hooks=hooks, base=base,
                         nocache=getattr(base, "nocache", False))
    ns.POW = hooks["POW"]
    return ns


def seed(values, ops: SimpleNamespace, which=None) -> list:
    """Duals for ``values`` with unit tangents ``eps_k`` on positions ``which`` (default all)."""
    idx = range(len(values)) if which is None else which
    idx = {j: k for k, j in enumerate(idx)}
    return [Dual(v, ({idx[j]: 1} if j in idx else {}), ops) for j, v in enumerate(values)]


__all__ += ["seed"]
