"""nssjax: model-free markerless motion capture with nonlinear spherical shells, in JAX.

Chu, Jenkins and Mataric, "Towards Model-free Markerless Motion Capture" (ICRA 2003).
"""

from ._startup import remember_interrupts_if_cli

remember_interrupts_if_cli()  # the command line only: a Ctrl-C during the imports below is not lost

from . import errors, io
from .config import Config, NSSConfig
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
from .pipeline import Result, Status, run
from .sequence import Fill, Motion, SequenceConfig, SequenceFailure, run_sequence
from .types import Volume

__version__ = "0.1.0"

__all__ = [
    "BVHParseError",
    "CalibrationError",
    "Config",
    "DataNotFoundError",
    "DisconnectedVolumeError",
    "Embedding",
    "EmptyVolumeError",
    "Fill",
    "InvalidInputError",
    "Motion",
    "NSSConfig",
    "NssjaxError",
    "Result",
    "SequenceConfig",
    "SequenceFailure",
    "Status",
    "TopologyNotFoundError",
    "Volume",
    "errors",
    "io",
    "isomap",
    "run",
    "run_sequence",
]
