"""experiments/sweep_cutoff.py: filtering an unfiltered sequence pass afterwards is the sequence
pass at that cutoff, and the script's JSON carries every cutoff per clip."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

import nssjax
import nssjax.synth as S

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "sweep_cutoff.py"


def _script():
    spec = importlib.util.spec_from_file_location("sweep_cutoff", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_filtering_afterwards_is_the_sequence_pass_at_that_cutoff(tmp_path):
    mod = _script()
    seq = S.synthesize(S.waving(n_frames=16), 50.0)
    vols = [f.volume for f in seq.frames]
    raw = nssjax.run_sequence(
        vols, fps=seq.fps, config=nssjax.Config(sequence=nssjax.SequenceConfig(cutoff_hz=0, fit_filled=False))
    )
    at3 = nssjax.run_sequence(
        vols, fps=seq.fps, config=nssjax.Config(sequence=nssjax.SequenceConfig(cutoff_hz=3.0, fit_filled=False))
    )
    assert raw.cutoff_hz is None and at3.cutoff_hz == 3.0
    got = mod.filtered_joints(raw, seq.fps, 3.0, nssjax.SequenceConfig().order)
    np.testing.assert_allclose(got, at3.joints, atol=1e-6)
    assert np.abs(got - raw.joints).max() > 1.0  # the filter moved the joints (mm)

    out = tmp_path / "cut.json"
    argv = ["--motions", "waving", "--voxel-mm", "50", "--max-frames", "16", "--cutoffs", "0", "3", "--json", str(out)]
    assert mod.main(argv) == 0
    res = json.loads(out.read_text())
    (clip,) = res["clips"]
    assert clip["bvh"] == "waving" and clip["frames"] == 16 and set(clip["cutoffs"]) == {"0", "3"}
    for c in ("0", "3"):
        assert 0.0 < clip["cutoffs"][c]["mpjpe_mm"] < 150.0 and clip["cutoffs"][c]["jitter_ratio"] > 0
        assert res["summary"][c]["mpjpe_mm"] == clip["cutoffs"][c]["mpjpe_mm"]  # one clip: its own summary
    assert clip["cutoffs"]["0"]["jitter_ratio"] > clip["cutoffs"]["3"]["jitter_ratio"]  # filtering smooths
    assert "| **all** |" in out.with_suffix(".md").read_text()
