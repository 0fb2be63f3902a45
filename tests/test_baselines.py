"""Skeletonization baselines (nssjax.baselines) and the shared curve metric (evaluation.score_curve)."""

from __future__ import annotations

import itertools
import sys

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given

import nssjax
import nssjax.synth as S
from nssjax.baselines import (
    CurveGraph,
    MissingDependencyError,
    curve_graph,
    skeletonize_volume,
    teasar_volume,
    voxel_adjacency,
    voxel_curve_graph,
)
from nssjax.evaluation import sample_segments, score_curve, score_skeleton
from nssjax.synth.shapes import segment_distance
from nssjax.synth.skeleton import JOINT_PARENTS, JOINTS, LIMBS

pytest.importorskip("skimage")

VOXEL = 10.0
ORIGIN = np.array([-300.0, 120.0, 45.0])


def _volume(occ) -> nssjax.Volume:
    return nssjax.Volume(np.asarray(occ, dtype=bool), VOXEL, ORIGIN)


def _bar(axis: int, length: int = 30, width: int = 5) -> tuple[nssjax.Volume, np.ndarray, np.ndarray]:
    """A square bar along ``axis``, and its axis as a segment in mm."""
    shape = [width + 4] * 3
    shape[axis] = length + 4
    occ = np.zeros(shape, dtype=bool)
    sl = [slice(2, 2 + width)] * 3
    sl[axis] = slice(2, 2 + length)
    occ[tuple(sl)] = True
    a = np.full(3, 2 + (width - 1) / 2)
    b = a.copy()
    a[axis], b[axis] = 2, 1 + length
    return _volume(occ), ORIGIN + a * VOXEL, ORIGIN + b * VOXEL


def _plus(arm: int = 12, width: int = 5) -> nssjax.Volume:
    n = 2 * arm + width + 4
    occ = np.zeros((n, n, width + 4), dtype=bool)
    lo, hi = arm + 2, arm + 2 + width
    occ[2:-2, lo:hi, 2:-2] = True
    occ[lo:hi, 2:-2, 2:-2] = True
    return _volume(occ)


# -- analytic shapes ---------------------------------------------------------------------------
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_bar_skeleton_is_its_axis(axis):
    vol, a, b = _bar(axis)
    g = skeletonize_volume(vol)
    assert len(g.ends) == 2 and len(g.junctions) == 0 and g.n_components == 1
    assert segment_distance(g.nodes, a[None], b[None]).max() <= VOXEL
    # thinning shortens a bar by at most about its half-width at each end
    assert np.linalg.norm(b - a) - 6 * VOXEL <= g.length_mm <= np.linalg.norm(b - a) + VOXEL


def test_diagonal_bar_skeleton_is_its_axis():
    t = np.linspace(0.0, 1.0, 2000)[:, None]
    a, b = np.array([0.0, 0.0, 0.0]), np.array([300.0, 200.0, 250.0])
    rng = np.random.default_rng(0)
    disc = rng.normal(size=(2000, 3))
    disc -= (disc @ (b - a))[:, None] * (b - a) / np.dot(b - a, b - a)
    disc *= (rng.uniform(0, 1, (2000, 1)) ** 0.5) * 25.0 / np.linalg.norm(disc, axis=1, keepdims=True)
    pts = np.concatenate([a + t * (b - a) + disc[rng.permutation(2000)] for _ in range(8)])
    vol = nssjax.Volume.from_points(pts, VOXEL)
    g = skeletonize_volume(vol)
    assert len(g.ends) == 2 and len(g.junctions) == 0
    assert segment_distance(g.nodes, a[None], b[None]).max() <= VOXEL


def test_plus_has_one_junction_and_four_ends():
    g = skeletonize_volume(_plus())
    assert len(g.junctions) == 1 and len(g.ends) == 4, g
    assert g.degree[g.junctions[0]] == 4
    centre = ORIGIN + (np.array(_plus().shape) - 1) / 2 * VOXEL
    assert np.linalg.norm(g.nodes[g.junctions[0]] - centre) <= VOXEL


def test_thin_crossing_is_one_junction():
    """Voxels next to a one-voxel crossing are 26-adjacent to each other: they are one junction."""
    ijk = [(i, 5, 0) for i in range(11)] + [(5, j, 0) for j in range(11) if j != 5]
    g = voxel_curve_graph(np.array(ijk), VOXEL, ORIGIN)
    assert len(g.junctions) == 1 and len(g.ends) == 4 and len(g.branches()) == 4
    np.testing.assert_allclose(g.nodes[g.junctions[0]], ORIGIN + np.array([5, 5, 0]) * VOXEL)


def test_kimimaro_bar_and_plus():
    pytest.importorskip("kimimaro")
    vol, a, b = _bar(0)
    g = teasar_volume(vol)
    assert len(g.ends) == 2 and len(g.junctions) == 0
    # TEASAR's paths run to the farthest voxels, the bar's corners: on the axis away from the ends
    along = (g.nodes - a) @ (b - a) / np.linalg.norm(b - a)
    inner = (along > 3 * VOXEL) & (along < np.linalg.norm(b - a) - 3 * VOXEL)
    assert segment_distance(g.nodes[inner], a[None], b[None]).max() <= VOXEL
    assert segment_distance(g.nodes, a[None], b[None]).max() <= 3 * VOXEL
    g = teasar_volume(_plus(), const_voxels=2.0)
    assert len(g.ends) == 4 and g.n_components == 1, g


# -- graph construction against a brute-force reference ----------------------------------------
def _brute_graph(ijk: np.ndarray, vs: float, origin: np.ndarray) -> tuple[set, set]:
    m = len(ijk)
    adj = [[j for j in range(m) if j != i and np.abs(ijk[i] - ijk[j]).max() == 1] for i in range(m)]
    junction = [len(x) >= 3 for x in adj]
    cluster = list(range(m))
    for i in range(m):  # flood fill over junction voxels
        if junction[i] and cluster[i] == i:
            stack = [i]
            while stack:
                u = stack.pop()
                for v in adj[u]:
                    if junction[v] and cluster[v] != i:
                        cluster[v] = i
                        stack.append(v)
    pos = {c: tuple(np.round(origin + ijk[[k for k in range(m) if cluster[k] == c]].mean(0) * vs, 6)) for c in cluster}
    edges = {frozenset((pos[cluster[i]], pos[j])) for i in range(m) for j in [cluster[k] for k in adj[i]]}
    return set(pos.values()), {e for e in edges if len(e) == 2}


voxel_sets = st.sets(st.tuples(st.integers(0, 5), st.integers(0, 5), st.integers(0, 3)), min_size=1, max_size=40)


@given(voxel_sets)
def test_voxel_graph_matches_brute_force(voxels):
    ijk = np.array(sorted(voxels), dtype=np.int64)
    pairs = {(i, j) for i, j in itertools.combinations(range(len(ijk)), 2) if np.abs(ijk[i] - ijk[j]).max() == 1}
    assert set(map(tuple, voxel_adjacency(ijk).tolist())) == pairs
    g = voxel_curve_graph(ijk, VOXEL, ORIGIN)
    nodes, edges = _brute_graph(ijk, VOXEL, ORIGIN)
    got_nodes = [tuple(np.round(p, 6)) for p in g.nodes]
    assert sorted(got_nodes) == sorted(nodes)
    assert {frozenset((got_nodes[a], got_nodes[b])) for a, b in g.edges.tolist()} == edges


def test_branches_cover_every_edge_once():
    ijk = np.array(
        [(i, 5, 0) for i in range(11)] + [(5, j, 0) for j in range(6, 11)] + [(20 + i, 0, 0) for i in range(3)]
    )
    ring = [(30, 0, 0), (31, 1, 0), (30, 2, 0), (29, 1, 0)]  # a cycle of degree-2 voxels
    g = voxel_curve_graph(np.concatenate([ijk, np.array(ring)]), VOXEL, ORIGIN)
    steps = [frozenset(p) for br in g.branches() for p in zip(br[:-1], br[1:], strict=True)]
    assert len(steps) == len(set(steps)) == len(g.edges)
    assert g.n_components == 3


# -- pruning ------------------------------------------------------------------------------------
def test_pruning_removes_short_spurs_and_keeps_long_branches():
    line = [(i, 20, 0) for i in range(31)]
    spur = [(10, 20 + j, 0) for j in range(1, 3)]  # 2 voxels
    branch = [(20, 20 - j, 0) for j in range(1, 9)]  # 8 voxels
    ijk = np.array(line + spur + branch)
    full = voxel_curve_graph(ijk, VOXEL, ORIGIN)
    assert len(full.ends) == 4 and len(full.junctions) == 2
    for min_voxels in (3.5, 6.0):
        g = voxel_curve_graph(ijk, VOXEL, ORIGIN, min_spur_mm=min_voxels * VOXEL)
        assert len(g.ends) == 3 and len(g.junctions) == 1, (min_voxels, g)
        assert g.warnings
        tip = ORIGIN + np.array([20, 12, 0]) * VOXEL
        assert np.min(np.linalg.norm(g.nodes - tip, axis=1)) < 1e-9  # the long branch's tip is kept
        assert np.min(np.linalg.norm(g.nodes - (ORIGIN + np.array([10, 22, 0]) * VOXEL), axis=1)) > VOXEL
    assert voxel_curve_graph(ijk, VOXEL, ORIGIN, min_spur_mm=1.5 * VOXEL).n_nodes == full.n_nodes


def test_pruning_is_shortest_first():
    """Three arms of 10, 30, 50 mm: pruning at 40 mm removes the 10 mm arm; the other two are then
    one branch from end to end, no longer a spur, and stay."""
    arms = [np.arange(1, n + 1)[:, None] * d for n, d in ((10, [1, 0, 0]), (30, [0, 1, 0]), (50, [0, 0, 1]))]
    nodes = np.concatenate([np.zeros((1, 3))] + arms).astype(float)
    edges, start = [], 1
    for arm in arms:
        edges += [(0, start)] + [(start + k, start + k + 1) for k in range(len(arm) - 1)]
        start += len(arm)
    assert len(curve_graph(nodes, edges).ends) == 3
    for cut in (20.0, 40.0):
        g = curve_graph(nodes, edges, min_spur_mm=cut)
        assert len(g.ends) == 2 and len(g.junctions) == 0 and g.length_mm == pytest.approx(80.0)
    with pytest.raises(nssjax.InvalidInputError, match="min_spur_mm"):
        curve_graph(nodes, edges, min_spur_mm=-1.0)


def test_body_skeleton_has_five_ends():
    frame = S.synthesize(S.waving(), 50.0, frames=[20]).frames[0]
    g = skeletonize_volume(frame.volume)
    assert len(g.ends) == 5 and g.n_components == 1
    assert isinstance(g, CurveGraph)


# -- the curve metric ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def frame():
    return S.synthesize(S.jumping_jacks(), 25.0, frames=[7]).frames[0]


def test_metric_on_the_true_bones(frame):
    edges = [(JOINTS.index(p), JOINTS.index(j)) for j, p in JOINT_PARENTS.items() if p is not None]
    s = score_curve(frame.joints, edges, frame)
    assert s.curve_to_bone_mm < 1e-9 and s.curve_to_bone_median_mm < 1e-9
    assert s.coverage == (1.0,) * len(LIMBS) and s.all_covered and s.limbs_covered == 5
    assert s.tolerance_mm == 50.0


def test_metric_on_a_partial_curve(frame):
    """The left arm's bones alone: it covers the left arm only, and lies on the bones."""
    chain = [JOINTS.index(j) for j in LIMBS[1].joints]
    s = score_curve(frame.joints, list(zip(chain[:-1], chain[1:], strict=True)), frame, tolerance_mm=10.0)
    assert s.curve_to_bone_mm < 1e-9
    assert s.limb_coverage("l_arm") == 1.0 and s.limbs_covered == 1
    far = frame.joints.max(axis=0) + 1000.0
    s = score_curve(far[None], np.zeros((0, 2), int), frame)
    assert s.coverage == (0.0,) * 5
    bones = [(frame.joint(p), frame.joint(j)) for j, p in JOINT_PARENTS.items() if p is not None]
    a, b = map(np.array, zip(*bones, strict=True))
    assert s.curve_to_bone_mm == pytest.approx(segment_distance(far[None], a, b).min())


def test_sample_segments_weights_are_lengths():
    a = np.array([[0.0, 0, 0], [1, 1, 1]])
    b = np.array([[10.0, 0, 0], [1, 1, 1]])
    p, w = sample_segments(a, b, 3.0)
    assert len(p) == 5 and w.sum() == pytest.approx(10.0)
    np.testing.assert_allclose(p[:4, 0], [1.25, 3.75, 6.25, 8.75])


def test_score_curve_agrees_with_score_skeleton():
    frame = S.synthesize(S.standing(), 50.0).frames[0]
    res = nssjax.run(frame.volume)
    ref = score_skeleton(res.skeleton, frame, res.embedding.point_indices)
    s = score_curve(res.skeleton.euclidean, res.skeleton.edges(), frame)
    assert s.node_to_bone_mm == pytest.approx(ref.curve_to_bone_mm, rel=1e-12)
    assert s.all_covered


# -- errors -------------------------------------------------------------------------------------
def test_empty_volume_is_nssjax_error():
    vol = _volume(np.zeros((4, 4, 4)))
    with pytest.raises(nssjax.EmptyVolumeError):
        skeletonize_volume(vol)
    with pytest.raises(nssjax.EmptyVolumeError):
        teasar_volume(vol)


def test_missing_scikit_image_is_nssjax_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "skimage.morphology", None)
    with pytest.raises(MissingDependencyError, match="scikit-image"):
        skeletonize_volume(_bar(0)[0])
