"""Size buckets: the few padded sizes that arrays of varying size are rounded up to, so that one
compiled program serves every size in a bucket (JAX compiles once per shape).

Four schemes, each where its sizes come from:

* ``octave_bucket``: point counts of a frame (the geodesic kernels, Shepard interpolation): a
  multiple of 64 on a 1/8-octave grid, at most ~9% padding, logarithmically many shapes;
* ``width_bucket``: neighbour-list widths: the grid connectivities 6, 18, 26, then multiples of 8;
* ``round_up``: a multiple of a fixed step (a signed distance field's grid sides, a group's
  neighbour count, a chunk of sources);
* ``power_of_two``: counts of frames or starts fitted in one call (1, 2, 4, 8, ...).
"""

from __future__ import annotations

import math

__all__ = ["octave_bucket", "power_of_two", "round_up", "width_bucket"]


def round_up(n: int, step: int) -> int:
    """The smallest multiple of ``step`` that is >= ``n``."""
    return -(-int(n) // int(step)) * int(step)


def power_of_two(n: int) -> int:
    """The smallest power of two >= ``n`` (1 for n <= 1)."""
    return 1 << max(int(n) - 1, 0).bit_length()


def octave_bucket(n: int, multiple: int = 64) -> int:
    """The smallest bucket size >= n: a multiple of ``multiple`` on a 1/8-octave grid.

    Buckets grow by at most ~9% (2**(1/8)), so padding wastes at most that much work, and the
    number of distinct shapes (compilations) grows only logarithmically with N.
    """
    if n <= multiple:
        return multiple
    step = 2.0 ** (1.0 / 8.0)
    size = float(multiple)
    while True:
        b = int(math.ceil(size / multiple)) * multiple
        if b >= n:
            return b
        size *= step


def width_bucket(k: int) -> int:
    """Neighbour-list width bucket: the grid widths 6, 18, 26, then multiples of 8."""
    for b in (6, 18, 26):
        if k <= b:
            return b
    return round_up(k, 8)
