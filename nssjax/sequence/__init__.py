"""sequence stage: the sequence pass (``run_sequence``): correspondence between frames, one
normalized model, filled frames, zero-phase filtering (``filtering``), and the ``Motion``.

``run_sequence`` and ``SequenceFailure`` (``run``, above ``nssjax.pipeline``) are imported on
first use: ``nssjax.config`` imports ``nssjax.sequence.settings``, which runs this file first,
and ``run`` imports ``nssjax.config``."""

from .filtering import DEFAULT_CUTOFF_HZ, DEFAULT_ORDER, lowpass, lowpass_quaternions, lowpass_rotations, min_frames
from .motion import Fill, Motion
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


def __getattr__(name: str):
    if name in ("SequenceFailure", "run_sequence"):
        from .run import SequenceFailure, run_sequence

        return {"SequenceFailure": SequenceFailure, "run_sequence": run_sequence}[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
