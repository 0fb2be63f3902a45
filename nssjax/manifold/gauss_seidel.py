"""Block Gauss-Seidel geodesics (the default solver): relaxation passes over groups of nodes
along a sweep order, each group updated from the current values of the others and closed
exactly inside itself (kernels in ``_gauss_seidel.py``).

All pairs: symmetric seeding of later source chunks and skipping groups whose inputs did not
change; 4-6 passes instead of 22-43 sweeps, and half the rows: 11-16x fewer (min,+) operations
than ``Relaxation`` on the demo bodies at 50-25 mm and 3.5-7x faster
(experiments/results/isomap_cpu.md, kernels table). From landmarks, the same passes without the
symmetric seeding, sources sorted along the sweep order: 4-8 passes instead of 22-53 sweeps,
6-9x fewer (min,+) pairs and 2-6x faster than ``Relaxation`` from 256 MaxMin landmarks at
50-20 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from ..buckets import round_up
from ..constraints import Integer, validate
from ..errors import InvalidInputError
from ._gauss_seidel import gauss_seidel_all_pairs_padded, gauss_seidel_sources_padded, group_tables, sweep_order
from ._padding import bucket_size, resolve_dtype, width_bucket
from .distances import Geodesics, GeodesicSolver, check_sources
from .neighbours import Graph

__all__ = ["GaussSeidel"]


def _tables(graph: Graph, n_pad: int, group: int, dt):
    """Device tables in sweep order, ``pos`` ``(n_pad,)`` (graph point -> position, the
    identity on padding) and the padded neighbour-list width."""
    k_pad = width_bucket(graph.neighbours.shape[1])
    order = sweep_order(graph)
    tables = group_tables(graph, order, n_pad, group, k_pad, dt)
    pos = np.arange(n_pad, dtype=np.int32)
    pos[order] = np.arange(graph.n, dtype=np.int32)
    return tables, pos, k_pad


def _counts(passes, updates, n_pad: int, group: int, chunk: int, k_pad: int) -> tuple[int, int]:
    """(the most passes any chunk needed, (min,+) pairs); raises if a chunk hit the pass cap
    (``n_pad + 1``: a pass does at least a Jacobi sweep's work, so this cannot happen short of a
    bug)."""
    passes = int(np.asarray(passes).max())
    if passes > n_pad:
        raise RuntimeError(f"block Gauss-Seidel stopped at its pass cap ({passes}) unconverged")
    return passes, int(np.asarray(updates).sum()) * group * chunk * (k_pad + group)


@dataclass(frozen=True)
class GaussSeidel(GeodesicSolver):
    """Block Gauss-Seidel passes over groups of ``group`` nodes.

    ``chunk``: sources relaxed together (a multiple of ``group``); None picks it by size:
    all pairs 64 up to 2,048 points and 128 above (measured on the demo bodies, 2 cores: 64 is
    ~1.5x faster than 128 at 1,136 points, 128 ~1.3x faster than 64 at 2,824 and up; 256 and
    groups of 32 make XLA fuse the gathers differently, 3-8x slower a step); from sources up to
    128 at once.
    """

    group: int = 16
    chunk: int | None = None
    name = "gauss_seidel"
    has_sources = True
    _constraints = {"group": Integer(1), "chunk": Integer(1, none=True)}

    def __post_init__(self):
        validate(self)
        if self.chunk is not None and self.chunk % self.group:
            raise InvalidInputError(f"chunk ({self.chunk}) must be a multiple of group ({self.group})")

    def all_pairs(self, graph: Graph, dtype) -> Geodesics:
        dt = resolve_dtype(dtype)
        chunk = self.chunk or (64 if graph.n <= 2048 else 128)
        if chunk % self.group:
            raise InvalidInputError(f"chunk ({chunk}) must be a multiple of group ({self.group})")
        n_pad = bucket_size(graph.n, chunk)
        tables, pos, k_pad = _tables(graph, n_pad, self.group, dt)
        R, passes, updates = gauss_seidel_all_pairs_padded(*tables, jnp.int32(graph.n), self.group, chunk)
        sweeps, ops = _counts(passes, updates, n_pad, self.group, chunk, k_pad)
        return Geodesics(R, jnp.asarray(pos), None, graph.n, self.name, sweeps, ops)

    def from_sources(self, graph: Graph, sources, dtype) -> Geodesics:
        dt = resolve_dtype(dtype)
        src = check_sources(graph, sources)
        group = self.group
        chunk = self.chunk or min(128, round_up(len(src), group))
        n_pad = bucket_size(graph.n, 64 if graph.n <= 1024 else 128)
        tables, pos, k_pad = _tables(graph, n_pad, group, dt)
        # sources in sweep order, so a chunk's sources lie close together and more groups are
        # skipped (demo bodies, 256 MaxMin landmarks: 10-25% fewer (min,+) pairs); the columns
        # stay in that order (col_src says which source each one is)
        at = pos[src]
        l_pad = -(-len(src) // chunk) * chunk
        col_src = np.arange(l_pad, dtype=np.int32)
        col_src[: len(src)] = np.argsort(at, kind="stable")
        padded = np.full(l_pad, -1, dtype=np.int32)
        padded[: len(src)] = at[col_src[: len(src)]]
        D, passes, updates = gauss_seidel_sources_padded(*tables, jnp.asarray(padded), group, chunk)
        sweeps, ops = _counts(passes, updates, n_pad, group, chunk, k_pad)
        return Geodesics(D, jnp.asarray(pos), col_src, graph.n, self.name, sweeps, ops)
