"""Nonlinear spherical shells: concentric shells around the intrinsic-space mean.

Chu et al. partition the intrinsic ("da Vinci") volume into concentric spherical shells around
its mean; a limb crosses each shell in one cluster, so shell-by-shell clustering traces it.
Width rules: ``"equal_width"`` (the paper's: shells of equal thickness out to the farthest
point) or ``"equal_count"`` (radius quantiles, each shell holding the same number of points).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from jaxtyping import Float, Int

from ..errors import InvalidInputError

__all__ = ["Shells", "shell_partition", "ShellRule"]

ShellRule = Literal["equal_width", "equal_count"]


@dataclass(frozen=True, eq=False)
class Shells:
    """Shell membership of ``N`` intrinsic points."""

    centre: Float[np.ndarray, " 3"]
    radius: Float[np.ndarray, " N"]  # distance of each point from the centre
    edges: Float[np.ndarray, " S1"]  # S + 1 shell boundaries, edges[0] = 0
    index: Int[np.ndarray, " N"]  # shell of each point, 0 = innermost

    @property
    def n_shells(self) -> int:
        return len(self.edges) - 1

    @property
    def width(self) -> Float[np.ndarray, " S"]:
        return np.diff(self.edges)


def shell_partition(
    intrinsic: Float[np.ndarray, "N 3"], n_shells: int = 25, rule: ShellRule = "equal_width", centre=None
) -> Shells:
    """Assign each intrinsic point to one of ``n_shells`` concentric shells around ``centre``
    (default: the points' mean)."""
    Y = np.asarray(intrinsic, dtype=np.float64)
    if Y.ndim != 2 or Y.shape[0] < 1:
        raise InvalidInputError(f"intrinsic points must be (N, d) with N >= 1, got {Y.shape}")
    if int(n_shells) != n_shells or n_shells < 1:
        raise InvalidInputError(f"n_shells must be a positive integer, got {n_shells}")
    c = Y.mean(axis=0) if centre is None else np.asarray(centre, dtype=np.float64)
    r = np.linalg.norm(Y - c, axis=1)
    r_max = float(r.max())
    if rule == "equal_width":
        edges = np.linspace(0.0, r_max, int(n_shells) + 1)
    elif rule == "equal_count":
        edges = np.quantile(r, np.linspace(0.0, 1.0, int(n_shells) + 1))
        edges[0] = 0.0
        edges = np.maximum.accumulate(edges)
    else:
        raise InvalidInputError(f"shell rule must be 'equal_width' or 'equal_count', got {rule!r}")
    edges[-1] = r_max
    index = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, int(n_shells) - 1)
    return Shells(c, r, edges, index.astype(np.int64))
