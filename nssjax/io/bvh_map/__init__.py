"""Which joints of a BVH hierarchy are a humanoid's pelvis, chest, neck, head, arms and legs, by structure.

Used by both ``nssjax.synth.bvh_body`` (ground-truth joints of a clip) and ``nssjax.sim.retarget``
(the simulated humanoid's segments), so that a file maps the same way in both.

The modules: ``structure`` (:func:`map_humanoid`, its steps and the :class:`HumanoidMap` it returns) and
``measures`` (the mapped body's up direction over posed frames, :func:`posed_up`, and what makes it not a
human's, :func:`proportions_problem`).
"""

# Every name nssjax.io.bvh_map held before its split stays importable from it, Hints and the private helpers
# included: not all are in __all__.
# ruff: noqa: F401

from .measures import axis_rotation_to_z, posed_frames, posed_up, proportions_problem
from .structure import (
    _ASF_LIMB,
    MIDLINE,
    PRUNE,
    Hints,
    HumanoidMap,
    Limb,
    Ref,
    Tree,
    _hinted,
    _side_of_name,
    find_branches,
    find_neck,
    limb_sides,
    map_humanoid,
    side_from_names,
    skeleton_tree,
    two_links,
)

__all__ = [
    "PRUNE", "MIDLINE", "Ref", "Tree", "Limb", "HumanoidMap", "skeleton_tree", "find_branches", "two_links",
    "find_neck", "limb_sides", "side_from_names", "map_humanoid", "posed_frames", "posed_up",
    "proportions_problem", "axis_rotation_to_z",
]  # fmt: skip
