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


def test_run_writes_bvh_summary_and_figures(tmp_path, capsys):
    import nssjax.synth as S
    from nssjax.io import save_sequence, save_volume
    from nssjax.io.bvh import read_bvh

    seq = S.synthesize(S.waving(n_frames=8), 50.0)
    vols = seq.volumes
    vols[3] = nssjax_ball(vols[3])  # a frame NSS cannot give a posture: filled and reported
    src = save_sequence(tmp_path / "wave.npz", vols, fps=10.0)
    before = src.read_bytes()
    out = tmp_path / "wave.bvh"
    rc = main(["run", str(src), "-o", str(out), "--figures", str(tmp_path / "figs"), "--quiet", "--up", "y"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "frame    3: interpolated" in text and "7 measured" in text and "1 interpolated" in text
    bvh = read_bvh(out)
    assert bvh.n_frames == 8 and abs(bvh.frame_time - 0.1) < 1e-9
    from nssjax.io.report import read_report, report_complete

    assert report_complete(tmp_path / "report.json") and f"the run report {tmp_path / 'report.json'}" in text
    assert [f["fill"] for f in read_report(tmp_path / "report.json")["frames"]][3] == "interpolated"
    assert src.read_bytes() == before  # the input is never touched
    figs = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert "wave.gif" in figs and "wave_fig6.png" in figs and any("fig3_shells" in f for f in figs)
    # a folder of frame files works the same (no stored fps: 10 Hz, said on stderr)
    folder = tmp_path / "frames"
    folder.mkdir()
    for t in (0, 1, 2):
        save_volume(folder / f"f{t:03d}.npz", seq.volumes[t])
    assert main(["run", str(folder), "-o", str(tmp_path / "f.bvh"), "--quiet", "--refine", "gauss_newton"]) == 0
    captured = capsys.readouterr()
    assert "using 10 Hz" in captured.err and read_bvh(tmp_path / "f.bvh").n_frames == 3
    assert "refined with gauss_newton" in captured.out  # (lbfgsb: test_eval_accuracy; its fit compiles in ~55 s)


def nssjax_ball(v):
    import nssjax

    occ = np.zeros(v.shape, bool)
    c = np.array(v.shape) // 2
    idx = np.indices(v.shape).reshape(3, -1).T
    occ.reshape(-1)[np.linalg.norm(idx - c, axis=1) <= 4] = True
    return nssjax.Volume(occ, v.voxel_size, v.origin)


def test_run_bad_input_and_nothing_produced(tmp_path, capsys):
    from nssjax.io import save_sequence

    assert main(["run", str(tmp_path / "none.npz"), "-o", str(tmp_path / "x.bvh")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["run", str(tmp_path), "-o", str(tmp_path / "no" / "x.bvh")]) == 1
    assert "does not exist" in capsys.readouterr().err
    import nssjax

    ball = nssjax_ball(nssjax.Volume(np.zeros((12, 12, 12), bool), 50.0))
    src = save_sequence(tmp_path / "ball.npz", [ball, ball], fps=10.0)
    assert main(["run", str(src), "-o", str(tmp_path / "ball.bvh"), "--quiet"]) == 1
    assert "no frame of the sequence has a posture" in capsys.readouterr().err
    assert not (tmp_path / "ball.bvh").exists()
    assert main(["run", str(src), "-o", str(tmp_path / "ball.txt")]) == 1
    assert ".bvh" in capsys.readouterr().err
    try:  # --refine takes a required solver: the input is not read as one
        rc = main(["run", "--refine", str(src), "-o", str(tmp_path / "ball.bvh")])
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2 and "invalid choice" in capsys.readouterr().err


def test_demo_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--voxel-mm", "50", "--frames", "6", "--motions", "walking", "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "walking" in text and "joint error" in text
    assert (out / "walking.bvh").exists() and (out / "figures" / "walking.gif").exists()
    with np.load(out / "walking_motion.npz") as m:
        assert m["joints"].shape == (6, 17, 3) and np.all(np.isfinite(m["joints"]))
    assert main(["demo", "--out", str(out), "--motions", "dancing"]) == 1
    assert "unknown motions" in capsys.readouterr().err
