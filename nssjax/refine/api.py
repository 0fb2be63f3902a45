"""The refinement's entry points: checked inputs in, poses and a ``RefineReport`` out.

``refine_frame`` polishes one pose of a ``KinematicModel`` against one frame's voxels;
``fit_poses`` fits a model's poses into many frames' voxels at once. The refinement of the
sequence stage's results (``refine_posture`` for ``nssjax.run``'s ``Posture``, ``refine_motion``
for a ``Motion``, with the sequence-level shape stage) is ``nssjax.sequence.refinement``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from ..buckets import power_of_two
from ..errors import EmptyVolumeError, InvalidInputError
from ..kinematics.model import KinematicModel, joint_positions, locals_from_globals
from ..kinematics.posture import Posture
from ..kinematics.rotations import nearest_rotation
from ..types import frozen
from .config import RefineConfig, Sampling, solver_name
from .model import pose_from_increment
from .residuals import Frame
from .sdf import lattice_spacing, stack_sdfs
from .solve import fit_frame, fit_frames

_poses = jax.jit(jax.vmap(pose_from_increment, in_axes=(None, 0, 0, 0)))
"""Poses (root, global rotations, segments) of a batch of increments: one compiled call (eagerly,
the forward kinematics would dispatch op by op on every call)."""

__all__ = [
    "RefineReport",
    "RefinedPose",
    "fit_poses",
    "make_frames",
    "refine_frame",
]


@dataclass(frozen=True, eq=False)
class RefinedPose:
    """A pose of the model after refinement (mm; ``segments`` by forward kinematics)."""

    root_position: Float[np.ndarray, " 3"]
    global_rotations: Float[np.ndarray, "B 3 3"]
    local_rotations: Float[np.ndarray, "B 3 3"]
    segments: Float[np.ndarray, "B 2 3"]

    @property
    def joints(self) -> Float[np.ndarray, "J 3"]:
        return np.asarray(joint_positions(self.segments))


@dataclass(frozen=True, eq=False)
class RefineReport:
    """What the refinement did, per frame: solver iterations (the joint solve's for every frame;
    summed over the shape stage's rounds), cost ``0.5 |r|^2`` (mm^2) before (the sequence pass's
    pose and model) and after, convergence (of the last pose solve); wall time (s, compilation
    included on a first call) and per frame. ``shape``: the fitted shape (``refine.shape``; None
    without a shape stage) and ``shape_iterations`` its solver's iterations over all rounds.
    ``solver``: the solver's name (``config.solver_name``)."""

    solver: str
    iterations: np.ndarray
    cost_before: np.ndarray
    cost_after: np.ndarray
    converged: np.ndarray
    seconds: float
    refined: np.ndarray  # frames that had voxels to fit (the others kept their pose)
    shape: np.ndarray | None = None
    shape_iterations: int = 0

    @property
    def seconds_per_frame(self) -> float:
        return self.seconds / max(len(self.iterations), 1)

    def summary(self) -> str:
        shape = "" if self.shape is None else f", shape fitted in {self.shape_iterations} iterations"
        return (
            f"{self.solver}: {len(self.iterations)} frame(s), {float(np.mean(self.iterations)):.1f} iterations, "
            f"cost {float(np.sum(self.cost_before)):.3g} -> {float(np.sum(self.cost_after)):.3g} mm^2, "
            f"{self.seconds_per_frame:.3f} s/frame, {int(np.count_nonzero(self.converged))} converged{shape}"
        )


def _points(points, sampling: Sampling, what: str, *, allow_empty: bool = False):
    """(all points or None, fixed-size (n_points, 3) points, their mask); NaN or too few points
    are errors (or, with ``allow_empty``, an all-masked frame)."""
    P = np.asarray(points, dtype=np.float64) if points is not None else np.zeros((0, 3))
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidInputError(f"{what}: points must have shape (N, 3), got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InvalidInputError(f"{what}: points contain NaN or infinite coordinates; pass the volume's voxel centres")
    n, k = len(P), sampling.n_points
    if n < sampling.min_points:
        if allow_empty:
            return None, np.zeros((k, 3)), np.zeros(k)
        raise EmptyVolumeError(
            f"{what}: {n} voxel point(s), the refinement needs at least {sampling.min_points} (Sampling.min_points)"
        )
    if n > k:
        return P, P[np.sort(np.random.default_rng(sampling.seed).choice(n, k, replace=False))], np.ones(k)
    mask = np.zeros(k)
    mask[:n] = 1.0
    return P, np.concatenate([P, np.broadcast_to(P[0], (k - n, 3))]), mask


def make_frames(
    root0, local0, point_sets, sampling: Sampling, what: str, *, allow_empty: bool = False, grid_at_least=None
) -> Frame:
    """Batched ``Frame`` (leading axis T) of initial poses and point sets (each sampled by
    ``sampling``: ``RefineConfig.sampling``), with their fields (on a common grid of at least the
    shape ``grid_at_least``)."""
    PM = [_points(p, sampling, f"{what} frame {t}", allow_empty=allow_empty) for t, p in enumerate(point_sets)]
    full = [f for f, _, _ in PM]
    spacings = [lattice_spacing(f) if f is not None else 1.0 for f in full]
    grid, origin, spacing = stack_sdfs(full, spacings, at_least=grid_at_least)
    dt = _dtype()
    arrays = (root0, local0, [p for _, p, _ in PM], [m for _, _, m in PM], grid, origin, spacing)
    return Frame(*(jnp.asarray(np.asarray(a, dtype=np.float64), dtype=dt) for a in arrays))


def _check_pose(model: KinematicModel, root, G, what: str) -> tuple[np.ndarray, np.ndarray]:
    B = len(model.bodies)
    root, G = np.asarray(root, dtype=np.float64), np.asarray(G, dtype=np.float64)
    if root.shape[-1:] != (3,) or G.shape[-3:] != (B, 3, 3):
        raise InvalidInputError(f"{what}: the pose needs a root (3,) and global rotations ({B}, 3, 3)")
    if not (np.all(np.isfinite(root)) and np.all(np.isfinite(G))):
        raise InvalidInputError(f"{what}: the initial pose is not finite")
    return root, G


def _dtype():
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


def refine_frame(
    model: KinematicModel, pose, points: Float[np.ndarray, "N 3"], config: RefineConfig | None = None
) -> tuple[RefinedPose, RefineReport]:
    """Polish one pose of ``model`` against one frame's voxel points (mm).

    ``pose`` is a ``Posture`` (its pelvis and body frames) or a pair ``(root (3,), global
    rotations (B, 3, 3))``. Raises ``EmptyVolumeError`` for fewer than ``config.sampling.min_points``
    points and ``InvalidInputError`` for non-finite ones.
    """
    cfg = config or RefineConfig()
    if cfg.problem.smoothness_mm > 0:  # one frame: nothing to be smooth with
        cfg = dataclasses.replace(cfg, problem=dataclasses.replace(cfg.problem, smoothness_mm=0.0))
    root, G = (pose.pelvis, pose.global_rotations) if isinstance(pose, Posture) else pose
    root, G = _check_pose(model, root, G, "refine_frame")
    L0 = np.asarray(locals_from_globals(G, model.parents))
    frame = jax.tree.map(lambda a: a[0], make_frames(root[None], L0[None], [points], cfg.sampling, "refine_frame"))
    t = time.perf_counter()
    y, steps, ok, c0, c1 = jax.block_until_ready(fit_frame(model, frame, cfg))
    seconds = time.perf_counter() - t
    r, Gr, seg = (np.asarray(a, dtype=np.float64) for a in pose_from_increment(model, frame.root0, frame.local0, y))
    out = RefinedPose(r, Gr, np.asarray(locals_from_globals(Gr, model.parents)), seg)
    rep = RefineReport(
        solver_name(cfg.solver), np.array([int(steps)]), np.array([float(c0)]), np.array([float(c1)]),
        np.array([bool(ok)]), seconds, np.array([True]),
    )  # fmt: skip
    return out, rep


def fit_poses(
    model: KinematicModel,
    root0: Float[np.ndarray, "T 3"],
    local0: Float[np.ndarray, "T B 3 3"],
    point_sets: Sequence,
    config: RefineConfig | None = None,
    *,
    grid_at_least=None,
    prepared: Frame | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Poses of ``model`` fitted into frames' voxels, each frame on its own from ``(root0, local0)``:
    (root (T, 3), global rotations (T, B, 3, 3), iterations (T,), converged (T,)).

    The frames are padded to a power of two (copies of the first, dropped after), so that a
    sequence pass fitting a varying number of frames compiles a few times, not once per count;
    ``grid_at_least`` (``sdf.grid_shape``) gives calls on different frames one field shape.
    Every point set needs ``config.sampling.min_points`` points (else ``EmptyVolumeError``).

    ``prepared``: these point sets' ``make_frames`` (leading axis T; its poses are ignored), for
    callers that fit the same frames from several starts: the fields are built once, not per
    call (building one takes a tenth to a third of a fit's time: 0.05-0.15 s of 0.5 s).
    """
    cfg = config or RefineConfig()
    T = len(point_sets)
    if T == 0:
        B = len(model.parents)
        return np.zeros((0, 3)), np.zeros((0, B, 3, 3)), np.zeros(0, dtype=int), np.zeros(0, dtype=bool)
    n = power_of_two(T)
    pad = [0] * (n - T)
    root0 = np.asarray(root0, dtype=np.float64)
    local0 = np.asarray(local0, dtype=np.float64)
    root0, local0 = np.concatenate([root0, root0[pad]]), np.concatenate([local0, local0[pad]])
    if prepared is None:
        pts = list(point_sets) + [point_sets[0]] * len(pad)
        frames = make_frames(root0, local0, pts, cfg.sampling, "fit", grid_at_least=grid_at_least)
    else:
        if prepared.points.shape[0] != T:
            raise InvalidInputError(f"fit_poses: prepared frames for {prepared.points.shape[0]} frames, {T} point sets")
        idx = np.concatenate([np.arange(T), np.asarray(pad, dtype=int)])
        dt = prepared.points.dtype
        frames = jax.tree.map(lambda a: a[idx], prepared)._replace(
            root0=jnp.asarray(root0, dtype=dt), local0=jnp.asarray(local0, dtype=dt)
        )
    Y, steps, ok, _, _ = jax.block_until_ready(fit_frames(model, frames, cfg, None))
    root, G, _ = _poses(model, frames.root0, frames.local0, Y)
    G = nearest_rotation(np.asarray(G, dtype=np.float64)[:T])  # float32 solves leave ~1e-4 off orthogonal
    return (
        np.asarray(root, dtype=np.float64)[:T], G,
        np.asarray(steps, dtype=int)[:T], np.asarray(ok, dtype=bool)[:T],
    )  # fmt: skip


def _ro(a) -> np.ndarray:
    return frozen(a, np.float64)
