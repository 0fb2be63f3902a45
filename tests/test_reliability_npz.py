"""Damaged volume files found by the fuzz campaign (issue 28, experiments/fuzz.py seed 2)."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from nssjax.errors import InvalidInputError
from nssjax.io import load_capture, load_sequence, load_volume, save_sequence, sequence_fps
from nssjax.types import Volume


def test_a_member_that_is_not_an_array_is_refused(tmp_path):
    """A member whose first bytes are damaged (zeroed: no NumPy magic) comes out of ``np.load`` as raw
    bytes; every loader raised AttributeError ('bytes' object has no attribute 'dtype')."""
    occ = np.zeros((4, 4, 4), bool)
    occ[1:3, 1:3, 1:3] = True
    good = save_sequence(tmp_path / "good.npz", [Volume(occ, 50.0)], fps=10.0)
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            dst.writestr(info.filename, bytes(10) + data[10:] if info.filename == "occupancy.npy" else data)
    assert load_sequence(good)[0].occupancy.sum() == 8  # (the good file loads)
    for fn in (load_sequence, load_volume, sequence_fps, load_capture):
        with pytest.raises(InvalidInputError, match=r"bad\.npz: member\(s\) \['occupancy'\] are not NumPy arrays"):
            fn(bad)
