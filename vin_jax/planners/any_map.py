"""The any-map hierarchy as a planner (:mod:`vin_jax.core.protocol`): HPA*-style clusters on
any grid map, option models from the trained gated propagation (``gated32``), computed once per
map and shared by every query on it (:mod:`vin_jax.hierarchy.abstract`).

    planner = AnyMapPlanner.from_planner(vin_jax.pretrained.load("gated32"))
    result = vin_jax.plan(planner, obstacles, goal, start)   # groups rows by map

``vin_jax.plan`` hands the rows to :meth:`AnyMapPlanner.plan_rows`, which computes one
:class:`~vin_jax.hierarchy.abstract.MapCache` per distinct map and solves every query of that map
on it (vmapped); :func:`vin_jax.plan_fn` goes through the protocol (``prepare``: the cache and the
goal's values of each row, then the hierarchy's move at every cell; ``decide``: read it), the same
moves. Moves follow the corner-cutting rule (``corner_cutting=True`` only).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.protocol import PlanMaps, PlanResult, register_planner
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
class AnyMapPlanner:
    """Fixed-size clusters, entrances on their borders, learned option models, abstract search.

    Attributes:
      model_config: the gated propagation's config (the sub-controller).
      params: its trained parameters (a pytree leaf; not compared).
      clusters: the decomposition (cluster side, entrance slots per border, piece length).
      metadata: what is known about it; not compared.
    """

    model_config: GatedPropConfig
    params: Any = dataclasses.field(compare=False, repr=False)
    clusters: ClusterConfig = ClusterConfig()
    metadata: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.model_config, GatedPropConfig):
            raise ValueError(
                f"model_config: expected a GatedPropConfig (the gated propagation), got "
                f"{type(self.model_config).__name__}"
            )
        if not isinstance(self.clusters, ClusterConfig):
            raise ValueError(
                f"clusters: expected a ClusterConfig, got {type(self.clusters).__name__}"
            )

    @classmethod
    def from_planner(cls, planner, clusters: ClusterConfig | None = None) -> AnyMapPlanner:
        """The hierarchy over a trained gated-propagation :class:`vin_jax.Planner` (e.g.
        ``vin_jax.pretrained.load("gated32")``)."""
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
        return cls(cfg, planner.params, clusters or ClusterConfig(), meta)

    # --- the cache and the queries ----------------------------------------------------------------

    def prepare_map(
        self, obstacles: jax.Array, *, corner_cutting: bool = True
    ) -> abstract.MapCache:
        """The per-map cache (pure, jittable).

        Args:
          obstacles: bool[H, W].
          corner_cutting: must be True (the entrances and moves assume corner cutting).

        Returns:
          The :class:`~vin_jax.hierarchy.abstract.MapCache` (a pytree, reusable across goals).
        """
        _check_corner_cutting(corner_cutting)
        return abstract.prepare_map(self.params, self.model_config, self.clusters, obstacles)

    def solve(self, cache: abstract.MapCache, start, goal, budget, max_steps: int):
        """B queries on one map's cache.

        Args:
          cache: the map's :meth:`prepare_map`.
          start, goal: int32[B, 2].
          budget: int32[B], each row's step budget (<= ``max_steps``).
          max_steps: static, the rollouts' length.

        Returns:
          ``(rollout, query)``: :class:`abstract.Rollout` and :class:`abstract.Query`, leading
          axis B.
        """
        return abstract.solve(
            cache, self.model_config, start, goal, budget, max_steps, self.clusters.margin
        )

    # --- the protocol -----------------------------------------------------------------------------

    def prepare_query(
        self, cache: abstract.MapCache, goal: jax.Array, *, corner_cutting: bool = True
    ) -> PlanMaps:
        """One goal on a cached map: the goal's option and the abstract values, then the
        hierarchy's move at every cell.

        Args:
          cache: the map's :meth:`prepare_map`.
          goal: int32[2].
          corner_cutting: must be True.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` with the move int32[H, W] at every cell.
        """
        _check_corner_cutting(corner_cutting)
        h, w = cache.obstacles.shape
        cells = jnp.stack(jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij"), -1)
        cells = cells.reshape(-1, 2).astype(jnp.int32)
        q = abstract.query(cache, goal, self.model_config, self.clusters.margin)
        moves = jax.vmap(lambda x: abstract.choose(cache, q, x)[0])(cells)
        return PlanMaps(moves.reshape(h, w), None)

    def prepare(self, obstacles, goal, *, corner_cutting: bool) -> PlanMaps:
        """:meth:`prepare_query` on each row's :meth:`prepare_map`.

        Args:
          obstacles: bool[U, H, W].
          goal: int32[U, 2].
          corner_cutting: must be True.

        Returns:
          :class:`~vin_jax.core.protocol.PlanMaps` with leading axis U.
        """
        _check_corner_cutting(corner_cutting)
        return jax.vmap(lambda o, g: self.prepare_query(self.prepare_map(o), g))(obstacles, goal)

    def decide(self, maps: PlanMaps, obstacles, positions, goals):
        a = maps.actions
        return a[jnp.arange(a.shape[0]), positions[:, 0], positions[:, 1]]

    def executor(self, *, corner_cutting: bool) -> engine.Executor:
        _check_corner_cutting(corner_cutting)
        return engine.Executor(corner_cutting=corner_cutting)

    def check_maps(self, obstacles: np.ndarray, goal: np.ndarray) -> None:
        h, w = obstacles.shape[-2:]
        if min(h, w) < 2:
            raise ValueError(f"obstacles: expected maps of at least 2x2, got {h}x{w}")

    def min_budget(self, obstacles, *, start, goal, corner_cutting):
        return None

    def plan_rows(self, obstacles: np.ndarray, *, start: np.ndarray, goal: np.ndarray,
                  budget: int | None, corner_cutting: bool) -> PlanResult:  # fmt: skip
        """:func:`vin_jax.plan`'s host path for this planner (rows already checked): one cache
        per distinct map, every query of the map solved on it. The BFS lengths (``length``, the
        default budget) are computed as ``plan`` does for every planner."""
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
            cache = _prepare_map_jit(self, jnp.asarray(obstacles[first[m]]))
            r = bucket(len(rows), 1024, least=8)
            for k in range(0, len(rows), r):
                part = rows[k : k + r]
                idx = pad(part, r)
                ro, _ = _solve_jit(
                    self, cache, jnp.asarray(start[idx]), jnp.asarray(goal[idx]),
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


register_planner(AnyMapPlanner, ("params",))


__all__ = ["AnyMapPlanner"]
