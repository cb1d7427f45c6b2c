"""The exact shortest-path expert of the field's rules: unit or octile move costs, with or
without corner cutting (all jittable).

The grid benchmarks (Sturtevant 2012, :mod:`vin_jax.data.movingai`) count a diagonal move as
sqrt 2 (*octile* costs) and forbid corner cutting (a diagonal move needs both orthogonal
neighbours free, :func:`vin_jax.core.moves.legal_moves`). The BFS expert
(:mod:`vin_jax.domains.bfs`) counts every move as 1 (*unit* costs): its distances are this
module's under ``move_cost="unit"``.

Exact costs. Every path cost is ``ones + roots * sqrt(2)`` with integer counts (``ones``: the
cardinal moves; ``roots``: the diagonal ones; under unit costs every move counts in ``ones``), and
since sqrt 2 is irrational that pair *is* the cost: two costs are equal iff their pairs are, and
:func:`cost_less` compares two exactly with integer arithmetic (the sign of ``x + y sqrt 2`` is
that of ``x^2 - 2 y^2`` when ``x`` and ``y`` differ in sign, computed in 64 bits from uint32
halves, so no JAX x64 mode is needed). A float32 cost of a long octile path is not exact enough
to find its optimal moves: two costs of a 2000-move path can differ by less than float32's
resolution there.

The distance map is a Bellman-Ford fixed point from the goal over the 8 shifted neighbour
images, in a ``lax.while_loop`` that stops when nothing changes (at most the number of moves of
the longest shortest path plus one sweeps); moves are symmetric, so one run from the goal labels
every cell. Unit costs use the bit-parallel BFS. Both are tested equal to the plain-Python heapq
Dijkstra :func:`numpy_dijkstra` under all four (corner rule, move cost) pairs.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import MOVES, check_obstacles, legal_moves, shift
from vin_jax.domains import bfs

MOVE_COSTS: tuple[str, ...] = ("unit", "octile")
UNREACHABLE: int = bfs.UNREACHABLE  # both counts of a cell that cannot reach the goal
SQRT2: float = math.sqrt(2.0)
_DIAGONAL: np.ndarray = (MOVES[:, 0] != 0) & (MOVES[:, 1] != 0)  # bool[8]


def check_move_cost(move_cost) -> str:
    """``move_cost`` if it is ``"unit"`` or ``"octile"``, else a ValueError.

    Args:
      move_cost: the value to check.

    Returns:
      str, ``move_cost`` unchanged.
    """
    if not isinstance(move_cost, str) or move_cost not in MOVE_COSTS:
        raise ValueError(f"move_cost: expected 'unit' or 'octile', got {move_cost!r}")
    return move_cost


def check_corner_cutting(corner_cutting) -> bool:
    """``corner_cutting`` if it is a real bool (not ``"no"``, None, 0 or 1), else a ValueError.

    Args:
      corner_cutting: the value to check (a Python or NumPy bool).

    Returns:
      bool, ``corner_cutting`` as a Python bool.
    """
    if not isinstance(corner_cutting, bool | np.bool_):
        raise ValueError(f"corner_cutting: expected True or False, got {corner_cutting!r}")
    return bool(corner_cutting)


class Cost(NamedTuple):
    """Exact path costs ``ones + roots * sqrt(2)`` (any matching shapes).

    Attributes:
      ones: int32[...], the moves that cost 1 (every move under unit costs).
      roots: int32[...], the moves that cost sqrt 2 (diagonals under octile costs; 0 under unit).
    """

    ones: jax.Array
    roots: jax.Array

    def value(self) -> jax.Array:
        """The cost as a float, for display and ratios, not for comparisons.

        Returns:
          float32[...], ``ones + roots * sqrt 2``; inf where unreachable.
        """
        reach = self.ones < UNREACHABLE
        return jnp.where(reach, self.ones + self.roots * jnp.float32(SQRT2), jnp.inf)


def move_costs(move_cost: str) -> np.ndarray:
    """Each move's exact cost as (ones, roots), in the move order of :mod:`vin_jax.core.moves`.

    Args:
      move_cost: ``"unit"`` or ``"octile"``.

    Returns:
      int32[8, 2] (NumPy), row a the (ones, roots) of move a.
    """
    check_move_cost(move_cost)
    if move_cost == "unit":
        return np.tile(np.array([[1, 0]], np.int32), (8, 1))
    return np.where(_DIAGONAL[:, None], [[0, 1]], [[1, 0]]).astype(np.int32)


# --- exact comparison ------------------------------------------------------------------------------


def _square64(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(hi, lo) uint32 words of ``x * x`` for uint32 ``x < 2**31``."""
    mask = jnp.uint32(0xFFFF)
    h, lo16 = x >> 16, x & mask
    hh, hl, ll = h * h, h * lo16, lo16 * lo16  # each < 2**32: h < 2**15, lo16 < 2**16
    # x^2 = hh * 2^32 + 2 hl * 2^16 + ll; 2 hl * 2^16 = hl * 2^17 = (hl >> 15) * 2^32 + (hl << 17).
    mid_lo = hl << 17
    lo = mid_lo + ll
    carry = (lo < ll).astype(jnp.uint32)
    return hh + (hl >> 15) + carry, lo


def _less64(a: tuple[jax.Array, jax.Array], b: tuple[jax.Array, jax.Array]) -> jax.Array:
    return (a[0] < b[0]) | ((a[0] == b[0]) & (a[1] < b[1]))


def _double64(a: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
    return (a[0] << 1) | (a[1] >> 31), a[1] << 1


def _sign(x: jax.Array, y: jax.Array) -> jax.Array:
    """int32 sign of ``x + y sqrt 2`` for int32 ``x``, ``y`` (|x|, |y| < 2**31), exactly."""
    ax, ay = jnp.abs(x).astype(jnp.uint32), jnp.abs(y).astype(jnp.uint32)
    x2, y2 = _square64(ax), _double64(_square64(ay))  # x^2, 2 y^2 (never equal unless both 0)
    x_wins = _less64(y2, x2)  # |x| > |y| sqrt 2
    mixed = jnp.where(x_wins, jnp.sign(x), jnp.sign(y))
    same = jnp.where(x != 0, jnp.sign(x), jnp.sign(y))
    return jnp.where(jnp.sign(x) * jnp.sign(y) < 0, mixed, same).astype(jnp.int32)


def cost_less(a: Cost, b: Cost) -> jax.Array:
    """Whether cost ``a`` < cost ``b``, exactly.

    Args:
      a: :class:`Cost` of int32[...] counts, reachable (counts < ``UNREACHABLE``).
      b: :class:`Cost` of the same (or a broadcastable) shape, reachable.

    Returns:
      bool[...].
    """
    return _sign(a.ones - b.ones, a.roots - b.roots) < 0


# --- the distance map ------------------------------------------------------------------------------


# A convergent of sqrt 2: ordering costs by the integer ``ones * Q + roots * P`` is exactly the
# order of ``ones + roots * sqrt 2`` for every pair of paths of up to about 10,000 moves
# (|P / Q - sqrt 2| = 1 / (Q (P + Q sqrt 2)) < 1 / ((1 + sqrt 2) N^2) for N < 15,000), and
# int32 holds it for paths of up to 109,000 moves.
_P, _Q = 19601, 13860


def _relax_loop(legal, init, weights, less):
    """Bellman-Ford from ``init`` = (reach, key, ones, roots) to its fixed point: every cell takes
    its cheapest legal neighbour's (key + the move's weight, ones, roots) by ``less`` on keys."""

    def relax(state):
        reach, key, ones, roots = state
        best = list(state)
        for a, (dr, dc) in enumerate(MOVES.tolist()):
            ok = legal[..., a] & shift(reach, dr, dc, False)
            w_key, w_ones, w_roots = weights[a]
            cand = jax.tree.map(lambda x, w: x + w, shift_tree(key, dr, dc), w_key)
            better = ok & (~best[0] | less(cand, best[1]))
            best[0] = best[0] | ok
            best[1] = jax.tree.map(functools.partial(jnp.where, better), cand, best[1])
            best[2] = jnp.where(better, shift(ones, dr, dc, 0) + w_ones, best[2])
            best[3] = jnp.where(better, shift(roots, dr, dc, 0) + w_roots, best[3])
        changed = jnp.any((best[2] != ones) | (best[3] != roots) | (best[0] != reach))
        return tuple(best), changed

    state, _ = jax.lax.while_loop(lambda c: c[1], lambda c: relax(c[0]), (init, jnp.array(True)))
    return state


def shift_tree(tree, dr: int, dc: int):
    """:func:`vin_jax.core.moves.shift` of every leaf (filled with 0).

    Args:
      tree: a pytree of [..., H, W] arrays.
      dr: static int, the row offset.
      dc: static int, the column offset.

    Returns:
      The pytree of shifted leaves, same shapes.
    """
    return jax.tree.map(lambda x: shift(x, dr, dc, 0), tree)


def _bellman_ford(
    obstacles: jax.Array, targets: jax.Array, corner_cutting: bool, move_cost: str
) -> Cost:
    """The exact cost map in two passes. First Bellman-Ford on the integer key ``ones * Q + roots
    * P`` (plain int32 comparisons; exact for paths of up to about 10,000 moves), carrying the
    counts; then Bellman-Ford with the exact comparison (:func:`cost_less`) from that result:
    every value of the first pass is the cost of a real walk to the goal, an upper bound, so the
    second pass converges to the true costs whatever the first did, in one sweep where the first
    was already exact."""
    legal = legal_moves(obstacles, corner_cutting)  # [H, W, 8]
    costs = move_costs(move_cost)
    start = targets & ~obstacles
    zero = jnp.zeros(obstacles.shape, jnp.int32)
    keyed = [(int(o * _Q + r * _P), int(o), int(r)) for o, r in costs.tolist()]
    reach, _, ones, roots = _relax_loop(legal, (start, zero, zero, zero), keyed, jnp.less)
    exact = [((int(o), int(r)), int(o), int(r)) for o, r in costs.tolist()]

    def less(a, b):
        return cost_less(Cost(*a), Cost(*b))

    reach, _, ones, roots = _relax_loop(legal, (reach, (ones, roots), ones, roots), exact, less)
    return Cost(jnp.where(reach, ones, UNREACHABLE), jnp.where(reach, roots, UNREACHABLE))


def multi_source_cost(
    obstacles: jax.Array,
    targets: jax.Array,
    corner_cutting: bool = True,
    move_cost: str = "unit",
) -> Cost:
    """Exact shortest-path cost from every cell to the nearest target cell.

    Args:
      obstacles: bool[H, W].
      targets: bool[H, W]; target cells on obstacles are ignored.
      corner_cutting: static; see :mod:`vin_jax.core.moves`.
      move_cost: static, ``"unit"`` (every move 1: the BFS) or ``"octile"`` (a diagonal sqrt 2).

    Returns:
      A :class:`Cost` of int32[H, W] counts, ``UNREACHABLE`` in both on obstacles and on cells
      cut off from every target.
    """
    check_obstacles(obstacles, min_size=1)
    check_move_cost(move_cost)
    corner_cutting = check_corner_cutting(corner_cutting)
    targets = jnp.asarray(targets)
    if targets.shape != obstacles.shape or targets.dtype != jnp.bool_:
        raise ValueError(
            f"targets: expected bool{tuple(obstacles.shape)}, got {targets.dtype}{targets.shape}"
        )
    if move_cost == "unit":
        d = bfs.multi_source_distance(obstacles, targets, corner_cutting)
        return Cost(d, jnp.where(d < UNREACHABLE, 0, UNREACHABLE).astype(jnp.int32))
    if obstacles.ndim != 2:
        raise ValueError(f"obstacles: expected bool[H, W], got shape {obstacles.shape} (vmap it)")
    return _bellman_ford(obstacles, targets, corner_cutting, move_cost)


def cost_map(
    obstacles: jax.Array, goal: jax.Array, corner_cutting: bool = True, move_cost: str = "unit"
) -> Cost:
    """Exact shortest-path cost from every cell to ``goal`` (int32[2], (row, col)).

    Args:
      obstacles: bool[H, W].
      goal: int32[2]; a concrete goal off the grid or on an obstacle is a ValueError (a traced
        one gives ``UNREACHABLE`` everywhere, as :func:`vin_jax.domains.bfs.distance_map`).
      corner_cutting: static; see :mod:`vin_jax.core.moves`.
      move_cost: static, ``"unit"`` or ``"octile"``.

    Returns:
      A :class:`Cost` of int32[H, W] counts (:func:`multi_source_cost`).
    """
    check_obstacles(obstacles, min_size=1)
    goal = bfs.check_cell(obstacles, goal, "goal")
    h, w = obstacles.shape[-2:]
    targets = (jnp.arange(h)[:, None] == goal[0]) & (jnp.arange(w)[None, :] == goal[1])
    return multi_source_cost(obstacles, targets, corner_cutting, move_cost)


def optimal_actions(
    obstacles: jax.Array, cost: Cost, corner_cutting: bool = True, move_cost: str = "unit"
) -> jax.Array:
    """bool[H, W, 8]: move a is optimal at p iff it is legal and its cost plus the cost-to-go
    of the cell it reaches equals p's cost-to-go, exactly.

    Args:
      obstacles: bool[H, W].
      cost: the :class:`Cost` map (int32[H, W] counts) of :func:`cost_map`.
      corner_cutting: static; the rule ``cost`` was computed under.
      move_cost: static; the costs ``cost`` was computed with.

    Returns:
      bool[H, W, 8], all False at the goal, on obstacles and on unreachable cells.
    """
    check_obstacles(obstacles, min_size=1)
    if cost.ones.shape != obstacles.shape or cost.roots.shape != obstacles.shape:
        raise ValueError(f"cost: expected shape {obstacles.shape}, got {cost.ones.shape}")
    legal = legal_moves(obstacles, check_corner_cutting(corner_cutting))
    costs = move_costs(move_cost)
    here = cost.ones < UNREACHABLE
    at_goal = (cost.ones == 0) & (cost.roots == 0)
    out = []
    for a, (dr, dc) in enumerate(MOVES.tolist()):
        n_ones = shift(cost.ones, dr, dc, UNREACHABLE)
        n_roots = shift(cost.roots, dr, dc, UNREACHABLE)
        there = n_ones < UNREACHABLE
        tight = (n_ones + int(costs[a, 0]) == cost.ones) & (
            n_roots + int(costs[a, 1]) == cost.roots
        )
        out.append(legal[..., a] & here & there & ~at_goal & tight)
    return jnp.stack(out, axis=-1)


@functools.partial(jax.jit, static_argnames=("corner_cutting", "move_cost"))
def _moves_and_optimal(obstacles, goal, corner_cutting: bool, move_cost: str):
    def one(o, g):
        cost = cost_map(o, g, corner_cutting, move_cost)
        moves = jnp.where(cost.ones < UNREACHABLE, cost.ones + cost.roots, UNREACHABLE)
        return moves, optimal_actions(o, cost, corner_cutting, move_cost)

    return jax.vmap(one)(obstacles, goal)


def goal_maps(
    obstacles, goal, corner_cutting: bool = True, move_cost: str = "unit", chunk: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`vin_jax.domains.bfs.goal_maps` under either move cost, on the host.

    Under ``"octile"`` every optimal path from a cell has the same moves (``ones + roots``: two
    costs are equal only when their counts are). Jitted chunks of ``chunk`` maps, the last padded.

    Args:
      obstacles: bool[N, H, W].
      goal: int[N, 2], (row, col) of each map's goal.
      corner_cutting: static; see :mod:`vin_jax.core.moves`.
      move_cost: static, ``"unit"`` or ``"octile"``.
      chunk: the maps per jitted call (``"octile"`` only; ``"unit"`` uses the BFS's default).

    Returns:
      A tuple ``(moves, optimal)`` of NumPy arrays: int32[N, H, W] the moves of an optimal path
      from each cell (``UNREACHABLE`` where none) and bool[N, H, W, 8] the optimal moves.
    """
    check_move_cost(move_cost)
    if move_cost == "unit":
        return bfs.goal_maps(obstacles, goal, corner_cutting)
    obstacles, goal = np.asarray(obstacles), np.asarray(goal)
    if obstacles.ndim != 3 or obstacles.dtype != bool or goal.shape != (len(obstacles), 2):
        raise ValueError(
            f"obstacles, goal: expected bool[N, H, W] and int[N, 2], got "
            f"{obstacles.dtype}{list(obstacles.shape)} and {list(goal.shape)}"
        )
    bfs.check_cell(obstacles, goal, "goal")
    dists, opts = [], []
    for i in range(0, len(obstacles), chunk):
        o, g = obstacles[i : i + chunk], goal[i : i + chunk].astype(np.int32)
        n = len(o)
        if n < chunk and len(obstacles) > chunk:  # one compiled shape
            o = np.concatenate([o, np.repeat(o[:1], chunk - n, 0)])
            g = np.concatenate([g, np.repeat(g[:1], chunk - n, 0)])
        d, opt = jax.device_get(_moves_and_optimal(o, g, bool(corner_cutting), move_cost))
        dists.append(d[:n])
        opts.append(opt[:n])
    return np.concatenate(dists), np.concatenate(opts)


def path_cost(path: jax.Array, steps: jax.Array, move_cost: str = "unit") -> Cost:
    """The exact cost of the first ``steps`` moves of ``path``.

    Args:
      path: int32[..., T + 1, 2], the cells visited (row 0: the start), as
        :class:`vin_jax.PlanResult.path`.
      steps: int32[...], the moves to count (``PlanResult.steps``); at most T.
      move_cost: static, ``"unit"`` or ``"octile"``.

    Returns:
      A :class:`Cost` of int32[...] counts. A staying step (the same cell twice) costs 0; a
      diagonal step (both coordinates change) costs sqrt 2 under octile costs.
    """
    check_move_cost(move_cost)
    path = jnp.asarray(path)
    if path.ndim < 2 or path.shape[-1] != 2:
        raise ValueError(f"path: expected int[..., T + 1, 2], got shape {path.shape}")
    delta = jnp.abs(jnp.diff(path, axis=-2))  # [..., T, 2]
    moved = (delta[..., 0] > 0) | (delta[..., 1] > 0)
    diagonal = (delta[..., 0] > 0) & (delta[..., 1] > 0)
    counted = jnp.arange(delta.shape[-2]) < jnp.asarray(steps)[..., None]
    if move_cost == "unit":
        return Cost((moved & counted).sum(-1).astype(jnp.int32), jnp.zeros_like(steps, jnp.int32))
    ones = (moved & ~diagonal & counted).sum(-1).astype(jnp.int32)
    return Cost(ones, (diagonal & counted).sum(-1).astype(jnp.int32))


def cost_value(ones, roots) -> np.ndarray:
    """The cost ``ones + roots * sqrt 2`` as float64, on the host.

    Args:
      ones: int[...], the moves that cost 1.
      roots: int[...], the moves that cost sqrt 2.

    Returns:
      float64[...] (NumPy); inf where ``ones >= UNREACHABLE``.
    """
    ones, roots = np.asarray(ones, np.int64), np.asarray(roots, np.int64)
    return np.where(ones < UNREACHABLE, ones + roots * SQRT2, np.inf)


def numpy_dijkstra(
    obstacles: np.ndarray, goal, corner_cutting: bool = True, move_cost: str = "unit"
) -> np.ndarray:
    """A plain-Python heapq Dijkstra from ``goal``, the reference the jitted expert is tested on.

    Args:
      obstacles: bool[H, W] (or anything ``np.asarray(..., bool)`` takes).
      goal: (row, col) of the goal.
      corner_cutting: see :mod:`vin_jax.core.moves`.
      move_cost: ``"unit"`` or ``"octile"``.

    Returns:
      float64[H, W], the cost from each cell to the goal; inf where unreachable (everywhere if the
      goal is an obstacle).
    """
    import heapq

    obstacles = np.asarray(obstacles, bool)
    h, w = obstacles.shape
    dist = np.full((h, w), np.inf)
    g = (int(goal[0]), int(goal[1]))
    if obstacles[g]:
        return dist
    dist[g] = 0.0
    heap = [(0.0, g)]

    def free(r, c):
        return 0 <= r < h and 0 <= c < w and not obstacles[r, c]

    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr, dc in MOVES.tolist():
            nr, nc = r + dr, c + dc
            if not free(nr, nc):
                continue
            if not corner_cutting and dr and dc and not (free(r + dr, c) and free(r, c + dc)):
                continue
            step = SQRT2 if (move_cost == "octile" and dr and dc) else 1.0
            if d + step < dist[nr, nc] - 1e-9:
                dist[nr, nc] = d + step
                heapq.heappush(heap, (d + step, (nr, nc)))
    return dist


__all__ = [
    "MOVE_COSTS",
    "SQRT2",
    "UNREACHABLE",
    "Cost",
    "check_corner_cutting",
    "check_move_cost",
    "cost_less",
    "cost_map",
    "cost_value",
    "move_costs",
    "multi_source_cost",
    "numpy_dijkstra",
    "optimal_actions",
    "path_cost",
]
