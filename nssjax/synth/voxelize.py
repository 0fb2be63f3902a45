"""Voxelization of analytic bodies, with a body-part label per occupied voxel.

A voxel is occupied when its centre lies inside the body (the "centre sampling" rule, so the
occupied volume converges to the analytic one as the voxel shrinks). Its label is the part of
the capsule it lies deepest inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..capture.carving import check_grid_size
from ..errors import InvalidInputError
from ..types import Volume
from .shapes import Capsules, segment_distance

__all__ = ["Grid", "grid_for_bounds", "voxelize_capsules"]


@dataclass(frozen=True)
class Grid:
    """A voxel grid: centre of voxel (0,0,0) at ``origin`` (mm), ``shape`` voxels of ``voxel_size``."""

    origin: tuple[float, float, float]
    shape: tuple[int, int, int]
    voxel_size: tuple[float, float, float]

    def centres(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        axes = [
            np.asarray(self.origin[d]) + np.arange(lo[d], hi[d]) * self.voxel_size[d] for d in range(3)
        ]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def _vs3(voxel_size) -> np.ndarray:
    vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,)).copy()
    if not np.all(np.isfinite(vs)) or np.any(vs <= 0):
        raise InvalidInputError(f"voxel_size must be positive mm, got {voxel_size!r}")
    return vs


_BYTES_PER_VOXEL = 12
"""What ``voxelize_capsules`` allocates a voxel: the depth (float64), two label arrays, the occupancy."""


def grid_for_bounds(bounds: Float[np.ndarray, "2 3"], voxel_size, pad: int = 2) -> Grid:
    """Smallest grid covering ``bounds`` (mm) with ``pad`` voxels around, centres on multiples
    of the voxel size (so grids of different frames share one lattice)."""
    vs = _vs3(voxel_size)
    lo = np.floor(np.asarray(bounds[0]) / vs) - pad
    hi = np.ceil(np.asarray(bounds[1]) / vs) + pad
    if not np.all(np.isfinite(np.r_[lo, hi])):
        raise InvalidInputError(f"bounds must be finite mm, got {np.asarray(bounds).tolist()}")
    check_grid_size(hi - lo + 1, vs, _BYTES_PER_VOXEL, "the synthetic body's grid")
    shape = tuple(int(s) for s in (hi - lo + 1))
    return Grid(tuple(lo * vs), shape, tuple(vs))  # type: ignore[arg-type]


def voxelize_capsules(
    capsules: Capsules, voxel_size=50.0, *, grid: Grid | None = None, pad: int = 2
) -> tuple[Volume, Int[np.ndarray, "X Y Z"]]:
    """Occupancy and labels (``-1`` empty, else an index into ``capsules.part_names``)."""
    if grid is None:
        grid = grid_for_bounds(capsules.bounds(), voxel_size, pad)
    check_grid_size(grid.shape, grid.voxel_size, _BYTES_PER_VOXEL, "the synthetic body's grid")
    vs = np.asarray(grid.voxel_size)
    org = np.asarray(grid.origin)
    best = np.full(grid.shape, np.inf)
    labels = np.full(grid.shape, -1, dtype=np.int16)
    for k in range(capsules.n):
        lo_mm = np.minimum(capsules.a[k], capsules.b[k]) - capsules.radius[k]
        hi_mm = np.maximum(capsules.a[k], capsules.b[k]) + capsules.radius[k]
        lo = np.clip(np.ceil((lo_mm - org) / vs).astype(int), 0, grid.shape)
        hi = np.clip(np.floor((hi_mm - org) / vs).astype(int) + 1, 0, grid.shape)
        if np.any(hi <= lo):
            continue
        c = grid.centres(lo, hi)
        sd = (
            segment_distance(c.reshape(-1, 3), capsules.a[k : k + 1], capsules.b[k : k + 1])[:, 0]
            - capsules.radius[k]
        ).reshape(c.shape[:3])
        # relative depth: a voxel belongs to the capsule it lies deepest inside, in radii
        depth = sd / capsules.radius[k]
        sl = tuple(slice(lo[d], hi[d]) for d in range(3))
        sub_best, sub_lab = best[sl], labels[sl]
        take = (sd <= 0) & (depth < sub_best)
        sub_best[take] = depth[take]
        sub_lab[take] = capsules.label[k]
    occ = labels >= 0
    return Volume(occ, vs, org), labels.astype(np.int8)
