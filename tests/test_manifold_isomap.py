"""MDS and Isomap: exact grids, scikit-learn's Isomap on the same graph, landmark vs exact on
bodies, the Embedding record, and errors for bad input."""

from __future__ import annotations

import dataclasses
import sys
from functools import cache

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.manifold import Isomap

import nssjax
from nssjax import DisconnectedVolumeError, EmptyVolumeError, InvalidInputError, Volume
from nssjax.manifold import Neighbours, classical_mds, geodesic, isomap, landmark_mds, volume_graph
from nssjax.synth import demo_volume

isomap_module = sys.modules["nssjax.manifold.isomap"]


def procrustes_residual(ref, Y):
    """min over orthogonal R of |(Y - mean) R - (ref - mean)| / |ref - mean|."""
    A = ref - ref.mean(axis=0)
    B = Y - Y.mean(axis=0)
    U, _, Vt = np.linalg.svd(B.T @ A)
    return np.linalg.norm(B @ (U @ Vt) - A) / np.linalg.norm(A)


@cache
def vol(voxel_mm: float = 50.0):
    return demo_volume(voxel_mm)


@cache
def exact(voxel_mm: float = 50.0, dtype: str = "float64"):
    return isomap(vol(voxel_mm), dtype=dtype)


def pairwise(X):
    return np.linalg.norm(X[:, None] - X[None], axis=-1)


@pytest.mark.parametrize("solver", ["lobpcg", "eigh"])
def test_mds_of_exact_grid_preserves_distances(solver):
    g = np.stack(np.meshgrid(np.arange(8), np.arange(6), np.arange(5), indexing="ij"), -1)
    X = g.reshape(-1, 3) * np.array([10.0, 20.0, 30.0])  # distinct variances: distinct axes
    D = pairwise(X)
    Y, lam, _ = classical_mds(jnp.asarray(D), 3, solver=solver)
    np.testing.assert_allclose(pairwise(np.asarray(Y)), D, atol=1e-6 * D.max())
    Xc = X - X.mean(axis=0)
    np.testing.assert_allclose(np.sort(np.asarray(lam))[::-1], np.sort((Xc**2).sum(0))[::-1], rtol=1e-8)


def test_mds_ignores_padding():
    X = np.random.default_rng(5).normal(size=(40, 3)) * [50, 20, 5]
    D = np.full((64, 64), np.inf)
    D[:40, :40] = pairwise(X)
    valid = np.arange(64) < 40
    Y, _, _ = classical_mds(jnp.asarray(D), 3, valid=valid)
    Y = np.asarray(Y)
    assert np.all(Y[40:] == 0)
    assert procrustes_residual(X, Y[:40]) < 1e-8


def test_landmark_mds_of_euclidean_distances_is_exact():
    X = np.random.default_rng(6).normal(size=(200, 3)) * [50, 20, 5]
    lm = np.arange(0, 200, 10)
    DLn = pairwise(X)[:, lm]
    Y, _ = landmark_mds(jnp.asarray(DLn), lm, 3)
    assert procrustes_residual(X, np.asarray(Y)) < 1e-8


mds_module = sys.modules["nssjax.manifold.mds"]


@given(seed=st.integers(0, 2**31 - 1), n_negative=st.integers(0, 6))
@settings(max_examples=15, deadline=None)
def test_top_eigh_equals_lapack(seed, n_negative):
    # a spectrum like a landmark Gram matrix's: a few large positive eigenvalues, a fast
    # decay, and some negative ones (non-Euclidean geodesics) larger than the tail
    rng = np.random.default_rng(seed)
    L = 96
    lam = 1e6 * 0.5 ** np.arange(L) * rng.uniform(0.8, 1.2, L)
    lam[L - n_negative:] = -rng.uniform(1e3, 1e5, n_negative)
    Q, _ = np.linalg.qr(rng.normal(size=(L, L)))
    G = (Q * lam) @ Q.T
    G = 0.5 * (G + G.T)
    top, V, ok = mds_module._top_eigh(jnp.asarray(G), 3)
    assert bool(ok)
    ref_lam, ref_V = np.linalg.eigh(G)
    np.testing.assert_allclose(np.asarray(top), ref_lam[::-1][:3], rtol=1e-9)
    # the same eigenvectors up to sign
    overlap = np.abs(np.sum(np.asarray(V) * ref_V[:, ::-1][:, :3], axis=0))
    np.testing.assert_allclose(overlap, 1.0, atol=1e-9)


def test_top_eigh_reports_a_flat_spectrum_it_cannot_resolve():
    # eigenvalues 1, 0.99999, ...: subspace iteration cannot separate them in its step budget;
    # it says so (landmark_mds then decomposes on the host) instead of returning a wrong basis
    G = np.diag(np.linspace(1.0, 0.999, 64))
    *_, ok = mds_module._top_eigh(jnp.asarray(G), 3)
    assert not bool(ok)


def test_landmark_mds_does_not_depend_on_the_order_of_columns():
    # on a voxel body many points are equidistant from two landmarks; their Voronoi weight goes
    # to the landmark of lowest rank, so permuting the columns (and their ranks) gives the same
    # embedding (float64)
    g = volume_graph(vol())
    lm = nssjax.manifold.maxmin_landmarks(g.points, 48)
    DLn, _ = geodesic.padded_from_sources(g, lm, method="relax", dtype="float64")
    DLn = np.asarray(DLn)[:, :48]
    valid = jnp.arange(DLn.shape[0]) < g.n
    perm = np.random.default_rng(3).permutation(48)
    Y, lam = landmark_mds(jnp.asarray(DLn), lm, 3, valid=valid)
    Yp, lamp = landmark_mds(jnp.asarray(DLn[:, perm]), lm[perm], 3, valid=valid, rank=perm)
    scale = np.abs(np.asarray(Y)).max()
    np.testing.assert_allclose(np.asarray(Yp), np.asarray(Y), rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(np.asarray(lamp), np.asarray(lam), rtol=1e-9)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_isomap_matches_sklearn_on_the_same_graph(dtype):
    v = vol()
    emb = exact(50.0, dtype)
    sk = Isomap(n_neighbors=None, radius=50.0 * np.sqrt(3) * (1 + 1e-9), n_components=3)
    ref = sk.fit_transform(v.points())
    assert emb.coords.shape == ref.shape
    assert procrustes_residual(ref, emb.coords) <= 1e-3
    np.testing.assert_allclose(emb.eigenvalues, sk.kernel_pca_.eigenvalues_, rtol=1e-3)
    assert 0 <= emb.residual_variance < 0.05
    assert emb.coords.dtype == np.dtype(dtype)


def test_isomap_of_points_matches_sklearn_knn():
    t = np.linspace(0, 3 * np.pi, 300)
    rng = np.random.default_rng(7)
    X = np.stack([t * np.cos(t), rng.uniform(0, 10, 300), t * np.sin(t)], 1) * 20  # swiss roll
    emb = isomap(X, neighbours=8, dtype="float64")
    ref = Isomap(n_neighbors=8, n_components=3).fit_transform(X)
    assert procrustes_residual(ref, emb.coords) <= 1e-3


@pytest.mark.parametrize("voxel_mm", [50.0, 40.0])
def test_landmark_embedding_within_two_percent_of_exact_on_bodies(voxel_mm):
    ex = exact(voxel_mm, "float32")
    lm = isomap(vol(voxel_mm), landmarks=128)
    assert lm.method == "landmark" and len(lm.landmark_indices) == 128
    err = procrustes_residual(ex.coords, lm.coords)
    assert err <= 0.02, err
    np.testing.assert_allclose(lm.eigenvalues, ex.eigenvalues, rtol=0.05)


def test_landmark_isomap_equals_landmark_mds_of_reference_rows():
    # isomap's landmark path embeds the Gauss-Seidel rows in sweep order and permutes the
    # coordinates back: the same as Landmark MDS of relax's rows in graph order
    emb = isomap(vol(), landmarks=64, dtype="float64")
    assert emb.info["method"] == "gauss_seidel_landmarks"
    g = volume_graph(vol())
    DLn, _ = geodesic.padded_from_sources(g, emb.landmark_indices, method="relax", dtype="float64")
    valid = jnp.arange(DLn.shape[0]) < g.n
    Y, lam = landmark_mds(DLn[:, :64], emb.landmark_indices, 3, valid=valid)
    scale = np.abs(emb.coords).max()
    np.testing.assert_allclose(np.asarray(Y)[: g.n], emb.coords, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(np.asarray(lam), emb.eigenvalues, rtol=1e-7)


def test_embedding_records_what_it_did():
    v = vol()
    occ = np.array(v.occupancy)
    occ[0, 0, :3] = True  # a stray 3-voxel column, apart from the body
    assert not v.occupancy[1, :, :4].any()
    emb = isomap(Volume(occ, v.voxel_size, v.origin), dtype="float64")
    assert emb.dropped == (3,)
    assert emb.mask.sum() == emb.n_points == v.n_occupied
    np.testing.assert_array_equal(np.flatnonzero(emb.mask), emb.point_indices)
    np.testing.assert_allclose(emb.points, Volume(occ, v.voxel_size, v.origin).points()[emb.mask])
    assert emb.method == "exact" and emb.landmark_indices is None
    assert set(emb.timings) >= {"graph", "geodesics", "mds", "residual", "total"}
    assert emb.info["method"] == "gauss_seidel" and emb.info["sweeps"] > 0
    np.testing.assert_allclose(emb.coords.mean(axis=0), 0, atol=1e-6)
    assert np.all(np.diff(emb.eigenvalues) <= 0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        emb.method = "other"
    with pytest.raises(ValueError, match="read-only"):
        emb.coords[0, 0] = 1.0
    with pytest.raises(TypeError):
        emb.timings["graph"] = 0.0
    assert "Embedding(method=exact" in repr(emb)


def test_float32_and_float64_agree():
    assert procrustes_residual(exact(50.0, "float64").coords, exact(50.0, "float32").coords) < 1e-4


def test_auto_switches_to_landmarks_above_the_threshold(monkeypatch):
    v = vol()
    assert isomap(v, landmarks="auto").method == "exact"  # 639 points
    monkeypatch.setattr(isomap_module, "AUTO_EXACT_MAX_N", 500)
    emb = isomap(v, landmarks="auto")
    assert emb.method == "landmark"
    assert len(emb.landmark_indices) == isomap_module.AUTO_LANDMARKS


def test_public_api():
    assert nssjax.isomap is isomap
    assert nssjax.Embedding is isomap_module.Embedding


def test_errors_are_nssjax_errors():
    with pytest.raises(EmptyVolumeError, match="0 occupied"):
        isomap(Volume(np.zeros((3, 3, 3), bool), 50.0))
    one = np.zeros((3, 3, 3), bool)
    one[1, 1, 1] = True
    with pytest.raises(EmptyVolumeError, match="1 occupied"):
        isomap(Volume(one, 50.0))
    two = np.zeros((6, 3, 3), bool)
    two[0:2, 0, 0] = two[4:6, 0, 0] = True
    with pytest.raises(DisconnectedVolumeError, match="2 connected components"):
        isomap(Volume(two, 50.0), neighbours=Neighbours(connectivity=26, components="raise"))
    with pytest.raises(EmptyVolumeError, match="needs at least 4"):
        isomap(Volume(two, 50.0))  # the largest component has 2 points
    with pytest.raises(InvalidInputError, match="NaN"):
        isomap(np.array([[0.0, 0, 0], [np.nan, 1, 1], [1, 1, 1], [2, 2, 2], [3, 3, 3]]))
    with pytest.raises(InvalidInputError, match="n_components"):
        isomap(vol(), n_components=0)
    with pytest.raises(InvalidInputError, match="landmarks must be"):
        isomap(vol(), landmarks="many")
    with pytest.raises(InvalidInputError, match="only 639 points"):
        isomap(vol(), landmarks=10_000)
    with pytest.raises(InvalidInputError, match="Volume or an"):
        isomap("volume.npz")


def test_residual_variance_equals_numpy():
    from nssjax.manifold import residual_variance

    rng = np.random.default_rng(8)
    X = rng.normal(size=(128, 3)) * [40, 10, 3]
    Y = X[:, :2] + rng.normal(size=(128, 2))
    D = pairwise(X)
    valid = np.arange(128) < 120
    got = float(residual_variance(jnp.asarray(D), Y, Y, valid, valid))
    off = ~np.eye(120, dtype=bool)
    r = np.corrcoef(D[:120, :120][off], pairwise(Y[:120])[off])[0, 1]
    assert got == pytest.approx(1 - r * r, rel=1e-9)
