"""The any-map decomposition of the one hierarchy (:class:`vin_jax.HierarchyPlanner` with
``options=ClusterOptions(...)``): HPA*-style clusters on any grid map, option models from the
trained gated propagation (``gated32``), computed once per map and shared by every query on it
(:mod:`vin_jax.hierarchy.abstract`).

    planner = vin_jax.HierarchyPlanner.any_map(vin_jax.pretrained.load("gated32"))
    result = vin_jax.plan(planner, obstacles, start=start, goal=goal)   # groups rows by map

``vin_jax.plan`` hands the rows to :meth:`ClusterOptions.plan_rows`, which computes one
:class:`~vin_jax.hierarchy.abstract.MapCache` per distinct map and solves every query of that map
on it (vmapped); :func:`vin_jax.plan_fn` goes through the protocol (``prepare_map``, then
``prepare_query``: the goal's values and the hierarchy's move at every cell; ``decide``: read it),
the same moves. Moves follow the corner-cutting rule (``corner_cutting=True`` only).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.protocol import PlanMaps, PlanResult
from vin_jax.domains import bfs
from vin_jax.hierarchy import abstract
from vin_jax.hierarchy.clusters import ClusterConfig
from vin_jax.models.gated_prop import GatedPropConfig
from vin_jax.planners.rows import bucket, budget_bucket, check_reachable, pad


def _check_corner_cutting(corner_cutting: bool) -> None:
    if corner_cutting is not True:
        raise ValueError(
            f"corner_cutting: the any-map hierarchy's entrances and moves assume the corner-"
            f"cutting rule (True), got {corner_cutting!r}"
        )


@dataclasses.dataclass(frozen=True)
class ClusterOptions:
    """Fixed-size clusters, entrances on their borders, learned option models (the gated
    propagation on each cluster window), abstract min-plus search; the hierarchy decides at
    every cell.

    Attributes:
      clusters: the decomposition (cluster side, entrance slots per border, piece length, goal
        window margin).
    """

    clusters: ClusterConfig = ClusterConfig()

    def __post_init__(self):
        if not isinstance(self.clusters, ClusterConfig):
            raise ValueError(
                f"clusters: expected a ClusterConfig, got {type(self.clusters).__name__}"
            )

    default_cap = None  # no option runs for more than one move: every cell is a decision

    def check_levels(self, planner) -> None:
        """ValueError unless ``planner``'s sub-controller is a gated propagation for the default
        rule and it has no metacontroller.

        Args:
          planner: the :class:`~vin_jax.planners.hierarchy.HierarchyPlanner`.
        """
        cfg = planner.sub_config
        if not isinstance(cfg, GatedPropConfig) or planner.sub_params is None:
            raise ValueError(
                f"sub_config: the any-map hierarchy's sub-controller is a gated propagation "
                f"(GatedPropConfig, with its parameters), got {type(cfg).__name__}"
            )
        if cfg.rule != (True, "unit"):
            raise ValueError(
                f"sub_config: its gated propagation plans under (corner_cutting={cfg.rule[0]}, "
                f"move_cost={cfg.rule[1]!r}); the any-map hierarchy's entrances and option "
                f"fields assume corner cutting and unit moves (e.g. pretrained 'gated32')"
            )
        if planner.meta_config is not None:
            raise ValueError("meta_config: the any-map hierarchy has no metacontroller")

    # --- the cache and the queries ----------------------------------------------------------

    def prepare_map(self, planner, obstacles: jax.Array, corner_cutting: bool):
        """The per-map :class:`~vin_jax.hierarchy.abstract.MapCache` of ``obstacles`` bool[H, W].

        Args:
          planner: the hierarchy.
          obstacles: bool[H, W].
          corner_cutting: must be True.

        Returns:
          The cache (a pytree, reusable across goals and jitted calls).
        """
        _check_corner_cutting(corner_cutting)
        return abstract.prepare_map(
            planner.sub_params, planner.sub_config, self.clusters, obstacles
        )

    def solve(self, planner, cache, start, goal, budget, max_steps: int):
        """B queries on one map's cache.

        Args:
          planner: the hierarchy.
          cache: the map's cache.
          start, goal: int32[B, 2].
          budget: int32[B], each row's step budget (<= ``max_steps``).
          max_steps: static, the rollouts' length.

        Returns:
          ``(rollout, query)``: :class:`abstract.Rollout` and :class:`abstract.Query`, leading
          axis B.
        """
        return abstract.solve(
            cache, planner.sub_config, start, goal, budget, max_steps, self.clusters.margin
        )

    def prepare_query(self, planner, cache, goal: jax.Array, corner_cutting: bool) -> PlanMaps:
        """One goal on a cached map: the goal's option and the abstract values, then the
        hierarchy's move at every cell.

        Args:
          planner: the hierarchy.
          cache: the map's cache.
          goal: int32[2].
          corner_cutting: must be True.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` with the move int32[H, W] at every cell.
        """
        _check_corner_cutting(corner_cutting)
        h, w = cache.obstacles.shape
        cells = jnp.stack(jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij"), -1)
        cells = cells.reshape(-1, 2).astype(jnp.int32)
        q = abstract.query(cache, goal, planner.sub_config, self.clusters.margin)
        moves = jax.vmap(lambda x: abstract.choose(cache, q, x)[0])(cells)
        return PlanMaps(moves.reshape(h, w), None)

    # --- the protocol -------------------------------------------------------------------------

    def decide(self, planner, maps: PlanMaps, obstacles, positions, goals) -> jax.Array:
        """int32[B]: the move the plan holds at each row's cell.

        Args:
          planner: the hierarchy.
          maps: :class:`PlanMaps` with leading axis B.
          obstacles: bool[B, H, W] (unused).
          positions, goals: int32[B, 2].

        Returns:
          int32[B].
        """
        a = maps.actions
        return a[jnp.arange(a.shape[0]), positions[:, 0], positions[:, 1]]

    def executor(self, planner, corner_cutting: bool) -> engine.Executor:
        """The primitive moves' executor (the hierarchy chose a move at every cell).

        Args:
          planner: the hierarchy.
          corner_cutting: must be True.

        Returns:
          The :class:`~vin_jax.core.engine.Executor`.
        """
        _check_corner_cutting(corner_cutting)
        return engine.Executor(corner_cutting=corner_cutting)

    def check_maps(self, planner, obstacles: np.ndarray, goal: np.ndarray) -> None:
        """ValueError unless the maps are at least 2 x 2.

        Args:
          planner: the hierarchy.
          obstacles: bool[B, H, W].
          goal: int32[B, 2].
        """
        h, w = obstacles.shape[-2:]
        if min(h, w) < 2:
            raise ValueError(f"obstacles: expected maps of at least 2x2, got {h}x{w}")

    def min_budget(self, planner, obstacles, start, goal, corner_cutting):
        """None: the default budget is twice the BFS length.

        Args:
          planner, obstacles, start, goal, corner_cutting: as the protocol's.
        """
        return None

    def plan_rows(self, planner, obstacles: np.ndarray, start: np.ndarray, goal: np.ndarray,
                  budget: int | None, corner_cutting: bool) -> PlanResult:  # fmt: skip
        """:func:`vin_jax.plan`'s host path for this decomposition (rows already checked): one
        cache per distinct map, every query of the map solved on it. The BFS lengths (``length``,
        the default budget) are computed as ``plan`` does for every planner.

        Args:
          planner: the hierarchy.
          obstacles: bool[B, H, W].
          start, goal: int32[B, 2].
          budget: the step budget of every row, or None (twice its BFS length).
          corner_cutting: must be True.

        Returns:
          A :class:`~vin_jax.core.protocol.PlanResult` of NumPy arrays.
        """
        _check_corner_cutting(corner_cutting)
        n, h, w = obstacles.shape
        keys = np.packbits(obstacles.reshape(n, -1), axis=1)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        by_map = [np.flatnonzero(inverse == m) for m in range(len(first))]
        length = np.zeros(n, np.int32)
        for m, rows in enumerate(by_map):
            o = jnp.asarray(obstacles[first[m]])
            for k in range(0, len(rows), 64):
                part = rows[k : k + 64]
                idx = pad(part, bucket(len(part), 64, least=8))
                out = _bfs_lengths(o, jnp.asarray(goal[idx]), jnp.asarray(start[idx]))
                length[part] = np.asarray(out)[: len(part)]
        check_reachable(length, start=start, goal=goal)
        if budget is None:
            row_budget = np.maximum(2 * length, 1).astype(np.int32)
        else:
            row_budget = np.full(n, int(budget), np.int32)
        max_steps = budget_bucket(int(row_budget.max()))
        path = np.zeros((n, max_steps + 1, 2), np.int32)
        steps = np.zeros(n, np.int32)
        reached = np.zeros(n, bool)
        hit = np.zeros(n, bool)
        for m, rows in enumerate(by_map):
            cache = _prepare_map_jit(planner, jnp.asarray(obstacles[first[m]]))
            r = bucket(len(rows), 1024, least=8)
            for k in range(0, len(rows), r):
                part = rows[k : k + r]
                idx = pad(part, r)
                ro, _ = _solve_jit(
                    planner, cache, jnp.asarray(start[idx]), jnp.asarray(goal[idx]),
                    jnp.asarray(row_budget[idx]), max_steps,
                )  # fmt: skip
                ro = jax.device_get(ro)
                j = len(part)
                path[part], steps[part] = ro.path[:j], ro.steps[:j]
                reached[part], hit[part] = ro.reached[:j], ro.hit[:j]
        return PlanResult(
            reached, steps, steps.copy(), path, hit, None, length, np.zeros(n, np.int32)
        )


@jax.jit
def _bfs_lengths(obstacles, goal, start):
    return jax.vmap(lambda g, s: bfs.distance_map(obstacles, g)[s[0], s[1]])(goal, start)


_prepare_map_jit = jax.jit(lambda planner, obstacles: planner.prepare_map(obstacles))
_solve_jit = jax.jit(
    lambda planner, cache, start, goal, budget, max_steps: planner.solve(
        cache, start, goal, budget, max_steps
    ),
    static_argnums=(5,),
)


__all__ = ["ClusterOptions"]
