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
    """A policy that reads a precomputed int32[H, W] action map (plan once, act many times)."""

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
    """Strict and loose success (:mod:`vin_jax.evaluation.metrics`) of batched rollouts (budget
    >= 2 * length) against BFS ``length`` int[P]: ``ro`` has ``reached``, ``steps`` and ``hit``
    [P] (a batched :class:`vin_jax.core.engine.Trace` or a :class:`vin_jax.PlanResult`)."""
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
    """Aggregate metrics (:func:`vin_jax.evaluation.metrics.summarize`): success rates, mean
    length ratio, strict success binned by BFS length; ``bins`` are the lower edges of the length
    bins, the last open-ended (e.g. '16+')."""
    return metrics.summarize(m.reached, m.steps, m.length, hit=m.hit, bins=bins)


def model_policy(apply_fn: Callable, params, include_agent: bool) -> Policy:
    """A greedy policy from a model: ``apply_fn(params, obs[1,H,W,C], pos[1,2])`` -> output with
    ``.logits`` [1, A]. The first 8 logits are primitive moves (used as is for 8-action models)."""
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
    """Full plan rollouts of a model's greedy policy on P pairs, budget 2 x BFS length (or the
    moves int[P] ``budget``, at least that for the loose success to mean what it says).

    Pairs are processed in chunks sorted by length (each chunk's budget is
    :func:`vin_jax.core.engine.bucket_budget` of its longest, so few shapes compile).
    ``plan_once`` (default: when the model has no agent channel) runs one forward pass per pair
    and follows the resulting action map, instead of one pass per step.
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
    """A trained model on a dataset: rollout success (strict, loose, by length, length ratio) of
    ``ds``'s pairs (or the subset ``pairs``) and per-state accuracy on their samples; a flat dict."""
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
    """Per-state accuracy on the samples of ``pairs`` (greedy action == label; greedy action in the
    optimal set) and the mean cross-entropy to the label (``test_loss``), over all the model's actions."""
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
