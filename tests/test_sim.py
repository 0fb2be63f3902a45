"""nssjax.sim: MJCF from BVH hierarchies, driving the MuJoCo humanoid, reports and the CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from nssjax.cli import main  # noqa: E402
from nssjax.errors import InvalidInputError  # noqa: E402
from nssjax.io.bvh import BVH, bvh_forward_kinematics, bvh_from_rotations, read_bvh, write_bvh  # noqa: E402
from nssjax.sim import (  # noqa: E402
    DENSITY,
    SimSettings,
    build_mjcf,
    capsule_mass,
    joint_motion_bvh,
    joint_targets,
    load_model,
    map_hierarchy,
    simulate,
)
from nssjax.synth import waving  # noqa: E402


@pytest.fixture(scope="module")
def wave_bvh() -> BVH:
    return joint_motion_bvh(waving(n_frames=30, fps=10.0))


@pytest.mark.parametrize("upper_body", [True, False])
def test_mjcf_loads_with_masses_and_lengths_of_the_model(wave_bvh, upper_body):
    hum = map_hierarchy(wave_bvh, upper_body=upper_body)
    model = load_model(build_mjcf(hum))
    names = [s.name for s in hum.segments]
    expected = {"pelvis", "torso", "head", "l_arm_upper", "l_arm_lower", "r_arm_upper", "r_arm_lower"}
    if not upper_body:
        expected |= {"l_leg_upper", "l_leg_lower", "r_leg_upper", "r_leg_lower"}
    assert set(names) == expected
    # waist, head, four arm links (+ four leg links), three hinges each; two actuators per hinge
    assert model.njnt == 3 * (len(names) - 1) + (0 if upper_body else 1)
    assert model.nu == 2 * 3 * (len(names) - 1)
    assert model.nv == 3 * (len(names) - 1) + (0 if upper_body else 6)
    for seg in hum.segments:
        body = model.body(seg.name)
        r, L = seg.radius, seg.length
        volume = math.pi * r * r * L + 4.0 / 3.0 * math.pi * r**3
        assert body.mass[0] == pytest.approx(DENSITY * volume, rel=1e-6)
        assert body.mass[0] == pytest.approx(capsule_mass(seg), rel=1e-6)
        geom = model.geom(seg.name)
        assert geom.size[0] == pytest.approx(r, rel=1e-5)
        assert 2 * geom.size[1] == pytest.approx(L, rel=1e-5)  # capsule half-length
    # lengths are the BVH's bones (mm file, metres model)
    bone = {
        "l_arm_upper": "l_elbow", "l_arm_lower": "l_wrist", "r_arm_upper": "r_elbow", "r_arm_lower": "r_wrist",
    }  # fmt: skip
    if not upper_body:
        bone |= {"l_leg_upper": "l_knee", "l_leg_lower": "l_ankle", "r_leg_upper": "r_knee", "r_leg_lower": "r_ankle"}
    for seg_name, joint in bone.items():
        offset = np.linalg.norm(wave_bvh.joints[wave_bvh.index(joint)].offset) / 1000.0
        assert hum.segments[hum.index(seg_name)].length == pytest.approx(offset, rel=1e-9)
    total = sum(model.body_mass)
    assert (45.0 if upper_body else 60.0) < total < 95.0  # a plausible 1.75 m adult (upper body without legs)


def test_hinges_at_the_target_angles_reproduce_the_bvh_rotations(wave_bvh):
    hum = map_hierarchy(wave_bvh)
    model = load_model(build_mjcf(hum))
    data = mujoco.MjData(model)
    tg = joint_targets(hum, wave_bvh)
    fk = bvh_forward_kinematics(wave_bvh)
    C = hum.to_model
    for k in (0, 12, 29):
        data.qpos[:3], data.qpos[3:7] = tg.root_position[k], tg.root_quaternion[k]
        for name, q in zip(hum.hinge_names(), tg.angles[k], strict=True):
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = q
        mujoco.mj_kinematics(model, data)
        for seg in hum.segments:
            R = data.xmat[model.body(seg.name).id].reshape(3, 3)
            np.testing.assert_allclose(R, C @ fk.rotations[k, seg.driver] @ C.T, atol=1e-9)
            if seg.kind in ("upper_arm", "forearm", "thigh", "shin"):  # no collapsed joints above them
                p = C @ fk.positions[k, seg.driver] * hum.scale + hum.shift
                np.testing.assert_allclose(data.xpos[model.body(seg.name).id], p, atol=1e-9)


def test_upper_body_tracks_a_synthetic_wave_within_5_degrees(wave_bvh):
    res = simulate(wave_bvh, upper_body=True)
    assert res.stable and res.message == "ok"
    assert res.times[-1] == pytest.approx(2.9)
    assert len(res.times) == 1451  # every 2 ms physics step of the 2.9 s clip
    rms = res.rms_deg
    assert set(rms) == {"torso", "head", "l_arm_upper", "l_arm_lower", "r_arm_upper", "r_arm_lower"}
    assert max(rms.values()) <= 5.0, rms
    # the waving forearm really moves (a still arm does not pass): the elbow swings about 55 degrees
    elbow = [i for i, h in enumerate(res.hinge_names) if h.startswith("r_arm_lower")]
    assert np.ptp(np.degrees(res.angles[:, elbow]), axis=0).max() > 40.0
    np.testing.assert_allclose(res.positions[:, 0], res.target_positions[:, 0], atol=1e-12)  # fixed base
    assert np.abs(res.positions - res.target_positions).max() < 0.03  # m, every segment origin


def test_floating_body_reports_stability_and_upright(wave_bvh):
    res = simulate(wave_bvh, upper_body=False, max_seconds=1.0)
    assert res.stable and res.upright is not None and res.max_tilt_deg is not None
    assert res.humanoid.floating and len(res.joint_names) == 10
    assert res.upright == (res.max_tilt_deg <= 45.0)
    lines = res.report().splitlines()
    assert lines[1].startswith("torso") and "upright" in lines[-1]


def test_a_blow_up_is_reported_as_unstable_not_raised(wave_bvh):
    settings = SimSettings()
    object.__setattr__(settings, "frequency_hz", 3000.0)  # far beyond what 2 ms steps can integrate
    res = simulate(wave_bvh, upper_body=True, settings=settings)
    assert not res.stable and res.unstable_at is not None and res.unstable_at < res.times[-1] + 1.0
    assert len(res.times) < 1451 and np.all(np.isfinite(res.angles))
    assert "UNSTABLE" in res.report()


def test_settings_are_validated():
    with pytest.raises(InvalidInputError, match="timestep"):
        SimSettings(timestep=-1.0)
    with pytest.raises(InvalidInputError, match="too stiff"):
        SimSettings(frequency_hz=200.0)


def _nssjax_style_bvh(T: int = 5) -> BVH:
    """The hierarchy of nssjax's own BVH: a torso root with a head and four two-link limbs,
    offsets in the torso frame, no side names."""
    names = ["Torso", "Head", "Arm1", "ForeArm1", "Arm2", "ForeArm2", "Leg1", "Shin1", "Leg2", "Shin2"]
    parents = [-1, 0, 0, 2, 0, 4, 0, 6, 0, 8]
    offsets = [
        [0, 0, 0], [0, 0, 480], [200, 0, 450], [0, 0, 300], [-200, 0, 450], [0, 0, 300],
        [90, 0, -30], [0, 0, 420], [-90, 0, -30], [0, 0, 420],
    ]  # fmt: skip
    ends = {"Head": (0, 0, 250), "ForeArm1": (0, 0, 400), "ForeArm2": (0, 0, 400), "Shin1": (0, 0, 450),
            "Shin2": (0, 0, 450)}  # fmt: skip
    R = np.broadcast_to(np.eye(3), (T, 10, 3, 3)).copy()
    flip = np.diag([1.0, -1.0, -1.0])  # limbs hang down: arms and legs rotated 180 degrees about X
    for j in (2, 4, 6, 8):
        R[:, j] = flip
    root = np.tile([0.0, 0.0, 1000.0], (T, 1))
    return bvh_from_rotations(names, parents, np.array(offsets, float), root, R, 0.1, "ZXY", ends)


def test_nssjax_style_hierarchy_maps_by_structure():
    bvh = _nssjax_style_bvh()
    hum = map_hierarchy(bvh)
    drivers = {s.name: bvh.joints[s.driver].name for s in hum.segments}
    assert drivers["head"] == "Head" and drivers["pelvis"] == "Torso" and drivers["torso"] == "Torso"
    assert {drivers["arm1_upper"], drivers["arm2_upper"]} == {"Arm1", "Arm2"}
    assert {drivers["leg1_lower"], drivers["leg2_lower"]} == {"Shin1", "Shin2"}
    assert hum.segments[hum.index("torso")].hinges == ""  # one rigid torso: no waist joint
    assert hum.segments[hum.index("arm1_lower")].length == pytest.approx(0.4)
    assert hum.scale == pytest.approx(0.001)  # mm
    res = simulate(bvh, max_seconds=0.2)
    assert res.stable


def test_unmappable_hierarchies_raise_clear_errors(tmp_path):
    chain = bvh_from_rotations(
        ["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 0, 500], [0, 0, 500.0]]), np.zeros((2, 3)),
        np.broadcast_to(np.eye(3), (2, 3, 3, 3)), 0.1, end_sites={"c": (0, 0, 300)},
    )  # fmt: skip
    with pytest.raises(InvalidInputError, match="pelvis branch"):
        map_hierarchy(chain)
    # an upper body alone: fine as the fixed-base upper body, an error for the full body
    full = _nssjax_style_bvh()
    upper = BVH(full.joints[:6], full.frame_time, full.motion[:, : 6 + 3 * 5])  # torso, head, two arms
    assert upper.names == ["Torso", "Head", "Arm1", "ForeArm1", "Arm2", "ForeArm2"]
    hum = map_hierarchy(upper, upper_body=True)
    assert hum.n_hinges == 3 * 5
    with pytest.raises(InvalidInputError, match="no legs"):
        map_hierarchy(upper)
    path = tmp_path / "chain.bvh"
    write_bvh(path, chain)
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 1


def test_cli_writes_model_trajectory_and_picture(tmp_path, wave_bvh, capsys):
    src = tmp_path / "wave.bvh"
    write_bvh(src, wave_bvh)
    out = tmp_path / "sim"
    assert main(["simulate", str(src), "--out", str(out), "--upper-body", "--seconds", "1.0"]) == 0
    printed = capsys.readouterr().out
    assert "r_arm_lower" in printed and "stable" in printed
    model = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    assert model.nu == 36
    with np.load(out / "trajectory.npz") as z:
        assert z["angles"].shape == z["target_angles"].shape == (501, 18)
        assert z["positions"].shape == (501, 7, 3) and bool(z["stable"])
        assert list(z["joint_names"])[0] == "torso" and np.all(z["rms_deg"] < 5.0)
    assert (out / "tracking.png").stat().st_size > 10_000


# --- real motion capture -------------------------------------------------------------------

REAL = {
    "fair1_wave_hello.bvh": ("LeftArm", "LeftForeArm", "LeftUpLeg", "LeftLeg", "Head"),
    "131_01.bvh": ("LeftShoulder", "LeftElbow", "LeftHip", "LeftKnee", "Head"),
    "10_01.bvh": ("lShldr", "lForeArm", "lThigh", "lShin", "head"),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_hierarchies_map_onto_the_humanoid(shared_data, name):
    bvh = read_bvh(shared_data / "bvh" / name)
    hum = map_hierarchy(bvh)
    drivers = {s.name: bvh.joints[s.driver].name for s in hum.segments}
    upper, lower, thigh, shin, head = REAL[name]
    assert drivers["l_arm_upper"] == upper and drivers["l_arm_lower"] == lower
    assert drivers["l_leg_upper"] == thigh and drivers["l_leg_lower"] == shin
    assert drivers["head"] == head
    assert drivers["r_arm_upper"] == upper.replace("Left", "Right").replace("lS", "rS")
    assert 1.3 < hum.stature_m < 2.1
    model = load_model(build_mjcf(hum))
    assert 30.0 < sum(model.body_mass) < 110.0


def test_real_wave_drives_the_upper_body_stably(shared_data):
    res = simulate(shared_data / "bvh" / "fair1_wave_hello.bvh", upper_body=True, max_seconds=1.5)
    assert res.stable
    assert max(res.rms_deg.values()) < 5.0, res.rms_deg


# --- the motion nssjax recovers from a synthetic sequence ----------------------------------


@pytest.mark.slow
def test_motion_recovered_by_nssjax_drives_the_humanoid_stably_for_the_whole_clip():
    import nssjax
    import nssjax.synth as S

    seq = S.synthesize(S.waving(n_frames=20), 50.0)
    motion = nssjax.run_sequence([f.volume for f in seq.frames], fps=seq.fps)
    for upper_body in (True, False):
        res = simulate(motion, upper_body=upper_body)
        assert res.stable, res.message
        assert res.times[-1] == pytest.approx(19 / seq.fps)  # the whole clip, every 2 ms step
        assert len(res.times) == 951 and np.all(np.isfinite(res.positions))
        assert {"head", "l_arm_upper", "l_arm_lower", "r_arm_upper", "r_arm_lower"} <= set(res.joint_names)
        if upper_body:  # recovered angles are noisier than the synthetic ones, but still tracked closely
            assert max(res.rms_deg.values()) <= 5.0, res.rms_deg
