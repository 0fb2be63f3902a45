"""Settings of the whole pipeline, validated once on construction."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import jax.numpy as jnp

from .constraints import Boolean, InstanceOf, Integer, OneOf, Real, validate
from .errors import InvalidInputError
from .kinematics.settings import PostureConfig
from .refine.config import RefineConfig
from .sequence.settings import SequenceConfig
from .skeleton.nss import NSSConfig

__all__ = ["Config", "NSSConfig", "PostureConfig", "RefineConfig", "SequenceConfig"]


@dataclass(frozen=True)
class Config:
    """Settings for :func:`nssjax.run` and :func:`nssjax.run_sequence`: one tree of every stage's settings.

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
        retry_topology: when the curve gives no posture (ghost limbs, a forked hand: more than five
            limbs or more than two branching nodes), NSS is redone with ``nss.max_limbs = 5`` and
            ``nss.max_branching = 2`` and the posture retried; kept, with a warning, if one comes of it.
        ghost_threshold: with ``cameras=`` limbs whose exclusivity (``skeleton.ghosts``) is below
            this are removed as ghosts of the visual hull, least exclusive first (leave-one-clip-out).
        retry_ghosts: with ``cameras=``, a curve that still has more than five limbs and no posture
            after the ghost test keeps its five most exclusive limbs (the others' voxels removed,
            whatever their exclusivity) and NSS is redone; kept, with a warning, if a posture comes of it.
        frame_batching: how ``run_sequence`` runs its frames' geodesics: ``"loop"``, ``"vmap"`` or
            ``"map"`` (``nssjax.frames_batched``); ``"auto"`` (default): ``"vmap"`` on a GPU or TPU,
            ``"loop"`` on the CPU, where it measured faster (experiments/results/batching_cpu.md).
        frame_batch_size: frames a batched call holds at most (``"vmap"``, ``"map"``).
        sequence: settings of the sequence pass (``run_sequence``, ``sequence_pass``).
        refine: the model-based refinement (``nssjax.refine.RefineConfig``): of each frame's
            posture in ``nssjax.run``, of the whole motion in ``run_sequence`` (its frames are not
            refined one by one); None: no refinement.

    The long entries in full: experiments/results/design_notes.md, section "Config".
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
    retry_ghosts: bool = True
    frame_batching: Literal["auto", "loop", "vmap", "map"] = "auto"
    frame_batch_size: int = 8
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    refine: RefineConfig | None = None

    _constraints = {
        "epsilon_mm": Real(0.0, lo_open=True, none=True),
        "components": OneOf("largest", "raise"),
        "min_voxels": Integer(4, whole_floats=True),
        "dtype": OneOf("float32", "float64"),
        "nss": InstanceOf(NSSConfig),
        "posture": InstanceOf(PostureConfig),
        "ghost_threshold": Real(0.0, 1.0),
        "retry_ghosts": Boolean(),
        "retry_topology": Boolean(),
        "frame_batching": OneOf("auto", "loop", "vmap", "map"),
        "frame_batch_size": Integer(1),
        "sequence": InstanceOf(SequenceConfig, "an nssjax.SequenceConfig"),
        "refine": InstanceOf(RefineConfig, "an nssjax.refine.RefineConfig", none=True),
    }

    def __post_init__(self):
        # the grid's neighbourhoods; only without an epsilon ball (its own radius then)
        if self.epsilon_mm is None and self.connectivity not in (6, 18, 26):
            raise InvalidInputError(f"connectivity must be 6, 18 or 26, got {self.connectivity}")
        if self.n_components != 3:
            raise InvalidInputError(
                f"n_components must be 3: NSS shells live in a 3-D intrinsic space, got {self.n_components}"
            )
        validate(self)

    @property
    def jax_dtype(self):
        return jnp.dtype(self.dtype)
