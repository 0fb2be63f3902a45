"""The paper's Figs. 2-6 and an animation on synthetic frames (waving, walking, jumping jacks).

    python experiments/make_figures.py [--voxel 25] [--out experiments/results/figures] [--no-gif]

Writes fig2_intrinsic_waving.png, fig3_shells_waving.png, fig4_limb_split_waving.png,
fig5_cylinders_walking.png, fig6_motions.png and waving.gif (every 4th frame of the waving
motion, skeleton with cylinders beside the volume, ground-truth joints as red crosses).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import nssjax
import nssjax.synth as S
from nssjax.errors import TopologyNotFoundError
from nssjax.kinematics.posture import BODIES, posture
from nssjax.viz import (
    FRONT,
    animate,
    figure_cylinders,
    figure_intrinsic,
    figure_limb_split,
    figure_motion,
    figure_shells,
)

FRAMES = {"waving": 20, "walking": 4, "jumping_jacks": 3}  # jumping_jacks 6 is a known posture failure
VIEWS = {"walking": (10.0, -20.0)}  # the walker's legs swing along X: seen more from the side


def frame(motion: str, t: int, voxel: float):
    f = S.synthesize(getattr(S, motion)(), voxel, frames=[t]).frames[0]
    res = nssjax.run(f.volume)
    return res, posture(res.skeleton, res.embedding.points), f


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voxel", type=float, default=25.0, help="voxel size in mm (default 25)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "figures")
    ap.add_argument("--no-gif", action="store_true", help="skip the animation")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    frames = {m: frame(m, t, args.voxel) for m, t in FRAMES.items()}
    res, P, f = frames["waving"]
    written = [
        figure_intrinsic(res, args.out / "fig2_intrinsic_waving.png", posture=P),
        figure_shells(res, args.out / "fig3_shells_waving.png", posture=P),
        figure_limb_split(res, P, args.out / "fig4_limb_split_waving.png"),
    ]
    res_w, P_w, _ = frames["walking"]
    written.append(figure_cylinders(P_w, args.out / "fig5_cylinders_walking.png", volume=res_w.volume))
    written.append(
        figure_motion(
            [(r, p) for r, p, _ in frames.values()],
            args.out / "fig6_motions.png",
            titles=[f"{m.replace('_', ' ')} (frame {t})" for m, t in FRAMES.items()],
            views=[VIEWS.get(m, FRONT) for m in FRAMES],
        )
    )
    if not args.no_gif:
        seq = S.synthesize(S.waving(), args.voxel, frames=list(range(0, 60, 4)))
        segs, radii = [], []
        for fr in seq.frames:
            try:
                r = nssjax.run(fr.volume)
                p = posture(r.skeleton, r.embedding.points)
                segs.append(p.segments)
                radii.append(p.radii)
            except TopologyNotFoundError:
                segs.append(np.full((len(BODIES), 2, 3), np.nan))
                radii.append(np.full(len(BODIES), np.nan))
        written.append(
            animate(
                args.out / "waving.gif", seq.volumes, np.stack(segs), np.stack(radii), fps=seq.fps / 4, names=BODIES,
                titles=[f"waving, frame {4 * k}" for k in range(len(seq))], ground_truth_joints=seq.joints,
                allow_missing=True, dpi=64, max_points=2500,
            )
        )  # fmt: skip
    for p in written:
        print(f"{p}  {p.stat().st_size / 1e3:.0f} kB")
    print(f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
