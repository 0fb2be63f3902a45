"""The recovered skeleton drawn over the camera frames it was captured from.

:func:`draw_overlays` takes a :class:`~nssjax.sequence.Motion` and the
:class:`~nssjax.io.volumes.CaptureRecord` of the sequence it came from (``nssjax capture``
stores it), reads every camera's frames at the recorded frame indices (videos or image
folders), projects the motion's joints with :meth:`Camera.project` and draws per camera

- the bones as lines: the spine and head in white, the left limbs in blue and the right in
  red when the motion knows its sides (``Motion.arm1_side``), else the arm1/leg1 side in
  yellow and the other in magenta;
- the joints as filled dots on measured frames (a posture of their own) and as hollow
  circles on filled frames, with the frame's number and how it was posed in the corner;
- the silhouette's outline in green when the record names mask folders.

It writes ``<camera>_overlay.png``, a contact sheet of up to ``max_sheet_frames`` frames
spread over the sequence, and ``<camera>_overlay.mp4`` (mp4v) of every frame, atomically.
Colours are BGR (OpenCV's order).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import cv2
import numpy as np

from ..errors import InvalidInputError, NssjaxError
from ..io.atomic import atomic_open, atomic_path
from ..kinematics.model import JOINT_BONES

__all__ = ["BONES", "draw_overlays", "overlay_frame"]

BONES = JOINT_BONES  # bones as pairs of ``JOINT_NAMES`` (kinematics.model)

_CENTRE = (255, 255, 255)
_LEFT, _RIGHT = (255, 140, 0), (40, 40, 255)
_SIDE1, _SIDE2 = (0, 230, 255), (255, 0, 255)
_MASK = (60, 220, 60)
_SHEET_TILE_HEIGHT = 480
_VIDEO_MAX_HEIGHT = 960


def _limb_colours(arm1_side: str | None) -> tuple[tuple[int, int, int], tuple[int, int, int], tuple[str, str]]:
    if arm1_side == "left":
        return _LEFT, _RIGHT, ("L", "R")
    if arm1_side == "right":
        return _RIGHT, _LEFT, ("R", "L")
    return _SIDE1, _SIDE2, ("side 1", "side 2")


def _colour(a: str, b: str, c1, c2):
    name = b if b.startswith(("arm", "leg")) else a
    if name.startswith(("arm1", "leg1")):
        return c1
    if name.startswith(("arm2", "leg2")):
        return c2
    return _CENTRE


def overlay_frame(
    image: np.ndarray,
    uv: np.ndarray,
    seen: np.ndarray,
    *,
    joint_names: tuple[str, ...],
    arm1_side: str | None,
    measured: bool,
    label: str,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """One frame with its skeleton drawn (a copy): ``uv`` (J, 2) pixels of the joints, ``seen``
    (J,) where the projection means anything (in front of the camera, in the image)."""
    out = image.copy()
    h, w = out.shape[:2]
    scale = max(1.0, h / 720)
    thick = max(2, round(2 * scale))
    if mask is not None:
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, _MASK, max(1, thick // 2), cv2.LINE_AA)
    c1, c2, names = _limb_colours(arm1_side)
    index = {n: i for i, n in enumerate(joint_names)}
    px = np.round(uv).astype(np.int64)
    for a, b in BONES:
        i, j = index[a], index[b]
        if seen[i] and seen[j]:
            cv2.line(out, tuple(map(int, px[i])), tuple(map(int, px[j])), _colour(a, b, c1, c2), thick, cv2.LINE_AA)
    r = max(3, round(4 * scale))
    for k, n in enumerate(joint_names):
        if seen[k]:
            col = _colour(n, n, c1, c2)
            cv2.circle(out, tuple(map(int, px[k])), r, col, -1 if measured else max(1, thick // 2), cv2.LINE_AA)
    font, fs = cv2.FONT_HERSHEY_SIMPLEX, 0.7 * scale
    lines = [(label, (0, 220, 0) if measured else (0, 165, 255)), (f"{names[0]}", c1), (f"{names[1]}", c2)]
    y = round(30 * scale)
    for text, col in lines:
        cv2.putText(out, text, (round(10 * scale), y), font, fs, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.putText(out, text, (round(10 * scale), y), font, fs, col, thick, cv2.LINE_AA)
        y += round(30 * scale)
    return out


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "camera"


def _sheet(tiles: list[np.ndarray]) -> np.ndarray:
    n = len(tiles)
    h, w = tiles[0].shape[:2]
    cols = int(np.ceil(np.sqrt(n * h / w)))  # a roughly square sheet
    cols = max(1, min(n, cols))
    rows = int(np.ceil(n / cols))
    sheet = np.zeros((rows * h, cols * w, 3), np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = t
    return sheet


def _resize(img: np.ndarray, height: int) -> np.ndarray:
    h, w = img.shape[:2]
    if h <= height:
        return img
    f = height / h
    return cv2.resize(img, (max(2, round(w * f / 2) * 2), height), interpolation=cv2.INTER_AREA)


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise NssjaxError(f"OpenCV could not encode {path}")
    with atomic_open(path, "wb") as f:
        f.write(buf.tobytes())


def draw_overlays(motion, capture, out_dir: str | os.PathLike, *, max_sheet_frames: int = 12) -> list[Path]:
    """Draw ``motion``'s skeleton over the frames of every camera of ``capture``; returns the files.

    Args:
        motion: a :class:`~nssjax.sequence.Motion` with one frame per recorded frame index.
        capture: the :class:`~nssjax.io.volumes.CaptureRecord` of the sequence the motion came from.
        out_dir: folder for ``<camera>_overlay.png`` (contact sheet) and ``<camera>_overlay.mp4``
            (created if missing).
        max_sheet_frames: frames on a contact sheet, spread evenly over the sequence.
    """
    from ..capture.masks import image_files, iter_source_frames, read_mask

    T = motion.n_frames
    if len(capture.frame_indices) != T:
        raise InvalidInputError(
            f"the motion has {T} frames but the capture record {len(capture.frame_indices)} frame indices"
        )
    if T > 1 and np.any(np.diff(capture.frame_indices) <= 0):
        raise InvalidInputError("the capture record's frame indices must increase (one video frame per volume)")
    if max_sheet_frames < 1:
        raise InvalidInputError(f"max_sheet_frames must be >= 1, got {max_sheet_frames}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"overlay folder {out} is a file")
    out.mkdir(parents=True, exist_ok=True)
    joints = np.asarray(motion.joints, dtype=np.float64)
    names = tuple(motion.joint_names)
    side = motion.arm1_side
    fills = motion.fill
    measured = motion.measured
    idx = [int(i) for i in capture.frame_indices]
    on_sheet = set(np.unique(np.linspace(0, T - 1, min(T, max_sheet_frames)).round().astype(int)).tolist())
    fps = float(motion.fps) if motion.fps > 0 else 10.0
    written: list[Path] = []
    for c, cam in enumerate(capture.rig):
        masks = image_files(capture.masks[c], what="mask folder") if capture.masks is not None else None
        stem = out / f"{_safe(cam.name)}_overlay"
        tiles = []
        writer = None
        mp4 = stem.with_suffix(".mp4")
        with atomic_path(mp4) as tmp:
            try:
                t = -1
                for t, (i, frame) in enumerate(iter_source_frames(capture.videos[c], idx)):
                    if (frame.shape[1], frame.shape[0]) != tuple(cam.image_size):
                        raise InvalidInputError(
                            f"{capture.videos[c]} frame {i} is {frame.shape[1]}x{frame.shape[0]}, camera "
                            f"{cam.name} is calibrated for {cam.image_size[0]}x{cam.image_size[1]}"
                        )
                    uv, seen = cam.project_visible(joints[t])
                    mask = read_mask(masks[i], size=cam.image_size) if masks is not None and i < len(masks) else None
                    img = overlay_frame(
                        frame, uv, seen, joint_names=names, arm1_side=side, measured=bool(measured[t]),
                        label=f"{cam.name} frame {i}: {fills[t].name.lower()}", mask=mask,
                    )  # fmt: skip
                    if t in on_sheet:
                        tiles.append(_resize(img, _SHEET_TILE_HEIGHT))
                    small = _resize(img, _VIDEO_MAX_HEIGHT)
                    if writer is None:
                        size = (small.shape[1] // 2 * 2, small.shape[0] // 2 * 2)
                        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
                        if not writer.isOpened():
                            raise NssjaxError(f"OpenCV cannot write an mp4v video to {mp4}")
                    writer.write(np.ascontiguousarray(small[: size[1], : size[0]]))
                if t + 1 < T:
                    raise InvalidInputError(f"{capture.videos[c]} gave {t + 1} of the {T} recorded frames")
            finally:
                if writer is not None:
                    writer.release()
        png = stem.with_suffix(".png")
        _write_png(png, _sheet(tiles))
        written += [png, mp4]
    return written
