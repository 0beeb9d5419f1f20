"""A tiny progress reporter for long steps (foundation layer; display only, never a decision).

Long computations (the bound's branch and bound, the simulation, a sweep) call
:func:`current` and report through the object it returns::

    rep = progress.current()
    if rep.active:                     # cheap test: building the message costs nothing otherwise
        rep.update("bound joint 1", done=boxes, total=budget, info="gap 3.2 %")

By default :func:`current` is a no-op object (``active = False``), so library calls, tests and
workers print nothing.  A command line front end installs a real reporter for the duration of
a call with ``with progress.using(progress.reporter(flag)):`` (a pending line is ended on
exit); :func:`reporter` returns a :class:`TTYProgress` when stderr is a terminal, or when
asked (``flag=True``, ``--progress``, or the environment variable ``RCTC_PROGRESS=1``), and the
no-op object otherwise (``flag=False``, ``--quiet``, ``RCTC_PROGRESS=0``, or a pipe).

:class:`TTYProgress` writes one status line on stderr, rewritten in place with ``\\r`` (padded so
that a shorter line erases a longer one), throttled: at most one write per ``min_interval``
seconds (and per ``min_work`` units of work) except for the first and the final update of a
task.  ``finish`` ends the line with a newline.  Time is read only to throttle the display and to
estimate the ETA, never to decide anything: the numbers computed do not depend on whether or how
often progress is shown.
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import time
from typing import Iterator, TextIO

__all__ = ["NullProgress", "TTYProgress", "current", "using", "reporter", "wanted"]


class NullProgress:
    """The default reporter: does nothing (``active`` is False, so callers skip the formatting)."""

    active = False

    def update(self, task: str, done: int | float | None = None, total: int | float | None = None,
               info: str = "", *, force: bool = False) -> None:
        """Report that ``done`` of ``total`` units of ``task`` are finished (ignored)."""

    def finish(self, task: str, info: str = "") -> None:
        """End the status line of ``task`` (ignored)."""

    def message(self, text: str) -> None:
        """A permanent line (ignored)."""

    def close(self) -> None:
        """End a pending status line (ignored)."""


class TTYProgress(NullProgress):
    """Status line on ``stream`` (default stderr) rewritten with ``\\r``; see the module docstring.

    Parameters
    ----------
    stream : text stream, optional
    min_interval : float
        Seconds between two writes of the same task (display throttle).
    min_work : float
        Units of work between two writes of the same task (display throttle).
    """

    active = True

    def __init__(self, stream: TextIO | None = None, *, min_interval: float = 0.2, min_work: float = 0.0,
                 clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.min_interval = float(min_interval)
        self.min_work = float(min_work)
        self._clock = clock
        self._task: str | None = None
        self._t_start = 0.0
        self._t_last = -1e300
        self._done_last: float | None = None
        self._width = 0
        self.writes = 0

    def _write(self, text: str, end: str = "") -> None:
        pad = max(0, self._width - len(text))
        self.stream.write("\r" + text + " " * pad + end)
        self.stream.flush()
        self._width = 0 if end else len(text)
        self.writes += 1

    def update(self, task: str, done=None, total=None, info: str = "", *, force: bool = False) -> None:
        now = self._clock()
        if task != self._task:   # a new task rewrites the same line (the padding erases the old one)
            self._task, self._t_start, self._t_last, self._done_last = task, now, -1e300, None
            force = True
        final = done is not None and total is not None and done >= total
        if not (force or final):
            if now - self._t_last < self.min_interval:
                return
            if (self.min_work and done is not None and self._done_last is not None
                    and done - self._done_last < self.min_work):
                return
        self._t_last, self._done_last = now, done
        self._write(self._line(task, done, total, info, now))

    def _line(self, task, done, total, info, now) -> str:
        parts = [task]
        if done is not None and total:
            parts.append(f"{_num(done)}/{_num(total)} ({100.0 * done / total:.0f} %)")
            elapsed = now - self._t_start
            if 0 < done < total and elapsed > 1.0:
                parts.append(f"ETA {_duration(elapsed * (total - done) / done)}")
        elif done is not None:
            parts.append(_num(done))
        if info:
            parts.append(info)
        return "  ".join(parts)

    def finish(self, task: str, info: str = "") -> None:
        if self._task == task or self._task is None:
            self._write(f"{task}  {info}".rstrip(), end="\n")
            self._task = None

    def close(self) -> None:
        if self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
        self._task = None

    def message(self, text: str) -> None:
        if self._width:   # erase the status line, print the message, the next update redraws
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
            self._t_last = -1e300
        self.stream.write(text + "\n")
        self.stream.flush()


def _num(x) -> str:
    return f"{int(x)}" if float(x) == int(x) else f"{float(x):.3g}"


def _duration(s: float) -> str:
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


_NULL = NullProgress()
_CURRENT: contextvars.ContextVar[NullProgress] = contextvars.ContextVar("rctc_progress", default=_NULL)


def current() -> NullProgress:
    """The reporter installed by :func:`using` (the no-op :class:`NullProgress` by default)."""
    return _CURRENT.get()


@contextlib.contextmanager
def using(rep: NullProgress | None) -> Iterator[NullProgress]:
    """Install ``rep`` (None: the no-op reporter) as :func:`current` inside the ``with`` block."""
    token = _CURRENT.set(rep if rep is not None else _NULL)
    try:
        yield current()
    finally:
        _CURRENT.reset(token)
        (rep if rep is not None else _NULL).close()


def wanted(flag: bool | None = None, stream: TextIO | None = None) -> bool:
    """Whether to show progress: ``flag`` if given (``--progress`` True, ``--quiet`` False), else
    ``RCTC_PROGRESS`` (``1``/``0``) if set, else whether ``stream`` (stderr) is a terminal."""
    if flag is not None:
        return bool(flag)
    env = os.environ.get("RCTC_PROGRESS", "").strip().lower()
    if env in ("1", "true", "yes", "on"):
        return True
    if env in ("0", "false", "no", "off"):
        return False
    s = stream if stream is not None else sys.stderr
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError):
        return False


def reporter(flag: bool | None = None, stream: TextIO | None = None) -> NullProgress:
    """A :class:`TTYProgress` on ``stream`` if :func:`wanted`, else the no-op reporter."""
    return TTYProgress(stream) if wanted(flag, stream) else _NULL
