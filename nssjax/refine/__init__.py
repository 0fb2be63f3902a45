"""Model-based refinement: the model-free pose polished by fitting the articulated model's
surface to the voxels (least squares with optimistix; bounded with jaxopt).

>>> from nssjax.refine import RefineConfig, refine_motion
>>> # motion = refine_motion(nssjax.run_sequence(volumes, fps=10), RefineConfig(solver="lm"))
"""

from .api import (
    RefinedPose,
    RefineReport,
    fit_poses,
    make_frames,
    refine_frame,
    refine_motion,
    refine_motion_with_report,
    refine_posture,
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
