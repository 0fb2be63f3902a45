"""Several subjects in one capture (issue 26): per-subject accuracy on two-body scenes against the
same clips alone, identity switches, joined frames and how well their voxels are split.

For every pair of clips (A, B), capsule bodies, directly voxelized:
- *alone*: each clip by itself through ``nssjax.run_sequence`` (the single-body numbers);
- *apart*: both in one capture, B moved by a constant offset (a multiple of the voxel, so each
  body's voxels are exactly its voxels alone) ``--apart-mm`` to the side of A's mean pelvis;
- *touching*: B starts ``--touch-from-mm`` to the side, walks up to ``--near-mm`` from A's mean pelvis
  in ``--ramp`` frames (``synth.scenes.excursion``; 1600 -> 650 mm in 3 frames at 10 Hz is 3.2 m/s),
  stays ``--hold`` frames and goes back, so the two volumes join for some frames;
both scenes through ``run_sequence(..., subjects=2)``. MPJPE is the accuracy harness's (head,
elbows, wrists, knees, ankles; ``experiments/eval_accuracy.py``), each subject scored over its
own frames against its own joints; identity switches, merges and the split accuracy of joined
frames come from ``nssjax.evaluation.subjects``.

    python experiments/eval_subjects.py --json experiments/results/subjects.json

writes the JSON and ``experiments/results/subjects.md``; ``--collect A.json B.json --json C.json`` merges
runs (their pairs, each run's command kept) into one table.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import nssjax
import nssjax.synth as S
from nssjax.evaluation import TARGET_JOINTS, score_motion
from nssjax.evaluation.subjects import score_subject_motions, score_tracking
from nssjax.io.atomic import atomic_open
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.sequence.subjects import TrackConfig, track_subjects
from nssjax.synth.bvh_body import bvh_motion
from nssjax.synth.makehuman import load_makehuman, makehuman_motion_frames
from nssjax.synth.scenes import excursion, synthesize_scene

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
COLS = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
KEYS = ("voxel_mm", "frames", "fps", "apart_mm", "touch_from_mm", "near_mm", "ramp", "hold", "body")
PAIRS = (
    ("waving", "jumping_jacks"),
    ("walking", "waving"),
    ("fair1_wave_hello", "fair1_jumping"),
    ("fair1_zombie", "10_01"),
    ("131_01", "fair1_wave_hello"),
)


def clip(name: str, frames: int, fps: float):
    if name in S.PROCEDURAL_MOTIONS:
        return S.PROCEDURAL_MOTIONS[name](n_frames=frames, fps=fps)
    return bvh_motion(SHARED / "bvh" / f"{name}.bvh", fps=fps, max_frames=frames)


def mpjpe(joints, gt, rows=None) -> float | None:
    err = score_motion(np.asarray(joints), gt).joint_error_mm[:, COLS]
    if rows is not None:
        err = err[rows]
    return float(np.nanmean(err)) if np.isfinite(err).any() else None


def _mean_pelvis_xy(m) -> np.ndarray:
    return np.r_[m.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0), 0.0]


_BODIES: dict = {}


def _body(args):
    """The MakeHuman body (``--body makehuman``, loaded once) or None (capsules)."""
    if getattr(args, "body", "capsules") != "makehuman":
        return None
    if "makehuman" not in _BODIES:
        _BODIES["makehuman"] = load_makehuman(SHARED / "bodymodel" / "makehuman")
    return _BODIES["makehuman"]


def scene_row(kind, a, b, offset_b, args, alone) -> dict:
    t = time.perf_counter()
    sc = synthesize_scene([a, b], [np.zeros(3), offset_b], args.voxel_mm, body=_body(args))
    t_synth = time.perf_counter() - t
    t = time.perf_counter()
    res = nssjax.run_sequence(sc.volumes, fps=sc.fps, subjects=2)
    wall = time.perf_counter() - t
    ts = score_tracking(res.tracking, sc)
    scores = score_subject_motions(res, sc)
    row = {
        "scene": kind, "frames": sc.n_frames, "touching_frames": int(sc.touching.sum()),
        "subjects_found": res.tracking.n_subjects, "identity_switches": ts.identity_switches, "merges": ts.merges,
        "synth_s": t_synth, "run_s": wall, "subjects": [],
    }  # fmt: skip
    touch = np.asarray(sc.touching)
    acc = ts.split_accuracy[touch]
    row["split_accuracy_joined_min"] = float(np.nanmin(acc)) if touch.any() else None
    row["split_accuracy_joined_mean"] = float(np.nanmean(acc)) if touch.any() else None
    for s, (i, score) in enumerate(scores):
        sub: dict = {"clip": sc.names[s], "mpjpe_alone_mm": alone[s]["mpjpe_mm"]}
        if i < 0 or score is None:
            sub.update(mpjpe_mm=None, error="no motion" if i >= 0 else "not tracked")
            row["subjects"].append(sub)
            continue
        frames = res.frames[i]
        joined = res.joined[i]
        flagged = np.zeros(sc.n_frames, dtype=bool)
        flagged[frames] = joined
        err = score.joint_error_mm[:, COLS]
        sub.update(
            mpjpe_mm=float(np.nanmean(err)), n_frames=len(frames), joined_flagged=int(joined.sum()),
            flags_match_touching=bool(np.array_equal(flagged, touch)),
            mpjpe_joined_mm=float(np.nanmean(err[joined])) if joined.any() else None,
            mpjpe_alone_joined_mm=(
                mpjpe(alone[s]["joints"], alone[s]["gt"], rows=frames[joined]) if joined.any() else None
            ),
            measured=int(sum(f.name == "MEASURED" for f in res.motions[i].fill)),
        )  # fmt: skip
        row["subjects"].append(sub)
    return row


def evaluate_pair(name_a, name_b, args, log) -> dict:
    a, b = clip(name_a, args.frames, args.fps), clip(name_b, args.frames, args.fps)
    T = min(a.n_frames, b.n_frames)
    a, b = a.subset(range(T)), b.subset(range(T))
    alone = []
    for m in (a, b):
        body = _body(args)
        seq = S.synthesize(m, args.voxel_mm) if body is None else makehuman_motion_frames(body, m, args.voxel_mm)
        t = time.perf_counter()
        mo = nssjax.run_sequence(seq.volumes, fps=seq.fps)
        alone.append({"mpjpe_mm": mpjpe(mo.joints, seq.joints), "joints": np.asarray(mo.joints), "gt": seq.joints,
                      "run_s": time.perf_counter() - t})  # fmt: skip
    vs = args.voxel_mm
    centre = _mean_pelvis_xy(a) - _mean_pelvis_xy(b)
    apart = np.round((centre + [args.apart_mm, 0, 0]) / vs) * vs
    out = {"pair": [name_a, name_b], "frames": T, "alone_run_s": [x["run_s"] for x in alone], "scenes": []}
    out["scenes"].append(scene_row("apart", a, b, apart, args, alone))
    log(f"  apart: {json.dumps(out['scenes'][-1]['subjects'], default=str)[:300]}")
    path = excursion(
        T, centre + [args.touch_from_mm, 0, 0], centre + [args.near_mm, 0, 0], n_ramp=args.ramp, n_hold=args.hold
    )
    out["scenes"].append(scene_row("touching", a, b, path, args, alone))
    log(f"  touching: {json.dumps(out['scenes'][-1], default=str)[:400]}")
    return out


def tracking_rows(args) -> list[dict]:
    """Tracking alone (no motions; cheap): every built-in pair touching, three bodies apart, a subject
    leaving the box and coming back; identity switches, merges, joined flags and split accuracy."""
    T = args.frames
    scenes = []
    for a_name, b_name in PAIRS:
        a, b = clip(a_name, T, args.fps), clip(b_name, T, args.fps)
        n = min(a.n_frames, b.n_frames)
        a, b = a.subset(range(n)), b.subset(range(n))
        c = _mean_pelvis_xy(a) - _mean_pelvis_xy(b)
        path = excursion(n, c + [args.touch_from_mm, 0, 0], c + [args.near_mm, 0, 0], n_ramp=args.ramp,
                         n_hold=args.hold)  # fmt: skip
        scenes.append((f"{a_name} + {b_name} touching", synthesize_scene([a, b], [np.zeros(3), path], args.voxel_mm,
                                                                                 body=_body(args))))
        # joined from the first frame: near for two frames, then apart in ``ramp`` frames and staying apart
        w = np.clip((np.arange(n) - 1) / args.ramp, 0.0, 1.0)[:, None]
        start = c + [args.near_mm, 0, 0] + w * [args.touch_from_mm - args.near_mm, 0, 0]
        scenes.append((f"{a_name} + {b_name} joined at the start",
                       synthesize_scene([a, b], [np.zeros(3), start], args.voxel_mm, body=_body(args))))  # fmt: skip
        near = np.round((c + [args.near_mm, 0, 0]) / args.voxel_mm) * args.voxel_mm
        scenes.append((f"{a_name} + {b_name} side by side all along",
                       synthesize_scene([a, b], [np.zeros(3), near], args.voxel_mm, body=_body(args))))  # fmt: skip
    ms = [clip(x, T, args.fps) for x in ("waving", "walking", "jumping_jacks")]
    scenes.append(("three bodies apart", synthesize_scene(ms, [np.zeros(3), [2200.0, 1000, 0], [-2200.0, 0, 0]],
                                                          args.voxel_mm, body=_body(args))))  # fmt: skip
    n = max(T, 16)
    box = np.array([[-700.0, -700, 0], [2500, 700, 2100]])
    off = excursion(n, [1800.0, 0, 0], [1800.0, 1900, 0], n_ramp=6, n_hold=2)
    two = [S.waving(n_frames=n, fps=args.fps), S.jumping_jacks(n_frames=n, fps=args.fps)]
    scenes.append(("waving + jumping_jacks, B leaves the box and returns",
                   synthesize_scene(two, [np.zeros(3), off], args.voxel_mm, box=box, body=_body(args))))  # fmt: skip
    rows = []
    configs = {"forward": TrackConfig(both_ways=False, core_apart_mm=0.0),
               "both ways": TrackConfig(core_apart_mm=0.0), "both ways + cores": TrackConfig()}  # fmt: skip
    for (name, sc), passes in ((x, b) for x in scenes for b in configs):
        tr = track_subjects(sc.volumes, configs[passes])
        ts = score_tracking(tr, sc)
        touch = np.asarray(sc.touching)
        flags = all(
            np.array_equal(tr.joined[ts.owner_of[s]], touch) for s in range(sc.n_subjects) if ts.owner_of[s] >= 0
        )
        rows.append({
            "scene": name, "passes": passes, "frames": sc.n_frames,
            "subjects": sc.n_subjects, "tracked": tr.n_subjects,
            "touching_frames": int(touch.sum()), "touching_at_start": bool(touch[0]),
            "flags_match_touching": bool(flags),
            "identity_switches": ts.identity_switches, "merges": ts.merges,
            "returns": [int(tr.returns[ts.owner_of[s]]) if ts.owner_of[s] >= 0 else None for s in range(sc.n_subjects)],
            "split_accuracy_joined_min": float(np.nanmin(ts.split_accuracy[touch])) if touch.any() else None,
        })  # fmt: skip
    return rows


def _f(x, fmt=".1f") -> str:
    return "-" if x is None else format(x, fmt)


def markdown(result: dict) -> str:
    m = result["meta"]
    lines = [
        "# Several subjects in one capture (issue 26)",
        "",
        f"`{m['command']}` ({m['machine']}, jax {m['jax']}, {m['wall_seconds']:.0f} s). "
        f"{'MakeHuman' if m.get('body') == 'makehuman' else 'Capsule'} bodies, directly "
        f"voxelized at {m['voxel_mm']:g} mm, {m['frames']} frames at {m['fps']:g} Hz per clip; B {m['apart_mm']:g} mm "
        f"beside A (apart), or walking from {m['touch_from_mm']:g} to {m['near_mm']:g} mm in {m['ramp']} frames, "
        f"{m['hold']} frames there and back (touching). MPJPE: head, elbows, "
        "wrists, knees, ankles (mm), each subject over its own frames; alone: the same clip by itself.",
        "",
        "| pair | scene | touching frames | flagged (A, B) | flags = touching | split accuracy joined (min / mean) | "
        "switches | merges | measured frames (A, B) | MPJPE A (alone) | MPJPE B (alone) | A joined frames (alone) | "
        "B joined frames (alone) | run s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in result["pairs"]:
        for sc in p["scenes"]:
            sa, sb = sc["subjects"]
            lines.append(
                f"| {' + '.join(p['pair'])} | {sc['scene']} | {sc['touching_frames']} | "
                f"{sa.get('joined_flagged', '-')}, {sb.get('joined_flagged', '-')} | "
                f"{'yes' if sa.get('flags_match_touching') and sb.get('flags_match_touching') else 'no'} | "
                f"{_f(sc['split_accuracy_joined_min'], '.3f')} / {_f(sc['split_accuracy_joined_mean'], '.3f')} | "
                f"{sc['identity_switches']} | {sc['merges']} | {sa.get('measured', '-')}, {sb.get('measured', '-')} | "
                f"{_f(sa.get('mpjpe_mm'))} ({_f(sa['mpjpe_alone_mm'])}) | {_f(sb.get('mpjpe_mm'))} "
                f"({_f(sb['mpjpe_alone_mm'])}) | {_f(sa.get('mpjpe_joined_mm'))} "
                f"({_f(sa.get('mpjpe_alone_joined_mm'))}) "
                f"| {_f(sb.get('mpjpe_joined_mm'))} ({_f(sb.get('mpjpe_alone_joined_mm'))}) | {sc['run_s']:.0f} |"
            )
    lines += [
        "",
        "Tracking alone (the same settings; every pair of clips touching, three bodies, a subject leaving the box):",
        "",
        "| scene | passes | frames | subjects / tracked | touching frames | joined flags = touching "
        "| split accuracy joined (min) | switches | merges | returns |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["tracking"]:
        lines.append(
            f"| {r['scene']} | {r.get('passes', 'forward')} | {r['frames']} | {r['subjects']} / {r['tracked']} | "
            f"{r['touching_frames']}"
            f"{' (from frame 0)' if r['touching_at_start'] else ''} | {'yes' if r['flags_match_touching'] else 'no'} | "
            f"{_f(r['split_accuracy_joined_min'], '.3f')} | {r['identity_switches']} | {r['merges']} | {r['returns']} |"
        )
    s = result["summary"]
    lines += [
        "",
        f"Identity switches over all scenes: {s['identity_switches']} (target 0); merges {s['merges']}. "
        f"Mean MPJPE, apart: {_f(s['apart_mpjpe_mm'])} mm against {_f(s['alone_mpjpe_mm'])} mm alone; touching: "
        f"{_f(s['touching_mpjpe_mm'])} mm (on the joined frames {_f(s['touching_joined_mpjpe_mm'])} mm against "
        f"{_f(s['alone_joined_mpjpe_mm'])} mm alone on the same frames).",
        "",
        "Reading it: apart, every subject's voxels are exactly its voxels alone (the offset is a multiple of the "
        "voxel), so the same motion comes out. Touching, the joined frames are split by geodesic distance from each "
        "subject's registered previous voxels (split accuracy above); voxels of limbs in contact still go to the "
        "wrong body, most joined frames keep a posture of their own but a worse one, and a few have none and are "
        "filled and fitted (measured frames). Run s: wall seconds of this run, compilation included (not a "
        "benchmark). "
        "B also moves sideways at 3.2 m/s in the touching scene, which the sequence pass's 3 Hz low-pass filter "
        "smooths: part of B's extra error is that, not the split (A is not moved). Bodies joined from the first "
        "frame are told apart by tracking from the last frame back (the tracking table's 'joined at the start').",
        "",
    ]
    return "\n".join(lines)


def summarize(pairs) -> dict:
    def mean(xs):
        xs = [x for x in xs if x is not None]
        return float(np.mean(xs)) if xs else None

    scenes = [(sc, sub) for p in pairs for sc in p["scenes"] for sub in sc["subjects"]]
    return {
        "identity_switches": int(sum(sc["identity_switches"] for p in pairs for sc in p["scenes"])),
        "merges": int(sum(sc["merges"] for p in pairs for sc in p["scenes"])),
        "alone_mpjpe_mm": mean([sub["mpjpe_alone_mm"] for sc, sub in scenes if sc["scene"] == "apart"]),
        "apart_mpjpe_mm": mean([sub.get("mpjpe_mm") for sc, sub in scenes if sc["scene"] == "apart"]),
        "touching_mpjpe_mm": mean([sub.get("mpjpe_mm") for sc, sub in scenes if sc["scene"] == "touching"]),
        "touching_joined_mpjpe_mm": mean(
            [sub.get("mpjpe_joined_mm") for sc, sub in scenes if sc["scene"] == "touching"]
        ),
        "alone_joined_mpjpe_mm": mean(
            [sub.get("mpjpe_alone_joined_mm") for sc, sub in scenes if sc["scene"] == "touching"]
        ),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--collect", nargs="+", type=Path, help="merge these result files into --json (no runs)")
    ap.add_argument("--md", type=Path, help="Markdown table (default: subjects.md beside --json)")
    ap.add_argument("--voxel-mm", type=float, default=50.0)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--apart-mm", type=float, default=2000.0)
    ap.add_argument("--touch-from-mm", type=float, default=1600.0)
    ap.add_argument("--near-mm", type=float, default=650.0)
    ap.add_argument("--ramp", type=int, default=3, help="frames B takes to walk up to A (and back)")
    ap.add_argument("--hold", type=int, default=2, help="frames B stays near A")
    ap.add_argument("--pairs", nargs="*", default=None, help="A+B names (default: the built-in pairs)")
    ap.add_argument("--body", choices=("capsules", "makehuman"), default="capsules",
                    help="the bodies of the scenes (makehuman: the shared MakeHuman body, every subject)")
    ap.add_argument("--tracking-only", action="store_true",
                    help="only the tracking scenes (no motions; seconds): --json and --md get their table")
    args = ap.parse_args(argv)
    if args.tracking_only:
        return _write_tracking(args, argv)
    if args.collect:
        return _write(collect([json.loads(p.read_text()) for p in args.collect]), args)
    pairs = PAIRS if args.pairs is None else tuple(tuple(p.split("+")) for p in args.pairs)
    log = lambda *a: print(*a, file=sys.stderr, flush=True)  # noqa: E731
    t0 = time.perf_counter()
    out = []
    for a, b in pairs:
        log(f"{a} + {b} ...")
        out.append(evaluate_pair(a, b, args, log))
    argv_s = " ".join(argv if argv is not None else sys.argv[1:])
    result = {
        "meta": {
            "command": f"python experiments/eval_subjects.py {argv_s}",
            "machine": platform.machine(),
            "jax": __import__("jax").__version__,
            "wall_seconds": time.perf_counter() - t0,
            **{k: getattr(args, k) for k in KEYS},
        },  # fmt: skip
        "pairs": out,
        "tracking": tracking_rows(args),
        "summary": summarize(out),
    }
    return _write(result, args)


def collect(results: list[dict]) -> dict:
    """One result of several runs made with the same settings (their commands and times kept)."""
    keys = KEYS
    if len({tuple(r["meta"].get(k, "capsules" if k == "body" else None) for k in keys) for r in results}) != 1:
        raise SystemExit("--collect: the runs were made with different settings")
    pairs = [p for r in results for p in r["pairs"]]
    meta = dict(results[0]["meta"])
    meta["command"] = "`; `".join(r["meta"]["command"] for r in results)
    meta["wall_seconds"] = sum(r["meta"]["wall_seconds"] for r in results)
    tracking = results[0].get("tracking") or tracking_rows(argparse.Namespace(**{k: meta.get(k) for k in keys}))
    return {"meta": meta, "pairs": pairs, "tracking": tracking, "summary": summarize(pairs)}


def _write_tracking(args, argv) -> dict:
    t0 = time.perf_counter()
    rows = tracking_rows(args)
    argv_s = " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"command": f"python experiments/eval_subjects.py {argv_s}", "machine": platform.machine(),
            "wall_seconds": time.perf_counter() - t0, **{k: getattr(args, k) for k in KEYS}}  # fmt: skip
    by = {p: [r for r in rows if r["passes"] == p] for p in dict.fromkeys(r["passes"] for r in rows)}
    lines = [
        "# Several subjects: tracking alone (issue 26)", "",
        f"`{meta['command']}` ({meta['machine']}, {meta['wall_seconds']:.0f} s). "
        f"{'MakeHuman' if args.body == 'makehuman' else 'Capsule'} bodies directly voxelized "
        f"at {args.voxel_mm:g} mm, {args.frames} frames at {args.fps:g} Hz; touching: B walks from "
        f"{args.touch_from_mm:g} to {args.near_mm:g} mm of A's mean pelvis and back; joined at the start: B "
        f"{args.near_mm:g} mm from A for two frames, then {args.touch_from_mm:g} mm away; side by side all along: "
        f"B {args.near_mm:g} mm from A in every frame. Each scene tracked from the first frame on only "
        "(`TrackConfig(both_ways=False, core_apart_mm=0)`), both ways without the torso cores "
        "(`core_apart_mm=0`), and both ways with them (the default).", "",
        "| scene | passes | frames | subjects / tracked | touching frames | joined flags = touching "
        "| split accuracy joined (min) | switches | merges | returns |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['passes']} | {r['frames']} | {r['subjects']} / {r['tracked']} | "
            f"{r['touching_frames']}{' (from frame 0)' if r['touching_at_start'] else ''} | "
            f"{'yes' if r['flags_match_touching'] else 'no'} | {_f(r['split_accuracy_joined_min'], '.3f')} | "
            f"{r['identity_switches']} | {r['merges']} | {r['returns']} |"
        )
    lines += ["", "Over all scenes: " + "; ".join(
        f"{p}: {sum(r['identity_switches'] for r in rs)} identity switches, {sum(r['merges'] for r in rs)} merges, "
        f"{sum(r['tracked'] == r['subjects'] for r in rs)} of {len(rs)} scenes with as many subjects as bodies"
        for p, rs in by.items()) + " (target: 0 switches, 0 merges). A merged subject holds both bodies' voxels, "
        "so their split accuracy reads 1.000: the merges column is what counts there."]  # fmt: skip
    result = {"meta": meta, "tracking": rows}
    with atomic_open(args.json) as f:
        f.write(json.dumps(result, indent=2))
    with atomic_open(args.md or args.json.with_suffix(".md")) as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines), file=sys.stderr)
    return result


def _write(result: dict, args) -> dict:
    with atomic_open(args.json) as f:
        f.write(json.dumps(result, indent=2))
    with atomic_open(args.md or args.json.with_name("subjects.md")) as f:
        f.write(markdown(result))
    print(markdown(result), file=sys.stderr)
    return result


if __name__ == "__main__":
    main()
