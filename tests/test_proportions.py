"""Bodies of randomized proportions (``synth.proportions``, issue 27): the draws stay in their
ranges, a motion put on such a body keeps its bone directions with the body's lengths, and the
posture stage and the sequence pass hold on a seeded sample of them (50 mm, few frames)."""

from __future__ import annotations

import numpy as np
import pytest

import nssjax
import nssjax.synth as S
from nssjax.errors import InvalidInputError
from nssjax.evaluation import score_motion
from nssjax.synth.bvh_body import body_problem
from nssjax.synth.skeleton import JOINT_PARENTS, JOINTS, Proportions

IX = JOINTS.index
BONES = [(JOINTS.index(p), j) for j, (c, p) in enumerate(JOINT_PARENTS.items()) if p is not None]


def _segments(p: Proportions) -> dict[str, float]:
    """Segment lengths of a body (fractions of height_mm), written out apart from the module."""
    return {
        "ankle": p.ankle_z, "shin": p.knee_z - p.ankle_z, "thigh": p.hip_z - p.knee_z,
        "hip_to_pelvis": p.pelvis_z - p.hip_z, "lower_torso": p.chest_z - p.pelvis_z,
        "upper_torso": p.neck_z - p.chest_z, "neck": p.head_z - p.neck_z,
        **{n: getattr(p, n) for n in ("shoulder_half_width", "hip_half_width", "torso_half_spacing", "upper_arm",
                                      "forearm", "hand", "foot", "r_head")},
    }  # fmt: skip


RADII = ("r_neck", "r_torso", "r_shoulder_girdle", "r_upper_arm", "r_forearm", "r_hand", "r_thigh", "r_shin", "r_foot")


def test_random_proportions_stay_in_their_ranges():
    base = Proportions()
    b_frac = _segments(base)
    b_stature = (base.head_z + base.r_head) * base.height_mm
    statures, ratios = [], []
    for seed in range(40):
        p = S.random_proportions(seed)
        assert p == S.random_proportions(seed)  # seeded
        stature = float(S.rest_joints(p)[:, 2].max())  # the head's top, from the joints themselves
        assert S.stature_of(p) == pytest.approx(stature)
        assert 1100.0 <= stature <= 2000.0
        statures.append(stature)
        # each segment's share of the body against the built-in body's: within +-25% before the
        # body is scaled to its stature (fractions of height_mm, which the stature sets)
        r = np.array([_segments(p)[k] / b_frac[k] for k in b_frac])
        assert np.all(r >= 0.75 - 1e-9) and np.all(r <= 1.25 + 1e-9), r
        ratios.append(r)
        for name in RADII:  # radii: within +-30% of the built-in body's fraction
            assert 0.7 - 1e-9 <= getattr(p, name) / getattr(base, name) <= 1.3 + 1e-9
    R = np.array(ratios)
    assert np.ptp(statures) > 500.0  # children and tall adults both drawn
    assert np.all(R.std(axis=0) > 0.05)  # every segment varies on its own
    assert S.random_proportions(1) != S.random_proportions(2)
    p = S.random_proportions(5, length_spread=0.0, radius_spread=0.0, stature_mm=(1750.0, 1750.0))
    assert S.stature_of(p) == pytest.approx(1750.0)
    for k, v in _segments(p).items():  # no spread: the built-in body at its stature
        assert v * p.height_mm == pytest.approx(b_frac[k] * base.height_mm * 1750.0 / b_stature)
    with pytest.raises(InvalidInputError, match="seed"):
        S.random_proportions(-1)
    with pytest.raises(InvalidInputError, match="length_spread"):
        S.random_proportions(0, length_spread=1.5)


def test_a_motion_on_a_random_body_keeps_its_directions_with_the_bodys_lengths():
    m = S.jumping_jacks(n_frames=7, fps=5.0)
    for seed in (0, 3):
        p = S.random_proportions(seed)
        r = S.with_proportions(m, p)
        rest = S.rest_joints(p)
        assert r.joints.shape == m.joints.shape and r.proportions is p
        for par, j in BONES:
            d_new, d_old = r.joints[:, j] - r.joints[:, par], m.joints[:, j] - m.joints[:, par]
            np.testing.assert_allclose(np.linalg.norm(d_new, axis=1), np.linalg.norm(rest[j] - rest[par]), rtol=1e-9)
            cos = np.sum(d_new * d_old, axis=1) / np.linalg.norm(d_new, axis=1) / np.linalg.norm(d_old, axis=1)
            np.testing.assert_allclose(cos, 1.0, atol=1e-9)
        feet = r.joints[:, [IX("l_ankle"), IX("r_ankle"), IX("l_toe"), IX("r_toe")], 2]
        assert feet.min() == pytest.approx(p.radius("foot"))
        assert body_problem(r.joints) is None
    named = S.random_bodies([m, S.waving(n_frames=3)], 3, seed=10)
    assert [x.name for x in named] == ["jumping_jacks~body10", "waving~body11", "jumping_jacks~body12"]
    assert named[1].proportions == S.random_proportions(11)


SAMPLE = (3, 6, 9)  # a seeded sample: statures 1199, 1961 and 1157 mm


@pytest.fixture(scope="module")
def standing_bodies():
    out = []
    for seed in SAMPLE:
        p = S.random_proportions(seed)
        J = S.with_proportions(S.standing(), p).joints[0]
        out.append((p, J, nssjax.run(S.synthesize_frame(J, 50.0, prop=p).volume, throw=False)))
    return out


def test_the_posture_stage_holds_on_random_bodies(standing_bodies):
    """A standing body of any of the sample's proportions gives a posture of its own whose head,
    torso and leg lengths are the body's within two voxels (50 mm)."""
    for p, J, res in standing_bodies:
        assert res.posture is not None, (S.stature_of(p), res.posture_error)
        P = res.posture
        torso = np.linalg.norm(J[IX("neck")] - J[IX("pelvis")])
        assert abs(np.linalg.norm(P.chest - P.pelvis) - torso) < 100.0, (S.stature_of(p), P.chest, P.pelvis)
        leg = np.linalg.norm(J[IX("l_ankle")] - J[IX("l_hip")])
        for lab in ("leg1", "leg2"):
            assert abs(np.linalg.norm(P.limb(lab).tip - P.limb(lab).root) - leg) < 100.0
        assert np.linalg.norm(P.head_centre - J[IX("head")]) < 100.0


def test_the_sequence_pass_holds_on_random_bodies():
    """A short jumping-jacks clip on two bodies of the sample: every frame posed, the model's
    torso the body's within two voxels, MPJPE within two voxels (50 mm)."""
    for seed in SAMPLE[:2]:
        p = S.random_proportions(seed)
        m = S.with_proportions(S.jumping_jacks(n_frames=5, fps=5.0), p)
        seq = S.synthesize(m, 50.0)
        motion = nssjax.run_sequence(seq.volumes, fps=5.0)
        assert np.all(np.isfinite(motion.joints))
        torso = float(np.median(np.linalg.norm(seq.joints[:, IX("neck")] - seq.joints[:, IX("pelvis")], axis=1)))
        assert abs(motion.model.lengths[0] - torso) < 100.0, (seed, motion.model.lengths[0], torso)
        err = score_motion(motion.joints, seq.joints).target_error_mm()
        assert err < 100.0, (seed, S.stature_of(p), err)
