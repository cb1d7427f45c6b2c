"""Planning with any planner of the protocol (:mod:`vin_jax.core.protocol`): one jittable core
and the host loop around it.

- :func:`plan_fn` ``(planner, *, max_steps) -> f(obstacles, *, start, goal) -> PlanResult``: pure, on
  batched arrays; works under ``jax.jit``, inside ``jax.vmap`` and inside one's own ``lax.scan``.
- :func:`plan`: from Python, on NumPy rows: checks the inputs, plans once per distinct (map, goal),
  pads the number of (map, goal) rows and of rollouts into power-of-two buckets (so calls of any
  size compile a handful of shapes), and runs them in chunks that fit in memory.

Both run the same two steps: ``prepare`` (the planner's plan of each (map, goal) and the BFS
distances) and ``follow`` (every rollout with the planner's executor, on the one rollout engine
:mod:`vin_jax.core.engine`).
"""

from __future__ import annotations

import dataclasses
import logging

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import checks, engine
from vin_jax.core.protocol import PlanMaps, PlanResult
from vin_jax.domains import bfs
from vin_jax.planners.dispatch import as_planner
from vin_jax.planners.rows import (
    bucket,
    budget_bucket,
    check_reachable,
    check_rows,
    check_traced_rows,
    groups,
    pad,
)
from vin_jax.planners.rules import check_rules

log = logging.getLogger(__name__)


# --- the jittable core ----------------------------------------------------------------------------


def _prepare(planner, obstacles, goal, corner_cutting: bool) -> tuple[PlanMaps, jax.Array]:
    """The planner's :class:`PlanMaps` and the BFS distances int32[U, H, W] of U (map, goal) rows."""
    maps = planner.prepare(obstacles, goal, corner_cutting=corner_cutting)
    dist = jax.vmap(lambda o, g: bfs.distance_map(o, g, corner_cutting))(obstacles, goal)
    return maps, dist


def _prepare_cached(planner, cache, obstacles, goal, corner_cutting: bool):
    """A staged planner's :class:`PlanMaps` of G goals on one cached map (obstacles bool[H, W],
    goal int32[G, 2]) and their BFS distances int32[G, H, W]."""
    maps = jax.vmap(lambda g: planner.prepare_query(cache, g, corner_cutting=corner_cutting))(goal)
    dist = jax.vmap(lambda g: bfs.distance_map(obstacles, g, corner_cutting))(goal)
    return maps, dist


def _prepare_map(planner, obstacles, corner_cutting: bool):
    return planner.prepare_map(obstacles, corner_cutting=corner_cutting)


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
    checks.check_int(max_steps, "max_steps", 1)
    return max_steps


def plan_fn(planner, *, max_steps: int, corner_cutting: bool = True, move_cost: str = "unit"):
    """A pure function ``f(obstacles, *, start, goal) -> PlanResult`` that rolls ``planner`` out.

    ``jax.jit(plan_fn(p, max_steps=m))(o, start=s, goal=g)`` equals ``vin_jax.plan(p, o, start=s,
    goal=g, budget=m)``; ``f`` works under ``jax.jit``, inside ``jax.vmap`` (over a further leading
    axis) and inside one's own ``lax.scan``. Each row is planned on its own (no de-duplication of
    (map, goal) rows under ``jit``).

    Args:
      planner: any planner of the protocol, a :class:`vin_jax.RestoredRun` or a run folder.
      max_steps: static; the primitive moves every rollout may take (``PlanResult.path`` has
        ``max_steps + 1`` cells).
      corner_cutting, move_cost: the moves' rule, as :func:`plan`; a rule the planner was not
        trained for is a ValueError here, before tracing.

    Returns:
      ``f(obstacles, *, start, goal) -> PlanResult`` of JAX arrays, with ``obstacles`` bool[B, H,
      W] (or 0/1 numbers), ``start`` and ``goal`` int32[B, 2], keyword-only (moves are symmetric:
      a swapped pair would plan without error). At trace time the dtypes and shapes are checked
      (a float cell is a ValueError: it would be truncated to another cell), and a concrete
      number map's values (0 and 1 only, no NaN); traced values are not (a traced number map is
      read as ``!= 0``): rows must be on the grid and off the obstacles (:func:`plan` checks
      them), and a pair whose goal cannot be reached comes back with ``length ==
      bfs.UNREACHABLE`` and ``reached`` False.
    """
    planner = check_rules(as_planner(planner), corner_cutting, move_cost)
    _check_max_steps(max_steps)

    def f(obstacles, *, start, goal) -> PlanResult:
        check_traced_rows(obstacles, start=start, goal=goal)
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
_prepare_map_jit = jax.jit(_prepare_map, static_argnames=("corner_cutting",))
_prepare_cached_jit = jax.jit(_prepare_cached, static_argnames=("corner_cutting",))


def compiled_shapes() -> int:
    """How many shapes :func:`plan`'s two jitted steps have compiled so far in this process (a
    diagnostic: calls of other sizes in the same buckets add none).

    Returns:
      int, the entries in the caches of its jitted steps together (``prepare``, ``follow``, and
      a staged planner's ``prepare_map`` and ``prepare_query``).
    """
    jitted = (_prepare_jit, _follow_jit, _prepare_map_jit, _prepare_cached_jit)
    return sum(f._cache_size() for f in jitted)


@jax.jit
def _lengths_at(dist, local, start):
    return dist[local, start[:, 0], start[:, 1]]


def clear_compiled() -> None:
    """Drop what :func:`plan`'s jitted steps compiled in this process (a diagnostic: a series of
    calls measured from cold, as ``benchmarks.plan_buckets`` does)."""
    for jitted in (_prepare_jit, _follow_jit, _prepare_map_jit, _prepare_cached_jit, _lengths_at):
        jitted.clear_cache()


# --- the host loop --------------------------------------------------------------------------------

_CELLS_PER_CALL = 1 << 22  # map cells a chunk of rollouts (or plans) holds at once


def _check_budget(budget) -> None:
    checks.check_int(budget, "budget", 1)


def plan(planner, obstacles, *, start, goal, budget: int | None = None,
         corner_cutting: bool = True, move_cost: str = "unit") -> PlanResult:  # fmt: skip
    """Roll ``planner`` out on B (map, start, goal) rows.

    Args:
      planner: any planner of the protocol (:func:`vin_jax.pretrained.load`,
        :class:`vin_jax.Planner`, :class:`vin_jax.HierarchyPlanner`, :class:`vin_jax.BFSPlanner`),
        a :class:`vin_jax.RestoredRun` or a run folder (:func:`vin_jax.planners.as_planner`).
      obstacles: bool (or 0/1 int) [B, H, W], or [H, W] shared by every row.
      start, goal: int[B, 2] (or [2]), keyword-only (a swapped pair would plan without error:
        moves are symmetric), on the grid and off the obstacles; each start must reach
        its goal.
      budget: primitive moves allowed to every row; None (default): twice the row's own optimum,
        the BFS length (or the planner's own, :meth:`min_budget`, where larger), at least 1.
      corner_cutting: the moves' corner rule, a bool (as the planner was trained).
      move_cost: ``"unit"`` (every move 1) or ``"octile"`` (a diagonal sqrt 2): the cost the
        planner's paths are to be shortest in. A (corner_cutting, move_cost) pair the planner
        was not trained for is a ValueError naming the pairs it was
        (:mod:`vin_jax.planners.rules`); the expert :class:`vin_jax.BFSPlanner` plans under all
        four. ``length`` and the default budget stay in moves (the BFS length).

    Returns:
      A :class:`PlanResult` of NumPy arrays. The planner plans once per distinct (map, goal) and
    every rollout follows its row's plan; the number of (map, goal) plans and of rollouts are
    padded to powers of two, so calls of other sizes reuse a handful of compiled shapes.
    """
    planner = check_rules(as_planner(planner), corner_cutting, move_cost)
    if budget is not None:
        _check_budget(budget)
    obstacles, goal, start = check_rows(obstacles, start=start, goal=goal)
    planner.check_maps(obstacles, goal)
    own = getattr(planner, "plan_rows", None)
    if own is not None:  # a planner with its own host path (the clusters' fast rollout)
        res = own(obstacles, start=start, goal=goal, budget=budget, corner_cutting=corner_cutting)
        if res is not None:
            return res
    n, h, w = obstacles.shape
    first, inverse = groups(obstacles, goal)
    u = len(first)
    g = bucket(u, cap=max(1, _CELLS_PER_CALL // (16 * h * w)))  # plans hold ~16 images a map
    r_cap = max(8, bucket(_CELLS_PER_CALL // (h * w), 1024))
    padded = -(-u // g) * g
    order = np.argsort(inverse, kind="stable")
    sorted_groups = inverse[order]
    # A staged planner (prepare_map, then prepare_query per goal) computes one cache per map and
    # plans every goal of the map on it: its chunks do not cross maps (groups() sorts by map).
    staged = hasattr(planner, "prepare_map") and hasattr(planner, "prepare_query")
    if staged:
        bits = np.packbits(obstacles[first].reshape(u, -1), axis=1)
        cuts = [0, *(np.flatnonzero(np.any(bits[1:] != bits[:-1], axis=1)) + 1), u]
        spans = [
            (i, min(i + g, b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)
            for i in range(a, b, g)
        ]  # fmt: skip
    else:  # every chunk of g (map, goal) plans at once, padded
        group_obstacles, group_goal = pad(obstacles[first], padded), pad(goal[first], padded)
        spans = [(i, i + g) for i in range(0, padded, g)]
    chunks = []  # (group offset, plans, rows) per chunk of at most g (map, goal) plans
    length = np.zeros(n, np.int32)
    cache = None
    for i, j in spans:
        if staged:
            o = obstacles[first[i]]
            if i in cuts:  # the first chunk of a map
                cache = _prepare_map_jit(planner, o, corner_cutting)
            goals = pad(goal[first[i:j]], g)
            maps, dist = _prepare_cached_jit(planner, cache, o, goals, corner_cutting)
        else:
            maps, dist = _prepare_jit(
                planner, group_obstacles[i:j], group_goal[i:j], corner_cutting
            )
        lo, hi = np.searchsorted(sorted_groups, [i, j])
        rows = order[lo:hi]
        if len(rows):  # padded to a bucket: one compiled shape for many row counts
            idx = pad(rows, bucket(len(rows), 1 << 30, least=8))
            length[rows] = np.asarray(_lengths_at(dist, inverse[idx] - i, start[idx]))[: len(rows)]
        chunks.append((i, maps, rows))
    check_reachable(length, start=start, goal=goal)
    warn = getattr(planner, "warn_horizon", None)
    if warn is not None:
        warn(length, (h, w))
    if budget is None:
        need = length
        own = planner.min_budget(obstacles, start=start, goal=goal, corner_cutting=corner_cutting)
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


__all__ = ["PlanResult", "clear_compiled", "compiled_shapes", "plan", "plan_fn"]
