"""Accuracy of a recovered motion against synthetic ground truth (joints of ``nssjax.synth``).

The model's joints correspond to ground-truth joints by label, with one assignment of the
model's sides (arm1/leg1 to the left or the right limbs) for the whole sequence: the one with
the smaller mean error. The correspondence of joints (``GT_JOINTS``): pelvis - pelvis, chest -
neck (the chest branching node sits between the shoulders), head - head centre, limb root -
shoulder / hip, bend - elbow / knee, wrist - wrist, arm tip - hand end (the arm's curve runs
to the end of the hand), leg tip - ankle (the foot is cut off as an end effector).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..kinematics.model import JOINT_NAMES
from ..synth.skeleton import JOINTS

__all__ = ["GT_JOINTS", "MotionScore", "TARGET_JOINTS", "BONES", "gt_joint_names", "score_motion"]

_GT = {
    "pelvis": "pelvis", "chest": "neck", "head": "head",
    "root": ("shoulder", "hip"), "bend": ("elbow", "knee"), "wrist": ("wrist", None), "tip": ("hand_end", "ankle"),
}  # fmt: skip

TARGET_JOINTS = (
    "head", "arm1_bend", "arm1_wrist", "arm2_bend", "arm2_wrist", "leg1_bend", "leg1_tip", "leg2_bend", "leg2_tip",
)  # fmt: skip
"""The joints of the accuracy target: head, elbows, wrists, knees, ankles."""

BONES = (
    ("torso", "pelvis", "chest"), ("head", "chest", "head"),
    ("arm1_upper", "arm1_root", "arm1_bend"), ("arm1_lower", "arm1_bend", "arm1_tip"),
    ("arm2_upper", "arm2_root", "arm2_bend"), ("arm2_lower", "arm2_bend", "arm2_tip"),
    ("leg1_upper", "leg1_root", "leg1_bend"), ("leg1_lower", "leg1_bend", "leg1_tip"),
    ("leg2_upper", "leg2_root", "leg2_bend"), ("leg2_lower", "leg2_bend", "leg2_tip"),
)  # fmt: skip
"""(body, proximal joint, distal joint) in ``JOINT_NAMES``."""


def gt_joint_names(arm1_side: str) -> dict[str, str]:
    """Ground-truth joint of each model joint, for arm1 on the ``"l"`` or ``"r"`` side."""
    if arm1_side not in ("l", "r"):
        raise InvalidInputError(f"arm1_side must be 'l' or 'r', got {arm1_side!r}")
    other = {"l": "r", "r": "l"}[arm1_side]
    out = {}
    for name in JOINT_NAMES:
        if name in _GT:
            out[name] = _GT[name]
            continue
        limb, part = name.split("_")
        s = arm1_side if limb.endswith("1") else other
        gt = _GT[part][0 if limb.startswith("arm") else 1]
        out[name] = f"{s}_{gt}"
    return out


GT_JOINTS = gt_joint_names("l")


@dataclass(frozen=True, eq=False)
class MotionScore:
    """Errors of a recovered motion: per frame and joint (mm), per frame and bone (degrees)."""

    arm1_side: str  # "l" or "r": the assignment that fits best
    joint_error_mm: Float[np.ndarray, "T J"]  # JOINT_NAMES order; NaN where a frame has no pose
    bone_dir_error_deg: Float[np.ndarray, "T 10"]  # BONES order
    bone_length_cv: Float[np.ndarray, " 10"]  # coefficient of variation of each bone's length over the frames
    gt_bone_length_mm: Float[np.ndarray, " 10"]  # median ground-truth length of each bone
    bone_length_mm: Float[np.ndarray, " 10"]  # median recovered length of each bone
    jitter_ratio: float  # mean |acceleration| of the target joints, recovered / ground truth

    def target_error_mm(self) -> float:
        """Mean position error of the target joints (head, elbows, wrists, knees, ankles)."""
        cols = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
        return float(np.nanmean(self.joint_error_mm[:, cols]))

    def bone_dir_median_deg(self) -> float:
        return float(np.nanmedian(self.bone_dir_error_deg))


def _bone_vectors(J: np.ndarray, index: dict[str, int]) -> np.ndarray:
    return np.stack([J[:, index[b]] - J[:, index[a]] for _, a, b in BONES], axis=1)


def _angles(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    nu, nv = np.linalg.norm(u, axis=-1), np.linalg.norm(v, axis=-1)
    c = np.sum(u * v, axis=-1) / np.maximum(nu * nv, 1e-12)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def score_motion(joints: Float[np.ndarray, "T J 3"], gt_joints: Float[np.ndarray, "T 21 3"]) -> MotionScore:
    """Score recovered joints (``JOINT_NAMES`` order, NaN rows for frames without a pose) against
    ground truth (``nssjax.synth.JOINTS`` order)."""
    P = np.asarray(joints, dtype=np.float64)
    G = np.asarray(gt_joints, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (len(JOINT_NAMES), 3):
        raise InvalidInputError(f"joints must have shape (T, {len(JOINT_NAMES)}, 3), got {P.shape}")
    if G.shape != (P.shape[0], len(JOINTS), 3):
        raise InvalidInputError(f"gt_joints must have shape ({P.shape[0]}, {len(JOINTS)}, 3), got {G.shape}")
    gi = {n: i for i, n in enumerate(JOINTS)}
    pi = {n: i for i, n in enumerate(JOINT_NAMES)}
    best = None
    for side in ("l", "r"):
        names = gt_joint_names(side)
        Gm = G[:, [gi[names[n]] for n in JOINT_NAMES]]
        err = np.linalg.norm(P - Gm, axis=-1)
        m = float(np.nanmean(err)) if np.any(np.isfinite(err)) else np.inf
        if best is None or m < best[0]:
            best = (m, side, err, Gm)
    _, side, err, Gm = best
    bp, bg = _bone_vectors(P, pi), _bone_vectors(Gm, pi)
    ang = _angles(bp, bg)
    lp, lg = np.linalg.norm(bp, axis=-1), np.linalg.norm(bg, axis=-1)
    with np.errstate(invalid="ignore"):
        cv = np.nanstd(lp, axis=0) / np.nanmean(lp, axis=0) if np.any(np.isfinite(lp)) else np.full(len(BONES), np.nan)
    cols = [pi[j] for j in TARGET_JOINTS]
    jitter = float("nan")
    if P.shape[0] >= 3 and np.all(np.isfinite(P[:, cols])):
        acc_p = np.linalg.norm(np.diff(P[:, cols], 2, axis=0), axis=-1).mean()
        acc_g = np.linalg.norm(np.diff(Gm[:, cols], 2, axis=0), axis=-1).mean()
        jitter = float(acc_p / acc_g) if acc_g > 0 else float("nan")
    return MotionScore(
        arm1_side=side,
        joint_error_mm=err,
        bone_dir_error_deg=ang,
        bone_length_cv=cv,
        gt_bone_length_mm=np.nanmedian(lg, axis=0),
        bone_length_mm=np.nanmedian(lp, axis=0) if np.any(np.isfinite(lp)) else np.full(len(BONES), np.nan),
        jitter_ratio=jitter,
    )
