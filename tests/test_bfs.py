"""The jitted BFS expert (vin_jax.domains.bfs) against the plain-Python deque BFS and brute force."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.core.moves import MOVES, legal_moves, step
from vin_jax.domains import bfs
from vin_jax.domains.bfs import UNREACHABLE, numpy_bfs


def random_maps(seed, n, h, w):
    """Random layouts of mixed density; a third get a wall (a full row or column, with at most
    one gap) that cuts the grid in two, so that many cells are unreachable."""
    rng = np.random.default_rng(seed)
    maps = rng.random((n, h, w)) < rng.uniform(0.0, 0.45, (n, 1, 1))
    for i in range(0, n, 3):
        if rng.random() < 0.5:
            r = rng.integers(h)
            maps[i, r, :] = True
            if rng.random() < 0.5:
                maps[i, r, rng.integers(w)] = False
        else:
            c = rng.integers(w)
            maps[i, :, c] = True
            if rng.random() < 0.5:
                maps[i, rng.integers(h), c] = False
    goals = np.stack([rng.integers(0, h, n), rng.integers(0, w, n)], -1).astype(np.int32)
    maps[np.arange(n), goals[:, 0], goals[:, 1]] = False
    return maps, goals


def reference(maps, goals, corner_cutting):
    return np.stack([numpy_bfs(m, g, corner_cutting) for m, g in zip(maps, goals, strict=True)])


# 12 x 15: not square (catches transposes); 9 x 40: two 32-bit words per row.
SHAPES = [(12, 15), (9, 40)]


@pytest.mark.parametrize("corner_cutting", [True, False])
@pytest.mark.parametrize("shape", SHAPES)
def test_distance_map_equals_numpy_bfs(shape, corner_cutting):
    maps, goals = random_maps(hash(shape) % 1000, 150, *shape)
    f = jax.jit(jax.vmap(lambda o, g: bfs.distance_map(o, g, corner_cutting)))
    dist = np.asarray(f(jnp.asarray(maps), jnp.asarray(goals)))
    ref = reference(maps, goals, corner_cutting)
    assert dist.dtype == np.int32
    np.testing.assert_array_equal(dist, ref)
    assert (ref == UNREACHABLE).any(axis=(1, 2))[::3].mean() > 0.9  # the walls cut maps in two
    assert (dist[maps] == UNREACHABLE).all()


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_fixed_iterations(corner_cutting):
    maps, goals = random_maps(5, 60, 12, 15)
    ref = reference(maps, goals, corner_cutting)
    top = int(ref[ref < UNREACHABLE].max())
    ks = (top, top + 3, top - 1, 2, 0)

    @jax.jit
    def f(o, g):
        return [
            jax.vmap(lambda o, g, k=k: bfs.distance_map(o, g, corner_cutting, k))(o, g) for k in ks
        ]

    for k, dist in zip(ks, f(jnp.asarray(maps), jnp.asarray(goals)), strict=True):
        np.testing.assert_array_equal(dist, np.where(ref <= k, ref, UNREACHABLE), err_msg=str(k))


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_multi_source_is_min_over_single_sources(corner_cutting):
    rng = np.random.default_rng(7)
    maps, _ = random_maps(8, 40, 9, 40)
    targets = (rng.random(maps.shape) < rng.uniform(0.002, 0.03, (40, 1, 1))) & ~maps
    targets[0] = False  # no target at all: everything unreachable
    dist = np.asarray(
        jax.jit(jax.vmap(lambda o, t: bfs.multi_source_distance(o, t, corner_cutting)))(
            jnp.asarray(maps), jnp.asarray(targets)
        )
    )
    for i in range(len(maps)):
        cells = np.argwhere(targets[i])
        ref = np.full(maps.shape[1:], UNREACHABLE, np.int32)
        for g in cells:
            ref = np.minimum(ref, numpy_bfs(maps[i], g, corner_cutting))
        np.testing.assert_array_equal(dist[i], ref)
    # Leading batch dimensions also work without vmap; targets on obstacles are ignored.
    direct = bfs.multi_source_distance(
        jnp.asarray(maps), jnp.asarray(targets | maps), corner_cutting
    )
    np.testing.assert_array_equal(direct, dist)


def brute_optimal(obstacles, dist, corner_cutting):
    h, w = obstacles.shape
    out = np.zeros((h, w, 8), bool)
    for r in range(h):
        for c in range(w):
            if obstacles[r, c] or dist[r, c] in (0, UNREACHABLE):
                continue
            for a, (dr, dc) in enumerate(MOVES.tolist()):
                nr, nc = r + dr, c + dc
                if not (0 <= nr < h and 0 <= nc < w) or obstacles[nr, nc]:
                    continue
                if not corner_cutting and dr and dc and (obstacles[nr, c] or obstacles[r, nc]):
                    continue
                out[r, c, a] = dist[nr, nc] == dist[r, c] - 1
    return out


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_optimal_actions_and_labels_brute_force(corner_cutting):
    maps, goals = random_maps(9, 40, 12, 15)
    ref = reference(maps, goals, corner_cutting)

    def expert(o, d):
        opt = bfs.optimal_actions(o, d, corner_cutting)
        return opt, bfs.expert_labels(opt)

    opt, labels = (np.asarray(x) for x in jax.jit(jax.vmap(expert))(jnp.asarray(maps), ref))
    for i in range(len(maps)):
        want = brute_optimal(maps[i], ref[i], corner_cutting)
        np.testing.assert_array_equal(opt[i], want)
        has = want.any(-1)
        np.testing.assert_array_equal(labels[i][~has], -1)
        np.testing.assert_array_equal(labels[i][has], np.argmax(want[has], -1))
        # Every reachable non-goal cell has an optimal move, and every label is one.
        np.testing.assert_array_equal(has, (ref[i] > 0) & (ref[i] < UNREACHABLE))


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_shortest_path_reaches_goal_in_bfs_distance(corner_cutting):
    h, w = 12, 15
    maps, goals = random_maps(10, 60, h, w)
    ref = reference(maps, goals, corner_cutting)
    rng = np.random.default_rng(11)
    starts = []
    for i in range(len(maps)):
        cells = np.argwhere(~maps[i])  # any free cell: some are unreachable, one is the goal
        starts.append(cells[rng.integers(len(cells))])
    starts = np.asarray(starts, np.int32)
    max_len = 40

    def follow(o, g, s):
        d = bfs.distance_map(o, g, corner_cutting)
        labels = bfs.expert_labels(bfs.optimal_actions(o, d, corner_cutting))
        return bfs.shortest_path(labels, d, s, max_len)

    path = jax.jit(jax.vmap(follow))(jnp.asarray(maps), jnp.asarray(goals), jnp.asarray(starts))
    jit_step = jax.jit(step, static_argnums=3)
    positions, actions, length = (np.asarray(x) for x in path)
    assert positions.shape == (60, max_len + 1, 2) and actions.shape == (60, max_len)
    for i in range(len(maps)):
        d = int(ref[i][tuple(starts[i])])
        if d == UNREACHABLE:
            assert length[i] == -1
            continue
        assert length[i] == d
        for t in range(d):
            p = positions[i, t]
            assert not maps[i][tuple(p)]
            nxt, blocked = jit_step(maps[i], p, actions[i, t], corner_cutting)
            assert not bool(blocked)
            np.testing.assert_array_equal(nxt, positions[i, t + 1])
            assert ref[i][tuple(positions[i, t + 1])] == d - t - 1
        np.testing.assert_array_equal(
            positions[i, d:], np.broadcast_to(goals[i], (max_len + 1 - d, 2))
        )
        assert (actions[i, d:] == -1).all()
    assert (length > 0).sum() > 20 and (length == -1).any()


def test_shortest_path_longer_than_max_len():
    obstacles = np.zeros((3, 12), bool)
    d = numpy_bfs(obstacles, (0, 11))
    labels = bfs.expert_labels(bfs.optimal_actions(jnp.asarray(obstacles), jnp.asarray(d)))
    path = bfs.shortest_path(labels, jnp.asarray(d), jnp.array([0, 0]), 5)
    assert int(path.length) == -1
    assert int(bfs.shortest_path(labels, jnp.asarray(d), jnp.array([0, 0]), 11).length) == 11


def test_movable_equals_any_legal_move():
    maps, _ = random_maps(12, 80, 9, 40)
    maps[::4] = np.random.default_rng(0).random(maps[::4].shape) < 0.8  # isolated free cells
    for cc in (True, False):
        np.testing.assert_array_equal(
            bfs.movable(jnp.asarray(maps), cc), legal_moves(jnp.asarray(maps), cc).any(-1)
        )


def test_goal_on_obstacle_under_vmap_is_all_unreachable():
    obstacles = jnp.zeros((2, 4, 4), bool).at[:, 1, 1].set(True)
    goals = jnp.array([[1, 1], [0, 0]])
    dist = np.asarray(jax.jit(jax.vmap(bfs.distance_map))(obstacles, goals))
    assert (dist[0] == UNREACHABLE).all()
    np.testing.assert_array_equal(dist[1], numpy_bfs(np.asarray(obstacles[1]), (0, 0)))


def test_public_functions_compile_once():
    chex.clear_trace_counter()
    maps, goals = random_maps(13, 16, 12, 15)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def pipeline(o, g):
        def one(o, g):
            d = bfs.distance_map(o, g)
            d_fixed = bfs.distance_map(o, g, num_iters=8)
            opt = bfs.optimal_actions(o, d)
            labels = bfs.expert_labels(opt)
            return d, d_fixed, labels, bfs.shortest_path(labels, d, g, 8).length

        return jax.vmap(one)(o, g)

    for seed in (13, 14):
        maps, goals = random_maps(seed, 16, 12, 15)
        d, d_fixed, labels, length = pipeline(jnp.asarray(maps), jnp.asarray(goals))
        np.testing.assert_array_equal(d, reference(maps, goals, True))
        np.testing.assert_array_equal(length, 0)


def test_input_validation():
    obstacles = jnp.zeros((4, 5), bool).at[1, 2].set(True)
    with pytest.raises(ValueError, match="goal: .* on an obstacle"):
        bfs.distance_map(obstacles, jnp.array([1, 2]))
    with pytest.raises(ValueError, match="goal: .* off the 4x5 grid"):
        bfs.distance_map(obstacles, jnp.array([4, 0]))
    with pytest.raises(ValueError, match="goal: expected \\(row, col\\)"):
        bfs.distance_map(obstacles, jnp.array([1, 2, 3]))
    with pytest.raises(ValueError, match="goal: expected an integer dtype"):
        bfs.distance_map(obstacles, jnp.array([1.0, 2.0]))
    with pytest.raises(ValueError, match=r"obstacles: expected bool \(or 0/1 numbers\).* 2 at"):
        bfs.distance_map(obstacles.astype(jnp.int32) * 2, jnp.array([0, 0]))
    with pytest.raises(ValueError, match=r"obstacles: expected bool \(or 0/1 numbers\)"):
        bfs.distance_map(obstacles.astype(jnp.complex64), jnp.array([0, 0]))
    np.testing.assert_array_equal(  # 0/1 numbers are maps too
        np.asarray(bfs.distance_map(obstacles.astype(jnp.int32), jnp.array([0, 0]))),
        np.asarray(bfs.distance_map(obstacles, jnp.array([0, 0]))),
    )
    with pytest.raises(ValueError, match="targets"):
        bfs.multi_source_distance(obstacles, jnp.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="targets"):
        bfs.multi_source_distance(obstacles, jnp.zeros((4, 5), jnp.int32))
    with pytest.raises(ValueError, match="num_iters"):
        bfs.multi_source_distance(obstacles, jnp.zeros((4, 5), bool), num_iters=-1)
    with pytest.raises(ValueError, match="dist"):
        bfs.optimal_actions(obstacles, jnp.zeros((5, 4), jnp.int32))
    with pytest.raises(ValueError, match="optimal"):
        bfs.expert_labels(jnp.zeros((4, 5, 4), bool))
    with pytest.raises(ValueError, match="max_len"):
        bfs.shortest_path(jnp.zeros((4, 5), jnp.int32), jnp.zeros((4, 5), jnp.int32), [0, 0], 0)
    with pytest.raises(ValueError, match="start"):
        bfs.shortest_path(jnp.zeros((4, 5), jnp.int32), jnp.zeros((4, 5), jnp.int32), [0], 3)


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_goal_maps_equal_per_goal_bfs_across_chunks(corner_cutting):
    """5 maps in chunks of 2: the padded last chunk changes nothing."""
    maps, goals = random_maps(11, 5, 6, 7)
    maps[np.arange(5), goals[:, 0], goals[:, 1]] = False
    dist, opt = bfs.goal_maps(maps, goals, corner_cutting, chunk=2)
    chex.assert_shape(dist, (5, 6, 7))
    chex.assert_shape(opt, (5, 6, 7, 8))
    for i in range(5):
        np.testing.assert_array_equal(dist[i], numpy_bfs(maps[i], goals[i], corner_cutting))
        d = bfs.distance_map(jnp.asarray(maps[i]), jnp.asarray(goals[i]), corner_cutting)
        np.testing.assert_array_equal(
            opt[i], bfs.optimal_actions(jnp.asarray(maps[i]), d, corner_cutting)
        )


def test_goal_maps_validation():
    maps = np.zeros((2, 4, 4), bool)
    with pytest.raises(ValueError, match="^obstacles:"):
        bfs.goal_maps(maps.astype(np.int32), np.zeros((2, 2), np.int32))
    with pytest.raises(ValueError, match="^goal:"):
        bfs.goal_maps(maps, np.zeros((3, 2), np.int32))
    with pytest.raises(ValueError, match="^goal:"):
        bfs.goal_maps(maps, np.zeros((2, 2), np.float32))
