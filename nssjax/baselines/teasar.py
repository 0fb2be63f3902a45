"""Baseline skeleton curve by TEASAR [Sato00], as kimimaro implements it for voxel volumes.

TEASAR roots a tree at the voxel farthest from an arbitrary start, then repeatedly traces the
cheapest path (under a penalty that grows towards the surface, from the distance-to-boundary
field) from the farthest voxel not yet explained to the tree, and invalidates a ball of radius
``scale * DBF + const`` around each new path. Its parameters are lengths, here given in voxel
edges and converted to mm.

[Sato00] M. Sato, I. Bitter, M. A. Bender, A. E. Kaufman, M. Nakajima, "TEASAR: tree-structure
extraction algorithm for accurate and robust skeletons", Pacific Graphics 2000.
"""

from __future__ import annotations

import numpy as np

from ..types import Volume
from ._optional import require
from .graph import CurveGraph, curve_graph

__all__ = ["teasar_volume"]


def teasar_volume(
    volume: Volume,
    *,
    scale: float = 1.5,
    const_voxels: float = 4.0,
    pdrf_scale: float = 100_000.0,
    pdrf_exponent: int = 4,
    min_spur_voxels: float = 0.0,
) -> CurveGraph:
    """The TEASAR skeleton of ``volume`` (kimimaro), as a curve graph in mm.

    Args:
        volume: the occupancy; every connected component gets its own tree.
        scale: the invalidation ball's radius per mm of distance to the boundary.
        const_voxels: the invalidation ball's constant part, in voxel edges (the largest of
            ``volume.voxel_size``). The default 4 (with ``scale`` 1.5) is the smallest that
            leaves no extra branches on the synthetic body at 25 mm (waving, frames 0/20/40;
            2 leaves four extra branches of 110-150 mm there); 6 loses a limb at 50 mm.
        pdrf_scale, pdrf_exponent: the penalty field, ``pdrf_scale * (1 - DBF / max DBF) **
            pdrf_exponent`` (dimensionless; kimimaro's defaults).
        min_spur_voxels: spurs shorter than this many voxel edges are pruned afterwards, as in
            :func:`~nssjax.baselines.skeletonize_volume` (0: none; TEASAR's ball already
            suppresses most).

    Raises:
        EmptyVolumeError: the volume has no occupied voxel.
        MissingDependencyError: kimimaro is not installed.
    """
    volume.require_occupied(1, "skeletonization")
    kimimaro = require("kimimaro", "kimimaro", "teasar_volume")
    vox = float(volume.voxel_size.max())
    params = {
        "scale": float(scale),
        "const": float(const_voxels) * vox,
        "pdrf_scale": float(pdrf_scale),
        "pdrf_exponent": int(pdrf_exponent),
        # soma (cell body) handling is for neurons: off
        "soma_detection_threshold": np.inf,
        "soma_acceptance_threshold": np.inf,
    }
    skels = kimimaro.skeletonize(
        volume.occupancy.astype(np.uint8),
        teasar_params=params,
        anisotropy=tuple(float(v) for v in volume.voxel_size),
        dust_threshold=0,
        fix_branching=True,
        fix_borders=True,
        progress=False,
        parallel=1,
    )
    nodes, edges, offset = [], [], 0
    for skel in skels.values():  # vertices are index * anisotropy (mm from voxel (0, 0, 0))
        nodes.append(volume.origin + np.asarray(skel.vertices, dtype=np.float64))
        edges.append(np.asarray(skel.edges, dtype=np.int64).reshape(-1, 2) + offset)
        offset += len(skel.vertices)
    if not nodes:
        return CurveGraph(np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64), ("kimimaro returned no skeleton",))
    return curve_graph(np.concatenate(nodes), np.concatenate(edges), min_spur_mm=float(min_spur_voxels) * vox)
