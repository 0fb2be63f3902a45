"""Carving throughput: the JAX look-up-table carver against the NumPy + cv2.projectPoints
reference, on the virtual three-sided rig (4 and 8 cameras, 320x240, lens distortion) with
the paper's 4 x 4 x 2.5 m volume at 50 and 25 mm. Throughput = voxels x cameras / second of
carving one frame (median of several runs); LUT build and JAX compile times reported apart.

    python experiments/bench_carving.py   # writes experiments/results/carving_cpu.{json,md}
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import jax
import numpy as np

from nssjax.capture import Carver, VoxelGrid, carve_reference
from nssjax.synth import body_capsules, rest_joints
from nssjax.synth.cameras import render_silhouettes, three_sided_rig

BOUNDS = ((-2000.0, -2000.0, 0.0), (2000.0, 2000.0, 2500.0))
OUT = Path(__file__).resolve().parent / "results"


def _median_time(fn, runs):
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main() -> None:
    body = body_capsules(rest_joints())
    rows = []
    for n_cams in (4, 8):
        rig = three_sided_rig(n_cams, bounds=BOUNDS, dist=(-0.08, 0.01, 0.0005, -0.0005, 0.0))
        sils = render_silhouettes(rig, body)
        for voxel in (50.0, 25.0):
            grid = VoxelGrid.from_bounds(*BOUNDS, voxel)
            t = time.perf_counter()
            carver = Carver(rig, grid, batch=1)
            t_lut = time.perf_counter() - t
            t = time.perf_counter()
            carver.carve_occupancy(sils)
            t_first = time.perf_counter() - t
            t_jax = _median_time(lambda c=carver, s=sils: c.carve_occupancy(s), 7)
            t_ref = _median_time(lambda r=rig, g=grid, s=sils: carve_reference(r, g, s), 3)
            batch = Carver(rig, grid, batch=16, lut=carver.lut)
            stacked = [np.repeat(s[None], 16, axis=0) for s in sils]
            batch.carve_occupancy(stacked)
            t_b = _median_time(lambda b=batch, s=stacked: b.carve_occupancy(s), 3) / 16
            assert np.array_equal(carver.carve(sils).occupancy, carve_reference(rig, grid, sils))
            vc = grid.n_voxels * n_cams
            rows.append(dict(
                cameras=n_cams, voxel_mm=voxel, grid=list(grid.shape), voxels=grid.n_voxels,
                lut_build_s=t_lut, jax_first_call_s=t_first, jax_s=t_jax, jax_batch16_per_frame_s=t_b,
                reference_s=t_ref, jax_gvc_per_s=vc / t_jax / 1e9, jax_batch_gvc_per_s=vc / t_b / 1e9,
                reference_gvc_per_s=vc / t_ref / 1e9, speedup=t_ref / t_jax,
            ))
            print(rows[-1], flush=True)
    meta = dict(jax=jax.__version__, devices=[str(d) for d in jax.devices()],
                machine=platform.machine(), processor=platform.processor(),
                load_average=list(os.getloadavg()))
    OUT.mkdir(exist_ok=True)
    (OUT / "carving_cpu.json").write_text(json.dumps(dict(meta=meta, rows=rows), indent=2))
    lines = [
        "# Carving throughput (CPU)", "",
        f"jax {meta['jax']} on {meta['devices']}; one frame, medians of 7 (JAX) / 3 (reference) runs; "
        "G vc/s = 10^9 voxels x cameras per second. Compile = first call minus a later one. "
        f"Load average at the end {meta['load_average'][0]:.1f} on {os.cpu_count()} CPUs "
        "(other jobs shared the machine).", "",
        "| cameras | voxel | grid | LUT build | compile | JAX frame | JAX batch-16 / frame "
        "| reference frame | JAX G vc/s | JAX batch G vc/s | reference G vc/s | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['cameras']} | {r['voxel_mm']:g} mm | {'x'.join(map(str, r['grid']))} "
            f"| {r['lut_build_s']:.2f} s | {r['jax_first_call_s'] - r['jax_s']:.2f} s "
            f"| {1e3 * r['jax_s']:.1f} ms | {1e3 * r['jax_batch16_per_frame_s']:.1f} ms | "
            f"{1e3 * r['reference_s']:.0f} ms | {r['jax_gvc_per_s']:.3f} | {r['jax_batch_gvc_per_s']:.3f} | "
            f"{r['reference_gvc_per_s']:.4f} | {r['speedup']:.0f}x |"
        )
    (OUT / "carving_cpu.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
