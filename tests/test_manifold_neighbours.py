"""Neighbourhood graphs: grid connectivity, epsilon radius, kNN, components, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.neighbors import kneighbors_graph, radius_neighbors_graph

from nssjax import DisconnectedVolumeError, EmptyVolumeError, InvalidInputError, Volume
from nssjax.manifold import Neighbours, neighbour_graph, point_graph, volume_graph


def _cube(n=5, vs=50.0):
    return Volume(np.ones((n, n, n), bool), vs)


def _centre_row(g, vol):
    centre = np.flatnonzero(np.all(vol.indices() == 2, axis=1))[0]
    return g.neighbours[centre][g.mask[centre]], g.weights[centre][g.mask[centre]]


@pytest.mark.parametrize(
    ("kwargs", "degree"),
    [
        ({"connectivity": 6}, 6),
        ({"connectivity": 18}, 18),
        ({"connectivity": 26}, 26),
        ({"epsilon_mm": 50.0}, 6),
        ({"epsilon_mm": 50.0 * np.sqrt(2)}, 18),
        ({"epsilon_mm": 50.0 * np.sqrt(3)}, 26),  # the paper's radius admits exactly the 26
        ({"epsilon_mm": 100.0}, 32),  # 26 + the 6 voxels two steps along an axis
    ],
)
def test_grid_degree_of_interior_voxel(kwargs, degree):
    vol = _cube()
    g = volume_graph(vol, **kwargs)
    nbr, w = _centre_row(g, vol)
    assert len(nbr) == degree
    d = np.linalg.norm(vol.points()[nbr] - vol.points()[np.all(vol.indices() == 2, axis=1)], axis=1)
    np.testing.assert_allclose(w, d, rtol=1e-12)


def test_anisotropic_voxels_have_true_edge_lengths():
    vol = Volume(np.ones((3, 3, 3), bool), (10.0, 20.0, 40.0))
    g = volume_graph(vol, connectivity=26)
    A = g.to_scipy().tocoo()
    pts = vol.points()
    np.testing.assert_allclose(A.data, np.linalg.norm(pts[A.row] - pts[A.col], axis=1), rtol=1e-12)
    assert A.data.min() == pytest.approx(10.0)
    assert A.data.max() == pytest.approx(np.sqrt(10**2 + 20**2 + 40**2))


def test_lists_are_symmetric_and_padded_with_self():
    rng = np.random.default_rng(0)
    vol = Volume(rng.random((7, 6, 5)) < 0.6, 30.0)
    g = volume_graph(vol)
    A = g.to_scipy()
    assert abs(A - A.T).max() == 0
    own = np.broadcast_to(np.arange(g.n)[:, None], g.neighbours.shape)
    assert np.all(g.neighbours[~g.mask] == own[~g.mask])
    assert np.all(g.weights[~g.mask] == 0)
    assert g.mask.sum(axis=1).max() == g.width
    assert not g.neighbours.flags.writeable


def test_knn_graph_is_sklearn_graph_symmetrised():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(120, 3)) * 100
    g = point_graph(pts, k=6)
    ref = kneighbors_graph(pts, 6, mode="distance")
    ref = ref.maximum(ref.T)
    diff = abs(g.to_scipy() - ref)
    assert diff.max() < 1e-9
    assert g.to_scipy().nnz == ref.nnz


def test_epsilon_point_graph_matches_sklearn():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 300, size=(150, 3))
    g = point_graph(pts, epsilon_mm=120.0)
    assert g.dropped == ()
    ref = radius_neighbors_graph(pts, 120.0, mode="distance")
    assert g.to_scipy().nnz == ref.nnz
    assert abs(g.to_scipy() - ref).max() < 1e-9


def _two_blobs():
    occ = np.zeros((9, 4, 4), bool)
    occ[0:3, 0:3, 0:3] = True  # 27 voxels
    occ[6:8, 0:2, 0:2] = True  # 8 voxels, two empty slices away
    occ[8, 3, 3] = True  # an isolated voxel
    return Volume(occ, 20.0)


def test_keep_largest_component_reports_dropped():
    vol = _two_blobs()
    g = volume_graph(vol)
    assert g.n == 27 and g.n_input == 36
    assert g.dropped == (8, 1)
    np.testing.assert_array_equal(vol.indices()[g.point_indices].max(axis=0), [2, 2, 2])
    np.testing.assert_array_equal(g.points, vol.points()[g.point_indices])
    assert g.neighbours.max() < g.n


def test_disconnected_raises_with_sizes():
    with pytest.raises(DisconnectedVolumeError, match=r"3 connected components \(sizes \[27, 8, 1\]"):
        volume_graph(_two_blobs(), components="raise")


def test_bad_input_raises_nssjax_errors():
    with pytest.raises(EmptyVolumeError, match="1 occupied voxel"):
        volume_graph(Volume(np.pad(np.ones((1, 1, 1), bool), 1), 50.0))
    with pytest.raises(EmptyVolumeError, match="0 occupied"):
        volume_graph(Volume(np.zeros((4, 4, 4), bool), 50.0))
    with pytest.raises(InvalidInputError, match="NaN"):
        point_graph(np.array([[0, 0, 0], [1, np.nan, 0], [2, 0, 0.0]]), k=1)
    with pytest.raises(InvalidInputError, match="connectivity must be 6, 18 or 26"):
        volume_graph(_cube(), connectivity=8)
    with pytest.raises(InvalidInputError, match="smaller than the voxel size"):
        volume_graph(_cube(), epsilon_mm=10.0)
    with pytest.raises(InvalidInputError, match="exactly one"):
        Neighbours(k=3, epsilon_mm=2.0)
    with pytest.raises(InvalidInputError, match="point clouds"):
        neighbour_graph(_cube(), Neighbours(k=5))
    with pytest.raises(InvalidInputError, match=r"shape \(N, 3\)"):
        point_graph(np.zeros((4, 2)), k=2)


def test_neighbour_graph_dispatch():
    vol = _cube(4)
    assert neighbour_graph(vol).width == 26
    assert neighbour_graph(vol, 6).width == 6
    assert neighbour_graph(vol.points(), 4).mask.sum(axis=1).min() >= 4
    assert neighbour_graph(vol.points(), 50.0 * 1.0001).width == 6
