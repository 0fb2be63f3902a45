"""Clustering within shells: sweep and prune over axis-aligned boxes, or the voxel graph.

*Sweep and prune* (the paper's choice, from collision detection): put a box of half-size ``h``
around every point, sort the boxes along one axis, and keep the pairs whose intervals overlap
on that axis and then on the other two. Clusters are the connected groups of overlapping
boxes, so no number of clusters is given. The *graph* variant uses the edges of the voxel
neighbourhood graph instead of box overlaps. Either way the result is a set of point pairs;
pairs within a shell form clusters, pairs across shells link clusters into the tree.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from jaxtyping import Float, Int
from scipy.sparse.csgraph import connected_components

from ..errors import InvalidInputError

__all__ = ["sweep_and_prune_pairs", "graph_pairs", "clusters_within_shells"]


def sweep_and_prune_pairs(points: Float[np.ndarray, "N d"], half_size: float) -> Int[np.ndarray, "P 2"]:
    """All pairs ``(i, j)``, ``i < j``, whose boxes of half-size ``half_size`` overlap."""
    X = np.asarray(points, dtype=np.float64)
    if not (np.isfinite(half_size) and half_size > 0):
        raise InvalidInputError(f"box half-size must be positive, got {half_size}")
    n = len(X)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    axis = int(np.argmax(np.ptp(X, axis=0)))  # sweep along the widest axis: fewest candidates
    order = np.argsort(X[:, axis], kind="stable")
    xs = X[order, axis]
    width = 2.0 * half_size
    ends = np.searchsorted(xs, xs + width, side="left")  # boxes k in (i, ends[i]) overlap on the axis
    counts = ends - np.arange(n) - 1
    counts = np.maximum(counts, 0)
    total = int(counts.sum())
    if total == 0:
        return np.zeros((0, 2), dtype=np.int64)
    first = np.repeat(np.arange(n), counts)
    offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    second = first + 1 + offsets
    a, b = order[first], order[second]
    other = [d for d in range(X.shape[1]) if d != axis]
    keep = np.all(np.abs(X[a][:, other] - X[b][:, other]) < width, axis=1)
    pairs = np.stack([a[keep], b[keep]], axis=1)
    return np.sort(pairs, axis=1)


def graph_pairs(neighbours: Int[np.ndarray, "N K"], mask) -> Int[np.ndarray, "P 2"]:
    """The undirected edges ``(i, j)``, ``i < j``, of fixed-width neighbour lists."""
    nb = np.asarray(neighbours)
    m = np.asarray(mask, dtype=bool)
    rows = np.repeat(np.arange(nb.shape[0]), nb.shape[1])[m.ravel()]
    cols = nb.ravel()[m.ravel()]
    keep = rows < cols
    return np.stack([rows[keep], cols[keep]], axis=1).astype(np.int64)


def clusters_within_shells(
    shell_index: Int[np.ndarray, " N"], pairs: Int[np.ndarray, "P 2"]
) -> tuple[Int[np.ndarray, " N"], Int[np.ndarray, " C"]]:
    """Cluster id of every point (connected components of same-shell pairs), and each cluster's
    shell. Cluster ids are ordered by shell, then by smallest member, so they are deterministic."""
    s = np.asarray(shell_index)
    n = len(s)
    same = s[pairs[:, 0]] == s[pairs[:, 1]] if len(pairs) else np.zeros(0, bool)
    p = pairs[same]
    adj = sp.coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(n, n))
    _, comp = connected_components(adj, directed=False)
    # deterministic ids: by (shell, first member)
    first_member = np.full(comp.max() + 1, n)
    np.minimum.at(first_member, comp, np.arange(n))
    comp_shell = s[first_member]
    order = np.lexsort((first_member, comp_shell))
    remap = np.empty_like(order)
    remap[order] = np.arange(len(order))
    return remap[comp], comp_shell[order]
