"""Settings of the whole pipeline, validated once on construction."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import jax.numpy as jnp

from .errors import InvalidInputError
from .kinematics.settings import PostureConfig
from .skeleton.nss import NSSConfig

__all__ = ["Config", "NSSConfig", "PostureConfig"]


@dataclass(frozen=True)
class Config:
    """Settings for :func:`nssjax.run`.

    Args:
        connectivity: voxel neighbourhood, 6, 18 or 26 (the paper's epsilon ball of
            sqrt(3) x voxel admits exactly the 26 neighbours).
        epsilon_mm: an epsilon-ball radius in mm instead of grid connectivity.
        components: ``"largest"`` keeps the largest connected component of the volume (and
            warns about the rest); ``"raise"`` raises DisconnectedVolumeError.
        landmarks: None (exact all-pairs Isomap), a number of landmarks, or ``"auto"``.
        n_components: dimension of the intrinsic space (3).
        min_voxels: volumes with fewer occupied voxels are refused.
        dtype: ``"float32"`` (default) or ``"float64"`` (needs JAX's x64 mode).
        nss: settings of the nonlinear spherical shells stage.
        posture: settings of the posture stage (labelling the curve, splitting its limbs).
        retry_topology: when the curve is not a human's and so gives no posture (more than
            five limbs: ghost limbs of the visual hull, a forked hand; or five limbs at more than
            two branching nodes: the head's apart from the arms'), NSS is redone with
            ``nss.max_limbs = 5`` and ``nss.max_branching = 2`` (the smallest side branches
            pruned, each at most ``nss.max_pruned_fraction`` of the voxels; the branching nodes
            joined by the shortest trunk merged) and the posture retried; the result keeps that
            curve, with a warning, only where a posture comes of it.
        ghost_threshold: ``nssjax.run(..., cameras=rig)`` removes, least exclusive first, limbs
            whose exclusivity (the share of their projection, in their best camera, that no other
            part of the hull covers; ``skeleton.ghosts``) is below this: ghosts of the visual
            hull. Chosen by leave-one-clip-out (``experiments/eval_ghosts.py``).
        frame_batching: how ``run_sequence`` runs the geodesics of its frames (the JAX stage that
            dominates a frame): ``"loop"`` one frame at a time; ``"vmap"`` the frames of one size
            bucket stacked under ``jax.vmap``, ``frame_batch_size`` at a time; ``"map"`` a bucket's
            frames in one call of ``lax.map`` with ``batch_size=frame_batch_size``; ``"auto"``
            (default) ``"vmap"`` on a GPU or TPU backend and ``"loop"`` on the CPU, where the loop
            measured faster (``experiments/results/batching_cpu.md``). The other stages run per
            frame; the Results are the loop's (``nssjax.frames_batched``).
        frame_batch_size: frames a batched call holds at most (``"vmap"``, ``"map"``).
    """

    connectivity: int = 26
    epsilon_mm: float | None = None
    components: Literal["largest", "raise"] = "largest"
    landmarks: int | Literal["auto"] | None = "auto"
    n_components: int = 3
    min_voxels: int = 50
    dtype: str = "float32"
    nss: NSSConfig = field(default_factory=NSSConfig)
    posture: PostureConfig = field(default_factory=PostureConfig)
    retry_topology: bool = True
    ghost_threshold: float = 0.3
    frame_batching: Literal["auto", "loop", "vmap", "map"] = "auto"
    frame_batch_size: int = 8

    def __post_init__(self):
        if self.epsilon_mm is None and self.connectivity not in (6, 18, 26):
            raise InvalidInputError(f"connectivity must be 6, 18 or 26, got {self.connectivity}")
        if self.epsilon_mm is not None and not (self.epsilon_mm > 0):
            raise InvalidInputError(f"epsilon_mm must be positive, got {self.epsilon_mm}")
        if self.components not in ("largest", "raise"):
            raise InvalidInputError(f"components must be 'largest' or 'raise', got {self.components!r}")
        if self.n_components != 3:
            raise InvalidInputError(
                f"n_components must be 3: NSS shells live in a 3-D intrinsic space, got {self.n_components}"
            )
        if int(self.min_voxels) < 4:
            raise InvalidInputError(f"min_voxels must be at least 4, got {self.min_voxels}")
        if self.dtype not in ("float32", "float64"):
            raise InvalidInputError(f"dtype must be 'float32' or 'float64', got {self.dtype!r}")
        if not isinstance(self.nss, NSSConfig):
            raise InvalidInputError(f"nss must be an NSSConfig, got {type(self.nss).__name__}")
        if not isinstance(self.posture, PostureConfig):
            raise InvalidInputError(f"posture must be a PostureConfig, got {type(self.posture).__name__}")
        g = self.ghost_threshold
        if isinstance(g, bool) or not isinstance(g, int | float) or not 0.0 <= g <= 1.0:
            raise InvalidInputError(f"ghost_threshold must be a number in [0, 1], got {g!r}")
        if not isinstance(self.retry_topology, bool):
            raise InvalidInputError(f"retry_topology must be True or False, got {self.retry_topology!r}")
        if not isinstance(self.frame_batching, str) or self.frame_batching not in ("auto", "loop", "vmap", "map"):
            raise InvalidInputError(
                f"frame_batching must be 'auto', 'loop', 'vmap' or 'map', got {self.frame_batching!r}"
            )
        b = self.frame_batch_size
        if isinstance(b, bool) or not isinstance(b, int) or b < 1:
            raise InvalidInputError(f"frame_batch_size must be a positive integer, got {b!r}")

    @property
    def jax_dtype(self):
        return jnp.dtype(self.dtype)
