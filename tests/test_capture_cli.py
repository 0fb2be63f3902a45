"""``nssjax capture`` end to end on videos of a virtual rig: a body painted over textured
backgrounds, written losslessly (FFV1), carved and saved as a volume sequence."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest

from nssjax.capture import Carver, VoxelGrid, write_rig
from nssjax.capture.cli import add_parser, main
from nssjax.io import load_sequence
from nssjax.synth import body_capsules, waving
from nssjax.synth.cameras import render_silhouettes, three_sided_rig

BOUNDS = ((-1500.0, -1500.0, 0.0), (1500.0, 1500.0, 2200.0))
N_FRAMES = 3


def _write(path, frames, fps=10.0):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), fps, (w, h))
    assert vw.isOpened()
    for f in frames:
        vw.write(f)
    vw.release()


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("capture")
    rig = three_sided_rig(4, bounds=BOUNDS)
    motion = waving(10)
    rng = np.random.default_rng(0)
    sils = [render_silhouettes(rig, body_capsules(motion.joints[t])) for t in range(N_FRAMES)]
    videos, backgrounds = [], []
    for c, cam in enumerate(rig):
        noise = rng.integers(0, 256, (cam.height // 8, cam.width // 8, 3), dtype=np.uint8)
        bg = cv2.resize(noise, (cam.width, cam.height), interpolation=cv2.INTER_CUBIC)
        bg = (bg // 3 + 60).astype(np.uint8)  # a dull, textured studio
        _write(d / f"bg{c}.avi", [bg] * 6)
        frames = []
        for t in range(N_FRAMES):
            f = bg.copy()
            f[sils[t][c]] = (30, 40, 220)  # a red body
            frames.append(f)
        _write(d / f"cam{c}.avi", frames)
        videos.append(d / f"cam{c}.avi")
        backgrounds.append(d / f"bg{c}.avi")
    rig_path = write_rig(d / "rig.yml", rig)
    return d, rig, sils, rig_path, videos, backgrounds


def _parse(argv):
    parser = argparse.ArgumentParser(prog="nssjax")
    add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["capture", *map(str, argv)])


def test_capture_command_writes_the_carved_sequence(recording, capsys):
    d, rig, sils, rig_path, videos, backgrounds = recording
    out = d / "volumes.npz"
    argv = [rig_path, *videos, "--background", *backgrounds, "--bounds",
            *[v for b in BOUNDS for v in b], "--voxel-mm", 50, "-o", out]
    assert main(_parse(argv)) == 0
    err = capsys.readouterr().err
    assert "carving" in err and "wrote" in err
    vols = load_sequence(out)
    assert len(vols) == N_FRAMES
    carver = Carver(rig, VoxelGrid.from_bounds(*BOUNDS, 50.0))
    for v, s in zip(vols, sils, strict=True):
        direct = carver.carve(s).occupancy
        iou = np.sum(v.occupancy & direct) / np.sum(v.occupancy | direct)
        assert iou > 0.9, iou
    with np.load(out) as z:
        assert float(z["fps"]) == pytest.approx(10.0)


def test_capture_command_frame_selection(recording):
    d, _, _, rig_path, videos, backgrounds = recording
    out = d / "two.npz"
    argv = [rig_path, *videos, "--background", *backgrounds, "--bounds",
            *[v for b in BOUNDS for v in b], "--frames", "1:3", "--quiet", "-o", out]
    assert main(_parse(argv)) == 0
    assert len(load_sequence(out)) == 2


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a[:2] + a[3:], "4 cameras"),  # a video missing
        (lambda a: [a[0], a[1] + "x", *a[2:]], "does not exist"),
        (lambda a: a[:-1] + ["out.txt"], "must end in .npz"),
        (lambda a: [*a[:-2], "--voxel-mm", "-5", *a[-2:]], "positive"),
        (lambda a: [*a[:-2], "--frames", "50:60", *a[-2:]], "selects no frame"),
    ],
)
def test_capture_command_bad_input(recording, capsys, change, message):
    d, _, _, rig_path, videos, backgrounds = recording
    argv = [str(x) for x in [rig_path, *videos, "--background", *backgrounds, "--bounds",
                             *[v for b in BOUNDS for v in b], "-o", d / "bad.npz"]]
    assert main(_parse(change(argv))) == 2
    assert message in capsys.readouterr().err
