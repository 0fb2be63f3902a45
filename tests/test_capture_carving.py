"""Look-up-table carving in JAX against the NumPy + cv2.projectPoints reference, on a
virtual three-sided rig with exactly rendered silhouettes of the synthetic body."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage as ndi

from nssjax.capture import Carver, CarveSettings, VoxelGrid, carve_reference
from nssjax.errors import InvalidInputError
from nssjax.synth import body_capsules, rest_joints, waving
from nssjax.synth.cameras import render_capsules, render_mesh, render_silhouettes, three_sided_rig

BOUNDS = ((-2000.0, -2000.0, 0.0), (2000.0, 2000.0, 2500.0))  # the paper's 4 x 4 x 2.5 m


@pytest.fixture(scope="module")
def scene():
    rig = three_sided_rig(8, bounds=BOUNDS, dist=(-0.08, 0.01, 0.0005, -0.0005, 0.0))
    grid = VoxelGrid.from_bounds(*BOUNDS, 50.0)
    motion = waving(10)
    bodies = [body_capsules(motion.joints[t]) for t in (0, 4)]
    carver = Carver(rig, grid)
    sils = {
        (0, "center"): render_silhouettes(rig, bodies[0]),
        (0, "any"): render_silhouettes(rig, bodies[0], coverage="any"),
        (1, "center"): render_silhouettes(rig, bodies[1]),
    }
    return rig, grid, bodies, carver, sils


def test_grid_matches_the_paper():
    assert VoxelGrid.from_bounds(*BOUNDS, 50.0).shape == (80, 80, 50)


def test_jax_carve_equals_reference_voxel_for_voxel(scene):
    rig, grid, bodies, carver, sils = scene
    sil = sils[0, "center"]
    # (k=None, the default, is compared on real data in test_capture_realdata.py)
    for settings in (CarveSettings(k=6, min_views=7),):
        c = Carver(rig, grid, settings, lut=carver.lut)
        got = c.carve(sil).occupancy
        ref = carve_reference(rig, grid, sil, settings)
        assert got.sum() > 100
        assert np.array_equal(got, ref), f"{settings}: {np.sum(got != ref)} voxels differ"


def test_batched_frames_equal_single_frames(scene):
    rig, grid, bodies, carver, all_sils = scene
    sils = [all_sils[0, "center"], all_sils[1, "center"]]
    stacked = [np.stack([s[c] for s in sils]) for c in range(len(rig))]
    vols = carver.carve(stacked)
    assert len(vols) == 2
    for s, v in zip(sils, vols, strict=True):
        assert np.array_equal(carver.carve(s).occupancy, v.occupancy)
    assert not np.array_equal(vols[0].occupancy, vols[1].occupancy)


def test_synthetic_rig_recovers_the_body_with_ghosts(scene):
    rig, grid, bodies, carver, sils = scene
    truth = bodies[0].contains(grid.centres()).reshape(grid.shape)
    results = {}
    for coverage in ("center", "any"):
        vol = carver.carve(sils[0, coverage]).occupancy
        recall = np.sum(vol & truth) / truth.sum()
        ghost = int(np.sum(vol & ~truth))
        results[coverage] = (recall, ghost)
        print(f"coverage={coverage}: recall {recall:.4f}, ghost voxels {ghost} "
              f"({ghost / truth.sum():.0%} of the body's {truth.sum()})")
    recall, ghost = results["any"]
    assert recall >= 0.99
    # A visual hull is a superset of the body: ghost volumes between limbs and at the surface.
    assert ghost > 0
    assert results["center"][0] <= recall


def test_outside_view_voxels_follow_min_views():
    rig = three_sided_rig(3, bounds=BOUNDS)
    grid = VoxelGrid.from_bounds((-6000, -6000, 0), (6000, 6000, 2500), 200.0)
    full = [np.ones((c.height, c.width), bool) for c in rig]
    n_seen = Carver(rig, grid).lut.n_seen
    assert n_seen.min() == 0 and n_seen.max() == 3
    for mv in (1, 2, 3):
        occ = Carver(rig, grid, CarveSettings(min_views=mv)).carve(full).occupancy.ravel()
        assert np.array_equal(occ, n_seen >= mv)


def test_mesh_and_capsule_silhouettes_agree():
    rig = three_sided_rig(3, bounds=BOUNDS)
    # a capsule of length 0: a sphere, as a dense triangle mesh
    centre, radius = np.array([100.0, -200.0, 1200.0]), 300.0
    th, ph = np.meshgrid(np.linspace(0, np.pi, 41), np.linspace(0, 2 * np.pi, 81), indexing="ij")
    v = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    v = centre + radius * v
    idx = np.arange(41 * 81).reshape(41, 81)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    from nssjax.synth import Capsules

    sphere = Capsules(centre[None], centre[None], np.array([radius]), np.array([0]), ("ball",))
    quads = np.stack([a, b, d, c], -1).reshape(-1, 4)
    for cam in rig:
        m1, m2 = render_mesh(cam, v, faces), render_capsules(cam, sphere)
        assert np.array_equal(render_mesh(cam, v, quads), m1)
        # fillConvexPoly also fills the pixels its edges touch: a ring about one pixel wide
        # around a ~30 px disc, so IoU ~0.92 while the exact silhouette lies inside.
        iou = np.sum(m1 & m2) / np.sum(m1 | m2)
        assert iou > 0.85
        assert np.sum(m1 & m2) / m2.sum() > 0.99


def test_carving_input_errors(scene):
    rig, grid, bodies, carver, _ = scene
    with pytest.raises(InvalidInputError, match="silhouettes for"):
        carver.carve([np.zeros((240, 320), bool)])
    with pytest.raises(InvalidInputError, match="expected"):
        carver.carve([np.zeros((10, 10), bool)] * len(rig))
    with pytest.raises(InvalidInputError, match="exceeds"):
        Carver(rig, grid, CarveSettings(k=9), lut=carver.lut)
    with pytest.raises(InvalidInputError):
        CarveSettings(k=0)


def test_rest_body_is_one_component(scene):
    rig, grid, _, carver, _ = scene
    body = body_capsules(rest_joints())
    vol = carver.carve(render_silhouettes(rig, body, coverage="any")).occupancy
    lab, n = ndi.label(vol, np.ones((3, 3, 3)))
    sizes = np.bincount(lab.ravel())[1:]
    assert sizes.max() / sizes.sum() > 0.99


def test_windowed_rendering_equals_full_image(scene, monkeypatch):
    import nssjax.synth.cameras as synth_cameras

    rig, _, bodies, _, sils = scene
    full = lambda cam, lo, hi, margin=3: (slice(0, cam.height), slice(0, cam.width))  # noqa: E731
    monkeypatch.setattr(synth_cameras, "_pixel_window", full)
    for coverage in ("center", "any"):
        for c in (0, 5):  # two of the cameras: full-image rendering is slow
            ref = synth_cameras.render_capsules(rig[c], bodies[0], coverage=coverage)
            assert np.array_equal(ref, sils[0, coverage][c])


def test_makehuman_mesh_on_the_virtual_rig(scene, shared_data):
    from nssjax.synth.makehuman import load_makehuman, voxelize_mesh
    from nssjax.synth.voxelize import Grid

    rig, grid, _, carver, _ = scene
    body = load_makehuman(shared_data / "bodymodel" / "makehuman")
    sils = render_silhouettes(rig, (body.vertices, body.triangles))
    vol = carver.carve(sils).occupancy
    truth = voxelize_mesh(
        body.vertices, body.triangles, Grid(tuple(grid.origin), grid.shape, tuple(grid.voxel_size))
    )
    recall = np.sum(vol & truth) / truth.sum()
    ghost = int(np.sum(vol & ~truth))
    print(f"MakeHuman at 50 mm: recall {recall:.4f}, ghost voxels {ghost} (body {truth.sum()})")
    assert recall >= 0.99
    assert 0 < ghost < 2 * truth.sum()
