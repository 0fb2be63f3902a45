"""How much the silhouette model grows carved volumes (issue 7): capsule silhouettes by the
ray through each pixel's centre (``center``) or by every pixel the body touches (``any``),
carved by the same rig as ``eval_accuracy.py``, against the directly voxelized frame.

    python experiments/compare_silhouette_coverage.py --bvh ../shared/data/bvh/fair1_zombie.bvh \\
        --cameras 8 --voxel-mm 25 --frames 3 20 --md experiments/results/silhouette_coverage.md

Per frame: voxels of the direct volume, of each carved volume (and how many more, in %), and
what NSS finds in each (limbs, a posture of the frame's own or not).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import eval_accuracy as E  # noqa: E402

import nssjax  # noqa: E402
from nssjax.io.atomic import atomic_open  # noqa: E402


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bvh", type=Path, required=True)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--voxel-mm", type=float, default=25.0)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--max-frames", type=int, default=30)
    ap.add_argument("--frames", type=int, nargs="+", default=[3, 20])
    ap.add_argument("--md", type=Path)
    args = ap.parse_args(argv)
    eargs = E.parser().parse_args(
        ["--bvh", str(args.bvh), "--voxel-mm", str(args.voxel_mm), "--cameras", str(args.cameras),
         "--fps", str(args.fps), "--max-frames", str(args.max_frames), "--json", "unused.json"]
    )  # fmt: skip
    name, motion, reason = next(iter(E.clips(eargs)))
    if motion is None:
        ap.error(f"{name}: {reason}")
    seq, sources = E.synthesize(motion, "capsules", args.voxel_mm, None)
    carved = {
        cov: E.carved_volumes(seq, sources, args.cameras, args.voxel_mm, None, coverage=cov)
        for cov in ("center", "any")
    }
    lines = [
        f"# Carved volume size by silhouette model: {name}, capsule body, {args.cameras} cameras, "
        f"{args.voxel_mm:g} mm",
        "",
        f"`python experiments/compare_silhouette_coverage.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
        "",
        "| frame | direct voxels | NSS direct | coverage | carved voxels | more than direct | NSS carved |",
        "|---|---|---|---|---|---|---|",
    ]

    def nss(v):
        r = nssjax.run(v, throw=False)
        return f"{r.n_limbs} limbs, {'posture' if r.posture is not None else 'no posture'}"

    for t in args.frames:
        vd = seq.frames[t].volume
        nd, nd_nss = int(vd.occupancy.sum()), nss(vd)  # once per frame, not per coverage
        for cov, vols in carved.items():
            nc = int(vols[t].occupancy.sum())
            lines.append(f"| {t} | {nd:,} | {nd_nss} | {cov} | {nc:,} | {100 * (nc / nd - 1):.0f}% | {nss(vols[t])} |")
    text = "\n".join(lines) + "\n"
    if args.md:
        with atomic_open(args.md) as f:
            f.write(text)
    print(text)
    return text


if __name__ == "__main__":
    main()
