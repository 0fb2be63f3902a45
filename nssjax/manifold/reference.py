"""Reference geodesics: plain Floyd-Warshall, ``O(N^3)``, in float64 by default: the ground truth
the fast solvers are tested against."""

from __future__ import annotations

from dataclasses import dataclass

import jax

from ._padding import resolve_dtype
from .distances import Geodesics, GeodesicSolver, dense_init
from .floyd_warshall import _fw_dense
from .neighbours import Graph

__all__ = ["Reference"]


@jax.jit
def _fw_reference(D):
    return _fw_dense(D)


@dataclass(frozen=True)
class Reference(GeodesicSolver):
    """Plain Floyd-Warshall on the unpadded graph."""

    name = "reference"

    def all_pairs(self, graph: Graph, dtype) -> Geodesics:
        D = _fw_reference(dense_init(graph, graph.n, resolve_dtype(dtype)))
        return Geodesics(D, None, None, graph.n, self.name, graph.n, graph.n**3)
