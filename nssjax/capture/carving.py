"""Voxel carving (shape from silhouettes) with a precomputed look-up table, in JAX.

A :class:`VoxelGrid` is the grid of a :class:`~nssjax.types.Volume` without the occupancy:
``shape`` (X, Y, Z), ``voxel_size`` (3,) mm, ``origin`` = world mm of the centre of voxel
(0, 0, 0). Voxels are ordered C-style (x-major), as ``Volume.indices`` orders them.

The *look-up table* (:class:`CarvingLUT`, built once per rig and grid) holds, per camera and
voxel, the flat index of the pixel its centre projects to (``cv2.projectPoints``, lens
distortion included; pixel = nearest pixel centre) in the concatenation of every camera's
image, or ``-1`` where the camera does not see the voxel: behind the camera, outside the
field of view, or outside the image (:meth:`Camera.sees`).

The rule: a voxel is occupied when it is seen by at least ``min_views`` cameras and at least
``k`` of the cameras that see it put it inside their silhouette (``k=None``: all of them).
Cameras that do not see a voxel neither keep nor carve it; ``min_views`` keeps voxels that
few cameras see from surviving on too little evidence (``min_views = n`` gives the strict
classic rule: outside any camera's view means empty).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import cv2
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float, Int

from ..constraints import Integer, validate
from ..errors import InvalidInputError
from ..types import Volume
from .cameras import Rig

__all__ = [
    "MAX_GRID_BYTES", "VoxelGrid", "CarveSettings", "CarvingLUT", "Carver", "carve_reference", "check_grid_size",
    "max_grid_bytes",
]  # fmt: skip

MAX_GRID_BYTES = 2e9
"""The most memory (bytes) one voxel grid may take: larger grids are refused before anything is
allocated (``check_grid_size``), with their extent and voxel size in the message. Raise it here,
or with the environment variable ``NSSJAX_MAX_GRID_BYTES`` (e.g. ``8e9``), which wins when set."""


def max_grid_bytes() -> float:
    """The grid limit in force: ``NSSJAX_MAX_GRID_BYTES`` when set, else ``MAX_GRID_BYTES``."""
    raw = os.environ.get("NSSJAX_MAX_GRID_BYTES")
    if raw is None or not raw.strip():
        return float(MAX_GRID_BYTES)
    try:
        value = float(raw)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise InvalidInputError(f"NSSJAX_MAX_GRID_BYTES must be a positive number of bytes (e.g. 8e9), got {raw!r}")
    return value


def check_grid_size(shape, voxel_size, bytes_per_voxel: float, what: str = "the voxel grid") -> None:
    """Refuse (InvalidInputError) a grid of ``shape`` voxels that would need more than
    :func:`max_grid_bytes` at ``bytes_per_voxel``; the message gives the grid's extent in mm and
    its voxel size, the usual causes of a huge grid (a voxel size in metres, bounds in metres
    read as mm, a body scaled to tens of metres) being visible there."""
    dims = np.asarray([float(s) for s in shape], dtype=np.float64)
    vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
    need = float(np.prod(dims)) * float(bytes_per_voxel)
    limit = max_grid_bytes()
    if not need <= limit:
        extent = " x ".join(f"{e:.4g}" for e in dims * vs)
        size = " x ".join(f"{int(d)}" for d in dims)
        raise InvalidInputError(
            f"{what} of {size} voxels ({extent} mm at {'/'.join(f'{v:g}' for v in np.unique(vs))} mm voxels) would "
            f"need {need / 1e9:.3g} GB, above the {limit / 1e9:.3g} GB limit: use a larger voxel size or smaller "
            "bounds (is a length in metres read as mm?), or raise the limit with NSSJAX_MAX_GRID_BYTES"
        )


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """A regular grid in world mm (see the module docstring)."""

    shape: tuple[int, int, int]
    voxel_size: Float[np.ndarray, " 3"]
    origin: Float[np.ndarray, " 3"]

    def __post_init__(self):
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 3 or min(shape) < 1:
            raise InvalidInputError(f"grid shape must be 3 positive sizes, got {self.shape}")
        vs = np.broadcast_to(np.asarray(self.voxel_size, dtype=np.float64), (3,)).copy()
        org = np.asarray(self.origin, dtype=np.float64).reshape(3).copy()
        if np.any(vs <= 0) or not np.all(np.isfinite(np.r_[vs, org])):
            raise InvalidInputError("voxel_size must be positive and origin finite (mm)")
        vs.flags.writeable = False
        org.flags.writeable = False
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "voxel_size", vs)
        object.__setattr__(self, "origin", org)

    @classmethod
    def from_bounds(cls, lower, upper, voxel_size) -> VoxelGrid:
        """The grid of voxels of ``voxel_size`` mm filling the box ``lower``..``upper`` (mm)
        (the last voxel may stick out by less than one voxel)."""
        lo = np.asarray(lower, dtype=np.float64).reshape(3)
        hi = np.asarray(upper, dtype=np.float64).reshape(3)
        vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
        if np.any(hi <= lo):
            raise InvalidInputError(f"bounds must have upper > lower, got {lo.tolist()} .. {hi.tolist()}")
        shape = np.maximum(np.ceil((hi - lo) / vs - 1e-9), 1).astype(int)
        return cls(tuple(shape.tolist()), vs, lo + vs / 2)

    @classmethod
    def of(cls, volume: Volume) -> VoxelGrid:
        return cls(volume.shape, volume.voxel_size, volume.origin)

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    def centres(self) -> Float[np.ndarray, "V 3"]:
        idx = np.indices(self.shape).reshape(3, -1).T
        return self.origin + idx * self.voxel_size

    def volume(self, occupancy: Bool[np.ndarray, " V"]) -> Volume:
        return Volume(np.asarray(occupancy, dtype=bool).reshape(self.shape), self.voxel_size, self.origin)


@dataclass(frozen=True)
class CarveSettings:
    """``k``: silhouettes that must contain a voxel (None: every camera that sees it);
    ``min_views``: cameras that must see a voxel for it to be occupied at all."""

    k: int | None = None
    min_views: int = 2

    _constraints = {"k": Integer(1, none=True, whole_floats=True), "min_views": Integer(1, whole_floats=True)}

    def __post_init__(self):
        validate(self)


def _pixel_index(uv: np.ndarray) -> np.ndarray:
    """Nearest pixel (col, row) of sub-pixel coordinates (pixel centres at integers)."""
    return np.floor(uv + 0.5).astype(np.int64)


@dataclass(frozen=True, eq=False)
class CarvingLUT:
    """Voxel -> pixel look-up table of a rig and grid (see the module docstring).

    ``index`` (C, V) int32: flat pixel index into the concatenated images, ``-1`` = unseen;
    ``offsets`` (C + 1,): where each camera's pixels start in the concatenation.
    """

    grid: VoxelGrid
    image_sizes: tuple[tuple[int, int], ...]
    index: Int[np.ndarray, "C V"]
    offsets: Int[np.ndarray, " C1"]

    @classmethod
    def build(cls, rig: Rig, grid: VoxelGrid, *, chunk: int = 1 << 20) -> CarvingLUT:
        sizes = tuple(cam.image_size for cam in rig)
        for cam in rig:
            if cam.image_size is None:
                raise InvalidInputError(
                    f"camera {cam.name!r} has no image size; set it before building the LUT"
                )
        offsets = np.concatenate([[0], np.cumsum([w * h for w, h in sizes])]).astype(np.int64)
        if offsets[-1] >= np.iinfo(np.int32).max:
            raise InvalidInputError("the rig's images together exceed 2^31 pixels")
        # the table (int32 a camera) and the voxel centres with their indices (2 x 3 x 8 bytes)
        check_grid_size(grid.shape, grid.voxel_size, 4 * len(rig) + 48, "the carving grid")
        index = np.full((len(rig), grid.n_voxels), -1, dtype=np.int32)
        centres = grid.centres()
        for start in range(0, grid.n_voxels, chunk):
            pts = centres[start : start + chunk]
            for c, cam in enumerate(rig):
                uv, seen = cam.project_visible(pts)
                col_row = _pixel_index(uv[seen])
                w = sizes[c][0]
                flat = offsets[c] + col_row[:, 1] * w + col_row[:, 0]
                sl = index[c, start : start + chunk]
                sl[seen] = flat.astype(np.int32)
        index.flags.writeable = False
        return cls(grid, sizes, index, offsets)

    @property
    def n_cameras(self) -> int:
        return self.index.shape[0]

    @property
    def n_seen(self) -> Int[np.ndarray, " V"]:
        """How many cameras see each voxel."""
        return np.count_nonzero(self.index >= 0, axis=0)

    def flatten_masks(self, masks: Sequence[np.ndarray]) -> np.ndarray:
        """Per camera masks ``(H, W)`` or ``(T, H, W)`` -> ``(T, P + 1)`` uint8, the last
        column a constant 0 that unseen voxels read."""
        if len(masks) != self.n_cameras:
            raise InvalidInputError(f"{len(masks)} silhouettes for {self.n_cameras} cameras")
        flat = []
        t = None
        for c, (m, (w, h)) in enumerate(zip(masks, self.image_sizes, strict=True)):
            m = np.asarray(m)
            if m.ndim == 2:
                m = m[None]
            if m.ndim != 3 or m.shape[1:] != (h, w):
                raise InvalidInputError(
                    f"silhouette of camera {c} has shape {m.shape}; expected (H, W) = ({h}, {w}) "
                    "or (T, H, W)"
                )
            if t is None:
                t = m.shape[0]
            elif m.shape[0] != t:
                raise InvalidInputError(f"camera {c} has {m.shape[0]} frames, camera 0 has {t}")
            flat.append(m.reshape(t, -1).astype(bool).astype(np.uint8))
        flat.append(np.zeros((t, 1), dtype=np.uint8))
        return np.concatenate(flat, axis=1)


@partial(jax.jit, static_argnames=("k", "min_views"))
def _carve_frames(masks, index, *, k: int | None, min_views: int):
    """masks (T, P + 1) uint8, index (C, V) int32 with -1 unseen -> (T, V) bool."""
    sentinel = masks.shape[1] - 1
    seen = index >= 0
    safe = jnp.where(seen, index, sentinel)
    n_seen = jnp.sum(seen, axis=0, dtype=jnp.int32)

    def one(frame):
        n_in = jnp.sum(frame[safe], axis=0, dtype=jnp.int32)
        need = n_seen if k is None else jnp.int32(k)
        return (n_in >= need) & (n_seen >= min_views)

    return jax.vmap(one)(masks)


class Carver:
    """Carves volumes from silhouettes of one rig on one grid; the LUT is built once.

    >>> carver = Carver(rig, VoxelGrid.from_bounds(lo, hi, 25.0))   # doctest: +SKIP
    >>> volumes = carver.carve(masks)   # per camera (T, H, W) -> T Volumes   # doctest: +SKIP
    """

    def __init__(
        self,
        rig: Rig,
        grid: VoxelGrid,
        settings: CarveSettings | None = None,
        *,
        lut: CarvingLUT | None = None,
        batch: int = 16,
    ):
        self.rig = rig
        self.grid = grid
        self.settings = settings or CarveSettings()
        if self.settings.k is not None and self.settings.k > len(rig):
            raise InvalidInputError(f"k={self.settings.k} exceeds the {len(rig)} cameras of the rig")
        self.lut = lut if lut is not None else CarvingLUT.build(rig, grid)
        self.batch = int(batch)
        self._index = jnp.asarray(self.lut.index, dtype=jnp.int32)

    def carve_occupancy(self, masks: Sequence[np.ndarray]) -> Bool[np.ndarray, "T V"]:
        """Flat occupancy ``(T, V)`` of T frames (see :meth:`carve`)."""
        flat = self.lut.flatten_masks(masks)
        out = []
        for s in range(0, flat.shape[0], self.batch):
            chunk = flat[s : s + self.batch]
            n = chunk.shape[0]
            if n < self.batch and flat.shape[0] > self.batch:
                # pad the last chunk so that a sequence compiles once
                chunk = np.concatenate([chunk, np.zeros((self.batch - n,) + chunk.shape[1:], chunk.dtype)])
            occ = _carve_frames(
                jnp.asarray(chunk, dtype=jnp.uint8),
                self._index,
                k=self.settings.k,
                min_views=self.settings.min_views,
            )
            out.append(np.asarray(occ)[:n])
        return np.concatenate(out, axis=0)

    def carve(self, masks: Sequence[np.ndarray]) -> Volume | list[Volume]:
        """Per camera one silhouette ``(H, W)`` -> a Volume; per camera ``(T, H, W)`` -> a list
        of T Volumes."""
        single = all(np.ndim(m) == 2 for m in masks)
        occ = self.carve_occupancy(masks)
        vols = [self.grid.volume(o) for o in occ]
        return vols[0] if single else vols


def carve_reference(
    rig: Rig,
    grid: VoxelGrid,
    masks: Sequence[np.ndarray],
    settings: CarveSettings | None = None,
) -> Bool[np.ndarray, "X Y Z"]:
    """Plain NumPy + ``cv2.projectPoints`` carving of one frame, no look-up table: the
    reference the JAX carver is tested against (same rule, see the module docstring)."""
    s = settings or CarveSettings()
    check_grid_size(grid.shape, grid.voxel_size, 64, "the carving grid")  # centres, indices and two counts
    centres = grid.centres()
    n_in = np.zeros(len(centres), dtype=np.int64)
    n_seen = np.zeros(len(centres), dtype=np.int64)
    for cam, mask in zip(rig, masks, strict=True):
        mask = np.asarray(mask, dtype=bool)
        w, h = cam.image_size
        if mask.shape != (h, w):
            raise InvalidInputError(f"silhouette of {cam.name} is {mask.shape}, expected {(h, w)}")
        # every voxel projected by OpenCV (the LUT projects only those in the field of view)
        if cam._opencv_k:
            uv, _ = cv2.projectPoints(centres, cam.rvec, cam.tvec, cam.K, cam.dist)
            uv = uv.reshape(-1, 2)
        else:
            uv = cam.project(centres)
        seen = cam._front_and_fov(cam.to_camera(centres)) & cam.in_image(uv)
        uv = uv[seen]
        cr = _pixel_index(uv)
        inside = np.zeros(len(centres), dtype=bool)
        inside[seen] = mask[cr[:, 1], cr[:, 0]]
        n_in += inside
        n_seen += seen
    need = n_seen if s.k is None else s.k
    occ = (n_in >= need) & (n_seen >= s.min_views)
    return occ.reshape(grid.shape)
