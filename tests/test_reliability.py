"""Damaged and odd inputs end in nssjax's own error (issue 28's probe): damaged volume files,
stored frame rates that are no capture rate, settings of the wrong type, frame folders in
natural order."""

from __future__ import annotations

import threading
import zipfile

import numpy as np
import pytest

import nssjax
from nssjax.cli import _load_frames
from nssjax.errors import InvalidInputError
from nssjax.io import load_sequence, save_sequence, sequence_fps
from nssjax.types import Volume


def _vol(n=6, voxel=50.0) -> Volume:
    occ = np.zeros((n, n, n), bool)
    occ[1:-1, 1:-1, 1:-1] = True
    return Volume(occ, voxel)


def test_damaged_volume_files(tmp_path):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")  # what an interrupted copy leaves
    with pytest.raises(InvalidInputError, match="not a readable NumPy file"):
        load_sequence(empty)
    good = save_sequence(tmp_path / "good.npz", [_vol()], fps=10.0)
    # a corrupt deflate stream: the member's compressed bytes overwritten
    raw = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as z:
        info = z.getinfo("occupancy.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    raw[start + 2 : start + 40] = bytes(38)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(InvalidInputError, match="bad.npz"):
        load_sequence(bad)
    # a damaged compression-method field (found by experiments/fuzz.py: zipfile's NotImplementedError)
    raw = bytearray(good.read_bytes())
    for k in range(len(raw) - 4):  # every central directory entry says method 99, which zipfile does not support
        if raw[k : k + 4] == b"PK\x01\x02":
            raw[k + 10] = 0x63
    method = tmp_path / "method.npz"
    method.write_bytes(bytes(raw))
    with pytest.raises(InvalidInputError, match="method.npz"):
        load_sequence(method)
    # an .npy header that declares a huge shape
    huge = tmp_path / "huge.npy"
    header = "{'descr': '|b1', 'fortran_order': False, 'shape': (100000, 100000, 100000), }"
    header += " " * (118 - len(header)) + "\n"
    huge.write_bytes(b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode() + b"\x00" * 64)
    with pytest.raises(InvalidInputError, match="huge.npy"):
        load_sequence(huge)


@pytest.mark.parametrize("fps", [np.nan, -5.0, 0.0, 1e-300, 1e9, np.array([10.0, 20.0]), np.array("ten")])
def test_a_stored_fps_that_is_no_capture_rate_is_refused(tmp_path, fps):
    p = tmp_path / "seq.npz"
    occ = _vol().occupancy
    np.savez_compressed(p, occupancy=occ[None], voxel_size=np.full(3, 50.0), origin=np.zeros(3), fps=fps)
    with pytest.raises(InvalidInputError, match="stored fps"):
        sequence_fps(p)


def test_a_plausible_stored_fps_is_read(tmp_path):
    p = save_sequence(tmp_path / "seq.npz", [_vol()], fps=59.94)
    assert sequence_fps(p) == pytest.approx(59.94)


def test_settings_of_the_wrong_type_are_refused():
    v = _vol()
    with pytest.raises(InvalidInputError, match="config must be an nssjax.Config"):
        nssjax.run(v, config="fast", throw=False)
    with pytest.raises(InvalidInputError, match="config must be an nssjax.Config"):
        nssjax.run_sequence([v], config="fast", fps=10.0)
    with pytest.raises(InvalidInputError, match="Config.sequence must be an nssjax.SequenceConfig"):
        nssjax.Config(sequence={"cutoff_hz": 3})


def test_frame_folders_run_in_natural_order(tmp_path):
    for i, n in ((1, 5), (2, 6), (10, 7)):  # a grid size per frame tells the order
        save_sequence(tmp_path / f"frame{i}.npz", [_vol(n)])
    vols, fps = _load_frames(tmp_path, None)
    assert [v.shape[0] for v in vols] == [5, 6, 7] and fps is None


def _cli(*argv) -> tuple[int, str]:
    import contextlib
    import io

    from nssjax.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main([str(a) for a in argv])
    return rc, err.getvalue()


def test_run_options_checked_before_any_work(tmp_path):
    src = save_sequence(tmp_path / "seq.npz", [_vol()], fps=10.0)
    (tmp_path / "afile").write_text("x")
    for argv, message in [
        (["-o", tmp_path / "x.bvh", "--channel-order", "QQQ"], "--channel-order 'QQQ'"),
        (["-o", tmp_path / "x.bvh", "--figures", tmp_path / "afile"], "is a file; give a folder"),
        (["-o", tmp_path / ("m" * 250 + ".bvh")], "too long for the file system"),
    ]:
        rc, err = _cli("run", src, *argv, "--quiet")
        assert rc == 1 and message in err, err
        assert "nssjax run:" in err and "frames at" not in err  # nothing ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "seq.npz"]


def test_synth_and_simulate_refuse_impossible_numbers(tmp_path):
    rc, err = _cli("synth", "--height-mm", -1, "--out", tmp_path / "s")
    assert rc == 1 and "--height-mm must be a body height" in err
    bvh = tmp_path / "a.bvh"
    bvh.write_text("HIERARCHY\n")
    for seconds in (-1, 0):
        rc, err = _cli("simulate", bvh, "--seconds", seconds, "--out", tmp_path / "sim")
        assert rc == 1 and "--seconds must be a positive number" in err
    assert not (tmp_path / "s").exists() and not (tmp_path / "sim").exists()


def test_a_degenerate_frame_on_the_curve_leaves_the_frame_to_the_sequence(monkeypatch):
    """A posture that raises InvalidInputError (a degenerate body frame) gives a result without a
    posture and the reason, not FAILED and not an exception with throw=True."""
    import nssjax.pipeline as PL
    import nssjax.synth as S

    def broken(*_args, **_kwargs):
        raise InvalidInputError("frame_from_z_axis: the z axis has zero length")

    monkeypatch.setattr(PL, "_posture", broken)
    res = nssjax.run(S.demo_volume(50.0), throw=True)
    assert res.ok and res.posture is None and "zero length" in res.posture_error


def test_a_volume_of_no_person_s_size_is_flagged():
    import nssjax.synth as S
    from nssjax.sequence.steps import size_warnings as _size_warnings

    v = S.demo_volume(50.0)
    assert _size_warnings([v, v]) == []
    metres = Volume(v.occupancy, 0.05)  # the voxel size in metres, given as mm
    (w,) = _size_warnings([metres])
    assert "is the voxel size in mm?" in w
    assert "2 voxel sizes" in _size_warnings([v, Volume(v.occupancy, 25.0)])[0]


def _chain_bvh(depth: int, frames: str = "1", frame_time: str = "0.1") -> str:
    root = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", root]
    for i in range(1, depth):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 0 10", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 0 10", "}"] + ["}"] * depth
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {frame_time}", " ".join(["0"] * (3 + 3 * depth))]
    return "\n".join(lines) + "\n"


def test_a_1500_deep_joint_chain_parses_and_writes(tmp_path):
    """The parser and the writer walk the hierarchy with a stack: no RecursionError."""
    from nssjax.io.bvh import format_bvh, parse_bvh

    bvh = parse_bvh(_chain_bvh(1500))
    assert len(bvh.joints) == 1500 and bvh.joints[-1].parent == 1498 and bvh.joints[-1].end_site == (0.0, 0.0, 10.0)
    again = parse_bvh(format_bvh(bvh))
    assert again.names == bvh.names and np.array_equal(again.parents, bvh.parents)


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    from nssjax.io.bvh import parse_bvh, read_bvh

    p = tmp_path / "bom.bvh"
    p.write_bytes(b"\xef\xbb\xbf" + _chain_bvh(3).encode())
    assert read_bvh(p).names == ["j0", "j1", "j2"]
    assert parse_bvh("\ufeff" + _chain_bvh(3)).names == ["j0", "j1", "j2"]
    with pytest.raises(nssjax.BVHParseError, match="invisible characters"):  # a zero-width space stays refused
        parse_bvh("\u200b" + _chain_bvh(3))


@pytest.mark.parametrize(
    ("frames", "frame_time", "message"),
    [
        ("1", "1e9", "no capture rate"),
        ("1000000000000", "0.01", "longer than 86400 s"),
        ("800000000", "0.0001", "file ends after 1 of the 800000000 frames"),
    ],
)
def test_a_huge_frame_time_or_count_is_refused_before_allocating(frames, frame_time, message):
    from nssjax.io.bvh import parse_bvh

    with pytest.raises(nssjax.BVHParseError, match=message):
        parse_bvh(_chain_bvh(3, frames, frame_time))


def test_run_sequence_throw_false_returns_the_failure():
    from nssjax.sequence import SequenceFailure

    blob = _vol(8)  # no limbs in any frame: no model to build
    with pytest.raises(nssjax.TopologyNotFoundError):
        nssjax.run_sequence([blob, blob], fps=10.0)
    out = nssjax.run_sequence([blob, blob], fps=10.0, throw=False)
    assert isinstance(out, SequenceFailure) and not out.ok and out.n_frames == 2
    assert "TopologyNotFoundError" in out.error and all("NO_LIMBS" in r for r in out.reasons)
    assert [r.status.name for r in out.results] == ["NO_LIMBS", "NO_LIMBS"]
    with pytest.raises(InvalidInputError, match="frame 1 is a str"):  # a wrong argument raises in both modes
        nssjax.run_sequence([blob, "x"], fps=10.0, throw=False)


def test_a_grid_above_the_limit_is_refused_with_its_extent(monkeypatch):
    from nssjax.capture import CarvingLUT, VoxelGrid
    from nssjax.synth import grid_for_bounds

    with pytest.raises(InvalidInputError, match=r"1105 x 1105 x 1105 voxels \(5.525e\+04 .* mm at 50 mm voxels\)"):
        grid_for_bounds(np.array([[0.0, 0, 0], [55e3, 55e3, 55e3]]), 50.0)  # a body scaled to 55 m
    monkeypatch.setenv("NSSJAX_MAX_GRID_BYTES", "1e6")
    with pytest.raises(InvalidInputError, match="the carving grid of 200 x 200 x 200 voxels"):
        CarvingLUT.build(nssjax.synth.ring_rig(np.zeros(3), 4), VoxelGrid((200, 200, 200), 10.0, np.zeros(3)))
    monkeypatch.setenv("NSSJAX_MAX_GRID_BYTES", "1e12")
    assert grid_for_bounds(np.array([[0.0, 0, 0], [55e3, 55e3, 55e3]]), 50.0).shape == (1105, 1105, 1105)


@pytest.mark.parametrize("target", ["/proc/x.bvh", "/sys/x.bvh", "/dev/null"])
def test_an_output_where_no_file_can_be_made_is_refused(target):
    from nssjax.io.atomic import check_output_path

    with pytest.raises(InvalidInputError, match="cannot write|not a regular file"):
        check_output_path(target)


def test_an_interrupt_that_was_swallowed_still_stops_the_writes(tmp_path):
    """A SIGINT that lands where Python ignores exceptions (a JAX garbage-collector callback; the
    fuzz campaign's interrupt family) must not let the run write its outputs afterwards."""
    import os
    import signal

    from nssjax.io.atomic import atomic_open, interrupt_guard

    with interrupt_guard():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            signal.pthread_kill(threading.main_thread().ident, 0)  # let the handler run here
        except KeyboardInterrupt:
            pass  # swallowed, as a callback whose exceptions are ignored would
        with pytest.raises(KeyboardInterrupt), atomic_open(tmp_path / "x.bvh") as f:
            f.write("HIERARCHY\n")
    assert list(tmp_path.iterdir()) == []
    with atomic_open(tmp_path / "y.bvh") as f:  # outside the guard: writes as before
        f.write("x")
    assert (tmp_path / "y.bvh").read_text() == "x"


@pytest.mark.parametrize(("key", "value"), [("origin", np.array("o")), ("voxel_size", np.array(["50"]))])
def test_a_stored_grid_that_is_not_numbers_is_refused(tmp_path, key, value):
    """Found by experiments/fuzz.py: an origin stored as a string gave a raw ValueError."""
    arrays = {"occupancy": np.ones((2, 3, 3, 3), bool), "voxel_size": np.full(3, 50.0), "origin": np.zeros(3)}
    arrays[key] = value
    np.savez(tmp_path / "odd.npz", **arrays)
    with pytest.raises(InvalidInputError, match=f"odd.npz: the {key.replace('_', ' ')} is not numbers"):
        load_sequence(tmp_path / "odd.npz")


def test_a_stored_origin_of_the_wrong_length_is_refused(tmp_path):
    """Found by experiments/fuzz.py: an origin of 2 numbers gave a raw broadcasting ValueError."""
    occ = np.ones((2, 3, 3, 3), bool)
    np.savez(tmp_path / "odd.npz", occupancy=occ, voxel_size=np.full(3, 50.0), origin=np.zeros(2))
    with pytest.raises(InvalidInputError, match=r"origin has shape \(2,\), expected \(3,\) or \(T, 3\)"):
        load_sequence(tmp_path / "odd.npz")
    np.savez(tmp_path / "one.npz", occupancy=occ, voxel_size=np.full(3, 50.0), origin=np.array(7.0))
    assert [v.origin.tolist() for v in load_sequence(tmp_path / "one.npz")] == [[7.0] * 3] * 2


def test_ctrl_c_while_the_command_starts_is_not_lost(tmp_path):
    """A SIGINT while ``python -m nssjax`` imports JAX used to land in JAX's garbage-collector
    callback (Python ignores it: the run went on and wrote its output, exit 0) or to end in a raw
    traceback (experiments/fuzz.py). Now it is remembered and the command exits 130 before any
    work; importing nssjax in a program installs no handler."""
    import signal
    import subprocess
    import sys

    import nssjax.synth as S
    from nssjax.io import save_sequence

    # importing nssjax leaves the SIGINT handler as it was (compared within one process: a test run
    # started in the background from a script inherits SIG_IGN, not Python's default handler)
    check = (
        "import signal; h = signal.getsignal(signal.SIGINT); import nssjax; "
        "assert signal.getsignal(signal.SIGINT) is h"
    )
    subprocess.run([sys.executable, "-c", check], check=True, timeout=120)
    src = save_sequence(tmp_path / "in.npz", [S.demo_volume(50.0)], fps=10.0)
    out = tmp_path / "x.bvh"
    p = subprocess.Popen(
        [sys.executable, "-m", "nssjax", "run", str(src), "-o", str(out), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        p.wait(timeout=0.5)  # still importing
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    text = err.decode()
    if p.returncode == 0:  # a machine fast enough to finish in 0.5 s: nothing to test
        pytest.skip("the run ended before the interrupt")
    assert p.returncode == 130, text
    assert "interrupted" in text and "Traceback" not in text and not out.exists()
