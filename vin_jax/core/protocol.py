"""The planner protocol: what every planner (a VIN, a CNN, the max-propagation planner, an options
metacontroller, the four-rooms hierarchy, the BFS expert) is to :func:`vin_jax.plan`.

A planner is a value: a frozen dataclass whose parameters are pytree leaves and whose other fields
(configs, flags) are static, registered with :func:`register_planner`, so it can be passed through
``jax.jit`` and ``jax.vmap`` like any pytree. It plans a batch of (map, goal) rows at once and
says which executor (:class:`vin_jax.core.engine.Executor`) runs its actions:

    maps = planner.prepare(obstacles, goal, corner_cutting=True)   # bool[U, H, W], int32[U, 2]
    actions = planner.decide(rows, obstacles, positions, goals)      # int32[B] (rows: maps gathered)
    executor = planner.executor(corner_cutting=True)

A planner may add ``plan_rows(obstacles, *, start, goal, budget, corner_cutting) -> PlanResult``,
a host path of its own that :func:`vin_jax.plan` hands the checked rows to (the any-map
hierarchy: one cache of option models per distinct map, shared by every query on it).

``prepare`` runs once per distinct (map, goal) and may compute everything the rollout reads (a
VIN without the agent channel: its action map at every cell; the hierarchy: its metacontroller's
choices and every option's moves); ``decide`` is called at every step of the rollout on the rows
of :class:`PlanMaps` gathered to the rollouts (a planner that reads the agent's cell, e.g. a VIN
with the agent channel, runs its network there).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax
import numpy as np

from vin_jax.core import engine


class PlanMaps(NamedTuple):
    """What a planner computes once per (map, goal) (leading axis U, one row per (map, goal)).

    Attributes:
      actions: int32[U, H, W], the action (an index into the executor's actions) at every cell,
        or None for a planner that decides from the agent's cell at every step.
      value: float32[U, H, W], the planner's value image, or None.
      ctx: the executor's option-set context (any pytree, leading axis U), or None.
      extra: anything else ``decide`` reads (a pytree, leading axis U), or None.
    """

    actions: jax.Array | None
    value: jax.Array | None
    ctx: Any = None
    extra: Any = None


class PlanResult(NamedTuple):
    """B rollouts (NumPy arrays from :func:`plan`, JAX arrays from :func:`plan_fn`).

    Attributes:
      reached: bool[B], the goal reached within the row's budget without hitting anything.
      steps: int32[B], primitive moves taken.
      decisions: int32[B], the planner's own choices (options and moves; ``steps`` for a flat
        planner).
      path: int32[B, T + 1, 2], the cell after each primitive move (row 0: the start), the last
        cell repeated after the end. From :func:`vin_jax.plan`, ``T`` is the power of two >= the
        largest row budget, at least 8 (:func:`vin_jax.planners.rows.budget_bucket`: with the
        default budget, twice the longest optimum rounded up; with ``budget=m``, ``m`` rounded
        up), so a handful of lengths compile; from :func:`vin_jax.plan_fn`, ``T`` is
        ``max_steps``. Steps past a row's own budget repeat its last cell.
      hit: bool[B], the rollout ended on a blocked move.
      value: float32[B, H, W], the planner's value image for the row's (map, goal) (for a planner
        that reads the agent's cell: at the start), or None for a planner without one.
      length: int32[B], the BFS shortest-path length of each pair (``bfs.UNREACHABLE`` where the
        goal cannot be reached: only :func:`plan_fn` lets such rows through).
      option_choices: int32[B], how many of the decisions were options (0 for a flat planner).
    """

    reached: Any
    steps: Any
    decisions: Any
    path: Any
    hit: Any
    value: Any
    length: Any
    option_choices: Any = None


@runtime_checkable
class PlannerProtocol(Protocol):
    """The protocol (see the module docstring). ``check_maps`` and ``min_budget`` are host-side."""

    def prepare(self, obstacles: jax.Array, goal: jax.Array, *, corner_cutting: bool) -> PlanMaps:
        """Pure and jittable: the planner's per-(map, goal) work, done once per row.

        Args:
          obstacles: bool[U, H, W], the distinct maps.
          goal: int32[U, 2], (row, col) of each row's goal.
          corner_cutting: static bool, the moves' corner rule.

        Returns:
          A :class:`PlanMaps` with leading axis U.
        """
        ...

    def decide(
        self, maps: PlanMaps, obstacles: jax.Array, positions: jax.Array, goals: jax.Array
    ) -> jax.Array:
        """Pure and jittable: the action of B rollouts at their current cells.

        Args:
          maps: the :class:`PlanMaps` of :meth:`prepare`, gathered to the B rollouts' rows.
          obstacles: bool[B, H, W].
          positions: int32[B, 2], each rollout's current cell.
          goals: int32[B, 2].

        Returns:
          int32[B], each rollout's action (an index into the executor's actions).
        """
        ...

    def executor(self, *, corner_cutting: bool) -> engine.Executor:
        """The (static, hashable) executor of the planner's actions.

        Args:
          corner_cutting: bool, the moves' corner rule.

        Returns:
          A :class:`vin_jax.core.engine.Executor`.
        """
        ...

    def check_maps(self, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """Host-side: ValueError (naming the argument) for maps the planner cannot plan on.

        Args:
          obstacles: bool[B, H, W] (NumPy), the maps.
          goal: int[B, 2] (NumPy), the goals.
        """
        ...

    def min_budget(
        self, obstacles: np.ndarray, *, start: np.ndarray, goal: np.ndarray, corner_cutting: bool
    ) -> np.ndarray | None:
        """Host-side: the primitive moves the planner's own optimum needs.

        :func:`vin_jax.plan`'s default budget is twice the larger of this and the BFS length.

        Args:
          obstacles: bool[B, H, W] (NumPy).
          start, goal: int[B, 2] (NumPy).
          corner_cutting: bool, the moves' corner rule.

        Returns:
          int[B], or None: the BFS length is the planner's optimum.
        """
        ...


def is_planner(x: Any) -> bool:
    """Whether ``x`` implements :class:`PlannerProtocol`.

    Args:
      x: anything.

    Returns:
      bool, True for a dataclass that implements the protocol.
    """
    return isinstance(x, PlannerProtocol) and dataclasses.is_dataclass(x)


def check_registered(x: Any) -> None:
    """ValueError naming :func:`register_planner` when the planner ``x`` is not a registered pytree.

    Such a planner could not be passed to ``jax.jit`` as an argument.

    Args:
      x: a dataclass of the planner protocol.
    """
    if jax.tree_util.all_leaves([x]):
        name = type(x).__name__
        raise ValueError(
            f"planner: {name} is a dataclass of the planner protocol but not a registered "
            f"pytree; register it once with vin_jax.planners.register_planner({name}, "
            f"data_fields) (data_fields: its parameter fields, () for none)"
        )


def _copy(obj, **changes):
    """A copy of the frozen dataclass ``obj`` with ``changes``, without ``__post_init__`` (its
    checks ran when ``obj`` was made; JAX unflattens with tracers and placeholders)."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(changes)
    return new


def register_planner(cls: type, data_fields: tuple[str, ...]) -> type:
    """Register the frozen dataclass ``cls`` as a pytree (a planner of the protocol).

    Two planners that differ only in their parameters (and in fields declared ``compare=False``,
    such as metadata) share a tree structure, so a jitted function compiles once for both.

    Args:
      cls: a frozen dataclass implementing :class:`PlannerProtocol`.
      data_fields: the fields holding parameter pytrees (or None): the pytree's children; every
        other field is static (hashed, compared).

    Returns:
      ``cls``, registered (usable as a decorator's result).
    """
    if not dataclasses.is_dataclass(cls):
        raise ValueError(f"cls: expected a dataclass, got {cls!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    missing = set(data_fields) - names
    if missing:
        raise ValueError(f"data_fields: {sorted(missing)} are not fields of {cls.__name__}")

    def flatten(p):
        children = tuple(getattr(p, f) for f in data_fields)
        # The static part: the planner without its parameters. Its equality and hash are the
        # dataclass's, over the compared fields (configs and flags).
        return children, _copy(p, **dict.fromkeys(data_fields))

    def unflatten(aux, children):
        return _copy(aux, **dict(zip(data_fields, children, strict=True)))

    jax.tree_util.register_pytree_node(cls, flatten, unflatten)
    return cls


__all__ = [
    "PlanMaps",
    "PlanResult",
    "PlannerProtocol",
    "check_registered",
    "is_planner",
    "register_planner",
]
