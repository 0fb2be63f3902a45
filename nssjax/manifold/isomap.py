"""Isomap [Tenenbaum2000] of a voxel volume or point cloud: graph -> geodesics -> MDS.

``isomap(volume_or_points, ...)`` -> :class:`Embedding`. Exact mode computes all-pairs graph
geodesics and classical MDS; landmark mode [deSilva2004] computes geodesics from ``L`` MaxMin
landmarks only and places every point by Landmark MDS, ``O(L N)`` memory instead of
``O(N^2)``. ``landmarks="auto"`` is exact up to :data:`AUTO_EXACT_MAX_N` (2048) points and 256
landmarks above (the threshold comes from experiments/results/isomap_cpu.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float, Int

from ..errors import EmptyVolumeError, InvalidInputError
from ..frozenmap import FrozenMap, pickles_read_only
from ..types import Volume, frozen
from ._padding import resolve_dtype
from .distances import GeodesicSolver
from .geodesic import Method, solver
from .landmarks import maxmin_landmarks
from .mds import classical_mds, landmark_mds, residual_variance
from .neighbours import Graph, Neighbours, neighbour_graph

__all__ = ["isomap", "Embedding", "AUTO_EXACT_MAX_N", "AUTO_LANDMARKS"]

# Exact all-pairs Isomap up to this many points, 256 landmarks above. Measured on the demo
# body (experiments/results/isomap_cpu.md, 2 shared cores), both with block Gauss-Seidel
# geodesics: exact takes 0.03 s at 639 points and 0.07 s at 1,136, within 1.6x of 256
# landmarks (0.02 and 0.04 s) and exact, but 0.33 s at 2,824, 1.4 s at 4,999 and 5.4 s at
# 9,649 (N^2 memory: 0.4 GB at 5k, 0.9 GB at 9.6k), 4-19x the 256-landmark time, while the
# landmark embedding stays within 0.2-0.4% (Procrustes) of the exact one. So: exact through
# the paper's 50 mm and 40 mm volumes, landmarks from ~35 mm voxels on.
AUTO_EXACT_MAX_N = 2048
AUTO_LANDMARKS = 256


@pickles_read_only
@dataclass(frozen=True, eq=False)
class Embedding:
    """An Isomap embedding: intrinsic coordinates of the points of the kept component.

    Attributes:
        coords: ``(M, k)`` intrinsic coordinates (mm scale), centred, axes by variance.
        points: ``(M, 3)`` positions (mm) of the embedded points.
        point_indices: ``(M,)`` index of each embedded point among the input points (a
            volume's :meth:`~nssjax.Volume.indices` order, or the rows of a point array).
        mask: ``(n_input,)`` True for the input points that were embedded.
        eigenvalues: ``(k,)`` squared norms of the axes (exact: top eigenvalues of B).
        residual_variance: ``1 - r^2`` of geodesic vs embedding distances.
        method: ``"exact"`` or ``"landmark"``.
        landmark_indices: ``(L,)`` indices into the embedded points, or None (exact).
        dropped: sizes of the connected components that were not embedded.
        timings: seconds per stage (``graph``, ``landmarks``, ``geodesics``, ``mds``,
            ``residual``, ``total``); the first call of a new size includes compilation.
        info: what the kernels did (geodesic method, sweeps, LOBPCG iterations, dtype).
    """

    coords: Float[np.ndarray, "M k"]
    points: Float[np.ndarray, "M 3"]
    point_indices: Int[np.ndarray, " M"]
    mask: Bool[np.ndarray, " n_input"]
    eigenvalues: Float[np.ndarray, " k"]
    residual_variance: float
    method: str
    landmark_indices: Int[np.ndarray, " L"] | None
    dropped: tuple[int, ...]
    timings: FrozenMap
    info: FrozenMap

    @property
    def n_points(self) -> int:
        return self.coords.shape[0]

    @property
    def n_components(self) -> int:
        return self.coords.shape[1]

    def __repr__(self) -> str:
        return (
            f"Embedding(method={self.method}, n_points={self.n_points}, "
            f"n_components={self.n_components}, residual_variance={self.residual_variance:.4g}, "
            f"dropped={list(self.dropped)}, total={self.timings.get('total', 0):.3f}s)"
        )


@jax.jit
def _take_rows(Y, pos):
    return jnp.take(Y, pos, axis=0)


def _check_input(data) -> Volume | np.ndarray:
    if isinstance(data, Volume):
        return data
    if isinstance(data, Graph):
        return data
    try:
        pts = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"isomap needs an nssjax.Volume or an (N, 3) point array, got {type(data).__name__}"
        ) from exc
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidInputError(f"points must have shape (N, 3), got {pts.shape}")
    return pts


def _n_landmarks(landmarks, n: int) -> int | None:
    if landmarks is None:
        return None
    if isinstance(landmarks, str):
        if landmarks != "auto":
            raise InvalidInputError(f"landmarks must be None, an int or 'auto', got {landmarks!r}")
        return None if n <= AUTO_EXACT_MAX_N else AUTO_LANDMARKS
    if isinstance(landmarks, bool) or not isinstance(landmarks, int | np.integer):
        raise InvalidInputError(f"landmarks must be None, an int or 'auto', got {landmarks!r}")
    return int(landmarks)


def isomap(
    data,
    *,
    n_components: int = 3,
    neighbours: int | float | Neighbours | None = None,
    landmarks: int | Literal["auto"] | None = None,
    geodesics: GeodesicSolver | Method = "auto",
    dtype=jnp.float32,
) -> Embedding:
    """Isomap embedding of a Volume's occupied voxels or of an ``(N, 3)`` point cloud (mm).

    Args:
        data: an :class:`nssjax.Volume`, an ``(N, 3)`` array, or a prebuilt
            :class:`~nssjax.manifold.Graph`.
        n_components: dimension of the intrinsic space (the paper: 3).
        neighbours: the neighbourhood rule (:class:`~nssjax.manifold.Neighbours`; an int is
            the grid connectivity for a volume, default 26, and k for points, default 10; a
            float is an epsilon radius in mm). Disconnected graphs keep the largest component
            unless ``Neighbours(components="raise")``.
        landmarks: None (exact all-pairs), a number of MaxMin landmarks, or ``"auto"``.
        geodesics: the geodesic solver (``nssjax.manifold.GaussSeidel()``, ``Relaxation()``,
            ``FloydWarshall()``, ``Reference()``) or its name; ``"auto"``: ``GaussSeidel()``. Landmark mode
            needs one that runs from sources (Gauss-Seidel or relaxation).
        dtype: float32 (default) or float64 (needs JAX's x64 mode).

    Example:
        >>> emb = nssjax.isomap(volume, landmarks="auto")  # doctest: +SKIP
        >>> emb.coords.shape  # doctest: +SKIP
        (678, 3)
    """
    t0 = time.perf_counter()
    dt = resolve_dtype(dtype)
    if isinstance(n_components, bool) or not isinstance(n_components, int | np.integer):
        raise InvalidInputError(f"n_components must be a positive integer, got {n_components!r}")
    k = int(n_components)
    if k < 1:
        raise InvalidInputError(f"n_components must be a positive integer, got {n_components}")
    data = _check_input(data)
    graph = data if isinstance(data, Graph) else neighbour_graph(data, neighbours)
    n = graph.n
    if n <= k:
        raise EmptyVolumeError(
            f"the embedded component has {n} point(s); a {k}-D embedding needs at least {k + 1}"
        )
    n_lm = _n_landmarks(landmarks, n)
    timings: dict[str, float] = {"graph": time.perf_counter() - t0}
    info: dict[str, object] = {"dtype": str(dt), "n_graph_edges": graph.n_edges}

    if n_lm is None:
        Y, eig, rv, lm_idx = _exact(graph, k, solver(geodesics), dt, timings, info)
        method_name = "exact"
    else:
        if n_lm <= k:
            raise InvalidInputError(
                f"landmarks must exceed n_components ({k}) for a {k}-D embedding, got {n_lm}"
            )
        Y, eig, rv, lm_idx = _landmark(graph, k, n_lm, solver(geodesics, sources=True), dt, timings, info)
        method_name = "landmark"
    coords = np.asarray(Y)[:n]
    if not np.all(np.isfinite(coords)):
        raise InvalidInputError(
            "the embedding is not finite (degenerate input: coincident points or a graph "
            "with zero-length edges?)"
        )
    mask = np.zeros(graph.n_input, dtype=bool)
    mask[graph.point_indices] = True
    timings["total"] = time.perf_counter() - t0
    return Embedding(
        coords=frozen(coords),
        points=frozen(graph.points),
        point_indices=frozen(graph.point_indices),
        mask=frozen(mask),
        eigenvalues=frozen(eig),
        residual_variance=rv,
        method=method_name,
        landmark_indices=None if lm_idx is None else frozen(lm_idx),
        dropped=graph.dropped,
        timings=FrozenMap(timings),
        info=FrozenMap(info),
    )


def _exact(graph: Graph, k: int, geo_solver, dt, timings: dict, info: dict):
    """Classical MDS of all-pairs geodesics: ``(Y padded, eigenvalues, residual variance, None)``."""
    n = graph.n
    t = time.perf_counter()
    geo = geo_solver.all_pairs(graph, dt)  # rows in the kernel's order: row pos[point]
    D, pos = jax.block_until_ready(geo.distances), geo.pos
    timings["geodesics"] = time.perf_counter() - t
    info.update(geo.info)
    valid = jnp.arange(D.shape[0]) < n
    t = time.perf_counter()
    Yk, lam, iters = classical_mds(D, k, valid=valid)  # rows in the kernel's order
    Y = jax.block_until_ready(Yk if pos is None else _take_rows(Yk, pos))  # graph order
    timings["mds"] = time.perf_counter() - t
    info["mds_iterations"] = int(iters)
    t = time.perf_counter()
    rv = float(residual_variance(D, Yk, Yk, valid, valid))
    timings["residual"] = time.perf_counter() - t
    return Y, np.asarray(lam), rv, None


def _landmark(graph: Graph, k: int, n_lm: int, geo_solver, dt, timings: dict, info: dict):
    """Landmark MDS from ``n_lm`` MaxMin landmarks: ``(Y padded, eigenvalues, residual variance,
    landmark indices)``. Rows in the kernel's sweep order (row pos[point]), coordinates permuted
    back after; columns in the kernel's order too (Landmark MDS does not care which is which)."""
    n = graph.n
    t = time.perf_counter()
    lm_idx = maxmin_landmarks(graph.points, n_lm)
    timings["landmarks"] = time.perf_counter() - t
    t = time.perf_counter()
    geo = geo_solver.from_sources(graph, lm_idx, dt)
    DLn, pos = geo.distances, geo.pos
    DLn = jax.block_until_ready(DLn if DLn.shape[1] == n_lm else DLn[:, :n_lm])
    col_src = np.arange(n_lm) if geo.col_src is None else np.asarray(geo.col_src)[:n_lm]
    timings["geodesics"] = time.perf_counter() - t
    info.update({**geo.info, "method": f"{geo.method}_landmarks", "n_landmarks": n_lm})
    valid = jnp.arange(DLn.shape[0]) < n
    lm_cols = lm_idx[col_src]  # the landmark of each column
    lm_rows = jnp.asarray(lm_cols if pos is None else np.asarray(pos)[lm_cols], jnp.int32)
    t = time.perf_counter()
    Yk, lam = landmark_mds(DLn, lm_rows, k, valid=valid, rank=col_src)
    Y = jax.block_until_ready(Yk if pos is None else _take_rows(Yk, pos))  # graph order
    timings["mds"] = time.perf_counter() - t
    t = time.perf_counter()
    rv = float(residual_variance(DLn, Yk, Yk[lm_rows], valid))
    timings["residual"] = time.perf_counter() - t
    return Y, np.asarray(lam), rv, lm_idx
