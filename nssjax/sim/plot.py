"""Picture of a simulated run: per joint, its three hinge angles over time, simulated (solid)
against target (dashed), with the joint's RMS error; and the vertical position of the segment
origins (simulated vs target) for the floating body."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path

__all__ = ["plot_tracking"]


def plot_tracking(result, path: str | os.PathLike, *, max_joints: int = 12) -> Path:
    """Write a PNG of ``result`` (a :class:`~nssjax.sim.drive.SimResult`) to ``path``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    joints = result.joint_names[:max_joints]
    panels = len(joints) + (1 if result.humanoid.floating else 0)
    cols = 3
    rows = max(1, -(-panels // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.4 * rows), squeeze=False, sharex=True)
    t = result.times
    rms = result.rms_deg
    colours = ("tab:red", "tab:green", "tab:blue")
    for k, name in enumerate(joints):
        ax = axes[k // cols][k % cols]
        for h in (n for n in result.hinge_names if n.rsplit("_", 1)[0] == name):
            i, c = result.hinge_names.index(h), "xyz".index(h[-1])  # colour by axis: x red, y green, z blue
            ax.plot(t, np.degrees(result.target_angles[:, i]), "--", color=colours[c], lw=1.0)
            ax.plot(t, np.degrees(result.angles[:, i]), "-", color=colours[c], lw=1.0, label=h.rsplit("_", 1)[1])
        ax.set_title(f"{name}: RMS {rms[name]:.1f}°", fontsize=9)
        ax.set_ylabel("deg", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="upper right", ncol=3)
    if result.humanoid.floating:
        k = len(joints)
        ax = axes[k // cols][k % cols]
        for s, name in enumerate(result.segment_names):
            if name in ("pelvis", "head"):
                ax.plot(t, result.target_positions[:, s, 2], "--", lw=1.0)
                ax.plot(t, result.positions[:, s, 2], "-", lw=1.0, label=name)
        ax.set_title(f"height (m); upright: {'yes' if result.upright else 'no'}", fontsize=9)
        ax.legend(fontsize=6)
        ax.tick_params(labelsize=7)
    for k in range(panels, rows * cols):
        axes[k // cols][k % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=8)
    verdict = "stable" if result.stable else f"UNSTABLE at {result.unstable_at:.2f} s"
    fig.suptitle(
        f"{'floating full body' if result.humanoid.floating else 'fixed-base upper body'}: simulated (solid) vs "
        f"target (dashed), {verdict}",
        fontsize=10,
    )
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return Path(path)
