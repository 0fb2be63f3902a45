"""The differentiable articulated surface of a ``KinematicModel``, in JAX.

Vocabulary and shapes: a *pose* is a root position (3,) mm and global body frames (B, 3, 3);
the refinement moves it by an *increment* ``y`` (3 + 3B,): ``y[:3]`` the root's shift in units
of ``ROOT_SCALE_MM`` and ``y[3:]`` one rotation vector per body (radians) applied in the
body's own frame after its local rotation (``L[b] <- L[b] @ exp(w_b)``), so that ``y = 0`` is
the initial pose and the joint angles stay the parametrization.

Bodies are capsules of radius ``radii[b]`` around their axis segment, except the head: a
sphere of radius ``radii[1]`` around the distal end of its axis (the head centre). The signed
distance of a point to body ``b`` is its distance to the axis segment (the head: centre) minus
the radius; to the model, the soft minimum over bodies ``-tau log sum_b exp(-d_b / tau)``
(at most ``tau log B`` below the hard minimum, smooth everywhere).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..kinematics.model import KinematicModel, forward_kinematics, globals_from_locals

__all__ = [
    "HEAD",
    "ROOT_SCALE_MM",
    "axis_samples",
    "body_distances",
    "body_distances_reference",
    "exp_so3",
    "model_distance",
    "pose_from_increment",
    "soft_min",
]

HEAD = 1
"""Index of the head body (a sphere around its distal end) in ``BODIES``."""

ROOT_SCALE_MM = 100.0
"""The root's shift is ``ROOT_SCALE_MM * y[:3]``: one unit of ``y`` is 100 mm, so a root shift
and a rotation of about 0.1 rad move the surface by similar amounts (a well-scaled problem)."""

_EPS_MM = 1e-3  # smooths |v| at v = 0 (a point on a body's axis): sqrt(|v|^2 + eps^2)


def exp_so3(w: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """Rotation matrices of rotation vectors (Rodrigues), smooth and exact to first order at 0."""
    w = jnp.asarray(w)
    t2 = jnp.sum(w * w, axis=-1)[..., None, None]
    small = t2 < 1e-8
    t2s = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2s)
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / t2s)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    o = jnp.zeros_like(x)
    K = jnp.stack([jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1), jnp.stack([-y, x, o], -1)], -2)
    eye = jnp.eye(3, dtype=w.dtype)
    return eye + a * K + b * (K @ K)


def pose_from_increment(
    model: KinematicModel,
    root0: Float[Array, " 3"],
    local0: Float[Array, "B 3 3"],
    y: Float[Array, " P"],
) -> tuple[Float[Array, " 3"], Float[Array, "B 3 3"], Float[Array, "B 2 3"]]:
    """Root, global frames and body axes of the initial pose moved by the increment ``y``."""
    B = local0.shape[0]
    root = root0 + ROOT_SCALE_MM * y[:3]
    L = local0 @ exp_so3(y[3:].reshape(B, 3))
    G = globals_from_locals(L, model.parents)
    return root, G, forward_kinematics(model, root, G)


def _safe_norm(v: Float[Array, "... 3"]) -> Float[Array, "..."]:
    return jnp.sqrt(jnp.sum(v * v, axis=-1) + _EPS_MM**2)


def body_distances(
    segments: Float[Array, "B 2 3"], radii: Float[Array, " B"], points: Float[Array, "N 3"]
) -> Float[Array, "N B"]:
    """Signed distance (mm) of each point to each body's surface (negative inside)."""
    a, b = segments[:, 0], segments[:, 1]  # (B, 3)
    ab = b - a
    rel = points[:, None, :] - a[None]  # (N, B, 3)
    t = jnp.clip(jnp.sum(rel * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    t = t.at[:, HEAD].set(1.0)  # the head: its sphere's centre is the distal end
    closest = a[None] + t[..., None] * ab[None]
    return _safe_norm(points[:, None, :] - closest) - radii[None]


def body_distances_reference(segments: np.ndarray, radii: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``body_distances`` in plain NumPy, one body at a time (the test reference)."""
    segments, radii, points = (np.asarray(x, dtype=np.float64) for x in (segments, radii, points))
    out = np.empty((len(points), len(radii)))
    for k, ((a, b), r) in enumerate(zip(segments, radii, strict=True)):
        if k == HEAD:
            out[:, k] = np.linalg.norm(points - b, axis=1) - r
            continue
        d = b - a
        t = np.clip((points - a) @ d / max(d @ d, 1e-12), 0.0, 1.0)
        out[:, k] = np.linalg.norm(points - (a + t[:, None] * d), axis=1) - r
    return out


def soft_min(d: Float[Array, "... K"], tau: float, axis: int = -1) -> Float[Array, "..."]:
    """``-tau log sum exp(-d / tau)`` along ``axis``: a smooth minimum, at most ``tau log K`` below it."""
    return -tau * jax.nn.logsumexp(-d / tau, axis=axis)


def model_distance(
    segments: Float[Array, "B 2 3"], radii: Float[Array, " B"], points: Float[Array, "N 3"], tau: float
) -> Float[Array, " N"]:
    """Smooth signed distance (mm) of each point to the model's surface (soft minimum over bodies)."""
    return soft_min(body_distances(segments, radii, points), tau)


def axis_samples(segments: Float[Array, "B 2 3"], per_body: int) -> Float[Array, "S 3"]:
    """Points along each body's axis (the head: its centre, repeated), ``S = B * per_body``.

    The refinement asks each of them to lie in the volume (near a voxel), so a limb cannot slide
    into the torso, where the data term alone would not miss it."""
    f = (jnp.arange(per_body, dtype=segments.dtype) + 0.5) / per_body
    a, b = segments[:, 0], segments[:, 1]
    s = a[:, None] + f[None, :, None] * (b - a)[:, None]  # (B, K, 3)
    s = s.at[HEAD].set(jnp.broadcast_to(b[HEAD], s[HEAD].shape))
    return s.reshape(-1, 3)
