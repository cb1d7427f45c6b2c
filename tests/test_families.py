"""The structured map families (vin_jax.domains.families) and their datasets
(vin_jax.data.families): jit/vmap, determinism, borders, each family's defining property, and the
grid world's Dataset invariants."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.ndimage
from dataset_helpers import check_dataset

from vin_jax.core.moves import MOVES
from vin_jax.data import datasets, views
from vin_jax.data import families as family_data
from vin_jax.data import io as dataset_io
from vin_jax.domains import families as F
from vin_jax.domains.bfs import UNREACHABLE, numpy_bfs
from vin_jax.domains.gridworld import GridWorldConfig

CONFIGS = {
    "maze_dfs": F.MazeConfig(height=16, width=16, algorithm="dfs"),
    "maze_prim_ring": F.MazeConfig(height=15, width=13, algorithm="prim", wall_ring=True),
    "bug_trap": F.BugTrapConfig(height=16, width=16),
    "bug_trap_start_ring": F.BugTrapConfig(
        height=16, width=12, around="start", wall_ring=True, corner_cutting=False
    ),
    "forest": F.ForestConfig(height=16, width=16),
    "forest_ring": F.ForestConfig(height=16, width=16, wall_ring=True, min_density=0.2),
    "walls": F.WallsConfig(height=16, width=16),
    "walls_alternating_ring": F.WallsConfig(
        height=20,
        width=16,
        wall_ring=True,
        gap_layout="alternating",
        max_gaps=1,
        orientation="horizontal",
    ),  # fmt: skip
    "walls_shifting": F.WallsConfig(
        height=16, width=20, gap_layout="shifting", orientation="vertical"
    ),
    "mixture": F.MixtureConfig.of_size(16, 16),
}
KEYS = 48
DATA_CONFIGS = ["maze_dfs", "bug_trap", "forest_ring", "walls", "mixture"]  # all 16x16


@functools.cache
def _batch_fn(config):
    return jax.jit(jax.vmap(lambda k: F.generate(k, config)))


@functools.cache
def batch(config, n: int = KEYS, seed: int = 0) -> np.ndarray:
    return np.asarray(_batch_fn(config)(jax.random.split(jax.random.key(seed), n)))


@functools.cache
def family_dataset(config, seed: int = 5):
    """6 maps x 3 pairs (one jitted shape per config)."""
    return family_data.build_family_dataset(jax.random.key(seed), config, 6, 3)


def _free_components(free: np.ndarray) -> int:
    return scipy.ndimage.label(free)[1]  # 4-connectivity


def _border(o: np.ndarray) -> np.ndarray:
    return np.concatenate([o[..., 0, :], o[..., -1, :], o[..., :, 0], o[..., :, -1]], -1)


# ---------------------------------------------------------------------------------------------
# Every family.


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_jits_vmaps_and_is_deterministic_per_key(name):
    config = CONFIGS[name]
    maps = batch(config)  # jit(vmap(generate))
    assert maps.shape == (KEYS, config.height, config.width) and maps.dtype == np.bool_
    # The same key gives the same map, wherever it sits in the batch.
    keys = jax.random.split(jax.random.key(0), KEYS)[::-1]
    np.testing.assert_array_equal(np.asarray(_batch_fn(config)(keys)), maps[::-1])
    # Different keys, different maps (most distinct; few layouts with one gap per wall).
    assert len({m.tobytes() for m in maps}) >= KEYS // 2
    assert (~maps).any((1, 2)).all()


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_borders_as_the_grid_world(name):
    config = CONFIGS[name]
    border = _border(batch(config))
    if config.wall_ring:
        assert border.all()
    elif not isinstance(config, F.MazeConfig):  # mazes have walls on the border lines too
        assert not border.all(-1).any()  # no ring unless asked for


@pytest.mark.parametrize("name", DATA_CONFIGS)
def test_pairs_layout_is_the_generated_layout(name):
    # Map i of a dataset is generate_pairs(fold_in(key, i)), whose layout is
    # generate(split(fold_in(key, i))[0]) (no duplicate is dropped among these few maps).
    config = CONFIGS[name]
    ds = family_dataset(config)
    keys = jax.vmap(lambda i: jax.random.split(jax.random.fold_in(jax.random.key(5), i))[0])(
        np.arange(KEYS, dtype=np.uint32)
    )
    np.testing.assert_array_equal(ds.obstacles, np.asarray(_batch_fn(config)(keys))[:6])


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: F.MazeConfig(height=2, width=10), "height"),
        (lambda: F.MazeConfig(height=10, width=4, wall_ring=True), "width"),
        (lambda: F.MazeConfig(algorithm="kruskal"), "algorithm"),
        (lambda: F.BugTrapConfig(height=5, width=20), "height"),
        (lambda: F.BugTrapConfig(around="both"), "around"),
        (lambda: F.BugTrapConfig(min_span=3, max_span=2), "max_span"),
        (lambda: F.ForestConfig(min_density=0.4, max_density=0.2), "max_density"),
        (lambda: F.ForestConfig(max_density=0.95), "max_density"),
        (lambda: F.ForestConfig(height=1), "height"),
        (
            lambda: F.WallsConfig(height=6, width=20, max_walls=3, orientation="horizontal"),
            "max_walls",
        ),
        (lambda: F.WallsConfig(gap_layout="zigzag"), "gap_layout"),
        (lambda: F.WallsConfig(min_gaps=2, max_gaps=1), "max_gaps"),
        (lambda: F.MixtureConfig(()), "families"),
        (lambda: F.MixtureConfig((F.MazeConfig(), F.ForestConfig(height=16))), "families"),
        (lambda: F.MixtureConfig((F.MazeConfig(),), weights=(-1.0,)), "weights"),
    ],
)
def test_bad_configs_name_the_argument(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="config"):
        F.generate(jax.random.key(0), GridWorldConfig())
    with pytest.raises(ValueError, match="key"):
        F.generate(np.zeros(3), F.MazeConfig())
    with pytest.raises(ValueError, match="num_pairs"):
        F.generate_pairs(jax.random.key(0), F.MazeConfig(), 0)
    with pytest.raises(ValueError, match="config"):
        F.generate_maze(jax.random.key(0), F.ForestConfig())


# ---------------------------------------------------------------------------------------------
# Mazes.


@pytest.mark.parametrize(
    "config",
    [
        CONFIGS["maze_dfs"],
        CONFIGS["maze_prim_ring"],
        F.MazeConfig(height=8, width=9, algorithm="prim"),
        F.MazeConfig(height=32, width=32, wall_ring=True),
    ],
    ids=str,
)
def test_maze_is_a_spanning_tree_of_width_one_corridors(config):
    off = int(config.wall_ring)
    for o in batch(config)[:12]:
        free = ~o
        # One component: every free cell reaches every other.
        assert _free_components(free) == 1
        d = numpy_bfs(o, np.argwhere(free)[0], config.corner_cutting)
        assert (d[free] < UNREACHABLE).all()
        # Width-1 corridors: no 2x2 free block.
        assert not (free[:-1, :-1] & free[1:, :-1] & free[:-1, 1:] & free[1:, 1:]).any()
        # A tree: free cells - 1 == 4-connected adjacencies.
        adj = (free[:-1] & free[1:]).sum() + (free[:, :-1] & free[:, 1:]).sum()
        assert adj == free.sum() - 1
        # Every lattice cell is free (the maze spans the lattice).
        rows, cols = config.lattice
        assert free[off : off + 2 * rows : 2, off : off + 2 * cols : 2].all()


def test_maze_algorithms_differ_in_dead_ends():
    def dead_ends(config):
        free = ~batch(config)
        padded = np.pad(free, ((0, 0), (1, 1), (1, 1)))
        nbrs = padded[:, :-2, 1:-1].astype(int) + padded[:, 2:, 1:-1] + padded[:, 1:-1, :-2]
        nbrs = nbrs + padded[:, 1:-1, 2:]
        return ((nbrs == 1) & free).sum() / (len(free) * np.prod(config.lattice))

    # Per lattice cell: the backtracker's long corridors, Prim's many short dead ends.
    assert dead_ends(CONFIGS["maze_prim_ring"]) > 1.5 * dead_ends(CONFIGS["maze_dfs"])


# ---------------------------------------------------------------------------------------------
# Bug traps.


@pytest.mark.parametrize("name", ["bug_trap", "bug_trap_start_ring"])
def test_bug_trap_encloses_one_end_with_the_opening_away(name):
    config = CONFIGS[name]
    keys = jax.random.split(jax.random.key(2), KEYS)
    traps = jax.tree.map(np.asarray, jax.vmap(lambda k: F.sample_trap(k, config))(keys))
    assert set(traps.opening.tolist()) == {0, 1, 2, 3}  # every side opens
    # Map i of the dataset is generate_pairs(fold_in(key, i)), its trap from split(that)[0].
    ds = family_dataset(config)  # no duplicates among its 6 maps: map i is candidate i
    map_keys = jax.vmap(lambda i: jax.random.split(jax.random.fold_in(jax.random.key(5), i))[0])(
        np.arange(KEYS, dtype=np.uint32)
    )
    map_traps = jax.tree.map(np.asarray, jax.vmap(lambda k: F.sample_trap(k, config))(map_keys))
    for p in range(ds.num_pairs):
        i = int(ds.pair_map[p])
        t, l_, b, r, opening = (
            int(getattr(map_traps, f)[i]) for f in ("top", "left", "bottom", "right", "opening")
        )
        o = ds.obstacles[i]
        # The U: the box's outline less the inner cells of the opening side, nothing else.
        u = np.zeros_like(o)
        u[t, l_ : r + 1] = u[b, l_ : r + 1] = u[t : b + 1, l_] = u[t : b + 1, r] = True
        side = {0: (t, slice(l_ + 1, r)), 1: (b, slice(l_ + 1, r)),
                2: (slice(t + 1, b), r), 3: (slice(t + 1, b), l_)}[opening]  # fmt: skip
        u[side] = False
        if config.wall_ring:
            u[0, :] = u[-1, :] = u[:, 0] = u[:, -1] = True
        np.testing.assert_array_equal(o, u)
        s, g = ds.start[p], ds.goal[p]
        trapped, outer = (g, s) if config.around == "goal" else (s, g)
        assert t <= trapped[0] <= b and l_ <= trapped[1] <= r and not o[tuple(trapped)]
        # The other end is behind the base, the side opposite the opening.
        dr, dc = MOVES[opening]
        if dr:
            assert l_ <= outer[1] <= r and (outer[0] - (t if dr > 0 else b)) * dr < 0
        else:
            assert t <= outer[0] <= b and (outer[1] - (l_ if dc > 0 else r)) * dc < 0
        # Reachable (the dataset's length is the BFS distance), and longer than straight.
        d = numpy_bfs(o, g, config.corner_cutting)[tuple(s)]
        assert ds.length[p] == d < UNREACHABLE
        assert d >= np.abs(s - g).max() + 2


# ---------------------------------------------------------------------------------------------
# Walls.


@pytest.mark.parametrize("name", ["walls", "walls_alternating_ring", "walls_shifting"])
def test_walls_are_blocked_except_their_gaps(name):
    config = CONFIGS[name]
    keys = jax.random.split(jax.random.key(0), KEYS)
    walls = jax.tree.map(np.asarray, jax.vmap(lambda k: F.sample_walls(k, config))(keys))
    maps = batch(config)
    off = int(config.wall_ring)
    h, w = config.height, config.width
    orientations = set()
    for i, o in enumerate(maps):
        vertical = bool(walls.vertical[i])
        orientations.add(vertical)
        grid = o.T if vertical else o  # walls as rows
        expect = np.zeros_like(grid)
        n = int(walls.active[i].sum())
        assert config.min_walls <= n <= config.max_walls
        assert walls.active[i][:n].all()
        along = slice(off, (h if vertical else w) - off)
        positions = walls.position[i][:n]
        assert (np.diff(positions) >= 2).all() and positions.min() > off
        assert positions.max() < grid.shape[0] - 1 - off
        for pos, gap in zip(positions, walls.gap[i][:n], strict=True):
            line = grid[pos, along]
            np.testing.assert_array_equal(line, ~gap[along])  # blocked except the gaps
            runs = np.diff(np.concatenate([[0], gap[along].astype(int), [0]]))
            assert 1 <= (runs == 1).sum() <= config.max_gaps
            expect[pos, along] = ~gap[along]
        if config.wall_ring:
            expect[[0, -1], :] = True
            expect[:, [0, -1]] = True
        np.testing.assert_array_equal(grid, expect)  # nothing else is blocked
        assert _free_components(~o) == 1
        if config.gap_layout == "alternating":
            first = [np.flatnonzero(g[along])[0] for g in walls.gap[i][:n]]
            last = (h if vertical else w) - 2 * off - config.gap_width
            assert set(first) <= {0, last}
            assert all(a != b for a, b in zip(first, first[1:], strict=False))
    if config.orientation == "any":
        assert orientations == {False, True}
    else:
        assert orientations == {config.orientation == "vertical"}


# ---------------------------------------------------------------------------------------------
# Forests.


@pytest.mark.parametrize("name", ["forest", "forest_ring"])
def test_forest_obstacle_fraction_is_in_the_configured_range(name):
    config = CONFIGS[name]
    maps = batch(config)
    off = int(config.wall_ring)
    inner = maps[:, off : config.height - off, off : config.width - off]
    density = inner.mean((1, 2))
    assert density.min() >= config.min_density - 1e-9
    assert density.max() <= config.max_density + 1e-9
    span = config.max_density - config.min_density
    assert density.min() < config.min_density + 0.3 * span  # spread over the range
    assert density.max() > config.max_density - 0.3 * span
    # Trees, not scattered cells: most obstacles have an obstacle 4-neighbour.
    o = inner
    pad = np.pad(o, ((0, 0), (1, 1), (1, 1)))
    nbr = pad[:, :-2, 1:-1] | pad[:, 2:, 1:-1] | pad[:, 1:-1, :-2] | pad[:, 1:-1, 2:]
    assert (nbr & o).sum() > 0.6 * o.sum()


def test_forest_density_can_be_pinned():
    config = F.ForestConfig(height=20, width=20, min_density=0.25, max_density=0.25)
    np.testing.assert_array_equal(batch(config).sum((1, 2)), 100)


# ---------------------------------------------------------------------------------------------
# Mixtures.


def test_mixture_draws_every_family_and_their_maps():
    config = CONFIGS["mixture"]
    keys = jax.random.split(jax.random.key(0), KEYS)
    idx = np.asarray(jax.vmap(lambda k: F.family_index(k, config))(keys))
    assert set(idx.tolist()) == set(range(len(config.families)))
    maps = batch(config)
    member_keys = jax.vmap(lambda k: jax.random.split(k)[1])(keys)
    for j, member in enumerate(config.families):
        assert member in CONFIGS.values()  # its jitted generator is compiled already
        expect = np.asarray(_batch_fn(member)(member_keys))
        np.testing.assert_array_equal(maps[idx == j], expect[idx == j])


def test_mixture_weights():
    base = CONFIGS["mixture"]
    only_walls = dataclasses.replace(base, weights=(0, 0, 0, 1))
    skewed = dataclasses.replace(base, weights=(3, 1, 0, 0))
    for config in (only_walls, skewed):
        with pytest.raises(ValueError, match="weights"):
            dataclasses.replace(config, weights=config.weights[:3])

    @jax.jit
    @jax.vmap
    def draw(i):
        k = jax.random.fold_in(jax.random.key(1), i)
        return jnp.stack([F.family_index(k, c) for c in (only_walls, skewed)])

    idx = np.asarray(draw(np.arange(400)))
    assert (idx[:, 0] == 3).all()
    assert set(idx[:, 1].tolist()) == {0, 1} and 0.68 < (idx[:, 1] == 0).mean() < 0.82


# ---------------------------------------------------------------------------------------------
# Datasets.


@pytest.mark.parametrize("name", DATA_CONFIGS)
def test_family_datasets_pass_the_dataset_invariants(name, tmp_path):
    config = CONFIGS[name]
    ds = family_dataset(config)
    check_dataset(ds, 6, 3, (config.height, config.width), config.corner_cutting)
    assert len({datasets.layout_key(o) for o in ds.obstacles}) == 6  # distinct layouts
    # The on-disk format's checks, and the training views, accept it.
    dataset_io.save_dataset(tmp_path / "d.npz", ds, corner_cutting=config.corner_cutting)
    back = dataset_io.load_dataset(tmp_path / "d.npz")  # the content checks included
    for f in datasets.FIELDS:
        np.testing.assert_array_equal(getattr(back, f), getattr(ds, f))
    positions, labels, optimal, mask = views.pair_paths(ds)
    assert mask.sum() == ds.num_samples


def test_family_dataset_is_deterministic_and_independent_of_the_chunk():
    config = CONFIGS["walls"]
    a = family_data.build_family_dataset(jax.random.key(5), config, 6, 3, chunk_maps=4)
    b = family_dataset(config)  # the same key, chunks of 6 maps
    c = family_dataset(config, seed=6)
    for f in datasets.FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(b.obstacles, c.obstacles)


def test_family_splits_share_no_layout():
    config = F.WallsConfig(height=8, width=8, max_walls=1, max_gaps=1, orientation="horizontal")
    splits = family_data.build_family_splits(config, 6, 6, pairs_per_map=2, seed=0)
    train = {datasets.layout_key(o) for o in splits.train.obstacles}
    test = {datasets.layout_key(o) for o in splits.test.obstacles}
    assert len(train) == 6 and len(test) == 6 and not train & test
    assert splits.dropped_train + splits.dropped_test > 0  # few layouts: duplicates were skipped


def test_dataset_from_given_obstacles():
    maps = batch(CONFIGS["forest"])[:8]
    ds = family_data.dataset_from_obstacles(jax.random.key(0), maps, 3)
    check_dataset(ds, 8, 3, maps.shape[1:], True)
    np.testing.assert_array_equal(ds.obstacles, maps)  # unchanged: every map has a pair


def test_dataset_from_pairs_rejects_bad_pairs():
    o = np.zeros((1, 8, 8), bool)
    o[:, 3, :] = True  # cuts the map in two
    pm = np.zeros(1, np.int32)
    with pytest.raises(ValueError, match="start"):
        family_data.dataset_from_pairs(o, pm, np.array([[0, 0]]), np.array([[7, 7]]))
    with pytest.raises(ValueError, match="start"):
        family_data.dataset_from_pairs(o, pm, np.array([[0, 0]]), np.array([[0, 0]]))
    with pytest.raises(ValueError, match="goal"):
        family_data.dataset_from_pairs(o, pm, np.array([[0, 0]]), np.array([[3, 3]]))
    with pytest.raises(ValueError, match="pair_map"):
        family_data.dataset_from_pairs(o, np.array([1]), np.array([[0, 0]]), np.array([[1, 1]]))
    with pytest.raises(ValueError, match="obstacles"):
        family_data.dataset_from_pairs(o.astype(int), pm, np.array([[0, 0]]), np.array([[1, 1]]))


def test_component_pairs_are_the_grid_worlds_pairs():
    from vin_jax.domains import gridworld

    maps = batch(CONFIGS["forest"]).copy()
    maps[0] = True
    maps[0, 3, 5] = maps[0, 7, 7] = False  # no legal move: the fallback clears a cell
    keys = jax.random.split(jax.random.key(4), KEYS)

    @jax.jit
    def both(k, o):
        return [
            (F.sample_component_pair(k, o, cc), gridworld.sample_pair(k, o, cc))
            for cc in (True, False)
        ]

    for ours, theirs in jax.vmap(both)(keys, maps):
        for a, b in zip(ours, theirs, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_generate_map_is_one_reachable_pair():
    config = CONFIGS["walls"]
    keys = jax.random.split(jax.random.key(9), KEYS)
    maps = jax.tree.map(np.asarray, jax.jit(jax.vmap(lambda k: F.generate_map(k, config)))(keys))
    assert maps.start.shape == (KEYS, 2) and maps.goal.shape == (KEYS, 2)
    for o, s, g in zip(maps.obstacles, maps.start, maps.goal, strict=True):
        assert 0 < numpy_bfs(o, g)[tuple(s)] < UNREACHABLE
