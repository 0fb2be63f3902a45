"""``SequenceConfig``: the settings of the sequence pass (``nssjax.sequence.run``).

Below ``nssjax.config`` (``Config.sequence`` holds one): this module imports only the constraints,
the errors and the refinement's settings, never the rest of ``nssjax.sequence``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..constraints import Boolean, Integer, OneOf, Real, validate
from ..errors import InvalidInputError
from ..refine.config import RefineConfig

__all__ = [
    "DEFAULT_ORDER", "FILL_FIT_STEPS", "LIMB_POSES", "MIN_BEND_DEG", "OUTLIER_TOLERANCE", "REACH_TOLERANCE",
    "SequenceConfig",
]  # fmt: skip

DEFAULT_ORDER = 4
"""The Butterworth order of the low-pass filter (``filtering``; ``SequenceConfig.order``)."""

LIMB_POSES = ("aim", "ik")
"""How ``pose.pose_model`` poses a limb's segments (``SequenceConfig.limb_pose``)."""

MIN_BEND_DEG = 20.0
"""Frames bent at least this much tell where a limb splits. Chosen leave-one-clip-out over 41
synthetic clips (29 directly voxelized, 12 carved from 4 cameras): 20 in every fold, held-out
MPJPE 47.0 mm against 48.0 at the earlier 15 (experiments/results/accuracy_cv.md, round 1; round 2 keeps it)."""

OUTLIER_TOLERANCE = 0.25
"""``outliers``' tolerance for the torso and the legs. Chosen leave-one-clip-out over the same 41
clips: 0.25 in every fold, held-out 47.7 mm against 48.0 at the earlier 0.35."""

REACH_TOLERANCE = 0.6
"""The head's and the arms' share of ``outliers``' tolerance: where the arms leave the torso sets
where the chest node falls, and how much of each arm the torso's curve swallows, so these lengths
follow the pose (the shared 4-camera recording: heads of 150-200 mm with the arms held out and
220-300 with them down, arms of 320-730 mm, all right), while a limb taken for another is off by
more (a head merged with an arm: 443 mm against the median 259; a head stub: 47 mm). Leave-one-clip-out over
the 41 clips keeps 0.6 (40 of 41 folds; held-out 48.7 mm, 0.9 ties it in-sample)."""


FILL_FIT_STEPS = 100
"""``fit_filled=True``'s iteration limit of each fit (``RefineConfig.max_steps``; the refinement's
default is 40): a filled frame's fit starts from an interpolated or tracked pose, further from its
voxels than a refinement's start from the frame's own posture."""


@dataclass(frozen=True)
class SequenceConfig:
    """Settings of the sequence pass.

    Args:
        cutoff_hz: low-pass cutoff; None picks ``min(6, 0.3 x fps)`` (6 Hz is usual for human
            motion; at the paper's 10 Hz the Nyquist limit is 5 Hz, so 3 Hz). 0 disables filtering.
        order: Butterworth order (applied forward and backward: zero phase).
        symmetric: both arms (and both legs) share lengths, radii and mirrored offsets.
        min_bend_deg: frames where a limb bends at least this much tell where it splits (``MIN_BEND_DEG``).
        min_bent_frames, min_bent_share: ... when ``max(min_bent_frames, min_bent_share x frames)``
            bends are seen (sides pooled if ``symmetric``); fewer: the human proportion (``normalized_model``).
        outlier_tolerance, reach_tolerance: frames whose torso or leg lengths (reach: head and arm
            lengths, which follow the pose) are off the sequence's median by more than this fraction
            are filled like frames without a posture (``OUTLIER_TOLERANCE``, ``REACH_TOLERANCE``).
        track_window: earlier frames that each frame's labels are compared with.
        limb_pose: ``"aim"`` (segments along the measured directions) or ``"ik"`` (two-link IK to the
            measured tip): how the model's limbs are posed in a frame; see ``pose``.
        collapsed_torso: frames whose torso curve collapsed into one node (``Posture.torso_seen`` False):
            ``"auto"`` (default) measures their head, arms and legs, labels them from the interpolated
            pose, poses them by the best-scoring fit; True: measured postures; False: filled like frames
            without one (measured: experiments/results/design_notes.md, section "collapsed_torso").
        fit_filled: fit the sequence's model into the voxels of frames without a posture
            (``Fill.FITTED``; from several starts, ``sequence.fit``), with this
            ``nssjax.refine.RefineConfig`` (True: ``FILL_FIT_STEPS`` steps at most, the rest
            ``RefineConfig``'s defaults); False or None leaves them interpolated
            (``Fill.INTERPOLATED`` / ``Fill.HELD``).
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

    def fill_fit_config(self) -> RefineConfig | None:
        """The ``RefineConfig`` that fits filled frames (``fit_filled``), or None when they stay
        interpolated."""
        f = self.fit_filled
        if f is None or f is False:
            return None
        if f is True:
            return RefineConfig(max_steps=FILL_FIT_STEPS)
        if isinstance(f, RefineConfig):
            return f
        raise InvalidInputError(f"fit_filled must be True, False, None or a nssjax.refine.RefineConfig, got {f!r}")

    def cutoff_for(self, fps: float) -> float:
        return min(6.0, 0.3 * fps) if self.cutoff_hz is None else float(self.cutoff_hz)
