"""The frames of a sequence batched by size bucket: each frame's Isomap core in one compiled call
per bucket (``Config.frame_batching``), then the host-side stages per frame as ``nssjax.run`` does.

Vocabulary and shapes (``B`` frames a call, ``n_pad`` padded points, ``k`` intrinsic dimensions):
- a frame's *bucket* is the shape its kernels compile for: Isomap's mode (exact all pairs or
  ``L`` MaxMin landmarks, as ``Config.landmarks`` picks it for the frame's point count), the
  Gauss-Seidel padding ``n_pad`` (``manifold._padding.bucket_size``, the same the frame loop
  uses), the neighbour-list width and the source chunk; frames of one bucket stack into
  ``(B, ...)`` arrays (the tables of ``manifold._gauss_seidel.group_tables``; the list of
  groups each group reads is padded with the group's own index to a multiple of 8 slots,
  which changes nothing in the kernel);
- the *geodesics* of a bucket's frames, the JAX stage that dominates a frame, run in one
  compiled call: the all-pairs block Gauss-Seidel kernel ``(B, n_pad, n_pad)`` (exact buckets)
  or the kernel from each frame's ``L`` MaxMin landmarks ``(B, n_pad, L_pad)`` (landmark
  buckets), under ``jax.vmap`` (``"vmap"``: chunks of at most ``frame_batch_size`` frames, a
  chunk's count rounded up to a power of two by repeating its last frame, so a bucket compiles
  a few times at most) or ``lax.map`` with ``batch_size=frame_batch_size`` (``"map"``: the
  bucket's frames in one call, their count rounded up to a multiple of the batch size);
- MDS (classical: LOBPCG; Landmark MDS: its small eigenproblem and rotation on the host) and
  the residual variance then run per frame on its slice of the distances, as ``isomap`` runs
  them: under ``vmap`` LOBPCG converged in other iteration counts (batched products round
  differently) and flipped or swapped axes of some frames' embeddings;
- everything else (the neighbourhood graph, MaxMin landmarks, NSS, the curve, the posture)
  runs per frame as in the loop, through ``pipeline``'s own stages; a frame that the batched
  path does not cover (too few voxels, a disconnected rule that raises, a non-finite
  embedding) goes through ``nssjax.run`` unchanged, so its Result (and error) is the loop's.

The batched geodesics equal the loop's bit for bit, so the Results are the loop's
(``tests/test_frames_batched.py``); it is the default on a GPU or TPU only, slower on the CPU
(measured: experiments/results/design_notes.md, section "frames_batched").
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ._progress import progress as _progress
from .buckets import power_of_two, round_up
from .config import Config
from .errors import InvalidInputError, NssjaxError
from .frozenmap import FrozenMap
from .manifold._gauss_seidel import gauss_seidel_all_pairs_padded, gauss_seidel_sources_padded
from .manifold._padding import bucket_size, resolve_dtype
from .manifold.gauss_seidel import GaussSeidel, _counts, _tables
from .manifold.isomap import Embedding, _n_landmarks, _take_rows
from .manifold.landmarks import maxmin_landmarks
from .manifold.mds import classical_mds, landmark_mds, residual_variance
from .manifold.neighbours import Graph
from .pipeline import HullBeside, Result, _graph, _run_frame
from .types import Volume, frozen

__all__ = ["BATCHED_BACKENDS", "frame_batching", "embed_frames", "run_frames"]

# JAX backends on which "auto" batches the frames (jax.default_backend() names)
BATCHED_BACKENDS = ("gpu", "cuda", "rocm", "tpu")
_GS = GaussSeidel()  # the solver nssjax.run's Isomap uses (geodesics="auto")


def frame_batching(cfg: Config) -> str:
    """``"loop"``, ``"vmap"`` or ``"map"``: what ``cfg.frame_batching`` means on this backend."""
    if cfg.frame_batching != "auto":
        return cfg.frame_batching
    return "vmap" if jax.default_backend() in BATCHED_BACKENDS else "loop"


@dataclass(frozen=True, eq=False)
class _Frame:
    """One frame's graph and padded kernel inputs."""

    graph: Graph
    key: tuple
    tables: tuple  # (nbr, w, W, near) in sweep order, device arrays
    pos: np.ndarray  # (n_pad,) graph point -> sweep position
    k_pad: int
    lm_idx: np.ndarray | None  # landmark mode: MaxMin landmarks (graph points)
    sources: np.ndarray | None  # landmark mode: (L_pad,) sweep positions, -1 padding
    col_src: np.ndarray | None  # landmark mode: the source of each column
    seconds: float  # host time spent planning it (graph, tables, landmarks)


def _plan(volume, cfg: Config, dt) -> _Frame | None:
    """The frame's bucket and inputs, or None where the loop must run it (its checks raise)."""
    t0 = time.perf_counter()
    k = cfg.n_components
    try:
        if not isinstance(volume, Volume):
            return None
        volume.require_occupied(cfg.min_voxels, "nssjax.run")
        graph = _graph(volume, cfg)
        n = graph.n
        if n < cfg.min_voxels or n <= k:
            return None
        n_lm = _n_landmarks(cfg.landmarks, n)
        if n_lm is not None and not (k < n_lm <= n):
            return None
    except NssjaxError:
        return None
    group = _GS.group
    if n_lm is None:  # exact: as GaussSeidel.all_pairs pads
        chunk = _GS.chunk or (64 if n <= 2048 else 128)
        n_pad = bucket_size(n, chunk)
        tables, pos, k_pad = _tables(graph, n_pad, group, dt)
        key = ("exact", n_pad, k_pad, chunk, _width(tables[3]))
        return _Frame(graph, key, tables, pos, k_pad, None, None, None, time.perf_counter() - t0)
    lm_idx = maxmin_landmarks(graph.points, n_lm)  # as isomap's landmark mode and GaussSeidel.from_sources
    chunk = _GS.chunk or min(128, round_up(n_lm, group))
    n_pad = bucket_size(n, 64 if n <= 1024 else 128)
    tables, pos, k_pad = _tables(graph, n_pad, group, dt)
    at = pos[lm_idx]
    l_pad = round_up(n_lm, chunk)
    col_src = np.arange(l_pad, dtype=np.int32)
    col_src[:n_lm] = np.argsort(at, kind="stable")
    sources = np.full(l_pad, -1, dtype=np.int32)
    sources[:n_lm] = at[col_src[:n_lm]]
    key = ("landmark", n_pad, k_pad, chunk, _width(tables[3]), l_pad, n_lm)
    return _Frame(graph, key, tables, pos, k_pad, lm_idx, sources, col_src, time.perf_counter() - t0)


def _width(near) -> int:
    """The padded number of groups a group reads: a multiple of 8 (one compilation for most frames)."""
    return round_up(near.shape[1], 8)


def _pad_near(near: np.ndarray, width: int) -> np.ndarray:
    extra = width - near.shape[1]
    if extra == 0:
        return near
    own = np.repeat(np.arange(near.shape[0], dtype=near.dtype)[:, None], extra, axis=1)
    return np.concatenate([near, own], axis=1)  # a group's own index again: changes no maximum


def _apply(one, xs, mode: str, batch_size: int):
    return jax.vmap(one)(xs) if mode == "vmap" else lax.map(one, xs, batch_size=batch_size)


@partial(jax.jit, static_argnames=("group", "chunk", "mode", "batch_size"))
def _all_pairs_core(nbr, w, W, near, n, *, group: int, chunk: int, mode: str, batch_size: int):
    """Per frame (stacked on axis 0): all-pairs geodesics in sweep order, passes, updates."""

    def one(args):
        return gauss_seidel_all_pairs_padded(*args, group, chunk)

    return _apply(one, (nbr, w, W, near, n), mode, batch_size)


@partial(jax.jit, static_argnames=("group", "chunk", "mode", "batch_size"))
def _sources_core(nbr, w, W, near, sources, *, group: int, chunk: int, mode: str, batch_size: int):
    """Per frame (stacked on axis 0): node-major geodesics from its sources, passes, updates."""

    def one(args):
        return gauss_seidel_sources_padded(*args, group, chunk)

    return _apply(one, (nbr, w, W, near, sources), mode, batch_size)


def _calls(frames: list[_Frame], mode: str, batch_size: int) -> list[tuple[list[_Frame], int]]:
    """The frames of one bucket cut into calls: ``(frames, stacked count)``."""
    if mode == "map":
        return [(frames, round_up(len(frames), batch_size))]
    out = []
    for i in range(0, len(frames), batch_size):
        part = frames[i : i + batch_size]
        out.append((part, min(batch_size, power_of_two(len(part)))))
    return out


def _stack(frames: list[_Frame], count: int, width: int):
    """``(count, ...)`` device stacks of the frames' tables, the last frame repeated as padding."""
    rows = frames + [frames[-1]] * (count - len(frames))
    nbr, w, W = (jnp.stack([f.tables[i] for f in rows]) for i in range(3))  # device arrays already
    near = jnp.asarray(np.stack([_pad_near(np.asarray(f.tables[3]), width) for f in rows]))
    return rows, (nbr, w, W, near)


def _embedding(f: _Frame, Y, lam, rv: float, dt, timings: dict, info: dict) -> Embedding | None:
    """``isomap``'s Embedding of the frame from its coordinates (graph order, padded), or None
    where they are not finite (the loop then reports the frame's error)."""
    graph = f.graph
    n = graph.n
    coords = np.asarray(Y)[:n]
    if not np.all(np.isfinite(coords)):
        return None
    mask = np.zeros(graph.n_input, dtype=bool)
    mask[graph.point_indices] = True
    timings["total"] = sum(timings.values())
    return Embedding(
        coords=frozen(coords),
        points=frozen(graph.points),
        point_indices=frozen(graph.point_indices),
        mask=frozen(mask),
        eigenvalues=frozen(np.asarray(lam)),
        residual_variance=float(rv),
        method="exact" if f.lm_idx is None else "landmark",
        landmark_indices=None if f.lm_idx is None else frozen(f.lm_idx),
        dropped=graph.dropped,
        timings=FrozenMap(timings),
        info=FrozenMap({"dtype": str(dt), "n_graph_edges": graph.n_edges, **info}),
    )


def _run_exact(frames, mode, batch_size, k, dt, out: dict) -> None:
    _, n_pad, k_pad, chunk, width = frames[0].key
    for part, count in _calls(frames, mode, batch_size):
        t = time.perf_counter()
        rows, tabs = _stack(part, count, width)
        n = jnp.asarray([f.graph.n for f in rows], jnp.int32)
        R, passes, updates = jax.block_until_ready(
            _all_pairs_core(*tabs, n, group=_GS.group, chunk=chunk, mode=mode, batch_size=batch_size)
        )
        passes, updates = np.asarray(passes), np.asarray(updates)
        share = (time.perf_counter() - t) / len(part)
        for b, f in enumerate(part):  # classical MDS and the residual as isomap's exact mode runs them
            sweeps, ops = _counts(passes[b], updates[b], n_pad, _GS.group, chunk, k_pad)
            D = R[b]
            valid = jnp.arange(n_pad) < f.graph.n
            t = time.perf_counter()
            Yk, lam, iters = classical_mds(D, k, valid=valid)
            Y = jax.block_until_ready(_take_rows(Yk, jnp.asarray(f.pos)))
            t_mds = time.perf_counter() - t
            t = time.perf_counter()
            rv = float(residual_variance(D, Yk, Yk, valid, valid))
            timings = {"graph": f.seconds, "geodesics": share, "mds": t_mds, "residual": time.perf_counter() - t}
            info = {"method": _GS.name, "sweeps": sweeps, "minplus_ops": ops, "mds_iterations": int(iters),
                    "frame_batching": mode, "batched_frames": len(part)}  # fmt: skip
            out[id(f)] = _embedding(f, Y, lam, rv, dt, timings, info)


def _run_landmark(frames, mode, batch_size, k, dt, out: dict) -> None:
    _, n_pad, k_pad, chunk, width, l_pad, n_lm = frames[0].key
    for part, count in _calls(frames, mode, batch_size):
        t = time.perf_counter()
        rows, tabs = _stack(part, count, width)
        src = jnp.asarray(np.stack([f.sources for f in rows]))
        D, passes, updates = jax.block_until_ready(
            _sources_core(*tabs, src, group=_GS.group, chunk=chunk, mode=mode, batch_size=batch_size)
        )
        passes, updates = np.asarray(passes), np.asarray(updates)
        share = (time.perf_counter() - t) / len(part)
        for b, f in enumerate(part):  # Landmark MDS and the residual as isomap's landmark mode runs them
            sweeps, ops = _counts(passes[b], updates[b], n_pad, _GS.group, chunk, k_pad)
            DLn = D[b] if l_pad == n_lm else D[b, :, :n_lm]
            col_src = f.col_src[:n_lm]
            valid = jnp.arange(n_pad) < f.graph.n
            lm_rows = jnp.asarray(f.pos[f.lm_idx[col_src]], jnp.int32)
            t = time.perf_counter()
            Yk, lam = landmark_mds(DLn, lm_rows, k, valid=valid, rank=col_src)
            Y = jax.block_until_ready(_take_rows(Yk, jnp.asarray(f.pos)))
            t_mds = time.perf_counter() - t
            t = time.perf_counter()
            rv = float(residual_variance(DLn, Yk, Yk[lm_rows], valid))
            timings = {"graph": f.seconds, "geodesics": share, "mds": t_mds, "residual": time.perf_counter() - t}
            info = {"method": f"{_GS.name}_landmarks", "sweeps": sweeps, "minplus_ops": ops, "n_landmarks": n_lm,
                    "frame_batching": mode, "batched_frames": len(part)}  # fmt: skip
            out[id(f)] = _embedding(f, Y, lam, rv, dt, timings, info)


def embed_frames(volumes: Sequence, cfg: Config, mode: str | None = None) -> list[tuple[Graph, Embedding] | None]:
    """Each frame's ``(graph, embedding)`` by the batched kernels, as ``nssjax.run`` would compute
    them one at a time (None for a frame the loop must run: see the module docstring).

    ``mode``: ``"vmap"`` or ``"map"``; None: ``cfg.frame_batching`` (which must then not mean the loop).
    """
    mode = frame_batching(cfg) if mode is None else mode
    if mode not in ("vmap", "map"):
        raise ValueError(f"embed_frames batches frames: mode must be 'vmap' or 'map', got {mode!r}")
    dt = resolve_dtype(cfg.jax_dtype)
    plans = [_plan(v, cfg, dt) for v in volumes]
    buckets: dict[tuple, list[_Frame]] = defaultdict(list)
    for f in plans:
        if f is not None:
            buckets[f.key].append(f)
    out: dict[int, Embedding | None] = {}
    for key, frames in buckets.items():
        run_bucket = _run_exact if key[0] == "exact" else _run_landmark
        run_bucket(frames, mode, cfg.frame_batch_size, cfg.n_components, dt, out)
    return [None if f is None or out[id(f)] is None else (f.graph, out[id(f)]) for f in plans]


def run_frames(volumes: Sequence, cfg: Config, *, progress: bool = False, cameras=None) -> list[Result]:
    """``nssjax.run(volume, cfg, throw=False, cameras=cameras)`` for every frame: one at a time
    (``frame_batching`` ``"loop"``, or ``"auto"`` on the CPU) or with the Isomap core batched by
    size bucket (:func:`embed_frames`) and the rest per frame."""
    mode = frame_batching(cfg)
    prepared = embed_frames(volumes, cfg, mode) if mode != "loop" else [None] * len(volumes)
    cams = _per_frame(cameras, len(volumes))
    return [
        _run_frame(v, cfg, throw=False, refine=None, cameras=c, prepared=p)
        for v, p, c in _progress(list(zip(volumes, prepared, cams, strict=True)), label="nssjax run",
                                 enabled=progress)  # fmt: skip
    ]


def _per_frame(cameras, n: int) -> list:
    """One ``cameras`` for every frame: a rig (or None) for all, or a list of one
    ``skeleton.ghosts.HullBeside`` per frame (a subject of several)."""
    if isinstance(cameras, (list, tuple)) and cameras and all(isinstance(c, HullBeside) for c in cameras):
        if len(cameras) != n:
            raise InvalidInputError(f"cameras: {len(cameras)} HullBeside for {n} frames; give one a frame")
        return list(cameras)
    return [cameras] * n
