"""Planning with any planner of the protocol (:mod:`vin_jax.planners.protocol`): one jittable core
and the host loop around it.

- :func:`plan_fn` ``(planner, *, max_steps) -> f(obstacles, goal, start) -> PlanResult``: pure, on
  batched arrays; works under ``jax.jit``, inside ``jax.vmap`` and inside one's own ``lax.scan``.
- :func:`plan`: from Python, on NumPy rows: checks the inputs, plans once per distinct (map, goal),
  pads the number of (map, goal) rows and of rollouts into power-of-two buckets (so calls of any
  size compile a handful of shapes), and runs them in chunks that fit in memory.

Both run the same two steps: ``prepare`` (the planner's plan of each (map, goal) and the BFS
distances) and ``follow`` (every rollout with the planner's executor, on the one rollout engine
:mod:`vin_jax.evaluation.engine`).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains import bfs
from vin_jax.evaluation import engine
from vin_jax.planners.dispatch import as_planner
from vin_jax.planners.flat import BFSPlanner
from vin_jax.planners.protocol import PlanMaps
from vin_jax.planners.rows import bucket, budget_bucket, check_rows, groups, pad

log = logging.getLogger(__name__)


class PlanResult(NamedTuple):
    """B rollouts (NumPy arrays from :func:`plan`, JAX arrays from :func:`plan_fn`).

    Attributes:
      reached: bool[B], the goal reached within the row's budget without hitting anything.
      steps: int32[B], primitive moves taken.
      decisions: int32[B], the planner's own choices (options and moves; ``steps`` for a flat
        planner).
      path: int32[B, T + 1, 2], the cell after each primitive move (row 0: the start), the last
        cell repeated after the end.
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


# --- the jittable core ----------------------------------------------------------------------------


def _prepare(planner, obstacles, goal, corner_cutting: bool) -> tuple[PlanMaps, jax.Array]:
    """The planner's :class:`PlanMaps` and the BFS distances int32[U, H, W] of U (map, goal) rows."""
    maps = planner.prepare(obstacles, goal, corner_cutting=corner_cutting)
    dist = jax.vmap(lambda o, g: bfs.distance_map(o, g, corner_cutting))(obstacles, goal)
    return maps, dist


def _follow(
    planner, maps: PlanMaps, group, obstacles, start, goal, budget, max_steps: int,
    corner_cutting: bool,
):  # fmt: skip
    """B rollouts; row b follows the plan ``group[b]`` of ``maps``: a :class:`PlanResult` whose
    ``length`` is left 0 (the caller's)."""
    rows = jax.tree.map(lambda x: x[group], maps)
    executor = dataclasses.replace(planner.executor(corner_cutting=corner_cutting), early_exit=True)

    def policy(obs, positions, goals):
        return planner.decide(rows, obs, positions, goals)

    tr = engine.batched_rollout(
        policy, obstacles, start, goal, max_steps, executor, rows.ctx, budget
    )
    value = rows.value
    if value is None and hasattr(planner, "start_value"):
        value = planner.start_value(obstacles, start, goal)
    return _result(tr, value, jnp.zeros_like(budget), budget)


def _result(tr: engine.Trace, value, length, budget) -> PlanResult:
    return PlanResult(
        tr.reached & (tr.steps <= budget), tr.steps, tr.decisions, tr.positions, tr.hit, value,
        length, tr.option_choices,
    )  # fmt: skip


def _check_max_steps(max_steps) -> int:
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps: expected an int >= 1, got {max_steps!r}")
    return max_steps


def plan_fn(planner, *, max_steps: int, corner_cutting: bool = True):
    """A pure function ``f(obstacles, goal, start) -> PlanResult`` that rolls ``planner`` out.

    ``obstacles`` bool[B, H, W], ``goal`` and ``start`` int32[B, 2]; every rollout runs at most
    ``max_steps`` (static) primitive moves. Under ``jax.jit``, ``jax.vmap`` (over a further
    leading axis) and ``lax.scan`` nothing is checked: rows must be on the grid and off the
    obstacles (:func:`plan` checks them), and a pair whose goal cannot be reached comes back with
    ``length == bfs.UNREACHABLE`` and ``reached`` False. Each row is planned on its own (no
    de-duplication of (map, goal) rows under ``jit``). ``jax.jit(plan_fn(p, max_steps=m))(o, g,
    s)`` equals ``vin_jax.plan(p, o, g, s, budget=m)``."""
    planner = as_planner(planner)
    _check_max_steps(max_steps)

    def f(obstacles, goal, start) -> PlanResult:
        obstacles = jnp.asarray(obstacles).astype(bool)
        goal, start = jnp.asarray(goal, jnp.int32), jnp.asarray(start, jnp.int32)
        _check_shapes(obstacles, goal, start)
        maps, dist = _prepare(planner, obstacles, goal, corner_cutting)
        n = start.shape[0]
        length = dist[jnp.arange(n), start[:, 0], start[:, 1]]
        budget = jnp.full(n, max_steps, jnp.int32)
        res = _follow(
            planner, maps, jnp.arange(n), obstacles, start, goal, budget, max_steps,
            corner_cutting,
        )  # fmt: skip
        return res._replace(length=length)

    return f


def _check_shapes(obstacles, goal, start) -> None:
    """Shape errors of :func:`plan_fn`'s arguments, at trace time."""
    if obstacles.ndim != 3:
        raise ValueError(f"obstacles: expected bool[B, H, W], got shape {obstacles.shape}")
    b = obstacles.shape[0]
    for name, a in (("goal", goal), ("start", start)):
        if a.shape != (b, 2):
            raise ValueError(f"{name}: expected int32[{b}, 2] (row, col), got shape {a.shape}")


# Jitted once per planner structure, shape and static argument (``planner`` is a pytree: its
# parameters are traced, its configs are the tree's static part).
_prepare_jit = jax.jit(_prepare, static_argnames=("corner_cutting",))
_follow_jit = jax.jit(_follow, static_argnames=("max_steps", "corner_cutting"))


def compiled_shapes() -> int:
    """How many shapes :func:`plan`'s two jitted steps have compiled so far in this process (a
    diagnostic: calls of other sizes in the same buckets add none)."""
    return _prepare_jit._cache_size() + _follow_jit._cache_size()


@jax.jit
def _lengths_at(dist, local, start):
    return dist[local, start[:, 0], start[:, 1]]


# --- the host loop --------------------------------------------------------------------------------

_CELLS_PER_CALL = 1 << 22  # map cells a chunk of rollouts (or plans) holds at once


def _check_budget(budget) -> None:
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ValueError(f"budget: expected None or an int >= 1, got {budget!r}")


def plan(planner, obstacles, goal, start, *, budget: int | None = None,
         corner_cutting: bool = True) -> PlanResult:  # fmt: skip
    """Roll ``planner`` out on B (map, goal, start) rows.

    Args:
      planner: any planner of the protocol (:func:`vin_jax.pretrained.load`,
        :class:`vin_jax.Planner`, :class:`vin_jax.HierarchyPlanner`, :class:`vin_jax.BFSPlanner`),
        a :class:`vin_jax.RestoredRun` or a run folder (:func:`vin_jax.planners.as_planner`).
      obstacles: bool (or 0/1 int) [B, H, W], or [H, W] shared by every row.
      goal, start: int[B, 2] (or [2]), on the grid and off the obstacles; each start must reach
        its goal.
      budget: primitive moves allowed to every row; None (default): twice the row's own optimum,
        the BFS length (or the planner's own, :meth:`min_budget`, where larger), at least 1.
      corner_cutting: the moves' corner rule (as the planner was trained).

    Returns:
      A :class:`PlanResult` of NumPy arrays. The planner plans once per distinct (map, goal) and
    every rollout follows its row's plan; the number of (map, goal) plans and of rollouts are
    padded to powers of two, so calls of other sizes reuse a handful of compiled shapes.
    """
    planner = as_planner(planner)
    if budget is not None:
        _check_budget(budget)
    obstacles, goal, start = check_rows(obstacles, goal, start)
    planner.check_maps(obstacles, goal)
    own = getattr(planner, "plan_rows", None)
    if own is not None:  # a planner with its own host path (the any-map hierarchy's map cache)
        return own(obstacles, goal, start, budget=budget, corner_cutting=corner_cutting)
    n, h, w = obstacles.shape
    first, inverse = groups(obstacles, goal)
    u = len(first)
    g = bucket(u, cap=max(1, _CELLS_PER_CALL // (16 * h * w)))  # plans hold ~16 images a map
    r_cap = max(8, bucket(_CELLS_PER_CALL // (h * w), 1024))
    padded = -(-u // g) * g
    group_obstacles, group_goal = pad(obstacles[first], padded), pad(goal[first], padded)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(0, padded + g, g))
    chunks = []  # (group offset, plans, distances, rows) per chunk of g (map, goal) plans
    length = np.zeros(n, np.int32)
    for j, i in enumerate(range(0, padded, g)):
        maps, dist = _prepare_jit(
            planner, group_obstacles[i : i + g], group_goal[i : i + g], corner_cutting
        )
        rows = order[bounds[j] : bounds[j + 1]]
        if len(rows):  # padded to a bucket: one compiled shape for many row counts
            idx = pad(rows, bucket(len(rows), 1 << 30, least=8))
            length[rows] = np.asarray(_lengths_at(dist, inverse[idx] - i, start[idx]))[: len(rows)]
        chunks.append((i, maps, rows))
    bad = length >= bfs.UNREACHABLE
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"start: row {i} {tuple(start[i].tolist())} cannot reach its goal "
            f"{tuple(goal[i].tolist())} (an unreachable pair)"
        )
    warn = getattr(planner, "warn_horizon", None)
    if warn is not None:
        warn(length, (h, w))
    if budget is None:
        need = length
        own = planner.min_budget(obstacles, goal, start, corner_cutting)
        if own is not None:
            need = np.maximum(need, np.where(np.asarray(own) < bfs.UNREACHABLE, own, 0))
        row_budget = np.maximum(2 * need, 1).astype(np.int32)
    else:
        row_budget = np.full(n, int(budget), np.int32)
    max_steps = budget_bucket(int(row_budget.max()))
    out = {
        "reached": np.zeros(n, bool),
        "steps": np.zeros(n, np.int32),
        "decisions": np.zeros(n, np.int32),
        "hit": np.zeros(n, bool),
        "path": np.zeros((n, max_steps + 1, 2), np.int32),
        "option_choices": np.zeros(n, np.int32),
    }
    value = None
    for i, maps, rows in chunks:
        r = bucket(len(rows), r_cap, least=8)
        for k in range(0, len(rows), r):
            part = rows[k : k + r]
            idx = pad(part, r)
            res = jax.device_get(
                _follow_jit(
                    planner, maps, inverse[idx] - i, obstacles[idx], start[idx], goal[idx],
                    row_budget[idx], max_steps, corner_cutting,
                )
            )  # fmt: skip
            m = len(part)
            for key in out:
                out[key][part] = np.asarray(getattr(res, key))[:m]
            if res.value is not None:
                if value is None:
                    value = np.zeros((n, h, w), np.float32)
                value[part] = np.asarray(res.value)[:m]
    return PlanResult(
        out["reached"], out["steps"], out["decisions"], out["path"], out["hit"], value, length,
        out["option_choices"],
    )  # fmt: skip


def expert_plan(obstacles, goal, start, *, corner_cutting: bool = True) -> PlanResult:
    """The BFS expert's shortest paths on the same rows as :func:`plan` (``value`` is minus the
    BFS distance, -inf where unreachable): ``plan(BFSPlanner(), ...)``."""
    return plan(BFSPlanner(), obstacles, goal, start, corner_cutting=corner_cutting)


__all__ = ["PlanResult", "compiled_shapes", "expert_plan", "plan", "plan_fn"]
