"""A BVH hierarchy mapped onto a humanoid by structure: :func:`map_humanoid`, the steps it runs (one function
each) and the :class:`HumanoidMap` it returns.

Vocabulary. A *ref* ``(j, end)`` names a point of the skeleton: joint ``j``'s position, or with
``end`` its End Site. The *reach* of a joint is the longest bone path from it to a leaf below it.
*Significant* children are those whose subtree reaches at least ``PRUNE`` of the root's reach:
fingers, eyes and toes are pruned, the five limbs and the spine are not. *Height* is the distance
along the rest pose's trunk axis (pelvis to head), so a rest pose lying along X maps as one
standing along Y. The steps, one function each:

1. :func:`skeleton_tree`: children, rest positions, End Sites, reach.
2. :func:`find_branches`: the pelvis branch (two legs and the spine) and the chest branch (head
   and two arms), or one branch with five limbs (nssjax's own BVH) or three (an upper body).
   The head is the chest's shortest limb; the legs are the pelvis's other limbs.
3. :func:`two_links`: in an arm or a leg, the two consecutive bones with the longest sum (upper
   arm and forearm, thigh and shin) whose upper joint is off the trunk's midline (a clavicle or a
   hip joint starts on it: CMU ASF's ``lclavicle`` is longer than its forearm); a joint name of a
   known convention may say which they are.
4. :func:`find_neck`: the skull is the last joint of the head limb (before a zero-length end
   joint); the neck is the joint between the chest branch and the skull nearest the shoulders'
   height. A zero-offset ``Neck`` at the chest branch (CMU's MotionBuilder names put it in mid-back)
   is therefore not the neck when a joint higher up (``Neck1``) is nearer the shoulders.
5. :func:`limb_sides`: left and right from names (``Left*``, ``l*``, ``*_L``, CMU ASF ``lhumerus``),
   else from the rest pose (the limb at +x is the left one: the BVH convention of a character
   facing +z).

:func:`map_humanoid` runs them and returns a :class:`HumanoidMap`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from ...errors import InvalidInputError
from ..bvh import BVH, bvh_forward_kinematics

__all__ = [
    "PRUNE", "MIDLINE", "Ref", "Tree", "Limb", "HumanoidMap", "skeleton_tree", "find_branches", "two_links",
    "find_neck", "limb_sides", "side_from_names", "map_humanoid",
]  # fmt: skip

PRUNE = 0.18
"""Subtrees reaching less than this fraction of the root's reach are not limbs (fingers, eyes, toes)."""

MIDLINE = 0.05
"""A limb joint nearer the trunk's axis than this fraction of the limb's length is a girdle joint
(a clavicle, a hip joint), not the upper arm's or the thigh's."""

Ref = tuple[int, bool]
Hints = Mapping[str, Sequence[tuple[str, bool]]]


@dataclass(frozen=True, eq=False)
class Tree:
    """A BVH hierarchy's structure and rest pose (file units)."""

    bvh: BVH
    children: tuple[tuple[int, ...], ...]
    rest: Float[np.ndarray, "J 3"]
    ends: dict[int, np.ndarray]
    reach: Float[np.ndarray, " J"]
    significant: tuple[tuple[int, ...], ...]

    @property
    def where(self) -> str:
        return self.bvh.path or "BVH"

    def point(self, ref: Ref) -> np.ndarray:
        j, end = ref
        return self.ends[j] if end else self.rest[j]

    def path(self, a: int, b: int) -> list[int]:
        """Joints from ancestor ``a`` down to ``b``, both included."""
        out = [b]
        while out[-1] != a:
            out.append(self.bvh.joints[out[-1]].parent)
            if out[-1] < 0:
                raise InvalidInputError(f"{self.where}: joint {a} is not an ancestor of joint {b}")
        return out[::-1]

    def chain_from(self, c: int) -> list[int]:
        """``c`` and its single significant descendants, down to a branch or a leaf."""
        out = [c]
        while len(self.significant[out[-1]]) == 1:
            out.append(self.significant[out[-1]][0])
        return out

    def farthest(self, i: int) -> tuple[Ref, int]:
        """The point of joint i's subtree (joints and End Sites) farthest from joint i, and the
        joint whose rotation orients the bone ending there (an End Site's joint, a joint's parent)."""
        refs, owner = [(i, False)], [i]
        if i in self.ends:
            refs.append((i, True))
            owner.append(i)
        stack = list(self.children[i])
        while stack:
            c = stack.pop()
            refs.append((c, False))
            owner.append(self.bvh.joints[c].parent)
            if c in self.ends:
                refs.append((c, True))
                owner.append(c)
            stack.extend(self.children[c])
        d = [float(np.linalg.norm(self.point(r) - self.rest[i])) for r in refs]
        k = int(np.argmax(d))
        return refs[k], owner[k]

    def single_end(self, i: int) -> Ref | None:
        """The far end of joint i's unbranched subtree (i -> one child -> ... -> End Site), or
        None where it branches (a hand with five fingers) or has no length."""
        k = i
        while len(self.children[k]) == 1 and k not in self.ends:
            k = self.children[k][0]
        if self.children[k]:
            return None
        ref = (k, k in self.ends)
        return ref if np.linalg.norm(self.point(ref) - self.rest[i]) > 0 else None


@dataclass(frozen=True)
class Limb:
    """An arm or a leg: its chain of joints and its two links (``chain[k]``, ``chain[k + 1]``)."""

    kind: str  # "arm" or "leg"
    chain: tuple[int, ...]
    k: int
    points: tuple[Ref, ...]  # chain joints, then the chain's far end
    side: str  # "l", "r", or "1" / "2" when neither names nor the rest pose tell
    end: Ref | None  # the extremity (hand end, toe) when the limb has one beyond its third point

    @property
    def root(self) -> Ref:
        return self.points[self.k]

    @property
    def bend(self) -> Ref:
        return self.points[self.k + 1]

    @property
    def tip(self) -> Ref:
        return self.points[self.k + 2]


@dataclass(frozen=True, eq=False)
class HumanoidMap:
    """A BVH hierarchy mapped onto a humanoid (joint indices into ``tree.bvh.joints``)."""

    tree: Tree
    pelvis: int
    chest: int  # the chest branch (arms and head meet); == pelvis for a single-branch file
    waist: int | None  # the spine's first joint below the chest branch (None: one rigid torso)
    head_chain: tuple[int, ...]
    neck: int  # the neck's base
    skull: int  # the head joint (the skull's base)
    head_end: Ref  # the farthest point of the head
    arms: tuple[Limb, ...]
    legs: tuple[Limb, ...]

    @property
    def spine(self) -> list[int]:
        """Joints from the pelvis to the neck."""
        return self.tree.path(self.pelvis, self.neck)

    def describe(self) -> str:
        n = self.tree.bvh.names
        limbs = ", ".join(f"{lb.side} {lb.kind} {n[lb.root[0]]} -> {n[lb.bend[0]]}" for lb in self.arms + self.legs)
        return f"pelvis {n[self.pelvis]}, chest {n[self.chest]}, neck {n[self.neck]}, head {n[self.skull]}; {limbs}"


# --- 1. the tree ---------------------------------------------------------------------------------


def skeleton_tree(bvh: BVH) -> Tree:
    """Children, rest pose (all rotations zero), End Sites and reach of a BVH's joints."""
    if not isinstance(bvh, BVH):
        raise InvalidInputError(f"a humanoid mapping needs a BVH, got {type(bvh).__name__}")
    J = len(bvh.joints)
    children: list[list[int]] = [[] for _ in range(J)]
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    fk = bvh_forward_kinematics(BVH(bvh.joints, bvh.frame_time, np.zeros((1, bvh.motion.shape[1]))))
    rest = fk.positions[0]
    ends = {i: e[0] for i, e in fk.end_sites.items()}
    reach = np.zeros(J)
    for i in reversed(range(J)):  # parents precede children in file order
        j = bvh.joints[i]
        r = float(np.linalg.norm(j.end_site)) if j.end_site is not None else 0.0
        for c in children[i]:
            r = max(r, float(np.linalg.norm(bvh.joints[c].offset)) + reach[c])
        reach[i] = r
    if not reach[0] > 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the skeleton has no bones (all offsets zero)")
    sig = tuple(
        tuple(c for c in children[i] if np.linalg.norm(bvh.joints[c].offset) + reach[c] >= PRUNE * reach[0])
        for i in range(J)
    )
    return Tree(bvh, tuple(tuple(c) for c in children), rest, ends, reach, sig)


# --- 2. branches ---------------------------------------------------------------------------------


def find_branches(tree: Tree) -> tuple[int, int, int | None, list[int], list[list[int]], list[list[int]]]:
    """``(pelvis, chest, waist, head chain, arm chains, leg chains)`` of the hierarchy."""
    J = len(tree.bvh.joints)
    sig = tree.significant
    branch = [i for i in range(J) if len(sig[i]) >= 2]
    described = f"{tree.where}: joints {tree.bvh.names}; limbs found by structure: " + ", ".join(
        f"{tree.bvh.joints[b].name} -> {[tree.bvh.joints[c].name for c in sig[b]]}" for b in branch
    )
    limb_len = {c: np.linalg.norm(tree.bvh.joints[c].offset) + tree.reach[c] for i in range(J) for c in sig[i]}
    if len(branch) == 2 and len(sig[branch[0]]) == 3 and len(sig[branch[1]]) == 3:
        pelvis, chest = branch
        trunk = [c for c in sig[pelvis] if chest in tree.chain_from(c)]
        if len(trunk) != 1:
            raise InvalidInputError(f"{described}: the chest branch is not below the pelvis branch")
        legs = [tree.chain_from(c) for c in sig[pelvis] if c != trunk[0]]
        upper = sorted(sig[chest], key=lambda c: limb_len[c])
        return pelvis, chest, trunk[0], tree.chain_from(upper[0]), [tree.chain_from(c) for c in upper[1:]], legs
    if len(branch) == 1 and len(sig[branch[0]]) in (3, 5):
        pelvis = branch[0]
        limbs = sorted(sig[pelvis], key=lambda c: limb_len[c])
        head = tree.chain_from(limbs[0])
        others = limbs[1:]
        if len(others) == 4:  # arms attach nearest to the head
            near = sorted(others, key=lambda c: np.linalg.norm(tree.rest[c] - tree.rest[head[0]]))
            return (
                pelvis,
                pelvis,
                None,
                head,
                [tree.chain_from(c) for c in near[:2]],
                [tree.chain_from(c) for c in near[2:]],
            )
        return pelvis, pelvis, None, head, [tree.chain_from(c) for c in others], []
    raise InvalidInputError(
        f"{described}. Expected a pelvis branch (two legs and the spine) and a chest branch (head and "
        "two arms), or one branch with a head, two arms and two legs (or three limbs for an upper body)"
    )


# --- 3. two-link limbs ---------------------------------------------------------------------------


def _hinted(names: list[str], hints: Hints | None, canon: str) -> int | None:
    """Position in ``names`` of the first joint (not End Site) candidate for ``canon``."""
    for n, end in (hints or {}).get(canon, ()):
        if not end and n in names:
            return names.index(n)
    return None


def two_links(
    tree: Tree,
    chain: list[int],
    kind: str,
    hints: Hints | None = None,
    trunk: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[int, tuple[Ref, ...]]:
    """Chain position ``k`` of the upper link's joint, and the limb's points (chain joints, far end).

    The links are the two consecutive bones with the longest sum whose upper joint is off the
    trunk's midline (``trunk``: a point and unit direction of the rest pose's trunk axis) by
    ``MIDLINE`` of the limb's length, unless a hinted name says which they are."""
    far = tree.farthest(chain[-1])[0]
    points = tuple((c, False) for c in chain) + (far,)
    if len(points) < 3:
        raise InvalidInputError(
            f"{tree.where}: limb {[tree.bvh.joints[c].name for c in chain]} has a single link; a humanoid "
            "needs two-link arms and legs"
        )
    names = [tree.bvh.joints[c].name for c in chain]
    upper, lower = ("shoulder", "elbow") if kind == "arm" else ("hip", "knee")
    for side in ("l", "r"):
        iu, il = _hinted(names, hints, f"{side}_{upper}"), _hinted(names, hints, f"{side}_{lower}")
        if iu is not None and il == iu + 1 and iu + 2 < len(points):
            return iu, points
    pts = np.array([tree.point(r) for r in points])
    bones = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    score = bones[:-1] + bones[1:]
    if trunk is not None:  # a girdle bone (clavicle, hip joint) starts on the trunk's midline: not a link
        base, axis = trunk
        off = pts[:-2] - base
        lateral = np.linalg.norm(off - np.outer(off @ axis, axis), axis=1)
        away = lateral >= MIDLINE * float(tree.reach[chain[0]] + np.linalg.norm(tree.bvh.joints[chain[0]].offset))
        if away.any():
            score = np.where(away, score, -np.inf)
    return int(np.argmax(score)), points


# --- 4. neck and skull ---------------------------------------------------------------------------


def find_neck(tree: Tree, pelvis: int, chest: int, head_chain: list[int], arm_roots: list[int]) -> tuple[int, int]:
    """``(neck, skull)`` joints: the skull ends the head limb; the neck is the joint from the chest
    branch up to the skull that is nearest the shoulders' height (the arms' upper-link joints)."""
    skull = head_chain[-1]
    while len(tree.children[skull]) == 1:  # follow single children below the chain, not into branches (eyes)
        skull = tree.children[skull][0]
    end = tree.bvh.joints[skull].end_site
    if not tree.children[skull] and not (end is not None and np.any(end)) and skull != head_chain[0]:
        skull = tree.bvh.joints[skull].parent  # a zero-length end joint (HeadTop_End)
    candidates = tree.path(chest, skull)[:-1]
    if chest == pelvis:
        candidates = candidates[1:]  # a single-branch torso: the pelvis is not a neck
    if not candidates:
        return skull, skull  # the head joint is the neck's base (nssjax's own BVH)
    axis = tree.rest[skull] - tree.rest[pelvis]
    if not np.linalg.norm(axis) > 0:
        raise InvalidInputError(f"{tree.where}: the head joint sits on the pelvis in the rest pose")
    axis = axis / np.linalg.norm(axis)
    if not arm_roots:
        return candidates[-1], skull
    shoulder = float(np.mean([(tree.rest[a] - tree.rest[pelvis]) @ axis for a in arm_roots]))
    heights = [float((tree.rest[c] - tree.rest[pelvis]) @ axis) for c in candidates]
    # nearest the shoulders; of co-located joints (zero offsets) the deepest
    best = min(range(len(candidates)), key=lambda k: (round(abs(heights[k] - shoulder), 9), -k))
    return candidates[best], skull


# --- 5. sides ------------------------------------------------------------------------------------

_ASF_LIMB = r"(clavicle|humerus|radius|wrist|hand|fingers|thumb|hipjoint|femur|tibia|foot|toes)"


def _side_of_name(n: str) -> str | None:
    low = n.lower()
    if "left" in low or re.match(r"^[lL](?=[A-Z_.0-9])", n) or re.search(r"[_.]l$", low):
        return "l"
    if "right" in low or re.match(r"^[rR](?=[A-Z_.0-9])", n) or re.search(r"[_.]r$", low):
        return "r"
    m = re.fullmatch(r"([lr])" + _ASF_LIMB, low)  # CMU ASF/AMC: lhumerus, rfemur, ...
    return m.group(1) if m else None


def side_from_names(names: list[str]) -> str | None:
    """``"l"`` or ``"r"`` when the names of a limb's joints agree on a side, else None."""
    votes = [s for s in map(_side_of_name, names) if s is not None]
    return votes[0] if votes and all(v == votes[0] for v in votes) else None


def limb_sides(tree: Tree, pair: list[list[int]], pelvis: int) -> list[str]:
    """``["l", "r"]``-like labels of two limbs: from names, else from the rest pose's x."""
    if len(pair) != 2:
        return [str(n + 1) for n in range(len(pair))]
    s = [side_from_names([tree.bvh.joints[j].name for j in c]) for c in pair]
    if set(s) == {"l", "r"}:
        return s  # type: ignore[return-value]
    x = [float(tree.point(tree.farthest(c[0])[0])[0] - tree.rest[pelvis][0]) for c in pair]
    if abs(x[0] - x[1]) > 1e-9:
        return ["l", "r"] if x[0] > x[1] else ["r", "l"]
    return ["1", "2"]


# --- the whole map -------------------------------------------------------------------------------


def map_humanoid(bvh: BVH, *, hints: Hints | None = None, need_legs: bool = True) -> HumanoidMap:
    """Map a BVH hierarchy onto a humanoid by structure (``hints``: canonical joint -> candidate
    ``(name, use End Site)`` pairs, e.g. ``nssjax.synth.skeleton.BVH_NAME_MAPS``, which only say
    which two links of a limb are the upper and lower ones). Raises ``InvalidInputError`` when the
    hierarchy has no recognisable head and arms (and, with ``need_legs``, legs)."""
    tree = skeleton_tree(bvh)
    pelvis, chest, waist, head_chain, arm_chains, leg_chains = find_branches(tree)
    if need_legs and not leg_chains:
        raise InvalidInputError(f"{tree.where}: the file has no legs (an upper body only); a full body needs two")

    top = tree.rest[tree.farthest(head_chain[-1])[0][0]]
    axis = top - tree.rest[pelvis]
    trunk = (tree.rest[pelvis], axis / np.linalg.norm(axis)) if np.linalg.norm(axis) > 0 else None

    def limbs(chains: list[list[int]], kind: str) -> tuple[Limb, ...]:
        sides = limb_sides(tree, chains, pelvis)
        out = []
        for chain, side in zip(chains, sides, strict=True):
            k, points = two_links(tree, chain, kind, hints, trunk)
            end = tree.single_end(chain[k + 2]) if k + 2 < len(chain) else None
            out.append(Limb(kind, tuple(chain), k, points, side, end))
        return tuple(out)

    arms, legs = limbs(arm_chains, "arm"), limbs(leg_chains, "leg")
    neck, skull = find_neck(tree, pelvis, chest, head_chain, [a.root[0] for a in arms])
    head_end = tree.farthest(head_chain[-1])[0]
    return HumanoidMap(tree, pelvis, chest, waist, tuple(head_chain), neck, skull, head_end, arms, legs)
