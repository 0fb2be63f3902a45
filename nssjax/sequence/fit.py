"""The sequence's model fitted into the voxels of frames without a posture of their own.

A frame where NSS found no posture (touching limbs) is filled by fitting the sequence's model
into its voxels (``refine.fit_poses``, Levenberg-Marquardt under the refinement's robust loss).
Where a fit starts decides where it ends (a limb started far from its voxels can settle on the
torso's, cheaply under the robust loss), so every fit is judged by how well it explains its frame
(``fit_score``) and a frame keeps the best of several starts:

* a frame between two posed frames: the better of its interpolated pose (slerp between them)
  and the pose fitted to the frame before it (tracked forwards), re-aimed (below); then, in a
  second pass, the pose fitted to the frame after it (tracked backwards) where that is better;
* a frame before the first or after the last posed frame: tracked outwards from its neighbour, re-aimed;
* re-aimed: where a fit leaves a cluster of voxels unexplained (``RESEED_FRACTION`` of the
  frame's voxels or more, two voxels or further from the model, connected), it is refitted with
  a limb whose reach the cluster lies in aimed at the cluster's farthest point in reach (the two
  limbs whose roots are nearest, one at a time, up to ``RESEED_ROUNDS`` rounds), and the refit
  kept where it lowers the score by ``RESEED_GAIN`` or more (smaller gains are the score's noise).

The tracked start is fitted first: where its fit already explains the frame (under ``RESEED_FRACTION`` of the
voxels two voxels or further outside the model and of the model's axis points that far from the voxels), no
other start is tried. A fit that still does not match its voxels (``UNEXPLAINED_LIMIT``) is not kept: the
frame keeps its interpolated pose (a volume that is no body pose, a blob where the segmentation failed), and a
run of frames tracked outwards ends there. All fits of a sequence run on one field shape, one frame a call:
one compilation per sequence (the proportional model's plain least-squares pass too: the weights it changes
are traced, ``refine.solve``). Measured: experiments/results/design_notes.md, section "sequence.fit".
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
from jaxtyping import Float
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..kinematics.body import BODIES, LIMB_LABELS
from ..kinematics.model import KinematicModel, body_axes, locals_of
from ..kinematics.rotations import rotation_between
from .motion import Fill, FramePoses

__all__ = [
    "RESEED_FRACTION", "RESEED_GAIN", "RESEED_ROUNDS", "UNEXPLAINED_LIMIT",
    "fit_filled", "fit_score", "misfit", "reaimed",
]  # fmt: skip


UNEXPLAINED_LIMIT = 0.25
"""A filled frame's fit is kept only if at most this fraction of its voxels lie more than two
voxels outside the fitted model, and at most this fraction of the model's axis points more
than two voxels from any voxel: a volume that is no body pose (a blob where the segmentation
failed) keeps its interpolated pose instead."""

RESEED_FRACTION = 0.03
"""A fit is re-aimed when the largest connected cluster of voxels two voxels or further outside
the model holds at least this fraction of the frame's voxels (a good fit leaves 1-3% of its
voxels that far out, one with an arm in the torso 10-18%: CMU 131_01, capsule body, 25 mm)."""

RESEED_GAIN = 0.10
"""A re-aimed fit replaces the fit it came from only if its ``fit_score`` is this fraction lower."""

RESEED_ROUNDS = 2
"""Rounds of re-aiming a frame's fit (each round tries two limbs; a round without a gain ends it)."""

SCORE_CAP_VOXELS = 8.0
"""``fit_score`` counts each distance up to this many voxels (a limb in the wrong place costs
its reach, not its distance to the far side of the volume)."""

LIMBS = tuple((BODIES.index(f"{lab}_upper"), BODIES.index(f"{lab}_lower")) for lab in LIMB_LABELS[1:])
"""(upper, lower) body of each limb (arms and legs) in ``kinematics.BODIES``."""


def _segments(model: KinematicModel, root, G) -> np.ndarray:
    return np.asarray(body_axes(model, root, G), dtype=np.float64)


def _axis_points(seg: np.ndarray, n: int = 11) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None, None]
    return (seg[None, :, 0] + s * (seg[None, :, 1] - seg[None, :, 0])).reshape(-1, 3)


def _outside(model: KinematicModel, seg: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each point's distance outside the nearest body (negative inside): ``body_distances_reference``'s
    minimum over bodies, all bodies at once (its per-body loop is the test reference)."""
    from ..kinematics.body import HEAD

    P = np.asarray(points, dtype=np.float64)
    a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    rel = P[:, None, :] - a[None]  # (N, B, 3)
    t = np.clip(np.einsum("nbk,bk->nb", rel, d) / np.maximum(np.einsum("bk,bk->b", d, d), 1e-12), 0.0, 1.0)
    dist = np.linalg.norm(rel - t[..., None] * d[None], axis=-1) - np.asarray(model.radii, dtype=np.float64)
    dist[:, HEAD] = np.linalg.norm(P - seg[HEAD, 1], axis=1) - float(model.radii[HEAD])  # a sphere
    return dist.min(axis=1)


@dataclasses.dataclass(frozen=True)
class _Judgement:
    """How a pose explains a frame's voxels: ``fit_score`` (mm), the fraction of voxels more than
    two voxels outside the model (``far``) and of the model's axis points more than two voxels from
    every voxel (``unsupported``); ``misfit`` is the larger fraction."""

    score: float
    far: float
    unsupported: float

    @property
    def misfit(self) -> float:
        return max(self.far, self.unsupported)


class _Judge:
    """Judges poses against one frame's voxels (their k-d tree built once)."""

    def __init__(self, points, voxel: float):
        self.points = np.asarray(points, dtype=np.float64)
        self.voxel = voxel
        self.tree = cKDTree(self.points)

    def __call__(self, model: KinematicModel, root, G) -> _Judgement:
        cap = SCORE_CAP_VOXELS * self.voxel
        seg = _segments(model, root, G)
        out = _outside(model, seg, self.points)
        near = self.tree.query(_axis_points(seg))[0]
        score = float(np.clip(out, 0.0, cap).mean() + np.minimum(near, cap).mean())
        return _Judgement(score, float(np.mean(out > 2.0 * self.voxel)), float(np.mean(near > 2.0 * self.voxel)))


def misfit(model: KinematicModel, root, G, points, voxel: float) -> float:
    """The larger of: the fraction of ``points`` more than two voxels outside the model posed
    at (root, G), and the fraction of the model's axis points (11 a body) more than two voxels
    from every point."""
    return _Judge(points, voxel)(model, root, G).misfit


def fit_score(model: KinematicModel, root, G, points: Float[np.ndarray, "N 3"], voxel: float) -> float:
    """How badly the model posed at (root, G) explains a frame's voxels (mm, lower is better):
    the voxels' mean distance outside the model plus the mean distance of the model's axis
    points from the nearest voxel, each distance counted up to ``SCORE_CAP_VOXELS`` voxels. The
    fit's own cost is no judge between starts: its priors pull towards each start's own pose."""
    return _Judge(points, voxel)(model, root, G).score


def _unexplained_cluster(model: KinematicModel, seg: np.ndarray, points: np.ndarray, voxel: float):
    """The largest connected cluster of voxels two voxels or further outside the model, or None
    when it holds under ``RESEED_FRACTION`` of the voxels."""
    far = points[_outside(model, seg, points) > 2.0 * voxel]
    if len(far) < RESEED_FRACTION * len(points):
        return None
    pairs = cKDTree(far).query_pairs(1.8 * voxel, output_type="ndarray")  # 26-neighbours on the lattice
    A = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(far), len(far)))
    _, lab = connected_components(A, directed=False)
    C = far[lab == np.bincount(lab).argmax()]
    return C if len(C) >= RESEED_FRACTION * len(points) else None


def reaimed(model: KinematicModel, root, G, points, voxel: float, limbs: int = 2) -> list[np.ndarray]:
    """Starts (global rotations) with one limb aimed, straight, at the largest unexplained cluster
    of voxels: for each of the ``limbs`` limbs whose roots are nearest to it (and within reach),
    both bodies along the direction from the root to the cluster's farthest point in reach."""
    seg = _segments(model, root, G)
    C = _unexplained_cluster(model, seg, points, voxel)
    if C is None:
        return []
    near = []
    for up, lo in LIMBS:
        r = seg[up, 0]
        reach = float(model.lengths[up] + model.lengths[lo])
        dist = np.linalg.norm(C - r, axis=1)
        if dist.min() <= reach:
            near.append((float(dist.min()), up, lo, r, reach, dist))
    out = []
    for _, up, lo, r, reach, dist in sorted(near, key=lambda c: c[0])[:limbs]:
        within = dist <= reach + voxel
        p = C[within][np.argmax(dist[within])]
        u = (p - r) / np.linalg.norm(p - r)
        G2 = np.array(G, dtype=np.float64)
        G2[up], G2[lo] = rotation_between(G2[up][:, 2], u) @ G2[up], rotation_between(G2[lo][:, 2], u) @ G2[lo]
        out.append(G2)
    return out


@dataclasses.dataclass(frozen=True)
class _Fit:
    root: np.ndarray
    G: np.ndarray
    converged: bool
    judged: _Judgement

    @property
    def score(self) -> float:
        return self.judged.score

    @property
    def explains(self) -> bool:
        """Under ``RESEED_FRACTION`` of the voxels far outside the model and of its axis points far
        from the voxels: nothing for another start or a re-aimed limb to find (``fit_filled``'s
        ``early_stop``)."""
        return self.judged.far < RESEED_FRACTION and self.judged.unsupported < RESEED_FRACTION


@dataclasses.dataclass(frozen=True)
class FitReport:
    """What :func:`fit_filled` did: frames fitted, fits that stopped before converging, fits not
    kept (their frame keeps its interpolated or held pose), fits run."""

    fitted: int = 0
    stopped: int = 0
    dropped: int = 0
    runs: int = 0


def fit_filled(
    model,
    poses: FramePoses,
    point_sets,
    centroids,
    cfg,
    voxel: float,
    extra: dict | None = None,
    *,
    early_stop: bool = True,
) -> tuple[FramePoses, FitReport]:
    """The model fitted into the voxels of the filled frames of ``poses`` (the module docstring
    says from where); fitted frames become ``Fill.FITTED``. ``extra`` maps a frame to one more
    start ``(root, G)``: the model posed from a posture the proportion rule refused, which may
    still be the frame's pose (merged thighs lengthen the torso), and is kept only where it
    explains the voxels best. In the proportional-model case (no frame measured) the first frame
    with voxels is fitted from the given pose and every fit is kept. ``early_stop`` (the default):
    a frame whose first fit already explains its voxels (under ``RESEED_FRACTION`` of them more than
    two voxels outside the model, and of the model's axis points more than two voxels from them)
    tries no further start;
    False tries every start (the schedule before issue 23, the reference its tests compare with)."""
    return _Filler(model, poses, point_sets, centroids, cfg, voxel, extra or {}, early_stop).run()


_POSED = (Fill.MEASURED, Fill.FITTED)  # poses a neighbour may track from


class _Filler:
    """The state of one :func:`fit_filled` call: the poses being filled, each frame's field
    (built once for all its starts), and the counts."""

    def __init__(self, model, poses: FramePoses, point_sets, centroids, cfg, voxel: float, extra: dict, early_stop):
        from ..refine.sdf import grid_shape, lattice_spacing

        self.model, self.point_sets, self.centroids, self.cfg, self.voxel = model, point_sets, centroids, cfg, voxel
        self.extra, self.early_stop = extra, bool(early_stop)
        self.root = np.array(poses.root, dtype=np.float64)
        self.G = np.array(poses.rotations, dtype=np.float64)
        self.fill = list(poses.fill)
        self.T = len(point_sets)
        self.enough = np.array([len(p) >= cfg.sampling.min_points for p in point_sets])
        self.todo = np.flatnonzero(~np.array([f is Fill.MEASURED for f in self.fill]) & self.enough)
        shapes = [grid_shape(point_sets[k], lattice_spacing(point_sets[k])) for k in self.todo]
        self.shape = tuple(int(max(d)) for d in zip(*shapes, strict=True)) if shapes else ()  # one field shape
        self.fields: dict = {}
        self.judges: dict = {}
        self.runs = self.stopped = self.dropped = 0
        self.seed: int | None = None

    def run(self) -> tuple[FramePoses, FitReport]:
        if self.todo.size:
            self._between()
            self._outwards()
        fitted = sum(f is Fill.FITTED for f in self.fill)
        report = FitReport(fitted, self.stopped, self.dropped, self.runs)
        return FramePoses(self.root, self.G, tuple(self.fill)), report

    def _once(self, k, r0, g0, c=None) -> _Fit:
        from ..refine import fit_poses, make_frames

        c = self.cfg if c is None else c
        self.runs += 1
        L0 = locals_of(np.asarray(g0)[None], self.model.parents)
        key = (k, c.sampling)  # what make_frames reads of the settings
        if key not in self.fields:
            self.fields[key] = make_frames(
                np.asarray(r0)[None], L0, [self.point_sets[k]], c.sampling, "fit", grid_at_least=self.shape
            )
        pts = [self.point_sets[k]]
        r, g, _, ok = fit_poses(self.model, np.asarray(r0)[None], L0, pts, c, prepared=self.fields[key])
        return _Fit(r[0], g[0], bool(ok[0]), self._judge(k)(self.model, r[0], g[0]))

    def _judge(self, k) -> _Judge:
        if k not in self.judges:
            self.judges[k] = _Judge(self.point_sets[k], self.voxel)
        return self.judges[k]

    def _reaim(self, k, best: _Fit) -> _Fit:
        """Re-aimed limbs while they gain."""
        for _ in range(RESEED_ROUNDS):
            starts = reaimed(self.model, best.root, best.G, self.point_sets[k], self.voxel)
            tried = [self._once(k, best.root, g) for g in starts]
            better = [f for f in tried if f.score < (1.0 - RESEED_GAIN) * best.score]
            if not better:
                break
            best = min(better, key=lambda f: f.score)
        return best

    def _tracked(self, src, k):
        """The pose of frame ``src`` with the root moved by the voxel centroid's motion."""
        return self.root[src] + (self.centroids[k] - self.centroids[src]), self.G[src]

    def _keep(self, k, f: _Fit) -> bool:
        """Take fit ``f`` for frame ``k`` unless it leaves too much unexplained (the seed's fits
        are all kept)."""
        explained = f.judged.misfit <= UNEXPLAINED_LIMIT
        if self.seed is not None or explained:
            self.root[k], self.G[k], self.fill[k] = f.root, f.G, Fill.FITTED
            self.stopped += int(not f.converged)
            return True
        self.dropped += 1
        return False

    def _between(self) -> None:
        """Frames between posed frames: from the interpolated start, tracked forwards, then
        backwards; the best kept."""
        gap = np.flatnonzero(np.array([f is Fill.INTERPOLATED for f in self.fill]) & self.enough)
        start = {int(k): (self.root[k].copy(), self.G[k].copy()) for k in gap}
        best: dict[int, _Fit] = {}

        def posed(j) -> bool:
            return 0 <= j < self.T and self.enough[j] and (self.fill[j] is Fill.MEASURED or j in best)

        explained: set[int] = set()  # frames whose first fit explained their voxels: no more starts
        for k in gap:
            fits = [self._once(k, *self._tracked(k - 1, k))] if posed(k - 1) else []  # the tracked neighbour first
            if not (self.early_stop and fits and fits[0].explains):
                fits.append(self._once(k, *start[k]))
                fits += [self._once(k, *self.extra[k])] if k in self.extra else []
            f = min(fits, key=lambda f: f.score)
            if self.early_stop and f.explains:
                explained.add(int(k))  # (nothing for a re-aimed limb to find either)
            else:
                f = self._reaim(k, f)
            best[k] = f
            self.root[k], self.G[k] = f.root, f.G  # the next frame tracks from it
        for k in gap[::-1]:
            if posed(k + 1) and int(k) not in explained:
                f = self._once(k, *self._tracked(k + 1, k))
                if f.score < best[k].score:
                    best[k] = f
                    self.root[k], self.G[k] = f.root, f.G
        for k in gap:
            if not self._keep(k, best[k]):
                self.root[k], self.G[k] = start[k]

    def _outwards(self) -> None:
        """Frames before the first and after the last posed frame, tracked outwards; with
        nothing measured (``prior``) the first frame with voxels is fitted first, from the given
        pose, and seeds the rest."""
        measured = np.flatnonzero([f in _POSED for f in self.fill])  # measured or fitted from its own posture
        if measured.size == 0:
            k = int(self.todo[0])
            # from a standing pose the limbs may be far from their voxels, beyond the reach of the
            # robust loss: first plain least squares without priors, then the configured fit
            plain = dataclasses.replace(self.cfg.problem, robust_mm=0.0, prior_mm=0.0, trunk_prior_mm=0.0)
            coarse = dataclasses.replace(self.cfg, problem=plain)
            f = self._once(k, self.root[k], self.G[k], coarse)
            f = self._reaim(k, self._once(k, f.root, f.G))
            self.root[k], self.G[k], self.fill[k] = f.root, f.G, Fill.FITTED  # the seed the others start from
            self.seed = k
            self.stopped += int(not f.converged)
            measured = np.array([k])
        for run_ in (range(measured[-1] + 1, self.T, 1), range(measured[0] - 1, -1, -1)):
            for k in run_:
                src = k - run_.step
                if self.fill[k] is not Fill.HELD or not self.enough[k] or self.fill[src] not in _POSED:
                    break  # a held frame without voxels ends the propagation: the rest stay held
                fits = [self._once(k, *self._tracked(src, k))]
                if not (self.early_stop and fits[0].explains):
                    fits += [self._once(k, *self.extra[k])] if k in self.extra else []
                f = min(fits, key=lambda f: f.score)
                if not self._keep(k, f if self.early_stop and f.explains else self._reaim(k, f)):
                    break
