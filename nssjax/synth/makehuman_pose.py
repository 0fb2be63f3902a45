"""Retargeting onto the MakeHuman body: ``pose_makehuman``.

``pose_makehuman`` retargets a canonical joint array (from a BVH clip or a procedural motion)
onto the body: each bone is swung so that the body's own canonical link points along the
target's (the minimal rotation from its parent's frame; the pelvis and chest take their twist
from the hip and shoulder lines), the bone lengths stay the body's. The ground truth is then the
body's own posed joints.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..geometry import unit_or_none
from ..kinematics.rotations import rotation_between
from .makehuman_body import MakeHumanBody, MakeHumanPose, skin
from .skeleton import JOINTS

__all__ = ["pose_makehuman"]

# bones swung so that a canonical link (from joint, to joint) of the body points along the target's
_AIMED: dict[str, tuple[str, str]] = {"LowerBack": ("pelvis", "chest")}
for _s, _S in (("l", "Left"), ("r", "Right")):
    _AIMED.update({
        f"{_S}Arm": (f"{_s}_shoulder", f"{_s}_elbow"), f"{_S}ForeArm": (f"{_s}_elbow", f"{_s}_wrist"),
        f"{_S}Hand": (f"{_s}_wrist", f"{_s}_hand_end"), f"{_S}UpLeg": (f"{_s}_hip", f"{_s}_knee"),
        f"{_S}Leg": (f"{_s}_knee", f"{_s}_ankle"), f"{_S}Foot": (f"{_s}_ankle", f"{_s}_toe"),
    })  # fmt: skip

# limbs whose upper bone takes its twist from the bend plane: bone -> (root, middle, end joint)
_HINGED: dict[str, tuple[str, str, str]] = {}
for _s, _S in (("l", "Left"), ("r", "Right")):
    _HINGED[f"{_S}Arm"] = (f"{_s}_shoulder", f"{_s}_elbow", f"{_s}_wrist")
    _HINGED[f"{_S}UpLeg"] = (f"{_s}_hip", f"{_s}_knee", f"{_s}_ankle")
_HINGE_BEND_DEG = (10.0, 30.0)
"""Below the first bend the twist is the minimal rotation's, above the second the elbow or
knee turns about the body's own hinge axis; in between the twist blends smoothly."""


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray | None:
    """Orthonormal columns (e1 along ``primary``, e2 the part of ``secondary`` normal to it)."""
    e1 = unit_or_none(primary)
    if e1 is None:
        return None
    e2 = unit_or_none(secondary - np.dot(secondary, e1) * e1)
    if e2 is None:
        return None
    return np.stack([e1, e2, np.cross(e1, e2)], axis=1)


def _twist(d: np.ndarray, src: np.ndarray, dst: np.ndarray, fraction: float) -> np.ndarray:
    """Rotation about unit ``d`` by ``fraction`` of the angle taking ``src`` to ``dst`` (both
    projected normal to ``d``)."""
    src = src - np.dot(src, d) * d
    dst = dst - np.dot(dst, d) * d
    angle = fraction * np.arctan2(np.dot(d, np.cross(src, dst)), np.dot(src, dst))
    K = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def _bend(J: np.ndarray, a: str, b: str, c: str) -> tuple[float, np.ndarray | None]:
    """Bend angle (deg) at joint ``b`` of the chain a-b-c and the unit normal of its plane."""
    ix = JOINTS.index
    u, v = J[ix(b)] - J[ix(a)], J[ix(c)] - J[ix(b)]
    n = np.cross(u, v)
    angle = float(np.degrees(np.arctan2(np.linalg.norm(n), np.dot(u, v))))
    return angle, unit_or_none(n)


def _aim(u: np.ndarray, pivot: np.ndarray, start: np.ndarray, d: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Vector ``v`` of length ``|u|`` with ``pivot + v + w - start`` along ``d`` (``s > 0``).

    The bone turns about ``pivot``; the child joint ends at ``pivot + v + w``; the link
    starts at ``start``. The farther ray-sphere intersection, or the closest approach."""
    a = start - pivot - w
    L2 = float(np.dot(u, u))
    ad = float(np.dot(a, d))
    disc = ad * ad - float(np.dot(a, a)) + L2
    s = -ad + np.sqrt(max(disc, 0.0))
    v = a + s * d
    if disc < 0:
        v = v / max(float(np.linalg.norm(v)), 1e-12) * np.sqrt(L2)
    return v


def _leg_length(J: np.ndarray) -> float:
    ix = JOINTS.index
    hip, knee, ankle = (J[[ix(f"l_{n}"), ix(f"r_{n}")]] for n in ("hip", "knee", "ankle"))
    return float(np.mean(np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1)))


def pose_makehuman(
    body: MakeHumanBody, joints: Float[np.ndarray, "21 3"], *, root_scale: float | None = None
) -> MakeHumanPose:
    """Pose the body so that its canonical links point along those of ``joints`` (mm).

    The pelvis goes to the target's, its height multiplied by ``root_scale``: by default the
    body's leg length over the target's, so that a clip's feet stay near the floor (pass 1.0
    to put the pelvis exactly on the target's). Bone lengths are the body's; every link's
    direction is the target's, except the clavicles and the hip joints, which move with the
    chest and pelvis.

    Twist, which joint positions do not fix: the pelvis and chest take theirs from the hip and
    shoulder lines, an upper arm or thigh from the bend plane of its elbow or knee (so that they
    bend about the body's own hinge axis; see ``_HINGE_BEND_DEG``), every other bone the minimal
    rotation from its parent's frame. Fingers, toes, clavicles and hip joints keep their
    parent's frame.
    """
    T = np.asarray(joints, dtype=np.float64)
    if T.shape != (len(JOINTS), 3) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f"joints must be a finite ({len(JOINTS)}, 3) array in mm, got {T.shape}")
    ix = JOINTS.index
    scale = _leg_length(body.joints) / _leg_length(T) if root_scale is None else float(root_scale)
    B = body.n_bones
    R = np.zeros((B, 3, 3))
    H = np.zeros((B, 3))  # posed bone heads
    rest_J = body.joints
    bi = {n: i for i, n in enumerate(body.bone_names)}

    def posed_joint(name: str) -> np.ndarray:
        b = body.joint_bones[ix(name)]
        return R[b] @ (rest_J[ix(name)] - body.bone_heads[b]) + H[b]

    def target_dir(a: str, b: str) -> np.ndarray | None:
        return unit_or_none(T[ix(b)] - T[ix(a)])

    def rest_frame(J, a, b, c, d):
        return _frame(J[ix(b)] - J[ix(a)], J[ix(d)] - J[ix(c)])

    head_R = None
    for b, name in enumerate(body.bone_names):
        p = body.bone_parents[b]
        if p < 0:
            H[b] = T[ix("pelvis")] * [1.0, 1.0, scale]
            Fr = rest_frame(rest_J, "r_hip", "l_hip", "pelvis", "chest")
            Ft = rest_frame(T, "r_hip", "l_hip", "pelvis", "chest")
            R[b] = np.eye(3) if Fr is None or Ft is None else Ft @ Fr.T
            continue
        H[b] = R[p] @ (body.bone_heads[b] - body.bone_heads[p]) + H[p]
        R[b] = R[p]
        if name == "Spine1":  # the chest: link chest -> neck, twist from the shoulder line
            Fr = rest_frame(rest_J, "chest", "neck", "r_shoulder", "l_shoulder")
            Ft = rest_frame(T, "chest", "neck", "r_shoulder", "l_shoulder")
            if Fr is not None and Ft is not None:
                R[b] = Ft @ Fr.T
        elif name == "Neck":  # links neck -> head and head -> head_top through Neck and Head
            u_head = R[p] @ (rest_J[ix("head_top")] - rest_J[ix("head")])
            d2 = target_dir("head", "head_top")
            head_R = R[p] if d2 is None else rotation_between(u_head, d2) @ R[p]
            d1 = target_dir("neck", "head")
            if d1 is not None:
                jh = body.bone_heads[bi["Head"]]
                u = R[p] @ (jh - body.bone_heads[b])
                w = head_R @ (rest_J[ix("head")] - jh)
                v = _aim(u, H[b], H[b], d1, w)
                R[b] = rotation_between(u, v) @ R[p]
        elif name == "Head" and head_R is not None:
            R[b] = head_R
        elif name in _AIMED:
            a, c = _AIMED[name]
            d = target_dir(a, c)
            if d is not None:
                # the child joint is fixed in this bone or in a descendant that keeps its frame
                u = R[p] @ (rest_J[ix(c)] - body.bone_heads[b])
                v = _aim(u, H[b], posed_joint(a), d, np.zeros(3))
                R[b] = rotation_between(u, v) @ R[p]
                if name in _HINGED:
                    bend, n_t = _bend(T, *_HINGED[name])
                    _, n_r = _bend(rest_J, *_HINGED[name])
                    lo, hi = _HINGE_BEND_DEG
                    x = float(np.clip((bend - lo) / (hi - lo), 0.0, 1.0))
                    if n_t is not None and n_r is not None and x > 0:
                        R[b] = _twist(d, R[b] @ n_r, n_t, x * x * (3 - 2 * x)) @ R[b]
    t = H - np.einsum("bij,bj->bi", R, body.bone_heads)
    J = np.array([R[body.joint_bones[j]] @ rest_J[j] + t[body.joint_bones[j]] for j in range(len(JOINTS))])
    return MakeHumanPose(skin(body, R, t), J, R, t)
