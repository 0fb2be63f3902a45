"""File formats: volumes (npy/npz) with their capture record, BVH motion files, TRC markers."""

from .volumes import CaptureRecord, load_capture, load_sequence, load_volume, save_sequence, save_volume, sequence_fps

__all__ = [
    "CaptureRecord", "load_capture", "load_sequence", "load_volume", "save_sequence", "save_volume", "sequence_fps",
]  # fmt: skip
