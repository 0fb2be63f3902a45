"""Pictures of voxel volumes (matplotlib, off-screen): voxel centres coloured by part label,
ground-truth or recovered joints on top."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path
from ..types import Volume

__all__ = ["plot_volumes"]


def _figure(n: int):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(3.2 * cols, 3.6 * rows), dpi=100)
    return plt, fig, rows, cols


def plot_volumes(
    path: str | os.PathLike,
    volumes: Sequence[Volume],
    *,
    labels: Sequence[np.ndarray] | None = None,
    joints: Sequence[np.ndarray] | None = None,
    titles: Sequence[str] | None = None,
    max_points: int = 6000,
    suptitle: str | None = None,
) -> Path:
    """Write a PNG with one 3-D panel per volume (equal aspect, Z up)."""
    plt, fig, rows, cols = _figure(len(volumes))
    cmap = plt.get_cmap("tab20")
    rng = np.random.default_rng(0)
    for k, vol in enumerate(volumes):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        pts = vol.points()
        idx = vol.indices()
        keep = rng.permutation(len(pts))[:max_points] if len(pts) > max_points else np.arange(len(pts))
        if labels is not None:
            lab = labels[k][idx[keep, 0], idx[keep, 1], idx[keep, 2]]
            colours = cmap(np.mod(lab, 20))
        else:
            colours = "tab:blue"
        ax.scatter(pts[keep, 0], pts[keep, 1], pts[keep, 2], c=colours, s=2, depthshade=False, alpha=0.6)
        if joints is not None:
            J = np.asarray(joints[k])
            ax.scatter(J[:, 0], J[:, 1], J[:, 2], c="k", s=10)
        if len(pts):
            centre = 0.5 * (pts.min(0) + pts.max(0))
            half = 0.5 * np.ptp(pts, axis=0).max() + vol.voxel_size.max()
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=12, azim=-70)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
        if titles is not None:
            ax.set_title(titles[k], fontsize=9)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)
