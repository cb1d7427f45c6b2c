"""A trained model scored by flat plan rollouts (primitive moves only) with the paper's success
metrics (section 2.8).

The rollouts are the one engine's (:func:`vin_jax.core.engine.rollout`, :func:`~vin_jax.core.engine.batched_rollout`):
a fixed-length ``lax.scan`` with a done mask, from the start until the goal, a blocked move or
the budget. This module gives their policies (:func:`map_policy`, :func:`model_policy`) and scores.

The metrics (strict, loose, length ratio, by-length bins) are :mod:`vin_jax.evaluation.metrics`'s.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.core import engine
from vin_jax.core.moves import NUM_MOVES
from vin_jax.data.datasets import Dataset
from vin_jax.domains.gridworld import observation
from vin_jax.evaluation import metrics, outcomes
from vin_jax.models import plan_jit

Policy = engine.Policy


def map_policy(action_map: jax.Array) -> Policy:
    """A policy that reads a precomputed action map (plan once, act many times).

    Args:
      action_map: int32[H, W], the action at every cell.

    Returns:
      A :data:`Policy`: ``(obstacles, position int32[2], goal) -> action_map[position]``.
    """

    def policy(obstacles, position, goal):
        return action_map[position[0], position[1]]

    return policy


class RolloutMetrics(NamedTuple):
    """Per-pair outcomes (arrays of shape [P]) of :func:`score_rollouts`."""

    strict: np.ndarray
    loose: np.ndarray
    steps: np.ndarray
    reached: np.ndarray
    hit: np.ndarray
    length: np.ndarray


def score_rollouts(ro, length: np.ndarray) -> RolloutMetrics:
    """Strict and loose success (:mod:`vin_jax.evaluation.metrics`) of batched rollouts.

    Args:
      ro: the rollouts (budget >= 2 * length), with ``reached``, ``steps`` and ``hit`` [P]: a
        batched :class:`vin_jax.core.engine.Trace` or a :class:`vin_jax.PlanResult`.
      length: int[P], each pair's BFS length.

    Returns:
      A :class:`RolloutMetrics` of NumPy arrays [P].
    """
    reached, steps, length = metrics.check(ro.reached, ro.steps, length)
    return RolloutMetrics(
        metrics.strict(reached, steps, length),
        metrics.loose(reached, steps, length),
        steps,
        reached,
        np.asarray(ro.hit),
        length,
    )


length_bins = metrics.length_bins


def summarize(m: RolloutMetrics, bins: tuple[int, ...] = metrics.LENGTH_BINS) -> dict:
    """Aggregate metrics (:func:`vin_jax.evaluation.metrics.summarize`).

    Args:
      m: the :class:`RolloutMetrics` of :func:`score_rollouts`.
      bins: the lower edges of the length bins, the last open-ended (e.g. '16+').

    Returns:
      dict: ``pairs``, ``strict_success``, ``loose_success``, ``hit_rate``, ``length_ratio``
      (mean, over loose successes) and ``strict_by_length``.
    """
    return metrics.summarize(m.reached, m.steps, m.length, hit=m.hit, bins=bins)


def model_policy(apply_fn: Callable, params, include_agent: bool) -> Policy:
    """A greedy policy from a model over its first 8 logits (the primitive moves).

    Args:
      apply_fn: ``apply_fn(params, obs float32[1, H, W, C], pos int32[1, 2])`` -> an output with
        ``.logits`` float32[1, A] (A >= 8; all of them for 8-action models).
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.

    Returns:
      A :data:`Policy`: ``(obstacles bool[H, W], position int32[2], goal int32[2]) -> int32[]``.
    """
    greedy = outcomes.greedy_policy(apply_fn, params, include_agent, NUM_MOVES)
    return lambda obstacles, position, goal: greedy(obstacles[None], position[None], goal[None])[0]


def evaluate_rollouts(
    apply_fn: Callable,
    params,
    include_agent: bool,
    obstacles: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    length: np.ndarray,
    corner_cutting: bool = True,
    chunk: int | None = None,
    plan_once: bool | None = None,
    budget: np.ndarray | None = None,
) -> RolloutMetrics:
    """Full plan rollouts of a model's greedy policy on P pairs.

    Pairs are processed in chunks sorted by length (each chunk's budget is
    :func:`vin_jax.core.engine.bucket_budget` of its longest, so few shapes compile).

    Args:
      apply_fn: the model's ``apply_fn(params, obs float32[B, H, W, C], pos int32[B, 2])``.
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.
      obstacles: bool[P, H, W], each pair's map.
      start, goal: int[P, 2].
      length: int[P], each pair's BFS length.
      corner_cutting: bool, the moves' corner rule.
      chunk: pairs per jitted call; None (default): 2048 with ``plan_once``, else 256.
      plan_once: run one forward pass per pair and follow the resulting action map, instead of
        one pass per step; None (default): when the model has no agent channel.
      budget: int[P], each pair's moves (at least 2 x length for the loose success to mean what
        it says); None (default): 2 x BFS length.

    Returns:
      A :class:`RolloutMetrics` of NumPy arrays [P].
    """
    plan_once = (not include_agent) if plan_once is None else plan_once
    length = np.asarray(length)
    tr = outcomes.model_outcomes(
        apply_fn,
        params,
        include_agent,
        obstacles,
        start,
        goal,
        2 * length if budget is None else np.asarray(budget),
        executor=engine.Executor(corner_cutting=corner_cutting),
        plan_once=plan_once,
        # Per-step models pay budget x chunk forwards per chunk: small chunks keep budgets tight.
        chunk=chunk or (2048 if plan_once else 256),
    )
    return score_rollouts(tr, length)


# --- a model on a dataset --------------------------------------------------------------------------


def evaluate(params, model_config, ds: Dataset, corner_cutting: bool = True, pairs=None) -> dict:
    """A trained model on a dataset, a flat dict.

    Rollout success (strict, loose, by length, length ratio) of ``ds``'s pairs and per-state
    accuracy on their samples.

    Args:
      params: the model's parameters.
      model_config: its model config.
      ds: a :class:`vin_jax.data.datasets.Dataset`.
      corner_cutting: bool, the moves' corner rule.
      pairs: int[N], the indices of the pairs to evaluate; None (default): every pair.

    Returns:
      dict: the keys of :func:`summarize` and of :func:`state_accuracy`.
    """
    apply = models.make(model_config).apply
    pairs = np.arange(ds.num_pairs) if pairs is None else np.asarray(pairs)
    obstacles = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)[pairs]]
    m = evaluate_rollouts(
        apply,
        params,
        model_config.include_agent,
        obstacles,
        np.asarray(ds.start)[pairs],
        np.asarray(ds.goal)[pairs],
        np.asarray(ds.length)[pairs],
        corner_cutting,
    )
    out = summarize(m)
    out.update(state_accuracy(params, model_config, ds, pairs))
    return out


def state_accuracy(params, model_config, ds: Dataset, pairs=None, chunk: int = 4096) -> dict:
    """Per-state accuracy on the samples of ``pairs``, over all the model's actions.

    Args:
      params: the model's parameters.
      model_config: its model config.
      ds: a :class:`vin_jax.data.datasets.Dataset`.
      pairs: int[N], the pairs whose samples are scored; None (default): every sample.
      chunk: int, samples per jitted call.

    Returns:
      dict: ``label_accuracy`` (greedy action == label), ``optimal_accuracy`` (greedy action in
      the optimal set) and ``test_loss`` (the mean cross-entropy to the label), floats.
    """
    apply = models.make(model_config).apply
    include_agent = model_config.include_agent
    sel = np.arange(ds.num_samples)
    if pairs is not None:
        sel = np.flatnonzero(np.isin(np.asarray(ds.sample_pair), pairs))
    pair = np.asarray(ds.sample_pair)[sel]
    maps = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)[pair]]
    goal = np.asarray(ds.goal)[pair]
    pos = np.asarray(ds.position)[sel]

    label = np.asarray(ds.label)[sel].astype(np.int32)
    acts, nll = [], []
    for i in range(0, len(sel), chunk):
        idx = np.minimum(np.arange(i, i + chunk), len(sel) - 1)  # pad the last chunk
        n = min(chunk, len(sel) - i)
        a, lp = _greedy(
            params,
            maps[idx],
            pos[idx].astype(np.int32),
            goal[idx].astype(np.int32),
            label[idx],
            apply_fn=apply,
            include_agent=include_agent,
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


@functools.partial(plan_jit, static_argnames=("apply_fn", "include_agent"))
def _greedy(params, o, p, g, label, *, apply_fn: Callable, include_agent: bool):
    """Greedy actions int32[B] over all of the model's actions, and the label's log-probability."""
    obs = jax.vmap(lambda o, p, g: observation(o, p, g, include_agent))(o, p, g)
    logits = apply_fn(params, obs, p).logits
    logp = jax.nn.log_softmax(logits, axis=-1)
    return jnp.argmax(logits, axis=-1), jnp.take_along_axis(logp, label[:, None], 1)[:, 0]
