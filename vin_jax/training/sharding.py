"""Data-parallel placement: one ``data`` mesh axis over every device of every process, batches
split along it and everything else replicated (the same code on 1 device, many, and many hosts)."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np


def data_mesh() -> jax.sharding.Mesh:
    """The one-axis (``data``) mesh over every device of every process.

    Returns:
      ``jax.sharding.Mesh`` with the axis ``data`` of ``len(jax.devices())`` devices.
    """
    return jax.sharding.Mesh(np.array(jax.devices()), ("data",))


def replicated(mesh: jax.sharding.Mesh) -> jax.sharding.NamedSharding:
    """A sharding that puts a whole copy on every device of ``mesh``.

    Args:
      mesh: the mesh (:func:`data_mesh`).

    Returns:
      ``jax.sharding.NamedSharding`` with an empty ``PartitionSpec``.
    """
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())


def shard_batch(batch: Any, mesh: jax.sharding.Mesh, axis: int = 0) -> Any:
    """Place a host batch on the devices of ``mesh``.

    Each leaf with an axis ``axis`` is split along it over the ``data`` mesh axis, the others (e.g.
    0-d scalars of the step) are replicated. Every process computes the same global batch (batching
    is deterministic) and contributes the block of rows that belongs to its own devices, so the code
    is the same on 1 device, on many, and on many hosts.

    Args:
      batch: a pytree of arrays (NumPy or anything ``np.asarray`` takes), the global batch.
      mesh: the mesh with a ``data`` axis (:func:`data_mesh`).
      axis: the batch axis of the leaves; its size must divide over the devices.

    Returns:
      The pytree of global ``jax.Array`` leaves, same shapes as ``batch``'s.
    """
    P = jax.sharding.PartitionSpec
    n_proc, i = jax.process_count(), jax.process_index()

    def put(x):
        x = np.asarray(x)
        if x.ndim <= axis:
            sharding = replicated(mesh)
            local = x
        else:
            sharding = jax.sharding.NamedSharding(mesh, P(*([None] * axis), "data"))
            rows = x.shape[axis] // n_proc
            local = x if n_proc == 1 else np.take(x, np.arange(i * rows, (i + 1) * rows), axis)
        if n_proc == 1:
            return jax.device_put(x, sharding)
        return jax.make_array_from_process_local_data(sharding, local, x.shape)

    return jax.tree.map(put, batch)


__all__ = ["data_mesh", "replicated", "shard_batch"]
