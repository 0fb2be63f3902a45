"""Solvers of the refinement: ``optimistix.least_squares`` (LM, Gauss-Newton, dogleg) and
jaxopt's bounded L-BFGS-B, for one frame, a batch of frames (``vmap``) or a whole sequence at
once (with the smoothness term). Everything here is pure JAX under one ``jit`` per setting and
shape; the solution is differentiable with respect to the data by implicit differentiation
(``optimistix.ImplicitAdjoint``; jaxopt's ``implicit_diff``).
"""

from __future__ import annotations

import dataclasses
import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int

from ..kinematics.model import KinematicModel
from .config import LBFGSB, FitProblem, RefineConfig, Solver
from .residuals import WEIGHTS, Frame, config_weights, frame_residuals, sequence_residuals, shape_residuals
from .shape import N_SHAPE

__all__ = ["fit_frame", "fit_frames", "fit_sequence", "fit_shape", "n_params", "solve_frame"]


def n_params(n_bodies: int) -> int:
    return 3 + 3 * n_bodies


@functools.cache
def _jaxopt():
    # jaxopt announces its deprecation on import; it is the bounded solver optimistix lacks, so
    # the warning is expected here and only here (not silenced for anyone else).
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"jaxopt(\.|$)")
        warnings.filterwarnings("ignore", message=r".*jaxopt.*", category=DeprecationWarning)
        import jaxopt
    return jaxopt


def _jit_per_setting(fn):
    """``jit`` with the settings static, compiled once per setting and shape (the model carries no
    side label, ``Motion.arm1_side``: sequences whose sides are known and those whose sides are not
    share a compilation)."""
    jitted = jax.jit(fn, static_argnames=("cfg",))

    @functools.wraps(fn)
    def call(model: KinematicModel, *args, **kwargs):
        return jitted(model, *args, **kwargs)

    call.jitted = jitted  # for ``lower`` / compilation counts
    return call


def _jit_traced_weights(fn):
    """``_jit_per_setting`` with the ``residuals.WEIGHTS`` of ``cfg.problem`` passed as a traced array:
    settings that differ only in those weights share one compilation (the ``cfg`` in the jit key has
    them at their defaults). ``.jitted(..., weights=None)`` is the program with the weights as constants."""
    jitted = jax.jit(fn, static_argnames=("cfg",))
    canonical = dict(zip(WEIGHTS, config_weights(FitProblem()), strict=True))

    @functools.wraps(fn)
    def call(model: KinematicModel, frames, cfg: RefineConfig, *args, **kwargs):
        w = jnp.asarray(config_weights(cfg.problem), dtype=frames.points.dtype)
        key = dataclasses.replace(cfg, problem=dataclasses.replace(cfg.problem, **canonical))
        return jitted(model, frames, key, *args, weights=w, **kwargs)

    call.jitted = jitted
    return call


def _bounds(y0: Array, problem: FitProblem) -> tuple[Array, Array]:
    """The box of ``LBFGSB`` around the model-free pose, for increments ``(..., 3 + 3B)``."""
    B = (y0.shape[-1] - 3) // 3
    one = jnp.concatenate(
        [jnp.full(3, problem.max_shift_mm / 100.0), jnp.full(3 * B, np.deg2rad(problem.max_rotation_deg))]
    ).astype(y0.dtype)
    hi = jnp.broadcast_to(one, y0.shape)
    return -hi, hi


def _minimize(fn, y0, args, solver: Solver, max_steps: int, bounds):
    """(solution, steps, converged) of ``min 0.5 |fn(y, args)|^2`` from ``y0`` with ``solver`` (an
    optimistix least-squares solver, or ``LBFGSB`` boxed by ``bounds``, which the others ignore),
    ``max_steps`` iterations at most."""
    if isinstance(solver, LBFGSB):
        jaxopt = _jaxopt()
        lbfgsb = jaxopt.LBFGSB(
            fun=lambda y, a: 0.5 * jnp.sum(fn(y, a) ** 2), maxiter=max_steps, tol=solver.tol, implicit_diff=True
        )
        res = lbfgsb.run(y0, bounds, a=args)
        return res.params, res.state.iter_num, res.state.error <= solver.tol
    sol = optx.least_squares(
        fn, solver, y0, args=args, max_steps=max_steps, throw=False, adjoint=optx.ImplicitAdjoint()
    )
    return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful


def _frame_fn(y, args, weights=None):
    model, frame, problem = args
    return frame_residuals(y, model, frame, problem, weights)


def _cost(r):
    return 0.5 * jnp.sum(r**2)


def solve_frame(model: KinematicModel, frame: Frame, cfg: RefineConfig) -> Float[Array, " P"]:
    """The refined increment of one frame: pure and differentiable in ``frame`` (no checks)."""
    dtype = frame.points.dtype
    y0 = jnp.zeros(n_params(len(model.parents)), dtype=dtype)
    fn = lambda y, a: _frame_fn(y, (a[0], a[1], cfg.problem))  # noqa: E731
    y, _, _ = _minimize(fn, y0, (model, frame), cfg.solver, cfg.max_steps, _bounds(y0, cfg.problem))
    return y


def _fit_one(model, frame, cfg, y0, weights=None):
    fn = lambda y, a: _frame_fn(y, (a[0], a[1], cfg.problem), a[2])  # noqa: E731
    args = (model, frame, weights)
    y, steps, ok = _minimize(fn, y0, args, cfg.solver, cfg.max_steps, _bounds(y0, cfg.problem))
    return y, steps, ok, _cost(fn(y0, args)), _cost(fn(y, args))


def _zeros(model: KinematicModel, frames: Frame, batched: bool) -> Array:
    P = n_params(len(model.parents))
    shape = (frames.points.shape[0], P) if batched else (P,)
    return jnp.zeros(shape, dtype=frames.points.dtype)


@_jit_traced_weights
def fit_frame(
    model: KinematicModel, frame: Frame, cfg: RefineConfig, y0: Float[Array, " P"] | None = None, *, weights=None
) -> tuple[Float[Array, " P"], Int[Array, ""], Bool[Array, ""], Float[Array, ""], Float[Array, ""]]:
    """One frame: (increment, steps, converged, cost at ``y0``, cost after); ``y0`` (default 0,
    the model-free pose) is where the solve starts. The weights ``residuals.WEIGHTS`` are traced
    (``_jit_traced_weights``): settings differing only in them share a compilation."""
    return _fit_one(model, frame, cfg, _zeros(model, frame, False) if y0 is None else y0, weights)


@_jit_traced_weights
def fit_frames(
    model: KinematicModel, frames: Frame, cfg: RefineConfig, Y0: Float[Array, "T P"] | None = None, *, weights=None
):
    """``fit_frame`` batched over the leading axis of ``frames`` (each frame on its own)."""
    Y0 = _zeros(model, frames, True) if Y0 is None else Y0
    return jax.vmap(_fit_one, in_axes=(None, 0, None, 0, None))(model, frames, cfg, Y0, weights)


@_jit_per_setting
def fit_sequence(model: KinematicModel, frames: Frame, cfg: RefineConfig, Y0: Float[Array, "T P"] | None = None):
    """All frames in one least squares with the smoothness term: (increments (T, P), steps,
    converged, per-frame cost at ``Y0`` (T,), per-frame cost after (T,))."""
    Y0 = _zeros(model, frames, True) if Y0 is None else Y0
    fn = lambda Y, a: sequence_residuals(Y, a[0], a[1], cfg.problem)  # noqa: E731
    Y, steps, ok = _minimize(fn, Y0, (model, frames), cfg.solver, cfg.max_steps, _bounds(Y0, cfg.problem))
    per = jax.vmap(lambda y, f: _cost(frame_residuals(y, model, f, cfg.problem)), in_axes=(0, 0))
    return Y, steps, ok, per(Y0, frames), per(Y, frames)


@_jit_per_setting
def fit_shape(
    model: KinematicModel, frames: Frame, Y: Float[Array, "T P"], cfg: RefineConfig, s0: Float[Array, " 18"]
) -> tuple[Float[Array, " 18"], Int[Array, ""], Bool[Array, ""]]:
    """The sequence's shape (``refine.shape``) for fixed poses ``Y``, from ``s0``: (shape, steps,
    converged), ``cfg.shape_steps`` iterations at most. ``LBFGSB`` boxes each component to
    ``cfg.problem.max_shape``."""
    fn = lambda s, a: shape_residuals(s, a[0], a[1], a[2], cfg.problem)  # noqa: E731
    hi = jnp.full(N_SHAPE, cfg.problem.max_shape, dtype=s0.dtype)
    return _minimize(fn, s0, (model, frames, Y), cfg.solver, cfg.shape_steps, (-hi, hi))
