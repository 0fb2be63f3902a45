"""Several subjects in one capture: split each frame into bodies, track them, one motion each.

``nssjax.run_sequence(volumes, fps=..., subjects="all" | N)`` comes here (``run_subjects``):

1. **Bodies.** Every 26-connected component of a frame with at least ``TrackConfig.min_body_mm3``
   of voxels is a body (a person's is 0.06-0.1 m^3; the capsule body 0.085 m^3); smaller pieces
   (carving noise, a ghost, a hand reaching in from outside the box) are left out and counted.
2. **Tracking.** Each subject (track) predicts its centroid with a constant-velocity model
   (extrapolated at most ``max_extrapolate`` frames; a lost subject is also looked for where it
   was last seen) and its voxels as its last voxels moved by that prediction. A component is a
   candidate for a subject when its centroid lies within the gate (``gate_mm`` plus
   ``gate_growth_mm`` per frame the subject was missing) or when it holds at least
   ``join_overlap`` of the predicted voxels. Candidates are assigned one to one (Hungarian, on
   the centroid distance); a component left over starts a new subject. A subject missing from
   some frames keeps its identity when it comes back inside the gate.
3. **Joined bodies.** A component holding ``join_overlap`` of the predicted voxels of two or more
   subjects seen in the frame before is their bodies touching: it is split between them by
   geodesic distance in the voxels' 26-neighbour graph from each subject's seeds (the voxels that
   lie on its predicted voxels and clearly not on another's), and the frame is flagged joined for
   each of them.
4. **Motions.** Every kept subject's voxels, frame by frame (only the frames it is present in,
   ``Subjects.frames``), run through ``run_sequence`` on their own: own model, motion and fill.

**Ghosts between people.** With few cameras the visual hull of two people holds *ghost* pieces
where their silhouette cones cross outside both bodies. Given the cameras the volumes were carved
with (``cameras=``), a component is a ghost when no camera sees it apart from the other components:
its exclusivity (``nssjax.skeleton.ghosts``; the same test as the ghost limbs, with components for
limbs) is below ``TrackConfig.ghost_threshold`` in every camera. Ghosts are removed least exclusive
first, before tracking, and counted per frame (``Tracking.ghost_voxels``). A ghost joined to a body
is not a component of its own: the per-subject run's ghost-limb test (``nssjax.run(..., cameras=)``)
is what removes it, with the other subjects' voxels of the frame counted as covering the views
(``skeleton.ghosts.HullBeside``): a ghost the two bodies carved together is seen apart from its own body
alone, not from the whole hull.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Bool, Int

from ..errors import EmptyVolumeError, InvalidInputError, TopologyNotFoundError
from ..frozenmap import pickles_read_only
from ..skeleton.ghosts import HullBeside
from ..types import Volume, frozen
from .bodies import MIN_BODY_MM3, body_cores, split_joined
from .tracking import TrackConfig, Tracking, _check_volumes, track_subjects

__all__ = ["MIN_BODY_MM3", "Subjects", "TrackConfig", "Tracking", "body_cores", "run_subjects", "split_joined",
           "track_subjects"]


@pickles_read_only
@dataclass(frozen=True, eq=False)
class Subjects:
    """What ``run_sequence(..., subjects="all" | N)`` returns: one motion per subject.

    ``ids[i]``: subject i's index in ``tracking``; ``motions[i]``: its ``Motion`` (or a
    ``SequenceFailure``, see ``run_sequence``'s ``throw``) over the frames ``frames[i]`` (indices into
    the input, the frames it is present in, in order: ``motions[i]`` frame f is input frame
    ``frames[i][f]``); ``joined[i][f]``: that frame's voxels were split from a volume it shared with
    another subject; ``returns[i]``: times it came back after missing frames (same identity);
    ``warnings``: for the whole capture; ``tracking``: every voxel's subject."""

    ids: tuple[int, ...]
    motions: tuple
    frames: tuple[Int[np.ndarray, " F"], ...]
    joined: tuple[Bool[np.ndarray, " F"], ...]
    returns: tuple[int, ...]
    tracking: Tracking
    warnings: tuple[str, ...] = field(default=())

    ok = True

    def __len__(self) -> int:
        return len(self.motions)

    def __getitem__(self, i: int):
        return self.motions[i]

    @property
    def n_frames(self) -> int:
        return self.tracking.n_frames

    def summary(self) -> str:
        parts = []
        for i, m in enumerate(self.motions):
            j = int(np.count_nonzero(self.joined[i]))
            parts.append(
                f"subject {i}: {len(self.frames[i])} frames" + (f" ({j} joined)" if j else "")
                + ("" if getattr(m, "ok", True) else " (no motion)")
            )  # fmt: skip
        return f"{len(self.motions)} subject(s) in {self.n_frames} frames: " + "; ".join(parts)


def _check_subjects(subjects) -> int | None:
    if subjects == "all" and isinstance(subjects, str):
        return None
    if isinstance(subjects, bool) or not isinstance(subjects, (int, np.integer)) or subjects < 1:
        raise InvalidInputError(f"subjects must be 'all' or a positive number of subjects, got {subjects!r}")
    return int(subjects)


def run_subjects(
    run_one: Callable, volumes: Sequence[Volume], subjects, config=None, *, fps: float, throw: bool = True,
    track: TrackConfig | None = None, cameras=None, **kwargs,
) -> Subjects:  # fmt: skip
    """Track the subjects of ``volumes`` and run ``run_one`` (``nssjax.run_sequence``) on each one's
    voxels. ``subjects``: ``"all"`` or the largest N (by voxels over the frames; fewer found: a
    warning). ``throw``: each subject runs with ``throw=False``; with True, the call raises only when
    no subject gives a motion (the first subject's error)."""
    limit = _check_subjects(subjects)
    if not isinstance(throw, (bool, np.bool_)):
        raise InvalidInputError(f"throw must be True or False, got {throw!r}")
    vols = _check_volumes(volumes)
    tracking = track_subjects(vols, track, cameras=cameras)
    if tracking.n_subjects == 0:
        raise EmptyVolumeError(
            f"no frame holds a body: no connected component of at least {(track or TrackConfig()).min_body_mm3:g} mm^3 "
            "(TrackConfig.min_body_mm3); check the volumes and their voxel size"
        )
    order = np.argsort(-tracking.voxel_frames(), kind="stable")
    keep = sorted(int(s) for s in (order if limit is None else order[:limit]))
    warnings = []
    if limit is not None and tracking.n_subjects < limit:
        warnings.append(f"asked for {limit} subjects, found {tracking.n_subjects}")
    if limit is not None and tracking.n_subjects > limit:
        warnings.append(f"{tracking.n_subjects} subjects found; kept the {limit} largest (subjects={limit})")
    motions, frames, joined = [], [], []
    for s in keep:
        f = np.flatnonzero(tracking.present[s])
        sub = [tracking.volume(vols, s, int(t)) for t in f]
        # the ghost-limb test of each subject's frames sees the other subjects' voxels too
        cams = None if cameras is None else [HullBeside(cameras, tracking.beside(vols, s, int(t))) for t in f]
        m = run_one(sub, config, fps=fps, throw=False, cameras=cams, **kwargs)
        motions.append(m)
        frames.append(frozen(f))
        joined.append(frozen(tracking.joined[s, f]))
    if throw and not any(getattr(m, "ok", True) for m in motions):
        raise TopologyNotFoundError(f"no subject gave a motion; subject 0: {motions[0].error}")
    return Subjects(
        ids=tuple(keep),
        motions=tuple(motions),
        frames=tuple(frames),
        joined=tuple(joined),
        returns=tuple(int(tracking.returns[s]) for s in keep),
        tracking=tracking,
        warnings=tuple(warnings),
    )
