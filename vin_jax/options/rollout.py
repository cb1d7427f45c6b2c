"""Option-aware plan rollouts of a metacontroller and their metrics (paper sections 2.7-2.8).

The metacontroller's actions are ``num_primitives`` primitive moves (8, or 0 for an options-only
metacontroller) followed by the options of an :class:`vin_jax.options.grid_options.OptionSet`. A rollout is a
fixed-length ``lax.scan`` over *primitive* steps with a done mask (no auto-reset, no while loop),
vmapped over pairs. At a decision state (no option running) the metacontroller picks an action:
a primitive move is taken at once; an option runs its policy one primitive step at a time until its
termination says so. The rollout ends when the agent reaches the goal (also in the middle of an
option: the goal is absorbing), when a move is blocked (a *hit*: an obstacle, the grid's edge, the
corner rule, an invalid move, or an option chosen outside its initiation set), or when the budget
of primitive steps runs out. Every primitive move is made with :func:`vin_jax.domains.moves.step`.

Metrics per (start, goal) pair with BFS length L (an option counts as its primitive steps):
strict success (reaches the goal within L primitive steps without a hit), loose success (within
2L), as in :mod:`vin_jax.evaluation`; and the fraction of the metacontroller's choices that are
options.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import evaluation, models
from vin_jax.domains.moves import step
from vin_jax.models import fast_vi
from vin_jax.options import grid_options as options
from vin_jax.options.grid_options import GRID_OPTIONS, NUM_PRIMITIVES, OptionSet

# Per-pair outputs collected by evaluate_option_rollouts, with their dtypes.
_FIELDS = {
    "steps": np.int32,
    "reached": np.bool_,
    "hit": np.bool_,
    "decisions": np.int32,
    "option_choices": np.int32,
}

# meta_policy(obstacles bool[H, W], position int32[2], goal int32[2]) -> action int32[]
MetaPolicy = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]


class OptionRollout(NamedTuple):
    """One rollout (a leading batch axis under vmap); T = the budget of primitive steps.

    Attributes:
      positions: int32[T + 1, 2], the cell after each primitive step; frozen after the end.
      moves: int32[T], the primitive move attempted at each step; -1 after the end.
      choices: int32[T], the metacontroller's action where a step starts a decision, else -1.
      steps: int32[], primitive steps until the goal, a hit, or the budget.
      decisions: int32[], the metacontroller's choices.
      option_choices: int32[], how many of them were options.
      reached: bool[], the goal was reached (without a hit).
      hit: bool[], a move was blocked (the rollout ended there).
    """

    positions: jax.Array
    moves: jax.Array
    choices: jax.Array
    steps: jax.Array
    decisions: jax.Array
    option_choices: jax.Array
    reached: jax.Array
    hit: jax.Array


def rollout(
    meta_policy: MetaPolicy,
    obstacles: jax.Array,
    start: jax.Array,
    goal: jax.Array,
    max_steps: int,
    corner_cutting: bool = True,
    option_set: OptionSet = GRID_OPTIONS,
    ctx: Any = None,
    num_primitives: int = NUM_PRIMITIVES,
) -> OptionRollout:
    """Roll the metacontroller out from ``start`` for at most ``max_steps`` (static) primitive steps.

    Args:
      meta_policy: see :data:`MetaPolicy`; actions ``[0, num_primitives)`` are moves, then options.
      obstacles: bool[H, W]. start, goal: int32[2].
      corner_cutting: static; the corner rule of :mod:`vin_jax.domains.moves`.
      option_set: static; the options (default: the 16 grid options).
      ctx: the option set's per-map context (a pytree; None for the grid options).
      num_primitives: static; 8, or 0 for a metacontroller that only chooses options.
    """
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps: expected an int >= 1, got {max_steps!r}")
    if num_primitives not in (0, NUM_PRIMITIVES):
        raise ValueError(f"num_primitives: expected 0 or {NUM_PRIMITIVES}, got {num_primitives!r}")
    if not isinstance(option_set, OptionSet):
        raise ValueError(f"option_set: expected an OptionSet, got {type(option_set).__name__}")
    num_actions = num_primitives + option_set.num_options

    def body(carry, _):
        pos, done, hit, steps, option, t, decisions, n_options = carry
        active = ~done
        deciding = option < 0
        action = meta_policy(obstacles, pos, goal).astype(jnp.int32)
        valid = (action >= 0) & (action < num_actions)
        starts = deciding & (action >= num_primitives)
        o = jnp.where(deciding, jnp.where(starts, action - num_primitives, -1), option)
        o_safe = jnp.clip(o, 0, option_set.num_options - 1)
        t = jnp.where(deciding, 0, t)
        refused = deciding & (~valid | (starts & ~option_set.initiation(ctx, pos)[o_safe]))
        move = jnp.where(o >= 0, option_set.policy(ctx, o_safe, pos, t), action)
        move = jnp.where(refused, -1, move).astype(jnp.int32)
        new, blocked = step(obstacles, pos, move, corner_cutting)
        hit = hit | (active & blocked)
        pos = jnp.where(active & ~blocked, new, pos)
        steps = steps + active.astype(jnp.int32)
        ends = option_set.termination(ctx, o_safe, pos, t + 1)
        if option_set.max_steps is not None:
            ends = ends | (t + 1 >= option_set.max_steps)
        option = jnp.where((o >= 0) & ~ends, o, -1)
        decisions = decisions + (active & deciding).astype(jnp.int32)
        n_options = n_options + (active & starts & valid).astype(jnp.int32)
        record = (pos, jnp.where(active, move, -1), jnp.where(active & deciding, action, -1))
        done = done | (active & blocked) | jnp.all(pos == goal)
        return (pos, done, hit, steps, option, t + 1, decisions, n_options), record

    start = jnp.asarray(start, jnp.int32)
    zero = jnp.int32(0)
    init = (start, jnp.all(start == goal), jnp.array(False), zero, jnp.int32(-1), zero, zero, zero)
    final, (positions, moves, choices) = jax.lax.scan(body, init, None, length=max_steps)
    pos, _, hit, steps, _, _, decisions, n_options = final
    positions = jnp.concatenate([start[None], positions], axis=0)
    reached = jnp.all(pos == goal) & ~hit
    return OptionRollout(positions, moves, choices, steps, decisions, n_options, reached, hit)


def model_meta_policy(apply_fn: Callable, params, include_agent: bool) -> MetaPolicy:
    """The greedy metacontroller of a model (``apply_fn(params, obs[1,H,W,C], pos[1,2])`` with
    ``.logits`` [1, A]): argmax over all A actions."""
    from vin_jax.domains.gridworld import observation

    def policy(obstacles, position, goal):
        obs = observation(obstacles, position, goal, include_agent)[None]
        return jnp.argmax(apply_fn(params, obs, position[None].astype(jnp.int32)).logits[0])

    return policy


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

    Pairs run in chunks sorted by length, each with a budget bucketed to a multiple of 8 (few
    compiled shapes). ``plan_once`` (default: when the model has no agent channel): one forward
    pass per pair, then follow its 24-action map."""
    plan_once = (not include_agent) if plan_once is None else plan_once
    if plan_once and include_agent:
        raise ValueError("plan_once: needs a model without the agent channel (include_agent=False)")
    length = np.asarray(length)
    order = np.argsort(length, kind="stable")
    run = _rollout_fn(apply_fn, include_agent, corner_cutting, plan_once)
    out = {k: np.zeros(len(length), d) for k, d in _FIELDS.items()}
    for i in range(0, len(order), chunk):
        idx = order[i : i + chunk]
        pad = chunk - len(idx) if len(order) > chunk else 0
        idx_p = np.concatenate([idx, np.repeat(idx[-1:], pad)])
        budget = -(-2 * int(length[idx].max()) // 8) * 8
        ro = run(
            params,
            jnp.asarray(obstacles[idx_p]),
            jnp.asarray(start[idx_p], jnp.int32),
            jnp.asarray(goal[idx_p], jnp.int32),
            jnp.zeros(budget),
        )
        for k in out:
            out[k][idx] = np.asarray(getattr(ro, k))[: len(idx)]
    ro = evaluation.Rollout(None, None, out["steps"], out["reached"], out["hit"])
    flat = evaluation.score_rollouts(ro, length)
    return OptionMetrics(flat, out["decisions"], out["option_choices"])


@functools.lru_cache(maxsize=32)
def _rollout_fn(apply_fn: Callable, include_agent: bool, corner_cutting: bool, plan_once: bool):
    """The jitted batched rollout (cached: one compile per model, budget and chunk shape)."""
    from vin_jax.domains.gridworld import observation

    @fast_vi.plan_jit
    def run_agent(params, obs_b, start_b, goal_b, budget_arr):
        pol = model_meta_policy(apply_fn, params, include_agent)
        return jax.vmap(lambda o, s, g: rollout(pol, o, s, g, budget_arr.shape[0], corner_cutting))(
            obs_b, start_b, goal_b
        )

    @fast_vi.plan_jit
    def run_planned(params, obs_b, start_b, goal_b, budget_arr):
        x = jax.vmap(lambda o, g: observation(o, g, g, False))(obs_b, goal_b)
        maps = jnp.argmax(apply_fn(params, x, goal_b).policy_logits, axis=-1)
        return jax.vmap(
            lambda m, o, s, g: rollout(
                evaluation.map_policy(m), o, s, g, budget_arr.shape[0], corner_cutting
            )
        )(maps, obs_b, start_b, goal_b)

    return run_planned if plan_once else run_agent


def summarize(m: OptionMetrics) -> dict:
    """:func:`vin_jax.evaluation.summarize` plus the option fractions of the choices (over all
    pairs, and over strictly successful ones) and the mean number of decisions."""
    out = evaluation.summarize(m.rollouts)
    dec, opt, ok = m.decisions, m.option_choices, m.rollouts.strict
    out["option_fraction"] = float(opt.sum() / max(dec.sum(), 1))
    out["option_fraction_strict"] = float(opt[ok].sum() / max(dec[ok].sum(), 1))
    out["decisions_mean"] = float(dec.mean()) if len(dec) else float("nan")
    return out


def evaluate(params, model_config, ds, corner_cutting: bool = True, pairs=None) -> dict:
    """Option-aware rollout metrics and per-state accuracy / test loss on ``ds`` (an option
    dataset, :func:`vin_jax.options.data.option_dataset`), or on the given pair indices.

    Same signature and keys as :func:`vin_jax.evaluation.evaluate`, plus the option fractions: pass
    it as ``training.train(..., evaluate_fn=evaluate)``."""
    if model_config.num_actions != options.NUM_ACTIONS:
        raise ValueError(
            f"model_config: expected num_actions={options.NUM_ACTIONS} (8 moves, 16 options), "
            f"got {model_config.num_actions}"
        )
    apply = models.apply_fn(model_config)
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
    "OptionRollout",
    "evaluate",
    "evaluate_option_rollouts",
    "model_meta_policy",
    "rollout",
    "summarize",
]
