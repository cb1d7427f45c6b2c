"""Planners of one network: a VIN, the CNN baselines, the max-propagation planner, and an options
metacontroller over the 8 moves and the 16 two-step grid options (:class:`Planner`), and the BFS
expert (:class:`BFSPlanner`). Both implement :mod:`vin_jax.core.protocol`.

A model without the agent channel plans once per (map, goal): one forward pass gives its action
(the argmax of its logits) at every cell and its value image. A model that reads the agent's cell
runs its network at every step of the rollout.
"""

from __future__ import annotations

import dataclasses
import logging
import numbers
import warnings
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.core import engine
from vin_jax.core.protocol import PlanMaps, register_planner
from vin_jax.domains import bfs, shortest_path
from vin_jax.domains.gridworld import observation
from vin_jax.integrity import read_json
from vin_jax.models.common import default_k
from vin_jax.models.gated_prop import GatedPropConfig
from vin_jax.models.mvprop import MVPropConfig
from vin_jax.options.rollout import grid_executor
from vin_jax.runs import RestoredRun, restore_run, trained_shape

log = logging.getLogger(__name__)

NUM_GRID_ACTIONS = 24  # a metacontroller's actions: the 8 moves, then the 16 grid options


class HorizonWarning(UserWarning):
    """A planner asked to plan paths much longer than those it was trained on."""


def _read_at(actions: jax.Array, positions: jax.Array) -> jax.Array:
    """int32[B]: each row's action map int32[B, H, W] at its position int32[B, 2] ("follow an
    action map": the one place it is written)."""
    return actions[jnp.arange(actions.shape[0]), positions[:, 0], positions[:, 1]]


@dataclasses.dataclass(frozen=True)
class Planner:
    """A trained network as a planner.

    Attributes:
      model_config: the model's config (any of :data:`vin_jax.models.MODELS`).
      params: its parameters (a pytree leaf of the planner; not compared or hashed).
      options: a metacontroller whose actions are the 8 moves then the 16 grid options.
      metadata: what is known about it (command, date, measured figure, ``grid_shape`` trained
        on, optionally ``horizon``: the longest BFS length it is known to plan, an int); not
        compared.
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
        need = NUM_GRID_ACTIONS if self.options else 8
        if self.model_config.num_actions < need:
            raise ValueError(
                f"model_config: {self.model_config.num_actions} actions, but a "
                f"{'metacontroller over 8 moves + 16 options' if self.options else 'flat planner'}"
                f" needs {need}"
            )

    @classmethod
    def from_run(cls, run, epoch: int | None = None) -> Planner:
        """The planner of a training run: a run folder (``config.json`` and checkpoints, read by
        :func:`vin_jax.restore_run`) or a :class:`vin_jax.RestoredRun`. A metacontroller run
        (``experiments.gridworld_options``, ``"actions": "options"`` in its config) plans with
        the grid options.

        Args:
          run: a run folder (``str`` or ``Path``) or a :class:`vin_jax.RestoredRun`; a hierarchy's
            level, or a model of other than 8 (24 for a metacontroller) actions, is a ValueError.
          epoch: int, the saved epoch of a run folder to read; None: the newest that verifies.
            Ignored for a :class:`~vin_jax.RestoredRun`.

        Returns:
          A :class:`Planner` with the run's model config and parameters, ``options`` set for a
          metacontroller run, and ``metadata`` (``run_epoch``, ``train_data``, ``grid_shape``).
        """
        where = "the run"
        if not isinstance(run, RestoredRun):
            where, cfg = str(run), Path(run) / "config.json"
            if cfg.is_file():  # a hierarchy's level is refused before its checkpoint is read
                _check_not_a_level(read_json(cfg, "run config"), where)
            run = restore_run(run, epoch)
        _check_not_a_level(run.config, where)
        _check_flat_actions(run, where)
        options = run.config.get("actions") == "options"
        metadata = {"run_epoch": run.epoch, "train_data": run.config.get("data")}
        shape = trained_shape(run.config)
        if shape is not None:
            metadata["grid_shape"] = shape
        return cls(run.model_config, run.params, options, metadata)

    # --- the protocol ---------------------------------------------------------------------------

    @property
    def _num_actions(self) -> int:
        return NUM_GRID_ACTIONS if self.options else 8

    def _apply(self, obs, positions):
        return models.make(self.model_config).apply(self.params, obs, positions)

    def prepare(self, obstacles, goal, *, corner_cutting: bool) -> PlanMaps:
        """The action map and value image of each (map, goal) (a model without the agent channel).

        Args:
          obstacles: bool[U, H, W], the distinct maps.
          goal: int32[U, 2], (row, col) of each row's goal.
          corner_cutting: static bool, keyword-only; unused (the network plans one rule).

        Returns:
          A :class:`PlanMaps`: ``actions`` int32[U, H, W] (the argmax of the logits over the 8
          moves, or the 24 actions of a metacontroller) and ``value`` float32[U, H, W] (None for a
          model without one); both None for a model that reads the agent's cell (it decides at
          every step).
        """
        if self.model_config.include_agent:
            return PlanMaps(None, None)
        obs = jax.vmap(lambda o, g: observation(o, g, g, False))(obstacles, goal)
        out = self._apply(obs, goal)
        actions = jnp.argmax(out.policy_logits[..., : self._num_actions], axis=-1)
        return PlanMaps(actions.astype(jnp.int32), getattr(out, "value", None))

    def decide(self, maps: PlanMaps, obstacles, positions, goals):
        """The action of B rollouts at their current cells.

        Args:
          maps: the :class:`PlanMaps` of :meth:`prepare`, gathered to the B rollouts' rows.
          obstacles: bool[B, H, W].
          positions: int32[B, 2], each rollout's current cell.
          goals: int32[B, 2].

        Returns:
          int32[B], each rollout's action: read from ``maps.actions``, or (a model that reads the
          agent's cell) the argmax of a forward pass at ``positions``.
        """
        if maps.actions is not None:
            return _read_at(maps.actions, positions)
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, True))(obstacles, positions, goals)
        logits = self._apply(obs, positions.astype(jnp.int32)).logits
        return jnp.argmax(logits[..., : self._num_actions], axis=-1).astype(jnp.int32)

    def start_value(self, obstacles, start, goal):
        """The value image of the first forward pass (at the start), for a model that reads the
        agent's cell.

        Args:
          obstacles: bool[B, H, W].
          start: int32[B, 2], each rollout's start cell.
          goal: int32[B, 2].

        Returns:
          float32[B, H, W], the value image; None for a model without a value image.
        """
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, True))(obstacles, start, goal)
        return getattr(self._apply(obs, start), "value", None)

    def executor(self, *, corner_cutting: bool) -> engine.Executor:
        """The executor of the planner's actions.

        Args:
          corner_cutting: bool, keyword-only; the moves' corner rule.

        Returns:
          The :class:`vin_jax.core.engine.Executor`: the grid options' (8 moves then 16 two-step
          options) for a metacontroller, else the 8 primitive moves.
        """
        if self.options:
            return grid_executor(corner_cutting)
        return engine.Executor(corner_cutting=corner_cutting)

    def check_maps(self, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """ValueError when the maps are smaller than the model's effective kernel.

        Args:
          obstacles: bool[B, H, W] (NumPy), the maps.
          goal: int[B, 2] (NumPy), the goals (unused).
        """
        eff = self.model_config.effective_kernel
        h, w = obstacles.shape[-2:]
        if eff > max(h, w):
            raise ValueError(
                f"obstacles: {h}x{w} maps are smaller than the model's {eff}x{eff} kernel"
            )

    def min_budget(self, obstacles, *, start, goal, corner_cutting):
        """None: the BFS length is this planner's optimum (the protocol's host-side budget hook).

        Args:
          obstacles: bool[B, H, W] (NumPy), unused.
          start: int[B, 2] (NumPy), keyword-only; unused.
          goal: int[B, 2] (NumPy), keyword-only; unused.
          corner_cutting: bool, keyword-only; unused.
        """
        return None

    def horizon(self, grid_shape: tuple[int, int] | None = None) -> int | None:
        """The longest BFS length this planner is known to plan (``metadata["horizon"]``), else,
        for a planner of a fixed depth trained on a known grid (``metadata["grid_shape"]``), the
        paper's K of that grid (the longest paths it saw); else, for a hand-built planner without
        metadata, its config's recurrence depth ``k`` (a VIN's or a CNN's K).
        ``metadata["horizon"]`` must be an integer (a horizon diagnostic's summary goes under
        ``metadata["horizon_diagnostic"]``); ValueError otherwise.

        Args:
          grid_shape: (H, W), the maps it plans: the K rule of that grid for a config whose ``k`` is
            None; None (default): no such rule.

        Returns:
          int, the horizon in moves; None for a planner run to its fixed point (MVProp, gated
          propagation), a reactive network, or ``k`` None without ``grid_shape`` (no horizon).
        """
        if "horizon" in self.metadata:
            h = self.metadata["horizon"]
            if isinstance(h, bool) or not isinstance(h, numbers.Integral):
                raise ValueError(
                    f"metadata['horizon']: expected an integer (the longest BFS length this "
                    f"planner is known to plan), got {h!r}; a horizon diagnostic's summary "
                    f"belongs under metadata['horizon_diagnostic']"
                )
            return int(h)
        if isinstance(self.model_config, MVPropConfig | GatedPropConfig):
            return None
        shape = self.metadata.get("grid_shape")
        if shape is not None:
            return default_k(*shape)
        if not hasattr(self.model_config, "k"):
            return None  # a reactive network: no recurrence depth
        k = self.model_config.k
        if k is None:
            return None if grid_shape is None else default_k(*grid_shape)
        return int(k)

    def warn_horizon(self, length: np.ndarray, grid_shape: tuple[int, int]) -> None:
        """A :class:`HorizonWarning` when some BFS length is over twice :meth:`horizon`.

        Args:
          length: int[B] (NumPy), the rows' BFS lengths.
          grid_shape: (H, W), the maps planned.
        """
        horizon = self.horizon(grid_shape)
        if horizon is not None and int(length.max()) > 2 * horizon:
            trained, source = self.metadata.get("grid_shape"), ""
            if trained is not None:
                source = f"was trained on {tuple(trained)} maps and "
            elif "horizon" not in self.metadata:
                source = f"(a depth of k={horizon} iterations) "
            warnings.warn(
                f"planner: paths of up to {int(length.max())} moves on {grid_shape[0]}x"
                f"{grid_shape[1]} maps, but this planner {source}is known to plan about "
                f"{horizon} moves; expect failures on the longer paths",
                HorizonWarning,
                stacklevel=4,
            )


# A run folder of a hierarchy's level is not a planner of its own: (config key, what it is,
# what to plan with instead).
_NOT_PLANNERS = (
    (
        "windows",
        "a rooms sub-controller (a room-window policy over 8 moves + STOP)",
        "export the rooms run above it (python -m experiments.export_rooms --run RUN --name "
        "NAME) and plan with vin_jax.pretrained.load(NAME)",
    ),
    (
        "supervision",
        "the sub-controller of a four-rooms hierarchy (its options' policies)",
        "pass the four-rooms run folder above it (holding sub/ and meta/)",
    ),
    (
        "mask_unavailable",
        "the metacontroller of a four-rooms hierarchy (it chooses options, not moves)",
        "pass the four-rooms run folder above it (holding sub/ and meta/)",
    ),
)


def _check_not_a_level(config: dict, where: str) -> None:
    """ValueError when a run's ``config`` is a hierarchy's level (not a flat or options
    planner), saying what it is and what to plan with."""
    for key, what, instead in _NOT_PLANNERS:
        if isinstance(config, dict) and key in config:
            raise ValueError(f"planner: {where} is {what}, not a planner; {instead}")


def _check_flat_actions(run: RestoredRun, where: str) -> None:
    """ValueError when ``run``'s model's actions are not a flat planner's 8 moves (or a
    metacontroller's 24)."""
    options = run.config.get("actions") == "options"
    need = NUM_GRID_ACTIONS if options else 8
    if run.model_config.num_actions != need:
        raise ValueError(
            f"planner: {where} is a model of {run.model_config.num_actions} actions, not a "
            f"{'metacontroller (8 moves + 16 options)' if options else 'flat planner (8 moves)'}"
        )


@dataclasses.dataclass(frozen=True)
class BFSPlanner:
    """The shortest-path expert as a planner: its optimal move at every cell (the lowest-index
    optimal move), value minus the path cost to the goal (-inf where it cannot be reached).

    Attributes:
      move_cost: ``"unit"`` (the BFS: every move 1) or ``"octile"`` (a diagonal sqrt 2, exact:
        :mod:`vin_jax.domains.shortest_path`). :func:`vin_jax.plan` sets it from its own
        ``move_cost`` (:meth:`for_move_cost`); the expert plans under every corner rule.
    """

    move_cost: str = "unit"

    def __post_init__(self):
        shortest_path.check_move_cost(self.move_cost)

    def supported_rules(self) -> tuple[tuple[bool, str], ...]:
        """Every (corner_cutting, move_cost) pair.

        Returns:
          tuple of ``(bool, str)`` pairs: both corner rules times every move cost of
          :data:`vin_jax.domains.shortest_path.MOVE_COSTS`.
        """
        return tuple((cc, mc) for cc in (True, False) for mc in shortest_path.MOVE_COSTS)

    def for_move_cost(self, move_cost: str) -> BFSPlanner:
        """The expert of ``move_cost``.

        Args:
          move_cost: ``"unit"`` or ``"octile"``.

        Returns:
          A :class:`BFSPlanner`: ``self`` where ``move_cost`` is already its own, else a new one.
        """
        return self if move_cost == self.move_cost else BFSPlanner(move_cost)

    def prepare(self, obstacles, goal, *, corner_cutting: bool) -> PlanMaps:
        """The expert's optimal move and value at every cell of each (map, goal).

        Args:
          obstacles: bool[U, H, W], the distinct maps.
          goal: int32[U, 2], (row, col) of each row's goal.
          corner_cutting: static bool, keyword-only; the moves' corner rule.

        Returns:
          A :class:`PlanMaps`: ``actions`` int32[U, H, W], the lowest-index optimal move (0
          where there is none), and ``value`` float32[U, H, W], minus the path cost to the goal
          (-inf where it cannot be reached).
        """
        if self.move_cost == "unit":

            def one(o, g):
                dist = bfs.distance_map(o, g, corner_cutting)
                optimal = bfs.optimal_actions(o, dist, corner_cutting)
                act = jnp.where(optimal.any(-1), jnp.argmax(optimal, -1), 0).astype(jnp.int32)
                return act, jnp.where(dist < bfs.UNREACHABLE, -dist.astype(jnp.float32), -jnp.inf)

        else:

            def one(o, g):
                cost = shortest_path.cost_map(o, g, corner_cutting, self.move_cost)
                optimal = shortest_path.optimal_actions(o, cost, corner_cutting, self.move_cost)
                act = jnp.where(optimal.any(-1), jnp.argmax(optimal, -1), 0).astype(jnp.int32)
                return act, -cost.value()

        return PlanMaps(*jax.vmap(one)(obstacles, goal))

    def decide(self, maps: PlanMaps, obstacles, positions, goals):
        """The expert's move at each rollout's current cell.

        Args:
          maps: the :class:`PlanMaps` of :meth:`prepare`, gathered to the B rollouts' rows.
          obstacles: bool[B, H, W] (unused).
          positions: int32[B, 2], each rollout's current cell.
          goals: int32[B, 2] (unused).

        Returns:
          int32[B], ``maps.actions`` at ``positions``.
        """
        return _read_at(maps.actions, positions)

    def executor(self, *, corner_cutting: bool) -> engine.Executor:
        """The executor of the 8 primitive moves.

        Args:
          corner_cutting: bool, keyword-only; the moves' corner rule.

        Returns:
          A :class:`vin_jax.core.engine.Executor` of the primitive moves.
        """
        return engine.Executor(corner_cutting=corner_cutting)

    def check_maps(self, obstacles, goal) -> None:
        """Nothing to check: the expert plans on maps of any size.

        Args:
          obstacles: bool[B, H, W] (NumPy), unused.
          goal: int[B, 2] (NumPy), unused.
        """
        return None

    def min_budget(self, obstacles, *, start, goal, corner_cutting):
        """None: the BFS length is the expert's optimum.

        Args:
          obstacles: bool[B, H, W] (NumPy), unused.
          start: int[B, 2] (NumPy), keyword-only; unused.
          goal: int[B, 2] (NumPy), keyword-only; unused.
          corner_cutting: bool, keyword-only; unused.
        """
        return None


register_planner(Planner, ("params",))
register_planner(BFSPlanner, ())


__all__ = ["BFSPlanner", "HorizonWarning", "Planner"]
