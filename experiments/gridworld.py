"""The VIN replication on random grid worlds (paper sections 2.7-2.8 and 3, Figures 5-8).

    python -m experiments.gridworld                      # quick preset (minutes on a laptop CPU)
    python -m experiments.gridworld --preset paper       # 20x20, 5000 x 10 pairs per split
    python -m experiments.gridworld --preset tiny        # seconds: every step on 6x6 maps (a plumbing check; too small to learn)
    python -m experiments.gridworld --variants vin8 --k 30 --epochs 20 --resume

Trains the paper's comparison (CNN baseline; VIN with A_bar = 8; VIN with a larger A_bar; each with and
without the curriculum), measures the per-epoch learning curves on a validation split (held-out layouts
distinct from the training and test layouts, ``--val-maps``), evaluates full plan rollouts of each final
model once on the held-out test set, evaluates VIN on larger generated maps, and writes under ``runs/gridworld/<preset>/``: one folder per variant (config, metrics,
checkpoints), ``results.json``, ``summary.md``, and the pictures (curves, observation, reward, value,
plan, kernels).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from experiments import cli
from vin_jax.evaluation import horizon
from vin_jax.models import vin
from vin_jax.pipelines import common, gridworld
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)

VARIANTS = gridworld.VARIANTS
VIN_INPUTS = gridworld.VIN_INPUTS
GridworldExperiment = gridworld.GridExperimentConfig
model_configs = gridworld.model_configs


PRESETS = {
    "quick": GridworldExperiment(
        size=12,
        max_obstacles=20,
        maps=1000,
        test_maps=300,
        val_maps=100,
        pairs=5,
        l_h=64,
        epochs=12,
        cnn_channels=64,
        cnn_epochs=3,
        cnn_max_samples=6000,
        batch_size=64,
        cnn_batch_size=64,
        cnn_eval_pairs=150,
        cnn_final_eval_pairs=500,
        eval_pairs=300,
        variants=("cnn", "vin8"),
        generalise=(16, 20),
        generalise_maps=200,
    ),
    "paper": GridworldExperiment(),
    # Seconds on a CPU: every step of run() on 6x6 maps (the tests run it end to end).
    "tiny": GridworldExperiment(
        size=6,
        max_obstacles=4,
        maps=16,
        test_maps=4,
        val_maps=4,
        pairs=2,
        l_h=8,
        epochs=2,
        cnn_channels=4,
        cnn_mlp_hidden=16,
        cnn_epochs=1,
        cnn_max_samples=40,
        batch_size=8,
        cnn_batch_size=8,
        cnn_eval_pairs=4,
        cnn_final_eval_pairs=8,
        eval_pairs=8,
        variants=("cnn", "vin8"),
        generalise=(8,),
        generalise_maps=4,
        horizon_maps=3,
        impl="reference",  # compiles faster than the fast paths
    ),
}


def run(exp: GridworldExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """:func:`vin_jax.pipelines.gridworld.train_and_evaluate`, then ``summary.md`` (printed)."""
    results = gridworld.train_and_evaluate(exp, out_dir, resume=resume, command=command)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    print(summary_markdown(results))
    return results


def summary_markdown(results: dict) -> str:
    """The summary table of ``results.json`` (one row per variant, the generalisation)."""
    exp = results["experiment"]
    lines = [
        f"# Grid world {exp['size']}x{exp['size']}: {exp['maps']}x{exp['pairs']} train pairs, "
        f"{results['data']['test']['pairs']} test pairs ({results['date']}, {results['machine']})",
        "",
        "| variant | strict success | loose success | strict, paths 16+ | length ratio | "
        "optimal-action acc. | epochs | train time | states/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    val = results["data"].get("validation")
    if val:
        lines[1:1] = [
            "",
            f"Learning curves and choices on a validation split ({val['pairs']} pairs on "
            f"{val['maps']} held-out layouts, distinct from the training and test layouts); the "
            "test split is read once per final model.",
        ]
    for name, v in results["variants"].items():
        f = v["final"]
        long = f["strict_by_length"].get("16+", {})
        long_s = f"{long['strict_success']:.2%} ({long['pairs']})" if long.get("pairs") else "-"
        lines.append(
            f"| {name} | {f['strict_success']:.2%} | {f['loose_success']:.2%} | {long_s} | "
            f"{common.num(f['length_ratio'], '.3f')} | {f['optimal_accuracy']:.2%} | {v['epochs']} | "
            f"{v['train_seconds'] / 60:.1f} min | {v['samples_per_second_mean']:,.0f} |"
        )
    if results.get("generalisation"):
        lines += ["", "| generalisation (vin8) | K | strict | loose |", "|---|---|---|---|"]
        for g in results["generalisation"]:
            lines.append(
                f"| {g['size']}x{g['size']} | {g['k']} | {g['strict_success']:.2%} | "
                f"{g['loose_success']:.2%} |"
            )
    h = results.get("horizon")
    for name, row in (h or {}).get("variants", {}).items():
        lines += horizon.summary_lines(
            f"{name} (K = {row['k']})",
            {"size": h["size"], "maps": h["maps"], "table": row["table"]},
            caption="optimal-move accuracy and value against BFS distance",
        )
    return "\n".join(lines) + "\n"


def parse_args(argv: list[str] | None = None) -> tuple[GridworldExperiment, Path, bool]:
    return cli.parse_experiment(
        GridworldExperiment,
        PRESETS,
        argv,
        name="gridworld",
        description=__doc__,
        choices={
            "variants": VARIANTS,
            "vin_input": VIN_INPUTS,
            "head_large": vin.HEADS,
            "optimizer": training_config.OPTIMIZERS,
            "loss": training_config.LOSSES,
            "impl": vin.IMPLS,
        },
    )


main = cli.experiment_main("experiments.gridworld", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
