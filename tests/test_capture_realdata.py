"""Real multi-camera data: uu_4cam (4 calibrated cameras, a seated person, a floor board) and
oxford_dino (36 projection matrices of a turntable)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import ndimage as ndi

from nssjax.capture import (
    BackgroundModel,
    Camera,
    Carver,
    CarveSettings,
    Chessboard,
    Rig,
    VoxelGrid,
    calibrate_extrinsics,
    carve_reference,
    read_board_file,
    read_frames,
    read_projection_matrices,
    read_rig,
)
from nssjax.errors import CalibrationError

UU_SIZE = (644, 486)
UU_BOUNDS = ((-1000.0, -1500.0, -2200.0), (1500.0, 1500.0, 200.0))  # mm, z = 0 floor, -z up
BG_FRAMES = range(0, 130, 5)  # background.avi says 134 frames, 132 decode
BOARD_FRAMES = range(0, 128, 32)  # the board lies still: 4 frames of checkerboard.avi


def _components(occ):
    lab, n = ndi.label(occ, np.ones((3, 3, 3)))
    sizes = np.bincount(lab.ravel())[1:]
    return lab, sizes


def _dominant(occ):
    lab, sizes = _components(occ)
    return lab == 1 + int(np.argmax(sizes)), sizes


@pytest.fixture(scope="module")
def uu(shared_data):
    root = shared_data / "multiview" / "uu_4cam"
    rig = read_rig(root, image_sizes=[UU_SIZE] * 4)
    masks = []
    for c in range(1, 5):
        bg = BackgroundModel.fit(read_frames(root / f"cam{c}" / "background.avi", BG_FRAMES))
        (frame,) = read_frames(root / f"cam{c}" / "video.avi", [200])
        masks.append(bg.mask(frame))
    grid = VoxelGrid.from_bounds(*UU_BOUNDS, 25.0)
    carver = Carver(rig, grid)
    return root, rig, masks, grid, carver, carver.carve(masks)


def test_uu_frame_200_one_person_sized_component(uu):
    _, _, _, grid, _, vol = uu
    blob, sizes = _dominant(vol.occupancy)
    idx = np.argwhere(blob)
    extent = (idx.max(0) - idx.min(0) + 1) * grid.voxel_size
    print(f"frame 200 at 25 mm: {vol.n_occupied} voxels, {len(sizes)} components, dominant "
          f"{blob.sum()} voxels, extent {extent.tolist()} mm")
    assert blob.sum() / vol.n_occupied > 0.9
    np.testing.assert_allclose(extent, (800.0, 1200.0, 2000.0), rtol=0.15)


def test_uu_jax_carve_equals_reference(uu):
    _, rig, masks, _, _, _ = uu
    grid = VoxelGrid.from_bounds(*UU_BOUNDS, 50.0)  # the reference is slow: 50 mm
    for settings in (CarveSettings(), CarveSettings(k=3)):
        jax_occ = Carver(rig, grid, settings).carve(masks).occupancy
        assert jax_occ.sum() > 1000
        assert np.array_equal(jax_occ, carve_reference(rig, grid, masks, settings))


@pytest.fixture(scope="module")
def uu_extrinsics(uu):
    root, rig, masks, grid, _, _ = uu
    cols, rows, square = read_board_file(root / "checkerboard.xml")
    board = Chessboard(cols, rows, square)
    frames = [read_frames(root / f"cam{c}" / "checkerboard.avi", BOARD_FRAMES) for c in range(1, 5)]
    # config.xml's intrinsics, poses to be re-estimated (start from none)
    intr = Rig(tuple(c.with_pose(np.zeros(3), np.zeros(3)) for c in rig))
    return board, calibrate_extrinsics(intr, frames, board, require_all=False)


def test_uu_extrinsics_from_the_floor_board(uu, uu_extrinsics):
    _, rig, _, _, _, _ = uu
    board, res = uu_extrinsics
    for name, pose in res.poses.items():
        old = rig[name]
        dc = np.linalg.norm(pose.camera.center - old.center)
        print(f"{name}: board in {pose.n_used}/{pose.n_tried} frames, RMS {pose.rms_px:.3f} px, "
              f"centre moved {dc:.0f} mm from config.xml")
        assert pose.rms_px <= 1.0
        # Orientation agrees with config.xml; the position does not (see the next test).
        dR = cv2.Rodrigues(pose.camera.R @ old.R.T)[0]
        assert np.degrees(np.linalg.norm(dR)) < 5.0
    for name, msg in res.failures.items():
        print(f"{name}: {msg}")
        assert f"{len(BOARD_FRAMES)} frames tried" in msg
    assert {"cam2", "cam3"} <= set(res.poses)
    assert set(res.poses) | set(res.failures) == {"cam1", "cam2", "cam3", "cam4"}
    with pytest.raises(CalibrationError, match=f"{len(BOARD_FRAMES)} frames tried"):
        calibrate_extrinsics(
            Rig((rig["cam1"],)), [read_frames(uu[0] / "cam1" / "checkerboard.avi", BOARD_FRAMES)], board
        )


@pytest.mark.xfail(
    strict=True,
    reason=(
        "uu_4cam's config.xml extrinsics are not in the metric frame of checkerboard.xml's "
        "115 mm board: with config.xml's own K the floor board is reproduced at 0.18 (cam2) and "
        "0.24 px (cam3) by poses 1.0 and 1.25 m closer to it than config.xml's, whose own "
        "reprojection of the same corners is ~9 px RMS off. The two agree only up to a "
        "similarity of scale ~0.76 (127 mm, 3.7 deg residual), so the re-estimated cam2/cam3 "
        "beside config.xml's cam1/cam4 carve a different blob (IoU ~0.4; ~0.75 after "
        "registering config.xml by that similarity)"
    ),
)
def test_uu_carve_with_reestimated_extrinsics(uu, uu_extrinsics):
    _, rig, masks, grid, _, vol = uu
    _, res = uu_extrinsics
    new = Rig(tuple(res.poses[c.name].camera if c.name in res.poses else c for c in rig))
    vol2 = Carver(new, grid).carve(masks)
    a, _ = _dominant(vol.occupancy)
    b, _ = _dominant(vol2.occupancy)
    iou = np.sum(a & b) / np.sum(a | b)
    print(f"re-estimated {sorted(res.poses)}: dominant component IoU with config.xml carve {iou:.3f}")
    assert iou >= 0.8


def _dino_silhouette(img):
    d = np.abs(img[..., ::-1].astype(np.float64) / 255.0 - (0.0, 0.0, 0.75)).sum(-1)
    fg = (d > 1.1).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    fg = (lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
    return ndi.binary_fill_holes(fg > 0)


@pytest.fixture(scope="module")
def dino(shared_data):
    root = shared_data / "multiview" / "oxford_dino"
    Ps = read_projection_matrices(root / "dino_Ps.mat")
    imgs = [cv2.imread(str(root / "images" / f"viff.{i:03d}.png")) for i in range(36)]
    h, w = imgs[0].shape[:2]
    rig = Rig(tuple(Camera.from_projection(P, (w, h), name=f"v{i:03d}") for i, P in enumerate(Ps)))
    sils = [_dino_silhouette(im) for im in imgs]
    # The README's box (x -0.03..0.05, y -0.05..0.04, z -0.73..-0.53) is "rough": the tail
    # reaches y = -0.083. A box with a margin around the carved object:
    lo, hi = np.array([-0.05, -0.10, -0.75]), np.array([0.06, 0.05, -0.51])
    vs = (hi - lo) / 128
    grid = VoxelGrid((128, 128, 128), vs, lo + vs / 2)
    # The recipe's silhouettes lose dark, shadowed parts of the body in a few views; with
    # k = 34 of 36 one or two such views no longer carve those parts away from all.
    vol = Carver(rig, grid, CarveSettings(k=34, min_views=36), batch=1).carve(sils)
    return rig, sils, vol


def test_oxford_dino_one_component(dino):
    _, _, vol = dino
    _, sizes = _components(vol.occupancy)
    frac = sizes.max() / sizes.sum()
    print(f"dino 128^3: {vol.n_occupied} voxels, largest component {frac:.4f}")
    o = vol.occupancy
    assert not (o[0].any() or o[-1].any() or o[:, 0].any() or o[:, -1].any() or o[..., 0].any()
                or o[..., -1].any()), "the object must lie inside the grid"
    assert frac >= 0.95


def test_oxford_dino_reprojection_covers_silhouettes(dino):
    rig, sils, vol = dino
    h, w = sils[0].shape
    # Reprojection: 27 points in the inner half of every surface voxel (a voxel's footprint
    # is ~2.5 px, so they land ~1 px apart), the gaps closed and the outline filled.
    surface = vol.occupancy & ~ndi.binary_erosion(vol.occupancy)
    centres = vol.origin + np.argwhere(surface) * vol.voxel_size
    o = (-0.25, 0.0, 0.25)
    offsets = np.array([[x, y, z] for x in o for y in o for z in o])
    pts = (centres[:, None] + offsets[None] * vol.voxel_size).reshape(-1, 3)
    ious = []
    for cam, sil in zip(rig, sils, strict=True):
        uv = np.floor(cam.project(pts) + 0.5).astype(int)
        m = np.zeros((h, w), np.uint8)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        m[uv[ok, 1], uv[ok, 0]] = 1
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        m = ndi.binary_fill_holes(m > 0)
        ious.append(np.sum(m & sil) / np.sum(m | sil))
    print(f"dino reprojection IoU min {min(ious):.3f} median {np.median(ious):.3f}")
    assert min(ious) >= 0.9
