"""The demo: the paper's three motions on the built-in body, through the whole pipeline, scored.

Synthesizes waving, walking and jumping jacks (10 Hz) on the procedural capsule body,
voxelizes them, runs ``nssjax.run_sequence`` on each, writes the BVH files, the paper's
figures and an animation per motion, and scores the recovered motion against the ground
truth the synthesis knows (``nssjax.evaluation``).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import synth as S
from .errors import InvalidInputError
from .evaluation import score_motion
from .sequence import Fill, Motion, run_sequence

__all__ = ["DEMO_MOTIONS", "DemoClip", "run_demo", "write_motion_figures"]

DEMO_MOTIONS = ("waving", "walking", "jumping_jacks")


@dataclass(frozen=True)
class DemoClip:
    """One motion of the demo: its files and its accuracy against ground truth."""

    name: str
    frames: int
    measured: int  # frames with their own posture (the rest were filled)
    target_error_mm: float  # mean error of head, elbows, wrists, knees, ankles
    bone_dir_median_deg: float
    seconds_per_frame: float
    bvh: Path
    figures: tuple[Path, ...]

    def line(self) -> str:
        return (
            f"{self.name:14s} {self.frames:3d} frames, {self.measured:3d} with their own posture, "
            f"joint error {self.target_error_mm:5.1f} mm, bone directions {self.bone_dir_median_deg:4.1f} deg "
            f"(median), {self.seconds_per_frame:.2f} s/frame"
        )


def write_motion_figures(motion: Motion, folder: str | os.PathLike, name: str, *, ground_truth_joints=None):
    """The paper's Figs. 2-5 for the motion's first frame with a posture, Fig. 6 for three frames,
    and an animation of the recovered skeleton beside the input volumes (GIF)."""
    from .kinematics.body import BODIES
    from .viz import animate, figure_motion, write_frame_figures

    if motion.results is None:
        raise InvalidInputError("figures need the per-frame results: run_sequence(..., keep_results=True)")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    measured = [t for t, f in enumerate(motion.fill) if f is Fill.MEASURED]
    paths: list[Path] = []
    if measured:
        t = measured[0]
        paths += list(write_frame_figures(motion.results[t], motion.postures[t], folder, prefix=f"{name}_frame{t}"))
    picks = np.unique(np.linspace(0, motion.n_frames - 1, min(3, motion.n_frames)).round().astype(int))
    paths.append(
        figure_motion(
            [(motion.results[t], motion.postures[t]) for t in picks],
            folder / f"{name}_fig6.png",
            titles=[f"{name} {t}" for t in picks],
        )
    )
    titles = [f"{name} frame {t}: {f.name.lower()}" for t, f in enumerate(motion.fill)]
    paths.append(
        animate(
            folder / f"{name}.gif",
            [r.volume for r in motion.results],
            motion.segments,
            motion.model.radii,
            fps=motion.fps,
            names=BODIES,
            titles=titles,
            ground_truth_joints=ground_truth_joints,
        )
    )
    return tuple(paths)


def run_demo(
    out: str | os.PathLike,
    *,
    voxel_mm: float = 50.0,
    n_frames: int = 60,
    motions=DEMO_MOTIONS,
    figures: bool = True,
    progress: bool = False,
) -> list[DemoClip]:
    """Run the demo into folder ``out``; returns one DemoClip per motion."""
    if not (np.isfinite(voxel_mm) and voxel_mm > 0):
        raise InvalidInputError(f"voxel_mm must be a positive number of mm, got {voxel_mm}")
    if int(n_frames) < 1:
        raise InvalidInputError(f"n_frames must be at least 1, got {n_frames}")
    unknown = sorted(set(motions) - set(S.PROCEDURAL_MOTIONS))
    if unknown:
        raise InvalidInputError(f"unknown motions {unknown}; choose from {sorted(S.PROCEDURAL_MOTIONS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    clips = []
    for name in motions:
        seq = S.synthesize(S.PROCEDURAL_MOTIONS[name](n_frames=int(n_frames)), voxel_mm)
        gt = np.stack([f.joints for f in seq.frames])
        t0 = time.perf_counter()
        motion = run_sequence([f.volume for f in seq.frames], fps=seq.fps, progress=progress)
        seconds = time.perf_counter() - t0
        bvh = motion.to_bvh(out / f"{name}.bvh")
        np.savez_compressed(out / f"{name}_motion.npz", joints=motion.joints, joint_names=np.array(motion.joint_names),
                            fill=np.array([f.name for f in motion.fill]), fps=np.float64(motion.fps))  # fmt: skip
        score = score_motion(motion.joints, gt)
        figs = write_motion_figures(motion, out / "figures", name, ground_truth_joints=gt) if figures else ()
        clips.append(
            DemoClip(
                name=name,
                frames=motion.n_frames,
                measured=int(np.count_nonzero(motion.measured)),
                target_error_mm=score.target_error_mm(),
                bone_dir_median_deg=score.bone_dir_median_deg(),
                seconds_per_frame=seconds / motion.n_frames,
                bvh=bvh,
                figures=figs,
            )
        )
    return clips
