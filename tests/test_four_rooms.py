import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.domains import bfs
from vin_jax.domains import four_rooms as fr

CFG = fr.FourRoomsConfig()  # 33 x 33, up to 5 gaps per segment
# 7 x 7, segments of 2 cells, often sealed; max_gaps == segment length.
SMALL = fr.FourRoomsConfig(size=7, max_gaps=2, corner_cutting=False)


# One compiled batched generator per config, shared by the tests.
@jax.jit(static_argnums=1)
def _generate(keys, cfg):
    return jax.vmap(lambda k: fr.generate(k, cfg))(keys)


def _batch(seed, n, cfg=CFG):
    return jax.tree.map(np.asarray, _generate(jax.random.split(jax.random.key(seed), n), cfg))


@pytest.fixture(scope="module")
def maps():
    """64 maps of the paper's size, as NumPy arrays."""
    return _batch(0, 64)


@pytest.fixture(scope="module")
def small_maps():
    return _batch(1, 300, SMALL)


def _unbatch(batch, i):
    return jax.tree.map(lambda x: x[i], batch)


def _expected_room(size):
    """Room id of each cell, written out cell by cell (independent of the module's slicing)."""
    m = size // 2
    room = np.zeros((size, size), np.int32)
    for r in range(size):
        for c in range(size):
            if r in (0, m, size - 1) or c in (0, m, size - 1):
                continue
            top, left = r < m, c < m
            room[r, c] = {(True, True): 1, (True, False): 2, (False, False): 3, (False, True): 4}[
                (top, left)
            ]
    return room


def _expected_segment(size, r, c):
    """Which segment the wall cell (r, c) is on (0 if it is not a candidate gap cell)."""
    m = size // 2
    if c == m and 0 < r < m:
        return 1
    if r == m and m < c < size - 1:
        return 2
    if c == m and m < r < size - 1:
        return 3
    if r == m and 0 < c < m:
        return 4
    return 0


def test_wall_structure(maps):
    size = CFG.size
    m = size // 2
    room = _expected_room(size)
    for i in range(maps.obstacles.shape[0]):
        ob = maps.obstacles[i]
        assert ob.shape == (size, size) and ob.dtype == np.bool_
        assert ob[0].all() and ob[-1].all() and ob[:, 0].all() and ob[:, -1].all()
        assert ob[m, m], "the wall crossing is never a gap"
        assert not ob[room > 0].any(), "rooms have no inner obstacles"
        # Inner walls: obstacles except exactly at the gap cells.
        inner = np.zeros_like(ob)
        inner[m, 1:-1] = inner[1:-1, m] = True
        np.testing.assert_array_equal(ob[inner], maps.gap_segment[i][inner] == 0)
        np.testing.assert_array_equal(maps.room[i], room)


def test_gaps_counts_positions(maps):
    size = CFG.size
    n = maps.obstacles.shape[0]
    for i in range(n):
        seg = maps.gap_segment[i]
        counts = [int((seg == s).sum()) for s in range(1, 5)]
        np.testing.assert_array_equal(maps.num_gaps[i], counts)
        assert all(0 <= k <= CFG.max_gaps for k in counts)
        for r, c in zip(*np.nonzero(seg), strict=True):
            assert seg[r, c] == _expected_segment(size, r, c)
            assert not maps.obstacles[i][r, c] and maps.room[i][r, c] == 0
    # The counts take every value 0..max_gaps, none far from uniform.
    hist = np.bincount(maps.num_gaps.reshape(-1), minlength=CFG.max_gaps + 1)
    assert hist.size == CFG.max_gaps + 1 and hist.min() >= 15, hist
    # Every candidate position of every segment gets used somewhere.
    cells = fr.segment_cells(size)
    used = (maps.gap_segment[:, cells[..., 0], cells[..., 1]] > 0).any(0)
    assert used.all()


def test_gaps_distinct_without_replacement(small_maps):
    # max_gaps == segment length: a segment with n gaps must show n distinct open cells.
    counts = small_maps.num_gaps
    np.testing.assert_array_equal(
        counts, [[(g == s).sum() for s in range(1, 5)] for g in small_maps.gap_segment]
    )
    assert counts.min() == 0 and counts.max() == 2
    assert (counts == 2).sum() > 200  # full segments happen, each of them fully open


def test_segment_cells_on_their_segment():
    for size in (7, 9, 33):
        cells = fr.segment_cells(size)
        assert cells.shape == (4, (size - 3) // 2, 2)
        for s in range(4):
            for r, c in cells[s]:
                assert _expected_segment(size, r, c) == s + 1


def test_start_goal_valid(maps):
    for i in range(maps.obstacles.shape[0]):
        s, g = maps.start[i], maps.goal[i]
        assert maps.room[i][tuple(s)] > 0 and maps.room[i][tuple(g)] > 0
        assert tuple(s) != tuple(g)
        dist = bfs.numpy_bfs(maps.obstacles[i], g, CFG.corner_cutting)
        assert 0 < dist[tuple(s)] < bfs.UNREACHABLE
    # Sealed rooms occur, and pairs are still connected (checked above).
    assert (maps.num_gaps == 0).any()


def test_start_goal_small_sealed_maps(small_maps):
    # Few gaps on a small grid: rooms are often sealed off; a pair must never be split.
    batch = small_maps
    same_room = 0
    assert (batch.num_gaps == 0).all(-1).sum() > 0  # some maps have four sealed rooms
    for i in range(100):
        dist = bfs.numpy_bfs(batch.obstacles[i], batch.goal[i], corner_cutting=False)
        assert 0 < dist[tuple(batch.start[i])] < bfs.UNREACHABLE
        same_room += batch.room[i][tuple(batch.start[i])] == batch.room[i][tuple(batch.goal[i])]
    assert 0 < same_room < 100


def test_determinism_and_keys_differ(maps):
    keys = jax.random.split(jax.random.key(0), 64)
    order = np.r_[np.zeros(32, int), np.arange(32)]  # key 0 repeated, then keys 0..31
    again = jax.tree.map(np.asarray, _generate(keys[order], CFG))
    for i in range(64):
        chex.assert_trees_all_equal(_unbatch(again, i), _unbatch(maps, order[i]))
    walls = {maps.obstacles[i].tobytes() for i in range(64)}
    goals = {tuple(g) for g in maps.goal}
    assert len(walls) == 64 and len(goals) > 40


def test_dtypes_and_shapes():
    m = jax.eval_shape(lambda k: fr.generate(k, fr.FourRoomsConfig(11, 2)), jax.random.key(3))
    assert m.obstacles.dtype == jnp.bool_ and m.obstacles.shape == (11, 11)
    for x, shape in ((m.start, (2,)), (m.goal, (2,)), (m.room, (11, 11)), (m.num_gaps, (4,))):
        assert x.dtype == jnp.int32 and x.shape == shape
    assert m.gap_segment.dtype == jnp.int32 and m.size == 11


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"size": 32}, "size"),
        ({"size": 5}, "size"),
        ({"size": 33.0}, "size"),
        ({"size": 9, "max_gaps": 4}, "max_gaps"),
        ({"max_gaps": -1}, "max_gaps"),
        ({"corner_cutting": 1}, "corner_cutting"),
    ],
)
def test_bad_config(kwargs, field):
    with pytest.raises(ValueError, match=field):
        fr.FourRoomsConfig(**kwargs)


def test_bad_inputs():
    with pytest.raises(ValueError, match="key"):
        fr.generate(0, CFG)
    with pytest.raises(ValueError, match="config"):
        fr.generate(jax.random.key(0), "33")
    gaps = jnp.ones((4, 3), bool)
    with pytest.raises(ValueError, match="start"):
        fr.make_map(gaps, jnp.array([4, 4]), jnp.array([1, 1]))  # the wall crossing
    with pytest.raises(ValueError, match="goal"):
        fr.make_map(gaps, jnp.array([1, 1]), jnp.array([1, 4]))  # a gap cell
    with pytest.raises(ValueError, match="gaps"):
        fr.make_map(jnp.ones((3, 3), bool), jnp.array([1, 1]), jnp.array([2, 2]))


def test_batched_map_rejected(maps):
    with pytest.raises(ValueError, match="fmap"):
        fr.room_masks(maps)


def test_compiles_once():
    @jax.jit
    @chex.assert_max_traces(n=1)
    def gen(keys):
        return jax.vmap(lambda k: fr.generate(k, CFG))(keys)

    chex.clear_trace_counter()
    for seed in range(3):
        gen(jax.random.split(jax.random.key(seed), 4)).obstacles.block_until_ready()


def test_room_membership():
    # Segment 1 open at row 1, segment 2 at col 5, segment 4 at col 3; segment 3 sealed.
    gaps = jnp.array([[1, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 1]], bool)
    m = fr.make_map(gaps, jnp.array([1, 1]), jnp.array([7, 7]))
    masks = np.asarray(fr.room_masks(m))
    member = masks.sum(0)
    np.testing.assert_array_equal(member[np.asarray(m.room) > 0], 1)
    np.testing.assert_array_equal(member[np.asarray(m.obstacles)], 0)
    for cell, rooms in (((1, 4), [1, 2]), ((4, 5), [2, 3]), ((4, 3), [1, 4])):
        np.testing.assert_array_equal(np.nonzero(masks[:, cell[0], cell[1]])[0] + 1, rooms)
        np.testing.assert_array_equal(fr.gap_rooms(m)[cell], rooms)
        np.testing.assert_array_equal(fr.rooms_at(m, jnp.array(cell)), masks[:, cell[0], cell[1]])
    np.testing.assert_array_equal(fr.gap_rooms(m)[2, 2], [0, 0])
    np.testing.assert_array_equal(m.num_gaps, [1, 1, 0, 1])


def test_resample_pair_keeps_walls(maps):
    m = jax.tree.map(jnp.asarray, _unbatch(maps, 0))
    resample = jax.jit(jax.vmap(fr.resample_pair, in_axes=(0, None)))
    pairs = resample(jax.random.split(jax.random.key(5), 10), m)
    np.testing.assert_array_equal(pairs.obstacles, np.broadcast_to(m.obstacles, (10, 33, 33)))
    assert len({tuple(g) for g in np.asarray(pairs.goal)}) > 5
