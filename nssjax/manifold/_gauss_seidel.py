"""All-pairs and multi-source geodesics by block Gauss-Seidel relaxation over ordered node groups.

Vocabulary and shapes (``n_pad`` padded nodes, ``G`` nodes a group, ``S`` sources a chunk):
- the nodes are renumbered along a sweep order (voxel graphs: lexicographic grid order, the
  axis of largest extent varying slowest; point clouds: breadth-first order from a peripheral
  point) and cut into ``n_pad / G`` consecutive *groups*;
- a *pass* updates the groups one after the other (forward, then backward on the next pass),
  each from the current values of all others (Gauss-Seidel), so that a distance travels along
  the whole order in one pass instead of one edge a sweep (the idea of fast sweeping). A
  group's update is the sparse min-plus product over its neighbour list followed by the dense
  min-plus product with the group's *closure* ``W`` ``(G, G)`` (shortest paths inside the
  group's induced subgraph, precomputed on the host), so a group is solved exactly given its
  surroundings; without the closure the nodes of a group would see each other's old values
  and need ~4x the passes;
- distances are node-major, ``D[v, s]`` for the ``S`` sources of a chunk, so each neighbour
  gather reads a contiguous row, and the ``(n_pad, S)`` block stays in cache (L2 up to a few
  thousand points, L3 beyond). The block is the
  carry of the loop over groups and each group is written back with ``dynamic_update_slice``,
  in place (the group's change test feeds the written value, so no read of the old rows
  outlives the write; a test beside the write made XLA copy the block each step);
- *symmetry*: chunks follow the node order, and distances are symmetric, so when chunk ``c``
  starts, the rows of all nodes before it are already exact (the transposed results of earlier
  chunks); they seed the block and their groups are never updated: half the work;
- a group is skipped when neither its rows nor those of the groups it reads changed since its
  last update (recomputing would give the same rows: the closure is idempotent), so late
  passes cost little more than the loop;
- *from sources* (landmarks, ``gauss_seidel_sources_padded``): the same passes over all
  groups for an arbitrary set of source positions, without symmetric seeding; only the
  groups holding a source start out changed, so early passes skip the groups no distance
  has reached yet. Output node-major ``(n_pad, L_pad)``, in sweep order;
- a chunk stops after a pass that changes nothing, which is the exact fixed point (every edge
  satisfies ``D[v] <= D[u] + w``); relaxation only lowers upper bounds, so any order of updates
  gives the same distances.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from scipy.sparse.csgraph import breadth_first_order

from .neighbours import Graph

__all__ = [
    "sweep_order",
    "group_tables",
    "gauss_seidel_all_pairs_padded",
    "gauss_seidel_sources_padded",
]


def sweep_order(graph: Graph) -> np.ndarray:
    """Node order for the passes: ``order[i]`` is the node at position ``i``.

    Voxel graphs: lexicographic grid order, the axis of largest extent varying slowest (a
    body's height), so consecutive groups are compact slabs. Point clouds: breadth-first
    order from the point farthest (in hops) from point 0.
    """
    if graph.grid_indices is not None:
        gi = np.asarray(graph.grid_indices)
        axes = np.argsort(gi.max(axis=0) - gi.min(axis=0), kind="stable")  # smallest extent first
        return np.lexsort(tuple(gi[:, a] for a in axes)).astype(np.int64)
    A = graph.to_scipy()
    first, _ = breadth_first_order(A, 0, directed=False)
    order, _ = breadth_first_order(A, int(first[-1]), directed=False)
    return np.asarray(order, dtype=np.int64)


def group_tables(graph: Graph, order: np.ndarray, n_pad: int, group: int, k_pad: int, dtype):
    """Device tables in sweep order: neighbours ``(n_pad, k_pad)`` (positions), weights
    (+inf in unused slots), the group closures ``(n_pad / group, group, group)`` and, per
    group, the groups its neighbours lie in ``(n_pad / group, width)`` (padded with itself).

    Padding nodes (positions ``>= N``) are isolated: their slots point at themselves.
    """
    n, k = graph.neighbours.shape
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(n)
    nbr = np.repeat(np.arange(n_pad, dtype=np.int32)[:, None], k_pad, axis=1)
    w = np.full((n_pad, k_pad), np.inf)
    nbr[:n, :k] = pos[graph.neighbours[order]]
    w[:n, :k] = np.where(graph.mask[order], graph.weights[order], np.inf)
    # closure of each group's induced subgraph: edges between nodes of one group, then
    # Floyd-Warshall on all groups at once (group x group per group: negligible)
    ng = n_pad // group
    W = np.full((ng, group, group), np.inf)
    rows = np.repeat(np.arange(n_pad, dtype=np.int32), k_pad)
    cols = nbr.ravel()
    same = (rows // group == cols // group) & np.isfinite(w.ravel())
    r, c, ww = rows[same], cols[same], w.ravel()[same]
    np.minimum.at(W, (r // group, r % group, c % group), ww)
    W[:, np.arange(group), np.arange(group)] = 0.0
    for m in range(group):
        np.minimum(W, W[:, :, m, None] + W[:, None, m, :], out=W)
    # the distinct groups each group reads (its own among them), padded with its own index
    touched = np.sort((nbr // group).reshape(ng, group * k_pad), axis=1)
    dup = np.zeros_like(touched, dtype=bool)
    dup[:, 1:] = touched[:, 1:] == touched[:, :-1]
    touched = np.sort(np.where(dup, ng, touched), axis=1)  # distinct groups first, then ng
    width = int((touched < ng).sum(axis=1).max())
    near = np.where(touched[:, :width] < ng, touched[:, :width], np.arange(ng)[:, None])
    return (jnp.asarray(nbr), jnp.asarray(w, dtype), jnp.asarray(W, dtype),
            jnp.asarray(near, dtype=jnp.int32))


def _update(g, D, nbr, w, W, G: int):
    """Group ``g``'s rows from the current block: the sparse min-plus product over its
    neighbour slots, then the closure inside the group; returns ``(D, changed)``."""
    K = nbr.shape[1]
    S = D.shape[1]
    start = g * G
    idx = lax.dynamic_slice(nbr, (start, 0), (G, K))
    wg = lax.dynamic_slice(w, (start, 0), (G, K))
    old = lax.dynamic_slice(D, (start, 0), (G, S))
    acc = old
    for k in range(K):  # one contiguous-row gather a slot, fused into the min
        acc = jnp.minimum(acc, D[idx[:, k]] + wg[:, k, None])
    Wg = lax.dynamic_index_in_dim(W, g, keepdims=False)
    # the closure inside the group, one column of it at a time: (G, S) rows in registers, no
    # (G, G, S) temporary (1.12x a pass against jnp.min over the broadcast; experiments/bench_kernel.py)
    new = acc[0][None, :] + Wg[:, 0, None]
    for j in range(1, G):
        new = jnp.minimum(new, acc[j][None, :] + Wg[:, j, None])
    changed = jnp.any(new < old)
    # `where` makes the test an input of the write (a no-op on the values), so XLA orders
    # the read of the old rows before the in-place write instead of copying the block
    return lax.dynamic_update_slice(D, jnp.where(changed, new, old), (start, 0)), changed


def _converge(D, nbr, w, W, near, g0, changed_at, G: int, max_passes: int):
    """Alternating passes over groups ``g0 .. ng - 1`` until a pass changes nothing.

    ``changed_at[g]`` (``(ng,)`` int32) is the step at which group ``g`` last changed, 0
    for the groups whose seeded rows are new and -1 for those that can wait for a
    neighbour to change (every group starts as never updated). Returns
    ``(D, passes, group updates computed)``.
    """
    ng = W.shape[0]

    def one_pass(state):
        D, changed_at, done_at, t, _, p, u = state
        forward = p % 2 == 0

        def step(i, st):
            D, changed_at, done_at, t, n_changed, u = st
            g = jnp.where(forward, g0 + i, ng - 1 - i)
            # a group whose inputs (its rows and its neighbours' groups) did not change
            # since its last update would give the same rows again (the closure is
            # idempotent): skip it
            need = jnp.max(changed_at[near[g]]) > done_at[g]
            D, changed = lax.cond(
                need, lambda D: _update(g, D, nbr, w, W, G), lambda D: (D, False), D
            )
            changed_at = changed_at.at[g].set(jnp.where(changed, t, changed_at[g]))
            return D, changed_at, done_at.at[g].set(t), t + 1, n_changed + changed, u + need

        D, changed_at, done_at, t, n_changed, u = lax.fori_loop(
            0, ng - g0, step, (D, changed_at, done_at, t, jnp.int32(0), u)
        )
        return D, changed_at, done_at, t, n_changed, p + 1, u

    start = (D, changed_at, jnp.full(ng, -1, jnp.int32), jnp.int32(1),
             jnp.int32(1), jnp.int32(0), jnp.int32(0))
    D, _, _, _, _, p, u = lax.while_loop(
        lambda s: (s[4] > 0) & (s[5] < max_passes), one_pass, start
    )
    return D, p, u


@partial(jax.jit, static_argnames=("group", "chunk"))
def gauss_seidel_all_pairs_padded(nbr, w, W, near, n, group: int, chunk: int):
    """Distances ``(n_pad, n_pad)`` in sweep order (row ``i``: from the node at position
    ``i``; positions ``>= n`` are +inf), the passes each chunk needed and the group updates
    it computed (both ``(n_pad / chunk,)``).

    ``n_pad`` must be a multiple of ``chunk`` and ``chunk`` of ``group``; ``n`` (the real
    node count) is traced, so one compilation serves a whole size bucket.
    """
    n_pad = nbr.shape[0]
    G, S = group, chunk
    ng = n_pad // G
    dt = w.dtype
    node = jnp.arange(n_pad)
    max_passes = n_pad + 1  # a pass does at least a Jacobi sweep's work: never reached

    def one_chunk(c, carry):
        R, passes, updates = carry
        c0 = c * S
        src = c0 + jnp.arange(S)
        # rows before the chunk are exact already: D[v, s] = R[v, s] (symmetry)
        D = jnp.where(node[:, None] < c0, lax.dynamic_slice(R, (0, c0), (n_pad, S)), jnp.inf)
        D = D.at[src, jnp.arange(S)].set(jnp.where(src < n, 0, jnp.inf).astype(dt))
        D, p, u = _converge(D, nbr, w, W, near, c0 // G, jnp.zeros(ng, jnp.int32), G, max_passes)
        R = lax.dynamic_update_slice(R, D.T, (c0, 0))
        return R, passes.at[c].set(p), updates.at[c].set(u)

    R0 = jnp.full((n_pad, n_pad), jnp.inf, dt)
    zeros = jnp.zeros(n_pad // S, jnp.int32)
    return lax.fori_loop(0, n_pad // S, one_chunk, (R0, zeros, zeros))


@partial(jax.jit, static_argnames=("group", "chunk"))
def gauss_seidel_sources_padded(nbr, w, W, near, sources, group: int, chunk: int):
    """Node-major distances ``(n_pad, L_pad)`` in sweep order (``D[v, s]``: from the node at
    position ``sources[s]`` to the node at position ``v``; a source < 0 is padding, its column
    +inf), the passes each chunk needed and the group updates it computed (both
    ``(L_pad / chunk,)``).

    The same passes as the all-pairs kernel, over all groups and without symmetric seeding;
    only the groups holding a source start out changed, so the first pass skips the groups
    that no distance has reached yet. Each chunk's columns are written in place at their own
    offset: scattering them to other columns made XLA transpose the chunk into a second
    ``(n_pad, chunk)`` buffer (11 MB at 15 mm), so callers that want another column order
    permute afterwards, or, like Landmark MDS, do not need to. ``L_pad`` must be a multiple of
    ``chunk``.
    """
    n_pad = nbr.shape[0]
    G, S = group, chunk
    ng = n_pad // G
    dt = w.dtype
    max_passes = n_pad + 1  # a pass does at least a Jacobi sweep's work: never reached
    cols = jnp.arange(S)

    def one_chunk(c, carry):
        out, passes, updates = carry
        src = lax.dynamic_slice(sources, (c * S,), (S,))
        real = src >= 0
        at = jnp.where(real, src, n_pad)
        D = jnp.full((n_pad, S), jnp.inf, dt).at[at, cols].set(0, mode="drop")
        seeded = jnp.zeros(ng, jnp.int32).at[at // G].set(1, mode="drop") - 1
        D, p, u = _converge(D, nbr, w, W, near, 0, seeded, G, max_passes)
        out = lax.dynamic_update_slice(out, D, (0, c * S))
        return out, passes.at[c].set(p), updates.at[c].set(u)

    out0 = jnp.full((n_pad, sources.shape[0]), jnp.inf, dt)
    zeros = jnp.zeros(sources.shape[0] // S, jnp.int32)
    return lax.fori_loop(0, sources.shape[0] // S, one_chunk, (out0, zeros, zeros))


@jax.jit
def unpermute(R, pos):
    """``R`` in sweep order -> graph order: ``D[i, j] = R[pos[i], pos[j]]`` (rows, then columns:
    two plain takes, ~4x faster than one 2-D gather)."""
    return jnp.take(jnp.take(R, pos, axis=0), pos, axis=1)
