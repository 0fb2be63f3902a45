"""BVH-driven bodies: any motion-capture clip whose joints map onto the canonical skeleton.

``bvh_motion`` reads a clip, maps its joint names (Mixamo-like, CMU 3dsMax / Daz /
MotionBuilder conventions; see ``skeleton.BVH_NAME_MAPS``), converts to the nssjax frame
(Z up, mm), resamples to a capture rate by picking the nearest source frame (no interpolation,
so the ground truth stays exact), and returns a :class:`JointMotion` that ``synthesize``
puts a capsule body on.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InvalidInputError
from ..io.bvh import BVH, forward_kinematics, read_bvh
from .motions import JointMotion
from .skeleton import BVH_NAME_MAPS, JOINTS, Proportions

__all__ = ["map_bvh_joints", "bvh_up_axis", "bvh_unit_mm", "bvh_motion", "UNIT_CANDIDATES_MM"]

UNIT_CANDIDATES_MM = {"mm": 1.0, "cm": 10.0, "inch": 25.4, "cmu": 1000.0 / 0.45 * 0.0254, "m": 1000.0}
"""Units a BVH file may be in; CMU's conversions use 1 unit = 1/0.45 inch = 56.44 mm."""

_OPTIONAL = {"head_top", "l_hand_end", "r_hand_end", "l_toe", "r_toe", "chest"}


def map_bvh_joints(bvh: BVH) -> dict[str, tuple[int, bool]]:
    """Canonical joint -> (BVH joint index, use its End Site). Raises if a body joint is missing.

    Extremities (head top, hand ends, toes) and the chest may be missing: they are then
    extrapolated from their neighbours.
    """
    names = {j.name: i for i, j in enumerate(bvh.joints)}
    out: dict[str, tuple[int, bool]] = {}
    for canon, candidates in BVH_NAME_MAPS.items():
        for name, use_end in candidates:
            i = names.get(name)
            if i is not None and (not use_end or bvh.joints[i].end_site is not None):
                out[canon] = (i, use_end)
                break
    missing = [c for c in JOINTS if c not in out and c not in _OPTIONAL]
    if missing:
        raise InvalidInputError(
            f"{bvh.path or 'BVH'}: cannot map joints {missing} onto the canonical skeleton; the file's "
            f"joints are {bvh.names}. Known conventions: Mixamo-like (Hips, LeftArm, LeftUpLeg, ...), "
            "CMU 3dsMax (LeftShoulder, LeftHip, ...), CMU Daz (lShldr, lThigh, ...)"
        )
    return out


def _raw_joints(bvh: BVH, mapping, frames=None) -> np.ndarray:
    fk = forward_kinematics(bvh, frames)
    T = fk.positions.shape[0]
    J = np.full((T, len(JOINTS), 3), np.nan)
    for c, (i, use_end) in mapping.items():
        J[:, JOINTS.index(c)] = fk.end_sites[i] if use_end else fk.positions[:, i]
    return J


def _rest(bvh: BVH) -> BVH:
    return BVH(bvh.joints, bvh.frame_time, np.zeros((1, bvh.motion.shape[1])), bvh.path)


def bvh_up_axis(bvh: BVH) -> int:
    """Index (0, 1, 2) of the file's up axis, from the rest pose (pelvis -> neck)."""
    mapping = map_bvh_joints(bvh)
    J = _raw_joints(_rest(bvh), mapping)[0]
    d = J[JOINTS.index("neck")] - J[JOINTS.index("pelvis")]
    return int(np.argmax(np.abs(d)))


def _to_z_up(J: np.ndarray, up: int, sign: float) -> np.ndarray:
    """Proper rotation taking axis ``up`` (with ``sign``) to +Z."""
    if up == 2:
        R = np.eye(3) if sign > 0 else np.diag([1.0, -1.0, -1.0])
    elif up == 1:
        R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, y, z) -> (x, -z, y)
        if sign < 0:
            R = np.diag([1.0, -1.0, -1.0]) @ R
    else:
        R = np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]]).T  # (x, y, z) -> (-z, y, x)
        if sign < 0:
            R = np.diag([-1.0, 1.0, -1.0]) @ R
    return J @ R.T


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


def bvh_unit_mm(bvh: BVH, up: int | None = None) -> float:
    """Millimetres per file unit: the candidate unit giving a rest-pose stature nearest 1.7 m."""
    mapping = map_bvh_joints(bvh)
    up = bvh_up_axis(bvh) if up is None else up
    J = _raw_joints(_rest(bvh), mapping)[0]
    top = J[JOINTS.index("head_top")] if "head_top" in mapping else J[JOINTS.index("head")]
    feet = [J[JOINTS.index(n)] for n in ("l_ankle", "r_ankle", "l_toe", "r_toe") if n in mapping]
    stature = abs(top[up] - min(f[up] for f in feet))
    if not stature > 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the rest pose has no height; pass unit_mm explicitly")
    units = np.array(list(UNIT_CANDIDATES_MM.values()))
    return float(units[np.argmin(np.abs(np.log(stature * units / 1700.0)))])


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
    mapping = map_bvh_joints(bvh)
    if bvh.n_frames == 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the clip has no frames")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be positive, got {fps}")
    up = bvh_up_axis(bvh)
    rest = _raw_joints(_rest(bvh), mapping)[0]
    sign = float(np.sign((rest[JOINTS.index("neck")] - rest[JOINTS.index("pelvis")])[up]))
    unit = bvh_unit_mm(bvh, up) if unit_mm is None else float(unit_mm)
    src_fps = bvh.fps
    if fps is None:
        frames = np.arange(start_frame, bvh.n_frames)
        out_fps = src_fps
    else:
        duration = (bvh.n_frames - 1 - start_frame) / src_fps
        n = int(np.floor(duration * fps + 1e-9)) + 1
        frames = start_frame + np.rint(np.arange(n) / fps * src_fps).astype(int)
        frames = frames[frames < bvh.n_frames]
        out_fps = float(fps)
    if max_frames is not None:
        frames = frames[: int(max_frames)]
    if len(frames) == 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: no frames at or after start_frame={start_frame}")
    J = _raw_joints(bvh, mapping, frames) * unit
    J = _to_z_up(J, up, sign)
    rest_mm = _to_z_up(rest[None] * unit, up, sign)[0]
    top = rest_mm[JOINTS.index("head_top")] if "head_top" in mapping else rest_mm[JOINTS.index("head")]
    feet_z = min(rest_mm[JOINTS.index(n)][2] for n in ("l_ankle", "r_ankle"))
    stature = float(top[2] - feet_z) * (1.06 if "head_top" not in mapping else 1.0)
    if stature_mm is not None:
        J = J * (float(stature_mm) / stature)
        stature = float(stature_mm)
    J = _fill_optional(J, stature)
    prop = Proportions(height_mm=stature, thickness=thickness)
    J = _head_centre(J, prop.radius("head"))
    # stand the clip on the floor: the lowest foot point of the clip at z = radius of the foot
    feet = J[:, [JOINTS.index(n) for n in ("l_ankle", "r_ankle", "l_toe", "r_toe")], 2]
    J[..., 2] -= feet.min() - prop.radius("foot")
    name = os.path.splitext(os.path.basename(bvh.path))[0] if bvh.path else "bvh"
    return JointMotion(name, out_fps, J, prop, None, source=str(bvh.path))
