"""A sequence compiles a few times, not once per frame: frames are padded to size buckets."""

from __future__ import annotations

import collections

import jax

import nssjax
import nssjax.synth as S

_COUNTS: collections.Counter = collections.Counter()
_KEY = "/jax/core/compile/backend_compile_duration"
jax.monitoring.register_event_duration_secs_listener(lambda name, duration, **kw: _COUNTS.update([name]))


def test_a_sequence_compiles_a_few_times():
    seq = S.synthesize(S.walking(), 50.0, frames=range(0, 60, 3))  # 20 frames, 585-632 voxels
    per_frame = []
    for frame in seq.frames:
        before = _COUNTS[_KEY]
        res = nssjax.run(frame.volume)
        assert res.n_limbs == 5
        per_frame.append(_COUNTS[_KEY] - before)
    # the first frame compiles the kernels; a few more buckets appear; then nothing new
    assert sum(per_frame[1:]) <= 10, per_frame
    assert sum(per_frame[10:]) == 0, per_frame


def test_run_sequence_compiles_a_few_times():
    seq = S.synthesize(S.walking(), 50.0, frames=range(1, 60, 3))  # 20 frames, other sizes than above
    nssjax.run_sequence(seq.volumes[:2], fps=seq.fps / 3)  # warm: the kernels and forward kinematics
    before = _COUNTS[_KEY]
    motion = nssjax.run_sequence(seq.volumes, fps=seq.fps / 3)
    assert motion.n_frames == 20
    # a handful of new size buckets and one forward kinematics for T=20, never one per frame
    assert _COUNTS[_KEY] - before <= 4, _COUNTS[_KEY] - before
