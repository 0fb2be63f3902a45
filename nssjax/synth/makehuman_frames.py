"""Synthetic frames of the MakeHuman body with their ground truth: the body posed on target
joints, skinned and voxelized (``makehuman_frame``), or performing a joint motion on one grid
(``makehuman_motion_frames``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from jaxtyping import Float
from scipy import ndimage
from scipy.spatial import cKDTree

from ..errors import InvalidInputError
from ..types import Volume
from .artifacts import ArtifactModel
from .groundtruth import SynthFrame, SynthSequence, separability
from .makehuman_body import MakeHumanBody
from .makehuman_pose import _leg_length, pose_makehuman
from .makehuman_voxels import fit_capsules, voxelize_mesh
from .motions import JointMotion
from .skeleton import Proportions
from .voxelize import Grid, grid_for_bounds

__all__ = ["makehuman_frame", "makehuman_motion_frames"]


def makehuman_frame(
    body: MakeHumanBody,
    joints: Float[np.ndarray, "21 3"],
    voxel_mm: float = 50.0,
    *,
    grid: Grid | None = None,
    root_scale: float | None = None,
    z_offset_mm: float = 0.0,
    artifacts: ArtifactModel | None = None,
    rng: np.random.Generator | None = None,
    connectivity: int = 26,
    largest_component: bool = True,
) -> SynthFrame:
    """Pose, skin and voxelize the body on target joints, with its ground truth.

    Labels are the part of the nearest skin vertex; joints are the body's own posed joints
    (moved up by ``z_offset_mm`` with the skin). With ``largest_component`` only the largest
    26-connected component is kept: fingers thinner than a voxel can leave a few voxels
    apart from the hand (1 to 3 at 20 to 50 mm), which would disconnect the neighbour graph.
    """
    posed = pose_makehuman(body, joints, root_scale=root_scale)
    lift = np.array([0.0, 0.0, float(z_offset_mm)])
    return _frame_from_pose(
        body,
        posed.vertices + lift,
        posed.joints + lift,
        voxel_mm,
        grid,
        artifacts,
        rng,
        connectivity,
        largest_component,
    )


def _frame_from_pose(body, verts, J, voxel_mm, grid, artifacts, rng, connectivity, largest) -> SynthFrame:
    if grid is None:
        grid = grid_for_bounds(np.stack([verts.min(axis=0), verts.max(axis=0)]), voxel_mm)
    occ = voxelize_mesh(verts, body.triangles, grid)
    if largest and occ.any():
        comp, n = ndimage.label(occ, structure=np.ones((3, 3, 3), dtype=bool))
        if n > 1:
            occ = comp == 1 + int(np.argmax(np.bincount(comp.ravel())[1:]))
    labels = np.full(grid.shape, -1, dtype=np.int8)
    idx = np.argwhere(occ)
    if len(idx):
        centres = np.asarray(grid.origin) + idx * np.asarray(grid.voxel_size)
        _, nearest = cKDTree(verts).query(centres)
        labels[tuple(idx.T)] = body.part_labels[nearest]
    volume = Volume(occ, np.asarray(grid.voxel_size), np.asarray(grid.origin))
    caps = fit_capsules(body, verts, J)
    limbs = separability(labels, J, volume, caps, connectivity=connectivity)
    if artifacts is not None:
        volume, labels = artifacts.apply(volume, labels, rng if rng is not None else np.random.default_rng(0))
    return SynthFrame(volume, labels, J, caps, all(limbs.values()), limbs, None)


def makehuman_motion_frames(
    body: MakeHumanBody,
    motion: JointMotion,
    voxel_mm: float = 50.0,
    *,
    frames: Sequence[int] | None = None,
    root_scale: float | None = None,
    artifacts: ArtifactModel | None = None,
    seed: int = 0,
    connectivity: int = 26,
    largest_component: bool = True,
) -> SynthSequence:
    """The MakeHuman body performing a joint motion, voxelized on one grid for all frames.

    The whole motion is lifted so that its lowest skin point is on the floor (z = 0).
    """
    if frames is not None:
        motion = motion.subset(frames)
    if motion.n_frames == 0:
        raise InvalidInputError("the motion has no frames")
    if root_scale is None:
        root_scale = _leg_length(body.joints) / float(np.mean([_leg_length(J) for J in motion.joints]))
    poses = [pose_makehuman(body, J, root_scale=root_scale) for J in motion.joints]
    lo = np.min([p.vertices.min(axis=0) for p in poses], axis=0)
    hi = np.max([p.vertices.max(axis=0) for p in poses], axis=0)
    lift = np.array([0.0, 0.0, -lo[2]])
    grid = grid_for_bounds(np.stack([lo + lift, hi + lift]), voxel_mm)
    rng = np.random.default_rng(seed)
    out = tuple(
        _frame_from_pose(
            body, p.vertices + lift, p.joints + lift, voxel_mm, grid, artifacts, rng, connectivity, largest_component
        )
        for p in poses
    )
    return SynthSequence(f"makehuman_{motion.name}", motion.fps, out, Proportions(height_mm=body.stature_mm))
