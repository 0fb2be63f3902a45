"""Damaged and odd inputs end in nssjax's own error (issue 28's probe): damaged volume files,
stored frame rates that are no capture rate, settings of the wrong type, frame folders in
natural order."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

import nssjax
from nssjax.cli import _load_frames
from nssjax.errors import InvalidInputError
from nssjax.io import load_sequence, save_sequence, sequence_fps
from nssjax.types import Volume


def _vol(n=6, voxel=50.0) -> Volume:
    occ = np.zeros((n, n, n), bool)
    occ[1:-1, 1:-1, 1:-1] = True
    return Volume(occ, voxel)


def test_damaged_volume_files(tmp_path):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")  # what an interrupted copy leaves
    with pytest.raises(InvalidInputError, match="not a readable NumPy file"):
        load_sequence(empty)
    good = save_sequence(tmp_path / "good.npz", [_vol()], fps=10.0)
    # a corrupt deflate stream: the member's compressed bytes overwritten
    raw = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as z:
        info = z.getinfo("occupancy.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    raw[start + 2 : start + 40] = bytes(38)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(InvalidInputError, match="bad.npz"):
        load_sequence(bad)
    # an .npy header that declares a huge shape
    huge = tmp_path / "huge.npy"
    header = "{'descr': '|b1', 'fortran_order': False, 'shape': (100000, 100000, 100000), }"
    header += " " * (118 - len(header)) + "\n"
    huge.write_bytes(b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode() + b"\x00" * 64)
    with pytest.raises(InvalidInputError, match="huge.npy"):
        load_sequence(huge)


@pytest.mark.parametrize("fps", [np.nan, -5.0, 0.0, 1e-300, 1e9, np.array([10.0, 20.0]), np.array("ten")])
def test_a_stored_fps_that_is_no_capture_rate_is_refused(tmp_path, fps):
    p = tmp_path / "seq.npz"
    occ = _vol().occupancy
    np.savez_compressed(p, occupancy=occ[None], voxel_size=np.full(3, 50.0), origin=np.zeros(3), fps=fps)
    with pytest.raises(InvalidInputError, match="stored fps"):
        sequence_fps(p)


def test_a_plausible_stored_fps_is_read(tmp_path):
    p = save_sequence(tmp_path / "seq.npz", [_vol()], fps=59.94)
    assert sequence_fps(p) == pytest.approx(59.94)


def test_settings_of_the_wrong_type_are_refused():
    v = _vol()
    with pytest.raises(InvalidInputError, match="config must be an nssjax.Config"):
        nssjax.run(v, config="fast", throw=False)
    with pytest.raises(InvalidInputError, match="config must be an nssjax.Config"):
        nssjax.run_sequence([v], config="fast", fps=10.0)
    with pytest.raises(InvalidInputError, match="sequence must be a SequenceConfig"):
        nssjax.run_sequence([v], sequence={"cutoff_hz": 3}, fps=10.0)


def test_frame_folders_run_in_natural_order(tmp_path, capsys):
    for i, n in ((1, 5), (2, 6), (10, 7)):  # a grid size per frame tells the order
        save_sequence(tmp_path / f"frame{i}.npz", [_vol(n)])
    vols, fps = _load_frames(tmp_path, None)
    assert [v.shape[0] for v in vols] == [5, 6, 7] and fps is None
    save_sequence(tmp_path / "frame11.npz", [_vol(8, voxel=25.0)])
    _load_frames(tmp_path, None)
    assert "2 voxel sizes" in capsys.readouterr().err
