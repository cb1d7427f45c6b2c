"""Models as values (``vin_jax.models.make``) and the one batching convention: every registered
model jits, vmaps and differentiates with no static arguments, takes bool maps and one example or
a batch; forward mode works or says what to do."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vin_jax
from vin_jax import models
from vin_jax.domains import gridworld
from vin_jax.models import cnn, gated_prop, mvprop, reactive_cnn, vin

# Compile-bound (small maps, many programs): 87 s optimised, 59 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

CONFIGS = [
    vin.VINConfig(k=5, l_h=4, include_agent=False),
    vin.VINConfig(k=5, l_h=4),
    cnn.CNNConfig(k=3, channels=4),
    reactive_cnn.ReactiveCNNConfig(filters=(4, 4), pool_after=(0,)),
    mvprop.MVPropConfig(l_h=4),
    gated_prop.GatedPropConfig(l_h=4),
]


@pytest.fixture(scope="module")
def batch():
    cfg = gridworld.GridWorldConfig(8, 8, 6)
    m = jax.vmap(lambda k: gridworld.generate(k, cfg))(jax.random.split(jax.random.key(0), 4))
    return m


def test_every_registered_model_is_covered():
    assert {type(c).__name__ for c in CONFIGS} == set(models.MODELS)


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: type(c).__name__)
def test_a_model_jits_differentiates_and_batches_as_documented(config, batch):
    model = models.make(config)
    assert models.make(config) == model and hash(models.make(config)) == hash(model)
    params = model.init(jax.random.key(1), (8, 8))
    obs = gridworld.observation(batch.obstacles, batch.start, batch.goal, config.include_agent)
    assert obs.shape == (4, 8, 8, config.in_channels)  # observation takes a batch
    one_obs = gridworld.observation(batch.obstacles[0], batch.start[0], batch.goal[0],
                                  config.include_agent)  # fmt: skip
    np.testing.assert_array_equal(obs[0], one_obs)
    out = jax.jit(model.apply)(params, obs, batch.start)  # no static arguments
    assert out.logits.shape == (4, config.num_actions)
    one = model.apply(params, one_obs, batch.start[0])  # one example: no batch axis
    np.testing.assert_allclose(one.logits, out.logits[0], rtol=1e-5, atol=1e-5)
    as_bool = model.apply(params, obs.astype(bool), batch.start)  # bool observations
    # float32 rounding: eager and jitted programs may sum in another order
    np.testing.assert_allclose(as_bool.logits, out.logits, rtol=1e-5, atol=1e-6)
    vm = jax.vmap(model.apply, in_axes=(None, 0, 0))(params, obs[:, None], batch.start[:, None])
    np.testing.assert_allclose(vm.logits[:, 0], out.logits, rtol=1e-5, atol=1e-5)
    grads = jax.grad(lambda p: model.apply(p, obs, batch.start).logits.sum())(params)
    assert all(np.isfinite(np.asarray(g)).all() for g in jax.tree.leaves(grads))

    def f(x):
        return model.apply(params, x, batch.start).logits

    try:
        jax.jvp(f, (obs,), (jnp.ones_like(obs),))
    except TypeError as e:  # a custom VJP: the message says what to do instead
        assert "forward-mode" in str(e)
        assert "impl='reference'" in str(e) or "reverse mode" in str(e)
        if hasattr(config, "impl"):  # the reference path of the same model and parameters works
            ref = models.make(dataclasses.replace(config, impl="reference"))
            _, tangent = jax.jvp(lambda x: ref.apply(params, x, batch.start).logits, (obs,),
                                 (jnp.ones_like(obs),))  # fmt: skip
            assert np.isfinite(np.asarray(tangent)).all()


def test_bool_and_int_maps_make_the_same_observation(batch):
    a = gridworld.observation(batch.obstacles, batch.start, batch.goal)
    b = gridworld.observation(batch.obstacles.astype(jnp.int32), batch.start, batch.goal)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match=r"position: expected shape \(4, 2\)"):
        gridworld.observation(batch.obstacles, batch.start[0], batch.goal)


def test_batches_are_key_deterministic_and_cover_an_epoch():
    from vin_jax.data import building, datasets

    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(6, 6, 3), num_maps=4, pairs_per_map=2)
    ds = building.build_dataset(jax.random.key(0), cfg)
    a = list(vin_jax.data.batches(ds, jax.random.key(3), 8))
    b = list(vin_jax.data.batches(ds, jax.random.key(3), 8))
    c = list(vin_jax.data.batches(ds, jax.random.key(4), 8))
    assert len(a) == ds.num_samples // 8
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.position, y.position)
    assert not all(np.array_equal(x.position, y.position) for x, y in zip(a, c, strict=False))
    first = a[0]
    assert first.obstacles.shape == (8, 6, 6) and first.obstacles.dtype == jnp.bool_
    # each state's label is an optimal move of its own map
    assert np.asarray(first.optimal)[np.arange(8), np.asarray(first.label)].all()
    rest = list(vin_jax.data.batches(ds, jax.random.key(3), 8, drop_last=False))
    assert sum(len(x.label) for x in rest) == ds.num_samples
    with pytest.raises(ValueError, match="batch_size"):
        next(vin_jax.data.batches(ds, jax.random.key(3), 0))
