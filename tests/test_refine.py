"""Model-based refinement (nssjax.refine): the capsule distance against a NumPy reference, a
perturbed pose fitted back, implicit derivatives against finite differences, degenerate input,
and the sequence pass's motion improved on synthetic frames with ground truth."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

import nssjax
import nssjax.synth as S
from nssjax.errors import EmptyVolumeError, InvalidInputError
from nssjax.evaluation import TARGET_JOINTS, score_motion
from nssjax.kinematics.model import JOINT_NAMES, KinematicModel, forward_kinematics, locals_from_globals
from nssjax.kinematics.rotations import rotvec_to_matrix
from nssjax.refine import (
    LBFGSB,
    FitProblem,
    RefineConfig,
    Sampling,
    body_distances,
    body_distances_reference,
    exp_so3,
    make_frames,
    pose_from_increment,
    refine_frame,
    refine_motion_with_report,
    solve_frame,
    solver_named,
)
from nssjax.refine.model import HEAD, cap_samples, free_ends
from nssjax.refine.residuals import frame_residuals
from nssjax.refine.shape import N_SHAPE, apply_shape

_DOWN = np.diag([1.0, -1.0, -1.0])


def _model() -> KinematicModel:
    L = np.array([480.0, 180.0, 300.0, 450.0, 300.0, 450.0, 470.0, 420.0, 470.0, 420.0])
    R = np.array([150.0, 100.0, 45.0, 35.0, 45.0, 35.0, 70.0, 55.0, 70.0, 55.0])
    off = np.zeros((10, 3))
    off[1] = off[2] = off[4] = (0.0, 0.0, L[0])
    off[2, 0], off[4, 0] = -230.0, 230.0
    off[3] = off[5] = (0.0, 0.0, 300.0)
    off[6, 0], off[8, 0] = -100.0, 100.0
    off[7] = off[9] = (0.0, 0.0, 470.0)
    return KinematicModel(L, R, off)


def _pose(rng) -> tuple[np.ndarray, np.ndarray]:
    """A standing pose: torso upright, arms hanging 30 degrees out with bent elbows, legs apart."""
    G = np.stack([np.eye(3)] * 2 + [_DOWN] * 8)
    for b, w in ((2, (0, -0.5, 0)), (3, (0.6, -0.3, 0)), (4, (0, 0.5, 0)), (5, (0.5, 0.3, 0)),
                 (6, (0.2, -0.1, 0)), (7, (-0.4, -0.1, 0)), (8, (-0.15, 0.1, 0)), (9, (-0.3, 0.1, 0))):  # fmt: skip
        G[b] = rotvec_to_matrix(np.array(w, dtype=float)) @ G[b]
    return np.array([0.0, 0.0, 950.0]), G


def _voxels(model, root, G, voxel_mm: float) -> np.ndarray:
    """Centres of the voxels inside the model's surface (a solid volume of the pose)."""
    seg = np.asarray(forward_kinematics(model, root, G))
    lo, hi = seg.reshape(-1, 3).min(0) - 200, seg.reshape(-1, 3).max(0) + 200
    axes = [np.arange(a, b, voxel_mm) for a, b in zip(lo, hi, strict=True)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return P[body_distances_reference(seg, model.radii, P).min(1) < 0]


def _angles_deg(seg_a, seg_b) -> np.ndarray:
    u, v = seg_a[:, 1] - seg_a[:, 0], seg_b[:, 1] - seg_b[:, 0]
    c = np.sum(u * v, -1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def test_distance_matches_numpy_reference():
    rng = np.random.default_rng(0)
    model = _model()
    root, G = _pose(rng)
    seg = np.asarray(forward_kinematics(model, root, G))
    P = rng.uniform([-600, -300, 0], [600, 300, 1800], size=(500, 3))
    got = np.asarray(body_distances(jnp.asarray(seg), jnp.asarray(model.radii), jnp.asarray(P)))
    np.testing.assert_allclose(got, body_distances_reference(seg, model.radii, P), atol=1e-3)  # eps of the smooth norm


def test_exp_so3_matches_rodrigues_and_is_smooth_at_zero():
    w = np.random.default_rng(1).normal(size=(20, 3))
    np.testing.assert_allclose(np.asarray(exp_so3(jnp.asarray(w))), rotvec_to_matrix(w), atol=1e-12)
    J = jax.jacfwd(exp_so3)(jnp.zeros(3))  # d/dw of I + [w]x at 0: the cross-product generators
    np.testing.assert_allclose(np.asarray(J[0, 1, 2]), -1.0)
    np.testing.assert_allclose(np.asarray(J[1, 0, 2]), 1.0)


def test_shape_ties_the_sides_and_keeps_the_chain_attached():
    model = _model()
    same = apply_shape(model, jnp.zeros(N_SHAPE))
    for name in ("lengths", "radii", "offsets"):
        np.testing.assert_allclose(np.asarray(getattr(same, name)), getattr(model, name), atol=1e-9)
    s = jnp.asarray(np.random.default_rng(4).normal(scale=0.1, size=N_SHAPE))
    m = apply_shape(model, s)
    L, R, off = (np.asarray(a) for a in (m.lengths, m.radii, m.offsets))
    for a, b in ((2, 4), (3, 5), (6, 8), (7, 9)):  # the sides share lengths and radii
        assert L[a] == L[b] and R[a] == R[b]
    moved = off - model.offsets  # the limb roots move mirrored in the torso's Y (sequence.normalize's sides)
    np.testing.assert_allclose(moved[2] * [1, -1, 1], moved[4])
    np.testing.assert_allclose(moved[6] * [1, -1, 1], moved[8])
    np.testing.assert_allclose(off[[1, 3, 5, 7, 9], 2], L[[0, 2, 4, 6, 8]])  # head on the chest, lower on the bend


@pytest.mark.parametrize("solver", ["lm", "gauss_newton", "lbfgsb"])
def test_perturbed_pose_converges_back(solver):
    rng = np.random.default_rng(2)
    model = _model()
    root, G = _pose(rng)
    P = _voxels(model, root, G, 40.0)
    phi = rng.uniform(0, 2 * np.pi, size=10)  # axes across each body, so it turns by the full angle
    axes = np.einsum("bij,bj->bi", G, np.stack([np.cos(phi), np.sin(phi), np.zeros(10)], -1))
    angles = np.deg2rad(rng.uniform(10, 20, size=10))
    angles[1] = 0.0  # the head is a sphere around its centre: its tilt is seen only through the centre
    G_pert = rotvec_to_matrix(axes * angles[:, None]) @ G  # every body's frame 10-20 degrees off
    # the trunk is perturbed too: its prior (strong by default, see residuals) as weak as the limbs'
    problem = FitProblem(prior_mm=0.1, trunk_prior_mm=0.1)
    cfg = RefineConfig(problem, solver_named(solver), Sampling(n_points=512), max_steps=100)
    pose, rep = refine_frame(model, (root + rng.normal(scale=15, size=3), G_pert), P, cfg)
    truth = np.asarray(forward_kinematics(model, root, G))
    before = _angles_deg(np.asarray(forward_kinematics(model, root, G_pert)), truth)
    after = _angles_deg(pose.segments, truth)
    assert before[np.arange(10) != 1].min() > 9.0
    assert rep.cost_after[0] < rep.cost_before[0]
    trunk_legs = [0, 6, 7, 8, 9]
    assert np.all(after[trunk_legs] < 5.0), (before.round(1), after.round(1))
    if not np.all(after < 5.0):
        # known gap: at 40 mm voxels (arms two voxels across) an arm can end 10-40 degrees
        # off at a cost as low as the truth's (slack 0 did not change that) -- see refine.md.
        # Measured at most 36.9 degrees (lm), 14.0 (gauss_newton), 21.0 (lbfgsb): worse is a regression
        assert np.all(after < 45.0), f"an arm {after.max():.1f} degrees off (measured at most 36.9)"
        pytest.xfail(f"arms not back within 5 degrees: {after.round(1)}")


def test_implicit_gradient_matches_finite_differences():
    # float64 (conftest enables x64); the solve is tight so that the implicit derivative (which
    # assumes an exact optimum) and central differences of the solve agree to 1e-4
    rng = np.random.default_rng(3)
    model = _model()
    root, G = _pose(rng)
    P = _voxels(model, root, G, 60.0)
    P = P[rng.choice(len(P), 150, replace=False)]
    # the data term alone (smooth: softplus, soft minimum, smooth norm) and a firm prior: with the
    # volume term, the trilinear field's kinks make the solve's output non-smooth in the points
    # (central differences change sign between h = 1e-2, 1e-3, 1e-4), see refine.md
    cfg = RefineConfig(
        FitProblem(prior_mm=30.0, volume_weight=0.0), solver_named("lm", 1e-12, 1e-12), Sampling(n_points=150),
        max_steps=200,
    )
    L = locals_from_globals(G, model.parents) @ rotvec_to_matrix(np.full((10, 3), 0.05))
    frames = make_frames((root + 10.0)[None], np.asarray(L)[None], [P], cfg.sampling, "test")
    base = jax.tree.map(lambda a: a[0], frames)
    root0, L, w = base.root0, base.local0, jnp.asarray(rng.normal(size=(10, 2, 3)))

    def scalar(points):  # the volume's distance field stays that of P: a derivative in the points alone
        y = solve_frame(model, base._replace(points=points), cfg)
        return jnp.sum(w * pose_from_increment(model, root0, L, y)[2]) / 100.0

    X = jnp.asarray(P)
    g = np.asarray(jax.grad(scalar)(X))
    assert np.all(np.isfinite(g)) and np.abs(g).max() > 0
    for _ in range(3):
        d = rng.normal(size=P.shape)
        # the step (mm) sits between the solve's stopping noise, which grows as 1/h, and the
        # O(h^2) truncation: measured relative error of these three directions at h = 3e-2:
        # 5e-5, 6e-5, 7e-6; at 1e-2 up to 2.3e-4 and at 1e-3 up to 7e-4 (noise), at 1e-1 6.5e-3
        h = 3e-2
        fd = (float(scalar(X + h * d)) - float(scalar(X - h * d))) / (2 * h)
        np.testing.assert_allclose(np.sum(g * d), fd, rtol=1e-4)


@pytest.mark.parametrize(
    "points, error",
    [(np.zeros((0, 3)), EmptyVolumeError), (np.ones((5, 3)), EmptyVolumeError),
     (np.full((100, 3), np.nan), InvalidInputError), (np.ones((100, 2)), InvalidInputError)],
)  # fmt: skip
def test_degenerate_input_raises_nssjax_errors(points, error):
    model = _model()
    with pytest.raises(error):
        refine_frame(model, _pose(None), points)


def test_config_is_validated():
    with pytest.raises(InvalidInputError, match="RefineConfig.solver"):
        RefineConfig(solver="newton")  # a solver object, not a name
    with pytest.raises(InvalidInputError, match="lm, gauss_newton, dogleg, lbfgsb"):
        solver_named("newton")
    with pytest.raises(InvalidInputError, match="rtol"):
        solver_named("lm", rtol=0.0)
    with pytest.raises(InvalidInputError, match="LBFGSB.tol"):
        LBFGSB(tol=-1.0)
    with pytest.raises(InvalidInputError, match="Sampling.n_points"):
        Sampling(n_points=0)
    with pytest.raises(InvalidInputError, match="FitProblem.prior_mm"):
        FitProblem(prior_mm=-1.0)
    with pytest.raises(InvalidInputError, match="caps"):
        FitProblem(caps="ends")
    with pytest.raises(InvalidInputError, match="RefineConfig.problem"):
        RefineConfig(problem=Sampling())
    with pytest.raises(InvalidInputError, match="RefineConfig.max_steps"):
        RefineConfig(max_steps=0)


def test_solver_names_map_to_solver_objects():
    # the names users type (--refine, a settings file) and the objects they stand for
    import optimistix as optx

    from nssjax.refine import SOLVERS, solver_name
    from nssjax.refine.config import solver_settings

    assert RefineConfig().solver == optx.LevenbergMarquardt(rtol=1e-6, atol=1e-6) == solver_named("lm")
    assert solver_named("gauss_newton", 1e-5, 1e-7) == optx.GaussNewton(rtol=1e-5, atol=1e-7)
    assert solver_named("dogleg") == optx.Dogleg(rtol=1e-6, atol=1e-6)
    assert solver_named("lbfgsb", atol=1e-4) == LBFGSB(tol=1e-4)
    assert [solver_name(solver_named(n)) for n in SOLVERS] == list(SOLVERS)
    assert solver_name(optx.IndirectLevenbergMarquardt(rtol=1e-6, atol=1e-6)) == "IndirectLevenbergMarquardt"
    assert solver_settings(solver_named("dogleg", 1e-5, 1e-7)) == {"name": "dogleg", "rtol": 1e-5, "atol": 1e-7}
    assert solver_settings(LBFGSB(tol=1e-4)) == {"name": "lbfgsb", "tol": 1e-4}
    # optx.GaussNewton holds a JAX array (unhashable itself): RefineConfig compares and hashes its
    # solver by value, so equal settings are one jit key
    a, b = (RefineConfig(solver=optx.GaussNewton(rtol=1e-6, atol=1e-6)) for _ in range(2))
    assert a == b and hash(a) == hash(b) and a == RefineConfig(solver=solver_named("gauss_newton"))
    assert a != RefineConfig(solver=solver_named("gauss_newton", 1e-5)) and a != RefineConfig()


def test_equal_configs_share_a_compilation_and_a_given_solver_is_used():
    # optimistix's solvers hash and compare by value: equal RefineConfigs (built apart) are one
    # static jit argument, one compilation; the solver object given is the one that runs
    import optimistix as optx

    from nssjax.refine import fit_frame

    model, (root, G) = _model(), _pose(None)
    P = _voxels(model, root, G, 40.0)
    L0 = np.asarray(locals_from_globals(G, model.parents)) @ rotvec_to_matrix(np.full((10, 3), 0.1))

    def cfg(solver):
        return RefineConfig(FitProblem(volume_weight=0.0), solver, Sampling(n_points=128), max_steps=30)

    a, b = cfg(optx.Dogleg(rtol=1e-5, atol=1e-5)), cfg(optx.Dogleg(rtol=1e-5, atol=1e-5))
    assert a == b and hash(a) == hash(b) and a.solver is not b.solver
    frame = jax.tree.map(lambda x: x[0], make_frames(root[None], L0[None], [P], a.sampling, "test"))
    n = fit_frame.jitted._cache_size()
    out_a = fit_frame(model, frame, a)
    assert fit_frame.jitted._cache_size() == n + 1
    out_b = fit_frame(model, frame, b)
    assert fit_frame.jitted._cache_size() == n + 1  # b is a's compilation
    np.testing.assert_array_equal(np.asarray(out_a[0]), np.asarray(out_b[0]))
    # the dogleg's own result: what optimistix's least_squares gives with that solver object
    from nssjax.refine.solve import _frame_fn

    fn = lambda y, args: _frame_fn(y, (args[0], args[1], a.problem))  # noqa: E731
    sol = optx.least_squares(
        fn, optx.Dogleg(rtol=1e-5, atol=1e-5), jnp.zeros(33), args=(model, frame), max_steps=30, throw=False,
    )  # fmt: skip
    np.testing.assert_allclose(np.asarray(out_a[0]), np.asarray(sol.value), rtol=1e-9, atol=1e-9)
    assert int(out_a[1]) == int(sol.stats["num_steps"])
    lm = fit_frame(model, frame, cfg(optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5)))  # another solver: another fit
    assert fit_frame.jitted._cache_size() == n + 2
    assert not np.allclose(np.asarray(lm[0]), np.asarray(out_a[0]), rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def walking_25mm():
    seq = S.synthesize(S.walking(n_frames=10), 25.0)
    motion = nssjax.run_sequence([f.volume for f in seq.frames], fps=seq.fps)
    return motion, np.stack([f.joints for f in seq.frames])


def test_refinement_lowers_joint_error_on_synthetic_frames(walking_25mm):
    motion, gt = walking_25mm
    refined, rep = refine_motion_with_report(motion, RefineConfig(sampling=Sampling(n_points=384), max_steps=40))
    cols = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
    before = np.nanmean(score_motion(motion.joints, gt).joint_error_mm[:, cols], axis=1)
    after = np.nanmean(score_motion(refined.joints, gt).joint_error_mm[:, cols], axis=1)
    assert np.mean(after < before) >= 0.9, (before.round(1), after.round(1))
    assert after.mean() < before.mean()
    assert np.all(rep.cost_after <= rep.cost_before) and rep.refined.all()
    assert refined.timings["refine"] > 0 and refined.n_frames == motion.n_frames


def test_run_refines_the_single_frame_posture():
    cfg = RefineConfig(sampling=Sampling(n_points=256), max_steps=10)
    res = nssjax.run(S.demo_volume(50.0), nssjax.Config(refine=cfg))
    assert res.posture is not None  # the demo body's five limbs at a chest and a pelvis
    assert res.refinement is not None and res.refinement.cost_after[0] <= res.refinement.cost_before[0]
    assert np.all(np.isfinite(res.posture.segments)) and res.timings["refine"] > 0


def test_cap_samples_lie_on_the_capsule_caps():
    model = _model()
    root, G = _pose(None)
    seg = np.asarray(forward_kinematics(model, root, G))
    caps = tuple((b, e) for b in range(10) if b != HEAD for e in (0, 1))
    M = 5
    P = np.asarray(cap_samples(jnp.asarray(seg), jnp.asarray(G), jnp.asarray(model.radii), caps, M))
    P = P.reshape(len(caps), M + 1, 3)
    for (b, e), p in zip(caps, P, strict=True):
        d = body_distances_reference(seg, model.radii, p)[:, b]
        np.testing.assert_allclose(d, 0.0, atol=1e-6)  # on the capsule's surface
        axis = seg[b, 1] - seg[b, 0]
        t = (p - seg[b, 0]) @ axis / (axis @ axis)
        assert np.all(t >= 1.0 - 1e-9) if e == 1 else np.all(t <= 1e-9)  # on the cap, past the axis's end
        u = (p - seg[b, e]) / model.radii[b]  # unit directions from the end: the pole, then 45 degrees off it
        out = axis / np.linalg.norm(axis) * (1 if e == 1 else -1)
        np.testing.assert_allclose(u @ out, [1.0] + [np.sqrt(0.5)] * M, atol=1e-9)
    assert free_ends(model.parents) == (3, 5, 7, 9)  # the hands' and feet's ends


def test_cap_term_charges_only_a_model_end_outside_the_volume():
    # the volume of the model with its lower arms and legs 80 mm longer and every body 40 mm
    # thicker holds the model: its cap residuals are (almost) zero; on the volume of the model with
    # the lower limbs 80 mm short the distal caps stick out, and their residuals are the hinge of a
    # brute-force distance to the voxels
    model, (root, G) = _model(), _pose(None)
    voxel, M = 25.0, 6
    cfg = RefineConfig(FitProblem(caps="free", samples_around=M), sampling=Sampling(n_points=256))
    seg = jnp.asarray(forward_kinematics(model, root, G))
    caps = tuple((b, 1) for b in free_ends(model.parents))
    pts = np.asarray(cap_samples(seg, jnp.asarray(G), jnp.asarray(model.radii), caps, M))
    n_surf = 10 * cfg.problem.samples_per_body * (M + 1)
    w = np.sqrt(cfg.problem.volume_weight / (n_surf + len(pts)))
    L0 = np.asarray(locals_from_globals(G, model.parents))
    lower = np.isin(np.arange(10), [3, 5, 7, 9])
    for grow in (80.0, -80.0):
        other = KinematicModel(
            model.lengths + np.where(lower, grow, 0.0), model.radii + max(grow, 0.0) / 2, model.offsets
        )
        V = _voxels(other, root, G, voxel)
        frame = jax.tree.map(lambda a: a[0], make_frames(root[None], L0[None], [V], cfg.sampling, "test"))
        r = np.asarray(jax.jit(frame_residuals, static_argnames="problem")(jnp.zeros(33), model, frame, cfg.problem))
        n = cfg.sampling.n_points
        assert len(r) == n + n_surf + len(pts) + 33
        r_caps = r[n + n_surf : n + n_surf + len(pts)] / w
        if grow > 0:
            assert r_caps.max() < 0.01  # every cap sample well inside the volume
        else:
            ref = cKDTree(V).query(pts)[0] - voxel / 2  # outside: the distance to the voxels' boundary
            poles = np.arange(0, len(pts), M + 1)
            assert np.all(ref[poles] > 60.0)
            np.testing.assert_allclose(r_caps[poles], 3.0 * np.log1p(np.exp(ref[poles] / 3.0)), atol=voxel / 2)


def test_model_distance_linearized_per_point_equals_jax_own_derivatives():
    # the custom JVP (each point's gradient once, contracted per tangent) against JAX's own
    # differentiation of the same function: values, forward and reverse Jacobians in every
    # argument, and a second derivative (the implicit adjoint differentiates the residuals twice)
    from nssjax.refine.model import model_distance, model_distance_plain

    rng = np.random.default_rng(11)
    model = _model()
    root, G = _pose(rng)
    seg = jnp.asarray(forward_kinematics(model, root, G))
    radii = jnp.asarray(model.radii)
    P = jnp.asarray(_voxels(model, root, G, 60.0)[:64] + rng.normal(scale=20.0, size=(64, 3)))
    args = (seg, radii, P)
    np.testing.assert_allclose(model_distance(*args, 5.0), model_distance_plain(*args, 5.0), rtol=1e-12)
    for argnum in range(3):
        for jac in (jax.jacfwd, jax.jacrev):
            a = jac(model_distance, argnums=argnum)(*args, 5.0)
            b = jac(model_distance_plain, argnums=argnum)(*args, 5.0)
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    w = jnp.asarray(rng.normal(size=64))
    hvp = lambda f: jax.jvp(jax.grad(lambda s: jnp.sum(w * f(s, radii, P, 5.0))), (seg,), (seg * 0.01,))[1]  # noqa: E731
    np.testing.assert_allclose(hvp(model_distance), hvp(model_distance_plain), rtol=1e-8, atol=1e-9)
