"""Synthetic bodies and their ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from scipy import ndimage

import nssjax
import nssjax.synth as S
from nssjax.synth.bvh_body import bvh_motion, map_bvh_joints
from nssjax.synth.skeleton import JOINTS, LIMBS, PARTS


@given(
    st.floats(20, 200), st.floats(5, 60),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
)  # fmt: skip
@example(45.0, 28.765801724716436, [0.0, 0.0, 1.0])  # axis on the grid: -3.1% at radius / 8
def test_capsule_voxel_count_matches_analytic_volume(length, radius, direction):
    d = np.asarray(direction) / np.linalg.norm(direction)
    caps = S.Capsules(np.zeros((1, 3)), d[None] * length, [radius], [0], ("part",))
    # 12 voxels a radius: a capsule whose axis lies on the grid counts lattice points of a disc,
    # whose error (Gauss's circle problem) reached 3.1% at 8 voxels a radius
    voxel = radius / 12.0
    vol, labels = S.voxelize_capsules(caps, voxel)
    measured = vol.n_occupied * voxel**3
    assert measured == pytest.approx(caps.volume_mm3()[0], rel=0.03)
    assert np.array_equal(labels >= 0, vol.occupancy)


def test_body_volume_is_stable_across_voxel_sizes():
    J = S.standing().joints[0]
    mm3 = {}
    counts = {}
    for vs in (50.0, 25.0, 20.0, 10.0):
        frame = S.synthesize_frame(J, vs)
        counts[vs] = frame.volume.n_occupied
        mm3[vs] = counts[vs] * vs**3
    # the occupied volume converges (to the union of capsules); coarse grids miss thin limbs
    assert mm3[25.0] == pytest.approx(mm3[10.0], rel=0.05)
    assert mm3[20.0] == pytest.approx(mm3[10.0], rel=0.04)
    assert mm3[50.0] == pytest.approx(mm3[10.0], rel=0.25)
    # counts grow like 1 / voxel^3
    assert counts[25.0] / counts[50.0] == pytest.approx(8.0, rel=0.25)
    # a 1.75 m body of about 60-80 litres
    assert 0.055e9 < mm3[10.0] < 0.085e9


def test_height_scales_the_body():
    def frame(prop):
        return S.synthesize_frame(S.standing(prop=prop).joints[0], 20.0, prop=prop)

    small = frame(S.Proportions(height_mm=1500))
    tall = frame(S.Proportions(height_mm=1900))
    ratio = tall.volume.n_occupied / small.volume.n_occupied
    assert ratio == pytest.approx((1900 / 1500) ** 3, rel=0.1)
    extent = lambda f: np.ptp(f.volume.points()[:, 2])  # noqa: E731
    assert extent(tall) / extent(small) == pytest.approx(1900 / 1500, rel=0.05)
    thick = frame(S.Proportions(thickness=1.3))
    assert thick.volume.n_occupied > 1.4 * frame(S.Proportions()).volume.n_occupied


@pytest.mark.parametrize("motion", sorted(S.PROCEDURAL_MOTIONS))
def test_motions_and_ground_truth(motion):
    m = S.PROCEDURAL_MOTIONS[motion]()
    assert m.fps == 10.0
    assert m.n_frames >= (1 if motion == "standing" else 50)
    seq = S.synthesize(m, 50.0, frames=range(0, m.n_frames, 7))
    shapes = {f.volume.shape for f in seq.frames}
    assert len(shapes) == 1  # one grid for the sequence
    for f in seq.frames:
        # labels partition the occupied voxels
        assert np.array_equal(f.labels >= 0, f.volume.occupancy)
        present = set(np.unique(f.labels[f.labels >= 0]).tolist())
        assert present == set(range(len(PARTS) - 1))  # every part but 'artifact'
        # joints lie inside or on the body
        sd = f.capsules.signed_distance(f.joints).min(axis=1)
        assert np.all(sd <= 1e-6), dict(zip(JOINTS, sd, strict=True))
        # ... and in the voxels, within one voxel of an occupied voxel
        dist = ndimage.distance_transform_edt(~f.volume.occupancy) * 50.0
        idx = np.clip(f.volume.world_to_index(f.joints), 0, np.asarray(f.volume.shape) - 1)
        assert np.all(dist[idx[:, 0], idx[:, 1], idx[:, 2]] <= 50.0 * np.sqrt(3) + 1e-9)
        # the body is one connected piece
        _, n = ndimage.label(f.volume.occupancy, np.ones((3, 3, 3)))
        assert n == 1
    # the paper's exaggerated motions keep limbs apart
    assert seq.separable.all()


def test_bone_lengths_are_constant_in_procedural_motions():
    m = S.walking()
    pairs = [("l_hip", "l_knee"), ("l_shoulder", "l_elbow"), ("r_knee", "r_ankle"), ("neck", "head")]
    for a, b in pairs:
        L = np.linalg.norm(m.joints[:, JOINTS.index(a)] - m.joints[:, JOINTS.index(b)], axis=1)
        np.testing.assert_allclose(L, L[0], rtol=1e-12)
    # walking moves forward (-Y) at about 0.9 m/s
    speed = -(m.joints[-1, 0, 1] - m.joints[0, 0, 1]) / ((m.n_frames - 1) / m.fps)
    assert speed == pytest.approx(900.0, rel=1e-6)


def test_separability_follows_arm_abduction():
    """Arms pressed to the torso are not separable, arms held apart are (25 mm, 26-neighbours)."""
    fused = S.synthesize_frame(S.standing(arm_abduction_deg=0.0).joints[0], 25.0)
    assert not fused.limb_separable["l_arm"] and not fused.limb_separable["r_arm"]
    assert not fused.separable
    apart = S.synthesize_frame(S.standing(arm_abduction_deg=20.0).joints[0], 25.0)
    assert apart.separable and all(apart.limb_separable.values())
    # touching legs: feet crossed
    J = S.standing().joints[0].copy()
    for j in ("l_knee", "l_ankle", "l_toe"):
        J[JOINTS.index(j), 0] = J[JOINTS.index(j.replace("l_", "r_")), 0] + 10.0
    crossed = S.synthesize_frame(J, 25.0)
    assert not crossed.limb_separable["l_leg"] and not crossed.limb_separable["r_leg"]
    assert crossed.limb_separable["head"]


def test_artifact_model_perturbs_and_labels():
    clean = S.synthesize_frame(S.standing().joints[0], 25.0)
    noisy = S.synthesize_frame(S.standing().joints[0], 25.0, artifacts=S.ArtifactModel(), rng=np.random.default_rng(3))
    art = noisy.labels == PARTS.index("artifact")
    assert art.sum() > 0.02 * clean.volume.n_occupied
    assert np.array_equal(noisy.labels >= 0, noisy.volume.occupancy)
    removed = clean.volume.occupancy & ~noisy.volume.occupancy
    assert removed.sum() > 0
    # shadow voxels lie on the floor layers
    zs = np.nonzero(art)[2]
    z0 = np.nonzero(clean.volume.occupancy.any(axis=(0, 1)))[0][0]
    assert np.sum(zs == z0) > 0
    none = S.synthesize_frame(
        S.standing().joints[0], 25.0,
        artifacts=S.ArtifactModel(dropout=0, ghost=0, ghost_blobs=0, shadow_layers=0),
    )  # fmt: skip
    assert np.array_equal(none.volume.occupancy, clean.volume.occupancy)
    with pytest.raises(nssjax.InvalidInputError, match="probability"):
        S.ArtifactModel(dropout=1.5)


def test_bad_inputs():
    with pytest.raises(nssjax.InvalidInputError):
        S.synthesize_frame(np.zeros((5, 3)), 25.0)
    with pytest.raises(nssjax.InvalidInputError, match="voxel_size"):
        S.synthesize_frame(S.standing().joints[0], -1.0)
    with pytest.raises(nssjax.InvalidInputError, match="n_frames"):
        S.waving(n_frames=0)


def test_demo_volume():
    v = S.demo_volume(50.0)
    assert isinstance(v, nssjax.Volume)
    assert 500 < v.n_occupied < 900  # DESIGN.md's synthetic human: 678 voxels at 50 mm


BVH_FILES = ["131_01.bvh", "fair1_wave_hello.bvh", "fair1_jumping.bvh", "fair1_zombie.bvh", "10_01.bvh"]


@pytest.mark.parametrize("name", BVH_FILES)
def test_bvh_driven_bodies(shared_data, name):
    m = bvh_motion(shared_data / "bvh" / name, fps=10.0)
    assert m.fps == 10.0
    assert np.all(np.isfinite(m.joints))
    # resampled by picking frames: the clip's duration is kept
    src = nssjax.io.bvh.read_bvh(shared_data / "bvh" / name)
    assert m.n_frames == int(np.floor((src.n_frames - 1) / src.fps * 10.0 + 1e-9)) + 1
    # Z up: the head is above the pelvis, the pelvis above the ankles, on most frames
    ix = JOINTS.index
    assert np.mean(m.joints[:, ix("head"), 2] > m.joints[:, ix("pelvis"), 2]) > 0.9
    assert np.mean(m.joints[:, ix("pelvis"), 2] > m.joints[:, ix("l_ankle"), 2]) > 0.9
    # bone lengths are the clip's own: constant over the clip
    for a, b in [("l_hip", "l_knee"), ("r_elbow", "r_wrist")]:
        L = np.linalg.norm(m.joints[:, ix(a)] - m.joints[:, ix(b)], axis=1)
        assert np.ptp(L) < 1e-6 * L.mean()
    seq = S.synthesize(m, 50.0, frames=range(0, m.n_frames, 20))
    for f in seq.frames:
        assert np.array_equal(f.labels >= 0, f.volume.occupancy)
        assert np.all(f.capsules.signed_distance(f.joints).min(axis=1) <= 1e-6)


def test_bvh_joint_maps_and_unmappable(shared_data):
    seen = {}
    for name in BVH_FILES:
        bvh = nssjax.io.bvh.read_bvh(shared_data / "bvh" / name)
        mapping = map_bvh_joints(bvh)
        seen[name] = {c: bvh.joints[i].name for c, (i, _) in mapping.items()}
    assert seen["fair1_wave_hello.bvh"]["l_shoulder"] == "LeftArm"
    assert seen["131_01.bvh"]["l_shoulder"] == "LeftShoulder"
    assert seen["10_01.bvh"]["l_shoulder"] == "lShldr"
    # joints map by structure: a name of no known convention still maps
    text = (shared_data / "bvh" / "131_01.bvh").read_text().replace("LeftKnee", "Knee_L")
    renamed = nssjax.io.bvh.parse_bvh(text)
    assert renamed.joints[map_bvh_joints(renamed)["l_knee"][0]].name == "Knee_L"
    chain = nssjax.io.bvh.bvh_from_rotations(
        ["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 0, 500], [0, 0, 500.0]]), np.zeros((2, 3)),
        np.broadcast_to(np.eye(3), (2, 3, 3, 3)), 0.1, end_sites={"c": (0, 0, 300)},
    )  # fmt: skip
    with pytest.raises(nssjax.InvalidInputError, match="pelvis branch"):
        bvh_motion(chain)


def test_limbs_cover_all_body_parts_but_torso():
    limb_parts = {p for limb in LIMBS for p in limb.parts}
    assert limb_parts | {"torso", "artifact"} == set(PARTS)
