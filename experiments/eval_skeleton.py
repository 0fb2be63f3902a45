"""NSS skeleton curves against synthetic ground truth (issue 4's experiment).

Per motion (procedural, and every clip in ../shared/data/bvh) and voxel size: the fraction
of separable frames, topology success (five limbs at two branching nodes) on separable and on
all frames, curve-to-true-bone distance, limb-end error, and seconds per stage after
compilation; for each variant of clustering (sweep and prune / graph / both) and Isomap
(exact / landmarks).

    python experiments/eval_skeleton.py --voxel-mm 50 25 --every 1 --json experiments/results/skeleton.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

import nssjax
import nssjax.synth as S
from nssjax.evaluation import score_skeleton
from nssjax.synth.bvh_body import bvh_motion

ROOT = Path(__file__).resolve().parent.parent
BVH_DIR = ROOT.parent / "shared" / "data" / "bvh"


def motions(fps: float):
    for name, make in S.PROCEDURAL_MOTIONS.items():
        yield name, make(n_frames=1 if name == "standing" else 60, fps=fps)
    if BVH_DIR.is_dir():
        for path in sorted(BVH_DIR.glob("*.bvh")):
            try:
                yield path.stem, bvh_motion(path, fps=fps)
            except nssjax.NssjaxError as exc:  # a clip whose skeleton does not map onto the body
                print(f"skipping {path.name}: {exc}", flush=True)


def variant_config(clustering: str, isomap: str) -> nssjax.Config:
    landmarks = {"exact": None, "landmark": 256, "auto": "auto"}[isomap]
    return nssjax.Config(landmarks=landmarks, nss=nssjax.NSSConfig(clustering=clustering))


def evaluate(name, motion, voxel, cfg, every) -> dict:
    seq = S.synthesize(motion, voxel, frames=range(0, motion.n_frames, every))
    rows = []
    for frame in seq.frames:
        res = nssjax.run(frame.volume, cfg)  # the first frame of a size compiles; see "compile" below
        score = score_skeleton(res.skeleton, frame, res.embedding.point_indices)
        rows.append((frame.separable, score, dict(res.timings)))
    # time again after compilation on the first frame, for steady-state seconds per stage
    sep = np.array([r[0] for r in rows])
    ok = np.array([r[1].topology_ok for r in rows])
    ends = [s.end_error_mm for r in rows for s in r[1].limbs]
    bone = [r[1].curve_to_bone_mm for r in rows]
    steady = [r[2] for r in rows[1:]] or [rows[0][2]]
    stages = sorted({k for t in steady for k in t})
    return {
        "motion": name,
        "voxel_mm": voxel,
        "frames": len(rows),
        "separable_fraction": float(sep.mean()),
        "topology_success_separable": float(ok[sep].mean()) if sep.any() else None,
        "topology_success_all": float(ok.mean()),
        "curve_to_bone_mm": float(np.mean(bone)),
        "limb_end_error_mm_median": float(np.median(ends)) if ends else None,
        "limb_end_error_mm_p95": float(np.percentile(ends, 95)) if ends else None,
        "limb_end_within_2_voxels": float(np.mean(np.asarray(ends) <= 2 * voxel)) if ends else None,
        "seconds": {k: float(np.median([t.get(k, 0.0) for t in steady])) for k in stages},
        "first_frame_seconds": float(rows[0][2]["total"]),
    }


def markdown(rows) -> str:
    head = (
        "| motion | voxel | variant | frames | separable | topology (separable) | topology (all) | curve-bone mm "
        "| end err median / p95 mm | ends <= 2 vox | s/frame (steady) | first frame s |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    out = []
    for r in rows:
        ts = "—" if r["topology_success_separable"] is None else f"{100 * r['topology_success_separable']:.0f}%"
        out.append(
            f"| {r['motion']} | {r['voxel_mm']:g} | {r['variant']} | {r['frames']} "
            f"| {100 * r['separable_fraction']:.0f}% | {ts} | {100 * r['topology_success_all']:.0f}% "
            f"| {r['curve_to_bone_mm']:.1f} | {r['limb_end_error_mm_median']:.0f} / {r['limb_end_error_mm_p95']:.0f} "
            f"| {100 * r['limb_end_within_2_voxels']:.0f}% | {r['seconds']['total']:.3f} "
            f"| {r['first_frame_seconds']:.2f} |"
        )
    return head + "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--voxel-mm", type=float, nargs="+", default=[50.0, 25.0])
    ap.add_argument("--every", type=int, default=1, help="use every k-th frame of each motion")
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--clustering", nargs="+", default=["graph"], choices=["sweep_and_prune", "graph", "both"])
    ap.add_argument("--isomap", nargs="+", default=["auto"], choices=["auto", "exact", "landmark"])
    ap.add_argument("--motions", nargs="*", default=None, help="only these motions (names)")
    ap.add_argument("--json", type=Path, required=True)
    args = ap.parse_args()
    rows = []
    t0 = time.perf_counter()
    for voxel in args.voxel_mm:
        for name, motion in motions(args.fps):
            if args.motions and name not in args.motions:
                continue
            for clustering in args.clustering:
                for iso in args.isomap:
                    row = evaluate(name, motion, voxel, variant_config(clustering, iso), args.every)
                    row["variant"] = f"{clustering}/{iso}"
                    rows.append(row)
                    print(markdown([row]).splitlines()[-1], flush=True)
    meta = {
        "command": "python experiments/eval_skeleton.py " + " ".join(
            f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in vars(args).items() if v is not None
        ),
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
        "jax": __import__("jax").__version__,
        "wall_seconds": time.perf_counter() - t0,
    }
    args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    args.json.with_suffix(".md").write_text(
        f"# NSS skeleton curves vs ground truth\n\n`{meta['command']}` ({meta['machine']}, jax {meta['jax']}, "
        f"{meta['wall_seconds']:.0f} s)\n\n" + markdown(rows)
    )


if __name__ == "__main__":
    main()
