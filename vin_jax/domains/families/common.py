"""The private helpers the map families share: the checks their config dataclasses run in
``__post_init__`` (ints, fractions, flags, choices, the grid size against the family's smallest
region), the config-type check of every generator, the region a family is drawn on and its
padding with the wall ring, and the draws from uniform ``uint32`` words (an int in a range, a unit
float, a uniformly random cell of a mask) that turn :func:`vin_jax.domains.prng.random_words`
into the generators' randomness.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vin_jax.core import checks


def integer(config, name: str, low: int, high: int | None = None) -> int:
    """Check ``config.<name>`` is an int in [low, high].

    Args:
      config: the config dataclass being checked.
      name: the field's name.
      low: the smallest value allowed.
      high: the largest value allowed; None: no upper bound.

    Returns:
      int, the field's value.
    """
    return checks.check_int(getattr(config, name), name, low, high)


def fraction(config, name: str, low: float = 0.0, high: float = 1.0) -> float:
    """Check ``config.<name>`` is a number (not a bool) in [low, high].

    Args:
      config: the config dataclass being checked.
      name: the field's name.
      low: the smallest value allowed.
      high: the largest value allowed.

    Returns:
      float, the field's value.
    """
    v = getattr(config, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not low <= v <= high:
        raise ValueError(f"{name}: expected a number in [{low}, {high}], got {v!r}")
    return float(v)


def flag(config, name: str) -> None:
    """Check ``config.<name>`` is a bool.

    Args:
      config: the config dataclass being checked.
      name: the field's name.
    """
    checks.check_bool(getattr(config, name), name)


def choice(config, name: str, options: tuple[str, ...]) -> None:
    """Check ``config.<name>`` is one of ``options``.

    Args:
      config: the config dataclass being checked.
      name: the field's name.
      options: the allowed strings.
    """
    checks.check_choice(getattr(config, name), name, options)


def grid(config, min_region: int, family: str) -> tuple[int, int]:
    """Check height, width, wall_ring and corner_cutting; the region's (height, width).

    Args:
      config: the family's config dataclass (fields ``height``, ``width``, ``wall_ring``,
        ``corner_cutting``).
      min_region: the smallest region height and width the family can be drawn on.
      family: the family's name in the error message.

    Returns:
      ``(height, width)`` of the region, the grid less the wall ring if there is one.
    """
    ring = 2 if getattr(config, "wall_ring", False) is True else 0
    for name in ("height", "width"):
        v = getattr(config, name)
        if isinstance(v, bool) or not isinstance(v, int) or v - ring < min_region:
            extra = " (wall ring included)" if ring else ""
            raise ValueError(
                f"{name}: a {family} needs an int >= {min_region + ring}{extra}, got {v!r}"
            )
    flag(config, "wall_ring")
    flag(config, "corner_cutting")
    return config.height - ring, config.width - ring


def region(config) -> tuple[int, int, int]:
    """The region a family is drawn on.

    Args:
      config: the family's config dataclass (fields ``height``, ``width``, ``wall_ring``).

    Returns:
      ``(region height, region width, offset of the region in the grid: 1 with a wall ring)``.
    """
    ring = int(config.wall_ring)
    return config.height - 2 * ring, config.width - 2 * ring, ring


def finish(inner: jax.Array, config) -> jax.Array:
    """The region's obstacles as the grid's: padded with the wall ring if there is one.

    Args:
      inner: bool[h, w], the region's obstacles.
      config: the family's config dataclass (field ``wall_ring``).

    Returns:
      bool[H, W], the grid's obstacles (``[h + 2, w + 2]`` with a wall ring).
    """
    return jnp.pad(inner, 1, constant_values=True) if config.wall_ring else inner


def randint(bits: jax.Array, low, high) -> jax.Array:
    """An int uniform in [low, high] from uniform uint32 ``bits``.

    The modulo bias is below (high - low + 1) / 2**32.

    Args:
      bits: uint32[...], uniform random bits.
      low: int32 (may be traced), the lower bound.
      high: int32 (may be traced, >= low), the upper bound (inclusive).

    Returns:
      int32[...], like ``bits``.
    """
    low = jnp.asarray(low, jnp.int32)
    span = (jnp.asarray(high, jnp.int32) - low + 1).astype(jnp.uint32)
    return low + (bits % jnp.maximum(span, jnp.uint32(1))).astype(jnp.int32)


def unit(bits: jax.Array) -> jax.Array:
    """A float uniform in [0, 1) from uint32 ``bits`` (their 24 high bits: exact).

    Args:
      bits: uint32[...], uniform random bits.

    Returns:
      float32[...], like ``bits``.
    """
    return (bits >> 8).astype(jnp.float32) * 2.0**-24


def check_config(config, cls) -> None:
    """ValueError unless ``config`` is an instance of ``cls``.

    Args:
      config: the value to check.
      cls: the config class the generator expects.
    """
    if not isinstance(config, cls):
        raise ValueError(f"config: expected a {cls.__name__}, got {type(config).__name__}")
