"""Every measured frame used (issue 27): a sequence whose every frame has its torso's curve
collapsed into one branching node (the arms hanging against the torso: five limbs at one node,
``Posture.torso_seen`` False) is posed from those frames, not by the proportional model, and
scores within 1.5x of the same motion with the arms held out (a torso of its own in every frame).
(With ``SequenceConfig(collapsed_torso=False)``, the setting before, nothing is measured here and
the proportional model is fitted into every frame.)"""

from __future__ import annotations

import numpy as np
import pytest

import nssjax
import nssjax.synth as S
from nssjax.errors import InvalidInputError
from nssjax.evaluation import score_motion
from nssjax.kinematics.rotations import rotvec_to_matrix
from nssjax.sequence import SequenceConfig
from nssjax.synth.skeleton import JOINTS

T, FPS = 4, 5.0


def _rot(axis: int, deg) -> np.ndarray:
    v = np.zeros((len(deg), 3))
    v[:, axis] = np.radians(deg)
    return rotvec_to_matrix(v)


def sway(arm_deg: float) -> S.JointMotion:
    """The body steps along -Y, its arms held ``arm_deg`` out from the torso and swinging
    +-10 degrees forwards and backwards, the legs 5 degrees apart."""
    t = np.arange(T) / FPS
    R = np.broadcast_to(np.eye(3), (T, len(JOINTS), 3, 3)).copy()
    ix = JOINTS.index
    a, g, sw = np.full(T, arm_deg), np.full(T, 5.0), 10.0 * np.sin(2 * np.pi * t / 1.6)
    R[:, ix("l_shoulder")], R[:, ix("r_shoulder")] = _rot(1, -a) @ _rot(0, sw), _rot(1, a) @ _rot(0, -sw)
    R[:, ix("l_hip")], R[:, ix("r_hip")] = _rot(1, -g), _rot(1, g)
    R[:, ix("l_ankle")], R[:, ix("r_ankle")] = _rot(1, g), _rot(1, -g)
    root = np.zeros((T, 3))
    root[:, 1] = -300.0 * t
    return S.JointMotion(f"sway{arm_deg:g}", FPS, S.pose_joints(R, root), S.Proportions(), R)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for arm in (3.0, 30.0):
        seq = S.synthesize(sway(arm), 50.0)
        out[arm] = seq, nssjax.run_sequence(seq.volumes, fps=FPS)
    return out


def test_a_sequence_of_collapsed_torsos_is_posed_from_its_frames(runs):
    seq, motion = runs[3.0]
    assert all(P is not None and not P.torso_seen for P in (r.posture for r in motion.results))
    assert all(P is not None for P in motion.postures)  # every frame a measurement
    assert not any("proportional" in w for w in motion.warnings)
    assert not any("proportional" in (r or "") for r in motion.reasons)
    assert all("collapsed into one branching node" in r for r in motion.reasons)
    normal_seq, normal = runs[30.0]
    assert all(P is not None and P.torso_seen for P in normal.postures)
    err = score_motion(motion.joints, seq.joints).target_error_mm()
    ref = score_motion(normal.joints, normal_seq.joints).target_error_mm()
    assert err <= 1.5 * ref, (err, ref)  # measured 27.4 and 31.0 mm (72.6 with the arms of the parts seen)
    # the arms, never seen from the shoulder, are a human's proportions of the measured body
    assert any("a human's proportions" in w for w in motion.warnings)


def test_collapsed_torso_setting_is_checked():
    for bad in ("yes", 1, None):
        with pytest.raises(InvalidInputError, match="collapsed_torso"):
            SequenceConfig(collapsed_torso=bad)
    assert SequenceConfig().collapsed_torso == "auto"
