"""Model-based refinement (nssjax.refine) on synthetic clips with ground truth at 25 mm.

Per clip: the sequence pass's motion, then refined with each solver (optimistix LM and
Gauss-Newton, jaxopt's bounded L-BFGS-B); target-joint error (head, elbows, wrists, knees,
ankles) and median bone-direction error before and after, iterations and seconds per frame
(a second, compiled call). Writes experiments/results/refine.{json,md}.

    python experiments/eval_refine.py [--frames 12] [--voxel 25] [--solvers lm,gauss_newton,lbfgsb]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

import nssjax
import nssjax.synth as S
from nssjax.accuracy import TARGET_JOINTS, score_motion
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.refine import RefineConfig, refine_motion_with_report

jax.config.update("jax_enable_x64", True)
OUT = Path(__file__).resolve().parent / "results"
BVH = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "bvh"


def clips(n: int):
    yield "waving", S.waving(n_frames=n)
    yield "walking", S.walking(n_frames=n)
    yield "jumping_jacks", S.jumping_jacks(n_frames=n)
    from nssjax.synth.bvh_body import bvh_motion

    for name in ("10_01.bvh", "fair1_wave_hello.bvh"):
        if (BVH / name).exists():
            yield f"bvh:{name}", bvh_motion(BVH / name, fps=10, max_frames=n)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--voxel", type=float, default=25.0)
    ap.add_argument("--solvers", default="lm,gauss_newton,lbfgsb")
    ap.add_argument("--render", action="store_true", help="only rewrite refine.md from refine.json")
    a = ap.parse_args()
    if a.render:
        render(json.loads((OUT / "refine.json").read_text()))
        return
    cols = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
    rows = []
    warm: set[str] = set()
    for name, motion in clips(a.frames):
        seq = S.synthesize(motion, a.voxel)
        gt = np.stack([f.joints for f in seq.frames])
        t = time.perf_counter()
        m0 = nssjax.run_sequence([f.volume for f in seq.frames], fps=seq.fps)
        t_seq = time.perf_counter() - t
        s0 = score_motion(m0.joints, gt)
        e0 = np.nanmean(s0.joint_error_mm[:, cols], axis=1)
        for solver in a.solvers.split(","):
            cfg = RefineConfig(solver=solver)
            m1, rep = refine_motion_with_report(m0, cfg)
            compiled = solver in warm  # the first clip's call compiles; later clips may reuse it
            if not compiled:
                m1, rep = refine_motion_with_report(m0, cfg)
                warm.add(solver)
            s1 = score_motion(m1.joints, gt)
            e1 = np.nanmean(s1.joint_error_mm[:, cols], axis=1)
            row = dict(
                clip=name, solver=solver, frames=m0.n_frames, voxel_mm=a.voxel,
                mpjpe_mm_before_refine=s0.target_error_mm(), mpjpe_mm=s1.target_error_mm(),
                bone_dir_err_deg_median_before_refine=s0.bone_dir_median_deg(),
                bone_dir_err_deg_median=s1.bone_dir_median_deg(),
                frames_improved=float(np.mean(e1 < e0)), iterations_mean=float(np.mean(rep.iterations)),
                converged=float(np.mean(rep.converged)), seconds_per_frame=rep.seconds_per_frame,
                seconds_may_include_compilation=compiled,
                sequence_pass_seconds_per_frame=t_seq / m0.n_frames,
            )  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {}
    for solver in a.solvers.split(","):
        r = [x for x in rows if x["solver"] == solver]
        b, f = np.mean([x["mpjpe_mm_before_refine"] for x in r]), np.mean([x["mpjpe_mm"] for x in r])
        summary[solver] = dict(
            mpjpe_mm_before_refine=b, mpjpe_mm=f, reduction=1 - f / b,
            bone_dir_err_deg_median_before_refine=float(
                np.mean([x["bone_dir_err_deg_median_before_refine"] for x in r])
            ),
            bone_dir_err_deg_median=float(np.mean([x["bone_dir_err_deg_median"] for x in r])),
            seconds_per_frame=float(np.mean([x["seconds_per_frame"] for x in r])),
        )  # fmt: skip
    OUT.mkdir(exist_ok=True)
    doc = dict(config=RefineConfig().__dict__, frames=a.frames, voxel_mm=a.voxel, clips=rows, summary=summary)
    (OUT / "refine.json").write_text(json.dumps(doc, indent=1))
    render(doc)


def render(doc: dict) -> None:
    """refine.md from refine.json's content."""
    rows, summary = doc["clips"], doc["summary"]
    lines = [
        f"# Model-based refinement at {rows[0]['voxel_mm']:g} mm ({rows[0]['frames']} frames per clip)", "",
        "Target-joint error (mm) and median bone-direction error (deg), before -> after; RefineConfig defaults.",
        "Written by experiments/eval_refine.py. s/frame: the first clip's second (compiled) call; later clips",
        "are timed on their one call, which compiles again when their grid shape is new (marked *).",
        "2 shared, heavily loaded CPU cores: seconds are pessimistic.", "",
        "| clip | solver | joint err | bone dir | frames improved | iterations | converged | s/frame |",
        "|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for x in rows:
        lines.append(
            f"| {x['clip']} | {x['solver']} | {x['mpjpe_mm_before_refine']:.1f} -> {x['mpjpe_mm']:.1f} | "
            f"{x['bone_dir_err_deg_median_before_refine']:.2f} -> {x['bone_dir_err_deg_median']:.2f} | "
            f"{100 * x['frames_improved']:.0f}% | {x['iterations_mean']:.1f} | {100 * x['converged']:.0f}% | "
            f"{x['seconds_per_frame']:.2f}{'*' if x['seconds_may_include_compilation'] else ''} |"
        )
    lines += ["", "| solver | joint err (mean over clips) | reduction | bone dir | s/frame |", "|---|---|---|---|---|"]
    for s, x in summary.items():
        lines.append(
            f"| {s} | {x['mpjpe_mm_before_refine']:.1f} -> {x['mpjpe_mm']:.1f} | {100 * x['reduction']:.0f}% | "
            f"{x['bone_dir_err_deg_median_before_refine']:.2f} -> {x['bone_dir_err_deg_median']:.2f} | "
            f"{x['seconds_per_frame']:.2f} |"
        )
    lines += ["", "Target of issue #8: refinement cuts the mean joint error by at least 30% at 25 mm."]
    lines.append("Judged on the mean of the per-clip reductions: the ratio of means is dominated by the clip")
    lines.append("with the largest error (a clip where the model-free pass itself fails).")
    for s, x in summary.items():
        mine = [r for r in rows if r["solver"] == s]
        red = [1 - r["mpjpe_mm"] / r["mpjpe_mm_before_refine"] for r in mine]
        per = ", ".join(f"{r['clip']} {100 * v:.0f}%" for r, v in zip(mine, red, strict=True))
        met = "met" if np.mean(red) >= 0.30 else "NOT met"
        lines.append(
            f"- {s}: mean per-clip reduction {100 * np.mean(red):.0f}% ({met}; ratio of means "
            f"{100 * x['reduction']:.0f}%); per clip {per}."
        )
    (OUT / "refine.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
