"""Grid options: the 16 two-move options against brute force, the option-aware expert, its
dataset, and the option-aware rollout on hand-made maps (also with table-based options)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from option_helpers import flat_dataset, py_move, py_option, random_maps

from vin_jax import evaluation
from vin_jax.core import engine, option_set
from vin_jax.core.moves import MOVES
from vin_jax.domains import bfs
from vin_jax.options import data as option_data
from vin_jax.options import grid_options as options
from vin_jax.options import rollout as option_rollout

# --- the options ---------------------------------------------------------------------------


def _engine_rollout(policy, obstacles, start, goal, max_steps, corner_cutting=True, *,
                    option_set=None, ctx=None, num_primitives=8):  # fmt: skip
    """The one engine's rollout with an executor over ``option_set`` (default: the grid options)."""
    opts = option_rollout.grid_executor().option_set if option_set is None else option_set
    executor = engine.Executor(opts, num_primitives, corner_cutting)
    return engine.rollout(policy, obstacles, start, goal, max_steps, executor, ctx)


def test_options_are_the_distance_2_ring_in_row_major_order():
    off = options.OPTION_OFFSETS
    assert off.shape == (16, 2) and (np.abs(off).max(1) == 2).all()
    assert len({tuple(o) for o in off.tolist()}) == 16
    assert off.tolist() == sorted(off.tolist())  # row-major
    deltas = MOVES[options.OPTION_MOVES]  # [16, 2 moves, 2]
    np.testing.assert_array_equal(deltas.sum(1), off)
    # The two moves never point against each other; the first is trunc(offset / 2).
    assert (deltas[:, 0] * deltas[:, 1] >= 0).all()
    np.testing.assert_array_equal(deltas[:, 0], np.trunc(off / 2))
    assert options.OPTION_NAMES[2] == "N+N" and options.ACTION_NAMES[8 + 3] == "N+NE"
    np.testing.assert_array_equal(options.ACTION_OFFSETS[8:], off)


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_option_feasibility_and_end_cells_match_brute_force(corner_cutting):
    obstacles, _, _ = random_maps(0, 6, 7, 18)
    hand = np.zeros((5, 5), bool)
    hand[1, 2] = hand[2, 1] = True  # a blocked corner next to (1, 1) and (2, 2)
    feasible_fn = jax.jit(options.option_feasible, static_argnums=1)
    for obs in [*obstacles, hand]:
        feasible = np.asarray(feasible_fn(obs, corner_cutting))
        h, w = obs.shape
        for r in range(h):
            for c in range(w):
                for o in range(16):
                    end, ok = py_option(obs, (r, c), o, corner_cutting)
                    assert feasible[r, c, o] == ok, (r, c, o)
                    if ok:
                        assert end == (
                            r + options.OPTION_OFFSETS[o, 0],
                            c + options.OPTION_OFFSETS[o, 1],
                        )
    feasible = np.asarray(feasible_fn(hand, corner_cutting))
    se_se = 8 + 15  # (0, 0) -> (2, 2) passes the blocked corner at (1, 1) -> (2, 2)
    assert feasible[0, 0, se_se - 8] == corner_cutting
    both = np.asarray(options.action_feasible(jnp.asarray(hand), corner_cutting))
    assert both.shape == (5, 5, 24) and (both[..., 8:] == feasible).all()


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_expert_optimal_sets_labels_and_paths(corner_cutting):
    obstacles, start, goal = random_maps(1, 8, 8, 22, corner_cutting)

    @jax.jit
    def expert(o, s, g):
        dist = bfs.distance_map(o, g, corner_cutting)
        opt = options.optimal_actions(o, dist, corner_cutting)
        labels = options.expert_labels(opt)
        return dist, opt, labels, options.expert_path(labels, s, 64)

    for obs, s, g in zip(obstacles, start, goal, strict=True):
        dist, opt, labels, path = expert(obs, s, g)
        dist, opt, labels = np.asarray(dist), np.asarray(opt), np.asarray(labels)
        ref = bfs.numpy_bfs(obs, g, corner_cutting)
        np.testing.assert_array_equal(dist, ref)
        h, w = obs.shape
        for r in range(h):
            for c in range(w):
                d = ref[r, c]
                want = np.zeros(24, bool)
                if 0 < d < bfs.UNREACHABLE:
                    for a in range(8):
                        end, ok = py_move(obs, (r, c), a, corner_cutting)
                        want[a] = ok and ref[end] == d - 1
                    for o in range(16):
                        end, ok = py_option(obs, (r, c), o, corner_cutting)
                        want[8 + o] = ok and ref[end] == d - 2
                np.testing.assert_array_equal(opt[r, c], want, err_msg=str((r, c)))
                # Lowest-index optimal option if any, else lowest-index optimal move.
                lab = (
                    8 + int(np.argmax(want[8:]))
                    if want[8:].any()
                    else (int(np.argmax(want[:8])) if want.any() else -1)
                )
                assert labels[r, c] == lab
        # The expert's trajectory reaches the goal in exactly the BFS distance.
        n = int(path.decisions)
        pos = np.asarray(path.positions)
        assert tuple(pos[n]) == tuple(g) and int(path.steps) == ref[tuple(s)]
        acts = np.asarray(path.actions)
        assert (acts[:n] >= 0).all() and (acts[n:] == -1).all()
        for t in range(n):
            d = ref[tuple(pos[t])]
            assert ref[tuple(pos[t + 1])] == d - options.ACTION_COST[acts[t]]
            assert opt[pos[t][0], pos[t][1], acts[t]]


def test_expert_validates_inputs():
    with pytest.raises(ValueError, match="optimal"):
        options.expert_labels(jnp.zeros((3, 3, 8), bool))
    with pytest.raises(ValueError, match="max_decisions"):
        options.expert_path(jnp.zeros((3, 3), jnp.int32), jnp.array([0, 0]), 0)
    with pytest.raises(ValueError, match="kernel"):
        options.metacontroller_config("7x7")
    with pytest.raises(ValueError, match="l_q"):
        options.metacontroller_config("3x3", l_q=8)
    cfg = options.metacontroller_config("3x3_dilated", l_q=30, k=5)
    assert (cfg.kernel_size, cfg.dilation, cfg.num_actions, cfg.resolved_head) == (
        3,
        2,
        24,
        "linear",
    )
    assert options.metacontroller_config().resolved_head == "direct"


# --- the dataset ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flat():
    return flat_dataset()


def test_option_dataset_holds_the_expert_decision_states(flat):
    compiled = option_data._decisions._cache_size()
    ds = option_data.option_dataset(flat, chunk=20)  # chunks of 20 pairs, the last one padded
    assert option_data._decisions._cache_size() <= compiled + 1  # one shape for every chunk
    assert ds.optimal.shape == (ds.num_samples, 24) and ds.optimal.dtype == np.bool_
    assert ds.label.dtype == np.int32 and 0 <= ds.label.min() and ds.label.max() < 24
    np.testing.assert_array_equal(ds.length, flat.length)
    pair = np.asarray(ds.sample_pair)
    assert (np.diff(pair) >= 0).all() and len(np.unique(pair)) == ds.num_pairs
    first = np.searchsorted(pair, np.arange(ds.num_pairs))
    np.testing.assert_array_equal(ds.position[first], ds.start)
    assert ds.optimal[np.arange(ds.num_samples), ds.label].all()
    for i in range(ds.num_samples):
        p = pair[i]
        obs = flat.obstacles[flat.pair_map[p]]
        ref = bfs.numpy_bfs(obs, flat.goal[p])
        assert ds.distance[i] == ref[tuple(ds.position[i])]
        # The next sample of the pair (or the goal) is where the label leads.
        nxt = ds.position[i + 1] if i + 1 < ds.num_samples and pair[i + 1] == p else flat.goal[p]
        np.testing.assert_array_equal(nxt, ds.position[i] + options.ACTION_OFFSETS[ds.label[i]])
    # One decision per option step saves samples; options are labelled whenever optimal.
    assert ds.num_samples < flat.num_samples
    has_option = ds.optimal[:, 8:].any(1)
    assert ((ds.label >= 8) == has_option).all()
    summary = option_data.option_summary(ds)
    assert summary["samples"] == ds.num_samples and 0 < summary["option_label_fraction"] <= 1
    with pytest.raises(ValueError, match="BFS distance"):
        option_data.option_dataset(flat.replace(length=np.asarray(flat.length) + 1))


# --- rollouts ------------------------------------------------------------------------------


def const_policy(action):
    return lambda obstacles, position, goal: jnp.int32(action)


def _roll(obs, start, goal, action, corner_cutting=True, max_steps=6, **kw):
    run = jax.jit(
        lambda o, s, g: _engine_rollout(
            const_policy(action), o, s, g, max_steps, corner_cutting, **kw
        )
    )
    return run(jnp.asarray(obs), jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32))


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_rollout_executes_options_near_walls_and_corners(corner_cutting):
    #   . . . . .
    #   . . # . .     obstacle at (1, 2) and (2, 1): a blocked corner between (1, 1) and (2, 2)
    #   . # . . .
    #   . . . . .
    #   . . . . G
    obs = np.zeros((5, 5), bool)
    obs[1, 2] = obs[2, 1] = True
    goal = (4, 4)
    se_se = 8 + options.OPTION_NAMES.index("SE+SE")
    n_n = 8 + options.OPTION_NAMES.index("N+N")
    e_ne = 8 + options.OPTION_NAMES.index("E+NE")
    s_s = 8 + options.OPTION_NAMES.index("S+S")

    # SE+SE from (0, 0): through (1, 1) to (2, 2), past the blocked corner on the second move.
    ro = _roll(obs, (0, 0), goal, se_se, corner_cutting)
    pos = np.asarray(ro.positions)
    assert tuple(pos[1]) == (1, 1)
    if corner_cutting:
        assert tuple(pos[2]) == (2, 2) and tuple(pos[4]) == (4, 4)
        assert bool(ro.reached) and int(ro.steps) == 4 and int(ro.decisions) == 2
        assert int(ro.option_choices) == 2
        np.testing.assert_array_equal(np.asarray(ro.choices)[:4], [se_se, -1, se_se, -1])
    else:  # the first move is made, the blocked second one is a hit
        assert bool(ro.hit) and not bool(ro.reached) and int(ro.steps) == 2
        assert tuple(pos[2]) == (1, 1) and (pos[2:] == (1, 1)).all()
    # N+N from (1, 0): the first move is fine, the second leaves the grid.
    ro = _roll(obs, (1, 0), goal, n_n, corner_cutting)
    assert bool(ro.hit) and int(ro.steps) == 2 and tuple(np.asarray(ro.positions)[-1]) == (0, 0)
    # E+NE from (2, 0): the first move runs into the obstacle at (2, 1): no move at all.
    ro = _roll(obs, (2, 0), goal, e_ne, corner_cutting)
    assert bool(ro.hit) and int(ro.steps) == 1 and (np.asarray(ro.positions) == (2, 0)).all()
    # S+S from (3, 4): the goal is reached after the first move; the option stops there.
    ro = _roll(obs, (3, 4), goal, s_s, corner_cutting)
    assert bool(ro.reached) and int(ro.steps) == 1 and not bool(ro.hit)
    np.testing.assert_array_equal(np.asarray(ro.moves), [1, -1, -1, -1, -1, -1])
    # A primitive move and an invalid action.
    ro = _roll(obs, (3, 3), goal, 6, corner_cutting)  # SE
    assert bool(ro.reached) and int(ro.steps) == 1 and int(ro.option_choices) == 0
    ro = _roll(obs, (3, 3), goal, 24, corner_cutting)
    assert bool(ro.hit) and int(ro.steps) == 1 and int(ro.decisions) == 1


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_expert_through_option_rollout_scores_100_percent(corner_cutting):
    obstacles, start, goal = random_maps(2, 48, 9, 25, corner_cutting)

    def run(o, s, g):
        dist = bfs.distance_map(o, g, corner_cutting)
        labels = options.expert_labels(options.optimal_actions(o, dist, corner_cutting))
        ro = _engine_rollout(evaluation.map_policy(labels), o, s, g, 48, corner_cutting)
        return ro, dist[s[0], s[1]], options.expert_path(labels, s, 48).decisions

    ro, length, decisions = jax.jit(jax.vmap(run))(obstacles, start, goal)
    met = option_rollout.summarize(
        option_rollout.OptionMetrics(
            evaluation.score_rollouts(ro, np.asarray(length)),
            np.asarray(ro.decisions),
            np.asarray(ro.option_choices),
        )
    )
    assert met["strict_success"] == 1.0 and met["length_ratio"] == 1.0
    np.testing.assert_array_equal(ro.steps, length)
    np.testing.assert_array_equal(ro.decisions, decisions)
    assert 0.5 < met["option_fraction"] <= 1.0
    # Every cell visited is free and every step moves one cell.
    pos = np.asarray(ro.positions)
    for i in range(len(pos)):
        assert not obstacles[i][pos[i, :, 0], pos[i, :, 1]].any()
        assert (np.abs(np.diff(pos[i], axis=0)).max(-1) <= 1).all()


def test_tabular_options_follow_their_tables_and_respect_initiation():
    # One option, "go to (0, 4)" along the BFS expert, startable in the left half only.
    obs = np.zeros((5, 5), bool)
    obs[1:4, 2] = True
    target = np.zeros((5, 5), bool)
    target[0, 4] = True
    dist = bfs.distance_map(jnp.asarray(obs), jnp.array([0, 4]))
    labels = bfs.expert_labels(bfs.optimal_actions(jnp.asarray(obs), dist))
    init = np.zeros((5, 5), bool)
    init[:, :2] = True
    ctx = option_set.TabularOptions(
        jnp.asarray(init)[None], labels[None], jnp.asarray(target)[None]
    )
    opts = option_set.tabular_options(1, ("to_corner",))
    goal = (4, 4)

    def policy(o, p, g):
        # At (4, 0) the option (action 8) to (0, 4); everywhere else the primitive S.
        return jnp.where(jnp.all(p == jnp.array([4, 0])), 8, 1)

    def run(option_set):
        return jax.jit(
            lambda s: _engine_rollout(
                policy, jnp.asarray(obs), s, jnp.array(goal), 12, option_set=option_set, ctx=ctx
            )
        )(jnp.array([4, 0]))

    ro = run(opts)
    pos = np.asarray(ro.positions)
    n = int(dist[4, 0])
    assert tuple(pos[n]) == (0, 4) and bool(ro.reached) and int(ro.steps) == n + 4
    assert int(ro.decisions) == 1 + 4 and int(ro.option_choices) == 1
    # max_steps caps an option: after 2 steps the metacontroller decides again (S).
    capped = run(dataclasses.replace(opts, max_steps=2))
    np.testing.assert_array_equal(np.asarray(capped.positions)[:3], pos[:3])
    choices = np.asarray(capped.choices)
    assert choices[0] == 8 and choices[1] == -1 and choices[2] == 1
    assert tuple(np.asarray(capped.positions)[3]) == tuple(pos[2] + MOVES[1])
    # Outside its initiation set the option is refused: a hit, no move.
    ro = jax.jit(
        lambda s: _engine_rollout(
            const_policy(8), jnp.asarray(obs), s, jnp.array(goal), 5, option_set=opts, ctx=ctx
        )
    )(jnp.array([4, 3]))
    assert bool(ro.hit) and (np.asarray(ro.positions) == (4, 3)).all()
    with pytest.raises(ValueError, match="num_primitives"):
        _engine_rollout(const_policy(0), obs, (0, 0), goal, 3, num_primitives=4)
    with pytest.raises(ValueError, match="max_steps"):
        _engine_rollout(const_policy(0), obs, (0, 0), goal, 0)
