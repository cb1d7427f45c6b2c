"""Robust runs: checkpoints verified by a content checksum that fall back to the newest good step,
a divergence guard that stops within a few steps, run files whose damage is named, atomic writes.

Each corruption below is applied to the latest checkpoint of a finished 3-epoch run; resuming it
must skip that step (saying so), restart from the previous one, and end bit-exactly where the
uninterrupted run ended."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import integrity, training
from vin_jax.training import checkpoints
from vin_jax.training import guard as training_guard

TC = training.TrainConfig(batch_size=8, epochs=3, learning_rate=1e-1, schedule="constant")
STEPS = 5


def _loss(params, inputs, batch):
    logits = batch["x"] @ params["w"] * batch["scale"]
    loss = -jnp.take_along_axis(jax.nn.log_softmax(logits), batch["y"][:, None], 1).mean()
    return loss, (jnp.argmax(logits, -1) == batch["y"]).mean()


def _batches(scale_at: dict | None = None, calls: list | None = None):
    def batches(epoch, i):
        if calls is not None:
            calls.append((epoch, i))
        rng = np.random.default_rng([epoch, i])
        return {
            "x": rng.normal(size=(8, 16)).astype(np.float32),
            "y": rng.integers(0, 4, 8),
            "scale": np.float32((scale_at or {}).get((epoch, i), 1.0)),
        }

    return batches


def _state(tc=TC):
    opt = training.make_optimizer(tc, STEPS * tc.epochs)
    params = {"w": jnp.asarray(np.random.default_rng(0).normal(size=(16, 4)), jnp.float32)}
    return training.TrainState(params, opt.init(params), jnp.int32(0)), opt


def _fit(run_dir, resume=False, tc=TC, **kw):
    state, opt = _state(tc)
    return training.fit(
        state, _loss, opt, kw.pop("batches", _batches()), STEPS, tc, run_dir=run_dir,
        resume=resume, progress=False, name="lin", **kw,
    )  # fmt: skip


def _same(a, b) -> bool:
    return all(
        np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def _data_files(step_dir: Path) -> list[Path]:
    """The array data files of a step (orbax's OCDBT ``d/`` folders)."""
    files = [p for p in (step_dir / "default").rglob("*") if p.is_file() and p.parent.name == "d"]
    assert files, f"no data files under {step_dir}"
    return files


def _flip_bytes(step: Path):
    for f in _data_files(step):
        data = bytearray(f.read_bytes())
        mid = len(data) // 2
        data[mid : mid + 64] = np.random.default_rng(1).integers(0, 256, 64, np.uint8).tobytes()
        f.write_bytes(bytes(data[: len(data)]))


def _truncate(step: Path):
    for f in _data_files(step):
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


def _bad_metadata(step: Path):
    (step / "default" / "_METADATA").write_text("{not json")


def _empty(step: Path):
    for p in step.iterdir():
        shutil.rmtree(p) if p.is_dir() else p.unlink()


def _no_digest(step: Path):
    (step / checkpoints.DIGEST_FILE).unlink()


def _changed_digest(step: Path):
    (step / checkpoints.DIGEST_FILE).write_text(json.dumps({"sha256": "0" * 64}))


CORRUPTIONS = [_flip_bytes, _truncate, _bad_metadata, _empty, _no_digest, _changed_digest]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    return _fit(tmp_path_factory.mktemp("ref") / "run")


@pytest.mark.parametrize("corrupt", CORRUPTIONS, ids=lambda f: f.__name__)
def test_a_corrupt_latest_checkpoint_falls_back_to_the_previous_good_one(
    corrupt, uninterrupted, tmp_path, caplog
):
    run = tmp_path / "run"
    _fit(run)
    corrupt(run / "checkpoints" / "3")
    with caplog.at_level(logging.WARNING, logger="vin_jax.training.checkpoints"):
        resumed = _fit(run, resume=True)
    assert f"{run / 'checkpoints' / '3'}" in caplog.text
    assert "using epoch 2" in caplog.text
    assert _same(resumed.params, uninterrupted.params)
    assert [r["loss"] for r in resumed.metrics] == [r["loss"] for r in uninterrupted.metrics]
    # The retrained epoch 3 replaced the corrupt one: a further resume verifies it.
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="vin_jax.training.checkpoints"):
        again = _fit(run, resume=True)
    assert "skipped" not in caplog.text
    assert _same(again.params, uninterrupted.params)


def test_no_good_checkpoint_is_a_clear_error_naming_every_step(tmp_path):
    run = tmp_path / "run"
    _fit(run)
    for s in ("2", "3"):
        _flip_bytes(run / "checkpoints" / s) if s == "2" else _no_digest(run / "checkpoints" / s)
    with pytest.raises(checkpoints.CheckpointError) as e:
        _fit(run, resume=True)
    msg = str(e.value)
    assert str(run / "checkpoints" / "2") in msg and str(run / "checkpoints" / "3") in msg
    assert "no usable checkpoint" in msg


def test_a_damaged_run_config_names_the_file(tmp_path):
    run = tmp_path / "run"
    _fit(run)
    (run / "checkpoints" / "run_config.json").write_text('{"train": ')
    with pytest.raises(ValueError, match=r"run_config\.json is not valid JSON"):
        _fit(run, resume=True)


def test_a_truncated_metrics_file_names_the_file_and_the_line(tmp_path):
    run = tmp_path / "run"
    _fit(run)
    text = (run / "metrics.jsonl").read_text()
    (run / "metrics.jsonl").write_text(text[: len(text) - 20])
    with pytest.raises(ValueError, match=r"metrics\.jsonl line 3 is damaged"):
        _fit(run, resume=True)


def test_tree_digest_sees_every_change():
    tree = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "b": np.int32(3)}
    d = integrity.tree_digest(tree)
    assert d == integrity.tree_digest({k: v.copy() for k, v in tree.items()})
    one_byte = tree["a"].copy()
    one_byte[0, 0] = 1.0
    changed = [
        {**tree, "a": one_byte},
        {**tree, "a": tree["a"].reshape(3, 2)},
        {**tree, "a": tree["a"].astype(np.float64)},
        {"a2": tree["a"], "b": tree["b"]},
    ]
    assert all(integrity.tree_digest(t) != d for t in changed)


def test_an_atomic_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    f = tmp_path / "x.json"
    integrity.write_json_atomic(f, {"v": 1})

    def boom(*a):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        integrity.write_json_atomic(f, {"v": 2})
    assert json.loads(f.read_text()) == {"v": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_divergence_stops_within_a_few_steps_and_keeps_the_good_checkpoint(tmp_path):
    calls: list = []
    run = tmp_path / "run"
    tc = training.TrainConfig(batch_size=8, epochs=2, learning_rate=1e-1, schedule="constant")
    steps = 40
    state, opt = _state(tc)
    batches = _batches({(1, 3): 1e6}, calls)  # a finite but huge loss at step 44
    with pytest.raises(FloatingPointError, match=r"^lin: diverged at step 44: loss .* running "
                       r"level .*\(epoch 2\); last good checkpoint: epoch 1 \("):  # fmt: skip
        training.fit(state, _loss, opt, batches, steps, tc, run_dir=run, progress=False, name="lin")
    assert len(calls) <= steps + 4 + training_guard.CHECK_EVERY  # stopped within a check interval
    rows = (run / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(r)["epoch"] for r in rows] == [1]


def test_a_non_finite_loss_mid_epoch_stops_before_the_epoch_ends(tmp_path):
    calls: list = []
    tc = training.TrainConfig(batch_size=8, epochs=1, learning_rate=1e-1)
    state, opt = _state(tc)
    with pytest.raises(FloatingPointError, match=r"non-finite loss at step 3 \(epoch 1\)"):
        training.fit(state, _loss, opt, _batches({(0, 2): np.nan}, calls), 100, tc, progress=False)
    assert len(calls) <= training_guard.CHECK_EVERY


def test_an_ordinary_run_is_not_stopped_by_the_guard(uninterrupted):
    assert len(uninterrupted.metrics) == 3
    assert uninterrupted.metrics[-1]["loss"] < uninterrupted.metrics[0]["loss"]


def _scramble_data_files(step: Path):
    """Random bytes over every array data file: tensorstore's reads fail while others are in
    flight (the case that printed 17 "Event loop is closed" tracebacks)."""
    rng = np.random.default_rng(2)
    for f in _data_files(step):
        f.write_bytes(rng.integers(0, 256, 300, np.uint8).tobytes())


def _scramble_everything(step: Path):
    rng = np.random.default_rng(3)
    for f in [p for p in step.rglob("*") if p.is_file()]:
        f.write_bytes(rng.integers(0, 256, 300, np.uint8).tobytes())


@pytest.mark.parametrize("corrupt", [_scramble_data_files, _scramble_everything])
def test_a_skipped_step_is_one_warning_line_without_traceback_noise(
    corrupt, uninterrupted, tmp_path, caplog, capfd
):
    run = tmp_path / "run"
    _fit(run)
    corrupt(run / "checkpoints" / "3")
    capfd.readouterr()
    with caplog.at_level(logging.WARNING):
        resumed = _fit(run, resume=True)
    import gc

    gc.collect()  # any late callback into orbax's closed event loop lands before the check
    err = capfd.readouterr().err
    assert "Event loop is closed" not in err and "Traceback" not in err, err[-2000:]
    warnings = [r for r in caplog.records if r.levelno >= logging.WARNING]
    skipped = [r for r in warnings if "checkpoint skipped" in r.getMessage()]
    assert len(skipped) == 1 and str(run / "checkpoints" / "3") in skipped[0].getMessage()
    assert all(r.name.startswith("vin_jax") for r in warnings), [r.name for r in warnings]
    assert _same(resumed.params, uninterrupted.params)


def test_other_unraisable_exceptions_still_reach_the_previous_hook(monkeypatch):
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)
    checkpoints._quiet_dead_loop_callbacks()

    class Boom:
        def __del__(self):
            raise KeyError("mine")

    Boom()
    import gc

    gc.collect()
    assert len(seen) == 1 and seen[0].exc_type is KeyError


def test_when_no_step_is_usable_the_advice_leads_to_a_working_command(tmp_path):
    run = tmp_path / "run"
    _fit(run)
    for s in ("2", "3"):
        _scramble_data_files(run / "checkpoints" / s)
    with pytest.raises(checkpoints.CheckpointError) as e:
        _fit(run, resume=True)
    msg = str(e.value)
    assert f"delete {run / 'checkpoints'} (rm -r {run / 'checkpoints'})" in msg
    shutil.rmtree(run / "checkpoints")  # what it says
    assert len(_fit(run).metrics) == 3  # and the run trains again, without --resume


def test_a_diverged_run_reruns_in_its_folder_with_a_lower_learning_rate(tmp_path, caplog):
    run = tmp_path / "run"
    high = training.TrainConfig(batch_size=8, epochs=2, learning_rate=1e-1, schedule="constant")
    batches = _batches({(1, 3): 1e6})  # a huge loss at epoch 2 at this learning rate
    with pytest.raises(FloatingPointError) as e:
        _fit(run, tc=high, batches=batches)
    record = run / "checkpoints" / checkpoints.DIVERGED_FILE
    assert "lower the learning rate and run again in the same folder" in str(e.value)
    assert str(record) in str(e.value)
    events = json.loads(record.read_text())
    assert events[0]["learning_rate"] == 0.1 and "diverged at step" in events[0]["what"]
    # The same learning rate again (or a higher one) is refused, saying what to do.
    same = dataclasses.replace(high, learning_rate=0.2)
    with pytest.raises(ValueError, match=r"diverged with learning_rate 0.1 .*below 0.1, not 0.2"):
        _fit(run, tc=same)
    # Another change than the learning rate is still another run.
    other = dataclasses.replace(high, learning_rate=1e-2, batch_size=4)
    with pytest.raises(ValueError, match=r"written by another config \(train.batch_size"):
        _fit(run, tc=other)
    # A lower one starts the run again from scratch in the same folder.
    low = dataclasses.replace(high, learning_rate=1e-2)
    with caplog.at_level(logging.WARNING, logger="vin_jax.training.checkpoints"):
        res = _fit(run, tc=low, batches=_batches())
    assert "starting it again from scratch with learning_rate 0.01" in caplog.text
    assert len(res.metrics) == 2
    fresh = _fit(tmp_path / "fresh", tc=low, batches=_batches())
    assert _same(res.params, fresh.params)  # nothing of the diverged attempt was reused
    saved = json.loads((run / "checkpoints" / "run_config.json").read_text())
    assert saved["train"]["learning_rate"] == 1e-2
    assert json.loads(record.read_text()) == events  # the divergence stays recorded
