"""Neighbourhood graphs as fixed-width neighbour lists.

Vocabulary and shapes:
- a *graph* on ``N`` points is stored as fixed-width lists: ``neighbours`` ``(N, K)`` int32 (row
  ``i`` lists the neighbours of point ``i``; padded slots hold ``i`` itself), ``weights``
  ``(N, K)`` edge lengths in mm (0 in padded slots) and ``mask`` ``(N, K)`` bool (True for real
  edges). The graph is undirected: ``j`` is in row ``i`` exactly when ``i`` is in row ``j``.
- ``point_indices`` ``(N,)`` maps graph points back to the caller's points (a volume's
  :meth:`~nssjax.Volume.indices` order, or the rows of a point array) after components were
  dropped.

Voxel graphs use the grid (6/18/26 face/edge/corner neighbours, or every voxel within an
epsilon radius in mm; the paper's radius sqrt(3) x voxel size admits exactly the 26); point
clouds use k nearest neighbours (symmetrised: an edge in either direction is kept, as
scikit-learn's Isomap does) or an epsilon radius.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from jaxtyping import Bool, Float, Int
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import DisconnectedVolumeError, EmptyVolumeError, InvalidInputError
from ..types import Volume, as_points, frozen

__all__ = [
    "Graph",
    "Neighbours",
    "volume_graph",
    "point_graph",
    "neighbour_graph",
    "grid_offsets",
]

Components = Literal["largest", "raise"]


@dataclass(frozen=True, eq=False)
class Graph:
    """An undirected neighbourhood graph as fixed-width neighbour lists (see module docstring).

    Attributes:
        points: ``(N, 3)`` positions in mm of the graph's points.
        neighbours: ``(N, K)`` neighbour indices; padded slots hold the row's own index.
        weights: ``(N, K)`` edge lengths in mm; 0 where ``mask`` is False.
        mask: ``(N, K)`` True for real edges.
        point_indices: ``(N,)`` index of each graph point among the caller's points.
        n_input: number of the caller's points (before components were dropped).
        dropped: sizes of the connected components that were dropped, largest first.
        grid_indices: ``(N, 3)`` voxel indices of the points for voxel graphs, else None
            (the geodesic kernels use their parity to order updates).
        radius_mm: the neighbourhood's radius, the scale later stages work at (a voxel
            graph's: sqrt(1), sqrt(2) or sqrt(3) x the largest voxel edge for 6, 18 or 26
            neighbours, or epsilon; a kNN graph's: None, see ``neighbourhood_mm``).
    """

    points: Float[np.ndarray, "N 3"]
    neighbours: Int[np.ndarray, "N K"]
    weights: Float[np.ndarray, "N K"]
    mask: Bool[np.ndarray, "N K"]
    point_indices: Int[np.ndarray, " N"]
    n_input: int
    dropped: tuple[int, ...] = ()
    grid_indices: Int[np.ndarray, "N 3"] | None = None
    radius_mm: float | None = None

    def __post_init__(self):
        n, k = self.neighbours.shape
        if self.points.shape != (n, 3) or self.weights.shape != (n, k) or self.mask.shape != (n, k):
            raise InvalidInputError("Graph arrays must describe the same N points and K slots")
        if self.grid_indices is not None and np.shape(self.grid_indices) != (n, 3):
            raise InvalidInputError("Graph.grid_indices must be (N, 3)")
        for name in ("points", "neighbours", "weights", "mask", "point_indices", "grid_indices"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, frozen(getattr(self, name)))

    @property
    def n(self) -> int:
        return self.neighbours.shape[0]

    @property
    def width(self) -> int:
        return self.neighbours.shape[1]

    @property
    def neighbourhood_mm(self) -> float:
        """The neighbourhood radius (mm): ``radius_mm``, else the longest edge."""
        if self.radius_mm is not None:
            return float(self.radius_mm)
        return float(self.weights[self.mask].max()) if self.mask.any() else 0.0

    @property
    def n_edges(self) -> int:
        """Number of undirected edges."""
        return int(self.mask.sum()) // 2

    def to_scipy(self) -> sp.csr_matrix:
        """The weighted adjacency as a SciPy CSR matrix (symmetric, mm)."""
        rows = np.repeat(np.arange(self.n), self.width)[self.mask.ravel()]
        cols = self.neighbours.ravel()[self.mask.ravel()]
        w = self.weights.ravel()[self.mask.ravel()]
        return sp.csr_matrix((w, (rows, cols)), shape=(self.n, self.n))

    def __repr__(self) -> str:
        return (
            f"Graph(n={self.n}, width={self.width}, edges={self.n_edges}, "
            f"dropped={list(self.dropped)})"
        )


@dataclass(frozen=True)
class Neighbours:
    """How to build a neighbourhood graph; exactly one of the three rules is set.

    Args:
        connectivity: 6, 18 or 26 grid neighbours (volumes only).
        epsilon_mm: every point within this distance (mm), volumes or point clouds.
        k: k nearest neighbours, symmetrised (point clouds only).
        components: ``"largest"`` keeps the largest connected component and reports the
            others in ``Graph.dropped``; ``"raise"`` raises DisconnectedVolumeError.
    """

    connectivity: int | None = None
    epsilon_mm: float | None = None
    k: int | None = None
    components: Components = "largest"

    def __post_init__(self):
        rules = [r for r in (self.connectivity, self.epsilon_mm, self.k) if r is not None]
        if len(rules) != 1:
            raise InvalidInputError(
                "Neighbours needs exactly one of connectivity (6/18/26), epsilon_mm or k, got "
                f"connectivity={self.connectivity}, epsilon_mm={self.epsilon_mm}, k={self.k}"
            )
        if self.connectivity is not None and self.connectivity not in (6, 18, 26):
            raise InvalidInputError(f"connectivity must be 6, 18 or 26, got {self.connectivity}")
        if self.epsilon_mm is not None and not (
            np.isfinite(self.epsilon_mm) and self.epsilon_mm > 0
        ):
            raise InvalidInputError(f"epsilon_mm must be positive and finite, got {self.epsilon_mm}")
        if self.k is not None and (int(self.k) != self.k or self.k < 1):
            raise InvalidInputError(f"k must be a positive integer, got {self.k}")
        if self.components not in ("largest", "raise"):
            raise InvalidInputError(
                f"components must be 'largest' or 'raise', got {self.components!r}"
            )


def grid_offsets(
    voxel_size, *, connectivity: int | None = None, epsilon_mm: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Integer voxel offsets ``(M, 3)`` of a neighbourhood and their lengths ``(M,)`` in mm."""
    vs = np.asarray(voxel_size, dtype=np.float64)
    if connectivity is not None:
        r = np.array([1, 1, 1])
    else:
        # a relative tolerance so that a radius of exactly sqrt(3) x voxel admits the corners
        r = np.floor(epsilon_mm * (1 + 1e-9) / vs).astype(int)
    grids = np.meshgrid(*[np.arange(-ri, ri + 1) for ri in r], indexing="ij")
    off = np.stack([g.ravel() for g in grids], axis=1)
    off = off[np.any(off != 0, axis=1)]
    length = np.linalg.norm(off * vs, axis=1)
    if connectivity is not None:
        keep = np.abs(off).sum(axis=1) <= {6: 1, 18: 2, 26: 3}[connectivity]
    else:
        keep = length <= epsilon_mm * (1 + 1e-9)
    return off[keep], length[keep]


def _from_edges(
    n: int, src: np.ndarray, dst: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixed-width lists from directed edges (each undirected edge given in both directions)."""
    order = np.lexsort((dst, src))
    src, dst, w = src[order], dst[order], w[order]
    deg = np.bincount(src, minlength=n)
    width = max(int(deg.max()) if n else 0, 1)
    start = np.concatenate([[0], np.cumsum(deg)[:-1]])
    slot = np.arange(len(src)) - start[src]
    nbr = np.repeat(np.arange(n, dtype=np.int32)[:, None], width, axis=1)
    wt = np.zeros((n, width))
    mask = np.zeros((n, width), dtype=bool)
    nbr[src, slot] = dst
    wt[src, slot] = w
    mask[src, slot] = True
    return nbr, wt, mask


def _finish(
    points: np.ndarray,
    nbr: np.ndarray,
    wt: np.ndarray,
    mask: np.ndarray,
    components: Components,
    what: str,
    grid: np.ndarray | None = None,
    radius: float | None = None,
) -> Graph:
    n = len(points)
    rows = np.repeat(np.arange(n), nbr.shape[1])[mask.ravel()]
    adj = sp.csr_matrix(
        (np.ones(len(rows)), (rows, nbr.ravel()[mask.ravel()])), shape=(n, n)
    )
    n_comp, labels = connected_components(adj, directed=False)
    if n_comp == 1:
        return Graph(points, nbr, wt, mask, np.arange(n), n, (), grid, radius)
    sizes = np.bincount(labels)
    order = np.argsort(-sizes, kind="stable")
    if components == "raise":
        raise DisconnectedVolumeError(
            f"the neighbourhood graph of this {what} has {n_comp} connected components (sizes "
            f"{sizes[order][:8].tolist()}{'...' if n_comp > 8 else ''}); use "
            "components='largest' to keep the largest, a larger neighbourhood, or clean the "
            "volume (e.g. remove isolated voxels) first"
        )
    keep_label = order[0]
    keep = np.flatnonzero(labels == keep_label)
    new_index = np.full(n, -1, dtype=np.int64)
    new_index[keep] = np.arange(len(keep))
    sub_mask = mask[keep]
    sub_nbr = new_index[nbr[keep]]
    own = np.arange(len(keep))[:, None]
    sub_nbr = np.where(sub_mask, sub_nbr, own).astype(np.int32)
    # squeeze the width back to the largest kept degree
    width = max(int(sub_mask.sum(axis=1).max()), 1)
    sub_order = np.argsort(~sub_mask, axis=1, kind="stable")[:, :width]
    sub_nbr = np.take_along_axis(sub_nbr, sub_order, axis=1)
    sub_wt = np.take_along_axis(wt[keep], sub_order, axis=1)
    sub_mask = np.take_along_axis(sub_mask, sub_order, axis=1)
    dropped = tuple(int(s) for s in sizes[order[1:]])
    sub_grid = None if grid is None else grid[keep]
    return Graph(points[keep], sub_nbr, sub_wt, sub_mask, keep, n, dropped, sub_grid, radius)


def volume_graph(
    volume: Volume,
    *,
    connectivity: int | None = 26,
    epsilon_mm: float | None = None,
    components: Components = "largest",
) -> Graph:
    """The voxel graph of a volume's occupied voxels (points in :meth:`Volume.indices` order).

    Args:
        volume: the occupancy grid.
        connectivity: 6, 18 or 26 grid neighbours; ignored when ``epsilon_mm`` is given.
        epsilon_mm: connect every pair of occupied voxels whose centres are at most this far
            apart (mm); ``sqrt(3) * voxel`` gives the 26-neighbourhood of cubic voxels.
        components: ``"largest"`` or ``"raise"`` (see :class:`Neighbours`).
    """
    if not isinstance(volume, Volume):
        raise InvalidInputError(f"volume_graph needs an nssjax.Volume, got {type(volume).__name__}")
    if epsilon_mm is not None:
        connectivity = None
    rule = Neighbours(connectivity=connectivity, epsilon_mm=epsilon_mm, components=components)
    volume.require_occupied(2, "a neighbourhood graph")
    idx = volume.indices()
    n = len(idx)
    off, length = grid_offsets(
        volume.voxel_size, connectivity=rule.connectivity, epsilon_mm=rule.epsilon_mm
    )
    if len(off) == 0:
        raise InvalidInputError(
            f"epsilon_mm={epsilon_mm} is smaller than the voxel size "
            f"{volume.voxel_size.tolist()} mm: no voxel has a neighbour"
        )
    r = np.abs(off).max(axis=0)
    lookup = np.full(np.asarray(volume.shape) + 2 * r, -1, dtype=np.int64)
    shifted = idx + r
    lookup[shifted[:, 0], shifted[:, 1], shifted[:, 2]] = np.arange(n)
    # flat indices into the padded lookup: one (N, M) array instead of (N, M, 3) coordinates
    # (a third of the temporaries at 22k points; the same candidates)
    strides = np.array([lookup.shape[1] * lookup.shape[2], lookup.shape[2], 1])
    cand = lookup.ravel()[(shifted @ strides)[:, None] + (off @ strides)[None, :]]  # (N, M)
    mask = cand >= 0
    # compact the M candidate slots to the largest degree
    width = max(int(mask.sum(axis=1).max()), 1)
    order = np.argsort(~mask, axis=1, kind="stable")[:, :width]
    mask = np.take_along_axis(mask, order, axis=1)
    cand = np.take_along_axis(cand, order, axis=1)
    wt = np.where(mask, length[order], 0.0)
    nbr = np.where(mask, cand, np.arange(n)[:, None]).astype(np.int32)
    radius = (
        float(rule.epsilon_mm)
        if rule.epsilon_mm is not None
        else float(np.sqrt({6: 1, 18: 2, 26: 3}[rule.connectivity]) * volume.voxel_mm)
    )
    return _finish(volume.points(), nbr, wt, mask, rule.components, "volume", idx, radius)


def point_graph(
    points,
    *,
    k: int | None = None,
    epsilon_mm: float | None = None,
    components: Components = "largest",
) -> Graph:
    """The kNN (symmetrised) or epsilon-radius graph of a point cloud ``(N, 3)`` in mm."""
    pts = as_points(points)
    n = len(pts)
    if n < 2:
        raise EmptyVolumeError(f"a neighbourhood graph needs at least 2 points, got {n}")
    rule = Neighbours(k=k, epsilon_mm=epsilon_mm, components=components)
    tree = cKDTree(pts)
    if rule.k is not None:
        kk = min(int(rule.k), n - 1)
        dist, j = tree.query(pts, k=kk + 1)
        src = np.repeat(np.arange(n), kk)
        dst = j[:, 1:].ravel()
        w = dist[:, 1:].ravel()
    else:
        pairs = tree.query_pairs(rule.epsilon_mm, output_type="ndarray")
        src, dst = pairs[:, 0], pairs[:, 1]
        w = np.linalg.norm(pts[src] - pts[dst], axis=1)
    keep = src != dst  # duplicate points: a zero-length self edge carries nothing
    src, dst, w = src[keep], dst[keep], w[keep]
    # symmetrise: both directions of every edge, each once
    s2 = np.concatenate([src, dst])
    d2 = np.concatenate([dst, src])
    w2 = np.concatenate([w, w])
    key = s2.astype(np.int64) * n + d2
    _, first = np.unique(key, return_index=True)
    nbr, wt, mask = _from_edges(n, s2[first], d2[first], w2[first])
    radius = None if rule.epsilon_mm is None else float(rule.epsilon_mm)
    return _finish(pts, nbr, wt, mask, rule.components, "point cloud", None, radius)


def neighbour_graph(data, neighbours: int | float | Neighbours | None = None) -> Graph:
    """A graph from a Volume or an ``(N, 3)`` point array.

    ``neighbours``: a :class:`Neighbours`; an int is the connectivity for a volume (6/18/26,
    default 26) and k for points (default 10); a float is an epsilon radius in mm.
    """
    is_volume = isinstance(data, Volume)
    if neighbours is None:
        neighbours = Neighbours(connectivity=26) if is_volume else Neighbours(k=10)
    elif isinstance(neighbours, bool):
        raise InvalidInputError(f"neighbours must be an int, a float or Neighbours, got {neighbours}")
    elif isinstance(neighbours, int | np.integer):
        neighbours = (
            Neighbours(connectivity=int(neighbours)) if is_volume else Neighbours(k=int(neighbours))
        )
    elif isinstance(neighbours, float | np.floating):
        neighbours = Neighbours(epsilon_mm=float(neighbours))
    elif not isinstance(neighbours, Neighbours):
        raise InvalidInputError(
            f"neighbours must be an int, a float (epsilon, mm) or Neighbours, got {neighbours!r}"
        )
    if is_volume:
        if neighbours.k is not None:
            raise InvalidInputError(
                "k nearest neighbours is for point clouds; for a volume use connectivity or "
                "epsilon_mm, or pass volume.points()"
            )
        return volume_graph(
            data,
            connectivity=neighbours.connectivity,
            epsilon_mm=neighbours.epsilon_mm,
            components=neighbours.components,
        )
    if neighbours.connectivity is not None:
        raise InvalidInputError(
            "grid connectivity needs a Volume; for points use k or epsilon_mm"
        )
    return point_graph(
        data, k=neighbours.k, epsilon_mm=neighbours.epsilon_mm, components=neighbours.components
    )
