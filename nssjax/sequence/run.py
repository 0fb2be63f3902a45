"""``run_sequence``: the sequence pass (Chu et al., steps 7-8) over ``nssjax.run`` on every frame.

1. every frame through ``nssjax.run`` (one compilation per size bucket, not per frame) and
   ``kinematics.posture`` where the curve has the five limbs. Frames run one at a time: under
   ``jax.vmap`` the geodesic kernels gave the same distances 9-29x slower a frame
   (``experiments/results/batching_cpu.md``); the batched stages are forward kinematics (all
   frames in one call, step 6) and the refinement (``nssjax.refine``, frames under ``vmap``);
2. frames whose lengths disagree with the sequence rejected (``normalize.outliers``), then
   labels corresponded between the frames kept (``correspondence.track_labels``: a wrong
   posture would steer the labels of the frames after it; on 131_01 at 25 mm tracking first
   gave 154 mm, rejecting first 128), postures rebuilt with the tracked labels, the side of
   arm1 told from the knees and feet;
3. one normalized model (``normalize.normalized_model``; arms only from frames that see them
   from the shoulder, ``Posture.arms_seen``), posed in each frame from the frame's posture
   (``pose.pose_model``: torso and head frames as measured, each limb's segments with the
   model's lengths along the measured bend and tip directions; unseen arms by IK to the hand);
4. frames without a posture filled from their neighbours (``fill.fill_gaps``; the root follows
   the frame's own voxel centroid), then the model fitted into their voxels from there, from
   their fitted neighbours' poses and with limbs re-aimed at voxels a fit leaves unexplained,
   the fit that explains the voxels best kept (``fit.fit_filled``; ``refine.fit_poses``,
   Levenberg-Marquardt; ``SequenceConfig.fit_filled``), and flagged; frames whose arms are not
   seen get the same fit from their own pose (``Fill.FITTED``);
5. joint angles (rotations relative to the parent) and the root low-pass filtered with a
   zero-phase Butterworth filter, on quaternions without sign flips;
6. forward kinematics of the model (JAX, batched over all frames at once).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..config import Config
from ..errors import InvalidInputError, NssjaxError
from ..frames_batched import run_frames
from ..frozenmap import FrozenMap
from ..types import Volume, frozen
from .filtering import min_frames
from .motion import Fill, Motion
from .settings import SequenceConfig
from .steps import (
    correspond,
    fit_filled_frames,
    low_pass,
    model_and_poses,
    pose_frames,
    size_warnings,
    voxel_points,
    why_filled,
)

if TYPE_CHECKING:
    from .subjects import Subjects

__all__ = ["SequenceConfig", "SequenceFailure", "run_sequence", "sequence_pass"]


def _check_fps(fps) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.floating, np.integer)):
        raise InvalidInputError(f"fps must be the capture rate in Hz (a positive number), got {fps!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be the capture rate in Hz (a positive number), got {fps!r}")
    return float(fps)


def _frames(volumes, cfg: Config, show: bool, cameras=None) -> list:
    # one at a time, or batched by size bucket on a GPU (Config.frame_batching; nssjax.frames_batched)
    return run_frames(volumes, cfg, progress=show, cameras=cameras)


def run_sequence(
    volumes: Iterable[Volume],
    config: Config | None = None,
    *,
    fps: float,
    keep_results: bool = True,
    progress: bool = False,
    cameras=None,
    throw: bool = True,
    subjects: int | str = 1,
) -> Motion | SequenceFailure | Subjects:
    """One kinematic motion for a sequence of voxel volumes captured at ``fps`` Hz.

    ``subjects``: 1 (the default) poses the largest body of each frame; ``"all"`` or N tracks every
    body (the N largest) and returns a ``Subjects``, one motion each (``nssjax.sequence.subjects``).

    Every frame gets a pose: its own posture where NSS found the five limbs, else the
    sequence's model fitted into its voxels from its neighbours' poses (or, with
    ``SequenceConfig.fit_filled=False``, interpolated from them); ``Motion.fill`` and
    ``Motion.reasons`` say which and why. When no frame has a posture, the model is a
    proportional one fitted into every frame (``sequence.prior``, with a warning) if some
    frame shows at least three limbs; otherwise (or without ``fit_filled``) it raises
    TopologyNotFoundError. The sequence pass's settings are ``config.sequence`` (a
    ``SequenceConfig``); ``config.refine`` (a ``nssjax.refine.RefineConfig``) polishes every frame's
    pose against its voxels afterwards (``nssjax.refine.refine_motion``; filled frames that
    get fitted become ``Fill.FITTED``, ``timings["refine"]`` the seconds). ``cameras`` (the
    ``nssjax.capture.Rig`` the volumes were carved with) removes ghost limbs of the visual hull
    from every frame before its posture and its fit (``nssjax.run``'s ghost test).

    A frame that cannot be processed never stops the sequence: it is FAILED in
    ``Motion.results`` and filled, with the error in ``Motion.reasons``. With ``throw=False``
    (for batch use, like ``nssjax.run``) a sequence that gives no motion at all (no frame with a
    body to build a model from, or a later step's nssjax error) returns a
    :class:`SequenceFailure` instead of raising (``ok`` False, the error's message, every frame's
    ``Result`` and reason; ``isinstance(out, SequenceFailure)`` tells it from a Motion). Wrong
    arguments (``fps``, settings of the wrong type, no volumes, a frame that is not a Volume, a
    cutoff above the Nyquist frequency) raise InvalidInputError in both modes, before any frame runs.

    Example:
        >>> import nssjax, nssjax.synth as S
        >>> seq = S.synthesize(S.waving(n_frames=12), 50.0)
        >>> motion = nssjax.run_sequence([f.volume for f in seq.frames], fps=seq.fps)
        >>> motion.n_frames, motion.joints.shape
        (12, (12, 15, 3))
    """
    if not (type(subjects) is int and subjects == 1):  # several subjects: nssjax.sequence.subjects
        from .subjects import run_subjects

        return run_subjects(run_sequence, volumes, subjects, config, fps=fps, throw=throw,
                            keep_results=keep_results, progress=progress, cameras=cameras)  # fmt: skip
    fps = _check_fps(fps)
    if config is not None and not isinstance(config, Config):
        raise InvalidInputError(f"config must be an nssjax.Config, got {type(config).__name__} {config!r}")
    cfg = config or Config()
    seq_cfg = cfg.sequence
    if isinstance(volumes, Volume):
        raise InvalidInputError("run_sequence needs a sequence of volumes; for one volume use nssjax.run")
    vols = list(volumes)
    if not vols:
        raise InvalidInputError("run_sequence needs at least one volume")
    for t, v in enumerate(vols):  # before any frame runs
        if not isinstance(v, Volume):
            raise InvalidInputError(f"frame {t} is a {type(v).__name__}, not an nssjax.Volume")
    if not isinstance(throw, (bool, np.bool_)):
        raise InvalidInputError(f"throw must be True or False, got {throw!r}")
    cutoff = seq_cfg.cutoff_for(fps)
    if cutoff > 0 and len(vols) >= min_frames(seq_cfg.order) and cutoff >= fps / 2:
        raise InvalidInputError(f"cutoff_hz {cutoff:g} must be below the Nyquist frequency fps/2 = {fps / 2:g} Hz")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    results = _frames(vols, cfg, progress, cameras)
    timings["frames"] = time.perf_counter() - t0
    try:
        return _sequence_pass(vols, results, cfg, fps, keep_results, cfg.refine, timings, t0)
    except NssjaxError as exc:
        if throw:
            raise
        timings["total"] = time.perf_counter() - t0
        return SequenceFailure(
            error=f"{type(exc).__name__}: {exc}",
            fps=fps,
            reasons=tuple(why_filled(r) for r in results),
            results=tuple(results) if keep_results else None,
            warnings=tuple(size_warnings(vols)),
            timings=FrozenMap(timings),
        )


def sequence_pass(
    volumes: Iterable[Volume],
    results,
    config: Config | None = None,
    *,
    fps: float,
    keep_results: bool = True,
) -> Motion:
    """Steps 2-6 of ``run_sequence`` on frames already through ``nssjax.run`` (``results[t]``
    the ``Result`` of ``volumes[t]``, with the same per-frame settings): the sequence pass again with
    another ``config.sequence``, without redoing NSS (``experiments/eval_accuracy.py --cv``:
    ``dataclasses.replace(config, sequence=...)``); ``config.refine`` is not applied.
    Raises like ``run_sequence(throw=True)``."""
    fps = _check_fps(fps)
    if config is not None and not isinstance(config, Config):
        raise InvalidInputError(f"config must be an nssjax.Config, got {type(config).__name__} {config!r}")
    cfg = config or Config()
    vols, res = list(volumes), list(results)
    if not vols or len(vols) != len(res):
        raise InvalidInputError(
            f"sequence_pass needs one result per volume, got {len(vols)} volumes, {len(res)} results"
        )
    t0 = time.perf_counter()
    return _sequence_pass(vols, res, cfg, fps, keep_results, None, {}, t0)


@dataclass(frozen=True, eq=False)
class SequenceFailure:
    """What ``run_sequence(..., throw=False)`` returns for a sequence that gives no motion.

    ``error``: the exception's class and message; ``reasons[t]``: why frame t has no posture of
    its own (None: it has one); ``results``: every frame's ``nssjax.Result`` (None with
    ``keep_results=False``); ``warnings`` and ``timings`` as in ``Motion``; ``ok`` is False.
    """

    error: str
    fps: float
    reasons: tuple[str | None, ...]
    results: tuple | None
    warnings: tuple[str, ...]
    timings: FrozenMap

    ok = False

    @property
    def n_frames(self) -> int:
        return len(self.reasons)

    @property
    def n_failed(self) -> int:
        """Frames that NSS could not process at all (status FAILED)."""
        return sum(r is not None and r.startswith("NSS failed") for r in self.reasons)

    def summary(self) -> str:
        return f"no motion from {self.n_frames} frames ({self.n_failed} failed outright): {self.error}"


def _sequence_pass(vols, results, cfg, fps, keep_results, refine, timings, t0) -> Motion:
    """Steps 2-6 of the module docstring on the frames' ``results`` (settings ``cfg.sequence``);
    ``refine``: the motion's refinement afterwards, or None."""
    seq_cfg = cfg.sequence
    warnings: list[str] = size_warnings(vols)
    point_sets = [voxel_points(r) for r in results]
    centroids = np.array([p.mean(axis=0) if len(p) else np.full(3, np.nan) for p in point_sets])
    t = time.perf_counter()
    postures, reasons, side = correspond(results, cfg, seq_cfg, centroids)  # step 2
    timings["correspondence"] = time.perf_counter() - t

    t = time.perf_counter()
    voxel = vols[0].voxel_mm
    model, poses, measured_joints, partial = model_and_poses(
        postures, results, reasons, point_sets, centroids, voxel, seq_cfg, side, warnings
    )  # step 3
    timings["model"] = time.perf_counter() - t
    poses = fit_filled_frames(
        model, poses, results, postures, partial, point_sets, centroids, voxel, cfg, seq_cfg, timings, warnings
    )  # step 4
    L, root, used_cutoff = low_pass(poses, model, fps, seq_cfg, timings, warnings)  # step 5
    G, segments = pose_frames(model, L, root, timings)  # step 6
    timings["total"] = time.perf_counter() - t0
    measured = np.array([P is not None for P in postures])
    n_filled = int(np.count_nonzero(~measured))
    if n_filled:
        n_fit = sum(f is Fill.FITTED for f in poses.fill)
        how_s = f", {n_fit} of them by fitting the model into their voxels" if n_fit else ""
        warnings.append(
            f"{n_filled} of {len(vols)} frames had no posture of their own and were filled{how_s} (see Motion.fill)"
        )
    motion = Motion(
        model=model,
        fps=fps,
        root_positions=_frozen(root),
        global_rotations=_frozen(G),
        local_rotations=_frozen(L),
        segments=_frozen(segments),
        fill=poses.fill,
        reasons=tuple(reasons),
        postures=tuple(postures),
        measured_joints=_frozen(measured_joints),
        results=tuple(results) if keep_results else None,
        warnings=tuple(warnings),
        timings=FrozenMap(timings),
        cutoff_hz=used_cutoff,
        arm1_side=side if measured.any() else None,  # a proportional model (no posture) has no sides
    )
    if refine is None:
        return motion
    from .refinement import refine_motion

    return refine_motion(motion, refine, points=[r.volume.points() for r in results])


def _frozen(a) -> np.ndarray:
    return frozen(a, np.float64)
