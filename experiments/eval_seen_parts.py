"""What a frame sees of its hips and arms, on synthetic and real visual hulls, by leave-one-clip-out.

Two posture rules of ``nssjax.kinematics.posture`` decide what a frame measures instead of
refusing it (issue 22: the shared 4-camera recording refused 21 of 34 frames):

- **merged thighs** (``PostureConfig.merged_thighs``): legs shorter than the torso yet thick are
  legs that part below the hips; the pelvis is raised until the legs are ``hip_leg_to_torso`` x
  the torso (``Posture.hips_seen`` False). That ratio is a prior, so it is chosen here by
  leave-one-clip-out: for each held-out clip, the median legs-to-torso ratio of the *other* clips'
  postures that see their hips; scored on the held-out clip's own such postures as the pelvis
  error that prior would make there (the pelvis put where the ratio puts it on the chest-pelvis
  line, against where the frame measured it), in mm.
- **arms shorter than the head** (``PostureConfig.min_arm_to_head``): forearms only, so
  ``Posture.arms_seen`` False, instead of the refusal "the head must be the shortest part".

Every posture before the proportion rule (``eval_proportions``'s samples: direct, 4 cameras
around, the harness's 8 cameras; capsules and MakeHuman; the shared real recording with its
masks) is scored with the old rules and the new: accepted or refused, and right or wrong by
``eval_proportions``'s truth (the real recording: the upright truth).

    python experiments/eval_seen_parts.py --frames 6 --md experiments/results/seen_parts.md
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

import eval_ghosts as EG  # noqa: E402
import eval_proportions as EP  # noqa: E402

import nssjax  # noqa: E402
import nssjax.synth as S  # noqa: E402
from nssjax.kinematics import PostureConfig  # noqa: E402
from nssjax.kinematics.posture import frame_lengths, posture  # noqa: E402
from nssjax.kinematics.proportions import human_proportions  # noqa: E402

COUNTS = ("postures", "right", "old_right_accepted", "new_right_accepted", "old_wrong_accepted", "new_wrong_accepted")
OLD = PostureConfig(merged_thighs=False, min_arm_to_head=0.0)
NEW = PostureConfig()


def _sample(res, truth_t) -> dict | None:
    if res.skeleton is None or not res.ok:
        return None
    try:
        old = posture(res.skeleton, res.embedding.points, OLD)
        new = posture(res.skeleton, res.embedding.points, NEW)
    except Exception:  # not five limbs at two nodes
        return None
    right = EP._upright(old) if truth_t is None else EP._right(old, truth_t)
    L = frame_lengths(old, measured=False)
    pelvis = None if truth_t is None else truth_t[S.JOINTS.index("pelvis")]
    return {
        "right": bool(right),
        "old_ok": human_proportions(old) is None,
        "new_ok": human_proportions(new) is None,
        "hips_seen": bool(new.hips_seen),
        "arms_seen_old": bool(old.arms_seen),
        "arms_seen_new": bool(new.arms_seen),
        "torso": float(L[0]),
        "legs": float(np.nanmin(L[4:])),
        "pelvis_err_new": None if pelvis is None else float(np.linalg.norm(new.pelvis - pelvis)),
        "pelvis_err_old": None if pelvis is None else float(np.linalg.norm(old.pelvis - pelvis)),
    }


def _samples(vols, truth, rig) -> list[dict]:
    cfg = nssjax.Config(retry_topology=False)
    out = []
    for t, v in enumerate(vols):
        s = _sample(nssjax.run(v, cfg, throw=False, cameras=rig), None if truth is None else truth[t])
        if s is not None:
            out.append(s)
    return out


def _prior_error(samples, ratio: float) -> list[float]:
    """Pelvis error (mm) the prior would make on postures that see their hips: the pelvis placed
    so that legs = ratio x torso, their sum kept."""
    errs = []
    for s in samples:
        if s["old_ok"] and s["hips_seen"]:
            total = s["torso"] + s["legs"]
            errs.append(abs(total / (1.0 + ratio) - s["torso"]))
    return errs


def _clean_ratios(samples) -> list[float]:
    return [s["legs"] / s["torso"] for s in samples if s["old_ok"] and s["hips_seen"] and s["torso"] > 0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--voxel-mm", type=float, default=25.0)
    ap.add_argument("--bodies", nargs="+", default=["capsules", "makehuman"], choices=["capsules", "makehuman"])
    ap.add_argument("--rigs", nargs="+", default=["direct", "ring4", "8"])
    ap.add_argument("--json", type=Path, default=HERE / "results" / "seen_parts.json")
    ap.add_argument("--md", type=Path, default=HERE / "results" / "seen_parts.md")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    clips: dict[str, list[dict]] = {}
    for key, vols, truth, rig in EP.synthetic_clips(args.frames, args.voxel_mm, args.bodies, args.rigs):
        clips[key] = _samples(vols, truth, rig)
        print(key, len(clips[key]), f"{time.perf_counter() - t0:.0f} s", flush=True)
    vols, rig = EG.real_volumes(args.voxel_mm)
    clips["pose2sim_balancing (real, masks)"] = _samples(vols, None, rig)
    names = [n for n in clips if clips[n]]
    rows = []
    for held in names:
        others = [r for n in names if n != held for r in _clean_ratios(clips[n])]
        ratio = float(np.median(others)) if others else float("nan")
        te = clips[held]
        err = _prior_error(te, ratio)
        own = _clean_ratios(te)
        R = np.array([s["right"] for s in te])
        O = np.array([s["old_ok"] for s in te])
        N = np.array([s["new_ok"] for s in te])
        raised = [s for s in te if s["new_ok"] and not s["hips_seen"]]
        rows.append({
            "clip": held, "postures": len(te), "right": int(R.sum()),
            "ratio_other_clips": ratio, "ratio_own": float(np.median(own)) if own else None,
            "prior_pelvis_err_mm": float(np.median(err)) if err else None,
            "old_right_accepted": int((O & R).sum()), "new_right_accepted": int((N & R).sum()),
            "old_wrong_accepted": int((O & ~R).sum()), "new_wrong_accepted": int((N & ~R).sum()),
            "raised": len(raised),
            "raised_pelvis_err_mm": [s["pelvis_err_new"] for s in raised if s["pelvis_err_new"] is not None],
            "raised_fork_err_mm": [s["pelvis_err_old"] for s in raised if s["pelvis_err_old"] is not None],
            "arms_unseen_by_length": int(sum(s["arms_seen_old"] and not s["arms_seen_new"] for s in te)),
        })  # fmt: skip
    all_ratios = [r for n in names for r in _clean_ratios(clips[n])]
    held = [r["prior_pelvis_err_mm"] for r in rows if r["prior_pelvis_err_mm"] is not None]
    summary = {
        "ratio_all_clips": float(np.median(all_ratios)),
        "default": NEW.hip_leg_to_torso,
        "held_out_pelvis_err_mm_median": float(np.median(held)),
        "held_out_pelvis_err_mm_worst": float(np.max(held)),
        "seconds": time.perf_counter() - t0,
        **{k: int(sum(r[k] for r in rows)) for k in COUNTS},
    }
    args.json.write_text(json.dumps({"summary": summary, "rows": rows, "frames": args.frames}, indent=1))
    md = [
        "# What a frame sees of its hips and arms (merged thighs, short arms), leave-one-clip-out",
        "",
        f"`python experiments/eval_seen_parts.py --frames {args.frames} --voxel-mm {args.voxel_mm:g}` "
        f"({summary['seconds']:.0f} s, 2 shared cores); see the script's docstring.",
        "",
        f"- legs-to-torso ratio of postures that see their hips, median over all clips: "
        f"**{summary['ratio_all_clips']:.2f}** (the default `hip_leg_to_torso` is {summary['default']:g})",
        f"- held out (ratio from the other clips), pelvis error that prior makes: median over clips "
        f"**{summary['held_out_pelvis_err_mm_median']:.0f} mm**, worst clip "
        f"{summary['held_out_pelvis_err_mm_worst']:.0f} mm",
        f"- postures before the proportion rule: {summary['postures']} ({summary['right']} right); right ones accepted "
        f"{summary['old_right_accepted']} -> **{summary['new_right_accepted']}**, wrong ones accepted "
        f"{summary['old_wrong_accepted']} -> **{summary['new_wrong_accepted']}** (old rules -> new)",
        "",
        "| clip | postures | right | ratio (other clips) | own ratio | held-out pelvis err (mm) "
        "| right accepted old -> new | wrong accepted old -> new | hips raised "
        "| raised: pelvis err (mm), fork err (mm) | arms unseen by length |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        pe = "-" if r["prior_pelvis_err_mm"] is None else f"{r['prior_pelvis_err_mm']:.0f}"
        own = "-" if r["ratio_own"] is None else f"{r['ratio_own']:.2f}"
        rp = (
            f"{np.median(r['raised_pelvis_err_mm']):.0f}, {np.median(r['raised_fork_err_mm']):.0f}"
            if r["raised_pelvis_err_mm"] else "-"
        )  # fmt: skip
        md.append(
            f"| {r['clip']} | {r['postures']} | {r['right']} | {r['ratio_other_clips']:.2f} | {own} | {pe} | "
            f"{r['old_right_accepted']} -> {r['new_right_accepted']} | {r['old_wrong_accepted']} -> "
            f"{r['new_wrong_accepted']} | {r['raised']} | {rp} | {r['arms_unseen_by_length']} |"
        )
    args.md.write_text("\n".join(md) + "\n")
    print("\n".join(md[:10]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

