"""Graph geodesic distances by min-plus algebra, jit compiled.

Vocabulary and shapes (``N`` graph points, ``n_pad >= N`` the bucketed size, ``S`` sources in
a chunk, ``L`` sources in all):
- distances inside the kernels are *node-major*: ``D[v, s]`` is the distance from source ``s``
  to node ``v``, so gathering a neighbour ``u`` of ``v`` reads the contiguous row ``D[u]``;
- *relaxation*: one sweep is the sparse min-plus product ``D <- min(D, A (min,+) D)`` with
  ``A`` the fixed-width neighbour list; iterated from ``D = 0 at the sources, +inf elsewhere``
  it reaches the exact distances after as many sweeps as the longest shortest path has edges
  (Bellman-Ford), and it stops when a batch of sweeps changes nothing. Voxel graphs (6/18/26
  neighbours) use the parity-coloured Gauss-Seidel variant of ``_coloured.py``: the 8 colour
  classes are updated in turn, each from the others' current values, which halves the sweeps
  for the same work; other graphs (point clouds, radii beyond one voxel) use plain Jacobi
  sweeps;
- *block Gauss-Seidel* (``_gauss_seidel.py``, the default): the same relaxation, but passes
  over groups of 16 nodes along a sweep order, each group updated from the current values of
  the others and closed exactly inside itself; symmetric seeding of later source chunks and
  skipping groups whose inputs did not change. 4-6 passes instead of 22-43 sweeps, and half
  the rows: 11-16x fewer (min,+) operations than ``relax`` on the demo bodies at 50-25 mm and
  3.5-7x faster (experiments/results/isomap_cpu.md, kernels table; it evaluates fewer pairs a
  second). ``relax`` stays as the straightforward reference. From landmarks
  (``from_sources``), the same passes without the symmetric seeding, sources sorted along
  the sweep order: 4-8 passes instead of 22-53 sweeps, 6-9x fewer (min,+) pairs and 2-6x
  faster than ``relax`` from 256 MaxMin landmarks at 50-20 mm;
- *blocked Floyd-Warshall*: tiles of ``T x T``; per pivot block, the diagonal tile is closed,
  its row and column panels updated, and every row panel whose column tile holds a finite
  entry gets the min-plus tile product (rows whose column tile is all +inf cannot change and
  are skipped). Points are put in reverse Cuthill-McKee order first, so that the adjacency is
  banded and many tiles stay +inf for long.

Public functions return ``(N, N)`` (all pairs) or ``(L, N)`` (from sources) arrays, symmetric
up to rounding, in the requested dtype (float32 by default; float64 needs JAX's x64 mode).
"""

from __future__ import annotations

from functools import partial
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..errors import InvalidInputError
from ._coloured import coloured_layout, relax_coloured
from ._gauss_seidel import (
    gauss_seidel_all_pairs_padded,
    gauss_seidel_sources_padded,
    group_tables,
    sweep_order,
    unpermute,
)
from ._padding import bucket_size, padded_lists, resolve_dtype, width_bucket
from .neighbours import Graph

__all__ = [
    "all_pairs",
    "from_sources",
    "reference_all_pairs",
    "relax_all_pairs",
    "floyd_warshall_all_pairs",
]

Method = Literal["auto", "gauss_seidel", "relax", "floyd_warshall", "reference"]

# -- relaxation ---------------------------------------------------------------------------------
def _sweep(D: jax.Array, nbr: jax.Array, w: jax.Array) -> jax.Array:
    """One sparse min-plus product ``min(D, A (min,+) D)``; D is node-major ``(n, S)``.

    One gather per neighbour slot (a contiguous row each) keeps XLA from materializing the
    ``(n, K, S)`` array that ``D[nbr]`` would be; measured 10x faster than that form.
    """
    acc = D
    for k in range(nbr.shape[1]):
        acc = jnp.minimum(acc, D[nbr[:, k]] + w[:, k, None])
    return acc


def _relax(D0: jax.Array, nbr: jax.Array, w: jax.Array, check_every: int):
    """Sweeps from ``D0`` to the fixed point; returns ``(D, sweeps)``."""
    n = nbr.shape[0]
    max_rounds = -(-n // check_every) + 1  # Bellman-Ford: at most n - 1 useful sweeps

    def body(state):
        D, _, rounds = state
        Dn = D
        for _ in range(check_every):
            Dn = _sweep(Dn, nbr, w)
        return Dn, jnp.any(Dn < D), rounds + 1

    D, _, rounds = lax.while_loop(
        lambda s: s[1] & (s[2] < max_rounds), body, (D0, jnp.bool_(True), jnp.int32(0))
    )
    return D, rounds * check_every


@partial(jax.jit, static_argnames=("chunk", "check_every"))
def _relax_sources(nbr, w, sources, chunk: int, check_every: int):
    """Node-major distances ``(n, L)`` from ``sources`` (L a multiple of chunk), sweeps per chunk.

    Sources are relaxed ``chunk`` at a time under ``lax.map`` so that a chunk's ``(n, chunk)``
    block stays in cache; a source index < 0 is padding (its column stays +inf).
    """
    n = nbr.shape[0]
    dtype = w.dtype
    cols = jnp.arange(chunk)

    def one(src):
        D0 = jnp.full((n, chunk), jnp.inf, dtype)
        D0 = D0.at[jnp.where(src >= 0, src, n), cols].set(0, mode="drop")
        return _relax(D0, nbr, w, check_every)

    out, sweeps = lax.map(one, sources.reshape(-1, chunk))
    return out.transpose(1, 0, 2).reshape(n, -1), sweeps


def _chunk_for(n_sources: int) -> int:
    """Sources per chunk: 128-256 measured fastest on 2 cores (the ``(n, chunk)`` block stays
    in cache, 3-4x faster than all at once); 32-64 lose to per-sweep overhead."""
    if n_sources <= 256:
        return -(-n_sources // 8) * 8
    for c in (256, 192, 128, 64):
        if n_sources % c == 0:
            return c
    return 256


def relax_all_pairs(
    graph: Graph, *, dtype=jnp.float32, check_every: int = 4, chunk: int | None = None
) -> tuple[jax.Array, dict]:
    """All-pairs distances ``(n_pad, n_pad)`` (padded; rows/cols >= N are +inf) and stats
    (``sweeps``: the most any chunk needed; ``minplus_ops``: (min,+) pairs evaluated)."""
    dt = resolve_dtype(dtype)
    n_pad = bucket_size(graph.n, 64 if graph.n <= 1024 else 128)
    chunk = chunk or _chunk_for(n_pad)
    n_src = -(-n_pad // chunk) * chunk
    sources = jnp.where(jnp.arange(n_src) < graph.n, jnp.arange(n_src), -1).astype(jnp.int32)
    D, sweeps, slots = _run_relax(graph, n_pad, dt, sources, chunk, check_every)
    sweeps = np.asarray(sweeps)
    stats = {"sweeps": int(sweeps.max()), "minplus_ops": int(sweeps.sum()) * chunk * slots}
    return (D if n_src == n_pad else D[:, :n_pad]), stats


def _run_relax(graph: Graph, n_pad: int, dt, sources, chunk: int, check_every: int):
    """Coloured Gauss-Seidel relaxation for voxel graphs, Jacobi otherwise; also returns the
    number of neighbour slots one sweep evaluates per source (for op counts)."""
    layout = coloured_layout(graph)
    if layout is None:
        nbr, w = padded_lists(graph, n_pad, dt)
        D, sweeps = _relax_sources(nbr, w, sources, chunk, check_every)
        return D, sweeps, nbr.shape[1] * n_pad
    keys, widths, nbr_all, w_all = layout.device_tables(dt)
    pos = np.full(n_pad, layout.M - 1, dtype=np.int32)
    pos[: graph.n] = layout.pos
    # one sweep per convergence test: the 8 unrolled phases already make a large body
    D, sweeps = relax_coloured(
        nbr_all, w_all, jnp.asarray(pos), sources, keys, widths, chunk, 1, layout.M
    )
    slots = sum(widths) * layout.M
    return D, sweeps, slots


# -- block Gauss-Seidel ----------------------------------------------------------------------
def _gauss_seidel_sweep_order(graph: Graph, dtype, group: int = 16, chunk: int | None = None):
    """``(R, pos, stats)``: the padded distances in sweep order, ``D[i, j] = R[pos[i], pos[j]]``
    (``pos`` ``(n_pad,)``, the identity on padding, so ``R``'s first N rows are the real ones)."""
    dt = resolve_dtype(dtype)
    # sources a chunk, measured on the demo bodies (experiments/results/isomap_cpu.md, 2 cores):
    # 64 is ~1.5x faster than 128 at 1,136 points, 128 ~1.3x faster than 64 at 2,824 and up
    # (per-step overhead against the (n_pad, chunk) block's cache footprint); 256 and groups of
    # 32 make XLA fuse the gathers differently, 3-8x slower a step
    chunk = chunk or (64 if graph.n <= 2048 else 128)
    if chunk % group:
        raise InvalidInputError(f"chunk ({chunk}) must be a multiple of group ({group})")
    n_pad = bucket_size(graph.n, chunk)
    tables, pos, k_pad = _gauss_seidel_tables(graph, n_pad, group, dt)
    R, passes, updates = gauss_seidel_all_pairs_padded(*tables, jnp.int32(graph.n), group, chunk)
    stats = _gauss_seidel_stats(passes, updates, n_pad, group, chunk, k_pad)
    return R, jnp.asarray(pos), stats


def _gauss_seidel_tables(graph: Graph, n_pad: int, group: int, dt):
    """Device tables in sweep order, ``pos`` ``(n_pad,)`` (graph point -> position, the
    identity on padding) and the padded neighbour-list width."""
    k_pad = width_bucket(graph.neighbours.shape[1])
    order = sweep_order(graph)
    tables = group_tables(graph, order, n_pad, group, k_pad, dt)
    pos = np.arange(n_pad, dtype=np.int32)
    pos[order] = np.arange(graph.n, dtype=np.int32)
    return tables, pos, k_pad


def _gauss_seidel_stats(passes, updates, n_pad: int, group: int, chunk: int, k_pad: int) -> dict:
    """``sweeps`` (the most passes any chunk needed) and ``minplus_ops``; raises if a chunk
    hit the pass cap (``n_pad + 1``: a pass does at least a Jacobi sweep's work, so this
    cannot happen short of a bug)."""
    passes = int(np.asarray(passes).max())
    if passes > n_pad:
        raise RuntimeError(f"block Gauss-Seidel stopped at its pass cap ({passes}) unconverged")
    ops = int(np.asarray(updates).sum()) * group * chunk * (k_pad + group)
    return {"sweeps": passes, "minplus_ops": ops}


# -- blocked Floyd-Warshall ---------------------------------------------------------------------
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


def _dense_init(graph: Graph, n_pad: int, dt, order: np.ndarray | None = None) -> jax.Array:
    """``(n_pad, n_pad)`` edge lengths, 0 on the diagonal, +inf elsewhere (in ``order``)."""
    n = graph.n
    pos = np.arange(n) if order is None else np.argsort(order)
    D = np.full((n_pad, n_pad), np.inf, dtype=dt)
    rows = np.repeat(np.arange(n), graph.width)[graph.mask.ravel()]
    cols = graph.neighbours.ravel()[graph.mask.ravel()]
    D[pos[rows], pos[cols]] = graph.weights.ravel()[graph.mask.ravel()]
    D[np.arange(n_pad), np.arange(n_pad)] = 0
    return jnp.asarray(D, dtype=dt)


def floyd_warshall_all_pairs(
    graph: Graph, *, dtype=jnp.float32, tile: int = 64
) -> tuple[jax.Array, int]:
    """All pairs ``(n_pad, n_pad)`` by blocked Floyd-Warshall on RCM-ordered points.

    Returns the padded distances in the graph's own point order and the number of row-panel
    tile products computed (out of ``(n_pad / tile)**2`` without skipping).
    """
    dt = resolve_dtype(dtype)
    n_pad = bucket_size(graph.n, tile)
    order = np.asarray(reverse_cuthill_mckee(graph.to_scipy(), symmetric_mode=True))
    D, done = _fw_blocked(_dense_init(graph, n_pad, dt, order), tile)
    full = np.concatenate([order, np.arange(graph.n, n_pad)])
    pos = jnp.asarray(np.argsort(full))
    return D[pos][:, pos], int(done)


# -- reference ----------------------------------------------------------------------------------
@jax.jit
def _fw_reference(D):
    return _fw_dense(D)


def reference_all_pairs(graph: Graph, *, dtype=jnp.float64) -> jax.Array:
    """Straightforward Floyd-Warshall, ``O(N^3)``: the ground truth for the fast kernels."""
    dt = resolve_dtype(dtype)
    return _fw_reference(_dense_init(graph, graph.n, dt))


# -- public -------------------------------------------------------------------------------------
def _padded_all_pairs(graph: Graph, method: Method, dtype) -> tuple[jax.Array, dict]:
    """Padded all-pairs distances in graph order and what the kernel did."""
    D, pos, info = _padded_all_pairs_any_order(graph, method, dtype)
    return (D if pos is None else unpermute(D, pos)), info


def _padded_all_pairs_any_order(graph: Graph, method: Method, dtype):
    """``(D, pos, info)``: padded distances in the kernel's own point order, where ``pos`` maps
    graph points to rows (``None``: graph order). Isomap embeds in that order and permutes the
    ``(N, k)`` coordinates back, which is cheaper than permuting ``D``."""
    if method == "auto":
        method = "gauss_seidel"
    if method == "gauss_seidel":
        R, pos, stats = _gauss_seidel_sweep_order(graph, dtype)
        return R, pos, {"method": "gauss_seidel", **stats}
    D, info = _padded_all_pairs_graph_order(graph, method, dtype)
    return D, None, info


def _padded_all_pairs_graph_order(graph: Graph, method: Method, dtype) -> tuple[jax.Array, dict]:
    if method == "relax":
        D, stats = relax_all_pairs(graph, dtype=dtype)
        return D, {"method": "relax", **stats}
    if method == "floyd_warshall":
        D, done = floyd_warshall_all_pairs(graph, dtype=dtype)
        return D, {"method": "floyd_warshall", "tile_products": done}
    if method == "reference":
        D = reference_all_pairs(graph, dtype=dtype)
        return D, {"method": "reference"}
    raise InvalidInputError(
        "method must be 'auto', 'gauss_seidel', 'relax', 'floyd_warshall' or 'reference', "
        f"got {method!r}"
    )


def all_pairs(graph: Graph, *, method: Method = "auto", dtype=jnp.float32) -> jax.Array:
    """Exact graph distances ``(N, N)`` in mm between all points of ``graph``.

    Args:
        graph: a connected :class:`~nssjax.manifold.Graph`.
        method: ``"gauss_seidel"`` (block Gauss-Seidel passes over ordered node groups, the
            default of ``"auto"``), ``"relax"`` (iterated sparse min-plus sweeps: the
            straightforward reference), ``"floyd_warshall"`` (blocked, tile skipping),
            ``"reference"`` (plain O(N^3) Floyd-Warshall) or ``"auto"``.
        dtype: float32 (default) or float64.
    """
    D, _ = _padded_all_pairs(graph, method, dtype)
    return D[: graph.n, : graph.n]


def _check_sources(graph: Graph, sources) -> np.ndarray:
    src = np.asarray(sources)
    if src.ndim != 1 or src.size == 0 or not np.issubdtype(src.dtype, np.integer):
        raise InvalidInputError(f"sources must be a non-empty 1-D integer array, got {src!r}")
    if src.min() < 0 or src.max() >= graph.n:
        raise InvalidInputError(f"sources must lie in [0, {graph.n}), got {src.min()}..{src.max()}")
    return src


SourceMethod = Literal["auto", "gauss_seidel", "relax"]


def padded_from_sources(
    graph: Graph, sources, *, method: SourceMethod = "auto", dtype=jnp.float32
) -> tuple[jax.Array, dict]:
    """Node-major distances ``(n_pad, L_pad)`` from ``sources`` in graph order (padding:
    +inf) and stats (``method``; ``sweeps``: the most sweeps or passes any chunk needed;
    ``minplus_ops``: (min,+) pairs evaluated)."""
    D, pos, col_src, stats = _padded_from_sources_any_order(graph, sources, method, dtype)
    if pos is None:
        return D, stats
    # column j holds source col_src[j] (padding last): back to the caller's order
    cols = np.argsort(np.asarray(col_src), kind="stable").astype(np.int32)
    return _take_rows_cols(D, pos, jnp.asarray(cols)), stats


def _padded_from_sources_any_order(graph: Graph, sources, method: SourceMethod, dtype):
    """``(D, pos, col_src, stats)``: node-major distances whose row ``pos[v]`` is graph point
    ``v`` (``pos`` ``None``: graph order) and whose column ``j`` is from ``sources[col_src[j]]``
    (``(L_pad,)``, padding columns last; ``None``: the caller's order)."""
    dt = resolve_dtype(dtype)
    src = _check_sources(graph, sources)
    if method == "auto":
        method = "gauss_seidel"
    if method == "gauss_seidel":
        group = 16
        # sources a chunk: up to 128 at once (the all-pairs kernel's chunk; 256 makes XLA fuse
        # the gathers differently, several times slower a step), in multiples of the group
        chunk = min(128, -(-len(src) // group) * group)
        n_pad = bucket_size(graph.n, 64 if graph.n <= 1024 else 128)
        tables, pos, k_pad = _gauss_seidel_tables(graph, n_pad, group, dt)
        # sources in sweep order, so a chunk's sources lie close together and more groups
        # are skipped (demo bodies, 256 MaxMin landmarks: 10-25% fewer (min,+) pairs); the
        # columns stay in that order (col_src says which source each one is)
        at = pos[src]
        l_pad = -(-len(src) // chunk) * chunk
        col_src = np.arange(l_pad, dtype=np.int32)
        col_src[: len(src)] = np.argsort(at, kind="stable")
        padded = np.full(l_pad, -1, dtype=np.int32)
        padded[: len(src)] = at[col_src[: len(src)]]
        D, passes, updates = gauss_seidel_sources_padded(*tables, jnp.asarray(padded), group, chunk)
        stats = _gauss_seidel_stats(passes, updates, n_pad, group, chunk, k_pad)
        return D, jnp.asarray(pos), col_src, {"method": "gauss_seidel", **stats}
    if method != "relax":
        raise InvalidInputError(f"method must be 'auto', 'gauss_seidel' or 'relax', got {method!r}")
    n_pad = bucket_size(graph.n, 64 if graph.n <= 1024 else 128)
    chunk = _chunk_for(len(src))
    padded = np.full(-(-len(src) // chunk) * chunk, -1, dtype=np.int32)
    padded[: len(src)] = src
    D, sweeps, slots = _run_relax(graph, n_pad, dt, jnp.asarray(padded), chunk, 4)
    sweeps = np.asarray(sweeps)
    ops = int(sweeps.sum()) * chunk * slots
    return D, None, None, {"method": "relax", "sweeps": int(sweeps.max()), "minplus_ops": ops}


@jax.jit
def _take_rows_cols(D, pos, cols):
    return jnp.take(jnp.take(D, pos, axis=0), cols, axis=1)


def from_sources(
    graph: Graph, sources, *, method: SourceMethod = "auto", dtype=jnp.float32
) -> jax.Array:
    """Exact graph distances ``(L, N)`` in mm from each of ``sources`` to every point.

    All sources of a chunk are relaxed together: ``"gauss_seidel"`` (the default of
    ``"auto"``) by the block Gauss-Seidel passes of ``_gauss_seidel.py`` (no symmetric
    seeding), ``"relax"`` by vectorized multi-source Bellman-Ford sweeps (the reference).
    """
    D, _ = padded_from_sources(graph, sources, method=method, dtype=dtype)
    L = len(np.asarray(sources))
    return D[: graph.n, :L].T
