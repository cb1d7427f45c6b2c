"""Forests: :class:`ForestConfig` and :func:`generate_forest`. Square blocks and discs of
several sizes at random centres, kept while the obstacle count stays within a target drawn
uniformly from a configured range of obstacle fractions, then single-cell saplings at random free
cells up to the target, so every map meets its fraction exactly.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains.families import common
from vin_jax.domains.prng import check_key, random_words


def _disc_area(radius: int) -> int:
    d = np.arange(-radius, radius + 1)
    return int(((d[:, None] ** 2 + d[None, :] ** 2) < radius * (radius + 1)).sum())


@dataclasses.dataclass(frozen=True)
class ForestConfig:
    """Static configuration of the forest generator: blocks and discs at random.

    Trees are drawn in order (centre uniform over the region, clipped at its edges): with
    probability ``disc_fraction`` a disc of radius uniform in [min_radius, max_radius] (the cells
    with ``dr**2 + dc**2 < r * (r + 1)``, as :mod:`vin_jax.domains.block_maps`), else a square
    block of side uniform in [min_block, max_block]. A tree is kept if the obstacle count stays
    within the map's target count, drawn uniformly over the counts whose fraction of the region
    lies in [min_density, max_density]; single-cell saplings at random free cells then make up
    any shortfall, so every map's obstacle fraction is exactly its target.

    Attributes:
      height, width: grid size (region >= 2 x 2).
      min_density, max_density: the obstacle fraction's range (of the region's cells), in [0, 0.9].
      disc_fraction: the probability that a tree is a disc.
      min_block, max_block: square blocks' side.
      min_radius, max_radius: discs' radius.
      wall_ring: the border cells are obstacles (not counted in the fraction).
      corner_cutting: the moves' corner rule, for the pairs of :func:`generate_pairs`.
    """

    height: int = 20
    width: int = 20
    min_density: float = 0.1
    max_density: float = 0.3
    disc_fraction: float = 0.5
    min_block: int = 1
    max_block: int = 3
    min_radius: int = 1
    max_radius: int = 2
    wall_ring: bool = False
    corner_cutting: bool = True

    def __post_init__(self):
        common.grid(self, 2, "forest")
        lo = common.fraction(self, "min_density", 0.0, 0.9)
        if common.fraction(self, "max_density", 0.0, 0.9) < lo:
            raise ValueError(f"max_density: expected >= min_density ({lo}), got {self.max_density}")
        common.fraction(self, "disc_fraction")
        if common.integer(self, "max_block", common.integer(self, "min_block", 1)) > 64:
            raise ValueError(f"max_block: expected <= 64, got {self.max_block}")
        if common.integer(self, "max_radius", common.integer(self, "min_radius", 1)) > 32:
            raise ValueError(f"max_radius: expected <= 32, got {self.max_radius}")
        low, high = self.count_range
        if low > high:
            raise ValueError(
                f"min_density: no obstacle count of the {self.region_cells} region cells has a "
                f"fraction in [{self.min_density}, {self.max_density}]"
            )

    @property
    def region_cells(self) -> int:
        h, w, _ = common.region(self)
        return h * w

    @property
    def count_range(self) -> tuple[int, int]:
        """The obstacle counts allowed: [ceil(min_density * cells), floor(max_density * cells)]."""
        n = self.region_cells
        return math.ceil(self.min_density * n - 1e-9), math.floor(self.max_density * n + 1e-9)

    @property
    def num_slots(self) -> int:
        """Trees drawn per map: twice the maximum count over the mean tree area (at least 8)."""
        blocks = np.mean([s * s for s in range(self.min_block, self.max_block + 1)])
        discs = np.mean([_disc_area(r) for r in range(self.min_radius, self.max_radius + 1)])
        area = self.disc_fraction * discs + (1 - self.disc_fraction) * blocks
        return max(8, math.ceil(2 * self.count_range[1] / area))


def generate_forest(key: jax.Array, config: ForestConfig = ForestConfig()) -> jax.Array:
    """A forest (see :class:`ForestConfig`): trees, then saplings up to the map's target count.

    Args:
      key: a PRNG key.
      config: static :class:`ForestConfig`.

    Returns:
      bool[H, W], the obstacles, with (H, W) = ``(config.height, config.width)``.
    """
    check_key(key)
    common.check_config(config, ForestConfig)
    h, w, _ = common.region(config)
    b = config.num_slots
    words = random_words(key, 1 + 4 * b + h * w)
    low, high = config.count_range
    target = common.randint(words[0], low, high)
    kind, row, col, size = words[1 : 1 + 4 * b].reshape(4, b)
    disc = common.unit(kind) < config.disc_fraction
    row, col = common.randint(row, 0, h - 1), common.randint(col, 0, w - 1)
    radius = common.randint(size, config.min_radius, config.max_radius)
    side = common.randint(size, config.min_block, config.max_block)
    rr = jnp.arange(h)[:, None]
    cc = jnp.arange(w)[None, :]

    def body(i, obs):
        dr, dc = rr - row[i], cc - col[i]
        in_disc = dr**2 + dc**2 < radius[i] * (radius[i] + 1)
        lo = -((side[i] - 1) // 2)
        in_block = (dr >= lo) & (dr < lo + side[i]) & (dc >= lo) & (dc < lo + side[i])
        new = obs | jnp.where(disc[i], in_disc, in_block)
        return jnp.where(new.sum() <= target, new, obs)

    obs = jax.lax.fori_loop(0, b, body, jnp.zeros((h, w), bool))
    # Saplings: the free cells of lowest random priority make up the shortfall.
    deficit = target - obs.sum()
    priority = jnp.where(obs.reshape(-1), jnp.uint32(0xFFFFFFFF), words[1 + 4 * b :])
    order = jnp.argsort(priority, stable=True)
    rank = jnp.zeros(h * w, jnp.int32).at[order].set(jnp.arange(h * w, dtype=jnp.int32))
    obs = obs | (rank < deficit).reshape(h, w)
    return common.finish(obs, config)
