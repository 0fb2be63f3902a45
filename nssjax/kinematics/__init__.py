"""kinematics stage: rotation representations (``rotations``), the body layout (``body``) and volume to
posture (``posture``: ``labelling``, ``limbs``, ``assembly``; the proportion rule ``proportions``)."""

from . import rotations as _rotations
from .body import BODIES, BODY_PARENTS, LIMB_LABELS
from .limbs import LimbPosture
from .posture import Posture, posture
from .rotations import *  # noqa: F403 - every public name of rotations, as listed in its __all__
from .settings import PostureConfig

__all__ = [
    "BODIES",
    "BODY_PARENTS",
    "LIMB_LABELS",
    "LimbPosture",
    "Posture",
    "PostureConfig",
    "posture",
    *_rotations.__all__,
]
