"""The rooms-world generator (vin_jax.domains.rooms), in the style of gymnax/jumanji env tests:
determinism, shapes and dtypes, jit/vmap, invariants of every sample, distributions, and errors."""

import chex
import jax
import numpy as np
import pytest

from vin_jax.domains import bfs, rooms
from vin_jax.domains import four_rooms as fr

SMALL = rooms.RoomsConfig(rows=3, cols=4, room_size=3, max_doors=2)


@jax.jit(static_argnums=1)
def _generate(keys, cfg):
    return jax.vmap(lambda k: rooms.generate(k, cfg))(keys)


def _batch(seed, n, cfg):
    return jax.tree.map(np.asarray, _generate(jax.random.split(jax.random.key(seed), n), cfg))


@pytest.fixture(scope="module")
def small():
    return _batch(0, 200, SMALL)


def _expected_room(rows, cols, n):
    """Room ids written out cell by cell."""
    h, w = rooms.grid_shape(rows, cols, n)
    out = np.zeros((h, w), np.int32)
    for r in range(h):
        for c in range(w):
            if r % (n + 1) and c % (n + 1):
                out[r, c] = (r // (n + 1)) * cols + c // (n + 1) + 1
    return out


def test_shapes_dtypes_and_sizes():
    assert rooms.grid_shape(2, 2) == (33, 33)
    assert rooms.grid_shape(8, 8) == (129, 129)
    m = rooms.generate(jax.random.key(0), SMALL)
    h, w = SMALL.shape
    assert (h, w) == (13, 17)
    chex.assert_shape([m.obstacles, m.room, m.door], (h, w))
    chex.assert_type([m.room, m.door, m.start, m.goal, m.num_doors], np.int32)
    assert m.obstacles.dtype == np.bool_ and m.num_doors.shape == (SMALL.num_segments,)
    assert SMALL.num_segments == 3 * 3 + 2 * 4


def test_deterministic_and_key_dependent():
    a = rooms.generate(jax.random.key(3), SMALL)
    b = rooms.generate(jax.random.key(3), SMALL)
    c = rooms.generate(jax.random.key(4), SMALL)
    chex.assert_trees_all_equal(a, b)
    assert not (np.array_equal(a.obstacles, c.obstacles) and np.array_equal(a.goal, c.goal))


def test_jit_equals_eager():
    key = jax.random.key(5)
    eager = rooms.generate(key, SMALL)
    jitted = jax.jit(rooms.generate, static_argnums=1)(key, SMALL)
    chex.assert_trees_all_equal(eager, jitted)


def test_walls_rooms_and_doors(small):
    n = SMALL.room_size
    expected = _expected_room(SMALL.rows, SMALL.cols, n)
    walls = expected == 0
    for i in range(len(small.goal)):
        ob, door = small.obstacles[i], small.door[i]
        np.testing.assert_array_equal(small.room[i], expected)
        assert not ob[expected > 0].any(), "rooms are obstacle-free"
        # Walls are obstacles except at doors; crossings and the outer wall are never doors.
        np.testing.assert_array_equal(ob[walls], door[walls] == 0)
        assert ob[:: n + 1, :: n + 1].all()
        assert ob[0].all() and ob[-1].all() and ob[:, 0].all() and ob[:, -1].all()
        counts = np.bincount(door.reshape(-1), minlength=SMALL.num_segments + 1)[1:]
        np.testing.assert_array_equal(small.num_doors[i], counts)
        assert counts.max() <= SMALL.max_doors


def test_segment_cells_and_rooms():
    cells, ends = rooms.segment_cells(SMALL), rooms.segment_rooms(SMALL)
    expected = _expected_room(SMALL.rows, SMALL.cols, SMALL.room_size)
    for (a, b), seg in zip(ends, cells, strict=True):
        for r, c in seg:
            near = {int(expected[r + dr, c + dc]) for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0))}
            assert near - {0} == {int(a), int(b)}


def test_always_connected_and_pairs(small):
    for i in range(len(small.goal)):
        s, g = tuple(small.start[i]), tuple(small.goal[i])
        assert s != g and small.room[i][s] > 0 and small.room[i][g] > 0
        dist = bfs.numpy_bfs(small.obstacles[i], g, True)
        assert (dist[small.room[i] > 0] < bfs.UNREACHABLE).all(), "every room reachable"
    # Sealed segments occur (0 doors), and every count 0..max_doors occurs.
    hist = np.bincount(small.num_doors.reshape(-1), minlength=SMALL.max_doors + 1)
    assert hist.size == SMALL.max_doors + 1 and hist.min() > 50, hist


def test_pairs_cover_all_rooms(small):
    goal_rooms = small.room[0][small.goal[:, 0], small.goal[:, 1]]
    assert set(goal_rooms.tolist()) == set(range(1, SMALL.num_rooms + 1))


def test_two_by_two_is_the_four_rooms_layout():
    cfg = rooms.RoomsConfig(rows=2, cols=2, max_doors=3)
    assert cfg.shape == (33, 33)
    rng = np.random.default_rng(0)
    mapping = rooms.four_rooms_segments()
    for _ in range(5):
        gaps = rng.random((4, 15)) < 0.2
        doors = np.zeros((4, 15), bool)
        doors[mapping - 1] = gaps
        ob_fr = np.asarray(fr.wall_layout(gaps)[0])
        ob_r, room, door, num = (np.asarray(x) for x in rooms.wall_layout(doors, cfg))
        np.testing.assert_array_equal(ob_fr, ob_r)
        np.testing.assert_array_equal(num, doors.sum(-1))
        # Four-rooms rooms 1, 2, 3, 4 (clockwise) are rooms 1, 2, 4, 3 here.
        room_fr = np.asarray(fr.wall_layout(gaps)[1])
        np.testing.assert_array_equal(np.array([0, 1, 2, 4, 3])[room_fr], room)
    # A generated 2x2 world is a four-rooms map: its walls parse back as four-rooms gaps.
    m = rooms.generate(jax.random.key(1), cfg)
    cells = fr.segment_cells(33)
    gaps = ~np.asarray(m.obstacles)[cells[..., 0], cells[..., 1]]
    np.testing.assert_array_equal(np.asarray(fr.wall_layout(gaps)[0]), np.asarray(m.obstacles))


def test_parse_inverts_the_layout(small):
    for i in range(5):
        room, door, num = rooms.parse(small.obstacles[i], SMALL)
        np.testing.assert_array_equal(room, small.room[i])
        np.testing.assert_array_equal(door, small.door[i])
        np.testing.assert_array_equal(num, small.num_doors[i])


def test_check_rooms_world_accepts_and_refuses(small):
    cfg = rooms.check_rooms_world(small.obstacles[:4], SMALL.room_size)
    assert (cfg.rows, cfg.cols) == (SMALL.rows, SMALL.cols)
    with pytest.raises(ValueError, match="obstacles: a 12x17 grid is not a rooms world"):
        rooms.check_rooms_world(small.obstacles[:1, :12], SMALL.room_size)
    bad = small.obstacles[:2].copy()
    bad[1, 2, 2] = True  # an obstacle inside a room
    with pytest.raises(ValueError, match=r"obstacles: row 1 is not a rooms world: cell \(2, 2\)"):
        rooms.check_rooms_world(bad, SMALL.room_size)
    sealed = small.obstacles[:1].copy()
    sealed[0, :, 4] = True  # close every door of the first vertical wall line
    sealed[0, 4, :] = True
    rooms.check_rooms_world(sealed, SMALL.room_size)  # a sealed room is still a rooms world
    with pytest.raises(ValueError, match="not a connected rooms world"):
        rooms.check_rooms_world(sealed, SMALL.room_size, connected=True)
    with pytest.raises(ValueError, match="expected bool"):
        rooms.check_rooms_world(small.obstacles.astype(int), SMALL.room_size)


def test_config_errors():
    with pytest.raises(ValueError, match="rows: expected an int >= 1"):
        rooms.RoomsConfig(rows=0)
    with pytest.raises(ValueError, match="max_doors: expected at most room_size"):
        rooms.RoomsConfig(room_size=3, max_doors=4)
    with pytest.raises(ValueError, match="config: expected a RoomsConfig"):
        rooms.generate(jax.random.key(0), "2x2")
    with pytest.raises(ValueError, match="doors: expected bool"):
        rooms.wall_layout(np.zeros((3, 3), bool), SMALL)


def test_one_room_world():
    cfg = rooms.RoomsConfig(rows=1, cols=1, room_size=4, max_doors=1)
    m = rooms.generate(jax.random.key(0), cfg)
    assert m.num_doors.shape == (0,) and not np.asarray(m.obstacles)[1:-1, 1:-1].any()
