"""Frames without a posture filled from their neighbours (until a model fit fills them).

Rotations are interpolated by slerp between the nearest frames with a posture on either
side, positions linearly; frames before the first or after the last such frame hold it.
Where each frame also has an *anchor* that is observed whether or not it has a posture (the
centroid of its voxels), the root is filled relative to it: the offset root - anchor is
interpolated (or held) and added to the frame's own anchor, so that a body that moves on
through a run of frames without a posture is not left behind (a clip that jumps or walks
off while its limbs touch).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float

from ..kinematics.rotations import matrix_to_quaternion, quaternion_to_matrix
from .motion import Fill, FramePoses

__all__ = ["fill_gaps", "slerp"]


def slerp(q0: Float[np.ndarray, "... 4"], q1: Float[np.ndarray, "... 4"], t) -> Float[np.ndarray, "... 4"]:
    """Spherical linear interpolation of unit quaternions (shorter arc), ``t`` in [0, 1]."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    near = s < 1e-8
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(near, 1.0, s))
    w1 = np.where(near, t, np.sin(t * theta) / np.where(near, 1.0, s))
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def fill_gaps(
    positions: Float[np.ndarray, "T 3"],
    rotations: Float[np.ndarray, "T B 3 3"],
    measured: Bool[np.ndarray, " T"],
    anchors: Float[np.ndarray, "T 3"] | None = None,
) -> FramePoses:
    """Fill unmeasured frames: every frame's pose, ``Fill.MEASURED``, ``INTERPOLATED`` or ``HELD``.

    ``anchors`` (optional, NaN where unknown): per frame a point observed in every frame; the
    positions of unmeasured frames with an anchor follow it (see the module docstring).
    """
    measured = np.asarray(measured, dtype=bool)
    T = measured.shape[0]
    idx = np.flatnonzero(measured)
    if idx.size == 0:
        raise ValueError("fill_gaps needs at least one measured frame")
    pos = np.array(positions, dtype=np.float64)
    rot = np.array(rotations, dtype=np.float64)
    fill = [Fill.MEASURED] * T
    if anchors is None:
        anc = np.full((T, 3), np.nan)
    else:
        anc = np.array(anchors, dtype=np.float64).reshape(T, 3)
    has = np.all(np.isfinite(anc), axis=1)
    off = pos - anc  # positions relative to the anchors (NaN where a frame has none)
    q = matrix_to_quaternion(np.where(measured[:, None, None, None], rot, np.eye(3)))
    t_all = np.arange(T)
    nxt = np.searchsorted(idx, t_all)  # first measured index >= t
    for t in np.flatnonzero(~measured):
        k = nxt[t]
        if k == 0 or k == idx.size:  # before the first / after the last measured frame
            src = idx[0] if k == 0 else idx[-1]
            pos[t] = anc[t] + off[src] if has[t] and has[src] else pos[src]
            rot[t], fill[t] = rot[src], Fill.HELD
            continue
        a, b = idx[k - 1], idx[k]
        u = (t - a) / (b - a)
        if has[t] and has[a] and has[b]:
            pos[t] = anc[t] + (1.0 - u) * off[a] + u * off[b]
        else:
            pos[t] = (1.0 - u) * pos[a] + u * pos[b]
        rot[t] = quaternion_to_matrix(slerp(q[a], q[b], np.full(q.shape[1], u)))
        fill[t] = Fill.INTERPOLATED
    return FramePoses(pos, rot, tuple(fill))
