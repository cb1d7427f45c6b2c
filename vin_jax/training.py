"""Supervised imitation of the BFS expert (paper section 2.8): losses, the jitted train step, the loop.

Two ways to feed a model:
- ``sample`` mode (any model): a batch is B (state, expert action) samples; the observation is built
  inside the jitted step from the map, the agent's cell and the goal (nothing image-sized is stored).
- ``path`` mode (a VIN without the agent channel): a batch is B (start, goal) pairs; one forward pass
  gives the policy at every cell, and the loss scores every state of each pair's shortest path.

Curriculum (section 2.8): training starts on states at distance 1 from the goal; after each further
1/D of the training steps (D = the largest distance in the training set) the next distance is added.

The loop writes ``config.json``, ``metrics.jsonl`` (one line per epoch) and an orbax checkpoint per
epoch under the run folder; ``resume=True`` restarts from the latest checkpoint and ends exactly where
an uninterrupted run would (all randomness is derived from the seed, the epoch and the step).
"""

from __future__ import annotations

import dataclasses
import functools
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

from vin_jax import checkpoints, evaluation, fast_vi, models
from vin_jax.datasets import Dataset, pair_paths
from vin_jax.gridworld import observation

OPTIMIZERS = ("adam", "rmsprop")
SCHEDULES = ("constant", "cosine")
LOSSES = ("label", "optimal_set")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static training configuration.

    Attributes:
      optimizer: "adam" or "rmsprop".
      learning_rate: peak learning rate.
      schedule: "constant" or "cosine" (cosine decay to 0 over the run).
      batch_size: samples per step (pairs per step in path mode); divisible by the device count.
      epochs: passes over the training set.
      loss: "label" (cross-entropy to the expert's label) or "optimal_set" (minus the log of the
        probability mass on the whole optimal-action set).
      curriculum: grow the distance-to-goal of the training states over the run (section 2.8).
      seed: the only source of randomness (init, shuffling).
      eval_pairs: test pairs rolled out after each epoch for the learning curve (0: none).
      grad_clip: global-norm gradient clipping (None: off).
      epoch_samples: samples (pairs in path mode) per epoch; None: one pass over the training
        set. Epochs then walk through one stream of shuffled passes (consecutive epochs see
        different samples), so large sets get checkpoints and learning-curve points more often.
        Not used with the curriculum, which draws each batch from the allowed distances.
    """

    optimizer: str = "adam"
    learning_rate: float = 3e-3
    schedule: str = "cosine"
    batch_size: int = 128
    epochs: int = 10
    loss: str = "label"
    curriculum: bool = False
    seed: int = 0
    eval_pairs: int = 1000
    grad_clip: float | None = 1.0
    epoch_samples: int | None = None

    def __post_init__(self):
        for name, allowed in (
            ("optimizer", OPTIMIZERS),
            ("schedule", SCHEDULES),
            ("loss", LOSSES),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}: expected one of {allowed}, got {getattr(self, name)!r}")
        for name in ("batch_size", "epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate!r}")
        if self.eval_pairs < 0:
            raise ValueError(f"eval_pairs: expected >= 0, got {self.eval_pairs!r}")
        e = self.epoch_samples
        if e is not None and (isinstance(e, bool) or not isinstance(e, int) or e < 1):
            raise ValueError(f"epoch_samples: expected an int >= 1 or None, got {e!r}")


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


def action_loss(logits: jax.Array, label: jax.Array, optimal: jax.Array, kind: str) -> jax.Array:
    """Per-sample loss: float32[...] from logits [..., A], label int32[...], optimal bool[..., A]."""
    logp = jax.nn.log_softmax(logits, axis=-1)
    if kind == "label":
        return -jnp.take_along_axis(logp, jnp.maximum(label, 0)[..., None], axis=-1)[..., 0]
    return -jax.nn.logsumexp(jnp.where(optimal, logp, -jnp.inf), axis=-1)


def uses_path_mode(model_config) -> bool:
    """Path mode: a VIN without the agent channel scores whole paths with one forward pass."""
    return models.is_vin(model_config) and not model_config.include_agent


def make_loss_fn(model_config, train_config: TrainConfig) -> Callable:
    """``loss_fn(params, obstacles, batch, max_distance) -> (loss, accuracy)``, pure.

    ``batch`` is a dict of arrays (see :func:`sample_batch` / :func:`path_batch`); states farther than
    ``max_distance`` from the goal are masked out (the curriculum)."""
    apply_fn = models.apply_fn(model_config)
    include_agent = model_config.include_agent

    if uses_path_mode(model_config):

        def loss_fn(params, obstacles, batch, max_distance):
            maps = obstacles[batch["map"]]
            obs = jax.vmap(lambda o, g: observation(o, g, g, False))(maps, batch["goal"])
            out = apply_fn(params, obs, batch["goal"])
            b = jnp.arange(obs.shape[0])[:, None]
            pos = batch["position"]
            logits = out.policy_logits[b, pos[..., 0], pos[..., 1]]  # [B, L, A]
            mask = batch["mask"] & (batch["distance"] <= max_distance)
            per = action_loss(logits, batch["label"], batch["optimal"], train_config.loss)
            n = jnp.maximum(mask.sum(), 1)
            correct = _correct(logits, batch["optimal"])
            return jnp.sum(per * mask) / n, jnp.sum(correct * mask) / n

        return loss_fn

    def loss_fn(params, obstacles, batch, max_distance):
        maps = obstacles[batch["map"]]
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, include_agent))(
            maps, batch["position"], batch["goal"]
        )
        out = apply_fn(params, obs, batch["position"])
        mask = batch["distance"] <= max_distance
        per = action_loss(out.logits, batch["label"], batch["optimal"], train_config.loss)
        n = jnp.maximum(mask.sum(), 1)
        correct = _correct(out.logits, batch["optimal"])
        return jnp.sum(per * mask) / n, jnp.sum(correct * mask) / n

    return loss_fn


def _correct(logits: jax.Array, optimal: jax.Array) -> jax.Array:
    """Whether the greedy action is one of the optimal ones (ties in the set all count)."""
    a = jnp.argmax(logits[..., : optimal.shape[-1]], axis=-1)
    return jnp.take_along_axis(optimal, a[..., None], axis=-1)[..., 0].astype(jnp.float32)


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
# Batching (host side, NumPy; deterministic in (seed, epoch, step)).


class Batcher:
    """Yields the batches of one epoch for sample or path mode, with the curriculum's max distance."""

    def __init__(self, ds: Dataset, path_mode: bool, config: TrainConfig):
        self.path_mode = path_mode
        self.config = config
        if path_mode:
            # A pair's sample count, not its length: option data has one sample per decision.
            counts = np.bincount(np.asarray(ds.sample_pair), minlength=ds.num_pairs)
            pos, lab, opt, mask = pair_paths(ds.replace(length=counts.astype(np.int32)))
            dist = np.where(mask, _path_distances(ds, mask.shape[1]), np.iinfo(np.int32).max)
            self.arrays = {
                "map": np.asarray(ds.pair_map),
                "goal": np.asarray(ds.goal),
                "position": pos,
                "label": lab,
                "optimal": opt,
                "mask": mask,
                "distance": dist.astype(np.int32),
            }
        else:
            pair = np.asarray(ds.sample_pair)
            self.arrays = {
                "map": np.asarray(ds.pair_map)[pair],
                "goal": np.asarray(ds.goal)[pair],
                "position": np.asarray(ds.position),
                "label": np.asarray(ds.label),
                "optimal": np.asarray(ds.optimal),
                "distance": np.asarray(ds.distance),
            }
        self.n = len(self.arrays["map"])
        self._orders: dict[int, np.ndarray] = {}
        self.max_distance = int(np.asarray(ds.distance).max())
        min_dist = self.arrays["distance"]
        if path_mode:
            min_dist = np.where(self.arrays["mask"], min_dist, np.iinfo(np.int32).max).min(1)
        self.by_distance = np.argsort(min_dist, kind="stable")
        self.count_upto = np.searchsorted(
            min_dist[self.by_distance], np.arange(1, self.max_distance + 2), "right"
        )

    def steps_per_epoch(self) -> int:
        per_epoch = self.config.epoch_samples or self.n
        return max(per_epoch // self.config.batch_size, 1)

    def _pass_order(self, p: int) -> np.ndarray:
        """The shuffled order of pass ``p`` over the training set (cached: one per pass)."""
        if p not in self._orders:
            if len(self._orders) >= 2:
                self._orders.pop(min(self._orders))
            self._orders[p] = np.random.default_rng([self.config.seed, 0, p]).permutation(self.n)
        return self._orders[p]

    def stage(self, step: int, total_steps: int) -> int:
        """The curriculum's largest allowed distance at ``step``."""
        if not self.config.curriculum:
            return self.max_distance
        per_stage = total_steps / self.max_distance
        return min(self.max_distance, 1 + int(step // per_stage))

    def batch(self, epoch: int, i: int, step: int, total_steps: int) -> tuple[dict, int]:
        bs = self.config.batch_size
        stage = self.stage(step, total_steps)
        if self.config.curriculum:
            rng = np.random.default_rng([self.config.seed, 1, step])
            allowed = max(int(self.count_upto[stage - 1]), 1)
            idx = self.by_distance[rng.integers(0, allowed, bs)]
        elif self.config.epoch_samples is None:
            perm = self._pass_order(epoch)
            if self.n < bs:
                perm = np.resize(perm, bs)
            idx = perm[i * bs : (i + 1) * bs]
        else:
            # Position in the stream of passes: pass g // n, entry g % n of its order.
            g = epoch * self.steps_per_epoch() * bs + i * bs + np.arange(bs)
            idx = np.empty(bs, np.int64)
            for p in np.unique(g // self.n):
                sel = g // self.n == p
                idx[sel] = self._pass_order(int(p))[g[sel] % self.n]
        return {k: v[idx] for k, v in self.arrays.items()}, stage


def _path_distances(ds: Dataset, max_len: int) -> np.ndarray:
    """int32[P, L]: the BFS distance of each state on each pair's path (padded with 0)."""
    pair = np.asarray(ds.sample_pair)
    first = np.searchsorted(pair, np.arange(ds.num_pairs))
    offset = np.arange(len(pair)) - first[pair]
    out = np.zeros((ds.num_pairs, max_len), np.int32)
    out[pair, offset] = np.asarray(ds.distance)
    return out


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
    default), e.g. ``vin_jax.option_rollout.evaluate`` for option-aware rollouts.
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
                (evaluate_fn or evaluate)(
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


def evaluate(params, model_config, ds: Dataset, corner_cutting: bool = True, pairs=None) -> dict:
    """Rollout success (strict, loose, by length) and per-state accuracy on ``ds`` (or a subset)."""
    apply = models.apply_fn(model_config)
    pairs = np.arange(ds.num_pairs) if pairs is None else np.asarray(pairs)
    obstacles = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)[pairs]]
    m = evaluation.evaluate_rollouts(
        apply,
        params,
        model_config.include_agent,
        obstacles,
        np.asarray(ds.start)[pairs],
        np.asarray(ds.goal)[pairs],
        np.asarray(ds.length)[pairs],
        corner_cutting,
    )
    out = evaluation.summarize(m)
    out.update(state_accuracy(params, model_config, ds, pairs))
    return out


def state_accuracy(params, model_config, ds: Dataset, pairs=None, chunk: int = 4096) -> dict:
    """Per-state accuracy on the samples of ``pairs`` (greedy action == label; greedy action in the
    optimal set) and the mean cross-entropy to the label (``test_loss``), over all the model's actions."""
    apply = models.apply_fn(model_config)
    include_agent = model_config.include_agent
    sel = np.arange(ds.num_samples)
    if pairs is not None:
        sel = np.flatnonzero(np.isin(np.asarray(ds.sample_pair), pairs))
    pair = np.asarray(ds.sample_pair)[sel]
    maps = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)[pair]]
    goal = np.asarray(ds.goal)[pair]
    pos = np.asarray(ds.position)[sel]

    greedy = _greedy_fn(apply, include_agent)
    label = np.asarray(ds.label)[sel].astype(np.int32)
    acts, nll = [], []
    for i in range(0, len(sel), chunk):
        idx = np.minimum(np.arange(i, i + chunk), len(sel) - 1)  # pad the last chunk
        n = min(chunk, len(sel) - i)
        a, lp = greedy(
            params, maps[idx], pos[idx].astype(np.int32), goal[idx].astype(np.int32), label[idx]
        )
        acts.append(np.asarray(a)[:n])
        nll.append(-np.asarray(lp)[:n])
    a = np.concatenate(acts) if acts else np.zeros(0, int)
    optimal = np.asarray(ds.optimal)[sel]
    return {
        "label_accuracy": float((a == label).mean()),
        "optimal_accuracy": float(optimal[np.arange(len(a)), a].mean()),
        "test_loss": float(np.concatenate(nll).mean()) if nll else float("nan"),
    }


@functools.lru_cache(maxsize=32)
def _greedy_fn(apply: Callable, include_agent: bool) -> Callable:
    """Greedy action over all of the model's actions, and the log-probability of the label."""

    @fast_vi.plan_jit
    def greedy(params, o, p, g, label):
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, include_agent))(o, p, g)
        logits = apply(params, obs, p).logits
        logp = jax.nn.log_softmax(logits, axis=-1)
        return jnp.argmax(logits, axis=-1), jnp.take_along_axis(logp, label[:, None], 1)[:, 0]

    return greedy


def _write_metrics(path: Path, metrics: list[dict]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(m) + "\n" for m in metrics))
    tmp.replace(path)


def _read_metrics(path: Path, upto_epoch: int) -> list[dict]:
    if not path.exists():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in rows if r["epoch"] <= upto_epoch]


def expanding_mean(values) -> np.ndarray:
    """The paper's 'expanding mean' curve: mean of the first i values, for each i."""
    v = np.asarray(values, float)
    return np.cumsum(v) / np.arange(1, len(v) + 1) if len(v) else v


__all__ = [
    "TrainConfig",
    "TrainResult",
    "TrainState",
    "action_loss",
    "evaluate",
    "expanding_mean",
    "make_loss_fn",
    "make_optimizer",
    "make_train_step",
    "state_accuracy",
    "train",
]
