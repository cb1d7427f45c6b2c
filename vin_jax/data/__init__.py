"""Imitation datasets: the :class:`~vin_jax.data.datasets.Dataset` pytree and its views, building
from a domain and the BFS expert, the ``.npz`` cache, the original VIN paper's files."""

from vin_jax.data.batches import Batch, batches

__all__ = ["Batch", "batches"]
