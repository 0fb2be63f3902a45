"""nssjax batch (nssjax.batch.run_many) on an in-process Dask cluster of two workers: the same BVH
files, byte for byte, as one run_file per sequence; finished items skipped on a second run; a bad
input among good ones recorded in its folder while the good ones are written."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

import nssjax.synth as S
from nssjax.io import save_sequence
from nssjax.io.report import read_report, report_complete
from nssjax.runner import RunOptions, run_file

distributed = pytest.importorskip("distributed")  # the batch extra: nssjax[batch]

from nssjax import batch as B  # noqa: E402

MOTIONS = {"walk": S.walking, "wave": S.waving, "jacks": S.jumping_jacks}


@pytest.fixture(scope="module")
def sequences(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("inputs")
    out = {}
    for name, make in MOTIONS.items():
        seq = S.synthesize(make(n_frames=4), 50.0)
        out[name] = save_sequence(d / f"{name}.npz", seq.volumes, fps=seq.fps)
    return out


@pytest.fixture(scope="module")
def reference(sequences, tmp_path_factory) -> dict[str, dict[str, bytes]]:
    """Each sequence through run_file alone (nssjax run's body): the bytes of its BVH and TRC."""
    d = tmp_path_factory.mktemp("reference")
    out = {}
    for name, path in sequences.items():
        files = [d / name / f"{name}.bvh", d / name / f"{name}.trc"]
        files[0].parent.mkdir()
        run_file(path, files, RunOptions())
        out[name] = {f.suffix: f.read_bytes() for f in files}
    return out


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as c:  # fmt: skip
        yield c


def test_run_many_writes_what_run_file_writes_skips_finished_items_and_records_failures(
    sequences, reference, client, tmp_path
):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"this is not a volume file")
    missing = tmp_path / "missing.npz"
    inputs = [sequences["walk"], bad, sequences["wave"], missing, sequences["jacks"]]
    out = tmp_path / "batch"
    lines: list[str] = []
    first = B.run_many(inputs, out, client=client, say=lines.append)

    assert [r.name for r in first.items] == ["walk", "broken", "wave", "missing", "jacks"]
    assert [r.status for r in first.items] == ["ok", "failed", "ok", "failed", "ok"]
    assert {r.name for r in first.failures} == {"broken", "missing"} and not first.ok
    for name, files in reference.items():
        folder = out / name
        assert (folder / f"{name}.bvh").read_bytes() == files[".bvh"]  # byte for byte
        assert (folder / f"{name}.trc").read_bytes() == files[".trc"]
        assert report_complete(folder / "report.json")
        rep = read_report(folder / "report.json")
        row = next(r for r in first.items if r.name == name)
        assert row.frames == rep["n_frames"] == 4
        assert row.measured == rep["counts"].get("measured", 0) and row.filled == 4 - row.measured
    # the failures: an error report in each one's folder, naming the problem
    broken = read_report(out / "broken" / "report.json")
    assert broken["status"] == "failed" and "broken.npz" in broken["error"]
    assert "does not exist" in read_report(out / "missing" / "report.json")["error"]
    assert not report_complete(out / "broken" / "report.json")
    assert any(line.startswith("broken: failed") for line in lines)
    table = first.table()
    assert "walk" in table and "failed" in table and "3 done, 0 skipped" in table

    # a second run: the finished items are skipped (their files untouched), the failed ones tried again
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/*") if p.parent.name in reference}
    second = B.run_many(inputs, out, client=client)
    assert [r.status for r in second.items] == ["skipped", "failed", "skipped", "failed", "skipped"]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    walk = second.items[0]
    assert (walk.frames, walk.measured, walk.filled) == (first.items[0].frames, first.items[0].measured,
                                                         first.items[0].filled)  # fmt: skip
    # a task that finds its item finished (another worker did it) skips it too
    item = B.find_items([sequences["walk"]], out)[0]
    assert B.run_item(item).status == "skipped"


def test_an_item_whose_output_was_removed_runs_again(sequences, reference, client, tmp_path):
    out = tmp_path / "batch"
    B.run_many([sequences["jacks"]], out, client=client, formats=["bvh"])
    (out / "jacks" / "jacks.bvh").unlink()
    again = B.run_many([sequences["jacks"]], out, client=client, formats=["bvh"])
    assert again.items[0].status == "ok"
    assert (out / "jacks" / "jacks.bvh").read_bytes() == reference["jacks"][".bvh"]
    assert not (out / "jacks" / "jacks.trc").exists()


def test_items_run_largest_input_first(sequences, tmp_path):
    """One worker takes the items in the order of their inputs' size, largest first, whatever the
    order they were given in (longest-processing-time first: the batch does not end on a big item)."""
    smallest_first = sorted(sequences.values(), key=lambda p: p.stat().st_size)
    sizes = [p.stat().st_size for p in smallest_first]
    assert len(set(sizes)) == len(sizes)  # the order is decided by size alone
    items = B.find_items(smallest_first, tmp_path / "batch")
    assert [B.input_bytes(it) for it in items] == sizes
    lines: list[str] = []
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster, distributed.Client(cluster) as c:  # fmt: skip
        B.run_many(smallest_first, tmp_path / "batch", client=c, formats=["bvh"], say=lines.append)
    assert [line.split(":")[0] for line in lines] == [p.stem for p in reversed(smallest_first)]
    assert B.input_bytes(B.find_items([tmp_path / "nowhere.npz"], tmp_path / "b")[0]) == 0


def test_the_command_line_lists_failures_and_exits_1(sequences, client, tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="nssjax")
    B.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "cli"
    argv = ["batch", str(sequences["wave"]), str(tmp_path / "nothing.npz"), "--out-dir", str(out), "--quiet",
            "--formats", "bvh", "--scheduler", client.scheduler.address]  # fmt: skip
    args = parser.parse_args(argv)
    assert args.func(args) == 1
    captured = capsys.readouterr()
    assert "1 item(s) failed" in captured.err and "nothing" in captured.err
    assert "wave" in captured.out and "1 done" in captured.out
    assert json.loads((out / "wave" / "report.json").read_text())["status"] == "ok"


def test_items_are_named_apart_and_bad_arguments_are_refused(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    items = B.find_items([tmp_path / "a" / "walk.npz", tmp_path / "b" / "walk.npz", tmp_path / "run.npz"], tmp_path)
    assert [i.name for i in items] == ["a_walk", "b_walk", "run"]
    assert [i.folder for i in items] == [tmp_path / "a_walk", tmp_path / "b_walk", tmp_path / "run"]
    from nssjax.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="twice"):
        B.find_items([tmp_path / "x.npz", tmp_path / "x.npz"], tmp_path)
    with pytest.raises(InvalidInputError, match="no input"):
        B.run_many([], tmp_path)
    with pytest.raises(InvalidInputError, match="formats"):
        B.run_many([tmp_path / "x.npz"], tmp_path, formats=["bvh", "xyz"])
    with pytest.raises(InvalidInputError, match="jobs"):
        B.run_many([tmp_path / "x.npz"], tmp_path, jobs=0)
    with pytest.raises(InvalidInputError, match="capture-frames"):
        B.CaptureOptions(frames="a:b")


def test_a_recording_folder_is_found_with_its_calibration_videos_and_masks(tmp_path):
    rec = tmp_path / "session1"
    (rec / "calibration").mkdir(parents=True)
    (rec / "videos").mkdir()
    (rec / "calibration" / "Calib.toml").write_text("")
    (rec / "calibration" / "Calib.qca.txt").write_text("")  # the same calibration in Qualisys' format
    for i in (10, 2, 1):
        (rec / "videos" / f"cam{i}.mp4").write_bytes(b"")
        (rec / "masks_pose" / f"cam{i}").mkdir(parents=True)
    assert B.find_items([rec], tmp_path / "out")[0].kind == "recording"
    assert B._rig_file(rec) == rec / "calibration" / "Calib.toml"
    assert [p.name for p in B._videos(rec)] == ["cam1.mp4", "cam2.mp4", "cam10.mp4"]  # natural order
    assert [p.name for p in B._mask_folders(rec, 3)] == ["cam1", "cam2", "cam10"]
    (rec / "calibration" / "Other.toml").write_text("")
    from nssjax.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="2 calibration files"):
        B._rig_file(rec)
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "f1.npz").write_bytes(b"")
    assert [i.kind for i in B.find_items([frames, tmp_path / "none.txt"], tmp_path / "out")] == ["frames", None]
