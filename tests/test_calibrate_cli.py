"""``nssjax calibrate`` on rendered chessboard / ChArUco recordings (the views of
tests/test_capture_calibration.py: a board rendered through known cameras with lens distortion):
the TOML it writes, read back with the standard library, recovers every camera."""

from __future__ import annotations

import tomllib

import cv2
import numpy as np
import pytest

from nssjax.capture import Camera, CharucoBoard, Chessboard
from nssjax.capture.calibration import _texture_layout
from nssjax.cli import main
from nssjax.synth.cameras import render_plane

CAMERAS = [
    Camera(np.array([[600.0, 0, 322.0], [0, 590.0, 238.0], [0, 0, 1]]), np.array([-0.25, 0.08, 0.001, -0.0005, 0.0]),
           image_size=(640, 480)),
    Camera(np.array([[660.0, 0, 316.0], [0, 655.0, 244.0], [0, 0, 1]]), np.array([-0.15, 0.03, 0.0, 0.0005, 0.0]),
           image_size=(640, 480)),
]  # fmt: skip


def _board_centre(board):
    tex, mmpp, org = _texture_layout(board, 40)
    size_mm = np.array(tex.shape[::-1]) * mmpp
    return tex, mmpp, org, np.array([size_mm[0] / 2 - org[0] * mmpp, size_mm[1] / 2 - org[1] * mmpp, 0.0])


def _moving_board(cam, board, n, seed):
    """Views of a board held at varied tilts in front of ``cam`` (as test_capture_calibration._views)."""
    rng = np.random.default_rng(seed)
    tex, mmpp, org, centre = _board_centre(board)
    out = []
    for _ in range(n):
        rv = np.array([rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), rng.uniform(-0.3, 0.3)])
        ctr = np.array([rng.uniform(-120, 120), rng.uniform(-90, 90), rng.uniform(550, 800)])
        tv = ctr - cv2.Rodrigues(rv)[0] @ centre
        out.append(render_plane(cam, tex, mmpp, org, rv, tv, supersample=1))  # 1: 4x faster, still < 0.25 px
    return out


def _looking_at(centre_world, target):
    """Board -> camera rotation vector and translation of a camera at ``centre_world`` aimed at ``target``."""
    z = target - centre_world
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, -1.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    return cv2.Rodrigues(R)[0].ravel(), -R @ centre_world


def _write(folder, images):
    folder.mkdir()
    for i, img in enumerate(images):
        assert cv2.imwrite(str(folder / f"f{i:02d}.png"), img)
    return folder


def _recordings(tmp_path, board, n_views):
    """Per camera an intrinsics folder (moving board) and an extrinsics folder (the still board
    on the floor: the world frame), and the true posed cameras."""
    tex, mmpp, org, centre = _board_centre(board)
    # the cameras 700-800 mm from the board, 35-45 degrees off its normal, from two sides
    centres = [centre + np.array([-420.0, -120.0, -620.0]), centre + np.array([380.0, 200.0, -640.0])]
    intr, extr, truth = [], [], []
    for c, (cam, cw) in enumerate(zip(CAMERAS, centres, strict=True)):
        rv, tv = _looking_at(cw, centre)
        truth.append(cam.with_pose(rv, tv).with_name(f"cam{c + 1}"))
        still = render_plane(cam, tex, mmpp, org, rv, tv, supersample=1)
        intr.append(_write(tmp_path / f"intr{c}", _moving_board(cam, board, n_views, seed=10 + c)))
        extr.append(_write(tmp_path / f"extr{c}", [still, still]))
    return intr, extr, truth


def _read_back(path):
    """Cameras of a Pose2Sim / Anipose TOML read with the standard library: K, centre (mm), R."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    assert data["metadata"]["length_unit"] == "m"
    out = []
    for key in sorted(k for k in data if k.startswith("cam_")):
        t = data[key]
        R = cv2.Rodrigues(np.array(t["rotation"], float))[0]
        centre = -R.T @ (np.array(t["translation"], float) * 1000.0)
        out.append((t["name"], np.array(t["matrix"], float), centre, R, tuple(t["size"])))
    return out


def _check(path, truth, *, f_rel, c_px, centre_mm, angle_deg):
    back = _read_back(path)
    assert [b[0] for b in back] == [c.name for c in truth]
    for (name, K, centre, R, size), cam in zip(back, truth, strict=True):
        err_c = np.linalg.norm(centre - cam.center)
        err_r = np.degrees(np.linalg.norm(cv2.Rodrigues(R @ cam.R.T)[0]))
        print(f"{name}: centre off {err_c:.2f} mm, rotation off {err_r:.3f} deg, "
              f"fx {K[0, 0]:.1f}/{cam.K[0, 0]:.0f} fy {K[1, 1]:.1f}/{cam.K[1, 1]:.0f}")  # fmt: skip
        assert size == cam.image_size
        np.testing.assert_allclose(np.diag(K)[:2], np.diag(cam.K)[:2], rtol=f_rel)
        np.testing.assert_allclose(K[:2, 2], cam.K[:2, 2], atol=c_px)
        assert err_c < centre_mm and err_r < angle_deg


@pytest.mark.parametrize(
    "board, argv",
    [
        (Chessboard(9, 6, 30.0), ["--board-size", "9", "6", "--square-mm", "30"]),
        (CharucoBoard(9, 7, 30.0, 22.0), ["--board", "charuco", "--board-size", "9", "7", "--square-mm", "30",
                                           "--marker-mm", "22"]),
    ],
    ids=["chessboard", "charuco"],
)  # fmt: skip
def test_calibrate_recovers_the_cameras(tmp_path, capsys, board, argv):
    intr, extr, truth = _recordings(tmp_path, board, n_views=12)
    out = tmp_path / "Calib.toml"
    rc = main(["calibrate", *argv, "--intrinsics", *map(str, intr), "--extrinsics", *map(str, extr),
               "-o", str(out), "--quiet"])  # fmt: skip
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert captured.err == ""  # quiet, and no camera above the 1 px threshold
    lines = captured.out.splitlines()
    assert lines[0].startswith("cam1: intrinsics") and "extrinsics" in lines[0] and lines[-1].startswith("wrote")
    rms = [float(line.split("intrinsics ")[1].split(" px")[0]) for line in lines[:2]]
    assert all(r < 0.5 for r in rms), rms
    # focal lengths within 1%, the principal point within 2% of the image width (the least determined
    # of the intrinsics from 12 views: 6-7 px off for the ChArUco views), centres within 8 mm of ~770 mm
    # (1%), rotations within 1 degree (a principal point 6 px off at f = 600 px turns the camera 0.6 degree)
    _check(out, truth, f_rel=0.01, c_px=12.8, centre_mm=8.0, angle_deg=1.0)
    # the file is also one nssjax reads (capture's rig)
    from nssjax.capture import read_rig

    rig = read_rig(out)
    np.testing.assert_allclose(rig[1].center, truth[1].center, atol=5.0)


def test_calibrate_extrinsics_from_known_intrinsics_and_the_threshold(tmp_path, capsys):
    from nssjax.capture import Rig, write_toml_rig

    board = Chessboard(9, 6, 30.0)
    _, extr, truth = _recordings(tmp_path, board, n_views=0)
    known = write_toml_rig(tmp_path / "intrinsics.toml", Rig(tuple(c.with_pose(np.zeros(3), np.zeros(3))
                                                                for c in truth)))  # fmt: skip
    out = tmp_path / "posed.toml"
    base = ["calibrate", "--board-size", "9", "6", "--square-mm", "30", "--intrinsics-from", str(known),
            "--extrinsics", *map(str, extr), "-o", str(out)]  # fmt: skip
    assert main([*base, "--max-error-px", "1e-6"]) == 0  # a warning above the threshold, not a failure
    captured = capsys.readouterr()
    assert "exceeds --max-error-px" in captured.err and "cam1" in captured.err and "cam2" in captured.err
    assert "warning" not in captured.out
    _check(out, truth, f_rel=1e-9, c_px=1e-6, centre_mm=4.0, angle_deg=0.3)  # intrinsics exact: the pose alone
    # a wrong board size: the board is not found, an explained failure (1); inputs never overwritten (1)
    assert main([*base[:1], "--board-size", "7", "5", *base[4:-1], str(tmp_path / "x.toml")]) == 1
    assert "not found" in capsys.readouterr().err and not (tmp_path / "x.toml").exists()
    assert main([*base[:-1], str(known)]) == 1
    assert "never overwritten" in capsys.readouterr().err
    assert main([*base[:-2]]) == 2  # no -o: usage
