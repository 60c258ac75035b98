"""Shape and topology of a DSOM: the static config and the grid distances between its units.

Grid distances are normalised so the map's diagonal (or diameter) is 1, as in Rougier &
Boniface's reference code: ``grid2d`` puts each axis in [0, 1] and divides by sqrt(2) (a one-row
grid is a chain of length 1), ``grid1d`` is a chain, ``small_world`` uses shortest-path hop counts
(BFS) divided by the diameter. See :mod:`homing_jax.learners.dsom` for the learning rule.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class DSOMStatic:
    """Shape and topology of a DSOM (closed over by jit; changing it recompiles).

    Attributes:
        n_units: number of units (neurons) of the map.
        dim: input dimension.
        topology: ``"grid1d"``, ``"grid2d"`` or ``"small_world"``.
        nb_link: small world only: every unit has at least this many neighbours.
        graph_seed: small world only: numpy seed of the random shortcuts.
        shortcut_prob: small world only: shortcuts added per ring-lattice edge.
    """

    n_units: int = 16
    dim: int = 2
    topology: str = "grid2d"
    nb_link: int = 1
    graph_seed: int = 0
    shortcut_prob: float = 0.1

    def __post_init__(self) -> None:
        if self.topology not in _TOPOLOGIES:
            raise ValueError(f"unknown topology {self.topology!r}; known: {sorted(_TOPOLOGIES)}")
        if self.n_units < 1 or self.dim < 1 or self.nb_link < 1:
            raise ValueError(f"n_units, dim and nb_link must be >= 1, got {self}")
        if self.topology == "small_world" and self.nb_link > self.n_units - 1:
            raise ValueError(f"nb_link={self.nb_link} needs more than {self.n_units} units")


@dataclasses.dataclass(frozen=True)
class Topology:
    """Numpy description of a map topology (read-only arrays).

    Attributes:
        dist: [n, n] position distances, normalised to span [0, 1].
        adjacency: [n, n] bool, direct neighbours (used by the topographic error).
    """

    dist: np.ndarray
    adjacency: np.ndarray


def _grid1d(static: DSOMStatic) -> tuple[np.ndarray, np.ndarray]:
    idx = np.arange(static.n_units)
    pos = idx / max(static.n_units - 1, 1)
    return np.abs(pos[:, None] - pos[None, :]), np.abs(idx[:, None] - idx[None, :]) == 1


def _grid2d(static: DSOMStatic) -> tuple[np.ndarray, np.ndarray]:
    n = static.n_units
    rows = max(r for r in range(1, math.isqrt(n) + 1) if n % r == 0)
    cols = n // rows
    rr, cc = np.divmod(np.arange(n), cols)
    # Each axis spans [0, 1]; dividing by sqrt(#axes) makes the diagonal 1 (reference scaling).
    axes = [idx / (size - 1) for idx, size in ((rr, rows), (cc, cols)) if size > 1]
    pos = np.stack(axes, axis=-1) / np.sqrt(len(axes)) if axes else np.zeros((n, 1))
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    manhattan = np.abs(rr[:, None] - rr[None, :]) + np.abs(cc[:, None] - cc[None, :])
    return dist, manhattan == 1


def small_world_adjacency(static: DSOMStatic) -> np.ndarray:
    """Newman-Watts small-world graph of ``static.n_units`` units (see module docstring).

    Returns:
        [n, n] symmetric bool adjacency matrix without self-loops.
    """
    n = static.n_units
    k = min(math.ceil(static.nb_link / 2), (n - 1) // 2) if n > 2 else 1
    adj = np.zeros((n, n), dtype=bool)
    idx = np.arange(n)
    for j in range(1, k + 1):
        adj[idx, (idx + j) % n] = True
    # An even n with nb_link = n - 1 needs the antipodal links on top of the k-ring.
    if 2 * k < static.nb_link:
        adj[idx, (idx + n // 2) % n] = True
    adj |= adj.T
    np.fill_diagonal(adj, False)
    rng = np.random.default_rng(static.graph_seed)
    n_short = round(static.shortcut_prob * n * k)
    free = np.argwhere(np.triu(~adj, 1))
    if n_short > 0 and len(free) > 0:
        pick = rng.choice(len(free), size=min(n_short, len(free)), replace=False)
        i, j = free[pick].T
        adj[i, j] = adj[j, i] = True
    return adj


def hop_distances(adj: np.ndarray) -> np.ndarray:
    """All-pairs shortest-path hop counts by breadth-first search from every node at once.

    Args:
        adj: [n, n] symmetric bool adjacency.

    Returns:
        [n, n] float hop counts, ``inf`` between disconnected nodes.
    """
    n = adj.shape[0]
    hops = np.full((n, n), np.inf)
    reached = np.eye(n, dtype=bool)
    frontier = reached.copy()
    hops[reached] = 0.0
    a = adj.astype(np.float32)
    depth = 0
    while frontier.any():
        depth += 1
        frontier = ((frontier.astype(np.float32) @ a) > 0) & ~reached
        hops[frontier] = depth
        reached |= frontier
    return hops


def _small_world(static: DSOMStatic) -> tuple[np.ndarray, np.ndarray]:
    adj = small_world_adjacency(static)
    hops = hop_distances(adj)
    if not np.isfinite(hops).all():  # cannot happen: the ring is connected
        raise RuntimeError("small-world graph is disconnected")
    return hops / max(hops.max(), 1.0), adj


_TOPOLOGIES: dict[str, Callable[[DSOMStatic], tuple[np.ndarray, np.ndarray]]] = {
    "grid1d": _grid1d,
    "grid2d": _grid2d,
    "small_world": _small_world,
}


@functools.lru_cache(maxsize=64)
def topology(static: DSOMStatic) -> Topology:
    """Build (once per static config) the normalised distance and adjacency matrices."""
    dist, adj = _TOPOLOGIES[static.topology](static)
    dist = np.asarray(dist, dtype=np.float32)
    adj = np.asarray(adj, dtype=bool)
    dist.setflags(write=False)
    adj.setflags(write=False)
    return Topology(dist=dist, adjacency=adj)
