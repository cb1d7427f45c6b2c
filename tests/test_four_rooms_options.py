import heapq
from collections import deque

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.core import moves
from vin_jax.domains import bfs
from vin_jax.domains import four_rooms as fr
from vin_jax.hierarchy import options as fo

U = bfs.UNREACHABLE


@jax.jit(static_argnums=1)
@chex.assert_max_traces(n=2)  # one per fixture batch shape: "big" and "small"
def _solve(fmaps, corner_cutting):
    """Batched: every option quantity and the SMDP expert, one compile per batch shape."""

    def one(m):
        model = fo.option_model(m, corner_cutting)
        return (
            model,
            fo.smdp_values(m, corner_cutting, model),
            fo.smdp_expert(m, corner_cutting, model),
            fo.option_availability(m),
            fo.decision_states(m),
        )

    return jax.vmap(one)(fmaps)


def _to_np(tree):
    return jax.tree.map(np.asarray, tree)


def _unbatch(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _case(maps, corner_cutting):
    model, values, path, avail, decision = _to_np(_solve(maps, corner_cutting))
    return _to_np(maps), model, values, path, avail, decision


def _hand_map(gaps, start, goal):
    return fr.make_map(jnp.array(gaps, bool), jnp.array(start), jnp.array(goal))


# 9 x 9 hand-made maps (solved without corner cutting): m = 4, segments of 3 cells (seg 1: col 4 rows 1-3; seg 2: row 4 cols 5-7;
# seg 3: col 4 rows 5-7; seg 4: row 4 cols 1-3).
HAND = {
    # Only segments 1 and 2 open: rooms 1 -> 2 -> 3 is the only route, 4 is sealed.
    "chain": ([[0, 1, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]], (1, 1), (7, 7)),
    # Segment 1 closed: options 0 and 3 never available.
    "no_s1": ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 1]], (2, 2), (2, 6)),
    # Start and goal in one room, everything open.
    "same": ([[1, 1, 1], [1, 1, 1], [1, 1, 1], [1, 1, 1]], (5, 5), (7, 7)),
    # Start on the goal.
    "at_goal": ([[1, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]], (2, 2), (2, 2)),
}


@pytest.fixture(scope="module")
def hand(small):
    """The hand-made maps, solved as the last entries of the "small" batch."""
    n = small[0].obstacles.shape[0]
    return {k: tuple(_unbatch(x, n - len(HAND) + i) for x in small) for i, k in enumerate(HAND)}


@pytest.fixture(scope="module")
def big():
    """12 maps of the paper's size (corner cutting)."""
    keys = jax.random.split(jax.random.key(0), 12)
    maps = jax.jit(jax.vmap(lambda k: fr.generate(k, fr.FourRoomsConfig())))(keys)
    return _case(maps, True)


@pytest.fixture(scope="module")
def small():
    """36 small random maps without corner cutting (sealed rooms, gaps next to the crossing),
    then the hand-made maps of ``HAND``."""
    cfg = fr.FourRoomsConfig(size=9, max_gaps=3, corner_cutting=False)
    keys = jax.random.split(jax.random.key(1), 36)
    maps = jax.jit(jax.vmap(lambda k: fr.generate(k, cfg)))(keys)
    hand = [_hand_map(*v) for v in HAND.values()]
    maps = jax.tree.map(lambda x, *h: jnp.concatenate([x, jnp.stack(h)]), maps, *hand)
    return _case(maps, False)


CASES = [("big", True), ("small", False)]


# --- independent NumPy references --------------------------------------------------------------


def _expected_regions(m):
    """Room r's cells: its room cells, and free cells with a cardinal neighbour in room r."""
    h, w = m.room.shape
    out = np.zeros((4, h, w), bool)
    for r in range(h):
        for c in range(w):
            if m.obstacles[r, c]:
                continue
            if m.room[r, c]:
                out[m.room[r, c] - 1, r, c] = True
                continue
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                k = m.room[r + dr, c + dc]
                if k:
                    out[k - 1, r, c] = True
    return out


def _legal(free, r, c, dr, dc, corner_cutting):
    h, w = free.shape

    def ok(a, b):
        return 0 <= a < h and 0 <= b < w and free[a, b]

    if not (ok(r, c) and ok(r + dr, c + dc)):
        return False
    return corner_cutting or not (dr and dc) or (ok(r + dr, c) and ok(r, c + dc))


def _region_bfs(region, targets, corner_cutting):
    dist = np.full(region.shape, U, np.int64)
    queue = deque()
    for r, c in zip(*np.nonzero(region & targets), strict=True):
        dist[r, c] = 0
        queue.append((r, c))
    while queue:
        r, c = queue.popleft()
        for dr, dc in moves.MOVES.tolist():
            if _legal(region, r, c, dr, dc, corner_cutting) and dist[r + dr, c + dc] == U:
                dist[r + dr, c + dc] = dist[r, c] + 1
                queue.append((r + dr, c + dc))
    return dist


def _follow(region, targets, dist, start, corner_cutting):
    """Lowest-index optimal moves from ``start``: (end, steps, cells visited)."""
    pos, cells = tuple(start), [tuple(start)]
    while not targets[pos]:
        for dr, dc in moves.MOVES.tolist():
            nxt = (pos[0] + dr, pos[1] + dc)
            if _legal(region, *pos, dr, dc, corner_cutting) and dist[nxt] == dist[pos] - 1:
                pos = nxt
                break
        else:
            raise AssertionError(f"stuck at {pos}")
        cells.append(pos)
    return pos, len(cells) - 1, cells


def _dijkstra(edges, source, goal):
    """Least cost source -> goal over ``edges[cell] = [(option, end, cost)]``."""
    best = {source: 0}
    heap = [(0, source)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == goal:
            return d
        if d > best[u]:
            continue
        for _, v, c in edges.get(u, []):
            if d + c < best.get(v, U):
                best[v] = d + c
                heapq.heappush(heap, (d + c, v))
    return U


def _edges(model, cell):
    out = []
    for o in range(fo.NUM_FOUR_ROOMS_OPTIONS):
        if model.cost[o][cell] < U:
            out.append((o, tuple(model.end[o][cell]), int(model.cost[o][cell])))
    return out


# --- tests -------------------------------------------------------------------------------------


def test_option_tables():
    pairs = set()
    for o in range(8):
        room, seg, to = fo.OPTION_ROOM[o], fo.OPTION_SEGMENT[o], fo.OPTION_TARGET_ROOM[o]
        assert sorted(fr.SEGMENT_ROOMS[seg - 1]) == sorted([room, to])
        pairs.add((room, to))
        assert fo.OPTION_NAMES[o] == f"room{room}->room{to}"
    assert len(pairs) == 8 and fo.OPTION_NAMES[fo.GOAL_OPTION] == "goal"
    # The paper's (1-based) option 5: from room 3 to the room 3 / room 4 gap.
    assert (fo.OPTION_ROOM[4], fo.OPTION_TARGET_ROOM[4]) == (3, 4)
    # Clockwise neighbour first: room 1 -> 2 -> 3 -> 4 -> 1.
    np.testing.assert_array_equal(fo.OPTION_TARGET_ROOM[0:8:2], [2, 3, 4, 1])


@pytest.mark.parametrize("name, cc", CASES)
def test_regions_targets_initiation(name, cc, request):
    maps, model, _, _, avail, _ = request.getfixturevalue(name)
    for i in range(maps.obstacles.shape[0]):
        m, mo = _unbatch(maps, i), _unbatch(model, i)
        rooms = _expected_regions(m)
        goal_room = m.room[tuple(m.goal)]
        for o in range(fo.NUM_FOUR_ROOMS_OPTIONS):
            if o == fo.GOAL_OPTION:
                region = rooms[goal_room - 1]
                targets = np.zeros_like(region)
                targets[tuple(m.goal)] = True
            else:
                region = rooms[fo.OPTION_ROOM[o] - 1]
                targets = m.gap_segment == fo.OPTION_SEGMENT[o]
            np.testing.assert_array_equal(mo.regions[o], region)
            np.testing.assert_array_equal(mo.targets[o], targets)
            np.testing.assert_array_equal(mo.initiation[o], region & ~targets)
        # Structural availability (segment has a gap) == the BFS finds a target.
        np.testing.assert_array_equal(avail[i], mo.cost < U)
        np.testing.assert_array_equal(avail[i], mo.available)


@pytest.mark.parametrize("name, cc", CASES)
def test_sub_controllers_match_reference(name, cc, request):
    maps, model, *_ = request.getfixturevalue(name)
    n = maps.obstacles.shape[0]
    for i in range(min(n, 12)):
        m, mo = _unbatch(maps, i), _unbatch(model, i)
        for o in range(fo.NUM_FOUR_ROOMS_OPTIONS):
            region, targets = mo.regions[o], mo.targets[o]
            dist = _region_bfs(region, targets, cc)
            np.testing.assert_array_equal(mo.distance[o], dist)
            # The documented claim: restricting to the region never lengthens a path here.
            full = _region_bfs(~m.obstacles, targets, cc)
            init = mo.initiation[o] & (dist < U)
            np.testing.assert_array_equal(dist[init], full[init])
            for r, c in zip(*np.nonzero(mo.available[o]), strict=True):
                end, steps, cells = _follow(region, targets, dist, (r, c), cc)
                assert steps == mo.cost[o, r, c] >= 1
                np.testing.assert_array_equal(mo.end[o, r, c], end)
                # Terminates at the first target reached; never leaves the region.
                assert not any(targets[p] for p in cells[:-1]) and targets[end]
                assert all(region[p] for p in cells)
            assert (mo.end[o][~mo.available[o]] == -1).all()
            assert (mo.cost[o][~mo.available[o]] == U).all()


def test_option_masking(hand):
    m, model, _, _, avail, _ = hand["no_s1"]
    assert not avail[[0, 3]].any() and not model.available[[0, 3]].any()
    # At the segment-4 gap (4, 1), in rooms 1 and 4: room 1's options, room 4's options, not the
    # ones whose target is that gap (1: room1->room4, 6: room4->room1).
    got = np.asarray(jax.jit(fo.option_available)(_hand_map(*HAND["no_s1"]), jnp.array([4, 1])))
    np.testing.assert_array_equal(np.nonzero(got)[0], [7])  # room4->room3 (0 closed, 1/6 own)
    np.testing.assert_array_equal(avail[:, 4, 1], got)
    # The goal option lives in the goal's room (room 2) only.
    np.testing.assert_array_equal(avail[8], model.regions[8] & ~model.targets[8])
    assert avail[8][m.room == 2].sum() == 9 - 1 and not avail[8][m.room == 1].any()
    # Walls: nothing.
    assert not avail[:, 0, 0].any() and not avail[:, 4, 4].any()


def test_chain_map_option_path_equals_bfs(hand):
    m, model, values, path, _, decision = hand["chain"]
    bfs_dist = bfs.numpy_bfs(m.obstacles, m.goal, corner_cutting=False)[tuple(m.start)]
    assert path.length == 3 and path.cost == bfs_dist
    np.testing.assert_array_equal(path.options[:3], [0, 2, 8])
    np.testing.assert_array_equal(path.cells[1], (2, 4))  # the only segment-1 gap
    np.testing.assert_array_equal(path.cells[2], (4, 7))  # the only segment-2 gap
    assert (path.options[3:] == -1).all() and (path.costs[3:] == 0).all()
    assert decision.sum() == 1 + 2 + 1  # start, two gaps, goal
    # Room 4 is sealed off from the goal: no option path from it.
    assert (values.value[m.room == 4] == U).all() and (values.label[m.room == 4] == -1).all()


def test_same_room_and_start_on_goal(hand):
    m, _, values, path, _, _ = hand["same"]
    assert path.length == 1 and path.options[0] == fo.GOAL_OPTION
    assert (
        path.cost == bfs.numpy_bfs(m.obstacles, m.goal, corner_cutting=False)[tuple(m.start)] == 2
    )
    _, _, values, path, _, _ = hand["at_goal"]
    assert path.length == 0 and path.cost == 0 and (path.options == -1).all()


@pytest.mark.parametrize("name, cc", CASES)
def test_smdp_matches_dijkstra(name, cc, request):
    maps, model, values, path, _, decision = request.getfixturevalue(name)
    for i in range(maps.obstacles.shape[0]):
        m, mo, v, p = (_unbatch(x, i) for x in (maps, model, values, path))
        goal = tuple(m.goal)
        nodes = [tuple(x) for x in np.argwhere(decision[i])]
        edges = {u: _edges(mo, u) for u in nodes}
        for u in nodes:
            for _, e, _ in edges[u]:
                assert decision[i][e]  # options end on decision states
        to_goal = {u: _dijkstra(edges, u, goal) for u in nodes}
        start = tuple(m.start)
        assert p.cost == to_goal[start] == v.value[start] < U
        for u in nodes:
            assert v.value[u] == to_goal[u]
            if u == goal or to_goal[u] == U:
                continue
            q = [c + to_goal[e] if to_goal[e] < U else U for _, e, c in edges[u]]
            expected_q = np.full(fo.NUM_FOUR_ROOMS_OPTIONS, U)
            expected_q[[o for o, _, _ in edges[u]]] = q
            np.testing.assert_array_equal(v.q[(slice(None), *u)], expected_q)
            best = [o for (o, _, _), x in zip(edges[u], q, strict=True) if x == to_goal[u]]
            assert v.label[u] == min(best)  # lowest-index tie-break
        # The path: consistent with the option outcomes, ends at the goal.
        k = int(p.length)
        assert (k >= 1 or start == goal) and p.costs[:k].sum() == p.cost
        for t in range(k):
            o, cell = p.options[t], tuple(p.cells[t])
            np.testing.assert_array_equal(p.cells[t + 1], mo.end[o][cell])
            assert p.costs[t] == mo.cost[o][cell]
        np.testing.assert_array_equal(p.cells[k:], np.broadcast_to(m.goal, p.cells[k:].shape))


@pytest.mark.parametrize("name, cc", CASES)
def test_smdp_cost_vs_bfs(name, cc, request):
    maps, _, _, path, _, _ = request.getfixturevalue(name)
    same_room = 0
    for i in range(maps.obstacles.shape[0]):
        m, p = _unbatch(maps, i), _unbatch(path, i)
        d = bfs.numpy_bfs(m.obstacles, m.goal, cc)[tuple(m.start)]
        assert p.cost >= d
        same = m.room[tuple(m.start)] == m.room[tuple(m.goal)]
        if same and tuple(m.start) != tuple(m.goal):
            same_room += 1
            assert p.cost == d and p.length == 1 and p.options[0] == fo.GOAL_OPTION
    assert same_room > 0


_step = jax.jit(moves.step, static_argnums=3)


@pytest.mark.parametrize("name, cc", CASES)
def test_execute_expert_with_primitive_steps(name, cc, request):
    maps, model, _, path, _, _ = request.getfixturevalue(name)
    for i in range(min(maps.obstacles.shape[0], 6)):
        m, mo, p = (_unbatch(x, i) for x in (maps, model, path))
        pos, total = np.asarray(m.start), 0
        for t in range(int(p.length)):
            o = int(p.options[t])
            assert mo.available[o][tuple(pos)]
            steps = 0
            while mo.labels[o][tuple(pos)] >= 0:
                new, blocked = _step(m.obstacles, pos, mo.labels[o][tuple(pos)], cc)
                assert not blocked
                pos, steps = np.asarray(new), steps + 1
                assert steps <= mo.cost[o].max(initial=0) + 1
            assert mo.targets[o][tuple(pos)]  # terminated on a target
            assert steps == p.costs[t]
            np.testing.assert_array_equal(pos, p.cells[t + 1])
            total += steps
        np.testing.assert_array_equal(pos, m.goal)
        assert total == p.cost


def test_compiles_once_and_batch_order(big):
    maps, *_, path, _, _ = big
    order = np.array([3, 1, 2, 0, 11, 10, 9, 8, 7, 6, 5, 4])
    again = _solve(jax.tree.map(lambda x: jnp.asarray(x)[order], maps), True)  # no retrace
    chex.assert_trees_all_equal(_to_np(again[2]), jax.tree.map(lambda x: x[order], path))


def test_dtypes_and_shapes(big):
    p = _unbatch(big[3], 0)
    assert p.cells.shape == (62, 2) and p.options.shape == (61,) and p.costs.shape == (61,)
    assert p.length.shape == p.cost.shape == ()
    for x in p:
        assert x.dtype == np.int32
    m = jax.tree.map(jnp.asarray, _unbatch(big[0], 0))
    end, cost = jax.eval_shape(fo.option_outcomes, m)
    assert end.shape == (9, 33, 33, 2) and end.dtype == jnp.int32
    assert cost.shape == (9, 33, 33) and cost.dtype == jnp.int32
    v = jax.eval_shape(fo.smdp_values, m)
    assert v.value.shape == v.label.shape == (33, 33) and v.q.shape == (9, 33, 33)
    assert jax.eval_shape(fo.option_available, m, m.start).shape == (9,)


def test_bad_inputs(big):
    maps = jax.tree.map(jnp.asarray, big[0])
    m = _unbatch(maps, 0)
    with pytest.raises(ValueError, match="position"):
        fo.option_available(m, jnp.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="position"):
        fo.option_available(m, jnp.array([1, 2, 3]))
    with pytest.raises(ValueError, match="fmap"):
        fo.smdp_expert(maps)
    with pytest.raises(ValueError, match="fmap"):
        fo.option_targets(m.obstacles)
