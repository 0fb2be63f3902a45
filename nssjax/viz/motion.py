"""Fig. 6 of the paper (Chu, Jenkins & Mataric): a motion as one row per frame, columns volume /
intrinsic volume / posture (matplotlib, off-screen; conventions in ``viz.plotting``)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidInputError
from .plotting import (
    FRONT,
    Intrinsic,
    axes3d,
    curve_edge_colours,
    draw_bodies,
    draw_segments,
    finish,
    half_extent,
    marker_size,
    need,
    new_figure,
    point_colours_by_body,
    scatter,
    set_limits,
    subsample,
    voxel_size_of,
)

__all__ = ["figure_motion"]


def figure_motion(
    frames: Sequence[tuple],
    path: str | os.PathLike | None = None,
    *,
    titles: Sequence[str] | None = None,
    views: Sequence[tuple[float, float]] | None = None,
    max_points: int | None = 5000,
    align: bool = True,
):
    """Fig. 6: one row per ``(result, posture)`` pair (posture may be None: the topology was not
    found), columns: the volume, its intrinsic volume and the derived posture (cylinders and
    head sphere; the skeleton curve when there is no posture). ``titles`` name the rows
    (the paper's: waving, walking, jumping jacks); ``views`` gives each row its (elevation,
    azimuth) in degrees (default: all from the front, ``FRONT``)."""
    frames = list(frames)
    if not frames:
        raise InvalidInputError("figure_motion needs at least one (result, posture) pair")
    if titles is not None and len(titles) != len(frames):
        raise InvalidInputError(f"figure_motion: {len(titles)} titles for {len(frames)} frames")
    if views is not None and len(views) != len(frames):
        raise InvalidInputError(f"figure_motion: {len(views)} views for {len(frames)} frames")
    pairs = []
    for k, fr in enumerate(frames):
        if not (isinstance(fr, tuple | list) and len(fr) == 2):
            raise InvalidInputError(f"figure_motion: frame {k} must be a (result, posture or None) pair")
        need(fr[0], f"figure_motion (frame {k})", "embedding")
        pairs.append(fr)
    rows = len(pairs)
    fig = new_figure(9.6, 3.5 * rows)
    for i, (res, post) in enumerate(pairs):
        name = titles[i] if titles is not None else f"frame {i}"
        X = np.asarray(res.embedding.points, dtype=np.float64)
        Y = Intrinsic(res, align)(res.embedding.coords)
        vox = voxel_size_of(res)
        half = half_extent(X, Y, pad=vox)
        s = marker_size(fig, 3, half, vox)
        keep = subsample(len(X), max_points)
        colours = point_colours_by_body(post) if post is not None else np.array([(0.12, 0.47, 0.71, 1.0)] * len(X))
        view = tuple(views[i]) if views is not None else FRONT
        ax = axes3d(fig, rows, 3, 3 * i + 1, view=view, title=f"{name}: volume")
        scatter(ax, X[keep], colours[keep], s, alpha=0.6, gid="volume")
        set_limits(ax, X, half)
        ax = axes3d(fig, rows, 3, 3 * i + 2, view=view, title=f"{name}: intrinsic volume")
        scatter(ax, Y[keep], colours[keep], s, alpha=0.6, gid="intrinsic")
        set_limits(ax, Y, half, centre=np.zeros(3))
        if post is not None:
            ax = axes3d(fig, rows, 3, 3 * i + 3, view=view, title=f"{name}: posture")
            draw_bodies(ax, post.segments, post.radii, post.bodies, head_centre=post.head_centre, alpha=0.55)
        else:
            ax = axes3d(fig, rows, 3, 3 * i + 3, view=view, title=f"{name}: skeleton curve (no posture)")
            if res.skeleton is not None:
                E = np.asarray(res.skeleton.euclidean, dtype=np.float64)
                edges = res.skeleton.edges()
                draw_segments(ax, E[edges].reshape(-1, 2, 3), curve_edge_colours(res.skeleton, None), lw=2.2,
                          gid="curve_edges")  # fmt: skip
        set_limits(ax, X, half)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.01, top=1.0 - 0.16 / rows, wspace=0.0, hspace=0.08)
    return finish(fig, path)
