"""The wall certificate of the gated propagation's learned gate
(:mod:`vin_jax.models.gated_prop`): with ``gate_input="map"`` the gate reads only the 3x3
obstacle neighbourhood of a cell (512 patterns), so checking every pattern shows, for any map,
which walls the gate closes and whether a plan can enter one it leaves open, under the rule the
model plans under (its config's ``corner_cutting`` and ``move_cost``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from vin_jax.models.gated_prop import (
    DEFAULT_RULE,
    GatedPropConfig,
    cost_image,
    gate_image,
    move_weights,
)

_RING = [(r, c) for r in range(3) for c in range(3) if (r, c) != (1, 1)]


def _patterns() -> np.ndarray:
    """float32[512, 3, 3]: every 3x3 obstacle neighbourhood (pattern i: bit j = cell j, row-major)."""
    return ((np.arange(512)[:, None] >> np.arange(9)) & 1).reshape(512, 3, 3).astype(np.float32)


def _ring_detour(
    pattern: np.ndarray, corner_cutting: bool = True, target: tuple[int, int] | None = None
) -> int | None:
    """The most moves between two free cells of a wall's ring (its 8 neighbours) through free
    ring cells only, or None if some two are not connected so: king moves with corner cutting;
    without it cardinal moves only (every diagonal move between two ring cells passes the wall
    at the centre). ``target``: a free ring cell; the most moves from any free ring cell to it
    instead (None if one cannot reach it so)."""
    near = (lambda dr, dc: max(dr, dc) == 1) if corner_cutting else (lambda dr, dc: dr + dc == 1)
    free = [rc for rc in _RING if pattern[rc] == 0]
    worst = 0
    for src in free if target is None else [target]:
        dist, frontier = {src: 0}, [src]
        while frontier:
            nxt = []
            for r, c in frontier:
                for q in free:
                    if q not in dist and near(abs(q[0] - r), abs(q[1] - c)):
                        dist[q] = dist[(r, c)] + 1
                        nxt.append(q)
            frontier = nxt
        if len(dist) < len(free):
            return None
        worst = max(worst, *dist.values())
    return worst


def wall_certificate(params: dict, config: GatedPropConfig) -> dict:
    """Check the learned gate on every 3x3 obstacle neighbourhood.

    Off-grid cells read as free, as the zero-padded conv sees them; only for
    ``gate_input="map"``, where the gate depends on nothing else.

    Args:
      params: the gated propagation's parameters (:func:`vin_jax.models.gated_prop.init`).
      config: its :class:`vin_jax.models.gated_prop.GatedPropConfig`; ``config.rule`` is the
        moves' rule the certificate is for. ``gate="mask"`` (no learned gate): all counts 0.

    Returns:
      A dict with ``patterns`` (512) and:

      - ``walls_open``: patterns with an obstacle centre that the gate leaves open (of 256);
      - ``walls_enterable``: those of them a greedy plan might still enter. An open wall ``s`` is
        never entered from a neighbour that reaches the goal when its ring's other walls are closed
        whatever lies beyond the 3x3, its free ring cells are connected through each other within
        ``D`` king moves, and its least cost (over goal positions) exceeds ``(D - 1)`` times the
        largest free-cell cost: the next ring cell towards ``s``'s best neighbour is then worth more
        than ``s``. Under another rule than (corner cutting, unit moves) (``config.rule``) the
        ring's moves are those of the rule (cardinal only without corner cutting) and the bound is
        ``D`` times the longest ring move's length times the largest free-cell cost (the first move
        out of the neighbour may be longer than the one into ``s``), checked for each goal position
        in the 3x3 with the wall's cost there (a goal on a ring cell: ``D`` is the most moves from a
        free ring cell to it, as it is then ``s``'s best neighbour); without corner cutting a
        diagonal move past an open wall (a blocked move) is never taken either when that wall's
        least cost times sqrt 2 (octile; 1 for unit moves) exceeds twice the largest free-cell cost
        (the two cardinal moves round the other, free, corner are cheaper; a walled other corner is
        closed, as the ring's other walls are). 0: no plan on any map, at any path length, enters an
        obstacle;
      - ``enterable_detour_moves``: for those, the moves (at the largest free-cell cost, each of the
        longest length) a way round the wall must exceed before a path through it can be cheaper
        (None when no wall is enterable);
      - ``free_closed``: patterns with a free centre that the gate closes (cells no plan reaches);
      - ``max_free_cost`` and ``min_open_wall_cost`` (over every pattern and goal position).
    """
    if config.gate == "mask":
        return {
            "patterns": 512,
            "walls_open": 0,
            "walls_enterable": 0,
            "free_closed": 0,
            "enterable_detour_moves": None,
        }
    if config.gate_input != "map":
        raise ValueError(
            "config: gate_input='all' makes the gate depend on the goal as well; the 512 map "
            "patterns do not cover it (use gate_input='map')"
        )
    maps = _patterns()
    wall = maps[:, 1, 1] > 0
    # Costs depend on the goal too: no goal in the 3x3, or the goal on each of its 9 cells.
    goals = np.zeros((10, 3, 3), np.float32)
    goals[1:].reshape(9, 9)[np.arange(9), np.arange(9)] = 1.0
    obs = np.stack(np.broadcast_arrays(goals[:, None], maps[None]), -1).reshape(-1, 3, 3, 2)
    gate = np.asarray(gate_image(params, jnp.asarray(obs[:512]), config))[:, 1, 1]
    cost = np.asarray(cost_image(params, jnp.asarray(obs), config))[:, 1, 1].reshape(10, 512)
    legal = (goals[:, None] * maps[None]).sum((-1, -2)) == 0  # a goal is never on an obstacle
    legal[1 + 4] = False  # nor on the centre whose cost is asked
    free_cost = np.where(legal & ~wall, cost, -np.inf).max()
    open_walls = np.flatnonzero(wall & (gate > 0))
    wall_cost = np.where(legal, cost, np.inf).min(0)

    def always_closed(p: np.ndarray, rc: tuple[int, int]) -> bool:
        # the ring wall at rc: is no open wall pattern consistent with the cells p shows of it?
        dr, dc = rc[0] - 1, rc[1] - 1
        for q in open_walls:
            view = maps[q]
            rows = slice(max(0, -dr), 3 - max(0, dr))
            cols = slice(max(0, -dc), 3 - max(0, dc))
            seen = p[max(0, dr) : 3 + min(0, dr), max(0, dc) : 3 + min(0, dc)]
            if np.array_equal(view[rows, cols], seen):
                return False
        return True

    corner_cutting, move_cost = config.rule
    diagonal = float(move_weights(move_cost).max())
    ring_move = diagonal if corner_cutting else 1.0  # the longest move along the ring

    def cheap_enough(detour: int, cost: float) -> bool:
        if config.rule == DEFAULT_RULE:
            return cost > max(detour - 1, 0) * free_cost
        corners_safe = corner_cutting or diagonal * cost > 2 * free_cost
        return corners_safe and cost > detour * ring_move * free_cost

    def ways_round(p: np.ndarray, i: int) -> bool:
        if config.rule == DEFAULT_RULE:
            detour = _ring_detour(p, corner_cutting)
            return detour is not None and cheap_enough(detour, wall_cost[i])
        # Per goal position: the wall's cost with the goal there, against the detour to the
        # goal (on a ring cell: the goal is s's best neighbour) or across the ring (no goal in
        # the 3x3).
        for g in np.flatnonzero(legal[:, i]):
            target = None if g == 0 else divmod(int(g) - 1, 3)
            detour = _ring_detour(p, corner_cutting, target)
            if detour is None or not cheap_enough(detour, cost[g, i]):
                return False
        return True

    enterable = 0
    enterable_cost = np.inf
    for i in open_walls:
        p = maps[i]
        safe = all(always_closed(p, rc) for rc in _RING if p[rc] > 0) and ways_round(p, i)
        enterable += not safe
        if not safe:
            enterable_cost = min(enterable_cost, float(wall_cost[i]))
    # A path through an enterable wall pays at least its cost, a move at most diagonal *
    # free_cost: the wall is preferred only to ways round it that many moves longer.
    detour = int(enterable_cost // (diagonal * free_cost)) if enterable else None
    return {
        "patterns": 512,
        "walls_open": int(len(open_walls)),
        "walls_enterable": int(enterable),
        "free_closed": int(((gate == 0) & ~wall).sum()),
        "max_free_cost": float(free_cost),
        "min_open_wall_cost": float(wall_cost[open_walls].min()) if len(open_walls) else None,
        "enterable_detour_moves": detour,
    }


__all__ = ["wall_certificate"]
