"""The ghost-limb test's threshold (``Config.ghost_threshold``), chosen by leave-one-clip-out.

Every candidate limb of the first NSS curve of each frame is one sample: its exclusivity (the
share of its projection, in its best camera, that no other part of the hull covers;
``nssjax.skeleton.ghosts``) and, on synthetic clips, its truth: a *ghost* when most of its
voxels lie more than one voxel from the body (the directly voxelized frame on the same grid).
Synthetic clips: the capsule body driven by the shared BVH clips and the procedural motions,
rendered by a 4- and an 8-camera three-sided rig (``eval_accuracy.rig_for``) and carved.

Leave-one-clip-out: for each clip, the threshold that classifies the other clips' limbs best
(balanced accuracy, ties to the middle of the best interval) is scored on the held-out clip
(its balanced accuracy, ghosts kept, real limbs removed). The real recording
(``pose2sim_balancing``, carved with its shared masks at 25 mm) has no voxel truth: it is held
out whole, scored by the limb counts and postures the threshold chosen on all synthetic clips
gives it.

    python experiments/eval_ghosts.py --frames 8 --md experiments/results/ghosts.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import eval_accuracy as EA  # noqa: E402

import nssjax  # noqa: E402
import nssjax.synth as S  # noqa: E402
from nssjax.pipeline import footprints  # noqa: E402
from nssjax.skeleton.ghosts import limb_exclusivity  # noqa: E402
from nssjax.synth.bvh_body import bvh_motion  # noqa: E402

GRID = np.round(np.linspace(0.05, 0.8, 76), 3)


def _samples(vols, truth_sets, rig, origin_of) -> list[dict]:
    out = []
    for t, v in enumerate(vols):
        r = nssjax.run(v, nssjax.Config(retry_topology=False), throw=False)
        if r.skeleton is None or not r.skeleton.limbs:
            continue
        cur = r.skeleton
        pts = v.points()[r.embedding.point_indices]
        labels = np.asarray(cur.branch)[np.asarray(cur.point_node)]
        uv, rad = footprints(rig, pts, float(np.max(v.voxel_size)))
        ex = limb_exclusivity(uv, rad, labels, cur.n_limbs).max(axis=0)
        if truth_sets is not None:
            key = np.round((pts - origin_of) / v.voxel_size).astype(np.int64)
            real = np.array([tuple(k) in truth_sets[t] for k in key])
        for k in range(cur.n_limbs):
            s = {"frame": t, "limb": k, "n": int((labels == k).sum()), "exclusivity": float(ex[k])}
            if truth_sets is not None:
                s["ghost"] = bool(np.mean(~real[labels == k]) > 0.5)
            out.append(s)
    return out


def _truth(seq, origin_of, voxel) -> list[set]:
    """Per frame the grid cells (on the carved grid) within one voxel of the direct body."""
    sets = []
    off = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)])
    for f in seq.frames:
        key = np.round((f.volume.points() - origin_of) / voxel).astype(np.int64)
        sets.append({tuple(x) for x in (key[:, None, :] + off[None]).reshape(-1, 3)})
    return sets


def ring_rig(seq, n: int = 4):
    """The shared recording's layout (``synth.ring_rig``) around the motion's middle at 0.9 m."""
    lo = np.min([f.volume.origin for f in seq.frames], axis=0)
    hi = np.max([f.volume.origin + (np.array(f.volume.shape) - 1) * f.volume.voxel_size for f in seq.frames], axis=0)
    return S.ring_rig(np.r_[(lo[:2] + hi[:2]) / 2, 900.0], n)


def carved(seq, sources, rig, voxel):
    """Silhouettes from ``rig`` carved on the direct frames' grid grown by 300 mm (down to z = 0)."""
    from nssjax.capture import Carver, VoxelGrid

    v0 = seq.frames[0].volume
    vs = np.asarray(v0.voxel_size, dtype=np.float64)
    k = np.ceil(300.0 / vs).astype(int)
    k_floor = np.r_[k[:2], int(np.floor(v0.origin[2] / vs[2]))]
    shape = np.array(v0.shape) + k + k_floor
    grid = VoxelGrid(tuple(shape.tolist()), vs, v0.origin - k_floor * vs)
    sils = [S.render_silhouettes(rig, src) for src in sources]
    return Carver(rig, grid).carve([np.stack([s[c] for s in sils]) for c in range(len(rig))])


def synthetic_clip(name, motion, rig_kind, voxel) -> list[dict]:
    seq, sources = EA.synthesize(motion, "capsules", voxel, None)
    if rig_kind == "ring4":
        rig = ring_rig(seq, 4)
        vols = carved(seq, sources, rig, voxel)
    else:
        vols = EA.carved_volumes(seq, sources, int(rig_kind), voxel, None)
        rig = EA.rig_for(seq, int(rig_kind))
    origin = vols[0].origin
    return _samples(vols, _truth(seq, origin, vols[0].voxel_size), rig, origin)


def balanced(ex, ghost, thr) -> float:
    removed = ex < thr
    tpr = np.mean(removed[ghost]) if ghost.any() else 1.0
    tnr = np.mean(~removed[~ghost]) if (~ghost).any() else 1.0
    return 0.5 * (tpr + tnr)


def choose(ex, ghost) -> float:
    scores = np.array([balanced(ex, ghost, g) for g in GRID])
    best = np.flatnonzero(scores >= scores.max() - 1e-12)
    return float(np.median(GRID[best]))


def real_volumes(voxel) -> tuple[list, object]:
    """The shared recording's frames 0:100:3 carved from its shared masks (at least 3 of 4 views,
    a hand-set box around the subject), and its rig."""
    import cv2

    from nssjax.capture import Carver, CarveSettings, VoxelGrid, read_rig

    D = EA.SHARED / "multiview" / "pose2sim_balancing"
    rig = read_rig(D / "calibration" / "Calib_qualisys.toml")
    sizes = []
    for n in range(1, 5):
        cap = cv2.VideoCapture(str(D / "videos" / f"cam0{n}.mp4"))
        sizes.append((int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))))
        cap.release()
    rig = rig.with_image_sizes(sizes)
    frames = list(range(0, 100, 3))
    masks = [
        np.stack([cv2.imread(str(D / "masks_mediapipe_pose" / f"cam0{c}" / f"{f:04d}.png"), 0) > 0 for f in frames])
        for c in range(1, 5)
    ]
    grid = VoxelGrid.from_bounds([-2200, -1200, -100], [200, 1200, 2400], voxel)
    return Carver(rig, grid, CarveSettings(min_views=3)).carve(masks), rig


def real_clip(thr, voxel) -> dict:
    """Limb counts and postures on the shared recording at ``thr`` (carved with its masks)."""
    vols, rig = real_volumes(voxel)
    counts, postures, before = [], 0, []
    cfg = nssjax.Config(ghost_threshold=thr)
    for v in vols:
        r = nssjax.run(v, cfg, throw=False, cameras=rig)
        before.append(len(r.ghosts.exclusivity) if r.ghosts is not None else r.n_limbs)
        counts.append(r.n_limbs)
        postures += r.posture is not None
    return {"frames": len(vols), "limbs_before": before, "limbs_after": counts, "postures": postures}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=8, help="frames per synthetic clip (10 Hz)")
    ap.add_argument("--voxel-mm", type=float, default=25.0)
    ap.add_argument(
        "--rigs", nargs="+", default=["ring4", "4"],
        help="ring4: 4 portrait cameras around (the real recording's layout); N: an N-camera three-sided rig",
    )  # fmt: skip
    ap.add_argument("--json", type=Path, default=HERE / "results" / "ghosts.json")
    ap.add_argument("--md", type=Path, default=HERE / "results" / "ghosts.md")
    args = ap.parse_args(argv)
    clips = {}
    t0 = time.perf_counter()
    motions = {}
    for p in sorted((EA.SHARED / "bvh").glob("*.bvh")):
        motions[p.stem] = lambda p=p: bvh_motion(p, fps=10.0, max_frames=args.frames)
    for name in ("waving", "walking", "jumping_jacks"):
        motions[name] = lambda name=name: S.PROCEDURAL_MOTIONS[name](n_frames=args.frames, fps=10.0)
    for name, make in motions.items():
        m = make()
        for nc in args.rigs:
            key = f"{name} ({nc})"
            try:
                samples = synthetic_clip(name, m, nc, args.voxel_mm)
            except Exception as exc:  # a clip that does not map is reported, not fatal
                print(f"{key}: skipped ({exc})", flush=True)
                continue
            clips[key] = samples
            g = sum(s["ghost"] for s in samples)
            print(f"{key}: {len(samples)} limbs, {g} ghosts ({time.perf_counter() - t0:.0f} s)", flush=True)
    names = list(clips)
    rows = []
    for held in names:
        tr = [s for n in names if n != held for s in clips[n]]
        thr = choose(np.array([s["exclusivity"] for s in tr]), np.array([s["ghost"] for s in tr]))
        te = clips[held]
        ex, gh = np.array([s["exclusivity"] for s in te]), np.array([s["ghost"] for s in te])
        removed = ex < thr
        rows.append({
            "clip": held, "limbs": len(te), "ghosts": int(gh.sum()), "threshold": thr,
            "held_out_balanced": balanced(ex, gh, thr),
            "ghosts_kept": int((~removed & gh).sum()), "real_removed": int((removed & ~gh).sum()),
        })  # fmt: skip
    allx = np.array([s["exclusivity"] for n in names for s in clips[n]])
    allg = np.array([s["ghost"] for n in names for s in clips[n]])
    thr_all = choose(allx, allg)
    real = real_clip(thr_all, args.voxel_mm)
    real_at = {t: real_clip(t, args.voxel_mm)["postures"] for t in (0.2, 0.3, 0.5)}
    summary = {
        "threshold_all_synthetic": thr_all,
        "in_sample_balanced": balanced(allx, allg, thr_all),
        "held_out_balanced_mean": float(np.mean([r["held_out_balanced"] for r in rows])),
        "held_out_balanced_min": float(np.min([r["held_out_balanced"] for r in rows])),
        "thresholds_chosen": sorted({r["threshold"] for r in rows}),
        "ghost_exclusivity_quartiles": np.percentile(allx[allg], [25, 50, 75, 95]).round(3).tolist(),
        "real_exclusivity_quartiles": np.percentile(allx[~allg], [5, 25, 50, 75]).round(3).tolist(),
        "real_recording": real,
        "real_recording_postures_at": real_at,
        "seconds": time.perf_counter() - t0,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    _write_md(args.md, summary, rows, args)
    print(json.dumps(summary, indent=1))
    return 0


def _write_md(path: Path, s: dict, rows: list[dict], args) -> None:
    real = s["real_recording"]
    lines = [
        "# Ghost limbs of carved hulls: the exclusivity threshold by leave-one-clip-out",
        "",
        f"`python experiments/eval_ghosts.py --frames {args.frames} --voxel-mm {args.voxel_mm:g}` "
        f"({s['seconds']:.0f} s). Samples: every limb of the first NSS curve of each frame (capsule body, "
        f"{args.voxel_mm:g} mm, rigs {', '.join(args.rigs)}: `ring4` = 4 portrait cameras around at diagonal azimuths "
        "as in the shared recording, N = the N-camera three-sided rig of the accuracy harness; carved); a limb is a "
        "ghost when most of its voxels lie more than one voxel from the directly voxelized body.",
        "",
        f"- threshold chosen on all synthetic clips: **{s['threshold_all_synthetic']:.3f}** (in-sample balanced "
        f"accuracy {s['in_sample_balanced']:.3f})",
        f"- leave-one-clip-out balanced accuracy: mean **{s['held_out_balanced_mean']:.3f}**, worst clip "
        f"{s['held_out_balanced_min']:.3f}; thresholds chosen {s['thresholds_chosen']}",
        f"- exclusivity of ghosts (quartiles, 95th percentile): {s['ghost_exclusivity_quartiles']}; of the body's "
        f"limbs (5th, 25th, 50th, 75th percentiles): {s['real_exclusivity_quartiles']}",
        f"- the real recording (held out whole; 34 frames at 25 mm from its shared masks): postures "
        f"{real['postures']} of {real['frames']}; limbs per frame before the test "
        f"{dict(sorted(_count(real['limbs_before']).items()))}, "
        f"after {dict(sorted(_count(real['limbs_after']).items()))}"
        f"; postures at other thresholds {s['real_recording_postures_at']}",
        "",
        "| held-out clip | limbs | ghosts | threshold (other clips) | held-out balanced acc. | ghosts kept | "
        "body limbs removed |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['clip']} | {r['limbs']} | {r['ghosts']} | {r['threshold']:.3f} | {r['held_out_balanced']:.3f} | "
            f"{r['ghosts_kept']} | {r['real_removed']} |"
        )
    path.write_text("\n".join(lines) + "\n")


def _count(xs):
    out: dict = {}
    for x in xs:
        out[x] = out.get(x, 0) + 1
    return out


if __name__ == "__main__":
    sys.exit(main())
