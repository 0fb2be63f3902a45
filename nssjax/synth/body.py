"""Procedural articulated human: a capsule body on the canonical skeleton.

``rest_joints`` gives the neutral standing pose (arms hanging, Z up, facing -Y);
``pose_joints`` applies per-joint local rotations (forward kinematics); ``body_capsules`` puts
capsules on any set of canonical joint positions, so that procedural poses and BVH clips
share one body.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from .shapes import Capsules
from .skeleton import JOINT_PARENTS, JOINTS, PARTS, Proportions, joint_index

__all__ = ["rest_joints", "pose_joints", "body_capsules"]

_PARENT_IDX = np.array(
    [-1 if JOINT_PARENTS[j] is None else JOINTS.index(JOINT_PARENTS[j]) for j in JOINTS]
)


def rest_joints(prop: Proportions | None = None) -> Float[np.ndarray, "21 3"]:
    """Canonical joints of the neutral standing pose (mm), feet on the floor z = 0."""
    p = prop or Proportions()
    h = p.height_mm
    sw, hw = p.shoulder_half_width, p.hip_half_width
    J = {
        "pelvis": (0, 0, p.pelvis_z),
        "chest": (0, 0, p.chest_z),
        "neck": (0, 0, p.neck_z),
        "head": (0, 0, p.head_z),
        "head_top": (0, 0, p.head_z + p.r_head),
    }
    for side, sx in (("l", 1.0), ("r", -1.0)):
        x = sx * sw
        J[f"{side}_shoulder"] = (x, 0, p.neck_z)
        J[f"{side}_elbow"] = (x, 0, p.neck_z - p.upper_arm)
        J[f"{side}_wrist"] = (x, 0, p.neck_z - p.upper_arm - p.forearm)
        J[f"{side}_hand_end"] = (x, 0, p.neck_z - p.upper_arm - p.forearm - p.hand)
        x = sx * hw
        J[f"{side}_hip"] = (x, 0, p.hip_z)
        J[f"{side}_knee"] = (x, 0, p.knee_z)
        J[f"{side}_ankle"] = (x, 0, p.ankle_z)
        J[f"{side}_toe"] = (x, -p.foot, p.r_foot)
    return np.array([J[name] for name in JOINTS], dtype=np.float64) * h


def pose_joints(
    local_rotations: Float[np.ndarray, "... 21 3 3"],
    root_translation: Float[np.ndarray, "... 3"] | None = None,
    prop: Proportions | None = None,
) -> Float[np.ndarray, "... 21 3"]:
    """Forward kinematics of the canonical skeleton.

    ``local_rotations[..., j]`` rotates the subtree below joint ``j`` about ``j`` (in its
    parent's frame; the pelvis's is the global body rotation). ``root_translation`` moves the
    pelvis from its rest position.
    """
    R = np.asarray(local_rotations, dtype=np.float64)
    rest = rest_joints(prop)
    batch = R.shape[:-3]
    pos = np.zeros(batch + (len(JOINTS), 3))
    glob = np.zeros(batch + (len(JOINTS), 3, 3))
    for j in range(len(JOINTS)):
        par = _PARENT_IDX[j]
        if par < 0:
            pos[..., j, :] = rest[j]
            glob[..., j, :, :] = R[..., j, :, :]
        else:
            off = rest[j] - rest[par]
            pos[..., j, :] = pos[..., par, :] + np.einsum("...ij,j->...i", glob[..., par, :, :], off)
            glob[..., j, :, :] = glob[..., par, :, :] @ R[..., j, :, :]
    if root_translation is not None:
        pos = pos + np.asarray(root_translation, dtype=np.float64)[..., None, :]
    return pos


def _unit(v: np.ndarray, fallback) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.asarray(fallback, dtype=np.float64)


def body_capsules(joints: Float[np.ndarray, "21 3"], prop: Proportions | None = None) -> Capsules:
    """Capsules (head sphere, neck, two-capsule torso, shoulder girdle, limbs) on canonical joints."""
    p = prop or Proportions()
    J = {name: np.asarray(joints[joint_index(name)], dtype=np.float64) for name in JOINTS}
    up = _unit(J["neck"] - J["pelvis"], (0, 0, 1))
    lat_hi = _unit(J["l_shoulder"] - J["r_shoulder"], (1, 0, 0))
    lat_lo = _unit(J["l_hip"] - J["r_hip"], (1, 0, 0))
    spacing = p.mm(p.torso_half_spacing)
    r_torso = p.radius("torso")
    caps: list[tuple[np.ndarray, np.ndarray, float, str]] = []
    head_dir = _unit(J["head_top"] - J["head"], up)
    r_head = p.radius("head")
    # a sphere at the head centre, stretched into a capsule when the head top lies beyond it
    head_len = float(np.dot(J["head_top"] - J["head"], head_dir))
    caps.append((J["head"], J["head"] + max(head_len - r_head, 0.0) * head_dir, r_head, "head"))
    caps.append((J["neck"], J["head"] - 0.5 * r_head * head_dir, p.radius("neck"), "neck"))
    lat_mid = _unit(lat_lo + lat_hi, lat_hi)
    for sign in (1.0, -1.0):
        # two capsules per side, pelvis -> chest -> below the neck, following the spine's bend
        bottom = J["pelvis"] + sign * spacing * lat_lo
        mid = J["chest"] + sign * spacing * lat_mid
        top = J["neck"] - 0.8 * r_torso * up + sign * spacing * lat_hi
        caps.append((bottom, mid, r_torso, "torso"))
        caps.append((mid, top, r_torso, "torso"))
    for side in ("l", "r"):
        caps.append((J["neck"], J[f"{side}_shoulder"], p.radius("shoulder_girdle"), "torso"))
        caps.append((J[f"{side}_shoulder"], J[f"{side}_elbow"], p.radius("upper_arm"), f"{side}_upper_arm"))
        caps.append((J[f"{side}_elbow"], J[f"{side}_wrist"], p.radius("forearm"), f"{side}_forearm"))
        # the hand capsule stops one radius short so that the hand's tip is the extremity joint
        hand_dir = _unit(J[f"{side}_hand_end"] - J[f"{side}_wrist"], -up)
        caps.append(
            (J[f"{side}_wrist"], J[f"{side}_hand_end"] - p.radius("hand") * hand_dir, p.radius("hand"), f"{side}_hand")
        )
        caps.append((J[f"{side}_hip"], J[f"{side}_knee"], p.radius("thigh"), f"{side}_thigh"))
        caps.append((J[f"{side}_knee"], J[f"{side}_ankle"], p.radius("shin"), f"{side}_shin"))
        foot_dir = _unit(J[f"{side}_toe"] - J[f"{side}_ankle"], (0, -1, 0))
        caps.append(
            (J[f"{side}_ankle"], J[f"{side}_toe"] - p.radius("foot") * foot_dir, p.radius("foot"), f"{side}_foot")
        )
    a = np.array([c[0] for c in caps])
    b = np.array([c[1] for c in caps])
    r = np.array([c[2] for c in caps])
    lab = np.array([PARTS.index(c[3]) for c in caps])
    return Capsules(a, b, r, lab, PARTS)
