"""Planners: one protocol (:mod:`~vin_jax.core.protocol`), the planners of one network and the
BFS expert (:mod:`~vin_jax.planners.flat`), and planning with any of them
(:mod:`~vin_jax.planners.core`: :func:`plan` from Python, :func:`plan_fn` from JAX). The four-rooms
hierarchy's planner lives with the hierarchy (:mod:`vin_jax.planners.hierarchy`)."""

from vin_jax.core.protocol import PlanMaps, PlannerProtocol, is_planner, register_planner
from vin_jax.planners.core import PlanResult, expert_plan, plan, plan_fn
from vin_jax.planners.dispatch import as_planner
from vin_jax.planners.flat import BFSPlanner, HorizonWarning, Planner

__all__ = [
    "BFSPlanner",
    "HorizonWarning",
    "PlanMaps",
    "PlanResult",
    "Planner",
    "PlannerProtocol",
    "as_planner",
    "expert_plan",
    "is_planner",
    "plan",
    "plan_fn",
    "register_planner",
]
