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

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, Float

from ..kinematics.body import HEAD
from ..kinematics.model import KinematicModel, forward_kinematics, globals_from_locals

__all__ = [
    "HEAD",
    "ROOT_SCALE_MM",
    "body_distances",
    "body_distances_reference",
    "exp_so3",
    "model_distance",
    "model_distance_plain",
    "pose_from_increment",
    "soft_min",
    "cap_samples",
    "free_ends",
    "surface_samples",
]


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


def _safe_norm(v: Float[Array, "... 3"]) -> Float[Array, "..."]:  # noqa: UP037 (a jaxtyping shape)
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


def soft_min(d: Float[Array, "... K"], tau: float, axis: int = -1) -> Float[Array, "..."]:  # noqa: UP037
    """``-tau log sum exp(-d / tau)`` along ``axis``: a smooth minimum, at most ``tau log K`` below it."""
    return -tau * jax.nn.logsumexp(-d / tau, axis=axis)


def model_distance_plain(
    segments: Float[Array, "B 2 3"], radii: Float[Array, " B"], points: Float[Array, "N 3"], tau: float
) -> Float[Array, " N"]:
    """``model_distance`` differentiated the way JAX does by itself (the reference its tests use)."""
    return soft_min(body_distances(segments, radii, points), tau)


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def model_distance(
    segments: Float[Array, "B 2 3"], radii: Float[Array, " B"], points: Float[Array, "N 3"], tau: float
) -> Float[Array, " N"]:
    """Smooth signed distance (mm) of each point to the model's surface (soft minimum over bodies).

    Its derivative is linearized through each point's gradient (one reverse pass per point, once
    per linearization), not pushed forward per parameter: a solver's Jacobian over the pose's
    3 + 3B parameters then costs a contraction per parameter instead of a pass through the
    N x B distances (experiments/results/fill_cpu.md: 4.3-4.5 -> 0.6 ms on 384 voxels; a filled frame
    1.24 -> 0.50 s)."""
    return model_distance_plain(segments, radii, points, tau)


def _point_distance(tau, segments, radii, point):
    return model_distance_plain(segments, radii, point[None], tau)[0]


@functools.partial(model_distance.defjvp, symbolic_zeros=True)
def _model_distance_jvp(tau, primals, tangents):
    segments, radii, points = primals
    d_seg, d_radii, d_points = tangents
    grad = jax.value_and_grad(functools.partial(_point_distance, tau), argnums=(0, 1, 2))
    d, (g_seg, g_radii, g_points) = jax.vmap(grad, in_axes=(None, None, 0))(segments, radii, points)
    dot = jnp.zeros_like(d)
    if not isinstance(d_seg, SymbolicZero):
        dot = dot + jnp.einsum("nbij,bij->n", g_seg, d_seg)
    if not isinstance(d_radii, SymbolicZero):
        dot = dot + g_radii @ d_radii
    if not isinstance(d_points, SymbolicZero):
        dot = dot + jnp.sum(g_points * d_points, axis=-1)
    return d, dot


def surface_samples(
    segments: Float[Array, "B 2 3"],
    frames: Float[Array, "B 3 3"],
    radii: Float[Array, " B"],
    per_body: int,
    around: int,
) -> Float[Array, "S 3"]:
    """Points on the model: per body ``per_body`` stations along the axis, each the axis point and
    ``around`` points on the circumference (the body frame's X/Y plane); the head: its centre and
    ``per_body * around`` points spread over its sphere. ``S = B * per_body * (around + 1)``.

    The refinement asks each of them to lie inside the volume, so that a limb can neither leave
    the voxels nor hide inside the torso's voxels while its own are left uncovered."""
    dt = segments.dtype
    f = (jnp.arange(per_body, dtype=dt) + 0.5) / per_body
    th = 2.0 * jnp.pi * jnp.arange(around, dtype=dt) / around
    a, b = segments[:, 0], segments[:, 1]
    axis = a[:, None] + f[None, :, None] * (b - a)[:, None]  # (B, K, 3)
    ring = jnp.cos(th)[:, None, None] * frames[None, :, :, 0] + jnp.sin(th)[:, None, None] * frames[None, :, :, 1]
    ring = jnp.swapaxes(ring, 0, 1) * radii[:, None, None]  # (B, M, 3)
    surf = axis[:, :, None] + ring[:, None]  # (B, K, M, 3)
    pts = jnp.concatenate([axis[:, :, None], surf], axis=2)  # (B, K, M + 1, 3)
    # the head: a Fibonacci sphere around its centre (in its frame), with the centre first
    n = per_body * around
    k = jnp.arange(n, dtype=dt) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = jnp.pi * (1.0 + jnp.sqrt(5.0)) * k
    rr = jnp.sqrt(jnp.maximum(1.0 - z * z, 0.0))
    dirs = jnp.stack([rr * jnp.cos(phi), rr * jnp.sin(phi), z], -1) @ frames[HEAD].T
    head = jnp.concatenate([b[HEAD][None], b[HEAD] + radii[HEAD] * dirs])  # (n + 1, 3)
    head = jnp.concatenate([head, jnp.broadcast_to(b[HEAD], (per_body * (around + 1) - n - 1, 3))])
    pts = pts.at[HEAD].set(head.reshape(per_body, around + 1, 3))
    return pts.reshape(-1, 3)


def free_ends(parents: tuple[int, ...]) -> tuple[int, ...]:
    """The capsule bodies whose distal end no other body continues (the lower arms and legs of
    ``BODIES``: the hands' and feet's ends of the model), in body order; the head is a sphere."""
    return tuple(b for b in range(len(parents)) if b != HEAD and b not in parents)


def cap_samples(
    segments: Float[Array, "B 2 3"],
    frames: Float[Array, "B 3 3"],
    radii: Float[Array, " B"],
    caps: tuple[tuple[int, int], ...],
    around: int,
) -> Float[Array, "C 3"]:
    """Points on the hemispherical caps ``caps`` (pairs (body, end), end 0 proximal, 1 distal):
    per cap its pole (the axis's end point moved by the radius along the axis, outwards) and
    ``around`` points on the ring halfway down the cap (45 degrees from the pole). ``C =
    len(caps) * (around + 1)``; no caps, an empty (0, 3) array."""
    dt = segments.dtype
    if not caps:
        return jnp.zeros((0, 3), dtype=dt)
    b = jnp.asarray([c[0] for c in caps])
    e = jnp.asarray([c[1] for c in caps])
    sgn = jnp.where(e == 1, 1.0, -1.0).astype(dt)[:, None]  # outwards along the axis
    end = segments[b, e]  # (C, 3)
    F = frames[b]  # (C, 3, 3)
    r = radii[b][:, None]
    th = 2.0 * jnp.pi * jnp.arange(around, dtype=dt) / around
    c45 = jnp.sqrt(jnp.asarray(0.5, dtype=dt))
    side = jnp.cos(th)[None, :, None] * F[:, None, :, 0] + jnp.sin(th)[None, :, None] * F[:, None, :, 1]
    ring = c45 * (sgn[:, None] * F[:, None, :, 2] + side)  # (C, M, 3), unit vectors
    dirs = jnp.concatenate([sgn[:, None] * F[:, None, :, 2], ring], axis=1)  # (C, M + 1, 3)
    return (end[:, None] + r[:, None] * dirs).reshape(-1, 3)
