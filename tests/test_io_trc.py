"""TRC files: written from a motion's joints, read back with the csv module and with read_trc."""

from __future__ import annotations

import csv
from dataclasses import dataclass

import numpy as np
import pytest

from nssjax.errors import InvalidInputError
from nssjax.io.trc import MARKERS, read_trc, trc_markers, write_trc, write_trc_markers
from nssjax.kinematics.model import JOINT_NAMES

T = 7
FPS = 60.0


@dataclass
class FakeMotion:
    """What write_trc reads of a Motion: joints (T, J, 3) mm, fps and arm1_side."""

    joints: np.ndarray
    fps: float
    arm1_side: str | None


def _motion(side="left", seed=0):
    rng = np.random.default_rng(seed)
    joints = rng.uniform(-2000.0, 2000.0, (T, len(JOINT_NAMES), 3)) + rng.uniform(0, 1, (T, len(JOINT_NAMES), 3))
    return FakeMotion(joints, FPS, side)


def _rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.reader(f, delimiter="\t"))


def _joint(name):
    return JOINT_NAMES.index(name)


def test_trc_header_and_values_in_mm_read_back_by_csv(tmp_path):
    m = _motion("left")
    path = write_trc(tmp_path / "walk.trc", m, units="mm")
    rows = _rows(path)
    assert rows[0] == ["PathFileType", "4", "(X/Y/Z)", "walk.trc"]
    assert rows[1] == ["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
                       "OrigDataStartFrame", "OrigNumFrames"]  # fmt: skip
    assert rows[2] == ["60", "60", str(T), "14", "mm", "60", "1", str(T)]
    names = [n for n in rows[3][2:] if n]
    assert rows[3][:2] == ["Frame#", "Time"] and names == list(MARKERS)
    assert rows[3][2:5] == ["Head", "", ""]  # a name spans its three columns
    assert rows[4][:2] == ["", ""] and rows[4][2:8] == ["X1", "Y1", "Z1", "X2", "Y2", "Z2"]
    data = rows[5:]
    assert len(data) == T
    assert [int(r[0]) for r in data] == list(range(1, T + 1))
    np.testing.assert_allclose([float(r[1]) for r in data], np.arange(T) / FPS, atol=1e-12)
    vals = np.array([[float(v) for v in r[2:]] for r in data]).reshape(T, 14, 3)
    # arm1 is the left arm: L* markers are arm1/leg1, R* arm2/leg2
    expect = {"Head": "head", "Neck": "chest", "LShoulder": "arm1_root", "LElbow": "arm1_bend", "LWrist": "arm1_wrist",
              "LHip": "leg1_root", "LKnee": "leg1_bend", "LAnkle": "leg1_tip", "RShoulder": "arm2_root",
              "RElbow": "arm2_bend", "RWrist": "arm2_wrist", "RHip": "leg2_root", "RKnee": "leg2_bend",
              "RAnkle": "leg2_tip"}  # fmt: skip
    for k, name in enumerate(MARKERS):
        np.testing.assert_allclose(vals[:, k], m.joints[:, _joint(expect[name])], atol=1e-4, rtol=0)


@pytest.mark.parametrize("units, scale", [("m", 1e-3), ("cm", 0.1), ("mm", 1.0)])
def test_trc_units_and_read_trc(tmp_path, units, scale):
    m = _motion("right", seed=1)
    trc = read_trc(write_trc(tmp_path / "x.trc", m, units=units))
    assert trc.units == units and trc.rate == FPS and trc.names == MARKERS
    # arm1 is the right arm now
    np.testing.assert_allclose(trc.marker("RWrist") / scale, m.joints[:, _joint("arm1_wrist")], atol=1e-4, rtol=0)
    np.testing.assert_allclose(trc.marker("LKnee") / scale, m.joints[:, _joint("leg2_bend")], atol=1e-4, rtol=0)
    np.testing.assert_array_equal(trc.frames, np.arange(1, T + 1))


def test_trc_default_is_metres(tmp_path):
    m = _motion()
    trc = read_trc(write_trc(tmp_path / "x.trc", m))
    assert trc.units == "m"
    np.testing.assert_allclose(trc.marker("Head") * 1000.0, m.joints[:, _joint("head")], atol=1e-4, rtol=0)


def test_trc_up_y_is_pose2sims_zup2yup(tmp_path):
    m = _motion()
    trc = read_trc(write_trc(tmp_path / "y.trc", m, units="mm", up="y"))
    head = m.joints[:, _joint("head")]
    # file (X, Y, Z) = world (Y, Z, X): the world's up (Z) becomes the file's Y
    np.testing.assert_allclose(trc.marker("Head"), head[:, [1, 2, 0]], atol=1e-4, rtol=0)
    R = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])
    assert np.isclose(np.linalg.det(R), 1.0)  # a rotation: the file's frame stays right-handed


def test_trc_unknown_sides_warn_and_write_arm1_as_right(tmp_path):
    m = _motion(None)
    with pytest.warns(UserWarning, match="R and L may be swapped"):
        trc = read_trc(write_trc(tmp_path / "u.trc", m, units="mm"))
    np.testing.assert_allclose(trc.marker("RShoulder"), m.joints[:, _joint("arm1_root")], atol=1e-4, rtol=0)
    np.testing.assert_allclose(trc.marker("LAnkle"), m.joints[:, _joint("leg2_tip")], atol=1e-4, rtol=0)
    names, pos, warning = trc_markers(m)
    assert names == MARKERS and pos.shape == (T, 14, 3) and "arm1" in warning
    assert trc_markers(_motion("left"))[2] is None


def test_trc_missing_values_are_empty_fields(tmp_path):
    pos = np.arange(2 * 2 * 3, dtype=float).reshape(2, 2, 3)
    pos[1, 0] = np.nan
    path = write_trc_markers(tmp_path / "n.trc", ["A", "B"], pos, 10.0, units="mm")
    assert _rows(path)[6][2:5] == ["", "", ""]
    back = read_trc(path)
    assert np.isnan(back.positions[1, 0]).all()
    np.testing.assert_array_equal(back.positions[0], pos[0])


def test_trc_bad_options_write_nothing(tmp_path):
    m = _motion()
    with pytest.raises(InvalidInputError, match="units"):
        write_trc(tmp_path / "a.trc", m, units="inch")
    with pytest.raises(InvalidInputError, match="up axis"):
        write_trc(tmp_path / "a.trc", m, up="x")
    with pytest.raises(InvalidInputError, match="unique"):
        write_trc_markers(tmp_path / "a.trc", ["A", "A"], np.zeros((1, 2, 3)), 10.0)
    with pytest.raises(InvalidInputError, match="does not exist"):
        write_trc(tmp_path / "no" / "a.trc", m)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "bad.trc").write_text("hello\n")
    with pytest.raises(InvalidInputError, match="not a TRC file"):
        read_trc(tmp_path / "bad.trc")
