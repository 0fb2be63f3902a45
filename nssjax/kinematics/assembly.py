"""A labelled, split body assembled (Chu et al., step 6, last part): segments, body frames, joint
angles, the voxels of each body and its radius.

Body frames (columns X, Y, Z): torso Z = pelvis -> chest, X = Z x (arm1 root - arm2 root);
head Z = head centre - chest; every other body Z along its segment and X = parent X x own Z.
Joint angles are each body's rotation relative to its parent (``local_rotations``).

The legs part at the crotch, below the hip joints, so (``PostureConfig.hip_from_crotch``) the
pelvis is raised a thigh radius along the torso axis and each hip is where its thigh line meets
that level. Where a few-camera hull fills the gap between the thighs, the legs part far below
the hips (the shared 4-camera recording: legs of 460-730 mm beside a 660-790 mm torso, against
720-950 beside 520-690 where they part): ``merged_thighs`` tells such legs (shorter than the
torso, yet each thicker than either arm and longer than the head, so not arms taken for legs)
and ``raise_merged_hips`` raises the pelvis up the torso until the legs have a human's
leg-to-torso ratio (``Posture.hips_seen`` False: the sequence's model takes its torso and legs
from the frames that see the hips, and poses such a frame from its chest). The torso cylinder,
extended from the pelvis to the head sphere, takes back the limb-root voxels inside it
(shoulders, tops of the thighs) before the radii are measured.

Radii: a segment's voxels (each limb voxel goes to the nearer of its two segments) give the
median distance ``d`` to the segment's axis; for a solid cylinder of radius ``r`` that median
is ``r / sqrt(2)``, so ``radius = sqrt(2) d``; for the head sphere the median distance to the
centre is ``r / 2^(1/3)``, so ``radius = 2^(1/3) d``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..geometry import line_distance, segment_distance, unit
from .body import ARMS, BODIES, BODY_PARENTS, HEAD, LEG_TO_HEAD, LEGS, THIGHS, TORSO, UPPER, lower, upper
from .limbs import LimbPosture
from .rotations import frame_from_z_axis, local_rotations

__all__ = ["Assembly", "assemble", "merged_thighs", "raise_hips", "raise_merged_hips"]


@dataclass(frozen=True, eq=False)
class Assembly:
    """Segments, frames, joint angles, voxel-to-body assignment and radii of a labelled body."""

    segments: Float[np.ndarray, "B 2 3"]
    global_rotations: Float[np.ndarray, "B 3 3"]
    local_rotations: Float[np.ndarray, "B 3 3"]
    point_body: Int[np.ndarray, " N"]
    radii: Float[np.ndarray, " B"]


def assemble(
    pelvis, chest, head_centre, head: LimbPosture, limbs4: tuple[LimbPosture, ...], side, pts, pnode, curve, swallowed
) -> Assembly:
    """Segments, frames, local rotations, voxel-to-body assignment and radii of a labelled body;
    ``limbs4`` in body order (arm1, arm2, leg1, leg2), ``side`` = arm1 root - arm2 root."""
    segments = np.zeros((len(BODIES), 2, 3))
    segments[TORSO] = (pelvis, chest)
    segments[HEAD] = (chest, head_centre)
    for i, lp in enumerate(limbs4):
        segments[upper(i)] = (lp.root, lp.bend)
        segments[lower(i)] = (lp.bend, lp.tip)

    G = np.zeros((len(BODIES), 3, 3))
    z_t = chest - pelvis
    G[TORSO] = frame_from_z_axis(z_t, np.cross(z_t, side))
    for b in range(1, len(BODIES)):
        p = BODY_PARENTS[b]
        z = segments[b, 1] - segments[b, 0]
        hint = np.cross(G[p][:, 0], z)
        if np.linalg.norm(hint) <= 1e-6 * np.linalg.norm(z):  # parent X along this axis: use parent Y
            hint = np.cross(G[p][:, 1], z)
        G[b] = frame_from_z_axis(z, hint)
    L = local_rotations(G, np.array(BODY_PARENTS))

    point_body = np.full(len(pts), -1, dtype=np.int64)
    trunk = curve.branch[pnode] < 0
    point_body[trunk | np.isin(pnode, swallowed)] = TORSO
    point_body[np.isin(pnode, head.nodes)] = HEAD
    radii = np.full(len(BODIES), np.nan)
    for i, lp in enumerate(limbs4):
        limb_nodes = [n for n in curve.limbs[lp.limb].nodes if n not in swallowed]
        idx = np.flatnonzero(np.isin(pnode, limb_nodes))
        up, lo = segments[upper(i)], segments[lower(i)]
        d = segment_distance(pts[idx], np.stack([up[0], lo[0]]), np.stack([up[1], lo[1]]))
        point_body[idx] = np.where(d[:, 0] <= d[:, 1], upper(i), lower(i))
    # the torso cylinder, extended from the pelvis to the head sphere, takes back the voxels of
    # the limb roots inside it (shoulders and the tops of the thighs merged into the torso)
    trunk_pts = pts[point_body == TORSO]
    head_pts = pts[point_body == HEAD]
    if len(trunk_pts) and len(head_pts):
        r_torso = np.sqrt(2) * float(np.median(line_distance(trunk_pts, pelvis, chest)))
        r_head = 2 ** (1 / 3) * float(np.median(np.linalg.norm(head_pts - head_centre, axis=1)))
        axis = unit(chest - pelvis)
        top = max(float((head_centre - pelvis) @ axis) - r_head, float((chest - pelvis) @ axis))
        along = (pts - pelvis) @ axis
        inside = (line_distance(pts, pelvis, chest) <= r_torso) & (along >= 0.0) & (along <= top)
        point_body[inside & np.isin(point_body, UPPER)] = TORSO
    for b in range(len(BODIES)):
        sel = pts[point_body == b]
        if b == HEAD:
            if len(sel):
                radii[b] = 2 ** (1 / 3) * float(np.median(np.linalg.norm(sel - head_centre, axis=1)))
        elif len(sel):
            radii[b] = np.sqrt(2) * float(np.median(line_distance(sel, *segments[b])))
    return Assembly(segments, G, L, point_body, radii)


def raise_hips(pelvis, chest, limbs4: tuple[LimbPosture, ...], radii) -> tuple[np.ndarray, tuple[LimbPosture, ...]]:
    """The pelvis at hip height, about a thigh radius above the crotch node where the legs part,
    and each hip where its thigh line meets that level (a thigh pointing down the torso);
    unchanged when the thighs have no radius."""
    r_thigh = np.nanmean(radii[list(THIGHS)])
    z_t = unit(chest - pelvis)
    if not np.isfinite(r_thigh):
        return pelvis, limbs4
    pelvis = pelvis + r_thigh * z_t
    out = list(limbs4)
    for i in LEGS:
        lp = out[i]
        d = unit(lp.bend - lp.root)
        c = float(d @ z_t)
        if c < -0.5:  # the thigh points down the torso: meet the hip level
            out[i] = dataclasses.replace(lp, root=lp.root + float((pelvis - lp.root) @ z_t) / c * d)
    return pelvis, tuple(out)


def _leg_length(lp: LimbPosture, root) -> float:
    return float(np.linalg.norm(lp.bend - root) + np.linalg.norm(lp.tip - lp.bend))


def merged_thighs(pelvis, chest, head_mm: float, limbs4: tuple[LimbPosture, ...], leg_to_torso: float) -> bool:
    """Whether the legs part below the hips: the shorter leg under ``leg_to_torso`` x the torso,
    yet each leg holds more voxels than either arm and is ``LEG_TO_HEAD`` x the head (``limbs4``
    in body order)."""
    torso = float(np.linalg.norm(chest - pelvis))
    legs = [limbs4[i] for i in LEGS]
    short = min(_leg_length(lp, lp.root) for lp in legs)
    thick = min(lp.n_points for lp in legs) > max(limbs4[i].n_points for i in ARMS)
    return bool(short < leg_to_torso * torso and thick and short >= LEG_TO_HEAD * head_mm)


def raise_merged_hips(pelvis, chest, limbs4: tuple[LimbPosture, ...], leg_to_torso: float):
    """The pelvis moved up the torso axis, and the hips with it, until the shorter leg (root,
    bend, tip) is ``leg_to_torso`` x the torso (bisection; at most half the torso)."""
    z = unit(chest - pelvis)
    torso = float(np.linalg.norm(chest - pelvis))

    def gap(d: float) -> float:
        short = min(_leg_length(limbs4[i], limbs4[i].root + d * z) for i in LEGS)
        return short - leg_to_torso * (torso - d)

    lo, hi = 0.0, 0.5 * torso
    if gap(hi) < 0.0:
        lo = hi
    else:
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) < 0.0 else (lo, mid)
    d = hi if lo < hi else lo
    out = list(limbs4)
    for i in LEGS:
        out[i] = dataclasses.replace(out[i], root=out[i].root + d * z)
    return pelvis + d * z, tuple(out)
