"""The one hierarchical planner of the protocol (:mod:`vin_jax.core.protocol`).

A hierarchy is options (temporally extended actions) found from a decomposition of the map, a
learned sub-controller that gives each option its moves and its model, and a choice among the
options: value iteration over the options' models (an abstract graph of the map's entrances),
or a learned metacontroller. The options' models that do not depend on the goal are computed
once per map (``prepare_map``) and every goal is planned on them (``prepare_query``);
:func:`vin_jax.plan` groups its rows by map to do so. The options run on the one rollout engine.

The decomposition is the planner's ``options`` (static):

- :class:`~vin_jax.planners.any_map.ClusterOptions`: any grid map, cut into fixed-size clusters
  with entrances on their borders (HPA*), option models from the gated propagation (``gated32``);
  shipped as ``any_gated32``;
- :class:`~vin_jax.planners.rooms.RoomOptions`: rooms worlds of any size, one option per doorway,
  a shared sub-controller VIN; shipped as ``rooms_any``;
- :class:`~vin_jax.planners.rooms.FourRoomsOptions`: the report's four-rooms hierarchy, its 9
  options on the rooms windows, a sub-controller per option and the large-kernel metacontroller;
  shipped as ``rooms33``.

    planner = vin_jax.HierarchyPlanner.any_map(vin_jax.pretrained.load("gated32"))
    planner = vin_jax.HierarchyPlanner.from_run("runs/four_rooms/quick")   # a four-rooms run
    result = vin_jax.plan(planner, obstacles, start=start, goal=goal)
    result.decisions                                                        # choices made
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import jax
import numpy as np

from vin_jax.core import checks, engine
from vin_jax.core.protocol import PlanMaps, PlanResult, register_planner
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy.clusters import ClusterConfig
from vin_jax.integrity import read_json
from vin_jax.models import vin
from vin_jax.models.gated_prop import GatedPropConfig
from vin_jax.planners.any_map import ClusterOptions
from vin_jax.planners.rooms import FourRoomsOptions, RoomOptions
from vin_jax.runs import restore_run

log = logging.getLogger(__name__)

DECOMPOSITIONS = (ClusterOptions, RoomOptions, FourRoomsOptions)


@dataclasses.dataclass(frozen=True)
class HierarchyPlanner:
    """A hierarchy: a decomposition's options, their sub-controller and the choice among them.

    Attributes:
      options: the decomposition (static): :class:`ClusterOptions`, :class:`RoomOptions` or
        :class:`FourRoomsOptions`.
      sub_config: the sub-controller's config (a ``GatedPropConfig`` for clusters; a rooms
        sub-controller VIN; the four rooms' 8-move VIN), or None with ``sub_params`` None: the
        exact BFS sub-policies (rooms and four rooms).
      sub_params: its parameters (the four rooms': 9 stacked on a leading axis), or None (a
        pytree leaf field; not compared).
      meta_config: the metacontroller VIN's config (four rooms), or None with ``meta_params``
        None: value iteration over the options' models.
      meta_params: its parameters, or None (not compared).
      option_cap: moves before a running option is stopped (None: the decomposition's default:
        64 for rooms worlds, twice the room side for four rooms; unused for clusters, which
        decide at every cell).
      metadata: what is known about it (command, date, measured figures; not compared).
    """

    options: ClusterOptions | RoomOptions | FourRoomsOptions
    sub_config: Any = None
    sub_params: Any = dataclasses.field(default=None, compare=False, repr=False)
    meta_config: vin.VINConfig | None = None
    meta_params: Any = dataclasses.field(default=None, compare=False, repr=False)
    option_cap: int | None = None
    metadata: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.options, DECOMPOSITIONS):
            raise ValueError(
                "options: expected ClusterOptions, RoomOptions or FourRoomsOptions, got "
                f"{type(self.options).__name__}"
            )
        if (self.sub_config is None) != (self.sub_params is None):
            raise ValueError("sub_config: give both sub_config and sub_params, or neither (exact)")
        if (self.meta_config is None) != (self.meta_params is None):
            raise ValueError(
                "meta_config: give both meta_config and meta_params, or neither (exact)"
            )
        if self.option_cap is None:
            object.__setattr__(self, "option_cap", self.options.default_cap)
        if self.option_cap is not None:
            checks.check_int(self.option_cap, "option_cap", 1)
        self.options.check_levels(self)

    # --- constructors ------------------------------------------------------------------------

    @classmethod
    def any_map(cls, planner, clusters: ClusterConfig | None = None) -> HierarchyPlanner:
        """The any-map hierarchy over a trained gated-propagation planner.

        Args:
          planner: a :class:`vin_jax.Planner` of the gated propagation (e.g.
            ``vin_jax.pretrained.load("gated32")``), trained for corner cutting and unit moves.
          clusters: the decomposition (None: :class:`ClusterConfig`'s defaults).

        Returns:
          The :class:`HierarchyPlanner` (its metadata names the sub-controller).
        """
        cfg = getattr(planner, "model_config", None)
        if not isinstance(cfg, GatedPropConfig):
            raise ValueError(
                f"planner: expected a gated-propagation Planner (e.g. pretrained 'gated32'), got "
                f"{type(cfg).__name__ if cfg is not None else type(planner).__name__}"
            )
        if cfg.rule != (True, "unit"):
            raise ValueError(
                f"planner: its gated propagation plans under (corner_cutting={cfg.rule[0]}, "
                f"move_cost={cfg.rule[1]!r}); the any-map hierarchy's entrances and option "
                f"fields assume corner cutting and unit moves (e.g. pretrained 'gated32')"
            )
        known = dict(getattr(planner, "metadata", None) or {})
        meta = {"sub_controller": known.get("pretrained", known.get("name", "gated"))}
        options = ClusterOptions(clusters or ClusterConfig())
        return cls(options, cfg, planner.params, metadata=meta)

    @classmethod
    def rooms(
        cls, sub_config: vin.VINConfig | None, sub_params: Any = None, *,
        room_size: int = rw.ROOM_SIZE, mode: str = "door", door_slots: int = 5,
        option_cap: int | None = None, metadata: dict | None = None,
    ) -> HierarchyPlanner:  # fmt: skip
        """The rooms hierarchy (:class:`RoomOptions`).

        Args:
          sub_config: the shared sub-controller VIN's config, or None (the BFS window policies).
          sub_params: its parameters, or None.
          room_size, mode, door_slots: the options (:class:`RoomOptions`).
          option_cap: moves before a running option is stopped (None: 64).
          metadata: what is known about it.

        Returns:
          The :class:`HierarchyPlanner`.
        """
        options = RoomOptions(room_size, mode, door_slots)
        return cls(options, sub_config, sub_params, None, None, option_cap, metadata or {})

    @classmethod
    def four_rooms(
        cls, sub_config: vin.VINConfig | None, sub_params: Any = None,
        meta_config: vin.VINConfig | None = None, meta_params: Any = None, *, size: int = 33,
        option_cap: int | None = None, metadata: dict | None = None,
    ) -> HierarchyPlanner:  # fmt: skip
        """The report's four-rooms hierarchy (:class:`FourRoomsOptions`).

        Args:
          sub_config, sub_params: the 9 sub-controllers (stacked), or None (exact).
          meta_config, meta_params: the metacontroller, or None (the exact SMDP plan).
          size: the four-rooms maps' side.
          option_cap: moves before a running option is stopped (None: twice the room side).
          metadata: what is known about it.

        Returns:
          The :class:`HierarchyPlanner`.
        """
        return cls(
            FourRoomsOptions(size), sub_config, sub_params, meta_config, meta_params, option_cap,
            metadata or {},
        )  # fmt: skip

    @classmethod
    def expert(cls, size: int = 33, option_cap: int | None = None) -> HierarchyPlanner:
        """The four-rooms hierarchy with both levels exact: the SMDP plan's choices and the BFS
        sub-policies.

        Args:
          size: the four-rooms maps' side.
          option_cap: moves before a running option is stopped (None: twice the room side).

        Returns:
          The :class:`HierarchyPlanner`.
        """
        return cls.four_rooms(None, size=size, option_cap=option_cap, metadata={"kind": "expert"})

    @classmethod
    def rooms_expert(
        cls, room_size: int = rw.ROOM_SIZE, mode: str = "door", door_slots: int = 5
    ) -> HierarchyPlanner:
        """The rooms hierarchy with the BFS window policies, planned over exactly.

        Args:
          room_size, mode, door_slots: the options (:class:`RoomOptions`).

        Returns:
          The :class:`HierarchyPlanner`.
        """
        return cls.rooms(None, room_size=room_size, mode=mode, door_slots=door_slots,
                         metadata={"kind": "expert"})  # fmt: skip

    @classmethod
    def from_run(cls, run_dir: str | Path, option_cap: int | None = None) -> HierarchyPlanner:
        """The four-rooms hierarchy of a finished ``experiments.four_rooms`` run folder.

        Reads ``run_dir/sub`` and ``run_dir/meta`` (their config.json and latest verified
        checkpoint, as :func:`vin_jax.restore_run` reads them; nothing is written).

        Args:
          run_dir: the run folder.
          option_cap: None: the run's (from ``results.json``), else twice the room side.

        Returns:
          The :class:`HierarchyPlanner` (:class:`FourRoomsOptions`).
        """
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
        return cls.four_rooms(
            sub.model_config, sub.params, meta.model_config, meta.params, size=size,
            option_cap=option_cap, metadata=metadata,
        )  # fmt: skip

    # --- once per map, cheap per query -----------------------------------------------------

    def prepare_map(self, obstacles: jax.Array, *, corner_cutting: bool = True):
        """What every goal on ``obstacles`` shares (pure, jittable): the options' models that do
        not depend on the goal.

        Args:
          obstacles: bool[H, W].
          corner_cutting: the corner rule of the moves.

        Returns:
          The decomposition's cache (a pytree: reusable across goals and jitted calls).
        """
        return self.options.prepare_map(self, obstacles, corner_cutting)

    def prepare_query(self, cache, goal: jax.Array, *, corner_cutting: bool = True) -> PlanMaps:
        """One goal's plan on a map's cache (pure, jittable).

        Args:
          cache: :meth:`prepare_map` of the map.
          goal: int32[2].
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` of (map, goal).
        """
        return self.options.prepare_query(self, cache, goal, corner_cutting)

    def solve(self, cache, start, goal, budget, max_steps: int):
        """B queries on one map's cache, with the any-map hierarchy's own rollout (clusters).

        Args:
          cache: :meth:`prepare_map` of the map.
          start, goal: int32[B, 2].
          budget: int32[B], each row's step budget (<= ``max_steps``).
          max_steps: static, the rollouts' length.

        Returns:
          ``(rollout, query)`` (:mod:`vin_jax.hierarchy.abstract`), leading axis B.
        """
        if not isinstance(self.options, ClusterOptions):
            raise ValueError("solve: the clusters' own rollout; plan other hierarchies with plan")
        return self.options.solve(self, cache, start, goal, budget, max_steps)

    # --- the protocol -----------------------------------------------------------------------

    def prepare(self, obstacles, goal, *, corner_cutting: bool = True) -> PlanMaps:
        """PlanMaps of U (map, goal) rows: :meth:`prepare_query` on each row's
        :meth:`prepare_map`.

        Args:
          obstacles: bool[U, H, W].
          goal: int32[U, 2].
          corner_cutting: the corner rule of the moves.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` with leading axis U.
        """

        def one(o, g):
            cache = self.prepare_map(o, corner_cutting=corner_cutting)
            return self.prepare_query(cache, g, corner_cutting=corner_cutting)

        return jax.vmap(one)(obstacles, goal)

    def decide(self, maps: PlanMaps, obstacles, positions, goals) -> jax.Array:
        """int32[B]: the choice (an option, or a move for clusters) at each row's cell.

        Args:
          maps: :class:`PlanMaps` with leading axis B.
          obstacles: bool[B, H, W].
          positions, goals: int32[B, 2].

        Returns:
          int32[B].
        """
        return self.options.decide(self, maps, obstacles, positions, goals)

    def executor(self, *, corner_cutting: bool) -> engine.Executor:
        """The executor of the decomposition's options (the one tabular executor; primitive
        moves for clusters).

        Args:
          corner_cutting: the corner rule of the moves.

        Returns:
          The :class:`~vin_jax.core.engine.Executor`.
        """
        return self.options.executor(self, corner_cutting)

    def check_maps(self, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """Host side: ValueError unless the maps and goals are the decomposition's.

        Args:
          obstacles: bool[B, H, W].
          goal: int32[B, 2].
        """
        self.options.check_maps(self, obstacles, goal)

    def min_budget(self, obstacles, *, start, goal, corner_cutting: bool):
        """The option-level optimum of every row (four rooms), or None (twice the BFS length).

        Args:
          obstacles: bool[B, H, W].
          start, goal: int32[B, 2].
          corner_cutting: the corner rule of the moves.

        Returns:
          int[B], or None.
        """
        return self.options.min_budget(self, obstacles, start, goal, corner_cutting)

    def plan_rows(self, obstacles: np.ndarray, *, start: np.ndarray, goal: np.ndarray,
                  budget: int | None, corner_cutting: bool) -> PlanResult | None:  # fmt: skip
        """:func:`vin_jax.plan`'s own host path of the clusters (their fast rollout), or None
        (``plan`` then plans by map through :meth:`prepare_map` and :meth:`prepare_query`).

        Args:
          obstacles: bool[B, H, W] (checked).
          start, goal: int32[B, 2].
          budget: the rows' step budget, or None.
          corner_cutting: the corner rule of the moves.

        Returns:
          A :class:`~vin_jax.core.protocol.PlanResult`, or None.
        """
        own = getattr(self.options, "plan_rows", None)
        if own is None:
            return None
        return own(self, obstacles, start, goal, budget, corner_cutting)


register_planner(HierarchyPlanner, ("sub_params", "meta_params"))


__all__ = ["HierarchyPlanner"]
