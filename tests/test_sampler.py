"""The one batch sampler (vin_jax.training.batching.IndexSampler) of every training, the
hierarchy's included: its three modes, its streams, and the settings it refuses."""

import numpy as np
import pytest

from vin_jax import training
from vin_jax.hierarchy import train as ht
from vin_jax.training.batching import IndexSampler


def test_default_mode_is_one_shuffled_pass_an_epoch_and_wraps_a_short_set():
    s = IndexSampler(10, training.TrainConfig(batch_size=4, seed=3))
    assert s.steps_per_epoch() == 2
    got = np.concatenate([s.indices(1, i) for i in range(2)])
    np.testing.assert_array_equal(got, np.random.default_rng([3, 0, 1]).permutation(10)[:8])
    # epoch_rows: an epoch of a smaller set covers as many rows as the largest (wrapping).
    small = IndexSampler(3, training.TrainConfig(batch_size=4), epoch_rows=10)
    rows = np.concatenate([small.indices(0, i) for i in range(small.steps_per_epoch())])
    assert small.steps_per_epoch() == 2 and len(rows) == 8 and set(rows) == {0, 1, 2}


def test_streams_draw_different_orders_deterministically():
    tc = training.TrainConfig(batch_size=5)
    a, b = IndexSampler(50, tc, stream=(1, 0)), IndexSampler(50, tc, stream=(1, 1))
    assert not np.array_equal(a.indices(0, 0), b.indices(0, 0))
    np.testing.assert_array_equal(
        a.indices(2, 3), IndexSampler(50, tc, stream=(1, 0)).indices(2, 3)
    )


def test_epoch_samples_and_curriculum():
    tc = training.TrainConfig(batch_size=4, epoch_samples=8)
    s = IndexSampler(6, tc)
    seen = np.concatenate([s.indices(e, i) for e in range(3) for i in range(2)])
    assert sorted(seen[:6]) == list(range(6)) and sorted(seen[6:12]) == list(range(6))
    distance = np.array([3, 1, 2, 1, 3, 2])
    c = IndexSampler(6, training.TrainConfig(batch_size=16, curriculum=True), distance=distance)
    assert c.stage(0, 30) == 1 and c.stage(29, 30) == 3
    assert set(distance[c.indices(0, 0, 0, 30)]) == {1}


def test_settings_it_cannot_honour_are_refused():
    with pytest.raises(ValueError, match="curriculum: this training has no distances"):
        IndexSampler(5, training.TrainConfig(curriculum=True))
    with pytest.raises(ValueError, match="n: expected at least one"):
        IndexSampler(0, training.TrainConfig())
    # The hierarchy's trainings refuse a curriculum before building anything.
    with pytest.raises(ValueError, match="train_config.curriculum"):
        ht.train_metacontroller(None, training.TrainConfig(curriculum=True), None)


def test_named_key_streams_differ_and_refuse_unknown_names():
    import jax

    from vin_jax import keys

    a = jax.random.key_data(keys.stream(0, keys.TEST, 1))
    assert not np.array_equal(a, jax.random.key_data(keys.stream(0, keys.TEST, 2)))
    assert not np.array_equal(a, jax.random.key_data(keys.stream(0, keys.VALIDATION, 1)))
    np.testing.assert_array_equal(a, jax.random.key_data(keys.stream(0, keys.TEST, 1)))
    with pytest.raises(ValueError, match="name: expected one of"):
        keys.stream(0, 99)
    with pytest.raises(ValueError, match="seed: expected an int >= 0"):
        keys.stream(-1, keys.TEST)


def test_the_data_splits_are_drawn_from_the_named_split_keys_of_the_seed():
    import jax

    from vin_jax import keys
    from vin_jax.data import building, datasets
    from vin_jax.domains import gridworld

    cfg = datasets.DatasetConfig(gridworld.GridWorldConfig(6, 6, 4), 4, 2, seed=3)
    splits = building.build_train_test(cfg, 3)
    val = building.build_validation(cfg, 2, exclude=())
    root = jax.random.key(3)
    for got, name, n in ((splits.train, keys.SPLIT_TRAIN, 4), (splits.test, keys.SPLIT_TEST, 3),
                         (val, keys.SPLIT_VALIDATION, 2)):  # fmt: skip
        want = building.build_dataset(
            jax.random.fold_in(root, name), building.held_out_config(cfg, n)
        )
        np.testing.assert_array_equal(got.obstacles, want.obstacles)
        np.testing.assert_array_equal(got.goal, want.goal)
    # Changing a number would draw other data than every shipped planner was trained on.
    assert (keys.SPLIT_TRAIN, keys.SPLIT_TEST, keys.SPLIT_VALIDATION) == (0, 1, 2)
