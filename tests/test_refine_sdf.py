"""The volume's signed distance field (``nssjax.refine.sdf``): built with SciPy, sampled in JAX."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.spatial import cKDTree

from nssjax.refine.sdf import BUCKET, PAD_VOXELS, grid_shape, sample_sdf, signed_distance_grid, stack_sdfs


def _blob(rng, spacing: float, n: int = 300) -> np.ndarray:
    """Points on a lattice of ``spacing`` mm: a random walk's voxels."""
    steps = rng.integers(-1, 2, size=(n, 3))
    ijk = np.unique(np.cumsum(steps, axis=0), axis=0)
    return ijk * spacing + np.array([120.0, -40.0, 900.0])


def _reference(grid, origin, spacing, pts) -> np.ndarray:
    """SciPy's trilinear interpolation on the 3-D grid, continued by the distance beyond it."""
    u = (pts - origin) / spacing
    uc = np.clip(u, 0.0, np.array(grid.shape) - 1.0)
    beyond = np.sqrt(np.sum(((u - uc) * spacing) ** 2, -1) + 1e-6) - 1e-3
    return ndimage.map_coordinates(grid, uc.T, order=1, mode="nearest") + beyond


@settings(max_examples=15)
@given(seed=st.integers(0, 10_000), spacing=st.sampled_from([20.0, 25.0, 50.0]))
def test_sampling_equals_scipy_trilinear_inside_and_beyond_the_grid(seed, spacing):
    rng = np.random.default_rng(seed)
    sets = [_blob(rng, spacing), _blob(rng, spacing, 80)]
    grids, origins, spacings = stack_sdfs(sets, [spacing, spacing])  # on the larger one's shape
    for t, P in enumerate(sets):
        grid, origin, s = grids[t], origins[t], spacings[t]
        lo, hi = origin - 3 * s, origin + (np.array(grid.shape) + 2) * s  # inside and beyond the grid
        q = rng.uniform(lo, hi, size=(400, 3))
        q[:20] = P[:20]  # exactly on voxel centres (the lattice points)
        got = sample_sdf((jnp.asarray(grid), jnp.asarray(origin), s), jnp.asarray(q))
        np.testing.assert_allclose(np.asarray(got), _reference(grid, origin, s, q), rtol=1e-10, atol=1e-9)


def test_field_is_the_signed_distance_to_the_voxels():
    """Away from the voxels the field is the distance to the nearest voxel centre less half a
    voxel; at a voxel's centre it is negative."""
    rng = np.random.default_rng(1)
    P = _blob(rng, 25.0)
    grid, origin, s = signed_distance_grid(P)
    assert s == 25.0
    cells = origin + np.indices(grid.shape).reshape(3, -1).T * s  # the grid's own points
    d, _ = cKDTree(P).query(cells)
    free = d > 0
    got = np.asarray(sample_sdf((jnp.asarray(grid), jnp.asarray(origin), s), jnp.asarray(cells)))
    np.testing.assert_allclose(got[free], d[free] - 12.5, atol=1e-9)
    assert np.all(got[~free] < 0)


def test_stacked_fields_share_one_bucketed_shape():
    rng = np.random.default_rng(2)
    a, b = _blob(rng, 25.0, 400), _blob(rng, 25.0, 60)
    grids, origins, spacings = stack_sdfs([a, None, b], [25.0, 1.0, 25.0])
    shape = tuple(int(max(d)) for d in zip(grid_shape(a, 25.0), grid_shape(b, 25.0), strict=True))
    assert grids.shape == (3, *shape) and all(n % BUCKET == 0 for n in shape)
    assert np.all(grids[1] == 1e4)  # no voxels: an all-far field
    own, o, _ = signed_distance_grid(b, 25.0)  # b on its own smaller grid: the same field where both exist
    np.testing.assert_allclose(origins[2], o)
    sl = tuple(slice(0, n) for n in own.shape)
    inside = own < 3 * 25.0  # near the voxels the larger grid's extra padding changes nothing
    np.testing.assert_allclose(grids[2][sl][inside], own[inside], atol=1e-9)
    bigger = tuple(n + BUCKET for n in shape)
    assert stack_sdfs([b], [25.0], at_least=bigger)[0].shape[1:] == bigger
    assert min(grid_shape(a, 25.0)) >= 1 + 2 * PAD_VOXELS


def test_gradient_matches_finite_differences():
    """The fit differentiates the field through the sample points: float64, central differences."""
    rng = np.random.default_rng(3)
    P = _blob(rng, 25.0)
    grid, origin, s = signed_distance_grid(P)
    sdf = (jnp.asarray(grid), jnp.asarray(origin), s)
    q = jnp.asarray(P[:30] + rng.uniform(3.0, 9.0, size=(30, 3)))  # inside cells, off the cell faces
    g = np.asarray(jax.grad(lambda x: jnp.sum(sample_sdf(sdf, x)))(q))
    h = 1e-4
    fd = np.stack([
        (np.asarray(sample_sdf(sdf, q.at[:, i].add(h))) - np.asarray(sample_sdf(sdf, q.at[:, i].add(-h)))) / (2 * h)
        for i in range(3)
    ], axis=1)  # fmt: skip
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6)
