"""Baselines for the skeleton curve: the same volumes through off-the-shelf skeletonization.

- :func:`skeletonize_volume`: 3-D thinning (scikit-image, Lee's method), voxels -> graph;
- :func:`teasar_volume`: TEASAR (kimimaro);

both return a :class:`CurveGraph` (nodes in mm, edges), which
:func:`nssjax.evaluation.score_curve` scores like an NSS skeleton curve. The optional packages
come with ``pip install 'nssjax[experiments]'``.
"""

from ._optional import MissingDependencyError
from .graph import CurveGraph, curve_graph, voxel_adjacency, voxel_curve_graph
from .skeletonize import skeletonize_volume, thin_volume
from .teasar import teasar_volume

__all__ = [
    "CurveGraph", "MissingDependencyError", "curve_graph", "skeletonize_volume", "teasar_volume", "thin_volume",
    "voxel_adjacency", "voxel_curve_graph",
]  # fmt: skip
