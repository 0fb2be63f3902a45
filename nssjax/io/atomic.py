"""Atomic file writes: write beside the target, then rename over it.

A reader never sees a half-written file, and a failed write leaves any earlier file intact.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import InvalidInputError

__all__ = ["atomic_path", "atomic_open", "check_output_path", "interrupt_guard"]

_INTERRUPTED = [False]  # set by interrupt_guard's SIGINT handler


@contextlib.contextmanager
def interrupt_guard() -> Iterator[None]:
    """For a command-line entry point: Ctrl-C (SIGINT) raises KeyboardInterrupt as usual and is
    also remembered, so that one which lands where Python ignores exceptions (a garbage-collector
    callback in JAX: Python prints "Exception ignored in ... KeyboardInterrupt" and the run goes
    on, found by ``experiments/fuzz.py``) still stops the run at its next atomic write: no
    output is written after an interrupt. Library code never installs it; off the main thread
    (where signals cannot be handled) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        _INTERRUPTED[0] = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _INTERRUPTED[0] = False


def _check_interrupted() -> None:
    if _INTERRUPTED[0]:
        raise KeyboardInterrupt("interrupted (Ctrl-C) earlier in this run: the output is not written")


def check_output_path(path: str | os.PathLike) -> Path:
    """Return ``path`` as a Path after checking that a file can be written there.

    Refused with InvalidInputError: a folder, something that is not a regular file (a device,
    a pipe), a missing or unwritable folder, and any folder where creating a file fails
    (``/proc``, ``/sys``, a read-only file system, a name too long for the file system): a
    temporary file is created beside ``path`` (the one :func:`atomic_path` would write) and
    removed again, so the check is the write itself, not a guess from permission bits.
    """
    try:
        p = Path(path)
        exists = p.exists()
    except (TypeError, ValueError) as exc:  # not a path, an embedded NUL byte
        raise InvalidInputError(f"malformed output path {path!r}: {exc}") from exc
    except OSError as exc:  # e.g. a name too long to even look up
        raise InvalidInputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    if exists and p.is_dir():
        raise InvalidInputError(f"output path {p} is a folder; give a file name inside it")
    if exists and not p.is_file():
        raise InvalidInputError(f"output path {p} is not a regular file (a device or a pipe?); give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise InvalidInputError(
            f"cannot write {p}: folder {parent} does not exist; create it first"
        )
    if not parent.is_dir():
        raise InvalidInputError(f"cannot write {p}: {parent} is not a folder")
    if not os.access(parent, os.W_OK):
        raise InvalidInputError(f"cannot write {p}: folder {parent} is not writable")
    try:
        prefix, suffix = f".{p.name}.", "".join(p.suffixes)  # the names atomic_path's temporary files get
        fd, probe = tempfile.mkstemp(dir=parent, prefix=prefix, suffix=suffix)
    except OSError as exc:  # /proc, /sys, a read-only file system, a name too long
        if exc.errno == errno.ENAMETOOLONG:
            raise InvalidInputError(
                f"cannot write {p.name[:40]}...: the name is too long for the file system (with the temporary "
                f"file's {len(prefix) - len(p.name) + 8 + len(suffix)} extra characters); choose a shorter name"
            ) from exc
        raise InvalidInputError(
            f"cannot write {p}: creating a file in {parent} fails ({exc.strerror or exc}); "
            "choose another folder or name"
        ) from exc
    except ValueError as exc:  # an embedded NUL byte
        raise InvalidInputError(f"malformed output path {path!r}: {exc}") from exc
    os.close(fd)
    os.unlink(probe)
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``."""
    _check_interrupted()
    target = check_output_path(path)
    fd, tmp = tempfile.mkstemp(
        dir=target.parent if str(target.parent) else ".",
        prefix=f".{target.name}.",
        suffix=suffix if suffix is not None else "".join(target.suffixes),
    )
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
    try:
        yield tmp_path
        _check_interrupted()  # an interrupt swallowed while the file was made
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file for writing that atomically becomes ``path`` on success."""
    if not any(m in mode for m in "wx"):
        raise ValueError("atomic_open is for writing; use mode 'w' or 'wb'")
    with atomic_path(path) as tmp, open(tmp, mode.replace("x", "w"), **kwargs) as f:
        yield f
