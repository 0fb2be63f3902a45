"""Model-based refinement (nssjax.refine) on synthetic clips with ground truth at 25 mm.

Per clip: the sequence pass's motion, then refined with each solver (optimistix LM and
Gauss-Newton, jaxopt's bounded L-BFGS-B); target-joint error (head, elbows, wrists, knees,
ankles) and median bone-direction error before and after, iterations and seconds per frame
(every clip's second call, compiled; the first call's, compilation included, alongside), and the
sequence-level shape stage's fitted lengths. Writes experiments/results/refine.{json,md}.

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
from nssjax.evaluation import TARGET_JOINTS, score_motion
from nssjax.io.report import _refine_json
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.refine import RefineConfig, refine_motion_with_report, solver_named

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
    ap.add_argument("--machine", default="2 shared CPU cores", help="where it ran (written into refine.md)")
    a = ap.parse_args()
    if a.render:
        render(json.loads((OUT / "refine.json").read_text()))
        return
    cols = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
    rows = []
    for name, motion in clips(a.frames):
        seq = S.synthesize(motion, a.voxel)
        gt = np.stack([f.joints for f in seq.frames])
        t = time.perf_counter()
        m0 = nssjax.run_sequence([f.volume for f in seq.frames], fps=seq.fps)
        t_seq = time.perf_counter() - t
        s0 = score_motion(m0.joints, gt)
        e0 = np.nanmean(s0.joint_error_mm[:, cols], axis=1)
        for solver in a.solvers.split(","):
            cfg = RefineConfig(solver=solver_named(solver))
            _, first = refine_motion_with_report(m0, cfg)  # compiles when the grid's shape is new
            m1, rep = refine_motion_with_report(m0, cfg)
            s1 = score_motion(m1.joints, gt)
            e1 = np.nanmean(s1.joint_error_mm[:, cols], axis=1)
            row = dict(
                clip=name, solver=solver, frames=m0.n_frames, voxel_mm=a.voxel,
                mpjpe_mm_before_refine=s0.target_error_mm(), mpjpe_mm=s1.target_error_mm(),
                bone_dir_err_deg_median_before_refine=s0.bone_dir_median_deg(),
                bone_dir_err_deg_median=s1.bone_dir_median_deg(),
                frames_improved=float(np.mean(e1 < e0)), iterations_mean=float(np.mean(rep.iterations)),
                converged=float(np.mean(rep.converged)), seconds_per_frame=rep.seconds_per_frame,
                first_call_seconds_per_frame=first.seconds_per_frame,
                shape_iterations=rep.shape_iterations,
                length_change_pct=(100 * (m1.model.lengths / m0.model.lengths - 1)).round(2).tolist(),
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
    doc = dict(
        config=_refine_json(RefineConfig()), frames=a.frames, voxel_mm=a.voxel,
        date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), machine=a.machine, clips=rows, summary=summary,
    )  # fmt: skip
    (OUT / "refine.json").write_text(json.dumps(doc, indent=1))
    render(doc)


def render(doc: dict) -> None:
    """refine.md from refine.json's content."""
    rows, summary = doc["clips"], doc["summary"]
    lines = [
        f"# Model-based refinement at {rows[0]['voxel_mm']:g} mm ({rows[0]['frames']} frames per clip)", "",
        f"Run {doc.get('date', '(date not recorded)')}.",
        "Target-joint error (mm) and median bone-direction error (deg), before -> after; RefineConfig defaults.",
        "Written by experiments/eval_refine.py. s/frame: each clip's second (compiled) call; first call: the",
        "same with compilation (a new grid shape or setting). Iterations: per frame, summed over the shape",
        "stage's rounds (shape its: the shape fits' own).",
        f"{doc.get('machine', '2 shared CPU cores')}: seconds are pessimistic.", "",
        "| clip | solver | joint err | bone dir | frames improved | iterations | shape its | converged "
        "| s/frame | first call |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for x in rows:
        lines.append(
            f"| {x['clip']} | {x['solver']} | {x['mpjpe_mm_before_refine']:.1f} -> {x['mpjpe_mm']:.1f} | "
            f"{x['bone_dir_err_deg_median_before_refine']:.2f} -> {x['bone_dir_err_deg_median']:.2f} | "
            f"{100 * x['frames_improved']:.0f}% | {x['iterations_mean']:.1f} | {x.get('shape_iterations', 0)} | "
            f"{100 * x['converged']:.0f}% | {x['seconds_per_frame']:.2f} | "
            f"{x.get('first_call_seconds_per_frame', float('nan')):.2f} |"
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
    lines += ["", *NOTES]
    (OUT / "refine.md").write_text("\n".join(lines) + "\n")


NOTES = [
    "## Rerun 2026-12-19 01:09-01:22 UTC at abb7a6a, pinned to one core",
    "",
    "The table above: the sequence pass since fits filled frames from several starts (accuracy.md's",
    "finding 14), and the run was pinned to a core of its own (`taskset -c 1`; the accuracy grid",
    "ran pinned to the other). Every error is the same as at 2c9ab44 (2026-12-18 08:46 UTC) to 0.1",
    "mm and 0.01 deg, 10_01's 'before' included (118.9 mm: its frames 1-9 are tracked out from frame",
    "0, and the new starts gave the same fits there). Only the seconds moved: LM 5.86 -> 0.44 s a",
    "frame, Gauss-Newton 6.31 -> 0.46, L-BFGS-B 0.10 -> 0.15. The earlier run shared both cores",
    "with a grid cell, unpinned, and two JAX processes on two cores slow a fit 4.3x",
    "(concurrency_cpu.md); L-BFGS-B's single dispatch suffered least. So LM and Gauss-Newton cost",
    "3x L-BFGS-B a frame, not 60x.",
    "",
    "## Since the sequence pass fits filled frames (numbers from the run of 2026-12-18 08:46 UTC at 2c9ab44)",
    "",
    "`run_sequence` now fits the model into every frame without a posture of its own",
    "(`SequenceConfig.fit_filled`, the same LM fit), so the 'before' column already holds those",
    "fits: 10_01, whose model-free pass fails in most frames, is 118.9 mm before refinement (335.9 mm",
    "on 2026-12-12, when its filled frames were interpolated, and 108.2 mm after LM then). The gain",
    "the refinement had there moved into the sequence pass; what it adds now is the polish of the",
    "measured frames: 5-13% on waving, walking and fair1_wave_hello, 33-38% on jumping jacks, and",
    "-1% on 10_01 (118.9 -> 119.9 mm). Of 10_01's first 10 frames only frame 0, a T-pose, has a",
    "posture (checked again 2026-12-18 15:10 UTC at 979dba6: the same 118.9 mm, fills MFFFFFFFFF);",
    "frames 1-9, the arms swinging down against the torso (five limbs at one node), are the",
    "sequence pass's fits propagated from it, and refining those fits moves no joint nearer. The",
    "arms-against-the-torso posture of accuracy.md's finding 12 starts at frame 11, past these 10",
    "frames, so this table stands for the current code. The per-clip mean, 12% (LM) against 25%",
    "then, is further from the 30% target for that reason; the limits below are unchanged.",
    "",
    "## What limits the reduction (measured 2026-12-12 19:35-20:45 UTC, LM, these 5 clips, 10 frames, 25 mm)",
    "",
    "Every knob below was measured on one cached sequence pass (HEAD 3b8eebd, 19:36 UTC; before",
    "refinement waving 19.9, walking 23.6, jumping jacks 14.7, 10_01 335.9, fair1 49.6 mm), so the",
    "'before' errors do not move between the runs compared. Baseline (the defaults): mean per-clip",
    "reduction 22.4%: waving 5.2, walking 13.3, jumping jacks 37.7, 10_01 49.8, fair1 5.9%. The",
    "table above reran the sequence pass at 20:37-20:54 UTC on the working tree (which held another",
    "engineer's uncommitted manifold changes): before walking 23.0, jumping jacks 14.4, fair1 49.1",
    "mm, the rest the same; 10_01, whose model-free pass fails (336 mm), swings the most: LM 50% on",
    "the cached pass, 68% in the table. The defaults fit as at the 18:24 UTC run (mean per-clip LM 26%,",
    "GN 27%, L-BFGS-B 22% then); the changes since are upstream.",
    "",
    "- The limit is the model's lengths, not the fit. The sequence pass's model posed to the true",
    "  joints directly (the best any pose can do) leaves waving 9.4, walking 5.5, jumping jacks 6.8,",
    "  10_01 24.2, fair1 41.2 mm: for fair1 no pose gets more than a 17% reduction. What remains after",
    "  the fit is along the body axes: waving's elbows 32 / 27 mm short along the upper arm (the",
    "  model's upper arm 8.4% short, lower arm 4.3% long), its knees 23 / 21 mm; fair1's wrists",
    "  116 / 88 mm short along the lower arm (this BVH's wrist sits at 0.80-0.81 of elbow to hand end,",
    "  the model puts it at `WRIST_FRACTION` 0.575; the other clips' truth is 0.575), its knees 77 /",
    "  68 mm high (thigh 11.5% short, shin 15.7% long, legs straight: the surface does not show where",
    "  the knee is). Across the body axes the mean offsets are 0-9 mm.",
    "- Capsule caps in the volume term (`caps`, new: each cap's pole and a 45-degree ring): nothing",
    "  had pulled a limb's end back inside the volume's end. Measured, it hurts: `free` (hands' and",
    "  feet's ends) 20.0% (waving 2.0, walking 13.6, jumping jacks 35.2, 10_01 43.6, fair1 5.5%),",
    "  `all` 19.7%. With a limb 4% too long, holding its end inside the volume turns the pose to",
    "  absorb the length (waving's arm1 elbow 9 -> 14 mm off the upper arm's axis). Default `none`.",
    "- Limb lengths fitted to the surface (the shape stage with only the arm and leg lengths free,",
    "  one round, caps `free`): waving -52%, walking -6%, jumping jacks -21% (the error went up),",
    "  10_01 44% (stopped there): the surface does not fix the lengths (see the shape stage below).",
    "- Flat (no real change): soft-min temperature `tau_mm` 2 instead of 5: 22.4%; twice the volume",
    "  term's stations (`samples_per_body` 20): 21.9%; stopped after waving (load): `volume_weight` 3",
    "  4.7%, `robust_mm` 5 5.4%, `n_points` 1024 5.1% (5.2% at the defaults).",
    "- Not the iteration cap: `max_steps` 100 instead of 40 converges every frame but 10_01's one",
    "  (100% against 10-70% of the frames) and gives 22.5% (waving 5.2, walking 13.3, jumping jacks",
    "  37.7, 10_01 50.4, fair1 5.9%): the unconverged frames were already at their optimum's error.",
    "- The robust loss matters: `robust_mm` 0 (plain least squares): -5.8% (worse than before on 4",
    "  clips; only 10_01 better, 61.9%); 25 mm: 21.8%; 10 (default): 22.4%.",
    "- Earlier (before commit 963e4f5, limbs posed by aiming): `slack_voxels` 0.5 / 0.25 / 0 gave",
    "  18% / 24% / 27% (default now 0); `hinge_mm` 1 instead of 3: no change. The sequence-level",
    "  shape stage (`shape_rounds` 1 / 2: lengths, radii, limb-root offsets) gave 23% / 23% against",
    "  27%: it thins the torso by 14-17% and moves the limb lengths by under 3%; default 0.",
    "- So the 30% target is not met. Poses chosen with the truth would reach it (the posed-to-truth",
    "  errors above: a mean per-clip reduction of 59%), but only by spreading each segment's length",
    "  error over its two joints, which the surface does not show; fair1 could not pass 17% even so.",
    "  The weak clips (waving, fair1) are limited by the model's segment lengths and the wrist's fixed",
    "  proportion, which this surface fit cannot see; no knob above moved them.",
    "- Perturbed-pose test (40 mm voxels): the arms still end 10-37 degrees off for all three solvers",
    "  at slack 0 (still an xfail).",
]


if __name__ == "__main__":
    main()
