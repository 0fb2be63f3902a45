"""Volume validation, construction and files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import nssjax
from nssjax.io import load_sequence, load_volume, save_sequence, save_volume


def test_volume_rejects_2d():
    with pytest.raises(nssjax.InvalidInputError, match="3-D boolean array"):
        nssjax.Volume(np.zeros((4, 4), bool), 25.0)


def test_volume_rejects_float_array():
    with pytest.raises(nssjax.InvalidInputError, match="dtype bool"):
        nssjax.Volume(np.zeros((4, 4, 4), np.float32), 25.0)


@pytest.mark.parametrize("vs", [np.nan, -5.0, 0.0, (10.0, np.inf, 10.0), (1.0, 2.0)])
def test_volume_rejects_bad_voxel_size(vs):
    with pytest.raises(nssjax.InvalidInputError, match="voxel_size"):
        nssjax.Volume(np.zeros((2, 2, 2), bool), vs)


def test_volume_rejects_nan_origin():
    with pytest.raises(nssjax.InvalidInputError, match="origin must be finite"):
        nssjax.Volume(np.zeros((2, 2, 2), bool), 10.0, (0.0, np.nan, 0.0))


def test_volume_is_immutable_and_copies_input():
    occ = np.zeros((3, 3, 3), bool)
    v = nssjax.Volume(occ, 10.0)
    occ[1, 1, 1] = True
    assert v.n_occupied == 0
    with pytest.raises(ValueError):
        v.occupancy[0, 0, 0] = True


def test_points_are_voxel_centres():
    occ = np.zeros((3, 4, 5), bool)
    occ[2, 1, 4] = True
    v = nssjax.Volume(occ, (10.0, 20.0, 30.0), (100.0, 0.0, -50.0))
    np.testing.assert_allclose(v.points(), [[120.0, 20.0, 70.0]])
    np.testing.assert_array_equal(v.world_to_index(v.points()), v.indices())
    np.testing.assert_allclose(v.bounds, [[95.0, -10.0, -65.0], [125.0, 70.0, 85.0]])


@given(arrays(np.float64, st.tuples(st.integers(1, 40), st.just(3)), elements=st.floats(-500, 500)))
def test_from_points_occupies_every_point(pts):
    v = nssjax.Volume.from_points(pts, 25.0)
    idx = v.world_to_index(pts)
    assert np.all(v.occupancy[idx[:, 0], idx[:, 1], idx[:, 2]])
    # the voxel holding a point has its centre within half a voxel of it
    assert np.all(np.abs(v.index_to_world(idx) - pts) <= 12.5 + 1e-9)
    assert v.n_occupied <= len(pts)


def test_from_points_rejects_bad_points():
    with pytest.raises(nssjax.InvalidInputError, match=r"\(N, 3\)"):
        nssjax.Volume.from_points(np.zeros((5, 2)), 10.0)
    with pytest.raises(nssjax.InvalidInputError, match="NaN"):
        nssjax.Volume.from_points(np.array([[0.0, np.nan, 1.0]]), 10.0)
    with pytest.raises(nssjax.EmptyVolumeError):
        nssjax.Volume.from_points(np.zeros((0, 3)), 10.0)


def test_cropped_keeps_world_positions():
    occ = np.zeros((10, 10, 10), bool)
    occ[3:5, 6, 2:8] = True
    v = nssjax.Volume(occ, 20.0, (5.0, 6.0, 7.0))
    c = v.cropped(pad=1)
    assert c.shape == (4, 3, 8)
    np.testing.assert_allclose(np.sort(c.points(), axis=0), np.sort(v.points(), axis=0))


def _random_volume(seed=0):
    rng = np.random.default_rng(seed)
    return nssjax.Volume(rng.random((5, 6, 7)) < 0.3, (10.0, 11.0, 12.0), rng.normal(size=3) * 100)


@pytest.mark.parametrize("suffix", [".npz", ".npy"])
def test_volume_file_round_trip(tmp_path, suffix):
    v = _random_volume()
    path = save_volume(tmp_path / f"v{suffix}", v)
    if suffix == ".npz":
        w = load_volume(path)
        np.testing.assert_allclose(w.origin, v.origin)
    else:
        with pytest.raises(nssjax.InvalidInputError, match="voxel_size"):
            load_volume(path)
        w = load_volume(path, voxel_size=v.voxel_size)
    np.testing.assert_array_equal(w.occupancy, v.occupancy)
    np.testing.assert_allclose(w.voxel_size, v.voxel_size)
    assert [p.name for p in tmp_path.iterdir()] == [f"v{suffix}"]  # no temporary left behind


def test_sequence_round_trip_and_errors(tmp_path):
    vols = [_random_volume(s) for s in range(4)]
    vols = [nssjax.Volume(v.occupancy, vols[0].voxel_size, vols[0].origin) for v in vols]
    path = save_sequence(tmp_path / "seq.npz", vols, fps=10)
    back = load_sequence(path)
    assert len(back) == 4
    for a, b in zip(vols, back, strict=True):
        np.testing.assert_array_equal(a.occupancy, b.occupancy)
    with pytest.raises(nssjax.InvalidInputError, match="sequence of 4 frames"):
        load_volume(path)
    bad = vols[:1] + [nssjax.Volume(np.zeros((2, 2, 2), bool), 10.0)]
    with pytest.raises(nssjax.InvalidInputError, match="frame 1 has grid"):
        save_sequence(tmp_path / "bad.npz", bad)
    assert not (tmp_path / "bad.npz").exists()


def test_load_errors(tmp_path):
    with pytest.raises(nssjax.DataNotFoundError):
        load_volume(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(nssjax.InvalidInputError, match="not a readable NumPy file"):
        load_volume(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", something=np.zeros(3))
    with pytest.raises(nssjax.InvalidInputError, match="no 'occupancy' array"):
        load_volume(tmp_path / "other.npz")
    np.savez(tmp_path / "floaty.npz", occupancy=np.full((2, 2, 2), 0.5), voxel_size=np.ones(3))
    with pytest.raises(nssjax.InvalidInputError, match="dtype float64"):
        load_volume(tmp_path / "floaty.npz")


def test_save_refuses_missing_folder(tmp_path):
    with pytest.raises(nssjax.InvalidInputError, match="does not exist"):
        save_volume(tmp_path / "nope" / "v.npz", _random_volume())


def test_failed_write_keeps_the_old_file(tmp_path):
    path = save_volume(tmp_path / "v.npz", _random_volume(1))
    before = path.read_bytes()
    with pytest.raises(nssjax.InvalidInputError):
        save_sequence(path, [])
    assert path.read_bytes() == before
