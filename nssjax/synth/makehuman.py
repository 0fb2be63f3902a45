"""The real MakeHuman body: the hm08 skin, linear blend skinning, retargeting, voxelization.

Vocabulary and shapes (lengths in mm, the nssjax world frame: Z up, X to the body's left, the
body faces -Y, rest feet on z = 0):

- the *skin* is the ``body`` group of MakeHuman's ``base.obj`` (13380 vertices, quads split into
  triangles ``(F, 3)``, outward-oriented and closed: every edge is shared by two triangles);
- the *rig* is MakeHuman's CMU MotionBuilder-named skeleton (31 bones); a bone's head and tail
  are the centres of ``joint-*`` cubes of the base mesh; ``weights`` ``(V, B)`` are its skin
  weights for linear blend skinning (LBS) [MH];
- a *pose* is one rigid transform per bone, ``x -> rotations[b] @ x + translations[b]``; LBS
  moves vertex ``v`` by the weight-blended transform ``sum_b weights[v, b] * T_b(v)``;
- *canonical joints* ``(21, 3)`` are :data:`nssjax.synth.skeleton.JOINTS`, each a point fixed
  in one bone (``head`` is halfway between the skull base and the top cube ``joint-head-2``).

The parts, one module each: the body and its loading, ``skin`` and ``mesh_volume_mm3``
(``makehuman_body``); the retargeting of canonical joints onto the body, ``pose_makehuman``
(``makehuman_pose``); the skin's voxels and capsules, ``voxelize_mesh`` and ``fit_capsules``
(``makehuman_voxels``); the frames with their ground truth, ``makehuman_frame`` and
``makehuman_motion_frames`` (``makehuman_frames``). This module gathers their names.

[MH] MakeHuman hm08 base mesh and CMU MB rig, MPFB2 assets (CC0 1.0).
"""

from .makehuman_body import ENV_VAR as ENV_VAR
from .makehuman_body import (
    MakeHumanBody,
    MakeHumanPose,
    default_makehuman_folder,
    load_makehuman,
    mesh_volume_mm3,
    skin,
)
from .makehuman_frames import makehuman_frame, makehuman_motion_frames
from .makehuman_pose import pose_makehuman
from .makehuman_voxels import fit_capsules, voxelize_mesh

__all__ = [
    "MakeHumanBody",
    "MakeHumanPose",
    "load_makehuman",
    "default_makehuman_folder",
    "skin",
    "pose_makehuman",
    "voxelize_mesh",
    "fit_capsules",
    "makehuman_frame",
    "makehuman_motion_frames",
    "mesh_volume_mm3",
]
