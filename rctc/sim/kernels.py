"""Compilation, on-disk cache and loading of the generated C simulator kernels.

The C source comes from :mod:`rctc.sim.kernel_source`; it is compiled with the system C compiler
(``$CC``, else ``gcc``, else ``cc``; the flag sets :data:`_CC_FLAG_SETS`) and called through
``ctypes``.  The cache is a trust boundary (its ``.so`` files are executed):
``$RCTC_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/rctc/kernels``, else ``~/.cache/rctc/kernels``,
created with mode 0700 and used only if it is a real directory owned by the current user and not
group/world-writable (else a private ``mkdtemp`` directory, with a :class:`KernelCacheWarning`).
File names carry the SHA-256 of the generated C source and of the compiler command line; a
kernel is compiled into a temporary file and moved into place with ``os.replace``; the SHA-256 of
the built ``.so`` is recorded in ``<name>.so.sha256`` and re-checked (with the file's owner and
mode) before every load -- a mismatch is rebuilt with a warning.  The verified bytes are loaded
from a fresh private copy, so what runs is what was hashed.
"""
from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import time

from rctc.jitcache import (  # noqa: F401  (re-exported: rctc.sim.kernels' public and test names)
    _CACHE_STATE,
    KernelCacheWarning,
    _atomic_write,
    _cache_dir,
    _default_cache_dir,
    _private_dir,
    _sha256_file_fd,
    _unsafe_dir_reason,
    _warn_line,
    open_checked,
)
from rctc.sim.expressions import DynamicsExpressions
from rctc.sim.kernel_source import c_source

__all__ = ["KernelUnavailableWarning", "KernelCacheWarning", "kernel_cache_name", "kernel_info",
           "compile_kernel", "kernel_error", "warn_fallback", "warn_no_numba", "as_double_pointer",
           "open_checked"]


class KernelUnavailableWarning(RuntimeWarning):
    """The C kernel cannot be used (no compiler, compile or load error): the simulator falls back
    to the NumPy backend (same numbers, 40-80x slower: analysis/bench_simulate.py).  Issued once
    per process."""


#: Flag sets tried in order; the first that compiles wins.  Part of the cache key.
#: ``-ffp-contract=off``: no fused multiply-add contraction, so ``-march=native`` on a CPU with
#: FMA gives the same floating-point results as on one without (about 10 % slower; measured
#: 2.2e7 vs 2.45e7 sample-steps per CPU-second on the paper arm).
_CC_FLAG_SETS = (("-O3", "-march=native", "-fno-math-errno", "-ffp-contract=off", "-fopenmp"),
                 ("-O3", "-fno-math-errno", "-ffp-contract=off", "-fopenmp"),
                 ("-O3", "-fno-math-errno", "-ffp-contract=off"), ("-O2", "-ffp-contract=off"))
_FALLBACK_WARNED = False


def _find_compiler() -> list[str] | None:
    """The C compiler command (``$CC`` split like a shell word list, else ``gcc``, else ``cc``)."""
    cc = os.environ.get("CC")
    if cc:
        words = shlex.split(cc)
        exe = shutil.which(words[0]) if words else None
        return [exe, *words[1:]] if exe else None
    exe = shutil.which("gcc") or shutil.which("cc")
    return [exe] if exe else None


def _read_verified(so: str) -> tuple[bytes | None, str]:
    """Bytes of the cached kernel ``so`` if it passes the checks, else ``(None, why)``.

    Checks (:func:`open_checked` on both files): a regular file (opened without following
    symlinks), owned by the current user, not group/world-writable, and its SHA-256 equal to the
    one recorded in ``so + '.sha256'`` at build time.
    """
    side = so + ".sha256"
    if not os.path.lexists(so):
        return None, "not cached"
    data, why = open_checked(so)
    if data is None:
        return None, why
    digest = hashlib.sha256(data).hexdigest()
    rec, why = open_checked(side, limit=200)
    if rec is None:
        return None, ("no hash record" if why.startswith("cannot open")
                      else "its hash record has the wrong owner or mode")
    recorded = rec.decode("ascii", "replace").split()
    if not recorded or recorded[0] != digest:
        return None, "its SHA-256 does not match the hash recorded when it was built"
    return data, ""


def _build(cc: list[str], src: str, directory: str, so: str) -> str | None:
    """Compile ``src`` into ``so`` atomically and record its SHA-256 in ``so + '.sha256'``.

    The compiler runs in a fresh private work directory inside ``directory`` on fixed relative
    file names (so the bytes of the ``.so`` do not depend on a random temporary name and two
    processes building the same kernel produce the same file); the result is moved into place
    with ``os.replace`` after its hash record.  Returns an error text, or None on success.
    """
    work = tempfile.mkdtemp(dir=directory, prefix=".build-")
    base = os.path.basename(so)[:-3]
    cname, oname = base + ".c", base + ".so"
    err = ""
    try:
        with open(os.path.join(work, cname), "w") as fh:
            fh.write(src)
        for flags in _CC_FLAG_SETS:
            try:
                r = subprocess.run([*cc, *flags, "-shared", "-fPIC", "-o", oname, cname, "-lm"],
                                   capture_output=True, text=True, cwd=work, check=False)
            except OSError as exc:
                return f"compiler {cc[0]} could not be run ({exc.strerror})"
            if r.returncode == 0:
                opath = os.path.join(work, oname)
                os.chmod(opath, 0o700)
                fd = os.open(opath, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
                try:
                    digest, _ = _sha256_file_fd(fd)
                finally:
                    os.close(fd)
                # record first, then the file: a reader never sees a new .so without its record
                _atomic_write(directory, so + ".sha256", (digest + "\n").encode())
                os.replace(opath, so)
                return None
            err = (r.stderr or r.stdout or "").strip()[-2000:]
        return f"compilation failed: {err}"
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _load_dir() -> str:
    d = _CACHE_STATE.get("load_dir")
    if d is None or _unsafe_dir_reason(d) is not None:
        d = _private_dir()
        _CACHE_STATE["load_dir"] = d
    return d


def _load_bytes(data: bytes):
    """dlopen a copy of verified bytes written to this process's private ``mkdtemp`` directory
    under a fresh name: the bytes loaded are the bytes hashed (nobody else can write there), and
    the dynamic loader cannot hand back an older library loaded under the same path."""
    fd, path = tempfile.mkstemp(dir=_load_dir(), prefix="load-", suffix=".so")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(path, 0o700)
        return ctypes.CDLL(path)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)


_KERNELS: dict = {}
_KERNEL_ERRORS: dict = {}


def kernel_cache_name(src: str, cc: list[str]) -> str:
    """File name of the kernel built from C source ``src`` with compiler command ``cc``: the
    SHA-256 of the source and of the compiler command line (compiler path, the flag sets tried,
    machine and host -- ``-march=native`` code is host specific)."""
    hs = hashlib.sha256(src.encode()).hexdigest()
    cmd = json.dumps([os.path.realpath(cc[0]), *cc[1:], [list(f) for f in _CC_FLAG_SETS],
                      "-shared", "-fPIC", "-lm", platform.machine(), platform.node()])
    hc = hashlib.sha256(cmd.encode()).hexdigest()
    return f"rctc_sim_{hs[:32]}_{hc[:16]}.so"


def compile_kernel(plant: DynamicsExpressions, nominal: DynamicsExpressions):
    """Compile (once, cached on disk by source and compiler hash) and load the C kernel.

    Returns the loaded kernel or None (the reason is in ``_KERNEL_ERRORS``).  A cached ``.so`` is
    loaded only after its owner, mode and SHA-256 (against the record written at build time)
    were checked; a failure is rebuilt with a :class:`KernelCacheWarning`.
    """
    key = (plant.key, nominal.key)
    if key in _KERNELS:
        return _KERNELS[key]
    if key in _KERNEL_ERRORS:
        return None
    t0 = time.perf_counter()
    cc = _find_compiler()
    if cc is None:
        _KERNEL_ERRORS[key] = ("no C compiler found ($CC unset or not found, no gcc or cc on "
                               "PATH)" if not os.environ.get("CC") else
                               f"the compiler $CC = {os.environ['CC']!r} was not found")
        return None
    src = c_source(plant, nominal)
    d = _cache_dir()
    so = os.path.join(d, kernel_cache_name(src, cc))
    data, why = _read_verified(so)
    compiled = False
    if data is None:
        if why != "not cached":
            _warn_line(f"cached kernel {so} rejected ({why}); recompiling", KernelCacheWarning)
        err = _build(cc, src, d, so)
        if err is not None:
            _KERNEL_ERRORS[key] = err
            return None
        compiled = True
        data, why = _read_verified(so)
        if data is None:
            _KERNEL_ERRORS[key] = f"the freshly built kernel {so} failed its check: {why}"
            return None
    try:
        lib = _load_bytes(data)
    except OSError as exc:
        _KERNEL_ERRORS[key] = f"loading failed: {exc}"
        return None
    P = ctypes.POINTER(ctypes.c_double)
    PI = ctypes.POINTER(ctypes.c_int)
    c_int, c_dbl = ctypes.c_int, ctypes.c_double
    kern = {"lib": lib, "path": so, "compile_seconds": time.perf_counter() - t0,
            "compiled": compiled, "sha256": hashlib.sha256(data).hexdigest(),
            "cache_private": bool(_CACHE_STATE.get("private"))}
    for key_, sym in (("scalar", "rctc_simulate"), ("lanes", "rctc_simulate_lanes")):
        fn = getattr(lib, sym)
        fn.restype = None
        fn.argtypes = [c_int, c_int, c_dbl, c_dbl, c_int, c_int, P, P, P, P, c_int, P, P, P,
                       c_int, c_dbl, c_int, c_int, P, P, P, P, P, P, PI, c_int, c_int]
        kern[key_] = fn
    _KERNELS[key] = kern
    return kern


def warn_fallback(reason: str) -> None:
    global _FALLBACK_WARNED
    if _FALLBACK_WARNED:
        return
    _FALLBACK_WARNED = True
    first = (reason.strip().splitlines() or ["unknown reason"])[0][:300]
    _warn_line(f"C simulation kernel unavailable ({first}); using the NumPy backend, 40-80x "
               "slower (install gcc or set $CC)", KernelUnavailableWarning)


_NO_NUMBA_WARNED = False


def warn_no_numba(reason: str) -> None:
    """One :class:`KernelUnavailableWarning` per process: numba (the default compiled backend of
    :func:`rctc.sim.simulate`) cannot be used, the C kernel (if a compiler works) or NumPy runs."""
    global _NO_NUMBA_WARNED
    if _NO_NUMBA_WARNED:
        return
    _NO_NUMBA_WARNED = True
    _warn_line(f"numba simulation kernels unavailable ({reason[:300]}); using the C kernel if a "
               "compiler works, else NumPy (40-80x slower)", KernelUnavailableWarning)


def kernel_error(plant: DynamicsExpressions, nominal: DynamicsExpressions) -> str:
    """Why the kernel for ``(plant, nominal)`` is unavailable (after :func:`compile_kernel`
    returned None), ``"?"`` if no reason was recorded."""
    return _KERNEL_ERRORS.get((plant.key, nominal.key), "?")


def kernel_info(problem=None, plant: DynamicsExpressions | None = None) -> dict:
    """Which backend ``"auto"`` would use, and why (compiler errors are reported here)."""
    if plant is None:
        plant = DynamicsExpressions.from_manipulator(problem.manipulator)
    k = compile_kernel(plant, plant)
    if k is None:
        return {"backend": "numpy", "reason": _KERNEL_ERRORS.get((plant.key, plant.key), "")}
    return {"backend": "c", "path": k["path"], "compile_seconds": k["compile_seconds"],
            "compiled": k["compiled"], "sha256": k["sha256"], "cache_private": k["cache_private"]}


def as_double_pointer(a):
    """``ctypes`` ``double *`` to the data of the C-contiguous float64 array ``a``."""
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
