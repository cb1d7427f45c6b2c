"""The gated max-propagation planner: exact fixed point with closed cells, exact gradient through
the fixed point (against autodiff), exact BFS plans with constant costs and the mask gate, the
model protocol (registry, vin_jax.plan, path-mode training)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vin_jax
from vin_jax import models
from vin_jax.domains import bfs, gridworld
from vin_jax.domains.families import maze
from vin_jax.domains.gridworld import observation
from vin_jax.models import gate_certificate
from vin_jax.models import gated_prop as gp
from vin_jax.models.mvprop import BIG


def _u0(b, h, w, goals):
    u0 = np.full((b, h, w), -BIG, np.float32)
    for i, (r, c) in enumerate(goals):
        u0[i, r, c] = 0.0
    return jnp.asarray(u0)


def _cheapest(cost, goal, closed):
    """Bellman-Ford on the host: pay the cost of the cell you leave, never through a closed cell."""
    h, w = cost.shape
    best = np.full((h, w), np.inf)
    best[goal] = 0.0
    for _ in range(h * w):
        prev = best.copy()
        for r in range(h):
            for c in range(w):
                if (r, c) == goal or closed[r, c]:
                    continue
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        rr, cc = r + dr, c + dc
                        if (dr or dc) and 0 <= rr < h and 0 <= cc < w:
                            best[r, c] = min(best[r, c], cost[r, c] + best[rr, cc])
        if np.array_equal(prev, best):
            break
    return best


def test_the_fixed_point_is_the_cheapest_path_cost_that_never_crosses_a_closed_cell():
    rng = np.random.default_rng(0)
    cost = rng.uniform(0.5, 3.0, (2, 7, 9)).astype(np.float32)
    closed = rng.random((2, 7, 9)) < 0.3
    goals = [(2, 3), (6, 8)]
    for i, g in enumerate(goals):
        closed[i][g] = False
    c = np.where(closed, BIG, cost).astype(np.float32)
    for check_every in (1, 3, 8):
        u = np.asarray(gp.propagate(_u0(2, 7, 9, goals), jnp.asarray(c), 63, check_every))
        for i, g in enumerate(goals):
            best = _cheapest(cost[i], g, closed[i])
            reach = np.isfinite(best)
            np.testing.assert_allclose(u[i][reach], -best[reach], rtol=1e-5)
            assert np.all(u[i][~reach] == -BIG)  # unreachable and closed cells keep -BIG
            assert (~reach).sum() > 0


def test_the_custom_gradient_equals_autodiff_through_the_unrolled_iterations():
    """In the cost image (closed cells included), and in the network's parameters."""
    rng = np.random.default_rng(1)
    b, h, w = 2, 7, 9
    closed = rng.random((b, h, w)) < 0.25
    closed[0, 3, 4] = closed[1, 0, 0] = False
    cost = jnp.asarray(np.where(closed, BIG, rng.uniform(0.5, 3.0, (b, h, w))), jnp.float32)
    u0 = _u0(b, h, w, [(3, 4), (0, 0)])
    weight = jnp.asarray(rng.normal(size=(b, h, w)), jnp.float32)

    def unrolled(c):
        u = u0
        for _ in range(h * w):
            u = gp.step(u0, c, u)
        return jnp.sum(weight * jnp.where(u > -BIG / 2, u, 0.0))

    def custom(c):
        u = gp.propagate(u0, c, h * w, 4)
        return jnp.sum(weight * jnp.where(u > -BIG / 2, u, 0.0))

    g_custom, g_auto = jax.grad(custom)(cost), jax.grad(unrolled)(cost)
    np.testing.assert_allclose(g_custom, g_auto, atol=1e-4)
    assert float(jnp.abs(g_custom).max()) > 1.0  # not trivially zero
    assert np.all(np.asarray(g_custom)[closed] == 0.0)

    # Through the whole model: the loss of path-mode training, custom VJP vs unrolled autodiff.
    config = gp.GatedPropConfig(l_h=4, max_iterations=h * w, check_every=1)
    obst = rng.random((b, h, w)) < 0.2
    goal = np.array([[3, 4], [0, 0]])
    obst[0, 3, 4] = obst[1, 0, 0] = False
    obs = jax.vmap(lambda o, g: observation(o, g, g, False))(jnp.asarray(obst), jnp.asarray(goal))
    params = gp.init(jax.random.key(3), config, (h, w, 2))
    params["gate"]["kernel"] = params["gate"]["kernel"] * 30.0  # some cells near closing
    pos = jnp.asarray(np.argwhere(~obst[0])[:10])

    def loss(p, prop):
        cost = gp.cost_image(p, obs, config)
        u = prop(gp._initial_values(obs), cost)
        q = gp.neighbour_values(u)
        logits = jax.nn.softplus(p["beta"]) * q[0, pos[:, 0], pos[:, 1]]
        return -jnp.mean(jax.nn.log_softmax(jnp.maximum(logits, -1e4))[:, 1])

    def by_unrolling(u0_, c):
        u = u0_
        for _ in range(h * w):
            u = gp.step(u0_, c, u)
        return u

    fast = jax.grad(loss)(params, lambda a, c: gp.propagate(a, c, h * w, 1))
    slow = jax.grad(loss)(params, by_unrolling)
    for a, s in zip(jax.tree.leaves(fast), jax.tree.leaves(slow), strict=True):
        np.testing.assert_allclose(a, s, rtol=1e-3, atol=1e-5)
    assert float(jnp.abs(fast["gate"]["kernel"]).max()) > 0  # the gate learns


def _maps(n, size, seed):
    key = jax.random.key(seed)
    rand = [
        gridworld.generate(k, gridworld.GridWorldConfig(size, size, size * size // 4))
        for k in jax.random.split(key, n)
    ]
    obst = [np.asarray(m.obstacles) for m in rand]
    obst += [
        np.asarray(maze.generate_maze(k, maze.MazeConfig(size, size)))
        for k in jax.random.split(jax.random.fold_in(key, 1), n)
    ]
    return np.stack(obst)


def _pairs(obstacles, seed):
    rng = np.random.default_rng(seed)
    goal, start = [], []
    for o in obstacles:
        free = np.argwhere(~o)
        g = free[rng.integers(len(free))]
        dist, _ = bfs.goal_maps(o[None], g[None], True)
        reach = np.argwhere((dist[0] < bfs.UNREACHABLE) & (dist[0] > 0))
        goal.append(g)
        start.append(reach[rng.integers(len(reach))])
    return np.stack(goal), np.stack(start)


def test_with_the_mask_gate_and_constant_costs_the_planner_is_exactly_bfs():
    """Values = minus the BFS distance; vin_jax.plan follows shortest paths (random and maze maps)."""
    config = gp.GatedPropConfig(l_h=4, gate="mask", costs="constant")
    obstacles = _maps(6, 15, 0)
    goal, start = _pairs(obstacles, 0)
    params = gp.init(jax.random.key(0), config, (15, 15, 2))
    obs = jax.vmap(lambda o, g: observation(o, g, g, False))(
        jnp.asarray(obstacles), jnp.asarray(goal)
    )
    u = np.asarray(gp.apply(params, obs, jnp.asarray(goal), config).value)
    dist, _ = bfs.goal_maps(obstacles, goal, True)
    reach = dist < bfs.UNREACHABLE
    np.testing.assert_array_equal(u[reach], -dist[reach].astype(np.float32))
    assert np.all(u[~reach] == -BIG)
    r = vin_jax.plan(vin_jax.Planner(config, params), obstacles, start=start, goal=goal)
    assert r.reached.all() and np.array_equal(r.steps, r.length) and not r.hit.any()
    assert r.length.max() > 20  # long enough to mean something


def test_the_learned_gate_can_close_cells_exactly_and_then_no_plan_enters_them():
    """A gate head set to close exactly the obstacle cells: the learned-cost planner's plans never
    enter one (every pair reached, no hit), on random and maze maps; mvprop's failure mode (a
    wall cheaper than a long corridor) cannot happen whatever the free-cell costs."""
    config = gp.GatedPropConfig(l_h=2)
    obstacles = _maps(6, 15, 1)
    goal, start = _pairs(obstacles, 1)
    params = jax.tree.map(np.array, gp.init(jax.random.key(0), config, (15, 15, 2)))
    params["h"]["kernel"][:] = 0.0
    params["h"]["kernel"][1, 1, 1, 0] = 1.0  # hidden 0 = the obstacle channel
    params["h"]["kernel"][1, 1, 0, 1] = 1.0  # hidden 1 = the goal channel
    params["gate"]["kernel"][0, 0, :, 0] = [-1.0, 0.0]  # z = 1.5 - 10 * obstacle
    params["cost"]["kernel"][0, 0, :, 0] = [-10.0, 0.0]  # and walls *cheap* otherwise
    obs = jax.vmap(lambda o, g: observation(o, g, g, False))(
        jnp.asarray(obstacles), jnp.asarray(goal)
    )
    gate = np.asarray(gp.gate_image(params, obs, config))
    assert np.all((gate == 0) == obstacles)
    r = vin_jax.plan(vin_jax.Planner(config, params), obstacles, start=start, goal=goal)
    assert r.reached.all() and not r.hit.any()
    # And so on every map: all 512 neighbourhoods, walls closed, free cells open.
    cert = gate_certificate.wall_certificate(params, config)
    assert (cert["walls_open"], cert["walls_enterable"], cert["free_closed"]) == (0, 0, 0)


def test_the_wall_certificate_finds_every_open_wall_pattern():
    """At initialisation the gate opens everything (256 wall patterns open); one wall pattern
    opened by hand (a wall with free cells all round) is found and only it, enterable while it
    costs about as much as a free cell and proven never entered once it costs more than the
    detour round it; a goal-dependent gate cannot be certified."""
    config = gp.GatedPropConfig(l_h=2)
    params = jax.tree.map(np.array, gp.init(jax.random.key(1), config, (9, 9, 2)))
    assert gate_certificate.wall_certificate(params, config)["walls_open"] == 256
    params["h"]["kernel"][:] = 0.0
    params["h"]["kernel"][:, :, 1, 0] = 1.0  # hidden 0 = obstacles in the 3x3 neighbourhood
    params["h"]["bias"][:] = 0.0
    params["gate"]["kernel"][0, 0, :, 0] = [-1.0, 0.0]
    params["gate"]["bias"][:] = 4.0  # z = 4 - 3 * (#obstacles): open iff at most one obstacle
    cert = gate_certificate.wall_certificate(params, config)
    assert cert["walls_open"] == 1 and cert["free_closed"] == 256 - 9
    assert cert["walls_enterable"] == 1  # it costs 1 / tanh(1): less than a 2-move detour
    # The centre alone closes walls; the ring count only nudges: the isolated wall stays open
    # with a gate of 0.02, a cost of about 50 against free cells' 1.
    params["h"]["kernel"][:] = 0.0
    params["h"]["kernel"][1, 1, 1, 0] = 1.0  # hidden 0: the centre is an obstacle
    params["h"]["kernel"][:, :, 1, 1] = 1.0  # hidden 1: obstacles in the 3x3
    params["h"]["kernel"][1, 1, 1, 1] = 0.0  # ... of the ring
    params["gate"]["kernel"][0, 0, :, 0] = [-1.0, -0.01]
    params["gate"]["bias"][:] = 3.02
    cert = gate_certificate.wall_certificate(params, config)
    assert cert["walls_open"] == 1 and cert["free_closed"] == 0
    assert cert["walls_enterable"] == 0 and cert["min_open_wall_cost"] > 10 * cert["max_free_cost"]
    with pytest.raises(ValueError, match="gate_input"):
        gate_certificate.wall_certificate(params, dataclasses.replace(config, gate_input="all"))
    mask = dataclasses.replace(config, gate="mask")
    assert gate_certificate.wall_certificate(params, mask)["walls_enterable"] == 0


def test_the_config_is_checked_and_registered():
    config = gp.GatedPropConfig(l_h=4)
    assert models.is_vin(config) and not config.include_agent and config.num_actions == 8
    assert models.config_from_dict(models.config_to_dict(config)) == config
    for bad in (
        {"l_h": 0},
        {"gate": "hard"},
        {"costs": "zero"},
        {"gate_input": "goal"},
        {"check_every": 0},
        {"max_iterations": 0},
        {"min_cost": 0.0},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            gp.GatedPropConfig(**bad)
