"""Rotation conversions against SciPy's Rotation (an independent implementation) and exact cases."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import nssjax
from nssjax.kinematics import rotations as rot
from nssjax.kinematics.rotations import euler_to_matrix

ORDERS = rot.EULER_ORDERS
_quat = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)


def _random_rotations(n, seed=0):
    return Rotation.random(n, rng=np.random.default_rng(seed))


def _angle_between(R1, R2):
    """Geodesic distance between rotation matrices, radians."""
    c = (np.trace(np.swapaxes(R1, -1, -2) @ R2, axis1=-2, axis2=-1) - 1) / 2
    return np.arccos(np.clip(c, -1, 1))


def test_matrix_quaternion_against_scipy():
    r = _random_rotations(500)
    R = r.as_matrix().reshape(50, 10, 3, 3)
    q = rot.matrix_to_quaternion(R)
    assert q.shape == (50, 10, 4)
    ref = r.as_quat(scalar_first=True, canonical=True).reshape(50, 10, 4)
    np.testing.assert_allclose(q, ref, atol=1e-12)
    assert np.all(q[..., 0] >= 0)
    np.testing.assert_allclose(rot.quaternion_to_matrix(ref), R, atol=1e-12)
    # each Shepperd branch (largest of w, x, y, z) is reached
    for axis in np.eye(3):
        Rpi = Rotation.from_rotvec(np.pi * 0.999 * axis).as_matrix()
        np.testing.assert_allclose(rot.quaternion_to_matrix(rot.matrix_to_quaternion(Rpi)), Rpi, atol=1e-12)


@given(_quat)
def test_quaternion_round_trip(v):
    q = np.array(v) / np.linalg.norm(v)
    back = rot.matrix_to_quaternion(rot.quaternion_to_matrix(q))
    assert back[0] >= 0  # the same rotation as q, with w >= 0 (either sign when w = 0)
    np.testing.assert_allclose(back, q * np.sign(np.dot(back, q)), atol=1e-12)
    ref = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(rot.quaternion_to_matrix(q), ref, atol=1e-12)


@given(_quat, _quat)
def test_quaternion_product_composes_rotations(u, v):
    p, q = np.array(u), np.array(v)
    pq = rot.quaternion_multiply(p, q)
    np.testing.assert_allclose(
        rot.quaternion_to_matrix(pq), rot.quaternion_to_matrix(p) @ rot.quaternion_to_matrix(q), atol=1e-12
    )
    ident = rot.quaternion_multiply(rot.quaternion_conjugate(q), q) / np.dot(q, q)
    np.testing.assert_allclose(ident, [1, 0, 0, 0], atol=1e-12)


@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.floats(0, np.pi - 1e-3))
def test_rotvec_against_scipy(axis, angle):
    axis = np.array(axis)
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    v = axis / np.linalg.norm(axis) * angle
    R = rot.rotvec_to_matrix(v)
    np.testing.assert_allclose(R, Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_rotvec(R), v, atol=1e-9)
    q = rot.rotvec_to_quaternion(v)
    np.testing.assert_allclose(q, Rotation.from_rotvec(v).as_quat(scalar_first=True, canonical=True), atol=1e-12)
    np.testing.assert_allclose(rot.quaternion_to_rotvec(q), v, atol=1e-12)


def test_rotvec_small_angles():
    for angle in (0.0, 1e-14, 1e-9, 1e-7, 1e-5):
        v = np.array([0.3, -0.4, 0.5]) / np.sqrt(0.5) * angle
        np.testing.assert_allclose(rot.quaternion_to_rotvec(rot.rotvec_to_quaternion(v)), v, rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(rot.rotvec_to_matrix(v), Rotation.from_rotvec(v).as_matrix(), atol=1e-15)
        np.testing.assert_allclose(rot.matrix_to_rotvec(Rotation.from_rotvec(v).as_matrix()), v, atol=1e-15)


@pytest.mark.parametrize("order", ORDERS)
def test_matrix_to_euler_matches_scipy_intrinsic(order):
    r = _random_rotations(400, seed=1)
    R = r.as_matrix().reshape(20, 20, 3, 3)
    deg = rot.matrix_to_euler(R, order)
    assert deg.shape == (20, 20, 3)
    ref = r.as_euler(order, degrees=True).reshape(20, 20, 3)  # upper case: intrinsic
    diff = (deg - ref + 180) % 360 - 180
    np.testing.assert_allclose(diff, 0, atol=1e-9)
    assert np.all(np.abs(deg[..., 1]) <= 90) and np.all(deg > -180) and np.all(deg <= 180)
    np.testing.assert_allclose(euler_to_matrix(deg, order), R, atol=1e-13)


@given(st.sampled_from(ORDERS), st.lists(st.floats(-179, 179), min_size=3, max_size=3))
def test_euler_round_trip(order, angles):
    angles = np.array(angles)
    angles[1] = angles[1] / 2  # middle angle in (-90, 90): the representation is unique
    R = euler_to_matrix(angles, order)
    deg = rot.matrix_to_euler(R, order)
    np.testing.assert_allclose(euler_to_matrix(deg, order), R, atol=1e-13)
    if 90 - abs(angles[1]) > 1e-4:
        np.testing.assert_allclose(deg, angles, atol=1e-7)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_gimbal_lock(order, sign):
    a, c = 37.0, -21.0
    R = euler_to_matrix(np.array([a, sign * 90.0, c]), order)
    deg = rot.matrix_to_euler(R, order)
    np.testing.assert_allclose(euler_to_matrix(deg, order), R, atol=1e-14)
    assert deg[1] == pytest.approx(sign * 90.0, abs=1e-6) and deg[2] == pytest.approx(0.0, abs=1e-9)
    with pytest.warns(UserWarning, match="Gimbal lock"):  # SciPy sets the third angle to 0 as well
        ref = Rotation.from_matrix(R).as_euler(order, degrees=True)
    np.testing.assert_allclose((deg - ref + 180) % 360 - 180, 0, atol=1e-6)
    # approaching the lock, the angles still reproduce the matrix to rounding error
    for gap in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2):
        Rn = euler_to_matrix(np.array([a, sign * (90.0 - gap), c]), order)
        assert np.abs(euler_to_matrix(rot.matrix_to_euler(Rn, order), order) - Rn).max() < 1e-14


@pytest.mark.parametrize("order", ORDERS)
def test_float32(order):
    r = _random_rotations(300, seed=2)
    R32 = r.as_matrix().astype(np.float32)
    locked = euler_to_matrix(np.array([[10.0, 90.0, 5.0], [10.0, 89.99, 5.0], [-70.0, -89.9999, 40.0]]), order)
    R32 = np.concatenate([R32, locked.astype(np.float32)])
    deg = rot.matrix_to_euler(R32, order)
    assert deg.dtype == np.float32
    assert np.abs(euler_to_matrix(deg, order) - R32).max() < 2e-6
    q = rot.matrix_to_quaternion(R32)
    assert q.dtype == np.float32 and rot.quaternion_to_matrix(q).dtype == np.float32
    assert np.abs(rot.quaternion_to_matrix(q) - R32).max() < 2e-6
    np.testing.assert_allclose(rot.matrix_to_rotvec(R32), Rotation.from_matrix(R32).as_rotvec(), atol=1e-5)
    assert rot.matrix_to_euler(r.as_matrix(), order).dtype == np.float64


def test_quaternion_continuity_removes_sign_flips():
    t = np.linspace(0, 4, 200)
    rv = np.stack([np.sin(t), 0.5 * t, np.cos(2 * t)], -1)[:, None, :] * np.array([1.0, -0.7, 0.3])[None, :, None]
    q = rot.rotvec_to_quaternion(rv)  # (200, 3, 4), smooth except where the canonical w >= 0 flips
    q = rot.matrix_to_quaternion(rot.quaternion_to_matrix(q))
    flips = np.random.default_rng(3).choice([-1.0, 1.0], size=q.shape[:2])
    noisy = q * flips[..., None]
    fixed = rot.quaternion_continuity(noisy)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], -1) > 0.9)  # no jumps left
    np.testing.assert_allclose(rot.quaternion_to_matrix(fixed), rot.quaternion_to_matrix(q), atol=1e-12)
    np.testing.assert_array_equal(fixed[0], noisy[0])  # the first frame keeps its sign
    moved = rot.quaternion_continuity(np.swapaxes(noisy, 0, 1), axis=1)
    np.testing.assert_array_equal(moved, np.swapaxes(fixed, 0, 1))
    with pytest.raises(nssjax.InvalidInputError, match="time axis"):
        rot.quaternion_continuity(q[0, 0])


@pytest.mark.parametrize("order", ["ZXY", "XYZ"])
def test_unwrap_euler_across_frames(order):
    T = 181
    spin = np.stack([np.linspace(0, 720, T), np.full(T, 20.0), np.full(T, -10.0)], -1)  # two turns of the first axis
    R = euler_to_matrix(spin, order)
    wrapped = rot.matrix_to_euler(R, order)
    assert np.abs(np.diff(wrapped[:, 0])).max() > 300  # the principal range jumps
    un = rot.unwrap_euler(wrapped)
    np.testing.assert_allclose(un, spin, atol=1e-9)
    np.testing.assert_allclose(euler_to_matrix(un, order), R, atol=1e-12)
    # the middle angle passing through 90: the principal branch flips the others by 180
    through = np.stack([np.full(T, 30.0), np.linspace(60, 120, T), np.linspace(-20, 20, T)], -1)
    Rt = euler_to_matrix(through, order)
    wrapped = rot.matrix_to_euler(Rt, order)
    assert np.abs(np.diff(wrapped, axis=0)).max() > 100
    un = rot.unwrap_euler(wrapped)
    np.testing.assert_allclose(euler_to_matrix(un, order), Rt, atol=1e-12)
    assert np.abs(np.diff(un, axis=0)).max() < 1.0
    np.testing.assert_allclose(un, through, atol=1e-6)
    plain = rot.unwrap_euler(wrapped, switch_branch=False)
    assert np.abs(np.diff(plain, axis=0)).max() > 100  # 360 unwrapping alone cannot fix this
    batched = rot.unwrap_euler(np.stack([wrapped, wrapped], axis=1))
    np.testing.assert_allclose(batched[:, 1], un)


@given(st.integers(0, 2**32 - 1), st.sampled_from(ORDERS))
def test_unwrap_euler_keeps_every_rotation(seed, order):
    rng = np.random.default_rng(seed)
    steps = rng.normal(scale=rng.choice([5.0, 60.0]), size=(30, 2, 3))
    angles = np.cumsum(steps, axis=0)
    wrapped = rot.matrix_to_euler(euler_to_matrix(angles, order), order)
    un = rot.unwrap_euler(wrapped)
    np.testing.assert_allclose(euler_to_matrix(un, order), euler_to_matrix(angles, order), atol=1e-11)
    np.testing.assert_array_equal(un[0], wrapped[0])
    # each frame is at least as near its predecessor as the wrapped angles were
    assert np.all(np.sum(np.diff(un, axis=0) ** 2, -1) <= np.sum(np.diff(wrapped, axis=0) ** 2, -1) + 1e-9)


@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_rotation_between_is_minimal(u, v):
    u, v = np.array(u), np.array(v)
    if np.linalg.norm(u) < 1e-3 or np.linalg.norm(v) < 1e-3:
        return
    R = rot.rotation_between(u, v)
    np.testing.assert_allclose(R @ (u / np.linalg.norm(u)), v / np.linalg.norm(v), atol=1e-12)
    ref, _ = Rotation.align_vectors(v[None], u[None])  # SciPy: the minimal rotation for one pair
    assert _angle_between(R, ref.as_matrix()) < 1e-6


def test_rotation_between_edge_cases_and_batch():
    u = np.array([[1.0, 0, 0], [0, 2.0, 0], [0.3, -0.4, 0.5]])
    R = rot.rotation_between(u, -u)  # opposite: a half turn about a perpendicular
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, u), -u, atol=1e-12)
    np.testing.assert_allclose(_angle_between(R, np.eye(3)), np.pi, atol=1e-7)
    np.testing.assert_allclose(rot.rotation_between(u, 3 * u), np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)
    R = rot.rotation_between(u, np.array([0.0, 0.0, 1.0]))  # broadcasting
    np.testing.assert_allclose(R @ np.array([1.0, 0, 0]), [[0, 0, 1], *R[1:] @ np.array([1.0, 0, 0])], atol=1e-12)
    with pytest.raises(nssjax.InvalidInputError, match="zero length"):
        rot.rotation_between(np.zeros(3), np.ones(3))


def test_frame_from_z_axis():
    rng = np.random.default_rng(4)
    z, hint = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    F = rot.frame_from_z_axis(z, hint)
    np.testing.assert_allclose(np.swapaxes(F, -1, -2) @ F, np.broadcast_to(np.eye(3), F.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(F), 1.0, atol=1e-12)
    np.testing.assert_allclose(F[..., 2], z / np.linalg.norm(z, axis=-1, keepdims=True), atol=1e-12)
    x = F[..., 0]
    assert np.all(np.sum(x * hint, -1) > 0)  # X is the hint's component orthogonal to Z
    np.testing.assert_allclose(np.sum(np.cross(z, hint) * x, -1), 0, atol=1e-12)
    # the paper's torso: Z = pelvis -> chest, X = Z x (arm root to arm root)
    Z = np.array([0.0, 0.0, 1.0])
    torso = rot.frame_from_z_axis(Z, np.cross(Z, np.array([1.0, 0.0, 0.0])))
    np.testing.assert_allclose(torso, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    bad_hint = np.stack([hint[0], z[1] * 2.0])
    with pytest.raises(nssjax.InvalidInputError, match=r"1 of 2 frames .*index \(1,\)"):
        rot.frame_from_z_axis(z[:2], bad_hint)
    F = rot.frame_from_z_axis(z[:2], bad_hint, on_degenerate="nan")
    assert np.all(np.isfinite(F[0])) and np.all(np.isnan(F[1]))
    failed = z[:3].copy()
    failed[2, 1] = np.nan  # a failed frame's axis: NaN in, NaN out
    F = rot.frame_from_z_axis(failed, hint[:3], on_degenerate="nan")
    assert np.all(np.isfinite(F[:2])) and np.all(np.isnan(F[2]))
    with pytest.raises(nssjax.InvalidInputError, match="NaN"):
        rot.frame_from_z_axis(failed, hint[:3])


def test_local_rotations_invert_forward_composition():
    r = _random_rotations(60, seed=5).as_matrix().reshape(10, 6, 3, 3)
    parents = np.array([-1, 0, 1, 1, 0, 4])
    local = rot.local_rotations(r, parents)
    G = np.empty_like(local)
    for j, p in enumerate(parents):
        G[:, j] = local[:, j] if p < 0 else G[:, p] @ local[:, j]
    np.testing.assert_allclose(G, r, atol=1e-12)
    with pytest.raises(nssjax.InvalidInputError, match="parents"):
        rot.local_rotations(r, parents[:5])


def test_nearest_rotation():
    R = _random_rotations(20, seed=6).as_matrix()
    noisy = R + 1e-3 * np.random.default_rng(7).normal(size=R.shape)
    P = rot.nearest_rotation(noisy)
    np.testing.assert_allclose(np.linalg.det(P), 1.0, atol=1e-12)
    assert _angle_between(P, R).max() < 5e-3
    np.testing.assert_allclose(rot.nearest_rotation(R), R, atol=1e-12)
    assert np.linalg.det(rot.nearest_rotation(np.diag([1.0, 1.0, -1.0]))) == pytest.approx(1.0)


def test_bad_input_messages():
    with pytest.raises(nssjax.InvalidInputError, match=r"shape \(\.\.\., 3, 3\)"):
        rot.matrix_to_euler(np.eye(4), "ZXY")
    with pytest.raises(nssjax.InvalidInputError, match="1 entries with NaN"):
        rot.matrix_to_quaternion(np.stack([np.eye(3), np.full((3, 3), np.nan)]))
    with pytest.raises(nssjax.InvalidInputError, match="not rotations.*nearest_rotation"):
        rot.matrix_to_euler(np.diag([1.0, 1.0, -1.0]), "ZXY")
    with pytest.raises(nssjax.InvalidInputError, match="not rotations"):
        rot.matrix_to_quaternion(1.01 * np.eye(3))
    with pytest.raises(nssjax.InvalidInputError, match="upper case"):
        rot.matrix_to_euler(np.eye(3), "zxy")
    with pytest.raises(nssjax.InvalidInputError, match="proper Euler"):
        rot.matrix_to_euler(np.eye(3), "ZXZ")
    with pytest.raises(nssjax.InvalidInputError, match="zero length"):
        rot.quaternion_to_matrix(np.zeros(4))
    assert rot.matrix_to_euler(np.zeros((0, 3, 3)), "ZXY").shape == (0, 3)


@pytest.mark.parametrize("module", ["nssjax.kinematics.rotations", "nssjax.sequence.filtering"])
def test_docstring_examples(module):
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
