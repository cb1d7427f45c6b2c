"""Training an options metacontroller that uses its options: the prefer-options loss, the
path-state option data, decisions per primitive step; and the validation split the options
experiment chooses its settings on."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from option_helpers import flat_dataset

import vin_jax
from vin_jax import training
from vin_jax.data import building, datasets
from vin_jax.data import io as data_io
from vin_jax.domains import gridworld
from vin_jax.models import vin
from vin_jax.options import data as option_data
from vin_jax.options import grid_options as options
from vin_jax.options import rollout as option_rollout
from vin_jax.training import losses

# Compile-bound (small maps, many programs): 75 s optimised, 45 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")


@pytest.fixture(scope="module")
def flat():
    return flat_dataset()


def test_preferred_set_keeps_the_optimal_options_where_any_exists():
    opt = np.zeros((3, 24), bool)
    opt[0, [1, 3]] = True  # moves only: kept
    opt[1, [1, 9, 20]] = True  # a move and two options: the options
    opt[2, [0, 8]] = True
    got = np.asarray(losses.preferred_set(jnp.asarray(opt)))
    want = opt.copy()
    want[1, 1] = want[2, 0] = False
    np.testing.assert_array_equal(got, want)
    flat8 = np.eye(8, dtype=bool)[[2, 5]] | np.eye(8, dtype=bool)[[3, 3]]
    np.testing.assert_array_equal(np.asarray(losses.preferred_set(jnp.asarray(flat8))), flat8)


def test_prefer_options_loss_is_the_set_loss_on_the_optimal_options():
    rng = np.random.default_rng(0)
    logits = jnp.asarray(rng.normal(size=(64, 24)), jnp.float32)
    opt = rng.random((64, 24)) < 0.2
    opt[:32, 8:] = False  # half the states: moves only
    opt[:, 0] = True  # every state has an optimal move
    label = np.argmax(opt, -1)
    pref = losses.action_loss(logits, label, jnp.asarray(opt), "prefer_options")
    full = losses.action_loss(logits, label, jnp.asarray(opt), "optimal_set")
    has_option = opt[:, 8:].any(-1)
    assert has_option.any() and (~has_option).any()
    # Less mass is allowed where an option is optimal (moves no longer count), same elsewhere.
    assert np.all(np.asarray(pref)[has_option] > np.asarray(full)[has_option])
    np.testing.assert_allclose(np.asarray(pref)[~has_option], np.asarray(full)[~has_option])
    logp = jax.nn.log_softmax(logits)
    i = int(np.flatnonzero(has_option)[0])
    want = -jax.nn.logsumexp(logp[i][8:][opt[i, 8:]])
    np.testing.assert_allclose(float(pref[i]), float(want), rtol=1e-6)
    training.TrainConfig(loss="prefer_options")  # a valid choice
    with pytest.raises(ValueError, match="loss"):
        training.TrainConfig(loss="prefer")


def test_path_states_cover_every_shortest_path_state_with_24_action_labels(flat):
    ds = option_data.option_dataset(flat, states="path", chunk=5)
    np.testing.assert_array_equal(ds.position, flat.position)
    np.testing.assert_array_equal(ds.sample_pair, flat.sample_pair)
    np.testing.assert_array_equal(ds.distance, flat.distance)
    opt, label = np.asarray(ds.optimal), np.asarray(ds.label)
    assert opt.shape == (flat.num_samples, options.NUM_ACTIONS)
    np.testing.assert_array_equal(opt[:, :8], np.asarray(flat.optimal))  # the same moves
    assert opt[np.arange(len(label)), label].all()  # labels are optimal
    np.testing.assert_array_equal(label >= 8, opt[:, 8:].any(-1))  # an option wherever one is
    # The decision states are a subset of the states the path data could score: same sets.
    dec = option_data.option_dataset(flat)
    assert dec.num_samples < ds.num_samples
    with pytest.raises(ValueError, match="states"):
        option_data.option_dataset(flat, states="all")


def test_decisions_per_step_counts_strict_rollouts_only():
    length = np.array([4, 6, 3])
    rollouts = vin_jax.evaluation.RolloutMetrics(
        strict=np.array([True, True, False]),
        loose=np.array([True, True, False]),
        steps=length.copy(),
        reached=np.array([True, True, False]),
        hit=np.array([False, False, True]),
        length=length,
    )
    m = option_rollout.OptionMetrics(rollouts, np.array([2, 3, 9]), np.array([2, 3, 0]))
    out = option_rollout.summarize(m)
    assert out["decisions_per_step"] == pytest.approx(5 / 10)
    assert out["option_fraction"] == pytest.approx(5 / 14)


def test_prefer_options_training_uses_options_where_the_optimal_set_loss_does_not(flat):
    # The trap: every shortest primitive path is in the optimal set, so the optimal-set loss
    # learns a flat planner that ignores its options; preferring options keeps them.
    ds = option_data.option_dataset(flat, states="path")
    config = vin.VINConfig(k=8, l_h=8, l_q=24, num_actions=24, kernel_size=5)
    fraction = {}
    for loss in ("prefer_options", "optimal_set"):
        tc = training.TrainConfig(
            batch_size=16, epochs=12, loss=loss, eval_pairs=0, learning_rate=1e-2
        )
        res = training.train(config, tc, ds, None, progress=False)
        m = option_rollout.evaluate(res.params, config, option_data.option_dataset(flat))
        fraction[loss] = m["option_fraction"]
    assert fraction["prefer_options"] > 0.6 and fraction["optimal_set"] < 0.3, fraction


def _grid_config(seed=0):
    return datasets.DatasetConfig(
        grid=gridworld.GridWorldConfig(6, 6, 6), num_maps=30, pairs_per_map=2, seed=seed
    )


def test_validation_layouts_are_distinct_from_train_and_test_and_reproducible(tmp_path):
    config = _grid_config()
    train, test = data_io.load_or_build(config, tmp_path, 20, progress=False)
    val = data_io.load_or_build_validation(config, 25, tmp_path, 20, progress=False)
    keys = lambda ds: {datasets.layout_key(o) for o in np.asarray(ds.obstacles)}  # noqa: E731
    assert len(keys(val)) == val.num_maps == 25
    assert not keys(val) & (keys(train) | keys(test))
    again = building.build_validation(config, 25, keys(train) | keys(test))
    np.testing.assert_array_equal(again.obstacles, val.obstacles)
    np.testing.assert_array_equal(again.start, val.start)
    # Cached: a second call reads the file; a changed file is detected and rebuilt.
    (path,) = tmp_path.glob("*-val25.npz")
    mtime = path.stat().st_mtime_ns
    data_io.load_or_build_validation(config, 25, tmp_path, 20, progress=False)
    assert path.stat().st_mtime_ns == mtime
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["label"] = (arrays["label"] + 1) % 8
    np.savez(path, **arrays)
    rebuilt = data_io.load_or_build_validation(config, 25, tmp_path, 20, progress=False)
    np.testing.assert_array_equal(rebuilt.label, val.label)


def test_train_and_evaluate_draws_its_curves_from_the_validation_split(tmp_path):
    config = _grid_config()
    train, test = data_io.load_or_build(config, tmp_path, 20, progress=False)
    val = data_io.load_or_build_validation(config, 7, tmp_path, 20, progress=False)
    model = vin.VINConfig(k=6, l_h=4)
    tc = training.TrainConfig(batch_size=8, epochs=1, eval_pairs=1000)
    res = vin_jax.train_and_evaluate(
        model, tc, train, test, run_dir=tmp_path / "run", validation_ds=val, progress=False
    )
    assert res.metrics[-1]["pairs"] == val.num_pairs != test.num_pairs
    assert res.final["pairs"] == test.num_pairs
    assert json.loads((tmp_path / "run" / "config.json").read_text())["curves_split"] == (
        "validation"
    )
