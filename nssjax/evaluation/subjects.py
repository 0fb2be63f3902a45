"""Scores of multi-subject tracking (``nssjax.sequence.subjects``) against a synthetic scene's truth.

Every ground-truth subject of a :class:`~nssjax.synth.scenes.Scene` is matched, frame by frame, to
the tracked subject holding most of its voxels. An *identity switch* is a frame where that tracked
subject differs from the one of the subject's previous frame in the box (so a subject that leaves
and comes back under a new identity counts one); a *merge* is a frame where two ground-truth
subjects match one tracked subject. The *split accuracy* of a frame is the share of the subjects'
own voxels (voxels inside two bodies at once left out) that went to the tracked subject matched to
their owner over the whole scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..errors import InvalidInputError
from ..sequence.subjects import Subjects, Tracking
from ..synth.scenes import Scene
from .motion import MotionScore, score_motion

__all__ = ["TrackingScore", "score_subject_motions", "score_tracking"]


@dataclass(frozen=True, eq=False)
class TrackingScore:
    """``match[s, t]``: the tracked subject with most of ground-truth subject s's voxels in frame t
    (-1: absent or none); ``owner_of[s]``: the tracked subject matched to s over the scene (-1: none);
    ``switches[s]``, ``merges``: counts (module docstring); ``split_accuracy[t]``: per frame (NaN for
    a frame without subject voxels)."""

    match: Int[np.ndarray, "S T"]
    owner_of: Int[np.ndarray, " S"]
    switches: Int[np.ndarray, " S"]
    merges: int
    split_accuracy: Float[np.ndarray, " T"]

    @property
    def identity_switches(self) -> int:
        return int(self.switches.sum())


def score_tracking(tracking: Tracking, scene: Scene) -> TrackingScore:
    """Identity switches, merges and split accuracy of ``tracking`` (of ``scene.volumes``)."""
    if tracking.n_frames != scene.n_frames:
        raise InvalidInputError(f"the tracking has {tracking.n_frames} frames, the scene {scene.n_frames}")
    S, T = scene.n_subjects, scene.n_frames
    n_tr = max(tracking.n_subjects, 1)
    votes = np.zeros((S, n_tr), dtype=np.int64)
    match = np.full((S, T), -1, dtype=np.int64)
    owners = [scene.subject_owners(t) for t in range(T)]
    for t in range(T):
        a, o = tracking.assignment[t], owners[t]
        for s in range(S):
            got = a[(o == s) & (a >= 0)]
            if len(got):
                c = np.bincount(got, minlength=n_tr)
                match[s, t] = int(np.argmax(c))
                votes[s] += c
    owner_of = np.where(votes.sum(axis=1) > 0, np.argmax(votes, axis=1), -1)
    switches = np.zeros(S, dtype=np.int64)
    for s in range(S):
        seen = match[s][match[s] >= 0]
        switches[s] = int(np.count_nonzero(np.diff(seen) != 0))
    merges = sum(
        int(len(m) != len(set(m))) for m in ([int(x) for x in match[:, t] if x >= 0] for t in range(T))
    )  # fmt: skip
    acc = np.full(T, np.nan)
    for t in range(T):
        o, a = owners[t], tracking.assignment[t]
        own = o >= 0
        if own.any():
            acc[t] = float(np.mean(a[own] == owner_of[o[own]]))
    return TrackingScore(match, owner_of, switches, int(merges), acc)


def score_subject_motions(subjects: Subjects, scene: Scene) -> list[tuple[int, MotionScore | None]]:
    """Per ground-truth subject: ``(index into subjects.motions or -1, its MotionScore or None)``,
    each motion scored over its own frames against that subject's joints."""
    ts = score_tracking(subjects.tracking, scene)
    out: list[tuple[int, MotionScore | None]] = []
    for s in range(scene.n_subjects):
        tr = int(ts.owner_of[s])
        if tr < 0 or tr not in subjects.ids:
            out.append((-1, None))
            continue
        i = subjects.ids.index(tr)
        m = subjects.motions[i]
        if not getattr(m, "ok", True):
            out.append((i, None))
            continue
        out.append((i, score_motion(np.asarray(m.joints), scene.joints[s][subjects.frames[i]])))
    return out
