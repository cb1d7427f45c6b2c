"""Temporally extended actions at scale: the induced rooms hierarchy on rooms worlds of any size.

    python -m experiments.rooms                      # quick preset (tens of minutes, 2-core CPU)
    python -m experiments.rooms --preset paper       # more maps, pairs and epochs
    python -m experiments.rooms --preset tiny        # seconds: every step on 3x3-cell rooms (a plumbing check; too small to learn)

Trains one sub-controller VIN on room windows of small rooms worlds and evaluates the hierarchy
that plans over the options induced from each map, beside the shipped flat planners
(:mod:`vin_jax.pipelines.rooms` says how). Writes ``runs/rooms/<preset>/``: ``sub/`` (the training run: config, metrics, checkpoints),
``results.json``, ``summary.md`` and ``plan_8x8.png`` (a hierarchical plan with its option
boundaries and early terminations on the largest map).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from experiments import cli
from vin_jax.pipelines import rooms

log = logging.getLogger(__name__)

RoomsExperiment = rooms.RoomsHierarchyConfig


PRESETS = {
    "quick": RoomsExperiment(),
    "paper": RoomsExperiment(
        train_maps=200, four_rooms_maps=200, sub_l_h=64, sub_epochs=10, eval_pairs=1000
    ),
    "tiny": RoomsExperiment(
        room_size=3,
        train_rooms=(2,),
        train_maps=2,
        four_rooms_maps=2,
        goals_per_map=1,
        door_slots=3,
        sub_l_h=4,
        sub_epochs=1,
        sub_batch_size=8,
        option_cap=16,
        four_rooms_pairs=4,
        val_pairs=2,
        eval_rooms=(2,),  # the four-rooms options' shape: one compile serves both
        eval_doors=3,
        eval_pairs=3,
        flat=("vin20_2ch",),
    ),
}


def run(exp: RoomsExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Train and evaluate (:func:`vin_jax.pipelines.rooms.train_and_evaluate`)."""
    results = rooms.train_and_evaluate(exp, out_dir, resume, command)
    print(rooms.summary_markdown(results))
    return results


def parse_args(argv: list[str] | None = None) -> tuple[RoomsExperiment, Path, bool]:
    return cli.parse_experiment(RoomsExperiment, PRESETS, argv, name="rooms", description=__doc__)


main = cli.experiment_main("experiments.rooms", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
