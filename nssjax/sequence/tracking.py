"""Subjects tracked from frame to frame (steps 1-3 of ``nssjax.sequence.subjects``):
``track_subjects`` and its settings ``TrackConfig``; what it returns, ``Tracking``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from ..constraints import Integer, OneOf, Real, validate
from ..errors import InvalidInputError
from ..frozenmap import pickles_read_only
from ..types import Volume, frozen
from .bodies import MIN_BODY_MM3, _components, _drop_ghosts, body_cores, split_joined

__all__ = ["JOIN_SIZE", "TrackConfig", "Tracking", "track_subjects"]

JOIN_SIZE = 0.75
"""A component nearest to several subjects' predicted centroids is their bodies joined when it has at
least this share of their last voxels together (two bodies: about 1; one of them: about 0.5). Stated."""

@dataclass(frozen=True)
class TrackConfig:
    """Settings of ``track_subjects`` (``nssjax.sequence.subjects``'s docstring says what each does).

    Args:
        min_body_mm3: smallest component taken for a body (mm^3).
        gate_mm: largest distance between a subject's predicted centroid and a component's.
        gate_growth_mm: the gate grows by this much for each frame a subject was missing.
        max_extrapolate: frames a subject's velocity is extrapolated for, at most.
        join_overlap: share of a subject's predicted voxels a component must hold to be its
            (whatever its centroid; two subjects' shares in one component make it a join).
        seed_margin_voxels: a voxel seeds a subject's part of a joined component when its predicted
            voxels are within one voxel and every other subject's at least this many voxels further.
        ghost_threshold: with ``cameras``, a component whose exclusivity in its best camera is below
            this is a ghost of the hull between bodies and is removed (0 keeps every component).
        both_ways: also track from the last frame back, and keep that pass when fewer subjects
            appear after its start (bodies joined at the start of the capture; ``track_subjects``).
        core_depth_mm: a component that starts a subject is eroded this deep (at least one voxel);
            its pieces left are *cores* (a torso keeps one, a limb none).
        core_apart_mm: cores at least this far apart horizontally (Z up), each at least
            ``CORE_SHARE`` of the largest, are the torsos of bodies standing side by side: the
            component is split between them (0 turns it off).
    """

    min_body_mm3: float = MIN_BODY_MM3
    gate_mm: float = 500.0
    gate_growth_mm: float = 250.0
    max_extrapolate: int = 2
    join_overlap: float = 0.5
    seed_margin_voxels: float = 1.0
    ghost_threshold: float = 0.3
    both_ways: bool = True
    core_depth_mm: float = 50.0
    core_apart_mm: float = 300.0

    _constraints = {
        "min_body_mm3": Real(0.0, lo_open=True),
        "gate_mm": Real(0.0, lo_open=True),
        "gate_growth_mm": Real(0.0),
        "max_extrapolate": Integer(0),
        "join_overlap": Real(0.0, 1.0, lo_open=True),
        "seed_margin_voxels": Real(0.0),
        "ghost_threshold": Real(0.0, 1.0),
        "both_ways": OneOf(True, False),
        "core_depth_mm": Real(0.0, lo_open=True),
        "core_apart_mm": Real(0.0),
    }

    def __post_init__(self) -> None:
        validate(self)


@pickles_read_only
@dataclass(frozen=True, eq=False)
class Tracking:
    """Which subject every voxel of every frame belongs to.

    ``assignment[t]``: per occupied voxel of frame t (``Volume.indices()`` order) the subject's index
    (into ``present``'s rows, in order of first appearance), or -1 (a piece too small for a body);
    ``present[s, t]``: subject s has voxels in frame t; ``joined[s, t]``: its voxels were split from a
    component it shared with another subject; ``centroids[s, t]``: its voxels' centroid (NaN where
    absent); ``returns[s]``: how often it came back after missing frames; ``small_voxels[t]``: voxels
    of frame t in pieces below the minimum; ``ghost_voxels[t]``: voxels of frame t in components
    removed as ghosts between bodies (``track_subjects(..., cameras=)``; 0 without cameras);
    ``events``: what happened, one line each."""

    assignment: tuple[Int[np.ndarray, " N"], ...]
    present: Bool[np.ndarray, "S T"]
    joined: Bool[np.ndarray, "S T"]
    centroids: Float[np.ndarray, "S T 3"]
    returns: Int[np.ndarray, " S"]
    small_voxels: Int[np.ndarray, " T"]
    ghost_voxels: Int[np.ndarray, " T"]
    events: tuple[str, ...]

    @property
    def n_subjects(self) -> int:
        return int(self.present.shape[0])

    @property
    def n_frames(self) -> int:
        return len(self.assignment)

    def voxel_frames(self) -> Int[np.ndarray, " S"]:
        """Every subject's voxels summed over the frames (how much of the capture it is)."""
        return np.array([sum(int(np.count_nonzero(a == s)) for a in self.assignment) for s in range(self.n_subjects)])

    def beside(self, volumes: Sequence[Volume], s: int, t: int) -> Float[np.ndarray, "M 3"]:
        """The voxel centres (mm) of frame ``t``'s other subjects (what lies beside subject ``s``)."""
        a = self.assignment[t]
        return volumes[t].points()[(a >= 0) & (a != s)]

    def volume(self, volumes: Sequence[Volume], s: int, t: int) -> Volume:
        """Subject ``s``'s voxels of frame ``t`` (``volumes`` as tracked), on a grid cropped around them."""
        v = volumes[t]
        idx = v.indices()[self.assignment[t] == s]
        if len(idx) == 0:
            raise InvalidInputError(f"subject {s} has no voxels in frame {t} (see Tracking.present)")
        occ = np.zeros(v.shape, dtype=bool)
        occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        return Volume(occ, v.voxel_size, v.origin).cropped(pad=1)


@dataclass
class _Track:
    centroid: np.ndarray
    velocity: np.ndarray
    points: np.ndarray
    last: int
    missed: int = 0


def _nearest_component(pts, comp, n: int, centres) -> list[int]:
    """Per predicted centroid the body component with the voxel nearest to it (-1: none)."""
    if n == 0 or not len(centres):
        return [-1] * len(centres)
    body = comp >= 0
    _, i = cKDTree(pts[body]).query(np.asarray(centres))
    return [int(c) for c in comp[body][np.atleast_1d(i)]]


def _check_volumes(volumes) -> list[Volume]:
    if isinstance(volumes, Volume):
        raise InvalidInputError("subjects are tracked over a sequence of volumes; give a list of nssjax.Volume")
    vols = list(volumes)
    if not vols:
        raise InvalidInputError("tracking subjects needs at least one volume")
    for t, v in enumerate(vols):
        if not isinstance(v, Volume):
            raise InvalidInputError(f"frame {t} is a {type(v).__name__}, not an nssjax.Volume")
    return vols


def _predict(tracks: list[_Track], t: int, cfg: TrackConfig, comp, n: int, pts, h: float):
    """Each subject's predicted centroid and voxels in frame ``t`` (constant velocity, extrapolated at
    most ``max_extrapolate`` frames) and the share of its predicted voxels each component holds."""
    pred_c, pred_p, overlap = [], [], np.zeros((len(tracks), n))
    body = comp >= 0
    tree = cKDTree(pts[body]) if body.any() else None
    for k, tr in enumerate(tracks):
        c = tr.centroid + tr.velocity * min(t - tr.last, cfg.max_extrapolate)
        p = tr.points + (c - tr.centroid)
        pred_c.append(c)
        pred_p.append(p)
        if tree is not None:
            dd, ii = tree.query(p, distance_upper_bound=1.5 * h)
            hit = np.isfinite(dd)
            overlap[k] = np.bincount(comp[body][ii[hit]], minlength=n)[:n] / max(len(p), 1)
    return pred_c, pred_p, overlap


def _split_joins(t, tracks, idx, pts, vs, comp, n, pred_c, pred_p, overlap, cfg, lab, joined_at, events):
    """Step 3: components holding the predicted voxels of several subjects seen in the frame before,
    split between them (``lab`` written); the components and subjects used."""
    used_c: set[int] = set()
    used_t: set[int] = set()
    near = _nearest_component(pts, comp, n, pred_c)
    for j in range(n):
        ks = [k for k in range(len(tracks)) if tracks[k].last == t - 1 and overlap[k, j] >= cfg.join_overlap]
        # or: the component nearest to several subjects' predicted centroids, as large as most of
        # their bodies together (one body whose neighbour left the box is not)
        close = [k for k in range(len(tracks)) if tracks[k].last == t - 1 and near[k] == j]
        size = int(np.count_nonzero(comp == j))
        if len(close) >= 2 and size >= JOIN_SIZE * sum(len(tracks[k].points) for k in close):
            ks = sorted(set(ks) | set(close))
        if len(ks) < 2:
            continue
        where = np.flatnonzero(comp == j)
        part = split_joined(idx[where], pts[where], [pred_p[k] for k in ks], vs, cfg.seed_margin_voxels)
        for i, k in enumerate(ks):
            lab[where[part == i]] = k
            joined_at.append((k, t))
        used_c.add(j)
        used_t.update(ks)
        events.append((t, "subjects {ks} joined in one volume; split between them", tuple(ks)))
    return used_c, used_t


def _assign(t, tracks, comp, n, cent, pred_c, overlap, cfg, lab, used_c, used_t, events) -> None:
    """Step 2's one-to-one assignment of the other components and subjects: centroid distance within
    the gate, or the predicted voxels held (Hungarian); ``lab`` and ``used_c`` written."""
    free_t = [k for k in range(len(tracks)) if k not in used_t]
    free_c = [j for j in range(n) if j not in used_c]
    big = 1e18
    cost = np.full((len(free_t), len(free_c)), big)
    for a, k in enumerate(free_t):
        tr = tracks[k]
        gate = cfg.gate_mm + cfg.gate_growth_mm * (t - tr.last - 1)
        for b, j in enumerate(free_c):
            dist = float(np.linalg.norm(cent[j] - pred_c[k]))
            if t - tr.last > 1:
                dist = min(dist, float(np.linalg.norm(cent[j] - tr.centroid)))
            if dist <= gate or overlap[k, j] >= cfg.join_overlap:
                cost[a, b] = dist
    if not cost.size:
        return
    ra, cb = linear_sum_assignment(cost)
    for a, b in zip(ra, cb, strict=True):
        if cost[a, b] < big:
            k, j = free_t[a], free_c[b]
            lab[comp == j] = k
            used_c.add(j)
            if t - tracks[k].last > 1:
                events.append((t, f"subject {{ks}} back after {t - tracks[k].last - 1} missing frame(s)", (k,)))


def _update_tracks(t, tracks, idx, pts, vs, comp, n, cent, lab, used_c, cfg, joined_at, events) -> None:
    """New subjects for the components left over (a component holding several bodies side by side,
    ``body_cores``, split between them and flagged joined), then every seen subject's centroid,
    velocity and voxels from its voxels of frame ``t``."""
    for j in range(n):
        if j in used_c:
            continue
        where = np.flatnonzero(comp == j)
        cores = body_cores(idx[where], pts[where], vs, cfg.core_depth_mm, cfg.core_apart_mm)
        part = (split_joined(idx[where], pts[where], cores, vs, cfg.seed_margin_voxels) if cores
                else np.zeros(len(where), dtype=np.int64))  # fmt: skip
        ks = []
        for i in range(max(len(cores), 1)):
            k = len(tracks)
            mine = where[part == i]
            tracks.append(_Track(pts[mine].mean(axis=0) if cores else cent[j], np.zeros(3), pts[mine], t))
            lab[mine] = k
            ks.append(k)
            if cores:
                joined_at.append((k, t))
        if cores:
            msg = (f"one volume holds {len(cores)} bodies side by side (torsos at least {cfg.core_apart_mm:g} mm "
                   "apart): split between new subjects {ks}")  # fmt: skip
            events.append((t, msg, tuple(ks)))
        elif t > 0:
            events.append((t, f"a new subject {{ks}} ({len(where)} voxels)", (ks[0],)))
    for k, tr in enumerate(tracks):
        mine = lab == k
        if not mine.any():
            if tr.last == t - 1:
                events.append((t, "subject {ks} not seen (outside the volume, or too small)", (k,)))
            continue
        c = pts[mine].mean(axis=0)
        if tr.last < t:
            dt = t - tr.last
            tr.velocity = (c - tr.centroid) / dt if dt <= cfg.max_extrapolate + 1 else np.zeros(3)
        tr.centroid, tr.points, tr.last = c, pts[mine], t


def _track(vols: list[Volume], cfg: TrackConfig, cameras):
    """One pass of steps 1-3 over ``vols`` in the order given: per frame the voxels' subjects, the
    events ``(step, template, subjects)``, small and ghost voxels, the joins ``(subject, step)`` and
    the number of subjects."""
    tracks: list[_Track] = []
    assignment, events, small, ghosts = [], [], [], []
    joined_at: list[tuple[int, int]] = []
    for t, vol in enumerate(vols):
        comp, n, n_small = _components(vol, int(np.ceil(cfg.min_body_mm3 / vol.voxel_volume_mm3)))
        comp, n, n_ghost = _drop_ghosts(vol, comp, n, cameras, cfg.ghost_threshold)
        small.append(n_small)
        ghosts.append(n_ghost)
        if n_ghost:
            events.append((t, f"{n_ghost} voxels in ghost piece(s) of the hull no camera sees apart; left out", ()))
        idx, pts, vs = vol.indices(), vol.points(), vol.voxel_size
        cent = np.array([pts[comp == j].mean(axis=0) for j in range(n)]).reshape(n, 3)
        lab = np.full(len(pts), -1, dtype=np.int64)
        pred_c, pred_p, overlap = _predict(tracks, t, cfg, comp, n, pts, float(np.max(vs)))
        used_c, used_t = _split_joins(t, tracks, idx, pts, vs, comp, n, pred_c, pred_p, overlap, cfg, lab, joined_at,
                                      events)  # fmt: skip
        _assign(t, tracks, comp, n, cent, pred_c, overlap, cfg, lab, used_c, used_t, events)
        _update_tracks(t, tracks, idx, pts, vs, comp, n, cent, lab, used_c, cfg, joined_at, events)
        assignment.append(lab)
    return assignment, events, small, ghosts, joined_at, len(tracks)


def _first_seen(assignment: list[np.ndarray], n_subjects: int) -> tuple[np.ndarray, np.ndarray]:
    """Per subject the first frame it has voxels in and its first voxel's index there (len and 0
    for a subject never seen)."""
    frame = np.full(n_subjects, len(assignment), dtype=np.int64)
    index = np.zeros(n_subjects, dtype=np.int64)
    for t, a in enumerate(assignment):
        for s in np.unique(a[a >= 0]):
            if frame[s] > t:
                frame[s], index[s] = t, int(np.flatnonzero(a == s)[0])
    return frame, index


def _appearing(assignment: list[np.ndarray], n_subjects: int) -> int:
    """Subjects first seen after the pass's first frame: a body that walked in, or one that was
    part of another's volume until the two came apart."""
    return int(np.count_nonzero(_first_seen(assignment, n_subjects)[0] > 0))


def track_subjects(volumes: Sequence[Volume], config: TrackConfig | None = None, *, cameras=None) -> Tracking:
    """Bodies of every frame, tracked from frame to frame (steps 1-3 of ``nssjax.sequence.subjects``);
    ``cameras`` (the ``nssjax.capture.Rig`` the volumes were carved with) removes the hull's ghosts
    between bodies first.

    With ``TrackConfig.both_ways`` the frames are also tracked from the last one back, and that pass
    is kept when fewer subjects appear after its start: two bodies joined in the first frames and
    apart later are one subject to the forward pass until they part, and two to the backward pass,
    which splits the joined frames between them."""
    cfg = config or TrackConfig()
    if not isinstance(cfg, TrackConfig):
        raise InvalidInputError(f"config must be a TrackConfig, got {type(config).__name__}")
    vols = _check_volumes(volumes)
    T = len(vols)
    assignment, events, small, ghosts, joined_at, S = _track(vols, cfg, cameras)
    frame = list(range(T))
    note = []
    if cfg.both_ways and T > 1:
        ahead = _appearing(assignment, S)
        if ahead:
            back = _track(vols[::-1], cfg, cameras)
            behind = _appearing(back[0], back[5])
            if behind < ahead:
                assignment, events, small, ghosts, joined_at, S = back
                assignment, small, ghosts = assignment[::-1], small[::-1], ghosts[::-1]
                frame = frame[::-1]
                note = [f"tracked from the last frame back: {behind} subject(s) appear after the start that way, "
                        f"{ahead} from the first frame on"]  # fmt: skip
    # subjects numbered in order of first appearance (frame, then voxels' first index), whichever pass
    frame0, index0 = _first_seen(assignment, S)
    new_id = np.empty(S, dtype=np.int64)
    new_id[np.lexsort((index0, frame0))] = np.arange(S)
    assignment = [frozen(np.where(a >= 0, new_id[np.maximum(a, 0)], -1) if S else a) for a in assignment]
    lines = note + [
        f"frame {frame[t]}: " + msg.format(ks=", ".join(str(int(new_id[k])) for k in ks))
        for t, msg, ks in sorted(events, key=lambda e: (frame[e[0]], e[0]))
    ]
    present = np.zeros((S, T), dtype=bool)
    cents = np.full((S, T, 3), np.nan)
    for t, (a, vol) in enumerate(zip(assignment, vols, strict=True)):
        pts = vol.points()
        for s in np.unique(a[a >= 0]):
            present[s, t] = True
            cents[s, t] = pts[a == s].mean(axis=0)
    joined = np.zeros((S, T), dtype=bool)
    for k, t in joined_at:
        joined[new_id[k], frame[t]] = True
    returns = np.array([int(np.count_nonzero(np.diff(present[s].astype(int)) == 1)) for s in range(S)], dtype=np.int64)
    return Tracking(
        assignment=tuple(assignment),
        present=frozen(present),
        joined=frozen(joined),
        centroids=frozen(cents),
        returns=frozen(returns),
        small_voxels=frozen(np.array(small, dtype=np.int64)),
        ghost_voxels=frozen(np.array(ghosts, dtype=np.int64)),
        events=tuple(lines),
    )
