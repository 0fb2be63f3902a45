"""The sequence's model posed in one frame from the frame's own posture (two-link inverse kinematics).

The torso and head take the posture's frames and the pelvis its position. Each limb then
hangs from the model's root (the torso frame times the model's offset) and reaches for the
frame's measured tip (hand end, ankle) with the model's two lengths: the end effectors are
what NSS localizes best, the bend least (a straight limb's bend is not even defined), so the
bend is placed where the two lengths put it, on the side of the measured bend (the plane of
root, measured bend and tip). A tip out of reach straightens the limb towards it; a limb the
posture found straight is aimed straight at its tip.
"""

from __future__ import annotations

import numpy as np

from ..kinematics.model import KinematicModel
from ..kinematics.posture import Posture
from ..kinematics.rotations import frame_from_z_axis

__all__ = ["pose_model", "two_link"]

_LIMBS = (("arm1", 2), ("arm2", 4), ("leg1", 6), ("leg2", 8))


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else None


def two_link(root, tip, l1: float, l2: float, hint) -> tuple[np.ndarray, np.ndarray]:
    """Bend and end of a two-link chain from ``root`` towards ``tip`` (lengths ``l1``, ``l2``),
    bending towards ``hint``'s side of the root-tip line; the end is ``tip`` when in reach."""
    root, tip, hint = (np.asarray(x, dtype=np.float64) for x in (root, tip, hint))
    u = _unit(tip - root)
    if u is None:
        u = np.array([0.0, 0.0, -1.0])
    d = float(np.clip(np.linalg.norm(tip - root), abs(l1 - l2) + 1e-6, l1 + l2 - 1e-9))
    a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d)
    h = float(np.sqrt(max(l1 * l1 - a * a, 0.0)))
    side = hint - root
    n = _unit(side - float(side @ u) * u)
    if n is None:  # the hint is on the line: any side (the bend is tiny then)
        n = _unit(np.cross(u, [1.0, 0.0, 0.0])) if abs(u[0]) < 0.9 else _unit(np.cross(u, [0.0, 1.0, 0.0]))
    bend = root + a * u + h * n
    return bend, root + d * u


def pose_model(model: KinematicModel, P: Posture) -> tuple[np.ndarray, np.ndarray]:
    """Root position (3,) and global body frames (B, 3, 3) of ``model`` fitted to posture ``P``."""
    G = np.array(P.global_rotations, dtype=np.float64)
    root = np.asarray(P.pelvis, dtype=np.float64)
    for label, up in _LIMBS:
        lp = P.limb(label)
        r = root + G[0] @ model.offsets[up]
        l1, l2 = model.lengths[up], model.lengths[up + 1]
        if lp.bent:
            bend, end = two_link(r, lp.tip, l1, l2, lp.bend)
        else:  # straight: aim the whole limb at the tip
            u = _unit(lp.tip - r)
            u = G[up][:, 2] if u is None else u
            bend, end = r + l1 * u, r + (l1 + l2) * u
        for b, z in ((up, bend - r), (up + 1, end - bend)):
            p = model.parents[b]
            hint = np.cross(G[p][:, 0], z)
            if np.linalg.norm(hint) <= 1e-6 * np.linalg.norm(z):
                hint = np.cross(G[p][:, 1], z)
            G[b] = frame_from_z_axis(z, hint)
    return root, G
