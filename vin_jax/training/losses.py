"""Imitation losses of the BFS expert (paper section 2.8), for the two ways to feed a model.

- ``sample`` mode (any model): a batch is B (state, expert action) samples; the observation is built
  inside the loss from the map, the agent's cell and the goal (nothing image-sized is stored).
- ``path`` mode (a VIN without the agent channel): a batch is B (start, goal) pairs; one forward pass
  gives the policy at every cell, and the loss scores every state of each pair's shortest path.

The batches are dicts of arrays made by :class:`vin_jax.training.batching.Batcher`.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from vin_jax import models
from vin_jax.core.moves import NUM_MOVES
from vin_jax.domains.gridworld import observation
from vin_jax.training.config import TrainConfig


def preferred_set(optimal: jax.Array) -> jax.Array:
    """The actions a planner is taught to prefer.

    Args:
      optimal: bool[..., A], the optimal actions (the 8 moves, then any options).

    Returns:
      bool[..., A]: the optimal options (actions from index 8 on) where any is optimal, else every
      optimal action; for 8 actions, ``optimal`` itself.
    """
    is_option = jnp.arange(optimal.shape[-1]) >= NUM_MOVES
    options = optimal & is_option
    return jnp.where(options.any(-1, keepdims=True), options, optimal)


def action_loss(logits: jax.Array, label: jax.Array, optimal: jax.Array, kind: str) -> jax.Array:
    """Per-sample imitation loss.

    Args:
      logits: float32[..., A].
      label: int32[...], the expert's action (a negative label is read as 0; ``"label"`` only).
      optimal: bool[..., A], the optimal actions (``"optimal_set"`` and ``"prefer_options"``).
      kind: "label" (cross-entropy to ``label``), "optimal_set" (minus the log of the mass on the
        optimal set) or "prefer_options" (the same on :func:`preferred_set`: an option-aware
        planner is taught to take an optimal option wherever one exists, but not which one).

    Returns:
      float32[...], the loss of each sample.
    """
    logp = jax.nn.log_softmax(logits, axis=-1)
    if kind == "label":
        return -jnp.take_along_axis(logp, jnp.maximum(label, 0)[..., None], axis=-1)[..., 0]
    target = preferred_set(optimal) if kind == "prefer_options" else optimal
    return -jax.nn.logsumexp(jnp.where(target, logp, -jnp.inf), axis=-1)


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """The mean of ``x`` over the entries where ``mask`` holds (0 if none does).

    Args:
      x: float[...].
      mask: bool[...], the shape of ``x``.

    Returns:
      float32[].
    """
    return jnp.sum(x * mask) / jnp.maximum(mask.sum(), 1)


def masked_loss(
    logits: jax.Array, label: jax.Array, optimal: jax.Array, mask: jax.Array, kind: str
) -> tuple[jax.Array, jax.Array]:
    """``(loss, accuracy)`` over the states where ``mask`` holds.

    Args:
      logits: float32[..., A].
      label: int32[...], the expert's action.
      optimal: bool[..., A], the optimal actions.
      mask: bool[...], the states scored.
      kind: the loss, as :func:`action_loss`.

    Returns:
      ``(loss, accuracy)``, float32[] each: the mean :func:`action_loss` and the fraction whose
      greedy action is optimal.
    """
    per = action_loss(logits, label, optimal, kind)
    return masked_mean(per, mask), masked_mean(greedy_is_optimal(logits, optimal), mask)


def uses_path_mode(model_config) -> bool:
    """Path mode: a VIN without the agent channel scores whole paths with one forward pass.

    Args:
      model_config: a model's config (any of :mod:`vin_jax.models`).

    Returns:
      bool, True for a VIN config with ``include_agent`` False.
    """
    return models.is_vin(model_config) and not model_config.include_agent


def make_loss_fn(model_config, train_config: TrainConfig) -> Callable:
    """A pure loss function for the model and training configs.

    States farther than ``max_distance`` from the goal are masked out (the curriculum).

    Args:
      model_config: the model's config; a VIN without the agent channel trains in path mode
        (:func:`uses_path_mode`), every other model in sample mode.
      train_config: :class:`vin_jax.training.config.TrainConfig` (its ``loss``, see
        :func:`action_loss`).

    Returns:
      ``loss_fn(params, obstacles, batch, max_distance) -> (loss, accuracy)``, with ``obstacles``
      bool[M, H, W] the training maps, ``batch`` a dict of arrays indexing them (see
      :class:`vin_jax.training.batching.Batcher`), ``loss`` and ``accuracy`` float32[] (the
      fraction of scored states whose greedy action is optimal).
    """
    apply_fn = models.make(model_config).apply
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
            return masked_loss(logits, batch["label"], batch["optimal"], mask, train_config.loss)

        return loss_fn

    def loss_fn(params, obstacles, batch, max_distance):
        maps = obstacles[batch["map"]]
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, include_agent))(
            maps, batch["position"], batch["goal"]
        )
        out = apply_fn(params, obs, batch["position"])
        mask = batch["distance"] <= max_distance
        return masked_loss(out.logits, batch["label"], batch["optimal"], mask, train_config.loss)

    return loss_fn


def greedy_is_optimal(logits: jax.Array, optimal: jax.Array) -> jax.Array:
    """Whether the greedy action is one of the optimal ones (ties in the set all count).

    Args:
      logits: float32[..., A'], A' >= A; only the first A are compared.
      optimal: bool[..., A], the optimal actions.

    Returns:
      float32[...], 1.0 where the argmax of the logits is optimal, else 0.0.
    """
    a = jnp.argmax(logits[..., : optimal.shape[-1]], axis=-1)
    return jnp.take_along_axis(optimal, a[..., None], axis=-1)[..., 0].astype(jnp.float32)


__all__ = [
    "action_loss",
    "greedy_is_optimal",
    "make_loss_fn",
    "masked_loss",
    "masked_mean",
    "preferred_set",
    "uses_path_mode",
]
