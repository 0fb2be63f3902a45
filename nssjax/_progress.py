"""Progress bars on stderr, drawn by tqdm: only on a terminal (a log file or a pipe gets none) and
never when ``enabled`` is False (``--quiet``)."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress(items: Iterable[T], total: int | None = None, label: str = "", enabled: bool = True) -> Iterator[T]:
    """Yield ``items`` while tqdm draws ``label`` with the count, rate and time left on stderr."""
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = None
    stream = sys.stderr
    show = enabled and stream.isatty()
    yield from tqdm(items, total=total, desc=label or None, file=stream, disable=not show, dynamic_ncols=True,
                    leave=True, mininterval=0.1)  # fmt: skip
