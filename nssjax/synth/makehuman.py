"""The real MakeHuman body: the hm08 skin, linear blend skinning, retargeting, voxelization.

Vocabulary and shapes (lengths in mm, the nssjax world frame: Z up, X to the body's left, the
body faces -Y, rest feet on z = 0):

- the *skin* is the ``body`` group of MakeHuman's ``base.obj`` (13380 vertices, quads split into
  triangles ``(F, 3)``, outward-oriented and closed: every edge is shared by two triangles);
- the *rig* is MakeHuman's CMU MotionBuilder-named skeleton (31 bones); a bone's head and tail
  are the centres of ``joint-*`` cubes of the base mesh; ``weights`` ``(V, B)`` are its skin
  weights for linear blend skinning (LBS) [MH];
- a *pose* is one rigid transform per bone, ``x -> rotations[b] @ x + translations[b]``; LBS
  moves vertex ``v`` by the weight-blended transform ``sum_b weights[v, b] * T_b(v)``;
- *canonical joints* ``(21, 3)`` are :data:`nssjax.synth.skeleton.JOINTS`, each a point fixed
  in one bone (``head`` is halfway between the skull base and the top cube ``joint-head-2``).

``pose_makehuman`` retargets a canonical joint array (from a BVH clip or a procedural motion)
onto the body: each bone is swung so that the body's own canonical link points along the
target's (the minimal rotation from its parent's frame; the pelvis and chest take their twist
from the hip and shoulder lines), the bone lengths stay the body's. The ground truth is then the
body's own posed joints. ``voxelize_mesh`` fills voxel centres inside the skin by signed ray
crossings along the three axes (majority vote; self-overlapping posed skin counts as inside).

[MH] MakeHuman hm08 base mesh and CMU MB rig, MPFB2 assets (CC0 1.0).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy import ndimage
from scipy.spatial import cKDTree

from ..errors import DataNotFoundError, InvalidInputError
from ..kinematics.rotations import rotation_between
from ..types import Volume, frozen
from .artifacts import ArtifactModel
from .groundtruth import SynthFrame, SynthSequence, separability
from .motions import JointMotion
from .shapes import Capsules, segment_distance
from .skeleton import JOINTS, PARTS, Proportions
from .voxelize import Grid, grid_for_bounds

__all__ = [
    "MakeHumanBody",
    "MakeHumanPose",
    "load_makehuman",
    "default_makehuman_folder",
    "skin",
    "pose_makehuman",
    "voxelize_mesh",
    "fit_capsules",
    "makehuman_frame",
    "makehuman_motion_frames",
    "mesh_volume_mm3",
]

ENV_VAR = "NSSJAX_MAKEHUMAN"
_FILES = ("base.obj", "rig.cmu_mb.json", "weights.cmu_mb.json", "basemesh_vertex_groups.json")
_DM_TO_MM = 100.0

# canonical joint -> (bone that carries it, where: a joint cube, "head"/"tail" of the bone)
_JOINT_SOURCES: dict[str, tuple[str, str]] = {
    "pelvis": ("Hips", "head"), "chest": ("Spine1", "head"), "neck": ("Neck", "head"),
    "head": ("Head", "centre"), "head_top": ("Head", "tail"),
    "l_shoulder": ("LeftArm", "head"), "l_elbow": ("LeftForeArm", "head"),
    "l_wrist": ("LeftHand", "head"), "l_hand_end": ("LeftHand", "joint-l-finger-3-1"),
    "r_shoulder": ("RightArm", "head"), "r_elbow": ("RightForeArm", "head"),
    "r_wrist": ("RightHand", "head"), "r_hand_end": ("RightHand", "joint-r-finger-3-1"),
    "l_hip": ("LeftUpLeg", "head"), "l_knee": ("LeftLeg", "head"),
    "l_ankle": ("LeftFoot", "head"), "l_toe": ("LeftFoot", "joint-l-toe-3-1"),
    "r_hip": ("RightUpLeg", "head"), "r_knee": ("RightLeg", "head"),
    "r_ankle": ("RightFoot", "head"), "r_toe": ("RightFoot", "joint-r-toe-3-1"),
}  # fmt: skip
"""Hand ends are the middle finger's knuckle cubes (the end of the palm), toes the middle toe's
base (the ball of the foot): fingers and toes are thinner than 20 mm and vanish from volumes at
the voxel sizes nssjax works at, so the extremities are those of what a volume holds."""

_BONE_PARTS: dict[str, str] = {
    "Head": "head", "Neck": "neck", "Neck1": "neck",
    "Hips": "torso", "LowerBack": "torso", "Spine": "torso", "Spine1": "torso",
    "LeftShoulder": "torso", "RightShoulder": "torso", "LHipJoint": "torso", "RHipJoint": "torso",
}  # fmt: skip
for _s, _S in (("l", "Left"), ("r", "Right")):
    _BONE_PARTS.update({
        f"{_S}Arm": f"{_s}_upper_arm", f"{_S}ForeArm": f"{_s}_forearm", f"{_S}Hand": f"{_s}_hand",
        f"{_S[0]}Thumb": f"{_s}_hand", f"{_S}FingerBase": f"{_s}_hand",
        f"{_S}HandFinger1": f"{_s}_hand", f"{_S}UpLeg": f"{_s}_thigh", f"{_S}Leg": f"{_s}_shin",
        f"{_S}Foot": f"{_s}_foot", f"{_S}ToeBase": f"{_s}_foot",
    })  # fmt: skip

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

# capsules of the ground truth: (part, from joint, to joint); the torso has three
_CAPSULE_SEGMENTS: tuple[tuple[str, str, str], ...] = (
    ("head", "head", "head_top"), ("neck", "neck", "head"), ("torso", "pelvis", "neck"),
    ("torso", "neck", "l_shoulder"), ("torso", "neck", "r_shoulder"),
) + tuple(
    (f"{s}_{part}", f"{s}_{a}", f"{s}_{b}")
    for s in ("l", "r")
    for part, a, b in (("upper_arm", "shoulder", "elbow"), ("forearm", "elbow", "wrist"),
                       ("hand", "wrist", "hand_end"), ("thigh", "hip", "knee"),
                       ("shin", "knee", "ankle"), ("foot", "ankle", "toe"))
)  # fmt: skip


def _frozen(a: np.ndarray) -> np.ndarray:
    return frozen(a)


@dataclass(frozen=True, eq=False)
class MakeHumanBody:
    """The rest MakeHuman body in the nssjax frame (mm). Arrays are read-only."""

    vertices: Float[np.ndarray, "V 3"]
    triangles: Int[np.ndarray, "F 3"]
    bone_names: tuple[str, ...]
    bone_parents: Int[np.ndarray, " B"]  # -1 for the root (Hips); parents precede children
    bone_heads: Float[np.ndarray, "B 3"]
    bone_tails: Float[np.ndarray, "B 3"]
    weights: Float[np.ndarray, "V B"]  # rows sum to 1
    part_labels: Int[np.ndarray, " V"]  # index into PARTS of the dominant bone's part
    joints: Float[np.ndarray, "21 3"]  # rest canonical joints
    joint_bones: Int[np.ndarray, " 21"]  # the bone each canonical joint is fixed in
    source: str = ""

    def __post_init__(self):
        V, B = self.vertices.shape[0], len(self.bone_names)
        if self.vertices.shape != (V, 3) or self.weights.shape != (V, B):
            raise InvalidInputError(
                f"vertices must be (V, 3) and weights (V, {B}), got {self.vertices.shape} and {self.weights.shape}"
            )
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise InvalidInputError(f"triangles must be (F, 3), got {self.triangles.shape}")
        if self.bone_parents.shape != (B,) or np.any(self.bone_parents >= np.arange(B)):
            raise InvalidInputError("bone_parents must list each bone's parent before the bone")
        for name in (
            "vertices",
            "triangles",
            "bone_parents",
            "bone_heads",
            "bone_tails",
            "weights",
            "part_labels",
            "joints",
            "joint_bones",
        ):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def n_bones(self) -> int:
        return len(self.bone_names)

    @property
    def stature_mm(self) -> float:
        """Height of the rest skin (its feet are on z = 0)."""
        return float(self.vertices[:, 2].max() - self.vertices[:, 2].min())

    def bone(self, name: str) -> int:
        return self.bone_names.index(name)

    def volume_mm3(self) -> float:
        """Volume enclosed by the rest skin (divergence theorem)."""
        return mesh_volume_mm3(self.vertices, self.triangles)


@dataclass(frozen=True, eq=False)
class MakeHumanPose:
    """A posed body: skinned vertices, the body's own canonical joints, the bone transforms."""

    vertices: Float[np.ndarray, "V 3"]
    joints: Float[np.ndarray, "21 3"]
    rotations: Float[np.ndarray, "B 3 3"]  # global bone rotations
    translations: Float[np.ndarray, "B 3"]  # x -> rotations[b] @ x + translations[b]


def default_makehuman_folder() -> Path:
    """``$NSSJAX_MAKEHUMAN``, else ``../shared/data/bodymodel/makehuman`` beside the project."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "bodymodel" / "makehuman"


def _read_obj(path: Path) -> tuple[np.ndarray, dict[str, list[list[int]]]]:
    verts: list[list[float]] = []
    faces: dict[str, list[list[int]]] = {}
    group = ""
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("g "):
                group = line.split(maxsplit=1)[1].strip() if len(line.split()) > 1 else ""
            elif line.startswith("f "):
                faces.setdefault(group, []).append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
    return np.asarray(verts, dtype=np.float64), faces


def _group_vertices(groups: dict, name: str) -> np.ndarray:
    if name not in groups:
        raise InvalidInputError(f"basemesh_vertex_groups.json has no group {name!r}")
    return np.concatenate([np.arange(a, b + 1) for a, b in groups[name]])


def load_makehuman(folder: str | os.PathLike | None = None, *, stature_mm: float | None = None) -> MakeHumanBody:
    """Read the MakeHuman hm08 skin and its CMU MotionBuilder rig.

    Args:
        folder: holds ``base.obj``, ``rig.cmu_mb.json``, ``weights.cmu_mb.json`` and
            ``basemesh_vertex_groups.json``; default :func:`default_makehuman_folder`.
        stature_mm: rescale the body uniformly to this height (default: its own, about 1.67 m).
    """
    root = Path(folder) if folder is not None else default_makehuman_folder()
    missing = [f for f in _FILES if not (root / f).is_file()]
    if missing:
        raise DataNotFoundError(
            f"MakeHuman body files {missing} not found in {root}; pass folder=..., or set "
            f"{ENV_VAR} to the folder holding the MPFB2 hm08 base mesh and its cmu_mb rig"
        )
    if stature_mm is not None and not (np.isfinite(stature_mm) and stature_mm > 0):
        raise InvalidInputError(f"stature_mm must be positive, got {stature_mm}")
    obj_v, faces = _read_obj(root / "base.obj")
    with open(root / "basemesh_vertex_groups.json", encoding="utf-8") as fh:
        groups = json.load(fh)
    with open(root / "rig.cmu_mb.json", encoding="utf-8") as fh:
        rig = json.load(fh)
    with open(root / "weights.cmu_mb.json", encoding="utf-8") as fh:
        weight_lists = json.load(fh)["weights"]

    if "body" not in faces:
        raise InvalidInputError(f"{root / 'base.obj'} has no group 'body' (the skin)")
    skin_idx = _group_vertices(groups, "body")
    tris = _skin_triangles(faces["body"], len(obj_v), skin_idx)
    world_v = _obj_to_world(obj_v)
    order = _bone_order(rig)
    parents = np.array([order.index(rig[b]["parent"]) if rig[b]["parent"] else -1 for b in order])
    heads = np.array([_rig_point(rig[b]["head"], world_v, groups) for b in order])
    tails = np.array([_rig_point(rig[b]["tail"], world_v, groups) for b in order])
    W = _skin_weights(weight_lists, order, len(obj_v), skin_idx)
    bone_part = np.array([PARTS.index(_BONE_PARTS[b]) for b in order])
    labels = bone_part[np.argmax(W, axis=1)]
    joints, joint_bones = _canonical_joints(order, heads, tails, world_v, groups)

    skin_v = world_v[skin_idx]
    # feet on the floor, pelvis above the origin
    shift = np.array([-joints[0, 0], -joints[0, 1], -skin_v[:, 2].min()])
    scale = 1.0 if stature_mm is None else float(stature_mm) / float(np.ptp(skin_v[:, 2]))

    def place(p):
        return (p + shift) * scale

    return MakeHumanBody(
        vertices=place(skin_v),
        triangles=tris,
        bone_names=tuple(order),
        bone_parents=parents,
        bone_heads=place(heads),
        bone_tails=place(tails),
        weights=W,
        part_labels=labels,
        joints=place(joints),
        joint_bones=joint_bones,
        source=str(root),
    )


def _skin_triangles(body_faces: list[list[int]], n_obj_vertices: int, skin_idx: np.ndarray) -> Int[np.ndarray, "F 3"]:
    """The skin's faces as triangles (quads split in two), indexing the skin's own vertices."""
    quads = np.asarray(body_faces)
    if quads.ndim != 2 or quads.shape[1] not in (3, 4):
        raise InvalidInputError("the 'body' group of base.obj must hold triangles or quads")
    remap = np.full(n_obj_vertices, -1)
    remap[skin_idx] = np.arange(len(skin_idx))
    quads = remap[quads]
    if np.any(quads < 0):
        raise InvalidInputError("faces of the 'body' group use vertices outside the group")
    return quads if quads.shape[1] == 3 else np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def _obj_to_world(p) -> np.ndarray:
    """OBJ: Y up, faces +Z, character's left +X, decimetres -> nssjax: (x, -z, y) in mm."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1) * _DM_TO_MM


def _rig_point(spec: dict, world_v: np.ndarray, groups: dict) -> np.ndarray:
    """A rig joint's position: the mean of a vertex group (``CUBE``) or of listed vertices (``MEAN``)."""
    if spec.get("strategy") == "CUBE":
        return world_v[_group_vertices(groups, spec["cube_name"])].mean(axis=0)
    if spec.get("strategy") == "MEAN":
        return world_v[np.asarray(spec["vertex_indices"])].mean(axis=0)
    raise InvalidInputError(f"rig.cmu_mb.json: unknown joint strategy {spec.get('strategy')!r}")


def _bone_order(rig: dict) -> list[str]:
    """The rig's bones in an order where parents precede children, each mapped to a body part."""
    order: list[str] = []
    pending = sorted(rig)
    while pending:
        ready = [b for b in pending if (rig[b]["parent"] or None) is None or rig[b]["parent"] in order]
        if not ready:
            raise InvalidInputError(f"rig.cmu_mb.json: bones {pending} have no root")
        order += ready
        pending = [b for b in pending if b not in ready]
    unmapped = [b for b in order if b not in _BONE_PARTS]
    if unmapped:
        raise InvalidInputError(f"rig.cmu_mb.json: bones {unmapped} have no body part")
    return order


def _skin_weights(
    weight_lists: dict, order: list[str], n_obj_vertices: int, skin_idx: np.ndarray
) -> Float[np.ndarray, "V B"]:
    """The skin vertices' bone weights, columns in ``order``, each row normalised to sum to 1."""
    W = np.zeros((n_obj_vertices, len(order)))
    for bi, b in enumerate(order):
        pairs = np.asarray(weight_lists.get(b, []), dtype=np.float64).reshape(-1, 2)
        np.add.at(W[:, bi], pairs[:, 0].astype(int), pairs[:, 1])
    W = W[skin_idx]
    total = W.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise InvalidInputError(f"weights.cmu_mb.json: {(total <= 0).sum()} skin vertices have no weight")
    return W / total


def _canonical_joints(
    order: list[str], heads: np.ndarray, tails: np.ndarray, world_v: np.ndarray, groups: dict
) -> tuple[Float[np.ndarray, "21 3"], Int[np.ndarray, " 21"]]:
    """The 21 canonical joints from their sources in ``_JOINT_SOURCES`` (a bone's head, tail or
    centre, or a vertex group's mean), and the bone each is fixed in."""
    joints = np.zeros((len(JOINTS), 3))
    joint_bones = np.zeros(len(JOINTS), dtype=np.int64)
    for j, name in enumerate(JOINTS):
        bone, where = _JOINT_SOURCES[name]
        bi = order.index(bone)
        joint_bones[j] = bi
        if where == "head":
            joints[j] = heads[bi]
        elif where == "tail":
            joints[j] = tails[bi]
        elif where == "centre":
            joints[j] = 0.5 * (heads[bi] + tails[bi])
        else:
            joints[j] = world_v[_group_vertices(groups, where)].mean(axis=0)
    return joints, joint_bones


def mesh_volume_mm3(vertices: Float[np.ndarray, "V 3"], triangles: Int[np.ndarray, "F 3"]) -> float:
    """Signed volume enclosed by a closed, outward-oriented triangle mesh (divergence theorem)."""
    a, b, c = (np.asarray(vertices, dtype=np.float64)[triangles[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def skin(
    body: MakeHumanBody, rotations: Float[np.ndarray, "B 3 3"], translations: Float[np.ndarray, "B 3"]
) -> Float[np.ndarray, "V 3"]:
    """Linear blend skinning: each vertex moved by its weight-blended bone transforms."""
    R = np.asarray(rotations, dtype=np.float64)
    t = np.asarray(translations, dtype=np.float64)
    if R.shape != (body.n_bones, 3, 3) or t.shape != (body.n_bones, 3):
        raise InvalidInputError(
            f"rotations must be ({body.n_bones}, 3, 3) and translations "
            f"({body.n_bones}, 3), got {R.shape} and {t.shape}"
        )
    M = body.weights @ np.concatenate([R.reshape(-1, 9), t], axis=1)  # (V, 12) blended affine maps
    v = body.vertices
    return np.einsum("vij,vj->vi", M[:, :9].reshape(-1, 3, 3), v) + M[:, 9:]


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else None


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray | None:
    """Orthonormal columns (e1 along ``primary``, e2 the part of ``secondary`` normal to it)."""
    e1 = _unit(primary)
    if e1 is None:
        return None
    e2 = _unit(secondary - np.dot(secondary, e1) * e1)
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
    return angle, _unit(n)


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
        return _unit(T[ix(b)] - T[ix(a)])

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


def _winding_along(tri: np.ndarray, grid: Grid, axis: int) -> np.ndarray:
    """Winding number of every voxel centre counted by signed crossings of rays along ``axis``."""
    perm = [(axis + 1) % 3, (axis + 2) % 3, axis]  # cyclic: keeps orientation
    P = tri[..., perm]
    org = np.asarray(grid.origin)[perm]
    vs = np.asarray(grid.voxel_size)[perm]
    nx, ny, nz = (grid.shape[i] for i in perm)
    q = (P[..., :2] - org[:2]) / vs[:2]  # (F, 3, 2) in column units
    lo = np.maximum(np.ceil(q.min(axis=1)).astype(np.int64), 0)
    hi = np.minimum(np.floor(q.max(axis=1)).astype(np.int64), [nx - 1, ny - 1])
    n = np.maximum(hi - lo + 1, 0)
    count = n[:, 0] * n[:, 1]
    f = np.repeat(np.arange(len(tri)), count)
    r = np.arange(f.size) - np.repeat(np.cumsum(count) - count, count)
    ci = lo[f, 0] + r // n[f, 1]
    cj = lo[f, 1] + r % n[f, 1]
    a, b, c = q[f, 0], q[f, 1], q[f, 2]
    pt = np.stack([ci, cj], axis=1).astype(np.float64)

    def cross(u, v):
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    area = cross(b - a, c - a)
    sgn = np.sign(area)
    w = [cross(b - pt, c - pt), cross(c - pt, a - pt), cross(a - pt, b - pt)]
    hit = area != 0
    for wi, (x, y) in zip(w, ((b, c), (c, a), (a, b)), strict=True):
        # a column on an edge belongs to exactly one of the two triangles sharing it (the
        # top-left rule on the edge's direction with the triangle turned counter-clockwise;
        # edge functions of a shared edge are exact negatives of each other)
        d = (y - x) * sgn[:, None]
        owned = (d[:, 1] < 0) | ((d[:, 1] == 0) & (d[:, 0] > 0))
        hit &= (wi * sgn > 0) | ((wi == 0) & owned)
    w0, w1, w2 = w
    f, ci, cj = f[hit], ci[hit], cj[hit]
    w0, w1, w2, area, sgn = w0[hit], w1[hit], w2[hit], area[hit], sgn[hit]
    z = (w0 * P[f, 0, 2] + w1 * P[f, 1, 2] + w2 * P[f, 2, 2]) / area
    k0 = np.clip(np.floor((z - org[2]) / vs[2]).astype(np.int64) + 1, 0, nz)
    # entering (outward normal against the ray) counts +1, leaving -1
    delta = np.bincount((ci * ny + cj) * (nz + 1) + k0, weights=-sgn, minlength=nx * ny * (nz + 1))
    wind = np.cumsum(delta.reshape(nx, ny, nz + 1), axis=2)[..., :nz]
    return np.moveaxis(wind, (0, 1, 2), perm)


def voxelize_mesh(
    vertices: Float[np.ndarray, "V 3"], triangles: Int[np.ndarray, "F 3"], grid: Grid
) -> Bool[np.ndarray, "X Y Z"]:
    """Voxel centres inside a closed, outward-oriented triangle mesh.

    Inside means a positive winding number along at least two of the three axis rays (a ray
    grazing an edge miscounts along one axis only); where the posed skin overlaps itself the
    winding number is 2, still inside.
    """
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    votes = sum((_winding_along(tri, grid, ax) > 0.5).astype(np.int8) for ax in range(3))
    return votes >= 2


def _vertex_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """A third of the area of the triangles around each vertex (the skin's area per vertex)."""
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    third = np.linalg.norm(np.cross(b - a, c - a), axis=1) / 6.0
    return np.bincount(triangles.ravel(), weights=np.repeat(third, 3), minlength=len(vertices))


def fit_capsules(
    body: MakeHumanBody, vertices: Float[np.ndarray, "V 3"], joints: Float[np.ndarray, "21 3"]
) -> Capsules:
    """One capsule per part along its link of canonical joints (three for the torso: the spine
    and the two clavicles), radius the mean distance of the part's skin to the segment.

    The mean is over skin area, not vertices: the face holds a third of the mesh's vertices.
    Torso skin counts for the nearest of its three segments.
    """
    ix = JOINTS.index
    a = np.array([joints[ix(s[1])] for s in _CAPSULE_SEGMENTS])
    b = np.array([joints[ix(s[2])] for s in _CAPSULE_SEGMENTS])
    lab = np.array([PARTS.index(s[0]) for s in _CAPSULE_SEGMENTS])
    area = _vertex_areas(vertices, body.triangles)
    radius = np.zeros(len(lab))
    for part in np.unique(lab):
        ks = np.flatnonzero(lab == part)
        mine = body.part_labels == part
        d = segment_distance(vertices[mine], a[ks], b[ks])
        near = np.argmin(d, axis=1)
        for m, k in enumerate(ks):
            sel = near == m
            radius[k] = np.average(d[sel, m], weights=area[mine][sel]) if sel.any() else d[:, m].min()
    return Capsules(a, b, np.maximum(radius, 1e-6), lab, PARTS)


def makehuman_frame(
    body: MakeHumanBody,
    joints: Float[np.ndarray, "21 3"],
    voxel_mm: float = 50.0,
    *,
    grid: Grid | None = None,
    root_scale: float | None = None,
    z_offset_mm: float = 0.0,
    artifacts: ArtifactModel | None = None,
    rng: np.random.Generator | None = None,
    connectivity: int = 26,
    largest_component: bool = True,
) -> SynthFrame:
    """Pose, skin and voxelize the body on target joints, with its ground truth.

    Labels are the part of the nearest skin vertex; joints are the body's own posed joints
    (moved up by ``z_offset_mm`` with the skin). With ``largest_component`` only the largest
    26-connected component is kept: fingers thinner than a voxel can leave a few voxels
    apart from the hand (1 to 3 at 20 to 50 mm), which would disconnect the neighbour graph.
    """
    posed = pose_makehuman(body, joints, root_scale=root_scale)
    lift = np.array([0.0, 0.0, float(z_offset_mm)])
    return _frame_from_pose(
        body,
        posed.vertices + lift,
        posed.joints + lift,
        voxel_mm,
        grid,
        artifacts,
        rng,
        connectivity,
        largest_component,
    )


def _frame_from_pose(body, verts, J, voxel_mm, grid, artifacts, rng, connectivity, largest) -> SynthFrame:
    if grid is None:
        grid = grid_for_bounds(np.stack([verts.min(axis=0), verts.max(axis=0)]), voxel_mm)
    occ = voxelize_mesh(verts, body.triangles, grid)
    if largest and occ.any():
        comp, n = ndimage.label(occ, structure=np.ones((3, 3, 3), dtype=bool))
        if n > 1:
            occ = comp == 1 + int(np.argmax(np.bincount(comp.ravel())[1:]))
    labels = np.full(grid.shape, -1, dtype=np.int8)
    idx = np.argwhere(occ)
    if len(idx):
        centres = np.asarray(grid.origin) + idx * np.asarray(grid.voxel_size)
        _, nearest = cKDTree(verts).query(centres)
        labels[tuple(idx.T)] = body.part_labels[nearest]
    volume = Volume(occ, np.asarray(grid.voxel_size), np.asarray(grid.origin))
    caps = fit_capsules(body, verts, J)
    limbs = separability(labels, J, volume, caps, connectivity=connectivity)
    if artifacts is not None:
        volume, labels = artifacts.apply(volume, labels, rng if rng is not None else np.random.default_rng(0))
    return SynthFrame(volume, labels, J, caps, all(limbs.values()), limbs, None)


def makehuman_motion_frames(
    body: MakeHumanBody,
    motion: JointMotion,
    voxel_mm: float = 50.0,
    *,
    frames: Sequence[int] | None = None,
    root_scale: float | None = None,
    artifacts: ArtifactModel | None = None,
    seed: int = 0,
    connectivity: int = 26,
    largest_component: bool = True,
) -> SynthSequence:
    """The MakeHuman body performing a joint motion, voxelized on one grid for all frames.

    The whole motion is lifted so that its lowest skin point is on the floor (z = 0).
    """
    if frames is not None:
        motion = motion.subset(frames)
    if motion.n_frames == 0:
        raise InvalidInputError("the motion has no frames")
    if root_scale is None:
        root_scale = _leg_length(body.joints) / float(np.mean([_leg_length(J) for J in motion.joints]))
    poses = [pose_makehuman(body, J, root_scale=root_scale) for J in motion.joints]
    lo = np.min([p.vertices.min(axis=0) for p in poses], axis=0)
    hi = np.max([p.vertices.max(axis=0) for p in poses], axis=0)
    lift = np.array([0.0, 0.0, -lo[2]])
    grid = grid_for_bounds(np.stack([lo + lift, hi + lift]), voxel_mm)
    rng = np.random.default_rng(seed)
    out = tuple(
        _frame_from_pose(
            body, p.vertices + lift, p.joints + lift, voxel_mm, grid, artifacts, rng, connectivity, largest_component
        )
        for p in poses
    )
    return SynthSequence(f"makehuman_{motion.name}", motion.fps, out, Proportions(height_mm=body.stature_mm))
