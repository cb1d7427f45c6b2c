"""Imitation training of the four-rooms hierarchy (paper section 2.8).

- :func:`train_subcontrollers`: the 9 sub-controllers at once, each on its own option's data and
  with its own optimiser state: one jitted step vmapped over the stacked parameter sets (one
  compile for all nine). A batch is a set of windows per option; one forward pass per window
  scores every state of the BFS paths of all its starts (or every cell of the room).
- :func:`train_metacontroller`: path mode over (map, goal) pairs: one forward pass scores every
  decision state of the SMDP expert's option path (or every decision state of the pair, or every
  cell); unavailable options are masked out of the softmax (``mask_unavailable``), so the loss
  asks for a choice among the options that can be started.

Both train through :func:`vin_jax.training.fit`, the loop of the flat planners, with their own
loss and batch source: the same optimiser, ``TrainConfig`` and ``TrainResult``, the same
``metrics.jsonl``, orbax checkpoints, resume, NaN stop and batch sharding (``epochs`` counts
passes over the largest option's windows, or over the pairs, or ``epoch_samples`` of them); the
batches are :class:`vin_jax.training.batching.IndexSampler`'s, as the flat planners'; a
``curriculum`` is refused, ``eval_pairs`` not used; ``evaluate`` is a per-epoch closure as in ``fit``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.data.datasets import Dataset
from vin_jax.domains.gridworld import observation
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.hierarchy.cells import meta_cell_data, unpack_options
from vin_jax.models import vin
from vin_jax.training import losses
from vin_jax.training.batching import IndexSampler
from vin_jax.training.config import TrainConfig
from vin_jax.training.loop import TrainResult, TrainState, fit, make_optimizer, make_run_config


def padded_paths(ds: Dataset, *extra: np.ndarray) -> tuple[dict, list[np.ndarray]]:
    """Per-pair padded samples of ``ds`` (L = the most samples of a pair; padding: label -1, mask
    False).

    Args:
      ds: a :class:`~vin_jax.data.datasets.Dataset` of P pairs and S samples.
      *extra: bool[S, ...] per-sample arrays, padded the same way (False on the padding).

    Returns:
      ``(arrays, extras)``: a dict of NumPy arrays, ``map`` int32[P], ``goal`` int32[P, 2],
      ``position`` int32[P, L, 2], ``label`` int32[P, L], ``optimal`` bool[P, L, A] and ``mask``
      bool[P, L]; and a list of each ``extra`` padded to [P, L, ...].
    """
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


def _masked_loss(logits, batch, kind: str):
    return losses.masked_loss(logits, batch["label"], batch["optimal"], batch["mask"], kind)


def sub_loss_fn(config: vin.VINConfig, kind: str = "label") -> Callable:
    """The loss of one sub-controller on a batch of its windows; every masked cell of a window is
    scored (vmap it over the options).

    Args:
      config: the sub-controllers' VIN config.
      kind: the imitation loss, as :func:`vin_jax.training.losses.action_loss` (``"label"``,
        ``"optimal_set"`` or ``"prefer_options"``).

    Returns:
      ``loss(params, cells, maps) -> (loss, accuracy)`` (float32[] each), with ``cells`` a dict of
      per-window arrays (``obstacles``, ``targets`` and ``mask`` bool[N, w, w], ``label``
      int32[N, w, w], ``optimal`` bool[N, w, w, 8]) and ``maps`` int32[B] the batch's windows.
    """

    def loss(params, cells, maps):
        obs = hw.sub_observation(cells["obstacles"][maps], cells["targets"][maps])
        out = vin.apply(params, obs, jnp.zeros((obs.shape[0], 2), jnp.int32), config)
        batch = {k: cells[k][maps] for k in ("label", "optimal", "mask")}
        return _masked_loss(out.policy_logits, batch, kind)

    return loss


def path_cells(data: hd.SubData) -> np.ndarray:
    """The cells on the BFS paths of each (option, map)'s starts.

    Args:
      data: the sub-controllers' :class:`~vin_jax.hierarchy.data.SubData`.

    Returns:
      bool[9, N, w, w] (NumPy), True on every sample's cell.
    """
    mask = np.zeros(data.obstacles.shape, bool)
    for o, ds in enumerate(data.datasets):
        pos = np.asarray(ds.position)
        m = np.asarray(ds.pair_map)[np.asarray(ds.sample_pair)]
        mask[o, m, pos[:, 0], pos[:, 1]] = True
    return mask


def meta_loss_fn(config: vin.VINConfig, kind: str = "label", mask_unavailable: bool = True):
    """The metacontroller's loss at the decision states of a batch of pairs (one forward pass per
    pair).

    Args:
      config: the metacontroller's VIN config.
      kind: the imitation loss, as :func:`vin_jax.training.losses.action_loss`.
      mask_unavailable: mask the options that cannot be started out of the softmax.

    Returns:
      ``loss(params, obstacles, batch) -> (loss, accuracy)`` (float32[] each), with ``obstacles``
      bool[N, H, W] the maps and ``batch`` :func:`padded_paths`' rows of B pairs (``map``
      int32[B], ``goal`` int32[B, 2], ``position`` int32[B, L, 2], ``label``, ``optimal``,
      ``mask``) plus ``available`` bool[B, L, 9].
    """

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


def meta_cells_loss_fn(
    config: vin.VINConfig,
    kind: str = "label",
    mask_unavailable: bool = True,
    regret_weight: float = 0.0,
):
    """The metacontroller's loss scored at every cell of each pair's map that has an option path
    to the goal.

    Args:
      config: the metacontroller's VIN config.
      kind: the imitation loss, as :func:`vin_jax.training.losses.action_loss`.
      mask_unavailable: mask the options that cannot be started out of the softmax.
      regret_weight: float >= 0; > 0 adds that times the policy's expected relative regret (the
        softmax over the options weighting :func:`vin_jax.hierarchy.cells.meta_cell_regret`;
        ``cells`` must hold ``regret``), a cost-sensitive term: choosing an option that makes the
        path 20% longer costs more than one that adds a move to a long path, as in the length
        ratio. The imitation loss treats them alike. 0: imitation only.

    Returns:
      ``loss(params, cells, batch) -> (loss, accuracy)`` (float32[] each), with ``cells``
      :func:`vin_jax.hierarchy.cells.meta_cell_data`'s dict (on the device) and ``batch["pair"]``
      int32[B] the step's pairs.
    """

    def loss(params, cells, batch):
        p = batch["pair"]
        obs = jax.vmap(lambda o, g: observation(o, g, g, False))(cells["obstacles"][p],
                                                                 cells["goal"][p])  # fmt: skip
        logits = hier.meta_apply(params, obs, config).policy_logits  # [B, H, W, 9]
        if mask_unavailable:
            logits = jnp.where(unpack_options(cells["available"][p]), logits, hier.NEG)
        label = cells["label"][p].astype(jnp.int32)
        b = logits.shape[0]
        flat = {
            "label": label.reshape(b, -1),
            "optimal": unpack_options(cells["optimal"][p]).reshape(
                b, -1, fo.NUM_FOUR_ROOMS_OPTIONS
            ),
            "mask": (label >= 0).reshape(b, -1),
        }
        logits = logits.reshape(b, -1, fo.NUM_FOUR_ROOMS_OPTIONS)
        value, acc = _masked_loss(logits, flat, kind)
        if regret_weight:
            rel = cells["regret"][p].reshape(logits.shape).astype(jnp.float32) / 255
            expected = jnp.sum(jax.nn.softmax(logits, axis=-1) * rel, axis=-1)
            value = value + regret_weight * losses.masked_mean(expected, flat["mask"])
        return value, acc

    return loss


SUPERVISION = ("paths", "cells")


# The samplers' streams (vin_jax.training.batching.IndexSampler): one per level.
SUB_STREAM, META_STREAM = 1, 2


def _check_train_config(train_config: TrainConfig) -> None:
    """Refuse what the hierarchy's trainings cannot honour: a curriculum (their samples have no
    one distance to the goal). ``eval_pairs`` is not theirs: the ``evaluate`` closure is."""
    if not isinstance(train_config, TrainConfig):
        raise ValueError(f"train_config: expected a TrainConfig, got {type(train_config).__name__}")
    if train_config.curriculum:
        raise ValueError(
            "train_config.curriculum: the hierarchy's trainings have no curriculum; "
            "expected curriculum=False"
        )


def train_subcontrollers(
    config: vin.VINConfig,
    train_config: TrainConfig,
    data: hd.SubData,
    supervision: str = "paths",
    init: str = "moves",
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict | None = None,
    evaluate: Callable[[dict, int], dict] | None = None,
) -> TrainResult:
    """Train the 9 sub-controllers on ``data`` (stacked params in the result, leading axis 9).

    A batch is ``batch_size`` windows per option, one forward pass each, through
    :func:`vin_jax.training.fit` with ``stacked=True``.

    Args:
      config: the sub-controllers' VIN config (no agent channel).
      train_config: the :class:`~vin_jax.training.config.TrainConfig` (no curriculum).
      data: the :class:`~vin_jax.hierarchy.data.SubData` to train on.
      supervision: "paths" scores the states of the window's BFS paths (the paper's samples),
        "cells" every cell where the option can start.
      init: the value kernels' start, "moves" or "random"
        (:func:`vin_jax.hierarchy.controllers.init_subcontrollers`).
      run_dir: the run folder (None: nothing written, no resume).
      resume: continue from the latest checkpoint in ``run_dir``.
      progress: log progress at INFO level.
      extra_config: further keys of the run's ``config.json``; None: none.
      evaluate: ``evaluate(params, epoch) -> dict``, a per-epoch closure (stacked params), as in
        :func:`vin_jax.training.fit`; None: no evaluation.

    Returns:
      The :class:`~vin_jax.training.loop.TrainResult`: ``params`` stacked over the 9 options,
      ``metrics`` rows that also hold ``loss_per_model`` and ``train_accuracy_per_model`` (9
      each), and ``run_dir``.
    """
    _check_train_config(train_config)
    if not isinstance(data, hd.SubData):
        raise ValueError(f"data: expected a hierarchy_data.SubData, got {type(data).__name__}")
    if supervision not in SUPERVISION:
        raise ValueError(f"supervision: expected one of {SUPERVISION}, got {supervision!r}")
    if config.include_agent:
        raise ValueError("config: sub-controllers take no agent channel (include_agent=False)")
    mask = path_cells(data) if supervision == "paths" else data.initiation
    eligible = [np.flatnonzero(mask[o].any((1, 2))) for o in range(fo.NUM_FOUR_ROOMS_OPTIONS)]
    if min(len(e) for e in eligible) == 0:
        raise ValueError("data: an option has no training window")
    samplers = [
        IndexSampler(
            len(e), train_config, stream=(SUB_STREAM, o), epoch_rows=max(map(len, eligible))
        )
        for o, e in enumerate(eligible)
    ]
    steps_per_epoch = samplers[0].steps_per_epoch()
    optimizer = make_optimizer(train_config, steps_per_epoch * train_config.epochs)
    size = 2 * data.obstacles.shape[-1] - 5  # the window is size // 2 + 3 wide
    params = hier.init_subcontrollers(jax.random.key(train_config.seed), config, size, init)
    steps0 = jnp.zeros(fo.NUM_FOUR_ROOMS_OPTIONS, jnp.int32)
    state = TrainState(params, jax.vmap(optimizer.init)(params), steps0)

    def inputs() -> dict:
        return {
            "obstacles": data.obstacles,
            "targets": data.targets,
            "label": data.labels,
            "optimal": data.optimal,
            "mask": mask,
        }

    def batches(epoch: int, i: int) -> np.ndarray:
        """int32[9, B]: the windows of each option at step ``i`` of ``epoch``."""
        rows = [e[s.indices(epoch, i)] for e, s in zip(eligible, samplers, strict=True)]
        return np.stack(rows).astype(np.int32)

    extra = {"supervision": supervision, "init": init, **(extra_config or {})}
    return fit(
        state,
        sub_loss_fn(config, train_config.loss),
        optimizer,
        batches,
        steps_per_epoch,
        train_config,
        inputs=inputs,
        stacked=True,
        evaluate=evaluate,
        run_dir=run_dir,
        run_config=make_run_config(config, train_config, extra),
        resume=resume,
        progress=progress,
        name="sub-controllers",
    )


META_STATES = ("path", "all", "cells")


def train_metacontroller(
    config: vin.VINConfig,
    train_config: TrainConfig,
    data: hd.MetaData,
    mask_unavailable: bool = True,
    states: str = "path",
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict | None = None,
    corner_cutting: bool = True,
    regret_weight: float | None = None,
    evaluate: Callable[[dict, int], dict] | None = None,
) -> TrainResult:
    """Train the metacontroller on the SMDP expert's choices (one forward pass per pair), through
    :func:`vin_jax.training.fit`.

    Args:
      config: the metacontroller's VIN config (:func:`~vin_jax.hierarchy.controllers.meta_config`).
      train_config: the :class:`~vin_jax.training.config.TrainConfig` (no curriculum).
      data: the :class:`~vin_jax.hierarchy.data.MetaData` to train on.
      mask_unavailable: mask the options that cannot be started out of the softmax.
      states: "path" (the decision states on the expert's option path, the paper's samples),
        "all" (every decision state of each pair: its start and every open gap) or "cells" (every
        cell with an option path to the goal, as if each were a start; the SMDP expert's labels
        computed once, at the first step, by :func:`vin_jax.hierarchy.cells.meta_cell_data`).
      run_dir: the run folder (None: nothing written, no resume).
      resume: continue from the latest checkpoint in ``run_dir``.
      progress: log progress at INFO level.
      extra_config: further keys of the run's ``config.json``; None: none.
      corner_cutting: bool, must match the maps' generator (used by "cells").
      regret_weight: float >= 0 (with "cells" only), the weight of the cost-sensitive term of
        :func:`meta_cells_loss_fn`; None or 0: imitation only (and the every-cell regret array is
        not built).
      evaluate: ``evaluate(params, epoch) -> dict``, a per-epoch closure, as in
        :func:`vin_jax.training.fit`; None: no evaluation.

    Returns:
      The :class:`~vin_jax.training.loop.TrainResult` (``params``, ``metrics``, ``run_dir``).
    """
    _check_train_config(train_config)
    if not isinstance(data, hd.MetaData):
        raise ValueError(f"data: expected a hierarchy_data.MetaData, got {type(data).__name__}")
    if states not in META_STATES:
        raise ValueError(f"states: expected one of {META_STATES}, got {states!r}")
    if regret_weight is not None and (
        isinstance(regret_weight, bool)
        or not isinstance(regret_weight, int | float)
        or not regret_weight >= 0
    ):
        raise ValueError(f"regret_weight: expected a number >= 0 or None, got {regret_weight!r}")
    if regret_weight and states != "cells":
        raise ValueError(f"regret_weight: needs states='cells', got states={states!r}")
    hier.check_meta_config(config)
    ds, avail = (
        (data.path, data.path_available)
        if states == "path"
        else (data.states, data.states_available)
    )
    weight = float(regret_weight or 0.0)
    if states == "cells":
        arrays = {"pair": np.arange(data.smdp_cost.shape[0], dtype=np.int32)}
        loss = meta_cells_loss_fn(config, train_config.loss, mask_unavailable, weight)

        def inputs() -> dict:
            return meta_cell_data(data.maps, corner_cutting, regret=weight > 0)
    else:
        arrays, (avail,) = padded_paths(ds, avail)
        arrays["available"] = avail
        loss = meta_loss_fn(config, train_config.loss, mask_unavailable)

        def inputs() -> np.ndarray:
            return np.asarray(ds.obstacles)

    sampler = IndexSampler(len(next(iter(arrays.values()))), train_config, stream=(META_STREAM,))
    steps_per_epoch = sampler.steps_per_epoch()
    optimizer = make_optimizer(train_config, steps_per_epoch * train_config.epochs)
    height, width = ds.obstacles.shape[1:]
    params = vin.init(jax.random.key(train_config.seed), config, (height, width, 2))
    state = TrainState(params, optimizer.init(params), jnp.int32(0))

    def batches(epoch: int, i: int) -> dict:
        """The rows of ``arrays`` (one per pair) at step ``i`` of ``epoch``."""
        idx = sampler.indices(epoch, i)
        return {k: v[idx] for k, v in arrays.items()}

    extra = {
        "mask_unavailable": mask_unavailable,
        "states": states,
        "regret_weight": regret_weight or None,
        **(extra_config or {}),
    }
    return fit(
        state,
        loss,
        optimizer,
        batches,
        steps_per_epoch,
        train_config,
        inputs=inputs,
        evaluate=evaluate,
        run_dir=run_dir,
        run_config=make_run_config(config, train_config, extra),
        resume=resume,
        progress=progress,
        name="metacontroller",
    )
