"""Options induced from a rooms world's map (vin_jax.hierarchy.induced): the report's 9 four-rooms
options as a special case, exact option-level plans, option models read off action maps, the
executor's learned termination, and errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.domains import bfs
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import rooms_eval as re_
from vin_jax.hierarchy import rooms_plan as rp

# Compile-bound (small maps, many programs): 73 s optimised, 58 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

N = 3  # cells per room side: four-rooms size 2 N + 3 = 9
FR = fr.FourRoomsConfig(size=2 * N + 3, max_gaps=N)


def _paste(window, origin, shape):
    out = np.zeros(shape, window.dtype) if window.dtype == bool else np.full(shape, -1)
    w = window.shape[0]
    for i in range(w):
        for j in range(w):
            r, c = origin[0] + i, origin[1] + j
            if 0 <= r < shape[0] and 0 <= c < shape[1]:
                out[r, c] = window[i, j]
    return out


@pytest.fixture(scope="module")
def four_maps():
    keys = jax.random.split(jax.random.key(0), 12)
    return jax.tree.map(np.asarray, jax.vmap(lambda k: fr.generate(k, FR))(keys))


def test_four_rooms_options_are_the_segment_options(four_maps):
    spec = ind.OptionSpec(2, 2, N, "segment")
    origin = ind.geometry(spec)[0]
    for i in range(len(four_maps.goal)):
        fmap = jax.tree.map(lambda x, i=i: x[i], four_maps)
        model = jax.tree.map(np.asarray, fo.option_model(fmap, FR.corner_cutting))
        win = jax.tree.map(np.asarray, ind.room_windows(fmap.obstacles, fmap.goal, spec))
        labels = np.asarray(ind.window_expert(jax.tree.map(jnp.asarray, win)).labels)
        shape = fmap.obstacles.shape
        slots = [tuple(s) for s in ind.FOUR_ROOMS_SLOTS]
        goal_room = {1: 0, 2: 1, 3: 3, 4: 2}[int(fmap.room[tuple(fmap.goal)])]
        slots.append((goal_room, spec.goal_slot))
        for o, (room, slot) in enumerate(slots):
            region = _paste(win.region[room], origin[room], shape)
            np.testing.assert_array_equal(region, model.regions[o], err_msg=f"option {o}")
            targets = _paste(win.targets[room, slot], origin[room], shape)
            np.testing.assert_array_equal(targets, model.targets[o], err_msg=f"option {o}")
            assert win.exists[room, slot] == model.available[o].any()
            # The same sub-policy: the BFS expert's move wherever the option can start.
            moves = _paste(labels[room, slot], origin[room], shape)
            start = model.available[o]
            np.testing.assert_array_equal(moves[start], model.labels[o][start])
            assert (moves[model.targets[o] & model.regions[o]] == ind.STOP).all()


def test_four_rooms_segment_plan_is_the_smdp_expert(four_maps):
    spec = ind.OptionSpec(2, 2, N, "segment")
    plans = re_.hierarchy_plans(
        None, jnp.asarray(four_maps.obstacles), jnp.asarray(four_maps.goal), config=None,
        spec=spec,
    )  # fmt: skip
    room_cells = four_maps.room[0] > 0
    for i in range(len(four_maps.goal)):
        fmap = jax.tree.map(lambda x, i=i: x[i], four_maps)
        expected = np.asarray(fo.smdp_values(fmap, FR.corner_cutting).value)
        got = np.asarray(plans.value[i])
        np.testing.assert_array_equal(got[room_cells], expected[room_cells])


def _rooms_maps(cfg, n, seed):
    keys = jax.random.split(jax.random.key(seed), n)
    return jax.tree.map(np.asarray, jax.vmap(lambda k: rw.generate(k, cfg))(keys))


def test_door_options_plan_shortest_paths():
    cfg = rw.RoomsConfig(3, 3, N, 2)
    maps = _rooms_maps(cfg, 24, 1)
    spec = ind.OptionSpec(3, 3, N, "door", 2)
    r = re_.evaluate(None, None, maps.obstacles, maps.start, maps.goal, spec, option_cap=16)
    assert r["reached"].all()
    np.testing.assert_array_equal(r["steps"], r["length"])  # one option per doorway: exact
    assert (r["early"] == 0).all() and (r["capped"] == 0).all()
    # Decisions: one per doorway passed plus the goal option.
    assert (r["decisions"] >= 1).all() and (r["decisions"] > 1).any()
    # The segment options (nearest doorway of a wall) are not exact on the same pairs.
    seg = re_.evaluate(
        None, None, maps.obstacles, maps.start, maps.goal, ind.OptionSpec(3, 3, N, "segment"),
        option_cap=16,
    )  # fmt: skip
    assert seg["reached"].all() and (seg["steps"] >= r["steps"]).all()


def test_option_model_follows_the_action_map():
    from vin_jax.core.moves import MOVES

    move = {tuple(d): a for a, d in enumerate(MOVES.tolist())}
    cfg = rw.RoomsConfig(1, 2, N, 2)
    doors = np.zeros((1, N), bool)
    doors[0, [0, 2]] = True  # rows 1 and 3 of the wall at column 4
    start, goal = (2, 1), (2, 7)
    m = rw.make_map(doors, start, goal, cfg)
    spec = ind.OptionSpec(1, 2, N, "door", 2)
    win = ind.room_windows(m.obstacles, m.goal, spec)
    ex = ind.expert_actions(win)
    model = rp.option_models(ex, win, spec)
    up, down = 2, 3  # room 1's slots of its east doorways (direction E = 1, D = 2)
    wr, wc = start[0] + 1, start[1] + 1  # window origin (-1, -1)
    assert int(model.cost[0, down, wr, wc]) == 3  # (2,1) -> (3,2) -> (3,3) -> door (3,4)
    assert int(model.end[0, down, wr, wc]) == 3 * 9 + 4
    # A loop never ends: UNREACHABLE.
    loop = ex.at[0, down, wr, wc].set(move[(0, 1)]).at[0, down, wr, wc + 1].set(move[(0, -1)])
    assert int(rp.option_models(loop, win, spec).cost[0, down, wr, wc]) == bfs.UNREACHABLE
    # A STOP before the doorway ends the option there (an early termination).
    dr, dc = MOVES[int(ex[0, up, wr, wc])]
    p1 = (start[0] + int(dr), start[1] + int(dc))  # the expert's first cell toward (1, 4)
    early = ex.at[0, up, p1[0] + 1, p1[1] + 1].set(ind.STOP)
    mod = rp.option_models(early, win, spec)
    assert int(mod.cost[0, up, wr, wc]) == 1 and int(mod.end[0, up, wr, wc]) == p1[0] * 9 + p1[1]
    # The plan takes it (a tie with the lower slot), then the lower doorway, then the goal, and
    # the executor stops it there too: 3 options, 1 early termination, still shortest.
    plan = rp.smdp_plan(early, win, m.goal, spec)
    assert int(plan.choice[start]) == up
    tr = re_.hierarchy_rollouts(
        jax.tree.map(lambda x: x[None], plan), m.obstacles[None], m.start[None], m.goal[None],
        jnp.array([20]), spec=spec, executor=rp.rooms_executor("door", 2, 16), max_steps=24,
    )  # fmt: skip
    assert bool(tr.reached[0]) and int(tr.steps[0]) == 6
    early_count = re_.early_terminations(tr, np.asarray(ind.geometry(spec)[2]), None)
    assert int(early_count[0]) == 1 and int(tr.decisions[0]) == 3
    np.testing.assert_array_equal(np.asarray(tr.positions[0, 1]), p1)


def test_check_door_counts_and_spec_errors():
    spec = ind.OptionSpec(2, 2, N, "door", 1)
    ob = np.asarray(
        rw.make_map(np.ones((4, N), bool), (1, 1), (5, 5), rw.RoomsConfig(2, 2, N, N)).obstacles
    )
    with pytest.raises(ValueError, match="obstacles: row 0 has 3 doorways in one wall"):
        ind.check_door_counts(ob[None], spec)
    ind.check_door_counts(ob[None], ind.OptionSpec(2, 2, N, "segment", 1))
    with pytest.raises(ValueError, match="mode: expected one of"):
        ind.OptionSpec(2, 2, N, "rooms")
    with pytest.raises(ValueError, match="door_slots: expected an int in"):
        ind.OptionSpec(2, 2, N, "door", N + 1)
    with pytest.raises(ValueError, match="not a rooms world"):
        ind.OptionSpec.for_shape((10, 9), N)
