"""The grid-world generator and observations (vin_jax.domains.gridworld)."""

import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.domains import bfs, gridworld, prng
from vin_jax.domains.bfs import UNREACHABLE, numpy_bfs
from vin_jax.domains.gridworld import GridWorldConfig

PAPER = GridWorldConfig()  # 20 x 20, 0-50 obstacles


@functools.cache
def batch_generate(config):
    return jax.jit(jax.vmap(lambda k: gridworld.generate(k, config)))


jit_generate_obstacles = jax.jit(gridworld.generate_obstacles, static_argnums=1)
jit_sample_pair = jax.jit(gridworld.sample_pair, static_argnums=2)


@pytest.fixture(scope="module")
def paper_maps():
    return batch_generate(PAPER)(jax.random.split(jax.random.key(0), 3000))


def _check_pairs(obstacles, start, goal, corner_cutting, max_obstacles):
    obstacles, start, goal = (np.asarray(x) for x in (obstacles, start, goal))
    counts = obstacles.sum((1, 2))
    assert counts.min() >= 0 and counts.max() <= max_obstacles
    assert (start != goal).any(-1).all()
    n = len(obstacles)
    assert not obstacles[np.arange(n), start[:, 0], start[:, 1]].any()
    assert not obstacles[np.arange(n), goal[:, 0], goal[:, 1]].any()
    for i in range(n):
        d = numpy_bfs(obstacles[i], goal[i], corner_cutting)
        assert 0 < d[tuple(start[i])] < UNREACHABLE


def test_paper_generator_properties(paper_maps):
    m = paper_maps
    assert m.obstacles.shape == (3000, 20, 20) and m.obstacles.dtype == jnp.bool_
    assert m.start.dtype == jnp.int32 and m.goal.dtype == jnp.int32
    _check_pairs(m.obstacles[:400], m.start[:400], m.goal[:400], True, 50)
    counts = np.asarray(m.obstacles).sum((1, 2))
    assert counts.max() <= 50
    # Uniform in [0, 50]: every count occurs (P(miss) ~ 51 e^-59), the mean is near 25.
    assert set(counts.tolist()) == set(range(51))
    assert abs(counts.mean() - 25) < 1.0


def test_generate_obstacles_is_the_generator_layout(paper_maps):
    # generate = generate_obstacles + sample_pair (which leaves a normal layout unchanged).
    key = jax.random.split(jax.random.key(0), 3000)[17]
    k_obs, k_pair = jax.random.split(key)
    obs = jit_generate_obstacles(k_obs, PAPER)
    np.testing.assert_array_equal(obs, paper_maps.obstacles[17])
    obs2, start, goal = jit_sample_pair(k_pair, obs, True)
    np.testing.assert_array_equal(obs2, obs)
    np.testing.assert_array_equal(start, paper_maps.start[17])
    np.testing.assert_array_equal(goal, paper_maps.goal[17])


def test_deterministic_and_keys_differ(paper_maps):
    again = batch_generate(PAPER)(jax.random.split(jax.random.key(0), 3000))
    for f in ("obstacles", "start", "goal"):
        np.testing.assert_array_equal(getattr(again, f), getattr(paper_maps, f))
    flat = np.asarray(paper_maps.obstacles).reshape(3000, -1)
    distinct = len({row.tobytes() for row in np.packbits(flat, axis=1)})
    # Only layouts with very few obstacles can coincide (the empty layout has probability 1/51).
    assert distinct > 2900
    pairs = {
        tuple(np.r_[s, g])
        for s, g in zip(np.asarray(paper_maps.start), np.asarray(paper_maps.goal), strict=True)
    }
    assert len(pairs) > 2000


def test_sample_pair_with_distance_is_the_bfs(paper_maps):
    keys = jax.random.split(jax.random.key(1), 100)
    f = jax.jit(jax.vmap(gridworld.sample_pair_with_distance))
    obs, start, goal, dist = f(keys, paper_maps.obstacles[:100])
    for i in range(100):
        np.testing.assert_array_equal(dist[i], numpy_bfs(np.asarray(obs[i]), np.asarray(goal[i])))
    np.testing.assert_array_equal(obs, paper_maps.obstacles[:100])


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_pair_distribution_on_empty_grid(corner_cutting):
    # Goal uniform over the 9 cells, start uniform over the other 8.
    keys = jax.random.split(jax.random.key(2), 7200)
    empty = jnp.zeros((3, 3), bool)
    f = jax.jit(jax.vmap(lambda k: gridworld.sample_pair(k, empty, corner_cutting)))
    _, start, goal = (np.asarray(x) for x in f(keys))
    g = np.bincount(goal[:, 0] * 3 + goal[:, 1], minlength=9)
    assert g.min() > 650 and g.max() < 950  # 800 expected, sd ~27
    same = np.zeros((9, 9), int)
    np.add.at(same, (goal[:, 0] * 3 + goal[:, 1], start[:, 0] * 3 + start[:, 1]), 1)
    assert np.diag(same).sum() == 0
    off = same[~np.eye(9, dtype=bool)]
    assert off.min() > 50 and off.max() < 160  # 100 expected, sd ~10


@pytest.mark.parametrize("corner_cutting", [True, False])
@pytest.mark.parametrize("shape", [(2, 2), (3, 3)])
def test_tiny_nearly_full_grid_still_gives_a_pair(shape, corner_cutting):
    h, w = shape
    cfg = GridWorldConfig(height=h, width=w, max_obstacles=h * w - 2, corner_cutting=corner_cutting)
    keys = jax.random.split(jax.random.key(3), 400)
    maps = batch_generate(cfg)(keys)
    _check_pairs(maps.obstacles, maps.start, maps.goal, corner_cutting, h * w - 2)
    counts = np.asarray(maps.obstacles).sum((1, 2))
    assert (counts == h * w - 2).any()  # the fullest layouts occur (and are fixed when needed)


def test_fallback_clears_a_cell_only_when_needed():
    # Two free cells on a diagonal: no legal move without corner cutting.
    obstacles = jnp.array([[False, True], [True, False]])
    fixed, start, goal = jit_sample_pair(jax.random.key(0), obstacles, False)
    assert int(np.asarray(fixed).sum()) == 1
    d = numpy_bfs(np.asarray(fixed), np.asarray(goal), False)
    assert d[tuple(np.asarray(start))] == 1
    same, _, _ = jit_sample_pair(jax.random.key(0), obstacles, True)
    np.testing.assert_array_equal(same, obstacles)


def test_config_validation():
    for kwargs, field in (
        (dict(height=1), "height"),
        (dict(width=0), "width"),
        (dict(height=20.0), "height"),
        (dict(width="20"), "width"),
        (dict(max_obstacles=399), "max_obstacles"),
        (dict(max_obstacles=-1), "max_obstacles"),
        (dict(max_obstacles=5.0), "max_obstacles"),
        (dict(corner_cutting=1), "corner_cutting"),
    ):
        with pytest.raises(ValueError, match=f"^{field}: expected"):
            GridWorldConfig(**kwargs)
    assert GridWorldConfig(height=2, width=2, max_obstacles=2).max_obstacles == 2


def test_input_validation():
    key = jax.random.key(0)
    with pytest.raises(ValueError, match="key"):
        gridworld.generate(0, PAPER)
    with pytest.raises(ValueError, match="key"):
        gridworld.sample_pair(np.zeros(2, np.uint32), jnp.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="obstacles: expected dtype bool"):
        gridworld.sample_pair(key, jnp.zeros((4, 4), jnp.float32))
    with pytest.raises(ValueError, match="obstacles: expected shape \\[H, W\\]"):
        gridworld.sample_pair(key, jnp.zeros((2, 4, 4), bool))
    obstacles = jnp.zeros((4, 4), bool).at[2, 3].set(True)
    with pytest.raises(ValueError, match="goal: .* on an obstacle"):
        bfs.distance_map(obstacles, jnp.array([2, 3]))
    with pytest.raises(ValueError, match="position"):
        gridworld.observation(obstacles, jnp.array([0, 0, 0]), jnp.array([1, 1]))
    with pytest.raises(ValueError, match="goal"):
        gridworld.observation(obstacles, jnp.array([0, 0]), jnp.array([1]))
    with pytest.raises(ValueError, match="obstacles: expected dtype bool"):
        gridworld.observation(obstacles.astype(jnp.float32), jnp.array([0, 0]), jnp.array([1, 1]))
    as_int = gridworld.observation(
        obstacles.astype(jnp.int32), jnp.array([0, 0]), jnp.array([1, 1])
    )
    np.testing.assert_array_equal(  # 0/1 maps are maps
        as_int, gridworld.observation(obstacles, jnp.array([0, 0]), jnp.array([1, 1]))
    )


def test_observation():
    obstacles = jnp.zeros((4, 5), bool).at[2, 3].set(True)
    pos, goal = jnp.array([0, 1]), jnp.array([3, 4])
    obs = np.asarray(gridworld.observation(obstacles, pos, goal))
    assert obs.shape == (4, 5, 3) and obs.dtype == np.float32
    assert gridworld.CHANNELS == ("agent", "goal", "obstacles")
    expect = np.zeros((4, 5, 3), np.float32)
    expect[0, 1, 0] = expect[3, 4, 1] = expect[2, 3, 2] = 1
    np.testing.assert_array_equal(obs, expect)
    two = gridworld.observation(obstacles, pos, goal, include_agent=False, dtype=jnp.bfloat16)
    assert two.shape == (4, 5, 2) and two.dtype == jnp.bfloat16
    np.testing.assert_array_equal(np.asarray(two, np.float32), expect[..., 1:])


def test_public_functions_compile_once():
    chex.clear_trace_counter()
    cfg = GridWorldConfig(height=6, width=7, max_obstacles=12)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(keys):
        def one(k):
            k1, k2 = jax.random.split(k)
            m = gridworld.generate(k1, cfg)
            obstacles = gridworld.generate_obstacles(k2, cfg)
            pair = gridworld.sample_pair(k2, obstacles)
            obs = gridworld.observation(m.obstacles, m.start, m.goal)
            return m, pair, obs, gridworld.one_hot_cell(m.goal, 6, 7)

        return jax.vmap(one)(keys)

    for seed in (0, 1):
        m, pair, obs, hot = f(jax.random.split(jax.random.key(seed), 64))
        _check_pairs(m.obstacles, m.start, m.goal, True, 12)
        _check_pairs(*pair, True, 12)
        np.testing.assert_array_equal(obs[..., 2], m.obstacles)
        np.testing.assert_array_equal(obs[..., 1], hot)
        # A separately compiled batch: the same maps.
        keys = jax.vmap(jax.random.split)(jax.random.split(jax.random.key(seed), 64))[:, 0]
        single = batch_generate(cfg)(keys)
        np.testing.assert_array_equal(single.obstacles, m.obstacles)
        np.testing.assert_array_equal(single.start, m.start)


def test_grid_map_is_a_frozen_pytree_dataclass():
    m = gridworld.generate(jax.random.key(4), GridWorldConfig(height=6, width=6, max_obstacles=5))
    assert len(jax.tree.leaves(m)) == 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.start = m.goal
    moved = dataclasses.replace(m, start=m.goal)
    np.testing.assert_array_equal(moved.start, m.goal)
    np.testing.assert_array_equal(moved.obstacles, m.obstacles)
    doubled = jax.tree.map(lambda x: x * 2, moved)
    assert isinstance(doubled, gridworld.GridMap)


def test_prng_helpers():
    words = prng.random_words(jax.random.key(0), 5)
    assert words.shape == (5,) and words.dtype == jnp.uint32
    np.testing.assert_array_equal(words, prng.random_words(jax.random.key(0), 5))
    assert len(set(np.asarray(words).tolist())) == 5
    prng.check_key(jax.random.key(0))
    prng.check_key(jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="^key:"):
        prng.check_key(np.zeros(2, np.uint32))
    with pytest.raises(ValueError, match="^seed:"):
        prng.check_key(jnp.zeros(3, jnp.uint32), name="seed")
