"""Option-aware plan rollouts of a metacontroller and their metrics (paper sections 2.7-2.8).

The metacontroller's actions are ``num_primitives`` primitive moves (8, or 0 for an options-only
metacontroller) followed by the options of an :class:`vin_jax.core.option_set.OptionSet`
(default: the 16 two-step grid options). Rollouts are those of :mod:`vin_jax.core.engine`: a
fixed-length ``lax.scan`` over *primitive* steps with a done mask; at a decision state the
metacontroller picks an action, a primitive move is taken at once, an option runs its policy one
primitive step at a time until its termination says so. The rollout ends at the goal (also in the
middle of an option), at a blocked move (a *hit*: an obstacle, the grid's edge, the corner rule,
an invalid move, or an option chosen outside its initiation set), or when the budget of
primitive steps runs out.

Metrics per (start, goal) pair with BFS length L (an option counts as its primitive steps):
strict success (reaches the goal in exactly L primitive steps), loose success (within 2L), and
the fraction of the metacontroller's choices that are options: :mod:`vin_jax.evaluation.metrics`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from vin_jax import evaluation, models
from vin_jax.core import engine
from vin_jax.evaluation import metrics, outcomes
from vin_jax.options import grid_options as options
from vin_jax.options.grid_options import GRID_OPTIONS, NUM_PRIMITIVES

# meta_policy(obstacles bool[H, W], position int32[2], goal int32[2]) -> action int32[]
MetaPolicy = engine.Policy


def grid_executor(corner_cutting: bool = True) -> engine.Executor:
    """The executor of a metacontroller over the 8 moves and the 16 grid options.

    Args:
      corner_cutting: bool, the moves' corner rule.

    Returns:
      A :class:`vin_jax.core.engine.Executor` over :data:`GRID_OPTIONS` (24 actions).
    """
    return engine.Executor(GRID_OPTIONS, NUM_PRIMITIVES, corner_cutting)


def model_meta_policy(apply_fn: Callable, params, include_agent: bool) -> MetaPolicy:
    """The greedy metacontroller of a model: argmax over the 8 moves and 16 options.

    Args:
      apply_fn: ``apply_fn(params, obs float32[1, H, W, C], pos int32[1, 2])`` -> an output with
        ``.logits`` float32[1, 24] (or more: the first 24 are read).
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.

    Returns:
      A :data:`MetaPolicy`: ``(obstacles bool[H, W], position int32[2], goal int32[2]) ->
      action int32[]``.
    """
    greedy = outcomes.greedy_policy(apply_fn, params, include_agent, options.NUM_ACTIONS)
    return lambda obstacles, position, goal: greedy(obstacles[None], position[None], goal[None])[0]


class OptionMetrics(NamedTuple):
    """Per-pair outcomes (arrays [P]): the flat metrics and the metacontroller's choices."""

    rollouts: evaluation.RolloutMetrics
    decisions: np.ndarray
    option_choices: np.ndarray


def evaluate_option_rollouts(
    apply_fn: Callable,
    params,
    include_agent: bool,
    obstacles: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    length: np.ndarray,
    corner_cutting: bool = True,
    chunk: int = 2048,
    plan_once: bool | None = None,
) -> OptionMetrics:
    """Greedy option-aware rollouts of a 24-action model on P pairs, budget 2 x BFS length.

    Pairs run in chunks sorted by length, each with the budget
    :func:`vin_jax.core.engine.bucket_budget` of its longest (few compiled shapes).

    Args:
      apply_fn: the model's ``apply_fn(params, obs float32[B, H, W, C], pos int32[B, 2])``, with
        ``.logits`` float32[B, 24] (and ``.policy_logits`` [B, H, W, 24] for ``plan_once``).
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.
      obstacles: bool[P, H, W], each pair's map.
      start, goal: int[P, 2].
      length: int[P], each pair's BFS length (>= 1).
      corner_cutting: bool, the moves' corner rule.
      chunk: int >= 1, pairs per jitted rollout call.
      plan_once: one forward pass per pair, then follow its 24-action map; None (default): when
        the model has no agent channel.

    Returns:
      An :class:`OptionMetrics`: ``rollouts`` (:class:`vin_jax.evaluation.RolloutMetrics`),
      ``decisions`` and ``option_choices`` int32[P].
    """
    length = np.asarray(length)
    tr = outcomes.model_outcomes(
        apply_fn,
        params,
        include_agent,
        obstacles,
        start,
        goal,
        2 * length,
        executor=grid_executor(corner_cutting),
        plan_once=plan_once,
        chunk=chunk,
    )
    return OptionMetrics(evaluation.score_rollouts(tr, length), tr.decisions, tr.option_choices)


def summarize(m: OptionMetrics) -> dict:
    """:func:`vin_jax.evaluation.metrics.summarize` with the options.

    Args:
      m: the :class:`OptionMetrics` of :func:`evaluate_option_rollouts`.

    Returns:
      dict: the flat metrics (``pairs``, ``strict_success``, ``loose_success``, ``hit_rate``,
      ``length_ratio``, ``strict_by_length``) and the option fractions of the choices
      (``option_fraction`` over all pairs, ``option_fraction_strict`` over strictly successful
      ones), ``decisions_mean``, and ``decisions_per_step`` of the strictly successful rollouts
      (the option-aware expert: about 0.53 on 20x20 maps; a planner that never takes an option: 1).
    """
    r = m.rollouts
    return metrics.summarize(
        r.reached, r.steps, r.length, hit=r.hit, decisions=m.decisions, options=m.option_choices
    )


def evaluate(params, model_config, ds, corner_cutting: bool = True, pairs=None) -> dict:
    """Option-aware rollout metrics and per-state accuracy / test loss on an option dataset.

    Same signature and keys as :func:`vin_jax.evaluation.evaluate`, plus the option fractions: pass
    it as ``training.train(..., evaluate_fn=evaluate)``.

    Args:
      params: the model's parameters.
      model_config: its model config (``num_actions`` must be 24).
      ds: an option dataset (:func:`vin_jax.options.data.option_dataset`).
      corner_cutting: bool, the moves' corner rule.
      pairs: int[N], the indices of the pairs to evaluate; None (default): every pair.

    Returns:
      dict: the keys of :func:`summarize`, and ``label_accuracy``, ``optimal_accuracy``,
      ``test_loss`` (:func:`vin_jax.evaluation.state_accuracy`).
    """
    if model_config.num_actions != options.NUM_ACTIONS:
        raise ValueError(
            f"model_config: expected num_actions={options.NUM_ACTIONS} (8 moves, 16 options), "
            f"got {model_config.num_actions}"
        )
    apply = models.make(model_config).apply
    pairs = np.arange(ds.num_pairs) if pairs is None else np.asarray(pairs)
    m = evaluate_option_rollouts(
        apply,
        params,
        model_config.include_agent,
        np.asarray(ds.obstacles)[np.asarray(ds.pair_map)[pairs]],
        np.asarray(ds.start)[pairs],
        np.asarray(ds.goal)[pairs],
        np.asarray(ds.length)[pairs],
        corner_cutting,
    )
    out = summarize(m)
    # Chunks of 1024 states: a learning curve's few hundred pairs need one, not 4096.
    out.update(evaluation.state_accuracy(params, model_config, ds, pairs, chunk=1024))
    return out


__all__ = [
    "MetaPolicy",
    "OptionMetrics",
    "evaluate",
    "evaluate_option_rollouts",
    "grid_executor",
    "model_meta_policy",
    "summarize",
]
