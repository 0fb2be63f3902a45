"""nssjax.viz.overlay: a skeleton projected onto two cameras' frames (image folders), with the
mask outline, written as a PNG contact sheet and an MP4 per camera."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from nssjax.capture import Camera, Rig
from nssjax.errors import InvalidInputError
from nssjax.io.volumes import CaptureRecord
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.sequence import Fill
from nssjax.viz.overlay import draw_overlays

W, H, T = 160, 120, 5
# a standing body, Z up, mm: arm1 and leg1 on +x
POSE = {
    "pelvis": (0, 0, 1000), "chest": (0, 0, 1500), "head": (0, 0, 1750),
    "arm1_root": (200, 0, 1450), "arm1_bend": (450, 0, 1450), "arm1_wrist": (600, 0, 1450), "arm1_tip": (700, 0, 1450),
    "arm2_root": (-200, 0, 1450), "arm2_bend": (-450, 0, 1450), "arm2_wrist": (-600, 0, 1450),
    "arm2_tip": (-700, 0, 1450), "leg1_root": (100, 0, 950), "leg1_bend": (100, 0, 500), "leg1_tip": (100, 0, 80),
    "leg2_root": (-100, 0, 950), "leg2_bend": (-100, 0, 500), "leg2_tip": (-100, 0, 80),
}  # fmt: skip


@dataclass
class FakeMotion:
    """What draw_overlays reads of a Motion."""

    joints: np.ndarray
    fps: float
    arm1_side: str | None
    fill: tuple
    joint_names: tuple = JOINT_NAMES

    @property
    def n_frames(self):
        return len(self.joints)

    @property
    def measured(self):
        return np.array([f is Fill.MEASURED for f in self.fill])


def _rig():
    K = np.array([[200.0, 0, W / 2], [0, 200.0, H / 2], [0, 0, 1]])
    front = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # at y = -4000 looking along +y
    side = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])  # at x = -4000 looking along +x
    t = (0.0, 1000.0, 4000.0)
    return Rig((Camera(K, (), front, t, (W, H), "front"), Camera(K, (), side, t, (W, H), "side")))


@pytest.fixture
def scene(tmp_path):
    rig = _rig()
    joints = np.array([POSE[n] for n in JOINT_NAMES], float)[None].repeat(T, 0)
    joints[:, :, 0] += np.arange(T)[:, None] * 20.0  # walks along +x
    videos, masks = [], []
    for cam in rig:
        v, m = tmp_path / f"{cam.name}_frames", tmp_path / f"{cam.name}_masks"
        v.mkdir()
        m.mkdir()
        for t in range(T + 2):  # two more frames than recorded: the record picks frames 1..5
            cv2.imwrite(str(v / f"frame{t}.png"), np.full((H, W, 3), 60, np.uint8))
            mask = np.zeros((H, W), np.uint8)
            mask[10:110, 20:140] = 255
            cv2.imwrite(str(m / f"frame{t}.png"), mask)
        videos.append(str(v))
        masks.append(str(m))
    fill = (Fill.MEASURED, Fill.MEASURED, Fill.INTERPOLATED, Fill.FITTED, Fill.MEASURED)
    motion = FakeMotion(joints, 10.0, "left", fill)
    rec = CaptureRecord(rig, tuple(videos), np.arange(1, T + 1), tuple(masks))
    return rig, motion, rec, tmp_path / "overlay"


def test_overlays_written_per_camera(scene):
    rig, motion, rec, out = scene
    files = draw_overlays(motion, rec, out, max_sheet_frames=4)
    assert [f.name for f in files] == ["front_overlay.png", "front_overlay.mp4", "side_overlay.png", "side_overlay.mp4"]
    sheet = cv2.imread(str(out / "front_overlay.png"))
    assert sheet.shape == (2 * H, 2 * W, 3)  # 4 frames of 160 x 120 in a 2 x 2 sheet
    cap = cv2.VideoCapture(str(out / "side_overlay.mp4"))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == T
    cap.release()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_overlay_draws_projected_bones_sides_and_mask(scene):
    rig, motion, rec, out = scene
    draw_overlays(motion, rec, out, max_sheet_frames=1)  # the sheet is frame 0's overlay
    img = cv2.imread(str(out / "front_overlay.png")).astype(int)
    cam = rig["front"]
    J = motion.joints[0]

    def at(a, b):
        uv = cam.project(np.array([(J[JOINT_NAMES.index(a)] + J[JOINT_NAMES.index(b)]) / 2]))[0]
        return img[int(round(uv[1])), int(round(uv[0]))]

    blue, red, white = (255, 140, 0), (40, 40, 255), (255, 255, 255)
    assert np.abs(at("arm1_root", "arm1_bend") - blue).max() < 60  # arm1 is the left arm: blue
    assert np.abs(at("leg2_root", "leg2_bend") - red).max() < 60  # leg2 the right leg: red
    assert np.abs(at("pelvis", "chest") - white).max() < 60
    assert np.abs(img[10, 80] - (60, 220, 60)).max() < 60  # the mask's outline, green
    assert np.abs(img[100, 30] - 60).max() == 0  # the rest of the frame untouched


def test_overlay_refuses_a_motion_of_another_length(scene):
    rig, motion, rec, out = scene
    short = CaptureRecord(rig, rec.videos, [1, 2, 3], rec.masks)
    with pytest.raises(InvalidInputError, match="5 frames but the capture record 3"):
        draw_overlays(motion, short, out)
    late = CaptureRecord(rig, rec.videos, np.arange(4, 4 + T), None)
    with pytest.raises(InvalidInputError, match="frame 7 was asked for"):
        draw_overlays(motion, late, out)
