"""sequence stage: the sequence pass (``run_sequence``): correspondence between frames, one
normalized model, filled frames, zero-phase filtering (``filtering``), and the ``Motion``."""

from .filtering import DEFAULT_CUTOFF_HZ, DEFAULT_ORDER, lowpass, lowpass_quaternions, lowpass_rotations, min_frames
from .motion import Fill, Motion
from .run import SequenceFailure, run_sequence
from .settings import SequenceConfig

__all__ = [
    "DEFAULT_CUTOFF_HZ",
    "DEFAULT_ORDER",
    "Fill",
    "Motion",
    "SequenceConfig",
    "SequenceFailure",
    "lowpass",
    "lowpass_quaternions",
    "lowpass_rotations",
    "min_frames",
    "run_sequence",
]
