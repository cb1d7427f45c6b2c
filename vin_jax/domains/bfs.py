"""The BFS shortest-path expert: distance maps, optimal actions, labels and paths (all jittable).

Distances count primitive moves (unit cost, 8 moves, see :mod:`vin_jax.core.moves`); octile
costs (a diagonal sqrt 2, the grid benchmarks') are :mod:`vin_jax.domains.shortest_path`'s.
Moves are symmetric (a move is legal iff its opposite is legal from the cell it reaches), so the
distance *from* a cell to the goal equals the distance from the goal to it, and one BFS from the
goal labels every cell.

Unreachable cells and obstacles get ``UNREACHABLE`` (2**30: large enough that ``d + 1`` cannot
overflow int32 and every real distance is smaller).

Label tie-break: where several moves are optimal, :func:`expert_labels` takes the one with the
lowest index in the move order N, S, E, W, NE, NW, SE, SW (cardinal moves before diagonals).

The distance maps are computed by a bit-parallel BFS (rows packed into uint32 words, one sweep per
BFS level, distances kept bit-sliced): exact, and tested equal to the plain-Python
:func:`numpy_bfs` on random maps.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import (
    MOVES,
    NUM_MOVES,
    as_bool_map,
    check_obstacles,
    legal_moves,
    shift,
)

UNREACHABLE: int = 2**30


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def check_cell(obstacles: jax.Array, cell, name: str = "cell") -> jax.Array:
    """``cell`` as int32[..., 2], checked on the grid and off the obstacles when it is concrete.

    Traced cells are only checked for shape and dtype. Batched cells (int[B, 2] with obstacles
    bool[B, H, W] or [H, W]) are checked row by row; the error names the first bad row.

    Args:
      obstacles: bool[H, W] or bool[B, H, W], the map(s) the cell must be free on.
      cell: int[..., 2], (row, col) of each cell.
      name: the argument's name in the error message.

    Returns:
      int32[..., 2], ``cell`` cast to int32.

    Raises:
      ValueError: a shape other than [..., 2], a non-integer dtype, or (concrete) a cell off the
        grid or on an obstacle.
    """
    cell = jnp.asarray(cell)
    if cell.shape[-1:] != (2,):
        raise ValueError(f"{name}: expected (row, col) with shape [..., 2], got {cell.shape}")
    if not jnp.issubdtype(cell.dtype, jnp.integer):
        raise ValueError(f"{name}: expected an integer dtype, got {cell.dtype}")
    if _is_concrete(cell):
        h, w = obstacles.shape[-2:]
        cells = np.asarray(cell).reshape(-1, 2)
        off = ~((cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w))
        where = (lambda i: "") if cell.ndim == 1 else (lambda i: f" (row {i})")
        if off.any():
            i = int(np.argmax(off))
            raise ValueError(
                f"{name}: {tuple(cells[i].tolist())}{where(i)} is off the {h}x{w} grid"
            )
        if _is_concrete(obstacles):
            obs = np.asarray(obstacles)
            if obs.ndim == 2 or (obs.ndim == 3 and cell.ndim == 2 and obs.shape[0] == len(cells)):
                maps = obs[None] if obs.ndim == 2 else obs
                hit = maps[np.arange(len(cells)) % len(maps), cells[:, 0], cells[:, 1]]
                if hit.any():
                    i = int(np.argmax(hit))
                    raise ValueError(
                        f"{name}: {tuple(cells[i].tolist())}{where(i)} is on an obstacle"
                    )
    return cell.astype(jnp.int32)


def is_free_cell(obstacles: jax.Array, cell: jax.Array) -> jax.Array:
    """Whether ``cell`` is on the grid and off the obstacles; jittable.

    The condition :func:`check_cell` raises on for concrete cells.

    Args:
      obstacles: bool[..., H, W], batch dims matching ``cell``'s.
      cell: int[..., 2], (row, col) of each cell.

    Returns:
      bool[...], True where the cell is on the grid and free.
    """
    check_obstacles(obstacles, min_size=1)
    cell = jnp.asarray(cell)
    h, w = obstacles.shape[-2:]
    r, c = cell[..., 0], cell[..., 1]
    on_grid = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    rr, cc = jnp.clip(r, 0, h - 1), jnp.clip(c, 0, w - 1)
    free = ~jnp.take_along_axis(
        obstacles.reshape(*obstacles.shape[:-2], h * w), (rr * w + cc)[..., None], axis=-1
    )[..., 0]
    return on_grid & free


# Bit-parallel BFS. A set of cells is packed as uint32[..., H, K], bit j of word k of row r being
# column 32 k + j (K = ceil(W / 32)); padding bits are 0. One sweep grows the reached set by one
# move with ~20 word operations per row instead of ~30 int32 operations per cell, and distances
# are kept bit-sliced (plane i holds bit i of every reached cell's distance), unpacked once.
_BITS = 32


def _pack(mask: jax.Array) -> jax.Array:
    """bool[..., H, W] -> uint32[..., H, K]."""
    w = mask.shape[-1]
    k = -(-w // _BITS)
    m = jnp.pad(mask, [(0, 0)] * (mask.ndim - 1) + [(0, k * _BITS - w)])
    m = m.reshape(*mask.shape[:-1], k, _BITS).astype(jnp.uint32)
    return (m << jnp.arange(_BITS, dtype=jnp.uint32)).sum(-1, dtype=jnp.uint32)


def _unpack_bits(x: jax.Array, w: int) -> jax.Array:
    """uint32[..., H, K] -> uint32[..., H, W] of 0/1."""
    b = (x[..., None] >> jnp.arange(_BITS, dtype=jnp.uint32)) & jnp.uint32(1)
    return b.reshape(*x.shape[:-1], -1)[..., :w]


def _zeros_like_slice(x: jax.Array, axis: int) -> jax.Array:
    shape = list(x.shape)
    shape[axis] = 1
    return jnp.zeros(shape, x.dtype)


def _east(x: jax.Array) -> jax.Array:
    """out(r, c) = x(r, c - 1)."""
    carry = jnp.concatenate([_zeros_like_slice(x, -1), x[..., :-1] >> 31], axis=-1)
    return (x << 1) | carry


def _west(x: jax.Array) -> jax.Array:
    """out(r, c) = x(r, c + 1)."""
    carry = jnp.concatenate([x[..., 1:] << 31, _zeros_like_slice(x, -1)], axis=-1)
    return (x >> 1) | carry


def _south(x: jax.Array) -> jax.Array:
    """out(r, c) = x(r - 1, c)."""
    return jnp.concatenate([_zeros_like_slice(x, -2), x[..., :-1, :]], axis=-2)


def _north(x: jax.Array) -> jax.Array:
    """out(r, c) = x(r + 1, c)."""
    return jnp.concatenate([x[..., 1:, :], _zeros_like_slice(x, -2)], axis=-2)


def _neighbours(cells: jax.Array, free: jax.Array, corner_cutting: bool) -> jax.Array:
    """Packed: the free cells one legal move away from some cell of ``cells`` (a subset of
    ``free``)."""
    if corner_cutting:
        # Every move between free cells is legal.
        vertical = _south(cells) | _north(cells)
        return (vertical | _east(cells | vertical) | _west(cells | vertical)) & free
    down, up = _south(cells) & free, _north(cells) & free
    right, left = _east(cells) & free, _west(cells) & free
    # A diagonal move to q = p + (dr, dc) also needs p + (dr, 0) and p + (0, dc) free: q must be
    # reachable both through its vertical and through its horizontal neighbour of p.
    out = down | up | right | left
    out |= _east(down) & _south(right)  # SE
    out |= _west(down) & _south(left)  # SW
    out |= _east(up) & _north(right)  # NE
    out |= _west(up) & _north(left)  # NW
    return out & free


def _expand(reached: jax.Array, free: jax.Array, corner_cutting: bool) -> jax.Array:
    """The packed set ``reached`` (a subset of ``free``) plus every cell one legal move away."""
    if corner_cutting:
        # A 3 x 3 dilation, done separably (fewer operations than _neighbours).
        row = reached | _east(reached) | _west(reached)
        return (row | _north(row) | _south(row)) & free
    return reached | _neighbours(reached, free, corner_cutting)


def movable(obstacles: jax.Array, corner_cutting: bool = True) -> jax.Array:
    """The free cells with at least one legal move (``legal_moves(...).any(-1)``, cheaper).

    Args:
      obstacles: bool[..., H, W].
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      bool[..., H, W], True at free cells from which some move is legal.
    """
    check_obstacles(obstacles, min_size=1)
    free = _pack(~obstacles)
    bits = _unpack_bits(_neighbours(free, free, corner_cutting), obstacles.shape[-1])
    return bits > 0


def _bfs_packed(
    free: jax.Array, targets: jax.Array, w: int, corner_cutting: bool, num_iters: int | None
) -> jax.Array:
    """Distances (int32[..., H, W]) from packed free cells and packed targets (a subset)."""
    h = free.shape[-2]
    num_planes = max(1, (h * w).bit_length())  # distances are < H * W
    plane_bit = jnp.arange(num_planes, dtype=jnp.uint32).reshape(-1, *([1] * free.ndim))

    def sweep(t, reached, planes):
        new = _expand(reached, free, corner_cutting)
        frontier = new & ~reached
        # Plane i gets the frontier where bit i of t is set.
        on = jnp.uint32(0) - ((t.astype(jnp.uint32) >> plane_bit) & jnp.uint32(1))
        return new, planes | (frontier[None] & on), jnp.any(frontier)

    planes = jnp.zeros((num_planes, *free.shape), jnp.uint32)
    if num_iters is not None:

        def body(i, carry):
            reached, planes = carry
            return sweep(i + 1, reached, planes)[:2]

        reached, planes = jax.lax.fori_loop(0, num_iters, body, (targets, planes))
    else:

        def cond(carry):
            return carry[3]

        def body(carry):
            t, reached, planes, _ = carry
            return (t + 1, *sweep(t + 1, reached, planes))

        init = (jnp.int32(0), targets, planes, jnp.array(True))
        _, reached, planes, _ = jax.lax.while_loop(cond, body, init)
    dist = (_unpack_bits(planes, w) << plane_bit).sum(0, dtype=jnp.uint32).astype(jnp.int32)
    return jnp.where(_unpack_bits(reached, w) > 0, dist, UNREACHABLE)


def multi_source_distance(
    obstacles: jax.Array,
    targets: jax.Array,
    corner_cutting: bool = True,
    num_iters: int | None = None,
) -> jax.Array:
    """Distance from every cell to the nearest target cell: int32[H, W].

    Args:
      obstacles: bool[H, W].
      targets: bool[H, W]; target cells on obstacles are ignored.
      corner_cutting: static; see :mod:`vin_jax.core.moves`.
      num_iters: static. ``None``: a ``lax.while_loop`` that stops when nothing changes (exact).
        An int: exactly that many sweeps (exact for distances <= num_iters; larger ones stay
        ``UNREACHABLE``). Cheap under ``vmap``, where a while loop runs until its slowest element.

    Returns:
      int32[H, W], the number of moves to the nearest target; ``UNREACHABLE`` on obstacles and
      cells cut off from every target.
    """
    check_obstacles(obstacles, min_size=1)
    targets = jnp.asarray(targets)
    if targets.shape != obstacles.shape or targets.dtype != jnp.bool_:
        raise ValueError(
            f"targets: expected bool{tuple(obstacles.shape)}, got {targets.dtype}{targets.shape}"
        )
    if num_iters is not None and (not isinstance(num_iters, int) or num_iters < 0):
        raise ValueError(f"num_iters: expected None or an int >= 0, got {num_iters!r}")
    free = _pack(~obstacles)
    return _bfs_packed(free, _pack(targets) & free, obstacles.shape[-1], corner_cutting, num_iters)


def distance_map(
    obstacles: jax.Array,
    goal: jax.Array,
    corner_cutting: bool = True,
    num_iters: int | None = None,
) -> jax.Array:
    """BFS distance from every cell to ``goal``: int32[H, W].

    The goal's contract. A concrete goal off the grid or on an obstacle is a ValueError. A
    traced goal (under ``jit``/``vmap``) has no value to check and a jitted function cannot
    raise, so such a goal gives the documented sentinel, ``UNREACHABLE`` at every cell (a valid
    goal's own cell is 0): test it with :func:`is_free_cell` (the same condition, jittable) or
    ``dist.min() == UNREACHABLE``. Every host-side entry point that jits this function checks
    its goals first with :func:`check_cell`: :func:`goal_maps` (and so the datasets, the
    evaluation and :func:`vin_jax.plan`). ``jax.experimental.checkify`` is not used: its checks
    only raise under a ``checkify.checkify`` transform that every caller would have to add.

    Args:
      obstacles: bool[H, W], or 0/1 numbers (:func:`vin_jax.core.moves.as_bool_map`).
      goal: int[2], (row, col) of the goal.
      corner_cutting: static; see :mod:`vin_jax.core.moves`.
      num_iters: static; see :func:`multi_source_distance`.

    Returns:
      int32[H, W], the moves from each cell to the goal; ``UNREACHABLE`` on obstacles and cells
      cut off from the goal.
    """
    obstacles = as_bool_map(obstacles)  # bool, or 0/1 numbers (checked where concrete)
    check_obstacles(obstacles, min_size=1)
    goal = check_cell(obstacles, goal, "goal")
    h, w = obstacles.shape[-2:]
    targets = (jnp.arange(h)[:, None] == goal[0]) & (jnp.arange(w)[None, :] == goal[1])
    return multi_source_distance(obstacles, targets, corner_cutting, num_iters)


def optimal_actions(
    obstacles: jax.Array, dist: jax.Array, corner_cutting: bool = True
) -> jax.Array:
    """The optimal moves: move a is optimal at p iff it is legal and ends one step closer.

    Args:
      obstacles: bool[H, W].
      dist: int32[H, W], a distance map (:func:`distance_map`).
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      bool[H, W, 8], in the move order of :mod:`vin_jax.core.moves`; all False at targets,
      obstacles and unreachable cells.
    """
    check_obstacles(obstacles, min_size=1)
    if dist.shape != obstacles.shape:
        raise ValueError(f"dist: expected shape {obstacles.shape}, got {dist.shape}")
    legal = legal_moves(obstacles, corner_cutting)
    out = []
    for a, (dr, dc) in enumerate(MOVES.tolist()):
        nxt = shift(dist, dr, dc, UNREACHABLE)
        out.append(legal[..., a] & (dist < UNREACHABLE) & (dist > 0) & (nxt == dist - 1))
    return jnp.stack(out, axis=-1)


@functools.partial(jax.jit, static_argnames="corner_cutting")
def _goal_maps_chunk(obstacles, goal, corner_cutting):
    def one(o, g):
        dist = distance_map(o, g, corner_cutting)
        return dist, optimal_actions(o, dist, corner_cutting)

    return jax.vmap(one)(obstacles, goal)


def goal_maps(
    obstacles, goal, corner_cutting: bool = True, chunk: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """BFS from each of N goals, on the host, as numpy arrays.

    Runs in jitted chunks of ``chunk`` maps (the last one padded with a copy of the first map),
    so it compiles once per grid size however many maps there are.

    Args:
      obstacles: bool[N, H, W], N >= 1.
      goal: int[N, 2], (row, col) of each map's goal.
      corner_cutting: static; see :mod:`vin_jax.core.moves`.
      chunk: the number of maps per jitted call.

    Returns:
      A tuple ``(dist, optimal)``: int32[N, H, W] distances (:func:`distance_map`) and
      bool[N, H, W, 8] optimal moves (:func:`optimal_actions`).

    Raises:
      ValueError: bad shapes or dtypes, no maps, or a goal off the grid or on its map's obstacle
        (naming its row).
    """
    obstacles, goal = np.asarray(obstacles), np.asarray(goal)
    if obstacles.ndim != 3 or obstacles.dtype != bool:
        raise ValueError(
            f"obstacles: expected bool[N, H, W], got {obstacles.dtype}{list(obstacles.shape)}"
        )
    n = len(obstacles)
    if goal.shape != (n, 2) or not np.issubdtype(goal.dtype, np.integer):
        raise ValueError(
            f"goal: expected int[{n}, 2] (row, col), got {goal.dtype}{list(goal.shape)}"
        )
    if n == 0:
        raise ValueError("obstacles: expected at least one map, got 0")
    # The jitted BFS cannot refuse a bad goal (it would give UNREACHABLE everywhere): check here.
    check_cell(obstacles, goal, "goal")
    dists, opts = [], []
    for i in range(0, n, chunk):
        o, g = obstacles[i : i + chunk], goal[i : i + chunk].astype(np.int32)
        pad = chunk - len(g)
        d, a = jax.device_get(
            _goal_maps_chunk(
                np.concatenate([o, np.repeat(o[:1], pad, 0)]),
                np.concatenate([g, np.repeat(g[:1], pad, 0)]),
                corner_cutting,
            )
        )
        dists.append(d[: chunk - pad])
        opts.append(a[: chunk - pad])
    return np.concatenate(dists), np.concatenate(opts)


def expert_labels(optimal: jax.Array) -> jax.Array:
    """The expert's label: the lowest-index optimal move, or -1 where no move is optimal.

    Args:
      optimal: bool[..., 8], the optimal moves (:func:`optimal_actions`).

    Returns:
      int32[...], a move index in [0, 8) or -1.
    """
    if optimal.shape[-1:] != (NUM_MOVES,) or optimal.dtype != jnp.bool_:
        raise ValueError(f"optimal: expected bool[..., 8], got {optimal.dtype}{optimal.shape}")
    return jnp.where(optimal.any(-1), jnp.argmax(optimal, axis=-1), -1).astype(jnp.int32)


class Path(NamedTuple):
    """A padded shortest path.

    Attributes:
      positions: int32[max_len + 1, 2], the cells visited; after the goal, the goal repeated.
      actions: int32[max_len], the move taken from ``positions[t]``; -1 after the goal.
      length: int32[], the number of moves (the BFS distance), or -1 if the start is unreachable
        or the path is longer than ``max_len``.
    """

    positions: jax.Array
    actions: jax.Array
    length: jax.Array


def shortest_path(labels: jax.Array, dist: jax.Array, start: jax.Array, max_len: int) -> Path:
    """Follow the expert's labels from ``start`` for at most ``max_len`` moves.

    Args:
      labels: int32[H, W], the expert's labels (:func:`expert_labels`).
      dist: int32[H, W], the distance map the labels come from.
      start: int[2], (row, col) of the start.
      max_len: static int >= 1, the most moves followed.

    Returns:
      A :class:`Path`: ``positions`` int32[max_len + 1, 2], ``actions`` int32[max_len] and
      ``length`` int32[] (-1 if the start is unreachable or farther than ``max_len``).
    """
    if labels.shape != dist.shape or labels.ndim != 2:
        raise ValueError(
            f"labels, dist: expected equal [H, W] shapes, got {labels.shape}, {dist.shape}"
        )
    if not isinstance(max_len, int) or max_len < 1:
        raise ValueError(f"max_len: expected an int >= 1, got {max_len!r}")
    start = jnp.asarray(start).astype(jnp.int32)
    if start.shape != (2,):
        raise ValueError(f"start: expected shape (2,), got {start.shape}")
    moves = jnp.asarray(MOVES)

    def body(pos, _):
        a = labels[pos[0], pos[1]]
        nxt = jnp.where(a >= 0, pos + moves[jnp.maximum(a, 0)], pos)
        return nxt, (pos, a)

    last, (positions, actions) = jax.lax.scan(body, start, None, length=max_len)
    positions = jnp.concatenate([positions, last[None]], axis=0)
    d = dist[start[0], start[1]]
    length = jnp.where((d < UNREACHABLE) & (d <= max_len), d, -1).astype(jnp.int32)
    return Path(positions, actions, length)


def numpy_bfs(obstacles: np.ndarray, goal, corner_cutting: bool = True) -> np.ndarray:
    """A plain-Python deque BFS from ``goal``: the reference the jitted BFS is tested against.

    Args:
      obstacles: bool[H, W] (or anything ``np.asarray(..., bool)`` takes).
      goal: (row, col) of the goal.
      corner_cutting: see :mod:`vin_jax.core.moves`.

    Returns:
      int32[H, W], as :func:`distance_map`; ``UNREACHABLE`` everywhere if the goal is an obstacle.
    """
    from collections import deque

    obstacles = np.asarray(obstacles, bool)
    h, w = obstacles.shape
    dist = np.full((h, w), UNREACHABLE, np.int64)
    g = (int(goal[0]), int(goal[1]))
    if obstacles[g]:
        return dist.astype(np.int32)
    dist[g] = 0
    queue = deque([g])

    def free(r, c):
        return 0 <= r < h and 0 <= c < w and not obstacles[r, c]

    while queue:
        r, c = queue.popleft()
        for dr, dc in MOVES.tolist():
            nr, nc = r + dr, c + dc
            if not free(nr, nc) or dist[nr, nc] != UNREACHABLE:
                continue
            if not corner_cutting and dr and dc and not (free(r + dr, c) and free(r, c + dc)):
                continue
            dist[nr, nc] = dist[r, c] + 1
            queue.append((nr, nc))
    return dist.astype(np.int32)
