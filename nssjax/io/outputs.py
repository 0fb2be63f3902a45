"""A motion's output files by extension: the formats ``nssjax run -o FILE`` writes.

:data:`OUTPUT_FORMATS` maps each extension to what it holds; :func:`check_output_paths` checks a
list of outputs before any work and :func:`write_outputs` writes them, each atomically. ``units``
None gives each format's default (TRC m, BVH / CSV / C3D / PLY mm; the NPZ is always mm, Z up);
``up`` and ``channel_order`` as for :meth:`nssjax.Motion.as_bvh` (BVH and CSV) and
:func:`nssjax.io.trc.write_trc` (TRC, C3D, PLY).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..errors import InvalidInputError

__all__ = ["DEFAULT_UNITS", "OUTPUT_FORMATS", "check_output_paths", "write_outputs"]

OUTPUT_FORMATS: dict[str, str] = {
    ".bvh": "BVH motion (rotations of the normalized model; mm)",
    ".trc": "TRC markers (Pose2Sim names; m)",
    ".csv": "joint angles, one row a frame (time, fill, root position, each joint's Euler angles in degrees "
    "in --channel-order, the BVH's channels; mm)",
    ".npz": "NumPy archive (joints, local and global rotations, fill status and reasons, the model; always mm, Z up)",
    ".c3d": "C3D points (the TRC's Pose2Sim marker names; mm; needs `pip install 'nssjax[c3d]'`)",
    ".ply": "PLY joints and bones of every frame in one file (vertex properties frame and joint; mm)",
}
"""Extension -> what the file holds."""

DEFAULT_UNITS = {".bvh": "mm", ".trc": "m", ".csv": "mm", ".npz": "mm", ".c3d": "mm", ".ply": "mm"}


def check_output_paths(paths: Sequence[Path]) -> list[Path]:
    """The outputs as Paths after checking that each has a known extension, that no file is named
    twice, that each folder exists and is writable, and that a ``.c3d`` output's ezc3d is installed."""
    from .atomic import check_output_path
    from .c3d import check_ezc3d

    outs = [Path(p) for p in paths]
    if not outs:
        raise InvalidInputError("give at least one output file (-o FILE)")
    known = ", ".join(OUTPUT_FORMATS)
    for out in outs:
        if out.suffix.lower() not in OUTPUT_FORMATS:
            raise InvalidInputError(
                f"--output {out}: unknown format {out.suffix or '(no extension)'!r}; name a file ending in {known}"
            )
    resolved = [o.resolve() for o in outs]
    if len(set(resolved)) != len(resolved):
        raise InvalidInputError(f"--output names the same file twice: {[str(o) for o in outs]}")
    if any(o.suffix.lower() == ".c3d" for o in outs):
        check_ezc3d()
    return [check_output_path(o) for o in outs]


def write_outputs(
    motion, paths: Sequence[Path], *, units: str | None = None, up: str = "z", channel_order: str = "ZXY"
) -> list[Path]:
    """Write ``motion`` to every path in ``paths`` (the format from the extension); return the files written."""
    from .angles_csv import write_angles_csv
    from .c3d import write_c3d
    from .motion_npz import write_motion_npz
    from .ply import write_joints_ply
    from .trc import write_trc

    written = []
    for p in check_output_paths(paths):
        ext = p.suffix.lower()
        u = units or DEFAULT_UNITS[ext]
        if ext == ".bvh":
            written.append(motion.to_bvh(p, channel_order=channel_order, units=u, up=up))
        elif ext == ".trc":
            written.append(write_trc(p, motion, units=u, up=up))
        elif ext == ".csv":
            written.append(write_angles_csv(p, motion, units=u, up=up, channel_order=channel_order))
        elif ext == ".npz":
            written.append(write_motion_npz(p, motion))
        elif ext == ".c3d":
            written.append(write_c3d(p, motion, units=u, up=up))
        else:
            written.append(write_joints_ply(p, motion, units=u, up=up))
    return written
