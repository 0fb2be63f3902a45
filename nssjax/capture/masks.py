"""Folders of per-frame images: silhouette masks from any segmenter, and image sequences used as videos.

Vocabulary:
- an *image folder* holds one image per frame (``.png``, ``.jpg``/``.jpeg``, ``.bmp``,
  ``.tif``/``.tiff``; other files and hidden files are ignored), in *natural order*: the digits
  in a name compare as numbers (``frame2`` before ``frame10``), so ``0000.png, 0001.png`` and
  ``frame1.png, frame2.png, frame10.png`` both come out in frame order. The i-th image is frame
  i of the sequence.
- a *mask* is any such image where a nonzero pixel is foreground: 1-bit or 8/16-bit grey, or
  colour (nonzero in any colour channel; an alpha channel is ignored). Masks read as
  ``(H, W)`` bool.
- a *frame source* is a video file or an image folder; its frames read as BGR uint8
  ``(H, W, 3)`` (:func:`source_info`, :func:`iter_source_frames`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np
from jaxtyping import Bool

from ..errors import DataNotFoundError, InvalidInputError
from .video import VideoInfo, iter_frames, video_info

__all__ = [
    "IMAGE_SUFFIXES",
    "natural_key",
    "image_files",
    "read_mask",
    "read_masks",
    "source_info",
    "iter_source_frames",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def natural_key(name: str) -> tuple:
    """Sort key that orders the digit runs of a name by value: ``frame2`` < ``frame10``."""
    parts = re.split(r"(\d+)", name)
    return tuple((0, int(p), "") if p.isdigit() else (1, 0, p.lower()) for p in parts if p), name


def image_files(folder: str | os.PathLike, *, what: str = "image folder") -> list[Path]:
    """The image files of a folder in natural order (see the module docstring)."""
    d = Path(folder)
    if not d.exists():
        raise DataNotFoundError(f"{what} {d} does not exist")
    if not d.is_dir():
        raise InvalidInputError(f"{what} {d} is not a folder")
    files = [p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")]
    if not files:
        raise InvalidInputError(f"{what} {d} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    return sorted(files, key=lambda p: natural_key(p.name))


def _imread(path: Path, flags: int) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise InvalidInputError(f"{path}: OpenCV cannot read this image")
    return img


def read_mask(path: str | os.PathLike, *, size: tuple[int, int] | None = None) -> Bool[np.ndarray, "H W"]:
    """One mask image as ``(H, W)`` bool: any nonzero pixel (colour channels) is foreground.

    ``size``: the ``(width, height)`` it must have (its video's), else InvalidInputError.
    """
    p = Path(path)
    img = _imread(p, cv2.IMREAD_UNCHANGED)
    if img.ndim == 3:
        img = img[..., :3] if img.shape[2] == 4 else img
        fg = np.any(img != 0, axis=2)
    elif img.ndim == 2:
        fg = img != 0
    else:
        raise InvalidInputError(f"{p}: a mask must be a grey or colour image, got shape {img.shape}")
    if size is not None and (fg.shape[1], fg.shape[0]) != tuple(size):
        raise InvalidInputError(
            f"mask {p} is {fg.shape[1]}x{fg.shape[0]} but its video is {size[0]}x{size[1]}; masks must have "
            "their video's size"
        )
    return fg


def read_masks(
    folder: str | os.PathLike, indices: Iterable[int], *, size: tuple[int, int] | None = None
) -> Bool[np.ndarray, "T H W"]:
    """The masks of frames ``indices`` from a mask folder (image i = frame i), stacked ``(T, H, W)``.

    ``size``: ``(width, height)`` every mask must have. Raises when a frame has no mask.
    """
    files = image_files(folder, what="mask folder")
    idx = [int(i) for i in indices]
    out = []
    for i in idx:
        if not 0 <= i < len(files):
            raise InvalidInputError(f"mask folder {folder} has {len(files)} images; frame {i} has no mask")
        m = read_mask(files[i], size=size)
        if out and m.shape != out[0].shape:
            raise InvalidInputError(
                f"mask {files[i]} is {m.shape[1]}x{m.shape[0]}, the folder's first is "
                f"{out[0].shape[1]}x{out[0].shape[0]}"
            )
        out.append(m)
    if not out:
        raise InvalidInputError("read_masks needs at least one frame index")
    return np.stack(out)


def _folder_frame(path: Path, size: tuple[int, int] | None) -> np.ndarray:
    img = _imread(path, cv2.IMREAD_COLOR)  # BGR uint8, grey and 16-bit images converted
    if size is not None and (img.shape[1], img.shape[0]) != tuple(size):
        raise InvalidInputError(
            f"image {path} is {img.shape[1]}x{img.shape[0]}, the folder's first is {size[0]}x{size[1]}"
        )
    return img


def source_info(path: str | os.PathLike) -> VideoInfo:
    """``(n_frames, fps, (width, height))`` of a video file or an image folder (fps 0: unknown)."""
    p = Path(path)
    if p.is_dir():
        files = image_files(p)
        h, w = _folder_frame(files[0], None).shape[:2]
        return VideoInfo(len(files), 0.0, (w, h))
    if not p.exists():
        raise DataNotFoundError(f"video {p} does not exist")
    return video_info(p)


def iter_source_frames(
    path: str | os.PathLike, indices: Iterable[int] | None = None
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(index, BGR frame)`` of a video file or an image folder, like :func:`iter_frames`."""
    p = Path(path)
    if not p.is_dir():
        yield from iter_frames(p, indices)
        return
    files = image_files(p)
    wanted = range(len(files)) if indices is None else sorted(set(int(i) for i in indices))
    size = None
    for i in wanted:
        if not 0 <= i < len(files):
            raise InvalidInputError(f"image folder {p} has {len(files)} images; frame {i} was asked for")
        img = _folder_frame(files[i], size)
        size = (img.shape[1], img.shape[0])
        yield i, img
