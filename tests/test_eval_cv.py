"""``experiments/eval_accuracy.py --cv`` on a tiny grid (issue 27): two procedural clips and one
randomized-proportion body at 50 mm, four frames each; the leave-one-clip-out numbers are
recomputed here from the clips' own per-value scores."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "eval_accuracy.py"


@pytest.fixture(scope="module")
def harness():
    spec = importlib.util.spec_from_file_location("eval_accuracy_cv", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cv_on_a_tiny_grid(harness, tmp_path):
    out = tmp_path / "cv.json"
    argv = ["--motions", "waving", "jumping_jacks", "--random-bodies", "1", "--voxel-mm", "50", "--fps", "5",
            "--max-frames", "4", "--cv", "--cv-grid", "tiny", "--json", str(out), "--quiet"]  # fmt: skip
    harness.main(argv)
    res = json.loads(out.read_text())
    names = [c["bvh"] for c in res["clips"]]
    assert names == ["waving", "jumping_jacks", "waving~body0"]
    assert 1100.0 <= res["clips"][2]["stature_mm"] <= 2000.0
    cv = res["cv"]["collapsed_torso"]
    assert cv["values"] == ["auto", "false"] and cv["default"] == "auto"
    for c in res["clips"]:  # the default's score is the main run's
        assert c["cv"]["collapsed_torso"]["auto"] == c["mpjpe_mm"]
    frames = {c["bvh"]: c["frames"] for c in res["clips"]}
    score = {c["bvh"]: c["cv"]["collapsed_torso"] for c in res["clips"]}

    def mean(clips, key):
        return sum(score[c][key] * frames[c] for c in clips) / sum(frames[c] for c in clips)

    held = []
    for fold in cv["folds"]:  # each held-out clip: the value best on the other two, scored on it
        rest = [n for n in names if n != fold["clip"]]
        pick = min(cv["values"], key=lambda k: (mean(rest, k), k != "auto"))  # a tie goes to the default
        assert fold["picked"] == pick
        assert fold["mpjpe_mm"] == pytest.approx(score[fold["clip"]][pick])
        held.append(score[fold["clip"]][pick] * frames[fold["clip"]])
    assert [f["clip"] for f in cv["folds"]] == names
    assert cv["held_out_mpjpe_mm"] == pytest.approx(sum(held) / sum(frames.values()))
    assert cv["in_sample_default_mpjpe_mm"] == pytest.approx(mean(names, "auto"))
    assert cv["held_out_max_clip_mpjpe_mm"] == pytest.approx(max(f["mpjpe_mm"] for f in cv["folds"]))
    assert all(0.0 < c["mpjpe_mm"] < 150.0 for c in res["clips"])  # a few voxels at 50 mm
    md = out.with_suffix(".md").read_text()
    assert "held-out MPJPE (leave-one-clip-out)" in md and "waving~body0" in md
    # the same leave-one-clip-out from the file by --collect (runs split across processes)
    again = harness.main(["--collect", str(out), "--cv", "--cv-grid", "tiny", "--md", str(tmp_path / "c.md")])
    assert again["cv"]["collapsed_torso"]["held_out_mpjpe_mm"] == pytest.approx(cv["held_out_mpjpe_mm"])


def test_cv_of_a_posture_threshold_equals_a_full_run_with_it(harness, tmp_path):
    # posture.* choices repose every frame's curve (pipeline.repose) and rerun the sequence pass: the
    # clip's score under min_arm_to_head 50 (no arm is 50 heads long: every frame's arms unseen, fitted)
    # must be what run_sequence gives with that PostureConfig from the start
    import nssjax
    import nssjax.synth as S
    from nssjax.kinematics.settings import PostureConfig

    out = tmp_path / "cvp.json"
    argv = ["--motions", "waving", "--voxel-mm", "50", "--fps", "5", "--max-frames", "4",
            "--cv", "--cv-grid", "posture_tiny", "--json", str(out), "--quiet"]  # fmt: skip
    harness.main(argv)
    clip = json.loads(out.read_text())["clips"][0]
    scores = clip["cv"]["posture.min_arm_to_head"]
    assert scores["1.0"] == clip["mpjpe_mm"]  # the default: the main run
    seq, _ = harness.synthesize(S.PROCEDURAL_MOTIONS["waving"](n_frames=4, fps=5.0), "capsules", 50.0, None)
    cfg = nssjax.Config(posture=PostureConfig(min_arm_to_head=50.0))
    full = nssjax.run_sequence(seq.volumes, cfg, fps=5.0)
    assert not any(P.arms_seen for P in full.postures if P is not None)
    assert scores["50.0"] == pytest.approx(harness._mpjpe(full.joints, seq.joints), abs=1e-9)
    assert scores["50.0"] != pytest.approx(scores["1.0"], abs=0.5)
