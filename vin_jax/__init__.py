"""vin_jax: Value Iteration Networks and differentiable planners with options, in JAX.

The curated public API. Submodules hold the rest: ``vin_jax.gridworld``, ``four_rooms``, ``bfs``,
``datasets``, ``block_maps``, ``vin``, ``cnn``, ``reactive_cnn``, ``losses``, ``batching``,
``training``, ``evaluation``, ``options``, ``four_rooms_options``, ``hierarchy``,
``original_data``, ``plotting`` (imported on first use).
"""

import importlib

from vin_jax.bfs import (
    UNREACHABLE,
    distance_map,
    expert_labels,
    multi_source_distance,
    optimal_actions,
    shortest_path,
)
from vin_jax.datasets import Dataset, DatasetConfig
from vin_jax.evaluation import Rollout, rollout
from vin_jax.four_rooms import FourRoomsConfig, FourRoomsMap
from vin_jax.gridworld import GridMap, GridWorldConfig, observation
from vin_jax.moves import MOVE_NAMES, MOVES, NUM_MOVES, legal_moves, step
from vin_jax.training import TrainConfig
from vin_jax.vin import VINConfig, VINOutput

__version__ = "0.1.0"

_SUBMODULES = (
    "batching",
    "bfs",
    "block_maps",
    "checkpoints",
    "cnn",
    "datasets",
    "distributed",
    "evaluation",
    "four_rooms",
    "four_rooms_options",
    "gridworld",
    "hierarchy",
    "losses",
    "models",
    "moves",
    "options",
    "original_data",
    "plotting",
    "reactive_cnn",
    "training",
    "vin",
)


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f"vin_jax.{name}")
    raise AttributeError(f"module 'vin_jax' has no attribute {name!r}")


__all__ = [
    "MOVES",
    "MOVE_NAMES",
    "NUM_MOVES",
    "UNREACHABLE",
    "Dataset",
    "DatasetConfig",
    "FourRoomsConfig",
    "FourRoomsMap",
    "GridMap",
    "GridWorldConfig",
    "Rollout",
    "TrainConfig",
    "VINConfig",
    "VINOutput",
    "distance_map",
    "expert_labels",
    "legal_moves",
    "multi_source_distance",
    "observation",
    "optimal_actions",
    "rollout",
    "shortest_path",
    "step",
    *_SUBMODULES,
]
