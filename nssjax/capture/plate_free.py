"""Silhouettes without an empty-scene plate: frames where the subject is elsewhere, the hull, colour.

Real recordings rarely have an empty-scene video; the subject is in every frame, so a per-pixel
temporal median puts whatever he holds still (torso, standing leg, a pose held for most of the
clip) into the background, and where he leaves that pose the median's ghost becomes false
foreground. :func:`plate_free_masks` does without any background image:

1. frames are shrunk to ``scale`` of their size (the working resolution);
2. *far foreground* (:func:`_far_foreground`): for frame j the ``far_fraction`` of the frames
   most unlike it (the subject is elsewhere there); a pixel is foreground when its colour is
   farther than ``far_threshold`` from that pixel in all but ``far_rank - 1`` of them. A pixel
   the body covers in most frames but not in j is judged against frames where it is also free;
3. multi-view consistency: the masks are carved (look-up-table carving, ``min_views``
   silhouettes, default all cameras but one), the subject's component kept (the largest of each
   frame, pieces at most ``2 subject_gap_voxels`` empty voxels apart joined: a standing leg
   that holds still drops out of some views, and the hull breaks at the knee), projected into
   every camera dilated by ``support_margin_px``, and each mask keeps only what that projection
   covers (people and blobs the other cameras do not confirm go);
4. ``max_iterations`` rounds of ``cv2.grabCut`` per frame and camera, seeded from a trimap of the
   masks, the hull's projection (``grabcut_margin_px``, ``grabcut_erode_px``), the subject's colour
   odds (``colour_doubt``) and the pixel's scene estimate (``scene_match``; :mod:`.grabcut`); then
   step 3 again;
5. back to full resolution (optionally a band of ``refine_band_px`` re-segmented against a
   full-size background learnt from the frames the masks leave free).

``PlateFreeResult.backgrounds`` is the per-pixel median of the frames the final masks (dilated
by ``cover_margin_px``) leave free, for inspection; ``inpainted`` the fraction of pixels they
cover in fewer than ``min_free_frames`` frames.

The per-pixel segmentation against a background (:func:`_foreground`, used by the full-size
band): the brightness distortion ``a = <I, B> / <B, B>`` and the colour distortion
``cd = |I - a B|`` (Horprasert et al., 1999); foreground when ``cd`` exceeds ``chroma_threshold``
or ``|a - 1| |B|`` exceeds ``value_threshold``, unless a shadow (``a`` within ``shadow_ratio``,
``cd <= shadow_chroma``); both thresholds grow by ``noise_factor`` times the pixel's noise.
Measured: experiments/results/design_notes.md, section "capture.plate_free".

Shapes: ``frames`` per camera ``(T, H, W, 3)`` uint8 BGR at the camera's image size, the same
T frames of every camera, best spread over the recording (the subject must be elsewhere in some
of them); masks per camera ``(T, H, W)`` bool, True on the subject.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from jaxtyping import Bool, UInt8

from ..constraints import Integer, Real, validate
from ..errors import InvalidInputError
from .bounds import auto_bounds, scaled_rig
from .cameras import Rig
from .carving import Carver, CarveSettings, VoxelGrid
from .grabcut import _colour_odds as _colour_odds
from .grabcut import _grabcut as _grabcut
from .grabcut import _grabcut_camera
from .grabcut import _scene_match as _scene_match
from .hull_support import _project, _subject
from .pixel_foreground import _background, _clean, _disk, _far_foreground, _foreground, _masked_median, _small
from .pixel_foreground import _quiet as _quiet

__all__ = ["PlateFreeSettings", "PlateFreeResult", "plate_free", "plate_free_masks"]
# the helpers imported ``as`` themselves are only re-exported: tests and experiments import them from here


@dataclass(frozen=True)
class PlateFreeSettings:
    """Settings of :func:`plate_free_masks` (see the module docstring; pixel sizes are at the
    working resolution unless named ``full``)."""

    scale: float = 0.25
    voxel_mm: float = 25.0
    min_views: int | None = None  # None: all cameras but one (at least 2)
    max_iterations: int = 1
    tolerance: float = 0.01
    cover_margin_px: int = 3
    support_margin_px: int = 2
    min_free_frames: int = 2
    blur_px: int = 3
    chroma_threshold: float = 14.0
    value_threshold: float = 30.0
    noise_factor: float = 2.5
    shadow_ratio: tuple[float, float] = (0.5, 0.97)
    shadow_chroma: float = 12.0
    kernel_px: int = 3
    min_area_frac: float = 0.002
    hole_area_frac: float = 0.002
    refine_band_px: int = 0  # 0: no full-size pass (measured neither way yet)
    far_fraction: float = 0.4
    far_threshold: float = 14.0  # chosen leave-one-camera-out on pose2sim_balancing (experiments/results)
    far_rank: int = 2
    grabcut_margin_px: int = 6
    grabcut_erode_px: int = 3
    grabcut_iterations: int = 2
    colour_bins: int = 16  # 0: no colour odds across frames
    colour_doubt: float = 0.3
    scene_match: float = 22.0  # 0: off; chosen leave-one-camera-out on pose2sim_balancing (experiments/results)
    subject_gap_voxels: int = 1  # chosen leave-one-camera-out on pose2sim_balancing (experiments/results)

    _constraints = {
        "scale": Real(0.0, 1.0, lo_open=True),
        "voxel_mm": Real(0.0, lo_open=True),
        "min_views": Integer(1, none=True),
        "max_iterations": Integer(1),
        "tolerance": Real(0.0, 1.0, hi_open=True),
        **{
            name: Integer(0)
            for name in (
                "cover_margin_px", "support_margin_px", "blur_px", "kernel_px", "refine_band_px",
                "grabcut_margin_px", "grabcut_erode_px", "colour_bins", "subject_gap_voxels",
            )
        },
        "min_free_frames": Integer(1),
        **{
            name: Real(0.0)
            for name in (
                "chroma_threshold", "value_threshold", "noise_factor", "shadow_chroma", "far_threshold", "scene_match",
            )
        },
        "min_area_frac": Real(0.0, 1.0, hi_open=True),
        "hole_area_frac": Real(0.0, 1.0, hi_open=True),
        "far_fraction": Real(0.0, 1.0, lo_open=True, hi_open=True),
        "far_rank": Integer(1),
        "grabcut_iterations": Integer(1),
        "colour_doubt": Real(0.0, 1.0),
    }  # fmt: skip

    def __post_init__(self):
        validate(self)
        ratio = self.shadow_ratio
        ok = isinstance(ratio, tuple | list) and len(ratio) == 2 and all(Real().ok(r) for r in ratio)
        if not (ok and 0 < ratio[0] < ratio[1] <= 1):
            raise InvalidInputError(
                f"PlateFreeSettings.shadow_ratio must be (lo, hi) with 0 < lo < hi <= 1, got {ratio!r}"
            )


@dataclass(frozen=True, eq=False)
class PlateFreeResult:
    """What :func:`plate_free` found: ``masks`` per camera (T, H, W) bool at full size;
    ``backgrounds`` per camera (h, w, 3) uint8 at the working resolution; ``inpainted`` per
    camera the fraction of its pixels covered in too many frames (inpainted); ``bounds`` the
    capture box used (world mm); ``changed`` per iteration the changed fraction of mask pixels;
    ``seconds`` per stage."""

    masks: list[np.ndarray]
    backgrounds: list[np.ndarray]
    inpainted: list[float]
    bounds: tuple[np.ndarray, np.ndarray]
    changed: list[float]
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return len(self.changed)


def _check(rig: Rig, frames) -> list[np.ndarray]:
    if len(frames) != len(rig):
        raise InvalidInputError(f"{len(frames)} frame stacks for the rig's {len(rig)} cameras")
    out, t = [], None
    for cam, f in zip(rig, frames, strict=True):
        f = np.asarray(f)
        w, h = cam._size()
        if f.ndim != 4 or f.shape[1:] != (h, w, 3):
            raise InvalidInputError(
                f"frames of camera {cam.name!r} have shape {f.shape}; expected (T, {h}, {w}, 3) BGR"
            )
        if f.dtype != np.uint8:
            raise InvalidInputError(f"frames of camera {cam.name!r} must be uint8, got {f.dtype}")
        if t is not None and f.shape[0] != t:
            raise InvalidInputError(
                f"camera {cam.name!r} has {f.shape[0]} frames, the first camera {t}: "
                "pass the same frames of every camera"
            )
        t = f.shape[0]
        out.append(f)
    if t < 3:
        raise InvalidInputError(f"plate-free silhouettes need at least 3 frames per camera, got {t}")
    return out


def plate_free_masks(
    rig: Rig,
    frames: Sequence[UInt8[np.ndarray, "T H W 3"]],
    *,
    bounds=None,
    settings: PlateFreeSettings = PlateFreeSettings(),
) -> list[Bool[np.ndarray, "T H W"]]:
    """Per camera the subject's silhouettes ``(T, H, W)`` bool, learned without an empty plate.

    Args:
        rig: the cameras (image sizes set, equal to the frames').
        frames: per camera the selected frames ``(T, H, W, 3)`` uint8 BGR, the same T frames
            of every camera (synchronized), at least 3.
        bounds: ``(lower, upper)`` world mm of the capture volume, or None to find it with
            :func:`~nssjax.capture.bounds.auto_bounds` from the first foreground.
        settings: see :class:`PlateFreeSettings`.

    :func:`plate_free` returns the same masks with the backgrounds, bounds and timings.
    """
    return plate_free(rig, frames, bounds=bounds, settings=settings).masks


def plate_free(
    rig: Rig,
    frames: Sequence[UInt8[np.ndarray, "T H W 3"]],
    *,
    bounds=None,
    settings: PlateFreeSettings = PlateFreeSettings(),
) -> PlateFreeResult:
    """:func:`plate_free_masks` with what it found on the way (a :class:`PlateFreeResult`)."""
    s = settings
    if not isinstance(s, PlateFreeSettings):
        raise InvalidInputError(f"settings must be a PlateFreeSettings, got {type(s).__name__}")
    frames = _check(rig, frames)
    seconds: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name):
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = seconds.get(name, 0.0) + now - clock
        clock = now

    n = len(rig)
    min_views = s.min_views if s.min_views is not None else max(2, n - 1)
    if min_views > n:
        raise InvalidInputError(f"PlateFreeSettings.min_views={min_views} exceeds the rig's {n} cameras")
    small_rig = scaled_rig(rig, s.scale)
    stacks = [_small(f, cam.image_size, s.blur_px) for f, cam in zip(frames, small_rig, strict=True)]
    images = [_small(f, cam.image_size, 0).astype(np.uint8) for f, cam in zip(frames, small_rig, strict=True)]
    lap("resize")

    # 1. per frame: what differs from the frames where the subject is elsewhere
    masks = [np.stack([_clean(m, None, s) for m in _far_foreground(st, s)]) for st in stacks]
    lap("far_foreground")

    if bounds is None:
        bounds = auto_bounds(small_rig, masks, voxel_mm=max(100.0, 2 * s.voxel_mm), min_views=min_views)
    lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
    grid = VoxelGrid.from_bounds(lo, hi, s.voxel_mm)
    carver = Carver(small_rig, grid, CarveSettings(k=min_views, min_views=min_views))
    lap("bounds_and_lut")

    def consistent(ms):
        """Each view's mask where the subject's hull (carved from all views) projects."""
        occ = _subject(carver.carve_occupancy(ms), grid.shape, s.subject_gap_voxels)
        if not occ.any():
            raise InvalidInputError(
                f"the silhouettes carve no voxel in {lo.round().tolist()} .. {hi.round().tolist()} mm with "
                f"{min_views} views: the subject holds still in every frame, or the bounds miss him"
            )
        support = _project(small_rig, grid, occ, s.support_margin_px, convex=False)
        kept = [
            np.stack([_clean(m & sp, sp, s) for m, sp in zip(mm, ss, strict=True)])
            for mm, ss in zip(ms, support, strict=True)
        ]
        return kept, support

    masks, support = consistent(masks)
    lap("carve")
    changes: list[float] = []
    for _ in range(s.max_iterations):
        new = []
        for c in range(n):
            new.append(_grabcut_camera(masks[c], support[c], images[c], stacks[c], s))
        lap("grabcut")
        new, support = consistent(new)
        lap("carve")
        total = max(1, sum(int(np.count_nonzero(m)) for m in new))
        changes.append(sum(int(np.count_nonzero(a != b)) for a, b in zip(new, masks, strict=True)) / total)
        masks = new
        if changes[-1] < s.tolerance:
            break

    backgrounds, holes = [], []
    for st, mm in zip(stacks, masks, strict=True):
        cover = np.stack([cv2.dilate(m.astype(np.uint8), _disk(s.cover_margin_px)) > 0 for m in mm])
        bg, _, hole = _background(st, cover, s)
        backgrounds.append(np.clip(bg, 0, 255).astype(np.uint8))
        holes.append(float(hole.mean()))
    lap("background")
    out = [
        _refine_full(f, masks[c], support[c], cam.image_size, s)
        for c, (cam, f) in enumerate(zip(rig, frames, strict=True))
    ]
    lap("full_resolution")
    return PlateFreeResult(out, backgrounds, holes, (lo, hi), changes, seconds)


def _refine_full(frames: np.ndarray, masks: np.ndarray, cover: np.ndarray, size, s: PlateFreeSettings) -> np.ndarray:
    """Upsample the working-resolution masks; re-segment a band around their edges at full
    size against a full-size background from the frames the (upsampled) cover leaves free."""
    w, h = size
    t = len(frames)
    up = np.stack([cv2.resize(m.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) > 0.5 for m in masks])
    if s.refine_band_px == 0 or s.scale == 1:
        return up
    band_r = int(round(s.refine_band_px / s.scale)) if s.scale < 1 else s.refine_band_px
    k = _disk(max(1, int(round(band_r))))
    bands = np.stack([(cv2.dilate(m.astype(np.uint8), k) > 0) & ~(cv2.erode(m.astype(np.uint8), k) > 0) for m in up])
    anyband = bands.any(axis=0)
    idx = np.flatnonzero(anyband)
    if len(idx) == 0:
        return up
    cov = np.stack([cv2.resize(c.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0 for c in cover])
    blur = max(1, int(round(s.blur_px / s.scale))) if s.blur_px > 1 else 0
    pix = np.empty((t, len(idx), 3), dtype=np.float32)
    for i, f in enumerate(frames):
        g = cv2.GaussianBlur(f, (blur | 1, blur | 1), 0) if blur > 1 else f
        pix[i] = g.reshape(-1, 3)[idx]
    free = ~cov.reshape(t, -1)[:, idx]
    bg, dev = _masked_median(pix, free)
    ok = free.sum(axis=0) >= s.min_free_frames
    out = up.copy()
    for i in range(t):
        sel = bands[i].ravel()[idx] & ok
        fg = _foreground(pix[i][sel][None], bg[sel][None], dev[sel][None], s)[0]
        flat = out[i].reshape(-1)
        flat[idx[sel]] = fg
    return np.stack([_clean(m, u, s) for m, u in zip(out, up, strict=True)])
