"""Nonlinear spherical shells end to end: intrinsic points -> skeleton curve.

Shells around the intrinsic mean, clusters per shell, the principal-curve tree, refinement,
and Shepard's interpolation of every node back into the volume (Chu et al., steps 3-5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from ..constraints import Integer, OneOf, Real, validate
from ..errors import InvalidInputError
from ..manifold.isomap import Embedding
from ..manifold.neighbours import Graph
from ..types import frozen
from .clustering import graph_pairs, sweep_and_prune_pairs
from .prune import LimbCurve, SkeletonCurve, refine_tree
from .shells import ShellRule, shell_partition
from .shepard import shepard
from .tree import ShellTree, principal_curve_tree

__all__ = ["NSSConfig", "nss_skeleton"]

Clustering = Literal["sweep_and_prune", "graph", "both"]


@dataclass(frozen=True)
class NSSConfig:
    """Settings of the NSS stage.

    Args:
        n_shells: number of concentric shells (the paper: 25).
        shell_rule: ``"equal_width"`` (the paper's) or ``"equal_count"``.
        clustering: ``"sweep_and_prune"`` (the paper's boxes in intrinsic space), ``"graph"`` (the
            default: components of the voxel graph within a shell; as accurate, half the time) or
            ``"both"`` (pairs from either). Measured: experiments/results/design_notes.md, "NSSConfig".
        box_scale: box half-size = ``box_scale`` x the neighbourhood radius / 2 (graph neighbours' boxes overlap at 1).
        min_shell_width_scale: shells are at least this many neighbourhood radii thick (fewer for a small body).
        max_gap: shells a cluster may skip inward to find its parent.
        max_loop_shells: clusters closing a loop this short (in shells) merge; longer loops (touching limbs) break.
        min_branch_shells: leaf branches spanning fewer shells are noise.
        min_branch_fraction: leaf branches with fewer than this fraction of the points are noise.
        merge_branch_fraction: branching nodes joined by a trunk under this fraction of the median limb length are one.
        max_limbs: at most this many limbs: the smallest side branch is merged into its branching
            node while there are more (None, the default: as many as the volume shows; ``nssjax.run``'s
            retry sets 5, ``Config.retry_topology``).
        max_pruned_fraction: side branches with more of the points are real limbs, never pruned for ``max_limbs``.
        max_branching: at most this many branching nodes: the pair (a node and its nearest branching
            ancestor) joined by the shortest trunk, however long, is merged while there are more (None,
            the default: only ``merge_branch_fraction`` merges; the retry sets 2, a chest and a pelvis).
        shepard_power, shepard_k: inverse-distance power and number of nearest points.
        extend_tips: add a tip node at each limb's extremity: its voxels geodesically farthest from the
            limb's start (no graph: along the direction from ``tip_direction_nodes`` nodes back to the leaf).
    """

    n_shells: int = 25
    shell_rule: ShellRule = "equal_width"
    clustering: Clustering = "graph"
    box_scale: float = 1.0
    min_shell_width_scale: float = 0.5
    max_gap: int = 2
    max_loop_shells: int = 3
    min_branch_shells: int = 2
    min_branch_fraction: float = 0.005
    merge_branch_fraction: float = 0.4
    max_limbs: int | None = None
    max_pruned_fraction: float = 0.05
    max_branching: int | None = None
    shepard_power: float = 2.0
    shepard_k: int = 16
    extend_tips: bool = True
    tip_direction_nodes: int = 3

    _constraints = {
        "n_shells": Integer(2, whole_floats=True),
        "shell_rule": OneOf("equal_width", "equal_count"),
        "clustering": OneOf("sweep_and_prune", "graph", "both"),
        "min_shell_width_scale": Real(0.0),
        "box_scale": Real(0.0, lo_open=True),
        "tip_direction_nodes": Integer(1, whole_floats=True),
        "merge_branch_fraction": Real(0.0, 1.0, hi_open=True),
        "max_gap": Integer(0, whole_floats=True),
        "max_loop_shells": Integer(0, whole_floats=True),
        "min_branch_shells": Integer(0, whole_floats=True),
        "min_branch_fraction": Real(0.0, 1.0, hi_open=True),
        "max_limbs": Integer(1, none=True),
        "max_branching": Integer(1, none=True),
        "max_pruned_fraction": Real(0.0, 1.0, hi_open=True),
        "shepard_power": Real(0.0, lo_open=True),
        "shepard_k": Integer(1, whole_floats=True),
    }

    def __post_init__(self):
        validate(self)


def _junction(a: int, c: int, point_node, X, neighbours: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """Where limb node ``c`` meets its branching node ``a``: the mean of ``a``'s points that are
    graph neighbours of ``c``'s points (the limb's root on the torso: shoulder, hip)."""
    nb, ok = neighbours, mask
    in_a = np.flatnonzero(point_node == a)
    if len(in_a) == 0:
        return None
    nbr = nb[in_a]
    touch = np.any(ok[in_a] & (point_node[np.clip(nbr, 0, len(point_node) - 1)] == c), axis=1)
    return X[in_a[touch]].mean(axis=0) if np.any(touch) else None


def _tip(limb, point_node, X, Y, E, neighbours, mask, weights, tol, back):
    """A limb's extremity: its voxels geodesically farthest from where it leaves the body.

    A leaf node is the mean of a cluster, about a shell width short of the extremity; the
    farthest voxels from the limb's first node (Dijkstra inside the limb's voxels) are the head
    top, fingertips and toes. Without a graph, the farthest voxels along the curve's end
    direction (``back`` nodes to the leaf) stand in.
    """
    members = np.flatnonzero(np.isin(point_node, limb[1:]))
    if len(members) == 0:
        return None
    end = np.flatnonzero(np.isin(point_node, limb[-2:] if len(limb) > 2 else limb[-1:]))
    if neighbours is not None and mask is not None and weights is not None:
        local = np.full(len(X), -1, dtype=np.int64)
        local[members] = np.arange(len(members))
        nb = np.asarray(neighbours)[members]
        ok = np.asarray(mask)[members] & (local[nb] >= 0)
        rows = np.repeat(np.arange(len(members)), nb.shape[1])[ok.ravel()]
        cols = local[nb].ravel()[ok.ravel()]
        w = np.asarray(weights)[members].ravel()[ok.ravel()]
        adj = sp.csr_matrix((w, (rows, cols)), shape=(len(members), len(members)))
        base = local[np.flatnonzero(point_node == limb[1])]
        d = dijkstra(adj, directed=False, indices=base, min_only=True)
        if np.isfinite(d).any():
            far = members[d >= np.max(np.where(np.isfinite(d), d, -np.inf)) - tol]
            return _snap(far, X, Y)
    leaf, prev = limb[-1], limb[max(0, len(limb) - 1 - back)]
    v = E[leaf] - E[prev]
    if len(end) == 0 or np.linalg.norm(v) < 1e-9:
        return None
    proj = (X[end] - E[leaf]) @ (v / np.linalg.norm(v))
    far = end[proj >= proj.max() - tol]
    return _snap(far, X, Y)


def _snap(far, X, Y):
    """The voxel of ``far`` nearest their mean: a tip that lies in the volume."""
    k = far[np.argmin(np.linalg.norm(X[far] - X[far].mean(axis=0), axis=1))]
    return X[k], Y[k], far


def nss_skeleton(
    graph: Graph, embedding: Embedding, config: NSSConfig | None = None, *, dtype=None
) -> tuple[ShellTree, SkeletonCurve]:
    """The shell tree and skeleton curve of a neighbourhood graph's points and their Isomap
    embedding (Chu et al., steps 3-5): spherical shells in the intrinsic space, clusters of each
    shell's points, the principal-curve tree through them, pruned into the skeleton curve, and
    the curve's nodes mapped back into the volume by Shepard interpolation.

    ``embedding`` must be the graph's (``isomap(graph)``: its coordinates in the graph's point
    order). The graph's neighbourhood radius (``Graph.neighbourhood_mm``, sqrt(3) x voxel for 26
    neighbours) is the scale of the sweep-and-prune boxes and of the thinnest shell; its
    neighbour lists serve the ``"graph"`` clustering and place the limbs' tips geodesically.
    """
    cfg = config or NSSConfig()
    if not isinstance(cfg, NSSConfig):
        raise InvalidInputError(f"config must be an NSSConfig, got {type(cfg).__name__}")
    X = np.asarray(graph.points, dtype=np.float64)
    Y = np.asarray(embedding.coords, dtype=np.float64)
    if X.shape != Y.shape or X.ndim != 2 or X.shape[1] != 3:
        raise InvalidInputError(
            f"the embedding must be the graph's: (N, 3) coordinates for its {len(X)} points, got {Y.shape}"
        )
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise InvalidInputError("points or intrinsic coordinates contain NaN or infinite values")
    r = graph.neighbourhood_mm
    shells, extra = _shells(Y, r, cfg)
    tree = principal_curve_tree(
        Y, shells, _cluster_pairs(Y, graph, r, cfg), max_gap=cfg.max_gap, max_loop_shells=cfg.max_loop_shells
    )
    return tree, _curve(tree, shells, X, Y, graph, r, cfg, dtype, extra)


def _shells(Y: np.ndarray, neighbourhood_mm: float, cfg: NSSConfig):
    """The spherical shells: fewer than ``cfg.n_shells`` for a small body, since shells thinner
    than the neighbourhood scale break a limb's cross-section into pieces."""
    r_max = float(np.linalg.norm(Y - Y.mean(axis=0), axis=1).max())
    min_width = cfg.min_shell_width_scale * float(neighbourhood_mm)
    n_shells = int(min(cfg.n_shells, max(2, np.floor(r_max / max(min_width, 1e-12)))))
    extra: list[str] = []
    if n_shells < cfg.n_shells:
        extra.append(
            f"used {n_shells} shells instead of {cfg.n_shells}: the body's intrinsic radius ({r_max:.0f} mm) "
            f"allows no more shells of at least {min_width:.0f} mm"
        )
    return shell_partition(Y, n_shells, cfg.shell_rule), extra


def _cluster_pairs(Y: np.ndarray, graph: Graph, neighbourhood_mm: float, cfg: NSSConfig) -> np.ndarray:
    """Point pairs that join a shell's clusters: graph edges and/or sweep-and-prune box overlaps."""
    pairs = []
    if cfg.clustering in ("graph", "both"):
        pairs.append(graph_pairs(graph.neighbours, graph.mask))
    if cfg.clustering in ("sweep_and_prune", "both"):
        pairs.append(sweep_and_prune_pairs(Y, 0.5 * cfg.box_scale * float(neighbourhood_mm)))
    return np.unique(np.concatenate(pairs), axis=0)


def _curve(tree, shells, X, Y, graph: Graph, neighbourhood_mm: float, cfg: NSSConfig, dtype, extra) -> SkeletonCurve:
    """The pruned tree as a skeleton curve, its nodes in the volume (Shepard), tips extended."""
    t, root, branching, limbs = refine_tree(
        tree,
        min_branch_shells=cfg.min_branch_shells,
        min_branch_fraction=cfg.min_branch_fraction,
        merge_branch_fraction=cfg.merge_branch_fraction,
        max_limbs=cfg.max_limbs,
        max_pruned_fraction=cfg.max_pruned_fraction,
        max_branching=cfg.max_branching,
    )
    alive = np.flatnonzero(t.alive)
    new_id = np.full(len(t.alive), -1, dtype=np.int64)
    new_id[alive] = np.arange(len(alive))
    members = [t.members[i] for i in alive]
    # node positions in intrinsic space: the mean of their (merged) points
    Yn = np.array([Y[m].mean(axis=0) if len(m) else t.intrinsic[i] for i, m in zip(alive, members, strict=True)])
    parent = np.where(t.parent[alive] >= 0, new_id[np.maximum(t.parent[alive], 0)], -1)
    shell = t.shell[alive]
    point_node = np.full(len(X), -1, dtype=np.int64)
    for k, m in enumerate(members):
        point_node[m] = k
    tips = np.zeros(len(alive), dtype=bool)
    limb_nodes = [[int(new_id[i]) for i in limb] for limb in limbs]
    kw = {} if dtype is None else {"dtype": dtype}
    E = np.asarray(shepard(Yn, Y, X, power=cfg.shepard_power, k=cfg.shepard_k, **kw), dtype=np.float64)
    via = [np.zeros((0, 3)) for _ in range(len(E))]
    nb, ok = np.asarray(graph.neighbours), np.asarray(graph.mask)  # to the host once, not once per limb
    for limb in limb_nodes:
        j = _junction(limb[0], limb[1], point_node, X, nb, ok)
        if j is not None:
            via[limb[1]] = j[None]
    if cfg.extend_tips:
        tol = 0.5 * float(neighbourhood_mm) / np.sqrt(3.0)
        new_nodes = [
            _tip(limb, point_node, X, Y, E, graph.neighbours, graph.mask, graph.weights, tol, cfg.tip_direction_nodes)
            for limb in limb_nodes
        ]
        new_nodes = [
            None if n is None else (n[0], n[1], int(np.round(np.median(shells.index[n[2]])))) for n in new_nodes
        ]
        for limb, node in zip(limb_nodes, new_nodes, strict=True):
            if node is None:
                continue
            E = np.vstack([E, node[0][None]])
            Yn = np.vstack([Yn, node[1][None]])
            parent = np.append(parent, limb[-1])
            shell = np.append(shell, node[2])
            tips = np.append(tips, True)
            via.append(np.zeros((0, 3)))
            limb.append(len(parent) - 1)
    branch = np.full(len(parent), -1, dtype=np.int64)
    limb_curves = []
    for j, limb in enumerate(limb_nodes):
        attach, nodes = limb[0], tuple(limb[1:])
        branch[list(nodes)] = j
        path = E[[attach, *nodes]]
        limb_curves.append(LimbCurve(nodes, attach, float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())))
    return SkeletonCurve(
        euclidean=E,
        intrinsic=Yn,
        parent=parent.astype(np.int64),
        shell=shell.astype(np.int64),
        branch=branch,
        point_node=point_node,
        root=int(new_id[root]),
        branching=tuple(int(new_id[b]) for b in branching),
        limbs=tuple(limb_curves),
        tips=tips,
        warnings=tuple(extra + t.warnings),
        via=tuple(frozen(v, np.float64) for v in via),
    )
