"""Nonlinear spherical shells: shells, clustering, principal-curve tree, refinement, Shepard."""

from .clustering import clusters_within_shells, graph_pairs, sweep_and_prune_pairs
from .nss import NSSConfig, nss_skeleton
from .prune import LimbCurve, SkeletonCurve, refine_tree
from .shells import Shells, shell_partition
from .shepard import shepard, shepard_reference
from .tree import ShellTree, principal_curve_tree

__all__ = [
    "LimbCurve", "NSSConfig", "ShellTree", "Shells", "SkeletonCurve", "clusters_within_shells", "graph_pairs",
    "nss_skeleton", "principal_curve_tree", "refine_tree", "shell_partition", "shepard", "shepard_reference",
    "sweep_and_prune_pairs",
]  # fmt: skip
