"""Export a finished training run as a shipped pretrained planner, with its measured figure.

    python -m experiments.export_pretrained RUN_DIR --name vin20_2ch --trained-by "COMMAND"

Reads the run (``vin_jax.restore_run``), measures strict success with ``vin_jax.plan`` on
``--pairs`` held-out (start, goal) pairs, and writes ``NAME.npz`` + ``NAME.json`` into
``vin_jax/pretrained/`` (or ``--folder``). The figure, how its pairs were drawn, the command, the
date and the machine travel in the json. The held-out pairs (``--heldout``):

- ``generated`` (a grid-world run: its config holds the data): one pair per fresh layout of the
  run's grid, drawn from ``--seed`` (not the run's seed), none equal to a training layout;
- ``original`` (a Table 1 run): the original VIN test file of ``--size`` (8, 16 or 28; shipped with
  the package), all of it or ``--pairs`` instances drawn from ``--seed``, scored also by Table 1's
  success (the goal within ``2 * (demo + 1) - 1`` moves);
- ``random`` (e.g. a beyond-the-horizon run): one pair per fresh random-obstacle map of ``--size``
  with at most ``--density`` x area obstacles; ``--size`` must differ from the run's training size,
  so that no pair can be a training layout.

``auto`` picks ``generated`` for a run whose config holds its grid, else ``original`` for a Table 1
run; a run of another kind needs ``--heldout random --size N``.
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
from vin_jax.data import datasets, original
from vin_jax.data import original_files as of
from vin_jax.domains import gridworld
from vin_jax.evaluation import metrics

HELDOUT = ("auto", "generated", "original", "random")
TABLE1_SIZES = (8, 16, 28)  # the shipped original test files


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


def original_rows(size: int, pairs: int | None, seed: int):
    """The original test file of ``size`` (the instances our BFS finds reachable), all of them or
    ``pairs`` drawn from ``seed``: (obstacles, goal, start, demo_length)."""
    test = original.load_test(size)
    idx = np.flatnonzero(np.asarray(test.bfs_length) > 0)
    if pairs is not None and pairs < len(idx):
        idx = np.sort(np.random.default_rng(seed).choice(idx, pairs, replace=False))
    get = lambda x: np.asarray(x)[idx]  # noqa: E731
    return get(test.obstacles), get(test.goal), get(test.start), get(test.demo_length)


def random_rows(size: int, density: float, pairs: int, seed: int):
    """``pairs`` fresh random-obstacle ``size`` x ``size`` maps (at most ``density`` x area
    obstacles), one pair each: (obstacles, goal, start)."""
    grid = gridworld.GridWorldConfig(size, size, int(density * size * size))
    ds = datasets.build_dataset(
        jax.random.key(seed), datasets.DatasetConfig(grid, pairs, 1, seed=seed)
    )
    return (
        np.asarray(ds.obstacles)[np.asarray(ds.pair_map)],
        np.asarray(ds.goal),
        np.asarray(ds.start),
    )


def heldout_rows(heldout: dict, train_data: dict | None, pairs: int, seed: int):
    """The rows a figure is measured on, from a planner's ``heldout`` metadata (its ``source``,
    default ``generated``; ``size``, ``density``): (obstacles, goal, start, demo_length or None)."""
    source = heldout.get("source", "generated")
    if source == "generated":
        return (*heldout_pairs(train_data, pairs, seed), None)
    if source == "original":
        return original_rows(heldout["size"], pairs, seed)
    if source == "random":
        return (*random_rows(heldout["size"], heldout["density"], pairs, seed), None)
    raise ValueError(f"heldout: unknown source {source!r}; expected one of {HELDOUT[1:]}")


def measure(planner, obstacles, goal, start, demo_length=None) -> dict:
    """Strict success (the goal in exactly the BFS number of moves), overall and on 16+ moves;
    with ``demo_length`` int[P] also Table 1's success (within ``2 * (demo + 1) - 1`` moves)."""
    budget = None if demo_length is None else int(2 * np.max(demo_length) + 1)
    r = vin_jax.plan(planner, obstacles, goal, start, budget=budget)
    m = metrics.summarize(r.reached, r.steps, r.length, bins=(1, 16))
    long = m["strict_by_length"]["16+"]
    out = {
        "pairs": m["pairs"],
        "strict_success": m["strict_success"],
        "strict_success_16plus": long["strict_success"] if long["pairs"] else None,
        "pairs_16plus": long["pairs"],
        # Over every pair (the shipped figures' definition), not only the strict successes.
        "decisions_per_step": metrics.decisions_per_step(r.decisions, r.steps),
        # PlanResult has no option count: each two-step option is one decision for two steps.
        "option_fraction": metrics.option_fraction(r.decisions, r.steps - r.decisions),
    }
    if demo_length is not None:
        demo = np.asarray(demo_length)
        out["table1_success"] = float(metrics.demo_success(r.reached, r.steps, demo).mean())
    return out


def training_size(config: dict) -> int | None:
    """The training map size a run's config says (``train_size``, or its grid's height)."""
    size = config.get("train_size", ((config.get("data") or {}).get("grid") or {}).get("height"))
    return None if size is None else int(size)


def _heldout_spec(args, config: dict, p: argparse.ArgumentParser) -> dict:
    """The ``heldout`` metadata's description of the pairs (``source``, ``size``, ...)."""
    data = config.get("data") or {}
    source = args.heldout
    if source == "auto":
        source = "generated" if "grid" in data else "original" if "source" in data else None
        if source is None:
            p.error(
                "--heldout: this run's config does not say its data; pass --heldout random "
                "--size N (fresh random-obstacle maps of another size than the training maps)"
            )
    if source == "generated":
        if "grid" not in data:
            p.error("--heldout: generated needs a grid-world run (its config.json holds the data)")
        if data["seed"] == args.seed:
            p.error(f"--seed: {args.seed} is the run's own data seed; choose another")
        return {"source": "generated"}
    if args.size is None:
        p.error(f"--size: --heldout {source} needs the map size")
    if source == "original":
        if args.size not in TABLE1_SIZES:
            p.error(f"--size: the original test files are of sizes {TABLE1_SIZES}, got {args.size}")
        return {
            "source": "original",
            "size": args.size,
            "file": of.file_name(args.size, "test"),
        }
    train_size = training_size(config)
    if train_size is None or args.size == train_size:
        p.error(
            f"--size: {args.size} must differ from the run's training size ({train_size}), so "
            "that no held-out map can be a training layout"
        )
    if not 0 <= args.density < 1:
        p.error(f"--density: expected a number in [0, 1), got {args.density}")
    return {"source": "random", "size": args.size, "density": args.density}


def export_parser(doc: str, run_help: str) -> argparse.ArgumentParser:
    """The flags every export script shares: the run folder, ``--name``, ``--trained-by``,
    ``--pairs``, ``--seed``, ``--folder`` and ``--debug``."""
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("run_dir", type=Path, help=run_help)
    p.add_argument("--name", required=True, help="the planner's name (letters, digits, _)")
    p.add_argument("--trained-by", required=True, help="the command that trained the run")
    p.add_argument("--pairs", type=int, default=2000, help="held-out pairs to measure on")
    p.add_argument("--seed", type=int, default=20261217, help="the fresh layouts' seed")
    p.add_argument("--folder", type=Path, default=pretrained.FOLDER, help="where to write")
    cli.add_debug_flag(p)
    return p


def main(argv: list[str] | None = None) -> int:
    cli.setup_logging()
    p = export_parser(__doc__, "a variant's run folder (holds config.json)")
    p.add_argument("--options", action="store_true", help="a 24-action options metacontroller")
    p.add_argument("--heldout", choices=HELDOUT, default="auto", help="the held-out pairs (above)")
    p.add_argument("--size", type=int, help="map size of --heldout original or random")
    p.add_argument("--density", type=float, default=0.125, help="obstacles / area of random maps")
    args = p.parse_args(argv)
    if args.pairs < 0:
        p.error(f"--pairs: expected >= 1 (or 0: a whole original test file), got {args.pairs}")
    if not (args.run_dir / "config.json").is_file():
        p.error(f"run_dir: {args.run_dir} has no config.json; pass a variant's run folder")
    run = vin_jax.restore_run(args.run_dir)
    spec = _heldout_spec(args, run.config, p)
    if args.pairs == 0 and spec["source"] != "original":
        p.error("--pairs: 0 (all) is for --heldout original; expected >= 1")
    planner = vin_jax.Planner(run.model_config, run.params, args.options)
    data = run.config.get("data")
    rows = heldout_rows(spec, data, args.pairs or None, args.seed)
    figure = measure(planner, *rows)
    if spec["source"] == "generated":
        spec["grid"] = data["grid"]
        shape = (data["grid"]["height"], data["grid"]["width"])
    elif spec["source"] == "original":
        shape = (args.size, args.size)
    else:
        shape = (training_size(run.config),) * 2
    metadata = {
        "trained_by": args.trained_by,
        "exported_by": cli.command_line("experiments.export_pretrained", argv),
        "epoch": run.epoch,
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "machine": cli.machine(),
        "train_data": data if data is not None else {"train_size": run.config.get("train_size")},
        "heldout": {**figure, **spec, "seed": args.seed},
    }
    out = pretrained.save(planner, args.name, shape, metadata, args.folder)
    print(f"{out}: strict {figure['strict_success']:.4f} on {figure['pairs']} held-out pairs")
    return 0


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
