"""The simulator's generated-C kernel cache is a trust boundary (issue 10, item 11).

The ``.so`` files in the cache are executed by this process, so the cache directory must be
private to the user (created 0700, owned by us, not group/world-writable, not a symlink), file
names must identify the exact source and compiler command, and a cached kernel is loaded only
if its bytes hash to the value recorded when it was built.  Without a compiler the NumPy
fallback must say so (once per process) and give the same numbers.

References: the checks are identities on file metadata (``os.stat``) and SHA-256 digests
(``hashlib``); the fallback's numbers are compared with the C backend on the same run.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import stat
import subprocess
import sys
import warnings

import numpy as np
import pytest

import rctc.jitcache as jitcache
import rctc.sim.kernels as sim
from rctc.errors import NumericalError
from rctc.problem.core import Problem
from rctc.sim import (
    DynamicsExpressions,
    KernelCacheWarning,
    KernelUnavailableWarning,
    kernel_cache_name,
    kernel_info,
    simulate,
)
from rctc.sim.controllers import RobustComputedTorque
from rctc.sim.kernel_source import c_source

HAVE_CC = sim._find_compiler() is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler in this environment")


@pytest.fixture()
def fresh(monkeypatch, tmp_path):
    """Empty in-process kernel state and a cache directory under tmp_path (restored after)."""
    monkeypatch.setattr(sim, "_KERNELS", {})
    monkeypatch.setattr(sim, "_KERNEL_ERRORS", {})
    state: dict = {}   # the one cache state of rctc.jitcache (rctc.sim.kernels re-exports it)
    monkeypatch.setattr(jitcache, "_CACHE_STATE", state)
    monkeypatch.setattr(sim, "_CACHE_STATE", state)
    monkeypatch.setattr(sim, "_FALLBACK_WARNED", False)
    cache = tmp_path / "cache" / "rctc" / "kernels"
    monkeypatch.setenv("RCTC_KERNEL_CACHE", str(cache))
    return cache


@pytest.fixture()
def no_numba(monkeypatch):
    """backend="auto" as on a machine where numba does not import (issue 15: it then tries the C
    kernel, then NumPy, with one warning each)."""
    import rctc.sim.closed_loop as cl
    monkeypatch.setattr(cl, "numba_available", lambda: "numba disabled by the test")
    monkeypatch.setattr(sim, "_NO_NUMBA_WARNED", False)


@pytest.fixture(scope="module")
def paper():
    return Problem.paper()


def _short_run(problem, backend="c", kernel="lanes"):
    th = problem.box.full(problem.box.vertices()[[0, 5, 255]])
    return simulate(problem, RobustComputedTorque(5.0, 3.0, 60.0), th, t_final=0.2, dt=1e-3,
                    de0=[-1.0, 0.5], backend=backend, kernel=kernel, control_update="stage")


def _mode(path) -> int:
    return stat.S_IMODE(os.lstat(path).st_mode)


def _sha(path) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


@needs_cc
def test_cache_dir_created_private_and_kernel_recorded(fresh, paper):
    with warnings.catch_warnings():
        warnings.simplefilter("error", KernelCacheWarning)  # a fresh cache raises no warning
        info = kernel_info(paper)
    assert info["backend"] == "c" and info["compiled"] and not info["cache_private"]
    assert os.path.dirname(info["path"]) == str(fresh)
    assert _mode(fresh) == 0o700
    assert _mode(info["path"]) & 0o077 == 0
    assert os.lstat(info["path"]).st_uid == os.getuid()
    # the sidecar holds the SHA-256 of the built .so, and that is what was loaded
    with open(info["path"] + ".sha256") as fh:
        recorded = fh.read().split()[0]
    assert recorded == _sha(info["path"]) == info["sha256"]
    # no temporary files are left behind (compile goes to a temp name + os.replace)
    assert sorted(os.listdir(fresh)) == sorted([os.path.basename(info["path"]),
                                               os.path.basename(info["path"]) + ".sha256"])


@needs_cc
def test_second_process_state_reuses_verified_kernel(fresh, paper, monkeypatch):
    first = kernel_info(paper)
    monkeypatch.setattr(sim, "_KERNELS", {})  # as a new process would: load from disk
    second = kernel_info(paper)
    assert first["path"] == second["path"] and not second["compiled"]
    assert second["sha256"] == first["sha256"]


def test_world_writable_cache_dir_refused(fresh):
    fresh.mkdir(parents=True)
    os.chmod(fresh, 0o777)
    with pytest.warns(KernelCacheWarning, match="group- or world-writable"):
        d = sim._cache_dir()
    assert d != str(fresh) and _mode(d) == 0o700 and os.lstat(d).st_uid == os.getuid()
    assert sim._CACHE_STATE["private"] is True


def test_group_writable_cache_dir_refused(fresh):
    fresh.mkdir(parents=True)
    os.chmod(fresh, 0o770)
    with pytest.warns(KernelCacheWarning, match="mode 0770"):
        d = sim._cache_dir()
    assert d != str(fresh)


def test_foreign_owned_cache_dir_refused(fresh, monkeypatch):
    fresh.mkdir(parents=True, mode=0o700)
    real = os.getuid()
    monkeypatch.setattr(os, "getuid", lambda: real + 1)  # the directory now belongs to "someone else"
    with pytest.warns(KernelCacheWarning, match=f"owned by uid {real}"):
        d = sim._cache_dir()
    assert d != str(fresh)


def test_symlinked_cache_dir_refused(fresh, tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    fresh.parent.mkdir(parents=True)
    os.symlink(target, fresh)
    with pytest.warns(KernelCacheWarning, match="symbolic link"):
        d = sim._cache_dir()
    assert d not in (str(fresh), str(target))


@needs_cc
def test_refused_cache_dir_gets_no_files_and_kernel_still_works(fresh, paper):
    fresh.mkdir(parents=True)
    os.chmod(fresh, 0o777)
    with pytest.warns(KernelCacheWarning):
        info = kernel_info(paper)
    assert info["backend"] == "c" and info["cache_private"]
    assert os.listdir(fresh) == []
    assert not info["path"].startswith(str(fresh))


@needs_cc
def test_tampered_kernel_detected_and_rebuilt(fresh, paper, monkeypatch):
    r1 = _short_run(paper)
    so = kernel_info(paper)["path"]
    good = _sha(so)
    with open(so, "ab") as fh:
        fh.write(b"\x00tampered")
    assert _sha(so) != good
    monkeypatch.setattr(sim, "_KERNELS", {})
    with pytest.warns(KernelCacheWarning, match="SHA-256 does not match"):
        r2 = _short_run(paper)
    # rebuilt from the same source with the same command: the recorded hash holds again, and
    # the build is byte-reproducible (fixed file names in a private work directory)
    with open(so + ".sha256") as fh:
        assert fh.read().split()[0] == _sha(so) == good
    assert r2.backend == r1.backend == "c-lanes"
    for a in ("e_final", "de_final", "iae", "max_abs_S", "max_abs_rho"):
        np.testing.assert_array_equal(getattr(r2, a), getattr(r1, a))


@needs_cc
def test_kernel_with_unsafe_mode_or_missing_record_rebuilt(fresh, paper, monkeypatch):
    so = kernel_info(paper)["path"]
    os.chmod(so, 0o777)
    monkeypatch.setattr(sim, "_KERNELS", {})
    with pytest.warns(KernelCacheWarning, match="world-writable"):
        info = kernel_info(paper)
    assert info["compiled"] and _mode(so) & 0o077 == 0
    os.unlink(so + ".sha256")
    monkeypatch.setattr(sim, "_KERNELS", {})
    with pytest.warns(KernelCacheWarning, match="no hash record"):
        info = kernel_info(paper)
    assert info["compiled"] and os.path.exists(so + ".sha256")


@needs_cc
def test_different_sources_and_commands_get_different_names(fresh, paper):
    plant = DynamicsExpressions.from_manipulator(paper.manipulator)
    other = dataclasses.replace(plant, F=2 * plant.F, name="doubled friction")
    cc = sim._find_compiler()
    src_a, src_b = c_source(plant, plant), c_source(other, other)
    assert src_a != src_b
    assert kernel_cache_name(src_a, cc) != kernel_cache_name(src_b, cc)
    assert kernel_cache_name(src_a, cc) != kernel_cache_name(src_a, cc + ["-DX=1"])
    assert kernel_cache_name(src_a, cc) == kernel_cache_name(src_a, list(cc))  # deterministic
    # the name carries the SHA-256 of the source
    assert hashlib.sha256(src_a.encode()).hexdigest()[:32] in kernel_cache_name(src_a, cc)
    ka, kb = sim.compile_kernel(plant, plant), sim.compile_kernel(other, other)
    assert ka["path"] != kb["path"] and ka["sha256"] != kb["sha256"]
    assert len([f for f in os.listdir(fresh) if f.endswith(".so")]) == 2


@needs_cc
def test_no_compiler_falls_back_with_one_warning_and_same_numbers(fresh, paper, monkeypatch,
                                                                  no_numba):
    ref = _short_run(paper, backend="c", kernel="scalar")
    monkeypatch.setattr(sim, "_KERNELS", {})
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(sim.shutil, "which", lambda name, *a, **k: None)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        r = _short_run(paper, backend="auto")
        r_again = _short_run(paper, backend="auto")
    ours = [w for w in got if issubclass(w.category, KernelUnavailableWarning)]
    assert len(ours) == 2, [str(w.message) for w in got]      # numba missing, then no compiler
    assert "numba disabled by the test" in str(ours[0].message)
    msg = str(ours[1].message)
    assert "no C compiler found" in msg and "40-80x slower" in msg and "\n" not in msg
    assert r.backend == r_again.backend == "numpy"
    assert "no C compiler" in r.meta["backend_reason"]
    assert kernel_info(paper)["backend"] == "numpy"
    for a in ("e_final", "de_final", "iae", "max_abs_e", "max_abs_S", "max_abs_rho"):
        np.testing.assert_allclose(getattr(r, a), getattr(ref, a), rtol=0, atol=1e-12)
    with pytest.raises(NumericalError, match="no C compiler"):
        _short_run(paper, backend="c")


def test_compile_error_reported_in_fallback_warning(fresh, paper, monkeypatch, tmp_path, no_numba):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'fakecc: cannot compile' >&2\nexit 1\n")
    os.chmod(fake, 0o700)
    monkeypatch.setenv("CC", str(fake))
    with pytest.warns(KernelUnavailableWarning, match="compilation failed: fakecc: cannot compile"):
        r = _short_run(paper, backend="auto")
    assert r.backend == "numpy"
    assert [f for f in os.listdir(fresh) if not f.startswith(".")] == []  # nothing half-built
    assert os.listdir(fresh) == []


def test_explicit_numpy_backend_does_not_warn(fresh, paper, monkeypatch):
    monkeypatch.setattr(sim.shutil, "which", lambda name, *a, **k: None)
    monkeypatch.delenv("CC", raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", KernelUnavailableWarning)
        r = _short_run(paper, backend="numpy")
    assert r.backend == "numpy" and r.meta["backend_reason"] == "requested"


@needs_cc
def test_concurrent_first_builds_agree(fresh, tmp_path):
    """Two processes building the same kernel into an empty cache at the same time: both load a
    verified kernel without any cache warning, and the file left behind matches its record."""
    code = ("import warnings, rctc.sim as s; from rctc.problem.core import Problem; "
            "warnings.simplefilter('error', s.KernelCacheWarning); "
            "i = s.kernel_info(Problem.paper()); assert i['backend'] == 'c', i; print(i['sha256'])")
    env = dict(os.environ, RCTC_KERNEL_CACHE=str(fresh))
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    digests = {o[0].strip() for o in outs}
    sos = [f for f in os.listdir(fresh) if f.endswith(".so")]
    assert len(sos) == 1 and digests == {_sha(fresh / sos[0])}
    with open(fresh / (sos[0] + ".sha256")) as fh:
        assert fh.read().split()[0] in digests


def test_cache_dir_rechecked_at_every_use(fresh):
    """A directory that was safe at the first use and is opened up later is refused from then on."""
    assert sim._cache_dir() == str(fresh) and _mode(fresh) == 0o700
    os.chmod(fresh, 0o777)
    with pytest.warns(KernelCacheWarning, match="world-writable"):
        d = sim._cache_dir()
    assert d != str(fresh)
    assert sim._cache_dir() == d  # the private directory is kept for the rest of the process


def test_fallback_warning_is_one_line_on_stderr_once_per_process(fresh, tmp_path):
    """A fresh interpreter without any compiler on PATH: two simulations print exactly one line
    on stderr (the KernelUnavailableWarning), and both ran on the NumPy backend."""
    code = ("import rctc.sim as s, rctc.sim.closed_loop as cl; from rctc.problem.core import Problem; "
            "cl.numba_available = lambda: 'numba disabled'; p = Problem.paper(); "
            "print(s.simulate(p, None, None, t_final=0.01, dt=1e-3).backend); "
            "print(s.simulate(p, None, None, t_final=0.01, dt=1e-3).backend)")
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "PYTHONWARNINGS")}
    env.update(PATH=str(tmp_path / "empty-bin"), RCTC_KERNEL_CACHE=str(fresh))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["numpy", "numpy"]
    lines = r.stderr.splitlines()
    assert len(lines) == 2, lines        # numba unavailable, then no C compiler: one line each
    assert "KernelUnavailableWarning" in lines[0] and "numba disabled" in lines[0]
    assert "KernelUnavailableWarning" in lines[1] and "no C compiler found" in lines[1]


@pytest.mark.slow
def test_no_compiler_needed_with_numba(tmp_path):
    """issue 15: a fresh interpreter with no compiler on PATH runs the compiled numba kernels
    (LLVM ships in the wheel), silently; the default (warm) user cache is used."""
    code = ("import rctc.sim as s; from rctc.problem.core import Problem; p = Problem.paper(); "
            "print(s.simulate(p, None, None, t_final=0.01, dt=1e-3).backend)")
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "PYTHONWARNINGS")}
    env.update(PATH=str(tmp_path / "empty-bin"))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=600, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["numba"] and r.stderr == ""


def test_uncreatable_cache_dir_falls_back_to_private(fresh, tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("RCTC_KERNEL_CACHE", str(blocker / "kernels"))
    with pytest.warns(KernelCacheWarning, match="cannot create it"):
        d = sim._cache_dir()
    assert os.path.isdir(d) and _mode(d) == 0o700 and not d.startswith(str(blocker))


def test_default_location_follows_xdg_cache_home(monkeypatch, tmp_path):
    monkeypatch.delenv("RCTC_KERNEL_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert sim._default_cache_dir() == str(tmp_path / "xdg" / "rctc" / "kernels")
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # XDG spec: relative paths ignored
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert sim._default_cache_dir() == str(tmp_path / "home" / ".cache" / "rctc" / "kernels")


# ---------------------------------------------------------------------------------------------
# issue 15: one file check for every cache (C .so + record, numba modules, numba's pickles)
# ---------------------------------------------------------------------------------------------
def test_open_checked_is_the_one_file_check(tmp_path):
    """open_checked: bytes of a private regular file; refuses a symlink, a directory, and a
    group- or world-writable file (identities on os.stat metadata)."""
    f = tmp_path / "k.bin"
    f.write_bytes(b"abc" * 1000)
    os.chmod(f, 0o600)
    assert sim.open_checked(str(f)) == (b"abc" * 1000, "")
    assert sim.open_checked(str(f), limit=4) == (b"abca", "")
    for mode, word in ((0o620, "group- or world-writable"), (0o602, "group- or world-writable")):
        os.chmod(f, mode)
        data, why = sim.open_checked(str(f))
        assert data is None and word in why
    os.chmod(f, 0o600)
    link = tmp_path / "link.bin"
    link.symlink_to(f)
    assert sim.open_checked(str(link))[0] is None          # O_NOFOLLOW
    assert sim.open_checked(str(tmp_path))[1] == "not a regular file"
    assert "cannot open" in sim.open_checked(str(tmp_path / "missing"))[1]


def test_fast_module_and_c_loader_share_open_checked():
    """The numba module loader (rctc.jitcache.load_module: rctc.sim.fast's modules and the VM's
    kernel) has no private copy of the checks (they must not drift apart)."""
    import inspect

    import rctc.sim.fast as fast
    src = inspect.getsource(jitcache.load_module)
    assert "open_checked(path)" in src and "os.fstat" not in src and "_read_checked" not in src
    assert fast._load is jitcache.load_module
    assert "os.fstat" not in inspect.getsource(fast)


def test_numba_pickle_cache_files_checked(tmp_path, monkeypatch):
    """numba's .nbi/.nbc pickles live in __pycache__ of the module's own 0700 directory (named
    by the module hash); a group-writable or foreign file there switches numba's on-disk cache
    off for the module (with a KernelCacheWarning); $NUMBA_CACHE_DIR does too."""
    import rctc.sim.fast as fast
    from rctc.model.planar import paper_arm
    monkeypatch.setenv("RCTC_KERNEL_CACHE", str(tmp_path / "cache"))
    state: dict = {}   # the one cache state of rctc.jitcache (rctc.sim.kernels re-exports it)
    monkeypatch.setattr(jitcache, "_CACHE_STATE", state)
    monkeypatch.setattr(sim, "_CACHE_STATE", state)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    dyn = paper_arm().model.dynamics
    src = fast.module_source(dyn, dyn, 2, 13)
    first = fast._load(src)
    d = first["dir"]
    assert os.path.basename(d) == "numba-" + first["sha256"][:40] and _mode(d) == 0o700
    assert os.path.dirname(first["path"]) == d and first["numba_cache"]
    pc = os.path.join(d, "__pycache__")
    assert _mode(pc) == 0o700
    assert fast._numba_cache_reason(d) is None
    bad = os.path.join(pc, "rctc_numba_x.batch_terms-1.py311.nbi")
    with open(bad, "wb") as fh:
        fh.write(b"not a pickle")
    os.chmod(bad, 0o664)
    assert "group- or world-writable" in fast._numba_cache_reason(d)
    with pytest.warns(KernelCacheWarning, match="numba cache .* refused"):
        again = fast._load(src)
    assert not again["numba_cache"]
    fast._seal_numba_cache(d)                      # what runs after numba wrote its files
    assert _mode(bad) == 0o600 and fast._numba_cache_reason(d) is None
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert "NUMBA_CACHE_DIR" in fast._numba_cache_reason(d)
