"""Foreground silhouettes by background subtraction.

A :class:`BackgroundModel` is fitted to frames of the empty scene (BGR uint8 ``(H, W, 3)``)
and turns a frame into a boolean mask ``(H, W)``, True on the foreground:

- ``method="median"``: the per-pixel median background in HSV; a pixel is foreground when its
  value differs by more than ``value_threshold`` *or* (for pixels bright and saturated
  enough to have a hue) its hue by more than ``hue_threshold`` / saturation by more than
  ``saturation_threshold``. Shadows (Cucchiara et al., 2001: darker by a ratio in
  ``shadow_ratio`` with nearly the same hue and saturation) are background.
- ``method="mog2"`` / ``"knn"``: OpenCV's adaptive mixture / k-nearest-neighbour models,
  trained on the empty frames and then frozen (learning rate 0); their shadow label (127) is
  background.

Every mask is then cleaned: a morphological opening (speckle) and closing (gaps) with an
elliptic kernel of ``kernel_px``, connected components below ``min_area_px`` dropped, holes
filled when ``fill_holes``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..constraints import Integer, OneOf, validate
from ..errors import InvalidInputError

__all__ = ["SilhouetteSettings", "BackgroundModel", "clean_mask"]

_METHODS = ("median", "mog2", "knn")


@dataclass(frozen=True)
class SilhouetteSettings:
    method: str = "median"
    value_threshold: float = 40.0
    hue_threshold: float = 15.0  # OpenCV hue units (0..180)
    saturation_threshold: float = 60.0
    min_chroma: float = 40.0  # S and V both above this for hue to count
    shadow_ratio: tuple[float, float] = (0.45, 0.95)
    shadow_hue: float = 10.0
    shadow_saturation: float = 50.0
    kernel_px: int = 3
    min_area_px: int = 200
    fill_holes: bool = True
    keep_largest: bool = False

    _constraints = {
        "method": OneOf(*_METHODS),
        "kernel_px": Integer(0, whole_floats=True),
        "min_area_px": Integer(0, whole_floats=True),
    }

    def __post_init__(self):
        validate(self)
        lo, hi = self.shadow_ratio
        if not 0 < lo < hi <= 1:
            raise InvalidInputError(f"shadow_ratio must be 0 < lo < hi <= 1, got {self.shadow_ratio}")
        if self.kernel_px < 0 or self.min_area_px < 0:
            raise InvalidInputError("kernel_px and min_area_px must be >= 0")


def _bgr(frame: np.ndarray, shape=None) -> np.ndarray:
    f = np.asarray(frame)
    if f.ndim == 2:
        f = cv2.cvtColor(f.astype(np.uint8), cv2.COLOR_GRAY2BGR)
    if f.ndim != 3 or f.shape[2] != 3:
        raise InvalidInputError(f"frames must be BGR (H, W, 3) or grey (H, W), got {f.shape}")
    if f.dtype != np.uint8:
        raise InvalidInputError(f"frames must be uint8, got {f.dtype}")
    if shape is not None and f.shape[:2] != shape:
        raise InvalidInputError(
            f"frame is {f.shape[1]}x{f.shape[0]}, the background is {shape[1]}x{shape[0]}"
        )
    return f


def clean_mask(mask: np.ndarray, settings: SilhouetteSettings) -> np.ndarray:
    """Opening, closing, small components removed, holes filled (see the module docstring)."""
    m = np.asarray(mask, dtype=np.uint8) * 255
    if settings.kernel_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (settings.kernel_px,) * 2)
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k, iterations=2)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n > 1:
        areas = stats[1:, cv2.CC_STAT_AREA]
        keep = np.zeros(n, dtype=bool)
        if settings.keep_largest:
            keep[1 + int(np.argmax(areas))] = True
        else:
            keep[1:] = areas >= settings.min_area_px
        m = np.where(keep[labels], 255, 0).astype(np.uint8)
    if settings.fill_holes and m.any():
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(m, contours, -1, 255, thickness=cv2.FILLED)
    return m > 0


@dataclass(eq=False)
class BackgroundModel:
    """A background model of one camera; fit with :meth:`fit`, then :meth:`mask`."""

    settings: SilhouetteSettings = field(default_factory=SilhouetteSettings)
    _hsv: np.ndarray | None = None
    _cv: object | None = None
    _shape: tuple[int, int] | None = None
    n_frames: int = 0

    @classmethod
    def fit(
        cls, frames: Iterable[np.ndarray], settings: SilhouetteSettings | None = None
    ) -> BackgroundModel:
        s = settings or SilhouetteSettings()
        model = cls(s)
        stack = []
        for f in frames:
            f = _bgr(f, model._shape)
            model._shape = f.shape[:2]
            if s.method == "median":
                stack.append(f)
            else:
                if model._cv is None:
                    model._cv = (
                        cv2.createBackgroundSubtractorMOG2(detectShadows=True)
                        if s.method == "mog2"
                        else cv2.createBackgroundSubtractorKNN(detectShadows=True)
                    )
                model._cv.apply(f)
            model.n_frames += 1
        if model.n_frames == 0:
            raise InvalidInputError("a background model needs at least one empty-scene frame")
        if s.method == "median":
            med = np.median(np.stack(stack), axis=0).astype(np.uint8)
            model._hsv = cv2.cvtColor(med, cv2.COLOR_BGR2HSV).astype(np.float32)
        return model

    @property
    def shape(self) -> tuple[int, int]:
        assert self._shape is not None
        return self._shape

    def raw_mask(self, frame: np.ndarray) -> np.ndarray:
        """Foreground before clean-up (shadows already removed)."""
        f = _bgr(frame, self._shape)
        s = self.settings
        if s.method != "median":
            fg = self._cv.apply(f, learningRate=0.0)
            return fg == 255
        hsv = cv2.cvtColor(f, cv2.COLOR_BGR2HSV).astype(np.float32)
        bg = self._hsv
        dh = np.abs(hsv[..., 0] - bg[..., 0])
        dh = np.minimum(dh, 180.0 - dh)
        ds = np.abs(hsv[..., 1] - bg[..., 1])
        dv = hsv[..., 2] - bg[..., 2]
        chroma = (np.minimum(hsv[..., 1], bg[..., 1]) > s.min_chroma) & (
            np.minimum(hsv[..., 2], bg[..., 2]) > s.min_chroma
        )
        fg = (np.abs(dv) > s.value_threshold) | (ds > s.saturation_threshold)
        fg |= chroma & (dh > s.hue_threshold)
        ratio = hsv[..., 2] / np.maximum(bg[..., 2], 1.0)
        shadow = (
            (ratio >= s.shadow_ratio[0])
            & (ratio <= s.shadow_ratio[1])
            & (dh <= s.shadow_hue)
            & (ds <= s.shadow_saturation)
        )
        return fg & ~shadow

    def mask(self, frame: np.ndarray) -> np.ndarray:
        """The cleaned foreground silhouette of one frame, bool ``(H, W)``."""
        return clean_mask(self.raw_mask(frame), self.settings)
