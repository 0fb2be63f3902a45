"""Immutable data passed between stages.

Vocabulary and shapes (all lengths in millimetres, world frame right-handed):
- a *volume* is a boolean occupancy grid ``(X, Y, Z)``; voxel ``(i, j, k)`` has its centre at
  ``origin + (i, j, k) * voxel_size``;
- *points* are ``(N, 3)`` voxel centres (or any point cloud) in mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Bool, Float, Int

from .errors import EmptyVolumeError, InvalidInputError

__all__ = ["Volume", "as_points", "frozen"]


def frozen(a, dtype=None) -> np.ndarray:
    """A read-only contiguous copy of ``a`` (the caller's array is left writable)."""
    out = np.array(a, dtype=dtype, copy=True, order="C")
    out.flags.writeable = False
    return out


def as_points(points, what: str = "points") -> Float[np.ndarray, "N 3"]:
    """``points`` as a float64 ``(N, 3)`` array in mm, or nssjax's error saying what is wrong."""
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be an (N, 3) array of numbers in mm") from exc
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidInputError(f"{what} must have shape (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(pts), axis=1)))
        raise InvalidInputError(f"{what} contain NaN or infinite values ({bad} rows); remove them first")
    return pts


def _as_vec3(value, name: str, *, positive: bool) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number or 3 numbers in mm, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.repeat(arr, 3)
    if arr.shape != (3,):
        raise InvalidInputError(
            f"{name} must be a number or 3 numbers (x, y, z) in mm, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise InvalidInputError(f"{name} must be positive (mm), got {arr.tolist()}")
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Volume:
    """A voxel volume: boolean occupancy on a regular grid, in physical units.

    Args:
        occupancy: ``(X, Y, Z)`` boolean array, True where a voxel is occupied.
        voxel_size: edge length of a voxel in mm, one number or one per axis.
        origin: world position (mm) of the centre of voxel ``(0, 0, 0)``.
    """

    occupancy: Bool[np.ndarray, "X Y Z"]
    voxel_size: Float[np.ndarray, " 3"] = field(default_factory=lambda: np.full(3, 50.0))
    origin: Float[np.ndarray, " 3"] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        occ = self.occupancy
        if not isinstance(occ, np.ndarray):
            try:
                occ = np.asarray(occ)
            except Exception as exc:  # noqa: BLE001 - any failure is the caller's input
                raise InvalidInputError(
                    f"occupancy must be a 3-D boolean array, got {type(self.occupancy).__name__}"
                ) from exc
        if occ.ndim != 3:
            raise InvalidInputError(
                f"occupancy must be a 3-D boolean array (X, Y, Z), got {occ.ndim}-D with shape "
                f"{occ.shape}; for a sequence use nssjax.io.load_sequence"
            )
        if occ.dtype != np.bool_:
            raise InvalidInputError(
                f"occupancy must have dtype bool, got {occ.dtype}; threshold it first, "
                "e.g. Volume(occupancy > 0.5, ...)"
            )
        if min(occ.shape) < 1:
            raise InvalidInputError(f"occupancy must have at least one voxel, got shape {occ.shape}")
        occ = np.array(occ, dtype=bool, copy=True)
        occ.flags.writeable = False
        object.__setattr__(self, "occupancy", occ)
        object.__setattr__(self, "voxel_size", _as_vec3(self.voxel_size, "voxel_size", positive=True))
        object.__setattr__(self, "origin", _as_vec3(self.origin, "origin", positive=False))

    # -- basic properties -------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.occupancy.shape)  # type: ignore[return-value]

    @property
    def n_occupied(self) -> int:
        return int(np.count_nonzero(self.occupancy))

    @property
    def voxel_volume_mm3(self) -> float:
        return float(np.prod(self.voxel_size))

    @property
    def voxel_mm(self) -> float:
        """The largest voxel edge (mm): the one length scale the stages measure in voxels (the
        neighbourhood's radius, the ghost test's footprints, the fits' tolerances)."""
        return float(np.max(self.voxel_size))

    def indices(self) -> Int[np.ndarray, "N 3"]:
        """Grid indices of the occupied voxels, in C (x-major) order."""
        return np.argwhere(self.occupancy)

    def points(self) -> Float[np.ndarray, "N 3"]:
        """Centres (mm) of the occupied voxels, in the order of :meth:`indices`."""
        return self.origin + self.indices() * self.voxel_size

    def index_to_world(self, ijk) -> np.ndarray:
        return self.origin + np.asarray(ijk, dtype=np.float64) * self.voxel_size

    def world_to_index(self, xyz) -> np.ndarray:
        """Nearest grid index of world points (may lie outside the grid)."""
        return np.rint((np.asarray(xyz, dtype=np.float64) - self.origin) / self.voxel_size).astype(
            np.int64
        )

    @property
    def bounds(self) -> Float[np.ndarray, "2 3"]:
        """Lower and upper corner (mm) of the grid's box (voxel faces, not centres)."""
        lo = self.origin - 0.5 * self.voxel_size
        hi = self.origin + (np.asarray(self.shape) - 0.5) * self.voxel_size
        return np.stack([lo, hi])

    def require_occupied(self, minimum: int = 1, what: str = "this stage") -> None:
        n = self.n_occupied
        if n < minimum:
            raise EmptyVolumeError(
                f"volume has {n} occupied voxel(s); {what} needs at least {minimum}. Check the "
                "silhouettes / carving threshold, or use a smaller voxel size"
            )

    def cropped(self, pad: int = 1) -> Volume:
        """The smallest sub-grid holding every occupied voxel, with ``pad`` empty voxels around."""
        self.require_occupied(1, "cropping")
        idx = self.indices()
        lo = idx.min(axis=0) - pad
        hi = idx.max(axis=0) + pad + 1
        occ = np.zeros(tuple(hi - lo), dtype=bool)
        src_lo = np.maximum(lo, 0)
        src_hi = np.minimum(hi, self.shape)
        dst_lo = src_lo - lo
        dst_hi = dst_lo + (src_hi - src_lo)
        occ[dst_lo[0] : dst_hi[0], dst_lo[1] : dst_hi[1], dst_lo[2] : dst_hi[2]] = self.occupancy[
            src_lo[0] : src_hi[0], src_lo[1] : src_hi[1], src_lo[2] : src_hi[2]
        ]
        return Volume(occ, self.voxel_size, self.origin + lo * self.voxel_size)

    def __repr__(self) -> str:
        vs = "x".join(f"{v:g}" for v in self.voxel_size)
        return f"Volume(shape={self.shape}, voxel_size={vs} mm, occupied={self.n_occupied})"

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_points(
        cls,
        points,
        voxel_size=50.0,
        *,
        origin=None,
        shape=None,
        pad: int = 1,
    ) -> Volume:
        """Voxelize a point cloud: a voxel is occupied when at least one point falls in it.

        With ``origin``/``shape`` unset the grid is fitted to the points with ``pad`` empty
        voxels around them, aligned so that voxel centres lie on multiples of the voxel size.
        Points outside a given grid are dropped.
        """
        pts = as_points(points)
        vs = _as_vec3(voxel_size, "voxel_size", positive=True)
        if origin is None:
            if len(pts) == 0:
                raise EmptyVolumeError("no points given and no grid (origin, shape) to hold them")
            lo = np.floor(pts.min(axis=0) / vs + 0.5) - pad
            origin = lo * vs
        org = _as_vec3(origin, "origin", positive=False)
        idx = np.rint((pts - org) / vs).astype(np.int64)
        if shape is None:
            if len(pts) == 0:
                raise EmptyVolumeError("no points given and no shape for the grid")
            shape = tuple(int(s) for s in idx.max(axis=0) + pad + 1)
        shape = tuple(int(s) for s in shape)
        occ = np.zeros(shape, dtype=bool)
        inside = np.all((idx >= 0) & (idx < np.asarray(shape)), axis=1)
        i = idx[inside]
        occ[i[:, 0], i[:, 1], i[:, 2]] = True
        return cls(occ, vs, org)
