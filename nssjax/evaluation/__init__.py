"""Scores against synthetic ground truth: a skeleton curve's (``curve``: limbs matched by their
voxels' labels, distance to the true bones, coverage) and a motion's (``motion``: joint errors,
bone directions, one side assignment per sequence)."""

from .curve import CurveScore, LimbScore, SkeletonScore, sample_segments, score_curve, score_skeleton
from .motion import BONES, GT_JOINTS, TARGET_JOINTS, MotionScore, gt_joint_names, score_motion

__all__ = [
    "BONES",
    "GT_JOINTS",
    "TARGET_JOINTS",
    "CurveScore",
    "LimbScore",
    "MotionScore",
    "SkeletonScore",
    "gt_joint_names",
    "sample_segments",
    "score_curve",
    "score_motion",
    "score_skeleton",
]
