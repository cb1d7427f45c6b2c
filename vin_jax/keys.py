"""Named PRNG key streams: every random draw of a run comes from its one seed through
``jax.random.fold_in`` with a named constant (and indices), never from a magic seed.

    key = keys.stream(seed, keys.TEST, j)      # the j-th test set's key
    key = keys.stream(seed, keys.HORIZON)      # the horizon diagnostic's maps

Two streams of one seed never share a key: each name is its own constant. Adding a stream
means adding a name here, never reusing a number.
"""

from __future__ import annotations

import jax

TRAIN = 1  # training data
VALIDATION = 2  # the validation split (curves, model choice)
TEST = 3  # held-out test data
HORIZON = 4  # the horizon diagnostic's maps
GENERALISATION = 5  # the larger maps a trained planner is tried on
FAMILY_TEST = 6  # held-out test sets of the map families

NAMES = {
    "train": TRAIN,
    "validation": VALIDATION,
    "test": TEST,
    "horizon": HORIZON,
    "generalisation": GENERALISATION,
    "family_test": FAMILY_TEST,
}

# Numbers fixed before the named streams, kept so that the data of every shipped planner and every
# figure in RESULTS.md is drawn again bit for bit; named so that no module folds in a bare number.
# The data builders fold a split into their own config's seed (``fold_in(key(seed), SPLIT_*)``,
# then map ``i`` from ``fold_in(split_key, i)``); they are not streams of :func:`stream`.
SPLIT_TRAIN = 0  # vin_jax.data.datasets, vin_jax.data.families, vin_jax.hierarchy.data
SPLIT_TEST = 1
SPLIT_VALIDATION = 2
ROOMS_FOUR_ROOMS_TEST = 7  # vin_jax.pipelines.rooms: the four-rooms test maps
ROOMS_WORLDS_TEST = 100  # vin_jax.pipelines.rooms: the r x r rooms worlds' test maps, + r
ROOMS_FOUR_ROOMS_WINDOWS = 1000  # vin_jax.hierarchy.rooms_controller: four-rooms training maps


def stream(seed: int | jax.Array, name: int, *index: int) -> jax.Array:
    """The key of stream ``name`` of ``seed``, folded with each of ``index``.

    Args:
      seed: an int >= 0 or a JAX PRNG key.
      name: one of this module's stream constants (:data:`NAMES`' values, e.g. :data:`TEST`).
      *index: ints, folded in in order (e.g. the i-th set of that stream).

    Returns:
      A typed JAX PRNG key.
    """
    if name not in NAMES.values():
        raise ValueError(f"name: expected one of vin_jax.keys' streams {NAMES}, got {name!r}")
    if isinstance(seed, bool) or (isinstance(seed, int) and seed < 0):
        raise ValueError(f"seed: expected an int >= 0 or a PRNG key, got {seed!r}")
    key = jax.random.key(seed) if isinstance(seed, int) else seed
    key = jax.random.fold_in(key, name)
    for i in index:
        key = jax.random.fold_in(key, i)
    return key


__all__ = [
    *(n.upper() for n in NAMES),
    "NAMES",
    "ROOMS_FOUR_ROOMS_TEST",
    "ROOMS_FOUR_ROOMS_WINDOWS",
    "ROOMS_WORLDS_TEST",
    "SPLIT_TEST",
    "SPLIT_TRAIN",
    "SPLIT_VALIDATION",
    "stream",
]
