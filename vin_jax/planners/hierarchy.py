"""The four-rooms hierarchy as a planner of the protocol (:mod:`vin_jax.core.protocol`).

    planner = vin_jax.HierarchyPlanner.from_run("runs/four_rooms/quick")
    result = vin_jax.plan(planner, obstacles, goal, start)   # bool[B, 33, 33] four-rooms maps
    result.decisions                                          # options invoked

``prepare`` builds, once per (map, goal), the hierarchy's :class:`~vin_jax.hierarchy.controllers.Plan`
(the metacontroller's logits and value image, each sub-controller's moves, every option's
targets, availability and region); the rollout is the engine's, with the four-rooms executor
(:func:`~vin_jax.hierarchy.controllers.four_rooms_executor`) and the plan as the options' context;
``decide`` is the metacontroller's greedy choice among the available options.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.protocol import PlanMaps, register_planner
from vin_jax.domains import four_rooms as fr
from vin_jax.domains.gridworld import observation
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import options as fo
from vin_jax.integrity import read_json
from vin_jax.models import vin
from vin_jax.planners.rows import bucket, groups, pad
from vin_jax.runs import restore_run

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class HierarchyPlanner:
    """The four-rooms hierarchy: a metacontroller choosing among the 9 options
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

    # --- the protocol ---------------------------------------------------------------------------

    def level_plan(self, obstacles, goal, *, corner_cutting: bool = True):
        """The hierarchy's plan of one (map, goal) on the rooms hierarchy's windows
        (:mod:`vin_jax.hierarchy.induced`: the report's 9 options are the segment options of 2
        x 2 rooms): each option's sub-controller on its room's window, the metacontroller's
        logits (or the exact SMDP plan's option, as a one-hot logit).

        Args:
          obstacles: bool[H, W], a four-rooms map.
          goal: int32[2], a room cell.
          corner_cutting: the corner rule of the moves.

        Returns:
          ``(plan, value)``: the executor's :class:`~vin_jax.hierarchy.controllers.Plan` and the
          metacontroller's value image float32[H, W] (exact: minus the option-level cost-to-go).
        """
        spec = ind.four_rooms_spec(self.size)
        win = ind.room_windows(obstacles, goal, spec)
        expert = ind.window_expert(win, corner_cutting)
        fw = ind.four_rooms_windows(win, expert, goal, spec)
        if self.sub_config is None:
            actions = fw.labels
        else:
            obs = jnp.stack([fw.targets, ~fw.region], -1).astype(jnp.float32)[:, None]
            out = hier.sub_apply(self.sub_params, obs, self.sub_config)
            actions = jnp.where(fw.region, jnp.argmax(out.policy_logits[:, 0], -1), -1)
        sub, targets, available, regions = ind.four_rooms_tables(actions, fw, spec)
        if self.meta_config is None:
            plan = ind.smdp_plan(expert.labels, win, goal, spec, corner_cutting)
            logits = jax.nn.one_hot(ind.four_rooms_choice(plan, spec), fo.NUM_FOUR_ROOMS_OPTIONS)
            cost = plan.value
            value = jnp.where(cost < ind.UNREACHABLE, -cost.astype(jnp.float32), -jnp.inf)
        else:
            obs = observation(obstacles, goal, goal, False)[None]
            out = hier.meta_apply(self.meta_params, obs, self.meta_config)
            logits, value = out.policy_logits[0], out.value[0]
        return hier.Plan(logits, sub, targets, available, regions), value

    def prepare(self, obstacles, goal, *, corner_cutting: bool) -> PlanMaps:
        """PlanMaps of U (map, goal) rows: :meth:`level_plan` of each.

        Args:
          obstacles: bool[U, H, W], four-rooms maps.
          goal: int32[U, 2].
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` (no action map; the value image; ``ctx``: the
          :class:`~vin_jax.hierarchy.controllers.Plan` with leading axis U).
        """

        def one(o, g):
            return self.level_plan(o, g, corner_cutting=corner_cutting)

        plans, value = jax.vmap(one)(obstacles, goal)
        return PlanMaps(None, value, ctx=plans)

    def decide(self, maps: PlanMaps, obstacles, positions, goals):
        return jax.vmap(hier.meta_choice)(maps.ctx, positions)

    def executor(self, *, corner_cutting: bool) -> engine.Executor:
        return hier.four_rooms_executor(self.option_cap, corner_cutting)

    def check_maps(self, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """ValueError unless every map is a ``size`` x ``size`` four-rooms map (its walls the
        layout's, gaps only on the wall segments, rooms free) and every goal a room cell."""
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
        off = room[goal[:, 0], goal[:, 1]] == 0
        if off.any():
            i = int(np.argmax(off))
            raise ValueError(
                f"goal: row {i} {tuple(goal[i].tolist())} is a gap in a wall; expected a room "
                "cell (the goal option plans in the goal's room)"
            )

    def min_budget(self, obstacles, *, start, goal, corner_cutting: bool) -> np.ndarray:
        """int[B]: the option-level optimum (the SMDP expert's primitive moves) of every row."""
        first, inverse = groups(obstacles, goal)
        u = bucket(len(first), 1 << 30)  # padded: one compiled shape for many counts
        cost = np.asarray(_option_costs(pad(obstacles[first], u), pad(goal[first], u),
                                        corner_cutting))  # fmt: skip
        return cost[inverse, start[:, 0], start[:, 1]]


register_planner(HierarchyPlanner, ("sub_params", "meta_params"))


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

    spec = ind.four_rooms_spec(obstacles.shape[-1])

    def one(o, g):
        win = ind.room_windows(o, g, spec)
        return ind.smdp_plan(ind.expert_actions(win, corner_cutting), win, g, spec,
                             corner_cutting).value  # fmt: skip

    return jax.vmap(one)(obstacles, goal)


__all__ = ["HierarchyPlanner"]
