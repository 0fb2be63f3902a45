"""Which limb of a skeleton curve is which (Chu et al., step 6, first half): the chest and the
pelvis, the head, the arms and the legs, and the limb nodes that are really torso.

The branching node with three limbs is the *chest*, the one with two the *pelvis*; the shortest
chest limb is the *head*, the other two are the arms, the pelvis limbs the legs. Labels are
consistent but not semantic (``arm1`` / ``arm2``, ``leg1`` / ``leg2``).

Arms against the upper torso (hanging at the sides, folded in front) leave it below the shoulders:
the chest's node sits low and the head's limb holds the upper torso, wider than the head, then the
neck (the narrowest node before the head's widest), then the head. The chest moves up to the last
of those wide nodes (``PostureConfig.neck_chest``), their voxels go to the torso. Arms leaving the
torso more than ``max_arm_drop`` of the torso's length below the chest are not seen from the
shoulder (``Posture.arms_seen`` False: their joints are the seen forearm's and hand's, and the
sequence pass takes only the torso, head, legs and hands from the frame). Arms hanging straight
down leave it as low as the legs, and the torso's curve collapses into one node holding all five
limbs; the torso is then that node (``one_node_torso``): the legs are the two longest limbs, the
head is found among the other three as at a chest, pelvis and chest are the median of the node's
voxels within a band at either end of the axis from the legs' first nodes to the head limb's,
leading leg nodes as wide as a torso go to the torso (``torso_in_leg``), and the arms (leaving the
torso where their curves begin) are seen from the shoulder only within ``max_arm_drop``.

The head is the shortest chest limb, as in the paper, unless one is ``head_width_ratio`` (1.4) times
wider than both others (a head limb holding the upper torso can outreach the arms'). Chest and
pelvis are the median of their node's voxels (the node itself is pulled off the midline by the
limbs merged into it). Measured: experiments/results/design_notes.md, "kinematics.labelling".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..errors import InvalidInputError, TopologyNotFoundError
from ..geometry import unit
from .settings import PostureConfig

__all__ = ["LEG_TORSO_RATIO", "Labelling", "label_curve", "node_widths", "topology"]

LEG_TORSO_RATIO = 1.6
"""A leg limb's leading nodes this many times wider than its median node are lower torso
(``torso_in_leg``): a thigh's node is 75-95 mm wide at 25 mm, a torso's 160-190 (capsule
131_01, whose torso curve collapsed into its one branching node, left it on one leg's limb)."""


@dataclass(frozen=True, eq=False)
class Labelling:
    """A curve's limbs labelled: the torso's ends, which limb is which, what is torso."""

    pelvis: Float[np.ndarray, " 3"]
    chest: Float[np.ndarray, " 3"]
    head: int  # limb index of the head
    arms: tuple[int, int]  # limb indices, arm1 then arm2 (as given by limb_order, else curve order)
    legs: tuple[int, int]  # limb indices; leg1 / leg2 are chosen after the limbs are split
    swallowed: tuple[int, ...]  # limb nodes that are torso
    arm_drop_mm: float  # how far below the chest the arms leave the torso
    arms_seen: bool
    one_node: bool  # the torso's curve collapsed into one branching node


def topology(curve) -> tuple[int, int, list[int], list[int]]:
    """(chest node, pelvis node, chest limbs, pelvis limbs). One branching node holding all five
    limbs (the torso's own curve collapsed into it: ``one_node_torso``) is returned as both, with
    all five limbs at the chest and none at the pelvis; the caller tells the legs apart."""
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


def node_widths(pts: np.ndarray, pnode: np.ndarray, nodes) -> Float[np.ndarray, " K"]:
    """Cross-section width of each curve node: sqrt(2) x the median distance of its voxels to
    their centroid (a disc's radius; 0 for a node with fewer than three voxels)."""
    out = np.zeros(len(nodes))
    for k, n in enumerate(nodes):
        q = pts[pnode == n]
        if len(q) >= 3:
            out[k] = np.sqrt(2.0) * float(np.median(np.linalg.norm(q - q.mean(axis=0), axis=1)))
    return out


def torso_in_leg(width: dict[int, float], nodes, ratio: float = LEG_TORSO_RATIO) -> int:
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


def one_node_torso(E, pts, pnode, node: int, head: int, legs, curve, width) -> tuple[np.ndarray, np.ndarray]:
    """(pelvis, chest) of a torso collapsed into one branching node: its voxels' median in
    the band, one leg width deep, at either end of the axis from the legs' first nodes to the
    head limb's first node."""
    q = pts[pnode == node]
    top = E[curve.limbs[head].nodes[0]]
    bottom = np.mean([E[curve.limbs[k].nodes[0]] for k in legs], axis=0)
    if len(q) < 3:
        return bottom, top
    u = unit(top - bottom)
    s = (q - bottom) @ u
    w = [width[int(n)] for k in legs for n in curve.limbs[k].nodes[:3]]
    band = max(float(np.median(w)) if w else 0.0, 1e-6)
    pelvis = np.median(q[s <= s.min() + band], axis=0)
    chest = np.median(q[s >= s.max() - band], axis=0)
    return pelvis, chest


def torso_in_head(E: np.ndarray, width: dict[int, float], start: np.ndarray, nodes) -> int:
    """How many of the head limb's first nodes are torso: the nodes before the neck (the
    narrowest node proximal to the head's widest node, which lies in the limb's distal half)
    up to the last one wider than the head. 0 when the limb starts at the neck. ``width``:
    each node's ``node_widths``."""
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


def head_limb(curve, width: dict[int, float], chest_limbs, ratio: float) -> int:
    """The head among the chest's three limbs: the shortest (the paper's rule), unless one is
    ``ratio`` times wider (median node width; ``width``: each node's) than both others."""
    shortest = min(chest_limbs, key=lambda k: (curve.limbs[k].length_mm, k))
    limb_width = {k: float(np.median([width[int(n)] for n in curve.limbs[k].nodes])) for k in chest_limbs}
    widest = max(chest_limbs, key=lambda k: (limb_width[k], -k))
    if all(limb_width[widest] >= ratio * limb_width[k] for k in chest_limbs if k != widest):
        return widest
    return shortest


def label_curve(
    curve,
    E: Float[np.ndarray, "M 3"],
    pts: Float[np.ndarray, "N 3"],
    pnode: Int[np.ndarray, " N"],
    config: PostureConfig,
    limb_order: tuple[int, int, int, int] | None = None,
) -> Labelling:
    """Label a five-limb curve: chest and pelvis, head, arms, legs, and the limb nodes that are
    torso (module docstring). ``E``: the curve's node positions; ``pts`` and ``pnode``: the
    voxels and the node each belongs to. Raises TopologyNotFoundError for another topology."""
    chest_id, pelvis_id, chest_limbs, pelvis_limbs = topology(curve)
    one_node = chest_id == pelvis_id
    # the branching nodes' own voxels centre them across the body better than the curve node
    chest, pelvis = (np.median(pts[pnode == b], axis=0) if np.any(pnode == b) else E[b] for b in (chest_id, pelvis_id))

    measured = chest_limbs + pelvis_limbs if one_node else chest_limbs
    nodes_w = [int(n) for k in measured for n in curve.limbs[k].nodes]
    width = dict(zip(nodes_w, node_widths(pts, pnode, nodes_w), strict=True))  # once for every rule
    if one_node:  # the legs: the two longest limbs; the head among the other three as at a chest
        by_length = sorted(chest_limbs, key=lambda k: (-curve.limbs[k].length_mm, k))
        pelvis_limbs, chest_limbs = sorted(by_length[:2]), sorted(by_length[2:])
    head_k = head_limb(curve, width, chest_limbs, config.head_width_ratio)
    swallowed: tuple[int, ...] = ()  # limb nodes that are torso (arms against the upper torso; a collapsed torso)
    if one_node:
        pelvis, chest = one_node_torso(E, pts, pnode, chest_id, head_k, pelvis_limbs, curve, width)
        for k in pelvis_limbs:
            swallowed += tuple(int(n) for n in curve.limbs[k].nodes[: torso_in_leg(width, curve.limbs[k].nodes)])
    drop = 0.0
    if config.neck_chest:
        start = chest if one_node else E[chest_id]  # a collapsed torso's node centre is far below the chest
        n_torso = torso_in_head(E, width, start, curve.limbs[head_k].nodes)
        if n_torso:
            head_torso = tuple(int(n) for n in curve.limbs[head_k].nodes[:n_torso])
            swallowed += head_torso
            low = chest
            chest = np.median(pts[pnode == head_torso[-1]], axis=0)
            drop = float(np.linalg.norm(chest - low))
    arms = [k for k in chest_limbs if k != head_k]
    if one_node:  # the arms leave the torso where their curves begin: how far below the chest
        axis = unit(chest - pelvis)
        drop = max([drop] + [float((chest - E[curve.limbs[k].nodes[0]]) @ axis) for k in arms])
    arms_seen = drop <= config.max_arm_drop * float(np.linalg.norm(chest - pelvis))
    legs = pelvis_limbs
    if limb_order is not None:
        order = tuple(int(k) for k in limb_order)
        if len(order) != 4 or sorted(order[:2]) != sorted(arms) or sorted(order[2:]) != sorted(pelvis_limbs):
            raise InvalidInputError(
                f"limb_order {limb_order} must list this curve's arms {sorted(arms)} then legs {sorted(pelvis_limbs)}"
            )
        arms, legs = list(order[:2]), list(order[2:])
    return Labelling(
        pelvis=pelvis,
        chest=chest,
        head=head_k,
        arms=(arms[0], arms[1]),
        legs=(legs[0], legs[1]),
        swallowed=swallowed,
        arm_drop_mm=drop,
        arms_seen=bool(arms_seen),
        one_node=one_node,
    )
