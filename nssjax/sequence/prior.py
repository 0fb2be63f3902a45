"""A proportional body model for a sequence in which NSS found five limbs in no frame.

When every frame's limbs touch (arms held against the torso through a whole walk), no frame
tells the body's lengths. The sequence pass then fits a model built from human proportions
instead, Drillis and Contini's segment table (fractions of stature ``H``), scaled to the
volumes: ``H`` is the median vertical extent of the frames' voxels, and the radii are scaled
so that the model's volume matches the voxels'. Every frame is then fitted into its voxels
(``fit.fit_filled``), starting from a standing pose (limbs hanging) at the first frame and
from the previous frame's fit after that. This is a model-based fallback, flagged as such
(``Fill.FITTED`` with the reason), not the model-free result.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from jaxtyping import Float

from ..errors import TopologyNotFoundError
from ..kinematics.body import BODIES, HEAD, TORSO
from ..kinematics.model import KinematicModel, rest_rotations

__all__ = ["PROPORTIONS", "proportional_model", "standing_pose"]

PROPORTIONS = {
    "hip_height": 0.530,  # hip joint above the floor
    "torso": 0.288,  # hip joint to shoulder level (0.818)
    "head": 0.118,  # shoulder level to the head's centre (0.936)
    "shoulder_half_width": 0.1295,  # half of the biacromial width 0.259
    "hip_half_width": 0.055,  # half the distance between the hip joint centres
    "upper_arm": 0.186,
    "lower_arm": 0.254,  # forearm 0.146 + hand 0.108: an arm runs to the end of the hand
    "thigh": 0.245,
    "shin": 0.246,  # to the ankle (0.039 above the floor)
}
"""Fractions of stature (Drillis and Contini; the hip half-width from joint-centre studies)."""

_RADII = {"torso": 0.085, "head": 0.060, "upper_arm": 0.026, "lower_arm": 0.022, "thigh": 0.046, "shin": 0.032}
"""Starting radii as fractions of stature, before scaling to the voxels' volume."""


def _stature(point_sets: Sequence[np.ndarray], voxel_mm: float) -> float:
    ext = [float(np.ptp(P[:, 2])) + voxel_mm for P in point_sets if len(P)]
    if not ext:
        raise TopologyNotFoundError("no frame has voxels: there is nothing to fit a body model into")
    return float(np.median(ext))


def proportional_model(point_sets: Sequence[np.ndarray], voxel_mm: float) -> KinematicModel:
    """The ``KinematicModel`` of a human of the volumes' height (see the module docstring)."""
    H = _stature(point_sets, voxel_mm)
    p = PROPORTIONS
    B = len(BODIES)
    lengths = np.zeros(B)
    radii = np.zeros(B)
    offsets = np.zeros((B, 3))
    lengths[TORSO], lengths[HEAD] = p["torso"] * H, p["head"] * H
    radii[TORSO], radii[HEAD] = _RADII["torso"] * H, _RADII["head"] * H
    offsets[HEAD] = (0.0, 0.0, lengths[TORSO])
    for limb, (up, lo), root in (
        ("arm", ("upper_arm", "lower_arm"), (0.0, p["shoulder_half_width"] * H, lengths[TORSO])),
        ("leg", ("thigh", "shin"), (0.0, p["hip_half_width"] * H, 0.0)),
    ):
        for i, side in ((1, -1.0), (2, 1.0)):  # arm1 (leg1) on the torso's -Y side, as normalize has it
            u, l_ = BODIES.index(f"{limb}{i}_upper"), BODIES.index(f"{limb}{i}_lower")
            lengths[u], lengths[l_] = p[up] * H, p[lo] * H
            radii[u], radii[l_] = _RADII[up] * H, _RADII[lo] * H
            offsets[u] = (root[0], side * root[1], root[2])
            offsets[l_] = (0.0, 0.0, lengths[u])
    # radii scaled so that the capsules' volume is the voxels' (median frame)
    n = float(np.median([len(P) for P in point_sets if len(P)]))
    v_vox = n * voxel_mm**3
    v_model = float(np.sum(np.pi * radii**2 * lengths) + 4.0 / 3.0 * np.pi * radii[HEAD] ** 3)
    radii *= float(np.clip(np.sqrt(v_vox / v_model), 0.6, 1.6))
    return KinematicModel(lengths=lengths, radii=radii, offsets=offsets)


def standing_pose(model: KinematicModel, points: Float[np.ndarray, "N 3"]) -> tuple[np.ndarray, np.ndarray]:
    """(root (3,), global rotations (B, 3, 3)): the model standing upright (+Z) over the voxels'
    centroid, shoulders along the horizontal principal axis of the upper body's voxels."""
    P = np.asarray(points, dtype=np.float64)
    lo, H = P[:, 2].min(), np.ptp(P[:, 2])
    band = P[(P[:, 2] > lo + 0.6 * H) & (P[:, 2] < lo + 0.85 * H)]
    band = band if len(band) >= 3 else P
    xy = band[:, :2] - band[:, :2].mean(0)
    w, V = np.linalg.eigh(xy.T @ xy)
    lateral = np.r_[V[:, -1], 0.0]
    R = np.column_stack([np.cross(lateral, [0.0, 0.0, 1.0]), lateral, [0.0, 0.0, 1.0]])  # X, Y, Z of the torso
    G = np.einsum("ij,bjk->bik", R, rest_rotations(model))
    return np.r_[P[:, :2].mean(0), lo + PROPORTIONS["hip_height"] * H], G
