"""Plotting helpers the pictures share (matplotlib, off-screen): figures without pyplot, atomic
writing, equal-scale 3-D axes, the body colours, the intrinsic volume turned to match its volume,
and the bodies drawn as cylinders and a head sphere.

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
    "Intrinsic",
    "SHADE",
    "SIDE",
    "axes3d",
    "body_colour",
    "curve_edge_colours",
    "cylinder_mesh",
    "draw_bodies",
    "draw_segments",
    "finish",
    "half_extent",
    "label_colours",
    "marker_size",
    "need",
    "need_posture",
    "new_figure",
    "point_colours",
    "point_colours_by_body",
    "procrustes",
    "radial_colours",
    "scatter",
    "set_limits",
    "shell_colours",
    "sphere_mesh",
    "subsample",
    "voxel_size_of",
]

FRONT = (12.0, -62.0)  # elevation, azimuth (degrees): in front of the body (-Y), a little to one side


SIDE = (12.0, 5.0)  # from +X: the body in profile


SHADE = 0.62  # every other shell is drawn this much darker


def new_figure(width_in: float, height_in: float, dpi: int = 100):
    """A free-standing Agg figure (no pyplot: nothing to close, nothing global)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    fig = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def finish(fig, path: str | os.PathLike | None):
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


def need(result, what: str, *fields: str):
    for f in fields:
        if getattr(result, f, None) is None:
            status = getattr(getattr(result, "status", None), "name", "?")
            raise InvalidInputError(
                f"{what} needs a result with {f.replace('_', ' ')} (this one has status {status}: "
                f"{getattr(result, 'error', None) or 'nothing there'})"
            )


def need_posture(posture, what: str):
    if posture is None or not hasattr(posture, "segments") or not hasattr(posture, "point_body"):
        raise InvalidInputError(
            f"{what} needs a Posture (Result.posture, or nssjax.kinematics.posture(result.skeleton, "
            f"result.embedding.points)), got {type(posture).__name__}"
        )


def subsample(n: int, max_points: int | None, seed: int = 0) -> np.ndarray:
    if max_points is None or n <= max_points:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).permutation(n)[:max_points])


def axes3d(fig, rows: int, cols: int, k: int, view=FRONT, title: str | None = None, zoom: float = 1.25):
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


def half_extent(*point_sets: np.ndarray, pad: float = 0.0) -> float:
    h = [0.5 * float(np.ptp(P, axis=0).max()) for P in point_sets if len(P)]
    return (max(h) if h else 1.0) + pad


def set_limits(ax, points: np.ndarray, half: float, centre: np.ndarray | None = None) -> None:
    """Equal limits: a cube of side ``2 half`` around ``centre`` (default: the bounding-box centre)."""
    if centre is None:
        centre = 0.5 * (points.min(0) + points.max(0)) if len(points) else np.zeros(3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def marker_size(fig, cols: int, half: float, voxel_mm: float, scale: float = 0.8) -> float:
    """Scatter area (pt^2) that draws a voxel about its own size in a panel of a ``cols``-wide grid."""
    panel_pt = 72.0 * fig.get_figwidth() / cols
    d = scale * voxel_mm * 0.72 * panel_pt / (2.0 * half)
    return float(np.clip(d * d, 0.5, 60.0))


def scatter(ax, P: np.ndarray, colour, s: float, alpha: float = 0.7, gid: str | None = None, **kw):
    if isinstance(colour, tuple):
        colour = [colour]
    art = ax.scatter(P[:, 0], P[:, 1], P[:, 2], c=colour, s=s, alpha=alpha, depthshade=False, linewidths=0, **kw)
    if gid is not None:
        art.set_gid(gid)
    return art


def draw_segments(ax, segs: np.ndarray, colours, lw: float = 2.0, gid: str | None = None, alpha: float = 1.0, **kw):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    segs = np.asarray(segs, dtype=np.float64)
    if not len(segs):  # a curve of one node: nothing to draw (mplot3d cannot scale to an empty collection)
        return None
    coll = Line3DCollection(segs, colors=colours, linewidths=lw, alpha=alpha, **kw)
    if gid is not None:
        coll.set_gid(gid)
    ax.add_collection3d(coll)
    return coll


def voxel_size_of(result) -> float:
    return result.volume.voxel_mm


def procrustes(coords: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and orthogonal matrix R with ``(coords - mean) @ R`` closest to the centred points."""
    Y = np.asarray(coords, dtype=np.float64)
    if Y.shape[1] < 3:
        Y = np.concatenate([Y, np.zeros((len(Y), 3 - Y.shape[1]))], axis=1)
    Y = Y[:, :3]
    mean = Y.mean(axis=0)
    X = np.asarray(points, dtype=np.float64)
    U, _, Vt = np.linalg.svd((Y - mean).T @ (X - X.mean(axis=0)))
    return mean, U @ Vt


class Intrinsic:
    """Intrinsic coordinates of a result, centred and turned onto its volume for display."""

    def __init__(self, result, align: bool = True):
        emb = result.embedding
        self.mean, R = procrustes(emb.coords, emb.points)
        self.R = R if align else np.eye(3)

    def __call__(self, coords: np.ndarray) -> np.ndarray:
        Y = np.asarray(coords, dtype=np.float64)
        if Y.shape[1] < 3:
            Y = np.concatenate([Y, np.zeros((len(Y), 3 - Y.shape[1]))], axis=1)
        return (Y[:, :3] - self.mean) @ self.R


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


def point_colours_by_body(posture, names: Sequence[str] | None = None) -> np.ndarray:
    pb = np.asarray(posture.point_body)
    table = np.array([body_colour(b) for b in posture.bodies] + [(0.75, 0.75, 0.75, 1.0)])
    out = table[np.where(pb >= 0, pb, len(posture.bodies))]
    if names is not None:
        keep = np.isin(pb, [posture.bodies.index(n) for n in names])
        out[~keep] = (0.8, 0.8, 0.8, 1.0)
    return out


def shell_colours(index: np.ndarray, n_shells: int) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps["turbo"]
    idx = np.asarray(index)
    c = np.array(cmap(0.05 + 0.9 * np.clip(idx, 0, None) / max(n_shells - 1, 1)))
    c[idx % 2 == 1, :3] *= SHADE
    c[idx < 0] = (0.0, 0.0, 0.0, 1.0)  # a virtual root node
    return c


def radial_colours(values: np.ndarray) -> np.ndarray:
    import matplotlib

    v = np.asarray(values, dtype=np.float64)
    span = float(np.ptp(v)) or 1.0
    return np.array(matplotlib.colormaps["viridis"]((v - v.min()) / span))


def label_colours(result, labels: np.ndarray) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.shape != tuple(result.volume.shape):
        raise InvalidInputError(f"labels must have the volume's shape {tuple(result.volume.shape)}, got {lab.shape}")
    idx = result.volume.indices()[result.embedding.point_indices]
    v = lab[idx[:, 0], idx[:, 1], idx[:, 2]]
    return np.array(_tab20()(np.mod(v, 20)))


def point_colours(result, posture, labels) -> tuple[np.ndarray, str]:
    if posture is not None:
        return point_colours_by_body(posture), "colour: body part of the posture"
    if labels is not None:
        return label_colours(result, labels), "colour: ground-truth part"
    c = np.asarray(result.embedding.coords, dtype=np.float64)
    r = np.linalg.norm(c - c.mean(axis=0), axis=1)
    return radial_colours(r), "colour: distance from the intrinsic mean"


def cylinder_mesh(a: np.ndarray, b: np.ndarray, r: float, n: int = 18):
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


def sphere_mesh(c: np.ndarray, r: float, n: int = 16):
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
                surf = ax.plot_surface(*sphere_mesh(c, r), color=colour, alpha=alpha, linewidth=0, shade=True)
                surf.set_gid("sphere:head")
            else:
                surf = ax.plot_surface(*cylinder_mesh(seg[0], seg[1], r), color=colour, alpha=alpha, linewidth=0,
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


def curve_edge_colours(curve, posture) -> np.ndarray:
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
