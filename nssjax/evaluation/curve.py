"""Scoring recovered skeleton curves against synthetic ground truth.

Recovered limbs are matched to ground-truth limbs (``synth.LIMBS``) by the labels of their
voxels: a limb is the ground-truth limb most of its points belong to, one to one
(Hungarian assignment on the overlap counts).

:func:`score_curve` scores any curve graph (nodes ``(K, 3)`` mm, edges ``(E, 2)``: an NSS
skeleton curve, or a baseline's skeleton from :mod:`nssjax.baselines`) with metrics that need no
limb labels: the distance of the curve to the nearest true bone, and the *coverage* of each
true limb, the fraction of its length (along its bones, ``limb.joints``) that has a point of the
curve within a tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..geometry import segment_distance
from ..skeleton.prune import SkeletonCurve
from ..synth.groundtruth import SynthFrame
from ..synth.skeleton import LIMBS, PARTS

__all__ = ["CurveScore", "LimbScore", "SkeletonScore", "sample_segments", "score_curve", "score_skeleton"]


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
    from ..synth.skeleton import JOINT_PARENTS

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
    all_d = _distance_to_bones(curve.euclidean, frame)
    return SkeletonScore(
        n_limbs=curve.n_limbs,
        n_branching=len(curve.branching),
        topology_ok=curve.n_limbs == 5 and len(curve.branching) == 2,
        limbs=tuple(scores),
        unmatched_truth=tuple(limb.name for limb in LIMBS if limb.name not in matched),
        curve_to_bone_mm=float(all_d.mean()),
    )


def _distance_to_bones(points: np.ndarray, frame: SynthFrame) -> np.ndarray:
    """Distance (mm) of each point to the nearest bone of ``frame``'s skeleton."""
    a, b = _bones(frame)
    return segment_distance(points, a, b).min(axis=1)


def sample_segments(a, b, step_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along the segments ``a[k] -> b[k]`` (K, 3), each cut into pieces no longer than
    ``step_mm``: the pieces' midpoints and lengths (a zero-length segment gives its point, weight 0)."""
    a, b = np.asarray(a, dtype=np.float64).reshape(-1, 3), np.asarray(b, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(b - a, axis=1)
    n = np.maximum(np.ceil(length / step_mm), 1).astype(np.int64)
    seg = np.repeat(np.arange(len(a)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 0.5) / n[seg]
    return a[seg] + t[:, None] * (b - a)[seg], (length / n)[seg]


@dataclass(frozen=True)
class CurveScore:
    """How close a curve graph lies to the true bones, and how much of the five limbs it covers."""

    curve_to_bone_mm: float  # mean over the curve (by length; the nodes if it has no edges)
    curve_to_bone_median_mm: float
    node_to_bone_mm: float  # mean over the nodes alone (score_skeleton's curve_to_bone_mm)
    coverage: tuple[float, ...]  # per synth.LIMBS, in that order: fraction of the limb's length covered
    tolerance_mm: float
    covered_fraction: float  # a limb is covered when its coverage is at least this

    @property
    def limbs_covered(self) -> int:
        return int(sum(c >= self.covered_fraction for c in self.coverage))

    @property
    def all_covered(self) -> bool:
        return self.limbs_covered == len(LIMBS)

    def limb_coverage(self, truth: str) -> float:
        return self.coverage[[limb.name for limb in LIMBS].index(truth)]


def score_curve(
    nodes,
    edges,
    frame: SynthFrame,
    *,
    tolerance_mm: float | None = None,
    covered_fraction: float = 0.9,
    step_mm: float = 5.0,
) -> CurveScore:
    """Score the curve graph ``nodes`` (K, 3) mm / ``edges`` (E, 2) against ``frame``'s skeleton.

    The curve is the union of its edge segments and its nodes; distances to the bones are
    averaged along it by length (pieces of at most ``step_mm``). A true limb's point is covered
    when the curve passes within ``tolerance_mm`` of it (default: two voxel edges of
    ``frame.volume``, the tolerance the tests use for limb ends); its coverage is the covered
    fraction of its length, whichever part of the curve covers it.
    """
    from ..types import as_points

    p = as_points(nodes, "curve nodes")
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if len(p) == 0:
        nan = float("nan")
        return CurveScore(nan, nan, nan, (0.0,) * len(LIMBS), nan, covered_fraction)
    tol = 2.0 * frame.volume.voxel_mm if tolerance_mm is None else float(tolerance_mm)
    if len(e):
        pts, w = sample_segments(p[e[:, 0]], p[e[:, 1]], step_mm)
    else:
        pts, w = p, np.ones(len(p))
    d = _distance_to_bones(pts, frame)
    # the curve as segments: its edges, and every node as a point (isolated nodes count too)
    ca, cb = np.concatenate([p[e[:, 0]], p]), np.concatenate([p[e[:, 1]], p])
    cover = []
    for limb in LIMBS:
        chain = np.array([frame.joint(j) for j in limb.joints])
        q, qw = sample_segments(chain[:-1], chain[1:], step_mm)
        near = segment_distance(q, ca, cb).min(axis=1) <= tol
        cover.append(float(qw[near].sum() / max(qw.sum(), 1e-12)))
    return CurveScore(
        curve_to_bone_mm=float(np.average(d, weights=w)),
        curve_to_bone_median_mm=float(np.median(d)),
        node_to_bone_mm=float(_distance_to_bones(p, frame).mean()),
        coverage=tuple(cover),
        tolerance_mm=tol,
        covered_fraction=float(covered_fraction),
    )
