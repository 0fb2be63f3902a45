"""The structural humanoid mapping of BVH hierarchies (nssjax.io.bvh_map), as synth.bvh_motion uses it.

Hand-built rigs in the conventions real files use (CMU MotionBuilder names with a zero-offset
``Neck`` in mid-back, CMU ASF/AMC names, a rest pose lying along X that the motion stands up),
the shared clips with their joint names erased (the mapping must come from structure), and bodies
that are not a human's (refused).
"""

from __future__ import annotations

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

import nssjax
from nssjax.io.bvh import BVH, bvh_forward_kinematics, bvh_from_rotations, read_bvh, write_bvh
from nssjax.io.bvh_map import map_humanoid, proportions_problem
from nssjax.kinematics.rotations import rotvec_to_matrix
from nssjax.synth.bvh_body import body_problem, bvh_motion, bvh_up_axis, map_bvh_joints
from nssjax.synth.skeleton import JOINTS

SHARED = ["10_01.bvh", "131_01.bvh", "131_03.bvh", "fair1_jumping.bvh", "fair1_wave_hello.bvh", "fair1_zombie.bvh"]


def _rig(spec, ends, T=12, root_rotation=None, root_height=17.0, swing=True, local=None) -> BVH:
    """A BVH from ``[(name, parent name, offset)]``: small arm and leg swings over ``T`` frames,
    the root turned by ``root_rotation`` (3x3) on every frame, joints of ``local`` (name -> 3x3)
    turned by theirs."""
    names = [n for n, _, _ in spec]
    parents = [-1 if p is None else names.index(p) for _, p, _ in spec]
    offsets = np.array([o for _, _, o in spec], dtype=float)
    R = np.broadcast_to(np.eye(3), (T, len(names), 3, 3)).copy()
    t = np.linspace(0, 1, T)
    if swing:
        for j, n in enumerate(names):
            low = n.lower()
            if any(k in low for k in ("forearm", "radius", "leftleg", "rightleg", "tibia")):
                R[:, j] = rotvec_to_matrix(np.outer(0.4 * np.sin(2 * np.pi * t), [1.0, 0, 0]))
    if root_rotation is not None:
        R[:, 0] = root_rotation @ R[:, 0]
    for name, M in (local or {}).items():
        R[:, names.index(name)] = M @ R[:, names.index(name)]
    root = np.tile([0.0, root_height, 0.0], (T, 1))
    return bvh_from_rotations(names, parents, offsets, root, R, 1 / 30, "ZXY", ends)


def _cmu_motionbuilder() -> BVH:
    """CMU's MotionBuilder-friendly hierarchy (offsets of subject 01, CMU units, Y up): ``Neck``
    at zero offset from ``Spine1`` in mid-back, the neck's base at ``Neck1``."""
    spec = [("Hips", None, (0, 0, 0))]
    for s, x in (("Left", 1), ("Right", -1)):
        L = s[0]
        spec += [
            (f"{L}HipJoint", "Hips", (0, 0, 0)), (f"{s}UpLeg", f"{L}HipJoint", (1.36 * x, -1.79, 0.83)),
            (f"{s}Leg", f"{s}UpLeg", (2.44 * x, -6.72, 0)), (f"{s}Foot", f"{s}Leg", (2.56 * x, -7.03, 0)),
            (f"{s}ToeBase", f"{s}Foot", (0.15 * x, -0.43, 2.07)),
        ]  # fmt: skip
    spec += [
        ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0.02, 2.06, -0.01)),
        ("Spine1", "Spine", (0.07, 2.07, 0.05)), ("Neck", "Spine1", (0, 0, 0)), ("Neck1", "Neck", (-0.05, 1.76, 0.02)),
        ("Head", "Neck1", (-0.05, 1.77, -0.04)),
    ]  # fmt: skip
    for s, x in (("Left", 1), ("Right", -1)):
        spec += [
            (f"{s}Shoulder", "Spine1", (0, 0, 0)), (f"{s}Arm", f"{s}Shoulder", (3.36 * x, 1.20, 0)),
            (f"{s}ForeArm", f"{s}Arm", (5.00 * x, 0, 0)), (f"{s}Hand", f"{s}ForeArm", (3.42 * x, 0, 0)),
            (f"{s}FingerBase", f"{s}Hand", (0.56 * x, 0, 0)), (f"{s}HandIndex1", f"{s}FingerBase", (0.45 * x, 0, 0)),
            (f"{s}HandThumb", f"{s}Hand", (0.4 * x, 0, 0.4)),
        ]  # fmt: skip
    ends = {"Head": (0, 1.6, 0), "LeftToeBase": (0, 0, 0.9), "RightToeBase": (0, 0, 0.9),
            "LeftHandIndex1": (0.4, 0, 0), "RightHandIndex1": (-0.4, 0, 0),
            "LeftHandThumb": (0.3, 0, 0.3), "RightHandThumb": (-0.3, 0, 0.3)}  # fmt: skip
    return _rig(spec, ends)


def _cmu_asf() -> BVH:
    """The joint names of CMU's own ASF/AMC skeleton (root, lowerback, upperback, thorax, lowerneck,
    upperneck, head, lclavicle, lhumerus, lradius, lwrist, lhand, lfemur, ltibia, lfoot, ltoes)."""
    spec = [("root", None, (0, 0, 0))]
    for s, x in (("l", 1), ("r", -1)):
        spec += [
            (f"{s}hipjoint", "root", (0, 0, 0)), (f"{s}femur", f"{s}hipjoint", (1.6 * x, -1.7, 0.8)),
            (f"{s}tibia", f"{s}femur", (2.5 * x, -6.9, 0)), (f"{s}foot", f"{s}tibia", (2.6 * x, -7.2, 0)),
            (f"{s}toes", f"{s}foot", (0.1 * x, -0.5, 2.1)),
        ]  # fmt: skip
    spec += [
        ("lowerback", "root", (0, 0, 0)), ("upperback", "lowerback", (0, 2.0, 0)),
        ("thorax", "upperback", (0, 2.0, 0)), ("lowerneck", "thorax", (0, 2.0, 0)),
        ("upperneck", "lowerneck", (0, 1.5, 0)), ("head", "upperneck", (0, 1.5, 0)),
    ]  # fmt: skip
    for s, x in (("l", 1), ("r", -1)):
        spec += [
            (f"{s}clavicle", "thorax", (0, 0, 0)), (f"{s}humerus", f"{s}clavicle", (3.3 * x, 1.9, 0)),
            (f"{s}radius", f"{s}humerus", (5.1 * x, 0, 0)), (f"{s}wrist", f"{s}radius", (3.4 * x, 0, 0)),
            (f"{s}hand", f"{s}wrist", (0.6 * x, 0, 0)), (f"{s}fingers", f"{s}hand", (0.5 * x, 0, 0)),
            (f"{s}thumb", f"{s}hand", (0.3 * x, 0, 0.4)),
        ]  # fmt: skip
    ends = {"head": (0, 1.8, 0), "ltoes": (0, 0, 0.8), "rtoes": (0, 0, 0.8), "lfingers": (0.7, 0, 0),
            "rfingers": (-0.7, 0, 0), "lthumb": (0.3, 0, 0.3), "rthumb": (-0.3, 0, 0.3)}  # fmt: skip
    return _rig(spec, ends)


def _x_along(legs_bent: bool = False) -> BVH:
    """A rest pose lying along +X (the spine along X, legs along -X, arms along +-Y), in cm, that
    the root's rotation (90 degrees about Z) stands upright along +Y on every frame. With
    ``legs_bent`` the rest pose's legs point along +Z (a lying L, its extent along X half a body)
    and the hips' rotations bring them down on every frame."""
    spec = [("Hips", None, (0, 0, 0)), ("Spine", "Hips", (12, 0, 0)), ("Chest", "Spine", (14, 0, 0)),
            ("Neck", "Chest", (22, 0, 0)), ("Head", "Neck", (10, 0, 0))]  # fmt: skip
    leg, shin, foot = ((0, 0, 42), (0, 0, 41), (14, 0, 8)) if legs_bent else ((-42, 0, 0), (-41, 0, 0), (-8, 0, 14))
    for s, y in (("Left", -1), ("Right", 1)):
        spec += [
            (f"{s}Collar", "Chest", (18, 4 * y, 0)), (f"{s}Arm", f"{s}Collar", (0, 14 * y, 0)),
            (f"{s}ForeArm", f"{s}Arm", (0, 28 * y, 0)), (f"{s}Hand", f"{s}ForeArm", (0, 25 * y, 0)),
            (f"{s}UpLeg", "Hips", (-6, 9 * y, 0)), (f"{s}Leg", f"{s}UpLeg", leg), (f"{s}Foot", f"{s}Leg", shin),
        ]  # fmt: skip
    ends = {"Head": (20, 0, 0), "LeftHand": (0, -18, 0), "RightHand": (0, 18, 0), "LeftFoot": foot,
            "RightFoot": foot}  # fmt: skip
    up = rotvec_to_matrix(np.array([0, 0, np.pi / 2]))  # +X -> +Y
    down = rotvec_to_matrix(np.array([0, -np.pi / 2, 0]))  # +Z -> -X
    local = {"LeftUpLeg": down, "RightUpLeg": down} if legs_bent else None
    return _rig(spec, ends, root_rotation=up, root_height=95.0, local=local)


def _check_places(m) -> None:
    """The canonical joints where a human's are, on every frame (Z up, mm)."""
    J, ix = m.joints, JOINTS.index
    z = J[..., 2]
    assert np.all(z[:, ix("head")] > z[:, ix("chest")]) and np.all(z[:, ix("chest")] > z[:, ix("pelvis")])
    assert np.all(z[:, ix("neck")] > z[:, ix("pelvis")]) and np.all(z[:, ix("head_top")] > z[:, ix("neck")])
    for s in "lr":
        shoulder_to = {j: np.linalg.norm(J[:, ix(f"{s}_{j}")] - J[:, ix(f"{s}_shoulder")], axis=1)
                       for j in ("elbow", "wrist", "hand_end")}  # fmt: skip
        assert np.all(shoulder_to["wrist"] > 0.6 * shoulder_to["elbow"])  # the hand at the arm's end
        assert np.all(shoulder_to["elbow"] > 150)
        assert np.all(z[:, ix(f"{s}_ankle")] < z[:, ix(f"{s}_knee")] + 50)
        # the neck at the shoulders' height, not in mid-back
        assert np.all(np.abs(z[:, ix("neck")] - z[:, ix(f"{s}_shoulder")]) < 0.08 * m.proportions.height_mm)
    assert body_problem(J) is None
    assert 1.4 * 1000 < np.median(z[:, ix("head_top")] - z[:, ix("l_ankle")]) < 1.9 * 1000


def test_cmu_motionbuilder_names_map_the_neck_at_the_real_neck():
    bvh = _cmu_motionbuilder()
    mapping = {c: bvh.joints[i].name for c, (i, _) in map_bvh_joints(bvh).items()}
    assert mapping["neck"] == "Neck1" and mapping["head"] == "Head" and mapping["pelvis"] == "Hips"
    assert mapping["l_shoulder"] == "LeftArm" and mapping["l_elbow"] == "LeftForeArm"
    assert mapping["l_wrist"] == "LeftHand"
    assert mapping["l_hip"] == "LeftUpLeg" and mapping["r_knee"] == "RightLeg" and mapping["r_ankle"] == "RightFoot"
    m = bvh_motion(bvh, fps=10.0)
    _check_places(m)
    ix = JOINTS.index
    torso = np.linalg.norm(m.joints[0, ix("neck")] - m.joints[0, ix("pelvis")])
    neck = np.linalg.norm(m.joints[0, ix("head")] - m.joints[0, ix("neck")])
    assert torso > 1.8 * neck  # not the malformed 270 mm torso under a 293 mm "neck"


def test_cmu_asf_names_map():
    bvh = _cmu_asf()
    mapping = {c: bvh.joints[i].name for c, (i, _) in map_bvh_joints(bvh).items()}
    expected = {
        "pelvis": "root", "neck": "lowerneck", "head": "head", "l_shoulder": "lhumerus", "l_elbow": "lradius",
        "l_wrist": "lwrist", "r_shoulder": "rhumerus", "r_elbow": "rradius", "r_wrist": "rwrist", "l_hip": "lfemur",
        "l_knee": "ltibia", "l_ankle": "lfoot", "r_hip": "rfemur", "r_knee": "rtibia", "r_ankle": "rfoot",
    }  # fmt: skip
    assert {k: mapping[k] for k in expected} == expected
    _check_places(bvh_motion(bvh, fps=10.0))


@pytest.mark.parametrize("legs_bent", [False, True])
def test_rest_pose_along_x_is_stood_up_by_the_motion(legs_bent):
    bvh = _x_along(legs_bent)
    assert bvh_up_axis(bvh) == 1  # the motion stands along +Y; the rest pose lies along X
    m = bvh_motion(bvh, fps=10.0, stature_mm=None)
    _check_places(m)
    assert 1500 < m.proportions.height_mm < 1900  # cm detected from the standing body, not 55 m
    np.testing.assert_allclose(np.linalg.norm(m.joints[:, JOINTS.index("l_knee")] - m.joints[:, JOINTS.index("l_hip")],
                                              axis=1), 420.0, rtol=1e-9)  # fmt: skip


def _anonymous(bvh: BVH) -> BVH:
    joints = tuple(type(j)(f"j{k}", j.parent, j.offset, j.channels, j.end_site) for k, j in enumerate(bvh.joints))
    return BVH(joints, bvh.frame_time, bvh.motion, None)


@pytest.mark.parametrize("name", SHARED)
def test_shared_clips_map_by_structure_without_names(shared_data, name):
    bvh = read_bvh(shared_data / "bvh" / name)
    named = map_bvh_joints(bvh)
    anonymous = map_bvh_joints(_anonymous(bvh))
    structural = [c for c in JOINTS if c not in ("chest", "head_top", "l_hand_end", "r_hand_end", "l_toe", "r_toe")]
    # the same joints without names (sides may swap: with no names, left is the rest pose's +x)
    swap = {c: c.replace("l_", "#").replace("r_", "l_").replace("#", "r_") for c in structural}
    same = all(anonymous[c] == named[c] for c in structural)
    swapped = all(anonymous[swap[c]] == named[c] for c in structural)
    assert same or swapped, {c: (bvh.names[named[c][0]], bvh.names[anonymous[c][0]]) for c in structural}
    hm = map_humanoid(bvh)
    assert proportions_problem(hm) is None
    fk = bvh_forward_kinematics(bvh, [0])
    # the head is the skull: its far end is farther from the pelvis than the neck is
    p = fk.positions[0]
    assert np.linalg.norm(p[hm.skull] - p[hm.pelvis]) > np.linalg.norm(p[hm.neck] - p[hm.pelvis])
    m = bvh_motion(_anonymous(bvh), fps=10.0, max_frames=8)
    J, ix = m.joints, JOINTS.index
    assert np.all(J[:, ix("head"), 2] > J[:, ix("neck"), 2]) and body_problem(J) is None


def _replace_offset(bvh: BVH, name: str, offset) -> BVH:
    joints = tuple(j if j.name != name else type(j)(j.name, j.parent, tuple(offset), j.channels, j.end_site)
                   for j in bvh.joints)  # fmt: skip
    return BVH(joints, bvh.frame_time, bvh.motion, None)


def test_bodies_that_are_not_a_humans_are_refused():
    mb = _cmu_motionbuilder()
    # a neck three times the torso
    long_neck = _replace_offset(mb, "Neck1", (0, 14.0, 0))
    with pytest.raises(nssjax.InvalidInputError, match="human's proportions.*torso"):
        bvh_motion(long_neck)
    # the head straight on the mid-back joint, the shoulders far above it: a neck from mid-back
    spec_bvh = _cmu_motionbuilder()
    joints = []
    for j in spec_bvh.joints:
        if j.name in ("LeftArm", "RightArm"):
            j = type(j)(j.name, j.parent, (j.offset[0], 4.0, 0.0), j.channels, j.end_site)
        if j.name == "Neck1":
            j = type(j)(j.name, j.parent, (0.0, 0.0, 0.0), j.channels, j.end_site)
        if j.name == "Head":
            j = type(j)(j.name, j.parent, (0.0, 3.0, 0.0), j.channels, j.end_site)
        joints.append(j)
    mid_back = BVH(tuple(joints), spec_bvh.frame_time, spec_bvh.motion, None)
    with pytest.raises(nssjax.InvalidInputError, match="human's proportions.*below the shoulders"):
        bvh_motion(mid_back)
    # stub legs
    stub = mb
    for name in ("LeftLeg", "RightLeg", "LeftFoot", "RightFoot"):
        stub = _replace_offset(stub, name, (0.0, -0.8, 0))
    with pytest.raises(nssjax.InvalidInputError, match="leg"):
        bvh_motion(stub)
    # canonical joints of a body with a torso shorter than its neck
    m = bvh_motion(mb, fps=10.0, max_frames=3)
    J = m.joints.copy()
    pelvis, head = J[:, JOINTS.index("pelvis")], J[:, JOINTS.index("head")]
    J[:, JOINTS.index("neck")] = pelvis + 0.1 * (head - pelvis)
    assert "neck" in body_problem(J)


def test_a_huge_frame_time_is_refused_before_allocating():
    bvh = _cmu_motionbuilder()
    slow = BVH(bvh.joints, 1e6, bvh.motion, None)
    with pytest.raises(nssjax.InvalidInputError, match="frames, more than"):
        bvh_motion(slow, fps=10.0)


def test_the_accuracy_harness_refuses_a_non_human_body(tmp_path):
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "experiments" / "eval_accuracy.py"
    spec = importlib.util.spec_from_file_location("eval_accuracy_mapping", script)
    harness = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(harness)
    bad, good = tmp_path / "long_neck.bvh", tmp_path / "cmu_mb.bvh"
    write_bvh(bad, _replace_offset(_cmu_motionbuilder(), "Neck1", (0, 14.0, 0)))
    write_bvh(good, _cmu_motionbuilder())
    args = harness.parser().parse_args(["--bvh", str(bad), str(good), "--max-frames", "3"])
    (b_name, b_motion, b_reason), (g_name, g_motion, g_reason) = harness.clips(args)
    assert b_motion is None and "human's proportions" in b_reason
    assert g_motion is not None and g_reason is None and g_motion.n_frames == 3


@pytest.mark.parametrize("rig", [_cmu_motionbuilder, _cmu_asf, _x_along])
def test_rigs_simulate_with_the_head_at_the_real_neck(rig):
    pytest.importorskip("mujoco")
    from nssjax.sim import simulate

    bvh = rig()
    for upper_body in (True, False):
        res = simulate(bvh, upper_body=upper_body, max_seconds=0.3)
        assert res.stable, res.message
        hum = res.humanoid
        shoulders = np.mean([s.origin for s in hum.segments if s.kind == "upper_arm"], axis=0)
        head = hum.segments[hum.index("head")]
        a, b = (np.asarray(p) for p in hum.segments[hum.index("torso")].capsule)
        axis = (b - a) / np.linalg.norm(b - a)  # along the trunk (the rest pose may lie along x)
        assert abs((np.asarray(head.origin) - shoulders) @ axis) < 0.035 * hum.stature_m  # not in mid-back
        assert 1.4 < hum.stature_m < 2.0
        if upper_body:
            assert max(res.rms_deg.values()) < 5.0, res.rms_deg


_UNITS = {"mm": 1.0, "cm": 10.0, "inch": 25.4, "m": 1000.0}


@settings(max_examples=6)
@given(
    seed=st.integers(0, 2**31 - 1),
    unit=st.sampled_from(sorted(_UNITS)),
    rest_axis=st.sampled_from(["x", "y", "z", "-x"]),
    named=st.booleans(),
)
def test_any_humanoid_maps_whatever_its_proportions_unit_up_and_names(seed, unit, rest_axis, named):
    """A Mixamo-like rig with every segment scaled by 0.75-1.25, in a random unit, its rest pose
    along a random axis (turned upright along +Y by the root's rotation), with or without names."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.75, 1.25, size=12)
    mm = 1.0 / _UNITS[unit]
    spec = [("Hips", None, (0, 0, 0)), ("Spine", "Hips", (0, 120 * f[0], 0)), ("Chest", "Spine", (0, 140 * f[0], 0)),
            ("Neck", "Chest", (0, 220 * f[1], 0)), ("Head", "Neck", (0, 100 * f[2], 0))]  # fmt: skip
    for s, x in (("Left", 1), ("Right", -1)):
        spec += [
            (f"{s}Shoulder", "Chest", (40 * x, 180 * f[1], 0)), (f"{s}Arm", f"{s}Shoulder", (140 * f[3] * x, 0, 0)),
            (f"{s}ForeArm", f"{s}Arm", (290 * f[4] * x, 0, 0)), (f"{s}Hand", f"{s}ForeArm", (250 * f[5] * x, 0, 0)),
            (f"{s}UpLeg", "Hips", (90 * f[6] * x, -60, 0)), (f"{s}Leg", f"{s}UpLeg", (0, -420 * f[7], 0)),
            (f"{s}Foot", f"{s}Leg", (0, -410 * f[8], 0)),
        ]  # fmt: skip
    ends = {"Head": (0, 200 * f[2], 0), "LeftHand": (180 * f[5], 0, 0), "RightHand": (-180 * f[5], 0, 0),
            "LeftFoot": (0, -60, 140 * f[9]), "RightFoot": (0, -60, 140 * f[9])}  # fmt: skip
    # the rest pose's up (+Y) turned to rest_axis; the root's rotation turns it back upright
    to_axis = {"x": [0, 0, -np.pi / 2], "y": [0, 0, 0], "z": [np.pi / 2, 0, 0], "-x": [0, 0, np.pi / 2]}[rest_axis]
    lay = rotvec_to_matrix(np.array(to_axis, dtype=float))
    spec = [(n, p, tuple(lay @ np.array(o, dtype=float) * mm)) for n, p, o in spec]
    ends = {k: tuple(lay @ np.array(v, dtype=float) * mm) for k, v in ends.items()}
    bvh = _rig(spec, ends, root_rotation=lay.T, root_height=950 * mm)
    if not named:
        bvh = _anonymous(bvh)
    assert bvh_up_axis(bvh) == 1
    m = bvh_motion(bvh, fps=10.0, stature_mm=None)
    assert np.isclose(m.proportions.height_mm, 1700, rtol=0.3)  # the unit was found
    _check_places(m)
    mapping = map_bvh_joints(bvh)
    knee = bvh.joints[mapping["l_knee"][0]]
    assert np.isclose(np.linalg.norm(knee.offset) / mm, 420 * f[7], rtol=1e-9)  # the thigh: LeftLeg's offset
