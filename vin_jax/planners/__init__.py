"""Planners of the one protocol (:mod:`vin_jax.core.protocol`) and planning with any of them.

- :mod:`~vin_jax.planners.flat`: :class:`Planner` (one network: a VIN, a CNN, max-propagation,
  the gated planner, an options metacontroller) and :class:`BFSPlanner` (the BFS expert);
- :mod:`~vin_jax.planners.hierarchy`: :class:`HierarchyPlanner`, the one hierarchy (options from a
  decomposition of the map, their models computed once per map, a choice among them), with its
  decompositions :class:`ClusterOptions` (any map, HPA*-style: :mod:`~vin_jax.planners.any_map`),
  :class:`RoomOptions` and :class:`FourRoomsOptions` (rooms worlds, the report's four rooms:
  :mod:`~vin_jax.planners.rooms`);
- :mod:`~vin_jax.planners.core`: :func:`plan` from Python, :func:`plan_fn` from JAX;
- :mod:`~vin_jax.planners.dispatch`: :func:`as_planner` (a planner, a run or a run folder).

The BFS expert's shortest paths are ``plan(BFSPlanner(), obstacles, start=..., goal=...)``.
"""

from vin_jax.core.protocol import (
    PlanMaps,
    PlannerProtocol,
    PlanResult,
    is_planner,
    register_planner,
)
from vin_jax.hierarchy.clusters import ClusterConfig
from vin_jax.planners.any_map import ClusterOptions
from vin_jax.planners.core import clear_compiled, compiled_shapes, plan, plan_fn
from vin_jax.planners.dispatch import as_planner
from vin_jax.planners.flat import BFSPlanner, HorizonWarning, Planner
from vin_jax.planners.hierarchy import HierarchyPlanner
from vin_jax.planners.rooms import FourRoomsOptions, RoomOptions

__all__ = [
    "ClusterConfig",
    "ClusterOptions",
    "FourRoomsOptions",
    "BFSPlanner",
    "HierarchyPlanner",
    "HorizonWarning",
    "PlanMaps",
    "PlanResult",
    "Planner",
    "PlannerProtocol",
    "RoomOptions",
    "as_planner",
    "clear_compiled",
    "compiled_shapes",
    "is_planner",
    "plan",
    "plan_fn",
    "register_planner",
]
