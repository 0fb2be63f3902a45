"""Reading frames from video files with ``cv2.VideoCapture`` (BGR uint8 ``(H, W, 3)``).

Frames are read in order and the ones not asked for are skipped with ``grab()`` (no colour
conversion): seeking with ``CAP_PROP_POS_FRAMES`` is unreliable for many AVI codecs.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataNotFoundError, InvalidInputError

__all__ = ["VideoInfo", "video_info", "iter_frames", "read_frames"]


class VideoInfo(tuple):
    """``(n_frames, fps, (width, height))`` of a video (n_frames as the container says)."""

    __slots__ = ()

    def __new__(cls, n_frames: int, fps: float, size: tuple[int, int]):
        return super().__new__(cls, (n_frames, fps, size))

    n_frames = property(lambda self: self[0])
    fps = property(lambda self: self[1])
    size = property(lambda self: self[2])


def _open(path: str | os.PathLike) -> tuple[Path, cv2.VideoCapture]:
    p = Path(path)
    if not p.exists():
        raise DataNotFoundError(f"video {p} does not exist")
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        raise InvalidInputError(f"{p}: OpenCV cannot open this video (unknown codec or not a video)")
    return p, cap


def video_info(path: str | os.PathLike) -> VideoInfo:
    p, cap = _open(path)
    try:
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    finally:
        cap.release()
    return VideoInfo(n, fps, size)


def iter_frames(
    path: str | os.PathLike, indices: Iterable[int] | None = None
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(index, frame)`` for the wanted frame indices (all when None), in order."""
    p, cap = _open(path)
    wanted = None if indices is None else sorted(set(int(i) for i in indices))
    if wanted is not None and wanted and wanted[0] < 0:
        raise InvalidInputError(f"frame indices must be >= 0, got {wanted[0]}")
    try:
        i = 0
        k = 0
        while wanted is None or k < len(wanted):
            if wanted is not None and i < wanted[k]:
                if not cap.grab():
                    break
                i += 1
                continue
            ok, frame = cap.read()
            if not ok:
                break
            yield i, frame
            i += 1
            k += 1
        if wanted is not None and k < len(wanted):
            raise InvalidInputError(
                f"{p} ends after {i} frames; frame {wanted[k]} was asked for"
            )
    finally:
        cap.release()


def read_frames(path: str | os.PathLike, indices: Iterable[int] | None = None) -> list[np.ndarray]:
    """The wanted frames of a video as a list (see :func:`iter_frames`)."""
    return [f for _, f in iter_frames(path, indices)]
