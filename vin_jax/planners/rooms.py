"""The induced rooms hierarchy as a planner: ``vin_jax.plan(planner, obstacles, goal, start)`` on
rooms worlds of any size (:mod:`vin_jax.domains.rooms`; the report's four rooms are 2 x 2).

    planner = vin_jax.pretrained.load("rooms_any")
    result = vin_jax.plan(planner, obstacles, goal, start)   # bool[B, 16R+1, 16C+1]
    result.reached, result.steps, result.path, result.decisions

It plans in the any-map hierarchy's two stages (:mod:`vin_jax.planners.any_map`):
:meth:`RoomsPlanner.prepare_map`, once per map, finds the options from the map (one per doorway
of each room, :mod:`vin_jax.hierarchy.induced`), runs the one shared sub-controller VIN on every
(room, option) window (:mod:`vin_jax.hierarchy.rooms_controller`) and reads each option's model
off its moves; :meth:`RoomsPlanner.prepare_query`, per goal, adds the goal option (the
sub-controller on the goal's room) and plans over the options' models by value iteration.
``vin_jax.plan`` computes one cache per distinct map and plans every goal of the map on it;
:meth:`prepare` (the protocol, and :func:`vin_jax.plan_fn`) does both stages per row, the same
plan. :meth:`decide` reads the option at each row's cell and the one tabular executor runs it
(:meth:`executor`). A None sub-controller plans with the BFS window policies (the exact
option-level optimum, :meth:`RoomsPlanner.expert`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.protocol import PlanMaps, register_planner
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import rooms_controller as rc
from vin_jax.models import vin


@dataclasses.dataclass(frozen=True)
class RoomsPlanner:
    """The rooms hierarchy.

    Attributes:
      sub_config: the shared sub-controller's VIN config (:func:`rooms_controller.sub_config`),
        or None with ``sub_params`` None: the BFS window policies.
      sub_params: its parameters (a pytree leaf field), or None.
      room_size: n, cells per room side (the report: 15).
      mode: "door" (one option per doorway) or "segment" (the report's nearest-doorway options).
      door_slots: doorways per wall with an option of their own (mode "door").
      option_cap: moves before a running option is stopped.
      metadata: what is known about it (not compared).
    """

    sub_config: vin.VINConfig | None
    sub_params: Any = dataclasses.field(default=None, compare=False, repr=False)
    room_size: int = rw.ROOM_SIZE
    mode: str = "door"
    door_slots: int = 5
    option_cap: int = 64
    metadata: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if (self.sub_config is None) != (self.sub_params is None):
            raise ValueError("sub_config: give both sub_config and sub_params, or neither (exact)")
        if self.sub_config is not None:
            rc.check_sub_config(self.sub_config)
        ind.OptionSpec(1, 1, self.room_size, self.mode, self.door_slots)
        if isinstance(self.option_cap, bool) or not isinstance(self.option_cap, int):
            raise ValueError(f"option_cap: expected an int >= 1, got {self.option_cap!r}")
        if self.option_cap < 1:
            raise ValueError(f"option_cap: expected an int >= 1, got {self.option_cap!r}")

    @classmethod
    def expert(cls, room_size: int = rw.ROOM_SIZE, mode: str = "door", door_slots: int = 5):
        """The BFS window policies planned over exactly (no learned part)."""
        return cls(None, None, room_size, mode, door_slots, metadata={"kind": "expert"})

    def spec(self, shape) -> ind.OptionSpec:
        """The options' static shape on grids of ``shape`` [..., H, W]."""
        return ind.OptionSpec.for_shape(
            shape, self.room_size, mode=self.mode, door_slots=self.door_slots
        )

    # --- the planner protocol ---------------------------------------------------------------

    def check_maps(self, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """Host side: every map a rooms world of ``room_size`` rooms with at most
        ``door_slots`` doorways per wall; every goal a room cell (not a doorway)."""
        obstacles = np.asarray(obstacles)
        rw.check_rooms_world(obstacles, self.room_size)
        spec = self.spec(obstacles.shape)
        ind.check_door_counts(obstacles.reshape((-1,) + obstacles.shape[-2:]), spec)
        goal = np.asarray(goal).reshape(-1, 2)
        room = np.asarray(ind.geometry(spec)[2])
        off = room[goal[:, 0], goal[:, 1]] == 0
        if off.any():
            i = int(np.argmax(off))
            raise ValueError(
                f"goal: row {i} {tuple(goal[i].tolist())} is not a room cell; expected a goal "
                "inside a room (the goal option plans in the goal's room)"
            )

    # --- once per map, cheap per query ------------------------------------------------------

    def _actions(self, win: ind.RoomWindows, corner_cutting: bool) -> jax.Array:
        if self.sub_config is None:
            return ind.expert_actions(win, corner_cutting)
        return rc.sub_actions(self.sub_params, self.sub_config, win)

    def prepare_map(self, obstacles: jax.Array, *, corner_cutting: bool = True) -> ind.RoomsCache:
        """The per-map cache: every doorway option's action map and model (pure, jittable).

        Args:
          obstacles: bool[H, W], a rooms world of ``room_size`` rooms.
          corner_cutting: the corner rule of the moves.

        Returns:
          The :class:`~vin_jax.hierarchy.induced.RoomsCache` (a pytree, reusable across goals).
        """
        spec = self.spec(obstacles.shape)
        win = ind.room_windows(obstacles, jnp.asarray(ind.NO_GOAL), spec)
        actions = self._actions(win, corner_cutting)
        return ind.map_cache(obstacles, actions, win, spec, corner_cutting)

    def prepare_query(
        self, cache: ind.RoomsCache, goal: jax.Array, *, corner_cutting: bool = True
    ) -> PlanMaps:
        """One goal's plan on a cached map: the goal option (the sub-controller on the goal's
        room), the goal's room's options with the goal, value iteration over the options.
        :func:`vin_jax.plan` calls it for every goal of a map on the map's one cache.

        Args:
          cache: the map's :meth:`prepare_map`.
          goal: int32[2], a room cell.
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps`: no action map, the plan's value float32[H,
          W] (minus the option-level cost-to-go, -inf where none) and the executor's context (a
          :class:`~vin_jax.hierarchy.induced.RoomsContext`).
        """
        spec = self.spec(cache.obstacles.shape)
        room, one = ind.goal_window(cache, goal, spec)
        goal_actions = self._actions(one, corner_cutting)[0, 0]
        plan = ind.query_plan(cache, room, goal_actions, goal, spec, corner_cutting)
        ctx = ind.rollout_context(plan, spec)
        value = jnp.where(ctx.value < ind.UNREACHABLE, -ctx.value.astype(jnp.float32), -jnp.inf)
        return PlanMaps(None, value, ctx)

    # --- the planner protocol ---------------------------------------------------------------

    def prepare(self, obstacles: jax.Array, goal: jax.Array, *, corner_cutting: bool = True):
        """PlanMaps of U (map, goal) rows: :meth:`prepare_query` on each row's
        :meth:`prepare_map`.

        Args:
          obstacles: bool[U, H, W], rooms worlds.
          goal: int32[U, 2].
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` with leading axis U.
        """

        def one(ob, g):
            cache = self.prepare_map(ob, corner_cutting=corner_cutting)
            return self.prepare_query(cache, g, corner_cutting=corner_cutting)

        return jax.vmap(one)(obstacles, goal)

    def decide(self, maps, obstacles, positions, goals) -> jax.Array:
        """int32[B]: the plan's option at each row's cell."""
        return ind.plan_choice(maps.ctx, positions)

    def executor(self, *, corner_cutting: bool = True) -> engine.Executor:
        return ind.rooms_executor(self.mode, self.door_slots, self.option_cap, corner_cutting)

    def min_budget(self, obstacles, *, start, goal, corner_cutting: bool) -> None:
        """None: the default budget is twice the BFS length (an option path of the door
        options is never longer than the shortest path)."""
        return None


register_planner(RoomsPlanner, data_fields=("sub_params",))
