"""The max-propagation planner: exact fixed point and gradient, no horizon on large maps, the
model protocol (registry, jit, vmap, path-mode training)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import models, training
from vin_jax.data import building, datasets
from vin_jax.domains import bfs, gridworld
from vin_jax.models import mvprop


def _u0(b, h, w, goals):
    u0 = np.full((b, h, w), -mvprop.BIG, np.float32)
    for i, (r, c) in enumerate(goals):
        u0[i, r, c] = 0.0
    return jnp.asarray(u0)


def test_the_fixed_point_is_minus_the_cheapest_path_cost():
    rng = np.random.default_rng(0)
    cost = rng.uniform(0.5, 3.0, (2, 6, 8)).astype(np.float32)
    goals = [(2, 3), (5, 7)]
    u = np.asarray(mvprop.propagate(_u0(2, 6, 8, goals), jnp.asarray(cost), 48))
    for i, g in enumerate(goals):  # Dijkstra on "pay the cost of the cell you leave"
        best = np.full((6, 8), np.inf)
        best[g] = 0.0
        for _ in range(48):
            for r in range(6):
                for c in range(8):
                    if (r, c) == g:
                        continue
                    for dr in (-1, 0, 1):
                        for dc in (-1, 0, 1):
                            rr, cc = r + dr, c + dc
                            if (dr or dc) and 0 <= rr < 6 and 0 <= cc < 8:
                                best[r, c] = min(best[r, c], cost[i, r, c] + best[rr, cc])
        np.testing.assert_allclose(u[i], -best, rtol=1e-5)


def test_the_custom_gradient_equals_autodiff_through_the_unrolled_iterations():
    rng = np.random.default_rng(1)
    b, h, w = 2, 7, 9
    cost = jnp.asarray(rng.uniform(0.5, 3.0, (b, h, w)), jnp.float32)
    u0 = _u0(b, h, w, [(3, 4), (0, 0)])
    weight = jnp.asarray(rng.normal(size=(b, h, w)), jnp.float32)

    def unrolled(c):
        u = u0
        for _ in range(h * w):
            u = mvprop._step(u0, c, u)
        return jnp.sum(weight * u)

    custom = jax.grad(lambda c: jnp.sum(weight * mvprop.propagate(u0, c, h * w)))(cost)
    np.testing.assert_allclose(custom, jax.grad(unrolled)(cost), atol=1e-4)
    assert float(jnp.abs(custom).max()) > 1.0  # not trivially zero


def _bfs_params(config, channels=2):
    """Cost 1 on free cells, 1e4 on obstacles: the greedy policy is the BFS expert's."""
    params = jax.tree.map(np.zeros_like, mvprop.init(jax.random.key(0), config, (8, 8, channels)))
    params = jax.tree.map(np.array, params)
    params["h"]["kernel"][1, 1, 1, 0] = 1.0  # hidden 0 = the obstacle channel
    params["cost"]["kernel"][0, 0, 0, 0] = 1e4 / mvprop.COST_GAIN
    params["cost"]["bias"][:] = 0.5413  # softplus = 1
    params["beta"] = np.float32(3.0)
    return jax.tree.map(jnp.asarray, params)


@pytest.mark.parametrize("size", [12, 48])
def test_a_bfs_cost_image_plans_optimally_at_every_distance(size):
    config = mvprop.MVPropConfig(l_h=2, min_cost=1e-6)
    params = _bfs_params(config)
    key = jax.random.key(size)
    grid = gridworld.GridWorldConfig(size, size, size * size // 8)
    obstacles, goals = [], []
    for k in jax.random.split(key, 3):
        m = gridworld.generate(k, grid)
        obstacles.append(np.asarray(m.obstacles))
        goals.append(np.asarray(m.goal))
    obstacles, goals = np.stack(obstacles), np.stack(goals).astype(np.int32)
    obs = jax.vmap(lambda o, g: gridworld.observation(o, g, g, False))(obstacles, goals)
    out = jax.jit(mvprop.apply, static_argnums=3)(params, obs, jnp.asarray(goals), config)
    far = 0
    for i in range(3):
        dist = np.asarray(bfs.distance_map(jnp.asarray(obstacles[i]), jnp.asarray(goals[i])))
        optimal = np.asarray(bfs.optimal_actions(jnp.asarray(obstacles[i]), jnp.asarray(dist)))
        greedy = np.argmax(np.asarray(out.policy_logits[i]), axis=-1)
        cells = (dist > 0) & (dist < bfs.UNREACHABLE) & ~obstacles[i]
        ok = np.take_along_axis(optimal, greedy[..., None], -1)[..., 0]
        assert ok[cells].all()
        np.testing.assert_allclose(np.asarray(out.value[i])[cells], -dist[cells], rtol=1e-3)
        far = max(far, int(dist[cells].max()))
    assert far > (8 if size == 12 else 30)  # well past a 20x20 VIN's learned horizon


def test_the_model_protocol_registry_jit_and_vmap():
    config = mvprop.MVPropConfig(l_h=4)
    assert models.is_vin(config) and not config.include_agent and config.num_actions == 8
    assert models.config_from_dict(models.config_to_dict(config)) == config
    params = models.make(config).init(jax.random.key(0), (6, 6))
    o = jnp.zeros((6, 6), bool).at[2, 2].set(True)
    obs = gridworld.observation(o, jnp.array([0, 0]), jnp.array([5, 5]), False)[None]
    pos = jnp.array([[0, 0]], jnp.int32)
    out = jax.jit(models.make(config).apply)(params, obs, pos)
    assert out.logits.shape == (1, 8) and out.value.shape == (1, 6, 6)
    assert out.policy_logits.shape == (1, 6, 6, 8) and out.reward.shape == (1, 6, 6)
    batched = jax.vmap(lambda x, p: models.make(config).apply(params, x[None], p[None]).logits[0])
    np.testing.assert_allclose(batched(obs, pos), out.logits, rtol=1e-6)
    with pytest.raises(ValueError, match="channels"):
        models.make(config).apply(params, jnp.zeros((1, 6, 6, 3)), pos)
    for bad in ({"l_h": 0}, {"max_iterations": 0}, {"min_cost": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            mvprop.MVPropConfig(**bad)


def test_path_mode_training_learns_that_obstacles_cost_more():
    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(8, 8, 16), 40, 3, seed=0)
    ds = building.build_dataset(jax.random.key(0), cfg)
    config = mvprop.MVPropConfig(l_h=4)
    tc = training.TrainConfig(
        batch_size=16, epochs=3, loss="optimal_set", eval_pairs=0, learning_rate=3e-2
    )
    res = training.train(config, tc, ds, None, progress=False)
    assert res.metrics[-1]["loss"] < 0.5 * res.metrics[0]["loss"], res.metrics
    o = jnp.asarray(ds.obstacles)
    obs = jax.vmap(lambda m: gridworld.observation(m, jnp.zeros(2, int), jnp.zeros(2, int), False))
    cost = mvprop.cost_image(res.params, obs(o), config)
    assert float(cost[o].mean() / cost[~o].mean()) > 1.3
