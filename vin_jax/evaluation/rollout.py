"""Batched, jitted plan rollouts and the paper's success metrics (section 2.8).

A rollout starts at the start cell and takes the policy's move each step until the goal is reached, a move
hits an obstacle or the grid's edge, or the step budget runs out. It is a fixed-length ``lax.scan`` with a
done mask (no auto-reset, no while loop), vmapped over pairs.

Metrics, per (start, goal) pair with BFS length L:
- strict success (the paper's): reaches the goal in exactly L moves without hitting an obstacle;
- loose success: reaches the goal at all within 2L moves;
- length ratio: moves taken / L, over loosely successful pairs.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import models
from vin_jax.data.datasets import Dataset
from vin_jax.domains.gridworld import observation
from vin_jax.domains.moves import step
from vin_jax.models import fast_vi

# policy(obstacles bool[H, W], position int32[2], goal int32[2]) -> action int32[]
Policy = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]


class Rollout(NamedTuple):
    """One rollout (add a leading batch axis under vmap).

    Attributes:
      positions: int32[T + 1, 2], the cells visited; frozen after the rollout ends.
      actions: int32[T], the moves taken; -1 once the rollout has ended.
      steps: int32[], moves taken until the goal, a hit, or the budget.
      reached: bool[], the goal was reached.
      hit: bool[], a move hit an obstacle or the edge (the rollout ended there).
    """

    positions: jax.Array
    actions: jax.Array
    steps: jax.Array
    reached: jax.Array
    hit: jax.Array


def rollout(
    policy: Policy,
    obstacles: jax.Array,
    start: jax.Array,
    goal: jax.Array,
    max_steps: int,
    corner_cutting: bool = True,
) -> Rollout:
    """Roll ``policy`` out from ``start`` for at most ``max_steps`` (static) moves."""
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps: expected an int >= 1, got {max_steps!r}")

    def body(carry, _):
        pos, done, steps, hit = carry
        action = policy(obstacles, pos, goal).astype(jnp.int32)
        new, blocked = step(obstacles, pos, action, corner_cutting)
        active = ~done
        hit = hit | (active & blocked)
        pos = jnp.where(active & ~blocked, new, pos)
        steps = steps + active.astype(jnp.int32)
        done = done | (active & blocked) | jnp.all(pos == goal)
        return (pos, done, steps, hit), (pos, jnp.where(active, action, -1))

    start = jnp.asarray(start, jnp.int32)
    init = (start, jnp.all(start == goal), jnp.int32(0), jnp.array(False))
    (pos, _, steps, hit), (positions, actions) = jax.lax.scan(body, init, None, length=max_steps)
    positions = jnp.concatenate([start[None], positions], axis=0)
    return Rollout(positions, actions, steps, jnp.all(pos == goal) & ~hit, hit)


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


def score_rollouts(ro: Rollout, length: np.ndarray) -> RolloutMetrics:
    """Strict and loose success of batched rollouts (budget >= 2 * length) against BFS ``length``."""
    steps = np.asarray(ro.steps)
    reached = np.asarray(ro.reached)
    length = np.asarray(length)
    strict = reached & (steps <= length)
    loose = reached & (steps <= 2 * length)
    return RolloutMetrics(strict, loose, steps, reached, np.asarray(ro.hit), length)


def summarize(m: RolloutMetrics, bins: tuple[int, ...] = (1, 4, 8, 12, 16)) -> dict:
    """Aggregate metrics: success rates, mean length ratio, strict success binned by BFS length.

    ``bins`` are the lower edges of the length bins; the last bin is open-ended (e.g. '16+')."""
    out = {
        "pairs": int(m.strict.size),
        "strict_success": float(m.strict.mean()),
        "loose_success": float(m.loose.mean()),
        "hit_rate": float(m.hit.mean()),
        "length_ratio": float((m.steps[m.loose] / m.length[m.loose]).mean())
        if m.loose.any()
        else float("nan"),
    }
    edges = list(bins) + [np.inf]
    by_len = {}
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (m.length >= lo) & (m.length < hi)
        name = f"{lo}+" if hi == np.inf else f"{lo}-{int(hi) - 1}"
        by_len[name] = {
            "pairs": int(sel.sum()),
            "strict_success": float(m.strict[sel].mean()) if sel.any() else float("nan"),
        }
    out["strict_by_length"] = by_len
    return out


def model_policy(apply_fn: Callable, params, include_agent: bool) -> Policy:
    """A greedy policy from a model: ``apply_fn(params, obs[1,H,W,C], pos[1,2])`` -> output with
    ``.logits`` [1, A]. The first 8 logits are primitive moves (used as is for 8-action models)."""

    def policy(obstacles, position, goal):
        obs = observation(obstacles, position, goal, include_agent)[None]
        logits = apply_fn(params, obs, position[None].astype(jnp.int32)).logits[0]
        return jnp.argmax(logits[:8])

    return policy


def _bucket(n: int, multiple: int = 8) -> int:
    return int(-(-n // multiple) * multiple)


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
) -> RolloutMetrics:
    """Full plan rollouts of a model's greedy policy on P pairs, budget 2 x BFS length.

    Pairs are processed in chunks sorted by length (each chunk's budget is bucketed to a multiple of 8,
    so few shapes compile). ``plan_once`` (default: when the model has no agent channel) runs one
    forward pass per pair and follows the resulting action map, instead of one pass per step.
    """
    plan_once = (not include_agent) if plan_once is None else plan_once
    # Per-step models pay budget x chunk forwards per chunk: small chunks keep budgets tight.
    chunk = chunk or (2048 if plan_once else 256)
    if plan_once and include_agent:
        raise ValueError("plan_once: needs a model without the agent channel (include_agent=False)")
    order = np.argsort(length, kind="stable")
    run = _rollout_fn(apply_fn, include_agent, corner_cutting, plan_once)
    steps = np.zeros(len(length), np.int32)
    reached = np.zeros(len(length), bool)
    hit = np.zeros(len(length), bool)
    for i in range(0, len(order), chunk):
        idx = order[i : i + chunk]
        pad = chunk - len(idx) if len(order) > chunk else 0
        idx_p = np.concatenate([idx, np.repeat(idx[-1:], pad)])
        budget = _bucket(2 * int(length[idx].max()))
        ro = run(
            params,
            jnp.asarray(obstacles[idx_p]),
            jnp.asarray(start[idx_p], jnp.int32),
            jnp.asarray(goal[idx_p], jnp.int32),
            jnp.zeros(budget),
        )
        n = len(idx)
        steps[idx] = np.asarray(ro.steps)[:n]
        reached[idx] = np.asarray(ro.reached)[:n]
        hit[idx] = np.asarray(ro.hit)[:n]
    ro = Rollout(None, None, steps, reached, hit)
    return score_rollouts(ro, length)


@functools.lru_cache(maxsize=32)
def _rollout_fn(apply_fn: Callable, include_agent: bool, corner_cutting: bool, plan_once: bool):
    """The jitted batched rollout (cached: one compile per model, budget and chunk shape)."""

    @fast_vi.plan_jit
    def run_agent(params, obs_b, start_b, goal_b, budget_arr):
        budget = budget_arr.shape[0]
        pol = model_policy(apply_fn, params, include_agent)
        return jax.vmap(lambda o, s, g: rollout(pol, o, s, g, budget, corner_cutting))(
            obs_b, start_b, goal_b
        )

    @fast_vi.plan_jit
    def run_planned(params, obs_b, start_b, goal_b, budget_arr):
        budget = budget_arr.shape[0]
        x = jax.vmap(lambda o, g: observation(o, g, g, False))(obs_b, goal_b)
        out = apply_fn(params, x, goal_b)
        maps = jnp.argmax(out.policy_logits[..., :8], axis=-1)
        return jax.vmap(lambda m, o, s, g: rollout(map_policy(m), o, s, g, budget, corner_cutting))(
            maps, obs_b, start_b, goal_b
        )

    return run_planned if plan_once else run_agent


# --- a model on a dataset --------------------------------------------------------------------------


def evaluate(params, model_config, ds: Dataset, corner_cutting: bool = True, pairs=None) -> dict:
    """A trained model on a dataset: rollout success (strict, loose, by length, length ratio) of
    ``ds``'s pairs (or the subset ``pairs``) and per-state accuracy on their samples; a flat dict."""
    apply = models.apply_fn(model_config)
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
