"""Rollouts: the expert scores 100%, obstacles are never entered, steps are counted right."""

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import evaluation
from vin_jax.core import engine
from vin_jax.domains import bfs, gridworld


def _maps(n=64, size=10, obstacles=30, seed=0):
    cfg = gridworld.GridWorldConfig(size, size, obstacles)
    keys = jax.random.split(jax.random.key(seed), n)
    return jax.vmap(lambda k: gridworld.generate(k, cfg))(keys)


def test_bfs_expert_policy_scores_100_percent():
    m = _maps()
    dist = jax.vmap(bfs.distance_map)(m.obstacles, m.goal)
    labels = jax.vmap(lambda o, d: bfs.expert_labels(bfs.optimal_actions(o, d)))(m.obstacles, dist)
    length = np.asarray(dist[jnp.arange(64), m.start[:, 0], m.start[:, 1]])
    budget = int(2 * length.max())
    ro = jax.jit(
        jax.vmap(lambda lab, o, s, g: engine.rollout(evaluation.map_policy(lab), o, s, g, budget))
    )(labels, m.obstacles, m.start, m.goal)
    met = evaluation.score_rollouts(ro, length)
    assert met.strict.all() and met.loose.all()
    np.testing.assert_array_equal(np.asarray(ro.steps), length)
    assert evaluation.summarize(met)["length_ratio"] == 1.0


def test_rollout_never_enters_obstacles_and_counts_steps():
    m = _maps(n=32, seed=1)
    budget = 25
    rng = np.random.default_rng(0)
    table = jnp.asarray(rng.integers(0, 8, (32, budget)))

    def run(tab, o, s, g):
        # A random open-loop policy: the action depends on how far the agent has gone.
        def policy(obs, pos, goal):
            return tab[jnp.sum(jnp.abs(pos - s)) % budget]

        return engine.rollout(policy, o, s, g, budget)

    ro = jax.jit(jax.vmap(run))(table, m.obstacles, m.start, m.goal)
    pos = np.asarray(ro.positions)
    obstacles = np.asarray(m.obstacles)
    for i in range(32):
        steps = int(ro.steps[i])
        for t in range(budget + 1):
            r, c = pos[i, t]
            assert not obstacles[i, r, c]
        moved = np.abs(np.diff(pos[i], axis=0)).max(-1)
        assert (moved <= 1).all()
        # after the rollout ends the position is frozen and actions are -1
        assert (pos[i, steps:] == pos[i, steps]).all()
        assert (np.asarray(ro.choices)[i, steps:] == -1).all()
        assert (np.asarray(ro.choices)[i, :steps] >= 0).all()
        if bool(ro.reached[i]):
            assert (pos[i, steps] == np.asarray(m.goal[i])).all()


def test_hit_ends_rollout_and_is_not_success():
    obstacles = jnp.zeros((5, 5), bool)
    always_north = lambda o, p, g: jnp.int32(0)  # noqa: E731
    ro = engine.rollout(always_north, obstacles, jnp.array([3, 2]), jnp.array([4, 4]), 10)
    assert bool(ro.hit) and not bool(ro.reached)
    assert int(ro.steps) == 4  # 3 moves north, then the 4th hits the edge
    np.testing.assert_array_equal(np.asarray(ro.positions[-1]), [0, 2])


def test_looping_policy_runs_out_of_budget():
    obstacles = jnp.zeros((5, 5), bool)
    # N on even rows, S on odd rows: oscillates forever.
    policy = lambda o, p, g: jnp.where(p[0] % 2 == 0, 0, 1)  # noqa: E731
    ro = engine.rollout(policy, obstacles, jnp.array([2, 2]), jnp.array([4, 4]), 7)
    assert int(ro.steps) == 7 and not bool(ro.reached) and not bool(ro.hit)
    met = evaluation.score_rollouts(jax.tree.map(lambda x: x[None], ro), np.array([2]))
    assert not met.strict[0] and not met.loose[0]


def test_strict_requires_shortest_length():
    ro = types.SimpleNamespace(
        steps=np.array([3, 4, 9]), reached=np.array([True, True, True]), hit=np.array([False] * 3)
    )
    met = evaluation.score_rollouts(ro, np.array([3, 3, 4]))
    np.testing.assert_array_equal(met.strict, [True, False, False])
    np.testing.assert_array_equal(met.loose, [True, True, False])


def test_bad_budget():
    with pytest.raises(ValueError, match="max_steps"):
        engine.rollout(
            lambda o, p, g: 0, jnp.zeros((3, 3), bool), jnp.zeros(2, int), jnp.ones(2, int), 0
        )
