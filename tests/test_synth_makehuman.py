"""The MakeHuman body: loading, LBS, retargeting, mesh voxelization and its ground truth."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from nssjax.errors import DataNotFoundError
from nssjax.kinematics.rotations import rotvec_to_matrix
from nssjax.synth import JOINTS, PARTS, Grid, SynthSequence, grid_for_bounds, waving
from nssjax.synth.bvh_body import bvh_motion
from nssjax.synth.makehuman import (
    ENV_VAR,
    load_makehuman,
    makehuman_frame,
    makehuman_motion_frames,
    mesh_volume_mm3,
    pose_makehuman,
    skin,
    voxelize_mesh,
)
from nssjax.synth.skeleton import ARTIFACT_LABEL, JOINT_PARENTS

# links whose direction the retargeting reproduces; the clavicles (neck -> shoulder) and hip
# joints (pelvis -> hip) move rigidly with the chest and pelvis
AIMED_LINKS = [
    (JOINT_PARENTS[j], j) for j in JOINTS if JOINT_PARENTS[j] is not None and not j.endswith(("_shoulder", "_hip"))
]


@pytest.fixture(scope="module")
def body(shared_data):
    return load_makehuman(shared_data / "bodymodel" / "makehuman")


@pytest.fixture(scope="module")
def targets(shared_data):
    """A frame of a real walk (131_01, 3dsMax names) and a procedural waving frame."""
    walk = bvh_motion(shared_data / "bvh" / "131_01.bvh", fps=10).joints
    return {"bvh_131_01": walk[len(walk) // 2], "waving": waving().joints[25]}


def _box(lo, hi):
    """A closed, outward-oriented box as 12 triangles."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[(hi if (i >> d) & 1 else lo)[d] for d in range(3)] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tri = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return v, np.array(tri)


def _angle_deg(u, v):
    c = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def test_missing_folder_raises(tmp_path, monkeypatch):
    with pytest.raises(DataNotFoundError, match="base.obj"):
        load_makehuman(tmp_path)
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "nowhere"))
    with pytest.raises(DataNotFoundError, match=ENV_VAR):
        load_makehuman()


def test_voxelize_box_is_exact():
    # box faces between lattice planes; the split diagonals of its faces run exactly through
    # lattice columns, where the edge rule must count each crossing once
    v, tri = _box((-2.5, -2.5, -1.5), (2.5, 2.5, 3.5))
    assert mesh_volume_mm3(v, tri) == pytest.approx(5 * 5 * 5)
    grid = Grid((-4.0, -4.0, -4.0), (9, 9, 9), (1.0, 1.0, 1.0))
    occ = voxelize_mesh(v, tri, grid)
    c = np.stack(np.meshgrid(*[np.arange(-4.0, 5.0)] * 3, indexing="ij"), axis=-1)
    expected = np.all((c > [-2.5, -2.5, -1.5]) & (c < [2.5, 2.5, 3.5]), axis=-1)
    np.testing.assert_array_equal(occ, expected)
    # two overlapping boxes: the union (winding number 2 where they overlap)
    v2, tri2 = _box((0.5, 0.5, 0.5), (3.5, 3.5, 3.5))
    occ2 = voxelize_mesh(np.concatenate([v, v2]), np.concatenate([tri, tri2 + len(v)]), grid)
    expected2 = expected | np.all((c > 0.5) & (c < 3.5), axis=-1)
    np.testing.assert_array_equal(occ2, expected2)


def test_rest_body(body):
    V = body.vertices
    assert V.shape == (13380, 3) and body.triangles.shape == (2 * 13378, 3)
    assert 1600 < body.stature_mm < 1720  # MakeHuman's default, about 1.67 m
    assert V[:, 2].min() == 0.0
    J = dict(zip(JOINTS, body.joints, strict=True))
    assert J["head_top"][2] > J["neck"][2] > J["pelvis"][2] > J["l_knee"][2] > J["l_ankle"][2]
    assert J["l_shoulder"][0] > 100 and J["r_shoulder"][0] < -100  # X to the body's left
    assert J["l_toe"][1] < J["l_ankle"][1] - 100  # faces -Y
    # closed: every edge shared by exactly two triangles
    e = np.sort(body.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts == 2)
    assert 45e6 < body.volume_mm3() < 70e6  # 45 to 70 litres
    np.testing.assert_allclose(body.weights.sum(axis=1), 1.0, atol=1e-12)
    assert set(np.unique(body.part_labels)) == set(range(len(PARTS))) - {ARTIFACT_LABEL}
    with pytest.raises(ValueError):
        body.vertices[0, 0] = 1.0


def test_env_var_and_stature_rescale(shared_data, body, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(shared_data / "bodymodel" / "makehuman"))
    tall = load_makehuman(stature_mm=1800.0)
    assert tall.stature_mm == pytest.approx(1800.0)
    k = 1800.0 / body.stature_mm
    np.testing.assert_allclose(tall.joints, body.joints * k, atol=1e-9)
    assert tall.volume_mm3() == pytest.approx(body.volume_mm3() * k**3)


def test_identity_pose_reproduces_rest(body):
    B = body.n_bones
    np.testing.assert_allclose(skin(body, np.broadcast_to(np.eye(3), (B, 3, 3)), np.zeros((B, 3))), body.vertices,
                               rtol=0, atol=1e-9)  # fmt: skip
    # retargeting onto the body's own rest joints is the identity too
    posed = pose_makehuman(body, body.joints, root_scale=1.0)
    np.testing.assert_allclose(posed.vertices, body.vertices, rtol=0, atol=1e-6)
    np.testing.assert_allclose(posed.joints, body.joints, rtol=0, atol=1e-6)


def test_rigid_target_moves_body_rigidly(body):
    R = rotvec_to_matrix(np.array([0.2, -0.3, 1.1]))
    t = np.array([300.0, -150.0, 40.0])
    posed = pose_makehuman(body, body.joints @ R.T + t, root_scale=1.0)
    np.testing.assert_allclose(posed.vertices, body.vertices @ R.T + t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(posed.joints, body.joints @ R.T + t, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["bvh_131_01", "waving"])
def test_retarget_directions_and_lengths(body, targets, name):
    T = targets[name]
    posed = pose_makehuman(body, T)
    ix = JOINTS.index
    for a, b in AIMED_LINKS:
        err = _angle_deg(posed.joints[ix(b)] - posed.joints[ix(a)], T[ix(b)] - T[ix(a)])
        assert err < 1.0, f"{a}->{b}: {err:.3f} deg"
    # the rig stays connected: each bone's head is where its parent carries it
    R, t = posed.rotations, posed.translations
    for c, p in enumerate(body.bone_parents):
        if p >= 0:
            h = body.bone_heads[c]
            np.testing.assert_allclose(R[c] @ h + t[c], R[p] @ h + t[p], atol=1e-9)
    # links that turn about their parent joint keep the body's length; pelvis -> chest and
    # neck -> head bend at joints off the link (spine-4, the skull base) and change a little
    for j, p in JOINT_PARENTS.items():
        if p is not None:
            rest = np.linalg.norm(body.joints[ix(j)] - body.joints[ix(p)])
            now = np.linalg.norm(posed.joints[ix(j)] - posed.joints[ix(p)])
            assert now == pytest.approx(rest, rel=0.01 if j in ("chest", "head") else 1e-9), (p, j)
    # the posed joints are the posed rig's: a vertex bound to one bone moves with it
    foot = body.bone("LeftFoot")
    rigid = np.flatnonzero(body.weights[:, foot] == 1.0)
    expected = body.vertices[rigid] @ posed.rotations[foot].T + posed.translations[foot]
    np.testing.assert_allclose(posed.vertices[rigid], expected, atol=1e-9)


def test_rest_voxel_volume_matches_mesh_volume(body):
    V = body.vertices
    for vs, tol in ((8.0, 0.01), (20.0, 0.03), (25.0, 0.05), (50.0, 0.08)):
        grid = grid_for_bounds(np.stack([V.min(axis=0), V.max(axis=0)]), vs)
        occ = voxelize_mesh(V, body.triangles, grid)
        assert occ.sum() * vs**3 == pytest.approx(body.volume_mm3(), rel=tol), vs


@pytest.mark.parametrize("name", ["bvh_131_01", "waving"])
def test_frame_ground_truth_at_25mm(body, targets, name):
    t0 = time.perf_counter()
    frame = makehuman_frame(body, targets[name], 25.0)
    elapsed = time.perf_counter() - t0
    assert elapsed < 2.0
    occ = frame.volume.occupancy
    # labels partition the occupied voxels into body parts
    np.testing.assert_array_equal(frame.labels >= 0, occ)
    assert frame.labels.max() < ARTIFACT_LABEL
    # one connected body of plausible size
    _, n = ndimage.label(occ, structure=np.ones((3, 3, 3)))
    assert n == 1
    assert occ.sum() * 25.0**3 == pytest.approx(body.volume_mm3(), rel=0.1)
    # ground-truth joints inside or on the body: within one voxel of an occupied voxel centre
    centres = frame.volume.origin + np.argwhere(occ) * frame.volume.voxel_size
    d, _ = cKDTree(centres).query(frame.joints)
    assert d.max() <= 25.0, JOINTS[int(np.argmax(d))]
    assert set(frame.limb_separable) == {"head", "l_arm", "r_arm", "l_leg", "r_leg"}
    assert frame.capsules.n == 17 and np.all(frame.capsules.radius > 10.0)


def test_motion_frames_share_one_grid(body):
    seq = makehuman_motion_frames(body, waving(n_frames=20), 50.0, frames=[0, 9, 19])
    assert isinstance(seq, SynthSequence) and len(seq) == 3
    assert seq.joints.shape == (3, len(JOINTS), 3)
    shapes = {f.volume.shape for f in seq.frames}
    origins = {tuple(f.volume.origin) for f in seq.frames}
    assert len(shapes) == 1 and len(origins) == 1
    assert seq.separable.shape == (3,)
    # the motion stands on the floor: its lowest skin point is lifted to z = 0, joints with it
    poses = [pose_makehuman(body, J) for J in waving(n_frames=20).joints[[0, 9, 19]]]
    lowest = min(p.vertices[:, 2].min() for p in poses)
    expected = np.stack([p.joints for p in poses]) - [0.0, 0.0, lowest]
    np.testing.assert_allclose(seq.joints, expected, rtol=0, atol=1e-6)
    assert seq.frames[0].volume.origin[2] <= 0.0


@pytest.mark.parametrize("name", ["bvh_131_01", "waving"])
def test_bent_elbows_and_knees_turn_about_the_body_hinge(body, targets, name):
    T = targets[name]
    posed = pose_makehuman(body, T)
    ix = JOINTS.index
    checked = 0
    for upper, lower, (a, b, c) in (
        ("LeftArm", "LeftForeArm", ("l_shoulder", "l_elbow", "l_wrist")),
        ("RightArm", "RightForeArm", ("r_shoulder", "r_elbow", "r_wrist")),
        ("LeftUpLeg", "LeftLeg", ("l_hip", "l_knee", "l_ankle")),
        ("RightUpLeg", "RightLeg", ("r_hip", "r_knee", "r_ankle")),
    ):
        if _angle_deg(T[ix(b)] - T[ix(a)], T[ix(c)] - T[ix(b)]) < 30.0:
            continue  # below the bend where the twist follows the bend plane fully
        J = body.joints
        hinge = np.cross(J[ix(b)] - J[ix(a)], J[ix(c)] - J[ix(b)])
        local = posed.rotations[body.bone(upper)].T @ posed.rotations[body.bone(lower)]
        axis = np.array([local[2, 1] - local[1, 2], local[0, 2] - local[2, 0], local[1, 0] - local[0, 1]])
        assert abs(np.dot(axis, hinge)) / (np.linalg.norm(axis) * np.linalg.norm(hinge)) > 0.9999, upper
        checked += 1
    assert checked >= 1
