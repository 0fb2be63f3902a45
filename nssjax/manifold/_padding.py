"""Size buckets and padded device copies of a graph, shared by the geodesic kernels.

Every kernel works on ``n_pad >= N`` nodes, ``n_pad`` from a small set of bucket sizes
(``nssjax.buckets.octave_bucket``, here ``bucket_size``), so
that one compilation serves every frame whose point count falls in the same bucket. Padded
nodes are isolated (their slots point at themselves with weight +inf), so they never change a
real node's distance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..buckets import octave_bucket as bucket_size
from ..buckets import width_bucket
from ..errors import InvalidInputError
from .neighbours import Graph

__all__ = ["bucket_size", "width_bucket", "resolve_dtype", "padded_lists"]


def resolve_dtype(dtype) -> jnp.dtype:
    """float32 or float64 as a NumPy dtype; float64 needs x64 enabled by the caller."""
    try:
        dt = jnp.dtype(dtype)
    except TypeError as exc:
        raise InvalidInputError(f"dtype must be float32 or float64, got {dtype!r}") from exc
    if dt not in (jnp.dtype(jnp.float32), jnp.dtype(jnp.float64)):
        raise InvalidInputError(f"dtype must be float32 or float64, got {dt}")
    if dt == jnp.dtype(jnp.float64) and not jax.config.jax_enable_x64:
        raise InvalidInputError(
            "dtype float64 needs JAX's 64-bit mode, which is off: call "
            "jax.config.update('jax_enable_x64', True) at start-up, or use float32"
        )
    return dt


def padded_lists(graph: Graph, n_pad: int, dtype) -> tuple[jax.Array, jax.Array]:
    """Device copies ``(n_pad, K_pad)`` of the neighbour lists and weights (+inf when masked)."""
    n, k = graph.neighbours.shape
    if n_pad < n:
        raise ValueError(f"n_pad {n_pad} < N {n}")
    k_pad = width_bucket(k)
    nbr = np.repeat(np.arange(n_pad, dtype=np.int32)[:, None], k_pad, axis=1)
    w = np.full((n_pad, k_pad), np.inf, dtype=dtype)
    nbr[:n, :k] = graph.neighbours
    w[:n, :k] = np.where(graph.mask, graph.weights, np.inf)
    return jnp.asarray(nbr), jnp.asarray(w, dtype=dtype)
