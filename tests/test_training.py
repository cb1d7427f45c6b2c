"""Training: a step lowers the loss, a tiny run learns, curriculum, resume equals an uninterrupted run."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import evaluation, models, training
from vin_jax.data import building, datasets
from vin_jax.domains import gridworld
from vin_jax.models import vin
from vin_jax.training import batching, checkpoints, losses

GRID = gridworld.GridWorldConfig(6, 6, 6)


@pytest.fixture(scope="module")
def tiny():
    cfg = datasets.DatasetConfig(grid=GRID, num_maps=40, pairs_per_map=4, seed=0)
    return building.build_dataset(jax.random.key(0), cfg)


def _vin(include_agent=True, **kw):
    return vin.VINConfig(k=8, l_h=16, include_agent=include_agent, impl="reference", **kw)


@pytest.mark.parametrize("include_agent", [True, False])
def test_one_step_lowers_loss_on_fixed_batch(tiny, include_agent):
    mc = _vin(include_agent)
    tc = training.TrainConfig(batch_size=32, learning_rate=1e-2, schedule="constant")
    batcher = batching.Batcher(tiny, losses.uses_path_mode(mc), tc)
    batch, stage = batcher.batch(0, 0, 0, 10)
    batch = {k: jnp.asarray(v) for k, v in batch.items()}
    opt = training.make_optimizer(tc, 10)
    params = models.make(mc).init(jax.random.key(0), (6, 6))
    state = training.TrainState(params, opt.init(params), jnp.int32(0))
    step = training.make_train_step(mc, tc, opt)
    loss_fn = losses.make_loss_fn(mc, tc)
    obstacles = jnp.asarray(tiny.obstacles)
    before = float(loss_fn(params, obstacles, batch, stage)[0])
    for _ in range(5):
        state, loss, _ = step(state, obstacles, batch, jnp.int32(stage))
    after = float(loss_fn(state.params, obstacles, batch, stage)[0])
    assert np.isfinite(before) and after < before - 0.05
    grads = jax.grad(lambda p: loss_fn(p, obstacles, batch, stage)[0])(params)
    assert all(np.isfinite(np.asarray(g)).all() for g in jax.tree.leaves(grads))


def test_optimal_set_loss_is_at_most_label_loss():
    logits = jax.random.normal(jax.random.key(1), (20, 8))
    optimal = jax.random.bernoulli(jax.random.key(2), 0.4, (20, 8)).at[:, 3].set(True)
    label = jnp.full((20,), 3)
    a = losses.action_loss(logits, label, optimal, "label")
    b = losses.action_loss(logits, label, optimal, "optimal_set")
    assert (b <= a + 1e-6).all() and (b < a - 1e-6).any()


def test_tiny_run_learns_tiny_dataset(tiny):
    mc = _vin(False)
    tc = training.TrainConfig(batch_size=16, epochs=25, learning_rate=1e-2, eval_pairs=0)
    res = training.train(mc, tc, tiny, progress=False)
    acc = evaluation.state_accuracy(res.params, mc, tiny)
    assert acc["optimal_accuracy"] > 0.9
    assert res.metrics[-1]["loss"] < res.metrics[0]["loss"] * 0.5


def test_curriculum_grows_distances(tiny):
    tc = training.TrainConfig(batch_size=16, epochs=4, curriculum=True)
    b = batching.Batcher(tiny, False, tc)
    total = 40
    stages = [b.stage(s, total) for s in range(total)]
    assert stages[0] == 1 and stages[-1] == b.max_distance
    assert all(x <= y for x, y in zip(stages, stages[1:], strict=False))
    first, _ = b.batch(0, 0, 0, total)
    assert (first["distance"] == 1).all()
    mid_step = total // 2
    batch, stage = b.batch(0, 0, mid_step, total)
    assert (batch["distance"] <= stage).all()


def test_epoch_samples_walk_one_stream_of_shuffled_passes(tiny):
    full = batching.Batcher(tiny, False, training.TrainConfig(batch_size=16))
    n = full.n
    small = batching.Batcher(tiny, False, training.TrainConfig(batch_size=16, epoch_samples=48))
    assert small.steps_per_epoch() == 3 and full.steps_per_epoch() == n // 16
    # Epochs of 3 batches: in order, they cover pass 0's order then pass 1's, never repeating
    # a sample within a pass.
    seen = []
    for step in range(2 * n // 16 + 2):
        batch, _ = small.batch(step // 3, step % 3, step, 100)
        seen.append(batch["position"])
    seen = np.concatenate(seen)
    ref = full.arrays["position"]
    order0 = np.random.default_rng([0, 0, 0]).permutation(n)
    order1 = np.random.default_rng([0, 0, 1]).permutation(n)
    np.testing.assert_array_equal(seen[:n], ref[order0])
    np.testing.assert_array_equal(seen[n : 2 * n], ref[order1])
    # Without epoch_samples an epoch is pass `epoch` (unchanged behaviour).
    np.testing.assert_array_equal(full.batch(1, 0, 0, 10)[0]["position"], ref[order1[:16]])
    with pytest.raises(ValueError, match="epoch_samples"):
        training.TrainConfig(epoch_samples=0)


def test_a_config_field_added_at_none_keeps_old_runs_resumable(tmp_path):
    old = {"model": {"k": 3}, "train": {"epochs": 2}}
    checkpoints.Manager(tmp_path, old).close()
    checkpoints.Manager(tmp_path, {"model": {"k": 3}, "train": {"epochs": 2, "new": None}}).close()
    with pytest.raises(ValueError, match="train.new: None != 5"):
        checkpoints.Manager(tmp_path, {"model": {"k": 3}, "train": {"epochs": 2, "new": 5}})


def _params_equal(a, b):
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def test_resume_ends_where_uninterrupted_run_would(tiny, tmp_path, monkeypatch):
    mc = _vin(True)
    tc = training.TrainConfig(batch_size=32, epochs=3, eval_pairs=8)
    full = training.train(mc, tc, tiny, tiny, run_dir=tmp_path / "full", progress=False)

    real_save = checkpoints.Manager.save

    def save_then_die(self, epoch, state):
        real_save(self, epoch, state)
        if epoch == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoints.Manager, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        training.train(mc, tc, tiny, tiny, run_dir=tmp_path / "killed", progress=False)
    monkeypatch.setattr(checkpoints.Manager, "save", real_save)
    with pytest.raises(ValueError, match="resume"):
        training.train(mc, tc, tiny, tiny, run_dir=tmp_path / "killed", progress=False)
    resumed = training.train(
        mc, tc, tiny, tiny, run_dir=tmp_path / "killed", resume=True, progress=False
    )
    assert _params_equal(full.params, resumed.params)
    assert [m["epoch"] for m in resumed.metrics] == [1, 2, 3]
    assert resumed.metrics[-1]["loss"] == pytest.approx(full.metrics[-1]["loss"])
    lines = (tmp_path / "killed" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 3


def test_checkpoint_from_another_config_is_refused(tiny, tmp_path):
    mc = _vin(True)
    tc = training.TrainConfig(batch_size=32, epochs=1, eval_pairs=0)
    training.train(mc, tc, tiny, run_dir=tmp_path / "r", progress=False)
    other = dataclasses.replace(mc, l_h=8)
    with pytest.raises(ValueError, match="another config.*l_h"):
        training.train(other, tc, tiny, run_dir=tmp_path / "r", resume=True, progress=False)


def test_nan_loss_stops_with_step_and_keeps_checkpoint(tiny, tmp_path, monkeypatch):
    mc = _vin(True)
    tc = training.TrainConfig(batch_size=32, epochs=3, eval_pairs=0)
    real_save = checkpoints.Manager.save

    def save_then_die(self, epoch, state):
        real_save(self, epoch, state)
        if epoch == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoints.Manager, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        training.train(mc, tc, tiny, run_dir=tmp_path / "n", progress=False)
    monkeypatch.setattr(checkpoints.Manager, "save", real_save)

    real = losses.action_loss
    monkeypatch.setattr(losses, "action_loss", lambda *a: real(*a) * jnp.nan)
    with pytest.raises(FloatingPointError, match=r"step \d+ \(epoch 3\).*checkpoint: epoch 2"):
        training.train(mc, tc, tiny, run_dir=tmp_path / "n", resume=True, progress=False)
    manager = checkpoints.Manager(tmp_path / "n" / "checkpoints", _saved_config(tmp_path / "n"))
    assert manager.latest_epoch() == 2
    lines = (tmp_path / "n" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 2


def _saved_config(run_dir):
    import json

    return json.loads((run_dir / "checkpoints" / "run_config.json").read_text())


def test_bad_train_config():
    with pytest.raises(ValueError, match="optimizer"):
        training.TrainConfig(optimizer="sgd")
    with pytest.raises(ValueError, match="batch_size"):
        training.TrainConfig(batch_size=0)
