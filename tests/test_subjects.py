"""Several subjects in one capture (issue 26): synth.scenes, sequence.subjects, run_sequence(subjects=...),
``nssjax run --subjects``. Scenes at 50 mm and a few frames; ground truth from the scene's own voxel owners
and joints."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

import nssjax
import nssjax.synth as S
from nssjax.errors import EmptyVolumeError, InvalidInputError
from nssjax.evaluation import TARGET_JOINTS, score_motion
from nssjax.evaluation.subjects import score_subject_motions, score_tracking
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.sequence.subjects import Subjects, TrackConfig, body_cores, split_joined, track_subjects
from nssjax.synth.scenes import SHARED, excursion, synthesize_scene

VOX = 50.0
COLS = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]


def _mpjpe(joints, gt) -> float:
    return float(np.nanmean(score_motion(np.asarray(joints), gt).joint_error_mm[:, COLS]))


def test_scene_ground_truth():
    T = 6
    a, b = S.waving(n_frames=T), S.jumping_jacks(n_frames=T)
    sc = synthesize_scene([a, b], [np.zeros(3), [2000.0, 0, 0]], VOX)
    alone, _ = S.voxelize_capsules(S.body_capsules(a.joints[0]), VOX)
    assert sc.n_subjects == 2 and sc.n_frames == T
    assert sc.voxels[0, 0] == alone.n_occupied  # the same body, on a lattice-aligned grid
    assert not sc.touching.any() and sc.present.all()
    np.testing.assert_allclose(sc.joints[1], b.joints + [2000.0, 0, 0])
    own = sc.subject_owners(0)
    assert len(own) == sc.volumes[0].n_occupied and set(np.unique(own)) == {0, 1}
    with pytest.raises(InvalidInputError, match="one offset per motion"):
        synthesize_scene([a, b], [np.zeros(3)], VOX)
    with pytest.raises(InvalidInputError, match="offsets\\[1\\]"):
        synthesize_scene([a, b], [np.zeros(3), np.zeros((T + 1, 3))], VOX)
    with pytest.raises(InvalidInputError, match="does not fit"):
        excursion(5, 0, 1, n_ramp=3, n_hold=1)


def test_split_joined_two_boxes_by_geodesic_distance():
    # two 5x5x5 blocks joined by a 1-voxel bridge of 6 voxels along x; each subject predicted on its block
    occ = np.zeros((16, 5, 5), dtype=bool)
    occ[0:5] = True
    occ[11:16] = True
    occ[5:11, 2, 2] = True
    v = nssjax.Volume(occ, VOX)
    idx, pts = v.indices(), v.points()
    left, right = pts[idx[:, 0] < 5], pts[idx[:, 0] >= 11]
    lab = split_joined(idx, pts, [left, right], v.voxel_size)
    # analytic: a bridge voxel goes to the block it is nearer to along the bridge (the middle is x = 7.5)
    np.testing.assert_array_equal(lab[idx[:, 0] <= 7], 0)
    np.testing.assert_array_equal(lab[idx[:, 0] >= 8], 1)


def test_track_three_bodies_apart():
    T = 6
    ms = [S.waving(n_frames=T), S.walking(n_frames=T), S.jumping_jacks(n_frames=T)]
    sc = synthesize_scene(ms, [np.zeros(3), [2200.0, 1000, 0], [-2200.0, 0, 0]], VOX)
    assert not sc.touching.any()
    tr = track_subjects(sc.volumes)
    score = score_tracking(tr, sc)
    assert tr.n_subjects == 3 and tr.present.all() and not tr.joined.any()
    assert score.identity_switches == 0 and score.merges == 0
    np.testing.assert_array_equal(score.split_accuracy, 1.0)
    assert sorted(score.owner_of) == [0, 1, 2]


@pytest.mark.parametrize("start", [1500.0, 1600.0])  # 1600: B's old voxels hold under half of it as they join
def test_track_touching_bodies_split_and_flagged(start):
    T = 10
    off = excursion(T, [start, 0, 0], [650.0, 0, 0], n_ramp=3, n_hold=2)
    sc = synthesize_scene([S.waving(n_frames=T), S.jumping_jacks(n_frames=T)], [np.zeros(3), off], VOX)
    assert 2 <= sc.touching.sum() < T - 2  # the scene: apart, touching for a few frames, apart
    tr = track_subjects(sc.volumes)
    score = score_tracking(tr, sc)
    assert tr.n_subjects == 2
    np.testing.assert_array_equal(tr.joined[0], sc.touching)
    np.testing.assert_array_equal(tr.joined[1], sc.touching)
    assert score.identity_switches == 0 and score.merges == 0
    assert np.nanmin(score.split_accuracy[sc.touching]) >= 0.95  # voxels inside both bodies are not scored
    assert np.all(score.split_accuracy[~sc.touching] == 1.0)


def test_bodies_joined_at_the_start_are_told_apart_by_tracking_back():
    """Two bodies touching in the first frames and apart later: from the first frame on they are one
    subject until they part (a merge); tracked from the last frame back they are two from the start,
    and the joined frames are split and flagged."""
    T = 10
    w = np.clip((np.arange(T) - 1) / 3.0, 0.0, 1.0)  # 650 mm for two frames, then to 1600 mm in three
    off = np.stack([650.0 + w * 950.0, np.zeros(T), np.zeros(T)], axis=1)
    sc = synthesize_scene([S.waving(n_frames=T), S.jumping_jacks(n_frames=T)], [np.zeros(3), off], VOX)
    assert sc.touching[0] and not sc.touching[-3:].any()
    no_cores = TrackConfig(core_apart_mm=0.0)  # the torso cores (next test) would split frame 0 already
    forward = track_subjects(sc.volumes, TrackConfig(both_ways=False, core_apart_mm=0.0))
    assert score_tracking(forward, sc).merges > 0
    tr = track_subjects(sc.volumes, no_cores)
    score = score_tracking(tr, sc)
    assert tr.n_subjects == 2 and score.identity_switches == 0 and score.merges == 0
    assert tr.events[0].startswith("tracked from the last frame back")
    for s in range(2):
        np.testing.assert_array_equal(tr.joined[s], sc.touching)
    assert np.nanmin(score.split_accuracy[sc.touching]) >= 0.9
    assert list(np.flatnonzero(tr.present.any(axis=1))) == [0, 1]
    assert [int(np.flatnonzero(tr.present[s])[0]) for s in range(2)] == [0, 0]  # numbered by first frame
    # subjects apart all along: tracking back changes nothing
    apart = synthesize_scene([S.waving(n_frames=T), S.jumping_jacks(n_frames=T)], [np.zeros(3), [2000.0, 0, 0]], VOX)
    both, one = track_subjects(apart.volumes), track_subjects(apart.volumes, TrackConfig(both_ways=False))
    assert all(np.array_equal(a, b) for a, b in zip(both.assignment, one.assignment, strict=True))


def test_bodies_joined_in_every_frame_are_split_at_their_torsos():
    """Two bodies 650 mm apart whose arms touch in every frame: one volume from the first frame to the
    last, which no tracking direction has seen apart. Eroded 50 mm deep it keeps one core per torso,
    0.65 m apart; the volume is split between them and both subjects are tracked. A single body keeps
    one core (its chest and hips lie one above the other), so it is never split."""
    T = 6
    a, b = S.waving(n_frames=T), S.jumping_jacks(n_frames=T)
    sc = synthesize_scene([a, b], [np.zeros(3), [650.0, 0, 0]], VOX)
    assert sc.touching.all()
    merged = track_subjects(sc.volumes, TrackConfig(core_apart_mm=0.0))
    assert merged.n_subjects == 1
    tr = track_subjects(sc.volumes)
    score = score_tracking(tr, sc)
    assert tr.n_subjects == 2 and score.identity_switches == 0 and score.merges == 0
    assert tr.joined.all() and any("side by side" in e for e in tr.events)
    assert np.nanmin(score.split_accuracy) >= 0.9
    for motion in (S.waving, S.walking, S.jumping_jacks):
        for f in S.synthesize(motion(n_frames=4), VOX).frames:
            v = f.volume
            assert body_cores(v.indices(), v.points(), v.voxel_size, 50.0, 300.0) == []


def test_track_subject_leaving_and_coming_back():
    T = 16
    box = np.array([[-700.0, -700, 0], [2500, 700, 2100]])
    off = excursion(T, [1800.0, 0, 0], [1800.0, 1900, 0], n_ramp=6, n_hold=2)  # at 3.2 m/s
    sc = synthesize_scene([S.waving(n_frames=T), S.jumping_jacks(n_frames=T)], [np.zeros(3), off], VOX, box=box)
    assert not sc.present[1].all() and sc.present[1, 0] and sc.present[1, -1]  # it leaves the box and returns
    tr = track_subjects(sc.volumes)
    score = score_tracking(tr, sc)
    assert tr.n_subjects == 2  # no new identity on its return
    big = sc.voxels[1] * VOX**3 >= TrackConfig().min_body_mm3
    np.testing.assert_array_equal(tr.present[score.owner_of[1]], big)
    assert tr.returns[score.owner_of[1]] == 1 and score.identity_switches == 0
    assert any("back after" in e for e in tr.events)


def test_pieces_below_a_body_are_left_out_and_errors():
    occ = np.zeros((30, 10, 10), dtype=bool)
    occ[0:6, 0:6, 0:6] = True  # 216 voxels of 50 mm = 0.027 m^3: a body
    occ[20:24, 0:4, 0:4] = True  # 64 voxels = 0.008 m^3: too small
    vols = [nssjax.Volume(occ, VOX)] * 3
    tr = track_subjects(vols)
    assert tr.n_subjects == 1 and list(tr.small_voxels) == [64, 64, 64]
    assert tr.volume(vols, 0, 1).n_occupied == 216
    back = pickle.loads(pickle.dumps(tr))  # results come back from process pools
    np.testing.assert_array_equal(back.assignment[2], tr.assignment[2])
    assert not back.assignment[2].flags.writeable
    with pytest.raises(EmptyVolumeError, match="min_body_mm3"):
        nssjax.run_sequence([nssjax.Volume(occ[18:], VOX)] * 2, fps=10.0, subjects="all")
    for bad in (0, -1, True, "two", 1.5):
        with pytest.raises(InvalidInputError, match="subjects"):
            nssjax.run_sequence(vols, fps=10.0, subjects=bad)
    with pytest.raises(InvalidInputError, match="gate_mm"):
        TrackConfig(gate_mm=0)
    with pytest.raises(InvalidInputError, match="join_overlap"):
        TrackConfig(join_overlap=1.5)
    with pytest.raises(InvalidInputError, match="list of nssjax.Volume"):
        track_subjects(vols[0])


@pytest.fixture(scope="module")
def apart():
    T = 8
    a, b = S.waving(n_frames=T), S.walking(n_frames=T)
    sc = synthesize_scene([a, b], [np.zeros(3), [2000.0, 500, 0]], VOX)
    return a, b, sc


def test_two_bodies_apart_each_as_good_as_alone(apart):
    a, b, sc = apart
    res = nssjax.run_sequence(sc.volumes, fps=sc.fps, subjects=2)
    assert isinstance(res, Subjects) and len(res) == 2
    assert all(len(f) == sc.n_frames for f in res.frames) and not any(j.any() for j in res.joined)
    scores = score_subject_motions(res, sc)
    for s, m in enumerate((a, b)):
        i, score = scores[s]
        assert i >= 0 and score is not None
        alone = S.synthesize(m, VOX)
        single = _mpjpe(nssjax.run_sequence(alone.volumes, fps=sc.fps).joints, alone.joints)
        both = float(np.nanmean(score.joint_error_mm[:, COLS]))
        # the same voxels, moved by a multiple of the voxel: the same motion within float32 noise
        assert both == pytest.approx(single, abs=1.0), (s, both, single)


def test_cli_subjects_writes_one_bvh_per_subject(apart, tmp_path):
    from nssjax.cli import main
    from nssjax.io import save_sequence
    from nssjax.io.bvh import read_bvh

    _, _, sc = apart
    src = tmp_path / "two.npz"
    save_sequence(src, list(sc.volumes[:5]), fps=sc.fps)
    out = tmp_path / "out" / "motion.bvh"
    out.parent.mkdir()
    assert main(["run", str(src), "-o", str(out), "--subjects", "2", "--quiet"]) == 0
    files = sorted(p.name for p in out.parent.glob("*.bvh"))
    assert files == ["motion_s0.bvh", "motion_s1.bvh"]
    for f in files:
        assert read_bvh(out.parent / f).n_frames == 5
    report = json.loads((out.parent / "report.json").read_text())
    assert report["status"] == "ok" and [s["n_frames"] for s in report["subjects"]] == [5, 5]
    assert len(report["outputs"]) == 2
    assert main(["run", str(src), "-o", str(out), "--subjects", "0"]) == 2  # a usage error


def test_shared_voxels_marked():
    T = 3
    a = S.standing(n_frames=T)
    sc = synthesize_scene([a, a], [np.zeros(3), [100.0, 0, 0]], VOX)  # two bodies nearly in one place
    assert (sc.owners == SHARED).any() and sc.touching.all()


def test_auto_bounds_cover_two_people():
    from nssjax.capture.bounds import auto_bounds

    rig = S.three_sided_rig(4, bounds=((-2500.0, -2000, 0), (2500, 2000, 2300)))
    people = [(S.waving(n_frames=1), [-1000.0, 0, 0]), (S.jumping_jacks(n_frames=1), [1000.0, 300, 0])]
    masks = []
    for cam in rig:
        m = np.zeros((cam.height, cam.width), dtype=bool)
        for motion, off in people:
            m |= S.render_capsules(cam, S.body_capsules(motion.joints[0] + off, motion.proportions))
        masks.append(m)
    lo, hi = auto_bounds(rig, masks)
    for motion, off in people:  # every joint of both people inside the bounds (the largest blob alone: one)
        J = motion.joints[0] + off
        assert np.all(J >= lo) and np.all(J <= hi), (lo, hi, J.min(axis=0), J.max(axis=0))


def _carved_pair(T: int = 3):
    """Two bodies diagonally 1.2 m apart carved from a three-sided rig of four cameras, on the grid of
    the scene voxelized directly (the truth)."""
    from nssjax.capture import Carver
    from nssjax.capture.carving import VoxelGrid

    a, b = S.walking(n_frames=T), S.waving(n_frames=T)
    pelvis = S.JOINTS.index("pelvis")
    off = a.joints[:, pelvis, :2].mean(axis=0) - b.joints[:, pelvis, :2].mean(axis=0) + [840.0, 840.0]
    off = np.r_[np.round(off / VOX) * VOX, 0.0]
    caps = [[S.body_capsules(j) for j in a.joints], [S.body_capsules(j + off) for j in b.joints]]
    bb = np.stack([c.bounds() for row in caps for c in row])
    lo = np.r_[bb[:, 0, :2].min(axis=0) - 500.0, 0.0]
    hi = np.r_[bb[:, 1, :2].max(axis=0) + 500.0, bb[:, 1, 2].max() + 300.0]
    sc = synthesize_scene([a, b], [np.zeros(3), off], VOX, box=np.stack([lo, hi]))
    size = np.maximum([4000.0, 4000.0, 2500.0], hi - lo)
    box_lo = np.r_[(lo + hi)[:2] / 2 - size[:2] / 2, 0.0]
    rig = S.three_sided_rig(4, bounds=(box_lo, box_lo + size))
    masks = [np.stack([S.render_capsules(cam, caps[0][t]) | S.render_capsules(cam, caps[1][t]) for t in range(T)])
             for cam in rig]  # fmt: skip
    v0 = sc.volumes[0]
    return sc, rig, Carver(rig, VoxelGrid(v0.shape, v0.voxel_size, v0.origin)).carve(masks)


def test_ghost_pieces_of_the_hull_between_two_bodies_are_left_out():
    """Two bodies diagonally 1.2 m apart seen by four cameras: their silhouette cones also cross where
    neither body is, and the hull holds a body-sized ghost piece there. Without the cameras it is taken
    for a third subject; with them no camera sees it apart from the two bodies, it is removed, and every
    voxel removed is more than a voxel from both bodies (truth: the bodies voxelized directly)."""
    from scipy import ndimage

    sc, rig, carved = _carved_pair()
    plain = track_subjects(carved)
    assert plain.n_subjects == 3 and not plain.ghost_voxels.any()  # the ghost is taken for a body
    assert track_subjects(carved, TrackConfig(ghost_threshold=0.0), cameras=rig).n_subjects == 3
    tested = track_subjects(carved, cameras=rig)
    assert tested.n_subjects == 2 and tested.ghost_voxels.sum() > 100
    assert any("ghost" in e for e in tested.events)
    for t, vol in enumerate(carved):
        far = ndimage.distance_transform_edt(np.asarray(sc.owners[t]) == -1) > np.sqrt(3)  # > 1 voxel from both
        idx = vol.indices()
        removed = (tested.assignment[t] == -1) & (plain.assignment[t] >= 0)
        assert np.count_nonzero(removed) == tested.ghost_voxels[t]
        assert far[idx[removed, 0], idx[removed, 1], idx[removed, 2]].all()
        # each subject holds one body's voxels
        own = np.asarray(sc.owners[t])[idx[:, 0], idx[:, 1], idx[:, 2]]
        for s in range(tested.n_subjects):
            bodies = set(own[(tested.assignment[t] == s) & (own >= 0)].tolist())
            assert len(bodies) <= 1


def test_the_ghost_limb_test_of_a_subject_counts_the_other_subjects_voxels():
    """A subject's ghost-limb test with the other subjects' voxels beside it (HullBeside): the rest of
    the hull can only cover more of each limb's views, so every limb's exclusivity is at most what it
    is against the subject alone, and with nothing beside it the test is the plain one."""
    from nssjax.frames_batched import _per_frame
    from nssjax.pipeline import HullBeside

    sc, rig, carved = _carved_pair(T=2)
    tr = track_subjects(carved, cameras=rig)
    lower = 0
    for t in range(2):
        for s in range(tr.n_subjects):
            vol = tr.volume(carved, s, t)
            plain = nssjax.run(vol, cameras=rig, throw=False)
            beside = nssjax.run(vol, cameras=HullBeside(rig, tr.beside(carved, s, t)), throw=False)
            alone = nssjax.run(vol, cameras=HullBeside(rig, np.zeros((0, 3))), throw=False)
            assert plain.ghosts is not None and beside.ghosts is not None
            assert np.all(beside.ghosts.exclusivity <= plain.ghosts.exclusivity + 1e-12)
            np.testing.assert_array_equal(alone.ghosts.exclusivity, plain.ghosts.exclusivity)
            assert alone.ghosts.removed == plain.ghosts.removed
            lower += int(np.sum(beside.ghosts.exclusivity < plain.ghosts.exclusivity - 0.05))
    assert lower > 0  # the other body does cover some of the limbs' views
    with pytest.raises(InvalidInputError, match="one a frame"):
        _per_frame([HullBeside(rig, np.zeros((0, 3)))] * 2, 3)
    with pytest.raises(InvalidInputError, match="finite"):
        HullBeside(rig, np.full((1, 3), np.nan))


def test_a_scene_of_two_makehuman_bodies(shared_data):
    """Two MakeHuman bodies on two motions, 2 m apart: each subject is the body that
    makehuman_motion_frames poses on its motion alone (the same joints, moved by the offset; its voxel
    count within 3% on the scene's own grid), and the tracker keeps the two apart."""
    from nssjax.synth.makehuman import load_makehuman, makehuman_motion_frames

    body = load_makehuman(shared_data / "bodymodel" / "makehuman")
    T = 3
    motions = [S.waving(n_frames=T), S.jumping_jacks(n_frames=T)]
    off = np.array([2000.0, 0.0, 0.0])
    sc = synthesize_scene(motions, [np.zeros(3), off], VOX, body=body)
    assert sc.n_subjects == 2 and sc.present.all() and not sc.touching.any()
    for s, m in enumerate(motions):
        alone = makehuman_motion_frames(body, m, VOX)
        np.testing.assert_allclose(sc.joints[s], np.stack([f.joints for f in alone.frames]) + s * off, atol=1e-6)
        counts = np.array([f.volume.n_occupied for f in alone.frames])
        assert np.all(np.abs(sc.voxels[s] - counts) <= 0.03 * counts)
    tr = track_subjects(sc.volumes)
    score = score_tracking(tr, sc)
    assert tr.n_subjects == 2 and score.identity_switches == 0 and score.merges == 0
    with pytest.raises(InvalidInputError, match="MakeHumanBody"):
        synthesize_scene(motions, [np.zeros(3), off], VOX, body="makehuman")
