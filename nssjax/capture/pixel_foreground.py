"""Per-pixel steps of the plate-free silhouettes (:mod:`nssjax.capture.plate_free`): frames shrunk
to the working resolution, the far-foreground test, the background learnt from the frames the masks
leave free and the foreground test against it, and the cleaning of the masks.

``s`` is the :class:`~nssjax.capture.plate_free.PlateFreeSettings` (not imported here:
:mod:`~nssjax.capture.plate_free` imports this module); "the docstring" is that module's.
"""

from __future__ import annotations

import cv2
import numpy as np


def _disk(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _masked_median(stack: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel median (over frames where ``free``) and median absolute deviation of the
    colour: ``stack`` (T, N, 3) float32, ``free`` (T, N) bool -> (N, 3), (N,)."""
    x = np.where(free[..., None], stack, np.nan)
    with np.errstate(all="ignore"), _quiet():
        med = np.nanmedian(x, axis=0)
        dev = np.nanmedian(np.linalg.norm(x - med[None], axis=-1), axis=0)
    return med, dev


class _quiet:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


def _background(stack: np.ndarray, cover: np.ndarray, s):
    """stack (T, H, W, 3) float32, cover (T, H, W) bool -> background (H, W, 3), noise (H, W),
    inpainted (H, W) bool (pixels covered in too many frames)."""
    t, h, w, _ = stack.shape
    free = ~cover.reshape(t, -1)
    n_free = free.sum(axis=0)
    bg, dev = _masked_median(stack.reshape(t, -1, 3), free)
    hole = n_free < s.min_free_frames
    bg = bg.reshape(h, w, 3)
    dev = dev.reshape(h, w)
    hole = hole.reshape(h, w)
    if hole.any():
        fill = np.nan_to_num(bg, nan=0.0)
        img = np.clip(fill, 0, 255).astype(np.uint8)
        r = max(3, int(round(0.01 * max(h, w))))
        bg = cv2.inpaint(img, hole.astype(np.uint8), r, cv2.INPAINT_TELEA).astype(np.float32)
        dev = np.where(hole, np.nanmedian(dev[~hole]) if (~hole).any() else 0.0, dev)
    return bg.astype(np.float32), dev.astype(np.float32), hole


def _foreground(frame: np.ndarray, bg: np.ndarray, noise: np.ndarray, s) -> np.ndarray:
    """Raw foreground of one frame (H, W, 3) float32 against bg (H, W, 3) (used by the full-size band).

    The brightness distortion ``a = <I, B> / <B, B>`` and the colour distortion ``cd = |I - a B|``
    (Horprasert et al., 1999); foreground when ``cd`` exceeds ``chroma_threshold`` or
    ``|a - 1| |B|`` exceeds ``value_threshold``, unless a shadow (``a`` within ``shadow_ratio``,
    ``cd <= shadow_chroma``); both thresholds grow by ``noise_factor`` times the pixel's noise.
    """
    bb = np.sum(bg * bg, axis=-1) + 25.0
    a = np.sum(frame * bg, axis=-1) / bb
    cd = np.linalg.norm(frame - a[..., None] * bg, axis=-1)
    dv = np.abs(a - 1.0) * np.sqrt(bb)
    extra = s.noise_factor * noise
    shadow = (a >= s.shadow_ratio[0]) & (a <= s.shadow_ratio[1]) & (cd <= s.shadow_chroma + extra)
    return (cd > s.chroma_threshold + extra) | ((dv > s.value_threshold + extra) & ~shadow)


def _clean(mask: np.ndarray, support: np.ndarray | None, s) -> np.ndarray:
    """Opening and closing, components too small or off the hull's support dropped, small
    holes filled."""
    m = mask.astype(np.uint8)
    h, w = m.shape
    if s.kernel_px > 0:
        k = _disk(max(1, s.kernel_px // 2))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k, iterations=2)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n > 1:
        keep = stats[:, cv2.CC_STAT_AREA] >= s.min_area_frac * h * w
        if support is not None:
            touched = np.bincount(labels[support], minlength=n) > 0
            keep &= touched
        keep[0] = False
        m = keep[labels]
    else:
        m = m > 0
    if s.hole_area_frac > 0:
        holes = ~m
        n, labels, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=4)
        small = stats[:, cv2.CC_STAT_AREA] < s.hole_area_frac * h * w
        border = np.unique(np.r_[labels[0], labels[-1], labels[:, 0], labels[:, -1]])
        small[border] = False
        small[0] = False  # label 0: the mask itself
        m = m | (small[labels] & holes)
    return m


def _small(frames: np.ndarray, size: tuple[int, int], blur: int) -> np.ndarray:
    out = np.empty((len(frames), size[1], size[0], 3), dtype=np.float32)
    for i, f in enumerate(frames):
        g = cv2.resize(f, size, interpolation=cv2.INTER_AREA) if f.shape[1::-1] != size else f
        if blur > 1:
            g = cv2.GaussianBlur(g, (blur | 1, blur | 1), 0)
        out[i] = g
    return out


def _far_foreground(stack: np.ndarray, s) -> np.ndarray:
    """Per frame the pixels unlike that pixel in every frame where the subject is elsewhere.

    The frames "elsewhere" of frame j are the ``far_fraction`` of the frames most unlike it (the
    fraction of pixels whose colour differs by more than ``far_threshold``): there the body has
    moved away, so a pixel the body covers in j shows (mostly) the scene in them, while a pixel
    of the scene in j shows the same scene in at least ``far_rank`` of them. Foreground: the
    ``far_rank``-th smallest colour distance to those frames exceeds ``far_threshold``.
    stack (T, H, W, 3) float32 -> (T, H, W) bool (raw, not cleaned)."""
    t = len(stack)
    sub = stack[:, ::4, ::4].reshape(t, -1, 3)
    unlike = np.empty((t, t))
    for j in range(t):
        unlike[j] = np.mean(np.linalg.norm(sub - sub[j][None], axis=-1) > s.far_threshold, axis=1)
    n_far = min(t - 1, max(s.far_rank + 1, int(round(s.far_fraction * t))))
    out = np.empty(stack.shape[:3], dtype=bool)
    for j in range(t):
        order = np.argsort(-unlike[j], kind="stable")
        far = order[order != j][:n_far]
        dist = np.linalg.norm(stack[far] - stack[j][None], axis=-1)
        out[j] = np.partition(dist, s.far_rank - 1, axis=0)[s.far_rank - 1] > s.far_threshold
    return out
