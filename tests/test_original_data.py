"""Tests of the readers for the original VIN data: hand-built files, the shipped files, bad files."""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.io
import scipy.sparse
import scipy.sparse.csgraph

from vin_jax.core.moves import MOVES, step
from vin_jax.data import io as dataset_io
from vin_jax.data import original as od
from vin_jax.data import original_files as of
from vin_jax.data.datasets import FIELDS, Dataset
from vin_jax.domains import bfs

SQRT2_COST = np.where(np.abs(MOVES).sum(1) == 2, np.sqrt(2), 1.0)


@functools.cache
def _test(n: int) -> od.TestSet:
    return od.load_test(n, data_dir=of.PACKAGE_DATA_DIR)  # the copies shipped with the package


_step = jax.jit(jax.vmap(step))


def _demos(ts: od.TestSet) -> list[np.ndarray]:
    """The demonstrated paths of a test set: int[L + 1, 2] 0-based cells each, the goal last."""
    path, length = np.asarray(ts.demo_path), np.asarray(ts.demo_length)
    return [path[i, : length[i] + 1] for i in range(len(length))]


def _derived_train_file(path: Path, ts: od.TestSet) -> Path:
    """A training file in the original format made of the shipped test demonstrations (the
    original expert's paths: the same conventions and label statistics as the training files).

    Instance ``i`` gives, by ``i % 7``: 0: its map and path, then the path from its second cell
    (the test problem itself); 1: its map and the path reversed, then that from its second cell
    (the map, another goal); 2: its map and the path from its second cell (map and goal, another
    start; a one-move path is reversed instead); 3-6: the transposed map and path, then that from
    its second cell (mostly not test maps). The first two pairs recur at the end (a map recurring
    after others), as maps recur in the original files."""
    maps, paths = [], []

    def add(m, p, suffix=True):
        maps.append(m)
        paths.append(p)
        if suffix and len(p) > 2:
            maps.append(m)
            paths.append(p[1:])

    for i, (m, p) in enumerate(zip(np.asarray(ts.obstacles), _demos(ts), strict=True)):
        k = i % 7
        if k == 0:
            add(m, p)
        elif k == 1:
            add(m, p[::-1])
        elif k == 2:
            add(m, p[1:] if len(p) > 2 else p[::-1], suffix=False)
        else:
            add(m.T, p[:, ::-1])
    return od.write_train(path, np.stack(maps + maps[:2]), paths + paths[:2])


@pytest.fixture(scope="module")
def train_dir(tmp_path_factory) -> Path:
    """A folder holding ``gridworld_{8,16}.mat`` built by :func:`_derived_train_file`."""
    folder = tmp_path_factory.mktemp("vin_original_train")
    for n in (8, 16):
        _derived_train_file(folder / f"gridworld_{n}.mat", _test(n))
    return folder


@functools.cache
def _train(folder: Path, n: int) -> Dataset:
    return od.load_train(n, data_dir=folder)


@pytest.fixture(scope="module", params=[8, 16])
def train(request, train_dir):
    return request.param, _train(train_dir, request.param)


@pytest.fixture(scope="module", params=[8, 16, 28])
def test_set(request):
    return request.param, _test(request.param)


def _rows(num: int, k: int, seed: int = 0) -> np.ndarray:
    return np.sort(np.random.default_rng(seed).choice(num, size=min(k, num), replace=False))


def _sqrt2_dijkstra(obstacles: np.ndarray, goal) -> np.ndarray:
    """Distances to ``goal`` with diagonals costing sqrt(2), corners cut: the original expert."""
    h, w = obstacles.shape
    idx = np.arange(h * w).reshape(h, w)
    src, dst, cost = [], [], []
    for (dr, dc), c in zip(MOVES.tolist(), SQRT2_COST, strict=True):
        r0, r1, c0, c1 = max(0, -dr), min(h, h - dr), max(0, -dc), min(w, w - dc)
        ok = ~obstacles[r0:r1, c0:c1] & ~obstacles[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        src.append(idx[r0:r1, c0:c1][ok])
        dst.append(idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok])
        cost.append(np.full(ok.sum(), c))
    graph = scipy.sparse.csr_matrix(
        (np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(h * w, h * w)
    )
    return scipy.sparse.csgraph.dijkstra(graph, indices=goal[0] * w + goal[1]).reshape(h, w)


# ---------------------------------------------------------------- hand-built files: the conventions

# A 5x5 map (0-based (row, col)): wall ring, one inner obstacle at (1, 3).
FREE = np.ones((5, 5), np.uint8)
FREE[[0, -1], :] = FREE[:, [0, -1]] = 0
FREE[1, 3] = 0


FREE_B = FREE.copy()
FREE_B[2, 1] = 0  # a second map


def _write_train(path: Path, paths, n: int = 5):
    """``paths``: a list of (free map, goal, [((row, col), label), ...]), one row per state."""
    im, value, xy, label = [], [], [], []
    for free, goal, rows in paths:
        v = np.zeros((n, n), np.uint8)
        v[goal] = od.GOAL_VALUE
        for pos, a in rows:
            im.append(free.reshape(-1))
            value.append(v.reshape(-1))
            xy.append(pos)
            label.append([a])
    scipy.io.savemat(
        path,
        {
            "im_data": np.array(im, np.uint8),
            "value_data": np.array(value, np.uint8),
            "state_xy_data": np.array(xy, np.uint8),
            "label_data": np.array(label, np.uint8),
        },
    )


def _write_test(path: Path, paths_1based: list[list[tuple[int, int]]], free=FREE):
    n, num = free.shape[0], len(paths_1based)
    value = np.full((num, n, n), -1, np.int16)
    cells = np.empty((num, 1), object)
    for i, p in enumerate(paths_1based):
        value[i, p[-1][0] - 1, p[-1][1] - 1] = od.GOAL_VALUE
        cells[i, 0] = np.array(p, np.uint8)
    scipy.io.savemat(
        path,
        {
            "all_im_data": np.repeat(free.reshape(1, -1, order="F"), num, 0),
            "all_value_data": value.reshape(num, -1, order="F"),
            "all_states_xy": cells,
        },
    )


def test_hand_built_train_file(tmp_path):
    # Paths to (3, 3), in file order: on map A (1, 1) -SE-> (2, 2) -SE-> goal; on map B
    # (3, 1) -E-> (3, 2) -E-> goal; on map A again (1, 1) -E-> (1, 2) -SE-> (2, 3) -S-> goal (3
    # moves; BFS needs 2, and E is not unit-cost optimal at (1, 1)).
    _write_train(
        tmp_path / "t.mat",
        [
            (FREE, (3, 3), [((1, 1), 6), ((2, 2), 6)]),
            (FREE_B, (3, 3), [((3, 1), 2), ((3, 2), 2)]),
            (FREE, (3, 3), [((1, 1), 2), ((1, 2), 6), ((2, 3), 1)]),
        ],
    )
    ds = od.load_train(tmp_path / "t.mat")
    assert isinstance(ds, Dataset) and (ds.num_maps, ds.num_pairs, ds.num_samples) == (2, 3, 7)
    np.testing.assert_array_equal(ds.obstacles[0], FREE == 0)
    np.testing.assert_array_equal(ds.obstacles[1], FREE_B == 0)
    assert bool(ds.obstacles[0, 1, 3]) and not bool(ds.obstacles[0, 3, 1])
    # Pairs sorted by map, stably: A's two paths, then B's.
    np.testing.assert_array_equal(ds.pair_map, [0, 0, 1])
    np.testing.assert_array_equal(ds.start, [[1, 1], [1, 1], [3, 1]])
    np.testing.assert_array_equal(ds.goal, [[3, 3]] * 3)
    np.testing.assert_array_equal(ds.sample_pair, [0, 0, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(
        ds.position, [[1, 1], [2, 2], [1, 1], [1, 2], [2, 3], [3, 1], [3, 2]]
    )
    np.testing.assert_array_equal(ds.label, [6, 6, 2, 6, 1, 2, 2])
    np.testing.assert_array_equal(ds.length, [2, 3, 2])  # the demonstrations' moves
    np.testing.assert_array_equal(od.bfs_length(ds), [2, 2, 2])
    np.testing.assert_array_equal(ds.distance, [2, 1, 2, 2, 1, 2, 1])
    # From (3, 2) only E reaches the goal in one move.
    np.testing.assert_array_equal(ds.optimal[6], np.eye(8, dtype=bool)[2])
    assert od.non_optimal_labels(ds) == 1 and not bool(ds.optimal[2, 2])


def test_hand_built_test_file_is_fortran_order_and_one_based(tmp_path):
    # 1-based (2, 2) -> (2, 3) -> (3, 4) -> (4, 4): 0-based (1, 1) E, SE (past the blocked (1, 3)),
    # S to the goal (3, 3); 3 moves where BFS needs 2 (SE, SE).
    _write_test(tmp_path / "t_test.mat", [[(2, 2), (2, 3), (3, 4), (4, 4)], [(4, 2), (4, 4 - 1)]])
    ts = od.load_test(tmp_path / "t_test.mat")
    assert ts.num_instances == 2
    np.testing.assert_array_equal(ts.obstacles[1], FREE == 0)  # not transposed: (1, 3) blocked
    assert bool(ts.obstacles[0, 1, 3]) and not bool(ts.obstacles[0, 3, 1])
    np.testing.assert_array_equal(ts.start, [[1, 1], [3, 1]])
    np.testing.assert_array_equal(ts.goal, [[3, 3], [3, 2]])
    np.testing.assert_array_equal(ts.demo_length, [3, 1])
    np.testing.assert_array_equal(ts.demo_path[1], [[3, 1], [3, 2], [3, 2], [3, 2]])
    np.testing.assert_array_equal(ts.bfs_length, [2, 1])


def test_write_train_is_what_load_train_reads(tmp_path):
    """write_train gives the hand-built file's dataset (file order, labels from the moves)."""
    cells = [
        (FREE, [(1, 1), (2, 2), (3, 3)]),
        (FREE_B, [(3, 1), (3, 2), (3, 3)]),
        (FREE, [(1, 1), (1, 2), (2, 3), (3, 3)]),
    ]

    def rows(p):  # ((row, col), label) of each state: the label is the move to the next cell
        moves = MOVES.tolist()
        return [
            (c, moves.index([d[0] - c[0], d[1] - c[1]])) for c, d in zip(p[:-1], p[1:], strict=True)
        ]

    _write_train(tmp_path / "a.mat", [(free, p[-1], rows(p)) for free, p in cells])
    od.write_train(tmp_path / "b.mat", np.stack([f == 0 for f, _ in cells]), [p for _, p in cells])
    a, b = od.load_train(tmp_path / "a.mat"), od.load_train(tmp_path / "b.mat")
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically
    with pytest.raises(ValueError, match=r"paths\[0\]: a step is not one of the 8 moves"):
        od.write_train(tmp_path / "c.mat", (FREE == 0)[None], [[(1, 1), (3, 3)]])
    with pytest.raises(ValueError, match=r"paths\[0\]: .* a cell is blocked"):
        od.write_train(tmp_path / "c.mat", (FREE == 0)[None], [[(1, 2), (1, 3)]])
    with pytest.raises(ValueError, match=r"paths\[0\]: expected \[L \+ 1 >= 2, 2\]"):
        od.write_train(tmp_path / "c.mat", (FREE == 0)[None], [[(1, 1)]])
    with pytest.raises(ValueError, match="one per map"):
        od.write_train(tmp_path / "c.mat", (FREE == 0)[None], [[(1, 1), (2, 2)]] * 2)
    assert not (tmp_path / "c.mat").exists()


def test_bfs_compiles_once_per_grid_size(tmp_path):
    _write_test(tmp_path / "a.mat", [[(2, 2), (3, 3)]])
    _write_test(tmp_path / "b.mat", [[(2, 2), (3, 3)], [(4, 4), (3, 3)], [(4, 2), (3, 3)]])
    od.load_test(tmp_path / "a.mat")
    before = bfs._goal_maps_chunk._cache_size()
    od.load_test(tmp_path / "b.mat")
    _write_train(tmp_path / "c.mat", [(FREE, (3, 3), [((1, 1), 6), ((2, 2), 6)])])
    od.load_train(tmp_path / "c.mat")
    assert bfs._goal_maps_chunk._cache_size() == before  # fixed chunk shape: no retrace


def test_non_optimal_labels_counts_labels_outside_optimal():
    optimal = jnp.array([[True] + [False] * 7, [False, True] + [False] * 6, [True] * 8])
    ds = Dataset(*(jnp.zeros(1) for _ in range(7)), jnp.array([0, 0, 5]), optimal, jnp.ones(3))
    assert od.non_optimal_labels(ds) == 1


# ------------------------------------------- training files (of the shipped test demonstrations)


def test_train_shapes_and_dtypes(train):
    n, ds = train
    assert ds.obstacles.dtype == jnp.bool_ and ds.obstacles.shape[1:] == (n, n)
    for name in ("pair_map", "length", "sample_pair", "label", "distance"):
        assert getattr(ds, name).dtype == jnp.int32, name
    assert ds.start.shape == ds.goal.shape == (ds.num_pairs, 2)
    assert ds.position.shape == (ds.num_samples, 2) and ds.optimal.shape == (ds.num_samples, 8)
    assert ds.optimal.dtype == jnp.bool_
    # Every map has a wall ring; the samples (one per state) are many more than the pairs.
    obs = np.asarray(ds.obstacles)
    assert obs[:, [0, -1], :].all() and obs[:, :, [0, -1]].all()
    assert ds.num_maps <= ds.num_pairs < ds.num_samples
    assert np.all(np.diff(np.asarray(ds.sample_pair)) >= 0)
    assert int(ds.distance.min()) >= 1 and int(ds.length.min()) >= 1
    np.testing.assert_array_equal(ds.length, np.bincount(np.asarray(ds.sample_pair)))
    assert np.all(np.diff(np.asarray(ds.pair_map)) >= 0)
    assert (od.bfs_length(ds) <= np.asarray(ds.length)).all()


def test_train_passes_the_dataset_io_checks(tmp_path, train_dir):
    ds = _train(train_dir, 8)
    dataset_io.save_dataset(tmp_path / "d.npz", ds, labels="demonstration")
    back = dataset_io.load_dataset(tmp_path / "d.npz")  # the content checks included
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name), err_msg=name)


def _pack(rows01: np.ndarray) -> np.ndarray:
    """[N, cells] of 0/1 -> uint64[ceil(cells / 64), N]: exact keys for np.lexsort."""
    bits = np.packbits(rows01.astype(np.uint8), axis=1)
    bits = np.pad(bits, ((0, 0), (0, -bits.shape[1] % 8)))
    return np.ascontiguousarray(bits).view(np.uint64).T


def test_train_matches_the_raw_file(train, train_dir):
    """The loader against a direct read (C order, 0-based, 1 = free, goal = the 10 in value_data):
    the same multiset of (map, goal, state, label) rows (the loader sorts pairs by map)."""
    n, ds = train
    raw = scipy.io.loadmat(train_dir / f"gridworld_{n}.mat")
    raw_rows = np.stack(
        [
            *_pack(raw["im_data"]),
            raw["value_data"].argmax(1),
            *raw["state_xy_data"].T.astype(np.int64),
            raw["label_data"][:, 0],
        ]
    )
    sp, pm = np.asarray(ds.sample_pair), np.asarray(ds.pair_map)
    maps = _pack((~np.asarray(ds.obstacles)).reshape(ds.num_maps, -1))
    goal = np.asarray(ds.goal)[sp]
    ds_rows = np.stack(
        [*maps[:, pm[sp]], goal[:, 0] * n + goal[:, 1], *np.asarray(ds.position).T, ds.label]
    )
    assert ds_rows.shape == raw_rows.shape
    np.testing.assert_array_equal(
        raw_rows[:, np.lexsort(raw_rows)], ds_rows[:, np.lexsort(ds_rows)]
    )


def test_train_paths_chain_to_the_goal(train):
    """Each pair's rows are one path: each labelled move (our step()) reaches the next row, the last
    reaches the goal, and no move is blocked."""
    _, ds = train
    pairs = _rows(ds.num_pairs, 300)
    sp = np.asarray(ds.sample_pair)
    rows = np.nonzero(np.isin(sp, pairs))[0]
    obs = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)[sp[rows]]]
    new, blocked = _step(obs, np.asarray(ds.position)[rows], np.asarray(ds.label)[rows])
    assert not bool(blocked.any())
    pair = sp[rows]
    last = np.r_[pair[1:] != pair[:-1], True]
    following = np.r_[np.asarray(ds.position)[rows[1:]], [[0, 0]]]
    target = np.where(last[:, None], np.asarray(ds.goal)[pair], following)
    np.testing.assert_array_equal(new, target)
    np.testing.assert_array_equal(ds.start[pairs], ds.position[rows[np.r_[True, last[:-1]]]])


def test_train_labels_move_closer_under_our_bfs(train):
    """On a subsample, against the deque BFS: ``distance``/``optimal``/bfs_length are right, and the
    labelled move lowers the BFS distance, except for the few labels the sqrt(2) expert chose
    that are not unit-cost optimal (README: about 0.1-0.2%)."""
    _, ds = train
    rows = _rows(ds.num_samples, 400, seed=1)
    sp, pm = np.asarray(ds.sample_pair), np.asarray(ds.pair_map)
    closer, non_optimal = [], []
    bfs_len = od.bfs_length(ds)
    for i in rows:
        p = sp[i]
        obs, pos, lab = (
            np.asarray(ds.obstacles[pm[p]]),
            np.asarray(ds.position[i]),
            int(ds.label[i]),
        )
        dist = bfs.numpy_bfs(obs, np.asarray(ds.goal[p]))
        assert int(ds.distance[i]) == dist[pos[0], pos[1]]
        start = np.asarray(ds.start[p])
        assert bfs_len[p] == dist[start[0], start[1]]
        nxt = np.clip(pos + MOVES, 0, obs.shape[0] - 1)
        legal = ((pos + MOVES >= 0) & (pos + MOVES < obs.shape[0])).all(1) & ~obs[
            nxt[:, 0], nxt[:, 1]
        ]
        expect = legal & (dist[nxt[:, 0], nxt[:, 1]] == dist[pos[0], pos[1]] - 1)
        np.testing.assert_array_equal(ds.optimal[i], expect)
        assert legal[lab], "the labelled move enters an obstacle"
        closer.append(dist[nxt[lab, 0], nxt[lab, 1]] < dist[pos[0], pos[1]])
        non_optimal.append(not expect[lab])
    closer, non_optimal = np.array(closer), np.array(non_optimal)
    np.testing.assert_array_equal(closer, ~non_optimal)
    assert non_optimal.mean() < 0.01
    frac = od.non_optimal_labels(ds) / ds.num_samples
    assert 0 < frac < 0.005


def test_train_labels_are_optimal_for_the_sqrt2_expert(train):
    """Every label (on a subsample of paths) is optimal under diagonal cost sqrt(2) with corners
    cut: the original expert, so the move order and coordinates are read right."""
    _, ds = train
    pairs = _rows(ds.num_pairs, 60, seed=2)
    sp, pm = np.asarray(ds.sample_pair), np.asarray(ds.pair_map)
    for p in pairs:
        obs, goal = np.asarray(ds.obstacles[pm[p]]), np.asarray(ds.goal[p])
        d = _sqrt2_dijkstra(obs, goal)
        rows = np.nonzero(sp == p)[0]
        pos, lab = np.asarray(ds.position)[rows], np.asarray(ds.label)[rows]
        nxt = pos + MOVES[lab]
        gap = d[pos[:, 0], pos[:, 1]] - SQRT2_COST[lab] - d[nxt[:, 0], nxt[:, 1]]
        np.testing.assert_allclose(gap, 0, atol=1e-9)


# ---------------------------------------------------------------- the shipped test files


def test_test_set_shapes_and_dtypes(test_set):
    n, ts = test_set
    assert ts.num_instances == 1000 and ts.obstacles.shape == (1000, n, n)
    assert ts.obstacles.dtype == jnp.bool_
    for name in ("start", "goal", "demo_length", "demo_path", "bfs_length"):
        assert getattr(ts, name).dtype == jnp.int32, name
    assert ts.demo_path.shape == (1000, int(ts.demo_length.max()) + 1, 2)


def test_demonstrations_are_legal_paths_to_the_goal(test_set):
    """Every demo starts and ends on free cells, ends at the goal, and each step is one of our 8
    moves, legal under our step()."""
    n, ts = test_set
    obs, path, length, goal = (
        np.asarray(x) for x in (ts.obstacles, ts.demo_path, ts.demo_length, ts.goal)
    )
    rows = np.arange(len(obs))
    np.testing.assert_array_equal(path[:, 0], ts.start)
    np.testing.assert_array_equal(path[rows, length], goal)
    assert not obs[rows, path[:, 0, 0], path[:, 0, 1]].any()
    assert not obs[rows, goal[:, 0], goal[:, 1]].any()
    i, t = np.nonzero(np.arange(path.shape[1] - 1)[None] < length[:, None])
    delta = path[i, t + 1] - path[i, t]
    match = (delta[:, None, :] == MOVES[None]).all(-1)
    assert (match.sum(1) == 1).all(), "a step that is not one of the 8 moves"
    new, blocked = _step(obs[i], path[i, t], match.argmax(1))
    assert not bool(blocked.any())
    np.testing.assert_array_equal(new, path[i, t + 1])
    # Padding repeats the goal.
    pad = np.arange(path.shape[1])[None] > length[:, None]
    assert np.where(pad[..., None], path == goal[:, None], True).all()


def test_test_set_matches_the_raw_file_and_bfs(test_set):
    """Against a direct read (Fortran order, 1-based) and the deque BFS on a subsample."""
    n, ts = test_set
    raw = scipy.io.loadmat(of.PACKAGE_DATA_DIR / f"gridworld_{n}_test.mat")
    for i in _rows(1000, 20, seed=3):
        im = raw["all_im_data"][i].reshape(n, n, order="F")
        np.testing.assert_array_equal(ts.obstacles[i], im == 0)
        p = raw["all_states_xy"][i, 0].astype(int) - 1
        np.testing.assert_array_equal(ts.demo_path[i, : len(p)], p)
        goal = np.unravel_index(np.argmax(raw["all_value_data"][i]), (n, n), order="F")
        np.testing.assert_array_equal(ts.goal[i], goal)
        d = bfs.numpy_bfs(im == 0, goal)
        assert int(ts.bfs_length[i]) == d[p[0, 0], p[0, 1]] <= int(ts.demo_length[i])
    assert (ts.bfs_length <= ts.demo_length).all() and (ts.bfs_length >= 1).all()


def test_first_8x8_instance_regression():
    ts = _test(8)
    np.testing.assert_array_equal(ts.start[0], [2, 5])
    np.testing.assert_array_equal(ts.goal[0], [6, 1])
    assert int(ts.demo_length[0]) == 5


def test_overlap_8x8_against_raw_files(train_dir):
    ds, ts = _train(train_dir, 8), _test(8)
    got = od.overlap(ds, ts)
    tr = scipy.io.loadmat(train_dir / "gridworld_8.mat")
    te = scipy.io.loadmat(of.PACKAGE_DATA_DIR / "gridworld_8_test.mat")
    test_maps = [m.reshape(8, 8, order="F").reshape(-1) for m in te["all_im_data"]]
    train_maps = {m.tobytes() for m in tr["im_data"]}
    train_map_goal = {
        m.tobytes() + v.tobytes() for m, v in zip(tr["im_data"], tr["value_data"], strict=True)
    }
    test_goal = [
        np.clip(v.reshape(8, 8, order="F").reshape(-1), 0, None).astype(np.uint8)
        for v in te["all_value_data"]
    ]
    assert got.maps == sum(m.tobytes() in train_maps for m in test_maps)
    assert got.map_goal == sum(
        m.tobytes() + g.tobytes() in train_map_goal
        for m, g in zip(test_maps, test_goal, strict=True)
    )
    # By construction (_derived_train_file): instances 0, 1, 2 mod 7 keep their map, 0 and 2 (of
    # more than one move) their goal, 0 its start too (and test maps recur: 813 distinct of 1000).
    k, multi = np.arange(1000) % 7, np.asarray(ts.demo_length) > 1
    assert got.maps >= (k < 3).sum()
    assert got.map_goal >= ((k == 0) | ((k == 2) & multi)).sum()
    assert got.map_start_goal >= (k == 0).sum()
    # The same problem: some training pair has this map, start and goal.
    starts, goals, pmaps = (np.asarray(x) for x in (ds.start, ds.goal, ds.pair_map))
    map_index = {m.tobytes(): k for k, m in enumerate(np.asarray(ds.obstacles))}
    same = 0
    for i, m in enumerate(np.asarray(ts.obstacles)):
        if m.tobytes() not in map_index:
            continue
        hit = pmaps == map_index[m.tobytes()]
        hit &= (starts == np.asarray(ts.start[i])).all(1) & (goals == np.asarray(ts.goal[i])).all(1)
        same += bool(hit.any())
    assert got.map_start_goal == same
    assert 0 < got.map_start_goal < got.map_goal < got.maps


# ---------------------------------------------------------------- bad input


def test_data_dir_resolution(monkeypatch, tmp_path):
    repo = Path(od.__file__).resolve().parents[2]
    assert (
        of.SHARED_DATA_DIR == of.DEFAULT_DATA_DIR == repo.parent / "shared" / "data" / "vin_tamar"
    )
    assert of.PACKAGE_DATA_DIR == repo / "vin_jax" / "data" / "vin_original"
    monkeypatch.delenv(of.ENV_VAR, raising=False)
    assert of.resolve_data_dir() == of.SHARED_DATA_DIR
    monkeypatch.setenv(of.ENV_VAR, str(tmp_path))
    assert of.resolve_data_dir() == tmp_path
    assert of.resolve_data_dir("/x") == Path("/x")
    # Test files: the env folder if it holds the file, else the shipped copy.
    assert of.file_path(8, "test") == of.PACKAGE_DATA_DIR / "gridworld_8_test.mat"
    assert od.load_test(8).num_instances == 1000
    _write_test(tmp_path / "gridworld_8_test.mat", [[(2, 2), (3, 3)]])
    assert of.file_path(8, "test") == tmp_path / "gridworld_8_test.mat"
    with pytest.raises(ValueError, match="expected 8x8"):  # it is the one read
        od.load_test(8)
    # An explicit data_dir is the only folder looked in, and nothing is downloaded.
    empty = tmp_path / "empty"
    with pytest.raises(
        FileNotFoundError, match=r"gridworld_8\.mat: not found in .*empty \(data_dir was given"
    ):
        od.load_train(8, data_dir=empty)
    assert of.file_path(16, "train", empty) == empty / "gridworld_16.mat"
    with pytest.raises(FileNotFoundError, match="no such file"):
        od.load_test(tmp_path / "nope.mat")
    with pytest.raises(ValueError, match="split"):
        of.file_path(8, "valid")


@pytest.mark.parametrize("arg", [8.0, True, None, [8]])
def test_bad_path_or_size(arg):
    with pytest.raises(ValueError, match="path_or_size|size"):
        od.load_train(arg)


@pytest.mark.parametrize("fraction", [0.0, 0.05, 0.5, 0.99])
def test_truncated_file(tmp_path, fraction):
    src = (of.PACKAGE_DATA_DIR / "gridworld_8_test.mat").read_bytes()
    bad = tmp_path / "cut.mat"
    bad.write_bytes(src[: int(len(src) * fraction)])
    with pytest.raises(ValueError, match="truncated"):
        od.load_test(bad)


def test_header_only_file_names_the_missing_keys(tmp_path):
    _write_test(tmp_path / "t.mat", [[(2, 2), (3, 3)]])
    bad = tmp_path / "head.mat"
    bad.write_bytes((tmp_path / "t.mat").read_bytes()[:128])
    with pytest.raises(ValueError, match="missing key.*all_im_data"):
        od.load_test(bad)


def test_wrong_kind_of_file(tmp_path):
    _write_test(tmp_path / "t.mat", [[(2, 2), (3, 3)]])
    _write_train(tmp_path / "r.mat", [(FREE, (3, 3), [((2, 2), 6)])])
    with pytest.raises(ValueError, match="use load_test"):
        od.load_train(tmp_path / "t.mat")
    with pytest.raises(ValueError, match="use load_train"):
        od.load_test(tmp_path / "r.mat")
    (tmp_path / "text.mat").write_text("not a mat file" * 20)
    with pytest.raises(ValueError, match="cannot be read"):
        od.load_train(tmp_path / "text.mat")


def test_wrong_shapes_and_values(tmp_path):
    good = {
        "im_data": np.repeat(FREE.reshape(1, -1), 2, 0),
        "value_data": np.zeros((2, 25), np.uint8),
        "state_xy_data": np.array([[1, 1], [2, 2]], np.uint8),
        "label_data": np.array([[6], [6]], np.uint8),
    }
    good["value_data"][:, 3 * 5 + 3] = 10

    def check(match, **changes):
        scipy.io.savemat(tmp_path / "x.mat", {**good, **changes})
        with pytest.raises(ValueError, match=match):
            od.load_train(tmp_path / "x.mat")

    scipy.io.savemat(tmp_path / "x.mat", good)
    assert od.load_train(tmp_path / "x.mat").num_pairs == 1
    check(r"n\*n\), n >= 3", im_data=good["im_data"][:, :24], value_data=good["value_data"][:, :24])
    check("label_data: expected shape", label_data=np.array([[6, 6], [6, 6]], np.uint8))
    check("value_data: expected shape", value_data=good["value_data"][:1])
    check("label_data: expected moves", label_data=np.array([[6], [8]], np.uint8))
    check("value channel", value_data=np.zeros((2, 25), np.uint8))
    check("integer array", im_data=good["im_data"].astype(float))
    check("on an obstacle", state_xy_data=np.array([[1, 3], [2, 2]], np.uint8))
    # A label leading neither to the next row nor to the goal (as a wrong move order would).
    check("cannot be recovered", label_data=np.array([[6], [1]], np.uint8))


def test_size_mismatch(tmp_path):
    _write_test(tmp_path / "gridworld_16_test.mat", [[(2, 2), (3, 3)]])
    with pytest.raises(ValueError, match="expected 16x16"):
        od.load_test(16, data_dir=tmp_path)


def test_test_file_path_not_ending_at_goal(tmp_path):
    _write_test(tmp_path / "t.mat", [[(2, 2), (3, 3)]])
    raw = scipy.io.loadmat(tmp_path / "t.mat")
    raw["all_states_xy"][0, 0] = np.array([[3, 3], [2, 2]], np.uint8)
    scipy.io.savemat(tmp_path / "t.mat", {k: v for k, v in raw.items() if not k.startswith("_")})
    with pytest.raises(ValueError, match="not the goal"):
        od.load_test(tmp_path / "t.mat")
    raw["all_states_xy"][0, 0] = np.array([[3, 3]], np.uint8)
    scipy.io.savemat(tmp_path / "t.mat", {k: v for k, v in raw.items() if not k.startswith("_")})
    with pytest.raises(ValueError, match=">= 2 cells"):
        od.load_test(tmp_path / "t.mat")


def test_test_file_path_with_an_illegal_step_or_a_blocked_cell(tmp_path):
    _write_test(tmp_path / "t.mat", [[(2, 2), (2, 3), (3, 4), (4, 4)]])
    raw = scipy.io.loadmat(tmp_path / "t.mat")

    def load_with(cells):
        raw["all_states_xy"][0, 0] = np.array(cells, np.uint8)
        scipy.io.savemat(
            tmp_path / "t.mat", {k: v for k, v in raw.items() if not k.startswith("_")}
        )
        return od.load_test(tmp_path / "t.mat")

    assert load_with([(2, 2), (2, 3), (3, 4), (4, 4)]).demo_length.tolist() == [3]
    with pytest.raises(ValueError, match="step 0 goes from .* not one of the 8 moves"):
        load_with([(2, 2), (4, 4)])  # a jump of two cells
    with pytest.raises(ValueError, match="step 1 .* not one of the 8 moves"):
        load_with([(2, 2), (2, 3), (2, 3), (3, 4), (4, 4)])  # standing still is not a move
    with pytest.raises(ValueError, match=r"cell 1 \[1 3\] is an obstacle"):
        load_with([(2, 3), (2, 4), (3, 4), (4, 4)])  # 1-based (2, 4) is the blocked (1, 3)
