"""Biovision BVH motion files: ``parse`` (the data, reading, forward kinematics) and ``write``."""

from .parse import BVH, FK, FRAME_TIME_RANGE, MAX_DURATION_S, BVHJoint, bvh_forward_kinematics, parse_bvh, read_bvh
from .write import bvh_from_rotations, format_bvh, write_bvh

__all__ = [
    "BVH",
    "BVHJoint",
    "FK",
    "FRAME_TIME_RANGE",
    "MAX_DURATION_S",
    "bvh_forward_kinematics",
    "bvh_from_rotations",
    "format_bvh",
    "parse_bvh",
    "read_bvh",
    "write_bvh",
]
