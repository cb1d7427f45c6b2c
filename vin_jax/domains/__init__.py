"""The domains: moves, the random-obstacle grid world, four rooms, block maps and the BFS expert.

Pure JAX (no Flax, nothing from models, training or evaluation): generators take the PRNG key
first and return map pytrees; the BFS expert labels them.
"""
