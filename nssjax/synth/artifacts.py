"""An artifact model for voxel volumes: dropout, ghost voxels, shadows.

Real carving (the paper's Fig. 1) shows *shadow* voxels (the floor under the body, where a
shadow falls into every silhouette), *ghost* voxels (spurious volume that sticks to the body
where silhouettes of several views intersect) and *dropout* (holes where the segmentation
missed foreground). This perturbs a clean volume with each, labelling added voxels
``artifact`` so that the ground truth still partitions the occupied voxels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..errors import InvalidInputError
from ..types import Volume
from .skeleton import ARTIFACT_LABEL

__all__ = ["ArtifactModel"]


@dataclass(frozen=True)
class ArtifactModel:
    """Rates of each artifact.

    Args:
        dropout: probability that a surface voxel of the body is removed.
        ghost: probability that an empty voxel touching the body surface is added.
        ghost_blobs: number of ghost blobs (balls of ``ghost_blob_mm`` radius) attached to
            random surface voxels.
        shadow_layers: voxel layers of floor shadow (0 for none), on the lowest occupied layers.
        shadow_offset_mm: (x, y) displacement of the shadow's footprint from the body's.
    """

    dropout: float = 0.02
    ghost: float = 0.03
    ghost_blobs: int = 2
    ghost_blob_mm: float = 60.0
    shadow_layers: int = 1
    shadow_offset_mm: tuple[float, float] = (120.0, 80.0)

    def __post_init__(self):
        for name in ("dropout", "ghost"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InvalidInputError(f"ArtifactModel.{name} is a probability in [0, 1], got {v}")
        if self.ghost_blobs < 0 or self.shadow_layers < 0 or self.ghost_blob_mm < 0:
            raise InvalidInputError("ArtifactModel counts and sizes must not be negative")

    def apply(self, volume: Volume, labels: np.ndarray, rng: np.random.Generator) -> tuple[Volume, np.ndarray]:
        occ = volume.occupancy.copy()
        lab = labels.copy()
        if not occ.any():
            return volume, labels
        struct = ndimage.generate_binary_structure(3, 1)
        surface = occ & ~ndimage.binary_erosion(occ, struct)
        # ghosts first (they grow from the clean surface), then the shadow, then dropout
        shell = ndimage.binary_dilation(occ, struct) & ~occ
        add = shell & (rng.random(occ.shape) < self.ghost)
        surf_idx = np.argwhere(surface)
        vs = volume.voxel_size
        if self.ghost_blobs and len(surf_idx):
            grid = np.indices(occ.shape).reshape(3, -1).T
            for seed in surf_idx[rng.choice(len(surf_idx), size=self.ghost_blobs)]:
                d = np.linalg.norm((grid - seed) * vs, axis=1).reshape(occ.shape)
                add |= (d <= self.ghost_blob_mm) & ~occ
        if self.shadow_layers:
            zs = np.nonzero(occ.any(axis=(0, 1)))[0]
            z0 = zs[0]
            footprint = occ[:, :, z0 : z0 + max(3, self.shadow_layers)].any(axis=2)
            shift = np.rint(np.asarray(self.shadow_offset_mm) / vs[:2]).astype(int)
            moved = np.zeros_like(footprint)
            src = footprint[max(0, -shift[0]) : footprint.shape[0] - max(0, shift[0]),
                            max(0, -shift[1]) : footprint.shape[1] - max(0, shift[1])]  # fmt: skip
            moved[max(0, shift[0]) : max(0, shift[0]) + src.shape[0],
                  max(0, shift[1]) : max(0, shift[1]) + src.shape[1]] = src  # fmt: skip
            shadow = ndimage.binary_dilation(footprint | moved, iterations=1)
            for z in range(z0, min(z0 + self.shadow_layers, occ.shape[2])):
                add[:, :, z] |= shadow & ~occ[:, :, z]
        drop = surface & (rng.random(occ.shape) < self.dropout)
        occ = (occ & ~drop) | add
        lab[drop] = -1
        lab[add & occ] = ARTIFACT_LABEL
        return Volume(occ, volume.voxel_size, volume.origin), lab
