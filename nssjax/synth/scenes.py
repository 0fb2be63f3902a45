"""Scenes of several synthetic bodies in one capture, with ground truth per subject.

Each subject is a :class:`~nssjax.synth.motions.JointMotion` (a procedural motion or a BVH clip,
``bvh_motion``) turned about the vertical by ``yaw_deg`` and moved by an offset, fixed or per frame
(:func:`excursion` builds paths: two people walking up to each other until they touch, one leaving
the capture box and coming back). Every subject gets the capsule body of ``synth.body`` and is
voxelized on one grid (the capture box: given, or the union of every body over the scene), so one
frame is one :class:`~nssjax.Volume` holding everyone; a body outside the box is cut off by it.

Ground truth: the joints of every subject (``joints[s, t]``), which subject each occupied voxel
belongs to (``owners``: ``-1`` empty, ``s``, or ``SHARED`` where two bodies overlap), whether
a subject has voxels in the box (``present``) and the frames where two subjects' voxels touch
(``touching``: they lie in one 26-connected component).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy import ndimage

from ..errors import InvalidInputError
from ..frozenmap import pickles_read_only
from ..types import Volume, frozen
from .body import body_capsules
from .makehuman_voxels import voxelize_mesh
from .motions import JointMotion
from .skeleton import JOINTS
from .voxelize import grid_for_bounds, voxelize_capsules

__all__ = ["SHARED", "Scene", "excursion", "synthesize_scene"]

SHARED = -2
"""``Scene.owners`` of a voxel inside two (or more) subjects' bodies at once."""

_BOX_26 = np.ones((3, 3, 3), dtype=bool)


@pickles_read_only
@dataclass(frozen=True, eq=False)
class Scene:
    """Frames holding several synthetic bodies, and each subject's ground truth.

    ``volumes[t]``: frame t (every subject's voxels); ``joints[s, t]``: subject s's canonical joints
    (``nssjax.synth.JOINTS``, mm), also where it is outside the box; ``owners[t]``: per voxel of the
    grid ``-1`` (empty), the subject index, or :data:`SHARED`; ``present[s, t]``: subject s has
    voxels in the box; ``voxels[s, t]``: how many; ``touching[t]``: two subjects' voxels are joined
    (26-connected) in frame t."""

    name: str
    fps: float
    names: tuple[str, ...]
    volumes: tuple[Volume, ...]
    joints: Float[np.ndarray, "S T 21 3"]
    owners: Int[np.ndarray, "T X Y Z"]
    present: Bool[np.ndarray, "S T"]
    voxels: Int[np.ndarray, "S T"]
    touching: Bool[np.ndarray, " T"]

    @property
    def n_subjects(self) -> int:
        return int(self.joints.shape[0])

    @property
    def n_frames(self) -> int:
        return len(self.volumes)

    def subject_owners(self, t: int) -> Int[np.ndarray, " N"]:
        """Owner of each occupied voxel of frame ``t``, in the order of ``volumes[t].indices()``."""
        idx = self.volumes[t].indices()
        return np.asarray(self.owners[t][idx[:, 0], idx[:, 1], idx[:, 2]], dtype=np.int64)


def excursion(
    n_frames: int, start_mm, end_mm, *, n_ramp: int, n_hold: int, first: int | None = None
) -> Float[np.ndarray, "T 3"]:
    """A per-frame offset (mm) that stays at ``start_mm``, moves to ``end_mm`` in ``n_ramp`` frames
    (linearly), stays there ``n_hold`` frames and comes back in ``n_ramp`` frames; the excursion
    begins at frame ``first`` (None: centred in the ``n_frames``)."""
    T, ramp, hold = int(n_frames), int(n_ramp), int(n_hold)
    if T < 1 or ramp < 1 or hold < 0:
        raise InvalidInputError(f"excursion needs n_frames >= 1, n_ramp >= 1, n_hold >= 0; got {T}, {ramp}, {hold}")
    a = np.broadcast_to(np.asarray(start_mm, dtype=np.float64), (3,))
    b = np.broadcast_to(np.asarray(end_mm, dtype=np.float64), (3,))
    span = 2 * ramp + hold
    t0 = (T - span) // 2 if first is None else int(first)
    if t0 < 0 or t0 + span > T:
        raise InvalidInputError(
            f"an excursion of {span} frames (2 x n_ramp + n_hold) starting at frame {t0} does not fit in {T} frames"
        )
    w = np.zeros(T)
    up = np.arange(1, ramp + 1) / ramp
    w[t0 : t0 + ramp] = up
    w[t0 + ramp : t0 + ramp + hold] = 1.0
    w[t0 + ramp + hold : t0 + span] = up[::-1] - 1.0 / ramp
    return a + w[:, None] * (b - a)


def _yaw(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _placed(motions, offsets, yaw_deg, T) -> np.ndarray:
    out = []
    for k, m in enumerate(motions):
        off = np.asarray(offsets[k], dtype=np.float64)
        if off.shape == (3,):
            off = np.broadcast_to(off, (T, 3))
        if off.shape != (T, 3) or not np.all(np.isfinite(off)):
            raise InvalidInputError(
                f"offsets[{k}] must be a finite (3,) or ({T}, 3) array of mm, got shape {np.shape(offsets[k])}"
            )
        R = _yaw(float(yaw_deg[k]))
        out.append(np.einsum("ij,tnj->tni", R, m.joints[:T]) + off[:, None, :])
    return np.stack(out)


def _makehuman_skins(body, J: np.ndarray) -> tuple[list[list[np.ndarray]], np.ndarray]:
    """Each subject's posed skin per frame and the posed body's joints ``(S, T, 21, 3)``, retargeted as
    ``makehuman_motion_frames`` does (root scale from the mean leg length; each subject's lowest skin
    point over its frames on the floor)."""
    from .makehuman_body import MakeHumanBody
    from .makehuman_pose import _leg_length, pose_makehuman

    if not isinstance(body, MakeHumanBody):
        raise InvalidInputError(f"body must be a synth.makehuman.MakeHumanBody or None, got {type(body).__name__}")
    skins, joints = [], np.empty_like(J)
    for s in range(J.shape[0]):
        scale = _leg_length(body.joints) / float(np.mean([_leg_length(j) for j in J[s]]))
        poses = [pose_makehuman(body, j, root_scale=scale) for j in J[s]]
        lift = np.array([0.0, 0.0, -min(float(p.vertices[:, 2].min()) for p in poses)])
        skins.append([p.vertices + lift for p in poses])
        joints[s] = np.stack([p.joints + lift for p in poses])
    return skins, joints


def _largest(occ: np.ndarray) -> np.ndarray:
    """The largest 26-connected component (fingers thinner than a voxel leave a few voxels apart)."""
    if not occ.any():
        return occ
    lab, n = ndimage.label(occ, structure=_BOX_26)
    return occ if n == 1 else lab == 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))


def synthesize_scene(
    motions: Sequence[JointMotion],
    offsets: Sequence,
    voxel_mm: float = 50.0,
    *,
    yaw_deg: Sequence[float] | None = None,
    box: Float[np.ndarray, "2 3"] | None = None,
    name: str | None = None,
    body=None,
) -> Scene:
    """Voxelize several bodies, each driven by its own motion, into one volume per frame.

    Args:
        motions: one ``JointMotion`` per subject, all at one frame rate; the scene has as many frames
            as the shortest.
        offsets: per subject a translation (mm): ``(3,)`` for all frames or ``(T, 3)`` per frame.
        voxel_mm: voxel edge.
        yaw_deg: per subject a turn about the vertical (through the world origin, before the offset).
        box: the capture volume ``[[x0, y0, z0], [x1, y1, z1]]`` (mm); voxels outside it are not
            captured. None: a box holding every body in every frame.
        name: the scene's name (default: the motions' names joined by ``+``).
        body: a ``synth.makehuman.MakeHumanBody`` for every subject (retargeted to each motion's joints
            as ``makehuman_motion_frames`` does: its own bone lengths, the lowest skin point of each
            subject's motion on the floor); None: the capsule body of each motion's proportions. The
            ground-truth joints are then the posed body's own.
    """
    motions = list(motions)
    if len(motions) < 1 or not all(isinstance(m, JointMotion) for m in motions):
        raise InvalidInputError("motions must be a non-empty sequence of nssjax.synth.JointMotion")
    if len(offsets) != len(motions):
        raise InvalidInputError(f"give one offset per motion: {len(motions)} motions, {len(offsets)} offsets")
    fps = {float(m.fps) for m in motions}
    if len(fps) != 1:
        raise InvalidInputError(f"the motions have different frame rates {sorted(fps)}; resample them to one")
    yaw = [0.0] * len(motions) if yaw_deg is None else [float(y) for y in yaw_deg]
    if len(yaw) != len(motions):
        raise InvalidInputError(f"yaw_deg needs one angle per motion, got {len(yaw)} for {len(motions)}")
    T = min(m.n_frames for m in motions)
    J = _placed(motions, offsets, yaw, T)
    if body is None:
        caps = [[body_capsules(J[s, t], m.proportions) for t in range(T)] for s, m in enumerate(motions)]
        b = np.stack([c.bounds() for row in caps for c in row])
    else:
        skins, J = _makehuman_skins(body, J)
        b = np.stack([[v.min(axis=0), v.max(axis=0)] for row in skins for v in row])
    if box is None:
        bounds, pad = np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)]), 2
    else:
        bounds = np.asarray(box, dtype=np.float64)
        if bounds.shape != (2, 3) or not np.all(np.isfinite(bounds)) or np.any(bounds[1] <= bounds[0]):
            raise InvalidInputError(f"box must be [[x0, y0, z0], [x1, y1, z1]] mm with x0 < x1 ..., got {box!r}")
        pad = 0
    grid = grid_for_bounds(bounds, voxel_mm, pad)
    S = len(motions)
    owners = np.full((T, *grid.shape), -1, dtype=np.int8)
    voxels = np.zeros((S, T), dtype=np.int64)
    touching = np.zeros(T, dtype=bool)
    volumes = []
    for t in range(T):
        own = owners[t]
        for s in range(S):
            if body is None:
                occ = voxelize_capsules(caps[s][t], voxel_mm, grid=grid)[0].occupancy
            else:
                occ = _largest(voxelize_mesh(skins[s][t], body.triangles, grid))
            voxels[s, t] = int(np.count_nonzero(occ))
            own[occ & (own >= 0)] = SHARED
            own[occ & (own == -1)] = s
        occ = own != -1
        volumes.append(Volume(occ, np.asarray(grid.voxel_size), np.asarray(grid.origin)))
        if S > 1 and occ.any():
            lab, _ = ndimage.label(occ, structure=_BOX_26)
            pairs = {(int(c), int(o)) for c, o in zip(lab[occ], own[occ], strict=True) if o >= 0}
            comps = [c for c, _ in pairs]
            touching[t] = len(comps) != len(set(comps)) or bool(np.any(own == SHARED))
    if J.shape[2] != len(JOINTS):  # JointMotion guarantees it; a clear error if not
        raise InvalidInputError(f"motions must give {len(JOINTS)} canonical joints, got {J.shape[2]}")
    names = tuple(m.name for m in motions)
    return Scene(
        name=name or "+".join(names),
        fps=float(fps.pop()),
        names=names,
        volumes=tuple(volumes),
        joints=frozen(J, np.float64),
        owners=frozen(owners),
        present=frozen(voxels > 0),
        voxels=frozen(voxels),
        touching=frozen(touching),
    )
