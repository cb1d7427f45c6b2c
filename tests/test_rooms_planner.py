"""The rooms hierarchy as a planner (vin_jax.planners.rooms): the planner protocol's
prepare / decide / executor / check_maps on rooms worlds of several sizes, and its errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.core import engine
from vin_jax.domains import bfs
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import rooms_controller as rc
from vin_jax.hierarchy import rooms_plan as rp
from vin_jax.planners.hierarchy import HierarchyPlanner

# Compile-bound (small maps, many programs): 96 s optimised, 66 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

N = 3


def _maps(rows, cols, n, seed, doors=2):
    cfg = rw.RoomsConfig(rows, cols, N, doors)
    keys = jax.random.split(jax.random.key(seed), n)
    return jax.tree.map(np.asarray, jax.vmap(lambda k: rw.generate(k, cfg))(keys))


def _rollout(planner, obstacles, goal, start, budget):
    """What vin_jax.plan does with a protocol planner: prepare per row, decide, execute."""
    planner.check_maps(obstacles, goal)
    maps = planner.prepare(jnp.asarray(obstacles), jnp.asarray(goal), corner_cutting=True)

    def policy(ob, positions, goals):
        return planner.decide(maps, ob, positions, goals)

    return engine.batched_rollout(
        policy, jnp.asarray(obstacles), jnp.asarray(start), jnp.asarray(goal),
        engine.bucket_budget(budget), planner.executor(corner_cutting=True), maps.ctx,
    )  # fmt: skip


@pytest.mark.parametrize("rows,cols", [(2, 2), (1, 3), (3, 2)])
def test_expert_planner_is_exact_on_any_size(rows, cols):
    m = _maps(rows, cols, 6, rows * 10 + cols)
    planner = HierarchyPlanner.rooms_expert(room_size=N, door_slots=2)
    tr = _rollout(planner, m.obstacles, m.goal, m.start, 64)
    length = [
        bfs.numpy_bfs(o, g)[tuple(s)] for o, g, s in zip(m.obstacles, m.goal, m.start, strict=True)
    ]
    assert np.asarray(tr.reached).all()
    np.testing.assert_array_equal(np.asarray(tr.steps), length)
    maps = planner.prepare(jnp.asarray(m.obstacles), jnp.asarray(m.goal))
    # The value is minus the option-level cost-to-go: minus the BFS distance at the starts.
    v = np.asarray(maps.value)[np.arange(6), m.start[:, 0], m.start[:, 1]]
    np.testing.assert_array_equal(v, -np.asarray(length, np.float32))
    assert maps.actions is None


def test_learned_planner_is_a_pytree_and_jits():
    cfg = rc.sub_config(N, l_h=4)
    params = rc.init_subcontroller(jax.random.key(0), cfg, N)
    planner = HierarchyPlanner.rooms(cfg, params, room_size=N, door_slots=2, metadata={"note": "x"})
    leaves = jax.tree.leaves(planner)
    assert len(leaves) == len(jax.tree.leaves(params))
    m = _maps(2, 2, 2, 3)

    @jax.jit
    def values(p, ob, g):
        return p.prepare(ob, g).value

    out = values(planner, jnp.asarray(m.obstacles), jnp.asarray(m.goal))
    assert out.shape == m.obstacles.shape and out.dtype == jnp.float32
    again = jax.tree.unflatten(jax.tree.structure(planner), leaves)
    assert again.metadata == {"note": "x"} and again.sub_config == cfg


def test_check_maps_errors():
    planner = HierarchyPlanner.rooms_expert(room_size=N, door_slots=2)
    m = _maps(2, 2, 2, 5)
    planner.check_maps(m.obstacles, m.goal)
    with pytest.raises(ValueError, match="obstacles: a 20x20 grid is not a rooms world"):
        planner.check_maps(np.zeros((1, 20, 20), bool), np.array([[1, 1]]))
    ob = m.obstacles.copy()
    ob[0, 1, 1] = True
    with pytest.raises(ValueError, match="obstacles: row 0 is not a rooms world"):
        planner.check_maps(ob, m.goal)
    door = np.argwhere(m.door[0] > 0)[0]
    with pytest.raises(ValueError, match="goal: row 1 .* is not a room cell"):
        planner.check_maps(m.obstacles, np.stack([m.goal[0], door]))
    full = np.asarray(
        rw.make_map(np.ones((4, N), bool), (1, 1), (5, 5), rw.RoomsConfig(2, 2, N, N)).obstacles
    )
    with pytest.raises(ValueError, match="doorways in one wall"):
        planner.check_maps(full[None], np.array([[1, 1]]))
    with pytest.raises(ValueError, match="sub_config: give both"):
        HierarchyPlanner.rooms(rc.sub_config(N), None)
    with pytest.raises(ValueError, match="sub_config: expected a rooms sub-controller"):
        HierarchyPlanner.rooms(rc.sub_config(N).__class__(k=3), {})


def test_vin_jax_plan_rolls_it_out():
    import vin_jax

    m = _maps(2, 3, 5, 9)
    planner = HierarchyPlanner.rooms_expert(room_size=N, door_slots=2)
    assert vin_jax.planners.is_planner(planner)
    res = vin_jax.plan(planner, m.obstacles, start=m.start, goal=m.goal)
    assert res.reached.all()
    np.testing.assert_array_equal(res.steps, res.length)
    assert (res.decisions >= 1).all() and res.path.shape[0] == 5
    with pytest.raises(ValueError, match="not a rooms world"):
        vin_jax.plan(planner, np.zeros((12, 12), bool), start=(2, 2), goal=(1, 1))


def _learned(mode="door", door_slots=2, seed=0):
    cfg = rc.sub_config(N, l_h=4)
    params = rc.init_subcontroller(jax.random.key(seed), cfg, N)
    noise = jax.random.normal(jax.random.key(seed + 1), params["q_v"].shape) * 0.3
    params = dict(params, q_v=params["q_v"] + noise)  # a sub-controller that errs
    return HierarchyPlanner.rooms(cfg, params, room_size=N, mode=mode, door_slots=door_slots)


@pytest.mark.parametrize("mode,slots", [("door", 2), ("segment", 1)])
def test_a_query_on_the_map_cache_is_the_whole_map_plan(mode, slots):
    """Once per map (the doorway options need no goal), the goal's room per query: the plan is
    bit for bit the smdp_plan of the map's windows with the goal, learned or expert."""
    m = _maps(3, 2, 6, 21)
    for planner in (_learned(mode, slots), HierarchyPlanner.rooms_expert(N, mode, slots)):
        spec = planner.options.spec(m.obstacles.shape)

        def whole(ob, g, planner=planner, spec=spec):
            win = ind.room_windows(ob, g, spec)
            plan = rp.smdp_plan(planner.options.option_actions(planner, win, True), win, g, spec)
            return rp.rollout_context(plan, spec)

        want = jax.jit(jax.vmap(whole))(jnp.asarray(m.obstacles), jnp.asarray(m.goal))
        cache = jax.jit(planner.prepare_map)(jnp.asarray(m.obstacles[0]))
        goals = jnp.asarray(m.goal)
        got = jax.jit(jax.vmap(planner.prepare_query, in_axes=(None, 0)))(cache, goals).ctx
        for g_leaf, w_leaf in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_array_equal(np.asarray(g_leaf)[0], np.asarray(w_leaf)[0])
        # Map 0's cache with the goals of the other maps is not their plan (a can-fail check).
        assert not np.array_equal(np.asarray(got.choice)[1:], np.asarray(want.choice)[1:])


def test_plan_computes_one_cache_per_map_and_matches_the_per_row_path(monkeypatch):
    import vin_jax
    from vin_jax.planners import core

    m = _maps(2, 2, 3, 31)
    # 3 maps x 5 goals each, rows shuffled: plan groups them by map.
    rng = np.random.default_rng(0)
    obstacles, start, goal = [], [], []
    for i in range(3):
        free = np.argwhere(m.room[i] > 0)
        for _ in range(5):
            s, g = free[rng.choice(len(free), 2, replace=False)]
            obstacles.append(m.obstacles[i])
            start.append(s)
            goal.append(g)
    order = rng.permutation(15)
    obstacles, start, goal = (np.asarray(x)[order] for x in (obstacles, start, goal))
    planner = _learned()
    calls = []
    real = core._prepare_map_jit
    monkeypatch.setattr(core, "_prepare_map_jit", lambda *a: calls.append(1) or real(*a))
    res = vin_jax.plan(planner, obstacles, start=start, goal=goal, budget=40)
    assert len(calls) == 3  # one cache per distinct map
    fn = jax.jit(vin_jax.plan_fn(planner, max_steps=res.path.shape[1] - 1))
    want = fn(jnp.asarray(obstacles), start=jnp.asarray(start), goal=jnp.asarray(goal))
    np.testing.assert_array_equal(res.steps, np.minimum(np.asarray(want.steps), 40))
    np.testing.assert_array_equal(res.decisions, np.asarray(want.decisions))
    np.testing.assert_array_equal(res.path[:, :41], np.asarray(want.path)[:, :41])


def test_a_world_of_one_room_has_no_doorway_and_plans_its_goal_option():
    import vin_jax

    m = _maps(1, 1, 4, 41)
    planner = HierarchyPlanner.rooms_expert(room_size=N, door_slots=2)
    res = vin_jax.plan(planner, m.obstacles, start=m.start, goal=m.goal)
    assert res.reached.all()
    np.testing.assert_array_equal(res.steps, res.length)  # the goal option alone: exact
    assert (res.decisions == 1).all()
