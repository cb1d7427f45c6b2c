"""A public, key-deterministic batch iterator over a :class:`~vin_jax.data.datasets.Dataset`, for
one's own training loop (the library's loop, :func:`vin_jax.training.train`, has its own batcher
with the curriculum and resumable passes).

    for batch in vin_jax.data.batches(ds, key, 128):
        obs = vin_jax.domains.gridworld.observation(batch.obstacles, batch.position, batch.goal)
        loss, grads = jax.value_and_grad(loss_fn)(params, obs, batch.position, batch.label)
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import jax

from vin_jax.core import checks
from vin_jax.data.datasets import Dataset
from vin_jax.domains.prng import check_key


class Batch(NamedTuple):
    """B training states (JAX arrays).

    Attributes:
      obstacles: bool[B, H, W], each state's map.
      goal: int32[B, 2]. position: int32[B, 2], the agent's cell.
      label: int32[B], the expert's move. optimal: bool[B, A], every optimal action.
      distance: int32[B], the BFS distance to the goal.
    """

    obstacles: jax.Array
    goal: jax.Array
    position: jax.Array
    label: jax.Array
    optimal: jax.Array
    distance: jax.Array


@jax.jit
def _gather(ds: Dataset, idx: jax.Array) -> Batch:
    pair = ds.sample_pair[idx]
    return Batch(
        ds.obstacles[ds.pair_map[pair]], ds.goal[pair], ds.position[idx], ds.label[idx],
        ds.optimal[idx], ds.distance[idx],
    )  # fmt: skip


def batches(
    dataset: Dataset, key: jax.Array, batch_size: int, *, drop_last: bool = True
) -> Iterator[Batch]:
    """One epoch over ``dataset``'s samples in the order of ``jax.random.permutation(key, N)``.

    The same key gives the same batches.

    Args:
      dataset: the :class:`~vin_jax.data.datasets.Dataset` to iterate over (N samples).
      key: a JAX PRNG key; it fixes the order of the samples.
      batch_size: int >= 1, the samples per batch.
      drop_last: skip a last batch shorter than ``batch_size`` (one compiled shape); else yield it.
        True with ``batch_size > N`` is a ValueError.

    Yields:
      :class:`Batch` es of ``batch_size`` states (JAX arrays): ``obstacles`` bool[B, H, W],
      ``goal`` and ``position`` int32[B, 2], ``label`` int32[B], ``optimal`` bool[B, A],
      ``distance`` int32[B]; the last one shorter when ``drop_last`` is False.
    """
    check_key(key)
    if not isinstance(dataset, Dataset):
        raise ValueError(f"dataset: expected a vin_jax.data.Dataset, got {type(dataset).__name__}")
    checks.check_int(batch_size, "batch_size", 1)
    n = dataset.num_samples
    if drop_last and batch_size > n:
        raise ValueError(
            f"batch_size: {batch_size} is more than the dataset's {n} samples (drop_last=True "
            "would yield nothing); use a smaller batch or drop_last=False"
        )
    order = jax.random.permutation(key, n)
    stop = n - n % batch_size if drop_last else n
    for i in range(0, stop, batch_size):
        yield _gather(dataset, order[i : i + batch_size])


__all__ = ["Batch", "batches"]
