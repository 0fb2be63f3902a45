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
            *[v for b in BOUNDS for v in b], "--voxel-mm", 50, "-o", out]  # fmt: skip
    assert main(_parse(argv)) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"wrote {out}: 3 frames")  # the result on stdout
    assert "wrote" not in captured.err  # progress (a terminal only) and diagnostics on stderr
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
            *[v for b in BOUNDS for v in b], "--frames", "1:3", "--quiet", "-o", out]  # fmt: skip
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
                             *[v for b in BOUNDS for v in b], "-o", d / "bad.npz"]]  # fmt: skip
    assert main(_parse(change(argv))) == 1  # an error nssjax explains (argparse usage errors: 2)
    assert message in capsys.readouterr().err


def test_capture_record_round_trip(tmp_path):
    from nssjax.capture import Camera, Rig
    from nssjax.io import save_sequence
    from nssjax.io.volumes import CaptureRecord, load_capture
    from nssjax.types import Volume

    K = np.array([[800.0, 0, 320], [0, 810.0, 240], [0, 0, 1]])
    rig = Rig((Camera(K, (0.1, -0.05, 0.001, 0.002, 0.01), (0.1, 0.2, 0.3), (10.0, 20, 3000), (640, 480), "a"),
               Camera(K, (), (0.0, 3.0, 0), (0, 0, 2500.0), None, "b")))  # fmt: skip
    vols = [Volume(np.eye(4, dtype=bool)[:, :, None].repeat(3, 2), 25.0) for _ in range(3)]
    rec = CaptureRecord(rig, ("/v/a.mp4", "/v/b"), np.array([4, 7, 10]), ("/m/a", "/m/b"))
    path = save_sequence(tmp_path / "s.npz", vols, fps=12.5, capture=rec)
    back = load_capture(path)
    assert back.videos == rec.videos and back.masks == rec.masks
    np.testing.assert_array_equal(back.frame_indices, [4, 7, 10])
    for c0, c1 in zip(rig, back.rig, strict=True):
        assert c0.name == c1.name and c0.image_size == c1.image_size
        for k in ("K", "dist", "rvec", "tvec"):
            np.testing.assert_array_equal(getattr(c0, k), getattr(c1, k))
    assert len(load_sequence(path)) == 3  # the volumes read as before
    rec2 = CaptureRecord(rig, rec.videos, [0, 1, 2])
    assert load_capture(save_sequence(tmp_path / "n.npz", vols, capture=rec2)).masks is None
    assert load_capture(save_sequence(tmp_path / "old.npz", vols, fps=10.0)) is None  # files without a record
    with pytest.raises(ValueError, match="3 volumes"):
        save_sequence(tmp_path / "bad.npz", vols, capture=CaptureRecord(rig, rec.videos, [0, 1]))
    with pytest.raises(ValueError, match="2 videos"):
        CaptureRecord(rig, ("/v/a.mp4",), [0])


def test_capture_finds_bounds_and_stores_its_record(recording, capsys):
    from nssjax.io.volumes import load_capture

    d, rig, sils, rig_path, videos, backgrounds = recording
    out = d / "auto.npz"
    argv = [rig_path, *videos, "--background", *backgrounds, "--voxel-mm", 50, "--frames", "0:3:2", "-o", out]
    assert main(_parse(argv)) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("wrote") and len(captured.out.splitlines()) == 1  # only the result
    line = next(x for x in captured.err.splitlines() if "--bounds" in x)
    assert "frames 0, 2" in line
    lo_hi = np.array(line.split("--bounds")[1].split(), float)
    v = load_sequence(out)[0]
    occupied = v.origin + np.argwhere(v.occupancy) * v.voxel_size
    assert np.all(occupied.min(0) >= lo_hi[:3]) and np.all(occupied.max(0) <= lo_hi[3:])
    # the printed bounds, pasted back, give the same grid
    again = d / "again.npz"
    assert main(_parse([*argv[:-2], "--bounds", *lo_hi, "--quiet", "-o", again])) == 0
    assert np.array_equal(load_sequence(again)[0].occupancy, v.occupancy)
    rec = load_capture(out)
    assert rec.masks is None and rec.videos == tuple(str(p.resolve()) for p in videos)
    np.testing.assert_array_equal(rec.frame_indices, [0, 2])
    for c0, c1 in zip(rig, rec.rig, strict=True):
        np.testing.assert_allclose(c1.K, c0.K)
        assert c1.image_size == c0.image_size
