"""``pipeline.repose``: the posture stage redone on a frame's curve gives what a full run with the
same posture settings gives (NSS not redone), and leaves frames without a curve alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import nssjax
import nssjax.synth as S
from nssjax.errors import InvalidInputError
from nssjax.kinematics.settings import PostureConfig
from nssjax.pipeline import repose


@pytest.fixture(scope="module")
def waving():
    vol = S.synthesize(S.waving(n_frames=4), 50.0).volumes[1]
    return vol, nssjax.run(vol)


def _same(a, b):
    assert (a.posture is None) == (b.posture is None)
    assert a.posture_error == b.posture_error
    if a.posture is not None:
        np.testing.assert_array_equal(a.posture.segments, b.posture.segments)
        assert a.posture.arms_seen == b.posture.arms_seen


def test_repose_with_the_runs_own_settings_is_the_run(waving):
    _, r = waving
    assert r.posture is not None
    _same(repose(r, PostureConfig()), r)


@pytest.mark.parametrize(
    "change", [{"min_arm_to_head": 50.0}, {"min_bend_fraction": 0.6}, {"bend_threshold_deg": 40.0}]
)
def test_repose_equals_a_full_run_with_those_settings(waving, change):
    vol, r = waving
    pc = PostureConfig(**change)
    full = nssjax.run(vol, dataclasses.replace(nssjax.Config(), posture=pc))
    again = repose(r, pc)
    _same(again, full)
    if "min_arm_to_head" in change:  # no arm is 50 heads long: both say the arms are not seen
        assert r.posture.arms_seen and not again.posture.arms_seen
    else:  # the limbs split elsewhere than with the defaults (measured 38 and 158 mm)
        assert np.abs(np.asarray(again.posture.segments) - np.asarray(r.posture.segments)).max() > 10.0


def test_repose_leaves_a_frame_without_a_curve_and_refuses_other_arguments(waving):
    _, r = waving
    failed = dataclasses.replace(r, status=nssjax.Status.FAILED, skeleton=None, posture=None)
    assert repose(failed, PostureConfig()) is failed
    with pytest.raises(InvalidInputError, match="PostureConfig"):
        repose(r, {"min_arm_to_head": 0.5})
    with pytest.raises(InvalidInputError, match="Result"):
        repose(r.posture, PostureConfig())
