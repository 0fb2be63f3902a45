"""Model-based refinement: the model-free pose polished by fitting the articulated model's
surface to the voxels (least squares with optimistix; bounded with jaxopt).

>>> from nssjax.refine import RefineConfig, refine_motion
>>> # motion = refine_motion(nssjax.run_sequence(volumes, fps=10), RefineConfig(solver="lm"))

``refine_posture``, ``refine_motion`` and ``refine_motion_with_report`` refine the sequence stage's
results and live in ``nssjax.sequence.refinement`` (above this package); they are re-exported
here on first use, so that importing ``nssjax.refine`` does not import the sequence stage.
"""

from .api import (
    RefinedPose,
    RefineReport,
    fit_poses,
    make_frames,
    refine_frame,
)
from .config import SOLVERS, RefineConfig
from .model import body_distances, body_distances_reference, exp_so3, model_distance, pose_from_increment
from .solve import fit_frame, fit_frames, fit_sequence, solve_frame

__all__ = [
    "SOLVERS",
    "RefineConfig",
    "RefineReport",
    "RefinedPose",
    "body_distances",
    "body_distances_reference",
    "exp_so3",
    "fit_frame",
    "fit_frames",
    "fit_poses",
    "fit_sequence",
    "make_frames",
    "model_distance",
    "pose_from_increment",
    "refine_frame",
    "refine_motion",
    "refine_motion_with_report",
    "refine_posture",
    "solve_frame",
]

_SEQUENCE_LEVEL = ("refine_motion", "refine_motion_with_report", "refine_posture")


def __getattr__(name: str):
    if name in _SEQUENCE_LEVEL:
        from ..sequence import refinement

        return getattr(refinement, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
