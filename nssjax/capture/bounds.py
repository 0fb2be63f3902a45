"""Capture bounds found automatically: where the cameras' silhouette cones meet.

:func:`auto_bounds` needs only the rig and a few frames' silhouettes (per camera ``(H, W)`` or
``(T, H, W)`` bool, at the cameras' image sizes). It

1. derives a *search region* from the rig alone: the point where the cameras' optical axes
   pass closest (least squares), +- the largest camera distance from it, cut to the voxels
   that at least ``min_views`` cameras see (the intersection of the view frusta);
2. carves the silhouettes there on a coarse grid (``voxel_mm``, default 100 mm), each
   silhouette first dilated by a coarse voxel's projected half-diagonal so that a voxel
   touching a thin limb survives; a voxel is kept when ``min_views`` silhouettes contain it;
3. keeps the 26-connected components of the union over the frames (:func:`scipy.ndimage.label`)
   that have at least :data:`KEEP_SHARE` of the largest one's voxels (everyone in a capture of
   several people; specks and small ghosts left out) and returns their box grown by ``margin_mm``
   on every side.

Bounds are ``(lower, upper)``, world mm, each ``(3,)``; :class:`~nssjax.capture.VoxelGrid`
``.from_bounds(lower, upper, voxel_mm)`` turns them into a grid.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from jaxtyping import Float
from scipy import ndimage as ndi

from ..errors import InvalidInputError
from .cameras import Camera, Rig
from .carving import Carver, CarveSettings, VoxelGrid

__all__ = ["auto_bounds", "search_region"]

_MAX_SEARCH_VOXELS = 4_000_000

KEEP_SHARE = 0.25
"""A blob of the coarse carving counts (is inside the bounds) when it has at least this share of the
largest blob's voxels: a second person does (a child's volume is about a quarter of an adult's), a
speck of noise does not. Stated, not fitted on data (issue 26: before, only the largest blob counted)."""


def _axis_meeting_point(rig: Rig) -> np.ndarray:
    """The point closest (least squares) to every camera's optical axis."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for cam in rig:
        d = cam.R[2]  # the optical axis in world coordinates
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ cam.center
    if np.linalg.cond(A) > 1e8:
        raise InvalidInputError(
            "the cameras' optical axes are (nearly) parallel, so the rig alone does not say where "
            "they look; pass bounds by hand"
        )
    return np.linalg.solve(A, b)


def search_region(rig: Rig) -> tuple[Float[np.ndarray, " 3"], Float[np.ndarray, " 3"]]:
    """``(lower, upper)`` mm: a cube around the point where the optical axes pass closest,
    +- the largest camera distance from that point (the rig alone decides)."""
    if len(rig) < 2:
        raise InvalidInputError(f"silhouette cones need at least 2 cameras to meet, the rig has {len(rig)}")
    centre = _axis_meeting_point(rig)
    radius = max(float(np.linalg.norm(cam.center - centre)) for cam in rig)
    return centre - radius, centre + radius


def _scaled_camera(cam: Camera, factor: float, size: tuple[int, int]) -> Camera:
    """The camera whose image is this one's resized by ``factor`` (pixel centres at integers:
    ``u' = (u + 0.5) factor - 0.5``); distortion is in normalized coordinates and stays."""
    w, h = cam.image_size
    sx, sy = size[0] / w, size[1] / h
    K = cam.K.copy()
    K[0] *= sx
    K[1] *= sy
    K[0, 2] += 0.5 * sx - 0.5
    K[1, 2] += 0.5 * sy - 0.5
    return Camera(K, cam.dist, cam.rvec, cam.tvec, size, cam.name)


def scaled_rig(rig: Rig, factor: float) -> Rig:
    """Every camera of ``rig`` for images resized by ``factor`` (each size rounded)."""
    cams = []
    for cam in rig:
        w, h = cam._size()
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        cams.append(_scaled_camera(cam, factor, size))
    return Rig(tuple(cams))


def _as_frames(masks_per_camera, rig: Rig) -> list[np.ndarray]:
    if len(masks_per_camera) != len(rig):
        raise InvalidInputError(f"{len(masks_per_camera)} mask stacks for the rig's {len(rig)} cameras")
    out = []
    t = None
    for cam, m in zip(rig, masks_per_camera, strict=True):
        m = np.asarray(m)
        if m.ndim == 2:
            m = m[None]
        w, h = cam._size()
        if m.ndim != 3 or m.shape[1:] != (h, w):
            raise InvalidInputError(
                f"masks of camera {cam.name!r} have shape {m.shape}; expected (T, {h}, {w}) or ({h}, {w})"
            )
        if t is not None and m.shape[0] != t:
            raise InvalidInputError(f"camera {cam.name!r} has {m.shape[0]} masks, the first camera {t}")
        t = m.shape[0]
        out.append(m.astype(bool))
    if t == 0:
        raise InvalidInputError("auto_bounds needs at least one frame of silhouettes")
    return out


def auto_bounds(
    rig: Rig,
    masks_per_camera: Sequence[np.ndarray],
    *,
    voxel_mm: float = 100.0,
    margin_mm: float = 300.0,
    min_views: int | None = None,
) -> tuple[Float[np.ndarray, " 3"], Float[np.ndarray, " 3"]]:
    """``(lower, upper)`` world mm around the blobs where the silhouette cones meet (every blob
    of at least :data:`KEEP_SHARE` of the largest one's size: everyone in the capture).

    Args:
        rig: the cameras, image sizes set.
        masks_per_camera: per camera a silhouette ``(H, W)`` or a few frames ``(T, H, W)``.
        voxel_mm: edge of the coarse carving voxels.
        margin_mm: grown on every side of the blob's box.
        min_views: silhouettes that must contain a voxel (None: all cameras but one, at least 2).

    Raises:
        InvalidInputError: bad arguments, or no voxel where ``min_views`` cones meet.
    """
    if not voxel_mm > 0 or not margin_mm >= 0:
        raise InvalidInputError(f"voxel_mm must be > 0 and margin_mm >= 0, got {voxel_mm}, {margin_mm}")
    n = len(rig)
    if min_views is None:
        min_views = max(2, n - 1)
    if not 2 <= min_views <= n:
        raise InvalidInputError(f"min_views must be between 2 and the {n} cameras, got {min_views}")
    masks = _as_frames(masks_per_camera, rig)
    lo, hi = search_region(rig)
    voxel = float(voxel_mm)
    while np.prod(np.ceil((hi - lo) / voxel)) > _MAX_SEARCH_VOXELS:
        voxel *= 1.25
    grid = VoxelGrid.from_bounds(lo, hi, voxel)
    centre = (lo + hi) / 2
    # a coarse voxel's projected half-diagonal, at the search centre's depth, in full pixels;
    # masks are carved at a resolution where that is a few pixels (cheap, same result).
    small_masks, small_cams = [], []
    for cam, m in zip(rig, masks, strict=True):
        depth = max(float(cam.to_camera(centre[None])[0, 2]), voxel)
        reach = 0.87 * voxel * float(cam.K[0, 0]) / depth
        factor = min(1.0, 4.0 / max(reach, 1e-9))
        w, h = cam.image_size
        size = (max(8, round(w * factor)), max(8, round(h * factor)))
        small = np.stack([cv2.resize(f.astype(np.uint8), size, interpolation=cv2.INTER_AREA) > 0 for f in m])
        r = max(1, int(np.ceil(reach * size[0] / w)))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        small_masks.append(np.stack([cv2.dilate(f.astype(np.uint8), kernel) > 0 for f in small]))
        small_cams.append(_scaled_camera(cam, factor, size))
    carver = Carver(Rig(tuple(small_cams)), grid, CarveSettings(k=min_views, min_views=min_views))
    union = carver.carve_occupancy(small_masks).any(axis=0).reshape(grid.shape)
    labels, count = ndi.label(union, np.ones((3, 3, 3)))
    if count == 0:
        raise InvalidInputError(
            f"the silhouette cones of at least {min_views} of the {n} cameras do not meet anywhere in the "
            f"search region {lo.round().tolist()} .. {hi.round().tolist()} mm: check that the masks belong "
            "to these cameras in the rig's order, that they are not empty, and the calibration"
        )
    sizes = np.bincount(labels.ravel())[1:]
    idx = np.argwhere(np.isin(labels, 1 + np.flatnonzero(sizes >= KEEP_SHARE * sizes.max())))
    half = grid.voxel_size / 2
    lower = grid.origin + idx.min(axis=0) * grid.voxel_size - half - margin_mm
    upper = grid.origin + idx.max(axis=0) * grid.voxel_size + half + margin_mm
    return lower, upper
