"""What the subcommands share: the exit codes and ``--json FILE`` output ('-' for stdout).

Files are written atomically; a path that cannot be written is bad input
(:class:`~rctc.errors.InputError` naming the option, exit 2), never a traceback.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from rctc.errors import InputError

#: exit codes of every command
EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_NUMERICAL, EXIT_INCONCLUSIVE = 0, 1, 2, 3, 4
#: exit code of each verdict (rho bound, decay certificate, certificate)
VERDICT_EXIT = {"certified": EXIT_OK, "not_certified": EXIT_FAIL, "inconclusive": EXIT_INCONCLUSIVE}


def check_writable(opt: str, path: str, *, is_dir: bool) -> None:
    """Bad output path -> InputError (exit 2) before anything is computed."""
    p = Path(path).resolve()
    parent = p if is_dir else p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK) or (is_dir and p.exists() and not p.is_dir()):
        raise InputError(opt, "a path in a writable directory", path,
                         f"{parent} is not a writable directory")


def write_file(option: str, path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (temporary file + rename, usual permissions);
    parent directories are created.  An ``OSError`` becomes an ``InputError`` naming ``option``."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=str(p.parent), prefix=f".{p.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(option, "a writable file path", str(path), str(exc)) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)   # mkstemp creates 0600; use the usual permissions
        os.replace(tmp, p)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise InputError(option, "a writable file path", str(path), str(exc)) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _unlink_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def emit(option: str, path: str, text: str) -> None:
    """``text`` (one trailing newline added) to stdout when ``path == '-'``, else to the file."""
    if path == "-":
        sys.stdout.write(text + "\n")
    else:
        write_file(option, path, text + "\n")
