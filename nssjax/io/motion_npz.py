"""A motion as a NumPy ``.npz`` archive: every array plain (``numpy.load(path, allow_pickle=False)``).

Lengths in mm, the volumes' world (Z up), whatever ``--units`` / ``--up`` say for the other formats:
the archive is the motion as nssjax holds it. Keys:

- ``fps`` (), ``time_s`` (T): the capture rate and each frame's time;
- ``joints`` (T, J, 3): the model's joints, ``joint_names`` (J) (``kinematics.model.JOINT_NAMES``);
- ``root_positions`` (T, 3): the pelvis; ``global_rotations`` / ``local_rotations`` (T, B, 3, 3): each
  body's frame (Z along its axis) in the world and relative to its parent's (``Motion``'s meaning);
- ``fill`` (T): ``measured``, ``interpolated``, ``held`` or ``fitted``; ``reasons`` (T): why a frame
  was filled ('' for measured frames); ``measured_joints`` (T, J, 3): a frame's own posture's joints
  (NaN where it had none);
- the model: ``body_names`` (B), ``parents`` (B, -1 for the root), ``offsets`` (B, 3: a body's
  proximal joint in its parent's frame), ``lengths`` (B), ``radii`` (B), ``bvh_names`` (B),
  ``arm1_side`` ('left', 'right' or '' when unknown);
- ``cutoff_hz`` () (NaN: no filtering), ``length_unit`` ('mm'), ``up_axis`` ('z').
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .atomic import atomic_path

__all__ = ["motion_arrays", "write_motion_npz"]


def motion_arrays(motion) -> dict[str, np.ndarray]:
    """The arrays ``write_motion_npz`` stores (the module docstring)."""
    from ..kinematics.model import JOINT_NAMES, bvh_names

    m = motion.model
    T = motion.n_frames
    return {
        "fps": np.float64(motion.fps),
        "time_s": np.arange(T, dtype=np.float64) / motion.fps,
        "joints": np.asarray(motion.joints, dtype=np.float64),
        "joint_names": np.array(JOINT_NAMES, dtype=str),
        "root_positions": np.asarray(motion.root_positions, dtype=np.float64),
        "global_rotations": np.asarray(motion.global_rotations, dtype=np.float64),
        "local_rotations": np.asarray(motion.local_rotations, dtype=np.float64),
        "fill": np.array([f.name.lower() for f in motion.fill], dtype=str).reshape(T),
        "reasons": np.array([r or "" for r in motion.reasons], dtype=str).reshape(T),
        "measured_joints": np.asarray(motion.measured_joints, dtype=np.float64),
        "body_names": np.array(m.bodies, dtype=str),
        "parents": np.asarray(m.parents, dtype=np.int64),
        "offsets": np.asarray(m.offsets, dtype=np.float64),
        "lengths": np.asarray(m.lengths, dtype=np.float64),
        "radii": np.asarray(m.radii, dtype=np.float64),
        "bvh_names": np.array(bvh_names(motion.arm1_side), dtype=str),
        "arm1_side": np.array(motion.arm1_side or "", dtype=str),
        "cutoff_hz": np.float64(np.nan if motion.cutoff_hz is None else motion.cutoff_hz),
        "length_unit": np.array("mm"),
        "up_axis": np.array("z"),
    }


def write_motion_npz(path: str | os.PathLike, motion) -> Path:
    """Write ``motion`` as a compressed ``.npz`` (the module docstring), atomically."""
    arrays = motion_arrays(motion)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return Path(path)
