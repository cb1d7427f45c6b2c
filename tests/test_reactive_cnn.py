"""Tests of the VIN paper's reactive CNN baseline (vin_jax.models.reactive_cnn)."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import evaluation, models, training
from vin_jax.data import building, datasets
from vin_jax.domains import gridworld
from vin_jax.models import reactive_cnn
from vin_jax.models.reactive_cnn import ReactiveCNNConfig

H, W, C = 5, 7, 3  # odd sides: the pooling's ragged last row and column are exercised
SMALL = ReactiveCNNConfig(filters=(4, 5, 6), pool_after=(0, 1))


def _obs(seed, b=2, h=H, w=W):
    return jnp.asarray(np.random.default_rng(seed).random((b, h, w, C)) < 0.3, jnp.float32)


def _pos(b=2):
    return jnp.zeros((b, 2), jnp.int32)


@pytest.fixture(scope="module")
def small_params():
    """Random O(1) parameters (non-zero biases) in init's tree."""
    shapes = jax.eval_shape(lambda: reactive_cnn.init(jax.random.key(0), SMALL, (H, W, C)))
    rng = np.random.default_rng(1)
    return jax.tree.map(lambda x: jnp.asarray(0.5 * rng.standard_normal(x.shape), x.dtype), shapes)


def _np_forward(params, obs, cfg):
    """The model as the module docstring writes it, in float64 numpy (explicit shifts and a
    max over each 2x2 window, the ragged edge on its own)."""
    p = jax.tree.map(lambda a: np.asarray(a, np.float64), params)
    x = np.asarray(obs, np.float64)
    for i in range(len(cfg.filters)):
        kernel = p[f"conv{i}_kernel"]
        b, h, w, _ = x.shape
        xp = np.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
        y = np.zeros((b, h, w, kernel.shape[-1]))
        for di in range(3):
            for dj in range(3):
                y += xp[:, di : di + h, dj : dj + w, :] @ kernel[di, dj]
        x = np.maximum(y + p[f"conv{i}_bias"], 0)
        if i in cfg.pool_after:
            ho, wo = -(-h // 2), -(-w // 2)
            pooled = np.empty((b, ho, wo, x.shape[-1]))
            for r in range(ho):
                for c in range(wo):
                    pooled[:, r, c] = x[:, 2 * r : 2 * r + 2, 2 * c : 2 * c + 2].max(axis=(1, 2))
            x = pooled
    logits = x.reshape(x.shape[0], -1) @ p["head"]["kernel"] + p["head"]["bias"]
    return logits, x


def test_matches_numpy(small_params):
    obs = _obs(0)
    out = reactive_cnn.apply(small_params, obs, _pos(), SMALL)
    logits, features = _np_forward(small_params, obs, SMALL)
    chex.assert_shape(out.logits, (2, 8))
    chex.assert_shape(out.features, (2, 2, 2, 6))  # 5x7 -> 3x4 -> 2x2
    np.testing.assert_allclose(out.features, features, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out.logits, logits, rtol=1e-5, atol=1e-5)


def test_every_parameter_gets_a_gradient(small_params):
    obs, labels = _obs(3, b=4), jnp.array([0, 3, 5, 7])

    def loss(p):
        logits = reactive_cnn.apply(p, obs, _pos(4), SMALL).logits
        return -jax.nn.log_softmax(logits)[jnp.arange(4), labels].mean()

    grads = jax.grad(loss)(small_params)
    assert all(float(jnp.abs(g).max()) > 0 for g in jax.tree.leaves(grads))
    # and it is the loss's gradient: a small step against it lowers the loss
    stepped = jax.tree.map(lambda p, g: p - 1e-2 * g, small_params, grads)
    assert float(loss(stepped)) < float(loss(small_params))


@pytest.mark.parametrize("size,side", [(8, 2), (16, 4), (28, 7)])
def test_paper_network_shapes(size, side):
    cfg = ReactiveCNNConfig()
    assert cfg.feature_shape(size, size) == (side, side, 100)
    params = jax.eval_shape(lambda: reactive_cnn.init(jax.random.key(0), cfg, (size, size, 3)))
    chex.assert_shape(params["head"]["kernel"], (side * side * 100, 8))
    convs = [params[f"conv{i}_kernel"].shape for i in range(5)]
    assert convs == [
        (3, 3, 3, 50),
        (3, 3, 50, 50),
        (3, 3, 50, 100),
        (3, 3, 100, 100),
        (3, 3, 100, 100),
    ]


def test_init_scale_and_zero_biases():
    params = reactive_cnn.init(jax.random.key(0), ReactiveCNNConfig(), (8, 8, 3))
    k = np.asarray(params["conv3_kernel"])
    assert abs(k.std() - (1 / (9 * 100)) ** 0.5) < 0.1 * (1 / 900) ** 0.5  # lecun normal
    assert not np.asarray(params["conv0_bias"]).any()


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"filters": ()}, "filters"),
        ({"filters": 50}, "filters"),
        ({"pool_after": 0}, "pool_after"),
        ({"filters": (4, 0)}, "filters"),
        ({"pool_after": (5,)}, "pool_after"),
        ({"pool_after": (1, 1)}, "pool_after"),
        ({"num_actions": 0}, "num_actions"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        ReactiveCNNConfig(**kwargs)


def test_the_agent_is_always_an_input_channel():
    cfg = ReactiveCNNConfig()
    assert cfg.include_agent is True and cfg.in_channels == 3
    with pytest.raises(TypeError):
        ReactiveCNNConfig(include_agent=True)


def test_apply_validation_names_the_argument(small_params):
    obs = _obs(1)
    with pytest.raises(ValueError, match="^obs:"):
        reactive_cnn.apply(small_params, obs[..., :2], _pos(), SMALL)
    with pytest.raises(ValueError, match="^obs:.*grid"):
        reactive_cnn.apply(small_params, _obs(1, h=H + 4), _pos(), SMALL)
    with pytest.raises(ValueError, match="^position:"):
        reactive_cnn.apply(small_params, obs, _pos(3), SMALL)


def test_jit_and_vmap_agree(small_params):
    obs = _obs(4, b=6)
    f = jax.jit(lambda p, o: reactive_cnn.apply(p, o, _pos(o.shape[0]), SMALL).logits)
    out = f(small_params, obs)
    g = jax.vmap(lambda o: reactive_cnn.apply(small_params, o, _pos(2), SMALL).logits)
    np.testing.assert_allclose(
        g(obs.reshape(3, 2, H, W, C)).reshape(6, 8), out, rtol=1e-5, atol=1e-5
    )


def test_config_round_trips_through_models():
    cfg = ReactiveCNNConfig(filters=(4, 6), pool_after=(1,))
    import json

    d = json.loads(json.dumps(models.config_to_dict(cfg)))  # as config.json stores it
    assert models.config_from_dict(d) == cfg


def test_trains_with_the_library_loop():
    """training.train runs it like the other planners and it learns a tiny dataset."""
    grid = gridworld.GridWorldConfig(6, 6, 4)
    ds = building.build_dataset(
        jax.random.key(0), datasets.DatasetConfig(grid=grid, num_maps=30, pairs_per_map=4, seed=0)
    )
    mc = ReactiveCNNConfig(filters=(16, 16, 32), pool_after=(0,))
    tc = training.TrainConfig(batch_size=32, epochs=30, learning_rate=3e-3, eval_pairs=0)
    before = evaluation.state_accuracy(models.make(mc).init(jax.random.key(0), (6, 6)), mc, ds)
    res = training.train(mc, tc, ds, progress=False)
    after = evaluation.state_accuracy(res.params, mc, ds)
    assert after["optimal_accuracy"] > 0.8 > before["optimal_accuracy"] + 0.3
