"""C3D files (the biomechanics point format) through ezc3d, the optional extra ``nssjax[c3d]``.

A motion's joints are written as points with the TRC files' Pose2Sim marker names
(:data:`nssjax.io.trc.MARKERS`; ``POINT:DESCRIPTIONS`` names the nssjax joint), ``POINT:RATE`` the
capture rate, ``POINT:UNITS`` the length unit (mm by default) and the axes of ``up`` as in the TRC
files (``"y"``: file ``(X, Y, Z)`` = world ``(Y, Z, X)``). C3D stores points as 32-bit floats: a
coordinate of up to 2 m (2048 mm) is kept to 6e-5 mm, up to 4 m to 1.2e-4 mm. Every frame has a
pose, so every residual is 0 (valid); the group ``NSSJAX`` holds ``FILL`` (how each frame got its
pose: measured, interpolated, held, fitted) and ``ARM1_SIDE``.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import NssjaxError
from .atomic import atomic_path

__all__ = ["C3D_UNITS", "check_ezc3d", "write_c3d"]

C3D_UNITS = ("mm", "cm", "m")

_JOINT_OF = {
    "Head": "head", "Neck": "chest",
}  # fmt: skip


def check_ezc3d() -> None:
    """Raise nssjax's error, saying what to install, when ezc3d is missing."""
    if importlib.util.find_spec("ezc3d") is None:
        raise NssjaxError("writing .c3d files needs ezc3d, which is not installed: pip install 'nssjax[c3d]'")


def write_c3d(path: str | os.PathLike, motion, *, units: str = "mm", up: str = "z") -> Path:
    """Write ``motion``'s joints as Pose2Sim-named C3D points (the module docstring), atomically.

    Warns (``UserWarning``) when the motion's sides are unknown (arm1 is then written as R), as
    :func:`nssjax.io.trc.write_trc` does.
    """
    from .trc import _SIDED, _convert, trc_markers

    check_ezc3d()
    import ezc3d

    _convert(np.zeros((0, 0, 3)), units, up)  # checks the options
    names, pos_mm, warning = trc_markers(motion)
    if warning is not None:
        warnings.warn(warning, UserWarning, stacklevel=2)
    pos = _convert(pos_mm, units, up)  # (T, M, 3)
    T, M = pos.shape[:2]
    n_right, n_left = (2, 1) if motion.arm1_side == "left" else (1, 2)
    descriptions = [
        _JOINT_OF.get(n) or _SIDED[n[1:]].format(n_right if n[0] == "R" else n_left) for n in names
    ]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(motion.fps)]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(names)
    c["parameters"]["POINT"]["DESCRIPTIONS"]["value"] = descriptions
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    points = np.ones((4, M, T))
    points[:3] = np.transpose(pos, (2, 1, 0))
    c["data"]["points"] = points
    c.add_parameter("NSSJAX", "FILL", [f.name.lower() for f in motion.fill])
    c.add_parameter("NSSJAX", "ARM1_SIDE", [motion.arm1_side or "unknown"])
    with atomic_path(path) as tmp:
        c.write(str(tmp))
    return Path(path)
