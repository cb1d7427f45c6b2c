"""Perfect mazes: :class:`MazeConfig` and :func:`generate_maze`. Width-1 corridors on the
lattice of cells at even region coordinates (odd grid coordinates with a wall ring), carved by a
randomized depth-first search (the recursive backtracker) or randomized Prim, both a fixed-size
``lax.fori_loop`` over the static cell count; every free cell reaches every other by exactly one
4-connected path (a tree).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains.families import common
from vin_jax.domains.prng import check_key, random_words

MAZE_ALGORITHMS: tuple[str, ...] = ("dfs", "prim")


@dataclasses.dataclass(frozen=True)
class MazeConfig:
    """Static configuration of the maze generator.

    Attributes:
      height, width: grid size (the region, the grid less its ring, needs >= 3 x 3). The maze's
        cells are the region cells at even (row, col); the corridor cells between them are
        opened as the search carves; with an even region size the last row (column) is all wall.
      algorithm: "dfs" (randomized depth-first search, the recursive backtracker: long winding
        corridors, few dead ends) or "prim" (randomized Prim, a uniformly random edge out of the
        carved tree at each step: many short dead ends).
      wall_ring: the border cells are obstacles and the maze fills the inner cells.
      corner_cutting: the moves' corner rule, for the pairs of :func:`generate_pairs`.
    """

    height: int = 20
    width: int = 20
    algorithm: str = "dfs"
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        common.grid(self, 3, "maze")
        common.choice(self, "algorithm", MAZE_ALGORITHMS)

    @property
    def lattice(self) -> tuple[int, int]:
        """(rows, cols) of the maze's cells."""
        h, w, _ = common.region(self)
        return (h + 1) // 2, (w + 1) // 2


def _lattice_neighbours(rows: int, cols: int) -> np.ndarray:
    """int32[rows * cols, 4]: the cell N, S, E, W of each lattice cell, -1 off the lattice."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    out = []
    for dr, dc in ((-1, 0), (1, 0), (0, 1), (0, -1)):
        nr, nc = r + dr, c + dc
        ok = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        out.append(np.where(ok, nr * cols + nc, -1))
    return np.stack(out, 1).astype(np.int32)


def _carve(free: jax.Array, a: jax.Array, b: jax.Array, cols: int, on: jax.Array) -> jax.Array:
    """Open the corridor cell between lattice cells ``a`` and ``b`` (flat indices) if ``on``."""
    r = a // cols + b // cols  # the midpoint of (2 ra, 2 ca) and (2 rb, 2 cb)
    c = a % cols + b % cols
    return free.at[r, c].set(free[r, c] | on)


def _maze_dfs(bits: jax.Array, rows: int, cols: int) -> jax.Array:
    n = rows * cols
    nbrs = jnp.asarray(_lattice_neighbours(rows, cols))
    start = (bits[0] % jnp.uint32(n)).astype(jnp.int32)
    free = _lattice_free(rows, cols)
    visited = jnp.zeros(n, bool).at[start].set(True)
    stack = jnp.zeros(n, jnp.int32).at[0].set(start)

    def body(t, carry):
        free, visited, stack, sp = carry
        top = stack[jnp.maximum(sp - 1, 0)]
        nb = nbrs[top]
        ok = (nb >= 0) & ~visited[jnp.maximum(nb, 0)] & (sp > 0)
        count = ok.sum(dtype=jnp.uint32)
        k = bits[t + 1] % jnp.maximum(count, jnp.uint32(1))
        nxt = nb[jnp.argmax(jnp.cumsum(ok, dtype=jnp.uint32) > k)]
        push = count > 0
        nxt = jnp.where(push, nxt, top)
        free = _carve(free, top, nxt, cols, push)
        visited = visited.at[nxt].set(True)
        stack = stack.at[jnp.minimum(sp, n - 1)].set(
            jnp.where(push, nxt, stack[jnp.minimum(sp, n - 1)])
        )
        sp = jnp.where(push, sp + 1, jnp.maximum(sp - 1, 0))
        return free, visited, stack, sp

    # n - 1 pushes and at most n - 1 pops before the last push: 2n - 2 steps carve every cell.
    carry = (free, visited, stack, jnp.int32(1))
    return jax.lax.fori_loop(0, max(2 * n - 2, 0), body, carry)[0]


def _maze_prim(bits: jax.Array, rows: int, cols: int) -> jax.Array:
    n = rows * cols
    nbrs = jnp.asarray(_lattice_neighbours(rows, cols))
    start = (bits[0] % jnp.uint32(n)).astype(jnp.int32)
    free = _lattice_free(rows, cols)
    visited = jnp.zeros(n, bool).at[start].set(True)

    def body(t, carry):
        free, visited = carry
        edge = (nbrs >= 0) & visited[:, None] & ~visited[jnp.maximum(nbrs, 0)]
        flat = edge.reshape(-1)
        k = bits[t + 1] % jnp.maximum(flat.sum(dtype=jnp.uint32), jnp.uint32(1))
        e = jnp.argmax(jnp.cumsum(flat, dtype=jnp.uint32) > k)
        a, b = (e // 4).astype(jnp.int32), nbrs[e // 4, e % 4]
        free = _carve(free, a, b, cols, jnp.bool_(True))
        return free, visited.at[b].set(True)

    return jax.lax.fori_loop(0, n - 1, body, (free, visited))[0]


def _lattice_free(rows: int, cols: int) -> jax.Array:
    """bool[2 rows, 2 cols]: the lattice cells (even, even) free, every other cell a wall."""
    r = jnp.arange(2 * rows)[:, None]
    c = jnp.arange(2 * cols)[None, :]
    return (r % 2 == 0) & (c % 2 == 0)


def generate_maze(key: jax.Array, config: MazeConfig = MazeConfig()) -> jax.Array:
    """A perfect maze (see :class:`MazeConfig`).

    Args:
      key: a PRNG key.
      config: static :class:`MazeConfig`.

    Returns:
      bool[H, W], the obstacles (the walls), with (H, W) = ``(config.height, config.width)``.
    """
    check_key(key)
    common.check_config(config, MazeConfig)
    rows, cols = config.lattice
    h, w, _ = common.region(config)
    bits = random_words(key, 2 * rows * cols)
    carve = _maze_dfs if config.algorithm == "dfs" else _maze_prim
    free = carve(bits, rows, cols)[:h, :w]
    return common.finish(~free, config)
