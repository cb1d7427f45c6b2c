"""Planners: one protocol (:mod:`~vin_jax.planners.protocol`), the planners of one network and the
BFS expert (:mod:`~vin_jax.planners.flat`), and planning with any of them
(:mod:`~vin_jax.planners.core`: :func:`plan` from Python, :func:`plan_fn` from JAX). The four-rooms
hierarchy's planner lives with the hierarchy (:mod:`vin_jax.hierarchy.planner`)."""

from vin_jax.planners.core import (
    PlanResult,
    clear_compiled,
    compiled_shapes,
    expert_plan,
    plan,
    plan_fn,
)
from vin_jax.planners.dispatch import as_planner
from vin_jax.planners.flat import BFSPlanner, HorizonWarning, Planner
from vin_jax.planners.protocol import PlanMaps, PlannerProtocol, is_planner, register_planner

__all__ = [
    "BFSPlanner",
    "HorizonWarning",
    "PlanMaps",
    "PlanResult",
    "Planner",
    "PlannerProtocol",
    "as_planner",
    "clear_compiled",
    "compiled_shapes",
    "expert_plan",
    "is_planner",
    "plan",
    "plan_fn",
    "register_planner",
]
