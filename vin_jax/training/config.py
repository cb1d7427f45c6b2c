"""The static training configuration: optimiser, schedule, batch, epochs, loss, curriculum, seed."""

from __future__ import annotations

import dataclasses

OPTIMIZERS = ("adam", "rmsprop")
SCHEDULES = ("constant", "cosine")
LOSSES = ("label", "optimal_set", "prefer_options")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static training configuration.

    Attributes:
      optimizer: "adam" or "rmsprop".
      learning_rate: peak learning rate.
      schedule: "constant" or "cosine" (cosine decay to 0 over the run).
      batch_size: samples per step (pairs per step in path mode); divisible by the device count.
      epochs: passes over the training set.
      loss: "label" (cross-entropy to the expert's label) or "optimal_set" (minus the log of the
        probability mass on the whole optimal-action set) or "prefer_options" (the same on the
        optimal options where one exists: an options planner that uses its options).
      curriculum: grow the distance-to-goal of the training states over the run (section 2.8).
      seed: the only source of randomness (init, shuffling).
      eval_pairs: test pairs rolled out after each epoch for the learning curve (0: none).
      grad_clip: global-norm gradient clipping (None: off).
      epoch_samples: samples (pairs in path mode) per epoch; None: one pass over the training
        set. Epochs then walk through one stream of shuffled passes (consecutive epochs see
        different samples), so large sets get checkpoints and learning-curve points more often.
        Not used with the curriculum, which draws each batch from the allowed distances.
    """

    optimizer: str = "adam"
    learning_rate: float = 3e-3
    schedule: str = "cosine"
    batch_size: int = 128
    epochs: int = 10
    loss: str = "label"
    curriculum: bool = False
    seed: int = 0
    eval_pairs: int = 1000
    grad_clip: float | None = 1.0
    epoch_samples: int | None = None

    def __post_init__(self):
        for name, allowed in (
            ("optimizer", OPTIMIZERS),
            ("schedule", SCHEDULES),
            ("loss", LOSSES),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}: expected one of {allowed}, got {getattr(self, name)!r}")
        for name in ("batch_size", "epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate!r}")
        if self.eval_pairs < 0:
            raise ValueError(f"eval_pairs: expected >= 0, got {self.eval_pairs!r}")
        e = self.epoch_samples
        if e is not None and (isinstance(e, bool) or not isinstance(e, int) or e < 1):
            raise ValueError(f"epoch_samples: expected an int >= 1 or None, got {e!r}")
