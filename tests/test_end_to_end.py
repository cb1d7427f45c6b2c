"""Both levels of the four-rooms hierarchy fine-tuned together (vin_jax.hierarchy.end_to_end)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax.domains import four_rooms as fr
from vin_jax.domains.gridworld import observation
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import end_to_end as e2e
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin
from vin_jax.training.config import TrainConfig

SIZE = 9
SUB = hier.sub_config(SIZE, None, 4, "reference")
META = hier.meta_config(5, 3, 4)

pytestmark = pytest.mark.usefixtures("fast_compiles")  # tiny maps: compile-bound


@pytest.fixture(scope="module")
def setting():
    # test_maps = maps: both splits share one compiled data generator
    data = hd.build(hd.DataConfig(fr.FourRoomsConfig(size=SIZE, max_gaps=2), 6, 6, 2, 2, 0))
    sub = hier.init_subcontrollers(jax.random.key(0), SUB, SIZE)
    meta = vin.init(jax.random.key(1), META, (SIZE, SIZE, 2))
    return data.train.meta, {"sub": sub, "meta": meta}


def _map(meta: hd.MetaData, i: int) -> fr.FourRoomsMap:
    return jax.tree.map(lambda x: jnp.asarray(x[i]), meta.maps)


def test_the_mixture_is_the_options_policies_weighted_by_the_metacontroller(setting):
    """At every cell with an available option, p(a|s) = sum_o pi_meta(o|s) pi_o(a|s), computed
    here by hand from the two levels' own outputs; unavailable options get no weight."""
    meta_data, params = setting
    fmap = _map(meta_data, 0)
    log_p, probs, valid = e2e.mixture_log_policy(params, SUB, META, fmap)
    avail = np.moveaxis(np.asarray(fo.option_availability(fmap)), 0, -1)
    np.testing.assert_array_equal(np.asarray(valid), avail.any(-1))
    assert np.asarray(valid).sum() > 20
    np.testing.assert_allclose(np.exp(np.asarray(log_p)).sum(-1)[valid], 1.0, atol=1e-5)
    assert np.all(np.asarray(probs)[~avail] == 0)
    # By hand: the metacontroller's softmax over the available options, each sub-controller's
    # softmax read at the cell's place in its window.
    meta_logits = np.asarray(
        hier.meta_apply(params["meta"], observation(fmap.obstacles, fmap.goal, fmap.goal, False)[None], META)
        .policy_logits[0]
    )  # fmt: skip
    win = hw.option_windows(fmap)
    sub_logits = np.asarray(
        hier.sub_apply(params["sub"], hw.sub_observation(win.obstacles, win.targets)[:, None], SUB)
        .policy_logits[:, 0]
    )  # fmt: skip
    origin = np.asarray(win.origin)
    for r, c in np.argwhere(np.asarray(valid)):
        opts = np.flatnonzero(avail[r, c])
        w = np.exp(meta_logits[r, c, opts] - meta_logits[r, c, opts].max())
        w /= w.sum()
        expect = np.zeros(8)
        for wo, o in zip(w, opts, strict=True):
            z = sub_logits[o, r - origin[o, 0], c - origin[o, 1]]
            expect += wo * np.exp(z - z.max()) / np.exp(z - z.max()).sum()
        np.testing.assert_allclose(np.exp(np.asarray(log_p[r, c])), expect, atol=1e-5)
        np.testing.assert_allclose(np.asarray(probs[r, c, opts]), w, atol=1e-5)


def test_fine_tuning_moves_both_levels_and_lowers_the_loss(setting):
    meta_data, params = setting
    loss = e2e.loss_fn(SUB, META)
    maps = jax.tree.map(jnp.asarray, meta_data.maps)
    pairs = jnp.arange(meta_data.maps.obstacles.shape[0])
    value_and_grad = jax.jit(jax.value_and_grad(lambda p: loss(p, maps, pairs)[0]))
    before, grads = value_and_grad(params)
    for level in ("sub", "meta"):
        assert sum(float(jnp.abs(g).sum()) for g in jax.tree.leaves(grads[level])) > 0, level
    tc = TrainConfig(learning_rate=1e-2, batch_size=4, epochs=3, loss="optimal_set")
    res = e2e.finetune(params["sub"], SUB, params["meta"], META, tc, meta_data, progress=False)
    after, _ = value_and_grad(res.params)
    assert float(after) < float(before) - 0.05, (before, after)
    for level in ("sub", "meta"):
        moved = jax.tree.map(
            lambda a, b: float(jnp.abs(a - b).max()), params[level], res.params[level]
        )
        assert max(jax.tree.leaves(moved)) > 0, level
    assert [m["epoch"] for m in res.metrics] == [1, 2, 3]
    assert all(0.0 <= m["train_accuracy"] <= 1.0 for m in res.metrics)


def test_the_label_loss_reads_the_experts_one_move(setting):
    """With ``label`` the loss is -log p(expert's move): never below the optimal-set loss,
    which sums the probability of every optimal move."""
    meta_data, params = setting
    maps = jax.tree.map(jnp.asarray, meta_data.maps)
    pairs = jnp.arange(maps.obstacles.shape[0])
    label = e2e.loss_fn(SUB, META, "label")(params, maps, pairs)[0]
    optimal_set = e2e.loss_fn(SUB, META, "optimal_set")(params, maps, pairs)[0]
    assert float(label) >= float(optimal_set) - 1e-6


def test_what_fine_tuning_cannot_honour_is_refused(setting):
    meta_data, params = setting
    tc = TrainConfig(learning_rate=1e-2, batch_size=4, epochs=1)
    with pytest.raises(ValueError, match="curriculum"):
        e2e.finetune(
            params["sub"], SUB, params["meta"], META, dataclasses.replace(tc, curriculum=True),
            meta_data,
        )  # fmt: skip
    with pytest.raises(ValueError, match="train_config.loss"):
        e2e.finetune(
            params["sub"], SUB, params["meta"], META,
            dataclasses.replace(tc, loss="prefer_options"), meta_data,
        )  # fmt: skip
    one = jax.tree.map(lambda x: x[0], params["sub"])
    with pytest.raises(ValueError, match="sub_params: expected the 9 sub-controllers"):
        e2e.finetune(one, SUB, params["meta"], META, tc, meta_data)
    with pytest.raises(ValueError, match="data: expected"):
        e2e.finetune(params["sub"], SUB, params["meta"], META, tc, meta_data.path)
    with pytest.raises(ValueError, match="kind"):
        e2e.loss_fn(SUB, META, "prefer_options")
