"""One command-line convention for every ``nssjax`` subcommand: ``-o/--out``, ``--quiet``, help text
on every option, exit status 0 (done) / 1 (a failure nssjax explains) / 2 (bad usage) / 130
(interrupted), results on stdout and diagnostics on stderr, ``python -m nssjax``.

Cheap by design: the failures stop before any heavy work, and the real runs are small (synth of two
frames, a one-frame capture of a 2-camera rig at 100 mm, a 0.1 s simulation, a calibration from
known intrinsics, config); ``run`` and ``demo`` have their real runs in test_cli.py."""

from __future__ import annotations

import argparse
import subprocess
import sys

import cv2
import numpy as np
import pytest

import nssjax.cli as cli
from nssjax.cli import build_parser, main

COMMANDS = ["synth", "run", "demo", "capture", "simulate", "batch", "calibrate", "config"]


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_command_is_registered():
    assert sorted(_subparsers()) == sorted(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_and_quiet(command):
    p = _subparsers()[command]
    missing = [a.dest for a in p._actions if not isinstance(a, argparse._HelpAction) and not (a.help or "").strip()]
    assert not missing, f"nssjax {command}: options without help: {missing}"
    assert "--quiet" in {o for a in p._actions for o in a.option_strings}


@pytest.mark.parametrize(
    "command",
    COMMANDS,
)
def test_every_command_takes_o_and_out(command):
    p = _subparsers()[command]
    action = next((a for a in p._actions if "-o" in a.option_strings), None)
    assert action is not None and "--out" in action.option_strings, f"nssjax {command} has no -o/--out"


@pytest.mark.parametrize(
    "command",
    ["capture", "simulate", "batch", "run"],
)
def test_commands_with_settings_take_config(command):
    assert "--config" in {o for a in _subparsers()[command]._actions for o in a.option_strings}


# argv per command that parses but fails before any work, with what the message says
EXPLAINED_FAILURES = {
    "synth": (["synth", "--voxel-mm", "0", "-o", "{tmp}"], "--voxel-mm"),
    "run": (["run", "{tmp}/none.npz", "-o", "{tmp}/x.bvh"], "does not exist"),
    "demo": (["demo", "--motions", "dancing", "-o", "{tmp}/demo"], "unknown motions"),
    "capture": (["capture", "{tmp}/rig.toml", "{tmp}/v0", "-o", "{tmp}/v.npz"], "does not exist"),
    "simulate": (["simulate", "{tmp}/none.bvh", "-o", "{tmp}/sim"], "does not exist"),
    "batch": (["batch", "{tmp}/none.npz", "--out-dir", "{tmp}/b", "--jobs", "0"], "--jobs"),  # no Dask started
    "calibrate": (["calibrate", "--board-size", "9", "6", "--square-mm", "30", "--intrinsics", "{tmp}/nothing",
                   "-o", "{tmp}/c.toml"], "does not exist"),
    "config": (["config", "--check", "{tmp}/none.toml"], "does not exist"),
}  # fmt: skip


def _argv(command, tmp_path):
    argv, words = EXPLAINED_FAILURES[command]
    return [a.format(tmp=tmp_path) for a in argv], words


@pytest.mark.parametrize("command", COMMANDS)
def test_exit_codes_1_2_and_130(command, tmp_path, capsys, monkeypatch):
    argv, words = _argv(command, tmp_path)
    assert main(argv) == 1  # a failure nssjax explains, on stderr, with the command's name
    captured = capsys.readouterr()
    assert f"nssjax {command}" in captured.err and words in captured.err, captured.err
    assert captured.out == "" and "Traceback" not in captured.err
    assert main([*argv, "--no-such-option"]) == 2  # bad usage: argparse's message
    captured = capsys.readouterr()
    assert "unrecognized arguments" in captured.err and captured.out == ""
    assert main([command, "--help"]) == 0 and capsys.readouterr().out.startswith("usage: nssjax " + command)

    def interrupted(args):
        raise KeyboardInterrupt

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sub.choices[command].set_defaults(func=interrupted)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    assert main(argv) == 130
    assert "interrupted" in capsys.readouterr().err


def test_no_command_is_a_usage_error(capsys):
    assert main([]) == 2
    assert "usage: nssjax" in capsys.readouterr().err


def _quiet_success(argv, capsys):
    """Run ``argv`` with --quiet: exit 0, nothing on stderr, the results on stdout."""
    assert main([*argv, "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "", captured.err
    return captured.out.splitlines()


def test_synth_and_config_quiet_print_results_only(tmp_path, capsys):
    out = _quiet_success(["synth", "--motion", "walking", "--frames", "2", "--voxel-mm", "100", "-o",
                          str(tmp_path / "s")], capsys)  # fmt: skip
    assert len(out) == 2 and out[0].startswith("walking: 2 frames") and out[1].startswith("wrote ")
    assert (tmp_path / "s" / "walking_volumes.npz").exists()
    text = "\n".join(_quiet_success(["config"], capsys))
    assert "[pipeline.nss]" in text
    (tmp_path / "c.toml").write_text(text + "\n")
    assert _quiet_success(["config", "--check", str(tmp_path / "c.toml")], capsys) == []
    (tmp_path / "c.toml").write_text("[capture]\nvoxel = 3\n")
    assert main(["config", "--check", str(tmp_path / "c.toml")]) == 1
    assert "unknown key 'voxel'" in capsys.readouterr().err


def test_capture_quiet_and_config_file(tmp_path, capsys):
    """A one-frame capture of a 2-camera rig from mask folders: the result line on stdout only; the
    voxel size from a --config file, and the command line over it."""
    from nssjax.capture import write_toml_rig
    from nssjax.io import load_sequence
    from nssjax.synth import body_capsules, waving
    from nssjax.synth.cameras import render_silhouettes, three_sided_rig

    bounds = ((-1200.0, -1200.0, 0.0), (1200.0, 1200.0, 2000.0))
    rig = three_sided_rig(2, bounds=bounds)
    sil = render_silhouettes(rig, body_capsules(waving(2).joints[0]))
    rig_path = write_toml_rig(tmp_path / "rig.toml", rig)
    folders = []
    for c in range(2):
        d = tmp_path / f"m{c}"
        d.mkdir()
        assert cv2.imwrite(str(d / "0.png"), sil[c].astype(np.uint8) * 255)
        folders.append(str(d))
    (tmp_path / "s.toml").write_text("[capture]\nvoxel_mm = 100.0\n")
    argv = ["capture", str(rig_path), *folders, "--masks", *folders, "--bounds", *map(str, [*bounds[0], *bounds[1]]),
            "--fps", "10", "--config", str(tmp_path / "s.toml")]  # fmt: skip
    out = _quiet_success([*argv, "-o", str(tmp_path / "a.npz")], capsys)
    assert len(out) == 1 and out[0].startswith(f"wrote {tmp_path / 'a.npz'}: 1 frames") and "100 mm" in out[0]
    assert load_sequence(tmp_path / "a.npz")[0].voxel_size == pytest.approx(100.0)
    out = _quiet_success([*argv, "--voxel-mm", "120", "--out", str(tmp_path / "b.npz")], capsys)
    assert load_sequence(tmp_path / "b.npz")[0].voxel_size == pytest.approx(120.0) and "120 mm" in out[0]
    # a bad value in the file names the file and the table; on the command line, the option
    (tmp_path / "s.toml").write_text("[capture]\nvoxel_mm = -1.0\n")
    assert main([*argv, "-o", str(tmp_path / "c.npz")]) == 1
    assert "s.toml: [capture] voxel_mm must be a positive number" in capsys.readouterr().err
    assert main([*argv[:-2], "--voxel-mm", "-5", "-o", str(tmp_path / "c.npz")]) == 1
    assert "--voxel-mm must be a positive number" in capsys.readouterr().err


def test_simulate_quiet_with_config(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from nssjax.io.bvh import write_bvh
    from nssjax.sim import joint_motion_bvh
    from nssjax.synth import waving

    src = write_bvh(tmp_path / "wave.bvh", joint_motion_bvh(waving(n_frames=5, fps=10.0))) or tmp_path / "wave.bvh"
    (tmp_path / "s.toml").write_text("[simulate]\ntimestep = 0.0025\n")
    out = _quiet_success(["simulate", str(src), "--upper-body", "--seconds", "0.2", "--no-plot", "--config",
                          str(tmp_path / "s.toml"), "-o", str(tmp_path / "sim")], capsys)  # fmt: skip
    assert out[-1].startswith("wrote ") and any("stable" in line for line in out)
    with np.load(tmp_path / "sim" / "trajectory.npz") as z:
        assert z["angles"].shape[0] == 81  # 0.2 s at the file's 2.5 ms step (the default 2 ms: 101)


def test_python_m_nssjax():
    proc = subprocess.run([sys.executable, "-m", "nssjax", "config", "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("# nssjax settings") and proc.stderr == ""
    proc = subprocess.run([sys.executable, "-m", "nssjax", "synth", "--bogus"], capture_output=True, text=True)
    assert proc.returncode == 2 and "unrecognized arguments" in proc.stderr
