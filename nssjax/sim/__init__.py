"""Drive a dynamically simulated humanoid (MuJoCo) with a captured motion, as the paper drove
its 20-DOF Adonis upper body: :func:`map_hierarchy` (BVH -> segments), :func:`build_mjcf`
(segments -> MJCF), :func:`simulate` (drive, record, judge) and :func:`save_result`.
MuJoCo is an optional extra: ``pip install 'nssjax[sim]'``; it is imported only when needed.
"""

from .drive import MAX_SPEED, UPRIGHT_DEG, SimResult, as_bvh, save_result, simulate
from .mjcf import DENSITY, SimSettings, build_mjcf, capsule_mass, load_model, require_mujoco
from .retarget import RADII, Humanoid, Segment, Targets, joint_targets, map_hierarchy
from .synthetic import joint_motion_bvh

__all__ = [
    "DENSITY", "MAX_SPEED", "RADII", "UPRIGHT_DEG",
    "Humanoid", "Segment", "SimResult", "SimSettings", "Targets",
    "as_bvh", "build_mjcf", "capsule_mass", "joint_motion_bvh", "joint_targets", "load_model",
    "map_hierarchy", "require_mujoco", "save_result", "simulate",
]  # fmt: skip
