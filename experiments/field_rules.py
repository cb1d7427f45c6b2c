"""A learned long-horizon planner for the grid benchmarks' rules: octile costs, no corner
cutting (issue 39).

    python -m experiments.field_rules                          # quick preset (minutes on a CPU)
    python -m experiments.field_rules --preset paper --ship gated32_octile
    python -m experiments.field_rules --preset tiny            # seconds: every step on 8x8 maps (a plumbing check; too small to learn)

Fine-tunes a shipped gated propagation planner (``--init``, default ``gated32``) to the rule
``--corner-cutting/--move-cost`` on maps of at most 32x32 labelled by the exact shortest-path
expert, keeps the better of the start and the fine-tuned parameters on a validation split, and
scores it once on held-out larger maps and the map families, with the wall certificate under the
rule (:mod:`vin_jax.pipelines.field_rules`). Writes ``runs/field_rules/<preset>/``: the run
folder ``gated``, ``results.json`` and ``summary.md``; ``--ship NAME`` also writes the planner
into ``vin_jax.pretrained``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from experiments import cli
from vin_jax.pipelines import beyond_horizon, field_rules
from vin_jax.training import config as training_config

FieldRulesExperiment = field_rules.FieldRulesConfig

PRESETS = {
    # A few minutes on 2 CPU cores.
    "quick": FieldRulesExperiment(
        maps=100,
        val_maps=20,
        pairs=4,
        test_sizes=(64,),
        test_maps=50,
        family_test_size=32,
        epochs=1,
    ),  # fmt: skip
    # The shipped gated32_octile.
    "paper": FieldRulesExperiment(),
    # Seconds: every step of run() on 8x8 training maps.
    "tiny": FieldRulesExperiment(
        train_size=8,
        maps=6,
        val_maps=3,
        pairs=2,
        test_sizes=(12,),
        test_maps=4,
        test_families=("maze",),
        family_test_size=8,
        epochs=1,
        batch_size=4,
    ),  # fmt: skip
}


def run(exp: FieldRulesExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Fine-tune, choose, score and ship (:mod:`vin_jax.pipelines.field_rules`)."""
    results = field_rules.train_and_evaluate(exp, out_dir, resume, command)
    print(field_rules.summary_markdown(results))
    return results


def parse_args(argv: list[str] | None = None) -> tuple[FieldRulesExperiment, Path, bool]:
    return cli.parse_experiment(
        FieldRulesExperiment,
        PRESETS,
        argv,
        name="field_rules",
        description=__doc__,
        choices={
            "train_sources": beyond_horizon.SOURCES,
            "test_families": beyond_horizon.FAMILY_NAMES,
            "loss": training_config.LOSSES,
            "move_cost": ("unit", "octile"),
            "frozen": field_rules.FROZEN_GROUPS,
        },
    )


main = cli.experiment_main("experiments.field_rules", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
