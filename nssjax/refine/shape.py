"""The sequence-level shape of the refinement: one set of lengths, radii and limb-root offsets
for every frame, with the two sides tied.

The sequence pass measures the model (``sequence.normalize``) from noisy skeleton curves; its
lengths are off by several percent (a limb never bent is split at a human proportion), and
with the model fixed no pose puts the joints on the truth. A *shape* ``s`` (``N_SHAPE``,) moves
the model: ``s[:6]`` log-scales of the lengths and ``s[6:12]`` of the radii of the groups
``SHAPE_GROUPS`` (torso, head, upper arms, lower arms, thighs, shins: left and right share
one), ``s[12:15]`` the shoulders' offset shift and ``s[15:18]`` the hips' (mm /
``ROOT_SCALE_MM``, torso frame; arm1/leg1's mirrored in the torso's Y, as the model's are).
The head sits on the chest and a lower limb on its bend, so their offsets follow the lengths.
``s = 0`` is the sequence pass's model.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..kinematics.body import ARMS, BODIES, HEAD, LEGS, LOWER, TORSO, UPPER
from ..kinematics.model import KinematicModel
from .model import ROOT_SCALE_MM

__all__ = ["N_SHAPE", "SHAPE_GROUPS", "apply_shape"]

_GROUP_NAMES = ("torso", "head", "arm_upper", "arm_lower", "leg_upper", "leg_lower")

SHAPE_GROUPS = np.array([_GROUP_NAMES.index(b if "_" not in b else f"{b[:3]}_{b.split('_')[1]}") for b in BODIES])
"""Group of each body of ``BODIES``: torso, head, upper arm, lower arm, thigh, shin (the sides share one)."""

N_SHAPE = 18
"""Length of a shape vector: 6 length and 6 radius log-scales, 3 + 3 offset shifts."""

_MIRROR = np.array([1.0, -1.0, 1.0])  # arm1/leg1's root is on the torso's -Y side (sequence.normalize)


def apply_shape(model: KinematicModel, s: Float[Array, " 18"]) -> KinematicModel:
    """``model`` with the shape ``s`` applied (a pytree with traced leaves under ``jit``)."""
    dt = s.dtype
    g = jnp.asarray(SHAPE_GROUPS)
    lengths = jnp.asarray(model.lengths, dtype=dt) * jnp.exp(s[:6][g])
    radii = jnp.asarray(model.radii, dtype=dt) * jnp.exp(s[6:12][g])
    d_arm, d_leg = ROOT_SCALE_MM * s[12:15], ROOT_SCALE_MM * s[15:18]
    m = jnp.asarray(_MIRROR, dtype=dt)
    off = jnp.asarray(model.offsets, dtype=dt)
    z = jnp.zeros(2, dtype=dt)
    off = off.at[HEAD].set(jnp.concatenate([z, lengths[TORSO : TORSO + 1]]))  # the head on the chest
    (a1, a2), (l1, l2) = (tuple(UPPER[i] for i in side) for side in (ARMS, LEGS))
    off = off.at[a1].add(m * d_arm).at[a2].add(d_arm).at[l1].add(m * d_leg).at[l2].add(d_leg)
    for b in LOWER:  # a lower limb on its bend (its parent, the upper segment, one index before)
        off = off.at[b].set(jnp.concatenate([z, lengths[b - 1 : b]]))
    aux = (model.bodies, model.parents)
    return KinematicModel.tree_unflatten(aux, (lengths, radii, off))
