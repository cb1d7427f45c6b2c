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
import sys
import time
from pathlib import Path

import vin_jax
from experiments import cli
from vin_jax import pretrained
from vin_jax.data import original_files as of
from vin_jax.pipelines import heldout
from vin_jax.training import lock as run_lock

HELDOUT = heldout.HELDOUT
TABLE1_SIZES = heldout.TABLE1_SIZES
heldout_pairs, heldout_rows, measure = heldout.heldout_pairs, heldout.heldout_rows, heldout.measure
original_rows, random_rows = heldout.original_rows, heldout.random_rows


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
    with run_lock.hold(args.run_dir, "export", reader=True):  # no training writes it meanwhile
        run = vin_jax.restore_run(args.run_dir)
        spec = _heldout_spec(args, run.config, p)
        if args.pairs == 0 and spec["source"] != "original":
            p.error("--pairs: 0 (all) is for --heldout original; expected >= 1")
        planner = vin_jax.Planner(run.model_config, run.params, args.options)
        data = run.config.get("data")
        rows = heldout_rows(spec, data, args.pairs or None, args.seed)
        obstacles, start, goal, demo = rows
        figure = measure(planner, obstacles, start=start, goal=goal, demo_length=demo)
        if spec["source"] == "generated":
            spec["grid"] = data["grid"]
            shape = (data["grid"]["height"], data["grid"]["width"])
        elif spec["source"] == "original":
            shape = (args.size, args.size)
        else:
            shape = (training_size(run.config),) * 2
        train_data = data if data is not None else {"train_size": run.config.get("train_size")}
        metadata = {
            "trained_by": args.trained_by,
            "exported_by": cli.command_line("experiments.export_pretrained", argv),
            "epoch": run.epoch,
            "date": time.strftime("%Y-%m-%d", time.gmtime()),
            "machine": cli.machine(),
            "train_data": train_data,
            "heldout": {**figure, **spec, "seed": args.seed},
        }
        out = pretrained.save(planner, args.name, shape, metadata, args.folder)
        print(f"{out}: strict {figure['strict_success']:.4f} on {figure['pairs']} held-out pairs")
    return 0


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
