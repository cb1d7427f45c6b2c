"""Imitation training of the four-rooms hierarchy (paper section 2.8).

- :func:`train_subcontrollers`: the 9 sub-controllers at once, each on its own option's data and
  with its own optimiser state: one jitted step vmapped over the stacked parameter sets (one
  compile for all nine). Path mode: one forward pass per (map, option) window scores every state
  of a start's BFS path to the option's nearest target.
- :func:`train_metacontroller`: path mode over (map, goal) pairs: one forward pass scores every
  decision state of the SMDP expert's option path; unavailable options are masked out of the
  softmax (``mask_unavailable``), so the loss only asks for a choice among startable options.

Both reuse :mod:`vin_jax.training`'s optimiser, losses and ``TrainConfig`` (``epochs`` counts passes
over the largest option's pairs; ``curriculum`` and ``eval_pairs`` are not used), write
``metrics.jsonl`` and one orbax checkpoint per epoch under ``run_dir``, and resume from it.
(``training.train`` trains one parameter set on one-goal observations; these inputs are not.)
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from vin_jax import checkpoints, models, training, vin
from vin_jax import hierarchy as hier
from vin_jax import hierarchy_data as hd
from vin_jax.datasets import Dataset
from vin_jax.gridworld import observation
from vin_jax.training import TrainConfig, TrainResult, TrainState


def padded_paths(ds: Dataset, *extra: np.ndarray) -> tuple[dict, list[np.ndarray]]:
    """Per-pair padded samples: ``position`` [P, L, 2], ``label``, ``optimal``, ``mask`` [P, L]
    (L = the most samples of a pair; padding: label -1, mask False) and each ``extra`` [S, ...]
    padded the same way."""
    pair = np.asarray(ds.sample_pair)
    counts = np.bincount(pair, minlength=ds.num_pairs)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    max_len = max(int(counts.max()) if len(counts) else 0, 1)
    mask = np.arange(max_len)[None, :] < counts[:, None]
    idx = np.where(mask, first[:, None] + np.arange(max_len)[None, :], 0)
    out = {
        "map": np.asarray(ds.pair_map, np.int32),
        "goal": np.asarray(ds.goal, np.int32),
        "position": np.where(mask[..., None], np.asarray(ds.position)[idx], 0).astype(np.int32),
        "label": np.where(mask, np.asarray(ds.label)[idx], -1).astype(np.int32),
        "optimal": np.asarray(ds.optimal)[idx] & mask[..., None],
        "mask": mask,
    }
    return out, [np.asarray(e)[idx] & _expand(mask, e) for e in extra]


def _expand(mask: np.ndarray, e: np.ndarray) -> np.ndarray:
    return mask.reshape(mask.shape + (1,) * (np.ndim(e) - 1))


def _pad_len(arrays: dict, max_len: int) -> dict:
    """Pad the path axis (axis 1) of the per-pair arrays to ``max_len``."""
    out = {}
    for k, v in arrays.items():
        if v.ndim >= 2 and k not in ("goal",):
            pad = [(0, 0), (0, max_len - v.shape[1])] + [(0, 0)] * (v.ndim - 2)
            v = np.pad(v, pad, constant_values=-1 if k == "label" else 0)
        out[k] = v
    return out


def _masked_loss(logits, batch, kind: str):
    per = training.action_loss(logits, batch["label"], batch["optimal"], kind)
    mask = batch["mask"]
    n = jnp.maximum(mask.sum(), 1)
    a = jnp.argmax(logits, axis=-1)
    correct = jnp.take_along_axis(batch["optimal"], a[..., None], axis=-1)[..., 0]
    return jnp.sum(per * mask) / n, jnp.sum(correct * mask) / n


def sub_loss_fn(config: vin.VINConfig, kind: str = "label") -> Callable:
    """``loss(params, obstacles [N, w, w], targets [N, w, w], batch) -> (loss, accuracy)`` of
    one sub-controller (vmap over the option axis for all nine)."""

    def loss(params, obstacles, targets, batch):
        m = batch["map"]
        obs = hd.sub_observation(obstacles[m], targets[m])
        out = vin.apply(params, obs, jnp.zeros((obs.shape[0], 2), jnp.int32), config)
        b = jnp.arange(obs.shape[0])[:, None]
        pos = batch["position"]
        return _masked_loss(out.policy_logits[b, pos[..., 0], pos[..., 1]], batch, kind)

    return loss


def meta_loss_fn(config: vin.VINConfig, kind: str = "label", mask_unavailable: bool = True):
    """``loss(params, obstacles [N, H, W], batch) -> (loss, accuracy)`` of the metacontroller;
    ``batch["available"]`` bool[B, L, 9] masks options that cannot be started."""

    def loss(params, obstacles, batch):
        g = batch["goal"]
        obs = jax.vmap(lambda o, gg: observation(o, gg, gg, False))(obstacles[batch["map"]], g)
        out = hier.meta_apply(params, obs, config)
        b = jnp.arange(obs.shape[0])[:, None]
        pos = batch["position"]
        logits = out.policy_logits[b, pos[..., 0], pos[..., 1]]
        if mask_unavailable:
            logits = jnp.where(batch["available"], logits, hier.NEG)
        return _masked_loss(logits, batch, kind)

    return loss


def _update_fn(loss_fn: Callable, optimizer) -> Callable:
    def update(state: TrainState, *args):
        (loss, acc), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params, *args)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return TrainState(params, opt_state, state.step + 1), loss, acc

    return update


def _fit(
    state: TrainState,
    step_fn: Callable,
    batch_fn: Callable,
    steps_per_epoch: int,
    config: TrainConfig,
    run_dir: Path | None,
    run_config: dict,
    resume: bool,
    progress: bool,
    name: str,
) -> TrainResult:
    """The epoch loop: metrics.jsonl and a checkpoint per epoch; resume from the latest."""
    metrics, start_epoch, manager = [], 0, None
    if run_dir is not None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        manager = checkpoints.Manager(run_dir / "checkpoints", run_config)
        if manager.latest_epoch() is not None:
            if not resume:
                raise ValueError(
                    f"run_dir: {run_dir} already holds checkpoints; pass resume=True to continue"
                )
            state, start_epoch = manager.restore(state)
            lines = (run_dir / "metrics.jsonl").read_text().splitlines()
            metrics = [json.loads(x) for x in lines if x.strip()][:start_epoch]
        (run_dir / "config.json").write_text(json.dumps(run_config, indent=2))
    for epoch in range(start_epoch, config.epochs):
        t0 = time.perf_counter()
        losses, accs = [], []
        for i in range(steps_per_epoch):
            state, loss, acc = step_fn(state, batch_fn(epoch, i))
            losses.append(loss)
            accs.append(acc)
            if progress and (i % 20 == 0 or i == steps_per_epoch - 1):
                sys.stderr.write(
                    f"\r{name} epoch {epoch + 1}/{config.epochs} step {i + 1}/{steps_per_epoch} "
                    f"loss {float(np.mean(loss)):.4f}"
                )
        losses = np.asarray(jax.device_get(losses))
        if not np.all(np.isfinite(losses)):
            raise FloatingPointError(f"{name}: non-finite loss in epoch {epoch + 1}")
        elapsed = time.perf_counter() - t0
        row = {
            "epoch": epoch + 1,
            "step": (epoch + 1) * steps_per_epoch,
            "loss": float(losses.mean()),
            "train_accuracy": float(np.mean(jax.device_get(accs))),
            "epoch_seconds": elapsed,
        }
        if losses.ndim == 2:  # stacked models: one loss per model
            row["loss_per_model"] = losses.mean(0).tolist()
            row["train_accuracy_per_model"] = np.mean(jax.device_get(accs), 0).tolist()
        metrics.append(row)
        if manager is not None:
            (run_dir / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in metrics))
            manager.save(epoch + 1, state)
        if progress:
            sys.stderr.write(
                f"\r{name} epoch {epoch + 1}/{config.epochs} loss {row['loss']:.4f} "
                f"train acc {row['train_accuracy']:.4f} ({elapsed:.1f}s)\n"
            )
    if manager is not None:
        manager.close()
    return TrainResult(jax.device_get(state.params), metrics, run_dir)


def _run_config(model_config, train_config: TrainConfig, extra: dict | None) -> dict:
    return {
        "model": models.config_to_dict(model_config),
        "train": dataclasses.asdict(train_config),
        **(extra or {}),
    }


def train_subcontrollers(
    config: vin.VINConfig,
    train_config: TrainConfig,
    data: hd.SubData,
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict | None = None,
) -> TrainResult:
    """Train the 9 sub-controllers on ``data`` (stacked params in the result, leading axis 9)."""
    if not isinstance(data, hd.SubData):
        raise ValueError(f"data: expected a hierarchy_data.SubData, got {type(data).__name__}")
    if config.include_agent:
        raise ValueError("config: sub-controllers take no agent channel (include_agent=False)")
    bs = train_config.batch_size
    per_option = [padded_paths(ds)[0] for ds in data.datasets]
    if min(len(p["map"]) for p in per_option) == 0:
        raise ValueError("data: an option has no training pair")
    max_len = max(p["position"].shape[1] for p in per_option)
    per_option = [_pad_len(p, max_len) for p in per_option]
    steps_per_epoch = max(max(len(p["map"]) for p in per_option) // bs, 1)
    total = steps_per_epoch * train_config.epochs
    optimizer = training.make_optimizer(train_config, total)
    size = 2 * data.obstacles.shape[-1] - 5  # the window is size // 2 + 3 wide
    params = hier.init_subcontrollers(jax.random.key(train_config.seed), config, size)
    state = TrainState(
        params, jax.vmap(optimizer.init)(params), jnp.zeros(hier.NUM_OPTIONS, jnp.int32)
    )
    update = jax.jit(jax.vmap(_update_fn(sub_loss_fn(config, train_config.loss), optimizer)))
    obstacles, targets = jnp.asarray(data.obstacles), jnp.asarray(data.targets)

    def batch_fn(epoch, i):
        rows = []
        for o, p in enumerate(per_option):
            rng = np.random.default_rng([train_config.seed, o, epoch])
            perm = np.resize(rng.permutation(len(p["map"])), steps_per_epoch * bs)
            idx = perm[i * bs : (i + 1) * bs]
            rows.append({k: v[idx] for k, v in p.items()})
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}

    def step_fn(state, batch):
        return update(state, obstacles, targets, batch)

    cfg = _run_config(config, train_config, extra_config)
    return _fit(state, step_fn, batch_fn, steps_per_epoch, train_config, run_dir, cfg, resume,
                progress, "sub-controllers")  # fmt: skip


def train_metacontroller(
    config: vin.VINConfig,
    train_config: TrainConfig,
    data: hd.MetaData,
    mask_unavailable: bool = True,
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict | None = None,
) -> TrainResult:
    """Train the metacontroller on the SMDP expert's decision states."""
    if not isinstance(data, hd.MetaData):
        raise ValueError(f"data: expected a hierarchy_data.MetaData, got {type(data).__name__}")
    hier._check_meta(config)
    bs = train_config.batch_size
    arrays, (avail,) = padded_paths(data.dataset, data.available)
    arrays["available"] = avail
    n = len(arrays["map"])
    steps_per_epoch = max(n // bs, 1)
    optimizer = training.make_optimizer(train_config, steps_per_epoch * train_config.epochs)
    h, w = data.dataset.obstacles.shape[1:]
    params = vin.init(jax.random.key(train_config.seed), config, (h, w, 2))
    state = TrainState(params, optimizer.init(params), jnp.int32(0))
    loss = meta_loss_fn(config, train_config.loss, mask_unavailable)
    update = jax.jit(_update_fn(loss, optimizer))
    obstacles = jnp.asarray(data.dataset.obstacles)

    def batch_fn(epoch, i):
        perm = np.resize(np.random.default_rng([train_config.seed, epoch]).permutation(n), n + bs)
        idx = perm[i * bs : (i + 1) * bs]
        return {k: v[idx] for k, v in arrays.items()}

    def step_fn(state, batch):
        return update(state, obstacles, batch)

    cfg = _run_config(
        config, train_config, {"mask_unavailable": mask_unavailable, **(extra_config or {})}
    )
    return _fit(state, step_fn, batch_fn, steps_per_epoch, train_config, run_dir, cfg, resume,
                progress, "metacontroller")  # fmt: skip
