"""The canonical human skeleton of the synthetic ground truth, and BVH joint-name maps.

World frame: Z up, X towards the body's left, the body faces -Y; lengths in mm.
*Joints* (``JOINTS``) are ground-truth points; *parts* (``PARTS``) label voxels; *limbs*
(``LIMBS``) are the five chains that NSS should find, each attached to the torso at a root joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "JOINTS",
    "JOINT_PARENTS",
    "PARTS",
    "LIMBS",
    "ARTIFACT_LABEL",
    "Proportions",
    "BVH_NAME_MAPS",
    "joint_index",
]

JOINTS: tuple[str, ...] = (
    "pelvis", "chest", "neck", "head", "head_top",
    "l_shoulder", "l_elbow", "l_wrist", "l_hand_end",
    "r_shoulder", "r_elbow", "r_wrist", "r_hand_end",
    "l_hip", "l_knee", "l_ankle", "l_toe",
    "r_hip", "r_knee", "r_ankle", "r_toe",
)  # fmt: skip
"""``head`` is the head centre; ``*_hand_end``, ``*_toe`` and ``head_top`` are extremities."""

JOINT_PARENTS: dict[str, str | None] = {
    "pelvis": None, "chest": "pelvis", "neck": "chest", "head": "neck", "head_top": "head",
    "l_shoulder": "neck", "l_elbow": "l_shoulder", "l_wrist": "l_elbow", "l_hand_end": "l_wrist",
    "r_shoulder": "neck", "r_elbow": "r_shoulder", "r_wrist": "r_elbow", "r_hand_end": "r_wrist",
    "l_hip": "pelvis", "l_knee": "l_hip", "l_ankle": "l_knee", "l_toe": "l_ankle",
    "r_hip": "pelvis", "r_knee": "r_hip", "r_ankle": "r_knee", "r_toe": "r_ankle",
}  # fmt: skip

PARTS: tuple[str, ...] = (
    "head", "neck", "torso",
    "l_upper_arm", "l_forearm", "l_hand",
    "r_upper_arm", "r_forearm", "r_hand",
    "l_thigh", "l_shin", "l_foot",
    "r_thigh", "r_shin", "r_foot",
    "artifact",
)  # fmt: skip
"""Voxel labels index this tuple; ``-1`` marks an empty voxel, ``artifact`` a noise voxel."""

ARTIFACT_LABEL = PARTS.index("artifact")


@dataclass(frozen=True)
class Limb:
    name: str
    parts: tuple[str, ...]
    root_joint: str  # where it meets the torso
    end_joint: str  # its extremity
    joints: tuple[str, ...]  # root to end


LIMBS: tuple[Limb, ...] = (
    Limb("head", ("head", "neck"), "neck", "head_top", ("neck", "head", "head_top")),
    Limb("l_arm", ("l_upper_arm", "l_forearm", "l_hand"), "l_shoulder", "l_hand_end",
         ("l_shoulder", "l_elbow", "l_wrist", "l_hand_end")),
    Limb("r_arm", ("r_upper_arm", "r_forearm", "r_hand"), "r_shoulder", "r_hand_end",
         ("r_shoulder", "r_elbow", "r_wrist", "r_hand_end")),
    Limb("l_leg", ("l_thigh", "l_shin", "l_foot"), "l_hip", "l_toe",
         ("l_hip", "l_knee", "l_ankle", "l_toe")),
    Limb("r_leg", ("r_thigh", "r_shin", "r_foot"), "r_hip", "r_toe",
         ("r_hip", "r_knee", "r_ankle", "r_toe")),
)  # fmt: skip


def joint_index(name: str) -> int:
    return JOINTS.index(name)


@dataclass(frozen=True)
class Proportions:
    """Body proportions as fractions of stature (Drillis & Contini style segment ratios).

    Radii are multiplied by ``thickness``; lengths by ``height_mm``.
    """

    height_mm: float = 1750.0
    thickness: float = 1.0
    # vertical positions (fraction of height above the floor) of the neutral standing pose
    ankle_z: float = 0.039
    knee_z: float = 0.285
    hip_z: float = 0.530
    pelvis_z: float = 0.545
    chest_z: float = 0.720
    neck_z: float = 0.818
    head_z: float = 0.925
    # half widths
    shoulder_half_width: float = 0.129
    hip_half_width: float = 0.055
    # segment lengths
    upper_arm: float = 0.186
    forearm: float = 0.146
    hand: float = 0.108
    foot: float = 0.130
    # radii
    r_head: float = 0.060
    r_neck: float = 0.030
    r_torso: float = 0.063
    torso_half_spacing: float = 0.045  # the torso is two side-by-side capsules this far from the midline
    r_shoulder_girdle: float = 0.034
    r_upper_arm: float = 0.026
    r_forearm: float = 0.022
    r_hand: float = 0.019
    r_thigh: float = 0.042
    r_shin: float = 0.031
    r_foot: float = 0.022

    def __post_init__(self):
        if not (np.isfinite(self.height_mm) and self.height_mm > 0):
            raise ValueError(f"height_mm must be positive, got {self.height_mm}")
        if not (np.isfinite(self.thickness) and self.thickness > 0):
            raise ValueError(f"thickness must be positive, got {self.thickness}")

    def mm(self, fraction: float) -> float:
        return fraction * self.height_mm

    def radius(self, name: str) -> float:
        return getattr(self, f"r_{name}") * self.height_mm * self.thickness


# Canonical joint -> candidates in BVH files: (joint name, use that joint's End Site instead).
# Conventions: Mixamo-like (AnimatedDrawings), CMU "3dsMax-friendly", CMU "Daz-friendly" and
# CMU "MotionBuilder-friendly" (the MakeHuman rig). The first candidate present is used.
BVH_NAME_MAPS: dict[str, tuple[tuple[str, bool], ...]] = {
    "pelvis": (("Hips", False), ("hip", False), ("hips", False)),
    "chest": (("Spine2", False), ("Chest2", False), ("chest", False), ("Spine1", False),
              ("Chest", False), ("Spine", False)),
    "neck": (("Neck", False), ("lowerneck", False), ("neck", False), ("Neck1", False)),
    "head": (("Head", False), ("head", False)),
    "head_top": (("HeadTop_End", False), ("Head", True), ("head", True)),
    "l_shoulder": (("LeftArm", False), ("LeftShoulder", False), ("lShldr", False)),
    "l_elbow": (("LeftForeArm", False), ("LeftElbow", False), ("lForeArm", False)),
    "l_wrist": (("LeftHand", False), ("LeftWrist", False), ("lHand", False)),
    "l_hand_end": (("LeftHandEnd", False), ("LFingers", True), ("LeftFingerBase", True),
                   ("LeftHandIndex1", True), ("lMid1", True), ("LeftHand", True)),
    "r_shoulder": (("RightArm", False), ("RightShoulder", False), ("rShldr", False)),
    "r_elbow": (("RightForeArm", False), ("RightElbow", False), ("rForeArm", False)),
    "r_wrist": (("RightHand", False), ("RightWrist", False), ("rHand", False)),
    "r_hand_end": (("RightHandEnd", False), ("RFingers", True), ("RightFingerBase", True),
                   ("RightHandIndex1", True), ("rMid1", True), ("RightHand", True)),
    "l_hip": (("LeftUpLeg", False), ("LeftHip", False), ("lThigh", False)),
    "l_knee": (("LeftLeg", False), ("LeftKnee", False), ("lShin", False)),
    "l_ankle": (("LeftFoot", False), ("LeftAnkle", False), ("lFoot", False)),
    "l_toe": (("LeftToeBase", True), ("LeftToe", True), ("lFoot", True)),
    "r_hip": (("RightUpLeg", False), ("RightHip", False), ("rThigh", False)),
    "r_knee": (("RightLeg", False), ("RightKnee", False), ("rShin", False)),
    "r_ankle": (("RightFoot", False), ("RightAnkle", False), ("rFoot", False)),
    "r_toe": (("RightToeBase", True), ("RightToe", True), ("rFoot", True)),
}  # fmt: skip
"""In the CMU MotionBuilder convention ``LeftShoulder`` is the clavicle and ``LeftArm`` the
shoulder joint; in the 3dsMax one ``LeftShoulder`` is the shoulder joint: the order of the
candidates puts ``LeftArm`` first so that both resolve to the shoulder joint."""
