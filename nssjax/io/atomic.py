"""Atomic file writes: write beside the target, then rename over it.

A reader never sees a half-written file, and a failed write leaves any earlier file intact.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import InvalidInputError

__all__ = ["atomic_path", "atomic_open", "check_output_path"]


def check_output_path(path: str | os.PathLike) -> Path:
    """Return ``path`` as a Path after checking that its folder exists and is writable."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise InvalidInputError(f"output path {p} is a folder; give a file name inside it")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise InvalidInputError(
            f"cannot write {p}: folder {parent} does not exist; create it first"
        )
    if not os.access(parent, os.W_OK):
        raise InvalidInputError(f"cannot write {p}: folder {parent} is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``."""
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
