"""A trained model's greedy rollouts on the one rollout engine (:mod:`vin_jax.core.engine`): its
policy (:func:`greedy_policy`), its rollouts jitted with their static arguments named
(:func:`model_rollouts`) and many pairs scored in chunks sorted by budget (:func:`model_outcomes`)."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.engine import (
    MOVES_ONLY,
    BatchPolicy,
    Executor,
    Trace,
    batched_rollout,
    bucket_budget,
)
from vin_jax.domains.gridworld import observation
from vin_jax.models import plan_jit


def greedy_policy(apply_fn: Callable, params, include_agent: bool, num_actions: int) -> BatchPolicy:
    """The greedy policy of a model over its first ``num_actions`` logits, a whole batch per call.

    Args:
      apply_fn: ``apply_fn(params, obs float32[B, H, W, C], position int32[B, 2])``, returning an
        output with ``.logits`` float32[B, A].
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.
      num_actions: int, the logits read (the executor's actions), at most A.

    Returns:
      A :data:`vin_jax.core.engine.BatchPolicy`: ``(obstacles bool[B, H, W], positions
      int32[B, 2], goals int32[B, 2]) -> int32[B]``.
    """

    def policy(obstacles, positions, goals):
        obs = jax.vmap(lambda o, p, g: observation(o, p, g, include_agent))(
            obstacles, positions, goals
        )
        logits = apply_fn(params, obs, positions.astype(jnp.int32)).logits
        return jnp.argmax(logits[..., :num_actions], axis=-1)

    return policy


def _plan_policy(action_maps: jax.Array) -> BatchPolicy:
    """The policy that reads each rollout's int32[H, W] action map (``action_maps`` [B, H, W])."""

    def policy(obstacles, positions, goals):
        b = jnp.arange(action_maps.shape[0])
        return action_maps[b, positions[:, 0], positions[:, 1]]

    return policy


@functools.partial(
    plan_jit,
    static_argnames=("apply_fn", "include_agent", "plan_once", "executor", "max_steps"),
)
def model_rollouts(
    params,
    obstacles: jax.Array,
    start: jax.Array,
    goal: jax.Array,
    budget: jax.Array | None = None,
    *,
    apply_fn: Callable,
    include_agent: bool,
    plan_once: bool,
    executor: Executor,
    max_steps: int,
) -> Trace:
    """Jitted: B greedy rollouts of a model (it compiles once per static argument and shape).

    Args:
      params: the model's parameters. obstacles: bool[B, H, W]. start, goal: int32[B, 2].
      budget: int32[B] or None (see :func:`batched_rollout`).
      apply_fn: static, see :func:`greedy_policy`.
      include_agent: static; whether the model's observation has the agent channel.
      plan_once: static; one forward pass per rollout, then follow its action map (needs
        ``include_agent=False``; reads ``.policy_logits`` [B, H, W, A]); else one pass per step.
      executor: static; the policy's actions are the executor's first ``num_actions`` logits.
      max_steps: static; the scan's length.

    Returns:
      A :class:`vin_jax.core.engine.Trace` with leading axis B (``positions``
      int32[B, max_steps + 1, 2]).
    """
    if plan_once:
        if include_agent:
            raise ValueError("plan_once: needs a model without the agent channel")
        x = jax.vmap(lambda o, g: observation(o, g, g, False))(obstacles, goal)
        logits = apply_fn(params, x, goal).policy_logits[..., : executor.num_actions]
        policy = _plan_policy(jnp.argmax(logits, axis=-1))
    else:
        policy = greedy_policy(apply_fn, params, include_agent, executor.num_actions)
    return batched_rollout(policy, obstacles, start, goal, max_steps, executor, None, budget)


_SCALARS = {
    "steps": np.int32,
    "decisions": np.int32,
    "option_choices": np.int32,
    "capped": np.int32,
    "reached": np.bool_,
    "hit": np.bool_,
    "strayed": np.bool_,
    "stuck": np.bool_,
    "cycled": np.bool_,
}


def check_pairs(
    obstacles: np.ndarray, start: np.ndarray, goal: np.ndarray, steps: np.ndarray, name: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate N (map, start, goal, step count) rows for evaluation.

    A ValueError names the argument and the first bad row.

    Args:
      obstacles: bool[N, H, W].
      start, goal: int[N, 2], on the grid and off the obstacles.
      steps: int[N] in [1, 2 * H * W] (a BFS length is below H * W; an unreachable pair's
        sentinel is refused before it becomes a step budget).
      name: the name of ``steps`` in the error messages (e.g. ``"budget"``).

    Returns:
      ``(obstacles, start, goal, steps)`` as NumPy arrays.
    """
    obstacles, start, goal, steps = (np.asarray(x) for x in (obstacles, start, goal, steps))
    if obstacles.ndim != 3 or obstacles.dtype != np.bool_:
        raise ValueError(
            f"obstacles: expected bool[N, H, W], got {obstacles.dtype}{obstacles.shape}"
        )
    n, h, w = obstacles.shape
    for arg, a in (("start", start), ("goal", goal)):
        if a.shape != (n, 2) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{arg}: expected int[{n}, 2], got {a.dtype}{a.shape}")
        off = ~((a[:, 0] >= 0) & (a[:, 0] < h) & (a[:, 1] >= 0) & (a[:, 1] < w))
        if off.any():
            i = int(np.argmax(off))
            raise ValueError(f"{arg}: row {i} is {tuple(a[i].tolist())}, off the {h}x{w} grid")
        on = obstacles[np.arange(n), a[:, 0], a[:, 1]]
        if on.any():
            i = int(np.argmax(on))
            raise ValueError(f"{arg}: row {i} is {tuple(a[i].tolist())}, on an obstacle")
    if steps.shape != (n,) or not np.issubdtype(steps.dtype, np.integer):
        raise ValueError(f"{name}: expected int[{n}], got {steps.dtype}{steps.shape}")
    bad = (steps < 1) | (steps > 2 * h * w)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"{name}: row {i} is {int(steps[i])}; expected 1 to {2 * h * w} (an unreachable pair, "
            f"or a start at its goal, cannot be evaluated)"
        )
    return obstacles, start, goal, steps


def model_outcomes(
    apply_fn: Callable,
    params,
    include_agent: bool,
    obstacles: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    budget: np.ndarray,
    *,
    executor: Executor = MOVES_ONLY,
    plan_once: bool | None = None,
    chunk: int = 2048,
    per_pair_budget: bool = False,
) -> Trace:
    """A model's greedy rollouts on N pairs, in chunks of pairs sorted by ``budget``.

    Each chunk runs :func:`model_rollouts` with the static budget ``bucket_budget(max budget in
    the chunk)`` (few compiled shapes).

    Args:
      apply_fn: the model's ``apply_fn(params, obs, position)`` (see :func:`greedy_policy`).
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.
      obstacles: bool[N, H, W].
      start, goal: int[N, 2] (checked by :func:`check_pairs`).
      budget: int[N], each pair's step budget.
      executor: the :class:`vin_jax.core.engine.Executor` of the model's actions.
      plan_once: one forward pass per pair, then follow its action map; None (default): when the
        model has no agent channel.
      chunk: int, pairs per jitted call (with more than ``chunk`` pairs, the last chunk is
        padded to ``chunk``).
      per_pair_budget: also stop each rollout after its own ``budget[i]`` steps (else every pair
        of a chunk gets the chunk's static budget); with it and ``executor.early_exit`` every
        chunk gets the static budget of the longest pair (one compile).

    Returns:
      A :class:`vin_jax.core.engine.Trace` of NumPy arrays [N], its per-step fields None.
    """
    plan_once = (not include_agent) if plan_once is None else plan_once
    if plan_once and include_agent:
        raise ValueError("plan_once: needs a model without the agent channel (include_agent=False)")
    obstacles, start, goal, budget = check_pairs(obstacles, start, goal, budget, "budget")
    n = len(budget)
    order = np.argsort(budget, kind="stable")
    out = {k: np.zeros(n, d) for k, d in _SCALARS.items()}
    # Per-pair budgets end the rollouts and early exit skips a chunk's steps once they are over,
    # so then one static budget (one compile) serves every chunk at little cost.
    one_budget = per_pair_budget and executor.early_exit
    for i in range(0, n, chunk):
        idx = order[i : i + chunk]
        pad = chunk - len(idx) if n > chunk else 0
        idx_p = np.concatenate([idx, np.repeat(idx[-1:], pad)])
        tr = model_rollouts(
            params,
            jnp.asarray(obstacles[idx_p]),
            jnp.asarray(start[idx_p], jnp.int32),
            jnp.asarray(goal[idx_p], jnp.int32),
            jnp.asarray(budget[idx_p], jnp.int32) if per_pair_budget else None,
            apply_fn=apply_fn,
            include_agent=include_agent,
            plan_once=plan_once,
            executor=executor,
            max_steps=bucket_budget(int(budget[order[-1]] if one_budget else budget[idx].max())),
        )
        for k in out:
            out[k][idx] = np.asarray(getattr(tr, k))[: len(idx)]
    return Trace(None, None, None, None, **out)


__all__ = ["check_pairs", "greedy_policy", "model_outcomes", "model_rollouts"]
