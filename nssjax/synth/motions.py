"""Procedural motions on the canonical skeleton: standing, and the paper's three motions.

Chu et al. captured waving, walking and jumping jacks at 10 Hz, about 50 frames each, with
"exaggerated" movements so that limbs stay distinguishable; these are the same motions with
limbs kept apart from the torso. Each gives joint positions (mm) and the local rotations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..kinematics.rotations import rotvec_to_matrix
from .body import pose_joints
from .skeleton import JOINTS, Proportions

__all__ = ["JointMotion", "standing", "waving", "walking", "jumping_jacks", "PROCEDURAL_MOTIONS"]


@dataclass(frozen=True, eq=False)
class JointMotion:
    """Canonical joint positions over time, the ground truth a synthetic sequence is built on."""

    name: str
    fps: float
    joints: Float[np.ndarray, "T 21 3"]
    proportions: Proportions
    local_rotations: Float[np.ndarray, "T 21 3 3"] | None = None  # procedural motions only
    source: str = "procedural"

    @property
    def n_frames(self) -> int:
        return int(self.joints.shape[0])

    def subset(self, frames) -> JointMotion:
        idx = np.asarray(frames)
        rots = None if self.local_rotations is None else self.local_rotations[idx]
        return JointMotion(self.name, self.fps, self.joints[idx], self.proportions, rots, self.source)


def _check(n_frames: int, fps: float) -> None:
    if int(n_frames) < 1:
        raise InvalidInputError(f"n_frames must be at least 1, got {n_frames}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be positive, got {fps}")


def _identity(T: int) -> np.ndarray:
    return np.broadcast_to(np.eye(3), (T, len(JOINTS), 3, 3)).copy()


def _rx(deg):
    return rotvec_to_matrix(np.stack([np.radians(deg), 0 * deg, 0 * deg], -1))


def _ry(deg):
    return rotvec_to_matrix(np.stack([0 * deg, np.radians(deg), 0 * deg], -1))


def _set(R, name, M):
    R[:, JOINTS.index(name)] = M


def _finish(name, fps, R, root, prop) -> JointMotion:
    return JointMotion(name, float(fps), pose_joints(R, root, prop), prop, R)


def standing(
    n_frames: int = 1, fps: float = 10.0, *, arm_abduction_deg: float = 35.0,
    leg_abduction_deg: float = 5.0, prop: Proportions | None = None,
) -> JointMotion:
    """A still standing pose, arms held ``arm_abduction_deg`` away from the torso."""
    _check(n_frames, fps)
    prop = prop or Proportions()
    T = int(n_frames)
    R = _identity(T)
    a = np.full(T, float(arm_abduction_deg))
    g = np.full(T, float(leg_abduction_deg))
    _set(R, "l_shoulder", _ry(-a))
    _set(R, "r_shoulder", _ry(a))
    _set(R, "l_hip", _ry(-g))
    _set(R, "r_hip", _ry(g))
    _set(R, "l_ankle", _ry(g))
    _set(R, "r_ankle", _ry(-g))
    return _finish("standing", fps, R, np.zeros((T, 3)), prop)


def waving(n_frames: int = 60, fps: float = 10.0, *, prop: Proportions | None = None) -> JointMotion:
    """Right arm raised, forearm waving side to side at 1 Hz; left arm held out."""
    _check(n_frames, fps)
    prop = prop or Proportions()
    T = int(n_frames)
    t = np.arange(T) / fps
    R = _identity(T)
    raise_ = np.clip(t / 1.0, 0, 1)  # the arm comes up over the first second
    shoulder = 30 + 75 * raise_
    elbow = raise_ * (55 + 30 * np.sin(2 * np.pi * 1.0 * t))
    _set(R, "r_shoulder", _ry(shoulder))
    _set(R, "r_elbow", _ry(elbow))
    _set(R, "l_shoulder", _ry(np.full(T, -30.0)))
    _set(R, "l_hip", _ry(np.full(T, -5.0)))
    _set(R, "r_hip", _ry(np.full(T, 5.0)))
    _set(R, "l_ankle", _ry(np.full(T, 5.0)))
    _set(R, "r_ankle", _ry(np.full(T, -5.0)))
    return _finish("waving", fps, R, np.zeros((T, 3)), prop)


def walking(
    n_frames: int = 60, fps: float = 10.0, *, speed_mm_s: float = 900.0, period_s: float = 1.2,
    prop: Proportions | None = None,
) -> JointMotion:
    """Walking along -Y: legs swing +-28 deg with knee flexion in swing, arms swing opposite.

    Arms are held 25 deg out and legs 7 deg out (exaggerated, as in the paper) so that limbs
    stay distinguishable while they pass each other.
    """
    _check(n_frames, fps)
    prop = prop or Proportions()
    T = int(n_frames)
    t = np.arange(T) / fps
    ph = 2 * np.pi * t / period_s
    R = _identity(T)
    for side, sgn, shift in (("l", -1.0, 0.0), ("r", 1.0, np.pi)):
        s = np.sin(ph + shift)
        hip_flex = 28 * s  # + forward
        knee = 5 + 55 * np.clip(np.sin(ph + shift + 0.6 * np.pi), 0, None)
        _set(R, f"{side}_hip", _ry(sgn * 7.0 + 0 * t) @ _rx(-hip_flex))
        _set(R, f"{side}_knee", _rx(knee))
        _set(R, f"{side}_ankle", _ry(-sgn * 7.0 + 0 * t) @ _rx(-0.3 * knee + 10 * s))
        _set(R, f"{side}_shoulder", _ry(sgn * 25.0 + 0 * t) @ _rx(25 * s))
        _set(R, f"{side}_elbow", _rx(-(15 + 15 * np.clip(-s, 0, None))))
    root = np.zeros((T, 3))
    root[:, 1] = -speed_mm_s * t
    root[:, 2] = -40 * np.abs(np.sin(ph))  # the pelvis is lowest at double support
    return _finish("walking", fps, R, root, prop)


def jumping_jacks(
    n_frames: int = 60, fps: float = 10.0, *, period_s: float = 1.2, prop: Proportions | None = None
) -> JointMotion:
    """Arms sweep from 25 to 165 deg abduction and legs from 5 to 22 deg, with a hop."""
    _check(n_frames, fps)
    prop = prop or Proportions()
    T = int(n_frames)
    t = np.arange(T) / fps
    u = 0.5 - 0.5 * np.cos(2 * np.pi * t / period_s)  # 0 closed, 1 open
    R = _identity(T)
    arm = 25 + 140 * u
    leg = 5 + 17 * u
    _set(R, "l_shoulder", _ry(-arm))
    _set(R, "r_shoulder", _ry(arm))
    _set(R, "l_elbow", _ry(-10 * u))
    _set(R, "r_elbow", _ry(10 * u))
    _set(R, "l_hip", _ry(-leg))
    _set(R, "r_hip", _ry(leg))
    _set(R, "l_ankle", _ry(leg))
    _set(R, "r_ankle", _ry(-leg))
    root = np.zeros((T, 3))
    # feet leave the floor between the open and closed stances; legs shorten in z as they open
    hop = 80 * np.abs(np.sin(2 * np.pi * t / period_s))
    drop = prop.mm(prop.hip_z - prop.ankle_z) * (1 - np.cos(np.radians(leg)))
    root[:, 2] = hop - drop
    return _finish("jumping_jacks", fps, R, root, prop)


PROCEDURAL_MOTIONS = {"standing": standing, "waving": waving, "walking": walking, "jumping_jacks": jumping_jacks}
