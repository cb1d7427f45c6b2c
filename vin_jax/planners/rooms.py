"""The rooms decompositions of the one hierarchy (:class:`vin_jax.HierarchyPlanner`): options
induced from a rooms world's map (:mod:`vin_jax.hierarchy.induced`), and the report's four-rooms
hierarchy as the segment options of 2 x 2 rooms.

    planner = vin_jax.pretrained.load("rooms_any")    # options=RoomOptions(15, "door", 5)
    result = vin_jax.plan(planner, obstacles, start=start, goal=goal)   # bool[B, 16R+1, 16C+1]
    planner = vin_jax.pretrained.load("rooms33")      # options=FourRoomsOptions(33)

:class:`RoomOptions` plans in the any-map hierarchy's two stages (as
:class:`~vin_jax.planners.any_map.ClusterOptions`): ``prepare_map``, once per map, finds the
options from the map (one per doorway of each room), runs the one shared sub-controller VIN on
every (room, option) window (:mod:`vin_jax.hierarchy.rooms_controller`) and reads each option's
model off its moves; ``prepare_query``, per goal, adds the goal option (the sub-controller on the
goal's room) and plans over the options' models by value iteration (over the doorways, then every
cell). ``vin_jax.plan`` computes one cache per distinct map and plans every goal on it; the
protocol's ``prepare`` (and :func:`vin_jax.plan_fn`) does both stages per row, the same plan.

:class:`FourRoomsOptions` is the report's hierarchy on the same windows: its 9 options are the
segment options of 2 x 2 rooms and the goal option (their model read off the rooms windows,
:func:`vin_jax.hierarchy.options.option_model`), one sub-controller per option run to the
option's own targets, chosen by the learned metacontroller (or the exact SMDP expert).

Both run on the one tabular executor (:func:`vin_jax.core.engine.tabular_executor`).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.protocol import PlanMaps
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import rooms_controller as rc
from vin_jax.hierarchy import rooms_plan as rp
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin
from vin_jax.planners.rows import bucket, groups, pad


def _check_goals_in_rooms(goal: np.ndarray, room: np.ndarray, what: str) -> None:
    off = room[goal[:, 0], goal[:, 1]] == 0
    if off.any():
        i = int(np.argmax(off))
        raise ValueError(
            f"goal: row {i} {tuple(goal[i].tolist())} is {what}; expected a room cell (the goal "
            "option plans in the goal's room)"
        )


@dataclasses.dataclass(frozen=True)
class RoomOptions:
    """Options induced from a rooms world of ``room_size`` rooms: one per doorway of each room
    (``mode="door"``) or the report's nearest-doorway options (``"segment"``), a shared
    sub-controller, value iteration over the options' models.

    Attributes:
      room_size: n, cells per room side (the report: 15).
      mode: "door" (one option per doorway) or "segment" (one per wall).
      door_slots: doorways per wall with an option of their own (mode "door").
    """

    room_size: int = rw.ROOM_SIZE
    mode: str = "door"
    door_slots: int = 5

    def __post_init__(self):
        ind.OptionSpec(1, 1, self.room_size, self.mode, self.door_slots)

    default_cap = 64

    def check_levels(self, planner) -> None:
        """ValueError unless the sub-controller is a rooms sub-controller VIN (or None: the BFS
        window policies) and there is no metacontroller.

        Args:
          planner: the :class:`~vin_jax.planners.hierarchy.HierarchyPlanner`.
        """
        if planner.sub_config is not None:
            rc.check_sub_config(planner.sub_config)
        if planner.meta_config is not None:
            raise ValueError(
                "meta_config: the rooms hierarchy plans over its options' models (no "
                "metacontroller)"
            )

    def spec(self, shape) -> ind.OptionSpec:
        """The options' static shape on grids of ``shape``.

        Args:
          shape: [..., H, W], a rooms world's.

        Returns:
          The :class:`~vin_jax.hierarchy.induced.OptionSpec`.
        """
        return ind.OptionSpec.for_shape(
            shape, self.room_size, mode=self.mode, door_slots=self.door_slots
        )

    def option_actions(self, planner, win: ind.RoomWindows, corner_cutting: bool) -> jax.Array:
        """Every option's action map in its window: the sub-controller's greedy action (a move
        or ``STOP``), or the BFS expert's with no sub-controller.

        Args:
          planner: the hierarchy (its sub-controller).
          win: :class:`~vin_jax.hierarchy.induced.RoomWindows` of R windows and K slots.
          corner_cutting: the corner rule of the expert's moves.

        Returns:
          int32[R, K, w, w] (-1 outside the region).
        """
        if planner.sub_config is None:
            return ind.expert_actions(win, corner_cutting)
        return rc.sub_actions(planner.sub_params, planner.sub_config, win)

    # --- once per map, cheap per query ------------------------------------------------------

    def prepare_map(self, planner, obstacles: jax.Array, corner_cutting: bool) -> rp.RoomsCache:
        """Every doorway option's action map and model (pure, jittable).

        Args:
          planner: the hierarchy.
          obstacles: bool[H, W], a rooms world.
          corner_cutting: the corner rule of the moves.

        Returns:
          The :class:`~vin_jax.hierarchy.rooms_plan.RoomsCache` (a pytree, reusable across goals).
        """
        spec = self.spec(obstacles.shape)
        win = ind.room_windows(obstacles, jnp.asarray(rp.NO_GOAL), spec)
        actions = self.option_actions(planner, win, corner_cutting)
        return rp.map_cache(obstacles, actions, win, spec, corner_cutting)

    def prepare_query(
        self, planner, cache: rp.RoomsCache, goal: jax.Array, corner_cutting: bool
    ) -> PlanMaps:
        """One goal's plan on a cached map: the goal option (the sub-controller on the goal's
        room), the goal's room's options with the goal, value iteration over the options.

        Args:
          planner: the hierarchy.
          cache: the map's :meth:`prepare_map`.
          goal: int32[2], a room cell.
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps`: no action map, the plan's value float32[H,
          W] (minus the option-level cost-to-go, -inf where none) and the executor's context (a
          :class:`~vin_jax.hierarchy.rooms_plan.RoomsContext`).
        """
        spec = self.spec(cache.obstacles.shape)
        room, one = rp.goal_window(cache, goal, spec)
        goal_actions = self.option_actions(planner, one, corner_cutting)[0, 0]
        plan = rp.query_plan(cache, room, goal_actions, goal, spec, corner_cutting)
        ctx = rp.rollout_context(plan, spec)
        value = jnp.where(ctx.value < ind.UNREACHABLE, -ctx.value.astype(jnp.float32), -jnp.inf)
        return PlanMaps(None, value, ctx)

    # --- the protocol -----------------------------------------------------------------------

    def decide(self, planner, maps: PlanMaps, obstacles, positions, goals) -> jax.Array:
        """int32[B]: the plan's option at each row's cell.

        Args:
          planner: the hierarchy.
          maps: :class:`PlanMaps` with leading axis B.
          obstacles: bool[B, H, W] (unused).
          positions, goals: int32[B, 2].

        Returns:
          int32[B], the engine option (-1 where none).
        """
        return rp.plan_choice(maps.ctx, positions)

    def executor(self, planner, corner_cutting: bool) -> engine.Executor:
        """The one tabular executor over the 2 K engine options (side x slot).

        Args:
          planner: the hierarchy (its ``option_cap``).
          corner_cutting: the corner rule of the moves.

        Returns:
          The :class:`~vin_jax.core.engine.Executor`.
        """
        return rp.rooms_executor(self.mode, self.door_slots, planner.option_cap, corner_cutting)

    def check_maps(self, planner, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """ValueError unless every map is a rooms world of ``room_size`` rooms with at most
        ``door_slots`` doorways per wall, and every goal a room cell (not a doorway).

        Args:
          planner: the hierarchy.
          obstacles: bool[B, H, W].
          goal: int32[B, 2].
        """
        obstacles = np.asarray(obstacles)
        rw.check_rooms_world(obstacles, self.room_size)
        spec = self.spec(obstacles.shape)
        ind.check_door_counts(obstacles.reshape((-1,) + obstacles.shape[-2:]), spec)
        goal = np.asarray(goal).reshape(-1, 2)
        _check_goals_in_rooms(goal, np.asarray(ind.geometry(spec)[2]), "not a room cell")

    def min_budget(self, planner, obstacles, start, goal, corner_cutting: bool) -> None:
        """None: the default budget is twice the BFS length (an option path of the door options
        is never longer than the shortest path).

        Args:
          planner, obstacles, start, goal, corner_cutting: as the protocol's.
        """
        return None


@dataclasses.dataclass(frozen=True)
class FourRoomsOptions:
    """The report's four-rooms hierarchy on ``size`` x ``size`` maps: its 9 options (the segment
    options of 2 x 2 rooms, :func:`vin_jax.hierarchy.induced.four_rooms_windows`), one
    sub-controller per option run to the option's own targets (leaving its room ends the
    rollout), chosen by the large-kernel metacontroller (or the exact SMDP plan).

    Attributes:
      size: the maps' side (odd, >= 7; the report: 33).
    """

    size: int = 33

    def __post_init__(self):
        if isinstance(self.size, bool) or not isinstance(self.size, int):
            raise ValueError(f"size: expected an odd int >= 7, got {self.size!r}")
        fr.FourRoomsConfig(size=self.size, max_gaps=0)  # odd and >= 7

    @property
    def default_cap(self) -> int:
        """Twice the room side, the experiment's default."""
        return 2 * (self.size // 2)

    def check_levels(self, planner) -> None:
        """ValueError unless the sub-controllers are the 9 stacked sub-controller VINs (8 moves,
        no agent channel; or None: the BFS sub-policies) and the metacontroller a
        metacontroller VIN (or None: the exact SMDP plan).

        Args:
          planner: the :class:`~vin_jax.planners.hierarchy.HierarchyPlanner`.
        """
        cfg = planner.sub_config
        if cfg is not None and (
            not isinstance(cfg, vin.VINConfig) or cfg.num_actions != 8 or cfg.include_agent
        ):
            raise ValueError(
                "sub_config: expected a sub-controller vin.VINConfig (8 moves, no agent channel), "
                f"got {cfg!r}"
            )
        if cfg is not None:
            leaves = jax.tree.leaves(planner.sub_params)
            lead = {np.shape(x)[0] if np.ndim(x) else None for x in leaves}
            if lead != {fo.NUM_FOUR_ROOMS_OPTIONS}:
                raise ValueError(
                    "sub_params: expected the 9 sub-controllers' parameters stacked on a leading "
                    f"axis of {fo.NUM_FOUR_ROOMS_OPTIONS}, got leading sizes "
                    f"{sorted(lead, key=str)}"
                )
        if planner.meta_config is not None:
            try:
                hier.check_meta_config(planner.meta_config)
            except ValueError as e:
                raise ValueError(f"meta_config: {str(e).removeprefix('config: ')}") from None

    def level_plan(self, planner, obstacles, goal, corner_cutting: bool = True):
        """The hierarchy's plan of one (map, goal): each option's sub-controller on its room's
        window, the metacontroller's logits (or the exact SMDP expert's option, as a one-hot
        logit), and the options' targets, availability and regions
        (:func:`vin_jax.hierarchy.controllers.level_plan` over the option model read off the
        rooms windows, :func:`vin_jax.hierarchy.options.option_model`).

        Args:
          planner: the hierarchy.
          obstacles: bool[H, W], a four-rooms map.
          goal: int32[2], a room cell.
          corner_cutting: the corner rule of the moves.

        Returns:
          ``(plan, value)``: the executor's :class:`~vin_jax.hierarchy.controllers.Plan` and the
          metacontroller's value image float32[H, W] (exact: minus the option-level cost-to-go).
        """
        return hier.level_plan(
            planner.sub_params, planner.sub_config, planner.meta_params, planner.meta_config,
            hw.maps_from_obstacles(obstacles, goal, goal), corner_cutting,
        )  # fmt: skip

    def prepare_map(self, planner, obstacles: jax.Array, corner_cutting: bool) -> jax.Array:
        """The map itself (the metacontroller reads the goal with the map: nothing to share).

        Args:
          planner: the hierarchy.
          obstacles: bool[H, W].
          corner_cutting: the corner rule of the moves.

        Returns:
          bool[H, W], ``obstacles``.
        """
        return obstacles

    def prepare_query(self, planner, cache: jax.Array, goal: jax.Array, corner_cutting: bool):
        """:meth:`level_plan` of (map, goal) as :class:`PlanMaps`.

        Args:
          planner: the hierarchy.
          cache: bool[H, W], the map.
          goal: int32[2], a room cell.
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` (no action map; the value image; ``ctx``: the
          :class:`~vin_jax.hierarchy.controllers.Plan`).
        """
        plan, value = self.level_plan(planner, cache, goal, corner_cutting)
        return PlanMaps(None, value, ctx=plan)

    def decide(self, planner, maps: PlanMaps, obstacles, positions, goals) -> jax.Array:
        """int32[B]: the metacontroller's greedy option among the available ones.

        Args:
          planner: the hierarchy.
          maps: :class:`PlanMaps` with leading axis B.
          obstacles: bool[B, H, W] (unused).
          positions, goals: int32[B, 2].

        Returns:
          int32[B].
        """
        return jax.vmap(hier.meta_choice)(maps.ctx, positions)

    def executor(self, planner, corner_cutting: bool) -> engine.Executor:
        """The one tabular executor over the 9 options (leaving an option's room: strayed).

        Args:
          planner: the hierarchy (its ``option_cap``).
          corner_cutting: the corner rule of the moves.

        Returns:
          The :class:`~vin_jax.core.engine.Executor`.
        """
        return hier.four_rooms_executor(planner.option_cap, corner_cutting)

    def check_maps(self, planner, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """ValueError unless every map is a ``size`` x ``size`` four-rooms map (its walls the
        layout's, gaps only on the wall segments, rooms free) and every goal a room cell.

        Args:
          planner: the hierarchy.
          obstacles: bool[B, H, W].
          goal: int32[B, 2].
        """
        size = self.size
        if obstacles.shape[-2:] != (size, size):
            raise ValueError(
                f"obstacles: expected bool[B, {size}, {size}] four-rooms maps (the hierarchy "
                f"plans on {size}x{size} maps), got shape {obstacles.shape}"
            )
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
        _check_goals_in_rooms(goal, room, "a gap in a wall")

    def min_budget(self, planner, obstacles, start, goal, corner_cutting: bool) -> np.ndarray:
        """int[B]: the option-level optimum (the SMDP plan's primitive moves) of every row.

        Args:
          planner: the hierarchy.
          obstacles: bool[B, H, W].
          start, goal: int32[B, 2].
          corner_cutting: the corner rule of the moves.

        Returns:
          int[B].
        """
        first, inverse = groups(obstacles, goal)
        u = bucket(len(first), 1 << 30)  # padded: one compiled shape for many counts
        cost = np.asarray(_option_costs(pad(obstacles[first], u), pad(goal[first], u),
                                        corner_cutting))  # fmt: skip
        return cost[inverse, start[:, 0], start[:, 1]]


@functools.cache
def _rooms_layout(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(walls bool[H, W] without gaps, fixed bool[H, W]: the cells no gap can open, room
    int32[H, W]) of the ``size`` x ``size`` four-rooms layout."""
    walls, room, _, _ = fr.wall_layout(np.zeros((fr.NUM_SEGMENTS, (size - 3) // 2), bool))
    fixed = np.ones((size, size), bool)
    cells = fr.segment_cells(size)
    fixed[cells[..., 0], cells[..., 1]] = False
    return np.asarray(walls), fixed, np.asarray(room)


@functools.partial(jax.jit, static_argnames=("corner_cutting",))
def _option_costs(obstacles, goal, corner_cutting: bool) -> jax.Array:
    """int32[U, H, W]: the SMDP expert's option-level cost-to-go (primitive moves) of U maps."""

    def one(o, g):
        return fo.smdp_values(hw.maps_from_obstacles(o, g, g), corner_cutting).value

    return jax.vmap(one)(obstacles, goal)


__all__ = ["FourRoomsOptions", "RoomOptions"]
