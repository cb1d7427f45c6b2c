"""One training run, end to end: train a planner, score it, and read a finished run folder back.

:func:`train_and_evaluate` trains a model with :func:`vin_jax.training.train` (per-epoch evaluation
on a test subset), then scores the final parameters on the test set; every experiment's "train one
variant and score it" is this call. :func:`restore_run` reads a run folder that the training loop
wrote (``config.json`` and the orbax checkpoints) back into parameters and configs, without building
an optimizer.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from vin_jax import evaluation, models, training
from vin_jax.data.datasets import Dataset
from vin_jax.integrity import read_json
from vin_jax.training import checkpoints

log = logging.getLogger(__name__)

# evaluate_fn(params, model_config, ds, corner_cutting, pairs) -> flat dict of metrics
EvaluateFn = Callable[[Any, Any, Dataset, bool, Any], dict]


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What :func:`train_and_evaluate` returns.

    Attributes:
      params: the final parameters (host arrays).
      metrics: one dict per epoch (loss, accuracy, the per-epoch evaluation), as in ``metrics.jsonl``.
      final: the final evaluation's metrics on the test set (or its ``final_pairs`` subset).
      train_seconds: wall-clock seconds of training (the per-epoch evaluations included), summed
        over the epochs' metrics rows: a resumed run counts the epochs its earlier processes ran.
      eval_seconds: wall-clock seconds of the final evaluation.
      run_dir: the run folder, or None.
    """

    params: Any
    metrics: list[dict]
    final: dict
    train_seconds: float
    eval_seconds: float
    run_dir: Path | None


def pair_subset(num_pairs: int, n: int | None, seed: int) -> np.ndarray | None:
    """A fixed random subset of ``n`` of ``num_pairs`` pair indices, sorted.

    The same for the same ``(num_pairs, n, seed)``.

    Args:
      num_pairs: int, the pairs to draw from.
      n: int >= 1, the subset's size; None: all.
      seed: int, the subset's seed.

    Returns:
      int64[n] (NumPy), sorted pair indices; None (all) when ``n`` is None or covers every pair.
    """
    if n is None or n >= num_pairs:
        return None
    if n < 1:
        raise ValueError(f"n: expected >= 1 or None, got {n}")
    return np.sort(np.random.default_rng([seed, 4]).permutation(num_pairs)[:n])


def train_and_evaluate(
    model_config: Any,
    train_config: training.TrainConfig,
    train_ds: Dataset,
    test_ds: Dataset,
    *,
    run_dir: str | Path | None = None,
    resume: bool = False,
    corner_cutting: bool = True,
    evaluate_fn: EvaluateFn | None = None,
    final_evaluate_fn: EvaluateFn | None = None,
    final_pairs: np.ndarray | None = None,
    extra_config: dict | None = None,
    progress: bool = True,
    validation_ds: Dataset | None = None,
) -> RunResult:
    """Train ``model_config``'s planner on ``train_ds``, then score it on ``test_ds``.

    Args:
      model_config: any registered model config (:data:`vin_jax.models.MODELS`).
      train_config: the optimiser, epochs, batch size, curriculum and seed.
      train_ds, test_ds: :class:`vin_jax.data.datasets.Dataset` of maps bool[N, H, W], pairs
        int32[P, 2] and path samples; ``test_ds`` is read once, by the final evaluation, when
        ``validation_ds`` is given.
      run_dir: where the loop writes config.json, metrics.jsonl and checkpoints (None: nowhere);
        one writer at a time (a second is refused, naming the holder's process id).
      resume: continue from the newest good checkpoint of ``run_dir``.
      corner_cutting: the moves' corner rule of the rollouts.
      evaluate_fn: ``(params, model_config, ds, corner_cutting, pairs) -> dict``, after each epoch
        on ``train_config.eval_pairs`` pairs (default :func:`vin_jax.evaluation.evaluate`; e.g.
        :func:`vin_jax.options.rollout.evaluate` for option-aware rollouts).
      final_evaluate_fn: the same for the final parameters (default: ``evaluate_fn``).
      final_pairs: int[F] test pairs of the final evaluation (default: every one).
      extra_config: more keys for config.json.
      progress: log progress lines with an ETA.
      validation_ds: measure the per-epoch curves on it instead (config.json records
        ``"curves_split"``).

    Returns:
      A :class:`RunResult`: the trained parameters, the metrics rows and the final scores.
    """
    evaluate_fn = evaluate_fn or evaluation.evaluate
    final_evaluate_fn = final_evaluate_fn or evaluate_fn
    curves_split = "test" if validation_ds is None else "validation"
    res = training.train(
        model_config,
        train_config,
        train_ds,
        test_ds if validation_ds is None else validation_ds,
        run_dir=run_dir,
        resume=resume,
        corner_cutting=corner_cutting,
        progress=progress,
        extra_config={**(extra_config or {}), "curves_split": curves_split},
        evaluate_fn=evaluate_fn,
    )
    train_s = res.seconds
    t1 = time.perf_counter()
    final = final_evaluate_fn(res.params, model_config, test_ds, corner_cutting, final_pairs)
    eval_s = time.perf_counter() - t1
    scores = ", ".join(
        f"{key} {final[key]:.4f}"
        for key in ("success", "strict_success", "loose_success")
        if isinstance(final.get(key), float)
    )
    log.info(
        "%s: %s (train %.0fs, final evaluation %.0fs)",
        run_dir or type(model_config).__name__,
        scores,
        train_s,
        eval_s,
    )
    return RunResult(res.params, res.metrics, final, train_s, eval_s, res.run_dir)


@dataclasses.dataclass(frozen=True)
class RestoredRun:
    """What :func:`restore_run` returns.

    Attributes:
      params: the model parameters of the checkpoint (host arrays).
      model_config: the model's config (a VIN, CNN or reactive CNN config).
      train_config: the run's :class:`~vin_jax.training.TrainConfig`.
      config: the whole ``config.json`` (model, train and the run's extra entries, e.g. ``data``).
      epoch: the epoch of the checkpoint.
    """

    params: Any
    model_config: Any
    train_config: training.TrainConfig
    config: dict
    epoch: int


def trained_shape(config: dict) -> tuple[int, int] | None:
    """The map size a run trained on (a grid world's grid, the four-rooms size or ``train_size``).

    Args:
      config: a run's ``config.json`` dict.

    Returns:
      ``(height, width)`` ints, or None when the config does not say.
    """
    data = config.get("data") if isinstance(config.get("data"), dict) else {}
    grid, rooms = data.get("grid"), data.get("rooms")
    if isinstance(grid, dict) and "height" in grid and "width" in grid:
        return int(grid["height"]), int(grid["width"])
    if isinstance(rooms, dict) and "size" in rooms:
        return int(rooms["size"]), int(rooms["size"])
    if isinstance(config.get("train_size"), int):
        return config["train_size"], config["train_size"]
    return None


def _grid_shape(config: dict) -> tuple[int, int]:
    """The run's map size (:func:`trained_shape`): the parameters' tree structure is taken from
    it, and a kernel may not exceed it."""
    return trained_shape(config) or (16, 16)  # any size that fits the model's kernels


def _check_config_unchanged(cfg_path: Path, ckpt_dir: Path) -> None:
    """ValueError when ``config.json`` differs from the config its checkpoints were written with
    (``checkpoints/run_config.json``): an edited config.json would read the parameters into
    another model."""
    saved_path = ckpt_dir / checkpoints.RUN_CONFIG
    if not saved_path.is_file():
        return  # a run folder written before run_config.json existed
    saved = read_json(saved_path, "checkpoint config")
    diff = checkpoints.config_difference(saved, read_json(cfg_path, "run config"))
    if diff is not None:
        raise ValueError(
            f"run_dir: {cfg_path} differs from the config its checkpoints were written with "
            f"({diff}, {saved_path} first); was config.json edited? Copy {saved_path} over it "
            f"to read the run as it was trained"
        )


def restore_run(run_dir: str | Path, epoch: int | None = None) -> RestoredRun:
    """The parameters and configs of a run folder written by :func:`vin_jax.training.train`.

    Reads only (nothing under ``run_dir`` is written or changed); the checkpoint is verified by
    its checksum, a corrupt latest one falling back to the newest good one. Whatever number of
    processes saved it, it is read on this process's first device, by array name, in the tree
    structure of the model config's parameters (no optimizer is built); a checkpoint of an older
    vin_jax (positional keys) is read by the order of its arrays, with a warning.

    Args:
      run_dir: the run folder (``config.json`` and ``checkpoints/``).
      epoch: an int, one of the saved epochs; None: the newest that verifies.

    Returns:
      A :class:`RestoredRun` (``params``, ``model_config``, ``train_config``, ``config``,
      ``epoch``).

    Raises:
      FileNotFoundError: ``run_dir`` is not a run folder.
      ValueError: ``epoch`` is not an int or not saved (the saved epochs named); no usable
        checkpoint; parameters that are not the model config's.
    """
    run_dir = Path(run_dir)
    cfg_path, ckpt_dir = run_dir / "config.json", run_dir / "checkpoints"
    if not cfg_path.is_file():
        raise FileNotFoundError(f"run_dir: {run_dir} has no config.json; expected a training run")
    config = read_json(cfg_path, "run config")
    _check_config_unchanged(cfg_path, ckpt_dir)
    model_config = models.config_from_dict(config["model"])
    train_config = training.TrainConfig(**config["train"])
    abstract = jax.eval_shape(
        lambda: models.make(model_config).init(jax.random.key(0), _grid_shape(config))
    )  # only the tree structure is used: the shapes come from the checkpoint
    if not ckpt_dir.is_dir():
        raise ValueError(f"run_dir: {run_dir} has no checkpoints folder")
    saved = checkpoints.restore_verified(ckpt_dir, epoch=epoch)
    where = ckpt_dir.absolute() / str(saved.epoch)
    if saved.format == checkpoints.LEGACY:
        log.warning(
            "checkpoint %s: written by an older vin_jax with positional keys; its parameters "
            "are read by the order of its arrays",
            where,
        )
        structure = jax.tree.structure(abstract)
        leaves = [np.asarray(saved.tree[k]) for k in sorted(saved.tree)]
        if len(leaves) < structure.num_leaves:
            raise checkpoints.CheckpointError(
                f"checkpoint: {where} was written by an older vin_jax with positional keys and "
                f"holds {len(leaves)} arrays, fewer than the model's {structure.num_leaves} "
                f"parameters; read it with the vin_jax version that wrote it, or train again"
            )
        params = jax.tree.unflatten(structure, leaves[: structure.num_leaves])
    else:
        try:
            params = checkpoints.from_named_tree(abstract, saved.tree.get("params", {}))
        except checkpoints.CheckpointError as e:
            raise checkpoints.CheckpointError(
                f"checkpoint: {where}: its parameters do not fit the run's model config "
                f"({str(e).removeprefix('checkpoint: ')})"
            ) from None
        params = jax.tree.map(np.asarray, params)
    return RestoredRun(params, model_config, train_config, config, int(saved.epoch))


__all__ = [
    "RestoredRun",
    "RunResult",
    "pair_subset",
    "restore_run",
    "train_and_evaluate",
    "trained_shape",
]
