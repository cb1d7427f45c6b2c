"""Evaluation by full plan rollouts (paper section 2.8): the rollout engine, the paper's success
metrics and a trained model scored on a dataset."""

from vin_jax.evaluation.rollout import (
    Rollout,
    RolloutMetrics,
    evaluate,
    evaluate_rollouts,
    map_policy,
    model_policy,
    rollout,
    score_rollouts,
    state_accuracy,
    summarize,
)

__all__ = [
    "Rollout",
    "RolloutMetrics",
    "evaluate",
    "evaluate_rollouts",
    "map_policy",
    "model_policy",
    "rollout",
    "score_rollouts",
    "state_accuracy",
    "summarize",
]
