"""Qualisys ``.qca.txt`` calibrations: :func:`read_qualisys`.

*Qualisys* ``.qca.txt`` (XML): per ``<camera serial=..>`` a ``<transform>`` whose x, y, z
are the camera centre in world mm and whose r11..r33, read row by row, are the rotation
world -> Qualisys camera; the Qualisys camera looks along its -z with y up, so OpenCV's
camera is that one turned by pi about x: ``R = diag(1, -1, -1) M``, ``t = -R C``.
``<intrinsic>`` focal lengths and centre points are in 1/64 pixel; the centre is measured
from ``<fov_video>``'s left/top, which also gives the image size (right - left + 1, ...).
Pose2Sim's converter divides the distortion coefficients by 64 as well; ``distortion=``
says whether to do so (see :func:`read_qualisys`).
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from typing import Literal

import numpy as np

from ..errors import InvalidInputError
from ._filestorage import existing_file
from ._rigfile_common import _make_rig
from .cameras import Camera, Rig

__all__ = ["read_qualisys"]


def read_qualisys(path: str | os.PathLike, *, distortion: Literal["pose2sim", "file"] = "pose2sim") -> Rig:
    """Read the video cameras of a Qualisys ``.qca.txt`` calibration (see the module docstring).

    Cameras whose ``model`` is a marker camera are left out (video, hybrid, "none" or no model
    are kept, as Pose2Sim does), in natural order of their serials, each named by its serial.

    Args:
        distortion: ``"pose2sim"`` divides the file's distortion coefficients by 64, as
            Pose2Sim's converter does (so the rig equals Pose2Sim's TOML of the same file);
            ``"file"`` takes them as they are. Qualisys documents neither; check which
            reprojects your data better when distortion matters.
    """
    p = existing_file(path, "Qualisys calibration")
    if distortion not in ("pose2sim", "file"):
        raise InvalidInputError(f"distortion must be 'pose2sim' or 'file', got {distortion!r}")
    try:
        root = ET.parse(p).getroot()
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"{p}: not a readable Qualisys XML file ({exc})") from exc
    tags = root.findall("cameras/camera")
    if root.tag != "calibration" or not tags:
        raise InvalidInputError(f"{p}: a Qualisys calibration has <calibration><cameras><camera ...>; found none")
    d_scale = 1 / 64 if distortion == "pose2sim" else 1.0
    cams = []
    for i, tag in enumerate(tags):
        serial = tag.get("serial", f"camera {i + 1}")
        model = tag.get("model")
        if model is not None and not any(m in model.lower() for m in ("video", "hybrid", "none")):
            continue  # a marker camera: no video to carve from

        def num(element: str, attr: str, serial=serial, tag=tag) -> float:
            e = tag.find(element)
            if e is None:
                raise InvalidInputError(f"{p}: camera {serial!r} has no <{element}>")
            v = e.get(attr)
            if v is None:
                raise InvalidInputError(f"{p}: camera {serial!r} <{element}> has no '{attr}'")
            try:
                x = float(v)
            except ValueError:
                raise InvalidInputError(f"{p}: camera {serial!r} <{element}> '{attr}' is not a number: {v!r}") from None
            if not math.isfinite(x):
                raise InvalidInputError(f"{p}: camera {serial!r} <{element}> '{attr}' is not finite: {v!r}")
            return x

        rot = tag.get("viewrotation", "0")
        if rot.strip() not in ("0", "0.0"):
            raise InvalidInputError(
                f"{p}: camera {serial!r} 'viewrotation' is {rot!r}; only 0 is supported (export the "
                "calibration with the view unrotated, or rotate the videos and calibration first)"
            )
        left, top = num("fov_video", "left"), num("fov_video", "top")
        size = (round(num("fov_video", "right") - left + 1), round(num("fov_video", "bottom") - top + 1))
        K = np.array(
            [
                [num("intrinsic", "focalLengthU") / 64, 0.0, num("intrinsic", "centerPointU") / 64 - left],
                [0.0, num("intrinsic", "focalLengthV") / 64, num("intrinsic", "centerPointV") / 64 - top],
                [0.0, 0.0, 1.0],
            ]
        )
        k = [num("intrinsic", a) for a in ("radialDistortion1", "radialDistortion2")]
        k += [num("intrinsic", a) for a in ("tangentalDistortion1", "tangentalDistortion2")]
        e = tag.find("intrinsic")
        if e is not None and e.get("radialDistortion3") is not None:
            k3 = num("intrinsic", "radialDistortion3")
            if k3 != 0:
                k.append(k3)
        M = np.array([[num("transform", f"r{r}{c}") for c in "123"] for r in "123"])
        if not np.allclose(M @ M.T, np.eye(3), atol=1e-6) or np.linalg.det(M) < 0:
            raise InvalidInputError(f"{p}: camera {serial!r} <transform> r11..r33 is not a rotation matrix")
        C = np.array([num("transform", a) for a in "xyz"])
        R = np.diag([1.0, -1.0, -1.0]) @ M
        try:
            cams.append((serial, Camera(K, np.array(k) * d_scale, R, -R @ C, size, name=serial)))
        except InvalidInputError as exc:
            raise InvalidInputError(f"{p}: camera {serial!r}: {exc}") from exc
    cams.sort(key=lambda sc: _natural_key(sc[0]))
    return _make_rig(p, [c for _, c in cams])


def _natural_key(s: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]
