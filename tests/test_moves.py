"""The move set, legal moves and the transition function (vin_jax.core.moves), against plain Python."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.core import moves
from vin_jax.core.moves import MOVES, OPPOSITE, legal_moves, step


def random_maps(seed, n, h, w, density):
    rng = np.random.default_rng(seed)
    return rng.random((n, h, w)) < density


def brute_legal(obstacles, r, c, a, corner_cutting):
    h, w = obstacles.shape

    def free(i, j):
        return 0 <= i < h and 0 <= j < w and not obstacles[i, j]

    dr, dc = MOVES[a]
    if not (free(r, c) and free(r + dr, c + dc)):
        return False
    if not corner_cutting and dr and dc:
        return free(r + dr, c) and free(r, c + dc)
    return True


def test_move_table():
    assert moves.MOVE_NAMES == ("N", "S", "E", "W", "NE", "NW", "SE", "SW")
    expected = {"N": (-1, 0), "S": (1, 0), "E": (0, 1), "W": (0, -1)}
    for name, (dr, dc) in zip(moves.MOVE_NAMES, MOVES.tolist(), strict=True):
        want = tuple(sum(x) for x in zip(*(expected[ch] for ch in name), strict=True))
        assert (dr, dc) == want, name
    np.testing.assert_array_equal(MOVES[OPPOSITE], -MOVES)
    np.testing.assert_array_equal(OPPOSITE[OPPOSITE], np.arange(8))
    assert MOVES.dtype == np.int32 and moves.NUM_MOVES == 8


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_legal_moves_brute_force(corner_cutting):
    maps = random_maps(0, 40, 5, 7, 0.35)
    legal = np.asarray(jax.jit(legal_moves, static_argnums=1)(jnp.asarray(maps), corner_cutting))
    assert legal.shape == (40, 5, 7, 8) and legal.dtype == np.bool_
    for i in range(len(maps)):
        for r in range(5):
            for c in range(7):
                for a in range(8):
                    assert legal[i, r, c, a] == brute_legal(maps[i], r, c, a, corner_cutting)


def test_legal_moves_symmetric():
    # A move is legal iff its opposite is legal from where it lands (the BFS relies on it).
    maps = jnp.asarray(random_maps(1, 20, 6, 6, 0.3))
    for cc in (True, False):
        legal = np.asarray(legal_moves(maps, cc))
        i, r, c, a = np.nonzero(legal)
        assert len(i) > 100
        back = legal[i, r + MOVES[a, 0], c + MOVES[a, 1], OPPOSITE[a]]
        assert back.all()
        assert legal.sum() == legal[..., OPPOSITE].sum()


def test_corner_rule():
    obstacles = np.zeros((3, 3), bool)
    obstacles[0, 1] = True  # north of the centre
    centre = jnp.array([1, 1])
    ne, nw, se, n = 4, 5, 6, 0
    for a, ok_cut, ok_no_cut in ((ne, True, False), (nw, True, False), (se, True, True)):
        for cc, ok in ((True, ok_cut), (False, ok_no_cut)):
            pos, blocked = step(jnp.asarray(obstacles), centre, a, cc)
            expect = np.array([1, 1]) + MOVES[a] if ok else np.array([1, 1])
            np.testing.assert_array_equal(pos, expect)
            assert bool(blocked) == (not ok)
    pos, blocked = step(jnp.asarray(obstacles), centre, n)
    np.testing.assert_array_equal(pos, [1, 1])
    assert bool(blocked)


def test_step_blocked_by_obstacles_and_edges():
    obstacles = jnp.zeros((4, 5), bool).at[2, 2].set(True)
    cases = [
        ((0, 0), 0, (0, 0), True),  # N off the grid
        ((0, 0), 3, (0, 0), True),  # W off the grid
        ((3, 4), 6, (3, 4), True),  # SE off the grid
        ((1, 2), 1, (1, 2), True),  # S into the obstacle
        ((1, 1), 6, (1, 1), True),  # SE into the obstacle
        ((1, 1), 1, (2, 1), False),
        ((0, 0), 6, (1, 1), False),
        ((1, 1), 8, (1, 1), True),  # not a move
        ((1, 1), -1, (1, 1), True),
    ]
    for p, a, expect, blocked in cases:
        pos, b = step(obstacles, jnp.array(p), a)
        assert tuple(np.asarray(pos)) == expect and bool(b) == blocked, (p, a)


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_step_agrees_with_legal_moves_everywhere(corner_cutting):
    chex.clear_trace_counter()
    h, w = 6, 7
    maps = jnp.asarray(random_maps(2, 30, h, w, 0.3))
    legal = np.asarray(legal_moves(maps, corner_cutting))
    rr, cc_, aa = np.meshgrid(
        np.arange(-1, h + 1), np.arange(-1, w + 1), np.arange(8), indexing="ij"
    )
    pos = jnp.asarray(np.stack([rr.ravel(), cc_.ravel()], -1), jnp.int32)
    act = jnp.asarray(aa.ravel(), jnp.int32)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def all_steps(obstacles):
        return jax.vmap(lambda p, a: step(obstacles, p, a, corner_cutting))(pos, act)

    for i in range(len(maps)):
        new, blocked = (np.asarray(x) for x in all_steps(maps[i]))
        inside = (rr.ravel() >= 0) & (rr.ravel() < h) & (cc_.ravel() >= 0) & (cc_.ravel() < w)
        ok = np.zeros_like(inside)
        ok[inside] = legal[i, rr.ravel()[inside], cc_.ravel()[inside], aa.ravel()[inside]]
        np.testing.assert_array_equal(blocked, ~ok)
        expect = np.where(ok[:, None], np.asarray(pos) + MOVES[aa.ravel()], np.asarray(pos))
        np.testing.assert_array_equal(new, expect)
        assert new.dtype == np.int32


def test_shift_never_wraps():
    x = jnp.arange(12).reshape(3, 4)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            out = np.asarray(moves.shift(x, dr, dc, -7))
            for r in range(3):
                for c in range(4):
                    src = (r + dr, c + dc)
                    inside = 0 <= src[0] < 3 and 0 <= src[1] < 4
                    assert out[r, c] == (np.asarray(x)[src] if inside else -7)
    with pytest.raises(ValueError, match="dr"):
        moves.shift(x, 2, 0, 0)


def test_batched_legal_moves_and_jit_vmap_compile_once():
    chex.clear_trace_counter()
    maps = jnp.asarray(random_maps(3, 8, 5, 5, 0.3))

    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(m):
        return jax.vmap(legal_moves)(m)

    a = f(maps)
    b = f(~maps)
    np.testing.assert_array_equal(a, legal_moves(maps))  # leading batch dims work directly
    np.testing.assert_array_equal(b, legal_moves(~maps))


def test_input_validation():
    with pytest.raises(ValueError, match="obstacles: expected dtype bool"):
        legal_moves(jnp.zeros((3, 3)))
    with pytest.raises(ValueError, match="obstacles: expected shape"):
        legal_moves(jnp.zeros((3,), bool))
    with pytest.raises(ValueError, match="obstacles: expected a bool array"):
        legal_moves([[True]])
    with pytest.raises(ValueError, match="obstacles: expected shape \\[H, W\\]"):
        step(jnp.zeros((2, 3, 3), bool), jnp.array([0, 0]), 0)
    with pytest.raises(ValueError, match="position"):
        step(jnp.zeros((3, 3), bool), jnp.array([0, 0, 0]), 0)
