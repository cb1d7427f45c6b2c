"""The bottom layer: the types every planner shares and the one rollout engine (like mctx's
``base.py``). Nothing here imports any other part of vin_jax.

- :mod:`~vin_jax.core.moves`: the 8 moves, their corner rule and :func:`~vin_jax.core.moves.step`;
- :mod:`~vin_jax.core.option_set`: options as pure functions of a per-map context;
- :mod:`~vin_jax.core.engine`: :class:`Executor`, :class:`Trace`, :func:`rollout`,
  :func:`batched_rollout` (fixed-length ``lax.scan`` with a done mask);
- :mod:`~vin_jax.core.protocol`: :class:`PlanMaps`, :class:`PlanResult`, the planner protocol and
  :func:`register_planner`.

Argument order, everywhere in vin_jax: ``start`` comes before ``goal``. The planning entry points
(:func:`vin_jax.plan`, :func:`vin_jax.plan_fn`'s function, :func:`vin_jax.testing.check_planner`)
take both keyword-only (``start=``, ``goal=``), since moves are symmetric and a swapped pair would
otherwise plan without complaint.
"""

from vin_jax.core import engine, moves, option_set, protocol
from vin_jax.core.engine import (
    MOVES_ONLY,
    BatchPolicy,
    Executor,
    Policy,
    Trace,
    batched_rollout,
    bucket_budget,
    rollout,
)
from vin_jax.core.option_set import OptionSet, TabularOptions, tabular_options
from vin_jax.core.protocol import (
    PlanMaps,
    PlannerProtocol,
    PlanResult,
    is_planner,
    register_planner,
)

__all__ = [
    "MOVES_ONLY",
    "BatchPolicy",
    "Executor",
    "OptionSet",
    "PlanMaps",
    "PlanResult",
    "PlannerProtocol",
    "Policy",
    "TabularOptions",
    "Trace",
    "batched_rollout",
    "bucket_budget",
    "engine",
    "is_planner",
    "moves",
    "option_set",
    "protocol",
    "register_planner",
    "rollout",
    "tabular_options",
]
