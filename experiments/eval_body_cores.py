"""Does the torso-core test (``nssjax.sequence.subjects.body_cores``) ever split one body? And does it
split two bodies side by side? (issue 26)

- Single bodies: every body-sized component of every frame of 9 clips (the procedural waving, walking and
  jumping jacks, and six shared BVH clips; 12 frames at 10 Hz), capsule and MakeHuman bodies, at 50 and
  25 mm, directly voxelized and carved from a 4-camera three-sided rig (``eval_accuracy``'s), and the real
  recording carved with its shared masks at 25 mm (``--real FILE``, a ``nssjax capture`` output). A
  split there is a false split.
- Two bodies: the touching frames of two clips side by side (``synth.scenes``), pelvis 600, 650 and 700 mm
  apart, 5 pairs of clips, capsule and MakeHuman bodies, at 50 and 25 mm, directly voxelized: the test
  should find two cores in every one.

    python experiments/eval_body_cores.py --real vol_masks.npz --md experiments/results/body_cores.md
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

import nssjax.synth as S
from nssjax.io import load_sequence
from nssjax.io.atomic import atomic_open
from nssjax.sequence.bodies import MIN_BODY_MM3, _components, body_cores
from nssjax.sequence.subjects import TrackConfig
from nssjax.synth.makehuman import load_makehuman
from nssjax.synth.scenes import synthesize_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
import eval_accuracy as EA  # noqa: E402
from eval_subjects import PAIRS, SHARED, clip  # noqa: E402

CLIPS = ("waving", "walking", "jumping_jacks", "fair1_jumping", "fair1_wave_hello", "fair1_zombie", "131_01", "10_01",
         "131_03")  # fmt: skip


def splits(volumes, cfg: TrackConfig) -> tuple[int, int]:
    """(components split, body-sized components)."""
    split = n = 0
    for v in volumes:
        comp, k, _ = _components(v, int(np.ceil(MIN_BODY_MM3 / v.voxel_volume_mm3)))
        idx, pts = v.indices(), v.points()
        for j in range(k):
            n += 1
            split += bool(body_cores(idx[comp == j], pts[comp == j], v.voxel_size, cfg.core_depth_mm,
                                     cfg.core_apart_mm))  # fmt: skip
    return split, n


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--real", type=Path, default=None, help="a nssjax capture file of the real recording")
    ap.add_argument("--md", type=Path, default=None)
    a = ap.parse_args(argv)
    cfg = TrackConfig()
    mh = load_makehuman(SHARED / "bodymodel" / "makehuman")
    t0 = time.perf_counter()
    single, two = [], []
    for vox in (50.0, 25.0):
        for body in ("capsules", "makehuman"):
            for cams in (0, 4):
                s = n = 0
                for name in CLIPS:
                    seq, src = EA.synthesize(clip(name, a.frames, 10.0), body, vox, None, mh)
                    vols = [f.volume for f in seq.frames] if cams == 0 else EA.carved_volumes(seq, src, cams, vox, None)
                    ds, dn = splits(vols, cfg)
                    s, n = s + ds, n + dn
                single.append((f"{body}, {vox:g} mm, {'direct' if cams == 0 else f'{cams} cameras'}", s, n))
                print(single[-1], file=sys.stderr, flush=True)
            ok = n = 0
            for name_a, name_b in PAIRS:
                ma, mb = clip(name_a, 10, 10.0), clip(name_b, 10, 10.0)
                T = min(ma.n_frames, mb.n_frames)
                ma, mb = ma.subset(range(T)), mb.subset(range(T))
                pa = ma.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0)
                pb = mb.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0)
                for d in (600.0, 650.0, 700.0):
                    off = np.r_[np.round((pa - pb + [d, 0.0]) / vox) * vox, 0.0]
                    sc = synthesize_scene([ma, mb], [np.zeros(3), off], vox, body=None if body == "capsules" else mh)
                    for t in np.flatnonzero(sc.touching):
                        v = sc.volumes[t]
                        cores = body_cores(v.indices(), v.points(), v.voxel_size, cfg.core_depth_mm, cfg.core_apart_mm)
                        ok, n = ok + (len(cores) == 2), n + 1
            two.append((f"{body}, {vox:g} mm, direct", ok, n))
            print(two[-1], file=sys.stderr, flush=True)
    if a.real is not None:
        vols = load_sequence(a.real)
        vols = vols[0] if isinstance(vols, tuple) else vols
        s, n = splits(vols, cfg)
        single.append((f"real recording ({a.real.name}), 25 mm, 4 cameras", s, n))
    cmd = "python experiments/eval_body_cores.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = [
        "# The torso-core test: false splits of one body, and two bodies side by side (issue 26)", "",
        f"`{cmd}` ({platform.machine()}, {time.perf_counter() - t0:.0f} s). `TrackConfig()`: eroded "
        f"{cfg.core_depth_mm:g} mm deep, cores at least {cfg.core_apart_mm:g} mm apart horizontally. "
        f"Clips: {', '.join(CLIPS)}, {a.frames} frames each at 10 Hz.", "",
        "| single bodies | components split | body-sized components |", "|---|---|---|",
        *[f"| {label} | {s} | {n} |" for label, s, n in single], "",
        "| two bodies side by side, touching frames | split in two | frames |", "|---|---|---|",
        *[f"| {label} | {ok} | {n} |" for label, ok, n in two], "",
    ]  # fmt: skip
    text = "\n".join(lines)
    if a.md:
        with atomic_open(a.md, "w") as f:
            f.write(text)
    print(text)
    return {"single": single, "two": two}


if __name__ == "__main__":
    main()
