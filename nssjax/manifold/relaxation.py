"""Relaxation geodesics: iterated sparse (min,+) products, the straightforward solver that the
faster ones are tested against.

One sweep is the sparse min-plus product ``D <- min(D, A (min,+) D)`` with ``A`` the
fixed-width neighbour list; iterated from ``D = 0 at the sources, +inf elsewhere`` it reaches
the exact distances after as many sweeps as the longest shortest path has edges
(Bellman-Ford), and it stops when a batch of sweeps changes nothing. Distances are node-major:
``D[v, s]`` is the distance from source ``s`` to node ``v``, so gathering a neighbour ``u`` of
``v`` reads the contiguous row ``D[u]``. Voxel graphs (6/18/26 neighbours) are swept in the
parity-coloured order of ``_coloured.py`` (a coloured Gauss-Seidel: the 8 colour classes
updated in turn, each from the others' current values, which halves the sweeps for the same
work); other graphs (point clouds, radii beyond one voxel) by plain Jacobi sweeps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..buckets import round_up
from ..constraints import Integer, validate
from ._coloured import coloured_layout, relax_coloured
from ._padding import bucket_size, padded_lists, resolve_dtype
from .distances import Geodesics, GeodesicSolver, check_sources
from .neighbours import Graph

__all__ = ["Relaxation"]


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
        return round_up(n_sources, 8)
    for c in (256, 192, 128, 64):
        if n_sources % c == 0:
            return c
    return 256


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


@dataclass(frozen=True)
class Relaxation(GeodesicSolver):
    """Multi-source Bellman-Ford sweeps, ``check_every`` sweeps between convergence tests (all
    pairs; voxel graphs test after every coloured sweep), ``chunk`` sources at a time (None:
    ``_chunk_for``)."""

    check_every: int = 4
    chunk: int | None = None
    name = "relax"
    has_sources = True
    _constraints = {"check_every": Integer(1), "chunk": Integer(1, none=True)}

    def __post_init__(self):
        validate(self)

    def all_pairs(self, graph: Graph, dtype) -> Geodesics:
        dt = resolve_dtype(dtype)
        n_pad = bucket_size(graph.n, 64 if graph.n <= 1024 else 128)
        chunk = self.chunk or _chunk_for(n_pad)
        n_src = round_up(n_pad, chunk)
        sources = jnp.where(jnp.arange(n_src) < graph.n, jnp.arange(n_src), -1).astype(jnp.int32)
        D, sweeps, slots = _run_relax(graph, n_pad, dt, sources, chunk, self.check_every)
        sweeps = np.asarray(sweeps)
        D = D if n_src == n_pad else D[:, :n_pad]
        return Geodesics(D, None, None, graph.n, self.name, int(sweeps.max()), int(sweeps.sum()) * chunk * slots)

    def from_sources(self, graph: Graph, sources, dtype) -> Geodesics:
        dt = resolve_dtype(dtype)
        src = check_sources(graph, sources)
        n_pad = bucket_size(graph.n, 64 if graph.n <= 1024 else 128)
        chunk = self.chunk or _chunk_for(len(src))
        padded = np.full(round_up(len(src), chunk), -1, dtype=np.int32)
        padded[: len(src)] = src
        D, sweeps, slots = _run_relax(graph, n_pad, dt, jnp.asarray(padded), chunk, self.check_every)
        sweeps = np.asarray(sweeps)
        return Geodesics(D, None, None, graph.n, self.name, int(sweeps.max()), int(sweeps.sum()) * chunk * slots)
