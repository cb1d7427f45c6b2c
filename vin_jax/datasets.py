"""Imitation datasets: maps, (start, goal) pairs, and every (state, expert action) along each path.

The layout (also the ``.npz`` layout on disk; one row per map, pair or sample):

    obstacles     bool[N, H, W]     one obstacle configuration per map
    pair_map      int32[P]          the map of each (start, goal) pair
    start         int32[P, 2]       (row, col)
    goal          int32[P, 2]
    length        int32[P]          BFS shortest-path length start -> goal (>= 1)
    sample_pair   int32[S]          the pair each sample comes from (samples of a pair are contiguous,
                                    in path order)
    position      int32[S, 2]       the agent's cell
    label         int32[S]          the expert's move (lowest-index optimal move, see vin_jax.bfs)
    optimal       bool[S, 8]        every optimal move at that cell
    distance      int32[S]          BFS distance from that cell to the goal (>= 1)
"""

from __future__ import annotations

import jax
from flax import struct


@struct.dataclass
class Dataset:
    """Maps, pairs and samples; see the module docstring for shapes and dtypes."""

    obstacles: jax.Array
    pair_map: jax.Array
    start: jax.Array
    goal: jax.Array
    length: jax.Array
    sample_pair: jax.Array
    position: jax.Array
    label: jax.Array
    optimal: jax.Array
    distance: jax.Array

    @property
    def num_maps(self) -> int:
        return int(self.obstacles.shape[0])

    @property
    def num_pairs(self) -> int:
        return int(self.pair_map.shape[0])

    @property
    def num_samples(self) -> int:
        return int(self.label.shape[0])
