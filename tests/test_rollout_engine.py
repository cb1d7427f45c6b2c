"""The rollout engine: the BFS expert scores 100%, a two-step option is two cells and two steps, hits,
goals, cycles and budgets end rollouts, one compile per static budget, vmap equals the batched form."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import evaluation
from vin_jax.core import engine
from vin_jax.core.moves import MOVE_NAMES, MOVES
from vin_jax.domains import bfs, gridworld
from vin_jax.evaluation import outcomes
from vin_jax.options import grid_options as go

N, SIZE = 32, 8
GRID = engine.Executor(go.GRID_OPTIONS)


@jax.jit
def _maps(key):
    cfg = gridworld.GridWorldConfig(SIZE, SIZE, 12)
    return jax.vmap(lambda k: gridworld.generate(k, cfg))(jax.random.split(key, N))


def _const(action):
    return lambda obstacles, position, goal: jnp.int32(action)


def _labels(m):
    dist = jax.vmap(bfs.distance_map)(m.obstacles, m.goal)
    labels = jax.vmap(lambda o, d: bfs.expert_labels(bfs.optimal_actions(o, d)))(m.obstacles, dist)
    return dist, labels


def test_bucket_budget_rounds_up_to_a_multiple():
    assert [engine.bucket_budget(n) for n in (0, 1, 8, 9, 17)] == [8, 8, 8, 16, 24]
    assert engine.bucket_budget(17, 16) == 32
    with pytest.raises(ValueError, match="multiple"):
        engine.bucket_budget(3, 0)


def test_flat_rollouts_follow_the_bfs_expert_exactly():
    m = _maps(jax.random.key(0))
    dist, labels = _labels(m)
    length = np.asarray(dist[jnp.arange(N), m.start[:, 0], m.start[:, 1]])
    assert (length < bfs.UNREACHABLE).all() and length.max() >= 4
    run = jax.jit(
        jax.vmap(lambda lab, o, s, g: engine.rollout(evaluation.map_policy(lab), o, s, g, 24))
    )
    tr = jax.device_get(run(labels, m.obstacles, m.start, m.goal))
    met = evaluation.score_rollouts(tr, length)
    assert met.strict.all() and not tr.hit.any() and not tr.cycled.any()
    np.testing.assert_array_equal(tr.steps, length)
    np.testing.assert_array_equal(tr.decisions, length)  # every primitive step is a decision
    assert (tr.options == -1).all() and (tr.option_choices == 0).all()
    for i in range(N):
        n = int(length[i])
        pos = tr.positions[i]
        # Each move is the expert's label at the cell it leaves, the distance drops by one.
        np.testing.assert_array_equal(
            tr.moves[i, :n], np.asarray(labels[i])[pos[:n, 0], pos[:n, 1]]
        )
        d = np.asarray(dist[i])[pos[: n + 1, 0], pos[: n + 1, 1]]
        np.testing.assert_array_equal(d, np.arange(n, -1, -1))
        assert (pos[n:] == np.asarray(m.goal[i])).all() and (tr.moves[i, n:] == -1).all()


def test_a_two_step_option_moves_two_cells_in_two_primitive_steps():
    obstacles = jnp.zeros((6, 6), bool)
    s_s = go.NUM_PRIMITIVES + go.OPTION_NAMES.index("S+S")
    tr = engine.rollout(_const(s_s), obstacles, jnp.array([0, 0]), jnp.array([4, 0]), 8, GRID)
    np.testing.assert_array_equal(tr.positions[:5], [[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]])
    assert bool(tr.reached) and int(tr.steps) == 4
    assert int(tr.decisions) == 2 and int(tr.option_choices) == 2
    south = MOVE_NAMES.index("S")
    np.testing.assert_array_equal(tr.moves[:4], [south] * 4)
    np.testing.assert_array_equal(tr.choices[:4], [s_s, -1, s_s, -1])
    np.testing.assert_array_equal(tr.options[:4], [s_s - 8] * 4)
    # A knight-like option: its two moves differ, its end is its offset.
    o = go.OPTION_NAMES.index("E+SE")
    tr = engine.rollout(_const(8 + o), obstacles, jnp.array([0, 0]), jnp.array([5, 5]), 2, GRID)
    np.testing.assert_array_equal(tr.positions[2], go.OPTION_OFFSETS[o])
    np.testing.assert_array_equal(tr.moves, go.OPTION_MOVES[o])
    assert int(tr.steps) == 2 and int(tr.decisions) == 1


def test_hitting_an_obstacle_ends_the_rollout_and_is_reported():
    obstacles = jnp.zeros((5, 5), bool).at[2, 2].set(True)
    east = MOVE_NAMES.index("E")
    tr = engine.rollout(_const(east), obstacles, jnp.array([2, 0]), jnp.array([4, 4]), 10)
    assert bool(tr.hit) and not bool(tr.reached) and int(tr.steps) == 2
    assert (np.asarray(tr.positions)[1:] == [2, 1]).all()  # the blocked move leaves it at (2, 1)
    assert (np.asarray(tr.moves)[2:] == -1).all()
    # An option whose second move runs into the obstacle: one cell, two steps, a hit.
    e_e = 8 + go.OPTION_NAMES.index("E+E")
    tr = engine.rollout(_const(e_e), obstacles, jnp.array([2, 0]), jnp.array([4, 4]), 10, GRID)
    assert bool(tr.hit) and int(tr.steps) == 2 and tuple(np.asarray(tr.positions)[-1]) == (2, 1)
    # An action outside the executor's actions is a hit without a move.
    tr = engine.rollout(_const(8), obstacles, jnp.array([0, 0]), jnp.array([4, 4]), 10)
    assert bool(tr.hit) and int(tr.steps) == 1 and (np.asarray(tr.positions) == 0).all()


def test_budgets_static_and_per_rollout_are_respected():
    obstacles = jnp.zeros((5, 5), bool)
    # N on even rows, S on odd rows: oscillates forever without a hit.
    policy = lambda o, p, g: jnp.where(p[0] % 2 == 0, 0, 1)  # noqa: E731
    start, goal = jnp.array([2, 2]), jnp.array([4, 4])
    tr = engine.rollout(policy, obstacles, start, goal, 7)
    assert int(tr.steps) == 7 and not bool(tr.reached) and not bool(tr.hit)
    assert tr.positions.shape == (8, 2) and tr.moves.shape == (7,)
    run = jax.jit(jax.vmap(lambda b: engine.rollout(policy, obstacles, start, goal, 7, budget=b)))
    tr = run(jnp.array([0, 1, 3, 7]))
    np.testing.assert_array_equal(tr.steps, [0, 1, 3, 7])
    np.testing.assert_array_equal((np.asarray(tr.moves) >= 0).sum(1), [0, 1, 3, 7])
    with pytest.raises(ValueError, match="max_steps"):
        engine.rollout(policy, obstacles, start, goal, 0)


def test_early_exit_stops_at_the_goal_and_at_a_cycle_and_skips_finished_batches():
    obstacles = jnp.zeros((2, 5, 5), bool)
    calls = []

    def policy(o, p, g):  # S on rows 0-2, N below: a rollout that passes row 2 cycles there
        jax.debug.callback(lambda: calls.append(1))
        return jnp.where(p[:, 0] < 2, 1, jnp.where(p[:, 0] == 2, 1, 0))

    start = jnp.array([[0, 0], [0, 1]])
    goal = jnp.array([[2, 0], [4, 4]])  # the first is on its way, the second is never reached
    for early_exit, expect_calls in ((True, 4), (False, 20)):
        ex = engine.Executor(early_exit=early_exit)
        calls.clear()
        tr = jax.device_get(engine.batched_rollout(policy, obstacles, start, goal, 20, ex))
        jax.effects_barrier()
        assert len(calls) == expect_calls  # with early exit: steps until both are over, no more
        assert bool(tr.reached[0]) and int(tr.steps[0]) == 2 and not tr.cycled[0]
        if early_exit:  # (0,1) (1,1) (2,1) (3,1) back to (2,1): a revisit, a cycle
            assert bool(tr.cycled[1]) and int(tr.steps[1]) == 4 and not tr.reached[1]
            assert (np.asarray(tr.moves[:, 4:]) == -1).all()
        else:
            assert not tr.cycled.any() and int(tr.steps[1]) == 20


def test_vmap_of_one_rollout_equals_the_batched_rollout():
    m = _maps(jax.random.key(1))
    table = jax.random.randint(jax.random.key(2), (N, SIZE, SIZE), 0, go.NUM_ACTIONS)
    one = jax.jit(
        jax.vmap(lambda t, o, s, g: engine.rollout(evaluation.map_policy(t), o, s, g, 16, GRID))
    )(table, m.obstacles, m.start, m.goal)

    def batch_policy(o, p, g):
        return table[jnp.arange(N), p[:, 0], p[:, 1]]

    both = jax.jit(lambda o, s, g: engine.batched_rollout(batch_policy, o, s, g, 16, GRID))(
        m.obstacles, m.start, m.goal
    )
    chex.assert_trees_all_equal(one, both)
    assert 0 < int(both.hit.sum()) < N and int(both.option_choices.sum()) > 0  # not all trivial


def test_model_rollouts_compile_once_per_static_budget():
    traces = []

    def apply(params, obs, position):  # a 'model' whose plan is the BFS expert's
        traces.append(1)  # runs when traced, not when run
        goal, obstacles = obs[..., -2] > 0.5, obs[..., -1] > 0.5
        dist = jax.vmap(lambda o, g: bfs.multi_source_distance(o, g, True))(obstacles, goal)
        labels = jax.vmap(lambda o, d: bfs.expert_labels(bfs.optimal_actions(o, d)))(
            obstacles, dist
        )
        logits = jax.nn.one_hot(jnp.maximum(labels, 0), 8)
        return type("Out", (), {"policy_logits": logits, "logits": logits[:, 0, 0]})

    m = _maps(jax.random.key(3))
    dist, _ = _labels(m)
    length = np.asarray(dist[jnp.arange(N), m.start[:, 0], m.start[:, 1]])
    args = [np.asarray(x) for x in (m.obstacles, m.start, m.goal)]
    kw = dict(apply_fn=apply, include_agent=False, plan_once=True, executor=engine.MOVES_ONLY)
    for _ in range(2):  # the same static budget twice: one trace
        tr = outcomes.model_rollouts({}, *args, max_steps=engine.bucket_budget(20), **kw)
    assert len(traces) == 1 and (np.asarray(tr.steps) == length).all()
    outcomes.model_rollouts({}, *args, max_steps=engine.bucket_budget(4), **kw)
    assert len(traces) == 2
    # model_outcomes: 4 chunks of 8 pairs sorted by budget, one trace per distinct bucketed budget.
    buckets = {engine.bucket_budget(2 * int(x)) for x in np.sort(length).reshape(4, 8).max(1)}
    out = outcomes.model_outcomes(apply, {}, False, *args, 2 * length, chunk=8)
    assert len(traces) == 2 + len(buckets) and len(buckets) < 4
    np.testing.assert_array_equal(out.steps, length)
    assert out.reached.all() and out.positions is None


def test_executor_is_validated():
    with pytest.raises(ValueError, match="num_primitives"):
        engine.Executor(num_primitives=4)
    with pytest.raises(ValueError, match="option_set"):
        engine.Executor(num_primitives=0)
    with pytest.raises(ValueError, match="option_set"):
        engine.Executor(option_set="grid")
    assert GRID.num_actions == go.NUM_ACTIONS and engine.MOVES_ONLY.num_actions == len(MOVES)
    assert hash(GRID) == hash(engine.Executor(go.GRID_OPTIONS))  # a usable jit static argument
