"""The grid world's Dataset invariants, checked from first principles (plain Python BFS and move
rules), for every dataset builder's tests."""

import numpy as np

from vin_jax.core.moves import MOVES
from vin_jax.data import datasets
from vin_jax.domains.bfs import UNREACHABLE, numpy_bfs


def brute_optimal(obstacles, dist, r, c, corner_cutting):
    h, w = obstacles.shape

    def free(r, c):
        return 0 <= r < h and 0 <= c < w and not obstacles[r, c]

    out = np.zeros(8, bool)
    for a, (dr, dc) in enumerate(MOVES.tolist()):
        if not (free(r, c) and free(r + dr, c + dc)):
            continue
        if not corner_cutting and dr and dc and not (free(r + dr, c) and free(r, c + dc)):
            continue
        out[a] = dist[r + dr, c + dc] == dist[r, c] - 1
    return out


def check_dataset(ds, num_maps, pairs_per_map, shape, corner_cutting):
    """The grid world's Dataset invariants (tests/test_datasets.py)."""
    for f in datasets.FIELDS:
        a = getattr(ds, f)
        assert a.dtype == (np.bool_ if f in ("obstacles", "optimal") else np.int32), f
    assert ds.obstacles.shape == (num_maps, *shape)
    assert ds.num_pairs == num_maps * pairs_per_map
    np.testing.assert_array_equal(ds.pair_map, np.repeat(np.arange(num_maps), pairs_per_map))
    assert ds.num_samples == int(ds.length.sum())
    offsets = np.concatenate([[0], np.cumsum(ds.length)])
    for p in range(ds.num_pairs):
        obstacles = ds.obstacles[ds.pair_map[p]]
        start, goal = tuple(ds.start[p]), tuple(ds.goal[p])
        assert start != goal and not obstacles[start] and not obstacles[goal]
        dist = numpy_bfs(obstacles, goal, corner_cutting)
        assert ds.length[p] == dist[start] < UNREACHABLE
        rows = slice(offsets[p], offsets[p + 1])
        assert np.all(ds.sample_pair[rows] == p)
        pos = ds.position[rows]
        assert tuple(pos[0]) == start
        np.testing.assert_array_equal(ds.distance[rows], ds.length[p] - np.arange(len(pos)))
        np.testing.assert_array_equal(ds.distance[rows], dist[pos[:, 0], pos[:, 1]])
        for t, (r, c) in enumerate(pos.tolist()):
            opt = brute_optimal(obstacles, dist, r, c, corner_cutting)
            np.testing.assert_array_equal(ds.optimal[offsets[p] + t], opt)
            label = ds.label[offsets[p] + t]
            assert label == np.flatnonzero(opt)[0]
            nxt = (r + MOVES[label][0], c + MOVES[label][1])
            assert nxt == (goal if t == len(pos) - 1 else tuple(pos[t + 1]))
