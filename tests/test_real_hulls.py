"""Postures on the shared real recording's 4-camera visual hulls (pose2sim_balancing, its shared
masks, 25 mm, at least 3 of 4 views): frames the proportion rule used to refuse.

- frame 90: arms held out, the free leg near the standing one; the hull merges the thighs for
  ~200 mm, so the legs (550-560 mm) come out shorter than the torso (790): the pelvis is raised
  (``Posture.hips_seen`` False);
- frame 0: arms hanging against the body, the arms' curves (160-250 mm) shorter than the head:
  forearms only (``Posture.arms_seen`` False);
- frames 23 and 60: the curve of the hull cleaned by the ghost test still has 6 and 7 limbs (the
  new curve's limbs include ghost pieces the first curve's trunk held); keeping the five most
  exclusive (``Config.retry_ghosts``) gives the posture, without it there is none.

All must get a posture, upright, whose joints project inside every camera's person mask.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import nssjax

FRAMES = (0, 23, 60, 90)
PICKED = (23, 60)  # postures only from the five most exclusive limbs


@pytest.fixture(scope="module")
def hulls(shared_data):
    from nssjax.capture import Carver, CarveSettings, VoxelGrid, read_rig

    root = shared_data / "multiview" / "pose2sim_balancing"
    sizes = []
    for c in range(1, 5):
        cap = cv2.VideoCapture(str(root / "videos" / f"cam0{c}.mp4"))
        sizes.append((int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))))
        cap.release()
    rig = read_rig(root / "calibration" / "Calib_qualisys.toml").with_image_sizes(sizes)
    masks = [
        np.stack([cv2.imread(str(root / "masks_mediapipe_pose" / f"cam0{c}" / f"{f:04d}.png"), 0) > 0 for f in FRAMES])
        for c in range(1, 5)
    ]
    grid = VoxelGrid.from_bounds([-2200, -1200, -100], [200, 1200, 2400], 25.0)
    vols = Carver(rig, grid, CarveSettings(min_views=3)).carve(masks)
    res = {f: nssjax.run(v, cameras=rig) for f, v in zip(FRAMES, vols, strict=True)}
    plain = {f: nssjax.run(v, nssjax.Config(retry_ghosts=False), cameras=rig)
             for f, v in zip(FRAMES, vols, strict=True) if f in PICKED}  # fmt: skip
    return rig, masks, res, plain


def _upright(P) -> bool:
    z = {k: float(v[2]) for k, v in P.joints.items()}
    return z["head"] > z["chest"] > z["pelvis"] > max(z["leg1_tip"], z["leg2_tip"])


def test_merged_thighs_and_short_arms_get_postures(hulls):
    rig, masks, res, _ = hulls
    P90, P0 = res[90].posture, res[0].posture
    assert P90 is not None, res[90].posture_error
    assert P0 is not None, res[0].posture_error
    assert not P90.hips_seen and P90.arms_seen
    assert P0.hips_seen and not P0.arms_seen
    for f in FRAMES:
        P = res[f].posture
        assert P is not None, (f, res[f].posture_error)
        assert _upright(P), f
        # the raised pelvis: legs (hip to ankle) at least as long as the torso now
        torso = np.linalg.norm(P.chest - P.pelvis)
        legs = [np.linalg.norm(P.limb(k).bend - P.limb(k).root) + np.linalg.norm(P.limb(k).tip - P.limb(k).bend)
                for k in ("leg1", "leg2")]  # fmt: skip
        assert min(legs) >= torso, (f, torso, legs)
        joints = np.stack(list(P.joints.values()))
        for c, cam in enumerate(rig):
            grown = cv2.dilate(masks[c][FRAMES.index(f)].astype(np.uint8), np.ones((61, 61), np.uint8)) > 0
            uv = np.round(cam.project(joints)).astype(int)
            h, w = grown.shape
            inside = grown[uv[:, 1].clip(0, h - 1), uv[:, 0].clip(0, w - 1)]
            assert inside.mean() >= 0.9, (f, cam.name, inside.mean())


def test_a_curve_with_limbs_too_many_after_the_ghost_test_keeps_its_five_most_exclusive(hulls):
    _, _, res, plain = hulls
    for f in PICKED:
        assert plain[f].posture is None and plain[f].skeleton.n_limbs > 5, (f, plain[f].skeleton.n_limbs)
        assert res[f].skeleton.n_limbs == 5 and len(res[f].skeleton.branching) == 2
        assert any("Config.retry_ghosts" in w for w in res[f].warnings), res[f].warnings
        assert res[f].volume.n_occupied < plain[f].volume.n_occupied  # the removed limbs' voxels left the volume
