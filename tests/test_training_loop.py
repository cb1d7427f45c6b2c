"""The one training loop (``training.fit``): the sub-controllers and the metacontroller train
through it and get its behaviour (metrics.jsonl, bit-exact resume, the NaN stop naming the step
and the checkpoint, logging instead of stderr); one step lowers the loss on a fixed batch; a zero
regret weight builds no regret array.

The hierarchy trainers run on small synthetic data of the right shapes (random walls and expert
labels: the loop's behaviour does not depend on the data being a real expert's, and building the
real one compiles for a minute)."""

import json
import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import training
from vin_jax.data.datasets import Dataset
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import train as ht
from vin_jax.models import vin
from vin_jax.training import checkpoints, losses
from vin_jax.training import loop as training_loop

# Compile-bound (small maps, many programs): 59 s optimised, 51 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")

NUM_OPTIONS = fo.NUM_FOUR_ROOMS_OPTIONS
SIZE = 9  # full grids 9 x 9, sub-controller windows 7 x 7


def synthetic_sub_data(num_maps: int = 8, seed: int = 0) -> hd.SubData:
    """SubData of the right shapes: random walls, targets and expert moves (supervision "cells")."""
    rng = np.random.default_rng(seed)
    w = SIZE // 2 + 3
    shape = (NUM_OPTIONS, num_maps, w, w)
    obstacles = rng.random(shape) < 0.2
    labels = np.where(obstacles, -1, rng.integers(0, 8, shape)).astype(np.int32)
    optimal = (rng.random(shape + (8,)) < 0.2) | (np.arange(8) == labels[..., None])
    return hd.SubData(
        obstacles=obstacles,
        targets=rng.random(shape) < 0.1,
        origin=np.zeros(shape[:2] + (2,), np.int32),
        labels=labels,
        optimal=optimal & (labels >= 0)[..., None],
        initiation=labels >= 0,
        datasets=(),
    )


def synthetic_meta_data(num_maps: int = 6, pairs: int = 16, length: int = 3, seed: int = 0):
    """MetaData of the right shapes: ``pairs`` (start, goal) pairs on random maps, ``length``
    decision states each, random expert options (no ``maps``: not for states="cells")."""
    rng = np.random.default_rng(seed)
    s = pairs * length
    label = rng.integers(0, NUM_OPTIONS, s).astype(np.int32)
    onehot = np.arange(NUM_OPTIONS) == label[:, None]
    ds = Dataset(
        obstacles=rng.random((num_maps, SIZE, SIZE)) < 0.2,
        pair_map=rng.integers(0, num_maps, pairs).astype(np.int32),
        start=rng.integers(0, SIZE, (pairs, 2)).astype(np.int32),
        goal=rng.integers(0, SIZE, (pairs, 2)).astype(np.int32),
        length=np.full(pairs, length, np.int32),
        sample_pair=np.repeat(np.arange(pairs), length).astype(np.int32),
        position=rng.integers(0, SIZE, (s, 2)).astype(np.int32),
        label=label,
        optimal=onehot | (rng.random((s, NUM_OPTIONS)) < 0.1),
        distance=np.tile(np.arange(length, 0, -1), pairs).astype(np.int32),
    )
    avail = onehot | (rng.random((s, NUM_OPTIONS)) < 0.5)
    return hd.MetaData(ds, avail, ds, avail, np.ones(pairs, np.int32), None)


SUB_CFG = hier.sub_config(SIZE, k=4, l_h=4)
META_CFG = hier.meta_config(kernel_size=3, k=3, l_h=4)
TC = training.TrainConfig(batch_size=4, epochs=2, learning_rate=1e-2, schedule="constant")


def _train(kind: str, tc=TC, **kw):
    if kind == "sub":
        return ht.train_subcontrollers(SUB_CFG, tc, synthetic_sub_data(), "cells", **kw)
    return ht.train_metacontroller(META_CFG, tc, synthetic_meta_data(), **kw)


def _equal(a, b) -> bool:
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def _kill_after(monkeypatch, epoch: int):
    """Make ``Manager.save`` raise KeyboardInterrupt right after saving ``epoch``."""
    real_save = checkpoints.Manager.save

    def save_then_die(self, e, state):
        real_save(self, e, state)
        if e == epoch:
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoints.Manager, "save", save_then_die)
    return real_save


# --- one step on a fixed batch --------------------------------------------------------------------


def test_one_metacontroller_step_lowers_the_loss_on_a_fixed_batch():
    data = synthetic_meta_data()
    arrays, (avail,) = ht.padded_paths(data.path, data.path_available)
    batch = {k: jnp.asarray(v[:8]) for k, v in {**arrays, "available": avail}.items()}
    obstacles = jnp.asarray(data.path.obstacles)
    loss_fn = jax.jit(ht.meta_loss_fn(META_CFG, "label"))
    opt = training.make_optimizer(TC, 10)
    params = vin.init(jax.random.key(0), META_CFG, (SIZE, SIZE, 2))
    state = training.TrainState(params, opt.init(params), jnp.int32(0))
    step = jax.jit(training.make_update(loss_fn, opt))
    before = float(loss_fn(params, obstacles, batch)[0])
    state, loss, _ = step(state, obstacles, batch)
    after = float(loss_fn(state.params, obstacles, batch)[0])
    assert float(loss) == pytest.approx(before, rel=1e-5)  # the step reports the loss it took
    assert np.isfinite(before) and after < before
    assert int(state.step) == 1


def test_one_vmapped_step_lowers_every_subcontrollers_loss_on_a_fixed_batch():
    data = synthetic_sub_data()
    cells = {
        "obstacles": data.obstacles,
        "targets": data.targets,
        "label": data.labels,
        "optimal": data.optimal,
        "mask": data.initiation,
    }
    cells = jax.tree.map(jnp.asarray, cells)
    maps = jnp.tile(jnp.arange(4, dtype=jnp.int32), (NUM_OPTIONS, 1))
    loss_fn = ht.sub_loss_fn(SUB_CFG, "label")
    opt = training.make_optimizer(TC, 10)
    params = hier.init_subcontrollers(jax.random.key(0), SUB_CFG, SIZE)
    state = training.TrainState(params, jax.vmap(opt.init)(params), jnp.zeros(NUM_OPTIONS, int))
    step = jax.jit(jax.vmap(training.make_update(loss_fn, opt)))
    per_model = jax.jit(jax.vmap(lambda p, c, m: loss_fn(p, c, m)[0]))
    before = np.asarray(per_model(params, cells, maps))
    state, _, _ = step(state, cells, maps)
    after = np.asarray(per_model(state.params, cells, maps))
    assert before.shape == (NUM_OPTIONS,) and np.isfinite(before).all()
    assert (after < before).all()


# --- the hierarchy trainers go through the loop -----------------------------------------------


@pytest.mark.parametrize("kind", ["sub", "meta"])
def test_hierarchy_trainers_write_metrics_and_log_through_the_loop(
    kind, tmp_path, monkeypatch, caplog, capsys
):
    monkeypatch.setattr(training_loop, "PROGRESS_SECONDS", 0.0)  # every step's progress line
    calls = []

    def evaluate(params, epoch):
        calls.append(epoch)
        return {"probe": float(jax.tree.leaves(params)[0].sum()), "probe_epoch": epoch}

    caplog.set_level(logging.INFO, logger="vin_jax.training.loop")
    res = _train(kind, run_dir=tmp_path / "r", evaluate=evaluate)
    assert calls == [1, 2]
    rows = [json.loads(x) for x in (tmp_path / "r" / "metrics.jsonl").read_text().splitlines()]
    assert rows == res.metrics and [r["epoch"] for r in rows] == [1, 2]
    for r in rows:
        assert {"step", "loss", "train_accuracy", "epoch_seconds", "samples_per_second"} <= set(r)
        assert r["probe_epoch"] == r["epoch"] and np.isfinite(r["loss"])
        if kind == "sub":
            assert len(r["loss_per_model"]) == NUM_OPTIONS
            np.testing.assert_allclose(np.mean(r["loss_per_model"]), r["loss"], rtol=1e-5)
    assert rows[1]["step"] == 2 * rows[0]["step"]
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    assert config["train"]["batch_size"] == TC.batch_size and config["model"]["type"] == "VINConfig"
    assert not list((tmp_path / "r").glob("*.tmp"))  # written through a renamed temporary file
    name = "sub-controllers" if kind == "sub" else "metacontroller"
    messages = [r.getMessage() for r in caplog.records]
    assert any(m.startswith(f"{name} epoch 2/2 (100%)") and ": loss" in m for m in messages)
    assert any(m.startswith(f"{name} epoch 1/2: step 1/") and "ETA" in m for m in messages)
    assert "epoch" not in capsys.readouterr().err  # progress goes to logging, not stderr
    if kind == "sub":
        assert jax.tree.leaves(res.params)[0].shape[0] == NUM_OPTIONS


@pytest.mark.parametrize("kind", ["sub", "meta"])
def test_resuming_a_hierarchy_trainer_is_bit_exact(kind, tmp_path, monkeypatch):
    tc = training.TrainConfig(batch_size=4, epochs=2, learning_rate=1e-2)  # cosine schedule
    full = _train(kind, tc, run_dir=tmp_path / "full", progress=False)
    real_save = _kill_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        _train(kind, tc, run_dir=tmp_path / "killed", progress=False)
    monkeypatch.setattr(checkpoints.Manager, "save", real_save)
    with pytest.raises(ValueError, match="already holds checkpoints.*resume"):
        _train(kind, tc, run_dir=tmp_path / "killed", progress=False)
    resumed = _train(kind, tc, run_dir=tmp_path / "killed", resume=True, progress=False)
    assert _equal(full.params, resumed.params)
    assert [m["loss"] for m in resumed.metrics] == [m["loss"] for m in full.metrics]
    assert [m["epoch"] for m in resumed.metrics] == [1, 2]
    lines = (tmp_path / "killed" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["loss"] for x in lines] == [m["loss"] for m in full.metrics]


def test_a_nan_loss_stops_the_metacontroller_naming_the_step_and_the_checkpoint(
    tmp_path, monkeypatch
):
    run = tmp_path / "nan"
    real_save = _kill_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        _train("meta", run_dir=run, progress=False)
    monkeypatch.setattr(checkpoints.Manager, "save", real_save)
    real = losses.masked_loss
    monkeypatch.setattr(losses, "masked_loss", lambda *a: (real(*a)[0] * jnp.nan, real(*a)[1]))
    steps_per_epoch = 16 // TC.batch_size
    with pytest.raises(FloatingPointError) as err:
        _train("meta", run_dir=run, resume=True, progress=False)
    msg = str(err.value)
    step = steps_per_epoch + 1  # the first step of epoch 2, counted from 1
    assert msg.startswith(f"metacontroller: non-finite loss at step {step} (epoch 2)")
    assert f"last good checkpoint: epoch 1 ({run.absolute() / 'checkpoints' / '1'})" in msg
    assert len((run / "metrics.jsonl").read_text().splitlines()) == 1
    saved = json.loads((run / "checkpoints" / "run_config.json").read_text())
    manager = checkpoints.Manager(run / "checkpoints", saved)
    assert manager.latest_epoch() == 1
    manager.close()


# --- the loop itself, on a tiny linear model ------------------------------------------------------


def _linear_loss(params, inputs, batch):
    logits = batch["x"] @ params["w"] * inputs["scale"] * batch["poison"]
    label = batch["y"]
    loss = -jnp.take_along_axis(jax.nn.log_softmax(logits), label[:, None], 1).mean()
    return loss, (jnp.argmax(logits, -1) == label).mean()


def _linear_batches(poisoned: tuple[int, int] | None, models: int | None = None):
    def batches(epoch, i):
        rng = np.random.default_rng([epoch, i])
        batch = {"x": rng.normal(size=(8, 3)).astype(np.float32), "y": rng.integers(0, 2, 8)}
        poison = np.float32(np.nan if (epoch, i) == poisoned else 1.0)
        batch["poison"] = poison
        if models is not None:  # stacked: model 1 alone gets the poison
            batch = {k: np.stack([v] * models) for k, v in batch.items()}
            batch["poison"] = np.where(np.arange(models) == 1, poison, np.float32(1.0))
        return batch

    return batches


@pytest.mark.parametrize("stacked", [False, True])
def test_the_nan_stop_names_the_first_bad_step_of_any_stacked_model(stacked, tmp_path):
    tc = training.TrainConfig(batch_size=8, epochs=3, learning_rate=1e-1)
    opt = training.make_optimizer(tc, 15)
    params = {"w": jnp.zeros((3, 2))}
    state = training.TrainState(params, opt.init(params), jnp.int32(0))
    inputs = {"scale": np.float32(1.0)}
    if stacked:
        state = jax.tree.map(lambda x: jnp.stack([x] * 3), state)
        inputs = {"scale": np.ones(3, np.float32)}
    kw = dict(inputs=lambda: inputs, stacked=stacked, run_dir=tmp_path / "r", progress=False)
    models = 3 if stacked else None
    with pytest.raises(FloatingPointError, match=r"^lin: non-finite loss at step 8 \(epoch 2\); "
                       r"last good checkpoint: epoch 1 \("):  # fmt: skip
        training.fit(state, _linear_loss, opt, _linear_batches((1, 2), models), 5, tc,
                     name="lin", **kw)  # fmt: skip
    rows = (tmp_path / "r" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in rows] == [1]
    with pytest.raises(FloatingPointError, match=r"step 3 \(epoch 1\); last good checkpoint: none "
                       r"\(no run_dir\)"):  # fmt: skip
        training.fit(state, _linear_loss, opt, _linear_batches((0, 2), models), 5, tc,
                     inputs=lambda: inputs, stacked=stacked)  # fmt: skip
    res = training.fit(state, _linear_loss, opt, _linear_batches(None, models), 5, tc,
                       inputs=lambda: inputs, stacked=stacked, progress=False)  # fmt: skip
    assert res.metrics[-1]["loss"] < res.metrics[0]["loss"]


def test_a_finished_run_resumed_does_not_build_its_inputs(tmp_path):
    tc = training.TrainConfig(batch_size=8, epochs=1)
    opt = training.make_optimizer(tc, 2)
    params = {"w": jnp.zeros((3, 2))}
    state = training.TrainState(params, opt.init(params), jnp.int32(0))
    built = []

    def inputs():
        built.append(1)
        return {"scale": np.float32(1.0)}

    args = (state, _linear_loss, opt, _linear_batches(None), 2, tc)
    first = training.fit(*args, inputs=inputs, run_dir=tmp_path / "r", progress=False)
    again = training.fit(*args, inputs=inputs, run_dir=tmp_path / "r", resume=True, progress=False)
    assert built == [1]
    assert again.metrics == first.metrics and _equal(again.params, first.params)
    # Its training time is the first process's (the rows'), not the resume's few milliseconds.
    assert again.seconds == first.seconds == sum(m["wall_seconds"] for m in first.metrics) > 0


# --- the regret array -----------------------------------------------------------------------------


class _Built(Exception):
    pass


@pytest.mark.parametrize("weight", [None, 0, 0.0, 0.5])
def test_the_regret_array_is_built_only_for_a_positive_regret_weight(weight, monkeypatch):
    seen = []

    def record(maps, corner_cutting=True, chunk=256, regret=False):
        seen.append(regret)
        raise _Built  # stop at the first step: the call's arguments are what is tested

    monkeypatch.setattr(ht, "meta_cell_data", record)
    with pytest.raises(_Built):
        ht.train_metacontroller(META_CFG, TC, synthetic_meta_data(), states="cells",
                                regret_weight=weight, progress=False)  # fmt: skip
    assert seen == [bool(weight)]
