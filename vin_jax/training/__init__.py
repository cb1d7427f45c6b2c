"""Supervised imitation of the expert: the config, losses, batching, checkpoints, sharding and the
one training loop every planner trains through."""

from vin_jax.training.config import TrainConfig
from vin_jax.training.loop import (
    TrainResult,
    TrainState,
    fit,
    make_optimizer,
    make_run_config,
    make_train_step,
    make_update,
    train,
)

__all__ = [
    "TrainConfig",
    "TrainResult",
    "TrainState",
    "fit",
    "make_optimizer",
    "make_run_config",
    "make_train_step",
    "make_update",
    "train",
]
