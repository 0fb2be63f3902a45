"""Model-based refinement: the model-free pose polished by fitting the articulated model's
surface to the voxels (least squares with optimistix; bounded with jaxopt).

>>> import optimistix as optx
>>> from nssjax.refine import FitProblem, RefineConfig, Sampling, refine_motion, solver_named
>>> cfg = RefineConfig(FitProblem(smoothness_mm=1.0), optx.Dogleg(rtol=1e-5, atol=1e-5), Sampling(n_points=256))
>>> bounded = RefineConfig(solver=solver_named("lbfgsb"))  # by the name --refine takes: nssjax.refine.LBFGSB()
>>> # motion = refine_motion(nssjax.run_sequence(volumes, fps=10), cfg)

``RefineConfig`` holds the problem (``FitProblem``: the objective and its bounds), the solver (any
optimistix least-squares solver object, or ``LBFGSB``: jaxopt's bounded L-BFGS-B) with its
iteration limits, and the sampling of the voxels (``Sampling``).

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
from .config import LBFGSB, SOLVERS, FitProblem, RefineConfig, Sampling, solver_name, solver_named
from .model import body_distances, body_distances_reference, exp_so3, model_distance, pose_from_increment
from .solve import fit_frame, fit_frames, fit_sequence, solve_frame

__all__ = [
    "LBFGSB",
    "SOLVERS",
    "FitProblem",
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
    "Sampling",
    "solve_frame",
    "solver_name",
    "solver_named",
]

_SEQUENCE_LEVEL = ("refine_motion", "refine_motion_with_report", "refine_posture")


def __getattr__(name: str):
    if name in _SEQUENCE_LEVEL:
        from ..sequence import refinement

        return getattr(refinement, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
