"""Synthetic bodies with ground truth: procedural humans, motions, BVH-driven bodies, the
MakeHuman body (``synth.makehuman``), voxelization, an artifact model and virtual camera rigs."""

from .artifacts import ArtifactModel
from .body import body_capsules, pose_joints, rest_joints
from .bvh_body import bvh_motion
from .cameras import render_capsules, render_mesh, render_silhouettes, ring_rig, three_sided_rig
from .groundtruth import (
    SynthFrame,
    SynthSequence,
    demo_volume,
    separability,
    synthesize,
    synthesize_frame,
)
from .motions import PROCEDURAL_MOTIONS, JointMotion, jumping_jacks, standing, walking, waving
from .proportions import random_bodies, random_proportions, stature_of, with_proportions
from .shapes import Capsules, segment_distance
from .skeleton import JOINTS, LIMBS, PARTS, Proportions
from .voxelize import Grid, grid_for_bounds, voxelize_capsules

__all__ = [
    "ArtifactModel", "bvh_motion", "render_capsules", "render_mesh", "render_silhouettes", "ring_rig",
    "three_sided_rig",
    "Capsules", "Grid", "JOINTS", "JointMotion", "LIMBS", "PARTS",
    "PROCEDURAL_MOTIONS", "Proportions", "random_bodies", "random_proportions", "stature_of",
    "with_proportions", "SynthFrame", "SynthSequence", "body_capsules",
    "demo_volume", "grid_for_bounds", "jumping_jacks", "pose_joints", "rest_joints",
    "segment_distance", "separability", "standing", "synthesize",
    "synthesize_frame", "voxelize_capsules", "walking", "waving",
]  # fmt: skip
