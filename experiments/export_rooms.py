"""Ship the sub-controller of a finished ``experiments.rooms`` run as a pretrained rooms planner.

    python -m experiments.export_rooms --run runs/rooms/quick --name rooms_any

Reads ``RUN/sub`` (its config and latest verified checkpoint) and ``RUN/results.json`` (the
held-out figures measured by the run, copied into the planner's metadata with the run's command,
machine and date) and writes ``vin_jax/pretrained/NAME.{npz,json}``
(:func:`vin_jax.pretrained.save`); :func:`vin_jax.pretrained.load` then returns a
:class:`~vin_jax.hierarchy.rooms_planner.RoomsPlanner` that plans rooms worlds of any size.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import vin_jax
from vin_jax import restore_run
from vin_jax.hierarchy import rooms_planner
from vin_jax.training import lock as run_lock


def export(run: Path, name: str, folder: Path = vin_jax.pretrained.FOLDER) -> Path:
    results = json.loads((run / "results.json").read_text())
    with run_lock.hold(run / "sub", "export"):  # no training writes the run meanwhile
        sub = restore_run(run / "sub")
    exp = results["experiment"]
    planner = rooms_planner.RoomsPlanner(
        sub.model_config, sub.params, exp["room_size"], "door", exp["door_slots"],
        exp["option_cap"],
    )  # fmt: skip
    heldout = {
        "four_rooms": results.get("four_rooms_test", {}).get("learned_door_options"),
        "rooms": {k: v["hierarchy"] for k, v in results.get("rooms_test", {}).items()},
        "seed": exp["seed"] + 2,  # the test pairs' seed (vin_jax.pipelines.rooms.rooms_pairs)
    }
    metadata = {
        "trained_by": results["command"],
        "train_data": sub.config.get("windows_config"),
        "command": results["command"],
        "date": results["date"],
        "machine": results["machine"],
        "epoch": sub.epoch,
        "trained_on": results["experiment"]["train_rooms"],
        "heldout": heldout,
    }
    return vin_jax.pretrained.save(planner, name, None, metadata, folder)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, allow_abbrev=False)
    parser.add_argument("--run", type=Path, required=True, help="a finished experiments.rooms run")
    parser.add_argument("--name", required=True, help="the pretrained name (contains 'rooms')")
    args = parser.parse_args(argv)
    if "rooms" not in args.name:
        parser.error(f"--name: expected a name containing 'rooms', got {args.name!r}")
    print(export(args.run, args.name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
