"""Graph geodesic distances by min-plus algebra, jit compiled: the solvers and the functions
that run them.

One solver per module, each a small frozen settings object (the optimistix way):
:class:`~nssjax.manifold.gauss_seidel.GaussSeidel` (block Gauss-Seidel passes, the default),
:class:`~nssjax.manifold.relaxation.Relaxation` (iterated sparse min-plus sweeps; coloured
Gauss-Seidel on voxel graphs, Jacobi otherwise: the straightforward reference),
:class:`~nssjax.manifold.floyd_warshall.FloydWarshall` (blocked, tile skipping) and
:class:`~nssjax.manifold.reference.Reference` (plain O(N^3) Floyd-Warshall). Each returns a
:class:`~nssjax.manifold.distances.Geodesics` record with its sweep and (min,+) counts.
Wherever a solver is asked for, its name (``"gauss_seidel"``, ``"relax"``,
``"floyd_warshall"``, ``"reference"``, or ``"auto"``: Gauss-Seidel) is accepted too.

Public functions return ``(N, N)`` (all pairs) or ``(L, N)`` (from sources) arrays, symmetric
up to rounding, in the requested dtype (float32 by default; float64 needs JAX's x64 mode).
"""

from __future__ import annotations

from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InvalidInputError
from ._gauss_seidel import unpermute
from .distances import Geodesics, GeodesicSolver
from .floyd_warshall import FloydWarshall
from .gauss_seidel import GaussSeidel
from .neighbours import Graph
from .reference import Reference
from .relaxation import Relaxation

__all__ = [
    "FloydWarshall",
    "GaussSeidel",
    "GeodesicSolver",
    "Geodesics",
    "Reference",
    "Relaxation",
    "all_pairs",
    "floyd_warshall_all_pairs",
    "from_sources",
    "padded_from_sources",
    "reference_all_pairs",
    "relax_all_pairs",
    "solver",
]

Method = Literal["auto", "gauss_seidel", "relax", "floyd_warshall", "reference"]
SourceMethod = Literal["auto", "gauss_seidel", "relax"]

_BY_NAME: dict[str, type[GeodesicSolver]] = {
    "gauss_seidel": GaussSeidel,
    "relax": Relaxation,
    "floyd_warshall": FloydWarshall,
    "reference": Reference,
}


def solver(method: GeodesicSolver | str = "auto", *, sources: bool = False) -> GeodesicSolver:
    """The solver a name stands for (``"auto"``: :class:`GaussSeidel`), or ``method`` itself;
    ``sources=True`` for a solver that must also run from sources (landmark Isomap)."""
    if isinstance(method, GeodesicSolver):
        if sources and not method.has_sources:
            raise InvalidInputError(
                f"{type(method).__name__} computes all pairs only; from sources (landmark Isomap) use "
                "GaussSeidel() or Relaxation()"
            )
        return method
    names = ("auto", "gauss_seidel", "relax") if sources else ("auto", *_BY_NAME)
    if not isinstance(method, str) or method not in names:
        raise InvalidInputError(
            f"method must be {', '.join(repr(n) for n in names[:-1])} or {names[-1]!r} (or a solver object such "
            f"as nssjax.manifold.GaussSeidel()), got {method!r}"
        )
    return GaussSeidel() if method == "auto" else _BY_NAME[method]()


def graph_order(g: Geodesics) -> jax.Array:
    """All-pairs distances padded ``(n_pad, n_pad)`` in the graph's point order."""
    return g.distances if g.pos is None else unpermute(g.distances, g.pos)


def _padded_all_pairs(graph: Graph, method, dtype) -> tuple[jax.Array, dict]:
    """Padded all-pairs distances in graph order and what the kernel did."""
    g = solver(method).all_pairs(graph, dtype)
    return graph_order(g), g.info


def all_pairs(graph: Graph, *, method: GeodesicSolver | Method = "auto", dtype=jnp.float32) -> jax.Array:
    """Exact graph distances ``(N, N)`` in mm between all points of ``graph``.

    Args:
        graph: a connected :class:`~nssjax.manifold.Graph`.
        method: a solver (``GaussSeidel()``, ``Relaxation()``, ``FloydWarshall()``,
            ``Reference()``) or its name; ``"auto"`` is ``GaussSeidel()``.
        dtype: float32 (default) or float64.
    """
    D, _ = _padded_all_pairs(graph, method, dtype)
    return D[: graph.n, : graph.n]


def relax_all_pairs(
    graph: Graph, *, dtype=jnp.float32, check_every: int = 4, chunk: int | None = None
) -> tuple[jax.Array, dict]:
    """All-pairs distances ``(n_pad, n_pad)`` by :class:`Relaxation` (padded; rows/cols >= N are
    +inf) and stats (``sweeps``: the most any chunk needed; ``minplus_ops``: (min,+) pairs)."""
    g = Relaxation(check_every=check_every, chunk=chunk).all_pairs(graph, dtype)
    return g.distances, {"sweeps": g.sweeps, "minplus_ops": g.minplus_ops}


def floyd_warshall_all_pairs(graph: Graph, *, dtype=jnp.float32, tile: int = 64) -> tuple[jax.Array, int]:
    """All pairs ``(n_pad, n_pad)`` by :class:`FloydWarshall`, in the graph's own point order,
    and the number of row-panel tile products computed (out of ``(n_pad / tile)**2`` without
    skipping)."""
    g = FloydWarshall(tile=tile).all_pairs(graph, dtype)
    return graph_order(g), int(g.tile_products)


def reference_all_pairs(graph: Graph, *, dtype=jnp.float64) -> jax.Array:
    """Straightforward Floyd-Warshall, ``O(N^3)``: the ground truth for the fast kernels."""
    return Reference().all_pairs(graph, dtype).distances


def padded_from_sources(
    graph: Graph, sources, *, method: GeodesicSolver | SourceMethod = "auto", dtype=jnp.float32
) -> tuple[jax.Array, dict]:
    """Node-major distances ``(n_pad, L_pad)`` from ``sources`` in graph order (padding:
    +inf) and stats (``method``; ``sweeps``: the most sweeps or passes any chunk needed;
    ``minplus_ops``: (min,+) pairs evaluated)."""
    g = solver(method, sources=True).from_sources(graph, sources, dtype)
    if g.pos is None:
        return g.distances, g.info
    # column j holds source col_src[j] (padding last): back to the caller's order
    cols = np.argsort(np.asarray(g.col_src), kind="stable").astype(np.int32)
    return _take_rows_cols(g.distances, g.pos, jnp.asarray(cols)), g.info


@jax.jit
def _take_rows_cols(D, pos, cols):
    return jnp.take(jnp.take(D, pos, axis=0), cols, axis=1)


def from_sources(
    graph: Graph, sources, *, method: GeodesicSolver | SourceMethod = "auto", dtype=jnp.float32
) -> jax.Array:
    """Exact graph distances ``(L, N)`` in mm from each of ``sources`` to every point, all
    sources of a chunk relaxed together (:class:`GaussSeidel` by default, without the symmetric
    seeding; :class:`Relaxation`: vectorized multi-source Bellman-Ford sweeps, the reference)."""
    D, _ = padded_from_sources(graph, sources, method=method, dtype=dtype)
    L = len(np.asarray(sources))
    return D[: graph.n, :L].T
