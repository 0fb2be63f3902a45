"""TRC marker files (the OpenSim / Pose2Sim layout): a motion's joints as named 3-D markers.

The file is tab-separated text, five header lines then one row per frame::

    PathFileType  4  (X/Y/Z)  NAME.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    60  60  100  14  m  60  1  100
    Frame#  Time  Head  <tab><tab>  Neck  <tab><tab> ...
    <tab>  <tab>  X1  Y1  Z1  X2  Y2  Z2 ...
    1  0  x  y  z ...

Frames count from 1, time from 0 (``(frame - 1) / rate`` s); a missing value is an empty field.
Markers carry Pose2Sim's names (:data:`MARKERS`): ``Head, Neck, RShoulder, RElbow, RWrist, RHip,
RKnee, RAnkle, LShoulder, LElbow, LWrist, LHip, LKnee, LAnkle`` from a :class:`~nssjax.sequence.Motion`'s
joints (``kinematics.model.JOINT_NAMES``): the head is ``head``, the neck ``chest``, a shoulder
``armN_root``, an elbow ``armN_bend``, a wrist ``armN_wrist``, a hip ``legN_root``, a knee
``legN_bend``, an ankle ``legN_tip``; arm1 and leg1 are on the side ``motion.arm1_side``.

Axes: ``up="z"`` keeps the volumes' Z-up world; ``up="y"`` converts as Pose2Sim does
(``zup2yup``): file ``(X, Y, Z)`` = world ``(Y, Z, X)``, a rotation, so the frame stays right-handed.
"""

from __future__ import annotations

import csv
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from .atomic import atomic_open

__all__ = ["MARKERS", "TRC", "TRC_UNITS", "TRC_UP", "trc_markers", "write_trc", "write_trc_markers", "read_trc"]

TRC_UNITS = {"mm": 1.0, "cm": 0.1, "m": 0.001}
"""File units and their scale from mm."""

TRC_UP = {"z": (0, 1, 2), "y": (1, 2, 0)}
"""File axis (X, Y, Z) -> world axis index: ``y`` is Pose2Sim's Z-up to Y-up conversion."""

# Pose2Sim marker (without its R/L) -> the joint, {} = the limb's number (1 or 2)
_SIDED = {
    "Shoulder": "arm{}_root", "Elbow": "arm{}_bend", "Wrist": "arm{}_wrist",
    "Hip": "leg{}_root", "Knee": "leg{}_bend", "Ankle": "leg{}_tip",
}  # fmt: skip
MARKERS: tuple[str, ...] = (
    "Head", "Neck", "RShoulder", "RElbow", "RWrist", "RHip", "RKnee", "RAnkle",
    "LShoulder", "LElbow", "LWrist", "LHip", "LKnee", "LAnkle",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class TRC:
    """A TRC file read back: ``positions[t, m]`` of marker ``names[m]`` in ``units``, file axes."""

    names: tuple[str, ...]
    positions: Float[np.ndarray, "T M 3"]
    frames: np.ndarray
    times: np.ndarray
    rate: float
    units: str
    path_line: tuple[str, ...]

    def marker(self, name: str) -> Float[np.ndarray, "T 3"]:
        return self.positions[:, self.names.index(name)]


def trc_markers(motion) -> tuple[tuple[str, ...], Float[np.ndarray, "T M 3"], str | None]:
    """``(names, positions_mm, warning)``: a motion's joints as Pose2Sim-named markers (world mm).

    ``warning`` is a sentence when the motion does not know which side arm1 is on (arm1 and
    leg1 are then written as the right side), else None.
    """
    from ..kinematics.model import JOINT_NAMES

    side = motion.arm1_side
    warning = None
    if side is None:
        warning = (
            "the motion does not know which side of the body arm1 is on; its arm1/leg1 are written as "
            "the right (R) markers and arm2/leg2 as the left (L): R and L may be swapped"
        )
    n_right, n_left = (2, 1) if side == "left" else (1, 2)
    joints = np.asarray(motion.joints, dtype=np.float64)
    names, cols = [], []
    for m in MARKERS:
        if m == "Head":
            j = "head"
        elif m == "Neck":
            j = "chest"
        else:
            j = _SIDED[m[1:]].format(n_right if m[0] == "R" else n_left)
        if j in JOINT_NAMES:
            names.append(m)
            cols.append(JOINT_NAMES.index(j))
    return tuple(names), joints[:, cols], warning


def _convert(positions_mm: np.ndarray, units: str, up: str) -> np.ndarray:
    if units not in TRC_UNITS:
        raise InvalidInputError(f"TRC units must be one of {sorted(TRC_UNITS)}, got {units!r}")
    if up not in TRC_UP:
        raise InvalidInputError(f"TRC up axis must be one of {sorted(TRC_UP)}, got {up!r}")
    return positions_mm[..., list(TRC_UP[up])] * TRC_UNITS[units]


def _number(v: float) -> str:
    return f"{v:.10g}" if np.isfinite(v) else ""


def write_trc_markers(
    path: str | os.PathLike,
    names: tuple[str, ...] | list[str],
    positions_mm: Float[np.ndarray, "T M 3"],
    fps: float,
    *,
    units: str = "m",
    up: str = "z",
) -> Path:
    """Write markers ``positions_mm[t, m]`` (world mm, Z up) of ``names`` at ``fps`` Hz as a TRC file,
    atomically (see the module docstring for ``units`` and ``up``)."""
    p = Path(path)
    pos = np.asarray(positions_mm, dtype=np.float64)
    names = tuple(str(n) for n in names)
    if pos.ndim != 3 or pos.shape[1:] != (len(names), 3):
        raise InvalidInputError(f"marker positions must be (T, {len(names)}, 3), got {pos.shape}")
    if len(set(names)) != len(names) or any(not n or "\t" in n for n in names):
        raise InvalidInputError(f"marker names must be unique, non-empty and without tabs, got {names}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"the TRC frame rate must be positive, got {fps}")
    out = _convert(pos, units, up)
    T, M = out.shape[:2]
    rate = f"{fps:g}"
    rows = [
        ["PathFileType", "4", "(X/Y/Z)", p.name],
        ["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate", "OrigDataStartFrame",
         "OrigNumFrames"],
        [rate, rate, str(T), str(M), units, rate, "1", str(T)],
        ["Frame#", "Time", *[c for n in names for c in (n, "", "")]],
        ["", "", *[f"{a}{i + 1}" for i in range(M) for a in "XYZ"]],
    ]  # fmt: skip
    for t in range(T):
        rows.append([str(t + 1), f"{t / fps:.10g}", *[_number(v) for v in out[t].reshape(-1)]])
    with atomic_open(p, "w", encoding="utf-8", newline="") as f:
        csv.writer(f, delimiter="\t", lineterminator="\n").writerows(rows)
    return p


def write_trc(path: str | os.PathLike, motion, *, units: str = "m", up: str = "z") -> Path:
    """Write a :class:`~nssjax.sequence.Motion`'s joints as a Pose2Sim-named TRC file, atomically.

    Warns (``UserWarning``) when the motion's sides are unknown (arm1 is then written as R).
    """
    _convert(np.zeros((0, 0, 3)), units, up)  # check the options before any work
    names, pos, warning = trc_markers(motion)
    if warning is not None:
        warnings.warn(warning, UserWarning, stacklevel=2)
    return write_trc_markers(path, names, pos, motion.fps, units=units, up=up)


def _field(text: str) -> float:
    return float(text) if text.strip() else np.nan


def read_trc(path: str | os.PathLike) -> TRC:
    """Read a TRC file in the layout :func:`write_trc` writes (positions in the file's units and axes)."""
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"TRC file {p} does not exist")
    with open(p, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f, delimiter="\t"))
    if len(rows) < 5 or not rows[0] or rows[0][0] != "PathFileType" or rows[1][:2] != ["DataRate", "CameraRate"]:
        raise InvalidInputError(f"{p}: not a TRC file (no PathFileType / DataRate header)")
    head = dict(zip(rows[1], rows[2], strict=False))
    try:
        rate, n_frames, n_markers = float(head["DataRate"]), int(head["NumFrames"]), int(head["NumMarkers"])
        units = head["Units"]
    except (KeyError, ValueError) as exc:
        raise InvalidInputError(f"{p}: unreadable TRC header ({exc})") from exc
    names = tuple(n for n in rows[3][2:] if n.strip())
    if len(names) != n_markers:
        raise InvalidInputError(f"{p}: the header says {n_markers} markers, the names row has {len(names)}")
    data = [r for r in rows[5:] if any(c.strip() for c in r)]
    if len(data) != n_frames:
        raise InvalidInputError(f"{p}: the header says {n_frames} frames, the file has {len(data)}")
    try:
        frames = np.array([int(r[0]) for r in data], dtype=np.int64)
        times = np.array([float(r[1]) for r in data])
        vals = np.array(
            [[_field(c) for c in (r[2:] + [""] * 3 * n_markers)[: 3 * n_markers]] for r in data], dtype=np.float64
        )
    except (IndexError, ValueError) as exc:
        raise InvalidInputError(f"{p}: unreadable TRC data row ({exc})") from exc
    return TRC(names, vals.reshape(n_frames, n_markers, 3), frames, times, rate, units, tuple(rows[0]))
