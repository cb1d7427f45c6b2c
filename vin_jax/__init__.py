"""vin_jax: Value Iteration Networks and differentiable planners with options, in JAX.

The curated public API. The subpackages follow the paper's concepts:

- :mod:`vin_jax.domains`: moves, the grid world, four rooms, block maps, the BFS expert (pure JAX);
- :mod:`vin_jax.models`: the VIN, its fast VI path, the CNN baselines, one registry;
- :mod:`vin_jax.data`: imitation datasets, their cache, the original VIN paper's files;
- :mod:`vin_jax.training`: the config, losses, batching, checkpoints and the one training loop;
- :mod:`vin_jax.evaluation`: plan rollouts and the paper's success metrics;
- :mod:`vin_jax.options`: the grid world's 16 two-step options and their data;
- :mod:`vin_jax.hierarchy`: the four-rooms options, sub-controllers and metacontroller;
- :mod:`vin_jax.runs`: one training run end to end (:func:`train_and_evaluate`) and a run folder
  read back (:func:`restore_run`);
- :mod:`vin_jax.planners`: one planner protocol; ``plan`` on your own maps from Python,
  ``plan_fn`` from JAX (jit, vmap, scan), ``expert_plan`` (the BFS expert);
- :mod:`vin_jax.pretrained`: trained planners shipped in the package;
- :mod:`vin_jax.plotting` (matplotlib; imported explicitly).
"""

from vin_jax import (
    data,
    domains,
    evaluation,
    hierarchy,
    models,
    options,
    planners,
    pretrained,
    training,
)
from vin_jax.core.moves import MOVE_NAMES, MOVES, NUM_MOVES, legal_moves, step
from vin_jax.data.datasets import Dataset, DatasetConfig
from vin_jax.domains.bfs import (
    UNREACHABLE,
    distance_map,
    expert_labels,
    multi_source_distance,
    optimal_actions,
    shortest_path,
)
from vin_jax.domains.four_rooms import FourRoomsConfig, FourRoomsMap
from vin_jax.domains.gridworld import GridMap, GridWorldConfig, observation
from vin_jax.evaluation import Rollout, rollout
from vin_jax.models.vin import VINConfig, VINOutput
from vin_jax.planners import BFSPlanner, Planner, PlanResult, expert_plan, plan, plan_fn
from vin_jax.planners.hierarchy import HierarchyPlanner
from vin_jax.runs import RestoredRun, RunResult, restore_run, train_and_evaluate
from vin_jax.training import TrainConfig

# The one version number (pyproject.toml reads it): bumped when behaviour changes.
__version__ = "0.2.0"

__all__ = [
    "MOVES",
    "MOVE_NAMES",
    "NUM_MOVES",
    "UNREACHABLE",
    "BFSPlanner",
    "Dataset",
    "DatasetConfig",
    "FourRoomsConfig",
    "FourRoomsMap",
    "GridMap",
    "GridWorldConfig",
    "HierarchyPlanner",
    "PlanResult",
    "Planner",
    "RestoredRun",
    "Rollout",
    "RunResult",
    "TrainConfig",
    "VINConfig",
    "VINOutput",
    "data",
    "distance_map",
    "domains",
    "evaluation",
    "expert_labels",
    "expert_plan",
    "hierarchy",
    "legal_moves",
    "models",
    "multi_source_distance",
    "observation",
    "optimal_actions",
    "options",
    "plan",
    "plan_fn",
    "planners",
    "pretrained",
    "restore_run",
    "rollout",
    "runs",
    "shortest_path",
    "step",
    "train_and_evaluate",
    "training",
]
