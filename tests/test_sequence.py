"""The sequence pass (nssjax.run_sequence): labels, the normalized model, filled frames, filtering, BVH export."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nssjax
import nssjax.synth as S
from nssjax.errors import InvalidInputError, NssjaxError, TopologyNotFoundError
from nssjax.evaluation import BONES, score_motion
from nssjax.io.bvh import bvh_forward_kinematics as bvh_fk
from nssjax.io.bvh import read_bvh
from nssjax.kinematics.model import (
    JOINT_NAMES,
    KinematicModel,
    forward_kinematics,
    globals_from_locals,
    joint_positions,
    locals_from_globals,
)
from nssjax.kinematics.posture import posture
from nssjax.sequence import Fill, SequenceConfig
from nssjax.sequence.correspondence import track_labels
from nssjax.sequence.fill import fill_gaps, slerp
from nssjax.synth.skeleton import LIMBS, PARTS


def _gt_limb(res, frame, limb_index: int) -> str:
    """Ground-truth limb (e.g. ``l_arm``) most of a curve limb's voxels belong to."""
    idx = frame.volume.indices()[res.embedding.point_indices]
    lab = frame.labels[idx[:, 0], idx[:, 1], idx[:, 2]]
    sk = res.skeleton
    mine = lab[np.isin(sk.point_node, sk.limbs[limb_index].nodes)]
    counts = {L.name: int(np.isin(mine, [PARTS.index(p) for p in L.parts]).sum()) for L in LIMBS}
    return max(counts, key=counts.get)


@pytest.fixture(scope="module")
def walking():
    seq = S.synthesize(S.walking(), 25.0)
    return seq, nssjax.run_sequence([f.volume for f in seq.frames], fps=seq.fps)


def test_walking_labels_are_consistent_and_sided(walking):
    seq, motion = walking
    assert all(f is Fill.MEASURED for f in motion.fill)  # every walking frame is separable at 25 mm
    sides = set()
    for res, frame, P in zip(motion.results, seq.frames, motion.postures, strict=True):
        gt = {lab: _gt_limb(res, frame, P.limb(lab).limb) for lab in ("arm1", "arm2", "leg1", "leg2")}
        assert gt["arm1"][0] == gt["leg1"][0] != gt["arm2"][0] == gt["leg2"][0], gt
        sides.add(gt["arm1"][0])
    assert len(sides) == 1  # the same physical arm is arm1 in all 60 frames
    # knees and feet tell the side without a body model
    assert motion.arm1_side == {"l": "left", "r": "right"}[sides.pop()]


def test_walking_accuracy_and_model(walking):
    seq, motion = walking
    gt = np.stack([f.joints for f in seq.frames])
    sc = score_motion(motion.joints, gt)
    assert sc.arm1_side == motion.arm1_side[0]
    assert sc.target_error_mm() <= 40.0  # measured 18.6 mm
    assert sc.bone_dir_median_deg() <= 5.0  # measured 2.0 degrees
    # one model: the recovered bones keep their lengths in every frame
    assert np.all(sc.bone_length_cv < 1e-9)
    assert motion.cutoff_hz == pytest.approx(3.0)


@pytest.fixture(scope="module")
def scores(walking):
    """Each motion's recovered joints scored against the truth: walking (60 frames), waving and
    jumping jacks (every 2nd of 30 frames)."""
    seq, motion = walking
    out = {"walking": score_motion(motion.joints, seq.joints)}
    for name in ("waving", "jumping_jacks"):
        seq = S.synthesize(getattr(S, name)(n_frames=30), 25.0, frames=range(0, 30, 2))
        motion = nssjax.run_sequence(seq.volumes, fps=seq.fps / 2)
        out[name] = score_motion(motion.joints, seq.joints)
    return out


# bones whose model length is known to miss 5 % of the truth (measured at 25 mm)
_LENGTH_KNOWN = {
    ("walking", "leg1_upper"): "+8.8 %: the hips sit at the pelvis level, the true hips 26 mm below it, "
    "and the thigh/shin split comes from bent frames",
    ("walking", "leg2_upper"): "+8.8 %, as leg1_upper",
    ("walking", "head"): "-6.1 %: the model's head runs from the chest node (between the shoulders), not the neck",
    ("waving", "head"): "-13 %: chest node to head centre, not neck to head centre",
    ("jumping_jacks", "head"): "-6.7 %: chest node to head centre, not neck to head centre",
}


@pytest.mark.parametrize(
    ("name", "bone"),
    [
        pytest.param(n, b[0], marks=pytest.mark.xfail(strict=True, reason=_LENGTH_KNOWN[(n, b[0])]))
        if (n, b[0]) in _LENGTH_KNOWN
        else (n, b[0])
        for n in ("walking", "waving", "jumping_jacks")
        for b in BONES
    ],
)
def test_model_bone_lengths_within_5_percent(scores, name, bone):
    sc = scores[name]
    i = [b[0] for b in BONES].index(bone)
    rel = float(sc.bone_length_mm[i] / sc.gt_bone_length_mm[i] - 1.0)
    assert abs(rel) <= 0.05, round(100 * rel, 1)


@pytest.mark.parametrize("name", ["waving", "jumping_jacks"])
def test_short_sequences_meet_the_joint_error_target(scores, name):
    assert scores[name].target_error_mm() <= 40.0  # measured 16.7 (waving) and 13.0 mm (every 2nd of 30 frames)


def test_track_labels_undoes_swapped_labels(walking):
    _, motion = walking
    rng = np.random.default_rng(0)
    swapped = {t for t in range(1, motion.n_frames) if rng.random() < 0.3}
    mixed = []
    for t, (res, P) in enumerate(zip(motion.results, motion.postures, strict=True)):
        a1, a2, l1, l2 = (P.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
        order = (a2, a1, l2, l1) if t in swapped else (a1, a2, l1, l2)  # the whole body's sides
        mixed.append(posture(res.skeleton, res.embedding.points, limb_order=order))
    found = track_labels(mixed)
    assert {t for t, sw in enumerate(found) if sw[0]} == swapped
    assert all(sw[0] == sw[1] for sw in found)  # arms and legs together


def test_track_labels_takes_the_sides_from_the_legs_when_the_arms_are_not_seen(walking):
    """A frame whose arms are not seen from the shoulder compares only its legs; its arms, and
    the other frames' arms, do not count against it."""
    _, motion = walking
    P = list(motion.postures[:6])
    res = motion.results[4]
    a1, a2, l1, l2 = (P[4].limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
    swapped = posture(res.skeleton, res.embedding.points, limb_order=(a2, a1, l2, l1))
    P[4] = dataclasses.replace(swapped, arms_seen=False)
    found = track_labels(P)
    assert found[4] == (True, True) and all(sw == (False, False) for k, sw in enumerate(found) if k != 4)
    # its arms moved across the body (where a forearm leaves the torso): the legs still decide
    wrong = posture(res.skeleton, res.embedding.points, limb_order=(a1, a2, l2, l1))
    P[4] = dataclasses.replace(wrong, arms_seen=False)
    assert track_labels(P)[4] == (True, True)


def test_track_labels_keeps_striding_legs_at_5_hz(walking):
    _, motion = walking
    every_other = list(motion.postures[::2])  # consistent labels, feet passing each other between frames
    assert all(sw == (False, False) for sw in track_labels(every_other))


def _fuse_arm(frame) -> nssjax.Volume:
    """The frame's volume with a bridge of voxels from the left wrist to the left hip (arm fused)."""
    v = frame.volume
    J = dict(zip(S.JOINTS, frame.joints, strict=True))
    occ = v.occupancy.copy()
    for s in np.linspace(0, 1, 200):
        p = (1 - s) * J["l_wrist"] + s * J["l_hip"]
        i = np.round((p - v.origin) / v.voxel_size).astype(int)
        occ[tuple(np.clip(i, 0, np.array(occ.shape) - 1))] = True
    return nssjax.Volume(occ, v.voxel_size, v.origin)


def test_fused_frames_are_filled_and_flagged():
    seq = S.synthesize(S.waving(n_frames=20), 50.0)
    vols = [f.volume for f in seq.frames]
    vols[0], vols[9] = _fuse_arm(seq.frames[0]), _fuse_arm(seq.frames[9])
    # the bridge gives frame 9 six limbs; pruned to five, their lengths fail the retry's test of
    # a human's proportions (Config.retry_topology; the head the shortest limb, the legs at least
    # 1.5 times it): the frame is filled
    motion = nssjax.run_sequence(vols, fps=seq.fps, config=nssjax.Config(sequence=SequenceConfig(fit_filled=False)))
    assert motion.fill[0] is Fill.HELD and motion.fill[9] is Fill.INTERPOLATED
    assert motion.reasons[9] is not None and "not five" in motion.reasons[9]
    assert not any("redone" in w for w in motion.results[9].warnings)
    assert sum(f is Fill.MEASURED for f in motion.fill) == 18 and motion.reasons[5] is None
    assert np.all(np.isnan(motion.measured_joints[[0, 9]])) and np.all(np.isfinite(motion.joints))
    sc = score_motion(motion.joints, np.stack([f.joints for f in seq.frames]))
    near = float(np.nanmean(sc.joint_error_mm[[8, 10]]))
    assert float(np.mean(sc.joint_error_mm[9])) <= near + 30.0  # the filled frame is as good as its neighbours
    assert any("filled" in w for w in motion.warnings)


def test_filled_frames_are_fitted_into_their_voxels():
    """Walking with the left arm fused to the hip in a gap (8-11) and at the end (16-19): held
    frames drift away from a body that walks on; fitted ones follow it (the root by the voxel
    centroid, the limbs by the model fit), as close to the truth as the measured frames."""
    seq = S.synthesize(S.walking(n_frames=20), 50.0)
    vols = [f.volume for f in seq.frames]
    filled = [8, 9, 10, 11, 16, 17, 18, 19]
    for k in filled:
        vols[k] = _fuse_arm(seq.frames[k])
    truth = np.stack([f.joints for f in seq.frames])
    # unfiltered, so that the measured frames can be compared exactly; collapsed torsos not used, so that
    # the fused frames are held without fits (with "auto" a fused frame whose torso collapsed is posed
    # from its own posture: frame 19 then 124 mm off, not held)
    unfiltered = SequenceConfig(cutoff_hz=0, collapsed_torso=False)
    plain_cfg = nssjax.Config(sequence=dataclasses.replace(unfiltered, fit_filled=False))
    plain = nssjax.run_sequence(vols, plain_cfg, fps=seq.fps)
    fitted = nssjax.run_sequence(vols, fps=seq.fps, config=nssjax.Config(sequence=unfiltered))
    assert [k for k, f in enumerate(fitted.fill) if f is Fill.FITTED] == filled
    assert all(fitted.fill[k] is Fill.MEASURED for k in range(20) if k not in filled)
    assert "fit_filled" in fitted.timings and any("by fitting" in w for w in fitted.warnings)
    e_plain = np.nanmean(score_motion(plain.joints, truth).joint_error_mm, axis=1)
    e_fit = np.nanmean(score_motion(fitted.joints, truth).joint_error_mm, axis=1)
    measured = [k for k in range(20) if k not in filled]
    assert e_plain[19] > 150.0  # the held pose of frame 15, four strides' quarter-cycles on
    assert np.max(e_fit[filled]) <= np.median(e_fit[measured]) + 25.0, e_fit.round()
    assert np.mean(e_fit[filled]) < 0.5 * np.mean(e_plain[filled])
    np.testing.assert_allclose(fitted.joints[measured], plain.joints[measured], atol=1e-6)  # they keep theirs


def test_a_fit_that_does_not_match_the_voxels_is_not_kept():
    """A frame that is a small ball (a failed segmentation): the body model fitted into it
    leaves a third of its axis outside the voxels, so the frame keeps its interpolated pose."""
    seq = S.synthesize(S.waving(n_frames=8), 50.0)
    vols = list(seq.volumes)
    v = vols[3]
    idx = np.indices(v.shape).reshape(3, -1).T
    ball = np.linalg.norm(idx - np.array(v.shape) // 2, axis=1) <= 4
    vols[3] = nssjax.Volume(ball.reshape(v.shape), v.voxel_size, v.origin)
    vols[5] = _fuse_arm(seq.frames[5])
    motion = nssjax.run_sequence(vols, fps=seq.fps)
    assert motion.fill[3] is Fill.INTERPOLATED and motion.fill[5] is Fill.FITTED
    assert any("kept their interpolated pose" in w for w in motion.warnings)


def test_no_frame_with_five_limbs_fits_a_proportional_model():
    """The left arm fused to the hip in every frame: no frame tells the body's lengths, so a
    model of human proportions is fitted into every frame (flagged), close to the truth."""
    seq = S.synthesize(S.walking(n_frames=10), 50.0)
    vols = [_fuse_arm(f) for f in seq.frames]
    # the bridge breaks the tree into six limbs; pruned and merged into five at two nodes, the
    # chest and the pelvis come out swapped (a 900-1,000 mm "head"), which the retry refuses;
    # merged into one node (frames 0 and 3) it gives a collapsed-torso posture, which the default
    # (collapsed_torso "auto") poses from; without those, no frame has a posture
    motion = nssjax.run_sequence(
        vols, fps=seq.fps, config=nssjax.Config(sequence=SequenceConfig(collapsed_torso=False))
    )
    assert all(f is Fill.FITTED for f in motion.fill)
    assert all(r.posture is None or not r.posture.torso_seen for r in motion.results)
    assert all(not any("redone" in w for w in r.warnings) for r in motion.results if r.posture is None)
    assert any("proportional" in w for w in motion.warnings)
    assert all("proportional model" in r for r in motion.reasons)
    err = score_motion(motion.joints, np.stack([f.joints for f in seq.frames])).target_error_mm()
    assert err < 40.0, err  # measured 18.5 mm on 20 frames
    with pytest.raises(TopologyNotFoundError, match="no frame"):  # without the fit there is no model
        nssjax.run_sequence(
            vols, fps=seq.fps, config=nssjax.Config(sequence=SequenceConfig(fit_filled=False, collapsed_torso=False))
        )


@pytest.mark.xfail(
    strict=True,
    reason="known (issue 27): collapsed_torso 'auto' builds the model from the two collapsed frames (0 and 3), "
    "whose fused arm spoils it: 87.6 mm, against 18.5 with the proportional model",
)
def test_collapsed_frames_with_a_fused_arm_pose_as_well_as_the_proportional_model():
    seq = S.synthesize(S.walking(n_frames=10), 50.0)
    vols = [_fuse_arm(f) for f in seq.frames]
    auto = nssjax.run_sequence(vols, fps=seq.fps)  # the collapsed frames' postures make the model
    assert not any("proportional" in w for w in auto.warnings)
    assert score_motion(auto.joints, np.stack([f.joints for f in seq.frames])).target_error_mm() < 40.0


def test_fill_gaps_roots_follow_the_anchors():
    T = 6
    measured = np.array([True, False, False, True, False, False])
    anchors = np.c_[np.arange(T) * 100.0, np.zeros(T), np.zeros(T)]  # a body moving 100 mm a frame
    root = anchors + [0.0, 0.0, 900.0]  # the root 900 mm above the centroid
    root[~measured] = 0.0  # unknown
    R = np.tile(np.eye(3), (T, 2, 1, 1))
    poses = fill_gaps(root, R, measured, anchors=anchors)
    np.testing.assert_allclose(poses.root, anchors + [0.0, 0.0, 900.0])
    M, I, H = Fill.MEASURED, Fill.INTERPOLATED, Fill.HELD
    assert poses.fill == (M, I, I, M, H, H)
    pos0 = fill_gaps(root, R, measured).root  # without anchors the held frames stand still
    np.testing.assert_allclose(pos0[4:], np.tile(root[3], (2, 1)))
    anchors[4] = np.nan  # a frame without an anchor is filled the plain way
    pos1 = fill_gaps(root, R, measured, anchors=anchors).root
    np.testing.assert_allclose(pos1[4], root[3])
    np.testing.assert_allclose(pos1[5], anchors[5] + [0.0, 0.0, 900.0])


def test_bvh_export_reproduces_the_joints(walking, tmp_path):
    bvhio = pytest.importorskip("bvhio")
    _, motion = walking
    model = motion.model
    for units, up, scale, W in (("mm", "z", 1.0, np.eye(3)), ("m", "y", 1e-3, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])):
        path = motion.to_bvh(tmp_path / f"walk_{units}_{up}.bvh", channel_order="YXZ", units=units, up=up)
        bvh = read_bvh(path)
        assert bvh.frame_time == pytest.approx(1 / motion.fps) and bvh.n_frames == motion.n_frames
        # offsets = the model's lengths and offsets
        for b, name in enumerate(nssjax.kinematics.model.bvh_names(motion.arm1_side)):
            j = bvh.joints[bvh.index(name)]
            want = np.linalg.norm(model.offsets[b]) * scale
            assert np.linalg.norm(j.offset) == pytest.approx(want, abs=1e-6 + 1e-6 * want)
            assert np.linalg.norm(j.end_site) == pytest.approx(model.lengths[b] * scale, rel=1e-6, abs=2e-6)
        want = np.asarray(motion.segments[:, :, 0]) @ np.asarray(W, float).T * scale  # proximal joints (T, B, 3)
        names = nssjax.kinematics.model.bvh_names(motion.arm1_side)
        ours = bvh_fk(bvh).positions[:, [bvh.index(n) for n in names]]
        np.testing.assert_allclose(ours, want, atol=1e-4 * (1.0 if units == "m" else 1e3))
        hierarchy = bvhio.readAsHierarchy(str(path))
        layout = {j.Name: j for j, _, _ in hierarchy.layout()}
        assert set(layout) == set(names)
        worst = 0.0
        for t in range(0, motion.n_frames, 7):
            hierarchy.loadPose(t)
            theirs = np.array([np.array(layout[n].PositionWorld, dtype=np.float64) for n in names])
            worst = max(worst, float(np.abs(theirs - want[t]).max() / scale))
        assert worst < 0.1  # mm: 1e-4 m (bvhio computes in float32)


def test_rest_pose_stands_upright(walking):
    _, motion = walking
    bvh = motion.as_bvh()
    names = nssjax.kinematics.model.bvh_names(motion.arm1_side)
    rest = dataclasses.replace(bvh, motion=np.zeros_like(bvh.motion[:1]))
    pos = bvh_fk(rest).positions[0]
    z = {n: pos[bvh.index(n)][2] for n in names}
    arm_up, arm_lo, leg_up, leg_lo = names[2], names[3], names[6], names[7]
    # the hips are functional joint centres, about at the pelvis level (not necessarily below it)
    assert z["Head"] > z["Hips"] and z[arm_lo] < z[arm_up] and z[leg_lo] < z[leg_up] < z[arm_up]
    assert abs(z[leg_up] - z["Hips"]) < 0.1 * (z[leg_up] - z[leg_lo])
    assert names[2] in ("LeftArm", "RightArm")  # sides known for walking


def test_forward_kinematics_batched_jit_and_float32():
    rng = np.random.default_rng(3)
    model = KinematicModel(
        lengths=rng.uniform(100, 500, 10), radii=rng.uniform(20, 100, 10), offsets=rng.normal(0, 100, (10, 3))
    )
    T = 7
    L = np.asarray(nssjax.kinematics.rotvec_to_matrix(rng.normal(0, 1, (T, 10, 3))))
    root = rng.normal(0, 500, (T, 3))
    G = np.asarray(globals_from_locals(L))
    np.testing.assert_allclose(np.asarray(locals_from_globals(G)), L, atol=1e-12)
    seg = np.asarray(jax.jit(forward_kinematics)(model, root, G))
    # reference: a plain loop over frames and bodies
    for t in range(T):
        prox = {}
        for b, p in enumerate(model.parents):
            prox[b] = root[t] if p < 0 else prox[p] + G[t, p] @ model.offsets[b]
            np.testing.assert_allclose(seg[t, b, 0], prox[b], atol=1e-9)
            np.testing.assert_allclose(seg[t, b, 1], prox[b] + model.lengths[b] * G[t, b][:, 2], atol=1e-9)
    seg32 = np.asarray(forward_kinematics(model, root.astype(np.float32), G.astype(np.float32)))
    assert seg32.dtype == np.float32
    np.testing.assert_allclose(seg32, seg, rtol=0, atol=2e-3 * np.abs(seg).max())
    J = joint_positions(seg)
    assert J.shape == (T, len(JOINT_NAMES), 3)
    # differentiable with respect to the model (a pytree) and the pose
    g = jax.grad(lambda m: jnp.sum(forward_kinematics(m, root, G)[..., 1, :] ** 2))(model)
    assert np.all(np.isfinite(np.asarray(g.lengths))) and np.abs(np.asarray(g.lengths)).sum() > 0


def test_slerp_matches_the_rotation_halfway():
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # 90 degrees about Z
    np.testing.assert_allclose(slerp(q0, q1, 0.5), [np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)], atol=1e-12)
    np.testing.assert_allclose(slerp(q0, -q1, 0.5), [np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)], atol=1e-12)
    np.testing.assert_allclose(slerp(q0, q0, 0.3), q0, atol=1e-12)


def test_bad_input_gives_clear_errors(tmp_path):
    vol = S.demo_volume(50.0)
    with pytest.raises(InvalidInputError, match="at least one volume"):
        nssjax.run_sequence([], fps=10)
    with pytest.raises(InvalidInputError, match="fps"):
        nssjax.run_sequence([vol], fps=0)
    with pytest.raises(InvalidInputError, match="sequence of volumes"):
        nssjax.run_sequence(vol, fps=10)
    with pytest.raises(InvalidInputError, match="frame 1"):
        nssjax.run_sequence([vol, np.zeros((4, 4, 4))], fps=10)
    with pytest.raises(InvalidInputError, match="cutoff_hz"):
        SequenceConfig(cutoff_hz=-1.0)
    ball = nssjax.Volume(np.ones((8, 8, 8), bool), 50.0)
    with pytest.raises(TopologyNotFoundError, match="no frame"):
        nssjax.run_sequence([ball, ball], fps=10)
    motion = nssjax.run_sequence([vol, vol], fps=10)
    assert any("too few" in w for w in motion.warnings) and motion.cutoff_hz is None
    with pytest.raises(NssjaxError):
        motion.to_bvh(tmp_path / "missing" / "x.bvh")
    with pytest.raises(InvalidInputError, match="units"):
        motion.as_bvh(units="inch")


def test_limb_pose_aim_follows_the_measured_directions(walking):
    """``"aim"`` points each bent limb's upper segment at the measured bend and the lower one at
    the measured tip; on walking it is closer to the truth than two-link IK to the tip."""
    from nssjax.kinematics.model import forward_kinematics, joint_positions
    from nssjax.sequence.pose import pose_model

    seq, motion = walking
    model = motion.model
    err = {}
    for mode in ("aim", "ik"):
        J = []
        for P in motion.postures:
            root, G = pose_model(model, P, mode)
            J.append(np.asarray(joint_positions(forward_kinematics(model, root, G))))
            if mode == "aim":
                for lab, up in (("arm1", 2), ("arm2", 4), ("leg1", 6), ("leg2", 8)):
                    lp = P.limb(lab)
                    if lp.bent:
                        r = P.pelvis + P.global_rotations[0] @ model.offsets[up]
                        u = (lp.bend - r) / np.linalg.norm(lp.bend - r)
                        np.testing.assert_allclose(G[up][:, 2], u, atol=1e-9)
                        bend = r + model.lengths[up] * u
                        v = (lp.tip - bend) / np.linalg.norm(lp.tip - bend)
                        np.testing.assert_allclose(G[up + 1][:, 2], v, atol=1e-9)
        err[mode] = score_motion(np.stack(J), seq.joints).target_error_mm()
    assert err["aim"] < err["ik"]  # measured 23.4 vs 32.6 mm (unfiltered)
    with pytest.raises(InvalidInputError, match="limb_pose"):
        pose_model(model, motion.postures[0], "fk")
    with pytest.raises(InvalidInputError, match="limb_pose"):
        SequenceConfig(limb_pose="fk")
    with pytest.raises(InvalidInputError, match="fit_filled"):
        SequenceConfig(fit_filled="yes")
    with pytest.raises(InvalidInputError, match="min_bent_frames"):
        SequenceConfig(min_bent_frames=0)
    with pytest.raises(InvalidInputError, match="min_bent_share"):
        SequenceConfig(min_bent_share=1.5)
    with pytest.raises(InvalidInputError, match="collapsed_torso"):
        SequenceConfig(collapsed_torso="yes")


def test_two_link_reaches_the_tip_and_bends_to_the_hint():
    from nssjax.sequence.pose import two_link

    rng = np.random.default_rng(5)
    for _ in range(50):
        root, tip, hint = rng.normal(0, 300, (3, 3))
        l1, l2 = rng.uniform(150, 400, 2)
        bend, end = two_link(root, tip, l1, l2, hint)
        assert np.linalg.norm(bend - root) == pytest.approx(l1, rel=1e-9)
        assert np.linalg.norm(end - bend) == pytest.approx(l2, rel=1e-9)
        d = np.linalg.norm(tip - root)
        if abs(l1 - l2) < d < l1 + l2:
            np.testing.assert_allclose(end, tip, atol=1e-6)
            u = (tip - root) / d
            sb, sh = (p - root - ((p - root) @ u) * u for p in (bend, hint))
            assert sb @ sh > 0  # bends towards the hint's side
        else:  # out of reach: straight towards the tip (or folded when too close)
            u = (tip - root) / d
            assert (end - root) @ u == pytest.approx(np.linalg.norm(end - root), rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_pivot_is_the_point_the_lines_turn_about(seed):
    from nssjax.sequence.normalize import _pivot

    rng = np.random.default_rng(seed)
    centre = rng.normal(scale=200.0, size=3)
    d = rng.normal(size=(12, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = centre + rng.uniform(40.0, 150.0, size=(12, 1)) * d  # measured roots down each line
    np.testing.assert_allclose(_pivot(p, d, p, prior=0.0), centre, atol=1e-6)
    assert np.linalg.norm(_pivot(p, d, p) - centre) < np.linalg.norm(np.median(p, axis=0) - centre)
    # one line far off (a mislabelled frame) barely moves the Huber-weighted centre
    side = np.cross(d[0], [0.0, 0.0, 1.0])
    p[0] += 400.0 * side / max(np.linalg.norm(side), 1e-3)
    assert np.linalg.norm(_pivot(p, d, p, prior=0.0) - centre) < 40.0
    # parallel lines (a limb that never moves): along them the prior decides
    q = centre + np.outer(rng.uniform(40.0, 150.0, size=12), d[1])
    np.testing.assert_allclose(_pivot(q, np.tile(d[1], (12, 1)), q), np.median(q, axis=0), atol=1e-6)


def test_shoulder_guess_meets_the_torso():
    from nssjax.sequence.normalize import _shoulder_guess

    # torso frame: Z up the torso axis, the chest 480 mm above the pelvis, torso radius 150 mm
    hanging = (np.array([0.0, -230.0, 380.0]), np.array([0.0, 0.0, -1.0]))  # beside the torso
    level = (np.array([0.0, -300.0, 450.0]), np.array([0.0, -1.0, 0.0]))  # held out sideways
    raised = (np.array([0.0, -200.0, 560.0]), np.array([0.0, 0.0, 1.0]))  # root above the chest
    p, d = (np.stack(x) for x in zip(hanging, level, raised, strict=True))
    q = _shoulder_guess(p, d, np.full(3, 150.0), 480.0)
    np.testing.assert_allclose(q[0], [0.0, -230.0, 480.0])  # up to the chest level
    np.testing.assert_allclose(q[1], [0.0, -150.0, 450.0])  # in to the cylinder
    np.testing.assert_allclose(q[2], p[2])  # already at the torso: kept


def test_kinks_near_a_limb_root_do_not_set_where_it_splits(walking):
    """A bend within 0.3 of the limb from its root (a kink of a straight limb's curve) does not
    tell where the limb splits; a bend mid-limb does."""
    from nssjax.kinematics.model import BODIES
    from nssjax.sequence.normalize import DEFAULT_UPPER_FRACTION, MIN_BEND_DEG, normalized_model

    _, motion = walking
    up, lo = BODIES.index("arm1_upper"), BODIES.index("arm1_lower")

    def bent_at(P, at, angle=20.0):
        limbs = tuple(
            dataclasses.replace(lp, bend=lp.root + at * (lp.tip - lp.root), bend_angle_deg=angle, bent=angle > 0)
            if lp.label.startswith("arm") else lp
            for lp in P.limbs
        )
        return dataclasses.replace(P, limbs=limbs)

    def arm_fraction(at, n_bent=None, **kw):
        n = len(motion.postures) if n_bent is None else n_bent
        postures = [bent_at(P, at) if t < n else bent_at(P, 0.5, angle=0.0) for t, P in enumerate(motion.postures)]
        seq = {k: kw.pop(k) for k in ("min_bent_frames", "min_bent_share", "min_bend_deg", "symmetric") if k in kw}
        model, warnings = normalized_model(postures, SequenceConfig(**seq), **kw)
        return model.lengths[up] / (model.lengths[up] + model.lengths[lo]), warnings

    unknown = f"arm1 is bent by {MIN_BEND_DEG:g} degrees or more (away from its ends) in fewer than"
    assert MIN_BEND_DEG <= 20.0  # the bends below (20 degrees) count
    frac, warnings = arm_fraction(0.1)
    assert frac == pytest.approx(DEFAULT_UPPER_FRACTION["arm"])
    assert any(unknown in w for w in warnings)
    frac, _ = arm_fraction(0.1, min_segment_fraction=0.0)  # without the test the kinks decide
    assert frac < 0.3
    frac, warnings = arm_fraction(0.5)
    assert not any(unknown in w for w in warnings)
    assert 0.5 <= frac < 0.7  # from the functional root, a little above the curve's root

    # straight arms but for bends mid-arm in a few frames (kinks of a straight limb's curve):
    # of 60 frames, 10% (6 bends, pooled over both arms) set the split, fewer do not
    assert len(motion.postures) == 60
    frac2, warnings = arm_fraction(0.5, n_bent=2)  # four pooled bends
    assert frac2 == pytest.approx(DEFAULT_UPPER_FRACTION["arm"])
    assert any(unknown in w for w in warnings)
    frac3, warnings = arm_fraction(0.5, n_bent=3)  # six
    assert not any(unknown in w for w in warnings) and frac3 == pytest.approx(frac, abs=0.05)
    frac2, _ = arm_fraction(0.5, n_bent=3, min_bent_share=0.2)
    assert frac2 == pytest.approx(DEFAULT_UPPER_FRACTION["arm"])
    # a one-frame sequence: its own bend decides
    model, warnings = normalized_model([bent_at(motion.postures[0], 0.5)])
    assert not any(unknown in w for w in warnings)


def test_arms_not_seen_from_the_shoulder_leave_the_arm_model_alone(walking):
    """Frames whose arms leave the torso far below the neck (``Posture.arms_seen`` False) show
    only forearms and hands: their arms do not make the model's arms, are not outliers for
    them, and are posed by IK to the measured hand."""
    from nssjax.kinematics.model import BODIES
    from nssjax.sequence.normalize import frame_lengths, normalized_model, outliers
    from nssjax.sequence.pose import pose_model

    _, motion = walking
    arms = [BODIES.index(b) for b in ("arm1_upper", "arm1_lower", "arm2_upper", "arm2_lower")]

    def forearm_only(P, seen):  # the arm's curve starts 40% of the way down the arm
        limbs = tuple(
            dataclasses.replace(lp, root=lp.root + 0.4 * (lp.tip - lp.root), bend=lp.bend + 0.4 * (lp.tip - lp.bend))
            if lp.label.startswith("arm") else lp
            for lp in P.limbs
        )  # fmt: skip
        return dataclasses.replace(P, limbs=limbs, arms_seen=seen)

    clean, _ = normalized_model(motion.postures[::3])  # the frames that see the arms, alone
    mixed = [forearm_only(P, False) if t % 3 else P for t, P in enumerate(motion.postures)]
    model, warnings = normalized_model(mixed)
    np.testing.assert_allclose(model.lengths[arms], clean.lengths[arms], rtol=0.03)
    np.testing.assert_allclose(model.radii[arms], clean.radii[arms], rtol=0.03)
    wrong, _ = normalized_model([forearm_only(P, True) if t % 3 else P for t, P in enumerate(motion.postures)])
    # taken for arms, they spoil the arms well beyond the 3% above (min_bend_deg 15: all four by
    # more than 10%; at 20, where fewer frames set the split, the upper arms by 8.6%)
    assert np.max(np.abs(wrong.lengths[arms] / clean.lengths[arms] - 1.0)) > 0.06
    assert outliers(mixed) == outliers(motion.postures)
    assert np.isnan(frame_lengths(mixed[1])[2:4]).all() and np.isfinite(frame_lengths(mixed[0])).all()
    everywhere, warnings = normalized_model([forearm_only(P, False) for P in motion.postures])
    assert any("no frame of the sequence sees the arms" in w for w in warnings)
    reached = 0
    for P in mixed[1:4]:
        root, G = pose_model(model, P)
        for lab, up in (("arm1", 2), ("arm2", 4)):
            r = P.pelvis + P.global_rotations[0] @ model.offsets[up]
            end = r + model.lengths[up] * G[up][:, 2] + model.lengths[up + 1] * G[up + 1][:, 2]
            tip = P.limb(lab).tip
            if P.arms_seen or np.linalg.norm(tip - r) >= model.lengths[up] + model.lengths[up + 1]:
                continue
            np.testing.assert_allclose(end, tip, atol=1e-6)  # IK reaches the hand
            reached += 1
    assert reached >= 2  # the IK check ran (frames 1 and 2 have unseen arms within reach)


def test_a_collapsed_torso_leaves_the_torso_and_leg_model_alone(walking):
    """Frames whose torso curve collapsed into one branching node (``Posture.torso_seen``
    False) have a less sure pelvis: their torso length, hips and leg lengths do not make the
    model's (unless no frame has a torso of its own)."""
    from nssjax.kinematics.model import BODIES
    from nssjax.sequence.normalize import normalized_model

    _, motion = walking
    legs = [BODIES.index(b) for b in ("leg1_upper", "leg1_lower", "leg2_upper", "leg2_lower")]

    def high_pelvis(P, seen):  # the pelvis 150 mm up the torso, the hips with it
        up = 150.0 * P.global_rotations[0][:, 2]
        limbs = tuple(
            dataclasses.replace(lp, root=lp.root + up) if lp.label.startswith("leg") else lp for lp in P.limbs
        )
        return dataclasses.replace(P, pelvis=P.pelvis + up, limbs=limbs, torso_seen=seen)

    clean, _ = normalized_model(motion.postures[::3])
    mixed, _ = normalized_model([high_pelvis(P, False) if t % 3 else P for t, P in enumerate(motion.postures)])
    np.testing.assert_allclose(mixed.lengths[[0, *legs]], clean.lengths[[0, *legs]], rtol=0.02)
    np.testing.assert_allclose(mixed.offsets[legs[::2]], clean.offsets[legs[::2]], atol=5.0)
    wrong, _ = normalized_model([high_pelvis(P, True) if t % 3 else P for t, P in enumerate(motion.postures)])
    assert abs(wrong.lengths[0] / clean.lengths[0] - 1.0) > 0.1  # taken as measured, the torso shrinks
    alone, _ = normalized_model([high_pelvis(P, False) for P in motion.postures[::3]])
    assert alone.lengths[0] < clean.lengths[0] - 100.0  # no frame with a torso: those frames are used


def test_collapsed_torso_postures_are_filled_unless_asked_for():
    """Standing frames with the arms hanging 3 degrees out (all five limbs at one branching
    node, ``Posture.torso_seen`` False) between frames with the arms 30 degrees out: with
    ``SequenceConfig(collapsed_torso=False)`` the sequence pass fills them like frames without a posture; with
    ``SequenceConfig(collapsed_torso=True)`` they keep their torso, head, legs and hands, and the
    model's torso still comes from the other frames."""
    from nssjax.synth.skeleton import joint_index as ji

    J = [S.standing(arm_abduction_deg=a).joints[0] for a in (30.0, 3.0, 3.0, 30.0)]
    vols = [S.synthesize_frame(j, 25.0).volume for j in J]
    plain = dict(fit_filled=False)  # no model fit: the test is about which postures are used
    default = nssjax.run_sequence(
        vols, fps=10.0, config=nssjax.Config(sequence=SequenceConfig(collapsed_torso=False, **plain))
    )
    assert [P is None for P in default.postures] == [False, True, True, False]
    assert all("collapsed into one branching node" in default.reasons[k] for k in (1, 2))
    used = nssjax.run_sequence(
        vols, fps=10.0, config=nssjax.Config(sequence=SequenceConfig(collapsed_torso=True, **plain))
    )
    assert all(used.postures[k] is not None and not used.postures[k].torso_seen for k in (1, 2))
    torso = float(np.linalg.norm(J[0][ji("neck")] - J[0][ji("pelvis")]))
    for m in (default, used):
        assert abs(m.model.lengths[0] - torso) < 50.0  # from frames 0 and 3 either way
    ankles = [ji("l_ankle"), ji("r_ankle")]
    for k in (1, 2):
        assert np.linalg.norm(used.joints[k][2] - J[k][ji("head")]) < 60.0
        for tip in (13, 16):  # leg1, leg2 tips: either ankle (the labels say nothing of left and right)
            assert np.linalg.norm(J[k][ankles] - used.joints[k][tip], axis=1).min() < 60.0


def test_frames_with_the_arms_against_the_torso_are_fitted_from_their_own_posture(shared_data):
    """CMU 10_01 (a soccer kick) on the capsule body: a T-pose first, then the upper arms hang
    against the torso and only the forearms and hands leave it, 200-280 mm below the neck. Those
    frames are not seen from the shoulder: the model's arms come from the T-pose, its torso and
    head from every frame, and the arms-down frames get the model fitted from their own posture.
    Before, they set the model (torso 377 mm, true 639) and the clip was 117 mm off."""
    from nssjax.synth.bvh_body import bvh_motion

    m = bvh_motion(shared_data / "bvh" / "10_01.bvh", fps=10.0, max_frames=30)
    frames = [0, *range(20, 28)]
    seq = S.synthesize(m, 25.0, frames=frames)
    motion = nssjax.run_sequence(
        [f.volume for f in seq.frames], fps=10.0, config=nssjax.Config(sequence=SequenceConfig(cutoff_hz=0))
    )
    seen = [P is not None and P.arms_seen for P in motion.postures]
    assert seen[0] and sum(seen) <= 2, seen
    partial = [k for k, P in enumerate(motion.postures) if P is not None and not P.arms_seen]
    assert len(partial) >= 6
    assert all(motion.fill[k] is Fill.FITTED and "arms against the torso" in motion.reasons[k] for k in partial)
    gt = np.stack([f.joints for f in seq.frames])
    sc = score_motion(motion.joints, gt)
    torso = np.median(np.linalg.norm(gt[:, 2] - gt[:, 0], axis=-1))  # neck - pelvis
    assert motion.model.lengths[0] == pytest.approx(torso, rel=0.1)  # measured 605 mm, true 639
    assert sc.target_error_mm() < 60.0, sc.target_error_mm()  # measured 37.5 mm
