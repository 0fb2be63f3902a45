"""Volume to posture (nssjax.kinematics.posture) on synthetic frames with ground truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import nssjax
import nssjax.synth as S
from nssjax.errors import TopologyNotFoundError
from nssjax.kinematics import PostureConfig
from nssjax.kinematics.posture import BODIES, BODY_PARENTS, Posture, posture
from nssjax.synth.skeleton import LIMBS, PARTS

VOXEL = 25.0
# (motion, frame, known failure): frames where a bone is off by more than 10 degrees today
CASES = [
    ("standing", 0, None),
    ("waving", 0, None),
    ("waving", 20, None),
    ("waving", 40, None),
    ("walking", 0, None),
    ("walking", 4, None),
    ("walking", 8, None),
    ("jumping_jacks", 0, None),
    ("jumping_jacks", 3, None),
    ("jumping_jacks", 6, "legs 22 deg apart: a shin is 10.1-10.5 deg off (a jog of the curve at the knee)"),
]


@pytest.fixture(scope="module")
def frames():
    out = {}
    for name in sorted({c[0] for c in CASES}):
        fr = sorted({c[1] for c in CASES if c[0] == name})
        seq = S.synthesize(getattr(S, name)(), VOXEL, frames=fr)
        for t, f in zip(fr, seq.frames, strict=True):
            res = nssjax.run(f.volume)
            out[(name, t)] = (res, f, posture(res.skeleton, res.embedding.points))
    return out


def _angle(u, v) -> float:
    u, v = np.asarray(u, float), np.asarray(v, float)
    c = u @ v / (np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _true_side(res, frame, P: Posture) -> dict[str, str]:
    """Ground-truth limb of each labelled limb: the one most of its voxels belong to."""
    idx = frame.volume.indices()[res.embedding.point_indices]
    lab = frame.labels[idx[:, 0], idx[:, 1], idx[:, 2]]
    sk = res.skeleton
    out = {}
    for lp in P.limbs:
        lab_k = lab[np.isin(sk.point_node, sk.limbs[lp.limb].nodes)]
        counts = {L.name: int(np.isin(lab_k, [PARTS.index(p) for p in L.parts]).sum()) for L in LIMBS}
        out[lp.label] = max(counts, key=counts.get)
    return out


def bone_errors(res, frame, P: Posture) -> tuple[dict[str, float], list[tuple[str, float, float]]]:
    """Angle errors per bone (degrees), and (limb, true bend deg, bend position error mm)."""
    J = dict(zip(S.JOINTS, frame.joints, strict=True))
    side = _true_side(res, frame, P)
    assert side["head"] == "head"
    errs = {
        "torso": _angle(P.direction("torso"), J["neck"] - J["pelvis"]),
        "head": _angle(P.direction("head"), J["head"] - J["neck"]),
    }
    bends = []
    for lab in ("arm1", "arm2", "leg1", "leg2"):
        s = side[lab]
        assert s.endswith("arm" if lab.startswith("arm") else "leg"), (lab, s)
        s = s[0]
        a, b, c = (
            (f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist")
            if lab.startswith("arm")
            else (f"{s}_hip", f"{s}_knee", f"{s}_ankle")
        )
        errs[f"{lab}_upper"] = _angle(P.direction(f"{lab}_upper"), J[b] - J[a])
        errs[f"{lab}_lower"] = _angle(P.direction(f"{lab}_lower"), J[c] - J[b])
        bend_deg = 180.0 - _angle(J[a] - J[b], J[c] - J[b])
        bends.append((lab, bend_deg, float(np.linalg.norm(P.limb(lab).bend - J[b]))))
    # arm1/leg1 on the same side of the body, arm1 and arm2 on different sides
    assert side["arm1"][0] == side["leg1"][0] and side["arm1"] != side["arm2"]
    return errs, bends


@pytest.mark.parametrize(("name", "t", "known"), CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_bone_directions(frames, name, t, known):
    res, f, P = frames[(name, t)]
    errs, _ = bone_errors(res, f, P)
    worst = max(errs, key=errs.get)
    if known and errs[worst] > 10.0:
        # the known case measured 10.5 degrees: beyond 15 it is a regression, not the known gap
        assert errs[worst] <= 15.0, {k: round(v, 1) for k, v in errs.items()}
        pytest.xfail(f"known: {known} (worst {worst} {errs[worst]:.1f} deg)")
    assert errs[worst] <= 10.0, {k: round(v, 1) for k, v in errs.items()}


@pytest.mark.parametrize(("name", "t"), [(c[0], c[1]) for c in CASES], ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_bends_and_rotations(frames, name, t):
    res, f, P = frames[(name, t)]
    _, bends = bone_errors(res, f, P)
    for lab, bend_deg, err_mm in bends:
        if bend_deg > 20.0:
            assert P.limb(lab).bent, (lab, bend_deg)
            assert err_mm <= 2 * VOXEL, (lab, round(bend_deg), round(err_mm))
    for R in (P.global_rotations, P.local_rotations):
        assert np.all(np.isfinite(R))
        np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    # local rotations compose back to the global frames
    for b, p in enumerate(BODY_PARENTS):
        G_p = np.eye(3) if p < 0 else P.global_rotations[p]
        np.testing.assert_allclose(G_p @ P.local_rotations[b], P.global_rotations[b], atol=1e-9)
    # frames: Z along each body's axis; torso X perpendicular to the arm-root line
    for b in range(len(BODIES)):
        np.testing.assert_allclose(P.global_rotations[b][:, 2], P.direction(BODIES[b]), atol=1e-9)
    side = P.limb("arm1").root - P.limb("arm2").root
    assert abs(P.global_rotations[0][:, 0] @ side) < 1e-6 * np.linalg.norm(side)


def test_labels_radii_and_immutability(frames):
    res, f, P = frames[("standing", 0)]
    assert [lp.label for lp in P.limbs] == ["head", "arm1", "arm2", "leg1", "leg2"]
    sk = res.skeleton
    head = sk.limbs[P.limb("head").limb]
    assert P.limb("head").attach == P.limb("arm1").attach == P.limb("arm2").attach
    assert P.limb("leg1").attach == P.limb("leg2").attach != P.limb("head").attach
    assert head.length_mm == min(sk.limbs[P.limb(k).limb].length_mm for k in ("head", "arm1", "arm2"))
    # the standing body has straight limbs: one line per limb, the bend between root and tip
    for k in ("arm1", "arm2", "leg1", "leg2"):
        assert _angle(P.direction(f"{k}_upper"), P.direction(f"{k}_lower")) < 10.0
    prop = S.Proportions()
    r = dict(zip(BODIES, P.radii, strict=True))
    # capsule radii of the synthetic body, within about a voxel
    assert abs(r["head"] - prop.radius("head")) < VOXEL
    for k in ("arm1_upper", "arm2_upper"):
        assert abs(r[k] - prop.radius("upper_arm")) < VOXEL
    for k in ("leg1_upper", "leg2_upper"):
        assert abs(r[k] - prop.radius("thigh")) < VOXEL
    assert np.all(np.isfinite(P.radii)) and np.all(P.radii > 0)
    np.testing.assert_allclose(P.head_centre, f.joint("head"), atol=2 * VOXEL)
    assert set(np.unique(P.point_body)) <= set(range(len(BODIES)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.chest = np.zeros(3)
    with pytest.raises(ValueError):
        P.segments[0, 0, 0] = 1.0
    assert {"pelvis", "chest", "head", "arm1_root", "arm1_bend", "arm1_tip", "leg2_tip"} <= set(P.joints)


def test_four_limbs_raise(frames):
    res, _, _ = frames[("standing", 0)]
    sk = res.skeleton
    legs = [k for k, limb in enumerate(sk.limbs) if sum(m.attach == limb.attach for m in sk.limbs) == 2]
    four = dataclasses.replace(sk, limbs=tuple(limb for k, limb in enumerate(sk.limbs) if k != legs[0]))
    with pytest.raises(TopologyNotFoundError, match="five limbs at two branching nodes"):
        posture(four, res.embedding.points)
    with pytest.raises(TopologyNotFoundError, match="needs a skeleton curve"):
        posture(None, res.embedding.points)


def _tip_errors(P: Posture, joints) -> dict[str, float]:
    """Distance (mm) of each limb's tip to the nearest true extremity (hand ends, ankles, toes)."""
    from nssjax.synth.skeleton import joint_index

    ends = joints[[joint_index(n) for n in ("l_hand_end", "r_hand_end", "l_ankle", "r_ankle", "l_toe", "r_toe")]]
    return {lp.label: float(np.linalg.norm(ends - lp.tip, axis=1).min()) for lp in P.limbs if lp.label != "head"}


def test_real_frame_with_wrong_topology_raises():
    # arms 5 degrees from the torso: NSS finds six limbs on this frame (a hand's voxels fork)
    seq = S.synthesize(S.standing(arm_abduction_deg=5.0), VOXEL)
    res = nssjax.run(seq.frames[0].volume, nssjax.Config(retry_topology=False))
    assert res.n_limbs == 6 and res.posture is None
    with pytest.raises(TopologyNotFoundError, match=f"has {res.n_limbs} limb"):
        posture(res.skeleton, res.embedding.points)
    # by default the smallest side branch is pruned and the posture retried: it is right
    pruned = nssjax.run(seq.frames[0].volume)
    assert pruned.n_limbs == 5 and pruned.posture is not None
    assert any("not a human's 5 at 2" in w for w in pruned.warnings)
    assert max(_tip_errors(pruned.posture, seq.joints[0]).values()) < 2 * VOXEL


def test_a_ghost_limb_is_pruned_and_the_posture_matches_the_clean_body():
    """A visual-hull ghost (a 450 mm wedge sticking forward out of the chest) gives NSS a sixth
    limb; the posture, after pruning it, is the ghost-free body's."""
    from nssjax.synth.skeleton import joint_index

    J = S.standing().joints[0]
    caps = S.body_capsules(J)
    chest = J[joint_index("chest")]
    ghost = S.Capsules(
        np.vstack([caps.a, chest]), np.vstack([caps.b, chest + [0.0, -450.0, -135.0]]), np.r_[caps.radius, 30.0],
        np.r_[caps.label, len(caps.part_names)], (*caps.part_names, "ghost"),
    )  # fmt: skip
    clean = nssjax.run(S.voxelize_capsules(caps, VOXEL)[0]).posture
    res = nssjax.run(S.voxelize_capsules(ghost, VOXEL)[0])
    assert nssjax.run(S.voxelize_capsules(ghost, VOXEL)[0], nssjax.Config(retry_topology=False)).posture is None
    assert res.posture is not None and res.n_limbs == 5
    assert any("pruned 1 extra branch" in w for w in res.warnings)
    for label, err in _tip_errors(res.posture, J).items():
        assert err < 2 * VOXEL, label
    got, want = res.posture.joints, clean.joints
    for name in ("pelvis", "chest", "head"):
        assert np.linalg.norm(got[name] - want[name]) < 2 * VOXEL, name


def test_arms_against_the_upper_torso_leave_the_chest_at_the_neck(folded_arms):
    """Upper arms hanging against the torso, forearms folded in front: the arms' curves leave
    the torso well below the shoulders, so the chest's branching node sits low and the head's
    limb holds the upper torso. The chest goes back up to the neck, the head is the head, and
    the posture says the arms are not seen from the shoulder."""
    from nssjax.synth.skeleton import joint_index as ji

    J = folded_arms
    volume = S.synthesize_frame(J, VOXEL).volume
    res = nssjax.run(volume)
    P = res.posture
    assert P is not None and not P.arms_seen and P.arm_drop_mm > 100.0
    assert any("Posture.arms_seen is False" in w for w in res.warnings)
    assert np.linalg.norm(P.chest - J[ji("neck")]) < VOXEL  # measured 18 mm
    assert np.linalg.norm(P.head_centre - J[ji("head")]) < VOXEL  # measured 9 mm
    for label, err in _tip_errors(P, J).items():
        assert err < VOXEL, label  # the hands are seen
    sk, head = res.skeleton, P.limb("head")
    moved = [n for n in sk.limbs[head.limb].nodes if n not in head.nodes]
    assert len(moved) >= 2  # the head limb's upper-torso nodes ...
    assert np.all(P.point_body[np.isin(sk.point_node, moved)] == 0)  # ... are the torso's
    # the paper's chest: the arms' branching node
    low = posture(res.skeleton, res.embedding.points, PostureConfig(neck_chest=False))
    assert low.arms_seen
    assert np.linalg.norm(low.chest - J[ji("neck")]) > 100.0
    assert np.linalg.norm(low.head_centre - J[ji("head")]) > 50.0


def test_a_torso_collapsed_into_one_branching_node_still_gives_the_posture():
    """Arms hanging straight down against the torso (3 degrees out): the forearms leave it at
    the hips, and NSS's curve has all five limbs at one branching node (the torso is that node).
    The legs are the two longest limbs, the head is found among the rest, chest and pelvis come
    from the node's ends, and the arms are not seen from the shoulder."""
    from nssjax.synth.skeleton import joint_index as ji

    J = S.standing(arm_abduction_deg=3.0).joints[0]
    res = nssjax.run(S.synthesize_frame(J, VOXEL).volume, nssjax.Config(retry_topology=False))
    assert res.n_limbs == 5 and len(res.skeleton.branching) == 1
    assert any("meet at one branching node" in w for w in res.warnings)
    P = res.posture
    assert P is not None and not P.arms_seen
    assert np.linalg.norm(P.chest - J[ji("neck")]) < VOXEL  # measured 18 mm
    assert np.linalg.norm(P.head_centre - J[ji("head")]) < VOXEL  # measured 3 mm
    assert np.linalg.norm(P.pelvis - J[ji("pelvis")]) < 3 * VOXEL  # measured 41 mm (the node's bottom band)
    assert (P.chest - P.pelvis) @ (J[ji("neck")] - J[ji("pelvis")]) > 0
    tips = _tip_errors(P, J)
    for label in ("leg1", "leg2", "arm1", "arm2"):
        assert tips[label] < 2 * VOXEL, label  # ankles and hands
    legs = {P.limb(lab).limb for lab in ("leg1", "leg2")}
    longest = sorted(range(5), key=lambda k: -res.skeleton.limbs[k].length_mm)[:2]
    assert legs == set(longest)


def test_a_leg_s_torso_wide_leading_nodes_go_to_the_torso():
    from nssjax.kinematics.labelling import torso_in_leg as _torso_in_leg

    thigh = [80.0, 78.0, 79.0, 77.0, 80.0, 76.0, 78.0, 79.0]
    assert _torso_in_leg(dict(enumerate([181.0, 175.0, *thigh])), range(10)) == 2
    assert _torso_in_leg(dict(enumerate(thigh)), range(8)) == 0
    assert _torso_in_leg(dict(enumerate([120.0, *thigh])), range(9)) == 0  # 1.5x: a thigh's top, kept
    assert _torso_in_leg(dict(enumerate([181.0, 80.0, 79.0])), range(3)) == 0  # too short to tell


def test_the_head_is_the_widest_chest_limb_when_far_wider():
    """With the arms against the torso the head's limb (head and upper torso) can be longer than
    the forearms the arms' limbs are; it is still the widest by far."""
    from types import SimpleNamespace

    from nssjax.kinematics.labelling import head_limb as _head_limb
    from nssjax.kinematics.labelling import node_widths as _node_widths

    rng = np.random.default_rng(0)
    pts, pnode, limbs = [], [], []
    for k, (length, radius) in enumerate([(700.0, 150.0), (650.0, 40.0), (680.0, 45.0)]):
        nodes = list(range(10 * k, 10 * k + 10))
        for z, n in enumerate(nodes):
            r, a = radius * np.sqrt(rng.uniform(size=200)), rng.uniform(0, 2 * np.pi, 200)
            pts.append(np.c_[r * np.cos(a), r * np.sin(a), np.full(200, 70.0 * z)] + [1000.0 * k, 0, 0])
            pnode.append(np.full(200, n))
        limbs.append(SimpleNamespace(nodes=tuple(nodes), length_mm=length))
    pts, pnode = np.concatenate(pts), np.concatenate(pnode)
    curve = SimpleNamespace(limbs=limbs)
    width = dict(enumerate(_node_widths(pts, pnode, range(30))))
    assert _head_limb(curve, width, [0, 1, 2], 1.4) == 0  # 3.3 times wider
    assert _head_limb(curve, width, [0, 1, 2], 4.0) == 1  # not that much: the shortest
    limbs[0] = SimpleNamespace(nodes=limbs[0].nodes, length_mm=600.0)
    assert _head_limb(curve, width, [0, 1, 2], 4.0) == 0


def test_a_posture_without_a_human_s_proportions_is_refused(frames):
    """Limbs touching the body can join into five limbs at two nodes with the chest and the
    pelvis swapped; their posture's "legs" are arms or stubs. Such postures are refused."""
    from nssjax.kinematics.proportions import human_proportions as _human_proportions

    for key, (_, _, P) in frames.items():
        assert _human_proportions(P) is None, key

    def scaled(P, labels, f):
        limbs = tuple(
            dataclasses.replace(lp, bend=lp.root + f * (lp.bend - lp.root), tip=lp.root + f * (lp.tip - lp.root))
            if lp.label in labels else lp
            for lp in P.limbs
        )  # fmt: skip
        return dataclasses.replace(P, limbs=limbs)

    P = frames[("standing", 0)][2]
    short_legs = scaled(P, ("leg1",), 0.4)  # a leg shorter than the torso
    assert "not a human's" in _human_proportions(short_legs)
    stub_arm = scaled(P, ("arm2",), 0.1)  # an arm shorter than the head
    assert "the head must be the shortest part" in _human_proportions(stub_arm)
    assert _human_proportions(dataclasses.replace(stub_arm, arms_seen=False)) is None  # unseen: lengths not counted
    legs = sorted(lp.n_points for lp in P.limbs if lp.label.startswith("leg"))
    thick_arm = tuple(dataclasses.replace(lp, n_points=legs[0]) if lp.label == "arm1" else lp for lp in P.limbs)
    assert "more voxels than either arm" in _human_proportions(dataclasses.replace(P, limbs=thick_arm))


def _merged_thighs_frame(depth_mm: float):
    """The standing body with the gap between its thighs filled from the crotch ``depth_mm``
    down (what a few-camera visual hull does), and its joints."""
    from nssjax.synth.skeleton import joint_index as ji

    J = S.standing().joints[0]
    caps = S.body_capsules(J)
    hips = 0.5 * (J[ji("l_hip")] + J[ji("r_hip")])
    knees = 0.5 * (J[ji("l_knee")] + J[ji("r_knee")])
    down = (knees - hips) / np.linalg.norm(knees - hips)
    fill = S.Capsules(
        np.vstack([caps.a, hips]), np.vstack([caps.b, hips + depth_mm * down]), np.r_[caps.radius, 110.0],
        np.r_[caps.label, caps.label[caps.part_names.index("l_thigh")]], caps.part_names,
    )  # fmt: skip
    return J, S.voxelize_capsules(fill, VOXEL)[0]


def test_legs_that_part_below_the_hips_raise_the_pelvis():
    """Thighs merged for 300 mm below the hips (a 4-camera hull of the shared recording merges
    them for 150-250 mm): the legs part at mid-thigh, so the torso's curve runs on down and the
    legs come out shorter than it. The posture is kept, not refused: the pelvis is raised up the
    torso to a human's leg-to-torso ratio (Posture.hips_seen False), the chest, head and hands
    are as measured, and the torso and leg lengths are not reported as measurements."""
    from nssjax.kinematics.posture import frame_lengths
    from nssjax.kinematics.proportions import human_proportions
    from nssjax.synth.skeleton import joint_index as ji

    J, vol = _merged_thighs_frame(300.0)
    res = nssjax.run(vol)
    P = res.posture
    assert P is not None and not P.hips_seen, res.posture_error
    low = posture(res.skeleton, res.embedding.points, PostureConfig(merged_thighs=False))
    assert low.hips_seen and "not a human's" in human_proportions(low)  # what the rule refused before
    # the raised pelvis is nearer the true one than the fork of the legs is (measured 62 mm against
    # 290; the capsule body's curve has legs 1.96 x its torso, the prior is 1.63)
    assert np.linalg.norm(P.pelvis - J[ji("pelvis")]) < 0.5 * np.linalg.norm(low.pelvis - J[ji("pelvis")])
    assert np.linalg.norm(P.pelvis - J[ji("pelvis")]) < 4 * VOXEL
    assert np.linalg.norm(P.chest - low.chest) < 1e-9 and np.linalg.norm(P.chest - J[ji("neck")]) < 3 * VOXEL
    L = frame_lengths(P)
    assert np.isnan(L[0]) and np.all(np.isnan(L[4:])) and np.all(np.isfinite(L[1:4]))
    tips, tips_low = _tip_errors(P, J), _tip_errors(low, J)
    for label in ("arm1", "arm2"):
        assert tips[label] < 2 * VOXEL, label
    for label in ("leg1", "leg2"):  # 70-108 mm: the shorter leg curve's foot cut lands off the ankle, raised or not
        assert tips[label] == pytest.approx(tips_low[label]) and tips[label] < 5 * VOXEL, label
    # legs that part at the crotch: nothing raised
    clean = nssjax.run(S.synthesize_frame(J, VOXEL).volume).posture
    assert clean.hips_seen


def test_arms_shorter_than_the_head_are_not_seen_from_the_shoulder(frames):
    """An arm's curve shorter than the head is a forearm and hand (the upper arm against the
    body): the posture is kept with Posture.arms_seen False instead of refused."""
    res, _, P = frames[("standing", 0)]
    assert P.arms_seen
    tight = posture(res.skeleton, res.embedding.points, PostureConfig(min_arm_to_head=10.0))
    assert not tight.arms_seen
    from nssjax.kinematics.posture import frame_lengths

    assert np.all(np.isnan(frame_lengths(tight)[2:4]))


def test_a_merged_thigh_frame_is_posed_from_its_chest_like_the_clean_frame():
    """The sequence's model posed in a frame whose thighs merge (hips_seen False) hangs its torso
    from the measured chest: its chest is the frame's, and its joints are those the same model
    gets from the clean frame of the same pose (the pelvis placed by the prior is not used)."""
    from nssjax.kinematics.model import body_axes, joint_positions
    from nssjax.sequence.normalize import normalized_model
    from nssjax.sequence.pose import pose_model

    J, vol = _merged_thighs_frame(300.0)
    merged = nssjax.run(vol).posture
    clean = nssjax.run(S.synthesize_frame(J, VOXEL).volume).posture
    model, _ = normalized_model([clean, merged])  # the torso and legs from the clean frame alone
    assert model.lengths[0] == pytest.approx(np.linalg.norm(clean.chest - clean.pelvis))
    joints = {}
    for key, P in (("clean", clean), ("merged", merged)):
        root, G = pose_model(model, P)
        joints[key] = np.asarray(joint_positions(body_axes(model, root, G)))
        if key == "merged":
            chest = root + model.lengths[0] * G[0][:, 2]
            assert np.linalg.norm(chest - P.chest) < 1e-6
            assert np.linalg.norm(root - P.pelvis) > VOXEL  # not the prior's pelvis
    err = np.linalg.norm(joints["merged"] - joints["clean"], axis=1)
    assert np.median(err) < 2 * VOXEL and np.max(err) < 5 * VOXEL, err.round()


def test_head_and_arm_lengths_that_follow_the_pose_are_not_outliers(frames):
    """Arms held out move the chest node up (a shorter head) and show the whole arm (a longer
    one) against frames with the arms down; a sequence mixing both is not outliers, while a head
    merged with an arm (1.7 x) or a head stub (0.2 x) is, and so is a leg cut short (0.6 x)."""
    from nssjax.sequence import SequenceConfig
    from nssjax.sequence.normalize import outliers

    P = frames[("standing", 0)][2]

    def moved(P, head=1.0, arm=1.0, leg=1.0):
        c = P.chest
        limbs = []
        for lp in P.limbs:
            f = {"head": 1.0, "arm1": arm, "arm2": arm, "leg1": leg, "leg2": 1.0}[lp.label]
            bend, tip = lp.root + f * (lp.bend - lp.root), lp.root + f * (lp.tip - lp.root)
            limbs.append(dataclasses.replace(lp, bend=bend, tip=tip))
        return dataclasses.replace(P, limbs=tuple(limbs), head_centre=c + head * (P.head_centre - c))

    mixed = [moved(P)] * 4 + [moved(P, head=0.6, arm=1.5)] * 3
    assert outliers(mixed) == []
    assert outliers(mixed, SequenceConfig(reach_tolerance=0.35)) == [4, 5, 6]  # the single tolerance refused them
    assert outliers([*mixed, moved(P, head=1.7)]) == [7]
    assert outliers([*mixed, moved(P, head=0.2)]) == [7]
    assert outliers([*mixed, moved(P, leg=0.6)]) == [7]
