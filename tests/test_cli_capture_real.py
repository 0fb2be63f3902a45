"""The command line end to end on the shared real recording (pose2sim_balancing: 4 portrait
cameras, Pose2Sim's TOML calibration, MediaPipe person masks): ``nssjax capture`` with
``--masks`` and found bounds, then ``nssjax run`` to BVH + TRC with overlays; and the
``run`` options that must fail before any work.

Three frames (20, 40, 60) at 50 mm keep it short. ``run`` runs as users run it, with the ghost-limb
test against the capture record's cameras (tests/test_ghosts.py): frame 40 of these three is then
filled by a model fit, whose compilation costs ~60 s more; the recovered joints of the frames with
a posture of their own must project inside every camera's person mask.
"""

from __future__ import annotations

import contextlib
import csv
import io
from pathlib import Path

import cv2
import numpy as np
import pytest

from nssjax.cli import main

FRAMES = "20:61:20"


def _main(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def recording(shared_data):
    root = shared_data / "multiview" / "pose2sim_balancing"
    cams = [f"cam0{c}" for c in range(1, 5)]
    return (
        root / "calibration" / "Calib_qualisys.toml",
        [root / "videos" / f"{c}.mp4" for c in cams],
        [root / "masks_mediapipe_pose" / c for c in cams],
    )


@pytest.fixture(scope="module")
def captured(recording, tmp_path_factory):
    toml, videos, masks = recording
    d = tmp_path_factory.mktemp("real_cli")
    out = d / "x.npz"
    rc, stdout, stderr = _main("capture", toml, *videos, "--masks", *masks, "--voxel-mm", 50, "--frames", FRAMES,
                               "-o", out)  # fmt: skip (not --quiet: the found bounds are printed for reuse)
    return d, out, rc, stdout, stderr


def test_capture_with_masks_and_found_bounds(captured, recording):
    from nssjax.io import load_sequence
    from nssjax.io.volumes import load_capture

    _, out, rc, stdout, stderr = captured
    _, videos, masks = recording
    assert rc == 0, stderr
    assert stdout.startswith("wrote ") and stdout.count("\n") == 1  # the result on stdout, diagnostics on stderr
    # cam01/cam02 are 1080 wide, calibrated at 1088: accepted with a warning
    assert "warning: camera 'cam_01'" in stderr and "warning: camera 'cam_02'" in stderr
    assert "--bounds " in stderr and "frames 20, 40, 60" in stderr
    vols = load_sequence(out)
    assert len(vols) == 3 and all(v.voxel_size[0] == 50.0 for v in vols)
    assert all(700 < v.n_occupied < 2000 for v in vols), [v.n_occupied for v in vols]
    rec = load_capture(out)
    assert rec.videos == tuple(str(v.resolve()) for v in videos)
    assert rec.masks == tuple(str(m.resolve()) for m in masks)
    np.testing.assert_array_equal(rec.frame_indices, [20, 40, 60])
    assert [c.image_size for c in rec.rig] == [(1080, 1920), (1080, 1920), (1088, 1920), (1088, 1920)]


def test_run_writes_bvh_trc_and_overlays(captured):
    from nssjax.io.bvh import read_bvh
    from nssjax.io.volumes import load_capture

    d, out, rc, _, _ = captured
    assert rc == 0
    bvh, trc, overlay = d / "x.bvh", d / "x.trc", d / "overlay"
    rc, stdout, stderr = _main("run", out, "-o", bvh, "-o", trc, "--units", "mm", "--up", "z", "--overlay", overlay,
                               "--quiet")  # fmt: skip
    assert rc == 0, stderr
    assert "ghost limbs tested against the 4 cameras" in stderr
    assert "measured" in stdout and "wrote" in stdout
    assert "warning" not in stdout  # warnings go to stderr
    assert read_bvh(bvh).n_frames == 3
    with open(trc, newline="") as f:
        rows = list(csv.reader(f, delimiter="\t"))
    assert rows[2][4] == "mm" and int(rows[2][2]) == 3
    names = [n for n in rows[3][2:] if n]
    assert names[:2] == ["Head", "Neck"] and "RKnee" in names and "LWrist" in names
    pos = np.array([[float(v) for v in r[2:]] for r in rows[5:]]).reshape(3, len(names), 3)
    # every marker lies inside every camera's image, and the head above the ankles (he leans far
    # over in frame 40: the head 1.0 m up, the free ankle 0.4 m)
    for cam in load_capture(out).rig:
        for t in range(3):
            assert cam.sees(pos[t]).all(), (cam.name, t)
    # the frames with a posture of their own: their joints inside every camera's person mask
    # (grown by 40 px, ~100 mm at the cameras' 4 m: the joint error of a 50 mm hull)
    filled = {int(line.split()[1].rstrip(":")) for line in stdout.splitlines() if line.strip().startswith("frame")}
    measured = [t for t in range(3) if t not in filled]
    assert measured, stdout
    rec = load_capture(out)
    inside = []
    for c, cam in enumerate(rec.rig):
        for t in measured:
            mask = cv2.imread(str(Path(rec.masks[c]) / f"{rec.frame_indices[t]:04d}.png"), 0) > 0
            grown = cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (81, 81))) > 0
            uv = np.round(cam.project(pos[t])).astype(int)
            inside += list(grown[uv[:, 1].clip(0, mask.shape[0] - 1), uv[:, 0].clip(0, mask.shape[1] - 1)])
    assert np.mean(inside) >= 0.9, f"{np.mean(inside):.2f} of the measured joints inside the masks"
    ankles = pos[:, [names.index("RAnkle"), names.index("LAnkle")], 2]
    assert np.all(pos[:, 0, 2] > ankles.max(axis=1) + 400.0) and np.all(pos[:, 0, 2] > ankles.min(axis=1) + 800.0)
    files = sorted(p.name for p in overlay.iterdir())
    assert files == sorted(f"cam_0{c}_overlay.{e}" for c in range(1, 5) for e in ("png", "mp4"))
    sheet = cv2.imread(str(overlay / "cam_01_overlay.png"))
    assert sheet is not None and sheet.shape[0] == 480  # three 270 x 480 tiles in one row
    assert sheet.shape[1] == 3 * 270


def test_capture_refuses_masks_of_another_size(recording, tmp_path):
    toml, videos, masks = recording
    # cam01's 1080-wide masks given for cam03 (1088 wide)
    rc, _, stderr = _main("capture", toml, *videos, "--masks", masks[0], masks[1], masks[0], masks[3],
                          "--voxel-mm", 50, "-o", tmp_path / "x.npz")  # fmt: skip
    assert rc == 1
    assert "is 1080x1920 but its video is 1088x1920" in stderr
    rc, _, stderr = _main("capture", toml, *videos, "--masks", *masks[:3], "-o", tmp_path / "x.npz")
    assert rc == 1 and "but 3 mask folders were given" in stderr
    assert not (tmp_path / "x.npz").exists()


def test_run_checks_outputs_and_overlay_before_any_work(tmp_path):
    from nssjax.io import save_sequence
    from nssjax.types import Volume

    occ = np.zeros((8, 8, 8), bool)
    src = save_sequence(tmp_path / "plain.npz", [Volume(occ, 50.0)], fps=10.0)
    for argv, message in [
        (["-o", tmp_path / "x.bvh", "-o", tmp_path / "x.gif"], "unknown format '.gif'"),
        (["-o", tmp_path / "x.bvh", "-o", tmp_path / "x.bvh"], "the same file twice"),
        (["-o", tmp_path / "no" / "x.trc"], "does not exist"),
        (["-o", tmp_path / "x.trc", "--overlay", tmp_path / "ov"], "has no capture record"),
    ]:
        rc, stdout, stderr = _main("run", src, *argv, "--quiet")
        assert rc == 1, stderr
        assert message in stderr and stderr.startswith("nssjax run: error:")
        assert "nssjax run" not in stdout  # nothing ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.npz"]
    assert main(["run", str(src), "-o", str(tmp_path / "x.trc"), "--units", "inch"]) == 2  # argparse usage errors


def test_capture_plate_free_default(captured, recording):
    """Without --masks or --background the plate-free method makes the silhouettes: the plumbing
    only (the three selected frames alone, ~20 s; what the method finds is its own tests' business:
    with 12 more frames to learn the background from it takes ~60 s)."""
    from nssjax.io.volumes import load_capture

    d, _, _, _, _ = captured
    toml, videos, _ = recording
    out = d / "plate_free.npz"
    rc, stdout, stderr = _main("capture", toml, *videos, "--voxel-mm", 50, "--frames", FRAMES,
                               "--plate-free-frames", 0, "-o", out)  # fmt: skip
    assert rc == 0, stderr
    assert "plate-free silhouettes: 3 frames x 4 cameras" in stderr and stdout.startswith("wrote ")
    rec = load_capture(out)
    assert rec.masks is None
    np.testing.assert_array_equal(rec.frame_indices, [20, 40, 60])
