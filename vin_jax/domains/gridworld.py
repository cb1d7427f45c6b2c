"""The random-obstacle grid world of the paper (section 2.5.1): generator and observations.

Every function is pure and jittable; ``generate`` is vmappable over keys (same key -> same map).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vin_jax.core.moves import check_obstacles
from vin_jax.domains import bfs
from vin_jax.domains import cells as sampler
from vin_jax.domains.prng import check_key, random_words

# Channel order of the observation image (channels last).
CHANNELS: tuple[str, ...] = ("agent", "goal", "obstacles")


@dataclasses.dataclass(frozen=True)
class GridWorldConfig:
    """Static configuration of the grid-world generator.

    Attributes:
      height, width: grid size (paper: 20 x 20).
      max_obstacles: the number of single-cell obstacles is uniform in [0, max_obstacles]
        (paper: 50); at most height * width - 2.
      corner_cutting: allow diagonal moves past a blocked corner (see :mod:`vin_jax.core.moves`).
      wall_ring: the border cells are obstacles (as in the original VIN data); the random
        obstacles, and ``max_obstacles``, then count only the (height - 2) x (width - 2) inner
        cells.
    """

    height: int = 20
    width: int = 20
    max_obstacles: int = 50
    corner_cutting: bool = True
    wall_ring: bool = False

    def __post_init__(self):
        for name in ("height", "width"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 2:
                raise ValueError(f"{name}: expected an int >= 2, got {v!r}")
        if not isinstance(self.wall_ring, bool):
            raise ValueError(f"wall_ring: expected a bool, got {self.wall_ring!r}")
        cells = self.height * self.width
        if self.wall_ring:
            cells = (self.height - 2) * (self.width - 2)
            if cells < 2:
                raise ValueError(
                    f"wall_ring: needs >= 2 inner cells, got a {self.height}x{self.width} grid"
                )
        if not isinstance(self.max_obstacles, int) or not 0 <= self.max_obstacles <= cells - 2:
            raise ValueError(
                f"max_obstacles: expected an int in [0, {cells - 2}] for a "
                f"{self.height}x{self.width} grid (start and goal need two free cells), "
                f"got {self.max_obstacles!r}"
            )
        if not isinstance(self.corner_cutting, bool):
            raise ValueError(f"corner_cutting: expected a bool, got {self.corner_cutting!r}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GridMap:
    """One grid-world instance.

    Attributes:
      obstacles: bool[H, W], True where blocked.
      start: int32[2], the agent's (row, col).
      goal: int32[2], the goal's (row, col); free, distinct from and reachable from ``start``.
    """

    obstacles: jax.Array
    start: jax.Array
    goal: jax.Array


def generate_obstacles(key: jax.Array, config: GridWorldConfig) -> jax.Array:
    """Sample an obstacle layout with a uniform count in [0, max_obstacles].

    The obstacle cells are the ``n`` cells of lowest random priority (a random permutation, no
    replacement). One draw of random words serves count and priorities: a single threefry call
    compiles much faster than randint + permutation.

    Args:
      key: a PRNG key.
      config: static :class:`GridWorldConfig`; with ``wall_ring`` the border is blocked and the
        random obstacles are inner cells.

    Returns:
      bool[H, W] with ``(H, W) = (config.height, config.width)``, True where blocked.
    """
    check_key(key)
    ring = config.wall_ring  # then the random cells are the inner ones, the border is padded on
    h, w = config.height - 2 * ring, config.width - 2 * ring
    bits = random_words(key, h * w + 1)
    # Modulo bias below (max_obstacles + 1) / 2**32: negligible.
    n = (bits[0] % jnp.uint32(config.max_obstacles + 1)).astype(jnp.int32)
    order = jnp.argsort(bits[1:], stable=True)
    rank = jnp.zeros(h * w, jnp.int32).at[order].set(jnp.arange(h * w, dtype=jnp.int32))
    inner = (rank < n).reshape(h, w)
    return jnp.pad(inner, 1, constant_values=True) if ring else inner


def sample_pair(
    key: jax.Array, obstacles: jax.Array, corner_cutting: bool = True
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Sample a (start, goal) pair on a fixed layout, reachable by construction.

    The goal is uniform over free cells with at least one legal move; the start is uniform over
    the cells reachable from the goal (other than the goal). If no free cell has a legal move
    (possible only on tiny, nearly full grids) the cell below (or above) the first free cell is
    cleared to make a pair, so the returned obstacles may differ from the input there.

    Args:
      key: a PRNG key.
      obstacles: bool[H, W] (one map; vmap to batch).
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      ``(obstacles bool[H, W], start int32[2], goal int32[2])``.
    """
    check_key(key)
    check_obstacles(obstacles)
    if obstacles.ndim != 2:
        raise ValueError(f"obstacles: expected shape [H, W], got {obstacles.shape} (vmap to batch)")
    obstacles, start, goal, _ = sample_pair_with_distance(key, obstacles, corner_cutting)
    return obstacles, start, goal


def sample_pair_with_distance(
    key: jax.Array, obstacles: jax.Array, corner_cutting: bool = True
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """:func:`sample_pair` that also returns the BFS distance map to the goal.

    It computes the map anyway (the dataset builder reuses it instead of a second BFS).

    Args:
      key: a PRNG key.
      obstacles: bool[H, W] (one map; vmap to batch).
      corner_cutting: static; see :mod:`vin_jax.core.moves`.

    Returns:
      ``(obstacles bool[H, W], start int32[2], goal int32[2], dist int32[H, W])``, ``dist`` the
      BFS distance to the goal (:func:`vin_jax.domains.bfs.distance_map`).
    """
    check_key(key)
    check_obstacles(obstacles)
    if obstacles.ndim != 2:
        raise ValueError(f"obstacles: expected shape [H, W], got {obstacles.shape} (vmap to batch)")
    h, w = obstacles.shape
    bits = random_words(key, 2)  # goal, start
    movable = bfs.movable(obstacles, corner_cutting)
    has_pair = movable.any()

    # Fallback layout: clear a cardinal neighbour of the first free cell.
    first = jnp.argmax(~obstacles.reshape(-1))
    fr, fc = first // w, first % w
    nr = jnp.where(fr + 1 < h, fr + 1, fr - 1)
    fixed = obstacles.at[nr, fc].set(False)
    obstacles = jnp.where(has_pair, obstacles, fixed)
    movable = jnp.where(has_pair, movable, bfs.movable(obstacles, corner_cutting))

    goal = sampler.uniform_cell(bits[0], movable)
    dist = bfs.distance_map(obstacles, goal, corner_cutting)
    reachable = (dist < bfs.UNREACHABLE) & (dist > 0)
    start = sampler.uniform_cell(bits[1], reachable)
    return obstacles, start, goal, dist


def generate(key: jax.Array, config: GridWorldConfig = GridWorldConfig()) -> GridMap:
    """Sample one grid world: obstacles, then a reachable (start, goal) pair.

    Args:
      key: a PRNG key.
      config: static :class:`GridWorldConfig`.

    Returns:
      :class:`GridMap`: ``obstacles`` bool[H, W], ``start`` and ``goal`` int32[2].
    """
    check_key(key)
    if not isinstance(config, GridWorldConfig):
        raise TypeError(f"config: expected a GridWorldConfig, got {type(config).__name__}")
    k_obs, k_pair = jax.random.split(key)
    obstacles = generate_obstacles(k_obs, config)
    obstacles, start, goal = sample_pair(k_pair, obstacles, config.corner_cutting)
    return GridMap(obstacles=obstacles, start=start, goal=goal)


def one_hot_cell(cell: jax.Array, height: int, width: int) -> jax.Array:
    """A map that is True only at ``cell``.

    Args:
      cell: int32[2], (row, col).
      height: static int, the grid's height H.
      width: static int, the grid's width W.

    Returns:
      bool[H, W].
    """
    return (jnp.arange(height)[:, None] == cell[0]) & (jnp.arange(width)[None, :] == cell[1])


def observation(
    obstacles: jax.Array,
    position: jax.Array,
    goal: jax.Array,
    include_agent: bool = True,
    dtype=jnp.float32,
) -> jax.Array:
    """The paper's observation image, channels last.

    Args:
      obstacles: bool[H, W] (or 0/1 integers), or a batch bool[B, H, W] (then the cells are
        int32[B, 2] and the result has a leading B).
      position: int32[2], the agent's cell.
      goal: int32[2].
      include_agent: static. True: 3 channels (agent, goal, obstacles), the paper's input.
        False: 2 channels (goal, obstacles), the original VIN's input, from which one forward pass
        gives the policy at every cell.
      dtype: static; the image's dtype (float32 by default).

    Returns:
      dtype[H, W, 3] (or [H, W, 2]).
    """
    obstacles = jnp.asarray(obstacles)
    if obstacles.ndim == 3:  # a batch: obstacles [B, H, W], cells [B, 2]
        for name, cell in (("position", position), ("goal", goal)):
            if jnp.shape(cell) != (obstacles.shape[0], 2):
                raise ValueError(
                    f"{name}: expected shape ({obstacles.shape[0]}, 2) with obstacles of shape "
                    f"{obstacles.shape}, got {jnp.shape(cell)}"
                )
        return jax.vmap(lambda o, p, g: observation(o, p, g, include_agent, dtype))(
            obstacles, position, goal
        )
    if obstacles.dtype != jnp.bool_ and jnp.issubdtype(obstacles.dtype, jnp.integer):
        obstacles = obstacles != 0  # 0/1 maps
    check_obstacles(obstacles, min_size=1)
    if obstacles.ndim != 2:
        raise ValueError(f"obstacles: expected shape [H, W] or [B, H, W], got {obstacles.shape}")
    h, w = obstacles.shape
    for name, cell in (("position", position), ("goal", goal)):
        if jnp.shape(cell) != (2,):
            raise ValueError(f"{name}: expected shape (2,) (row, col), got {jnp.shape(cell)}")
    planes = [one_hot_cell(goal, h, w), obstacles]
    if include_agent:
        planes.insert(0, one_hot_cell(position, h, w))
    return jnp.stack(planes, axis=-1).astype(dtype)
