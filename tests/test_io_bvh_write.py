"""BVH writing: round trips through nssjax's reader and bvhio (an independent one), real clips, bad paths."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import nssjax
from nssjax.io.bvh import (
    BVH,
    BVHJoint,
    bvh_forward_kinematics,
    bvh_from_rotations,
    format_bvh,
    read_bvh,
    write_bvh,
)
from nssjax.kinematics.rotations import EULER_ORDERS, euler_to_matrix

# a small branching skeleton in mm, deliberately not in depth-first order (l_knee after r_hip)
NAMES = ["pelvis", "chest", "l_hip", "r_hip", "l_knee", "head", "l_shoulder", "l_elbow", "r_knee"]
PARENTS = np.array([-1, 0, 0, 0, 2, 1, 1, 6, 3])
OFFSETS = np.array(
    [
        [0, 0, 0],
        [0, 0, 300],
        [90, 0, -40],
        [-90, 0, -40],
        [0, 0, -420],
        [0, 0, 250],
        [180, 0, 200],
        [0, 0, -280],
        [0, 0, -420],
    ],
    dtype=np.float64,
)
END_SITES = {"head": (0, 0, 180), "l_knee": (0, 40, -400), "l_elbow": (0, 0, -250), "r_knee": (0, 40, -400)}


def _direct_fk(parents, offsets, root_positions, local, end_sites=None, names=None):
    """Global joint positions straight from the rotation matrices (no Euler angles involved)."""
    T, J = local.shape[:2]
    G, P = np.zeros_like(local), np.zeros((T, J, 3))
    for j in range(J):  # parents come before children in NAMES' order too
        p = parents[j]
        if p < 0:
            G[:, j], P[:, j] = local[:, j], root_positions
        else:
            G[:, j] = G[:, p] @ local[:, j]
            P[:, j] = P[:, p] + G[:, p] @ offsets[j]
    ends = {n: P[:, names.index(n)] + G[:, names.index(n)] @ np.asarray(v, float) for n, v in (end_sites or {}).items()}
    return P, ends


def _random_motion(T, seed, *, lock_frames=True):
    rng = np.random.default_rng(seed)
    local = Rotation.random(T * len(NAMES), rng=rng).as_matrix().reshape(T, len(NAMES), 3, 3)
    if lock_frames:  # gimbal lock in the first two frames, whatever the channel order
        for k, b in ((0, 90.0), (1, -90.0)):
            local[k] = euler_to_matrix(
                np.column_stack(
                    [rng.uniform(-180, 180, len(NAMES)), np.full(len(NAMES), b), rng.uniform(-180, 180, len(NAMES))]
                ),
                "ZXY",
            )
    root = rng.uniform(-1500, 1500, size=(T, 3))
    return root, local


def test_bvh_from_rotations_structure_and_fk():
    root, local = _random_motion(6, seed=0)
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 1 / 30, "ZXY", end_sites=END_SITES)
    # depth first: each joint's subtree is contiguous, as a BVH file stores it
    assert bvh.names == ["pelvis", "chest", "head", "l_shoulder", "l_elbow", "l_hip", "l_knee", "r_hip", "r_knee"]
    assert bvh.joints[0].channels == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert all(j.channels == ("Zrotation", "Xrotation", "Yrotation") for j in bvh.joints[1:])
    assert (
        bvh.joints[bvh.index("head")].end_site == (0.0, 0.0, 180.0) and bvh.joints[bvh.index("chest")].end_site is None
    )
    fk = bvh_forward_kinematics(bvh)
    P, ends = _direct_fk(PARENTS, OFFSETS, root, local, END_SITES, NAMES)
    for k, name in enumerate(NAMES):
        np.testing.assert_allclose(fk.positions[:, bvh.index(name)], P[:, k], atol=1e-9)
    for name, pos in ends.items():
        np.testing.assert_allclose(fk.end_sites[bvh.index(name)], pos, atol=1e-9)


@pytest.mark.parametrize("precision", [3, 6])
def test_write_read_round_trip_exact_to_precision(tmp_path, precision):
    root, local = _random_motion(20, seed=1)
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS + 0.123456789, root, local, 1 / 120, "YXZ", end_sites=END_SITES)
    out = write_bvh(tmp_path / "motion.bvh", bvh, precision=precision)
    back = read_bvh(out)
    assert back.names == bvh.names and back.parents.tolist() == bvh.parents.tolist()
    assert [j.channels for j in back.joints] == [j.channels for j in bvh.joints]
    assert back.frame_time == bvh.frame_time  # written as the shortest exact decimal
    half = 0.5 * 10.0**-precision + 1e-12
    np.testing.assert_allclose(back.motion, bvh.motion, rtol=0, atol=half)
    np.testing.assert_allclose(back.offsets, bvh.offsets, rtol=0, atol=half)
    for a, b in zip(back.joints, bvh.joints, strict=True):
        assert (a.end_site is None) == (b.end_site is None)
        if a.end_site is not None:
            np.testing.assert_allclose(a.end_site, b.end_site, atol=half)
    # writing what was read reproduces the file byte for byte
    assert format_bvh(back, precision=precision) == out.read_text()
    assert "-0.000" not in out.read_text()


def test_joints_out_of_depth_first_order_are_reordered_with_their_columns(tmp_path):
    joints = (
        BVHJoint(
            "root", -1, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
        ),
        BVHJoint("a", 0, (1.0, 0.0, 0.0), ("Xrotation", "Yrotation", "Zrotation")),
        BVHJoint("b", 0, (0.0, 1.0, 0.0), ("Yrotation",), (0.0, 2.0, 0.0)),
        BVHJoint("a1", 1, (1.0, 0.0, 0.0), ("Zrotation", "Xrotation", "Yrotation"), (1.0, 0.0, 0.0)),
    )
    motion = np.arange(3 * 13, dtype=np.float64).reshape(3, 13)
    bvh = BVH(joints, 0.05, motion)
    back = read_bvh(write_bvh(tmp_path / "x.bvh", bvh))
    assert back.names == ["root", "a", "a1", "b"]
    for name in bvh.names:
        np.testing.assert_array_equal(
            back.motion[:, back.channel_slices()[back.index(name)]], motion[:, bvh.channel_slices()[bvh.index(name)]]
        )
    fk_a, fk_b = bvh_forward_kinematics(bvh), bvh_forward_kinematics(back)
    for name in bvh.names:
        np.testing.assert_allclose(fk_b.positions[:, back.index(name)], fk_a.positions[:, bvh.index(name)], atol=1e-9)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_bvhio_reproduces_the_joint_positions(tmp_path, order):
    bvhio = pytest.importorskip("bvhio")
    T = 6
    root, local = _random_motion(T, seed=2 + EULER_ORDERS.index(order))
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 1 / 25, order, end_sites=END_SITES)
    path = write_bvh(tmp_path / f"{order}.bvh", bvh)
    ours = bvh_forward_kinematics(read_bvh(path)).positions
    direct, _ = _direct_fk(PARENTS, OFFSETS, root, local)
    hierarchy = bvhio.readAsHierarchy(str(path))
    layout = [j for j, _, _ in hierarchy.layout()]
    assert sorted(j.Name for j in layout) == sorted(NAMES)
    worst = 0.0
    for t in range(T):
        hierarchy.loadPose(t)
        theirs = np.array([np.array(j.PositionWorld, dtype=np.float64) for j in layout])
        mine = np.array([ours[t, bvh.index(j.Name)] for j in layout])
        exact = np.array([direct[t, NAMES.index(j.Name)] for j in layout])
        worst = max(worst, np.abs(theirs - mine).max(), np.abs(theirs - exact).max())
    assert worst < 0.1  # mm: 1e-4 m (bvhio computes in float32; measured <= 4.5e-4 mm)
    # nssjax's own reading of the file: only the 6 written decimals of the angles are lost (measured <= 8e-6 mm)
    np.testing.assert_allclose(ours[:, [bvh.index(n) for n in NAMES]], direct, rtol=0, atol=1e-4)


def test_euler_channels_are_unwrapped_over_frames():
    T = 73
    spin = Rotation.from_euler("Z", np.linspace(0, 720, T)[:, None], degrees=True).as_matrix()
    local = np.broadcast_to(np.eye(3), (T, len(NAMES), 3, 3)).copy()
    local[:, 0] = spin
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS, np.zeros((T, 3)), local, 0.1, "ZXY")
    z = bvh.motion[:, 3]
    np.testing.assert_allclose(z, np.linspace(0, 720, T), atol=1e-9)  # no 360 jumps in the file


@pytest.mark.parametrize("name", ["131_01.bvh", "fair1_wave_hello.bvh"])
def test_real_clips_read_write_read(shared_data, tmp_path, name):
    src = shared_data / "bvh" / name
    before = src.read_bytes()
    bvh = read_bvh(src)
    back = read_bvh(write_bvh(tmp_path / name, bvh))
    assert src.read_bytes() == before
    assert back.names == bvh.names and back.parents.tolist() == bvh.parents.tolist()
    assert [j.channels for j in back.joints] == [j.channels for j in bvh.joints]
    assert [j.end_site for j in back.joints] == [j.end_site for j in bvh.joints]
    np.testing.assert_allclose(back.motion, bvh.motion, rtol=0, atol=5e-7)
    a, b = bvh_forward_kinematics(bvh), bvh_forward_kinematics(back)
    scale = np.abs(a.positions).max()
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(b.rotations, a.rotations, rtol=0, atol=1e-7)
    # through rotation matrices and another channel order: the same motion
    G = a.rotations
    parents = bvh.parents
    local = np.where((parents < 0)[None, :, None, None], G, np.swapaxes(G[:, np.maximum(parents, 0)], -1, -2) @ G)
    ends = {j.name: j.end_site for j in bvh.joints if j.end_site is not None}
    again = bvh_from_rotations(bvh.names, parents, bvh.offsets, a.positions[:, 0], local, bvh.frame_time, "XZY", ends)
    c = bvh_forward_kinematics(read_bvh(write_bvh(tmp_path / f"xzy_{name}", again)))
    np.testing.assert_allclose(c.positions, a.positions, rtol=0, atol=1e-6 * scale)


def test_output_path_errors(tmp_path):
    root, local = _random_motion(3, seed=9)
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 0.1)
    with pytest.raises(nssjax.InvalidInputError, match="does not exist; create it first"):
        write_bvh(tmp_path / "missing" / "m.bvh", bvh)
    with pytest.raises(nssjax.InvalidInputError, match="is a folder"):
        write_bvh(tmp_path, bvh)
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(nssjax.InvalidInputError, match="cannot write"):
        write_bvh(tmp_path / "file.txt" / "m.bvh", bvh)
    with pytest.raises(nssjax.InvalidInputError, match="malformed output path"):
        write_bvh(str(tmp_path / "bad\0name.bvh"), bvh)
    with pytest.raises(nssjax.InvalidInputError, match="malformed output path"):
        write_bvh(None, bvh)  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # no temporary files left behind


def test_unwritable_folder(tmp_path):
    root, local = _random_motion(3, seed=9)
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 0.1)
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        target = ro / "m.bvh"
    elif os.path.isdir("/sys") and not os.path.exists("/sys/m.bvh"):
        target = "/sys/m.bvh"  # root may write into read-only folders, not into sysfs
    else:
        pytest.skip("running as root without /sys: no folder is unwritable")
    try:
        with pytest.raises(nssjax.InvalidInputError, match="not writable|Permission denied"):
            write_bvh(target, bvh)
    finally:
        if os.geteuid() != 0:
            (tmp_path / "ro").chmod(0o700)
    assert not os.path.exists(target)


def test_never_overwrites_the_input_and_failed_writes_keep_old_files(tmp_path):
    root, local = _random_motion(3, seed=10)
    path = write_bvh(tmp_path / "in.bvh", bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 0.1))
    text = path.read_text()
    bvh = read_bvh(path)
    with pytest.raises(nssjax.InvalidInputError, match="refusing to overwrite.*read from"):
        write_bvh(path, bvh)
    with pytest.raises(nssjax.InvalidInputError, match="refusing to overwrite"):
        write_bvh(tmp_path / "sub" / ".." / "in.bvh", bvh)
    os.symlink(path, tmp_path / "link.bvh")
    with pytest.raises(nssjax.InvalidInputError, match="refusing to overwrite"):
        write_bvh(tmp_path / "link.bvh", bvh)
    assert path.read_text() == text
    # a BVH that cannot be written leaves an existing file at the target as it was
    broken = BVH(bvh.joints, bvh.frame_time, np.where(np.arange(bvh.motion.shape[1]) == 4, np.nan, bvh.motion))
    out = write_bvh(tmp_path / "out.bvh", bvh)
    old = out.read_text()
    with pytest.raises(nssjax.InvalidInputError, match="NaN or infinite values in 3 frames"):
        write_bvh(out, broken)
    assert out.read_text() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bvh", "link.bvh", "out.bvh"]


def test_bad_bvh_and_arguments():
    root, local = _random_motion(3, seed=11)
    bvh = bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 0.1)
    with pytest.raises(nssjax.InvalidInputError, match="precision"):
        format_bvh(bvh, precision=-1)
    with pytest.raises(nssjax.InvalidInputError, match=r"shape \(frames, 30\)"):
        format_bvh(BVH(bvh.joints, 0.1, bvh.motion[:, :-1]))
    with pytest.raises(nssjax.InvalidInputError, match="frame_time"):
        format_bvh(BVH(bvh.joints, 0.0, bvh.motion))
    spaced = (BVHJoint("left hip", -1, (0.0, 0.0, 0.0), ("Zrotation",)),)
    with pytest.raises(nssjax.InvalidInputError, match="without spaces"):
        format_bvh(BVH(spaced, 0.1, np.zeros((1, 1))))
    with pytest.raises(nssjax.InvalidInputError, match="unique"):
        bvh_from_rotations(
            ["a", "a"], [-1, 0], np.zeros((2, 3)), np.zeros((1, 3)), np.tile(np.eye(3), (1, 2, 1, 1)), 0.1
        )
    with pytest.raises(nssjax.InvalidInputError, match="exactly one root"):
        bvh_from_rotations(NAMES, np.where(PARENTS == 1, -1, PARENTS), OFFSETS, root, local, 0.1)
    cyclic = PARENTS.copy()
    cyclic[[2, 4]] = [4, 2]
    with pytest.raises(nssjax.InvalidInputError, match="not connected to the root"):
        bvh_from_rotations(NAMES, cyclic, OFFSETS, root, local, 0.1)
    with pytest.raises(nssjax.InvalidInputError, match="not rotations"):
        bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, 2 * local, 0.1)
    with pytest.raises(nssjax.InvalidInputError, match="upper case"):
        bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 0.1, "zxy")
    with pytest.raises(nssjax.InvalidInputError, match="end_sites names joints that do not exist"):
        bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, 0.1, end_sites={"tail": (0, 0, 1)})
    with pytest.raises(nssjax.InvalidInputError, match=r"root_positions .*\(3, 3\)"):
        bvh_from_rotations(NAMES, PARENTS, OFFSETS, root[:2], local, 0.1)
    with pytest.raises(nssjax.InvalidInputError, match="frame_time"):
        bvh_from_rotations(NAMES, PARENTS, OFFSETS, root, local, -0.1)
