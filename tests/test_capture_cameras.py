"""Cameras and camera files: projection, visibility, FileStorage / .mat / rig round trips, and
uu_4cam's real files (headerless intrinsics.xml that disagrees with config.xml)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from nssjax.capture import (
    Camera,
    Rig,
    read_camera,
    read_intrinsics,
    read_projection_matrices,
    read_rig,
    write_camera,
    write_rig,
)
from nssjax.errors import DataNotFoundError, InvalidInputError


def _camera(dist=(-0.3, 0.1, 0.001, -0.001, 0.0)):
    R = cv2.Rodrigues(np.array([0.1, -0.2, 0.05]))[0]
    return Camera(
        np.array([[500.0, 0, 320], [0, 505.0, 240], [0, 0, 1]]), np.array(dist), R,
        np.array([10.0, -20.0, 3000.0]), (640, 480), name="c",
    )


def test_rotation_matrix_and_rodrigues_agree():
    c = _camera()
    c2 = Camera(c.K, c.dist, c.rvec, c.tvec, c.image_size)
    np.testing.assert_allclose(c.R, c2.R, atol=1e-12)
    np.testing.assert_allclose(c.to_camera(c.center[None]), 0.0, atol=1e-9)


def test_from_projection_reproduces_P_and_pixels():
    rng = np.random.default_rng(0)
    c = _camera(dist=())
    P = c.P * -3.7  # any scale; the sign flips which side is "in front"
    c2 = Camera.from_projection(-P, c.image_size)
    np.testing.assert_allclose(c2.P / np.linalg.norm(c2.P), c.P / np.linalg.norm(c.P), atol=1e-12)
    X = rng.normal(size=(50, 3)) * 300
    x = np.c_[X, np.ones(50)] @ c.P.T
    np.testing.assert_allclose(c2.project(X), x[:, :2] / x[:, 2:], atol=1e-8)
    assert np.all(c2.to_camera(X)[:, 2] > 0)


def test_from_projection_with_reflection_keeps_a_rotation():
    c = _camera(dist=())
    P = np.diag([1.0, -1.0, 1.0]) @ c.K @ np.hstack([c.R, c.tvec[:, None]])  # mirrored rows
    P[:, :3] = P[:, :3] @ np.diag([1.0, 1.0, 1.0])
    P2 = P @ np.diag([1.0, 1.0, -1.0, 1.0])  # mirrored world: det < 0
    cam = Camera.from_projection(P2, (640, 480))
    assert np.linalg.det(cam.R) == pytest.approx(1.0)
    X = np.array([[0.0, 0.0, -100.0], [50.0, 20.0, 30.0]])
    x = np.c_[X, np.ones(2)] @ P2.T
    np.testing.assert_allclose(cam.project(X), x[:, :2] / x[:, 2:], atol=1e-8)


def test_sees_behind_outside_and_folded_points():
    c = _camera(dist=(-0.2, 0.0, 0, 0, 0))  # r_d = r (1 - 0.2 r^2) folds back past r = 1.29
    inside = c.center + 1000 * c.R[2]
    behind = c.center - 1000 * c.R[2]
    # A point far off-axis: the polynomial maps it back into the image.
    far = c.center + c.R.T @ np.array([2.0, 0.0, 1.0]) * 1000
    uv = c.project(far[None])[0]
    assert 0 <= uv[0] < 640 and 0 <= uv[1] < 480, "test premise: the far point folds into the image"
    assert c.sees(np.stack([inside, behind, far])).tolist() == [True, False, False]


def test_camera_validation():
    with pytest.raises(InvalidInputError, match="distortion"):
        Camera(np.eye(3), np.zeros(3))
    with pytest.raises(InvalidInputError, match="image size"):
        Camera(np.eye(3)).width  # noqa: B018
    with pytest.raises(InvalidInputError, match="unique"):
        Rig((_camera(), _camera()))


@pytest.mark.parametrize("suffix", [".xml", ".yml", ".json"])
def test_camera_file_round_trip(tmp_path, suffix):
    c = _camera()
    path = write_camera(tmp_path / f"cam{suffix}", c)
    c2 = read_camera(path)
    for a in ("K", "dist", "rvec", "tvec"):
        np.testing.assert_allclose(getattr(c2, a), getattr(c, a), rtol=1e-12)
    assert c2.image_size == c.image_size


def test_rig_file_round_trip_and_projection_files(tmp_path):
    rig = Rig((_camera().with_name("a"), _camera(dist=()).with_name("b")))
    r2 = read_rig(write_rig(tmp_path / "rig.yml", rig))
    assert r2.names == ["a", "b"]
    np.testing.assert_allclose(r2["b"].P, rig["b"].P, rtol=1e-12)
    Ps = np.stack([c.P for c in rig])
    np.save(tmp_path / "P.npy", Ps)
    got = read_projection_matrices(tmp_path / "P.npy")
    np.testing.assert_allclose(np.stack(got), Ps)


def test_bad_files_are_rejected(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("this is not <xml")
    with pytest.raises(InvalidInputError, match="bad.xml"):
        read_camera(bad)
    with pytest.raises(DataNotFoundError):
        read_camera(tmp_path / "missing.xml")
    with pytest.raises(InvalidInputError, match="is a folder"):
        read_camera(tmp_path)
    only_k = write_camera(tmp_path / "k.xml", _camera())
    text = only_k.read_text()
    start = text.index("<Rotation")
    end = text.index("</Translation>") + len("</Translation>")
    (tmp_path / "k2.xml").write_text(text[:start] + text[end:])
    with pytest.raises(InvalidInputError, match="no Rotation"):
        read_camera(tmp_path / "k2.xml")
    assert read_camera(tmp_path / "k2.xml", require_pose=False).tvec.tolist() == [0, 0, 0]


def test_uu_4cam_files(shared_data):
    root = shared_data / "multiview" / "uu_4cam"
    raw = (root / "cam1" / "intrinsics.xml").read_text()
    assert not raw.lstrip().startswith("<?xml"), "data premise: the header line is missing"
    with pytest.raises((cv2.error, SystemError)):  # OpenCV parses it as YAML and fails
        cv2.FileStorage(str(root / "cam1" / "intrinsics.xml"), cv2.FILE_STORAGE_READ)
    rig = read_rig(root)
    assert rig.names == ["cam1", "cam2", "cam3", "cam4"]
    for i, cam in enumerate(rig, start=1):
        K, dist, size = read_intrinsics(root / f"cam{i}" / "intrinsics.xml")
        assert K.shape == (3, 3) and dist.shape == (5,) and size is None
        # The two files of the same camera disagree: fx by over 10 % (a student's two runs).
        rel = abs(K[0, 0] - cam.K[0, 0]) / cam.K[0, 0]
        print(f"cam{i}: fx intrinsics.xml {K[0, 0]:.1f} vs config.xml {cam.K[0, 0]:.1f} ({rel:.0%})")
        assert not np.allclose(K, cam.K, rtol=0.01)
    # World frame: the board on the floor (z = 0), cameras above it at negative z.
    assert all(c.center[2] < -1000 for c in rig)
    Ps = read_projection_matrices(shared_data / "multiview" / "oxford_dino" / "dino_Ps.mat")
    assert len(Ps) == 36 and all(P.shape == (3, 4) for P in Ps)
