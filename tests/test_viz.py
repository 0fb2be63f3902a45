"""The paper's figures and the animation (nssjax.viz) on one small synthetic frame (50 mm voxels)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import nssjax
import nssjax.synth as S
from nssjax.errors import InvalidInputError, NssjaxError
from nssjax.kinematics.posture import BODIES, posture
from nssjax.viz import (
    animate,
    figure_cylinders,
    figure_intrinsic,
    figure_limb_split,
    figure_motion,
    figure_shells,
    mp4_available,
    write_frame_figures,
)


@pytest.fixture(scope="module")
def frame():
    seq = S.synthesize(S.waving(), 50.0, frames=[0])
    f = seq.frames[0]
    res = nssjax.run(f.volume)
    return res, posture(res.skeleton, res.embedding.points), f


def _by_gid(ax, gid: str) -> list:
    return [c for c in ax.collections if c.get_gid() == gid]


def _png_shape(fig: Figure) -> tuple[int, int]:
    w, h = fig.get_size_inches() * fig.dpi
    return int(round(h)), int(round(w))


FIGURES = {
    "fig2": lambda r, p, path: figure_intrinsic(r, path, posture=p),
    "fig2_plain": lambda r, p, path: figure_intrinsic(r, path),
    "fig3": lambda r, p, path: figure_shells(r, path, posture=p),
    "fig4": lambda r, p, path: figure_limb_split(r, p, path),
    "fig5": lambda r, p, path: figure_cylinders(p, path, volume=r.volume),
    "fig6": lambda r, p, path: figure_motion([(r, p), (r, None)], path, titles=["waving", "no posture"]),
}


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_figure_writes_a_png_of_its_size(frame, tmp_path, name):
    res, P, _ = frame
    fig = FIGURES[name](res, P, None)
    assert isinstance(fig, Figure)
    expected = _png_shape(fig)
    out = FIGURES[name](res, P, tmp_path / f"{name}.png")
    assert out == tmp_path / f"{name}.png" and out.stat().st_size > 10_000
    img = mpimg.imread(out)
    assert img.shape[:2] == expected and img.shape[2] in (3, 4)
    assert img[..., :3].std() > 0.01  # not a blank canvas
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.png"]  # no temporary files left


def test_figures_touch_no_pyplot_state(frame):
    import matplotlib.pyplot as plt

    res, P, _ = frame
    before = plt.get_fignums()
    figure_intrinsic(res, posture=P)
    assert plt.get_fignums() == before


def test_fig3_draws_one_line_per_tree_and_curve_edge(frame):
    res, _, _ = frame
    fig = figure_shells(res)
    fig.canvas.draw()  # a Line3DCollection has its (projected) segments once drawn
    ax_a, ax_b, ax_c, ax_d = fig.axes
    n_points = len(res.embedding.coords)
    assert len(_by_gid(ax_a, "shells_intrinsic")[0].get_offsets()) == n_points
    (tree_edges,) = _by_gid(ax_c, "tree_edges")
    assert len(tree_edges.get_segments()) == int(np.sum(res.shell_tree.parent >= 0))
    assert len(_by_gid(ax_c, "tree_nodes")[0].get_offsets()) == res.shell_tree.n_nodes
    (curve_edges,) = _by_gid(ax_d, "curve_edges")
    assert len(curve_edges.get_segments()) == len(res.skeleton.edges()) == res.skeleton.n_nodes - 1


def test_fig4_upper_and_lower_counts_are_the_postures(frame):
    res, P, _ = frame
    fig = figure_limb_split(res, P)
    assert len(fig.axes) == 3  # the body, then one close-up per arm
    pb = np.asarray(P.point_body)
    for ax, names in ((fig.axes[0], ("arm1", "arm2")), (fig.axes[1], ("arm1",)), (fig.axes[2], ("arm2",))):
        for arm in names:
            for part in ("upper", "lower"):
                body = f"{arm}_{part}"
                (sc,) = _by_gid(ax, body)
                assert len(sc.get_offsets()) == int(np.sum(pb == P.body(body))) > 0
    with pytest.raises(InvalidInputError, match="not one of"):
        figure_limb_split(res, P, limbs=("tail",))


def test_fig5_draws_nine_cylinders_and_one_sphere_per_view(frame):
    res, P, _ = frame
    assert np.all(np.isfinite(P.radii))
    fig = figure_cylinders(P, volume=res.volume)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        cylinders = [c for c in ax.collections if str(c.get_gid()).startswith("cylinder:")]
        assert sorted(c.get_gid()[9:] for c in cylinders) == sorted(b for b in BODIES if b != "head")
        assert len(_by_gid(ax, "sphere:head")) == 1
        assert len(_by_gid(ax, "voxels")[0].get_offsets()) == res.volume.n_occupied
    # a body without a radius is left out and named in the title
    radii = np.array(P.radii)
    radii[P.body("arm1_lower")] = np.nan
    fig = figure_cylinders(dataclasses.replace(P, radii=radii))
    cylinders = [c for c in fig.axes[0].collections if str(c.get_gid()).startswith("cylinder:")]
    assert len(cylinders) == 8 and "arm1_lower" in fig._suptitle.get_text()


def test_fig6_rows_and_columns(frame):
    res, P, _ = frame
    fig = figure_motion([(res, P), (res, None), (res, P)], titles=["waving", "walking", "jumping jacks"])
    fig.canvas.draw()
    assert len(fig.axes) == 9
    assert [ax.get_title().split(":")[1].strip() for ax in fig.axes[:3]] == ["volume", "intrinsic volume", "posture"]
    assert len(_by_gid(fig.axes[5], "curve_edges")) == 1  # no posture: the skeleton curve instead
    with pytest.raises(InvalidInputError, match="titles"):
        figure_motion([(res, P)], titles=["a", "b"])
    with pytest.raises(InvalidInputError, match="views"):
        figure_motion([(res, P)], views=[(10, -20), (10, 0)])
    with pytest.raises(InvalidInputError, match="at least one"):
        figure_motion([])


def test_failed_results_are_refused_with_the_reason(frame):
    res, P, _ = frame
    failed = dataclasses.replace(res, status=nssjax.pipeline.Status.FAILED, embedding=None, shell_tree=None,
                                 skeleton=None, error="too few voxels")  # fmt: skip
    for call in (lambda: figure_intrinsic(failed), lambda: figure_shells(failed), lambda: figure_limb_split(failed, P)):
        with pytest.raises(InvalidInputError, match="too few voxels"):
            call()
    with pytest.raises(InvalidInputError, match="Posture"):
        figure_cylinders(None)


def test_write_frame_figures(frame, tmp_path):
    res, P, _ = frame
    out = write_frame_figures(res, P, tmp_path / "new" / "folder", "t000")
    assert [p.name for p in out] == [
        "t000_fig2_intrinsic.png", "t000_fig3_shells.png", "t000_fig4_limb_split.png", "t000_fig5_cylinders.png",
    ]  # fmt: skip
    assert all(p.stat().st_size > 10_000 for p in out)
    assert len(write_frame_figures(res, None, tmp_path, "nopose")) == 2
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match="figures folder"):
        write_frame_figures(res, P, tmp_path / "file", "t")


def test_writes_are_atomic(frame, tmp_path, monkeypatch):
    res, P, _ = frame
    with pytest.raises(InvalidInputError, match="does not exist"):
        figure_intrinsic(res, tmp_path / "missing" / "f.png")
    assert not (tmp_path / "missing").exists()
    target = tmp_path / "f.png"
    target.write_bytes(b"the earlier figure")

    def broken_savefig(self, fname, **kw):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(28, "No space left on device")

    def broken_save(self, fp, *args, **kw):
        Path(fp).write_bytes(b"GIF89a half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(NssjaxError, match="No space left"):
        figure_shells(res, target)
    with pytest.raises(NssjaxError, match="No space left"):
        animate(tmp_path / "a.gif", [res.volume], P.segments[None], fps=10.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]
    assert target.read_bytes() == b"the earlier figure"


def test_animate_writes_one_gif_frame_per_volume(frame, tmp_path):
    res, P, f = frame
    T = 3
    segs = np.stack([P.segments + [40.0 * t, 0.0, 0.0] for t in range(T)])
    segs[1] = np.nan  # a failed frame
    out = animate(
        tmp_path / "a.gif", [res.volume] * T, segs, P.radii, fps=5.0, names=BODIES, labels=[f.labels] * T,
        ground_truth_joints=np.stack([f.joints] * T), allow_missing=True, dpi=50,
    )  # fmt: skip
    with Image.open(out) as im:
        assert im.n_frames == T and im.size == (400, 220)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]


def test_animate_refuses_bad_input(frame, tmp_path):
    res, P, _ = frame
    vols, segs = [res.volume] * 2, np.stack([P.segments] * 2)
    bad_segments = segs.copy()
    bad_segments[1, 3, 0, 2] = np.inf
    nan_segments = segs.copy()
    nan_segments[0] = np.nan
    cases = {
        "volumes but segments for": dict(volumes=vols[:1], segments=segs),
        "not finite in frame": dict(volumes=vols, segments=bad_segments),
        "allow_missing": dict(volumes=vols, segments=nan_segments),
        "shape .T, B, 2, 3.": dict(volumes=vols, segments=segs[:, :, 0]),
        "radii must have shape": dict(volumes=vols, segments=segs, radii=np.ones(3)),
        "fps": dict(volumes=vols, segments=segs, fps=0.0),
        "titles for": dict(volumes=vols, segments=segs, titles=["only one"]),
        "nssjax.Volume": dict(volumes=[np.zeros((3, 3, 3))] * 2, segments=segs),
        "ground_truth_joints": dict(volumes=vols, segments=segs, ground_truth_joints=np.zeros((2, 21, 2))),
    }
    for message, kw in cases.items():
        kw = {"fps": 10.0, **kw}
        with pytest.raises(InvalidInputError, match=message):
            animate(tmp_path / "a.gif", kw.pop("volumes"), kw.pop("segments"), **kw)
    with pytest.raises(InvalidInputError, match=".gif or .mp4"):
        animate(tmp_path / "a.avi", vols, segs, fps=10.0)
    if not mp4_available():
        with pytest.raises(InvalidInputError, match="ffmpeg"):
            animate(tmp_path / "a.mp4", vols, segs, fps=10.0)
    assert list(tmp_path.iterdir()) == []


def test_a_curve_of_one_node_draws_no_edges(tmp_path):
    g = np.indices((10, 10, 10)).reshape(3, -1).T
    ball = nssjax.Volume.from_points(50.0 * g[np.linalg.norm(g - 4.5, axis=1) < 4.2], 50.0)
    res = nssjax.run(ball)
    assert res.skeleton.n_nodes == 1
    fig = figure_shells(res)
    assert _by_gid(fig.axes[3], "curve_edges") == []
    assert len(write_frame_figures(res, None, tmp_path, "ball")) == 2
