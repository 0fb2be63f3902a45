"""Bodies of any human proportions: randomized segment lengths, radii and statures (issue 27).

The built-in body (``Proportions()``) is one adult of 1.75 m. People differ: short or long
torsos, long necks, short legs, children and adults. ``random_proportions(seed)`` draws a body
whose every segment length is the built-in one's times a factor in ``1 +- length_spread``
(each its own draw), every radius times a factor in ``1 +- radius_spread``, scaled to a stature
drawn in ``stature_mm``; ``with_proportions(motion, prop)`` puts a joint motion on such a body
(each bone keeps its direction in every frame and takes the new body's length; the root's path
scales with the legs; the feet stay on the floor), so procedural motions and BVH clips drive any
body. ``random_bodies(motions, n)`` gives ``n`` of them, body ``i`` performing motion ``i mod
len(motions)``.

Segment lengths (fractions of ``Proportions.height_mm``): ankle height, shin, thigh, hip to
pelvis, pelvis to chest, chest to neck, neck to head centre, shoulder and hip half widths, the
torso capsules' spacing, upper arm, forearm, hand, foot, and the head's radius (a length: it
sets the head's size). The stature is the head's top above the floor in the rest pose.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidInputError
from .body import rest_joints
from .motions import JointMotion
from .skeleton import JOINT_PARENTS, JOINTS, Proportions

__all__ = [
    "LENGTH_SPREAD", "RADIUS_SPREAD", "STATURE_MM", "random_proportions", "with_proportions", "random_bodies",
    "stature_of",
]  # fmt: skip

LENGTH_SPREAD = 0.25
"""Each segment length is the built-in body's times a factor drawn uniformly in 1 +- this."""

RADIUS_SPREAD = 0.30
"""Each radius is the built-in body's times a factor drawn uniformly in 1 +- this."""

STATURE_MM = (1100.0, 2000.0)
"""Statures drawn uniformly in this range (mm): a child to a tall adult."""

# the vertical stack of the rest pose, floor to head centre: (segment, the Proportions field at its top)
_STACK = (("ankle", "ankle_z"), ("shin", "knee_z"), ("thigh", "hip_z"), ("hip_to_pelvis", "pelvis_z"),
          ("lower_torso", "chest_z"), ("upper_torso", "neck_z"), ("neck", "head_z"))  # fmt: skip
_LENGTHS = ("shoulder_half_width", "hip_half_width", "torso_half_spacing", "upper_arm", "forearm", "hand", "foot",
            "r_head")  # fmt: skip
_RADII = ("r_neck", "r_torso", "r_shoulder_girdle", "r_upper_arm", "r_forearm", "r_hand", "r_thigh", "r_shin",
          "r_foot")  # fmt: skip


def stature_of(prop: Proportions) -> float:
    """The rest pose's head top above the floor (mm)."""
    return float((prop.head_z + prop.r_head) * prop.height_mm)


def random_proportions(
    seed: int,
    *,
    length_spread: float = LENGTH_SPREAD,
    radius_spread: float = RADIUS_SPREAD,
    stature_mm: tuple[float, float] = STATURE_MM,
) -> Proportions:
    """A body with randomized proportions (see the module), the same for the same ``seed``.

    Example:
        >>> p = random_proportions(3)
        >>> 1100.0 <= stature_of(p) <= 2000.0
        True
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be a non-negative integer, got {seed!r}")
    for name, v in (("length_spread", length_spread), ("radius_spread", radius_spread)):
        if not (np.isfinite(v) and 0.0 <= v < 1.0):
            raise InvalidInputError(f"{name} must be a fraction in [0, 1), got {v!r}")
    lo, hi = (float(x) for x in stature_mm)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi):
        raise InvalidInputError(f"stature_mm must be a range (low, high) of positive mm, got {stature_mm!r}")
    rng = np.random.default_rng([27, int(seed)])
    base = Proportions()

    def factor(spread: float) -> float:
        return float(rng.uniform(1.0 - spread, 1.0 + spread))

    fields: dict[str, float] = {}
    z, below = 0.0, 0.0
    for _seg, top in _STACK:  # each segment of the vertical stack scaled on its own, restacked
        z += (getattr(base, top) - below) * factor(length_spread)
        below = getattr(base, top)
        fields[top] = z
    for name in _LENGTHS:
        fields[name] = getattr(base, name) * factor(length_spread)
    for name in _RADII:
        fields[name] = getattr(base, name) * factor(radius_spread)
    stature = float(rng.uniform(lo, hi))
    fields["height_mm"] = stature / (fields["head_z"] + fields["r_head"])
    return dataclasses.replace(base, **fields)


_PARENT = [None if JOINT_PARENTS[j] is None else JOINTS.index(JOINT_PARENTS[j]) for j in JOINTS]


def _leg(J: np.ndarray) -> float:
    ix = JOINTS.index
    return float(
        np.median(
            sum(
                np.linalg.norm(J[..., ix(f"{s}_{b}"), :] - J[..., ix(f"{s}_{a}"), :], axis=-1)
                for s in "lr"
                for a, b in (("hip", "knee"), ("knee", "ankle"))
            )
            / 2.0
        )
    )


def with_proportions(motion: JointMotion, prop: Proportions, *, name: str | None = None) -> JointMotion:
    """``motion`` performed by a body of proportions ``prop``: in every frame each bone keeps
    its direction and takes ``prop``'s rest length; the pelvis's path is scaled by the ratio of
    the leg lengths (a shorter body takes shorter steps, hops lower), and the clip is stood on
    the floor (its lowest foot point one foot radius above z = 0). Local rotations are dropped
    (the joints are the ground truth)."""
    if not isinstance(motion, JointMotion):
        raise InvalidInputError(f"motion must be a synth.JointMotion, got {type(motion).__name__}")
    if not isinstance(prop, Proportions):
        raise InvalidInputError(f"prop must be a synth.Proportions, got {type(prop).__name__}")
    J = np.asarray(motion.joints, dtype=np.float64)
    rest = rest_joints(prop)
    out = np.empty_like(J)
    scale = _leg(rest) / _leg(J)
    out[:, 0] = J[:, 0] * scale
    for j in range(1, len(JOINTS)):
        p = _PARENT[j]
        d = J[:, j] - J[:, p]
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        rest_d = rest[j] - rest[p]
        # a bone of no length in a frame (never in a body) keeps the rest direction
        u = np.where(n > 1e-9, d / np.maximum(n, 1e-12), rest_d / max(float(np.linalg.norm(rest_d)), 1e-12))
        out[:, j] = out[:, p] + u * float(np.linalg.norm(rest_d))
    feet = out[:, [JOINTS.index(n) for n in ("l_ankle", "r_ankle", "l_toe", "r_toe")], 2]
    out[..., 2] -= feet.min() - prop.radius("foot")
    return JointMotion(name or motion.name, motion.fps, out, prop, None, motion.source)


def random_bodies(motions: Sequence[JointMotion], n: int, *, seed: int = 0, **spreads) -> list[JointMotion]:
    """``n`` motions on randomized bodies: body ``i`` (``random_proportions(seed + i)``) performs
    ``motions[i % len(motions)]``, named ``"<motion>~body<seed + i>"``."""
    if not motions:
        raise InvalidInputError("random_bodies needs at least one motion")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InvalidInputError(f"n must be a non-negative integer, got {n!r}")
    out = []
    for i in range(int(n)):
        m = motions[i % len(motions)]
        out.append(with_proportions(m, random_proportions(seed + i, **spreads), name=f"{m.name}~body{seed + i}"))
    return out
