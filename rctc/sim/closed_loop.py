"""Fast batched closed-loop simulation of robust computed-torque control: :func:`simulate`.

The plant is the true model ``M(q) ddq + C(q,dq) dq + F(dq) + G(q) + tau_d = tau`` (paper eq. 1)
with any parameter set ``theta_true`` from the box; the controller
(:mod:`rctc.sim.controllers`) uses the nominal model ``theta_nominal`` (default ``box.nominal``).
Units: SI (rad, rad/s, N m, s).

Integration
-----------
Fixed-step classical Runge-Kutta 4, batched over ``B`` parameter sets, integrated in **error
coordinates** ``x = (e, de)`` with ``q = q_d(t) + e`` (so a perfect-model CTC keeps ``e`` at
round-off instead of at the truncation error of integrating ``q``).  The desired trajectory and an
exogenous disturbance are evaluated at the stage times ``t_n, t_n + dt/2, t_n + dt``.

How the discontinuous term is evaluated (``control_update``):

* ``"zoh"`` (default) -- the control torque is computed at the sample instant ``t_n`` from the
  sampled state and held constant over ``[t_n, t_n + dt)``: a sampled-data controller with
  period ``dt``, which is what a digital controller does.  RK4 then integrates a plant that is
  smooth inside each step (except for the plant's own Coulomb friction), ``sign(S)`` is evaluated
  exactly once per step and every stage sees the same branch.  In sliding, ``S`` chatters in a
  band ``O(dt)`` (see :func:`default_s_tolerance`).
* ``"stage"`` -- the control law is re-evaluated at every RK4 stage (the continuous-time law).
  This is the right choice for smooth laws (CTC, boundary layer, PD+G): RK4 keeps its 4th order
  (measured in ``tests/test_simulate.py``).  With ``sign(S)`` the stages may see different
  branches and the order drops to 1 near the surface; results are still consistent.

The worst-case disturbance ``tau_d,i = d_i sign(rho0_i)`` (:meth:`Disturbance.worst_case`) is
sampled and held the same way in both modes.

Backends
--------
``backend="numba"`` (:mod:`rctc.sim.fast`): Python source generated
from the model's straight-line program (``model.dynamics``, so planar and URDF arms alike;
:mod:`rctc.sim.numba_codegen`) plus generic kernels, compiled by numba (LLVM ships in its wheel:
no C compiler needed), cached per user (hash-named, verified module; numba's ``cache=True``), the
batch spread over the cores with ``numba.prange`` (results identical for any thread count).  Same
algorithm as below; sin/cos at the stages and samples by the addition theorem (libm every 16
steps); Cholesky solve.  ``backend="c"``: C code generated once per model structure from the
symbolic model (:mod:`rctc.sim.kernel_source`), compiled with the system C compiler into a
per-user cache whose ``.so`` files are hash-checked before every load (:mod:`rctc.sim.kernels`:
the cache is a trust boundary) and called through ``ctypes``.  The whole time loop, the metrics
and ``rho`` run in C.  ``kernel="lanes"``: blocks of 8 samples advance together in
structure-of-arrays layout, which the compiler vectorises (SIMD across the batch); blocks run in
parallel with OpenMP; ``kernel="scalar"`` is the one-sample-at-a-time reference.
``backend="numpy"`` (:mod:`rctc.sim.numpy_backend`): the same algorithm vectorised over the batch
with NumPy (lambdified fused expressions, closed-form 2x2 solve).  ``backend="auto"`` uses the C
kernel for models with exact expressions when a compiler works and neither a sample period nor a
torque limit is given (no JIT start-up; kept as the default for those models so that their
results keep their bits -- numba's ``simulate_lanes`` is measured faster, reports/benchmarks.md,
but agrees with C only to round-off), else
numba (program models such as URDF arms, no compiler, sampled-data, torque limits), else NumPy,
with one
:class:`~rctc.sim.kernels.KernelUnavailableWarning` per process for each missing one;
``SimulationResult.backend`` records which ran (``"numba"``, ``"c-lanes"``, ``"c"`` or
``"numpy"``) and ``meta["backend_reason"]`` why.  All give the same numbers to round-off
(tested).  The C kernel supports neither ``sample_period > dt`` nor ``torque_limit``.

Metrics (per sample and joint, from the sampled instants ``t_n``; integrals by the trapezoidal
rule): IAE (paper eq. 36), ISE, ITAE, max|e|, max|de|, max|S|, max|S| on ``t >= tail_start``,
reaching time of ``S`` (time after which ``|S_i| <= s_tol_i`` until the end), total variation of
``tau`` and number of sign switches of ``S`` (chattering), peak ``|tau|``, and ``max|rho|`` with
the complete mismatch of DESIGN.md::

    rho = M ddq_r + C dq_r + F + G + tau_d - (M0 ddq_d + C0 dq + F0 + G0)

References
----------
Ahmed, Mary, Jasim, eqs. (1), (8), (11)-(15), (26), (36).  DESIGN.md (conventions, closed loop).
"""

from __future__ import annotations

import ctypes
import os
import time
from dataclasses import dataclass, field

import numpy as np

from rctc.bound.engine import rho_numeric
from rctc.errors import InputError, NumericalError
from rctc.sim.controllers import (
    ComputedTorque,
    PDGravity,
    RobustComputedTorque,
    controller_from_gains,
)
from rctc.sim.disturbance import Disturbance
from rctc.sim.expressions import DynamicsExpressions
from rctc.sim.fast import fast_dynamics, numba_available
from rctc.sim.fast import threads as numba_threads
from rctc.sim.kernel_source import METRICS, N_METRICS
from rctc.sim.kernels import as_double_pointer, compile_kernel, kernel_error, warn_fallback, warn_no_numba
from rctc.sim.numpy_backend import simulate_numpy

__all__ = [
    "SimulationResult",
    "simulate",
    "rho_along",
    "rho_on_trajectory",
    "default_s_tolerance",
    "sampled_mu_min",
    "manipulator_mu_min",
    "validate_theta",
]


# ----------------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------------
@dataclass(eq=False)
class SimulationResult:
    """Outcome of :func:`simulate` for a batch of ``B`` parameter sets.

    Arrays are time-first: ``e, de, tau, rho`` have shape ``(n_rec, B, n)`` (``None`` when not
    recorded), ``t`` is ``(n_rec,)``.  Metrics are ``(B, n)`` (``reaching_time`` ``(B,)``).
    ``status[b]`` is ``"ok"`` or ``"diverged"`` (non-finite state or ``|x| > abort``: a
    mathematical outcome, not an exception; its metrics cover the part before divergence; a run
    whose metrics overflowed to inf/NaN is marked diverged too).  ``backend`` is the backend
    that ran (``"numba"``, ``"c-lanes"``, ``"c"`` or ``"numpy"``); ``meta["backend_reason"]`` says
    why (``"requested"``, the SHA-256 prefix of the verified numba module or C kernel, or why one
    was unavailable).
    """

    t: np.ndarray
    e: np.ndarray | None
    de: np.ndarray | None
    tau: np.ndarray | None
    rho: np.ndarray | None
    q_d: np.ndarray | None
    dq_d: np.ndarray | None
    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    max_abs_e: np.ndarray
    max_abs_de: np.ndarray
    max_abs_S: np.ndarray
    max_abs_S_tail: np.ndarray
    reaching_time: np.ndarray
    tv_tau: np.ndarray
    sign_switches: np.ndarray
    peak_tau: np.ndarray
    max_abs_rho: np.ndarray
    status: np.ndarray
    e_final: np.ndarray
    de_final: np.ndarray
    s_tol: np.ndarray
    gamma: np.ndarray
    dt: float
    t_final: float
    n_steps: int
    control_update: str
    backend: str
    controller: dict
    disturbance: str
    elapsed_seconds: float
    meta: dict = field(default_factory=dict)

    @property
    def batch(self) -> int:
        return self.iae.shape[0]

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    @property
    def sample_steps_per_second(self) -> float:
        return self.batch * self.n_steps / max(self.elapsed_seconds, 1e-12)

    @property
    def S(self) -> np.ndarray | None:
        return None if self.e is None else self.gamma * self.e + self.de

    @property
    def q(self) -> np.ndarray | None:
        return None if self.e is None else self.q_d[:, None, :] + self.e

    @property
    def dq(self) -> np.ndarray | None:
        return None if self.de is None else self.dq_d[:, None, :] + self.de

    def summary(self, index: int | None = None) -> dict:
        """Metrics as plain lists (for JSON); one sample if ``index`` is given."""
        sel = (lambda a: np.asarray(a)[index].tolist()) if index is not None else \
            (lambda a: np.asarray(a).tolist())
        keys = ("iae", "ise", "itae", "max_abs_e", "max_abs_de", "max_abs_S", "max_abs_S_tail",
                "reaching_time", "tv_tau", "sign_switches", "peak_tau", "max_abs_rho", "status")
        return {k: sel(getattr(self, k)) for k in keys}

    def to_dict(self) -> dict:
        return {"dt": self.dt, "t_final": self.t_final, "n_steps": self.n_steps,
                "control_update": self.control_update, "backend": self.backend,
                "controller": self.controller, "disturbance": self.disturbance,
                "s_tol": self.s_tol.tolist(), "elapsed_seconds": self.elapsed_seconds,
                "metrics": self.summary()}


# ----------------------------------------------------------------------------------------------
# simulate
# ----------------------------------------------------------------------------------------------
def default_s_tolerance(dt: float, k, mu_min: float, *, beta: float = 1.0) -> np.ndarray:
    """Band ``|S_i| <= s_tol`` that counts as ``S = 0`` for a sampled switching law.

    With the control held over a step, ``S`` moves by at most about
    ``dt |M^-1|_inf (|k|_1 + |rho|)`` per step; in sliding this gives a chattering band of that
    order.  We use ``beta * dt * n * max(k) / mu_min`` (``mu_min`` = smallest inertia eigenvalue
    over the simulated parameter sets, sampled in ``q``; ``|M^-1|_inf <= sqrt(n)/mu_min``), plus
    1e-9.  On the paper's arm the measured band at ``k = 480``, ``dt = 2e-4`` is 0.58 of this with
    ``beta = 1`` (so ``beta = 1`` leaves a margin of about 1.7).
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    n = k.shape[0]
    return np.full(n, beta * dt * n * float(np.max(k)) / mu_min + 1e-9)


def sampled_mu_min(ex: DynamicsExpressions, thetas: np.ndarray, n_q: int = 32) -> float:
    """Smallest eigenvalue of ``M(q, theta)`` [kg m^2] SAMPLED at ``q = 0`` and ``n_q`` seeded
    random joint angles, over (at most the first 256 of) the simulated parameter sets ``thetas``.

    Not a bound: an estimate that only sets the width of the sampled-data band
    :func:`default_s_tolerance` (a tolerance of the simulation metrics).  The certified inertia
    bounds over the box are :func:`rctc.lmi.inertia_bounds` (and, for the verifier,
    :func:`rctc.certificate.independent.inertia_eigen_bounds`).  Raises
    :class:`~rctc.errors.NumericalError` if ``M`` overflows at these parameter sets.
    """
    rng = np.random.default_rng(0)
    n = ex.n
    qs = np.concatenate([np.zeros((1, n)), rng.uniform(-np.pi, np.pi, (n_q, n))])
    th = thetas[:256] if thetas.shape[0] > 256 else thetas
    with np.errstate(over="ignore", invalid="ignore"):
        M, _ = ex.numpy_functions.Mh(qs[:, None, :], np.zeros((1, 1, n)), th[None, :, :])
        if not np.all(np.isfinite(M)):
            raise NumericalError("inertia matrix M(q, theta) overflows (non-finite entries) at "
                                 "the simulated parameter sets: parameters out of a numerically "
                                 "representable range")
        return float(np.min(np.linalg.eigvalsh(M)))


def manipulator_mu_min(manipulator, thetas: np.ndarray, n_q: int = 32) -> float:
    """:func:`sampled_mu_min` for any manipulator (an estimate, not a bound): the symbolic path for
    models with exact expressions (same numbers as before), else ``manipulator.M`` (the model's
    program on NumPy: URDF arms), at the same seeded joint angles."""
    model = getattr(manipulator, "model", None)
    if model is None or getattr(model, "symbolic", True):
        return sampled_mu_min(DynamicsExpressions.from_manipulator(manipulator), thetas, n_q)
    rng = np.random.default_rng(0)
    n = manipulator.n
    qs = np.concatenate([np.zeros((1, n)), rng.uniform(-np.pi, np.pi, (n_q, n))])
    th = thetas[:256] if thetas.shape[0] > 256 else thetas
    with np.errstate(over="ignore", invalid="ignore"):
        M = manipulator.M(qs[:, None, :], th[None, :, :])
        if not np.all(np.isfinite(M)):
            raise NumericalError("inertia matrix M(q, theta) overflows (non-finite entries) at "
                                 "the simulated parameter sets: parameters out of a numerically "
                                 "representable range")
        return float(np.min(np.linalg.eigvalsh(M)))


def validate_theta(theta_true, p: int) -> np.ndarray:
    """``theta_true`` as a C-contiguous ``(B, p)`` float array of full parameter vectors (a
    ``(p,)`` vector is one set); :class:`~rctc.errors.InputError` naming ``theta_true`` else."""
    th = np.asarray(theta_true, dtype=float)
    if th.ndim == 1:
        th = th[None, :]
    if th.ndim != 2 or th.shape[1] != p or th.shape[0] < 1:
        raise InputError("theta_true", f"an array of shape (B, {p}) (full parameter vectors)",
                         np.shape(theta_true))
    if not np.all(np.isfinite(th)):
        raise InputError("theta_true", "finite values", "array containing NaN or inf")
    return np.ascontiguousarray(th)


def _check_choices(controller, control_update: str, backend: str, kernel: str) -> None:
    if not isinstance(controller, (ComputedTorque, RobustComputedTorque, PDGravity)):
        raise InputError("controller", "a ComputedTorque, RobustComputedTorque or PDGravity",
                         controller)
    if control_update not in ("zoh", "stage"):
        raise InputError("control_update", "'zoh' or 'stage'", control_update)
    if backend not in ("auto", "numba", "c", "numpy"):
        raise InputError("backend", "'auto', 'numba', 'c' or 'numpy'", backend)
    if kernel not in ("lanes", "scalar"):
        raise InputError("kernel", "'lanes' or 'scalar'", kernel)


def _step_count(t0: float, t_final: float, dt: float) -> int:
    """Number of RK4 steps of size ``dt`` [s] from ``t0`` to ``t_final``; ``dt`` must divide it."""
    if not (np.isfinite(dt) and dt > 0):
        raise InputError("dt", "a positive step [s]", dt)
    if not t_final > t0:
        raise InputError("t_final", f"a time > t0 = {t0}", t_final)
    n_steps = int(round((t_final - t0) / dt))
    if n_steps < 1 or abs(n_steps * dt - (t_final - t0)) > 1e-9 * max(1.0, t_final):
        raise InputError("dt", f"a step that divides t_final - t0 = {t_final - t0}", dt,
                         "Choose dt = (t_final - t0)/N")
    return n_steps


def _recording(record: bool, record_every, n_steps: int, B: int, n: int) -> tuple[int, int]:
    """``(record_every, n_rec)``: stride (0 = off) and number of recorded samples (< 2 GB)."""
    record_every = int(record_every) if record else 0
    if record and record_every < 1:
        raise InputError("record_every", "an integer >= 1", record_every)
    n_rec = n_steps // record_every + 1 if record else 0
    if record and n_rec * B * n * 4 * 8 > 2e9:
        raise InputError("record_every", "a stride keeping the recording under 2 GB", record_every,
                         "Increase record_every or pass record=False")
    return record_every, n_rec


def _initial_errors(e0, de0, B: int, n: int) -> np.ndarray:
    """``x0 = (e0, de0)`` broadcast to ``(B, 2n)`` (default zero)."""
    def init(name, val):
        if val is None:
            return np.zeros((B, n))
        a = np.asarray(val, dtype=float)
        try:
            return np.broadcast_to(a, (B, n)).copy()
        except ValueError:
            raise InputError(name, f"an array of shape ({n},) or ({B}, {n})", a.shape) from None

    return np.ascontiguousarray(np.concatenate([init("e0", e0), init("de0", de0)], axis=1))


def _disturbance_table(disturbance, tgrid: np.ndarray, n: int) -> tuple[int, np.ndarray, str]:
    """Kernel form of ``tau_d``: ``(mode, array, description)`` with mode 0 none, 1 tabulated at
    the stage times ``tgrid`` (``(len(tgrid), n)`` N m), 2 worst case (amplitudes ``(n,)``)."""
    if disturbance is None:
        return 0, np.zeros(n), "none"
    if not isinstance(disturbance, Disturbance):
        raise InputError("disturbance", "a Disturbance (Disturbance.paper(), .function(...))",
                         disturbance)
    if disturbance.kind == "worst_case":
        arr = np.broadcast_to(disturbance.amplitude, (n,)).astype(float)
        return 2, np.ascontiguousarray(arr), disturbance.description
    arr = np.asarray(disturbance.func(tgrid), dtype=float)
    if arr.shape != (tgrid.size, n):
        raise InputError("disturbance", f"a function returning shape (m, {n})", arr.shape)
    return 1, np.ascontiguousarray(arr), disturbance.description


def _select_kernel(backend: str, plant: DynamicsExpressions, nominal: DynamicsExpressions):
    """The compiled C kernel, or None for NumPy (with the once-per-process fallback warning
    under ``"auto"``; ``backend="c"`` without a kernel is a NumericalError)."""
    if backend not in ("auto", "c"):
        return None
    kern = compile_kernel(plant, nominal)
    if kern is None:
        why = kernel_error(plant, nominal)
        if backend == "c":
            raise NumericalError(f"C backend unavailable: {why}; use backend='numpy'")
        warn_fallback(why)
    return kern


def _run_c(kern, kernel: str, args: dict, B: int, n: int, record: bool, n_rec: int,
           threads: int | None, track_rho: bool):
    """Run the C kernel (``args``: the arrays and scalars of the call); same return as
    :func:`rctc.sim.numpy_backend.simulate_numpy`."""
    ptr = as_double_pointer
    met = np.zeros((B, N_METRICS, n))
    xf = np.zeros((B, 2 * n))
    status = np.zeros(B, dtype=np.int32)
    shp = (n_rec, B, n) if record else (1, 1, n)
    rec = [np.zeros(shp) for _ in range(4)]
    a = args
    kern[kernel](B, a["n_steps"], a["dt"], a["t0"], 1 if a["zoh"] else 0, a["kind_code"],
                 ptr(a["cp"]), ptr(a["theta"]), ptr(a["th0"]), ptr(a["des"]), a["dist_mode"],
                 ptr(a["dist_arr"]), ptr(a["x0"]), ptr(a["s_tol"]), a["tail_idx"], a["abort"],
                 a["record_every"], n_rec, *[ptr(r) for r in rec], ptr(met), ptr(xf),
                 status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                 int(threads or os.cpu_count() or 1), 1 if track_rho else 0)
    return met, xf, status, (rec if record else [None] * 4)


def _reaching_and_status(met, status, t0: float, dt: float, n_steps: int):
    """Per-sample status (``"ok"``/``"diverged"``), metric dict and reaching time of ``S``.

    A run whose metrics overflowed (e.g. ``|rho|`` or ``|tau|`` = inf at a finite state) is a
    numerical failure of that run, never an ``"ok"`` run: it is marked diverged here.
    """
    status = np.where((status == 0) & ~np.all(np.isfinite(met), axis=(1, 2)), n_steps + 1, status)
    m = {name: met[:, j, :] for j, name in enumerate(METRICS)}
    last = m["last_exceed"]
    t_end = t0 + n_steps * dt
    reach_joint = np.where(last < 0, t0, last + dt)
    reach_joint = np.where(last >= t_end - 0.5 * dt, np.nan, reach_joint)
    reaching = np.where(np.any(np.isnan(reach_joint), axis=1), np.nan, np.max(reach_joint, axis=1))
    stat = np.where(status == 0, "ok", "diverged")
    reaching = np.where(stat == "ok", reaching, np.nan)
    return status, stat, m, reaching


def _desired_table(trajectory, tgrid: np.ndarray) -> np.ndarray:
    """``(q_d, dq_d, ddq_d)`` at the stage times, ``(len(tgrid), 3n)`` C-contiguous."""
    return np.ascontiguousarray(np.concatenate(
        [trajectory.q_d(tgrid), trajectory.dq_d(tgrid), trajectory.ddq_d(tgrid)], axis=1))


def _backend_reason(backend: str, used: str, kern, plant, nominal) -> str:
    """Why ``used`` ran: requested, the verified kernel's SHA-256 prefix, or why C was missing."""
    if backend == used:
        return "requested"
    if kern is not None:
        return f"C kernel {kern['sha256'][:16]}"
    return "C kernel unavailable: " + kernel_error(plant, nominal)[:300]


def _hold_steps(control_update: str, sample_period, dt: float) -> int:
    """Steps the control is held: 0 = per-stage update, 1 = held over one step (``"zoh"``), ``m``
    = held over ``sample_period = m dt``."""
    if sample_period is None:
        return 1 if control_update == "zoh" else 0
    if control_update != "zoh":
        raise InputError("sample_period", "None with control_update='stage' (a sample period "
                         "is a zero-order hold)", sample_period)
    h = float(sample_period) if isinstance(sample_period, (int, float, np.floating)) else np.nan
    if not (np.isfinite(h) and h > 0):
        raise InputError("sample_period", "a positive sample period h [s]", sample_period)
    m = int(round(h / dt))
    if m < 1 or abs(m * dt - h) > 1e-9 * h:
        raise InputError("sample_period", f"a positive integer multiple of dt = {dt}", sample_period,
                         "Choose dt = h/N")
    return m


def _torque_limits(torque_limit, n: int) -> np.ndarray | None:
    """``tau_max (n,)`` [N m] (inf = no limit on that joint), or None."""
    if torque_limit is None:
        return None
    a = np.asarray(torque_limit, dtype=float)
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] != n) or np.any(np.isnan(a)) or np.any(a <= 0):
        raise InputError("torque_limit", f"a positive scalar or an array of shape ({n},) [N m]",
                         torque_limit)
    return np.ascontiguousarray(np.broadcast_to(a, (n,)).astype(float))


def _choose_engine(backend: str, extras: bool) -> tuple[str, str]:
    """``(engine, reason)``: numba when importable (``"auto"``/``"numba"``), else C or NumPy
    with one warning; ``extras`` (sample period > dt or torque limit) excludes the C kernel."""
    if backend in ("auto", "numba"):
        why = numba_available()
        if why is None:
            return "numba", "requested" if backend == "numba" else "numba importable"
        if backend == "numba":
            raise NumericalError(f"numba backend unavailable: {why}; use backend='numpy'")
        warn_no_numba(why)
        return ("numpy" if extras else "c"), f"numba unavailable: {why}"
    if backend == "c" and extras:
        raise InputError("backend", "'auto', 'numba' or 'numpy' with sample_period or torque_limit "
                         "(the C kernel holds the control over one step and has no torque limit)",
                         backend)
    return backend, "requested"


def _c_kernel_ready(problem, plant, nominal) -> bool:
    """True when the model has exact expressions and the C kernel for them compiles (cached)."""
    model = getattr(problem.manipulator, "model", None)
    if plant is None and (model is None or not getattr(model, "symbolic", True)):
        return False
    if plant is not None and not isinstance(plant, DynamicsExpressions):
        return False
    try:
        pl = plant or DynamicsExpressions.from_manipulator(problem.manipulator)
        return compile_kernel(pl, nominal or pl) is not None
    except Exception:   # no compiler, unsupported expression: numba runs instead
        return False


def _fast_mu_min(fd, thetas: np.ndarray, n_q: int = 32) -> float:
    """:func:`sampled_mu_min` on the compiled kernels (same seeded joint angles): an estimate."""
    rng = np.random.default_rng(0)
    n = fd.n
    qs = np.concatenate([np.zeros((1, n)), rng.uniform(-np.pi, np.pi, (n_q, n))])
    th = thetas[:256] if thetas.shape[0] > 256 else thetas
    with np.errstate(over="ignore", invalid="ignore"):
        M = fd.M(qs[:, None, :], th[None, :, :])
        if not np.all(np.isfinite(M)):
            raise NumericalError("inertia matrix M(q, theta) overflows (non-finite entries) at "
                                 "the simulated parameter sets: parameters out of a numerically "
                                 "representable range")
        return float(np.min(np.linalg.eigvalsh(M)))


def _run_numba(fd, a: dict, B: int, n: int, record: bool, n_rec: int, threads: int | None,
               track_rho: bool, kernel: str = "lanes"):
    """Run the numba closed-loop kernel (``kernel="lanes"``: ``simulate_lanes``, blocks of runs in
    structure-of-arrays form; ``"scalar"``: ``simulate_batch``, one run at a time; the same
    bits); same return as :func:`_run_c`."""
    met = np.zeros((B, N_METRICS, n))
    xf = np.zeros((B, 2 * n))
    status = np.zeros(B, dtype=np.int32)
    shp = (n_rec, B, n) if record else (1, 1, n)
    rec = [np.zeros(shp) for _ in range(4)]
    dist = a["dist_arr"].reshape(-1, n)
    tmax = a["tmax"] if a["tmax"] is not None else np.full(n, np.inf)
    args = (a["n_steps"], a["dt"], a["t0"], a["hold"], a["kind_code"], a["cp"], tmax, a["theta"],
            a["th0"], a["des"], a["dist_mode"], np.ascontiguousarray(dist), a["x0"], a["s_tol"],
            a["tail_idx"], a["abort"], a["record_every"], n_rec, *rec, met, xf, status,
            bool(track_rho))
    with numba_threads(threads):
        fd._call("simulate_lanes" if kernel == "lanes" else "simulate_batch", *args)
    return met, xf, status, (rec if record else [None] * 4)


def _numpy_extras(controller, hold: int, tmax):
    """The controller seen by the NumPy backend with a torque limit (clipped torque)."""
    if tmax is None:
        return controller

    class _Clipped:
        def __getattr__(self, item):
            return getattr(controller, item)

        def torque(self, *args):
            return np.clip(controller.torque(*args), -tmax, tmax)

    return _Clipped()


# long: the one entry point: argument checks, engine choice and result assembly in sequence
def simulate(problem, controller=None, theta_true=None, *, t_final: float | None = None,
             dt: float = 1e-3, disturbance: Disturbance | None = None, e0=None, de0=None,
             control_update: str = "zoh", record: bool = True, record_every: int = 1,
             s_tol=None, tail_start: float | None = None, theta_nominal=None,
             plant: DynamicsExpressions | None = None,
             nominal: DynamicsExpressions | None = None, backend: str = "auto",
             threads: int | None = None, t0: float = 0.0, abort: float = 1e6,
             track_rho: bool = True, kernel: str = "lanes", sample_period: float | None = None,
             torque_limit=None) -> SimulationResult:
    """Simulate the closed loop for a batch of true parameter sets (fixed-step RK4).

    Parameters
    ----------
    problem : rctc.problem.Problem
        Manipulator (nominal model structure: ``problem.manipulator.model``, planar or URDF),
        box (nominal parameters), trajectory, gains.
    controller : Controller, optional
        Default: the robust law from ``problem.gains`` with the corrected sign.  The boundary
        layer ``u = -k sat(S/phi)`` is ``RobustComputedTorque(..., boundary_layer=phi)``.
    theta_true : (B, p) or (p,) array, optional
        Full parameter vectors of the plant; default: the nominal parameters (B = 1).
    t_final : float
        End time [s]; default: end of the trajectory's ``t_range``.
    dt : float
        RK4 step [s] (also the sampling period of the controller with ``control_update="zoh"``
        when ``sample_period`` is None).
    disturbance : Disturbance, optional
        ``tau_d``; default none.
    e0, de0 : (n,) or (B, n) arrays, optional
        Initial errors ``e(0) = q(0) - q_d(0)`` [rad], ``de(0)`` [rad/s]; default zero.
    control_update : {"zoh", "stage"}
        Sampled-and-held control (default) or re-evaluation at every RK4 stage (module docstring).
    sample_period : float, optional
        Sampled-data controller with period ``h`` [s], an integer multiple ``m`` of ``dt``
        (``control_update="zoh"`` only; default ``h = dt``).  At ``t_k = t0 + j h`` the WHOLE
        control is computed from the sampled state ``(q(t_k), dq(t_k))`` -- the CTC part
        ``M0(q_k)(ddq_d(t_k) - kp e_k - kv de_k) + C0(q_k, dq_k) dq_k + G0(q_k)``, the friction
        compensation ``F0`` with the sign of the *sampled* velocity ``sign(dq_k)``, and the
        robust term ``-k sign(S_k)`` or ``-k sat(S_k/phi)`` -- then clipped to the torque limit
        and held constant over ``[t_k, t_k + h)``; the plant (with its own Coulomb friction at
        the current velocity) is integrated with ``m`` RK4 steps of ``dt`` in between.  Metrics
        use the applied (held) torque at every step ``t_n``; ``rho`` at ``t_n`` is the
        continuous-time mismatch at the current state.
    torque_limit : float or (n,) array, optional
        Actuator limit ``tau_max`` [N m]: the applied torque is ``clip(tau, -tau_max, tau_max)``
        (at every evaluation of the control); ``inf`` = no limit on that joint.
    record, record_every : bool, int
        Store ``e, de, tau, rho`` every ``record_every`` steps.
    s_tol : float or (n,) array, optional
        Band counted as ``S = 0`` for the reaching time; default :func:`default_s_tolerance`.
    tail_start : float, optional
        Start of the window of ``max_abs_S_tail`` [s]; default ``t0 + (t_final - t0)/2``.
    theta_nominal : (p,) array, optional
        Controller's parameters; default ``problem.box.nominal``.
    plant, nominal : DynamicsExpressions, optional
        Symbolic plant / controller model; default the manipulator's model (its program).
    backend : {"auto", "numba", "c", "numpy"}
        ``"auto"``: the C kernel for symbolic models when it compiles (and no sample period /
        torque limit), else the numba kernels (:mod:`rctc.sim.fast`; numba is a dependency), else
        NumPy with one warning.  ``SimulationResult.backend``
        says what ran (``"numba"``, ``"c-lanes"``, ``"c"``, ``"numpy"``).
    threads : int, optional
        Threads of the numba / C backend (default: all cores); results do not depend on it.
    track_rho : bool
        Evaluate ``rho`` at every sample (``max_abs_rho`` and the recorded ``rho``); off saves
        about a fifth of the kernel's time (``rho`` is then reported as 0).
    abort : float
        A run whose ``|e|`` or ``|de|`` exceeds this is stopped and marked ``"diverged"``.
    kernel : {"lanes", "scalar"}
        Kernel variant of the C and numba backends (``"lanes"``: blocks of samples advance
        together in structure-of-arrays form, SIMD; ``"scalar"``: one sample at a time).  The
        numba variants give the same bits (tested); the C variants agree to round-off.

    Returns
    -------
    SimulationResult

    References
    ----------
    Paper eqs. (1), (8), (11)-(14), (36); DESIGN.md.
    """
    n = problem.n
    if controller is None:
        controller = controller_from_gains(problem.gains, "robust")
    _check_choices(controller, control_update, backend, kernel)
    dt = float(dt)
    hold = _hold_steps(control_update, sample_period, dt)
    tmax = _torque_limits(torque_limit, n)
    engine, reason = _choose_engine(backend, hold > 1 or tmax is not None)
    if backend == "auto" and engine == "numba" and hold <= 1 and tmax is None \
            and _c_kernel_ready(problem, plant, nominal):
        # the C kernel has no JIT start-up and its results are the ones recorded so far for
        # symbolic models (numba's lanes kernel is faster -- reports/benchmarks.md -- but differs
        # from C at round-off); numba is the compiler-free path and the only one for program
        # (URDF) models, sample periods and torque limits
        engine, reason = "c", "auto: C kernel compiled (symbolic model)"
    fd = None
    if engine == "numba":
        pm = plant if plant is not None else problem.manipulator.model
        fd = fast_dynamics(pm, nominal if nominal is not None else pm)
        p, pname, nname = fd.p, getattr(pm, "name", "derived"), getattr(nominal or pm, "name", "derived")
    else:
        plant = plant or DynamicsExpressions.from_manipulator(problem.manipulator)
        nominal = nominal or plant
        p, pname, nname = len(plant.theta), plant.name, nominal.name
    if fd is not None and fd.n != n or fd is None and (plant.n != n or nominal.n != n):
        raise InputError("plant", f"a model with {n} joints", fd.n if fd is not None else plant.n)
    th0 = np.ascontiguousarray(problem.box.nominal if theta_nominal is None else theta_nominal,
                               dtype=float)
    if th0.shape != (p,):
        raise InputError("theta_nominal", f"a full parameter vector of shape ({p},)", th0.shape)
    theta = validate_theta(th0 if theta_true is None else theta_true, p)
    B = theta.shape[0]
    t_final = float(problem.trajectory.t_range[1] if t_final is None else t_final)
    n_steps = _step_count(t0, t_final, dt)
    record_every, n_rec = _recording(record, record_every, n_steps, B, n)
    x0 = _initial_errors(e0, de0, B, n)
    tgrid = t0 + 0.5 * dt * np.arange(2 * n_steps + 1)
    des = _desired_table(problem.trajectory, tgrid)
    dist_mode, dist_arr, dist_desc = _disturbance_table(disturbance, tgrid, n)
    kvec = controller.k_vector(n)
    if s_tol is None:
        mu = _fast_mu_min(fd, theta) if fd is not None else sampled_mu_min(plant, theta)
        s_tol = default_s_tolerance(dt * max(hold, 1), kvec, mu) if np.any(kvec > 0) \
            else np.full(n, 1e-9)
    s_tol = np.ascontiguousarray(np.broadcast_to(np.asarray(s_tol, dtype=float), (n,)))
    tail_start = t0 + 0.5 * (t_final - t0) if tail_start is None else float(tail_start)
    tail_idx = int(np.ceil((tail_start - t0) / dt - 1e-9))
    kern = None
    if engine == "c" or (engine == "numpy" and backend == "auto" and hold <= 1 and tmax is None):
        kern = _select_kernel("c" if backend == "c" else "auto", plant, nominal)
    args = {"n_steps": n_steps, "dt": dt, "t0": float(t0), "zoh": control_update == "zoh",
            "hold": hold, "tmax": tmax, "kind_code": controller.kind_code,
            "cp": np.ascontiguousarray(controller.kernel_parameters(n)), "theta": theta,
            "th0": th0, "des": des, "dist_mode": dist_mode, "dist_arr": dist_arr, "x0": x0,
            "s_tol": s_tol, "tail_idx": tail_idx, "abort": float(abort),
            "record_every": record_every}
    started, cpu_started = time.perf_counter(), time.process_time()
    if fd is not None:
        used = "numba"
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            met, xf, status, rec = _run_numba(fd, args, B, n, record, n_rec, threads, track_rho, kernel)
        reason = f"{reason}; numba module {fd.info['sha256'][:16]}"
    elif kern is not None:
        used = "c" if kernel == "scalar" else "c-lanes"
        met, xf, status, rec = _run_c(kern, kernel, args, B, n, record, n_rec, threads, track_rho)
        reason = _backend_reason(backend, used, kern, plant, nominal) if engine != "c" or \
            backend == "c" else f"{reason}; C kernel {kern['sha256'][:16]}"
    else:
        used = "numpy"
        if engine != "numpy" or backend == "auto":
            reason = f"{reason}; " + _backend_reason("auto", used, None, plant, nominal)
        # overflow is possible with absurd (but finite) parameters or gains: such runs end as
        # "diverged" (non-finite state), without one NumPy warning per step
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            met, xf, status, rec = simulate_numpy(
                plant, nominal, _numpy_extras(controller, hold, tmax), theta, th0, des, dist_mode,
                dist_arr, x0, s_tol, tail_idx, float(abort), dt, float(t0), n_steps,
                control_update == "zoh", record_every, n_rec, hold=hold)
    elapsed = time.perf_counter() - started
    cpu = time.process_time() - cpu_started
    status, stat, m, reaching = _reaching_and_status(met, status, float(t0), dt, n_steps)
    t_rec = t0 + dt * record_every * np.arange(n_rec) if record else np.zeros(0)
    idx = 2 * record_every * np.arange(n_rec) if record else None
    ctrl = controller.to_dict()
    if hold > 1:
        ctrl["sample_period"] = hold * dt
    if tmax is not None:
        ctrl["torque_limit"] = tmax.tolist()
    return SimulationResult(
        t=t_rec, e=rec[0], de=rec[1], tau=rec[2], rho=rec[3],
        q_d=des[idx, :n] if record else None, dq_d=des[idx, n:2 * n] if record else None,
        iae=m["iae"], ise=m["ise"], itae=m["itae"], max_abs_e=m["max_abs_e"],
        max_abs_de=m["max_abs_de"], max_abs_S=m["max_abs_S"], max_abs_S_tail=m["max_abs_S_tail"],
        reaching_time=reaching, tv_tau=m["tv_tau"], sign_switches=m["sign_switches"],
        peak_tau=m["peak_tau"], max_abs_rho=m["max_abs_rho"], status=stat,
        e_final=xf[:, :n], de_final=xf[:, n:], s_tol=s_tol.copy(), gamma=controller.gamma_vector(n),
        dt=dt, t_final=t_final, n_steps=n_steps, control_update=control_update, backend=used,
        controller=ctrl, disturbance=dist_desc, elapsed_seconds=elapsed,
        meta={"cpu_seconds": cpu, "plant": pname, "nominal": nname,
              "tail_start": tail_start, "backend_reason": reason, "sample_steps": hold,
              "diverged_at_step": status.tolist() if np.any(status) else []})


def rho_along(problem, result: SimulationResult, theta_true, index: int = 0) -> np.ndarray:
    """``rho(t)`` of one recorded run re-evaluated by :func:`rctc.bound.engine.rho_numeric` (an
    implementation independent of the simulator's kernels).

    Parameters
    ----------
    theta_true : (p,) array
        The full parameter vector of run ``index``.

    Returns
    -------
    (n_rec, n) array [N m] (without ``tau_d``: add the disturbance if there was one).
    """
    if result.e is None:
        raise InputError("result", "a SimulationResult with record=True", "record=False")
    th = np.asarray(theta_true, dtype=float)
    n = result.e.shape[-1]
    return rho_numeric(problem, th, result.t, result.e[:, index], result.de[:, index],
                       sigma=np.sign(result.dq[:, index]), tau_d=np.zeros((result.t.size, n)))


def rho_on_trajectory(problem, theta_true, t, *, plant: DynamicsExpressions | None = None,
                      theta_nominal=None) -> np.ndarray:
    """Mismatch ``rho`` on the desired trajectory (``e = de = 0``), without ``tau_d``.

    ``rho = (M - M0) ddq_d + (C - C0) dq_d + (F - F0) + (G - G0)`` at ``q = q_d(t)``; the Coulomb
    sign is ``sign(dq_d)`` for both (DESIGN.md).  Shape ``(len(t), B, n)`` [N m].
    """
    model = getattr(problem.manipulator, "model", None)
    if plant is None and theta_nominal is None and model is not None \
            and not getattr(model, "symbolic", True):
        # program (URDF) models: the engine's program-based rho at e = de = 0 (sigma = sign(dq_d))
        th = validate_theta(theta_true, len(problem.manipulator.parameter_names))
        t = np.asarray(t, dtype=float)
        T, B, n = t.size, th.shape[0], problem.n
        z = np.zeros((T, B, n))
        return rho_numeric(problem, np.broadcast_to(th[None], (T, B, th.shape[1])),
                           np.broadcast_to(t.reshape(-1)[:, None], (T, B)), z, z)
    plant = plant or DynamicsExpressions.from_manipulator(problem.manipulator)
    th = validate_theta(theta_true, len(plant.theta))
    th0 = np.asarray(problem.box.nominal if theta_nominal is None else theta_nominal, float)
    t = np.asarray(t, dtype=float)
    qd, dqd, ddqd = (f(t)[:, None, :] for f in (problem.trajectory.q_d, problem.trajectory.dq_d,
                                                problem.trajectory.ddq_d))
    fn = plant.numpy_functions
    with np.errstate(over="ignore", invalid="ignore"):  # overflow shows as inf/nan in the result
        M, h = fn.Mh(qd, dqd, th[None])
        M0, h0 = fn.Mh(qd, dqd, th0[None, None])
        return np.einsum("tbij,tbj->tbi", M - M0, np.broadcast_to(ddqd, M.shape[:-1])) + h - h0
