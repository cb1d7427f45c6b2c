"""Walls with gaps: :class:`WallsConfig`, the :class:`Walls` pytree, its sampling
(:func:`sample_walls`) and rendering (:func:`render_walls`), and :func:`generate_walls`. Straight
walls across the map, evenly spaced with a random jitter, each with one or several gaps placed at
random, alternating from end to end or shifting from wall to wall; nothing else is blocked, so
every free cell reaches every other.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vin_jax.domains.families import common
from vin_jax.domains.prng import check_key, random_words

WALL_ORIENTATIONS: tuple[str, ...] = ("horizontal", "vertical", "any")
GAP_LAYOUTS: tuple[str, ...] = ("random", "alternating", "shifting")


@dataclasses.dataclass(frozen=True)
class WallsConfig:
    """Static configuration of the walls-with-gaps generator.

    ``n`` walls (uniform in [min_walls, max_walls]), each a full row (or column) of the region,
    evenly spaced with a random jitter that keeps a free line between walls and at the region's
    edges; each wall has ``g`` gaps (uniform in [min_gaps, max_gaps]) of ``gap_width`` cells.
    Nothing else is blocked, so every free cell reaches every other.

    Attributes:
      height, width: grid size (the region's side across the walls >= 2 * max_walls + 1, along
        them >= gap_width).
      min_walls, max_walls: the number of walls.
      min_gaps, max_gaps: gaps per wall (they may overlap).
      gap_width: cells per gap.
      orientation: "horizontal" (walls are rows), "vertical" (columns) or "any" (drawn per map).
      gap_layout: where each wall's first gap is: "random" (uniform along the wall),
        "alternating" (at the start and the end of the walls in turn, a serpentine) or
        "shifting" (a random first place, moved by one random step from wall to wall, wrapping
        round); the other gaps are uniform along the wall.
      wall_ring: the border cells are obstacles and the walls span the inner cells.
      corner_cutting: the moves' corner rule, for the pairs of :func:`generate_pairs`.
    """

    height: int = 20
    width: int = 20
    min_walls: int = 1
    max_walls: int = 3
    min_gaps: int = 1
    max_gaps: int = 2
    gap_width: int = 1
    orientation: str = "any"
    gap_layout: str = "random"
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        common.integer(self, "max_walls", common.integer(self, "min_walls", 1))
        common.integer(self, "max_gaps", common.integer(self, "min_gaps", 1))
        common.integer(self, "gap_width", 1)
        common.choice(self, "orientation", WALL_ORIENTATIONS)
        common.choice(self, "gap_layout", GAP_LAYOUTS)
        common.grid(self, max(2, self.gap_width), "walls map")
        h, w, _ = common.region(self)
        need = 2 * self.max_walls + 1
        checks = {"horizontal": [(h, w, "height")], "vertical": [(w, h, "width")]}
        checks["any"] = checks["horizontal"] + checks["vertical"]
        for across, along, name in checks[self.orientation]:
            if across < need:
                raise ValueError(
                    f"max_walls: {self.max_walls} walls need a region of >= {need} cells across "
                    f"them, the {name} gives {across}"
                )
            if along < self.gap_width:
                raise ValueError(f"gap_width: {self.gap_width} exceeds the walls' length {along}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Walls:
    """The walls of one map, ``M = max_walls`` slots, in grid coordinates.

    Attributes:
      vertical: bool[], the walls are columns (else rows).
      active: bool[M], the slot is a wall of the map (a prefix).
      position: int32[M], each wall's row (or column).
      gap: bool[M, max(H, W)], the cells along each wall (its columns, or rows) left open.
    """

    vertical: jax.Array
    active: jax.Array
    position: jax.Array
    gap: jax.Array


def sample_walls(key: jax.Array, config: WallsConfig = WallsConfig()) -> Walls:
    """Draw one map's walls and gaps (see :class:`WallsConfig`).

    Args:
      key: a PRNG key.
      config: static :class:`WallsConfig`.

    Returns:
      :class:`Walls` of ``M = config.max_walls`` slots: ``vertical`` bool[], ``active`` bool[M]
      (a prefix), ``position`` int32[M] and ``gap`` bool[M, max(H, W)].
    """
    check_key(key)
    common.check_config(config, WallsConfig)
    rh, rw, off = common.region(config)
    m, g, gw = config.max_walls, config.max_gaps, config.gap_width
    length = max(config.height, config.width)
    words = random_words(key, 5 + m + m * (g + 1))
    if config.orientation == "any":
        vertical = (words[0] & jnp.uint32(1)) == 1
    else:
        vertical = jnp.bool_(config.orientation == "vertical")
    across = jnp.where(vertical, rw, rh)
    along = jnp.where(vertical, rh, rw)
    n = common.randint(words[1], config.min_walls, config.max_walls)
    i = jnp.arange(m, dtype=jnp.int32)
    base = (i + 1) * (across + 1) // (n + 1) - 1
    jitter = jnp.maximum(((across + 1) // (n + 1) - 2) // 2, 0)
    position = base + common.randint(words[5 : 5 + m], -jitter, jitter) + off
    # Gaps: slot 0 follows the layout, the others are uniform; slots past a wall's count unused.
    places = common.randint(words[5 + m : 5 + m + m * g].reshape(m, g), 0, along - gw)
    count = common.randint(words[5 + m + m * g :], config.min_gaps, config.max_gaps)
    if config.gap_layout == "alternating":
        at_end = ((i + (words[2] & jnp.uint32(1)).astype(jnp.int32)) % 2) == 1
        places = places.at[:, 0].set(jnp.where(at_end, along - gw, 0))
    elif config.gap_layout == "shifting":
        first = common.randint(words[3], 0, along - gw)
        step = common.randint(words[4], 1, jnp.maximum(along - gw, 1))
        places = places.at[:, 0].set((first + i * step) % (along - gw + 1))
    x = jnp.arange(length)[None, None, :] - off  # along-wall region coordinate
    used = jnp.arange(g)[None, :, None] < count[:, None, None]
    lo = places[:, :, None]
    gap = (used & (x >= lo) & (x < lo + gw)).any(1)
    return Walls(vertical, i < n, position.astype(jnp.int32), gap)


def render_walls(walls: Walls, config: WallsConfig = WallsConfig()) -> jax.Array:
    """The wall ring (if any) and the walls less their gaps.

    Args:
      walls: :class:`Walls`, from :func:`sample_walls`.
      config: static :class:`WallsConfig` the walls were drawn with.

    Returns:
      bool[H, W], True where blocked.
    """
    h, w = config.height, config.width
    r = jnp.arange(h)[None, :, None]
    c = jnp.arange(w)[None, None, :]
    on = walls.active[:, None, None]
    pos = walls.position[:, None, None]
    rows = on & (r == pos) & ~walls.gap[:, None, :w]
    cols = on & (c == pos) & ~walls.gap[:, :h, None]
    blocked = jnp.where(walls.vertical, cols.any(0), rows.any(0))
    return common.finish(jnp.zeros(common.region(config)[:2], bool), config) | blocked


def generate_walls(key: jax.Array, config: WallsConfig = WallsConfig()) -> jax.Array:
    """A walls-with-gaps layout (``render_walls(sample_walls(key, config), config)``).

    Args:
      key: a PRNG key.
      config: static :class:`WallsConfig`.

    Returns:
      bool[H, W], the obstacles.
    """
    return render_walls(sample_walls(key, config), config)
