"""Evaluate a saved grid-world training run from its latest checkpoint.

    python -m experiments.evaluate_run runs/gridworld/paper/vin8 [--test-maps 5000] [--pairs N]

Reads the run's ``config.json`` (model, training and data configs), restores the latest orbax
checkpoint, rebuilds (or loads from the cache) the same held-out test set, and writes
``eval.json`` in the run folder: strict/loose success, success by path length, per-state accuracy.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import evaluation, models, training
from vin_jax.data import datasets
from vin_jax.training import checkpoints


def restore_params(run_dir: Path):
    """(params, model_config, full_config) of the latest checkpoint in ``run_dir``."""
    cfg = json.loads((run_dir / "config.json").read_text())
    model_cfg = models.config_from_dict(cfg["model"])
    train_cfg = training.TrainConfig(**cfg["train"])
    data_cfg = datasets.DatasetConfig.from_dict(cfg["data"])
    g = data_cfg.grid
    params = models.init(jax.random.key(0), model_cfg, (g.height, g.width))
    opt = training.make_optimizer(train_cfg, 1)
    template = training.TrainState(params, opt.init(params), jnp.int32(0))
    manager = checkpoints.Manager(run_dir / "checkpoints", cfg)
    state, epoch = manager.restore(template)
    manager.close()
    return state.params, model_cfg, cfg, epoch


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_dir", type=Path)
    parser.add_argument(
        "--test-maps", type=int, default=None, help="held-out maps (default: as train)"
    )
    parser.add_argument("--pairs", type=int, default=None, help="evaluate a random subset of pairs")
    args = parser.parse_args(argv)
    params, model_cfg, cfg, epoch = restore_params(args.run_dir)
    data_cfg = datasets.DatasetConfig.from_dict(cfg["data"])
    _, test = datasets.load_or_build(data_cfg, num_test_maps=args.test_maps, progress=True)
    pairs = None
    if args.pairs is not None:
        pairs = np.sort(np.random.default_rng(0).permutation(test.num_pairs)[: args.pairs])
    out = evaluation.evaluate(params, model_cfg, test, data_cfg.grid.corner_cutting, pairs)
    out = {"run_dir": str(args.run_dir), "epoch": epoch, **out}
    (args.run_dir / "eval.json").write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
