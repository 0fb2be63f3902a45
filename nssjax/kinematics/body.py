"""The body layout every stage shares: ten bodies in a fixed order, their parents, and the five
limbs' labels, with named indices so that no module writes ``2 + 2 * i`` or ``(6, 8)``.

Bodies: the torso (the root), the head, then each limb's upper and lower segment in the order
``arm1, arm2, leg1, leg2``. Labels are consistent but not semantic (``arm1`` / ``arm2``); the
sequence pass finds the true sides (``sequence.correspondence.arm1_side``).
"""

from __future__ import annotations

__all__ = [
    "ARMS",
    "BODIES",
    "BODY_PARENTS",
    "HEAD",
    "HUMAN_BRANCHING",
    "LEG_TO_HEAD",
    "LEG_TO_TORSO",
    "HUMAN_LIMBS",
    "LEGS",
    "LIMB_LABELS",
    "LIMBS4",
    "LOWER",
    "THIGHS",
    "TORSO",
    "UPPER",
    "lower",
    "upper",
]

BODIES: tuple[str, ...] = (
    "torso", "head",
    "arm1_upper", "arm1_lower", "arm2_upper", "arm2_lower",
    "leg1_upper", "leg1_lower", "leg2_upper", "leg2_lower",
)  # fmt: skip
BODY_PARENTS: tuple[int, ...] = (-1, 0, 0, 2, 0, 4, 0, 6, 0, 8)
LIMB_LABELS: tuple[str, ...] = ("head", "arm1", "arm2", "leg1", "leg2")
LIMBS4: tuple[str, ...] = LIMB_LABELS[1:]
"""The four two-link limbs, in body order."""

TORSO, HEAD = 0, 1

HUMAN_LIMBS = len(LIMB_LABELS)
"""Head, two arms, two legs: the limbs a posture needs..."""

HUMAN_BRANCHING = 2
"""... at two branching nodes, the chest and the pelvis."""


LEG_TO_HEAD = 1.5
"""A posture's leg (hip to ankle) is at least this many times its head (chest to head centre):
0.49 / 0.13 of the height standing, Drillis and Contini, about 3.8."""

LEG_TO_TORSO = 1.0
"""... and at least this many times its torso (pelvis to shoulders, 0.29 of the height: 1.7)."""


def upper(i: int) -> int:
    """Body index of two-link limb ``i``'s upper segment (``i`` indexes :data:`LIMBS4`)."""
    return 2 + 2 * i


def lower(i: int) -> int:
    """Body index of two-link limb ``i``'s lower segment."""
    return 3 + 2 * i


UPPER: tuple[int, ...] = tuple(upper(i) for i in range(len(LIMBS4)))  # upper arms, thighs
LOWER: tuple[int, ...] = tuple(lower(i) for i in range(len(LIMBS4)))  # forearms, shins
ARMS: tuple[int, ...] = (0, 1)  # indices into LIMBS4
LEGS: tuple[int, ...] = (2, 3)
THIGHS: tuple[int, ...] = tuple(upper(i) for i in LEGS)
