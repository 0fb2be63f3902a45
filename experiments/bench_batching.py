"""Frames one by one or batched under ``jax.vmap``: landmark geodesics of a walking sequence.

Issue 5 asks that a sequence's frames run batched under ``vmap`` where shapes allow. The
landmark geodesics are the JAX stage that dominates a frame (NSS and posture are host-side
tree edits), so this measures both of its kernels on B consecutive frames of the procedural
walk, padded to one shape (the largest frame's size bucket and neighbour width):

- ``gauss_seidel``: ``gauss_seidel_sources_padded`` (the default kernel), frame by frame and
  ``jax.vmap`` over the stacked frames;
- ``relax``: the Jacobi relaxation ``_relax_sources`` (the reference kernel, no ``cond``), the
  same two ways.

Seconds per frame are medians of ``--repeats`` steady-state runs, compile time apart (first
call minus steady); the batched distances are checked equal to the frame-by-frame ones.

The whole frame step (``--steps frames``): ``run_sequence``'s per-frame stage
(``nssjax.frames_batched.run_frames``: graph, Isomap, NSS, curve, posture of every frame) on the
same B frames with ``Config.frame_batching`` ``"loop"``, ``"vmap"`` (``frame_batch_size`` B) and
``"map"`` (``lax.map``, ``--map-batch`` frames a step), the loop first so that the batched runs'
first calls compile only their batched kernels; the Results are checked equal to the loop's
(statuses, embeddings, curves, postures).

    python experiments/bench_batching.py --voxel-mm 50 25 --frames 8 --relax-at 50
    # writes experiments/results/batching_cpu.{json,md} (after each step and mode)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import nssjax
from nssjax.frames_batched import frame_batching, run_frames
from nssjax.io.atomic import atomic_open
from nssjax.manifold import _gauss_seidel as gs
from nssjax.manifold import gauss_seidel, maxmin_landmarks, relaxation, volume_graph
from nssjax.manifold._padding import bucket_size, padded_lists
from nssjax.synth import synthesize
from nssjax.synth.motions import walking

OUT = Path(__file__).resolve().parent / "results"


def _pad_cols(a: np.ndarray, width: int, fill) -> np.ndarray:
    extra = width - a.shape[1]
    if extra == 0:
        return a
    return np.concatenate([a, np.broadcast_to(fill, (a.shape[0], extra)).astype(a.dtype)], axis=1)


def _frames(voxel_mm: float, n_frames: int, n_landmarks: int):
    """Per-frame kernel inputs, padded to one shape, and the sources in sweep order."""
    seq = synthesize(walking(n_frames=n_frames), voxel_mm=voxel_mm)
    graphs = [volume_graph(f.volume) for f in seq.frames]
    n_pad = max(bucket_size(g.n, 128) for g in graphs)
    gs_tabs, gs_src, rx_tabs, rx_src = [], [], [], []
    for g in graphs:
        lm = maxmin_landmarks(g.points, n_landmarks)
        tables, pos, _ = gauss_seidel._tables(g, n_pad, 16, jnp.float32)
        gs_tabs.append([np.asarray(t) for t in tables])
        gs_src.append(np.sort(pos[lm]).astype(np.int32))
        nbr, w = padded_lists(g, n_pad, jnp.float32)
        rx_tabs.append([np.asarray(nbr), np.asarray(w)])
        rx_src.append(lm.astype(np.int32))
    own = np.arange(n_pad, dtype=np.int32)[:, None]
    K = max(t[0].shape[1] for t in gs_tabs)
    width = max(t[3].shape[1] for t in gs_tabs)
    for t in gs_tabs:  # extra slots: a node's own index at weight 0 (changes nothing)
        t[0], t[1] = _pad_cols(t[0], K, own), _pad_cols(t[1], K, np.float32(0))
        t[3] = _pad_cols(t[3], width, t[3][:, :1])  # a group's own index again
    K = max(t[0].shape[1] for t in rx_tabs)
    for t in rx_tabs:
        t[0], t[1] = _pad_cols(t[0], K, own), _pad_cols(t[1], K, np.float32(np.inf))
    stack = lambda tabs: [jnp.asarray(np.stack([t[i] for t in tabs])) for i in range(len(tabs[0]))]  # noqa: E731
    return ([g.n for g in graphs], n_pad, stack(gs_tabs), jnp.asarray(np.stack(gs_src)),
            stack(rx_tabs), jnp.asarray(np.stack(rx_src)))


def _time(fn, repeats: int):
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    med = statistics.median(times)
    return out, med, max(first - med, 0.0)


def bench(voxel_mm: float, n_frames: int, n_landmarks: int, repeats: int, relax: bool) -> list[dict]:
    ns, n_pad, gs_tabs, gs_src, rx_tabs, rx_src = _frames(voxel_mm, n_frames, n_landmarks)
    B = len(ns)
    chunk = min(128, n_landmarks)
    kernels = {
        "gauss_seidel": (partial(gs.gauss_seidel_sources_padded, group=16, chunk=chunk), gs_tabs, gs_src),
        "relax": (partial(relaxation._relax_sources, chunk=chunk, check_every=4), rx_tabs, rx_src),
    }
    if not relax:
        del kernels["relax"]
    rows = []
    for name, (kernel, tabs, src) in kernels.items():
        one = jax.jit(kernel)
        batched = jax.jit(jax.vmap(kernel))
        def frame_by_frame(one=one, tabs=tabs, src=src):
            return [one(*[a[b] for a in tabs], src[b])[0] for b in range(B)]

        def all_at_once(batched=batched, tabs=tabs, src=src):
            return batched(*tabs, src)[0]

        per_frame, t_one, c_one = _time(frame_by_frame, repeats)
        together, t_vmap, c_vmap = _time(all_at_once, repeats)
        equal = all(np.array_equal(np.asarray(together[b]), np.asarray(per_frame[b])) for b in range(B))
        for mode, t, c in (("frame_by_frame", t_one, c_one), ("vmap", t_vmap, c_vmap)):
            rows.append(dict(kernel=name, mode=mode, voxel_mm=voxel_mm, frames=B, n_points=ns, n_pad=n_pad,
                             landmarks=n_landmarks, sec_per_frame=t / B, compile_seconds=c, equal=equal))
        print(json.dumps({k: rows[-2][k] for k in ("kernel", "voxel_mm", "sec_per_frame")}),
              json.dumps({k: rows[-1][k] for k in ("mode", "sec_per_frame")}), flush=True)
    return rows


def _same_results(a, b) -> bool:
    """The batched frame step's Results are the loop's: statuses, embeddings, curves, postures."""
    for x, y in zip(a, b, strict=True):
        if x.status is not y.status or (x.embedding is None) != (y.embedding is None):
            return False
        if x.embedding is not None and not np.array_equal(x.embedding.coords, y.embedding.coords):
            return False
        if x.skeleton is not None and not np.array_equal(x.skeleton.euclidean, y.skeleton.euclidean):
            return False
        if (x.posture is None) != (y.posture is None):
            return False
        if x.posture is not None and not np.array_equal(x.posture.local_rotations, y.posture.local_rotations):
            return False
    return True


def bench_frames(voxel_mm: float, n_frames: int, repeats: int, map_batch: int):
    """The whole frame step (run_frames) on ``n_frames`` walking frames: loop, vmap, lax.map; yields
    each mode's row as soon as it is measured."""
    vols = synthesize(walking(n_frames=n_frames), voxel_mm=voxel_mm).volumes
    ns = [int(v.occupancy.sum()) for v in vols]
    settings = {"loop": nssjax.Config(frame_batching="loop"),
                "vmap": nssjax.Config(frame_batching="vmap", frame_batch_size=n_frames),
                "map": nssjax.Config(frame_batching="map", frame_batch_size=min(map_batch, n_frames))}
    loop = None
    for mode, cfg in settings.items():
        t = time.perf_counter()
        out = run_frames(vols, cfg)
        first = time.perf_counter() - t
        times, geo = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            out = run_frames(vols, cfg)
            times.append(time.perf_counter() - t)
            geo.append(sum(float(r.timings.get("geodesics", 0.0)) for r in out))
        med = statistics.median(times)
        loop = out if loop is None else loop
        emb = [r.embedding for r in out if r.embedding is not None]
        row = dict(kernel="frame_step", mode=mode, voxel_mm=voxel_mm, frames=len(vols), n_points=ns,
                   isomap=emb[0].method if emb else None, batch_size=cfg.frame_batch_size,
                   sec_per_frame=med / len(vols), geodesic_sec_per_frame=statistics.median(geo) / len(vols),
                   compile_seconds=max(first - med, 0.0), first_call_seconds=first,
                   equal=_same_results(loop, out), ok=sum(r.ok for r in out))
        print(json.dumps({k: row[k] for k in ("kernel", "mode", "voxel_mm", "sec_per_frame", "equal")}), flush=True)
        yield row


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [
        "# Frames one by one or under jax.vmap: landmark geodesics (CPU)",
        "",
        f"Machine: {meta['machine']}. {meta['when']}. Command: `{meta['command']}`."
        + (f" Load average (1 min) {meta['load']}." if "load" in meta else ""),
        "B consecutive frames of the procedural walk, padded to one shape; seconds per frame =",
        "steady-state median / B; compile apart. Shared, noisy machine: compare within a row.",
        "",
        "| voxel | frames | N | kernel | frame by frame s/frame | vmap s/frame | vmap / frame by frame | "
        "compile s (one, vmap) | equal |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in sorted({r["voxel_mm"] for r in rows}, reverse=True):
        for k in ("gauss_seidel", "relax"):
            sel = {r["mode"]: r for r in rows if r["voxel_mm"] == v and r["kernel"] == k}
            if len(sel) < 2:
                continue
            a, b = sel["frame_by_frame"], sel["vmap"]
            lines.append(
                f"| {v:g} mm | {a['frames']} | {min(a['n_points']):,}-{max(a['n_points']):,} | {k} | "
                f"{a['sec_per_frame']:.4f} | {b['sec_per_frame']:.4f} | "
                f"{b['sec_per_frame'] / a['sec_per_frame']:.1f}x | {a['compile_seconds']:.1f}, "
                f"{b['compile_seconds']:.1f} | {'yes' if a['equal'] else 'NO'} |"
            )
    lines += [
        "",
        "Under `vmap` the kernels' row gathers become batched gathers, the `cond` that skips a",
        "Gauss-Seidel group whose inputs did not change becomes a `select` that computes both",
        "branches, and the convergence loops run until the slowest frame is done; which of these",
        "costs most was not profiled. The equal distances show the batched kernels are exact.",
    ]
    step = [r for r in rows if r["kernel"] == "frame_step"]
    if step:
        lines += [
            "",
            "## The whole frame step (`nssjax.frames_batched.run_frames`, `Config.frame_batching`)",
            "",
            "Graph, Isomap, NSS, curve and posture of every frame of the walk; the geodesics of a size",
            "bucket's frames in one compiled call (vmap: all B frames; map: `lax.map` with the batch",
            "size shown), MDS and the host stages per frame. s/frame = steady-state median / B; the",
            "geodesics column is the frames' `timings['geodesics']` (the batched call's share); compile",
            "= first call minus steady (the loop ran first, so its compile holds every stage's,",
            "the batched modes' only their batched kernels). equal: the same statuses, embeddings,",
            "curves and postures as the loop, bit for bit.",
            "",
            "| voxel | frames | N | Isomap | mode | batch | s/frame | geodesics s/frame | / loop | compile s | "
            "frames OK | equal |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for v in sorted({r["voxel_mm"] for r in step}, reverse=True):
            sel = {r["mode"]: r for r in step if r["voxel_mm"] == v}
            base = sel.get("loop")
            for mode in ("loop", "vmap", "map"):
                if mode not in sel:
                    continue
                r = sel[mode]
                ratio = f"{r['sec_per_frame'] / base['sec_per_frame']:.2f}x" if base else "-"
                lines.append(
                    f"| {v:g} mm | {r['frames']} | {min(r['n_points']):,}-{max(r['n_points']):,} | {r['isomap']} | "
                    f"{mode} | {r['batch_size'] if mode != 'loop' else '-'} | {r['sec_per_frame']:.4f} | "
                    f"{r['geodesic_sec_per_frame']:.4f} | {ratio} | {r['compile_seconds']:.1f} | "
                    f"{r['ok']}/{r['frames']} | {'yes' if r['equal'] else 'NO'} |"
                )
        fastest = {v: min((r for r in step if r["voxel_mm"] == v), key=lambda r: r["sec_per_frame"])["mode"]
                   for v in sorted({r["voxel_mm"] for r in step}, reverse=True)}
        lines += [
            "",
            "Fastest steady state here: " + ", ".join(f"{m} at {v:g} mm" for v, m in fastest.items())
            + f"; `frame_batching=\"auto\"` picks {meta.get('auto', '?')} on this backend.",
        ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--voxel-mm", type=float, nargs="+", default=[50.0, 25.0])
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--landmarks", type=int, default=256)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--relax-at", type=float, nargs="*", default=[50.0],
                   help="voxel sizes at which to time the relax kernel too (vmapped, it takes 7 s a frame at 50 mm)")
    p.add_argument("--steps", nargs="+", choices=("kernels", "frames"), default=["kernels", "frames"],
                   help="kernels: the landmark geodesic kernels alone; frames: the whole frame step")
    p.add_argument("--map-batch", type=int, default=4, help="lax.map's batch size in the frame step")
    p.add_argument("--json", type=Path, default=OUT / "batching_cpu.json")
    a = p.parse_args(argv)
    meta = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, JAX on "
                   f"{jax.default_backend()} ({jax.devices()[0].device_kind})",
        "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "command": "python experiments/bench_batching.py " + " ".join(argv or sys.argv[1:]),
        "auto": frame_batching(nssjax.Config()),
        "load": f"{os.getloadavg()[0]:.1f} at the start",
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []

    def write() -> str:  # after every step: a run stopped by a time limit keeps what it measured
        with atomic_open(a.json) as f:
            f.write(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
        md = markdown(rows, meta)
        with atomic_open(a.json.with_suffix(".md")) as f:
            f.write(md)
        return md

    for v in a.voxel_mm:
        if "kernels" in a.steps:
            rows += bench(v, a.frames, a.landmarks, a.repeats, v in a.relax_at)
            write()
        if "frames" in a.steps:
            for row in bench_frames(v, a.frames, a.repeats, a.map_batch):
                rows.append(row)
                write()
    print(write())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
