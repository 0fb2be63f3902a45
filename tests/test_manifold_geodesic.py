"""Geodesics: block Gauss-Seidel, relaxation and blocked Floyd-Warshall equal SciPy's shortest
paths on the same graph (float64: 1e-9 relative, float32: 1e-5 relative), landmark rows equal
exact rows, and the metric properties hold."""

from __future__ import annotations

import dataclasses
from functools import cache

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.sparse.csgraph import shortest_path

from nssjax import InvalidInputError, Volume
from nssjax.manifold import (
    all_pairs,
    floyd_warshall_all_pairs,
    from_sources,
    maxmin_landmarks,
    point_graph,
    reference_all_pairs,
    volume_graph,
)
from nssjax.manifold import geodesic as geo
from nssjax.manifold._coloured import coloured_layout, relax_coloured
from nssjax.manifold._gauss_seidel import gauss_seidel_all_pairs_padded, sweep_order
from nssjax.synth import demo_volume

TOL = {"float64": 1e-9, "float32": 1e-5}


@cache
def body(voxel_mm: float = 50.0):
    return volume_graph(demo_volume(voxel_mm))


def scipy_all_pairs(g):
    return shortest_path(g.to_scipy(), directed=False)


def assert_close(D, ref, dtype):
    D = np.asarray(D, dtype=np.float64)
    assert D.shape == ref.shape
    np.testing.assert_array_equal(np.isfinite(D), np.isfinite(ref))
    fin = np.isfinite(ref) & (ref > 0)
    rel = np.abs(D[fin] - ref[fin]) / ref[fin]
    assert rel.max(initial=0) <= TOL[dtype], f"max relative error {rel.max():.3g} ({dtype})"
    assert np.all(np.diag(D) == 0)


# Small fixed grid shapes (few size buckets, so few compilations); anisotropic voxels.
blobs = st.builds(
    lambda occ, vs: Volume(occ, vs),
    arrays(np.bool_, (5, 5, 4), elements=st.booleans()),
    st.sampled_from([(50.0, 50.0, 50.0), (20.0, 30.0, 45.0)]),
).filter(lambda v: v.n_occupied >= 2)


def blob_graph(vol):
    g = volume_graph(vol)  # keep the largest component
    if g.n < 2:
        g = volume_graph(Volume(np.ones((2, 1, 1), bool), vol.voxel_size))
    return g


def _iterative_equals_scipy(method: str, vol) -> None:
    g = blob_graph(vol)
    ref = scipy_all_pairs(g)
    for dtype in ("float64", "float32"):
        assert_close(all_pairs(g, method=method, dtype=dtype), ref, dtype)


@given(vol=blobs)
def test_gauss_seidel_equals_scipy_on_blobs(vol):
    _iterative_equals_scipy("gauss_seidel", vol)


@settings(max_examples=8)  # the coloured relaxation compiles per colour layout (~6 s a blob)
@given(vol=blobs)
def test_relaxation_equals_scipy_on_blobs(vol):
    _iterative_equals_scipy("relax", vol)


@settings(max_examples=12)
@given(blobs)
def test_floyd_warshall_equals_scipy_on_blobs(vol):
    g = blob_graph(vol)
    ref = scipy_all_pairs(g)
    for dtype in ("float64", "float32"):
        D, done = floyd_warshall_all_pairs(g, dtype=dtype)
        assert_close(D[: g.n, : g.n], ref, dtype)


def test_reference_equals_scipy():
    rng = np.random.default_rng(3)
    g = volume_graph(Volume(rng.random((6, 5, 4)) < 0.7, (30.0, 30.0, 50.0)))
    assert_close(reference_all_pairs(g), scipy_all_pairs(g), "float64")


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_body_relaxation_equals_scipy(dtype):
    g = body()
    assert_close(all_pairs(g, method="relax", dtype=dtype), scipy_all_pairs(g), dtype)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_body_gauss_seidel_equals_scipy(dtype):
    g = body()  # 639 points: 10 chunks of 64 sources, each seeded from the earlier ones
    assert_close(all_pairs(g, method="gauss_seidel", dtype=dtype), scipy_all_pairs(g), dtype)


def test_gauss_seidel_needs_a_fraction_of_the_sweeps():
    g = body()
    D, gs = geo._padded_all_pairs(g, "gauss_seidel", "float64")
    _, relax = geo._padded_all_pairs(g, "relax", "float64")
    assert gs["method"] == "gauss_seidel" and 2 <= gs["sweeps"] <= relax["sweeps"] / 3
    assert np.all(np.isinf(np.asarray(D)[g.n :])) and np.all(np.isinf(np.asarray(D)[:, g.n :]))


def test_sweep_order_is_a_permutation_along_the_longest_axis():
    g = body()
    order = sweep_order(g)
    np.testing.assert_array_equal(np.sort(order), np.arange(g.n))
    gi = g.grid_indices[order]
    long = np.argmax(np.ptp(g.grid_indices, axis=0))
    assert np.all(np.diff(gi[:, long]) >= 0)
    pts = sweep_order(dataclasses.replace(g, grid_indices=None))  # breadth-first for points
    np.testing.assert_array_equal(np.sort(pts), np.arange(g.n))


def test_body_floyd_warshall_equals_scipy_and_skips_tiles():
    g = body()
    D, done = floyd_warshall_all_pairs(g, dtype="float64", tile=64)
    assert_close(D[: g.n, : g.n], scipy_all_pairs(g), "float64")
    nb = D.shape[0] // 64
    assert done < nb * nb  # RCM order leaves tiles that cannot change


def test_body_metric_properties():
    g = body()
    D = np.asarray(all_pairs(g, dtype="float64"))
    np.testing.assert_allclose(D, D.T, rtol=1e-12)
    assert np.all(np.diag(D) == 0)
    assert np.all(D[~np.eye(g.n, dtype=bool)] > 0)
    euclid = np.linalg.norm(g.points[:, None] - g.points[None], axis=-1)
    assert np.all(D >= euclid * (1 - 1e-12))
    for k in np.random.default_rng(4).choice(g.n, 40, replace=False):  # triangle inequality
        assert np.all(D <= D[:, k, None] + D[None, k, :] + 1e-9)


@pytest.mark.parametrize("method", ["gauss_seidel", "relax"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_landmark_rows_equal_exact_rows(dtype, method):
    g = body()
    lm = maxmin_landmarks(g.points, 100)
    DL = np.asarray(from_sources(g, lm, method=method, dtype=dtype))
    assert DL.shape == (100, g.n)
    assert_close(DL[:, lm], scipy_all_pairs(g)[np.ix_(lm, lm)], dtype)
    exact = np.asarray(all_pairs(g, dtype=dtype))[lm]
    np.testing.assert_allclose(DL, exact, rtol=TOL[dtype])


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_gauss_seidel_sources_in_several_chunks_equal_scipy(dtype):
    # 300 sources: chunks of 128 plus a padded one; unsorted, with a repeat
    g = body()
    src = np.random.default_rng(11).choice(g.n, 300, replace=False)
    src[-1] = src[0]
    D, stats = geo.padded_from_sources(g, src, dtype=dtype)
    D = np.asarray(D)
    assert D.shape[0] >= g.n and D.shape[1] == 384 and stats["method"] == "gauss_seidel"
    assert np.all(np.isinf(D[:, 300:])) and np.all(np.isinf(D[g.n :]))
    ref = scipy_all_pairs(g)
    assert_close(D[src, :300], ref[np.ix_(src, src)], dtype)
    np.testing.assert_allclose(D[: g.n, :300].T, ref[src], rtol=TOL[dtype])


def test_gauss_seidel_sources_on_point_clouds_and_long_edges_equal_scipy():
    pts = np.random.default_rng(12).normal(size=(150, 3)) * 100
    rng = np.random.default_rng(10)
    for g in (point_graph(pts, k=6),
              volume_graph(Volume(rng.random((6, 5, 4)) < 0.5, 30.0), epsilon_mm=65.0)):
        src = np.arange(0, g.n, 7)
        DL = np.asarray(from_sources(g, src, method="gauss_seidel", dtype="float64"))
        ref = scipy_all_pairs(g)
        assert_close(DL[:, src], ref[np.ix_(src, src)], "float64")
        np.testing.assert_allclose(DL, ref[src], rtol=TOL["float64"])


def test_maxmin_is_deterministic_and_spread():
    g = body()
    a = maxmin_landmarks(g.points, 30)
    np.testing.assert_array_equal(a, maxmin_landmarks(g.points, 30))
    assert len(set(a.tolist())) == 30
    # the first landmark is the point farthest from the centroid (a hand or a foot)
    c = g.points.mean(axis=0)
    assert a[0] == np.argmax(np.linalg.norm(g.points - c, axis=1))
    # covering radius shrinks as landmarks are added
    def cover(idx):
        return np.linalg.norm(g.points[:, None] - g.points[idx][None], axis=-1).min(axis=1).max()

    assert cover(maxmin_landmarks(g.points, 40)) < cover(a) < cover(maxmin_landmarks(g.points, 5))


def test_one_compilation_serves_a_size_bucket():
    g1 = volume_graph(Volume(np.ones((5, 5, 4), bool), 50.0))  # 100 points
    occ = np.ones((5, 5, 4), bool)
    occ[0, 0, :] = False
    g2 = volume_graph(Volume(occ, 50.0))  # 96 points, same bucket
    for method, kernel in (("relax", relax_coloured), ("gauss_seidel", gauss_seidel_all_pairs_padded)):
        all_pairs(g1, method=method)
        before = kernel._cache_size()
        all_pairs(g2, method=method)
        assert kernel._cache_size() == before


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_point_cloud_graph_uses_plain_relaxation_and_equals_scipy(dtype):
    pts = np.random.default_rng(9).normal(size=(150, 3)) * 100
    g = point_graph(pts, k=6)
    assert g.grid_indices is None
    from nssjax.manifold.relaxation import _relax_sources

    before = _relax_sources._cache_size()
    assert_close(all_pairs(g, method="relax", dtype=dtype), scipy_all_pairs(g), dtype)
    assert _relax_sources._cache_size() >= before
    assert_close(all_pairs(g, method="gauss_seidel", dtype=dtype), scipy_all_pairs(g), dtype)


def test_epsilon_beyond_one_voxel_equals_scipy():
    rng = np.random.default_rng(10)
    g = volume_graph(Volume(rng.random((6, 5, 4)) < 0.5, 30.0), epsilon_mm=65.0)
    off = np.abs(g.grid_indices[g.neighbours] - g.grid_indices[:, None])[g.mask]
    assert off.max() == 2  # offsets of two voxels: plain relaxation, not the colour classes
    assert coloured_layout(g) is None
    for method in ("relax", "gauss_seidel"):
        assert_close(all_pairs(g, method=method, dtype="float64"), scipy_all_pairs(g), "float64")


def test_bad_arguments():
    g = body()
    with pytest.raises(InvalidInputError, match="sources must lie"):
        from_sources(g, np.array([0, g.n]))
    with pytest.raises(InvalidInputError, match="method must be"):
        from_sources(g, np.array([0, 1]), method="dijkstra")
    with pytest.raises(InvalidInputError, match="method must be"):
        all_pairs(g, method="dijkstra")
    with pytest.raises(InvalidInputError, match="dtype must be float32 or float64"):
        all_pairs(g, dtype="int32")
    with jax.enable_x64(False):
        with pytest.raises(InvalidInputError, match="64-bit mode"):
            all_pairs(g, dtype="float64")


def test_colour_classes_halve_the_sweeps():
    g = body()
    plain = dataclasses.replace(g, grid_indices=None)  # same graph, plain Jacobi sweeps
    Dc, coloured = geo._padded_all_pairs(g, "relax", "float64")
    Dj, jacobi = geo._padded_all_pairs(plain, "relax", "float64")
    np.testing.assert_allclose(np.asarray(Dc), np.asarray(Dj), rtol=1e-12)
    assert coloured["sweeps"] <= 0.6 * jacobi["sweeps"]


def test_solver_objects_are_settings_and_report_their_counts():
    """Each solver is a frozen settings object; its Geodesics record maps its own row order back
    to the graph's and carries its sweep and (min,+) counts."""
    from nssjax.manifold import FloydWarshall, GaussSeidel, Reference, Relaxation, isomap

    g = body()
    ref = scipy_all_pairs(g)
    for s in (GaussSeidel(group=8, chunk=64), Relaxation(check_every=2), FloydWarshall(tile=32), Reference()):
        with pytest.raises(dataclasses.FrozenInstanceError):
            s.name = "x"
        out = s.all_pairs(g, "float64")
        assert_close(geo.graph_order(out)[: g.n, : g.n], ref, "float64")
        assert out.sweeps >= 1 and out.minplus_ops >= g.n * g.n
        assert_close(all_pairs(g, method=s, dtype="float64"), ref, "float64")
    fs = GaussSeidel().from_sources(g, np.array([5, 0, 3]), "float64")
    assert fs.col_src is not None and fs.sweeps >= 1
    with pytest.raises(InvalidInputError, match="multiple of group"):
        GaussSeidel(group=16, chunk=40)
    with pytest.raises(InvalidInputError, match="GaussSeidel.group must be an integer"):
        GaussSeidel(group=0)
    with pytest.raises(InvalidInputError, match="all pairs only"):
        isomap(g, landmarks=40, geodesics=FloydWarshall())
    exact = isomap(g, landmarks=None, geodesics=Relaxation(), dtype="float64")
    assert exact.info["method"] == "relax"
