"""BVH-driven bodies: any humanoid motion-capture clip, its joints mapped onto the canonical skeleton.

``bvh_motion`` reads a clip, maps its joints by structure (``nssjax.io.bvh_map``: pelvis and
chest branches, head as the chest's shortest limb, two-link arms and legs, the neck nearest the
shoulders' height; names of known conventions, ``skeleton.BVH_NAME_MAPS``, only pick the chest
joint and the extremities and say which links of a limb are the upper and lower ones), detects
the up axis from posed frames and the unit from the stature, refuses a body whose proportions
are not a human's, converts to the nssjax frame (Z up, mm), resamples to a capture rate by
picking the nearest source frame (no interpolation, so the ground truth stays exact), and
returns a :class:`JointMotion` that ``synthesize`` puts a capsule body on.

Stature. The body's height is measured in the rest pose along the rest pose's own trunk axis
(pelvis to neck) and over posed frames along the detected up axis (90th percentile over up to 50
frames); the rest measure is kept when the two agree within ``_REST_AGREES`` (it is exact for a
standing rest pose), otherwise the posed one is used (a rest pose that is not a standing body).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InvalidInputError
from ..io.bvh import BVH, bvh_forward_kinematics, read_bvh
from ..io.bvh_map.measures import axis_rotation_to_z, posed_frames, posed_up, proportions_problem
from ..io.bvh_map.structure import HumanoidMap, map_humanoid
from .motions import JointMotion
from .skeleton import BVH_NAME_MAPS, JOINTS, Proportions

__all__ = [
    "map_bvh_joints", "bvh_up_axis", "bvh_unit_mm", "bvh_motion", "body_problem", "UNIT_CANDIDATES_MM",
    "MAX_OUTPUT_FRAMES",
]  # fmt: skip

UNIT_CANDIDATES_MM = {"mm": 1.0, "cm": 10.0, "inch": 25.4, "cmu": 1000.0 / 0.45 * 0.0254, "m": 1000.0}
"""Units a BVH file may be in; CMU's conversions use 1 unit = 1/0.45 inch = 56.44 mm."""

MAX_OUTPUT_FRAMES = 1_000_000
"""Most frames ``bvh_motion`` resamples a clip to (checked before anything is allocated)."""

_OPTIONAL = {"head_top", "l_hand_end", "r_hand_end", "l_toe", "r_toe", "chest"}
_REST_AGREES = 1.3  # rest and posed statures within this ratio: the rest pose stands
_CHEST_AT = 0.64  # the canonical chest's height between pelvis and neck (Proportions: 0.72 of 0.545..0.818)


def _descends(bvh: BVH, a: int, b: int) -> bool:
    """Whether joint ``b`` is ``a`` or below it."""
    while b >= 0:
        if b == a:
            return True
        b = bvh.joints[b].parent
    return False


def _hint(bvh: BVH, canon: str, ok) -> tuple[int, bool] | None:
    """The first name candidate of ``canon`` that is in the file and that ``ok(joint)`` accepts."""
    names = {j.name: i for i, j in enumerate(bvh.joints)}
    for name, use_end in BVH_NAME_MAPS.get(canon, ()):
        i = names.get(name)
        if i is not None and (not use_end or bvh.joints[i].end_site is not None) and ok(i):
            return i, use_end
    return None


def _humanoid_map(bvh: BVH) -> HumanoidMap:
    try:
        return map_humanoid(bvh, hints=BVH_NAME_MAPS, need_legs=True)
    except InvalidInputError as exc:
        raise InvalidInputError(f"cannot map joints onto the canonical skeleton by structure: {exc}") from exc


def _joint_map(hm: HumanoidMap) -> dict[str, tuple[int, bool]]:
    bvh, tree = hm.tree.bvh, hm.tree
    out: dict[str, tuple[int, bool]] = {"pelvis": (hm.pelvis, False), "neck": (hm.neck, False),
                                        "head": (hm.skull, False)}  # fmt: skip
    between = tree.path(hm.pelvis, hm.neck)[1:-1]
    chest = _hint(bvh, "chest", lambda i: i in between)
    if chest is None and between:
        axis = tree.rest[hm.neck] - tree.rest[hm.pelvis]
        h = [float((tree.rest[c] - tree.rest[hm.pelvis]) @ axis) / float(axis @ axis) for c in between]
        chest = (between[int(np.argmin(np.abs(np.array(h) - _CHEST_AT)))], False)
    if chest is not None:
        out["chest"] = chest
    top = _hint(bvh, "head_top", lambda i: _descends(bvh, hm.skull, i)) or tree.single_end(hm.skull)
    if top is not None:
        out["head_top"] = top
    for limbs, names, extremity in ((hm.arms, ("shoulder", "elbow", "wrist"), "hand_end"),
                                    (hm.legs, ("hip", "knee", "ankle"), "toe")):  # fmt: skip
        sides = [lb.side for lb in limbs]
        if sorted(sides) != ["l", "r"]:
            sides = ["l", "r"]  # no side names, no rest-pose x: the first limb is called the left one
        for lb, side in zip(limbs, sides, strict=True):
            for canon, ref in zip(names, (lb.root, lb.bend, lb.tip), strict=True):
                out[f"{side}_{canon}"] = ref
            if not lb.tip[1]:
                end = _hint(bvh, f"{side}_{extremity}", lambda i, t=lb.tip[0]: i != t and _descends(bvh, t, i))
                end = end or lb.end
                if end is not None:
                    out[f"{side}_{extremity}"] = end
    return out


def map_bvh_joints(bvh: BVH) -> dict[str, tuple[int, bool]]:
    """Canonical joint -> (BVH joint index, use its End Site), by structure (see the module).

    Extremities (head top, hand ends, toes) and the chest may be missing: they are then
    extrapolated from their neighbours. Raises ``InvalidInputError`` when the hierarchy is not a
    humanoid with a head, two arms and two legs.
    """
    return _joint_map(_humanoid_map(bvh))


def _raw_joints(bvh: BVH, mapping, frames=None) -> np.ndarray:
    fk = bvh_forward_kinematics(bvh, frames)
    T = fk.positions.shape[0]
    J = np.full((T, len(JOINTS), 3), np.nan)
    for c, (i, use_end) in mapping.items():
        J[:, JOINTS.index(c)] = fk.end_sites[i] if use_end else fk.positions[:, i]
    return J


def _rest(bvh: BVH) -> BVH:
    return BVH(bvh.joints, bvh.frame_time, np.zeros((1, bvh.motion.shape[1])), bvh.path)


def bvh_up_axis(bvh: BVH) -> int:
    """Index (0, 1, 2) of the file's up axis over posed frames (``nssjax.io.bvh_map.posed_up``)."""
    return posed_up(_humanoid_map(bvh))[1]


def _heights(J: np.ndarray, up: np.ndarray, mapping, *, toes: bool) -> np.ndarray:
    """Per frame: the head's top (or the head joint) above the lowest foot point, along ``up``."""
    top = J[:, JOINTS.index("head_top" if "head_top" in mapping else "head")] @ up
    feet = ["l_ankle", "r_ankle"] + ([n for n in ("l_toe", "r_toe") if n in mapping] if toes else [])
    return top - np.min(np.stack([J[:, JOINTS.index(n)] @ up for n in feet]), axis=0)


def _statures(bvh: BVH, hm: HumanoidMap, mapping, up: np.ndarray) -> tuple[float, float, str]:
    """File-unit statures for the unit (to the top of the toes) and for the rescale (to the
    ankles; x1.06 without a head top), and which pose gave them ("rest" or "posed")."""
    rest = _raw_joints(_rest(bvh), mapping)
    d = rest[0, JOINTS.index("neck")] - rest[0, JOINTS.index("pelvis")]
    axis = int(np.argmax(np.abs(d)))
    rest_up = np.eye(3)[axis] * (np.sign(d[axis]) or 1.0)  # the rest pose's own trunk axis
    posed = _raw_joints(bvh, mapping, posed_frames(bvh))
    factor = 1.0 if "head_top" in mapping else 1.06
    r_unit, p_unit = (
        float(_heights(rest, rest_up, mapping, toes=True)[0]),
        float(np.percentile(_heights(posed, up, mapping, toes=True), 90)),
    )
    if r_unit > 0 and p_unit > 0 and 1.0 / _REST_AGREES <= r_unit / p_unit <= _REST_AGREES:
        return r_unit, float(_heights(rest, rest_up, mapping, toes=False)[0]) * factor, "rest"
    p_scale = float(np.percentile(_heights(posed, up, mapping, toes=False), 90)) * factor
    if not (p_unit > 0 and p_scale > 0):
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the body has no height over the clip; pass unit_mm")
    return p_unit, p_scale, "posed"


def _unit_for(stature: float) -> float:
    units = np.array(list(UNIT_CANDIDATES_MM.values()))
    return float(units[np.argmin(np.abs(np.log(stature * units / 1700.0)))])


def bvh_unit_mm(bvh: BVH, up: int | None = None) -> float:
    """Millimetres per file unit: the candidate unit giving a stature nearest 1.7 m (the stature
    of the rest pose when it stands, else over posed frames; ``up``: the up axis, default posed)."""
    hm = _humanoid_map(bvh)
    mapping = _joint_map(hm)
    _, axis, sign = posed_up(hm)
    vec = np.eye(3)[axis if up is None else int(up)] * sign
    return _unit_for(_statures(bvh, hm, mapping, vec)[0])


def body_problem(joints) -> str | None:
    """What makes canonical joints (``JOINTS`` order, (T, 21, 3) or (21, 3), mm) not a human
    body (None when nothing does), from median segment lengths over the frames: the torso
    (pelvis to neck) longer than the neck (neck to head centre), head and neck at most 1.2
    torsos, legs (hip to ankle) 0.8-4 torsos, arms (shoulder to wrist) 0.35-1.4 legs."""
    J = np.asarray(joints, dtype=np.float64)
    J = J[None] if J.ndim == 2 else J
    if J.ndim != 3 or J.shape[1:] != (len(JOINTS), 3):
        return f"joints must have shape (T, {len(JOINTS)}, 3), got {J.shape}"
    ix = JOINTS.index

    def length(*names: str) -> float:
        return float(
            np.nanmedian(
                sum(
                    np.linalg.norm(J[:, ix(b)] - J[:, ix(a)], axis=1)
                    for a, b in zip(names[:-1], names[1:], strict=True)
                )
            )
        )

    torso, neck, head = length("pelvis", "neck"), length("neck", "head"), length("neck", "head", "head_top")
    if not np.isfinite(torso) or torso <= 0:
        return "the torso (pelvis to neck) has no length"
    if neck >= torso:
        return f"the torso ({torso:.0f} mm) is not longer than the neck ({neck:.0f} mm)"
    if head > 1.2 * torso:
        return f"head and neck ({head:.0f} mm) are longer than 1.2 torsos ({torso:.0f} mm)"
    legs = [length(f"{s}_hip", f"{s}_knee", f"{s}_ankle") for s in "lr"]
    arms = [length(f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist") for s in "lr"]
    for leg in legs:
        if not 0.8 * torso <= leg <= 4.0 * torso:
            return f"a leg ({leg:.0f} mm) is not 0.8-4 torsos ({torso:.0f} mm) long"
    for arm in arms:
        if not 0.35 * np.mean(legs) <= arm <= 1.4 * np.mean(legs):
            return f"an arm ({arm:.0f} mm) is not 0.35-1.4 legs ({np.mean(legs):.0f} mm) long"
    return None


def _fill_optional(J: np.ndarray, prop_height: float) -> np.ndarray:
    """Extrapolate missing chest / extremities from their neighbours (per frame)."""
    ix = JOINTS.index

    def missing(name):
        return np.isnan(J[:, ix(name)]).any(axis=1)

    m = missing("chest")
    J[m, ix("chest")] = J[m, ix("pelvis")] + 0.64 * (J[m, ix("neck")] - J[m, ix("pelvis")])
    m = missing("head_top")
    d = J[m, ix("head")] - J[m, ix("neck")]
    J[m, ix("head_top")] = J[m, ix("head")] + d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) * (
        0.13 * prop_height
    )
    for s in ("l", "r"):
        m = missing(f"{s}_hand_end")
        J[m, ix(f"{s}_hand_end")] = J[m, ix(f"{s}_wrist")] + 0.74 * (J[m, ix(f"{s}_wrist")] - J[m, ix(f"{s}_elbow")])
        m = missing(f"{s}_toe")
        J[m, ix(f"{s}_toe")] = J[m, ix(f"{s}_ankle")] + np.array([0.0, -0.13 * prop_height, -0.02 * prop_height])
    return J


def _head_centre(J: np.ndarray, r_head: float) -> np.ndarray:
    """BVH head joints sit at the skull's base: the ground-truth head centre is halfway to the
    end site. The head is a sphere there; its top (the extremity) is the sphere's point farthest
    from the neck, ``r_head`` beyond the centre along neck -> head."""
    ix = JOINTS.index
    J[:, ix("head")] = 0.5 * (J[:, ix("head")] + J[:, ix("head_top")])
    d = J[:, ix("head")] - J[:, ix("neck")]
    J[:, ix("head_top")] = J[:, ix("head")] + d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) * r_head
    return J


def bvh_motion(
    source: str | os.PathLike | BVH,
    *,
    fps: float | None = 10.0,
    max_frames: int | None = None,
    start_frame: int = 0,
    unit_mm: float | None = None,
    stature_mm: float | None = 1750.0,
    thickness: float = 1.0,
) -> JointMotion:
    """Canonical joint motion (mm, Z up) of a BVH clip, resampled to ``fps`` (None: all frames).

    By default the clip is rescaled to a ``stature_mm`` tall body (units of BVH files are not
    recorded in them, and a guessed unit can be off by 2x); ``stature_mm=None`` keeps the
    clip's size in ``unit_mm`` (default: the detected unit). The body's radii follow the
    stature.
    """
    bvh = source if isinstance(source, BVH) else read_bvh(source)
    where = bvh.path or "BVH"
    if bvh.n_frames == 0:
        raise InvalidInputError(f"{where}: the clip has no frames")
    if fps is not None and (isinstance(fps, bool) or not (np.isfinite(fps) and fps > 0)):
        raise InvalidInputError(f"fps must be positive, got {fps}")
    if unit_mm is not None and not (np.isfinite(unit_mm) and unit_mm > 0):
        raise InvalidInputError(f"unit_mm must be a positive number of mm per file unit, got {unit_mm!r}")
    if not (isinstance(start_frame, (int, np.integer)) and 0 <= start_frame < bvh.n_frames):
        raise InvalidInputError(f"{where}: start_frame must be a frame of the clip (0-{bvh.n_frames - 1}), "
                                f"got {start_frame!r}")  # fmt: skip
    hm = _humanoid_map(bvh)
    problem = proportions_problem(hm)
    if problem is not None:
        raise InvalidInputError(
            f"{where}: the mapped body does not have a human's proportions: {problem}. Pass a humanoid BVH "
            "(head, two arms and two legs on a spine)"
        )
    mapping = _joint_map(hm)
    _, up, sign = posed_up(hm)
    C = axis_rotation_to_z(up, sign)
    stature_unit, stature_file, _ = _statures(bvh, hm, mapping, np.eye(3)[up] * sign)
    unit = _unit_for(stature_unit) if unit_mm is None else float(unit_mm)
    src_fps = bvh.fps
    if fps is None:
        frames = np.arange(start_frame, bvh.n_frames)
        out_fps = src_fps
    else:
        duration = (bvh.n_frames - 1 - start_frame) / src_fps
        n_float = duration * float(fps) + 1.0
        if max_frames is not None:
            n_float = min(n_float, float(max_frames))
        if not n_float <= MAX_OUTPUT_FRAMES:
            raise InvalidInputError(
                f"{where}: resampling the {duration:.6g} s clip (frame time {bvh.frame_time:g} s) to {fps:g} fps "
                f"gives {n_float:.3g} frames, more than {MAX_OUTPUT_FRAMES}; check the file's Frame Time or "
                "pass max_frames"
            )
        n = int(np.floor(duration * fps + 1e-9)) + 1
        if max_frames is not None:
            n = min(n, int(max_frames))
        frames = start_frame + np.rint(np.arange(n) / fps * src_fps).astype(int)
        frames = frames[frames < bvh.n_frames]
        out_fps = float(fps)
    if max_frames is not None:
        frames = frames[: int(max_frames)]
    if len(frames) == 0:
        raise InvalidInputError(f"{where}: no frames at or after start_frame={start_frame}")
    J = (_raw_joints(bvh, mapping, frames) * unit) @ C.T
    stature = stature_file * unit
    if stature_mm is not None:
        J = J * (float(stature_mm) / stature)
        stature = float(stature_mm)
    J = _fill_optional(J, stature)
    prop = Proportions(height_mm=stature, thickness=thickness)
    J = _head_centre(J, prop.radius("head"))
    problem = body_problem(J)
    if problem is not None:
        raise InvalidInputError(f"{where}: the clip's body does not have a human's proportions: {problem}")
    # stand the clip on the floor: the lowest foot point of the clip at z = radius of the foot
    feet = J[:, [JOINTS.index(n) for n in ("l_ankle", "r_ankle", "l_toe", "r_toe")], 2]
    J[..., 2] -= feet.min() - prop.radius("foot")
    name = os.path.splitext(os.path.basename(bvh.path))[0] if bvh.path else "bvh"
    return JointMotion(name, out_fps, J, prop, None, source=str(bvh.path))
