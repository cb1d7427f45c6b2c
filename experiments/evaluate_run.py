"""Evaluate a saved grid-world training run from its latest checkpoint.

    python -m experiments.evaluate_run runs/gridworld/paper/vin8 [--test-maps 5000] [--pairs N] [--cache-dir DIR]
    python -m experiments.evaluate_run runs/beyond_horizon/paper/mvprop --data-from runs/gridworld/paper/vin8

Reads the run folder back (:func:`vin_jax.restore_run`: the model, training and data configs and the
latest checkpoint's parameters), rebuilds (or loads from the cache) the same held-out test set, and
writes ``eval.json`` in the run folder: strict/loose success, success by path length, per-state
accuracy. ``--data-from OTHER_RUN`` scores it on another grid-world run's test set instead (e.g. a
planner trained on other maps on the 50,000 test pairs of the paper's 20x20 data); the data config
is read from ``OTHER_RUN/config.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import vin_jax
from experiments import checks, cli
from vin_jax import evaluation
from vin_jax.core import checks as core_checks
from vin_jax.data import datasets
from vin_jax.data import io as data_io
from vin_jax.pipelines import common


def evaluate_run(
    run_dir: Path,
    test_maps: int | None = None,
    pairs: int | None = None,
    seed: int = 0,
    cache_dir: str | None = None,
    data_from: Path | None = None,
) -> dict:
    """Score the latest checkpoint of ``run_dir`` on its held-out test set; writes ``eval.json``.

    ``test_maps``: held-out maps (default: as the training split); ``pairs``: a random subset of
    that many test pairs (default: all); ``cache_dir``: the dataset cache (default
    ``$VIN_JAX_CACHE_DIR`` or ``.cache/datasets``); ``data_from``: a grid-world run folder whose
    data config (and so test set) to use instead of the run's own."""
    for name, v in (("test_maps", test_maps), ("pairs", pairs)):
        core_checks.check_int(v, name, 1, none="all")
    run = vin_jax.restore_run(run_dir)
    source = (
        run.config if data_from is None else json.loads((data_from / "config.json").read_text())
    )
    if "data" not in source:
        where = run_dir if data_from is None else data_from
        raise ValueError(f"run_dir: {where}/config.json has no data config (not a grid-world run)")
    data_cfg = datasets.DatasetConfig.from_dict(source["data"])
    _, test = data_io.load_or_build(data_cfg, cache_dir, num_test_maps=test_maps, progress=True)
    subset = None
    if pairs is not None:
        subset = np.sort(np.random.default_rng(seed).permutation(test.num_pairs)[:pairs])
    out = evaluation.evaluate(
        run.params, run.model_config, test, data_cfg.grid.corner_cutting, subset
    )
    out = {"run_dir": str(run_dir), "epoch": run.epoch, "data": data_cfg.to_dict(), **out}
    if data_from is not None:
        out["data_from"] = str(data_from)
    common.write_json(Path(run_dir) / "eval.json", out)
    return out


def check_run_dir(run_dir: Path, needs_data: bool = True) -> str | None:
    """Why ``run_dir`` is not a grid-world variant run with a checkpoint (None if it is one;
    ``needs_data=False``: any training run with a checkpoint); reads only ``config.json``."""
    err = checks.run_folder_error(run_dir)
    if err:
        return err
    try:
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError) as e:
        return f"run_dir: {run_dir}/config.json is not readable JSON ({e})"
    if not isinstance(config, dict) or (needs_data and "data" not in config):
        return (
            f"run_dir: {run_dir}/config.json has no data config (not a grid-world run); expected "
            "a variant folder written by experiments.gridworld (e.g. runs/gridworld/quick/vin8)"
        )
    if not (run_dir / "checkpoints").is_dir():
        return f"run_dir: {run_dir} has no checkpoints folder (the run saved no epoch yet)"
    return None


def build_parser() -> argparse.ArgumentParser:
    """The command line: the run folder, ``--test-maps``, ``--pairs`` and ``--cache-dir``."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )  # fmt: skip
    parser.add_argument(
        "run_dir", type=Path, help="a variant folder, e.g. runs/gridworld/quick/vin8"
    )
    parser.add_argument(
        "--test-maps", type=checks.count, default=None, help="held-out maps (default: as train)"
    )
    parser.add_argument(
        "--pairs", type=checks.count, default=None, help="evaluate a random subset of pairs (>= 1)"
    )
    parser.add_argument(
        "--data-from",
        type=Path,
        default=None,
        help="score on this grid-world run's test set instead (its config.json's data)",
    )
    parser.add_argument(
        "--cache-dir",
        default=None,
        help="dataset cache folder (default: $VIN_JAX_CACHE_DIR or .cache/datasets)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse the flags, check the run folder (before any work), evaluate it, print the metrics."""
    cli.setup_logging()
    parser = build_parser()
    args = parser.parse_args(argv)
    err = check_run_dir(args.run_dir, needs_data=args.data_from is None)
    if err is None and args.data_from is not None:
        err = check_run_dir(args.data_from)
        err = err and err.replace("run_dir:", "--data-from:")
    if err:
        parser.error(err)
    cli.check_cache_folder(parser, args.cache_dir)
    try:
        out = evaluate_run(
            args.run_dir, args.test_maps, args.pairs, cache_dir=args.cache_dir,
            data_from=args.data_from,
        )  # fmt: skip
    except (FileNotFoundError, ValueError) as e:
        parser.error(str(e))
    print(common.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(cli.entry_point(main, resumable=False)())
