"""Train small, test large: planners trained on maps of at most ``train_size`` cells a side, tested
on larger random-obstacle maps and on structured map families (issue: planning beyond the
training horizon).

    python -m experiments.beyond_horizon                        # quick preset (minutes on a CPU)
    python -m experiments.beyond_horizon --preset paper         # 32x32 training, tests to 100x100
    python -m experiments.beyond_horizon --preset tiny          # seconds: every step on 8x8 maps (a plumbing check; too small to learn)
    python -m experiments.beyond_horizon --planners mvprop --epochs 3 --test-sizes 32 64 100
    python -m experiments.beyond_horizon --preset gated         # the gated planner (issue 28)

Each planner (``mvprop``, ``gated``, ``vin``) imitates the BFS expert on a mix of random-obstacle
maps and the map families at ``train_size``, with curves on a validation split, and is then scored
once on held-out larger maps and families and by the horizon diagnostic
(:mod:`vin_jax.pipelines.beyond_horizon` says how). Writes under ``runs/beyond_horizon/<preset>/``:
a run folder per planner, ``results.json``, ``summary.md`` and a horizon PNG per planner.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import vin_jax
from experiments import cli
from vin_jax.pipelines import beyond_horizon
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)

PLANNERS, SOURCES, FAMILY_NAMES = (
    beyond_horizon.PLANNERS,
    beyond_horizon.SOURCES,
    beyond_horizon.FAMILY_NAMES,
)
BeyondHorizonExperiment = beyond_horizon.BeyondHorizonConfig


PRESETS = {
    # About 10 minutes on 2 CPU cores: 16x16 training, tests up to 48x48.
    "quick": BeyondHorizonExperiment(
        planners=("mvprop",),
        train_size=16,
        maps=400,
        val_maps=40,
        pairs=5,
        test_sizes=(16, 32, 48),
        test_maps=100,
        family_test_size=16,
        horizon_size=48,
        horizon_maps=16,
        epochs=3,
        eval_pairs=100,
    ),
    "paper": BeyondHorizonExperiment(),
    # Issue 28: the gated planner on the paper preset's data (its long-path tests:
    # experiments.long_horizon).
    "gated": BeyondHorizonExperiment(
        planners=("gated",), pretrained=(), test_sizes=(20, 32, 64), epochs=4
    ),
    # Seconds: every step of run() on 8x8 training maps.
    "tiny": BeyondHorizonExperiment(
        train_size=8,
        maps=6,
        val_maps=3,
        pairs=2,
        test_sizes=(8, 12),
        test_maps=4,
        test_families=("maze",),
        family_test_size=8,
        horizon_size=12,
        horizon_maps=2,
        epochs=1,
        batch_size=4,
        mvprop_l_h=4,
        vin_l_h=4,
        eval_pairs=3,
    ),
}


def run(
    exp: BeyondHorizonExperiment, out_dir: Path, resume: bool = False, command: str = ""
) -> dict:
    """Train and score every planner (:mod:`vin_jax.pipelines.beyond_horizon`)."""
    results = beyond_horizon.train_and_evaluate(exp, out_dir, resume, command)
    print(beyond_horizon.summary_markdown(results))
    return results


def parse_args(argv: list[str] | None = None) -> tuple[BeyondHorizonExperiment, Path, bool]:
    return cli.parse_experiment(
        BeyondHorizonExperiment,
        PRESETS,
        argv,
        name="beyond_horizon",
        description=__doc__,
        choices={
            "planners": PLANNERS,
            "pretrained": tuple(vin_jax.pretrained.names()),
            "train_sources": SOURCES,
            "test_families": FAMILY_NAMES,
            "loss": training_config.LOSSES,
        },
    )


main = cli.experiment_main("experiments.beyond_horizon", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
