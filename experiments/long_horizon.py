"""Plan at any length (issue 28): trained max-propagation planners scored on perfect mazes with
paths of hundreds to thousands of moves, large random-obstacle maps and the 32x32 map families,
with the horizon diagnostic to distance 1000+.

    python -m experiments.long_horizon --preset full --runs runs/beyond_horizon/gated/gated
    python -m experiments.long_horizon --preset tiny --runs RUN_DIR             # seconds

Every planner is scored once by full rollouts on held-out maps (:mod:`vin_jax.pipelines.long_horizon`
says which and how). Writes ``results.json``, ``summary.md`` and one horizon PNG per planner under
``runs/long_horizon/<preset>/``.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from experiments import cli
from vin_jax import pretrained
from vin_jax.pipelines import long_horizon

log = logging.getLogger(__name__)

FAMILY_NAMES, VARIANTS = long_horizon.FAMILY_NAMES, long_horizon.VARIANTS
LongHorizonExperiment = long_horizon.LongHorizonConfig


PRESETS = {
    "full": LongHorizonExperiment(),
    # Minutes: the maze sizes up to 101, fewer maps.
    "quick": LongHorizonExperiment(
        maze_sizes=(33, 65, 101),
        maze_maps=(20, 40, 40),
        random_maps=50,
        paper_maps=500,
        family_maps=50,
        horizon_size=101,
        horizon_maps=4,
    ),
    # Seconds: every step of run() on small maps.
    "tiny": LongHorizonExperiment(
        maze_sizes=(9, 15),
        maze_maps=(3, 3),
        random_size=12,
        random_maps=3,
        family_size=12,
        family_maps=2,
        paper_maps=2,
        paper_train_maps=3,
        horizon_size=15,
        horizon_maps=2,
        pictures=False,
    ),
}


def run(exp: LongHorizonExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Score every planner (:func:`vin_jax.pipelines.long_horizon.train_and_evaluate`)."""
    results = long_horizon.train_and_evaluate(exp, out_dir, command)
    print(long_horizon.summary_markdown(results))
    return results


def parse_args(argv: list[str] | None = None) -> tuple[LongHorizonExperiment, Path, bool]:
    return cli.parse_experiment(
        LongHorizonExperiment,
        PRESETS,
        argv,
        name="long_horizon",
        description=__doc__,
        choices={"pretrained": tuple(pretrained.names()), "variants": VARIANTS},
    )


main = cli.experiment_main("experiments.long_horizon", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
