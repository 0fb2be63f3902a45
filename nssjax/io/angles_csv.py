"""Joint angles as CSV: one row a frame, the BVH's channels as a table with self-describing columns.

Columns, in order::

    frame, time_s, fill, root_X_mm, root_Y_mm, root_Z_mm, Hips_Zrot_deg, Hips_Xrot_deg, Hips_Yrot_deg,
    Head_Zrot_deg, ..., LeftArm_Zrot_deg, ...

``frame`` counts from 0, ``time_s = frame / fps``, ``fill`` says how the frame got its pose
(``measured``, ``interpolated``, ``held``, ``fitted``: :class:`nssjax.Fill`). The root is the pelvis
in the file's units (``root_X_<unit>``) and axes (``up``, as :meth:`nssjax.Motion.as_bvh`). Each joint
(the BVH joint names, ``kinematics.model.bvh_names``; depth-first, parents first) has three angles
in degrees, in the column order = the rotation order ``channel_order``, composed intrinsically:
``ZXY`` is ``R = Rz(a) @ Rx(b) @ Ry(c)`` (SciPy's ``Rotation.from_euler("ZXY", [a, b, c], degrees=True)``).
A joint's rotation is its body's frame relative to its parent's, both taken from the rest pose
(torso and head upright, arms and legs hanging down): all zeros is the rest pose, and the numbers
are exactly the BVH file's channels. Angles are unwrapped over time (no 360 or 180 jumps).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from .atomic import atomic_open

__all__ = ["angle_columns", "write_angles_csv"]


def _number(v: float) -> str:
    return f"{v:.10g}"


def angle_columns(motion, *, units: str = "mm", up: str = "z", channel_order: str = "ZXY"):
    """``(names, values)``: the CSV's numeric column names after ``frame, time_s, fill`` and the
    ``(T, C)`` values (the BVH channels of ``motion.as_bvh``)."""
    bvh = motion.as_bvh(channel_order=channel_order, units=units, up=up)
    names = []
    for j in bvh.joints:
        for ch in j.channels:
            axis, kind = ch[0], ch[1:]
            names.append(f"root_{axis}_{units}" if kind == "position" else f"{j.name}_{axis}rot_deg")
    return names, np.asarray(bvh.motion, dtype=np.float64)


def write_angles_csv(
    path: str | os.PathLike, motion, *, units: str = "mm", up: str = "z", channel_order: str = "ZXY"
) -> Path:
    """Write ``motion``'s root positions and joint angles as CSV (the module docstring), atomically."""
    names, values = angle_columns(motion, units=units, up=up, channel_order=channel_order)
    rows = [["frame", "time_s", "fill", *names]]
    for t in range(values.shape[0]):
        rows.append([str(t), _number(t / motion.fps), motion.fill[t].name.lower(), *map(_number, values[t])])
    with atomic_open(path, "w", encoding="utf-8", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    return Path(path)
