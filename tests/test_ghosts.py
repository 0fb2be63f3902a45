"""The ghost-limb test (nssjax.skeleton.ghosts): exclusivity on hand-built projections with known
answers, the greedy removal, and end to end on a body carved by a 4-camera rig against the
voxelized body's truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

import nssjax
import nssjax.synth as S
from nssjax.capture import Carver, VoxelGrid
from nssjax.errors import InvalidInputError
from nssjax.skeleton.ghosts import find_ghost_limbs, limb_exclusivity


def _blob(centre, n=30, spread=6.0, seed=0):
    rng = np.random.default_rng(seed)
    return np.asarray(centre, float) + rng.uniform(-spread, spread, (n, 2))


def _scene(positions: dict[int, list]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """uv (C, N, 2), radius (C, N), labels (N,) from per label a list of one 2-D centre per camera."""
    uv, labels = [], []
    for lab, centres in positions.items():
        blobs = [_blob(c, seed=int(c[0]) * 1000 + int(c[1])) for c in centres]  # same place, same voxels
        uv.append(np.stack(blobs))
        labels.append(np.full(len(blobs[0]), lab))
    uv = np.concatenate(uv, axis=1)
    return uv, np.full(uv.shape[:2], 2.0), np.concatenate(labels)


def test_exclusivity_of_parts_seen_apart_and_hidden():
    # trunk (-1) at the origin in both cameras; limb 0 apart from it in both; limb 1 on the
    # trunk in camera 0 and apart in camera 1; limb 2 on the trunk in both
    uv, rad, lab = _scene({-1: [(0, 0), (0, 0)], 0: [(100, 0), (0, 100)], 1: [(0, 0), (100, 100)], 2: [(0, 0), (0, 0)]})
    ex = limb_exclusivity(uv, rad, lab, 3)
    assert ex.shape == (2, 3)
    np.testing.assert_allclose(ex[:, 0], 1.0)
    assert ex[0, 1] == 0.0 and ex[1, 1] == 1.0
    assert ex.max(axis=0)[2] == 0.0
    report = find_ghost_limbs(uv, rad, lab, 3, 0.4)
    assert report.removed == (2,)


def test_two_parts_hiding_each_other_lose_only_one():
    # limbs 0 and 1 coincide in every camera and nothing else covers them: either explains the
    # other's view, so exactly one of them is a ghost; once it is removed the other is exclusive
    uv, rad, lab = _scene({-1: [(0, 0), (0, 0)], 0: [(80, 0), (0, 80)], 1: [(80, 0), (0, 80)]})
    ex = limb_exclusivity(uv, rad, lab, 2).max(axis=0)
    assert ex.max() == 0.0  # each alone looks like a ghost
    report = find_ghost_limbs(uv, rad, lab, 2, 0.4)
    assert len(report.removed) == 1


@settings(deadline=None, max_examples=25)
@given(st.integers(0, 2**31 - 1), st.integers(1, 4))
def test_exclusivity_is_a_share_and_removal_only_raises_it(seed, n_limbs):
    rng = np.random.default_rng(seed)
    C, N = 3, 120
    uv = rng.uniform(0, 60, (C, N, 2))
    rad = rng.uniform(0.5, 3.0, (C, N))
    lab = rng.integers(-1, n_limbs, N)
    ex = limb_exclusivity(uv, rad, lab, n_limbs)
    assert np.all((ex >= 0) & (ex <= 1))
    keep = lab != 0
    ex2 = limb_exclusivity(uv, rad, lab, n_limbs, keep=keep)
    assert np.all(ex2[:, 1:] >= ex[:, 1:] - 1e-12)  # removing a part never hides the others more
    assert np.all(ex2[:, 0] == 0)


def test_bad_arguments():
    with pytest.raises(InvalidInputError, match="uv"):
        limb_exclusivity(np.zeros((2, 5)), np.zeros((2, 5)), np.zeros(5, int), 1)
    with pytest.raises(InvalidInputError, match="threshold"):
        find_ghost_limbs(np.zeros((1, 3, 2)), np.ones((1, 3)), np.zeros(3, int), 1, 1.5)
    with pytest.raises(InvalidInputError, match="ghost_threshold"):
        nssjax.Config(ghost_threshold=-0.1)


def _carved_clip(bvh: Path, n_frames: int, voxel: float = 25.0):
    """Direct frames of the capsule body on a clip, and the same frames carved from a 4-camera
    ring rig (``synth.ring_rig``: the shared recording's layout) on the direct grid grown by 300 mm."""
    motion = S.bvh_motion(bvh, fps=10.0, max_frames=n_frames)
    seq = S.synthesize(motion, voxel)
    v0 = seq.frames[0].volume
    lo = np.min([f.volume.origin for f in seq.frames], axis=0)
    rig = S.ring_rig(np.r_[lo[:2] + (np.array(v0.shape[:2]) - 1) * v0.voxel_size[:2] / 2, 900.0], 4)
    k = int(np.ceil(300.0 / voxel))
    floor = int(np.floor(v0.origin[2] / voxel))
    grid = VoxelGrid((v0.shape[0] + 2 * k, v0.shape[1] + 2 * k, v0.shape[2] + k + floor), v0.voxel_size,
                     v0.origin - np.array([k, k, floor]) * voxel)  # fmt: skip
    sils = [S.render_silhouettes(rig, f.capsules) for f in seq.frames]
    vols = Carver(rig, grid).carve([np.stack([s[c] for s in sils]) for c in range(len(rig))])
    return seq, vols, rig


@pytest.mark.slow
def test_ghost_limbs_of_a_four_camera_hull_are_removed(shared_data):
    """Capsule body on CMU 10_01 at 25 mm, carved by 4 cameras around it: the first curves have
    ghost limbs (most of their voxels more than a voxel from the body); the test removes limbs
    that are ghosts and no limb of the body."""
    seq, vols, rig = _carved_clip(shared_data / "bvh" / "10_01.bvh", n_frames=4)
    n_ghosts = n_removed = 0
    for t, v in enumerate(vols):
        first = nssjax.run(v, nssjax.Config(retry_topology=False), throw=False)
        res = nssjax.run(v, throw=False, cameras=rig)
        if first.skeleton is None or not first.skeleton.limbs:
            continue
        cur = first.skeleton
        pts = v.points()[first.embedding.point_indices]
        body = seq.frames[t].volume.points()
        near = cKDTree(body).query(pts)[0] <= 1.01 * np.sqrt(3) * 25.0
        labels = np.asarray(cur.branch)[np.asarray(cur.point_node)]
        ghost = np.array([np.mean(~near[labels == k]) > 0.5 for k in range(cur.n_limbs)])
        removed = np.zeros(cur.n_limbs, bool)
        removed[list(res.ghosts.removed)] = True
        assert not np.any(removed & ~ghost), f"frame {t}: a limb of the body was removed"
        n_ghosts += int(ghost.sum())
        n_removed += int((removed & ghost).sum())
        if removed.any():
            assert res.volume.n_occupied < v.n_occupied and res.n_limbs < cur.n_limbs
    assert n_ghosts >= 1, "no frame of the clip had a ghost limb: the test checked nothing"
    assert n_removed >= 0.5 * n_ghosts, f"{n_removed} of {n_ghosts} ghost limbs removed"
