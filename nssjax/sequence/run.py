"""``run_sequence``: the sequence pass (Chu et al., steps 7-8) over ``nssjax.run`` on every frame.

1. every frame through ``nssjax.run`` (one compilation per size bucket, not per frame) and
   ``kinematics.posture`` where the curve has the five limbs. Frames run one at a time: under
   ``jax.vmap`` the geodesic kernels gave the same distances 9-29x slower a frame
   (``experiments/results/batching_cpu.md``); the batched stages are forward kinematics (all
   frames in one call, step 7) and the refinement (``nssjax.refine``, frames under ``vmap``);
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
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..config import Config
from ..constraints import Boolean, Integer, OneOf, Real, validate
from ..errors import InvalidInputError, NssjaxError, TopologyNotFoundError
from ..frames_batched import run_frames
from ..frozenmap import FrozenMap
from ..kinematics.model import JOINT_NAMES, body_axes, globals_of, joint_positions, locals_of
from ..kinematics.posture import posture
from ..types import Volume, frozen
from .correspondence import arm1_side, track_labels
from .fill import fill_gaps
from .filtering import DEFAULT_ORDER, lowpass, lowpass_rotations, min_frames
from .fit import UNEXPLAINED_LIMIT, fit_filled, fit_score
from .motion import Fill, FramePoses, Motion
from .normalize import MIN_BEND_DEG, OUTLIER_TOLERANCE, REACH_TOLERANCE, normalized_model, outliers
from .pose import LIMB_POSES, pose_model
from .prior import proportional_model, standing_pose

if TYPE_CHECKING:
    from ..refine import RefineConfig
    from .subjects import Subjects

__all__ = ["SequenceConfig", "SequenceFailure", "run_sequence", "sequence_pass"]


@dataclass(frozen=True)
class SequenceConfig:
    """Settings of the sequence pass.

    Args:
        cutoff_hz: low-pass cutoff; None picks ``min(6, 0.3 x fps)`` (6 Hz is usual for human
            motion; at the paper's 10 Hz the Nyquist limit is 5 Hz, so 3 Hz). 0 disables filtering.
        order: Butterworth order (applied forward and backward: zero phase).
        symmetric: both arms (and both legs) share lengths, radii and mirrored offsets.
        min_bend_deg: frames where a limb bends at least this much tell where the limb splits
            (``normalize.MIN_BEND_DEG``, chosen leave-one-clip-out).
        min_bent_frames, min_bent_share: ... but only when at least ``max(min_bent_frames,
            min_bent_share x frames)`` such bends are seen (both sides pooled when
            ``symmetric``); fewer split it at the human proportion (``normalized_model``).
        outlier_tolerance: frames whose torso or leg lengths differ from the sequence's
            median by more than this fraction are filled like frames without a posture
            (``normalize.OUTLIER_TOLERANCE``, chosen leave-one-clip-out).
        reach_tolerance: the same for the head and the arms, whose measured lengths follow the
            pose (where the arms leave the torso sets where the chest node falls; see
            ``normalize.REACH_TOLERANCE``).
        track_window: earlier frames that each frame's labels are compared with.
        limb_pose: how the model's limbs are posed in a frame: ``"aim"`` (segments along the
            measured directions) or ``"ik"`` (two-link IK to the measured tip); see ``pose``.
        collapsed_torso: what the frames whose torso curve collapsed into one branching node
            (``Posture.torso_seen`` False: the arms hanging down against the torso, or five limbs
            at one node) give. ``"auto"`` (the default), per frame: the frame is a measurement of
            its head, arms and legs; its labels are those of the pose interpolated from the
            frames with a torso of their own where there are such frames (the four label orders,
            the nearest kept), else the tracked ones; it gives the model its head (all it
            measures where no frame has a torso of its own, ``normalize``); and its pose is the
            model fitted into its voxels from its own posture or from its neighbour's fit,
            whichever explains the voxels best (``fit.fit_score``; the frame's own pose where no
            fit is kept; without ``fit_filled``, the better of its own and its interpolated
            pose). True: used as measured postures; False: filled like frames without a posture
            (the setting before issue 27: CMU 10_01 39.8 -> 39.2 mm with them, 131_01 81.2 ->
            112.8 mm: one frame's left and right swapped; a clip whose every frame collapses,
            jumping jacks with the arms down, then has nothing measured and gets the
            proportional model). ``experiments/eval_accuracy.py --cv`` scores the three.
        fit_filled: fit the sequence's model into the voxels of frames without a posture
            (``Fill.FITTED``; from several starts, ``sequence.fit``), with this
            ``nssjax.refine.RefineConfig`` (True: its defaults); False or None leaves them
            interpolated (``Fill.INTERPOLATED`` / ``Fill.HELD``).
    """

    cutoff_hz: float | None = None
    order: int = DEFAULT_ORDER
    symmetric: bool = True
    min_bend_deg: float = MIN_BEND_DEG
    min_bent_frames: int = 3
    min_bent_share: float = 0.1
    outlier_tolerance: float = OUTLIER_TOLERANCE
    reach_tolerance: float = REACH_TOLERANCE
    track_window: int = 3
    limb_pose: str = "aim"
    collapsed_torso: bool | Literal["auto"] = "auto"
    fit_filled: bool | RefineConfig | None = True

    _constraints = {
        "cutoff_hz": Real(0.0, none=True),
        "order": Integer(1),
        "symmetric": Boolean(),
        "min_bend_deg": Real(0.0, 180.0),
        "min_bent_frames": Integer(1),
        "min_bent_share": Real(0.0, 1.0),
        "outlier_tolerance": Real(0.0, lo_open=True),
        "reach_tolerance": Real(0.0, lo_open=True),
        "track_window": Integer(1),
        "limb_pose": OneOf(*LIMB_POSES),
        "collapsed_torso": OneOf("auto", True, False),
    }

    def __post_init__(self) -> None:
        validate(self)
        self.fill_fit_config()  # validates

    def fill_fit_config(self):
        """The ``RefineConfig`` that fits filled frames, or None when they stay interpolated."""
        from ..refine import RefineConfig

        f = self.fit_filled
        if f is None or f is False:
            return None
        if f is True:
            return RefineConfig(max_steps=100)  # from an interpolated pose the fit has further to go
        if isinstance(f, RefineConfig):
            return f
        raise InvalidInputError(f"fit_filled must be True, False, None or a nssjax.refine.RefineConfig, got {f!r}")

    def cutoff_for(self, fps: float) -> float:
        return min(6.0, 0.3 * fps) if self.cutoff_hz is None else float(self.cutoff_hz)


def _check_fps(fps) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.floating, np.integer)):
        raise InvalidInputError(f"fps must be the capture rate in Hz (a positive number), got {fps!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be the capture rate in Hz (a positive number), got {fps!r}")
    return float(fps)


def _why_filled(res) -> str | None:
    """Why a frame has no posture of its own (None: it has one)."""
    if res.posture is not None:
        return None
    if res.error is not None:
        return f"NSS failed: {res.error}"
    if res.posture_error and res.n_limbs == 5 and len(res.skeleton.branching) == 2:
        return f"no posture: {res.posture_error}"  # a human's topology, refused by posture (arms on the torso)
    return (
        f"{res.status.name}: {res.n_limbs} limb(s) at {len(res.skeleton.branching)} branching node(s), "
        "not five (limbs touching each other or the torso)"
    )


def _frames(volumes, cfg: Config, show: bool, cameras=None) -> list:
    # one at a time, or batched by size bucket on a GPU (Config.frame_batching; nssjax.frames_batched)
    return run_frames(volumes, cfg, progress=show, cameras=cameras)


def run_sequence(
    volumes: Iterable[Volume],
    config: Config | None = None,
    *,
    fps: float,
    sequence: SequenceConfig | None = None,
    keep_results: bool = True,
    progress: bool = False,
    refine=None,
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
    TopologyNotFoundError. ``refine`` (a ``nssjax.refine.RefineConfig``) polishes every frame's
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

        return run_subjects(run_sequence, volumes, subjects, config, fps=fps, throw=throw, sequence=sequence,
                            keep_results=keep_results, progress=progress, refine=refine, cameras=cameras)  # fmt: skip
    fps = _check_fps(fps)
    if config is not None and not isinstance(config, Config):
        raise InvalidInputError(f"config must be an nssjax.Config, got {type(config).__name__} {config!r}")
    if sequence is not None and not isinstance(sequence, SequenceConfig):
        raise InvalidInputError(f"sequence must be a SequenceConfig, got {type(sequence).__name__} {sequence!r}")
    cfg = config or Config()
    seq_cfg = sequence or SequenceConfig()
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
        return _sequence_pass(vols, results, cfg, seq_cfg, fps, keep_results, refine, timings, t0)
    except NssjaxError as exc:
        if throw:
            raise
        timings["total"] = time.perf_counter() - t0
        return SequenceFailure(
            error=f"{type(exc).__name__}: {exc}",
            fps=fps,
            reasons=tuple(_why_filled(r) for r in results),
            results=tuple(results) if keep_results else None,
            warnings=tuple(_size_warnings(vols)),
            timings=FrozenMap(timings),
        )


def sequence_pass(
    volumes: Iterable[Volume],
    results,
    config: Config | None = None,
    *,
    fps: float,
    sequence: SequenceConfig | None = None,
    keep_results: bool = True,
) -> Motion:
    """Steps 2-6 of ``run_sequence`` on frames already through ``nssjax.run`` (``results[t]``
    the ``Result`` of ``volumes[t]``, with the same ``config``): the sequence pass again with other
    ``SequenceConfig`` settings, without redoing NSS (``experiments/eval_accuracy.py --cv``).
    Raises like ``run_sequence(throw=True)``."""
    fps = _check_fps(fps)
    cfg = config or Config()
    seq_cfg = sequence or SequenceConfig()
    if not isinstance(seq_cfg, SequenceConfig):
        raise InvalidInputError(f"sequence must be a SequenceConfig, got {type(seq_cfg).__name__} {seq_cfg!r}")
    vols, res = list(volumes), list(results)
    if not vols or len(vols) != len(res):
        raise InvalidInputError(
            f"sequence_pass needs one result per volume, got {len(vols)} volumes, {len(res)} results"
        )
    t0 = time.perf_counter()
    return _sequence_pass(vols, res, cfg, seq_cfg, fps, keep_results, None, {}, t0)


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


def _sequence_pass(vols, results, cfg, seq_cfg, fps, keep_results, refine, timings, t0) -> Motion:
    """Steps 2-6 of the module docstring on the frames' ``results``."""
    warnings: list[str] = _size_warnings(vols)
    point_sets = [_points(r) for r in results]
    centroids = np.array([p.mean(axis=0) if len(p) else np.full(3, np.nan) for p in point_sets])
    t = time.perf_counter()
    postures, reasons, side = _correspond(results, cfg, seq_cfg, centroids)
    timings["correspondence"] = time.perf_counter() - t

    t = time.perf_counter()
    voxel = float(np.max(vols[0].voxel_size))
    fit_cfg = seq_cfg.fill_fit_config()
    model, poses, measured_joints, partial = _model_and_poses(
        postures, results, reasons, point_sets, centroids, voxel, fit_cfg, seq_cfg, side, warnings
    )
    timings["model"] = time.perf_counter() - t
    if fit_cfg is not None:
        t = time.perf_counter()
        extra = _refused_starts(model, results, postures, poses, seq_cfg.limb_pose, cfg.posture)
        poses, report = fit_filled(model, poses, point_sets, centroids, fit_cfg, voxel, extra=extra)
        # measured frames whose arms are not seen whose fit was not kept: the pose from their own posture
        fill = [Fill.MEASURED if p and f is Fill.INTERPOLATED else f for p, f in zip(partial, poses.fill, strict=True)]
        poses = FramePoses(poses.root, poses.rotations, tuple(fill))
        if report.fitted:
            timings["fit_filled"] = time.perf_counter() - t
        warnings.extend(_fit_warnings(report))

    L, root, used_cutoff = _filter(poses, model, fps, seq_cfg, timings, warnings)
    t = time.perf_counter()
    G = globals_of(L, model.parents)
    segments = body_axes(model, root, G)
    timings["forward_kinematics"] = time.perf_counter() - t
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
        root_positions=_ro(root),
        global_rotations=_ro(G),
        local_rotations=_ro(L),
        segments=_ro(segments),
        fill=poses.fill,
        reasons=tuple(reasons),
        postures=tuple(postures),
        measured_joints=_ro(measured_joints),
        results=tuple(results) if keep_results else None,
        warnings=tuple(warnings),
        timings=FrozenMap(timings),
        cutoff_hz=used_cutoff,
    )
    if refine is None:
        return motion
    from .refinement import refine_motion

    return refine_motion(motion, refine, points=[r.volume.points() for r in results])


def _correspond(results, cfg: Config, seq_cfg: SequenceConfig, centroids) -> tuple[list, list, str | None]:
    """Step 2: the frames' postures with outliers (and, with ``collapsed_torso=False``, collapsed
    torsos) set aside, their labels tracked between frames and the postures rebuilt with them
    (with ``"auto"``, a collapsed frame's labels those of the frames with a torso around it,
    ``_agreeing_orders``); the reason each frame has none; the side of arm1."""
    postures: list = [r.posture for r in results]
    reasons = [_why_filled(r) for r in results]
    if seq_cfg.collapsed_torso is False or seq_cfg.collapsed_torso is np.False_:
        for k, P in enumerate(postures):
            if P is not None and not P.torso_seen:
                postures[k] = None
                reasons[k] = (
                    "its torso's curve collapsed into one branching node (arms hanging down against it): filled, "
                    "as SequenceConfig.collapsed_torso is off"
                )
    for k in outliers(postures, tolerance=seq_cfg.outlier_tolerance, reach_tolerance=seq_cfg.reach_tolerance):
        postures[k] = None
        reasons[k] = "rejected: its torso, head or limb lengths disagree with the rest of the sequence"
    swaps = track_labels(postures, window=int(seq_cfg.track_window))
    orders: dict[int, tuple] = {}
    for k, (P, sw) in enumerate(zip(list(postures), swaps, strict=True)):
        if P is None or sw == (False, False):
            continue
        a1, a2, l1, l2 = (P.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
        orders[k] = ((a2, a1) if sw[0] else (a1, a2)) + ((l2, l1) if sw[1] else (l1, l2))
    for k, order in orders.items():
        postures[k] = posture(results[k].skeleton, results[k].embedding.points, cfg.posture, limb_order=order)
    if _auto(seq_cfg):  # on the tracked labels: a collapsed frame takes those of the frames with a torso
        for k, order in _agreeing_orders(postures, centroids).items():
            postures[k] = posture(results[k].skeleton, results[k].embedding.points, cfg.posture, limb_order=order)
    return postures, reasons, arm1_side(postures, results)


def _auto(seq_cfg: SequenceConfig) -> bool:
    c = seq_cfg.collapsed_torso
    return isinstance(c, str) and c == "auto"


def _tips(P, centroid) -> np.ndarray:
    """(4, 3): the tips of arm1, arm2, leg1, leg2 relative to the frame's voxel centroid."""
    return np.stack([P.limb(lab).tip - centroid for lab in ("arm1", "arm2", "leg1", "leg2")])


def _agreeing_orders(postures, centroids) -> dict[int, tuple]:
    """For each frame whose torso collapsed (``Posture.torso_seen`` False), where some frames
    have a torso of their own: the label order (arms and legs each kept or swapped) whose hands
    and feet lie nearest those frames' (relative to the voxel centroid; linear in time between
    the nearest such frames before and after, held beyond them). A collapsed frame's labels are
    told only by its hands and feet (its shoulders and hips are one node), so tracking them from
    its collapsed neighbours can swap left and right (131_01's frame 28); only frames whose
    order changes are returned."""
    seen = [t for t, P in enumerate(postures) if P is not None and P.torso_seen]
    if not seen:
        return {}
    ref = {t: _tips(postures[t], centroids[t]) for t in seen}
    out = {}
    for k, P in enumerate(postures):
        if P is None or P.torso_seen or not np.all(np.isfinite(centroids[k])):
            continue
        i = int(np.searchsorted(seen, k))
        a, b = seen[max(i - 1, 0)], seen[min(i, len(seen) - 1)]
        u = 0.0 if a == b else (k - a) / (b - a)
        R = (1.0 - u) * ref[a] + u * ref[b]
        F = _tips(P, centroids[k])
        d = np.linalg.norm(F - R, axis=1), np.linalg.norm(F[[1, 0, 3, 2]] - R, axis=1)
        swap_arms = bool(d[1][:2].sum() < d[0][:2].sum())
        swap_legs = bool(d[1][2:].sum() < d[0][2:].sum())
        if swap_arms or swap_legs:
            a1, a2, l1, l2 = (P.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
            out[k] = ((a2, a1) if swap_arms else (a1, a2)) + ((l2, l1) if swap_legs else (l1, l2))
    return out


def _model_and_poses(postures, results, reasons, point_sets, centroids, voxel, fit_cfg, seq_cfg, side, warnings):
    """Steps 3 and the first half of 4: the sequence's model, posed in each measured frame, the
    other frames filled from their neighbours (``fill_gaps``). ``(model, poses, measured joints,
    partial)``: ``partial`` marks measured frames whose arms are not seen, given to the fit as
    ``INTERPOLATED`` from their own pose. ``reasons`` and ``warnings`` are added to in place."""
    T = len(postures)
    measured = np.array([P is not None for P in postures])
    partial = np.zeros(T, dtype=bool)
    measured_joints = np.full((T, len(JOINT_NAMES), 3), np.nan)
    limbs_seen = max((r.n_limbs for r in results if r.skeleton is not None), default=0)
    if not measured.any() and fit_cfg is not None and limbs_seen >= 3:
        # no frame has five limbs, some show the head and legs (arms against the torso): a
        # proportional model, fitted into every frame (``prior``); a volume without three limbs
        # in any frame is not taken for a body (normalized_model raises)
        model = proportional_model(point_sets, voxel)
        first = next((k for k, p in enumerate(point_sets) if len(p) >= fit_cfg.min_points), None)
        if first is None:
            raise TopologyNotFoundError(
                f"no frame has a posture or {fit_cfg.min_points} voxels to fit a body model into; check the volumes"
            )
        r0, g0 = standing_pose(model, point_sets[first])
        poses = FramePoses(np.tile(r0, (T, 1)), np.tile(g0, (T, 1, 1, 1)), (Fill.HELD,) * T)
        warnings.append(
            "no frame has a posture (five limbs at a chest and a pelvis: the limbs touch the body throughout), so "
            "the model is a proportional one (Drillis and Contini) of the volumes' height, fitted into every frame"
        )
        reasons[:] = [
            (r or "no posture") + "; no frame of the sequence has one: a proportional model was fitted" for r in reasons
        ]
        return model, poses, measured_joints, partial
    model, model_warnings = normalized_model(
        postures, symmetric=seq_cfg.symmetric, min_bend_deg=seq_cfg.min_bend_deg, arm1_side=side,
        min_bent_frames=seq_cfg.min_bent_frames, min_bent_share=seq_cfg.min_bent_share,
    )  # fmt: skip
    warnings.extend(model_warnings)
    G = np.tile(np.eye(3), (T, len(model.bodies), 1, 1))
    root = np.zeros((T, 3))
    for k, P in enumerate(postures):
        if P is not None:
            root[k], G[k] = pose_model(model, P, seq_cfg.limb_pose)
            measured_joints[k] = joint_positions(P.segments)
    poses = fill_gaps(root, G, measured, anchors=centroids)
    collapsed = np.array([P is not None and not P.torso_seen for P in postures]) & _auto(seq_cfg)
    if fit_cfg is not None:  # arms against the torso: the model is fitted, from this pose, into the voxels
        partial[:] = [P is not None and not P.arms_seen for P in postures]
        partial |= collapsed
        fill = [Fill.INTERPOLATED if p else f for p, f in zip(partial, poses.fill, strict=True)]
        poses = FramePoses(poses.root, poses.rotations, tuple(fill))
        for k in np.flatnonzero(partial):
            reasons[k] = (
                f"arms against the torso (they leave it {postures[k].arm_drop_mm:.0f} mm below the neck): the "
                "model fitted from the frame's torso, head, legs and hands"
            ) if postures[k].torso_seen else (
                "its torso's curve collapsed into one branching node: the model fitted into its voxels from its "
                "own posture (head, arms, legs) or its neighbour's fit, whichever explains them best (its own "
                "pose where no fit is kept)"
            )  # fmt: skip
    elif collapsed.any() and (measured & ~collapsed).any():
        # no fits: a collapsed frame keeps its own pose where it explains the voxels at least as
        # well as the pose interpolated from the frames with a torso of their own
        other = fill_gaps(root, G, measured & ~collapsed, anchors=centroids)
        r2, g2, fill = np.array(poses.root), np.array(poses.rotations), list(poses.fill)
        for k in np.flatnonzero(collapsed):
            if len(point_sets[k]) == 0:
                continue
            own = fit_score(model, poses.root[k], poses.rotations[k], point_sets[k], voxel)
            theirs = fit_score(model, other.root[k], other.rotations[k], point_sets[k], voxel)
            if theirs < own:
                r2[k], g2[k], fill[k] = other.root[k], other.rotations[k], other.fill[k]
                reasons[k] = (
                    f"its torso's curve collapsed into one branching node and its own pose explains its voxels "
                    f"worse ({own:.0f} mm) than the one interpolated from its neighbours ({theirs:.0f} mm): "
                    "interpolated"
                )
        poses = FramePoses(r2, g2, tuple(fill))
    return model, poses, measured_joints, partial


def _fit_warnings(report) -> list[str]:
    out = []
    if report.stopped:
        out.append(f"{report.stopped} of {report.fitted} filled frames' model fits stopped before converging")
    if report.dropped:
        out.append(
            f"{report.dropped} filled frame(s) kept their interpolated pose: the model fitted into them left more "
            f"than {UNEXPLAINED_LIMIT:.0%} of their voxels, or of the model, unmatched (no body pose)"
        )
    return out


def _filter(poses: FramePoses, model, fps: float, seq_cfg: SequenceConfig, timings: dict, warnings: list):
    """Step 5: joint angles (relative to the parent) and the root low-pass filtered.
    ``(local rotations, root, the cutoff used or None)``."""
    t = time.perf_counter()
    T = len(poses.fill)
    cutoff = seq_cfg.cutoff_for(fps)
    L = locals_of(poses.rotations, model.parents)
    root = poses.root
    used_cutoff: float | None = None
    if cutoff > 0:
        if T < min_frames(seq_cfg.order):
            warnings.append(
                f"{T} frames are too few to low-pass filter with a order-{seq_cfg.order} filter "
                f"(needs {min_frames(seq_cfg.order)}); the motion is not filtered"
            )
        elif cutoff >= fps / 2:
            raise InvalidInputError(f"cutoff_hz {cutoff:g} must be below the Nyquist frequency fps/2 = {fps / 2:g} Hz")
        else:
            try:
                L = lowpass_rotations(L, fps, cutoff=cutoff, order=seq_cfg.order)
                root = lowpass(root, fps, cutoff=cutoff, order=seq_cfg.order)
                used_cutoff = cutoff
            except NssjaxError as exc:
                warnings.append(f"the motion is not filtered: {exc}")
    timings["filter"] = time.perf_counter() - t
    return L, root, used_cutoff


BODY_EXTENT_MM = (300.0, 5000.0)
"""The largest extent of a person's volume lies in this range (mm): outside it the voxel size is
likely in another unit (metres given as mm: a 1.8 mm person) or the volume is no person's."""


def _size_warnings(vols) -> list[str]:
    """Warnings for volumes whose size is not a person's, or whose voxel sizes differ."""
    out = []
    sizes = {tuple(np.round(np.asarray(v.voxel_size, dtype=float), 6)) for v in vols}
    if len(sizes) > 1:
        out.append(f"the frames have {len(sizes)} voxel sizes ({sorted(sizes)}); one sequence should have one")
    ext = []
    for v in vols[:: max(1, len(vols) // 10)]:
        idx = v.indices()
        if len(idx):
            ext.append(float(np.max((idx.max(0) - idx.min(0) + 1) * np.asarray(v.voxel_size))))
    if ext and not BODY_EXTENT_MM[0] <= float(np.median(ext)) <= BODY_EXTENT_MM[1]:
        out.append(
            f"the volumes are {np.median(ext):.4g} mm across at {float(np.max(vols[0].voxel_size)):g} mm voxels, not a "
            f"person's {BODY_EXTENT_MM[0]:g}-{BODY_EXTENT_MM[1]:g} mm: is the voxel size in mm? (the pipeline's "
            "lengths are in mm)"
        )
    return out


def _refused_starts(model, results, postures, poses: FramePoses, limb_pose, posture_cfg) -> dict:
    """One more fit start for each filled frame whose posture the proportion rule refused: the
    model posed from it, with the arm and leg labels (four orders) whose joints lie nearest the
    frame's interpolated or held pose (the sequence's labels)."""
    out = {}
    for k, res in enumerate(results):
        P0 = getattr(res, "refused_posture", None)
        if P0 is None or postures[k] is not None or poses.fill[k] is Fill.MEASURED:
            continue
        ref = joint_positions(body_axes(model, poses.root[k], poses.rotations[k]))
        a1, a2, l1, l2 = (P0.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
        best = None
        for order in ((a1, a2, l1, l2), (a2, a1, l1, l2), (a1, a2, l2, l1), (a2, a1, l2, l1)):
            try:
                P = posture(res.skeleton, res.embedding.points, posture_cfg, limb_order=order)
                r, g = pose_model(model, P, limb_pose)
            except NssjaxError:
                continue
            d = float(np.nansum(np.linalg.norm(joint_positions(body_axes(model, r, g)) - ref, axis=-1)))
            if best is None or d < best[0]:
                best = (d, r, g)
        if best is not None:
            out[k] = (best[1], best[2])
    return out


def _points(res) -> np.ndarray:
    """The voxel centres (mm) NSS used (the largest component), else the volume's."""
    p = res.volume.points()
    if res.embedding is not None:
        p = p[np.asarray(res.embedding.point_indices)]
    return p


def _ro(a) -> np.ndarray:
    return frozen(a, np.float64)
