"""The model-based refinement of the sequence pass's results (Chu et al.'s model-free pose polished by
``nssjax.refine``'s fits): ``refine_posture`` for ``nssjax.run``'s single-frame ``Posture`` (on a model
built from that posture alone, ``normalize.normalized_model``); ``refine_motion`` for every frame of a
``Motion`` (each frame on its own, batched, or all jointly with the smoothness term when
``smoothness_mm > 0``), alternating with the sequence-level shape stage (``FitProblem.shape_rounds``,
``refine.shape``): the motion it returns is posed on the refined model.

Here, not in ``nssjax.refine``, because they build on the sequence stage's model and motion: the
refinement itself (``refine_frame``, ``fit_poses``, the solvers) stays below the sequence stage.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from ..errors import EmptyVolumeError, InvalidInputError
from ..frozenmap import FrozenMap
from ..kinematics.model import KinematicModel, locals_from_globals
from ..kinematics.posture import Posture
from ..refine.api import RefineReport, _poses, _ro, make_frames, refine_frame
from ..refine.config import RefineConfig, solver_name
from ..refine.shape import N_SHAPE, apply_shape
from ..refine.solve import fit_frames, fit_sequence, fit_shape
from .motion import Fill
from .normalize import normalized_model

__all__ = ["refine_motion", "refine_motion_with_report", "refine_posture"]


def refine_posture(
    posture: Posture, points: Float[np.ndarray, "N 3"], config: RefineConfig | None = None
) -> tuple[Posture, RefineReport]:
    """``nssjax.run``'s posture refined on a model built from it alone (``normalized_model``):
    the returned posture has the refined joints, segments, frames and the model's radii."""
    model, _ = normalized_model([posture])
    pose, rep = refine_frame(model, posture, points, config)
    S = pose.segments
    ends = {
        "head": (S[1, 0], S[1, 1], S[1, 1]),
        "arm1": (S[2, 0], S[2, 1], S[3, 1]), "arm2": (S[4, 0], S[4, 1], S[5, 1]),
        "leg1": (S[6, 0], S[6, 1], S[7, 1]), "leg2": (S[8, 0], S[8, 1], S[9, 1]),
    }  # fmt: skip
    limbs = tuple(
        dataclasses.replace(lp, root=_ro(ends[lp.label][0]), bend=_ro(ends[lp.label][1]), tip=_ro(ends[lp.label][2]))
        for lp in posture.limbs
    )
    new = dataclasses.replace(
        posture,
        segments=_ro(S), global_rotations=_ro(pose.global_rotations), local_rotations=_ro(pose.local_rotations),
        radii=_ro(model.radii), limbs=limbs, pelvis=_ro(S[0, 0]), chest=_ro(S[0, 1]), head_centre=_ro(S[1, 1]),
    )  # fmt: skip
    return new, rep


def refine_motion_with_report(motion, config: RefineConfig | None = None, *, points: Sequence | None = None):
    """``refine_motion`` and its ``RefineReport``."""
    cfg = config or RefineConfig()
    T = motion.n_frames
    if points is None:
        if motion.results is None:
            raise InvalidInputError(
                "refine_motion needs each frame's voxels: run_sequence(..., keep_results=True) or pass points="
            )
        points = [r.volume.points() for r in motion.results]
    points = list(points)
    if len(points) != T:
        raise InvalidInputError(f"refine_motion: {len(points)} point sets for {T} frames")
    sampling = cfg.sampling
    has = np.array([p is not None and len(p) >= sampling.min_points for p in points])
    if not has.any():
        raise EmptyVolumeError(f"refine_motion: no frame has {sampling.min_points} or more voxel points to fit")
    frames = make_frames(
        motion.root_positions, motion.local_rotations, points, sampling, "refine_motion", allow_empty=True
    )
    model = motion.model
    t = time.perf_counter()
    joint = cfg.problem.smoothness_mm > 0 and T >= 3

    def poses(m, Y0):
        Y, steps, ok, c0, c1 = jax.block_until_ready((fit_sequence if joint else fit_frames)(m, frames, cfg, Y0))
        if joint:
            steps, ok = np.full(T, int(steps)), np.full(T, bool(ok))
        return Y, np.asarray(steps, dtype=int).reshape(T), ok, c0, c1

    Y, steps, ok, c0, c1 = poses(model, None)
    s, shape_steps = None, 0
    if cfg.problem.shape_rounds > 0:
        s = jnp.zeros(N_SHAPE, dtype=frames.points.dtype)
        base = model
        for _ in range(cfg.problem.shape_rounds):
            s, k, _ = fit_shape(base, frames, Y, cfg, s)
            shape_steps += int(k)
            model = _concrete(base, s)
            Y, more, ok, _, c1 = poses(model, Y)
            steps = steps + more
    seconds = time.perf_counter() - t
    pose = _poses(model, frames.root0, frames.local0, Y)
    root, G, seg = (np.asarray(a, dtype=np.float64) for a in pose)
    fill = tuple(
        Fill.FITTED if (h and f in (Fill.INTERPOLATED, Fill.HELD)) else f for f, h in zip(motion.fill, has, strict=True)
    )
    timings = dict(motion.timings)
    timings["refine"] = seconds
    warnings = list(motion.warnings)
    if not has.all():
        warnings.append(
            f"refinement: {int(np.count_nonzero(~has))} frame(s) had fewer than {sampling.min_points} voxel points "
            "and kept their pose"
        )
    out = dataclasses.replace(
        motion,
        root_positions=_ro(root), global_rotations=_ro(G), local_rotations=_ro(locals_from_globals(G, model.parents)),
        segments=_ro(seg), fill=fill, warnings=tuple(warnings), timings=FrozenMap(timings), model=model,
    )  # fmt: skip
    rep = RefineReport(
        solver_name(cfg.solver), steps, np.asarray(c0, dtype=np.float64), np.asarray(c1, dtype=np.float64),
        np.asarray(ok, dtype=bool).reshape(T), seconds, has, None if s is None else np.asarray(s, dtype=np.float64),
        shape_steps,
    )  # fmt: skip
    return out, rep


def refine_motion(motion, config: RefineConfig | None = None, *, points: Sequence | None = None):
    """A ``Motion`` with every frame's pose polished against its voxels (``Motion.timings['refine']``
    the seconds; frames that were filled and then fitted become ``Fill.FITTED``)."""
    return refine_motion_with_report(motion, config, points=points)[0]


def _concrete(model: KinematicModel, s) -> KinematicModel:
    """``apply_shape`` with NumPy leaves (a model the rest of nssjax can use)."""
    m = apply_shape(model, jnp.asarray(s))
    return dataclasses.replace(
        model, lengths=np.asarray(m.lengths), radii=np.asarray(m.radii), offsets=np.asarray(m.offsets)
    )
