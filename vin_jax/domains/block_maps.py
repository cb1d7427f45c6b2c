"""Grid maps of rectangle and disc obstacles inside a wall ring, like the original VIN data.

The original data (avivt/VIN ``obstacle_gen`` with ``script_make_data``, for 28x28: ``maxObs =
50``, ``maxObsSize = 2``) drew ``randi(maxObs)`` obstacles, each a filled rectangle (height and
width uniform in 1..2, top-left corner uniform over the whole grid) or, with probability 1/2, a
filled disc (radius uniform in 1..2, centre uniform over the grid), clipped at the edges, then
drew the wall ring. The 4-connected obstacle components of its maps are the shapes of that
process: 1x1, 1x2 and 2x2 blocks, plus-shaped (radius 1) and 21-cell (radius 2) discs, and their
unions (:func:`obstacle_statistics` measures them). :class:`BlockMapConfig`'s defaults are that
process.

Differences from the original: it drew the goal first and dropped any obstacle that covered it;
here the goal comes after the map, from :func:`vin_jax.domains.gridworld.sample_pair` (a free cell with a
legal move; the start is reachable by construction). ``max_density`` (off by default) stops
adding obstacles once the next one would take the inner density above it.

Everything but :func:`obstacle_statistics` (NumPy, host side) is pure, jittable and vmappable
over keys; the same key gives the same map.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import scipy.ndimage

from vin_jax.core import checks
from vin_jax.domains.gridworld import GridMap, sample_pair
from vin_jax.domains.prng import check_key, random_words

_WORDS_PER_BLOCK = 5  # kind, row, col, two sizes (height and width, or the radius)


@dataclasses.dataclass(frozen=True)
class BlockMapConfig:
    """Static configuration of the block-obstacle generator (defaults: the original 28x28 maps).

    Attributes:
      height, width: grid size, wall ring included (>= 3; >= 2 inner cells).
      min_blocks, max_blocks: the number of obstacles drawn is uniform in [min_blocks,
        max_blocks] (original: 1..50 at 28x28).
      disc_fraction: the probability that an obstacle is a disc, else a rectangle (original: 1/2).
      rect_min_size, rect_max_size: a rectangle's height and width are each uniform in this range
        (original: 1..2); its top-left cell is uniform over the whole grid, ring included, and it
        is clipped at the edges.
      disc_min_radius, disc_max_radius: a disc's radius ``r`` is uniform in this range (original:
        1..2); it covers the cells with ``dr**2 + dc**2 < r * (r + 1)`` around a centre uniform
        over the whole grid (radius 1: a plus; 2: a 5x5 square less its corners).
      max_density: obstacles are added in order until the next one would take the inner obstacle
        density above this (1.0: never; the original had no cap).
      corner_cutting: for the (start, goal) pair of :func:`generate_block_map`.
    """

    height: int = 28
    width: int = 28
    min_blocks: int = 1
    max_blocks: int = 50
    disc_fraction: float = 0.5
    rect_min_size: int = 1
    rect_max_size: int = 2
    disc_min_radius: int = 1
    disc_max_radius: int = 2
    max_density: float = 1.0
    corner_cutting: bool = True

    def __post_init__(self):
        def integer(name: str, low: int) -> int:
            v = getattr(self, name)
            checks.check_int(v, name, low)
            return v

        h, w = integer("height", 3), integer("width", 3)
        if (h - 2) * (w - 2) < 2:
            raise ValueError(
                f"height: expected >= 2 inner cells inside the wall ring, got a {h}x{w} grid"
            )
        integer("min_blocks", 0)
        if integer("max_blocks", 0) < self.min_blocks:
            raise ValueError(
                f"max_blocks: expected >= min_blocks ({self.min_blocks}), got {self.max_blocks}"
            )
        integer("rect_min_size", 1)
        if integer("rect_max_size", 1) < self.rect_min_size:
            raise ValueError(
                f"rect_max_size: expected >= rect_min_size ({self.rect_min_size}), "
                f"got {self.rect_max_size}"
            )
        integer("disc_min_radius", 1)
        if integer("disc_max_radius", 1) < self.disc_min_radius:
            raise ValueError(
                f"disc_max_radius: expected >= disc_min_radius ({self.disc_min_radius}), "
                f"got {self.disc_max_radius}"
            )
        for name, low_open in (("disc_fraction", False), ("max_density", True)):
            v = getattr(self, name)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and v <= 1
            ok = ok and (v > 0 if low_open else v >= 0)
            if not ok:
                interval = "(0, 1]" if low_open else "[0, 1]"
                raise ValueError(f"{name}: expected a number in {interval}, got {v!r}")
        if not isinstance(self.corner_cutting, bool):
            raise ValueError(f"corner_cutting: expected a bool, got {self.corner_cutting!r}")

    @property
    def inner_cells(self) -> int:
        return (self.height - 2) * (self.width - 2)

    @property
    def max_inner_obstacles(self) -> int:
        """The cap ``max_density`` puts on the inner obstacle count (an int, computed once)."""
        return math.floor(self.max_density * self.inner_cells + 1e-9)

    def to_dict(self) -> dict:
        """The configuration as a plain dict (``dataclasses.asdict``).

        Returns:
          dict of field name to value.
        """
        return dataclasses.asdict(self)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Blocks:
    """The obstacles drawn for one map, ``B = max_blocks`` slots (arrays [B]).

    Attributes:
      active: bool, the obstacle is on the map (the first ``count`` slots, less any cut by
        ``max_density``: always a prefix).
      disc: bool, a disc (else a rectangle).
      row, col: int32, a rectangle's top-left cell or a disc's centre (anywhere on the grid).
      height, width: int32, a rectangle's size (0 for a disc).
      radius: int32, a disc's radius (0 for a rectangle).
    """

    active: jax.Array
    disc: jax.Array
    row: jax.Array
    col: jax.Array
    height: jax.Array
    width: jax.Array
    radius: jax.Array


def _uniform_int(bits: jax.Array, low: int, high: int) -> jax.Array:
    """int32 uniform in [low, high] from uniform uint32 ``bits`` (modulo bias below
    (high - low + 1) / 2**32)."""
    return low + (bits % jnp.uint32(high - low + 1)).astype(jnp.int32)


def _masks(blocks: Blocks, height: int, width: int) -> jax.Array:
    """bool[B, H, W]: the cells each slot covers (whether active or not), clipped to the grid."""
    rows = jnp.arange(height)[None, :, None]
    cols = jnp.arange(width)[None, None, :]
    r, c = blocks.row[:, None, None], blocks.col[:, None, None]
    rect = (rows >= r) & (rows < r + blocks.height[:, None, None])
    rect = rect & (cols >= c) & (cols < c + blocks.width[:, None, None])
    rad = blocks.radius[:, None, None]
    disc = (rows - r) ** 2 + (cols - c) ** 2 < rad * (rad + 1)
    return jnp.where(blocks.disc[:, None, None], disc, rect)


def _ring(height: int, width: int) -> jax.Array:
    inner = jnp.zeros((height - 2, width - 2), bool)
    return jnp.pad(inner, 1, constant_values=True)


def _check_config(config) -> None:
    if not isinstance(config, BlockMapConfig):
        raise ValueError(f"config: expected a BlockMapConfig, got {type(config).__name__}")


def sample_blocks(key: jax.Array, config: BlockMapConfig = BlockMapConfig()) -> Blocks:
    """Draw one map's obstacles (see :class:`BlockMapConfig`).

    Args:
      key: a PRNG key.
      config: static; the generator's configuration.

    Returns:
      :class:`Blocks` of ``B = config.max_blocks`` slots (arrays [B]); the active ones are a prefix.
    """
    check_key(key)
    _check_config(config)
    b = config.max_blocks
    words = random_words(key, 1 + _WORDS_PER_BLOCK * b)
    count = _uniform_int(words[0], config.min_blocks, config.max_blocks)
    kind, row, col, s1, s2 = words[1:].reshape(_WORDS_PER_BLOCK, b)
    # 24 high bits as a uniform in [0, 1): exact in float32.
    disc = (kind >> 8).astype(jnp.float32) * 2.0**-24 < config.disc_fraction
    lo, hi = config.rect_min_size, config.rect_max_size
    zero = jnp.zeros(b, jnp.int32)
    blocks = Blocks(
        active=jnp.arange(b) < count,
        disc=disc,
        row=_uniform_int(row, 0, config.height - 1),
        col=_uniform_int(col, 0, config.width - 1),
        height=jnp.where(disc, zero, _uniform_int(s1, lo, hi)),
        width=jnp.where(disc, zero, _uniform_int(s2, lo, hi)),
        radius=jnp.where(
            disc, _uniform_int(s1, config.disc_min_radius, config.disc_max_radius), zero
        ),
    )
    if config.max_inner_obstacles >= config.inner_cells:
        return blocks
    # The inner obstacle count after each prefix of the active blocks; it never decreases, so
    # the blocks kept (count <= cap) are a prefix.
    masks = _masks(blocks, config.height, config.width) & blocks.active[:, None, None]
    covered = jnp.cumsum(masks[:, 1:-1, 1:-1], axis=0, dtype=jnp.int32) > 0
    inner = covered.reshape(b, -1).sum(-1)
    return dataclasses.replace(blocks, active=blocks.active & (inner <= config.max_inner_obstacles))


def render_blocks(blocks: Blocks, height: int, width: int) -> jax.Array:
    """The wall ring and every active block, clipped to the grid.

    Args:
      blocks: :class:`Blocks`, from :func:`sample_blocks`.
      height: static int, the grid's height (wall ring included).
      width: static int, the grid's width (wall ring included).

    Returns:
      bool[H, W], True where blocked.
    """
    masks = _masks(blocks, height, width) & blocks.active[:, None, None]
    return _ring(height, width) | masks.any(0)


def generate_block_obstacles(
    key: jax.Array, config: BlockMapConfig = BlockMapConfig()
) -> jax.Array:
    """A random obstacle layout; the border is a wall ring.

    Args:
      key: a PRNG key.
      config: static; the generator's configuration.

    Returns:
      bool[H, W] with ``(H, W) = (config.height, config.width)``, True where blocked.
    """
    check_key(key)
    return render_blocks(sample_blocks(key, config), config.height, config.width)


def generate_block_map(key: jax.Array, config: BlockMapConfig = BlockMapConfig()) -> GridMap:
    """A random block layout and a (start, goal) pair on it, reachable by construction.

    The pair comes from :func:`vin_jax.domains.gridworld.sample_pair` (the start is reachable from
    the goal). Should no free cell have a legal move (a nearly full grid), sample_pair clears a
    cell to make a pair.

    Args:
      key: a PRNG key.
      config: static; the generator's configuration (``corner_cutting`` rules the pair's moves).

    Returns:
      :class:`vin_jax.domains.gridworld.GridMap`: ``obstacles`` bool[H, W], ``start`` and ``goal``
      int32[2].
    """
    check_key(key)
    k_obs, k_pair = jax.random.split(key)
    obstacles = generate_block_obstacles(k_obs, config)
    obstacles, start, goal = sample_pair(k_pair, obstacles, config.corner_cutting)
    return GridMap(obstacles=obstacles, start=start, goal=goal)


@functools.partial(jax.jit, static_argnames=("config",))
def _map_chunk(key: jax.Array, indices: jax.Array, config: BlockMapConfig) -> GridMap:
    return jax.vmap(lambda i: generate_block_map(jax.random.fold_in(key, i), config))(indices)


def generate_block_maps(
    key: jax.Array, config: BlockMapConfig, num_maps: int, chunk: int = 512
) -> GridMap:
    """``num_maps`` maps, map ``i`` from ``fold_in(key, i)`` (so independent of ``chunk``).

    Args:
      key: a PRNG key.
      config: the generator's configuration.
      num_maps: int >= 1, the number of maps N.
      chunk: int >= 1, the maps per jitted call.

    Returns:
      :class:`vin_jax.domains.gridworld.GridMap` of NumPy arrays: ``obstacles`` bool[N, H, W],
      ``start`` and ``goal`` int32[N, 2].
    """
    check_key(key)
    _check_config(config)
    checks.check_int(num_maps, "num_maps", 1)
    checks.check_int(chunk, "chunk", 1)
    chunk = min(chunk, num_maps)
    parts = []
    for i in range(0, num_maps, chunk):
        idx = jnp.arange(i, i + chunk, dtype=jnp.uint32)  # the last chunk runs past: cut below
        parts.append(jax.device_get(_map_chunk(key, idx, config)))
    return jax.tree.map(lambda *x: np.concatenate(x)[:num_maps], *parts)


def obstacle_statistics(obstacles: np.ndarray) -> dict:
    """Host-side statistics of maps with a wall ring, over the inner cells only.

    Args:
      obstacles: bool[N, H, W], H, W >= 3.

    Returns:
      A dict: ``maps``; ``ring_blocked`` (every border cell of every map is an obstacle); the
      inner density's ``density_mean``, ``density_sd``, ``density_quantiles`` (0, 10, 50, 90,
      100%); ``components_per_map`` (4-connected obstacle components, mean);
      ``component_size_mean`` and ``component_size_quantiles`` (50, 90, 99%); ``size_fractions``
      (the fraction of components of 1..8 cells, and of more); ``rectangle_fraction`` (components
      that fill their bounding box); ``rectangle_shapes`` (the fraction of those with each sorted
      bounding box ``"hxw"``, top 8).
    """
    obstacles = np.asarray(obstacles, bool)
    if obstacles.ndim != 3 or min(obstacles.shape[1:]) < 3:
        raise ValueError(f"obstacles: expected bool[N, H, W], H, W >= 3, got {obstacles.shape}")
    inner = obstacles[:, 1:-1, 1:-1]
    ring = obstacles.copy()
    ring[:, 1:-1, 1:-1] = True
    density = inner.mean((1, 2))
    sizes, is_rect, shapes, per_map = [], [], [], []
    for m in inner:
        labels, n = scipy.ndimage.label(m)  # default structure: 4-connectivity
        per_map.append(n)
        for i, sl in enumerate(scipy.ndimage.find_objects(labels)):
            box = labels[sl] == i + 1
            sizes.append(int(box.sum()))
            is_rect.append(bool(box.all()))
            shapes.append("x".join(map(str, sorted(box.shape))))
    sizes, is_rect = np.array(sizes, int), np.array(is_rect, bool)
    rect_shapes, counts = np.unique(np.array(shapes)[is_rect], return_counts=True)
    top = np.argsort(-counts, kind="stable")[:8]
    size_fractions = {
        str(k): float(np.mean(sizes == k)) if sizes.size else 0.0 for k in range(1, 9)
    }
    size_fractions[">8"] = float(np.mean(sizes > 8)) if sizes.size else 0.0
    return {
        "maps": len(obstacles),
        "ring_blocked": bool(ring.all()),
        "density_mean": float(density.mean()),
        "density_sd": float(density.std()),
        "density_quantiles": np.quantile(density, [0, 0.1, 0.5, 0.9, 1]).round(4).tolist(),
        "components_per_map": float(np.mean(per_map)),
        "component_size_mean": float(sizes.mean()) if sizes.size else 0.0,
        "component_size_quantiles": (
            np.quantile(sizes, [0.5, 0.9, 0.99]).tolist() if sizes.size else []
        ),
        "size_fractions": size_fractions,
        "rectangle_fraction": float(is_rect.mean()) if sizes.size else 0.0,
        "rectangle_shapes": {str(rect_shapes[i]): float(counts[i] / is_rect.sum()) for i in top},
    }
