"""The SMDP expert at every cell of a four-rooms map, for training the metacontroller there.

The metacontroller's input has no agent channel, so one forward pass gives its choice at every
cell; training it on every cell that has an option path to the goal (``meta_states="cells"`` in
:func:`vin_jax.hierarchy.train.train_metacontroller`) needs the expert's targets there:

- :func:`meta_cell_targets`: the label, the optimal options and the available ones at each cell;
- :func:`meta_cell_regret`: how much longer each option makes the path from each cell;
- :func:`meta_cell_data`: both for a batch of maps, computed once before training (they do not
  depend on the parameters) and packed as bit masks; :func:`unpack_options` reads them back.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.hierarchy import options as fo


def meta_cell_targets(fmap, corner_cutting: bool = True):
    """The SMDP expert at every cell of one four-rooms map.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map, H = W = size).
      corner_cutting: static bool, the moves' corner rule.

    Returns:
      ``(label, optimal, available)``: ``label`` int32[H, W], the expert's option (-1 at the goal,
      on walls and where no option path exists); ``optimal`` bool[H, W, 9], the options that start
      a cheapest option path; ``available`` bool[H, W, 9].
    """
    label, optimal, available, _ = _cell_targets(fmap, corner_cutting)
    return label, optimal, available


def meta_cell_regret(fmap, corner_cutting: bool = True) -> jax.Array:
    """The relative regret of starting with each option at each cell, ``(q - value) / value`` (the
    extra primitive moves of the best option path that starts with it, over the cheapest one's),
    capped at 1 (also for options with no path to the goal). Starting a rollout at a cell, it is
    what that choice adds to the length ratio (against the option-level optimum).

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.

    Returns:
      float32[H, W, 9], in [0, 1]; 0 for unavailable options, at the goal, on walls and where no
      option path exists.
    """
    return _cell_targets(fmap, corner_cutting)[3]


def _cell_targets(fmap, corner_cutting: bool):
    model = fo.option_model(fmap, corner_cutting)
    v = fo.smdp_values(fmap, corner_cutting, model)
    optimal = (v.q == v.value[None]) & (v.q < fo.UNREACHABLE) & model.available
    solvable = (v.value > 0) & (v.value < fo.UNREACHABLE)
    extra = (v.q - v.value[None]).astype(jnp.float32) / jnp.maximum(v.value, 1)[None]
    regret = jnp.where(v.q < fo.UNREACHABLE, jnp.minimum(extra, 1.0), 1.0)
    regret = jnp.where(solvable[None] & model.available, regret, 0.0)
    return (
        v.label,
        jnp.moveaxis(optimal, 0, -1),
        jnp.moveaxis(model.available, 0, -1),
        jnp.moveaxis(regret, 0, -1),
    )


def meta_cell_data(
    maps, corner_cutting: bool = True, chunk: int = 256, regret: bool = False
) -> dict:
    """The SMDP expert at every cell of each pair's map, computed once (it does not depend on the
    parameters) and packed for the device.

    Args:
      maps: a batched :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (P maps, one per pair).
      corner_cutting: bool, the moves' corner rule.
      chunk: int, the maps per jitted call (the last chunk is padded: one compiled shape).
      regret: also return :func:`meta_cell_regret`.

    Returns:
      dict of NumPy arrays: ``obstacles`` bool[P, H, W], ``goal`` int32[P, 2], ``label``
      int8[P, H, W] and ``optimal`` / ``available`` uint16[P, H, W] bit masks over the 9 options
      (:func:`unpack_options`); with ``regret``, also ``regret`` uint8[P, H, W, 9],
      :func:`meta_cell_regret` in steps of 1/255.
    """
    bits = jnp.left_shift(jnp.uint16(1), jnp.arange(fo.NUM_FOUR_ROOMS_OPTIONS, dtype=jnp.uint16))

    @jax.jit
    def one_chunk(fmap):
        label, optimal, available, rel = jax.vmap(_cell_targets, (0, None))(fmap, corner_cutting)
        pack = lambda m: jnp.sum(jnp.where(m, bits, 0), -1).astype(jnp.uint16)  # noqa: E731
        out = (label.astype(jnp.int8), pack(optimal), pack(available))
        return out + ((jnp.round(rel * 255).astype(jnp.uint8),) if regret else ())

    n = int(maps.goal.shape[0])
    parts = []
    for i in range(0, n, chunk):
        idx = np.minimum(np.arange(i, i + chunk), n - 1)  # one shape: one compile
        out = one_chunk(jax.tree.map(lambda x, rows=idx: np.asarray(x)[rows], maps))
        parts.append([np.asarray(x)[: min(chunk, n - i)] for x in out])
    label, optimal, available, *rel = (np.concatenate(x) for x in zip(*parts, strict=True))
    out = {
        "obstacles": np.asarray(maps.obstacles),
        "goal": np.asarray(maps.goal, np.int32),
        "label": label,
        "optimal": optimal,
        "available": available,
    }
    if regret:
        out["regret"] = rel[0]
    return out


def unpack_options(bits: jax.Array) -> jax.Array:
    """Bit masks over the 9 options (as :func:`meta_cell_data` packs them) back to booleans.

    Args:
      bits: uint16[...], bit o set where option o is in the set.

    Returns:
      bool[..., 9].
    """
    shifts = jnp.arange(fo.NUM_FOUR_ROOMS_OPTIONS, dtype=jnp.uint16)
    return (jnp.right_shift(bits[..., None], shifts) & 1) > 0
