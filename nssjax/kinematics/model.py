"""The kinematic model of a sequence (Chu et al., step 7) and its forward kinematics, in JAX.

A model has the posture's bodies (``BODIES``: torso, head, two two-link arms, two two-link
legs) with fixed lengths and radii. Each body's frame has Z along its axis from its proximal to
its distal joint; ``offsets[b]`` places body ``b``'s proximal joint in its parent's frame,
relative to the parent's proximal joint (arm roots and leg roots on the torso, whose proximal
joint is the pelvis; the head on the chest, ``(0, 0, L_torso)``; a lower limb on its bend,
``(0, 0, L_upper)``). A pose is a root position (the pelvis) and one global rotation per body.

The model is a JAX pytree (lengths, radii and offsets are leaves), so forward kinematics runs
under ``jit``/``vmap``/``grad`` (the refinement differentiates through it).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..errors import InvalidInputError
from ..types import frozen
from .body import BODIES, BODY_PARENTS, HEAD, TORSO, lower, upper

__all__ = [
    "JOINT_BONES",
    "JOINT_NAMES",
    "WRIST_FRACTION",
    "KinematicModel",
    "body_axes",
    "bvh_names",
    "forward_kinematics",
    "globals_from_locals",
    "globals_of",
    "joint_positions",
    "locals_from_globals",
    "locals_of",
    "rest_rotations",
]

WRIST_FRACTION = 0.575
"""Where the wrist is along the lower arm (elbow to hand end): forearm / (forearm + hand) of
Drillis and Contini's segment table (0.146 and 0.108 of stature). The curve of an arm runs to
the end of the hand and nothing in the volume marks the wrist, so it is the one joint placed
by proportion rather than measured."""

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "chest", "head",
    "arm1_root", "arm1_bend", "arm1_wrist", "arm1_tip", "arm2_root", "arm2_bend", "arm2_wrist", "arm2_tip",
    "leg1_root", "leg1_bend", "leg1_tip", "leg2_root", "leg2_bend", "leg2_tip",
)  # fmt: skip
"""Joints a pose gives: the keys of ``Posture.joints`` without the head limb's root/tip, plus
the wrists (``WRIST_FRACTION``)."""

JOINT_BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "chest"), ("chest", "head"),
    ("chest", "arm1_root"), ("arm1_root", "arm1_bend"), ("arm1_bend", "arm1_wrist"), ("arm1_wrist", "arm1_tip"),
    ("chest", "arm2_root"), ("arm2_root", "arm2_bend"), ("arm2_bend", "arm2_wrist"), ("arm2_wrist", "arm2_tip"),
    ("pelvis", "leg1_root"), ("leg1_root", "leg1_bend"), ("leg1_bend", "leg1_tip"),
    ("pelvis", "leg2_root"), ("leg2_root", "leg2_bend"), ("leg2_bend", "leg2_tip"),
)  # fmt: skip
"""The bones drawn between ``JOINT_NAMES`` joints (the shoulders hang from the chest, the hips
from the pelvis)."""

# (body, fraction along it) of each joint in JOINT_NAMES: 0 = proximal, 1 = distal
_JOINT_AT: tuple[tuple[int, float], ...] = (
    (TORSO, 0.0), (TORSO, 1.0), (HEAD, 1.0),
    (upper(0), 0.0), (upper(0), 1.0), (lower(0), WRIST_FRACTION), (lower(0), 1.0),
    (upper(1), 0.0), (upper(1), 1.0), (lower(1), WRIST_FRACTION), (lower(1), 1.0),
    (upper(2), 0.0), (upper(2), 1.0), (lower(2), 1.0), (upper(3), 0.0), (upper(3), 1.0), (lower(3), 1.0),
)  # fmt: skip


@jax.tree_util.register_pytree_node_class
@dataclass(frozen=True, eq=False)
class KinematicModel:
    """A body model with fixed lengths (mm), radii (mm) and joint offsets (mm, parent frame).

    Which side of the body arm1 is on is the motion's (``Motion.arm1_side``), not the model's: the
    model is what the fits and forward kinematics trace, and a label would be a part of their key.
    """

    lengths: Float[np.ndarray, " B"]
    radii: Float[np.ndarray, " B"]
    offsets: Float[np.ndarray, "B 3"]
    bodies: tuple[str, ...] = BODIES
    parents: tuple[int, ...] = BODY_PARENTS

    def __post_init__(self) -> None:
        if isinstance(self.lengths, jax.core.Tracer):  # rebuilt inside a transformation
            return
        B = len(self.bodies)
        for name, shape in (("lengths", (B,)), ("radii", (B,)), ("offsets", (B, 3))):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise InvalidInputError(f"KinematicModel.{name} must be finite with shape {shape}, got {a.shape}")
            object.__setattr__(self, name, frozen(a, np.float64))
        if np.any(self.lengths <= 0) or np.any(self.radii <= 0):
            raise InvalidInputError("KinematicModel lengths and radii must be positive")

    def tree_flatten(self):
        return (self.lengths, self.radii, self.offsets), (self.bodies, self.parents)

    @classmethod
    def tree_unflatten(cls, aux, children):
        obj = object.__new__(cls)
        for name, value in zip(("lengths", "radii", "offsets"), children, strict=True):
            object.__setattr__(obj, name, value)
        for name, value in zip(("bodies", "parents"), aux, strict=True):
            object.__setattr__(obj, name, value)
        return obj

    def body(self, name: str) -> int:
        return self.bodies.index(name)

    def length(self, name: str) -> float:
        return float(self.lengths[self.body(name)])


def globals_from_locals(
    local_rotations: Float[Array, "... B 3 3"], parents: tuple[int, ...] = BODY_PARENTS
) -> Float[Array, "... B 3 3"]:
    """Global body frames from rotations relative to the parent (``G[b] = G[parent] @ L[b]``)."""
    L = jnp.asarray(local_rotations)
    G: list = [None] * len(parents)
    for b, p in enumerate(parents):  # parents come before children (static tree, unrolled at trace time)
        G[b] = L[..., b, :, :] if p < 0 else G[p] @ L[..., b, :, :]
    return jnp.stack(G, axis=-3)


def locals_from_globals(
    global_rotations: Float[Array, "... B 3 3"], parents: tuple[int, ...] = BODY_PARENTS
) -> Float[Array, "... B 3 3"]:
    """Rotations relative to the parent (``R_parent^T R``; the root keeps its global one)."""
    G = jnp.asarray(global_rotations)
    out = [
        G[..., b, :, :] if p < 0 else jnp.swapaxes(G[..., p, :, :], -1, -2) @ G[..., b, :, :]
        for b, p in enumerate(parents)
    ]
    return jnp.stack(out, axis=-3)


def forward_kinematics(
    model: KinematicModel,
    root_positions: Float[Array, "... 3"],
    global_rotations: Float[Array, "... B 3 3"],
) -> Float[Array, "... B 2 3"]:
    """Each body's axis (proximal, distal joint; mm) for a pose: pure JAX, batched over ``...``."""
    G = jnp.asarray(global_rotations)
    dtype = G.dtype
    root = jnp.asarray(root_positions, dtype=dtype)
    off = jnp.asarray(model.offsets, dtype=dtype)
    lengths = jnp.asarray(model.lengths, dtype=dtype)
    prox: list = [None] * len(model.parents)
    seg = []
    for b, p in enumerate(model.parents):
        prox[b] = root if p < 0 else prox[p] + G[..., p, :, :] @ off[b]
        seg.append(jnp.stack([prox[b], prox[b] + G[..., b, :, 2] * lengths[b]], axis=-2))
    return jnp.stack(seg, axis=-3)


_forward_kinematics = jax.jit(forward_kinematics)
_globals = jax.jit(globals_from_locals, static_argnums=1)
_locals = jax.jit(locals_from_globals, static_argnums=1)


def body_axes(model: KinematicModel, root_positions, global_rotations) -> np.ndarray:
    """:func:`forward_kinematics` compiled (once per shape, the one compiled copy every stage
    shares), as a NumPy array for host-side code."""
    return np.asarray(_forward_kinematics(model, root_positions, global_rotations))


def globals_of(local_rotations, parents: tuple[int, ...] = BODY_PARENTS) -> np.ndarray:
    """:func:`globals_from_locals` compiled, as a NumPy array."""
    return np.asarray(_globals(local_rotations, tuple(parents)))


def locals_of(global_rotations, parents: tuple[int, ...] = BODY_PARENTS) -> np.ndarray:
    """:func:`locals_from_globals` compiled, as a NumPy array."""
    return np.asarray(_locals(global_rotations, tuple(parents)))


def joint_positions(segments: Float[Array, "... B 2 3"]) -> Float[Array, "... J 3"]:
    """The ``JOINT_NAMES`` joints of a pose from its body axes (``forward_kinematics``)."""
    S = jnp.asarray(segments) if isinstance(segments, jax.Array) else np.asarray(segments)
    xp = jnp if isinstance(S, jax.Array) else np
    return xp.stack([S[..., b, 0, :] + f * (S[..., b, 1, :] - S[..., b, 0, :]) for b, f in _JOINT_AT], axis=-2)


def rest_rotations(model: KinematicModel | None = None) -> Float[np.ndarray, "B 3 3"]:
    """Rest frames for a BVH rest pose: torso and head upright, arms and legs hanging down."""
    down = np.diag([1.0, -1.0, -1.0])  # 180 degrees about X: Z points down
    bodies = BODIES if model is None else model.bodies
    return np.stack([np.eye(3) if b in ("torso", "head") else down for b in bodies])


def bvh_names(arm1_side: str | None) -> tuple[str, ...]:
    """BVH joint names: ``Hips, Head, LeftArm, LeftForeArm, ...`` when the side of arm1 is known
    (``"left"`` or ``"right"``), else (None) ``Hips, Head, Arm1, ForeArm1, ...``."""
    if arm1_side not in (None, "left", "right"):
        raise InvalidInputError(f"arm1_side must be 'left', 'right' or None, got {arm1_side!r}")
    if arm1_side is None:
        s1, s2 = "1", "2"
        pre1 = pre2 = ""
    else:
        s1 = s2 = ""
        pre1, pre2 = ("Left", "Right") if arm1_side == "left" else ("Right", "Left")
    return (
        "Hips", "Head",
        f"{pre1}Arm{s1}", f"{pre1}ForeArm{s1}", f"{pre2}Arm{s2}", f"{pre2}ForeArm{s2}",
        f"{pre1}UpLeg{s1}", f"{pre1}Leg{s1}", f"{pre2}UpLeg{s2}", f"{pre2}Leg{s2}",
    )  # fmt: skip
