"""Filling frames without a posture by fitting the sequence's model (``nssjax.sequence.fit``)."""

from __future__ import annotations

import numpy as np
import pytest
from test_refine import _angles_deg, _model, _pose, _voxels

from nssjax.kinematics.model import forward_kinematics, locals_from_globals
from nssjax.kinematics.rotations import rotvec_to_matrix
from nssjax.refine import RefineConfig, fit_poses
from nssjax.sequence.fit import fit_filled, fit_score, reaimed
from nssjax.sequence.motion import Fill, FramePoses

VOXEL = 25.0
ARM2 = (4, 5)


def _raised(G: np.ndarray) -> np.ndarray:
    """The pose with arm 2 raised out sideways, 45 degrees above the horizontal, elbow straight."""
    G2 = G.copy()
    for b in ARM2:  # the axis (column 2) along (1, 0, 1) / sqrt(2): 45 degrees about y from straight up
        G2[b] = rotvec_to_matrix(np.array([0.0, np.radians(45.0), 0.0]))
    return G2


@pytest.fixture(scope="module")
def frames():
    model, (root, G) = _model(), _pose(None)
    Gr = _raised(G)
    seg = np.asarray(forward_kinematics(model, root, Gr))
    assert seg[5, 1, 0] > seg[4, 0, 0] + 300 and seg[5, 1, 2] > seg[4, 0, 2] + 300  # out and up
    return model, root, G, Gr, _voxels(model, root, Gr, VOXEL)


def test_score_tells_the_true_pose_from_a_hidden_arm(frames):
    model, root, G, Gr, V = frames
    true = fit_score(model, root, Gr, V, VOXEL)
    hanging = fit_score(model, root, G, V, VOXEL)
    # the voxels lie inside the true pose's surface and its axis points within half a voxel
    # diagonal of a voxel centre; the hanging arm leaves the raised arm's voxels unexplained
    assert true < 0.9 * VOXEL
    assert hanging > 1.5 * true
    # reference: the same two means by brute force over a fine sampling of the model's axes
    seg = np.asarray(forward_kinematics(model, root, G))
    s = np.linspace(0, 1, 11)
    axis = np.concatenate([a + s[:, None] * (b - a) for a, b in seg])
    d_axis = np.minimum(np.linalg.norm(axis[:, None] - V[None], axis=-1).min(1), 8 * VOXEL)
    rel = []
    for (a, b), r in zip(seg, model.radii, strict=True):
        t = np.clip((V - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        rel.append(np.linalg.norm(V - (a + t[:, None] * (b - a)), axis=1) - r)
    rel[1] = np.linalg.norm(V - seg[1, 1], axis=1) - model.radii[1]  # the head: a sphere
    d_out = np.clip(np.min(rel, axis=0), 0, 8 * VOXEL)
    assert hanging == pytest.approx(d_out.mean() + d_axis.mean(), rel=1e-9)


def test_reaimed_points_a_limb_at_its_unexplained_voxels(frames):
    model, root, G, Gr, V = frames
    starts = reaimed(model, root, G, V, VOXEL)
    assert starts, "the raised arm's voxels are an unexplained cluster"
    true = np.asarray(forward_kinematics(model, root, Gr))
    best = min(_angles_deg(np.asarray(forward_kinematics(model, root, g))[[5]], true[[5]])[0] for g in starts)
    assert best < 20.0
    assert reaimed(model, root, Gr, V, VOXEL) == []  # nothing unexplained: no new start


def test_fill_recovers_an_arm_raised_between_two_postures(frames):
    # frames 0 and 2 posed (arm hanging), frame 1 (no posture) with the arm raised: its
    # interpolated start has the arm hanging, 135 degrees from its voxels
    model, root, G, Gr, V = frames
    V0 = _voxels(model, root, G, VOXEL)
    cfg = RefineConfig(max_steps=100)
    L = np.asarray(locals_from_globals(G[None], model.parents))
    r1, g1, _, _ = fit_poses(model, root[None], L, [V], cfg)  # one fit from the interpolated start
    true = np.asarray(forward_kinematics(model, root, Gr))
    single = _angles_deg(np.asarray(forward_kinematics(model, r1[0], g1[0]))[[4, 5]], true[[4, 5]])
    assert single.max() > 45.0  # the single fit does not find the arm (what the module is for)
    M, I = Fill.MEASURED, Fill.INTERPOLATED
    poses = FramePoses(np.tile(root, (3, 1)), np.stack([G, G, G]), (M, I, M))
    pts = [V0, V, V0]
    out, report = fit_filled(model, poses, pts, np.array([p.mean(0) for p in pts]), cfg, VOXEL)
    assert (report.fitted, report.dropped) == (1, 0) and out.fill == (M, Fill.FITTED, M)
    assert report.runs >= 3  # interpolated, tracked forwards and backwards, and the re-aimed limbs
    got = np.asarray(forward_kinematics(model, out.root[1], out.rotations[1]))
    assert _angles_deg(got, true).max() < 10.0
    np.testing.assert_array_equal(out.rotations[0], G)  # posed frames untouched
    np.testing.assert_array_equal(poses.rotations[1], G)  # and the caller's poses are not changed


def test_prepared_fields_give_the_same_fit(frames):
    # fit_filled builds each frame's field once for all its starts (``fit_poses(prepared=)``):
    # the fit must be that of building it per call. One frame and the settings of the test
    # above: no new compilation (a fit compiles in ~20 s)
    from nssjax.errors import InvalidInputError
    from nssjax.refine import make_frames

    model, root, G, Gr, V = frames
    cfg = RefineConfig(max_steps=100)
    L = np.asarray(locals_from_globals(Gr[None], model.parents))
    start = root[None] + 20.0
    want = fit_poses(model, start, L, [V], cfg)
    eye = np.tile(np.eye(3), (1, len(model.parents), 1, 1))
    prepared = make_frames(np.zeros((1, 3)), eye, [V], cfg.sampling, "test")  # its pose is ignored
    got = fit_poses(model, start, L, [V], cfg, prepared=prepared)
    for a, b in zip(want, got, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    # and the field and points are the prepared ones: prepared from the voxels moved 100 mm,
    # the fit differs (measured: the bodies 12-28 degrees off the fit above, the root held by its prior)
    moved = make_frames(np.zeros((1, 3)), eye, [V + [100.0, 0.0, 0.0]], cfg.sampling, "test")
    r, g, _, _ = fit_poses(model, start, L, [V], cfg, prepared=moved)
    fit = np.asarray(forward_kinematics(model, want[0][0], want[1][0]))
    assert _angles_deg(np.asarray(forward_kinematics(model, r[0], g[0])), fit).max() > 10.0
    # three frames, padded to a batch of four inside fit_poses (one more compilation: batch 4)
    V0 = _voxels(model, root, G, VOXEL)
    pts, roots = [V, V0, V], np.stack([root, root + 20.0, root - 20.0])
    L3 = np.asarray(locals_from_globals(np.stack([G, Gr, G]), model.parents))
    want3 = fit_poses(model, roots, L3, pts, cfg)
    eye3 = np.tile(np.eye(3), (3, len(model.parents), 1, 1))
    prep3 = make_frames(np.zeros((3, 3)), eye3, pts, cfg.sampling, "test")
    for a, b in zip(want3, fit_poses(model, roots, L3, pts, cfg, prepared=prep3), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    with pytest.raises(InvalidInputError, match="prepared frames for 1 frames, 2 point sets"):
        fit_poses(model, np.tile(start, (2, 1)), np.tile(L, (2, 1, 1, 1)), [V, V], cfg, prepared=prepared)


def test_the_side_label_is_the_motions_not_a_part_of_the_fits_key(frames):
    """The side of arm1 is ``Motion.arm1_side``: the model's pytree (the fit's jit key) has only
    the bodies and parents as static data, so a model rebuilt from it fits without compiling again."""
    import jax

    from nssjax.refine.solve import fit_frames

    model, root, G, Gr, V = frames
    cfg = RefineConfig(max_steps=100)
    L = np.asarray(locals_from_globals(G[None], model.parents))
    a = fit_poses(model, root[None], L, [V], cfg)
    n = fit_frames.jitted._cache_size()
    leaves, treedef = jax.tree_util.tree_flatten(model)
    assert len(leaves) == 3 and not hasattr(model, "arm1_side")
    b = fit_poses(jax.tree_util.tree_unflatten(treedef, [np.array(x) for x in leaves]), root[None], L, [V], cfg)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert fit_frames.jitted._cache_size() == n


def test_a_refused_posture_is_one_more_start_kept_only_where_it_explains_better(frames):
    # frame 1 follows the last posed frame (held: tracked outwards from frame 0, arm hanging) and
    # its voxels have the arm raised; ``extra`` is the start a refused posture gives
    model, root, G, Gr, V = frames
    V0 = _voxels(model, root, G, VOXEL)
    cfg = RefineConfig(max_steps=100)
    pts = [V0, V]
    cen = np.array([p.mean(0) for p in pts])

    def fill(extra):
        poses = FramePoses(np.tile(root, (2, 1)), np.stack([G, G]), (Fill.MEASURED, Fill.HELD))
        out, report = fit_filled(model, poses, pts, cen, cfg, VOXEL, extra=extra)
        assert report.fitted == 1 and out.fill == (Fill.MEASURED, Fill.FITTED)
        return out.root[1], out.rotations[1], report.runs

    r_a, g_a, runs_a = fill(None)
    r_b, g_b, runs_b = fill({1: (root, Gr)})  # the true pose as the refused posture's start
    true = np.asarray(forward_kinematics(model, root, Gr))
    assert _angles_deg(np.asarray(forward_kinematics(model, r_b, g_b)), true).max() < 10.0
    assert fit_score(model, r_b, g_b, V, VOXEL) <= fit_score(model, r_a, g_a, V, VOXEL) + 1e-6
    assert runs_b >= 2
    # a start that explains the voxels worse than the tracked one is not taken: the same fill as without it
    r_c, g_c, _ = fill({1: (root + np.array([0.0, 0.0, 400.0]), G)})
    np.testing.assert_allclose(r_c, r_a, atol=1e-9)
    np.testing.assert_allclose(g_c, g_a, atol=1e-9)


def test_outside_distances_match_the_per_body_reference(frames):
    # fit_score and misfit judge every fit: their all-bodies-at-once distances against
    # refine.body_distances_reference's loop over bodies, on poses of the fixture and random points
    from nssjax.refine import body_distances_reference
    from nssjax.sequence.fit import _outside, misfit

    model, root, G, Gr, V = frames
    rng = np.random.default_rng(3)
    P = np.concatenate([V, V.mean(0) + rng.normal(scale=400.0, size=(200, 3))])
    for g in (G, Gr):
        seg = np.asarray(forward_kinematics(model, root, g), dtype=np.float64)
        want = body_distances_reference(seg, model.radii, P).min(axis=1)
        np.testing.assert_allclose(_outside(model, seg, P), want, rtol=1e-12, atol=1e-9)
    # misfit by its definition, brute force: voxels > 2 voxels outside, axis points > 2 voxels from every voxel
    seg = np.asarray(forward_kinematics(model, root, G), dtype=np.float64)
    s = np.linspace(0, 1, 11)[:, None, None]
    axis = (seg[None, :, 0] + s * (seg[None, :, 1] - seg[None, :, 0])).reshape(-1, 3)
    far = np.mean(body_distances_reference(seg, model.radii, V).min(1) > 2 * VOXEL)
    unsupported = np.mean(np.linalg.norm(axis[:, None] - V[None], axis=-1).min(1) > 2 * VOXEL)
    assert misfit(model, root, G, V, VOXEL) == pytest.approx(max(far, unsupported), abs=1e-12)
    assert max(far, unsupported) > 0.03  # the hanging arm misses the raised arm's voxels (4%)


def test_early_stop_fits_once_where_the_tracked_fit_explains_and_matches_the_full_schedule(frames):
    # a frame between two postures whose voxels the tracked pose already explains (the arm where it
    # was): one fit instead of the interpolated, tracked, backward and re-aimed ones, and the same pose
    # within the fits' tolerance; where it does not (the arm raised), every start is still tried
    model, root, G, Gr, V = frames
    V0 = _voxels(model, root, G, VOXEL)
    cfg = RefineConfig(max_steps=100)
    M, I = Fill.MEASURED, Fill.INTERPOLATED

    def fill(pts, early_stop):
        poses = FramePoses(np.tile(root, (3, 1)), np.stack([G, G, G]), (M, I, M))
        return fit_filled(model, poses, pts, np.array([p.mean(0) for p in pts]), cfg, VOXEL, early_stop=early_stop)

    fast, rep_fast = fill([V0, V0, V0], True)
    full, rep_full = fill([V0, V0, V0], False)
    assert rep_fast.runs == 1 and rep_full.runs >= 3
    assert rep_fast.fitted == rep_full.fitted == 1
    a = np.asarray(forward_kinematics(model, fast.root[1], fast.rotations[1]))
    b = np.asarray(forward_kinematics(model, full.root[1], full.rotations[1]))
    assert _angles_deg(a, b).max() < 3.0 and np.linalg.norm(a - b, axis=-1).max() < 0.25 * VOXEL
    assert fit_score(model, fast.root[1], fast.rotations[1], V0, VOXEL) < 0.9 * VOXEL
    raised, rep = fill([V0, V, V0], True)  # the tracked fit leaves the raised arm's voxels: more starts
    assert rep.runs >= 3
    true = np.asarray(forward_kinematics(model, root, Gr))
    assert _angles_deg(np.asarray(forward_kinematics(model, raised.root[1], raised.rotations[1])), true).max() < 10.0


def test_weights_are_traced_one_compilation_for_both_passes_and_the_constant_program_agrees(frames):
    # the proportional model's plain least-squares pass (robust_mm = prior_mm = trunk_prior_mm = 0)
    # and its robust pass differ only in residuals.WEIGHTS: one compiled fit; each pass's result is
    # that of the program with the weights as constants (``fit_frames.jitted(..., weights=None)``)
    import dataclasses

    from nssjax.refine import make_frames
    from nssjax.refine.solve import fit_frames

    model, root, G, Gr, V = frames
    cfg = RefineConfig(max_steps=100)
    coarse = dataclasses.replace(
        cfg, problem=dataclasses.replace(cfg.problem, robust_mm=0.0, prior_mm=0.0, trunk_prior_mm=0.0)
    )
    L = np.asarray(locals_from_globals(G[None], model.parents))
    prepared = make_frames(root[None], L, [V], cfg.sampling, "test")
    fit_frames(model, prepared, cfg)
    n = fit_frames.jitted._cache_size()
    traced = fit_frames(model, prepared, coarse)
    assert fit_frames.jitted._cache_size() == n
    # the constant program of the coarse pass only (each constant program is one more ~20 s compilation)
    constant = fit_frames.jitted(model, prepared, coarse, None, weights=None)
    np.testing.assert_allclose(np.asarray(traced[0]), np.asarray(constant[0]), atol=2e-3)  # rad, 100 mm
    np.testing.assert_allclose(float(traced[4][0]), float(constant[4][0]), rtol=1e-3)
    robust = np.asarray(fit_frames(model, prepared, cfg)[0])
    assert np.abs(np.asarray(traced[0]) - robust).max() > 1e-2  # and the weights do reach the fit
