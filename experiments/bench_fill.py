"""What filling a sequence's frames costs (issue 23): ``fit_filled`` cold and warm on the real recording.

    python experiments/bench_fill.py VOLUMES.npz [--repeats 3] [--json OUT.json]
    # VOLUMES.npz: nssjax capture Calib_qualisys.toml cam01.mp4 .. cam04.mp4 \
    #     --masks masks_mediapipe_pose/cam01 .. cam04 --voxel-mm 25 --frames 0:100:3 -o VOLUMES.npz

Every frame goes through ``nssjax.run`` once (with the capture record's cameras, as ``nssjax run``
does), then the sequence pass (``nssjax.sequence.run.sequence_pass``) runs ``--repeats`` times in the
same process: the first pays the fit's compilation, the others are steady state. Per pass: the
seconds of ``fit_filled`` (``Motion.timings``), the frames it fitted, the fits it ran and their
median seconds. Then the cost of one Jacobian of a filled frame's residuals
(``refine.residuals.frame_residuals``, ``jax.jacfwd`` as the least-squares solvers build it), with
``model_distance`` linearized per point (the library's) and as JAX differentiates it by itself
(``model_distance_plain``), side by side in the same process, for all the residuals and for the
voxel-to-model distance alone; and one fit of 1, 2, 4 and 8 starts of that frame batched in one
call (``vmap``), seconds per call. Run it on two trees at once with
``PYTHONPATH=TREE`` and one process pinned to each core (``taskset -c N``) to compare them.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time

import numpy as np


def _jacobian_ms(model, points, root, G, cfg, repeats: int = 50) -> dict[str, float]:
    import jax
    import jax.numpy as jnp

    import nssjax.refine.model as rm
    import nssjax.refine.residuals as rr
    from nssjax.kinematics.model import locals_of
    from nssjax.refine import make_frames
    from nssjax.refine.solve import n_params

    # the settings a tree's make_frames and frame_residuals take (the split RefineConfig, or the flat one before)
    sampling, problem = getattr(cfg, "sampling", cfg), getattr(cfg, "problem", cfg)
    frames = make_frames(root[None], locals_of(G[None], model.parents), [points], sampling, "fit")
    frame = jax.tree.map(lambda a: a[0], frames)
    w = jnp.asarray(rr.config_weights(problem), dtype=frame.points.dtype)
    y = jnp.zeros(n_params(len(model.parents)), dtype=frame.points.dtype)
    out = {}
    plain = getattr(rm, "model_distance_plain", None)
    # a tree before the per-point linearization has no model_distance_plain: its own is JAX's
    pairs = (("per_point", rm.model_distance), ("jax_own", plain)) if plain else (("jax_own", rm.model_distance),)
    radii = jnp.asarray(model.radii, dtype=frame.points.dtype)

    def distances(dist):  # the voxel-to-model distance alone, as a function of the increment
        def f(yy, fr):
            seg = rm.pose_from_increment(model, fr.root0, fr.local0, yy)[2]
            return dist(seg, radii, fr.points, problem.tau_mm)

        return f

    def timed(f) -> float:
        J = jax.jit(lambda y, fr: jax.jacfwd(lambda yy: f(yy, fr))(y))
        jax.block_until_ready(J(y, frame))
        t = time.perf_counter()
        for _ in range(repeats):
            jax.block_until_ready(J(y, frame))
        return (time.perf_counter() - t) / repeats * 1e3

    for name, dist in pairs:
        rr.model_distance = dist  # frame_residuals reads the name at call time
        out[name] = timed(lambda yy, fr: rr.frame_residuals(yy, model, fr, problem, w))
        out[f"{name}_distance_only"] = timed(distances(dist))
    rr.model_distance = rm.model_distance
    return out


def _batched_starts_s(model, points, root, G, cfg, sizes=(1, 2, 4, 8), repeats: int = 5) -> dict[int, dict]:
    """One ``fit_poses`` call fitting T starts of one frame at once (``vmap``): seconds per call and
    the starts' iterations, after a first call that compiles. The starts: the frame's fitted pose
    and its neighbours' (``root``/``G`` of frames k-1, k, k+1), roots jittered by 10 mm."""
    from nssjax.kinematics.model import locals_of
    from nssjax.refine import fit_poses, make_frames

    sampling = getattr(cfg, "sampling", cfg)
    rng = np.random.default_rng(0)
    out = {}
    for T in sizes:
        pick = [i % len(root) for i in range(T)]
        r0 = root[pick] + rng.normal(scale=10.0, size=(T, 3))
        L0 = locals_of(G[pick], model.parents)
        prep = make_frames(r0, L0, [points] * T, sampling, "fit")
        fit_poses(model, r0, L0, [points] * T, cfg, prepared=prep)  # compiles
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            _, _, steps, _ = fit_poses(model, r0, L0, [points] * T, cfg, prepared=prep)
            ts.append(time.perf_counter() - t)
        out[T] = {"call_s": statistics.median(ts), "per_start_s": statistics.median(ts) / T,
                  "steps": [int(x) for x in steps]}  # fmt: skip
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("volumes")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args(argv)

    import jax

    import nssjax
    from nssjax.io.volumes import load_capture, load_sequence, sequence_fps
    from nssjax.sequence import fit as F
    from nssjax.sequence.run import sequence_pass
    from nssjax.sequence.settings import SequenceConfig
    from nssjax.sequence.steps import voxel_points as _points

    vols = load_sequence(args.volumes)
    record = load_capture(args.volumes)
    fps = sequence_fps(args.volumes) or 20.0
    t = time.perf_counter()
    results = [nssjax.run(v, cameras=record.rig if record else None) for v in vols]
    nss_s = time.perf_counter() - t

    fits: list[float] = []
    once = F._Filler._once

    def timed(self, *a, **k):
        t = time.perf_counter()
        f = once(self, *a, **k)
        fits.append(time.perf_counter() - t)
        return f

    F._Filler._once = timed
    passes = []
    for _ in range(args.repeats):
        fits.clear()
        t = time.perf_counter()
        m = sequence_pass(vols, results, fps=fps)
        wall = time.perf_counter() - t
        fitted = [t for t, f in enumerate(m.fill) if f is not None and f.name == "FITTED"]
        n = len(fitted)
        fill_s = float(m.timings.get("fit_filled", 0.0))
        passes.append({"pass_s": wall, "fit_filled_s": fill_s, "fitted": n, "fits": len(fits),
                       "fit_median_s": statistics.median(fits) if fits else 0.0,
                       "per_filled_frame_s": fill_s / max(n, 1), "fitted_frames": fitted})  # fmt: skip
        print(f"pass: {wall:.2f} s, fit_filled {fill_s:.2f} s for {n} frames ({fill_s / max(n, 1):.2f} s each), "
              f"{len(fits)} fits of median {passes[-1]['fit_median_s']:.3f} s", flush=True)  # fmt: skip
    F._Filler._once = once
    k = passes[-1]["fitted_frames"][len(passes[-1]["fitted_frames"]) // 2] if passes[-1]["fitted_frames"] else 0
    jac = _jacobian_ms(m.model, _points(results[k]), np.asarray(m.root_positions[k]),
                       np.asarray(m.global_rotations[k]), SequenceConfig().fill_fit_config())  # fmt: skip
    print("jacobian ms:", {k: round(v, 3) for k, v in jac.items()})
    near = [j for j in (k - 1, k, k + 1) if 0 <= j < m.n_frames]
    batched = _batched_starts_s(m.model, _points(results[k]), np.asarray(m.root_positions)[near],
                                np.asarray(m.global_rotations)[near], SequenceConfig().fill_fit_config())  # fmt: skip
    print("batched starts:", {T: (round(v["call_s"], 3), v["steps"]) for T, v in batched.items()})
    out = {
        "command": " ".join(["python", "experiments/bench_fill.py", *sys.argv[1:]]),
        "nssjax": nssjax.__file__, "machine": platform.machine(), "jax": jax.__version__,
        "frames": len(vols), "nss_s": nss_s, "passes": passes, "jacobian_ms": jac, "batched_starts": batched,
        "warm_per_filled_frame_s": (
            statistics.median(p["per_filled_frame_s"] for p in passes[1:]) if len(passes) > 1 else None
        ),
    }  # fmt: skip
    if args.json:
        from nssjax.io.atomic import atomic_open

        with atomic_open(args.json) as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
