"""Nonlinear spherical shells: the pieces against brute-force references, analytic shapes,
and the synthetic bodies' ground truth."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import nssjax
import nssjax.synth as S
from nssjax.evaluation import score_skeleton
from nssjax.skeleton import (
    clusters_within_shells,
    shell_partition,
    shepard,
    shepard_reference,
    sweep_and_prune_pairs,
)
from nssjax.skeleton.tree import ShellTree
from nssjax.synth.bvh_body import bvh_motion

points = arrays(np.float64, st.tuples(st.integers(2, 60), st.just(3)), elements=st.floats(-100, 100))


@given(points, st.integers(2, 30), st.sampled_from(["equal_width", "equal_count"]))
def test_shells_partition_the_points(Y, n_shells, rule):
    sh = shell_partition(Y, n_shells, rule)
    assert sh.index.min() >= 0 and sh.index.max() < n_shells
    np.testing.assert_allclose(sh.radius, np.linalg.norm(Y - Y.mean(0), axis=1))
    lo, hi = sh.edges[sh.index], sh.edges[sh.index + 1]
    assert np.all((sh.radius >= lo - 1e-9) & (sh.radius <= hi + 1e-9))
    assert np.all(np.diff(sh.edges) >= 0)


@given(points, st.floats(0.5, 40))
def test_sweep_and_prune_equals_brute_force(Y, h):
    ours = {tuple(p) for p in sweep_and_prune_pairs(Y, h)}
    brute = {
        (i, j) for i, j in itertools.combinations(range(len(Y)), 2) if np.all(np.abs(Y[i] - Y[j]) < 2 * h)
    }
    assert ours == brute


@given(st.integers(1, 5), st.integers(2, 40), st.data())
def test_clusters_are_components_within_shells(n_shells, n, data):
    shell = np.array(data.draw(st.lists(st.integers(0, n_shells - 1), min_size=n, max_size=n)))
    pairs = np.array(data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=60)))
    pairs = pairs.reshape(-1, 2)
    cluster, cshell = clusters_within_shells(shell, pairs)
    assert np.array_equal(cshell[cluster], shell)
    # points joined by a same-shell pair share a cluster
    for a, b in pairs:
        if shell[a] == shell[b]:
            assert cluster[a] == cluster[b]
    # union-find reference
    parent = list(range(n))

    def find(x):
        while parent[x] != x:
            x = parent[x]
        return x

    for a, b in pairs:
        if shell[a] == shell[b]:
            parent[find(a)] = find(b)
    assert len({find(i) for i in range(n)}) == len(cshell)
    assert np.all(np.diff(cshell) >= 0)  # ids ordered by shell


@given(arrays(np.float64, st.tuples(st.integers(1, 40), st.just(3)), elements=st.floats(-50, 50)),
       st.floats(1.0, 4.0), st.sampled_from([1, 4, 16]))  # fmt: skip
def test_shepard_matches_reference_and_is_exact_at_data(Yd, power, k):
    # points on a 0.1 mm lattice: distinct points stay distinct in float32 (k is a static
    # argument: a few values keep the compilations few)
    Yd = np.round(Yd, 1)
    Yd = np.unique(Yd, axis=0)
    rng = np.random.default_rng(len(Yd))
    Xd = rng.normal(size=(len(Yd), 3)) * 100
    q = np.vstack([Yd[:3], rng.normal(size=(5, 3)) * 30])
    ours = np.asarray(shepard(q, Yd, Xd, power=power, k=k, dtype=jnp.float64))
    ref = shepard_reference(q, Yd, Xd, power=power, k=k)
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ours[: min(3, len(Yd))], Xd[: min(3, len(Yd))], atol=1e-9)
    # float32 (the default) agrees to single precision
    f32 = np.asarray(shepard(q, Yd, Xd, power=power, k=k))
    assert f32.dtype == np.float32
    np.testing.assert_allclose(f32, ref, rtol=1e-4, atol=1e-2)


def _star(k: int, voxel: float = 25.0) -> nssjax.Volume:
    """A ball with k straight arms along directions spread over the sphere (Fibonacci)."""
    i = np.arange(k) + 0.5
    phi = np.arccos(1 - 2 * i / k)
    theta = np.pi * (1 + 5**0.5) * i
    dirs = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    a = np.vstack([np.zeros((1, 3)), dirs * 120.0])
    b = np.vstack([np.zeros((1, 3)), dirs * 700.0])
    r = np.concatenate([[160.0], np.full(k, 55.0)])
    caps = S.Capsules(a, b, r, np.arange(k + 1), tuple(f"p{j}" for j in range(k + 1)))
    return S.voxelize_capsules(caps, voxel)[0]


@pytest.mark.parametrize("k", [3, 4, 5, 6, 7])
def test_star_with_k_arms_gives_k_limbs(k):
    res = nssjax.run(_star(k))
    assert res.status is nssjax.Status.OK
    assert res.n_limbs == k
    assert len(res.skeleton.branching) == 1


def test_max_limbs_prunes_the_smallest_side_branch():
    """A star's five long arms and one short stub (a carving ghost's size): ``max_limbs=5``
    merges the stub, the smallest side branch, and keeps the five arms; a stub larger than
    ``max_pruned_fraction`` of the voxels is kept."""
    k, voxel = 5, 25.0
    i = np.arange(k) + 0.5
    phi, theta = np.arccos(1 - 2 * i / k), np.pi * (1 + 5**0.5) * i
    dirs = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    stub = (dirs[0] + dirs[1]) / np.linalg.norm(dirs[0] + dirs[1])
    a = np.vstack([np.zeros((1, 3)), dirs * 120.0, stub * 120.0])
    b = np.vstack([np.zeros((1, 3)), dirs * 700.0, stub * 420.0])
    caps = S.Capsules(a, b, np.r_[160.0, np.full(k, 55.0), 35.0], np.arange(k + 2), tuple("abcdefg"))
    vol = S.voxelize_capsules(caps, voxel)[0]

    def tips_to_arm_ends(nss):
        res = nssjax.run(vol, nssjax.Config(nss=nss))
        sk = res.skeleton
        ends = dirs * (700.0 + 55.0)
        return res, [float(np.linalg.norm(ends - sk.euclidean[limb.nodes[-1]], axis=1).min()) for limb in sk.limbs]

    res, d = tips_to_arm_ends(nssjax.NSSConfig())
    assert res.n_limbs == 6 and max(d) > 400.0  # the stub is a limb of its own
    res, d = tips_to_arm_ends(nssjax.NSSConfig(max_limbs=5))
    assert res.n_limbs == 5 and max(d) < 2 * voxel  # every limb left ends at an arm's end
    assert any("pruned 1 extra branch" in w for w in res.warnings)
    res, _ = tips_to_arm_ends(nssjax.NSSConfig(max_limbs=5, max_pruned_fraction=0.002))  # the stub holds ~1.5%
    assert res.n_limbs == 6 and not any("pruned" in w for w in res.warnings)


def _tree(chains) -> tuple[ShellTree, list[str]]:
    """A ShellTree from chains ``(parent name, [(name, (x, y, z)), ...])`` with the root ``r`` at
    the origin; a node's shell is its rounded distance from the root; 10 points each, 40 for
    the trunk's (r, u*, c*, d* and the capitals: wider)."""
    names, pos, parent = ["r"], [np.zeros(3)], [-1]
    for top, nodes in chains:
        prev = names.index(top)
        for name, xyz in nodes:
            names.append(name)
            pos.append(np.asarray(xyz, float))
            parent.append(prev)
            prev = len(names) - 1
    pos = np.array(pos)
    shell = np.rint(np.linalg.norm(pos, axis=1)).astype(np.int64)
    sizes = [40 if (n[0].isupper() or n == "r" or n[0] in "ucd") else 10 for n in names]
    return ShellTree(pos, shell, np.array(parent), np.repeat(np.arange(len(names)), sizes), None), names


def test_refine_tree_limits_limbs_and_branching_nodes():
    """A human-like tree whose head leaves the trunk below the arms (three branching nodes) and
    with a one-node stub at the arms: ``max_limbs`` prunes the stub, ``max_branching`` merges
    the two branching nodes joined by the shortest trunk (head's and arms', 3 apart; the
    pelvis is 4 below the head's)."""
    from nssjax.skeleton.prune import refine_tree

    arm = lambda s: [(f"a{s}{k}", (s * k, 0, 5)) for k in range(1, 6)]  # noqa: E731
    leg = lambda s: [(f"l{s}{k}", (0.3 * s, 0, -2 - k)) for k in range(1, 7)]  # noqa: E731
    chains = [
        ("r", [("u1", (0, 0, 1)), ("H", (0, 0, 2))]),
        ("H", [("h1", (0, 0.3, 3)), ("h2", (0, 0.3, 4))]),
        ("H", [("c3", (0, 0, 3)), ("c4", (0, 0, 4)), ("A", (0, 0, 5))]),
        ("A", arm(1)), ("A", arm(-1)),
        ("A", [("g", (0, 2.0, 6.8))]),  # the stub
        ("r", [("d1", (0, 0, -1)), ("P", (0, 0, -2))]),
        ("P", leg(1)), ("P", leg(-1)),
    ]  # fmt: skip
    tree, names = _tree(chains)

    def per_node(max_limbs=None, max_branching=None):
        t, _, branching, limbs = refine_tree(tree, max_limbs=max_limbs, max_branching=max_branching)
        return sorted(sum(limb[0] == b for limb in limbs) for b in branching), len(limbs), t.warnings

    assert per_node()[:2] == ([1, 2, 3], 6)  # head alone; arms and the stub; legs
    counts, n, warns = per_node(max_limbs=5)
    assert (counts, n) == ([1, 2, 2], 5) and any("pruned 1 extra branch" in w for w in warns)
    counts, n, warns = per_node(max_limbs=5, max_branching=2)
    assert (counts, n) == ([2, 3], 5) and any("merged 1 branching node" in w for w in warns)
    t, _, branching, limbs = refine_tree(tree, max_limbs=5, max_branching=2)
    chest = next(b for b in branching if sum(limb[0] == b for limb in limbs) == 3)
    assert chest == names.index("H")  # the arms' node went into the head's, not the pelvis
    # only a node and its nearest branching ancestor merge: chest and pelvis lie on either side
    # of the root, and stay two
    assert per_node(max_limbs=5, max_branching=1)[0] == [2, 3]


def test_limbs_leave_the_hub_through_the_voxel_junction():
    k, voxel = 5, 50.0
    res = nssjax.run(_star(k, voxel))
    sk = res.skeleton
    hub = sk.euclidean[sk.branching[0]]
    P, E = sk.polyline()
    assert len(P) == sk.n_nodes + k and len(E) == len(sk.parent) - 1 + k  # one via point per limb
    for limb in sk.limbs:
        first = sk.euclidean[limb.nodes[0]]
        (j,) = sk.via[limb.nodes[0]]
        axis = (first - hub) / np.linalg.norm(first - hub)
        off = (j - hub) - ((j - hub) @ axis) * axis
        assert np.linalg.norm(off) <= 1.5 * voxel  # on the arm, where it leaves the hub sphere
        assert 0.0 < (j - hub) @ axis < np.linalg.norm(first - hub)
        assert 100.0 <= np.linalg.norm(j - hub) <= 320.0  # the hub's radius is 160 mm


def test_straight_capsule_is_one_curve():
    caps = S.Capsules(np.array([[0.0, 0, 0]]), np.array([[900.0, 300, 0]]), [70.0], [0], ("rod",))
    res = nssjax.run(S.voxelize_capsules(caps, 25.0)[0])
    assert res.status is nssjax.Status.SINGLE_CURVE
    assert res.n_limbs == 0 and res.skeleton.branching == ()
    # the curve follows the rod's axis
    E = res.skeleton.euclidean
    d = S.segment_distance(E, caps.a, caps.b)[:, 0]
    assert d.max() < 1.5 * 25.0  # the end nodes sit in the rounded caps
    assert np.ptp(E @ (caps.b[0] - caps.a[0]) / np.linalg.norm(caps.b[0] - caps.a[0])) > 0.7 * 949


def test_sphere_has_no_limbs():
    caps = S.Capsules(np.zeros((1, 3)), np.zeros((1, 3)), [300.0], [0], ("ball",))
    res = nssjax.run(S.voxelize_capsules(caps, 25.0)[0])
    assert res.status is nssjax.Status.NO_LIMBS
    assert res.n_limbs == 0 and "no elongated parts" in res.status.message


def test_fused_limbs_are_found_as_one_and_reported():
    """Two arms of a star pressed together along their length are one limb to NSS."""
    d1 = np.array([1.0, 0.0, 0.0])
    d2 = np.array([np.cos(0.16), np.sin(0.16), 0.0])  # 100 mm apart at 620 mm: touching arms
    dirs = np.stack([d1, d2, [-1.0, 0, 0], [0, 0, 1.0], [0, 0, -1.0]])
    a = np.vstack([np.zeros((1, 3)), dirs * 120.0])
    b = np.vstack([np.zeros((1, 3)), dirs * 700.0])
    caps = S.Capsules(a, b, np.r_[160.0, np.full(5, 55.0)], np.arange(6), tuple("abcdef"))
    res = nssjax.run(S.voxelize_capsules(caps, 25.0)[0])
    assert res.status is nssjax.Status.OK
    assert res.n_limbs == 4  # five arms, two of them fused
    assert "4 limb(s)" in res.summary()
    # and a body with its arms at its sides: no crash, a result that says what it found
    fused = S.synthesize_frame(S.standing(arm_abduction_deg=0.0).joints[0], 25.0)
    assert not fused.separable
    res = nssjax.run(fused.volume)
    assert res.skeleton is not None and f"{res.n_limbs} limb(s)" in res.summary()


def test_two_bodies_keep_the_largest_and_warn():
    one = S.synthesize_frame(S.standing().joints[0], 50.0)
    occ = one.volume.occupancy
    big = np.zeros((occ.shape[0] * 2 + 3, occ.shape[1], occ.shape[2]), bool)
    big[: occ.shape[0]] = occ
    small = S.synthesize_frame(S.standing(prop=S.Proportions(height_mm=1200)).joints[0], 50.0).volume.occupancy
    big[occ.shape[0] + 3 : occ.shape[0] + 3 + small.shape[0], : small.shape[1], : small.shape[2]] = small
    res = nssjax.run(nssjax.Volume(big, 50.0))
    assert res.status is nssjax.Status.OK and res.n_limbs == 5
    assert any("connected components" in w for w in res.warnings)
    with pytest.raises(nssjax.DisconnectedVolumeError):
        nssjax.run(nssjax.Volume(big, 50.0), nssjax.Config(components="raise"))


def test_too_few_voxels_raise_or_report():
    occ = np.zeros((10, 10, 10), bool)
    occ[2:5, 2:5, 2:6] = True  # 36 voxels
    vol = nssjax.Volume(occ, 25.0)
    with pytest.raises(nssjax.EmptyVolumeError, match="at least 50"):
        nssjax.run(vol)
    res = nssjax.run(vol, throw=False)
    assert res.status is nssjax.Status.FAILED and "36 occupied voxel" in res.error
    with pytest.raises(nssjax.InvalidInputError, match="nssjax.Volume"):
        nssjax.run(np.ones((5, 5, 5), bool))


def _check_frame(frame, voxel, cfg=None):
    res = nssjax.run(frame.volume, cfg)
    score = score_skeleton(res.skeleton, frame, res.embedding.point_indices)
    return res, score


@pytest.mark.parametrize("voxel", [50.0, 25.0])
@pytest.mark.parametrize("motion", ["standing", "waving", "walking", "jumping_jacks"])
def test_procedural_motions_give_five_limbs_on_the_body(motion, voxel):
    m = S.PROCEDURAL_MOTIONS[motion]()
    seq = S.synthesize(m, voxel, frames=range(0, m.n_frames, 10))
    for t, frame in enumerate(seq.frames):
        assert frame.separable
        res, score = _check_frame(frame, voxel)
        assert score.topology_ok, (t, score.n_limbs, score.n_branching, res.warnings)
        assert not score.unmatched_truth
        for limb in score.limbs:
            assert limb.inside_fraction >= 0.9, (t, limb)
            assert limb.end_error_mm <= 2 * voxel, (t, limb)


BVH = ["131_01.bvh", "fair1_wave_hello.bvh", "fair1_jumping.bvh", "fair1_zombie.bvh", "10_01.bvh"]


@pytest.mark.parametrize("voxel", [50.0, 25.0])
def test_bvh_clips_separable_frames(shared_data, voxel):
    """Every 10th frame of every clip: topology on every separable frame; limbs inside their
    body part and ending within 2 voxels of the extremity on at least 95% of the limbs
    (experiments/eval_skeleton.py reports every frame)."""
    n_frames = n_limbs = inside_ok = end_ok = 0
    for name in BVH:
        m = bvh_motion(shared_data / "bvh" / name, fps=10.0)
        seq = S.synthesize(m, voxel, frames=range(0, m.n_frames, 10))
        for t, frame in enumerate(seq.frames):
            if not frame.separable:
                continue
            res, score = _check_frame(frame, voxel)
            assert score.topology_ok, (name, 10 * t, score.n_limbs, score.n_branching)
            n_frames += 1
            n_limbs += len(score.limbs)
            inside_ok += sum(s.inside_fraction >= 0.9 for s in score.limbs)
            end_ok += sum(s.end_error_mm <= 2 * voxel for s in score.limbs)
    assert n_frames >= 30
    assert inside_ok >= 0.95 * n_limbs and end_ok >= 0.95 * n_limbs, (inside_ok, end_ok, n_limbs)


def test_float64_pipeline_agrees_with_float32():
    vol = S.demo_volume(50.0)
    a = nssjax.run(vol)
    b = nssjax.run(vol, nssjax.Config(dtype="float64"))
    assert a.n_limbs == b.n_limbs == 5
    assert b.embedding.coords.dtype == np.float64
    tips = lambda r: np.sort(r.skeleton.euclidean[r.skeleton.tips], axis=0)  # noqa: E731
    np.testing.assert_allclose(tips(a), tips(b), atol=30.0)


def test_config_validation():
    bad = [
        (nssjax.Config, {"connectivity": 7}, "connectivity"),
        (nssjax.NSSConfig, {"n_shells": 1}, "n_shells"),
        (nssjax.NSSConfig, {"clustering": "kmeans"}, "clustering"),
        *((nssjax.NSSConfig, {"max_limbs": v}, "max_limbs") for v in (0, 2.5, True, "5")),
        (nssjax.NSSConfig, {"max_branching": 0}, "max_branching"),
        (nssjax.NSSConfig, {"max_pruned_fraction": 1.0}, "max_pruned_fraction"),
        (nssjax.Config, {"retry_topology": "yes"}, "retry_topology"),
    ]
    for make, kwargs, match in bad:
        with pytest.raises(nssjax.InvalidInputError, match=match):
            make(**kwargs)
