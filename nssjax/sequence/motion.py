"""A sequence's kinematic motion (the sequence pass's result) and its BVH export (Chu et al., step 8).

The BVH hierarchy is the normalized model: the root (``Hips``, the torso at the pelvis) with
position channels, offsets = the model's offsets and lengths, end sites at the bodies' distal
joints, the frame time from the capture rate. The rest pose stands upright with arms and legs
hanging down (``kinematics.model.rest_rotations``): a body's BVH rotation is its frame
relative to its rest frame, so BVH readers' forward kinematics reproduces ``Motion.joints``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from enum import Enum
from functools import cached_property
from pathlib import Path

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..frozenmap import FrozenMap, pickles_read_only
from ..io.bvh import BVH, bvh_from_rotations, write_bvh
from ..kinematics.model import JOINT_NAMES, KinematicModel, bvh_names, joint_positions, rest_rotations

__all__ = ["Fill", "Motion", "UNITS", "UP_AXES"]

UNITS = {"mm": 1.0, "cm": 0.1, "m": 0.001}
# world rotations from the volume's Z-up frame to the file's
UP_AXES = {"z": np.eye(3), "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])}


class Fill(Enum):
    """How a frame's pose was obtained."""

    MEASURED = "posture from the frame's own skeleton curve"
    INTERPOLATED = "no posture in this frame: interpolated from the nearest frames with one"
    HELD = "no posture in this frame, none before (or after) it: the nearest frame's pose held"
    FITTED = "no posture in this frame: the sequence's model fitted into its voxels"


@dataclass(frozen=True, eq=False)
class FramePoses:
    """Every frame's pose during the sequence pass: the root position (mm), each body's global
    rotation and how the pose was obtained (the steps fill and fit it; ``Motion`` holds the
    final one)."""

    root: Float[np.ndarray, "T 3"]
    rotations: Float[np.ndarray, "T B 3 3"]
    fill: tuple[Fill, ...]

    def where(self, *kinds: Fill) -> np.ndarray:
        """``(T,)`` True where the frame's fill is one of ``kinds``."""
        return np.array([f in kinds for f in self.fill], dtype=bool)


@pickles_read_only
@dataclass(frozen=True, eq=False)
class Motion:
    """The kinematic motion of a sequence, posed on its one normalized model.

    ``global_rotations[t, b]`` is body ``b``'s frame (Z along its axis) in frame ``t``,
    ``local_rotations`` the same relative to the parent (the joint angles; low-pass filtered),
    ``root_positions`` the pelvis (mm) and ``segments`` the model's body axes by forward
    kinematics. ``fill[t]`` says how frame ``t`` got its pose and ``reasons[t]`` why it had
    to be filled (None for measured frames). ``postures[t]`` is the frame's own model-free
    posture with the sequence's labels (None where there was none); ``measured_joints[t]`` its
    joints (``JOINT_NAMES`` order; NaN where none). ``arm1_side`` says which side of the body
    arm1 (and leg1) is on, ``"left"`` or ``"right"``, when the sequence pass could tell (knees bend
    forward), else None.
    """

    model: KinematicModel
    fps: float
    root_positions: Float[np.ndarray, "T 3"]
    global_rotations: Float[np.ndarray, "T B 3 3"]
    local_rotations: Float[np.ndarray, "T B 3 3"]
    segments: Float[np.ndarray, "T B 2 3"]
    fill: tuple[Fill, ...]
    reasons: tuple[str | None, ...]
    postures: tuple
    measured_joints: Float[np.ndarray, "T J 3"]
    results: tuple | None
    warnings: tuple[str, ...]
    timings: FrozenMap
    cutoff_hz: float | None
    arm1_side: str | None = None  # the side of the body arm1 and leg1 are on ("left", "right"), None: unknown

    def __post_init__(self) -> None:
        if self.arm1_side not in (None, "left", "right"):
            raise InvalidInputError(f"Motion.arm1_side must be 'left', 'right' or None, got {self.arm1_side!r}")

    ok = True  # ``run_sequence(..., throw=False)`` returns a Motion or a SequenceFailure (ok False)

    @property
    def n_frames(self) -> int:
        return int(self.root_positions.shape[0])

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @cached_property
    def joints(self) -> Float[np.ndarray, "T J 3"]:
        """The model's joints over time (mm), ``JOINT_NAMES`` order."""
        out = np.asarray(joint_positions(self.segments))
        out.flags.writeable = False
        return out

    def joint(self, name: str) -> Float[np.ndarray, "T 3"]:
        return self.joints[:, JOINT_NAMES.index(name)]

    @property
    def measured(self) -> np.ndarray:
        return np.array([f is Fill.MEASURED for f in self.fill])

    @property
    def own_posture(self) -> np.ndarray:
        """(T,) bool: the frame's pose comes from a posture of its own (``postures[t]``): the measured
        frames, and those whose torso, head and legs were measured while only their arms, against the
        torso, were fitted into the voxels (``Fill.FITTED`` with a posture)."""
        return np.array([P is not None for P in self.postures])

    def summary(self) -> str:
        counts = {f: sum(1 for g in self.fill if g is f) for f in Fill}
        parts = ", ".join(f"{n} {f.name.lower()}" for f, n in counts.items() if n)
        own = int(self.own_posture.sum())
        arms = own - counts[Fill.MEASURED]
        if arms > 0:
            parts += f" ({own} with a posture of their own, {arms} of them with only the arms fitted)"
        side = f", arm1 = {self.arm1_side} arm" if self.arm1_side else ", sides unknown"
        return f"{self.n_frames} frames at {self.fps:g} Hz: {parts}{side}"

    def as_bvh(self, *, channel_order: str = "ZXY", units: str = "mm", up: str = "z") -> BVH:
        """The motion as a BVH (``up="y"`` turns the volume's Z-up world into the Y-up of most tools)."""
        if units not in UNITS:
            raise InvalidInputError(f"units must be one of {sorted(UNITS)}, got {units!r}")
        if up not in UP_AXES:
            raise InvalidInputError(f"up must be one of {sorted(UP_AXES)}, got {up!r}")
        s, W = UNITS[units], UP_AXES[up]
        m = self.model
        Q = W @ rest_rotations(m)  # rest frames in the file's world
        G = W @ self.global_rotations  # (T, B, 3, 3)
        par = np.asarray(m.parents)
        offsets = np.zeros((len(m.bodies), 3))
        local = np.empty_like(G)
        for b, p in enumerate(m.parents):
            gb = G[:, b] @ Q[b].T  # the body's rotation from its rest frame
            if p < 0:
                local[:, b] = gb
            else:
                offsets[b] = s * (Q[p] @ m.offsets[b])
                local[:, b] = np.swapaxes(G[:, p] @ Q[p].T, -1, -2) @ gb
        names = bvh_names(self.arm1_side)
        ends = {names[b]: s * (Q[b] @ np.array([0.0, 0.0, m.lengths[b]])) for b in range(len(m.bodies))}
        root = s * (self.root_positions @ W.T)
        return bvh_from_rotations(names, par, offsets, root, local, 1.0 / self.fps, channel_order, ends)

    def to_bvh(self, path: str | os.PathLike, *, channel_order: str = "ZXY", units: str = "mm", up: str = "z") -> Path:
        """Write the motion as a BVH file (atomically)."""
        return write_bvh(path, self.as_bvh(channel_order=channel_order, units=units, up=up))
