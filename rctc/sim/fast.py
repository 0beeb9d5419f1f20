"""Compiled batched dynamics and closed loop for any :class:`~rctc.model.interface.DynamicsModel`,
generated from the model's straight-line program and compiled with numba (issue 15).

Why numba: it ships LLVM in its wheel, so ``pip install rctc`` gives compiled kernels on a
machine without a C compiler; ``numba.prange`` spreads a batch over the cores; ``cache=True``
stores the machine code so that a second process does not recompile.  (The C kernels of
:mod:`rctc.sim.kernels` need gcc at run time; CasADi's code generation needs a compiler too, and
its interpreted ``Function.map`` is 3-10x slower than these kernels: analysis/bench_dynamics.py.)

Pipeline per structure (a plant program and a controller/nominal program):

1. :func:`rctc.sim.numba_codegen.program_function` translates each program's text (parsed and
   whitelisted, never executed) into a numba function ``plant_dyn`` / ``nom_dyn``;
2. the module = a header, those functions and the generic kernels of
   :data:`rctc.sim.fast_template.KERNEL_TEMPLATE` (Cholesky solve, batched terms / forward /
   inverse dynamics / rho, the RK4 closed loop of every controller);
3. the module is written into the per-user kernel cache of :mod:`rctc.sim.kernels` (0700
   directory, owner and mode checked) as ``numba-<hash>/rctc_numba_<hash>.py`` (``<hash>``: the
   SHA-256 of the source; one 0700 directory per module); before use its bytes are read by
   :func:`rctc.sim.kernels.open_checked` (the same owner/mode/regular-file check as the C
   kernels' ``.so``) and re-hashed against the name, and *those* bytes are compiled and executed
   (what runs is what was hashed); numba's own cache (``cache=True``: ``__pycache__`` inside the
   module's directory, so keyed by the program hash; its ``.nbi/.nbc`` files are pickles, so the
   subdirectory is created 0700 and checked, every file in it must be a regular file of the
   user, not group/world-writable -- numba's files are set to 0600 after it writes them -- and
   numba's cache is switched off for the module if anything fails) makes later processes skip
   the LLVM compilation.

SIMD lanes (forward dynamics): ``batch_forward_lanes`` evaluates ``LANES`` = 8 states per
vector instruction -- the forward program (:func:`forward_program`: the smallest of the dynamics
program, CRBA + RNEA and ABA) and a straight-line Cholesky solve are one loop over the lanes of
a structure-of-arrays work vector (:func:`rctc.sim.numba_codegen.lanes_function`), sines and
cosines come from a libm-free vectorisable ``sincos_k`` (<= 2 ulp of libm); for the same program
the bits equal the one-state-at-a-time kernel's (``kernel="scalar"``; tested), whatever the block
size (``fwd_lanes`` of :func:`fast_dynamics`; 8 measured fastest for UR5 and Panda against 4, 16
and 32, and CRBA + RNEA against ABA: ``analysis/bench_dynamics.py --variants``).  One parameter
vector shared by every state is passed as one row (never broadcast and copied per state).

SIMD lanes (closed loop): ``simulate_lanes`` (:mod:`rctc.sim.lanes_loop`) advances a block of
``CLL`` runs together (32 for small programs, 8 for large ones: :func:`default_cl_lanes`) in
structure-of-arrays form -- every stage a few loops over the block's runs with constant slot
offsets, which LLVM vectorises; a run that diverges is masked.  Every run is computed by the
operations of the one-run-at-a-time ``simulate_batch`` in its order, so the bits are
``simulate_batch``'s (tested for every controller, update mode, disturbance and for URDF arms);
``simulate(kernel="lanes")`` (default) runs it, ``kernel="scalar"`` the reference.

Parallelism: every batch row (a state or a closed-loop run) is computed by the same
instructions whatever the thread count, so results for 1 and 2 threads are bit-identical
(tested); :func:`set_threads` / the ``threads`` argument of :func:`rctc.sim.simulate`.

Units: SI throughout (rad, rad/s, rad/s^2, N m).
"""
from __future__ import annotations

import contextlib
import functools
import threading
import time

import numpy as np
import sympy as sp

from rctc.errors import InputError
from rctc.jitcache import _load, _numba_cache_reason, _seal_numba_cache  # noqa: F401  (fast._load: tests)
from rctc.model.program import compile_program
from rctc.sim.fast_template import KERNEL_TEMPLATE, LANES_LOOP_TEMPLATE
from rctc.sim.lanes_loop import lanes_loop_functions
from rctc.sim.lanes_loop import slots as loop_slots
from rctc.sim.numba_codegen import DYNAMICS_GROUPS, cholesky_solve_lines, lanes_function, program_function

__all__ = ["FastDynamics", "fast_dynamics", "numba_available", "set_threads", "expressions_program",
           "module_source", "threads"]

_LOCK = threading.Lock()
_MODULES: dict = {}


@functools.lru_cache(maxsize=1)
def numba_available() -> str | None:
    """None if numba imports, else why not (one line)."""
    try:
        import numba  # noqa: F401
    except Exception as exc:  # ImportError, or a broken LLVM: the reason is reported
        return f"numba cannot be imported ({type(exc).__name__}: {exc})".splitlines()[0]
    return None


def set_threads(k: int | None) -> int:
    """Use ``k`` threads (default: all of numba's) for the parallel kernels; returns the count."""
    import numba
    top = int(numba.config.NUMBA_NUM_THREADS)
    k = top if k is None else int(k)
    if k < 1:
        raise InputError("threads", "an integer >= 1", k)
    numba.set_num_threads(min(k, top))
    return min(k, top)


@contextlib.contextmanager
def threads(k: int | None):
    """Context manager: :func:`set_threads` ``k`` inside, the previous count restored after."""
    import numba
    old = numba.get_num_threads()
    set_threads(k)
    try:
        yield
    finally:
        numba.set_num_threads(old)


# ----------------------------------------------------------------------------------------------
# programs
# ----------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _expressions_program(ex):
    n = ex.n
    v = sp.symbols(f"_fv1:{n + 1}", real=True)
    sg = sp.symbols(f"_fsg1:{n + 1}", real=True)
    rep = {sp.sign(d): s for d, s in zip(ex.dq, sg, strict=True)}
    F = [f.xreplace(rep) for f in ex.F]
    outs = list(ex.M) + list(ex.C * sp.Matrix(v)) + list(ex.G) + F
    return compile_program(tuple(ex.q) + tuple(ex.dq) + tuple(v) + tuple(sg) + tuple(ex.theta), outs)


def expressions_program(ex):
    """The dynamics program (inputs ``q, dq, v, sgn, theta``; outputs ``M`` row-major, ``C v``,
    ``G``, ``F``) of a :class:`rctc.sim.expressions.DynamicsExpressions` (e.g. the paper's
    printed eq. 37, which is not a :class:`~rctc.model.interface.DynamicsModel`)."""
    return _expressions_program(ex)


#: states per structure-of-arrays block of the lanes kernels (AVX-512: 8 doubles per register)
LANES = 8


def _fwd_slots(n: int, p: int) -> dict:
    """Slots of the work array of ``fwd_lanes`` (each ``LANES`` doubles): sin, cos of q, then q,
    dq, v (unused: v = dq), sign(dq), theta, tau, and the result ddq."""
    return {"sn": 0, "cn": n, "q": 2 * n, "dq": 3 * n, "v": 4 * n, "sg": 5 * n, "th": 6 * n,
            "tau": 6 * n + p, "out": 7 * n + p}


def _fwd_tail(n: int, sl: dict, exprs, ins, W) -> list:
    """Forward dynamics after the dynamics program (inside the lanes loop): ``r = tau - C dq - G
    - F`` in ``batch_forward``'s order, then the straight-line Cholesky solve."""
    nn = n * n
    lines = [f"_tau{i} = {W(sl['tau'] + i)}" for i in range(n)]
    r = [f"(((_tau{i} - {exprs[nn + i]}) - {exprs[nn + n + i]}) - {exprs[nn + 2 * n + i]})"
         for i in range(n)]
    M = [[exprs[i * n + j] for j in range(n)] for i in range(n)]
    return lines + cholesky_solve_lines(n, M, r, [sl["out"] + i for i in range(n)], W)


#: input groups of the forward-dynamics programs of spatial arms (``model.programs.forward_*``)
FORWARD_GROUPS = ("q", "dq", "tau", "sg", "th")


def _solve_ops(n: int) -> int:
    return n * (n + 1) * (n + 2) // 6 + n * n


def forward_program(model):
    """``(kind, program)``: the forward-dynamics program the lanes kernel evaluates for ``model``
    -- the one with the fewest operations (the linear solve counted) among its dynamics program
    (``kind="dynamics"``: ``M``, ``C v`` with ``v = dq``, ``G``, ``F``, then Cholesky), and, when
    the model offers them (URDF arms), CRBA + one RNEA pass (``"crba"``: lower triangle of ``M``
    and ``tau - C dq - G - F``, then Cholesky) and the articulated-body algorithm (``"aba"``:
    ``ddq`` itself)."""
    dyn = getattr(model, "dynamics", None)
    dyn = dyn if hasattr(dyn, "source") else expressions_program(model)
    n = model.n
    cands = [(dyn.n_ops + _solve_ops(n), 0, "dynamics", dyn)]
    parts = getattr(model, "programs", None)
    for i, (kind, solve) in enumerate((("crba", True), ("aba", False))):
        prog = getattr(parts, f"forward_{kind}", None)
        if prog is not None:
            cands.append((prog.n_ops + (_solve_ops(n) if solve else 0), i + 1, kind, prog))
    _, _, kind, prog = min(cands)
    return kind, prog


def _fwd_lanes_source(kind: str, prog, n: int, p: int, sl: dict, lanes: int = LANES) -> str:
    if kind == "dynamics":
        return lanes_function(prog, "fwd_lanes", DYNAMICS_GROUPS, (n, n, n, n, p), lanes, sl,
                              tail=functools.partial(_fwd_tail, n, sl), alias={"v": "dq"})
    nl = n * (n + 1) // 2
    want = n if kind == "aba" else nl + n
    if prog.n_inputs != 4 * n + p or prog.n_outputs != want:
        raise InputError(f"model.programs.forward_{kind}", f"a program with {4 * n + p} inputs and "
                         f"{want} outputs", (prog.n_inputs, prog.n_outputs))
    if kind == "aba":
        return lanes_function(prog, "fwd_lanes", FORWARD_GROUPS, (n, n, n, n, p), lanes, sl)

    def tail(exprs, ins, W):
        lower = {}
        k = 0
        for i in range(n):
            for j in range(i + 1):
                lower[i, j] = exprs[k]
                k += 1
        M = [[lower.get((i, j)) for j in range(n)] for i in range(n)]
        return cholesky_solve_lines(n, M, exprs[nl:], [sl["out"] + i for i in range(n)], W)

    return lanes_function(prog, "fwd_lanes", FORWARD_GROUPS, (n, n, n, n, p), lanes, sl, tail=tail)


#: the generated closed-loop functions are inlined into the driver when plant + nominal programs
#: have at most this many operations (no call overhead); larger ones are called
CL_INLINE_OPS = 2000
#: runs per block of the lanes closed loop (``simulate_lanes``) for programs of at most / more
#: than ``CL_INLINE_OPS`` operations: 32 runs = 4 independent 8-wide vector chains per
#: operation (measured on the paper arm: 1.9x the rate of 8 runs, analysis/bench_sim.py); large
#: programs keep 8 (the work vector of 32 runs would not stay in the L1 cache)
CL_LANES_SMALL = 32
CL_LANES = 8


def default_cl_lanes(plant_program, nominal_program) -> int:
    """Runs per block of ``simulate_lanes`` for these programs (``CL_LANES_SMALL`` or ``CL_LANES``)."""
    small = plant_program.n_ops + nominal_program.n_ops <= CL_INLINE_OPS
    return CL_LANES_SMALL if small else CL_LANES


def module_source(plant_program, nominal_program, n: int, p: int, forward=None, cl_lanes=None,
                  fwd_lanes=None) -> str:
    """The complete generated module (see the module docstring); ``forward``: ``(kind,
    program)`` of :func:`forward_program` for the lanes forward dynamics (default: the plant's
    dynamics program); ``fwd_lanes``: states per block of ``batch_forward_lanes`` (default
    ``LANES``)."""
    n_out = n * n + 3 * n
    for prog in (plant_program, nominal_program):
        if prog.n_inputs != 4 * n + p or prog.n_outputs != n_out:
            raise InputError("model.dynamics", f"a program with {4 * n + p} inputs and {n_out} "
                             "outputs (q, dq, v, sgn, theta -> M, C v, G, F)",
                             (prog.n_inputs, prog.n_outputs))
    sizes = (n, n, n, n, p)
    plant = program_function(plant_program, "plant_dyn", DYNAMICS_GROUPS, sizes)
    if nominal_program.source == plant_program.source and nominal_program.zero == plant_program.zero:
        nom = "nom_dyn = plant_dyn\n"
    else:
        nom = "@njit(**_JIT)\n" + program_function(nominal_program, "nom_dyn", DYNAMICS_GROUPS, sizes)
    sl = _fwd_slots(n, p)
    kind, fprog = forward if forward is not None else ("dynamics", plant_program)
    fl = LANES if fwd_lanes is None else int(fwd_lanes)
    if not 1 <= fl <= 64:   # the template's CHUNK (64 states) holds at least one block
        raise InputError("fwd_lanes", "an integer in [1, 64]", fl)
    lanes = _fwd_lanes_source(kind, fprog, n, p, sl, fl)
    head = ('"""Generated by rctc.sim.fast (issue 15); do not edit: the file name is the SHA-256 of '
            'this text."""\nimport math\n\nimport numpy as np\nfrom numba import njit, prange\n\n'
            f"N = {n}\nNP = {p}\nNN = {n * n}\nNO = {n_out}\nLANES = {fl}\n"
            + "".join(f"F{k.upper()} = {v}\n" for k, v in sl.items() if k not in ("sn", "cn"))
            + f"NWF = {sl['out'] + n}\n")
    cll = default_cl_lanes(plant_program, nominal_program) if cl_lanes is None else int(cl_lanes)
    inline = plant_program.n_ops + nominal_program.n_ops <= CL_INLINE_OPS
    head += f"CLL = {cll}\n" + "".join(f"L_{k} = {v}\n" for k, v in loop_slots(n, p).items())
    loop = lanes_loop_functions(plant_program, nominal_program, n, p, cll, inline)
    parts = [head, KERNEL_TEMPLATE.split("\n\n\n", 1)[0], "\n\n@njit(**_JIT)\n" + plant, "\n" + nom,
             "\n\n@njit(**_JIT)\n" + lanes, "\n\n" + KERNEL_TEMPLATE.split("\n\n\n", 1)[1],
             "\n\n" + loop, "\n" + LANES_LOOP_TEMPLATE.replace("LANES", "CLL")]
    return "".join(parts)


# ----------------------------------------------------------------------------------------------
# cache: write, verify, load
# ----------------------------------------------------------------------------------------------
class FastDynamics:
    """Compiled batched dynamics of one plant structure and one nominal (controller) structure.

    Build with :func:`fast_dynamics`.  All methods broadcast over leading axes:
    ``q, dq, v, ddq, tau (..., n)``; ``theta (..., p)`` or ``(p,)``.

    * :meth:`terms` -> ``M (..., n, n)``, ``C v``, ``G``, ``F`` ``(..., n)`` (``F`` with
      ``sign(dq)``, ``numpy.sign`` convention: 0 at 0);
    * :meth:`M`, :meth:`Cv`, :meth:`G`, :meth:`F`;
    * :meth:`inverse_dynamics` ``tau = M ddq + C dq + G + F``;
    * :meth:`forward_dynamics` ``ddq = M^-1 (tau - C dq - G - F)`` (Cholesky solve);
    * :meth:`rho` the complete mismatch without ``tau_d`` (DESIGN.md).

    ``info`` records the SHA-256 of the generated module, its cache path, whether it was
    written, and the code-generation / load / first-call compile times [s].
    """

    def __init__(self, plant_program, nominal_program, n: int, p: int, forward=None, cl_lanes=None,
                 fwd_lanes=None):
        self.n, self.p = int(n), int(p)
        self.forward_kind = "dynamics" if forward is None else forward[0]
        self.cl_lanes = (default_cl_lanes(plant_program, nominal_program) if cl_lanes is None
                         else int(cl_lanes))
        t0 = time.perf_counter()
        self.fwd_lanes = LANES if fwd_lanes is None else int(fwd_lanes)
        src = module_source(plant_program, nominal_program, self.n, self.p, forward, self.cl_lanes,
                            self.fwd_lanes)
        t1 = time.perf_counter()
        with _LOCK:
            loaded = _MODULES.get(src)
            if loaded is None:
                loaded = _MODULES[src] = _load(src)
        self.source = src
        self._ns = loaded["ns"]
        self.info = {"sha256": loaded["sha256"], "path": loaded["path"], "dir": loaded["dir"],
                     "written": loaded["written"],
                     "numba_cache": loaded["numba_cache"], "codegen_seconds": t1 - t0,
                     "load_seconds": loaded["load_seconds"], "compile_seconds": {}}

    def _call(self, name: str, *args):
        f = self._ns[name]
        if name not in self.info["compile_seconds"]:
            t0 = time.perf_counter()
            f(*args)
            self.info["compile_seconds"][name] = time.perf_counter() - t0
            if self.info["numba_cache"]:
                _seal_numba_cache(self.info["dir"])
            return
        f(*args)

    def kernel(self, name: str):
        """The raw numba dispatcher ``name`` of the generated module (e.g. ``simulate_batch``)."""
        return self._ns[name]

    # ----- argument handling -----------------------------------------------------------------
    def _rows(self, arrays, widths, names):
        arrs = [np.asarray(a, dtype=float) for a in arrays]
        for a, w, nm in zip(arrs, widths, names, strict=True):
            if a.ndim < 1 or a.shape[-1] != w:
                raise InputError(nm, f"an array of shape (..., {w})", a.shape)
        lead = np.broadcast_shapes(*[a.shape[:-1] for a in arrs])
        B = int(np.prod(lead)) if lead else 1
        rows = [np.ascontiguousarray(np.broadcast_to(a, lead + (w,)).reshape(B, w))
                for a, w in zip(arrs, widths, strict=True)]
        return lead, B, rows

    def _theta(self, theta):
        if theta is None:
            raise InputError("theta", f"a parameter vector of shape ({self.p},) or (..., {self.p})", None)
        return theta

    def terms(self, q, dq, v, theta, sign=None):
        """``(M, C v, G, F)`` at the states (``sign`` overrides ``numpy.sign(dq)`` in ``F``)."""
        n = self.n
        sg = np.sign(np.asarray(dq, dtype=float)) if sign is None else sign
        lead, B, (Q, DQ, V, SG, TH) = self._rows((q, dq, v, sg, self._theta(theta)),
                                                 (n, n, n, n, self.p), ("q", "dq", "v", "sign", "theta"))
        out = np.empty((B, n * n + 3 * n))
        self._call("batch_terms", Q, DQ, V, SG, TH, out)
        nn = n * n
        return (out[:, :nn].reshape(lead + (n, n)), out[:, nn:nn + n].reshape(lead + (n,)),
                out[:, nn + n:nn + 2 * n].reshape(lead + (n,)), out[:, nn + 2 * n:].reshape(lead + (n,)))

    def M(self, q, theta):
        z = np.zeros(np.shape(q))
        return self.terms(q, z, z, theta)[0]

    def Cv(self, q, dq, v, theta):
        return self.terms(q, dq, v, theta)[1]

    def G(self, q, theta):
        z = np.zeros(np.shape(q))
        return self.terms(q, z, z, theta)[2]

    def F(self, dq, theta):
        dq = np.asarray(dq, dtype=float)
        return self.terms(np.zeros(dq.shape), dq, np.zeros(dq.shape), theta)[3]

    def forward_dynamics(self, q, dq, tau, theta, kernel: str = "lanes"):
        """``ddq`` by the lanes kernel (``LANES`` states per vector instruction) or, with
        ``kernel="scalar"``, one state at a time (the same bits)."""
        n = self.n
        theta = np.asarray(self._theta(theta), dtype=float)
        shared = theta.ndim == 1
        if shared:   # one parameter vector for every state: checked, never broadcast or copied per state
            if theta.shape != (self.p,):
                raise InputError("theta", f"an array of shape (..., {self.p})", theta.shape)
            lead, B, (Q, DQ, T) = self._rows((q, dq, tau), (n, n, n), ("q", "dq", "tau"))
            TH = np.ascontiguousarray(theta[None])
        else:
            lead, B, (Q, DQ, T, TH) = self._rows((q, dq, tau, theta), (n, n, n, self.p),
                                                 ("q", "dq", "tau", "theta"))
        out = np.empty((B, n))
        if kernel == "lanes":
            self._call("batch_forward_lanes", Q, DQ, T, TH, out)
        elif kernel == "scalar":
            if shared:
                TH = np.ascontiguousarray(np.broadcast_to(TH, (B, self.p)))
            self._call("batch_forward", Q, DQ, T, TH, out)
        else:
            raise InputError("kernel", "'lanes' or 'scalar'", kernel)
        return out.reshape(lead + (n,))

    def inverse_dynamics(self, q, dq, ddq, theta):
        n = self.n
        lead, B, (Q, DQ, A, TH) = self._rows((q, dq, ddq, self._theta(theta)), (n, n, n, self.p),
                                             ("q", "dq", "ddq", "theta"))
        out = np.empty((B, n))
        self._call("batch_inverse", Q, DQ, A, TH, out)
        return out.reshape(lead + (n,))

    def rho(self, q, dq, dq_r, ddq_r, ddq_d, theta, theta0, sign=None):
        """``rho = M ddq_r + C dq_r + F + G - (M0 ddq_d + C0 dq + F0 + G0)`` (without ``tau_d``),
        plant at ``theta``, nominal at ``theta0``; both use ``sign`` (default ``sign(dq)``)."""
        n = self.n
        sg = np.sign(np.asarray(dq, dtype=float)) if sign is None else sign
        lead, B, rows = self._rows((q, dq, dq_r, ddq_r, ddq_d, sg, self._theta(theta), theta0),
                                   (n,) * 6 + (self.p, self.p),
                                   ("q", "dq", "dq_r", "ddq_r", "ddq_d", "sign", "theta", "theta0"))
        out = np.empty((B, n))
        self._call("batch_rho", *rows, out)
        return out.reshape(lead + (n,))


_FAST: dict = {}


def fast_dynamics(plant, nominal=None, cl_lanes=None, fwd_lanes=None) -> FastDynamics:
    """The compiled kernels for ``plant`` (and the controller's ``nominal`` structure, default the
    plant's): each a :class:`~rctc.model.interface.DynamicsModel` (its ``dynamics`` program) or a
    :class:`~rctc.sim.expressions.DynamicsExpressions`.  Cached per structure (and block size
    ``cl_lanes`` of ``simulate_lanes``, default :func:`default_cl_lanes`, and states per block
    ``fwd_lanes`` of the lanes forward dynamics, default ``LANES``) in the process."""
    nominal = plant if nominal is None else nominal

    def prog(m):
        dyn = getattr(m, "dynamics", None)
        if dyn is not None and hasattr(dyn, "source"):
            return dyn, m.n, len(m.theta)
        return expressions_program(m), m.n, len(m.theta)

    pp, n, p = prog(plant)
    npg, n2, p2 = prog(nominal)
    if (n2, p2) != (n, p):
        raise InputError("nominal", f"a model with {n} joints and {p} parameters", (n2, p2))
    fw = forward_program(plant)
    cl_lanes = default_cl_lanes(pp, npg) if cl_lanes is None else int(cl_lanes)
    if cl_lanes < 1:
        raise InputError("cl_lanes", "an integer >= 1", cl_lanes)
    key = (pp.source, tuple(pp.zero), npg.source, tuple(npg.zero), fw[0], fw[1].source, cl_lanes, fwd_lanes)
    fd = _FAST.get(key)
    if fd is None:
        fd = _FAST[key] = FastDynamics(pp, npg, n, p, fw, cl_lanes, fwd_lanes)
    return fd
