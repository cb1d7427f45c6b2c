"""The options metacontroller on random grid worlds (paper sections 2.6-2.8 and 3, Figures 9-10).

    python -m experiments.gridworld_options                    # quick preset (minutes on a CPU)
    python -m experiments.gridworld_options --preset paper     # 20x20, 5000 x 10 pairs per split
    python -m experiments.gridworld_options --preset tiny      # seconds: every step on 6x6 maps (a plumbing check; too small to learn)
    python -m experiments.gridworld_options --kernels 5x5 --k 12 --epochs 20 --sweep-k 6 12 29

A VIN with >= 24 Q channels (8 moves, 16 length-2 options: :mod:`vin_jax.options.grid_options`) imitates the
option-aware BFS expert, once per transition-kernel variant (3x3, 5x5, 3x3 dilated rate 2).
Each epoch it is scored on held-out pairs: per-state test loss and accuracy, and option-aware plan
rollouts (success = the goal within the BFS length in primitive steps, an option counting as two).
Beyond the paper, ``--sweep-k`` trains the flat 8-action VIN and the metacontroller at several K
on the same data and plots success against K.

Writes under ``runs/gridworld_options/<preset>/``: one folder per run (config, metrics,
checkpoints), ``results.json`` (with the command, date and machine), ``summary.md``, and the
pictures (Figure 9: training accuracy; Figure 10: test loss; test success; the K sweep; a plan
with its option boundaries; reward, value and kernels).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from experiments import cli
from experiments import gridworld_options_report as report
from vin_jax.models import vin
from vin_jax.options import data as option_data
from vin_jax.options import grid_options as options
from vin_jax.pipelines import options as options_pipeline
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)


OptionsExperiment = options_pipeline.OptionsConfig
VIN_INPUTS = options_pipeline.VIN_INPUTS
metacontroller = options_pipeline.metacontroller
train_config = options_pipeline.train_config


PRESETS = {
    # 7 trainings of 6 epochs; 11.5 min on 2 CPU cores shared at load 15-17, mostly compiling
    # (an epoch takes 1-2 s once compiled). The sweep reuses the 5x5 run at the default K (17).
    "quick": OptionsExperiment(
        size=12,
        max_obstacles=20,
        maps=500,
        test_maps=200,
        val_maps=100,
        pairs=5,
        l_h=64,
        epochs=6,
        batch_size=32,
        eval_pairs=300,
        sweep_k=(4, 17),
    ),
    # As the flat experiment's paper preset (20x20, 5000 x 10 pairs per split, K = 29).
    "paper": OptionsExperiment(final_pairs=10000, sweep_k=(8, 15, 29), sweep_epochs=10),
    # Seconds on a CPU: every step of run() on 6x6 maps, the K sweep included (the tests run it).
    "tiny": OptionsExperiment(
        size=6,
        max_obstacles=4,
        maps=12,
        test_maps=6,
        val_maps=4,
        pairs=2,
        kernels=("3x3", "5x5"),
        l_h=8,
        epochs=1,
        batch_size=8,
        eval_pairs=6,
        final_pairs=8,
        sweep_k=(3, 9),
        impl="reference",  # compiles faster than the fast paths
    ),
}


def run(exp: OptionsExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """:func:`vin_jax.pipelines.options.train_and_evaluate`, then the figures and ``summary.md``
    (printed)."""
    results = options_pipeline.train_and_evaluate(exp, out_dir, resume=resume, command=command)
    if exp.pictures and results["variants"]:
        report.figures(results, out_dir)
    (out_dir / "summary.md").write_text(report.summary_markdown(results))
    print(report.summary_markdown(results))
    return results


def parse_args(argv: list[str] | None = None) -> tuple[OptionsExperiment, Path, bool]:
    return cli.parse_experiment(
        OptionsExperiment,
        PRESETS,
        argv,
        name="gridworld_options",
        description=__doc__,
        choices={
            "kernels": tuple(options.KERNEL_VARIANTS),
            "sweep_kernel": tuple(options.KERNEL_VARIANTS),
            "vin_input": VIN_INPUTS,
            "optimizer": training_config.OPTIMIZERS,
            "loss": training_config.LOSSES,
            "option_states": option_data.STATES,
            "impl": vin.IMPLS,
        },
    )


main = cli.experiment_main("experiments.gridworld_options", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
