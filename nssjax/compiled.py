"""The process's compiled programs against the kernel's limit on memory mappings (Linux).

Every program XLA compiles for the CPU stays loaded while its jitted function lives (JAX's
in-memory caches keep each executable), and each takes some 25-50 memory mappings of the process
(its code and data sections). Linux allows a process ``vm.max_map_count`` mappings (65,530 by
default). A long-lived process that compiles a few thousand distinct programs (volumes of many
sizes and voxel sizes, sequences of many lengths: the fuzz campaign, a service that runs for
days) reaches that limit; LLVM's next allocation then fails ("LLVM compilation error: Cannot
allocate memory") and the process dies of a segmentation fault (issue 28, found by
``experiments/fuzz.py`` with seed 1 after 9,596 cases).

:func:`ensure_map_headroom` counts the process's mappings and, above :data:`MAP_FRACTION` of the
limit, drops JAX's compiled programs (``jax.clear_caches()``: later calls compile again, or load
them from the persistent compilation cache) so that the next compilation has room; it returns a
note saying so. ``nssjax.run`` (and so every frame of ``run_sequence``) calls it before each frame.
Elsewhere than on Linux (no ``/proc/self/maps``) it does nothing.
"""

from __future__ import annotations

import functools
import gc
import time

__all__ = ["MAP_FRACTION", "RECHECK_S_PER_1000", "ensure_map_headroom", "map_count", "map_limit"]

MAP_FRACTION = 0.75
"""Share of ``vm.max_map_count`` above which the compiled programs are dropped. Not tuned on data:
at the default limit it leaves 16,382 mappings, some 300 programs (a first ``nssjax.run`` of a new
size compiles about 30), and a process below it never pays for recompiling."""

RECHECK_S_PER_1000 = 0.1
"""After a count of N mappings the next count waits N / 1000 x this many seconds: reading ``/proc/self/maps``
costs about 2.6 ms per 1,000 mappings on a loaded 2-core machine (33 ms at 12,700), so the check takes under 3 %
of a process that calls it without pause, and the count cannot grow by much meanwhile (compiling a program
takes 0.2-0.9 s and adds 25-50 mappings)."""

_next_check = 0.0  # time.monotonic() before which ensure_map_headroom does not count again
_MAPS = "/proc/self/maps"
_LIMIT = "/proc/sys/vm/max_map_count"


@functools.cache
def map_limit() -> int | None:
    """The kernel's limit on a process's memory mappings (``vm.max_map_count``), or None where unknown."""
    try:
        with open(_LIMIT, encoding="ascii") as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None


def map_count() -> int | None:
    """The number of memory mappings this process holds now, or None where it cannot be read."""
    try:
        with open(_MAPS, "rb") as f:
            return f.read().count(b"\n")
    except OSError:
        return None


def ensure_map_headroom(fraction: float = MAP_FRACTION) -> str | None:
    """Drop JAX's compiled programs when this process holds more than ``fraction`` of the kernel's
    limit on memory mappings; return a note saying so, else None (also where nothing is known)."""
    global _next_check
    limit = map_limit()
    if limit is None or time.monotonic() < _next_check:
        return None
    count = map_count()
    if count is None:
        return None
    _next_check = time.monotonic() + RECHECK_S_PER_1000 * count / 1000
    if count <= fraction * limit:
        return None
    import jax

    jax.clear_caches()
    gc.collect()
    after = map_count()
    _next_check = 0.0
    now = f"{after:,}" if after is not None else "an unknown number of"
    return (
        f"this process held {count:,} memory mappings, {count / limit:.0%} of the kernel's limit of {limit:,} "
        f"(vm.max_map_count), most of them JAX's compiled programs: they were dropped (jax.clear_caches(); "
        f"{now} mappings now) so that compiling can go on instead of the process "
        "dying; the next frames compile their kernels again (raise vm.max_map_count to keep them)"
    )
