"""The domains: moves, the random-obstacle grid world, four rooms, block maps and the BFS expert.

Pure JAX (no Flax, nothing from models, training or evaluation): generators take the PRNG key
first (checked by :func:`vin_jax.domains.prng.check_key`) and return map pytrees (frozen
dataclasses registered with ``jax.tree_util.register_dataclass``; ``dataclasses.replace`` makes
modified copies); the BFS expert labels them (:mod:`~vin_jax.domains.shortest_path`: the exact
expert under octile costs too, the grid benchmarks' rule).
"""

from vin_jax.domains.prng import generate_many

__all__ = ["generate_many"]
