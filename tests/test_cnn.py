import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from vin_jax import cnn, vin
from vin_jax.cnn import CNNConfig

H, W, C = 5, 6, 3
IMPLS = ["reference"]  # the fast path joins once it lands


def _obs(key, b=2, h=H, w=W):
    """Random one-hot-ish observations: float32[b, h, w, 3] in {0, 1}."""
    return jax.random.bernoulli(key, 0.3, (b, h, w, C)).astype(jnp.float32)


def _pos(b=2):
    return jnp.zeros((b, 2), jnp.int32)


def _np_conv3x3(x, kernel):
    """SAME zero-padded cross-correlation by explicit shifts: x [B,H,W,I], kernel [3,3,I,O]."""
    b, h, w, _ = x.shape
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
    out = np.zeros((b, h, w, kernel.shape[-1]), np.float64)
    for di in range(3):
        for dj in range(3):
            out += xp[:, di : di + h, dj : dj + w, :] @ kernel[di, dj]
    return out


def _np_forward(params, obs, k):
    p = jax.tree.map(lambda a: np.asarray(a, np.float64), params)
    obs = np.asarray(obs, np.float64)
    s = np.zeros(obs.shape[:3] + (1,))
    for _ in range(k):
        hid = np.maximum(
            _np_conv3x3(np.concatenate([obs, s], -1), p["conv1_kernel"]) + p["conv1_bias"], 0
        )
        s = _np_conv3x3(hid, p["conv2_kernel"]) + p["conv2_bias"]
    x = s.reshape(s.shape[0], -1)
    x = np.maximum(x @ p["head_hidden"]["kernel"] + p["head_hidden"]["bias"], 0)
    return x @ p["head"]["kernel"] + p["head"]["bias"], s[..., 0]


def _randomise(key, params, scale=0.3):
    """Non-zero biases and O(1) activations so that every term of the model is exercised."""
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(key, len(leaves))
    return jax.tree.unflatten(
        tree,
        [scale * jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves, strict=True)],
    )


def test_shapes_and_params():
    cfg = CNNConfig(k=3, channels=7, mlp_hidden=5)
    params = cnn.init(jax.random.key(0), cfg, (H, W, C))
    assert params["conv1_kernel"].shape == (3, 3, C + 1, 7)
    assert params["conv2_kernel"].shape == (3, 3, 7, 1)
    assert params["head_hidden"]["kernel"].shape == (H * W, 5)
    out = cnn.apply(params, _obs(jax.random.key(1), b=4), _pos(4), cfg)
    assert out.logits.shape == (4, 8) and out.logits.dtype == jnp.float32
    assert out.state.shape == (4, H, W) and out.state.dtype == jnp.float32


def test_concat_obs_widens_mlp_input():
    cfg = CNNConfig(k=2, channels=4, concat_obs=True)
    params = cnn.init(jax.random.key(0), cfg, (H, W, C))
    assert params["head_hidden"]["kernel"].shape == (H * W * (1 + C), cfg.mlp_hidden)
    assert cnn.apply(params, _obs(jax.random.key(1)), _pos(), cfg).logits.shape == (2, 8)


@pytest.mark.parametrize("k", [1, 4])
def test_reference_matches_numpy(k):
    cfg = CNNConfig(k=k, channels=6, mlp_hidden=9)
    params = _randomise(jax.random.key(2), cnn.init(jax.random.key(0), cfg, (H, W, C)))
    obs = _obs(jax.random.key(1), b=3)
    out = cnn.apply(params, obs, _pos(3), cfg)
    logits, state = _np_forward(params, obs, k)
    np.testing.assert_allclose(out.state, state, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out.logits, logits, rtol=1e-5, atol=1e-5)


def test_default_k_is_the_vins():
    cfg = CNNConfig()
    assert cfg.resolved_k(20, 20) == vin.default_k(20, 20) == 29
    assert CNNConfig(k=7).resolved_k(20, 20) == 7
    # s_K depends on K: one more step changes the state image.
    small = CNNConfig(channels=4, mlp_hidden=3)
    params = _randomise(jax.random.key(2), cnn.init(jax.random.key(0), small, (H, W, C)))
    obs = _obs(jax.random.key(1))
    s_default = cnn.apply(params, obs, _pos(), small).state
    _, s_np = _np_forward(params, obs, vin.default_k(H, W))
    np.testing.assert_allclose(s_default, s_np, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"k": 0}, "k"),
        ({"k": 2.0}, "k"),
        ({"channels": 0}, "channels"),
        ({"num_actions": True}, "num_actions"),
        ({"mlp_hidden": -1}, "mlp_hidden"),
        ({"include_agent": False}, "include_agent"),
        ({"concat_obs": 1}, "concat_obs"),
        ({"remat": None}, "remat"),
        ({"impl": "cudnn"}, "impl"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        CNNConfig(**kwargs)


def test_apply_validation_names_the_argument():
    cfg = CNNConfig(k=1, channels=3)
    params = cnn.init(jax.random.key(0), cfg, (H, W, C))
    obs = _obs(jax.random.key(1))
    with pytest.raises(ValueError, match="^obs:"):
        cnn.apply(params, obs[0], _pos(), cfg)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.apply(params, obs[..., :2], _pos(), cfg)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.apply(params, obs.astype(jnp.int32), _pos(), cfg)
    with pytest.raises(ValueError, match="^obs:.*grid"):
        cnn.apply(params, _obs(jax.random.key(1), h=H + 1), _pos(), cfg)
    with pytest.raises(ValueError, match="^position:"):
        cnn.apply(params, obs, _pos(3), cfg)
    with pytest.raises(ValueError, match="^position:"):
        cnn.apply(params, obs, _pos().astype(jnp.float32), cfg)
    with pytest.raises(ValueError, match="^obs:"):
        cnn.init(jax.random.key(0), cfg, (H, W, 2))


def test_remat_same_values_and_grads():
    obs = _obs(jax.random.key(1))
    cfgs = [CNNConfig(k=3, channels=5, remat=r) for r in (False, True)]
    params = _randomise(jax.random.key(2), cnn.init(jax.random.key(0), cfgs[0], (H, W, C)))

    def loss(p, cfg):
        return jnp.sum(cnn.apply(p, obs, _pos(), cfg).logits ** 2)

    (l0, g0), (l1, g1) = (jax.value_and_grad(loss)(params, c) for c in cfgs)
    np.testing.assert_allclose(l0, l1, rtol=1e-6)
    chex.assert_trees_all_close(g0, g1, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("impl", IMPLS)
def test_jit_compiles_once_and_vmap_matches(impl):
    cfg = CNNConfig(k=2, channels=4, impl=impl)
    params = cnn.init(jax.random.key(0), cfg, (H, W, C))

    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(p, obs, pos):
        return cnn.apply(p, obs, pos, cfg).logits

    obs = _obs(jax.random.key(1), b=6)
    out = f(params, obs, _pos(6))
    f(params, _obs(jax.random.key(2), b=6), _pos(6))  # new values, no retrace
    g = jax.vmap(lambda o, q: cnn.apply(params, o, q, cfg).logits)
    batched = g(obs.reshape(3, 2, H, W, C), _pos(6).reshape(3, 2, 2))
    np.testing.assert_allclose(batched.reshape(6, 8), out, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("impl", IMPLS)
def test_one_adam_step_lowers_the_loss(impl):
    cfg = CNNConfig(k=3, channels=8, mlp_hidden=16, impl=impl)
    params = cnn.init(jax.random.key(0), cfg, (H, W, C))
    obs = _obs(jax.random.key(1), b=8)
    labels = jnp.arange(8) % 8
    opt = optax.adam(1e-2)

    def loss(p):
        logits = cnn.apply(p, obs, _pos(8), cfg).logits
        return optax.softmax_cross_entropy_with_integer_labels(logits, labels).mean()

    @jax.jit
    def step(p, s):
        value, grads = jax.value_and_grad(loss)(p)
        updates, s = opt.update(grads, s, p)
        return optax.apply_updates(p, updates), s, value

    state = opt.init(params)
    params1, state, l0 = step(params, state)
    assert jnp.isfinite(l0)
    grads = jax.grad(loss)(params)
    # The gradient reaches the tied conv weights through the recurrence.
    assert float(jnp.abs(grads["conv1_kernel"]).max()) > 0
    assert float(jnp.abs(grads["conv2_kernel"]).max()) > 0
    assert float(loss(params1)) < float(l0)
