"""Plate-free silhouettes on the real pose2sim_balancing recording against the shared masks.

Frames 0:100:3 (34) of the four cameras, no empty plate: :func:`nssjax.capture.plate_free`
with a grid of ``scene_match`` and ``subject_gap_voxels`` values (leave-one-camera-out: the pair is
chosen on three cameras, the fourth is scored; scene_match 0 = without the scene match), against the
baseline that fits a median background to the videos themselves (what ``BackgroundModel`` would
do without a plate: it puts the still torso into the background). Writes
experiments/results/real_silhouettes.md and .png.

    python experiments/eval_silhouettes.py [--step 3] [--thresholds 0 14 22 30] [--gaps 0 1 2]

The hand-written section that starts with "## Where it fails" is kept from the previous file.
"""

from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import cv2
import numpy as np

from nssjax.capture import Camera, Rig, read_frames
from nssjax.capture import plate_free as pf

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data" / "multiview" / "pose2sim_balancing"
OUT = ROOT / "experiments" / "results"


def load_rig() -> Rig:
    cal = tomllib.loads((DATA / "calibration" / "Calib_qualisys.toml").read_text())
    cams = []
    for i in range(1, 5):
        c = cal[f"cam_{i:02d}"]
        size = tuple(int(v) for v in cv2.VideoCapture(str(DATA / "videos" / f"cam{i:02d}.mp4")).read()[1].shape[1::-1])
        cams.append(
            Camera(np.array(c["matrix"]), np.array(c["distortions"]), np.array(c["rotation"]),
                   np.array(c["translation"]) * 1000.0, size, name=c["name"])
        )  # fmt: skip
    return Rig(tuple(cams))


def iou(a, b):
    return (a & b).sum((1, 2)) / np.maximum((a | b).sum((1, 2)), 1)


def median_baseline(rig, frames, s: pf.PlateFreeSettings):
    """The median of the videos as the background (no hull), same segmentation and clean-up."""
    out = []
    for cam, f in zip(pf.scaled_rig(rig, s.scale), frames, strict=True):
        st = pf._small(f, cam.image_size, s.blur_px)
        bg, noise, _ = pf._background(st, np.zeros(st.shape[:3], dtype=bool), s)
        small = [pf._clean(pf._foreground(x, bg, noise, s), None, s) for x in st]
        h, w = f.shape[1:3]
        out.append(np.stack([cv2.resize(m.astype(np.float32), (w, h)) > 0.5 for m in small]))
    return out


def figure(frames, refs, ours, picks, path):
    rows = []
    for j in picks:
        tiles = []
        for f, r, o in zip(frames, refs, ours, strict=True):
            img = f[j].copy()
            img[o[j]] = (0.45 * img[o[j]] + (0, 140, 0)).astype(np.uint8)
            cs, _ = cv2.findContours(r[j].astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, cs, -1, (0, 0, 255), 6)
            tiles.append(cv2.resize(img[:, :1080], (270, 480), interpolation=cv2.INTER_AREA))
        rows.append(np.hstack(tiles))
    cv2.imwrite(str(path), np.vstack(rows))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--step", type=int, default=3)
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.0, 14.0, 22.0, 30.0])
    ap.add_argument("--gaps", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    idx = list(range(0, 100, args.step))
    rig = load_rig()
    t0 = time.perf_counter()
    frames = [np.stack(read_frames(DATA / "videos" / f"cam{i:02d}.mp4", idx)) for i in range(1, 5)]
    refs = [
        np.stack([cv2.imread(str(DATA / "masks_mediapipe_pose" / f"cam{i:02d}" / f"{j:04d}.png"), 0) > 0 for j in idx])
        for i in range(1, 5)
    ]
    t_read = time.perf_counter() - t0
    base_s = pf.PlateFreeSettings()
    base = [iou(b, r) for b, r in zip(median_baseline(rig, frames, base_s), refs, strict=True)]
    runs = {}
    for gap in args.gaps:
        for th in args.thresholds:
            t = time.perf_counter()
            cv2.setRNGSeed(0)  # GrabCut draws from OpenCV's global generator
            res = pf.plate_free(rig, frames, settings=pf.PlateFreeSettings(scene_match=th, subject_gap_voxels=gap))
            key = (th, gap)
            runs[key] = (res, [iou(m, r) for m, r in zip(res.masks, refs, strict=True)], time.perf_counter() - t)
            print(key, [round(float(x.mean()), 3) for x in runs[key][1]], round(runs[key][2], 1), flush=True)
    default = (base_s.scene_match, base_s.subject_gap_voxels)
    if default not in runs:
        default = next(iter(runs))
    res, ious, secs = runs[default]
    names = rig.names
    lines = [
        "# Plate-free silhouettes on pose2sim_balancing (no empty-scene video)",
        "",
        f"`python experiments/eval_silhouettes.py --step {args.step}`: frames 0:100:{args.step} ({len(idx)}) "
        "of 4 cameras,",
        "IoU against the shared MediaPipe masks (masks_mediapipe_pose, a learned segmenter's output, not",
        f"ground truth). Settings: PlateFreeSettings() defaults (scene_match={default[0]}, "
        f"subject_gap_voxels={default[1]}). One machine core",
        "pair (2 shared cores), CPU JAX.",
        "",
        "## IoU per camera (in-sample: the default settings)",
        "",
        "| camera | mean | median | min | median-of-videos baseline mean | median | min |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, a, b in zip(names, ious, base, strict=True):
        lines.append(
            f"| {n} | {a.mean():.3f} | {np.median(a):.3f} | {a.min():.3f} | "
            f"{b.mean():.3f} | {np.median(b):.3f} | {b.min():.3f} |"
        )
    allv = np.concatenate(ious)
    allb = np.concatenate(base)
    lines.append(f"| all | {allv.mean():.3f} | {np.median(allv):.3f} | {allv.min():.3f} | {allb.mean():.3f} | "
                 f"{np.median(allb):.3f} | {allb.min():.3f} |")  # fmt: skip
    lines += [
        "",
        "## Leave one camera out ((scene_match, subject_gap_voxels) chosen on the other three cameras)",
        "",
        "| held-out camera | chosen (scene_match, gap) | held-out mean IoU "
        "| in-sample best mean IoU (its own best pair) |",
        "|---|---|---|---|",
    ]
    ths = list(runs)
    table = np.array([[runs[t][1][c].mean() for c in range(4)] for t in ths])  # (thresholds, cams)
    held = []
    for c in range(4):
        others = [k for k in range(4) if k != c]
        best = int(np.argmax(table[:, others].mean(axis=1)))
        held.append(table[best, c])
        lines.append(
            f"| {names[c]} | {ths[best]} | {table[best, c]:.3f} | "
            f"{table[:, c].max():.3f} ({ths[int(np.argmax(table[:, c]))]}) |"
        )
    lines.append(f"| mean | | {np.mean(held):.3f} | {table.max(axis=0).mean():.3f} |")
    header = "| scene_match | subject_gap_voxels | " + " | ".join(names) + " | all | seconds |"
    lines += ["", "Mean IoU per setting and camera:", "", header, "|---|---|" + "---|" * (len(names) + 2)]
    for t, row in zip(ths, table, strict=True):
        lines.append(
            f"| {t[0]} | {t[1]} | " + " | ".join(f"{v:.3f}" for v in row)
            + f" | {np.concatenate(runs[t][1]).mean():.3f} | {runs[t][2]:.1f} |"
        )
    lines += [
        "",
        "## Time per stage (default settings, seconds)",
        "",
        f"reading {len(idx)} x 4 frames: {t_read:.1f}; "
        + "; ".join(f"{k}: {v:.1f}" for k, v in res.seconds.items())
        + f"; total {secs:.1f}",
        "",
        f"GrabCut rounds {res.iterations}, changed fraction per round {np.round(res.changed, 3).tolist()}, "
        "pixels the final masks cover in (nearly) every frame per camera "
        f"{np.round(res.inpainted, 3).tolist()}, "
        f"bounds {np.round(res.bounds[0]).tolist()} .. {np.round(res.bounds[1]).tolist()} mm",
        "",
        "Figure: real_silhouettes.png (rows: frames 0, 48, 96 when step is 3; red: the reference outline; "
        "green: ours).",
    ]
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "real_silhouettes.md"
    kept = ""
    if path.exists() and "## Where it fails" in path.read_text():
        kept = "\n" + path.read_text()[path.read_text().index("## Where it fails"):]
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines) + "\n" + kept)
    tmp.replace(path)
    picks = [0, len(idx) // 2, len(idx) - 1]
    figure(frames, refs, res.masks, picks, OUT / "real_silhouettes.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
