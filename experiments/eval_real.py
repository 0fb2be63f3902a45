"""The shared real recording end to end: calibrated videos -> volumes -> motion -> overlays.

``pose2sim_balancing`` (4 portrait cameras, a man balancing on one leg, arms and free leg
swinging; no empty-scene video) through exactly the command lines a user runs:

    nssjax capture Calib_qualisys.toml cam01.mp4 .. cam04.mp4 [--masks D1 .. D4] --voxel-mm 25 \
        --frames 0:100:3 -o vol.npz
    nssjax run vol.npz -o motion.bvh -o motion.trc --units mm --up z --overlay DIR

once with the shared person masks and once plate-free (no masks, no background); the run step
makes the same calls as ``nssjax run`` in this process, for the numbers it prints only in part: frames with a
posture of their own, limbs per frame before and after the ghost test, voxels per frame, the
model's bone lengths, the spread of the measured bone lengths, seconds per stage. Writes
``experiments/results/real_balancing.md`` and the overlay sheets beside it.

    python experiments/eval_real.py [--voxel-mm 25] [--frames 0:100:3] [--work /tmp/nssjax-real]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

import nssjax
from nssjax.cli import main as cli
from nssjax.io import load_sequence, sequence_fps
from nssjax.io.trc import write_trc
from nssjax.io.volumes import load_capture
from nssjax.kinematics.posture import frame_lengths
from nssjax.sequence.motion import Fill
from nssjax.viz.overlay import draw_overlays

HERE = Path(__file__).resolve().parent
DATA = HERE.parent.parent / "shared" / "data" / "multiview" / "pose2sim_balancing"
PARTS = ("torso", "head", "upper arm", "forearm", "thigh", "shank")


def _capture(variant: str, args, work: Path) -> tuple[Path, float]:
    out = work / f"vol_{variant}.npz"
    cmd = [
        "capture", str(DATA / "calibration" / "Calib_qualisys.toml"),
        *[str(DATA / "videos" / f"cam0{c}.mp4") for c in range(1, 5)],
        "--voxel-mm", f"{args.voxel_mm:g}", "--frames", args.frames, "-o", str(out), "--quiet",
    ]  # fmt: skip
    if variant == "masks":
        cmd[6:6] = ["--masks", *[str(DATA / "masks_mediapipe_pose" / f"cam0{c}") for c in range(1, 5)]]
    t = time.perf_counter()
    rc = cli(cmd)
    if rc != 0:
        raise SystemExit(f"nssjax capture ({variant}) exited {rc}")
    return out, time.perf_counter() - t


def _stats(vol: Path, work: Path, variant: str) -> dict:
    """What ``nssjax run VOL -o motion.bvh -o motion.trc --units mm --up z --overlay DIR`` does (the
    same calls), with the numbers it prints only in part."""
    vols = load_sequence(vol)
    cap = load_capture(vol)
    fps = sequence_fps(vol) or 20.0
    t = time.perf_counter()
    motion = nssjax.run_sequence(vols, fps=fps, cameras=cap.rig)
    wall = time.perf_counter() - t
    t = time.perf_counter()
    motion.to_bvh(work / f"motion_{variant}.bvh", units="mm", up="z")
    write_trc(work / f"motion_{variant}.trc", motion, units="mm", up="z")
    overlay = work / f"overlay_{variant}"
    shutil.rmtree(overlay, ignore_errors=True)
    draw_overlays(motion, cap, overlay)
    t_write = time.perf_counter() - t
    res = motion.results
    before = [len(r.ghosts.exclusivity) if r.ghosts is not None else r.n_limbs for r in res]
    after = [r.n_limbs for r in res]
    lengths = np.array([frame_lengths(P) for P in motion.postures if P is not None], dtype=float)
    stage = {}
    for r in res:
        for k, v in r.timings.items():
            stage[k] = stage.get(k, 0.0) + float(v)
    m = motion.model
    return {
        "frames": motion.n_frames,
        "measured": sum(f is Fill.MEASURED for f in motion.fill),
        "fill": {f.name.lower(): sum(g is f for g in motion.fill) for f in Fill},
        "limbs_before": before,
        "limbs_after": after,
        "voxels": [v.n_occupied for v in vols],
        "ghost_voxels": [v.n_occupied - r.volume.n_occupied for v, r in zip(vols, res, strict=True)],
        "model": {b: float(x) for b, x in zip(m.bodies, m.lengths, strict=True)},
        "measured_lengths": lengths,
        "side": motion.arm1_side,
        "stage_s": stage,
        "sequence_s": dict(motion.timings),
        "wall_s": wall,
        "write_s": t_write,
        "fill_reasons": list(motion.reasons),
        "fill_list": [f.name.lower() for f in motion.fill],
        "warnings": motion.warnings,
    }


def _plain(x):
    """JSON for NumPy values."""
    return x.tolist() if isinstance(x, np.ndarray) else float(x) if isinstance(x, np.floating) else int(x)


def _count(xs) -> str:
    vals, n = np.unique(np.asarray(xs), return_counts=True)
    return ", ".join(f"{v}: {c}" for v, c in zip(vals, n, strict=True))


def _own(r) -> int:
    """Measured frames plus those whose own posture (torso, head, legs, hands) the fit started from,
    its arms unseen from the shoulder (``Posture.arms_seen`` False)."""
    arms = [f == "fitted" and (why or "").startswith("arms against the torso")
            for f, why in zip(r["fill_list"], r["fill_reasons"], strict=True)]  # fmt: skip
    return r["measured"] + sum(arms)


def _md(rows: dict, times: dict, args) -> str:
    lines = [
        "# The shared real recording end to end (pose2sim_balancing)",
        "",
        f"`python experiments/eval_real.py --voxel-mm {args.voxel_mm:g} --frames {args.frames}`: 4 portrait cameras, "
        "frames 0:100:3 (34 frames, 20 Hz), through `nssjax capture` (with the shared MediaPipe masks, and "
        "plate-free) and the calls of `nssjax run ... -o motion.bvh -o motion.trc --overlay DIR`. "
        "2 cores, no GPU. Silhouette IoU of the plate-free masks against the shared ones: "
        "[real_silhouettes.md](real_silhouettes.md).",
        "",
        "| | with the shared masks | plate-free |",
        "|---|---|---|",
    ]
    keys = [k for k in ("masks", "plate_free") if k in rows]

    def row(name, f):
        lines.append(f"| {name} | " + " | ".join(f(rows[k], k) for k in keys) + " |")

    row("frames with a posture of their own", lambda r, k: f"**{r['measured']} of {r['frames']}**")
    row("... and frames posed from their own posture, only the arms fitted (upper arms against the torso)",
        lambda r, k: f"{_own(r)} of {r['frames']}")  # fmt: skip
    row("fill", lambda r, k: ", ".join(f"{n} {c}" for n, c in r["fill"].items() if c))
    row("limbs per frame, first curve", lambda r, k: _count(r["limbs_before"]))
    row("limbs per frame, after the ghost test", lambda r, k: _count(r["limbs_after"]))
    row("voxels per frame (min / median / max)", lambda r, k: "{} / {:.0f} / {}".format(
        min(r["voxels"]), np.median(r["voxels"]), max(r["voxels"])))  # fmt: skip
    row("ghost voxels removed per frame (median)", lambda r, k: f"{np.median(r['ghost_voxels']):.0f}")
    for b in rows[keys[0]]["model"]:
        row(f"model {b} (mm)", lambda r, k, b=b: f"{r['model'].get(b, float('nan')):.0f}")

    def cv(r, k):
        L = np.asarray(r["measured_lengths"], dtype=float)
        if len(L) < 2:
            return "-"
        c = np.nanstd(L, axis=0) / np.nanmean(L, axis=0)
        return ", ".join(f"{p} {x:.2f}" for p, x in zip(("torso", "head", "arm1", "arm2", "leg1", "leg2"), c,
                                                         strict=False))  # fmt: skip

    row("measured part lengths, CV over frames", cv)
    row("arm1 side", lambda r, k: str(r["side"]))
    row("`nssjax capture` wall (s)", lambda r, k: f"{times[k]['capture']:.1f}")
    row("sequence pass (`run_sequence`, first in its process) (s)", lambda r, k: f"{r['wall_s']:.1f}")
    row("BVH + TRC + overlays (s)", lambda r, k: f"{r['write_s']:.1f}")
    for s in ("graph", "geodesics", "mds", "nss", "ghosts", "posture"):
        row(f"  per-frame stage {s}, summed (s)", lambda r, k, s=s: f"{r['stage_s'].get(s, 0.0):.1f}")
    for s in ("frames", "model", "fit_filled", "filter", "forward_kinematics"):
        row(f"  sequence step {s} (s)", lambda r, k, s=s: f"{r['sequence_s'].get(s, 0.0):.1f}")
    lines += ["", "Overlay sheets (the recovered skeleton drawn on every camera; left and right in two colours):", ""]
    for k in keys:
        for png in sorted((HERE / "results" / f"real_overlay_{k}").glob("*.png")):
            lines.append(f"- {k}: [{png.name}](real_overlay_{k}/{png.name})")
    for k in keys:
        r = rows[k]
        lines += ["", f"Per frame ({k}): limbs of the first curve -> after the ghost test; fill and why", "",
                  "| frame | limbs | fill | why |", "|---|---|---|---|"]  # fmt: skip
        for t, (b, a, f, why) in enumerate(zip(r["limbs_before"], r["limbs_after"], r["fill_list"],
                                                r["fill_reasons"], strict=True)):  # fmt: skip
            lines.append(f"| {t} | {b} -> {a} | {f} | {(why or '')[:160]} |")
    lines += ["", "Warnings of the sequence pass:", ""]
    for k in keys:
        for w in rows[k]["warnings"]:
            lines.append(f"- {k}: {w}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--voxel-mm", type=float, default=25.0)
    ap.add_argument("--frames", default="0:100:3")
    ap.add_argument("--variants", nargs="+", default=["masks", "plate_free"], choices=["masks", "plate_free"])
    ap.add_argument("--work", type=Path, default=Path("/tmp/nssjax-real"))
    ap.add_argument("--md", type=Path, default=HERE / "results" / "real_balancing.md")
    ap.add_argument(
        "--json", type=Path, default=HERE / "results" / "real_balancing.json",
        help="the rows of every variant; a run of some variants keeps the others' rows from it",
    )  # fmt: skip
    ap.add_argument("--md-only", action="store_true", help="write the markdown from the json, run nothing")
    args = ap.parse_args(argv)
    if args.md_only:
        old = json.loads(args.json.read_text())
        args.md.write_text(_md(old["rows"], old["times"], args))
        return 0
    if not DATA.is_dir():
        raise SystemExit(f"{DATA} is absent: this experiment needs ../shared/data")
    args.work.mkdir(parents=True, exist_ok=True)
    rows, times = {}, {}
    if args.json.exists():
        old = json.loads(args.json.read_text())
        rows = {k: v for k, v in old["rows"].items() if k not in args.variants}
        times = {k: v for k, v in old["times"].items() if k not in args.variants}
    for variant in args.variants:
        vol, t_cap = _capture(variant, args, args.work)
        rows[variant] = _stats(vol, args.work, variant)
        times[variant] = {"capture": t_cap}
        dest = HERE / "results" / f"real_overlay_{variant}"
        shutil.rmtree(dest, ignore_errors=True)
        dest.mkdir(parents=True)
        for png in (args.work / f"overlay_{variant}").glob("*.png"):
            shutil.copy(png, dest / png.name)
        print(variant, rows[variant]["measured"], "of", rows[variant]["frames"], times[variant], flush=True)
    order = [k for k in ("masks", "plate_free") if k in rows]
    rows, times = {k: rows[k] for k in order}, {k: times[k] for k in order}
    args.json.write_text(json.dumps({"rows": rows, "times": times}, indent=1, default=_plain))
    args.md.write_text(_md(rows, times, args))
    print(args.md.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
