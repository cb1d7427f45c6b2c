"""PRNG helpers shared by the domain generators (and the dataset builders): a key check and a
fast draw of uniform random words, and a batch of instances of any generator."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from vin_jax.core import checks


def check_key(key: jax.Array, name: str = "key") -> None:
    """ValueError unless ``key`` is a JAX PRNG key.

    Args:
      key: a typed key (``jax.random.key``) or a raw uint32[..., 2] one (``jax.random.PRNGKey``).
      name: the argument's name in the error message.

    Raises:
      ValueError: ``key`` is not a PRNG key.
    """
    if not isinstance(key, jax.Array) or not (
        jnp.issubdtype(key.dtype, jax.dtypes.prng_key)
        or (key.dtype == jnp.uint32 and key.shape[-1:] == (2,))
    ):
        raise ValueError(f"{name}: expected a jax PRNG key, got {type(key).__name__}")


def random_words(key: jax.Array, n: int) -> jax.Array:
    """Uniform pseudo-random words from ``key``.

    The key data of ``jax.random.split(key, ceil(n / 2))``, flattened and cut to ``n``: the same
    counter-mode threefry as ``jax.random.bits``, but ``split`` compiles several times faster than
    ``bits`` on CPU (with partitionable threefry), and the generators are compile-bound.

    Args:
      key: a PRNG key.
      n: static int, the number of words.

    Returns:
      uint32[n].
    """
    words = jax.random.key_data(jax.random.split(key, -(-n // 2)))
    return words.reshape(-1)[:n].astype(jnp.uint32)


def generate_many(generate: Callable, key: jax.Array, config: Any, n: int) -> Any:
    """``n`` instances of a domain's generator, jitted and vmapped.

    Args:
      generate: static; ``generate(key, config)``, a domain's generator.
      key: a PRNG key; instance ``i`` uses key ``i`` of ``jax.random.split(key, n)``.
      config: static (hashable); the generator's configuration.
      n: int >= 1, the number of instances.

    Returns:
      ``generate``'s pytree with a leading axis ``n``.
    """
    check_key(key)
    checks.check_int(n, "n", 1)
    return _generate_many(generate, config, jax.random.split(key, n))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _generate_many(generate, config, keys):
    return jax.vmap(lambda k: generate(k, config))(keys)
