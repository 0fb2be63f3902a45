"""Residuals of the refinement (mm), for one frame and for a sequence.

Per frame, with ``y`` the pose increment (``refine.model``):

* data (voxels outside the model): per voxel ``h softplus((d - e) / h) / sqrt(n)`` with ``d``
  the smooth signed distance to the model surface and ``e`` the slack (``slack_voxels`` voxels:
  where the true surface lies within a boundary voxel is unknown, so neither term charges it);
  a solid volume's voxels are *inside* the model: only being outside costs; under a Cauchy
  loss of scale ``robust_mm`` (far voxels, a foot the model has no body for, stop pulling);
* volume (model outside the voxels): per model sample (``surface_samples``)
  ``sqrt(w / S) h softplus((v - e) / h)`` with ``v`` the volume's signed distance field there
  (``refine.sdf``): the model may not leave the volume, so a limb cannot shrink into the torso
  while its own voxels stay uncovered; with ``caps``, the capsules' caps too (``cap_samples``);
* prior: ``prior_mm * y`` (closeness to the model-free pose), ``trunk_prior_mm`` for the root's
  shift and the torso's rotation: one round capsule is a poor model of a flat torso, and fitted
  freely it turns the torso (and with it the shoulders and the head) away from the model-free
  pose, which measures it well.

For a sequence the frames' residuals are stacked with ``smoothness_mm`` times the second
difference of the increments over frames. The shape stage (``refine.shape``) stacks every
frame's residuals, its poses fixed, with ``shape_prior_mm * sqrt(T) * s`` (closeness to the
sequence pass's model, weighed against the frames' summed cost whatever their number).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..kinematics.body import TORSO
from ..kinematics.model import KinematicModel
from .config import FitProblem
from .model import HEAD, cap_samples, free_ends, model_distance, pose_from_increment, surface_samples
from .sdf import sample_sdf
from .shape import apply_shape

__all__ = ["WEIGHTS", "Frame", "config_weights", "frame_residuals", "sequence_residuals", "shape_residuals"]


def _hinge(d, h):
    return h * jax.nn.softplus(d / h)


def _caps(parents: tuple[int, ...], which: str) -> tuple[tuple[int, int], ...]:
    """(body, end) of the capsule caps the volume term samples (``FitProblem.caps``)."""
    if which == "free":
        return tuple((b, 1) for b in free_ends(parents))
    if which == "all":
        return tuple((b, e) for b in range(len(parents)) if b != HEAD for e in (0, 1))
    return ()


class Frame(NamedTuple):
    """One frame's data (a pytree; batched frames have a leading axis on every leaf)."""

    root0: Float[Array, " 3"]  # the initial root position (mm)
    local0: Float[Array, "B 3 3"]  # the initial local rotations
    points: Float[Array, "N 3"]  # voxel points (mm), subsampled or padded
    mask: Float[Array, " N"]  # 1 for a point, 0 for padding
    sdf: Float[Array, "X Y Z"]  # the volume's signed distance field (mm; ``refine.sdf``)
    sdf_origin: Float[Array, " 3"]  # world position (mm) of the field's voxel (0, 0, 0)
    sdf_spacing: Float[Array, ""]  # the field's voxel size (mm)


WEIGHTS = ("robust_mm", "prior_mm", "trunk_prior_mm")
"""The ``FitProblem`` settings ``frame_residuals`` can take as traced values (``weights``) instead of
from ``problem``."""


def config_weights(problem: FitProblem) -> tuple[float, ...]:
    """``problem``'s ``WEIGHTS``, in that order."""
    return tuple(float(getattr(problem, n)) for n in WEIGHTS)


def _cauchy(r, c):
    return c * jnp.sqrt(jnp.log1p((r / c) ** 2) + 1e-12)


def frame_residuals(
    y: Float[Array, " P"], model: KinematicModel, frame: Frame, problem: FitProblem, weights=None
) -> Float[Array, " R"]:
    """All residuals of one frame (``R = N + S + P``, ``S`` the model samples when ``volume_weight > 0``).

    ``weights``: the ``WEIGHTS`` as an array (traced), used instead of ``problem``'s: one compiled fit
    serves settings that differ only in them (the proportional model's plain least-squares pass
    and its robust pass, ``sequence.fit``); None reads them from ``problem`` (constants)."""
    _, G, seg = pose_from_increment(model, frame.root0, frame.local0, y)
    radii = jnp.asarray(model.radii, dtype=y.dtype)
    mask = frame.mask
    n = jnp.maximum(jnp.sum(mask), 1.0)
    slack = problem.slack_voxels * frame.sdf_spacing  # where, within a voxel, the surface is is unknown
    d = model_distance(seg, radii, frame.points, problem.tau_mm)
    r = _hinge(d - slack, problem.hinge_mm)
    if weights is None:
        robust, prior, trunk_prior = config_weights(problem)
        if robust > 0:
            r = _cauchy(r, robust)
    else:
        robust, prior, trunk_prior = weights[0], weights[1], weights[2]
        r = jnp.where(robust > 0, _cauchy(r, jnp.where(robust > 0, robust, 1.0)), r)
    r_data = jnp.where(mask > 0, r, 0.0) / jnp.sqrt(n)
    parts = [r_data]
    if problem.volume_weight > 0:
        s = surface_samples(seg, G, radii, problem.samples_per_body, problem.samples_around)
        caps = _caps(model.parents, problem.caps)
        if caps:
            s = jnp.concatenate([s, cap_samples(seg, G, radii, caps, problem.samples_around)])
        v = sample_sdf((frame.sdf, frame.sdf_origin, frame.sdf_spacing), s)
        w = jnp.sqrt(problem.volume_weight / s.shape[0])
        parts.append(jnp.where(jnp.sum(mask) > 0, w * _hinge(v - slack, problem.hinge_mm), 0.0))
    trunk = jnp.arange(y.shape[0]) < 3 + 3 * (TORSO + 1)  # the root's shift and the torso's rotation vector
    parts.append(jnp.where(trunk, trunk_prior, prior) * y)
    return jnp.concatenate(parts)


def sequence_residuals(
    Y: Float[Array, "T P"], model: KinematicModel, frames: Frame, problem: FitProblem
) -> Float[Array, " R"]:
    """Every frame's residuals and the smoothness of the increments over frames."""
    r = jax.vmap(frame_residuals, in_axes=(0, None, 0, None))(Y, model, frames, problem).ravel()
    if problem.smoothness_mm > 0 and Y.shape[0] >= 3:
        acc = Y[2:] - 2.0 * Y[1:-1] + Y[:-2]
        r = jnp.concatenate([r, problem.smoothness_mm * acc.ravel()])
    return r


def shape_residuals(
    s: Float[Array, " 18"], model: KinematicModel, frames: Frame, Y: Float[Array, "T P"], problem: FitProblem
) -> Float[Array, " R"]:
    """Every frame's residuals (poses ``Y`` fixed) on the model moved by the shape ``s``, and its prior."""
    shaped = apply_shape(model, s)
    r = jax.vmap(frame_residuals, in_axes=(0, None, 0, None))(Y, shaped, frames, problem).ravel()
    T = Y.shape[0]
    return jnp.concatenate([r, problem.shape_prior_mm * jnp.sqrt(float(T)) * s])
