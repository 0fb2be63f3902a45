"""The paper's figures (Chu, Jenkins & Mataric, Figs. 2-6) for one frame or a few (matplotlib, off-screen).

- Fig. 2 :func:`figure_intrinsic`: the volume beside its Isomap intrinsic ("da Vinci") volume.
- Fig. 3 :func:`figure_shells`: intrinsic points by shell, the same shells in the volume, the
  principal-curve tree in intrinsic space and the skeleton curve back in the volume.
- Fig. 4 :func:`figure_limb_split`: limb (arm) points split into upper and lower parts.
- Fig. 5 :func:`figure_cylinders`: a cylinder per body part and the head sphere over the voxels.
- Fig. 6 :func:`figure_motion`: one row per frame, columns volume / intrinsic volume / posture.

Every function takes the data (a :class:`~nssjax.Result`, a
:class:`~nssjax.kinematics.posture.Posture`) and either returns the
:class:`matplotlib.figure.Figure` (``path=None``; nothing global is touched, no pyplot) or
writes it atomically to ``path`` (format from the suffix, PNG by default) and returns the path.

Conventions: the world is Z up and the body faces -Y; every 3-D panel has equal axis scales and
all panels of one figure share one scale (so an intrinsic volume that is larger than its
volume looks larger). Intrinsic coordinates are mean-centred and, for display only, turned by
the orthogonal Procrustes rotation (reflections allowed: MDS axes have arbitrary signs) that
best matches them to the volume, so the "da Vinci" body stands the way the volume does.
Artists carry a ``gid`` naming what they show (``"tree_edges"``, ``"curve_edges"``, a body
name such as ``"arm1_upper"``, ``"cylinder:<body>"``, ``"sphere:head"``) for tests and callers.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError, NssjaxError
from ..io.atomic import atomic_path

__all__ = [
    "FRONT",
    "SIDE",
    "figure_intrinsic",
    "figure_shells",
    "figure_limb_split",
    "figure_cylinders",
    "figure_motion",
    "write_frame_figures",
    "body_colour",
    "draw_bodies",
]

FRONT = (12.0, -62.0)  # elevation, azimuth (degrees): in front of the body (-Y), a little to one side
SIDE = (12.0, 5.0)  # from +X: the body in profile
_SHADE = 0.62  # every other shell is drawn this much darker


# ----------------------------------------------------------------------------- plumbing


def _figure(width_in: float, height_in: float, dpi: int = 100):
    """A free-standing Agg figure (no pyplot: nothing to close, nothing global)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    fig = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _finish(fig, path: str | os.PathLike | None):
    """Return the figure (``path=None``) or write it atomically and free it."""
    if path is None:
        return fig
    target = Path(path)
    fmt = target.suffix[1:].lower() or "png"
    try:
        with atomic_path(target, suffix=f".{fmt}") as tmp:
            fig.savefig(tmp, format=fmt)
    except OSError as exc:
        raise NssjaxError(f"could not write figure {target}: {exc}") from exc
    except ValueError as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"could not write figure {target}: {exc} (use a .png, .pdf or .svg name)") from exc
    finally:
        fig.clear()
    return target


def _need(result, what: str, *fields: str):
    for f in fields:
        if getattr(result, f, None) is None:
            status = getattr(getattr(result, "status", None), "name", "?")
            raise InvalidInputError(
                f"{what} needs a result with {f.replace('_', ' ')} (this one has status {status}: "
                f"{getattr(result, 'error', None) or 'nothing there'})"
            )


def _need_posture(posture, what: str):
    if posture is None or not hasattr(posture, "segments") or not hasattr(posture, "point_body"):
        raise InvalidInputError(
            f"{what} needs a Posture (nssjax.kinematics.posture.posture(result)), got {type(posture).__name__}"
        )


def _subsample(n: int, max_points: int | None, seed: int = 0) -> np.ndarray:
    if max_points is None or n <= max_points:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).permutation(n)[:max_points])


def _axes3d(fig, rows: int, cols: int, k: int, view=FRONT, title: str | None = None, zoom: float = 1.25):
    ax = fig.add_subplot(rows, cols, k, projection="3d")
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_box_aspect((1, 1, 1), zoom=zoom)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.pane.set_alpha(0.35)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def _half_extent(*point_sets: np.ndarray, pad: float = 0.0) -> float:
    h = [0.5 * float(np.ptp(P, axis=0).max()) for P in point_sets if len(P)]
    return (max(h) if h else 1.0) + pad


def _limits(ax, points: np.ndarray, half: float, centre: np.ndarray | None = None) -> None:
    """Equal limits: a cube of side ``2 half`` around ``centre`` (default: the bounding-box centre)."""
    if centre is None:
        centre = 0.5 * (points.min(0) + points.max(0)) if len(points) else np.zeros(3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def _marker_size(fig, cols: int, half: float, voxel_mm: float, scale: float = 0.8) -> float:
    """Scatter area (pt^2) that draws a voxel about its own size in a panel of a ``cols``-wide grid."""
    panel_pt = 72.0 * fig.get_figwidth() / cols
    d = scale * voxel_mm * 0.72 * panel_pt / (2.0 * half)
    return float(np.clip(d * d, 0.5, 60.0))


def _scatter(ax, P: np.ndarray, colour, s: float, alpha: float = 0.7, gid: str | None = None, **kw):
    if isinstance(colour, tuple):
        colour = [colour]
    art = ax.scatter(P[:, 0], P[:, 1], P[:, 2], c=colour, s=s, alpha=alpha, depthshade=False, linewidths=0, **kw)
    if gid is not None:
        art.set_gid(gid)
    return art


def _segments(ax, segs: np.ndarray, colours, lw: float = 2.0, gid: str | None = None, alpha: float = 1.0, **kw):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    segs = np.asarray(segs, dtype=np.float64)
    if not len(segs):  # a curve of one node: nothing to draw (mplot3d cannot scale to an empty collection)
        return None
    coll = Line3DCollection(segs, colors=colours, linewidths=lw, alpha=alpha, **kw)
    if gid is not None:
        coll.set_gid(gid)
    ax.add_collection3d(coll)
    return coll


def _voxel_size(result) -> float:
    return float(np.max(result.volume.voxel_size))


def _procrustes(coords: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and orthogonal matrix R with ``(coords - mean) @ R`` closest to the centred points."""
    Y = np.asarray(coords, dtype=np.float64)
    if Y.shape[1] < 3:
        Y = np.concatenate([Y, np.zeros((len(Y), 3 - Y.shape[1]))], axis=1)
    Y = Y[:, :3]
    mean = Y.mean(axis=0)
    X = np.asarray(points, dtype=np.float64)
    U, _, Vt = np.linalg.svd((Y - mean).T @ (X - X.mean(axis=0)))
    return mean, U @ Vt


class _Intrinsic:
    """Intrinsic coordinates of a result, centred and turned onto its volume for display."""

    def __init__(self, result, align: bool = True):
        emb = result.embedding
        self.mean, R = _procrustes(emb.coords, emb.points)
        self.R = R if align else np.eye(3)

    def __call__(self, coords: np.ndarray) -> np.ndarray:
        Y = np.asarray(coords, dtype=np.float64)
        if Y.shape[1] < 3:
            Y = np.concatenate([Y, np.zeros((len(Y), 3 - Y.shape[1]))], axis=1)
        return (Y[:, :3] - self.mean) @ self.R


# ----------------------------------------------------------------------------- colours

_BODY_TAB20 = {
    "torso": 14, "head": 8,
    "arm1_upper": 0, "arm1_lower": 1, "arm2_upper": 2, "arm2_lower": 3,
    "leg1_upper": 4, "leg1_lower": 5, "leg2_upper": 6, "leg2_lower": 7,
}  # fmt: skip
_LIMB_TAB20 = {"head": 8, "arm1": 0, "arm2": 2, "leg1": 4, "leg2": 6}


def _tab20():
    import matplotlib

    return matplotlib.colormaps["tab20"]


def body_colour(name: str) -> tuple[float, float, float, float]:
    """The colour of a body (``"arm1_upper"``) or limb (``"arm1"``) in every figure; upper parts
    are the dark shade of their limb's hue, lower parts the light one."""
    k = _BODY_TAB20.get(name, _LIMB_TAB20.get(name))
    if k is None:
        k = 16 + (sum(map(ord, name)) % 4)
    return tuple(_tab20()(k))


def _point_colours_by_body(posture, names: Sequence[str] | None = None) -> np.ndarray:
    pb = np.asarray(posture.point_body)
    table = np.array([body_colour(b) for b in posture.bodies] + [(0.75, 0.75, 0.75, 1.0)])
    out = table[np.where(pb >= 0, pb, len(posture.bodies))]
    if names is not None:
        keep = np.isin(pb, [posture.bodies.index(n) for n in names])
        out[~keep] = (0.8, 0.8, 0.8, 1.0)
    return out


def _shell_colours(index: np.ndarray, n_shells: int) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps["turbo"]
    idx = np.asarray(index)
    c = np.array(cmap(0.05 + 0.9 * np.clip(idx, 0, None) / max(n_shells - 1, 1)))
    c[idx % 2 == 1, :3] *= _SHADE
    c[idx < 0] = (0.0, 0.0, 0.0, 1.0)  # a virtual root node
    return c


def _radial_colours(values: np.ndarray) -> np.ndarray:
    import matplotlib

    v = np.asarray(values, dtype=np.float64)
    span = float(np.ptp(v)) or 1.0
    return np.array(matplotlib.colormaps["viridis"]((v - v.min()) / span))


def _label_colours(result, labels: np.ndarray) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.shape != tuple(result.volume.shape):
        raise InvalidInputError(f"labels must have the volume's shape {tuple(result.volume.shape)}, got {lab.shape}")
    idx = result.volume.indices()[result.embedding.point_indices]
    v = lab[idx[:, 0], idx[:, 1], idx[:, 2]]
    return np.array(_tab20()(np.mod(v, 20)))


def _colours(result, posture, labels) -> tuple[np.ndarray, str]:
    if posture is not None:
        return _point_colours_by_body(posture), "colour: body part of the posture"
    if labels is not None:
        return _label_colours(result, labels), "colour: ground-truth part"
    c = np.asarray(result.embedding.coords, dtype=np.float64)
    r = np.linalg.norm(c - c.mean(axis=0), axis=1)
    return _radial_colours(r), "colour: distance from the intrinsic mean"


# ----------------------------------------------------------------------------- Fig. 2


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
    _need(result, "figure_intrinsic", "embedding")
    emb = result.embedding
    to_intrinsic = _Intrinsic(result, align)
    X = np.asarray(emb.points, dtype=np.float64)
    Y = to_intrinsic(emb.coords)
    colours, legend = _colours(result, posture, labels)
    keep = _subsample(len(X), max_points)
    fig = _figure(9.0, 5.0)
    half = _half_extent(X, Y, pad=_voxel_size(result))
    s = _marker_size(fig, 2, half, _voxel_size(result))
    ax = _axes3d(fig, 1, 2, 1, title=f"volume ({len(X)} voxels)")
    _scatter(ax, X[keep], colours[keep], s, gid="volume")
    _limits(ax, X, half)
    ax = _axes3d(fig, 1, 2, 2, title="intrinsic space (Isomap)")
    _scatter(ax, Y[keep], colours[keep], s, gid="intrinsic")
    _limits(ax, Y, half, centre=np.zeros(3))
    fig.suptitle(f"Volume and intrinsic volume - {legend}", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.9, wspace=0.0)
    return _finish(fig, path)


# ----------------------------------------------------------------------------- Fig. 3


def _curve_edge_colours(curve, posture) -> np.ndarray:
    """Edge colours of the skeleton curve: trunk black, each limb its posture colour (or tab10)."""
    import matplotlib

    edges = curve.edges()
    limb_colour = {}
    if posture is not None:
        for lp in posture.limbs:
            limb_colour[lp.limb] = body_colour(lp.label)
    tab10 = matplotlib.colormaps["tab10"]
    out = []
    for _, child in edges:
        b = int(curve.branch[child])
        out.append((0.1, 0.1, 0.1, 1.0) if b < 0 else limb_colour.get(b, tab10(b % 10)))
    return np.array(out).reshape(-1, 4)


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
    _need(result, "figure_shells", "embedding", "shell_tree", "skeleton")
    emb, tree, curve = result.embedding, result.shell_tree, result.skeleton
    to_intrinsic = _Intrinsic(result, align)
    X = np.asarray(emb.points, dtype=np.float64)
    Y = to_intrinsic(emb.coords)
    shells = tree.shells
    pc = _shell_colours(shells.index, shells.n_shells)
    keep = _subsample(len(X), max_points)
    fig = _figure(9.0, 9.4)
    vox = _voxel_size(result)
    half = _half_extent(X, Y, pad=vox)
    s = _marker_size(fig, 2, half, vox)
    grey = (0.55, 0.55, 0.55, 1.0)

    ax = _axes3d(fig, 2, 2, 1, title=f"(a) {shells.n_shells} spherical shells in intrinsic space")
    _scatter(ax, Y[keep], pc[keep], s, gid="shells_intrinsic")
    _limits(ax, Y, half, centre=np.zeros(3))

    ax = _axes3d(fig, 2, 2, 2, title="(b) the same shells in the volume")
    _scatter(ax, X[keep], pc[keep], s, gid="shells_volume")
    _limits(ax, X, half)

    ax = _axes3d(fig, 2, 2, 3, title=f"(c) principal-curve tree in intrinsic space ({tree.n_nodes} nodes)")
    _scatter(ax, Y[keep], grey, 0.6 * s, alpha=0.12)
    N = to_intrinsic(tree.intrinsic)
    child = np.flatnonzero(tree.parent >= 0)
    _segments(ax, np.stack([N[tree.parent[child]], N[child]], axis=1).reshape(-1, 2, 3), "k", lw=1.6, gid="tree_edges")
    _scatter(ax, N, _shell_colours(tree.shell, shells.n_shells), 14.0, alpha=1.0, gid="tree_nodes")
    _limits(ax, Y, half, centre=np.zeros(3))

    ax = _axes3d(fig, 2, 2, 4, title=f"(d) skeleton curve in the volume ({curve.n_limbs} limbs)")
    _scatter(ax, X[keep], grey, 0.6 * s, alpha=0.12)
    E = np.asarray(curve.euclidean, dtype=np.float64)
    edges = curve.edges()
    _segments(ax, E[edges].reshape(-1, 2, 3), _curve_edge_colours(curve, posture), lw=2.4, gid="curve_edges")
    if curve.branching:
        B = E[list(curve.branching)]
        _scatter(ax, B, "k", 40.0, alpha=1.0, marker="s", gid="branching")
    tips = np.flatnonzero(np.asarray(curve.tips, dtype=bool))
    leaves = [lc.nodes[-1] for lc in curve.limbs]
    ends = np.unique(np.concatenate([tips, np.asarray(leaves, dtype=np.int64)])).astype(np.int64)
    if len(ends):
        _scatter(ax, E[ends], "k", 30.0, alpha=1.0, marker="^", gid="tips")
    _limits(ax, X, half)
    fig.suptitle("Nonlinear spherical shells, principal curves and the skeleton curve", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.01, top=0.93, wspace=0.0, hspace=0.06)
    return _finish(fig, path)


# ----------------------------------------------------------------------------- Fig. 4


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
    _need(result, "figure_limb_split", "embedding", "skeleton")
    _need_posture(posture, "figure_limb_split")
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
    rest = rest[_subsample(len(rest), max_points)]
    vox = _voxel_size(result)
    cols = 1 + len(limbs)
    fig = _figure(3.4 * cols, 4.6)
    half = _half_extent(X, pad=vox)
    s = _marker_size(fig, cols, half, vox)

    def draw(ax, labels, size, centre, h):
        ax.computed_zorder = False  # the segments and joints stay on top of the points
        ctx = X[rest]
        ctx = ctx[np.all(np.abs(ctx - centre) <= h, axis=1)]  # mplot3d does not clip to the limits
        _scatter(ax, ctx, (0.6, 0.6, 0.6, 1.0), 0.7 * size, alpha=0.15, zorder=1)
        for label in labels:
            lp = posture.limb(label)
            for name, seg in _limb_segments(posture, label):
                sel = pb == posture.body(name)
                _scatter(ax, X[sel], body_colour(name), size, alpha=0.55, gid=name, zorder=2)
                if np.all(np.isfinite(seg)):
                    _segments(ax, seg[None], "k", lw=2.2, zorder=5)
            J = np.stack([lp.root, lp.bend, lp.tip]) if label != "head" else np.stack([lp.root, lp.tip])
            J = J[np.all(np.isfinite(J), axis=1)]
            _scatter(ax, J, "k", 28.0, alpha=1.0, marker="o", zorder=6)

    ax = _axes3d(fig, 1, cols, 1, title="body: upper parts dark, lower light")
    centre = 0.5 * (X.min(0) + X.max(0))
    draw(ax, limbs, s, centre, half)
    _limits(ax, X, half, centre)
    for k, label in enumerate(limbs):
        lp = posture.limb(label)
        sel = np.isin(pb, [posture.body(n) for n, _ in _limb_segments(posture, label)])
        P = X[sel] if np.any(sel) else np.stack([lp.root, lp.tip])
        h = _half_extent(P, pad=2.0 * vox)
        how = f"bend {lp.bend_angle_deg:.0f} deg: split" if lp.bent else f"bend {lp.bend_angle_deg:.0f} deg: not split"
        n_up = int(np.sum(pb == posture.body(f"{label}_upper"))) if label != "head" else int(np.sum(sel))
        n_lo = int(np.sum(pb == posture.body(f"{label}_lower"))) if label != "head" else 0
        ax = _axes3d(fig, 1, cols, 2 + k, title=f"{label}: {n_up} upper + {n_lo} lower points\n{how}")
        centre = 0.5 * (P.min(0) + P.max(0))
        draw(ax, [label], _marker_size(fig, cols, h, vox), centre, h)
        _limits(ax, P, h, centre)
    fig.suptitle("Limb points split into upper and lower parts at the bend", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.86, wspace=0.02)
    return _finish(fig, path)


# ----------------------------------------------------------------------------- Fig. 5


def _cylinder_mesh(a: np.ndarray, b: np.ndarray, r: float, n: int = 18):
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(z, helper)
    u /= np.linalg.norm(u)
    v = np.cross(z, u)
    th = np.linspace(0.0, 2.0 * np.pi, n + 1)
    t = np.array([0.0, 1.0])
    ring = r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)  # (n+1, 3)
    P = a[None, None, :] + t[None, :, None] * axis[None, None, :] + ring[:, None, :]  # (n+1, 2, 3)
    return P[..., 0], P[..., 1], P[..., 2]


def _sphere_mesh(c: np.ndarray, r: float, n: int = 16):
    u = np.linspace(0.0, 2.0 * np.pi, n + 1)
    v = np.linspace(0.0, np.pi, n // 2 + 1)
    x = c[0] + r * np.outer(np.cos(u), np.sin(v))
    y = c[1] + r * np.outer(np.sin(u), np.sin(v))
    z = c[2] + r * np.outer(np.ones_like(u), np.cos(v))
    return x, y, z


def draw_bodies(
    ax,
    segments: np.ndarray,
    radii: np.ndarray | None,
    names: Sequence[str] | None = None,
    *,
    head_centre: np.ndarray | None = None,
    alpha: float = 0.35,
    sticks: bool = True,
) -> int:
    """Draw body axes (``(B, 2, 3)`` mm) as sticks and, with ``radii``, cylinders (gid
    ``"cylinder:<name>"``) and the head as a sphere (gid ``"sphere:head"``, centred on
    ``head_centre`` or the head segment's distal end). Bodies with non-finite values are left
    out. Returns the number of bodies drawn."""
    segs = np.asarray(segments, dtype=np.float64)
    names = list(names) if names is not None else [f"body{b}" for b in range(len(segs))]
    drawn = 0
    for b, name in enumerate(names):
        seg = segs[b]
        if not np.all(np.isfinite(seg)):
            continue
        drawn += 1
        colour = body_colour(name)
        r = None if radii is None else float(radii[b])
        if r is not None and np.isfinite(r) and r > 0:
            if name == "head":
                c = np.asarray(head_centre, dtype=np.float64) if head_centre is not None else seg[1]
                surf = ax.plot_surface(*_sphere_mesh(c, r), color=colour, alpha=alpha, linewidth=0, shade=True)
                surf.set_gid("sphere:head")
            else:
                surf = ax.plot_surface(*_cylinder_mesh(seg[0], seg[1], r), color=colour, alpha=alpha, linewidth=0,
                                       shade=True)  # fmt: skip
                surf.set_gid(f"cylinder:{name}")
        if sticks:
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="k" if name != "head" else colour, lw=1.8)
    if sticks:
        ends = segs.reshape(-1, 3)
        ends = ends[np.all(np.isfinite(ends), axis=1)]
        if len(ends):
            ax.scatter(ends[:, 0], ends[:, 1], ends[:, 2], c="k", s=10, depthshade=False)
    return drawn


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
    _need_posture(posture, "figure_cylinders")
    P = None
    vox = 0.0
    if volume is not None:
        P = np.asarray(volume.points(), dtype=np.float64)
        vox = float(np.max(volume.voxel_size))
    elif points is not None:
        P = np.asarray(points, dtype=np.float64)
    segs = np.asarray(posture.segments, dtype=np.float64)
    ends = segs.reshape(-1, 3)
    ends = ends[np.all(np.isfinite(ends), axis=1)]
    allp = np.concatenate([ends] + ([P] if P is not None else []))
    if not len(allp):
        raise InvalidInputError("figure_cylinders: the posture has no finite body axis and there are no voxels")
    rmax = float(np.nanmax(posture.radii)) if np.any(np.isfinite(posture.radii)) else 0.0
    half = _half_extent(allp, pad=max(vox, 0.25 * rmax))
    cols = len(views)
    fig = _figure(4.6 * cols, 5.2)
    for k, view in enumerate(views):
        name = {FRONT: "front", SIDE: "side"}.get(tuple(view), "view")
        title = f"{name}: elevation {view[0]:.0f}, azimuth {view[1]:.0f} deg"
        ax = _axes3d(fig, 1, cols, k + 1, view=view, title=title)
        if P is not None and len(P):
            keep = _subsample(len(P), max_points)
            s = _marker_size(fig, cols, half, vox or 20.0)
            _scatter(ax, P[keep], (0.3, 0.3, 0.3, 1.0), s, alpha=0.16, gid="voxels")
        draw_bodies(ax, segs, posture.radii, posture.bodies, head_centre=posture.head_centre, alpha=alpha)
        _limits(ax, allp, half)
    missing = [b for b, r in zip(posture.bodies, posture.radii, strict=True) if not np.isfinite(r)]
    note = f" (no radius: {', '.join(missing)})" if missing else ""
    fig.suptitle(f"A cylinder per body part and the head sphere{note}", fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.01, top=0.9, wspace=0.0)
    return _finish(fig, path)


# ----------------------------------------------------------------------------- Fig. 6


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
        _need(fr[0], f"figure_motion (frame {k})", "embedding")
        pairs.append(fr)
    rows = len(pairs)
    fig = _figure(9.6, 3.5 * rows)
    for i, (res, post) in enumerate(pairs):
        name = titles[i] if titles is not None else f"frame {i}"
        X = np.asarray(res.embedding.points, dtype=np.float64)
        Y = _Intrinsic(res, align)(res.embedding.coords)
        vox = _voxel_size(res)
        half = _half_extent(X, Y, pad=vox)
        s = _marker_size(fig, 3, half, vox)
        keep = _subsample(len(X), max_points)
        colours = _point_colours_by_body(post) if post is not None else np.array([(0.12, 0.47, 0.71, 1.0)] * len(X))
        view = tuple(views[i]) if views is not None else FRONT
        ax = _axes3d(fig, rows, 3, 3 * i + 1, view=view, title=f"{name}: volume")
        _scatter(ax, X[keep], colours[keep], s, alpha=0.6, gid="volume")
        _limits(ax, X, half)
        ax = _axes3d(fig, rows, 3, 3 * i + 2, view=view, title=f"{name}: intrinsic volume")
        _scatter(ax, Y[keep], colours[keep], s, alpha=0.6, gid="intrinsic")
        _limits(ax, Y, half, centre=np.zeros(3))
        if post is not None:
            ax = _axes3d(fig, rows, 3, 3 * i + 3, view=view, title=f"{name}: posture")
            draw_bodies(ax, post.segments, post.radii, post.bodies, head_centre=post.head_centre, alpha=0.55)
        else:
            ax = _axes3d(fig, rows, 3, 3 * i + 3, view=view, title=f"{name}: skeleton curve (no posture)")
            if res.skeleton is not None:
                E = np.asarray(res.skeleton.euclidean, dtype=np.float64)
                edges = res.skeleton.edges()
                _segments(ax, E[edges].reshape(-1, 2, 3), _curve_edge_colours(res.skeleton, None), lw=2.2,
                          gid="curve_edges")  # fmt: skip
        _limits(ax, X, half)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.01, top=1.0 - 0.16 / rows, wspace=0.0, hspace=0.08)
    return _finish(fig, path)


# ----------------------------------------------------------------------------- one frame, all figures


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
    _need(result, "write_frame_figures", "embedding")
    out = [figure_intrinsic(result, folder / f"{prefix}_fig2_intrinsic.png", posture=posture, labels=labels)]
    if result.shell_tree is not None and result.skeleton is not None:
        out.append(figure_shells(result, folder / f"{prefix}_fig3_shells.png", posture=posture))
    if posture is not None:
        out.append(figure_limb_split(result, posture, folder / f"{prefix}_fig4_limb_split.png"))
        out.append(figure_cylinders(posture, folder / f"{prefix}_fig5_cylinders.png", volume=result.volume))
    return tuple(out)
