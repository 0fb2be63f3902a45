"""The principal-curve tree: cluster means as nodes, linked across adjacent shells.

Each cluster of a shell becomes a node at the mean of its intrinsic points; a node's parent
is the cluster of the nearest inner shell that it overlaps (shares box overlaps or graph edges
with). A node that overlaps several clusters of that shell would close a cycle: a short loop (a
ring of torso cut in two by a shell) is merged into one cross-section; a long one (two limbs
touching) is broken, keeping the link with the most overlapping pairs, and reported. The tree
is rooted at the innermost cluster, or at a virtual node at the mean when the innermost shell
holds several clusters.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from jaxtyping import Float, Int

from .clustering import clusters_within_shells
from .shells import Shells

__all__ = ["ShellTree", "principal_curve_tree"]


@dataclass(frozen=True, eq=False)
class ShellTree:
    """Nodes of the principal-curve tree in intrinsic space (node 0 is the root)."""

    intrinsic: Float[np.ndarray, "M 3"]
    shell: Int[np.ndarray, " M"]  # -1 for a virtual root
    parent: Int[np.ndarray, " M"]  # -1 for the root
    point_node: Int[np.ndarray, " N"]  # node of every intrinsic point
    shells: Shells
    warnings: tuple[str, ...] = ()

    @property
    def n_nodes(self) -> int:
        return len(self.parent)

    def children(self) -> list[list[int]]:
        out: list[list[int]] = [[] for _ in range(self.n_nodes)]
        for i, p in enumerate(self.parent):
            if p >= 0:
                out[p].append(i)
        return out

    def members(self) -> list[np.ndarray]:
        order = np.argsort(self.point_node, kind="stable")
        bounds = np.searchsorted(self.point_node[order], np.arange(self.n_nodes + 1))
        return [order[bounds[i] : bounds[i + 1]] for i in range(self.n_nodes)]


def principal_curve_tree(
    intrinsic: Float[np.ndarray, "N 3"],
    shells: Shells,
    pairs: Int[np.ndarray, "P 2"],
    *,
    max_gap: int = 2,
    max_loop_shells: int = 3,
) -> ShellTree:
    """Build the tree from shell membership and the overlapping point pairs.

    ``max_gap``: a cluster with no overlap in the next inner shell may link up to this many
    shells further in (thin shells at coarse voxels can miss a limb). ``max_loop_shells``: a
    cluster touching several inner clusters whose branches met again at most this many shells
    further in closes a short loop (one cross-section that a shell cut in two, like a ring of
    torso around the mean); those clusters are merged. Longer loops (touching limbs) are
    broken.
    """
    Y = np.asarray(intrinsic, dtype=np.float64)
    n = len(Y)
    cluster, cshell = clusters_within_shells(shells.index, pairs)
    innermost = int(cshell.min())
    warnings: list[str] = []
    links = _cluster_links(cluster, pairs, len(cshell))
    parent, rep = _link_inward(links, cshell, max_gap, max_loop_shells, warnings)
    cluster, parent, cshell = _compact(cluster, parent, cshell, rep)  # merged clusters share a shell
    C = len(cshell)
    counts = np.bincount(cluster, minlength=C)
    means = np.zeros((C, Y.shape[1]))
    np.add.at(means, cluster, Y)
    means /= counts[:, None]
    roots = np.flatnonzero(parent < 0)
    first_roots = roots[cshell[roots] == innermost]
    _attach_orphans(parent, cshell, means, roots, innermost, warnings)
    intrinsic_nodes, node_shell, new_parent, point_node = _rooted(
        parent, cshell, means, cluster, first_roots, shells.centre
    )
    assert n == len(point_node)
    return ShellTree(intrinsic_nodes, node_shell.astype(np.int64), new_parent.astype(np.int64), point_node, shells,
                     tuple(warnings))  # fmt: skip


def _cluster_links(cluster: np.ndarray, pairs, C: int) -> sp.csr_matrix:
    """Symmetric (C, C) counts of the overlapping point pairs that join two different clusters."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    a, b = cluster[pairs[:, 0]], cluster[pairs[:, 1]]
    cross = a != b
    links = sp.coo_matrix((np.ones(int(cross.sum())), (a[cross], b[cross])), shape=(C, C)).tocsr()
    return (links + links.T).tocsr()


def _find(rep: np.ndarray, x: int) -> int:
    """The representative of cluster ``x`` among merged clusters (union-find, compressing ``rep``)."""
    root = x
    while rep[root] != root:
        root = rep[root]
    while rep[x] != root:
        rep[x], x = root, rep[x]
    return int(root)


def _path_up(rep: np.ndarray, parent: np.ndarray, cshell: np.ndarray, x: int, stop_shell: int) -> list[int]:
    """The representatives from cluster ``x`` up its parents while they lie at shell ``stop_shell`` or out."""
    out = [_find(rep, x)]
    while parent[out[-1]] >= 0:
        up = _find(rep, int(parent[out[-1]]))
        if cshell[up] < stop_shell:
            break
        out.append(up)
    return out


def _link_inward(
    links: sp.csr_matrix, cshell: np.ndarray, max_gap: int, max_loop_shells: int, warnings: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Each cluster's parent: the cluster of the nearest inner shell it overlaps most, after merging
    the candidates that close a short loop. Returns the parents and the union-find representatives
    of the merged clusters; appends what it did to ``warnings``."""
    C = len(cshell)
    parent = np.full(C, -1, dtype=np.int64)
    rep = np.arange(C)
    innermost = int(cshell.min())
    indptr, indices, data = links.indptr, links.indices, links.data  # row c's entries, as links.getrow(c) has them
    for c in range(C):
        s = int(cshell[c])
        lo, hi = int(indptr[c]), int(indptr[c + 1])
        if hi == lo:
            continue
        reps = np.array([_find(rep, int(j)) for j in indices[lo:hi]])
        keep = cshell[reps] < s
        if not keep.any():
            continue
        nb = np.unique(reps[keep])
        row_data = data[lo:hi][keep]
        w = np.array([row_data[reps[keep] == j].sum() for j in nb])
        best_shell = int(cshell[nb].max())
        if s - best_shell > max_gap and s > innermost:
            warnings.append(f"cluster {c} (shell {s}) links inward only {s - best_shell} shells in")
        at = cshell[nb] == best_shell
        cand, cw = nb[at], w[at]
        if len(cand) > 1 and max_loop_shells > 0:
            cand, cw = _merge_short_loops(rep, parent, cshell, cand, cw, best_shell, max_loop_shells, warnings)
        order = np.lexsort((cand, -cw))
        parent[_find(rep, c)] = cand[order[0]]
        if len(cand) > 1:
            warnings.append(
                f"shell {s}: a cluster touches {len(cand)} clusters of shell {best_shell}; kept the link with "
                f"{int(cw[order[0]])} overlapping pairs, broke {len(cand) - 1} (touching limbs?)"
            )
    return parent, rep


def _merge_short_loops(
    rep: np.ndarray,
    parent: np.ndarray,
    cshell: np.ndarray,
    cand: np.ndarray,
    cw: np.ndarray,
    best_shell: int,
    max_loop_shells: int,
    warnings: list[str],
) -> tuple[np.ndarray, np.ndarray]:
    """A short loop (the candidates meet again within ``max_loop_shells`` shells) is one
    cross-section cut in two by the shells, e.g. a ring of torso: merge it (in ``rep``). Returns
    the candidates and their overlap counts, merged candidates summed into one."""
    stop = best_shell - max_loop_shells
    paths = {int(k): _path_up(rep, parent, cshell, int(k), stop) for k in cand}
    merged = False
    for i, j in itertools.combinations(sorted(paths), 2):
        pi, pj = [_find(rep, x) for x in paths[i]], [_find(rep, x) for x in paths[j]]
        common = set(pi) & set(pj)
        if not common or _find(rep, i) == _find(rep, j):
            continue
        meet = max(common, key=lambda x: cshell[x])
        for x in pi[: pi.index(meet)]:
            for y in pj[: pj.index(meet)]:
                if cshell[x] == cshell[y] and _find(rep, x) != _find(rep, y):
                    rx, ry = _find(rep, x), _find(rep, y)
                    rep[max(rx, ry)] = min(rx, ry)
        merged = True
    if merged:
        warnings.append(f"shell {best_shell}: merged clusters closing a loop within {max_loop_shells} shells")
        reps2 = np.unique([_find(rep, int(k)) for k in cand])
        cw = np.array([cw[[_find(rep, int(k)) == r for k in cand]].sum() for r in reps2])
        cand = reps2
    return cand, cw


def _compact(
    cluster: np.ndarray, parent: np.ndarray, cshell: np.ndarray, rep: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Renumber the clusters so that each merged group is one: the points' clusters, the parents
    and the shells of the remaining clusters."""
    C = len(cshell)
    final = np.array([_find(rep, i) for i in range(C)])
    keep_ids = np.unique(final)
    new_id = np.full(C, -1, dtype=np.int64)
    new_id[keep_ids] = np.arange(len(keep_ids))
    cluster = new_id[final[cluster]]
    parent = np.array([new_id[_find(rep, int(parent[k]))] if parent[k] >= 0 else -1 for k in keep_ids], dtype=np.int64)
    return cluster, parent, cshell[keep_ids]


def _attach_orphans(
    parent: np.ndarray, cshell: np.ndarray, means: np.ndarray, roots: np.ndarray, innermost: int, warnings: list[str]
) -> None:
    """Orphans outside the innermost shell: attach each (in ``parent``) to the nearest inner cluster
    in intrinsic space."""
    for c in roots:
        if cshell[c] == innermost:
            continue
        inner = np.flatnonzero(cshell < cshell[c])
        j = inner[np.argmin(np.linalg.norm(means[inner] - means[c], axis=1))]
        parent[c] = j
        warnings.append(f"cluster {c} (shell {int(cshell[c])}) overlaps no inner cluster; attached to the nearest")


def _rooted(
    parent: np.ndarray,
    cshell: np.ndarray,
    means: np.ndarray,
    cluster: np.ndarray,
    first_roots: np.ndarray,
    centre: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Renumber so that the root is node 0: the one innermost cluster, or else a virtual node at the
    mean (``centre``) that parents every root. Returns the nodes' intrinsic positions, shells,
    parents and every point's node."""
    C = len(cshell)
    if len(first_roots) == 1:
        root = int(first_roots[0])
        order = np.concatenate([[root], np.delete(np.arange(C), root)])
        intrinsic_nodes = means[order]
        node_shell = cshell[order]
        virtual = False
    else:
        order = np.arange(C)
        intrinsic_nodes = np.vstack([centre[None], means])
        node_shell = np.concatenate([[-1], cshell])
        virtual = True
    remap = np.empty(C, dtype=np.int64)
    if virtual:
        remap[order] = np.arange(C) + 1
        new_parent = np.concatenate([[-1], np.where(parent < 0, 0, remap[np.maximum(parent, 0)])])
    else:
        remap[order] = np.arange(C)
        p = parent[order]
        new_parent = np.where(p < 0, -1, remap[np.maximum(p, 0)])
    return intrinsic_nodes, node_shell, new_parent, remap[cluster]
