"""nssjax: model-free markerless motion capture with nonlinear spherical shells, in JAX.

Chu, Jenkins and Mataric, "Towards Model-free Markerless Motion Capture" (ICRA 2003).
"""

from . import errors
from .errors import (
    BVHParseError,
    CalibrationError,
    DataNotFoundError,
    DisconnectedVolumeError,
    EmptyVolumeError,
    InvalidInputError,
    NssjaxError,
    TopologyNotFoundError,
)
from .manifold import Embedding, isomap
from .types import Volume

__version__ = "0.1.0"

__all__ = [
    "BVHParseError",
    "CalibrationError",
    "DataNotFoundError",
    "DisconnectedVolumeError",
    "Embedding",
    "EmptyVolumeError",
    "InvalidInputError",
    "NssjaxError",
    "TopologyNotFoundError",
    "Volume",
    "errors",
    "isomap",
]
