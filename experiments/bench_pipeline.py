"""Where a whole sequence spends its time (issue 23): per stage, cold and warm, demo body and real recording.

    python experiments/bench_pipeline.py [--frames 10] [--cases demo50 demo25 demo20 real25] [--tag NAME]
    # writes experiments/results/pipeline_cpu.{json,md} (a run with --tag adds its rows beside the others)

- Cases: the demo's procedural capsule body (``nssjax.synth``, ``waving``; ``--frames`` frames at 10 Hz)
  at 50, 25 and 20 mm, and the real recording ``../shared/data/multiview/pose2sim_balancing`` (frames
  0:100:3, 34 frames at 25 mm) captured once with the shared MediaPipe masks exactly as
  ``experiments/eval_real.py`` does (``nssjax capture ... --masks``; its time reported apart).
- Cold: a new process (``python experiments/bench_pipeline.py --child CASE``) with ``NSSJAX_CACHE_DIR`` a
  new empty folder; warm: a second new process on the same folder. The child enables the cache as the
  command line does (``nssjax.cache.enable_compilation_cache``), builds the volumes, runs
  ``nssjax.run_sequence`` and writes the BVH; the process wall time includes its imports.
- Stages: per frame from ``Result.timings`` (graph, geodesics, mds, posture; the NSS stage split into
  shells = shell partition, clusters and the principal-curve tree, and curve = the rest: refinement of
  the tree, Shepard's interpolation, tips); per sequence from ``Motion.timings`` (correspondence, model,
  fill = ``fit_filled``, filter, forward kinematics) and the BVH write. Per-frame stages are given as the
  sum over the sequence and as the median over its frames (the median frame is past compilation).
- Compilations: ``jax.monitoring`` events of the child: programs sent to XLA (each distinct program
  once per process), of which compiled (persistent-cache misses) and read back (hits).
- The fill's quality on the fitted frames: ``fit_score`` (mm) and ``misfit`` (fraction) of the final
  motion's pose of each fitted frame (``nssjax.sequence.fit``), medians.
- The machine is 2 cores shared with other engineers: timings are noisy. Compare rows of one run side by
  side (ratios), not against another day's table; ``--repeats`` gives medians of several cold/warm pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REAL = HERE.parent.parent / "shared" / "data" / "multiview" / "pose2sim_balancing"
CASES = {"demo50": 50.0, "demo25": 25.0, "demo20": 20.0, "real25": 25.0}
FRAME_STAGES = ("graph", "geodesics", "mds", "shells", "curve", "posture")
SEQUENCE_STAGES = ("correspondence", "model", "fit_filled", "filter", "forward_kinematics", "write")


def _capture_real(work: Path) -> tuple[Path, float]:
    sys.path.insert(0, str(HERE))
    import eval_real

    ns = argparse.Namespace(voxel_mm=25.0, frames="0:100:3")
    return eval_real._capture("masks", ns, work)


def _timed_shells():
    """Time spent in the NSS stage's shell part (partition, clusters, tree), by wrapping those calls."""
    import nssjax.skeleton.nss as nss

    spent = [0.0]

    def wrap(fn):
        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[0] += time.perf_counter() - t

        return timed

    for name in ("shell_partition", "_cluster_pairs", "principal_curve_tree"):
        setattr(nss, name, wrap(getattr(nss, name)))
    return spent


def child(case: str, frames: int, volumes_path: str | None) -> dict:
    t_import = time.perf_counter()
    import jax
    import numpy as np

    import nssjax
    from nssjax.cache import enable_compilation_cache
    from nssjax.sequence.fit import fit_score, misfit
    from nssjax.sequence.motion import Fill

    events: dict[str, int] = {}

    def count(name, *a, **k):
        events[name] = events.get(name, 0) + 1

    jax.monitoring.register_event_listener(count)
    jax.monitoring.register_event_duration_secs_listener(count)
    folder = enable_compilation_cache()
    import_s = time.perf_counter() - t_import
    voxel = CASES[case]
    if case.startswith("demo"):
        import nssjax.synth as S

        seq = S.synthesize(S.PROCEDURAL_MOTIONS["waving"](n_frames=frames), voxel)
        vols, fps, rig = [f.volume for f in seq.frames], seq.fps, None
    else:
        from nssjax.io import load_sequence, sequence_fps
        from nssjax.io.volumes import load_capture

        vols, fps, rig = load_sequence(volumes_path), sequence_fps(volumes_path) or 20.0, load_capture(volumes_path).rig
    shells = _timed_shells()
    per_frame: dict[str, list[float]] = {s: [] for s in FRAME_STAGES}
    t = time.perf_counter()
    motion = nssjax.run_sequence(vols, fps=fps, cameras=rig)
    run_s = time.perf_counter() - t
    t = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        motion.to_bvh(Path(tmp) / "motion.bvh")
    write_s = time.perf_counter() - t
    for r in motion.results:
        for s in ("graph", "geodesics", "mds", "posture"):
            per_frame[s].append(float(r.timings.get(s, 0.0)))
        per_frame["curve"].append(float(r.timings.get("nss", 0.0)))  # the shells' share taken out below
    # the wrapped calls' time went to the frames' nss stage; spread it by frame in proportion (a median only)
    total_nss = sum(per_frame["curve"]) or 1.0
    share = shells[0] / total_nss
    per_frame["shells"] = [x * share for x in per_frame["curve"]]
    per_frame["curve"] = [x * (1.0 - share) for x in per_frame["curve"]]
    seq_t = {k: float(v) for k, v in motion.timings.items()}
    seq_t["write"] = write_s
    fitted = [k for k, f in enumerate(motion.fill) if f is Fill.FITTED]
    scores = [
        fit_score(motion.model, motion.root_positions[k], motion.global_rotations[k], motion.results[k].volume.points(),
                  voxel)
        for k in fitted
    ]  # fmt: skip
    misfits = [
        misfit(motion.model, motion.root_positions[k], motion.global_rotations[k], motion.results[k].volume.points(),
               voxel)
        for k in fitted
    ]  # fmt: skip
    return {
        "case": case,
        "voxel_mm": voxel,
        "frames": motion.n_frames,
        "voxels_median": float(np.median([v.n_occupied for v in vols])),
        "fill": {f.name.lower(): sum(g is f for g in motion.fill) for f in Fill},
        "import_s": import_s,
        "run_sequence_s": run_s,
        "frame_sum_s": {s: float(sum(v)) for s, v in per_frame.items()},
        "frame_median_s": {s: float(statistics.median(v)) if v else 0.0 for s, v in per_frame.items()},
        "sequence_s": seq_t,
        "programs": events.get("/jax/compilation_cache/compile_requests_use_cache", 0),
        "compilations": events.get("/jax/compilation_cache/cache_misses", 0),
        "cache_hits": events.get("/jax/compilation_cache/cache_hits", 0),
        "cache_dir": str(folder),
        "fitted_score_mm_median": float(np.median(scores)) if scores else None,
        "fitted_misfit_median": float(np.median(misfits)) if misfits else None,
        "fitted_scores_mm": scores,
    }


def live(frames: int, rounds: int) -> dict:
    """``nssjax.run`` plus the posture on the demo body at 50 mm, one frame at a time, steady state: every
    frame run once first (compilations), then ``rounds`` passes over the frames timed frame by frame."""
    import numpy as np

    import nssjax
    import nssjax.synth as S
    from nssjax.cache import enable_compilation_cache

    enable_compilation_cache()
    seq = S.synthesize(S.PROCEDURAL_MOTIONS["waving"](n_frames=frames), 50.0)
    vols = [f.volume for f in seq.frames]
    for v in vols:
        nssjax.run(v)
    per, stages = [], {}
    for _ in range(rounds):
        for v in vols:
            t = time.perf_counter()
            r = nssjax.run(v)
            per.append(time.perf_counter() - t)
            for k, x in r.timings.items():
                stages.setdefault(k, []).append(float(x))
    ok = sum(r.posture is not None for r in (nssjax.run(v) for v in vols[:3]))
    med = float(np.median(per))
    return {"frames": frames, "rounds": rounds, "s_per_frame_median": med, "frames_per_s": 1.0 / med,
            "s_per_frame_p90": float(np.percentile(per, 90)), "postures_of_first_3": ok,
            "stage_median_s": {k: float(np.median(x)) for k, x in stages.items()}}  # fmt: skip


def _one(case: str, frames: int, cache: Path, vol: Path | None, tree: Path | None = None) -> dict:
    env = dict(os.environ, NSSJAX_CACHE_DIR=str(cache))
    if tree is not None:  # another checkout's nssjax (e.g. `git archive COMMIT | tar -x -C TREE`): side by side
        env["PYTHONPATH"] = str(tree)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, "--frames", str(frames)]
    if vol is not None:
        cmd += ["--volumes", str(vol)]
    t, c = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall, c2 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"child {case} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row["process_s"] = wall
    row["process_cpu_s"] = (c2.ru_utime + c2.ru_stime) - (c.ru_utime + c.ru_stime)
    return row


def _med(rows: list[dict], *path):
    vals = []
    for r in rows:
        v = r
        for p in path:
            v = v.get(p, 0.0) if isinstance(v, dict) else 0.0
        vals.append(float(v or 0.0))
    return statistics.median(vals)


def _md(data: dict) -> str:
    lines = [
        "# A whole sequence, stage by stage (issue 23)",
        "",
        "`python experiments/bench_pipeline.py` (see its docstring). Demo body: the procedural capsule body "
        "waving (`nssjax.synth`, 10 Hz); real: pose2sim_balancing frames 0:100:3 at 25 mm with the shared "
        "masks. Cold = new process, empty `NSSJAX_CACHE_DIR`; warm = second new process, same folder. "
        "2 cores shared with 5 other engineers (noisy): compare the columns of one run (ratios), medians "
        "over repeats where there are several. Seconds.",
        "",
    ]
    for tag, run in data["runs"].items():
        lines += [f"## {tag}", "", f"{run.get('note', '')} ({run['when']}, {run['repeats']} repeat(s))", ""]
        cases = list(run["cases"])
        hdr = "| stage | " + " | ".join(f"{c} cold | {c} warm" for c in cases) + " |"
        lines += [hdr, "|---|" + "---|---|" * len(cases)]

        def row(name, *path, fmt="{:.2f}", run=run, cases=cases, lines=lines):
            cells = []
            for c in cases:
                for k in ("cold", "warm"):
                    cells.append(fmt.format(_med(run["cases"][c][k], *path)))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")

        row("frames", "frames", fmt="{:.0f}")
        row("voxels per frame (median)", "voxels_median", fmt="{:.0f}")
        row("fitted frames", "fill", "fitted", fmt="{:.0f}")
        row("**process wall**", "process_s", fmt="**{:.1f}**")
        row("process CPU time (user + system)", "process_cpu_s", fmt="{:.1f}")
        row("imports", "import_s")
        row("run_sequence", "run_sequence_s", fmt="{:.1f}")
        for s in FRAME_STAGES:
            row(f"{s}, median frame", "frame_median_s", s, fmt="{:.3f}")
        for s in FRAME_STAGES:
            row(f"{s}, sum over frames", "frame_sum_s", s, fmt="{:.1f}")
        for s in SEQUENCE_STAGES:
            row(f"sequence: {s}", "sequence_s", s)
        row("programs (distinct, this process)", "programs", fmt="{:.0f}")
        row("programs compiled (cache misses)", "compilations", fmt="{:.0f}")
        row("persistent-cache hits", "cache_hits", fmt="{:.0f}")
        row("fitted frames: fit_score median (mm)", "fitted_score_mm_median", fmt="{:.1f}")
        row("fitted frames: misfit median", "fitted_misfit_median", fmt="{:.3f}")
        lines.append("")
        if run.get("capture_s") is not None:
            lines += [f"Real recording: `nssjax capture --masks` (done once, not in the columns): "
                      f"{run['capture_s']:.1f} s.", ""]  # fmt: skip
    if data.get("live"):
        lines += ["## Live at 50 mm: `nssjax.run` (with the posture) one frame at a time, steady state", "",
                  "`--live ROUNDS`: the demo body waving at 50 mm, every frame run once first (compilations), "
                  "then ROUNDS passes timed frame by frame, in one process.", "",
                  "| run | frames x rounds | s/frame (median) | frames/s | s/frame (p90) | graph | geodesics | mds "
                  "| nss | posture | ghosts |", "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for tag, r in data["live"].items():
            st = r["stage_median_s"]
            keys = ("graph", "geodesics", "mds", "nss", "posture", "ghosts")
            cells = " | ".join(f"{st.get(k, 0.0):.4f}" for k in keys)
            lines.append(f"| {tag} ({r['when']}) | {r['frames']} x {r['rounds']} | {r['s_per_frame_median']:.4f} | "
                         f"**{r['frames_per_s']:.1f}** | {r['s_per_frame_p90']:.4f} | {cells} |")  # fmt: skip
        lines.append("")
    if data.get("notes"):
        lines += ["## Notes", ""] + [f"- {n}" for n in data["notes"]] + [""]
    return "\n".join(lines) + "\n"


def _write(out: Path, data: dict) -> None:
    from nssjax.io.atomic import atomic_open

    with atomic_open(out.with_suffix(".json")) as f:
        f.write(json.dumps(data, indent=1))
    with atomic_open(out.with_suffix(".md")) as f:
        f.write(_md(data))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", choices=sorted(CASES), help=argparse.SUPPRESS)
    ap.add_argument("--volumes", help=argparse.SUPPRESS)
    ap.add_argument("--frames", type=int, default=10, help="frames of each demo clip")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=sorted(CASES))
    ap.add_argument("--repeats", type=int, default=1, help="cold/warm pairs per case (medians)")
    ap.add_argument("--tag", default="baseline", help="name of this run's table in the results")
    ap.add_argument("--note", default="")
    ap.add_argument(
        "--live",
        type=int,
        default=0,
        metavar="ROUNDS",
        help="instead: nssjax.run frame by frame at 50 mm, steady state, ROUNDS passes over --frames frames",
    )
    ap.add_argument("--tree", type=Path, help="run the children on the nssjax of this source tree (PYTHONPATH)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/nssjax-bench-pipeline"))
    ap.add_argument("--out", type=Path, default=HERE / "results" / "pipeline_cpu")
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child, args.frames, args.volumes)))
        return 0
    js = args.out.with_suffix(".json")
    if args.live:
        data = json.loads(js.read_text()) if js.exists() else {"runs": {}}
        row = live(args.frames, args.live)
        row["when"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        data.setdefault("live", {})[args.tag] = row
        _write(args.out, data)
        print(json.dumps(row, indent=1))
        return 0
    args.work.mkdir(parents=True, exist_ok=True)
    vol, capture_s = None, None
    if "real25" in args.cases:
        if not REAL.is_dir():
            raise SystemExit(f"{REAL} is absent: the real case needs ../shared/data")
        vol, capture_s = _capture_real(args.work)
    if args.tree is not None:
        args.note = f"{args.note} (nssjax of {args.tree})".strip()
    run = {"when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "repeats": args.repeats, "note": args.note,
           "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus", "capture_s": capture_s,
           "cases": {}}  # fmt: skip
    for case in args.cases:
        pairs = {"cold": [], "warm": []}
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory(prefix="nssjax-cache-", dir=args.work) as cache:
                for k in ("cold", "warm"):
                    r = _one(case, args.frames, Path(cache), vol if case == "real25" else None, args.tree)
                    pairs[k].append(r)
                    print(case, k, f"{r['process_s']:.1f} s", f"compiled {r['compilations']}",
                          f"fill {r['sequence_s'].get('fit_filled', 0):.1f} s", flush=True)  # fmt: skip
        run["cases"][case] = pairs
        data = json.loads(js.read_text()) if js.exists() else {"runs": {}}
        data["runs"][args.tag] = run  # written after every case: a run cut short keeps what it measured
        _write(args.out, data)
    print(args.out.with_suffix(".md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
