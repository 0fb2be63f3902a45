"""The GrabCut step of the plate-free silhouettes (:mod:`nssjax.capture.plate_free`, step 4): each
mask re-segmented by ``cv2.grabCut`` from a trimap of the hull's projection, the subject's colour
odds across all frames and the pixel's scene estimate.

``max_iterations`` rounds of ``cv2.grabCut`` per frame and camera (``GC_INIT_WITH_MASK``)
seeded from the masks: background beyond ``grabcut_margin_px`` of the hull's projection,
probable foreground on the mask, definite foreground on the mask eroded by
``grabcut_erode_px``, except that mask pixels whose colour the subject's colours across all
frames explain poorly (``_colour_odds`` below ``colour_doubt``; 16^3-bin histograms of the
masks and of the ring around them) become probable background and leave the definite seed;
mask pixels whose colour matches the pixel's scene estimate (:func:`_scene_match`: the median
over the frames where the pixel's colour is unlike the subject's, within ``scene_match``)
become definite background (the held pose's ghost); the masks then go through the
hull (step 3) again.

``s`` is the :class:`~nssjax.capture.plate_free.PlateFreeSettings` (not imported here:
:mod:`~nssjax.capture.plate_free` imports this module); "the module docstring" is that module's.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage as ndi

from .pixel_foreground import _disk, _masked_median


def _scene_match(stack: np.ndarray, unlike: np.ndarray, s) -> np.ndarray | None:
    """Per frame the pixels whose colour is within ``scene_match`` of that pixel's scene estimate:
    the per-pixel median over the frames where the pixel is unlike the subject (``unlike``: colour
    odds below ``colour_doubt``, or beyond the hull's region), where there are at least
    ``min_free_frames`` of them. A pixel the held pose covers in most frames but shows the scene in
    this one matches it (the held pose's ghost). stack (T, H, W, 3) float32 -> (T, H, W) bool."""
    if s.scene_match <= 0:
        return None
    t = len(stack)
    scene, _ = _masked_median(stack.reshape(t, -1, 3), unlike.reshape(t, -1))
    scene = scene.reshape(stack.shape[1:])
    enough = unlike.sum(axis=0) >= s.min_free_frames
    with np.errstate(invalid="ignore"):
        return enough[None] & (np.linalg.norm(stack - scene[None], axis=-1) < s.scene_match)


def _grabcut(img: np.ndarray, tri: np.ndarray, iterations: int) -> np.ndarray:
    """``cv2.grabCut`` seeded by the trimap ``tri`` (GC_* labels), run on the box around its
    non-background labels (plus a margin); -> foreground (H, W) bool."""
    ys, xs = np.nonzero(tri != cv2.GC_BGD)
    if len(ys) == 0:
        return np.zeros(tri.shape, dtype=bool)
    h, w = tri.shape
    pad = 10
    y0, y1 = max(0, ys.min() - pad), min(h, ys.max() + pad + 1)
    x0, x1 = max(0, xs.min() - pad), min(w, xs.max() + pad + 1)
    sub = np.ascontiguousarray(tri[y0:y1, x0:x1])
    fg = (sub == cv2.GC_FGD) | (sub == cv2.GC_PR_FGD)
    if not fg.any() or fg.all():
        return (tri == cv2.GC_FGD) | (tri == cv2.GC_PR_FGD)
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(np.ascontiguousarray(img[y0:y1, x0:x1]), sub, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    out = np.zeros(tri.shape, dtype=bool)
    out[y0:y1, x0:x1] = (sub == cv2.GC_FGD) | (sub == cv2.GC_PR_FGD)
    return out


def _grabcut_camera(mm: np.ndarray, ss: np.ndarray, img: np.ndarray, stack: np.ndarray, s) -> np.ndarray:
    """Step 4 for one camera: each frame's mask ``mm`` (T, h, w) re-segmented by GrabCut from the
    trimap of the hull's ``support`` ``ss``, the subject's colour odds and the scene match (see the
    module docstring); ``img`` (T, h, w, 3) uint8, ``stack`` the same frames blurred, float32."""
    region = np.stack([cv2.dilate(sp.astype(np.uint8), _disk(s.grabcut_margin_px)) > 0 for sp in ss])
    odds = _colour_odds(img, mm, region & ~mm, s.colour_bins) if s.colour_bins else None
    scene = _scene_match(stack, (odds < s.colour_doubt) | ~region, s) if odds is not None else None
    out = []
    for j in range(len(mm)):
        m8 = mm[j].astype(np.uint8)
        tri = np.full(m8.shape, cv2.GC_BGD, dtype=np.uint8)
        tri[region[j]] = cv2.GC_PR_BGD
        tri[mm[j]] = cv2.GC_PR_FGD
        core = cv2.erode(m8, _disk(s.grabcut_erode_px)) > 0
        if odds is not None:
            tri[mm[j] & (odds[j] < s.colour_doubt)] = cv2.GC_PR_BGD
            core &= odds[j] >= 0.5
        if scene is not None:
            core &= ~scene[j]
        tri[core] = cv2.GC_FGD
        if scene is not None:
            tri[mm[j] & scene[j]] = cv2.GC_BGD
        out.append(_grabcut(img[j], tri, s.grabcut_iterations))
    return np.stack(out)


def _colour_odds(img: np.ndarray, masks: np.ndarray, ring: np.ndarray, bins: int) -> np.ndarray:
    """P(subject | colour) per pixel of ``img`` (T, H, W, 3) uint8 from colour histograms of
    the masks' pixels over all frames (subject) and of ``ring`` (the scene around them)."""
    q = (img.astype(np.int32) * bins) >> 8
    code = (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]
    hf = np.bincount(code[masks], minlength=bins**3).astype(np.float64)
    hb = np.bincount(code[ring], minlength=bins**3).astype(np.float64)
    hf = ndi.uniform_filter(hf.reshape(bins, bins, bins), 3).ravel() / max(1.0, hf.sum())
    hb = ndi.uniform_filter(hb.reshape(bins, bins, bins), 3).ravel() / max(1.0, hb.sum())
    return (hf / (hf + hb + 1e-12))[code]
