"""Synthetic frames with ground truth: occupancy, part labels, joints, and separability.

A frame is *separable* when every limb's voxels touch the rest of the body only near the
joint where the limb attaches (the paper's "distinguishable limbs"): contacts between a limb's
voxels and any other part's, in the neighbourhood used by Isomap, all lie within a radius of
the limb's root joint. Frames where an arm touches the torso or the legs touch each other are
not separable, and NSS cannot be expected to find five limbs there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Bool, Float, Int

from ..errors import InvalidInputError
from ..types import Volume
from .artifacts import ArtifactModel
from .body import body_capsules
from .motions import JointMotion
from .shapes import Capsules, segment_distance
from .skeleton import ARTIFACT_LABEL, JOINTS, LIMBS, PARTS, Proportions, joint_index
from .voxelize import Grid, grid_for_bounds, voxelize_capsules

__all__ = ["SynthFrame", "SynthSequence", "synthesize_frame", "synthesize", "separability", "demo_volume"]

_OFFSETS_26 = np.array(
    [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)]
)


@dataclass(frozen=True, eq=False)
class SynthFrame:
    """One synthetic frame and its ground truth."""

    volume: Volume
    labels: Int[np.ndarray, "X Y Z"]  # -1 empty, else an index into PARTS
    joints: Float[np.ndarray, "21 3"]  # canonical JOINTS, mm
    capsules: Capsules
    separable: bool
    limb_separable: dict[str, bool] = field(default_factory=dict)
    pose: Float[np.ndarray, "21 3 3"] | None = None  # local rotations (procedural motions)

    def joint(self, name: str) -> np.ndarray:
        return self.joints[joint_index(name)]

    def part_mask(self, *parts: str) -> Bool[np.ndarray, "X Y Z"]:
        return np.isin(self.labels, [PARTS.index(p) for p in parts])


@dataclass(frozen=True, eq=False)
class SynthSequence:
    """Synthetic frames on one grid (so the sequence saves as one ``(T, X, Y, Z)`` file)."""

    name: str
    fps: float
    frames: tuple[SynthFrame, ...]
    proportions: Proportions

    @property
    def volumes(self) -> list[Volume]:
        return [f.volume for f in self.frames]

    @property
    def joints(self) -> Float[np.ndarray, "T 21 3"]:
        return np.stack([f.joints for f in self.frames])

    @property
    def separable(self) -> Bool[np.ndarray, " T"]:
        return np.array([f.separable for f in self.frames])

    def __len__(self) -> int:
        return len(self.frames)


def _neighbour_offsets(connectivity: int) -> np.ndarray:
    if connectivity not in (6, 18, 26):
        raise InvalidInputError(f"connectivity must be 6, 18 or 26, got {connectivity}")
    n1 = np.abs(_OFFSETS_26).sum(axis=1)
    return _OFFSETS_26[n1 <= {6: 1, 18: 2, 26: 3}[connectivity]]


def separability(
    labels: Int[np.ndarray, "X Y Z"],
    joints: Float[np.ndarray, "21 3"],
    volume: Volume,
    capsules: Capsules,
    *,
    connectivity: int = 26,
    slack_voxels: float = 1.5,
) -> dict[str, bool]:
    """Per limb: True when all its contacts with other parts lie near its root joint.

    The allowed radius around the root joint is 1.25 x (the limb's first radius + the largest
    radius of the capsules it attaches to there) plus ``slack_voxels`` voxels.
    """
    offs = _neighbour_offsets(connectivity)
    shape = np.asarray(labels.shape)
    idx = np.argwhere(labels >= 0)
    lab = labels[idx[:, 0], idx[:, 1], idx[:, 2]]
    limb_of_part = np.full(len(PARTS), -1)
    for li, limb in enumerate(LIMBS):
        for p in limb.parts:
            limb_of_part[PARTS.index(p)] = li
    point_limb = limb_of_part[lab]
    vs = volume.voxel_size
    out: dict[str, bool] = {}
    for li, limb in enumerate(LIMBS):
        mine = idx[(point_limb == li)]
        if len(mine) == 0:
            out[limb.name] = False
            continue
        root = joints[joint_index(limb.root_joint)]
        own = np.isin(capsules.label, [PARTS.index(p) for p in limb.parts])
        first = PARTS.index(limb.parts[-1] if limb.name == "head" else limb.parts[0])
        r_first = float(capsules.radius[capsules.label == first].max())
        # the parent capsules at the attachment: other capsules whose surface is within r_first
        # of the root joint
        d_root = segment_distance(root[None], capsules.a, capsules.b)[0] - capsules.radius
        at_root = (~own) & (d_root <= r_first)
        r_parent = float(capsules.radius[at_root].max()) if at_root.any() else 0.0
        allow = 1.25 * (r_first + r_parent) + slack_voxels * float(vs.max())
        ok = True
        for o in offs:
            nb = mine + o
            inside = np.all((nb >= 0) & (nb < shape), axis=1)
            nb_in, src = nb[inside], mine[inside]
            nl = labels[nb_in[:, 0], nb_in[:, 1], nb_in[:, 2]]
            other = (nl >= 0) & (nl != ARTIFACT_LABEL)
            other &= limb_of_part[np.clip(nl, 0, None)] != li
            if not other.any():
                continue
            contact = volume.origin + src[other] * vs
            if np.any(np.linalg.norm(contact - root, axis=1) > allow):
                ok = False
                break
        out[limb.name] = ok
    return out


def synthesize_frame(
    joints: Float[np.ndarray, "21 3"],
    voxel_mm: float = 50.0,
    *,
    prop: Proportions | None = None,
    grid: Grid | None = None,
    artifacts: ArtifactModel | None = None,
    rng: np.random.Generator | None = None,
    pose=None,
    connectivity: int = 26,
) -> SynthFrame:
    """Voxelize a capsule body on canonical joints and compute its ground truth."""
    J = np.asarray(joints, dtype=np.float64)
    if J.shape != (len(JOINTS), 3) or not np.all(np.isfinite(J)):
        raise InvalidInputError(f"joints must be a finite ({len(JOINTS)}, 3) array in mm, got {J.shape}")
    caps = body_capsules(J, prop)
    volume, labels = voxelize_capsules(caps, voxel_mm, grid=grid)
    limbs = separability(labels, J, volume, caps, connectivity=connectivity)
    if artifacts is not None:
        volume, labels = artifacts.apply(volume, labels, rng if rng is not None else np.random.default_rng(0))
    return SynthFrame(volume, labels, J, caps, all(limbs.values()), limbs, pose)


def synthesize(
    motion: JointMotion,
    voxel_mm: float = 50.0,
    *,
    artifacts: ArtifactModel | None = None,
    seed: int = 0,
    frames: Sequence[int] | None = None,
    connectivity: int = 26,
) -> SynthSequence:
    """Voxelize every frame of a motion on one grid that holds the whole motion."""
    if frames is not None:
        motion = motion.subset(frames)
    prop = motion.proportions
    bounds = []
    caps_all = [body_capsules(J, prop) for J in motion.joints]
    for c in caps_all:
        bounds.append(c.bounds())
    b = np.stack(bounds)
    grid = grid_for_bounds(np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)]), voxel_mm)
    rng = np.random.default_rng(seed)
    out = []
    for t, J in enumerate(motion.joints):
        pose = None if motion.local_rotations is None else motion.local_rotations[t]
        out.append(
            synthesize_frame(
                J, voxel_mm, prop=prop, grid=grid, artifacts=artifacts, rng=rng, pose=pose,
                connectivity=connectivity,
            )
        )
    return SynthSequence(motion.name, motion.fps, tuple(out), prop)


def demo_volume(voxel_mm: float = 50.0) -> Volume:
    """The built-in body: a 1.75 m capsule human standing with arms 35 deg out, legs apart."""
    from .motions import standing

    return synthesize_frame(standing().joints[0], voxel_mm).volume
