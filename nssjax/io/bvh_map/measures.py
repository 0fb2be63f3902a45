"""A mapped humanoid (:class:`~nssjax.io.bvh_map.structure.HumanoidMap`) measured: its up direction over posed
frames (:func:`posed_up`, with :func:`posed_frames` and :func:`axis_rotation_to_z`) and what makes it not a
human's body (:func:`proportions_problem`, from the rest pose's bone lengths).
"""

from __future__ import annotations

import numpy as np

from ...errors import InvalidInputError
from ..bvh import BVH, bvh_forward_kinematics
from .structure import HumanoidMap, Limb

__all__ = ["posed_frames", "posed_up", "proportions_problem", "axis_rotation_to_z"]


# --- posed frames --------------------------------------------------------------------------------


def posed_frames(bvh: BVH, n: int = 50) -> np.ndarray:
    """Up to ``n`` frame indices spread over the clip."""
    if bvh.n_frames == 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the clip has no frames")
    return np.unique(np.linspace(0, bvh.n_frames - 1, min(n, bvh.n_frames)).round().astype(int))


def posed_up(hm: HumanoidMap, frames=None) -> tuple[np.ndarray, int, float]:
    """The file's up direction over posed frames: the mean pelvis-to-head unit vector, and the
    signed axis nearest it (``axis``, ``sign``). The rest pose is not used: a rest pose lying
    along x and stood up by the motion's rotations gives the axis the motion stands along."""
    bvh = hm.tree.bvh
    fk = bvh_forward_kinematics(bvh, posed_frames(bvh) if frames is None else frames)
    d = fk.positions[:, hm.skull] - fk.positions[:, hm.pelvis]
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if not np.any(norm > 0):
        raise InvalidInputError(f"{hm.tree.where}: the head joint stays on the pelvis; cannot tell the up axis")
    u = (d[norm[:, 0] > 0] / norm[norm[:, 0] > 0]).mean(axis=0)
    if not np.linalg.norm(u) > 1e-6:
        raise InvalidInputError(f"{hm.tree.where}: the body has no mean up direction over the clip; pass up")
    u = u / np.linalg.norm(u)
    axis = int(np.argmax(np.abs(u)))
    return u, axis, float(np.sign(u[axis]) or 1.0)


def axis_rotation_to_z(axis: int, sign: float) -> np.ndarray:
    """Proper rotation taking file axis ``axis`` (times ``sign``) to +Z."""
    if axis == 2:
        C = np.eye(3)
    elif axis == 1:
        C = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, y, z) -> (x, -z, y)
    else:
        C = np.array([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])  # (x, y, z) -> (-z, y, x)
    if sign < 0:
        C = np.diag([1.0, -1.0, -1.0]) @ C
    return C


# --- a human's proportions -----------------------------------------------------------------------


def proportions_problem(hm: HumanoidMap) -> str | None:
    """What makes the mapped body not a human's (None when nothing does), from the rest pose's
    bone lengths: the torso (pelvis to neck) must be longer than the neck (neck to skull), the
    neck no lower than the shoulders by a fifth of the torso (a neck from mid-back), the head
    (neck to its top) at most 1.2 torsos, legs 0.8-4 torsos and arms 0.35-1.4 legs."""
    t = hm.tree
    P = t.point
    names = t.bvh.names
    torso = float(np.linalg.norm(t.rest[hm.neck] - t.rest[hm.pelvis]))
    neck = float(np.linalg.norm(t.rest[hm.skull] - t.rest[hm.neck]))
    head = float(np.linalg.norm(P(hm.head_end) - t.rest[hm.neck]))
    what = f"(mapped: {hm.describe()})"
    if not torso > 0:
        return f"the torso (pelvis {names[hm.pelvis]} to neck {names[hm.neck]}) has no length {what}"
    if neck >= torso:
        return f"the torso ({torso:.3g} units) is not longer than the neck ({neck:.3g}) {what}"
    if head > 1.2 * torso:
        return f"the head and neck ({head:.3g} units) are longer than 1.2 torsos ({torso:.3g}) {what}"
    if hm.arms:
        trunk = t.rest[hm.skull] - t.rest[hm.pelvis]
        axis = trunk / max(float(np.linalg.norm(trunk)), 1e-12)
        shoulder = float(np.mean([(P(a.root) - t.rest[hm.pelvis]) @ axis for a in hm.arms]))
        below = shoulder - float((t.rest[hm.neck] - t.rest[hm.pelvis]) @ axis)
        if below > 0.2 * torso:
            return f"the neck is {below:.3g} units below the shoulders, in the back {what}"

    def length(lb: Limb) -> float:
        return float(np.linalg.norm(P(lb.bend) - P(lb.root)) + np.linalg.norm(P(lb.tip) - P(lb.bend)))

    legs = [length(lb) for lb in hm.legs]
    arms = [length(lb) for lb in hm.arms]
    for leg in legs:
        if not 0.8 * torso <= leg <= 4.0 * torso:
            return f"a leg ({leg:.3g} units) is not 0.8-4 torsos ({torso:.3g}) long {what}"
    for arm in arms:
        ref = np.mean(legs) if legs else 1.8 * torso
        if not 0.35 * ref <= arm <= 1.4 * ref:
            return f"an arm ({arm:.3g} units) is not 0.35-1.4 legs ({ref:.3g}) long {what}"
    return None
