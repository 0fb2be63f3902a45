"""The settings classes declare their per-field rules in ``_constraints`` (``nssjax.constraints``):
a bad value of a declared field is an InvalidInputError naming the class and the field, and the
defaults construct."""

from __future__ import annotations

import re

import numpy as np
import pytest

from nssjax.batch.items import CaptureOptions
from nssjax.capture.carving import CarveSettings
from nssjax.capture.silhouettes import SilhouetteSettings
from nssjax.config import Config
from nssjax.constraints import AnyOf, Boolean, InstanceOf, Integer, OneOf, Real
from nssjax.errors import InvalidInputError
from nssjax.refine.config import LBFGSB, FitProblem, RefineConfig, Sampling
from nssjax.runner import RunOptions
from nssjax.settings_file import CaptureSettings
from nssjax.sim.mjcf import SimSettings
from nssjax.skeleton.nss import NSSConfig

BAD = {  # class: [(field, value)]: a bool for an int, a negative for a positive, an unknown choice, a wrong type
    Config: [("frame_batch_size", True), ("frame_batch_size", 0), ("components", "all"), ("dtype", "float16"),
             ("epsilon_mm", -1.0), ("ghost_threshold", 1.5), ("retry_topology", 1), ("retry_ghosts", "no"), ("nss", {}),
             ("min_voxels", 3),
             ("frame_batching", "pmap"), ("sequence", {}), ("sequence", None), ("refine", "lm")],
    NSSConfig: [("n_shells", True), ("n_shells", 1), ("shell_rule", "equal"), ("clustering", "knn"),
                ("box_scale", -1.0), ("max_limbs", True), ("max_branching", 0), ("max_gap", -1),
                ("shepard_k", 2.5), ("merge_branch_fraction", 1.0)],
    RefineConfig: [("max_steps", True), ("shape_steps", 0), ("solver", "newton"), ("solver", None),
                   ("problem", {}), ("sampling", FitProblem())],
    FitProblem: [("caps", "some"), ("shape_rounds", -1), ("prior_mm", -1.0), ("tau_mm", float("nan")),
                 ("samples_around", 0)],
    Sampling: [("n_points", -4), ("min_points", True)],
    LBFGSB: [("tol", 0.0), ("tol", float("nan"))],
    RunOptions: [("fps", True), ("fps", -10.0), ("voxel_mm", 0), ("cutoff_hz", -1.0), ("units", "inch"),
                 ("up", "x"), ("ghosts", "yes"), ("subjects", True), ("subjects", 0), ("subjects", "some"),
                 ("config", {}), ("channel_order", 3)],
    CaptureSettings: [("bounds_frames", True), ("bounds_frames", 0), ("voxel_mm", -50.0), ("k", 0),
                      ("min_views", 2.5), ("plate_free_frames", -1)],
    SimSettings: [("timestep", True), ("timestep", -0.001), ("density", 0), ("armature", -1.0),
                  ("gravity", float("inf"))],
    SilhouetteSettings: [("kernel_px", True), ("kernel_px", -1), ("min_area_px", -5), ("method", "magic")],
    CarveSettings: [("k", True), ("k", 0), ("min_views", -2)],
    CaptureOptions: [("voxel_mm", True), ("voxel_mm", -5.0), ("voxel_mm", float("inf"))],
}  # fmt: skip


@pytest.mark.parametrize("cls", list(BAD), ids=lambda c: c.__name__)
def test_defaults_construct_and_bad_values_name_the_field(cls):
    cls()
    for name, value in BAD[cls]:
        assert name in cls._constraints, (cls.__name__, name)
        field = name if cls is CaptureSettings else rf"{cls.__name__}\.{name}"  # capture.cli reads the bare name
        rule = rf"^{field}\b.* must be .*got {re.escape(repr(value))}"
        with pytest.raises(InvalidInputError, match=rule):
            cls(**{name: value})


def test_numpy_scalars_and_the_values_that_were_accepted_still_are():
    assert Sampling(n_points=np.int64(128)).n_points == 128 and FitProblem(tau_mm=np.float32(4.0)).tau_mm == 4.0
    assert NSSConfig(n_shells=25.0, max_limbs=np.int64(5), max_branching=np.int32(2)).n_shells == 25
    assert Config(min_voxels=50.0, epsilon_mm=30.0, connectivity=7).connectivity == 7  # connectivity: the grid's only
    o = RunOptions(fps=np.float64(25), cutoff_hz=0, subjects=np.int64(2), ghosts=np.bool_(False), units=None)
    assert (o.fps, o.cutoff_hz, o.subjects) == (25.0, 0.0, 2) and type(o.subjects) is int
    assert RunOptions(subjects="all").subjects == "all"
    assert CarveSettings(k=np.int64(3), min_views=2).k == 3
    assert CaptureSettings(k=None, min_views=None, plate_free_frames=0).plate_free_frames == 0


def test_the_domain_rules_keep_their_messages():
    with pytest.raises(InvalidInputError, match="connectivity must be 6, 18 or 26"):
        Config(connectivity=7)
    with pytest.raises(InvalidInputError, match="NSS shells live in a 3-D intrinsic space"):
        Config(n_components=2)
    with pytest.raises(InvalidInputError, match=r"RunOptions.refine \(--refine\)"):
        RunOptions(refine="newton")
    with pytest.raises(InvalidInputError, match="too coarse"):
        SimSettings(timestep=0.05)
    with pytest.raises(InvalidInputError, match="shadow_ratio"):
        SilhouetteSettings(shadow_ratio=(0.9, 0.5))


def test_the_constraints_themselves():
    assert Integer(1).ok(np.int64(3)) and not Integer(1).ok(True) and not Integer(1).ok(np.bool_(True))
    whole = Integer(1, whole_floats=True)
    assert not Integer(1).ok(3.0) and whole.ok(3.0) and not whole.ok(2.5)
    assert Real(0.0).ok(np.float32(1.5)) and not Real(0.0).ok(True) and not Real().ok(float("nan"))
    assert Boolean().ok(np.bool_(True)) and not Boolean().ok(1)
    assert OneOf("a", True).ok(np.str_("a")) and not OneOf(True).ok(1)
    rule = InstanceOf("nssjax.config:Config", none=True)
    assert rule.ok(None) and rule.ok(Config()) and not rule.ok({}) and rule.describe() == "a Config or None"
    assert AnyOf(OneOf("all"), Integer(1)).ok("all") and not AnyOf(OneOf("all"), Integer(1)).ok(0)
