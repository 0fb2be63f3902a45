"""The volume's signed distance field: precomputed per frame (NumPy/SciPy), sampled in JAX.

A frame's voxel points (mm, on a lattice of spacing ``s``) are put back on their lattice, padded
by ``PAD_VOXELS`` empty voxels and the grid's shape rounded up to a multiple of ``BUCKET``. The
field is the Euclidean distance transform in mm, signed: ``edt(empty) - s / 2`` outside the
occupied voxels and ``-(edt(occupied) - s / 2)`` inside, so that it crosses zero half a voxel
beyond the boundary voxels' centres (where the carved surface is).

Under ``jit`` a field travels flat (C order) with its grid shape as data, padded to a power-of-two
number of cells: frames, sequences and clips of different extents share a compilation whenever
their largest field falls in the same power of two (per-axis shapes would compile once for
nearly every sequence). ``sample_sdf`` interpolates it trilinearly; a point beyond the grid gets
the value at the nearest grid point plus its distance to it (a smooth, never-too-small
continuation).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float
from scipy import ndimage
from scipy.spatial import cKDTree

__all__ = [
    "BUCKET", "PAD_VOXELS", "SDF", "field_cells", "grid_shape", "lattice_spacing", "sample_sdf",
    "signed_distance_grid", "stack_sdfs",
]  # fmt: skip

PAD_VOXELS = 6
"""Empty voxels added on every side of the points' bounding box."""

BUCKET = 8
"""Grid dimensions are rounded up to a multiple of this (fewer distinct shapes, fewer compilations)."""

SDF = tuple
"""A frame's field, a pytree: (flat grid (K,) mm, grid shape (3,) int with X*Y*Z <= K, origin (3,)
mm of voxel (0, 0, 0), spacing () mm)."""


def lattice_spacing(points: Float[np.ndarray, "N 3"]) -> float:
    """The spacing (mm) of points on a lattice: the median distance to the nearest other point."""
    P = np.asarray(points, dtype=np.float64)
    sub = P if len(P) <= 4000 else P[np.random.default_rng(0).choice(len(P), 4000, replace=False)]
    d, _ = cKDTree(P).query(sub, k=2)
    return float(np.median(d[:, 1]))


def _bucket(n: int) -> int:
    return int(-(-n // BUCKET) * BUCKET)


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


def field_cells(shape) -> int:
    """The flat length a field of grid ``shape`` is padded to: the next power of two."""
    n = int(np.prod(shape))
    return 1 << max(n - 1, 1).bit_length()


def stack_sdfs(
    point_sets, spacings, cells_at_least: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every frame's field, flat and stacked: grids (T, K), shapes (T, 3), origins (T, 3),
    spacings (T,), with ``K`` the power of two that holds the largest (``field_cells``). A
    ``None`` point set gives an all-far field (a frame without voxels). ``cells_at_least``: a
    smallest ``K`` (so that calls on different frames share one compilation)."""
    fields = []
    for P, s in zip(point_sets, spacings, strict=True):
        if P is None:
            fields.append((np.full((2, 2, 2), 1e4), np.zeros(3), 1.0))
        else:
            fields.append(signed_distance_grid(P, s))
    K = max(field_cells(g.shape) for g, _, _ in fields)
    if cells_at_least is not None:
        K = max(K, field_cells((int(cells_at_least),)))
    flat = np.full((len(fields), K), 1e4)
    for t, (g, _, _) in enumerate(fields):
        flat[t, : g.size] = g.reshape(-1)
    shapes = np.array([g.shape for g, _, _ in fields], dtype=np.int32)
    return flat, shapes, np.stack([o for _, o, _ in fields]), np.asarray([sp for _, _, sp in fields])


def sample_sdf(sdf: SDF, points: Float[Array, "M 3"]) -> Float[Array, " M"]:
    """The field at ``points`` (mm): trilinear inside the grid, continued by distance beyond it
    (``scipy.ndimage.map_coordinates(grid, u, order=1, mode="nearest")`` on the 3-D grid)."""
    flat, shape, origin, spacing = sdf
    dims = shape.astype(jnp.int32)
    hi = dims.astype(points.dtype) - 1.0
    u = (points - origin) / spacing
    uc = jnp.clip(u, 0.0, hi)
    beyond = jnp.sqrt(jnp.sum(((u - uc) * spacing) ** 2, -1) + 1e-6) - 1e-3
    i0 = jnp.clip(jnp.floor(uc).astype(jnp.int32), 0, dims - 2)  # every axis has >= 2 cells
    f = uc - i0.astype(points.dtype)  # in [0, 1]; 1 on the last cell
    stride = jnp.stack([dims[1] * dims[2], dims[2], jnp.ones((), jnp.int32)])
    value = jnp.zeros(points.shape[:-1], dtype=points.dtype)
    for corner in range(8):
        bit = jnp.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1], dtype=jnp.int32)
        w = jnp.prod(jnp.where(bit == 1, f, 1.0 - f), axis=-1)
        value = value + w * flat[jnp.sum((i0 + bit) * stride, axis=-1)]
    return value + beyond
