"""Map a BVH hierarchy onto a simulated humanoid, and its motion onto the humanoid's joints.

Vocabulary. A *segment* is one rigid body of the humanoid (``pelvis``, ``torso``, ``head``,
``l_arm_upper``, ``l_arm_lower``, ..., ``r_leg_lower``; ``arm1``/``arm2`` when a file does not
say which side is which). Each segment is *driven* by one BVH joint: the segment's world
orientation is that joint's global rotation, so a segment's joint angles are the rotation of
its driver relative to its parent segment's driver; BVH joints between them (spine links,
collar bones, neck) are collapsed into the rigid segments. Model coordinates: metres, Z up,
and at zero joint angles the model stands in the BVH's rest pose, every segment frame
aligned with the world (so a rotation ``G`` of the file maps to ``C G C^T`` with ``C`` the
file-to-model axis change).

The mapping is structural: joints whose subtree reaches less than ``_PRUNE`` of the longest
root-to-leaf path (fingers, eyes, toes) are pruned; the remaining tree must have a pelvis
branch (two legs and the spine) and a chest branch (head and two arms), or one branch with
all five limbs (nssjax's own BVH: a torso root with five limbs), or three limbs (an
upper-body file). The head is the shortest limb at the chest, legs are the other limbs at the
pelvis. In a limb, the two links are the two consecutive bones with the longest sum (the
upper arm and forearm, the thigh and shin), unless joint names of a known convention
(``nssjax.synth.skeleton.BVH_NAME_MAPS``: Mixamo-like, CMU) say which joints they are.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..io.bvh import BVH, forward_kinematics
from ..kinematics.rotations import EULER_ORDERS, matrix_to_euler, matrix_to_quaternion, unwrap_euler

__all__ = ["Segment", "Humanoid", "Targets", "map_hierarchy", "joint_targets", "UNIT_CANDIDATES_MM"]

UNIT_CANDIDATES_MM = {"mm": 1.0, "cm": 10.0, "inch": 25.4, "cmu": 1000.0 / 0.45 * 0.0254, "m": 1000.0}
"""Units a BVH file may be in (CMU: 1 unit = 1/0.45 inch); the one giving a 1.7 m stature wins."""

_PRUNE = 0.18  # subtrees reaching less than this fraction of the longest path are not limbs
RADII = {
    "pelvis": 0.055, "torso": 0.070, "head": 0.045, "upper_arm": 0.026, "forearm": 0.022,
    "thigh": 0.040, "shin": 0.030,
}  # fmt: skip
"""Default capsule radii as fractions of stature (close to nssjax.synth.Proportions; with
1050 kg/m^3 they give segment masses near Dempster's for a 1.75 m, 75 kg body)."""


@dataclass(frozen=True)
class Segment:
    """One rigid body: origin (its joint's pivot) and capsule ends at rest, model metres."""

    name: str
    kind: str  # pelvis, torso, head, upper_arm, forearm, thigh, shin
    parent: int  # index into Humanoid.segments, -1 for the root
    driver: int  # BVH joint whose global rotation orients the segment
    origin: tuple[float, float, float]
    capsule: tuple[tuple[float, float, float], tuple[float, float, float]]
    radius: float
    hinges: str = ""  # axis order of its three hinges, e.g. "ZXY"; "" = welded to the parent
    bone: tuple[str, ...] = ()  # the BVH joints this segment spans (for reports)

    @property
    def length(self) -> float:
        a, b = np.asarray(self.capsule[0]), np.asarray(self.capsule[1])
        return float(np.linalg.norm(b - a))


@dataclass(frozen=True, eq=False)
class Humanoid:
    """A humanoid built from a BVH hierarchy: segments (parents first) and the unit change."""

    segments: tuple[Segment, ...]
    floating: bool
    to_model: Float[np.ndarray, "3 3"]  # file axes -> model axes (Z up), a proper rotation
    scale: float  # model metres per file unit
    shift: Float[np.ndarray, " 3"]  # model translation after scaling (floor at z = 0)
    stature_m: float
    source: str | None = None

    def index(self, name: str) -> int:
        for i, s in enumerate(self.segments):
            if s.name == name:
                return i
        raise KeyError(f"no segment {name!r}; segments: {[s.name for s in self.segments]}")

    @property
    def actuated(self) -> list[int]:
        return [i for i, s in enumerate(self.segments) if s.hinges and s.parent >= 0]

    @property
    def n_hinges(self) -> int:
        return 3 * len(self.actuated)

    def hinge_names(self) -> list[str]:
        return [f"{self.segments[i].name}_{a.lower()}" for i in self.actuated for a in self.segments[i].hinges]


@dataclass(frozen=True, eq=False)
class Targets:
    """The motion on the humanoid's joints at the BVH's frames (radians, unwrapped)."""

    times: Float[np.ndarray, " T"]
    angles: Float[np.ndarray, "T H"]  # hinge angles in Humanoid.hinge_names() order
    local_rotations: Float[np.ndarray, "T S 3 3"]  # each segment relative to its parent (root: global)
    root_position: Float[np.ndarray, "T 3"]  # model metres
    root_quaternion: Float[np.ndarray, "T 4"]  # (w, x, y, z)


# --- structure -----------------------------------------------------------------------------


def _rest(bvh: BVH) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    fk = forward_kinematics(BVH(bvh.joints, bvh.frame_time, np.zeros((1, bvh.motion.shape[1]))))
    return fk.positions[0], {i: e[0] for i, e in fk.end_sites.items()}


def _reach(bvh: BVH, children: list[list[int]]) -> np.ndarray:
    """Longest path length (file units) from each joint to a leaf or end site below it."""
    J = len(bvh.joints)
    reach = np.zeros(J)
    for i in reversed(range(J)):  # parents precede children in file order
        j = bvh.joints[i]
        r = float(np.linalg.norm(j.end_site)) if j.end_site is not None else 0.0
        for c in children[i]:
            r = max(r, float(np.linalg.norm(bvh.joints[c].offset)) + reach[c])
        reach[i] = r
    return reach


def _side(names: list[str]) -> str | None:
    votes = []
    for n in names:
        low = n.lower()
        if "left" in low or re.match(r"^[lL](?=[A-Z_.0-9])", n) or re.search(r"[_.]l$", low):
            votes.append("l")
        elif "right" in low or re.match(r"^[rR](?=[A-Z_.0-9])", n) or re.search(r"[_.]r$", low):
            votes.append("r")
    if votes and all(v == votes[0] for v in votes):
        return votes[0]
    return None


def _name_pair(bvh: BVH, chain: list[int], kind: str) -> int | None:
    """Chain position of the upper link's joint when a known naming convention says it."""
    from ..synth.skeleton import BVH_NAME_MAPS

    names = [bvh.joints[c].name for c in chain]
    for side in ("l", "r"):
        upper, lower = ("shoulder", "elbow") if kind == "arm" else ("hip", "knee")
        cu = [n for n, end in BVH_NAME_MAPS[f"{side}_{upper}"] if not end]
        cl = [n for n, end in BVH_NAME_MAPS[f"{side}_{lower}"] if not end]
        iu = next((names.index(n) for n in cu if n in names), None)
        il = next((names.index(n) for n in cl if n in names), None)
        if iu is not None and il == iu + 1:
            return iu
    return None


def _farthest(i: int, bvh: BVH, children, rest, ends) -> tuple[np.ndarray, int]:
    """The point of joint i's subtree (joints and end sites) farthest from joint i, and the
    joint whose rotation orients the bone ending there (the joint of an end site, the parent
    of a joint)."""
    pts, owner = [rest[i]], [i]
    if i in ends:
        pts.append(ends[i])
        owner.append(i)
    stack = list(children[i])
    while stack:
        c = stack.pop()
        pts.append(rest[c])
        owner.append(bvh.joints[c].parent)
        if c in ends:
            pts.append(ends[c])
            owner.append(c)
        stack.extend(children[c])
    k = int(np.argmax(np.linalg.norm(np.array(pts) - rest[i], axis=1)))
    return pts[k], owner[k]


def _up_rotation(axis: int, sign: float) -> np.ndarray:
    """Proper rotation taking file axis ``axis`` (times ``sign``) to +Z."""
    if axis == 2:
        C = np.eye(3)
    elif axis == 1:
        C = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, y, z) -> (x, -z, y)
    else:
        C = np.array([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])  # (x, y, z) -> (-z, y, x)
    if sign < 0:
        C = np.diag([1.0, -1.0, -1.0]) @ C
    return C


def map_hierarchy(
    bvh: BVH,
    *,
    upper_body: bool = False,
    unit_mm: float | None = None,
    up: str | None = None,
    radii: dict[str, float] | None = None,
) -> Humanoid:
    """The humanoid for a BVH: its segments, which BVH joint drives each, and the unit change.

    ``upper_body``: a fixed-base upper body (pelvis welded to the world; waist, head and two
    two-link arms actuated, three hinges each: 15 or 18 DOF) as the paper's Adonis; otherwise
    a floating full body (free root, plus two two-link legs). ``unit_mm``: millimetres per
    file unit (default: the candidate of ``UNIT_CANDIDATES_MM`` that gives a 1.7 m stature).
    ``up``: the file's up axis (``"y"``, ``"-z"``, ...; default: the axis from pelvis to neck
    over the motion). ``radii``: capsule radii in mm per segment kind (``RADII`` keys).
    Raises ``InvalidInputError`` when the hierarchy has no recognisable head, arms (and legs).
    Hinge orders are chosen per joint from the motion: the Tait-Bryan order whose middle
    angle stays farthest from gimbal lock over the clip.
    """
    if not isinstance(bvh, BVH):
        raise InvalidInputError(f"map_hierarchy needs a BVH, got {type(bvh).__name__}")
    where = bvh.path or "BVH"
    J = len(bvh.joints)
    children: list[list[int]] = [[] for _ in range(J)]
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    rest, ends = _rest(bvh)
    reach = _reach(bvh, children)
    if not reach[0] > 0:
        raise InvalidInputError(f"{where}: the skeleton has no bones (all offsets zero)")
    sig_children = [
        [c for c in children[i] if np.linalg.norm(bvh.joints[c].offset) + reach[c] >= _PRUNE * reach[0]]
        for i in range(J)
    ]

    def chain_from(c: int) -> list[int]:
        out = [c]
        while len(sig_children[out[-1]]) == 1:
            out.append(sig_children[out[-1]][0])
        return out

    # the branch nodes: root side first
    branch = [i for i in range(J) if len(sig_children[i]) >= 2]
    described = f"{where}: joints {bvh.names}; limbs found by structure: " + ", ".join(
        f"{bvh.joints[b].name} -> {[bvh.joints[c].name for c in sig_children[b]]}" for b in branch
    )
    limb_len = {c: np.linalg.norm(bvh.joints[c].offset) + reach[c] for i in range(J) for c in sig_children[i]}
    legs: list[list[int]] = []
    if len(branch) == 2 and len(sig_children[branch[0]]) == 3 and len(sig_children[branch[1]]) == 3:
        pelvis, chest = branch
        trunk = [c for c in sig_children[pelvis] if chest in chain_from(c) or chest == c]
        if len(trunk) != 1:
            raise InvalidInputError(f"{described}: the chest branch is not below the pelvis branch")
        legs = [chain_from(c) for c in sig_children[pelvis] if c != trunk[0]]
        upper = sorted(sig_children[chest], key=lambda c: limb_len[c])
        head, arms = chain_from(upper[0]), [chain_from(c) for c in upper[1:]]
        waist = trunk[0]
    elif len(branch) == 1 and len(sig_children[branch[0]]) in (3, 5):
        pelvis = chest = branch[0]
        limbs = sorted(sig_children[pelvis], key=lambda c: limb_len[c])
        head = chain_from(limbs[0])
        rest_limbs = limbs[1:]
        if len(rest_limbs) == 4:  # arms attach nearest to the head
            near = sorted(rest_limbs, key=lambda c: np.linalg.norm(rest[c] - rest[head[0]]))
            arms, legs = [chain_from(c) for c in near[:2]], [chain_from(c) for c in near[2:]]
        else:
            arms = [chain_from(c) for c in rest_limbs]
        waist = None
    else:
        raise InvalidInputError(
            f"{described}. Expected a pelvis branch (two legs and the spine) and a chest branch (head and "
            "two arms), or one branch with a head, two arms and two legs (or three limbs for an upper body)"
        )
    if not upper_body and not legs:
        raise InvalidInputError(f"{described}: the file has no legs; simulate it with upper_body=True")

    # units and the up axis, from bone path lengths (independent of the rest pose)
    def path_len(a: int, b: int) -> float:  # a an ancestor of b
        s, k = 0.0, b
        while k != a:
            s += float(np.linalg.norm(bvh.joints[k].offset))
            k = bvh.joints[k].parent
        return s

    fk = forward_kinematics(bvh, np.unique(np.linspace(0, max(bvh.n_frames - 1, 0), 50).round().astype(int)))
    if fk.positions.shape[0] == 0:
        raise InvalidInputError(f"{where}: the BVH has no frames to simulate")
    trunk_len = path_len(pelvis, head[0])
    head_end = _farthest(head[-1], bvh, children, rest, ends)[0]
    head_driver = head[-1]  # the skull: follow single children below the chain, not into branches (eyes)
    while len(children[head_driver]) == 1:
        head_driver = children[head_driver][0]
    end_site = bvh.joints[head_driver].end_site
    if not children[head_driver] and not (end_site is not None and np.any(end_site)) and head_driver != head[0]:
        head_driver = bvh.joints[head_driver].parent  # a zero-length end joint (HeadTop_End)
    head_len = float(np.linalg.norm(head_end - rest[head[0]]))
    head_len = max(head_len, path_len(head[0], head[-1]))
    if legs:
        pts, k = _limb_points(bvh, legs[0], children, rest, ends, "leg")
        leg_len = np.linalg.norm(pts[k + 1] - pts[k]) + np.linalg.norm(pts[k + 2] - pts[k + 1])
        stature = (trunk_len + head_len + leg_len) / 0.95
    else:
        stature = (trunk_len + head_len) / 0.45
    if unit_mm is None:
        units = np.array(list(UNIT_CANDIDATES_MM.values()))
        unit_mm = float(units[np.argmin(np.abs(np.log(stature * units / 1700.0)))])
        if not 1300.0 <= stature * unit_mm <= 2100.0:  # no known unit fits (a drawn character): scale to 1.7 m
            unit_mm = 1700.0 / stature
    elif not (np.isfinite(unit_mm) and unit_mm > 0):
        raise InvalidInputError(f"unit_mm must be a positive number of mm per file unit, got {unit_mm!r}")
    scale = unit_mm / 1000.0
    if up is None:
        d = (fk.positions[:, head[0]] - fk.positions[:, pelvis]).mean(axis=0)
        axis, sign = int(np.argmax(np.abs(d))), float(np.sign(d[np.argmax(np.abs(d))]) or 1.0)
    else:
        m = re.fullmatch(r"([+-]?)([xyzXYZ])", str(up))
        if m is None:
            raise InvalidInputError(f"up must be one of x, y, z, -x, -y, -z; got {up!r}")
        axis, sign = "xyz".index(m.group(2).lower()), -1.0 if m.group(1) == "-" else 1.0
    C = _up_rotation(axis, sign)
    h_m = stature * scale
    r = {k: v * h_m for k, v in RADII.items()}
    for k, v in (radii or {}).items():
        if k not in RADII or not (np.isfinite(v) and v > 0):
            raise InvalidInputError(f"radii: {k!r}={v!r}; keys are {sorted(RADII)}, values positive mm")
        r[k] = v / 1000.0

    def P(x) -> tuple[float, float, float]:
        return tuple(float(v) for v in (C @ (np.asarray(x) * scale)))  # type: ignore[return-value]

    segs: list[Segment] = []
    names = bvh.names
    # pelvis: capsule between the hips (or a ball at the root)
    if legs:
        hip_pts = [pts[k] for pts, k in (_limb_points(bvh, g, children, rest, ends, "leg") for g in legs)]
    else:
        hip_pts = [
            rest[pelvis] - np.array([0.5, 0, 0]) * r["pelvis"] / scale,
            rest[pelvis] + np.array([0.5, 0, 0]) * r["pelvis"] / scale,
        ]
    segs.append(
        Segment(
            "pelvis",
            "pelvis",
            -1,
            pelvis,
            P(rest[pelvis]),
            (P(hip_pts[0]), P(hip_pts[1])),
            r["pelvis"],
            "" if upper_body else "free",
            (names[pelvis],),
        )
    )
    torso_origin = rest[waist] if waist is not None else rest[pelvis]
    # the neck base; a head of one joint below a chest branch (no neck joint: the head joint is the
    # skull's centre, as in nssjax.synth) pivots at the chest node, as a neck would
    neck = rest[chest] if (len(head) == 1 and waist is not None) else rest[head[0]]
    segs.append(
        Segment(
            "torso",
            "torso",
            0,
            chest,
            P(torso_origin),
            (P(rest[pelvis]), P(neck)),
            r["torso"],
            "XYZ" if waist is not None else "",
            tuple(names[k] for k in _path(bvh, pelvis, chest)),
        )
    )
    segs.append(
        Segment(
            "head",
            "head",
            1,
            head_driver,
            P(neck),
            (P(neck), P(head_end)),
            r["head"],
            "XYZ",
            tuple(names[k] for k in _path(bvh, head[0], head_driver)),
        )
    )
    limbs = [("arm", a, 1) for a in arms] + ([] if upper_body else [("leg", g, 0) for g in legs])
    sides = {}
    for kind in ("arm", "leg"):
        group = [c for k, c, _ in limbs if k == kind]
        s = [_side([names[j] for j in c]) for c in group]
        sides[kind] = s if len(group) == 2 and set(s) == {"l", "r"} else [str(n + 1) for n in range(len(group))]
    counters = {"arm": 0, "leg": 0}
    for kind, chain, parent in limbs:
        side = sides[kind][counters[kind]]
        counters[kind] += 1
        label = f"{side}_{kind}" if side in ("l", "r") else f"{kind}{side}"
        pts, k = _limb_points(bvh, chain, children, rest, ends, kind)
        joints_ = chain
        up_kind, lo_kind = ("upper_arm", "forearm") if kind == "arm" else ("thigh", "shin")
        segs.append(
            Segment(
                f"{label}_upper",
                up_kind,
                parent,
                joints_[k],
                P(pts[k]),
                (P(pts[k]), P(pts[k + 1])),
                r[up_kind],
                "XYZ",
                (names[joints_[k]],),
            )
        )
        segs.append(
            Segment(
                f"{label}_lower",
                lo_kind,
                len(segs) - 1,
                joints_[k + 1],
                P(pts[k + 1]),
                (P(pts[k + 1]), P(pts[k + 2])),
                r[lo_kind],
                "XYZ",
                (names[joints_[k + 1]],),
            )
        )

    hum = Humanoid(tuple(segs), not upper_body, C, scale, np.zeros(3), float(h_m), bvh.path)
    # hinge orders farthest from gimbal lock, and the shift that puts the floor at z = 0
    L = _local_model_rotations(hum, fk.rotations)
    segs = list(hum.segments)
    for i in hum.actuated:
        best = min(EULER_ORDERS, key=lambda o: float(np.abs(matrix_to_euler(L[:, i], o)[:, 1]).max()))
        segs[i] = _replace(segs[i], hinges=best)
    root_world = (fk.positions[:, pelvis] * scale) @ C.T
    if upper_body or not legs:
        shift = np.array([0.0, 0.0, 1.0]) - np.array(segs[0].origin)  # fixed pelvis 1 m above the origin
    else:
        # lowest point of the shins over the clip sits on the floor
        low = []
        for s in segs:
            if s.kind == "shin":
                k = s.driver
                end_rel = np.asarray(s.capsule[1]) - np.asarray(s.origin)
                Rg = np.einsum("ij,tjk,lk->til", C, fk.rotations[:, k], C)
                low.append(((fk.positions[:, k] * scale) @ C.T + Rg @ end_rel)[:, 2] - s.radius)
        z0 = float(np.min(low))
        shift = np.array([-root_world[0, 0], -root_world[0, 1], -z0])
    return Humanoid(tuple(segs), hum.floating, C, scale, shift, hum.stature_m, bvh.path)


def _replace(s: Segment, **kw) -> Segment:
    from dataclasses import replace

    return replace(s, **kw)


def _path(bvh: BVH, a: int, b: int) -> list[int]:
    out = [b]
    while out[-1] != a:
        out.append(bvh.joints[out[-1]].parent)
    return out[::-1]


def _limb_points(bvh, chain, children, rest, ends, kind):
    """Points along a limb chain (its joints, then its far end) and the chain position of the upper link."""
    pts = [rest[c] for c in chain] + [_farthest(chain[-1], bvh, children, rest, ends)[0]]
    if len(pts) < 3:
        raise InvalidInputError(
            f"{bvh.path or 'BVH'}: limb {[bvh.joints[c].name for c in chain]} has a single link; the simulated "
            "humanoid needs two-link arms and legs"
        )
    k = _name_pair(bvh, chain, kind)
    if k is None or k + 2 >= len(pts):
        bones = np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1)
        k = int(np.argmax(bones[:-1] + bones[1:]))
    return pts, k


# --- motion --------------------------------------------------------------------------------


def _local_model_rotations(hum: Humanoid, G: np.ndarray) -> np.ndarray:
    """(T, S, 3, 3): each segment's model rotation relative to its parent segment (root: global)."""
    C = hum.to_model
    out = np.empty((G.shape[0], len(hum.segments), 3, 3))
    for i, s in enumerate(hum.segments):
        Gs = G[:, s.driver]
        if s.parent >= 0:
            Gs = np.swapaxes(G[:, hum.segments[s.parent].driver], -1, -2) @ Gs
        out[:, i] = C @ Gs @ C.T
    return out


def joint_targets(hum: Humanoid, bvh: BVH) -> Targets:
    """The BVH's motion as the humanoid's hinge angles (unwrapped over frames), per frame."""
    if bvh.n_frames == 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: no frames to simulate")
    drivers = {s.driver for s in hum.segments}
    if max(drivers) >= len(bvh.joints):
        raise InvalidInputError("joint_targets: the BVH is not the one the humanoid was mapped from")
    fk = forward_kinematics(bvh)
    L = _local_model_rotations(hum, fk.rotations)
    cols = []
    for i in hum.actuated:
        cols.append(np.radians(unwrap_euler(matrix_to_euler(L[:, i], hum.segments[i].hinges), axis=0)))
    angles = np.concatenate(cols, axis=1) if cols else np.zeros((bvh.n_frames, 0))
    root = hum.segments[0]
    pos = (fk.positions[:, root.driver] * hum.scale) @ hum.to_model.T + hum.shift
    quat = matrix_to_quaternion(L[:, 0])
    for t in range(1, quat.shape[0]):  # sign-continuous for interpolation
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    times = np.arange(bvh.n_frames) * bvh.frame_time
    return Targets(times, angles, L, pos, quat)
