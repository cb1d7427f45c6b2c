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
    return checks.check_int(getattr(config, name), name, low, high)


def fraction(config, name: str, low: float = 0.0, high: float = 1.0) -> float:
    v = getattr(config, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not low <= v <= high:
        raise ValueError(f"{name}: expected a number in [{low}, {high}], got {v!r}")
    return float(v)


def flag(config, name: str) -> None:
    checks.check_bool(getattr(config, name), name)


def choice(config, name: str, options: tuple[str, ...]) -> None:
    checks.check_choice(getattr(config, name), name, options)


def grid(config, min_region: int, family: str) -> tuple[int, int]:
    """Check height, width, wall_ring and corner_cutting; the region's (height, width)."""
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
    """(region height, region width, offset of the region in the grid: 1 with a wall ring)."""
    ring = int(config.wall_ring)
    return config.height - 2 * ring, config.width - 2 * ring, ring


def finish(inner: jax.Array, config) -> jax.Array:
    """The region's obstacles as the grid's: padded with the wall ring if there is one."""
    return jnp.pad(inner, 1, constant_values=True) if config.wall_ring else inner


def randint(bits: jax.Array, low, high) -> jax.Array:
    """int32 uniform in [low, high] (bounds may be traced, high >= low) from uniform uint32
    ``bits``; the modulo bias is below (high - low + 1) / 2**32."""
    low = jnp.asarray(low, jnp.int32)
    span = (jnp.asarray(high, jnp.int32) - low + 1).astype(jnp.uint32)
    return low + (bits % jnp.maximum(span, jnp.uint32(1))).astype(jnp.int32)


def unit(bits: jax.Array) -> jax.Array:
    """float32 uniform in [0, 1) from uint32 ``bits`` (their 24 high bits: exact)."""
    return (bits >> 8).astype(jnp.float32) * 2.0**-24


def check_config(config, cls) -> None:
    if not isinstance(config, cls):
        raise ValueError(f"config: expected a {cls.__name__}, got {type(config).__name__}")
