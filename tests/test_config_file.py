"""Settings files (``nssjax.settings_file``): a TOML file with every setting changed gives the same
objects as the Python settings, ``nssjax config``'s output loads back to the defaults, and unknown
or mistyped keys are nssjax's own errors that name the key."""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib

import optimistix as optx
import pytest

from nssjax.capture import PlateFreeSettings
from nssjax.capture.silhouettes import SilhouetteSettings
from nssjax.cli import main
from nssjax.config import Config, NSSConfig
from nssjax.errors import DataNotFoundError, InvalidInputError
from nssjax.kinematics.settings import PostureConfig
from nssjax.refine import FitProblem, RefineConfig, Sampling, solver_named
from nssjax.sequence import SequenceConfig
from nssjax.settings_file import CaptureSettings, Settings, dump_defaults, load_settings
from nssjax.sim.mjcf import SimSettings

# every field of every settings class, changed from its default (by hand: an independent statement of
# what each key means); the nested settings objects are their own entries
CHANGED = {
    Config: dict(connectivity=18, epsilon_mm=80.0, components="raise", landmarks=200, min_voxels=60,
                 dtype="float64", retry_topology=False, ghost_threshold=0.45, retry_ghosts=False,
                 frame_batching="vmap", frame_batch_size=4),
    NSSConfig: dict(n_shells=20, shell_rule="equal_count", clustering="both", box_scale=1.5,
                    min_shell_width_scale=0.75, max_gap=3, max_loop_shells=4, min_branch_shells=3,
                    min_branch_fraction=0.01, merge_branch_fraction=0.3, max_limbs=5, max_pruned_fraction=0.1,
                    max_branching=2, shepard_power=3.0, shepard_k=8, extend_tips=False, tip_direction_nodes=4),
    PostureConfig: dict(bend_threshold_deg=8.0, min_bend_fraction=0.25, effector_fraction=0.35, effector_turn_deg=45.0,
                        effector_window_mm=120.0, hip_from_crotch=False, neck_chest=False, max_arm_drop=0.3,
                        head_width_ratio=1.6, merged_thighs=False, merged_leg_to_torso=0.9,
                        hip_leg_to_torso=1.5, min_arm_to_head=0.8),
    SequenceConfig: dict(cutoff_hz=4.5, order=3, symmetric=False, min_bend_deg=25.0, min_bent_frames=4,
                         min_bent_share=0.2, outlier_tolerance=0.5, reach_tolerance=0.8, track_window=5, limb_pose="ik",
                         collapsed_torso=True),  # fit_filled: a table, below
    RefineConfig: dict(solver=optx.Dogleg(rtol=1e-5, atol=1e-7), max_steps=25, shape_steps=30),  # [refine.solver]
    FitProblem: dict(tau_mm=4.0, hinge_mm=2.0, slack_voxels=0.25, robust_mm=12.0, volume_weight=0.5,
                     samples_per_body=8, samples_around=5, caps="free", prior_mm=12.0, trunk_prior_mm=2000.0,
                     smoothness_mm=1.5, shape_rounds=1, shape_prior_mm=15.0, max_shape=0.2, max_rotation_deg=20.0,
                     max_shift_mm=80.0),
    Sampling: dict(n_points=256, min_points=30, seed=3),
    CaptureSettings: dict(voxel_mm=40.0, bounds_frames=7, background_frames=30, plate_free_frames=12, k=3,
                          min_views=2),
    SilhouetteSettings: dict(method="knn", value_threshold=35.0, hue_threshold=12.0, saturation_threshold=55.0,
                             min_chroma=30.0, shadow_ratio=(0.4, 0.9), shadow_hue=8.0, shadow_saturation=45.0,
                             kernel_px=5, min_area_px=150, fill_holes=False, keep_largest=True),
    PlateFreeSettings: dict(scale=0.5, voxel_mm=30.0, min_views=3, max_iterations=2, tolerance=0.02,
                            cover_margin_px=4, support_margin_px=3, min_free_frames=3, blur_px=2,
                            chroma_threshold=12.0, value_threshold=28.0, noise_factor=2.0, shadow_ratio=(0.55, 0.95),
                            shadow_chroma=10.0, kernel_px=5, min_area_frac=0.003, hole_area_frac=0.001,
                            refine_band_px=2, far_fraction=0.35, far_threshold=16.0, far_rank=3, grabcut_margin_px=8,
                            grabcut_erode_px=2, grabcut_iterations=3, colour_bins=8, colour_doubt=0.25,
                            scene_match=20.0, subject_gap_voxels=2),
    SimSettings: dict(timestep=0.001, density=1000.0, frequency_hz=25.0, damping_ratio=0.8, armature=0.01,
                      gravity=9.8, gravity_compensation=True),
}  # fmt: skip
UNCHANGEABLE = {(Config, "n_components")}  # must be 3 (NSS shells live in a 3-D intrinsic space)
NESTED = {(Config, "nss"), (Config, "posture"), (Config, "sequence"), (Config, "refine"),
          (SequenceConfig, "fit_filled"), (CaptureSettings, "silhouettes"),
          (CaptureSettings, "plate_free"), (RefineConfig, "problem"), (RefineConfig, "sampling")}  # fmt: skip
SOLVER_TOML = '[pipeline.refine.solver]\nname = "dogleg"\nrtol = 1e-5\natol = 1e-7'  # CHANGED[RefineConfig]["solver"]


def _toml(table: dict) -> str:
    """Test-local TOML writer for flat ``key = value`` lines (json's numbers, strings, arrays and
    booleans are TOML's)."""
    return "\n".join(f"{k} = {json.dumps(v)}" for k, v in table.items())


def _refine(**changes) -> RefineConfig:
    return RefineConfig(
        **{**CHANGED[RefineConfig], **changes}, problem=FitProblem(**CHANGED[FitProblem]),
        sampling=Sampling(**CHANGED[Sampling]),
    )  # fmt: skip


def _expected() -> Settings:
    fill = _refine(solver=solver_named("gauss_newton"), max_steps=70)
    return Settings(
        pipeline=Config(
            **CHANGED[Config], nss=NSSConfig(**CHANGED[NSSConfig]), posture=PostureConfig(**CHANGED[PostureConfig]),
            sequence=SequenceConfig(**CHANGED[SequenceConfig], fit_filled=fill), refine=_refine(),
        ),
        capture=CaptureSettings(
            **CHANGED[CaptureSettings],
            silhouettes=SilhouetteSettings(**CHANGED[SilhouetteSettings]),
            plate_free=PlateFreeSettings(**CHANGED[PlateFreeSettings]),
        ),
        simulate=SimSettings(**CHANGED[SimSettings]),
    )


def test_the_changes_cover_every_setting():
    for cls, changes in CHANGED.items():
        for f in dataclasses.fields(cls):
            if (cls, f.name) in UNCHANGEABLE | NESTED:
                continue
            assert f.name in changes, f"{cls.__name__}.{f.name} is not changed in CHANGED: add it"
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            assert changes[f.name] != default, f"{cls.__name__}.{f.name}"


def test_a_file_with_every_setting_changed_gives_the_python_settings(tmp_path):
    refine = {k: v for k, v in CHANGED[RefineConfig].items() if k != "solver"}
    text = "\n\n".join([
        "[pipeline]\n" + _toml(CHANGED[Config]),
        "[pipeline.nss]\n" + _toml(CHANGED[NSSConfig]),
        "[pipeline.posture]\n" + _toml(CHANGED[PostureConfig]),
        "[pipeline.sequence]\n" + _toml(CHANGED[SequenceConfig]),
        "[pipeline.sequence.fit_filled]\n" + _toml({**refine, "max_steps": 70, "solver": "gauss_newton"}),
        "[pipeline.sequence.fit_filled.problem]\n" + _toml(CHANGED[FitProblem]),
        "[pipeline.sequence.fit_filled.sampling]\n" + _toml(CHANGED[Sampling]),
        "[pipeline.refine]\n" + _toml(refine),
        "[pipeline.refine.problem]\n" + _toml(CHANGED[FitProblem]),
        SOLVER_TOML,
        "[pipeline.refine.sampling]\n" + _toml(CHANGED[Sampling]),
        "[capture]\n" + _toml(CHANGED[CaptureSettings]),
        "[capture.silhouettes]\n" + _toml(CHANGED[SilhouetteSettings]),
        "[capture.plate_free]\n" + _toml(CHANGED[PlateFreeSettings]),
        "[simulate]\n" + _toml(CHANGED[SimSettings]),
    ])  # fmt: skip
    path = tmp_path / "all.toml"
    path.write_text(text)
    got = load_settings(path)
    assert got == _expected()
    assert isinstance(got.pipeline.epsilon_mm, float) and isinstance(got.capture.plate_free.shadow_ratio, tuple)
    # keys left out keep their defaults; "none" unsets an optional setting
    path.write_text('[pipeline]\nlandmarks = "none"\n[pipeline.sequence]\ncutoff_hz = 0\nfit_filled = false\n')
    got = load_settings(path)
    assert got.pipeline == Config(landmarks=None, sequence=SequenceConfig(cutoff_hz=0.0, fit_filled=False))
    assert got.pipeline.refine is None and got.capture == CaptureSettings() and got.simulate == SimSettings()
    path.write_text('[pipeline]\nrefine = "none"\n[pipeline.sequence]\nfit_filled = "none"\n')  # "none" as a key
    assert load_settings(path).pipeline == Config(sequence=SequenceConfig(fit_filled=None))


def test_to_toml_round_trips_every_changed_setting(tmp_path):
    from nssjax.settings_file import to_toml

    path = tmp_path / "changed.toml"
    path.write_text(to_toml(_expected()))
    assert load_settings(path) == _expected()


def test_nssjax_config_prints_the_defaults_and_they_load_back(tmp_path, capsys):
    text = dump_defaults()
    data = tomllib.loads(text)  # valid TOML for the standard reader
    assert set(data) == {"pipeline", "capture", "simulate"}
    assert "refine" not in data["pipeline"]  # [pipeline.refine] commented out: no refinement
    assert data["pipeline"]["nss"]["n_shells"] == NSSConfig().n_shells
    path = tmp_path / "defaults.toml"
    path.write_text(text)
    assert load_settings(path) == Settings()
    # a comment before every setting, which says what it is
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line and not line.startswith(("#", "[")):
            key = line.split(" = ")[0]
            j = i - 1
            while lines[j].startswith("# ") and not lines[j].startswith(f"# {key} ("):
                j -= 1
            assert lines[j].startswith(f"# {key} ("), line
            assert len(" ".join(lines[j:i]).split("):", 1)[1].strip()) > 3, f"{key} has no description"
    # the command prints it on stdout, or writes it with -o; the refine table uncommented loads
    assert main(["config"]) == 0
    assert capsys.readouterr().out == text
    assert main(["config", "-o", str(tmp_path / "c.toml"), "--quiet"]) == 0
    assert (tmp_path / "c.toml").read_text() == text and capsys.readouterr().out == ""
    assert main(["config", "-o", str(tmp_path / "c.toml")]) == 1  # never overwritten
    assert "exists" in capsys.readouterr().err
    # (the [pipeline.refine] table and its sub-tables: every commented key after "# [pipeline.refine")
    uncommented, inside = [], False
    for ln in lines:
        if ln.startswith("["):
            inside = False
        if re.match(r"^# \[pipeline\.refine(\.\w+)?\]$", ln):
            inside = True
        uncommented.append(ln[2:] if inside and re.match(r"^# (\[pipeline\.refine|\w+ = )", ln) else ln)
    path.write_text("\n".join(uncommented))
    assert load_settings(path).pipeline == Config(refine=RefineConfig())


@pytest.mark.parametrize(
    "text, words",
    [
        ("[pipeline]\nconectivity = 18\n", ["'conectivity'", "[pipeline]", "connectivity", "epsilon_mm"]),
        ("[pipeline.nss]\nshells = 3\n", ["'shells'", "[pipeline.nss]", "n_shells"]),
        ("[piepline]\n", ["'piepline'", "top level", "pipeline, capture, simulate"]),
        ("[sequence]\ncutoff_hz = 3\n", ["'sequence'", "top level", "is now [pipeline.sequence]"]),
        ("[pipeline]\nconnectivity = \"26\"\n", ["connectivity", "an integer", "'26'"]),
        ("[pipeline.nss]\nextend_tips = 1\n", ["extend_tips", "true or false", "1"]),
        ("[capture]\nk = 2.5\n", ["k", 'an integer or "none"', "2.5"]),
        ("[pipeline]\ncomponents = \"all\"\n", ["components", '"largest", "raise"', "'all'"]),
        ("[capture.plate_free]\nshadow_ratio = [0.5]\n", ["shadow_ratio", "array of 2", "[0.5]"]),
        ("[pipeline]\nnss = 3\n", ["nss", "table of NSSConfig", "3"]),
        ("[pipeline]\nconnectivity = 7\n", ["[pipeline]", "connectivity must be 6, 18 or 26"]),  # range: the class's
        ("[pipeline\n", ["not a valid TOML file"]),
        ("[pipeline.refine]\nsolver = \"newton\"\n", ["solver", "one of lm, gauss_newton, dogleg, lbfgsb", "'newton'"]),
        ("[pipeline.refine.solver]\nname = \"lm\"\nrtl = 1e-5\n",
         ["'rtl'", "[pipeline.refine.solver]", "name, rtol, atol, tol"]),
        ("[pipeline.refine.solver]\nname = \"lbfgsb\"\nrtol = 1e-5\n", ["[pipeline.refine.solver] rtol", "lbfgsb"]),
        ("[pipeline.refine.solver]\nname = \"lm\"\natol = 0\n",
         ["[pipeline.refine.solver]", "atol must be a positive number"]),
        ("[pipeline.refine]\nn_points = 3\n", ["'n_points'", "[pipeline.refine]", "problem, solver, sampling"]),
        ("[pipeline.refine.sampling]\nn_points = 0\n", ["[pipeline.refine.sampling]", "Sampling.n_points"]),
    ],
)
def test_unknown_and_mistyped_keys_are_nssjax_errors(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InvalidInputError) as info:
        load_settings(path)
    message = str(info.value)
    assert str(path) in message
    for w in words:
        assert w in message, (w, message)


def test_a_solver_by_name_alone_and_one_with_no_file_form(tmp_path):
    from nssjax.settings_file import to_toml

    path = tmp_path / "s.toml"
    path.write_text(
        '[pipeline.refine]\nsolver = "lbfgsb"\n[pipeline.sequence.fit_filled.solver]\nname = "lbfgsb"\ntol = 1e-4\n'
    )
    got = load_settings(path)
    assert got.pipeline.refine == RefineConfig(solver=solver_named("lbfgsb"))
    assert got.pipeline.sequence.fit_filled == RefineConfig(solver=solver_named("lbfgsb", atol=1e-4))
    path.write_text(to_toml(got))
    assert load_settings(path) == got
    own = RefineConfig(solver=optx.IndirectLevenbergMarquardt(rtol=1e-6, atol=1e-6))  # a solver of the user's
    with pytest.raises(InvalidInputError, match="IndirectLevenbergMarquardt has no TOML form"):
        to_toml(Settings(pipeline=Config(refine=own)))


def test_refine_on_the_command_line_replaces_the_files_solver_keeping_its_tolerances(tmp_path):
    from nssjax.cli import _run_options, build_parser

    path = tmp_path / "s.toml"
    path.write_text(SOLVER_TOML + "\n[pipeline.refine.sampling]\nseed = 3\n")
    argv = ["run", "x.npz", "-o", "x.bvh", "--config", str(path), "--refine", "gauss_newton"]
    args = build_parser().parse_args(argv)
    refine = _run_options(args).refine_config()
    assert refine == RefineConfig(solver=optx.GaussNewton(rtol=1e-5, atol=1e-7), sampling=Sampling(seed=3))


def test_a_missing_file_says_how_to_make_one(tmp_path):
    with pytest.raises(DataNotFoundError, match="nssjax config -o"):
        load_settings(tmp_path / "none.toml")
