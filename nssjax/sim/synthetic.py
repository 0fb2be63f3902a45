"""A BVH of a procedural motion of the canonical skeleton (``nssjax.synth``), to drive the
simulation with a motion whose joint rotations are known exactly.

The hierarchy is the canonical one (``JOINT_PARENTS``) with offsets = the rest-pose bones of
``rest_joints`` (mm, Z up); the extremities (head top, hand ends, toes) become End Sites. The
procedural motions' local rotations rotate the subtree below each joint about it, which is
what a BVH joint's rotation does, so forward kinematics of the BVH gives the motion's joints.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..io.bvh import BVH, bvh_from_rotations
from ..synth.body import rest_joints
from ..synth.motions import JointMotion
from ..synth.skeleton import JOINT_PARENTS, JOINTS

__all__ = ["joint_motion_bvh"]

_ENDS = {"head_top": "head", "l_hand_end": "l_wrist", "r_hand_end": "r_wrist", "l_toe": "l_ankle", "r_toe": "r_ankle"}


def joint_motion_bvh(motion: JointMotion, channel_order: str = "ZXY") -> BVH:
    """The BVH (mm, Z up) of a procedural :class:`JointMotion` (one with ``local_rotations``)."""
    if motion.local_rotations is None:
        raise InvalidInputError(f"motion {motion.name!r} has no local rotations (only procedural motions do)")
    rest = rest_joints(motion.proportions)
    keep = [j for j in JOINTS if j not in _ENDS]
    ix = {j: k for k, j in enumerate(keep)}
    parents = [-1 if JOINT_PARENTS[j] is None else ix[JOINT_PARENTS[j]] for j in keep]
    offsets = np.array(
        [rest[JOINTS.index(j)] - (rest[JOINTS.index(JOINT_PARENTS[j])] if JOINT_PARENTS[j] else 0.0) for j in keep]
    )
    ends = {parent: rest[JOINTS.index(end)] - rest[JOINTS.index(parent)] for end, parent in _ENDS.items()}
    R = motion.local_rotations[:, [JOINTS.index(j) for j in keep]]
    root = motion.joints[:, JOINTS.index("pelvis")]
    return bvh_from_rotations(keep, parents, offsets, root, R, 1.0 / motion.fps, channel_order, ends)
