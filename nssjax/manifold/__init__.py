"""manifold stage: neighbourhood graph -> geodesic distances (min-plus) -> (landmark) MDS.

``nssjax.isomap(volume_or_points, ...)`` runs all three; each stage is usable on its own.
"""

from .geodesic import all_pairs, floyd_warshall_all_pairs, from_sources, reference_all_pairs
from .isomap import AUTO_EXACT_MAX_N, Embedding, isomap
from .landmarks import maxmin_landmarks
from .mds import classical_mds, landmark_mds, residual_variance
from .neighbours import Graph, Neighbours, neighbour_graph, point_graph, volume_graph

__all__ = [
    "AUTO_EXACT_MAX_N",
    "Embedding",
    "Graph",
    "Neighbours",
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
