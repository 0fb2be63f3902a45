"""Intrinsic calibration from chessboard and ChArUco views rendered through a known camera
with lens distortion, and pose estimation with the board's half-turn ambiguity."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from nssjax.capture import Camera, CharucoBoard, Chessboard, calibrate_intrinsics, estimate_pose
from nssjax.capture.calibration import _texture_layout
from nssjax.errors import CalibrationError
from nssjax.synth.cameras import render_plane

TRUE = Camera(
    np.array([[600.0, 0, 322.0], [0, 590.0, 238.0], [0, 0, 1]]),
    np.array([-0.25, 0.08, 0.001, -0.0005, 0.0]),
    image_size=(640, 480),
)


def _views(board, n, seed=1):
    rng = np.random.default_rng(seed)
    tex, mmpp, org = _texture_layout(board, 40)
    size_mm = np.array(tex.shape[::-1]) * mmpp
    centre_board = np.array([size_mm[0] / 2 - org[0] * mmpp, size_mm[1] / 2 - org[1] * mmpp, 0.0])
    out = []
    for _ in range(n):
        rv = np.array([rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), rng.uniform(-0.3, 0.3)])
        ctr = np.array([rng.uniform(-120, 120), rng.uniform(-90, 90), rng.uniform(550, 800)])
        R = cv2.Rodrigues(rv)[0]
        tv = ctr - R @ centre_board
        out.append((render_plane(TRUE, tex, mmpp, org, rv, tv), rv, tv))
    return out


@pytest.mark.parametrize(
    "board", [Chessboard(9, 6, 30.0), CharucoBoard(9, 7, 30.0, 22.0)], ids=["chessboard", "charuco"]
)
def test_intrinsics_recovered_within_one_percent(board):
    views = _views(board, 12)
    res = calibrate_intrinsics([v[0] for v in views], board)
    K = res.camera.K
    print(f"{type(board).__name__}: {res}; fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} cy {K[1, 2]:.2f}")
    assert res.n_used == res.n_tried == 12
    assert res.rms_px < 0.5
    for est, true in [(K[0, 0], 600), (K[1, 1], 590), (K[0, 2], 322), (K[1, 2], 238)]:
        assert est == pytest.approx(true, rel=0.01)


def test_too_few_views_is_a_clear_error():
    board = Chessboard(9, 6, 30.0)
    blank = np.full((480, 640), 128, np.uint8)
    views = [v[0] for v in _views(board, 2)] + [blank] * 3
    with pytest.raises(CalibrationError, match="found in 2 of 5 images"):
        calibrate_intrinsics(views, board)


def test_pose_and_half_turn_ambiguity():
    board = Chessboard(8, 6, 30.0)  # 8 + 6 even: looks the same after a half turn
    assert board.half_turn_symmetric and not Chessboard(9, 6, 30.0).half_turn_symmetric
    img, rv, tv = _views(board, 1, seed=3)[0]
    truth = TRUE.with_pose(rv, tv)
    flipped_rv = cv2.Rodrigues(cv2.Rodrigues(rv)[0] @ cv2.Rodrigues(np.array([0, 0, np.pi]))[0])[0]
    wrong = TRUE.with_pose(flipped_rv.ravel(), tv)
    for prior in (truth, wrong):
        res = estimate_pose(TRUE, [img], board, prior=prior)
        angle = np.linalg.norm(cv2.Rodrigues(res.camera.R @ prior.R.T)[0])
        assert res.rms_px < 0.5
        assert np.degrees(angle) < 2.0
    res = estimate_pose(TRUE, [img], board, prior=truth)
    np.testing.assert_allclose(res.camera.center, truth.center, atol=2.0)
    with pytest.raises(CalibrationError, match="1 frames tried"):
        estimate_pose(TRUE, [np.full((480, 640), 128, np.uint8)], board)
