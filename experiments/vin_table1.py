"""The VIN paper's Table 1 (Tamar et al. 2016) on its original grid-world data.

    python -m experiments.vin_table1                       # quick preset (a few minutes on a CPU)
    python -m experiments.vin_table1 --preset paper        # 8/16/28, VIN and the two CNNs
    python -m experiments.vin_table1 --preset tiny         # about a minute: every step on 8x8 (a plumbing check; too small to learn)
    python -m experiments.vin_table1 --preset paper --sizes 28 --models vin --resume

Trains the VIN, the report's tied-weight CNN and the VIN paper's reactive CNN on the original
training files (8, 16; 28x28 from tiles, a generator or block maps: ``--source-28``) and scores
them on the original test files: :mod:`vin_jax.pipelines.table1` says how each is built.

Metrics (as the original ``test_network.m`` computes them): a greedy rollout from the path's first
cell; success = reaching the goal within ``2 * (demo_length + 1) - 1`` moves (a move into an
obstacle left the agent in place there, so a deterministic policy that hits one never arrives: we
stop it and count a failure); trajectory difference = moves taken - demonstrated moves, over the
successes. Ours besides: ``strict`` = reaching the goal in exactly the unit-cost BFS distance.

Writes ``runs/vin_table1/<preset>/``: one folder per model and size (config, metrics, checkpoints),
``results.json`` (merged across invocations) and ``summary.md``.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from experiments import cli
from vin_jax.models import vin
from vin_jax.pipelines import table1
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)

SIZES, MODELS = table1.SIZES, table1.MODELS
SOURCES_28, SUPERVISIONS_28 = table1.SOURCES_28, table1.SUPERVISIONS_28
PAPER_SUCCESS = table1.PAPER_SUCCESS
Table1Experiment = table1.Table1Config
model_configs, splits, training_data = table1.model_configs, table1.splits, table1.training_data
summary_markdown = table1.summary_markdown


PRESETS = {
    "quick": Table1Experiment(
        sizes=(8, 16, 28),
        l_h=32,
        vin_epochs=(3, 2, 2),
        batch_size=32,
        cnn_channels=16,
        cnn_epochs=(1, 1, 1),
        cnn_max_samples=(1500, 600, 200),
        cnn_eval_pairs=50,
        reactive_epochs=(2, 2, 1),
        reactive_max_samples=(3000, 1500, 500),
        gen_maps=200,
        eval_pairs=100,
        val_maps=40,
    ),
    "paper": Table1Experiment(),
    # Seconds on a CPU: the three models on the 8x8 files, every step of run() (the tests run it).
    "tiny": Table1Experiment(
        sizes=(8,),
        l_h=8,
        vin_epochs=(1, 1, 1),
        batch_size=128,
        cnn_channels=4,
        cnn_mlp_hidden=16,
        cnn_epochs=(1, 1, 1),
        cnn_max_samples=(200, 200, 200),
        cnn_eval_pairs=100,  # as final_instances: one compiled rollout
        cnn_state_instances=20,
        reactive_epochs=(1, 1, 1),
        reactive_max_samples=(400, 400, 400),
        gen_maps=4,
        eval_pairs=100,
        final_instances=100,
        val_maps=16,  # about 115 demonstrated paths: eval_pairs of them per epoch
    ),
}


def run(exp: Table1Experiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Train and evaluate every (model, size) (:func:`vin_jax.pipelines.table1.train_and_evaluate`)."""
    results = table1.train_and_evaluate(exp, out_dir, resume, command)
    print(summary_markdown(results))
    return results


def parse_args(argv: list[str] | None = None) -> tuple[Table1Experiment, Path, bool]:
    return cli.parse_experiment(
        Table1Experiment,
        PRESETS,
        argv,
        name="vin_table1",
        description=__doc__,
        choices={
            "sizes": SIZES,
            "models": MODELS,
            "head": vin.HEADS,
            "loss": training_config.LOSSES,
            "optimizer": training_config.OPTIMIZERS,
            "source_28": SOURCES_28,
            "supervision_28": SUPERVISIONS_28,
        },
    )


main = cli.experiment_main("experiments.vin_table1", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
