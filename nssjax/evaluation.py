"""Scoring recovered skeleton curves against synthetic ground truth.

Recovered limbs are matched to ground-truth limbs (``synth.LIMBS``) by the labels of their
voxels: a limb is the ground-truth limb most of its points belong to, one to one
(Hungarian assignment on the overlap counts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .skeleton.refine import SkeletonCurve
from .synth.groundtruth import SynthFrame
from .synth.shapes import segment_distance
from .synth.skeleton import LIMBS, PARTS

__all__ = ["LimbScore", "SkeletonScore", "score_skeleton"]


@dataclass(frozen=True)
class LimbScore:
    limb: int  # index into curve.limbs
    truth: str  # ground-truth limb name
    inside_fraction: float  # nodes whose voxel belongs to the limb's parts
    end_error_mm: float  # tip to the true extremity
    bone_distance_mm: float  # mean distance of the limb's nodes to the true bones


@dataclass(frozen=True)
class SkeletonScore:
    n_limbs: int
    n_branching: int
    topology_ok: bool  # five limbs at two branching nodes
    limbs: tuple[LimbScore, ...]
    unmatched_truth: tuple[str, ...]
    curve_to_bone_mm: float  # mean over all nodes of the distance to the nearest true bone

    def limb(self, truth: str) -> LimbScore | None:
        return next((s for s in self.limbs if s.truth == truth), None)


def _bones(frame: SynthFrame) -> tuple[np.ndarray, np.ndarray]:
    from .synth.skeleton import JOINT_PARENTS

    a, b = [], []
    for j, p in JOINT_PARENTS.items():
        if p is not None:
            a.append(frame.joint(p))
            b.append(frame.joint(j))
    return np.array(a), np.array(b)


def score_skeleton(curve: SkeletonCurve, frame: SynthFrame, point_indices: np.ndarray) -> SkeletonScore:
    """Score ``curve`` (on the graph points ``point_indices`` of ``frame.volume``)."""
    vol = frame.volume
    idx = vol.indices()[point_indices]
    point_labels = frame.labels[idx[:, 0], idx[:, 1], idx[:, 2]]
    limb_of_part = np.full(len(PARTS), -1)
    for li, limb in enumerate(LIMBS):
        for p in limb.parts:
            limb_of_part[PARTS.index(p)] = li
    overlap = np.zeros((curve.n_limbs, len(LIMBS)))
    for k in range(curve.n_limbs):
        lab = point_labels[curve.limb_points(k)]
        lab = lab[lab >= 0]
        gl = limb_of_part[lab]
        gl = gl[gl >= 0]
        overlap[k] = np.bincount(gl, minlength=len(LIMBS))[: len(LIMBS)]
    rows, cols = linear_sum_assignment(-overlap) if curve.n_limbs else (np.zeros(0, int), np.zeros(0, int))
    a, b = _bones(frame)
    scores = []
    for k, g in zip(rows, cols, strict=True):
        if overlap[k, g] == 0:
            continue
        limb, truth = curve.limbs[k], LIMBS[g]
        parts = [PARTS.index(p) for p in truth.parts]
        ijk = np.clip(vol.world_to_index(curve.euclidean[list(limb.nodes)]), 0, np.asarray(vol.shape) - 1)
        node_lab = frame.labels[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
        inside = float(np.mean(np.isin(node_lab, parts)))
        tip = curve.euclidean[limb.nodes[-1]]
        end_err = float(np.linalg.norm(tip - frame.joint(truth.end_joint)))
        chain = [frame.joint(j) for j in truth.joints]
        ca, cb = np.array(chain[:-1]), np.array(chain[1:])
        bone_d = float(segment_distance(curve.euclidean[list(limb.nodes)], ca, cb).min(axis=1).mean())
        scores.append(LimbScore(int(k), truth.name, inside, end_err, bone_d))
    matched = {s.truth for s in scores}
    all_d = segment_distance(curve.euclidean, a, b).min(axis=1)
    return SkeletonScore(
        n_limbs=curve.n_limbs,
        n_branching=len(curve.branching),
        topology_ok=curve.n_limbs == 5 and len(curve.branching) == 2,
        limbs=tuple(scores),
        unmatched_truth=tuple(limb.name for limb in LIMBS if limb.name not in matched),
        curve_to_bone_mm=float(all_d.mean()),
    )


