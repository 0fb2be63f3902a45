"""sequence stage: zero-phase low-pass filtering (``filtering``); the sequence pass builds on it."""

from .filtering import DEFAULT_CUTOFF_HZ, DEFAULT_ORDER, lowpass, lowpass_quaternions, lowpass_rotations, min_frames

__all__ = ["DEFAULT_CUTOFF_HZ", "DEFAULT_ORDER", "lowpass", "lowpass_quaternions", "lowpass_rotations", "min_frames"]
