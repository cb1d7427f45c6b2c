"""The divergence guard of the training loop: a non-finite loss, or one far above its running
level, stops the run naming the step, the newest good checkpoint and what to do."""

from __future__ import annotations

import jax
import numpy as np

CHECK_EVERY = 8  # steps between two divergence checks (each check waits for the device)
DIVERGENCE_FACTOR = 1e3  # a loss this many times its running level (EMA, at least 1) diverged


class DivergenceGuard:
    """Stops a run within ``CHECK_EVERY`` steps of a non-finite loss or of a loss
    ``DIVERGENCE_FACTOR`` times its running level (an exponential moving average of the step
    losses, seeded by the last finished epoch's mean on resume), naming the step and the newest
    good checkpoint."""

    def __init__(self, level: float | None):
        self.level = level
        self.checked = 0  # losses of the current epoch already checked

    def check(self, losses: list, epoch: int, steps_per_epoch: int, manager, name: str) -> None:
        """Check the epoch's step losses not yet checked; :func:`stop` the run on a diverged one.

        Args:
          losses: the epoch's step losses so far, device arrays (scalars or [k] per step); those
            before the last call's length are skipped.
          epoch: the epoch (0-based).
          steps_per_epoch: the steps of an epoch (to name the global step).
          manager: the run's :class:`vin_jax.training.checkpoints.Manager`, or None without a run
            folder.
          name: the run's name in the message.

        Raises:
          FloatingPointError: a non-finite loss or one over ``DIVERGENCE_FACTOR`` times its level.
        """
        new = np.asarray(jax.device_get(losses[self.checked :]), np.float64)
        new = new.reshape(len(new), -1)
        for j, row in enumerate(new):
            step = epoch * steps_per_epoch + self.checked + j + 1
            if not np.isfinite(row).all():
                stop(f"non-finite loss at step {step}", epoch, manager, name)
            value = float(row.max())
            if self.level is not None and value > DIVERGENCE_FACTOR * max(self.level, 1.0):
                stop(
                    f"diverged at step {step}: loss {value:.3g} is over {DIVERGENCE_FACTOR:g} "
                    f"times its running level {self.level:.3g} (lower the learning rate)",
                    epoch,
                    manager,
                    name,
                )
            self.level = value if self.level is None else 0.9 * self.level + 0.1 * value
        self.checked = len(losses)


def stop(what: str, epoch: int, manager, name: str):
    """Raise FloatingPointError saying what happened and where the newest good checkpoint is.

    It also says what to do. The run folder records the divergence (so it accepts a lower
    learning rate).

    Args:
      what: what happened (e.g. ``"non-finite loss at step 12"``).
      epoch: the epoch it happened in (0-based).
      manager: the run's :class:`vin_jax.training.checkpoints.Manager`, or None without a run
        folder.
      name: the run's name in the message.

    Raises:
      FloatingPointError: always.
    """
    advice = "lower the learning rate and run again"
    if manager is None:
        where = "none (no run_dir)"
    else:
        record = manager.record_divergence(f"{name}: {what}", epoch + 1)
        last = manager.latest_epoch()
        where = (
            f"none yet in {manager.directory}"
            if last is None
            else f"epoch {last} ({manager.directory / str(last)})"
        )
        advice += f" in the same folder: it starts over (the divergence is recorded in {record})"
    raise FloatingPointError(
        f"{name}: {what} (epoch {epoch + 1}); last good checkpoint: {where}; {advice}"
    )


__all__ = ["CHECK_EVERY", "DIVERGENCE_FACTOR", "DivergenceGuard", "stop"]
