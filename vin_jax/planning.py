"""One call to plan on your own maps: a trained planner (or the BFS expert) rolled out from many
starts, batched and jitted, planning once per (map, goal).

    result = vin_jax.plan(planner, obstacles, goal, start)   # bool[B, H, W], int[B, 2], int[B, 2]
    result.reached, result.steps, result.path, result.value
    best = vin_jax.expert_plan(obstacles, goal, start)        # the BFS shortest paths

A :class:`Planner` is a model config, its parameters and whether it is an options metacontroller
(8 moves + the 16 two-step grid options); :func:`vin_jax.pretrained.load` and
:func:`vin_jax.restore_run` give one.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.domains import bfs
from vin_jax.domains.gridworld import observation
from vin_jax.evaluation import engine
from vin_jax.models import vin
from vin_jax.options.rollout import grid_executor


@dataclasses.dataclass(frozen=True)
class Planner:
    """A trained planner.

    Attributes:
      model_config: the model's config (a VIN, CNN or reactive CNN config).
      params: its parameters (not compared or hashed).
      options: a metacontroller whose actions are the 8 moves then the 16 grid options.
      metadata: what is known about it (command, date, measured figure; not compared).
    """

    model_config: models.ModelConfig
    params: Any = dataclasses.field(compare=False, repr=False)
    options: bool = False
    metadata: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.model_config, tuple(cls for cls, _ in models.MODELS.values())):
            raise ValueError(
                f"model_config: expected one of {sorted(models.MODELS)}, "
                f"got {type(self.model_config).__name__}"
            )
        need = 24 if self.options else 8
        if self.model_config.num_actions < need:
            raise ValueError(
                f"model_config: {self.model_config.num_actions} actions, but a "
                f"{'metacontroller over 8 moves + 16 options' if self.options else 'flat planner'}"
                f" needs {need}"
            )


class PlanResult(NamedTuple):
    """B rollouts (NumPy arrays).

    Attributes:
      reached: bool[B], the goal reached within the budget without hitting anything.
      steps: int32[B], primitive moves taken.
      decisions: int32[B], the planner's own choices (options and moves; ``steps`` for a flat
        planner).
      path: int32[B, T + 1, 2], the cell after each primitive move (row 0: the start), the last
        cell repeated after the end.
      hit: bool[B], the rollout ended on a blocked move.
      value: float32[B, H, W] the planner's value image for the (map, goal), or None.
      length: int32[B], the BFS shortest-path length of each pair.
    """

    reached: np.ndarray
    steps: np.ndarray
    decisions: np.ndarray
    path: np.ndarray
    hit: np.ndarray
    value: np.ndarray | None
    length: np.ndarray


def _check(obstacles, goal, start) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    obstacles = np.asarray(obstacles)
    if obstacles.ndim == 2:
        obstacles = obstacles[None]
    if obstacles.ndim != 3 or obstacles.dtype != np.bool_:
        raise ValueError(f"obstacles: expected bool[B, H, W], got {obstacles.dtype}{obstacles.shape}")
    goal, start = np.asarray(goal), np.asarray(start)
    goal, start = (x[None] if x.ndim == 1 else x for x in (goal, start))
    b = max(len(obstacles), len(goal), len(start))
    out = []
    for name, a in (("obstacles", obstacles), ("goal", goal), ("start", start)):
        if len(a) not in (1, b):
            raise ValueError(f"{name}: batch of {len(a)}, expected 1 or {b}")
        out.append(np.broadcast_to(a, (b, *a.shape[1:])))
    obstacles, goal, start = out
    for name, a in (("goal", goal), ("start", start)):
        if a.shape != (b, 2) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{name}: expected int[{b}, 2] (row, col), got {a.dtype}{a.shape}")
        bfs.check_cell(obstacles, a, name)
    return tuple(np.ascontiguousarray(x) for x in (obstacles, goal.astype(np.int32), start.astype(np.int32)))


def _groups(obstacles: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(indices of one row per distinct (map, goal), the group of every row)."""
    keys = np.concatenate([np.packbits(obstacles.reshape(len(obstacles), -1), axis=1),
                           goal.astype(np.int32).view(np.uint8).reshape(len(goal), -1)], axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def _lengths(obstacles, goal, start, corner_cutting: bool) -> np.ndarray:
    first, inverse = _groups(obstacles, goal)
    dist, _ = bfs.goal_maps(obstacles[first], goal[first], corner_cutting)
    length = dist[inverse, start[:, 0], start[:, 1]]
    bad = length >= bfs.UNREACHABLE
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"start: row {i} {tuple(start[i].tolist())} cannot reach its goal "
            f"{tuple(goal[i].tolist())} (an unreachable pair)"
        )
    return length.astype(np.int32)


@functools.partial(jax.jit, static_argnames=("config", "num_actions"))
def _plan_maps(params, obstacles, goal, *, config, num_actions: int):
    """Action maps int32[U, H, W] and value images float32[U, H, W] of a VIN without the agent
    channel, one forward pass per (map, goal)."""
    x = jax.vmap(lambda o, g: observation(o, g, g, False))(obstacles, goal)
    out = vin.apply(params, x, goal, config)
    return jnp.argmax(out.policy_logits[..., :num_actions], axis=-1), out.value


@functools.partial(jax.jit, static_argnames=("executor", "max_steps"))
def _follow_maps(action_maps, obstacles, start, goal, *, executor, max_steps: int):
    def policy(obs, positions, goals):
        return action_maps[jnp.arange(action_maps.shape[0]), positions[:, 0], positions[:, 1]]

    return engine.batched_rollout(policy, obstacles, start, goal, max_steps, executor)


def plan(
    planner: Planner,
    obstacles,
    goal,
    start,
    *,
    budget: int | None = None,
    corner_cutting: bool = True,
) -> PlanResult:
    """Roll ``planner`` out on B (map, goal, start) rows.

    Args:
      planner: a :class:`Planner`.
      obstacles: bool[B, H, W] (or [H, W], shared by every row).
      goal, start: int[B, 2] (or [2]), on the grid and off the obstacles; each start must reach
        its goal.
      budget: primitive moves allowed (default: twice the longest BFS path of the batch).
      corner_cutting: the moves' corner rule (as the planner was trained).

    A VIN without the agent channel runs one forward pass per distinct (map, goal) and follows
    its action map from every start of that pair; other models run one pass per step.
    """
    if not isinstance(planner, Planner):
        raise ValueError(f"planner: expected a Planner, got {type(planner).__name__}")
    obstacles, goal, start = _check(obstacles, goal, start)
    length = _lengths(obstacles, goal, start, corner_cutting)
    if budget is None:
        budget = max(2 * int(length.max()), 1)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget: expected an int >= 1, got {budget!r}")
    max_steps = engine.bucket_budget(budget)
    executor = (
        grid_executor(corner_cutting) if planner.options else engine.Executor(corner_cutting=corner_cutting)
    )
    cfg = planner.model_config
    steps_cap = jnp.full(len(start), budget, jnp.int32)
    value = None
    if isinstance(cfg, vin.VINConfig) and not cfg.include_agent:
        first, inverse = _groups(obstacles, goal)
        maps, values = _plan_maps(
            planner.params, jnp.asarray(obstacles[first]), jnp.asarray(goal[first]),
            config=cfg, num_actions=executor.num_actions,
        )  # fmt: skip
        maps, value = maps[inverse], np.asarray(values)[inverse]
        tr = _follow_maps(
            maps, jnp.asarray(obstacles), jnp.asarray(start), jnp.asarray(goal),
            executor=executor, max_steps=max_steps,
        )  # fmt: skip
    else:
        tr = engine.model_rollouts(
            planner.params, jnp.asarray(obstacles), jnp.asarray(start), jnp.asarray(goal),
            steps_cap, apply_fn=models.apply_fn(cfg), include_agent=cfg.include_agent,
            plan_once=False, executor=executor, max_steps=max_steps,
        )  # fmt: skip
    tr = jax.device_get(tr)
    steps = np.asarray(tr.steps)
    reached = np.asarray(tr.reached) & (steps <= budget)
    return PlanResult(
        reached, steps, np.asarray(tr.decisions), np.asarray(tr.positions), np.asarray(tr.hit),
        value, length,
    )  # fmt: skip


def expert_plan(obstacles, goal, start, *, corner_cutting: bool = True) -> PlanResult:
    """The BFS expert's shortest paths on the same rows as :func:`plan` (``value`` is minus the
    BFS distance, -inf where unreachable)."""
    obstacles, goal, start = _check(obstacles, goal, start)
    length = _lengths(obstacles, goal, start, corner_cutting)
    first, inverse = _groups(obstacles, goal)
    dist, optimal = bfs.goal_maps(obstacles[first], goal[first], corner_cutting)
    labels = np.where(optimal.any(-1), optimal.argmax(-1), 0).astype(np.int32)
    max_steps = engine.bucket_budget(max(int(length.max()), 1))
    tr = jax.device_get(
        _follow_maps(
            jnp.asarray(labels[inverse]), jnp.asarray(obstacles), jnp.asarray(start),
            jnp.asarray(goal), executor=engine.Executor(corner_cutting=corner_cutting),
            max_steps=max_steps,
        )
    )  # fmt: skip
    value = np.where(dist < bfs.UNREACHABLE, -dist.astype(np.float32), -np.inf)[inverse]
    return PlanResult(
        np.asarray(tr.reached), np.asarray(tr.steps), np.asarray(tr.steps),
        np.asarray(tr.positions), np.asarray(tr.hit), value, length,
    )  # fmt: skip


__all__ = ["PlanResult", "Planner", "expert_plan", "plan"]
