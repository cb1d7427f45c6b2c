"""Both levels of the four-rooms hierarchy fine-tuned together, through both VINs (report section 4:
"training large hierarchies end to end").

Trained separately (:mod:`vin_jax.hierarchy.train`), each level imitates its own expert: the
sub-controllers the BFS paths to their option's targets, the metacontroller the SMDP expert's
option. Neither sees what the other does with its choice. Fine-tuned end to end, the hierarchy is
one differentiable policy over primitive moves, the mixture of its options' policies weighted by
the metacontroller's choice:

    p(a | s) = sum over options o available at s of  pi_meta(o | s) * pi_o(a | s)

(the metacontroller's softmax over the options it may start at s, each sub-controller's softmax
over the 8 moves on its window, pasted back onto the map), and the loss is the imitation of the
flat BFS expert's moves (the optimal moves toward the goal) at every cell of the map that has an
available option, one forward pass of each VIN per (map, goal) pair. The gradient reaches both
levels: the metacontroller learns which option's move is the shortest path's, the sub-controllers
learn the moves that the options they are chosen for need. Rollouts stay hierarchical
(:func:`vin_jax.hierarchy.controllers.hierarchical_rollout`: the greedy option at a decision state,
run until its target).

Pure and jittable: :func:`mixture_log_policy` on one map, :func:`loss_fn` over a batch of pairs;
:func:`finetune` runs it through :func:`vin_jax.training.fit`, the loop of every planner here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.domains import bfs
from vin_jax.domains import four_rooms as fr
from vin_jax.domains.gridworld import observation
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin
from vin_jax.training.batching import IndexSampler
from vin_jax.training.config import TrainConfig
from vin_jax.training.loop import TrainResult, TrainState, fit, make_optimizer, make_run_config

E2E_STREAM = 3  # the sampler's stream (the levels' own trainings use 1 and 2)
KINDS = ("optimal_set", "label")


def mixture_log_policy(
    params: dict, sub_cfg: vin.VINConfig, meta_cfg: vin.VINConfig, fmap: fr.FourRoomsMap
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The hierarchy as one policy on one map: the mixture of the options' move policies weighted by
    the metacontroller's softmax.

    Args:
      params: ``{"sub": the 9 stacked sub-controllers, "meta": the metacontroller}``.
      sub_cfg: the sub-controllers' config.
      meta_cfg: the metacontroller's config.
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      ``(log_p, option_probs, valid)``: ``log_p`` float32[H, W, 8], log of the mixture's move
      probabilities; ``option_probs`` float32[H, W, 9], the metacontroller's softmax over the
      options available at each cell (0 elsewhere); ``valid`` bool[H, W], cells where some option
      is available (elsewhere ``log_p`` is not a distribution).
    """
    size = fmap.size
    win = hw.option_windows(fmap)
    sub_obs = hw.sub_observation(win.obstacles, win.targets)[:, None]  # [9, 1, w, w, 2]
    sub_logp = jax.nn.log_softmax(
        hier.sub_apply(params["sub"], sub_obs, sub_cfg).policy_logits[:, 0]
    )
    sub_full = jax.vmap(lambda a, o: hw.paste(a, o, size, 0.0))(sub_logp, win.origin)  # [9,H,W,8]
    meta_obs = observation(fmap.obstacles, fmap.goal, fmap.goal, False)[None]
    meta_logits = hier.meta_apply(params["meta"], meta_obs, meta_cfg).policy_logits[0]  # [H,W,9]
    available = jnp.moveaxis(fo.option_availability(fmap), 0, -1)  # [H, W, 9]
    log_po = jax.nn.log_softmax(jnp.where(available, meta_logits, hier.NEG), axis=-1)
    log_p = jax.nn.logsumexp(log_po[..., None] + jnp.moveaxis(sub_full, 0, 2), axis=-2)
    return log_p, jnp.exp(log_po) * available, available.any(-1)


def loss_fn(
    sub_cfg: vin.VINConfig, meta_cfg: vin.VINConfig, kind: str = "optimal_set",
    corner_cutting: bool = True,
) -> Callable:  # fmt: skip
    """The flat BFS expert's moves imitated by the mixture at every cell with an available option
    and an optimal move. Accuracy: the mixture's most probable move is optimal.

    Args:
      sub_cfg: the sub-controllers' config.
      meta_cfg: the metacontroller's config.
      kind: "optimal_set" (``-log`` of the probability of the optimal moves) or "label" (of the
        expert's one move, :func:`vin_jax.domains.bfs.expert_labels`); another is a ValueError.
      corner_cutting: static bool, the moves' corner rule of the BFS expert.

    Returns:
      ``loss(params, maps, pairs) -> (loss, accuracy)`` (float32[] each, means over the scored
      cells), with ``params`` as :func:`mixture_log_policy`'s, ``maps`` a batched
      :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one per pair) and ``pairs`` int32[B] the
      batch's pairs.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")

    def one(params, fmap):
        log_p, _, valid = mixture_log_policy(params, sub_cfg, meta_cfg, fmap)
        dist = bfs.distance_map(fmap.obstacles, fmap.goal, corner_cutting)
        optimal = bfs.optimal_actions(fmap.obstacles, dist, corner_cutting)
        mask = valid & optimal.any(-1)
        if kind == "optimal_set":
            nll = -jax.nn.logsumexp(jnp.where(optimal, log_p, -jnp.inf), axis=-1)
        else:
            label = bfs.expert_labels(optimal)
            nll = -jnp.take_along_axis(log_p, jnp.maximum(label, 0)[..., None], -1)[..., 0]
        greedy = jnp.argmax(log_p, -1)
        hit = jnp.take_along_axis(optimal, greedy[..., None], -1)[..., 0]
        m = mask.astype(jnp.float32)
        return jnp.sum(jnp.where(mask, nll, 0.0)), jnp.sum(hit * m), jnp.sum(m)

    def loss(params, maps, pairs):
        batch = jax.tree.map(lambda x: x[pairs], maps)
        nll, hits, cells = jax.vmap(one, in_axes=(None, 0))(params, batch)
        n = jnp.maximum(cells.sum(), 1.0)
        return nll.sum() / n, hits.sum() / n

    return loss


def finetune(
    sub_params: dict,
    sub_cfg: vin.VINConfig,
    meta_params: dict,
    meta_cfg: vin.VINConfig,
    train_config: TrainConfig,
    data: hd.MetaData,
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict | None = None,
    corner_cutting: bool = True,
    evaluate: Callable[[dict, int], dict] | None = None,
) -> TrainResult:
    """Fine-tune both levels together on the pairs of ``data`` (``data.maps``), through
    :func:`vin_jax.training.fit`.

    Args:
      sub_params: the 9 sub-controllers' parameters, stacked (leading axis 9).
      sub_cfg: the sub-controllers' config.
      meta_params: the metacontroller's parameters.
      meta_cfg: the metacontroller's config
        (:func:`~vin_jax.hierarchy.controllers.check_meta_config`).
      train_config: the :class:`~vin_jax.training.config.TrainConfig`; its ``loss`` is the
        imitation kind of :func:`loss_fn` ("optimal_set" or "label"); a ``curriculum`` is refused.
      data: the :class:`~vin_jax.hierarchy.data.MetaData` whose ``maps`` are the pairs.
      run_dir: the run folder (None: nothing written, no resume).
      resume: continue from the latest checkpoint in ``run_dir``.
      progress: log progress at INFO level.
      extra_config: further keys of the run's ``config.json``; None: none.
      corner_cutting: bool, the moves' corner rule of the BFS expert.
      evaluate: ``evaluate(params, epoch) -> dict``, a per-epoch closure, as in
        :func:`vin_jax.training.fit`; None: no evaluation.

    Returns:
      The :class:`~vin_jax.training.loop.TrainResult` whose ``params`` are ``{"sub": ...,
      "meta": ...}``.
    """
    if not isinstance(train_config, TrainConfig):
        raise ValueError(f"train_config: expected a TrainConfig, got {type(train_config).__name__}")
    if train_config.curriculum:
        raise ValueError("train_config.curriculum: end-to-end fine-tuning has no curriculum")
    if train_config.loss not in KINDS:
        raise ValueError(f"train_config.loss: expected one of {KINDS}, got {train_config.loss!r}")
    if not isinstance(data, hd.MetaData):
        raise ValueError(f"data: expected a hierarchy_data.MetaData, got {type(data).__name__}")
    hier.check_meta_config(meta_cfg)
    lead = {x.shape[0] for x in jax.tree.leaves(sub_params)}
    if lead != {fo.NUM_FOUR_ROOMS_OPTIONS}:
        raise ValueError(
            f"sub_params: expected the 9 sub-controllers stacked on a leading axis of 9, got "
            f"leading axes {sorted(lead)}"
        )
    maps = jax.tree.map(np.asarray, data.maps)
    n = maps.obstacles.shape[0]
    sampler = IndexSampler(n, train_config, stream=(E2E_STREAM,))
    steps = sampler.steps_per_epoch()
    optimizer = make_optimizer(train_config, steps * train_config.epochs)
    params = {"sub": sub_params, "meta": meta_params}
    state = TrainState(params, optimizer.init(params), jnp.int32(0))
    extra = {"sub_model": models.config_to_dict(sub_cfg), "pairs": n, **(extra_config or {})}
    run_config = make_run_config(meta_cfg, train_config, extra)
    return fit(
        state,
        loss_fn(sub_cfg, meta_cfg, train_config.loss, corner_cutting),
        optimizer,
        lambda epoch, i: sampler.indices(epoch, i).astype(np.int32),
        steps,
        train_config,
        inputs=lambda: maps,
        evaluate=evaluate,
        run_dir=run_dir,
        run_config=run_config,
        resume=resume,
        progress=progress,
        name="end to end",
    )


__all__ = ["E2E_STREAM", "finetune", "loss_fn", "mixture_log_policy"]
