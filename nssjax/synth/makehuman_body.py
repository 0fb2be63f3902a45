"""The MakeHuman body at rest: the hm08 skin and its CMU rig read from MPFB2's files, linear
blend skinning (``skin``) and the enclosed volume. The vocabulary and shapes are in
``nssjax.synth.makehuman``."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Float, Int

from ..errors import DataNotFoundError, InvalidInputError
from ..types import frozen
from .skeleton import JOINTS, PARTS

__all__ = [
    "MakeHumanBody",
    "MakeHumanPose",
    "load_makehuman",
    "default_makehuman_folder",
    "skin",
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
