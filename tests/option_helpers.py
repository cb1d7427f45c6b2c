"""Independent plain-Python references and small data for the option tests."""

import jax
import numpy as np

from vin_jax.core.moves import MOVES
from vin_jax.data import building, datasets
from vin_jax.domains import bfs, gridworld
from vin_jax.options import grid_options as options


def py_move(obstacles, cell, move, corner_cutting):
    """(new cell, allowed) of one primitive move, written out from the rules."""
    h, w = obstacles.shape
    r, c = cell
    dr, dc = MOVES[move].tolist()

    def free(a, b):
        return 0 <= a < h and 0 <= b < w and not obstacles[a, b]

    ok = free(r, c) and free(r + dr, c + dc)
    if ok and dr and dc and not corner_cutting:
        ok = free(r + dr, c) and free(r, c + dc)
    return ((r + dr, c + dc) if ok else (r, c)), ok


def py_option(obstacles, cell, option, corner_cutting):
    """(end cell, feasible) of a grid option: its two moves, one after the other."""
    first, second = options.OPTION_MOVES[option].tolist()
    mid, ok1 = py_move(obstacles, cell, first, corner_cutting)
    end, ok2 = py_move(obstacles, mid, second, corner_cutting)
    return end, ok1 and ok2


def random_maps(seed, n, size, max_obstacles, corner_cutting=True):
    """Random layouts with a goal and a reachable start (NumPy, nothing to compile)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        obs = np.zeros(size * size, bool)
        obs[rng.permutation(size * size)[: rng.integers(0, max_obstacles + 1)]] = True
        obs = obs.reshape(size, size)
        goal = tuple(rng.choice(np.argwhere(~obs)))
        dist = bfs.numpy_bfs(obs, goal, corner_cutting)
        cells = [tuple(c) for c in np.argwhere((dist < bfs.UNREACHABLE) & (dist > 0))]
        if cells:
            out.append((obs, cells[rng.integers(len(cells))], goal))
    obstacles, start, goal = zip(*out, strict=True)
    return np.stack(obstacles), np.array(start, np.int32), np.array(goal, np.int32)


def flat_dataset():
    """A small flat dataset: 12 maps of 7 x 7 with 4 pairs each."""
    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(7, 7, 10), num_maps=12, pairs_per_map=4)
    return building.build_dataset(jax.random.key(3), cfg)
