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

The mapping is structural and shared with ``nssjax.synth.bvh_motion``
(``nssjax.io.bvh_map.map_humanoid``): pruned fingers, eyes and toes; a pelvis branch (two
legs and the spine) and a chest branch (head and two arms), or one branch with all five limbs
(nssjax's own BVH) or three (an upper-body file); the head is the chest's shortest limb, the
neck the joint nearest the shoulders' height, the limbs' two links the longest consecutive
pair off the trunk's midline (joint names of a known convention, ``BVH_NAME_MAPS``, may say
which). The torso runs from the pelvis to the neck; the head from the neck to the head's far end.

Targets. Each segment's rotation relative to its parent becomes its three hinge angles
(:func:`hinge_angles`): the unwrapped Euler decomposition away from gimbal lock (exact), damped
least squares from the previous frame near it (a bounded step with a small rotation error that
the next frames take up, instead of the 180-degree jumps of a per-frame decomposition), so the
targets are continuous over time.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..io.bvh import BVH, bvh_forward_kinematics
from ..io.bvh_map.measures import axis_rotation_to_z, posed_frames, posed_up
from ..io.bvh_map.structure import HumanoidMap, map_humanoid, side_from_names
from ..kinematics.rotations import EULER_ORDERS, matrix_to_euler, matrix_to_quaternion, unwrap_euler

__all__ = [
    "Segment", "Humanoid", "Targets", "map_hierarchy", "joint_targets", "hinge_angles", "UNIT_CANDIDATES_MM",
    "TARGET_DAMPING", "LOCK_COS",
]  # fmt: skip

UNIT_CANDIDATES_MM = {"mm": 1.0, "cm": 10.0, "inch": 25.4, "cmu": 1000.0 / 0.45 * 0.0254, "m": 1000.0}
"""Units a BVH file may be in (CMU: 1 unit = 1/0.45 inch); the one giving a 1.7 m stature wins."""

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


def _up_rotation(hm: HumanoidMap, up: str | None) -> np.ndarray:
    """The file-to-model rotation: the file's up axis (given, or the posed pelvis-to-head
    direction over the motion, ``bvh_map.posed_up``) to +Z."""
    if up is None:
        _, axis, sign = posed_up(hm)
    else:
        m = re.fullmatch(r"([+-]?)([xyzXYZ])", str(up))
        if m is None:
            raise InvalidInputError(f"up must be one of x, y, z, -x, -y, -z; got {up!r}")
        axis, sign = "xyz".index(m.group(2).lower()), -1.0 if m.group(1) == "-" else 1.0
    return axis_rotation_to_z(axis, sign)


def _stature(hm: HumanoidMap) -> float:
    """File units: trunk, head and leg bone paths (independent of the rest pose) / 0.95, or the
    trunk and head / 0.45 for an upper body."""
    t = hm.tree

    def path_len(a: int, b: int) -> float:  # a an ancestor of b
        return float(sum(np.linalg.norm(t.bvh.joints[k].offset) for k in t.path(a, b)[1:]))

    head0 = hm.head_chain[0]
    trunk_len = path_len(hm.pelvis, head0)
    head_len = max(float(np.linalg.norm(t.point(hm.head_end) - t.rest[head0])), path_len(head0, hm.head_chain[-1]))
    if hm.legs:
        leg = hm.legs[0]
        pts = [t.point(r) for r in leg.points]
        k = leg.k
        leg_len = np.linalg.norm(pts[k + 1] - pts[k]) + np.linalg.norm(pts[k + 2] - pts[k + 1])
        return float((trunk_len + head_len + leg_len) / 0.95)
    return float((trunk_len + head_len) / 0.45)


def _unit_mm(stature: float, unit_mm: float | None) -> float:
    """mm per file unit: the candidate giving a 1.7 m stature, or 1.7 m / stature when none fits."""
    if unit_mm is None:
        units = np.array(list(UNIT_CANDIDATES_MM.values()))
        unit_mm = float(units[np.argmin(np.abs(np.log(stature * units / 1700.0)))])
        if not 1300.0 <= stature * unit_mm <= 2100.0:  # no known unit fits (a drawn character): scale to 1.7 m
            unit_mm = 1700.0 / stature
    elif isinstance(unit_mm, bool) or not (np.isfinite(unit_mm) and unit_mm > 0):
        raise InvalidInputError(f"unit_mm must be a positive number of mm per file unit, got {unit_mm!r}")
    return float(unit_mm)


def _radii(h_m: float, radii: dict[str, float] | None) -> dict[str, float]:
    r = {k: v * h_m for k, v in RADII.items()}
    for k, v in (radii or {}).items():
        if k not in RADII or not (np.isfinite(v) and v > 0):
            raise InvalidInputError(f"radii: {k!r}={v!r}; keys are {sorted(RADII)}, values positive mm")
        r[k] = v / 1000.0
    return r


def _segments(hm: HumanoidMap, C: np.ndarray, scale: float, r: dict[str, float], upper_body: bool) -> list[Segment]:
    """Pelvis, torso, head and the two-link limbs (arms; legs for the full body) at rest, model metres."""
    t = hm.tree
    names, rest = t.bvh.names, t.rest

    def P(x) -> tuple[float, float, float]:
        return tuple(float(v) for v in (C @ (np.asarray(x) * scale)))  # type: ignore[return-value]

    pelvis, chest, neck = hm.pelvis, hm.chest, rest[hm.neck]
    if hm.legs:  # pelvis: a capsule between the hips (or a ball at the root)
        hip_pts = [t.point(lb.root) for lb in hm.legs]
    else:
        half = np.array([0.5, 0, 0]) * r["pelvis"] / scale
        hip_pts = [rest[pelvis] - half, rest[pelvis] + half]
    segs = [
        Segment("pelvis", "pelvis", -1, pelvis, P(rest[pelvis]), (P(hip_pts[0]), P(hip_pts[1])), r["pelvis"],
                "" if upper_body else "free", (names[pelvis],)),
        Segment("torso", "torso", 0, chest, P(rest[hm.waist] if hm.waist is not None else rest[pelvis]),
                (P(rest[pelvis]), P(neck)), r["torso"], "XYZ" if hm.waist is not None else "",
                tuple(names[k] for k in t.path(pelvis, chest))),
        Segment("head", "head", 1, hm.skull, P(neck), (P(neck), P(t.point(hm.head_end))), r["head"], "XYZ",
                tuple(names[k] for k in t.path(hm.neck, hm.skull))),
    ]  # fmt: skip
    limbs = [(a, 1) for a in hm.arms] + ([] if upper_body else [(g, 0) for g in hm.legs])
    for kind in ("arm", "leg"):
        group = [lb for lb, _ in limbs if lb.kind == kind]
        s = [side_from_names([names[j] for j in lb.chain]) for lb in group]
        labels = [f"{x}_{kind}" for x in s] if len(group) == 2 and set(s) == {"l", "r"} else None
        for n, lb in enumerate(group):
            label = labels[n] if labels else f"{kind}{n + 1}"
            parent = 1 if kind == "arm" else 0
            pts = [t.point(p) for p in lb.points]
            k = lb.k
            up_kind, lo_kind = ("upper_arm", "forearm") if kind == "arm" else ("thigh", "shin")
            segs.append(Segment(f"{label}_upper", up_kind, parent, lb.chain[k], P(pts[k]), (P(pts[k]), P(pts[k + 1])),
                                r[up_kind], "XYZ", (names[lb.chain[k]],)))  # fmt: skip
            lower = (P(pts[k + 1]), P(pts[k + 2]))
            segs.append(Segment(f"{label}_lower", lo_kind, len(segs) - 1, lb.chain[k + 1], P(pts[k + 1]), lower,
                                r[lo_kind], "XYZ", (names[lb.chain[k + 1]],)))  # fmt: skip
    return segs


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
    ``up``: the file's up axis (``"y"``, ``"-z"``, ...; default: the axis from pelvis to head
    over the motion). ``radii``: capsule radii in mm per segment kind (``RADII`` keys).
    The joints are found by ``nssjax.io.bvh_map.map_humanoid`` (the same mapping as
    ``nssjax.synth.bvh_motion``). Raises ``InvalidInputError`` when the hierarchy has no
    recognisable head, arms (and legs). Hinge orders are chosen per joint from the motion: the
    Tait-Bryan order whose middle angle stays farthest from gimbal lock over the clip.
    """
    if not isinstance(bvh, BVH):
        raise InvalidInputError(f"map_hierarchy needs a BVH, got {type(bvh).__name__}")
    if bvh.n_frames == 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the BVH has no frames to simulate")
    hm = map_humanoid(bvh, hints=_hints(), need_legs=False)
    if not upper_body and not hm.legs:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: the file has no legs; simulate it with upper_body=True")
    frames = posed_frames(bvh)
    fk = bvh_forward_kinematics(bvh, frames)
    scale = _unit_mm(_stature(hm), unit_mm) / 1000.0
    C = _up_rotation(hm, up)
    h_m = _stature(hm) * scale
    segs = _segments(hm, C, scale, _radii(h_m, radii), upper_body)
    hum = Humanoid(tuple(segs), not upper_body, C, scale, np.zeros(3), float(h_m), bvh.path)
    # hinge orders farthest from gimbal lock, and the shift that puts the floor at z = 0
    L = _local_model_rotations(hum, fk.rotations)
    segs = list(hum.segments)
    for i in hum.actuated:
        best = min(EULER_ORDERS, key=lambda o: float(np.abs(matrix_to_euler(L[:, i], o)[:, 1]).max()))
        segs[i] = _replace(segs[i], hinges=best)
    root_world = (fk.positions[:, hm.pelvis] * scale) @ C.T
    if upper_body or not hm.legs:
        shift = np.array([0.0, 0.0, 1.0]) - np.array(segs[0].origin)  # fixed pelvis 1 m above the origin
    else:
        # lowest point of the shins over the clip sits on the floor
        low = []
        for sg in segs:
            if sg.kind == "shin":
                k = sg.driver
                end_rel = np.asarray(sg.capsule[1]) - np.asarray(sg.origin)
                Rg = np.einsum("ij,tjk,lk->til", C, fk.rotations[:, k], C)
                low.append(((fk.positions[:, k] * scale) @ C.T + Rg @ end_rel)[:, 2] - sg.radius)
        z0 = float(np.min(low))
        shift = np.array([-root_world[0, 0], -root_world[0, 1], -z0])
    return Humanoid(tuple(segs), hum.floating, C, scale, shift, hum.stature_m, bvh.path)


def _hints():
    from ..synth.skeleton import BVH_NAME_MAPS

    return BVH_NAME_MAPS


def _replace(s: Segment, **kw) -> Segment:
    from dataclasses import replace

    return replace(s, **kw)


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


TARGET_DAMPING = 0.05
"""Damping (rad) of the hinge targets' least squares: near gimbal lock a frame's step is at most
the frame's rotation over this, instead of the unbounded Euler-angle rates there."""


def _axis_matrices(axes: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by angles ``q`` (N,) about coordinate axes ``axes`` (N,) (0, 1, 2)."""
    c, s = np.cos(q), np.sin(q)
    R = np.zeros((len(q), 3, 3))
    n = np.arange(len(q))
    i, j = (axes + 1) % 3, (axes + 2) % 3
    R[n, axes, axes] = 1.0
    R[n, i, i], R[n, j, j] = c, c
    R[n, i, j], R[n, j, i] = -s, s
    return R


def _log(R: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors of (N, 3, 3) rotations (SciPy's for angles near 180 degrees)."""
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=-1)
    s = np.linalg.norm(v, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(s, c)
    out = v * np.where(s > 1e-12, theta / np.maximum(s, 1e-300), 1.0)[:, None]
    far = c < -0.9
    if far.any():
        from scipy.spatial.transform import Rotation

        out[far] = Rotation.from_matrix(R[far]).as_rotvec()
    return out


LOCK_COS = 0.2
"""Frames whose middle hinge angle has a cosine below this (within about 12 degrees of gimbal
lock) get their hinge targets by damped least squares; the others by the Euler decomposition."""


def _dls_step(axes: np.ndarray, q: np.ndarray, R: np.ndarray, lam2: float, iterations: int) -> tuple[np.ndarray, float]:
    """Damped least-squares steps of hinge angles ``q`` (N, 3) about ``axes`` (N, 3) towards ``R``
    (N, 3, 3), and the rotation error (rad) left."""
    unit = np.eye(3)
    err = np.inf
    for _ in range(iterations):
        A = [_axis_matrices(axes[:, m], q[:, m]) for m in range(3)]
        e = _log(np.swapaxes(A[0] @ A[1] @ A[2], -1, -2) @ R)  # body-frame error
        err = float(np.abs(e).max())
        if err < 1e-10:
            break
        j2 = np.einsum("sji,sj->si", A[2], unit[axes[:, 1]])
        j1 = np.einsum("sji,sj->si", A[1] @ A[2], unit[axes[:, 0]])
        J = np.stack([j1, j2, unit[axes[:, 2]]], axis=-1)  # (N, 3, 3): a column per hinge
        JJt = J @ np.swapaxes(J, -1, -2) + lam2 * unit
        q = q + np.einsum("sji,sj->si", J, np.linalg.solve(JJt, e[..., None])[..., 0])
    return q, err


def _equivalent_nearest(track: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``track`` (N, 3, radians, Tait-Bryan) moved as a whole to the equivalent angles (the other
    branch ``(a + pi, pi - b, c + pi)`` and multiples of 2 pi) whose first frame is nearest ``q``."""
    best, cost = track, np.inf
    for cand in (track, np.array([np.pi, np.pi, np.pi]) + np.array([1.0, -1.0, 1.0]) * track):
        shifted = cand + 2 * np.pi * np.round((q - cand[0]) / (2 * np.pi))
        c = float(np.sum((shifted[0] - q) ** 2))
        if c < cost:
            best, cost = shifted, c
    return best


def hinge_angles(
    R: Float[np.ndarray, "T S 3 3"], orders: list[str], *, damping: float = TARGET_DAMPING, iterations: int = 4
) -> Float[np.ndarray, "T S 3"]:
    """Hinge angles (radians) of rotations ``R[t, s]`` composed intrinsically in ``orders[s]``,
    continuous over t. Away from gimbal lock: the Euler decomposition, unwrapped (``unwrap_euler``:
    no 360-degree wraps, no switch of branch), exact to rounding. Where the middle angle comes within
    ``LOCK_COS`` of the lock, each frame takes ``iterations`` damped least-squares steps from the
    previous frame's angles towards its rotation (body-frame Jacobian of the three hinges,
    ``dq = J^T (J J^T + damping^2)^-1 e``): a frame moves the angles at most about its rotation over
    ``damping``, the rotation error left at the lock is taken up on the next frames, and the Euler
    track resumes, moved to the equivalent angles nearest, once the error is gone."""
    T, S = R.shape[:2]
    out = np.zeros((T, S, 3))
    lam2 = float(damping) ** 2
    for k in range(S):
        order = orders[k]
        exact = np.radians(unwrap_euler(matrix_to_euler(R[:, k], order), axis=0))
        near = np.abs(np.cos(exact[:, 1])) < LOCK_COS
        axes = np.array([["XYZ".index(a) for a in order]])
        track = out[:, k]
        track[:] = exact
        t = 1
        while t < T:
            if not near[t]:
                t += 1
                continue
            q, err = track[t - 1][None], np.inf
            while t < T and (near[t] or err > 1e-9):
                q, err = _dls_step(axes, q, R[t, k][None], lam2, iterations)
                track[t] = q[0]
                t += 1
            if t < T:  # back on the Euler track, continuous with the last damped frame
                track[t:] = _equivalent_nearest(exact[t:], track[t - 1])
                exact = track.copy()
    return out


def joint_targets(hum: Humanoid, bvh: BVH) -> Targets:
    """The BVH's motion as the humanoid's hinge angles (continuous over frames, :func:`hinge_angles`)."""
    if bvh.n_frames == 0:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: no frames to simulate")
    drivers = {s.driver for s in hum.segments}
    if max(drivers) >= len(bvh.joints):
        raise InvalidInputError("joint_targets: the BVH is not the one the humanoid was mapped from")
    fk = bvh_forward_kinematics(bvh)
    L = _local_model_rotations(hum, fk.rotations)
    act = hum.actuated
    q = hinge_angles(L[:, act], [hum.segments[i].hinges for i in act])
    angles = q.reshape(bvh.n_frames, 3 * len(act))
    root = hum.segments[0]
    pos = (fk.positions[:, root.driver] * hum.scale) @ hum.to_model.T + hum.shift
    quat = matrix_to_quaternion(L[:, 0])
    for t in range(1, quat.shape[0]):  # sign-continuous for interpolation
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    times = np.arange(bvh.n_frames) * bvh.frame_time
    return Targets(times, angles, L, pos, quat)
