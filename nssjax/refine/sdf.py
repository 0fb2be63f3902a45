"""The volume's signed distance field: precomputed per frame (NumPy/SciPy), sampled in JAX.

A frame's voxel points (mm, on a lattice of spacing ``s``) are put back on their lattice, padded
by ``PAD_VOXELS`` empty voxels and the grid's shape rounded up to a multiple of ``BUCKET`` (so
that frames, and a sequence's frames stacked, share a compilation). The field is the Euclidean
distance transform in mm, signed: ``edt(empty) - s / 2`` outside the occupied voxels and
``-(edt(occupied) - s / 2)`` inside, so that it crosses zero half a voxel beyond the boundary
voxels' centres (where the carved surface is). ``sample_sdf`` interpolates it trilinearly
(``jax.scipy.ndimage.map_coordinates``, order 1); a point beyond the grid gets the value at the
nearest grid point plus its distance to it (a smooth, never-too-small continuation).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float
from scipy import ndimage
from scipy.spatial import cKDTree

from ..buckets import round_up

__all__ = ["BUCKET", "PAD_VOXELS", "SDF", "lattice_spacing", "sample_sdf", "signed_distance_grid", "stack_sdfs"]

PAD_VOXELS = 6
"""Empty voxels added on every side of the points' bounding box."""

BUCKET = 8
"""Grid dimensions are rounded up to a multiple of this (fewer distinct shapes, fewer compilations)."""

SDF = tuple
"""A frame's field, a pytree: (grid (X, Y, Z) mm, origin (3,) mm of voxel (0, 0, 0), spacing () mm)."""


def lattice_spacing(points: Float[np.ndarray, "N 3"]) -> float:
    """The spacing (mm) of points on a lattice: the median distance to the nearest other point."""
    P = np.asarray(points, dtype=np.float64)
    sub = P if len(P) <= 4000 else P[np.random.default_rng(0).choice(len(P), 4000, replace=False)]
    d, _ = cKDTree(P).query(sub, k=2)
    return float(np.median(d[:, 1]))


def _bucket(n: int) -> int:
    return round_up(n, BUCKET)


def signed_distance_grid(
    points: Float[np.ndarray, "N 3"], spacing: float | None = None, shape: tuple[int, int, int] | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """(grid, origin, spacing) of the points' signed distance field; ``shape`` (at least the
    bucketed size of these points) fixes the grid's size, e.g. to a sequence's largest."""
    P = np.asarray(points, dtype=np.float64)
    s = float(spacing) if spacing is not None else lattice_spacing(P)
    lo = P.min(0)
    ijk = np.rint((P - lo) / s).astype(np.int64)
    need = tuple(_bucket(int(m) + 1 + 2 * PAD_VOXELS) for m in ijk.max(0))
    if shape is None:
        shape = need
    if any(a < b for a, b in zip(shape, need, strict=True)):
        raise ValueError(f"signed_distance_grid: shape {shape} smaller than the points need, {need}")
    occ = np.zeros(shape, dtype=bool)
    ijk = ijk + PAD_VOXELS
    occ[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    out = ndimage.distance_transform_edt(~occ, sampling=s) - 0.5 * s
    inside = ndimage.distance_transform_edt(occ, sampling=s) - 0.5 * s
    grid = np.where(occ, -inside, out)
    return grid, lo - PAD_VOXELS * s, s


def grid_shape(points: Float[np.ndarray, "N 3"], spacing: float) -> tuple[int, int, int]:
    """The bucketed grid shape ``signed_distance_grid`` would use for these points."""
    P = np.asarray(points, dtype=np.float64)
    m = np.rint((P - P.min(0)) / spacing).astype(np.int64).max(0)
    return tuple(_bucket(int(k) + 1 + 2 * PAD_VOXELS) for k in m)


def stack_sdfs(point_sets, spacings, at_least=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every frame's field on one common (largest) grid shape, stacked: (T, X, Y, Z), (T, 3), (T,).
    A ``None`` point set gives an all-far field (a frame without voxels). ``at_least``: a
    smallest shape (so that calls on different frames share one compilation)."""
    shapes = [grid_shape(P, s) for P, s in zip(point_sets, spacings, strict=True) if P is not None]
    if at_least is not None:
        shapes.append(tuple(int(d) for d in at_least))
    shape = tuple(int(max(d)) for d in zip(*shapes, strict=True))
    grids, origins, ss = [], [], []
    for P, s in zip(point_sets, spacings, strict=True):
        if P is None:
            grids.append(np.full(shape, 1e4))
            origins.append(np.zeros(3))
            ss.append(1.0)
            continue
        g, o, sp = signed_distance_grid(P, s, shape)
        grids.append(g)
        origins.append(o)
        ss.append(sp)
    return np.stack(grids), np.stack(origins), np.asarray(ss)


def sample_sdf(sdf: SDF, points: Float[Array, "M 3"]) -> Float[Array, " M"]:
    """The field at ``points`` (mm): trilinear inside the grid, continued by distance beyond it."""
    from jax.scipy.ndimage import map_coordinates

    grid, origin, spacing = sdf
    hi = jnp.asarray(grid.shape, dtype=points.dtype) - 1.0
    u = (points - origin) / spacing
    uc = jnp.clip(u, 0.0, hi)
    beyond = jnp.sqrt(jnp.sum(((u - uc) * spacing) ** 2, -1) + 1e-6) - 1e-3
    return map_coordinates(grid, list(uc.T), order=1, mode="nearest") + beyond
