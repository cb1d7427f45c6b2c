"""The one training loop every planner trains through, and the flat planners' trainer on top of it.

:func:`fit` runs epochs of optimiser steps on a pluggable loss and batch source: it shards each
batch over all devices, writes ``config.json``, ``metrics.jsonl`` (one row per epoch, replaced
atomically) and an orbax checkpoint per epoch under the run folder, resumes from the latest
checkpoint (ending bit-exactly where an uninterrupted run would: all randomness comes from the
seed, the epoch and the step), calls an evaluation closure after each epoch, and stops at a
non-finite loss with an error that names the step, the epoch and the newest good checkpoint.

:func:`train` fits the flat planners (the VINs and the CNNs of :mod:`vin_jax.models`) on an
imitation dataset through it; :mod:`vin_jax.hierarchy.train` fits the four-rooms sub-controllers
and metacontroller through it. The losses are in :mod:`vin_jax.training.losses`, the batches and
the curriculum in :mod:`vin_jax.training.batching`, the per-epoch evaluation of the flat planners
in :func:`vin_jax.evaluation.evaluate`. Progress goes to the ``logging`` logger of this module.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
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
from vin_jax.integrity import dumps, write_atomic
from vin_jax.progress import status as progress_status
from vin_jax.training import checkpoints, metrics_files, sharding
from vin_jax.training import guard as guard_lib
from vin_jax.training import lock as run_lock
from vin_jax.training.batching import Batcher
from vin_jax.training.config import TrainConfig
from vin_jax.training.losses import make_loss_fn, uses_path_mode

log = logging.getLogger(__name__)

PROGRESS_SECONDS = 30.0  # the least time between two in-epoch progress messages


class TrainState(NamedTuple):
    """What a checkpoint holds: parameters, optimiser state and the number of steps done."""

    params: Any
    opt_state: Any
    step: jax.Array


@dataclasses.dataclass
class TrainResult:
    """The final parameters (on the host), the per-epoch metrics rows and the run folder."""

    params: Any
    metrics: list[dict]
    run_dir: Path | None

    @property
    def seconds(self) -> float:
        """Wall-clock seconds of training (the per-epoch evaluations included), summed over the
        metrics rows: a resumed run counts the epochs its earlier processes ran, so a finished
        run resumed reports its training time, not the seconds of the resume (rows of runs from
        before ``wall_seconds`` count their ``epoch_seconds``)."""
        return float(sum(m.get("wall_seconds", m.get("epoch_seconds", 0.0)) for m in self.metrics))


def make_optimizer(config: TrainConfig, total_steps: int) -> optax.GradientTransformation:
    """The optax optimiser with its learning-rate schedule (and clipping).

    Args:
      config: the run's :class:`TrainConfig` (``optimizer``, ``learning_rate``, ``schedule``,
        ``grad_clip``).
      total_steps: the run's optimiser steps (the cosine schedule's decay length).

    Returns:
      ``optax.GradientTransformation``: Adam or RMSProp, after global-norm clipping if
      ``config.grad_clip`` is set.
    """
    if config.schedule == "cosine":
        lr = optax.cosine_decay_schedule(config.learning_rate, max(total_steps, 1))
    else:
        lr = config.learning_rate
    opt = optax.adam(lr) if config.optimizer == "adam" else optax.rmsprop(lr)
    if config.grad_clip is not None:
        opt = optax.chain(optax.clip_by_global_norm(config.grad_clip), opt)
    return opt


def make_update(loss_fn: Callable, optimizer: optax.GradientTransformation) -> Callable:
    """One optimiser step on a loss, pure and not jitted (jit or vmap it).

    Args:
      loss_fn: ``loss_fn(params, *args) -> (loss, accuracy)``, pure, scalar loss.
      optimizer: the optax optimiser ``state.opt_state`` belongs to.

    Returns:
      ``update(state, *args) -> (state, loss, accuracy)``, ``state`` a :class:`TrainState` with
      ``step`` advanced by one.
    """

    def update(state: TrainState, *args):
        (loss, acc), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params, *args)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return TrainState(params, opt_state, state.step + 1), loss, acc

    return update


def make_train_step(
    model_config, train_config: TrainConfig, optimizer: optax.GradientTransformation
) -> Callable:
    """A jitted step: :func:`make_update` on :func:`vin_jax.training.losses.make_loss_fn`.

    Args:
      model_config: the model's config.
      train_config: the run's :class:`TrainConfig` (its ``loss``).
      optimizer: the optax optimiser of the state.

    Returns:
      ``train_step(state, obstacles, batch, max_distance) -> (state, loss, accuracy)``, jitted.
    """
    return jax.jit(make_update(make_loss_fn(model_config, train_config), optimizer))


def make_run_config(model_config, train_config: TrainConfig, extra: dict | None = None) -> dict:
    """The run's full config as JSON-able dicts: ``model``, ``train`` and the ``extra`` keys.

    Args:
      model_config: the model's config (:func:`vin_jax.models.config_to_dict`).
      train_config: the run's :class:`TrainConfig`.
      extra: further top-level keys; None: none.

    Returns:
      dict with ``model``, ``train`` and ``extra``'s keys.
    """
    return {
        "model": models.config_to_dict(model_config),
        "train": dataclasses.asdict(train_config),
        **(extra or {}),
    }


# ---------------------------------------------------------------------------------------------
# The loop.


def fit(
    state: TrainState,
    loss_fn: Callable,
    optimizer: optax.GradientTransformation,
    batches: Callable[[int, int], Any],
    steps_per_epoch: int,
    config: TrainConfig,
    *,
    inputs: Callable[[], Any] | None = None,
    stacked: bool = False,
    evaluate: Callable[[Any, int], dict] | None = None,
    run_dir: str | Path | None = None,
    run_config: dict | None = None,
    resume: bool = False,
    progress: bool = True,
    name: str = "train",
) -> TrainResult:
    """Train ``state`` for ``config.epochs`` epochs of ``steps_per_epoch`` optimiser steps.

    Args:
      state: the initial :class:`TrainState` (also the template a checkpoint is restored into).
      loss_fn: ``loss_fn(params, inputs, batch) -> (loss, accuracy)``, pure, scalars.
      optimizer: the optax optimiser ``state.opt_state`` belongs to.
      batches: ``batches(epoch, i) -> batch``, the host batch (a pytree of NumPy arrays) of step
        ``i`` of ``epoch`` (both 0-based), deterministic in its arguments (resume relies on it).
        Leaves with a batch axis are split over the devices (``config.batch_size`` rows must
        divide by the device count); 0-d leaves are replicated.
      steps_per_epoch: int >= 1, optimiser steps per epoch.
      config: the run's TrainConfig (``epochs``, ``batch_size``).
      inputs: ``inputs() -> pytree``, arrays every step reads (e.g. the training maps), called
        once at the first step of the run (a finished run resumed never builds them) and
        replicated on the devices; None: the loss gets None.
      stacked: ``state`` holds M models stacked on a leading axis, trained at once with one
        vmapped step: ``inputs`` and ``batch`` leaves also have the leading axis M, and the batch
        axis, split over the devices, is axis 1. Rows then also hold ``loss_per_model`` and
        ``train_accuracy_per_model``.
      evaluate: ``evaluate(params, epoch) -> dict``, a closure called after each epoch (``epoch``
        1-based) whose keys are added to that epoch's metrics row; None: no evaluation.
      run_dir: the run folder (None: nothing written, no resume).
      run_config: the run's full config, written as ``config.json`` and checked against a
        checkpoint's before resuming it (None: ``{"train": config}``).
      resume: continue from the latest checkpoint in ``run_dir``; without it a run folder that
        holds checkpoints is refused. Either way the run folder's lock
        (:mod:`vin_jax.training.lock`) is held while training: a second writer of the same folder
        is refused with :class:`~vin_jax.training.lock.RunLocked` naming the holder's process id,
        and the temporary folders of an interrupted orbax save are removed.
      progress: log progress at INFO level.
      name: the prefix of the progress messages and errors (and the lock's purpose).

    Returns:
      :class:`TrainResult`: ``params`` (the final parameters, on the host), ``metrics`` (one row
      per epoch: ``epoch``, ``step``, ``loss``, ``train_accuracy`` (the epoch's means),
      ``epoch_seconds`` (training only), ``wall_seconds`` (training and ``evaluate``),
      ``samples_per_second`` (batch rows), plus ``evaluate``'s keys) and ``run_dir``.

    Raises:
      FloatingPointError: a non-finite or diverged loss (:mod:`vin_jax.training.guard`).
    """
    n_dev = jax.device_count()
    if config.batch_size % n_dev:
        raise ValueError(f"batch_size: {config.batch_size} is not divisible by the {n_dev} devices")
    if not isinstance(steps_per_epoch, int) or steps_per_epoch < 1:
        raise ValueError(f"steps_per_epoch: expected an int >= 1, got {steps_per_epoch!r}")
    mesh = sharding.data_mesh()
    replicated = sharding.replicated(mesh)
    update = make_update(loss_fn, optimizer)
    step_fn = jax.jit(jax.vmap(update) if stacked else update)
    run_config = {"train": dataclasses.asdict(config)} if run_config is None else run_config
    writer = jax.process_index() == 0  # the process that writes config.json and metrics.jsonl
    metrics: list[dict] = []
    start_epoch = 0
    manager = None
    lock = contextlib.ExitStack()
    if run_dir is not None:
        run_dir = Path(run_dir)
        # One writer per run folder (released when this process ends, however it ends).
        lock.enter_context(run_lock.hold(run_dir, name, jax.process_index()))
        try:
            if writer:
                run_lock.clean_stale_tmp(run_dir / "checkpoints")
            manager = checkpoints.Manager(run_dir / "checkpoints", run_config)
        except BaseException:
            lock.close()
            raise

    try:
        if manager is not None:
            if manager.latest_epoch() is not None:
                if not resume:
                    raise ValueError(
                        f"run_dir: {run_dir} already holds checkpoints; pass resume=True "
                        f"(--resume) to continue it, or choose another folder"
                    )
                state, start_epoch = manager.restore(state)
                metrics = metrics_files.read_metrics(run_dir / "metrics.jsonl", start_epoch)
                if progress:
                    log.info("%s: resumed from epoch %d (%s)", name, start_epoch, run_dir)
            if writer:
                write_atomic(run_dir / "config.json", dumps(run_config, indent=2))
                metrics_files.write_metrics(run_dir / "metrics.jsonl", metrics)
        state = jax.device_put(state, replicated)
        consts = None
        guard = guard_lib.DivergenceGuard(metrics[-1]["loss"] if metrics else None)
        run_t0 = time.perf_counter()
        for epoch in range(start_epoch, config.epochs):
            if consts is None and inputs is not None:
                consts = jax.device_put(inputs(), replicated)
            t0 = last_log = time.perf_counter()
            losses, accs = [], []
            guard.checked = 0
            for i in range(steps_per_epoch):
                batch = sharding.shard_batch(batches(epoch, i), mesh, 1 if stacked else 0)
                state, loss, acc = step_fn(state, consts, batch)
                losses.append(loss)
                accs.append(acc)
                if (i + 1) % guard_lib.CHECK_EVERY == 0 or i + 1 == steps_per_epoch:
                    guard.check(losses, epoch, steps_per_epoch, manager, name)
                now = time.perf_counter()
                if progress and now - last_log >= PROGRESS_SECONDS:
                    last_log = now
                    log.info(
                        "%s epoch %d/%d: step %s, loss %.4f", name, epoch + 1, config.epochs,
                        progress_status(i + 1, steps_per_epoch, now - t0, "steps"),
                        float(np.mean(loss)),
                    )  # fmt: skip
            losses = np.asarray(jax.device_get(losses))
            elapsed = time.perf_counter() - t0
            accs = np.asarray(jax.device_get(accs))
            row = {
                "epoch": epoch + 1,
                "step": (epoch + 1) * steps_per_epoch,
                "loss": float(losses.mean()),
                "train_accuracy": float(accs.mean()),
                "epoch_seconds": elapsed,
                "samples_per_second": steps_per_epoch * config.batch_size / elapsed,
            }
            if stacked:
                row["loss_per_model"] = losses.mean(0).tolist()
                row["train_accuracy_per_model"] = accs.mean(0).tolist()
            if evaluate is not None:
                row.update(evaluate(state.params, epoch + 1))
            row["wall_seconds"] = time.perf_counter() - t0
            metrics.append(row)
            if manager is not None:
                # Metrics first: a kill between the two leaves a metrics row that resume drops.
                if writer:
                    metrics_files.write_metrics(run_dir / "metrics.jsonl", metrics)
                manager.save(epoch + 1, state)
            if progress:
                extra = ""
                if "strict_success" in row:
                    extra = f" held-out strict {row['strict_success']:.3f}"
                log.info(
                    "%s epoch %s: loss %.4f train acc %.4f%s (%.1fs)", name,
                    progress_status(epoch + 1 - start_epoch, config.epochs - start_epoch,
                                    time.perf_counter() - run_t0, "epochs"),
                    row["loss"], row["train_accuracy"], extra, elapsed,
                )  # fmt: skip
    finally:
        try:
            if manager is not None:
                manager.close()
        finally:
            lock.close()
    return TrainResult(jax.device_get(state.params), metrics, run_dir)


# ---------------------------------------------------------------------------------------------
# The flat planners.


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
    init_params: Any = None,
    frozen: tuple[str, ...] = (),
) -> TrainResult:
    """Train ``model_config``'s model on ``train_ds`` through :func:`fit`, evaluating each epoch.

    Path mode (a VIN without the agent channel) or sample mode, with the curriculum
    (``train_config.curriculum``; the row's ``curriculum_stage`` is the largest distance allowed
    at the epoch's last step).

    Args:
      model_config: the model's config (any of :mod:`vin_jax.models`).
      train_config: the run's :class:`TrainConfig`.
      train_ds: the training :class:`~vin_jax.data.datasets.Dataset` (obstacles bool[M, H, W]).
      test_ds: the dataset evaluated on ``train_config.eval_pairs`` of its pairs after each
        epoch; None: no evaluation.
      run_dir: the run folder (None: nothing written, no resume); see :func:`fit`.
      resume: continue from the latest checkpoint in ``run_dir`` (see :func:`fit`).
      corner_cutting: the moves' corner rule of the evaluation's rollouts.
      progress: log progress at INFO level.
      extra_config: further top-level keys of the run's ``config.json``; None: none.
      evaluate_fn: the per-epoch evaluation, with the signature of
        :func:`vin_jax.evaluation.evaluate` (None: that function), e.g.
        ``vin_jax.options.rollout.evaluate`` for option-aware rollouts.
      init_params: the parameters to start from (fine-tuning, e.g. a shipped planner's; the same
        tree as the model's init); None: a fresh init from ``train_config.seed``.
      frozen: top-level parameter groups the optimiser leaves as they start (e.g. a gate
        certified on every wall pattern, kept while the costs are fine-tuned).

    Returns:
      :class:`TrainResult`: the final parameters and the per-epoch metrics (also written under
      ``run_dir``), as :func:`fit`.
    """
    batcher = Batcher(train_ds, uses_path_mode(model_config), train_config)
    steps_per_epoch = batcher.steps_per_epoch()
    total_steps = steps_per_epoch * train_config.epochs
    optimizer = make_optimizer(train_config, total_steps)
    loss_fn = make_loss_fn(model_config, train_config)

    h, w = train_ds.obstacles.shape[1:]
    params = models.make(model_config).init(jax.random.key(train_config.seed), (h, w))
    if init_params is not None:
        want, got = jax.tree.structure(params), jax.tree.structure(init_params)
        if want != got or any(
            np.shape(a) != np.shape(b)
            for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(init_params), strict=True)
        ):
            raise ValueError(
                f"init_params: expected the parameters of {type(model_config).__name__} "
                f"(tree {want}), got {got}"
            )
        params = jax.tree.map(lambda a, b: jnp.asarray(b, a.dtype), params, init_params)
    if frozen:
        unknown = sorted(set(frozen) - set(params))
        if not isinstance(params, dict) or unknown:
            raise ValueError(
                f"frozen: expected top-level parameter groups of {sorted(params)}, got {unknown}"
            )
        labels = {k: "frozen" if k in frozen else "train" for k in params}
        optimizer = optax.multi_transform(
            {"train": optimizer, "frozen": optax.set_to_zero()},
            {k: jax.tree.map(lambda _, v=v: v, params[k]) for k, v in labels.items()},
        )
    state = TrainState(params, optimizer.init(params), jnp.int32(0))

    def loss(params, obstacles, batch):
        return loss_fn(params, obstacles, batch, batch["max_distance"])

    def batches(epoch: int, i: int) -> dict:
        batch, stage = batcher.batch(epoch, i, epoch * steps_per_epoch + i, total_steps)
        return {**batch, "max_distance": np.int32(stage)}

    eval_idx = None
    if test_ds is not None and train_config.eval_pairs:
        rng = np.random.default_rng([train_config.seed, 2])
        eval_idx = np.sort(rng.permutation(test_ds.num_pairs)[: train_config.eval_pairs])
    evaluate_fn = evaluate_fn or evaluation.evaluate

    def on_epoch(params, epoch: int) -> dict:
        row = {"curriculum_stage": batcher.stage(epoch * steps_per_epoch - 1, total_steps)}
        if eval_idx is not None:
            row.update(evaluate_fn(params, model_config, test_ds, corner_cutting, eval_idx))
        return row

    return fit(
        state,
        loss,
        optimizer,
        batches,
        steps_per_epoch,
        train_config,
        inputs=lambda: np.asarray(train_ds.obstacles),
        evaluate=on_epoch,
        run_dir=run_dir,
        run_config=make_run_config(model_config, train_config, extra_config),
        resume=resume,
        progress=progress,
        name=Path(run_dir).name if run_dir is not None else "train",
    )


__all__ = [
    "TrainConfig",
    "TrainResult",
    "TrainState",
    "fit",
    "make_optimizer",
    "make_run_config",
    "make_train_step",
    "make_update",
    "train",
]
