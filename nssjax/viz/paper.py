"""The paper's figures (Chu, Jenkins & Mataric, Figs. 2-6) for one frame or a few (matplotlib, off-screen).

- Fig. 2 :func:`figure_intrinsic`: the volume beside its Isomap intrinsic ("da Vinci") volume.
- Fig. 3 :func:`figure_shells`: intrinsic points by shell, the same shells in the volume, the
  principal-curve tree in intrinsic space and the skeleton curve back in the volume.
- Fig. 4 :func:`figure_limb_split`: limb (arm) points split into upper and lower parts.
- Fig. 5 :func:`figure_cylinders`: a cylinder per body part and the head sphere over the voxels.

Fig. 6 (a motion) is ``viz.motion``; the helpers all figures share are ``viz.plotting``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from .plotting import (
    FRONT,
    SIDE,
    Intrinsic,
    axes3d,
    body_colour,
    curve_edge_colours,
    draw_bodies,
    draw_segments,
    finish,
    half_extent,
    marker_size,
    need,
    need_posture,
    new_figure,
    point_colours,
    scatter,
    set_limits,
    shell_colours,
    subsample,
    voxel_size_of,
)

__all__ = ["figure_intrinsic", "figure_shells", "figure_limb_split", "figure_cylinders", "write_frame_figures"]


def figure_intrinsic(
    result,
    path: str | os.PathLike | None = None,
    *,
    posture=None,
    labels: np.ndarray | None = None,
    max_points: int | None = 8000,
    align: bool = True,
):
    """Fig. 2: the volume (left) and its intrinsic "da Vinci" volume (right), points coloured
    alike: by the posture's body parts, by ground-truth ``labels`` (a grid of the volume's shape)
    or, by default, by distance from the intrinsic mean (a geodesic distance from the body's centre)."""
    need(result, "figure_intrinsic", "embedding")
    emb = result.embedding
    to_intrinsic = Intrinsic(result, align)
    X = np.asarray(emb.points, dtype=np.float64)
    Y = to_intrinsic(emb.coords)
    colours, legend = point_colours(result, posture, labels)
    keep = subsample(len(X), max_points)
    fig = new_figure(9.0, 5.0)
    half = half_extent(X, Y, pad=voxel_size_of(result))
    s = marker_size(fig, 2, half, voxel_size_of(result))
    ax = axes3d(fig, 1, 2, 1, title=f"volume ({len(X)} voxels)")
    scatter(ax, X[keep], colours[keep], s, gid="volume")
    set_limits(ax, X, half)
    ax = axes3d(fig, 1, 2, 2, title="intrinsic space (Isomap)")
    scatter(ax, Y[keep], colours[keep], s, gid="intrinsic")
    set_limits(ax, Y, half, centre=np.zeros(3))
    fig.suptitle(f"Volume and intrinsic volume - {legend}", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.9, wspace=0.0)
    return finish(fig, path)


def figure_shells(
    result,
    path: str | os.PathLike | None = None,
    *,
    posture=None,
    max_points: int | None = 8000,
    align: bool = True,
):
    """Fig. 3: (a) intrinsic points coloured by spherical shell, (b) the same shells in the volume
    (nonlinear there), (c) the tree of principal curves (one point per cluster of a shell,
    linked across shells) in intrinsic space, (d) the refined skeleton curve projected back into
    the volume (trunk black, limbs coloured; branching nodes as squares, tips as triangles).

    ``ax.collections`` of panel (c) holds one ``Line3DCollection`` with one segment per tree edge
    (gid ``"tree_edges"``), panel (d) one with one segment per curve edge (``"curve_edges"``).
    """
    need(result, "figure_shells", "embedding", "shell_tree", "skeleton")
    emb, tree, curve = result.embedding, result.shell_tree, result.skeleton
    to_intrinsic = Intrinsic(result, align)
    X = np.asarray(emb.points, dtype=np.float64)
    Y = to_intrinsic(emb.coords)
    shells = tree.shells
    pc = shell_colours(shells.index, shells.n_shells)
    keep = subsample(len(X), max_points)
    fig = new_figure(9.0, 9.4)
    vox = voxel_size_of(result)
    half = half_extent(X, Y, pad=vox)
    s = marker_size(fig, 2, half, vox)
    grey = (0.55, 0.55, 0.55, 1.0)

    ax = axes3d(fig, 2, 2, 1, title=f"(a) {shells.n_shells} spherical shells in intrinsic space")
    scatter(ax, Y[keep], pc[keep], s, gid="shells_intrinsic")
    set_limits(ax, Y, half, centre=np.zeros(3))

    ax = axes3d(fig, 2, 2, 2, title="(b) the same shells in the volume")
    scatter(ax, X[keep], pc[keep], s, gid="shells_volume")
    set_limits(ax, X, half)

    ax = axes3d(fig, 2, 2, 3, title=f"(c) principal-curve tree in intrinsic space ({tree.n_nodes} nodes)")
    scatter(ax, Y[keep], grey, 0.6 * s, alpha=0.12)
    N = to_intrinsic(tree.intrinsic)
    child = np.flatnonzero(tree.parent >= 0)
    draw_segments(
        ax, np.stack([N[tree.parent[child]], N[child]], axis=1).reshape(-1, 2, 3), "k", lw=1.6, gid="tree_edges"
    )
    scatter(ax, N, shell_colours(tree.shell, shells.n_shells), 14.0, alpha=1.0, gid="tree_nodes")
    set_limits(ax, Y, half, centre=np.zeros(3))

    ax = axes3d(fig, 2, 2, 4, title=f"(d) skeleton curve in the volume ({curve.n_limbs} limbs)")
    scatter(ax, X[keep], grey, 0.6 * s, alpha=0.12)
    E = np.asarray(curve.euclidean, dtype=np.float64)
    edges = curve.edges()
    draw_segments(ax, E[edges].reshape(-1, 2, 3), curve_edge_colours(curve, posture), lw=2.4, gid="curve_edges")
    if curve.branching:
        B = E[list(curve.branching)]
        scatter(ax, B, "k", 40.0, alpha=1.0, marker="s", gid="branching")
    tips = np.flatnonzero(np.asarray(curve.tips, dtype=bool))
    leaves = [lc.nodes[-1] for lc in curve.limbs]
    ends = np.unique(np.concatenate([tips, np.asarray(leaves, dtype=np.int64)])).astype(np.int64)
    if len(ends):
        scatter(ax, E[ends], "k", 30.0, alpha=1.0, marker="^", gid="tips")
    set_limits(ax, X, half)
    fig.suptitle("Nonlinear spherical shells, principal curves and the skeleton curve", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.01, top=0.93, wspace=0.0, hspace=0.06)
    return finish(fig, path)


def _limb_segments(posture, label: str) -> list[tuple[str, np.ndarray]]:
    if label == "head":
        return [("head", np.asarray(posture.segments[posture.body("head")]))]
    return [(f"{label}_{p}", np.asarray(posture.segments[posture.body(f"{label}_{p}")])) for p in ("upper", "lower")]


def figure_limb_split(
    result,
    posture,
    path: str | os.PathLike | None = None,
    *,
    limbs: Sequence[str] = ("arm1", "arm2"),
    max_points: int | None = 8000,
):
    """Fig. 4: the points of each limb split at its bend into an upper (dark) and a lower (light)
    part, with the two fitted segments and the root, bend and tip joints. The first panel shows
    the whole body, then one close-up per limb (``limbs``, default the two arms).

    Each panel's scatter of a part has the body's name as gid and exactly the points with that
    body in ``posture.point_body``.
    """
    need(result, "figure_limb_split", "embedding", "skeleton")
    need_posture(posture, "figure_limb_split")
    known = [lp.label for lp in posture.limbs]
    for label in limbs:
        if label not in known:
            raise InvalidInputError(f"limb {label!r} is not one of the posture's limbs {known}")
    X = np.asarray(result.embedding.points, dtype=np.float64)
    pb = np.asarray(posture.point_body)
    if len(pb) != len(X):
        raise InvalidInputError(
            f"posture.point_body has {len(pb)} points but the result's embedding {len(X)}: they are not of one frame"
        )
    parts = [name for label in limbs for name, _ in _limb_segments(posture, label)]
    ids = [posture.body(n) for n in parts]
    rest = np.flatnonzero(~np.isin(pb, ids))
    rest = rest[subsample(len(rest), max_points)]
    vox = voxel_size_of(result)
    cols = 1 + len(limbs)
    fig = new_figure(3.4 * cols, 4.6)
    half = half_extent(X, pad=vox)
    s = marker_size(fig, cols, half, vox)

    def draw(ax, labels, size, centre, h):
        ax.computed_zorder = False  # the segments and joints stay on top of the points
        ctx = X[rest]
        ctx = ctx[np.all(np.abs(ctx - centre) <= h, axis=1)]  # mplot3d does not clip to the limits
        scatter(ax, ctx, (0.6, 0.6, 0.6, 1.0), 0.7 * size, alpha=0.15, zorder=1)
        for label in labels:
            lp = posture.limb(label)
            for name, seg in _limb_segments(posture, label):
                sel = pb == posture.body(name)
                scatter(ax, X[sel], body_colour(name), size, alpha=0.55, gid=name, zorder=2)
                if np.all(np.isfinite(seg)):
                    draw_segments(ax, seg[None], "k", lw=2.2, zorder=5)
            J = np.stack([lp.root, lp.bend, lp.tip]) if label != "head" else np.stack([lp.root, lp.tip])
            J = J[np.all(np.isfinite(J), axis=1)]
            scatter(ax, J, "k", 28.0, alpha=1.0, marker="o", zorder=6)

    ax = axes3d(fig, 1, cols, 1, title="body: upper parts dark, lower light")
    centre = 0.5 * (X.min(0) + X.max(0))
    draw(ax, limbs, s, centre, half)
    set_limits(ax, X, half, centre)
    for k, label in enumerate(limbs):
        lp = posture.limb(label)
        sel = np.isin(pb, [posture.body(n) for n, _ in _limb_segments(posture, label)])
        P = X[sel] if np.any(sel) else np.stack([lp.root, lp.tip])
        h = half_extent(P, pad=2.0 * vox)
        how = f"bend {lp.bend_angle_deg:.0f} deg: split" if lp.bent else f"bend {lp.bend_angle_deg:.0f} deg: not split"
        n_up = int(np.sum(pb == posture.body(f"{label}_upper"))) if label != "head" else int(np.sum(sel))
        n_lo = int(np.sum(pb == posture.body(f"{label}_lower"))) if label != "head" else 0
        ax = axes3d(fig, 1, cols, 2 + k, title=f"{label}: {n_up} upper + {n_lo} lower points\n{how}")
        centre = 0.5 * (P.min(0) + P.max(0))
        draw(ax, [label], marker_size(fig, cols, h, vox), centre, h)
        set_limits(ax, P, h, centre)
    fig.suptitle("Limb points split into upper and lower parts at the bend", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.86, wspace=0.02)
    return finish(fig, path)


def figure_cylinders(
    posture,
    path: str | os.PathLike | None = None,
    *,
    volume=None,
    points: np.ndarray | None = None,
    views: Sequence[tuple[float, float]] = (FRONT, SIDE),
    max_points: int | None = 6000,
    alpha: float = 0.4,
):
    """Fig. 5: a cylinder per body part (torso and two per limb) and a sphere for the head, over
    the voxels of ``volume`` (or ``points``, mm) when given; one panel per view (elevation,
    azimuth in degrees). Each panel holds one surface per body with a finite axis and radius."""
    need_posture(posture, "figure_cylinders")
    P = None
    vox = 0.0
    if volume is not None:
        P = np.asarray(volume.points(), dtype=np.float64)
        vox = volume.voxel_mm
    elif points is not None:
        P = np.asarray(points, dtype=np.float64)
    segs = np.asarray(posture.segments, dtype=np.float64)
    ends = segs.reshape(-1, 3)
    ends = ends[np.all(np.isfinite(ends), axis=1)]
    allp = np.concatenate([ends] + ([P] if P is not None else []))
    if not len(allp):
        raise InvalidInputError("figure_cylinders: the posture has no finite body axis and there are no voxels")
    rmax = float(np.nanmax(posture.radii)) if np.any(np.isfinite(posture.radii)) else 0.0
    half = half_extent(allp, pad=max(vox, 0.25 * rmax))
    cols = len(views)
    fig = new_figure(4.6 * cols, 5.2)
    for k, view in enumerate(views):
        name = {FRONT: "front", SIDE: "side"}.get(tuple(view), "view")
        title = f"{name}: elevation {view[0]:.0f}, azimuth {view[1]:.0f} deg"
        ax = axes3d(fig, 1, cols, k + 1, view=view, title=title)
        if P is not None and len(P):
            keep = subsample(len(P), max_points)
            s = marker_size(fig, cols, half, vox or 20.0)
            scatter(ax, P[keep], (0.3, 0.3, 0.3, 1.0), s, alpha=0.16, gid="voxels")
        draw_bodies(ax, segs, posture.radii, posture.bodies, head_centre=posture.head_centre, alpha=alpha)
        set_limits(ax, allp, half)
    missing = [b for b, r in zip(posture.bodies, posture.radii, strict=True) if not np.isfinite(r)]
    note = f" (no radius: {', '.join(missing)})" if missing else ""
    fig.suptitle(f"A cylinder per body part and the head sphere{note}", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.01, top=0.9, wspace=0.0)
    return finish(fig, path)


def write_frame_figures(
    result,
    posture,
    folder: str | os.PathLike,
    prefix: str = "frame",
    *,
    labels: np.ndarray | None = None,
) -> tuple[Path, ...]:
    """Write Figs. 2-5 of one frame into ``folder`` (created if needed) as
    ``<prefix>_fig2_intrinsic.png``, ``_fig3_shells.png``, ``_fig4_limb_split.png``,
    ``_fig5_cylinders.png``; Figs. 4 and 5 only with a posture, Fig. 3 only with a skeleton
    curve. Returns the paths written."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(f"cannot create the figures folder {folder}: {exc}") from exc
    if not folder.is_dir():
        raise InvalidInputError(f"the figures folder {folder} is not a folder")
    need(result, "write_frame_figures", "embedding")
    out = [figure_intrinsic(result, folder / f"{prefix}_fig2_intrinsic.png", posture=posture, labels=labels)]
    if result.shell_tree is not None and result.skeleton is not None:
        out.append(figure_shells(result, folder / f"{prefix}_fig3_shells.png", posture=posture))
    if posture is not None:
        out.append(figure_limb_split(result, posture, folder / f"{prefix}_fig4_limb_split.png"))
        out.append(figure_cylinders(posture, folder / f"{prefix}_fig5_cylinders.png", volume=result.volume))
    return tuple(out)
