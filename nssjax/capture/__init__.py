"""Volume capture: calibrated cameras, silhouettes and look-up-table voxel carving.

``Camera``/``Rig`` (cameras.py), camera files (formats.py), other tools' calibration
files (rigfiles.py), OpenCV calibration
(calibration.py), background subtraction (silhouettes.py), silhouettes without an empty plate
(plate_free.py), mask folders (masks.py), capture bounds from the silhouettes (bounds.py),
carving in JAX with a NumPy reference (carving.py), video frames (video.py); the ``nssjax
capture`` command (cli.py).
"""

from .bounds import auto_bounds
from .calibration import (
    BoardView,
    CharucoBoard,
    Chessboard,
    ExtrinsicsResult,
    IntrinsicsResult,
    PoseResult,
    calibrate_extrinsics,
    calibrate_intrinsics,
    estimate_pose,
)
from .cameras import Camera, Rig
from .carving import Carver, CarveSettings, CarvingLUT, VoxelGrid, carve_reference
from .formats import (
    read_board_file,
    read_camera,
    read_intrinsics,
    read_projection_matrices,
    read_rig,
    write_camera,
    write_rig,
)
from .plate_free import PlateFreeSettings, plate_free_masks
from .rig_easymocap import read_easymocap, write_easymocap
from .rig_qualisys import read_qualisys
from .rig_toml import read_toml_rig, write_toml_rig
from .rigfiles import detect_rig_format, fit_rig_to_videos
from .silhouettes import BackgroundModel, SilhouetteSettings, clean_mask
from .video import iter_frames, read_frames, video_info

__all__ = [
    "PlateFreeSettings", "auto_bounds", "plate_free_masks",
    "BackgroundModel", "BoardView", "Camera", "Carver", "CarveSettings", "CarvingLUT",
    "CharucoBoard", "Chessboard", "ExtrinsicsResult", "IntrinsicsResult", "PoseResult", "Rig",
    "SilhouetteSettings", "VoxelGrid", "calibrate_extrinsics", "calibrate_intrinsics",
    "carve_reference", "clean_mask", "detect_rig_format", "estimate_pose", "fit_rig_to_videos",
    "iter_frames", "read_board_file", "read_camera", "read_easymocap", "read_frames", "read_intrinsics",
    "read_projection_matrices", "read_qualisys", "read_rig", "read_toml_rig", "video_info", "write_camera",
    "write_easymocap", "write_rig", "write_toml_rig",
]  # fmt: skip
