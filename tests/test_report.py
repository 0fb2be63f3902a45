"""The run report (nssjax.io.report) and the runner (nssjax.runner): report content on a small synthetic
sequence against its Motion, strict JSON written atomically, report_complete for a batch, run_file
giving the same BVH bytes as ``nssjax run``, and a failed run's report.

One sequence pass on 6 frames at 50 mm (frame 3 a ball: no posture, filled), its fill fits off so
nothing but the per-frame pipeline compiles; the runs after it reuse the compiled kernels.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

import nssjax
from nssjax.errors import InvalidInputError, TopologyNotFoundError
from nssjax.io import save_sequence
from nssjax.io.report import REPORT_FORMAT, build_report, read_report, report_complete, write_report
from nssjax.runner import RunOptions, check_run, run_file

FPS = 10.0


def _ball(v: nssjax.Volume) -> nssjax.Volume:
    occ = np.zeros(v.shape, bool)
    c = np.array(v.shape) // 2
    idx = np.indices(v.shape).reshape(3, -1).T
    occ.reshape(-1)[np.linalg.norm(idx - c, axis=1) <= 4] = True
    return nssjax.Volume(occ, v.voxel_size, v.origin)


@pytest.fixture(scope="module")
def waving():
    import nssjax.synth as S

    return S.synthesize(S.waving(n_frames=6), 50.0).volumes


NO_FIT = nssjax.SequenceConfig(fit_filled=False)


@pytest.fixture(scope="module")
def run(waving, tmp_path_factory):
    """``(folder, input, report, motion)``: run_file on the sequence with a ball in frame 3, and the
    same frames through run_sequence for the Motion to compare with."""
    d = tmp_path_factory.mktemp("run")
    vols = list(waving)
    vols[3] = _ball(vols[3])
    src = save_sequence(d / "wave.npz", vols, fps=FPS)
    options = RunOptions(config=nssjax.Config(sequence=NO_FIT), cutoff_hz=2.0)
    (d / "out").mkdir()
    report = run_file(src, [d / "out" / "w.bvh", d / "out" / "w.npz"], options)
    motion = nssjax.run_sequence(vols, nssjax.Config(sequence=dataclasses.replace(NO_FIT, cutoff_hz=2.0)), fps=FPS)
    return d, src, report, motion, vols


def test_report_frames_against_the_motion(run):
    d, src, report, motion, vols = run
    assert report["format"] == REPORT_FORMAT and report["status"] == "ok" and report["error"] is None
    assert report["n_frames"] == 6 and report["fps"] == FPS and report["summary"] == motion.summary()
    frames = report["frames"]
    assert [f["index"] for f in frames] == list(range(6))
    assert [f["fill"] for f in frames] == [f.name.lower() for f in motion.fill]
    # a measured frame has its own posture; the ball (frame 3) has none
    assert [f["own_posture"] for f in frames] == [P is not None for P in motion.postures]
    assert all(f["own_posture"] for f in frames if f["fill"] == "measured") and not frames[3]["own_posture"]
    assert report["own_posture"] == sum(f["own_posture"] for f in frames)
    assert [f["reason"] for f in frames] == list(motion.reasons)
    assert frames[3]["fill"] == "interpolated" and frames[3]["reason"]  # the ball
    assert [f["status"] for f in frames] == [r.status.name for r in motion.results]
    assert [f["n_limbs"] for f in frames] == [r.n_limbs for r in motion.results]
    assert [f["voxels"] for f in frames] == [v.n_occupied for v in vols]
    assert [f["warnings"] for f in frames] == [list(r.warnings) for r in motion.results]
    assert report["warnings"] == list(motion.warnings)
    assert report["counts"] == {"measured": 5, "interpolated": 1}
    # the outputs the report lists are the files written, with their sizes
    outs = report["outputs"]
    assert [Path(o["path"]).name for o in outs] == ["w.bvh", "w.npz"] and [o["format"] for o in outs] == ["bvh", "npz"]
    assert all(Path(o["path"]).stat().st_size == o["bytes"] for o in outs)
    with np.load(outs[1]["path"], allow_pickle=False) as z:
        assert list(z["fill"]) == [f["fill"] for f in frames]
    assert report["input"]["path"] == str(src.resolve()) and report["input"]["bytes"] == src.stat().st_size


def test_report_settings_versions_device_timings(run):
    import jax

    _, _, report, _, _ = run
    s = report["settings"]
    # every field of every settings object, with the run's values
    # (Config.sequence and Config.refine are the report's own "sequence" and "refine" entries)
    assert set(s["config"]) == {f.name for f in dataclasses.fields(nssjax.Config)} - {"sequence", "refine"}
    assert set(s["config"]["nss"]) == {f.name for f in dataclasses.fields(nssjax.NSSConfig)}
    assert set(s["sequence"]) == {f.name for f in dataclasses.fields(nssjax.SequenceConfig)}
    assert s["sequence"]["cutoff_hz"] == 2.0 and s["sequence"]["fit_filled"] is False and s["fill_fit"] is None
    assert s["refine"] is None and s["run"]["fps_used"] == FPS and s["run"]["up"] == "z"
    assert set(s["run"]) >= {f.name for f in dataclasses.fields(RunOptions)} - {"config", "sequence", "refine"}
    v = report["versions"]
    assert v["nssjax"] == nssjax.__version__ and v["jax"] == jax.__version__ and v["numpy"] == np.__version__
    assert v["python"].count(".") == 2
    assert report["device"]["backend"] == jax.default_backend() and report["device"]["device_kind"]
    t = report["timings"]
    assert {"load", "sequence", "write", "total"} <= set(t) and t["total"] >= t["sequence"] > 0
    assert t["sequence_pass"]["frames"] > 0 and t["frames"]["total"] > 0


def test_report_file_is_strict_json_and_default_location(run):
    d, _, report, _, _ = run
    path = d / "out" / "report.json"

    def no_constants(name):
        raise AssertionError(f"{name} in the report")

    on_disk = json.loads(path.read_text(encoding="utf-8"), parse_constant=no_constants)
    assert on_disk == report == read_report(path)
    assert report_complete(path)


def test_write_report_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "report.json"
    write_report(path, {"format": REPORT_FORMAT, "status": "ok", "value": float("nan"), "p": tmp_path})
    before = path.read_bytes()
    assert json.loads(before) == {"format": REPORT_FORMAT, "status": "ok", "value": None, "p": str(tmp_path)}

    def fail(src, dst):
        raise OSError("disk full")

    import nssjax.io.atomic as atomic

    monkeypatch.setattr(atomic.os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_report(path, {"format": REPORT_FORMAT, "status": "failed"})
    assert path.read_bytes() == before  # the earlier report intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]  # no temporary left


def test_report_complete(tmp_path):
    out = tmp_path / "m.bvh"
    out.write_text("HIERARCHY\n")
    ok = {"format": REPORT_FORMAT, "status": "ok", "outputs": [{"path": str(out), "bytes": out.stat().st_size}]}
    path = write_report(tmp_path / "report.json", ok)
    assert report_complete(path)
    out.write_text("HIERARCHY\nROOT")  # an output changed since
    assert not report_complete(path)
    out.unlink()
    assert not report_complete(path)
    assert not report_complete(write_report(tmp_path / "f.json", {**ok, "status": "failed"}))
    assert not report_complete(tmp_path / "missing.json")
    (tmp_path / "garbage.json").write_text('{"format": ')
    assert not report_complete(tmp_path / "garbage.json")
    with pytest.raises(InvalidInputError, match="not JSON"):
        read_report(tmp_path / "garbage.json")
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(InvalidInputError, match="not an nssjax run report"):
        read_report(tmp_path / "other.json")


def test_run_file_gives_the_cli_bvh_bytes(waving, tmp_path, capsys):
    from nssjax.cli import main

    src = save_sequence(tmp_path / "wave.npz", waving, fps=FPS)
    (tmp_path / "lib").mkdir()
    (tmp_path / "cli").mkdir()
    lines = []
    report = run_file(src, [tmp_path / "lib" / "w.bvh"], RunOptions(up="y"), say=lines.append)
    assert main(["run", str(src), "-o", str(tmp_path / "cli" / "w.bvh"), "--up", "y", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert (tmp_path / "lib" / "w.bvh").read_bytes() == (tmp_path / "cli" / "w.bvh").read_bytes()
    assert report_complete(tmp_path / "lib" / "report.json") and report_complete(tmp_path / "cli" / "report.json")
    # say got the diagnostics the command prints on stderr (without its prefix); stdout has the results
    assert lines and all(f"nssjax run: {line}" in captured.err for line in lines)
    assert report["messages"] == lines
    assert "wrote " in captured.out and "report.json" in captured.out and "warning" not in captured.out


def test_failed_run_writes_a_failed_report(waving, tmp_path):
    ball = _ball(waving[0])
    src = save_sequence(tmp_path / "ball.npz", [ball, ball], fps=FPS)
    report = tmp_path / "r" / "ball.json"
    report.parent.mkdir()
    with pytest.raises(TopologyNotFoundError):
        run_file(src, [tmp_path / "ball.bvh"], RunOptions(report=report, config=nssjax.Config(sequence=NO_FIT)))
    data = read_report(report)
    assert data["status"] == "failed" and "no frame of the sequence has a posture" in data["error"]
    assert data["outputs"] == [] and data["n_frames"] == 2 and not report_complete(report)
    assert not (tmp_path / "ball.bvh").exists()


def test_check_run_before_any_work(tmp_path):
    src = save_sequence(tmp_path / "seq.npz", [nssjax.Volume(np.zeros((4, 4, 4), bool), 50.0)], fps=FPS)
    (tmp_path / "afile").write_text("x")
    cases = [
        ([tmp_path / "x.bvh"], RunOptions(figures=tmp_path / "afile"), "is a file; give a folder"),
        ([tmp_path / "x.bvh"], RunOptions(overlay=tmp_path / "ov"), "has no capture record"),
        ([tmp_path / "x.bvh"], RunOptions(report=tmp_path / "x.bvh"), "also an output"),
        ([tmp_path / "x.bvh"], RunOptions(report=tmp_path / "no" / "r.json"), "does not exist"),
        ([src], RunOptions(), "is the input file"),
        ([tmp_path / "seq.bvh", tmp_path / "a.gif"], RunOptions(), "unknown format '.gif'"),
    ]
    for outputs, options, message in cases:
        with pytest.raises(InvalidInputError, match=message):
            check_run(src, outputs, options)
    with pytest.raises(nssjax.DataNotFoundError, match="does not exist"):
        check_run(tmp_path / "none.npz", [tmp_path / "x.bvh"], RunOptions())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "seq.npz"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"fps": 0}, "fps"), ({"fps": "10"}, "fps"), ({"voxel_mm": -5.0}, "voxel_mm"), ({"cutoff_hz": -1}, "cutoff_hz"),
        ({"refine": "newton"}, "--refine"), ({"units": "inch"}, "units"), ({"up": "x"}, "up"),
        ({"channel_order": "QQQ"}, "--channel-order 'QQQ'"), ({"ghosts": "yes"}, "ghosts"),
        ({"config": {"dtype": "float64"}}, "nssjax.Config"),
    ],
)  # fmt: skip
def test_run_options_refuse_bad_values(kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        RunOptions(**kwargs)


def test_run_options_paths_and_settings():
    o = RunOptions(figures="figs", refine="gauss_newton", cutoff_hz=0, config=nssjax.Config(sequence=NO_FIT))
    from nssjax.refine import FitProblem, RefineConfig, solver_named

    assert o.figures == Path("figs") and o.refine_config().solver == solver_named("gauss_newton")
    # the report names the solver and its tolerances (not the optimistix object's internals)
    fill = RefineConfig(FitProblem(smoothness_mm=1.0), solver_named("lbfgsb", atol=1e-4), max_steps=70)
    o2 = dataclasses.replace(o, config=nssjax.Config(sequence=dataclasses.replace(NO_FIT, fit_filled=fill)))
    s = build_report(None, input=Path("missing.npz"), options=o2, error="x")["settings"]
    json.dumps(s, allow_nan=False)
    assert s["run"]["refine_solver"] == "gauss_newton"
    assert s["refine"]["solver"] == {"name": "gauss_newton", "rtol": 1e-6, "atol": 1e-6}
    assert s["refine"]["max_steps"] == 40 and s["refine"]["sampling"] == {"n_points": 384, "min_points": 20, "seed": 0}
    assert s["fill_fit"]["solver"] == {"name": "lbfgsb", "tol": 1e-4} == s["sequence"]["fit_filled"]["solver"]
    assert s["fill_fit"]["problem"]["smoothness_mm"] == 1.0 and s["fill_fit"]["max_steps"] == 70
    seq = o.sequence_config()
    assert seq.cutoff_hz == 0.0 and seq.fit_filled is False
    assert o.report_path([Path("a") / "m.bvh"]) == Path("a") / "report.json"
    assert RunOptions(report=os.fspath("r.json")).report_path([Path("m.bvh")]) == Path("r.json")


def test_build_report_without_a_motion():
    r = build_report(None, input=Path("missing.npz"), error=ValueError("boom"), timings={"total": 0.5})
    assert r["status"] == "failed" and r["error"] == "boom" and r["frames"] == [] and r["input"]["kind"] == "missing"
    json.dumps(r, allow_nan=False)


def test_the_summary_counts_frames_posed_from_their_own_posture(run):
    import dataclasses

    from nssjax.sequence import Fill

    _, _, _, motion, _ = run
    assert "with a posture of their own" not in motion.summary()  # every posed frame measured
    k = next(t for t, f in enumerate(motion.fill) if f is Fill.MEASURED)
    fill = tuple(Fill.FITTED if t == k else f for t, f in enumerate(motion.fill))
    arms = dataclasses.replace(motion, fill=fill)  # frame k: its posture kept, its arms fitted
    own = int(arms.own_posture.sum())
    assert own == sum(P is not None for P in motion.postures)
    assert f"({own} with a posture of their own, 1 of them with only the arms fitted)" in arms.summary()
