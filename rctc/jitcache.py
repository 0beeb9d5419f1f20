"""The per-user cache of generated, compiled code: a trust boundary (its files are executed).

Shared by the C kernels of :mod:`rctc.sim.kernels`, the numba modules of :mod:`rctc.sim.fast`
and the interpreter kernel of :mod:`rctc.model.vm` (this module sits below all of them: it
imports nothing of rctc).  ``$RCTC_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/rctc/kernels``, else
``~/.cache/rctc/kernels``, created with mode 0700 and used only if it is a real directory owned
by the current user and not group/world-writable (else a private ``mkdtemp`` directory, with a
:class:`KernelCacheWarning`).  Every cache file is opened without following symlinks and checked
on the open descriptor (:func:`open_checked`); generated modules are named by the SHA-256 of
their text and re-hashed before they run (:func:`load_module`).
"""
from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import stat
import sys
import tempfile
import time
import warnings

__all__ = ["KernelCacheWarning", "open_checked", "load_module", "seal_numba_cache"]

_CACHE_STATE: dict = {}  # "dir" -> resolved cache directory of this process, "private" -> bool


class KernelCacheWarning(RuntimeWarning):
    """The on-disk kernel cache was refused (unsafe directory) or a cached kernel failed its
    integrity check (hash, owner or mode) and was rebuilt."""


def _default_cache_dir() -> str:
    env = os.environ.get("RCTC_KERNEL_CACHE")
    if env:
        return os.path.abspath(os.path.expanduser(env))
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = xdg if xdg and os.path.isabs(xdg) else os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "rctc", "kernels")


def _unsafe_dir_reason(path: str) -> str | None:
    """Why ``path`` must not hold executable code loaded by this process (None: it is safe).

    Safe means: a real directory (not a symlink), owned by the current user, with no group or
    world write permission.
    """
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f"cannot stat it ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a directory"
    if st.st_uid != os.getuid():
        return f"it is owned by uid {st.st_uid}, not by the current user (uid {os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"it is group- or world-writable (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def _private_dir() -> str:
    d = tempfile.mkdtemp(prefix="rctc-kernels-")  # mode 0700, fresh, owned by us
    atexit.register(shutil.rmtree, d, True)
    return d


def _cache_dir() -> str:
    """The per-user kernel cache directory, checked before use (see :func:`_unsafe_dir_reason`).

    Default ``$RCTC_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/rctc/kernels``, else
    ``~/.cache/rctc/kernels``; created with mode 0700.  An unsafe directory is not used: the
    kernels of this process are then compiled into a fresh private ``tempfile.mkdtemp()``
    directory (one :class:`KernelCacheWarning`).
    """
    want = _default_cache_dir()
    if _CACHE_STATE.get("wanted") == want and "dir" in _CACHE_STATE:
        if _CACHE_STATE["private"]:
            return _CACHE_STATE["dir"]
        # re-checked at every use (one lstat): a directory swapped after the first check is
        # refused from then on
        if _unsafe_dir_reason(want) is None:
            return want
    reason = None if os.path.isabs(want) else "no absolute path ($HOME unknown)"
    try:
        if reason is None and not os.path.lexists(want):
            os.makedirs(want, mode=0o700, exist_ok=True)
            os.chmod(want, 0o700)
    except OSError as exc:
        reason = f"cannot create it ({exc.strerror})"
    reason = reason or _unsafe_dir_reason(want)
    if reason is None:
        d, private = want, False
    else:
        d, private = _private_dir(), True
        _warn_line(f"kernel cache {want} refused ({reason}); compiling into the private "
                   f"temporary directory {d} instead", KernelCacheWarning)
    _CACHE_STATE.update(wanted=want, dir=d, private=private, reason=reason)
    return d


def _sha256_file_fd(fd: int) -> tuple[str, bytes]:
    chunks = []
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            break
        chunks.append(b)
    data = b"".join(chunks)
    return hashlib.sha256(data).hexdigest(), data


def _atomic_write(directory: str, final: str, data: bytes, mode: int = 0o600) -> None:
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def open_checked(path: str, limit: int | None = None) -> tuple[bytes | None, str]:
    """The bytes of ``path`` if it may be trusted as this user's cache file, else ``(None, why)``.

    The one check of every cache file whose contents are executed or decide what is executed
    (the C kernels' ``.so`` and their hash records, the generated numba modules, numba's own
    ``.nbi``/``.nbc`` cache files): opened without following symlinks, then -- on the open
    descriptor, so there is no check-then-use race -- a regular file, owned by the current user,
    not group/world-writable; read through that descriptor (at most ``limit`` bytes).
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError as exc:
        return None, f"cannot open it ({exc.strerror})"
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return None, "not a regular file"
        if st.st_uid != os.getuid():
            return None, f"owned by uid {st.st_uid}, not the current user"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None, f"group- or world-writable (mode {stat.S_IMODE(st.st_mode):04o})"
        if limit is not None:
            return os.read(fd, limit), ""
        return _sha256_file_fd(fd)[1], ""
    finally:
        os.close(fd)


def _warn_line(message: str, category: type[Warning]) -> None:
    """Issue a warning that prints as exactly one line on stderr (``rctc.sim.kernels: Category:
    message``; no source line is attached because the location is not a file)."""
    message = " ".join(str(message).split())  # never more than one line
    warnings.warn_explicit(message, category, filename="rctc.sim.kernels", lineno=0,
                           module="rctc.sim.kernels")


def _numba_cache_reason(directory: str) -> str | None:
    """Why numba's on-disk cache of the module in ``directory`` must not be used (None: safe).

    numba keeps its cache in ``directory/__pycache__``; its ``.nbi`` / ``.nbc`` files are pickles
    (loading one runs code), so the subdirectory is created 0700 by us, must pass
    :func:`_unsafe_dir_reason`, and every file in it must be a regular file
    owned by the current user and not group/world-writable.  ``$NUMBA_CACHE_DIR`` would move
    the cache out of the checked directory: then numba's cache is not used at all.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return "$NUMBA_CACHE_DIR moves numba's cache out of the checked kernel directory"
    pc = os.path.join(directory, "__pycache__")
    if not os.path.lexists(pc):
        try:
            os.mkdir(pc, 0o700)
        except FileExistsError:   # another process created it meanwhile: checked below
            pass
        except OSError as exc:
            return f"cannot create {pc} ({exc.strerror})"
    why = _unsafe_dir_reason(pc)
    if why is not None:
        return why
    for entry in sorted(os.listdir(pc)):
        st = os.lstat(os.path.join(pc, entry))
        if not stat.S_ISREG(st.st_mode):
            return f"{entry} is not a regular file"
        if st.st_uid != os.getuid():
            return f"{entry} is owned by uid {st.st_uid}, not the current user"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return f"{entry} is group- or world-writable (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def seal_numba_cache(directory: str) -> None:
    """After numba wrote its cache files (mode from the umask): make them 0600, so that the next
    process's :func:`_numba_cache_reason` accepts them."""
    pc = os.path.join(directory, "__pycache__")
    with contextlib.suppress(OSError):
        for entry in os.listdir(pc):
            f = os.path.join(pc, entry)
            st = os.lstat(f)
            if stat.S_ISREG(st.st_mode) and st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) != 0o600:
                os.chmod(f, 0o600)


class _VerifiedLoader(importlib.machinery.SourceFileLoader):
    """Imports the generated module from bytes already read and hash-verified (no second read of
    the file, so no check-then-use race; no bytecode cache read or written)."""

    def __init__(self, fullname: str, path: str, data: bytes):
        super().__init__(fullname, path)
        self._data = data

    def get_data(self, path):
        if path == self.path:
            return self._data
        raise OSError("no bytecode cache for generated modules")

    def set_data(self, path, data, *, _mode=0o666):
        return None


def load_module(src: str) -> dict:
    """Write (if needed), verify and execute the generated module; returns its namespace."""
    digest = hashlib.sha256(src.encode()).hexdigest()
    t0 = time.perf_counter()
    # one directory per generated module, named by its hash (numba's cache lives inside it)
    d = os.path.join(_cache_dir(), f"numba-{digest[:40]}")
    if not os.path.lexists(d):
        with contextlib.suppress(FileExistsError):
            os.mkdir(d, 0o700)
    bad_dir = _unsafe_dir_reason(d)
    if bad_dir is not None:
        raise RuntimeError(f"the numba module directory {d} is unsafe ({bad_dir}); remove it")
    path = os.path.join(d, f"rctc_numba_{digest[:40]}.py")
    data, why = open_checked(path) if os.path.lexists(path) else (None, "not cached")
    if data is not None and hashlib.sha256(data).hexdigest() != digest:
        data, why = None, "its SHA-256 does not match its name"
    written = False
    if data is None:
        if why != "not cached":
            _warn_line(f"cached numba module {path} rejected ({why}); rewriting it", KernelCacheWarning)
            with contextlib.suppress(OSError):
                os.unlink(path)
        _atomic_write(d, path, src.encode())
        written = True
        data, why = open_checked(path)
        if data is None or hashlib.sha256(data).hexdigest() != digest:
            raise RuntimeError(f"the generated numba module {path} failed its check: {why or 'hash'}")
    pc_reason = _numba_cache_reason(d)
    use_cache = pc_reason is None
    if not use_cache:
        _warn_line(f"numba cache {os.path.join(d, '__pycache__')} refused ({pc_reason}); compiling "
                   "without numba's on-disk cache", KernelCacheWarning)
    name = f"rctc_numba_{digest[:40]}"
    loader = _VerifiedLoader(name, path, data)
    spec = importlib.util.spec_from_file_location(name, path, loader=loader)
    mod = importlib.util.module_from_spec(spec)
    mod._RCTC_CACHE = use_cache
    # registered so that numba's cache can re-import the module by name when it rebuilds a
    # cached function's environment; what the import system compiles and runs is ``data``, the
    # verified bytes (the loader never re-reads the file and writes no .pyc)
    sys.modules[name] = mod
    loader.exec_module(mod)
    ns = mod.__dict__
    return {"ns": ns, "path": path, "dir": d, "sha256": digest, "written": written, "numba_cache": use_cache,
            "load_seconds": time.perf_counter() - t0}


_load, _seal_numba_cache = load_module, seal_numba_cache   # the names rctc.sim.fast used
