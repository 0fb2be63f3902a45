"""Parity-coloured relaxation for voxel graphs: Gauss-Seidel over 8 colour classes.

A voxel ``(x, y, z)`` has colour ``(x % 2) + 2 (y % 2) + 4 (z % 2)``; in a 6/18/26-neighbour
graph no two neighbours share a colour. A sweep updates the classes one after the other, each
from the *current* values of the others (Gauss-Seidel by colour), so that a distance crosses
two edges per sweep instead of one: about half the sweeps of plain (Jacobi) relaxation for the
same work per sweep. The distances of each class are a separate ``(M, S)`` array (node-major,
``M`` the padded class size) and every neighbour slot reads a statically known class, so each
phase is one fused gather-min with no copy of the whole state. Any order of updates gives the
exact fixed point (relaxation only lowers upper bounds); the colouring only changes the speed.
Radii beyond one voxel (epsilon graphs) add same-colour neighbours, read at their old values.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ._padding import bucket_size
from .neighbours import Graph

__all__ = ["ColouredLayout", "coloured_layout", "relax_coloured"]

N_COLOURS = 8


class ColouredLayout:
    """Host-side tables: per colour pair ``(c, c2)`` the neighbours of class ``c`` in ``c2``.

    Table shapes depend only on the class size bucket ``M`` and the neighbourhood class (the
    largest L1 length of an edge offset, 1/2/3 for 6/18/26 neighbours): pair ``(c, c2)`` has
    ``2**popcount(c ^ c2)`` slots, the number of grid offsets with that parity pattern. So all
    frames of a sequence share one compilation per size bucket.
    """

    def __init__(self, graph: Graph, reach: int):
        g = np.asarray(graph.grid_indices)
        n = graph.n
        colour = ((g[:, 0] % 2) + 2 * (g[:, 1] % 2) + 4 * (g[:, 2] % 2)).astype(np.int8)
        members = [np.flatnonzero(colour == c) for c in range(N_COLOURS)]
        # +1: every class keeps at least one padding row (row M - 1 of class 0 is all +inf)
        self.M = bucket_size(max(len(m) for m in members) + 1, 16)
        local = np.empty(n, dtype=np.int32)
        for m in members:
            local[m] = np.arange(len(m))
        self.pos = colour.astype(np.int64) * self.M + local  # node -> row of the (8 M, S) state
        # the neighbour in slot k of node i has colour colour[i] ^ par[i, k]; vectorized over
        # all nodes per parity pattern, then split by the node's colour
        par = np.where(graph.mask, colour[:, None] ^ colour[graph.neighbours], 0)
        nbr_local = local[graph.neighbours]
        self.tables: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        for d in range(1, N_COLOURS):
            bits = bin(d).count("1")
            if bits > reach:
                continue
            width = 2**bits
            sel = par == d
            slot = np.cumsum(sel, axis=1, dtype=np.int32) - 1  # rank among the row's d-slots
            rows, cols = np.nonzero(sel)  # row-major: slots in increasing order within a row
            nbr_d = np.zeros((n, width), dtype=np.int32)
            w_d = np.full((n, width), np.inf)
            nbr_d[rows, slot[rows, cols]] = nbr_local[rows, cols]
            w_d[rows, slot[rows, cols]] = graph.weights[rows, cols]
            for c, m in enumerate(members):
                nbr = np.zeros((self.M, width), dtype=np.int32)
                w = np.full((self.M, width), np.inf)
                nbr[: len(m)] = nbr_d[m]
                w[: len(m)] = w_d[m]
                self.tables[(c, c ^ d)] = (nbr, w)

    def device_tables(self, dtype):
        """``(keys, widths, nbr_all, w_all)``: the tables in key order packed side by side
        into two ``(M, sum(widths))`` device arrays (two transfers instead of 2 x 56, ~15 ms
        a call at small N); :func:`relax_coloured` splits them by static column ranges."""
        keys = tuple(sorted(self.tables))
        widths = tuple(int(self.tables[k][0].shape[1]) for k in keys)
        nbr_all = jnp.asarray(np.concatenate([self.tables[k][0] for k in keys], axis=1))
        w_all = jnp.asarray(np.concatenate([self.tables[k][1] for k in keys], axis=1), dtype)
        return keys, widths, nbr_all, w_all


def coloured_layout(graph: Graph) -> ColouredLayout | None:
    """The layout for a voxel graph with edges inside the 3x3x3 cube, else None (Jacobi)."""
    if graph.grid_indices is None:
        return None
    g = np.asarray(graph.grid_indices, dtype=np.int32)
    off = np.abs(g[graph.neighbours] - g[:, None, :]) * graph.mask[:, :, None]  # (N, K, 3)
    if not graph.mask.any() or off.max() > 1:
        return None  # radius beyond one voxel: same-colour neighbours; plain relaxation
    return ColouredLayout(graph, int(off.sum(axis=2).max()))


def _sweep(blocks, keys, nbrs, ws):
    blocks = list(blocks)
    by_colour: dict[int, list[int]] = {}
    for i, (c, _) in enumerate(keys):
        by_colour.setdefault(c, []).append(i)
    for c in range(N_COLOURS):
        acc = blocks[c]
        for i in by_colour.get(c, []):
            src = blocks[keys[i][1]]
            nbr, w = nbrs[i], ws[i]
            for k in range(nbr.shape[1]):
                acc = jnp.minimum(acc, src[nbr[:, k]] + w[:, k, None])
        blocks[c] = acc
    return tuple(blocks)


@partial(jax.jit, static_argnames=("keys", "widths", "chunk", "check_every", "M"))
def relax_coloured(
    nbr_all, w_all, pos, sources, keys, widths, chunk: int, check_every: int, M: int
):
    """Node-major distances ``(len(pos), L)`` from ``sources`` (< 0: padding) and sweeps.

    ``nbr_all``/``w_all``: the packed tables of :meth:`ColouredLayout.device_tables`. ``pos``
    maps each output row (node) to its row in the stacked state (padding rows to an all-+inf
    row).
    """
    dtype = w_all.dtype
    bounds = np.cumsum((0,) + widths)
    nbrs = tuple(nbr_all[:, a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    ws = tuple(w_all[:, a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    cols = jnp.arange(chunk)
    max_rounds = -(-N_COLOURS * M // check_every) + 1

    def one(src):
        rows = jnp.where(src >= 0, pos[jnp.maximum(src, 0)], N_COLOURS * M)
        D0 = jnp.full((N_COLOURS * M, chunk), jnp.inf, dtype).at[rows, cols].set(0, mode="drop")
        blocks = tuple(D0.reshape(N_COLOURS, M, chunk)[c] for c in range(N_COLOURS))

        def body(state):
            B, _, r = state
            Bn = B
            for _ in range(check_every):
                Bn = _sweep(Bn, keys, nbrs, ws)
            changed = jnp.any(jnp.stack([jnp.any(a < b) for a, b in zip(Bn, B, strict=True)]))
            return Bn, changed, r + 1

        B, _, r = lax.while_loop(
            lambda s: s[1] & (s[2] < max_rounds), body, (blocks, jnp.bool_(True), jnp.int32(0))
        )
        return jnp.concatenate(B, axis=0)[pos], r * check_every

    out, sweeps = lax.map(one, sources.reshape(-1, chunk))
    return out.transpose(1, 0, 2).reshape(pos.shape[0], -1), sweeps
