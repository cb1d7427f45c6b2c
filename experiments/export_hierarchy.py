"""Export a finished four-rooms hierarchy run as a shipped pretrained planner, with its figure.

    python -m experiments.export_hierarchy RUN_DIR --name rooms33 --trained-by "COMMAND"

Reads the run folder of ``python -m experiments.four_rooms`` (its ``sub/`` and ``meta/`` levels,
``vin_jax.HierarchyPlanner.from_run``), measures it with ``vin_jax.plan`` on ``--pairs`` fresh
held-out (start, goal) pairs: one per four-rooms layout, drawn by the hierarchy's data generator
from ``--seed`` (not the run's seed), none equal to a training layout. The figure: success (the
goal within twice the pair's option-level optimum, the four-rooms evaluation's budget), strict
success (in exactly the BFS number of moves), the mean length ratio moves / BFS over the
successes, and the options invoked per pair. Writes ``NAME.npz`` + ``NAME.json`` into
``vin_jax/pretrained/`` (or ``--folder``); the figure, the commands, the date and the machine
travel in the json.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

import numpy as np

import vin_jax
from experiments import cli
from experiments.export_pretrained import export_parser
from vin_jax import pretrained
from vin_jax.domains import four_rooms as fr
from vin_jax.evaluation import metrics
from vin_jax.hierarchy import data as hd
from vin_jax.training import lock as run_lock


def data_config(data: dict) -> hd.DataConfig:
    """The :class:`~vin_jax.hierarchy.data.DataConfig` of a run's ``config.json`` ``data`` entry."""
    return hd.DataConfig(**{**data, "rooms": fr.FourRoomsConfig(**data["rooms"])})


def heldout_pairs(data: dict, pairs: int, seed: int):
    """``pairs`` (map, start, goal) rows on fresh four-rooms layouts of the run's generator, one
    pair each, drawn from ``seed``, none equal to one of the run's training layouts:
    (obstacles bool[P, H, W], start int32[P, 2], goal int32[P, 2], option-level optimum
    int32[P]). The training layouts are regenerated without their pairs
    (:func:`vin_jax.hierarchy.data.training_layouts`)."""
    cfg = dataclasses.replace(data_config(data), pairs_per_map=1, sub_starts=1)
    test = hd.heldout_split(cfg, pairs, seed, hd.training_layouts(cfg)).meta
    maps = test.maps
    return (
        np.asarray(maps.obstacles),
        np.asarray(maps.start, np.int32),
        np.asarray(maps.goal, np.int32),
        np.asarray(test.smdp_cost, np.int32),
    )


def measure(planner, obstacles, *, start, goal, smdp_cost=None) -> dict:
    """Success (the goal within twice each pair's option-level optimum ``smdp_cost`` int[P];
    None: within :func:`vin_jax.plan`'s default budget), strict success (exactly the BFS length),
    the mean moves / BFS length over the successes and the options invoked per pair."""
    r = vin_jax.plan(
        planner, obstacles, start=start, goal=goal
    )  # budget >= 2 x every option-level optimum
    # Loose success against the option-level optimum: within twice each pair's smdp_cost.
    ok = (
        r.reached if smdp_cost is None else metrics.loose(r.reached, r.steps, np.asarray(smdp_cost))
    )
    ratio = metrics.length_ratio(r.steps, r.length, ok)
    return {
        "pairs": int(len(ok)),
        "success": float(ok.mean()),
        "strict_success": float(metrics.strict(ok, r.steps, r.length).mean()),
        "length_ratio_bfs": ratio if ok.any() else None,
        "decisions_per_pair": float(r.decisions.mean()),
        "budget": "plan's default" if smdp_cost is None else "2 x the option-level optimum",
    }


def main(argv: list[str] | None = None) -> int:
    cli.setup_logging()
    p = export_parser(__doc__, "a four_rooms run folder (holds sub/ and meta/)")
    args = p.parse_args(argv)
    if args.pairs < 1:
        p.error(f"--pairs: expected >= 1, got {args.pairs}")
    if args.seed < 0:
        p.error(f"--seed: expected >= 0, got {args.seed}")
    for level in ("sub", "meta"):
        if not (args.run_dir / level / "config.json").is_file():
            p.error(
                f"run_dir: {args.run_dir} has no {level}/config.json; pass a four_rooms run "
                "folder (python -m experiments.four_rooms --out RUN_DIR)"
            )
    with (
        run_lock.hold(args.run_dir / "sub", "export", reader=True),
        run_lock.hold(args.run_dir / "meta", "export", reader=True),
    ):  # no training writes the runs meanwhile
        planner = vin_jax.HierarchyPlanner.from_run(args.run_dir)
    data = planner.metadata["train_data"]
    results = args.run_dir / "results.json"
    test_seed = None
    if results.is_file():
        test_seed = json.loads(results.read_text()).get("experiment", {}).get("test_seed")
    if args.seed in (data["seed"], test_seed):
        p.error(f"--seed: {args.seed} is the run's own data or test seed; choose another")
    obstacles, start, goal, cost = heldout_pairs(data, args.pairs, args.seed)
    figure = measure(planner, obstacles, start=start, goal=goal, smdp_cost=cost)
    metadata = {
        "trained_by": args.trained_by,
        "exported_by": cli.command_line("experiments.export_hierarchy", argv),
        "sub_epoch": planner.metadata["sub_epoch"],
        "meta_epoch": planner.metadata["meta_epoch"],
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "machine": cli.machine(),
        "train_data": data,
        "option_cap": planner.option_cap,
        "heldout": {**figure, "source": "four_rooms", "seed": args.seed, "rooms": data["rooms"]},
    }
    out = pretrained.save(planner, args.name, None, metadata, args.folder)
    print(
        f"{out}: success {figure['success']:.4f}, strict {figure['strict_success']:.4f}, "
        f"{figure['decisions_per_pair']:.2f} options per pair on {figure['pairs']} fresh pairs"
    )
    return 0


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
