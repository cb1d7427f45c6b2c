"""Supervised imitation of the BFS expert (paper section 2.8): the config, the jitted train step,
the loop.

The losses (sample and path mode) are in :mod:`vin_jax.training.losses`, the batches and the curriculum in
:mod:`vin_jax.training.batching`, the per-epoch evaluation in :func:`vin_jax.evaluation.evaluate`.

The loop writes ``config.json``, ``metrics.jsonl`` (one line per epoch) and an orbax checkpoint per
epoch under the run folder; ``resume=True`` restarts from the latest checkpoint and ends exactly where
an uninterrupted run would (all randomness is derived from the seed, the epoch and the step).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from vin_jax import evaluation, models
from vin_jax.data.datasets import Dataset
from vin_jax.training import checkpoints
from vin_jax.training.batching import Batcher
from vin_jax.training.config import TrainConfig
from vin_jax.training.losses import make_loss_fn, uses_path_mode


class TrainState(NamedTuple):
    """What a checkpoint holds: parameters, optimiser state and the number of steps done."""

    params: Any
    opt_state: Any
    step: jax.Array


def make_optimizer(config: TrainConfig, total_steps: int) -> optax.GradientTransformation:
    """The optax optimiser with its learning-rate schedule (and clipping)."""
    if config.schedule == "cosine":
        lr = optax.cosine_decay_schedule(config.learning_rate, max(total_steps, 1))
    else:
        lr = config.learning_rate
    opt = optax.adam(lr) if config.optimizer == "adam" else optax.rmsprop(lr)
    if config.grad_clip is not None:
        opt = optax.chain(optax.clip_by_global_norm(config.grad_clip), opt)
    return opt


def make_train_step(model_config, train_config: TrainConfig, optimizer) -> Callable:
    """``train_step(state, obstacles, batch, max_distance) -> (state, loss, accuracy)``, jitted."""
    loss_fn = make_loss_fn(model_config, train_config)

    @jax.jit
    def train_step(state: TrainState, obstacles, batch, max_distance):
        (loss, acc), grads = jax.value_and_grad(loss_fn, has_aux=True)(
            state.params, obstacles, batch, max_distance
        )
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return TrainState(params, opt_state, state.step + 1), loss, acc

    return train_step


# ---------------------------------------------------------------------------------------------
# The loop.


@dataclasses.dataclass
class TrainResult:
    params: Any
    metrics: list[dict]
    run_dir: Path | None


def _put_batch(batch: dict, sharding) -> dict:
    """Place a host batch on the devices, split along the batch axis.

    Every process computes the same global batch (batching is deterministic), and contributes the
    block of rows that belongs to its own devices, so the code is the same on 1 device, on many,
    and on many hosts."""
    n_proc = jax.process_count()
    if n_proc == 1:
        return jax.device_put(batch, sharding)
    i = jax.process_index()

    def local(x):
        rows = x.shape[0] // n_proc
        return x[i * rows : (i + 1) * rows]

    return {
        k: jax.make_array_from_process_local_data(sharding, local(v), v.shape)
        for k, v in batch.items()
    }


def _data_sharding():
    """Batch-sharded and replicated shardings over all devices (a 1-D 'data' mesh)."""
    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("data",))
    P = jax.sharding.PartitionSpec
    return (
        jax.sharding.NamedSharding(mesh, P("data")),
        jax.sharding.NamedSharding(mesh, P()),
    )


def train(
    model_config,
    train_config: TrainConfig,
    train_ds: Dataset,
    test_ds: Dataset | None = None,
    run_dir: str | Path | None = None,
    resume: bool = False,
    corner_cutting: bool = True,
    progress: bool = True,
    extra_config: dict | None = None,
    evaluate_fn: Callable | None = None,
) -> TrainResult:
    """Train ``model_config``'s model on ``train_ds``; evaluate on ``test_ds`` after each epoch.

    ``evaluate_fn``: the per-epoch evaluation, with the signature of :func:`evaluate` (the
    default), e.g. ``vin_jax.options.rollout.evaluate`` for option-aware rollouts.
    Returns the final parameters and the per-epoch metrics (also written under ``run_dir``)."""
    n_dev = jax.device_count()
    if train_config.batch_size % n_dev:
        raise ValueError(
            f"batch_size: {train_config.batch_size} is not divisible by the {n_dev} devices"
        )
    path_mode = uses_path_mode(model_config)
    batcher = Batcher(train_ds, path_mode, train_config)
    steps_per_epoch = batcher.steps_per_epoch()
    total_steps = steps_per_epoch * train_config.epochs
    optimizer = make_optimizer(train_config, total_steps)
    train_step = make_train_step(model_config, train_config, optimizer)
    shard_batch, replicated = _data_sharding()

    h, w = train_ds.obstacles.shape[1:]
    params = models.init(jax.random.key(train_config.seed), model_config, (h, w))
    state = TrainState(params, optimizer.init(params), jnp.int32(0))
    metrics: list[dict] = []
    start_epoch = 0
    manager = None
    if run_dir is not None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        full_config = {
            "model": models.config_to_dict(model_config),
            "train": dataclasses.asdict(train_config),
            **(extra_config or {}),
        }
        manager = checkpoints.Manager(run_dir / "checkpoints", full_config)
        if resume and manager.latest_epoch() is not None:
            state, start_epoch = manager.restore(state)
            metrics = _read_metrics(run_dir / "metrics.jsonl", start_epoch)
            if progress:
                print(f"resumed from epoch {start_epoch} ({run_dir})", file=sys.stderr)
        elif manager.latest_epoch() is not None:
            raise ValueError(
                f"run_dir: {run_dir} already holds checkpoints; pass resume=True (--resume) to "
                f"continue it, or choose another folder"
            )
        (run_dir / "config.json").write_text(json.dumps(full_config, indent=2))
        _write_metrics(run_dir / "metrics.jsonl", metrics)

    obstacles = jax.device_put(jnp.asarray(train_ds.obstacles), replicated)
    state = jax.device_put(state, replicated)
    eval_idx = None
    if test_ds is not None and train_config.eval_pairs:
        rng = np.random.default_rng([train_config.seed, 2])
        eval_idx = np.sort(rng.permutation(test_ds.num_pairs)[: train_config.eval_pairs])

    for epoch in range(start_epoch, train_config.epochs):
        t0 = time.perf_counter()
        losses, accs = [], []
        for i in range(steps_per_epoch):
            step = epoch * steps_per_epoch + i
            batch, stage = batcher.batch(epoch, i, step, total_steps)
            batch = _put_batch(batch, shard_batch)
            state, loss, acc = train_step(state, obstacles, batch, jnp.int32(stage))
            losses.append(loss)
            accs.append(acc)
            if progress and (i % 20 == 0 or i == steps_per_epoch - 1):
                rate = (i + 1) * train_config.batch_size / (time.perf_counter() - t0)
                print(
                    f"\repoch {epoch + 1}/{train_config.epochs} step {i + 1}/{steps_per_epoch} "
                    f"loss {float(loss):.4f} stage {stage} {rate:,.0f} {'pairs' if path_mode else 'samples'}/s",
                    end="",
                    file=sys.stderr,
                )
        losses = np.asarray(jax.device_get(losses))
        if not np.all(np.isfinite(losses)):
            bad = int(np.argmax(~np.isfinite(losses)))
            last = manager.latest_epoch() if manager else None
            raise FloatingPointError(
                f"non-finite loss at step {epoch * steps_per_epoch + bad} (epoch {epoch + 1}); "
                f"last good checkpoint: epoch {last}"
            )
        elapsed = time.perf_counter() - t0
        row = {
            "epoch": epoch + 1,
            "step": (epoch + 1) * steps_per_epoch,
            "loss": float(losses.mean()),
            "train_accuracy": float(np.mean(jax.device_get(accs))),
            "curriculum_stage": stage,
            "epoch_seconds": elapsed,
            "samples_per_second": steps_per_epoch * train_config.batch_size / elapsed,
        }
        if eval_idx is not None:
            row.update(
                (evaluate_fn or evaluation.evaluate)(
                    state.params, model_config, test_ds, corner_cutting, eval_idx
                )
            )
        metrics.append(row)
        if manager is not None:
            # Metrics first: a kill between the two leaves a metrics row that resume drops.
            _write_metrics(run_dir / "metrics.jsonl", metrics)
            manager.save(epoch + 1, state)
        if progress:
            extra = f" test strict {row['strict_success']:.3f}" if "strict_success" in row else ""
            print(
                f"\repoch {epoch + 1}/{train_config.epochs} loss {row['loss']:.4f} "
                f"train acc {row['train_accuracy']:.3f}{extra} ({elapsed:.1f}s)",
                file=sys.stderr,
            )
    if manager is not None:
        manager.close()
    return TrainResult(jax.device_get(state.params), metrics, run_dir)


def _write_metrics(path: Path, metrics: list[dict]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(m) + "\n" for m in metrics))
    tmp.replace(path)


def _read_metrics(path: Path, upto_epoch: int) -> list[dict]:
    if not path.exists():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in rows if r["epoch"] <= upto_epoch]


__all__ = [
    "TrainConfig",
    "TrainResult",
    "TrainState",
    "make_optimizer",
    "make_train_step",
    "train",
]
