"""One call to plan on your own maps: a trained planner (or the BFS expert) rolled out from many
starts, batched and jitted, planning once per (map, goal).

    result = vin_jax.plan(planner, obstacles, goal, start)   # bool[B, H, W], int[B, 2], int[B, 2]
    result.reached, result.steps, result.path, result.value
    best = vin_jax.expert_plan(obstacles, goal, start)        # the BFS shortest paths

A :class:`Planner` is a model config, its parameters and whether it is an options metacontroller
(8 moves + the 16 two-step grid options); :func:`vin_jax.pretrained.load` and
:func:`vin_jax.restore_run` give one.

A :class:`HierarchyPlanner` is the four-rooms hierarchy (:mod:`vin_jax.hierarchy`): a
metacontroller VIN choosing among the 9 options and the 9 sub-controller VINs that execute them
(either level may be the exact expert instead). :func:`plan` takes it on four-rooms maps of its
size; :meth:`HierarchyPlanner.from_run` reads a finished ``experiments.four_rooms`` run folder and
:func:`vin_jax.pretrained.load` a shipped one.

    planner = vin_jax.HierarchyPlanner.from_run("runs/four_rooms/quick")
    result = vin_jax.plan(planner, obstacles, goal, start)   # bool[B, 33, 33] four-rooms maps
    result.decisions                                          # options invoked
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.domains import bfs
from vin_jax.domains import four_rooms as fr
from vin_jax.domains.gridworld import observation
from vin_jax.evaluation import engine
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.integrity import read_json
from vin_jax.models import vin
from vin_jax.options.rollout import grid_executor
from vin_jax.runs import restore_run

log = logging.getLogger(__name__)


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


@dataclasses.dataclass(frozen=True)
class HierarchyPlanner:
    """The four-rooms hierarchy as a planner: a metacontroller choosing among the 9 options
    (:mod:`vin_jax.hierarchy.options`) and one sub-controller per option executing it.

    Attributes:
      sub_config: the sub-controller VIN's config (8 moves, no agent channel;
        :func:`vin_jax.hierarchy.controllers.sub_config`), or None with ``sub_params`` None: the
        exact BFS sub-policies.
      sub_params: the 9 sub-controllers' parameters stacked on a leading axis of 9 (as
        :func:`vin_jax.hierarchy.controllers.init_subcontrollers`), or None (not compared).
      meta_config: the metacontroller VIN's config
        (:func:`vin_jax.hierarchy.controllers.meta_config`), or None with ``meta_params`` None:
        the SMDP expert's choices.
      meta_params: its parameters, or None (not compared).
      size: the side of the four-rooms maps it plans on (odd, >= 7; the paper: 33).
      option_cap: moves before a running option is stopped (None: twice the room side, the
        experiment's default).
      metadata: what is known about it (command, date, measured figure; not compared).
    """

    sub_config: vin.VINConfig | None
    sub_params: Any = dataclasses.field(compare=False, repr=False)
    meta_config: vin.VINConfig | None = None
    meta_params: Any = dataclasses.field(default=None, compare=False, repr=False)
    size: int = 33
    option_cap: int | None = None
    metadata: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if isinstance(self.size, bool) or not isinstance(self.size, int):
            raise ValueError(f"size: expected an odd int >= 7, got {self.size!r}")
        fr.FourRoomsConfig(size=self.size, max_gaps=0)  # odd and >= 7
        if self.option_cap is None:
            object.__setattr__(self, "option_cap", 2 * (self.size // 2))
        hier.four_rooms_executor(self.option_cap)  # an int >= 1
        if (self.sub_config is None) != (self.sub_params is None):
            raise ValueError("sub_config: give both sub_config and sub_params, or neither (exact)")
        if (self.meta_config is None) != (self.meta_params is None):
            raise ValueError(
                "meta_config: give both meta_config and meta_params, or neither (exact)"
            )
        cfg = self.sub_config
        if cfg is not None and (
            not isinstance(cfg, vin.VINConfig) or cfg.num_actions != 8 or cfg.include_agent
        ):
            raise ValueError(
                "sub_config: expected a sub-controller vin.VINConfig (8 moves, no agent channel), "
                f"got {cfg!r}"
            )
        if cfg is not None:
            leaves = jax.tree.leaves(self.sub_params)
            lead = {np.shape(x)[0] if np.ndim(x) else None for x in leaves}
            if lead != {fo.NUM_FOUR_ROOMS_OPTIONS}:
                raise ValueError(
                    "sub_params: expected the 9 sub-controllers' parameters stacked on a leading "
                    f"axis of {fo.NUM_FOUR_ROOMS_OPTIONS}, got leading sizes "
                    f"{sorted(lead, key=str)}"
                )
        if self.meta_config is not None:
            try:
                hier.check_meta_config(self.meta_config)
            except ValueError as e:
                raise ValueError(f"meta_config: {str(e).removeprefix('config: ')}") from None

    @classmethod
    def expert(cls, size: int = 33, option_cap: int | None = None) -> HierarchyPlanner:
        """Both levels exact: the SMDP expert's choices and the BFS sub-policies."""
        return cls(None, None, None, None, size, option_cap, {"kind": "expert"})

    @classmethod
    def from_run(cls, run_dir: str | Path, option_cap: int | None = None) -> HierarchyPlanner:
        """The hierarchy of a finished ``experiments.four_rooms`` run folder: ``run_dir/sub`` and
        ``run_dir/meta`` (their config.json and latest verified checkpoint, read as
        :func:`vin_jax.restore_run` reads them; nothing is written). ``option_cap`` (None: the
        run's, from ``results.json``, else the experiment's default, twice the room side)."""
        run_dir = Path(run_dir)
        for level in ("sub", "meta"):
            if not (run_dir / level / "config.json").is_file():
                raise FileNotFoundError(
                    f"run_dir: {run_dir} has no {level}/config.json; expected a finished "
                    "experiments.four_rooms run folder (sub/, meta/)"
                )
        sub, meta = restore_run(run_dir / "sub"), restore_run(run_dir / "meta")
        data = sub.config.get("data")
        if data != meta.config.get("data"):
            raise ValueError(
                f"run_dir: {run_dir}: sub/ and meta/ were trained on different data configs"
            )
        size = int(data["rooms"]["size"])
        results = run_dir / "results.json"
        if option_cap is None and results.is_file():
            option_cap = read_json(results, "four-rooms results").get("option_cap")
        if option_cap is None:
            log.warning("%s: no results.json; option_cap defaults to twice the room side", run_dir)
        metadata = {
            "run_dir": str(run_dir),
            "sub_epoch": sub.epoch,
            "meta_epoch": meta.epoch,
            "train_data": data,
        }
        return cls(
            sub.model_config, sub.params, meta.model_config, meta.params, size, option_cap,
            metadata,
        )  # fmt: skip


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
        raise ValueError(
            f"obstacles: expected bool[B, H, W], got {obstacles.dtype}{obstacles.shape}"
        )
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
    return tuple(
        np.ascontiguousarray(x) for x in (obstacles, goal.astype(np.int32), start.astype(np.int32))
    )


def _groups(obstacles: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(indices of one row per distinct (map, goal), the group of every row)."""
    keys = np.concatenate(
        [
            np.packbits(obstacles.reshape(len(obstacles), -1), axis=1),
            goal.astype(np.int32).view(np.uint8).reshape(len(goal), -1),
        ],
        axis=1,
    )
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


# ---------------------------------------------------------------------------------------------
# The four-rooms hierarchy.

_GROUP_CHUNK = 64  # (map, goal) plans computed per call
_ROW_CHUNK = 1024  # rollouts per call (each holds its row's copy of the plan)


def _bucket(n: int, cap: int, least: int = 1) -> int:
    """The power of two >= ``n`` and ``least``, at most ``cap``: few compiled shapes."""
    return min(max(1 << max(int(n) - 1, 0).bit_length(), least), cap)


def _pad(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` with its last row repeated up to ``n`` rows."""
    return np.concatenate([x, np.repeat(x[-1:], n - len(x), axis=0)]) if len(x) < n else x


@functools.cache
def _rooms_layout(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(walls bool[H, W] without gaps, fixed bool[H, W]: the cells no gap can open, room
    int32[H, W]) of the ``size`` x ``size`` four-rooms layout."""
    walls, room, _, _ = fr.wall_layout(np.zeros((fr.NUM_SEGMENTS, (size - 3) // 2), bool))
    fixed = np.ones((size, size), bool)
    cells = fr.segment_cells(size)
    fixed[cells[..., 0], cells[..., 1]] = False
    return np.asarray(walls), fixed, np.asarray(room)


def _check_rooms(obstacles: np.ndarray, goal: np.ndarray, size: int) -> None:
    """Raise ValueError unless every map is a ``size`` x ``size`` four-rooms map (its walls the
    layout's, gaps only on the wall segments, rooms free) and every goal a room cell."""
    walls, fixed, room = _rooms_layout(size)
    bad = ((obstacles != walls) & fixed).any((1, 2))
    if bad.any():
        i = int(np.argmax(bad))
        r, c = np.argwhere((obstacles[i] != walls) & fixed)[0].tolist()
        raise ValueError(
            f"obstacles: row {i} is not a {size}x{size} four-rooms map: cell {(r, c)} is "
            f"{'free' if walls[r, c] else 'an obstacle'}; expected the outer wall and the two "
            "crossing walls (gaps only on their four segments) around obstacle-free rooms"
        )
    off = room[goal[:, 0], goal[:, 1]] == 0
    if off.any():
        i = int(np.argmax(off))
        raise ValueError(
            f"goal: row {i} {tuple(goal[i].tolist())} is a gap in a wall; expected a room cell "
            "(the goal option plans in the goal's room)"
        )


@jax.jit
def _rooms_maps(obstacles, goal):
    """The four-rooms maps of U (map, goal) rows."""
    return jax.vmap(hw.maps_from_obstacles)(obstacles, goal, goal)


@functools.partial(jax.jit, static_argnames=("corner_cutting",))
def _option_costs(obstacles, goal, *, corner_cutting: bool):
    """The four-rooms maps of U (map, goal) rows and their SMDP values (leading axis U; the
    expert's option-level costs-to-go, :func:`vin_jax.hierarchy.options.smdp_values`)."""
    maps = _rooms_maps(obstacles, goal)
    return maps, jax.vmap(lambda m: fo.smdp_values(m, corner_cutting))(maps)


@functools.partial(jax.jit, static_argnames=("sub_config", "meta_config", "corner_cutting"))
def _hierarchy_plans(
    sub_params, meta_params, maps, smdp, *, sub_config, meta_config, corner_cutting
):
    """The plans (:class:`~vin_jax.hierarchy.controllers.Plan`, leading axis U) of U maps, one
    per (map, goal), and the metacontroller's value images float32[U, H, W]. A level whose
    config is None is the exact expert's (its value: minus the option-level cost-to-go);
    ``smdp``: the maps' SMDP values when already computed (reused by an exact metacontroller),
    else None."""

    def one(m, v):
        return hier.level_plan(
            sub_params, sub_config, meta_params, meta_config, m, corner_cutting, smdp=v
        )

    return jax.vmap(one)(maps, smdp)  # smdp None: an empty pytree, nothing mapped


def _plan_hierarchy(
    planner: HierarchyPlanner, obstacles, goal, start, budget, corner_cutting: bool
) -> PlanResult:
    """:func:`plan` of a :class:`HierarchyPlanner` (see there)."""
    size = planner.size
    shape = np.shape(obstacles)
    if len(shape) not in (2, 3) or shape[-2:] != (size, size):
        raise ValueError(
            f"obstacles: expected bool[B, {size}, {size}] four-rooms maps (the hierarchy plans "
            f"on {size}x{size} maps), got shape {shape}"
        )
    obstacles, goal, start = _check(obstacles, goal, start)
    _check_rooms(obstacles, goal, size)
    length = _lengths(obstacles, goal, start, corner_cutting)
    first, inverse = _groups(obstacles, goal)
    u = len(first)
    g = _bucket(u, _GROUP_CHUNK)
    padded = -(-u // g) * g
    group_obstacles, group_goal = _pad(obstacles[first], padded), _pad(goal[first], padded)
    # The SMDP values are computed only where needed: for the default budget (from the
    # option-level optimum) and as the plan of an exact metacontroller, which reuses them.
    need_costs = budget is None or planner.meta_config is None
    maps, smdps, costs = [], [], []
    for i in range(0, padded, g):
        chunk = (jnp.asarray(group_obstacles[i : i + g]), jnp.asarray(group_goal[i : i + g]))
        if need_costs:
            m, v = _option_costs(*chunk, corner_cutting=corner_cutting)
            costs.append(np.asarray(v.value))
            smdps.append(v if planner.meta_config is None else None)
        else:
            m = _rooms_maps(*chunk)
            smdps.append(None)
        maps.append(m)
    if budget is None:  # twice the option-level optimum (>= twice the BFS length) of every row
        cost = np.concatenate(costs)[inverse, start[:, 0], start[:, 1]]
        cost = np.where(cost < fo.UNREACHABLE, cost, length)
        budget = max(2 * int(np.maximum(cost, length).max()), 1)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget: expected an int >= 1, got {budget!r}")
    max_steps = engine.bucket_budget(budget)
    n = len(start)
    out = {
        "reached": np.zeros(n, bool),
        "steps": np.zeros(n, np.int32),
        "decisions": np.zeros(n, np.int32),
        "hit": np.zeros(n, bool),
        "path": np.zeros((n, max_steps + 1, 2), np.int32),
    }
    value = np.zeros((n, size, size), np.float32)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(0, padded + g, g))
    for j, i in enumerate(range(0, padded, g)):
        plans, values = _hierarchy_plans(
            planner.sub_params, planner.meta_params, maps[j], smdps[j],
            sub_config=planner.sub_config,
            meta_config=planner.meta_config, corner_cutting=corner_cutting,
        )  # fmt: skip
        rows = order[bounds[j] : bounds[j + 1]]
        if not len(rows):
            continue
        value[rows] = np.asarray(values)[inverse[rows] - i]
        r = _bucket(len(rows), _ROW_CHUNK, least=8)
        for k in range(0, len(rows), r):
            part = rows[k : k + r]
            idx = _pad(part, r)
            at = jnp.asarray(inverse[idx] - i)  # each row's plan and map in this chunk
            row_plans, row_maps = jax.tree.map(lambda x, at=at: x[at], (plans, maps[j]))
            row_maps = dataclasses.replace(row_maps, start=jnp.asarray(start[idx]))
            tr = jax.device_get(
                hier.batched_rollout(
                    row_plans, row_maps, jnp.full(r, budget, jnp.int32),
                    max_steps, planner.option_cap, corner_cutting,
                )
            )  # fmt: skip
            m = len(part)
            out["reached"][part] = np.asarray(tr.reached)[:m]
            out["steps"][part] = np.asarray(tr.steps)[:m]
            out["decisions"][part] = np.asarray(tr.num_decisions)[:m]
            out["hit"][part] = np.asarray(tr.hit)[:m]
            out["path"][part] = np.asarray(tr.positions)[:m]
    reached = out["reached"] & (out["steps"] <= budget)
    return PlanResult(
        reached, out["steps"], out["decisions"], out["path"], out["hit"], value, length
    )


def plan(
    planner: Planner | HierarchyPlanner,
    obstacles,
    goal,
    start,
    *,
    budget: int | None = None,
    corner_cutting: bool = True,
) -> PlanResult:
    """Roll ``planner`` out on B (map, goal, start) rows.

    Args:
      planner: a :class:`Planner` or a :class:`HierarchyPlanner`.
      obstacles: bool[B, H, W] (or [H, W], shared by every row); for a HierarchyPlanner
        four-rooms maps of its ``size`` (the layout's walls, gaps only on the wall segments).
      goal, start: int[B, 2] (or [2]), on the grid and off the obstacles; each start must reach
        its goal (a HierarchyPlanner's goals: room cells, not gaps).
      budget: primitive moves allowed (default: twice the longest BFS path of the batch; for a
        HierarchyPlanner twice its longest option-level optimum, at least that).
      corner_cutting: the moves' corner rule (as the planner was trained).

    A VIN without the agent channel runs one forward pass per distinct (map, goal) and follows
    its action map from every start of that pair; other models run one pass per step. A
    HierarchyPlanner plans once per distinct (map, goal) (the metacontroller's logits and value
    image, each sub-controller's moves) and rolls the hierarchy out from every start of it
    (:func:`vin_jax.hierarchy.controllers.batched_rollout`): ``decisions`` counts the options
    invoked, ``steps`` and ``path`` the primitive moves, ``value`` is the metacontroller's.
    """
    if isinstance(planner, HierarchyPlanner):
        return _plan_hierarchy(planner, obstacles, goal, start, budget, corner_cutting)
    if not isinstance(planner, Planner):
        raise ValueError(
            f"planner: expected a Planner or a HierarchyPlanner, got {type(planner).__name__}"
        )
    obstacles, goal, start = _check(obstacles, goal, start)
    length = _lengths(obstacles, goal, start, corner_cutting)
    if budget is None:
        budget = max(2 * int(length.max()), 1)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget: expected an int >= 1, got {budget!r}")
    max_steps = engine.bucket_budget(budget)
    executor = (
        grid_executor(corner_cutting)
        if planner.options
        else engine.Executor(corner_cutting=corner_cutting)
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


__all__ = ["HierarchyPlanner", "PlanResult", "Planner", "expert_plan", "plan"]
