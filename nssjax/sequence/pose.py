"""The sequence's model posed in one frame from the frame's own posture.

The torso and head take the posture's frames and the pelvis its position. Each limb then
hangs from the model's root (the torso frame times the model's offset), and its two segments
keep the model's lengths:

- ``"aim"`` (the default): the upper segment points at the measured bend, the lower one from
  there at the measured tip (hand end, ankle); a limb the posture found straight is aimed
  straight at its tip. Directions are what a frame measures well; lengths are the model's.
- ``"ik"``: two-link inverse kinematics to the measured tip, bending on the side of the
  measured bend. It reaches the tip exactly, but the bend follows from the lengths: a limb
  whose true length is a few % shorter than the model's (a straight arm, voxel noise at the
  tip) is bent by tens of degrees to make up the difference (a 450 + 450 mm leg reaching 810
  mm bends its knee 196 mm out of line). Measured at 25 mm on 7 capsule and 3 MakeHuman clips
  it gives 52 mm mean target-joint error where ``"aim"`` gives 47 (experiments/results/accuracy.md).

Arms a frame does not see from the shoulder (``Posture.arms_seen`` False: the upper arms against
the torso; the measured "bend" and "root" lie on the forearm) are posed by ``"ik"`` to the
measured hand in either mode: the hand is what such a frame shows. A frame whose thighs merge
(``Posture.hips_seen`` False: its pelvis placed by a human's proportion) hangs the model's torso
from its measured chest.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..geometry import unit_or_none
from ..kinematics.body import TORSO
from ..kinematics.model import KinematicModel
from ..kinematics.posture import Posture
from ..kinematics.rotations import frame_from_z_axis
from .settings import LIMB_POSES, SequenceConfig

__all__ = ["LIMB_POSES", "pose_model", "two_link"]

_LIMBS = (("arm1", 2), ("arm2", 4), ("leg1", 6), ("leg2", 8))


def two_link(root, tip, l1: float, l2: float, hint) -> tuple[np.ndarray, np.ndarray]:
    """Bend and end of a two-link chain from ``root`` towards ``tip`` (lengths ``l1``, ``l2``),
    bending towards ``hint``'s side of the root-tip line; the end is ``tip`` when in reach."""
    root, tip, hint = (np.asarray(x, dtype=np.float64) for x in (root, tip, hint))
    u = unit_or_none(tip - root)
    if u is None:
        u = np.array([0.0, 0.0, -1.0])
    d = float(np.clip(np.linalg.norm(tip - root), abs(l1 - l2) + 1e-6, l1 + l2 - 1e-9))
    a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d)
    h = float(np.sqrt(max(l1 * l1 - a * a, 0.0)))
    side = hint - root
    n = unit_or_none(side - float(side @ u) * u)
    if n is None:  # the hint is on the line: any side (the bend is tiny then)
        n = unit_or_none(np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0]))
    bend = root + a * u + h * n
    return bend, root + d * u


def pose_model(model: KinematicModel, P: Posture, limb_pose: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Root position (3,) and global body frames (B, 3, 3) of ``model`` fitted to posture ``P``;
    ``limb_pose`` is ``"aim"`` or ``"ik"`` (module docstring; None: ``SequenceConfig``'s)."""
    if limb_pose is None:
        limb_pose = SequenceConfig().limb_pose
    if limb_pose not in LIMB_POSES:
        raise InvalidInputError(f"limb_pose must be one of {LIMB_POSES}, got {limb_pose!r}")
    G = np.array(P.global_rotations, dtype=np.float64)
    root = np.asarray(P.pelvis, dtype=np.float64)
    if not P.hips_seen:  # the thighs merge: the pelvis was placed by a proportion, the chest is measured
        root = np.asarray(P.chest, dtype=np.float64) - model.lengths[TORSO] * G[TORSO][:, 2]
    for label, up in _LIMBS:
        lp = P.limb(label)
        r = root + G[0] @ model.offsets[up]
        l1, l2 = model.lengths[up], model.lengths[up + 1]
        if label.startswith("arm") and not P.arms_seen:  # only the forearm and hand seen: reach the hand
            bend, end = two_link(r, lp.tip, l1, l2, lp.bend)
        elif lp.bent and limb_pose == "ik":
            bend, end = two_link(r, lp.tip, l1, l2, lp.bend)
        elif lp.bent:  # upper segment at the measured bend, lower from there at the tip
            u = unit_or_none(lp.bend - r)
            u = G[up][:, 2] if u is None else u
            bend = r + l1 * u
            v = unit_or_none(lp.tip - bend)
            end = bend + l2 * (u if v is None else v)
        else:  # straight: aim the whole limb at the tip
            u = unit_or_none(lp.tip - r)
            u = G[up][:, 2] if u is None else u
            bend, end = r + l1 * u, r + (l1 + l2) * u
        for b, z in ((up, bend - r), (up + 1, end - bend)):
            p = model.parents[b]
            hint = np.cross(G[p][:, 0], z)
            if np.linalg.norm(hint) <= 1e-6 * np.linalg.norm(z):
                hint = np.cross(G[p][:, 1], z)
            G[b] = frame_from_z_axis(z, hint)
    return root, G
