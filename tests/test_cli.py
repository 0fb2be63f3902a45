"""The ``nssjax`` command line, end to end in a temporary folder."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from nssjax.cli import main
from nssjax.io import load_sequence


def test_synth_writes_sequence_groundtruth_and_picture(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["synth", "--motion", "walking", "--frames", "6", "--voxel-mm", "50", "--out", str(out)]) == 0
    vols = load_sequence(out / "walking_volumes.npz")
    assert len(vols) == 6 and all(v.n_occupied > 400 for v in vols)
    with np.load(out / "walking_groundtruth.npz") as gt:
        assert gt["joints"].shape == (6, 21, 3)
        assert gt["labels"].shape == (6, *vols[0].shape)
        assert np.array_equal(gt["labels"] >= 0, np.stack([v.occupancy for v in vols]))
    png = (out / "walking.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "6 frames" in capsys.readouterr().out


def test_synth_bad_input_gives_message_and_exit_code(tmp_path, capsys):
    assert main(["synth", "--voxel-mm", "0", "--out", str(tmp_path)]) == 1
    assert "--voxel-mm must be a positive number" in capsys.readouterr().err
    assert main(["synth", "--bvh", str(tmp_path / "missing.bvh"), "--out", str(tmp_path)]) == 1
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 zero\n")
    assert main(["synth", "--bvh", str(bad), "--out", str(tmp_path)]) == 1
    assert "line 4" in capsys.readouterr().err


def test_console_entry_point_runs():
    proc = subprocess.run([sys.executable, "-m", "nssjax.cli", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("nssjax ")
