"""Baseline skeleton curve by 3-D thinning: scikit-image's ``skeletonize`` [Lee94] of the voxel
occupancy, turned into a :class:`~nssjax.baselines.graph.CurveGraph`.

[Lee94] T.-C. Lee, R. L. Kashyap, C.-N. Chu, "Building skeleton models via 3-D medial
surface/axis thinning algorithms", CVGIP: Graphical Models and Image Processing 56(6), 1994.
"""

from __future__ import annotations

import numpy as np

from ..types import Volume
from ._optional import require
from .graph import CurveGraph, voxel_curve_graph

__all__ = ["skeletonize_volume", "thin_volume"]


def thin_volume(volume: Volume) -> np.ndarray:
    """Grid indices ``(M, 3)`` of the voxels of ``volume``'s 3-D thinning (one voxel thick)."""
    volume.require_occupied(1, "skeletonization")
    morphology = require("skimage.morphology", "scikit-image", "skeletonize_volume")
    # skeletonize() thins 3-D arrays by Lee's method (skeletonize_3d is deprecated since
    # scikit-image 0.23); it pads the grid itself, so voxels on its faces are thinned too
    return np.argwhere(morphology.skeletonize(volume.occupancy, method="lee"))


def skeletonize_volume(volume: Volume, *, min_spur_voxels: float = 2.0) -> CurveGraph:
    """The skeleton curve of ``volume`` by 3-D thinning, as a curve graph in mm.

    Args:
        volume: the occupancy to thin.
        min_spur_voxels: spurs (end-to-junction branches) shorter than this many voxel edges
            (the largest of ``volume.voxel_size``) are pruned, shortest first; 0 keeps every
            branch of the thinning.

    Raises:
        EmptyVolumeError: the volume has no occupied voxel.
        MissingDependencyError: scikit-image is not installed.
    """
    ijk = thin_volume(volume)
    return voxel_curve_graph(
        ijk, volume.voxel_size, volume.origin, min_spur_mm=float(min_spur_voxels) * float(volume.voxel_size.max())
    )
