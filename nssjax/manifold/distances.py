"""What a geodesic solver returns, and what the solvers share.

A solver (``GaussSeidel``, ``Relaxation``, ``FloydWarshall``, ``Reference``: one per module) is
a small frozen settings object with ``all_pairs(graph, dtype)`` and, where it can,
``from_sources(graph, sources, dtype)``; each returns :class:`Geodesics`: the padded distances
in the kernel's own point order with the map back to the graph's, and what the kernel did
(sweeps or passes, (min,+) pairs evaluated). Isomap embeds in the kernel's order and permutes
the ``(N, k)`` coordinates back, which is cheaper than permuting the distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ..errors import InvalidInputError
from .neighbours import Graph

__all__ = ["GeodesicSolver", "Geodesics", "check_sources", "dense_init"]


@dataclass(frozen=True, eq=False)
class Geodesics:
    """Padded geodesic distances (mm) and the kernel's counts.

    ``distances`` is ``(n_pad, n_pad)`` for all pairs, node-major ``(n_pad, L_pad)`` from
    sources (``distances[v, j]``: from source ``j`` to node ``v``); rows and columns past the
    real ones are +inf padding. Row ``pos[v]`` is graph point ``v`` (``pos`` None: graph order);
    column ``j`` of a from-sources result is from ``sources[col_src[j]]`` (None: the caller's
    order; padding columns last).
    """

    distances: Float[Array, "n_pad m"]
    pos: Int[Array, " n_pad"] | None
    col_src: Int[np.ndarray, " l_pad"] | None
    n: int
    method: str
    sweeps: int  # sweeps (relaxation), passes (Gauss-Seidel) or pivots (Floyd-Warshall)
    minplus_ops: int  # (min,+) pairs evaluated
    tile_products: int | None = None  # blocked Floyd-Warshall: row-panel tile products done

    @property
    def info(self) -> dict:
        """What the kernel did, as ``Embedding.info`` reports it."""
        out: dict[str, object] = {"method": self.method, "sweeps": self.sweeps, "minplus_ops": self.minplus_ops}
        if self.tile_products is not None:
            out["tile_products"] = self.tile_products
        return out


class GeodesicSolver:
    """Base of the geodesic solvers: settings only (frozen dataclasses), data to the methods."""

    name: str = "?"
    has_sources: bool = False  # from_sources works (landmark Isomap)

    def all_pairs(self, graph: Graph, dtype) -> Geodesics:
        raise NotImplementedError

    def from_sources(self, graph: Graph, sources: np.ndarray, dtype) -> Geodesics:
        raise InvalidInputError(
            f"{type(self).__name__} computes all pairs only; from sources (landmark Isomap) use GaussSeidel() or "
            "Relaxation()"
        )


def check_sources(graph: Graph, sources) -> np.ndarray:
    """``sources`` as a non-empty 1-D integer array of graph points."""
    src = np.asarray(sources)
    if src.ndim != 1 or src.size == 0 or not np.issubdtype(src.dtype, np.integer):
        raise InvalidInputError(f"sources must be a non-empty 1-D integer array, got {src!r}")
    if src.min() < 0 or src.max() >= graph.n:
        raise InvalidInputError(f"sources must lie in [0, {graph.n}), got {src.min()}..{src.max()}")
    return src


def dense_init(graph: Graph, n_pad: int, dt, order: np.ndarray | None = None) -> jax.Array:
    """``(n_pad, n_pad)`` edge lengths, 0 on the diagonal, +inf elsewhere (in ``order``)."""
    n = graph.n
    pos = np.arange(n) if order is None else np.argsort(order)
    D = np.full((n_pad, n_pad), np.inf, dtype=dt)
    rows = np.repeat(np.arange(n), graph.width)[graph.mask.ravel()]
    cols = graph.neighbours.ravel()[graph.mask.ravel()]
    D[pos[rows], pos[cols]] = graph.weights.ravel()[graph.mask.ravel()]
    D[np.arange(n_pad), np.arange(n_pad)] = 0
    return jnp.asarray(D, dtype=dt)
