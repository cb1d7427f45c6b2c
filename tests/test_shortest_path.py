"""The exact shortest-path expert (vin_jax.domains.shortest_path) against a plain-Python heapq
Dijkstra under all four (corner rule, move cost) pairs, its exact cost comparison, its optimal
moves and the path-cost metric."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.core.moves import MOVES, legal_moves
from vin_jax.domains import bfs
from vin_jax.domains import shortest_path as sp

PAIRS = [(cc, mc) for cc in (True, False) for mc in ("unit", "octile")]


@functools.partial(jax.jit, static_argnames=("corner_cutting", "move_cost"))
def _maps(obstacles, goal, corner_cutting, move_cost):
    def one(o, g):
        c = sp.cost_map(o, g, corner_cutting, move_cost)
        return c, sp.optimal_actions(o, c, corner_cutting, move_cost)

    return jax.vmap(one)(obstacles, goal)


def _random(seed, n, h, w):
    rng = np.random.default_rng(seed)
    maps = rng.random((n, h, w)) < rng.uniform(0.0, 0.45, (n, 1, 1))
    maps[::3, h // 2, : w - 1] = True  # a wall with one gap: long detours, unreachable cells
    goals = np.stack([rng.integers(0, h, n), rng.integers(0, w, n)], -1).astype(np.int32)
    maps[np.arange(n), goals[:, 0], goals[:, 1]] = False
    return maps, goals


@pytest.mark.parametrize("corner_cutting, move_cost", PAIRS)
def test_cost_map_equals_dijkstra(corner_cutting, move_cost):
    maps, goals = _random(7, 24, 11, 14)
    cost, optimal = jax.device_get(_maps(maps, goals, corner_cutting, move_cost))
    legal = np.asarray(legal_moves(jnp.asarray(maps), corner_cutting))
    dc = sp.move_costs(move_cost)
    for i in range(len(maps)):
        ref = sp.numpy_dijkstra(maps[i], goals[i], corner_cutting, move_cost)
        got = sp.cost_value(cost.ones[i], cost.roots[i])
        np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
        np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], atol=1e-9)
        # Optimal moves: exactly the legal moves that keep the cost (brute force on the floats).
        h, w = maps[i].shape
        for r in range(h):
            for c in range(w):
                for a, (dr, dcol) in enumerate(MOVES.tolist()):
                    want = False
                    if legal[i, r, c, a] and np.isfinite(ref[r, c]) and ref[r, c] > 0:
                        step = dc[a, 0] + dc[a, 1] * sp.SQRT2
                        want = abs(ref[r + dr, c + dcol] + step - ref[r, c]) < 1e-9
                    assert optimal[i, r, c, a] == want, (i, r, c, a)
    if move_cost == "unit":  # unit costs are the BFS
        d = np.stack(
            [bfs.numpy_bfs(m, g, corner_cutting) for m, g in zip(maps, goals, strict=True)]
        )
        np.testing.assert_array_equal(cost.ones, d)


@pytest.mark.parametrize("p, q", [(1, 1), (3, 2), (2, 1)])
def test_the_exact_pass_corrects_a_wrong_first_pass(monkeypatch, p, q):
    # The first pass orders costs by ones * Q + roots * P; with a bad approximation of sqrt 2 it
    # picks wrong paths, and the exact second pass must still end at the true costs.
    monkeypatch.setattr(sp, "_P", p)
    monkeypatch.setattr(sp, "_Q", q)
    maps, goals = _random(11, 6, 10, 12)
    f = jax.jit(jax.vmap(lambda o, g: sp.cost_map(o, g, False, "octile")))
    cost = jax.device_get(f(maps, goals))
    for i in range(len(maps)):
        ref = sp.numpy_dijkstra(maps[i], goals[i], False, "octile")
        got = sp.cost_value(cost.ones[i], cost.roots[i])
        np.testing.assert_allclose(
            np.where(np.isinf(got), -1, got), np.where(np.isinf(ref), -1, ref)
        )


def test_octile_differs_from_unit_and_corner_rule_matters():
    o = np.zeros((5, 5), bool)
    o[1, 2] = True
    g = np.array([0, 4], np.int32)
    unit = sp.numpy_dijkstra(o, g, True, "unit")
    octile = sp.numpy_dijkstra(o, g, True, "octile")
    assert unit[4, 0] == 4 and np.isclose(octile[4, 0], 4 * sp.SQRT2)
    o = np.zeros((3, 3), bool)
    o[0, 1] = True
    g = np.array([0, 0], np.int32)
    c_cut = sp.cost_map(jnp.asarray(o), g, True, "octile")
    c_no = sp.cost_map(jnp.asarray(o), g, False, "octile")
    # (1, 1) -> (0, 0) diagonally past the block at (0, 1): sqrt 2 cut, else 2 (via (1, 0)).
    assert (int(c_cut.ones[1, 1]), int(c_cut.roots[1, 1])) == (0, 1)
    assert (int(c_no.ones[1, 1]), int(c_no.roots[1, 1])) == (2, 0)


def test_cost_comparison_is_exact_where_float32_is_not():
    # Pell: 665857^2 - 2 * 470832^2 = 1, so 470832 sqrt 2 < 665857 by ~7.5e-7.
    a = sp.Cost(jnp.int32(0), jnp.int32(470832))
    b = sp.Cost(jnp.int32(665857), jnp.int32(0))
    assert np.float32(470832) * np.float32(sp.SQRT2) == np.float32(665857)  # float32 ties them
    assert bool(sp.cost_less(a, b)) and not bool(sp.cost_less(b, a))
    assert not bool(sp.cost_less(a, a))
    rng = np.random.default_rng(0)
    x, y = rng.integers(-(2**30), 2**30, (2, 4000))
    got = np.asarray(sp._sign(jnp.asarray(x, jnp.int32), jnp.asarray(y, jnp.int32)))

    def exact(a, b):  # Python integers
        a, b = int(a), int(b)
        if a >= 0 and b >= 0:
            return int(a > 0 or b > 0)
        if a <= 0 and b <= 0:
            return -1
        return (1 if a * a > 2 * b * b else -1) if a > 0 else (1 if 2 * b * b > a * a else -1)

    np.testing.assert_array_equal(got, [exact(p, q) for p, q in zip(x, y, strict=True)])


@pytest.mark.parametrize("corner_cutting, move_cost", PAIRS)
def test_path_cost_of_followed_optimal_moves(corner_cutting, move_cost):
    maps, goals = _random(3, 6, 9, 10)
    cost, optimal = jax.device_get(_maps(maps, goals, corner_cutting, move_cost))
    for i in range(len(maps)):
        labels = np.asarray(bfs.expert_labels(jnp.asarray(optimal[i])))
        free = np.argwhere(np.isfinite(sp.cost_value(cost.ones[i], cost.roots[i])))
        for r, c in free[:10]:
            pos, path = np.array([r, c]), [np.array([r, c])]
            while labels[pos[0], pos[1]] >= 0:
                pos = pos + MOVES[labels[pos[0], pos[1]]]
                path.append(pos)
            assert (pos == goals[i]).all()
            path = np.stack(path + [pos])  # the goal repeated after the end costs nothing
            pc = sp.path_cost(jnp.asarray(path), jnp.int32(len(path) - 1), move_cost)
            assert (int(pc.ones), int(pc.roots)) == (
                int(cost.ones[i, r, c]),
                int(cost.roots[i, r, c]),
            )


def test_path_cost_counts():
    path = jnp.array([[[0, 0], [1, 1], [1, 2], [2, 3], [2, 3]]])
    oct_ = sp.path_cost(path, jnp.array([4]), "octile")
    assert (int(oct_.ones[0]), int(oct_.roots[0])) == (1, 2)
    np.testing.assert_allclose(sp.cost_value(oct_.ones, oct_.roots), [1 + 2 * sp.SQRT2])
    assert int(sp.path_cost(path, jnp.array([4]), "unit").ones[0]) == 3
    assert int(sp.path_cost(path, jnp.array([1]), "octile").roots[0]) == 1  # only the first move


@pytest.mark.parametrize("bad", ["no", None, 1, 0])
def test_corner_cutting_must_be_a_bool(bad):
    with pytest.raises(ValueError, match="corner_cutting: expected True or False"):
        sp.cost_map(jnp.zeros((3, 3), bool), jnp.array([0, 0]), bad, "octile")


def test_move_cost_checked():
    with pytest.raises(ValueError, match="move_cost: expected 'unit' or 'octile'"):
        sp.cost_map(jnp.zeros((3, 3), bool), jnp.array([0, 0]), True, "euclid")
