"""Volume to posture (Chu et al., step 6): one frame's skeleton curve to a two-link-limb body.

Assumed topology only: a torso between two branching nodes (or within one) and five limbs.
The branching node with three limbs is the *chest*, the one with two the *pelvis*; the shortest chest limb
is the *head*, the other two are the arms, the pelvis limbs the legs. Labels are consistent
but not semantic (``arm1`` / ``arm2``, ``leg1`` / ``leg2``): ``arm1`` is the arm of the lower
limb index of the curve, ``leg1`` the leg on the same side of the body as ``arm1``.

Each limb is split at its bend. The paper's bend is the node with the largest angle between
(limb root -> tip) and (limb root -> node); but every node of a straight upper segment has
that same angle, so among the nodes at least ``min_bend_fraction`` of the root-tip distance
from the root (near the root a voxel of zig-zag gives large angles) the bend is the node
farthest from the root-tip line, and the paper's angle at that node decides whether the limb
is bent: under ``bend_threshold_deg`` there is no split (``bent=False``; both segments lie on
one line fitted to the limb's nodes, the sequence pass decides the lengths). The default is
5 degrees, not 10: the limb root sits a few nodes down the limb (the shoulder is merged into
the chest node), so a 15-20 degree elbow gives only 4-9 degrees at the root, and at 10 the
walking arms' unsplit upper arms came out 10-12 degrees off. Bent limbs get a line fitted to
the nodes on either side of the bend; root and tip are the end nodes projected onto their
line, the bend the lines' closest point (or the bend node when that is far off).
Before all this an end effector (a foot at about 90 degrees to the shin) is cut off: a
terminal part shorter than ``effector_fraction`` of the limb (but at least a tenth of it) that
turns by more than ``effector_turn_deg`` from the direction of the ``effector_window_mm`` of
curve before it; the limb's tip becomes the node where it turns.

Arms that lie against the upper torso (hanging at the sides, folded in front) leave it below
the shoulders, so the chest's branching node sits low and the head's limb holds the upper
torso. Its nodes show it: wider than the head, then the neck (the narrowest node before the
head's widest), then the head. The chest moves up to the last of those wide nodes, below the
neck (``neck_chest``), and their voxels go to the torso. When the arms then leave the torso
more than ``max_arm_drop`` of the torso's length below the chest, their upper parts are not
seen: ``Posture.arms_seen`` is False, the arms' joints are those of the parts that are seen
(a forearm and hand) and the sequence pass takes only the torso, head, legs and hands from
such a frame (capsule 10_01 at 25 mm: arms leaving 200-280 mm below the neck gave every such
frame a chest 250 mm low, and the sequence's model from them a torso of 377 mm, true 639).

When the arms hang straight down against the torso, their curves leave it as low as the
legs', and the torso's own curve collapses into one branching node that holds all five limbs
(capsule 10_01 at 25 mm: 13 of 30 frames; 131_01: 4, two of them separable). The torso is
then that node: the legs are the two longest limbs, the head is found among the other three as
at a chest, the pelvis and chest are the median of the node's voxels within a band at either
end of the axis from the legs' first nodes to the head limb's (``_one_node``), leading leg
nodes as wide as a torso go to the torso (``_torso_in_leg``), and the arms, which leave the
torso where their curves begin, are seen from the shoulder only if that is within
``max_arm_drop`` of the torso's length below the chest.

The head is the shortest chest limb, as in the paper, unless one chest limb is
``head_width_ratio`` (1.4) times wider than both others: with the arms against the torso the
head's limb holds the upper torso and can be longer than the forearms the arms' limbs are
(capsule 10_01 at 25 mm: head limbs 660-690 mm, arms 630-680). A head is 1.5-2.5 times as
wide as an arm's limb in directly voxelized frames and 1.1-1.7 with 8 cameras; the widest
chest limb that was not the head was at most 1.22 times the next (capsules and MakeHuman,
10_01, fair1_jumping, fair1_zombie, walking).

Chest and pelvis are the median of their branching node's voxels (the node position itself is
pulled off the midline by the limbs merged into it); the head centre is the mean of the head
limb's voxels. The legs part at the crotch, below the hip joints, so (``hip_from_crotch``)
the pelvis is raised a thigh radius along the torso axis and each hip is where its thigh line
meets that level. The torso cylinder, extended from the pelvis to the head sphere, takes back
the limb-root voxels inside it (shoulders, tops of the thighs) before the radii are measured.

Body frames (columns X, Y, Z): torso Z = pelvis -> chest, X = Z x (arm1 root - arm2 root);
head Z = head centre - chest; every other body Z along its segment and X = parent X x own Z.
Joint angles are each body's rotation relative to its parent (``local_rotations``).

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

from ..errors import InvalidInputError, TopologyNotFoundError
from ..geometry import segment_distance
from ..types import frozen
from .rotations import frame_from_z_axis, local_rotations

__all__ = ["BODIES", "BODY_PARENTS", "LIMB_LABELS", "LimbPosture", "Posture", "frame_lengths", "posture"]

BODIES: tuple[str, ...] = (
    "torso", "head",
    "arm1_upper", "arm1_lower", "arm2_upper", "arm2_lower",
    "leg1_upper", "leg1_lower", "leg2_upper", "leg2_lower",
)  # fmt: skip
BODY_PARENTS: tuple[int, ...] = (-1, 0, 0, 2, 0, 4, 0, 6, 0, 8)
LIMB_LABELS: tuple[str, ...] = ("head", "arm1", "arm2", "leg1", "leg2")

LEG_TORSO_RATIO = 1.6
"""A leg limb's leading nodes this many times wider than its median node are lower torso
(``_torso_in_leg``): a thigh's node is 75-95 mm wide at 25 mm, a torso's 160-190 (capsule
131_01, whose torso curve collapsed into its one branching node, left it on one leg's limb)."""


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between ``u`` (3,) and each row of ``v`` (K, 3), in degrees."""
    nu = np.linalg.norm(u)
    nv = np.linalg.norm(v, axis=-1)
    c = (v @ u) / np.maximum(nu * nv, 1e-12)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def _axis_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points to the infinite line through a and b."""
    d = _unit(b - a)
    rel = points - a
    return np.linalg.norm(rel - (rel @ d)[:, None] * d, axis=-1)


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


@dataclass(frozen=True, eq=False)
class Posture:
    """One frame's posture: labelled limbs, joint positions, body frames, rotations and radii.

    ``bodies[b]`` has parent ``parents[b]`` (``-1``: the torso, the root); ``segments[b]`` is
    its axis from the proximal to the distal joint (mm; the head's runs from the chest node to
    the head centre); ``global_rotations[b]`` its frame (columns X, Y, Z, Z along the axis)
    and ``local_rotations[b]`` the rotation relative to its parent (``R_parent^T R``; the
    torso keeps its global one); ``radii[b]`` the cylinder radius (the head: sphere radius).
    """

    bodies: tuple[str, ...]
    parents: tuple[int, ...]
    segments: Float[np.ndarray, "B 2 3"]
    global_rotations: Float[np.ndarray, "B 3 3"]
    local_rotations: Float[np.ndarray, "B 3 3"]
    radii: Float[np.ndarray, " B"]
    limbs: tuple[LimbPosture, ...]  # in LIMB_LABELS order
    pelvis: Float[np.ndarray, " 3"]  # the pelvis branching node
    chest: Float[np.ndarray, " 3"]  # the chest branching node
    head_centre: Float[np.ndarray, " 3"]
    point_body: Int[np.ndarray, " N"]  # body index of each graph point (-1: unassigned)
    arms_seen: bool = True  # False: the arms leave the torso far below the neck (upper arms against it)
    arm_drop_mm: float = 0.0  # how far below the chest (at the neck) the arms' branching node is
    torso_seen: bool = True  # False: the torso's curve collapsed into one branching node (``_one_node``)

    def body(self, name: str) -> int:
        return self.bodies.index(name)

    def limb(self, label: str) -> LimbPosture:
        return next(lp for lp in self.limbs if lp.label == label)

    def direction(self, name: str) -> Float[np.ndarray, " 3"]:
        """Unit axis of body ``name`` (proximal to distal)."""
        s = self.segments[self.body(name)]
        return _unit(s[1] - s[0])

    @property
    def joints(self) -> dict[str, np.ndarray]:
        """Joint positions by name: pelvis, chest, head, and ``<limb>_root/_bend/_tip``."""
        out = {"pelvis": self.pelvis, "chest": self.chest, "head": self.head_centre}
        for lp in self.limbs:
            out[f"{lp.label}_root"], out[f"{lp.label}_tip"] = lp.root, lp.tip
            if lp.label != "head":
                out[f"{lp.label}_bend"] = lp.bend
        return out


def frame_lengths(P: Posture) -> np.ndarray:
    """(6,): torso, head, and the four limbs' root-bend-tip lengths of one frame (mm); NaN for
    arms the frame does not see from the shoulder (``Posture.arms_seen``)."""
    out = [np.linalg.norm(P.chest - P.pelvis), np.linalg.norm(P.head_centre - P.chest)]
    for lab in LIMB_LABELS[1:]:
        lp = P.limb(lab)
        seen = P.arms_seen or not lab.startswith("arm")
        out.append(np.linalg.norm(lp.bend - lp.root) + np.linalg.norm(lp.tip - lp.bend) if seen else np.nan)
    return np.asarray(out, dtype=np.float64)


def _topology(curve) -> tuple[int, int, list[int], list[int]]:
    """(chest node, pelvis node, chest limbs, pelvis limbs). One branching node holding all five
    limbs (the torso's own curve collapsed into it: ``_one_node``) is returned as both, with all
    five limbs at the chest and none at the pelvis; the caller tells the legs apart."""
    by_attach: dict[int, list[int]] = {}
    for k, limb in enumerate(curve.limbs):
        by_attach.setdefault(int(limb.attach), []).append(k)
    counts = sorted(len(v) for v in by_attach.values())
    if curve.n_limbs == 5 and len(curve.branching) == 1 and counts == [5]:
        node = next(iter(by_attach))
        return node, node, sorted(by_attach[node]), []
    if curve.n_limbs != 5 or len(curve.branching) != 2 or counts != [2, 3]:
        detail = ", ".join(f"node {b}: {len(v)}" for b, v in sorted(by_attach.items())) or "none"
        raise TopologyNotFoundError(
            f"posture needs five limbs at two branching nodes (three at the chest, two at the pelvis) or at one "
            f"(the torso within it); the skeleton curve has {curve.n_limbs} limb(s) at {len(curve.branching)} "
            f"branching node(s) (limbs per node: {detail}). Limbs that touch each other or the torso merge in the "
            f"volume: such frames need the sequence's model (second pass)"
        )
    chest = next(b for b, v in by_attach.items() if len(v) == 3)
    pelvis = next(b for b, v in by_attach.items() if len(v) == 2)
    return chest, pelvis, sorted(by_attach[chest]), sorted(by_attach[pelvis])


def _torso_in_leg(width: dict[int, float], nodes, ratio: float = LEG_TORSO_RATIO) -> int:
    """How many of a leg limb's first nodes are torso: the leading nodes ``ratio`` times wider
    than the leg's median node width (the lower torso that a collapsed torso curve left on the
    leg's limb); the leg keeps at least three nodes."""
    w = np.array([width[int(n)] for n in nodes])
    if len(w) < 4:
        return 0
    typical = float(np.median(w[w > 0])) if np.any(w > 0) else 0.0
    n = 0
    while n < len(w) - 3 and w[n] > ratio * typical > 0:
        n += 1
    return n


def _one_node(E, pts, pnode, node: int, head: int, legs: list[int], curve, width) -> tuple[np.ndarray, np.ndarray]:
    """(pelvis, chest) of a torso collapsed into one branching node: its voxels' median in
    the band, one leg width deep, at either end of the axis from the legs' first nodes to the
    head limb's first node."""
    q = pts[pnode == node]
    top = E[curve.limbs[head].nodes[0]]
    bottom = np.mean([E[curve.limbs[k].nodes[0]] for k in legs], axis=0)
    if len(q) < 3:
        return bottom, top
    u = _unit(top - bottom)
    s = (q - bottom) @ u
    w = [width[int(n)] for k in legs for n in curve.limbs[k].nodes[:3]]
    band = max(float(np.median(w)) if w else 0.0, 1e-6)
    pelvis = np.median(q[s <= s.min() + band], axis=0)
    chest = np.median(q[s >= s.max() - band], axis=0)
    return pelvis, chest


def _fit_line(P: np.ndarray, orient: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and unit principal direction (oriented along ``orient``) of points ``P``."""
    c = P.mean(axis=0)
    if len(P) < 2:
        return c, _unit(orient)
    d = np.linalg.svd(P - c, full_matrices=False)[2][0]
    return c, (d if float(d @ orient) >= 0 else -d)


def _closest_midpoint(c1, d1, c2, d2) -> np.ndarray | None:
    """Midpoint of the closest points of two lines; None when they are nearly parallel."""
    b = float(d1 @ d2)
    den = 1.0 - b * b
    if den < 1e-6:
        return None
    w = c1 - c2
    t1 = (b * float(d2 @ w) - float(d1 @ w)) / den
    t2 = (float(d2 @ w) - b * float(d1 @ w)) / den
    return 0.5 * ((c1 + t1 * d1) + (c2 + t2 * d2))


def _cut_effector(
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
        turn = float(_angle_deg(d_in, d_out[None])[0])
        if turn > best_turn:
            best, best_turn = k, turn
    return best


def _node_widths(pts: np.ndarray, pnode: np.ndarray, nodes) -> np.ndarray:
    """Cross-section width of each curve node: sqrt(2) x the median distance of its voxels to
    their centroid (a disc's radius; 0 for a node with fewer than three voxels)."""
    out = np.zeros(len(nodes))
    for k, n in enumerate(nodes):
        q = pts[pnode == n]
        if len(q) >= 3:
            out[k] = np.sqrt(2.0) * float(np.median(np.linalg.norm(q - q.mean(axis=0), axis=1)))
    return out


def _torso_in_head(E: np.ndarray, width: dict[int, float], start: np.ndarray, nodes) -> int:
    """How many of the head limb's first nodes are torso: the nodes before the neck (the
    narrowest node proximal to the head's widest node, which lies in the limb's distal half)
    up to the last one wider than the head. 0 when the limb starts at the neck. ``width``:
    each node's ``_node_widths``."""
    if len(nodes) < 3:
        return 0
    P = np.vstack([start, E[list(nodes)]])
    arc = np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))  # of each head node from the chest
    w = np.array([width[int(n)] for n in nodes])
    distal = np.flatnonzero(arc >= 0.5 * arc[-1])
    j_head = int(distal[np.argmax(w[distal])])
    if j_head < 2 or w[j_head] <= 0:
        return 0
    proximal = np.flatnonzero(w[:j_head] > 0)
    if len(proximal) == 0:
        return 0
    j_neck = int(proximal[np.argmin(w[proximal])])
    wide = np.flatnonzero(w[:j_neck] > w[j_head])
    return int(wide[-1]) + 1 if len(wide) else 0


def _head_limb(curve, width: dict[int, float], chest_limbs, ratio: float) -> int:
    """The head among the chest's three limbs: the shortest (the paper's rule), unless one is
    ``ratio`` times wider (median node width; ``width``: each node's) than both others."""
    shortest = min(chest_limbs, key=lambda k: (curve.limbs[k].length_mm, k))
    limb_width = {k: float(np.median([width[int(n)] for n in curve.limbs[k].nodes])) for k in chest_limbs}
    widest = max(chest_limbs, key=lambda k: (limb_width[k], -k))
    if all(limb_width[widest] >= ratio * limb_width[k] for k in chest_limbs if k != widest):
        return widest
    return shortest


def posture(
    result,
    *,
    bend_threshold_deg: float = 5.0,
    min_bend_fraction: float = 0.2,
    effector_fraction: float = 0.3,
    effector_turn_deg: float = 50.0,
    effector_window_mm: float = 150.0,
    limb_order: tuple[int, int, int, int] | None = None,
    hip_from_crotch: bool = True,
    neck_chest: bool = True,
    max_arm_drop: float = 0.25,
    head_width_ratio: float = 1.4,
) -> Posture:
    """The posture of one frame from ``result = nssjax.run(volume)`` (host-side NumPy).

    ``limb_order = (arm1, arm2, leg1, leg2)`` (indices into ``result.skeleton.limbs``) fixes the
    labels, as the sequence pass does to keep them consistent between frames; by default arm1
    is the lower-indexed arm and leg1 the leg on arm1's side.

    ``head_width_ratio``: a chest limb this many times wider than the other two is the head,
    whatever its length (module docstring); else the shortest is.

    ``neck_chest``: a chest node below the neck (arms against the upper torso) moves up the head
    limb to the neck; arms leaving the torso more than ``max_arm_drop`` x the torso length below
    it are not seen from the shoulder (``Posture.arms_seen`` False; module docstring).

    Raises TopologyNotFoundError unless the skeleton curve has five limbs at two branching
    nodes (three at one, two at the other).
    """
    curve = getattr(result, "skeleton", None)
    emb = getattr(result, "embedding", None)
    if curve is None or emb is None:
        status = getattr(getattr(result, "status", None), "name", "?")
        raise TopologyNotFoundError(
            f"posture needs a skeleton curve, but the result has none (status {status}: "
            f"{getattr(result, 'error', None) or 'no curve'})"
        )
    chest_id, pelvis_id, chest_limbs, pelvis_limbs = _topology(curve)
    one_node = chest_id == pelvis_id
    E = np.asarray(curve.euclidean, dtype=np.float64)
    pts = np.asarray(emb.points, dtype=np.float64)
    pnode = np.asarray(curve.point_node)
    # the branching nodes' own voxels centre them across the body better than the curve node
    chest, pelvis = (np.median(pts[pnode == b], axis=0) if np.any(pnode == b) else E[b] for b in (chest_id, pelvis_id))

    measured = chest_limbs + pelvis_limbs if one_node else chest_limbs
    nodes_w = [int(n) for k in measured for n in curve.limbs[k].nodes]
    width = dict(zip(nodes_w, _node_widths(pts, pnode, nodes_w), strict=True))  # once for every rule
    if one_node:  # the legs: the two longest limbs; the head among the other three as at a chest
        by_length = sorted(chest_limbs, key=lambda k: (-curve.limbs[k].length_mm, k))
        pelvis_limbs, chest_limbs = sorted(by_length[:2]), sorted(by_length[2:])
    head_k = _head_limb(curve, width, chest_limbs, head_width_ratio)
    swallowed: tuple[int, ...] = ()  # limb nodes that are torso (arms against the upper torso; a collapsed torso)
    if one_node:
        pelvis, chest = _one_node(E, pts, pnode, chest_id, head_k, pelvis_limbs, curve, width)
        for k in pelvis_limbs:
            swallowed += tuple(int(n) for n in curve.limbs[k].nodes[: _torso_in_leg(width, curve.limbs[k].nodes)])
    drop = 0.0
    if neck_chest:
        start = chest if one_node else E[chest_id]  # a collapsed torso's node centre is far below the chest
        n_torso = _torso_in_head(E, width, start, curve.limbs[head_k].nodes)
        if n_torso:
            head_torso = tuple(int(n) for n in curve.limbs[head_k].nodes[:n_torso])
            swallowed += head_torso
            low = chest
            chest = np.median(pts[pnode == head_torso[-1]], axis=0)
            drop = float(np.linalg.norm(chest - low))
    arms = [k for k in chest_limbs if k != head_k]
    if one_node:  # the arms leave the torso where their curves begin: how far below the chest
        axis = _unit(chest - pelvis)
        drop = max([drop] + [float((chest - E[curve.limbs[k].nodes[0]]) @ axis) for k in arms])
    arms_seen = drop <= max_arm_drop * float(np.linalg.norm(chest - pelvis))
    if limb_order is not None:
        order = tuple(int(k) for k in limb_order)
        if len(order) != 4 or sorted(order[:2]) != sorted(arms) or sorted(order[2:]) != sorted(pelvis_limbs):
            raise InvalidInputError(
                f"limb_order {limb_order} must list this curve's arms {sorted(arms)} then legs {sorted(pelvis_limbs)}"
            )
        arms = list(order[:2])

    def limb_fit(label: str, k: int) -> LimbPosture:
        limb = curve.limbs[k]
        nodes = [n for n in limb.nodes if n not in swallowed]  # the torso's leading nodes left out
        n_points = int(np.count_nonzero(np.isin(pnode, nodes)))
        P = E[nodes]
        if label == "head":
            return LimbPosture(label, k, int(limb.attach), tuple(nodes), P[0], P[0], P[-1], -1, 0.0, False, 0, n_points)
        seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        keep = (
            _cut_effector(P, seg, effector_fraction, effector_turn_deg, effector_window_mm)
            if len(P) > 3
            else len(P) - 1
        )
        cut = len(P) - 1 - keep
        nodes, P = nodes[: keep + 1], P[: keep + 1]
        root, tip = P[0], P[-1]
        rt = tip - root
        dist = np.linalg.norm(P - root, axis=1)
        cand = np.flatnonzero((dist >= min_bend_fraction * np.linalg.norm(rt)) & (np.arange(len(P)) < len(P) - 1))
        if len(cand) == 0 or np.linalg.norm(rt) < 1e-9:
            cand = np.arange(len(P))
        ang = _angle_deg(rt, P[cand] - root)
        # every node of a straight upper segment has the same angle: of those, the bend is
        # the farthest from the root-tip line (the node where the angle starts to fall)
        off = np.linalg.norm(P[cand] - root, axis=1) * np.sin(np.radians(ang))
        j = int(cand[int(np.argmax(off))])
        angle = float(ang[int(np.argmax(off))])
        # lines fitted to the nodes on either side of the bend; joints on those lines
        c_up, d_up = _fit_line(P[: j + 1], rt)
        c_lo, d_lo = _fit_line(P[j:], rt)
        bent = angle >= bend_threshold_deg
        if bent:
            bend = _closest_midpoint(c_up, d_up, c_lo, d_lo)
            if bend is None or np.linalg.norm(bend - P[j]) > 0.1 * np.linalg.norm(rt):
                bend = P[j]
            root = c_up + float((P[0] - c_up) @ d_up) * d_up
            tip = c_lo + float((P[-1] - c_lo) @ d_lo) * d_lo
        else:
            c, d = _fit_line(P, rt)
            root = c + float((P[0] - c) @ d) * d
            tip = c + float((P[-1] - c) @ d) * d
            rt = tip - root
            t = float(np.clip((P[j] - root) @ rt / float(rt @ rt), 0.2, 0.8)) if rt @ rt > 0 else 0.5
            bend = root + t * rt
        return LimbPosture(
            label, k, int(limb.attach), tuple(nodes), root, bend, tip, nodes[j], angle, bent, cut, n_points
        )

    a1, a2 = limb_fit("arm1", arms[0]), limb_fit("arm2", arms[1])
    side = a1.root - a2.root
    legs = [limb_fit("leg", k) for k in (pelvis_limbs if limb_order is None else order[2:])]
    if limb_order is None and float((legs[0].root - legs[1].root) @ side) < 0:
        legs = legs[::-1]
    l1, l2 = (dataclasses.replace(lg, label=f"leg{i + 1}") for i, lg in enumerate(legs))
    head = limb_fit("head", head_k)
    head_pts = pts[np.isin(pnode, head.nodes)]
    head_centre = head_pts.mean(axis=0) if len(head_pts) else head.tip

    limbs4 = (a1, a2, l1, l2)
    segments, G, L, point_body, radii = _assemble(
        pelvis, chest, head_centre, head, limbs4, side, pts, pnode, curve, swallowed
    )
    if hip_from_crotch:
        # the legs part at the crotch, below the hip joints: the pelvis (hip height) is about a
        # thigh radius above the crotch node; each hip is where its thigh line meets that level
        r_thigh = np.nanmean(radii[[6, 8]])
        z_t = _unit(chest - pelvis)
        if np.isfinite(r_thigh):
            pelvis = pelvis + r_thigh * z_t
            moved = []
            for lp in (l1, l2):
                d = _unit(lp.bend - lp.root)
                c = float(d @ z_t)
                if c < -0.5:  # the thigh points down the torso: meet the hip level
                    root = lp.root + float((pelvis - lp.root) @ z_t) / c * d
                    lp = dataclasses.replace(lp, root=root)
                moved.append(lp)
            l1, l2 = moved
            limbs4 = (a1, a2, l1, l2)
            segments, G, L, point_body, radii = _assemble(
                pelvis, chest, head_centre, head, limbs4, side, pts, pnode, curve, swallowed
            )
    point_body.flags.writeable = False
    return Posture(
        bodies=BODIES,
        parents=BODY_PARENTS,
        segments=frozen(segments, np.float64),
        global_rotations=frozen(G, np.float64),
        local_rotations=frozen(L, np.float64),
        radii=frozen(radii, np.float64),
        limbs=tuple(_freeze(lp) for lp in (head, a1, a2, l1, l2)),
        pelvis=frozen(pelvis, np.float64),
        chest=frozen(chest, np.float64),
        head_centre=frozen(head_centre, np.float64),
        point_body=point_body,
        arms_seen=bool(arms_seen),
        torso_seen=not one_node,
        arm_drop_mm=drop,
    )


def _assemble(pelvis, chest, head_centre, head, limbs4, side, pts, pnode, curve, swallowed):
    """Segments, frames, local rotations, voxel-to-body assignment and radii of a labelled body."""
    a1, a2, l1, l2 = limbs4
    segments = np.zeros((len(BODIES), 2, 3))
    segments[0] = (pelvis, chest)
    segments[1] = (chest, head_centre)
    for i, lp in enumerate((a1, a2, l1, l2)):
        segments[2 + 2 * i] = (lp.root, lp.bend)
        segments[3 + 2 * i] = (lp.bend, lp.tip)

    # frames
    G = np.zeros((len(BODIES), 3, 3))
    z_t = chest - pelvis
    G[0] = frame_from_z_axis(z_t, np.cross(z_t, side))
    for b in range(1, len(BODIES)):
        p = BODY_PARENTS[b]
        z = segments[b, 1] - segments[b, 0]
        hint = np.cross(G[p][:, 0], z)
        if np.linalg.norm(hint) <= 1e-6 * np.linalg.norm(z):  # parent X along this axis: use parent Y
            hint = np.cross(G[p][:, 1], z)
        G[b] = frame_from_z_axis(z, hint)
    L = local_rotations(G, np.array(BODY_PARENTS))

    # voxels to bodies and radii
    point_body = np.full(len(pts), -1, dtype=np.int64)
    trunk = curve.branch[pnode] < 0
    point_body[trunk | np.isin(pnode, swallowed)] = 0
    point_body[np.isin(pnode, head.nodes)] = 1
    radii = np.full(len(BODIES), np.nan)
    for i, lp in enumerate((a1, a2, l1, l2)):
        limb_nodes = [n for n in curve.limbs[lp.limb].nodes if n not in swallowed]
        idx = np.flatnonzero(np.isin(pnode, limb_nodes))
        up, lo = segments[2 + 2 * i], segments[3 + 2 * i]
        d = segment_distance(pts[idx], np.stack([up[0], lo[0]]), np.stack([up[1], lo[1]]))
        nearer_upper = d[:, 0] <= d[:, 1]
        point_body[idx] = np.where(nearer_upper, 2 + 2 * i, 3 + 2 * i)
    # the torso cylinder, extended from the pelvis to the head sphere, takes back the voxels of
    # the limb roots inside it (shoulders and the tops of the thighs merged into the torso)
    trunk_pts = pts[point_body == 0]
    head_pts = pts[point_body == 1]
    if len(trunk_pts) and len(head_pts):
        r_torso = np.sqrt(2) * float(np.median(_axis_distance(trunk_pts, pelvis, chest)))
        r_head = 2 ** (1 / 3) * float(np.median(np.linalg.norm(head_pts - head_centre, axis=1)))
        axis = _unit(chest - pelvis)
        top = max(float((head_centre - pelvis) @ axis) - r_head, float((chest - pelvis) @ axis))
        along = (pts - pelvis) @ axis
        inside = (_axis_distance(pts, pelvis, chest) <= r_torso) & (along >= 0.0) & (along <= top)
        point_body[inside & np.isin(point_body, (2, 4, 6, 8))] = 0
    for b in range(len(BODIES)):
        sel = pts[point_body == b]
        if b == 1:
            if len(sel):
                radii[b] = 2 ** (1 / 3) * float(np.median(np.linalg.norm(sel - head_centre, axis=1)))
        elif len(sel):
            radii[b] = np.sqrt(2) * float(np.median(_axis_distance(sel, *segments[b])))
    return segments, G, L, point_body, radii


def _freeze(lp: LimbPosture) -> LimbPosture:
    return dataclasses.replace(
        lp, root=frozen(lp.root, np.float64), bend=frozen(lp.bend, np.float64), tip=frozen(lp.tip, np.float64)
    )
