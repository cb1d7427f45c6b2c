"""The VIN model: it plans (hand-set weights reproduce exact value iteration and the BFS expert),
its scan matches a plain loop, it differentiates, validates its inputs and composes with jit/vmap."""

import functools
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.core.moves import MOVES
from vin_jax.domains import bfs, gridworld
from vin_jax.models import vin
from vin_jax.models.common import conv_same

# Compile-bound (small maps, many programs): 39 s optimised, 33 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

IMPLS = ("reference", "fast")


# --- an independent NumPy value iteration -------------------------------------------------------


def numpy_conv(x: np.ndarray, kernel: np.ndarray, dilation: int = 1) -> np.ndarray:
    """SAME cross-correlation of x [B, H, W] with kernel [kh, kw, 1, C] -> [B, H, W, C]."""
    kh, kw, _, c = kernel.shape
    eh, ew = dilation * (kh - 1) + 1, dilation * (kw - 1) + 1
    b, h, w = x.shape
    xp = np.zeros((b, h + eh - 1, w + ew - 1), np.float64)
    xp[:, (eh - 1) // 2 : (eh - 1) // 2 + h, (ew - 1) // 2 : (ew - 1) // 2 + w] = x
    out = np.zeros((b, h, w, c), np.float64)
    for u in range(kh):
        for v in range(kw):
            patch = xp[:, u * dilation : u * dilation + h, v * dilation : v * dilation + w]
            out += patch[..., None] * kernel[u, v, 0].astype(np.float64)
    return out


def numpy_vi(reward, kernel_r, kernel_v, k, dilation=1):
    """K iterations of q = conv(R, W_r) + conv(V, W_v), V = max_a q, V_0 = 0, in float64."""
    reward = np.asarray(reward, np.float64)
    q_r = numpy_conv(reward, np.asarray(kernel_r), dilation)
    v = np.zeros_like(reward)
    for _ in range(k):
        q = q_r + numpy_conv(v, np.asarray(kernel_v), dilation)
        v = q.max(-1)
    return q, v


# --- hand-set weights that make the VIN an exact planner ---------------------------------------

PENALTY = 1000.0


def planner(config: vin.VINConfig, obs_shape) -> dict:
    """Weights for which V_K(s) = max(0, K - d(s)) on free cells, d the 8-move BFS distance.

    R = 1 at the goal, 0 on free cells, -PENALTY on obstacles (through the centre taps of h and
    r, so zero padding never matters). Channels 0..7 of Q are the 8 moves (q_a(s) = R(s) +
    V(s + move_a)), channel 8 is "stay" (q_8(s) = R(s) + V(s)): the goal is absorbing and
    collects 1 per remaining step, so V_K(s) counts the steps left after reaching the goal.
    Off-grid cells read V = 0, never better than a real path. The linear head returns q_0..q_7.
    """
    assert config.l_q == 9 and config.num_actions == 8 and config.kernel_size == 3
    params = jax.tree.map(lambda s: np.zeros(s.shape, np.float32), param_shapes(config, obs_shape))
    goal_ch, obstacle_ch = (1, 2) if config.include_agent else (0, 1)
    params["h"]["kernel"][1, 1, goal_ch, 0] = 1.0
    params["h"]["kernel"][1, 1, obstacle_ch, 1] = 1.0
    c = config.r_kernel // 2
    params["r"]["kernel"][c, c, 0, 0] = 1.0
    params["r"]["kernel"][c, c, 1, 0] = -PENALTY
    params["q_r"][1, 1, 0, :] = 1.0
    for a, (dr, dc) in enumerate(MOVES.tolist()):
        params["q_v"][1 + dr, 1 + dc, 0, a] = 1.0
    params["q_v"][1, 1, 0, 8] = 1.0
    params["head"]["kernel"][:] = np.eye(9, 8)
    return jax.tree.map(jnp.asarray, params)


class Maps(NamedTuple):
    obstacles: np.ndarray  # bool[N, H, W]
    start: np.ndarray  # int32[N, 2]
    goal: np.ndarray  # int32[N, 2]


def random_maps(seed: int, n: int, size: int, max_obstacles: int) -> Maps:
    """Random obstacle maps with a goal and a start reachable from it (NumPy: nothing to compile)."""
    rng = np.random.default_rng(seed)
    obstacles, starts, goals = [], [], []
    while len(obstacles) < n:
        obs = np.zeros(size * size, bool)
        obs[rng.permutation(size * size)[: rng.integers(0, max_obstacles + 1)]] = True
        obs = obs.reshape(size, size)
        goal = tuple(rng.choice(np.argwhere(~obs)))
        reachable = np.argwhere((bfs.numpy_bfs(obs, goal) < bfs.UNREACHABLE) & ~obs)
        reachable = [c for c in reachable if tuple(c) != goal]
        if reachable:
            obstacles.append(obs)
            goals.append(goal)
            starts.append(reachable[rng.integers(len(reachable))])
    return Maps(np.stack(obstacles), np.array(starts, np.int32), np.array(goals, np.int32))


def observations(maps: Maps, include_agent: bool) -> np.ndarray:
    """float32[N, H, W, C]: channels (agent,) goal, obstacles, as gridworld.observation."""
    n, h, w = maps.obstacles.shape
    planes = []
    for cells in ([maps.start] if include_agent else []) + [maps.goal]:
        plane = np.zeros((n, h, w), np.float32)
        plane[np.arange(n), cells[:, 0], cells[:, 1]] = 1.0
        planes.append(plane)
    return np.stack(planes + [maps.obstacles.astype(np.float32)], axis=-1)


def test_observations_match_gridworld():
    maps = random_maps(0, 2, 6, 10)
    for include_agent in (False, True):
        expected = [
            gridworld.observation(jnp.asarray(o), jnp.asarray(s), jnp.asarray(g), include_agent)
            for o, s, g in zip(*maps, strict=True)
        ]
        np.testing.assert_array_equal(observations(maps, include_agent), np.stack(expected))


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("include_agent", [False, True])
def test_hand_set_vin_is_exact_value_iteration_and_bfs_expert(impl, include_agent):
    size, n, k = 10, 6, 60
    maps = random_maps(1, n, size, 40)
    obs = observations(maps, include_agent)
    config = vin.VINConfig(
        k=k, l_h=4, l_q=9, num_actions=8, head="linear", include_agent=include_agent, impl=impl
    )
    params = planner(config, obs.shape[1:])
    out = jax.jit(vin.apply, static_argnums=3)(params, obs, maps.start, config)

    obstacles = maps.obstacles
    goal = obs[..., -2]
    reward = goal - PENALTY * obstacles
    np.testing.assert_array_equal(out.reward, reward)
    q_np, v_np = numpy_vi(reward, params["q_r"], params["q_v"], k)
    np.testing.assert_allclose(out.value, v_np, rtol=0, atol=1e-3)
    np.testing.assert_allclose(out.q, q_np, rtol=0, atol=1e-3)

    for i in range(n):
        dist = bfs.numpy_bfs(obstacles[i], maps.goal[i])
        free = ~obstacles[i]
        expected = np.where(dist < bfs.UNREACHABLE, np.maximum(0, k - dist), 0)
        np.testing.assert_array_equal(np.asarray(out.value[i])[free], expected[free])
        # Greedy in Q equals the expert (lowest-index optimal move) wherever the goal is in
        # reach of K - 1 iterations; and so does the logits read at the agent's cell.
        optimal = jax.jit(bfs.optimal_actions)(obstacles[i], dist)
        labels = np.asarray(bfs.expert_labels(optimal))
        greedy = np.asarray(jnp.argmax(out.policy_logits[i], -1))
        plannable = free & (dist > 0) & (dist < k)
        assert plannable.sum() > 10
        np.testing.assert_array_equal(greedy[plannable], labels[plannable])
        start = tuple(maps.start[i])
        assert int(jnp.argmax(out.logits[i])) == labels[start]


# --- the VI module against NumPy, with random weights -------------------------------------------


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize(
    "kernel_size,dilation,l_q,shape", [(3, 1, 10, (7, 9)), (5, 1, 6, (8, 6)), (3, 2, 4, (9, 9))]
)
def test_value_iteration_matches_numpy(impl, kernel_size, dilation, l_q, shape):
    config = vin.VINConfig(
        k=7, l_q=l_q, kernel_size=kernel_size, dilation=dilation, head="linear", impl=impl
    )
    rng = np.random.default_rng(2)
    reward = rng.standard_normal((3, *shape)).astype(np.float32)
    kshape = (kernel_size, kernel_size, 1, l_q)
    kr = (0.5 * rng.standard_normal(kshape)).astype(np.float32)
    kv = (0.5 * rng.standard_normal(kshape) / kernel_size).astype(np.float32)
    q, v = jax.jit(vin._value_iteration, static_argnums=(0, 4))(config, reward, kr, kv, 7)
    q_np, v_np = numpy_vi(reward, kr, kv, 7, dilation)
    np.testing.assert_allclose(q, q_np, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(v, v_np, rtol=1e-4, atol=1e-4)


# --- the whole model against a plain Python loop ------------------------------------------------


def loop_forward(params, obs, position, config):
    """The VIN written out with a Python loop over the K iterations (no scan, no flax)."""
    hidden = conv_same(obs, params["h"]["kernel"]) + params["h"]["bias"]
    reward = conv_same(hidden, params["r"]["kernel"])[..., 0]
    q_r = conv_same(reward[..., None], params["q_r"], config.dilation)
    v = jnp.zeros_like(reward)
    for _ in range(config.resolved_k(*obs.shape[1:3])):
        q = q_r + conv_same(v[..., None], params["q_v"], config.dilation)
        v = q.max(-1)
    logits = q @ params["head"]["kernel"]
    return logits[jnp.arange(obs.shape[0]), position[:, 0], position[:, 1]], q, v, reward


def random_batch(seed, b=4, size=8, include_agent=True):
    maps = random_maps(seed, b, size, 12)
    return jnp.asarray(observations(maps, include_agent)), jnp.asarray(maps.start)


def param_shapes(config, obs_shape):
    """The parameter tree of ``vin.init`` as ShapeDtypeStructs (traced, never compiled)."""
    return jax.eval_shape(lambda: vin.init(jax.random.key(0), config, obs_shape))


def random_params(config, obs_shape, seed=0, scale=0.3):
    """Random weights large enough that the value iteration is far from trivial (NumPy RNG:
    compiling jax.random takes seconds on CPU)."""
    rng = np.random.default_rng(seed)
    return jax.tree.map(
        lambda s: jnp.asarray(scale * rng.standard_normal(s.shape), jnp.float32),
        param_shapes(config, obs_shape),
    )


@pytest.mark.parametrize("impl", IMPLS)
def test_scan_equals_python_loop(impl):
    config = vin.VINConfig(k=9, l_h=12, l_q=10, head="linear", impl=impl)
    obs, pos = random_batch(3)
    params = random_params(config, obs.shape[1:])
    out = jax.jit(vin.apply, static_argnums=3)(params, obs, pos, config)
    logits, q, v, reward = jax.jit(loop_forward, static_argnums=3)(params, obs, pos, config)
    np.testing.assert_allclose(out.reward, reward, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out.q, q, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out.value, v, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out.logits, logits, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(
        out.policy_logits[jnp.arange(4), pos[:, 0], pos[:, 1]], logits, rtol=1e-4, atol=1e-4
    )


def loss_fn(params, obs, pos, labels, config):
    logits = vin.apply(params, obs, pos, config).logits
    logp = jax.nn.log_softmax(logits)
    return -jnp.mean(jnp.take_along_axis(logp, labels[:, None], axis=1))


@pytest.mark.parametrize(
    "impl,head",
    [("reference", "linear"), ("reference", "mlp"), ("reference", "direct"), ("fast", "linear")],
)  # the other heads on the fast path: tests/test_fast_vi.py
def test_gradients_finite_and_match_python_loop(impl, head):
    l_q = 8 if head == "direct" else 10
    config = vin.VINConfig(k=6, l_h=8, l_q=l_q, head=head, impl=impl)
    obs, pos = random_batch(4)
    labels = jnp.array([0, 3, 5, 7])
    params = random_params(config, obs.shape[1:], scale=0.2)
    grads = jax.jit(jax.grad(loss_fn), static_argnums=4)(params, obs, pos, labels, config)
    for path, g in jax.tree_util.tree_leaves_with_path(grads):
        assert np.isfinite(g).all(), path
        assert np.abs(g).max() > 0, path
    if head == "linear":

        def loop_loss(params):
            logits = loop_forward(params, obs, pos, config)[0]
            logp = jax.nn.log_softmax(logits)
            return -jnp.mean(jnp.take_along_axis(logp, labels[:, None], axis=1))

        expected = jax.jit(jax.grad(loop_loss))(params)
        for g, e in zip(jax.tree.leaves(grads), jax.tree.leaves(expected), strict=True):
            np.testing.assert_allclose(g, e, rtol=1e-4, atol=1e-5 * np.abs(e).max())


# --- input validation ---------------------------------------------------------------------------


def test_config_validation():
    with pytest.raises(ValueError, match="k:"):
        vin.VINConfig(k=0)
    with pytest.raises(ValueError, match="l_h"):
        vin.VINConfig(l_h=0)
    with pytest.raises(ValueError, match="kernel_size"):
        vin.VINConfig(kernel_size=0)
    with pytest.raises(ValueError, match="head"):
        vin.VINConfig(l_q=10, num_actions=8, head="direct")
    with pytest.raises(ValueError, match="head"):
        vin.VINConfig(head="attention")
    with pytest.raises(ValueError, match="impl"):
        vin.VINConfig(impl="gpu")
    assert vin.VINConfig(l_q=8).resolved_head == "direct"
    assert vin.VINConfig(l_q=10).resolved_head == "linear"
    assert vin.default_k(20, 20) == 29
    assert vin.VINConfig().resolved_k(28, 28) == vin.default_k(28, 28) == 40


def test_apply_validation():
    config = vin.VINConfig(k=3, l_h=4)
    obs, pos = random_batch(5)
    params = random_params(config, obs.shape[1:])
    jax.eval_shape(functools.partial(vin.apply, config=config), params, obs, pos)  # valid
    with pytest.raises(ValueError, match="obs"):
        vin.apply(params, obs[0], pos, config)
    with pytest.raises(ValueError, match="obs"):
        vin.apply(params, obs[..., :2], pos, config)
    with pytest.raises(ValueError, match="obs"):
        vin.apply(params, obs.astype(jnp.int32), pos, config)
    with pytest.raises(ValueError, match="position"):
        vin.apply(params, obs, pos[:, :1], config)
    with pytest.raises(ValueError, match="position"):
        vin.apply(params, obs, pos[:2], config)
    with pytest.raises(ValueError, match="position"):
        vin.apply(params, obs, pos.astype(jnp.float32), config)
    with pytest.raises(ValueError, match="^obs: the 4x4 map is smaller than the model's 5x5"):
        vin.init(jax.random.key(0), vin.VINConfig(kernel_size=5), (4, 4, 3))
    with pytest.raises(ValueError, match="^obs: .* 7x7 kernel"):
        vin.init(jax.random.key(0), vin.VINConfig(kernel_size=3, dilation=3), (6, 6, 3))
    vin.init(jax.random.key(0), vin.VINConfig(k=2, l_h=4, kernel_size=3, dilation=3), (7, 7, 3))
    with pytest.raises(ValueError, match="obs"):
        vin.init(jax.random.key(0), config, (8, 8, 2))


# --- composition with jit, vmap and grad from outside --------------------------------------------


def test_jit_compiles_once_and_vmap_matches():
    config = vin.VINConfig(k=4, l_h=6, l_q=10)
    obs, pos = random_batch(6)
    params = random_params(config, obs.shape[1:], scale=0.1)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def logits_fn(params, obs, pos):
        return vin.apply(params, obs, pos, config).logits

    a = logits_fn(params, obs, pos)
    obs2, pos2 = random_batch(7)
    b = logits_fn(params, obs2, pos2)  # same shapes: no retrace
    assert a.shape == b.shape == (4, 8)
    assert not np.allclose(a, b)

    # vmap over an extra leading axis (e.g. several batches) equals applying each batch.
    stacked = jax.jit(jax.vmap(lambda o, p: vin.apply(params, o, p, config).logits))(
        jnp.stack([obs, obs2]), jnp.stack([pos, pos2])
    )
    np.testing.assert_allclose(stacked[0], a, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(stacked[1], b, rtol=1e-5, atol=1e-6)

    # grad from outside through jit, and per-example gradients under vmap.
    labels = jnp.array([1, 2, 3, 4])
    g = jax.jit(jax.grad(loss_fn), static_argnums=4)(params, obs, pos, labels, config)
    per_example = jax.jit(
        jax.vmap(lambda o, p, y: jax.grad(loss_fn)(params, o[None], p[None], y[None], config))
    )(obs, pos, labels)
    mean = jax.tree.map(lambda x: x.mean(0), per_example)
    for x, y in zip(jax.tree.leaves(g), jax.tree.leaves(mean), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-6)


def test_output_shapes_and_dtypes():
    config = vin.VINConfig(k=3, l_h=4, l_q=12, num_actions=9, head="mlp", mlp_hidden=5)
    obs, pos = random_batch(8, b=3, size=6, include_agent=True)
    params = vin.init(jax.random.key(0), config, obs.shape[1:])
    assert params["h"]["kernel"].shape == (3, 3, 3, 4)
    assert params["r"]["kernel"].shape == (3, 3, 4, 1)
    assert params["q_r"].shape == params["q_v"].shape == (3, 3, 1, 12)
    out = jax.jit(vin.apply, static_argnums=3)(params, obs, pos, config)
    assert isinstance(out, vin.VINOutput)
    assert out.logits.shape == (3, 9) and out.logits.dtype == jnp.float32
    assert out.policy_logits.shape == (3, 6, 6, 9)
    assert out.q.shape == (3, 6, 6, 12)
    assert out.value.shape == out.reward.shape == (3, 6, 6)
    np.testing.assert_allclose(out.value, out.q.max(-1), rtol=1e-6)
