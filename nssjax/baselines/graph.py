"""Curve graphs: skeleton curves as plain graphs of points, and voxel skeletons turned into them.

Vocabulary and shapes (lengths in mm):
- a *curve graph* is ``nodes`` ``(K, 3)`` positions and undirected ``edges`` ``(E, 2)`` node
  ids (each pair once, smaller id first); the curve is the union of its edge segments;
- a node's *degree* is its number of edges: an *end* has degree 1, a *junction* degree >= 3;
- a *branch* is a chain of nodes between two nodes that are not of degree 2 (or a cycle of
  degree-2 nodes); a *spur* is a branch from an end to a junction;
- a *voxel skeleton* is a set of voxels ``(M, 3)`` grid indices, one voxel thick, linked by
  26-connectivity (voxels that share a face, an edge or a corner).

:func:`voxel_curve_graph` links the voxels of a skeleton, collapses each cluster of adjacent
junction voxels (degree >= 3) into one node at their centroid, and prunes spurs shorter than
``min_spur_mm`` (shortest first, so that of two short prongs at a limb's end one remains as the
limb's continuation).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import InvalidInputError
from ..types import as_points, frozen

__all__ = ["CurveGraph", "curve_graph", "voxel_adjacency", "voxel_curve_graph"]

# the 13 of the 26 neighbour offsets that are lexicographically positive: each pair once
_HALF_OFFSETS = np.array([o for o in itertools.product((-1, 0, 1), repeat=3) if o > (0, 0, 0)], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class CurveGraph:
    """A skeleton curve as a graph of points in mm (see the module docstring)."""

    nodes: Float[np.ndarray, "K 3"]
    edges: Int[np.ndarray, "E 2"]
    warnings: tuple[str, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "nodes", frozen(as_points(self.nodes, "curve nodes")))
        object.__setattr__(self, "edges", frozen(_as_edges(self.edges, len(self.nodes))))

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def degree(self) -> Int[np.ndarray, " K"]:
        return np.bincount(self.edges.ravel(), minlength=self.n_nodes)

    @property
    def ends(self) -> Int[np.ndarray, " n"]:
        return np.flatnonzero(self.degree == 1)

    @property
    def junctions(self) -> Int[np.ndarray, " n"]:
        return np.flatnonzero(self.degree >= 3)

    @property
    def length_mm(self) -> float:
        return float(_edge_lengths(self.nodes, self.edges).sum())

    @property
    def n_components(self) -> int:
        return _components(self.n_nodes, self.edges)[0]

    def branches(self) -> list[tuple[int, ...]]:
        """Chains of node ids between nodes of degree != 2, then cycles of degree-2 nodes."""
        return _branches(self.n_nodes, self.edges)

    def __repr__(self) -> str:
        return (
            f"CurveGraph(nodes={self.n_nodes}, edges={len(self.edges)}, ends={len(self.ends)}, "
            f"junctions={len(self.junctions)}, length={self.length_mm:.0f} mm)"
        )


def _as_edges(edges, n_nodes: int) -> np.ndarray:
    e = np.asarray(edges)
    if e.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer):
        raise InvalidInputError(f"curve edges must be an (E, 2) integer array of node ids, got {e.dtype} {e.shape}")
    if e.min() < 0 or e.max() >= n_nodes:
        raise InvalidInputError(f"curve edges refer to nodes outside 0..{n_nodes - 1}")
    e = np.sort(e.astype(np.int64), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0).reshape(-1, 2)


def _edge_lengths(nodes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    return np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)


def _components(n: int, edges: np.ndarray) -> tuple[int, np.ndarray]:
    adj = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(adj, directed=False)


def _neighbours(n: int, edges: np.ndarray) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges.tolist():
        out[a].append(b)
        out[b].append(a)
    return out


def _branches(n: int, edges: np.ndarray) -> list[tuple[int, ...]]:
    nb = _neighbours(n, edges)
    deg = np.array([len(x) for x in nb])
    seen: set[tuple[int, int]] = set()
    out = []

    def walk(start: int, nxt: int) -> tuple[int, ...]:
        path, prev, cur = [start], start, nxt
        seen.add((min(start, nxt), max(start, nxt)))
        while deg[cur] == 2 and cur != start:
            path.append(cur)
            step = nb[cur][0] if nb[cur][0] != prev else nb[cur][1]
            prev, cur = cur, step
            seen.add((min(prev, cur), max(prev, cur)))
        path.append(cur)
        return tuple(path)

    for k in np.flatnonzero(deg != 2).tolist():
        for m in nb[k]:
            if (min(k, m), max(k, m)) not in seen:
                out.append(walk(k, m))
    for a, b in edges.tolist():  # what is left are cycles of degree-2 nodes
        if (a, b) not in seen:
            out.append(walk(a, b))
    return out


def voxel_adjacency(ijk) -> Int[np.ndarray, "E 2"]:
    """Pairs ``(i, j)``, ``i < j``, of 26-adjacent voxels among the grid indices ``ijk`` (M, 3)."""
    idx = np.asarray(ijk)
    if idx.ndim != 2 or idx.shape[1] != 3 or not np.issubdtype(idx.dtype, np.integer):
        raise InvalidInputError(f"voxel indices must be an (M, 3) integer array, got {idx.dtype} {idx.shape}")
    if len(idx) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    shift = idx.astype(np.int64) - idx.min(axis=0) + 1
    grid = np.full(tuple(shift.max(axis=0) + 2), -1, dtype=np.int64)
    grid[tuple(shift.T)] = np.arange(len(idx))
    if np.count_nonzero(grid >= 0) != len(idx):
        raise InvalidInputError("voxel indices must not repeat")
    pairs = []
    for off in _HALF_OFFSETS:
        other = grid[tuple((shift + off).T)]
        hit = other >= 0
        pairs.append(np.stack([np.flatnonzero(hit), other[hit]], axis=1))
    e = np.sort(np.concatenate(pairs), axis=1)
    return e[np.lexsort((e[:, 1], e[:, 0]))]


def _prune_spurs(nodes: np.ndarray, edges: np.ndarray, min_spur_mm: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Remove spurs shorter than ``min_spur_mm``, shortest first (a spur's junction stays)."""
    alive = np.ones(len(nodes), dtype=bool)
    pruned = 0
    while min_spur_mm > 0:
        deg = np.bincount(edges.ravel(), minlength=len(nodes))
        best = None
        for br in _branches(len(nodes), edges):
            d0, d1 = deg[br[0]], deg[br[-1]]
            if not ((d0 == 1 and d1 >= 3) or (d1 == 1 and d0 >= 3)):
                continue
            length = float(np.linalg.norm(np.diff(nodes[list(br)], axis=0), axis=1).sum())
            if length < min_spur_mm and (best is None or length < best[0]):
                best = (length, br if d0 == 1 else br[::-1])
        if best is None:
            break
        drop = list(best[1][:-1])  # the spur without its junction
        alive[drop] = False
        edges = edges[alive[edges[:, 0]] & alive[edges[:, 1]]]
        pruned += 1
    new_id = np.cumsum(alive) - 1
    return nodes[alive], new_id[edges], pruned


def curve_graph(nodes, edges, *, min_spur_mm: float = 0.0) -> CurveGraph:
    """A :class:`CurveGraph` of ``nodes`` (mm) and ``edges``, with spurs shorter than
    ``min_spur_mm`` pruned (0: no pruning)."""
    if not np.isfinite(min_spur_mm) or min_spur_mm < 0:
        raise InvalidInputError(f"min_spur_mm must be a length >= 0 in mm (0: no pruning), got {min_spur_mm!r}")
    g = CurveGraph(nodes, edges)
    if min_spur_mm == 0 or len(g.edges) == 0:
        return g
    n, e, pruned = _prune_spurs(np.array(g.nodes), np.array(g.edges), float(min_spur_mm))
    warn = (f"pruned {pruned} spur(s) shorter than {min_spur_mm:g} mm",) if pruned else ()
    return CurveGraph(n, e, warn)


def voxel_curve_graph(ijk, voxel_size=1.0, origin=0.0, *, min_spur_mm: float = 0.0) -> CurveGraph:
    """The curve graph of a voxel skeleton (grid indices ``ijk`` (M, 3)).

    Voxels are linked by 26-connectivity; every cluster of adjacent junction voxels (degree
    >= 3) becomes one node at its centroid, so that a crossing of thin lines is one junction;
    node positions are ``origin + index * voxel_size`` (mm); spurs shorter than ``min_spur_mm``
    are pruned (0: no pruning).

    >>> g = voxel_curve_graph([[0, 0, 0], [1, 1, 0], [2, 1, 0]], voxel_size=10.0)
    >>> g.edges.tolist(), round(g.length_mm, 1)
    ([[0, 1], [1, 2]], 24.1)
    """
    idx = np.asarray(ijk)
    edges = voxel_adjacency(idx)
    vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
    org = np.broadcast_to(np.asarray(origin, dtype=np.float64), (3,))
    pos = org + idx.reshape(-1, 3) * vs
    m = len(pos)
    deg = np.bincount(edges.ravel(), minlength=m)
    junction = deg >= 3
    jj = edges[junction[edges[:, 0]] & junction[edges[:, 1]]]
    _, label = _components(m, jj)  # junction clusters; every other voxel is its own component
    _, label = np.unique(label, return_inverse=True)
    k = int(label.max()) + 1 if m else 0
    counts = np.bincount(label, minlength=k)
    nodes = np.stack([np.bincount(label, weights=pos[:, d], minlength=k) for d in range(3)], axis=1)
    nodes = nodes / np.maximum(counts, 1)[:, None]
    return curve_graph(nodes, label[edges], min_spur_mm=min_spur_mm)
