"""Settings of the posture stage (Chu et al., step 6): how a frame's skeleton curve is labelled
and its limbs split. Each rule's reasoning is in the module that applies it
(``kinematics.labelling``, ``kinematics.limbs``, ``kinematics.assembly``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..constraints import Boolean, Real, validate

__all__ = ["PostureConfig"]


@dataclass(frozen=True)
class PostureConfig:
    """Settings for :func:`nssjax.kinematics.posture`.

    Args:
        bend_threshold_deg: a limb is split at its bend when the paper's angle there is at least
            this (5, not the paper's 10: the limb root sits a few nodes down the limb).
        min_bend_fraction: the bend is sought among the nodes at least this share of the
            root-tip distance from the root.
        effector_fraction, effector_turn_deg, effector_window_mm: an end effector (a foot) is a
            terminal part at most ``effector_fraction`` of the limb that turns by more than
            ``effector_turn_deg`` from the ``effector_window_mm`` of curve before it.
        hip_from_crotch: raise the pelvis a thigh radius above the crotch node and move each
            hip to that level along its thigh.
        neck_chest: a chest node below the neck (arms against the upper torso) moves up the head
            limb to the neck.
        max_arm_drop: arms leaving the torso more than this share of the torso length below the
            chest are not seen from the shoulder (``Posture.arms_seen`` False).
        head_width_ratio: a chest limb this many times wider than both others is the head,
            whatever its length; else the shortest is (the paper's rule).
        merged_thighs: legs shorter than ``merged_leg_to_torso`` x the torso, each thicker than
            either arm and at least ``proportions.LEG_TO_HEAD`` x the head, have thighs merged in
            the hull: the pelvis rises until they are ``hip_leg_to_torso`` x the torso (``Posture.hips_seen`` False).
        merged_leg_to_torso, hip_leg_to_torso: see ``merged_thighs`` (1.63: the median over every
            clip's postures that see their hips; measured: experiments/results/design_notes.md, "PostureConfig").
        min_arm_to_head: arms (curve root to tip) shorter than this many heads (chest to head centre)
            are forearms and hands only, the upper arms against the body (``Posture.arms_seen`` False).
    """

    bend_threshold_deg: float = 5.0
    min_bend_fraction: float = 0.2
    effector_fraction: float = 0.3
    effector_turn_deg: float = 50.0
    effector_window_mm: float = 150.0
    hip_from_crotch: bool = True
    neck_chest: bool = True
    max_arm_drop: float = 0.25
    head_width_ratio: float = 1.4
    merged_thighs: bool = True
    merged_leg_to_torso: float = 1.0
    hip_leg_to_torso: float = 1.63
    min_arm_to_head: float = 1.0

    _constraints = {
        "bend_threshold_deg": Real(0.0, 180.0),
        "min_bend_fraction": Real(0.0, 1.0, hi_open=True),
        "effector_fraction": Real(0.0, 1.0),
        "effector_turn_deg": Real(0.0, 180.0),
        "effector_window_mm": Real(0.0, lo_open=True),
        "hip_from_crotch": Boolean(),
        "neck_chest": Boolean(),
        "max_arm_drop": Real(0.0),
        "head_width_ratio": Real(1.0),
        "merged_thighs": Boolean(),
        "merged_leg_to_torso": Real(0.0, lo_open=True),
        "hip_leg_to_torso": Real(0.0, lo_open=True),
        "min_arm_to_head": Real(0.0),
    }

    def __post_init__(self):
        validate(self)
