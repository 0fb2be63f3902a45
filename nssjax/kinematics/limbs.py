"""Each labelled limb split at its bend (Chu et al., step 6, second half): root, bend and tip.

The paper's bend is the node with the largest angle between (limb root -> tip) and (limb root ->
node); but every node of a straight upper segment has that same angle, so among the nodes at
least ``min_bend_fraction`` of the root-tip distance from the root (near the root a voxel of
zig-zag gives large angles) the bend is the node farthest from the root-tip line, and the
paper's angle at that node decides whether the limb is bent: under ``bend_threshold_deg`` there
is no split (``bent=False``; both segments lie on one line fitted to the limb's nodes, the
sequence pass decides the lengths). The default is 5 degrees, not 10: the limb root sits a few
nodes down the limb (the shoulder is merged into the chest node), so a 15-20 degree elbow gives
only 4-9 degrees at the root, and at 10 the walking arms' unsplit upper arms came out 10-12
degrees off. Bent limbs get a line fitted to the nodes on either side of the bend; root and tip
are the end nodes projected onto their line, the bend the lines' closest point (or the bend node
when that is far off).

Before all this an end effector (a foot at about 90 degrees to the shin) is cut off: a terminal
part shorter than ``effector_fraction`` of the limb (but at least a tenth of it) that turns by
more than ``effector_turn_deg`` from the direction of the ``effector_window_mm`` of curve before
it; the limb's tip becomes the node where it turns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from ..geometry import angle_deg
from .settings import PostureConfig

__all__ = ["LimbPosture", "split_limb"]


@dataclass(frozen=True, eq=False)
class LimbPosture:
    """One labelled limb: its joints (root, bend, tip, mm) and how it was split."""

    label: str  # "head", "arm1", "arm2", "leg1", "leg2"
    limb: int  # index into SkeletonCurve.limbs
    attach: int  # branching node (chest or pelvis)
    nodes: tuple[int, ...]  # curve nodes from the one next to the attach node to the (possibly cut) tip
    root: Float[np.ndarray, " 3"]
    bend: Float[np.ndarray, " 3"]  # on the root-tip line when not bent
    tip: Float[np.ndarray, " 3"]
    bend_node: int  # curve node chosen as the bend (-1 for the head)
    bend_angle_deg: float  # the largest angle (root->tip, root->node); 0 for the head
    bent: bool  # bend_angle_deg >= the threshold: the limb was split there
    effector_cut: int  # nodes cut off the tip as an end effector (a foot), 0 if none
    n_points: int  # voxels of the limb


def fit_line(P: np.ndarray, orient: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and unit principal direction (oriented along ``orient``) of points ``P``."""
    c = P.mean(axis=0)
    if len(P) < 2:
        n = np.linalg.norm(orient)
        return c, (orient / n if n > 1e-12 else orient)
    d = np.linalg.svd(P - c, full_matrices=False)[2][0]
    return c, (d if float(d @ orient) >= 0 else -d)


def closest_midpoint(c1, d1, c2, d2) -> np.ndarray | None:
    """Midpoint of the closest points of two lines; None when they are nearly parallel."""
    b = float(d1 @ d2)
    den = 1.0 - b * b
    if den < 1e-6:
        return None
    w = c1 - c2
    t1 = (b * float(d2 @ w) - float(d1 @ w)) / den
    t2 = (float(d2 @ w) - b * float(d1 @ w)) / den
    return 0.5 * ((c1 + t1 * d1) + (c2 + t2 * d2))


def cut_effector(
    P: np.ndarray, arc: np.ndarray, fraction: float, turn_deg: float, window_mm: float, min_fraction: float = 0.1
) -> int:
    """Index of the last node to keep (``len(P) - 1`` when there is no end effector)."""
    last = len(P) - 1
    total = arc[-1]
    best, best_turn = last, turn_deg
    for k in range(1, last):
        if total - arc[k] > fraction * total:
            continue
        if np.linalg.norm(P[last] - P[k]) < min_fraction * total:
            continue
        back = int(np.searchsorted(arc, arc[k] - window_mm, side="right")) - 1
        back = max(0, min(back, k - 1))
        d_in, d_out = P[k] - P[back], P[last] - P[k]
        if np.linalg.norm(d_in) < 1e-9 or np.linalg.norm(d_out) < 1e-9:
            continue
        turn = float(angle_deg(d_in, d_out[None])[0])
        if turn > best_turn:
            best, best_turn = k, turn
    return best


def split_limb(
    label: str, k: int, curve, E: np.ndarray, pnode: np.ndarray, swallowed: tuple[int, ...], config: PostureConfig
) -> LimbPosture:
    """Limb ``k`` of ``curve`` (its nodes at ``E``; ``pnode`` each voxel's node) as root, bend and
    tip, the nodes in ``swallowed`` (torso) left out; the head is not split."""
    limb = curve.limbs[k]
    nodes = [n for n in limb.nodes if n not in swallowed]
    n_points = int(np.count_nonzero(np.isin(pnode, nodes)))
    P = E[nodes]
    if label == "head":
        return LimbPosture(label, k, int(limb.attach), tuple(nodes), P[0], P[0], P[-1], -1, 0.0, False, 0, n_points)
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    keep = (
        cut_effector(P, seg, config.effector_fraction, config.effector_turn_deg, config.effector_window_mm)
        if len(P) > 3
        else len(P) - 1
    )
    cut = len(P) - 1 - keep
    nodes, P = nodes[: keep + 1], P[: keep + 1]
    root, tip = P[0], P[-1]
    rt = tip - root
    dist = np.linalg.norm(P - root, axis=1)
    cand = np.flatnonzero((dist >= config.min_bend_fraction * np.linalg.norm(rt)) & (np.arange(len(P)) < len(P) - 1))
    if len(cand) == 0 or np.linalg.norm(rt) < 1e-9:
        cand = np.arange(len(P))
    ang = angle_deg(rt, P[cand] - root)
    # every node of a straight upper segment has the same angle: of those, the bend is the
    # farthest from the root-tip line (the node where the angle starts to fall)
    off = np.linalg.norm(P[cand] - root, axis=1) * np.sin(np.radians(ang))
    j = int(cand[int(np.argmax(off))])
    angle = float(ang[int(np.argmax(off))])
    # lines fitted to the nodes on either side of the bend; joints on those lines
    c_up, d_up = fit_line(P[: j + 1], rt)
    c_lo, d_lo = fit_line(P[j:], rt)
    bent = angle >= config.bend_threshold_deg
    if bent:
        bend = closest_midpoint(c_up, d_up, c_lo, d_lo)
        if bend is None or np.linalg.norm(bend - P[j]) > 0.1 * np.linalg.norm(rt):
            bend = P[j]
        root = c_up + float((P[0] - c_up) @ d_up) * d_up
        tip = c_lo + float((P[-1] - c_lo) @ d_lo) * d_lo
    else:
        c, d = fit_line(P, rt)
        root = c + float((P[0] - c) @ d) * d
        tip = c + float((P[-1] - c) @ d) * d
        rt = tip - root
        t = float(np.clip((P[j] - root) @ rt / float(rt @ rt), 0.2, 0.8)) if rt @ rt > 0 else 0.5
        bend = root + t * rt
    return LimbPosture(label, k, int(limb.attach), tuple(nodes), root, bend, tip, nodes[j], angle, bent, cut, n_points)
