"""Rotation representations and conversions (NumPy, host side, vectorized over leading dims).

Vocabulary and shapes:
- ``R`` ``(..., 3, 3)``: a rotation matrix acting on column vectors, ``v_world = R @ v_body``;
  a body frame's columns are its X, Y, Z axes in the parent (or world) frame, and a child's
  global rotation is ``R_parent @ R_local``.
- ``q`` ``(..., 4)``: a unit quaternion in **(w, x, y, z)** order (scalar first; SciPy's
  default is scalar last). ``q`` and ``-q`` are the same rotation; converters return ``w >= 0``.
- ``rotvec`` ``(..., 3)``: a rotation vector, axis times angle in radians (the log map).
- Euler angles ``(..., 3)``: **degrees**, with a BVH channel order string such as ``"ZXY"``,
  one of the six Tait-Bryan orders ``XYZ XZY YXZ YZX ZXY ZYX``, composed intrinsically:
  ``"ZXY"`` means ``R = Rz(a) @ Rx(b) @ Ry(c)`` with the angles ``(a, b, c)`` in that order
  (``euler_to_matrix``; SciPy's upper-case ``as_euler("ZXY")``). The middle
  angle lies in [-90, 90]; at +-90 (gimbal lock) the first and third axes coincide, and
  ``matrix_to_euler`` gives the whole rotation about them to the first angle (third = 0).

Every function takes any number of leading dimensions, checks its input (finite, right shape,
rotation matrices orthonormal) and raises ``nssjax.errors.InvalidInputError`` with what was
wrong. Work is done in float64; float32 input gives float32 output, anything else float64.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError

__all__ = [
    "EULER_ORDERS",
    "euler_to_matrix",
    "frame_from_z_axis",
    "local_rotations",
    "matrix_to_euler",
    "matrix_to_quaternion",
    "matrix_to_rotvec",
    "nearest_rotation",
    "quaternion_conjugate",
    "quaternion_continuity",
    "quaternion_multiply",
    "quaternion_to_matrix",
    "quaternion_to_rotvec",
    "rotation_between",
    "rotvec_to_matrix",
    "rotvec_to_quaternion",
    "unwrap_euler",
]

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_ORTHO_ATOL = 1e-4  # largest |R^T R - I| entry accepted as a rotation (float32 products stay far below)


def _axis_rotation(axis: str, radians: np.ndarray) -> np.ndarray:
    c, s = np.cos(radians), np.sin(radians)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == "X":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "Y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def euler_to_matrix(degrees: Float[np.ndarray, "... 3"], order: str) -> Float[np.ndarray, "... 3 3"]:
    """Intrinsic rotation ``R = R_{order[0]} R_{order[1]} R_{order[2]}``; angles (degrees) in that order."""
    deg = np.asarray(degrees, dtype=np.float64)
    R = np.broadcast_to(np.eye(3), deg.shape[:-1] + (3, 3)).copy()
    for k, axis in enumerate(order):
        R = R @ _axis_rotation(axis, np.radians(deg[..., k]))
    return R


def _array(x, name: str, tail: tuple[int, ...], *, finite: bool = True) -> tuple[np.ndarray, type]:
    """``x`` as float64 with trailing shape ``tail``, and the dtype results are returned in."""
    try:
        arr = np.asarray(x)
        out = np.float32 if arr.dtype == np.float32 else np.float64
        arr = arr.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array, got {type(x).__name__}") from exc
    if arr.shape[arr.ndim - len(tail) :] != tail or arr.ndim < len(tail):
        want = "(..., " + ", ".join(map(str, tail)) + ")"
        raise InvalidInputError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr).reshape(-1, *tail).all(axis=tuple(range(1, len(tail) + 1)))))
        raise InvalidInputError(f"{name} has {bad} entries with NaN or infinite values")
    return arr, out


def _rotations(R, name: str = "R") -> tuple[np.ndarray, type]:
    arr, out = _array(R, name, (3, 3))
    err = np.abs(np.swapaxes(arr, -1, -2) @ arr - np.eye(3)).max(axis=(-2, -1), initial=0.0)
    det = np.linalg.det(arr) if arr.size else np.ones(arr.shape[:-2])
    bad = (err > _ORTHO_ATOL) | (det <= 0)
    if np.any(bad):
        raise InvalidInputError(
            f"{name}: {int(np.count_nonzero(bad))} of {bad.size} matrices are not rotations "
            f"(largest |R^T R - I| = {float(err.max()):.2g}, smallest det = {float(det.min()):.3g}; "
            f"accepted: {_ORTHO_ATOL:g} and det > 0); project fitted matrices with nearest_rotation"
        )
    return arr, out


def _order(order: str) -> tuple[int, int, int]:
    if not isinstance(order, str) or order not in EULER_ORDERS:
        hint = ""
        if isinstance(order, str) and order.upper() in EULER_ORDERS:
            hint = " (upper case: BVH channel orders are intrinsic; lower case would mean extrinsic in SciPy)"
        elif isinstance(order, str) and len(order) == 3 and order[0] == order[2]:
            hint = " (proper Euler orders like ZXZ cannot be written as BVH channels)"
        raise InvalidInputError(f"Euler order must be one of {', '.join(EULER_ORDERS)}, got {order!r}{hint}")
    return tuple("XYZ".index(a) for a in order)  # type: ignore[return-value]


def nearest_rotation(M: Float[np.ndarray, "... 3 3"]) -> Float[np.ndarray, "... 3 3"]:
    """The rotation closest to ``M`` in the Frobenius norm (SVD, reflections removed)."""
    arr, out = _array(M, "M", (3, 3))
    U, _, Vt = np.linalg.svd(arr)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U[..., :, 2] *= d[..., None]
    return (U @ Vt).astype(out)


def rotvec_to_matrix(rotvec: Float[np.ndarray, "... 3"]) -> Float[np.ndarray, "... 3 3"]:
    """Rodrigues' formula: rotation vectors (axis * angle in radians) to matrices.

    ``R = I + sin(t)/t [v]x + (1 - cos t)/t^2 [v]x^2``, ``t = |v|``, with Taylor series for
    the two factors at small angles so that tiny rotations keep their full precision.
    """
    v, out = _array(rotvec, "rotvec", (3,))
    t2 = np.sum(v * v, axis=-1)[..., None, None]
    small = t2 < 1e-8
    t = np.sqrt(np.where(small, 1.0, t2))
    a = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - np.cos(t)) / np.where(small, 1.0, t2))
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return (np.eye(3) + a * K + b * (K @ K)).astype(out)


def matrix_to_quaternion(R: Float[np.ndarray, "... 3 3"]) -> Float[np.ndarray, "... 4"]:
    """Rotation matrices to unit quaternions (w, x, y, z) with ``w >= 0`` (Shepperd's method)."""
    m, out = _rotations(R)
    tr = np.trace(m, axis1=-2, axis2=-1)
    diag = np.diagonal(m, axis1=-2, axis2=-1)
    choice = np.argmax(np.concatenate([diag, tr[..., None]], axis=-1), axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    # largest of w: the usual trace formula
    q[..., 0] = 1 + tr
    q[..., 1] = m[..., 2, 1] - m[..., 1, 2]
    q[..., 2] = m[..., 0, 2] - m[..., 2, 0]
    q[..., 3] = m[..., 1, 0] - m[..., 0, 1]
    for i in range(3):  # largest of x, y or z: start from that component
        j, k = (i + 1) % 3, (i + 2) % 3
        sel = choice == i
        if not np.any(sel):
            continue
        s = m[sel]
        qi = np.empty((s.shape[0], 4))
        qi[:, 1 + i] = 1 - tr[sel] + 2 * s[:, i, i]
        qi[:, 1 + j] = s[:, j, i] + s[:, i, j]
        qi[:, 1 + k] = s[:, k, i] + s[:, i, k]
        qi[:, 0] = s[:, k, j] - s[:, j, k]
        q[sel] = qi
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)
    return q.astype(out)


def _unit_quaternions(q, name: str = "q") -> tuple[np.ndarray, type]:
    arr, out = _array(q, name, (4,))
    n = np.linalg.norm(arr, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InvalidInputError(f"{name}: {int(np.count_nonzero(n < 1e-12))} quaternions have zero length")
    return arr / n, out


def quaternion_to_matrix(q: Float[np.ndarray, "... 4"]) -> Float[np.ndarray, "... 3 3"]:
    """Quaternions (w, x, y, z), normalized first, to rotation matrices."""
    u, out = _unit_quaternions(q)
    w, x, y, z = np.moveaxis(u, -1, 0)
    R = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return R.reshape(u.shape[:-1] + (3, 3)).astype(out)


def quaternion_multiply(p: Float[np.ndarray, "... 4"], q: Float[np.ndarray, "... 4"]) -> Float[np.ndarray, "... 4"]:
    """Hamilton product ``p q`` (the rotation ``q`` first, then ``p``), broadcasting."""
    a, out_a = _array(p, "p", (4,))
    b, out_b = _array(q, "q", (4,))
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    r = np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )
    return r.astype(np.float32 if out_a is np.float32 and out_b is np.float32 else np.float64)


def quaternion_conjugate(q: Float[np.ndarray, "... 4"]) -> Float[np.ndarray, "... 4"]:
    """``(w, -x, -y, -z)``: the inverse rotation of a unit quaternion."""
    arr, out = _array(q, "q", (4,))
    return (arr * np.array([1.0, -1.0, -1.0, -1.0])).astype(out)


def quaternion_continuity(q: Float[np.ndarray, "T ... 4"], axis: int = 0) -> Float[np.ndarray, "T ... 4"]:
    """Flip signs along ``axis`` (time) so consecutive quaternions have a non-negative dot product.

    The first quaternion keeps its sign; each later one is flipped when it points away from
    its (already corrected) predecessor. The rotations are unchanged, but per-component
    interpolation and filtering no longer see the jumps of the double cover.

    >>> quaternion_continuity(np.array([[1.0, 0.0, 0.0, 0.0], [-0.6, 0.0, 0.0, -0.8]]))[1]
    array([ 0.6, -0. , -0. ,  0.8])
    """
    arr, out = _array(q, "q", (4,))
    if arr.ndim < 2:
        raise InvalidInputError(f"q needs a time axis: shape (T, ..., 4), got {arr.shape}")
    ax = axis % (arr.ndim - 1)
    x = np.moveaxis(arr, ax, 0)
    dots = np.sum(x[1:] * x[:-1], axis=-1)
    step = np.where(dots < 0, -1.0, 1.0)
    sign = np.concatenate([np.ones((1,) + step.shape[1:]), np.cumprod(step, axis=0)], axis=0)
    return np.moveaxis(x * sign[..., None], 0, ax).astype(out)


def quaternion_to_rotvec(q: Float[np.ndarray, "... 4"]) -> Float[np.ndarray, "... 3"]:
    """Log map: quaternions (w, x, y, z) to rotation vectors with angle in [0, pi]."""
    u, out = _unit_quaternions(q)
    u = u * np.where(u[..., :1] < 0, -1.0, 1.0)
    w, v = u[..., 0], u[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    small = n < 1e-6
    # angle / n = 2 atan(n / w) / n, by its series 2 / w (1 - t^2 / 3), t = n / w, for small n
    # (where w is close to 1)
    w_s, n_s = np.where(small, w, 1.0), np.where(small, 1.0, n)
    factor = np.where(small, 2.0 / w_s * (1 - (n / w_s) ** 2 / 3), 2 * np.arctan2(n, w) / n_s)
    return (v * factor[..., None]).astype(out)


def rotvec_to_quaternion(rotvec: Float[np.ndarray, "... 3"]) -> Float[np.ndarray, "... 4"]:
    """Exp map: rotation vectors (radians) to unit quaternions (w, x, y, z)."""
    v, out = _array(rotvec, "rotvec", (3,))
    theta = np.linalg.norm(v, axis=-1)
    small = theta < 1e-6
    half_sinc = np.where(small, 0.5 - theta**2 / 48, np.sin(theta / 2) / np.where(small, 1.0, theta))
    q = np.concatenate([np.cos(theta / 2)[..., None], v * half_sinc[..., None]], axis=-1)
    return q.astype(out)


def matrix_to_rotvec(R: Float[np.ndarray, "... 3 3"]) -> Float[np.ndarray, "... 3"]:
    """Rotation matrices to rotation vectors (axis * angle, angle in [0, pi])."""
    q = matrix_to_quaternion(np.asarray(R, dtype=np.float64))
    out = np.float32 if np.asarray(R).dtype == np.float32 else np.float64
    return quaternion_to_rotvec(q).astype(out)


def matrix_to_euler(R: Float[np.ndarray, "... 3 3"], order: str) -> Float[np.ndarray, "... 3"]:
    """Intrinsic Tait-Bryan angles in degrees with ``euler_to_matrix(angles, order) == R``.

    First and third angles in (-180, 180], the middle one in [-90, 90]. At gimbal lock (middle
    angle +-90 to within a few rounding errors) the first angle takes the whole rotation about
    the shared axis and the third is 0. The third angle is always solved from the residual
    ``(R_a R_b)^T R``, which absorbs any error of the first, so the angles reproduce ``R`` to
    rounding error near the lock as well (where the split between first and third is ill-posed).

    >>> matrix_to_euler(euler_to_matrix(np.array([30.0, 45.0, 20.0]), "ZXY"), "ZXY").round(6)
    array([30., 45., 20.])
    >>> matrix_to_euler(euler_to_matrix(np.array([30.0, 90.0, 20.0]), "ZXY"), "ZXY").round(6)  # locked
    array([50., 90.,  0.])
    """
    m, out = _rotations(R)
    i, j, k = _order(order)
    e = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for cyclic orders (XYZ, YZX, ZXY)
    cos_b = np.hypot(m[..., i, i], m[..., i, j])
    b = np.arctan2(e * m[..., i, k], cos_b)
    # the lock branch costs |c| * cos_b of accuracy, so only take it where that is rounding error
    tol = 8 * np.finfo(out).eps
    locked = cos_b < tol
    a = np.where(
        locked,
        np.arctan2(e * m[..., k, j], m[..., j, j]),
        np.arctan2(-e * m[..., j, k], m[..., k, k]),
    )
    first_two = euler_to_matrix(np.degrees(np.stack([a, b], axis=-1)), order[:2])
    resid = np.swapaxes(first_two, -1, -2) @ m  # = R_k(c)
    p, r = (k + 1) % 3, (k + 2) % 3
    c = np.arctan2(resid[..., r, p], resid[..., p, p])
    deg = np.degrees(np.stack([a, b, c], axis=-1))
    deg = np.where(deg <= -180.0, deg + 360.0, deg)
    return deg.astype(out)


def unwrap_euler(
    degrees: Float[np.ndarray, "T ... 3"], *, axis: int = 0, switch_branch: bool = True
) -> Float[np.ndarray, "T ... 3"]:
    """Make Euler angles continuous along ``axis`` (time) without changing any rotation.

    Each frame's angles get the multiples of 360 that bring them nearest to the previous
    frame (no 360 jumps). With ``switch_branch`` each frame may also take the equivalent
    triplet ``(a + 180, 180 - b, c + 180)`` (the same matrix for every Tait-Bryan order) when
    that is nearer, which removes the 180 flips of the first and third angle that a middle
    angle passing through +-90 causes. Nearest means the smallest sum of squared differences.
    The first frame is kept as it is.
    """
    arr, out = _array(degrees, "degrees", (3,))
    if arr.ndim < 2:
        raise InvalidInputError(f"degrees needs a time axis: shape (T, ..., 3), got {arr.shape}")
    ax = axis % (arr.ndim - 1)
    x = np.moveaxis(arr, ax, 0)
    res = np.empty_like(x)
    if x.shape[0]:
        res[0] = x[0]
    flip = np.array([180.0, 180.0, 180.0])
    for t in range(1, x.shape[0]):
        prev = res[t - 1]
        c1 = x[t] + 360.0 * np.round((prev - x[t]) / 360.0)
        if not switch_branch:
            res[t] = c1
            continue
        alt = flip + np.array([1.0, -1.0, 1.0]) * x[t]
        c2 = alt + 360.0 * np.round((prev - alt) / 360.0)
        nearer = np.sum((c2 - prev) ** 2, axis=-1) < np.sum((c1 - prev) ** 2, axis=-1)
        res[t] = np.where(nearer[..., None], c2, c1)
    return np.moveaxis(res, 0, ax).astype(out)


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InvalidInputError(f"{name}: {int(np.count_nonzero(n < 1e-12))} vectors have zero length")
    return v / n


def rotation_between(u: Float[np.ndarray, "... 3"], v: Float[np.ndarray, "... 3"]) -> Float[np.ndarray, "... 3 3"]:
    """The smallest rotation taking direction ``u`` to direction ``v`` (lengths ignored), broadcasting.

    Its axis is ``u x v`` and its angle the angle between them; for opposite directions the
    axis is a perpendicular of ``u`` (the one orthogonal to u's smallest coordinate axis).

    >>> rotation_between(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 2.0])).round(6) + 0.0
    array([[ 0.,  0., -1.],
           [ 0.,  1.,  0.],
           [ 1.,  0.,  0.]])
    """
    a, out_a = _array(u, "u", (3,))
    b, out_b = _array(v, "v", (3,))
    a, b = np.broadcast_arrays(_unit(a, "u"), _unit(b, "v"))
    w = 1.0 + np.sum(a * b, axis=-1)
    axis = np.cross(a, b)
    opposite = w < 1e-12
    if np.any(opposite):
        helper = np.eye(3)[np.argmin(np.abs(a), axis=-1)]
        perp = np.cross(a, helper)
        perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
        axis = np.where(opposite[..., None], perp, axis)
        w = np.where(opposite, 0.0, w)
    q = np.concatenate([w[..., None], axis], axis=-1)
    R = quaternion_to_matrix(q)
    return R.astype(np.float32 if out_a is np.float32 and out_b is np.float32 else np.float64)


def frame_from_z_axis(
    z: Float[np.ndarray, "... 3"],
    x_hint: Float[np.ndarray, "... 3"],
    *,
    on_degenerate: str = "raise",
    tol: float = 1e-6,
) -> Float[np.ndarray, "... 3 3"]:
    """A right-handed frame ``[X | Y | Z]`` (columns) from an axis ``z`` and a hint for X.

    Gram-Schmidt: ``Z = z / |z|``, ``X`` = the part of ``x_hint`` orthogonal to ``Z``,
    normalized, ``Y = Z x X``. The paper's body frames pass ``Z`` = the cylinder axis and
    ``x_hint = Z x w`` for its chosen vector ``w`` (torso: between the arm roots; other bodies:
    the parent's X), which is already orthogonal. A hint within ``tol`` (sine of the angle) of
    parallel to ``z``, or a zero vector, has no X: ``on_degenerate="raise"`` raises
    InvalidInputError, ``"nan"`` returns NaN frames there (and where an input is NaN, e.g. a
    failed frame's), so a sequence can flag those frames.

    >>> frame_from_z_axis(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.5]))
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    if on_degenerate not in ("raise", "nan"):
        raise InvalidInputError(f"on_degenerate must be 'raise' or 'nan', got {on_degenerate!r}")
    a, out_a = _array(z, "z", (3,), finite=on_degenerate == "raise")
    h, out_h = _array(x_hint, "x_hint", (3,), finite=on_degenerate == "raise")
    a, h = np.broadcast_arrays(a, h)
    missing = ~(np.isfinite(a).all(axis=-1) & np.isfinite(h).all(axis=-1))  # failed frames stay NaN
    a, h = np.where(missing[..., None], 1.0, a), np.where(missing[..., None], 0.0, h)
    nz = np.linalg.norm(a, axis=-1, keepdims=True)
    nh = np.linalg.norm(h, axis=-1, keepdims=True)
    Z = a / np.where(nz > 0, nz, 1.0)
    x_perp = h - np.sum(h * Z, axis=-1, keepdims=True) * Z
    nx = np.linalg.norm(x_perp, axis=-1, keepdims=True)
    bad = ((nz <= 1e-12) | (nh <= 1e-12) | (nx <= tol * nh))[..., 0]
    if np.any(bad) and on_degenerate == "raise":
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidInputError(
            f"frame_from_z_axis: {int(np.count_nonzero(bad))} of {bad.size} frames have a zero axis or an X hint "
            f"parallel to Z (first at index {first}); pass on_degenerate='nan' to get NaN frames there"
        )
    X = x_perp / np.where(nx > 0, nx, 1.0)
    R = np.stack([X, np.cross(Z, X), Z], axis=-1)
    R = np.where((bad | missing)[..., None, None], np.nan, R)
    return R.astype(np.float32 if out_a is np.float32 and out_h is np.float32 else np.float64)


def local_rotations(global_rotations: Float[np.ndarray, "... J 3 3"], parents) -> Float[np.ndarray, "... J 3 3"]:
    """Each joint's rotation relative to its parent, ``R_parent^T @ R_joint`` (roots keep theirs).

    ``parents[j]`` is the parent's index along the joint axis, negative for a root.
    """
    G, out = _rotations(global_rotations, "global_rotations")
    par = np.asarray(parents)
    if G.ndim < 3 or par.shape != (G.shape[-3],) or not np.issubdtype(par.dtype, np.integer):
        raise InvalidInputError(
            f"parents must be {G.shape[-3] if G.ndim >= 3 else 'J'} integers, one per joint of "
            f"global_rotations {G.shape}, got {par.shape} {par.dtype}"
        )
    if np.any(par >= G.shape[-3]) or np.any(par == np.arange(par.size)):
        raise InvalidInputError(f"parents must index other joints (0..{par.size - 1}) or be -1, got {par.tolist()}")
    P = np.where((par < 0)[:, None, None], np.eye(3), G[..., np.maximum(par, 0), :, :])
    return (np.swapaxes(P, -1, -2) @ G).astype(out)
