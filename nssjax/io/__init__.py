"""File formats: volumes (npy/npz), BVH motion files."""

from .volumes import load_sequence, load_volume, save_sequence, save_volume, sequence_fps

__all__ = ["load_sequence", "load_volume", "save_sequence", "save_volume", "sequence_fps"]
