"""vin_jax: Value Iteration Networks and differentiable planners with options, in JAX.

One level of public names, the ones a user starts from (as in mctx). Everything else stays
reachable in its package, layered bottom up (each imports only those below it):

- :mod:`vin_jax.core`: the shared types (:class:`PlanMaps`, :class:`PlanResult`,
  :class:`~vin_jax.core.Trace`, :class:`~vin_jax.core.OptionSet`), the moves and the one rollout
  engine;
- :mod:`vin_jax.domains`: the grid world, four rooms, rooms worlds, block maps, map families and the
  BFS expert (pure JAX);
- :mod:`vin_jax.models`: the VIN, its fast VI path, the CNN baselines, max-propagation and the gated
  planner; one way in, ``models.make(config)``;
- :mod:`vin_jax.data`, :mod:`vin_jax.evaluation`, :mod:`vin_jax.training`: datasets, metrics and
  model rollouts, the one training loop;
- :mod:`vin_jax.options`, :mod:`vin_jax.hierarchy`: the grid world's two-step options, the
  four-rooms and rooms hierarchies;
- :mod:`vin_jax.planners`: the planners of the protocol and planning with any of them;
- :mod:`vin_jax.pretrained`, :mod:`vin_jax.pipelines`, :mod:`vin_jax.testing` (the conformance
  kit), :mod:`vin_jax.plotting` (matplotlib).

Argument order: ``start`` before ``goal`` everywhere; the planning entry points take both
keyword-only (``plan(planner, obstacles, start=..., goal=...)``): moves are symmetric, so a
swapped pair would otherwise plan without complaint.
"""

from vin_jax import (  # noqa: F401  (subpackages, reachable as attributes; not in __all__)
    core,
    data,
    domains,
    evaluation,
    hierarchy,
    models,
    options,
    planners,
    pretrained,
    testing,
    training,
)
from vin_jax.core import PlanMaps, PlannerProtocol, PlanResult, register_planner
from vin_jax.data.datasets import DatasetConfig
from vin_jax.domains.gridworld import GridWorldConfig
from vin_jax.models.vin import VINConfig
from vin_jax.planners import (
    BFSPlanner,
    HierarchyPlanner,
    Planner,
    plan,
    plan_fn,
)
from vin_jax.runs import RestoredRun, restore_run, train_and_evaluate
from vin_jax.training import TrainConfig

# The one version number (pyproject.toml reads it): bumped when behaviour changes.
__version__ = "0.3.0"

__all__ = [
    "BFSPlanner",
    "DatasetConfig",
    "GridWorldConfig",
    "HierarchyPlanner",
    "PlanMaps",
    "PlanResult",
    "Planner",
    "PlannerProtocol",
    "RestoredRun",
    "TrainConfig",
    "VINConfig",
    "plan",
    "plan_fn",
    "pretrained",
    "register_planner",
    "restore_run",
    "testing",
    "train_and_evaluate",
]
