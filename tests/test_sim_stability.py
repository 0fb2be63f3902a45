"""The simulated humanoid on real and generated motions: stable, continuous targets, falls reported.

Every shared clip drives both the fixed-base upper body and the floating full body stably for a
short stretch; a clip that sweeps a shoulder through the gimbal lock of every hinge order gives
continuous targets; hypothesis-generated motions of the canonical skeleton simulate stably; the
command line exits 1 with the reason when the full body falls, and refuses a zero-length run, an
output folder that is a file and a frame time that would need billions of physics steps.
"""

from __future__ import annotations

import dataclasses

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

mujoco = pytest.importorskip("mujoco")

from scipy.spatial.transform import Rotation, Slerp  # noqa: E402

from nssjax.cli import main  # noqa: E402
from nssjax.errors import InvalidInputError  # noqa: E402
from nssjax.io.bvh import BVH, read_bvh, write_bvh  # noqa: E402
from nssjax.kinematics.rotations import EULER_ORDERS, euler_to_matrix  # noqa: E402
from nssjax.sim import joint_motion_bvh, joint_targets, map_hierarchy, simulate  # noqa: E402
from nssjax.synth import standing, waving  # noqa: E402
from nssjax.synth.skeleton import JOINTS  # noqa: E402

SHARED = ["10_01.bvh", "131_01.bvh", "131_03.bvh", "fair1_jumping.bvh", "fair1_wave_hello.bvh", "fair1_zombie.bvh"]


@pytest.mark.parametrize("name", SHARED)
def test_shared_clips_simulate_stably_in_both_modes(shared_data, name):
    bvh = read_bvh(shared_data / "bvh" / name)
    for upper_body in (True, False):
        res = simulate(bvh, upper_body=upper_body, max_seconds=0.6)
        assert res.stable, (upper_body, res.message, res.unstable_at)
        assert np.all(np.isfinite(res.positions)) and len(res.times) == 301
        if upper_body:  # (the floating body has no balance controller: it falls, and then hits the floor)
            assert max(res.rms_deg.values()) < 20.0, res.rms_deg  # 10_01's fast arms: 14.5
        # the head pivots at the real neck: at the shoulders' height, above the torso's middle
        hum = res.humanoid
        torso, head = hum.segments[hum.index("torso")], hum.segments[hum.index("head")]
        shoulders = np.mean([s.origin for s in hum.segments if s.kind == "upper_arm"], axis=0)
        a, b = (np.asarray(p) for p in hum.segments[hum.index("torso")].capsule)
        axis = (b - a) / np.linalg.norm(b - a)  # along the trunk (the rest pose may lie along x)
        assert abs((np.asarray(head.origin) - shoulders) @ axis) < 0.06 * hum.stature_m  # not in mid-back
        assert torso.length > 0.2 * hum.stature_m


def _through_every_lock() -> np.ndarray:
    """(T, 3, 3): a shoulder rotation passing slowly (1 degree a frame) through the gimbal lock of
    each of the six hinge orders (middle angle 80 -> 100 degrees), slerped from one pass to the next."""
    parts = []
    for o in EULER_ORDERS:
        b = np.linspace(80.0, 100.0, 21)
        parts.append(euler_to_matrix(np.stack([np.full(21, 30.0), b, np.full(21, 60.0)], axis=1), o))
    seq = [parts[0]]
    for p in parts[1:]:
        sl = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([seq[-1][-1], p[0]])))
        seq += [sl(np.linspace(0.0, 1.0, 32)[1:-1]).as_matrix(), p]
    return np.concatenate(seq)


def _with_shoulder(R: np.ndarray) -> BVH:
    m = waving(n_frames=len(R), fps=30.0)
    lr = m.local_rotations.copy()
    lr[:, JOINTS.index("r_shoulder")] = R
    return joint_motion_bvh(dataclasses.replace(m, local_rotations=lr))


def test_targets_stay_continuous_through_gimbal_lock():
    R = _through_every_lock()
    step = np.degrees((Rotation.from_matrix(R[1:]).inv() * Rotation.from_matrix(R[:-1])).magnitude())
    bvh = _with_shoulder(R)
    hum = map_hierarchy(bvh, upper_body=True)
    tg = joint_targets(hum, bvh)
    jumps = np.degrees(np.abs(np.diff(tg.angles, axis=0)))
    assert jumps.max() <= 4.0 * step.max(), (jumps.max(), step.max())  # a per-frame Euler split jumps 60
    # and the targets are the motion: the hinges compose to each segment's rotation
    for k, i in enumerate(hum.actuated):
        q = np.degrees(tg.angles[:, 3 * k : 3 * k + 3])
        Rq = euler_to_matrix(q, hum.segments[i].hinges)
        err = np.degrees((Rotation.from_matrix(Rq).inv() * Rotation.from_matrix(tg.local_rotations[:, i])).magnitude())
        assert err.max() < 1.0 and np.median(err) < 1e-6, (hum.segments[i].name, err.max())
    res = simulate(bvh, upper_body=True, max_seconds=3.0)
    assert res.stable and res.rms_deg["r_arm_upper"] < 5.0, res.rms_deg


@settings(max_examples=3)
@given(seed=st.integers(0, 2**31 - 1), reach=st.floats(0.3, 2.5))
def test_generated_motions_simulate_stably(seed, reach):
    """Random keyframed rotations (up to ``reach`` rad from rest, 4 keys a second) on every joint."""
    rng = np.random.default_rng(seed)
    m = standing(n_frames=31, fps=30.0)
    J = len(JOINTS)
    keys = rng.normal(size=(5, J, 3))
    keys *= rng.uniform(0, reach, size=(5, J, 1)) / np.linalg.norm(keys, axis=-1, keepdims=True)
    keys[:, JOINTS.index("pelvis")] *= 0.2  # the root turns less
    t = np.linspace(0, 1, m.n_frames)
    lr = np.empty_like(m.local_rotations)
    for j in range(J):
        rot = Rotation.from_rotvec(keys[:, j]) * Rotation.from_matrix(
            np.broadcast_to(m.local_rotations[0, j], (5, 3, 3))
        )
        lr[:, j] = Slerp(np.linspace(0, 1, 5), rot)(t).as_matrix()
    bvh = joint_motion_bvh(dataclasses.replace(m, local_rotations=lr))
    for upper_body in (True, False):
        res = simulate(bvh, upper_body=upper_body, max_seconds=0.5)
        assert res.stable, (seed, reach, upper_body, res.message)
        assert np.all(np.isfinite(res.angles))


def test_cli_exits_1_and_says_why_when_the_full_body_falls(shared_data, tmp_path, capsys):
    walk = shared_data / "bvh" / "131_01.bvh"  # no balance controller: the walking body falls within a second
    res = simulate(walk, max_seconds=1.0)
    assert res.stable and res.upright is False and res.fell_at is not None and res.fell_at < 1.0 and res.fall
    assert not res.ok and "fell at" in res.report()
    code = main(["simulate", str(walk), "--out", str(tmp_path / "walk"), "--seconds", "1", "--no-plot", "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "fell at" in err and "torso" in err
    # a body that stays up exits 0
    src = tmp_path / "wave.bvh"
    write_bvh(src, joint_motion_bvh(waving(n_frames=30, fps=10.0)))
    assert main(["simulate", str(src), "--out", str(tmp_path / "wave"), "--seconds", "1", "--no-plot"]) == 0


def test_cli_refuses_zero_seconds_an_output_file_and_a_huge_frame_time(tmp_path, capsys):
    src = tmp_path / "wave.bvh"
    bvh = joint_motion_bvh(waving(n_frames=5, fps=10.0))
    write_bvh(src, bvh)
    assert main(["simulate", str(src), "--out", str(tmp_path / "o"), "--seconds", "0", "--upper-body"]) == 1
    assert "--seconds" in capsys.readouterr().err
    with pytest.raises(InvalidInputError, match="max_seconds"):
        simulate(bvh, upper_body=True, max_seconds=0.0)
    taken = tmp_path / "taken"
    taken.write_text("keep me")
    assert main(["simulate", str(src), "--out", str(taken), "--upper-body", "--no-plot"]) == 1
    assert "existing file" in capsys.readouterr().err and taken.read_text() == "keep me"
    slow = BVH(bvh.joints, 1e6, bvh.motion, None)
    with pytest.raises(InvalidInputError, match="physics steps"):
        simulate(slow, upper_body=True)
