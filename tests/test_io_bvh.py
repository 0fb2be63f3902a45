"""BVH reading and forward kinematics, against bvhio (an independent reader) and SciPy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import nssjax
from nssjax.io.bvh import bvh_forward_kinematics, parse_bvh, read_bvh
from nssjax.kinematics.rotations import euler_to_matrix

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 90
"""


def test_small_file_structure_and_fk():
    bvh = parse_bvh(SMALL)
    assert bvh.names == ["Hips", "Chest"]
    assert bvh.parents.tolist() == [-1, 0]
    assert bvh.n_frames == 2 and bvh.fps == pytest.approx(10.0)
    fk = bvh_forward_kinematics(bvh)
    np.testing.assert_allclose(fk.positions[0], [[0, 0, 0], [0, 10, 0]], atol=1e-12)
    # frame 1: root at (1, 2, 3) turned 90 deg about Z: +Y offsets point along -X
    np.testing.assert_allclose(fk.positions[1, 1], [1 - 10, 2, 3], atol=1e-12)
    np.testing.assert_allclose(fk.end_sites[1][1], [1 - 15, 2, 3], atol=1e-12)


@given(st.sampled_from(["XYZ", "ZXY", "ZYX", "YXZ"]), st.lists(st.floats(-180, 180), min_size=3, max_size=3))
def test_euler_matches_scipy_intrinsic(order, angles):
    ours = euler_to_matrix(np.array(angles), order)
    ref = Rotation.from_euler(order.upper(), angles, degrees=True).as_matrix()  # upper case: intrinsic
    np.testing.assert_allclose(ours, ref, atol=1e-12)


@pytest.mark.parametrize("name", ["131_01.bvh", "fair1_wave_hello.bvh"])
def test_fk_matches_bvhio(shared_data, name):
    bvhio = pytest.importorskip("bvhio")
    path = shared_data / "bvh" / name
    bvh = read_bvh(path)
    frames = np.arange(0, bvh.n_frames, 50)
    fk = bvh_forward_kinematics(bvh, frames)
    root = bvhio.readAsHierarchy(str(path))
    layout = [j for j, _, _ in root.layout()]
    assert sorted(j.Name for j in layout) == sorted(bvh.names)
    scale = np.abs(fk.positions).max()
    for k, frame in enumerate(frames):
        root.loadPose(int(frame))
        ref = np.array([np.array(j.PositionWorld) for j in layout])
        ours = np.array([fk.positions[k, bvh.index(j.Name)] for j in layout])
        # bvhio computes in float32: compare relative to the clip's extent
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-5 * scale)


def _lines(text):
    return text.splitlines()


def _line_of(text, needle):
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


def test_truncated_file_reports_line():
    text = "\n".join(_lines(SMALL)[:-1])  # drop the last frame
    with pytest.raises(nssjax.BVHParseError, match="truncated") as err:
        parse_bvh(text)
    assert err.value.line == len(_lines(text))
    cut = "\n".join(_lines(SMALL)[:8])  # inside the hierarchy
    with pytest.raises(nssjax.BVHParseError, match="ends early") as err:
        parse_bvh(cut)
    assert err.value.line == 8


def test_wrong_channel_count_reports_line():
    text = SMALL.replace("1 2 3 90 0 0 0 0 90", "1 2 3 90 0 0 0 0")
    with pytest.raises(nssjax.BVHParseError, match="8 values.*9 channels") as err:
        parse_bvh(text)
    assert err.value.line == _line_of(text, "1 2 3 90 0 0 0 0")
    text = SMALL.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 4 Zrotation Xrotation Yrotation")
    with pytest.raises(nssjax.BVHParseError, match="unknown channel") as err:
        parse_bvh(text)


def test_a_joint_without_a_name_is_refused_where_it_is():
    """``JOINT`` or ``ROOT`` followed by the brace (the name left out; a line doubled): the brace
    was read as the joint's name, the file parsed, and only writing it back failed (the seed-5 fuzz
    campaign's finding: format_bvh refuses a joint named '{')."""
    from nssjax.io.bvh import format_bvh

    text = SMALL.replace("JOINT Chest\n  {", "JOINT\n  {\n  {")
    with pytest.raises(nssjax.BVHParseError, match="name of a joint under 'Hips' is missing") as err:
        parse_bvh(text)
    assert err.value.line == _line_of(text, "JOINT") + 1
    with pytest.raises(nssjax.BVHParseError, match="root's name is missing"):
        parse_bvh(SMALL.replace("ROOT Hips\n{", "ROOT\n{\n{"))
    again = parse_bvh(format_bvh(parse_bvh(SMALL)))  # a named joint still round-trips
    assert list(again.names) == ["Hips", "Chest"]


def test_non_numeric_value_reports_line():
    text = SMALL.replace("1 2 3 90", "1 2 abc 90")
    with pytest.raises(nssjax.BVHParseError, match="non-numeric value 'abc'") as err:
        parse_bvh(text, path="clip.bvh")
    assert err.value.line == _line_of(text, "abc")
    assert "clip.bvh:" in str(err.value) and f"line {err.value.line}" in str(err.value)
    text = SMALL.replace("OFFSET 0 10 0", "OFFSET 0 ten 0")
    with pytest.raises(nssjax.BVHParseError, match="must be a number") as err:
        parse_bvh(text)
    assert err.value.line == _line_of(text, "ten")


def test_extra_frames_and_missing_file(tmp_path):
    with pytest.raises(nssjax.BVHParseError, match="more frame data"):
        parse_bvh(SMALL + "0 0 0 0 0 0 0 0 0\n")
    with pytest.raises(nssjax.DataNotFoundError):
        read_bvh(tmp_path / "none.bvh")
    assert isinstance(nssjax.BVHParseError("x"), ValueError)
