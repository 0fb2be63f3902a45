"""Two JAX processes on one machine's CPU: alone, side by side, and side by side pinned to cores.

Batch experiments are often run as several processes at once (one per clip or per setting).
On this project's 2-core machines two such processes slowed the sequence pass's model fits
(``refine.fit_poses``, the fill of ``run_sequence``) far more than the 2x one would expect of
sharing two cores: XLA's CPU thread pools hand the work of each solver step between threads,
and with two processes' pools on the same cores every hand-off waits on the scheduler. This
measures it: the same fit (the model of a synthetic waving sequence at 25 mm, fitted into one
frame from the pose of the frame before) repeated ``--fits`` times in

- ``alone``: one process;
- ``side_by_side``: ``--processes`` processes at once, unpinned;
- ``pinned``: the same, each process pinned to its own core(s) (``os.sched_setaffinity``, what
  ``taskset -c`` does; tests/conftest.py pins pytest-xdist workers this way).

Seconds per fit are medians over every process's steady-state fits; the first fit (compilation
included) is reported apart.

    python experiments/bench_concurrency.py --fits 8
    # writes experiments/results/concurrency_cpu.{json,md}
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def worker(fits: int, core: str | None) -> dict:
    if core:
        os.sched_setaffinity(0, {int(c) for c in core.split(",")})
    import numpy as np

    import nssjax
    import nssjax.synth as S
    from nssjax.kinematics.model import locals_from_globals
    from nssjax.refine import RefineConfig, fit_poses

    seq = S.synthesize(S.waving(n_frames=6), 25.0)
    vols = [f.volume for f in seq.frames]
    m = nssjax.run_sequence(
        vols, fps=seq.fps, config=nssjax.Config(sequence=nssjax.SequenceConfig(fit_filled=False, cutoff_hz=0))
    )
    cfg = RefineConfig(max_steps=100)
    P = vols[4].points()
    L0 = np.asarray(locals_from_globals(m.global_rotations[2][None], m.model.parents))  # two frames before: a real fit
    times, steps = [], []
    for _ in range(fits):
        t = time.perf_counter()
        _, _, st, _ = fit_poses(m.model, m.root_positions[2][None], L0, [P], cfg)
        times.append(time.perf_counter() - t)
        steps.append(int(st[0]))
    return {"times": times, "steps": steps}


def _launch(n: int, fits: int, pinned: bool) -> list[dict]:
    cores = sorted(os.sched_getaffinity(0))
    share = max(len(cores) // n, 1)
    procs = []
    for i in range(n):
        cmd = [sys.executable, __file__, "--worker", "--fits", str(fits)]
        if pinned:
            cmd += ["--core", ",".join(str(c) for c in cores[i * share : (i + 1) * share] or cores[-1:])]
        procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True))
    out = []
    for p in procs:
        stdout, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"a worker failed (exit {p.returncode})")
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fits", type=int, default=8, help="fits per process (the first includes compilation)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--json", type=Path, default=HERE / "results" / "concurrency_cpu.json")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--core", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(a.fits, a.core)), flush=True)
        return 0
    if a.fits < 2:
        ap.error("--fits must be at least 2 (the first fit includes compilation)")
    from nssjax.io.atomic import atomic_open

    rows = []
    for mode, n, pinned in (("alone", 1, False), ("side_by_side", a.processes, False), ("pinned", a.processes, True)):
        t = time.perf_counter()
        res = _launch(n, a.fits, pinned)
        wall = time.perf_counter() - t
        steady = [s for r in res for s in r["times"][1:]]
        rows.append({
            "mode": mode, "processes": n,
            "first_fit_s": statistics.median(r["times"][0] for r in res),
            "sec_per_fit_median": statistics.median(steady),
            "sec_per_fit_max": max(steady),
            "steps": sorted({s for r in res for s in r["steps"]}),
            "wall_s": wall,
        })  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    base = rows[0]["sec_per_fit_median"]
    meta = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "python": platform.python_version(),
        "fits_per_process": a.fits,
        "command": "python experiments/bench_concurrency.py " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    with atomic_open(a.json) as f:
        f.write(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    lines = [
        "# Two JAX processes on one CPU: a model fit alone, side by side, pinned",
        "",
        f"{meta['machine']}; `{meta['command']}`. One fit: `refine.fit_poses` of a synthetic waving",
        "sequence's model into one frame (25 mm), Levenberg-Marquardt; medians over every process's",
        "steady-state fits (the first, with compilation, apart).",
        "",
        "| mode | processes | s / fit (median) | slowest fit (s) | x alone | first fit (s) | LM steps | wall (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['mode']} | {r['processes']} | {r['sec_per_fit_median']:.3f} | {r['sec_per_fit_max']:.2f} | "
            f"{r['sec_per_fit_median'] / base:.1f} | {r['first_fit_s']:.1f} | {r['steps']} | {r['wall_s']:.0f} |"
        )
    with atomic_open(a.json.with_suffix(".md")) as f:
        f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
