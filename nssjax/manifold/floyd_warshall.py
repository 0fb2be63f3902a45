"""Blocked Floyd-Warshall geodesics: tiles of ``T x T``; per pivot block, the diagonal tile is
closed, its row and column panels updated, and every row panel whose column tile holds a finite
entry gets the min-plus tile product (rows whose column tile is all +inf cannot change and are
skipped). Points are put in reverse Cuthill-McKee order first, so that the adjacency is banded
and many tiles stay +inf for long. All pairs only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..constraints import Integer, validate
from ._padding import bucket_size, resolve_dtype
from .distances import Geodesics, GeodesicSolver, dense_init
from .neighbours import Graph

__all__ = ["FloydWarshall"]


def _minplus(A: jax.Array, B: jax.Array) -> jax.Array:
    """``(A (min,+) B)[i, j] = min_k A[i, k] + B[k, j]``; XLA fuses it without the 3-D array."""
    return jnp.min(A[:, :, None] + B[None, :, :], axis=1)


def _fw_dense(D: jax.Array) -> jax.Array:
    """Plain Floyd-Warshall on a small square block."""

    def step(k, D):
        return jnp.minimum(D, D[:, k, None] + D[None, k, :])

    return lax.fori_loop(0, D.shape[0], step, D)


@partial(jax.jit, static_argnames=("tile",))
def _fw_blocked(D: jax.Array, tile: int):
    """Blocked Floyd-Warshall on ``(n, n)`` (n a multiple of tile); returns (D, tiles done)."""
    n = D.shape[0]
    nb = n // tile

    def pivot(kb, state):
        D, done = state
        k0 = kb * tile
        Dkk = _fw_dense(lax.dynamic_slice(D, (k0, k0), (tile, tile)))
        row = lax.dynamic_slice(D, (k0, 0), (tile, n))
        row = jnp.minimum(row, _minplus(Dkk, row))
        col = lax.dynamic_slice(D, (0, k0), (n, tile))
        col = jnp.minimum(col, _minplus(col, Dkk))
        live = jnp.isfinite(col.reshape(nb, tile, tile)).any(axis=(1, 2))

        # Row panel ib can only change through its column tile col[ib]; all +inf: skip.
        # (For ib == kb this reproduces `row`, and for the column block it reproduces `col`,
        # because Dkk is closed, so phase 2's results need no separate write.)
        def update(ib, D):
            def go(D):
                blk = lax.dynamic_slice(D, (ib * tile, 0), (tile, n))
                c = lax.dynamic_slice(col, (ib * tile, 0), (tile, tile))
                return lax.dynamic_update_slice(D, jnp.minimum(blk, _minplus(c, row)), (ib * tile, 0))

            return lax.cond(live[ib], go, lambda D: D, D)

        D = lax.fori_loop(0, nb, update, D)
        return D, done + jnp.sum(live, dtype=jnp.int32)

    return lax.fori_loop(0, nb, pivot, (D, jnp.int32(0)))


@dataclass(frozen=True)
class FloydWarshall(GeodesicSolver):
    """Blocked Floyd-Warshall with ``tile x tile`` tiles on RCM-ordered points."""

    tile: int = 64
    name = "floyd_warshall"
    _constraints = {"tile": Integer(1)}

    def __post_init__(self):
        validate(self)

    def all_pairs(self, graph: Graph, dtype) -> Geodesics:
        dt = resolve_dtype(dtype)
        tile = self.tile
        n_pad = bucket_size(graph.n, tile)
        order = np.asarray(reverse_cuthill_mckee(graph.to_scipy(), symmetric_mode=True))
        D, done = _fw_blocked(dense_init(graph, n_pad, dt, order), tile)
        full = np.concatenate([order, np.arange(graph.n, n_pad)])
        pos = jnp.asarray(np.argsort(full).astype(np.int32))  # row of each graph point
        nb = n_pad // tile
        ops = nb * tile**3 + int(done) * tile * tile * n_pad  # diagonal closures + row-panel products
        return Geodesics(D, pos, None, graph.n, self.name, nb, ops, tile_products=int(done))
