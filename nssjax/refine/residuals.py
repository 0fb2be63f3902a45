"""Residuals of the refinement (mm), for one frame and for a sequence.

Per frame, with ``y`` the pose increment (``refine.model``):

* data: per voxel ``h softplus(d / h) / sqrt(n)`` with ``d`` the smooth signed distance to the
  model surface (a solid volume's voxels are *inside* the model: only being outside costs);
  (under a Cauchy loss of scale ``robust_mm``: far voxels, a foot the model has no body for,
  stop pulling);
* coverage: per axis sample ``sqrt(w / S) h softplus(c / h)`` with ``c`` the soft-minimum
  distance to the voxels beyond the points' spacing ``margin`` (the model may not leave the
  volume);
* prior: ``prior_mm * y`` (closeness to the model-free pose).

For a sequence the frames' residuals are stacked with ``smoothness_mm`` times the second
difference of the increments over frames.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..kinematics.model import KinematicModel
from .config import RefineConfig
from .model import axis_samples, model_distance, pose_from_increment, soft_min

__all__ = ["Frame", "frame_residuals", "sequence_residuals"]

_FAR_MM = 1e6


def _hinge(d, h):
    return h * jax.nn.softplus(d / h)


Frame = tuple
"""One frame's data, a pytree: (root0 (3,), local0 (B, 3, 3), points (N, 3), mask (N,), margin ()),
``margin`` the spacing of the (subsampled) points: an axis sample that near a voxel is in the volume."""


def frame_residuals(
    y: Float[Array, " P"], model: KinematicModel, frame: Frame, cfg: RefineConfig
) -> Float[Array, " R"]:
    """All residuals of one frame (``R = N + S + P``)."""
    root0, local0, points, mask, margin = frame
    _, _, seg = pose_from_increment(model, root0, local0, y)
    radii = jnp.asarray(model.radii, dtype=y.dtype)
    n = jnp.maximum(jnp.sum(mask), 1.0)
    d = model_distance(seg, radii, points, cfg.tau_mm)
    r = _hinge(d, cfg.hinge_mm)
    if cfg.robust_mm > 0:
        c = cfg.robust_mm
        r = c * jnp.sqrt(jnp.log1p((r / c) ** 2) + 1e-12)
    r_data = jnp.where(mask > 0, r, 0.0) / jnp.sqrt(n)
    parts = [r_data]
    if cfg.coverage_weight > 0:
        s = axis_samples(seg, cfg.samples_per_body)
        dist = jnp.sqrt(jnp.sum((s[:, None, :] - points[None]) ** 2, -1) + 1e-6)
        dist = jnp.where(mask[None] > 0, dist, _FAR_MM)
        c = soft_min(dist, cfg.tau_mm)
        w = jnp.sqrt(cfg.coverage_weight / s.shape[0])
        parts.append(jnp.where(jnp.sum(mask) > 0, w * _hinge(c - margin, cfg.hinge_mm), 0.0))
    parts.append(cfg.prior_mm * y)
    return jnp.concatenate(parts)


def sequence_residuals(
    Y: Float[Array, "T P"], model: KinematicModel, frames: Frame, cfg: RefineConfig
) -> Float[Array, " R"]:
    """Every frame's residuals and the smoothness of the increments over frames."""
    r = jax.vmap(frame_residuals, in_axes=(0, None, 0, None))(Y, model, frames, cfg).ravel()
    if cfg.smoothness_mm > 0 and Y.shape[0] >= 3:
        acc = Y[2:] - 2.0 * Y[1:-1] + Y[:-2]
        r = jnp.concatenate([r, cfg.smoothness_mm * acc.ravel()])
    return r
