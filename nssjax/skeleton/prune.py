"""Pruning the principal-curve tree into a skeleton curve (Chu et al., step 5, the paper's refinement;
named apart from ``nssjax.refine``, the model-based fitting).

1. *Noise branches*: a leaf chain that spans fewer than ``min_branch_shells`` shells from the
   node where it branches off, or holds less than ``min_branch_fraction`` of all points, is
   merged into that node (its points go with it). Shortest first, until none is left.
2. *Root*: shells near the mean are one cluster spread across the shell; the chain of
   single-child nodes from the root is merged into one root, which is left with its true
   descendants (upper and lower body, for a person).
3. *Branching nodes*: nodes of degree >= 3. A branching node whose trunk to its nearest
   branching ancestor is shorter than ``merge_branch_fraction`` x the median limb length is
   merged into it (one arm may leave the torso a few shells before the head and the other
   arm), so that a chest and a pelvis remain: the paper's merging of the root's descendants
   with the limb roots' ascendants, without assuming how many limbs there are.
4. *Limbs*: a chain from a branching node to a leaf, with no branching on the way. A tree with
   no branching node is a single curve (a straight capsule) or the root alone (a sphere).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from .tree import ShellTree

__all__ = ["LimbCurve", "SkeletonCurve", "refine_tree", "EditableTree"]


@dataclass(frozen=True)
class LimbCurve:
    """A limb: node ids from the one next to its branching node out to its tip."""

    nodes: tuple[int, ...]
    attach: int  # the branching node it leaves from
    length_mm: float  # Euclidean length along the curve, from the attach node to the tip


@dataclass(frozen=True, eq=False)
class SkeletonCurve:
    """The skeleton curve: a tree of points in the volume (and their intrinsic positions).

    ``branch[m]`` is the limb of node ``m`` (an index into ``limbs``) or ``-1`` for trunk nodes
    (root, torso chains, branching nodes). ``point_node[i]`` is the node whose voxels include
    point ``i`` (points in the order of the graph the embedding was computed on).
    """

    euclidean: Float[np.ndarray, "M 3"]
    intrinsic: Float[np.ndarray, "M 3"]
    parent: Int[np.ndarray, " M"]
    shell: Int[np.ndarray, " M"]
    branch: Int[np.ndarray, " M"]
    point_node: Int[np.ndarray, " N"]
    root: int
    branching: tuple[int, ...]
    limbs: tuple[LimbCurve, ...]
    tips: Int[np.ndarray, " M"]  # True where a node is an added tip (the limb's farthest point)
    warnings: tuple[str, ...] = ()
    via: tuple = ()  # per node: (K, 3) points (mm) the curve passes between its parent and it

    def polyline(self) -> tuple[Float[np.ndarray, "K 3"], Int[np.ndarray, "E 2"]]:
        """The curve as a graph whose edges pass through the via points: a limb leaves its
        branching node through the junction of their voxels (the shoulder, the hip), not in a
        straight line across the torso. Nodes first, then the via points."""
        pts = [np.asarray(self.euclidean, dtype=np.float64)]
        edges = []
        k = self.n_nodes
        for i, p in enumerate(self.parent):
            if p < 0:
                continue
            v = np.asarray(self.via[i], dtype=np.float64).reshape(-1, 3) if len(self.via) > i else np.zeros((0, 3))
            chain = [int(p), *range(k, k + len(v)), i]
            pts.append(v)
            k += len(v)
            edges.extend(zip(chain[:-1], chain[1:], strict=True))
        return np.concatenate(pts), np.asarray(edges, dtype=np.int64).reshape(-1, 2)

    @property
    def n_nodes(self) -> int:
        return len(self.parent)

    @property
    def n_limbs(self) -> int:
        return len(self.limbs)

    def children(self) -> list[list[int]]:
        out: list[list[int]] = [[] for _ in range(self.n_nodes)]
        for i, p in enumerate(self.parent):
            if p >= 0:
                out[p].append(int(i))
        return out

    def node_points(self, node: int) -> np.ndarray:
        return np.flatnonzero(self.point_node == node)

    def limb_points(self, limb: int) -> np.ndarray:
        return np.flatnonzero(np.isin(self.point_node, self.limbs[limb].nodes))

    def edges(self) -> Int[np.ndarray, "E 2"]:
        child = np.flatnonzero(self.parent >= 0)
        return np.stack([self.parent[child], child], axis=1)


class EditableTree:
    """A host-side tree under refinement: parent links and the points of each node."""

    def __init__(self, tree: ShellTree):
        self.parent = tree.parent.copy()
        self.shell = tree.shell.copy()
        self.intrinsic = tree.intrinsic.copy()
        self.members = tree.members()
        self.alive = np.ones(len(self.parent), dtype=bool)
        self.warnings: list[str] = list(tree.warnings)

    def children(self, i: int) -> list[int]:
        return [int(c) for c in np.flatnonzero((self.parent == i) & self.alive)]

    def all_children(self) -> dict[int, list[int]]:
        out: dict[int, list[int]] = {int(i): [] for i in np.flatnonzero(self.alive)}
        for c in np.flatnonzero(self.alive):
            p = int(self.parent[c])
            if p >= 0:
                out[p].append(int(c))
        return out

    def degree(self, i: int, ch: dict[int, list[int]] | None = None) -> int:
        kids = ch[i] if ch is not None else self.children(i)
        return len(kids) + (1 if self.parent[i] >= 0 else 0)

    def merge_into(self, src: int, dst: int) -> None:
        """Node ``src`` disappears; its points go to ``dst``, its children hang from ``dst``."""
        n_dst, n_src = len(self.members[dst]), len(self.members[src])
        if n_src and n_dst:
            self.intrinsic[dst] = (n_dst * self.intrinsic[dst] + n_src * self.intrinsic[src]) / (n_dst + n_src)
        elif n_src:
            self.intrinsic[dst] = self.intrinsic[src]
        self.members[dst] = np.concatenate([self.members[dst], self.members[src]]).astype(np.int64)
        self.members[src] = np.zeros(0, dtype=np.int64)
        self.parent[(self.parent == src) & self.alive] = dst
        self.alive[src] = False


def _leaf_chain(t: EditableTree, leaf: int, ch: dict[int, list[int]]) -> tuple[list[int], int]:
    """Nodes from ``leaf`` up to (not including) the first node with >= 2 children or the root."""
    chain = [leaf]
    node = int(t.parent[leaf])
    while node >= 0 and len(ch[node]) == 1 and t.parent[node] >= 0:
        chain.append(node)
        node = int(t.parent[node])
    return chain, node


def _side_branches(t: EditableTree):
    """(chain, branching node, points) of every leaf chain that is a side branch of its node."""
    ch = t.all_children()
    for leaf in (i for i, kids in ch.items() if not kids and t.parent[i] >= 0):
        chain, top = _leaf_chain(t, leaf, ch)
        if top >= 0 and len(ch[top]) >= 2:
            yield chain, top, sum(len(t.members[c]) for c in chain)


def _prune_noise(t: EditableTree, min_branch_shells: int, min_points: int) -> int:
    pruned = 0
    while True:
        best = None
        for chain, top, size in _side_branches(t):
            span = int(t.shell[chain[0]] - t.shell[top])
            if (span < min_branch_shells or size < min_points) and (best is None or (span, size) < best[0]):
                best = ((span, size), chain, top)
        if best is None:
            return pruned
        _, chain, top = best
        for node in chain:
            t.merge_into(node, top)
        pruned += 1


def _prune_smallest(t: EditableTree, max_points: int) -> int | None:
    """Merge the side branch with the fewest points into its branching node, if it has at most
    ``max_points``; returns its size, or None when no side branch is that small."""
    best = None
    for chain, top, size in _side_branches(t):
        if size <= max_points and (best is None or size < best[0]):
            best = (size, chain, top)
    if best is None:
        return None
    size, chain, top = best
    for node in chain:
        t.merge_into(node, top)
    return size


def _merge_root(t: EditableTree, root: int) -> None:
    while True:
        kids = t.children(root)
        if len(kids) != 1:
            return
        t.merge_into(kids[0], root)


def _limbs(t: EditableTree) -> tuple[list[int], list[list[int]]]:
    """Branching nodes, and limbs as node ids from their branching node out to the leaf."""
    ch = t.all_children()
    branching = sorted(i for i in ch if t.degree(i, ch) >= 3)
    limbs: list[list[int]] = []
    if not branching:
        return branching, limbs
    nbrs = {i: list(kids) + ([int(t.parent[i])] if t.parent[i] >= 0 else []) for i, kids in ch.items()}
    for leaf in sorted(i for i, nb in nbrs.items() if len(nb) == 1):
        # walk the undirected path from the leaf to the first branching node (it may pass
        # through a root of degree 2)
        chain, prev, cur = [leaf], -1, leaf
        while True:
            nxt = [j for j in nbrs[cur] if j != prev]
            if not nxt:
                break
            prev, cur = cur, nxt[0]
            if cur in branching:
                break
            chain.append(cur)
        if cur in branching:
            limbs.append([cur] + chain[::-1])
    return branching, limbs


def _path_length(t: EditableTree, nodes: list[int]) -> float:
    P = t.intrinsic[nodes]
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if len(nodes) > 1 else 0.0


def _merge_branchings(t: EditableTree, merge_branch_fraction: float, max_branching: int | None = None) -> int:
    """Merge a branching node into its nearest branching ancestor when the trunk between them
    is shorter than ``merge_branch_fraction`` x the median limb length (intrinsic space); with
    ``max_branching``, instead, the pair joined by the shortest trunk while there are more
    branching nodes than that."""
    merged = 0
    while True:
        branching, limbs = _limbs(t)
        if len(branching) < 2 or not limbs:
            return merged
        if max_branching is None:
            limit = merge_branch_fraction * float(np.median([_path_length(t, limb) for limb in limbs]))
        elif len(branching) > max_branching:
            limit = np.inf
        else:
            return merged
        best = None
        bset = set(branching)
        for b in branching:
            chain, a = [], int(t.parent[b])
            while a >= 0 and a not in bset:
                chain.append(a)
                a = int(t.parent[a])
            if a < 0:
                continue
            length = _path_length(t, [a, *chain[::-1], b])
            if length < limit and (best is None or length < best[0]):
                best = (length, a, chain + [b])
        if best is None:
            return merged
        _, a, nodes = best
        for node in nodes:
            t.merge_into(node, a)
        merged += 1


def refine_tree(
    tree: ShellTree,
    *,
    min_branch_shells: int = 2,
    min_branch_fraction: float = 0.005,
    merge_branch_fraction: float = 0.4,
    max_limbs: int | None = None,
    max_pruned_fraction: float = 0.05,
    max_branching: int | None = None,
) -> tuple[EditableTree, int, list[int], list[list[int]]]:
    """Apply the refinement steps; returns the edited tree, its root, branching nodes and limbs
    (each limb as node ids from its branching node out to the leaf).

    With ``max_limbs``, while the tree has more limbs than that, the side branch with the fewest
    points (at most ``max_pruned_fraction`` of them) is merged into its branching node; with
    ``max_branching``, while there are more branching nodes than that, the node and branching
    ancestor joined by the shortest trunk are merged."""
    t = EditableTree(tree)
    root = 0
    min_points = int(np.ceil(min_branch_fraction * len(tree.point_node)))
    n_pruned = _prune_noise(t, min_branch_shells, min_points)
    if n_pruned:
        t.warnings.append(f"merged {n_pruned} noise branch(es) shorter than {min_branch_shells} shells")
    _merge_root(t, root)
    # before branching nodes merge: a ghost's branching node on the trunk, once its branch is
    # gone, is a trunk node again, not a reason to merge the trunk below the chest into it
    if max_limbs is not None:
        n = len(tree.point_node)
        sizes = []
        while len(_limbs(t)[1]) > max_limbs:
            size = _prune_smallest(t, int(np.floor(max_pruned_fraction * n)))
            if size is None:
                break
            sizes.append(size)
            _merge_root(t, root)
        if sizes:
            shares = ", ".join(f"{100.0 * k / n:.1f}%" for k in sizes)
            t.warnings.append(
                f"pruned {len(sizes)} extra branch(es) to keep at most {max_limbs} limbs (smallest first: {shares} "
                "of the voxels)"
            )
    if _merge_branchings(t, merge_branch_fraction):
        # merging may leave short side branches at the merged nodes
        _prune_noise(t, min_branch_shells, min_points)
        _merge_root(t, root)
    if max_branching is not None:
        n_merged = _merge_branchings(t, merge_branch_fraction, max_branching)
        if n_merged:
            t.warnings.append(
                f"merged {n_merged} branching node(s) into their nearest, to keep at most {max_branching}"
            )
            _prune_noise(t, min_branch_shells, min_points)
            _merge_root(t, root)
    branching, limbs = _limbs(t)
    return t, root, branching, limbs
