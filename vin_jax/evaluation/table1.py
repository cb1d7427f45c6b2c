"""Table 1's scoring (:mod:`experiments.vin_table1`): :func:`score` (the original
test_network.m's success and trajectory difference, and our strict BFS success) of the rollouts of
:func:`evaluate_test` on the original test files (:mod:`vin_jax.data.original`)."""

from __future__ import annotations

import numpy as np

from vin_jax import models
from vin_jax.core import engine
from vin_jax.data import original as od
from vin_jax.data.datasets import Dataset
from vin_jax.evaluation import metrics, outcomes
from vin_jax.evaluation import rollout as evaluation


def score(steps, reached, demo_length, bfs_length) -> dict:
    """Table 1's metrics from rollout outcomes; see the module docstring.

    Args:
      steps: int[N], primitive moves taken.
      reached: bool[N], the rollout reached its goal.
      demo_length: int[N], each instance's demonstration length.
      bfs_length: int[N], each instance's BFS length.

    Returns:
      dict: ``instances``, ``success`` (:func:`vin_jax.evaluation.metrics.demo_success`),
      ``traj_diff`` and ``traj_diff_bfs`` (mean moves over the demonstration's and the BFS length,
      over successes), ``strict_success`` and ``budget`` (a description, str).
    """
    steps, reached = np.asarray(steps), np.asarray(reached, bool)
    demo, short = np.asarray(demo_length), np.asarray(bfs_length)
    success = metrics.demo_success(reached, steps, demo)
    strict = metrics.strict(reached, steps, short)

    def mean(x):
        return float(x.mean()) if x.size else float("nan")

    return {
        "instances": int(steps.size),
        "success": mean(success),
        "traj_diff": mean((steps - demo)[success]),
        "traj_diff_bfs": mean((steps - short)[success]),
        "strict_success": mean(strict),
        "budget": "2 * (demo_length + 1) - 1 moves",
    }


def evaluate_test(apply_fn, params, include_agent: bool, test: od.TestSet, idx=None) -> dict:
    """Greedy rollouts of a model on the test instances, scored by :func:`score`.

    One plan per instance without the agent channel (vin_jax.evaluation), else per-step rollouts
    with early exit. With the agent channel a rollout ends at the goal, at a blocked move, after
    ``2 * demo + 1`` moves, or when it revisits a cell
    (:attr:`vin_jax.core.engine.Executor.early_exit`: the policy is a deterministic function of
    (map, cell, goal), so a revisit is a cycle that never reaches the goal, the outcome of running
    out the budget, found much sooner), and a chunk stops once all its rollouts are over. This
    makes the per-step CNN affordable; the VIN uses one plan per instance instead.

    Args:
      apply_fn: the model's ``apply_fn(params, obs float32[B, H, W, C], pos int32[B, 2])``.
      params: the model's parameters.
      include_agent: whether the model's observation has the agent channel.
      test: the original test set (:class:`vin_jax.data.original.TestSet`).
      idx: int[N], the instances to run; None (default): all.

    Returns:
      dict: the keys of :func:`score` and ``hit_rate``.
    """
    idx = np.arange(test.num_instances) if idx is None else np.asarray(idx)
    get = lambda x: np.asarray(x)[idx]  # noqa: E731
    demo, obstacles, start, goal = (
        get(x) for x in (test.demo_length, test.obstacles, test.start, test.goal)
    )
    if include_agent:
        tr = outcomes.model_outcomes(
            apply_fn,
            params,
            True,
            obstacles,
            start,
            goal,
            2 * demo + 1,
            executor=engine.Executor(early_exit=True),
            chunk=64,
            per_pair_budget=True,
        )
        steps, reached, hit = tr.steps, tr.reached, tr.hit
    else:
        m = evaluation.evaluate_rollouts(
            apply_fn,
            params,
            False,
            obstacles,
            start,
            goal,
            get(test.bfs_length),
            corner_cutting=True,
            chunk=256,
            budget=2 * demo + 1,  # Table 1's success needs at most 2 * demo + 1 moves
        )
        steps, reached, hit = m.steps, m.reached, m.hit
    out = score(steps, reached, demo, get(test.bfs_length))
    out["hit_rate"] = float(np.mean(hit))
    return out


def evaluate(
    params, model_config, test: od.TestSet, test_ds: Dataset | None, idx=None, state_idx=None
) -> dict:
    """Rollout metrics on ``idx`` and, with ``test_ds``, per-state accuracy and prediction loss.

    The paper's "prediction loss": cross-entropy to the demonstrated move.

    Args:
      params: the model's parameters.
      model_config: its model config.
      test: the original test set (:class:`vin_jax.data.original.TestSet`).
      test_ds: the test set's states as a :class:`vin_jax.data.datasets.Dataset`; None: no
        per-state figures.
      idx: int[N], the instances to roll out; None (default): all.
      state_idx: int[M], the pairs of ``test_ds`` whose states are scored; None (default): ``idx``.

    Returns:
      dict: the keys of :func:`evaluate_test`; with ``test_ds`` also ``label_accuracy``,
      ``optimal_accuracy``, ``test_loss`` and ``state_instances``.
    """
    apply = models.make(model_config).apply
    out = evaluate_test(apply, params, model_config.include_agent, test, idx)
    if test_ds is not None:
        sel = idx if state_idx is None else state_idx
        out.update(evaluation.state_accuracy(params, model_config, test_ds, sel, chunk=512))
        out["state_instances"] = test.num_instances if sel is None else len(sel)
    return out
