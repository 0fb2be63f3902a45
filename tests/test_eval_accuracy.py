"""experiments/eval_accuracy.py end to end on a short procedural clip at 50 mm: direct
voxelization and a 4-camera rig, the JSON's keys and ranges, an unmappable BVH skipped."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "eval_accuracy.py"
REQUIRED = (
    "bvh", "frames", "separable_fraction", "topology_success", "topology_success_separable", "posture_coverage",
    "mpjpe_mm", "bone_dir_err_deg_median", "bone_length_cv", "jitter_ratio", "sec_per_frame",
)  # fmt: skip

COMMITTED_MPJPE_MM = {0: 47.54, 4: 49.10}
"""``--motions waving --voxel-mm 50 --max-frames 8`` directly voxelized and through 4 cameras."""

UNMAPPABLE = """HIERARCHY
ROOT Foo
{
 OFFSET 0 0 0
 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
 JOINT Bar
 {
  OFFSET 0 10 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  End Site
  {
   OFFSET 0 10 0
  }
 }
}
MOTION
Frames: 2
Frame Time: 0.1
0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0
"""


@pytest.fixture(scope="module")
def harness():
    spec = importlib.util.spec_from_file_location("eval_accuracy", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("cameras", [0, 4])
def test_harness_on_waving(harness, tmp_path, cameras):
    bad = tmp_path / "unmappable.bvh"
    bad.write_text(UNMAPPABLE)
    out = tmp_path / "acc.json"
    argv = ["--bvh", str(bad), "--motions", "waving", "--voxel-mm", "50", "--body", "capsules",
            "--cameras", str(cameras), "--fps", "10", "--max-frames", "8", "--json", str(out), "--quiet"]  # fmt: skip
    harness.main(argv)
    res = json.loads(out.read_text())
    assert out.with_suffix(".md").is_file()
    assert [s["bvh"] for s in res["skipped"]] == ["unmappable"]
    assert "cannot map joints" in res["skipped"][0]["reason"]
    (clip,) = res["clips"]
    for key in REQUIRED:
        assert key in clip and key in res["summary"] or key == "bvh", key
    assert clip["bvh"] == "waving" and clip["frames"] == 8
    for key in ("separable_fraction", "topology_success", "topology_success_separable", "posture_coverage"):
        assert 0.0 <= clip[key] <= 1.0
    # waving keeps its arms off the body: separable, and NSS finds the five limbs
    assert clip["separable_fraction"] == 1.0 and clip["posture_coverage"] == 1.0
    assert clip["topology_success_separable"] >= 0.75
    assert 0.0 < clip["mpjpe_mm"] < (100.0 if cameras == 0 else 150.0)  # a few voxels at 50 mm
    # the committed numbers of this run (the same before and after issue 21's redesign, a2dd86a and
    # its merge, experiments/results/refactor_equivalence.md); 0.5 mm leaves room for float32 rounding
    # on another machine, not for a change of behaviour (a changed pose moves a joint by a voxel)
    assert abs(clip["mpjpe_mm"] - COMMITTED_MPJPE_MM[cameras]) < 0.5, clip["mpjpe_mm"]
    assert 0.0 <= clip["bone_dir_err_deg_median"] < 20.0
    assert 0.0 <= clip["bone_length_cv"] < 0.05  # one rigid model
    assert clip["jitter_ratio"] > 0 and clip["sec_per_frame"] > 0
    assert len(clip["frames_detail"]) == 8
    assert len(clip["frames_detail"][0]["joint_error_mm"]) == 17
    # the summary of one clip is that clip
    for key in ("topology_success", "posture_coverage", "mpjpe_mm"):
        assert math.isclose(res["summary"][key], clip[key])
    assert res["config"]["cameras"] == cameras


def test_collect_tabulates_runs(harness, tmp_path):
    bad = tmp_path / "unmappable.bvh"
    bad.write_text(UNMAPPABLE)
    out = tmp_path / "only_skipped.json"
    res = harness.main(["--bvh", str(bad), "--voxel-mm", "50", "--json", str(out), "--quiet"])
    assert res["clips"] == [] and len(res["skipped"]) == 1
    md = tmp_path / "table.md"
    harness.main(["--collect", str(out), "--md", str(md)])
    assert "capsules | 50 | direct | no | 10 |" in md.read_text()


def test_refine_reports_errors_before_and_after(harness, tmp_path):
    out = tmp_path / "ref.json"
    argv = ["--motions", "waving", "--voxel-mm", "50", "--max-frames", "4", "--refine", "lbfgsb",
            "--json", str(out), "--quiet"]  # fmt: skip
    res = harness.main(argv)
    (clip,) = res["clips"]
    for key in ("mpjpe_mm_before_refine", "bone_dir_err_deg_median_before_refine"):
        assert clip[key] is not None and res["summary"][key] is not None, key
    assert clip["mpjpe_mm"] != clip["mpjpe_mm_before_refine"]  # the refinement moved the joints
    assert res["config"]["refine"] == "lbfgsb" and clip["refine_sec_per_frame"] > 0


def test_joints_table_means_per_joint_group(harness):
    names = harness.JOINT_NAMES
    errs = [float(i) for i in range(len(names))]  # joint i is off by i mm in every frame
    frame = {"joint_error_mm": errs}
    res = {
        "config": {"body": "capsules", "voxel_mm": 25.0, "cameras": 8, "artifacts": False},
        "clips": [
            {"bvh": "clip", "frames_detail": [frame, frame, {"joint_error_mm": [None] * len(names)}]},
            {"bvh": "empty", "frames_detail": []},
        ],
    }
    table = harness.joints_table(res).splitlines()
    assert table[0] == "capsules / 25.0 mm / 8 cameras"
    row = table[4].strip("|").split("|")
    want_elbows = (names.index("arm1_bend") + names.index("arm2_bend")) / 2
    assert row[0].strip() == "clip" and float(row[5]) == round(want_elbows)  # the unposed frame is left out
    target = sum(names.index(j) for j in harness.TARGET_JOINTS) / len(harness.TARGET_JOINTS)
    assert float(row[1]) == round(target)
    assert table[5].count("—") == 10


def test_subjects_pairs_clips_and_scores_each_body(harness, tmp_path):
    """--subjects 2: the two clips side by side in two-body scenes; apart (an offset of whole voxels)
    each body gets the MPJPE of its clip alone (to float32 rounding: the scene's grid has another
    origin); side by side both are still tracked."""
    out = tmp_path / "two.json"
    argv = ["--motions", "waving", "jumping_jacks", "--voxel-mm", "50", "--max-frames", "4", "--subjects", "2",
            "--json", str(out), "--quiet"]  # fmt: skip
    res = harness.main(argv)
    alone = {c["bvh"]: c["mpjpe_mm"] for c in res["clips"]}
    rows = res["subjects"]
    assert [(r["scene"], r["clip"]) for r in rows] == [
        ("apart", "waving"), ("apart", "jumping_jacks"), ("side by side", "waving"), ("side by side", "jumping_jacks")
    ]
    for r in rows:
        assert r["subjects_found"] == 2 and r["mpjpe_mm"] is not None
        if r["scene"] == "apart":
            assert r["touching_frames"] == 0 and math.isclose(r["mpjpe_mm"], alone[r["clip"]], rel_tol=1e-5)
    assert rows[2]["touching_frames"] > 0
    assert "Several subjects" in out.with_suffix(".md").read_text()
