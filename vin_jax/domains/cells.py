"""Uniform random cells of a mask: the one sampler every generator uses.

Two entry points over one contract (a uniformly random True cell of ``mask`` bool[H, W] as
int32[2], cell (0, 0) if none):

- :func:`uniform_cell`: from one uniform uint32 ``bits`` (the k-th True cell, k = bits mod
  count; the modulo bias is below H * W / 2**32). The grid world and the map families.
- :func:`uniform_cell_from_key`: from a PRNG key (the True cell of highest uniform noise). The
  rooms worlds, four rooms and the hierarchy's data; kept as it is so that their generated maps,
  and the shipped hierarchies' figures measured on them, regenerate bit for bit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def uniform_cell(bits: jax.Array, mask: jax.Array) -> jax.Array:
    """The ``bits mod count``-th True cell of ``mask`` (row-major).

    Args:
      bits: uint32[], uniform random bits.
      mask: bool[H, W], the cells to choose from.

    Returns:
      int32[2], (row, col) of the cell; (0, 0) if ``mask`` has no True cell.
    """
    w = mask.shape[-1]
    flat = mask.reshape(-1)
    k = bits % jnp.maximum(flat.sum(dtype=jnp.uint32), jnp.uint32(1))
    cell = jnp.argmax(jnp.cumsum(flat, dtype=jnp.uint32) > k)
    return jnp.stack([cell // w, cell % w]).astype(jnp.int32)


def uniform_cell_from_key(key: jax.Array, mask: jax.Array) -> jax.Array:
    """The True cell of ``mask`` with the highest uniform noise from ``key``.

    Args:
      key: a PRNG key.
      mask: bool[H, W], the cells to choose from.

    Returns:
      int32[2], (row, col) of the cell; (0, 0) if ``mask`` has no True cell.
    """
    w = mask.shape[-1]
    noise = jax.random.uniform(key, mask.shape)
    flat = jnp.argmax(jnp.where(mask, noise, -1.0).reshape(-1))
    return jnp.stack([flat // w, flat % w]).astype(jnp.int32)


__all__ = ["uniform_cell", "uniform_cell_from_key"]
