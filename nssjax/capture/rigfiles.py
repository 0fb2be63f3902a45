"""Calibration files of other tools: Pose2Sim / Anipose / FreeMoCap TOML, Qualisys, EasyMocap.

Every reader returns a :class:`~nssjax.capture.cameras.Rig` in nssjax's conventions
(world -> camera ``x_cam = R X + t``, lengths in mm, OpenCV pixel centres and distortion).
Each format has its own module, re-exported here: :mod:`~nssjax.capture.rig_toml` (TOML),
:mod:`~nssjax.capture.rig_qualisys` (``.qca.txt``) and :mod:`~nssjax.capture.rig_easymocap`
(``intri.yml`` + ``extri.yml``). :func:`detect_rig_format` tells the formats apart.

:func:`fit_rig_to_videos` checks a rig's image sizes against the videos it is used with.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

from ..errors import DataNotFoundError, InvalidInputError
from ._rigfile_common import UNITS_MM as UNITS_MM
from ._rigfile_common import _make_rig as _make_rig
from ._rigfile_common import _unit_mm as _unit_mm
from .cameras import Camera, Rig
from .rig_easymocap import _BARE_KEY as _BARE_KEY
from .rig_easymocap import _easymocap_paths as _easymocap_paths
from .rig_easymocap import read_easymocap, write_easymocap
from .rig_qualisys import _natural_key as _natural_key
from .rig_qualisys import read_qualisys
from .rig_toml import _NOT_CAMERAS as _NOT_CAMERAS
from .rig_toml import _dist_4_or_5 as _dist_4_or_5
from .rig_toml import _numbers as _numbers
from .rig_toml import _toml_camera as _toml_camera
from .rig_toml import _toml_list as _toml_list
from .rig_toml import _toml_str as _toml_str
from .rig_toml import read_toml_rig, write_toml_rig

__all__ = [
    "read_toml_rig",
    "write_toml_rig",
    "read_qualisys",
    "read_easymocap",
    "write_easymocap",
    "detect_rig_format",
    "fit_rig_to_videos",
]
# the private names imported ``as`` themselves are only re-exported, for those who import them from here


# -- dispatch and video sizes ----------------------------------------------------------------
def detect_rig_format(path: str | os.PathLike) -> str:
    """Which rig format ``path`` holds: ``"toml"``, ``"qualisys"``, ``"easymocap"`` (a folder
    with intri.yml and extri.yml, or one of them), ``"opencv"`` (a FileStorage rig file) or
    ``"opencv_folder"`` (sub-folders each with a config.xml/.yml)."""
    p = Path(path)
    if not p.exists():
        raise DataNotFoundError(f"rig {p} does not exist")
    if p.is_dir():
        if (p / "intri.yml").is_file() and (p / "extri.yml").is_file():
            return "easymocap"
        if any(q.suffix.lower() in (".xml", ".yml", ".yaml", ".json") for q in p.glob("*/config.*")):
            return "opencv_folder"
        raise InvalidInputError(
            f"{p}: a rig folder holds intri.yml + extri.yml (EasyMocap) or sub-folders with a config.xml each"
        )
    name = p.name.lower()
    if name.endswith(".toml"):
        return "toml"
    if name.endswith(".qca.txt") or name.endswith(".qca"):
        return "qualisys"
    if name in ("intri.yml", "extri.yml") and (p.parent / "intri.yml").is_file() and (p.parent / "extri.yml").is_file():
        return "easymocap"
    if p.suffix.lower() in (".xml", ".txt"):
        with open(p, "rb") as f:
            head = f.read(4096).decode("utf-8", errors="replace")
        if "<calibration" in head:
            return "qualisys"
        if p.suffix.lower() == ".xml":
            return "opencv"
    if p.suffix.lower() in (".yml", ".yaml", ".json"):
        return "opencv"
    raise InvalidInputError(
        f"{p}: unknown rig format; nssjax reads .toml (Pose2Sim/Anipose/FreeMoCap), .qca.txt (Qualisys), "
        "EasyMocap folders (intri.yml + extri.yml) and OpenCV FileStorage .xml/.yml/.json rig files"
    )


def _scaled(cam: Camera, s: float) -> Camera:
    K = cam.K.copy()
    K[0, 0] *= s
    K[1, 1] *= s
    K[0, 1] *= s
    K[:2, 2] = (K[:2, 2] + 0.5) * s - 0.5
    size = None if cam.image_size is None else (round(cam.image_size[0] * s), round(cam.image_size[1] * s))
    return Camera(K, cam.dist, cam.rvec, cam.tvec, size, cam.name)


def fit_rig_to_videos(
    rig: Rig, sizes: Sequence[tuple[int, int]], *, scale: float | None = None
) -> tuple[Rig, list[str]]:
    """Give each camera its video's ``(width, height)``, checking it against the calibration.

    A size within 1% of the calibrated one in each dimension, with the same aspect ratio to 1%
    (a few rows cropped or padded by the encoder: pose2sim_balancing's 1080 x 1920 videos
    against a calibrated 1088 x 1920) keeps K as it is and adds a warning; anything else
    raises. ``scale`` (e.g. 0.5 for videos downscaled after calibration) scales K first
    (``f s``; ``(c + 0.5) s - 0.5``) and the calibrated size with it. Cameras without a
    calibrated size take the video's. Returns ``(rig, warnings)``.
    """
    if len(sizes) != len(rig):
        raise InvalidInputError(f"{len(sizes)} video sizes for {len(rig)} cameras ({', '.join(rig.names)})")
    if scale is not None and (
        isinstance(scale, bool) or not isinstance(scale, int | float) or not math.isfinite(scale) or scale <= 0
    ):
        raise InvalidInputError(f"scale must be a positive number (0.5 for half-size videos), got {scale!r}")
    cams, warnings = [], []
    for cam, size in zip(rig, sizes, strict=True):
        w, h = (int(v) for v in size)
        if w < 1 or h < 1:
            raise InvalidInputError(f"camera {cam.name!r}: video size must be (width, height) > 0, got {size}")
        if scale is not None and scale != 1:
            cam = _scaled(cam, float(scale))
        if cam.image_size is not None and cam.image_size != (w, h):
            W, H = cam.image_size
            near = abs(w - W) <= 0.01 * W and abs(h - H) <= 0.01 * H
            if not (near and abs((w / h) / (W / H) - 1) <= 0.01):
                hint = ""
                if abs((w / h) / (W / H) - 1) <= 0.01:
                    hint = f" (the video looks scaled by {w / W:.4g}: pass scale={w / W:.4g} if so)"
                elif abs((w / h) / (H / W) - 1) <= 0.01:
                    hint = " (width and height look swapped: a rotated video needs a rotated calibration)"
                raise InvalidInputError(
                    f"camera {cam.name!r}: its video is {w}x{h} but it was calibrated at {W}x{H}"
                    f"{' after scale=' + format(scale, 'g') if scale not in (None, 1) else ''}{hint}; "
                    "pass scale= for videos resized after calibration, otherwise recalibrate at the video's size"
                )
            warnings.append(
                f"camera {cam.name!r}: video {w}x{h}, calibrated {W}x{H}; K kept as it is "
                "(a few border pixels cropped or padded)"
            )
        cams.append(cam.with_image_size((w, h)))
    return Rig(tuple(cams)), warnings
