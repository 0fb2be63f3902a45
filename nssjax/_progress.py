"""A minimal progress bar on stderr (no dependency). On a terminal it redraws in place at
most ten times a second; otherwise it writes a line at every tenth of the work."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(items: Iterable[T], total: int | None = None, label: str = "", enabled: bool = True) -> Iterator[T]:
    """Yield ``items`` while drawing ``label [#####.....] k/n  eta`` on stderr."""
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = None
    stream = sys.stderr
    start = time.perf_counter()
    width = 30
    k = 0
    tty = stream.isatty()
    last = [-1.0, -1]

    def draw(final: bool = False) -> None:
        if not enabled:
            return
        elapsed = time.perf_counter() - start
        if tty and not final and elapsed - last[0] < 0.1 and k != total:
            return
        if not tty:
            tenth = int(10 * k / total) if total else k
            if tenth == last[1] and not final:
                return
            last[1] = tenth
        last[0] = elapsed
        if total:
            filled = int(width * k / total)
            eta = elapsed / k * (total - k) if k else 0.0
            line = f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {k}/{total} {elapsed:5.1f}s eta {eta:5.1f}s"
        else:
            line = f"\r{label} {k} {elapsed:5.1f}s"
        stream.write((line + ("\n" if final else "")) if tty else line[1:] + "\n")
        stream.flush()

    draw()
    for item in items:
        yield item
        k += 1
        if k != total:
            draw()
    draw(final=True)
