"""vin_jax: Value Iteration Networks and differentiable planners with options, in JAX."""

from vin_jax import bfs, gridworld, moves
from vin_jax.bfs import UNREACHABLE, distance_map, expert_labels, optimal_actions, shortest_path
from vin_jax.gridworld import GridMap, GridWorldConfig, observation
from vin_jax.moves import MOVE_NAMES, MOVES, NUM_MOVES, legal_moves, step

__version__ = "0.1.0"

__all__ = [
    "MOVES",
    "MOVE_NAMES",
    "NUM_MOVES",
    "UNREACHABLE",
    "GridMap",
    "GridWorldConfig",
    "bfs",
    "distance_map",
    "expert_labels",
    "gridworld",
    "legal_moves",
    "moves",
    "observation",
    "optimal_actions",
    "shortest_path",
    "step",
]
