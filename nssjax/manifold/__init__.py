"""manifold stage: neighbourhood graph -> geodesic distances (min-plus; one solver per module) -> (landmark) MDS.

``nssjax.isomap(volume_or_points, ...)`` runs all three; each stage is usable on its own.
"""

from .distances import Geodesics, GeodesicSolver
from .floyd_warshall import FloydWarshall
from .gauss_seidel import GaussSeidel
from .geodesic import all_pairs, floyd_warshall_all_pairs, from_sources, reference_all_pairs
from .isomap import AUTO_EXACT_MAX_N, Embedding, isomap
from .landmarks import maxmin_landmarks
from .mds import classical_mds, landmark_mds, residual_variance
from .neighbours import Graph, Neighbours, neighbour_graph, point_graph, volume_graph
from .reference import Reference
from .relaxation import Relaxation

__all__ = [
    "AUTO_EXACT_MAX_N",
    "Embedding",
    "FloydWarshall",
    "GaussSeidel",
    "GeodesicSolver",
    "Geodesics",
    "Graph",
    "Neighbours",
    "Reference",
    "Relaxation",
    "all_pairs",
    "classical_mds",
    "floyd_warshall_all_pairs",
    "from_sources",
    "isomap",
    "landmark_mds",
    "maxmin_landmarks",
    "neighbour_graph",
    "point_graph",
    "reference_all_pairs",
    "residual_variance",
    "volume_graph",
]
