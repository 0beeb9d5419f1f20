"""Where the cells run: in this process, on a joblib pool of loky processes (the local default,
two workers), or on a Dask distributed cluster (``--scheduler tcp://HOST:PORT`` or a
``LocalCluster`` with ``--dask-local N``).

Every engine has ``map_unordered(fn, tasks, on_error) -> iterator of results`` (in completion
order; the caller orders them by cell index) and ``close()``.  ``fn`` is a module-level function
(:func:`rctc.sweep.tasks.run_cell`, :func:`rctc.sweep.montecarlo.run_shard`) and each task plain
data, so nothing but the task is shipped.  The engine never changes a result: the sweep's
summary is the same, byte for byte, on all of them.

Failures: with Dask, a worker killed mid-task is the scheduler's business (the task is
rescheduled on another worker; after ``distributed.scheduler.allowed-failures`` losses it is
reported through ``on_error`` and recorded as an error of that cell).  With joblib a killed
worker stops the pool (``TerminatedWorkerError``): the cells finished so far are stored, and a
re-run computes only the rest.  An unreachable scheduler is bad input (``InputError`` naming
``--scheduler``: exit 2, one line).
"""
from __future__ import annotations

import contextlib
import io
import logging
from typing import Callable, Iterable, Iterator

from rctc.bound.parallel import check_workers
from rctc.errors import InputError

__all__ = ["SerialEngine", "JoblibEngine", "DaskEngine", "make_engine", "DEFAULT_WORKERS"]

DEFAULT_WORKERS = 2


class SerialEngine:
    """Every task in this process, in order."""

    name = "serial"
    workers = 1

    def map_unordered(self, fn: Callable, tasks: Iterable[dict], on_error: Callable) -> Iterator:
        for t in tasks:
            yield fn(t)

    def close(self) -> None:
        pass


class JoblibEngine:
    """joblib ``Parallel(backend="loky")`` with ``workers`` processes, results as they complete."""

    name = "joblib"

    def __init__(self, workers: int = DEFAULT_WORKERS):
        self.workers = check_workers(workers, "--workers")

    def map_unordered(self, fn: Callable, tasks: Iterable[dict], on_error: Callable) -> Iterator:
        from joblib import Parallel, delayed  # local: ~0.2 s import, not needed by rctc --help
        tasks = list(tasks)
        if not tasks:
            return
        par = Parallel(n_jobs=min(self.workers, len(tasks)), backend="loky", return_as="generator_unordered")
        yield from par(delayed(fn)(t) for t in tasks)

    def close(self) -> None:
        pass


class DaskEngine:
    """A ``distributed.Client`` on ``address``, or on a new loopback ``LocalCluster`` of
    ``local_workers`` single-threaded worker processes (closed by :meth:`close`)."""

    name = "dask"

    def __init__(self, address: str | None = None, *, local_workers: int | None = None,
                 timeout: float = 10.0):
        try:
            import distributed  # local: ~1 s import; the optional extra rctc[dask]
        except ImportError:
            raise InputError("--scheduler/--dask-local",
                             "Dask distributed installed (pip install 'rctc[dask]')",
                             "no module named distributed") from None
        self.cluster = None
        if address is None:
            n = check_workers(local_workers if local_workers is not None else DEFAULT_WORKERS, "--dask-local")
            with _quiet():
                self.cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                        host="127.0.0.1", dashboard_address=None)
            address = self.cluster.scheduler_address
        elif not isinstance(address, str) or "://" not in address:
            raise InputError("--scheduler", "a Dask scheduler address such as tcp://HOST:8786", address)
        try:
            with _quiet():
                self.client = distributed.Client(address, timeout=float(timeout), set_as_default=False)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise InputError("--scheduler", "a reachable Dask scheduler", address,
                             f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}") from None
        self.address = address
        self.workers = len(self.client.scheduler_info().get("workers", {}))

    def worker_pids(self) -> dict[str, int]:
        """Worker address -> process id (for tests that kill a worker)."""
        import os
        return self.client.run(os.getpid)

    def map_unordered(self, fn: Callable, tasks: Iterable[dict], on_error: Callable) -> Iterator:
        import distributed
        tasks = list(tasks)
        if not tasks:
            return
        futures = self.client.map(fn, tasks, pure=False)
        of = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        for fut in distributed.as_completed(futures, loop=self.client.loop):
            try:
                yield fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: recorded for that cell
                yield on_error(of[fut.key], exc)
            finally:
                fut.release()

    def close(self) -> None:
        for obj in (getattr(self, "client", None), self.cluster):
            if obj is not None:
                with contextlib.suppress(Exception), _quiet():
                    obj.close()
        self.cluster = None


@contextlib.contextmanager
def _quiet():
    """Silence distributed's start-up/shutdown chatter (logging and stderr)."""
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            yield
    finally:
        log.setLevel(level)


def make_engine(*, engine: str = "joblib", workers: int = DEFAULT_WORKERS, scheduler: str | None = None,
                dask_local: int | None = None, timeout: float = 10.0):
    """The engine of the CLI options (``--scheduler`` / ``--dask-local`` select Dask)."""
    if scheduler is not None and dask_local is not None:
        raise InputError("--scheduler/--dask-local", "one of them", [scheduler, dask_local])
    if scheduler is not None or dask_local is not None:
        return DaskEngine(scheduler, local_workers=dask_local, timeout=timeout)
    if engine == "serial":
        return SerialEngine()
    if engine == "joblib":
        return JoblibEngine(workers)
    raise InputError("--engine", "serial or joblib (or --scheduler / --dask-local for Dask)", engine)
