"""Shepard's (inverse-distance-weighted) interpolation, jit-compiled.

Maps principal-curve points from intrinsic space back to the volume through the point
correspondence intrinsic point <-> voxel centre: ``f(q) = sum_i w_i x_i / sum_i w_i`` with
``w_i = 1 / |q - y_i|^p`` over the ``k`` nearest intrinsic points (Shepard's "local" form); a
query that coincides with a data point returns that point's voxel exactly.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..manifold._padding import bucket_size

__all__ = ["shepard", "shepard_reference"]


@partial(jax.jit, static_argnames=("k",))
def _shepard(queries, data_in, data_out, data_mask, power, k: int):
    d2 = jnp.sum((queries[:, None, :] - data_in[None, :, :]) ** 2, axis=-1)
    d2 = jnp.where(data_mask[None, :], d2, jnp.inf)
    neg, idx = jax.lax.top_k(-d2, k)
    d = jnp.sqrt(jnp.maximum(-neg, 0.0))
    exact = d <= 1e-9 * (1.0 + jnp.max(jnp.where(jnp.isfinite(d), d, 0.0)))
    w = jnp.where(jnp.isfinite(d), 1.0 / jnp.maximum(d, 1e-30) ** power, 0.0)
    # a query on a data point takes that point's value exactly
    w = jnp.where(jnp.any(exact, axis=1, keepdims=True), exact.astype(w.dtype), w)
    vals = data_out[idx]  # (M, k, 3)
    return jnp.sum(w[..., None] * vals, axis=1) / jnp.sum(w, axis=1, keepdims=True)


def shepard(
    queries: Float[np.ndarray, "M d"],
    data_in: Float[np.ndarray, "N d"],
    data_out: Float[np.ndarray, "N e"],
    *,
    power: float = 2.0,
    k: int = 16,
    dtype=jnp.float32,
) -> Float[np.ndarray, "M e"]:
    """Interpolate ``data_out`` at ``queries`` from values given at ``data_in``.

    Queries and data are padded to size buckets so that frames of one sequence share a
    compilation.
    """
    q = np.asarray(queries, dtype=np.float64)
    xin = np.asarray(data_in, dtype=np.float64)
    xout = np.asarray(data_out, dtype=np.float64)
    if xin.ndim != 2 or xout.ndim != 2 or len(xin) != len(xout) or len(xin) == 0:
        raise InvalidInputError(f"Shepard data must be (N, d) and (N, e) with N >= 1, got {xin.shape}, {xout.shape}")
    if q.ndim != 2 or q.shape[1] != xin.shape[1]:
        raise InvalidInputError(f"queries must be (M, {xin.shape[1]}), got {q.shape}")
    if not (np.isfinite(power) and power > 0):
        raise InvalidInputError(f"Shepard power must be positive, got {power}")
    m, n = len(q), len(xin)
    if m == 0:
        return np.zeros((0, xout.shape[1]), np.dtype(dtype))
    kk = int(min(max(int(k), 1), n))
    M, N = bucket_size(m, multiple=16), bucket_size(n)
    qp = np.zeros((M, q.shape[1]))
    qp[:m] = q
    xp = np.zeros((N, xin.shape[1]))
    xp[:n] = xin
    op = np.zeros((N, xout.shape[1]))
    op[:n] = xout
    mask = np.arange(N) < n
    out = _shepard(
        jnp.asarray(qp, dtype), jnp.asarray(xp, dtype), jnp.asarray(op, dtype), jnp.asarray(mask),
        jnp.asarray(power, dtype), kk,
    )  # fmt: skip
    return np.asarray(out)[:m]  # host-side: slicing the device array would compile per node count


def shepard_reference(queries, data_in, data_out, *, power: float = 2.0, k: int = 16) -> np.ndarray:
    """The straightforward NumPy version the jitted one is tested against."""
    q = np.asarray(queries, dtype=np.float64)
    xin = np.asarray(data_in, dtype=np.float64)
    xout = np.asarray(data_out, dtype=np.float64)
    out = np.empty((len(q), xout.shape[1]))
    kk = min(k, len(xin))
    for i, qi in enumerate(q):
        d = np.linalg.norm(xin - qi, axis=1)
        nn = np.argsort(d, kind="stable")[:kk]
        if d[nn[0]] == 0.0:
            out[i] = xout[nn[d[nn] == 0.0]].mean(axis=0)
            continue
        w = 1.0 / d[nn] ** power
        out[i] = (w[:, None] * xout[nn]).sum(axis=0) / w.sum()
    return out
