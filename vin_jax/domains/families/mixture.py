"""Mixtures and the family registry: :class:`MixtureConfig` (a family drawn per map, by
:func:`family_index`), the type aliases ``SingleFamilyConfig`` and ``FamilyConfig``, the tuple of
single-family config classes ``SINGLE_FAMILIES``, the name -> config class map ``FAMILIES``, and
:func:`generate`, one map of any family's config (a mixture's member drawn first).
"""

from __future__ import annotations

import dataclasses
from typing import TypeAlias

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.domains.families import common
from vin_jax.domains.families.bug_trap import BugTrapConfig, generate_bug_trap
from vin_jax.domains.families.forest import ForestConfig, generate_forest
from vin_jax.domains.families.maze import MazeConfig, generate_maze
from vin_jax.domains.families.walls import WallsConfig, generate_walls
from vin_jax.domains.prng import check_key, random_words

SingleFamilyConfig: TypeAlias = MazeConfig | BugTrapConfig | ForestConfig | WallsConfig


@dataclasses.dataclass(frozen=True)
class MixtureConfig:
    """A family drawn per map.

    Attributes:
      families: the member configs (one grid size, wall ring and corner rule; no mixtures);
        default: the four families' defaults (20 x 20).
      weights: the probability of each member (normalised; None: uniform).
    """

    families: tuple[SingleFamilyConfig, ...] = dataclasses.field(
        default_factory=lambda: (MazeConfig(), BugTrapConfig(), ForestConfig(), WallsConfig())
    )
    weights: tuple[float, ...] | None = None

    def __post_init__(self):
        if not isinstance(self.families, tuple) or not self.families:
            raise ValueError(
                f"families: expected a non-empty tuple of configs, got {self.families!r}"
            )
        for f in self.families:
            if not isinstance(f, SINGLE_FAMILIES):
                raise ValueError(
                    f"families: expected configs of {[c.__name__ for c in SINGLE_FAMILIES]}, "
                    f"got {type(f).__name__}"
                )
        first = self.families[0]
        for f in self.families[1:]:
            for name in ("height", "width", "wall_ring", "corner_cutting"):
                if getattr(f, name) != getattr(first, name):
                    raise ValueError(
                        f"families: every member needs the same {name}, got "
                        f"{getattr(first, name)!r} and {getattr(f, name)!r}"
                    )
        if self.weights is not None:
            ws = self.weights
            ok = isinstance(ws, tuple) and len(ws) == len(self.families)
            ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in ws)
            if not ok or min(ws) < 0 or sum(ws) <= 0:
                raise ValueError(
                    f"weights: expected None or {len(self.families)} non-negative numbers with a "
                    f"positive sum, got {ws!r}"
                )

    @classmethod
    def of_size(
        cls, height: int, width: int, wall_ring: bool = False, corner_cutting: bool = True
    ) -> MixtureConfig:
        """The four families with their default settings, uniformly, at one grid size.

        Args:
          height: the grid's height.
          width: the grid's width.
          wall_ring: the border cells are obstacles.
          corner_cutting: the moves' corner rule.

        Returns:
          :class:`MixtureConfig` of the four single-family configs, ``weights`` None (uniform).
        """
        kw = dict(height=height, width=width, wall_ring=wall_ring, corner_cutting=corner_cutting)
        return cls(tuple(c(**kw) for c in SINGLE_FAMILIES))

    @property
    def height(self) -> int:
        return self.families[0].height

    @property
    def width(self) -> int:
        return self.families[0].width

    @property
    def wall_ring(self) -> bool:
        return self.families[0].wall_ring

    @property
    def corner_cutting(self) -> bool:
        return self.families[0].corner_cutting

    @property
    def probabilities(self) -> tuple[float, ...]:
        ws = self.weights or (1.0,) * len(self.families)
        return tuple(float(x) / float(sum(ws)) for x in ws)


SINGLE_FAMILIES: tuple[type, ...] = (MazeConfig, BugTrapConfig, ForestConfig, WallsConfig)
FamilyConfig: TypeAlias = SingleFamilyConfig | MixtureConfig
# Family name -> config class.
FAMILIES: dict[str, type] = {
    "maze": MazeConfig,
    "bug_trap": BugTrapConfig,
    "forest": ForestConfig,
    "walls": WallsConfig,
    "mixture": MixtureConfig,
}


def family_index(key: jax.Array, config: MixtureConfig) -> jax.Array:
    """The member of ``config.families`` that :func:`generate` draws for ``key``.

    Args:
      key: a PRNG key.
      config: static :class:`MixtureConfig`.

    Returns:
      int32[], an index into ``config.families`` (drawn by ``config.probabilities``).
    """
    check_key(key)
    common.check_config(config, MixtureConfig)
    u = common.unit(random_words(jax.random.split(key)[0], 1)[0])
    cum = jnp.asarray(np.cumsum(config.probabilities)[:-1], jnp.float32)
    return jnp.searchsorted(cum, u, side="right").astype(jnp.int32)


_GENERATORS = {
    MazeConfig: generate_maze,
    BugTrapConfig: generate_bug_trap,
    ForestConfig: generate_forest,
    WallsConfig: generate_walls,
}


def check_family(config: object) -> None:
    """A ValueError naming ``config`` unless it is one of the families' configs.

    Args:
      config: the value to check (a config class of ``FAMILIES``).
    """
    if not isinstance(config, tuple(FAMILIES.values())):
        raise ValueError(
            f"config: expected one of {[c.__name__ for c in FAMILIES.values()]}, "
            f"got {type(config).__name__}"
        )


def generate(key: jax.Array, config: FamilyConfig) -> jax.Array:
    """One map of ``config``'s family.

    A mixture draws its member with :func:`family_index` and the member's map from
    ``jax.random.split(key)[1]``.

    Args:
      key: a PRNG key.
      config: static; a single family's config or a :class:`MixtureConfig`.

    Returns:
      bool[H, W], the obstacles, with (H, W) = ``(config.height, config.width)``.
    """
    check_key(key)
    check_family(config)
    if isinstance(config, MixtureConfig):
        k_map = jax.random.split(key)[1]
        branches = [lambda k, f=f: generate(k, f) for f in config.families]
        return jax.lax.switch(family_index(key, config), branches, k_map)
    return _GENERATORS[type(config)](key, config)
