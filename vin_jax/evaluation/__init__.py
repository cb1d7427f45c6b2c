"""Evaluation by full plan rollouts (paper section 2.8): the rollout engine
(:mod:`vin_jax.core.engine`), the paper's success metrics
(:mod:`vin_jax.evaluation.metrics`) and a trained model scored on a
dataset."""

from vin_jax.core import engine
from vin_jax.core.engine import Executor, Trace, bucket_budget
from vin_jax.evaluation import metrics
from vin_jax.evaluation.rollout import (
    RolloutMetrics,
    evaluate,
    evaluate_rollouts,
    length_bins,
    map_policy,
    model_policy,
    score_rollouts,
    state_accuracy,
    summarize,
)

__all__ = [
    "Executor",
    "RolloutMetrics",
    "Trace",
    "bucket_budget",
    "engine",
    "evaluate",
    "evaluate_rollouts",
    "length_bins",
    "map_policy",
    "metrics",
    "model_policy",
    "score_rollouts",
    "state_accuracy",
    "summarize",
]
