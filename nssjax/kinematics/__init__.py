"""kinematics stage: rotation representations (``rotations``) and volume to posture (``posture``)."""

from . import rotations as _rotations
from .posture import BODIES, BODY_PARENTS, LIMB_LABELS, LimbPosture, Posture, posture
from .rotations import *  # noqa: F403 - every public name of rotations, as listed in its __all__

__all__ = [
    "BODIES",
    "BODY_PARENTS",
    "LIMB_LABELS",
    "LimbPosture",
    "Posture",
    "posture",
    *_rotations.__all__,
]
