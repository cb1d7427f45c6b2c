"""Export a finished training run as a shipped pretrained planner, with its measured figure.

    python -m experiments.export_pretrained RUN_DIR --name vin20_2ch --trained-by "COMMAND"

Reads the run (``vin_jax.restore_run``), measures strict success with ``vin_jax.plan`` on
``--pairs`` fresh (start, goal) pairs: one per layout, layouts drawn from ``--seed`` (not the run's
seed) and none equal to a training layout, and writes ``NAME.npz`` + ``NAME.json`` into
``vin_jax/pretrained/`` (or ``--folder``). The figure, the command, the date and the machine travel
in the json.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import jax
import numpy as np

import vin_jax
from experiments import cli
from vin_jax import pretrained
from vin_jax.data import datasets


def heldout_pairs(data_config: dict, pairs: int, seed: int):
    """``pairs`` (map, goal, start) rows on fresh layouts of the run's grid, none equal to one of
    its training layouts: (obstacles bool[P, H, W], goal int[P, 2], start int[P, 2])."""
    cfg = datasets.DatasetConfig.from_dict(data_config)
    train = datasets.build_dataset(jax.random.key(cfg.seed), cfg)
    fresh = dataclasses.replace(cfg, num_maps=pairs, pairs_per_map=1, seed=seed)
    exclude = {datasets.layout_key(o) for o in np.asarray(train.obstacles)}
    ds = datasets.build_dataset(jax.random.key(seed), fresh, exclude=exclude)
    obstacles = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)]
    return obstacles, np.asarray(ds.goal), np.asarray(ds.start)


def measure(planner, obstacles, goal, start) -> dict:
    """Strict success (the goal in exactly the BFS number of moves), overall and on 16+ moves."""
    r = vin_jax.plan(planner, obstacles, goal, start)
    strict = r.reached & (r.steps == r.length)
    long = r.length >= 16
    return {
        "pairs": int(len(strict)),
        "strict_success": float(strict.mean()),
        "strict_success_16plus": float(strict[long].mean()) if long.any() else None,
        "pairs_16plus": int(long.sum()),
        "decisions_per_step": float(r.decisions.sum() / max(int(r.steps.sum()), 1)),
        # Two-step options: each is one decision for two steps, so steps - decisions of them.
        "option_fraction": float((r.steps - r.decisions).sum() / max(int(r.decisions.sum()), 1)),
    }


def main(argv: list[str] | None = None) -> int:
    cli.setup_logging()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("run_dir", type=Path, help="a variant's run folder (holds config.json)")
    p.add_argument("--name", required=True, help="the planner's name (letters, digits, _)")
    p.add_argument("--trained-by", required=True, help="the command that trained the run")
    p.add_argument("--options", action="store_true", help="a 24-action options metacontroller")
    p.add_argument("--pairs", type=int, default=2000, help="fresh held-out pairs to measure on")
    p.add_argument("--seed", type=int, default=20261217, help="the fresh layouts' seed")
    p.add_argument("--folder", type=Path, default=pretrained.FOLDER, help="where to write")
    cli.add_debug_flag(p)
    args = p.parse_args(argv)
    if args.pairs < 1:
        p.error(f"--pairs: expected >= 1, got {args.pairs}")
    if not (args.run_dir / "config.json").is_file():
        p.error(f"run_dir: {args.run_dir} has no config.json; pass a variant's run folder")
    run = vin_jax.restore_run(args.run_dir)
    if run.config["data"]["seed"] == args.seed:
        p.error(f"--seed: {args.seed} is the run's own data seed; choose another")
    planner = vin_jax.Planner(run.model_config, run.params, args.options)
    obstacles, goal, start = heldout_pairs(run.config["data"], args.pairs, args.seed)
    figure = measure(planner, obstacles, goal, start)
    grid = run.config["data"]["grid"]
    metadata = {
        "trained_by": args.trained_by,
        "exported_by": cli.command_line("experiments.export_pretrained", argv),
        "epoch": run.epoch,
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "machine": cli.machine(),
        "train_data": run.config["data"],
        "heldout": {**figure, "seed": args.seed, "grid": grid},
    }
    out = pretrained.save(planner, args.name, (grid["height"], grid["width"]), metadata, args.folder)
    print(f"{out}: strict {figure['strict_success']:.4f} on {figure['pairs']} fresh pairs")
    return 0


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
